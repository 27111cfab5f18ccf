"""Independent reference (issue 25): scenes path-traced by Mitsuba 3, committed as small EXRs.

docs/mitsuba_reference.py rendered them (grey ground, uniform sky, a flat sun disk of
known solid angle, a black square plate at 1 m; a uniform sky, and CIE type 12 as an envmap
whose orientation the script checks by irradiance); these tests read the files only.
"""

import io
import json
from pathlib import Path

import pytest

from estimator.cli.command import main

pytest.importorskip("OpenImageIO")
DATA = Path(__file__).parent / "data" / "mitsuba"
SCENES = sorted(p.stem for p in DATA.glob("*.exr"))


def _measure(name, *extra, regions=None):
    doc = json.loads((DATA / f"{name}.json").read_text())
    out = io.StringIO()
    args = ["measure", str(DATA / f"{name}.exr"), "--regions", str(regions or DATA / f"{name}.json"),
            "--sun-zenith", str(doc["truth"]["sun_zenith_deg"]), "--json", *extra]
    assert main(args, out=out) == 0
    return json.loads(out.getvalue()), doc["truth"]


def test_the_references_are_there():
    assert len(SCENES) >= 3


@pytest.mark.parametrize("name", SCENES)
@pytest.mark.parametrize("method", ["mean", "median"])
def test_with_the_geometry_the_answer_is_the_renders_sun(name, method):
    sky = json.loads((DATA / f"{name}.json").read_text())["truth"]["sky"]
    r, truth = _measure(name, "--method", method, "--sun-azimuth", "180", "--sky", sky)
    assert r["solid_angle_sr"] == pytest.approx(truth["solid_angle_sr"], rel=0.02)
    lo, hi = r["solid_angle_ci_sr"]
    assert lo <= truth["solid_angle_sr"] <= hi


@pytest.mark.parametrize("name", SCENES)
def test_without_the_geometry_the_bias_is_flagged(name, tmp_path):
    doc = json.loads((DATA / f"{name}.json").read_text())
    doc.pop("geometry")
    doc["image"] = str(DATA / f"{name}.exr")
    p = tmp_path / "r.json"
    p.write_text(json.dumps(doc))
    # the camera's ground scale across the image (1 m over 320 px)
    r, truth = _measure(name, "--occluder-height", "1", "--ground-scale", "0.003125", regions=p)
    bias = r["solid_angle_sr"] / truth["solid_angle_sr"] - 1
    assert bias > 0.005  # the plate hides sky: the textbook reads high
    assert bias < 0.03 or "occluder_hides_sky" in r["flags"]
    assert "the occluder hides only the sun" in r["model_reason"]
