"""CIE standard general skies (ISO 15469:2004 / CIE S 011/E:2003) and the uniform sky."""

import math

import numpy as np
import pytest

from estimator.errors import InputValueError
from estimator.scene.occluders import direction_grid
from estimator.scene.sky import CIE_SKY_TYPES, gradation, indicatrix, parse_sky, relative_luminance

# ISO 15469 table 1, as printed (type: a, b, c, d, e)
TABLE = {1: (4.0, -0.70, 0, -1.0, 0), 2: (4.0, -0.70, 2, -1.5, 0.15), 3: (1.1, -0.8, 0, -1.0, 0),
         4: (1.1, -0.8, 2, -1.5, 0.15), 5: (0, -1.0, 0, -1.0, 0), 6: (0, -1.0, 2, -1.5, 0.15),
         7: (0, -1.0, 5, -2.5, 0.30), 8: (0, -1.0, 10, -3.0, 0.45), 9: (-1, -0.55, 2, -1.5, 0.15),
         10: (-1, -0.55, 5, -2.5, 0.30), 11: (-1, -0.55, 10, -3.0, 0.45),
         12: (-1, -0.32, 10, -3.0, 0.45), 13: (-1, -0.32, 16, -3.0, 0.30),
         14: (-1, -0.15, 16, -3.0, 0.30), 15: (-1, -0.15, 24, -2.8, 0.15)}


def test_parameters_are_the_standards_table():
    assert CIE_SKY_TYPES == {t: tuple(float(x) for x in v) for t, v in TABLE.items()}


@pytest.mark.parametrize("sky", range(1, 16))
@pytest.mark.parametrize("zs", [0.0, 0.4, 1.2])
def test_zenith_is_one_and_the_solar_meridian_a_mirror(sky, zs):
    az_sun = 0.7
    assert relative_luminance(sky, 0.0, 2.0, zs, az_sun) == pytest.approx(1.0, rel=1e-12)
    z = np.linspace(0.05, 1.5, 7)
    d = np.linspace(0.1, 3.0, 7)
    left = relative_luminance(sky, z, az_sun - d, zs, az_sun)
    right = relative_luminance(sky, z, az_sun + d, zs, az_sun)
    np.testing.assert_allclose(left, right, rtol=1e-12)
    assert np.all(left > 0)


def test_overcast_type_1_is_three_times_brighter_at_zenith_than_at_the_horizon():
    # phi(0)/phi(90) = 1 + 4 exp(-0.7) = 2.986: the Moon-Spencer overcast sky's 3:1
    horizon = relative_luminance(1, math.pi / 2, 1.0, 0.5, 0.0)
    assert 1 / horizon == pytest.approx(1 + 4 * math.exp(-0.7), rel=1e-9)
    assert 1 / horizon == pytest.approx(3.0, abs=0.02)
    # and it has no azimuth dependence (c = e = 0)
    ring = relative_luminance(1, 1.0, np.linspace(0, 6, 13), 0.5, 0.0)
    np.testing.assert_allclose(ring, ring[0], rtol=1e-12)


def test_type_5_is_the_uniform_sky():
    z, a = (np.broadcast_to(v, (16, 32)) for v in direction_grid(16, 32)[:2])
    np.testing.assert_allclose(relative_luminance(5, z, a, 0.6, 1.0), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(relative_luminance("uniform", z, a, 0.6, 1.0), 1.0)


def _cie_1973_clear(z, chi, zs):
    """CIE 110's clear sky (Kittler 1967, CIE 1973), written independently of the module."""
    def f(x):
        return 0.91 + 10 * np.exp(-3 * x) + 0.45 * np.cos(x) ** 2
    return f(chi) * (1 - np.exp(-0.32 / np.cos(z))) / (f(zs) * (1 - math.exp(-0.32)))


def test_type_12_is_the_cie_clear_sky_of_1973():
    zs = math.radians(35)
    z = np.radians(np.array([5.0, 30, 60, 80, 88]))
    a = np.radians(np.array([0.0, 40, 100, 180, 250]))
    chi = np.arccos(np.cos(zs) * np.cos(z) + np.sin(zs) * np.sin(z) * np.cos(a))
    # 0.91 stands for 1 - 10 exp(-3 pi / 2) = 0.9102: agreement to 1e-3
    np.testing.assert_allclose(relative_luminance(12, z, a, zs, 0.0), _cie_1973_clear(z, chi, zs),
                               rtol=1e-3)


def test_clear_sky_is_brightest_near_the_sun():
    zs = math.radians(40)
    near = relative_luminance(12, zs + 0.05, 0.0, zs, 0.0)
    opposite = relative_luminance(12, zs, math.pi, zs, 0.0)
    assert near > 5 * opposite and near > 5.0


def test_gradation_and_indicatrix_formulas():
    assert gradation(math.pi / 2, 4.0, -0.7) == pytest.approx(1.0)
    assert gradation(0.0, -1.0, -0.32) == pytest.approx(1 - math.exp(-0.32))
    assert indicatrix(math.pi / 2, 10, -3, 0.45) == pytest.approx(1.0, abs=1e-15)
    assert indicatrix(0.0, 10, -3, 0.45) == pytest.approx(1 + 10 * (1 - math.exp(-1.5 * math.pi)) + 0.45)


@pytest.mark.parametrize("text, want", [("uniform", "uniform"), ("clear", 12), ("CIE:3", 3),
                                        ("cie:15", 15)])
def test_parse_sky(text, want):
    assert parse_sky(text) == want


@pytest.mark.parametrize("text", ["cie:0", "cie:16", "cie:x", "sunny", ""])
def test_parse_sky_refuses(text):
    with pytest.raises(InputValueError, match="uniform, clear"):
        parse_sky(text)
