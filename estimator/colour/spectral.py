"""Daylight spectra, camera channels and the luminance of a lit/shadow pair.

K is a ratio of luminances, so the solver needs the ratio of *illuminance* (CIE Y) on
the lit and shadowed patches. Raw channels weight the spectrum with their own
sensitivities and the sun is yellower than the sky, so R, G and B see different
ratios; Y is approximated by the Y row of the inverse of the photo's XYZ->camera
matrix applied to black-subtracted raw means (inexact: no camera meets the Luther
condition; ``docs/daylight.md``). :func:`luminance_weights` to
:func:`channel_excess_ratios` need numpy only; the model side imports colour-science
and pvlib lazily (``pip install "sunangle[spectral]"``). Units: wavelengths [nm]
(default grid :data:`WAVELENGTHS_NM`), spectral irradiance [W m-2 nm-1], wavelength
the last axis of spectra, sensitivities (N, 3); trapezoidal integrals; Y in [lx].

References
----------
.. [1] CIE 15:2004, *Colorimetry*, 3rd ed. (1931 2-degree observer, illuminants, u'v').
.. [2] R. E. Bird and C. Riordan, "Simple solar spectral model for direct and diffuse
   irradiance on horizontal and tilted planes at the earth's surface for cloudless
   atmospheres", J. Climate Appl. Meteor. 25, 87-97 (1986),
   doi:10.1175/1520-0450(1986)025<0087:SSSMFD>2.0.CO;2 (SPCTRL2).
.. [3] Adobe, *Digital Negative (DNG) Specification* 1.6.0.0 (2021), chapter 6,
   "Mapping Camera Color Space to CIE XYZ Space".
.. [4] R. Luther, Z. techn. Physik 8, 540-558 (1927) (the Luther condition).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from typing import NamedTuple

import numpy as np

__all__ = ["WAVELENGTHS_NM", "LUMINOUS_EFFICACY_LM_W", "LUTHER_CAMERA", "CALIBRATION_ILLUMINANTS",
           "D55_XY", "DaylightSpectra", "ColorMatrixFit", "SpectralScene", "luminance_weights",
           "interpolate_color_matrix", "light_source_cct_k", "chromaticity_uv",
           "surface_chroma_duv", "channel_excess_ratios", "xy_to_xyz", "daylight_spectra",
           "camera_names", "camera_sensitivities", "surface_names", "surface_reflectance",
           "training_reflectances", "illuminant_spectrum", "tristimulus_XYZ", "illuminance_lux",
           "channel_responses", "fit_xyz_to_camera", "spectral_scene"]

#: Default grid, 380-780 nm every 5 nm (the ColorChecker's and cameras' range). [nm]
WAVELENGTHS_NM = np.arange(380.0, 781.0, 5.0)
WAVELENGTHS_NM.setflags(write=False)
#: Maximum luminous efficacy of photopic vision, CIE 15:2004. [lm W-1]
LUMINOUS_EFFICACY_LM_W = 683.0
#: Name of the ideal camera whose R, G, B are the CIE 1931 x-bar, y-bar, z-bar.
LUTHER_CAMERA = "CIE 1931 2 Degree Standard Observer"
#: Calibration illuminants of :func:`fit_xyz_to_camera` -> EXIF LightSource code
#: (the values of DNG CalibrationIlluminant1/2).
CALIBRATION_ILLUMINANTS = {"A": 17, "D50": 23, "D55": 20, "D65": 21, "D75": 22}
#: CIE D55 chromaticity (2-degree observer, CIE 15:2004 table T.3): close to sun
#: plus sky on a lit patch (xy 0.323-0.337, 0.335-0.347 over the clear-sky range).
D55_XY = (0.33242, 0.34743)
# EXIF LightSource -> CCT [K] as the DNG SDK's IlluminantToTemperature assigns
# them (fluorescent classes at their range midpoints): the DNG blends on these.
_LIGHT_SOURCE_CCT_K = {17: 2850.0, 3: 2850.0, 24: 3200.0, 23: 5000.0, 20: 5500.0, 1: 5500.0,
                       9: 5500.0, 4: 5500.0, 18: 5500.0, 21: 6500.0, 19: 6500.0, 10: 6500.0,
                       22: 7500.0, 11: 7500.0, 12: 6400.0, 13: 5050.0, 14: 4150.0, 2: 4150.0,
                       15: 3525.0, 16: 2925.0}
_INSTALL_HINT = 'this needs colour-science and pvlib: pip install "sunangle[spectral]"'
_COLORCHECKER = "BabelColor Average"
_CANON_5D2 = "Canon EOS 5D Mark II (rawtoaces)"


def _colour():
    try:
        import colour
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc
    return colour


def _pvlib():
    try:
        import pvlib
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc
    return pvlib


def _matrix3(name, m):
    arr = np.asarray(m, dtype=float)
    # LibRaw's rgb_xyz_matrix is 4x3; a 3-colour camera's 4th row is zero
    if arr.shape == (4, 3) and np.all(arr[3] == 0):
        arr = arr[:3]
    if arr.shape != (3, 3):
        raise ValueError(f"{name} must be 3x3 (rows camera R, G, B), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite entries")
    return arr


def _grid(wavelengths_nm):
    if wavelengths_nm is None:
        return WAVELENGTHS_NM
    wl = np.asarray(wavelengths_nm, dtype=float)
    if wl.ndim != 1 or wl.size < 2 or not np.all(np.isfinite(wl)) or np.any(np.diff(wl) <= 0):
        raise ValueError("wavelengths_nm must be a 1-D, finite, strictly increasing grid [nm]")
    if wl[0] < 360.0 or wl[-1] > 830.0:
        raise ValueError(f"wavelengths_nm must lie in the CIE 1931 range 360-830 nm, got "
                         f"{wl[0]:g}-{wl[-1]:g}")
    return wl


def _trapezoid_weights(wl):
    """q with sum(q * f) equal to the trapezoidal integral of f over `wl` [nm]."""
    d = np.diff(wl) / 2.0
    return np.concatenate([d, [0.0]]) + np.concatenate([[0.0], d])


def _spectral(name, arr, wl):
    a = np.asarray(arr, dtype=float)
    if a.shape[-1:] != wl.shape or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite with the {wl.size}-sample wavelength grid "
                         f"on its last axis, got shape {a.shape}")
    return a


def _sensitivities(arr, wl):
    s = np.asarray(arr, dtype=float)
    if s.shape != (wl.size, 3) or not np.all(np.isfinite(s)):
        raise ValueError(f"sensitivities must be a finite ({wl.size}, 3) array (columns "
                         f"R, G, B), got shape {s.shape}")
    return s


def _frozen(a):
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def xy_to_xyz(xy):
    """CIE XYZ with Y = 1 of a chromaticity (x, y)."""
    x, y = float(xy[0]), float(xy[1])
    return np.array([x / y, 1.0, (1.0 - x - y) / y])


# ===================================================== measurement side (numpy)
def luminance_weights(xyz_to_camera):
    """Weights ``w`` with ``Y = w . camera_rgb``: the Y row of the matrix's inverse.

    Parameters
    ----------
    xyz_to_camera : array_like, shape (3, 3)
        XYZ -> raw camera matrix, rows camera R, G, B (DNG ColorMatrix1/2, or
        LibRaw's ``rgb_xyz_matrix``, whose 4x3 form with a zero 4th row is accepted).

    Returns
    -------
    numpy.ndarray, shape (3,)
        For black-subtracted raw means, before any white balance. ``w . rgb`` is Y
        in the matrix's own units (a DNG matrix maps the D50 white with Y = 1 to a
        camera maximum of 1): deliberately not rescaled to sum to 1, and only
        ratios of Y within one photo mean anything. ValueError if the matrix is
        not 3x3, not finite, or singular (condition > 1e12).
    """
    m = _matrix3("xyz_to_camera", xyz_to_camera)
    if not np.linalg.cond(m) < 1e12:                 # NaN and inf fail too
        raise ValueError("xyz_to_camera is singular: no luminance weights can be derived")
    return np.linalg.solve(m.T, np.array([0.0, 1.0, 0.0]))  # Y = e_Y . inv(M) rgb


def light_source_cct_k(code):
    """CCT [K] the DNG SDK gives an EXIF LightSource code (17 A, 20 D55, 21 D65, 23
    D50, ...); None for unknown or "other" codes (a reader then uses calibration 1)."""
    return _LIGHT_SOURCE_CCT_K.get(int(code))


def interpolate_color_matrix(cm1, cm2, illum1_cct_k, illum2_cct_k, cct_k):
    """The XYZ->camera matrix at scene temperature `cct_k` [K], blended the DNG way.

    ColorMatrix1/2 `cm1`, `cm2` (3x3) were calibrated at `illum1_cct_k`,
    `illum2_cct_k` [K] (:func:`light_source_cct_k`; None or equal temperatures give
    `cm1` alone, as in the DNG SDK). Returns ``g CM_low + (1 - g) CM_high`` with
    ``g = (1/T - 1/T_high)/(1/T_low - 1/T_high)`` clamped to [0, 1]: linear in
    inverse temperature, each matrix alone outside the calibrated range (DNG
    specification 1.6, chapter 6).
    """
    m1, m2 = _matrix3("cm1", cm1), _matrix3("cm2", cm2)
    temps = [float(t) for t in (cct_k, illum1_cct_k, illum2_cct_k) if t is not None]
    if not all(math.isfinite(t) and t > 0 for t in temps):
        raise ValueError(f"temperatures must be positive [K], got {cct_k!r}, "
                         f"{illum1_cct_k!r}, {illum2_cct_k!r}")
    if len(temps) < 3 or illum1_cct_k == illum2_cct_k:
        return m1.copy()
    t, t1, t2 = temps
    (t_lo, m_lo), (t_hi, m_hi) = sorted([(t1, m1), (t2, m2)], key=lambda p: p[0])
    g = min(max((1.0 / t - 1.0 / t_hi) / (1.0 / t_lo - 1.0 / t_hi), 0.0), 1.0)
    return g * m_lo + (1.0 - g) * m_hi


def chromaticity_uv(xyz):
    """CIE 1976 u', v' (shape (..., 2)) of XYZ (shape (..., 3), any scale):
    ``u' = 4X/(X + 15Y + 3Z)``, ``v' = 9Y/(X + 15Y + 3Z)``, NaN for a denominator
    <= 0 (CIE 15:2004, section 8.1)."""
    x = np.asarray(xyz, dtype=float)
    den = x[..., 0] + 15.0 * x[..., 1] + 3.0 * x[..., 2]
    den = np.where(den > 0, den, np.nan)
    return np.stack([4.0 * x[..., 0] / den, 9.0 * x[..., 1] / den], axis=-1)


def surface_chroma_duv(camera_rgb, xyz_to_camera, reference_xy=D55_XY):
    """u'v' distance of a patch's colour, seen through the matrix, from a white.

    `camera_rgb` (..., 3) are black-subtracted raw means of the *lit* patch (its
    light is near daylight white, so the distance is mostly the surface's colour),
    `xyz_to_camera` the photo's matrix, `reference_xy` the white (CIE 1931 xy,
    default D55). Returns ``|u'v'(inv(M) rgb) - u'v'(white)|``: below 0.01 for greys
    in sunlight, 0.04-0.19 on the ColorChecker colours (``docs/daylight.md``
    thresholds it for the coloured-surface rule).
    """
    m = _matrix3("xyz_to_camera", xyz_to_camera)
    xyz = np.asarray(camera_rgb, dtype=float) @ np.linalg.inv(m).T
    d = chromaticity_uv(xyz) - chromaticity_uv(xy_to_xyz(reference_xy))
    out = np.hypot(d[..., 0], d[..., 1])
    return float(out) if out.ndim == 0 else out


def channel_excess_ratios(xyz_to_camera, direct_xyz, sky_xyz):
    """Per-channel ratio excess of a neutral surface, as the 3x3 matrix predicts it.

    Under ``direct + b sky`` (lit) and ``sky`` (shadow), ``b = V_lit/V_shadow``,
    every channel obeys ``ratio_c - b = q_c (ratio_Y - b)``: ``q_c`` depends on the
    colours of sun and sky only, not on the sun's strength.

    Given the photo's `xyz_to_camera` and the XYZ (..., 3) of the direct and of
    the diffuse irradiance (any common scale), returns (..., 3)
    ``q_c = [(M D)_c / (M S)_c] / (D_Y / S_Y)``: above 1 for red, below 1 for blue
    in daylight; exact for a Luther camera, within about 0.05 of the spectral value
    on real ones (``docs/daylight.md``).
    """
    m = _matrix3("xyz_to_camera", xyz_to_camera)
    d, s = np.asarray(direct_xyz, dtype=float), np.asarray(sky_xyz, dtype=float)
    return (d @ m.T) / (s @ m.T) / (d[..., 1:2] / s[..., 1:2])


# ===================================================== model side (lazy imports)
class DaylightSpectra(NamedTuple):
    """Clear-sky irradiance on a horizontal surface: the grid [nm], the direct
    (DNI * cos(zenith)) and the diffuse (whole sky, circumsolar part included)
    spectra [W m-2 nm-1], shape (..., N)."""

    wavelengths_nm: np.ndarray
    direct_w_m2_nm: np.ndarray
    diffuse_w_m2_nm: np.ndarray


def daylight_spectra(sun_zenith_deg, *, aerosol_turbidity_500nm=0.1, precipitable_water_cm=1.42,
                     ozone_atm_cm=0.31, surface_pressure_pa=101325.0, ground_albedo=0.2,
                     day_of_year=172, angstrom_alpha=1.14, wavelengths_nm=None):
    """Direct and diffuse clear-sky spectra on a horizontal surface (SPCTRL2).

    Parameters
    ----------
    sun_zenith_deg : float or array_like
        Apparent solar zenith, 0 <= z < 90 [deg]; an array gives a leading axis.
    aerosol_turbidity_500nm : float, optional
        Aerosol optical depth at 500 nm (0.05 very clean, 0.1 clear, 0.5 hazy).
    precipitable_water_cm, ozone_atm_cm, surface_pressure_pa : float, optional
        Column water vapour [cm], ozone [atm-cm] (0.31 = 310 DU; the Chappuis band,
        500-700 nm), surface pressure [Pa].
    ground_albedo, day_of_year, angstrom_alpha : optional
        Albedo of the sky-ground reflection term; day of year (Earth-Sun distance,
        a common scale); Angstrom exponent of the aerosol (1.14 rural).
    wavelengths_nm : array_like, optional
        Output grid [nm]; SPCTRL2's own (10 nm, 20-25 nm between 570 and 690 nm)
        is interpolated linearly.

    Returns
    -------
    DaylightSpectra
        ``(wavelengths_nm, direct_w_m2_nm, diffuse_w_m2_nm)`` [nm], [W m-2 nm-1].
        Air mass by Kasten (1966) as in Bird & Riordan (1986); ImportError without pvlib.
    """
    pvlib = _pvlib()
    wl = _grid(wavelengths_nm)
    z = np.asarray(sun_zenith_deg, dtype=float)
    if not (np.all((z >= 0) & (z < 90)) and aerosol_turbidity_500nm > 0):  # NaN fails
        raise ValueError(f"need 0 <= sun_zenith_deg < 90 and aerosol_turbidity_500nm > 0, got "
                         f"{sun_zenith_deg!r}, {aerosol_turbidity_500nm!r}")
    z1 = np.atleast_1d(z)
    sp = pvlib.spectrum.spectrl2(
        apparent_zenith=z1, aoi=z1, surface_tilt=0.0, ground_albedo=ground_albedo,
        surface_pressure=surface_pressure_pa,
        relative_airmass=pvlib.atmosphere.get_relative_airmass(z1, model="kasten1966"),
        precipitable_water=precipitable_water_cm, ozone=ozone_atm_cm,
        aerosol_turbidity_500nm=aerosol_turbidity_500nm, dayofyear=day_of_year,
        alpha=angstrom_alpha)
    src = np.asarray(sp["wavelength"], dtype=float)
    direct, diffuse = (np.stack([np.interp(wl, src, col) for col in
                                 np.asarray(sp[k], dtype=float).reshape(src.size, -1).T])
                       for k in ("dni", "dhi"))
    direct = direct * np.cos(np.radians(z1))[:, None]
    if z.ndim == 0:
        direct, diffuse = direct[0], diffuse[0]
    return DaylightSpectra(wl.copy(), direct, diffuse)


@functools.lru_cache(maxsize=None)
def _cmfs_on(grid):
    cmfs = _colour().MSDS_CMFS[LUTHER_CAMERA]
    return np.stack([np.interp(grid, cmfs.wavelengths, v)
                     for v in np.asarray(cmfs.values, dtype=float).T], axis=1)


def _cmfs(wl):
    return _cmfs_on(tuple(wl.tolist())).copy()


def camera_names():
    """Real cameras of colour-science: ``MSDS_CAMERA_SENSITIVITIES`` (NPL data of a
    Nikon D5100 and a Sigma SD Merrill, a Foveon sensor) and the Canon EOS 5D Mark II
    of its rawtoaces data. :data:`LUTHER_CAMERA` is accepted too (the ideal)."""
    return [*_colour().MSDS_CAMERA_SENSITIVITIES.keys(), _CANON_5D2]


@functools.lru_cache(maxsize=None)
def _camera_on(name, grid):
    colour = _colour()
    if name == LUTHER_CAMERA:
        return _cmfs_on(grid)
    if name == _CANON_5D2:
        from colour.characterisation.aces_it import ROOT_RESOURCES_RAWTOACES
        sds = colour.io.read_sds_from_csv_file(os.path.join(
            ROOT_RESOURCES_RAWTOACES, "CANON_EOS_5DMark_II_RGB_Sensitivities.csv"))
        src = np.asarray(sds["R"].wavelengths, dtype=float)
        vals = np.stack([np.asarray(sds[c].values, dtype=float) for c in "RGB"], axis=1)
    elif name in colour.MSDS_CAMERA_SENSITIVITIES:
        msds = colour.MSDS_CAMERA_SENSITIVITIES[name]
        src, vals = np.asarray(msds.wavelengths, float), np.asarray(msds.values, float)
    else:
        raise ValueError(f"unknown camera {name!r}; known: {', '.join(camera_names())} and "
                         f"{LUTHER_CAMERA!r}")
    # zero outside the measured band, not colour's constant extrapolation: the
    # Sigma data stop at 680 nm and a flat tail would be a fake IR response
    out = np.stack([np.interp(grid, src, v, left=0.0, right=0.0) for v in vals.T], axis=1)
    return np.clip(out, 0.0, None) / out[:, 1].max()


def camera_sensitivities(name="Nikon 5100 (NPL)", *, wavelengths_nm=None):
    """``(wavelengths_nm, sensitivities)`` of a camera of :func:`camera_names` or of
    :data:`LUTHER_CAMERA` on the grid [nm]: (N, 3) relative R, G, B [unitless], green
    peak 1, zero outside the measured band (the Luther camera: x-bar, y-bar, z-bar)."""
    wl = _grid(wavelengths_nm)
    return wl.copy(), _camera_on(str(name), tuple(wl.tolist())).copy()


def surface_names():
    """Names :func:`surface_reflectance` accepts: ``'grey'`` and the 24 ColorChecker
    patches (``'dark skin'``, ``'foliage'``, ``'red'``, ``'green'``, ``'blue'``, ...)."""
    return ["grey", *_colour().SDS_COLOURCHECKERS[_COLORCHECKER].keys()]


def surface_reflectance(name, *, wavelengths_nm=None):
    """``(wavelengths_nm, reflectance)`` of ``'grey'`` (flat 0.3) or of a ColorChecker
    patch (BabelColor average spectra, :func:`surface_names`), on the grid [nm];
    the reflectance factor is unitless, shape (N,)."""
    wl = _grid(wavelengths_nm)
    if name == "grey":
        return wl.copy(), np.full(wl.shape, 0.3)
    cc = _colour().SDS_COLOURCHECKERS[_COLORCHECKER]
    if name not in cc:
        raise ValueError(f"unknown surface {name!r}; known: {', '.join(surface_names())}")
    return wl.copy(), np.interp(wl, cc[name].wavelengths, np.asarray(cc[name].values, float))


def training_reflectances(name="colorchecker", *, wavelengths_nm=None):
    """``(wavelengths_nm, reflectances (M, N), names)`` of a reflectance set.

    ``'colorchecker'``: the 24 ColorChecker patches; ``'rawtoaces190'``: the 190
    training patches of rawtoaces shipped in colour-science (a wider gamut of real
    surfaces). Reflectances are clipped at 0.
    """
    wl = _grid(wavelengths_nm)
    if name == "colorchecker":
        cc = _colour().SDS_COLOURCHECKERS[_COLORCHECKER]
        names = list(cc.keys())
        refl = np.stack([np.interp(wl, cc[n].wavelengths, np.asarray(cc[n].values, float))
                         for n in names])
    elif name == "rawtoaces190":
        msds = _colour().characterisation.read_training_data_rawtoaces_v1()
        names = list(msds.labels)
        refl = np.stack([np.interp(wl, msds.wavelengths, v)
                         for v in np.asarray(msds.values, dtype=float).T])
    else:
        raise ValueError(f"unknown reflectance set {name!r}; known: colorchecker, rawtoaces190")
    return wl.copy(), np.clip(refl, 0.0, None), names


def illuminant_spectrum(name, *, wavelengths_nm=None):
    """Relative spectral power (100 at 560 nm) of a CIE illuminant of
    :data:`CALIBRATION_ILLUMINANTS`, on the grid (CIE 15:2004 tables T.1, T.2)."""
    wl = _grid(wavelengths_nm)
    if name not in CALIBRATION_ILLUMINANTS:
        raise ValueError(f"unknown illuminant {name!r}; known: {', '.join(CALIBRATION_ILLUMINANTS)}")
    sd = _colour().SDS_ILLUMINANTS[name]
    return np.interp(wl, sd.wavelengths, np.asarray(sd.values, dtype=float))


def tristimulus_XYZ(spectrum, *, wavelengths_nm=None):
    """CIE 1931 XYZ, ``683 lm/W * integral(cmf * E) dlambda``, shape (..., 3), of a
    spectrum (..., N): Y is the illuminance [lx] of an irradiance [W m-2 nm-1] (the
    luminance [cd m-2] of a radiance [W m-2 sr-1 nm-1]). CIE 15:2004, section 7."""
    wl = _grid(wavelengths_nm)
    e = _spectral("spectrum", spectrum, wl)
    return LUMINOUS_EFFICACY_LM_W * (e * _trapezoid_weights(wl)) @ _cmfs(wl)


def illuminance_lux(spectrum, *, wavelengths_nm=None):
    """Illuminance [lx] of a spectral irradiance [W m-2 nm-1] (Y of :func:`tristimulus_XYZ`)."""
    y = tristimulus_XYZ(spectrum, wavelengths_nm=wavelengths_nm)[..., 1]
    return float(y) if y.ndim == 0 else y


def channel_responses(spectrum, reflectance, sensitivities, *, wavelengths_nm=None):
    """Raw signals ``integral(S_c * rho * E) dlambda``, shape (..., 3), of a Lambertian
    surface: irradiance `spectrum` [W m-2 nm-1] and `reflectance` broadcast on their
    leading axes, `sensitivities` (N, 3). Relative units: the Lambertian 1/pi, the
    exposure and the gain are common to a photo's patches and cancel in ratios."""
    wl = _grid(wavelengths_nm)
    e = _spectral("spectrum", spectrum, wl)
    rho = _spectral("reflectance", reflectance, wl)
    return (rho * e * _trapezoid_weights(wl)) @ _sensitivities(sensitivities, wl)


class ColorMatrixFit(NamedTuple):
    """A fitted XYZ->camera matrix (rows camera R, G, B; scaled as the DNG SDK's
    NormalizeColorMatrix: the D50 white with Y = 1 maps to a camera maximum of 1),
    its calibration illuminant, that illuminant's EXIF LightSource code (the DNG
    CalibrationIlluminant value) and the training patches' RMS XYZ residual
    (white Y = 1)."""

    xyz_to_camera: np.ndarray
    illuminant: str
    light_source: int
    rms_xyz_error: float


def fit_xyz_to_camera(sensitivities, *, illuminant="D65", training="colorchecker", space="xyz",
                      white_preserving=True, wavelengths_nm=None):
    """Least-squares 3x3 XYZ->camera matrix of a camera, as a DNG would carry it.

    Parameters
    ----------
    sensitivities : array_like, shape (N, 3)
        Camera R, G, B sensitivities on the grid.
    illuminant : str, optional
        Calibration illuminant, a key of :data:`CALIBRATION_ILLUMINANTS` (DNG
        converters usually write A as ColorMatrix1, D65 as ColorMatrix2).
    training : str or array_like, optional
        A :func:`training_reflectances` set, or an (M, N) array.
    space : {'xyz', 'camera'}, optional
        Minimise residuals in XYZ (fit camera->XYZ, the direction Y is taken in,
        then invert) or in camera values (fit XYZ->camera directly).
    white_preserving : bool, optional
        Map the perfect white under the illuminant exactly. `wavelengths_nm`: grid.

    Returns
    -------
    ColorMatrixFit
        Adobe's profiling is not public; this is the textbook linear fit (white
        preserving as in Finlayson & Drew, J. Electron. Imaging 6, 484 (1997)). The
        scale changes no ratio. For the Luther camera the fit is the identity.
    """
    wl = _grid(wavelengths_nm)
    s = _sensitivities(sensitivities, wl)
    if space not in ("xyz", "camera"):
        raise ValueError("space must be 'xyz' or 'camera'")
    refl = (training_reflectances(training, wavelengths_nm=wl)[1] if isinstance(training, str)
            else _spectral("training", training, wl))
    if refl.ndim != 2 or refl.shape[0] < 3:
        raise ValueError("training needs at least 3 reflectance spectra, shape (M, N)")
    light = illuminant_spectrum(illuminant, wavelengths_nm=wl) * _trapezoid_weights(wl)
    cmfs = _cmfs(wl)
    norm = light @ cmfs[:, 1]                       # white Y = 1
    xyz, cam = (refl * light) @ cmfs / norm, (refl * light) @ s / norm
    w_xyz, w_cam = light @ cmfs / norm, light @ s / norm
    src, dst, w_src, w_dst = ((cam, xyz, w_cam, w_xyz) if space == "xyz"
                              else (xyz, cam, w_xyz, w_cam))
    b = np.linalg.lstsq(src, dst, rcond=None)[0]    # dst ~ src @ b
    if white_preserving:                            # Lagrange: w_src @ b == w_dst
        g_inv_c = np.linalg.solve(src.T @ src, w_src)
        b = b + np.outer(g_inv_c, w_dst - w_src @ b) / (w_src @ g_inv_c)
    m = np.linalg.inv(b.T) if space == "xyz" else b.T
    rms = float(np.sqrt(np.mean((xyz - np.linalg.solve(m, cam.T).T) ** 2)))
    d50 = xy_to_xyz(_colour().CCS_ILLUMINANTS[LUTHER_CAMERA]["D50"])
    return ColorMatrixFit(m / np.max(m @ d50), illuminant, CALIBRATION_ILLUMINANTS[illuminant],
                          rms)


# ------------------------------------------------------------------- scenes
@dataclasses.dataclass(frozen=True, eq=False)
class SpectralScene:
    """A sunlit and a shadowed patch of one horizontal surface, rendered spectrally.

    The lit patch receives ``direct + sky_view_lit * diffuse``, the shadowed one
    ``sky_view_shadow * diffuse`` (one sky spectrum: the occluder's reflections and
    the part of the sky it hides are not modelled).

    Attributes
    ----------
    illuminance_ratio : float
        **The truth the solver needs**: ``E_lit/E_shadow`` in illuminance.
    reflected_luminance_ratio : float
        Ratio of the Y of the *reflected* light, what a Luther camera measures: the
        truth on a flat surface; on a coloured one the surface weights the part of
        the spectrum where sun and sky differ (red reads high, blue low).
    camera_luminance_ratio : float
        The camera's way, ``w.lit_rgb / w.shadow_rgb`` (``w`` = `luminance_weights`
        of `xyz_to_camera`): approximates the reflected ratio (3x3 error).
    lit_rgb, shadow_rgb, channel_ratios : numpy.ndarray, shape (3,)
        Raw responses [relative] and their ratios (R > G > B in daylight).
    direct_w_m2_nm, diffuse_w_m2_nm : numpy.ndarray, shape (N,)
        Direct irradiance as rendered, open-sky diffuse irradiance [W m-2 nm-1].
    direct_scale : float
        Factor on SPCTRL2's direct spectrum: the sun's luminance x solid angle x
        incidence cosine, which the solver inverts (1: the model's sun).
    lit_illuminance_lux, shadow_illuminance_lux, surface_duv : float
        Illuminance on the patches [lx]; the lit patch's u'v' distance from D55.
    """

    sun_zenith_deg: float
    camera: str
    surface: str
    wavelengths_nm: np.ndarray
    direct_w_m2_nm: np.ndarray
    diffuse_w_m2_nm: np.ndarray
    reflectance: np.ndarray
    direct_scale: float
    sky_view_lit: float
    sky_view_shadow: float
    lit_illuminance_lux: float
    shadow_illuminance_lux: float
    illuminance_ratio: float
    reflected_luminance_ratio: float
    lit_rgb: np.ndarray
    shadow_rgb: np.ndarray
    channel_ratios: np.ndarray
    xyz_to_camera: np.ndarray
    calibration_illuminant: str
    luminance_weights: np.ndarray
    camera_luminance_ratio: float
    surface_duv: float

    @property
    def no_sun_ratio(self):
        """The ratio without sun, ``sky_view_lit / sky_view_shadow`` [unitless]."""
        return self.sky_view_lit / self.sky_view_shadow

    def solid_angle_error(self, ratio):
        """Relative solid-angle error of taking `ratio` for the illuminance ratio:
        ``(ratio - b)/(illuminance_ratio - b) - 1`` (the solid angle goes as ``r - b``,
        ``b`` the no-sun ratio); independent of the direct scale for the camera's way."""
        b = self.no_sun_ratio
        return (np.asarray(ratio, dtype=float) - b) / (self.illuminance_ratio - b) - 1.0


def _scene_inputs(camera, surface, wl):
    cam = ((camera, camera_sensitivities(camera, wavelengths_nm=wl)[1]) if isinstance(camera, str)
           else ("custom", _sensitivities(camera, wl)))
    surf = ((surface, surface_reflectance(surface, wavelengths_nm=wl)[1])
            if isinstance(surface, str) else ("custom", _spectral("surface", surface, wl)))
    if surf[1].ndim != 1:
        raise ValueError("surface must be one reflectance spectrum, shape (N,)")
    return cam, surf


def _direct_scale(illuminance_ratio, direct_scale, v_lit, v_shadow, y_direct, y_sky):
    if illuminance_ratio is not None and direct_scale is not None:
        raise ValueError("give illuminance_ratio or direct_scale, not both")
    if illuminance_ratio is None:
        scale = 1.0 if direct_scale is None else float(direct_scale)
        if not (math.isfinite(scale) and scale >= 0):
            raise ValueError(f"direct_scale must be >= 0, got {direct_scale!r}")
        return scale
    r, b = float(illuminance_ratio), v_lit / v_shadow
    if not (math.isfinite(r) and r > b):
        raise ValueError(f"illuminance_ratio must exceed the no-sun ratio {b:g}, got {r!r}")
    return (r * v_shadow - v_lit) * y_sky / y_direct  # (s Y_dir + V_l Y_sky)/(V_s Y_sky) = r


def spectral_scene(sun_zenith_deg, camera="Nikon 5100 (NPL)", surface="grey", *,
                   illuminance_ratio=None, direct_scale=None, sky_view_lit=1.0,
                   sky_view_shadow=1.0, calibration_illuminant="D65", xyz_to_camera=None,
                   wavelengths_nm=None, **atmosphere):
    """Render a lit/shadow pair with clear-sky spectra, a camera and a surface.

    Parameters
    ----------
    sun_zenith_deg : float
        Solar zenith, 0 <= z < 90 [deg]; the surface is horizontal.
    camera, surface : str or array_like, optional
        A :func:`camera_names` entry, :data:`LUTHER_CAMERA` or (N, 3) sensitivities;
        a :func:`surface_names` entry or an (N,) reflectance.
    illuminance_ratio : float, optional
        Scale the direct spectrum (its shape unchanged) so that ``E_lit/E_shadow``
        in illuminance is exactly this (> the no-sun ratio); for a chosen solid
        angle and K, take r from the solver's forward formula. Or `direct_scale`,
        the factor on SPCTRL2's direct spectrum (default 1); not both.
    sky_view_lit, sky_view_shadow : float, optional
        Sky view factors in (0, 1].
    calibration_illuminant, xyz_to_camera : optional
        Illuminant of the fitted colour matrix (``'D65'``, as ColorMatrix2), or a
        given XYZ->camera matrix instead of the fit.
    wavelengths_nm : array_like, optional
        Grid [nm], default :data:`WAVELENGTHS_NM`.
    **atmosphere
        Passed to :func:`daylight_spectra` (``aerosol_turbidity_500nm``, ...).

    Returns
    -------
    SpectralScene
    """
    wl = _grid(wavelengths_nm)
    for nm, v in (("sky_view_lit", sky_view_lit), ("sky_view_shadow", sky_view_shadow)):
        if not (math.isfinite(v) and 0 < v <= 1):
            raise ValueError(f"{nm} must be in (0, 1], got {v!r}")
    (cam_name, sens), (surf_name, rho) = _scene_inputs(camera, surface, wl)
    day = daylight_spectra(float(sun_zenith_deg), wavelengths_nm=wl, **atmosphere)
    lux = functools.partial(illuminance_lux, wavelengths_nm=wl)
    scale = _direct_scale(illuminance_ratio, direct_scale, sky_view_lit, sky_view_shadow,
                          lux(day.direct_w_m2_nm), lux(day.diffuse_w_m2_nm))
    direct = scale * day.direct_w_m2_nm
    e_lit = direct + sky_view_lit * day.diffuse_w_m2_nm
    e_shadow = sky_view_shadow * day.diffuse_w_m2_nm
    lit = channel_responses(e_lit, rho, sens, wavelengths_nm=wl)
    shadow = channel_responses(e_shadow, rho, sens, wavelengths_nm=wl)
    if xyz_to_camera is None:
        fit = fit_xyz_to_camera(sens, illuminant=calibration_illuminant, wavelengths_nm=wl)
        matrix, calib = fit.xyz_to_camera, fit.illuminant
    else:
        matrix, calib = _matrix3("xyz_to_camera", xyz_to_camera), "given"
    w = luminance_weights(matrix)
    return SpectralScene(
        sun_zenith_deg=float(sun_zenith_deg), camera=cam_name, surface=surf_name,
        wavelengths_nm=_frozen(wl), direct_w_m2_nm=_frozen(direct),
        diffuse_w_m2_nm=_frozen(day.diffuse_w_m2_nm), reflectance=_frozen(rho),
        direct_scale=float(scale), sky_view_lit=float(sky_view_lit),
        sky_view_shadow=float(sky_view_shadow), lit_illuminance_lux=lux(e_lit),
        shadow_illuminance_lux=lux(e_shadow), illuminance_ratio=lux(e_lit) / lux(e_shadow),
        reflected_luminance_ratio=lux(rho * e_lit) / lux(rho * e_shadow),
        lit_rgb=_frozen(lit), shadow_rgb=_frozen(shadow), channel_ratios=_frozen(lit / shadow),
        xyz_to_camera=_frozen(matrix), calibration_illuminant=calib,
        luminance_weights=_frozen(w), camera_luminance_ratio=float((w @ lit) / (w @ shadow)),
        surface_duv=surface_chroma_duv(lit, matrix))
