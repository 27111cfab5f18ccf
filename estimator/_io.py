"""Atomic output files: nothing is half-written, nothing is overwritten without force."""

from __future__ import annotations

import contextlib
import os
import tempfile

from .errors import OutputExistsError

__all__ = ["check_writable", "atomic_path", "write_bytes", "write_text"]


def check_writable(paths, force):
    """Raise OutputExistsError naming the first path that exists (unless `force`)."""
    for p in paths:
        p = os.fspath(p)
        if os.path.isdir(p):
            raise OutputExistsError(f"{p}: is a directory; give a file name")
        if os.path.exists(p) and not force:
            raise OutputExistsError(f"{p}: already exists; pass --force to overwrite it")
        parent = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(parent):
            raise OutputExistsError(f"{p}: folder {parent} does not exist; create it first")


@contextlib.contextmanager
def atomic_path(path, force=False):
    """Yield a temporary path beside `path`; rename it over `path` only on success."""
    path = os.fspath(path)
    check_writable([path], force)
    directory = os.path.dirname(os.path.abspath(path))
    stem, ext = os.path.splitext(os.path.basename(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".tmp{ext}", dir=directory)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file normal permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_bytes(path, data, force=False):
    with atomic_path(path, force) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


def write_text(path, text, force=False):
    write_bytes(path, text.encode("utf-8"), force)
