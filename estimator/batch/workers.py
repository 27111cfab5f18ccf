"""Worker processes of ``sunangle batch``: the local pool behind ``measure_many(workers=N)``.

Each worker is sent two photos ahead (:data:`LOOKAHEAD`), so it unpacks the next
one in a thread while it measures the current one (:mod:`estimator.io.prefetch`):
one worker keeps two cores busy. A worker that dies with two photos in flight
cannot say which one killed it: both go back to the queue as suspects, each
measured alone by a fresh worker, so a crash still costs exactly its own photo an
error row. A photo still being measured after its time limit (:func:`photo_limit_s`:
the decoder hangs on it) becomes an error row naming the limit; its worker is
killed and replaced, the photo behind it is sent to the next worker.

Workers start with ``spawn`` (LibRaw handles do not survive ``fork``), with one
BLAS/OpenMP thread each, and reuse their imports across photos. The command's own
process never decodes, so there (``fork=True``) a worker is forked instead while
the process has one Python thread and has not loaded LibRaw (rawpy): no import of its
own (0.3-0.5 s on the machines here, a sixth of a 20-photo batch of 24 MP photos) and
no OpenMP pool or LibRaw handle to inherit.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
import warnings
import weakref
from multiprocessing.connection import wait as _wait_ready

from ..errors import EstimatorError
from ..io import prefetch
from .results import blank_row

__all__ = ["LOOKAHEAD", "START_RETRIES", "keep_freed_memory", "photo_limit_s", "run_local"]

#: Photos a worker holds at once: the one it measures and the next, unpacking.
LOOKAHEAD = 2
#: How long a worker waits for its next photo before measuring without one. [s]
NEXT_WAIT_S = 0.05
#: The default time limit of one photo: a base plus a time per MB of file. A 24 MP DNG
#: (48 MB) takes 0.1-0.3 s here (1 s on a loaded machine, 3 s with --method fit or
#: --auto); its limit, 68 s, is 20x the slowest of those. [s], [s/MB]
LIMIT_BASE_S, LIMIT_PER_MB_S = 20.0, 1.0
#: Replacement workers that may die before they are ready, one after another, before
#: the batch stops (each is a process the system killed or could not start).
START_RETRIES = 3


def photo_limit_s(path, limit=None):
    """The time limit of one photo: `limit` when given, else from its size (see above)."""
    if limit is not None:
        return float(limit)
    try:
        size = os.stat(path).st_size
    except OSError:
        size = 0
    return LIMIT_BASE_S + LIMIT_PER_MB_S * size / 1e6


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
    for sig in (signal.SIGTERM, signal.SIGHUP):  # a forked worker has the parent's handler
        signal.signal(sig, signal.SIG_DFL)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="rawpy")  # its fork note
    keep_freed_memory()
    try:
        conn.send("ready")  # the imports worked: from now on a death is a photo's
        _serve(conn, options, measure)
    except (EOFError, OSError):  # the parent is gone or done with it: nothing to report to
        return


def _serve(conn, options, measure):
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


class _Slot:
    """One worker as the parent sees it."""

    def __init__(self, proc, method):
        self.proc, self.method = proc, method
        self.flight = []        # [(path, suspect)] sent, oldest (being measured) first
        self.ready = False      # it said "ready": from now on a death is a photo's
        self.closing = False    # it was sent "stop"
        self.since = None       # when it began the oldest photo in flight [monotonic s]

    def deadline(self, limit):
        if not (self.ready and self.flight) or self.since is None:
            return None
        return self.since + photo_limit_s(self.flight[0][0], limit)


def error_row(path, message):
    """An error row with the photo's size and mtime (when it can be read): the file is
    named, and which version of it failed."""
    row = blank_row(path, error=message)
    with contextlib.suppress(OSError):
        st = os.stat(path)
        row.update(size=st.st_size, mtime_ns=st.st_mtime_ns)
    return row


def run_local(paths, options, workers, measure, *, limit=None, fork=False):
    """Rows of ``measure(path, options)`` from `workers` processes, as they finish.

    `limit`: each photo's time limit [s] (default: :func:`photo_limit_s` of its size).
    `fork`: fork the workers while this process has one thread (see the module doc).
    """
    pool = _Pool(options, measure, limit, fork)
    try:
        pool.todo.extend((p, False) for p in paths)  # (path, suspect)
        for _ in range(workers):
            pool.start()
        while pool.busy:
            yield from pool.step()
    finally:
        pool.close()


class _Pool:
    """The workers, the photos not sent yet, and what each worker has in flight."""

    def __init__(self, options, measure, limit, fork):
        self.options, self.measure, self.limit = options, measure, limit
        self.fork = fork and sys.platform.startswith("linux")
        self.todo = collections.deque()
        self.busy = {}      # connection -> _Slot
        self.leaving = []   # retired workers, exiting (joined at the end: ~40 ms each)
        self.any_ready = False
        self.failed_starts = 0
        self.starting = None  # the parent's end of the pipe of the worker being started
        ref = weakref.ref(self)
        os.register_at_fork(after_in_child=lambda: _forget_in_child(ref))

    def start(self):
        # fork only a process with one thread that never loaded LibRaw (its OpenMP pool and
        # handles do not survive a fork): the command's own, not a library caller's after a decode
        safe = threading.active_count() == 1 and "rawpy" not in sys.modules
        method = "fork" if self.fork and safe else "spawn"
        ctx = multiprocessing.get_context(method)
        here, there = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(there, self.options, self.measure),
                           daemon=True, name="sunangle-batch-worker")
        self.starting = here
        with _one_thread_per_worker():
            proc.start()
        self.starting = None
        there.close()
        self.busy[here] = _Slot(proc, method)
        self.feed(here)

    def feed(self, conn):
        slot = self.busy[conn]
        flight, todo = slot.flight, self.todo
        if not flight:  # an idle worker's clock starts with the photo it is sent now
            slot.since = time.monotonic()
        # up to LOOKAHEAD photos; a suspect only to an idle worker, and alone
        while (not slot.closing and todo and len(flight) < LOOKAHEAD
               and not any(s for _, s in flight) and not (todo[0][1] and flight)):
            flight.append(todo.popleft())
            with contextlib.suppress(OSError):
                conn.send(flight[-1][0])
        if not todo and not slot.closing:  # nothing left: "stop" is its next photo, at once
            slot.closing = True
            with contextlib.suppress(OSError):
                conn.send(None)
        if slot.closing and not flight:
            self.retire(conn)

    def retire(self, conn):
        self.leaving.append(self.busy.pop(conn).proc)
        conn.close()

    def step(self):
        """Wait for a row, a death or a photo past its limit; yield the rows it gives."""
        deadlines = [d for s in self.busy.values() if (d := s.deadline(self.limit)) is not None]
        wait_s = max(0.0, min(deadlines) - time.monotonic()) if deadlines else None
        sentinels = {slot.proc.sentinel: conn for conn, slot in self.busy.items()}
        for ready in _wait_ready(list(self.busy) + list(sentinels), timeout=wait_s):
            conn = sentinels.get(ready, ready)
            if conn not in self.busy:
                continue
            slot, row = self.busy[conn], None
            with contextlib.suppress(EOFError, OSError):
                if conn.poll():
                    row = conn.recv()
            if row == "ready":
                slot.ready, slot.since = True, time.monotonic()
                self.any_ready, self.failed_starts = True, 0
            elif row is not None:
                slot.flight.pop(0)
                slot.since = time.monotonic()
                self.feed(conn)  # the next photo first: the worker never waits for the writer
                yield row
            elif not slot.proc.is_alive():  # died without an answer
                yield from self.died(conn)
        now = time.monotonic()
        for conn, slot in list(self.busy.items()):
            d = slot.deadline(self.limit)
            if d is not None and now >= d:
                yield self.timed_out(conn)

    def timed_out(self, conn):
        slot = self.busy[conn]
        (path, _), *behind = slot.flight
        slot.proc.kill()
        slot.proc.join(timeout=5)
        self.retire(conn)
        self.todo.extendleft(reversed(behind))  # not measured yet: as they were
        limit = photo_limit_s(path, self.limit)
        self.replace()
        return error_row(path, f"{path}: not measured within its time limit of {limit:.0f} s "
                         "(--photo-timeout; the default grows with the file's size): the "
                         "decoder may hang on this file; check it with sunangle measure, or "
                         "give a longer --photo-timeout")

    def died(self, conn):
        slot = self.busy[conn]
        self.retire(conn)
        if not slot.ready:
            self.start_failed(slot)
            return []
        if slot.proc.exitcode in _STOPPED:  # stopped from outside (a terminal's hangup, a
            self.todo.extendleft(reversed(slot.flight))  # kill): its photos are not to blame
            self.replace()
            return []
        rows = []
        if len(slot.flight) == 1:
            path = slot.flight[0][0]
            rows.append(error_row(path, _died(path, slot.proc.exitcode)))
        else:  # which of them? each again, alone
            self.todo.extendleft((p, True) for p, _ in reversed(slot.flight))
        self.replace()
        return rows

    def replace(self):
        if self.todo:
            self.start()
        for other in list(self.busy):  # idle workers waiting for a suspect to be free
            slot = self.busy.get(other)
            if slot is not None and not slot.flight and not slot.closing:
                self.feed(other)

    def start_failed(self, slot):
        """A worker died before it was ready: no photo's fault; its photos go back."""
        self.todo.extendleft(reversed(slot.flight))
        how = _how(slot.proc.exitcode)
        self.failed_starts += 1
        if not self.any_ready and slot.method == "spawn" and slot.proc.exitcode == 1:
            raise EstimatorError(
                f"a worker process could not start (it exited with {how} before it was "
                "ready); spawn needs an importable main module (not a script read from "
                "stdin): run from a file, or use --workers 1")
        if self.failed_starts > START_RETRIES:
            raise EstimatorError(
                f"{self.failed_starts} worker processes in a row died while starting ({how}"
                f"{'; SIGKILL: the system may be out of memory' if how == 'signal 9' else ''})"
                "; the photos finished so far are in RESULTS: free memory or use fewer "
                "--workers, then run again with --resume")
        if self.todo:
            self.start()

    def close(self):
        for conn, slot in list(self.busy.items()):
            slot.proc.kill()
            slot.proc.join(timeout=5)
            conn.close()
        for proc in self.leaving:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)


#: Exit codes of a worker stopped by a signal sent to it (or its process group).
_STOPPED = frozenset(-int(sig) for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT))


def _forget_in_child(ref):
    """In a forked worker: close the parent's ends of the workers' pipes, its own included
    (held, they would keep a worker from seeing EOF when the parent dies)."""
    pool = ref()
    if pool is None:
        return
    for conn in [*pool.busy, pool.starting]:
        if conn is not None:
            with contextlib.suppress(OSError):
                conn.close()


def _how(code):
    return f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"


def _died(path, code):
    return (f"{path}: the worker measuring this photo died ({_how(code)}); the file may "
            "crash the decoder: check it with sunangle measure")
