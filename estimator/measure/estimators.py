"""Lit/shadow ratio estimators: one function per method, and the registry that names them.

Every estimator takes an :class:`EstimatorInput` and returns an
:class:`Estimate`: the log ratio, its cluster-robust variance and degrees of
freedom, and the same per CFA channel. Uncertainty comes from how tiles of
the regions scatter (blocked, so spatially correlated texture counts; see
:mod:`estimator.stats.robust`).

Adding a method is one entry in :data:`METHODS`; the CLI, the pipeline, the
bench and the docs read the registry.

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
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import RegionError
from ..stats.nearest import bounding_box, nearest_within
from ..stats.robust import BlockIndex, blocked_var, blocked_var_rows, median
from ._parallel import both
from .illumination import fit_illumination
from .tiles import edge_strip_stats, fine_tile_box, region_tile_stats, region_values

__all__ = ["ChannelEstimate", "Estimate", "EstimatorInput", "Estimator", "METHODS",
           "register", "estimate_mean", "estimate_median", "estimate_edge", "estimate_fit"]


@dataclass(frozen=True)
class ChannelEstimate:
    """One CFA channel's log ratio. [unitless]"""

    channel: int
    log_ratio: float
    var: float
    dof: int
    lit_mean: float
    shadow_mean: float


@dataclass(frozen=True)
class Estimate:
    """What an estimator returns.

    Attributes
    ----------
    log_ratio, var : float
        log of the lit/shadow ratio and its variance. [unitless]
    dof : int
        Degrees of freedom of the interval.
    channels : tuple of ChannelEstimate
    n_units : int or None
        Independent units behind the interval when they are not the tiles
        (the edge method's pairs).
    """

    log_ratio: float
    var: float
    dof: int
    channels: tuple
    n_units: int | None = None


@dataclass(frozen=True)
class EstimatorInput:
    """Everything an estimator may read.

    Attributes
    ----------
    image : LinearImage
    lit, shadow : WindowMask
    lit_stats, shadow_stats : TileStats
        At `tile` px.
    tile : int
    lit_coarse, shadow_coarse : TileStats
        The same, merged to at most a few thousand tiles (:func:`estimator.measure.tiles.coarsen`).
    coarse_tiles : (int, int)
        Tile pitch of the coarse lit and shadow statistics. [px]
    illumination : IlluminationFit or None
        The BIC choice of surface on the coarse statistics.
    band : Band
        How channels combine into the measured value (:mod:`estimator.colour.bands`).
    edge_tile : int, optional
        The edge method's tile when the statistics are at a coarser `tile` (large
        regions): it then sums strips along the edge at this size itself.
    """

    image: object
    lit: object
    shadow: object
    lit_stats: object
    shadow_stats: object
    tile: int
    lit_coarse: object
    shadow_coarse: object
    coarse_tiles: tuple
    illumination: object
    band: object
    edge_tile: int | None = None


@dataclass(frozen=True)
class Estimator:
    """A registered method.

    Attributes
    ----------
    function : callable
        ``function(EstimatorInput) -> Estimate``.
    summary : str
        A few words for ``--help`` and the docs.
    edge_tiles : bool
        Uses half-size tiles (twice the pairs along the edge, each closer to it).
    reads_pixels : bool
        Needs the pixels, not only tile sums (the region finder's block sums cannot feed it).
    cancels_albedo : bool
        Insensitive to albedo changes between the regions: no `mixed_materials`
        flag, and it is checked against the region means instead.
    models_gradient : bool
        Models the illumination gradient itself: no `illumination_gradient` flag.
    """

    function: Callable
    summary: str
    edge_tiles: bool = False
    reads_pixels: bool = False
    cancels_albedo: bool = False
    models_gradient: bool = False

    def tile_size(self, tile, period):
        """Tile size this method measures with, from the default `tile` and the CFA period. [px]"""
        return max(2 * period, tile // 2) if self.edge_tiles else tile


# ================================================================= helpers
def _channels_present(lit, shadow):
    C = lit.sums.shape[0]
    return [c for c in range(C) if lit.counts[c].sum() > 0 and shadow.counts[c].sum() > 0]


def _mean_log_and_influence(sums, counts):
    """log of a region mean and each tile's influence on it."""
    S, N = sums.sum(), counts.sum()
    m = S / N
    if not m > 0:
        return float("nan"), np.zeros_like(sums), m
    return math.log(m), (sums - m * counts) / (m * N), m


def _inverse_variance_weights(variances):
    """Inverse-variance weights (equal weights where a variance vanishes or is infinite)."""
    variances = np.asarray(variances)
    if np.all(variances > 0) and np.all(np.isfinite(variances)):
        w = 1.0 / variances
    else:
        w = np.ones_like(variances)
    return w / w.sum()


def _band_log_and_influence(parts, band):
    """log of a region's band value ``Y = sum(beta_c m_c)`` and its tile influences.

    `parts` holds each channel's (log m_c, influences on log m_c, m_c); by the
    delta method ``d log Y = sum(beta_c m_c / Y d log m_c)``.
    """
    terms = [(band.weights[c], p) for c, p in parts if band.weights[c]]
    y = sum(b * p[2] for b, p in terms)
    if not terms or not y > 0:
        return float("nan"), np.zeros_like(parts[0][1][1]) if parts else np.zeros(0)
    return math.log(y), sum((b * p[2] / y) * p[1] for b, p in terms)


def _combine_channels(chans, lit_parts, shadow_parts, channel_weights, band):
    """(log ratio, lit influences, shadow influences) of the band, or of v0.1's channel mix."""
    if band.weights is None:
        log_r = float(sum(wi * (pl[0] - ps[0]) for wi, pl, ps in zip(channel_weights, lit_parts,
                                                                        shadow_parts)))
        return (log_r, sum(wi * p[1] for wi, p in zip(channel_weights, lit_parts)),
                sum(wi * p[1] for wi, p in zip(channel_weights, shadow_parts)))
    ll, zl = _band_log_and_influence(list(zip(chans, lit_parts)), band)
    ls, zs = _band_log_and_influence(list(zip(chans, shadow_parts)), band)
    return ll - ls, zl, zs


def _pair_var(il, cl, is_, cs, tile, index):
    """Blocked variance of lit minus shadow influences, and the degrees of freedom."""
    vl, gl = blocked_var(il, cl, tile, index[0])
    vs, gs = blocked_var(is_, cs, tile, index[1])
    return vl + vs, min(gl, gs) - 1


# ================================================================= methods
def _mean_of(lit, shadow, tile, band):
    chans = _channels_present(lit, shadow)
    index = (BlockIndex(lit.centers, tile), BlockIndex(shadow.centers, tile))
    parts = [(_mean_log_and_influence(lit.sums[c], lit.counts[c]),
              _mean_log_and_influence(shadow.sums[c], shadow.counts[c])) for c in chans]
    # all channels' blocked variances in one pass per blocking level
    vl, gl = blocked_var_rows(np.array([p[0][1] for p in parts]), index[0])
    vs, gs = blocked_var_rows(np.array([p[1][1] for p in parts]), index[1])
    channels = [ChannelEstimate(c, ll - ls_, float(vl[k] + vs[k]), int(min(gl[k], gs[k])) - 1,
                                ml, ms)
                for k, (c, ((ll, _, ml), (ls_, _, ms))) in enumerate(zip(chans, parts))]
    w = _inverse_variance_weights([ch.var for ch in channels])
    log_r, zl, zs = _combine_channels(chans, [p[0] for p in parts], [p[1] for p in parts], w, band)
    var, dof = _pair_var(zl, lit.centers, zs, shadow.centers, tile, index)
    return Estimate(log_r, var, dof, tuple(channels))


def estimate_mean(inp):
    """Ratio of region means, channels combined by inverse variance.

    Sums are unchanged by merging tiles, so the coarse statistics give the
    same ratio; their tiles (still >= 1500) are the variance's clusters.
    """
    tl, ts = inp.coarse_tiles
    if tl == ts:
        return _mean_of(inp.lit_coarse, inp.shadow_coarse, tl, inp.band)
    return _mean_of(inp.lit_stats, inp.shadow_stats, inp.tile, inp.band)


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
        return float(median(values))
    below = np.count_nonzero(values < m0 - step / 2)
    at = np.count_nonzero(np.abs(values - m0) <= step / 2)
    return m0 - step / 2 + (n / 2 - below) / max(at, 1) * step


def _median_density(values):
    """Density at the median from a quantile spacing of half-width n^(-1/5)/2 [2]_."""
    d = min(0.25, 0.5 * values.size ** (-0.2))
    q0, q1 = np.quantile(values, [0.5 - d, 0.5 + d])
    return 2.0 * d / (q1 - q0) if q1 > q0 else float("inf")


class _Histogram:
    """A sorted sample held as counts per level: order statistics without the sample."""

    def __init__(self, hist, levels):
        self.hist, self.levels = hist, levels
        self.cum = np.cumsum(hist)
        self.size = int(self.cum[-1])

    def order_stat(self, k):
        """The k-th smallest value(s) (0-based), as the sorted sample holds them."""
        return self.levels[np.searchsorted(self.cum, k, side="right")]

    def count(self, mask_of_levels):
        return int(self.hist[mask_of_levels].sum())

    def grouped_median(self, step):
        """:func:`_grouped_median` of the sample, the same comparisons level by level."""
        n = self.size
        m0 = float(self.order_stat(n // 2))
        below = self.count(self.levels < m0 - step / 2)
        at = self.count(np.abs(self.levels - m0) <= step / 2)
        return m0 - step / 2 + (n / 2 - below) / max(at, 1) * step

    def density(self):
        """:func:`_median_density`: numpy's linear quantiles (Hyndman & Fan 7), step by step."""
        n = self.size
        d = min(0.25, 0.5 * n ** (-0.2))
        q = np.asanyarray([0.5 - d, 0.5 + d])
        vi = n * q + (1 + q * (1 - 1 - 1)) - 1  # numpy's virtual index for alpha = beta = 1
        prev = np.floor(vi)
        a = self.order_stat(prev.astype(np.intp))
        b = self.order_stat((prev + 1).astype(np.intp))
        t = np.asanyarray(vi - prev, dtype=vi.dtype)
        diff = b - a  # numpy's _lerp, from the far end when t >= 0.5
        lerp = np.add(a, diff * t)
        np.subtract(b, diff * (1 - t), out=lerp, where=t >= 0.5, casting="unsafe",
                    dtype=type(lerp.dtype))
        q0, q1 = lerp
        return 2.0 * d / (q1 - q0) if q1 > q0 else float("inf")


def _median_log_and_influence(values, tiles, n_tiles, step=None):
    n = values.size
    m = _grouped_median(values, step)
    if not m > 0:
        return float("nan"), np.zeros(n_tiles), m
    f = _median_density(values)
    sign = np.sign(values - m)
    infl = np.bincount(tiles, weights=sign, minlength=n_tiles) / (2.0 * f * n * m)
    return math.log(m), infl, m


def estimate_median(inp):
    """Ratio of region medians (robust to specular spots and dirt), channels weighted equally.

    Its interval uses the median's influence function with a density estimate
    at the median [2]_. Rectangles of a Bayer mosaic are read as histograms of
    the raw counts (without gathering the pixels): the same medians, and the density
    to rounding (at most a few ulp from np.quantile's).
    """
    image, tile = inp.image, inp.tile
    fast = (all(wm.is_solid for wm in (inp.lit, inp.shadow)) and image.has_raw_tile_sums(tile)
            and image.gain is None)  # raw-count histograms hold no per-pixel gain
    parts = both(lambda wm: (_median_parts_raw if fast else _median_parts)(image, wm, tile),
                 inp.lit, inp.shadow)
    (ctl, chan_l), (cts, chan_s) = parts
    index = (BlockIndex(ctl, tile), BlockIndex(cts, tile))
    chans = [c for c in range(len(image.channel_names)) if c in chan_l and c in chan_s]
    channels = []
    for c in chans:
        (ll, il, ml), (ls, is_, ms) = chan_l[c], chan_s[c]
        var, dof = _pair_var(il, ctl, is_, cts, tile, index)
        channels.append(ChannelEstimate(c, ll - ls, var, dof, ml, ms))
    # equal weights in the channel mix: the median's variances are too rough to weight by
    w = [1.0 / max(len(channels), 1)] * len(channels)
    log_r, zl, zs = _combine_channels(chans, [chan_l[c] for c in chans],
                                      [chan_s[c] for c in chans], w, inp.band)
    var, dof = _pair_var(zl, ctl, zs, cts, tile, index)
    return Estimate(log_r, var, dof, tuple(channels))


def _median_parts(image, wm, tile):
    """Centres of the used tiles, and per channel (log median, tile influences, median)."""
    v, ch, tids, n_tiles, centers = region_values(image, wm, tile)
    used = np.bincount(tids, minlength=n_tiles) > 0
    out = {}
    for c in range(len(image.channel_names)):
        a = ch == c
        if not a.any():
            continue
        step = image.count_step(c) if image.is_mosaic else None  # one DN
        ll, il, ml = _median_log_and_influence(v[a], tids[a], n_tiles, step)
        out[c] = (ll, il[used], ml)
    return centers[used], out


def _median_parts_raw(image, wm, tile):
    """:func:`_median_parts` from raw-count histograms: the same order statistics."""
    hists = image.raw_cell_histograms(wm.y0, wm.y1, wm.x0, wm.x1)
    stats, thresholds = {}, {}
    for c, (hist, levels) in hists.items():
        n = int(hist.sum())
        if n == 0:
            continue
        sample = _Histogram(hist, levels)  # the very multiset the pixels hold
        m = sample.grouped_median(image.count_step(c))
        if not m > 0:
            stats[c] = (float("nan"), None, m, n, 0.0)
            continue
        sign = np.sign(levels - m)  # as np.sign(values - m) rounds it
        thresholds[c] = (int(np.searchsorted(sign, 0, "left")), int(np.searchsorted(sign, 0, "right")))
        stats[c] = (math.log(m), None, m, n, sample.density())
    signs, n_unclipped = image.raw_tile_sign_sums(wm.y0, wm.y1, wm.x0, wm.x1, tile, thresholds)
    used = n_unclipped > 0
    ntx = -(-(wm.x1 - wm.x0) // tile)
    ids = np.flatnonzero(used)
    centers = np.stack([wm.y0 + (ids // ntx + 0.5) * tile, wm.x0 + (ids % ntx + 0.5) * tile], axis=1)
    out = {}
    for c, (lm, _, m, n, f) in stats.items():
        infl = (signs[c][used] / (2.0 * f * n * m)) if c in thresholds else np.zeros(ids.size)
        out[c] = (lm, infl, m)
    return centers, out


def _edge_reach(dmin, tile):
    """How far from the shadow a lit tile still faces it: the row of tiles nearest it,
    wider when a band keeps the regions apart (auto). [px]"""
    return dmin + max(1.5 * tile, 0.25 * dmin)


def _edge_pairs(lit, shadow, tile, chans, boxes=None):
    """Lit tiles facing the shadow, the nearest full shadow tile of each, and their
    smallest distance. `boxes`: the ((lo, hi) lit, (lo, hi) shadow) corners of the whole
    regions' tile centres, when the tiles are strips of them (default: the tiles')."""
    C = lit.sums.shape[0]
    full = tile * tile / max(C if C > 1 else 1, 1)
    # tiles at least three quarters full in every channel present (even precision)
    okl = np.all([lit.counts[c] >= 0.75 * full for c in chans], axis=0)
    oks = np.all([shadow.counts[c] >= 0.75 * full for c in chans], axis=0)
    if okl.sum() < 3 or oks.sum() < 3:
        raise RegionError("edge method: the regions have too few full tiles; use --method mean")
    sh_idx = np.flatnonzero(oks)
    lit_idx = np.flatnonzero(okl)
    dmin, pick, near = nearest_within(lit.centers[okl], shadow.centers[sh_idx], tile,
                                      lambda d: _edge_reach(d, tile))
    if pick.size < 3:
        raise RegionError("edge method: fewer than 3 tile pairs face each other across the "
                          "shadow edge; draw the regions on both sides of one edge or use "
                          "--method mean")
    (lo_l, hi_l), (lo_s, hi_s) = boxes or (bounding_box(lit.centers), bounding_box(shadow.centers))
    span = float((np.maximum(hi_l, hi_s) - np.minimum(lo_l, lo_s)).max()) + tile
    if dmin > max(8 * tile, 0.1 * span):  # far apart: they do not face one edge
        raise RegionError(f"edge method: the lit and shadow regions are {dmin:.0f} px "
                          "apart; they must face each other across the shadow edge "
                          "(or use --method mean)")
    return lit_idx[pick], sh_idx[near], dmin


def _edge_tiles_and_pairs(inp, chans):
    """(lit, shadow, tile, lit pairs, shadow pairs) of the edge method.

    With `inp.edge_tile` the regions are summed at that size only in strips along
    the edge: the strips hold every tile within reach of the other region, so the
    pairs are those of the whole regions (checked; else the whole regions are summed).
    """
    if not inp.edge_tile:
        li, si, _ = _edge_pairs(inp.lit_stats, inp.shadow_stats, inp.tile, chans)
        return inp.lit_stats, inp.shadow_stats, inp.tile, li, si
    tile = inp.edge_tile
    # the whole regions' extent at this tile size (for the far-apart test), exactly
    boxes = (fine_tile_box(inp.image, inp.lit, inp.lit_stats, tile),
             fine_tile_box(inp.image, inp.shadow, inp.shadow_stats, tile))
    reach = 16.0 * tile
    for _ in range(2):
        lit, shadow = edge_strip_stats(inp.image, inp.lit, inp.shadow, tile, reach)
        try:
            li, si, dmin = _edge_pairs(lit, shadow, tile, chans, boxes)
        except RegionError:
            break  # the whole regions decide (and say why)
        if _edge_reach(dmin, tile) <= reach:
            return lit, shadow, tile, li, si
        reach = _edge_reach(dmin, tile) + tile
    lit, shadow = (region_tile_stats(inp.image, wm, tile, with_noise=False)
                   for wm in (inp.lit, inp.shadow))
    li, si, _ = _edge_pairs(lit, shadow, tile, chans)
    return lit, shadow, tile, li, si


def estimate_edge(inp):
    """Boundary pairs: each lit tile next to the shadow against its nearest shadow tile.

    The mean of the per-pair log ratios cancels albedo variation on scales
    larger than a tile (mixed materials). Pairs that share a shadow tile are
    averaged, so the units are independent.
    """
    chans = _channels_present(inp.lit_stats, inp.shadow_stats)
    lit, shadow, tile, li, si = _edge_tiles_and_pairs(inp, chans)
    pair_logs, lit_means, shadow_means = [], [], []
    for c in chans:
        ml = lit.sums[c, li] / lit.counts[c, li]
        ms = shadow.sums[c, si] / shadow.counts[c, si]
        good = (ml > 0) & (ms > 0)
        pair_logs.append(np.where(good, np.log(np.where(good, ml, 1) / np.where(good, ms, 1)),
                                  np.nan))
        lit_means.append(ml)
        shadow_means.append(ms)
    pair_logs = np.array(pair_logs)  # (C', P)
    valid = np.all(np.isfinite(pair_logs), axis=0)
    pair_logs = pair_logs[:, valid]
    si = si[valid]
    if inp.band.weights is not None:
        # the band's value of each tile, then the log ratio of each pair
        b = np.array([inp.band.weights[c] for c in chans])[:, None]
        band_logs = (np.log(np.sum(b * np.array(lit_means)[:, valid], axis=0))
                     - np.log(np.sum(b * np.array(shadow_means)[:, valid], axis=0)))
    # the effective number of independent pairs is that of distinct shadow tiles
    uniq, inv = np.unique(si, return_inverse=True)
    if uniq.size < 5:
        raise RegionError(f"edge method: only {uniq.size} shadow tiles face the lit region across "
                          "the edge; draw longer regions along the edge or use --method mean")
    unit_centers = shadow.centers[uniq]
    unit_index = BlockIndex(unit_centers, tile)
    n_per_unit = np.bincount(inv)

    def mean_and_var(pair_values):
        # average pairs that share a shadow tile; blocked variance of the mean of the
        # units (edge texture is correlated too)
        u = np.bincount(inv, weights=pair_values) / n_per_unit
        var, units = blocked_var((u - u.mean()) / u.size, unit_centers, tile, unit_index)
        return float(u.mean()), var, units - 1

    channels = []
    for k, c in enumerate(chans):
        m, v, d = mean_and_var(pair_logs[k])
        channels.append(ChannelEstimate(
            c, m, v, d, float(lit.sums[c, li].sum() / lit.counts[c, li].sum()),
            float(shadow.sums[c, si].sum() / shadow.counts[c, si].sum())))
    # equal channel weights: weights estimated from ~10 units would add variance the
    # interval cannot see (measured: coverage 88% instead of 95% with estimated weights)
    if inp.band.weights is None:
        w = np.full(len(channels), 1.0 / len(channels))
        band_logs = np.sum(w[:, None] * pair_logs, axis=0)
    log_r, var, dof = mean_and_var(band_logs)
    return Estimate(log_r, var, dof, tuple(channels), n_units=dof + 1)


def estimate_fit(inp):
    """Least-squares fit of tile log means with a smooth illumination surface chosen by BIC.

    Recovers the ratio under vignetting or a sky gradient, and is the constant
    model when the scene is flat (see :mod:`estimator.measure.illumination`).
    """
    illum = inp.illumination
    if illum is None:
        raise RegionError("fit method: too few tiles to fit an illumination surface "
                          "(need 16 well-filled tiles); use larger regions or --method mean")
    ls, ss = inp.lit_stats, inp.shadow_stats
    tile = max(inp.coarse_tiles)
    channels = []
    for c in _channels_present(ls, ss):
        fc = fit_illumination(inp.lit_coarse, inp.shadow_coarse, tile, inp.image.shape,
                              surface=illum.surface, channel=c, pitches=inp.coarse_tiles)
        if fc is None:
            continue
        channels.append(ChannelEstimate(c, fc.log_ratio, fc.log_ratio_se ** 2, fc.dof,
                                        float(ls.sums[c].sum() / ls.counts[c].sum()),
                                        float(ss.sums[c].sum() / ss.counts[c].sum())))
    return Estimate(illum.log_ratio, illum.log_ratio_se ** 2, illum.dof, tuple(channels))


#: The methods by name, in the order the CLI lists them.
METHODS = {
    "mean": Estimator(estimate_mean, "ratio of means (fastest)"),
    "median": Estimator(estimate_median, "ratio of medians (robust to outliers)",
                        reads_pixels=True),
    "edge": Estimator(estimate_edge, "tile pairs across the shadow edge (mixed materials)",
                      edge_tiles=True, cancels_albedo=True),
    "fit": Estimator(estimate_fit, "illumination surface chosen by BIC (vignetting, gradients)",
                     models_gradient=True),
}


def register(name, estimator):
    """Add a method to :data:`METHODS` (plugins, tests); returns the estimator."""
    if not name.isidentifier():
        raise ValueError(f"method name must be an identifier, got {name!r}")
    METHODS[name] = estimator
    return estimator


def get(name):
    """The registered estimator called `name`; RegionError naming the choices otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise RegionError(f"unknown method {name!r}; use one of {', '.join(METHODS)}") from None
