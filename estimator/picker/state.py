"""Picking regions on screen (``sunangle pick``, :func:`estimator.pick`): the model, no drawing.

Coordinates
-----------
Regions live in the sensor's visible frame, before any orientation flip, as
``measure --regions`` reads them (:mod:`estimator.measure.regions`). The window shows the
photo upright: *display* coordinates are those of the frame after LibRaw's
orientation code (:attr:`estimator.io.image.Metadata.flip`), whose bits say, in
LibRaw's order, mirror the columns (1), mirror the rows (2), then swap the axes
(4): EXIF orientations 1..8 are codes 0, 1, 3, 2, 4, 6, 7, 5 (6 = 90 deg clockwise,
5 = 90 deg counter-clockwise, 3 = 180 deg). Points are continuous: pixel ``(x, y)``
covers ``[x, x+1) x [y, y+1)`` in either frame.

:class:`RegionState` holds the regions (kind lit/shadow, a Rect or Polygon in sensor
coordinates) with add, move, delete and undo; :class:`Picker` adds the decoded photo
(:class:`estimator.picker.live.PhotoSession`), the live measurement and the
regions file. :mod:`estimator.picker.window` draws it with matplotlib's widgets.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace

from ..errors import RegionError
from ..io.atomic import write_text
from ..measure.regions import MaskRegion, Polygon, Rect, load_regions_file, parse_regions_document
from ..scene.model import SceneInputs
from .live import PhotoSession

__all__ = ["EXIF_TO_FLIP", "display_shape", "to_display", "to_sensor", "orient_array",
           "rect_from_display", "polygon_from_display", "outline", "contains", "translate",
           "PickedRegion", "RegionState", "Picker", "default_output", "KINDS"]

KINDS = ("lit", "shadow")
#: EXIF orientation -> LibRaw's orientation code (LibRaw's own table, "50132467"[o & 7]).
EXIF_TO_FLIP = {1: 0, 2: 1, 3: 3, 4: 2, 5: 4, 6: 6, 7: 7, 8: 5}
#: Smallest rectangle side drawn on screen [frame px]: anything smaller was a click.
MIN_SIDE = 2


# ------------------------------------------------------------ orientation
def display_shape(frame_shape, flip):
    """(rows, columns) of the upright photo."""
    h, w = frame_shape
    return (w, h) if flip & 4 else (h, w)


def to_display(x, y, frame_shape, flip):
    """Sensor point(s) (x, y) -> display point(s); numbers or numpy arrays."""
    h, w = frame_shape
    if flip & 1:
        x = w - x
    if flip & 2:
        y = h - y
    return (y, x) if flip & 4 else (x, y)


def to_sensor(x, y, frame_shape, flip):
    """Display point(s) (x, y) -> sensor point(s): the inverse of :func:`to_display`."""
    h, w = frame_shape
    if flip & 4:
        x, y = y, x
    if flip & 1:
        x = w - x
    if flip & 2:
        y = h - y
    return x, y


def orient_array(a, flip):
    """An (M, N, ...) array in the sensor's orientation, shown upright (what LibRaw's flip does)."""
    if flip & 2:
        a = a[::-1]
    if flip & 1:
        a = a[:, ::-1]
    return a.swapaxes(0, 1) if flip & 4 else a


def rect_from_display(x0, y0, x1, y1, frame_shape, flip):
    """The sensor Rect of a rectangle drawn on screen (snapped to pixel edges, inside the
    frame), or None when it is under :data:`MIN_SIDE` px on a side."""
    h, w = frame_shape
    (ax, ay), (bx, by) = (to_sensor(x0, y0, frame_shape, flip),
                          to_sensor(x1, y1, frame_shape, flip))
    sx0, sx1 = (min(max(int(round(v)), 0), w) for v in sorted((ax, bx)))
    sy0, sy1 = (min(max(int(round(v)), 0), h) for v in sorted((ay, by)))
    if sx1 - sx0 < MIN_SIDE or sy1 - sy0 < MIN_SIDE:
        return None
    return Rect(sx0, sy0, sx1, sy1)


def polygon_from_display(verts, frame_shape, flip):
    """The sensor Polygon of vertices clicked on screen (inside the frame, 0.01 px), or None
    when fewer than three distinct vertices enclose less than a pixel."""
    h, w = frame_shape
    pts = []
    for x, y in verts:
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        sx, sy = to_sensor(float(x), float(y), frame_shape, flip)
        p = (round(min(max(sx, 0.0), w), 2), round(min(max(sy, 0.0), h), 2))
        if not pts or p != pts[-1]:
            pts.append(p)
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts.pop()
    if len(pts) < 3 or abs(_area(pts)) < 1.0:
        return None
    return Polygon(tuple(pts))


def _area(pts):
    return 0.5 * sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(pts, pts[1:] + pts[:1]))


def _corners(shape):
    if isinstance(shape, Rect):
        return [(shape.x0, shape.y0), (shape.x1, shape.y0), (shape.x1, shape.y1),
                (shape.x0, shape.y1)]
    return [tuple(p) for p in shape.points]


def outline(shape, frame_shape, flip):
    """Display vertices of a Rect or Polygon's outline."""
    return [to_display(x, y, frame_shape, flip) for x, y in _corners(shape)]


def contains(shape, x, y):
    """True when the sensor point (x, y) lies inside the Rect or Polygon (even-odd rule)."""
    if isinstance(shape, Rect):
        return shape.x0 <= x < shape.x1 and shape.y0 <= y < shape.y1
    inside = False
    pts = shape.points
    for (xa, ya), (xb, yb) in zip(pts, pts[1:] + pts[:1]):
        if (ya > y) != (yb > y) and x < xa + (y - ya) * (xb - xa) / (yb - ya):
            inside = not inside
    return inside


def translate(shape, dx, dy, frame_shape, flip):
    """`shape` moved by the display vector (dx, dy), kept inside the frame (whole pixels
    for a Rect)."""
    ox, oy = to_sensor(0.0, 0.0, frame_shape, flip)
    px, py = to_sensor(float(dx), float(dy), frame_shape, flip)
    sx, sy = px - ox, py - oy
    h, w = frame_shape
    xs, ys = zip(*_corners(shape))
    if isinstance(shape, Rect):
        sx, sy = int(round(sx)), int(round(sy))
    sx = min(max(sx, -min(xs)), w - max(xs))
    sy = min(max(sy, -min(ys)), h - max(ys))
    if isinstance(shape, Rect):
        return Rect(shape.x0 + sx, shape.y0 + sy, shape.x1 + sx, shape.y1 + sy)
    return Polygon(tuple((round(x + sx, 2), round(y + sy, 2)) for x, y in shape.points))


# ------------------------------------------------------------------ state
@dataclass(frozen=True)
class PickedRegion:
    """One region: `kind` lit or shadow, `shape` a Rect or Polygon in sensor coordinates,
    `source` where it came from (``drawn``, ``auto`` suggestion, ``file``)."""

    kind: str
    shape: object
    source: str = "drawn"

    def __post_init__(self):
        if self.kind not in KINDS:
            raise RegionError(f"region kind must be lit or shadow, got {self.kind!r}")
        if not isinstance(self.shape, (Rect, Polygon)):
            raise RegionError("the picker edits rectangles and polygons; a mask region cannot "
                              "be drawn (measure it with --regions)")


class RegionState:
    """The regions being picked, with their history: every change can be undone.

    Methods that change the regions return True when they did.
    """

    def __init__(self, frame_shape, flip=0, regions=()):
        self.frame_shape, self.flip = tuple(frame_shape), int(flip) & 7
        self.regions = tuple(regions)
        self.selected = None
        self.history = []  # (regions, selected) before each change

    @property
    def display_shape(self):
        return display_shape(self.frame_shape, self.flip)

    def shapes(self, kind):
        return [r.shape for r in self.regions if r.kind == kind]

    def counts(self):
        return {k: len(self.shapes(k)) for k in KINDS}

    def _change(self, regions, selected):
        self.history.append((self.regions, self.selected))
        self.regions, self.selected = tuple(regions), selected
        return True

    def add(self, region):
        return self._change(self.regions + (region,), len(self.regions))

    def add_display_rect(self, kind, x0, y0, x1, y1):
        rect = rect_from_display(x0, y0, x1, y1, self.frame_shape, self.flip)
        return rect is not None and self.add(PickedRegion(kind, rect))

    def add_display_polygon(self, kind, verts):
        poly = polygon_from_display(verts, self.frame_shape, self.flip)
        return poly is not None and self.add(PickedRegion(kind, poly))

    def delete(self, index=None):
        index = self.selected if index is None else index
        if index is None or not 0 <= index < len(self.regions):
            return False
        return self._change(self.regions[:index] + self.regions[index + 1:], None)

    def move(self, index, dx, dy):
        """Move region `index` by the display vector (dx, dy)."""
        old = self.regions[index]
        shape = translate(old.shape, dx, dy, self.frame_shape, self.flip)
        if shape == old.shape:
            return False
        regions = list(self.regions)
        regions[index] = replace(old, shape=shape)
        return self._change(regions, index)

    def undo(self):
        if not self.history:
            return False
        self.regions, self.selected = self.history.pop()
        return True

    def select(self, index):
        self.selected = index if index is not None and 0 <= index < len(self.regions) else None

    def hit(self, x, y):
        """Index of the topmost region under the display point (x, y), or None."""
        sx, sy = to_sensor(x, y, self.frame_shape, self.flip)
        for i in range(len(self.regions) - 1, -1, -1):
            if contains(self.regions[i].shape, sx, sy):
                return i
        return None

    def outline(self, index):
        return outline(self.regions[index].shape, self.frame_shape, self.flip)


# ------------------------------------------------------------------ picker
def default_output(photo):
    """The regions file written when none is named: ``STEM.regions.json`` beside the photo."""
    return os.path.splitext(os.fspath(photo))[0] + ".regions.json"


def _document_text(doc):
    """A regions document as JSON text, one region per line."""
    parts = []
    for key, value in doc.items():
        if key in KINDS:
            items = ",\n".join(f"    {json.dumps(v)}" for v in value)
            parts.append(f'  "{key}": [\n{items}\n  ]')
        else:
            parts.append(f"  {json.dumps(key)}: {json.dumps(value)}")
    return "{\n" + ",\n".join(parts) + "\n}\n"


class Picker:
    """Regions picked on a photo, measured live, written as a regions file.

    Parameters
    ----------
    photo : str or os.PathLike
    output : str, optional
        The regions file :meth:`write` writes (default :func:`default_output`).
    force : bool
        Let :meth:`write` replace an existing file.
    regions : str, optional
        A regions file to start from (rectangles and polygons; its geometry is kept).
    auto : bool
        Start from the ``--auto`` suggestion when there is no `regions` file.
    **options
        Those of :func:`estimator.pipeline.measure_photo` (method, mode, band, K, scene ...).

    Attributes
    ----------
    state : RegionState
    session : PhotoSession
    outcome : Outcome
        The measurement of the current regions (after every change).
    auto_note : str or None
        Why there is no auto suggestion, when there is none.
    """

    def __init__(self, photo, *, output=None, force=False, regions=None, auto=True, **options):
        start, self.geometry = (), None
        if regions is not None:  # a bad start file fails before the decode
            lit, shadow, doc = load_regions_file(regions)
            if any(isinstance(r, MaskRegion) for r in lit + shadow):
                raise RegionError(f"{regions}: holds a mask region; the picker edits rectangles "
                                  "and polygons only")
            start = tuple(PickedRegion(k, s, "file") for k, ss in (("lit", lit), ("shadow", shadow))
                          for s in ss)
            self.geometry = doc.get("geometry")
        scene = options.pop("scene", None) or SceneInputs()
        if self.geometry and scene.geometry is None:
            scene = replace(scene, geometry=self.geometry)
        self.output = os.fspath(output) if output is not None else default_output(photo)
        self.force = force
        self.session = PhotoSession(photo, scene=scene, **options)
        self.state = RegionState(self.session.frame_shape, self.session.flip, start)
        self.auto_note = None
        self.written = None  # (path, document) of the last write
        self.baseline = self.to_regions_document() if start else None  # as loaded or written
        self.view = None     # set by estimator.picker.window
        if not (auto and not start and self.suggest()):
            self.update()

    # ---------------------------------------------------------------- edits
    def suggest(self):
        """Start from the ``--auto`` suggestion (replaces the regions; not undoable)."""
        try:
            lit, shadow = self.session.auto_suggestion()
        except RegionError as exc:
            self.auto_note = f"no auto suggestion: {' '.join(str(exc).split())}"
            return False
        self.state.regions = (PickedRegion("lit", lit, "auto"), PickedRegion("shadow", shadow, "auto"))
        self.state.selected, self.state.history = None, []
        self.auto_note = None
        self.update()
        return True

    def update(self):
        """Measure the current regions; returns the :class:`Outcome`."""
        self.outcome = self.session.measure(self.state.shapes("lit"), self.state.shapes("shadow"))
        return self.outcome

    def _edit(self, changed):
        if changed:
            self.update()
        return changed

    def add(self, kind, shape):
        """Add a Rect or Polygon (sensor coordinates) of `kind` and measure again."""
        return self._edit(self.state.add(PickedRegion(kind, shape)))

    def add_display_rect(self, kind, x0, y0, x1, y1):
        return self._edit(self.state.add_display_rect(kind, x0, y0, x1, y1))

    def add_display_polygon(self, kind, verts):
        return self._edit(self.state.add_display_polygon(kind, verts))

    def move(self, index, dx, dy):
        return self._edit(self.state.move(index, dx, dy))

    def delete(self, index=None):
        return self._edit(self.state.delete(index))

    def undo(self):
        return self._edit(self.state.undo())

    # -------------------------------------------------------------- results
    @property
    def result(self):
        """The PhotoResult of the current regions, or None (see ``outcome.error``)."""
        return self.outcome.result

    @property
    def regions(self):
        """``{"lit": [Rect/Polygon ...], "shadow": [...]}`` in sensor coordinates."""
        return {k: self.state.shapes(k) for k in KINDS}

    def to_regions_document(self):
        """The regions file's content: what ``measure --regions`` reads."""
        doc = {k: [s.to_dict() for s in v] for k, v in self.regions.items()}
        if self.geometry:
            doc["geometry"] = self.geometry
        return doc

    @property
    def unsaved(self):
        """True when there are regions that were not written as they are."""
        return bool(self.state.regions) and self.to_regions_document() != self.baseline

    def write(self, path=None, force=None):
        """Write the regions file atomically; returns its path.

        Never over an existing file without `force` (the picker's own file of this
        session excepted). Raises RegionError without a lit and a shadow region.
        """
        doc = self.to_regions_document()
        if not doc["lit"] or not doc["shadow"]:
            raise RegionError("nothing to write yet: draw at least one lit and one shadow region")
        path = os.fspath(path) if path is not None else self.output
        force = self.force if force is None else force
        own = self.written is not None and os.path.abspath(self.written[0]) == os.path.abspath(path)
        text = _document_text(doc)
        parse_regions_document(text)  # what measure reads, or an error before anything is written
        write_text(path, text, force or own)
        self.written, self.baseline = (path, doc), doc
        return path

    def __repr__(self):
        c = self.state.counts()
        return (f"<Picker {os.path.basename(self.session.path)}: lit {c['lit']}, shadow "
                f"{c['shadow']} regions{', unsaved' if self.unsaved else ''}>")
