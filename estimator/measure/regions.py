"""Lit and shadow regions: user specs (rectangles, polygons, masks, JSON); automatic finding
is :mod:`estimator.measure.finder` (``find_regions`` and ``AutoRegions`` are here too).

Coordinates are those of the sensor's visible frame (see :mod:`estimator.io.image`):
``x`` = column, ``y`` = row, pixel ``(x, y)`` covers ``[x, x+1) x [y, y+1)``.
Rectangles ``x0,y0,x1,y1`` are half-open; a polygon holds the pixels whose
centres ``(x + 0.5, y + 0.5)`` lie inside it, a centre on its boundary counting on
left and top edges only (as for rectangles: polygons sharing an edge do not overlap).
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
from dataclasses import dataclass, field

import numpy as np

from ..errors import DecodeError, RegionError
from ..io.decode import read_mask
from .finder import AutoRegions, _otsu_split, find_regions  # noqa: F401  (the finder's names, here as before)
from .tiles import WindowMask, check_disjoint

__all__ = ["Rect", "Polygon", "MaskRegion", "AutoRegions", "parse_rect", "parse_region_list",
           "load_mask", "load_regions_file", "parse_regions_document", "check_geometry",
           "rasterize", "to_window_mask", "find_regions", "WindowMask", "check_disjoint"]


@dataclass(frozen=True)
class Rect:
    """Half-open pixel rectangle [x0, x1) x [y0, y1). [px]"""

    x0: int
    y0: int
    x1: int
    y1: int

    def bbox(self):
        return self.x0, self.y0, self.x1, self.y1

    def to_dict(self):
        return {"rect": [self.x0, self.y0, self.x1, self.y1]}


@dataclass(frozen=True)
class Polygon:
    """Polygon of (x, y) vertices in frame coordinates. [px]"""

    points: tuple

    def bbox(self):
        xs = [p[0] for p in self.points]
        ys = [p[1] for p in self.points]
        return (int(math.floor(min(xs))), int(math.floor(min(ys))),
                int(math.ceil(max(xs))), int(math.ceil(max(ys))))

    def to_dict(self):
        return {"polygon": [list(p) for p in self.points]}


@dataclass(frozen=True)
class MaskRegion:
    """A boolean mask of the whole frame (from a mask image)."""

    mask: np.ndarray = field(repr=False)
    source: str = ""

    def bbox(self):
        ys, xs = np.nonzero(self.mask)
        if ys.size == 0:
            return 0, 0, 0, 0
        return int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1

    def to_dict(self):
        return {"mask": self.source}


# ------------------------------------------------------------------ parsing
#: Limits: file size, regions per side, polygon vertices, |coordinate| [px] (beyond any
#: sensor), a polygon's edge-row crossings and the pixels of all polygons' boxes (work, memory).
MAX_FILE_BYTES, MAX_REGIONS, MAX_POLYGON_VERTICES, MAX_COORD = 64 * 2**20, 1000, 10**6, 10**7
MAX_POLYGON_CROSSINGS, MAX_POLYGON_PIXELS = 20_000_000, 2_000_000_000
_KINDS = 'one of {"rect": [x0, y0, x1, y1]}, {"polygon": [[x, y], ...]} or {"mask": FILE}'
_RECT_TEXT = re.compile(r"[+-]?[0-9]+")


def parse_rect(text):
    """Parse ``"x0,y0,x1,y1"`` (CLI form) into a Rect."""
    parts = str(text).replace(" ", "").split(",")
    if len(parts) != 4 or not all(_RECT_TEXT.fullmatch(p) for p in parts):
        raise RegionError(f"rectangle must be four integers x0,y0,x1,y1, got {text!r}")
    if any(abs(v := int(p)) > MAX_COORD for p in parts):
        raise RegionError(f"rectangle {text!r} has a coordinate beyond {MAX_COORD} px, got {v}")
    return _rect([int(p) for p in parts], text)


def _rect(vals, text):
    x0, y0, x1, y1 = (int(v) for v in vals)
    if x1 <= x0 or y1 <= y0:
        raise RegionError(f"rectangle {text!r} is empty: need x0 < x1 and y0 < y1 (half-open)")
    return Rect(x0, y0, x1, y1)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _positive_finite(v):
    return _is_number(v) and abs(v) < 1e300 and math.isfinite(v) and v > 0


def _coord(v, what, integer):
    """One coordinate from JSON: a finite number in range; whole pixels for rectangles."""
    if not _is_number(v):
        raise RegionError(f"{what} must be {'an integer' if integer else 'a number'}, got {_short(v)}")
    if not math.isfinite(v) or abs(v) > MAX_COORD:
        raise RegionError(f"{what} {v!r} is out of range (|value| <= {MAX_COORD} px)")
    if integer:
        if isinstance(v, float) and not v.is_integer():
            raise RegionError(f"{what} must be a whole pixel number, got {v!r}")
        return int(v)
    return float(v)


def _short(v):
    text = json.dumps(v, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def parse_region_list(items, name, base_dir="."):
    """Parse a list of region dicts ({"rect": ...}, {"polygon": ...}, {"mask": file}).

    Rectangles are four whole numbers, polygons 3 to :data:`MAX_POLYGON_VERTICES`
    finite [x, y] points, masks a file name; anything else raises RegionError.
    """
    items = [items] if isinstance(items, dict) else items
    if not isinstance(items, (list, tuple)) or not items:
        raise RegionError(f"{name} regions must be a non-empty list of {_KINDS}")
    if len(items) > MAX_REGIONS:
        raise RegionError(f"{name}: {len(items)} regions, at most {MAX_REGIONS}; use a mask image")
    out = []
    for i, item in enumerate(items):
        where = f"{name} region {i + 1}"
        if not isinstance(item, dict) or len(item) != 1:
            raise RegionError(f"{where} {_short(item)}: expected {_KINDS}")
        (kind, value), = item.items()
        if kind == "rect":
            if not isinstance(value, (list, tuple)) or len(value) != 4:
                raise RegionError(f"{where}: rect must be [x0, y0, x1, y1], got {_short(value)}")
            vals = [_coord(v, f"{where}: rect value", True) for v in value]
            out.append(_rect(vals, list(value)))
        elif kind == "polygon":
            out.append(_polygon(value, where))
        elif kind == "mask":
            if not isinstance(value, str) or not value.strip():
                raise RegionError(f"{where}: mask must be a file name, got {_short(value)}")
            out.append(load_mask(os.path.join(os.fspath(base_dir), value)))
        else:
            raise RegionError(f"{where}: unknown kind {kind!r}; use rect, polygon or mask")
    return out


def _polygon(value, where):
    if not isinstance(value, (list, tuple)) or len(value) < 3:
        raise RegionError(f"{where}: polygon needs at least 3 finite [x, y] points, "
                          f"got {_short(value)}")
    if len(value) > MAX_POLYGON_VERTICES:
        raise RegionError(f"{where}: polygon has {len(value)} vertices, at most "
                          f"{MAX_POLYGON_VERTICES}; simplify it or use a mask image")
    bad = next((p for p in value if not isinstance(p, (list, tuple)) or len(p) != 2), None)
    if bad is not None:
        raise RegionError(f"{where}: polygon points must be [x, y] pairs, got {_short(bad)}")
    return Polygon(tuple((_coord(x, f"{where}: polygon x", False),
                          _coord(y, f"{where}: polygon y", False)) for x, y in value))


def load_mask(path):
    """A mask image (any format OpenImageIO reads): nonzero pixels are in the region."""
    if not os.path.isfile(path):
        what = "not found" if not os.path.exists(path) else "not a regular file"
        raise RegionError(f"{path}: mask image {what}; give a mask file next to the regions file")
    try:
        mask = read_mask(path)
    except DecodeError as exc:
        raise RegionError(str(exc)) from None
    return MaskRegion(mask, os.path.basename(path))


def load_regions_file(path):
    """(lit regions, shadow regions, the whole document) of a JSON regions file or sidecar.

    ``{"lit": [...], "shadow": [...]}`` with an optional ``"geometry"``, or a sidecar with the
    same under ``"regions"``. Strict: NaN, Infinity, numbers beyond the float range, duplicate
    or unknown keys, wrong types and too deep nesting raise RegionError.
    """
    path = os.fspath(path)
    try:
        with open(os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)), "rb") as f:  # a FIFO: no wait
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise RegionError(f"{path}: not a regular file; give a JSON regions file")
            data = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise RegionError(f"{path}: regions file not found") from None
    except OSError as exc:
        raise RegionError(f"{path}: cannot read the regions file ({exc.strerror or exc})") from None
    if len(data) > MAX_FILE_BYTES:
        raise RegionError(f"{path}: regions file larger than {MAX_FILE_BYTES // 2**20} MB; "
                          "use a mask image for large regions")
    try:
        return parse_regions_document(data, os.path.dirname(os.path.abspath(path)))
    except RegionError as exc:
        raise RegionError(f"{path}: {exc}") from None


def parse_regions_document(data, base_dir="."):
    """Parse the bytes or text of a regions file; see :func:`load_regions_file`."""
    doc = _strict_json(data)
    if not isinstance(doc, dict):
        raise RegionError('expected a JSON object {"lit": [...], "shadow": [...]}')
    regs = doc.get("regions", doc)
    known = {"lit", "shadow", "geometry"} if regs is doc else {"regions", "geometry", *_SIDECAR_TYPES}
    newer = str(doc.get("format", "")).startswith("estimator-scene/")  # a sidecar may grow keys
    if (unknown := sorted(set(doc) - known)) and not newer:
        raise RegionError(f"unknown key {unknown[0]!r}; a regions file holds lit, shadow and "
                          "optionally geometry (or a sidecar's entries)")
    if not isinstance(regs, dict) or {"lit", "shadow"} - set(regs) or regs is not doc and len(regs) > 2:
        raise RegionError('expected {"lit": [...], "shadow": [...]} (optionally under "regions")')
    _check_sidecar(doc)
    if "geometry" in doc:
        check_geometry(doc["geometry"])
    return (parse_region_list(regs["lit"], "lit", base_dir),
            parse_region_list(regs["shadow"], "shadow", base_dir), doc)


def _strict_json(data):
    try:
        data = data.decode("utf-8-sig") if isinstance(data, bytes) else data
    except UnicodeDecodeError as exc:
        raise RegionError(f"not UTF-8 text (byte {exc.start}); save the file as UTF-8 JSON") from None
    try:
        return json.loads(data, parse_constant=_no_constant, parse_float=_finite_float,
                          object_pairs_hook=_unique_keys)
    except RecursionError:
        raise RegionError("JSON nested too deeply; a regions file is a few levels deep") from None
    except RegionError:
        raise
    except ValueError as exc:  # JSONDecodeError, and integers beyond Python's digit limit
        raise RegionError(f"not a readable JSON regions file ({exc})") from None


def _no_constant(name):
    raise RegionError(f"JSON holds {name}, which strict JSON has no number for; write a finite number")


def _finite_float(text):
    if not math.isfinite(v := float(text)):
        raise RegionError(f"number {text[:30]} is beyond the float range; write a finite number")
    return v


def _unique_keys(pairs):
    if len(out := dict(pairs)) < len(pairs):
        seen = set()
        dup = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise RegionError(f"key {dup!r} appears twice in one object; keep one")
    return out


#: Sidecar entries and their types (other entries of a sidecar are left alone).
_SIDECAR_TYPES = {"format": str, "image": str, "truth": dict, "scene": dict, "camera": dict,
                  "command": (str, type(None)), "encoding": str}


def _check_sidecar(doc):
    for key, typ in _SIDECAR_TYPES.items():
        if key in doc and not isinstance(doc[key], typ):
            raise RegionError(f'"{key}" has the wrong type ({type(doc[key]).__name__})')
    for k, v in (doc.get("truth") or {}).items():
        if v is not None and not isinstance(v, (int, float, str)):
            raise RegionError(f'"truth" entry {k!r} must be a number, got {_short(v)}')
        # the two that results and figures read as numbers: finite (a 400-digit integer is not
        # a float) and > 0; measure and batch refuse such a sidecar alike
        if k in ("ratio", "solid_angle_sr") and v is not None and not _positive_finite(v):
            raise RegionError(f'"truth" entry {k!r} must be a finite number > 0, got {_short(v)}')


#: Geometry kinds and the numbers each takes (see estimator.scene.skyview.sky_view_from_geometry).
_GEOMETRY = {"wall": ("height", "distance"),
             "canyon": ("height1", "distance1", "height2", "distance2"),
             "plate": ("width", "length", "height"), "pole": ("diameter", "height", "distance")}
#: Optional numbers of a kind (positions in metres east/north, azimuths in degrees; any sign).
_GEOMETRY_OPTIONAL = {"wall": {"azimuth", "albedo"}, "canyon": {"azimuth", "albedo"},
                      "plate": {"x", "y", "azimuth", "albedo"}, "pole": {"azimuth", "albedo"}}
MAX_BOXES = 200


def check_geometry(geometry):
    """Check a regions file's ``geometry``: ``{"lit"|"shadow": {kind: values}}``, or RegionError.

    Kinds as :func:`estimator.scene.skyview.sky_view_from_geometry` reads them; lengths
    finite and >= 0 (box corners of any sign), V in (0, 1].
    """
    example = '{"shadow": {"wall": {"height": 3, "distance": 1}}}'
    if not isinstance(geometry, dict) or not geometry:
        raise RegionError(f"geometry must be an object like {example}, got {_short(geometry)}")
    for side, spec in geometry.items():
        where = f"geometry of the {side} patch"
        if side == "extent" and isinstance(spec, dict) and set(spec) <= {"lit", "shadow"} and all(
                isinstance(e, list) and len(e) == 2 for e in spec.values()):
            for c in (c for e in spec.values() for c in e):  # the patches' size [m], area means
                _length(c, "geometry extent")
            continue
        if side not in ("lit", "shadow"):
            raise RegionError(f"geometry key {side!r}: expected lit or shadow, e.g. {example}")
        (kind, v), = spec.items() if isinstance(spec, dict) and len(spec) == 1 else [(None, 0)]
        if kind in _GEOMETRY:
            need, extra = set(_GEOMETRY[kind]), _GEOMETRY_OPTIONAL[kind]
            if not isinstance(v, dict) or not need <= set(v) <= need | extra:
                raise RegionError(f"{where}: {kind} must be {{{', '.join(_GEOMETRY[kind])}}} "
                                  f"with numbers (optionally {', '.join(sorted(extra))}), "
                                  f"got {_short(v)}")
            for k, c in v.items():
                _length(c, f"{where}: {kind} {k}", signed=k in extra and k != "albedo")
            if not 0 <= v.get("albedo", 0) <= 1:
                raise RegionError(f"{where}: albedo must be in [0, 1], got {_short(v['albedo'])}")
        elif kind == "boxes":
            if (not isinstance(v, list) or not 0 < len(v) <= MAX_BOXES
                    or not all(isinstance(b, list) and len(b) in (5, 6) for b in v)):
                raise RegionError(f"{where}: boxes must be a list of 1 to {MAX_BOXES} "
                                  f"[x0, x1, y0, y1, height(, albedo)] lists, got {_short(v)}")
            for c in (c for box in v for c in box):
                _length(c, f"{where}: box value", signed=True)
        elif kind == "sky_view":
            if not _is_number(v) or not 0 < v <= 1:
                raise RegionError(f"{where}: sky_view must be a number in (0, 1], got {_short(v)}")
        else:
            raise RegionError(f"{where} must hold one of wall, canyon, boxes, sky_view, plate, pole, "
                              f"got {_short(spec)}")


def _length(v, what, signed=False):
    if not _is_number(v) or not math.isfinite(v) or abs(v) > 1e6 or (v < 0 and not signed):
        raise RegionError(f"{what} must be a finite number{'' if signed else ' >= 0'} "
                          f"(metres, up to 1e6), got {_short(v)}")


# -------------------------------------------------------------- rasterising
def _check_inside(region, frame_shape, name):
    h, w = frame_shape
    if isinstance(region, MaskRegion):
        if region.mask.shape != (h, w):
            raise RegionError(f"{name} mask {region.source} is {region.mask.shape[1]}x"
                              f"{region.mask.shape[0]}, the image frame is {w}x{h}")
        return
    x0, y0, x1, y1 = region.bbox()
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:  # every side: one row or column past is outside
        raise RegionError(f"{name} region {_short(region.to_dict())} is outside the image frame "
                          f"(width {w}, height {h}; x = column, y = row)")


def _paint(region, mask, y0, x0):
    """Add `region` to `mask`, the frame window starting at (y0, x0)."""
    if isinstance(region, MaskRegion):
        mask |= region.mask[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]]
        return
    bx0, by0, bx1, by1 = region.bbox()
    box = mask[by0 - y0:by1 - y0, bx0 - x0:bx1 - x0]
    if isinstance(region, Rect):
        box[...] = True
    else:  # the polygon rasterised in its own bounding box
        box |= _polygon_mask(region.points, by0, bx0, box.shape)


def _polygon_mask(points, y0, x0, shape, chunk=2_000_000):
    """Pixels of the window at (y0, x0) whose centres lie inside the polygon (even-odd rule).

    Scanline fill: an edge crosses the rows whose centre is in its half-open y span; a pixel
    is inside when an odd number of crossings lies to its right. Work grows with the
    crossings (about twice the rows for a simple polygon): 200,000 vertices in a fraction of a second.
    """
    h, w = shape
    p = np.asarray(points, np.float64)
    xa, ya = p[:, 0] - (x0 + 0.5), p[:, 1] - (y0 + 0.5)  # pixel (r, c) has its centre at (c, r)
    xb, yb = np.roll(xa, -1), np.roll(ya, -1)
    r0 = np.clip(np.ceil(np.minimum(ya, yb)), 0, h).astype(np.int64)
    r1 = np.clip(np.ceil(np.maximum(ya, yb)), 0, h).astype(np.int64)
    n = r1 - r0
    if int(n.sum()) > MAX_POLYGON_CROSSINGS:
        raise RegionError(f"polygon of {len(p)} vertices crosses the rows {int(n.sum())} times, "
                          f"at most {MAX_POLYGON_CROSSINGS}; simplify it or use a mask image")
    flips = np.zeros((h, w + 1), np.uint8)  # parity of crossings per row, at column index k
    step = max(1, chunk // max(1, int(n.max())))  # edges per pass: at most `chunk` crossings
    for i in range(0, len(n), step):
        ni = n[i:i + step]
        e = np.repeat(np.arange(i, i + ni.size), ni)
        rows = r0[e] + np.arange(e.size) - np.repeat(np.cumsum(ni) - ni, ni)
        t = (rows - ya[e]) / (yb[e] - ya[e])
        k = np.clip(np.ceil(xa[e] + t * (xb[e] - xa[e])), 0, w).astype(np.int64)
        u, c = np.unique(rows * (w + 1) + k, return_counts=True)
        flips.reshape(-1)[u[(c & 1) == 1]] ^= 1
    left = np.bitwise_xor.accumulate(flips, axis=1)  # parity of crossings at or left of column c
    return (left[:, -1:] ^ left[:, :w]).astype(bool)


def rasterize(regions, frame_shape, name="region"):
    """Union of regions as a full-frame bool mask."""
    return to_window_mask(regions, frame_shape, 1, name).full(frame_shape)


def to_window_mask(regions, frame_shape, scale=1, name="region"):
    """Union of regions as a WindowMask in data pixels (frame pixels / `scale`).

    In ``half`` mode (scale 2) a data pixel belongs to the region when all the
    frame pixels it covers do.
    """
    for r in regions:
        _check_inside(r, frame_shape, name)
    boxes = np.array([r.bbox() for r in regions])
    x0, y0 = int(boxes[:, 0].min()), int(boxes[:, 1].min())
    x1, y1 = int(boxes[:, 2].max()), int(boxes[:, 3].max())
    # align the window to the data grid
    x0, y0 = x0 - x0 % scale, y0 - y0 % scale
    x1, y1 = x1 + (-x1) % scale, y1 + (-y1) % scale
    x1, y1 = min(x1, frame_shape[1]), min(y1, frame_shape[0])
    shape = (y1 - y0, x1 - x0)
    if len(regions) == 1 and isinstance(regions[0], Rect) and (
            scale == 1 or not (boxes[0] % scale).any()):  # a rectangle on the data grid
        return WindowMask.rectangle(y0 // scale, y1 // scale, x0 // scale, x1 // scale)
    if (area := sum(int((b[2] - b[0]) * (b[3] - b[1])) for r, b in zip(regions, boxes)
                    if isinstance(r, Polygon))) > MAX_POLYGON_PIXELS:
        raise RegionError(f"{name} polygons cover {area} px of bounding boxes, at most "
                          f"{MAX_POLYGON_PIXELS}; use fewer polygons or a mask image")
    mask = np.zeros(shape, bool)
    for r in regions:
        _paint(r, mask, y0, x0)
    if scale > 1:
        hh, ww = shape[0] // scale, shape[1] // scale
        # a data pixel is in when all its frame pixels are: an AND of strided views (a
        # reduction over two short axes is 10x slower)
        full = mask[: hh * scale, : ww * scale]
        mask = np.logical_and.reduce([full[i::scale, j::scale]
                                      for i in range(scale) for j in range(scale)])
    wm = WindowMask(y0 // scale, y0 // scale + mask.shape[0], x0 // scale,
                    x0 // scale + mask.shape[1], mask)
    if wm.count == 0:
        raise RegionError(f"{name} region selects no pixels"
                          + (" at half size" if scale > 1 else ""))
    return wm
