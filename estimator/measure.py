"""Lit/shadow ratio estimators, their uncertainty, and the checks that flag failure.

Every estimator works per CFA channel (mosaic data) and combines the channel
log-ratios with inverse-variance weights. Uncertainty is cluster-robust: the
pixels of each region are grouped in square tiles (16 px by default) and the
variance comes from how the tiles scatter, so spatially correlated texture
and noise are counted honestly (a block bootstrap's answer, without the
resampling). Intervals use Student's t with (tiles - 1) degrees of freedom.

Methods
-------
``mean``
    Ratio of means. Fastest; on Bayer mosaics with rectangular regions it
    reads the raw counts directly (no float copy of the frame).
``median``
    Ratio of medians; robust to outliers (specular spots, dirt). Its interval
    uses the median's influence function with a density estimate at the median.
``edge``
    Boundary-paired: each lit tile next to the shadow is paired with its
    nearest shadow tile and the mean of the per-pair log-ratios is used, which
    cancels albedo variation on scales larger than a tile (mixed materials).
``fit``
    Least-squares fit of tile log means with a smooth illumination surface
    (constant, planar or quadratic, chosen by BIC; see
    :mod:`estimator.illumination`): recovers the ratio under vignetting or a
    sky gradient, and is the constant model when the scene is flat.

References
----------
.. [1] W. G. Cochran, *Sampling Techniques*, 3rd ed., Wiley, 1977, sec. 6.4
   (variance of a ratio estimator) and ch. 9 (cluster sampling).
.. [2] R. R. Wilcox, *Introduction to Robust Estimation and Hypothesis
   Testing*, 4th ed., Academic Press, 2017, doi:10.1016/C2010-0-67044-1,
   sec. 3.5 (standard error of the median).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._stats import BlockIndex
from ._stats import blocked_var as _blocked_var
from ._stats import blocked_var_rows
from ._stats import t_quantile as _t_quantile
from .errors import RegionError

__all__ = ["METHODS", "Flag", "ChannelRatio", "RatioMeasurement", "TileStats",
           "region_tile_stats", "measure_ratio"]

METHODS = ("mean", "median", "edge", "fit")

#: Smallest region (pixels) and tile count below which `few_pixels` is raised.
MIN_PIXELS = 400
MIN_TILES = 10
#: Per-pixel SNR of the shadow below which `low_snr` is raised.
MIN_SHADOW_SNR = 10.0
#: p-value below which per-channel ratios are said to disagree.
CHANNEL_P_VALUE = 1e-3


@dataclass(frozen=True)
class Flag:
    """A machine-readable warning with a sentence for people."""

    name: str
    message: str

    def to_dict(self):
        return {"name": self.name, "message": self.message}


@dataclass(frozen=True)
class ChannelRatio:
    """Ratio measured in one CFA channel. [unitless]"""

    channel: str
    ratio: float
    ratio_ci: tuple
    n_lit: int
    n_shadow: int
    lit_mean: float
    shadow_mean: float

    def to_dict(self):
        return {"channel": self.channel, "ratio": self.ratio, "ratio_ci": list(self.ratio_ci),
                "n_lit": self.n_lit, "n_shadow": self.n_shadow,
                "lit_mean": self.lit_mean, "shadow_mean": self.shadow_mean}


@dataclass(frozen=True)
class RatioMeasurement:
    """Lit/shadow ratio with its interval, per-channel values and flags.

    Attributes
    ----------
    ratio : float
        Combined lit/shadow ratio. [unitless]
    ratio_ci : (float, float)
        Confidence interval (``confidence``) of the ratio.
    method : str
    channels : tuple of ChannelRatio
    flags : tuple of Flag
    n_lit, n_shadow : int
        Pixels used (saturated pixels left out).
    n_lit_saturated, n_shadow_saturated : int
        Pixels left out because they clipped.
    shadow_snr : float
        Per-pixel signal-to-noise ratio of the shadow region.
    lit_level, shadow_level : float
        Mean values (1.0 = white level).
    n_tiles : int
        Independent tiles behind the interval.
    """

    ratio: float
    ratio_ci: tuple
    method: str
    confidence: float
    channels: tuple
    flags: tuple
    n_lit: int
    n_shadow: int
    n_lit_saturated: int
    n_shadow_saturated: int
    shadow_snr: float
    lit_level: float
    shadow_level: float
    n_tiles: int
    log_ratio_se: float
    texture_lit: float = 0.0
    texture_shadow: float = 0.0
    illumination: object = None  # IlluminationFit or None

    @property
    def flag_names(self):
        return [f.name for f in self.flags]

    def to_dict(self):
        return {
            "ratio": self.ratio, "ratio_ci": list(self.ratio_ci), "method": self.method,
            "confidence": self.confidence,
            "channels": [c.to_dict() for c in self.channels],
            "flags": self.flag_names, "flag_messages": [f.message for f in self.flags],
            "n_lit": self.n_lit, "n_shadow": self.n_shadow,
            "n_lit_saturated": self.n_lit_saturated,
            "n_shadow_saturated": self.n_shadow_saturated,
            "shadow_snr": self.shadow_snr, "lit_level": self.lit_level,
            "shadow_level": self.shadow_level, "n_tiles": self.n_tiles,
            "log_ratio_se": self.log_ratio_se,
            "texture_lit": self.texture_lit, "texture_shadow": self.texture_shadow,
            "image_model": self.illumination.surface if self.illumination else None,
            "image_model_delta_bic": self.illumination.delta_bic if self.illumination else None,
        }


# ================================================================ tile stats
@dataclass(frozen=True)
class TileStats:
    """Per-channel sums and counts of a region's unsaturated pixels, by tile.

    Attributes
    ----------
    sums, counts : (C, G) float64 ndarray
        Sum of values and number of pixels of channel c in tile g.
    centers : (G, 2) float64 ndarray
        Tile centres (y, x) in data pixels.
    n_saturated : int
    noise_rel : float
        Per-pixel noise over mean level (from same-channel neighbour differences).
    """

    sums: np.ndarray = field(repr=False)
    counts: np.ndarray = field(repr=False)
    centers: np.ndarray = field(repr=False)
    n_saturated: int
    noise_sigma: float
    channel_names: tuple

    @property
    def n_pixels(self):
        return int(self.counts.sum())


def _fast_rect_sums(image, wm, tile, per_tile_saturation=False):
    """Tile sums straight from raw Bayer counts for a full rectangle (no float frame copy)."""
    counts = image._counts
    y0, y1, x0, x1 = wm.y0, wm.y1, wm.x0, wm.x1
    win = counts[y0:y1, x0:x1]
    h, w = win.shape
    half = tile // 2
    nty, ntx = -(-h // tile), -(-w // tile)
    sat_tile = image._saturation_tile
    if image._max_count is not None and image._max_count < sat_tile.min():
        saturated = False  # nothing in the frame clipped (known from the decode)
    else:
        saturated = bool(win.max() >= sat_tile.min())

    def cell_sums(arr, dtype):
        """(nty, 2, ntx, 2) sums per tile and CFA cell, without copying the window."""
        hc = (h // tile) * tile
        parts = []
        if hc:
            a = arr[:hc].reshape(hc // tile, half, 2, w)
            acc = a[:, 0].astype(dtype)
            for i in range(1, half):  # row adds: contiguous, vectorised, no temporaries
                acc += a[:, i]
            parts.append(acc)
        if h > hc:  # the last, partial row of tiles: pad only that strip
            rem = np.zeros((tile, w), arr.dtype)
            rem[: h - hc] = arr[hc:]
            parts.append(rem.reshape(1, half, 2, w).sum(axis=1, dtype=dtype))
        rows = parts[0] if len(parts) == 1 else np.concatenate(parts)  # (nty, 2, w), small
        if ntx * tile > w:
            rows = np.pad(rows, ((0, 0), (0, 0), (0, ntx * tile - w)))
        cols = rows.reshape(nty, 2, ntx, half, 2)
        out = cols[:, :, :, 0, :].astype(dtype)
        for i in range(1, half):  # a loop of adds is 3x faster than sum(axis=3) here
            out += cols[:, :, :, i, :]
        return out

    def parity_counts(length, n_tiles):
        # pixels of each parity (0, 1) in each tile along one axis
        idx = np.arange(length)
        return np.stack([np.bincount(idx[p::2] // tile, minlength=n_tiles) for p in (0, 1)], 1)

    sums = cell_sums(win, np.uint32 if tile <= 32 else np.uint64).astype(np.float64)
    ry, rx = parity_counts(h, nty), parity_counts(w, ntx)
    n = (ry[:, :, None, None] * rx[None, None, :, :]).astype(np.float64)
    n_sat = 0
    sat_by_tile = np.zeros(nty * ntx, np.int64)
    if saturated:
        satm = image._clipped(win, y0, x0)
        n_sat = int(np.count_nonzero(satm))
        sums -= cell_sums(np.where(satm, win, 0), np.uint64).astype(np.float64)
        sat_cells = cell_sums(satm.astype(np.uint8), np.uint32).astype(np.float64)
        n -= sat_cells
        sat_by_tile = sat_cells.sum(axis=(1, 3)).ravel().astype(np.int64)
    # normalise per cell: (sum - black*n) / (white - black)
    C = len(image.channel_names)
    out_s = np.zeros((C, nty * ntx))
    out_n = np.zeros((C, nty * ntx))
    for p in range(2):
        for q in range(2):
            c = int(image.cfa_pattern[(y0 + p) % 2, (x0 + q) % 2])
            b = float(image._black_tile[(y0 + p) % 2, (x0 + q) % 2])
            inv = float(image._range_tile[(y0 + p) % 2, (x0 + q) % 2])
            s, k = sums[:, p, :, q].ravel(), n[:, p, :, q].ravel()
            out_s[c] += (s - b * k) * inv
            out_n[c] += k
    ty, tx = np.mgrid[0:nty, 0:ntx]
    centers = np.stack([y0 + (ty.ravel() + 0.5) * tile, x0 + (tx.ravel() + 0.5) * tile], axis=1)
    return out_s, out_n, centers, (sat_by_tile if per_tile_saturation else n_sat)


def _generic_sums(image, wm, tile, per_tile_saturation=False):
    vals, sat, chans = image.window(wm.y0, wm.y1, wm.x0, wm.x1)
    use = wm.mask & ~sat
    n_sat = int(np.count_nonzero(wm.mask & sat))
    h, w = vals.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    ys, xs = np.nonzero(use)
    tid = (ys // tile) * ntx + xs // tile
    v = vals[ys, xs].astype(np.float64)
    C = len(image.channel_names)
    ch = chans[ys, xs] if chans is not None else np.zeros(ys.size, np.uint8)
    G = nty * ntx
    idx = ch.astype(np.int64) * G + tid
    sums = np.bincount(idx, weights=v, minlength=C * G).reshape(C, G)
    cnt = np.bincount(idx, minlength=C * G).reshape(C, G).astype(np.float64)
    ty, tx = np.mgrid[0:nty, 0:ntx]
    centers = np.stack([wm.y0 + (ty.ravel() + 0.5) * tile, wm.x0 + (tx.ravel() + 0.5) * tile],
                       axis=1)
    if per_tile_saturation:
        sy, sx = np.nonzero(wm.mask & sat)
        return sums, cnt, centers, np.bincount((sy // tile) * ntx + sx // tile, minlength=G)
    return sums, cnt, centers, n_sat


def _noise_sigma(image, wm, size=192):
    """Per-pixel noise from same-channel horizontal neighbour differences (robust MAD).

    Reads a central sub-window of at most size x size pixels.
    """
    if wm.is_solid:
        cy, cx = wm.mask.shape[0] // 2, wm.mask.shape[1] // 2
    else:  # the median row and column of the region (cheap on large masks)
        rows, cols = np.flatnonzero(wm.mask.any(axis=1)), np.flatnonzero(wm.mask.any(axis=0))
        cy, cx = int(np.median(rows)), int(np.median(cols))
    y0, x0 = max(0, cy - size // 2), max(0, cx - size // 2)
    y1, x1 = min(wm.mask.shape[0], y0 + size), min(wm.mask.shape[1], x0 + size)
    vals, sat, _ = image.window(wm.y0 + y0, wm.y0 + y1, wm.x0 + x0, wm.x0 + x1)
    m = wm.mask[y0:y1, x0:x1] & ~sat
    lag = image.cfa_pattern.shape[1] if image.is_mosaic else 1
    both = m[:, lag:] & m[:, :-lag]
    d = (vals[:, lag:] - vals[:, :-lag])[both]
    if d.size < 16:
        return float("nan")
    mad = np.median(np.abs(d - np.median(d)))
    return float(1.4826 * mad / math.sqrt(2.0))


def _raw_path_ok(image, wm, tile):
    """True when a region's tile sums can be read straight from raw Bayer counts."""
    return (image.is_mosaic and image._counts is not None and image.cfa_pattern.shape == (2, 2)
            and wm.is_solid and tile % 2 == 0)


def region_tile_stats_raw(image, wm, tile):
    """Per-channel (sums, counts) by tile, and saturated counts by tile, of a solid window."""
    fast = _raw_path_ok(image, wm, tile)
    sums, cnt, _, n_sat_tiles = (_fast_rect_sums if fast else _generic_sums)(
        image, wm, tile, per_tile_saturation=True)
    return sums, cnt, n_sat_tiles


def region_tile_stats(image, wm, tile=16):
    """Tile statistics of one region of a LinearImage (see :class:`TileStats`)."""
    fast = _raw_path_ok(image, wm, tile) and "data" not in image.__dict__
    sums, cnt, centers, n_sat = (_fast_rect_sums if fast else _generic_sums)(image, wm, tile)
    keep = cnt.sum(axis=0) > 0
    return TileStats(sums=sums[:, keep], counts=cnt[:, keep], centers=centers[keep],
                     n_saturated=n_sat, noise_sigma=_noise_sigma(image, wm),
                     channel_names=tuple(image.channel_names))


def _region_values(image, wm):
    """Unsaturated values of a region by channel, and their tile ids (for the median)."""
    vals, sat, chans = image.window(wm.y0, wm.y1, wm.x0, wm.x1)
    use = wm.mask & ~sat
    ys, xs = np.nonzero(use)
    v = vals[ys, xs]
    ch = chans[ys, xs] if chans is not None else np.zeros(ys.size, np.uint8)
    return v, ch, ys, xs


# ================================================================= helpers
def _mean_log_and_influence(sums, counts):
    """log of a region mean and each tile's influence on it."""
    S, N = sums.sum(), counts.sum()
    m = S / N
    if not m > 0:
        return float("nan"), np.zeros_like(sums), m
    return math.log(m), (sums - m * counts) / (m * N), m


def _combine(logs, variances):
    """Inverse-variance weights (equal weights where all variances vanish)."""
    logs, variances = np.asarray(logs), np.asarray(variances)
    if np.all(variances > 0) and np.all(np.isfinite(variances)):
        w = 1.0 / variances
    else:
        w = np.ones_like(logs)
    return w / w.sum()


# ================================================================= methods
def _pair_var(il, cl, is_, cs, tile, index=None):
    """Blocked variance of lit minus shadow influences, and the degrees of freedom."""
    il_idx, is_idx = index if index is not None else (None, None)
    vl, gl = _blocked_var(il, cl, tile, il_idx)
    vs, gs = _blocked_var(is_, cs, tile, is_idx)
    return vl + vs, min(gl, gs) - 1


def _method_mean(lit, shadow, tile):
    C = lit.sums.shape[0]
    index = (BlockIndex(lit.centers, tile), BlockIndex(shadow.centers, tile))
    chans = [c for c in range(C) if lit.counts[c].sum() > 0 and shadow.counts[c].sum() > 0]
    parts = [(_mean_log_and_influence(lit.sums[c], lit.counts[c]),
              _mean_log_and_influence(shadow.sums[c], shadow.counts[c])) for c in chans]
    # all channels' blocked variances in one pass per blocking level
    vl, gl = blocked_var_rows(np.array([p[0][1] for p in parts]), index[0])
    vs, gs = blocked_var_rows(np.array([p[1][1] for p in parts]), index[1])
    per = []
    for k, (c, ((ll, il, ml), (ls_, is_, ms))) in enumerate(zip(chans, parts)):
        per.append(dict(c=c, log=ll - ls_, var=float(vl[k] + vs[k]), il=il, is_=is_, ml=ml,
                        ms=ms, dof=int(min(gl[k], gs[k])) - 1))
    w = _combine([p["log"] for p in per], [p["var"] for p in per])
    log_r = float(sum(wi * p["log"] for wi, p in zip(w, per)))
    zl = sum(wi * p["il"] for wi, p in zip(w, per))
    zs = sum(wi * p["is_"] for wi, p in zip(w, per))
    var, dof = _pair_var(zl, lit.centers, zs, shadow.centers, tile, index)
    return log_r, var, dof, per


def _grouped_median(values, step):
    """Median of values quantised to `step`, interpolated within the median's bin.

    Raw counts are integers; a plain median of low-noise data snaps to whole
    DN and biases the ratio by up to 0.5 DN (measured: 3e-4 on the textbook
    sample, ten standard errors). The grouped-data median of a histogram
    removes that.
    """
    n = values.size
    m0 = float(np.partition(values, n // 2)[n // 2])
    if not step:
        return float(np.median(values))
    below = np.count_nonzero(values < m0 - step / 2)
    at = np.count_nonzero(np.abs(values - m0) <= step / 2)
    return m0 - step / 2 + (n / 2 - below) / max(at, 1) * step


def _median_log_and_influence(values, tiles, n_tiles, step=None):
    n = values.size
    m = _grouped_median(values, step)
    if not m > 0:
        return float("nan"), np.zeros(n_tiles), m
    # density at the median from a quantile spacing of half-width n^(-1/5)/2 [2]_
    d = min(0.25, 0.5 * n ** (-0.2))
    q0, q1 = np.quantile(values, [0.5 - d, 0.5 + d])
    f = 2.0 * d / (q1 - q0) if q1 > q0 else float("inf")
    sign = np.sign(values - m)
    infl = np.bincount(tiles, weights=sign, minlength=n_tiles) / (2.0 * f * n * m)
    return math.log(m), infl, m


def _method_median(image, lit_wm, shadow_wm, tile, C):
    per = []
    parts = []
    for wm in (lit_wm, shadow_wm):
        v, ch, ys, xs = _region_values(image, wm)
        ntx = -(-(wm.x1 - wm.x0) // tile)
        nty = -(-(wm.y1 - wm.y0) // tile)
        ids = np.arange(nty * ntx)
        centers = np.stack([wm.y0 + (ids // ntx + 0.5) * tile,
                            wm.x0 + (ids % ntx + 0.5) * tile], axis=1)
        parts.append((v, ch, (ys // tile) * ntx + xs // tile, nty * ntx, centers))
    (vl, cl, tl, gl, ctl), (vs, cs, ts, gs, cts) = parts
    used_l, used_s = np.bincount(tl, minlength=gl) > 0, np.bincount(ts, minlength=gs) > 0
    ctl, cts = ctl[used_l], cts[used_s]
    index = (BlockIndex(ctl, tile), BlockIndex(cts, tile))
    for c in range(C):
        a, b = cl == c, cs == c
        if not a.any() or not b.any():
            continue
        step = None
        if image.is_mosaic and image._range_tile is not None:
            step = float(image._range_tile[image.cfa_pattern == c][0])  # one DN
        ll, il, ml = _median_log_and_influence(vl[a], tl[a], gl, step)
        ls, is_, ms = _median_log_and_influence(vs[b], ts[b], gs, step)
        il, is_ = il[used_l], is_[used_s]
        var, dof = _pair_var(il, ctl, is_, cts, tile, index)
        per.append(dict(c=c, log=ll - ls, var=var, il=il, is_=is_, ml=ml, ms=ms, dof=dof))
    # equal weights: the median's variance estimates are too rough to weight by
    w = np.full(len(per), 1.0 / max(len(per), 1))
    log_r = float(sum(wi * p["log"] for wi, p in zip(w, per)))
    var, dof = _pair_var(sum(wi * p["il"] for wi, p in zip(w, per)), ctl,
                         sum(wi * p["is_"] for wi, p in zip(w, per)), cts, tile, index)
    return log_r, var, dof, per


def _method_edge(lit, shadow, tile):
    from scipy.spatial import cKDTree

    C = lit.sums.shape[0]
    full = tile * tile / max(C if C > 1 else 1, 1)
    # tiles at least three quarters full in every channel present (even precision)
    chans = [c for c in range(C) if lit.counts[c].sum() > 0 and shadow.counts[c].sum() > 0]
    okl = np.all([lit.counts[c] >= 0.75 * full for c in chans], axis=0)
    oks = np.all([shadow.counts[c] >= 0.75 * full for c in chans], axis=0)
    if okl.sum() < 3 or oks.sum() < 3:
        raise RegionError("edge method: the regions have too few full tiles; use --method mean")
    sh_idx = np.flatnonzero(oks)
    dist, near = cKDTree(shadow.centers[sh_idx]).query(lit.centers[okl])
    lit_idx = np.flatnonzero(okl)
    # the row of lit tiles facing the shadow; wider when a band keeps them apart (auto)
    reach = dist.min() + max(1.5 * tile, 0.25 * dist.min())
    pick = dist <= reach
    if pick.sum() < 3:
        raise RegionError("edge method: fewer than 3 tile pairs face each other across the "
                          "shadow edge; draw the regions on both sides of one edge or use "
                          "--method mean")
    li, si = lit_idx[pick], sh_idx[near[pick]]
    span = float(np.ptp(np.concatenate([lit.centers, shadow.centers]), axis=0).max()) + tile
    if dist.min() > max(8 * tile, 0.1 * span):  # far apart: they do not face one edge
        raise RegionError(f"edge method: the lit and shadow regions are {dist.min():.0f} px "
                          "apart; they must face each other across the shadow edge "
                          "(or use --method mean)")
    per = []
    pair_logs = []
    for c in chans:
        ml = lit.sums[c, li] / lit.counts[c, li]
        ms = shadow.sums[c, si] / shadow.counts[c, si]
        good = (ml > 0) & (ms > 0)
        lr = np.where(good, np.log(np.where(good, ml, 1) / np.where(good, ms, 1)), np.nan)
        pair_logs.append(lr)
    pair_logs = np.array(pair_logs)  # (C', P)
    valid = np.all(np.isfinite(pair_logs), axis=0)
    pair_logs = pair_logs[:, valid]
    si = si[valid]
    # the effective number of independent pairs is that of distinct shadow tiles
    uniq, inv = np.unique(si, return_inverse=True)
    if uniq.size < 5:
        raise RegionError(f"edge method: only {uniq.size} shadow tiles face the lit region across "
                          "the edge; draw longer regions along the edge or use --method mean")

    unit_centers = shadow.centers[uniq]

    def unit_means(x):
        # average pairs that share a shadow tile, so each unit is independent
        return np.bincount(inv, weights=x) / np.bincount(inv)

    unit_index = BlockIndex(unit_centers, tile)

    def mean_and_var(u):
        # blocked variance of the mean of the units (edge texture is correlated too)
        var, units = _blocked_var((u - u.mean()) / u.size, unit_centers, tile, unit_index)
        return float(u.mean()), var, units - 1

    for k, c in enumerate(chans):
        m, v, d = mean_and_var(unit_means(pair_logs[k]))
        per.append(dict(c=c, log=m, var=v,
                        ml=float(lit.sums[c, li].sum() / lit.counts[c, li].sum()),
                        ms=float(shadow.sums[c, si].sum() / shadow.counts[c, si].sum()),
                        dof=d))
    # equal channel weights: weights estimated from ~10 units would add variance the
    # interval cannot see (measured: coverage 88% instead of 95% with estimated weights)
    w = np.full(len(per), 1.0 / len(per))
    log_r, var, dof = mean_and_var(unit_means(np.sum(w[:, None] * pair_logs, axis=0)))
    return log_r, var, dof, per, len(li)


# ================================================================= public
def measure_ratio(image, lit, shadow, method="mean", *, tile=16, confidence=0.95,
                  sky_view_lit=1.0, sky_view_shadow=1.0, excluded_clipped=0, stats=None):
    """Measure the lit/shadow ratio of two regions of a linear image.

    Parameters
    ----------
    image : LinearImage
    lit, shadow : WindowMask
        Regions in data pixels (see :func:`estimator.regions.to_window_mask`).
    method : {'mean', 'median', 'edge'}
    tile : int
        Tile size for the cluster-robust interval (half of it for the edge
        method's pairs). [px]
    confidence : float
        Coverage of the interval.
    sky_view_lit, sky_view_shadow : float
        Only to decide whether the interval leaves room for "no sun".
    excluded_clipped : int
        Clipped pixels a region finder already left out (they bias the rest too).
    stats : (TileStats, TileStats), optional
        Precomputed lit and shadow tile statistics (from the region finder's
        block sums, with `tile` their block size); not used by the median.

    Returns
    -------
    RatioMeasurement

    Raises
    ------
    RegionError
        Empty regions (after leaving out clipped pixels), or a method that
        cannot work with these regions.
    """
    from .regions import check_disjoint

    if method not in METHODS:
        raise RegionError(f"unknown method {method!r}; use one of {', '.join(METHODS)}")
    if image.is_mosaic and tile % image.cfa_pattern.shape[0]:
        raise RegionError(f"tile size {tile} must be a multiple of the CFA period")
    check_disjoint(lit, shadow)
    if stats is not None:
        ls, ss = stats
    else:
        if method == "edge":
            # half-size tiles: twice the pairs along the edge, each closer to it
            period = image.cfa_pattern.shape[0] if image.is_mosaic else 1
            tile = max(2 * period, tile // 2)
        # the two regions in two threads: the numpy reductions release the GIL
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=2) as pool:
            lf = pool.submit(region_tile_stats, image, lit, tile)
            ss = region_tile_stats(image, shadow, tile)
            ls = lf.result()
    for name, st, wm in (("lit", ls, lit), ("shadow", ss, shadow)):
        if st.n_pixels == 0:
            raise RegionError(f"every pixel of the {name} region is saturated (clipped); "
                              "nothing is left to measure: choose another region or photo")
    C = len(image.channel_names)
    n_pairs = None
    from .illumination import coarsen, fit_illumination
    # the smooth-surface fit and the texture check need a few thousand tiles, not 40,000
    (ls_c, tile_lc), (ss_c, tile_sc) = coarsen(ls, tile), coarsen(ss, tile)
    illum = fit_illumination(ls_c, ss_c, image.shape)
    if method == "fit":
        if illum is None:
            raise RegionError("fit method: too few tiles to fit an illumination surface "
                              "(need 16 well-filled tiles); use larger regions or --method mean")
        log_r, var, dof = illum.log_ratio, illum.log_ratio_se ** 2, illum.dof
        per = []
        for c in range(C):
            if ls.counts[c].sum() == 0 or ss.counts[c].sum() == 0:
                continue
            fc = fit_illumination(ls_c, ss_c, image.shape, surface=illum.surface, channel=c)
            if fc is None:
                continue
            per.append(dict(c=c, log=fc.log_ratio, var=fc.log_ratio_se ** 2, dof=fc.dof,
                            ml=float(ls.sums[c].sum() / ls.counts[c].sum()),
                            ms=float(ss.sums[c].sum() / ss.counts[c].sum())))
    elif method == "mean":
        # sums are unchanged by merging tiles; the variance's smallest clusters become
        # the merged tiles (still >= 1500 of them, so the blocked variance stays sharp)
        if tile_lc == tile_sc:
            log_r, var, dof, per = _method_mean(ls_c, ss_c, tile_lc)
        else:
            log_r, var, dof, per = _method_mean(ls, ss, tile)
    elif method == "median":
        log_r, var, dof, per = _method_median(image, lit, shadow, tile, C)
    else:
        log_r, var, dof, per, n_pairs = _method_edge(ls, ss, tile)
    if not per or not math.isfinite(log_r):
        raise RegionError("the shadow region has no positive signal (all at or below the "
                          "black level): the photo is too dark to measure")
    se = math.sqrt(var) if var >= 0 else float("nan")
    tq = _t_quantile(confidence, dof)
    ratio = math.exp(log_r)
    ci = (math.exp(log_r - tq * se), math.exp(log_r + tq * se))

    channels = []
    for p in per:
        cse = math.sqrt(p["var"]) if p["var"] >= 0 else float("nan")
        cq = _t_quantile(confidence, p["dof"])
        c = p["c"]
        channels.append(ChannelRatio(
            channel=image.channel_names[c], ratio=math.exp(p["log"]),
            ratio_ci=(math.exp(p["log"] - cq * cse), math.exp(p["log"] + cq * cse)),
            n_lit=int(ls.counts[c].sum()), n_shadow=int(ss.counts[c].sum()),
            lit_mean=float(p["ml"]), shadow_mean=float(p["ms"])))

    lit_level = float(ls.sums.sum() / ls.counts.sum())
    shadow_level = float(ss.sums.sum() / ss.counts.sum())
    snr = shadow_level / ss.noise_sigma if ss.noise_sigma > 0 else float("inf")
    tex_l, tex_s = _texture(ls_c, tile), _texture(ss_c, tile)
    flags = _flags(image, ls, ss, lit, shadow, ratio, ci, per, snr, tex_l, tex_s,
                   sky_view_lit / sky_view_shadow, method, n_pairs, excluded_clipped)
    flags += _illumination_flags(illum, method, log_r, se)
    if method == "edge":
        # the edge pairs sit nearest the penumbra: check them against the region means
        m_log, m_var, _, _ = (_method_mean(ls_c, ss_c, tile_lc) if tile_lc == tile_sc
                              else _method_mean(ls, ss, tile))
        gap = log_r - m_log
        if abs(gap) > max(3 * math.sqrt(var + m_var), 0.02):
            flags.append(Flag("method_disagreement",
                              f"the edge pairs give {ratio:.4f} but the region means "
                              f"{math.exp(m_log):.4f}: the regions may reach into the penumbra "
                              "(the pairs are nearest it; then trust the means) or cover "
                              "different materials (then trust the pairs)"))
    return RatioMeasurement(
        ratio=ratio, ratio_ci=ci, method=method, confidence=confidence,
        channels=tuple(channels), flags=tuple(flags), n_lit=ls.n_pixels, n_shadow=ss.n_pixels,
        n_lit_saturated=ls.n_saturated, n_shadow_saturated=ss.n_saturated,
        shadow_snr=float(snr), lit_level=lit_level, shadow_level=shadow_level,
        n_tiles=int(min(ls.sums.shape[1], ss.sums.shape[1]) if n_pairs is None else dof + 1),
        log_ratio_se=se, texture_lit=tex_l, texture_shadow=tex_s, illumination=illum)


#: BIC difference above which the data "very strongly" ask for a gradient [Kass & Raftery].
GRADIENT_DELTA_BIC = 10.0
#: Smallest log-ratio change (0.5%) that the gradient and penumbra flags report.
MIN_EFFECT = 0.005
#: Smallest deviation of the edge tiles (2%) that the penumbra flag reports.
PENUMBRA_STEP = 0.02


def _illumination_flags(fit, method, log_r, se):
    if fit is None:
        return []
    flags = []
    if method != "fit" and fit.surface != "constant" and fit.delta_bic > GRADIENT_DELTA_BIC:
        shift = fit.log_ratio - log_r
        # against the fit's own error: the constant model's interval is widened by the
        # very gradient it ignores (the blocking reads it as correlated texture)
        if abs(shift) > max(3 * fit.log_ratio_se, MIN_EFFECT):
            flags.append(Flag("illumination_gradient",
                              f"the illumination varies smoothly across the regions (a {fit.surface} "
                              f"surface is preferred by BIC, delta {fit.delta_bic:.0f}); with it the "
                              f"ratio is {math.exp(fit.log_ratio):.4f}, not {math.exp(log_r):.4f} "
                              "(vignetting or a sky gradient): use --method fit"))
    el, es = fit.edge_residual_lit, fit.edge_residual_shadow
    # 2% at the edge tiles: texture correlated over several tiles makes the
    # residual's standard error optimistic, so demand a visible step as well
    if (el < -max(3 * fit.edge_residual_se_lit, PENUMBRA_STEP)
            or es > max(3 * fit.edge_residual_se_shadow, PENUMBRA_STEP)):
        flags.append(Flag("penumbra", f"the tiles nearest the shadow edge deviate (lit "
                          f"{100 * el:+.1f}%, shadow {100 * es:+.1f}% against the rest): the "
                          "regions reach into the penumbra; keep them further from the edge"))
    return flags


def _texture(st, tile):
    """Albedo spread between tiles: robust sd of log tile means less the noise share. [unitless]"""
    from .illumination import coarsen
    st, _ = coarsen(st, tile)  # a few thousand tiles tell the spread as well as 40,000
    n = st.counts.sum(axis=0)
    full = n >= 0.5 * n.max()
    if full.sum() < 4:
        return 0.0
    # channel-normalised tile means: divide each channel by its region mean
    chan_mean = st.sums.sum(axis=1) / np.maximum(st.counts.sum(axis=1), 1)
    ok = chan_mean > 0
    rel = (st.sums[ok] / chan_mean[ok, None]).sum(axis=0) / np.maximum(st.counts[ok].sum(axis=0), 1)
    rel = rel[full]
    rel = rel[rel > 0]
    if rel.size < 4:
        return 0.0
    lr = np.log(rel)
    s = 1.4826 * float(np.median(np.abs(lr - np.median(lr))))
    level = float(st.sums.sum() / st.counts.sum())
    noise = (st.noise_sigma / level) ** 2 / float(np.median(n[full])) if level > 0 else 0.0
    return math.sqrt(max(s * s - noise, 0.0))


def _flags(image, ls, ss, lit, shadow, ratio, ci, per, snr, tex_l, tex_s, no_sun, method,
           n_pairs, excluded_clipped):
    flags = []
    if image.approximate or not image.known_linear:
        how = ("decoded with the inverse sRGB curve, but camera tone curves are not sRGB"
               if image.approximate else "assumed linear on the user's word")
        flags.append(Flag("nonlinear", f"the source is display encoded or of unknown encoding "
                          f"({how}): the ratio may be badly wrong; measure the camera RAW"))
    for name, st in (("lit", ls), ("shadow", ss)):
        if st.n_saturated:
            tot = st.n_saturated + st.n_pixels
            flags.append(Flag("clipped", f"{st.n_saturated} of {tot} {name} pixels "
                              f"({100 * st.n_saturated / tot:.1f}%) are saturated and were left "
                              "out; the mean of the rest is biased low if the brightest "
                              "pixels were clipped: lower the exposure"))
    if excluded_clipped:
        flags.append(Flag("clipped", f"{excluded_clipped} clipped pixels next to the lit region "
                          "were left out by the region finder; the lit mean of the rest is "
                          "biased low if the brightest pixels clipped: lower the exposure"))
    if (min(ls.n_pixels, ss.n_pixels) < MIN_PIXELS
            or min(ls.sums.shape[1], ss.sums.shape[1]) < MIN_TILES):
        flags.append(Flag("few_pixels", f"only {ls.n_pixels} lit and {ss.n_pixels} shadow "
                          f"pixels in {min(ls.sums.shape[1], ss.sums.shape[1])} tiles; the "
                          "interval is unreliable: use larger regions"))
    if snr < MIN_SHADOW_SNR:
        flags.append(Flag("low_snr", f"the shadow's per-pixel signal-to-noise ratio is "
                          f"{snr:.1f} (< {MIN_SHADOW_SNR:g}): the shadow is near the noise "
                          "floor, where black-level errors bias the ratio; expose longer"))
    if len(per) > 1:
        logs = np.array([p["log"] for p in per])
        var = np.array([p["var"] for p in per])
        if np.all(var > 0) and np.all(np.isfinite(var)):
            w = 1 / var
            mean = np.sum(w * logs) / w.sum()
            chi2 = float(np.sum((logs - mean) ** 2 / var))
            from scipy import stats
            p_val = float(stats.chi2.sf(chi2, len(per) - 1))
            if p_val < CHANNEL_P_VALUE:
                vals = ", ".join(f"{image.channel_names[p['c']]} {math.exp(p['log']):.3f}"
                                 for p in per)
                flags.append(Flag("channel_disagreement",
                                  f"the channels disagree beyond their uncertainty ({vals}; "
                                  f"p = {p_val:.1e}); sun and sky differ in colour, so some "
                                  "spread is physical, but it can also mean mixed materials "
                                  "or a colour cast"))
    big, small = max(tex_l, tex_s), min(tex_l, tex_s)
    if big > 0.04 and big - small > max(0.03, 0.5 * big) and method != "edge":
        flags.append(Flag("mixed_materials", f"albedo varies {tex_l:.3f} (lit) vs "
                          f"{tex_s:.3f} (shadow) in log units between tiles: the regions may "
                          "cover different materials; use --method edge or redraw them on "
                          "one surface"))
    if ci[0] <= no_sun:
        flags.append(Flag("ratio_near_one", f"the ratio's interval reaches {ci[0]:.3f}, at "
                          f"or below the no-sun ratio {no_sun:.3g}: the data do not rule out "
                          "'no sun'; the solid angle's lower bound is 0"))
    return flags
