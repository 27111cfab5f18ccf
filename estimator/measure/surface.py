"""Are the lit and shadow regions one surface in sun and in shade?

The ratio is a solid angle only when the albedo cancels: the two regions must be one
material, one in sun + sky and one in sky alone. Three tests read the tile statistics the
measurement already has (no pixel is read again):

colour shift
    Under sun + sky (lit) and sky alone (shade) every camera channel of one material obeys
    ``r_c - b = q_c (r_Y - b)``, with ``q_c`` fixed by the colours of sun and sky through the
    photo's matrix (:func:`estimator.colour.spectral.channel_excess_ratios`; R above 1, B
    below). Sky, water (a mirror of the sky) or another material on one side breaks it:
    sky over grass gives a blue ratio far above the red one. Without a matrix only that
    order is tested (the blue excess may not pass the red by more than the margin).
texture
    One material has the same albedo spread between tiles in sun and in shade; sky or calm
    water beside a textured ground differ several times over.
specular highlights
    Clipped pixels in a lit region whose brightest channel sits far below white for its
    texture are glints (water, glass, metal, a wet surface): a sheen the albedo does not cancel.

The thresholds are looser than the flags of one surface (``channel_disagreement``,
``mixed_materials``): a coloured surface, or sunlit grass with its blades' shadows, must
pass; only what no single surface in sun and shade gives fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..colour.bands import rgb_weights
from ..colour.spectral import channel_excess_ratios, xy_to_xyz
from ..errors import SegmentationError
from .flags import MIXED_TEXTURE, Flag, expected_excess_band
from .tiles import coarsen, texture

__all__ = ["SurfaceCheck", "same_surface", "one_surface_band", "surface_flags",
           "refuse_unless_one_surface", "check_found", "LOW_SUN_PAIRS_XY", "SURFACE_Q_MARGIN",
           "SURFACE_TEXTURE_RATIO", "SURFACE_TEXTURE_GAP"]

#: Widening of the daylight excess-ratio band (``flags.expected_excess_band``, with the low
#: sun's) for one surface: the 25 ColorChecker patches (3 cameras, sun at 0-70 deg, SPCTRL2)
#: lie within 0.15 of the neutral band (blue and purple, through a Sigma's sensitivities),
#: and inside the widened band up to 80 deg at turbidities 0.05-0.6. [unitless]
SURFACE_Q_MARGIN = 0.25
#: A low sun (SPCTRL2 direct and diffuse xy at zenith 85 deg, turbidity 0.05 and 0.6): redder
#: than the flags' daylight corners (zenith 0-70 deg), it pushes q_R up and q_B down; the
#: one-surface band holds it, so a grey at sunset passes (up to 85 deg; beyond, a hazy sun
#: 2 deg high reaches q_R 2.5 and may be flagged).
LOW_SUN_PAIRS_XY = (((0.4344, 0.4194), (0.2663, 0.2815)), ((0.5441, 0.4147), (0.2985, 0.3063)))
#: Texture (albedo spread, log units) of one region this many times the other's, and by at
#: least SURFACE_TEXTURE_GAP, is not one material: sunlit grass shows about twice the spread
#: of shaded grass (its blades' shadows), sky or calm water beside ground ten times.
SURFACE_TEXTURE_RATIO = 4.0
SURFACE_TEXTURE_GAP = 0.08
#: Smallest excess of the luminance ratio over the no-sun ratio for the colour test: below,
#: q is noise over noise (and `ratio_near_one` speaks). [unitless]
MIN_EXCESS = 0.05
#: Specular highlights: clipped pixels (at least the first, at most the second fraction of
#: the lit region) where the brightest channel's mean lies more than SPECULAR_SIGMAS albedo
#: spreads (at least 0.02) below white, so that no texture of the surface reaches it: glints
#: of water, glass, metal.
SPECULAR_MIN_FRACTION, SPECULAR_MAX_FRACTION = 1e-4, 0.05
SPECULAR_SIGMAS = 6.0
#: A "lit" region this much darker than the shadow (log units, and 3 sd) is not in the sun.
DARKER = 0.05
#: Tile statistics correlate over a few tiles: the standard error of a region's colour
#: from its tiles, as if independent, times this.
CORRELATION_INFLATION = 2.0


@dataclass(frozen=True)
class SurfaceCheck:
    """The verdict of :func:`same_surface`.

    Attributes
    ----------
    same : bool
        No test failed.
    reasons : tuple of str
        Each failed test, for people.
    excess_ratios : (float, float, float) or None
        Measured ``q_c`` of camera R, G, B (None: the colour test could not run), relative
        to luminance's excess, or to green's without a colour matrix.
    band : ((3,), (3,)) or None
        The one-surface band of ``q_c`` (:func:`one_surface_band`); None
        without a colour matrix (only the order of colours is tested then).
    tested : tuple of str
        The tests that ran (``texture``, and ``colour`` or ``colour order``).
    """

    same: bool
    reasons: tuple
    excess_ratios: tuple | None
    band: tuple | None
    tested: tuple


def _colour_parts(image, stats, weights):
    """(region mean camera R, G, B (3,), var of log Y, (3,) var of log chroma) from tiles."""
    names = [n[0].upper() for n in image.channel_names]
    per_tile, means = [], []
    for col in "RGB":
        chans = [c for c, n in enumerate(names) if n == col and stats.counts[c].sum() > 0]
        if not chans:
            return None
        steps = [image.count_step(c) for c in chans]
        # black-subtracted raw means: normalised means over one count
        means.append(float(np.mean([stats.sums[c].sum() / stats.counts[c].sum() / s
                                    for c, s in zip(chans, steps)])))
        with np.errstate(invalid="ignore", divide="ignore"):
            per_tile.append(np.mean([stats.sums[c] / stats.counts[c] / s
                                     for c, s in zip(chans, steps)], axis=0))
    t = np.array(per_tile)
    t = t[:, np.all(np.isfinite(t) & (t > 0), axis=0)]
    means = np.array(means)
    if t.shape[1] < 4:
        return means, 0.0, np.zeros(3)
    y = np.asarray(weights) @ t
    ok = y > 0
    t, y = t[:, ok], y[ok]
    n = max(t.shape[1], 1)
    var_y = float(np.var(np.log(y), ddof=1)) / n if n > 1 else 0.0
    var_c = np.var(np.log(t / y), axis=1, ddof=1) / n if n > 1 else np.zeros(3)
    return means, var_y, var_c


def _colour_test(image, lit, shadow, lit_stats, shadow_stats, no_sun):
    """((q (3,), band (lo, hi) or None, sd (3,)) or None without a sun excess, r_Y, sd of
    log r_Y), or None when the photo cannot tell (no colour).

    Without a colour matrix (a mosaic only: its channels are the camera's) the excess
    ratios are the green's and there is no band, only the order of colours (:func:`_colour_reason`)."""
    w_rgb, _, matrix, fallback = rgb_weights("luminance", image.metadata)
    if matrix is None or fallback:
        if not image.is_mosaic:
            return None
        w_rgb, matrix = (0.0, 1.0, 0.0), None
    if image.is_mosaic:
        pl = _colour_parts(image, lit_stats, w_rgb)
        ps = _colour_parts(image, shadow_stats, w_rgb)
        if pl is None or ps is None:
            return None
        (ml, vyl, vcl), (ms, vys, vcs) = pl, ps
    else:  # demosaiced: the preview's region colours (no tile spread: many blocks)
        ml, ms = image.region_rgb(lit), image.region_rgb(shadow)
        if ml is None or ms is None:
            return None
        vyl = vys = 0.0
        vcl = vcs = np.zeros(3)
    w = np.asarray(w_rgb)
    if not (np.all(ml > 0) and np.all(ms > 0) and w @ ml > 0 and w @ ms > 0):
        return None
    r_c = ml / ms
    r_y = float(w @ ml) / float(w @ ms)
    excess = r_y - no_sun
    if not excess > MIN_EXCESS:
        return None, r_y, CORRELATION_INFLATION * math.sqrt(vyl + vys)
    q = (r_c - no_sun) / excess
    # delta method: q moves with the chroma ratio (r_c / excess per log unit) and with r_Y
    var_log_rho = vcl + vcs
    var_log_y = vyl + vys
    dq_rho = r_c / excess
    dq_y = r_y * no_sun * (1.0 - r_c / r_y) / excess ** 2
    sd = CORRELATION_INFLATION * np.sqrt(dq_rho ** 2 * var_log_rho + dq_y ** 2 * var_log_y)
    if matrix is None:
        return (q, None, sd), r_y, 0.0
    return (q, one_surface_band(matrix), sd), r_y, 0.0


def one_surface_band(matrix):
    """(lo, hi) of the excess ratios of one surface in sun and shade through `matrix`: the
    daylight band of the flags and the low sun's, widened by SURFACE_Q_MARGIN."""
    lo, hi = expected_excess_band(matrix)
    low = np.array([channel_excess_ratios(matrix, xy_to_xyz(d), xy_to_xyz(s_))
                    for d, s_ in LOW_SUN_PAIRS_XY])
    return (np.minimum(lo, low.min(axis=0)) - SURFACE_Q_MARGIN,
            np.maximum(hi, low.max(axis=0)) + SURFACE_Q_MARGIN)


def _colour_reason(q, band, sd):
    """Why the excess ratios `q` are not one surface's in sun and shade, or None."""
    if band is None:  # no matrix: shade is bluer than sun for any surface and camera
        if q[2] - q[0] > SURFACE_Q_MARGIN + 3 * math.hypot(sd[0], sd[2]):
            return (f"the blue ratio's excess is x{q[2]:.2f} of the green's, the red's x{q[0]:.2f}: "
                    "shade is bluer than sun on any surface, so the lit region is bluer than sun "
                    "on the shadow's surface (no colour matrix: only the order of colours is "
                    "tested): sky, water, or two materials")
        return None
    lo, hi = band
    odd = [f"{name} x{q[k]:.2f} (one surface {lo[k]:.2f}-{hi[k]:.2f})"
           for k, name in enumerate("RGB") if q[k] < lo[k] - 3 * sd[k] or q[k] > hi[k] + 3 * sd[k]]
    if not odd:
        return None
    return ("the colour change from lit to shadow is not daylight's from sun to shade "
            f"(channel excess {', '.join(odd)}): sky, water, or two materials")


def _specular(lit_stats, shadow_stats, texture_lit, n_clipped, n_lit):
    """A reason when the lit region's clipped pixels can only be highlights, else None.

    Glints are sparse: a channel clipped throughout (a saturated colour over-exposed) or
    clipping over SPECULAR_MAX_FRACTION of the region is exposure (`clipped` says so)."""
    share = n_clipped / max(n_clipped + n_lit, 1)
    if not SPECULAR_MIN_FRACTION <= share <= SPECULAR_MAX_FRACTION:
        return None
    counts = lit_stats.counts.sum(axis=1)
    if not np.all((counts > 0) | (shadow_stats.counts.sum(axis=1) == 0)) or not np.any(counts > 0):
        return None
    top = float(np.max(lit_stats.sums.sum(axis=1)[counts > 0] / counts[counts > 0]))
    if not 0 < top < math.exp(-SPECULAR_SIGMAS * max(texture_lit, 0.02)):
        return None
    return (f"specular highlights in the lit region ({n_clipped} clipped pixels, its brightest "
            f"channel at {top:.2f} of white with an albedo spread of {texture_lit:.3f}): water, "
            "glass, metal or a wet surface, whose sheen the albedo does not cancel")


def same_surface(image, lit, shadow, lit_stats, shadow_stats, texture_lit, texture_shadow,
                 no_sun=1.0, lit_clipped=0):
    """Whether two regions look like one surface in sun and in shade.

    Parameters
    ----------
    image : LinearImage
    lit, shadow : WindowMask
        The regions (only demosaiced images read their preview colour through them).
    lit_stats, shadow_stats : TileStats
        Tile statistics (coarse ones are enough: a few thousand tiles).
    texture_lit, texture_shadow : float
        Albedo spread of each (:func:`estimator.measure.tiles.texture`).
    no_sun : float
        The ratio without sun, V_lit / V_shadow.
    lit_clipped : int
        Clipped pixels next to the lit region that a region finder left out (those inside
        it are `lit_stats.n_saturated`).

    Returns
    -------
    SurfaceCheck
    """
    reasons, tested = [], ["texture"]
    big, small = max(texture_lit, texture_shadow), min(texture_lit, texture_shadow)
    if (big > MIXED_TEXTURE and big - small > SURFACE_TEXTURE_GAP
            and big > SURFACE_TEXTURE_RATIO * small):
        smooth = "lit" if texture_lit < texture_shadow else "shadow"
        reasons.append(f"the {smooth} region is {big / max(small, 1e-3):.0f}x smoother (albedo "
                       f"spread {texture_lit:.3f} lit, {texture_shadow:.3f} shadow): sky, water "
                       "or another material")
    if spec := _specular(lit_stats, shadow_stats, texture_lit, lit_clipped + lit_stats.n_saturated,
                         int(lit_stats.counts.sum())):
        reasons.append(spec)
    got = _colour_test(image, lit, shadow, lit_stats, shadow_stats, no_sun)
    col, q, band = (got[0] if got else None), None, None
    if got and math.log(got[1] / no_sun) < -max(DARKER, 3 * got[2]):
        reasons.append(f"the lit region is darker than the shadow (ratio {got[1]:.3g}, below the "
                       f"no-sun ratio {no_sun:.3g}): the regions are swapped or not one surface")
    if col is not None:
        q, band, sd = col
        tested.append("colour" if band is not None else "colour order")
        if why := _colour_reason(q, band, sd):
            reasons.append(why)
        q = tuple(float(v) for v in q)
        band = (tuple(band[0]), tuple(band[1])) if band is not None else None
    return SurfaceCheck(same=not reasons, reasons=tuple(reasons), excess_ratios=q, band=band,
                        tested=tuple(tested))


def surface_flags(check):
    """`different_surfaces` for user regions that are not one surface in sun and shade."""
    if check is None or check.same:
        return []
    return [Flag("different_surfaces", "the lit and shadow regions are not one surface in sun "
                 f"and in shade ({'; '.join(check.reasons)}): the albedo does not cancel, so "
                 "the answer is not a solid angle; redraw both regions on one surface on either "
                 "side of a shadow edge (`sunangle pick`)")]


def refuse_unless_one_surface(image, found):
    """`found` (:class:`AutoRegions`) when it is one surface in sun and shade; else
    SegmentationError naming what failed and `sunangle pick` as the way on."""
    check = check_found(image, found)
    if not check.same:
        raise SegmentationError("the regions found are not one surface in sun and in shade ("
                                + "; ".join(check.reasons) + "): the photo may hold no shadow; "
                                "draw the regions with `sunangle pick`, or give --lit and --shadow")
    return found


def check_found(image, found, tile=16):
    """:func:`same_surface` of a region finder's result (:class:`AutoRegions`), from its
    block sums (cached there: the measurement reuses them)."""
    t = found.tile_size(tile)
    lc, _ = coarsen(found.tile_stats(image, "lit", tile), t)
    sc, _ = coarsen(found.tile_stats(image, "shadow", tile), t)
    return same_surface(image, found.lit, found.shadow, lc, sc, texture(lc), texture(sc),
                        lit_clipped=found.n_clipped_blocks * found.block ** 2)
