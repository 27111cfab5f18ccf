"""What an occluder hides from a patch: the sky fraction F and view factor V by quadrature.

``F = (sky irradiance the patch receives) / (horizontal irradiance of the whole sky)``;
for a uniform sky ``F = V``, the visible part of the projected hemisphere. Both are sums
over one fixed grid of directions (midpoints in zenith angle and azimuth, weights
``cos Z sin Z dZ dA``), against the occluders' ``blocked`` masks, so the two agree to
the last bit on a uniform sky and each costs a few ms (cached per geometry and sun).

Coordinates: the patch at the origin, x east, y north, z up, metres; azimuths east of
north. An occluder without a position is placed relative to the sun: towards it for the
shadow patch (which it shades), away from it for the lit patch.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..errors import InputValueError
from .sky import luminance_from_chi, sky_label

__all__ = ["KINDS", "direction_grid", "plate_blocked", "pole_blocked", "wall_blocked",
           "boxes_blocked", "blocked_mask", "SkyFraction", "sky_fraction", "placed",
           "sun_hidden"]

#: Geometry kinds a side may hold; each value's keys (required, optional).
KINDS = {
    "wall": (("height", "distance"), ("azimuth",)),
    "canyon": (("height1", "distance1", "height2", "distance2"), ("azimuth",)),
    "plate": (("width", "length", "height"), ("x", "y", "azimuth")),
    "pole": (("diameter", "height", "distance"), ("azimuth",)),
    "boxes": ((), ()),
    "sky_view": ((), ()),
}

#: Default quadrature: 256 zenith x 512 azimuth midpoints (0.35 deg x 0.70 deg).
N_ZENITH, N_AZIMUTH = 256, 512


@lru_cache(maxsize=4)
def direction_grid(n_zenith=N_ZENITH, n_azimuth=N_AZIMUTH):
    """(zenith (n, 1), azimuth (1, m), dx, dy (n, m), dz (n, 1), weights (n, 1)) of the upper
    hemisphere's cell midpoints; each cell's weight is its projected solid angle over pi,
    normalised so that the n x m cells sum to 1 (so ``sum(w * L * seen) / sum(w * L)`` is
    the fraction of a horizontal patch's sky irradiance it receives).
    """
    z = ((np.arange(n_zenith) + 0.5) * (math.pi / 2 / n_zenith))[:, None]
    a = ((np.arange(n_azimuth) + 0.5) * (2 * math.pi / n_azimuth))[None, :]
    sz, cz = np.sin(z), np.cos(z)  # trigonometry on the axes, then products
    dx, dy = sz * np.sin(a), sz * np.cos(a)
    w = cz * sz / (n_azimuth * float((cz * sz).sum()))
    out = (z, a, dx, dy, cz, w)
    for arr in out:
        arr.setflags(write=False)
    return out


# ------------------------------------------------------------------ masks
def plate_blocked(dx, dy, dz, width, length, height, x=0.0, y=0.0, azimuth_rad=0.0):
    """Rays from the origin that hit a horizontal width x length plate at `height`.

    The plate is centred at (x, y); its length runs along `azimuth_rad` (east of north).
    On a direction grid (dz a column) only the rows of zenith angles the plate spans are
    tested.
    """
    ca, sa = math.cos(azimuth_rad), math.sin(azimuth_rad)
    if np.ndim(dz) == 2 and np.shape(dz)[1] == 1 and np.ndim(dx) == 2:
        u, v = abs(x * sa + y * ca), abs(x * ca - y * sa)  # the centre along and across
        near = math.hypot(max(u - length / 2, 0.0), max(v - width / 2, 0.0))
        far = math.hypot(u + length / 2, v + width / 2)
        rows = np.flatnonzero((dz[:, 0] >= math.cos(math.atan2(far, height)) - 1e-12)
                              & (dz[:, 0] <= math.cos(math.atan2(near, height)) + 1e-12))
        out = np.zeros(np.broadcast(dx, dy, dz).shape, bool)
        if rows.size:
            lo, hi = rows[0], rows[-1] + 1  # zenith rows are sorted: one slice
            out[lo:hi] = _plate_hits(dx[lo:hi], dy[lo:hi], dz[lo:hi], width, length, height,
                                     x, y, ca, sa)
        return out
    return _plate_hits(dx, dy, dz, width, length, height, x, y, ca, sa)


def _plate_hits(dx, dy, dz, width, length, height, x, y, ca, sa):
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dz > 0, height / dz, np.inf)
        px, py = t * dx - x, t * dy - y
    along = px * sa + py * ca           # along the length axis
    across = px * ca - py * sa
    return (dz > 0) & (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)


def pole_blocked(dx, dy, dz, diameter, height, distance, azimuth_rad=0.0):
    """Rays from the origin that hit a vertical cylinder of `diameter` and `height` whose
    axis stands `distance` away at `azimuth_rad`."""
    r = diameter / 2
    cx, cy = distance * math.sin(azimuth_rad), distance * math.cos(azimuth_rad)
    s = np.hypot(dx, dy)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux, uy = dx / s, dy / s
        along = cx * ux + cy * uy            # horizontal distance to the closest approach
        perp2 = (cx * cx + cy * cy) - along**2
        t_in = along - np.sqrt(np.maximum(r * r - perp2, 0.0))  # horizontal distance of entry
        rise = dz / s                        # height gained per horizontal metre
    return (s > 0) & (perp2 <= r * r) & (t_in >= 0) & (t_in * rise < height)


def wall_blocked(dx, dy, dz, height, distance, azimuth_rad=0.0):
    """Rays that hit an infinite wall of `height` whose face is `distance` away at
    `azimuth_rad` (the direction from the patch to the wall)."""
    n = dx * math.sin(azimuth_rad) + dy * math.cos(azimuth_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(n > 0, distance / n * dz, np.inf)  # height of the ray at the wall
    return (n > 0) & (reach < height)


def boxes_blocked(dx, dy, dz, boxes):
    """Rays that hit any of the boxes ``(x0, x1, y0, y1, height)`` standing on the ground."""
    blocked = np.zeros(np.broadcast(dx, dy, dz).shape, bool)
    for box in boxes:
        x0, x1, y0, y1, h = (float(v) for v in box[:5])  # a sixth number is the albedo
        if x1 <= x0 or y1 <= y0 or h <= 0:
            raise InputValueError(f"box {box!r} must have x0 < x1, y0 < y1 and height > 0")
        with np.errstate(divide="ignore", invalid="ignore"):
            tx0, tx1 = x0 / dx, x1 / dx
            ty0, ty1 = y0 / dy, y1 / dy
            t_in = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            t_out = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            # rays parallel to a slab: inside it for all t, or never
            t_in = np.where(dx == 0, np.where((x0 <= 0) & (0 <= x1), t_in, np.inf), t_in)
            t_in = np.where(dy == 0, np.where((y0 <= 0) & (0 <= y1), t_in, np.inf), t_in)
        t_in = np.maximum(t_in, 0.0)
        blocked |= (t_in < t_out) & (t_in * dz < h)  # enters the footprint below the box top
    return blocked


# ---------------------------------------------------------------- placing
def _angle(v, default):
    return default if v is None else math.radians(float(v))


def placed(kind, v, side, sun_zenith_rad, sun_azimuth_rad):
    """The occluder's numbers with its position filled in from the sun where not given.

    Returns a dict of the mask function's keyword arguments (angles in radians).
    """
    toward = sun_azimuth_rad if side == "shadow" else sun_azimuth_rad + math.pi
    for k in ("width", "length", "height", "diameter"):
        if k in v and not float(v[k]) > 0:
            raise InputValueError(f"a {kind}'s {k} must be > 0 m, got {v[k]!r}")
    if kind == "pole" and float(v["distance"]) <= float(v["diameter"]) / 2:
        raise InputValueError(f"the pole's axis is {v['distance']!r} m from the patch, inside the "
                              f"pole ({v['diameter']!r} m across): give the distance to its axis")
    if kind == "wall":
        return dict(height=float(v["height"]), distance=float(v["distance"]),
                    azimuth_rad=_angle(v.get("azimuth"), toward))
    if kind == "pole":
        return dict(diameter=float(v["diameter"]), height=float(v["height"]),
                    distance=float(v["distance"]), azimuth_rad=_angle(v.get("azimuth"), toward))
    if kind == "plate":
        h = float(v["height"])
        if ("x" in v) != ("y" in v):
            raise InputValueError("a plate's position needs both x and y (metres east and north "
                                  "of the patch), or neither")
        if "x" not in v and side == "lit":
            raise InputValueError("a plate over the lit patch needs its position x, y (metres "
                                  "east and north of the patch)")
        off = h * math.tan(sun_zenith_rad)  # the shadow patch: the plate on the line to the sun
        x = float(v["x"]) if "x" in v else off * math.sin(sun_azimuth_rad)
        y = float(v["y"]) if "y" in v else off * math.cos(sun_azimuth_rad)
        return dict(width=float(v["width"]), length=float(v["length"]), height=h, x=x, y=y,
                    azimuth_rad=_angle(v.get("azimuth"), sun_azimuth_rad))
    raise InputValueError(f"no placement for geometry kind {kind!r}")


def _nearer(distance, azimuth_rad, ox, oy):
    """A wall's distance seen from (ox, oy) instead of the origin (0 once the point is at it)."""
    return max(distance - (ox * math.sin(azimuth_rad) + oy * math.cos(azimuth_rad)), 0.0)


def blocked_mask(spec, side, dirs, sun_zenith_rad=0.0, sun_azimuth_rad=0.0, offset=(0.0, 0.0)):
    """The blocked mask of a side's geometry entry over directions ``dirs = (dx, dy, dz)``,
    seen from the point `offset` (metres east, north) of the patch's centre."""
    (kind, v), = spec.items()
    dx, dy, dz = dirs
    ox, oy = (float(c) for c in offset)
    if kind == "boxes":
        return boxes_blocked(dx, dy, dz, [(b[0] - ox, b[1] - ox, b[2] - oy, b[3] - oy, b[4])
                                          for b in v])
    if kind == "canyon":
        az = _angle(v.get("azimuth"), sun_azimuth_rad if side == "shadow" else sun_azimuth_rad + math.pi)
        d1 = _nearer(float(v["distance1"]), az, ox, oy)
        d2 = _nearer(float(v["distance2"]), az + math.pi, ox, oy)
        return (wall_blocked(dx, dy, dz, float(v["height1"]), d1, az)
                | wall_blocked(dx, dy, dz, float(v["height2"]), d2, az + math.pi))
    kw = placed(kind, v, side, sun_zenith_rad, sun_azimuth_rad)
    if kind == "wall":
        kw["distance"] = _nearer(kw["distance"], kw["azimuth_rad"], ox, oy)
    elif kind == "plate":
        kw["x"], kw["y"] = kw["x"] - ox, kw["y"] - oy
    elif ox or oy:  # a pole: its axis seen from the point
        a = kw["azimuth_rad"]
        cx, cy = kw["distance"] * math.sin(a) - ox, kw["distance"] * math.cos(a) - oy
        kw["distance"], kw["azimuth_rad"] = math.hypot(cx, cy), math.atan2(cx, cy)
    fn = {"wall": wall_blocked, "pole": pole_blocked, "plate": plate_blocked}[kind]
    return fn(dx, dy, dz, **kw)


def sun_hidden(spec, side, sun_zenith_rad, sun_azimuth_rad):
    """Whether the geometry hides the sun's centre from the patch."""
    d = (np.array([math.sin(sun_zenith_rad) * math.sin(sun_azimuth_rad)]),
         np.array([math.sin(sun_zenith_rad) * math.cos(sun_azimuth_rad)]),
         np.array([math.cos(sun_zenith_rad)]))
    return bool(blocked_mask(spec, side, d, sun_zenith_rad, sun_azimuth_rad)[0])


def needs_sun_azimuth(spec):
    """True when the geometry fixes positions of its own (then the sun's azimuth matters)."""
    (kind, v), = spec.items()
    return kind == "boxes" or isinstance(v, dict) and any(k in v for k in ("azimuth", "x"))


# ---------------------------------------------------------------- fractions
@dataclass(frozen=True)
class SkyFraction:
    """A patch's sky fraction F (under the sky asked for) and view factor V (uniform sky)."""

    fraction: float
    view_factor: float
    sun_hidden: bool
    spread: float = 0.0  # F's range across the patch's extent (0 at a point)


#: Grid of the whole sky's total (smooth: a coarse grid is exact to ~1e-4 of it, which
#: moves F by less than 1e-4 of the hidden part).
N_TOTAL = 96


def _chi(dx, dy, dz, sun_zenith_rad, sun_azimuth_rad):
    """Angle of directions from the sun. [rad]"""
    s = math.sin(sun_zenith_rad)
    cos_chi = dx * (s * math.sin(sun_azimuth_rad)) + dy * (s * math.cos(sun_azimuth_rad))
    cos_chi += dz * math.cos(sun_zenith_rad)
    return np.arccos(np.clip(cos_chi, -1.0, 1.0))


@lru_cache(maxsize=32)
def _sky_total(sky, sun_zenith_rad):
    """sum(w L / L_z) over the hemisphere (grid weights summing to 1), sun at azimuth 0."""
    z, _, dx, dy, dz, w = direction_grid(N_TOTAL, 2 * N_TOTAL)
    lum = luminance_from_chi(sky, z, _chi(dx, dy, dz, sun_zenith_rad, 0.0), sun_zenith_rad)
    return float((w * lum).sum())


@lru_cache(maxsize=32)
def _blocked_cells(spec_json, side, sun_zenith_rad, sun_azimuth_rad, grid, offset):
    """(rows, cols) of the fine grid's cells the geometry blocks."""
    _, _, dx, dy, dz, _ = direction_grid(*grid)
    return np.nonzero(blocked_mask(json.loads(spec_json), side, (dx, dy, dz), sun_zenith_rad,
                                   sun_azimuth_rad, offset))


@lru_cache(maxsize=128)
def _fractions(spec_json, side, sky, sun_zenith_rad, sun_azimuth_rad, grid, offset=(0.0, 0.0)):
    """(F, V): one minus the blocked cells' share; the luminance only where blocked."""
    z, _, dx, dy, dz, w = direction_grid(*grid)
    i, j = _blocked_cells(spec_json, side, sun_zenith_rad, sun_azimuth_rad, grid, offset)
    wb = w[i, 0]
    v = 1.0 - float(wb.sum())
    if sky == "uniform":
        return v, v
    chi = _chi(dx[i, j], dy[i, j], dz[i, 0], sun_zenith_rad, sun_azimuth_rad)
    lum = luminance_from_chi(sky, z[i, 0], chi, sun_zenith_rad)
    return 1.0 - float((wb * lum).sum()) / _sky_total(sky, sun_zenith_rad), v


def sky_fraction(spec, side, sky="uniform", sun_zenith_rad=0.0, sun_azimuth_rad=0.0,
                 grid=(N_ZENITH, N_AZIMUTH), extent=None):
    """F and V of one side's geometry entry (``{"plate": {...}}`` etc.) under a sky.

    Parameters
    ----------
    spec : dict
        One side's entry of the regions file's geometry (not ``sky_view``).
    side : {'lit', 'shadow'}
        Which patch it is (where an occluder without a position goes).
    sky : 'uniform' or int
        As :func:`estimator.scene.sky.parse_sky` returns it.
    sun_zenith_rad, sun_azimuth_rad : float
        The sun's position in the geometry's frame. [rad]
    grid : (int, int)
        Quadrature cells in zenith and azimuth.
    extent : (float, float) or None
        The patch's width (east-west) and length (north-south) [m]: F and V are its area
        means (3 x 3 Gauss-Legendre points, each on the grid halved per axis); None: at the
        patch's centre.

    Returns
    -------
    SkyFraction
    """
    key = json.dumps(spec, sort_keys=True)
    zs, az = float(sun_zenith_rad), float(sun_azimuth_rad) % (2 * math.pi)
    if extent is None:
        f, v = _fractions(key, side, sky, zs, az, tuple(grid))
    else:
        f = v = 0.0
        coarse = (grid[0] // 2, grid[1] // 2)
        points = []
        for (ox, wx), (oy, wy) in itertools.product(_gauss(extent[0]), _gauss(extent[1])):
            fp, vp = _fractions(key, side, sky, zs, az, coarse, (ox, oy))
            f, v = f + wx * wy * fp, v + wx * wy * vp
            points.append(fp)
        # the Gauss points sit at sqrt(0.6) of the half-extent: scale to the edges' range
        spread = (max(points) - min(points)) / math.sqrt(0.6)
        return SkyFraction(f, v, sun_hidden(spec, side, zs, az), spread)
    return SkyFraction(f, v, sun_hidden(spec, side, zs, az))


def _gauss(length):
    """3-point Gauss-Legendre offsets and weights over [-length/2, length/2]."""
    h = float(length) / 2 * math.sqrt(0.6)
    return ((-h, 5 / 18), (0.0, 8 / 18), (h, 5 / 18))


def describe(spec):
    """A short name of a geometry entry for the model's reason."""
    (kind, v), = spec.items()
    if kind == "plate":
        return f"plate {v['width']:g} x {v['length']:g} m at {v['height']:g} m"
    if kind == "pole":
        return f"pole {v['diameter']:g} m wide, {v['height']:g} m high at {v['distance']:g} m"
    if kind == "wall":
        return f"wall H={v['height']:g} m at d={v['distance']:g} m"
    if kind == "canyon":
        return "street canyon"
    if kind == "boxes":
        return f"{len(v)} box occluder(s)"
    return kind


__all__ += ["needs_sun_azimuth", "describe", "sky_label"]
