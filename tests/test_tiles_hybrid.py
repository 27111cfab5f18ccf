"""Non-solid regions of a Bayer mosaic: whole tiles from raw tile sums, boundary tiles pixel
by pixel (tiles.window_tile_sums), against the generic per-pixel path on the same pixels.

The generic path is forced by a vignetting gain of exactly 1 (raw counts cannot be
corrected, so such an image has no raw tile sums; dividing by 1 changes no value).
"""

import numpy as np
import pytest
from conftest import mosaic_image

from estimator.io.image import LinearImage
from estimator.measure.ratio import measure_ratio
from estimator.measure.regions import parse_region_list, to_window_mask
from estimator.measure.tiles import WindowMask, window_tile_sums
from estimator.synth import scenes as synth

H, W = 203, 301  # odd: partial tiles at the frame's bottom and right edges


class _UnitGain:
    rel_sd = 0.0

    def window(self, y0, y1, x0, x1):
        return np.ones((y1 - y0, x1 - x0), np.float32)


def _mosaic(black, white, saturation, pattern=((0, 1), (3, 2)), names=("R", "G", "B", "G2"),
            seed=1):
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, white + 1, (H, W)).astype(np.uint16)
    counts[60:75, 100:140] = white  # a clipped blob across tiles, besides scattered clips
    return LinearImage.from_mosaic(counts, np.array(pattern), black_level=black, white_level=white,
                                   saturation_level=saturation, channel_names=names)


def _regions():
    """Polygons and rectangle unions with odd and even window origins, and mask regions."""
    specs = {
        "polygon odd origin": [{"polygon": [[17, 9], [180, 31], [151, 190], [33, 141]]}],
        "polygon even origin to the edges": [{"polygon": [[40, 12], [300, 40], [250, 202],
                                                          [60, 170]]}],
        "polygon odd x even y": [{"polygon": [[3, 100], [150, 2], [297, 150], [120, 200]]}],
        "two rectangles": [{"rect": [3, 5, 90, 70]}, {"rect": [121, 100, 297, 199]}],
        "three rectangles overlapping": [{"rect": [10, 11, 60, 91]}, {"rect": [40, 51, 181, 150]},
                                         {"rect": [171, 1, 300, 203]}],
    }
    out = {k: to_window_mask(parse_region_list(v, "lit"), (H, W)) for k, v in specs.items()}
    rng = np.random.default_rng(7)
    m = rng.random((143, 248)) < 0.6
    m[20:100, 30:200] = True  # whole tiles inside a ragged mask
    out["mask image"] = WindowMask(7, 150, 13, 261, m)
    line = np.zeros((120, 150), bool)
    line[np.arange(120), np.arange(120)] = True  # no whole tile at all
    out["thin line"] = WindowMask(31, 151, 101, 251, line)
    return out


REGIONS = _regions()


def _generic(img, wm, tile):
    return window_tile_sums(img.with_gain(_UnitGain()), wm, tile)


def test_regions_are_not_solid_and_reach_partial_and_whole_tiles():
    for name, wm in REGIONS.items():
        assert not wm.is_solid, name
    assert {wm.y0 % 2 for wm in REGIONS.values()} == {0, 1}
    assert {wm.x0 % 2 for wm in REGIONS.values()} == {0, 1}


@pytest.mark.parametrize("tile", [8, 16])
@pytest.mark.parametrize("pattern,names", [(((0, 1), (3, 2)), ("R", "G", "B", "G2")),
                                           (((1, 0), (2, 1)), ("R", "G", "B"))])
@pytest.mark.parametrize("name", REGIONS)
def test_hybrid_equals_generic_when_normalising_is_exact(name, pattern, names, tile):
    # 1 / (white - black) a power of two: every float32 value is exact, so the two paths
    # must agree to the last bits (a wrong tile, channel, parity or clip would not)
    img = _mosaic(black=256, white=256 + 4096, saturation=4200, pattern=pattern, names=names)
    wm = REGIONS[name]
    assert img.has_raw_tile_sums(tile)
    s, n, c, k = window_tile_sums(img, wm, tile)
    gs, gn, gc, gk = _generic(img, wm, tile)
    assert s.shape == gs.shape == (len(names), c.shape[0])
    np.testing.assert_allclose(s, gs, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(n, gn)
    np.testing.assert_array_equal(k, gk)
    np.testing.assert_array_equal(c, gc)
    assert k.sum() > 0 and n.sum() + k.sum() == wm.count


@pytest.mark.parametrize("tile", [8, 16])
@pytest.mark.parametrize("name", REGIONS)
def test_hybrid_is_the_exact_sum_and_near_generic_otherwise(name, tile):
    # per-cell black levels and a range that is no power of two: the generic path rounds
    # every value to float32 (~6e-8 relative), the raw path sums integers
    black = np.array([[250.0, 261.0], [255.0, 244.0]])
    img = _mosaic(black=black, white=16383, saturation=16000, seed=3)
    wm = REGIONS[name]
    s, n, c, k = window_tile_sums(img, wm, tile)
    gs, gn, _, gk = _generic(img, wm, tile)
    np.testing.assert_array_equal(n, gn)
    np.testing.assert_array_equal(k, gk)
    np.testing.assert_allclose(s, gs, rtol=1e-7, atol=1e-9)
    # the exact reference: (count - black) / (white - black) in float64, pixel by pixel
    counts = img.counts[wm.y0:wm.y1, wm.x0:wm.x1].astype(np.float64)
    yy, xx = np.mgrid[wm.y0:wm.y1, wm.x0:wm.x1]
    b = black.astype(np.float32)[yy % 2, xx % 2]
    r = (np.float32(1.0) / (np.float32(16383) - black.astype(np.float32))).astype(np.float32)
    vals = (counts - b) * r[yy % 2, xx % 2].astype(np.float64)
    use = wm.mask & (counts < 16000)
    ntx = -(-(wm.x1 - wm.x0) // tile)
    tid = ((yy - wm.y0) // tile) * ntx + (xx - wm.x0) // tile
    ch = np.array([[0, 1], [3, 2]])[yy % 2, xx % 2]
    G = c.shape[0]
    want = np.bincount((ch * G + tid)[use], weights=vals[use], minlength=4 * G).reshape(4, G)
    np.testing.assert_allclose(s, want, rtol=1e-12, atol=1e-12)


def test_rectangles_keep_the_raw_path_bit_for_bit():
    img = _mosaic(black=256, white=16383, saturation=16000)
    for y0, y1, x0, x1 in [(3, 190, 5, 298), (0, H, 0, W), (10, 20, 11, 13)]:
        got = window_tile_sums(img, WindowMask.rectangle(y0, y1, x0, x1), 16)
        for a, b in zip(got, img.raw_tile_sums(y0, y1, x0, x1, 16)):
            np.testing.assert_array_equal(a, b)


def test_polygon_measurement_holds_the_truth():
    scene = synth.render_scene(synth.SceneSpec(width=256, height=192, seed=4),
                               synth.CameraSpec(clip_fraction=0.05))
    img = mosaic_image(scene.counts, scene.camera)
    # inside lit [134, 249) x [7, 185) and shadow [7, 122) x [7, 185), odd vertices
    lit = to_window_mask(parse_region_list(
        [{"polygon": [[137, 9], [247, 20], [236, 183], [151, 170]]}], "lit"), img.frame_shape)
    shadow = to_window_mask(parse_region_list(
        [{"polygon": [[9, 13], [119, 8], [100, 183], [15, 160]]},
         {"rect": [30, 100, 111, 151]}], "shadow"), img.frame_shape)
    assert not lit.is_solid and not shadow.is_solid
    m = measure_ratio(img, lit, shadow)
    truth = scene.truth()["ratio"]
    # a quarter of the lit pixels clip: the rest's mean is biased low (-0.7%) and flagged; a
    # grey world's interval has no band systematic to hide that (issue 28), so not in it
    assert "clipped" in m.flag_names and m.ratio < truth
    assert m.ratio == pytest.approx(truth, rel=0.02)
    assert m.n_lit_saturated > 0
    g = measure_ratio(img.with_gain(_UnitGain()), lit, shadow)
    assert m.ratio == pytest.approx(g.ratio, rel=1e-9)
    assert m.ratio_ci == pytest.approx(g.ratio_ci, rel=1e-9)
    assert (m.n_lit, m.n_shadow, m.n_lit_saturated) == (g.n_lit, g.n_shadow, g.n_lit_saturated)
