"""Batch weak spots (issue 29): the count of skipped files, workers=0 in the library API,
the results file's permissions after a rewrite, the exit code with exactly one failure.

Truth: the folder's contents, written by the test; the umask rule of every file the
program creates (0666 & ~umask, not the 0600 of a temporary file); exit code 1 when at
least one photo failed.
"""

import io
import json
import os
import stat

import pytest

from estimator.batch.run import BatchOptions, find_photos, measure_many, run_batch
from estimator.cli.command import main
from estimator.errors import BatchInputError
from estimator.synth import scenes as synth


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """Two photos with sidecars, one broken photo, and files that are not photos."""
    d = tmp_path_factory.mktemp("batch")
    spec = synth.SceneSpec(width=96, height=64, occluder_height_px=100)
    for name, seed in (("a.dng", 1), ("b.dng", 2)):
        synth.write_scene(synth.render_scene(synth.with_overrides(spec, seed=seed)), d / name)
    (d / "broken.dng").write_bytes(b"not a DNG at all" * 64)
    return d


def _plain(d):
    return sorted(p for p in os.listdir(d) if not p.startswith("."))


# ---------------------------------------------------------------- skipped files
def test_skipped_files_count_non_sidecar_json_and_same_stem_non_photos(tmp_path):
    """A photo's same-stem .json is its sidecar (not counted); any other .json, and a
    same-stem file that is not .json, are skipped files; hidden files are not looked at."""
    for name in ("a.dng", "a.json", "b.tif", "b.json", "notes.json", "a.txt", "b.xmp",
                 "c.JSON", ".hidden.json", ".d.dng"):
        (tmp_path / name).write_bytes(b"x")
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "a.json").write_bytes(b"{}")          # a.json of another folder: not a sidecar
    photos, skipped = find_photos([tmp_path])
    assert [os.path.basename(p) for p in photos] == ["a.dng", "b.tif"]
    assert skipped == 5                          # notes.json, a.txt, b.xmp, c.JSON, sub/a.json


def test_a_batch_reports_its_skipped_files(folder, tmp_path):
    (folder / "readme.json").write_text("{}")
    (folder / "a.txt").write_text("x")
    try:
        s = run_batch([str(folder)], str(tmp_path / "r.csv"), workers=1)
    finally:
        os.unlink(folder / "readme.json")
        os.unlink(folder / "a.txt")
    assert (s.n_rows, s.n_skipped_files) == (3, 2)


# ---------------------------------------------------------------- workers=0
@pytest.mark.parametrize("workers", [0, -1])
def test_workers_below_one_are_refused_in_the_library(folder, tmp_path, workers):
    with pytest.raises(BatchInputError, match=f"--workers must be at least 1, got {workers}"):
        list(measure_many([str(folder / "a.dng")], workers=workers))
    with pytest.raises(BatchInputError, match="at least 1"):
        run_batch([str(folder / "a.dng")], str(tmp_path / "w.csv"), workers=workers)
    assert not (tmp_path / "w.csv").exists()


# ---------------------------------------------------------------- permissions
@pytest.mark.parametrize("umask", [0o022, 0o027])
@pytest.mark.parametrize("ext", [".csv", ".jsonl"])
def test_results_file_mode_follows_the_umask_after_each_rewrite(folder, tmp_path, umask, ext):
    """The finished file is rewritten through a temporary file (mode 0600): the result
    must get 0666 & ~umask like any file the user creates, also after --resume."""
    out = tmp_path / f"r{ext}"
    old = os.umask(umask)
    try:
        run_batch([str(folder / "a.dng")], str(out), workers=1)
        assert stat.S_IMODE(os.stat(out).st_mode) == 0o666 & ~umask
        run_batch([str(folder / "a.dng"), str(folder / "b.dng")], str(out), workers=1,
                  resume=True)
        assert stat.S_IMODE(os.stat(out).st_mode) == 0o666 & ~umask
    finally:
        os.umask(old)
    lines = out.read_text().splitlines()
    assert len(lines) == 2 + (ext == ".csv")          # both photos (and the CSV header)


# ---------------------------------------------------------------- exit code
def test_exit_code_with_exactly_one_failed_photo(folder, tmp_path):
    """One photo of three fails: exit 1 (the results still hold every row); none: 0."""
    out = io.StringIO()
    rc = main(["batch", str(folder), "-o", str(tmp_path / "one.csv"), "--workers", "1",
               "--json"], out=out)
    d = json.loads(out.getvalue())
    assert (d["n_failed"], d["n_ok"]) == (1, 2)
    assert rc == 1
    out = io.StringIO()
    rc = main(["batch", str(folder / "a.dng"), str(folder / "b.dng"), "-o",
               str(tmp_path / "none.csv"), "--workers", "1", "--json"], out=out)
    assert json.loads(out.getvalue())["n_failed"] == 0 and rc == 0
    s = run_batch([str(folder)], str(tmp_path / "lib.csv"), workers=1)
    assert (s.n_failed, s.exit_code) == (1, 1)
