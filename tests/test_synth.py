"""Synthetic scenes: truth, noise model, penumbra geometry, real files, bundled samples."""

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from estimator.errors import InputValueError, OutputExistsError
from estimator.io.decode import load_linear
from estimator.measure.regions import parse_region_list, rasterize
from estimator.sample import sample_dir
from estimator.synth import scenes as synth

SMALL = synth.SceneSpec(width=128, height=96, occluder_height_px=100)
NOISELESS = synth.CameraSpec(gain_e_per_dn=None, read_noise_dn=0.0)


def _masks(scene):
    shape = (scene.spec.height, scene.spec.width)
    return (rasterize(parse_region_list(scene.regions["lit"], "lit"), shape),
            rasterize(parse_region_list(scene.regions["shadow"], "shadow"), shape))


@pytest.mark.parametrize("spec", [
    SMALL,
    replace(SMALL, solid_angle_sr=6.8e-5, sun_zenith_rad=math.radians(35)),
    replace(SMALL, sky_view_lit=0.9, sky_view_shadow=0.7, solid_angle_sr=1e-4),
])
def test_noise_free_signal_gives_truth_ratio(spec):
    scene = synth.render_scene(spec, NOISELESS)
    lit, shadow = _masks(scene)
    for c in range(3):
        ratio = scene.rgb[..., c][lit].mean() / scene.rgb[..., c][shadow].mean()
        assert_allclose(ratio, spec.ratio, rtol=1e-6)  # float32 precision
    assert_allclose(scene.irradiance[lit], spec.ratio * spec.sky_view_shadow, rtol=1e-6)


def test_truth_ratio_formula():
    spec = replace(SMALL, solid_angle_sr=6.8e-5, luminance_ratio=3e5,
                   sun_zenith_rad=math.radians(20))
    assert spec.ratio == pytest.approx(1 + 3e5 * 6.8e-5 * math.cos(math.radians(20)) / math.pi)


def test_noise_free_dng_within_quantisation(tmp_path):
    scene = synth.render_scene(SMALL, NOISELESS)
    p, _ = synth.write_scene(scene, tmp_path / "n.dng")
    img = load_linear(p)
    lit, shadow = _masks(scene)
    # per CFA channel: the two regions hold different channel mixes (odd widths)
    for c in range(4):
        lc, sc_ = lit & (img.channel_index == c), shadow & (img.channel_index == c)
        shadow_dn = float(img.data[sc_].mean()) * (16383 - 256)
        ratio = float(img.data[lc].mean() / img.data[sc_].mean())
        # each level rounds to the nearest DN: at most 0.5 DN on each
        assert ratio == pytest.approx(SMALL.ratio, rel=(0.5 / shadow_dn) * (1 + 1 / SMALL.ratio))


def test_noise_free_exr_exact(tmp_path):
    scene = synth.render_scene(SMALL, NOISELESS)
    p, _ = synth.write_scene(scene, tmp_path / "n.exr")
    img = load_linear(p)
    lit, shadow = _masks(scene)
    assert_allclose(img.data[lit].mean() / img.data[shadow].mean(), SMALL.ratio, rtol=1e-6)


@pytest.mark.parametrize("gain,read", [(4.0, 2.0), (1.0, 5.0), (0.25, 8.0)])
def test_noise_statistics_match_model(gain, read):
    """Mean and variance of a flat patch against gain (e-/DN) and read noise (DN)."""
    spec = replace(synth.SceneSpec(width=256, height=256), seed=7)
    cam = synth.CameraSpec(gain_e_per_dn=gain, read_noise_dn=read)
    noisy = synth.render_scene(spec, cam)
    clean = synth.render_scene(spec, replace(cam, gain_e_per_dn=None, read_noise_dn=0.0))
    lit, _ = _masks(noisy)
    chan = np.tile(synth.CFA_PATTERNS["RGGB"], (128, 128))
    sel = lit & (chan == 1)
    span = 16383 - 256
    signal_dn = clean.signal[sel].astype(float) * span
    dn = noisy.counts[sel].astype(float) - 256
    n = sel.sum()
    expected_var = signal_dn.mean() / gain + read**2 + 1 / 12  # shot + read + quantisation
    assert dn.mean() == pytest.approx(signal_dn.mean(), abs=4 * math.sqrt(expected_var / n))
    # variance of a sample variance: 2 var^2 / n (Gaussian); 5 sigma
    assert dn.var() == pytest.approx(expected_var, abs=5 * expected_var * math.sqrt(2 / n))


def test_penumbra_width_matches_geometry():
    spec = replace(synth.SceneSpec(width=400, height=64), occluder_height_px=2000.0,
                   solid_angle_sr=6.8e-5)
    scene = synth.render_scene(spec, NOISELESS)
    alpha = spec.sun_radius_rad
    expected = 2 * spec.occluder_height_px * math.tan(alpha)
    assert scene.penumbra_width_px == pytest.approx(expected, rel=1e-4)
    row = scene.sun_fraction[32]
    partial = np.count_nonzero((row > 0) & (row < 1))
    assert abs(partial - expected) <= 1.0
    # and the profile is the disk's: half the disk visible at the centre line
    x = np.arange(spec.width) + 0.5 - spec.shadow_fraction * spec.width
    assert_allclose(np.interp(0.0, x, row), 0.5, atol=0.01)


def test_penumbra_width_at_slant_sun():
    spec = replace(SMALL, occluder_height_px=500.0, sun_zenith_rad=math.radians(50))
    a, t, h = spec.sun_radius_rad, spec.sun_zenith_rad, 500.0
    w = synth.penumbra_width_px(h, t, a)
    assert w == pytest.approx(h * (math.tan(t + a) - math.tan(t - a)))
    assert w > 2 * h * math.tan(a)  # the slant sun stretches it


def test_disk_visible_fraction():
    assert synth.disk_visible_fraction(-1.0) == 0.0
    assert synth.disk_visible_fraction(1.0) == 1.0
    assert synth.disk_visible_fraction(0.0) == pytest.approx(0.5)
    # numerical area of the segment
    d = 0.3
    y = np.linspace(-1, 1, 200001)
    area = np.trapezoid(np.clip(np.sqrt(1 - y**2) + d, 0, 2 * np.sqrt(1 - y**2)), y) / math.pi
    assert synth.disk_visible_fraction(d) == pytest.approx(area, abs=1e-6)


@pytest.mark.parametrize("cfa", list(synth.CFA_PATTERNS))
def test_dng_round_trip_every_cfa(tmp_path, cfa):
    import rawpy

    cam = synth.CameraSpec(cfa=cfa, black_level=(250, 260, 270, 280))
    scene = synth.render_scene(SMALL, cam)
    p, _ = synth.write_scene(scene, tmp_path / f"{cfa}.dng")
    with rawpy.imread(p) as raw:
        assert_array_equal(raw.raw_image_visible, scene.counts)
        assert raw.white_level == 16383
        assert_array_equal(np.asarray(raw.black_level_per_channel)[raw.raw_pattern],
                           np.array([[250, 260], [270, 280]]))
        assert_array_equal(raw.raw_pattern, synth.CFA_PATTERNS[cfa])


def test_channel_gains_follow_cfa():
    cam = synth.CameraSpec(cfa="BGGR", gain_e_per_dn=None, read_noise_dn=0)
    scene = synth.render_scene(SMALL, cam)
    # top-left pixel of a BGGR sensor is blue, gain 0.75 vs the green at (0, 1)
    assert scene.signal[10, 100] / scene.signal[10, 101] == pytest.approx(0.75 / 1.0, rel=1e-6)


def test_clip_fraction():
    cam = synth.CameraSpec(clip_fraction=0.2)
    spec = replace(SMALL, texture="noise", texture_contrast=0.3)
    scene = synth.render_scene(spec, cam)
    assert scene.clipped_fraction_lit == pytest.approx(0.2, abs=0.03)


def test_deterministic_for_seed():
    a = synth.render_scene(replace(SMALL, texture="noise", texture_contrast=0.2, seed=3))
    b = synth.render_scene(replace(SMALL, texture="noise", texture_contrast=0.2, seed=3))
    c = synth.render_scene(replace(SMALL, texture="noise", texture_contrast=0.2, seed=4))
    assert_array_equal(a.counts, b.counts)
    assert not np.array_equal(a.counts, c.counts)


def test_regions_clear_of_penumbra():
    spec = replace(SMALL, occluder_height_px=3000.0, edge_angle_rad=math.radians(20))
    scene = synth.render_scene(spec, NOISELESS)
    lit, shadow = _masks(scene)
    assert (scene.sun_fraction[lit] == 1).all() and (scene.sun_fraction[shadow] == 0).all()
    assert "polygon" in scene.regions["lit"][0]


def test_display_variant_is_not_linear(tmp_path):
    scene = synth.render_scene(SMALL, NOISELESS)
    p, side = synth.write_scene(scene, tmp_path / "d.jpg")
    img = load_linear(p, assume_linear=True)
    lit, shadow = _masks(scene)
    naive = img.data[lit].mean() / img.data[shadow].mean()
    assert naive < 0.6 * SMALL.ratio  # the pitfall: far too small
    assert json.loads(Path(side).read_text())["encoding"] == "display-sRGB-8bit"


def test_sidecar_contents(tmp_path):
    scene = synth.render_scene(SMALL)
    _, side = synth.write_scene(scene, tmp_path / "s.dng", command="sunangle synth -o s.dng")
    doc = json.loads(Path(side).read_text())
    assert doc["truth"]["ratio"] == pytest.approx(5.0)
    assert doc["truth"]["solid_angle_sr"] == pytest.approx(4 * math.pi / 3e5)
    assert set(doc["regions"]) == {"lit", "shadow"}
    assert doc["camera"]["cfa"] == "RGGB" and doc["command"] == "sunangle synth -o s.dng"


def test_refuses_to_overwrite(tmp_path):
    scene = synth.render_scene(SMALL)
    p, side = synth.write_scene(scene, tmp_path / "o.dng")
    before = Path(p).read_bytes()
    with pytest.raises(OutputExistsError, match="--force"):
        synth.write_scene(synth.render_scene(replace(SMALL, seed=9)), p)
    assert Path(p).read_bytes() == before
    os.remove(p)  # the sidecar alone also blocks
    with pytest.raises(OutputExistsError):
        synth.write_scene(scene, p)
    synth.write_scene(scene, p, force=True)


@pytest.mark.parametrize("kw,match", [
    (dict(width=10), "at least 32x32"),
    (dict(shadow_fraction=1.2), "shadow fraction"),
    (dict(texture="plaid", texture_contrast=0.1), "unknown texture"),
    (dict(vignetting=1.5), "vignetting"),
])
def test_bad_scene(kw, match):
    with pytest.raises(InputValueError, match=match):
        synth.render_scene(replace(SMALL, **kw))


def test_bundled_samples_exist_and_are_small():
    d = Path(sample_dir())
    files = sorted(p.name for p in d.iterdir())
    for name in ("textbook.dng", "realsun.dng", "hard.dng", "textbook_display.jpg"):
        assert name in files
        assert (d / name).stat().st_size <= 2 * 1024 * 1024
        assert (d / name.rsplit(".", 1)[0]).with_suffix(".json").exists() or \
            (d / (name.rsplit(".", 1)[0] + ".json")).exists()
    assert sum(p.stat().st_size for p in d.iterdir()) <= 10 * 1024 * 1024


def test_realsun_sample_truth():
    doc = json.loads((Path(sample_dir()) / "realsun.json").read_text())
    assert doc["truth"]["solid_angle_sr"] == pytest.approx(6.8e-5, rel=0.01)
    assert doc["truth"]["ratio"] == pytest.approx(9.0, rel=0.01)


def test_sample_regenerates_byte_identically(tmp_path):
    """The command in the sidecar rebuilds the bundled DNG bit for bit."""
    doc = json.loads((Path(sample_dir()) / "textbook.json").read_text())
    args = doc["command"].split()[1:]
    out = tmp_path / "textbook.dng"
    args[args.index("-o") + 1] = str(out)
    subprocess.run([sys.executable, "-m", "estimator", *args], check=True,
                   capture_output=True)
    assert out.read_bytes() == (Path(sample_dir()) / "textbook.dng").read_bytes()
