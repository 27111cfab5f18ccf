"""Automatic lit and shadow regions: one surface in sun and in shade, or a refusal.

Blocks of the image are thresholded on log value (Otsu), cleaned up, the edge band, clipped
blocks and the noise floor left out; what is found must pass the same-surface check
(:mod:`estimator.measure.surface`). See :func:`find_regions`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import SegmentationError
from .blockmap import binary_opening_cross, distance_to, gaussian_nearest, largest_component, otsu_threshold
from .surface import refuse_unless_one_surface
from .tiles import TileStats, WindowMask, block_stats, merge_grid, noise_sigma

__all__ = ["AutoRegions", "find_regions"]

@dataclass(frozen=True)
class AutoRegions:
    """Regions found by :func:`find_regions`, with what was left out and why.

    Attributes
    ----------
    lit, shadow : WindowMask
        Full-data windows.
    labels : (m, n) uint8 ndarray
        Block map: 0 not used, 1 shadow, 2 lit, 3 edge band (penumbra), 4 clipped, 5 noise floor.
    block : int
        Data pixels per label-map block along each axis.
    threshold_log : float
        Otsu threshold on the natural log of the block values.
    separation : float
        Distance between the two class means in pooled standard deviations.
    band_blocks : int
        Half-width of the excluded edge band. [blocks]
    n_clipped_blocks : int
        Blocks of the lit class left out because they clipped.
    """

    lit: WindowMask
    shadow: WindowMask
    labels: np.ndarray = field(repr=False)
    block: int
    threshold_log: float
    separation: float
    band_blocks: int
    n_clipped_blocks: int = 0
    block_sums: np.ndarray = field(default=None, repr=False)
    block_counts: np.ndarray = field(default=None, repr=False)
    _stats: dict = field(default_factory=dict, repr=False, compare=False)  # tile_stats' cache

    LABELS = {0: "not used", 1: "shadow", 2: "lit", 3: "edge band", 4: "clipped",
              5: "noise floor"}

    def tile_size(self, tile=16):
        """Tile pitch used by :meth:`tile_stats`: whole blocks, at least `tile` px. [px]"""
        return self.block * max(1, -(-tile // self.block))

    def tile_stats(self, image, which, tile=16):
        """TileStats of the lit or shadow blocks from the block sums: no pixel pass.

        Blocks are merged k x k into tiles of at least `tile` pixels, so a tile
        mean is never a single noisy pixel (its log would be biased).
        """
        if (which, tile) in self._stats:  # the same-surface check summed them already
            return self._stats[which, tile]
        k = self.tile_size(tile) // self.block
        sel = self.labels == {"lit": 2, "shadow": 1}[which]
        iy, ix = np.nonzero(sel)
        sums, counts, centers = merge_grid(self.block_sums[:, sel], self.block_counts[:, sel],
                                           iy // k, ix // k, k * self.block)
        wm = self.lit if which == "lit" else self.shadow
        self._stats[which, tile] = TileStats(sums=sums, counts=counts, centers=centers,
                                             n_saturated=0, noise_sigma=noise_sigma(image, wm),
                                             channel_names=tuple(image.channel_names))
        return self._stats[which, tile]


def find_regions(image, *, min_separation=3.0, max_valley=0.06, min_fraction=0.03, band_px=None,
                 target_blocks=300_000):
    """Find a lit and a shadow region of the same surface automatically, or refuse.

    Blocks of the image (a whole number of CFA tiles, so channel gains average
    out) are thresholded on log value with Otsu's method after a light
    smoothing; the largest connected lit and shadow components are kept; a
    band around the shadow edge (the penumbra and the smoothing's reach),
    clipped blocks and blocks at the noise floor are left out.

    Parameters
    ----------
    image : LinearImage
    min_separation : float
        Required distance between the class means in pooled standard deviations
        of log value (a Gaussian split at its mean gives 2.65, a uniform ramp 3.46).
    max_valley : float
        Largest fraction of blocks within a tenth of the class gap of the threshold:
        a real edge leaves it almost empty (<= 4% on textured test scenes), a ramp not (10%).
    min_fraction : float
        Smallest area fraction of each class.
    band_px : int, optional
        Half-width of the excluded edge band [data px]; default: the measured transition.
    target_blocks : int
        Work on about this many blocks (speed on large images).

    Raises
    ------
    SegmentationError
        When the image has no clear lit/shadow structure, or no one surface in sun and shade.
    """
    period = image.cfa_pattern.shape[0] if image.is_mosaic else 1
    h, w = image.shape
    block = period * max(1, int(math.ceil(math.sqrt(h * w / target_blocks) / period)))
    if h // block < 8 or w // block < 8:
        raise SegmentationError(f"image of {w}x{h} px is too small to find regions in; "
                                "give --lit and --shadow rectangles")
    bsums, bcounts, bsat = block_stats(image, block)
    means, logv, positive, floor = _block_log_means(bsums, bcounts, bsat)
    sat = bsat > 0
    smooth = gaussian_nearest(logv, sigma=1.0)
    usable = positive & ~sat
    vals = smooth[usable]
    if vals.size < 64 or np.ptp(vals) < 1e-6:
        raise SegmentationError("the image is uniform: no lit/shadow structure to find; "
                                "give --lit and --shadow rectangles")
    thr, sep = _otsu_split(vals, min_separation, max_valley, min_fraction)

    lit = (smooth > thr) & usable
    shadow = (smooth <= thr) & positive
    # clean-up: open, then keep the largest component of each class
    lit = largest_component(binary_opening_cross(lit))
    shadow = largest_component(binary_opening_cross(shadow))
    if not lit.any() or not shadow.any():
        raise SegmentationError("the lit or the shadow class is only speckle: no clear "
                                "lit/shadow structure")
    reach = 40  # blocks: the widest edge transition measured
    user_band = None if band_px is None else int(math.ceil(band_px / block)) + 1
    limit = max(reach + 2, user_band or 0)  # distances beyond are only compared with the band
    d_to_shadow, d_to_lit = distance_to(shadow, limit), distance_to(lit, limit)
    if user_band is None:
        band = _transition_blocks(smooth, lit, shadow, d_to_shadow, d_to_lit, reach) + 2
    else:
        band = user_band
    lit_final = lit & (d_to_shadow > band)
    shadow_core = shadow & (d_to_lit > band)
    noise_floor = shadow_core & (means <= max(floor, 0.0) + 1e-12)
    shadow_final = shadow_core & ~noise_floor & ~sat
    labels = np.zeros(means.shape, np.uint8)
    labels[shadow_final] = 1
    labels[lit_final] = 2
    labels[(lit | shadow) & ~lit_final & ~shadow_final] = 3
    labels[sat] = 4
    labels[noise_floor] = 5
    # clipped blocks that would have been lit: left out, but they bias what is left
    n_clipped = int(np.count_nonzero(sat & (smooth > thr)))
    if not lit_final.any() or not shadow_final.any():
        raise SegmentationError("after leaving out the edge band nothing is left of the lit or "
                                "shadow region: give --lit and --shadow rectangles")
    return refuse_unless_one_surface(image, AutoRegions(  # no shadow: sky, water, two materials
        lit=_upsample(lit_final, block, image.shape), shadow=_upsample(shadow_final, block, image.shape),
        labels=labels, block=block, threshold_log=thr, separation=float(sep), band_blocks=band,
        n_clipped_blocks=n_clipped, block_sums=bsums, block_counts=bcounts))


def _block_log_means(bsums, bcounts, bsat):
    """Block means, their logs (clipped blocks as the brightest), where positive, the floor."""
    n_all = bcounts.sum(axis=0)
    # a block's mean over all its unsaturated pixels: every block holds the same CFA mix
    means = np.where(n_all > 0, bsums.sum(axis=0) / np.maximum(n_all, 1), 0.0)
    sat = bsat > 0
    floor = max(float(np.percentile(means, 0.1)), 0.0)
    positive = means > 0
    if np.count_nonzero(positive) < 64:
        raise SegmentationError("the image is black (no positive values): no lit/shadow structure")
    logv = np.log(np.where(positive, means, np.min(means[positive])))
    # a block with every pixel clipped has no mean, but it is certainly bright
    full_clip = sat & (n_all == 0)
    logv[full_clip] = logv[positive].max()
    positive = positive | full_clip
    return means, logv, positive, floor


def _otsu_split(vals, min_separation, max_valley, min_fraction):
    """Otsu threshold of log block values and the class separation; refuse unclear splits."""
    thr = otsu_threshold(vals)
    lo, hi = vals[vals <= thr], vals[vals > thr]
    frac = min(lo.size, hi.size) / vals.size
    pooled = math.sqrt((lo.var() + hi.var()) / 2.0) if lo.size > 1 and hi.size > 1 else 0.0
    sep = (hi.mean() - lo.mean()) / pooled if pooled > 0 else float("inf")
    valley = float(np.mean(np.abs(vals - thr) < 0.1 * (hi.mean() - lo.mean()))) if hi.size else 1.0
    failed = [text for bad, text in (  # only the criteria that failed are named
        (not sep >= min_separation, f"classes {sep:.2f} standard deviations apart, need {min_separation}"),
        (valley > max_valley, f"{100 * valley:.1f}% of the image between them, at most {100 * max_valley:.0f}%"),
        (frac < min_fraction, f"smaller class {100 * frac:.1f}% of the image, need {100 * min_fraction:g}%")) if bad]
    if failed:
        raise SegmentationError(f"no clear lit/shadow structure ({'; '.join(failed)}): give --lit and "
                                "--shadow rectangles")
    return thr, sep


def _transition_blocks(smooth, lit, shadow, d_to_shadow, d_to_lit, reach=40):
    """Half-width of the edge transition, from the median profile across the boundary.

    Medians over all blocks at each distance from the other class are blind to
    texture; the transition ends where the profile flattens (its step per
    block below 0.2% of the class gap for three blocks running), which a slow
    vignetting or sky gradient does not delay. [blocks]
    """
    gap = abs(float(np.median(smooth[lit])) - float(np.median(smooth[shadow])))
    width = 1
    for mask, dist in ((lit, d_to_shadow), (shadow, d_to_lit)):
        d = np.rint(dist[mask]).astype(int)
        v = smooth[mask]
        near = d <= reach
        if near.sum() < 16:
            continue
        d, v = d[near], v[near]
        prof = np.array([np.median(v[d == k]) if np.any(d == k) else np.nan
                         for k in range(1, reach + 1)])
        flat = np.abs(np.diff(prof)) < 0.002 * gap
        run = flat[:-2] & flat[1:-1] & flat[2:]
        idx = np.flatnonzero(run)
        width = max(width, int(idx[0]) + 1 if idx.size else reach)
    return width


def _upsample(mask, block, shape):
    ys, xs = np.nonzero(mask)
    y0, y1 = int(ys.min()), int(ys.max()) + 1
    x0, x1 = int(xs.min()), int(xs.max()) + 1
    sub = mask[y0:y1, x0:x1]
    full = np.repeat(np.repeat(sub, block, axis=0), block, axis=1)
    return WindowMask(y0 * block, y1 * block, x0 * block, x1 * block, full)
