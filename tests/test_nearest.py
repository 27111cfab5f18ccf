"""nearest_within on sets that surround each other, and merge_grid, against brute force."""

import numpy as np
import pytest

from estimator._stats import nearest_within
from estimator.tiles import merge_grid


def test_a_lit_ring_around_a_shadow_square_pairs_as_brute_force_does():
    """Many lit points lie inside the shadow's bounding box (bound 0): the exact-minimum
    search must still find the smallest distance and the first nearest of every point."""
    yy, xx = np.mgrid[0:80, 0:80]
    pts = np.stack([(yy.ravel() + 0.5) * 8, (xx.ravel() + 0.5) * 8], axis=1)
    inner = (abs(yy.ravel() - 40) < 20) & (abs(xx.ravel() - 40) < 20)
    shadow = pts[inner]
    ring = pts[~inner & (abs(yy.ravel() - 40) < 26) & (abs(xx.ravel() - 40) < 26)]
    ring = np.concatenate([ring, pts[:1] + 1000.0])  # and one far point, outside every bbox
    assert ring.shape[0] * shadow.shape[0] > 1_000_000

    def reach_of(d):
        return d + 12.0

    dmin, picked, near = nearest_within(ring, shadow, 8, reach_of)
    full = np.sqrt(((ring[:, None, :] - shadow[None, :, :]) ** 2).sum(-1))
    best = full.min(axis=1)
    assert dmin == best.min() == 8.0
    assert np.array_equal(np.sort(picked), np.flatnonzero(best <= 20.0))
    assert np.array_equal(near, np.argmin(full[picked], axis=1))  # ties: the first, as argmin


def test_merge_grid_sums_cells_and_orders_them_row_major():
    rng = np.random.default_rng(2)
    iy, ix = rng.integers(3, 9, 200), rng.integers(-4, 5, 200)
    sums, counts = rng.random((2, 200)), rng.integers(1, 5, (2, 200)).astype(float)
    s, n, centers = merge_grid(sums, counts, iy, ix, 16.0)
    cells = sorted(set(zip(iy.tolist(), ix.tolist())))
    assert centers.tolist() == [[(y + 0.5) * 16.0, (x + 0.5) * 16.0] for y, x in cells]
    for k, (y, x) in enumerate(cells):
        sel = (iy == y) & (ix == x)
        assert s[:, k] == pytest.approx(sums[:, sel].sum(axis=1), rel=1e-15)
        assert np.array_equal(n[:, k], counts[:, sel].sum(axis=1))


def test_bounding_box_is_the_columns_min_and_max():
    from estimator._stats import bounding_box
    p = np.random.default_rng(4).normal(size=(1001, 2)) * [3.0, 50.0]
    lo, hi = bounding_box(p)
    assert np.array_equal(lo, p.min(axis=0)) and np.array_equal(hi, p.max(axis=0))
