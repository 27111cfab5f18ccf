"""Radiometry of the seed exercises, and the sun solid-angle solver.

Pure functions, SI units, angles in radians. Scalars or numpy arrays in,
the same shape out (numpy scalars come back as Python floats where the
inputs were scalars).

References
----------
.. [1] M. Levoy, "Radiometry", Stanford CS 178 lecture notes (2012): the
   sun/sky ratio exercise with K = 300,000.
.. [2] J. R. Howell, M. P. Menguc, R. Siegel, *Thermal Radiation Heat
   Transfer*, 6th ed., CRC Press, 2015, doi:10.1201/b18835, ch. 2 and
   app. C (solid angles, configuration factors).
.. [3] A. Ryer, *Light Measurement Handbook*, International Light, 1997
   (inverse-square-cosine law, Lambertian sources).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InputValueError, NoSunSignalError

__all__ = [
    "sphere_solid_angle",
    "cap_solid_angle",
    "cap_half_angle",
    "zone_solid_angle",
    "lune_solid_angle",
    "plane_solid_angle",
    "sphere_apparent_solid_angle",
    "solid_angle_from_angular_diameter",
    "angular_diameter_from_solid_angle",
    "flux_isotropic",
    "flux_cosine_power",
    "flux_trapezoid",
    "irradiance_point_light",
    "disk_projected_solid_angle",
    "irradiance_uniform_source",
    "lambertian_exitance",
    "lambertian_flux",
    "sun_solid_angle",
    "ratio_from_solid_angle",
    "luminance_ratio_from",
    "solid_angle_interval",
    "no_signal_ratio",
    "shadow_depth_stops",
    "sun_share_of_lit",
    "luminance_ratio_interval",
]


# --------------------------------------------------------------- validation
def _as_float(name, value, *, minimum=None, maximum=None, inclusive_min=True,
              inclusive_max=True):
    """Return `value` as float array; raise InputValueError naming it when bad."""
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise InputValueError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None:
        bad = arr < minimum if inclusive_min else arr <= minimum
        if np.any(bad):
            op = ">=" if inclusive_min else ">"
            raise InputValueError(f"{name} must be {op} {minimum:g}, got {_fmt(value)}")
    if maximum is not None:
        bad = arr > maximum if inclusive_max else arr >= maximum
        if np.any(bad):
            op = "<=" if inclusive_max else "<"
            raise InputValueError(f"{name} must be {op} {maximum:g}, got {_fmt(value)}")
    return arr


def _fmt(value):
    arr = np.asarray(value, dtype=float)
    return f"{float(arr):.6g}" if arr.ndim == 0 else f"{arr!r}"


def _out(x):
    """Return a Python float for 0-d results, the array otherwise."""
    x = np.asarray(x, dtype=float)
    return float(x) if x.ndim == 0 else x


# ------------------------------------------------------------ solid angles
def sphere_solid_angle():
    """Solid angle of the whole sphere, 4*pi. [sr]"""
    return 4.0 * math.pi


def cap_solid_angle(half_angle_rad):
    """Solid angle of a spherical cap of half-angle theta0 [2]_.

    ``Omega = 2*pi*(1 - cos(theta0))``; 2*pi at pi/2, 4*pi at pi. [sr]
    """
    t = _as_float("cap half-angle", half_angle_rad, minimum=0.0, maximum=math.pi)
    # 2*pi*(1 - cos t) = 4*pi*sin^2(t/2): the second form keeps precision for tiny t.
    return _out(4.0 * math.pi * np.sin(t / 2.0) ** 2)


def cap_half_angle(solid_angle_sr):
    """Half-angle of the cap with the given solid angle: arccos(1 - Omega/(2*pi)). [rad]"""
    om = _as_float("solid angle", solid_angle_sr, minimum=0.0, maximum=4.0 * math.pi)
    return _out(2.0 * np.arcsin(np.sqrt(om / (4.0 * math.pi))))


def zone_solid_angle(theta0_rad, theta1_rad):
    """Solid angle of the zone between polar angles theta0 < theta1: 2*pi*(cos t0 - cos t1). [sr]"""
    t0 = _as_float("zone start angle", theta0_rad, minimum=0.0, maximum=math.pi)
    t1 = _as_float("zone end angle", theta1_rad, minimum=0.0, maximum=math.pi)
    if np.any(t1 < t0):
        raise InputValueError(
            f"zone end angle must be >= start angle, got {_fmt(theta0_rad)} > {_fmt(theta1_rad)}")
    return _out(2.0 * math.pi * (np.cos(t0) - np.cos(t1)))


def lune_solid_angle(azimuth_width_rad):
    """Solid angle of a lune (wedge between two meridians) of azimuth width phi0: 2*phi0. [sr]"""
    p = _as_float("lune azimuth width", azimuth_width_rad, minimum=0.0, maximum=2.0 * math.pi)
    return _out(2.0 * p)


def plane_solid_angle():
    """Solid angle of an infinite plane seen from a point off it: 2*pi. [sr]"""
    return 2.0 * math.pi


def sphere_apparent_solid_angle(radius_m, distance_m):
    """Solid angle of a sphere of radius R seen from its centre's distance D >= R.

    ``Omega = 2*pi*(1 - sqrt(1 - R^2/D^2))`` [2]_. [sr]
    """
    r = _as_float("sphere radius", radius_m, minimum=0.0)
    d = _as_float("distance", distance_m, minimum=0.0, inclusive_min=False)
    if np.any(r > d):
        raise InputValueError(
            f"distance must be >= sphere radius (viewpoint outside the sphere), "
            f"got R={_fmt(radius_m)}, D={_fmt(distance_m)}")
    s2 = (r / d) ** 2
    # 1 - sqrt(1 - s2) = s2 / (1 + sqrt(1 - s2)): no cancellation for small spheres.
    return _out(2.0 * math.pi * s2 / (1.0 + np.sqrt(1.0 - s2)))


def solid_angle_from_angular_diameter(diameter_rad):
    """Solid angle of a disk of the given angular diameter (cap of half that angle). [sr]"""
    d = _as_float("angular diameter", diameter_rad, minimum=0.0, maximum=2.0 * math.pi)
    return cap_solid_angle(d / 2.0)


def angular_diameter_from_solid_angle(solid_angle_sr):
    """Angular diameter 2*arccos(1 - Omega/(2*pi)) of a cap of the given solid angle. [rad]"""
    return _out(2.0 * np.asarray(cap_half_angle(solid_angle_sr)))


# ------------------------------------------------------------ point lights
def flux_isotropic(intensity_w_sr):
    """Flux of an isotropic point source, 4*pi*I. [W] (or lm for cd)"""
    i = _as_float("intensity", intensity_w_sr, minimum=0.0)
    return _out(4.0 * math.pi * i)


def flux_cosine_power(peak_intensity_w_sr, exponent):
    """Flux of ``I(theta) = I0 * max(0, cos theta)^s``: 2*pi*I0/(s + 1). [W]"""
    i0 = _as_float("peak intensity", peak_intensity_w_sr, minimum=0.0)
    s = _as_float("cosine exponent", exponent, minimum=0.0)
    return _out(2.0 * math.pi * i0 / (s + 1.0))


def flux_trapezoid(peak_intensity_w_sr, inner_rad, outer_rad):
    """Flux of the trapezoid profile: I0 out to alpha, then linear to 0 at beta.

    ``Phi = 2*pi*I0*(1 - (sin(beta) - sin(alpha)) / (beta - alpha))`` for
    0 <= alpha < beta <= pi. [W]
    """
    i0 = _as_float("peak intensity", peak_intensity_w_sr, minimum=0.0)
    a = _as_float("inner angle", inner_rad, minimum=0.0, maximum=math.pi)
    b = _as_float("outer angle", outer_rad, minimum=0.0, maximum=math.pi)
    if np.any(b <= a):
        raise InputValueError(
            f"outer angle must be > inner angle, got alpha={_fmt(inner_rad)}, beta={_fmt(outer_rad)}")
    return _out(2.0 * math.pi * i0 * (1.0 - (np.sin(b) - np.sin(a)) / (b - a)))


def irradiance_point_light(intensity_w_sr, height_m, angle_rad):
    """Irradiance on a plane from a point light at height h, seen at angle theta to the normal.

    ``E = I * cos(theta)^3 / h^2`` (inverse square times cosine, with the
    distance h/cos(theta)) [3]_. [W m^-2]
    """
    i = _as_float("intensity", intensity_w_sr, minimum=0.0)
    h = _as_float("height", height_m, minimum=0.0, inclusive_min=False)
    t = _as_float("angle to the normal", angle_rad, minimum=0.0, maximum=math.pi / 2)
    return _out(i * np.cos(t) ** 3 / h**2)


# ------------------------------------------------------------- area lights
def disk_projected_solid_angle(radius_m, distance_m):
    """Projected solid angle of a disk of radius r seen on its axis from distance h.

    ``pi * r^2 / (r^2 + h^2)`` (the disk-to-point configuration factor times pi) [2]_. [sr]
    """
    r = _as_float("disk radius", radius_m, minimum=0.0)
    h = _as_float("distance", distance_m, minimum=0.0)
    if np.any((r == 0) & (h == 0)):
        raise InputValueError("disk radius and distance cannot both be 0")
    return _out(math.pi * r**2 / (r**2 + h**2))


def irradiance_uniform_source(radiance, projected_solid_angle_sr):
    """Irradiance from a uniform Lambertian source: E = L * projected solid angle. [W m^-2]"""
    L = _as_float("radiance", radiance, minimum=0.0)
    w = _as_float("projected solid angle", projected_solid_angle_sr, minimum=0.0, maximum=math.pi)
    return _out(L * w)


def lambertian_exitance(radiance):
    """Radiosity (exitance) of a Lambertian surface of radiance L: B = pi*L. [W m^-2]"""
    return _out(math.pi * _as_float("radiance", radiance, minimum=0.0))


def lambertian_flux(area_m2, radiance):
    """Flux of a uniform Lambertian emitter of area A: Phi = pi*A*L. [W]"""
    a = _as_float("area", area_m2, minimum=0.0)
    return _out(math.pi * a * _as_float("radiance", radiance, minimum=0.0))


# ------------------------------------------------------------- the solver
def _scene(luminance_ratio, incidence_rad, sky_view_lit, sky_view_shadow):
    k = _as_float("sun/sky luminance ratio", luminance_ratio, minimum=0.0, inclusive_min=False)
    t = _as_float("sun incidence angle", incidence_rad, minimum=0.0)
    if np.any(t >= math.pi / 2):
        raise InputValueError(
            f"sun incidence angle must be < 90 deg (sun above the surface), "
            f"got {np.degrees(np.max(t)):.4g} deg")
    vl = _as_float("sky view factor of the lit patch", sky_view_lit, minimum=0.0, maximum=1.0)
    vs = _as_float("sky view factor of the shadow patch", sky_view_shadow, minimum=0.0,
                   maximum=1.0, inclusive_min=False)
    return k, t, vl, vs


def no_signal_ratio(sky_view_lit=1.0, sky_view_shadow=1.0):
    """Ratio V_lit / V_shadow that a scene with no sun would show. [unitless]"""
    _, _, vl, vs = _scene(1.0, 0.0, sky_view_lit, sky_view_shadow)
    return _out(vl / vs)


def sun_solid_angle(ratio, luminance_ratio, incidence_rad=0.0, sky_view_lit=1.0,
                    sky_view_shadow=1.0):
    """Solid angle of the sun from the lit/shadow irradiance ratio.

    ``Omega = pi * (r*V_shadow - V_lit) / (K * cos(theta_i))`` (docs/physics.md; with
    ``r = (K*Omega*cos(theta_i) + pi*V_lit) / (pi*V_shadow)``). Textbook case
    r = 5, K = 300000, zenith sun, open sky: 4*pi/300000 = 4.19e-5 sr [1]_.

    Parameters
    ----------
    ratio : float or ndarray
        Lit/shadow irradiance ratio r = E_lit / E_shadow. [unitless]
    luminance_ratio : float or ndarray
        Sun/sky luminance ratio K = L_sun / L_sky. [unitless]
    incidence_rad : float, optional
        Angle between the sun and the surface normal (sun zenith angle for
        horizontal ground). [rad]
    sky_view_lit, sky_view_shadow : float, optional
        Sky view factors V (visible fraction of the projected hemisphere). [unitless]

    Returns
    -------
    float or ndarray
        Solid angle of the sun. [sr]

    Raises
    ------
    NoSunSignalError
        When r <= V_lit/V_shadow: the shadow is not darker than sky-only light.

    Notes
    -----
    The projected solid angle of a disk at zenith is pi*sin(alpha)^2, not
    Omega = 2*pi*(1 - cos(alpha)); for the sun the two differ by ~1e-5
    relative, far below any photo's uncertainty, so the cap is treated as flat.
    """
    r = _as_float("lit/shadow ratio", ratio)
    k, t, vl, vs = _scene(luminance_ratio, incidence_rad, sky_view_lit, sky_view_shadow)
    if np.any(r * vs <= vl):
        raise NoSunSignalError(
            f"lit/shadow ratio must be > {float(np.min(vl / vs)):.4g} (V_lit/V_shadow), got "
            f"{_fmt(ratio)}: the shadow is not darker than sky-only light, so there is no "
            "sun signal; check the regions (lit and shadow swapped? same surface?)")
    return _out(math.pi * (r * vs - vl) / (k * np.cos(t)))


def ratio_from_solid_angle(solid_angle_sr, luminance_ratio, incidence_rad=0.0,
                           sky_view_lit=1.0, sky_view_shadow=1.0):
    """Lit/shadow ratio that a sun of the given solid angle produces (inverse of the solver). [unitless]"""
    om = _as_float("solid angle", solid_angle_sr, minimum=0.0, maximum=2.0 * math.pi)
    k, t, vl, vs = _scene(luminance_ratio, incidence_rad, sky_view_lit, sky_view_shadow)
    return _out((k * om * np.cos(t) + math.pi * vl) / (math.pi * vs))


def luminance_ratio_from(ratio, solid_angle_sr, incidence_rad=0.0, sky_view_lit=1.0,
                         sky_view_shadow=1.0):
    """Sun/sky luminance ratio K implied by a ratio and a known solid angle. [unitless]"""
    r = _as_float("lit/shadow ratio", ratio)
    om = _as_float("solid angle", solid_angle_sr, minimum=0.0, inclusive_min=False,
                   maximum=2.0 * math.pi)
    _, t, vl, vs = _scene(1.0, incidence_rad, sky_view_lit, sky_view_shadow)
    if np.any(r * vs <= vl):
        raise NoSunSignalError(
            f"lit/shadow ratio must be > {float(np.min(vl / vs)):.4g} (V_lit/V_shadow), "
            f"got {_fmt(ratio)}: no sun signal")
    return _out(math.pi * (r * vs - vl) / (om * np.cos(t)))


def solid_angle_interval(ratio_ci, luminance_ratio_ci, incidence_rad=0.0, sky_view_lit=1.0,
                         sky_view_shadow=1.0):
    """Interval of the solid angle from intervals of r and K.

    Omega increases with r and decreases with K, so the bounds are
    ``(Omega(r_lo, K_hi), Omega(r_hi, K_lo))``. Where r_lo is at or below the
    no-sun ratio the lower bound is 0 (the data allow no sun at all).

    Parameters
    ----------
    ratio_ci : (2,) sequence
        Lower and upper bound of the lit/shadow ratio. [unitless]
    luminance_ratio_ci : (2,) sequence or float
        Lower and upper bound of K (a single value for a known K). [unitless]

    Returns
    -------
    (float, float)
        Lower and upper bound of the solid angle. [sr]
    """
    r_lo, r_hi = (float(v) for v in _pair("ratio interval", ratio_ci))
    k_lo, k_hi = (float(v) for v in _pair("luminance-ratio interval", luminance_ratio_ci))
    k, t, vl, vs = _scene(np.array([k_lo, k_hi]), incidence_rad, sky_view_lit, sky_view_shadow)
    vl, vs = float(vl), float(vs)
    if r_hi * vs <= vl:
        raise NoSunSignalError(
            f"the whole ratio interval [{r_lo:.4g}, {r_hi:.4g}] is at or below "
            f"{vl / vs:.4g} (V_lit/V_shadow): no sun signal")
    lo = 0.0 if r_lo * vs <= vl else sun_solid_angle(r_lo, k_hi, t, vl, vs)
    hi = sun_solid_angle(r_hi, k_lo, t, vl, vs)
    return (float(lo), float(hi))


def shadow_depth_stops(ratio):
    """How much darker the shadow is, in photographic stops: log2 r (r = 5: 2.32). [EV]"""
    r = _as_float("lit/shadow ratio", ratio, minimum=0.0, inclusive_min=False)
    return _out(np.log2(r))


def sun_share_of_lit(ratio, sky_view_lit=1.0, sky_view_shadow=1.0):
    """The sun's share of the lit patch's illuminance: ``1 - V_lit / (r V_shadow)``.

    The shadow's light is the sky's (``pi L_sky V_shadow``); the lit patch gets the
    sky's ``pi L_sky V_lit`` plus the sun, so the rest of ``r`` times the shadow is sun:
    80 % for the seed's r = 5. Negative when the shadow is no darker than sky light. [unitless]
    """
    r = _as_float("lit/shadow ratio", ratio, minimum=0.0, inclusive_min=False)
    _, _, vl, vs = _scene(1.0, 0.0, sky_view_lit, sky_view_shadow)
    return _out(1.0 - vl / (r * vs))


def luminance_ratio_interval(ratio_ci, solid_angle_ci_sr, incidence_rad=0.0, sky_view_lit=1.0,
                             sky_view_shadow=1.0):
    """Interval of the K implied by intervals of r and of the sun's solid angle.

    K grows with r and falls with Omega: ``(K(r_lo, Omega_hi), K(r_hi, Omega_lo))``;
    the lower bound is 0 where r_lo allows no sun. [unitless]
    """
    r_lo, r_hi = (float(v) for v in _pair("ratio interval", ratio_ci))
    o_lo, o_hi = (float(v) for v in _pair("solid-angle interval", solid_angle_ci_sr))
    _, t, vl, vs = _scene(1.0, incidence_rad, sky_view_lit, sky_view_shadow)
    vl, vs = float(vl), float(vs)
    hi = luminance_ratio_from(r_hi, o_lo, t, vl, vs)
    lo = 0.0 if r_lo * vs <= vl else luminance_ratio_from(r_lo, o_hi, t, vl, vs)
    return (float(lo), float(hi))


def _pair(name, value):
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.size == 1:
        arr = np.array([arr[0], arr[0]])
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise InputValueError(f"{name} must be two finite numbers LO HI, got {value!r}")
    if arr[0] > arr[1]:
        raise InputValueError(f"{name} must have LO <= HI, got {arr[0]:.6g} > {arr[1]:.6g}")
    return arr
