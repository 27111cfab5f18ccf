"""The lit and shadow patches' sky fractions from the regions file's geometry and a sky.

``Omega = pi (r F_shadow - F_lit) / (K cos theta_i)``, with F the fraction of the whole
sky's horizontal irradiance a patch receives (``F = V`` on a uniform sky) and K keeping
its textbook meaning, the sun's luminance over the sky's average ``E_sky / pi``.
On a uniform sky the wall, canyon and box entries keep their closed forms
(:mod:`estimator.scene.skyview`); plates and poles, and every kind under a CIE sky, are
summed over the hemisphere (:mod:`estimator.scene.occluders`). ``clear`` is CIE type 12
with the spread of the clear types 11-13 as a systematic in the interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import EstimatorError
from .occluders import describe, needs_sun_azimuth, sky_fraction
from .sky import CLEAR_TYPES, parse_sky, sky_label
from .skyview import sky_view_from_geometry

__all__ = ["GeometryFractions", "geometry_fractions", "MIN_FRACTION"]

#: Smallest sky fraction a patch may receive (a shadow lit by 1% of the sky is a cave).
MIN_FRACTION = 0.01



@dataclass(frozen=True)
class GeometryFractions:
    """Sky fractions F and view factors V of the two patches (None: open sky, 1).

    ``alternatives`` holds (F_lit, F_shadow) under the other skies the interval spans.
    """

    fraction_lit: float | None
    fraction_shadow: float | None
    view_lit: float | None
    view_shadow: float | None
    source: str
    sky: str
    alternatives: tuple = ()
    occluder_view: float = 0.0          # 1 - V of the shadow: what its occluder fills
    occluder_albedo: float | None = None  # the geometry's albedo, None when not given
    spread: tuple = (0.0, 0.0)          # F's range across the lit and shadow extents
    shadow_sunlit: bool = False         # the geometry leaves the sun visible from the shadow


def _side(spec, side, sky, zs, az, extent=None):
    """(F, V, why, spread, sun hidden?) of one side (area means over `extent` [m] when given)."""
    (kind, v), = spec.items()
    if kind == "sky_view":
        val, _ = sky_view_from_geometry(spec)  # refuses V outside (0, 1]
        return val, val, "given" + ("" if sky == "uniform" else " V, taken as F"), 0.0, True
    if sky == "uniform" and kind in ("wall", "canyon", "boxes") and extent is None:
        val, why = sky_view_from_geometry(spec)
        return val, val, why, 0.0, True  # closed forms: the sun's placement is not modelled
    got = sky_fraction(spec, side, sky, zs, az, extent=extent)
    why = describe(spec) + ("" if got.sun_hidden or side == "lit" else
                            " (it does not hide the sun from this patch: check the geometry)")
    if extent is not None:
        why += f", mean over {extent[0]:.3g} x {extent[1]:.3g} m"
    return got.fraction, got.view_factor, why, got.spread, got.sun_hidden


def geometry_fractions(geometry, sky="uniform", sun_zenith_rad=None, sun_azimuth_rad=None):
    """F and V of the lit and shadow patches from a regions file's ``geometry``.

    Parameters
    ----------
    geometry : dict
        ``{"lit": {kind: ...}, "shadow": {kind: ...}}`` (either side may be absent), and
        optionally ``"extent": {"lit": [w, l], "shadow": [w, l]}``: the patches' size east-west
        and north-south [m], for area means.
    sky : str
        ``uniform``, ``clear`` or ``cie:N``.
    sun_zenith_rad, sun_azimuth_rad : float or None
        The sun's position (azimuth east of north, the geometry's frame). [rad]

    Returns
    -------
    GeometryFractions
    """
    parsed = parse_sky(sky)
    sides = [s for s in ("lit", "shadow") if s in geometry]
    placed = [s for s in sides if next(iter(geometry[s])) != "sky_view"]
    if parsed != "uniform" and placed and sun_zenith_rad is None:
        raise EstimatorError(f"--sky {sky} with an occluder geometry needs the sun's position: "
                             "give --sun-zenith (and --sun-azimuth), or a photo with time and GPS")
    if (parsed != "uniform" and sun_azimuth_rad is None
            and any(needs_sun_azimuth(geometry[s]) for s in placed)):
        raise EstimatorError(f"--sky {sky}: the geometry places its occluders itself, so the "
                             "sun's azimuth matters: give --sun-azimuth (east of north, as the "
                             "geometry's azimuths), or a photo with time and GPS")
    zs = 0.0 if sun_zenith_rad is None else float(sun_zenith_rad)
    az = 0.0 if sun_azimuth_rad is None else float(sun_azimuth_rad)
    out, whys, spreads, hidden = {}, [], {}, {}
    extent = geometry.get("extent", {})
    for s in sides:
        f, v, why, spread, hidden[s] = _side(geometry[s], s, parsed, zs, az, extent.get(s))
        out[s] = (f, v)
        spreads[s] = spread
        whys.append(f"{s}: {why}")
    alts = ()
    if str(sky).strip().lower() == "clear" and placed:
        alts = tuple(tuple(_side(geometry[s], s, t, zs, az, extent.get(s))[0] if s in out else 1.0
                           for s in ("lit", "shadow")) for t in CLEAR_TYPES if t != parsed)
    label = sky_label(parsed) + (" with types 11-13 in the interval" if alts else "")
    src = ("from the regions file's geometry: " + ", ".join(whys) + f"; {label}"
           + (f", sun zenith {math.degrees(zs):.3g} deg" if parsed != "uniform" else "")
           + ("" if sun_zenith_rad is not None or not placed else
              "; sun at zenith assumed for the occluder's placement"))
    lit, sh = out.get("lit", (None, None)), out.get("shadow", (None, None))
    for s, (f, _) in out.items():
        if f < MIN_FRACTION:
            raise EstimatorError(f"the geometry leaves the {s} patch {100 * f:.2g}% of the sky's "
                                 "light: no photo of it measures a sun; check the geometry "
                                 "(sizes in metres, positions from the patch)")
    view = 1.0 - sh[1] if "shadow" in placed else 0.0
    return GeometryFractions(lit[0], sh[0], lit[1], sh[1], src, label, alts, view,
                             _albedo(geometry["shadow"]) if view else None,
                             (spreads.get("lit", 0.0), spreads.get("shadow", 0.0)),
                             shadow_sunlit="shadow" in placed and not hidden["shadow"])


def _albedo(spec):
    """The albedo a side's geometry gives (boxes: their largest sixth number), else None."""
    (kind, v), = spec.items()
    if kind == "boxes":
        return max(b[5] for b in v) if all(len(b) == 6 for b in v) else None
    return v.get("albedo") if isinstance(v, dict) else None
