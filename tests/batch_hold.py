"""Run ``sunangle`` with one photo held mid-batch: ``python tests/batch_hold.py HOLD NAME ARGS...``.

The photo whose file name is NAME waits in its measurement while the file HOLD exists
(a test removes it to let the batch go on), so a test can act on a batch that has
written its first rows: interrupt it, start a second run beside it. The hold is in
``measure_photo``, which forked workers inherit (``sunangle batch`` forks them).
Imported, it gives the tests :func:`held_batch`, :func:`wait_for_rows` and :func:`copy_folder`.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

from estimator.batch import run
from estimator.cli.command import main

_real = run.measure_photo


def _held(path, **kw):
    hold, name = sys.argv[1], sys.argv[2]
    if os.path.basename(path) == name:
        while os.path.exists(hold):
            time.sleep(0.02)
    return _real(path, **kw)


def held_batch(args, hold, name="p03.dng"):
    """`sunangle batch ARGS` in a process where photo `name` waits while `hold` exists."""
    Path(hold).write_text("held")
    cmd = [sys.executable, __file__, str(hold), name, "batch"] + [str(a) for a in args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_rows(out, n, timeout=30):
    """Wait until the CSV RESULTS holds n rows (the header not counted)."""
    out = Path(out)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if out.exists() and out.read_text().count("\n") >= 1 + n:
            return
        time.sleep(0.02)
    raise AssertionError(f"{out}: fewer than {n} rows after {timeout} s")


def copy_folder(src, dst):
    """A copy of a folder's files with their mtimes."""
    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.iterdir()):
        (dst / p.name).write_bytes(p.read_bytes())
        os.utime(dst / p.name, ns=(p.stat().st_atime_ns, p.stat().st_mtime_ns))
    return dst


if __name__ == "__main__":
    run.measure_photo = _held
    sys.exit(main(sys.argv[3:]))
