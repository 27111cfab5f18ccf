"""The sun's size from the penumbra's geometry, beside the photometric answer, and K from both.

Given the occluder's height above the ground and the ground scale of a photo
looking straight down, the profile across the shadow edge between the lit and
the shadow regions is fitted with the limb-darkened disk's occluded fraction
(:mod:`estimator.penumbra.profile`); that gives the sun's angular radius without K, and
with the measured ratio the K of the day: ``K = pi (r V_s - V_l) / (Omega cos i)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import RegionError
from .profile import (
    U_VISIBLE,
    U_VISIBLE_RANGE,
    find_edge,
    fit_penumbra,
    geometric_solid_angle,
    geometry_disagreement,
    implied_luminance_ratio,
    measure_profile,
    sun_in_edge_plane,
)

__all__ = ["GeometricEstimate", "geometric_estimate", "edge_luminance"]


@dataclass(frozen=True)
class GeometricEstimate:
    """The penumbra fit and what follows from it (None where the penumbra is unresolved)."""

    fit: object                       # estimator.penumbra.profile.PenumbraFit
    solid_angle_sr: float | None
    solid_angle_ci_sr: tuple | None
    implied_luminance_ratio: float | None
    implied_luminance_ratio_ci: tuple | None
    flags: tuple
    pitch_px: int = 1                 # frame pixels per profile pixel
    profile: object = None            # estimator.penumbra.profile.Profile, for the report
    cos_lat: float = 1.0              # the fitted (projected) radius -> the true one

    def _true_radius(self, a):
        """The sun's radius [rad] from the one fitted across the edge (1/cos_lat wider)."""
        return a if self.cos_lat == 1.0 else math.asin(min(1.0, self.cos_lat * math.sin(a)))

    def to_dict(self):
        a = self._true_radius(self.fit.alpha_rad) if self.fit.alpha_rad is not None else None
        ci = tuple(map(self._true_radius, self.fit.alpha_ci_rad)) if self.fit.alpha_ci_rad else None
        return {
            "geometric_solid_angle_sr": self.solid_angle_sr,
            "geometric_solid_angle_ci_sr": list(self.solid_angle_ci_sr) if self.solid_angle_ci_sr else None,
            "geometric_angular_diameter_deg": math.degrees(2 * a) if a is not None else None,
            "geometric_angular_diameter_ci_deg": [math.degrees(2 * v) for v in ci] if ci else None,
            "penumbra_width_px": self.fit.width_px * self.pitch_px,
            "penumbra_blur_px": self.fit.blur_px * self.pitch_px,
            "penumbra_limb_darkening": self.fit.model_args["u"],
            "implied_luminance_ratio": self.implied_luminance_ratio,
            "implied_luminance_ratio_ci": (list(self.implied_luminance_ratio_ci)
                                           if self.implied_luminance_ratio_ci else None),
        }


def edge_luminance(image, lit, shadow, weights):
    """The band's value over the window holding both regions, and its pixel pitch factor.

    A mosaic's 2x2 cells are combined with the band's channel weights (half-size
    luminance, each value at a cell); demosaiced data are used as they are.

    Returns
    -------
    (values, y0, x0, factor) : the array, its origin in data pixels, data px per value
    """
    y0, y1 = min(lit.y0, shadow.y0), max(lit.y1, shadow.y1)
    x0, x1 = min(lit.x0, shadow.x0), max(lit.x1, shadow.x1)
    vals, _, chans = image.window(y0, y1, x0, x1)
    if not image.is_mosaic:
        return vals.astype(np.float64), y0, x0, 1
    h, w = (vals.shape[0] // 2) * 2, (vals.shape[1] // 2) * 2
    out = np.zeros((h // 2, w // 2))
    for p in range(2):
        for q in range(2):
            c = int(chans[p, q])
            wt = weights[c] if weights is not None else 0.25
            out += wt * vals[p:h:2, q:w:2]
    return out, y0, x0, 2


def geometric_estimate(image, lit, shadow, measurement, estimate, model, *, occluder_height_m,
                       ground_scale_m_per_px, blur_px=None, sun_relative_azimuth_rad=None,
                       limb_darkening=U_VISIBLE, limb_darkening_range=U_VISIBLE_RANGE):
    """Fit the penumbra between the regions; the solid angle, implied K and their flags.

    Parameters
    ----------
    image : LinearImage
    lit, shadow : WindowMask
        The measured regions; the edge lies between them.
    measurement : RatioMeasurement
    estimate : SolidAngleEstimate
        The photometric answer (for the implied K and the consistency check).
    model : SceneModel
        The sun's incidence on the ground (its zenith angle across the edge) and view factors.
    occluder_height_m : float
        Height of the shadow-casting edge above the ground. [m]
    ground_scale_m_per_px : float
        Ground distance per frame pixel (a photo looking straight down). [m px-1]
    blur_px : float, optional
        Lens blur sd in frame pixels, when it is known rather than fitted. [px]
    sun_relative_azimuth_rad : float, optional
        Sun azimuth minus the azimuth of the direction across the edge from lit to shadow
        (towards the occluder): the sun's zenith is then projected into the plane across
        the edge, and the disk's apparent width corrected (else the sun is taken to lie in
        that plane). [rad]
    limb_darkening, limb_darkening_range : float
        The linear limb-darkening coefficient u the fit uses (default 0.6, the visible disk
        [Neckel & Labs 1994]; 0 for a uniform disk) and how far the truth may be from it
        (+-, default 0.2: a band anywhere in the visible), added to the interval. [unitless]
    """
    if not 0.0 <= limb_darkening <= 1.0 or not 0.0 <= limb_darkening_range <= 1.0:
        raise RegionError(f"the limb darkening must be in [0, 1] (0.6 for the visible sun, 0 "
                          f"for a uniform disk), got {limb_darkening!r} +- {limb_darkening_range!r}")
    if not (occluder_height_m > 0 and ground_scale_m_per_px > 0):
        raise RegionError("the occluder height and the ground scale must both be > 0")
    band = measurement.band
    values, _, _, factor = edge_luminance(image, lit, shadow, band.weights if band else None)
    pitch = factor * image.scale  # frame pixels per value
    edge = find_edge(values)
    profile = measure_profile(values, None, edge.point, edge.angle_rad)
    # without an azimuth the sun is taken to lie in the plane across the edge, on the
    # synthetic scenes' side (the sign moves alpha by under 0.1%: docs/penumbra.md)
    theta, cos_lat = -model.incidence_rad, 1.0
    if sun_relative_azimuth_rad is not None:
        theta, cos_lat = sun_in_edge_plane(model.incidence_rad, sun_relative_azimuth_rad)
    fit = fit_penumbra(profile, H=occluder_height_m, theta=theta,
                       ground_scale=ground_scale_m_per_px * pitch,
                       blur_px=None if blur_px is None else blur_px / pitch, u=limb_darkening,
                       u_range=limb_darkening_range)
    flags = tuple(edge.flags) + tuple(f for f in fit.flags if f.name not in
                                      {g.name for g in edge.flags})
    if fit.alpha_rad is None:
        return GeometricEstimate(fit, None, None, None, None, flags, pitch, profile)

    def true_radius(a):  # the fit sees the disk's extent across the edge plane
        return math.asin(min(1.0, cos_lat * math.sin(a)))

    omega = geometric_solid_angle(true_radius(fit.alpha_rad))
    omega_ci = tuple(geometric_solid_angle(true_radius(a)) for a in fit.alpha_ci_rad)
    k, k_ci = implied_luminance_ratio(measurement.ratio, measurement.ratio_ci, omega, omega_ci,
                                      model.incidence_rad, model.sky_view_lit,
                                      model.sky_view_shadow)
    if estimate.solid_angle_ci_sr is not None:
        flag = geometry_disagreement(estimate.solid_angle_sr, estimate.solid_angle_ci_sr, omega,
                                     omega_ci)
        flags += (flag,) if flag else ()
    return GeometricEstimate(fit, omega, omega_ci, k, k_ci, flags, pitch, profile, cos_lat)
