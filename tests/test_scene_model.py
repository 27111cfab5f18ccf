"""Scene-model ladder: sun position, incidence, sky view factors, and the choice of rung."""

import datetime as dt
import io
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import integrate

from estimator.cli.command import main
from estimator.errors import EstimatorError, InputValueError
from estimator.io.image import LinearImage, Metadata
from estimator.pipeline import measure_photo
from estimator.sample import sample_path
from estimator.scene import sun
from estimator.scene.model import SceneInputs, resolve_scene_model
from estimator.scene.skyview import sky_view_boxes, sky_view_canyon, sky_view_from_geometry, sky_view_wall
from estimator.synth import scenes as synth

pvlib = pytest.importorskip("pvlib")


# ------------------------------------------------------------ sun position
def test_spa_report_example():
    """NREL SPA report: 2003-10-17 12:30:30 UTC-7, Golden CO -> zenith 50.11162 deg."""
    t = dt.datetime(2003, 10, 17, 12, 30, 30, tzinfo=dt.timezone(dt.timedelta(hours=-7)))
    pos = sun.sun_position(t, 39.742476, -105.1786, 1830.14, pressure_pa=82000,
                           temperature_c=11, delta_t_s=67)
    assert math.degrees(pos.zenith_rad) == pytest.approx(50.11162, abs=1e-4)
    assert math.degrees(pos.azimuth_rad) == pytest.approx(194.34024, abs=1e-4)


def test_naive_time_refused():
    with pytest.raises(InputValueError, match="no time zone"):
        sun.sun_position(dt.datetime(2003, 10, 17, 12), 40.0, -105.0)


def test_utc_offsets():
    assert sun.parse_utc_offset("+02:00").utcoffset(None) == dt.timedelta(hours=2)
    assert sun.parse_utc_offset("-0700").utcoffset(None) == dt.timedelta(hours=-7)
    assert sun.parse_utc_offset("Z") == dt.timezone.utc
    with pytest.raises(InputValueError, match="UTC offset"):
        sun.parse_utc_offset("two hours")


def test_incidence_angle():
    z, a = math.radians(40), math.radians(180)
    assert sun.incidence_angle(z, a) == pytest.approx(z)  # horizontal: the zenith angle
    # a surface tilted 40 deg toward the sun faces it head on
    assert sun.incidence_angle(z, a, math.radians(40), math.radians(180)) == pytest.approx(0, abs=1e-7)
    # tilted away: 80 deg
    assert math.degrees(sun.incidence_angle(z, a, math.radians(40), 0.0)) == pytest.approx(80)


def _gps_image():
    md = Metadata(capture_time="2003-10-17T12:30:30", gps_latitude_deg=39.742476,
                  gps_longitude_deg=-105.1786, gps_altitude_m=1830.14)
    return LinearImage.from_values(np.ones((40, 40)), metadata=md)


def test_rung_from_exif_time_and_gps():
    tz = sun.parse_utc_offset("-07:00")
    m = resolve_scene_model(_gps_image(), SceneInputs(utc_offset=tz))
    assert m.name == "incidence"
    assert math.degrees(m.incidence_rad) == pytest.approx(50.1, abs=0.1)  # standard atmosphere
    assert "photo's time" in m.reason and "GPS" in m.reason


def test_exif_without_time_zone_is_not_guessed():
    m = resolve_scene_model(_gps_image())  # auto: falls back, and says why
    assert m.name == "textbook" and "no time zone" in m.reason
    with pytest.raises(EstimatorError, match="--utc-offset"):
        resolve_scene_model(_gps_image(), SceneInputs(model="incidence"))


def test_user_angle_wins_over_exif():
    m = resolve_scene_model(_gps_image(), SceneInputs(sun_zenith_rad=math.radians(20),
                            utc_offset=sun.parse_utc_offset("-07:00")))
    assert math.degrees(m.incidence_rad) == pytest.approx(20) and "the user" in m.reason


def test_rungs_are_not_used_when_not_needed():
    assert resolve_scene_model(LinearImage.from_values(np.ones((40, 40)))).name == "textbook"
    res = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    assert res.estimate.model.name == "textbook"
    assert res.measurement.illumination.surface == "constant"


def test_forced_rungs_fail_clearly():
    with pytest.raises(EstimatorError, match="--model textbook"):
        resolve_scene_model(None, SceneInputs(model="textbook", sun_zenith_rad=0.3))
    with pytest.raises(EstimatorError, match="--model incidence needs"):
        resolve_scene_model(LinearImage.from_values(np.ones((40, 40))), SceneInputs(model="incidence"))
    with pytest.raises(EstimatorError, match="--model sky_view needs"):
        resolve_scene_model(None, SceneInputs(model="sky_view"))
    with pytest.raises(EstimatorError, match="azimuth"):
        resolve_scene_model(None, SceneInputs(sun_zenith_rad=0.3, surface_tilt_rad=0.2))


def test_measure_with_tilt_and_azimuth():
    m = resolve_scene_model(None, SceneInputs(sun_zenith_rad=math.radians(40),
                            sun_azimuth_rad=math.radians(180), surface_tilt_rad=math.radians(10),
                            surface_azimuth_rad=math.radians(180)))
    assert math.degrees(m.incidence_rad) == pytest.approx(30) and "tilted" in m.reason


# --------------------------------------------------------- sky view factors
def _wall_by_hemisphere(H, d):
    """V = 1 - (1/pi) * integral over azimuth of the blocked projected solid angle.

    Toward a wall at distance d (azimuth phi from its normal) the ray is blocked
    below the wall top when tan(theta) > d / (H cos(phi)); those directions carry
    the projected solid angle integral_{theta_c}^{pi/2} cos sin = cos^2(theta_c)/2.
    """
    def blocked(phi):
        tc = math.atan2(d, H * math.cos(phi))
        return math.cos(tc) ** 2 / 2
    val, _ = integrate.quad(blocked, -math.pi / 2, math.pi / 2, epsabs=0, epsrel=1e-11)
    return 1 - val / math.pi


@pytest.mark.parametrize("H,d", [(1.0, 0.0), (1.0, 0.5), (2.0, 1.0), (1.0, 10.0), (5.0, 0.1)])
def test_wall_against_hemisphere_integration(H, d):
    assert_allclose(sky_view_wall(H, d), _wall_by_hemisphere(H, d), rtol=1e-8)


def test_wall_limits_and_canyon():
    assert sky_view_wall(3.0, 0.0) == pytest.approx(0.5)
    assert sky_view_wall(0.0, 2.0) == 1.0
    assert sky_view_wall(1.0, 1e6) == pytest.approx(1.0, abs=1e-9)
    # symmetric canyon, aspect H/W = 1: V = cos(atan(2)) = 0.447 (Oke 1981)
    assert sky_view_canyon(1, 0.5, 1, 0.5) == pytest.approx(math.cos(math.atan(2.0)))
    with pytest.raises(InputValueError):
        sky_view_wall(-1, 1)


def test_box_quadrature_matches_a_long_wall():
    # a box 2 m high, 1 m away, 2 km long and 1 m thick: an infinite wall to 1e-3
    v = sky_view_boxes([(1.0, 2.0, -1000.0, 1000.0, 2.0)], n_theta=512, n_phi=1024)
    assert v == pytest.approx(sky_view_wall(2.0, 1.0), abs=2e-3)
    assert sky_view_boxes([]) == 1.0
    # a small box far away hardly matters
    assert sky_view_boxes([(50, 51, 0, 1, 1)]) > 0.999


def test_geometry_entries():
    assert sky_view_from_geometry({"wall": {"height": 2, "distance": 1}})[0] == \
        pytest.approx(sky_view_wall(2, 1))
    assert sky_view_from_geometry({"sky_view": 0.7})[0] == 0.7
    with pytest.raises(InputValueError, match="unknown geometry"):
        sky_view_from_geometry({"dome": {}})
    with pytest.raises(InputValueError, match="malformed"):
        sky_view_from_geometry({"wall": {"height": 2}})


def test_regions_file_geometry_selects_sky_view_rung(tmp_path):
    from dataclasses import replace

    from estimator.synth import scenes as synth

    vs = sky_view_wall(1.0, 1.0)  # the shadow patch is 1 m from a 1 m wall
    spec = replace(synth.SceneSpec(width=320, height=240), sky_view_shadow=vs,
                   solid_angle_sr=6.8e-5)
    scene = synth.render_scene(spec)
    p, side = synth.write_scene(scene, tmp_path / "w.dng")
    doc = json.loads(open(side).read())
    doc["geometry"] = {"shadow": {"wall": {"height": 1.0, "distance": 1.0}}}
    open(side, "w").write(json.dumps(doc))
    res = measure_photo(p, regions_file=side)
    assert res.estimate.model.name == "sky_view" and "geometry" in res.estimate.model.reason
    assert res.estimate.solid_angle_sr == pytest.approx(6.8e-5, rel=0.01)
    # without the geometry the textbook rung is far off: the rung matters
    plain = measure_photo(p, regions_file=side, scene=SceneInputs(model="textbook"))
    assert abs(plain.estimate.solid_angle_sr / 6.8e-5 - 1) > 0.15  # +20%: V_shadow = 0.85


def test_cli_model_option():
    out = io.StringIO()
    assert main(["measure", sample_path("realsun.dng"), "--regions", sample_path("realsun.json"),
                 "--sun-elevation", "67.5", "-K", "400000", "--json"], out=out) == 0
    d = json.loads(out.getvalue())
    # realsun is spectral: the camera's 3x3 luminance reads ~1.3% high (docs/daylight.md)
    assert d["model"] == "incidence" and d["solid_angle_sr"] == pytest.approx(6.8e-5, rel=0.03)
    assert main(["measure", sample_path("realsun.dng"), "--regions", sample_path("realsun.json"),
                 "--model", "textbook", "--sun-zenith", "3"], out=io.StringIO()) == 2


def test_gps_time_and_offset_written_into_a_dng_give_spas_zenith(tmp_path):
    """EXIF written by exiv2 into a synthetic DNG: the sun rung needs no --utc-offset."""
    pytest.importorskip("exiv2")
    pytest.importorskip("pvlib")
    import datetime as dt

    from estimator.io.exif import write_metadata

    scene = synth.render_scene(synth.SceneSpec(width=256, height=192))
    img, side = synth.write_scene(scene, tmp_path / "gps.dng")
    # Golden, Colorado (SPA paper's example place), a summer afternoon, 7 h behind UTC
    write_metadata(img, dict(capture_time="2026-06-21T15:30:00", utc_offset="-07:00",
                             gps_latitude_deg=39.742476, gps_longitude_deg=-105.1786,
                             gps_altitude_m=1830.14))
    res = measure_photo(img, regions_file=side)
    when = dt.datetime(2026, 6, 21, 15, 30, tzinfo=dt.timezone(dt.timedelta(hours=-7)))
    want = sun.sun_position(when, 39.742476, -105.1786, 1830.14).zenith_rad
    assert res.estimate.model.name == "incidence"
    assert res.estimate.model.incidence_rad == pytest.approx(want, abs=1e-9)
    assert "-07:00" in res.estimate.model.reason  # the file's own offset, and it says so
