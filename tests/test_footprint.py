"""Footprint mode (issue 25): the shadow as a plate at the occluder's height, from the photo."""

import io
import json
import math

import numpy as np
import pytest

from estimator.cli.command import main
from estimator.measure.tiles import WindowMask
from estimator.scene.footprint import footprint_bias, footprint_geometry
from estimator.scene.occluders import sky_fraction
from estimator.synth.files import write_scene
from test_occluded_synth import _scene


def test_footprint_plate_has_the_regions_area_and_aspect():
    mask = np.zeros((40, 80), bool)
    yy, xx = np.mgrid[:40, :80]
    mask[((yy - 19.5) / 20) ** 2 + ((xx - 39.5) / 40) ** 2 <= 1] = True  # an ellipse
    wm = WindowMask(10, 50, 100, 180, mask)
    geo = footprint_geometry(wm, 1, 0.01, 2.0)
    p = geo["shadow"]["plate"]
    assert p["width"] * p["length"] == pytest.approx(mask.sum() * 1e-4, rel=1e-9)
    assert p["width"] / p["length"] == pytest.approx(2.0) and p["height"] == 2.0
    grown = footprint_geometry(wm, 2, 0.01, 2.0, band_px=4)["shadow"]["plate"]
    assert grown["width"] == pytest.approx(2 * p["width"] + 0.08)  # half mode: 2 frame px each


def test_footprint_bias_is_the_textbooks_error():
    wm = WindowMask.rectangle(0, 30, 0, 30)
    geo = footprint_geometry(wm, 1, 0.01, 1.0)  # a 0.3 m square at 1 m
    fs, biases = footprint_bias(8.0, geo, 0.0)
    plate = {"plate": {"width": 0.3, "length": 0.3, "height": 1.0}}
    for f, sky in zip(fs, ("uniform", 12)):  # the area means over the shadow
        assert f == pytest.approx(sky_fraction(plate, "shadow", sky, 0.0, extent=(0.3, 0.3)).fraction)
    assert 0.02 < 1 - fs[0] < 0.0278 < 0.06 < 1 - fs[1] < 0.068
    assert biases[1] == pytest.approx(7.0 / (8.0 * fs[1] - 1) - 1)


def _run(img, regions, zen, *extra):
    out = io.StringIO()
    assert main(["measure", img, "--regions", regions, "--sun-zenith", str(zen), "--json",
                 "--occluder-height", "1", "--ground-scale", "0.003", *extra], out=out) == 0
    return json.loads(out.getvalue())


def test_without_a_geometry_the_footprint_corrects_or_flags(tmp_path):
    sc = _scene("plate", 0.3, 0.3, 1.0, 0.003, "clear", 30)
    img, side = write_scene(sc, tmp_path / "s.dng")
    doc = json.loads(open(side).read())
    doc.pop("geometry")
    regions = tmp_path / "r.json"
    regions.write_text(json.dumps(doc))
    truth = sc.truth()["solid_angle_sr"]
    plain = _run(img, str(regions), 30)
    assert plain["solid_angle_sr"] / truth - 1 > 0.03 and "occluder_hides_sky" in plain["flags"]
    # the synthetic shadow region stays this far inside the shadow's edge
    margin = sc.regions["shadow"][0]["rect"][0] - (320 - 0.3 / 0.003) / 2
    fixed = _run(img, str(regions), 30, "--footprint", str(margin), "--sky", "clear")
    assert fixed["solid_angle_sr"] == pytest.approx(truth, rel=0.02)
    lo, hi = fixed["solid_angle_ci_sr"]
    assert lo <= truth <= hi
    assert "footprint mode" in fixed["model_reason"] and "occluder_hides_sky" not in fixed["flags"]
