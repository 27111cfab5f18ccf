"""Spectral model: luminance weights, colour matrices, SPCTRL2 daylight, real cameras."""

import sys

import numpy as np
import pytest

from estimator.colour import spectral as sp

BAYER = ("Nikon 5100 (NPL)", "Canon EOS 5D Mark II (rawtoaces)")


@pytest.fixture
def colour():
    """Tests that need colour-science (the optional `spectral` extra) skip without it."""
    pytest.importorskip("pvlib")
    return pytest.importorskip("colour")


def _random_matrix(rng):
    # a camera-like matrix: dominant diagonal, some crosstalk, well conditioned
    return np.eye(3) * rng.uniform(0.6, 1.2, 3) + rng.uniform(-0.3, 0.3, (3, 3))


# ------------------------------------------------------------ numpy only
def test_luminance_weights_turn_camera_values_back_into_Y(rng):
    for _ in range(20):
        m = _random_matrix(rng)
        w = sp.luminance_weights(m)
        xyz = rng.uniform(0.0, 2.0, (50, 3))
        np.testing.assert_allclose((xyz @ m.T) @ w, xyz[:, 1], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(w, np.linalg.inv(m)[1], rtol=1e-10)


def test_luminance_weights_take_libraw_4x3_and_refuse_bad_matrices(rng):
    m = _random_matrix(rng)
    np.testing.assert_allclose(sp.luminance_weights(np.vstack([m, np.zeros(3)])),
                               sp.luminance_weights(m))
    with pytest.raises(ValueError, match="singular"):
        sp.luminance_weights([[1, 2, 3], [2, 4, 6], [0, 0, 1]])
    with pytest.raises(ValueError, match="non-finite"):
        sp.luminance_weights([[1, 0, 0], [0, np.nan, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="3x3"):
        sp.luminance_weights(np.eye(2))


def test_color_matrix_interpolation_is_linear_in_inverse_temperature():
    a, b = np.eye(3), 3.0 * np.eye(3)
    assert np.allclose(sp.interpolate_color_matrix(a, b, 2850, 6500, 2850), a)
    assert np.allclose(sp.interpolate_color_matrix(a, b, 2850, 6500, 6500), b)
    mid = 2.0 / (1 / 2850 + 1 / 6500)  # halfway in 1/T
    assert np.allclose(sp.interpolate_color_matrix(a, b, 2850, 6500, mid), 2.0 * np.eye(3))
    # clamped outside the calibrated range; the order of the calibrations does not matter
    assert np.allclose(sp.interpolate_color_matrix(a, b, 2850, 6500, 20000), b)
    assert np.allclose(sp.interpolate_color_matrix(b, a, 6500, 2850, 2000), a)
    # an unknown temperature means calibration 1 alone, as in the DNG SDK
    assert np.allclose(sp.interpolate_color_matrix(b, a, None, 2850, 5000), b)
    with pytest.raises(ValueError):
        sp.interpolate_color_matrix(a, b, 2850, 6500, -1.0)


def test_light_source_codes_map_to_the_dng_temperatures():
    assert sp.light_source_cct_k(21) == 6500.0   # D65
    assert sp.light_source_cct_k(17) == 2850.0   # standard light A
    assert sp.light_source_cct_k(20) == 5500.0   # D55
    assert sp.light_source_cct_k(255) is None    # "other"


def test_uv_chromaticity_of_d65():
    x, y = 0.31271, 0.32902
    uv = sp.chromaticity_uv([x / y, 1.0, (1 - x - y) / y])
    np.testing.assert_allclose(uv, [0.1978, 0.4683], atol=1e-4)   # CIE 15:2004
    assert sp.surface_chroma_duv(sp.D55_XY + (1 - sum(sp.D55_XY),), np.eye(3)) < 1e-12


def test_channel_excess_is_one_in_green_for_a_luther_camera(rng):
    d, s = rng.uniform(0.5, 1.5, (10, 3)), rng.uniform(0.5, 1.5, (10, 3))
    q = sp.channel_excess_ratios(np.eye(3), d, s)
    np.testing.assert_allclose(q[:, 1], 1.0)
    np.testing.assert_allclose(q[:, 0], (d[:, 0] / s[:, 0]) / (d[:, 1] / s[:, 1]))


# --------------------------------------------------------- colour-science
def test_one_watt_at_555_nm_is_683_lux(colour):
    e = np.zeros_like(sp.WAVELENGTHS_NM)
    e[sp.WAVELENGTHS_NM == 555.0] = 1.0 / 5.0   # a 5 nm triangle holding 1 W m-2
    assert sp.illuminance_lux(e) == pytest.approx(683.0, rel=1e-4)   # y-bar(555) = 1.0000
    flat = np.ones_like(sp.WAVELENGTHS_NM)
    cmf = colour.MSDS_CMFS[sp.LUTHER_CAMERA]
    band = (cmf.wavelengths >= 380) & (cmf.wavelengths <= 780)
    y_1nm = np.sum(np.asarray(cmf.values)[band, 1]) - 0.5 * (cmf[380][1] + cmf[780][1])
    assert sp.illuminance_lux(flat) == pytest.approx(683.0 * y_1nm, rel=2e-3)


def test_luther_camera_measures_the_illuminance_ratio_exactly(colour):
    fit = sp.fit_xyz_to_camera(sp.camera_sensitivities(sp.LUTHER_CAMERA)[1])
    np.testing.assert_allclose(fit.xyz_to_camera / fit.xyz_to_camera[1, 1], np.eye(3),
                               atol=1e-9)
    for z in (0.0, 35.0, 70.0):
        s = sp.spectral_scene(z, sp.LUTHER_CAMERA, "grey", aerosol_turbidity_500nm=0.3)
        assert s.camera_luminance_ratio == pytest.approx(s.illuminance_ratio, rel=1e-9)
        assert s.channel_ratios[1] == pytest.approx(s.illuminance_ratio, rel=1e-9)
        assert s.solid_angle_error(s.camera_luminance_ratio) == pytest.approx(0.0, abs=1e-9)


def test_fit_is_the_identity_for_the_cmf_camera_in_every_variant(colour):
    sens = sp.camera_sensitivities(sp.LUTHER_CAMERA)[1]
    d50 = np.array([0.3457 / 0.3585, 1.0, (1 - 0.3457 - 0.3585) / 0.3585])
    for kw in ({"illuminant": "A"}, {"illuminant": "D55"}, {"space": "camera"},
               {"white_preserving": False}, {"training": "rawtoaces190"}):
        fit = sp.fit_xyz_to_camera(sens, **kw)
        m = fit.xyz_to_camera
        np.testing.assert_allclose(m / m[1, 1], np.eye(3), atol=1e-8)
        assert np.max(m @ d50) == pytest.approx(1.0, abs=1e-3)   # DNG normalisation
        assert fit.rms_xyz_error < 1e-9
    assert sp.fit_xyz_to_camera(sens, illuminant="D55").light_source == 20


def test_real_camera_fit_preserves_the_calibration_white(colour):
    sens = sp.camera_sensitivities("Nikon 5100 (NPL)")[1]
    fit = sp.fit_xyz_to_camera(sens, illuminant="D65")
    light = sp.illuminant_spectrum("D65")
    white_cam = sp.channel_responses(light, np.ones_like(light), sens)
    white_xyz = sp.tristimulus_XYZ(light)
    xyz = np.linalg.solve(fit.xyz_to_camera, white_cam)
    np.testing.assert_allclose(xyz / xyz[1], white_xyz / white_xyz[1], rtol=1e-9)
    assert 0 < fit.rms_xyz_error < 0.05 and fit.light_source == 21


def test_grey_in_sun_and_sky_gives_red_over_green_over_blue(colour):
    for cam in sp.camera_names():
        r, g, b = sp.spectral_scene(30.0, cam, "grey").channel_ratios
        assert r > g > b > 1.0, cam
    day = sp.daylight_spectra(30.0)
    xyz_sun, xyz_sky = sp.tristimulus_XYZ(day.direct_w_m2_nm), sp.tristimulus_XYZ(day.diffuse_w_m2_nm)
    assert xyz_sun[0] / xyz_sun[2] > xyz_sky[0] / xyz_sky[2]   # the sun is yellower


def test_rendering_at_a_chosen_ratio_gives_it_back_in_illuminance(colour):
    for r, vl, vs in ((5.0, 1.0, 1.0), (2.5, 1.0, 0.6), (40.0, 0.8, 0.5)):
        s = sp.spectral_scene(50.0, "Canon EOS 5D Mark II (rawtoaces)", "red",
                              illuminance_ratio=r, sky_view_lit=vl, sky_view_shadow=vs)
        assert s.illuminance_ratio == pytest.approx(r, rel=1e-12)
        e_lit = s.direct_w_m2_nm + vl * s.diffuse_w_m2_nm
        assert sp.illuminance_lux(e_lit) / sp.illuminance_lux(vs * s.diffuse_w_m2_nm) == \
            pytest.approx(r, rel=1e-12)
    with pytest.raises(ValueError, match="no-sun"):
        sp.spectral_scene(30.0, illuminance_ratio=1.5, sky_view_lit=1.0, sky_view_shadow=0.5)


def test_solid_angle_error_does_not_depend_on_the_sun_strength(colour):
    errs = [sp.spectral_scene(20.0, "Nikon 5100 (NPL)", "foliage", illuminance_ratio=r)
            for r in (2.0, 6.0, 30.0)]
    e = [s.solid_angle_error(s.camera_luminance_ratio) for s in errs]
    assert e[0] == pytest.approx(e[1], abs=1e-12) and e[1] == pytest.approx(e[2], abs=1e-12)


def test_neutral_systematic_stays_inside_the_documented_band(colour):
    # docs/daylight.md: Bayer cameras read neutral surfaces +0.5% .. +3% high in solid angle
    for cam in BAYER:
        for z, tau in ((0.0, 0.05), (40.0, 0.1), (70.0, 0.5)):
            s = sp.spectral_scene(z, cam, "neutral 5 (.70 D)", aerosol_turbidity_500nm=tau)
            assert 0.0 < s.solid_angle_error(s.camera_luminance_ratio) < 0.03, (cam, z, tau)
            assert s.surface_duv < 0.01


def test_surface_colour_moves_the_reflected_ratio_even_for_a_perfect_camera(colour):
    red = sp.spectral_scene(30.0, sp.LUTHER_CAMERA, "red")
    blue = sp.spectral_scene(30.0, sp.LUTHER_CAMERA, "blue")
    assert red.reflected_luminance_ratio > red.illuminance_ratio * 1.1
    assert blue.reflected_luminance_ratio < blue.illuminance_ratio * 0.95
    assert red.camera_luminance_ratio == pytest.approx(red.reflected_luminance_ratio, rel=1e-9)
    assert red.surface_duv > 0.1 and blue.surface_duv > 0.1


def test_matrix_predicts_the_channel_excess_of_a_neutral_surface(colour):
    for cam in BAYER:
        s = sp.spectral_scene(40.0, cam, "grey")
        day = sp.daylight_spectra(40.0)
        q_pred = sp.channel_excess_ratios(s.xyz_to_camera, sp.tristimulus_XYZ(day.direct_w_m2_nm),
                                          sp.tristimulus_XYZ(day.diffuse_w_m2_nm))
        q = (s.channel_ratios - 1) / (s.camera_luminance_ratio - 1)
        np.testing.assert_allclose(q, q_pred, atol=0.05)
        assert q[0] > 1.0 > q[1] > q[2]


def test_sensitivities_are_zero_outside_the_measured_band(colour):
    wl, sens = sp.camera_sensitivities("Sigma SDMerill (NPL)")   # measured 400-680 nm
    assert np.all(sens[wl > 680] == 0) and np.all(sens[wl < 400] == 0)
    assert sens[:, 1].max() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="unknown camera"):
        sp.camera_sensitivities("Kodak DC50")
    assert "foliage" in sp.surface_names()
    assert sp.surface_reflectance("grey")[1] == pytest.approx(np.full(81, 0.3))


def test_without_the_extra_the_model_side_names_the_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "colour", None)   # import colour now fails
    monkeypatch.setitem(sys.modules, "pvlib", None)
    with pytest.raises(ImportError, match=r'pip install "sunangle\[spectral\]"'):
        sp.camera_names()
    with pytest.raises(ImportError, match=r'pip install "sunangle\[spectral\]"'):
        sp.daylight_spectra(30.0)
    assert sp.luminance_weights(np.eye(3)) == pytest.approx([0, 1, 0])   # numpy side works
