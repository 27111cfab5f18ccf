"""`measure` ends its process without the interpreter's teardown: nothing it wrote is lost."""

import json
import subprocess
import sys

import pytest


def _run(args, cwd, stdout):
    return subprocess.run([sys.executable, "-m", "estimator", *args], cwd=cwd, stdout=stdout,
                          stderr=subprocess.PIPE, text=True)


def test_json_redirected_to_a_file_is_whole(write_scene, tmp_path):
    _, img, side = write_scene()
    out = tmp_path / "out.json"
    with open(out, "w") as fh:  # a file: block-buffered, so only a flush puts it there
        proc = _run(["measure", str(img), "--regions", str(side), "--json"], tmp_path, fh)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert doc["ratio"] > 1 and doc["method"] == "mean"


def test_written_report_and_exit_codes_survive(write_scene, tmp_path):
    _, img, side = write_scene()
    fig = tmp_path / "r.png"
    proc = _run(["measure", str(img), "--regions", str(side), "--report", str(fig)], tmp_path,
                subprocess.PIPE)
    assert proc.returncode == 0, proc.stderr
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and "solid angle" in proc.stdout.lower()
    again = _run(["measure", str(img), "--regions", str(side), "--report", str(fig)], tmp_path,
                 subprocess.PIPE)
    assert again.returncode == 2 and "--force" in again.stderr  # refused, and said so
    missing = _run(["measure", str(tmp_path / "none.dng"), "--auto"], tmp_path, subprocess.PIPE)
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1


@pytest.mark.parametrize("debug", [False, True])
def test_the_exit_code_is_the_command_s(write_scene, tmp_path, monkeypatch, debug):
    _, img, side = write_scene()
    if debug:
        monkeypatch.setenv("SUNANGLE_DEBUG", "1")  # the normal exit: the same code
    proc = _run(["measure", str(img), "--lit", "0,0,10,10", "--shadow", "0,0,10,10"], tmp_path,
                subprocess.PIPE)
    assert proc.returncode == 2 and "overlap" in proc.stderr
