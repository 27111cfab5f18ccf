"""`sunangle pick`: options and handler (argument parsing and printing only).

Everything that can be wrong with the input (an option, the photo, the output
file) is refused, in one line and with exit 2, before a window opens; so is a
session without a display.
"""

from __future__ import annotations

import os

from ..io.atomic import check_output, strict_json
from ..picker.state import Picker, default_output
from ..picker.window import PickerView, display_problem
from .args import UsageError

__all__ = ["add_pick_arguments", "cmd_pick", "show_window"]


def add_pick_arguments(p, measure_options):
    """The options of ``sunangle pick`` on its sub-parser `p`; `measure_options` adds the
    options ``measure`` takes."""
    p.description = (
        "Draw the lit and shadow regions on the photo (shown upright) in a matplotlib window, "
        "starting from the --auto suggestion; the panel shows the ratio, its interval, the "
        "solid angle and the flags after every change. Keys: l/s draw lit/shadow, p "
        "rectangles <-> polygons (click the vertices, close on the first one or with Enter), "
        "click selects, drag from inside a region moves it, d/Delete deletes, u/ctrl+z "
        "undoes, c marks clipped pixels, w writes the regions file, h shows the whole photo, "
        "q quits. The file holds sensor coordinates: measure --regions reads it.")
    p.add_argument("photo", help="camera RAW, DNG, EXR or TIFF file")
    p.add_argument("-o", "--output", metavar="REGIONS.json",
                   help="regions file to write with w (default: the photo's name with "
                   ".regions.json); read it with measure --regions")
    p.add_argument("--regions", metavar="FILE",
                   help="start from this regions file (rectangles and polygons) instead of "
                   "the --auto suggestion")
    p.add_argument("--no-auto", action="store_true",
                   help="start with no regions instead of the --auto suggestion")
    p.add_argument("--force", action="store_true", help="overwrite the regions file")
    measure_options(p)
    p.set_defaults(report=None)  # the measure checks read it; pick draws no report
    return p


def show_window(view):
    """Show the window until it is closed (the tests replace this)."""
    import matplotlib.pyplot as plt  # lazy: only the window needs it

    plt.show()


def cmd_pick(args, out, check_measure_args, scene_inputs, penumbra_args):
    """Run `sunangle pick`; the three functions are the `measure` command's own checks."""
    force, args.force = args.force, False  # --force here is for the regions file
    check_measure_args(args)
    args.force = force
    if args.regions and args.no_auto:
        raise UsageError("--no-auto has no effect with --regions (which starts from that file); "
                         "drop one")
    output = args.output or default_output(args.photo)
    check_output([output], args.force, (".json",), "the regions file")
    if os.path.abspath(output) == os.path.abspath(args.photo):
        raise UsageError("the regions file would replace the photo; give another -o")
    picker = Picker(args.photo, output=output, force=args.force, regions=args.regions,
                    auto=False, method=args.method, mode=args.mode, band=args.band,
                    luminance_ratio=args.luminance_ratio,
                    luminance_ratio_ci=args.luminance_ratio_ci, scene=scene_inputs(args),
                    assume_linear=args.assume_linear, assume_srgb=args.assume_srgb,
                    vignetting=args.vignetting, flat=args.flat, penumbra=penumbra_args(args))
    problem = display_problem()  # after the input checks: a bad photo says so first
    if problem:
        raise UsageError(f"{problem}; use sunangle measure with --lit/--shadow rectangles, or "
                         "run in Jupyter with %matplotlib widget (estimator.pick)")
    if not args.regions and not args.no_auto:
        picker.suggest()
    picker.view = PickerView(picker, out=out)
    show_window(picker.view)
    picker.view.close()
    if args.json and picker.result is not None:
        print(strict_json(picker.result.to_dict()), file=out)
    return 0
