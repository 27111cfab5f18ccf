"""Worker processes of ``sunangle batch``: the local pool behind ``measure_many(workers=N)``.

Workers start with ``spawn`` (LibRaw handles do not survive ``fork``), with one
BLAS/OpenMP thread each, and reuse their imports across photos. Each is sent two
photos ahead (:data:`LOOKAHEAD`), so it unpacks the next one in a thread while it
measures the current one (:mod:`estimator.io.prefetch`). A worker that dies with two
photos in flight cannot say which one killed it: both go back to the queue as
suspects, each measured alone by a fresh worker, so a crash still costs exactly its
own photo an error row.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
from multiprocessing.connection import wait as _wait_ready

from ..errors import BatchInputError
from ..io import prefetch
from .results import blank_row

__all__ = ["run_local", "keep_freed_memory", "LOOKAHEAD"]

#: Photos a worker holds at once: the one it measures and the next, unpacking.
LOOKAHEAD = 2
#: How long a worker waits for its next photo before measuring without one. [s]
NEXT_WAIT_S = 0.05


def keep_freed_memory():
    """Let glibc's malloc keep freed big buffers for the next photo (Linux only).

    Each 24 MP photo allocates buffers of ~50 MB (LibRaw's raw data, the
    normalised values); above glibc's mmap threshold (32 MB at most) each one
    is a fresh mapping that the kernel zero-fills page by page, about 25 ms a
    photo. With the thresholds raised the memory of one photo is reused for the
    next. For the command's process and its workers only: a library user's
    process keeps its own allocator settings. Returns True when applied.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    m_trim_threshold, m_mmap_threshold, limit = -1, -3, 1 << 30
    return bool(mallopt(m_mmap_threshold, limit)) and bool(mallopt(m_trim_threshold, limit))


def _worker_main(conn, options, measure):
    """A worker process: measure the paths it is sent, in order, until it is sent None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    keep_freed_memory()
    conn.send("ready")  # the imports worked: from now on a death is a photo's
    ahead = collections.deque()
    while True:
        try:
            if not ahead:
                ahead.append(conn.recv())
            path = ahead.popleft()
            if path is None:
                return
            if not ahead and conn.poll(NEXT_WAIT_S):  # the next photo, sent meanwhile
                ahead.append(conn.recv())
        except (EOFError, OSError):
            return
        if ahead and ahead[0] is not None:
            prefetch.start(ahead[0])  # its unpack runs while this one is measured
        row = measure(path, options)
        prefetch.discard(path)
        conn.send(row)


@contextlib.contextmanager
def _one_thread_per_worker():
    """Spawned workers inherit the environment: no BLAS thread pool in each of them."""
    names = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
    old = {k: os.environ.get(k) for k in names}
    for k in names:
        os.environ.setdefault(k, "1")
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)


def run_local(paths, options, workers, measure):
    """Rows of ``measure(path, options)`` from `workers` spawned processes, as they finish."""
    ctx = multiprocessing.get_context("spawn")
    todo = collections.deque((p, False) for p in paths)  # (path, suspect)
    busy = {}  # connection -> [process, [(path, suspect) in flight], started, closing]
    leaving = []  # retired workers, exiting

    def start():
        here, there = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(there, options, measure), daemon=True,
                           name="sunangle-batch-worker")
        with _one_thread_per_worker():
            proc.start()
        there.close()
        busy[here] = [proc, [], False, False]
        feed(here)

    def feed(conn):
        slot = busy[conn]
        flight = slot[1]
        # up to LOOKAHEAD photos; a suspect only to an idle worker, and alone
        while (not slot[3] and todo and len(flight) < LOOKAHEAD
               and not any(s for _, s in flight) and not (todo[0][1] and flight)):
            flight.append(todo.popleft())
            with contextlib.suppress(OSError):
                conn.send(flight[-1][0])
        if not todo and not slot[3]:  # nothing left: "stop" is its next photo, at once
            slot[3] = True
            with contextlib.suppress(OSError):
                conn.send(None)
        if slot[3] and not flight:
            retire(conn)

    def retire(conn):  # (joined at the end: an exiting worker's teardown takes ~40 ms)
        leaving.append(busy.pop(conn)[0])
        conn.close()

    def died(conn):
        proc, flight, started, _ = busy[conn]
        retire(conn)
        if not started:
            raise BatchInputError(
                f"a worker process could not start (exit code {proc.exitcode}); spawn needs "
                "an importable main module (not a script read from stdin): run from a file, "
                "or use --workers 1")
        rows = []
        if len(flight) == 1:
            rows.append(blank_row(flight[0][0], error=_died(flight[0][0], proc.exitcode)))
        else:  # which of them? each again, alone
            todo.extendleft((p, True) for p, _ in reversed(flight))
        if todo:
            start()
        for other in list(busy):  # idle workers waiting for a suspect to be free
            if other in busy and not busy[other][1] and not busy[other][3]:
                feed(other)
        return rows

    try:
        for _ in range(workers):
            start()
        while busy:
            sentinels = {slot[0].sentinel: conn for conn, slot in busy.items()}
            for ready in _wait_ready(list(busy) + list(sentinels)):
                conn = sentinels.get(ready, ready)
                if conn not in busy:
                    continue
                row = None
                with contextlib.suppress(EOFError, OSError):
                    if conn.poll():
                        row = conn.recv()
                if row == "ready":
                    busy[conn][2] = True
                elif row is not None:
                    busy[conn][1].pop(0)
                    feed(conn)  # the next photo first: the worker never waits for the writer
                    yield row
                elif not busy[conn][0].is_alive():  # died without an answer
                    yield from died(conn)
    finally:
        for conn, (proc, *_) in list(busy.items()):
            proc.kill()
            proc.join(timeout=5)
            conn.close()
        for proc in leaving:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)


def _died(path, code):
    how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
    return (f"{path}: the worker measuring this photo died ({how}); the file may crash the "
            "decoder: check it with sunangle measure")
