"""The benchmark on a tiny configuration: tables, finite numbers, charts. No timing asserts."""

import csv
import math

from estimator.bench.sweeps import cramer_rao_log_ratio_sd, run_bench
from estimator.measure.regions import parse_region_list, rasterize
from estimator.synth import scenes as synth


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_tiny_bench_writes_tables_and_charts(tmp_path):
    summary, silent = run_bench(str(tmp_path), tiny=True, out=open("/dev/null", "w"))
    speed = _rows(tmp_path / "speed.csv")
    assert set(speed[0]) == {"megapixels", "width", "height", "what", "seconds",
                             "relative_to_bare_decode", "repeats"}
    assert {r["what"] for r in speed} >= {"bare rawpy decode", "decode mosaic", "mosaic/file/mean"}
    assert all(math.isfinite(float(r["seconds"])) and float(r["seconds"]) > 0 for r in speed)
    acc = _rows(tmp_path / "accuracy.csv")
    assert set(acc[0]) >= {"method", "texture", "noise", "seconds", "rel_error", "covered",
                           "flags", "error", "crb_rel_sd"}
    for r in acc:  # a number, or a stated refusal
        assert math.isfinite(float(r["rel_error"])) or r["error"]
        assert math.isfinite(float(r["seconds"])) and math.isfinite(float(r["crb_rel_sd"]))
    summ = _rows(tmp_path / "accuracy_summary.csv")
    assert {r["method"] for r in summ} == {r["method"] for r in acc}
    for r in summ:  # an RMSE, unless the method refused every scene (and says how often)
        assert math.isfinite(float(r["rmse"])) or r["refused"] == r["runs"]
        assert math.isfinite(float(r["seconds_largest"]))
    assert sum(math.isfinite(float(r["rmse"])) for r in summ) >= 4
    stab = _rows(tmp_path / "stability.csv")
    assert {r["stressor"] for r in stab} >= {"shadow SNR", "clipped fraction", "display encoding"}
    for r in stab:
        assert math.isfinite(float(r["rel_error"])) or r["error"]
    for png in ("speed_accuracy.png", "stability.png"):
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
    text = (tmp_path / "summary.md").read_text()
    assert "Silent failures" in text and "x bare rawpy decode" in text
    assert len(silent) == sum(r["silent"] == "True" for r in stab)
    # the JPEG baseline is badly wrong: the pitfall shows in the table
    jpeg = [r for r in summ if r["method"] == "baseline: JPEG as linear"][0]
    assert float(jpeg["rmse"]) > 0.3


def test_bench_refuses_to_overwrite(tmp_path):
    (tmp_path / "speed.csv").write_text("mine")
    import pytest

    from estimator.errors import OutputExistsError
    with pytest.raises(OutputExistsError):
        run_bench(str(tmp_path), tiny=True)
    assert (tmp_path / "speed.csv").read_text() == "mine"


def test_cramer_rao_bound_against_simulation():
    """The ratio of means is nearly efficient on uniform scenes: its scatter sits at the bound."""
    from dataclasses import replace

    import numpy as np
    from conftest import mosaic_image as _image
    from conftest import scene_masks as _masks

    from estimator.measure.ratio import measure_ratio

    spec = synth.SceneSpec(width=128, height=96, occluder_height_px=100)
    cam = synth.CameraSpec(gain_e_per_dn=1.0, read_noise_dn=4.0)
    logs = []
    for seed in range(150):
        scene = synth.render_scene(replace(spec, seed=seed), cam)
        img = _image(scene.counts, cam)
        logs.append(math.log(measure_ratio(img, *_masks(scene, img)).ratio))
    shape = (96, 128)
    lit = rasterize(parse_region_list(scene.regions["lit"], "lit"), shape)
    sh = rasterize(parse_region_list(scene.regions["shadow"], "shadow"), shape)
    bound = cramer_rao_log_ratio_sd(scene, lit, sh)
    sd = float(np.std(logs, ddof=1))
    # 150 samples: the sample sd is within about +/-15% (2.5 sigma) of the true one
    assert 0.85 * bound < sd < 1.25 * bound
