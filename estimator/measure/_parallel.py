"""Two regions at once: numpy releases the GIL in its array loops, so a second thread
halves the time of a region pass on two cores."""

from __future__ import annotations

import threading

import numpy as np

__all__ = ["both"]


def both(fn, a, b):
    """``(fn(a), fn(b))`` with ``fn(a)`` in a second thread; its exception is re-raised here.

    The second thread computes under the caller's numpy error state (``np.errstate``).

    A plain thread, not concurrent.futures: that import costs 7 ms of a measurement.
    """
    done = {}
    errors = np.geterr()  # numpy's error state is per thread (a context variable)

    def first():
        try:
            with np.errstate(**errors):
                done["value"] = fn(a)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            done["error"] = exc

    worker = threading.Thread(target=first, name="region", daemon=True)
    worker.start()
    try:
        second = fn(b)
    finally:
        worker.join()
    if "error" in done:
        raise done["error"]
    return done["value"], second
