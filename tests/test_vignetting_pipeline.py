"""Vignetting corrected where the regions are measured: a flat frame, a lens profile, or none."""

import numpy as np
import pytest

from estimator.errors import EstimatorError
from estimator.measure.regions import Rect
from estimator.pipeline import measure_photo
from estimator.synth import scenes as synth

SPEC = synth.SceneSpec(width=400, height=300, vignetting=0.5, occluder_height_px=150, seed=3)
CAM = synth.CameraSpec(lit_level=0.3)
# lit near the optical axis, shadow out at the frame's edge: vignetting biases the ratio
LIT, SHADOW = [Rect(210, 120, 260, 180)], [Rect(10, 10, 120, 290)]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("vig")
    scene = synth.render_scene(SPEC, CAM)
    img, _ = synth.write_scene(scene, d / "v.dng")
    # the flat frame: the same camera and lens under uniform light, with its own noise
    shading = synth._shading(SPEC) * np.ones((300, 400), np.float32)
    gains = np.tile(np.array([0.55, 1.0, 0.75, 1.0])[synth.CFA_PATTERNS[CAM.cfa]], (150, 200))
    rng = np.random.default_rng(0)
    flat = 256 + 0.5 * (16383 - 256) * shading * gains + rng.normal(0, 20, (300, 400))
    (d / "flat.dng").write_bytes(synth.dng_bytes(np.rint(flat).astype(np.uint16), CAM))
    return img, d / "flat.dng", scene.truth()["ratio"]


def test_uncorrected_vignetting_is_biased_and_flagged(files):
    img, _, truth = files
    res = measure_photo(img, lit=LIT, shadow=SHADOW)
    assert abs(res.measurement.ratio / truth - 1) > 0.1
    assert "illumination_gradient" in res.measurement.flag_names and res.vignetting == "none"


def test_flat_frame_corrects_within_one_percent(files):
    img, flat, truth = files
    res = measure_photo(img, lit=LIT, shadow=SHADOW, vignetting="flat", flat=flat)
    assert res.measurement.ratio == pytest.approx(truth, rel=0.01)
    assert "illumination_gradient" not in res.measurement.flag_names
    assert res.vignetting.startswith("flat frame flat.dng")


def test_flat_and_vignetting_options_go_together(files):
    img, flat, _ = files
    with pytest.raises(EstimatorError, match="--flat"):
        measure_photo(img, lit=LIT, shadow=SHADOW, vignetting="flat")
    with pytest.raises(EstimatorError, match="--vignetting flat"):
        measure_photo(img, lit=LIT, shadow=SHADOW, flat=flat)


def test_lens_profile_needs_a_known_lens(files):
    img, _, _ = files
    pytest.importorskip("lensfunpy")
    with pytest.raises(EstimatorError, match="no lens profile"):
        measure_photo(img, lit=LIT, shadow=SHADOW, vignetting="lensfun")
    res = measure_photo(img, lit=LIT, shadow=SHADOW, vignetting="auto")
    assert res.vignetting.startswith("none (no lens profile")


def test_lens_profile_from_the_photos_own_metadata_corrects_within_one_percent(tmp_path):
    """A scene vignetted by the lensfun profile of the lens its EXIF names, measured with it."""
    pytest.importorskip("lensfunpy")
    pytest.importorskip("exiv2")
    from estimator.io.exif import write_metadata
    from estimator.lens.vignetting import lensfun_profile

    lens = dict(make="Canon", model="Canon EOS 600D", lens_model="Canon EF-S 18-55mm f/3.5-5.6 IS",
                focal_length_mm=18.0, f_number=5.6)
    spec = synth.SceneSpec(width=400, height=300, occluder_height_px=150, seed=4)
    scene = synth.render_scene(spec, CAM)
    gain = lensfun_profile(lens["make"], lens["model"], lens["lens_model"], 18.0, 5.6, None,
                           (300, 400)).full()
    counts = np.rint(256 + (scene.counts.astype(float) - 256) * gain).astype(np.uint16)
    path = tmp_path / "lens.dng"
    path.write_bytes(synth.dng_bytes(counts, CAM))
    write_metadata(path, lens)
    plain = measure_photo(path, lit=LIT, shadow=SHADOW)
    res = measure_photo(path, lit=LIT, shadow=SHADOW, vignetting="lensfun")
    assert abs(plain.measurement.ratio / spec.ratio - 1) > 0.05  # the lens's fall-off biases it
    assert res.measurement.ratio == pytest.approx(spec.ratio, rel=0.01)
    assert res.vignetting.startswith("lensfun profile")
