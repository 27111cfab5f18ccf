"""Command-line option types: numbers in range in the user's units, choices, sizes.

Shared by the subcommands (:mod:`estimator.cli.command`, :mod:`estimator.cli.synth`,
:mod:`estimator.batch.run`): one line for every usage error, exit 2.
"""

from __future__ import annotations

import argparse
import datetime
import math
import re

from ..errors import EstimatorError
from ..scene.sky import parse_sky

__all__ = ["EXIT_INTERNAL", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "K_RANGE", "Parser",
           "UsageError", "one_line", "number", "integer", "size_type", "choice", "DEG", "K_TYPE",
           "VIEW", "sky_type", "date_type"]

EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 1, 2, 130
#: The accepted sun/sky luminance ratios K (a clear sky gives about 3e5, docs/physics.md).
K_RANGE = (100.0, 1e8)


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error in one line and exits 2."""

    def error(self, message):
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {one_line(message)} (see --help)\n")


class UsageError(EstimatorError):
    """Options that contradict each other or would be ignored."""


def one_line(text):  # a library's message may span lines; ours is one
    return re.sub(r"\s*\n\s*", "; ", str(text).strip())


# --------------------------------------------------------------- option types
def _bound(op, v, unit):
    return f"{op} {re.sub(r'e[+]?0*', 'e', f'{v:g}')}{(' ' + unit) if unit else ''}"


def number(what, lo=None, hi=None, unit="", lo_open=False, hi_open=False):
    """argparse type: a finite number in a range, refused in the user's units."""
    need = " and ".join(([_bound(">" if lo_open else ">=", lo, unit)] if lo is not None else [])
                        + ([_bound("<" if hi_open else "<=", hi, unit)] if hi is not None else []))

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
        if ((lo is not None and (v < lo or (lo_open and v == lo)))
                or (hi is not None and (v > hi or (hi_open and v == hi)))):
            raise argparse.ArgumentTypeError(f"{what} must be {need}, got {text}"
                                             + (f" {unit}" if unit else ""))
        return v
    return parse


def integer(what, lo, hi):
    """argparse type: a whole number in [lo, hi]."""
    def parse(text):
        if not re.fullmatch(r"[+-]?[0-9]+", text.strip()):
            raise argparse.ArgumentTypeError(f"{what} must be a whole number, got {text!r}")
        v = int(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{what} must be in [{lo}, {hi}], got {text}")
        return v
    return parse


def size_type(text):
    m = re.fullmatch(r"\s*([0-9]{1,7})\s*[xX]\s*([0-9]{1,7})\s*", text)
    if not m:
        raise argparse.ArgumentTypeError(f"size must be WxH, e.g. 800x600, got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if w < 32 or h < 32 or w % 2 or h % 2:
        raise argparse.ArgumentTypeError(f"size must be even and at least 32x32, got {w}x{h}")
    return w, h


def choice(values, case=str.lower):  # case-insensitive: `case` gives the canonical spelling
    return dict(type=case, choices=tuple(values))


DEG, K_TYPE = dict(unit="deg"), number("the sun/sky luminance ratio K", *K_RANGE)
VIEW = number("a sky view factor", 0, 1, lo_open=True)


def sky_type(text):
    """``--sky``: uniform, clear or cie:N (:func:`estimator.scene.sky.parse_sky`), lower-cased."""
    try:
        parse_sky(text)
    except EstimatorError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text.strip().lower()


# ------------------------------------------------------------------ parser


def date_type(text):
    """A day as YYYY-MM-DD (the photo's, for the real sun's size)."""
    try:
        return datetime.date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--date must be a day as YYYY-MM-DD, got {text!r}") from None
