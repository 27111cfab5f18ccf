"""What a clear sky gives at a sun height: K, the lit/shadow ratio and the sun's share, as a band.

SPCTRL2 (Bird & Riordan 1986, through pvlib: :func:`estimator.colour.spectral.daylight_spectra`)
gives the direct-normal and diffuse-horizontal spectra of a cloudless sky; weighted by the
CIE photopic curve they are the illuminances ``E_dn`` and ``E_dh``. With the textbook's
uniform sky of the same irradiance (``L_sky = E_dh / pi``) and the sun's disk of solid angle
``Omega`` (``L_sun = E_dn / Omega``):

    K = pi E_dn / (Omega E_dh),   r = 1 + E_dn cos Z / E_dh  (open sky),   share = 1 - 1 / r

over a range of aerosol optical depth and water vapour. Such a K already contains the sun's
size (``K Omega = pi E_dn / E_dh`` is what the sky model fixes), so an Omega computed with it
returns the Omega put in: it tests the sky model, not the sun. The photo's own ``Omega K``
against the model's is the test that means something (:attr:`ClearSkyBand.product_sr`).
Needs the ``spectral`` extra (pvlib and colour-science).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import spectral as sp

__all__ = ["ClearSkyBand", "clear_sky_band", "TURBIDITIES", "WATER_CM"]

#: Aerosol optical depth at 500 nm (very clean to hazy) and column water vapour [cm]
#: spanned by the band (docs/daylight.md's ensemble).
TURBIDITIES = (0.05, 0.1, 0.2, 0.3, 0.5)
WATER_CM = (0.5, 1.42, 3.0)


@dataclass(frozen=True)
class ClearSkyBand:
    """Ranges (min, max) over the clear skies at one sun zenith.

    Attributes
    ----------
    sun_zenith_deg : float
    luminance_ratio : (float, float)
        K for the sun's solid angle given. [unitless]
    ratio : (float, float)
        Lit/shadow ratio on open, horizontal ground. [unitless]
    sun_share : (float, float)
        The sun's share of the lit illuminance. [unitless]
    product_sr : (float, float)
        ``Omega K = pi E_dn / E_dh``: what the model fixes, independent of the sun's size. [sr]
    """

    sun_zenith_deg: float
    luminance_ratio: tuple
    ratio: tuple
    sun_share: tuple
    product_sr: tuple

    def holds_ratio(self, ratio):
        """Whether a measured (open-sky, horizontal) ratio lies inside the clear-sky range."""
        return self.ratio[0] <= ratio <= self.ratio[1]


def _span(x):
    return (float(np.min(x)), float(np.max(x)))


def clear_sky_band(sun_zenith_rad, solid_angle_sr, *, turbidities=TURBIDITIES, water_cm=WATER_CM):
    """K, r and the sun's share that clear skies give at a sun zenith (SPCTRL2, CIE Y).

    Parameters
    ----------
    sun_zenith_rad : float
        Sun zenith angle, below 85 deg (SPCTRL2's air mass). [rad]
    solid_angle_sr : float
        The sun's solid angle that K refers to (the real sun on the day). [sr]
    turbidities, water_cm : sequences
        Aerosol optical depths at 500 nm and water vapour columns [cm] spanned.

    Returns
    -------
    ClearSkyBand
    """
    z = math.degrees(sun_zenith_rad)
    if not 0.0 <= z < 85.0 or not solid_angle_sr > 0:
        raise ValueError(f"need a sun zenith in [0, 85) deg and a solid angle > 0, got {z!r} deg, "
                         f"{solid_angle_sr!r} sr")
    dn, dh = [], []
    for tau in turbidities:
        for w in water_cm:
            d = sp.daylight_spectra(z, aerosol_turbidity_500nm=tau, precipitable_water_cm=w)
            # daylight_spectra's direct is DNI cos(Z) on the horizontal: back to normal
            dn.append(sp.illuminance_lux(d.direct_w_m2_nm) / max(math.cos(sun_zenith_rad), 1e-9))
            dh.append(sp.illuminance_lux(d.diffuse_w_m2_nm))
    dn, dh = np.array(dn), np.array(dh)
    product = math.pi * dn / dh
    r = 1.0 + dn * math.cos(sun_zenith_rad) / dh
    return ClearSkyBand(z, _span(product / solid_angle_sr), _span(r), _span(1.0 - 1.0 / r),
                        _span(product))
