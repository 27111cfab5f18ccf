"""Physically consistent synthetic scenes (issue 25): real occluders under a uniform or clear sky.

The must-show: with the geometry given (the sidecar's), the mean and the median are within
2% of the true solid angle and the truth lies inside the interval; without it the textbook
answer is biased by what the occluder hides.
"""

import io
import json
import math

import numpy as np
import pytest

from estimator.cli.command import main
from estimator.constants import SUN_SOLID_ANGLE_SR
from estimator.scene.occluders import sky_fraction
from estimator.synth.files import write_scene
from estimator.synth.occluded import OccluderSpec, render_occluded
from estimator.synth.scenes import CameraSpec, SceneSpec

#: (kind, width, length, height [m], ground scale [m/px], sky, sun zenith [deg])
SCENES = [
    ("plate", 0.1, 0.1, 1.0, 0.001, "clear", 0),
    ("plate", 0.3, 0.3, 1.0, 0.003, "clear", 30),
    ("plate", 0.3, 0.3, 1.0, 0.003, "uniform", 0),
    ("plate", 1.0, 1.0, 1.0, 0.01, "clear", 0),
    ("plate", 0.6, 0.6, 1.0, 0.006, "clear", 60),
    ("box", 0.4, 0.8, 1.0, 0.004, "clear", 30),
    ("wall", 0.0, 0.0, 1.0, 0.008, "clear", 40),
    ("wall", 0.0, 0.0, 1.0, 0.008, "uniform", 40),
]


def _scene(kind, w, l, h, scale, sky, zen, seed=5):
    spec = SceneSpec(width=320, height=240, solid_angle_sr=SUN_SOLID_ANGLE_SR, luminance_ratio=3e5,
                     sun_zenith_rad=math.radians(zen), seed=seed)
    occ = OccluderSpec(kind=kind, width=w, length=l, height=h, sky=sky,
                       ground_scale_m_per_px=scale, node_px=32)
    return render_occluded(spec, CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0), occ)


def _measure(img, side, zen, method, sky=None, geometry=True, tmp=None):
    path = side
    if not geometry:
        doc = json.loads(open(side).read())
        doc.pop("geometry")
        path = str(tmp / "nogeo.json")
        open(path, "w").write(json.dumps(doc))
    args = ["measure", img, "--regions", path, "--method", method, "--sun-zenith", str(zen), "--json"]
    if geometry:
        args += ["--sky", sky, "--sun-azimuth", "180"]
    out = io.StringIO()
    assert main(args, out=out) == 0
    return json.loads(out.getvalue())


@pytest.mark.parametrize("case", SCENES, ids=lambda c: f"{c[0]}-{c[1]}-{c[5]}-z{c[6]}")
def test_with_the_geometry_mean_and_median_hold_the_truth(case, tmp_path):
    sc = _scene(*case)
    img, side = write_scene(sc, tmp_path / "s.dng")
    truth = sc.truth()["solid_angle_sr"]
    for method in ("mean", "median"):
        r = _measure(img, side, case[6], method, case[5])
        assert r["solid_angle_sr"] == pytest.approx(truth, rel=0.02), (method, r["model_reason"])
        lo, hi = r["solid_angle_ci_sr"]
        assert lo <= truth <= hi, method


def test_the_truth_is_what_was_rendered():
    sc = _scene("plate", 0.3, 0.3, 1.0, 0.003, "clear", 30)
    t = sc.truth()
    # the region means' ratio against the model's: F and the sun over the regions
    sun = 3e5 * SUN_SOLID_ANGLE_SR * math.cos(math.radians(30)) / math.pi
    assert t["sun_visible_shadow"] == 0.0 and t["sun_visible_lit"] == pytest.approx(1.0)
    assert t["ratio"] == pytest.approx((t["sky_fraction_lit"] + sun) / t["sky_fraction_shadow"], rel=1e-5)
    # the shadow's area-mean fraction near the sky fraction at its centre (fine grid)
    centre = sky_fraction({"plate": {"width": 0.3, "length": 0.3, "height": 1.0}}, "shadow", 12,
                          math.radians(30), math.pi)
    assert t["sky_fraction_shadow"] == pytest.approx(centre.fraction, abs=3e-3)
    assert t["sky_view_shadow"] == pytest.approx(centre.view_factor, abs=3e-3)
    assert t["sky_fraction_shadow"] < t["sky_view_shadow"]  # the plate hides the bright sky


def test_the_penumbra_is_the_disk_occlusion():
    sc = _scene("plate", 0.1, 0.1, 1.0, 0.001, "uniform", 0)
    frac = sc.sun_fraction[120]  # one row across the shadow
    assert frac.min() == 0.0 and frac.max() == 1.0
    band = (frac > 0) & (frac < 1)
    # each edge's penumbra is about 2 alpha h / scale = 9.3 px wide
    widths = np.diff(np.flatnonzero(np.diff(band.astype(int))))
    assert 7 <= widths[0] <= 11


def test_without_the_geometry_the_textbook_is_biased(tmp_path):
    sc = _scene("plate", 0.3, 0.3, 1.0, 0.003, "clear", 30)
    img, side = write_scene(sc, tmp_path / "s.dng")
    truth = sc.truth()["solid_angle_sr"]
    r = _measure(img, side, 30, "mean", geometry=False, tmp=tmp_path)
    assert r["solid_angle_sr"] / truth - 1 > 0.03
    assert "the occluder hides only the sun" in r["model_reason"]


def test_synth_cli_writes_a_real_occluder_scene_and_refuses_what_it_does_not_render(tmp_path):
    out = tmp_path / "p.dng"
    args = ["synth", "-o", str(out), "--occluder", "box", "--occluder-size", "0.4,0.8,1",
            "--sun-zenith", "30", "--size", "320x240", "--ground-scale", "0.004", "--sky", "uniform"]
    assert main(args, out=io.StringIO()) == 0
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["occluder"]["kind"] == "box" and "boxes" in doc["geometry"]["shadow"]
    assert doc["truth"]["sky_fraction_shadow"] == pytest.approx(doc["truth"]["sky_view_shadow"], rel=1e-9)
    for extra in (["--sky-view-shadow", "0.8"], ["--occluder-size", "1"]):
        assert _code([*args, "--force", *extra]) == 2
    assert _code(["synth", "-o", str(tmp_path / "e.dng"), "--sky", "clear"]) == 2
    assert not (tmp_path / "e.dng").exists()


def _code(args):
    """main's exit code for a usage error (returned, or raised by argparse)."""
    try:
        return main(args, out=io.StringIO())
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize("case", [SCENES[3], SCENES[7]], ids=["plate-1.0", "wall-uniform"])
def test_edge_and_fit_are_right_or_flag_the_sky_view_gradient(case, tmp_path):
    sc = _scene(*case)
    img, side = write_scene(sc, tmp_path / "s.dng")
    truth = sc.truth()["solid_angle_sr"]
    seen = []
    for method in ("edge", "fit"):
        r = _measure(img, side, case[6], method, case[5])
        off = abs(r["solid_angle_sr"] / truth - 1)
        assert off < 0.03 or "sky_view_gradient" in r["flags"], (method, off, r["flags"])
        seen.append(off)
    assert max(seen) > 0.03  # these scenes do mislead a method that reads part of a region
    r = _measure(img, side, case[6], "mean", case[5])
    assert "sky_view_gradient" not in r["flags"]


def test_a_geometry_that_leaves_the_shadow_in_the_sun_is_flagged(tmp_path):
    """A box beside its shadow patch casts that shadow only with the sun where the scene had it:
    with the sun assumed at the zenith, the patch is sunlit by the geometry's own account, and
    the answer (here -13%, the cos 30 deg the model did not know) is flagged, not printed clean."""
    out = tmp_path / "b.dng"
    assert main(["synth", "-o", str(out), "--occluder", "box", "--occluder-size", "0.4,0.8,1",
                 "--size", "320x240", "--ground-scale", "0.004"], out=io.StringIO()) == 0
    side = tmp_path / "b.json"
    truth = json.loads(side.read_text())["truth"]["solid_angle_sr"]

    def measured(*extra):
        buf = io.StringIO()
        assert main(["measure", str(out), "--regions", str(side), "--json", *extra], out=buf) == 0
        return json.loads(buf.getvalue().splitlines()[-1])
    assumed = measured()
    assert "shadow_not_shaded" in assumed["flags"]
    assert assumed["solid_angle_sr"] / truth - 1 < -0.1
    given = measured("--sun-zenith", "30", "--sun-azimuth", "180")
    assert "shadow_not_shaded" not in given["flags"]
    assert given["solid_angle_sr"] / truth == pytest.approx(1, abs=0.02)


def test_shadow_not_shaded_names_where_the_sun_was():
    from estimator.measure.flags import shadow_not_shaded
    assert shadow_not_shaded(False, True) == []
    assumed, = shadow_not_shaded(True, False)
    given, = shadow_not_shaded(True, True)
    assert assumed.name == given.name == "shadow_not_shaded"
    assert "zenith, as assumed" in assumed.message and "given" in given.message
