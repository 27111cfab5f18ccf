"""The ratio is one of illuminance (CIE Y): colour matrices, the spectral world, colour flags."""

import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import KODAK, requires_realdata
from numpy.testing import assert_allclose

from estimator.colour.bands import band_for_mosaic
from estimator.io.decode import load_linear
from estimator.measure.regions import Rect
from estimator.pipeline import measure_photo
from estimator.scene.model import SceneInputs
from estimator.synth import scenes as synth

pytest.importorskip("colour")  # the spectral world needs sunangle[spectral]

SPEC = synth.SceneSpec(width=320, height=240, spectrum="daylight", solid_angle_sr=6.8e-5,
                       occluder_height_px=150)


def _measure_scene(tmp_path, spec, camera=synth.CameraSpec(), name="s.dng", **kw):
    scene = synth.render_scene(spec, camera)
    img, side = synth.write_scene(scene, tmp_path / name)
    res = measure_photo(img, regions_file=side, scene=SceneInputs(sun_zenith_rad=spec.sun_zenith_rad),
                        luminance_ratio=spec.luminance_ratio, **kw)
    return scene, res


def _omega_error(res):
    return res.estimate.solid_angle_sr / 6.8e-5 - 1.0


# --------------------------------------------------------------- colour matrices
def test_dng_colour_matrix_gives_its_luminance_weights(tmp_path):
    m = np.array([[0.72, -0.21, -0.06], [-0.45, 1.25, 0.22], [-0.08, 0.17, 0.63]])
    counts = np.full((64, 96), 1200, np.uint16)
    path = tmp_path / "m.dng"
    path.write_bytes(synth.dng_bytes(counts, synth.CameraSpec(), xyz_to_camera=m))
    img = load_linear(path)
    assert_allclose(np.array(img.metadata.xyz_to_camera), m, atol=1e-4)  # rationals of 1/10000
    band = band_for_mosaic(img, "luminance")
    # independent check: Y = w . (M xyz) for any xyz, with w per camera colour
    rgb_w = np.array([band.weights[0], band.weights[1] * 2, band.weights[2]]) * img.count_step(0)
    rng = np.random.default_rng(1)
    for xyz in rng.uniform(0.1, 1.0, (5, 3)):
        assert rgb_w @ (np.array(img.metadata.xyz_to_camera) @ xyz) == pytest.approx(xyz[1], rel=1e-9)


def test_grey_world_dng_measures_the_green_channel(tmp_path):
    """The grey-world camera maps D65 to its gains: Y is its green, and grey is not 'coloured'."""
    scene, res = _measure_scene(tmp_path, replace(SPEC, spectrum="grey"))
    m = res.measurement
    g = [c.ratio for c in m.channels if c.channel in ("G", "G2")]
    assert m.ratio == pytest.approx(np.mean(g), rel=2e-3)
    assert "coloured_surface" not in m.flag_names and "channel_disagreement" not in m.flag_names


@requires_realdata
def test_camera_unknown_to_libraw_falls_back_and_says_so():
    img = load_linear(KODAK)
    assert img.metadata.xyz_to_camera is None  # LibRaw has no table for the Kodak DC50
    res = measure_photo(KODAK, lit=[Rect(40, 40, 200, 200)], shadow=[Rect(400, 300, 600, 480)])
    assert res.measurement.band.fallback and "no_colour_matrix" in res.measurement.flag_names
    plain = measure_photo(KODAK, lit=[Rect(40, 40, 200, 200)], shadow=[Rect(400, 300, 600, 480)],
                          band="green")
    assert "no_colour_matrix" not in plain.measurement.flag_names


# ----------------------------------------------------------- the spectral world
def test_spectral_truth_is_the_illuminance_ratio_and_channels_differ():
    scene = synth.render_scene(SPEC)
    t = scene.truth()
    assert t["ratio"] == pytest.approx(SPEC.ratio, rel=1e-12)
    # the sun is yellower than the sky: R sees the largest ratio, B the smallest
    assert t["channel_ratio_R"] > t["channel_ratio_G"] > t["channel_ratio_B"]
    assert t["channel_ratio_R"] > t["ratio"] > t["channel_ratio_B"]


@pytest.mark.parametrize("zenith_deg, seed", [(0, 1), (30, 2), (55, 3), (20, 4)])
def test_grey_surface_within_3_percent_and_inside_the_interval(tmp_path, zenith_deg, seed):
    spec = replace(SPEC, sun_zenith_rad=math.radians(zenith_deg), seed=seed)
    scene, res = _measure_scene(tmp_path, spec)
    m, e = res.measurement, res.estimate
    assert abs(_omega_error(res)) < 0.03
    assert e.solid_angle_ci_sr[0] < 6.8e-5 < e.solid_angle_ci_sr[1]
    assert m.ratio_ci[0] < scene.truth()["ratio"] < m.ratio_ci[1]
    assert m.band.name == "luminance" and m.band.systematic == pytest.approx(0.03)
    assert not {"coloured_surface", "channel_disagreement", "no_colour_matrix"} & set(m.flag_names)


def test_a_single_channel_is_not_luminance(tmp_path):
    """The green channel alone, or v0.1's channel mix, read a clear day's sun 10-20% small."""
    _, green = _measure_scene(tmp_path, SPEC, band="green")
    _, mix = _measure_scene(tmp_path, SPEC, name="m.dng", band="channels")
    assert -0.25 < _omega_error(green) < -0.08
    assert -0.25 < _omega_error(mix) < -0.08


def test_rgb_mode_and_exr_measure_luminance_too(tmp_path):
    scene = synth.render_scene(SPEC)
    img, side = synth.write_scene(scene, tmp_path / "s.dng")
    exr, side2 = synth.write_scene(scene, tmp_path / "e.exr")
    for path, sc, mode in ((img, side, "rgb"), (img, side, "half"), (exr, side2, None)):
        res = measure_photo(path, regions_file=sc, mode=mode)
        assert abs(_omega_error(res)) < 0.03, (path, mode)
        assert "coloured_surface" not in res.measurement.flag_names  # grey stays grey


# ------------------------------------------------------------------ colour flags
@pytest.mark.parametrize("surface", ["red", "blue"])
@pytest.mark.parametrize("ext, mode", [(".dng", None), (".dng", "rgb"), (".exr", None)])
def test_coloured_surface_is_flagged(tmp_path, surface, ext, mode):
    spec = replace(SPEC, surface=surface)
    scene = synth.render_scene(spec, synth.CameraSpec(lit_level=0.15))
    img, side = synth.write_scene(scene, tmp_path / f"c{ext}")
    res = measure_photo(img, regions_file=side, mode=mode)
    assert "coloured_surface" in res.measurement.flag_names
    assert "neutral surface" in " ".join(f.message for f in res.measurement.flags)


def test_coloured_surface_within_3_percent_or_flagged(tmp_path):
    for k, surface in enumerate(["foliage", "dark skin", "neutral 5 (.70 D)", "yellow"]):
        _, res = _measure_scene(tmp_path, replace(SPEC, surface=surface),
                                synth.CameraSpec(lit_level=0.15), name=f"c{k}.dng")
        assert abs(_omega_error(res)) < 0.03 or "coloured_surface" in res.measurement.flag_names


def test_channel_disagreement_on_light_that_is_not_daylight(tmp_path):
    """A shadow lit red (a brick wall's reflection): R's ratio falls below the daylight band."""
    scene = synth.render_scene(SPEC)
    counts = scene.counts.astype(float)
    chan = np.tile(synth.CFA_PATTERNS["RGGB"], (120, 160))
    sel = (chan == 0) & (np.arange(320)[None, :] < 150)  # red pixels of the shadow side
    counts[sel] = 256 + (counts[sel] - 256) * 1.4
    scene = replace(scene, counts=np.rint(counts).astype(np.uint16))
    img, side = synth.write_scene(scene, tmp_path / "red_shadow.dng")
    res = measure_photo(img, regions_file=side)
    assert "channel_disagreement" in res.measurement.flag_names
