"""Ratio estimators: accuracy against truth, calibrated intervals, and every failure flag."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import mosaic_image as _image
from conftest import scene_masks as _masks

from estimator.errors import NoSunSignalError, RegionError
from estimator.io.image import LinearImage
from estimator.measure.estimators import METHODS
from estimator.measure.ratio import measure_ratio
from estimator.measure.regions import Rect, parse_region_list, to_window_mask
from estimator.pipeline import measure_photo
from estimator.sample import sample_path
from estimator.scene.model import SceneInputs
from estimator.synth import scenes as synth

SMALL = synth.SceneSpec(width=128, height=96, occluder_height_px=100)


def _measure(scene, method="mean", counts=None, confidence=0.95):
    img = _image(scene.counts if counts is None else counts, scene.camera)
    lit, shadow = _masks(scene, img)
    return measure_ratio(img, lit, shadow, method, confidence=confidence)


# ------------------------------------------------------------------ accuracy
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["textbook", "realsun"])
def test_bundled_samples_within_one_percent(name, method):
    doc = json.loads(Path(sample_path(f"{name}.json")).read_text())
    t = doc["truth"]
    res = measure_photo(sample_path(f"{name}.dng"), regions_file=sample_path(f"{name}.json"),
                        method=method, luminance_ratio=t["luminance_ratio"],
                        scene=SceneInputs(sun_zenith_rad=math.radians(t["sun_zenith_deg"])))
    m = res.measurement
    spectral = "channel_ratio_R" in t  # realsun: clear-sky spectra, truth = illuminance ratio
    # one fixed noise realisation: a 95% interval misses 1 time in 20 (the coverage
    # test checks calibration), so here the truth must be within 4 standard errors
    assert abs(math.log(m.ratio / t["ratio"])) < 4 * m.log_ratio_se
    if spectral:
        # the camera's 3x3 luminance reads 1-3% high in Omega on neutral surfaces
        # (docs/daylight.md); the interval carries that systematic
        assert m.ratio_ci[0] < t["ratio"] < m.ratio_ci[1]
        assert res.estimate.solid_angle_sr == pytest.approx(t["solid_angle_sr"], rel=0.03)
    else:
        assert m.ratio == pytest.approx(t["ratio"], rel=0.01)
        assert res.estimate.solid_angle_sr == pytest.approx(t["solid_angle_sr"], rel=0.02)
    # the edge method uses only the tiles along the edge: on the textured sample its
    # interval is wider than +/-2.5% of the solid angle, and it says so
    allowed = {"imprecise"} if method == "edge" else set()
    assert set(m.flag_names) <= allowed


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("mode", ["mosaic", "rgb", "half"])
def test_modes_and_methods_agree_on_textbook(method, mode):
    res = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"),
                        method=method, mode=mode)
    assert res.measurement.ratio == pytest.approx(5.0, rel=0.01)


@pytest.mark.parametrize("method", METHODS)
def test_fresh_scene_noise_free_exact(method):
    cam = synth.CameraSpec(gain_e_per_dn=None, read_noise_dn=0.0)
    m = _measure(synth.render_scene(replace(SMALL, seed=3), cam), method)
    # per channel ratios of quantised integer levels: within 0.5 DN of ~800 DN
    assert m.ratio == pytest.approx(5.0, rel=1e-3)


@pytest.mark.parametrize("method", METHODS)
def test_high_noise_truth_inside_interval(method):
    cam = synth.CameraSpec(gain_e_per_dn=0.25, read_noise_dn=8.0)
    # single realisations: a 99.9% interval (the 95% one's calibration is tested below)
    m = _measure(synth.render_scene(synth.SceneSpec(width=256, height=192, seed=11), cam), method,
                 confidence=0.999)
    assert m.ratio_ci[0] <= 5.0 <= m.ratio_ci[1]
    assert m.ratio_ci[1] - m.ratio_ci[0] > 1e-3  # a real, non-degenerate interval


def test_textured_scene_mean_and_edge():
    spec = synth.SceneSpec(width=480, height=320, texture="noise", texture_contrast=0.2,
                           texture_scale_px=6, seed=8)
    scene = synth.render_scene(spec, synth.CameraSpec())
    for method in METHODS:
        m = _measure(scene, method, confidence=0.999)
        assert m.ratio_ci[0] <= 5.0 <= m.ratio_ci[1], method


@pytest.mark.parametrize("method", METHODS)
def test_interval_coverage_is_calibrated(method):
    """200 noise realisations of a small scene: the 95% interval covers 90-98% of the time.

    A grey-world scene has no colour error, so the statistical interval (without
    the luminance band's 3x3 systematic) is the one that must be calibrated.
    """
    cam = synth.CameraSpec(gain_e_per_dn=1.0, read_noise_dn=4.0)
    hits = 0
    for seed in range(200):
        m = _measure(synth.render_scene(replace(SMALL, seed=seed), cam), method)
        lo, hi = m.ratio_ci_statistical
        hits += lo <= SMALL.ratio <= hi
        assert m.ratio_ci[0] <= lo and hi <= m.ratio_ci[1]  # the systematic only widens it
    assert 0.90 <= hits / 200 <= 0.98


def test_fast_and_generic_paths_agree():
    """Rectangles on a Bayer mosaic read raw counts directly; a polygon takes the generic path."""
    scene = synth.render_scene(synth.SceneSpec(width=256, height=192, seed=4),
                               synth.CameraSpec(clip_fraction=0.05))
    img = _image(scene.counts, scene.camera)
    rect = to_window_mask([Rect(141, 9, 243, 181)], img.frame_shape)
    poly = to_window_mask(parse_region_list([{"polygon": [[141, 9], [243, 9], [243, 181],
                                                          [141, 181]]}], "lit"), img.frame_shape)
    shadow = to_window_mask([Rect(9, 9, 115, 181)], img.frame_shape)
    a, b = measure_ratio(img, rect, shadow), measure_ratio(img, poly, shadow)
    assert rect.mask.all() and poly.count == rect.count
    assert a.ratio == pytest.approx(b.ratio, rel=1e-9)
    assert a.ratio_ci == pytest.approx(b.ratio_ci, rel=1e-9)
    assert a.n_lit_saturated == b.n_lit_saturated > 0


def test_per_channel_ratios_reported():
    m = _measure(synth.render_scene(SMALL, synth.CameraSpec()))
    assert [c.channel for c in m.channels] == ["R", "G", "B", "G2"]
    for c in m.channels:
        assert c.ratio == pytest.approx(5.0, rel=0.02)
        assert c.ratio_ci[0] < c.ratio < c.ratio_ci[1]


def test_auto_regions_pipeline_within_one_percent(tmp_path):
    spec = synth.SceneSpec(width=480, height=320, seed=6)
    scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
    p, _ = synth.write_scene(scene, tmp_path / "a.dng")
    for method in METHODS:
        res = measure_photo(p, auto=True, method=method)
        assert res.region_source == "auto"
        assert res.measurement.ratio == pytest.approx(5.0, rel=0.01), method


def test_auto_regions_textured_truth_within_interval(tmp_path):
    # texture makes the two regions' mean albedo differ by chance (~1.5% here): the
    # interval must say so; 4 standard errors, as one realisation is tested
    spec = synth.SceneSpec(width=480, height=320, texture="noise", texture_contrast=0.1, seed=6)
    scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
    p, _ = synth.write_scene(scene, tmp_path / "a.dng")
    m = measure_photo(p, auto=True).measurement
    assert abs(math.log(m.ratio / 5.0)) < 4 * m.log_ratio_se
    assert m.log_ratio_se > 0.003  # and the texture shows in the interval


# ---------------------------------------------------------------- failures
def test_no_sun_signal_is_an_error():
    path = sample_path("textbook.dng")
    doc = json.loads(Path(sample_path("textbook.json")).read_text())
    lit = parse_region_list(doc["regions"]["shadow"], "lit")  # swapped on purpose
    shadow = parse_region_list(doc["regions"]["lit"], "shadow")
    with pytest.raises(NoSunSignalError, match="no sun signal"):
        measure_photo(path, lit=lit, shadow=shadow)


def test_overlapping_regions_error():
    img = _image(synth.render_scene(SMALL).counts)
    a = to_window_mask([Rect(10, 10, 60, 60)], img.frame_shape)
    b = to_window_mask([Rect(50, 10, 100, 60)], img.frame_shape)
    with pytest.raises(RegionError, match="overlap"):
        measure_ratio(img, a, b)


def test_all_clipped_region_error():
    scene = synth.render_scene(SMALL)
    counts = scene.counts.copy()
    counts[:, 64:] = 16383
    with pytest.raises(RegionError, match="saturated"):
        _measure(scene, counts=counts)


def test_edge_method_needs_facing_regions():
    img = _image(synth.render_scene(synth.SceneSpec(width=512, height=96)).counts)
    lit = to_window_mask([Rect(440, 8, 500, 88)], img.frame_shape)
    shadow = to_window_mask([Rect(8, 8, 60, 88)], img.frame_shape)
    with pytest.raises(RegionError, match="face each other"):
        measure_ratio(img, lit, shadow, "edge")
    measure_ratio(img, lit, shadow, "mean")  # the others do not care


def test_unknown_method():
    img = _image(synth.render_scene(SMALL).counts)
    a = to_window_mask([Rect(70, 8, 120, 88)], img.frame_shape)
    b = to_window_mask([Rect(8, 8, 58, 88)], img.frame_shape)
    with pytest.raises(RegionError, match="unknown method"):
        measure_ratio(img, a, b, "mode")


# -------------------------------------------------------------------- flags
def _flags(scene, method="mean", counts=None):
    return _measure(scene, method, counts).flag_names


def test_clean_scene_raises_no_flag():
    assert _flags(synth.render_scene(synth.SceneSpec(width=256, height=192))) == []


def test_flag_clipped():
    spec = synth.SceneSpec(width=256, height=192, texture="noise", texture_contrast=0.3)
    assert "clipped" in _flags(synth.render_scene(spec, synth.CameraSpec(clip_fraction=0.1)))
    fine = synth.render_scene(spec, synth.CameraSpec(lit_level=0.2))
    assert fine.clipped_fraction_lit == 0
    assert "clipped" not in _flags(fine)


def test_flag_low_snr():
    spec = synth.SceneSpec(width=256, height=192)
    dark = synth.CameraSpec(lit_level=0.004, gain_e_per_dn=0.25, read_noise_dn=8.0)
    assert "low_snr" in _flags(synth.render_scene(spec, dark))
    assert "low_snr" not in _flags(synth.render_scene(spec, replace(dark, lit_level=0.45)))


def test_flag_few_pixels():
    scene = synth.render_scene(SMALL)
    img = _image(scene.counts)
    small = measure_ratio(img, to_window_mask([Rect(80, 40, 90, 50)], img.frame_shape),
                          to_window_mask([Rect(20, 40, 30, 50)], img.frame_shape))
    assert "few_pixels" in small.flag_names
    assert "few_pixels" not in _flags(synth.render_scene(synth.SceneSpec(width=256, height=192)))


def test_flag_nonlinear():
    res = measure_photo(sample_path("textbook_display.jpg"),
                        regions_file=sample_path("textbook_display.json"), assume_srgb=True)
    assert "nonlinear" in res.measurement.flag_names
    # and the number is off: camera tone curves are not sRGB
    assert abs(res.measurement.ratio / 5.0 - 1) > 0.05
    res = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    assert "nonlinear" not in res.measurement.flag_names


def test_flag_channel_disagreement():
    """Only channels outside what daylight gives raise it: a red shadow does, a blue one not."""
    scene = synth.render_scene(synth.SceneSpec(width=256, height=192))
    chan = np.tile(synth.CFA_PATTERNS["RGGB"], (96, 64))

    def cast(channel, gain):
        counts = scene.counts.astype(float)
        sel = (chan == channel)[:, :128]  # the shadow half
        counts[:, :128][sel] = 256 + (counts[:, :128][sel] - 256) * gain
        return np.rint(counts).astype(np.uint16)

    # light reflected off a red wall into the shadow: R's ratio drops below G's
    assert "channel_disagreement" in _flags(scene, counts=cast(0, 1.3))
    # a bluer shadow is what skylight does: within the daylight band
    assert "channel_disagreement" not in _flags(scene, counts=cast(2, 1.3))
    assert "channel_disagreement" not in _flags(scene)


def test_flag_mixed_materials():
    spec = synth.SceneSpec(width=256, height=192, texture="uniform")
    scene = synth.render_scene(spec, synth.CameraSpec(lit_level=0.3))
    counts = scene.counts.astype(float)
    # the lit region's lower half is another, brighter material; the shadow is one material
    counts[96:, 128:] = 256 + (counts[96:, 128:] - 256) * 1.8
    counts = np.rint(counts).astype(np.uint16)
    assert "mixed_materials" in _flags(scene, counts=counts)
    assert "mixed_materials" not in _flags(scene)
    # the same surface textured on both sides is not "mixed"
    tex = synth.render_scene(replace(spec, texture="tiles", texture_contrast=0.35,
                                     texture_scale_px=24), synth.CameraSpec())
    assert "mixed_materials" not in _flags(tex)


def test_flag_ratio_near_one():
    spec = replace(SMALL, solid_angle_sr=2e-9)  # ratio 1.0002: a faint sun in heavy noise
    cam = synth.CameraSpec(gain_e_per_dn=0.25, read_noise_dn=8.0)
    m = _measure(synth.render_scene(spec, cam))
    assert "ratio_near_one" in m.flag_names
    assert "ratio_near_one" not in _flags(synth.render_scene(SMALL, cam))


def test_flags_are_printed_and_serialised():
    res = measure_photo(sample_path("hard.dng"), regions_file=sample_path("hard.json"))
    d = res.to_dict()
    assert "clipped" in d["flags"]
    assert any("saturated" in msg for msg in d["flag_messages"])
    for key in ("ratio", "ratio_ci", "solid_angle_sr", "solid_angle_ci_sr",
                "angular_diameter_deg", "method", "model", "flags", "n_lit", "n_shadow"):
        assert key in d


# -------------------------------------------------------- illumination model
WIDE = synth.SceneSpec(width=480, height=320)


def test_bic_keeps_constant_model_on_flat_scene():
    for seed in range(3):
        m = _measure(synth.render_scene(replace(WIDE, seed=seed)), "fit")
        assert m.illumination.surface == "constant"
        assert m.illumination.delta_bic == 0.0
        assert "illumination_gradient" not in m.flag_names


@pytest.mark.parametrize("stress", [dict(vignetting=0.3, shadow_fraction=0.3),
                                    dict(gradient=0.3)])
def test_gradient_model_recovers_ratio_where_constant_is_biased(stress):
    scene = synth.render_scene(replace(WIDE, **stress))
    const = _measure(scene, "mean")
    fit = _measure(scene, "fit")
    assert abs(const.ratio / 5 - 1) > 0.03            # the constant model is biased ...
    assert fit.ratio == pytest.approx(5.0, rel=0.005)  # ... the gradient model is not
    assert fit.illumination.surface != "constant" and fit.illumination.delta_bic > 10
    assert "illumination_gradient" in const.flag_names  # and the biased one says so
    assert "illumination_gradient" not in fit.flag_names


def test_flag_penumbra_when_regions_reach_into_it():
    spec = replace(WIDE, occluder_height_px=3000.0)  # a 22 px penumbra
    bad = synth.render_scene(spec, region_margin_px=-10)  # regions 10 px into it
    assert "penumbra" in _measure(bad).flag_names
    assert "penumbra" not in _measure(synth.render_scene(spec)).flag_names


def test_edge_method_flags_disagreement_with_the_means_in_a_small_image():
    # too small for the penumbra strips test; the edge pairs still say something is off
    spec = synth.SceneSpec(width=240, height=160, occluder_height_px=6000.0)
    bad = synth.render_scene(spec, region_margin_px=-16)
    m = _measure(bad, "edge")
    assert abs(m.ratio / 5 - 1) > 0.05
    assert {"method_disagreement", "penumbra"} & set(m.flag_names)
    good = _measure(synth.render_scene(spec, region_margin_px=0), "edge")  # just clear of it
    assert "method_disagreement" not in good.flag_names


def test_flag_imprecise():
    spec = replace(SMALL, solid_angle_sr=3e-7)  # ratio 1.03: (r - 1) magnifies the noise
    cam = synth.CameraSpec(gain_e_per_dn=0.25, read_noise_dn=8.0, lit_level=0.05)
    from estimator.pipeline import measure_image
    scene = synth.render_scene(spec, cam)
    img = _image(scene.counts, cam)
    lit, shadow = _masks(scene, img)
    res = measure_image(img, lit, shadow)
    assert "imprecise" in res.measurement.flag_names
    clean = synth.render_scene(WIDE)
    img = _image(clean.counts)
    assert "imprecise" not in measure_image(img, *_masks(clean, img)).measurement.flag_names


def test_eight_bit_coding_enters_the_interval(tmp_path):
    """A noise-free 8-bit linear export: every pixel rounds alike, so the interval is not zero.

    Shadow code 20 stands for a true level anywhere in 19.5-20.5: a 2.5% half-width.
    """
    from estimator.io.decode import load_linear

    img = np.zeros((100, 200, 3), np.uint8)
    img[:, :100], img[:, 100:] = 20, 100
    synth.write_oiio(str(tmp_path / "u.png"), img, "uint8")
    image = load_linear(tmp_path / "u.png", assume_linear=True)
    assert image.value_step == pytest.approx(1 / 255)
    lit = to_window_mask([Rect(120, 10, 190, 90)], image.frame_shape)
    shadow = to_window_mask([Rect(10, 10, 90, 90)], image.frame_shape)
    m = measure_ratio(image, lit, shadow)
    lo, hi = m.ratio_ci
    # true ratios 99.5/20.5 .. 100.5/19.5 are possible: the interval must reach most of that
    assert lo < 100 / 20.3 and hi > 100 / 19.7
    assert hi / lo < 1.2  # and not be absurd
