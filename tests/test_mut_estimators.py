"""Gaps in the estimators' tests that mutation testing found (docs/mutation.md).

test_measure.py checks the ratios against truth and the intervals' coverage over many
scenes; these pin the numbers behind them on tiny hand-made inputs:

- the ratio of means and its variance, by Cochran's ratio-estimator variance
  ``v(log m) = G/(G-1) * sum_i (y_i - m x_i)^2 / Y^2`` (W. G. Cochran, *Sampling
  Techniques*, 3rd ed., 1977, eq. 6.13 with G/(G-1) for clusters), on four- and six-tile
  regions (too few blocks for the blocking of estimator.stats.robust to merge any);
- the median's variance against the asymptotic one written with the *true* density
  ``1 / (sigma sqrt(2 pi))`` of a noise-only scene (Wilcox, sec. 3.5);
- the grouped-data median against the textbook's ``L + (n/2 - F) / f * h``;
- the edge pairs on a grid of tiles whose pairs are counted by hand.
"""

import math
import types
from dataclasses import replace

import numpy as np
import pytest
from conftest import mosaic_image

from estimator.colour.bands import Band, image_band
from estimator.errors import RegionError
from estimator.io.image import LinearImage
from estimator.measure.estimators import (
    METHODS,
    Estimator,
    EstimatorInput,
    _grouped_median,
    _median_density,
    estimate_edge,
    estimate_fit,
    estimate_mean,
    estimate_median,
    get,
    register,
)
from estimator.measure.tiles import TileStats, WindowMask
from estimator.synth import scenes as synth

CHANNELS = Band("channels", None, "test: v0.1's inverse-variance mix")


def _ts(sums, counts, centers, names=None):
    sums = np.atleast_2d(np.asarray(sums, float))
    counts = np.atleast_2d(np.asarray(counts, float))
    return TileStats(sums=sums, counts=counts, centers=np.asarray(centers, float), n_saturated=0,
                     noise_sigma=0.0,
                     channel_names=names or tuple(f"c{k}" for k in range(sums.shape[0])))


def _grid(ny, nx, tile=16, y0=0, x0=0):
    return [(y0 + (iy + 0.5) * tile, x0 + (ix + 0.5) * tile) for iy in range(ny) for ix in range(nx)]


def _inp(ls, ss, tile=16, coarse=None, coarse_tiles=None, band=CHANNELS, **kw):
    lc, sc = coarse or (ls, ss)
    return EstimatorInput(image=kw.get("image"), lit=kw.get("lit"), shadow=kw.get("shadow"),
                          lit_stats=ls, shadow_stats=ss, tile=tile, lit_coarse=lc,
                          shadow_coarse=sc, coarse_tiles=coarse_tiles or (tile, tile),
                          illumination=kw.get("illumination"), band=band)


def _cochran_var(y, x):
    """Variance of log(sum y / sum x) over G clusters (Cochran's ratio estimator)."""
    y, x = np.asarray(y, float), np.asarray(x, float)
    g, m = y.size, y.sum() / x.sum()
    return g / (g - 1) * np.sum((y - m * x) ** 2) / y.sum() ** 2


# lit: 4 tiles of 10 px, mean 42/40 = 1.05; shadow: 6 tiles of 10 px, mean 12/60 = 0.2
LIT_Y, LIT_X = [10.0, 12.0, 9.0, 11.0], [10.0] * 4
SH_Y, SH_X = [2.0, 2.2, 1.8, 2.0, 2.1, 1.9], [10.0] * 6
LIT = _ts(LIT_Y, LIT_X, _grid(2, 2))
SHADOW = _ts(SH_Y, SH_X, _grid(2, 3, x0=100))


# ---------------------------------------------------------------------- mean
def test_mean_one_channel_by_hand():
    e = estimate_mean(_inp(LIT, SHADOW))
    assert e.log_ratio == pytest.approx(math.log(1.05 / 0.2), rel=1e-12)
    # Cochran: lit 4/3 * 5 / 42^2, shadow 6/5 * 0.1 / 12^2
    assert _cochran_var(LIT_Y, LIT_X) == pytest.approx(4 / 3 * 5 / 42**2)
    assert e.var == pytest.approx(4 / 3 * 5 / 42**2 + 6 / 5 * 0.1 / 12**2, rel=1e-9)
    assert e.dof == 3  # the fewer clusters (4 lit tiles) less one
    (ch,) = e.channels
    assert (ch.channel, ch.dof) == (0, 3)
    assert ch.lit_mean == pytest.approx(1.05) and ch.shadow_mean == pytest.approx(0.2)
    assert ch.log_ratio == pytest.approx(e.log_ratio) and ch.var == pytest.approx(e.var)
    assert e.n_units is None


def test_mean_reads_the_coarse_statistics_only_at_one_pitch():
    """Equal coarse pitches: the coarse tiles are the clusters; else the fine ones are."""
    coarse = (_ts([42.0], [40.0], _grid(1, 1)), _ts(SH_Y, SH_X, _grid(2, 3, x0=100)))
    fine = (LIT, SHADOW)
    e = estimate_mean(_inp(*fine, coarse=coarse, coarse_tiles=(32, 32)))
    assert e.var == math.inf  # one lit cluster tells no variance
    e = estimate_mean(_inp(*fine, coarse=coarse, coarse_tiles=(32, 16)))
    assert e.var == pytest.approx(4 / 3 * 5 / 42**2 + 6 / 5 * 0.1 / 12**2, rel=1e-9)
    assert e.dof == 3


def test_mean_channels_weighted_by_inverse_variance():
    # channel 0 as above; channel 1 with twice the relative scatter in the lit region
    ly1, sy1 = [20.0, 28.0, 16.0, 24.0], [4.0, 4.4, 3.6, 4.0, 4.2, 3.8]
    ls = _ts([LIT_Y, ly1], [LIT_X, LIT_X], _grid(2, 2))
    ss = _ts([SH_Y, sy1], [SH_X, SH_X], _grid(2, 3, x0=100))
    v0 = _cochran_var(LIT_Y, LIT_X) + _cochran_var(SH_Y, SH_X)
    v1 = _cochran_var(ly1, LIT_X) + _cochran_var(sy1, SH_X)
    w0, w1 = (1 / v0) / (1 / v0 + 1 / v1), (1 / v1) / (1 / v0 + 1 / v1)
    lr0, lr1 = math.log(1.05 / 0.2), math.log((88 / 40) / (24 / 60))
    e = estimate_mean(_inp(ls, ss))
    assert [c.var for c in e.channels] == pytest.approx([v0, v1], rel=1e-9)
    assert e.log_ratio == pytest.approx(w0 * lr0 + w1 * lr1, rel=1e-12)

    # the mix's variance: per tile, the weighted sum of each channel's relative residual
    def mix_var(ys, x):
        res = [w * (np.asarray(y) - sum(y) / sum(x) * np.asarray(x)) / sum(y)
               for w, y in zip((w0, w1), ys)]
        z = res[0] + res[1]
        return z.size / (z.size - 1) * np.sum(z**2)
    assert e.var == pytest.approx(mix_var((LIT_Y, ly1), LIT_X) + mix_var((SH_Y, sy1), SH_X),
                                  rel=1e-9)


def test_mean_equal_weights_when_a_variance_vanishes():
    # channel 1 is noise free (every tile the same mean): weights 1/2, 1/2
    ly1, sy1 = [20.0] * 4, [4.0] * 6
    ls = _ts([LIT_Y, ly1], [LIT_X, LIT_X], _grid(2, 2))
    ss = _ts([SH_Y, sy1], [SH_X, SH_X], _grid(2, 3, x0=100))
    e = estimate_mean(_inp(ls, ss))
    assert e.channels[1].var == 0.0
    assert e.log_ratio == pytest.approx(0.5 * math.log(1.05 / 0.2) + 0.5 * math.log(2.0 / 0.4))


def test_mean_leaves_out_a_channel_missing_from_one_region():
    ls = _ts([LIT_Y, [5.0] * 4], [LIT_X, LIT_X], _grid(2, 2))
    ss = _ts([SH_Y, [0.0] * 6], [SH_X, [0.0] * 6], _grid(2, 3, x0=100))
    e = estimate_mean(_inp(ls, ss))
    assert [c.channel for c in e.channels] == [0]
    assert e.log_ratio == pytest.approx(math.log(1.05 / 0.2))


def test_mean_channel_presence_needs_a_pixel_in_both_regions():
    # lit lacks channel 1; channel 2 has a single lit pixel: still a channel of both regions
    ls = _ts([LIT_Y, [0.0] * 4, [1.0, 0, 0, 0]], [LIT_X, [0.0] * 4, [1.0, 0, 0, 0]], _grid(2, 2))
    ss = _ts([SH_Y, [2.0] * 6, [0.2] * 6], [SH_X, [10.0] * 6, [1.0] * 6], _grid(2, 3, x0=100))
    e = estimate_mean(_inp(ls, ss))
    assert [c.channel for c in e.channels] == [0, 2]
    assert e.channels[1].log_ratio == pytest.approx(math.log(1.0 / 0.2))
    ss1 = _ts([SH_Y, [2.0] * 6, [0.2, 0, 0, 0, 0, 0]], [SH_X, [10.0] * 6, [1.0, 0, 0, 0, 0, 0]],
              _grid(2, 3, x0=100))
    assert [c.channel for c in estimate_mean(_inp(ls, ss1)).channels] == [0, 2]


def test_mean_of_a_region_at_exactly_zero_is_nan():
    ss = _ts([0.0] * 6, SH_X, _grid(2, 3, x0=100))  # pixels, but every one at the black level
    e = estimate_mean(_inp(LIT, ss))
    assert math.isnan(e.log_ratio) and math.isnan(e.channels[0].log_ratio)


def test_mean_band_weights_on_the_channel_means():
    """A band's value per region is Y = sum(b_c m_c): here a ratio estimator of y = sum b_c y_c."""
    ly1, sy1 = [30.0, 26.0, 34.0, 30.0], [5.0, 6.0, 6.0, 5.0, 7.0, 7.0]
    b = (0.3, 0.7)
    ls = _ts([LIT_Y, ly1], [LIT_X, LIT_X], _grid(2, 2))
    ss = _ts([SH_Y, sy1], [SH_X, SH_X], _grid(2, 3, x0=100))
    band = Band("luminance", b, "test weights")
    ylit = b[0] * np.array(LIT_Y) + b[1] * np.array(ly1)
    ysh = b[0] * np.array(SH_Y) + b[1] * np.array(sy1)
    e = estimate_mean(_inp(ls, ss, band=band))
    assert e.log_ratio == pytest.approx(math.log((ylit.sum() / 40) / (ysh.sum() / 60)), rel=1e-12)
    assert e.var == pytest.approx(_cochran_var(ylit, LIT_X) + _cochran_var(ysh, SH_X), rel=1e-9)
    assert e.dof == 3
    # a channel of weight 0 plays no part: the band of channel 1 alone
    e1 = estimate_mean(_inp(ls, ss, band=Band("red", (0.0, 1.0), "test")))
    assert e1.log_ratio == pytest.approx(math.log((120 / 40) / (36 / 60)), rel=1e-12)
    assert e1.var == pytest.approx(_cochran_var(ly1, LIT_X) + _cochran_var(sy1, SH_X), rel=1e-9)


def test_mean_band_of_a_region_without_signal_is_nan():
    band = Band("luminance", (1.0,), "test")
    ss = _ts([-1.0, -1.0, -1.0, -1.0, -1.0, -1.0], SH_X, _grid(2, 3, x0=100))  # black above signal
    e = estimate_mean(_inp(LIT, ss, band=band))
    assert math.isnan(e.log_ratio)


# --------------------------------------------------------------------- median
def test_grouped_median_textbook_cases():
    # L + (n/2 - F) / f * h with unit classes: L the median class's lower edge, F the
    # count below it, f its count
    assert _grouped_median(np.array([1, 2, 2, 3, 3, 3, 3, 3, 4, 5], float), 1.0) == pytest.approx(
        2.5 + (5 - 3) / 5)
    assert _grouped_median(np.array([1, 2, 3, 4, 5], float), 1.0) == pytest.approx(3.0)
    assert _grouped_median(np.array([1, 1, 2, 2, 2, 3, 3, 3, 3, 4], float), 1.0) == pytest.approx(2.5)
    # shuffled, in steps of 0.5: the same median
    v = np.array([5, 3, 4, 3, 2, 3, 1, 3, 2, 3], float) * 0.5
    assert _grouped_median(v, 0.5) == pytest.approx(0.5 * 2.9)
    # no step: the plain median
    assert _grouped_median(np.array([4.0, 1.0, 3.0, 2.0]), None) == 2.5


def test_median_density_by_quantile_spacing():
    # n = 10: half-width min(0.25, 0.5 * 10^-0.2 = 0.315) = 0.25; linear quantiles of 1..10
    # are 3.25 and 7.75, so the density is 0.5 / 4.5
    assert _median_density(np.arange(1.0, 11.0)) == pytest.approx(0.5 / 4.5)
    # 1, 2, 4 ... 512: quantiles 4 + 0.25 * 4 and 64 + 0.75 * 64
    assert _median_density(2.0 ** np.arange(10)) == pytest.approx(0.5 / (112 - 5))
    # n = 1000: half-width 0.5 * 1000^-0.2 = 0.0792; uniform on [0, 1) spaced evenly: density 1
    assert _median_density((np.arange(1000) + 0.5) / 1000) == pytest.approx(1.0, rel=2e-3)
    assert _median_density(np.ones(20)) == math.inf


def _noise_image(sig_l, sig_s, seed=5):
    """Lit 0.5 and shadow 0.1 with Gaussian noise: 48 x 48 px each, side by side."""
    rng = np.random.default_rng(seed)
    v = np.empty((48, 112), np.float32)
    v[:, :48] = 0.5 + rng.normal(0, sig_l, (48, 48))
    v[:, 64:] = 0.1 + rng.normal(0, sig_s, (48, 48))
    v[:, 48:64] = 0.3
    return LinearImage.from_values(v), WindowMask.rectangle(0, 48, 0, 48), WindowMask.rectangle(0, 48, 64, 112)


def _median_var_truth(block, med, sigma, tile=8):
    """Cluster variance of log(median) with the true density at the median.

    Each pixel's influence on the median is sign(x - med) / (2 f); on log(median) that over
    n * med. 36 tiles of 8 px make 9 blocks of 2 x 2, too few to block, so the tiles are the
    clusters.
    """
    f = 1.0 / (sigma * math.sqrt(2 * math.pi))
    n = block.size
    s = np.sign(block - med).reshape(block.shape[0] // tile, tile, block.shape[1] // tile, tile)
    t = s.sum(axis=(1, 3)).ravel() / (2 * f * n * med)
    return t.size / (t.size - 1) * np.sum(t**2)


def test_median_variance_against_the_true_density():
    image, lit, shadow = _noise_image(0.01, 0.004)
    e = estimate_median(_inp(None, None, tile=8, band=image_band(image, "luminance"),
                             image=image, lit=lit, shadow=shadow))
    vals = image.data
    bl, bs = vals[0:48, 0:48], vals[0:48, 64:112]
    ml, ms = float(np.median(bl)), float(np.median(bs))
    truth = _median_var_truth(bl, ml, 0.01) + _median_var_truth(bs, ms, 0.004)
    assert e.log_ratio == pytest.approx(math.log(ml / ms), rel=1e-6)
    assert e.var == pytest.approx(truth, rel=0.1)  # the density is estimated: a few %
    assert e.dof == 35
    (ch,) = e.channels
    assert ch.lit_mean == pytest.approx(ml) and ch.shadow_mean == pytest.approx(ms)
    assert ch.var == pytest.approx(e.var) and ch.dof == 35


def _both_median_paths(counts, cam, lit, shadow, clipped, tile):
    """estimate_median on raw histograms (rectangles; `clipped` pixels of the lit one set to
    white, so left out) and on pixels (the lit rectangle minus the first clipped pixel)."""
    counts = counts.copy()
    for y, x in clipped:
        counts[y, x] = cam.white_level
    image = mosaic_image(counts, cam)
    y0, y1, x0, x1 = lit
    mask = np.ones((y1 - y0, x1 - x0), bool)
    mask[clipped[0][0] - y0, clipped[0][1] - x0] = False
    lit_raw, lit_px = WindowMask.rectangle(*lit), WindowMask(y0, y1, x0, x1, mask)
    sh = WindowMask.rectangle(*shadow)
    assert image.has_raw_tile_sums(tile) and not lit_px.is_solid
    band = image_band(image, "luminance")
    return [estimate_median(_inp(None, None, tile=tile, band=band, image=image, lit=wm,
                                 shadow=sh)) for wm in (lit_raw, lit_px)]


def _assert_same(raw, px):
    def same(a, b, rel):
        return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=rel)
    assert same(px.log_ratio, raw.log_ratio, 1e-12) and same(px.var, raw.var, 1e-9)
    assert px.dof == raw.dof
    assert [c.channel for c in raw.channels] == [c.channel for c in px.channels]
    for a, b in zip(raw.channels, px.channels):
        assert a.dof == b.dof
        for u, v in ((a.log_ratio, b.log_ratio), (a.lit_mean, b.lit_mean),
                     (a.shadow_mean, b.shadow_mean)):
            assert same(u, v, 1e-12)
        assert same(a.var, b.var, 1e-9)


CAM = synth.CameraSpec(gain_e_per_dn=1.0, read_noise_dn=3.0)


@pytest.fixture(scope="module")
def textured_counts():
    spec = synth.SceneSpec(width=128, height=96, seed=2, texture="noise", texture_contrast=0.2,
                           texture_scale_px=6)
    return synth.render_scene(spec, CAM).counts


def test_median_raw_and_pixel_paths_agree_on_textured_tiles(textured_counts):
    """Tiles of 8 px: 9 x 5 lit tiles (the last column half full) make 15 blocks of 2 x 2,
    so where each tile sits counts; odd numbers of rows and columns make the blocks' pairing
    depend on which end is the top."""
    raw, px = _both_median_paths(textured_counts, CAM, (8, 80, 72, 108), (8, 88, 8, 56),
                                 [(20, 90)], 8)
    _assert_same(raw, px)
    assert [c.channel for c in raw.channels] == [0, 1, 2, 3]
    assert raw.var > 0 and math.isfinite(raw.var) and raw.dof >= 14


def _checkered_counts(cam, seed=4):
    """Lit tiles (8 px, from (8, 72)) alternately 5% brighter and darker: neighbouring tiles
    cancel in 2 x 2 blocks, so the tile level of the blocking decides the variance."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:96, 0:128]
    parity = (((yy - 8) // 8 + (xx - 72) // 8) % 2) * 2 - 1
    level = np.where(xx >= 64, 2000.0 * (1 + 0.05 * parity), 400.0)
    return np.round(cam.black_level + level + rng.normal(0, 3.0, level.shape)).astype(np.uint16)


def test_median_paths_agree_on_clipped_tiles():
    # the lit rectangle's last tile wholly clipped, another tile clipped but for one pixel
    last = [(y, x) for y in range(80, 88) for x in range(112, 120)]
    one_left = [(y, x) for y in range(8, 16) for x in range(72, 80)][1:]
    raw, px = _both_median_paths(_checkered_counts(CAM), CAM, (8, 88, 72, 120), (8, 88, 8, 56),
                                 last + one_left, 8)
    _assert_same(raw, px)
    assert math.isfinite(raw.var) and raw.var > 0


def test_median_paths_agree_on_a_one_pixel_wide_region(textured_counts):
    """One column of an RGGB mosaic holds R and G2 only: both are measured."""
    raw, px = _both_median_paths(textured_counts, CAM, (8, 88, 100, 101), (8, 88, 20, 21),
                                 [(9, 100)], 8)
    _assert_same(raw, px)
    assert [c.channel for c in raw.channels] == [0, 3]


def test_median_paths_on_a_noise_free_shadow_at_black():
    """Every shadow pixel at the black level: the median is 0, no log, no crash; and a
    noise-free lit median sits exactly on a level (its pixels have sign 0)."""
    cam = synth.CameraSpec(gain_e_per_dn=None, read_noise_dn=0.0)
    counts = np.full((96, 128), cam.black_level, np.uint16)
    counts[:, 64:] = cam.black_level + 2000
    raw, px = _both_median_paths(counts, cam, (8, 88, 72, 120), (8, 88, 8, 56), [(20, 90)], 8)
    _assert_same(raw, px)
    assert math.isnan(raw.log_ratio)
    assert all(math.isnan(c.log_ratio) for c in raw.channels)
    counts[:, :64] = cam.black_level + 400
    raw, px = _both_median_paths(counts, cam, (8, 88, 72, 120), (8, 88, 8, 56), [(20, 90)], 8)
    _assert_same(raw, px)
    assert raw.log_ratio == pytest.approx(math.log(5.0), rel=1e-6)  # float32 levels
    assert raw.var == 0.0  # no pixel on either side of the median


def test_median_of_a_region_of_zeros_is_nan():
    v = np.zeros((48, 112), np.float32)
    v[:, :48] = 0.5
    image = LinearImage.from_values(v)
    e = estimate_median(_inp(None, None, tile=8, band=image_band(image, "luminance"), image=image,
                             lit=WindowMask.rectangle(0, 48, 0, 48),
                             shadow=WindowMask.rectangle(0, 48, 64, 112)))
    assert math.isnan(e.log_ratio) and math.isnan(e.channels[0].log_ratio)


def test_histogram_median_of_a_single_middle_value():
    from estimator.measure.estimators import _Histogram
    # 1, 1, 2, 3, 3: L = 1.5, F = 2, f = 1 -> 1.5 + (2.5 - 2) / 1 = 2
    h = _Histogram(np.array([2, 1, 2]), np.array([1.0, 2.0, 3.0]))
    assert h.grouped_median(1.0) == pytest.approx(2.0)
    assert h.size == 5 and h.order_stat(2) == 2.0
    # ten pixels at 1, 2, 4 ... 512: the density of test_median_density_by_quantile_spacing
    assert _Histogram(np.ones(10, int), 2.0 ** np.arange(10)).density() == pytest.approx(0.5 / 107)


# ----------------------------------------------------------------------- edge
def _edge_stats(lit_cols=3, sh_cols=4, rows=10, tile=8, C=1, lit_level=None, sh_level=None,
                counts=None):
    """Shadow tiles in columns 0..sh_cols-1, lit tiles right of them, one row per y."""
    rng = np.random.default_rng(1)
    full = tile * tile / C
    lc = [((r + 0.5) * tile, (sh_cols + k + 0.5) * tile) for r in range(rows) for k in range(lit_cols)]
    sc = [((r + 0.5) * tile, (k + 0.5) * tile) for r in range(rows) for k in range(sh_cols)]
    n_l, n_s = len(lc), len(sc)
    ll = lit_level if lit_level is not None else 0.5 * (1 + 0.05 * rng.standard_normal((C, n_l)))
    sl = sh_level if sh_level is not None else 0.1 * (1 + 0.05 * rng.standard_normal((C, n_s)))
    cl = np.full((C, n_l), full) if counts is None else counts
    cs = np.full((C, n_s), full)
    return _ts(ll * cl, cl, lc), _ts(sl * cs, cs, sc), ll, sl


def test_edge_pairs_counted_by_hand():
    ls, ss, ll, sl = _edge_stats()
    e = estimate_edge(_inp(ls, ss, tile=8))
    # nearest distance 8 px; reach 8 + max(1.5 * 8, 2) = 20 px: the two lit columns at 8
    # and 16 px from the shadow's last column pair with it, the third (24 px) does not
    ll, sl = ll[0].reshape(10, 3), sl[0].reshape(10, 4)
    u = 0.5 * (np.log(ll[:, 0] / sl[:, 3]) + np.log(ll[:, 1] / sl[:, 3]))  # one unit a row
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    # ten units in one column: too few 2 x 2 blocks, so the variance of a mean of 10
    assert e.var == pytest.approx(u.var(ddof=1) / 10, rel=1e-9)
    assert e.dof == 9 and e.n_units == 10
    (ch,) = e.channels
    assert ch.log_ratio == pytest.approx(u.mean()) and ch.dof == 9
    assert ch.lit_mean == pytest.approx(ll[:, :2].mean(), rel=1e-12)  # equal counts per tile
    assert ch.shadow_mean == pytest.approx(sl[:, 3].mean(), rel=1e-12)


def test_edge_skips_tiles_less_than_three_quarters_full():
    ls, ss, ll, sl = _edge_stats()
    counts = ls.counts.copy()
    counts[0, 0::3] = 0.74 * 64  # the column nearest the shadow: not full enough
    ls = _ts(ll * counts, counts, ls.centers)
    e = estimate_edge(_inp(ls, ss, tile=8))
    # the nearest full lit tiles are now 16 px away: reach 16 + 12 = 28, both far columns
    llm, slm = ll[0].reshape(10, 3), sl[0].reshape(10, 4)
    u = 0.5 * (np.log(llm[:, 1] / slm[:, 3]) + np.log(llm[:, 2] / slm[:, 3]))
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    # exactly three quarters is full enough
    counts[0, 0::3] = 0.75 * 64
    e = estimate_edge(_inp(_ts(ll * counts, counts, ls.centers), ss, tile=8))
    u = 0.5 * (np.log(llm[:, 0] / slm[:, 3]) + np.log(llm[:, 1] / slm[:, 3]))
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)


def test_edge_channels_equal_weights_and_band():
    ls, ss, ll, sl = _edge_stats(C=4)
    llm, slm = ll.reshape(4, 10, 3), sl.reshape(4, 10, 4)
    pair = np.log(llm[:, :, :2] / slm[:, :, 3:4])  # (C, row, pair)
    e = estimate_edge(_inp(ls, ss, tile=8))
    assert e.log_ratio == pytest.approx(pair.mean(), rel=1e-12)  # equal weights, 2 pairs a unit
    assert [c.log_ratio for c in e.channels] == pytest.approx(list(pair.mean(axis=(1, 2))))
    b = (0.1, 0.2, 0.3, 0.4)
    e = estimate_edge(_inp(ls, ss, tile=8, band=Band("luminance", b, "test")))
    yl = np.tensordot(b, llm[:, :, :2], axes=1)
    ys = np.tensordot(b, slm[:, :, 3:4], axes=1)
    u = np.log(yl / ys).mean(axis=1)
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    assert e.var == pytest.approx(u.var(ddof=1) / 10, rel=1e-9)


def test_edge_leaves_out_pairs_without_signal():
    ls, ss, ll, sl = _edge_stats()
    sl2 = sl.copy()
    sl2[0, 3] = -0.01  # row 0's edge shadow tile: black above signal
    ss2 = _ts(sl2 * ss.counts, ss.counts, ss.centers)
    e = estimate_edge(_inp(ls, ss2, tile=8))
    llm, slm = ll[0].reshape(10, 3), sl[0].reshape(10, 4)
    u = 0.5 * (np.log(llm[1:, 0] / slm[1:, 3]) + np.log(llm[1:, 1] / slm[1:, 3]))
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    assert e.dof == 8 and e.n_units == 9


@pytest.mark.parametrize("rows, sh_cols, gap, message", [
    (10, 2, 0, None),
    (4, 4, 0, "edge method: only 4 shadow tiles face the lit region across the edge; draw "
              "longer regions along the edge or use --method mean"),
    (10, 4, 200, "edge method: the lit and shadow regions are 208 px apart; they must face "
                 "each other across the shadow edge (or use --method mean)"),
])
def test_edge_refuses_regions_that_do_not_face(rows, sh_cols, gap, message):
    ls, ss, _, _ = _edge_stats(rows=rows, sh_cols=sh_cols)
    ls = replace(ls, centers=ls.centers + [0.0, gap])
    if message is None:
        assert estimate_edge(_inp(ls, ss, tile=8)).n_units == rows
        return
    with pytest.raises(RegionError) as e:
        estimate_edge(_inp(ls, ss, tile=8))
    assert str(e.value) == message


def test_edge_needs_three_full_tiles_a_side():
    ls, ss, _, _ = _edge_stats(lit_cols=1, rows=2)
    with pytest.raises(RegionError, match="too few full tiles"):
        estimate_edge(_inp(ls, ss, tile=8))
    ls, ss, _, _ = _edge_stats(lit_cols=1, rows=3)
    with pytest.raises(RegionError, match="only 3 shadow tiles"):  # three full: on to the pairs
        estimate_edge(_inp(ls, ss, tile=8))


# ------------------------------------------------------------------- fit, registry
def test_fit_without_an_illumination_fit_says_what_to_do():
    with pytest.raises(RegionError) as e:
        estimate_fit(_inp(LIT, SHADOW))
    assert str(e.value) == ("fit method: too few tiles to fit an illumination surface (need 16 "
                            "well-filled tiles); use larger regions or --method mean")


def test_tile_size_of_the_edge_method():
    assert METHODS["edge"].tile_size(16, 2) == 8
    assert METHODS["edge"].tile_size(6, 2) == 4       # never under two CFA periods
    assert METHODS["edge"].tile_size(6, 1) == 3
    assert METHODS["mean"].tile_size(16, 2) == 16


def test_registry():
    est = Estimator(estimate_mean, "test")
    try:
        assert register("test_method_x", est) is est
        assert get("test_method_x") is est
    finally:
        METHODS.pop("test_method_x", None)
    with pytest.raises(ValueError) as e:
        register("not a name", est)
    assert str(e.value) == "method name must be an identifier, got 'not a name'"
    assert "not a name" not in METHODS
    with pytest.raises(RegionError) as e:
        get("nope")
    assert str(e.value) == "unknown method 'nope'; use one of mean, median, edge, fit"
    flags = {k: (m.edge_tiles, m.reads_pixels, m.cancels_albedo, m.models_gradient)
             for k, m in METHODS.items()}
    assert flags == {"mean": (False, False, False, False), "median": (False, True, False, False),
                     "edge": (True, False, True, False), "fit": (False, False, False, True)}


# ------------------------------------------------------- edge: thresholds at their bounds
def _edge_with(rows=10, sh_cols=4, lit_cols=3, gap=0.0, x0=0.0, **kw):
    ls, ss, ll, sl = _edge_stats(rows=rows, sh_cols=sh_cols, lit_cols=lit_cols, **kw)
    ls = replace(ls, centers=ls.centers + [0.0, gap + x0])
    ss = replace(ss, centers=ss.centers + [0.0, x0])
    return ls, ss, ll, sl


def test_edge_two_channels_count_half_a_tile_each():
    ls, ss, _, _ = _edge_stats(C=2)  # 32 px of each channel in a tile of 64
    assert estimate_edge(_inp(ls, ss, tile=8)).n_units == 10


def test_edge_shadow_tiles_three_quarters_full():
    ls, ss, ll, sl = _edge_stats()
    counts = ss.counts.copy()
    counts[0, 3::4] = 0.75 * 64  # the shadow column at the edge: just full enough
    e = estimate_edge(_inp(ls, _ts(sl * counts, counts, ss.centers), tile=8))
    llm, slm = ll[0].reshape(10, 3), sl[0].reshape(10, 4)
    u = 0.5 * (np.log(llm[:, 0] / slm[:, 3]) + np.log(llm[:, 1] / slm[:, 3]))
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    counts[0, 3::4] = 0.74 * 64  # not: the pairs move one shadow column away
    e = estimate_edge(_inp(ls, _ts(sl * counts, counts, ss.centers), tile=8))
    assert e.channels[0].shadow_mean == pytest.approx(slm[:, 2].mean(), rel=1e-12)


def test_edge_exactly_three_and_five_shadow_tiles():
    ls, ss, _, _ = _edge_stats(sh_cols=1, rows=3)  # three full shadow tiles: on to the pairs
    with pytest.raises(RegionError) as e:
        estimate_edge(_inp(ls, ss, tile=8))
    assert str(e.value).startswith("edge method: only 3 shadow tiles face the lit region")
    ls, ss, _, _ = _edge_stats(rows=5)  # five units are enough
    assert estimate_edge(_inp(ls, ss, tile=8)).n_units == 5
    ls, ss, _, _ = _edge_stats(lit_cols=1, rows=2)
    with pytest.raises(RegionError) as e:
        estimate_edge(_inp(ls, ss, tile=8))
    assert str(e.value) == "edge method: the regions have too few full tiles; use --method mean"


def test_edge_fewer_than_three_pairs_facing():
    ls, ss, ll, _ = _edge_stats(lit_cols=1, rows=4)
    # one lit tile at the edge, three far along it and away from it
    centers = ls.centers.copy()
    centers[1:, 1] += 300.0
    ls = replace(ls, centers=centers)
    with pytest.raises(RegionError) as e:
        estimate_edge(_inp(ls, ss, tile=8))
    assert str(e.value) == ("edge method: fewer than 3 tile pairs face each other across the "
                            "shadow edge; draw the regions on both sides of one edge or use "
                            "--method mean")


def test_edge_reach_grows_with_the_gap_in_long_regions():
    """125 rows (1000 px): regions 100 px apart still face each other (0.1 of the span);
    the lit columns within 100 + max(1.5 * 8, 0.25 * 100) = 125 px pair: four of six."""
    ls, ss, ll, sl = _edge_with(rows=125, lit_cols=6, gap=92.0)
    e = estimate_edge(_inp(ls, ss, tile=8))
    llm, slm = ll[0].reshape(125, 6), sl[0].reshape(125, 4)
    u = np.log(llm[:, :4] / slm[:, 3:4]).mean(axis=1)
    assert e.log_ratio == pytest.approx(u.mean(), rel=1e-12)
    assert e.channels[0].lit_mean == pytest.approx(llm[:, :4].mean(), rel=1e-12)


@pytest.mark.parametrize("rows, gap, x0, refused", [
    (10, 56.0, 0.0, False), (10, 64.0, 0.0, True),         # 8 tiles (64 px) in short regions
    (125, 92.0, 0.0, False), (125, 100.0, 0.0, True),      # 0.1 of a 1000 px span
    (125, 100.0, 2000.0, True),                            # the span is along y, not x + y
])
def test_edge_far_apart_threshold(rows, gap, x0, refused):
    ls, ss, _, _ = _edge_with(rows=rows, gap=gap, x0=x0)
    if not refused:
        e = estimate_edge(_inp(ls, ss, tile=8))
        assert math.isfinite(e.log_ratio) and e.n_units >= 10
        return
    with pytest.raises(RegionError) as e:
        estimate_edge(_inp(ls, ss, tile=8))
    assert str(e.value).startswith(f"edge method: the lit and shadow regions are {8 + gap:.0f} px apart")


# ------------------------------------------------------------ median: channel weights
def test_median_channels_band_weighs_channels_equally(textured_counts):
    image = mosaic_image(textured_counts, CAM)
    lit, sh = WindowMask.rectangle(8, 88, 72, 120), WindowMask.rectangle(8, 88, 8, 56)
    e = estimate_median(_inp(None, None, tile=16, band=CHANNELS, image=image, lit=lit, shadow=sh))
    assert len(e.channels) == 4
    assert e.log_ratio == pytest.approx(np.mean([c.log_ratio for c in e.channels]), rel=1e-12)
    # one channel (demosaiced values): its own log ratio, weight 1
    vimage, vlit, vsh = _noise_image(0.01, 0.004)
    e = estimate_median(_inp(None, None, tile=8, band=CHANNELS, image=vimage, lit=vlit,
                             shadow=vsh))
    assert e.log_ratio == pytest.approx(e.channels[0].log_ratio, rel=1e-12)
    assert e.var == pytest.approx(e.channels[0].var, rel=1e-12)


def _random_histograms(n=300, seed=11):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        k = int(rng.integers(2, 12))
        levels = np.sort(rng.choice(np.arange(1, 400), k, replace=False)).astype(np.float32) / 512
        hist = rng.integers(1, 9, k)
        yield hist, levels, np.repeat(levels, hist)


def test_histogram_density_is_numpys_quantile():
    """Many small random samples: the raw path's density is np.quantile's (to rounding)."""
    from estimator.measure.estimators import _Histogram
    for hist, levels, values in _random_histograms():
        assert _Histogram(hist, levels).density() == pytest.approx(_median_density(values),
                                                                   rel=1e-13)


@pytest.mark.xfail(strict=True, reason="_Histogram.density differs from np.quantile (numpy "
                   "2.4) by a few ulp on some samples (1e-16 relative; the docstrings say so): "
                   "if this passes, numpy's lerp and ours agree exactly again")
def test_histogram_density_is_numpys_quantile_to_the_last_bit():
    from estimator.measure.estimators import _Histogram
    for hist, levels, values in _random_histograms():
        assert _Histogram(hist, levels).density() == _median_density(values)


# ------------------------------------------------------------------------ fit
@pytest.fixture(scope="module")
def vignetted_input():
    from conftest import scene_masks

    from estimator.measure.illumination import fit_illumination
    from estimator.measure.ratio import region_stats
    from estimator.measure.tiles import coarsen
    scene = synth.render_scene(synth.SceneSpec(width=480, height=320, vignetting=0.3,
                                               shadow_fraction=0.3), synth.CameraSpec())
    image = mosaic_image(scene.counts, scene.camera)
    lit, shadow = scene_masks(scene, image)
    ls, ss = region_stats(image, lit, shadow, 16)
    (lc, tl), (sc, ts) = coarsen(ls, 16), coarsen(ss, 16)
    band = image_band(image, "luminance")
    illum = fit_illumination(lc, sc, max(tl, ts), image.shape, weights=band.weights)
    return EstimatorInput(image, lit, shadow, ls, ss, 16, lc, sc, (tl, ts), illum, band)


def test_fit_channels_use_the_chosen_surface(vignetted_input):
    """Vignetting biases a constant surface by > 3%; each channel is fitted with the surface
    the pooled BIC chose, so forcing `constant` biases every channel."""
    inp = vignetted_input
    assert inp.illumination.surface != "constant"
    e = estimate_fit(inp)
    assert e.log_ratio == inp.illumination.log_ratio
    assert e.var == pytest.approx(inp.illumination.log_ratio_se ** 2)
    assert e.dof == inp.illumination.dof
    assert [c.channel for c in e.channels] == [0, 1, 2, 3]
    for c in e.channels:
        assert math.exp(c.log_ratio) == pytest.approx(5.0, rel=0.01)
    from estimator.measure.illumination import fit_illumination
    means = {c.channel: c for c in estimate_mean(inp).channels}
    for c in e.channels:
        one = fit_illumination(inp.lit_coarse, inp.shadow_coarse, max(inp.coarse_tiles),
                               inp.image.shape, surface=inp.illumination.surface, channel=c.channel)
        assert c.var == pytest.approx(one.log_ratio_se ** 2, rel=1e-12) and c.dof == one.dof
        assert c.lit_mean == pytest.approx(means[c.channel].lit_mean, rel=1e-12)
        assert c.shadow_mean == pytest.approx(means[c.channel].shadow_mean, rel=1e-12)
    forced = replace(inp, illumination=replace(inp.illumination, surface="constant"))
    for c in estimate_fit(forced).channels:
        assert abs(math.exp(c.log_ratio) / 5.0 - 1) > 0.03


def test_a_channel_whose_fit_fails_is_left_out_and_the_others_still_reported(
        vignetted_input, monkeypatch):
    """estimate_fit__mutmut_30 (continue -> break) survived: nothing had a channel fail."""
    from estimator.measure import estimators
    real = estimators.fit_illumination

    def fails_for_the_first_channel(*args, channel=None, **kw):
        return None if channel == 0 else real(*args, channel=channel, **kw)

    monkeypatch.setattr(estimators, "fit_illumination", fails_for_the_first_channel)
    e = estimate_fit(vignetted_input)
    assert [c.channel for c in e.channels] == [1, 2, 3]
    assert e.log_ratio == vignetted_input.illumination.log_ratio  # the pooled fit stands


def test_regions_without_a_common_channel_are_refused_for_that():
    from estimator.measure.ratio import measure_ratio
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96), synth.CameraSpec())
    image = mosaic_image(scene.counts, synth.CameraSpec())
    # column 100 holds R and G2, column 21 holds G and B (RGGB); both are well lit
    with pytest.raises(RegionError) as e:
        measure_ratio(image, WindowMask.rectangle(8, 88, 100, 101),
                      WindowMask.rectangle(8, 88, 21, 22))
    assert "black level" not in str(e.value)
    assert "share no colour channel" in str(e.value) and "2 px wide" in str(e.value)
    # one column of each parity in each region: channels in common, measured
    r = measure_ratio(image, WindowMask.rectangle(8, 88, 100, 102),
                      WindowMask.rectangle(8, 88, 21, 23))
    assert r.ratio > 1


# ---------------------------------------------------------------------------- bands
# (here rather than in a file of their own: adding a file to mutmut's test selection
# resets every verdict of a campaign; see docs/mutation.md)
M_XYZ_TO_CAM = np.array([[0.9, 0.3, -0.1], [-0.2, 1.1, 0.2], [0.05, -0.3, 1.4]])


def _fake_mosaic(names=("R", "G", "B", "G2"), steps=(0.001, 0.002, 0.004, 0.002),
                 matrix=M_XYZ_TO_CAM, source="DNG ColorMatrix2"):
    from estimator.io.image import Metadata
    md = Metadata(xyz_to_camera=None if matrix is None else tuple(map(tuple, matrix)),
                  color_matrix_source=source)
    return types.SimpleNamespace(channel_names=names, metadata=md,
                                 count_step=lambda c: steps[c], is_mosaic=True)


def test_luminance_band_weights_per_cfa_channel():
    from estimator.colour.bands import band_for_mosaic
    y = np.linalg.inv(M_XYZ_TO_CAM)[1]  # camera -> XYZ, its Y row
    b = band_for_mosaic(_fake_mosaic(), "luminance")
    assert (b.name, b.fallback) == ("luminance", False)
    # per channel: the colour's weight, halved for the two greens, over one count's step
    assert b.weights == pytest.approx((y[0] / 0.001, y[1] / 2 / 0.002, y[2] / 0.004,
                                       y[1] / 2 / 0.002), rel=1e-12)
    assert b.source == "Y from the DNG ColorMatrix2"
    assert np.allclose(b.xyz_to_camera, M_XYZ_TO_CAM)
    assert b.systematic == 0.03
    assert band_for_mosaic(_fake_mosaic(source=None), "luminance").source == "Y from the colour matrix"


@pytest.mark.parametrize("name, k", [("red", 0), ("green", 1), ("blue", 2)])
def test_single_colour_bands(name, k):
    from estimator.colour.bands import band_for_mosaic
    b = band_for_mosaic(_fake_mosaic(), name)
    one = [0.0, 0.0, 0.0]
    one[k] = 1.0
    steps = (0.001, 0.002, 0.004, 0.002)
    expect = tuple(one[c] / (2 if col == 1 else 1) / steps[i]
                   for i, c, col in ((0, 0, 0), (1, 1, 1), (2, 2, 2), (3, 1, 1)))
    assert b.weights == pytest.approx(expect)
    assert (b.name, b.fallback, b.xyz_to_camera, b.systematic) == (name, False, None, 0.0)
    assert b.source == f"the {name} channel"


def test_channels_band_and_missing_matrix():
    from estimator.colour.bands import band_for_mosaic, rgb_weights
    b = band_for_mosaic(_fake_mosaic(), "channels")
    assert (b.name, b.weights, b.fallback) == ("channels", None, False)
    b = band_for_mosaic(_fake_mosaic(matrix=None), "luminance")
    assert (b.name, b.weights, b.fallback, b.systematic) == ("luminance", None, True, 0.0)
    assert "no colour matrix" in b.source
    singular = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]])
    assert band_for_mosaic(_fake_mosaic(matrix=singular), "luminance").fallback
    # the (R + 2G + B) / 4 mix of v0.1 for demosaiced data
    assert rgb_weights("channels", None) == ((0.25, 0.5, 0.25), "v0.1 channel mix (R + 2G + B) / 4",
                                             None, False)  # asked for: not a fallback
    w, source, m, fb = rgb_weights("luminance", _fake_mosaic(matrix=None).metadata)
    assert (w, m, fb) == ((0.25, 0.5, 0.25), None, True)


@pytest.mark.parametrize("band, name, fallback", [("luminance", "luminance", True),
                                                  ("green", "channels", False),
                                                  ("channels", "channels", False)])
def test_a_cfa_of_other_colours_combines_channels(band, name, fallback):
    from estimator.colour.bands import band_for_mosaic
    b = band_for_mosaic(_fake_mosaic(names=("C", "Y", "M", "G")), band)
    assert (b.name, b.weights, b.xyz_to_camera, b.fallback) == (name, None, None, fallback)
    assert "inverse-variance channel combination" in b.source  # what the report shows


def test_unknown_band_names_the_choices():
    from estimator.colour.bands import band_for_mosaic
    for f in (lambda: band_for_mosaic(_fake_mosaic(), "infrared"),
              lambda: image_band(LinearImage.from_values(np.ones((4, 4))), "infrared")):
        with pytest.raises(ValueError) as e:
            f()
        assert str(e.value) == ("unknown band 'infrared'; use one of luminance, green, red, "
                                "blue, channels")


def test_image_band_of_demosaiced_data():
    v = LinearImage.from_values(np.ones((4, 4)))
    b = image_band(v, "green")
    assert (b.name, b.weights, b.fallback) == ("green", (1.0,), False)
    assert "single channel" in b.source
    vb = Band("luminance", (1.0,), "decoded as Y", M_XYZ_TO_CAM, False)
    assert image_band(LinearImage.from_values(np.ones((4, 4)), values_band=vb), "green") is vb
