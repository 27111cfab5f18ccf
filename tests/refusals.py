"""What a refused input looks like from outside, shared by the hostile-input tests."""

from pathlib import Path


def listing(folder):
    """Every path under `folder`, relative and sorted: what a refused command must not change."""
    return sorted(p.relative_to(folder).as_posix() for p in Path(folder).rglob("*"))


def assert_refused(code, out, err, needle=None):
    """Exit 2, one line on stderr (naming `needle` when given), no traceback, nothing on stdout."""
    assert "Traceback" not in err, err
    assert code == 2, (code, err)
    assert len(err.strip().splitlines()) == 1, err
    assert out == ""
    if needle is not None:
        assert needle in err, err
