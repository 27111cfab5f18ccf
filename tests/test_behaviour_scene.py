"""The scene model's weak spots (issue 29): one view factor given alone, --model textbook with
a tilted surface, a geometry sky_view of 0 in a regions file.

Truth: ``Omega = pi (r V_s - V_l) / (K cos i)`` (docs/physics.md) with the factor not
given at its open-sky value 1; a view factor lies in (0, 1].
"""

import io
import json
import math

import pytest

from estimator.cli.command import main
from estimator.errors import EstimatorError, InputValueError, RegionError
from estimator.measure.regions import check_geometry
from estimator.scene.model import SceneInputs, resolve_scene_model
from estimator.scene.skyview import sky_view_from_geometry
from estimator.synth import scenes as synth


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    folder = tmp_path_factory.mktemp("scene")
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96, occluder_height_px=100))
    img, side = synth.write_scene(scene, folder / "s.dng")
    return folder, str(img), str(side)


def _measure(args):
    out = io.StringIO()
    rc = main(["measure", *args, "--json"], out=out)
    return rc, (json.loads(out.getvalue()) if rc == 0 else None)


# ------------------------------------------------------- one view factor alone
@pytest.mark.parametrize("given, v_lit, v_shadow", [
    ({"sky_view_lit": 0.8}, 0.8, 1.0), ({"sky_view_shadow": 0.6}, 1.0, 0.6)])
def test_one_view_factor_given_alone_takes_the_sky_view_rung(given, v_lit, v_shadow):
    m = resolve_scene_model(None, SceneInputs(**given))
    assert (m.name, m.sky_view_lit, m.sky_view_shadow) == ("sky_view", v_lit, v_shadow)
    assert m.view_source == "given"


@pytest.mark.parametrize("option, value, v_lit, v_shadow", [
    ("--sky-view-lit", "0.8", 0.8, 1.0), ("--sky-view-shadow", "0.6", 1.0, 0.6)])
def test_one_view_factor_alone_through_measure_and_solve(photo, option, value, v_lit, v_shadow):
    """The other factor stays 1 (open sky): Omega = pi (r V_s - V_l) / K."""
    _, img, side = photo
    rc, d = _measure([img, "--regions", side, option, value])
    assert rc == 0
    assert (d["model"], d["sky_view_lit"], d["sky_view_shadow"]) == ("sky_view", v_lit, v_shadow)
    r, k = d["ratio"], d["luminance_ratio"]
    assert d["solid_angle_sr"] == pytest.approx(math.pi * (r * v_shadow - v_lit) / k, rel=1e-12)
    out = io.StringIO()
    assert main(["solve", "--ratio", "5", option, value, "--json"], out=out) == 0
    s = json.loads(out.getvalue())
    assert (s["sky_view_lit"], s["sky_view_shadow"]) == (v_lit, v_shadow)
    assert s["solid_angle_sr"] == pytest.approx(math.pi * (5 * v_shadow - v_lit) / 300_000,
                                                rel=1e-12)


# ------------------------------------------------------- textbook and a tilt
def test_textbook_model_refuses_a_tilted_surface(photo, capsys):
    """The textbook rung is a horizontal surface: a tilt contradicts it (not silently
    dropped, nor used)."""
    with pytest.raises(EstimatorError, match="--model textbook"):
        resolve_scene_model(None, SceneInputs(model="textbook", surface_tilt_rad=math.radians(20)))
    m = resolve_scene_model(None, SceneInputs(model="textbook"))
    assert (m.name, m.incidence_rad, m.sky_view_lit, m.sky_view_shadow) == ("textbook", 0, 1, 1)
    _, img, side = photo
    capsys.readouterr()
    rc, _ = _measure([img, "--regions", side, "--model", "textbook", "--surface-tilt", "20"])
    err = capsys.readouterr().err
    assert rc == 2 and "--model textbook" in err and "Traceback" not in err


# ------------------------------------------------------- sky_view 0 in a regions file
@pytest.mark.parametrize("side_name", ["lit", "shadow"])
def test_a_geometry_sky_view_of_zero_in_a_regions_file_is_refused(photo, capsys, side_name):
    """V in (0, 1]: 0 would make the shadow's sky (or the no-sun ratio V_l/V_s) vanish."""
    folder, img, side = photo
    doc = json.loads(open(side).read())
    for v, ok in ((0, False), (0.0, False), (-0.5, False), (0.5, True), (1, True),
                  (1.0000001, False)):
        doc["geometry"] = {side_name: {"sky_view": v}}
        path = folder / f"g_{side_name}.json"
        path.write_text(json.dumps(doc))
        capsys.readouterr()
        rc, d = _measure([img, "--regions", str(path)])
        err = capsys.readouterr().err
        if ok:
            assert rc == 0 and d[f"sky_view_{side_name}"] == v, err
        else:
            assert rc == 2 and "sky_view must be a number in (0, 1]" in err, err


def test_sky_view_zero_refused_by_each_layer():
    """The regions-file check and the geometry reader each refuse 0 (a library caller can
    reach the second without the first)."""
    for v in (0, 0.0, -0.1):
        with pytest.raises(RegionError, match=r"sky_view must be a number in \(0, 1\]"):
            check_geometry({"shadow": {"sky_view": v}})
        with pytest.raises(InputValueError, match=r"sky_view must be in \(0, 1\]"):
            sky_view_from_geometry({"sky_view": v})
    check_geometry({"shadow": {"sky_view": 1}})
    assert sky_view_from_geometry({"sky_view": 1})[0] == 1.0
    assert sky_view_from_geometry({"sky_view": 0.25})[0] == 0.25


@pytest.mark.parametrize("side_name", ["lit", "shadow"])  # lit: found by issue 29, fixed by 25
def test_the_scene_model_refuses_a_geometry_sky_view_of_zero(side_name):
    """A library caller's SceneInputs(geometry=...) skips the regions-file check: the scene
    model must refuse V = 0 itself."""
    with pytest.raises(InputValueError):
        resolve_scene_model(None, SceneInputs(geometry={side_name: {"sky_view": 0.0}}))
