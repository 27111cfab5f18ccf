"""One surface in sun and shade, or not: the finder refuses, user regions get `different_surfaces`.

Issue 26, item 1: `--auto` on a photo with no shadow (sky, water, grass) printed 0.72x the
real sun. The scenes are rendered spectrally (tests/surface_scenes.py): which pixels are one
surface in sun and in shade is known.
"""

import io
from dataclasses import replace

import numpy as np
import pytest
import surface_scenes as S

from estimator.cli.command import main
from estimator.colour.spectral import luminance_weights, spectral_scene
from estimator.errors import SegmentationError
from estimator.io.image import Metadata
from estimator.measure import surface
from estimator.measure.flags import expected_excess_band
from estimator.measure.ratio import measure_ratio
from estimator.measure.regions import find_regions
from estimator.measure.tiles import WindowMask, region_tile_stats
from estimator.pipeline import measure_image
from estimator.sample import sample_path

H, W = 400, 600


def _halves(image, gap=40):
    """Left and right halves as lit and shadow, `gap` px clear of the middle and the frame."""
    return (WindowMask.rectangle(gap, H - gap, gap, W // 2 - gap),
            WindowMask.rectangle(gap, H - gap, W // 2 + gap, W - gap))


def test_no_shadow_landscape_is_refused_by_the_finder():
    with pytest.raises(SegmentationError) as exc:
        find_regions(S.landscape())
    msg = str(exc.value)
    assert "not one surface in sun and in shade" in msg and "`sunangle pick`" in msg
    assert "smoother" in msg and "not daylight's" in msg  # sky beside grass fails both tests


def test_no_shadow_landscape_dng_auto_exits_2_with_one_line(tmp_path, capsys):
    path = S.write_dng(S.landscape(), tmp_path / "landscape.dng")
    assert main(["measure", str(path), "--auto"], out=io.StringIO()) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sunangle pick" in err[0]


def test_sky_and_water_against_grass_as_user_regions_are_flagged():
    img = S.landscape()
    lit = WindowMask.rectangle(10, int(0.5 * H), 20, W - 20)       # sky and water
    shadow = WindowMask.rectangle(int(0.6 * H), H - 10, 20, W - 20)  # grass, in sun too
    m = measure_ratio(img, lit, shadow)
    assert "different_surfaces" in m.flag_names
    msg = next(f.message for f in m.flags if f.name == "different_surfaces")
    assert "not a solid angle" in msg and "`sunangle pick`" in msg


@pytest.mark.parametrize("left, right, sd, test", [
    ("neutral 8 (.23 D)", "dark skin", (0.05, 0.05), "colour"),   # grey beside brown, same light
    ("neutral 8 (.23 D)", "orange", (0.05, 0.05), "colour"),
    ("neutral 8 (.23 D)", "neutral 3.5 (1.05 D)", (0.2, 0.01), "texture"),  # two greys: only texture
])
def test_two_materials_in_the_same_light(left, right, sd, test):
    img = S.two_materials(left, right, sd=sd)
    with pytest.raises(SegmentationError, match="not one surface"):
        find_regions(img)
    m = measure_ratio(img, *_halves(img))
    assert "different_surfaces" in m.flag_names
    assert ("smoother" in " ".join(m.surface.reasons)) == (test == "texture")
    assert ("not daylight's" in " ".join(m.surface.reasons)) == (test == "colour")


@pytest.mark.parametrize("material, sd", [("neutral 5 (.70 D)", 0.05), ("foliage", 0.2),
                                          ("blue", 0.05), ("purple", 0.05), ("yellow", 0.05)])
def test_one_surface_in_sun_and_shade_passes(material, sd):
    # coloured surfaces included: their excess ratios leave the neutral band (the
    # `coloured_surface` flag) but stay inside the one-surface band
    img = S.sun_and_shade(material, sd=sd)
    found = find_regions(img)
    res = measure_image(img, found.lit, found.shadow, auto=found, region_source="auto")
    for m in (res.measurement, measure_ratio(img, *_halves(img))):
        assert m.surface.same and "colour" in m.surface.tested
        assert "different_surfaces" not in m.flag_names
        q, (lo, hi) = np.array(m.surface.excess_ratios), m.surface.band
        assert np.all(q > np.array(lo)) and np.all(q < np.array(hi))
        assert q[0] > q[1] > q[2]  # daylight: the red ratio above the green, the blue below


def test_specular_highlights_on_one_surface():
    # a wet grey in sun and shade: 0.05% of the sunlit pixels are clipped glints, the surface
    # itself at 0.45 of white with a 2% albedo spread: no texture reaches white
    img = S.sun_and_shade(glints=0.0005)
    m = measure_ratio(img, *_halves(img))
    assert "different_surfaces" in m.flag_names
    assert [r for r in m.surface.reasons if r.startswith("specular highlights in the lit region")]
    with pytest.raises(SegmentationError, match="specular highlights"):
        find_regions(img)
    # a surface textured enough (albedo spread 0.2: 6 spreads reach white) clips without
    # glints (the hard sample's 15% clipped lit region passes: test_bundled_samples_...)
    lit, shadow = _halves(img)
    bright = surface.same_surface(img, lit, shadow, region_tile_stats(img, lit, 16),
                                  region_tile_stats(img, shadow, 16), 0.2, 0.2, lit_clipped=36)
    assert bright.same


def test_a_channel_clipped_by_exposure_is_not_specular():
    # a red surface over-exposed: its red channel clips everywhere in the sun (no glints)
    img = S.sun_and_shade("red")
    m = measure_ratio(img, *_halves(img))
    assert m.n_lit_saturated > 0.2 * (m.n_lit + m.n_lit_saturated)
    assert m.surface.same and "different_surfaces" not in m.flag_names


def _no_matrix(img):
    return replace(img, metadata=Metadata())


@pytest.mark.parametrize("material", ["neutral 5 (.70 D)", "foliage", "purple", "magenta",
                                      "purplish blue"])
def test_one_surface_without_a_colour_matrix_passes(material):
    # the order of colours alone: the blue excess under the red one (x0.72-0.82 against
    # x1.22-1.50 of the green's on these ColorChecker patches)
    img = _no_matrix(S.sun_and_shade(material))
    m = measure_ratio(img, *_halves(img))
    assert "colour order" in m.surface.tested and m.surface.same
    q = m.surface.excess_ratios
    assert q[1] == pytest.approx(1.0) and q[0] > q[2]


@pytest.mark.parametrize("left, right", [("neutral 8 (.23 D)", "dark skin"),
                                         ("neutral 8 (.23 D)", "orange"), ("sky", "foliage")])
def test_two_materials_without_a_colour_matrix(left, right):
    img = _no_matrix(S.two_materials(left, right) if left != "sky" else S.render(
        [(S.cols((H, W), 0, W // 2), "sky", "sun", 0.02),
         (S.cols((H, W), W // 2, W), "foliage", "shade", 0.02)]))
    m = measure_ratio(img, *_halves(img))
    assert "different_surfaces" in m.flag_names
    assert "only the order of colours is tested" in " ".join(m.surface.reasons)


@pytest.mark.parametrize("zenith, turbidity", [(30, 0.1), (80, 0.6), (85, 0.05), (85, 0.6)])
def test_a_grey_under_a_low_sun_is_one_surface(zenith, turbidity):
    # SPCTRL2 sun and sky through the Nikon: a low, hazy sun is redder than the flags'
    # daylight corners (zenith <= 70 deg), q_R up to 1.73 and q_B down to 0.14 at 85 deg
    sc = spectral_scene(zenith, S.CAMERA, "neutral 5 (.70 D)", illuminance_ratio=4.0,
                        aerosol_turbidity_500nm=turbidity)
    q = (sc.channel_ratios - 1) / (sc.camera_luminance_ratio - 1)
    lo, hi = surface.one_surface_band(sc.xyz_to_camera)
    assert np.all(q > lo) and np.all(q < hi)
    if zenith == 85 and turbidity == 0.6:  # the daylight band alone would call it two materials
        lo0, hi0 = expected_excess_band(sc.xyz_to_camera)
        assert np.any(q > hi0 + surface.SURFACE_Q_MARGIN) or np.any(q < lo0 - surface.SURFACE_Q_MARGIN)


def test_the_excess_ratios_are_the_spectral_truth():
    # sun and shade of one grey: q_c = (r_c - 1)/(r_Y - 1) with the rendered channel ratios
    # and Y through the photo's matrix (noise only: no texture)
    img = S.sun_and_shade("neutral 5 (.70 D)", sd=0.0)
    m = measure_ratio(img, *_halves(img))
    lit, shade = (np.array(S.response("neutral 5 (.70 D)", li)) for li in ("sun", "shade"))
    wy = luminance_weights(S._light()[2])
    r_c, r_y = lit / shade, (wy @ lit) / (wy @ shade)
    assert np.allclose(m.surface.excess_ratios, (r_c - 1) / (r_y - 1), atol=0.005)


@pytest.mark.parametrize("name", ["textbook", "realsun", "hard"])
@pytest.mark.parametrize("mode", ["mosaic", "rgb"])
def test_bundled_samples_are_one_surface(name, mode):
    out = io.StringIO()
    for regions in (["--auto"], ["--regions", sample_path(f"{name}.json")]):
        assert main(["measure", sample_path(f"{name}.dng"), *regions, "--mode", mode, "--json"],
                    out=out) == 0
        assert "different_surfaces" not in out.getvalue()


@pytest.mark.parametrize("tl, ts, failed", [
    (0.125, 0.010, True),    # grass beside sky
    (0.125, 0.040, False),   # 3.1x: sunlit grass's blade shadows against shade can do that
    (0.100, 0.019, True),    # 5.3x and 0.081 apart
    (0.100, 0.021, False),   # 4.8x but 0.079 apart: under SURFACE_TEXTURE_GAP
    (0.164, 0.041, False),   # 0.123 apart but 4.0x: not above SURFACE_TEXTURE_RATIO
    (0.039, 0.001, False),   # both under MIXED_TEXTURE: a smooth surface
])
def test_texture_thresholds(tl, ts, failed):
    img = S.sun_and_shade(sd=0.0)
    lit, shadow = _halves(img)
    chk = surface.same_surface(img, lit, shadow, region_tile_stats(img, lit, 16),
                               region_tile_stats(img, shadow, 16), tl, ts)
    assert (not chk.same) == failed
    assert all(r.startswith("the shadow region is") for r in chk.reasons)


def test_coarsen_is_shared_by_the_check_and_the_measurement():
    # the finder's check and measure_ratio coarsen the same cached tile sums once
    from estimator.measure import tiles

    img = S.sun_and_shade()
    found = find_regions(img)
    st = found.tile_stats(img, "lit", 16)
    assert found.tile_stats(img, "lit", 16) is st
    a, b = tiles.coarsen(st, 16), tiles.coarsen(st, 16)
    assert a is b and a[1] == tiles._coarsen(st, 16)[1]
    assert np.array_equal(a[0].sums, tiles._coarsen(st, 16)[0].sums)
    other = region_tile_stats(img, found.lit, 16)
    assert tiles.coarsen(other, 16) is not a
