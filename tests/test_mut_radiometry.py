"""Gaps in tests/test_radiometry.py that mutation testing found (docs/mutation.md).

Every public function checks its inputs and names the bad one: the message starts with
the input's name, then the rule (operator and bound) and the value given. Those parts
are what the user acts on, so they are pinned here, written out by hand; the prose
after them is not. Expected numbers are hand-computed from the textbook formulas or
from a one-dimensional quadrature (test_radiometry.py uses a two-dimensional one).
"""

import math
import re

import numpy as np
import pytest
from scipy import integrate

from estimator import radiometry as rad
from estimator.errors import InputValueError, NoSunSignalError

PI = math.pi
INF = None  # no upper bound

# (function, valid arguments, index of the checked argument, its name in messages,
#  lower bound, lower bound inclusive, lower bound as printed,
#  upper bound, upper bound as printed, a value just above it)
# Upper bounds are all inclusive. Valid arguments are chosen so that the checked
# argument at either bound is a legal call.
CASES = [
    (rad.cap_solid_angle, (0.5,), 0, "cap half-angle", 0.0, True, "0", PI, "3.14159", 3.2),
    (rad.cap_half_angle, (0.5,), 0, "solid angle", 0.0, True, "0", 4 * PI, "12.5664", 12.6),
    (rad.zone_solid_angle, (0.0, PI), 0, "zone start angle", 0.0, True, "0", PI, "3.14159", 3.2),
    (rad.zone_solid_angle, (0.0, PI), 1, "zone end angle", 0.0, True, "0", PI, "3.14159", 3.2),
    (rad.lune_solid_angle, (0.5,), 0, "lune azimuth width", 0.0, True, "0", 2 * PI, "6.28319", 6.3),
    (rad.sphere_apparent_solid_angle, (0.5, 2.0), 0, "sphere radius", 0.0, True, "0",
     INF, None, None),
    (rad.sphere_apparent_solid_angle, (0.0, 2.0), 1, "distance", 0.0, False, "0", INF, None, None),
    (rad.solid_angle_from_angular_diameter, (0.5,), 0, "angular diameter", 0.0, True, "0",
     2 * PI, "6.28319", 6.3),
    (rad.flux_isotropic, (0.5,), 0, "intensity", 0.0, True, "0", INF, None, None),
    (rad.flux_cosine_power, (0.5, 0.5), 0, "peak intensity", 0.0, True, "0", INF, None, None),
    (rad.flux_cosine_power, (0.5, 0.5), 1, "cosine exponent", 0.0, True, "0", INF, None, None),
    (rad.flux_trapezoid, (0.5, 0.0, PI), 0, "peak intensity", 0.0, True, "0", INF, None, None),
    (rad.flux_trapezoid, (0.5, 0.0, PI), 1, "inner angle", 0.0, True, "0", PI, "3.14159", 3.2),
    (rad.flux_trapezoid, (0.5, 0.0, PI), 2, "outer angle", 0.0, True, "0", PI, "3.14159", 3.2),
    (rad.irradiance_point_light, (0.5, 0.5, 0.5), 0, "intensity", 0.0, True, "0", INF, None, None),
    (rad.irradiance_point_light, (0.5, 0.5, 0.5), 1, "height", 0.0, False, "0", INF, None, None),
    (rad.irradiance_point_light, (0.5, 0.5, 0.5), 2, "angle to the normal", 0.0, True, "0",
     PI / 2, "1.5708", 1.6),
    (rad.disk_projected_solid_angle, (0.5, 0.5), 0, "disk radius", 0.0, True, "0", INF, None, None),
    (rad.disk_projected_solid_angle, (0.5, 0.5), 1, "distance", 0.0, True, "0", INF, None, None),
    (rad.irradiance_uniform_source, (0.5, 0.5), 0, "radiance", 0.0, True, "0", INF, None, None),
    (rad.irradiance_uniform_source, (0.5, 0.5), 1, "projected solid angle", 0.0, True, "0",
     PI, "3.14159", 3.2),
    (rad.lambertian_exitance, (0.5,), 0, "radiance", 0.0, True, "0", INF, None, None),
    (rad.lambertian_flux, (0.5, 0.5), 0, "area", 0.0, True, "0", INF, None, None),
    (rad.lambertian_flux, (0.5, 0.5), 1, "radiance", 0.0, True, "0", INF, None, None),
    (rad.sun_solid_angle, (5.0, 3e5, 0.5, 0.5, 0.5), 1, "sun/sky luminance ratio", 0.0, False,
     "0", INF, None, None),
    (rad.sun_solid_angle, (5.0, 3e5, 0.5, 0.5, 0.5), 2, "sun incidence angle", 0.0, True, "0",
     INF, None, None),
    (rad.sun_solid_angle, (5.0, 3e5, 0.5, 0.5, 0.5), 3, "sky view factor of the lit patch",
     0.0, True, "0", 1.0, "1", 1.01),
    (rad.sun_solid_angle, (5.0, 3e5, 0.5, 0.5, 0.5), 4, "sky view factor of the shadow patch",
     0.0, False, "0", 1.0, "1", 1.01),
    (rad.ratio_from_solid_angle, (1e-4, 3e5, 0.5, 0.5, 0.5), 0, "solid angle", 0.0, True, "0",
     2 * PI, "6.28319", 6.3),
    (rad.luminance_ratio_from, (5.0, 1e-4, 0.5, 0.5, 0.5), 1, "solid angle", 0.0, False, "0",
     2 * PI, "6.28319", 6.3),
    (rad.no_signal_ratio, (0.5, 0.5), 0, "sky view factor of the lit patch", 0.0, True, "0",
     1.0, "1", 1.01),
    (rad.no_signal_ratio, (0.5, 0.5), 1, "sky view factor of the shadow patch", 0.0, False, "0",
     1.0, "1", 1.01),
]
IDS = [f"{c[0].__name__}-{c[3]}" for c in CASES]


def _call(f, args, i, v):
    a = list(args)
    a[i] = v
    return f(*a)


def _raises_exactly(f, args, i, v, message):
    with pytest.raises(InputValueError) as e:
        _call(f, args, i, v)
    assert str(e.value) == message


def _no_bound_error(f, args, i, v, name):
    """The call is legal, or fails on another rule (never this argument's bound)."""
    try:
        _call(f, args, i, v)
    except InputValueError as e:
        assert not re.match(re.escape(name) + r" must be (a finite|[<>]=? [-0-9])", str(e)), str(e)


@pytest.mark.parametrize("f, args, i, name, lo, lo_incl, lo_s, hi, hi_s, above", CASES, ids=IDS)
def test_input_bounds_and_messages(f, args, i, name, lo, lo_incl, lo_s, hi, hi_s, above):
    out = _call(f, args, i, 0.5)  # inside every range: accepted, a number
    assert np.isfinite(out)
    op = ">=" if lo_incl else ">"
    _raises_exactly(f, args, i, lo - 0.001, f"{name} must be {op} {lo_s}, got -0.001")
    if lo_incl:
        _no_bound_error(f, args, i, lo, name)
    else:
        _raises_exactly(f, args, i, lo, f"{name} must be > {lo_s}, got 0")
    if hi is not None:
        _no_bound_error(f, args, i, hi, name)
        _raises_exactly(f, args, i, above, f"{name} must be <= {hi_s}, got {above:g}")
    with pytest.raises(InputValueError) as e:
        _call(f, args, i, float("nan"))
    assert str(e.value) == f"{name} must be a finite number, got nan"


@pytest.mark.parametrize("f, args", [
    (rad.sun_solid_angle, (5.0, 3e5)), (rad.luminance_ratio_from, (5.0, 1e-4))])
def test_the_ratio_must_be_finite(f, args):
    for bad in (float("nan"), float("inf")):
        with pytest.raises(InputValueError) as e:
            _call(f, args, 0, bad)
        assert str(e.value) == f"lit/shadow ratio must be a finite number, got {bad!r}"


# ------------------------------------------------------------- relations between inputs
def test_relation_messages_show_the_values_given():
    with pytest.raises(InputValueError) as e:
        rad.zone_solid_angle(1.0, 0.5)
    assert str(e.value) == "zone end angle must be >= start angle, got 1 > 0.5"
    with pytest.raises(InputValueError) as e:
        rad.flux_trapezoid(1.0, 0.5, 0.25)
    assert str(e.value) == "outer angle must be > inner angle, got alpha=0.5, beta=0.25"
    with pytest.raises(InputValueError) as e:
        rad.sphere_apparent_solid_angle(2.0, 1.5)
    assert str(e.value).endswith("got R=2, D=1.5")
    with pytest.raises(InputValueError) as e:
        rad.disk_projected_solid_angle(0.0, 0.0)
    assert str(e.value) == "disk radius and distance cannot both be 0"


def test_relation_boundaries():
    assert rad.zone_solid_angle(0.7, 0.7) == 0.0               # an empty zone is legal
    assert rad.disk_projected_solid_angle(0.0, 1.0) == 0.0     # a disk of radius 0 sees nothing
    assert rad.disk_projected_solid_angle(0.0, 0.5) == 0.0
    assert rad.sphere_apparent_solid_angle(0.0, 1.0) == 0.0


def test_a_zone_is_a_difference_of_caps():
    # 2*pi*(cos t0 - cos t1), hand values: (0, pi/2) is the hemisphere, (pi/3, pi/2) is pi
    assert rad.zone_solid_angle(0.0, PI / 2) == pytest.approx(2 * PI, rel=1e-14)
    assert rad.zone_solid_angle(PI / 3, PI / 2) == pytest.approx(PI, rel=1e-14)


# ------------------------------------------------------------------ the formulas' scale
def _flux_1d(profile, t1):
    """2*pi * integral of I(theta) sin(theta) dtheta (one-dimensional quadrature)."""
    val, _ = integrate.quad(lambda t: profile(t) * math.sin(t), 0.0, t1, epsabs=0,
                            epsrel=1e-12, limit=200)
    return 2 * PI * val


@pytest.mark.parametrize("i0, alpha, beta", [(3.0, 0.2, 0.9), (0.25, 0.0, 1.5)])
def test_flux_trapezoid_scales_with_the_peak(i0, alpha, beta):
    def prof(t):
        return i0 if t <= alpha else i0 * max(0.0, (beta - t) / (beta - alpha))
    assert rad.flux_trapezoid(i0, alpha, beta) == pytest.approx(_flux_1d(prof, beta), rel=1e-9)


def test_point_and_area_lights_scale_with_their_inputs():
    # hand values with inputs that are not 1
    assert rad.flux_isotropic(0.5) == pytest.approx(2 * PI)
    assert rad.flux_cosine_power(3.0, 2.0) == pytest.approx(2 * PI)          # 2*pi*3/3
    assert rad.flux_cosine_power(0.5, 0.5) == pytest.approx(2 * PI / 3)      # 2*pi*0.5/1.5
    assert rad.irradiance_point_light(8.0, 0.5, PI / 3) == pytest.approx(8.0 / 8 / 0.25)
    assert rad.irradiance_uniform_source(0.5, 0.5) == pytest.approx(0.25)
    assert rad.lambertian_exitance(0.5) == pytest.approx(PI / 2)
    assert rad.lambertian_flux(0.5, 3.0) == pytest.approx(1.5 * PI)
    assert rad.lune_solid_angle(0.5) == pytest.approx(1.0)
    assert rad.disk_projected_solid_angle(1.0, 1.0) == pytest.approx(PI / 2)
    assert rad.solid_angle_from_angular_diameter(PI) == pytest.approx(2 * PI)  # a hemisphere
    assert rad.solid_angle_from_angular_diameter(2 * PI) == pytest.approx(4 * PI)


# ------------------------------------------------------------------------- the solver
def test_no_signal_ratio_defaults_are_open_sky():
    assert rad.no_signal_ratio() == 1.0
    assert rad.no_signal_ratio(0.9) == pytest.approx(0.9)
    assert rad.no_signal_ratio(sky_view_shadow=0.5) == pytest.approx(2.0)


def test_no_sun_messages_give_the_threshold_and_the_value():
    with pytest.raises(NoSunSignalError) as e:
        rad.sun_solid_angle(0.7, 3e5)
    assert str(e.value).startswith("lit/shadow ratio must be > 1 (V_lit/V_shadow), got 0.7: ")
    with pytest.raises(NoSunSignalError) as e:
        rad.sun_solid_angle(np.array([0.5, 5.0]), 3e5)
    assert re.search(r"got array\(\[ *0\.5, +5\. *\]\): ", str(e.value))  # any print options
    # V_lit / V_shadow = 1 / 0.5 = 2
    with pytest.raises(NoSunSignalError) as e:
        rad.luminance_ratio_from(1.8, 1e-4, 0.0, 1.0, 0.5)
    assert str(e.value) == ("lit/shadow ratio must be > 2 (V_lit/V_shadow), got 1.8: "
                            "no sun signal")


def test_luminance_ratio_from_at_the_no_sun_ratio():
    # r = V_lit / V_shadow exactly: no sun, so no K
    with pytest.raises(NoSunSignalError):
        rad.luminance_ratio_from(2.0, 1e-4, 0.0, 1.0, 0.5)
    with pytest.raises(NoSunSignalError):
        rad.luminance_ratio_from(1.0, 1e-4)
    # r = 2.5: K = pi * (2.5 * 0.5 - 1) / Omega
    assert rad.luminance_ratio_from(2.5, 1e-4, 0.0, 1.0, 0.5) == pytest.approx(PI * 0.25 / 1e-4)
    # the largest legal solid angle, a hemisphere of sun
    assert rad.luminance_ratio_from(5.0, 2 * PI) == pytest.approx(2.0)


def test_ratio_from_large_solid_angles():
    # r = 1 + K*Omega/pi at zenith, open sky
    assert rad.ratio_from_solid_angle(1.0, 3.0) == pytest.approx(1 + 3.0 / PI)
    assert rad.ratio_from_solid_angle(2 * PI, 0.5) == pytest.approx(2.0)


def test_interval_with_view_factors():
    # V_lit = 1, V_shadow = 0.5: no-sun ratio 2; Omega = pi * (0.5 r - 1) / K
    lo, hi = rad.solid_angle_interval((2.5, 3.0), (2e5, 4e5), 0.0, 1.0, 0.5)
    assert lo == pytest.approx(PI * 0.25 / 4e5, rel=1e-12)
    assert hi == pytest.approx(PI * 0.5 / 2e5, rel=1e-12)
    # 60 deg incidence halves cos: the bounds double
    lo60, hi60 = rad.solid_angle_interval((2.5, 3.0), (2e5, 4e5), PI / 3, 1.0, 0.5)
    assert (lo60, hi60) == pytest.approx((2 * lo, 2 * hi), rel=1e-12)


@pytest.mark.parametrize("r_lo", [2.0, 1.9])  # at, then below, the no-sun ratio 2
def test_interval_lower_bound_zero_at_the_no_sun_ratio(r_lo):
    lo, hi = rad.solid_angle_interval((r_lo, 3.0), 1e5, 0.0, 1.0, 0.5)
    assert lo == 0.0
    assert hi == pytest.approx(PI * 0.5 / 1e5, rel=1e-12)


@pytest.mark.parametrize("r_hi", [2.0, 1.9])
def test_interval_wholly_without_sun(r_hi):
    with pytest.raises(NoSunSignalError) as e:
        rad.solid_angle_interval((1.5, r_hi), 1e5, 0.0, 1.0, 0.5)
    assert str(e.value) == (f"the whole ratio interval [1.5, {r_hi:g}] is at or below 2 "
                            "(V_lit/V_shadow): no sun signal")


def test_interval_arguments_must_be_two_ordered_numbers():
    for bad in ((4.5, None), (4.5, float("inf")), (4.0, 4.5, 5.0), ()):
        with pytest.raises(InputValueError) as e:
            rad.solid_angle_interval(bad, 3e5)
        assert str(e.value).startswith("ratio interval must be two finite numbers LO HI, got ")
    with pytest.raises(InputValueError) as e:
        rad.solid_angle_interval((4.5, 5.5), (4e5, 2e5))
    assert str(e.value) == "luminance-ratio interval must have LO <= HI, got 400000 > 200000"
    with pytest.raises(InputValueError) as e:
        rad.solid_angle_interval((5.5, 4.5), 3e5)
    assert str(e.value) == "ratio interval must have LO <= HI, got 5.5 > 4.5"
    # one number is an interval of zero width
    assert rad.solid_angle_interval(5.0, 3e5) == pytest.approx((4 * PI / 3e5, 4 * PI / 3e5))


@pytest.mark.parametrize("incidence, shown", [(PI / 2, "90"), (2.0, "114.6")])  # 2 rad = 114.59 deg
def test_sun_below_the_surface_message_in_degrees(incidence, shown):
    with pytest.raises(InputValueError) as e:
        rad.sun_solid_angle(5.0, 3e5, np.array([0.1, incidence]))
    assert str(e.value) == ("sun incidence angle must be < 90 deg (sun above the surface), "
                            f"got {shown} deg")
    # just under 90 deg is legal: Omega grows as 1 / cos
    near = PI / 2 - 1e-3
    assert rad.sun_solid_angle(5.0, 3e5, near) == pytest.approx(4 * PI / 3e5 / math.sin(1e-3))


def test_integer_inputs_are_converted_before_arithmetic():
    """Python ints in metres (the sun's distance is ~1.5e11 m) must not overflow numpy's int64."""
    # a disk of radius 3e9 m seen from 4e9 m: pi * 9 / (9 + 16); 4e9 squared exceeds 2**63
    assert rad.disk_projected_solid_angle(3_000_000_000, 4_000_000_000) == pytest.approx(
        0.36 * PI, rel=1e-12)
    assert rad.irradiance_point_light(1, 4_000_000_000, 0) == pytest.approx(1 / 1.6e19, rel=1e-12)
