"""Footprint mode: the occluder as a horizontal plate shaped like the photo's own shadow.

With the occluder's height H and the ground scale (the penumbra options), a plate-like
occluder (a card, a table, an overhang) is the shadow's footprint lifted to H and moved
back along the sun, so the photo itself says how much sky it hides. The plate is the
shadow region's bounding box shrunk to the region's area (same aspect); the sun is taken
along the image's vertical (for a footprint symmetric under a quarter turn, as a square or
a disk, the direction does not matter). The shadow region should cover the whole shadow
(``--auto`` finds it; the edge band it leaves out is added back here).
"""

from __future__ import annotations

import math

from dataclasses import replace

from .fractions import geometry_fractions
from .model import resolve_scene_model

__all__ = ["footprint_geometry", "footprint_bias", "footprint_model"]


def _box(wm, data_scale, px, grow_px=0.0):
    """(centre x, centre y, width, length) of a region in metres, x right and y up the image;
    the bounding box shrunk to the region's area (same aspect), grown by grow_px (frame px)."""
    h, w = wm.y1 - wm.y0, wm.x1 - wm.x0
    k = math.sqrt(min(1.0, wm.count / float(h * w)))
    grow = 2 * grow_px / data_scale
    return ((wm.x0 + wm.x1) / 2 * px, -(wm.y0 + wm.y1) / 2 * px, (w * k + grow) * px,
            (h * k + grow) * px)


def footprint_geometry(shadow, data_scale, ground_scale_m_per_px, height_m, band_px=0.0,
                       lit=None, shift=(0.0, 0.0)):
    """A regions-file geometry: the shadow's plate at `height_m` over it, and the extents.

    Parameters
    ----------
    shadow, lit : WindowMask
        The shadow region (data pixels), and the lit one (its F from the same plate).
    data_scale : int
        Frame pixels per data pixel (2 in half mode).
    ground_scale_m_per_px : float
        Ground distance per frame pixel. [m/px]
    height_m : float
        The occluder's height above the ground. [m]
    band_px : float
        Width of an edge band left out of the region along its border (frame px). [px]
    shift : (float, float)
        The plate's offset from its shadow, towards the sun (x right, y up the image). [m]
    """
    px = ground_scale_m_per_px * data_scale
    sx, sy, width, length = _box(shadow, data_scale, px, band_px)
    area = list(_box(shadow, data_scale, px)[2:])
    plate = {"width": width, "length": length, "height": float(height_m)}
    geo = {"shadow": {"plate": {**plate, "x": shift[0], "y": shift[1]}},
           "extent": {"shadow": area}}
    if lit is not None:
        lx, ly, lw, ll = _box(lit, data_scale, px)
        geo["lit"] = {"plate": {**plate, "x": sx + shift[0] - lx, "y": sy + shift[1] - ly}}
        geo["extent"]["lit"] = [lw, ll]
    return geo


def footprint_model(image, scene, shadow, lit, penumbra, band_px=0.0):
    """The scene model of footprint mode: F of both patches under the shadow's plate.

    The sun's direction in the image is unknown: the plate is moved H tan(theta) towards each
    of the four image directions; the fractions are their means and the interval spans all four.
    """
    h = penumbra["occluder_height_m"]
    # the base model for the incidence and the sky's label; its fractions are replaced below
    az = scene.sun_azimuth_rad if scene.sun_azimuth_rad is not None else 0.0
    base = resolve_scene_model(image, replace(scene, sun_azimuth_rad=az, geometry=footprint_geometry(
        shadow, image.scale, penumbra["ground_scale_m_per_px"], h, band_px, lit)))
    zen = base.incidence_rad if base.incidence_source != "assumed" else 0.0
    d = h * math.tan(zen)
    pairs = []
    for ux, uy in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        geo = footprint_geometry(shadow, image.scale, penumbra["ground_scale_m_per_px"], h,
                                 band_px, lit, (d * ux, d * uy))
        fr = geometry_fractions(geo, scene.sky, zen, math.atan2(ux, uy))  # the sun along u
        pairs.append((fr.fraction_lit, fr.fraction_shadow))
    fl = sum(p[0] for p in pairs) / 4
    fs = sum(p[1] for p in pairs) / 4
    reason = base.reason.replace(f"F_lit={base.sky_view_lit:.3g}", f"F_lit={fl:.3g}").replace(
        f"F_shadow={base.sky_view_shadow:.3g}", f"F_shadow={fs:.3g}").replace(
        f"V_lit={base.sky_view_lit:.3g}", f"V_lit={fl:.3g}").replace(
        f"V_shadow={base.sky_view_shadow:.3g}", f"V_shadow={fs:.3g}")
    return replace(base, sky_view_lit=fl, sky_view_shadow=fs,
                   alternatives=base.alternatives + tuple(pairs),
                   reason=reason + "; footprint mode: the shadow as a plate at "
                   f"{h:g} m, the sun's direction in the image unknown (four spanned)")


def footprint_bias(ratio, geometry, sun_zenith_rad):
    """The textbook answer's bias under a uniform and a clear sky for a footprint geometry.

    Returns ((F uniform, F clear), (bias uniform, bias clear)) with bias =
    ``(r - 1) / (r F_s - 1) - 1`` (the lit patch in the open).
    """
    zs = 0.0 if sun_zenith_rad is None else sun_zenith_rad
    fs = tuple(geometry_fractions(geometry, sky, zs, 0.0).fraction_shadow  # the plate over it
               for sky in ("uniform", "cie:12"))
    return fs, tuple((ratio - 1) / (ratio * f - 1) - 1 if ratio * f > 1 else math.inf for f in fs)
