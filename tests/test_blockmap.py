"""The region finder's numpy operations equal scipy.ndimage's and scikit-image's."""

import numpy as np
import pytest

from estimator.measure import blockmap as bm

ndimage = pytest.importorskip("scipy.ndimage")
skfilters = pytest.importorskip("skimage.filters")
skmeasure = pytest.importorskip("skimage.measure")
skmorph = pytest.importorskip("skimage.morphology")

SHAPES = [(5, 9), (37, 53), (120, 90)]


def _masks(shape, seed):
    """Random speckle at several densities and smooth blobs (long, winding components)."""
    rng = np.random.default_rng(seed)
    out = [rng.random(shape) < d for d in (0.2, 0.5, 0.8, 0.95)]
    field = ndimage.gaussian_filter(rng.normal(size=shape), 3.0)
    out += [field > 0, field > np.quantile(field, 0.9)]
    return out


@pytest.mark.parametrize("shape", SHAPES)
def test_gaussian_is_scikit_images_to_the_bit(shape):
    a = np.random.default_rng(0).normal(size=shape).cumsum(axis=0)
    for sigma in (1.0, 0.7, 2.0):
        ref = skfilters.gaussian(a, sigma=sigma, preserve_range=True)
        assert np.array_equal(bm.gaussian_nearest(a, sigma), ref)


def test_gaussian_keeps_a_constant_and_spreads_a_point_by_sigma():
    assert np.allclose(bm.gaussian_nearest(np.full((20, 30), 3.5)), 3.5, rtol=0, atol=1e-14)
    point = np.zeros((41, 41))
    point[20, 20] = 1.0
    g = bm.gaussian_nearest(point, sigma=2.0)
    y = np.arange(41) - 20
    var_y = np.sum(g.sum(axis=1) * y**2)  # a truncated Gaussian of sigma 2: variance just under 4
    assert g.sum() == pytest.approx(1.0, abs=1e-12)
    assert 3.9 < var_y < 4.0


def test_otsu_is_scikit_images():
    rng = np.random.default_rng(3)
    for n_lo, n_hi, gap in [(2500, 2500, 5.0), (400, 9000, 3.0), (50, 50, 0.5), (7, 3, 10.0)]:
        v = np.r_[rng.normal(0, 1, n_lo), rng.normal(gap, 2, n_hi)]
        assert bm.otsu_threshold(v) == skfilters.threshold_otsu(v)
    assert bm.otsu_threshold(np.full(10, 2.5)) == 2.5


def test_otsu_splits_two_separated_groups_between_them():
    v = np.r_[np.zeros(100), np.ones(300) * 10.0]
    assert 0.0 <= bm.otsu_threshold(v) < 10.0


@pytest.mark.parametrize("shape", SHAPES)
def test_opening_is_scipys_with_the_cross(shape):
    cross = skmorph.disk(1).astype(bool)
    for m in _masks(shape, 1):
        assert np.array_equal(bm.binary_opening_cross(m), ndimage.binary_opening(m, cross))


def test_opening_removes_a_lone_pixel_and_keeps_a_block():
    m = np.zeros((12, 12), bool)
    m[2, 2] = True
    m[5:10, 5:10] = True
    out = bm.binary_opening_cross(m)
    assert not out[2, 2]
    assert out[6:9, 6:9].all()


@pytest.mark.parametrize("shape", SHAPES)
def test_largest_component_is_scikit_images_label(shape):
    for m in _masks(shape, 2):
        lab = skmeasure.label(m, connectivity=1)
        if lab.max() == 0:
            assert np.array_equal(bm.largest_component(m), m)
            continue
        sizes = np.bincount(lab.ravel())
        sizes[0] = 0
        assert np.array_equal(bm.largest_component(m), lab == np.argmax(sizes))


def test_largest_component_counts_only_edge_neighbours_and_breaks_ties_by_raster_order():
    m = np.zeros((6, 6), bool)
    m[0, 0] = m[1, 1] = True  # diagonal only: two components of one pixel
    assert bm.largest_component(m).sum() == 1 and bm.largest_component(m)[0, 0]
    # a U shape is one component although its arms start as separate runs
    u = np.zeros((5, 7), bool)
    u[0:4, 1] = u[0:4, 5] = True
    u[4, 1:6] = True
    u[0, 3] = True  # a smaller separate piece
    got = bm.largest_component(u)
    assert got.sum() == 4 + 4 + 5 and not got[0, 3]


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("limit", [3, 10.5, 42, 127, 200])  # 200: past int16's reach
def test_distance_is_scipys_within_the_limit_and_beyond_it_above(shape, limit):
    for m in _masks(shape, 4):
        if not m.any():
            continue
        ref = ndimage.distance_transform_edt(~m)
        got = bm.distance_to(m, limit)
        near = ref <= limit
        assert np.array_equal(got[near], ref[near])
        assert np.all(got[~near] > limit)


def test_distance_to_one_point_is_the_hypotenuse():
    m = np.zeros((30, 40), bool)
    m[10, 15] = True
    d = bm.distance_to(m, 100)
    yy, xx = np.mgrid[:30, :40]
    assert np.array_equal(d, np.sqrt((yy - 10) ** 2 + (xx - 15) ** 2))
    with pytest.raises(ValueError, match="at least one True"):
        bm.distance_to(np.zeros((3, 3), bool), 5)
