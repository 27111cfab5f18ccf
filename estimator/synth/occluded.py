"""Physically consistent shadow scenes: a real occluder under a chosen sky.

Horizontal ground seen from above (orthographic, north up, x east; the camera sees the
ground, not the occluder, as an oblique camera would), lit by a sun disk and a sky
(uniform or a CIE standard general sky). The occluder is a horizontal plate at a
height, a box standing on the ground, or an infinite east-west wall. Each ground point's
irradiance, in units of the whole sky's horizontal irradiance ``E_sky``, is

    E = F(point) + (K Omega cos theta / pi) * s(point)

with ``F`` the sky fraction it receives (quadrature over its visible sky on a coarse grid
of ground points, interpolated bilinearly) and ``s`` the visible fraction of the sun's
uniform disk (256 directions across the disk wherever the disk is partly hidden). The
truth holds the area means of F and of V (the uniform sky's F) over each region, and the
sidecar a ``geometry`` that places the occluder relative to each region's centre.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..errors import InputValueError
from ..scene.occluders import sky_fraction
from ..scene.sky import parse_sky
from .scenes import CFA_PATTERNS, CameraSpec, SceneSpec, SyntheticScene, _albedo, _noisy_dn

__all__ = ["OccluderSpec", "OccludedScene", "render_occluded", "OCCLUDERS"]

#: Occluder kinds of a physically consistent scene (``edge`` is synth's idealised half-plane).
OCCLUDERS = ("plate", "box", "wall")

#: Quadrature cells (zenith, azimuth) of each ground node's sky fraction.
NODE_GRID = (128, 256)


@dataclass(frozen=True)
class OccluderSpec:
    """The occluder and sky of a scene. Lengths in metres, angles in degrees.

    Attributes
    ----------
    kind : {'plate', 'box', 'wall'}
    width, length : float
        Plate or box extent east-west (width) and north-south (length). [m]
    height : float
        Plate height above the ground, box or wall height. [m]
    sky : str
        ``uniform``, ``clear`` or ``cie:N``.
    sun_azimuth_deg : float
        Sun azimuth east of north (180: the shadow falls north, up the image). [deg]
    ground_scale_m_per_px : float
        Ground distance per pixel. [m/px]
    node_px : int
        Largest spacing of the sky-fraction nodes (finer for a small occluder). [px]
    """

    kind: str = "plate"
    width: float = 0.3
    length: float = 0.3
    height: float = 1.0
    sky: str = "clear"
    sun_azimuth_deg: float = 180.0
    ground_scale_m_per_px: float = 0.002
    node_px: int = 16


@dataclass(frozen=True)
class OccludedScene(SyntheticScene):
    """A :class:`SyntheticScene` with a real occluder: the truth adds F and V per region."""

    occluder: OccluderSpec = field(default_factory=OccluderSpec)
    fractions: dict = field(default_factory=dict)
    geometry: dict = field(default_factory=dict)

    def truth(self):
        t = super().truth()
        t.update(self.fractions)  # the rendered ratio of the region means, F and V per region
        t["sky"] = self.occluder.sky
        t["sun_azimuth_deg"] = self.occluder.sun_azimuth_deg
        return t

    def sidecar(self, image_name, command=None):
        doc = super().sidecar(image_name, command)
        doc["occluder"] = asdict(self.occluder)
        doc["geometry"] = self.geometry
        return doc


# ------------------------------------------------------------- the layout
def _layout(occ, spec):
    """Occluder position (metres, image centre at the origin) and the two region rectangles
    (pixels x0, y0, x1, y1) clear of the penumbra and of the occluder's footprint."""
    zs, az = spec.sun_zenith_rad, math.radians(occ.sun_azimuth_deg)
    s = occ.ground_scale_m_per_px
    sh = occ.height * math.tan(zs)  # the shadow's offset from the occluder, away from the sun
    # the whole penumbra's width (twice what each side of its centre line needs), in px
    pen = occ.height * 2 * spec.sun_radius_rad / math.cos(zs) ** 2 / s + 4
    # a box's or wall's regions keep a node spacing from it (no node inside it is used)
    margin = (pen if occ.kind == "plate" else max(pen, _node_px(occ))) + 2
    w_px, h_px = spec.width, spec.height
    if occ.kind == "wall":
        wall_y = -0.35 * h_px * s                 # the wall: an east-west line below the centre
        if abs(occ.sun_azimuth_deg - 180.0) > 1e-9 or sh <= 0:
            raise InputValueError("a wall scene needs the sun in the south (azimuth 180 deg) "
                                  "and off the zenith, so that the wall casts a band of shadow")
        edge_y = wall_y - sh * math.cos(az)         # the shadow's far edge (north of the wall)
        row = lambda y: h_px / 2 - y / s  # noqa: E731 (ground y -> pixel row)
        shadow = (margin, row(edge_y) + margin, w_px - margin, row(wall_y) - margin)
        lit = (margin, margin, w_px - margin, row(edge_y) - margin)
        return dict(wall_y=wall_y), _rects(shadow, lit)
    cx, cy = sh * math.sin(az), sh * math.cos(az)  # the top's shadow centred in the image
    hw, hl = occ.width / 2 / s, occ.length / 2 / s
    shadow = [w_px / 2 - hw + margin, h_px / 2 - hl + margin,
              w_px / 2 + hw - margin, h_px / 2 + hl - margin]
    x0 = w_px / 2 + hw + margin
    if occ.kind == "box":  # the box stands south of its shadow: the shadow region north of it
        if abs(occ.sun_azimuth_deg - 180.0) > 1e-9:
            raise InputValueError("a box scene puts the sun in the south: sun azimuth 180 deg")
        # and a fifth of its height from its face, where F changes fastest (a median reads
        # the median of F there, not its mean)
        shadow[3] = min(shadow[3], h_px / 2 - (cy + occ.length / 2 + 0.2 * occ.height) / s - margin)
    lit = (x0, shadow[1], min(w_px - 4, x0 + 2 * hw), shadow[3])
    return dict(cx=cx, cy=cy), _rects(shadow, lit)


def _rects(shadow, lit):
    out = {}
    for name, (x0, y0, x1, y1) in (("shadow", shadow), ("lit", lit)):
        r = [int(math.ceil(x0)), int(math.ceil(y0)), int(math.floor(x1)), int(math.floor(y1))]
        if r[2] - r[0] < 16 or r[3] - r[1] < 16:
            raise InputValueError(f"no room for a {name} region clear of the penumbra: make the "
                                  "image or the occluder larger, or the ground scale finer")
        out[name] = r
    return out


def _geometry_at(occ, pos, x, y):
    """The regions-file geometry entry of the occluder seen from ground point (x, y)."""
    if occ.kind == "plate":
        return {"plate": {"width": occ.width, "length": occ.length, "height": occ.height,
                          "x": pos["cx"] - x, "y": pos["cy"] - y, "albedo": 0.0}}
    if occ.kind == "box":
        bx, by = pos["cx"] - x, pos["cy"] - y
        return {"boxes": [[bx - occ.width / 2, bx + occ.width / 2, by - occ.length / 2,
                           by + occ.length / 2, occ.height, 0.0]]}
    return {"wall": {"height": occ.height, "distance": max(y - pos["wall_y"], 0.0), "azimuth": 180.0,
                     "albedo": 0.0}}


def _node_px(occ):
    """Node spacing: at most `node_px`, and at most an eighth of the occluder's smallest size
    (F curves on that scale; bilinear interpolation must follow it)."""
    sizes = [occ.height] + ([occ.width, occ.length] if occ.kind != "wall" else [])
    return int(max(2, min(occ.node_px, min(sizes) / 8 / occ.ground_scale_m_per_px)))


def _inside_box(occ, pos, x, y):
    if occ.kind != "box":
        return np.zeros(np.broadcast(x, y).shape, bool)
    return (np.abs(x - pos["cx"]) < occ.width / 2) & (np.abs(y - pos["cy"]) < occ.length / 2)


# --------------------------------------------------------------- the sky
def _sky_field(occ, spec, pos, sky):
    """(F, V) images: the sky fraction on nodes every `node_px` px, interpolated bilinearly."""
    s, n = occ.ground_scale_m_per_px, _node_px(occ)
    cols = np.arange(0, spec.width + n, n, dtype=float)
    rows = np.arange(0, spec.height + n, n, dtype=float)
    f = np.ones((rows.size, cols.size))
    v = np.ones_like(f)
    az = math.radians(occ.sun_azimuth_deg)
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            x, y = (c - spec.width / 2) * s, (spec.height / 2 - r) * s
            if _inside_box(occ, pos, x, y) or occ.kind == "wall" and y <= pos["wall_y"]:
                continue
            got = sky_fraction(_geometry_at(occ, pos, x, y), "lit", sky, spec.sun_zenith_rad, az,
                               grid=NODE_GRID)
            f[i, j], v[i, j] = got.fraction, got.view_factor
    pc = np.arange(spec.width) + 0.5
    pr = np.arange(spec.height) + 0.5
    return _bilinear(f, rows, cols, pr, pc), _bilinear(v, rows, cols, pr, pc)


def _bilinear(grid, rows, cols, pr, pc):
    ri = np.clip(np.searchsorted(rows, pr) - 1, 0, rows.size - 2)
    ci = np.clip(np.searchsorted(cols, pc) - 1, 0, cols.size - 2)
    tr = ((pr - rows[ri]) / (rows[ri + 1] - rows[ri]))[:, None]
    tc = ((pc - cols[ci]) / (cols[ci + 1] - cols[ci]))[None, :]
    g00, g01 = grid[ri][:, ci], grid[ri][:, ci + 1]
    g10, g11 = grid[ri + 1][:, ci], grid[ri + 1][:, ci + 1]
    return (g00 * (1 - tr) * (1 - tc) + g01 * (1 - tr) * tc + g10 * tr * (1 - tc)
            + g11 * tr * tc)


# --------------------------------------------------------------- the sun
def _disk_directions(zs, az, radius, n=256):
    """n directions spread evenly over the sun's disk (a sunflower pattern). (3, n)"""
    k = np.arange(n) + 0.5
    rho, phi = radius * np.sqrt(k / n), k * math.pi * (3 - math.sqrt(5))
    c = np.array([math.sin(zs) * math.sin(az), math.sin(zs) * math.cos(az), math.cos(zs)])
    e1 = np.cross(c, [0.0, 0.0, 1.0]) if zs > 1e-9 else np.array([1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    d = (np.cos(rho)[None, :] * c[:, None]
         + np.sin(rho)[None, :] * (np.cos(phi)[None, :] * e1[:, None] + np.sin(phi)[None, :] * e2[:, None]))
    return d


def _sun_hits(occ, pos, x, y, d):
    """Whether rays from ground points (x, y) along directions d (3, ...) hit the occluder."""
    dx, dy, dz = d
    if occ.kind == "plate":
        t = occ.height / dz
        return (np.abs(x + t * dx - pos["cx"]) <= occ.width / 2) & (
            np.abs(y + t * dy - pos["cy"]) <= occ.length / 2)
    if occ.kind == "wall":
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (pos["wall_y"] - y) / dy
        return (t > 0) & (t * dz < occ.height)
    x0, x1 = pos["cx"] - occ.width / 2 - x, pos["cx"] + occ.width / 2 - x
    y0, y1 = pos["cy"] - occ.length / 2 - y, pos["cy"] + occ.length / 2 - y
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.sort(np.stack(np.broadcast_arrays(x0 / dx, x1 / dx)), axis=0)
        ty = np.sort(np.stack(np.broadcast_arrays(y0 / dy, y1 / dy)), axis=0)
    t_in = np.maximum(np.maximum(tx[0], ty[0]), 0.0)
    t_out = np.minimum(tx[1], ty[1])
    return (t_in < t_out) & (t_in * dz < occ.height)


def _sun_visible(occ, spec, pos):
    """Visible fraction of the sun's disk at every pixel. (H, W)"""
    s = occ.ground_scale_m_per_px
    x = ((np.arange(spec.width) + 0.5 - spec.width / 2) * s)[None, :]
    y = ((spec.height / 2 - np.arange(spec.height) - 0.5) * s)[:, None]
    x, y = np.broadcast_arrays(x, y)
    d = _disk_directions(spec.sun_zenith_rad, math.radians(occ.sun_azimuth_deg), spec.sun_radius_rad)
    probe = d[:, [0, 63, 127, 191, 255]]  # centre-ish and rim directions
    hits = np.stack([_sun_hits(occ, pos, x, y, probe[:, k]) for k in range(probe.shape[1])])
    frac = 1.0 - hits.mean(axis=0)
    mixed = hits.any(axis=0) & ~hits.all(axis=0)
    # the band where the disk is partly hidden, widened by a pixel each way
    band = mixed | np.roll(mixed, 1, 0) | np.roll(mixed, -1, 0) | np.roll(mixed, 1, 1) | np.roll(mixed, -1, 1)
    bx, by = x[band][:, None], y[band][:, None]
    frac[band] = 1.0 - _sun_hits(occ, pos, bx, by, d[:, None, :]).mean(axis=1)
    return frac.astype(np.float32)


# ------------------------------------------------------------- rendering
def render_occluded(spec=SceneSpec(), camera=CameraSpec(), occluder=OccluderSpec()):
    """Render a real occluder under a sky, with its truth (F and V per region).

    `spec` supplies size, sun (zenith, solid angle), K, texture and seed; its sky view
    factors, shadow fraction, edge angle and occluder height are not used.

    Returns
    -------
    OccludedScene
    """
    if occluder.kind not in OCCLUDERS:
        raise InputValueError(f"unknown occluder {occluder.kind!r}; use one of {', '.join(OCCLUDERS)}")
    sky = parse_sky(occluder.sky)
    if not (occluder.height > 0 and occluder.ground_scale_m_per_px > 0 and occluder.node_px >= 2):
        raise InputValueError("occluder height, ground scale must be > 0 and node spacing >= 2 px")
    if occluder.kind != "wall" and not (occluder.width > 0 and occluder.length > 0):
        raise InputValueError("plate and box width and length must be > 0")
    if not 0 <= spec.sun_zenith_rad < math.radians(80):
        raise InputValueError("sun zenith must be in [0, 80) deg for an occluder scene")
    pos, rects = _layout(occluder, spec)
    f_img, v_img = _sky_field(occluder, spec, pos, sky)
    sun_frac = _sun_visible(occluder, spec, pos)
    sun = spec.luminance_ratio * spec.solid_angle_sr * math.cos(spec.sun_zenith_rad) / math.pi
    irradiance = (f_img + sun * sun_frac).astype(np.float32)
    s = occluder.ground_scale_m_per_px
    x = ((np.arange(spec.width) + 0.5 - spec.width / 2) * s)[None, :]
    y = ((spec.height / 2 - np.arange(spec.height) - 0.5) * s)[:, None]
    top = _inside_box(occluder, pos, x, y)
    irradiance = np.where(top, np.float32(1.0 + sun), irradiance).astype(np.float32)
    regions = {k: [{"rect": r}] for k, r in rects.items()}
    truth = _truth(rects, irradiance, f_img, v_img, sun_frac)
    geometry = {k: _geometry_at(occluder, pos, *_centre_m(r, spec, s)) for k, r in rects.items()}
    geometry["extent"] = {k: [(r[2] - r[0]) * s, (r[3] - r[1]) * s] for k, r in rects.items()}
    return _camera(spec, camera, occluder, irradiance, sun_frac, regions, truth, geometry)


def _centre_m(rect, spec, s):
    x0, y0, x1, y1 = rect
    return ((x0 + x1) / 2 - spec.width / 2) * s, (spec.height / 2 - (y0 + y1) / 2) * s


def _truth(rects, irradiance, f_img, v_img, sun_frac):
    out = {}
    means = {}
    for name, (x0, y0, x1, y1) in rects.items():
        sl = (slice(y0, y1), slice(x0, x1))
        means[name] = float(irradiance[sl].astype(np.float64).mean())
        out[f"sky_fraction_{name}"] = float(f_img[sl].mean())
        out[f"sky_view_{name}"] = float(v_img[sl].mean())
        out[f"sun_visible_{name}"] = float(sun_frac[sl].astype(np.float64).mean())
    out["ratio"] = means["lit"] / means["shadow"]
    return out


def _camera(spec, camera, occ, irradiance, sun_frac, regions, truth, geometry):
    """The camera part of :func:`estimator.synth.scenes.render_scene`: mosaic, exposure, noise."""
    rng = np.random.default_rng(spec.seed)
    shape = (spec.height, spec.width)
    radiance = np.broadcast_to(irradiance * _albedo(spec, rng), shape).astype(np.float32)
    pattern = CFA_PATTERNS[camera.cfa]
    gains = np.array([camera.channel_gains[0], camera.channel_gains[1], camera.channel_gains[2],
                      camera.channel_gains[1]], np.float32)
    mosaic = np.empty(shape, np.float32)
    for i in range(2):
        for j in range(2):
            np.multiply(radiance[i::2, j::2], gains[pattern[i, j]], out=mosaic[i::2, j::2])
    x0, y0, x1, y1 = regions["lit"][0]["rect"]
    exposure = camera.lit_level / float(np.median(mosaic[y0:y1, x0:x1]))
    signal = mosaic * np.float32(exposure)
    black = np.tile(camera.black_tile().astype(np.float32), (spec.height // 2, spec.width // 2))
    dn = signal * (np.float32(camera.white_level) - black)
    if camera.gain_e_per_dn is not None:
        dn = _noisy_dn(dn, camera, rng)
    counts = np.clip(np.rint(dn + black), 0, camera.white_level).astype(np.uint16)
    spec = replace(spec, sky_view_lit=truth["sky_fraction_lit"],
                   sky_view_shadow=truth["sky_fraction_shadow"])
    return OccludedScene(spec=spec, camera=camera, counts=counts, signal=signal, radiance=radiance,
                         irradiance=irradiance, sun_fraction=sun_frac, exposure=float(exposure),
                         regions=regions, penumbra_width_px=0.0, clipped_fraction_lit=0.0,
                         occluder=occ, fractions=truth, geometry=geometry)
