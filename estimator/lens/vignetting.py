"""Vignetting: a gain map from a flat-field frame or a lens profile, applied where measured.

A lens passes less light towards the frame's corners: the recorded value is
``v = g(y, x) * v_true``, g smooth and <= 1 (0.3-1 stop at the corners at wide
apertures). Lit and shadow patches at different distances from the optical axis
have a ratio off by the ratio of their gains, so g is divided out of the two
regions' pixels before they are summed (:func:`correct_values`,
:func:`correct_tile_sums`). Two sources of g:

- a **flat field** (:func:`flat_gain_map`): a uniformly lit diffuser taken with the
  same camera, lens, focal length and aperture, decoded like the photo, smoothed
  per CFA cell and normalised to mean 1 per channel;
- a **lens profile**: lensfun's ``pa`` model ``g = 1 + k1 r^2 + k2 r^4 + k3 r^6``
  (:func:`profile_gain`), coefficients from lensfun's database for the photo's
  camera, lens, focal length, aperture and distance (:func:`lensfun_gain_for`).

Both give an object with ``window(y0, y1, x0, x1)`` (the gain of a data window
only), ``full()``, ``source`` (the correction in one line) and ``rel_sd`` (the
gain's own relative noise). Coordinates are :mod:`estimator.io.image`'s: data pixels,
``scale`` frame pixels per data pixel (2 in ``half`` mode), centres at the indices.

The ``pa`` model and its normalisation follow lensfun 0.3.4 (``modifier.cpp``:
for vignetting r = 1 at the image corner; ``mod-color.cpp``: values divided by g).
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputValueError

__all__ = ["profile_gain", "ProfileGain", "lensfun_profile", "lensfun_gain_for",
           "FlatGain", "flat_gain_map", "correct_values", "tile_mean_gain",
           "correct_tile_sums", "MAX_PROFILE_RADIUS"]

MAX_PROFILE_RADIUS = 1.02  #: largest r a profile is trusted at (1: calibration corner)
_MAD_TO_SD = 1.482602218505602


# ----------------------------------------------------------- lens profiles
def _axis(lo, hi, scale, center, norm):
    """Normalised coordinates of data pixels lo..hi-1 along one axis."""
    frame = np.arange(lo, hi, dtype=np.float64) * scale + 0.5 * (scale - 1)
    return (frame - center) / norm


def profile_gain(shape, k1, k2=0.0, k3=0.0, *, center=None, norm_radius=None, window=None,
                 scale=1, dtype=np.float32):
    """lensfun's ``pa`` vignetting gain ``1 + k1 r^2 + k2 r^4 + k3 r^6`` on a pixel grid.

    Parameters
    ----------
    shape : (int, int)
        The frame the profile refers to (the sensor's visible frame). [frame px]
    k1, k2, k3 : float
        lensfun's ``<vignetting model="pa" k1= k2= k3=>``.
    center : (float, float), optional
        Optical axis (y, x); default the frame centre ``((H - 1) / 2, (W - 1) / 2)``. [frame px]
    norm_radius : float, optional
        Where r = 1. Default lensfun's: half the diagonal between the corner pixel
        centres, ``hypot(H - 1, W - 1) / 2`` (times crop / calibration crop for a
        profile measured on another sensor, as :func:`lensfun_profile` does). [frame px]
    window : (int, int, int, int), optional
        ``(y0, y1, x0, x1)``: only this window (default the whole data frame). [data px]
    scale : int
        Frame pixels per data pixel; data pixel i is centred at ``scale * i + (scale - 1) / 2``.

    Returns
    -------
    (h, w) ndarray of `dtype`
    """
    h, w = int(shape[0]), int(shape[1])
    cy, cx = ((h - 1) / 2.0, (w - 1) / 2.0) if center is None else map(float, center)
    norm = math.hypot(h - 1, w - 1) / 2.0 if norm_radius is None else float(norm_radius)
    if not norm > 0:
        raise InputValueError(f"the profile's normalising radius must be positive, got {norm}")
    if window is None:
        window = (0, -(-h // scale), 0, -(-w // scale))
    y0, y1, x0, x1 = window
    yy = _axis(y0, y1, scale, cy, norm) ** 2
    xx = _axis(x0, x1, scale, cx, norm) ** 2
    r2 = yy[:, None] + xx[None, :]
    return (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))).astype(dtype, copy=False)


@dataclass(frozen=True)
class ProfileGain:
    """A lens profile's gain map, evaluated window by window (:func:`profile_gain`).

    `frame_shape` [frame px], `k1`-`k3`, `center` (y, x) [frame px], `norm_radius`
    (r = 1) [frame px] and `scale` as in :func:`profile_gain`; `source` says what the
    correction is in one line; `rel_sd` is 0 (lensfun gives no uncertainty).
    """

    frame_shape: tuple
    k1: float
    k2: float = 0.0
    k3: float = 0.0
    center: tuple | None = None
    norm_radius: float | None = None
    scale: int = 1
    source: str = "lens profile"
    rel_sd: float = 0.0

    def __post_init__(self):  # lensfun's defaults: the frame centre and half diagonal
        h, w = self.frame_shape
        c = ((h - 1) / 2.0, (w - 1) / 2.0) if self.center is None else self.center
        object.__setattr__(self, "center", tuple(float(v) for v in c))
        object.__setattr__(self, "norm_radius", self.norm_radius or math.hypot(h - 1, w - 1) / 2)

    @property
    def shape(self):
        """Shape of the data frame the gain covers (rows, columns). [data px]"""
        return (-(-self.frame_shape[0] // self.scale), -(-self.frame_shape[1] // self.scale))

    @property
    def max_radius(self):
        """Normalised radius of the frame corner farthest from the axis."""
        (h, w), (cy, cx) = self.frame_shape, self.center
        return max(math.hypot(y - cy, x - cx) for y in (0, h - 1) for x in (0, w - 1)) \
            / self.norm_radius

    def window(self, y0, y1, x0, x1):
        """(y1 - y0, x1 - x0) float32 gain of a data window."""
        return profile_gain(self.frame_shape, self.k1, self.k2, self.k3, center=self.center,
                            norm_radius=self.norm_radius, window=(y0, y1, x0, x1),
                            scale=self.scale)

    def full(self):
        """The gain of the whole data frame."""
        return self.window(0, self.shape[0], 0, self.shape[1])


def _lensfunpy():
    try:
        import lensfunpy  # lazy: optional extra, only lens-profile look-ups need it
    except ImportError:
        raise ImportError('lens profiles need lensfunpy: pip install "sunangle[lenses]"') from None
    return lensfunpy


@functools.lru_cache(maxsize=1)
def _database():
    """lensfun's database as bundled with lensfunpy (read once: about 0.2 s)."""
    return _lensfunpy().Database()


def _norm_name(text):  # lens names compared without case, spaces and dashes
    return re.sub(r"[^a-z0-9./]", "", str(text).lower())


def _find_lens(db, camera, lens_make, lens_model):
    """lensfun's best match for the camera, else by normalised name (adapted, unknown body).

    No loose search: it matches unrelated lenses (an EF 24-105 for an EF-S 18-55). No
    lens name: the camera's only lens (a compact's fixed lens), else none.
    """
    found = db.find_lenses(camera, lens_make, lens_model) if camera is not None else []
    if not lens_model:
        return found[0] if len(found) == 1 else None
    if found:
        return found[0]
    want = _norm_name(lens_model)
    maker = _norm_name(lens_make) if lens_make else None
    exact, partial = [], []
    for lens in (x for x in db.lenses if not maker or _norm_name(x.maker).startswith(maker[:5])):
        name = _norm_name(lens.model)
        if name in (want, _norm_name(f"{lens.maker} {lens_model}")):
            exact.append(lens)
        elif want in name:
            partial.append(lens)
    pick = exact or (partial if len(partial) == 1 else [])
    return pick[0] if pick else None


def lensfun_profile(make, model, lens_model, focal_mm, aperture, distance_m, shape,
                    crop_factor=None, *, lens_make=None, scale=1, database=None):
    """The photo's lens profile from lensfun's database, or LookupError saying why not.

    Parameters
    ----------
    make, model, lens_model, lens_make : str or None
        Camera and lens as EXIF names them (``Canon``, ``Canon EOS 600D``,
        ``EF-S18-55mm f/3.5-5.6 IS``).
    focal_mm, aperture, distance_m : float
        Focal length [mm], f-number, focus distance (None or inf: 1000 m) [m].
    shape : (int, int)
        The photo's sensor frame. [frame px]
    crop_factor : float, optional
        For a camera lensfun does not know (e.g. FocalLengthIn35mmFilm / FocalLength);
        the database's value wins for a known camera; default the calibration's.
    scale : int
        Frame pixels per data pixel of the data the gain will be applied to.
    database : lensfunpy.Database, optional
        Default: the one bundled with lensfunpy.

    Returns
    -------
    ProfileGain
        r = 1 at the calibration sensor's corner, as in lensfun:
        ``norm_radius = hypot(H - 1, W - 1) / 2 * crop / calibration_crop``.

    Raises
    ------
    LookupError
        Lens unknown, no vignetting data, focal length outside the lens's range, no
        aperture, or a frame larger than the calibration's (past r = 1.02).
    """
    lensfunpy = _lensfunpy()
    db = database if database is not None else _database()
    if not (focal_mm and focal_mm > 0) or not (aperture and aperture > 0):
        raise LookupError("a lens profile needs the photo's focal length and aperture")
    camera = (db.find_cameras(make, model) or [None])[0] if make and model else None
    lens = _find_lens(db, camera, lens_make, lens_model)
    if lens is None:
        what = repr(lens_model) if lens_model else f"of {model or 'the camera'} (none named)"
        raise LookupError(f"lens {what} is not in lensfun's database")
    if not lens.min_focal * 0.99 <= focal_mm <= lens.max_focal * 1.01:
        raise LookupError(f"{focal_mm:g} mm is outside {lens.model}'s range "
                          f"{lens.min_focal:g}-{lens.max_focal:g} mm")
    dist = 1000.0 if distance_m is None or not math.isfinite(distance_m) else float(distance_m)
    calib = lens.interpolate_vignetting(float(focal_mm), float(aperture), max(dist, 0.1))
    if calib is None or not lens.calib_vignetting or calib.model != lensfunpy.VignettingModel.PA:
        raise LookupError(f"lensfun has no 'pa' vignetting data for {lens.model}")
    crop = (camera.crop_factor if camera is not None else None) or crop_factor or lens.crop_factor
    h, w = shape
    size = min(h - 1, w - 1)
    # lensfun's lens centre offset is in units of half the short side (modifier.cpp)
    center = ((h - 1) / 2.0 + lens.center_y * size / 2.0,
              (w - 1) / 2.0 + lens.center_x * size / 2.0)
    norm = math.hypot(h - 1, w - 1) / 2.0 * crop / lens.crop_factor
    k1, k2, k3 = (float(t) for t in calib.terms[:3])
    src = (f"lensfun: {lens.maker} {lens.model} at {focal_mm:g} mm f/{aperture:g}, "
           f"{'inf' if dist >= 1000 else f'{dist:g} m'} (pa k1={k1:.4f} k2={k2:.4f} "
           f"k3={k3:.4f}; crop {crop:.3g}, calibrated at {lens.crop_factor:.3g})")
    gain = ProfileGain(tuple(shape), k1, k2, k3, center, norm, scale, src)
    if gain.max_radius > MAX_PROFILE_RADIUS:
        raise LookupError(f"{lens.model} was calibrated on a smaller sensor (crop "
                          f"{lens.crop_factor:.3g}) than this camera's ({crop:.3g}): its "
                          f"profile would be extrapolated to r = {gain.max_radius:.2f}")
    return gain


def lensfun_gain_for(make, model, lens_model, focal_mm, aperture, distance_m, shape,
                     crop_factor=None, *, lens_make=None, scale=1, database=None):
    """:func:`lensfun_profile`, or None when it finds no profile (ImportError stays)."""
    try:
        return lensfun_profile(make, model, lens_model, focal_mm, aperture, distance_m, shape,
                               crop_factor, lens_make=lens_make, scale=scale,
                               database=database)
    except LookupError:
        return None


# ------------------------------------------------------------- flat fields
@dataclass(frozen=True, eq=False)
class FlatGain:
    """A flat-field gain map: per CFA cell, local quadratic fits on a coarse grid.

    Attributes
    ----------
    shape : (int, int)
        Data shape of the flat (and of the photos it corrects). [data px]
    cfa_pattern : (n, m) uint8 ndarray
        Channel of each CFA cell (``[[0]]`` for single-channel data).
    smooth_px : float
        Gaussian sigma of the smoothing. [data px]
    rel_sd : float
        Relative sd of the smoothed gain at an interior point (worst channel; about
        twice that at the corners); per channel in `channel_rel_sd`, with the flat's
        median levels in `channel_level` [white = 1].
    """

    shape: tuple
    cfa_pattern: np.ndarray = field(repr=False)
    smooth_px: float
    rel_sd: float
    channel_rel_sd: dict
    channel_level: dict
    source: str
    # per cell (i, j): node rows, columns (cell-plane px) and local quadratics (6, ny, nx)
    cells: dict = field(repr=False, default_factory=dict)
    sigma: tuple = (1.0, 1.0)  # smoothing sigma in cell-plane px (rows, columns)

    def window(self, y0, y1, x0, x1):
        """(y1 - y0, x1 - x0) float32 gain of a data window (mean 1 per channel)."""
        n, m = self.cfa_pattern.shape
        out = np.empty((y1 - y0, x1 - x0), np.float32)
        for (i, j), (ny, nx, coef) in self.cells.items():
            oy, ox = (i - y0) % n, (j - x0) % m  # first window row/col of this cell
            rows = np.arange(y0 + oy, y1, n)
            cols = np.arange(x0 + ox, x1, m)
            if rows.size == 0 or cols.size == 0:
                continue
            out[oy::n, ox::m] = _eval_local(ny, nx, coef, self.sigma, (rows - i) // n,
                                            (cols - j) // m)
        return out

    def full(self):
        """The gain of the whole frame (slow on large frames: prefer windows)."""
        return self.window(0, self.shape[0], 0, self.shape[1])


def _bilinear_index(q, nodes):
    """Lower and upper node index and the upper node's weight for positions `q` (clamped)."""
    f = np.interp(q, nodes, np.arange(nodes.size, dtype=np.float64))
    i0 = np.minimum(np.floor(f).astype(np.int64), max(nodes.size - 2, 0))
    i1 = np.minimum(i0 + 1, nodes.size - 1)
    return i0, i1, np.clip(f - i0, 0.0, 1.0)


def _eval_local(rows, cols, coef, sigma, prow, pcol):
    """Blend the local quadratics of the 4 nodes around each plane pixel (bilinear weights);
    beyond the outermost nodes the edge node's quadratic extrapolates."""
    prow, pcol = prow.astype(np.float64), pcol.astype(np.float64)
    r0, r1, ty = _bilinear_index(prow, rows)
    c0, c1, tx = _bilinear_index(pcol, cols)
    out = np.zeros((prow.size, pcol.size))
    for ri, wy in ((r0, 1.0 - ty), (r1, ty)):
        dy = ((prow - rows[ri]) / sigma[0])[:, None]
        for ci, wx in ((c0, 1.0 - tx), (c1, tx)):
            dx = ((pcol - cols[ci]) / sigma[1])[None, :]
            c = [coef[k][np.ix_(ri, ci)] for k in range(6)]
            val = c[0] + c[1] * dy + c[2] * dx + c[3] * dy * dy + c[4] * dy * dx + c[5] * dx * dx
            out += (wy[:, None] * wx[None, :]) * val
    return out


def _block_sums(a, b):
    """Sums of `a` over b x b blocks (the last row/column of blocks may be partial)."""
    rows = np.add.reduceat(a, np.arange(0, a.shape[0], b), axis=0)
    return np.add.reduceat(rows, np.arange(0, a.shape[1], b), axis=1)


def _midpoints(length, b):
    """Positions sampling pixels 0..length-1 evenly (midpoint rule, about 4 per block)."""
    k = max(1, -(-4 * length // b))
    return (np.arange(k) + 0.5) * (length / k) - 0.5


#: exponents (p, q) of dy^p dx^q of the local quadratic's terms
_TERMS = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))


def _local_quadratics(mean, weight, rows, cols, sigma):
    """Gaussian-weighted local quadratic fit at every node: (6, ny, nx) coefficients.

    Degree 2, not a blur: exact for a quadratic gain, so neither the smoothing nor
    the frame's edges bias an r^2 fall-off. Moments are correlations with kernels
    d^p exp(-d^2 / 2) in the node's own frame (d = offset / sigma, sigma in plane px):
    well-conditioned 6x6 systems.
    """
    from scipy import ndimage  # lazy: scipy submodule, only flat fields need it

    def kernels(step, sig):
        d = np.arange(-math.ceil(3.0 * sig / step), math.ceil(3.0 * sig / step) + 1) * step / sig
        return [np.exp(-0.5 * d * d) * d ** p for p in range(5)]

    ky, kx = kernels(rows[1] - rows[0] if rows.size > 1 else 1.0, sigma[0]), \
        kernels(cols[1] - cols[0] if cols.size > 1 else 1.0, sigma[1])

    def moment(a, p, q):
        t = ndimage.correlate1d(a, ky[p], axis=0, mode="constant", cval=0.0)
        return ndimage.correlate1d(t, kx[q], axis=1, mode="constant", cval=0.0)

    wm = {(p, q): moment(weight, p, q) for p in range(5) for q in range(5) if p + q <= 4}
    A = np.stack([np.stack([wm[(a[0] + b[0], a[1] + b[1])] for b in _TERMS], -1)
                  for a in _TERMS], -2)
    rhs = np.stack([moment(weight * mean, p, q) for p, q in _TERMS], -1)[..., None]
    scale = np.sqrt(np.einsum("...ii->...i", A))  # equilibrate: unit diagonal
    scale[scale == 0] = 1.0
    As = A / (scale[..., :, None] * scale[..., None, :])
    rs = rhs / scale[..., None]
    try:
        sol = np.linalg.solve(As, rs)[..., 0] / scale
    except np.linalg.LinAlgError:  # a grid too small for a quadratic somewhere: least norm
        sol = (np.linalg.pinv(As, rcond=1e-10) @ rs)[..., 0] / scale
    return np.moveaxis(sol, -1, 0)


def _check_flat_shape(arr, pattern, expected_shape, expected_cfa):
    if arr.ndim != 2 or arr.size == 0:
        raise InputValueError(f"the flat frame must be a 2-D image, got shape {arr.shape}")
    if expected_shape is not None and tuple(arr.shape) != tuple(expected_shape):
        raise InputValueError(f"the flat frame is {arr.shape[1]}x{arr.shape[0]} px, the photo "
                              f"{expected_shape[1]}x{expected_shape[0]}: same camera, same mode")
    if expected_cfa is not None and not np.array_equal(np.asarray(expected_cfa), pattern):
        raise InputValueError(f"the flat frame's CFA {pattern.tolist()} is not the photo's "
                              f"{np.asarray(expected_cfa).tolist()}: same camera and mode needed")


def _cell_plane(arr, i, j, n, m, black, white, saturation, saturated):
    """Normalised values and validity of one CFA cell's sub-image."""
    raw = arr[i::n, j::m]
    v = (raw.astype(np.float64) - black[i, j]) / (white[i, j] - black[i, j])
    bad = ~np.isfinite(v)
    bad |= raw >= saturation[i, j]
    if saturated is not None:
        bad |= np.asarray(saturated, bool)[i::n, j::m]
    return v, ~bad


def _rel_noise(v, ok):
    """Per-pixel relative noise of a plane from horizontal neighbour differences (robust MAD),
    read on at most about 256 evenly spaced rows."""
    step = max(1, v.shape[0] // 256)
    v, ok = v[::step], ok[::step]
    both = ok[:, 1:] & ok[:, :-1]
    a, b = v[:, 1:][both], v[:, :-1][both]
    mean = 0.5 * (a + b)
    keep = mean > 0
    if keep.sum() < 16:
        return math.nan
    d = (a - b)[keep] / mean[keep]
    return float(_MAD_TO_SD * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def _cell_fit(v, ok, b, sigma):
    """Block means of one cell plane and their local quadratic fit: (rows, cols, coef).

    Only whole blocks enter (the moments assume evenly spaced nodes); the edge nodes'
    fits cover the strip of fewer than `b` pixels left at the far edges.
    """
    b = max(1, min(b, v.shape[0], v.shape[1]))
    hy, hx = (v.shape[0] // b) * b, (v.shape[1] // b) * b
    v, ok = v[:hy, :hx], ok[:hy, :hx]
    w = _block_sums(ok.astype(np.float64), b)
    s = _block_sums(np.where(ok, v, 0.0), b)
    mean = s / np.where(w > 0, w, 1.0)
    rows, cols = np.arange(hy // b) * b + 0.5 * (b - 1), np.arange(hx // b) * b + 0.5 * (b - 1)
    coef = _local_quadratics(mean, w, rows, cols, sigma)
    # a block's mean exceeds the value at its centre by the curvature times the
    # block's variance of position, (b^2 - 1) / 12 per axis: take it off
    var = (b * b - 1) / 12.0
    coef[0] -= coef[3] * var / sigma[0] ** 2 + coef[5] * var / sigma[1] ** 2
    return rows, cols, coef


def flat_gain_map(flat, cfa_pattern=None, black=0.0, white=1.0, *, smooth_px=None,
                  saturation=None, saturated=None, expected_shape=None, expected_cfa=None,
                  min_level=0.02, max_rel_sd=0.005, max_clipped_fraction=1e-4, source=None):
    """A smooth, per-CFA-cell gain map from a flat-field frame, normalised to mean 1 per channel.

    Each CFA cell's sub-image is averaged in blocks of sigma / 2 and fitted by a
    Gaussian-weighted local quadratic (exact for an r^2 fall-off, edges included),
    then scaled so that every channel's gain averages 1 over the frame (only gain
    ratios enter a lit/shadow ratio).

    Parameters
    ----------
    flat : (M, N) array_like
        Raw counts of a mosaic, or values (then black 0, white 1).
    cfa_pattern : (n, m) array_like of int, optional
        Channel of each CFA cell; None for single-channel data (RGB/half/linear modes).
    black, white, saturation : float or (n, m) array_like
        Black, white and clipping level (default `white`) of each cell. [DN]
    smooth_px : float, optional
        Gaussian sigma; default ``max(4 * period, min(M, N) / 50)``: dust shadows (tens
        of pixels) are smoothed out, vignetting kept. [data px]
    saturated : (M, N) bool array_like, optional
        Pixels known clipped (as ``LinearImage.saturated``).
    expected_shape, expected_cfa : optional
        The photo's data shape and CFA pattern: the flat must match them.
    min_level, max_rel_sd, max_clipped_fraction : float
        Limits: median level of every channel [white = 1], relative sd of the smoothed
        gain, fraction of clipped pixels (left out of the fit).
    source : str, optional
        Name of the flat for :attr:`FlatGain.source`.

    Returns
    -------
    FlatGain
        Raises InputValueError (a ValueError) with a one-line reason for a flat of the
        wrong size or CFA, clipped, too dark, too noisy or nearly black in parts.
    """
    arr = np.asarray(flat)
    pattern = np.asarray([[0]] if cfa_pattern is None else cfa_pattern, dtype=np.uint8)
    _check_flat_shape(arr, pattern, expected_shape, expected_cfa)
    n, m = pattern.shape
    tiles = [np.broadcast_to(np.asarray(x, np.float64), (n, m))
             for x in (black, white, white if saturation is None else saturation)]
    if np.any(tiles[1] <= tiles[0]):
        raise InputValueError("the flat frame's white level is not above its black level")
    if smooth_px is None:
        smooth_px = max(4.0 * max(n, m), min(arr.shape) / 50.0)
    sigma = (float(smooth_px) / n, float(smooth_px) / m)  # in cell-plane pixels
    b = max(1, int(round(min(sigma) / 2.0)))  # blocks of sigma / 2: 13-tap kernels
    cells, stats = {}, {}
    for i, j in np.ndindex(n, m):
        c = int(pattern[i, j])
        v, ok = _cell_plane(arr, i, j, n, m, *tiles, saturated)
        level = _check_flat_cell(v, ok, c, min_level, max_clipped_fraction)
        rows, cols, coef = _cell_fit(v, ok, b, sigma)
        cells[(i, j)] = (rows, cols, coef)
        # the fitted gain on a grid over the whole cell plane (edges included)
        fit = _eval_local(rows, cols, coef, sigma, _midpoints(v.shape[0], b),
                          _midpoints(v.shape[1], b))
        st = stats.setdefault(c, {"sum": 0.0, "n": 0.0, "noise": [], "level": [], "min": []})
        st["sum"] += float(fit.mean()) * v.size
        st["n"] += v.size
        st["noise"].append(_rel_noise(v, ok))
        st["level"].append(level)
        st["min"].append(float(fit.min()))
    return _finish_flat(arr.shape, pattern, cells, stats, float(smooth_px), sigma,
                        max_rel_sd, source)


def _check_flat_cell(v, ok, channel, min_level, max_clipped_fraction):
    clipped = 1.0 - ok.mean()
    if clipped > max_clipped_fraction:
        raise InputValueError(f"the flat frame clipped in {100 * clipped:.2g}% of channel "
                              f"{channel}'s pixels: expose it darker (30-70% of white)")
    level = float(np.median(v[::8][ok[::8]])) if ok[::8].any() else 0.0
    if level < min_level:
        raise InputValueError(f"the flat frame is too dark: channel {channel} at "
                              f"{100 * level:.2g}% of white (at least {100 * min_level:g}% "
                              "needed; 30-70% is best)")
    return level


def _finish_flat(shape, pattern, cells, stats, smooth_px, sigma, max_rel_sd, source):
    """Normalise each channel to mean 1, estimate the smoothed gain's noise, check it."""
    norm = {c: st["sum"] / st["n"] for c, st in stats.items()}
    for (i, j), (rows, cols, coef) in cells.items():
        cells[(i, j)] = (rows, cols, coef / norm[int(pattern[i, j])])
    # a Gaussian-weighted local quadratic's intercept has the variance of a mean of
    # 4 pi sy sx / 2.5 pixels (its equivalent kernel phi(u) phi(v) (2 - (u^2 + v^2) / 2))
    eff = math.sqrt(4.0 * math.pi * sigma[0] * sigma[1] / 2.5)
    rel = {c: max(st["noise"]) / eff for c, st in stats.items()}
    worst = min(min(st["min"]) / norm[c] for c, st in stats.items())
    if worst < 0.05:
        raise InputValueError(f"parts of the flat frame are nearly black (gain {worst:.2g} of "
                              "the mean): not a flat field of this lens")
    if not all(math.isfinite(r) for r in rel.values()) or max(rel.values()) > max_rel_sd:
        raise InputValueError(f"the flat frame is too noisy: its smoothed gain varies by "
                              f"{100 * max(rel.values()):.2g}% (at most {100 * max_rel_sd:g}%); "
                              "average several flats or smooth more")
    levels = {c: float(np.median(st["level"])) for c, st in stats.items()}
    src = (f"flat field{' ' + source if source else ''} (smoothed {smooth_px:g} px, "
           f"gain noise {100 * max(rel.values()):.2g}%)")
    return FlatGain(tuple(shape), pattern, smooth_px, max(rel.values()), rel, levels, src, cells,
                    sigma)


# ------------------------------------------------------- applying the gain
def correct_values(values, gain):
    """``values / gain`` (float32): a window's values corrected, for per-pixel estimators."""
    return np.divide(values, gain, dtype=np.float32)


def tile_mean_gain(gain, tile, channels=None, n_channels=1, use=None):
    """Mean gain per channel and tile of a window: (C, G) float64.

    Parameters
    ----------
    gain : (h, w) ndarray
        The window's gain (``gain_map.window(y0, y1, x0, x1)``).
    tile : int
        Tile size; tiles from the window's origin, row-major, the last row and column
        partial, as in :func:`estimator.measure.tiles.window_tile_sums`. [data px]
    channels : (h, w) uint8 ndarray, optional
        CFA channel of each pixel (None: one channel); `n_channels` channels.
    use : (h, w) bool ndarray, optional
        Pixels that enter the sums (in the region, unclipped); default all. Tiles
        without a pixel of a channel get 1.
    """
    h, w = gain.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    G = nty * ntx
    tid = (np.arange(h) // tile)[:, None] * ntx + (np.arange(w) // tile)[None, :]
    idx = tid if channels is None else channels.astype(np.int64) * G + tid
    g = gain.astype(np.float64)
    if use is not None:
        idx, g = idx[use], g[use]
    sums = np.bincount(idx.ravel(), weights=g.ravel(), minlength=n_channels * G)
    cnt = np.bincount(idx.ravel(), minlength=n_channels * G)
    out = np.ones(n_channels * G)
    np.divide(sums, cnt, out=out, where=cnt > 0)
    return out.reshape(n_channels, G)


def correct_tile_sums(sums, gain, tile, channels=None, use=None):
    """(C, G) per-tile sums corrected for vignetting: ``sums / mean(g)`` per tile and channel.

    With ``v = g * s`` a tile's ``sum(v) / mean(g)`` is ``sum(s)`` exactly when the
    scene s is uniform within the tile, and off by the within-tile covariance of s
    and g otherwise (second order: a scene edge across a tile on a gain gradient).
    So the integer fast path (:meth:`LinearImage.raw_tile_sums`) stays; the generic
    path can divide each pixel (:func:`correct_values`). Counts do not change.
    `gain`, `tile`, `channels`, `use` as in :func:`tile_mean_gain`.
    """
    sums = np.asarray(sums, np.float64)
    return sums / tile_mean_gain(gain, tile, channels, sums.shape[0], use)
