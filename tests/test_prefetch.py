"""The RAW prefetch of the command's entry module: a head start that never changes an answer."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from estimator.cli import command as cli
from estimator.errors import DecodeError
from estimator.io import decode, prefetch


@pytest.fixture(autouse=True)
def no_leftovers():
    yield
    for path in list(prefetch._pending):  # a test that started but did not take
        raw = prefetch.take(path)
        if raw is not None:
            raw.close()


def test_take_hands_out_the_unpacked_file_once(write_scene):
    _, img, _ = write_scene()
    assert prefetch.start(img)
    raw = prefetch.take(img)
    assert raw is not None
    fresh = decode.load_linear(img)  # nothing pending any more: a fresh decode
    np.testing.assert_array_equal(raw.raw_image_visible, fresh.counts)
    assert prefetch.take(img) is None
    raw.close()


def test_load_linear_uses_the_prefetch_and_gives_the_same_image(write_scene):
    _, img, _ = write_scene()
    plain = decode.load_linear(img)
    assert prefetch.start(os.path.relpath(img))  # relative and absolute names are one file
    early = decode.load_linear(img)
    assert str(img) not in prefetch._pending and os.path.abspath(img) not in prefetch._pending
    np.testing.assert_array_equal(early.counts, plain.counts)
    assert early.metadata == plain.metadata


def test_a_file_replaced_after_the_prefetch_is_decoded_again(write_scene, tmp_path):
    import shutil

    from estimator.synth import scenes as synth
    _, img, _ = write_scene()
    assert prefetch.start(img)
    prefetch._pending[os.path.abspath(img)][0].join()
    other = synth.render_scene(synth.SceneSpec(width=256, height=192, seed=99), synth.CameraSpec())
    kept, _ = synth.write_scene(other, tmp_path / "other.dng")
    shutil.copy(kept, tmp_path / "new.dng")
    os.replace(tmp_path / "new.dng", img)  # a new inode, as an editor's save makes
    image = decode.load_linear(img)
    np.testing.assert_array_equal(image.counts, decode.load_linear(kept).counts)
    assert prefetch.take(img) is None


def test_a_changed_file_is_not_handed_out(write_scene, tmp_path):
    _, img, _ = write_scene()
    assert prefetch.start(img)
    prefetch._pending[os.path.abspath(img)][0].join()
    st = os.stat(img)
    os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
    assert prefetch.take(img) is None


def test_a_corrupt_file_gets_the_decode_s_own_error(write_scene, tmp_path):
    _, img, _ = write_scene()
    bad = tmp_path / "cut.dng"
    bad.write_bytes(open(img, "rb").read()[:5000])
    with pytest.raises(DecodeError) as plain:
        decode.load_linear(bad)
    assert prefetch.start(bad)
    prefetch._pending[os.path.abspath(bad)][0].join()
    assert prefetch._pending[os.path.abspath(bad)][1] == {}  # nothing kept
    with pytest.raises(DecodeError) as early:
        decode.load_linear(bad)
    assert str(early.value) == str(plain.value)


def test_the_pixel_budget_is_checked_before_the_unpack(write_scene, monkeypatch):
    _, img, _ = write_scene()
    monkeypatch.setattr(prefetch, "MAX_PIXELS", 100)
    assert prefetch.start(img)
    assert prefetch.take(img) is None


@pytest.mark.parametrize("argv, started", [
    (["measure", "{img}", "--regions", "{side}"], True),
    (["measure", "--json", "{img}", "--auto"], True),
    (["solve", "--ratio", "5"], False),
    (["batch", "{img}", "-o", "r.csv"], False),
    (["measure", "{img}", "--vignetting", "flat", "--flat", "{img2}"], False),  # which one?
    (["measure", "missing.dng", "--auto"], False),
    (["measure", "{side}", "--auto"], False),
    ([], False),
])
def test_start_from_argv_only_for_one_raw_photo_of_measure(write_scene, argv, started):
    _, img, side = write_scene()
    _, img2, _ = write_scene(name="flat.dng")
    argv = [a.format(img=img, side=side, img2=img2) for a in argv]
    assert prefetch.start_from_argv(argv) is started
    assert bool(prefetch._pending) is started


def test_the_command_s_answer_is_the_in_process_answer(write_scene, tmp_path):
    _, img, side = write_scene()
    argv = ["measure", str(img), "--regions", str(side), "--json"]
    proc = subprocess.run([sys.executable, "-m", "estimator", *argv], capture_output=True,
                          text=True, cwd=tmp_path, check=True)
    out = tmp_path / "inproc.json"
    with open(out, "w") as fh:
        assert cli.main(argv, out=fh) == 0
    assert json.loads(proc.stdout) == json.loads(out.read_text())


def test_the_command_reports_a_corrupt_photo_in_one_line(write_scene, tmp_path):
    _, img, side = write_scene()
    bad = tmp_path / "cut.dng"
    bad.write_bytes(open(img, "rb").read()[:5000])
    proc = subprocess.run([sys.executable, "-m", "estimator", "measure", str(bad), "--auto"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "cut.dng" in proc.stderr and "Traceback" not in proc.stderr


def _photos(write_scene, n):
    return [write_scene(synth_spec(seed), name=f"p{seed}.dng")[1] for seed in range(n)]


def synth_spec(seed):
    from estimator.synth import scenes as synth
    return synth.SceneSpec(width=256, height=192, seed=seed)


def test_measure_many_unpacks_the_next_photo_and_gives_the_same_rows(write_scene, monkeypatch):
    from estimator.batch import run as batch
    paths = [str(p) for p in _photos(write_scene, 4)]
    os.remove(paths[2][:-4] + ".json")  # a photo without regions: an error row, no decode
    handed = []
    real_take = prefetch.take

    def spy(path):
        raw = real_take(path)
        handed.append((os.path.basename(path), raw is not None))
        return raw

    monkeypatch.setattr(decode, "take_prefetched", spy)
    rows = list(batch.measure_many(paths))
    assert handed == [("p0.dng", False), ("p1.dng", True), ("p3.dng", True)]
    assert [r["status"] for r in rows] == ["ok", "ok", "error", "ok"]
    alone = [batch.measure_row(p) for p in paths]  # no prefetch: each decoded by itself
    assert rows == alone
    assert not prefetch._pending  # p2's unpack was let go


def test_measure_many_stopped_early_leaves_no_unpack_behind(write_scene):
    from estimator.batch import run as batch
    paths = [str(p) for p in _photos(write_scene, 3)]
    rows = batch.measure_many(paths)
    assert next(rows)["status"] == "ok"
    assert prefetch._pending  # the second photo is being unpacked
    rows.close()
    assert not prefetch._pending


def test_a_rewrite_in_place_with_the_mtime_restored_is_decoded_again(write_scene, tmp_path):
    from estimator.synth import scenes as synth
    _, img, _ = write_scene()
    other = synth.render_scene(synth.SceneSpec(width=256, height=192, seed=42), synth.CameraSpec())
    kept, _ = synth.write_scene(other, tmp_path / "other.dng")
    new = open(kept, "rb").read()
    assert len(new) == os.path.getsize(img)  # the same size, as a re-export gives
    st = os.stat(img)
    assert prefetch.start(img)
    prefetch._pending[os.path.abspath(img)][0].join()
    with open(img, "r+b") as fh:  # the same inode
        fh.write(new)
    os.utime(img, ns=(st.st_atime_ns, st.st_mtime_ns))  # cp -p, rsync -t: mtime restored
    np.testing.assert_array_equal(decode.load_linear(img).counts, decode.load_linear(kept).counts)


def test_no_thread_to_be_had_is_no_head_start(write_scene, monkeypatch):
    import threading
    _, img, _ = write_scene()

    def refuse(self):
        raise RuntimeError("can't start new thread")

    monkeypatch.setattr(threading.Thread, "start", refuse)
    assert prefetch.start(img) is False
    assert not prefetch._pending
    assert decode.load_linear(img).counts is not None


def test_closed_standard_streams_keep_the_exit_code(write_scene, tmp_path):
    _, img, side = write_scene()
    base = [sys.executable, "-m", "estimator", "measure", str(img), "--regions", str(side)]
    no_out = subprocess.run(base, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, close_fds=True)
    assert no_out.returncode == 0
    closed_out = subprocess.run(" ".join(f"'{a}'" for a in base) + " >&-", shell=True,
                                stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    assert closed_out.returncode == 2 and closed_out.stderr.count("\n") == 1
    assert "Traceback" not in closed_out.stderr
    closed_err = subprocess.run(" ".join(f"'{a}'" for a in base) + " 2>&-", shell=True,
                                stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    assert closed_err.returncode == 0 and "solid angle" in closed_err.stdout.lower()
