"""Sky view factors of a horizontal patch from simple occluder geometry.

The sky view factor V is the fraction of the projected hemisphere (pi sr)
the patch sees as sky: its sky irradiance is ``pi * L_sky * V``.

References
----------
.. [1] J. R. Howell, M. P. Menguc, R. Siegel, *Thermal Radiation Heat
   Transfer*, 6th ed., CRC Press, 2015, doi:10.1201/b18835, app. C
   (configuration factors of infinitely long two-dimensional geometry:
   ``F = (sin(phi2) - sin(phi1)) / 2``).
.. [2] T. R. Oke, "Canyon geometry and the nocturnal urban heat island,"
   *J. Climatol.*, vol. 1, pp. 237-254, 1981, doi:10.1002/joc.3370010304.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputValueError
from .occluders import boxes_blocked

__all__ = ["sky_view_wall", "sky_view_canyon", "sky_view_boxes", "sky_view_from_geometry"]


def _nonneg(name, v):
    v = float(v)
    if not math.isfinite(v) or v < 0:
        raise InputValueError(f"{name} must be a finite number >= 0, got {v!r}")
    return v


def sky_view_wall(height_m, distance_m):
    """Sky view factor next to an infinitely long wall of height H at distance d.

    The wall rises to elevation eps = atan(H/d) and takes the view factor
    ``(1 - cos(eps))/2`` [1]_, so ``V = (1 + d/sqrt(d^2 + H^2))/2``: 1/2 at the
    foot of the wall, 1 far away. [unitless]
    """
    h, d = _nonneg("wall height", height_m), _nonneg("distance to the wall", distance_m)
    if h == 0:
        return 1.0
    return 0.5 * (1.0 + d / math.hypot(d, h))


def sky_view_canyon(height1_m, distance1_m, height2_m, distance2_m):
    """Sky view factor between two parallel infinite walls (a street canyon) [2]_. [unitless]"""
    return sky_view_wall(height1_m, distance1_m) + sky_view_wall(height2_m, distance2_m) - 1.0


def sky_view_boxes(boxes, n_theta=256, n_phi=512):
    """Sky view factor at the origin among axis-aligned boxes, by quadrature over the hemisphere.

    Parameters
    ----------
    boxes : sequence of (x0, x1, y0, y1, height)
        Boxes standing on the ground (z from 0 to height), coordinates relative
        to the patch. [m]
    n_theta, n_phi : int
        Quadrature points in cos^2 of the zenith angle and in azimuth.

    Returns
    -------
    float
        V, accurate to about 1/n_theta. [unitless]

    Notes
    -----
    Directions are sampled uniformly in ``cos^2(theta)`` (the projected-solid-
    angle measure) and in azimuth, so V is the mean of the unblocked indicator.
    """
    u = (np.arange(n_theta) + 0.5) / n_theta       # u = cos^2(theta), uniform in V's measure
    phi = (np.arange(n_phi) + 0.5) / n_phi * 2 * math.pi
    cos_t = np.sqrt(u)[:, None]
    sin_t = np.sqrt(1 - u)[:, None]
    dx, dy, dz = sin_t * np.cos(phi)[None, :], sin_t * np.sin(phi)[None, :], cos_t + 0 * phi
    blocked = boxes_blocked(dx, dy, dz, boxes)
    return float(1.0 - blocked.mean())


def sky_view_from_geometry(spec):
    """Sky view factor from a regions-file geometry entry.

    ``{"wall": {"height": H, "distance": d}}``,
    ``{"canyon": {"height1": .., "distance1": .., "height2": .., "distance2": ..}}``,
    ``{"boxes": [[x0, x1, y0, y1, h], ...]}`` or ``{"sky_view": V}``.
    """
    if not isinstance(spec, dict) or len(spec) != 1:
        raise InputValueError(f"geometry must have one of the keys wall, canyon, boxes, "
                              f"sky_view; got {spec!r}")
    (kind, v), = spec.items()
    try:
        if kind == "wall":
            return sky_view_wall(v["height"], v["distance"]), f"wall H={v['height']} at d={v['distance']}"
        if kind == "canyon":
            return (sky_view_canyon(v["height1"], v["distance1"], v["height2"], v["distance2"]),
                    "street canyon")
        if kind == "boxes":
            return sky_view_boxes(v), f"{len(v)} box occluder(s)"
        if kind == "sky_view":
            val = float(v)
            if not 0 < val <= 1:
                raise InputValueError(f"sky_view must be in (0, 1], got {v!r}")
            return val, "given"
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, InputValueError):
            raise
        raise InputValueError(f"geometry {spec!r} is malformed ({exc})") from None
    raise InputValueError(f"unknown geometry {kind!r}; use wall, canyon, boxes or sky_view")
