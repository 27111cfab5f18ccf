"""The picker's window: the photo upright, the regions, matplotlib's selectors, a live panel.

A thin view of :class:`estimator.picker.state.Picker`: every edit goes through the picker
(which measures again), then the view redraws. It runs in any interactive matplotlib
backend (a desktop window, or a Jupyter notebook with ``%matplotlib widget`` and
ipympl) and on a bare Agg canvas (the tests drive it with synthetic events).
"""

from __future__ import annotations

import os
import sys
import textwrap

import numpy as np

from ..errors import EstimatorError
from ..report import COLORS, pixel_aspect
from .live import encode_preview, panel_text
from .state import KINDS, Picker, orient_array, to_display, to_sensor

__all__ = ["PickerView", "pick", "display_problem", "HELP", "KEYS"]

#: Keys of the window (also shown in it).
KEYS = (("drag", "draw a rectangle"),
        ("", "(from inside a region: move it)"),
        ("click", "select a region"),
        ("l / s", "draw lit / shadow regions"),
        ("p", "rectangles <-> polygons: click the"),
        ("", "vertices, close on the first one"),
        ("", "or with Enter; Esc cancels"),
        ("d, Del", "delete the selected region"),
        ("u, ctrl+z", "undo"),
        ("c", "mark clipped pixels (magenta)"),
        ("w", "write the regions file"),
        ("h", "whole photo (after a toolbar zoom)"),
        ("q", "quit"))
HELP = "\n".join(f"{k:<10} {v}" for k, v in KEYS)
#: Region colours: lit warm, shadow blue (Okabe-Ito, as in the report figures).
EDGE = {"lit": COLORS["lit"], "shadow": COLORS["textbook"]}
FACE = {"lit": COLORS["lit"], "shadow": COLORS["shadow"]}
CLIPPED_RGBA = (1.0, 0.0, 1.0, 0.85)  # magenta: no region colour
#: Backends that draw but cannot take a mouse or a key.
NON_INTERACTIVE = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template",
                   "module://matplotlib_inline.backend_inline"}
_WEB = ("webagg", "nbagg", "widget", "ipympl")
_BUTTONS = (("Lit", "l"), ("Shadow", "s"), ("Polygon", "p"), ("Delete", "d"), ("Undo", "u"),
            ("Clipped", "c"), ("Write", "w"))
_DRAG_PX = 3  # a press and release closer than this [screen px] is a click


def _pyplot():
    import matplotlib.pyplot as plt  # lazy: 0.3 s, and only the window needs it
    return plt


def display_problem():
    """None when an interactive matplotlib window can open; else why not (one phrase).

    A notebook or web backend (ipympl's ``%matplotlib widget``, nbagg, webagg) needs no
    display; a desktop window needs one (DISPLAY or WAYLAND_DISPLAY on Linux) and an
    interactive backend.
    """
    import matplotlib  # lazy, as above

    backend = matplotlib.get_backend().lower()
    if any(w in backend for w in _WEB):
        return None
    if (sys.platform.startswith("linux")
            and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))):
        return "no display (DISPLAY and WAYLAND_DISPLAY are not set)"
    if backend in NON_INTERACTIVE:
        return f"no display (matplotlib's backend {backend} is not interactive)"
    return None


#: Characters across the live panel (its text is wrapped to it; the font fits the box).
PANEL_WIDTH = 44


class PickerView:
    """The figure of a :class:`Picker`, its widgets and its event handlers.

    Parameters
    ----------
    picker : Picker
    figure : matplotlib Figure, optional
        Default: a new pyplot figure (a window on an interactive backend).
    out, err : file, optional
        Where a write is reported (default stdout) and where quitting with unsaved
        regions says so (default stderr).
    """

    def __init__(self, picker, figure=None, out=None, err=None):
        self.picker, self.out, self.err = picker, out, err
        if figure is None:
            name = os.path.basename(picker.session.path)
            figure = _pyplot().figure(num=f"sunangle pick: {name}", figsize=(13, 7.5))
        self.figure = fig = figure
        self.kind, self.polygon, self.show_clipped = "lit", False, False
        self.message, self.closed, self._drag, self._artists = "", False, None, []
        self._ghost = None
        manager = getattr(fig.canvas, "manager", None)
        if getattr(manager, "key_press_handler_id", None) is not None:
            # matplotlib's own keys (s saves, l log scale, p pans, q quits) would collide
            fig.canvas.mpl_disconnect(manager.key_press_handler_id)
        self._layout()
        self._draw_photo()
        # connected before the selectors: a press on a region moves it instead of drawing
        self._cids = [fig.canvas.mpl_connect(e, h) for e, h in (
            ("button_press_event", self._on_press), ("motion_notify_event", self._on_motion),
            ("button_release_event", self._on_release), ("key_press_event", self._on_key),
            ("close_event", self._on_close), ("resize_event", self._fit_texts))]
        self._make_selectors()
        self.refresh()

    # --------------------------------------------------------------- layout
    def _layout(self):
        fig = self.figure
        self.ax = fig.add_axes([0.01, 0.06, 0.63, 0.92])
        self.ax.set_xticks([])
        self.ax.set_yticks([])
        self.ax.format_coord = self._format_coord
        self.panel_ax = fig.add_axes([0.655, 0.49, 0.335, 0.49])
        self.help_ax = fig.add_axes([0.655, 0.085, 0.335, 0.39])
        for a in (self.panel_ax, self.help_ax):
            a.set_xticks([])
            a.set_yticks([])
            a.set_facecolor("#f4f4f4")
        self.panel = self.panel_ax.text(0.03, 0.97, "", va="top", ha="left", family="monospace",
                                        fontsize=10, transform=self.panel_ax.transAxes)
        self.help_text = self.help_ax.text(0.03, 0.96, "KEYS\n\n" + HELP, va="top", ha="left", family="monospace",
                          fontsize=9, transform=self.help_ax.transAxes, color="#333333")
        self.status = fig.text(0.012, 0.018, "", fontsize=10, ha="left", va="bottom")
        from matplotlib.widgets import Button  # lazy, as in _pyplot

        self.buttons = {}
        width = 0.335 / len(_BUTTONS)
        for i, (label, key) in enumerate(_BUTTONS):
            bax = fig.add_axes([0.655 + i * width, 0.02, width - 0.004, 0.05])
            b = Button(bax, label, color="#e8e8e8", hovercolor="#d0d0d0")
            b.label.set_fontsize(9)
            b.on_clicked(lambda _e, k=key: self.handle_key(k))
            self.buttons[key] = b

    def _format_coord(self, x, y):
        sx, sy = to_sensor(x, y, self.picker.state.frame_shape, self.picker.state.flip)
        return f"sensor x {sx:.0f}, y {sy:.0f} (the regions file's coordinates)"

    def _draw_photo(self):
        p = self.picker
        prev = p.session.preview()
        fs, flip = p.state.frame_shape, p.state.flip
        x0, x1, y0, y1 = prev.extent
        xa, ya = to_display(np.array([x0, x1], float), np.array([y0, y1], float), fs, flip)
        ext = (min(xa), max(xa), max(ya), min(ya))  # left, right, bottom, top (upright)
        rgb = encode_preview(prev.rgb, p.session.image.metadata.xyz_to_camera, prev.clipped)
        self.ax.imshow(orient_array(rgb, flip), extent=ext)
        overlay = np.zeros(prev.clipped.shape + (4,), np.float32)
        overlay[prev.clipped] = CLIPPED_RGBA
        self.clipped_image = self.ax.imshow(orient_array(overlay, flip), extent=ext,
                                            interpolation="nearest", visible=False)
        self.n_clipped_blocks = int(np.count_nonzero(prev.clipped))
        aspect = pixel_aspect(p.session.image)  # display y/x scale: 90-degree flips swap the axes
        self.ax.set_aspect(aspect if flip in (5, 6) else 1.0 / aspect)
        self._home()

    def _home(self):
        rows, cols = self.picker.state.display_shape
        self.ax.set_xlim(0, cols)
        self.ax.set_ylim(rows, 0)

    def _make_selectors(self):
        from matplotlib.widgets import PolygonSelector, RectangleSelector  # lazy, as in _pyplot

        self.rect_selector = RectangleSelector(
            self.ax, self._on_rect, useblit=True, button=[1], minspanx=_DRAG_PX,
            minspany=_DRAG_PX, spancoords="pixels", interactive=False,
            state_modifier_keys=dict(move="none", rotate="none", square="none", center="none"),
            props=dict(facecolor=FACE["lit"], edgecolor=EDGE["lit"], alpha=0.3, fill=True))
        self.polygon_selector = PolygonSelector(
            self.ax, self._on_polygon, useblit=True, grab_range=10,
            props=dict(color=EDGE["lit"], linewidth=2, alpha=0.9))
        self.polygon_selector.set_active(False)

    # ---------------------------------------------------------------- draw
    def refresh(self):
        """Redraw the regions, the panel, the buttons and the status line."""
        for a in self._artists:
            a.remove()
        self._artists = []
        st = self.picker.state
        for i, r in enumerate(st.regions):
            self._draw_region(i, r, st.outline(i), selected=(i == st.selected))
        self._update_panel()
        self._update_controls()
        self.figure.canvas.draw_idle()

    def _draw_region(self, i, region, verts, selected):
        from matplotlib import patheffects  # lazy, as in _pyplot
        from matplotlib.patches import Polygon as PolygonPatch

        edge, face = EDGE[region.kind], FACE[region.kind]
        lw = 3.0 if selected else 2.0
        halo = [patheffects.withStroke(linewidth=lw + 2, foreground="black", alpha=0.45)]
        patch = PolygonPatch(verts, closed=True, facecolor=face, edgecolor="none", alpha=0.2)
        line = PolygonPatch(verts, closed=True, fill=False, edgecolor=edge, linewidth=lw,
                            linestyle="--" if region.source == "auto" else "-",
                            path_effects=halo)
        self._artists += [self.ax.add_patch(patch), self.ax.add_patch(line)]
        if selected:
            self._artists.append(self.ax.add_patch(PolygonPatch(
                verts, closed=True, fill=False, edgecolor="white", linewidth=1.0,
                linestyle=(0, (4, 4)))))
        n = sum(1 for r in self.picker.state.regions[: i + 1] if r.kind == region.kind)
        tag = f"{region.kind} {n}" + (" (auto)" if region.source == "auto" else "")
        tag += " (selected)" if selected else ""
        corner = (min(v[0] for v in verts), min(v[1] for v in verts))
        self._artists.append(self.ax.annotate(
            tag, corner, xytext=(5, -5), textcoords="offset points", fontsize=9.5,
            color="black" if region.kind == "lit" else "white", ha="left", va="top",
            annotation_clip=True,
            bbox=dict(boxstyle="square,pad=0.25", facecolor=edge if region.kind == "lit" else face,
                      edgecolor="none", alpha=0.9)))

    def _update_panel(self):
        p = self.picker
        lines = ["LIVE RESULT", ""] + panel_text(p.outcome, p.state.counts())
        if p.auto_note:
            lines += [""] + textwrap.wrap(p.auto_note, PANEL_WIDTH)
        self.panel.set_text("\n".join(lines))
        self._fit_texts()
        self.panel.set_color("#222222" if p.outcome.result is not None else COLORS["clipped"])

    def _fit_texts(self, _event=None):
        """Every line inside its box at the window's size: a smaller font (10 pt and 9 pt at
        most) when the lines would run past the panel's edge or bottom."""
        w_in, h_in = self.figure.get_size_inches()
        for ax, text, most in ((self.panel_ax, self.panel, 10.0), (self.help_ax, self.help_text, 9.0)):
            lines = text.get_text().splitlines() or [""]
            box = ax.get_position()
            width_pt, height_pt = 0.94 * box.width * w_in * 72, 0.92 * box.height * h_in * 72
            # a monospace character is about 0.6 of the size wide; a line takes 1.3 sizes
            fit = min(width_pt / (0.6 * max(max(map(len, lines)), 1)), height_pt / (1.35 * len(lines)))
            text.set_fontsize(min(most, fit))

    def _update_controls(self):
        shape = "polygon" if self.polygon else "rectangle"
        for key, b in self.buttons.items():
            on = ((key == "l" and self.kind == "lit") or (key == "s" and self.kind == "shadow")
                  or (key == "p" and self.polygon) or (key == "c" and self.show_clipped))
            colour = {"l": FACE["lit"], "s": EDGE["shadow"]}.get(key, "#bbbbbb") if on else "#e8e8e8"
            b.color = colour
            b.ax.set_facecolor(colour)
        text = f"drawing: {self.kind} {shape}s"
        if self.show_clipped:
            text += f"   clipped pixels in magenta ({self.n_clipped_blocks} preview blocks)"
        if self.message:
            text += f"   |   {self.message}"
        self.status.set_text(text)
        self.rect_selector.set_props(facecolor=FACE[self.kind], edgecolor=EDGE[self.kind])
        self.polygon_selector.set_props(color=EDGE[self.kind])

    # -------------------------------------------------------------- mouse
    def _ours(self, event):
        return (event.inaxes is self.ax and event.button == 1 and event.xdata is not None
                and not self.figure.canvas.widgetlock.locked())

    def _on_press(self, event):
        if not self._ours(event):
            return
        if self.polygon and self.polygon_selector.verts:
            return  # placing a polygon's vertices
        hit = self.picker.state.hit(event.xdata, event.ydata)
        self._drag = (hit, event.xdata, event.ydata, event.x, event.y)
        busy = hit is not None
        self.rect_selector.set_active(not busy and not self.polygon)
        self.polygon_selector.set_active(not busy and self.polygon)

    def _on_motion(self, event):
        if self._drag is None or self._drag[0] is None or event.xdata is None:
            return
        i, x0, y0 = self._drag[:3]
        dx, dy = event.xdata - x0, event.ydata - y0
        verts = [(x + dx, y + dy) for x, y in self.picker.state.outline(i)]
        if self._ghost is None:  # an outline follows the mouse; measured on release
            from matplotlib.patches import Polygon as PolygonPatch  # lazy, as in _pyplot

            self._ghost = self.ax.add_patch(PolygonPatch(verts, closed=True, fill=False,
                                                         edgecolor="white", linewidth=1.5))
        self._ghost.set_xy(verts)
        self.figure.canvas.draw_idle()

    def _on_release(self, event):
        if self._drag is None:
            return
        hit, x0, y0, px, py = self._drag
        self._drag = None
        if self._ghost is not None:
            self._ghost.remove()
            self._ghost = None
        self.rect_selector.set_active(not self.polygon)
        self.polygon_selector.set_active(self.polygon)
        if event.x is None or abs(event.x - px) + abs(event.y - py) < _DRAG_PX:
            self.picker.state.select(hit)  # a click: select what is under it (or nothing)
        elif hit is not None and event.xdata is not None:
            self.picker.move(hit, event.xdata - x0, event.ydata - y0)
            self.message = ""
        else:
            return  # a rectangle was drawn: _on_rect has refreshed
        self.refresh()

    def _on_rect(self, eclick, erelease):
        if self.picker.add_display_rect(self.kind, eclick.xdata, eclick.ydata,
                                        erelease.xdata, erelease.ydata):
            self.message = ""
        self.refresh()

    def _on_polygon(self, verts):
        self.picker.add_display_polygon(self.kind, verts)
        self.polygon_selector.clear()
        self.message = ""
        self.refresh()

    # ---------------------------------------------------------------- keys
    def _on_key(self, event):
        self.handle_key(event.key)

    def handle_key(self, key):
        """Act on one key (or its button); see :data:`KEYS`."""
        key = (key or "").lower().replace("control", "ctrl")
        p = self.picker
        if key in ("l", "s"):
            self.kind = "lit" if key == "l" else "shadow"
        elif key == "p":
            self.polygon = not self.polygon
            self.polygon_selector.clear()
            self.rect_selector.set_active(not self.polygon)
            self.polygon_selector.set_active(self.polygon)
        elif key in ("enter", "return") and self.polygon:
            verts = list(self.polygon_selector.verts)
            self.polygon_selector.clear()
            p.add_display_polygon(self.kind, verts)
        elif key == "escape":
            p.state.select(None)
        elif key in ("d", "delete", "backspace"):
            self.message = "" if p.delete() else "select a region first (click on it)"
        elif key in ("u", "ctrl+z", "cmd+z"):
            self.message = "" if p.undo() else "nothing to undo"
        elif key == "c":
            self.show_clipped = not self.show_clipped
            self.clipped_image.set_visible(self.show_clipped)
        elif key in ("w", "ctrl+s"):
            self.write()
        elif key in ("h", "home"):
            self._home()
        elif key == "q":
            self.close()
            return
        else:
            return
        self.refresh()

    # ------------------------------------------------------- write and quit
    def write(self):
        """Write the regions file; the outcome goes to the status line (and `out`)."""
        p = self.picker
        try:
            path = p.write()
        except (EstimatorError, OSError) as exc:
            self.message = "not written: " + " ".join(str(exc).split())
            print(f"sunangle pick: {self.message}", file=self.err or sys.stderr, flush=True)
            return None
        c = p.state.counts()
        self.message = f"wrote {path}"
        line = f"wrote {path}: lit {c['lit']}, shadow {c['shadow']} regions"
        if p.result is not None:
            e = p.result.estimate
            line += f"; ratio {p.result.measurement.ratio:.4f}, solid angle {e.solid_angle_sr:.4g} sr"
        print(line, file=self.out or sys.stdout, flush=True)
        return path

    def close(self):
        """Close the window (no question asked; unsaved regions: one line on `err`)."""
        if not self.closed:
            self.closed = True
            self._say_unsaved()
            if getattr(self.figure.canvas, "manager", None) is not None:
                _pyplot().close(self.figure)

    def _on_close(self, _event):
        if not self.closed:
            self.closed = True
            self._say_unsaved()

    def _say_unsaved(self):
        p = self.picker
        if p.unsaved:
            print(f"sunangle pick: quit with regions not written to {p.output} (w writes them)",
                  file=self.err or sys.stderr, flush=True)


def pick(photo, *, output=None, force=False, regions=None, auto=True, show=True, **options):
    """Pick the lit and shadow regions of a photo in a window; returns the :class:`Picker`.

    In a Jupyter notebook run ``%matplotlib widget`` first (``pip install ipympl``): the
    figure appears under the cell and ``picker.regions`` follows every edit. In a
    script on a desktop the call returns when the window is closed. ``show=False``
    builds the figure without showing it (``picker.view.figure``).

    Parameters
    ----------
    photo : str or os.PathLike
    output, force, regions, auto, **options
        As for :class:`estimator.picker.state.Picker` (the measure options: method, mode,
        band, luminance_ratio, scene ...).
    show : bool
        Show the figure; needs an interactive matplotlib backend (else EstimatorError).
    """
    if show and (problem := display_problem()):
        raise EstimatorError(f"{problem}; in Jupyter run %matplotlib widget (pip install "
                             "ipympl), or give the regions as rectangles")
    picker = Picker(photo, output=output, force=force, regions=regions, auto=auto, **options)
    picker.view = PickerView(picker)
    if show:
        plt = _pyplot()
        if not plt.isinteractive():
            plt.show()  # a script: until the window closes
    return picker
