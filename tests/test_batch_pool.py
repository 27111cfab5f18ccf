"""sunangle batch as a user with an archive runs it (issue 30): the default isolates a
crash and a hang in worker processes, a photo past its time limit is an error row naming
the limit, error rows carry the photo's size and mtime, a replacement worker that dies
while starting is named as such, and flagged photos reach a combined estimate when the
user accepts their flag."""

import os
import time

import pytest

from estimator.batch import workers
from estimator.batch.run import BatchOptions, find_photos, measure_many, measure_row, run_batch
from estimator.batch.summary import combine, why_not_combined
from estimator.errors import EstimatorError
from estimator.synth import scenes as synth

N = 5


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pool")
    for i in range(N):
        scene = synth.render_scene(synth.SceneSpec(width=128, height=96, seed=i), synth.CameraSpec())
        synth.write_scene(scene, folder / f"p{i:02d}.dng")
    return folder


def _hangs_on_p02(path, options):
    """measure_row in a worker whose decoder hangs (sleeps 10 minutes) on p02.dng."""
    from estimator import pipeline
    real = pipeline.load_linear

    def decoder(p, *args, **kw):
        if p.endswith("p02.dng"):
            time.sleep(600)
        return real(p, *args, **kw)

    pipeline.load_linear = decoder
    try:
        return measure_row(path, options)
    finally:
        pipeline.load_linear = real


def test_a_photo_that_hangs_the_decoder_is_an_error_row_within_its_limit(photos):
    paths, _ = find_photos([photos])
    t0 = time.monotonic()
    rows = {os.path.basename(r["path"]): r
            for r in workers.run_local(paths, BatchOptions(), 1, _hangs_on_p02, limit=1.0)}
    assert time.monotonic() - t0 < 60  # (a guard against the hang itself, not a timing test)
    assert len(rows) == N and sorted(rows) == [f"p{i:02d}.dng" for i in range(N)]
    bad = rows.pop("p02.dng")
    assert bad["status"] == "error" and "time limit of 1 s" in bad["error"]
    assert "--photo-timeout" in bad["error"] and bad["path"] in bad["error"]
    st = (photos / "p02.dng").stat()
    assert (bad["size"], bad["mtime_ns"]) == (st.st_size, st.st_mtime_ns)  # which file failed
    assert all(r["status"] == "ok" for r in rows.values())
    alone = {os.path.basename(r["path"]): r for r in measure_many(paths)}
    assert all(rows[k] == alone[k] for k in rows)  # the others: the same numbers


def test_the_default_time_limit_grows_with_the_file():
    assert workers.photo_limit_s("/nonexistent") == workers.LIMIT_BASE_S
    assert workers.photo_limit_s("/nonexistent", 7) == 7.0
    assert workers.photo_limit_s(__file__) == pytest.approx(
        workers.LIMIT_BASE_S + workers.LIMIT_PER_MB_S * os.path.getsize(__file__) / 1e6)


def test_photo_timeout_needs_worker_processes(photos, tmp_path):
    from estimator.cli.command import main
    out = tmp_path / "r.csv"
    assert main(["batch", str(photos), "-o", str(out), "--workers", "1", "--photo-timeout",
                 "5"]) == 2
    with pytest.raises(SystemExit) as exc:  # argparse: a usage error
        main(["batch", str(photos), "-o", str(out), "--photo-timeout", "0"])
    assert exc.value.code == 2
    assert not out.exists()


class _DiesOnP03(BatchOptions):
    """Options whose worker exits hard on one photo, as a decoder crash would."""

    def measure_kwargs(self, path):
        if path.endswith("p03.dng"):
            os._exit(7)
        return super().measure_kwargs(path)


def test_the_default_costs_a_crash_one_error_row_with_size_and_mtime(photos, tmp_path):
    out = tmp_path / "r.csv"
    s = run_batch([photos], out, _DiesOnP03())  # default: worker processes, even on 2 cores
    assert (s.n_rows, s.n_failed) == (N, 1)
    (path, message), = s.failures
    assert path.endswith("p03.dng") and "died (exit code 7)" in message and path in message
    from estimator.batch.results import read_results
    row = next(r for r in read_results(out) if r["path"] == path)
    st = os.stat(path)
    assert (row["size"], row["mtime_ns"]) == (st.st_size, st.st_mtime_ns)


def _revive(marker):
    """Unpickled in a starting worker: dies there once `marker` exists (a replacement
    killed before it is ready, as by the out-of-memory killer)."""
    if os.path.exists(marker):
        os._exit(3)
    return _KillsReplacements(marker)


class _KillsReplacements(BatchOptions):
    """The worker dies on p01.dng; after that every new worker dies while starting."""

    def __init__(self, marker):
        super().__init__()
        object.__setattr__(self, "marker", marker)

    def __reduce__(self):
        return _revive, (self.marker,)

    def measure_kwargs(self, path):
        if path.endswith("p01.dng"):
            open(self.marker, "w").close()
            os._exit(7)
        return super().measure_kwargs(path)


def test_a_replacement_that_dies_while_starting_is_named_not_blamed_on_main(photos, tmp_path,
                                                                           monkeypatch):
    monkeypatch.setattr(workers, "START_RETRIES", 0)  # the first replacement that dies: stop
    paths, _ = find_photos([photos])
    opts = _KillsReplacements(str(tmp_path / "dead"))
    with pytest.raises(EstimatorError) as err:
        list(workers.run_local(paths, opts, 1, measure_row))
    said = str(err.value)
    assert "died while starting (exit code 3" in said and "--resume" in said
    assert "importable main module" not in said


# ------------------------------------------------------------------ flagged photos combined
@pytest.fixture(scope="module")
def coloured(tmp_path_factory):
    pytest.importorskip("colour")
    folder = tmp_path_factory.mktemp("coloured")
    for i in range(3):
        spec = synth.SceneSpec(width=128, height=96, seed=i, spectrum="daylight",
                               surface="foliage")
        synth.write_scene(synth.render_scene(spec, synth.CameraSpec()), folder / f"c{i}.dng")
    return folder


def test_flagged_photos_combine_when_the_user_accepts_the_flag(coloured, tmp_path):
    svg_none, svg_all = tmp_path / "none.svg", tmp_path / "all.svg"
    s = run_batch([coloured], tmp_path / "r.csv", workers=1, report=svg_none)
    assert s.n_ok == 3 and s.n_flagged == 3 and s.combined is None
    assert "coloured_surface (3 photos)" in s.not_combined
    assert "--combine-flags-allowed coloured_surface" in s.not_combined
    assert s.lines()[-2].startswith("combined: none: every ok photo is flagged")
    assert "solid_angle_sr-False" in svg_none.read_text()  # all drawn as left out
    assert "solid_angle_sr-True" not in svg_none.read_text()

    s = run_batch([coloured], tmp_path / "r.csv", workers=1, resume=True, report=svg_all,
                  combine_allowed=("coloured_surface",))
    c = s.combined
    assert c.n == 3 and c.n_allowed == 3 and c.allowed == ("coloured_surface",)
    assert c.p_value is not None and c.verdict() in c.describe()
    text = "\n".join(s.lines())
    assert "3 of them flagged coloured_surface, accepted" in text
    assert "combined from: c0.dng, c1.dng, c2.dng" in text
    assert "solid_angle_sr-True" in svg_all.read_text()
    assert s.to_dict()["combined"]["flags_allowed"] == ["coloured_surface"]


def test_the_summary_says_which_flags_kept_photos_out():
    from test_batch import _row
    rows = [_row(4.0e-5, 0.01, path="a"), _row(4.1e-5, 0.01, "coloured_surface", path="b"),
            _row(4.2e-5, 0.01, "coloured_surface;illumination_gradient", path="c"),
            _row(4.2e-5, 0.01, "clipped", path="d")]
    c = combine(rows)
    assert c.n == 1 and c.kept_out_by == {"coloured_surface": 2, "clipped": 1,
                                          "illumination_gradient": 1}
    assert "3 flagged (coloured_surface 2, clipped 1, illumination_gradient 1)" in c.describe()
    c = combine(rows, ("coloured_surface",))
    assert c.paths == ("a", "b") and c.n_allowed == 1
    assert c.kept_out_by == {"clipped": 1, "illumination_gradient": 1}
    assert combine(rows[1:2]) is None
    assert "kept out by coloured_surface (1 photo)" in why_not_combined(rows[1:2])
    assert why_not_combined([]) == "no ok photo to combine"


def _children(pid):
    """Process ids whose parent is `pid` (Linux /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    stat = f.read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux /proc")
def test_forked_workers_end_with_their_killed_parent_and_release_results(photos, tmp_path):
    from batch_hold import copy_folder, held_batch, wait_for_rows

    from estimator.cli.command import main
    folder = copy_folder(photos, tmp_path / "photos")
    out = tmp_path / "r.csv"
    proc = held_batch([folder, "-o", out], tmp_path / "hold", name="p02.dng")  # the default
    wait_for_rows(out, 2)
    kids = _children(proc.pid)
    assert kids  # its worker process(es)
    proc.kill()  # SIGKILL: no cleanup in the parent
    proc.wait(timeout=30)  # (its pipes: open while a worker holds them)
    os.unlink(tmp_path / "hold")
    deadline = time.monotonic() + 30
    while any(os.path.exists(f"/proc/{k}") and open(f"/proc/{k}/stat").read().split()[2] != "Z"
              for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    # a forked worker that kept the parent's end of its pipe, or RESULTS' descriptor, would
    # wait for its next photo forever and keep RESULTS locked
    assert not [k for k in kids if os.path.exists(f"/proc/{k}")
                and open(f"/proc/{k}/stat").read().split()[2] != "Z"]
    proc.communicate(timeout=30)
    assert main(["batch", str(folder), "-o", str(out), "--resume", "--workers", "1"]) == 0


def test_copies_of_one_photo_count_once_in_the_combined_estimate(photos, tmp_path):
    from batch_hold import copy_folder
    folder = copy_folder(photos, tmp_path / "photos")
    for i in range(3):  # three more names of p00's bytes, as a backup copy would be
        (folder / f"copy{i}.dng").write_bytes((photos / "p00.dng").read_bytes())
        (folder / f"copy{i}.json").write_bytes((photos / "p00.json").read_bytes())
    s = run_batch([folder], tmp_path / "r.csv", workers=1)
    alone = run_batch([photos], tmp_path / "alone.csv", workers=1)
    assert s.n_ok == N + 3 and s.combined.n == N and s.combined.excluded["duplicate"] == 3
    assert s.combined.solid_angle_ci_sr == alone.combined.solid_angle_ci_sr  # not narrower
    assert "3 duplicate" in s.combined.describe()


def test_a_resume_with_every_photo_done_starts_no_worker(photos, tmp_path, monkeypatch):
    from estimator.batch import run as batch
    out = tmp_path / "r.csv"
    run_batch([photos], out, workers=1)

    def no_pool(*args, **kw):
        raise AssertionError("a worker started for no photo")  # it died printing a traceback

    monkeypatch.setattr(batch, "run_local", no_pool)
    s = run_batch([photos], out, resume=True)  # the default: worker processes
    assert (s.n_measured, s.n_resumed) == (0, N)
