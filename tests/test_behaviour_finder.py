"""The region finder's weak spots (issue 29): lit and shadow blocks at exactly the band
distance, the edge band's width on a known transition, the bounded distance transform at
its cap on short maps.

Truth: a sharp step between two flat levels, whose only spread is the finder's own
Gaussian smoothing (sigma = 1 block, radius 4): the smoothed log profile moves by
``gap * w(k)`` between distances k and k+1 from the edge (w: the kernel's weights), so the
transition ends at the first k with ``w(k) < 0.2%`` of the gap; Euclidean distances by hand.
"""

import math

import numpy as np
import pytest

from estimator.io.image import LinearImage
from estimator.measure.blockmap import distance_to
from estimator.measure.regions import find_regions

EDGE = 48                                  # first lit column of the 96-column step image


def _step(noise=0.01, seed=0, rows=80, cols=96):
    rng = np.random.default_rng(seed)
    v = np.where(np.arange(cols) < EDGE, 0.1, 0.5)[None, :] * np.ones((rows, 1))
    return LinearImage.from_values(v * (1.0 + rng.normal(0.0, noise, v.shape)))


def _boundaries(labels, band):
    """Per row: the last shadow-class block s implied by each side of the edge band.

    The shadow class ends at s, the lit one starts at s + 1; a shadow block is kept when
    its distance to the lit class is > band (last kept: s - band), a lit one when its
    distance to the shadow class is > band (first kept: s + 1 + band). Rows but the
    first and last (the opening with a cross drops the corners); 5 (noise floor) is shadow.
    """
    out = []
    for row in labels[1:-1]:
        shadow, lit = np.flatnonzero((row == 1) | (row == 5)), np.flatnonzero(row == 2)
        assert shadow.max() < lit.min() and (row[shadow.max() + 1:lit.min()] == 3).all()
        out.append((int(shadow.max()) + band, int(lit.min()) - band - 1))
    return out


def _check_band(found, block, band):
    assert (found.block, found.band_blocks) == (block, band)
    e = EDGE // block                       # first lit block column; the last shadow is e - 1
    for from_shadow, from_lit in _boundaries(found.labels, band):
        # both sides give the same class boundary: 2 band blocks of edge band between them
        assert from_shadow == from_lit
        # at the step (the block just below it is smoothed to 30% of the gap, where Otsu's
        # bin-centre threshold may put it either side)
        assert from_shadow in (e - 1, e - 2)


# --------------------------------------------------------- the band distance
@pytest.mark.parametrize("band_px, target_blocks, block, band", [
    (4, 300_000, 1, 5), (4.5, 300_000, 1, 6), (1, 300_000, 1, 2), (4, 2_000, 2, 3),
    (5, 2_000, 2, 4)])
def test_blocks_at_exactly_the_band_distance_are_left_out(band_px, target_blocks, block, band):
    """band = ceil(band_px / block) + 1 blocks; a lit block is kept only when its distance to
    the shadow class is > band, a shadow block when its distance to the lit one is: at
    exactly band it is edge band (3)."""
    _check_band(find_regions(_step(), band_px=band_px, target_blocks=target_blocks), block, band)


# ----------------------------------------------------------- the edge band
def test_the_edge_band_of_a_sharp_step_is_the_smoothing_reach_plus_two():
    """No band given: the transition is the distance where the smoothed profile's step per
    block, gap * w(k), first falls below 0.2% of the gap (three blocks running); the band
    adds 2 blocks."""
    x = np.arange(-4, 5)
    w = np.exp(-0.5 * x ** 2)
    w = w / w.sum()
    weights = dict(zip(x.tolist(), w.tolist()))
    transition = next(k for k in range(1, 5) if weights[k] < 0.002)   # w(4) = 1.3e-4
    assert transition == 4
    _check_band(find_regions(_step()), 1, transition + 2)
    _check_band(find_regions(_step(seed=3), target_blocks=2_000), 2, transition + 2)


# ------------------------------------------------- the distance transform's cap
@pytest.mark.parametrize("rows", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("limit", [2, 3.5, 10, 200])
def test_bounded_distance_on_short_maps_is_exact_within_the_limit(rows, limit):
    """One True cell in the top row of a map of few rows: every row must be searched
    (the row loop stops at min(cap, rows - 1)); within the limit the distance is the
    hypotenuse exactly, beyond it only above the limit."""
    m = np.zeros((rows, 40), bool)
    m[0, 7] = True
    d = distance_to(m, limit)
    yy, xx = np.mgrid[:rows, :40]
    exact = np.hypot(yy, xx - 7)
    near = exact <= limit
    assert np.array_equal(d[near], exact[near])
    assert np.all(d[~near] > limit)


@pytest.mark.parametrize("limit", [3, 4.0, 6])
def test_bounded_distance_at_exactly_the_limit_and_one_past_it(limit):
    """A cell at exactly `limit` (along a row, a column, or a 3-4-5 diagonal) is exact; one a
    cell farther is reported above the limit, never clamped to it."""
    n = 2 * int(limit) + 12
    m = np.zeros((n, n), bool)
    m[0, 0] = True
    d = distance_to(m, limit)
    L = int(limit)
    assert d[0, L] == L and d[L, 0] == L
    assert d[0, L + 1] > limit and d[L + 1, 0] > limit
    if limit == 6:
        assert d[3, 4] == 5.0 and d[0, 7] > 6 and d[6, 1] > 6
    # rows beyond the cap are not searched, but rows within it are, on maps just that short
    short = np.zeros((L + 1, 3 * n), bool)
    short[0, n] = True
    ds = distance_to(short, limit)
    assert ds[L, n] == L
    assert ds[L, n + 1] == pytest.approx(math.hypot(L, 1)) if math.hypot(L, 1) <= limit \
        else ds[L, n + 1] > limit
