"""The picker's photo: decoded once, measured after every change, previewed for the eye.

:class:`PhotoSession` does what :func:`estimator.pipeline.measure_photo` does before it
measures (the same checks, decode, vignetting correction and scene model), once; then
:meth:`PhotoSession.measure` runs :func:`estimator.pipeline.measure_image` on the
regions of the moment, so a live update never decodes again and gives the number
``sunangle measure --regions`` gives for the same regions. The preview is for the eye
only: block means of the same linear data, auto-exposed and sRGB encoded.
"""

from __future__ import annotations

import math
import os
import textwrap
import time
from dataclasses import dataclass, field

import numpy as np

from ..constants import TEXTBOOK_LUMINANCE_RATIO
from ..errors import EstimatorError
from ..measure.regions import Rect, find_regions, load_regions_file, to_window_mask
from ..pipeline import check_options, decode_for_measurement, measure_image
from ..scene.model import SceneInputs, resolve_scene_model
from ..synth.files import XYZ_TO_REC709, sidecar_path, srgb_encode

__all__ = ["PhotoSession", "Outcome", "Preview", "encode_preview", "largest_rectangle",
           "panel_text"]


@dataclass(frozen=True)
class Outcome:
    """One live measurement: the result, or why there is none, and how long it took.

    Attributes
    ----------
    result : PhotoResult or None
    error : str or None
        One line for people when there is no result.
    seconds : float
        Time of the measurement. [s]
    """

    result: object = None
    error: str | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class Preview:
    """Block means of the photo for display, in the sensor's orientation.

    Attributes
    ----------
    rgb : (m, n, 3) float32 ndarray
        Linear camera RGB (or grey in all three) of each block.
    clipped : (m, n) bool ndarray
        Blocks holding a clipped pixel.
    extent : (x0, x1, y0, y1)
        The frame rectangle the blocks cover. [frame px]
    """

    rgb: np.ndarray = field(repr=False)
    clipped: np.ndarray = field(repr=False)
    extent: tuple


class PhotoSession:
    """A photo decoded once, measured on any regions (see the module docstring).

    Parameters are those of :func:`estimator.pipeline.measure_photo` without the regions.
    """

    def __init__(self, path, *, method="mean", mode=None, band="luminance",
                 luminance_ratio=TEXTBOOK_LUMINANCE_RATIO, luminance_ratio_ci=None,
                 scene=SceneInputs(), assume_linear=False, assume_srgb=False,
                 vignetting="none", flat=None, penumbra=None):
        check_options(method, band, vignetting, flat)  # before the decode
        self.path = os.fspath(path)
        #: the decoded photo without a vignetting gain (the preview reads its raw counts),
        #: and the image every measurement reads
        self.decoded, self.image, self.vignetting = decode_for_measurement(
            self.path, mode, band=band, assume_linear=assume_linear, assume_srgb=assume_srgb,
            vignetting=vignetting, flat=flat)
        self.model = resolve_scene_model(self.image, scene)
        self.method, self.band, self.penumbra = method, band, penumbra
        self.luminance_ratio, self.luminance_ratio_ci = luminance_ratio, luminance_ratio_ci
        self.truth = _sidecar_truth(self.path)

    @property
    def frame_shape(self):
        """(rows, columns) of the sensor's visible frame."""
        return tuple(self.image.frame_shape)

    @property
    def flip(self):
        """LibRaw orientation code of the photo (see :mod:`estimator.picker.state`)."""
        return int(self.image.metadata.flip or 0) & 7

    def measure(self, lit, shadow):
        """Outcome of measuring the lit and shadow regions (lists of Rect/Polygon)."""
        t0 = time.perf_counter()
        if not lit or not shadow:
            missing = " and ".join(k for k, v in (("a lit", lit), ("a shadow", shadow)) if not v)
            return Outcome(error=f"draw {missing} region")
        try:
            lit_wm = to_window_mask(lit, self.image.frame_shape, self.image.scale, "lit")
            shadow_wm = to_window_mask(shadow, self.image.frame_shape, self.image.scale, "shadow")
            res = measure_image(self.image, lit_wm, shadow_wm, method=self.method,
                                luminance_ratio=self.luminance_ratio,
                                luminance_ratio_ci=self.luminance_ratio_ci, model=self.model,
                                region_source="picker", truth=self.truth, band=self.band,
                                vignetting=self.vignetting, penumbra=self.penumbra)
        except EstimatorError as exc:
            return Outcome(error=" ".join(str(exc).split()), seconds=time.perf_counter() - t0)
        return Outcome(result=res, seconds=time.perf_counter() - t0)

    def auto_suggestion(self):
        """(lit Rect, shadow Rect): the largest rectangles inside what ``--auto`` finds.

        Raises SegmentationError when ``--auto`` finds no lit/shadow structure.
        """
        found = find_regions(self.image)
        step = found.block * self.image.scale  # frame px per label block
        h, w = self.image.frame_shape
        out = []
        # AutoRegions.LABELS: 2 lit; 1 shadow, with its darkest blocks (5, the "noise floor",
        # the lowest 0.1% of all blocks) that would otherwise pierce it with holes
        for labels in ((2,), (1, 5)):
            r0, c0, r1, c1 = largest_rectangle(np.isin(found.labels, labels))
            out.append(Rect(c0 * step, r0 * step, min(c1 * step, w), min(r1 * step, h)))
        return tuple(out)

    def preview(self, max_px=1200):
        """A :class:`Preview` at most about `max_px` blocks on its long side."""
        img = self.decoded
        h, w = img.shape
        if img.is_mosaic and img.has_raw_tile_sums(2):
            tile = 2 * max(1, math.ceil(max(h, w) / max_px / 2))
            nty, ntx = max(1, h // tile), max(1, w // tile)
            sums, counts, _, n_clip = img.raw_tile_sums(0, nty * tile, 0, ntx * tile, tile)
            rgb = _cfa_rgb(sums, counts, img.channel_names).reshape(nty, ntx, 3)
            clipped = n_clip.reshape(nty, ntx) > 0
        else:
            tile = max(1, math.ceil(max(h, w) / max_px))
            prev = img.rgb_preview
            if prev is not None and prev.size and (img.preview_block <= tile
                                                   or max(prev.shape[:2]) >= 400):
                tile = img.preview_block  # the decoder's colour block means, as they are
                (nty, ntx), rgb = prev.shape[:2], prev
            else:  # grey block means of the values
                nty, ntx = max(1, h // tile), max(1, w // tile)
                vals = img.data[: nty * tile, : ntx * tile].reshape(nty, tile, ntx, tile)
                rgb = np.repeat(np.nanmean(vals, axis=(1, 3))[..., None], 3, axis=2)
            sat = img.saturated[: nty * tile, : ntx * tile]
            clipped = sat.reshape(nty, tile, ntx, tile).any(axis=(1, 3))
        s = img.scale * tile
        return Preview(rgb.astype(np.float32), clipped, (0, ntx * s, 0, nty * s))


def _sidecar_truth(path):
    """A synthetic scene's truth from its sidecar beside the photo, or None."""
    side = sidecar_path(path)
    if side == path or not os.path.isfile(side):
        return None
    try:
        _, _, doc = load_regions_file(side)
    except EstimatorError:
        return None
    truth = doc.get("truth")
    return truth if isinstance(truth, dict) and truth else None


def _cfa_rgb(sums, counts, names):
    """(G, 3) mean R, G, B per tile from per-channel tile sums; grey for other CFAs."""
    names = [str(n).upper() for n in names]
    groups = [[i for i, n in enumerate(names) if n.startswith(c)] for c in "RGB"]
    if not all(groups):
        groups = [list(range(len(names)))] * 3
    out = np.empty((sums.shape[1], 3))
    for k, idx in enumerate(groups):
        n = counts[idx].sum(axis=0)
        # a tile whose pixels all clipped has no mean: it is at least the white level
        out[:, k] = np.where(n > 0, sums[idx].sum(axis=0) / np.maximum(n, 1), 1.0)
    return out


def encode_preview(rgb, xyz_to_camera=None, clipped=None, white=0.92, percentile=99.5):
    """Linear camera RGB -> display sRGB in [0, 1]: colour matrix, auto exposure, sRGB curve.

    Camera RGB goes to linear sRGB through the inverse of the photo's XYZ -> camera
    matrix when it has one (grey-world gains otherwise); the exposure puts the
    `percentile` of luminance at `white`; `clipped` blocks are shown white, as a raw
    converter shows blown highlights. For the eye only: no number is read from it.
    """
    rgb = np.nan_to_num(np.asarray(rgb, dtype=np.float64), nan=0.0, posinf=1.0)
    m = None
    if xyz_to_camera is not None:
        with np.errstate(all="ignore"):
            try:
                m = XYZ_TO_REC709 @ np.linalg.inv(np.asarray(xyz_to_camera, dtype=float))
            except np.linalg.LinAlgError:
                m = None
        if m is not None and not np.all(np.isfinite(m)):
            m = None
    if m is None:
        med = np.median(rgb.reshape(-1, 3), axis=0)
        m = np.diag(1.0 / np.where(med > 0, med, 1.0))
    lin = np.clip(rgb @ m.T, 0.0, None)
    lum = lin @ np.array([0.2126, 0.7152, 0.0722])
    hi = float(np.percentile(lum, percentile)) if lum.size else 0.0
    lin *= white / hi if hi > 0 else 1.0
    if clipped is not None:
        lin[np.asarray(clipped, bool)] = 1.0
    return srgb_encode(lin).astype(np.float32)


def largest_rectangle(mask):
    """(r0, c0, r1, c1), half-open, of the largest all-True axis-aligned rectangle of `mask`.

    The histogram-stack method row by row; (0, 0, 0, 0) for an all-False mask.
    """
    mask = np.asarray(mask, bool)
    if not mask.any():
        return 0, 0, 0, 0
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    y0, x0 = int(rows[0]), int(cols[0])
    mask = mask[y0:rows[-1] + 1, x0:cols[-1] + 1]  # only the bounding box is searched
    best, best_area = (0, 0, 0, 0), 0
    heights = np.zeros(mask.shape[1] + 1, np.int64)  # a 0 sentinel closes every run
    for r in range(mask.shape[0]):
        heights[:-1] = np.where(mask[r], heights[:-1] + 1, 0)
        stack = []  # (first column, height), heights increasing
        for c, hc in enumerate(heights.tolist()):
            start = c
            while stack and stack[-1][1] >= hc:
                start, hs = stack.pop()
                if hs * (c - start) > best_area:
                    best_area, best = hs * (c - start), (r + 1 - hs, start, r + 1, c)
            if hc:
                stack.append((start, hc))
    r0, c0, r1, c1 = best
    return r0 + y0, c0 + x0, r1 + y0, c1 + x0


# ------------------------------------------------------------------ panel
def _fmt_ci(ci, fmt):
    if not ci or any(v is None or not math.isfinite(v) for v in ci):
        return ""
    return f"[{format(ci[0], fmt)}, {format(ci[1], fmt)}]"


def panel_text(outcome, counts=None, width=44, max_flag_lines=3):
    """The live panel's lines for an :class:`Outcome`.

    `counts` is ``{"lit": n, "shadow": n}``, the regions of each kind.
    """
    counts = counts or {}
    n_lit, n_shadow = counts.get("lit", 0), counts.get("shadow", 0)
    head = f"regions      lit {n_lit}, shadow {n_shadow}"
    if outcome.result is None:
        return [head, ""] + textwrap.wrap(outcome.error or "draw a lit and a shadow region",
                                          width)
    m, e = outcome.result.measurement, outcome.result.estimate.to_dict()
    lines = [head,
             f"pixels       lit {m.n_lit:,}, shadow {m.n_shadow:,}",
             f"ratio ({m.method})".ljust(13) + f"{m.ratio:.4f}",
             f"  {100 * m.confidence:.0f}% CI     {_fmt_ci(m.ratio_ci, '.4f')}",
             f"solid angle  {e['solid_angle_sr']:.4g} sr",
             f"  {100 * m.confidence:.0f}% CI     {_fmt_ci(e['solid_angle_ci_sr'], '.4g')}",
             f"diameter     {e['angular_diameter_deg']:.4f} deg = "
             f"{e['relative_to_sun']:.3g} x real sun",
             f"model        {e['model']}, K {e['luminance_ratio']:,.0f}"]
    truth = outcome.result.truth
    if truth and truth.get("ratio") and truth.get("solid_angle_sr"):
        err = m.ratio / float(truth["ratio"]) - 1.0  # the ratio: free of K and the sun angle
        lines += [f"truth        ratio {float(truth['ratio']):.4g} ({100 * err:+.2f}%)",
                  f"             {float(truth['solid_angle_sr']):.4g} sr (from the sidecar)"]
    flags = list({f.name: f for f in m.flags}.values())
    lines += textwrap.wrap("flags        " + (", ".join(f.name for f in flags) if flags else "none"),
                           width, subsequent_indent=" " * 13)  # the panel is `width` wide
    for f in flags:
        wrapped = textwrap.wrap(f"{f.name}: {f.message}", width - 2)
        lines += ["  " + t for t in wrapped[:max_flag_lines]]
        if len(wrapped) > max_flag_lines:
            lines[-1] = lines[-1][: width - 5] + "..."
    lines.append(f"updated in {1000 * outcome.seconds:.0f} ms")
    return lines
