"""Command line: argument parsing and printing only; the physics lives elsewhere.

Exit codes: 0 success (also when the output pipe closes early, ``| head``);
2 bad input, or an output that cannot or must not be written: one line on
stderr naming the problem and the fix, nothing written; 1 an internal error (a
bug: one line, ``SUNANGLE_DEBUG=1`` shows the traceback); 130 Ctrl-C and 143
SIGTERM (temporary files removed, nothing half-written).

Every number is checked at the command line, in the user's units, before any
work; so are the output paths (extension, folder, existing files).
"""

from __future__ import annotations

import contextlib
import errno
import io
import math
import os
import sys
import warnings

import numpy as np

from .. import __version__
from ..colour.bands import BANDS
from ..constants import FIGURE_FORMATS, MAX_PIXELS_PROBLEM, TEXTBOOK_LUMINANCE_RATIO
from ..errors import EstimatorError, Interrupted
from ..io.atomic import check_output, interruptible, quiet_native_stderr, silence_stdout, strict_json
from ..io.decode import RAW_EXTENSIONS, RAW_MODES
from ..measure.estimators import METHODS
from ..measure.regions import parse_rect
from ..pipeline import VIGNETTING, measure_photo, pitfall_results, pitfall_summary
from ..scene.model import MODELS, SceneInputs, choose_scene_model, solve
from ..scene.sun import parse_utc_offset, real_sun
from .args import (
    DEG,
    EXIT_BAD_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    GROUND_SCALE_MAX,
    K_RANGE,
    K_TYPE,
    VIEW,
    Parser,
    UsageError,
    choice,
    date_type,
    glue_negative_values,
    ground_points,
    number,
    one_line,
    penumbra_args,
    sky_type,
)

#: The sub-commands and their one-line help. A command's own module (synth, batch,
#: bench, the figures) is imported only when that command runs or its options are
#: listed: ``sunangle measure`` does not pay for the others' imports.
COMMANDS = {
    "solve": "solid angle from a known lit/shadow ratio",
    "measure": "measure a photo: ratio, solid angle, flags",
    "synth": "write a synthetic scene with known truth",
    "batch": "measure many photos: resumable results, one combined estimate",
    "demo": "measure the bundled textbook sample and compare with truth",
    "pitfall": "figure: the same scene measured on RAW and on JPEG",
    "bench": "speed and accuracy of the methods (not a test)",
    "pick": "draw the lit and shadow regions on the photo in a window, with a live answer",
}


def _scene_args(sp):
    """Options every command that solves for the solid angle takes."""
    sp.add_argument("--luminance-ratio", "-K", type=K_TYPE, default=None,
                    metavar="K", help="sun/sky luminance ratio (default 300000, "
                    f"accepted {K_RANGE[0]:g} to {K_RANGE[1]:g})")
    sp.add_argument("--luminance-ratio-ci", type=K_TYPE, nargs=2, metavar=("LO", "HI"),
                    help="interval of K to propagate (must hold K)")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--sun-zenith", type=number("the sun zenith angle", 0, 90, hi_open=True, **DEG),
                   metavar="DEG", help="sun zenith angle (incidence on horizontal ground) [deg]")
    g.add_argument("--sun-elevation", metavar="DEG", help="sun elevation above the horizon [deg]",
                   type=number("the sun elevation", 0, 90, lo_open=True, **DEG))
    sp.add_argument("--sky-view-lit", type=VIEW, metavar="V",
                    help="sky view factor of the lit patch, in (0, 1] (default 1, open sky)")
    sp.add_argument("--sky-view-shadow", type=VIEW, metavar="V",
                    help="sky view factor of the shadow patch, in (0, 1] (default 1)")
    sp.add_argument("--json", action="store_true",
                    help="print one strict JSON object (non-finite numbers as null, "
                    "explained under null_reasons)")


def _add_measure(m):
    m.add_argument("photo", help="camera RAW, DNG, EXR or TIFF file (larger than "
                   "SUNANGLE_MAX_MEGAPIXELS, default 500 MP, refused from its header)")
    m.add_argument("--lit", action="append", metavar="x0,y0,x1,y1",
                   help="lit rectangle (half-open pixels, x = column; repeatable)")
    m.add_argument("--shadow", action="append", metavar="x0,y0,x1,y1",
                   help="shadow rectangle (repeatable)")
    m.add_argument("--regions", metavar="FILE", help="JSON regions file or synthetic sidecar")
    m.add_argument("--auto", action="store_true", help="find the regions automatically")
    m.add_argument("--report", metavar="FILE", help="write the report figure (png, pdf, svg)")
    m.add_argument("--force", action="store_true", help="overwrite the report file")
    _measure_options(m)


def _penumbra_options(m):
    """The penumbra's geometry: the sun's size without K, and K from the photo."""
    m.add_argument("--occluder-height", type=number("the occluder height", 0, 1e4, "m", lo_open=True),
                   metavar="M", help="height of the shadow-casting edge above the ground: with "
                   "--ground-scale (or --ground-points), the sun's size from the penumbra's "
                   "geometry, and K [m]")
    g = m.add_mutually_exclusive_group()
    g.add_argument("--ground-scale", type=number("the ground scale", 0, GROUND_SCALE_MAX, "m/px",
                                                 lo_open=True),
                   metavar="M_PER_PX", help="ground distance per pixel of a photo looking "
                   "straight down at the surface [m/px]")
    g.add_argument("--ground-points", type=ground_points, metavar="X0,Y0,X1,Y1,M",
                   help="two marked ground points (frame pixels) a known distance M apart [m]: "
                   "the ground scale")
    m.add_argument("--footprint", nargs="?", const=0.0, default=None, metavar="MARGIN_PX",
                   type=number("the footprint margin", 0, 1e5, "px"),
                   help="the occluder is a plate-like object at --occluder-height shaped like "
                   "the shadow region grown by MARGIN_PX (default 0: a region over the whole "
                   "shadow; --auto's edge band is added back): the sky it hides is corrected")
    m.add_argument("--blur-px", type=number("the lens blur", 0, 1e3, "px"), metavar="PX",
                   help="lens blur (Gaussian sd) when known; default: fitted with the penumbra")
    m.add_argument("--limb-darkening", type=number("the limb darkening", 0, 1), metavar="U",
                   help="linear limb-darkening coefficient of the disk for the penumbra fit "
                   "(default 0.6, the visible sun, Neckel & Labs 1994; 0 for a uniform disk); "
                   "the interval allows the true u +-0.2 around it")
    m.add_argument("--edge-azimuth", type=number("the edge azimuth", -360, 360, **DEG),
                   metavar="DEG", help="azimuth of the direction across the shadow edge from the "
                   "lit to the shadow side (towards the occluder), east of north: with "
                   "--sun-azimuth, the sun's zenith is projected into the plane across the edge "
                   "[deg]")


def _measure_options(m):
    """The options `measure` and `batch` share: method, band, decoding, scene, penumbra."""
    _penumbra_options(m)
    m.add_argument("--method", default="mean", choices=tuple(METHODS),
                   help="; ".join(f"{k}: {v.summary}" for k, v in METHODS.items()))
    m.add_argument("--band", default="luminance", **choice(BANDS),
                   help="what the ratio is of: luminance (CIE Y from the photo's colour "
                   "matrix; default), green, red, blue, or channels (v0.1's inverse-variance "
                   "channel mix, for comparison)")
    m.add_argument("--mode", **choice(RAW_MODES), help="RAW decode mode (default mosaic)")
    m.add_argument("--vignetting", default=None, **choice(VIGNETTING),
                   help="vignetting correction: flat (a flat frame, --flat), lensfun (the "
                   "lens's EXIF profile), auto (the DNG's gain map, else lensfun's), "
                   "dng_gain_map (default when the DNG has one), none (default otherwise)")
    m.add_argument("--ignore-gain-map", action="store_true", help="flat/lensfun replace it")
    m.add_argument("--flat", metavar="FLAT", help="flat-field frame for --vignetting flat: same "
                   "camera, lens, focal length and aperture, a uniformly lit diffuser")
    g = m.add_mutually_exclusive_group()
    g.add_argument("--assume-linear", action="store_true",
                   help="treat integer TIFF/PNG values as linear")
    g.add_argument("--assume-srgb", action="store_true",
                   help="decode JPEG/PNG with the inverse sRGB curve (approximate, flagged)")
    m.add_argument("--model", default="auto", **choice(MODELS),
                   help="scene model rung (default auto: use what the scene supplies)")
    m.add_argument("--sun-azimuth", type=number("the sun azimuth", -360, 360, **DEG),
                   metavar="DEG", help="sun azimuth east of north, for a tilted surface, "
                   "--edge-azimuth or a regions file's geometry (with --sun-zenith/"
                   "--sun-elevation) [deg]")
    m.add_argument("--sky", default="uniform", type=sky_type, metavar="SKY",
                   help="sky luminance for the regions file's geometry: uniform (default), "
                   "clear (CIE type 12, types 11-13 in the interval) or cie:N (ISO 15469, "
                   "N = 1-15): the occluder hides the sky around the sun")
    m.add_argument("--surface-tilt", type=number("the surface tilt", 0, 90, **DEG),
                   default=0.0, metavar="DEG",
                   help="tilt of the measured surface from horizontal (default 0) [deg]")
    m.add_argument("--surface-azimuth", type=number("the surface azimuth", -360, 360, **DEG),
                   default=None, metavar="DEG",
                   help="azimuth the tilted surface faces, east of north (default 0) [deg]")
    m.add_argument("--utc-offset", metavar="+HH:MM",
                   help="time zone of the photo's EXIF time, for the sun's position")
    _scene_args(m)


def build_parser(command=None):
    """The argument parser; with `command`, only that sub-command's options are added
    (the others still appear in ``--help`` with their one-line help)."""
    p = Parser(prog="sunangle", description="Estimate the solid angle of the sun from a "
                "linear (RAW) photo of a sunlit and a shadowed patch of one surface.")
    p.add_argument("--version", action="version", version=f"sunangle {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name, text in COMMANDS.items():
        sp = sub.add_parser(name, help=text)
        if command in (None, name):
            _ADD_OPTIONS[name](sp)
    return p


def _add_solve(s):
    s.add_argument("--ratio", "-r", type=number("the ratio", 0, 1e7, lo_open=True),
                   required=True, help="lit/shadow ratio")
    s.add_argument("--ratio-ci", type=number("a ratio bound", 0, 1e7, lo_open=True), nargs=2,
                   metavar=("LO", "HI"), help="interval of the ratio to propagate (must hold it)")
    s.add_argument("--date", type=date_type, metavar="YYYY-MM-DD", help="the day of the photo: the "
                   "real sun's size from the Earth-Sun distance (default: the mean sun, with the "
                   "year's range as its interval)")
    _scene_args(s)


def _add_synth(y):
    from .synth import add_synth_arguments  # synth's options need synth's tables
    add_synth_arguments(y)


def _add_batch(b):
    from ..batch.run import add_arguments
    _measure_options(add_arguments(b))


def _add_demo(d):
    d.add_argument("--json", action="store_true", help="print one strict JSON object")
    d.add_argument("--report", metavar="FILE", help="also write the report figure (png, pdf, svg)")
    d.add_argument("--force", action="store_true", help="overwrite the report file")


def _add_pitfall(f):
    f.add_argument("-o", "--output", required=True, help="figure file (png, pdf, svg)")
    f.add_argument("--force", action="store_true", help="overwrite the figure file")


def _add_bench(b):
    g = b.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="small configuration, under a minute")
    g.add_argument("--tiny", action="store_true",
                   help="seconds, for smoke tests; meaningless numbers")
    b.add_argument("-o", "--output-dir", default="bench_out", metavar="DIR",
                   help="folder for the tables, charts and summary, written all together or "
                   "not at all (default: bench_out)")
    b.add_argument("--force", action="store_true", help="overwrite the files in that folder")


def _add_pick(p):
    from .pick import add_pick_arguments  # the window's modules load only for pick
    add_pick_arguments(p, _measure_options)


_ADD_OPTIONS = {"solve": _add_solve, "measure": _add_measure, "synth": _add_synth,
                "batch": _add_batch, "demo": _add_demo, "pitfall": _add_pitfall,
                "bench": _add_bench, "pick": _add_pick}


# ------------------------------------------------------------------ checks
def _check_interval(name, value, ci_name, ci, default=False):
    """An interval must be ordered and hold its estimate."""
    if ci is None:
        return
    lo, hi = ci
    if lo > hi:
        raise UsageError(f"{ci_name} LO HI needs LO <= HI, got {lo:g} {hi:g}")
    if not lo <= value <= hi:
        raise UsageError(f"{name} {value:g}{' (the default)' if default else ''} is outside "
                         f"{ci_name} {lo:g} {hi:g}: an estimate outside its own interval; "
                         f"give {name} inside the interval")


def _resolve_scene_args(args):
    """K defaults to the textbook value; it must lie inside its interval."""
    given = args.luminance_ratio is not None
    if not given:
        args.luminance_ratio = TEXTBOOK_LUMINANCE_RATIO
    _check_interval("-K", args.luminance_ratio, "--luminance-ratio-ci", args.luminance_ratio_ci,
                    default=not given)


def _check_measure_args(args):
    """Options that contradict each other or would be ignored are refused."""
    _resolve_scene_args(args)
    sun_angle = args.sun_zenith is not None or args.sun_elevation is not None
    if args.surface_azimuth is not None and not args.surface_tilt:
        raise UsageError("--surface-azimuth needs --surface-tilt (a horizontal surface faces "
                         "no direction); add the tilt or drop the azimuth")
    if (args.sun_azimuth is not None and not args.surface_tilt
            and getattr(args, "edge_azimuth", None) is None and not getattr(args, "regions", None)
            and args.command != "batch"):
        raise UsageError("--sun-azimuth matters only for a tilted surface, with --edge-azimuth "
                         "or a regions file's geometry; add one or drop --sun-azimuth")
    if args.sun_azimuth is not None and not sun_angle:
        raise UsageError("--sun-azimuth needs --sun-zenith or --sun-elevation too (without them "
                         "the sun's position comes from the photo's time and GPS)")
    if args.utc_offset is not None:
        if sun_angle:
            raise UsageError("--utc-offset is used only to place the sun from the photo's time; "
                             "drop it when you give --sun-zenith or --sun-elevation")
        parse_utc_offset(args.utc_offset)
    if args.command == "batch":  # batch checks its own outputs; its photos may be of any kind
        return
    if args.force and not args.report:
        raise UsageError("--force has an effect only with --report")
    ext = os.path.splitext(args.photo)[1].lower()
    if (args.assume_linear or args.assume_srgb) and ext in RAW_EXTENSIONS:
        flag = "--assume-linear" if args.assume_linear else "--assume-srgb"
        raise UsageError(f"{flag} applies to TIFF/PNG/JPEG files; a camera RAW is linear, "
                         "drop it")
    if args.report:
        check_output([args.report], args.force, FIGURE_FORMATS, "the report")


# --------------------------------------------------------------- printing
def _incidence_rad(args):
    if getattr(args, "sun_elevation", None) is not None:
        return math.radians(90.0 - args.sun_elevation)
    if getattr(args, "sun_zenith", None) is not None:
        return math.radians(args.sun_zenith)
    return None


def _fmt_ci(ci, fmt):
    return f"[{format(ci[0], fmt)}, {format(ci[1], fmt)}]" if ci else ""


def _fmt(v, fmt):
    return format(v, fmt) if v is not None and math.isfinite(v) else "n/a"


def _print_estimate(est, out):
    d = est.to_dict()
    ci = d["solid_angle_ci_sr"]
    print(f"solid angle:       {d['solid_angle_sr']:.4g} sr  {_fmt_ci(ci, '.4g')}", file=out)
    print(f"angular diameter:  {d['angular_diameter_deg']:.4f} deg  "
          f"{_fmt_ci(d['angular_diameter_ci_deg'], '.4f')}", file=out)
    print(f"real sun:          {d['real_sun_solid_angle_sr']:.4g} sr, "
          f"{d['real_sun_angular_diameter_deg']:.4f} deg ({est.sun.when})  -> estimate is "
          f"{d['relative_to_sun']:.3f} x the real sun", file=out)
    print(f"shadow depth:      {d['shadow_depth_stops']:.2f} stops; the sun gives "
          f"{100 * d['sun_share_of_lit']:.1f}% of the lit patch's light", file=out)
    ci, mean = d["real_sun_luminance_ratio_ci"] or (None, None), d["mean_sun_luminance_ratio"]
    print(f"K for the real sun: {_k(d['real_sun_luminance_ratio'])}  [{_k(ci[0])}, {_k(ci[1])}] (the "
          "K that makes this ratio the real sun's size" + (f"; {_k(mean)} for the mean sun)"
                                                          if d["real_sun_day"] else ")"), file=out)
    print(f"model:             {d['model']} ({d['model_reason']})", file=out)
    print(f"luminance ratio K: {d['luminance_ratio']:.6g}"
          + (f"  {_fmt_ci(d['luminance_ratio_ci'], '.6g')}" if d["luminance_ratio_ci"] else ""),
          file=out)


def _k(v):
    """K to 4 significant figures with thousands separators: 184,954 -> '185,000'."""
    return f"{float(f'{v:.4g}'):,.0f}" if v is not None and math.isfinite(v) else "n/a"


def _print_measurement(res, out):
    m, img = res.measurement, res.image
    print(f"photo:             {img.describe()}", file=out)
    print(f"regions:           {res.region_source}; lit {m.n_lit} px, shadow {m.n_shadow} px "
          f"({m.n_tiles} tiles)", file=out)
    print(f"ratio ({m.method}):".ljust(19) + f"{m.ratio:.4f}  {_fmt_ci(m.ratio_ci, '.4f')} "
          f"({100 * m.confidence:.0f}%)", file=out)
    if len(m.channels) > 1:
        chans = ", ".join(f"{c.channel} {_fmt(c.ratio, '.4f')}" for c in m.channels)
        print(f"  per channel:     {chans}", file=out)
    if m.band is not None:
        why = ("from the channels' spread" if len(m.channels) > 1 else  # the evidence of colour
               "the simulated size: this mode measures no per-channel ratios to compare")
        extra = (f"; +/-{100 * m.band_systematic:.2g}% systematic in the interval, {why}"
                 if m.band_systematic else "")
        name = "channels, not luminance" if m.band.fallback else m.band.name  # what it is
        print(f"band:              {name} ({m.band.source}{extra})", file=out)
    if res.vignetting != "none":
        print(f"vignetting:        {res.vignetting}", file=out)
    if res.geometry is not None:
        g = res.geometry.to_dict()
        if g["geometric_solid_angle_sr"] is None:
            print("penumbra geometry: no confident number (see the flags)", file=out)
        else:
            print(f"penumbra geometry: {g['geometric_solid_angle_sr']:.4g} sr "
                  f"{_fmt_ci(g['geometric_solid_angle_ci_sr'], '.4g')}, diameter "
                  f"{g['geometric_angular_diameter_deg']:.4f} deg, penumbra "
                  f"{g['penumbra_width_px']:.1f} px; implied K {g['implied_luminance_ratio']:.4g} "
                  f"{_fmt_ci(g['implied_luminance_ratio_ci'], '.4g')}", file=out)
    _print_estimate(res.estimate, out)
    il = m.illumination
    if il is not None:
        why = ("no gradient needed (BIC)" if il.surface == "constant" else
               f"{il.surface} gradient preferred by BIC, delta {il.delta_bic:.0f}"
               + ("; used" if m.method == "fit" else "; --method fit uses it"))
        print(f"image model:       {il.surface if m.method == 'fit' else 'constant'} ({why})",
              file=out)
    flags = list({f.name: f for f in m.flags}.values())  # each flag once
    if flags:
        print("flags:", file=out)
        for f in flags:
            print(f"  - {f.name}: {f.message}", file=out)
    else:
        print("flags:             none", file=out)


# --------------------------------------------------------------- handlers
def cmd_solve(args, out):
    _check_interval("--ratio", args.ratio, "--ratio-ci", args.ratio_ci)
    _resolve_scene_args(args)
    model = choose_scene_model(_incidence_rad(args), args.sky_view_lit, args.sky_view_shadow)
    est = solve(args.ratio, args.luminance_ratio, ratio_ci=args.ratio_ci,
                luminance_ratio_ci=args.luminance_ratio_ci, model=model,
                real_sun=real_sun(args.date) if args.date else None)
    if args.json:
        print(strict_json(est.to_dict()), file=out)
        return 0
    print(f"ratio:             {args.ratio:.6g}  {_fmt_ci(args.ratio_ci, '.6g')}", file=out)
    _print_estimate(est, out)
    return 0


def scene_inputs(args):
    """The measure options that describe the scene, in radians."""
    return SceneInputs(
        model=args.model, sun_zenith_rad=_incidence_rad(args),
        sun_azimuth_rad=math.radians(args.sun_azimuth) if args.sun_azimuth is not None else None,
        surface_tilt_rad=math.radians(args.surface_tilt),
        surface_azimuth_rad=math.radians(args.surface_azimuth or 0.0),
        sky_view_lit=args.sky_view_lit, sky_view_shadow=args.sky_view_shadow,
        utc_offset=parse_utc_offset(args.utc_offset) if args.utc_offset else None,
        sky=getattr(args, "sky", "uniform"), footprint=getattr(args, "footprint", None))


def cmd_measure(args, out):
    _check_measure_args(args)  # before the decode: nothing is measured for a wrong option
    lit = [parse_rect(r) for r in args.lit] if args.lit else None
    shadow = [parse_rect(r) for r in args.shadow] if args.shadow else None
    res = measure_photo(args.photo, lit=lit, shadow=shadow, regions_file=args.regions,
                        auto=args.auto, method=args.method, mode=args.mode, band=args.band,
                        luminance_ratio=args.luminance_ratio,
                        luminance_ratio_ci=args.luminance_ratio_ci, scene=scene_inputs(args),
                        assume_linear=args.assume_linear, assume_srgb=args.assume_srgb,
                        vignetting=args.vignetting, flat=args.flat, penumbra=penumbra_args(args),
                        ignore_gain_map=args.ignore_gain_map)
    _finish_measurement(res, args, out)
    return 0


def _finish_measurement(res, args, out):
    if args.report:
        from ..report import measurement_figure, save_figure  # matplotlib only for figures
        save_figure(measurement_figure(res), args.report, force=args.force)
    if args.json:
        d = res.to_dict()
        if args.report:
            d["report"] = args.report
        print(strict_json(d), file=out)
        return
    _print_measurement(res, out)
    if args.report:
        print(f"report:            {args.report}", file=out)


def cmd_demo(args, out):
    if args.force and not args.report:
        raise UsageError("--force has an effect only with --report")
    if args.report:
        check_output([args.report], args.force, FIGURE_FORMATS, "the report")
    from ..sample import sample_path
    photo = sample_path("textbook.dng")
    res = measure_photo(photo, regions_file=sample_path("textbook.json"))
    final, out = out, io.StringIO()  # printed whole after the report is written, or not at all
    if not args.json:
        print("Demo: the textbook scene (sun at zenith, open sky, r = 5, K = 300000),\n"
              "a synthetic DNG bundled with the package, measured with its sidecar regions.\n",
              file=out)
    _finish_measurement(res, args, out)
    if not args.json:
        t = res.truth
        err = res.estimate.solid_angle_sr / t["solid_angle_sr"] - 1.0
        print(f"\ntruth:             ratio {t['ratio']:.6g}, solid angle "
              f"{t['solid_angle_sr']:.4g} sr (= 4*pi/300000); estimate off by "
              f"{100 * err:+.3f}%", file=out)
    final.write(out.getvalue())
    return 0


def cmd_pitfall(args, out):
    check_output([args.output], args.force, FIGURE_FORMATS, "the figure")
    from ..report import pitfall_figure, save_figure
    results = pitfall_results()
    save_figure(pitfall_figure(*results), args.output, force=args.force)
    print(pitfall_summary(*results), file=out)
    print(f"figure: {args.output}", file=out)
    return 0


def cmd_bench(args, out):
    from ..bench.sweeps import bench_outputs, run_bench
    check_output(bench_outputs(args.output_dir), args.force, new_folder=True)
    run_bench(args.output_dir, quick=args.quick, tiny=args.tiny, force=args.force, out=out)
    return 0


def cmd_batch(args, out):
    _check_measure_args(args)
    args.penumbra = penumbra_args(args)
    from ..batch import run as batch
    return batch.cmd_batch(args, out, scene_inputs(args))


def cmd_synth(args, out):
    from . import synth as cli_synth
    return cli_synth.cmd_synth(args, out)


def cmd_pick(args, out):
    from . import pick as cli_pick
    return cli_pick.cmd_pick(args, out, _check_measure_args, scene_inputs, penumbra_args)


HANDLERS = {"solve": cmd_solve, "measure": cmd_measure, "synth": cmd_synth, "demo": cmd_demo,
            "pitfall": cmd_pitfall, "bench": cmd_bench, "batch": cmd_batch, "pick": cmd_pick}


# ------------------------------------------------------------------- main
def _say(line):
    if sys.stderr is not None:
        with _quietly():
            print(one_line(line), file=sys.stderr, flush=True)


def _quietly():
    """Ignore a failing standard stream: there is nowhere left to report it."""
    return contextlib.suppress(OSError, ValueError)


def _os_error(exc):
    where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
        return f"{where}no space left to write (nothing was written); free some space"
    return f"{where}{exc.strerror or exc}"


def main(argv=None, out=None):
    """Run the CLI; return the exit code. Errors are one line on stderr, never a traceback."""
    out = out or sys.stdout
    command = "sunangle"
    try:
        argv = glue_negative_values(sys.argv[1:] if argv is None else list(argv))
        args = build_parser(argv[0] if argv and argv[0] in COMMANDS else None).parse_args(argv)
        if not args.command:
            build_parser().print_help(out)
            _say("sunangle: error: no command given: choose one of the commands above "
                 "(sunangle COMMAND --help shows its options)")
            return EXIT_BAD_INPUT
        command = f"sunangle {args.command}"
        if MAX_PIXELS_PROBLEM and args.command in DECODING_COMMANDS:
            raise UsageError(MAX_PIXELS_PROBLEM)
        if out is None:
            raise UsageError("standard output is closed; redirect it to a file or /dev/null")
        # numpy and library warnings are not the tool's messages: errors say what matters
        with warnings.catch_warnings(), np.errstate(all="ignore"), interruptible():
            warnings.simplefilter("ignore")
            code = HANDLERS[args.command](args, out)
            out.flush()
        return code
    except EstimatorError as exc:
        _say(f"{command}: error: {exc}")
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # output piped into head & co.: not an error
        silence_stdout()
        return 0
    except OSError as exc:
        _say(f"{command}: error: {_os_error(exc)}")
        return EXIT_BAD_INPUT
    except MemoryError:
        _say(f"{command}: error: not enough memory for this input; use a smaller image")
        return EXIT_BAD_INPUT
    except Interrupted as exc:
        _say(f"{command}: terminated (signal {exc.signum}); nothing half-written was left")
        return 128 + exc.signum
    except KeyboardInterrupt:
        _say(f"{command}: interrupted; nothing half-written was left")
        return EXIT_INTERRUPTED
    except ImportError as exc:
        if 'pip install "sunangle[' not in str(exc):  # not an optional extra's own hint: a bug
            return _internal_error(command, exc)
        _say(f"{command}: error: {exc}")  # an optional extra is missing: the hint says which
        return EXIT_BAD_INPUT
    except Exception as exc:  # noqa: BLE001 - a bug: one line, the traceback on request
        return _internal_error(command, exc)


def _internal_error(command, exc):
    """A bug: one line naming it, the traceback on request (SUNANGLE_DEBUG=1 re-raises)."""
    if os.environ.get("SUNANGLE_DEBUG"):
        raise exc
    _say(f"{command}: internal error: {type(exc).__name__}: {exc} (a bug: please report "
         "it with the command; SUNANGLE_DEBUG=1 shows the traceback)")
    return EXIT_INTERNAL


#: Commands that decode images, so need a valid SUNANGLE_MAX_MEGAPIXELS (refused before any work).
DECODING_COMMANDS = ("measure", "batch", "demo", "pitfall", "bench", "pick")

#: Commands whose process ends without the interpreter's teardown (see :func:`run`).
QUICK_EXIT_COMMANDS = ("measure",)


def run():  # console-script entry point
    quiet_native_stderr()
    code = main()
    quick = sys.argv[1:2] and sys.argv[1] in QUICK_EXIT_COMMANDS
    if quick and not os.environ.get("SUNANGLE_DEBUG"):
        _quick_exit(code)
    sys.exit(code)


def _quick_exit(code):
    """End the process now, without freeing every module and array (20-40 ms of a 0.3 s
    measurement): `measure` has written its outputs whole and closed them, and holds
    nothing an exit handler must release. Only the standard streams need a flush."""
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:  # (a closed descriptor: Python's stream is None)
                stream.flush()
    except (OSError, ValueError):  # a stream that cannot take it: the normal exit reports
        return
    os._exit(code)


if __name__ == "__main__":
    run()
