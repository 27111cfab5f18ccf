"""The command line: outputs, JSON keys, exit codes, one-line errors, no overwrites."""

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from estimator.cli.command import main
from estimator.sample import sample_path


def run(*argv):
    out = io.StringIO()
    code = main(list(argv), out=out)
    return code, out.getvalue()


def run_process(*argv, cwd=None):
    """Run as a user would, in a child process: exit code, stdout, stderr."""
    p = subprocess.run([sys.executable, "-m", "estimator", *argv], capture_output=True,
                       text=True, cwd=cwd, timeout=120)
    return p.returncode, p.stdout, p.stderr


# --------------------------------------------------------------------- solve
def test_solve_textbook():
    code, out = run("solve", "--ratio", "5")
    assert code == 0
    assert "4.189e-05 sr" in out and "0.4184 deg" in out
    assert "0.617 x the real sun" in out and "textbook" in out


def test_solve_json_keys_and_values():
    code, out = run("solve", "--ratio", "5", "--ratio-ci", "4.5", "5.5", "--json")
    d = json.loads(out)
    assert code == 0
    assert d["solid_angle_sr"] == pytest.approx(4 * math.pi / 300000)
    assert d["angular_diameter_deg"] == pytest.approx(0.4184, abs=1e-4)
    assert d["ratio"] == 5 and d["luminance_ratio"] == 300000 and d["model"] == "textbook"
    assert d["solid_angle_ci_sr"] == pytest.approx([math.pi * 3.5 / 3e5, math.pi * 4.5 / 3e5])


def test_solve_with_elevation_and_view_factors():
    _, out = run("solve", "--ratio", "9", "--sun-elevation", "60", "--json")
    d = json.loads(out)
    assert d["model"] == "incidence" and d["sun_incidence_deg"] == pytest.approx(30)
    assert d["solid_angle_sr"] == pytest.approx(math.pi * 8 / (3e5 * math.cos(math.radians(30))))
    _, out = run("solve", "--ratio", "5", "--sky-view-shadow", "0.8", "--json")
    assert json.loads(out)["model"] == "sky_view"


def test_solve_k_interval():
    _, out = run("solve", "--ratio", "5", "--luminance-ratio-ci", "2e5", "4e5", "--json")
    d = json.loads(out)
    assert d["solid_angle_ci_sr"] == pytest.approx([math.pi * 4 / 4e5, math.pi * 4 / 2e5])


@pytest.mark.parametrize("argv,needle", [
    (["solve", "--ratio", "0.8"], "no sun signal"),
    (["solve", "--ratio", "1"], "not darker"),
    (["solve", "--ratio", "5", "--sun-zenith", "95"], "< 90 deg"),
    (["solve", "--ratio", "5", "--sun-zenith", "90"], "< 90 deg"),
    (["solve", "--ratio", "5", "-K", "-3"], "luminance ratio"),
    (["solve", "--ratio", "nan"], "must be finite"),
    (["solve", "--ratio", "abc"], "not a number"),
    (["solve"], "required"),
    (["solve", "--ratio", "5", "--ratio-ci", "6", "7"], "outside --ratio-ci"),
    (["solve", "--ratio", "5", "--sun-zenith", "10", "--sun-elevation", "80"], "not allowed"),
    (["measure", "/no/such/photo.dng", "--auto"], "file not found"),
    (["frobnicate"], "invalid choice"),
])
def test_bad_input_exit_2_one_line(argv, needle):
    code, out, err = run_process(*argv)
    assert code == 2
    assert needle in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert out == ""


# ------------------------------------------------------------------- measure
def test_measure_json_keys():
    code, out = run("measure", sample_path("textbook.dng"), "--regions",
                    sample_path("textbook.json"), "--json")
    d = json.loads(out)
    assert code == 0
    for key in ("ratio", "ratio_ci", "solid_angle_sr", "solid_angle_ci_sr",
                "angular_diameter_deg", "method", "model", "flags", "n_lit", "n_shadow"):
        assert key in d
    assert d["ratio"] == pytest.approx(5.0, rel=0.01) and d["flags"] == []
    assert d["ratio_ci"][0] < d["ratio"] < d["ratio_ci"][1]


def test_measure_rectangles_and_text():
    doc = json.loads(Path(sample_path("textbook.json")).read_text())
    lit = ",".join(map(str, doc["regions"]["lit"][0]["rect"]))
    shadow = ",".join(map(str, doc["regions"]["shadow"][0]["rect"]))
    code, out = run("measure", sample_path("textbook.dng"), "--lit", lit, "--shadow", shadow,
                    "--method", "median")
    assert code == 0
    assert "ratio (median):" in out and "solid angle:" in out and "flags:             none" in out
    assert "per channel:" in out and "model:             textbook" in out


def test_measure_auto():
    code, out = run("measure", sample_path("realsun.dng"), "--auto", "--sun-zenith", "22.5",
                    "-K", "400000", "--json")
    d = json.loads(out)
    assert code == 0 and d["region_source"] == "auto" and d["model"] == "incidence"
    assert d["solid_angle_sr"] == pytest.approx(6.8e-5, rel=0.02)


def test_measure_prints_flags():
    code, out = run("measure", sample_path("hard.dng"), "--regions", sample_path("hard.json"))
    assert code == 0 and "- clipped:" in out


@pytest.mark.parametrize("extra,needle", [
    (["--lit", "0,0,900,10", "--shadow", "0,20,10,30"], "outside the image frame"),
    (["--lit", "0,0,100,100", "--shadow", "50,50,150,150"], "overlap"),
    (["--lit", "0,0,100,100"], "both a --lit and a --shadow"),
    ([], "no regions"),
    (["--auto", "--lit", "0,0,10,10", "--shadow", "20,20,30,30"], "one way only"),
    (["--lit", "30,30,10,10", "--shadow", "0,0,5,5"], "empty"),
])
def test_measure_bad_regions(extra, needle):
    code, out, err = run_process("measure", sample_path("textbook.dng"), *extra)
    assert code == 2 and needle in err and "Traceback" not in err


def test_measure_refuses_jpeg_then_flags_it():
    code, _, err = run_process("measure", sample_path("textbook_display.jpg"), "--regions",
                               sample_path("textbook_display.json"))
    assert code == 2 and "display encoded" in err
    code, out = run("measure", sample_path("textbook_display.jpg"), "--regions",
                    sample_path("textbook_display.json"), "--assume-srgb", "--json")
    assert code == 0 and "nonlinear" in json.loads(out)["flags"]


def test_measure_auto_refuses_uniform(tmp_path):
    code, _ = run("synth", "-o", str(tmp_path / "u.dng"), "--ratio", "1.0000001",
                  "--noise", "none")
    code, _, err = run_process("measure", str(tmp_path / "u.dng"), "--auto")
    assert code == 2 and "lit/shadow structure" in err


# --------------------------------------------------------------------- synth
def test_synth_writes_and_refuses_overwrite(tmp_path):
    target = tmp_path / "s.dng"
    code, out = run("synth", "-o", str(target), "--ratio", "7", "--size", "200x160",
                    "--cfa", "BGGR", "--texture", "noise", "--seed", "3")
    assert code == 0 and "ratio 7" in out
    side = json.loads((tmp_path / "s.json").read_text())
    assert side["truth"]["ratio"] == pytest.approx(7.0)
    assert side["camera"]["cfa"] == "BGGR" and side["scene"]["width"] == 200
    before = target.read_bytes()
    code, _, err = run_process("synth", "-o", str(target), "--ratio", "3")
    assert code == 2 and "--force" in err and target.read_bytes() == before
    code, _ = run("synth", "-o", str(target), "--ratio", "3", "--force")
    assert code == 0 and target.read_bytes() != before


def test_synth_then_measure_round_trip(tmp_path):
    target = tmp_path / "r.dng"
    run("synth", "-o", str(target), "--solid-angle", "6.8e-5", "-K", "300000",
        "--sun-zenith", "30", "--noise", "low")
    code, out = run("measure", str(target), "--regions", str(tmp_path / "r.json"),
                    "--sun-zenith", "30", "--json")
    d = json.loads(out)  # a daylight scene: the 3x3 luminance is 1-3% high, inside the interval
    assert d["solid_angle_sr"] == pytest.approx(6.8e-5, rel=0.03)
    assert d["solid_angle_ci_sr"][0] < 6.8e-5 < d["solid_angle_ci_sr"][1]


def test_synth_bad_output(tmp_path):
    code, _, err = run_process("synth", "-o", str(tmp_path / "x.bmp"))
    assert code == 2 and "must end in one of" in err
    code, _, err = run_process("synth", "-o", str(tmp_path / "no" / "dir" / "x.dng"))
    assert code == 2 and "does not exist" in err


# ---------------------------------------------------------------------- demo
def test_demo_from_another_directory(tmp_path):
    code, out, err = run_process("demo", cwd=tmp_path)
    assert code == 0, err
    assert "textbook" in out and "truth:" in out and "ratio (mean):" in out
    assert list(tmp_path.iterdir()) == []  # wrote nothing


def test_demo_json():
    code, out = run("demo", "--json")
    d = json.loads(out)
    assert d["truth"]["ratio"] == 5 and d["ratio"] == pytest.approx(5, rel=0.01)


def test_bench_refuses_to_overwrite_from_the_cli(tmp_path):
    (tmp_path / "summary.md").write_text("my notes")
    code, out, err = run_process("bench", "--quick", "-o", str(tmp_path))
    assert code == 2 and "--force" in err and "Traceback" not in err
    assert (tmp_path / "summary.md").read_text() == "my notes"


def test_help_lists_every_command():
    code, out, _ = run_process("--help")
    assert code == 0
    for cmd in ("solve", "measure", "synth", "demo", "pitfall", "bench"):
        assert cmd in out


# ------------------------------------------------------ options, strictly
@pytest.mark.parametrize("argv,needle", [
    (["solve", "--ratio", "5", "--sun-zenith", "-10"], "got -10 deg"),
    (["solve", "--ratio", "5", "--sun-elevation", "0"], "> 0 deg"),
    (["solve", "--ratio", "5", "-K", "1e300"], "luminance ratio K must be >= 100 and <= 1e8"),
    (["solve", "--ratio", "5", "--luminance-ratio-ci", "400000", "500000"],
     "-K 300000 (the default) is outside --luminance-ratio-ci 400000 500000"),
    (["solve", "--ratio", "5", "-K", "6e5", "--luminance-ratio-ci", "4e5", "5e5"],
     "outside its own interval"),
    (["solve", "--ratio", "5", "--ratio-ci", "6", "4"], "LO <= HI"),
    (["solve", "--ratio", "5", "--sky-view-shadow", "1.5"], "sky view factor must be"),
    (["solve", "--ratio", "-2"], "the ratio must be > 0"),
    (["measure", "x.dng", "--auto", "--assume-linear", "--assume-srgb"], "not allowed with"),
    (["measure", "x.dng", "--auto", "--sun-azimuth", "120"], "tilted surface"),
    (["measure", "x.dng", "--auto", "--surface-azimuth", "120"], "needs --surface-tilt"),
    (["measure", "x.dng", "--auto", "--surface-tilt", "10", "--sun-azimuth", "120"],
     "--sun-zenith or --sun-elevation too"),
    (["measure", "x.dng", "--auto", "--sun-zenith", "20", "--utc-offset", "+02:00"],
     "drop it"),
    (["measure", "x.dng", "--auto", "--utc-offset", "+99:00"], "UTC offset"),
    (["measure", "x.dng", "--auto", "--force"], "only with --report"),
    (["measure", "x.dng", "--auto", "--assume-linear"], "a camera RAW is linear"),
    (["measure", "x.dng", "--auto", "--report", "r.jpg"], "must end in one of .png"),
    (["measure", "x.dng", "--auto", "--surface-tilt", "95"], "<= 90 deg, got 95 deg"),
    (["synth", "-o", "s.dng", "--seed=-1"], "the seed must be in [0,"),
    (["synth", "-o", "s.dng", "--seed", "1.5"], "whole number"),
    (["synth", "-o", "s.dng", "--texture-scale", "0"], "> 0 px, got 0 px"),
    (["synth", "-o", "s.dng", "--texture", "noise", "--texture-scale", "1e30"], "half the smaller"),
    (["synth", "-o", "s.dng", "--texture-contrast", "-1"], "texture contrast must be >= 0"),
    (["synth", "-o", "s.dng", "--texture-contrast", "0.3"], "add --texture noise or tiles"),
    (["synth", "-o", "s.dng", "--size", "100000x100000"], "MP budget"),
    (["synth", "-o", "s.dng", "--size", "640x480", "--max-megapixels", "0.1"], "MP budget"),
    (["synth", "-o", "s.dng", "--size", "33x64"], "even"),
    (["synth", "-o", "s.dng", "--sun-zenith", "89.9"], "horizon"),
    (["synth", "-o", "s.dng", "--occluder-height", "1000", "--sun-zenith", "80"], "penumbra"),
    (["synth", "-o", "s.dng", "--ratio", "1"], "> 1"),
    (["synth", "-o", "s.dng", "--clip-fraction", "0.1", "--lit-level", "0.3"], "give one"),
    (["synth", "-o", "s.dng", "--cfa", "XXXX"], "invalid choice"),
    (["synth", "-o", "s.txt"], "must end in one of"),
])
def test_numbers_and_options_checked_before_any_work(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    try:
        code, out = run(*argv)
    except SystemExit as exc:  # argparse's own refusals
        code, out = exc.code, ""
    err = capsys.readouterr().err
    assert code == 2 and needle in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err and out == ""
    assert list(tmp_path.iterdir()) == []  # nothing written, and x.dng was never opened


def test_choices_are_case_insensitive(tmp_path):
    code, out = run("synth", "-o", str(tmp_path / "c.dng"), "--cfa", "bggr", "--size", "64x64",
                    "--noise", "LOW", "--texture", "Noise")
    assert code == 0
    assert json.loads((tmp_path / "c.json").read_text())["camera"]["cfa"] == "BGGR"


def test_json_is_strict_and_flags_unique(monkeypatch):
    from dataclasses import replace

    import estimator.cli.command as cli
    from estimator.io.atomic import strict_json
    real = cli.solve

    def solve_with_infinities(*a, **kw):
        est = real(*a, **kw)
        return replace(est, ratio_ci=(float("-inf"), float("nan")))

    monkeypatch.setattr(cli, "solve", solve_with_infinities)
    code, out = run("solve", "--ratio", "5", "--json")
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"non-strict JSON: {c}"))
    assert code == 0 and d["ratio_ci"] == [None, None]
    assert d["null_reasons"] == {"ratio_ci[0]": "-infinite", "ratio_ci[1]": "not a number"}
    d = json.loads(strict_json({"flags": ["clipped", "noisy", "clipped"],
                                "flag_messages": ["a", "b", "a again"]}))
    assert d == {"flags": ["clipped", "noisy"], "flag_messages": ["a", "b"]}


def test_every_option_has_help():
    import argparse

    from estimator.cli.command import build_parser

    missing = []
    parser = build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)][0]
    for name, sp in subs.choices.items():
        for action in sp._actions:
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []


def test_closed_stdout_is_an_error_and_writes_nothing(tmp_path):
    import os
    target = tmp_path / "s.dng"
    p = subprocess.run([sys.executable, "-m", "estimator", "synth", "-o", str(target),
                        "--size", "64x64"], stderr=subprocess.PIPE, text=True, timeout=120,
                       preexec_fn=lambda: os.close(1))
    assert p.returncode == 2 and "standard output is closed" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_broken_pipe_is_not_an_error():
    p = subprocess.Popen([sys.executable, "-m", "estimator", "demo"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.read(1)
    p.stdout.close()  # like `| head -c1`
    code, err = p.wait(timeout=120), p.stderr.read().decode()
    assert code == 0 and err == ""


def test_ctrl_c_and_internal_errors_are_one_line(monkeypatch, capsys):
    import estimator.cli.command as cli

    def interrupted(args, out):
        raise KeyboardInterrupt

    def buggy(args, out):
        return [][1]

    monkeypatch.setitem(cli.HANDLERS, "solve", interrupted)
    assert cli.main(["solve", "--ratio", "5"]) == 130
    monkeypatch.setitem(cli.HANDLERS, "solve", buggy)
    monkeypatch.delenv("SUNANGLE_DEBUG", raising=False)
    assert cli.main(["solve", "--ratio", "5"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "interrupted" in err[0]
    assert "internal error: IndexError" in err[1] and "SUNANGLE_DEBUG=1" in err[1]


def test_warnings_do_not_reach_stderr(monkeypatch, capsys):
    import warnings

    import numpy as np

    import estimator.cli.command as cli

    def noisy(args, out):
        np.log(np.zeros(3))
        warnings.warn("a library talks", UserWarning)
        print("fine", file=out)
        return 0

    monkeypatch.setitem(cli.HANDLERS, "solve", noisy)
    code, out = run("solve", "--ratio", "5")
    assert code == 0 and out == "fine\n" and capsys.readouterr().err == ""


def test_report_extension_refused_before_decoding(tmp_path, monkeypatch):
    import estimator.cli.command as cli
    monkeypatch.setattr(cli, "measure_photo", lambda *a, **k: pytest.fail("decoded"))
    code, _ = run("measure", sample_path("textbook.dng"), "--auto", "--report",
                  str(tmp_path / "x.jpg"))
    assert code == 2
    (tmp_path / "r.png").write_text("mine")
    code, _ = run("measure", sample_path("textbook.dng"), "--auto", "--report",
                  str(tmp_path / "r.png"))
    assert code == 2 and (tmp_path / "r.png").read_text() == "mine"


def test_bench_output_folder_checked_at_once(tmp_path, monkeypatch):
    import estimator.bench.sweeps as bench
    monkeypatch.setattr(bench, "run_bench", lambda *a, **k: pytest.fail("bench ran"))
    (tmp_path / "file").write_text("")
    assert run("bench", "--quick", "-o", str(tmp_path / "file" / "out"))[0] == 2
    assert run("bench", "--quick", "-o", str(tmp_path / "no" / "such" / "out"))[0] == 2
    monkeypatch.setattr("os.access", lambda p, mode: False)  # a folder we may not write
    assert run("bench", "--quick", "-o", str(tmp_path / "out"))[0] == 2


# ------------------------------------------- property: numbers never crash
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_number_text = (st.floats(allow_nan=True, allow_infinity=True).map(repr)
                | st.integers(-10**30, 10**30).map(str)
                | st.sampled_from(["nan", "-inf", "1e400", "1e-400", "0x10", "1_000", "", " ",
                                   "5\n6", "٥", "-0", "+90", "89.999999999", "90.0000001"])
                | st.text(max_size=12))


@settings(max_examples=150, deadline=None)
@given(option=st.sampled_from(["--sun-zenith", "--sun-elevation", "--sky-view-lit", "-K",
                               "--luminance-ratio", "--ratio"]), text=_number_text)
def test_any_number_is_used_or_refused_in_one_line(option, text):
    import contextlib

    err = io.StringIO()
    argv = ["solve", "--json", f"{option}={text}"] + ([] if option == "--ratio" else
                                                       ["--ratio", "5"])
    out = io.StringIO()
    with contextlib.redirect_stderr(err):
        try:
            code = main(argv, out=out)
        except SystemExit as exc:
            code = exc.code
    lines = err.getvalue().strip().splitlines()
    assert code in (0, 2) and len(lines) == (code == 2)
    if code == 0:
        d = json.loads(out.getvalue(), parse_constant=lambda c: pytest.fail(c))
        assert math.isfinite(d["solid_angle_sr"]) and d["solid_angle_sr"] > 0
        v = float(text)
        assert math.isfinite(v)
        if option == "--sun-zenith":
            assert 0 <= v < 90
        if option in ("-K", "--luminance-ratio"):
            assert 100 <= v <= 1e8
