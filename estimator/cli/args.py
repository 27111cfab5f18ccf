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


# ------------------------------------------------- the penumbra's geometry
#: The largest ground scale [m/px] (10 m a pixel: a satellite's view, not a shadow's).
GROUND_SCALE_MAX = 10.0
#: The occluder's height in pixels of the ground the geometry takes: below 1 px the edge is
#: on the ground, above 1e9 px the penumbra's sums lose their precision. [px]
OCCLUDER_PX_RANGE = (1.0, 1e9)


def ground_points(text):
    """argparse type of --ground-points X0,Y0,X1,Y1,M: the ground scale [m/px]."""
    try:
        x0, y0, x1, y1, dist = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--ground-points must be X0,Y0,X1,Y1,M, got {text!r}") from None
    px = math.hypot(x1 - x0, y1 - y0)
    if not (px > 0 and dist > 0 and math.isfinite(px) and math.isfinite(dist)):
        raise argparse.ArgumentTypeError("--ground-points need two different points and a "
                                         f"distance > 0 m, got {text!r}")
    if not dist / px <= GROUND_SCALE_MAX:  # the bound --ground-scale has
        raise argparse.ArgumentTypeError(
            f"--ground-points give {dist / px:.4g} m/px ({dist:g} m over {px:.4g} px), more than "
            f"the {GROUND_SCALE_MAX:g} m/px --ground-scale takes: check the points and the distance")
    return dist / px


def penumbra_args(args):
    """The geometric estimate's inputs, or None; one without the other is refused."""
    scale = args.ground_scale if args.ground_scale is not None else args.ground_points
    if (args.occluder_height is None) != (scale is None):
        raise UsageError("the penumbra's geometry needs both --occluder-height and "
                         "--ground-scale (or --ground-points)")
    if args.occluder_height is None:
        if (args.blur_px is not None or args.edge_azimuth is not None
                or getattr(args, "limb_darkening", None) is not None):
            raise UsageError("--blur-px, --edge-azimuth and --limb-darkening are for the penumbra "
                             "fit: give --occluder-height and --ground-scale too")
        return None
    if (args.edge_azimuth is None) != (args.sun_azimuth is None) and args.edge_azimuth is not None:
        raise UsageError("--edge-azimuth projects the sun into the plane across the edge: give "
                         "--sun-azimuth too")
    height_px = args.occluder_height / scale
    if not OCCLUDER_PX_RANGE[0] <= height_px <= OCCLUDER_PX_RANGE[1]:
        raise UsageError(f"--occluder-height {args.occluder_height:g} m at {scale:.4g} m/px puts the "
                         f"edge {height_px:.3g} px above the ground; the geometry needs "
                         f"{OCCLUDER_PX_RANGE[0]:g} to {OCCLUDER_PX_RANGE[1]:g} px: check the height "
                         "and the ground scale")
    relative = (None if args.edge_azimuth is None
                else math.radians(args.sun_azimuth - args.edge_azimuth))
    u = getattr(args, "limb_darkening", None)
    return dict(occluder_height_m=args.occluder_height, ground_scale_m_per_px=scale,
                blur_px=args.blur_px, sun_relative_azimuth_rad=relative,
                **({} if u is None else {"limb_darkening": u}))


# ------------------------------------------------------------ argv
def glue_negative_values(argv):
    """``--lit -10,0,5,5`` -> ``--lit=-10,0,5,5``: argparse reads a value that starts with '-'
    and is not a plain number as an option ("expected one argument"); a list of numbers after
    an option is its value, and its own check then says what is wrong with it."""
    out = list(argv)
    for i in range(1, len(out)):
        prev = out[i - 1]
        if (prev is not None and prev.startswith("--") and "=" not in prev and prev != "--"
                and re.fullmatch(r"-[0-9.][0-9.eE+-]*(,[0-9.eE+-]*)+", out[i])):
            out[i - 1], out[i] = f"{prev}={out[i]}", None
    return [a for a in out if a is not None]
