"""Hostile inputs to sunangle batch (issue 26, the batch items): two --force runs at once, a
bad or unreachable scheduler, a full disk and a size limit, a huge CSV field on resume, a
sidecar's garbage truth, SIGTERM mid-batch, a symlink loop, --workers 1000, and error rows
that name their photo."""

import json
import os
import resource
import signal
import subprocess
import sys
import time

import pytest
from batch_hold import copy_folder as _copy
from batch_hold import held_batch, wait_for_rows

from estimator.batch import run as batch
from estimator.batch.results import read_results
from estimator.batch.run import BatchOptions, find_photos, measure_row, run_batch
from estimator.cli.command import main
from estimator.synth import scenes as synth

N = 4


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hostile")
    for i in range(N):
        scene = synth.render_scene(synth.SceneSpec(width=128, height=96, seed=i), synth.CameraSpec())
        synth.write_scene(scene, folder / f"p{i:02d}.dng")
    return folder


def _batch(*args, **kw):
    return subprocess.run([sys.executable, "-m", "estimator", "batch"] + [str(a) for a in args],
                          capture_output=True, text=True, timeout=kw.pop("timeout", 60), **kw)


# ------------------------------------------------------------------ 6: two --force runs at once
def test_a_second_force_run_beside_a_running_one_is_refused(photos, tmp_path):
    folder = _copy(photos, tmp_path / "photos")
    out = tmp_path / "r.csv"
    out.write_text("an old run's file\n")
    first = held_batch([folder, "-o", out, "--force", "--workers", "1"], tmp_path / "hold",
                       name="p02.dng")
    wait_for_rows(out, 2)  # p00, p01 written; p02 held
    code = main(["batch", str(folder), "-o", str(out), "--force", "--workers", "1"])
    assert code == 2  # refused: the first run holds the file (it used to delete it and win)
    os.unlink(tmp_path / "hold")
    _, err = first.communicate(timeout=60)
    assert first.returncode == 0, err
    rows = read_results(out)
    assert [os.path.basename(r["path"]) for r in rows] == [f"p{i:02d}.dng" for i in range(N)]
    assert all(r["status"] == "ok" for r in rows)


def test_force_run_refused_names_the_other_run(photos, tmp_path, capsys):
    from estimator.batch.results import ResultsFile
    out = tmp_path / "r.jsonl"
    with ResultsFile(out) as held:
        held.start([], BatchOptions())
        assert main(["batch", str(photos), "-o", str(out), "--force", "--workers", "1"]) == 2
        assert "another sunangle batch is writing it" in capsys.readouterr().err
        assert os.path.exists(out)  # still the first run's


# ------------------------------------------------------------------ 9: the scheduler
@pytest.mark.parametrize("address", ["garbage://x", "tcp://127.0.0.1", "", "tcp://127.0.0.1:1",
                                     "tcp://127.0.0.1:99999", "tcp://[::1:8786"])
def test_a_bad_or_unreachable_scheduler_is_one_line_at_once(photos, tmp_path, capsys, address):
    pytest.importorskip("distributed")
    out = tmp_path / "r.csv"
    assert main(["batch", str(photos), "-o", str(out), "--scheduler", address]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "scheduler" in lines[0] and "--scheduler" in lines[0]
    assert not out.exists()


def test_an_unreachable_scheduler_does_not_hang_the_process(photos, tmp_path):
    pytest.importorskip("distributed")
    done = _batch(photos, "-o", tmp_path / "r.csv", "--scheduler", "garbage://x",
                  timeout=60)  # (it used to wait 20 s in the client's teardown, then a traceback)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------ 10: full disk, size limit
def _limit_file_size(nbytes):
    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return limit


def test_a_size_limit_leaves_whole_rows_and_says_so(photos, tmp_path):
    ref = tmp_path / "ref.csv"
    run_batch([photos], ref, workers=1)
    lines = ref.read_text().splitlines(keepends=True)
    out = tmp_path / "r.csv"
    limit = len("".join(lines[:3]).encode()) + 100  # the header, two rows, and part of a third
    done = subprocess.run([sys.executable, "-m", "estimator", "batch", str(photos), "-o", str(out),
                           "--workers", "1"], capture_output=True, text=True, timeout=60,
                          preexec_fn=_limit_file_size(limit))
    assert done.returncode == 2, done.stderr
    err = done.stderr.strip()
    assert len(err.splitlines()) == 1 and "file-size limit" in err and "--resume" in err
    assert "nothing was written" not in err
    text = out.read_text()
    assert text == "".join(lines[:3])  # two whole rows; none cut mid-field
    done = _batch(photos, "-o", out, "--workers", "1", "--resume")
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == ref.read_bytes()


def test_a_size_limit_before_the_first_row_leaves_nothing(photos, tmp_path):
    out = tmp_path / "r.csv"
    done = subprocess.run([sys.executable, "-m", "estimator", "batch", str(photos), "-o", str(out),
                           "--workers", "1"], capture_output=True, text=True, timeout=60,
                          preexec_fn=_limit_file_size(100))  # not even the header
    assert done.returncode == 2 and "nothing was written" in done.stderr, done.stderr
    assert not out.exists()


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_full_stdout_is_not_blamed_on_the_results(photos, tmp_path):
    out = tmp_path / "r.csv"
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "estimator", "batch", str(photos), "-o",
                               str(out), "--workers", "1"], stdout=full, stderr=subprocess.PIPE,
                              text=True, timeout=60)
    err = done.stderr.strip()
    assert done.returncode == 2 and len(err.splitlines()) == 1, err
    assert "standard output" in err and f"{out} was written whole" in err
    assert "nothing was written" not in err
    assert len(read_results(out)) == N


# ------------------------------------------------------------------ 15: a 200 kB field
def test_resume_reads_a_field_of_200_kb(photos, tmp_path):
    folder = _copy(photos, tmp_path / "photos")
    side = folder / "p01.json"
    kept = side.read_bytes()
    side.unlink()
    out = tmp_path / "r.csv"
    assert run_batch([folder], out, workers=1).n_failed == 1
    rows = out.read_text()
    message = read_results(out)[1]["error"]
    out.write_text(rows.replace(message, message + " " + "x" * 200_000))
    side.write_bytes(kept)
    s = run_batch([folder], out, workers=1, resume=True)  # used to say "field larger than field limit"
    assert (s.n_resumed, s.n_measured, s.n_failed) == (N - 1, 1, 0)


# ------------------------------------------------------------------ 16: a sidecar's truth
@pytest.mark.parametrize("truth", ["five", 10**400, -5, None])
def test_garbage_truth_is_refused_alike_by_measure_and_batch(photos, tmp_path, capsys, truth):
    folder = _copy(photos, tmp_path / "photos")
    doc = json.loads((folder / "p00.json").read_text())
    doc["truth"]["ratio"] = truth
    (folder / "p00.json").write_text(json.dumps(doc))
    photo = folder / "p00.dng"
    code = main(["measure", str(photo), "--regions", str(folder / "p00.json")])
    said = capsys.readouterr().err
    row = measure_row(photo)
    if truth is None:  # no truth given: fine for both
        assert code == 0 and row["status"] == "ok" and row["truth_ratio"] is None
        return
    assert code == 2 and '"truth" entry' in said
    assert row["status"] == "error" and "internal error" not in row["error"]
    assert row["error"].endswith(said.strip().removeprefix("sunangle measure: error: ").split(": ", 1)[-1])
    assert str(photo) in row["error"]


# ------------------------------------------------------------------ 18: SIGTERM mid-batch
@pytest.mark.parametrize("workers", ["1", "2"])
def test_sigterm_after_the_first_row_is_one_line(photos, tmp_path, workers):
    folder = _copy(photos, tmp_path / "photos")
    out = tmp_path / "r.csv"
    proc = held_batch([folder, "-o", out, "--workers", workers], tmp_path / "hold",
                      name="p02.dng")
    wait_for_rows(out, 2)
    time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signal.SIGTERM, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err  # used to be two: the "finished so far" line and "terminated"
    assert "terminated" in lines[0] and str(out) in lines[0] and "--resume" in lines[0]
    assert len(read_results(out)) >= 2


# ------------------------------------------------------------------ 19: a symlink loop
@pytest.mark.skipif(not hasattr(os, "symlink"), reason="needs symbolic links")
def test_a_symlink_loop_counts_each_file_once(photos, tmp_path):
    folder = _copy(photos, tmp_path / "photos")
    os.symlink(".", folder / "loop")
    os.symlink(folder / "p01.dng", folder / "again.dng")  # one file, two names
    found, _ = find_photos([str(folder / "**" / "*.dng"), folder])
    assert [os.path.basename(p) for p in found] == [f"p{i:02d}.dng" for i in range(N)]
    assert sorted(os.path.realpath(p) for p in found) == sorted(set(map(os.path.realpath, found)))


# ------------------------------------------------------------------ 20: --workers 1000
def test_workers_beyond_the_work_and_the_cores_are_capped_and_said(photos, tmp_path, monkeypatch,
                                                                  capsys):
    monkeypatch.setattr(batch, "cores", lambda: 2)
    n, here, note = batch.plan_workers(1000, 50)
    assert (n, here) == (2, False) and "--workers 1000" in note and "one per core" in note
    n, _, note = batch.plan_workers(1000, 3)
    assert n == 2 and "core" in note
    monkeypatch.setattr(batch, "cores", lambda: 8)
    n, _, note = batch.plan_workers(1000, 3)
    assert n == 3 and "one per photo (3)" in note
    assert batch.plan_workers(2, 50)[2] == ""  # as asked: nothing to say
    out = tmp_path / "r.csv"
    assert main(["batch", str(photos / "p00.dng"), "-o", str(out), "--workers", "1000"]) == 0
    said = capsys.readouterr().out
    assert "note: --workers 1000: 1 worker process started, one per photo (1)" in said


# ------------------------------------------------------------------ 23: rows name the photo
def test_error_rows_name_the_photo_and_give_batch_advice(photos, tmp_path):
    folder = _copy(photos, tmp_path / "photos")
    tiny = synth.render_scene(synth.SceneSpec(width=32, height=32), synth.CameraSpec())
    synth.write_scene(tiny, folder / "flat.dng")  # too small for the region finder
    row = measure_row(folder / "flat.dng", BatchOptions(regions="auto"))
    assert row["status"] == "error" and str(folder / "flat.dng") in row["error"]
    assert "--lit" not in row["error"] and "--shadow" not in row["error"]
    assert batch.batch_message("/x/a.dng", "the image is uniform: no lit/shadow structure to "
                               "find; give --lit and --shadow rectangles") == (
        "/x/a.dng: the image is uniform: no lit/shadow structure to find; draw the regions in "
        "the photo's sidecar (sunangle pick) or give --regions-from FILE")
    assert batch.batch_message("/x/a.dng", "/x/a.dng: truncated") == "/x/a.dng: truncated"
    assert "--regions-from auto" in batch.batch_message("a", "or use --auto instead")
