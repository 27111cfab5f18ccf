"""Sky fractions in the scene model: --sky, the geometry kinds, the clear sky's systematic."""

import io
import json
import math

import pytest

from estimator import radiometry as rad
from estimator.cli.command import main
from estimator.errors import EstimatorError, RegionError
from estimator.measure.regions import check_geometry
from estimator.sample import sample_path
from estimator.scene.fractions import geometry_fractions
from estimator.scene.model import SceneInputs, resolve_scene_model, solve
from estimator.scene.occluders import sky_fraction

PLATE = {"shadow": {"plate": {"width": 0.3, "length": 0.3, "height": 1.0}}}


def _model(sky, zenith_deg=0.0, geometry=PLATE, azimuth=None):
    return resolve_scene_model(None, SceneInputs(
        sun_zenith_rad=math.radians(zenith_deg), geometry=geometry, sky=sky,
        sun_azimuth_rad=None if azimuth is None else math.radians(azimuth)))


def test_omega_uses_the_sky_fraction():
    m = _model("cie:12", 30)
    fs = sky_fraction(PLATE["shadow"], "shadow", 12, math.radians(30)).fraction
    assert m.sky_view_shadow == pytest.approx(fs) and m.sky_view_lit == 1.0
    assert m.view_factor_shadow == pytest.approx(
        sky_fraction(PLATE["shadow"], "shadow", "uniform", math.radians(30)).view_factor)
    assert "F_shadow" in m.reason and "CIE sky type 12" in m.reason
    est = solve(6.0, 300000.0, model=m)
    assert est.solid_angle_sr == pytest.approx(math.pi * (6.0 * fs - 1) / (3e5 * math.cos(math.radians(30))))


def test_clear_sky_interval_spans_types_11_to_13():
    clear, exact = _model("clear", 30), _model("cie:12", 30)
    assert clear.sky_view_shadow == exact.sky_view_shadow
    assert len(clear.alternatives) == 2
    a = solve(6.0, 3e5, ratio_ci=(5.99, 6.01), model=exact).solid_angle_ci_sr
    b = solve(6.0, 3e5, ratio_ci=(5.99, 6.01), model=clear).solid_angle_ci_sr
    assert b[0] <= a[0] and b[1] >= a[1] and (b[0] < a[0] or b[1] > a[1])
    for fl, fs in clear.alternatives:  # each clear type's answer lies inside
        om = rad.sun_solid_angle(6.0, 3e5, math.radians(30), fl, fs)
        assert b[0] <= om <= b[1]


def test_uniform_sky_keeps_the_closed_forms():
    wall = {"shadow": {"wall": {"height": 1.0, "distance": 0.5}}}
    m = _model("uniform", 40, wall)
    assert m.sky_view_shadow == pytest.approx(0.5 * (1 + 0.5 / math.hypot(0.5, 1.0)), rel=1e-12)
    assert m.alternatives == ()


def test_wall_issue_numbers_through_the_model():
    wall = {"shadow": {"wall": {"height": 1.0, "distance": 0.5}}}
    m = _model("clear", 40, wall)
    assert m.sky_view_shadow == pytest.approx(0.50, abs=0.005)
    assert m.view_factor_shadow == pytest.approx(0.72, abs=0.005)


def test_a_cie_sky_needs_the_sun():
    with pytest.raises(EstimatorError, match="needs the sun's position"):
        resolve_scene_model(None, SceneInputs(geometry=PLATE, sky="clear"))
    boxes = {"shadow": {"boxes": [[0.2, 1, -0.5, 0.5, 1]]}}
    with pytest.raises(EstimatorError, match="give --sun-azimuth"):
        _model("clear", 30, boxes)
    assert _model("clear", 30, boxes, azimuth=90).sky_view_shadow < 1


def test_sky_without_geometry_is_refused_and_textbook_says_what_it_assumes():
    with pytest.raises(EstimatorError, match="matters only with an occluder geometry"):
        resolve_scene_model(None, SceneInputs(sky="clear"))
    for m in (resolve_scene_model(None, SceneInputs()),
              resolve_scene_model(None, SceneInputs(sun_zenith_rad=0.5))):
        assert "the occluder hides only the sun" in m.reason


def test_unhidden_sun_is_pointed_out():
    fr = geometry_fractions({"shadow": {"pole": {"diameter": 0.05, "height": 1, "distance": 1,
                                                 "azimuth": 180}}}, "clear", 0.5, 0.0)
    assert "does not hide the sun" in fr.source


def test_regions_file_accepts_the_new_kinds_and_refuses_typos():
    check_geometry({"shadow": {"plate": {"width": 0.3, "length": 0.3, "height": 1, "x": -0.2,
                                         "y": 0.1, "azimuth": -30}},
                    "lit": {"pole": {"diameter": 0.1, "height": 2, "distance": 1}}})
    check_geometry({"shadow": {"wall": {"height": 1, "distance": 0.5, "azimuth": 120}}})
    with pytest.raises(RegionError, match="plate must be"):
        check_geometry({"shadow": {"plate": {"width": 0.3, "height": 1}}})
    with pytest.raises(RegionError, match="plate must be"):
        check_geometry({"shadow": {"plate": {"width": 0.3, "length": 1, "height": 1, "hue": 2}}})
    with pytest.raises(RegionError, match="height must be a finite number >= 0"):
        check_geometry({"shadow": {"pole": {"diameter": 0.1, "height": -2, "distance": 1}}})


def _measure(tmp_path, *extra, geometry=PLATE):
    doc = json.loads(open(sample_path("textbook.json")).read())
    doc["geometry"] = geometry
    p = tmp_path / "r.json"
    p.write_text(json.dumps(doc))
    out = io.StringIO()
    code = main(["measure", sample_path("textbook.dng"), "--regions", str(p), "--json", *extra],
                out=out)
    return code, (json.loads(out.getvalue()) if code == 0 else None)


def test_cli_sky_option(tmp_path):
    code, u = _measure(tmp_path, "--sun-zenith", "0")
    code2, c = _measure(tmp_path, "--sun-zenith", "0", "--sky", "clear")
    assert code == code2 == 0
    assert u["sky"] == "uniform sky" and c["sky"].startswith("CIE sky type 12")
    assert c["sky_view_shadow"] == pytest.approx(0.932, abs=1e-3)
    assert c["view_factor_shadow"] == pytest.approx(u["sky_view_shadow"])
    assert c["solid_angle_sr"] < u["solid_angle_sr"]  # more hidden sky: less sun needed
    with pytest.raises(SystemExit) as e:
        main(["measure", "x.dng", "--sky", "cie:16"], out=io.StringIO())
    assert e.value.code == 2


def test_occluder_reflection_flag(tmp_path):
    box = {"shadow": {"boxes": [[-0.2, 0.2, -1.1, -0.3, 1.0]]}}
    _, r = _measure(tmp_path, "--sun-zenith", "30", "--sun-azimuth", "180", geometry=box)
    assert "occluder_reflection" in r["flags"]
    assert "albedo 0.2-0.6" in json.dumps(r["flag_messages"])
    black = {"shadow": {"boxes": [[-0.2, 0.2, -1.1, -0.3, 1.0, 0.0]]}}
    _, r = _measure(tmp_path, "--sun-zenith", "30", "--sun-azimuth", "180", geometry=black)
    assert "occluder_reflection" not in r["flags"]
    small = {"shadow": {"plate": {"width": 0.1, "length": 0.1, "height": 1.0}}}
    _, r = _measure(tmp_path, "--sun-zenith", "0", geometry=small)
    assert "occluder_reflection" not in r["flags"]


def test_reflection_range_holds_the_path_traced_box():
    """Issue 25: a 0.4 x 0.8 x 1 m box of albedo 0.5 at 30 deg made its shadow 13% brighter
    (Mitsuba) and Omega -12.6%; the flag's range for albedo 0.5 holds both."""
    from estimator.measure.flags import occluder_reflection
    import re
    (f,) = occluder_reflection(9.84, 0.84, 0.656, 0.19, albedo=0.5)
    lo, hi = (float(v) for v in re.search(r"(\d+\.\d+)-(\d+\.\d+)% brighter", f.message).groups())
    om_lo, om_hi = (float(v) for v in re.search(r"angle ([-+]\d+\.\d+)% to ([-+]\d+\.\d+)%",
                                                f.message).groups())
    assert lo <= 13 <= hi and om_lo <= -12.6 <= om_hi


def test_sky_view_gradient_flag():
    from estimator.measure.flags import sky_view_gradient
    # r F_s - F_l = 4; a shadow F range of 0.05 at r = 6: up to 3.75%
    assert sky_view_gradient("mean", 6.0, 1.0, 5 / 6, (0.0, 0.05)) == []
    (f,) = sky_view_gradient("edge", 6.0, 1.0, 5 / 6, (0.0, 0.05))
    assert f.name == "sky_view_gradient" and "up to 4%" in f.message and "strip" in f.message
    assert sky_view_gradient("median", 6.0, 1.0, 5 / 6, (0.0, 0.02)) == []  # 1.5%: below 2%


def test_extent_spread_reaches_the_model():
    geometry = {"shadow": {"wall": {"height": 1.0, "distance": 0.4}}, "extent": {"shadow": [1.0, 0.5]}}
    near = _model("clear", 40, geometry)
    far = _model("clear", 40, {**geometry, "extent": {"shadow": [1.0, 0.05]}})
    assert near.fraction_spread[1] > 5 * far.fraction_spread[1] > 0  # about linear in the size


@pytest.mark.parametrize("geometry, match", [
    ({"shadow": {"plate": {"width": 0.3, "length": 0.3, "height": 0}}}, "height must be > 0"),
    ({"shadow": {"pole": {"diameter": 2, "height": 1, "distance": 0.5}}}, "inside the pole"),
    ({"shadow": {"plate": {"width": 1e6, "length": 1e6, "height": 1}}}, "of the sky's light"),
])
def test_impossible_geometry_is_refused(geometry, match):
    with pytest.raises(EstimatorError, match=match):
        _model("clear", 20, geometry, azimuth=180)
