"""Sky luminance distributions: uniform, and the 15 CIE standard general skies.

The CIE standard general sky [1]_ gives the luminance of a sky element at zenith
angle Z, at angular distance chi from the sun, relative to the zenith luminance:

    L(Z, chi) / L_z = f(chi) phi(Z) / (f(Z_s) phi(0))
    phi(Z) = 1 + a exp(b / cos Z)                   (gradation; phi(90 deg) = 1)
    f(chi) = 1 + c (exp(d chi) - exp(d pi/2)) + e cos^2 chi   (scattering indicatrix)

with ``cos chi = cos Z_s cos Z + sin Z_s sin Z cos(A - A_s)``. Types 1-5 are overcast
to uniform, 11-13 clear (type 12 is the CIE clear sky of CIE 110 [2]_: ``0.91 + 10
exp(-3 chi) + 0.45 cos^2 chi`` times ``1 - exp(-0.32 / cos Z)``), 14-15 turbid.
Only the shape matters here: the tool uses fractions of the sky's horizontal
irradiance, never its absolute level.

References
----------
.. [1] ISO 15469:2004 / CIE S 011/E:2003, *Spatial distribution of daylight - CIE
   standard general sky*, table 1; S. Darula and R. Kittler, "CIE general sky standard
   defining luminance distributions," Proc. eSim 2002, pp. 11-13.
.. [2] CIE 110-1994, *Spatial distribution of daylight - luminance distributions of
   various reference skies* (the CIE clear sky of 1973).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputValueError

__all__ = ["CIE_SKY_TYPES", "SKY_NAMES", "CLEAR_TYPES", "parse_sky", "sky_label",
           "relative_luminance", "luminance_from_chi", "gradation", "indicatrix"]

#: Six gradation groups (a, b) and six indicatrix groups (c, d, e) of ISO 15469 table 1.
_GRADATION = {1: (4.0, -0.70), 2: (1.1, -0.8), 3: (0.0, -1.0), 4: (-1.0, -0.55),
              5: (-1.0, -0.32), 6: (-1.0, -0.15)}
_INDICATRIX = {1: (0.0, -1.0, 0.0), 2: (2.0, -1.5, 0.15), 3: (5.0, -2.5, 0.30),
               4: (10.0, -3.0, 0.45), 5: (16.0, -3.0, 0.30), 6: (24.0, -2.8, 0.15)}
#: Type -> (gradation group, indicatrix group), ISO 15469 table 1.
_TYPES = {1: (1, 1), 2: (1, 2), 3: (2, 1), 4: (2, 2), 5: (3, 1), 6: (3, 2), 7: (3, 3),
          8: (3, 4), 9: (4, 2), 10: (4, 3), 11: (4, 4), 12: (5, 4), 13: (5, 5), 14: (6, 5),
          15: (6, 6)}

#: CIE sky type -> (a, b, c, d, e).
CIE_SKY_TYPES = {t: _GRADATION[g] + _INDICATRIX[i] for t, (g, i) in _TYPES.items()}

#: The clear types whose spread is the ``clear`` sky's systematic.
CLEAR_TYPES = (11, 12, 13)

#: Names ``--sky`` takes besides ``cie:N``.
SKY_NAMES = ("uniform", "clear")


def parse_sky(text):
    """``uniform`` -> ``"uniform"``; ``clear`` -> 12; ``cie:N`` -> N (1-15); else InputValueError."""
    t = str(text).strip().lower()
    if t == "uniform":
        return "uniform"
    if t == "clear":
        return 12
    if t.startswith("cie:"):
        try:
            n = int(t[4:])
        except ValueError:
            n = None
        if n in CIE_SKY_TYPES:
            return n
    raise InputValueError(f"unknown sky {text!r}: use uniform, clear (CIE type 12) or cie:N "
                          "with N from 1 to 15 (ISO 15469)")


def sky_label(sky):
    """People's name of a parsed sky (``uniform``, ``CIE type 12 (clear)``)."""
    if sky == "uniform":
        return "uniform sky"
    return f"CIE sky type {sky}" + (" (clear)" if sky == 12 else "")


def gradation(zenith_rad, a, b):
    """phi(Z) = 1 + a exp(b / cos Z), 1 at the horizon (b < 0). [unitless]"""
    cz = np.cos(np.asarray(zenith_rad, float))
    with np.errstate(divide="ignore", over="ignore"):
        arg = np.where(cz > 1e-12, b / np.maximum(cz, 1e-12), -np.inf)
    return 1.0 + a * np.exp(arg)


def indicatrix(chi_rad, c, d, e):
    """f(chi) = 1 + c (exp(d chi) - exp(d pi/2)) + e cos^2 chi. [unitless]"""
    chi = np.asarray(chi_rad, float)
    return 1.0 + c * (np.exp(d * chi) - math.exp(d * math.pi / 2)) + e * np.cos(chi) ** 2


def relative_luminance(sky, zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad=0.0):
    """Sky luminance over the zenith luminance, L(Z, A) / L_z, for a parsed sky.

    Parameters
    ----------
    sky : 'uniform' or int
        As :func:`parse_sky` returns it.
    zenith_rad, azimuth_rad : array_like
        Direction of the sky element (azimuth east of north). [rad]
    sun_zenith_rad, sun_azimuth_rad : float
        The sun's position. [rad]

    Returns
    -------
    ndarray
        1 at the zenith; all ones for the uniform sky. [unitless]
    """
    z = np.asarray(zenith_rad, float)
    if sky == "uniform":
        return np.ones(np.broadcast(z, np.asarray(azimuth_rad)).shape)
    if sky not in CIE_SKY_TYPES:
        raise InputValueError(f"unknown sky {sky!r}: use 'uniform' or a CIE type 1-15")
    zs = float(sun_zenith_rad)
    if not 0.0 <= zs <= math.pi / 2:
        raise InputValueError(f"sun zenith must be in [0, 90] deg, got {math.degrees(zs):.4g}")
    cos_chi = (math.cos(zs) * np.cos(z)
               + math.sin(zs) * np.sin(z) * np.cos(np.asarray(azimuth_rad, float) - sun_azimuth_rad))
    return luminance_from_chi(sky, z, np.arccos(np.clip(cos_chi, -1.0, 1.0)), zs)


def luminance_from_chi(sky, zenith_rad, chi_rad, sun_zenith_rad):
    """L / L_z of a CIE type from the zenith angle and the angle chi to the sun (broadcast;
    the gradation depends on the zenith only, so a column of zenith angles is enough)."""
    a, b, c, d, e = CIE_SKY_TYPES[sky]
    norm = indicatrix(sun_zenith_rad, c, d, e) * gradation(0.0, a, b)
    return indicatrix(chi_rad, c, d, e) * (gradation(zenith_rad, a, b) / norm)
