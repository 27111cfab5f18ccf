"""The penumbra's limb darkening: a chosen u (0 for a uniform disk) and its range in the interval.

Truth: `render_edge` box-integrates the exact model for a given u; the fit's response to u
is checked against refitting with u moved (the linear response is what the interval adds).
"""

import math

import pytest

from estimator.errors import RegionError
from estimator.penumbra import profile as P

ALPHA = math.radians(0.2666)
THETA = math.radians(30.0)


def _profile(width, u, *, blur=0.0, noise=0.004, seed=3):
    H = width / P.penumbra_width(1.0, THETA, ALPHA)
    half = int(1.2 * width + 5 * blur + 30)
    img = P.render_edge((120, 2 * half + 20), alpha=ALPHA, H_px=H, theta=THETA, u=u,
                        blur_px=blur, edge_angle=0.05, levels=(0.2, 1.0), noise_sd=noise,
                        seed=seed)
    edge = P.find_edge(img)
    return P.measure_profile(img, None, edge.point, edge.angle_rad, half_length=half), H


def _fit(prof, H, **kw):
    return P.fit_penumbra(prof, H=H * 1e-3, theta=THETA, ground_scale=1e-3, **kw)


def test_wrong_u_is_covered_by_its_range_and_not_without_it():
    prof, H = _profile(40, 0.8)
    wide, bare = _fit(prof, H), _fit(prof, H, u_range=0.0)
    assert wide.alpha_rad == bare.alpha_rad  # the range moves the interval, not the answer
    assert bare.alpha_rad / ALPHA - 1 == pytest.approx(-0.034, abs=0.012)  # u 0.6 for 0.8: narrow
    assert not bare.alpha_ci_rad[0] <= ALPHA <= bare.alpha_ci_rad[1]
    assert wide.alpha_ci_rad[0] <= ALPHA <= wide.alpha_ci_rad[1]
    # the added width is the fit's response to u moved by the whole range
    moved = _fit(prof, H, u=0.8, u_range=0.0)
    added = (wide.alpha_ci_rad[1] - wide.alpha_rad) - (bare.alpha_ci_rad[1] - bare.alpha_rad)
    assert added == pytest.approx(abs(moved.alpha_rad - bare.alpha_rad), rel=0.25)


def test_uniform_disk_with_u_zero():
    prof, H = _profile(30, 0.0)
    right = _fit(prof, H, u=0.0, u_range=0.0)
    assert right.alpha_rad == pytest.approx(ALPHA, rel=0.005)
    assert right.alpha_ci_rad[0] <= ALPHA <= right.alpha_ci_rad[1]
    wrong = _fit(prof, H, u_range=0.0)  # the default u = 0.6 reads a uniform disk wide
    assert wrong.alpha_rad / ALPHA - 1 > 0.04


def test_geometric_estimate_refuses_a_u_outside_0_1():
    from estimator.penumbra.geometry import geometric_estimate

    with pytest.raises(RegionError, match="limb darkening"):
        geometric_estimate(None, None, None, None, None, None, occluder_height_m=1.0,
                           ground_scale_m_per_px=0.001, limb_darkening=1.5)


def test_measure_limb_darkening_option(tmp_path):
    import io
    import json

    from estimator.cli.command import main
    from estimator.constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
    from estimator.synth import scenes as synth

    h_px = 20 / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))  # a 20 px uniform-disk penumbra
    spec = synth.SceneSpec(width=320, height=240, solid_angle_sr=SUN_SOLID_ANGLE_SR,
                           occluder_height_px=h_px, limb_darkening=0.0, seed=2)
    img, side = synth.write_scene(synth.render_scene(spec, synth.CameraSpec()), tmp_path / "u.dng")
    base = ["measure", str(img), "--regions", str(side), "--occluder-height",
            str(h_px * 0.001), "--ground-scale", "0.001", "--json"]
    got = {}
    for u in ("0", None):
        out = io.StringIO()
        assert main(base + (["--limb-darkening", u] if u else []), out=out) == 0
        got[u] = json.loads(out.getvalue())
    truth = math.degrees(SUN_ANGULAR_DIAMETER_RAD)
    assert got["0"]["penumbra_limb_darkening"] == 0.0 and got[None]["penumbra_limb_darkening"] == 0.6
    assert got["0"]["geometric_angular_diameter_deg"] == pytest.approx(truth, rel=0.01)
    lo, hi = got["0"]["geometric_angular_diameter_ci_deg"]
    assert lo <= truth <= hi
    assert got[None]["geometric_angular_diameter_deg"] / truth - 1 > 0.015  # u = 0.6 reads wide
    assert main(["measure", str(img), "--regions", str(side), "--limb-darkening", "0.3"],
                out=io.StringIO()) == 2
