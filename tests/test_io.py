"""Output files: exclusive creation, symlinks, sets that appear whole or not at all,
cleanup on errors and signals, and many processes racing for one path."""

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from estimator.errors import Interrupted, OutputExistsError
from estimator.io import atomic as _io


def _leftovers(folder):
    """Temporary files or folders the writer left behind."""
    return [p for p in os.listdir(folder) if p.startswith(".")]


# ------------------------------------------------------------- single files
def test_atomic_path_writes_and_refuses_to_overwrite(tmp_path):
    target = tmp_path / "a.txt"
    _io.write_text(target, "one")
    assert target.read_text() == "one"
    with pytest.raises(OutputExistsError, match="--force"):
        _io.write_text(target, "two")
    assert target.read_text() == "one"
    _io.write_text(target, "three", force=True)
    assert target.read_text() == "three" and _leftovers(tmp_path) == []


def test_file_gets_normal_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        _io.write_text(tmp_path / "p.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "p.txt").stat().st_mode & 0o777 == 0o644


def test_error_inside_leaves_nothing(tmp_path):
    with pytest.raises(ZeroDivisionError):
        with _io.atomic_path(tmp_path / "e.bin") as tmp:
            with open(tmp, "wb") as f:
                f.write(b"half")
            1 / 0
    assert os.listdir(tmp_path) == []


def test_ctrl_c_inside_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with _io.atomic_path(tmp_path / "k.bin") as tmp:
            open(tmp, "wb").close()
            raise KeyboardInterrupt
    assert os.listdir(tmp_path) == []


def test_file_created_meanwhile_is_not_replaced(tmp_path):
    """The check before the work passes, someone else writes the path, we must not replace it."""
    target = tmp_path / "race.txt"
    with pytest.raises(OutputExistsError, match="already exists"):
        with _io.atomic_path(target) as tmp:
            with open(tmp, "w") as f:
                f.write("ours")
            target.write_text("theirs")
    assert target.read_text() == "theirs" and _leftovers(tmp_path) == []


@pytest.mark.parametrize("dangling", [False, True])
def test_symlink_refused_without_force(tmp_path, dangling):
    real = tmp_path / "real.txt"
    if not dangling:
        real.write_text("keep me")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with pytest.raises(OutputExistsError, match="symbolic link"):
        _io.write_text(link, "new")
    assert link.is_symlink() and (dangling or real.read_text() == "keep me")
    assert not dangling or not real.exists()
    # with force the link itself is replaced, never the file it points to
    _io.write_text(link, "new", force=True)
    assert not link.is_symlink() and link.read_text() == "new"
    assert (not real.exists()) if dangling else real.read_text() == "keep me"


def test_check_output_messages(tmp_path, monkeypatch):
    with pytest.raises(OutputExistsError, match="is a folder"):
        _io.check_output([tmp_path], force=True)
    with pytest.raises(OutputExistsError, match="does not exist"):
        _io.check_output([tmp_path / "a" / "b" / "c.txt"])
    with pytest.raises(OutputExistsError, match=r"must end in one of \.png, \.pdf"):
        _io.check_output([tmp_path / "r.jpg"], extensions=(".png", ".pdf"), what="report")
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputExistsError, match="not a folder"):
        _io.check_output([tmp_path / "file" / "y.txt"])
    with pytest.raises(OutputExistsError, match="not a folder"):
        _io.check_output([tmp_path / "file" / "x" / "y.txt"], new_folder=True)
    with pytest.raises(OutputExistsError, match="does not exist"):  # only sets make folders
        _io.check_output([tmp_path / "new" / "x.txt"])
    _io.check_output([tmp_path / "new" / "x.txt"], new_folder=True)
    # a folder that is not writable is named as such, not by a temporary file in it
    monkeypatch.setattr(os, "access", lambda p, mode: os.fspath(p) != str(tmp_path))
    with pytest.raises(OutputExistsError, match=f"folder {tmp_path} is not writable"):
        _io.check_output([tmp_path / "x.txt"])
    with pytest.raises(OutputExistsError, match="cannot create folder"):
        _io.check_output([tmp_path / "new" / "x.txt"], new_folder=True)


def test_filesystem_without_hard_links(tmp_path, monkeypatch):
    def no_link(a, b):
        raise OSError(1, "Operation not permitted")
    monkeypatch.setattr(os, "link", no_link)
    _io.write_text(tmp_path / "n.txt", "fine")
    assert (tmp_path / "n.txt").read_text() == "fine"
    with pytest.raises(OutputExistsError):
        _io.write_text(tmp_path / "n.txt", "again")
    assert (tmp_path / "n.txt").read_text() == "fine" and _leftovers(tmp_path) == []


# --------------------------------------------------------------------- sets
def _write_set(tmp_path, names, fail_at=None, force=False):
    with _io.atomic_set([tmp_path / n for n in names], force) as tmps:
        for i, t in enumerate(tmps):
            if i == fail_at:
                raise OSError(28, "No space left on device")
            with open(t, "w") as f:
                f.write(f"file {i}")


def test_set_appears_whole(tmp_path):
    _write_set(tmp_path, ["a.csv", "b.png", "c.md"])
    assert sorted(os.listdir(tmp_path)) == ["a.csv", "b.png", "c.md"]
    assert (tmp_path / "b.png").read_text() == "file 1"


def test_set_failing_half_way_leaves_nothing(tmp_path):
    with pytest.raises(OSError, match="No space"):
        _write_set(tmp_path, ["a.csv", "b.png", "c.md"], fail_at=2)
    assert os.listdir(tmp_path) == []


def test_set_takes_back_what_it_placed_when_one_file_exists(tmp_path):
    (tmp_path / "c.md").write_text("mine")
    with pytest.raises(OutputExistsError):
        _write_set(tmp_path, ["a.csv", "b.png", "c.md"])
    assert sorted(os.listdir(tmp_path)) == ["c.md"] and (tmp_path / "c.md").read_text() == "mine"


def test_set_file_appearing_meanwhile_takes_back_the_others(tmp_path):
    names = ["a.csv", "b.png", "c.md"]
    with pytest.raises(OutputExistsError):
        with _io.atomic_set([tmp_path / n for n in names]) as tmps:
            for t in tmps:
                open(t, "w").close()
            (tmp_path / "b.png").write_text("theirs")
    assert sorted(os.listdir(tmp_path)) == ["b.png"] and (tmp_path / "b.png").read_text() == "theirs"


def test_set_into_a_new_folder_is_one_rename(tmp_path):
    out = tmp_path / "bench_out"
    _write_set(out, ["a.csv", "b.md"])
    assert sorted(os.listdir(out)) == ["a.csv", "b.md"] and os.listdir(tmp_path) == ["bench_out"]
    with pytest.raises(OSError):
        _write_set(tmp_path / "other", ["a.csv", "b.md"], fail_at=1)
    assert os.listdir(tmp_path) == ["bench_out"]  # no folder, no temporary folder


def test_set_with_force_replaces(tmp_path):
    (tmp_path / "a.csv").write_text("old")
    _write_set(tmp_path, ["a.csv", "b.md"], force=True)
    assert (tmp_path / "a.csv").read_text() == "file 0" and _leftovers(tmp_path) == []


def test_set_must_write_every_file(tmp_path):
    with pytest.raises(RuntimeError, match="not written"):
        with _io.atomic_set([tmp_path / "a", tmp_path / "b"]) as tmps:
            open(tmps[0], "w").close()
    assert os.listdir(tmp_path) == []


def test_signal_while_placing_is_held_back(tmp_path, monkeypatch):
    """Ctrl-C arriving while the files are placed is taken after all of them are in place."""
    real_place = _io._place
    calls = []

    def place_and_interrupt(tmp, path, force):
        real_place(tmp, path, force)
        calls.append(path)
        if len(calls) == 1:
            signal.raise_signal(signal.SIGINT)

    monkeypatch.setattr(_io, "_place", place_and_interrupt)
    with pytest.raises(KeyboardInterrupt):
        _write_set(tmp_path, ["a.csv", "b.png", "c.md"])
    assert sorted(os.listdir(tmp_path)) == ["a.csv", "b.png", "c.md"]


def test_interruptible_turns_sigterm_into_an_exception():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(Interrupted) as info:
        with _io.interruptible():
            signal.raise_signal(signal.SIGTERM)
    assert info.value.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) == before


# ------------------------------------------------------- processes and races
_SET_WRITER = textwrap.dedent("""
    import os, sys, time
    from estimator.io import atomic as _io
    folder, tag, delay = sys.argv[1], sys.argv[2], float(sys.argv[3])
    try:
        with _io.atomic_set([os.path.join(folder, n) for n in ("img.dat", "img.json")]) as tmps:
            for t in tmps:
                with open(t, "w") as f:
                    f.write(tag * 1000)
                time.sleep(delay)
    except Exception as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
""")


def test_parallel_writers_of_one_set_exactly_one_wins(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    procs = [subprocess.Popen([sys.executable, "-c", _SET_WRITER, str(out), tag, "0.05"],
                              stderr=subprocess.PIPE, text=True) for tag in "ABCDEF"]
    results = [(p.wait(timeout=60), p.stderr.read()) for p in procs]
    assert sorted(code for code, _ in results) == [0] + [2] * 5
    for code, err in results:
        assert code == 0 or (len(err.strip().splitlines()) == 1 and "already exists" in err)
    # the survivor is one run's pair, not a mix
    a, b = (out / "img.dat").read_text(), (out / "img.json").read_text()
    assert a == b and len(set(a)) == 1 and sorted(os.listdir(out)) == ["img.dat", "img.json"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_while_writing_a_set_leaves_nothing(tmp_path, sig):
    out = tmp_path / "out"
    out.mkdir()
    p = subprocess.Popen([sys.executable, "-c", _SET_WRITER, str(out), "A", "30"],
                         stderr=subprocess.PIPE, text=True)
    # wait until the first temporary file exists, then interrupt
    for _ in range(600):
        tmps = [d for d in os.listdir(out) if d.startswith(".")]
        if tmps and os.listdir(out / tmps[0]):
            break
        p.poll()
        assert p.returncode is None
        import time
        time.sleep(0.05)
    p.send_signal(sig)
    code = p.wait(timeout=60)
    assert code != 0 and os.listdir(out) == []


def test_full_disk_leaves_no_part_of_a_set(tmp_path):
    """A file-size limit stands in for a full disk: the second file cannot be written."""
    script = textwrap.dedent("""
        import os, resource, signal, sys
        from estimator.io import atomic as _io
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (10000, 10000))
        folder = sys.argv[1]
        try:
            with _io.atomic_set([os.path.join(folder, n) for n in ("small.txt", "big.txt")]) as t:
                open(t[0], "w").write("x" * 100)
                open(t[1], "w").write("x" * 100000)
        except OSError as exc:
            print(exc.strerror, file=sys.stderr)
            sys.exit(2)
    """)
    p = subprocess.run([sys.executable, "-c", script, str(tmp_path)], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 2 and "too large" in p.stderr.lower()
    assert os.listdir(tmp_path) == []
