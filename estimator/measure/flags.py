"""Every flag a measurement can raise, its threshold, and why the threshold is there.

A flag is a machine-readable name with a sentence for people: what went
wrong and what to do. Flags travel inside the result; nothing is dropped
silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..colour.spectral import channel_excess_ratios, surface_chroma_duv, xy_to_xyz
from ..constants import SUN_SOLID_ANGLE_SR

__all__ = ["Flag", "MIN_PIXELS", "MIN_TILES", "MIN_SHADOW_SNR", "COLOURED_DUV",
           "CHANNEL_BAND_MARGIN", "colour_flags", "expected_excess_band",
           "GRADIENT_DELTA_BIC", "MIN_EFFECT", "PENUMBRA_STEP", "MIXED_TEXTURE",
           "MIXED_TEXTURE_GAP", "DISAGREEMENT_MIN", "IMPRECISE",
           "measurement_flags", "illumination_flags", "method_disagreement", "imprecise",
           "FIT_CONFOUNDED", "gradient_confounded",
           "implausible", "PLAUSIBLE_SUN_FACTOR",
           "occluder_reflection", "REFLECTION_VIEW", "REFLECTION_FACE", "REFLECTION_ALBEDO",
           "sky_view_gradient", "SKY_GRADIENT", "occluder_hides_sky", "HIDDEN_SKY_BIAS",
           "shadow_not_shaded"]

#: Fewest pixels and tiles per region for an interval to be trusted (`few_pixels`): with
#: fewer than 10 tiles the cluster variance has under 9 degrees of freedom.
MIN_PIXELS = 400
MIN_TILES = 10
#: Per-pixel shadow SNR below which `low_snr` is raised: a 1% black-level error then
#: moves the ratio by more than 10% of its noise.
MIN_SHADOW_SNR = 10.0
#: u'v' distance from D55 of the lit patch's colour (through the photo's matrix) at and above
#: which `coloured_surface` is raised: below it the luminance error is under 4.4% in 99% of
#: simulated cases, and 99.9% of errors over 5% lie above it (docs/daylight.md, sec. 3).
COLOURED_DUV = 0.02
#: (duv upper bound, 95th percentile of the |error| in Omega) from docs/daylight.md, sec. 3.
COLOURED_ERROR_95 = ((0.03, 0.051), (0.04, 0.062), (0.05, 0.078), (0.06, 0.086), (0.08, 0.11),
                     (0.10, 0.137), (0.15, 0.227), (float("inf"), 0.362))
#: Corner clear-sky daylight pairs (direct xy, sky xy; zenith 0/70 deg, turbidity 0.05/0.5):
#: their excess ratios span those of 360 SPCTRL2 pairs to 0.003 (docs/daylight.md, sec. 2).
DAYLIGHT_PAIRS_XY = (((0.3335, 0.3454), (0.2583, 0.2677)), ((0.3545, 0.3664), (0.2616, 0.2736)),
                     ((0.3460, 0.3556), (0.2982, 0.3140)), ((0.3902, 0.3891), (0.3127, 0.3281)))
#: Widening of the predicted excess-ratio band: holds 100% of simulated neutral cases.
CHANNEL_BAND_MARGIN = 0.05
#: BIC difference above which the data "very strongly" ask for a gradient [Kass & Raftery 1995].
GRADIENT_DELTA_BIC = 10.0
#: Confounding (R^2 of the lit indicator on the gradient terms,
#: :func:`estimator.measure.illumination.step_confounding`) above which a fitted gradient
#: cannot be told from the lit/shadow step: 0.95 is two regions more than 1.5x their width
#: apart (0.75 side by side); fit's interval then spans the constant model's too.
FIT_CONFOUNDED = 0.95
#: Smallest log-ratio change (0.5%) that the gradient and penumbra flags report.
MIN_EFFECT = 0.005
#: Smallest deviation of the edge tiles (2%) that the penumbra flag reports: texture
#: correlated over several tiles makes the residual's standard error optimistic.
PENUMBRA_STEP = 0.02
#: Albedo spread between tiles (log units) above which one region looks textured, and the
#: lit/shadow difference in spread that says "different materials" (`mixed_materials`).
MIXED_TEXTURE = 0.04
MIXED_TEXTURE_GAP = 0.03
#: Smallest gap (2% in log ratio) between the edge pairs and the region means that counts.
DISAGREEMENT_MIN = 0.02
#: Relative half-width of the solid angle's interval, without the band's systematic, above
#: which `imprecise` is raised: a 5% error is then a 4-sigma event, not a silent one.
IMPRECISE = 0.025


@dataclass(frozen=True)
class Flag:
    """A machine-readable warning with a sentence for people."""

    name: str
    message: str

    def to_dict(self):
        return {"name": self.name, "message": self.message}


def _nonlinear(image):
    if image.known_linear:
        return []
    how = ("decoded with the inverse sRGB curve, but camera tone curves are not sRGB"
           if image.approximate else "assumed linear on the user's word")
    return [Flag("nonlinear", f"the source is display encoded or of unknown encoding ({how}): "
                 "the ratio may be badly wrong; measure the camera RAW")]


def _clipped(ls, ss, excluded_clipped):
    parts = []
    for name, st in (("lit", ls), ("shadow", ss)):
        if st.n_saturated:
            tot = st.n_saturated + st.n_pixels
            parts.append(f"{st.n_saturated} of {tot} {name} pixels "
                         f"({100 * st.n_saturated / tot:.1f}%) are saturated and were left out")
    if excluded_clipped:
        parts.append(f"{excluded_clipped} clipped pixels next to the lit region were left out "
                     "by the region finder")
    if not parts:
        return []
    # one flag however many regions clipped: flags are unique by name
    return [Flag("clipped", "; ".join(parts) + "; the mean of the rest is biased low if the "
                 "brightest pixels were clipped: lower the exposure")]


def _invalid(ls, ss):
    parts = [f"{st.n_invalid} of {st.n_invalid + st.n_pixels + st.n_saturated} {name} pixels"
             for name, st in (("lit", ls), ("shadow", ss)) if st.n_invalid]
    if not parts:
        return []
    return [Flag("invalid_pixels", " and ".join(parts) + " hold no usable value (NaN, infinite "
                 "or impossibly negative) and were left out: check the file's export")]


def _few_pixels(ls, ss):
    n_tiles = min(ls.n_tiles, ss.n_tiles)
    if min(ls.n_pixels, ss.n_pixels) < MIN_PIXELS or n_tiles < MIN_TILES:
        return [Flag("few_pixels", f"only {ls.n_pixels} lit and {ss.n_pixels} shadow pixels in "
                     f"{n_tiles} tiles; the interval is unreliable: use larger regions")]
    return []


def _low_snr(snr):
    if snr < MIN_SHADOW_SNR:
        return [Flag("low_snr", f"the shadow's per-pixel signal-to-noise ratio is {snr:.1f} "
                     f"(< {MIN_SHADOW_SNR:g}): the shadow is near the noise floor, where "
                     "black-level errors bias the ratio; expose longer")]
    return []


def _mixed_materials(tex_l, tex_s):
    big, small = max(tex_l, tex_s), min(tex_l, tex_s)
    if big > MIXED_TEXTURE and big - small > max(MIXED_TEXTURE_GAP, 0.5 * big):
        return [Flag("mixed_materials", f"albedo varies {tex_l:.3f} (lit) vs {tex_s:.3f} "
                     "(shadow) in log units between tiles: the regions may cover different "
                     "materials; use --method edge or redraw them on one surface")]
    return []


def _ratio_near_one(ci, no_sun):
    if ci[0] <= no_sun:
        return [Flag("ratio_near_one", f"the ratio's interval reaches {ci[0]:.3f}, at or below "
                     f"the no-sun ratio {no_sun:.3g}: the data do not rule out 'no sun'; the "
                     "solid angle's lower bound is 0")]
    return []


def measurement_flags(image, ls, ss, estimate, ci, snr, texture_lit, texture_shadow,
                      no_sun_ratio, method, excluded_clipped=0):
    """The flags of a ratio measurement, in a fixed order.

    Parameters
    ----------
    image : LinearImage
    ls, ss : TileStats
        Lit and shadow statistics the estimate used.
    estimate : Estimate
    ci : (float, float)
        The ratio's interval.
    snr : float
        Per-pixel SNR of the shadow.
    texture_lit, texture_shadow : float
        Albedo spread between tiles (:func:`estimator.measure.tiles.texture`).
    no_sun_ratio : float
        The ratio with no sun, V_lit / V_shadow.
    method : Estimator
    excluded_clipped : int
        Clipped pixels a region finder left out.
    """
    flags = (_nonlinear(image) + _invalid(ls, ss) + _clipped(ls, ss, excluded_clipped)
             + _few_pixels(ls, ss)
             + _low_snr(snr))
    if not method.cancels_albedo:
        flags += _mixed_materials(texture_lit, texture_shadow)
    return flags + _ratio_near_one(ci, no_sun_ratio)


def illumination_flags(fit, method, log_r):
    """`illumination_gradient` and `penumbra` from the illumination fit (None: no flags)."""
    if fit is None:
        return []
    flags = []
    if not method.models_gradient and fit.surface != "constant" and fit.delta_bic > GRADIENT_DELTA_BIC:
        shift = fit.log_ratio - log_r
        # against the fit's own error: the constant model's interval is widened by the
        # very gradient it ignores (the blocking reads it as correlated texture)
        if abs(shift) > max(3 * fit.log_ratio_se, MIN_EFFECT):
            flags.append(Flag("illumination_gradient",
                              f"the illumination varies smoothly across the regions (a {fit.surface} "
                              f"surface is preferred by BIC, delta {fit.delta_bic:.0f}); with it the "
                              f"ratio is {math.exp(fit.log_ratio):.4f}, not {math.exp(log_r):.4f} "
                              f"(vignetting or a sky gradient): {_gradient_remedy(fit)}"))
    el, es = fit.edge_residual_lit, fit.edge_residual_shadow
    if (el < -max(3 * fit.edge_residual_se_lit, PENUMBRA_STEP)
            or es > max(3 * fit.edge_residual_se_shadow, PENUMBRA_STEP)):
        flags.append(Flag("penumbra", f"the tiles nearest the shadow edge deviate (lit "
                          f"{100 * el:+.1f}%, shadow {100 * es:+.1f}% against the rest): the "
                          "regions reach into the penumbra; keep them further from the edge"))
    return flags


def _gradient_remedy(fit):
    remedy = ("divide the vignetting out with a flat frame (--vignetting flat --flat FILE) or "
              "the lens profile (--vignetting lensfun)")
    if getattr(fit, "step_confounding", 0.0) > FIT_CONFOUNDED:
        return (f"--method fit cannot tell this gradient from the lit/shadow step here (the "
                f"regions are far apart: position explains {100 * fit.step_confounding:.0f}% of "
                f"which region a tile is in); {remedy}, or draw the regions closer together")
    return f"use --method fit, or {remedy}"


def gradient_confounded(fit, widened):
    """`gradient_confounded` for the fit method when its gradient cannot be told from the step."""
    if fit is None or fit.surface == "constant" or not fit.step_confounding > FIT_CONFOUNDED:
        return []
    return [Flag("gradient_confounded", f"the fitted {fit.surface} gradient cannot be told from "
                 f"the lit/shadow step (the regions are far apart: position explains "
                 f"{100 * fit.step_confounding:.0f}% of which region a tile is in, above "
                 f"{100 * FIT_CONFOUNDED:.0f}%), so the interval "
                 + ("was widened to hold the constant model's too" if widened else
                    "holds the constant model's")
                 + "; divide the vignetting out with a flat frame (--vignetting flat --flat FILE) "
                 "or the lens profile (--vignetting lensfun), or draw the regions closer together")]


def method_disagreement(edge, means):
    """Edge pairs against region means (both Estimates): the pairs sit nearest the penumbra."""
    gap = edge.log_ratio - means.log_ratio
    if abs(gap) > max(3 * math.sqrt(edge.var + means.var), DISAGREEMENT_MIN):
        return [Flag("method_disagreement",
                     f"the edge pairs give {math.exp(edge.log_ratio):.4f} but the region means "
                     f"{math.exp(means.log_ratio):.4f}: the regions may reach into the penumbra "
                     "(the pairs are nearest it; then trust the means) or cover different "
                     "materials (then trust the pairs)")]
    return []


#: Plausible solid angles as multiples of the real sun's (6.8e-5 sr from Earth): the K of
#: real skies spans about 0.2x-5x the textbook 300,000 (a hazy or bright sky to a deep blue
#: one), so an estimate outside this band is not explained by K's uncertainty alone.
PLAUSIBLE_SUN_FACTOR = (0.2, 5.0)


def implausible(estimate):
    """`implausible_solid_angle` when the estimate is outside 0.2x-5x the real sun, naming what
    to check: K, the sun angle or the regions, with the value each would need."""
    sun = getattr(estimate, "sun", None)
    sun_sr = sun.solid_angle_sr if sun is not None else SUN_SOLID_ANGLE_SR
    om = estimate.solid_angle_sr
    f = om / sun_sr
    lo, hi = PLAUSIBLE_SUN_FACTOR
    if lo <= f <= hi:
        return []
    return [Flag("implausible_solid_angle", f"the solid angle {om:.3g} sr is {f:.2g}x the real "
                 f"sun's ({sun_sr:.3g} sr), outside the {lo:g}x-{hi:g}x that the K of real skies "
                 f"allows: check {'; '.join(_implausible_checks(estimate, f))}")]


def _implausible_checks(estimate, f):
    """What could move the estimate by the factor `f` and how far, most likely first."""
    model = getattr(estimate, "model", None)
    k = getattr(estimate, "luminance_ratio", None)
    r = getattr(estimate, "ratio", None)
    what = f"a ratio of {r:.3g} is " if r is not None else "this is "
    if f < 1:
        what += ("a faint shadow: the shadow region catches sun or light reflected from nearby, "
                 "the lit one is partly shaded, or they are not one surface in sun and shade; "
                 "redraw them with `sunangle pick`")
    else:
        what += ("a deep shadow: the shadow's sky is hidden (give --sky-view-shadow) or the "
                 "shadow region is a darker material than the lit one")
    out = [f"the regions ({what})"]
    if model is not None:
        cos_i = math.cos(model.incidence_rad)
        need = cos_i * f  # Omega goes as 1/cos(i): the cosine that gives the real sun
        if need <= 1.0:
            what = ("assumed" if model.incidence_source == "assumed" else "given")
            hint = " (give --sun-zenith, or the photo's time and place)" if what == "assumed" else ""
            out.append(f"the sun angle (incidence {math.degrees(model.incidence_rad):.1f} deg "
                       f"{what}; the real sun needs {math.degrees(math.acos(need)):.1f} deg){hint}")
    if k is not None:
        out.append(f"K (--luminance-ratio {k:.3g}; the real sun needs {k * f:.3g})")
    else:
        out.append("K (--luminance-ratio)")
    return out


#: Share of the shadow's projected hemisphere an occluder may fill before its reflection is
#: flagged (`occluder_reflection`): a card of a tenth of its height fills 0.3%, 0.3x fills 2.8%.
REFLECTION_VIEW = 0.02
#: Irradiance of the occluder's faces that the shadow sees, over the whole sky's horizontal
#: irradiance (a shaded face lit by sky and sunlit ground; issue 25's path-traced box: ~0.9).
REFLECTION_FACE = (0.5, 1.5)
#: Albedos the bias range is given for when the geometry names none.
REFLECTION_ALBEDO = (0.2, 0.6)


def occluder_reflection(ratio, fraction_lit, fraction_shadow, occluder_view, albedo=None):
    """`occluder_reflection` when a non-black occluder fills over REFLECTION_VIEW of the shadow's
    view: its reflected light (not modelled) brightens the shadow and lowers the solid angle.

    The shadow gains ``rho * E_face * (1 - V_s)``, E_face in REFLECTION_FACE x E_sky; the
    ratio falls by that factor, and Omega ~ r F_s - F_l by ``r F_s eps / (1 + eps)``.
    """
    if not occluder_view > REFLECTION_VIEW or albedo == 0:
        return []
    rho = (albedo, albedo) if albedo is not None else REFLECTION_ALBEDO
    eps = [a * e * occluder_view / fraction_shadow for a, e in zip(rho, REFLECTION_FACE)]
    signal = ratio * fraction_shadow - fraction_lit
    if not signal > 0:
        return []
    bias = [-(ratio * fraction_shadow * e / (1 + e)) / signal for e in eps]
    which = f"albedo {albedo:g}" if albedo is not None else "albedo 0.2-0.6"
    return [Flag("occluder_reflection",
                 f"the occluder fills {100 * occluder_view:.1f}% of the shadow's view; light it "
                 f"reflects into the shadow is not modelled: for {which} the shadow is "
                 f"{100 * eps[0]:.1f}-{100 * eps[1]:.1f}% brighter and the solid angle "
                 f"{100 * bias[1]:+.1f}% to {100 * bias[0]:+.1f}%; use a dark occluder, or "
                 "give \"albedo\": 0 in its geometry if it is black")]


#: Change in Omega (2%) that F's range across a patch could cause a method reading only part
#: of it (median: the middle, edge and fit: the strip next to the other region).
SKY_GRADIENT = 0.02


def sky_view_gradient(method, ratio, fraction_lit, fraction_shadow, spread):
    """`sky_view_gradient` when the geometry's sky fraction varies across a patch enough that a
    method reading part of it (median, edge, fit) may be off by over SKY_GRADIENT; the mean
    uses the area mean and is not flagged. `spread` is F's (lit, shadow) range."""
    signal = ratio * fraction_shadow - fraction_lit
    if method == "mean" or not signal > 0:
        return []
    worst = (ratio * spread[1] / 2 + spread[0] / 2) / signal
    if not worst > SKY_GRADIENT:
        return []
    part = "the middle of each region" if method == "median" else "the strip along the edge"
    return [Flag("sky_view_gradient",
                 f"the occluder's sky fraction varies by {spread[1]:.3f} across the shadow and "
                 f"{spread[0]:.3f} across the lit region (a gradient of sky view, not of "
                 f"material): --method {method} reads {part}, where F is not the area mean, "
                 f"so its answer can be off by up to {100 * worst:.0f}%; use --method mean")]


def shadow_not_shaded(shadow_sunlit, sun_given):
    """`shadow_not_shaded` when the regions file's geometry, with the sun where the model put
    it, leaves the sun visible from the shadow patch: the geometry or the sun's position is
    wrong, and so are the sky fractions computed from them."""
    if not shadow_sunlit:
        return []
    where = ("at the sun angle given" if sun_given else
             "with the sun at the zenith, as assumed when no sun angle is given")
    return [Flag("shadow_not_shaded",
                 f"the regions file's geometry does not hide the sun from the shadow patch {where}: "
                 "its sky fractions describe another scene; give --sun-zenith and --sun-azimuth "
                 "(or a photo with time and GPS), or check the geometry's sizes and positions")]


#: Bias of the textbook answer (1%) from the sky a plate-like occluder of the shadow's
#: footprint hides, above which `occluder_hides_sky` is raised (docs/physics.md section 7).
HIDDEN_SKY_BIAS = 0.01


def occluder_hides_sky(fractions, biases, size_m, height_m):
    """`occluder_hides_sky` when a plate of the shadow's footprint (size_m = (w, l)) at
    height_m would bias the answer by over HIDDEN_SKY_BIAS under a uniform or a clear sky."""
    if not max(biases) > HIDDEN_SKY_BIAS:
        return []
    return [Flag("occluder_hides_sky",
                 f"the shadow is {size_m[0]:.2g} x {size_m[1]:.2g} m under an occluder "
                 f"{height_m:.2g} m high: if it is plate-like it hides {100 * (1 - fractions[0]):.1f}% "
                 f"of a uniform sky and {100 * (1 - fractions[1]):.1f}% of a clear sky's light "
                 f"from the shadow, and the answer is {100 * biases[0]:+.1f}% to "
                 f"{100 * biases[1]:+.1f}% high: give --footprint (with --sky clear on a clear "
                 "day), or describe the occluder in the regions file's geometry")]


def imprecise(estimate):
    """`imprecise` when the solid angle's statistical interval is wider than +/-IMPRECISE.

    `estimate` is solved from the ratio's statistical interval (and K's interval).
    """
    ci = estimate.solid_angle_ci_sr
    if ci is not None and (ci[1] - ci[0]) / 2 > IMPRECISE * estimate.solid_angle_sr:
        return [Flag("imprecise", f"the solid angle's statistical interval [{ci[0]:.3g}, "
                     f"{ci[1]:.3g}] sr spans more than +/-{100 * IMPRECISE:g}%: do not read the "
                     "estimate to better than that")]
    return []


def expected_excess_band(xyz_to_camera):
    """(lo, hi) per camera colour R, G, B of ``q_c = (r_c - b) / (r_Y - b)`` in clear daylight.

    Predicted from the photo's matrix on the corner daylight pairs, widened by
    CHANNEL_BAND_MARGIN, and stretched to 1 +/- the margin: a sun and a sky of one colour
    (a very hazy sky, or a grey-world synthetic scene) give every channel the same ratio,
    and rounding moves a noise-free channel a little off it.
    """
    q = np.array([channel_excess_ratios(xyz_to_camera, xy_to_xyz(d), xy_to_xyz(s_))
                  for d, s_ in DAYLIGHT_PAIRS_XY])
    lo = np.minimum(q.min(axis=0), 1.0) - CHANNEL_BAND_MARGIN
    hi = np.maximum(q.max(axis=0), 1.0) + CHANNEL_BAND_MARGIN
    return lo, hi


def _lit_camera_rgb(image, channels):
    """Black-subtracted raw means [DN] of the lit region per camera colour R, G, B."""
    out = []
    for colour in "RGB":
        vals = [ch.lit_mean / image.count_step(image.channel_names.index(ch.channel))
                for ch in channels if ch.channel[0].upper() == colour]
        if not vals:
            return None
        out.append(float(np.mean(vals)))
    return np.array(out)


def colour_flags(image, band, ratio, channels, no_sun_ratio, lit=None):
    """`no_colour_matrix`, `coloured_surface` and `channel_disagreement` of a luminance measurement.

    A mosaic has per-channel means and ratios; demosaiced data (rgb/half modes,
    EXR, TIFF) only the lit region's mean colour from their preview, so the channel
    check needs a mosaic.
    """
    if band is None or band.name != "luminance":
        return []
    if band.fallback:
        return [Flag("no_colour_matrix", "the photo carries no colour matrix (LibRaw does not "
                     "know this camera), so the ratio is v0.1's channel mix, not luminance: on a "
                     "clear day that reads the solid angle 10-20% low; convert the RAW to DNG "
                     "(Adobe DNG Converter writes the matrix) or measure with --band green "
                     "knowing it is low too")]
    if band.xyz_to_camera is None:
        return []
    if not image.is_mosaic:
        rgb = image.region_rgb(lit) if lit is not None else None
        if rgb is None or not np.all(rgb > 0):
            return []
        return _coloured(surface_chroma_duv(rgb, band.xyz_to_camera))
    rgb = _lit_camera_rgb(image, channels)
    if rgb is None or not np.all(rgb > 0):
        return []
    flag = _coloured(surface_chroma_duv(rgb, band.xyz_to_camera))
    return flag or _channel_disagreement(band, ratio, channels, no_sun_ratio)


def _coloured(duv):
    if duv < COLOURED_DUV:
        return []
    err = next(e for bound, e in COLOURED_ERROR_95 if duv < bound)
    return [Flag("coloured_surface", f"the lit surface is coloured (u'v' {duv:.3f} from "
                 f"white, >= {COLOURED_DUV:g}): a camera's 3x3 luminance is off by up to "
                 f"~{100 * err:.0f}% in the solid angle on such colours; measure on a "
                 "neutral surface: concrete, asphalt, paper, a grey card")]


def _channel_disagreement(band, ratio, channels, no_sun_ratio):
    excess = ratio - no_sun_ratio
    if not excess > 0:
        return []
    lo, hi = expected_excess_band(band.xyz_to_camera)
    odd = []
    for ch in channels:
        k = "RGB".find(ch.channel[0].upper())
        if k < 0:
            continue
        q = (ch.ratio - no_sun_ratio) / excess
        sd = (ch.ratio_ci[1] - ch.ratio_ci[0]) / (2 * 1.96) / excess
        if q < lo[k] - 3 * sd or q > hi[k] + 3 * sd:
            odd.append(f"{ch.channel} {ch.ratio:.3f} (excess x{q:.2f}, daylight "
                       f"{lo[k]:.2f}-{hi[k]:.2f})")
    if not odd:
        return []
    return [Flag("channel_disagreement", "a channel's ratio is outside what any clear-sky "
                 f"sun and sky give ({'; '.join(odd)}): coloured or artificial light, a "
                 "colour cast from a nearby surface, or mixed materials")]
