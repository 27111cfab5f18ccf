"""The K-Omega picture: the photo's band Omega K = pi (r F_s - F_l) / cos i, and the points on it."""

import datetime as dt
import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from estimator import radiometry as rad  # noqa: E402
from estimator.report import kw_figure  # noqa: E402
from estimator.report_kw import kw_panel, kw_points  # noqa: E402
from estimator.scene.model import choose_scene_model, solve  # noqa: E402
from estimator.scene.sun import MEAN_SUN, real_sun  # noqa: E402


def _artist(ax, gid):
    """The axes' artists with this id (errorbar's marker line carries the errorbar's gid)."""
    return [a for a in ax.get_children() if a.get_gid() == gid]


def _point(ax, gid):
    (pt,) = _artist(ax, gid)
    return pt.get_xdata()[0], pt.get_ydata()[0]


def _panel(result):
    from estimator.report import pyplot

    fig, ax = pyplot().subplots()
    return fig, ax, kw_panel(ax, result)


def test_points_textbook():
    est = solve(5.0, ratio_ci=(4.8, 5.2))
    p = kw_points(est)
    assert p["product"] == pytest.approx(4 * math.pi)
    assert p["product_ci"] == pytest.approx((math.pi * 3.8, math.pi * 4.2))
    assert p["used"]["omega"] == pytest.approx(4 * math.pi / 3e5)
    assert p["real_sun"]["K"] == pytest.approx(4 * math.pi / MEAN_SUN.solid_angle_sr)
    assert p["real_sun"]["omega_ci"] == MEAN_SUN.solid_angle_ci_sr
    assert p["penumbra"] is None


def test_product_follows_the_scene_model():
    m = choose_scene_model(math.radians(40), 0.9, 0.7)
    p = kw_points(solve(6.0, model=m))
    assert p["product"] == pytest.approx(math.pi * (6 * 0.7 - 0.9) / math.cos(math.radians(40)))
    # a ratio interval reaching the no-sun ratio: the band reaches Omega K = 0
    p = kw_points(solve(1.4, ratio_ci=(1.2, 1.6), model=m))
    assert p["product_ci"][0] == 0.0


def test_panel_draws_the_band_the_sun_and_the_intersections():
    est = solve(5.0, ratio_ci=(4.8, 5.2), real_sun=real_sun(dt.date(2026, 1, 3)))
    fig, ax, p = _panel(est)
    (line,) = _artist(ax, "kw-photo-line")
    x, y = line.get_data()
    assert np.allclose(np.asarray(x) * np.asarray(y), 4 * math.pi)
    (sun,) = _artist(ax, "kw-sun-line")
    assert sun.get_xdata()[0] == pytest.approx(real_sun(dt.date(2026, 1, 3)).solid_angle_sr)
    pts = {i: _point(ax, f"kw-point-{i}") for i in range(2)}
    # both points lie on the photo's line: K used -> Omega, real sun -> K
    assert pts[0] == pytest.approx((est.solid_angle_sr, 3e5))
    assert pts[1] == pytest.approx((p["real_sun"]["omega"], p["real_sun"]["K"]))
    assert pts[1][0] * pts[1][1] == pytest.approx(4 * math.pi)
    assert not _artist(ax, "kw-penumbra-line")
    # the photo's band is as wide as the ratio's interval: at the sun's Omega, pi (r - 1) / Omega
    (band,) = _artist(ax, "kw-photo-band")
    verts = band.get_paths()[0].vertices
    xs = verts[:, 0]
    near = np.argmin(np.abs(np.log(xs / pts[1][0])))
    ks = verts[np.isclose(xs, xs[near]), 1]
    assert ks.max() * xs[near] == pytest.approx(math.pi * 4.2, rel=1e-6)
    assert ks.min() * xs[near] == pytest.approx(math.pi * 3.8, rel=1e-6)
    # readable: labelled axes, a title, a legend that does not cover the axes
    assert "solid angle" in ax.get_xlabel() and "brighter" in ax.get_ylabel() and ax.get_title()
    fig.canvas.draw()
    leg, box = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert leg.y1 <= box.y0


def test_penumbra_band_and_its_k():
    est = solve(7.0, ratio_ci=(6.8, 7.2))
    om_geo, ci = 6.5e-5, (6.2e-5, 6.8e-5)
    k_geo = rad.luminance_ratio_from(7.0, om_geo)
    geo = SimpleNamespace(solid_angle_sr=om_geo, solid_angle_ci_sr=ci, implied_luminance_ratio=k_geo,
                          implied_luminance_ratio_ci=(k_geo * 0.9, k_geo * 1.1))
    result = SimpleNamespace(estimate=est, geometry=geo, image=SimpleNamespace(path="/x/photo.dng"))
    fig, ax, p = _panel(result)
    assert p["penumbra"]["omega"] == om_geo
    (pen,) = _artist(ax, "kw-penumbra-line")
    assert pen.get_xdata()[0] == om_geo
    x, y = _point(ax, "kw-point-2")
    assert (x, y) == pytest.approx((om_geo, k_geo)) and x * y == pytest.approx(p["product"])
    assert ax.get_title().startswith("photo.dng")
    # an unresolved penumbra (no Omega) draws nothing for it
    result.geometry = SimpleNamespace(solid_angle_sr=None)
    fig, ax, p = _panel(result)
    assert p["penumbra"] is None and not _artist(ax, "kw-penumbra-line")


def test_mean_sun_band_spans_the_year_and_figure_has_one_panel_each():
    fig, ax, p = _panel(solve(5.0))
    (band,) = _artist(ax, "kw-sun-band")
    if hasattr(band, "get_width"):  # matplotlib >= 3.9: a Rectangle
        xs = np.array([band.get_x(), band.get_x() + band.get_width()])
    else:
        xs = np.asarray(band.get_xy())[:, 0]
    assert (xs.min(), xs.max()) == pytest.approx(MEAN_SUN.solid_angle_ci_sr)
    fig = kw_figure([solve(5.0), solve(8.0)])
    assert len([a for a in fig.axes if a.get_title()]) == 2


def test_measurement_figure_holds_the_picture():
    from estimator.pipeline import measure_photo
    from estimator.report import measurement_figure
    from estimator.sample import sample_path

    res = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    fig = measurement_figure(res)
    titles = [a.get_title() for a in fig.axes]
    assert any("pairs" in t for t in titles)
