"""The real sun on the day (Earth-Sun distance), the shadow's depth, and the K the real sun implies."""

import datetime as dt
import io
import json
import math

import pytest

from estimator import radiometry as rad
from estimator.cli.command import main
from estimator.constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from estimator.io.image import Metadata
from estimator.sample import sample_path
from estimator.scene.model import choose_scene_model, solve
from estimator.scene.sun import (
    DISTANCE_FORMULA_ERROR_AU,
    MEAN_SUN,
    earth_sun_distance_au,
    real_sun,
    real_sun_from_metadata,
)

UTC = dt.timezone.utc


def run(*argv):
    out = io.StringIO()
    code = main(list(argv), out=out)
    return code, out.getvalue()


def test_distance_formula_against_pvlib_spa():
    pd = pytest.importorskip("pandas")
    solarposition = pytest.importorskip("pvlib.solarposition")
    times = pd.date_range("1950-01-01", "2100-01-01", freq="11D", tz="UTC")
    spa = solarposition.nrel_earthsun_distance(times).to_numpy()
    ours = [earth_sun_distance_au(t.to_pydatetime()) for t in times]
    worst = max(abs(a - b) for a, b in zip(ours, spa))
    assert worst < DISTANCE_FORMULA_ERROR_AU
    assert worst > 1e-6  # a different formula, not a copy of SPA's


def test_perihelion_and_aphelion():
    # 2026: perihelion Jan 3 (0.98330 au), aphelion Jul 6 (1.01664 au), USNO
    assert earth_sun_distance_au(dt.datetime(2026, 1, 3, 17)) == pytest.approx(0.98330, abs=2e-4)
    assert earth_sun_distance_au(dt.datetime(2026, 7, 6, 17)) == pytest.approx(1.01664, abs=2e-4)


def test_january_and_july_move_the_sun_by_the_expected_amount():
    jan, jul = real_sun(dt.date(2026, 1, 3)), real_sun(dt.date(2026, 7, 4))
    # the solid angle goes as 1/d^2: +3.4 % and -3.3 % about the mean, 6.9 % between them
    assert jan.solid_angle_sr / SUN_SOLID_ANGLE_SR - 1 == pytest.approx(0.0343, abs=0.001)
    assert jul.solid_angle_sr / SUN_SOLID_ANGLE_SR - 1 == pytest.approx(-0.0326, abs=0.001)
    assert jan.solid_angle_sr / jul.solid_angle_sr == pytest.approx(1.0691, abs=0.001)
    # the diameter (0.542 and 0.524 deg) by 3.4 %
    assert math.degrees(jan.angular_diameter_rad) == pytest.approx(0.5420, abs=2e-4)
    assert math.degrees(jul.angular_diameter_rad) == pytest.approx(0.5241, abs=2e-4)
    for s in (jan, jul):
        lo, hi = s.solid_angle_ci_sr
        assert lo < s.solid_angle_sr < hi and hi / lo - 1 < 2e-3


def test_mean_sun_is_the_constant_with_the_year_as_its_interval():
    assert MEAN_SUN.solid_angle_sr == SUN_SOLID_ANGLE_SR
    assert MEAN_SUN.angular_diameter_rad == SUN_ANGULAR_DIAMETER_RAD
    lo, hi = (math.degrees(v) for v in MEAN_SUN.angular_diameter_ci_rad)
    assert lo == pytest.approx(0.524, abs=1e-3) and hi == pytest.approx(0.542, abs=1e-3)
    assert real_sun(None) is MEAN_SUN


def test_time_zone_is_used_and_an_unknown_one_widens_the_interval():
    # 00:30 at +02:00 on Jan 1 is Dec 31 in UTC: the same distance as that UTC time
    t = dt.datetime(2026, 1, 1, 0, 30, tzinfo=dt.timezone(dt.timedelta(hours=2)))
    assert earth_sun_distance_au(t) == earth_sun_distance_au(dt.datetime(2025, 12, 31, 22, 30))
    known = real_sun(t)
    unknown = real_sun(t.replace(tzinfo=None), time_zone_known=False)
    width = lambda s: s.distance_range_au[1] - s.distance_range_au[0]  # noqa: E731
    assert width(unknown) > width(known) == pytest.approx(2 * DISTANCE_FORMULA_ERROR_AU)


def test_real_sun_from_metadata():
    assert real_sun_from_metadata(Metadata()) is MEAN_SUN
    assert real_sun_from_metadata(Metadata(capture_time="not a time")) is MEAN_SUN
    s = real_sun_from_metadata(Metadata(capture_time="2026-07-04T12:00:00"))
    assert s.day == "2026-07-04" and s.solid_angle_sr < SUN_SOLID_ANGLE_SR
    with_offset = real_sun_from_metadata(Metadata(capture_time="2026-07-04T12:00:00"), UTC)
    assert (with_offset.distance_range_au[1] - with_offset.distance_range_au[0]
            < s.distance_range_au[1] - s.distance_range_au[0])


def test_shadow_depth_and_sun_share_seed_values():
    assert rad.shadow_depth_stops(5) == pytest.approx(2.3219, abs=1e-4)
    assert rad.shadow_depth_stops(2) == 1.0
    assert rad.sun_share_of_lit(5) == pytest.approx(0.8)
    # with view factors: the shadow sees V_s of the sky, the lit patch V_l: 1 - V_l / (r V_s)
    assert rad.sun_share_of_lit(5, 0.9, 0.6) == pytest.approx(1 - 0.9 / 3.0)
    assert rad.sun_share_of_lit(1.0) == 0.0


def test_k_for_the_real_sun_and_its_interval():
    est = solve(5.0, ratio_ci=(4.9, 5.1))
    assert est.real_sun_luminance_ratio == pytest.approx(4 * math.pi / SUN_SOLID_ANGLE_SR)
    assert est.real_sun_luminance_ratio == pytest.approx(184_954, rel=1e-4)
    lo, hi = est.real_sun_luminance_ratio_ci
    s_lo, s_hi = MEAN_SUN.solid_angle_ci_sr
    assert lo == pytest.approx(math.pi * 3.9 / s_hi) and hi == pytest.approx(math.pi * 4.1 / s_lo)
    # a ratio interval reaching the no-sun ratio allows K = 0
    est = solve(1.2, ratio_ci=(0.9, 1.5))
    assert est.real_sun_luminance_ratio_ci[0] == 0.0
    # incidence and view factors enter as in the solver
    m = choose_scene_model(math.radians(60), 0.9, 0.8)
    est = solve(5.0, model=m)
    assert est.real_sun_luminance_ratio == pytest.approx(
        math.pi * (5 * 0.8 - 0.9) / (SUN_SOLID_ANGLE_SR * 0.5))


def test_relative_to_sun_uses_the_day():
    jul = real_sun(dt.date(2026, 7, 4))
    mean_est, jul_est = solve(7.0), solve(7.0, real_sun=jul)
    assert jul_est.relative_to_sun / mean_est.relative_to_sun == pytest.approx(
        SUN_SOLID_ANGLE_SR / jul.solid_angle_sr)
    d = jul_est.to_dict()
    assert d["real_sun_day"] == "2026-07-04"
    assert d["real_sun_solid_angle_sr"] == jul.solid_angle_sr
    assert d["mean_sun_luminance_ratio"] == pytest.approx(mean_est.real_sun_luminance_ratio)


def test_cli_solve_date():
    code, out = run("solve", "--ratio", "5", "--date", "2026-01-03", "--json")
    d = json.loads(out)
    assert code == 0 and d["real_sun_day"] == "2026-01-03"
    assert d["real_sun_angular_diameter_deg"] == pytest.approx(0.5420, abs=2e-4)
    code, out = run("solve", "--ratio", "5")
    assert "2.32 stops" in out and "80.0%" in out and "185,000" in out and "mean" in out


def test_measure_textbook_sample_shadow_depth():
    code, out = run("measure", sample_path("textbook.dng"), "--regions",
                    sample_path("textbook.json"), "--json")
    d = json.loads(out)
    assert code == 0
    assert d["shadow_depth_stops"] == pytest.approx(2.32, abs=0.005)
    assert d["sun_share_of_lit"] == pytest.approx(0.800, abs=5e-4)
    assert d["mean_sun_luminance_ratio"] == pytest.approx(185_000, rel=0.002)
    # the sample's capture date (2026-06-21, near aphelion) is the day's sun
    assert d["real_sun_day"] == "2026-06-21"
    assert d["real_sun_luminance_ratio"] == pytest.approx(
        d["mean_sun_luminance_ratio"] * SUN_SOLID_ANGLE_SR / d["real_sun_solid_angle_sr"])
    lo, hi = d["real_sun_luminance_ratio_ci"]
    assert lo < d["real_sun_luminance_ratio"] < hi
