"""sunangle batch: rows per photo, bad files as error rows, durable and resumable results,
local worker processes and a Dask cluster giving the same rows, the combined estimate."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from batch_hold import held_batch, wait_for_rows

from estimator.batch.results import COLUMNS, blank_row, normalize, read_results
from estimator.batch.run import BatchOptions, find_photos, measure_many, measure_row, run_batch
from estimator.batch.summary import P_CONSISTENT, combine
from estimator.cli.command import main
from estimator.synth import scenes as synth

N_GOOD = 6


def _code(argv):
    """main's exit code, also for a usage error (argparse exits)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def _write_photos(folder, n, start=0):
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(start, start + n):
        scene = synth.render_scene(synth.SceneSpec(width=256, height=192, seed=i),
                                   synth.CameraSpec())
        synth.write_scene(scene, folder / f"p{i:02d}.dng")


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    folder = tmp_path_factory.mktemp("good")
    _write_photos(folder, N_GOOD)
    return folder


@pytest.fixture(scope="module")
def reference(good, tmp_path_factory):
    """The uninterrupted local run's RESULTS (CSV bytes) of the good photos."""
    out = tmp_path_factory.mktemp("ref") / "ref.csv"
    run_batch([good], out, workers=1)
    return out.read_bytes()


def _copy(src, dst):
    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.iterdir()):
        (dst / p.name).write_bytes(p.read_bytes())
        os.utime(dst / p.name, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns))
    return dst


def _strip_keys(rows):
    """Rows without the path's folder (copies of the photos live elsewhere)."""
    return [{**r, "path": os.path.basename(r["path"])} for r in rows]


# ------------------------------------------------------------------ inputs
def test_inputs_are_files_folders_and_patterns_sorted(good, tmp_path):
    (tmp_path / "sub" / ".hidden").mkdir(parents=True)
    for name in ("b.dng", "a.DNG", "sub/c.exr", "sub/.hidden/d.dng", "sub/.e.dng", "notes.txt",
                 "a.json"):
        (tmp_path / name).write_bytes(b"x")
    photos, other = find_photos([tmp_path])
    assert [os.path.relpath(p, tmp_path) for p in photos] == ["a.DNG", "b.dng", "sub/c.exr"]
    assert other == 1  # notes.txt; a.json is a.DNG's sidecar
    photos, _ = find_photos([str(tmp_path / "**" / "*.dng")])
    assert [os.path.basename(p) for p in photos] == ["b.dng"]
    photos, _ = find_photos([good / "p01.dng", good, str(good / "p0[12].dng")])
    assert len(photos) == N_GOOD and photos == sorted(photos)
    assert find_photos([good], exclude=[good / "p00.dng"])[0][0].endswith("p01.dng")
    assert main(["batch", str(tmp_path / "missing"), "-o", str(tmp_path / "r.csv")]) == 2
    assert main(["batch", str(tmp_path / "*.nothing"), "-o", str(tmp_path / "r.csv")]) == 2
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["batch", str(empty), "-o", str(tmp_path / "r.csv")]) == 2
    assert not (tmp_path / "r.csv").exists()


# ------------------------------------------------------------------ rows
def test_a_row_holds_the_scalars_of_measure_json(good, capsys):
    photo = good / "p02.dng"
    assert main(["measure", str(photo), "--regions", str(good / "p02.json"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    row = measure_row(photo)
    assert [n for n, _ in COLUMNS] == list(row)
    assert row["status"] == "ok" and row["error"] == ""
    assert row["size"] == photo.stat().st_size and row["mtime_ns"] == photo.stat().st_mtime_ns
    for k in ("ratio", "solid_angle_sr", "angular_diameter_deg", "n_lit", "n_shadow", "method",
              "band", "model", "sun_incidence_deg", "shadow_snr", "n_tiles"):
        assert row[k] == d[k], k
    assert (row["ratio_ci_lo"], row["ratio_ci_hi"]) == tuple(d["ratio_ci"])
    assert [row["solid_angle_ci_sr_lo"], row["solid_angle_ci_sr_hi"]] == d["solid_angle_ci_sr"]
    assert row["flags"] == ";".join(d["flags"])
    assert row["capture_time"] == d["metadata"]["capture_time"]
    assert row["sun_incidence_source"] == "assumed"
    assert row["truth_solid_angle_sr"] == pytest.approx(4 * math.pi / 300000)
    assert row["vignetting"] == "none"
    lens = measure_row(photo, BatchOptions(vignetting="lensfun"))  # the option reaches measure
    assert lens["status"] == "error" and "no lens profile" in lens["error"]


def _bad_folder(good, tmp_path):
    folder = _copy(good, tmp_path / "mixed")
    (folder / "corrupt.dng").write_bytes((good / "p00.dng").read_bytes()[:4000])
    (folder / "corrupt.json").write_bytes((good / "p00.json").read_bytes())
    (folder / "nosidecar.dng").write_bytes((good / "p01.dng").read_bytes())
    doc = json.loads((good / "p02.json").read_text())
    regions = doc["regions"]
    regions["lit"], regions["shadow"] = regions["shadow"], regions["lit"]
    (folder / "swapped.dng").write_bytes((good / "p02.dng").read_bytes())
    (folder / "swapped.json").write_text(json.dumps(doc))
    scene = synth.render_scene(synth.SceneSpec(width=256, height=192), synth.CameraSpec())
    synth.write_scene(scene, folder / "view.jpg")
    return folder


def test_bad_photos_are_error_rows_with_measures_message_and_exit_1(good, tmp_path, capsys):
    folder = _bad_folder(good, tmp_path)
    out = tmp_path / "r.csv"
    assert main(["batch", str(folder), "-o", str(out), "--workers", "1"]) == 1
    text = capsys.readouterr().out
    assert f"{N_GOOD} ok (0 flagged), 4 failed" in text and "combined: " in text
    rows = {os.path.basename(r["path"]): r for r in read_results(out)}
    assert len(rows) == N_GOOD + 4
    assert all(rows[f"p{i:02d}.dng"]["status"] == "ok" for i in range(N_GOOD))
    for name, regions in (("corrupt.dng", "corrupt.json"), ("swapped.dng", "swapped.json"),
                          ("view.jpg", "view.json")):
        assert rows[name]["status"] == "error" and rows[name]["ratio"] is None
        assert main(["measure", str(folder / name), "--regions", str(folder / regions)]) == 2
        said = capsys.readouterr().err.strip().removeprefix("sunangle measure: error: ")
        photo = str(folder / name)  # the row names the photo, with measure's message
        assert rows[name]["error"] in (said, f"{photo}: {said}") and photo in rows[name]["error"]
    assert "truncated or corrupt" in rows["corrupt.dng"]["error"]
    assert "no regions file nosidecar.json" in rows["nosidecar.dng"]["error"]
    assert "display encoded" in rows["view.jpg"]["error"]


def test_existing_results_need_resume_or_force(good, tmp_path):
    out = tmp_path / "r.jsonl"
    out.write_text("mine\n")
    assert main(["batch", str(good), "-o", str(out)]) == 2
    assert out.read_text() == "mine\n"
    for bad in (["--resume", "--force"], ["--workers", "0"], ["--workers", "2", "--scheduler",
                                                              "tcp://127.0.0.1:1"]):
        assert _code(["batch", str(good), "-o", str(tmp_path / "new.csv")] + bad) == 2
    assert main(["batch", str(good), "-o", str(tmp_path / "r.txt")]) == 2
    assert main(["batch", str(good), "-o", str(out), "--resume"]) == 2  # not a results file
    assert main(["batch", str(good), "-o", str(out), "--force", "--workers", "1"]) == 0
    assert len(read_results(out)) == N_GOOD


# ------------------------------------------------------------------ parallel
def test_worker_processes_give_the_same_file_and_ordered_rows(good, reference, tmp_path):
    out = tmp_path / "r.csv"
    run_batch([good], out, workers=2)
    assert out.read_bytes() == reference
    paths, _ = find_photos([good])
    rows = list(measure_many(paths, workers=2, ordered=True))
    assert [r["path"] for r in rows] == paths


class _DiesOnP03(BatchOptions):
    """Options whose worker exits hard on one photo, as a decoder crash would."""

    def measure_kwargs(self, path):
        if path.endswith("p03.dng"):
            os._exit(7)
        return super().measure_kwargs(path)


def test_a_worker_that_dies_costs_one_error_row(good):
    paths, _ = find_photos([good])
    rows = {os.path.basename(r["path"]): r for r in measure_many(paths, _DiesOnP03(), workers=2)}
    assert len(rows) == N_GOOD
    assert "died (exit code 7)" in rows["p03.dng"]["error"]
    assert all(r["status"] == "ok" for k, r in rows.items() if k != "p03.dng")


def test_dask_cluster_rows_equal_the_local_rows(good, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  scheduler_port=0, dashboard_address=":0") as cluster:
        out = tmp_path / "dask.csv"
        assert main(["batch", str(good), "-o", str(out), "--scheduler",
                     cluster.scheduler_address]) == 0
    assert out.read_bytes() == reference


# ------------------------------------------------------------------ durable, resumable
class _StopAfter:
    """A progress hook that presses Ctrl-C after `n` photos."""

    def __init__(self, n):
        self.n = n

    def start(self, total):
        pass

    def update(self, row):
        self.n -= 1
        if self.n == 0:
            raise KeyboardInterrupt

    def close(self):
        pass


@pytest.mark.parametrize("ext", [".csv", ".jsonl", ".parquet"])
def test_interrupted_then_resumed_equals_an_uninterrupted_run(good, reference, tmp_path, ext):
    if ext == ".parquet":
        pytest.importorskip("pyarrow")
    out = tmp_path / f"r{ext}"
    with pytest.raises(KeyboardInterrupt):
        run_batch([good], out, workers=1, progress=_StopAfter(3))
    assert len(read_results(out)) == 3  # the photos done are safe
    assert not Path(f"{out}.partial.jsonl").exists()
    summary = run_batch([good], out, workers=1, resume=True)
    assert (summary.n_resumed, summary.n_measured) == (3, N_GOOD - 3)
    if ext == ".csv":
        assert out.read_bytes() == reference
    ref = tmp_path / "ref.csv"
    ref.write_bytes(reference)
    assert read_results(out) == read_results(ref)


def test_a_row_cut_short_by_a_crash_is_measured_again(good, reference, tmp_path):
    out = tmp_path / "r.csv"
    out.write_bytes(reference[:-40])  # killed while writing the last row
    run_batch([good], out, workers=1, resume=True)
    assert out.read_bytes() == reference


def test_parquet_journal_left_by_a_kill_is_resumed(good, reference, tmp_path):
    pytest.importorskip("pyarrow")
    ref = tmp_path / "ref.csv"
    ref.write_bytes(reference)
    rows = read_results(ref)
    out = tmp_path / "r.parquet"
    journal = Path(f"{out}.partial.jsonl")
    journal.write_text("".join(json.dumps(r) + "\n" for r in rows[:2]) + '{"path": "/cut')
    summary = run_batch([good], out, workers=1, resume=True)
    assert summary.n_resumed == 2 and not journal.exists()
    assert read_results(out) == rows


def test_resume_retries_errors_and_redoes_changed_photos(good, tmp_path):
    folder = _copy(good, tmp_path / "photos")
    side = (folder / "p04.json").read_bytes()
    (folder / "p04.json").unlink()
    out = tmp_path / "r.csv"
    assert run_batch([folder], out, workers=1).n_failed == 1
    (folder / "p04.json").write_bytes(side)
    st = (folder / "p05.dng").stat()
    os.utime(folder / "p05.dng", ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    s = run_batch([folder], out, workers=1, resume=True)
    assert (s.n_failed, s.n_measured, s.n_resumed, s.n_rows) == (0, 2, N_GOOD - 2, N_GOOD)
    rows = {os.path.basename(r["path"]): r for r in read_results(out)}
    assert rows["p05.dng"]["mtime_ns"] == st.st_mtime_ns + 10**9
    assert main(["batch", str(folder), "-o", str(out), "--resume", "--method", "median"]) == 2


@pytest.mark.parametrize("workers", ["1", "2"])
def test_ctrl_c_mid_batch_then_resume_equals_an_uninterrupted_run(good, tmp_path, workers):
    folder = _copy(good, tmp_path / "photos")
    out = tmp_path / "r.csv"
    args = [folder, "-o", out, "--workers", workers]
    proc = held_batch(args, tmp_path / "hold")
    wait_for_rows(out, 3)  # p00..p02 written, p03 held
    time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err  # one line, naming RESULTS and --resume
    assert str(out) in err and "--resume" in err
    before = read_results(out)
    assert 3 <= len(before) < N_GOOD and all(r["status"] == "ok" for r in before)
    done = subprocess.run([sys.executable, "-m", "estimator", "batch"] + [str(a) for a in args]
                          + ["--resume"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    ref = tmp_path / "ref.csv"
    run_batch([folder], ref, workers=1)
    assert out.read_bytes() == ref.read_bytes()


# ------------------------------------------------------------------ combined estimate
def _row(omega, rel_se, flags="", status="ok", sys_rel=0.03, path="p"):
    """A result row with a solid angle, its statistical SE (relative) and a 3% systematic."""
    z = 1.959963984540054
    tot = math.hypot(rel_se, sys_rel)
    return normalize({**blank_row(path, status=status), "solid_angle_sr": omega,
                      "solid_angle_ci_sr_lo": omega * math.exp(-z * tot),
                      "solid_angle_ci_sr_hi": omega * math.exp(z * tot), "ratio": 5.0,
                      "log_ratio_se_statistical": rel_se * 4 / 5, "sky_view_lit": 1.0,
                      "sky_view_shadow": 1.0, "confidence": 0.95, "flags": flags})


def test_combined_estimate_is_the_inverse_variance_mean_with_a_chi_square_test():
    rows = [_row(4.0e-5, 0.01, path="a"), _row(4.1e-5, 0.02, path="b"),
            _row(4.05e-5, 0.01, "imprecise", path="c"), _row(9e-5, 0.01, "clipped", path="d"),
            _row(4e-5, 0.01, status="error", path="e")]
    c = combine(rows)
    w = [1 / 0.01**2, 1 / 0.02**2, 1 / 0.01**2]
    x = [math.log(v) for v in (4.0e-5, 4.1e-5, 4.05e-5)]
    mean = sum(a * b for a, b in zip(w, x)) / sum(w)
    assert c.n == 3 and c.paths == ("a", "b", "c")
    assert c.solid_angle_sr == pytest.approx(math.exp(mean), rel=1e-12)
    chi2 = sum(a * (b - mean) ** 2 for a, b in zip(w, x))
    assert c.chi2 == pytest.approx(chi2) and c.p_value == pytest.approx(math.exp(-chi2 / 2))
    assert c.consistent and c.scale == 1.0
    se = math.sqrt(1 / sum(w))
    lo, hi = c.solid_angle_ci_statistical_sr
    assert math.log(hi / lo) / 2 == pytest.approx(1.959964 * se, rel=1e-5)
    lo, hi = c.solid_angle_ci_sr  # the 3% systematic is added once, not averaged away
    assert math.log(hi / lo) / 2 == pytest.approx(1.959964 * math.hypot(se, 0.03), rel=1e-5)
    assert c.excluded == {"failed": 1, "flagged": 1, "no interval": 0, "duplicate": 0}
    assert "consistent" in c.describe() and "1 flagged" in c.describe()


def test_photos_that_disagree_are_said_to_and_the_error_grows():
    rows = [_row(4.0e-5, 0.001, path="a"), _row(4.4e-5, 0.001, path="b"),
            _row(4.2e-5, 0.001, path="c")]
    c = combine(rows)
    assert c.p_value < P_CONSISTENT and not c.consistent
    assert c.scale == pytest.approx(math.sqrt(c.chi2 / 2))
    assert "disagree beyond their intervals" in c.describe()
    one = combine(rows[:1])
    assert one.n == 1 and one.p_value is None and "no consistency test" in one.describe()
    assert combine([_row(4e-5, 0.01, "clipped")]) is None


def test_the_combined_path_imports_no_scipy_stats():
    code = ("import sys; from estimator.batch import run as batch; from estimator.batch.summary import combine;"
            "assert 'scipy.stats' not in sys.modules, 'scipy.stats imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_report_figure_and_json_summary(good, tmp_path, capsys):
    fig = tmp_path / "series.svg"
    out = tmp_path / "r.jsonl"
    assert main(["batch", str(good), "-o", str(out), "--report", str(fig), "--json",
                 "--workers", "1"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_ok"] == N_GOOD and d["combined"]["n"] == N_GOOD
    assert d["combined"]["solid_angle_sr"] == pytest.approx(4 * math.pi / 300000, rel=0.01)
    svg = fig.read_text()
    assert "combined-band" in svg and "solid_angle_sr-True" in svg
    assert main(["batch", str(good), "-o", str(out), "--report", str(fig), "--resume"]) == 0


@pytest.mark.parametrize("cores, photos, want", [(1, 9, 1), (2, 9, 1), (8, 9, 4), (64, 99, 32),
                                                (8, 3, 3), (2, 1, 1)])
def test_default_is_worker_processes_one_per_two_cores(monkeypatch, cores, photos, want):
    from estimator.batch import run as batch
    monkeypatch.setattr(batch.os, "sched_getaffinity", lambda pid: set(range(cores)),
                        raising=False)
    monkeypatch.setattr(batch, "_memory_workers", lambda: None)
    assert batch.plan_workers(None, photos) == (want, False, "")  # processes, never in here
    assert batch.plan_workers(1, photos) == (1, True, "")  # asked for: this process
    monkeypatch.setattr(batch, "_memory_workers", lambda: 3)  # what the free memory holds
    assert batch.plan_workers(None, photos)[0] == min(want, 3)


def _crashes_while_p03_unpacks(path, options):
    """measure_row, except that the worker dies while p03.dng is being unpacked ahead (a
    decoder crash in the prefetch thread) or measured: it kills the photo measured beside it."""
    from estimator.io import prefetch
    if path.endswith("p03.dng") or any(p.endswith("p03.dng") for p in prefetch._pending):
        os._exit(9)
    return measure_row(path, options)


@pytest.mark.parametrize("workers", [1, 2])  # 1: p03 dies unpacking beside p02
def test_a_crash_beside_the_photo_in_flight_costs_only_its_own_row(good, workers):
    from estimator.batch.workers import run_local
    paths, _ = find_photos([good])
    rows = {os.path.basename(r["path"]): r
            for r in run_local(paths, BatchOptions(), workers, _crashes_while_p03_unpacks)}
    assert len(rows) == N_GOOD
    assert "died (exit code 9)" in rows["p03.dng"]["error"]
    assert all(r["status"] == "ok" for k, r in rows.items() if k != "p03.dng")
    alone = {os.path.basename(r["path"]): r for r in measure_many(paths)}
    assert all(rows[k] == alone[k] for k in rows if k != "p03.dng")  # the same numbers
