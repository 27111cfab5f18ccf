"""Outputs: files whole or not at all and never over a user's file without force; strict
JSON text; standard streams that fail quietly.

One rule for every file the package writes:

- checked first (:func:`check_output`): the folder exists and is writable, the
  extension is known, nothing is there (a symbolic link, even a dangling one,
  counts as something) unless ``force``;
- written to a temporary file in the target's folder and placed with
  ``os.link``, which fails when the path exists (no check-then-replace: of
  several runs writing one path exactly one wins), or ``os.replace`` with force;
- a set of files (:func:`atomic_set`) is built in a temporary folder beside
  the targets and placed together, with SIGINT and SIGTERM held back while it
  is placed; when one file cannot be placed, those already placed are removed;
- temporary files and folders are removed on any error, on Ctrl-C and on
  SIGTERM/SIGHUP (:func:`interruptible` turns those into an exception).

A full disk fails while the temporary files are written, before anything is
placed. Placing needs no space (links and renames), so only a power loss or
SIGKILL during the placing of a set can leave part of it; with ``force`` an
interrupted set may mix old and new files.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import signal
import sys
import threading

try:
    import fcntl
except ImportError:  # not POSIX: placing sets is then not serialised between processes
    fcntl = None

from ..errors import Interrupted, OutputExistsError

__all__ = ["check_output", "check_writable", "atomic_path", "atomic_set", "interruptible",
           "write_bytes", "write_text", "strict_json", "silence_stdout", "quiet_native_stderr"]

#: errno values of file systems without hard links (FAT, some network and FUSE mounts).
_NO_LINKS = {errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK, errno.EXDEV,
             errno.ENOSYS}


# ------------------------------------------------------------------ checks
def check_output(paths, force=False, extensions=None, what="output", new_folder=False):
    """Refuse, before any work, outputs that cannot or must not be written.

    Parameters
    ----------
    paths : iterable of str or os.PathLike
        Files to be written; their folder must exist.
    force : bool
        Allow replacing existing files and symbolic links.
    extensions : iterable of str, optional
        Allowed extensions, lower case with the dot.
    what : str
        What the file is, for the messages.
    new_folder : bool
        Their folder may be missing if its parent exists (:func:`atomic_set`
        creates it when it places the set).

    Raises
    ------
    OutputExistsError
    """
    for p in paths:
        p = os.fspath(p)
        if extensions is not None:
            ext = os.path.splitext(p)[1].lower()
            if ext not in extensions:
                raise OutputExistsError(f"{p}: {what} must end in one of {', '.join(extensions)}")
        if os.path.isdir(p) and not os.path.islink(p):
            raise OutputExistsError(f"{p}: is a folder; give a file name")
        if os.path.islink(p) and not force:
            raise OutputExistsError(f"{p}: is a symbolic link; remove it or pass --force to "
                                    "replace the link (not the file it points to)")
        if os.path.lexists(p) and not force:
            raise OutputExistsError(f"{p}: already exists; pass --force to overwrite it")
        _check_folder(os.path.dirname(os.path.abspath(p)), p, new_folder)


def _check_folder(folder, path, new_folder):
    if os.path.isdir(folder):
        if not os.access(folder, os.W_OK | os.X_OK):
            raise OutputExistsError(f"{path}: folder {folder} is not writable; choose another "
                                    "folder or fix its permissions")
        return
    parent = os.path.dirname(folder) if new_folder else folder
    for f in (folder, parent):
        if os.path.lexists(f) and not os.path.isdir(f):
            raise OutputExistsError(f"{path}: {f} is not a folder")
    if not os.path.isdir(parent):
        raise OutputExistsError(f"{path}: folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputExistsError(f"{path}: cannot create folder {folder}: {parent} is not "
                                "writable; choose another folder or fix its permissions")


#: The name this check had before output sets existed.
check_writable = check_output


# ----------------------------------------------------------------- signals
@contextlib.contextmanager
def interruptible():
    """Turn SIGTERM and SIGHUP into :class:`Interrupted` so ``finally`` blocks run.

    Handlers the program set itself (or signals it ignores) are left alone;
    the previous handlers are restored on exit. Outside the main thread this
    does nothing (Python runs signal handlers there only).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(sig) == signal.SIG_DFL:
            old[sig] = signal.signal(sig, _raise_interrupted)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


@contextlib.contextmanager
def _signals_held():
    """Hold SIGINT/SIGTERM/SIGHUP back (recorded, then re-raised) while files are placed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got = []
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        handler = signal.getsignal(sig)
        if handler not in (signal.SIG_IGN, None):
            old[sig] = signal.signal(sig, lambda s, f: got.append(s))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        if got:
            signal.raise_signal(got[0])


# ----------------------------------------------------------------- placing
def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _place(tmp, path, force):
    """Move the finished file `tmp` to `path`: exclusively, or replacing with force."""
    if force:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputExistsError(f"{path}: already exists (another run wrote it meanwhile?); "
                                "pass --force to overwrite it") from None
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise
        _place_without_links(tmp, path)
        return
    os.unlink(tmp)


def _place_without_links(tmp, path):
    """No hard links here: reserve the name exclusively, then rename over the reservation."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:
        raise OutputExistsError(f"{path}: already exists; pass --force to overwrite it") from None
    os.close(fd)
    os.replace(tmp, path)


@contextlib.contextmanager
def _folder_lock(folder):
    """Serialise the placing of sets in one folder between processes (best effort)."""
    try:
        fd = os.open(folder, os.O_RDONLY) if fcntl is not None else None
    except OSError:
        fd = None
    if fd is None:
        yield
        return
    try:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path, force=False):
    """Yield a temporary path beside `path`; place it at `path` only on success.

    Without `force` the file is placed with ``os.link``, so it never replaces
    anything, also when another process created `path` meanwhile
    (:class:`OutputExistsError`). The temporary file is removed on any error,
    Ctrl-C or SIGTERM.
    """
    path = os.fspath(path)
    check_output([path], force)
    directory = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    with interruptible():
        import tempfile  # lazy, as below: 2 ms of every command's start-up

        fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".tmp{ext}", dir=directory)
        os.close(fd)
        try:
            yield tmp
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600: give the file normal rights
            with _signals_held():
                _place(tmp, path, force)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)


@contextlib.contextmanager
def atomic_set(paths, force=False):
    """Yield temporary paths for a set of files that appear all together or not at all.

    The files are written into a temporary folder beside the targets (inside
    their folder, or beside it when the folder does not exist yet) and placed
    when the block ends without error: a missing folder by one rename of the
    temporary folder, otherwise file by file with ``os.link``, taking back the
    files already placed if one cannot be. Every yielded path must have been
    written by then.

    Parameters
    ----------
    paths : sequence of str or os.PathLike
        The targets, all in one folder.
    force : bool
        Replace existing files.

    Yields
    ------
    list of str
        One temporary path per target, with the target's file name.
    """
    paths = [os.path.abspath(os.fspath(p)) for p in paths]
    folders = {os.path.dirname(p) for p in paths}
    if len(folders) != 1 or len(set(paths)) != len(paths):
        raise ValueError("atomic_set needs distinct files in one folder")
    folder = folders.pop()
    check_output(paths, force, new_folder=True)
    new_folder = not os.path.isdir(folder)
    with interruptible():
        import shutil  # lazy: most commands write no file set
        import tempfile

        if new_folder:
            parent, name = os.path.split(folder)
            tmpdir = tempfile.mkdtemp(prefix=f".{name}.", suffix=".tmp", dir=parent)
        else:
            tmpdir = tempfile.mkdtemp(prefix=".sunangle-", suffix=".tmp", dir=folder)
        try:
            tmps = [os.path.join(tmpdir, os.path.basename(p)) for p in paths]
            yield tmps
            missing = [t for t in tmps if not os.path.isfile(t)]
            if missing:
                raise RuntimeError(f"atomic_set: {missing[0]} was not written")
            with _signals_held():
                if new_folder:
                    _place_folder(tmpdir, folder)
                else:
                    _place_all(list(zip(tmps, paths)), folder, force)
        finally:
            shutil.rmtree(tmpdir, ignore_errors=True)


def _place_folder(tmpdir, folder):
    os.chmod(tmpdir, 0o777 & ~_umask())
    try:
        os.rename(tmpdir, folder)  # replaces only an empty folder made meanwhile
    except OSError as exc:
        if exc.errno not in (errno.EEXIST, errno.ENOTEMPTY):
            raise
        raise OutputExistsError(f"{folder}: already exists (another run made it meanwhile); "
                                "pass --force or choose another folder") from None


def _place_all(pairs, folder, force):
    mode = 0o666 & ~_umask()
    for tmp, _ in pairs:
        os.chmod(tmp, mode)
    placed = []
    with _folder_lock(folder):
        try:
            for tmp, path in pairs:
                _place(tmp, path, force)
                placed.append(path)
        except BaseException:
            if not force:  # the files placed so far are ours: take them back
                for p in placed:
                    with contextlib.suppress(OSError):
                        os.unlink(p)
            raise


# ------------------------------------------------------------------ writing
def write_bytes(path, data, force=False):
    with atomic_path(path, force) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path, text, force=False):
    write_bytes(path, text.encode("utf-8"), force)


# -------------------------------------------------------------- JSON text
def strict_json(d):
    """One strict JSON object (``allow_nan=False``): non-finite numbers become null and are
    named in ``null_reasons``; ``flags`` (and their ``flag_messages``) are listed once."""
    reasons = {}

    def clean(v, where):
        if hasattr(v, "item") and callable(v.item) and getattr(v, "ndim", 1) == 0:
            v = v.item()  # numpy scalars
        if isinstance(v, float) and not math.isfinite(v):
            reasons[where] = "not a number" if v != v else f"{'+' if v > 0 else '-'}infinite"
            return None
        if isinstance(v, dict):
            return {k: clean(x, f"{where}.{k}" if where else str(k)) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x, f"{where}[{i}]") for i, x in enumerate(v)]
        return v

    d = clean(d, "")
    flags, msgs = d.get("flags"), d.get("flag_messages")
    if isinstance(flags, list):
        seen = set()
        keep = [i for i, f in enumerate(flags) if not (f in seen or seen.add(f))]
        d["flags"] = [flags[i] for i in keep]
        if isinstance(msgs, list) and len(msgs) == len(flags):  # messages parallel the flags
            d["flag_messages"] = [msgs[i] for i in keep]
    if reasons:
        d["null_reasons"] = reasons
    return json.dumps(d, allow_nan=False)


# ------------------------------------------------------- standard streams
def silence_stdout():
    """After a closed pipe (``| head``), point stdout at /dev/null so the exit flush cannot
    fail again."""
    with contextlib.suppress(OSError, ValueError, AttributeError):
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)


_NATIVE_STDERR = []


def quiet_native_stderr():
    """Send what C libraries print on fd 2 (LibRaw's "Unexpected end of file", OpenImageIO's
    pending errors at exit) to a discarded file; ``sys.stderr`` keeps the real stream, so the
    command's one line and the bench's progress still show. For the command only, not for
    library users; ``SUNANGLE_DEBUG=1`` leaves fd 2 alone."""
    if sys.stderr is None or os.environ.get("SUNANGLE_DEBUG") or _NATIVE_STDERR:
        return  # (once: a second call would send sys.stderr to the sink)
    with contextlib.suppress(OSError, ValueError, AttributeError):
        real = os.dup(2)
        sink = open(os.devnull, "wb")
        sys.stderr.flush()
        os.dup2(sink.fileno(), 2)
        _NATIVE_STDERR.append(sink)
        sys.stderr = open(real, "w", buffering=1, encoding=sys.stderr.encoding or "utf-8",
                          errors="backslashreplace")
