"""The penumbra estimate: geometry, the limb-darkened profile, measurement, fit and flags.

Truth comes from independent derivations (3-D limb rays, 2-D quadrature over the disk,
numerical convolution) and from `render_edge`, which box-integrates the exact model.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from estimator.constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from estimator.errors import InputValueError
from estimator.penumbra import profile as P
from estimator.synth.scenes import disk_visible_fraction

ALPHA = math.radians(0.2666)            # the real sun's angular radius (0.533 deg across)
THETA = math.radians(30.0)
LEVELS = (0.2, 1.0)                      # shadow and lit (a lit/shadow ratio of 5)


def H_for(width_px, theta=THETA):
    """Edge height [px] that casts a penumbra `width_px` wide."""
    return width_px / P.penumbra_width(1.0, theta, ALPHA)


def render(width_px, blur_px, *, theta=THETA, angle=0.07, rows=160, noise=0.01, seed=0,
           **kw):
    half = int(max(40, 1.2 * width_px + 5 * blur_px + 20))
    img = P.render_edge((rows, 2 * half + 20), alpha=ALPHA, H_px=H_for(width_px, theta),
                        theta=theta, blur_px=blur_px, edge_angle=angle, levels=LEVELS,
                        noise_sd=noise, seed=seed, **kw)
    return img, half


def measure_and_fit(img, half, width_px, theta=THETA, **kw):
    edge = P.find_edge(img)
    prof = P.measure_profile(img, None, edge.point, edge.angle_rad, bin_px=1.0,
                             half_length=half)
    return edge, P.fit_penumbra(prof, H=H_for(width_px, theta) * 1e-3, theta=theta,
                                ground_scale=1e-3, **kw)


def names(flags):
    return {f.name for f in flags}


# ------------------------------------------------------------------ geometry
def _limb_ray_extent(H, zenith, rel_azimuth, alpha, n=3600):
    """Across-edge ground extent of the limb rays grazing the edge line (3-D, by vectors).

    Edge along y at height H above x = 0; the sun leans towards -x (the shadow side) by
    `zenith`, rotated by `rel_azimuth` about the vertical. Every limb ray through a point
    of the edge reaches the ground at x = H s_x / s_z (s: unit vector to the limb point).
    """
    sun = np.array([-math.sin(zenith) * math.cos(rel_azimuth),
                    math.sin(zenith) * math.sin(rel_azimuth), math.cos(zenith)])
    e1 = np.cross(sun, [0.0, 0.0, 1.0]) if abs(sun[2]) < 1 else np.array([1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(sun, e1)
    phi = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)[:, None]
    limb = math.cos(alpha) * sun + math.sin(alpha) * (np.cos(phi) * e1 + np.sin(phi) * e2)
    x = -H * limb[:, 0] / limb[:, 2]             # ray from the ground point to the edge
    return x.max() - x.min()


def test_worked_example_width_from_projected_limb_rays():
    w = _limb_ray_extent(1.0, 0.0, 0.0, ALPHA)
    assert w == pytest.approx(9.3e-3, abs=0.05e-3)              # 9.3 mm
    assert P.penumbra_width(1.0, 0.0, ALPHA) == pytest.approx(w, rel=1e-5)


@pytest.mark.parametrize("zenith_deg, azimuth_deg", [(30, 0), (60, 0), (45, 40), (70, -65)])
def test_width_and_projection_against_limb_rays(zenith_deg, azimuth_deg):
    z, phi = math.radians(zenith_deg), math.radians(azimuth_deg)
    theta, cos_lat = P.sun_in_edge_plane(z, phi)
    alpha_p = math.asin(math.sin(ALPHA) / cos_lat)
    assert P.penumbra_width(2.5, theta, alpha_p) == pytest.approx(
        _limb_ray_extent(2.5, z, phi, ALPHA), rel=1e-5)
    assert math.asin(cos_lat * math.sin(alpha_p)) == pytest.approx(ALPHA, rel=1e-12)


@pytest.mark.parametrize("zenith_deg, azimuth_deg", [(0, 0), (50, 0), (55, 35)])
def test_profile_against_3d_disk_behind_an_overhang(zenith_deg, azimuth_deg):
    """Visible flux of a limb-darkened disk sampled in 3-D under an opaque half-plane
    (z = H, x < 0): the sun leans over it towards -x."""
    z, phi, u, H = math.radians(zenith_deg), math.radians(azimuth_deg), 0.6, 1.0
    theta, cos_lat = P.sun_in_edge_plane(z, phi)
    alpha_p = math.asin(math.sin(ALPHA) / cos_lat)
    sun = np.array([-math.sin(z) * math.cos(phi), math.sin(z) * math.sin(phi), math.cos(z)])
    e1 = np.cross(sun, [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(sun, e1)
    g = (np.arange(400) + 0.5) / 200.0 - 1.0               # disk points, radii -1..1
    a, b = np.meshgrid(g, g)
    inside = a * a + b * b < 1.0
    a, b = a[inside], b[inside]
    weight = 1.0 - u * (1.0 - np.sqrt(1.0 - a * a - b * b))
    dirs = (sun[:, None] + math.tan(ALPHA) * (a * e1[:, None] + b * e2[:, None]))
    centre = H * math.tan(theta)                            # penumbra centre, edge at 0
    for s in (-0.8, -0.3, 0.0, 0.4, 0.9):
        x = centre + H * (math.tan(theta + s * alpha_p) - math.tan(theta))
        seen = x + H * dirs[0] / dirs[2] > 0                # crosses z = H beyond the edge
        truth = np.sum(weight * seen) / np.sum(weight)
        model = P.disk_visible_fraction_ld(P.disk_offset(x - centre, alpha=alpha_p, H=H,
                                                         theta=theta), u)
        assert model == pytest.approx(truth, abs=2e-3)


# ------------------------------------------------------------------ profile
@pytest.mark.parametrize("u", [0.0, 0.6, 1.0])
def test_limb_darkened_fraction_against_2d_quadrature(u):
    total = integrate.dblquad(lambda z, y: 1 - u * (1 - math.sqrt(max(1 - y * y - z * z, 0))),
                              -1, 1, lambda y: -math.sqrt(1 - y * y),
                              lambda y: math.sqrt(1 - y * y), epsabs=1e-12)[0]
    for s in (-1.0, -0.7, -0.2, 0.0, 0.35, 0.9, 1.0):
        part = integrate.dblquad(
            lambda z, y: 1 - u * (1 - math.sqrt(max(1 - y * y - z * z, 0))), -s, 1,
            lambda y: -math.sqrt(1 - y * y), lambda y: math.sqrt(1 - y * y), epsabs=1e-12)[0]
        assert P.disk_visible_fraction_ld(s, u) == pytest.approx(part / total, abs=1e-6)
    assert total == pytest.approx(math.pi * (1 - u / 3), rel=1e-9)


def test_uniform_disk_is_the_circular_segment_and_limits_hold():
    s = np.linspace(-1.5, 1.5, 301)
    np.testing.assert_allclose(P.disk_visible_fraction_ld(s, 0.0), disk_visible_fraction(s),
                               atol=1e-14)
    f = P.disk_visible_fraction_ld(s, 0.6)
    assert np.all(np.diff(f) >= 0) and f[0] == 0 and f[-1] == pytest.approx(1.0)
    np.testing.assert_allclose(f + f[::-1], 1.0, atol=1e-14)       # odd about the centre
    with pytest.raises(InputValueError):
        P.disk_visible_fraction_ld(0.0, 1.2)


@pytest.mark.parametrize("width, blur", [(10, 0.01), (10, 1.0), (40, 4.0), (3, 6.0)])
def test_blurred_profile_against_numerical_convolution(width, blur):
    H = H_for(width)
    lo, hi = H * (math.tan(THETA - ALPHA) - math.tan(THETA)), H * (
        math.tan(THETA + ALPHA) - math.tan(THETA))

    def sharp(x):
        return float(P.disk_visible_fraction_ld(P.disk_offset(x, alpha=ALPHA, H=H,
                                                               theta=THETA)))
    for x in np.linspace(lo - 2 * blur, hi + 2 * blur, 9):
        kernel = lambda t: math.exp(-0.5 * ((x - t) / blur) ** 2) / (blur * math.sqrt(2 * math.pi))
        a, b = max(x - 12 * blur, lo), min(x + 12 * blur, hi)
        inner = integrate.quad(lambda t: sharp(t) * kernel(t), a, b, epsabs=1e-12,
                               limit=200)[0] if b > a else 0.0
        ref = inner + 0.5 * math.erfc((hi - x) / (blur * math.sqrt(2)))
        got = P.edge_profile(x, x0=0.0, alpha=ALPHA, H_px=H, theta=THETA, blur_px=blur)
        assert got == pytest.approx(ref, abs=1e-6)


def test_render_edge_box_integrates_the_model():
    H = H_for(8.0)
    img = P.render_edge((3, 24), alpha=ALPHA, H_px=H, theta=THETA, blur_px=0.5,
                        edge_point=(12.0, 1.5), supersample=16, levels=(0.0, 1.0))
    for col in range(24):
        box = integrate.quad(lambda x: float(P.edge_profile(
            x, x0=12.0, alpha=ALPHA, H_px=H, theta=THETA, blur_px=0.5)), col, col + 1)[0]
        assert img[1, col] == pytest.approx(box, abs=3e-4)


# -------------------------------------------------------------- measurement
def test_measure_profile_standard_errors_and_windows():
    img, half = render(10, 1.0, noise=0.02, rows=400, seed=3)
    prof = P.measure_profile(img, None, (img.shape[1] / 2, 200.0), 0.07, half_length=half)
    flat = np.abs(prof.centres_px) > 20
    expected = 0.02 / np.sqrt(prof.counts[flat])
    assert np.median(prof.se[flat] / expected) == pytest.approx(1.0, abs=0.1)
    assert prof.smear_var_px2 == pytest.approx(1 / 12 + 1 / 12, rel=0.1)
    win = P.measure_profile(img, (100, 300, 0, img.shape[1]), (img.shape[1] / 2, 200.0), 0.07)
    mask = np.zeros(img.shape, bool)
    mask[100:300] = True
    masked = P.measure_profile(img, mask, (img.shape[1] / 2, 200.0), 0.07)
    np.testing.assert_allclose(win.means, masked.means)
    assert win.counts.sum() == 200 * img.shape[1]
    with pytest.raises(InputValueError):
        P.measure_profile(img, (0, 10, 0, 10 ** 5), (0.0, 0.0), 0.0)


@pytest.mark.parametrize("angle", [0.0, 0.4, -1.0, 1.2, math.pi / 2, 2.6, math.pi])
def test_find_edge_recovers_position_and_direction(angle):
    w = 16.0
    img = P.render_edge((260, 260), alpha=ALPHA, H_px=H_for(w), theta=THETA, blur_px=1.5,
                        edge_angle=angle, levels=LEVELS, noise_sd=0.01, seed=1)
    e = P.find_edge(img)
    assert math.cos(e.angle_rad - angle) > math.cos(2e-3)
    offset = (e.point[0] - 130) * math.cos(angle) + (e.point[1] - 130) * math.sin(angle)
    assert abs(offset) < 0.2 and not e.flags
    assert e.levels == pytest.approx(LEVELS, abs=0.01)
    flat = np.random.default_rng(0).normal(0.5, 0.01, (100, 100))
    with pytest.raises(InputValueError):
        P.find_edge(flat)


# ---------------------------------------------------------------------- fit
@pytest.mark.parametrize("width, blur, theta_deg, angle", [
    (10, 0.0, 30, 0.07), (10, 2.0, 0, 0.6), (30, 3.0, 55, -0.3), (30, 9.0, 30, 1.4),
    (100, 10.0, 30, 0.07), (100, 30.0, 10, 2.9)])
def test_fit_recovers_the_sun_within_3_percent(width, blur, theta_deg, angle):
    theta = math.radians(theta_deg)
    img, half = render(width, blur, theta=theta, angle=angle, rows=200, seed=width)
    _, fit = measure_and_fit(img, half, width, theta)
    assert not fit.flags
    assert 2 * fit.alpha_rad == pytest.approx(2 * ALPHA, rel=0.03)
    assert fit.alpha_ci_rad[0] <= ALPHA <= fit.alpha_ci_rad[1]
    assert fit.width_px == pytest.approx(width, rel=0.03)
    assert fit.levels == pytest.approx(LEVELS, abs=0.005)
    ends = P.edge_profile(np.array([-half, half]), **fit.model_args)
    assert ends == pytest.approx(LEVELS, abs=0.005)


def test_interval_covers_the_truth_over_seeds():
    clean, half = render(20, 2.0, noise=0.0, rows=192)
    rng, covered, errors = np.random.default_rng(7), 0, []
    for _ in range(30):
        img = clean + rng.normal(0.0, 0.01, clean.shape)
        _, fit = measure_and_fit(img, half, 20)
        covered += fit.alpha_ci_rad[0] <= ALPHA <= fit.alpha_ci_rad[1]
        errors.append(fit.alpha_rad / ALPHA - 1)
        lo, hi = fit.alpha_ci_profile_rad
        assert lo < fit.alpha_rad < hi
    assert 26 <= covered <= 30                       # 85-100% of 95% intervals
    assert abs(np.mean(errors)) < 0.01


def test_implied_luminance_ratio_within_5_percent():
    K, V_l, V_s = 1.6e5, 0.9, 0.7
    omega = P.geometric_solid_angle(ALPHA)
    r = (K * omega * math.cos(THETA) / math.pi + V_l) / V_s
    width = 40
    img = P.render_edge((200, 240), alpha=ALPHA, H_px=H_for(width), theta=THETA, blur_px=3.0,
                        levels=(0.25, 0.25 * r), noise_sd=0.01 * 0.25 * r, seed=5)
    _, fit = measure_and_fit(img, 110, width)
    r_fit = fit.levels[1] / fit.levels[0]
    k, (lo, hi) = P.implied_luminance_ratio(
        r_fit, (0.99 * r_fit, 1.01 * r_fit), P.geometric_solid_angle(fit.alpha_rad),
        P.geometric_solid_angle(np.array(fit.alpha_ci_rad)), THETA, V_l, V_s)
    assert k == pytest.approx(K, rel=0.05) and lo <= K <= hi
    assert P.implied_luminance_ratio(r, (0.5, r + 1), omega, (omega / 2, 2 * omega), THETA,
                                     V_l, V_s)[1][0] == 0.0
    with pytest.raises(InputValueError):
        P.implied_luminance_ratio(V_l / V_s, (1, 2), omega, (omega, omega), 0, V_l, V_s)


# -------------------------------------------------------------------- flags
@pytest.mark.parametrize("width, blur, given", [(2.0, 0.3, None), (1.0, 0.0, 0.0),
                                                (12.0, 7.0, None), (12.0, 7.0, 7.0)])
def test_unresolved_penumbra_gives_no_number(width, blur, given):
    img, half = render(width, blur, seed=2)
    _, fit = measure_and_fit(img, half, width, blur_px=given)
    assert "penumbra_unresolved" in names(fit.flags)
    assert fit.alpha_rad is None and fit.alpha_ci_rad is None


def test_bent_edge_is_flagged():
    img, half = render(20, 2.0, rows=400, bend_px=16.0)
    edge, fit = measure_and_fit(img, half, 20)
    assert "edge_not_straight" in names(edge.flags)
    assert "edge_not_straight" in names(fit.flags) and fit.edge_rms_px > 2.0


def test_sloped_plateau_is_flagged():
    img, half = render(20, 2.0, noise=0.0)
    x = np.arange(img.shape[1]) + 0.5 - img.shape[1] / 2
    noisy = img * (1 + 5e-4 * x) + np.random.default_rng(4).normal(0, 0.01, img.shape)
    _, fit = measure_and_fit(noisy, half, 20)
    assert "plateaus_slope" in names(fit.flags)


# --------------------------------------------------------- solid angle and K
def test_geometric_solid_angle_and_disagreement():
    assert P.geometric_solid_angle(SUN_ANGULAR_DIAMETER_RAD / 2) == pytest.approx(
        SUN_SOLID_ANGLE_SR, rel=1e-12)
    a = np.array([0.1, 1.0, 3.0])
    np.testing.assert_allclose(P.geometric_solid_angle(a), 2 * np.pi * (1 - np.cos(a)),
                               rtol=1e-12)
    assert P.geometric_solid_angle(1e-6) == pytest.approx(math.pi * 1e-12, rel=1e-11)
    assert P.geometry_disagreement(6.8e-5, (6.0e-5, 7.5e-5), 7.0e-5, (6.9e-5, 7.1e-5)) is None
    assert P.geometry_disagreement(4.2e-5, (3.8e-5, 4.6e-5), 7.0e-5, (6.9e-5, 7.1e-5)).name \
        == "geometry_disagreement"
