"""Hostile input at the command line (issue 26): the base install without the spectral extra,
FIFOs, a bad SUNANGLE_MAX_MEGAPIXELS, unknown names for synth, bounds named in the user's
inputs, a report that cannot be written. Each case: exit 2, one line, nothing written."""

import json
import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import pytest
from refusals import assert_refused as refused
from refusals import listing

from estimator import constants
from estimator.cli.command import main
from estimator.synth import scenes as synth


def _child(code, *, cwd, env=None, timeout=60):
    """Python `code` in a child process: (exit code, stdout, stderr)."""
    p = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=cwd, capture_output=True,
                       text=True, timeout=timeout, env={**os.environ, **(env or {})})
    return p.returncode, p.stdout, p.stderr


def without(modules, argv, cwd):
    """`sunangle ARGV` in a child where importing `modules` fails (the base install)."""
    return _child(f"""
        import sys
        for m in {list(modules)!r}:
            sys.modules[m] = None  # import m raises ImportError, as when not installed
        from estimator.cli.command import main
        sys.exit(main({list(map(str, argv))!r}))
        """, cwd=cwd)


def sunangle(*argv, cwd, env=None, timeout=60):
    p = subprocess.run([sys.executable, "-m", "estimator", *map(str, argv)], cwd=cwd,
                       capture_output=True, text=True, timeout=timeout,
                       env={**os.environ, **(env or {})})
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A small grey DNG and its sidecar in a folder."""
    folder = tmp_path_factory.mktemp("good")
    scene = synth.render_scene(synth.SceneSpec(width=96, height=64), synth.CameraSpec())
    synth.write_scene(scene, str(folder / "ok.dng"))
    return folder


def run(argv, capsys):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------- 5: the base install (no colour-science/pvlib)
INSTALL = 'pip install "sunangle[spectral]"'


def test_synth_default_falls_back_to_grey_with_a_note(tmp_path):
    code, out, err = without(["colour"], ["synth", "-o", "a.dng", "--size", "64x64"], tmp_path)
    assert code == 0, err
    assert out.startswith("wrote a.dng and a.json")
    assert len(err.strip().splitlines()) == 1 and "note:" in err and INSTALL in err, err
    assert "--spectrum grey" in err
    side = json.loads((tmp_path / "a.json").read_text())
    assert side["scene"]["spectrum"] == "grey"  # the sidecar says what was rendered
    assert "channel_ratio_R" not in side["truth"]


@pytest.mark.parametrize("extra", [["--spectrum", "daylight"], ["--surface", "red"],
                                   ["--preset", "realsun"]])
def test_synth_daylight_asked_for_is_refused_with_the_install_line(tmp_path, extra):
    argv = ["synth", "-o", "a.dng", "--size", "64x64", *extra]
    refused(*without(["colour"], argv, tmp_path), INSTALL)
    assert listing(tmp_path) == []


@pytest.mark.parametrize("absent, named", [({"pvlib"}, "pvlib"), ({"colour"}, "colour-science"),
                                           ({"colour", "pvlib"}, "colour-science"), (set(), None)])
def test_spectral_missing_names_the_distribution(monkeypatch, absent, named):
    from estimator.synth import sources

    def fake_import(name):
        if name in absent:
            raise ModuleNotFoundError(f"No module named {name!r}")
        return object()
    monkeypatch.setattr(sources, "importlib", SimpleNamespace(import_module=fake_import))
    assert synth.spectral_missing() == named


def test_bench_without_the_spectral_extra_is_refused_before_any_work(tmp_path):
    refused(*without(["colour"], ["bench", "--quick", "-o", "out"], tmp_path), INSTALL)
    assert listing(tmp_path) == []


def test_synth_default_is_daylight_when_installed(tmp_path, capsys):
    code, _, err = run(["synth", "-o", tmp_path / "a.dng", "--size", "64x64"], capsys)
    assert code == 0 and err == ""
    assert json.loads((tmp_path / "a.json").read_text())["scene"]["spectrum"] == "daylight"


# ---------------------------------------------------------- 7: a FIFO as the regions file
@pytest.mark.parametrize("how", ["measure", "batch"])
def test_fifo_as_regions_file_is_refused_not_waited_on(tmp_path, good, how):
    os.mkfifo(tmp_path / "fifo")
    if how == "measure":
        argv = ["measure", good / "ok.dng", "--regions", "fifo"]
    else:
        argv = ["batch", good / "ok.dng", "-o", "r.csv", "--regions-from", "fifo"]
    refused(*sunangle(*argv, cwd=tmp_path, timeout=30), "not a regular file")
    assert listing(tmp_path) == ["fifo"]


# ------------------------------------------------------------ 8: SUNANGLE_MAX_MEGAPIXELS
@pytest.mark.parametrize("text", ["abc", "", "nan", "inf", "-inf", "-5", "0", "0.4", "1e400"])
def test_bad_max_megapixels_is_a_problem_not_a_limit(text):
    pixels, problem = constants.parse_max_megapixels(text)
    assert pixels == 500_000_000  # nothing is decoded with it: the problem is refused
    assert "SUNANGLE_MAX_MEGAPIXELS" in problem and repr(text) in problem


@pytest.mark.parametrize("text, pixels", [(None, 500_000_000), ("1", 1_000_000),
                                          ("2.5", 2_500_000), (" 800 ", 800_000_000)])
def test_good_max_megapixels(text, pixels):
    assert constants.parse_max_megapixels(text) == (pixels, None)


def test_bad_max_megapixels_at_the_command_line(tmp_path, good):
    env = {"SUNANGLE_MAX_MEGAPIXELS": "abc"}
    code, out, err = sunangle("--version", cwd=tmp_path, env=env)
    assert code == 0 and out.startswith("sunangle ") and err == ""
    refused(*sunangle("measure", good / "ok.dng", "--regions", good / "ok.json", cwd=tmp_path,
                      env=env), "SUNANGLE_MAX_MEGAPIXELS")
    code, out, err = sunangle("solve", "--ratio", "5", cwd=tmp_path, env=env)  # reads no image
    assert code == 0, err


def test_a_budget_below_a_megapixel_refuses_the_decoding_commands(good, monkeypatch, capsys):
    from estimator.cli import command
    monkeypatch.setattr(command, "MAX_PIXELS_PROBLEM", constants.parse_max_megapixels("0.4")[1])
    refused(*run(["measure", good / "ok.dng", "--regions", good / "ok.json"], capsys), "got '0.4'")
    assert run(["solve", "--ratio", "5"], capsys)[0] == 0


def test_decode_refuses_a_bad_budget(good, monkeypatch):
    from estimator.errors import DecodeError
    from estimator.io import decode
    monkeypatch.setattr(decode, "MAX_PIXELS_PROBLEM", "SUNANGLE_MAX_MEGAPIXELS must be ...")
    with pytest.raises(DecodeError, match="SUNANGLE_MAX_MEGAPIXELS"):
        decode.load_linear(str(good / "ok.dng"))


# ------------------------------------------------ 14: synth's names checked before rendering
@pytest.fixture
def no_rendering(monkeypatch):
    """Rendering fails the test: every refusal here must come before it."""
    def fail(*a, **k):
        raise AssertionError("rendered before the input was checked")
    monkeypatch.setattr(synth, "_spectral_mosaic", fail)
    monkeypatch.setattr(synth, "_albedo", fail)


@pytest.mark.parametrize("extra, needle", [
    (["--capture-time", "notatime"], "--capture-time"),
    (["--capture-time", "2026-13-40T12:00:00"], "--capture-time"),
    (["--exif-utc-offset", "+30:00"], "--exif-utc-offset"),
    (["--exif-utc-offset", "+02"], "--exif-utc-offset"),
    (["--camera-model", "Nikon D9"], "unknown camera model 'Nikon D9'"),
    (["--surface", "plaid"], "unknown surface 'plaid'"),
    (["--spectrum", "grey", "--lens", "Nobody|Cam 1|Lens 9|18|5.6"], "no lensfun profile"),
    (["--spectrum", "grey", "--lens", "Canon|Canon EOS 600D|Canon EF-S 18-55mm f/3.5-5.6 IS|300|5.6"],
     "300 mm"),
])
def test_synth_unknown_names_are_refused_before_rendering(tmp_path, capsys, no_rendering, extra,
                                                          needle):
    refused(*run(["synth", "-o", tmp_path / "a.dng", "--size", "64x64", *extra], capsys), needle)
    assert listing(tmp_path) == []


def test_synth_exif_time_and_offset_accepted(tmp_path, capsys):
    code, out, err = run(["synth", "-o", tmp_path / "a.dng", "--size", "64x64", "--spectrum",
                          "grey", "--capture-time", "2026:06:21 12:00:00", "--exif-utc-offset",
                          "-0700"], capsys)
    assert code == 0, err


# ------------------------------------------- 13: --ground-points bounded as --ground-scale
@pytest.mark.parametrize("extra, needle", [
    (["--ground-points", "0,0,1,0,1000"], "--ground-points give 1000 m/px"),
    (["--ground-points", "0,0,1e-300,0,1"], "more than the 10 m/px"),
    (["--ground-points", "0,0,10,0,1e-300"], "px above the ground"),
    (["--ground-scale", "1e-300"], "px above the ground"),
])
def test_ground_points_are_bounded_like_the_ground_scale(good, capsys, extra, needle):
    argv = ["measure", good / "ok.dng", "--regions", good / "ok.json", "--occluder-height", "1",
            *extra]
    refused(*run(argv, capsys), needle)


def test_occluder_below_a_pixel_is_refused(good, capsys):
    argv = ["measure", good / "ok.dng", "--regions", good / "ok.json", "--occluder-height",
            "1e-300", "--ground-scale", "10"]
    refused(*run(argv, capsys), "--occluder-height 1e-300 m")


# --------------------------------- 21: a sun larger than the sky, named in the user's inputs
@pytest.mark.parametrize("argv, needle", [
    (["solve", "--ratio", "1e7"], "ratio 1e+07 and K 300000 mean a sun of 104.7 sr"),
    (["solve", "--ratio", "5", "--sun-zenith", "89.999999"], "89.999999 deg from the zenith"),
    (["solve", "--ratio", "5", "--ratio-ci", "4", "1e7"], "interval to 1e+07"),
    (["solve", "--ratio", "300", "-K", "1000", "--luminance-ratio-ci", "100", "1e6"],
     "interval from 100"),
])
def test_a_sun_larger_than_the_sky_names_the_inputs(capsys, argv, needle):
    code, out, err = run(argv, capsys)
    refused(code, out, err, needle)
    assert "12.5664" not in err and "more than the whole sky" in err


@pytest.mark.parametrize("extra", [["--ratio", "1e7"], ["--ratio", "5", "--sun-zenith", "89.9999"]])
def test_synth_sun_larger_than_the_sky_names_the_inputs(tmp_path, capsys, extra):
    code, out, err = run(["synth", "-o", tmp_path / "a.dng", "--spectrum", "grey", *extra], capsys)
    refused(code, out, err, "more than the whole sky")
    assert "12.5664" not in err and f"--ratio {float(extra[1]):g}" in err
    assert listing(tmp_path) == []


def test_measure_at_a_grazing_sun_names_the_angle(good, capsys):
    argv = ["measure", good / "ok.dng", "--regions", good / "ok.json", "--sun-zenith", "89.999999"]
    refused(*run(argv, capsys), "check the sun's angle")


# --------------------------------------------------- 17: the report on a full disk
def test_demo_report_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    """A file-size limit stands in for the full disk: the PDF writer's own errors ("Error -2
    while flushing", exit 1) came from writing while it compressed; nothing on stdout either."""
    code, out, err = _child("""
        import resource, signal, sys
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))
        from estimator.cli.command import main
        sys.exit(main(["demo", "--report", "x.pdf"]))
        """, cwd=tmp_path)
    refused(code, out, err, "no space left")
    assert listing(tmp_path) == []



# ------------------------------------------- 22: a demosaiced flat frame for a RAW photo
def test_exr_flat_for_a_raw_photo_does_not_say_omit_mode(tmp_path, good, capsys):
    scene = synth.render_scene(synth.SceneSpec(width=96, height=64), synth.CameraSpec())
    synth.write_scene(scene, str(tmp_path / "flat.exr"))
    code, out, err = run(["measure", good / "ok.dng", "--regions", good / "ok.json",
                          "--vignetting", "flat", "--flat", tmp_path / "flat.exr"], capsys)
    refused(code, out, err, "the flat frame must be a camera RAW or DNG")
    assert "--mode" not in err


# ------------------------------------------------------ 23: messages that say what is so
def test_band_without_a_colour_matrix_is_not_called_luminance(good):
    import dataclasses
    import io

    from estimator.cli import command
    from estimator.colour.bands import Band
    from estimator.pipeline import measure_photo
    res = measure_photo(str(good / "ok.dng"), regions_file=str(good / "ok.json"))
    fallback = Band("luminance", None, "no colour matrix: inverse-variance channel combination",
                    None, True)
    res = dataclasses.replace(res, measurement=dataclasses.replace(res.measurement, band=fallback))
    out = io.StringIO()
    command._print_measurement(res, out)
    line = [x for x in out.getvalue().splitlines() if x.startswith("band:")][0]
    assert line.split(None, 1)[1].startswith("channels, not luminance (no colour matrix")


@pytest.mark.parametrize("source, text", [
    ("the file's chromaticities", "Y from the file's chromaticities"),
    ("LibRaw's colour table for this camera", "Y from LibRaw's colour table for this camera"),
    ("DNG ColorMatrix1", "Y from the DNG ColorMatrix1"),
    (None, "Y from the colour matrix"),
])
def test_band_source_reads_as_english(source, text):
    import numpy as np

    from estimator.colour.bands import rgb_weights
    from estimator.io.image import Metadata
    md = Metadata(xyz_to_camera=np.eye(3), color_matrix_source=source)
    assert rgb_weights("luminance", md)[1] == text


def test_bare_command_says_so_on_stderr(tmp_path):
    code, out, err = sunangle(cwd=tmp_path)
    assert code == 2 and "usage: sunangle" in out
    assert len(err.strip().splitlines()) == 1 and "no command given" in err, err


@pytest.mark.parametrize("argv, needle", [
    (["--lit", "-10,0,5,5", "--shadow", "40,0,60,60"], 'lit region {"rect": [-10, 0, 5, 5]}'),
    (["--lit", "0,0,30,30", "--shadow", "-1,0,60,60"], "shadow region"),
])
def test_negative_rectangle_is_read_as_a_value(good, capsys, argv, needle):
    code, out, err = run(["measure", good / "ok.dng", *argv], capsys)
    refused(code, out, err, needle)
    assert "expected one argument" not in err


def test_libraw_message_is_text_not_bytes():
    import rawpy

    from estimator.io.decode import _rawpy_error
    msg = str(_rawpy_error("x.nef", rawpy.LibRawIOError(b"Input/output error")))
    assert msg.endswith("(LibRawIOError: Input/output error)") and "b'" not in msg


@pytest.mark.parametrize("mode", ["rgb", "half"])
def test_non_square_pixels_refused_from_the_header_in_demosaiced_modes(tmp_path, capsys,
                                                                      monkeypatch, mode):
    import rawpy
    from nonsquare import nonsquare_dng

    class NoDemosaic:  # a LibRaw handle whose demosaic fails the test
        def __init__(self, raw):
            self.raw = raw

        def __getattr__(self, name):
            return getattr(self.raw, name)

        def postprocess(self, *a, **k):
            raise AssertionError("demosaiced before the header was checked")
    imread = rawpy.imread
    monkeypatch.setattr(rawpy, "imread", lambda p: NoDemosaic(imread(p)))
    path, side = nonsquare_dng(tmp_path)
    refused(*run(["measure", path, "--regions", side, "--mode", mode], capsys),
            "the pixels are not square (aspect 2)")


@pytest.mark.parametrize("small, failing, passing", [
    (10, ["smaller class 1.1% of the image, need 2%"], ["standard deviations", "between"]),
    (500, None, None),  # every criterion passes: no refusal
])
def test_auto_refusal_names_only_the_failed_criteria(small, failing, passing):
    import numpy as np

    from estimator.errors import SegmentationError
    from estimator.measure import finder as regions
    rng = np.random.default_rng(0)
    vals = np.concatenate([rng.normal(0.0, 0.3, 1000), rng.normal(5.0, 0.3, small)])
    if failing is None:
        regions._otsu_split(vals, 3.0, 0.1, 0.02)
        return
    with pytest.raises(SegmentationError) as exc:
        regions._otsu_split(vals, 3.0, 0.1, 0.02)
    assert all(f in str(exc.value) for f in failing), exc.value
    assert not any(p in str(exc.value) for p in passing), exc.value


# ------------------------------------- 23: --occluder-height in metres for synth as for measure
@pytest.mark.parametrize("extra", [[], ["--occluder-height", "0.9"],
                                   ["--occluder-height", "3", "--ground-scale", "0.01"]])
def test_synth_occluder_height_is_in_metres_with_a_ground_scale(tmp_path, capsys, extra):
    """0.9 m at the default 0.003 m/px and 3 m at 0.01 m/px are both the default 300 px edge."""
    code, _, err = run(["synth", "-o", tmp_path / "a.dng", "--spectrum", "grey", "--size",
                        "200x160", "--sun-zenith", "40", *extra], capsys)
    assert code == 0, err
    side = json.loads((tmp_path / "a.json").read_text())
    assert side["scene"]["occluder_height_px"] == pytest.approx(300.0, rel=1e-12)


def test_synth_ground_scale_alone_is_refused_for_the_edge(tmp_path, capsys):
    refused(*run(["synth", "-o", tmp_path / "a.dng", "--spectrum", "grey", "--ground-scale",
                  "0.01"], capsys), "give --occluder-height too")


@pytest.mark.parametrize("opts", [["--capture-time", "2024-06-21T12:00:00"],
                                  ["--exif-utc-offset", "+02:00"],
                                  ["--gps", "48.1,11.5"]], ids=["time", "offset", "gps"])
def test_synth_exif_options_without_exiv2_name_the_extra_before_rendering(tmp_path, opts):
    """The base install has no python-exiv2: one line naming sunangle[lenses], exit 2, no file
    (it was exit 1, "internal error ... a bug")."""
    code, out, err = without(["exiv2"], ["synth", "-o", "a.dng", "--spectrum", "grey",
                                         "--size", "64x48", *opts], tmp_path)
    refused(code, out, err, 'pip install "sunangle[lenses]"')
    assert listing(tmp_path) == []


def test_an_optional_extras_import_error_is_a_missing_extra_not_a_bug(monkeypatch, capsys):
    """Any ImportError carrying the tool's own install hint exits 2 with it; others stay bugs."""
    from estimator.cli import command

    def needs(hint):
        def handler(args, out):
            raise ImportError(hint)
        return handler
    monkeypatch.setitem(command.HANDLERS, "solve", needs('needs x: pip install "sunangle[dask]"'))
    assert main(["solve", "--ratio", "5"]) == 2
    assert capsys.readouterr().err.strip() == 'sunangle solve: error: needs x: pip install "sunangle[dask]"'
    monkeypatch.setitem(command.HANDLERS, "solve", needs("No module named 'foo'"))
    monkeypatch.delenv("SUNANGLE_DEBUG", raising=False)
    assert main(["solve", "--ratio", "5"]) == 1
    assert "internal error: ImportError" in capsys.readouterr().err
