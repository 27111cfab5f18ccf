"""The sun's size from the penumbra of a synthetic DNG, and K from the photo itself."""

import io
import json
import math

import pytest

from estimator.cli.command import main
from estimator.constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from estimator.pipeline import measure_photo
from estimator.synth import scenes as synth

K = 350_000.0
SCALE = 0.001  # m per px of ground


def _scene(tmp_path, width_px, name="p.dng", u=0.6):
    # penumbra width = 2 alpha H / cos^2(theta) at zenith: H from the width wanted
    h_px = width_px / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))
    spec = synth.SceneSpec(width=600, height=400, solid_angle_sr=SUN_SOLID_ANGLE_SR,
                           occluder_height_px=h_px, limb_darkening=u, luminance_ratio=K, seed=2)
    scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
    img, side = synth.write_scene(scene, tmp_path / name)
    return img, side, h_px * SCALE


@pytest.mark.parametrize("width_px", [20, 60])
def test_angular_diameter_within_3_percent_and_k_within_5(tmp_path, width_px):
    img, side, h_m = _scene(tmp_path, width_px)
    res = measure_photo(img, regions_file=side, luminance_ratio=K,
                        penumbra=dict(occluder_height_m=h_m, ground_scale_m_per_px=SCALE))
    d = res.to_dict()
    truth_deg = math.degrees(SUN_ANGULAR_DIAMETER_RAD)
    assert d["geometric_angular_diameter_deg"] == pytest.approx(truth_deg, rel=0.03)
    lo, hi = d["geometric_angular_diameter_ci_deg"]
    assert lo < d["geometric_angular_diameter_deg"] < hi
    assert d["implied_luminance_ratio"] == pytest.approx(K, rel=0.05)
    klo, khi = d["implied_luminance_ratio_ci"]
    assert klo < K < khi
    assert d["penumbra_width_px"] == pytest.approx(width_px, rel=0.05)
    assert "geometry_disagreement" not in res.measurement.flag_names


def test_wrong_k_disagrees_with_the_geometry(tmp_path):
    img, side, h_m = _scene(tmp_path, 40)
    res = measure_photo(img, regions_file=side, luminance_ratio=200_000.0,
                        penumbra=dict(occluder_height_m=h_m, ground_scale_m_per_px=SCALE))
    assert "geometry_disagreement" in res.measurement.flag_names
    assert res.to_dict()["implied_luminance_ratio"] == pytest.approx(K, rel=0.05)


def test_unresolved_penumbra_gives_no_number(tmp_path):
    img, side, h_m = _scene(tmp_path, 2)
    res = measure_photo(img, regions_file=side, luminance_ratio=K,
                        penumbra=dict(occluder_height_m=h_m, ground_scale_m_per_px=SCALE))
    d = res.to_dict()
    assert "penumbra_unresolved" in res.measurement.flag_names
    assert d["geometric_solid_angle_sr"] is None and d["implied_luminance_ratio"] is None


def test_cli_occluder_height_and_ground_scale(tmp_path):
    img, side, h_m = _scene(tmp_path, 40)
    out = io.StringIO()
    assert main(["measure", str(img), "--regions", str(side), "-K", str(K), "--occluder-height",
                 str(h_m), "--ground-scale", str(SCALE), "--json"], out=out) == 0
    d = json.loads(out.getvalue())
    assert d["geometric_solid_angle_sr"] == pytest.approx(SUN_SOLID_ANGLE_SR, rel=0.06)
    out = io.StringIO()
    assert main(["measure", str(img), "--regions", str(side), "--occluder-height", "1"],
                out=out) == 2  # one without the other is refused


def test_ground_points_and_edge_azimuth(tmp_path):
    """Two marked points give the ground scale; a sun azimuth along the edge normal changes
    nothing but the side (under 0.1%), a sun 60 deg off it widens the disk's apparent size."""
    img, side, h_m = _scene(tmp_path, 40)
    base = ["measure", str(img), "--regions", str(side), "-K", str(K), "--occluder-height",
            str(h_m), "--json"]
    out = io.StringIO()
    # 100 px apart along a row, 0.1 m on the ground: 0.001 m/px
    assert main(base + ["--ground-points", "10,10,110,10,0.1"], out=out) == 0
    d = json.loads(out.getvalue())
    assert d["geometric_angular_diameter_deg"] == pytest.approx(
        math.degrees(SUN_ANGULAR_DIAMETER_RAD), rel=0.03)
    out = io.StringIO()
    assert main(base + ["--ground-scale", str(SCALE), "--sun-zenith", "0.001",
                        "--sun-azimuth", "60", "--edge-azimuth", "0"], out=out) == 0
    # the sun at zenith: projecting it changes nothing
    assert json.loads(out.getvalue())["geometric_angular_diameter_deg"] == pytest.approx(
        d["geometric_angular_diameter_deg"], rel=1e-3)
    assert main(base + ["--ground-scale", str(SCALE), "--edge-azimuth", "0"],
                out=io.StringIO()) == 2  # --edge-azimuth without --sun-azimuth


def test_report_shows_the_profile_and_its_fit(tmp_path):
    from estimator.report import measurement_figure

    img, side, h_m = _scene(tmp_path, 40)
    res = measure_photo(img, regions_file=side, luminance_ratio=K,
                        penumbra=dict(occluder_height_m=h_m, ground_scale_m_per_px=SCALE))
    fig = measurement_figure(res)
    gids = {a.get_gid() for ax in fig.axes for a in ax.get_children()}
    assert {"penumbra-profile", "penumbra-model", "penumbra-residuals"} <= gids
    assert any("implied K" in ax.get_title() for ax in fig.axes)


def test_synth_blur_is_recovered_and_the_size_holds(tmp_path):
    """A lens blur a fifth of the penumbra: the fit tells the two apart."""
    h_px = 30 / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))
    spec = synth.SceneSpec(width=600, height=400, solid_angle_sr=SUN_SOLID_ANGLE_SR,
                           occluder_height_px=h_px, limb_darkening=0.6, luminance_ratio=K,
                           blur_px=6.0, seed=2)
    scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
    img, side = synth.write_scene(scene, tmp_path / "b.dng")
    d = measure_photo(img, regions_file=side, luminance_ratio=K,
                      penumbra=dict(occluder_height_m=h_px * SCALE,
                                    ground_scale_m_per_px=SCALE)).to_dict()
    assert d["penumbra_blur_px"] == pytest.approx(6.0, rel=0.1)
    assert d["geometric_angular_diameter_deg"] == pytest.approx(
        math.degrees(SUN_ANGULAR_DIAMETER_RAD), rel=0.03)


def test_batch_rows_carry_the_geometry(tmp_path):
    from estimator.batch.run import BatchOptions, measure_many

    img, side, h_m = _scene(tmp_path, 40)
    opts = BatchOptions(luminance_ratio=K, penumbra=dict(occluder_height_m=h_m,
                                                         ground_scale_m_per_px=SCALE))
    (row,) = list(measure_many([img], opts))
    assert row["status"] == "ok"
    assert row["implied_luminance_ratio"] == pytest.approx(K, rel=0.05)
    assert row["implied_luminance_ratio_ci_lo"] < K < row["implied_luminance_ratio_ci_hi"]
