"""`sunangle pick` and estimator.pick: the model, the orientation, and the real matplotlib
widgets driven headlessly (Agg canvas, synthetic mouse and key events)."""

import io
import json
import math
import shutil
import subprocess
import sys

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from matplotlib.backend_bases import KeyEvent, MouseEvent  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from estimator.cli import pick as cli_pick
from estimator.cli.command import main  # noqa: E402
from estimator.errors import EstimatorError, OutputExistsError, RegionError  # noqa: E402
from estimator.measure.regions import Polygon, Rect, load_regions_file  # noqa: E402
from estimator.picker.live import largest_rectangle, panel_text  # noqa: E402
from estimator.picker.state import (  # noqa: E402
    EXIF_TO_FLIP,
    Picker,
    RegionState,
    orient_array,
    outline,
    polygon_from_display,
    rect_from_display,
    to_display,
    to_sensor,
    translate,
)
from estimator.picker.window import PickerView  # noqa: E402
from estimator.synth import scenes as synth  # noqa: E402

W, H = 400, 300


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    """A small textured grey scene as a DNG with its truth: lit right, shadow left."""
    folder = tmp_path_factory.mktemp("pick")
    spec = synth.SceneSpec(width=W, height=H, texture="noise", texture_contrast=0.1, seed=3)
    scene = synth.render_scene(spec, synth.CameraSpec())
    img, side = synth.write_scene(scene, folder / "scene.dng")
    return img, scene.truth(), scene.regions


@pytest.fixture
def photo(scene_files, tmp_path):
    img, truth, regions = scene_files
    dst = tmp_path / "scene.dng"
    shutil.copy(img, dst)
    return str(dst), truth, regions


def rotated(src, dst, exif_orientation):
    """A copy of a DNG with its Orientation tag set (LibRaw then flips its output)."""
    import tifffile
    shutil.copy(src, dst)
    with tifffile.TiffFile(dst, mode="r+b") as t:
        t.pages[0].tags["Orientation"].overwrite(exif_orientation)
    return str(dst)


# ------------------------------------------------------------ event drivers
def agg_view(picker, out=None, err=None):
    fig = Figure(figsize=(13, 7.5))
    canvas = FigureCanvasAgg(fig)
    # Agg draws at once where a window would wait for an idle moment: draw when asked only
    canvas.draw_idle = lambda *a, **k: None
    view = PickerView(picker, figure=fig, out=out or io.StringIO(), err=err or io.StringIO())
    canvas.draw()  # the image's aspect fixes the axes box: event positions need it
    return view


def mouse(view, name, x, y, button=1):
    canvas = view.figure.canvas
    px, py = view.ax.transData.transform((x, y))
    canvas.callbacks.process(name, MouseEvent(name, canvas, px, py, button))


def click(view, x, y):
    mouse(view, "motion_notify_event", x, y, button=None)  # the pointer gets there first
    mouse(view, "button_press_event", x, y)
    mouse(view, "button_release_event", x, y)


def drag(view, start, end):
    mouse(view, "button_press_event", *start)
    for t in (0.3, 0.7, 1.0):
        mouse(view, "motion_notify_event", start[0] + t * (end[0] - start[0]),
              start[1] + t * (end[1] - start[1]))
    mouse(view, "button_release_event", *end)


def key(view, k):
    canvas = view.figure.canvas
    canvas.callbacks.process("key_press_event", KeyEvent("key_press_event", canvas, k, 10, 10))
    canvas.callbacks.process("key_release_event", KeyEvent("key_release_event", canvas, k, 10, 10))


def measure_json(photo, regions_file):
    out = io.StringIO()
    assert main(["measure", photo, "--regions", str(regions_file), "--json"], out=out) == 0
    return json.loads(out.getvalue())


def holds_truth(d, truth):
    lo, hi = d["solid_angle_ci_sr"]
    rlo, rhi = d["ratio_ci"]
    return lo <= truth["solid_angle_sr"] <= hi and rlo <= truth["ratio"] <= rhi


def inset(rect, m=4):
    x0, y0, x1, y1 = rect
    return (x0 + m, y0 + m), (x1 - m, y1 - m)


# ------------------------------------------------------------- orientation
@pytest.mark.parametrize("flip", range(8))
def test_display_and_sensor_points_are_inverse_and_match_the_array_flip(flip):
    rng = np.random.default_rng(flip)
    frame = (6, 10)
    a = rng.random(frame)
    d = orient_array(a, flip)
    xs, ys = rng.integers(0, 10, 20), rng.integers(0, 6, 20)
    dx, dy = to_display(xs + 0.5, ys + 0.5, frame, flip)  # pixel centres
    assert np.array_equal(d[np.floor(dy).astype(int), np.floor(dx).astype(int)], a[ys, xs])
    bx, by = to_sensor(dx, dy, frame, flip)
    assert np.allclose(bx, xs + 0.5) and np.allclose(by, ys + 0.5)


@pytest.mark.parametrize("exif", range(1, 9))
def test_the_array_flip_is_the_decoders_own(scene_files, tmp_path, exif):
    """LibRaw's flipped output equals orient_array of its unflipped output, for EXIF 1..8."""
    import rawpy
    path = rotated(scene_files[0], tmp_path / f"o{exif}.dng", exif)
    params = dict(gamma=(1, 1), no_auto_bright=True, output_bps=16, half_size=True)
    with rawpy.imread(path) as raw:
        flip = raw.sizes.flip
        upright = raw.postprocess(**params)
    with rawpy.imread(path) as raw:
        sensor = raw.postprocess(user_flip=0, **params)
    assert flip == EXIF_TO_FLIP[exif]
    assert np.array_equal(orient_array(sensor, flip), upright)


@pytest.mark.parametrize("flip", range(8))
def test_rectangles_and_polygons_survive_the_round_trip(flip):
    frame = (300, 400)
    r = Rect(30, 40, 120, 95)
    (ax, ay), _, (bx, by), _ = outline(r, frame, flip)
    assert rect_from_display(ax, ay, bx, by, frame, flip) == r
    p = Polygon(((10.5, 20.0), (200.25, 30.0), (150.0, 250.75)))
    assert polygon_from_display(outline(p, frame, flip), frame, flip) == p
    assert rect_from_display(5, 5, 6, 6, frame, flip) is None  # a click, not a rectangle
    moved = translate(r, 1000, -1000, frame, flip)  # kept inside the frame
    assert 0 <= moved.x0 and moved.x1 <= 400 and 0 <= moved.y0 and moved.y1 <= 300
    assert (moved.x1 - moved.x0, moved.y1 - moved.y0) == (90, 55)


def test_state_add_move_delete_undo():
    st = RegionState((300, 400), flip=6)  # the display is 300 wide, 400 high
    assert st.display_shape == (400, 300)
    assert st.add_display_rect("lit", 10, 20, 60, 100)
    assert st.shapes("lit") == [Rect(20, 240, 100, 290)]
    assert st.hit(30, 50) == 0 and st.hit(200, 200) is None
    assert st.move(0, 5, 0)  # 5 px right on screen is 5 px towards the top of the sensor
    assert st.shapes("lit") == [Rect(20, 235, 100, 285)]
    assert st.delete(0) and st.regions == ()
    assert st.undo() and st.shapes("lit") == [Rect(20, 235, 100, 285)]
    assert st.undo() and st.undo() and not st.undo()
    assert st.regions == ()


def test_largest_rectangle_against_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(20):
        m = rng.random((9, 11)) < 0.75
        r0, c0, r1, c1 = largest_rectangle(m)
        assert m[r0:r1, c0:c1].all()
        best = max(((b - a) * (d - c) for a in range(9) for b in range(a + 1, 10)
                    for c in range(11) for d in range(c + 1, 12) if m[a:b, c:d].all()), default=0)
        assert (r1 - r0) * (c1 - c0) == best
    assert largest_rectangle(np.zeros((3, 3), bool)) == (0, 0, 0, 0)


# ------------------------------------------------------------ the window
def test_drawn_rectangles_give_the_regions_file_measure_reads(photo, tmp_path):
    path, truth, regions = photo
    out_file = tmp_path / "picked.json"
    picker = Picker(path, output=out_file, auto=False)
    out = io.StringIO()
    view = agg_view(picker, out=out)
    before = view.panel.get_text()
    key(view, "l")
    drag(view, *inset(regions["lit"][0]["rect"]))
    assert "draw a shadow region" in view.panel.get_text()
    key(view, "s")
    drag(view, *inset(regions["shadow"][0]["rect"]))
    after = view.panel.get_text()
    assert after != before and "solid angle" in after and "flags" in after
    key(view, "w")
    assert f"wrote {out_file}" in out.getvalue() and not picker.unsaved
    lit, shadow, _ = load_regions_file(out_file)
    assert lit == [Rect(*np.add(regions["lit"][0]["rect"], [4, 4, -4, -4]))]
    assert len(shadow) == 1
    d = measure_json(path, out_file)
    assert holds_truth(d, truth)
    # the live panel showed exactly what measure prints
    assert d["ratio"] == pytest.approx(picker.result.measurement.ratio, rel=1e-12)
    assert d["solid_angle_sr"] == pytest.approx(picker.result.estimate.solid_angle_sr, rel=1e-12)


def test_polygons_click_to_close_and_enter(photo, tmp_path):
    path, truth, regions = photo
    picker = Picker(path, output=tmp_path / "poly.json", auto=False)
    view = agg_view(picker)
    key(view, "p")
    key(view, "l")
    tri = [(220, 30), (380, 30), (380, 270)]
    for v in tri + tri[:1]:  # a click on the first vertex closes it
        click(view, *v)
    key(view, "s")
    quad = [(30, 30), (180, 40), (170, 260), (25, 270)]
    for v in quad:
        click(view, *v)
    key(view, "enter")
    lit, shadow = picker.regions["lit"], picker.regions["shadow"]
    assert len(lit) == 1 and len(shadow) == 1 and isinstance(lit[0], Polygon)
    assert np.allclose(lit[0].points, tri, atol=0.02)
    assert np.allclose(shadow[0].points, quad, atol=0.02)
    view.figure.canvas.draw()
    key(view, "w")
    d = measure_json(path, tmp_path / "poly.json")
    assert holds_truth(d, truth) and d["n_lit"] == picker.result.measurement.n_lit


def test_select_move_delete_undo_in_the_window(photo, tmp_path):
    path, _, _ = photo
    picker = Picker(path, output=tmp_path / "r.json", auto=False)
    view = agg_view(picker)
    drag(view, (220, 40), (300, 120))
    key(view, "s")
    drag(view, (30, 40), (120, 120))
    assert picker.state.counts() == {"lit": 1, "shadow": 1}
    drag(view, (250, 80), (270, 130))  # from inside the lit region: a move, not a new one
    assert picker.regions["lit"] == [Rect(240, 90, 320, 170)]
    click(view, 60, 60)
    assert picker.state.selected == 1
    key(view, "d")
    assert picker.state.counts() == {"lit": 1, "shadow": 0}
    assert "draw a shadow region" in view.panel.get_text()
    key(view, "u")
    assert picker.state.counts() == {"lit": 1, "shadow": 1}
    key(view, "ctrl+z")  # the move undone
    assert picker.regions["lit"] == [Rect(220, 40, 300, 120)]
    click(view, 200, 200)  # empty ground: nothing selected
    assert picker.state.selected is None
    key(view, "d")
    assert "select a region first" in view.status.get_text()
    view.figure.canvas.draw()  # what was drawn renders


def test_panel_shows_flags_and_the_clipped_overlay_toggles(tmp_path):
    spec = synth.SceneSpec(width=W, height=H)
    scene = synth.render_scene(spec, synth.CameraSpec(clip_fraction=0.3))
    path, _ = synth.write_scene(scene, tmp_path / "clip.dng")
    picker = Picker(path, auto=False)
    view = agg_view(picker)
    drag(view, (220, 20), (380, 280))
    key(view, "s")
    drag(view, (20, 20), (180, 280))
    assert "clipped" in picker.result.measurement.flag_names
    assert "clipped:" in view.panel.get_text()
    assert not view.clipped_image.get_visible() and view.n_clipped_blocks > 0
    key(view, "c")
    assert view.clipped_image.get_visible() and "magenta" in view.status.get_text()
    lines = panel_text(picker.outcome, picker.state.counts())
    assert any(line.startswith("flags") and "clipped" in line for line in lines)


@pytest.mark.parametrize("exif", [6, 8, 3])
def test_rotated_photo_is_shown_upright_and_saved_in_sensor_coordinates(scene_files, tmp_path,
                                                                        exif):
    src, truth, regions = scene_files
    path = rotated(src, tmp_path / "rot.dng", exif)
    shutil.copy(synth.sidecar_path(src), synth.sidecar_path(path))
    picker = Picker(path, output=tmp_path / "rot.json", auto=False)
    flip = EXIF_TO_FLIP[exif]
    assert picker.state.flip == flip
    view = agg_view(picker)
    rows, cols = picker.state.display_shape
    assert (rows, cols) == ((W, H) if flip & 4 else (H, W))
    assert view.ax.get_xlim() == (0, cols) and view.ax.get_ylim() == (rows, 0)
    for kind in ("lit", "shadow"):
        key(view, kind[0])
        r = Rect(*regions[kind][0]["rect"])
        (ax, ay), _, (bx, by), _ = outline(r, picker.state.frame_shape, flip)
        drag(view, (ax, ay), (bx, by))
    key(view, "w")
    lit, shadow, _ = load_regions_file(tmp_path / "rot.json")
    assert lit == [Rect(*regions["lit"][0]["rect"])]
    assert shadow == [Rect(*regions["shadow"][0]["rect"])]
    assert holds_truth(measure_json(path, tmp_path / "rot.json"), truth)


def test_writing_never_replaces_a_file_without_force(photo, tmp_path):
    path, _, _ = photo
    target = tmp_path / "taken.json"
    target.write_text("mine\n")
    picker = Picker(path, output=target)  # the auto suggestion
    err = io.StringIO()
    view = agg_view(picker, err=err)
    key(view, "w")
    assert target.read_text() == "mine\n" and "not written" in view.status.get_text()
    assert len(err.getvalue().splitlines()) == 1
    with pytest.raises(OutputExistsError):
        picker.write()
    assert picker.write(force=True) == str(target)
    picker.add("lit", Rect(300, 20, 380, 80))
    assert picker.unsaved and picker.write() == str(target)  # its own file: written again
    assert len(load_regions_file(target)[0]) == 2
    with pytest.raises(RegionError, match="nothing to write"):
        Picker(path, auto=False).write(tmp_path / "empty.json")


def test_quitting_with_unsaved_regions_says_so_in_one_line(photo):
    err = io.StringIO()
    view = agg_view(Picker(photo[0]), err=err)
    key(view, "q")
    assert view.closed and len(err.getvalue().splitlines()) == 1
    assert "not written" in err.getvalue()


# ------------------------------------------------------------ the command
@pytest.fixture
def no_window(monkeypatch):
    monkeypatch.setattr(cli_pick, "show_window", lambda view: pytest.fail("a window opened"))


def test_no_display_is_one_line_and_exit_2(photo, tmp_path, monkeypatch, capsys, no_window):
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "MPLBACKEND"):
        monkeypatch.delenv(name, raising=False)
    assert main(["pick", photo[0], "-o", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sunangle pick: error: no display") and len(err.splitlines()) == 1
    assert "--lit/--shadow" in err and "%matplotlib widget" in err
    assert not (tmp_path / "r.json").exists()
    with pytest.raises(EstimatorError, match="no display"):
        import estimator
        estimator.pick(photo[0])


@pytest.mark.parametrize("case", ["missing", "jpeg", "exists", "extension", "option"])
def test_bad_input_is_refused_before_any_window(photo, tmp_path, capsys, no_window, monkeypatch,
                                                case):
    monkeypatch.setattr(cli_pick, "display_problem", lambda: None)
    path = photo[0]
    target = tmp_path / "r.json"
    argv = {"missing": ["pick", str(tmp_path / "nope.dng")],
            "jpeg": ["pick", str(tmp_path / "x.jpg")],
            "exists": ["pick", path, "-o", str(target)],
            "extension": ["pick", path, "-o", str(tmp_path / "r.txt")],
            "option": ["pick", path, "--sun-azimuth", "10"]}[case]
    if case == "jpeg":
        scene = synth.render_scene(synth.SceneSpec(width=64, height=48), synth.CameraSpec())
        synth.write_scene(scene, tmp_path / "x.jpg")
    target.write_text("mine\n")
    assert main(argv + (["-o", str(tmp_path / "new.json")] if case in ("missing", "jpeg") else [])) == 2
    err = capsys.readouterr().err
    assert err.startswith("sunangle pick: error:") and len(err.splitlines()) == 1
    assert target.read_text() == "mine\n" and not (tmp_path / "new.json").exists()


def test_the_command_runs_the_window_and_writes(photo, tmp_path, monkeypatch, capsys):
    path, truth, _ = photo
    monkeypatch.setattr(cli_pick, "display_problem", lambda: None)

    def user(view):  # the auto suggestion is there; write it and quit
        assert view.picker.state.counts() == {"lit": 1, "shadow": 1}
        key(view, "w")
        key(view, "q")
    monkeypatch.setattr(cli_pick, "show_window", user)
    target = tmp_path / "auto.json"
    assert main(["pick", path, "-o", str(target), "--json"]) == 0
    std = capsys.readouterr()
    assert std.err == "" and f"wrote {target}" in std.out
    d = json.loads(std.out.splitlines()[-1])
    assert holds_truth(d, truth) and holds_truth(measure_json(path, target), truth)
    monkeypatch.setattr(cli_pick, "show_window", lambda view: key(view, "q"))
    assert main(["pick", path, "--regions", str(target), "-o", str(tmp_path / "b.json")]) == 0
    assert "not written" not in capsys.readouterr().err  # started from the file, unchanged


def test_the_python_api(photo, tmp_path):
    import estimator
    picker = estimator.pick(photo[0], show=False, output=tmp_path / "api.json")
    assert isinstance(picker, Picker) and picker.view.figure is not None
    doc = picker.to_regions_document()
    assert set(doc) == {"lit", "shadow"} and picker.regions["lit"][0].to_dict() == doc["lit"][0]
    assert holds_truth(picker.result.to_dict(), photo[1])
    assert "lit 1, shadow 1" in repr(picker)


def test_importing_the_package_does_not_load_matplotlib():
    code = "import sys, estimator; print('matplotlib' in sys.modules, callable(estimator.pick))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout.split()
    assert out == ["False", "True"]


@pytest.mark.parametrize("kind", ["half", "rgb", "exr"])
def test_demosaiced_modes_and_float_files_preview_and_measure(photo, tmp_path, kind):
    path, truth, regions = photo
    mode = None
    if kind == "exr":
        scene = synth.render_scene(synth.SceneSpec(width=W, height=H), synth.CameraSpec())
        path, _ = synth.write_scene(scene, tmp_path / "scene.exr")
    else:
        mode = kind
    picker = Picker(path, mode=mode, auto=False)
    prev = picker.session.preview()
    assert prev.rgb.shape[:2] == prev.clipped.shape and prev.extent[1] <= W
    assert prev.extent[1] >= W - 16 and prev.extent[3] >= H - 16
    picker.add("lit", Rect(*regions["lit"][0]["rect"]))
    picker.add("shadow", Rect(*regions["shadow"][0]["rect"]))
    assert holds_truth(picker.result.to_dict(), truth)
    if kind == "rgb":  # the decoder's colour preview is drawn
        agg_view(picker).figure.canvas.draw()


@pytest.mark.parametrize("backend, display, problem", [
    ("module://ipympl.backend_nbagg", None, None), ("widget", None, None),
    ("tkagg", ":0", None), ("tkagg", None, "DISPLAY"), ("agg", ":0", "backend agg"),
    ("module://matplotlib_inline.backend_inline", ":0", "not interactive")])
def test_which_sessions_have_a_display(monkeypatch, backend, display, problem):
    from estimator.picker import window as picker_view
    monkeypatch.setattr(matplotlib, "get_backend", lambda: backend)
    monkeypatch.setattr(picker_view.sys, "platform", "linux")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    if display:
        monkeypatch.setenv("DISPLAY", display)
    else:
        monkeypatch.delenv("DISPLAY", raising=False)
    got = picker_view.display_problem()
    assert (got is None) if problem is None else (problem in got and got.startswith("no display"))


def test_non_square_pixels_are_shown_with_their_aspect(tmp_path):
    from nonsquare import nonsquare_dng
    path, _ = nonsquare_dng(tmp_path, width=160, height=120)
    view = agg_view(Picker(str(path), output=tmp_path / "r.json", auto=False))
    assert view.ax.get_aspect() == 0.5


def _fake_outcome(flag_names):
    from types import SimpleNamespace as NS
    flags = [NS(name=n, message="a message long enough to wrap over two lines of the panel")
             for n in flag_names]
    m = NS(n_lit=1000, n_shadow=1000, method="mean", ratio=5.0, confidence=0.95,
           ratio_ci=(4.9, 5.1), flags=flags)
    est = {"solid_angle_sr": 4.2e-5, "solid_angle_ci_sr": (4e-5, 4.4e-5),
           "angular_diameter_deg": 0.42, "relative_to_sun": 0.62, "model": "textbook",
           "luminance_ratio": 3e5}
    return NS(result=NS(measurement=m, estimate=NS(to_dict=lambda: est), truth=None),
              error=None, seconds=0.05)


def test_panel_lines_fit_the_panel_width():
    names = ["illumination_gradient", "ratio_near_one", "implausible_solid_angle",
             "mixed_materials", "imprecise", "clipped"]
    lines = panel_text(_fake_outcome(names), {"lit": 1, "shadow": 1})
    assert max(len(x) for x in lines) <= 44, [x for x in lines if len(x) > 44]
    joined = " ".join(x.strip() for x in lines if x.startswith(("flags", "      ")))
    assert all(n in joined for n in names)  # every flag's name is still there


@pytest.mark.parametrize("size", [None, (8.0, 4.5)])  # the default figure; a small window
def test_panel_and_keys_text_stay_inside_their_boxes(photo, tmp_path, monkeypatch, size):
    from matplotlib.backend_bases import ResizeEvent

    from estimator.picker import window
    path, _, _ = photo
    view = agg_view(Picker(path, output=tmp_path / "r.json", auto=False))
    monkeypatch.setattr(window, "panel_text", lambda *a: ["x" * 44] * 34)
    view.picker.auto_note = "no auto suggestion: " + "a reason in many words " * 10 + "the end"
    view._update_panel()
    fig = view.figure
    if size:
        fig.set_size_inches(*size)
        fig.canvas.callbacks.process("resize_event", ResizeEvent("resize_event", fig.canvas))
    fig.canvas.draw()
    for ax, artist in ((view.panel_ax, view.panel), (view.help_ax, view.help_text)):
        box, text = ax.get_window_extent(), artist.get_window_extent()
        assert box.x0 <= text.x0 and text.x1 <= box.x1 and box.y0 <= text.y0 and text.y1 <= box.y1
    assert view.panel.get_text().endswith("the end")  # not cut at 120 characters
