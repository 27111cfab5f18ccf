"""Measure the lit/shadow ratio of two regions: statistics -> estimator -> interval -> flags.

The estimators themselves live in :mod:`estimator.measure.estimators` (one function
per method, registered in ``METHODS``), the tile statistics in
:mod:`estimator.measure.tiles`, and every flag with its threshold in
:mod:`estimator.measure.flags`. Intervals use Student's t with the estimator's
degrees of freedom on the log ratio.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..colour.bands import evidence_systematic, image_band
from ..errors import RegionError
from ..stats.robust import t_quantile
from . import estimators
from ._parallel import both
from .flags import (FIT_CONFOUNDED, colour_flags, gradient_confounded, illumination_flags,
                    measurement_flags, method_disagreement)
from .illumination import fit_illumination
from .surface import same_surface, surface_flags
from .tiles import check_disjoint, coarsen, region_tile_stats, texture

__all__ = ["ChannelRatio", "RatioMeasurement", "measure_ratio", "region_stats",
           "MAX_INVALID_FRACTION"]

#: Above this fraction of unusable pixels a region is refused, not measured and flagged.
MAX_INVALID_FRACTION = 0.5
#: Fewest usable pixels a region may have (4 of each Bayer colour): fewer give no variance.
MIN_REGION_PIXELS = 16


@dataclass(frozen=True)
class ChannelRatio:
    """Ratio measured in one CFA channel. [unitless]"""

    channel: str
    ratio: float
    ratio_ci: tuple
    n_lit: int
    n_shadow: int
    lit_mean: float
    shadow_mean: float

    def to_dict(self):
        return {"channel": self.channel, "ratio": self.ratio, "ratio_ci": list(self.ratio_ci),
                "n_lit": self.n_lit, "n_shadow": self.n_shadow,
                "lit_mean": self.lit_mean, "shadow_mean": self.shadow_mean}


@dataclass(frozen=True)
class RatioMeasurement:
    """Lit/shadow ratio with its interval, per-channel values and flags.

    Attributes
    ----------
    ratio : float
        Combined lit/shadow ratio. [unitless]
    ratio_ci : (float, float)
        Confidence interval (``confidence``) of the ratio.
    method : str
    channels : tuple of ChannelRatio
    flags : tuple of Flag
    n_lit, n_shadow : int
        Pixels used (saturated pixels left out).
    n_lit_saturated, n_shadow_saturated : int
        Pixels left out because they clipped.
    shadow_snr : float
        Per-pixel signal-to-noise ratio of the shadow region.
    lit_level, shadow_level : float
        Mean values (1.0 = white level).
    n_tiles : int
        Independent tiles behind the interval.
    """

    ratio: float
    ratio_ci: tuple
    method: str
    confidence: float
    channels: tuple
    flags: tuple
    n_lit: int
    n_shadow: int
    n_lit_saturated: int
    n_shadow_saturated: int
    shadow_snr: float
    lit_level: float
    shadow_level: float
    n_tiles: int
    log_ratio_se: float
    texture_lit: float = 0.0
    texture_shadow: float = 0.0
    illumination: object = None  # IlluminationFit or None
    band: object = None          # estimator.colour.bands.Band
    log_ratio_se_statistical: float = float("nan")
    ratio_ci_statistical: tuple | None = None  # without the band's systematic
    surface: object = None       # estimator.measure.surface.SurfaceCheck
    band_systematic: float = 0.0  # the band's 95% systematic in Omega, from the channels' spread

    @property
    def flag_names(self):
        return [f.name for f in self.flags]

    def to_dict(self):
        return {
            "ratio": self.ratio, "ratio_ci": list(self.ratio_ci), "method": self.method,
            "confidence": self.confidence,
            "channels": [c.to_dict() for c in self.channels],
            "flags": self.flag_names, "flag_messages": [f.message for f in self.flags],
            "n_lit": self.n_lit, "n_shadow": self.n_shadow,
            "n_lit_saturated": self.n_lit_saturated,
            "n_shadow_saturated": self.n_shadow_saturated,
            "shadow_snr": self.shadow_snr, "lit_level": self.lit_level,
            "shadow_level": self.shadow_level, "n_tiles": self.n_tiles,
            "log_ratio_se": self.log_ratio_se,
            "texture_lit": self.texture_lit, "texture_shadow": self.texture_shadow,
            "image_model": self.illumination.surface if self.illumination else None,
            "image_model_delta_bic": self.illumination.delta_bic if self.illumination else None,
            "band": self.band.name if self.band else None,
            "band_source": self.band.source if self.band else None,
            "band_systematic": self.band_systematic,
            "log_ratio_se_statistical": self.log_ratio_se_statistical,
            "ratio_ci_statistical": (list(self.ratio_ci_statistical)
                                     if self.ratio_ci_statistical else None),
        }


#: Regions at least this large are summed at the default tile, and the edge method's
#: half-size tiles only in strips along the edge (4x fewer tiles to sum, merge and
#: search; the same pairs). Smaller ones keep the half-size tiles everywhere, so a small
#: region's tile count (the `few_pixels` flag) is unchanged.
EDGE_STRIP_MIN_PIXELS = 1 << 20


def region_stats(image, lit, shadow, tile):
    """Tile statistics of the lit and shadow regions (in two threads)."""
    return both(lambda wm: region_tile_stats(image, wm, tile), lit, shadow)


def _interval(log_r, var, dof, confidence):
    se = math.sqrt(var) if var >= 0 else float("nan")
    q = t_quantile(confidence, dof)
    return se, (math.exp(log_r - q * se), math.exp(log_r + q * se))


def _check_usable(ls, ss):
    """RegionError for regions that are mostly invalid, too small, or wholly clipped."""
    for name, st in (("lit", ls), ("shadow", ss)):
        if st.n_invalid > MAX_INVALID_FRACTION * (st.n_invalid + st.n_pixels + st.n_saturated):
            raise RegionError(f"{st.n_invalid} of the {name} region's pixels hold no usable value "
                              "(NaN, infinite or impossibly negative): the file is corrupt or "
                              "badly exported; re-export it or choose another region")
        if 0 < st.n_pixels < MIN_REGION_PIXELS:
            raise RegionError(f"the {name} region has only {st.n_pixels} usable pixels; a ratio "
                              f"with an interval needs at least {MIN_REGION_PIXELS}: draw it larger")
        if st.n_pixels == 0:
            raise RegionError(f"every pixel of the {name} region is saturated (clipped); "
                              "nothing is left to measure: choose another region or photo")
    if not np.any((ls.counts.sum(axis=1) > 0) & (ss.counts.sum(axis=1) > 0)):
        raise RegionError("the lit and shadow regions share no colour channel of the sensor's "
                          "colour filter (a region one pixel wide or tall sees only some "
                          "colours): draw both at least 2 px wide and tall")


def _variances(image, ls, ss, result, band, ratio, no_sun, systematic=None):
    """(statistical, systematic) variance of log r.

    Statistical: the estimator's, plus integer coding and a flat frame's noise.
    Systematic: the band's (the 3x3 matrix's luminance error is relative in Omega,
    i.e. in r - no_sun; a 95% bound, added in quadrature).
    """
    var = result.var + _quantisation_var(image, ls, ss)
    if image.gain is not None:  # the flat's own noise, in both regions' correction
        var += 2.0 * float(getattr(image.gain, "rel_sd", 0.0)) ** 2
    if systematic is None:  # as wide as the channels' evidence of colour (colour.bands)
        systematic = evidence_systematic(band, _channel_logs(result, image), ratio, no_sun)
    sys_sd = systematic / 1.96 * max(ratio - no_sun, 0.0) / ratio
    return var, sys_sd ** 2


def _channel_logs(result, image):
    """(channel name, ratio, variance of its log) of the estimator's channels."""
    return [(image.channel_names[c.channel], math.exp(c.log_ratio), c.var) for c in result.channels]


def _channel_ratios(image, ls, ss, result, confidence):
    return tuple(
        ChannelRatio(channel=image.channel_names[c.channel], ratio=math.exp(c.log_ratio),
                     ratio_ci=_interval(c.log_ratio, c.var, c.dof, confidence)[1],
                     n_lit=int(ls.counts[c.channel].sum()), n_shadow=int(ss.counts[c.channel].sum()),
                     lit_mean=float(c.lit_mean), shadow_mean=float(c.shadow_mean))
        for c in result.channels)


def _with_constant_model(inp, est, result, no_sun, confidence, intervals):
    """(se, ci, se_stat, ci_stat, widened): a gradient fit's `intervals` (the same four),
    widened to hold the constant model's (the region means') when the gradient cannot be
    told from the step (FIT_CONFOUNDED) or when the constant model cannot rule out 'no sun':
    a fitted gradient never manufactures a sun signal the region means do not show.
    Other methods' intervals are returned as they are."""
    se, ci, se_stat, ci_stat = intervals
    if not est.models_gradient:
        return se, ci, se_stat, ci_stat, False
    illum = inp.illumination
    confounded = (illum is not None and illum.surface != "constant"
                  and illum.step_confounding > FIT_CONFOUNDED)
    mean = estimators.estimate_mean(inp)
    var, sys_var = _variances(inp.image, inp.lit_stats, inp.shadow_stats, mean, inp.band,
                              math.exp(mean.log_ratio), no_sun)
    const = _interval(mean.log_ratio, var + sys_var, mean.dof, confidence)[1]
    if not (confounded or const[0] <= no_sun):
        return se, ci, se_stat, ci_stat, False
    const_stat = _interval(mean.log_ratio, var, mean.dof, confidence)[1]
    new, new_stat = ((min(a[0], b[0]), max(a[1], b[1])) for a, b in ((ci, const), (ci_stat, const_stat)))
    if new == tuple(ci) and new_stat == tuple(ci_stat):
        return se, ci, se_stat, ci_stat, False
    q = t_quantile(confidence, result.dof)  # the interval's half-width in log units, as an se
    return math.log(new[1] / new[0]) / (2 * q), new, math.log(new_stat[1] / new_stat[0]) / (2 * q), \
        new_stat, True


def _quantisation_var(image, ls, ss):
    """Variance of log r from integer coding that noise does not dither (8-bit files).

    Where the noise is below one code value every pixel of a smooth patch rounds the
    same way, so the mean carries the rounding error (sd = step / sqrt(12)) whole.
    """
    step = image.value_step
    if not step:
        return 0.0
    var = 0.0
    for st in (ls, ss):
        if not st.noise_sigma >= step and st.level > 0:
            var += (step / math.sqrt(12.0) / st.level) ** 2
    return var


def measure_ratio(image, lit, shadow, method="mean", *, tile=16, confidence=0.95,
                  sky_view_lit=1.0, sky_view_shadow=1.0, excluded_clipped=0, stats=None,
                  band="luminance"):
    """Measure the lit/shadow ratio of two regions of a linear image.

    Parameters
    ----------
    image : LinearImage
    lit, shadow : WindowMask
        Regions in data pixels (see :func:`estimator.measure.regions.to_window_mask`).
    method : str
        A name in :data:`estimator.measure.estimators.METHODS`.
    tile : int
        Tile size for the cluster-robust interval (the method may halve it). [px]
    confidence : float
        Coverage of the interval.
    sky_view_lit, sky_view_shadow : float
        Only to decide whether the interval leaves room for "no sun".
    excluded_clipped : int
        Clipped pixels a region finder already left out (they bias the rest too).
    stats : (TileStats, TileStats), optional
        Precomputed lit and shadow tile statistics at `tile` px (from the region
        finder's block sums); not for methods that read pixels.
    band : str
        What the ratio is of: ``luminance`` (CIE Y, default), ``green``, ``red``,
        ``blue`` or ``channels`` (see :mod:`estimator.colour.bands`).

    Returns
    -------
    RatioMeasurement

    Raises
    ------
    RegionError
        Empty regions (after leaving out clipped pixels), or a method that
        cannot work with these regions.
    """
    est = estimators.get(method)
    if image.is_mosaic and tile % image.cfa_period:
        raise RegionError(f"tile size {tile} must be a multiple of the CFA period")
    check_disjoint(lit, shadow)
    edge_tile = None
    if stats is None:
        fine = est.tile_size(tile, image.cfa_period)
        if 2 * fine == tile and min(lit.count, shadow.count) >= EDGE_STRIP_MIN_PIXELS:
            edge_tile = fine  # the method sums its fine tiles along the edge only
        else:
            tile = fine
        stats = region_stats(image, lit, shadow, tile)
    ls, ss = stats
    _check_usable(ls, ss)
    # the surface fit, the texture check and the mean need ~1500 tiles, not 40,000
    (lc, tile_lc), (sc, tile_sc) = coarsen(ls, tile), coarsen(ss, tile)
    bnd = image_band(image, band)
    illum = fit_illumination(lc, sc, max(tile_lc, tile_sc), image.shape, weights=bnd.weights,
                             pitches=(tile_lc, tile_sc))
    inp = estimators.EstimatorInput(image, lit, shadow, ls, ss, tile, lc, sc, (tile_lc, tile_sc),
                                    illum, bnd, edge_tile)
    result = est.function(inp)
    if not result.channels or not math.isfinite(result.log_ratio):
        raise RegionError("the shadow region has no positive signal (all at or below the "
                          "black level): the photo is too dark to measure")
    ratio, no_sun = math.exp(result.log_ratio), sky_view_lit / sky_view_shadow
    systematic = evidence_systematic(bnd, _channel_logs(result, image), ratio, no_sun)
    var, sys_var = _variances(image, ls, ss, result, bnd, ratio, no_sun, systematic)
    se, ci = _interval(result.log_ratio, var + sys_var, result.dof, confidence)
    se_stat, ci_stat = _interval(result.log_ratio, var, result.dof, confidence)
    se, ci, se_stat, ci_stat, widened = _with_constant_model(inp, est, result, no_sun, confidence,
                                                             (se, ci, se_stat, ci_stat))
    channels = _channel_ratios(image, ls, ss, result, confidence)
    snr = ss.level / ss.noise_sigma if ss.noise_sigma > 0 else float("inf")
    tex_l, tex_s = texture(lc), texture(sc)
    flags = measurement_flags(image, ls, ss, result, ci, snr, tex_l, tex_s, no_sun, est,
                              excluded_clipped)
    flags += colour_flags(image, bnd, ratio, channels, no_sun, lit)
    surface = same_surface(image, lit, shadow, lc, sc, tex_l, tex_s, no_sun, excluded_clipped)
    flags += surface_flags(surface)
    flags += illumination_flags(illum, est, result.log_ratio)
    flags += gradient_confounded(illum, widened) if est.models_gradient else []
    if est.cancels_albedo:
        flags += method_disagreement(result, estimators.estimate_mean(inp))
    return RatioMeasurement(
        ratio=ratio, ratio_ci=ci, method=method, confidence=confidence, channels=channels,
        flags=tuple(flags), n_lit=ls.n_pixels, n_shadow=ss.n_pixels,
        n_lit_saturated=ls.n_saturated, n_shadow_saturated=ss.n_saturated,
        shadow_snr=float(snr), lit_level=ls.level, shadow_level=ss.level,
        n_tiles=result.n_units or min(ls.n_tiles, ss.n_tiles),
        log_ratio_se=se, texture_lit=tex_l, texture_shadow=tex_s, illumination=illum, band=bnd,
        log_ratio_se_statistical=se_stat, ratio_ci_statistical=ci_stat, surface=surface,
        band_systematic=systematic)
