"""The Dask route of ``sunangle batch``: photos measured on an existing distributed cluster.

The address is checked before a client is made (a client given a bad or unreachable
address waits 20 s and leaves its event loop's traceback); rows come back as they
finish, a task the cluster lost is an error row. ``distributed`` is imported on use
(``sunangle[dask]``).
"""

from __future__ import annotations

import contextlib
import re
import socket

from ..errors import BatchInputError
from .results import optional_module
from .workers import error_row, keep_freed_memory

__all__ = ["DASK_SCHEMES", "check_scheduler", "dask_client", "run_dask"]


#: Address schemes a Dask client connects with.
DASK_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")


def check_scheduler(address, timeout_s=3.0):
    """A Dask scheduler address that a client can use: ``scheme://host:port`` with a
    known scheme, and something listening there (a TCP connect within `timeout_s`);
    else BatchInputError, at once (a client given a bad address waits 20 s and leaves
    a traceback from its event loop)."""
    fix = "start one (dask scheduler, dask worker) or drop --scheduler"
    m = re.fullmatch(r"(?:([a-z]+)://)?(\[[0-9a-fA-F:]+\]|[^:/\[\]\s]+):(\d{1,5})", address or "")
    if not m or (m.group(1) or "tcp") not in DASK_SCHEMES or not 0 < int(m.group(3)) < 65536:
        raise BatchInputError(f"--scheduler {address!r}: not a Dask scheduler address; give "
                              f"scheme://host:port ({', '.join(DASK_SCHEMES)}), e.g. "
                              "tcp://127.0.0.1:8786")
    host, port = m.group(2).strip("[]"), int(m.group(3))
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise BatchInputError(f"cannot reach the Dask scheduler at {address} ({why}); "
                              f"{fix}") from None


def dask_client(address, timeout="10s"):
    """A ``distributed.Client`` of the scheduler at `address` (BatchInputError if none)."""
    distributed = optional_module("distributed", "dask")
    check_scheduler(address)
    try:
        return distributed.Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise BatchInputError(f"cannot reach the Dask scheduler at {address} ({exc}); start "
                              "one (dask scheduler, dask worker) or drop --scheduler") from None


def run_dask(paths, options, scheduler, measure):
    """Rows of ``measure(path, options)`` computed on a Dask distributed cluster, streamed
    back as they finish."""
    distributed = optional_module("distributed", "dask")
    own = isinstance(scheduler, str)
    client = dask_client(scheduler) if own else scheduler
    futures = {}
    with contextlib.suppress(Exception):  # a worker that cannot: it measures all the same
        # Dask's nanny sets MALLOC_TRIM_THRESHOLD_=64 kB: each 24 MP photo's ~50 MB buffers
        # would be fresh zero-filled mappings (0.63 against 0.36 s a photo, measured here)
        client.run(keep_freed_memory)
    try:
        with client.as_current():  # the futures find their client without a global default
            batch = client.map(measure, paths, options=options, pure=False)
            futures = dict(zip(batch, paths))
            for fut in distributed.as_completed(batch):
                try:
                    row = fut.result()
                except Exception as exc:  # noqa: BLE001 - the cluster lost it: an error row
                    row = error_row(futures[fut], f"{futures[fut]}: the Dask task failed "
                                    f"({type(exc).__name__}: {exc})")
                fut.release()
                yield row
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for f in futures if not f.done()])
        if own:
            client.close()
