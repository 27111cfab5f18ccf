"""DNG opcode lists (OpcodeList1/2/3): parse, encode, and the gains of GainMap and FixVignetteRadial.

Byte format (DNG specification 1.7, chapter 7; always big-endian, whatever the
file's byte order): a list is a uint32 count, then for each opcode its uint32 id,
its 4-byte DNG version, uint32 flags (bit 0: optional, bit 1: may be skipped for
previews), uint32 parameter byte count and the parameters.

Phones write their lens shading as four ``GainMap`` opcodes in OpcodeList2, one
per CFA cell (``Top``/``Left`` 0 or 1, ``RowPitch``/``ColPitch`` 2); DJI writes
them in OpcodeList3; some phones use ``FixVignetteRadial``. LibRaw (as rawpy's
wheels build it) applies none of them, so :class:`DngGain` does it where the
ratio is measured. The interpolation follows the DNG SDK 1.7 (``dng_gain_map.cpp``:
pixel centres at ``(row + 0.5) / height`` of the image the list applies to,
indices clamped at the map's edges, bilinear between map points;
``dng_lens_correction.cpp`` for FixVignetteRadial's centre and radius).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import DecodeError

__all__ = [
    "IGNORED_OPCODES",
    "OPCODE_NAMES",
    "DngGain",
    "FixVignetteRadial",
    "GainMap",
    "Opcode",
    "UnknownOpcodeError",
    "decode_opcodes",
    "encode_opcode_list",
    "fix_vignette_radial_opcode",
    "gain_map_opcode",
    "parse_opcode_list",
]

#: Opcode ids of the DNG specification 1.7 (chapter 7).
OPCODE_NAMES = {1: "WarpRectilinear", 2: "WarpFisheye", 3: "FixVignetteRadial",
                4: "FixBadPixelsConstant", 5: "FixBadPixelsList", 6: "TrimBounds", 7: "MapTable",
                8: "MapPolynomial", 9: "GainMap", 10: "DeltaPerRow", 11: "DeltaPerColumn",
                12: "ScalePerRow", 13: "ScalePerColumn", 14: "WarpRectilinear2"}

#: Opcodes that do not change a lit/shadow ratio of region means: named, left alone.
#: (Geometry moves pixels, not their values; bad pixels are a handful, far below the
#: regions' own noise; TrimBounds only crops.)
IGNORED_OPCODES = {1, 2, 4, 5, 6, 14}

#: The DNG versions the writers stamp on opcodes (GainMap and FixVignetteRadial are 1.3).
DNG_1_3 = (1, 3, 0, 0)

FLAG_OPTIONAL, FLAG_PREVIEW_SKIP = 1, 2


class UnknownOpcodeError(DecodeError):
    """A non-optional opcode the tool does not apply: the spec says a reader must not ignore it."""


@dataclass(frozen=True)
class Opcode:
    """One opcode as stored: id, DNG version (4 ints), flags, raw big-endian parameters."""

    id: int
    version: tuple
    flags: int
    params: bytes

    @property
    def name(self):
        return OPCODE_NAMES.get(self.id, f"unknown opcode {self.id}")

    @property
    def optional(self):
        return bool(self.flags & FLAG_OPTIONAL)


def parse_opcode_list(data):
    """The opcodes of an OpcodeList tag's bytes; DecodeError when the list is malformed."""
    data = bytes(data)
    if len(data) < 4:
        raise DecodeError("a DNG opcode list shorter than its 4-byte count")
    (n,) = struct.unpack_from(">I", data, 0)
    pos, out = 4, []
    for _ in range(n):
        if pos + 16 > len(data):
            raise DecodeError(f"a DNG opcode list announces {n} opcodes but ends after {len(out)}")
        oid, v0, v1, v2, v3, flags, size = struct.unpack_from(">I4BII", data, pos)
        pos += 16
        if pos + size > len(data):
            raise DecodeError(f"DNG opcode {OPCODE_NAMES.get(oid, oid)}'s parameters run past "
                              "the end of its list")
        out.append(Opcode(oid, (v0, v1, v2, v3), flags, data[pos:pos + size]))
        pos += size
    return out


def encode_opcode_list(opcodes):
    """The bytes of an OpcodeList tag holding `opcodes` (:class:`Opcode` objects)."""
    parts = [struct.pack(">I", len(opcodes))]
    for op in opcodes:
        parts.append(struct.pack(">I4BII", op.id, *op.version, op.flags, len(op.params)))
        parts.append(bytes(op.params))
    return b"".join(parts)


# ------------------------------------------------------------------- GainMap
_AREA = ">8I"          # Top, Left, Bottom, Right, Plane, Planes, RowPitch, ColPitch
_MAP = ">2I4dI"        # MapPointsV, MapPointsH, MapSpacingV/H, MapOriginV/H, MapPlanes
_GAIN_HEAD = struct.calcsize(_AREA) + struct.calcsize(_MAP)  # 76 bytes


@dataclass(frozen=True, eq=False)
class GainMap:
    """A GainMap opcode: gains on a grid, applied to the pixels of an area and plane lattice.

    ``area`` is (top, left, bottom, right) in the pixels of the image the list
    applies to; ``gains`` is (MapPointsV, MapPointsH, MapPlanes) float32.
    """

    area: tuple
    plane: int
    planes: int
    pitch: tuple           # (RowPitch, ColPitch)
    spacing: tuple         # (V, H), fractions of the image height / width
    origin: tuple          # (V, H)
    gains: np.ndarray

    @classmethod
    def from_params(cls, params):
        if len(params) < _GAIN_HEAD:
            raise DecodeError(f"a GainMap opcode with {len(params)} parameter bytes (at least "
                              f"{_GAIN_HEAD} needed)")
        t, l, b, r, plane, planes, rp, cp = struct.unpack_from(_AREA, params, 0)
        pv, ph, sv, sh, ov, oh, mp = struct.unpack_from(_MAP, params, 32)
        n = pv * ph * mp
        if pv < 1 or ph < 1 or mp < 1 or rp < 1 or cp < 1 or len(params) != _GAIN_HEAD + 4 * n:
            raise DecodeError(f"a malformed GainMap opcode ({pv}x{ph}x{mp} points, pitch "
                              f"{rp}x{cp}, {len(params)} bytes)")
        sv, ov = (1.0, 0.0) if pv == 1 else (sv, ov)  # as the DNG SDK reads a 1-point axis
        sh, oh = (1.0, 0.0) if ph == 1 else (sh, oh)
        vals = [sv, sh, ov, oh]
        gains = np.frombuffer(params, ">f4", n, _GAIN_HEAD).astype(np.float32).reshape(pv, ph, mp)
        if not (sv > 0 and sh > 0 and all(math.isfinite(v) for v in vals)
                and np.all(np.isfinite(gains)) and np.all(gains > 0)):
            raise DecodeError("a GainMap opcode with non-positive spacing or gains that are not "
                              "finite and positive: the file is corrupt")
        return cls((t, l, b, r), plane, planes, (rp, cp), (sv, sh), (ov, oh), gains)

    def lattice(self, lo, hi, axis):
        """Pixels of [lo, hi) along `axis` (0 rows, 1 columns) that the opcode touches."""
        start, stop, pitch = self.area[axis], self.area[axis + 2], self.pitch[axis]
        first = max(lo, start)
        first += (start - first) % pitch
        return np.arange(first, min(hi, stop), pitch)

    def values(self, rows, cols, shape, plane=0):
        """(len(rows), len(cols)) float32 gains at pixel `rows` x `cols` of an image of `shape`."""
        g = self.gains[:, :, min(plane, self.gains.shape[2] - 1)]
        i0, i1, ty = _axis_weights(rows, shape[0], self.origin[0], self.spacing[0], g.shape[0])
        j0, j1, tx = _axis_weights(cols, shape[1], self.origin[1], self.spacing[1], g.shape[1])
        a = g[i0] * (1 - ty)[:, None] + g[i1] * ty[:, None]  # rows first: (n_rows, points_h)
        return (a[:, j0] * (1 - tx)[None, :] + a[:, j1] * tx[None, :]).astype(np.float32)


    def at(self, ys, xs, shape, plane=0):
        """Gains at scattered pixels (ys[i], xs[i]) (float64)."""
        g = self.gains[:, :, min(plane, self.gains.shape[2] - 1)].astype(np.float64)
        i0, i1, ty = _axis_weights(ys, shape[0], self.origin[0], self.spacing[0], g.shape[0])
        j0, j1, tx = _axis_weights(xs, shape[1], self.origin[1], self.spacing[1], g.shape[1])
        ty, tx = ty.astype(np.float64), tx.astype(np.float64)
        return ((g[i0, j0] * (1 - tx) + g[i0, j1] * tx) * (1 - ty)
                + (g[i1, j0] * (1 - tx) + g[i1, j1] * tx) * ty)

    def covers(self, ys, xs):
        """Which pixels (ys[i], xs[i]) of the opcode's image the opcode touches."""
        t, l, b, r = self.area
        return ((ys >= t) & (ys < b) & (xs >= l) & (xs < r) & ((ys - t) % self.pitch[0] == 0)
                & ((xs - l) % self.pitch[1] == 0))


def _axis_weights(pix, size, origin, spacing, n):
    """Lower and upper map index and the upper one's weight for pixel indices `pix`."""
    f = (((np.asarray(pix, np.float64) + 0.5) / size) - origin) / spacing
    f = np.clip(f, 0.0, n - 1)
    i0 = np.minimum(np.floor(f).astype(np.int64), max(n - 2, 0))
    i1 = np.minimum(i0 + 1, n - 1)
    return i0, i1, (f - i0).astype(np.float32)


def gain_map_opcode(gains, *, area, plane=0, planes=1, pitch=(1, 1), spacing=None,
                    origin=(0.0, 0.0), flags=0):
    """A GainMap :class:`Opcode`. `gains` (V, H[, P]); default spacing: the map spans the image."""
    g = np.asarray(gains, np.float32)
    g = g[:, :, None] if g.ndim == 2 else g
    pv, ph, mp = g.shape
    if spacing is None:
        spacing = (1.0 / max(pv - 1, 1), 1.0 / max(ph - 1, 1))
    head = struct.pack(_AREA, *area, plane, planes, *pitch)
    head += struct.pack(_MAP, pv, ph, spacing[0], spacing[1], origin[0], origin[1], mp)
    return Opcode(9, DNG_1_3, flags, head + g.astype(">f4").tobytes())


# ------------------------------------------------------- FixVignetteRadial
@dataclass(frozen=True)
class FixVignetteRadial:
    """``g = 1 + k0 r^2 + k1 r^4 + ... + k4 r^10`` around (cx, cy), r = 1 at the farthest corner."""

    k: tuple
    center: tuple  # (cx, cy): fractions of the image width and height

    @classmethod
    def from_params(cls, params):
        if len(params) != 56:
            raise DecodeError(f"a FixVignetteRadial opcode with {len(params)} parameter bytes "
                              "(56 expected)")
        vals = struct.unpack(">7d", params)
        if not all(math.isfinite(v) for v in vals) or not (0 <= vals[5] <= 1 and 0 <= vals[6] <= 1):
            raise DecodeError("a FixVignetteRadial opcode with a centre outside the image or "
                              "coefficients that are not finite: the file is corrupt")
        return cls(tuple(vals[:5]), (vals[5], vals[6]))

    def values(self, rows, cols, shape):
        """(len(rows), len(cols)) float32 gains (pixel centres at index + 0.5, as the SDK)."""
        dy, dx = self.r2_part(rows, 0, shape), self.r2_part(cols, 1, shape)
        return self.radial_gain(dy[:, None] + dx[None, :]).astype(np.float32)

    def at(self, ys, xs, shape, plane=0):
        """Gains at scattered pixels (float64)."""
        return self.radial_gain(self.r2_part(ys, 0, shape) + self.r2_part(xs, 1, shape))

    def r2_part(self, pix, axis, shape):
        """The row (axis 0) or column part of r^2 at pixel positions `pix`."""
        h, w = shape
        cy, cx = self.center[1] * h, self.center[0] * w
        rmax = math.hypot(max(cy, h - cy), max(cx, w - cx))
        c = cy if axis == 0 else cx
        return ((np.asarray(pix, np.float64) + 0.5 - c) / rmax) ** 2

    def radial_gain(self, r2):
        """G at squared normalised radii `r2`."""
        g = np.zeros_like(r2)
        for k in reversed(self.k):  # Horner in r^2
            g = (g + k) * r2
        return g + 1.0


def fix_vignette_radial_opcode(k, cx=0.5, cy=0.5, flags=0):
    """A FixVignetteRadial :class:`Opcode` (five coefficients, centre as fractions)."""
    k = list(k) + [0.0] * (5 - len(k))
    return Opcode(3, DNG_1_3, flags, struct.pack(">7d", *k, cx, cy))


# --------------------------------------------------------------- applying
def decode_opcodes(lists, path="", libraw_applies=()):
    """(gains, names): the GainMap/FixVignetteRadial opcodes of each list, and every opcode named.

    `lists` maps the list number (1, 2, 3) to its bytes. Non-optional opcodes that
    change values and that the tool does not apply raise :class:`UnknownOpcodeError`;
    optional ones are named (``"MapTable (optional, not applied)"``). `libraw_applies`
    holds (list, id) pairs LibRaw applies itself (a lossy DNG's OpcodeList2
    MapPolynomial, in LibRaw's ``lossy_dng_load_raw``).
    """
    gains, names = {}, []
    where = f"{path}: " if path else ""
    for k in sorted(lists):
        for op in parse_opcode_list(lists[k]):
            label = f"OpcodeList{k} {op.name}"
            if op.id == 9:
                gains.setdefault(k, []).append(GainMap.from_params(op.params))
            elif op.id == 3:
                gains.setdefault(k, []).append(FixVignetteRadial.from_params(op.params))
            elif (k, op.id) in libraw_applies:
                label += " (applied by LibRaw)"
            elif op.id in IGNORED_OPCODES:
                label += " (left alone: does not change a ratio)"
            elif op.optional:
                label += " (optional, not applied)"
            else:
                raise UnknownOpcodeError(
                    f"{where}the DNG's {label} (id {op.id}) is not optional and this tool does "
                    "not apply it, so the values would not be the camera's; convert the file "
                    "with Adobe DNG Converter or export a linear TIFF/EXR")
            names.append(label)
    return gains, tuple(names)


def _tile_points(a0, a1, tile, parity, offset, maps, shape, axis):
    """Quadrature points (frame positions) and weights along one axis of each tile's pixels
    a0 + parity + 2k: (n_tiles, 4) each. The pixels are split where the first map's points
    fall between them (two pieces at most: a third merges into the second), each piece
    giving its mean -+ its standard deviation, with half its share of the weight each."""
    pix = np.arange(a0 + parity, a1, 2)
    n_tiles = -(-(a1 - a0) // tile)
    t = (pix - a0) // tile
    slot = np.zeros(pix.size, np.int64)
    if maps:
        op = maps[0]
        f = ((pix + offset + 0.5) / shape[axis] - op.origin[axis]) / op.spacing[axis]
        seg = np.floor(np.clip(f, 0.0, op.gains.shape[axis] - 1)).astype(np.int64)
        first = np.full(n_tiles, np.iinfo(np.int64).max)
        np.minimum.at(first, t, seg)
        slot = np.minimum(seg - first[t], 1)
    key = t * 2 + slot
    cnt = np.bincount(key, minlength=2 * n_tiles).astype(np.float64)
    pos = (pix + offset).astype(np.float64)
    mean = np.bincount(key, pos, 2 * n_tiles) / np.maximum(cnt, 1)
    var = np.bincount(key, pos * pos, 2 * n_tiles) / np.maximum(cnt, 1) - mean * mean
    sd = np.sqrt(np.maximum(var, 0.0))
    mean = np.where(cnt > 0, mean, float(a0 + offset))
    points = np.stack([mean - sd, mean + sd], 1).reshape(n_tiles, 4)
    total = np.maximum(cnt.reshape(n_tiles, 2).sum(1), 1)[:, None]
    weights = np.repeat(cnt.reshape(n_tiles, 2) / total / 2.0, 2, axis=1)
    return points, weights


def _compact(points, weights):
    """(positions, (n_tiles, 4) indices into them, weights): a tile's second piece is evaluated
    only where it has pixels (a map point between them), most tiles need two points."""
    n = points.shape[0]
    used = np.flatnonzero(weights[:, 2] > 0)
    pos = np.concatenate([points[:, :2].ravel(), points[used, 2:].ravel()])
    idx = np.zeros((n, 4), np.int64)  # (an unused piece points at 0 with weight 0)
    idx[:, 0] = 2 * np.arange(n)
    idx[:, 1] = idx[:, 0] + 1
    idx[used, 2] = 2 * n + 2 * np.arange(used.size)
    idx[used, 3] = idx[used, 2] + 1
    return pos, idx, weights


def _bilinear_grid(op, rows, cols, shape):
    """A GainMap's gains (float32) at fractional pixel positions rows x cols: rows first on
    the small map, then one gather per column (no BLAS: its threads fight the region
    threads on a shared machine)."""
    g = op.gains[:, :, min(op.plane, op.gains.shape[2] - 1)].astype(np.float64)
    i0, i1, ty = _axis_weights(rows, shape[0], op.origin[0], op.spacing[0], g.shape[0])
    j0, j1, tx = _axis_weights(cols, shape[1], op.origin[1], op.spacing[1], g.shape[1])
    ty = ty.astype(np.float64)[:, None]
    a = (g[i0] * (1.0 - ty) + g[i1] * ty).astype(np.float32)
    return a[:, j0] * (np.float32(1.0) - tx)[None, :] + a[:, j1] * tx[None, :]


def _one_plane(op):
    """A GainMap for a single-plane (CFA) image: the mean of the planes it modifies (a DJI
    OpcodeList3 map per colour, meant for demosaiced RGB); other opcodes as they are."""
    if not isinstance(op, GainMap) or op.gains.shape[2] == 1:
        return op
    lo = min(op.plane, op.gains.shape[2] - 1)
    hi = min(op.plane + max(op.planes, 1), op.gains.shape[2])
    mean = op.gains[:, :, lo:max(hi, lo + 1)].mean(axis=2, keepdims=True).astype(np.float32)
    return dataclasses.replace(op, gains=mean, plane=0, planes=1)


class DngGain:
    """The lens-shading correction of a DNG's opcodes for :class:`estimator.io.image.LinearImage`.

    ``window(y0, y1, x0, x1)`` is the vignetting gain ``g`` of that data window
    (recorded = g * true, so ``g = 1 / G`` with G the opcodes' product of gains);
    :meth:`apply` multiplies a window's values by G directly. ``frame`` is the
    shape of the image the opcodes apply to; ``offset`` (row, column) of the data
    frame in it (OpcodeList1 refers to the whole raw image, with the masked
    borders; 2 and 3 to the active area, which is LibRaw's visible frame).
    """

    rel_sd = 0.0  # the file's own map: no uncertainty of its own is known

    def __init__(self, ops, frame, *, offset=(0, 0), scale=1, cfa_planes=False, source=""):
        # the data have one plane (a mosaic, or the band's single value of demosaiced RGB):
        # a map per colour plane becomes their mean
        ops = [_one_plane(op) for op in ops]
        self.ops, self.frame, self.offset, self.scale = tuple(ops), tuple(frame), offset, scale
        self.cfa_planes = cfa_planes
        self.source = source

    def factor(self, y0, y1, x0, x1):
        """(y1 - y0, x1 - x0) float32 product G of the opcodes' gains over a data window."""
        out = np.ones((y1 - y0, x1 - x0), np.float32)
        oy, ox = self.offset
        for op in self.ops:
            if self.cfa_planes and isinstance(op, GainMap):  # a mosaic: each map on its lattice
                rows = op.lattice(y0 + oy, y1 + oy, 0)
                cols = op.lattice(x0 + ox, x1 + ox, 1)
                if rows.size and cols.size:
                    out[np.ix_(rows - oy - y0, cols - ox - x0)] *= op.values(rows, cols, self.frame)
        if not self.cfa_planes or any(not isinstance(op, GainMap) for op in self.ops):
            out *= self._demosaiced_factor(y0, y1, x0, x1)
        return out

    def _demosaiced_factor(self, y0, y1, x0, x1):
        """G of demosaiced data pixels (and of FixVignetteRadial on any data): each map at the
        pixel's centre; maps on the cells of a CFA lattice averaged over the cells (an exact
        per-plane gain needs the mosaic)."""
        s, (oy, ox) = self.scale, self.offset
        rows = (np.arange(y0, y1) * s + oy).astype(np.float64) + (s - 1) / 2.0
        cols = (np.arange(x0, x1) * s + ox).astype(np.float64) + (s - 1) / 2.0
        radial = np.ones((rows.size, cols.size), np.float32)
        cells = {}
        for op in self.ops:
            if isinstance(op, FixVignetteRadial):
                radial *= op.values(rows, cols, self.frame)
            elif not self.cfa_planes:
                # maps of different CFA cells or colour planes are averaged; of the same, multiplied
                key = (op.area[0] % op.pitch[0], op.area[1] % op.pitch[1], op.pitch,
                       op.plane if op.planes == 1 else -1)
                v = op.values(rows, cols, self.frame, op.plane)
                cells[key] = cells[key] * v if key in cells else v
        if not cells:
            return radial
        return radial * (sum(cells.values()) / np.float32(len(cells)))

    @property
    def tiles_ok(self):
        """True when tile sums of a mosaic can be corrected per tile (:meth:`tile_factors`):
        maps on every pixel or on one cell of the 2x2 CFA, over the whole frame."""
        return self.cfa_planes and self.scale == 1 and all(
            isinstance(op, FixVignetteRadial) or (
                op.pitch[0] in (1, 2) and op.pitch[1] in (1, 2) and op.area[0] <= self.offset[0] + 1
                and op.area[1] <= self.offset[1] + 1 and op.area[2] >= self.frame[0]
                and op.area[3] >= self.frame[1]) for op in self.ops)

    def tile_factors(self, y0, y1, x0, x1, tile, p, q):
        """(nty, ntx) correction factor of the pixels of window cell (p, q) in each tile.

        ``1 / mean(1 / G)`` over those pixels: a tile's ``sum(v) / mean(1 / G)`` is
        ``sum(v G)`` when the scene is uniform within the tile (the recorded v then
        varies as 1 / G; ``mean(G)`` would be biased by var(G) / G^2, 5e-4 on a steep
        synthetic map). Along each axis a tile's pixels are split where a map point
        falls between them (the bilinear map's kinks) into at most two pieces, and each
        piece is represented by its mean +- its standard deviation: exact for a
        quadratic on each piece. A scene edge across a tile leaves the covariance of v
        and G within it (tested against the per-pixel path).
        """
        oy, ox = self.offset
        maps = [op for op in self.ops if isinstance(op, GainMap)
                and not ((y0 + p + oy - op.area[0]) % op.pitch[0])
                and not ((x0 + q + ox - op.area[1]) % op.pitch[1])]  # this CFA cell's maps
        py, iy, wy = _compact(*_tile_points(y0, y1, tile, p, oy, maps, self.frame, 0))
        px, ix, wx = _compact(*_tile_points(x0, x1, tile, q, ox, maps, self.frame, 1))
        g = np.ones((py.size, px.size), np.float32)
        for op in maps:
            g *= _bilinear_grid(op, py, px, self.frame)
        for op in self.ops:
            if isinstance(op, FixVignetteRadial):
                g *= op.radial_gain(op.r2_part(py, 0, self.frame)[:, None]
                                    + op.r2_part(px, 1, self.frame)[None, :])
        inv = np.float32(1.0) / g
        along_x = np.einsum("rbj,bj->rb", inv[:, ix], wx)  # (points along y, tiles along x)
        return 1.0 / np.einsum("ai,aib->ab", wy, along_x[iy])

    def points(self, ys, xs):
        """G at scattered data pixels (float64)."""
        oy, ox = self.offset
        ys, xs = np.asarray(ys) + oy, np.asarray(xs) + ox
        out = np.ones(ys.shape)
        for op in self.ops:
            if isinstance(op, GainMap):
                hit = op.covers(ys, xs)
                out[hit] *= op.at(ys[hit], xs[hit], self.frame, op.plane)
            else:
                out *= op.at(ys, xs, self.frame)
        return out

    def apply(self, values, y0, y1, x0, x1):
        """`values` of the data window [y0:y1, x0:x1] corrected: times G (float32)."""
        return np.multiply(values, self.factor(y0, y1, x0, x1), dtype=np.float32)

    def window(self, y0, y1, x0, x1):
        """The vignetting gain g = 1 / G of a data window (as the flat and profile gains)."""
        return np.float32(1.0) / self.factor(y0, y1, x0, x1)

    def full(self):
        return self.window(0, self.frame[0] - self.offset[0], 0, self.frame[1] - self.offset[1])
