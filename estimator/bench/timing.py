"""Time what a user waits for: whole processes, interleaved with a bare LibRaw decode process.

The machine this runs on is shared and noisy, so every command is run in
alternation with the bare decode (``rawpy.imread(f).raw_image_visible.copy()``
in a fresh interpreter) and the median of the pairwise ratios is reported, with
each process's peak resident memory (from ``wait4``).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time

__all__ = ["bare_decode_command", "sunangle_command", "run_process", "run_process_usage",
           "interleaved", "in_process_loop", "in_process_series"]


def bare_decode_command(path, python=None):
    """argv of a process that only decodes `path` with LibRaw and copies the mosaic out."""
    code = f"import rawpy; r = rawpy.imread({os.fspath(path)!r}); x = r.raw_image_visible.copy()"
    return [python or sys.executable, "-c", code]


def sunangle_command(*args, python=None):
    """argv of ``sunangle ARGS`` as a user runs it (the installed entry module)."""
    return [python or sys.executable, "-m", "estimator", *map(str, args)]


#: Runs one command and reports its wall time and peak RSS. A small launcher process
#: starts it: Linux carries a parent's resident size into a forked child's peak across
#: exec, so a child of a big process (pytest, the bench) would report the parent's size.
_LAUNCHER = """
import json, os, subprocess, sys, time
argv = json.loads(sys.argv[1])
t0 = time.perf_counter()
p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
err = p.stderr.read()
_, status, usage = os.wait4(p.pid, 0)
dt = time.perf_counter() - t0
print(json.dumps([dt, usage.ru_maxrss / 1024.0, os.waitstatus_to_exitcode(status),
                  err.decode("utf-8", "replace")[-2000:], usage.ru_utime + usage.ru_stime]))
"""


def run_process(argv):
    """Run argv; return (wall seconds, peak RSS [MiB]). Raises CalledProcessError on failure."""
    seconds, rss_mib, _ = run_process_usage(argv)
    return seconds, rss_mib


def run_process_usage(argv):
    """Run argv; return (wall seconds, peak RSS [MiB], CPU seconds: user + system).

    The CPU time is the work the process did, whatever else the machine runs; on a
    shared machine it moves much less than the wall time.
    """
    out = subprocess.run([sys.executable, "-S", "-c", _LAUNCHER, json.dumps(list(map(str, argv)))],
                         capture_output=True, text=True, check=True)
    seconds, rss_mib, code, err, cpu = json.loads(out.stdout)
    if code:
        raise subprocess.CalledProcessError(code, argv, stderr=err)
    return seconds, rss_mib, cpu  # Linux reports ru_maxrss in KiB


def interleaved(cases, bare, repeats=5):
    """Each case against the bare decode process, alternating; medians of `repeats` pairs.

    Parameters
    ----------
    cases : dict of str -> argv
    bare : argv
        The reference process (:func:`bare_decode_command`).

    Returns
    -------
    list of dict
        ``what, seconds, bare_seconds, relative_to_bare_decode, peak_rss_mib,
        bare_peak_rss_mib, cpu_seconds, bare_cpu_seconds, cpu_relative_to_bare_decode``
        per case; the first pair of each case warms the page cache and is dropped.
    """
    rows = []
    for name, argv in cases.items():
        pairs = []
        for _ in range(repeats + 1):
            a = run_process_usage(argv)
            b = run_process_usage(bare)
            pairs.append((a, b))
        pairs = pairs[1:]
        rows.append({
            "what": name,
            "seconds": statistics.median(p[0][0] for p in pairs),
            "bare_seconds": statistics.median(p[1][0] for p in pairs),
            "relative_to_bare_decode": statistics.median(p[0][0] / p[1][0] for p in pairs),
            "peak_rss_mib": statistics.median(p[0][1] for p in pairs),
            "bare_peak_rss_mib": statistics.median(p[1][1] for p in pairs),
            "cpu_seconds": statistics.median(p[0][2] for p in pairs),
            "bare_cpu_seconds": statistics.median(p[1][2] for p in pairs),
            "cpu_relative_to_bare_decode": statistics.median(p[0][2] / max(p[1][2], 1e-9)
                                                             for p in pairs),
        })
    return rows


def in_process_loop(paths, measure, decode):
    """Per-photo time of `measure(path)` in one warm process against `decode(path)`.

    Both run over all `paths` once to warm up, then alternate photo by photo.

    Returns
    -------
    dict
        ``photos, measure_seconds, decode_seconds, relative`` (medians per photo
        after the first).
    """
    measure(paths[0])
    decode(paths[0])
    tm, td = [], []
    for p in paths:
        t0 = time.perf_counter()
        measure(p)
        t1 = time.perf_counter()
        decode(p)
        t2 = time.perf_counter()
        tm.append(t1 - t0)
        td.append(t2 - t1)
    return {"photos": len(paths), "measure_seconds": statistics.median(tm[1:] or tm),
            "decode_seconds": statistics.median(td[1:] or td),
            "relative": statistics.median(a / b for a, b in zip(tm[1:] or tm, td[1:] or td))}


def in_process_series(paths, run, decode, repeats=3):
    """Time of `run(paths)` (all photos, e.g. through measure_many) in one warm process
    against the sum of `decode(path)` over them, alternating; medians of `repeats`.

    Returns
    -------
    dict
        ``photos, series_seconds, decodes_seconds`` (per photo) and ``series_relative``.
    """
    run(paths[:1])
    decode(paths[0])
    ts, td = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(paths)
        t1 = time.perf_counter()
        for p in paths:
            decode(p)
        t2 = time.perf_counter()
        ts.append(t1 - t0)
        td.append(t2 - t1)
    n = len(paths)
    return {"photos": n, "series_seconds": statistics.median(ts) / n,
            "decodes_seconds": statistics.median(td) / n,
            "series_relative": statistics.median(a / b for a, b in zip(ts, td))}
