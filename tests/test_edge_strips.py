"""The edge method on large regions sums its half-size tiles only in strips along the edge:
the same pairs, hence the same estimate to the last bit, as summing the whole regions."""

import math

import numpy as np
import pytest
from conftest import mosaic_image as _image
from conftest import scene_masks as _masks

from estimator.errors import RegionError
from estimator.measure import estimators
from estimator.measure import ratio as measure
from estimator.measure.ratio import measure_ratio
from estimator.measure.regions import Rect, to_window_mask
from estimator.measure.tiles import WindowMask, edge_strip
from estimator.synth import scenes as synth


def _both(monkeypatch, img, lit, shadow, calls=None):
    """(strips, whole regions): the edge measurement both ways, or the error each raised.

    `calls` (a dict) gets how often the strip run summed strips and whole regions.
    """
    calls = {} if calls is None else calls
    counted = {"strips": estimators.edge_strip_stats, "whole": estimators.region_tile_stats}

    def spy(name):
        def f(*a, **k):
            calls[name] = calls.get(name, 0) + 1
            return counted[name](*a, **k)
        return f

    out = []
    for limit in (0, 1 << 60):
        monkeypatch.setattr(measure, "EDGE_STRIP_MIN_PIXELS", limit)
        with monkeypatch.context() as m:
            if limit == 0:
                m.setattr(estimators, "edge_strip_stats", spy("strips"))
                m.setattr(estimators, "region_tile_stats", spy("whole"))
            try:
                out.append(measure_ratio(img, lit, shadow, "edge"))
            except RegionError as exc:
                out.append(str(exc))
    return out


def _same_estimate(a, b):
    assert not isinstance(a, str) and not isinstance(b, str), (a, b)
    assert a.ratio == b.ratio and a.ratio_ci == b.ratio_ci
    assert a.log_ratio_se == b.log_ratio_se and a.n_tiles == b.n_tiles
    assert a.channels == b.channels
    assert a.ratio_ci_statistical == b.ratio_ci_statistical


@pytest.mark.parametrize("angle, texture, seed", [
    (0.0, "uniform", 1), (0.35, "noise", 2), (1.2, "tiles", 3), (-0.6, "uniform", 4),
    (math.pi / 2, "noise", 5)])
def test_strips_give_the_whole_regions_estimate(monkeypatch, angle, texture, seed):
    spec = synth.SceneSpec(width=448, height=320, edge_angle_rad=angle, texture=texture, seed=seed)
    scene = synth.render_scene(spec)
    img = _image(scene.counts, scene.camera)
    lit, shadow = _masks(scene, img)
    calls = {}
    strips, whole = _both(monkeypatch, img, lit, shadow, calls)
    _same_estimate(strips, whole)
    assert 2.0 < strips.ratio < 10.0
    assert calls == {"strips": 1}  # one strip pass sufficed: no whole-region sums


def _rect_image(seed=0, h=400, w=520):
    spec = synth.SceneSpec(width=w, height=h, seed=seed)
    scene = synth.render_scene(spec)
    return scene, _image(scene.counts, scene.camera)


@pytest.mark.parametrize("lit_box, shadow_box", [
    ((0, 400, 300, 520), (0, 400, 0, 250)),        # side by side, a 50 px band between
    ((0, 180, 300, 520), (200, 400, 0, 280)),      # diagonal: only corners face each other
    ((3, 397, 261, 517), (5, 391, 7, 259)),        # odd offsets, partial last tiles
])
def test_strips_of_rectangles_in_any_placement(monkeypatch, lit_box, shadow_box):
    _, img = _rect_image()
    lit = WindowMask.rectangle(*lit_box)
    shadow = WindowMask.rectangle(*shadow_box)
    strips, whole = _both(monkeypatch, img, lit, shadow)
    if isinstance(whole, str):
        assert strips == whole
    else:
        _same_estimate(strips, whole)


def test_regions_too_far_apart_get_the_same_refusal(monkeypatch):
    _, img = _rect_image(w=900)
    strips, whole = _both(monkeypatch, img, WindowMask.rectangle(0, 400, 700, 900),
                          WindowMask.rectangle(0, 400, 0, 150))
    assert isinstance(whole, str) and "apart" in whole
    assert strips == whole


def test_clipped_tiles_along_the_edge_widen_the_strip(monkeypatch):
    # the lit tiles nearest the shadow are clipped, so the first full ones lie further in:
    # beyond the first strip's reach (16 tiles) the strip grows; too far, both refuse
    scene, _ = _rect_image(seed=3, h=1100, w=600)  # tall: 0.1 x span allows ~110 px apart
    passes = {}
    for band in (40, 90, 100):
        c = scene.counts.copy()
        c[:, 260:260 + band] = scene.camera.white_level
        img = _image(c, scene.camera)
        calls = {}
        strips, whole = _both(monkeypatch, img, WindowMask.rectangle(0, 1100, 260, 600),
                              WindowMask.rectangle(0, 1100, 0, 250), calls)
        passes[band] = calls
        if band == 100:
            assert isinstance(whole, str) and strips == whole
        else:
            _same_estimate(strips, whole)
    assert passes[40] == {"strips": 1}  # within the first strip's reach
    assert passes[90] == {"strips": 2}  # beyond it: a wider strip, still no whole regions


def test_polygon_regions(monkeypatch):
    scene, img = _rect_image(seed=7)
    shape = img.frame_shape
    lit = to_window_mask([Rect(262, 20, 480, 170), Rect(280, 200, 480, 380)], shape, 1, "lit")
    yy, xx = np.mgrid[0:400, 0:250]
    tri = WindowMask(0, 400, 0, 250, (xx < 250 - yy * 0.05))
    strips, whole = _both(monkeypatch, img, lit, tri)
    _same_estimate(strips, whole)


@pytest.mark.parametrize("tile, reach", [(8, 64.0), (4, 10.0), (8, 0.0), (16, 300.0)])
def test_edge_strip_holds_every_tile_within_reach_on_the_region_s_own_grid(tile, reach):
    rng = np.random.default_rng(tile + int(reach))
    for _ in range(40):
        y0, x0 = rng.integers(0, 50, 2)
        wm = WindowMask.rectangle(y0, y0 + int(rng.integers(20, 300)), x0,
                                  x0 + int(rng.integers(20, 300)))
        oy, ox = rng.integers(0, 400, 2)
        other = WindowMask.rectangle(oy, oy + int(rng.integers(5, 200)), ox,
                                     ox + int(rng.integers(5, 200)))
        strip = edge_strip(wm, other, tile, reach) or wm

        def centres(w):
            ty = np.arange(-(-(w.y1 - w.y0) // tile))
            tx = np.arange(-(-(w.x1 - w.x0) // tile))
            cy, cx = np.meshgrid(w.y0 + (ty + 0.5) * tile, w.x0 + (tx + 0.5) * tile, indexing="ij")
            return np.stack([cy.ravel(), cx.ravel()], 1)

        mine, theirs = centres(wm), centres(other)
        d = np.sqrt(((mine[:, None, :] - theirs[None, :, :]) ** 2).sum(-1)).min(axis=1)
        start = mine[d <= reach] - tile / 2  # each needed tile's first pixel
        if strip.y1 == strip.y0 or strip.x1 == strip.x0:
            assert start.size == 0  # an empty strip: no tile within reach
            continue
        assert (strip.y0 - wm.y0) % tile == 0 and (strip.x0 - wm.x0) % tile == 0
        assert (strip.y1 == wm.y1 or (strip.y1 - wm.y0) % tile == 0)
        assert (strip.x1 == wm.x1 or (strip.x1 - wm.x0) % tile == 0)
        assert wm.y0 <= strip.y0 <= strip.y1 <= wm.y1 and wm.x0 <= strip.x0 <= strip.x1 <= wm.x1
        inside = ((start[:, 0] >= strip.y0) & (start[:, 0] < strip.y1)
                  & (start[:, 1] >= strip.x0) & (start[:, 1] < strip.x1))
        assert inside.all()


def test_small_regions_keep_half_size_tiles_everywhere():
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96, occluder_height_px=100))
    img = _image(scene.counts, scene.camera)
    lit, shadow = _masks(scene, img)
    assert min(lit.count, shadow.count) < measure.EDGE_STRIP_MIN_PIXELS
    m = measure_ratio(img, lit, shadow, "edge")
    full = measure_ratio(img, lit, shadow, "mean", tile=8)
    assert m.n_lit == full.n_lit  # the few_pixels flag counts the same (half-size) tiles
    assert ("few_pixels" in m.flag_names) == ("few_pixels" in full.flag_names)


def test_fine_tile_box_is_the_whole_regions_fine_tiles_box():
    """The far-apart test's extent: exactly that of the half-size tiles holding pixels, also
    when the first rows are clipped, a region's size is odd modulo the tile, or it is a mask."""
    from estimator.measure.tiles import fine_tile_box, region_tile_stats
    from estimator.stats.nearest import bounding_box
    rng = np.random.default_rng(11)
    scene = synth.render_scene(synth.SceneSpec(width=320, height=256, seed=2))
    for trial in range(60):
        counts = scene.counts.copy()
        y0, x0 = (int(v) for v in rng.integers(0, 60, 2))
        y1, x1 = y0 + int(rng.integers(20, 190)), x0 + int(rng.integers(20, 250))
        if trial % 3 == 0:  # clipped bands at the region's edges
            counts[y0:y0 + int(rng.integers(1, 12)), :] = scene.camera.white_level
            counts[:, x1 - int(rng.integers(1, 12)):x1] = scene.camera.white_level
        img = _image(counts, scene.camera)
        if trial % 2:
            wm = WindowMask.rectangle(y0, y1, x0, x1)
        else:
            mask = rng.random((y1 - y0, x1 - x0)) < 0.02  # sparse: edge tiles often empty
            mask[rng.integers(0, y1 - y0), :] = True
            wm = WindowMask(y0, y1, x0, x1, mask)
        coarse = region_tile_stats(img, wm, 16)
        fine = region_tile_stats(img, wm, 8)
        if not coarse.n_tiles:
            continue
        lo, hi = fine_tile_box(img, wm, coarse, 8)
        want_lo, want_hi = bounding_box(fine.centers)
        assert np.array_equal(lo, want_lo) and np.array_equal(hi, want_hi), trial


def test_strips_refuse_far_regions_at_the_whole_regions_threshold(monkeypatch):
    # the far-apart threshold (0.1 x the regions' span) between the 16 px and the 8 px
    # tiles' spans (top rows clipped, an odd height): the strips use the 8 px one too
    scene, _ = _rect_image(seed=3, h=1106, w=600)
    c = scene.counts.copy()
    c[0:8, :] = scene.camera.white_level
    c[:, 263:263 + 85] = scene.camera.white_level  # the lit side's first tiles clipped
    img = _image(c, scene.camera)
    strips, whole = _both(monkeypatch, img, WindowMask.rectangle(0, 1105, 263, 600),
                          WindowMask.rectangle(0, 1105, 0, 250))
    assert isinstance(whole, str) and "apart" in whole
    assert strips == whole


@pytest.mark.parametrize("rows, clipped_rows, solid", [(6, 0, False), (22, 16, False),
                                                      (6, 0, True), (21, 0, False)])
def test_fine_tile_box_of_a_region_shorter_than_a_tile_line(rows, clipped_rows, solid):
    """Counted pixels only in a last coarse line shorter than a fine tile (a thin mask
    region, or one clipped above): the bands stay inside the region."""
    from estimator.io.image import LinearImage
    from estimator.measure.tiles import fine_tile_box, region_tile_stats
    from estimator.stats.nearest import bounding_box
    vals = np.full((64, 64), 0.2, np.float32)
    sat = np.zeros(vals.shape, bool)
    sat[10:10 + clipped_rows, :] = True
    img = LinearImage.from_values(vals, saturated=sat)
    mask = np.ones((rows, 40), bool)
    mask[0, 0] = mask[-1, -1] = False
    wm = WindowMask.rectangle(10, 10 + rows, 0, 40) if solid else WindowMask(10, 10 + rows, 0, 40, mask)
    lo, hi = fine_tile_box(img, wm, region_tile_stats(img, wm, 16, with_noise=False), 8)
    want = bounding_box(region_tile_stats(img, wm, 8, with_noise=False).centers)
    assert np.array_equal(lo, want[0]) and np.array_equal(hi, want[1])
