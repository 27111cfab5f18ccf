"""Statistics helpers against hand-computed values."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from estimator.stats.nearest import nearest_distance
from estimator.stats.robust import BlockIndex, blocked_var, blocked_var_rows, cluster_var


def test_cluster_var_small_sample_correction():
    # G/(G-1) * sum(z^2): 3/2 * (1 + 4 + 9) = 21
    assert cluster_var(np.array([1.0, -2.0, 3.0])) == pytest.approx(21.0)
    assert cluster_var(np.array([5.0])) == float("inf")  # one cluster tells no variance


def _grid(n):
    yy, xx = np.mgrid[0:n, 0:n]
    return np.stack([(yy.ravel() + 0.5) * 16, (xx.ravel() + 0.5) * 16], axis=1)


def test_blocked_var_takes_the_largest_level():
    """Influences constant within 2x2 blocks: level 1 sees them independent, level 2 merged."""
    n = 8
    centers = _grid(n)
    rng = np.random.default_rng(3)
    block_val = rng.normal(size=(n // 2, n // 2))
    infl = np.kron(block_val, np.ones((2, 2))).ravel()
    v1 = cluster_var(infl)
    merged = 4 * block_val.ravel()  # the sums over each 2x2 block
    v2 = cluster_var(merged)
    var, units = blocked_var(infl, centers, 16)
    # 16 blocks of 2x2 pass MIN_BLOCKS; 4 blocks of 4x4 do not
    assert v2 > v1
    assert var == pytest.approx(v2) and units == 16


def test_blocked_var_rows_matches_blocked_var():
    centers = _grid(12)
    rng = np.random.default_rng(4)
    rows = rng.normal(size=(3, centers.shape[0]))
    index = BlockIndex(centers, 16)
    v, u = blocked_var_rows(rows, index)
    for k in range(3):
        vk, uk = blocked_var(rows[k], centers, 16, index)
        assert v[k] == pytest.approx(vk) and u[k] == uk


@pytest.mark.parametrize("limit", [0, 10**9])  # the KD-tree path, then brute force
def test_nearest_distance_both_paths(limit):
    rng = np.random.default_rng(5)
    a, b = rng.uniform(0, 100, (300, 2)), rng.uniform(0, 100, (200, 2))
    d, i = nearest_distance(a, b, brute_force_limit=limit)
    full = np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1))
    assert_allclose(d, full.min(axis=1), rtol=1e-12)
    assert_allclose(full[np.arange(300), i], full.min(axis=1), rtol=1e-12)


def test_histogram_median_and_density_equal_the_array_versions():
    """The raw-count median path gives the pixel path's median exactly, and its density here
    exactly too (on some samples a few ulp apart: test_mut_estimators pins that)."""
    from estimator.measure.estimators import _grouped_median, _Histogram, _median_density

    rng = np.random.default_rng(7)
    for n_levels, n in ((40, 1000), (400, 50_000), (3, 17)):
        levels = np.sort(rng.uniform(0.01, 0.9, n_levels)).astype(np.float32)
        hist = rng.integers(0, 50, n_levels)
        hist[n_levels // 2] += n  # a peak, as camera data have
        values = np.repeat(levels, hist)
        rng.shuffle(values)
        sample = _Histogram(hist, levels)
        step = float(levels[1] - levels[0]) if n_levels > 1 else 0.01
        assert sample.grouped_median(step) == _grouped_median(values, step)
        assert sample.density() == _median_density(values)


def test_nearest_within_a_grid_set_matches_brute_force():
    """Two facing rectangles of tiles (pitch 8) plus a ragged shadow edge: more than the
    brute-force limit of pairs, so the boundary search runs."""
    from estimator.stats.nearest import nearest_within

    yy, xx = np.mgrid[0:60, 0:50]
    lit = np.stack([(yy.ravel() + 0.5) * 8 + 3, (xx.ravel() + 0.5) * 8 + 420], axis=1)
    yy, xx = np.mgrid[0:60, 0:50]
    keep = ~((xx.ravel() > 45) & (yy.ravel() % 7 == 0))  # a ragged edge facing the lit side
    shadow = np.stack([(yy.ravel() + 0.5) * 8, (xx.ravel() + 0.5) * 8], axis=1)[keep]
    assert lit.shape[0] * shadow.shape[0] > 4_000_000

    def reach_of(d):
        return d + 12.0

    dmin, picked, near = nearest_within(lit, shadow, 8, reach_of)
    full = np.sqrt(((lit[:, None, :] - shadow[None, :, :]) ** 2).sum(-1))
    best = full.min(axis=1)
    assert dmin == pytest.approx(best.min(), rel=1e-12)
    assert_allclose(np.sort(picked), np.flatnonzero(best <= best.min() + 12.0))
    assert_allclose(full[picked, near], best[picked], rtol=1e-12)
