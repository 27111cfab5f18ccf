"""The geometric estimate's weak spots (issue 29): half mode, a given blur, an oblique sun
through the CLI, the implied K's interval, the profile's standard errors, the blur limits.

Truth: synthetic scenes of a known sun and edge height, and the formulas of
docs/penumbra.md (``theta = atan(tan Z cos phi)``, ``cos_lat``, ``K = pi s / (Omega cos Z)``).
"""

import io
import json
import math

import numpy as np
import pytest

from estimator.cli.command import main
from estimator.constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from estimator.io.image import LinearImage
from estimator.measure.tiles import WindowMask
from estimator.penumbra import profile as P
from estimator.penumbra.geometry import edge_luminance, geometric_estimate
from estimator.synth import scenes as synth

K = 350_000.0
SCALE = 0.001                                   # m of ground per frame pixel
TRUTH_DEG = math.degrees(SUN_ANGULAR_DIAMETER_RAD)


def _write(folder, width_px, blur_px=0.0, name="g.dng", u=0.6):
    """A 300x200 scene whose penumbra is `width_px` frame px wide (sun at zenith)."""
    h_px = width_px / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))
    spec = synth.SceneSpec(width=300, height=200, solid_angle_sr=SUN_SOLID_ANGLE_SR,
                           occluder_height_px=h_px, limb_darkening=u, luminance_ratio=K,
                           blur_px=blur_px, seed=2)
    scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
    img, side = synth.write_scene(scene, folder / name)
    return ["measure", str(img), "--regions", str(side), "-K", str(K), "--occluder-height",
            str(h_px * SCALE), "--ground-scale", str(SCALE), "--json"]


@pytest.fixture(scope="module")
def sharp(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("sharp"), 40)


@pytest.fixture(scope="module")
def blurred(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("blurred"), 30, blur_px=6.0)


def _run(args):
    out = io.StringIO()
    assert main(args, out=out) == 0, out.getvalue()
    return json.loads(out.getvalue())


# ------------------------------------------------------------------ half mode
def test_half_mode_measures_the_penumbra_in_frame_pixels(sharp):
    """In --mode half a data pixel is 2x2 sensor pixels: the fit's pixels are scaled back,
    so the width (40 frame px) and the sun's size are those of the mosaic."""
    mosaic, half = _run(sharp), _run(sharp + ["--mode", "half"])
    for d in (mosaic, half):
        assert d["geometric_angular_diameter_deg"] == pytest.approx(TRUTH_DEG, rel=0.03)
        assert d["penumbra_width_px"] == pytest.approx(40.0, rel=0.05)
        assert d["geometric_solid_angle_sr"] == pytest.approx(SUN_SOLID_ANGLE_SR, rel=0.06)
        assert d["implied_luminance_ratio"] == pytest.approx(K, rel=0.06)
    assert half["mode"] == "half" and mosaic["mode"] == "mosaic"


# ------------------------------------------------------------------ given blur
@pytest.mark.parametrize("mode", ["mosaic", "half"])
def test_a_given_blur_is_in_frame_pixels_and_used(blurred, mode):
    """--blur-px 6 on a scene blurred by 6 frame px: reported as 6 (not 6 x the profile's
    2 px pitch, nor 6/2) and the sun's size right; a given blur of 0 makes the fit take
    the blur for penumbra, so the sun comes out larger (the option is used)."""
    d = _run(blurred + ["--mode", mode, "--blur-px", "6"])
    assert d["penumbra_blur_px"] == pytest.approx(6.0, rel=1e-9)
    assert d["geometric_angular_diameter_deg"] == pytest.approx(TRUTH_DEG, rel=0.03)
    assert "penumbra_unresolved" not in d["flags"]
    none = _run(blurred + ["--mode", mode, "--blur-px", "0"])
    assert none["penumbra_blur_px"] == 0.0
    assert none["geometric_angular_diameter_deg"] > 1.05 * TRUTH_DEG


# ------------------------------------------------------------- an oblique sun
def _projection(zenith_deg, rel_azimuth_deg):
    z, phi = math.radians(zenith_deg), math.radians(rel_azimuth_deg)
    theta = math.atan(math.tan(z) * math.cos(phi))
    cos_lat = math.sqrt(1.0 - (math.sin(z) * math.sin(phi)) ** 2)
    return theta, cos_lat


@pytest.mark.parametrize("sun_az, edge_az", [(60, 0), (100, 40)])
def test_sun_off_the_plane_across_the_edge_through_the_cli(sharp, sun_az, edge_az):
    """The scene is rendered with the sun at zenith; told the sun is at Z = 40 deg, 60 deg
    off the across-edge direction (phi = sun - edge azimuth), the fit reads the same
    penumbra width W = 2 alpha' H / cos^2 theta at theta = atan(tan Z cos phi): the
    projected radius alpha' = alpha0 cos^2 theta, and the true radius cos_lat alpha'.
    So Omega scales by (cos^2 theta cos_lat)^2, the diameter by cos^2 theta cos_lat, and
    K = pi s / (Omega cos Z) with the true Z."""
    base = _run(sharp)
    d = _run(sharp + ["--sun-zenith", "40", "--sun-azimuth", str(sun_az),
                      "--edge-azimuth", str(edge_az)])
    theta, cos_lat = _projection(40, sun_az - edge_az)
    f = math.cos(theta) ** 2 * cos_lat                      # 0.706
    assert d["geometric_solid_angle_sr"] / base["geometric_solid_angle_sr"] == pytest.approx(
        f * f, rel=0.005)
    assert d["geometric_angular_diameter_deg"] / base["geometric_angular_diameter_deg"] == \
        pytest.approx(f, rel=0.005)
    lo, hi = d["geometric_angular_diameter_ci_deg"]
    assert lo < d["geometric_angular_diameter_deg"] < hi
    # the photometric ratio is the same photo's: K scales as 1 / (Omega cos Z)
    assert d["implied_luminance_ratio"] / base["implied_luminance_ratio"] == pytest.approx(
        1.0 / (f * f * math.cos(math.radians(40))), rel=0.005)


def test_a_sun_in_the_plane_across_the_edge_is_not_widened(sharp):
    """phi = 0 (sun azimuth = edge azimuth): cos_lat = 1, only the projection
    theta = Z applies: the radius scales by cos^2 Z (0.587)."""
    base = _run(sharp)
    d = _run(sharp + ["--sun-zenith", "40", "--sun-azimuth", "30", "--edge-azimuth", "30"])
    assert d["geometric_angular_diameter_deg"] / base["geometric_angular_diameter_deg"] == \
        pytest.approx(math.cos(math.radians(40)) ** 2, rel=0.005)


# ----------------------------------------------------------- implied K interval
def test_implied_k_interval_for_an_asymmetric_omega_interval():
    """K = pi (r V_s - V_l) / (Omega cos i) falls as Omega rises: K's upper bound comes
    from Omega's lower one and vice versa; with an exact ratio the bounds are
    K Omega / Omega_lo and K Omega / Omega_hi; with both intervals the log half-widths
    add in quadrature on each side."""
    r, V_l, V_s, i = 5.0, 0.9, 0.8, math.radians(25)
    omega, om_ci = 6.8e-5, (3.4e-5, 7.48e-5)               # -50%, +10%
    s = r * V_s - V_l
    k0 = math.pi * s / (omega * math.cos(i))
    k, (lo, hi) = P.implied_luminance_ratio(r, (r, r), omega, om_ci, i, V_l, V_s)
    assert k == pytest.approx(k0, rel=1e-12)
    assert hi == pytest.approx(k0 * omega / om_ci[0], rel=1e-12)      # 2 K
    assert lo == pytest.approx(k0 * omega / om_ci[1], rel=1e-12)      # K / 1.1
    r_ci = (4.5, 6.0)
    k, (lo, hi) = P.implied_luminance_ratio(r, r_ci, omega, om_ci, i, V_l, V_s)
    s_lo, s_hi = r_ci[0] * V_s - V_l, r_ci[1] * V_s - V_l
    assert hi == pytest.approx(k0 * math.exp(math.hypot(math.log(s_hi / s),
                                                        math.log(omega / om_ci[0]))), rel=1e-12)
    assert lo == pytest.approx(k0 * math.exp(-math.hypot(math.log(s / s_lo),
                                                         math.log(om_ci[1] / omega))), rel=1e-12)


# -------------------------------------------------------- profile's standard error
def test_profile_standard_error_per_bin_by_hand():
    """Edge normal along +x: each column is a bin, strips are runs of rows. A bin's mean
    is the mean over its pixels; its se the cluster (strip) standard error of a ratio
    mean, sqrt(k/(k-1) sum_j n_j^2 (m_j - M)^2) / N; with equal counts that is the sd of
    the strip means (ddof 1) over sqrt(k)."""
    rng = np.random.default_rng(4)
    img = rng.normal(1.0, 0.1, (12, 4))
    prof = P.measure_profile(img, None, (2.0, 6.0), 0.0, strip_px=3.0)   # 4 strips of 3 rows
    assert prof.counts.tolist() == [12] * 4 and prof.n_strips.tolist() == [4] * 4
    np.testing.assert_allclose(prof.centres_px, [-1.5, -0.5, 0.5, 1.5])
    strips = img.reshape(4, 3, 4).mean(axis=1)                          # (strip, column)
    np.testing.assert_allclose(prof.means, img.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(prof.se, strips.std(axis=0, ddof=1) / 2.0, rtol=1e-12)
    # unequal strips: a mask drops pixels, the ratio-mean form holds
    mask = np.ones(img.shape, bool)
    mask[0, 0] = mask[4, 0] = mask[5, 0] = mask[11, 3] = False
    prof = P.measure_profile(img, mask, (2.0, 6.0), 0.0, strip_px=3.0)
    for col in range(4):
        n = np.array([mask[3 * j:3 * j + 3, col].sum() for j in range(4)])
        m = np.array([img[3 * j:3 * j + 3, col][mask[3 * j:3 * j + 3, col]].mean()
                      for j in range(4)])
        M = np.sum(n * m) / n.sum()
        se = math.sqrt(4 / 3 * np.sum((n * (m - M)) ** 2)) / n.sum()
        assert prof.means[col] == pytest.approx(M, rel=1e-12)
        assert prof.se[col] == pytest.approx(se, rel=1e-12)


# ------------------------------------------------------------ blur limits
def _edge(width, blur, seed=2):
    alpha, theta = math.radians(0.2666), math.radians(30.0)
    H = width / P.penumbra_width(1.0, theta, alpha)
    half = int(1.2 * width + 5 * blur + 20)
    img = P.render_edge((200, 2 * half + 20), alpha=alpha, H_px=H, theta=theta,
                        blur_px=blur, edge_angle=0.07, levels=(0.2, 1.0), noise_sd=0.002,
                        seed=seed)
    edge = P.find_edge(img)
    prof = P.measure_profile(img, None, edge.point, edge.angle_rad, half_length=half)
    return prof, H, theta, alpha


def test_a_given_blur_between_a_third_and_a_half_of_the_width_is_resolved():
    """A given blur is trusted up to half the width (GIVEN_BLUR_FRACTION), a fitted one
    only to a third (MAX_BLUR_FRACTION): at 0.42 of the width the given blur still yields
    the sun (within 3%), the fitted one is flagged penumbra_unresolved with no number."""
    width, blur = 20.0, 0.42 * 20.0
    prof, H, theta, alpha = _edge(width, blur)
    given = P.fit_penumbra(prof, H=H * 1e-3, theta=theta, ground_scale=1e-3, blur_px=blur)
    assert "penumbra_unresolved" not in {f.name for f in given.flags}
    assert given.alpha_rad == pytest.approx(alpha, rel=0.03)
    fitted = P.fit_penumbra(prof, H=H * 1e-3, theta=theta, ground_scale=1e-3)
    assert fitted.blur_px > width / 3
    assert "penumbra_unresolved" in {f.name for f in fitted.flags}
    assert fitted.alpha_rad is None and fitted.alpha_ci_rad is None
    # past half the width, a given blur is refused too
    prof, H, theta, alpha = _edge(width, 0.56 * width)
    past = P.fit_penumbra(prof, H=H * 1e-3, theta=theta, ground_scale=1e-3,
                          blur_px=0.56 * width)
    assert "penumbra_unresolved" in {f.name for f in past.flags} and past.alpha_rad is None


# ------------------------------------------------------------ the JSON's geometry
def test_the_solid_angle_interval_is_the_cap_of_the_diameter_interval(sharp):
    """Omega = 4 pi sin^2(radius / 2) at the estimate and at each end of its interval, the
    same radii as the reported diameter's, for a sun in and off the plane across the edge."""
    for extra in ([], ["--sun-zenith", "40", "--sun-azimuth", "60", "--edge-azimuth", "0"]):
        d = _run(sharp + extra)
        caps = [4 * math.pi * math.sin(math.radians(v) / 4) ** 2
                for v in [d["geometric_angular_diameter_deg"], *d["geometric_angular_diameter_ci_deg"]]]
        assert d["geometric_solid_angle_sr"] == pytest.approx(caps[0], rel=1e-9)
        assert d["geometric_solid_angle_ci_sr"] == pytest.approx(caps[1:], rel=1e-9)
        lo, hi = d["geometric_solid_angle_ci_sr"]
        assert lo < d["geometric_solid_angle_sr"] < hi


def test_a_sun_in_the_plane_reports_the_fitted_radius_to_the_bit(sharp):
    """No azimuth: the diameter is 2 alpha_fit exactly (no asin(sin) round trip), so the
    JSON numbers of a run without --edge-azimuth do not move."""
    from estimator.pipeline import measure_photo

    img, side = sharp[1], sharp[3]
    i = sharp.index("--occluder-height")
    res = measure_photo(img, regions_file=side, luminance_ratio=K,
                        penumbra=dict(occluder_height_m=float(sharp[i + 1]),
                                      ground_scale_m_per_px=SCALE))
    g = res.geometry
    d = g.to_dict()
    assert d["geometric_angular_diameter_deg"] == math.degrees(2 * g.fit.alpha_rad)
    assert d["geometric_angular_diameter_ci_deg"] == [math.degrees(2 * a)
                                                      for a in g.fit.alpha_ci_rad]
    assert g.profile is not None and g.pitch_px == 2          # the report draws the profile


def test_an_unresolved_penumbra_reports_no_geometric_number(tmp_path):
    """A 2 px penumbra (below MIN_WIDTH_PX): flagged, and every geometric number null."""
    args = _write(tmp_path, 2)
    d = _run(args + ["--sun-zenith", "40", "--sun-azimuth", "60", "--edge-azimuth", "0"])
    assert "penumbra_unresolved" in d["flags"]
    for key in ("geometric_solid_angle_sr", "geometric_solid_angle_ci_sr",
                "geometric_angular_diameter_deg", "geometric_angular_diameter_ci_deg",
                "implied_luminance_ratio", "implied_luminance_ratio_ci"):
        assert d[key] is None, key
    from estimator.pipeline import measure_photo

    i = args.index("--occluder-height")
    g = measure_photo(args[1], regions_file=args[3], luminance_ratio=K,
                      penumbra=dict(occluder_height_m=float(args[i + 1]),
                                    ground_scale_m_per_px=SCALE)).geometry
    assert g.profile is not None and g.pitch_px == 2          # the report shows why


# ------------------------------------------- from the campaign's survivors (pass 2)
def test_implied_k_uses_the_view_factors_and_the_true_incidence(sharp):
    """K = pi (r V_s - V_l) / (Omega_geo cos Z), Z the true zenith (not the projected one),
    with the view factors given; its interval holds it."""
    d = _run(sharp + ["--sky-view-lit", "0.9", "--sky-view-shadow", "0.8", "--sun-zenith", "40",
                      "--sun-azimuth", "60", "--edge-azimuth", "0"])
    k = math.pi * (d["ratio"] * 0.8 - 0.9) / (d["geometric_solid_angle_sr"]
                                              * math.cos(math.radians(40)))
    assert d["implied_luminance_ratio"] == pytest.approx(k, rel=1e-9)
    lo, hi = d["implied_luminance_ratio_ci"]
    assert lo < k < hi


def test_a_wrong_k_is_flagged_beside_the_fit_flags(tmp_path):
    """-K 200000 on a K = 350000 scene: the photometric Omega is 1.75x the geometric one,
    beyond both intervals: geometry_disagreement, added to the fit's own flags (a plateau
    slope from a 30% illumination gradient) rather than replacing them."""
    h_px = 40 / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))
    spec = synth.SceneSpec(width=300, height=200, solid_angle_sr=SUN_SOLID_ANGLE_SR,
                           occluder_height_px=h_px, limb_darkening=0.6, luminance_ratio=K,
                           gradient=0.3, seed=2)
    img, side = synth.write_scene(synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0)),
                                  tmp_path / "grad.dng")
    args = ["measure", str(img), "--regions", str(side), "--occluder-height",
            str(h_px * SCALE), "--ground-scale", str(SCALE), "--json"]
    right = _run(args + ["-K", str(K)])
    wrong = _run(args + ["-K", "200000"])
    assert "geometry_disagreement" not in right["flags"]
    assert "geometry_disagreement" in wrong["flags"]
    fit_flags = set(right["flags"]) - {"geometry_disagreement"}
    assert "plateaus_slope" in fit_flags and fit_flags <= set(wrong["flags"])


def test_a_low_edge_at_a_fine_ground_scale(tmp_path):
    """H = 0.43 m at 0.1 mm per pixel is the same penumbra as 4.3 m at 1 mm: the same sun;
    a height or a scale of 0 is refused (RegionError naming both)."""
    from estimator.errors import RegionError
    from estimator.pipeline import measure_photo

    args = _write(tmp_path, 40)
    h_m = float(args[args.index("--occluder-height") + 1])
    fine = _run(args[:args.index("--occluder-height")] + [
        "--occluder-height", str(h_m / 10), "--ground-scale", str(SCALE / 10), "--json"])
    assert fine["geometric_angular_diameter_deg"] == pytest.approx(TRUTH_DEG, rel=0.03)
    res = measure_photo(args[1], regions_file=args[3], luminance_ratio=K)
    for h, s in ((0.0, SCALE), (h_m, 0.0), (-1.0, SCALE)):
        with pytest.raises(RegionError, match="the occluder height and the ground scale must"):
            geometric_estimate(res.image, res.lit, res.shadow, res.measurement, res.estimate,
                               res.estimate.model, occluder_height_m=h, ground_scale_m_per_px=s)


def _mosaic(counts):
    return LinearImage.from_mosaic(counts, [[0, 1], [3, 2]], black_level=100, white_level=1100)


def test_edge_luminance_combines_each_cell_with_the_band_weights():
    """Over the window holding both regions (odd sizes: whole cells only), each 2x2 cell's
    four normalised values weighted by the band's channel weights (0.25 each without a
    band); demosaiced data are returned as they are, at one value per pixel."""
    rng = np.random.default_rng(3)
    counts = rng.integers(100, 1100, (30, 40)).astype(np.uint16)
    img = _mosaic(counts)
    lit, shadow = WindowMask.rectangle(3, 20, 22, 37), WindowMask.rectangle(6, 26, 5, 18)
    norm = (counts[3:26, 5:37].astype(float) - 100) / 1000       # the union window, 23 x 32
    w = (0.1, 0.2, 0.3, 0.4)                                       # R, G, B, G2
    chan = np.array([[0, 1], [3, 2]])[np.ix_(np.arange(3, 26) % 2, np.arange(5, 37) % 2)]
    for weights, per in ((w, np.take(w, chan)), (None, np.full(chan.shape, 0.25))):
        vals, y0, x0, factor = edge_luminance(img, lit, shadow, weights)
        assert (y0, x0, factor, vals.shape) == (3, 5, 2, (11, 16))
        want = (norm * per)[:22, :32].reshape(11, 2, 16, 2).sum(axis=(1, 3))
        np.testing.assert_allclose(vals, want, rtol=1e-6)
    flat = LinearImage.from_values(norm.astype(np.float32), frame_shape=(23, 32))
    vals, y0, x0, factor = edge_luminance(flat, WindowMask.rectangle(0, 10, 0, 20),
                                          WindowMask.rectangle(12, 23, 5, 32), None)
    assert (y0, x0, factor, vals.dtype) == (0, 0, 1, np.float64)
    np.testing.assert_allclose(vals, norm, rtol=1e-6)


def test_limb_darkening_at_its_bounds_is_used_and_its_range_widens_the_interval(tmp_path):
    """u in [0, 1] both ends included: u = 0 (a uniform disk) fitted to a uniform-disk scene
    gives the sun and is reported; u = 1 is accepted; the range +-du (0 to 1) widens the
    interval (0: none added); outside [0, 1] refused."""
    from estimator.errors import RegionError
    from estimator.pipeline import measure_photo

    args = _write(tmp_path, 40, u=0.0)
    h_m = float(args[args.index("--occluder-height") + 1])
    res = measure_photo(args[1], regions_file=args[3], luminance_ratio=K)

    def geo(**kw):
        return geometric_estimate(res.image, res.lit, res.shadow, res.measurement, res.estimate,
                                  res.estimate.model, occluder_height_m=h_m,
                                  ground_scale_m_per_px=SCALE, **kw).to_dict()

    def width(d):
        lo, hi = d["geometric_angular_diameter_ci_deg"]
        return hi - lo

    uniform = geo(limb_darkening=0.0, limb_darkening_range=0.0)
    assert uniform["penumbra_limb_darkening"] == 0.0
    assert uniform["geometric_angular_diameter_deg"] == pytest.approx(TRUTH_DEG, rel=0.02)
    wide = geo(limb_darkening=0.0, limb_darkening_range=0.2)
    assert wide["geometric_angular_diameter_deg"] == uniform["geometric_angular_diameter_deg"]
    assert width(wide) > 1.5 * width(uniform)
    assert width(geo(limb_darkening=0.0, limb_darkening_range=1.0)) > width(wide)
    assert geo(limb_darkening=1.0)["penumbra_limb_darkening"] == 1.0
    for u, du in ((-0.01, 0.2), (1.01, 0.2), (0.6, -0.01), (0.6, 1.01)):
        with pytest.raises(RegionError, match=r"the limb darkening must be in \[0, 1\]"):
            geo(limb_darkening=u, limb_darkening_range=du)
