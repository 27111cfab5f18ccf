"""The luminance band's systematic as wide as the evidence: the channels' spread of excess ratio.

Truth: q_c = (r_c - b) / (r - b) by hand; a grey world (every channel one ratio) leaves the
interval at the statistical one; the calibration constant against the spectral simulation.
"""

import json
import io
import math

import pytest

from estimator.cli.command import main
from estimator.colour.bands import (
    LUMINANCE_SYSTEMATIC,
    SPREAD_SYSTEMATIC,
    SYSTEMATIC_FLOOR,
    Band,
    channel_spread,
    evidence_systematic,
)
from estimator.sample import sample_path

LUM = Band("luminance", (0.3, 0.6, 0.1), "test")


def test_spread_by_hand():
    dq, se = channel_spread([("R", 9.0, 0.0), ("G", 7.0, 0.0), ("B", 5.0, 0.0)], 7.0)
    assert dq == pytest.approx((8 - 4) / 6) and se == 0.0
    # with view factors the excess is over the no-sun ratio b
    dq, _ = channel_spread([("R", 9.0, 0.0), ("B", 5.0, 0.0)], 7.0, no_sun=1.5)
    assert dq == pytest.approx((7.5 - 3.5) / 5.5)
    # the two greens are one colour: their log ratios averaged
    dq, _ = channel_spread([("R", 8.0, 0.0), ("G", 4.0, 0.0), ("G2", 9.0, 0.0)], 7.0)
    assert dq == pytest.approx((7 - 5) / 6)
    # the standard error from the two extreme channels' log variances
    _, se = channel_spread([("R", 9.0, 1e-4), ("B", 5.0, 4e-4)], 7.0)
    assert se == pytest.approx(math.hypot(0.01 * 9 / 6, 0.02 * 5 / 6))
    # no two colours, or no sun signal: no evidence
    assert channel_spread([("G", 5.0, 0.0), ("G2", 5.1, 0.0)], 5.0) is None
    assert channel_spread([("R", 5.0, 0.0), ("B", 5.0, 0.0)], 1.0) is None


def test_evidence_systematic():
    assert evidence_systematic(Band("green", (1.0,), "t"), [("R", 9.0, 0.0), ("B", 5.0, 0.0)], 7) == 0
    assert evidence_systematic(LUM, [("Y", 7.0, 0.0)], 7.0) == LUMINANCE_SYSTEMATIC
    daylight = [("R", 8.25, 0.0), ("G", 6.40, 0.0), ("B", 4.96, 0.0)]  # docs/physics.md's day
    sys = evidence_systematic(LUM, daylight, 7.30)
    assert sys == pytest.approx(SPREAD_SYSTEMATIC * (7.25 - 3.96) / 6.30)
    assert 0.018 < sys < 0.032  # the simulated size on real daylight
    # a grey world: the spread at its resolution only
    grey = [("R", 5.0, 1e-6), ("G", 5.0, 1e-6), ("B", 5.0, 1e-6)]
    assert evidence_systematic(LUM, grey, 5.0) == pytest.approx(
        SPREAD_SYSTEMATIC * SYSTEMATIC_FLOOR * math.hypot(1e-3 * 5 / 4, 1e-3 * 5 / 4))


def test_constant_covers_the_simulation():
    pytest.importorskip("colour")
    pytest.importorskip("pvlib")
    from estimator.bench.bands import spread_calibration

    rows = spread_calibration(zeniths_deg=(0, 70), turbidities=(0.05, 0.5), ozone=(0.31,),
                              water=(1.42,))
    worst = max(r["max_error_per_spread"] for r in rows)
    assert worst <= SPREAD_SYSTEMATIC < 1.1 * worst
    assert all(0.35 < r["dq_min"] and r["dq_max"] < 0.75 for r in rows)


def _measure(name):
    out = io.StringIO()
    assert main(["measure", sample_path(f"{name}.dng"), "--regions", sample_path(f"{name}.json"),
                 "--json"], out=out) == 0
    return json.loads(out.getvalue())


def test_grey_world_interval_is_the_statistical_one():
    d = _measure("textbook")  # a grey world: every channel 5.000
    width = math.log(d["ratio_ci"][1] / d["ratio_ci"][0])
    stat = math.log(d["ratio_ci_statistical"][1] / d["ratio_ci_statistical"][0])
    assert width / stat < 1.5 and d["band_systematic"] < 1e-3


def test_spectral_sample_keeps_the_daylight_systematic():
    d = _measure("realsun")  # SPCTRL2 daylight through a Nikon D5100
    assert 0.018 < d["band_systematic"] < 0.032
    t = d["truth"]["ratio"]
    assert d["ratio_ci"][0] <= t <= d["ratio_ci"][1]
    assert not d["ratio_ci_statistical"][0] <= t <= d["ratio_ci_statistical"][1]
