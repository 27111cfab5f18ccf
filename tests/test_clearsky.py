"""The clear-sky band (SPCTRL2 through the CIE photopic curve): K, r and the sun's share at a sun
height; K's product with the sun's size is the sky model's, whatever Omega is given."""

import math

import pytest

pytest.importorskip("pvlib")
pytest.importorskip("colour")

from estimator.colour.clearsky import clear_sky_band  # noqa: E402
from estimator.scene.sun import MEAN_SUN  # noqa: E402


@pytest.fixture(scope="module")
def zenith_30():
    return clear_sky_band(math.radians(30), MEAN_SUN.solid_angle_sr)


def test_band_relations(zenith_30):
    b = zenith_30
    # K = (Omega K) / Omega, share = 1 - 1/r, r = 1 + (Omega K) cos Z / pi (open sky)
    assert b.luminance_ratio == pytest.approx(tuple(v / MEAN_SUN.solid_angle_sr for v in b.product_sr))
    assert b.sun_share == pytest.approx(tuple(1 - 1 / r for r in b.ratio))
    assert b.ratio == pytest.approx(tuple(1 + v * math.cos(math.radians(30)) / math.pi
                                          for v in b.product_sr))
    # clear skies: K from about 1e5 to a few 1e5, the textbook's 300,000 among them
    assert 5e4 < b.luminance_ratio[0] < 3e5 < b.luminance_ratio[1] < 1e6
    assert b.holds_ratio(5.0) and not b.holds_ratio(1.2)


def test_k_holds_the_sun_size_it_was_given(zenith_30):
    half = clear_sky_band(math.radians(30), MEAN_SUN.solid_angle_sr / 2)
    assert half.product_sr == pytest.approx(zenith_30.product_sr)  # the model's, not the sun's
    assert half.luminance_ratio == pytest.approx(tuple(2 * k for k in zenith_30.luminance_ratio))


def test_lower_sun_darker_shadow_contrast():
    high = clear_sky_band(0.0, MEAN_SUN.solid_angle_sr, turbidities=(0.1,), water_cm=(1.42,))
    low = clear_sky_band(math.radians(60), MEAN_SUN.solid_angle_sr, turbidities=(0.1,),
                         water_cm=(1.42,))
    assert low.ratio[1] < high.ratio[0]  # a low sun lights the ground less against the sky
    with pytest.raises(ValueError, match="zenith"):
        clear_sky_band(math.radians(89), MEAN_SUN.solid_angle_sr)


def test_kw_panel_draws_the_band(zenith_30):
    pytest.importorskip("matplotlib")
    from estimator.report import pyplot
    from estimator.report_kw import kw_panel
    from estimator.scene.model import solve

    fig, ax = pyplot().subplots()
    p = kw_panel(ax, solve(5.0), clear_sky=zenith_30)
    (band,) = [a for a in ax.get_children() if a.get_gid() == "kw-clear-sky"]
    assert p["clear_sky"]["inside"] is True
    y = [band.get_y(), band.get_y() + band.get_height()] if hasattr(band, "get_height") else None
    if y is not None:
        assert y == pytest.approx(list(zenith_30.luminance_ratio))
