"""Phone, drone and converter DNGs from a synthetic scene: gain maps, linearisation, black deltas.

Each variant keeps the scene's truth: what it does to the stored counts, the
tags undo (a lens-shading map carries 1/shading; a LinearizationTable maps the
stored codes back to counts; BlackLevelDeltaH/V name the offsets added). The
counts then go to :func:`estimator.synth.files.dng_bytes`, the one tag writer.

The shading a gain map carries is computed here from the synth's lens model
(``1 - v r^2``, r = 1 at the corners, as :mod:`estimator.synth.scenes` renders
it) at the map's points, independently of the decoder's interpolation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputValueError
from ..io.dng_opcodes import (
    FLAG_OPTIONAL,
    Opcode,
    encode_opcode_list,
    fix_vignette_radial_opcode,
    gain_map_opcode,
)

__all__ = ["GAIN_MAP_KINDS", "DngVariant", "radial_shading", "variant_dng_args"]

GAIN_MAP_KINDS = ("opcodelist2", "opcodelist3", "radial")

#: Extra fall-off of each CFA cell (RGGB reading order) on top of the lens's, as phones'
#: lens shading differs by colour: the per-plane maps must land on their own cells.
CELL_FALLOFF = (0.12, 0.0, 0.04, -0.08)


@dataclass(frozen=True)
class DngVariant:
    """What to write beyond a plain CFA DNG (see :func:`variant_dng_args`).

    gain_map : None or one of :data:`GAIN_MAP_KINDS`
        ``opcodelist2``: four per-cell GainMaps (Android's lens shading map, with a
        colour-dependent part); ``opcodelist3``: one map for every plane (DJI);
        ``radial``: FixVignetteRadial in OpcodeList2 (then the scene is shaded here
        with ``1 / (1 + k0 r^2 + k1 r^4)``, `radial_falloff` at the corners).
    """

    gain_map: str | None = None
    map_points: tuple = (49, 65)
    radial_falloff: float = 2.0 / 3.0
    linearization_table: bool = False
    black_delta: bool = False
    linear_raw: bool = False
    active_area: tuple | None = None   # (top, left) margins of masked pixels
    unknown_opcode: str | None = None  # None, "required" or "optional": an opcode id 99

    def describe(self):
        parts = [f"gain map {self.gain_map}"] if self.gain_map else []
        parts += [n for n, on in (("LinearizationTable (square-root codes)", self.linearization_table),
                                  ("BlackLevelDeltaH/V", self.black_delta),
                                  ("LinearRaw", self.linear_raw)) if on]
        if self.active_area:
            parts.append(f"ActiveArea origin {self.active_area[0]},{self.active_area[1]}")
        if self.unknown_opcode:
            parts.append(f"unknown {self.unknown_opcode} opcode")
        return ", ".join(parts) or "plain"


def _lens_gain(v, ry, rx):
    """The synth's shading ``1 - v r^2`` at relative positions (0..1 across the frame)."""
    r2 = ((rx[None, :] - 0.5) ** 2 + (ry[:, None] - 0.5) ** 2) / 0.5
    return 1.0 - v * r2


def radial_k(falloff):
    """FixVignetteRadial k0, k1 with G = 1 + k0 r^2 + k1 r^4 = 1 / (1 - falloff) at r = 1."""
    extra = 1.0 / (1.0 - falloff) - 1.0
    return 0.75 * extra, 0.25 * extra


def radial_shading(shape, falloff, rows=None, cols=None):
    """The shading ``1 / (1 + k0 r^2 + k1 r^4)`` of the radial variant (r = 1 at the farthest
    corner of a centred axis, pixel centres at index + 0.5)."""
    h, w = shape
    k0, k1 = radial_k(falloff)
    ys = (np.arange(h) if rows is None else rows) + 0.5 - h / 2.0
    xs = (np.arange(w) if cols is None else cols) + 0.5 - w / 2.0
    r2 = (ys[:, None] ** 2 + xs[None, :] ** 2) / (h * h / 4.0 + w * w / 4.0)
    return 1.0 / (1.0 + k0 * r2 + k1 * r2 * r2)


def _cell_shading(shape):
    """(H, W) extra colour shading of each CFA cell: ``1 - a_cell r^2``."""
    h, w = shape
    out = np.empty(shape)
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        ry = (np.arange(i, h, 2) + 0.5) / h
        rx = (np.arange(j, w, 2) + 0.5) / w
        out[i::2, j::2] = _lens_gain(CELL_FALLOFF[k], ry, rx)
    return out


def _shade(counts, black, white, factor):
    """Counts with (counts - black) scaled by `factor`; clipped pixels stay clipped."""
    c = counts.astype(np.float64)
    out = np.clip(np.rint((c - black) * factor + black), 0, white)
    out[counts >= white] = white
    return out.astype(np.uint16)


def _maps(variant, spec, shape):
    """The opcode lists of the gain-map variant (and the extra shading the writer applies)."""
    pv, ph = variant.map_points
    ry, rx = np.linspace(0.0, 1.0, pv), np.linspace(0.0, 1.0, ph)
    h, w = shape
    if variant.gain_map == "radial":
        if spec.vignetting > 0:
            raise InputValueError("the radial variant shades the scene itself (its fall-off is "
                                  "the variant's): render the scene without vignetting")
        k0, k1 = radial_k(variant.radial_falloff)
        return {2: [fix_vignette_radial_opcode((k0, k1))]}, radial_shading(shape, variant.radial_falloff)
    if spec.vignetting <= 0:
        raise InputValueError("a gain map carries the lens's fall-off: give --vignetting F > 0 "
                              "(0.6667 for 3x at the corners)")
    lens = _lens_gain(spec.vignetting, ry, rx)
    if variant.gain_map == "opcodelist3" or variant.linear_raw:
        op = gain_map_opcode(1.0 / lens, area=(0, 0, h, w), plane=0, planes=3)
        return {3: [op]}, None
    ops = []
    for k, (i, j) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        cell = _lens_gain(CELL_FALLOFF[k], ry, rx)
        ops.append(gain_map_opcode(1.0 / (lens * cell), area=(i, j, h, w), pitch=(2, 2)))
    return {2: ops}, _cell_shading(shape)


def _sqrt_table(white, n=4096):
    """A square-root LinearizationTable: code s -> round((s / (n - 1))^2 * white)."""
    return np.rint((np.arange(n) / (n - 1.0)) ** 2 * white).astype(np.int64)


def variant_dng_args(scene, variant):
    """(counts, dng_bytes keyword arguments) of `scene` written as `variant`."""
    cam = scene.camera
    white = int(cam.white_level)
    if variant.linear_raw:
        black = float(np.rint(cam.black_tile().mean()))
        counts = np.rint(scene.rgb.astype(np.float64) * (white - black) + black)
        counts = np.clip(counts, 0, white).astype(np.uint16)
    else:
        counts = scene.counts
        black = np.tile(cam.black_tile(), (counts.shape[0] // 2, counts.shape[1] // 2))
    kw = {"linear_raw": variant.linear_raw}
    lists = {}
    if variant.gain_map or (variant.linear_raw and scene.spec.vignetting > 0):
        lists, extra = _maps(variant, scene.spec, counts.shape[:2])
        if extra is not None:
            counts = _shade(counts, black, white, extra if counts.ndim == 2 else extra[..., None])
    if variant.unknown_opcode:
        flags = FLAG_OPTIONAL if variant.unknown_opcode == "optional" else 0
        lists.setdefault(2, []).append(Opcode(99, (1, 7, 0, 0), flags, b"\x00" * 8))
    kw["opcode_lists"] = {k: encode_opcode_list(v) for k, v in lists.items()}
    if variant.black_delta:
        if variant.linear_raw:
            raise InputValueError("--black-delta is for CFA DNGs, not --linear-raw")
        h, w = counts.shape
        dh = np.round(6.0 * np.sin(np.arange(w) / 7.0) + 3.0, 3)
        dv = np.round(4.0 * np.cos(np.arange(h) / 5.0) + 2.5, 3)
        counts = np.clip(np.rint(counts + dh[None, :] + dv[:, None]), 0, white)
        counts = np.where(scene.counts >= white, white, counts).astype(np.uint16)
        kw["black_delta"] = (dh, dv)
    if variant.linearization_table:
        if variant.linear_raw:
            raise InputValueError("--linearization-table is for CFA DNGs, not --linear-raw")
        table = _sqrt_table(white)
        codes = np.rint(np.sqrt(counts / float(white)) * (table.size - 1)).astype(np.uint16)
        kw["linearization_table"] = table
        counts = codes
    if variant.active_area:
        top, left = variant.active_area
        if top % 2 or left % 2 or top < 0 or left < 0:
            raise InputValueError("--active-area margins must be even and >= 0 (the CFA phase)")
        h, w = counts.shape[:2]
        fill = int(np.rint(float(np.mean(black)))) if not variant.linearization_table else 0
        full = np.full((h + top, w + left) + counts.shape[2:], fill, np.uint16)
        full[top:, left:] = counts
        counts = full
        kw["active_area"] = (top, left, h + top, w + left)
    return counts, kw


def check_variant(variant, ext):
    """InputValueError for a variant that cannot be written to `ext`."""
    if (variant.gain_map or variant.linearization_table or variant.black_delta
            or variant.linear_raw or variant.active_area or variant.unknown_opcode) and ext != ".dng":
        raise InputValueError("--dng-gain-map, --linearization-table, --black-delta, --linear-raw "
                              "and --active-area need a .dng output")
    if variant.gain_map is not None and variant.gain_map not in GAIN_MAP_KINDS:
        raise InputValueError(f"unknown gain map kind {variant.gain_map!r}; use one of "
                              f"{', '.join(GAIN_MAP_KINDS)}")
    if variant.radial_falloff <= 0 or variant.radial_falloff >= 1 or not math.isfinite(
            variant.radial_falloff):
        raise InputValueError("the radial fall-off must be in (0, 1)")
