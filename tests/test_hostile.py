"""Hostile input: files built here to break the tool, run as a user runs it.

For every case: exit 2, exactly one line on stderr, no traceback, nothing on
stdout, nothing written. Plus parallel writers (exactly one wins, the survivor
is consistent), Ctrl-C and SIGTERM at several points of synth and bench
(nothing or everything), and a full disk.
"""

import io
import json
import os
import resource
import signal
import struct
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
from refusals import assert_refused, listing

from estimator.cli.command import main
from estimator.sample import sample_path
from estimator.synth import scenes as synth

MEMORY_LIMIT = 3 << 30  # bytes of address space for runs that could blow up


def _grey():
    """``--spectrum grey`` (fast scenes) where synth has that option."""
    import argparse

    from estimator.cli.command import build_parser
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    options = sub.choices["synth"]._option_string_actions
    return ["--spectrum", "grey"] if "--spectrum" in options else []


GREY = _grey()


def sunangle(*argv, cwd=None, memory=None, fsize=None, timeout=120):
    """`python -m estimator ARGV` in a child process: (exit code, stdout, stderr)."""
    def limits():
        if memory:
            resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        if fsize:  # a file-size limit stands in for a full disk
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))
    p = subprocess.run([sys.executable, "-m", "estimator", *map(str, argv)], cwd=cwd,
                       capture_output=True, text=True, timeout=timeout, preexec_fn=limits)
    return p.returncode, p.stdout, p.stderr


# ------------------------------------------------------------------- files
@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A small valid DNG (bytes), its regions and a folder holding both."""
    folder = tmp_path_factory.mktemp("good")
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96), synth.CameraSpec())
    data = synth.dng_bytes(scene.counts, scene.camera)
    (folder / "ok.dng").write_bytes(data)
    (folder / "ok.json").write_text(json.dumps(scene.regions))
    return data, scene.regions, folder


def _ifd_entry(data, tag):
    """Offset of the IFD0 entry of `tag` in a little-endian TIFF/DNG."""
    (n,) = struct.unpack_from("<H", data, 8)
    for i in range(n):
        off = 10 + 12 * i
        if struct.unpack_from("<H", data, off)[0] == tag:
            return off
    raise KeyError(tag)


def _patched(data, tag, value_bytes):
    b = bytearray(data)
    off = _ifd_entry(b, tag)
    b[off + 8:off + 8 + len(value_bytes)] = value_bytes
    return bytes(b)


DNG_CASES = {
    "zero bytes": lambda d: b"",
    "random bytes": lambda d: np.random.default_rng(1).bytes(len(d)),
    "truncated in the pixels": lambda d: d[: len(d) // 2],
    "truncated in the header": lambda d: d[:200],
    "TIFF magic only": lambda d: d[:8],
    "60000x60000 declared": lambda d: _patched(_patched(d, 256, struct.pack("<I", 60000)), 257,
                                               struct.pack("<I", 60000)),
    "white level below black": lambda d: _patched(d, 50717, struct.pack("<H", 100)),
    "IFD offset past the end": lambda d: d[:4] + struct.pack("<I", 10**9) + d[8:],
}


@pytest.mark.parametrize("case", DNG_CASES)
def test_broken_dng(tmp_path, good, case):
    data, regions, _ = good
    (tmp_path / "x.dng").write_bytes(DNG_CASES[case](data))
    (tmp_path / "x.json").write_text(json.dumps(regions))
    before = listing(tmp_path)
    assert_refused(*sunangle("measure", "x.dng", "--regions", "x.json", cwd=tmp_path))
    assert listing(tmp_path) == before


def test_dng_with_impossible_cfa_pattern(tmp_path, good):
    data, regions, _ = good
    (tmp_path / "x.dng").write_bytes(_patched(data, 33422, b"\x07\x07\x07\x07"))
    (tmp_path / "x.json").write_text(json.dumps(regions))
    assert_refused(*sunangle("measure", "x.dng", "--regions", "x.json", cwd=tmp_path))


def _exr(path, shadow_fix=None, lit_fix=None, size=(96, 128)):
    """Float RGB: shadow (left half) 0.1, lit (right half) 0.5, then the given damage."""
    rgb = np.full(size + (3,), 0.5, np.float32)
    rgb[:, : size[1] // 2] = 0.1
    rng = np.random.default_rng(7)
    if shadow_fix:
        shadow_fix(rgb[:, : size[1] // 2], rng)
    if lit_fix:
        lit_fix(rgb[:, size[1] // 2:], rng)
    synth.write_oiio(str(path), rgb, "float")
    regions = {"lit": [{"rect": [70, 8, 120, 88]}], "shadow": [{"rect": [8, 8, 58, 88]}]}
    path.with_suffix(".json").write_text(json.dumps(regions))


def _scatter(value, fraction):
    def fix(block, rng):
        sel = rng.random(block.shape[:2]) < fraction
        block[sel] = value
    return fix


def test_exr_lit_region_infinite(tmp_path):
    _exr(tmp_path / "x.exr", lit_fix=lambda b, r: b.fill(np.inf))
    assert_refused(*sunangle("measure", "x.exr", "--regions", "x.json", cwd=tmp_path))


def test_exr_all_nan_is_not_called_overexposed(tmp_path):
    _exr(tmp_path / "x.exr", shadow_fix=lambda b, r: b.fill(np.nan),
         lit_fix=lambda b, r: b.fill(np.nan))
    code, out, err = sunangle("measure", "x.exr", "--regions", "x.json", cwd=tmp_path)
    assert_refused(code, out, err)
    assert "overexposed" not in err and any(w in err for w in ("NaN", "finite", "invalid"))


def test_exr_some_nan_pixels_flagged_as_invalid(tmp_path):
    _exr(tmp_path / "x.exr", shadow_fix=_scatter(np.nan, 0.04))
    code, out, err = sunangle("measure", "x.exr", "--regions", "x.json", "--json",
                              cwd=tmp_path)
    assert code == 0, err
    d = json.loads(out)
    assert d["ratio"] == pytest.approx(5.0, rel=0.01)
    assert "clipped" not in d["flags"] and d["flags"]
    assert any(w in " ".join(d["flag_messages"]) for w in ("NaN", "finite", "invalid"))


def test_exr_negative_pixels_do_not_give_a_silent_wrong_ratio(tmp_path):
    _exr(tmp_path / "x.exr", shadow_fix=_scatter(-1.0, 0.016))
    code, out, err = sunangle("measure", "x.exr", "--regions", "x.json", "--json",
                              cwd=tmp_path)
    if code == 2:  # refusing the photo is also right
        return assert_refused(code, out, err)
    d = json.loads(out)
    assert d["flags"] and d["ratio"] == pytest.approx(5.0, rel=0.02)


def test_noise_free_exr_gives_strict_json(tmp_path):
    _exr(tmp_path / "x.exr")
    code, out, err = sunangle("measure", "x.exr", "--regions", "x.json", "--json",
                              cwd=tmp_path)
    assert code == 0 and err == ""
    d = json.loads(out, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))
    assert d["shadow_snr"] is None and "shadow_snr" in d["null_reasons"]
    assert len(d["flags"]) == len(set(d["flags"]))


def _tiff_header(path, width, height, strip, pad_to=0):
    """A one-strip zlib float TIFF that declares `width` x `height` pixels."""
    entries = [(256, 4, width), (257, 4, height), (258, 3, 32), (259, 3, 8), (262, 3, 1),
               (273, 4, 0), (277, 3, 1), (278, 4, height), (279, 4, len(strip)), (339, 3, 3)]
    start = 8 + 2 + 12 * len(entries) + 4
    out = bytearray(b"II*\0" + struct.pack("<IH", 8, len(entries)))
    for tag, typ, val in entries:
        val = start if tag == 273 else val
        out += struct.pack("<HHIHH" if typ == 3 else "<HHII", tag, typ, 1, val,
                           *([0] if typ == 3 else []))
    out += struct.pack("<I", 0) + strip
    path.write_bytes(bytes(out))
    if pad_to:
        with open(path, "r+b") as f:
            f.truncate(pad_to)  # sparse: a 4 MB file on the disk's terms, not in blocks


def test_tiff_header_claiming_gigabytes_from_a_tiny_file(tmp_path):
    _tiff_header(tmp_path / "x.tif", 30720, 30720, zlib.compress(b"\0" * 4096))
    assert_refused(*sunangle("measure", "x.tif", "--lit", "0,0,10,10", "--shadow",
                             "20,20,30,30", cwd=tmp_path, memory=MEMORY_LIMIT))


def test_tiff_bomb_is_refused_without_a_traceback(tmp_path):
    """3.6 GB of float pixels declared by a 4 MB file: one line, whatever the cause."""
    _tiff_header(tmp_path / "x.tif", 30720, 30720, zlib.compress(b"\0" * (1 << 20)),
                 pad_to=4_000_000)
    assert_refused(*sunangle("measure", "x.tif", "--lit", "0,0,10,10", "--shadow",
                             "20,20,30,30", cwd=tmp_path, memory=MEMORY_LIMIT))


def test_tiff_bomb_refused_from_its_header(tmp_path):
    _tiff_header(tmp_path / "x.tif", 30720, 30720, zlib.compress(b"\0" * (1 << 20)),
                 pad_to=4_000_000)
    code, out, err = sunangle("measure", "x.tif", "--lit", "0,0,10,10", "--shadow",
                              "20,20,30,30", cwd=tmp_path, memory=MEMORY_LIMIT)
    assert_refused(code, out, err)
    assert "MP" in err or "megapixel" in err


def test_mask_bomb_refused_from_its_header(tmp_path, good):
    _tiff_header(tmp_path / "m.tif", 30720, 30720, zlib.compress(b"\0" * (1 << 20)),
                 pad_to=4_000_000)
    (tmp_path / "r.json").write_text(json.dumps({"lit": [{"mask": "m.tif"}],
                                                 "shadow": [{"rect": [1, 1, 20, 20]}]}))
    code, out, err = sunangle("measure", good[2] / "ok.dng", "--regions", "r.json",
                              cwd=tmp_path, memory=MEMORY_LIMIT)
    assert_refused(code, out, err)
    assert "MP" in err or "megapixel" in err


def test_eight_bit_input_as_linear_has_an_interval(tmp_path):
    assert main(["synth", "-o", str(tmp_path / "q.png"), "--noise", "none", "--size", "128x96",
                 *GREY], out=io.StringIO()) == 0
    out = io.StringIO()
    assert main(["measure", str(tmp_path / "q.png"), "--regions", str(tmp_path / "q.json"),
                 "--assume-linear", "--json"], out=out) == 0
    lo, hi = json.loads(out.getvalue())["ratio_ci"]
    assert hi > lo


def test_one_pixel_rectangles(tmp_path, good):
    assert_refused(*sunangle("measure", good[2] / "ok.dng", "--lit", "100,10,101,11",
                             "--shadow", "10,10,11,11", cwd=tmp_path))


def test_mask_that_is_a_folder_or_missing(tmp_path, good):
    (tmp_path / "sub").mkdir()
    for mask in ("sub", "none.png", "../../../../../../etc/passwd"):
        (tmp_path / "r.json").write_text(json.dumps({"lit": [{"mask": mask}],
                                                     "shadow": [{"rect": [1, 1, 20, 20]}]}))
        assert_refused(*sunangle("measure", good[2] / "ok.dng", "--regions", "r.json",
                                 cwd=tmp_path))


# -------------------------------------------------------------- bad JSON
BAD_JSON = {
    "NaN": b'{"lit": [{"rect": [NaN, 24, 776, 576]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
    "Infinity": b'{"lit": [{"rect": [Infinity, 24, 76, 56]}], "shadow": []}',
    "1e400": b'{"lit": [{"rect": [1e400, 24, 76, 56]}], "shadow": []}',
    "[[406], ...]": b'{"lit": [[406], [24]], "shadow": [[1]]}',
    "non-UTF-8": b'{"lit": [{"rect": [1, 2, 3, 4]}], "shadow": "\xff\xfe\xfa"}',
    "100000-deep": b"[" * 100_000 + b"]" * 100_000,
    "geometry is a string": b'{"lit": [{"rect": [70, 8, 120, 88]}], "shadow": [{"rect": '
                            b'[8, 8, 58, 88]}], "geometry": "shadow"}',
    "wall at the wrong level": b'{"lit": [{"rect": [70, 8, 120, 88]}], "shadow": [{"rect": '
                               b'[8, 8, 58, 88]}], "geometry": {"wall": {"height": 3, '
                               b'"distance": 1}}}',
    "wall beside lit": b'{"lit": [{"rect": [70, 8, 120, 88]}], "shadow": [{"rect": '
                       b'[8, 8, 58, 88]}], "wall": {"height": 3, "distance": 1}}',
    "rect of strings": b'{"lit": [{"rect": ["70", 8, 120, 88]}], "shadow": [{"rect": '
                       b'[8, 8, 58, 88]}]}',
    "rect of booleans": b'{"lit": [{"rect": [true, 8, 120, 88]}], "shadow": [{"rect": '
                        b'[8, 8, 58, 88]}]}',
    "406.7": b'{"lit": [{"rect": [70.5, 8, 120, 88]}], "shadow": [{"rect": [8, 8, 58, 88]}]}',
    "one row past the frame": b'{"lit": [{"rect": [70, 8, 120, 97]}], "shadow": [{"rect": '
                              b'[8, 8, 58, 88]}]}',
    "truncated": b'{"lit": [{"rect": [70, 8, 120, 88]}], "shadow": [{"rect": [8, 8,',
    "empty": b"",
    "duplicate key": b'{"lit": [], "lit": [], "shadow": []}',
}


@pytest.mark.parametrize("case", BAD_JSON)
def test_bad_regions_json(tmp_path, good, case, capsys):
    """In-process (cheap): main() prints one line on stderr, returns 2, writes nothing."""
    (tmp_path / "r.json").write_bytes(BAD_JSON[case])
    before = listing(tmp_path)
    out = io.StringIO()
    code = main(["measure", str(good[2] / "ok.dng"), "--regions", str(tmp_path / "r.json")],
                out=out)
    assert_refused(code, out.getvalue(), capsys.readouterr().err)
    assert listing(tmp_path) == before


def test_bad_regions_json_through_the_command(tmp_path, good):
    (tmp_path / "r.json").write_bytes(BAD_JSON["100000-deep"])
    assert_refused(*sunangle("measure", good[2] / "ok.dng", "--regions", "r.json",
                             cwd=tmp_path), needle="nested too deeply")


def test_polygon_of_200k_vertices_is_measured(tmp_path, good):
    t = np.linspace(0, 2 * np.pi, 200_000, endpoint=False)
    poly = np.c_[95 + 20 * np.cos(t), 48 + 35 * np.sin(t)].round(3).tolist()
    (tmp_path / "r.json").write_text(json.dumps({"lit": [{"polygon": poly}],
                                                 "shadow": [{"rect": [8, 8, 58, 88]}]}))
    out = io.StringIO()
    assert main(["measure", str(good[2] / "ok.dng"), "--regions", str(tmp_path / "r.json"),
                 "--json"], out=out) == 0
    assert json.loads(out.getvalue())["n_lit"] == pytest.approx(np.pi * 20 * 35, rel=0.01)


# ------------------------------------------------------------ parallel runs
def _parallel(argvs, cwd):
    procs = [subprocess.Popen([sys.executable, "-m", "estimator", *map(str, a)], cwd=cwd,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for a in argvs]
    return [(p.wait(timeout=180), p.stdout.read(), p.stderr.read()) for p in procs]


def _exactly_one_wins(results):
    codes = sorted(c for c, _, _ in results)
    assert codes == [0] + [2] * (len(results) - 1), results
    for code, out, err in results:
        if code:
            assert_refused(code, out, _last(err), needle="already exists")
    return next(i for i, (c, _, _) in enumerate(results) if c == 0)


def test_parallel_synth_to_one_path(tmp_path):
    ratios = [3, 4, 6, 8]
    results = _parallel([["synth", "-o", "race.dng", "--ratio", r, "--size", "320x240",
                          "--noise", "low", *GREY] for r in ratios], tmp_path)
    winner = ratios[_exactly_one_wins(results)]
    assert listing(tmp_path) == ["race.dng", "race.json"]
    side = json.loads((tmp_path / "race.json").read_text())
    assert side["truth"]["ratio"] == pytest.approx(winner)
    out = io.StringIO()  # the image measures what its sidecar says: one run's pair
    main(["measure", str(tmp_path / "race.dng"), "--regions", str(tmp_path / "race.json"),
          "--json"], out=out)
    assert json.loads(out.getvalue())["ratio"] == pytest.approx(winner, rel=0.02)


def test_parallel_reports_to_one_path(tmp_path):
    argv = ["measure", sample_path("textbook.dng"), "--regions", sample_path("textbook.json"),
            "--report", "r.png"]
    _exactly_one_wins(_parallel([argv] * 3, tmp_path))
    assert listing(tmp_path) == ["r.png"]
    assert (tmp_path / "r.png").read_bytes().startswith(b"\x89PNG")


def test_parallel_bench_to_one_folder(tmp_path):
    _exactly_one_wins(_parallel([["bench", "--tiny", "-o", "out"]] * 2, tmp_path))
    from estimator.bench.sweeps import BENCH_FILES

    assert listing(tmp_path / "out") == sorted(BENCH_FILES)
    assert len(BENCH_FILES) == 11  # tables, charts and summary: all of them or none


# ------------------------------------------------------ interrupts, full disk
def _interrupt_at(argv, cwd, delay, sig=signal.SIGINT, env=None):
    p = subprocess.Popen([sys.executable, "-m", "estimator", *argv], cwd=cwd, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay)
    p.send_signal(sig)
    out, err = p.communicate(timeout=120)
    return p.returncode, out, err


def _no_traceback_one_line(code, err, sig):
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err
    assert code in (0, 128 + sig, -sig), (code, err)  # done, or stopped; never a crash


@pytest.mark.parametrize("delay", [0.3, 0.7, 1.1])
def test_ctrl_c_during_synth_leaves_nothing_or_everything(tmp_path, delay):
    """A 12 MP scene takes about 1.4 s: the signal lands in rendering or writing, or after."""
    code, out, err = _interrupt_at(["synth", "-o", "big.dng", "--size", "4000x3000", *GREY],
                                   tmp_path, delay)
    _no_traceback_one_line(code, err, signal.SIGINT)
    files = listing(tmp_path)
    assert files in ([], ["big.dng", "big.json"]), files
    if files:
        assert json.loads((tmp_path / "big.json").read_text())["image"] == "big.dng"


@pytest.mark.parametrize("delay,sig", [(0.8, signal.SIGINT), (1.8, signal.SIGTERM),
                                       (2.3, signal.SIGINT)])
def test_interrupted_bench_leaves_nothing_or_everything(tmp_path, delay, sig):
    """The tiny bench takes about 2.5 s and writes its files in the last few tenths."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    code, out, err = _interrupt_at(["bench", "--tiny", "-o", "out"], tmp_path, delay, sig, env)
    _no_traceback_one_line(code, _last(err), sig)
    files = listing(tmp_path / "out") if (tmp_path / "out").exists() else []
    assert len(files) in (0, 7), files
    assert [p for p in os.listdir(tmp_path) if p not in ("out", "tmp")] == []
    assert listing(tmp) == []  # the bench's working folder is gone too


def _last(err):
    """The bench prints progress lines on stderr; what follows them is the verdict."""
    return "\n".join(ln for ln in err.splitlines() if not ln.startswith(
        ("speed", "accuracy", "stability")))


def test_full_disk_during_synth_leaves_nothing(tmp_path):
    code, out, err = sunangle("synth", "-o", "s.dng", "--size", "320x240", *GREY,
                              cwd=tmp_path, fsize=50_000)
    assert_refused(code, out, err, needle="no space left")
    assert listing(tmp_path) == []


def test_full_disk_while_bench_writes_its_files(tmp_path, monkeypatch, capsys):
    """The second chart cannot be written: none of the files appears."""
    import errno

    from estimator.bench import sweeps as bench

    real, calls = bench.save_figure, []

    def full_on_second(fig, path, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device", path)
        return real(fig, path, **kw)

    monkeypatch.setattr(bench, "save_figure", full_on_second)
    code = main(["bench", "--tiny", "-o", str(tmp_path / "out")], out=io.StringIO())
    err = capsys.readouterr().err
    assert code == 2 and "no space left" in _last(err) and len(calls) == 2
    assert listing(tmp_path) == []


def test_ctrl_c_while_bench_writes_its_files(tmp_path, monkeypatch, capsys):
    """Deterministically inside the write phase: after the tables, at the second chart."""
    from estimator.bench import sweeps as bench

    real, calls = bench.save_figure, []

    def interrupted_on_second(fig, path, **kw):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(fig, path, **kw)

    monkeypatch.setattr(bench, "save_figure", interrupted_on_second)
    code = main(["bench", "--tiny", "-o", str(tmp_path / "out")], out=io.StringIO())
    assert code == 130 and "interrupted" in _last(capsys.readouterr().err)
    assert listing(tmp_path) == []


def test_synth_sidecar_failing_leaves_no_image(tmp_path, monkeypatch, capsys):
    """The disk fills up while the sidecar is written: the image must not stay behind."""
    import builtins
    import errno

    real_open = builtins.open

    def full_for_json(file, mode="r", *a, **k):
        if str(file).endswith(".json") and any(c in mode for c in "wax"):
            raise OSError(errno.ENOSPC, "No space left on device", str(file))
        return real_open(file, mode, *a, **k)

    monkeypatch.setattr(builtins, "open", full_for_json)
    code = main(["synth", "-o", str(tmp_path / "s.dng"), "--size", "64x64", *GREY],
                out=io.StringIO())
    assert code == 2 and "no space left" in capsys.readouterr().err
    assert listing(tmp_path) == []
