"""Unpack a RAW photo in a background thread while the rest of the program loads.

A ``sunangle measure`` process spends ~50 ms importing the package before it
can decode; LibRaw's unpack (~100 ms for 24 MP) releases the GIL, so the two
can run side by side on two cores. The command's entry module (``__main__``)
starts the unpack of the one RAW file named on its command line, and
:func:`estimator.io.decode.load_linear` takes the unpacked handle instead of
opening the file again. :func:`estimator.batch.run.measure_many` in one process
unpacks the next photo while it measures the current one, the same way.

The prefetch is only a head start: a file it cannot open, or one that
changed on disk since (device, inode, size, mtime or ctime), is decoded again
the usual way, and the usual errors come from there. It reads nothing the
decode would not (the same pixel budget is checked from the header first), and
it imports only ``rawpy``.
"""

from __future__ import annotations

import os
import threading

from ..constants import MAX_PIXELS, RAW_EXTENSIONS

__all__ = ["start", "take", "discard", "start_from_argv"]

#: Commands whose first RAW argument is decoded soon after start-up.
COMMANDS = ("measure",)

_pending = {}  # absolute path -> (thread, result box)


def _identity(path):
    # ctime too: a rewrite in place that restores the mtime (cp -p, rsync -t, tar) moves it
    st = os.stat(path)
    return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns


def _unpack(path, box):
    import rawpy

    try:
        ident = _identity(path)
        raw = rawpy.imread(path)
        try:
            if raw.sizes.raw_width * raw.sizes.raw_height > MAX_PIXELS:
                raise ValueError("over the pixel budget")  # the decode says so, properly
            raw.raw_image_visible  # noqa: B018 - the unpack, with the GIL released
        except BaseException:
            raw.close()
            raise
        box["raw"], box["identity"] = raw, ident
    except Exception:  # noqa: BLE001 - the decode reopens the file and reports the error
        pass


def start(path):
    """Begin unpacking the RAW file `path` in a daemon thread; True if started.

    Nothing happens for a name without a RAW extension or a path that is not a file.
    """
    path = os.path.abspath(os.fspath(path))
    if (os.path.splitext(path)[1].lower() not in RAW_EXTENSIONS or not os.path.isfile(path)
            or path in _pending):
        return False
    import rawpy  # noqa: F401 - imported here, not in the thread: no import-lock wait

    box = {}
    thread = threading.Thread(target=_unpack, args=(path, box), name="raw-prefetch",
                              daemon=True)
    try:
        thread.start()
    except RuntimeError:  # no thread to be had (a process or memory limit): no head start
        return False
    _pending[path] = (thread, box)
    return True


def take(path):
    """The unpacked ``rawpy.RawPy`` of `path` if :func:`start` prefetched it, else None.

    Waits for the unpack to finish. Each prefetch is handed out once; None when it
    failed or the file changed since it was read (device, inode, size, mtime, ctime).
    """
    entry = _pending.pop(os.path.abspath(os.fspath(path)), None)
    if entry is None:
        return None
    thread, box = entry
    thread.join()
    raw = box.get("raw")
    if raw is None:
        return None
    try:
        same = _identity(path) == box["identity"]
    except OSError:
        same = False
    if not same:
        raw.close()
        return None
    return raw


def discard(path):
    """Drop a prefetch that will not be used (waits for its unpack, then closes it)."""
    raw = take(path)
    if raw is not None:
        raw.close()


def start_from_argv(argv):
    """Prefetch the photo of a command line such as ``measure photo.dng --regions r.json``.

    Only for :data:`COMMANDS`, and only when exactly one argument names an existing
    RAW file (a flat frame beside the photo would make the guess ambiguous).
    """
    if not argv or argv[0] not in COMMANDS:
        return False
    names = [a for a in argv[1:] if not a.startswith("-")
             and os.path.splitext(a)[1].lower() in RAW_EXTENSIONS and os.path.isfile(a)]
    return len(names) == 1 and start(names[0])
