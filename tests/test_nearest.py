"""nearest_within on sets that surround each other, and merge_grid, against brute force."""

import numpy as np
import pytest

from estimator.measure.tiles import merge_grid
from estimator.stats.nearest import nearest_within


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
    from estimator.stats.nearest import bounding_box
    p = np.random.default_rng(4).normal(size=(1001, 2)) * [3.0, 50.0]
    lo, hi = bounding_box(p)
    assert np.array_equal(lo, p.min(axis=0)) and np.array_equal(hi, p.max(axis=0))


@pytest.mark.parametrize("offset", [0.0, 4.0, 3.0, 8.0, 12.5])
def test_grid_distance_is_brute_force_on_any_grid_subset(offset):
    """Shifted grids (offset = pitch/2 rounds half to even in the boundary's index), holes,
    points inside the set's hull, and points that are the set's own interior points."""
    from estimator.stats.nearest import grid_distance, nearest_distance
    rng = np.random.default_rng(int(offset * 10))
    pitch = 8.0
    yy, xx = np.mgrid[0:40, 0:50]
    grid = np.stack([offset + (yy.ravel() + 0.5) * pitch, offset + (xx.ravel() + 0.5) * pitch], 1)
    for keep_fraction in (1.0, 0.97, 0.6):
        keep = rng.random(grid.shape[0]) < keep_fraction
        keep &= (abs(yy.ravel() - 20) < 15) & (abs(xx.ravel() - 25) < 18)
        others = grid[keep]
        pts = np.concatenate([grid[~keep][::3], others[::17],  # own points, interior too
                              rng.uniform(-50, 450, (200, 2))])
        want = nearest_distance(pts, others)[0]
        got = grid_distance(pts, others, pitch)
        assert np.array_equal(got, want)
    assert (got == 0).sum() >= others[::17].shape[0]


def test_fit_illumination_with_pitches_is_the_same_fit():
    from conftest import mosaic_image, scene_masks

    from estimator.measure.illumination import fit_illumination
    from estimator.measure.tiles import coarsen, region_tile_stats
    from estimator.synth import scenes as synth
    scene = synth.render_scene(synth.SceneSpec(width=640, height=480, edge_angle_rad=0.5,
                                               texture="noise", vignetting=0.3))
    img = mosaic_image(scene.counts, scene.camera)
    lit, shadow = scene_masks(scene, img)
    (lc, tl), (sc, ts) = (coarsen(region_tile_stats(img, lit, 4), 4),
                          coarsen(region_tile_stats(img, shadow, 4), 4))
    assert lc.n_tiles > 100 and sc.n_tiles > 100
    a = fit_illumination(lc, sc, max(tl, ts), img.shape)
    b = fit_illumination(lc, sc, max(tl, ts), img.shape, pitches=(tl, ts))
    assert a == b


def test_nearest_within_points_inside_the_set_and_ties_as_brute_force():
    """Lit tiles in holes of a shadow grid, on cell corners (four-way ties) and inside the
    cells of interior tiles: the same minimum, picks and first nearest as brute force."""
    from estimator.stats.nearest import nearest_distance
    gy, gx = np.mgrid[0:120, 0:120]
    shadow = np.stack([(gy.ravel() + 0.5) * 8, (gx.ravel() + 0.5) * 8], 1)
    holes = ((gy.ravel() % 9 == 4) & (gx.ravel() % 9 == 4))
    shadow = shadow[~holes]
    specks = np.stack([(gy.ravel()[holes] + 1.0) * 8, (gx.ravel()[holes] + 1.0) * 8], 1)  # corners
    inner = np.array([[60.5 * 8 + 3, 60.5 * 8 + 3], [30.5 * 8 - 4, 31.5 * 8 + 4]])  # in interior cells
    far = np.stack([np.full(200, 2000.0), np.arange(200) * 8.0], 1)
    pts = np.concatenate([specks, inner, far])
    assert pts.shape[0] * shadow.shape[0] > 4_000_000  # the grid path

    def reach_of(d):
        return d + max(12.0, 0.25 * d)

    dmin, picked, near = nearest_within(pts, shadow, 8, reach_of)
    dist, first = nearest_distance(pts, shadow, brute_force_limit=10**12)
    assert dmin == dist.min()
    assert np.array_equal(picked, np.flatnonzero(dist <= reach_of(dist.min())))
    assert np.array_equal(near, first[picked])
    from estimator.stats.nearest import grid_distance
    assert np.array_equal(grid_distance(pts, shadow, 8), dist)


@pytest.mark.parametrize("pitch, offset, repeats", [(8.0, 0.0, True), (5.906883575642698, 0.37, False),
                                                    (0.8045, -3.3, True)])
def test_grid_searches_on_inexact_grids_and_repeated_points_as_brute_force(pitch, offset, repeats):
    """Pitches and offsets that are not exact floats (points on cell edges round either
    way), and a set that holds some points twice (ties: the lowest index)."""
    from estimator.stats.nearest import grid_distance, nearest_distance
    rng = np.random.default_rng(int(pitch * 100))
    gy, gx = np.mgrid[0:70, 0:70]
    keep = rng.random(gy.size) > 0.15
    others = np.stack([offset + (gy.ravel() + 0.5) * pitch, offset + (gx.ravel() + 0.5) * pitch],
                      1)[keep]
    if repeats:
        others = np.concatenate([others, others[rng.integers(0, len(others), 40)]])
    lo, hi = others.min(0), others.max(0)
    on_edges = others[rng.integers(0, len(others), 600)] + pitch * rng.choice(
        [-0.5, 0.0, 0.5], (600, 2))
    pts = np.concatenate([on_edges, rng.uniform(lo - 3 * pitch, hi + 3 * pitch, (1000, 2))])
    assert pts.shape[0] * others.shape[0] > 4_000_000

    def reach_of(d):
        return d + max(1.5 * pitch, 0.25 * d)

    dist, first = nearest_distance(pts, others, brute_force_limit=10**12)
    assert np.array_equal(grid_distance(pts, others, pitch), dist)
    dmin, picked, near = nearest_within(pts, others, pitch, reach_of)
    assert dmin == dist.min()
    assert np.array_equal(picked, np.flatnonzero(dist <= reach_of(dist.min())))
    assert np.array_equal(near, first[picked])
