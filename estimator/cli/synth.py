"""`sunangle synth`: options and handler (argument parsing and printing only)."""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import re
import shlex
import sys
from dataclasses import replace

from ..errors import EstimatorError
from ..io.atomic import check_output
from ..radiometry import cap_half_angle, sun_solid_angle
from ..scene.sun import parse_utc_offset, sun_position
from ..synth import scenes as synth
from .args import DEG, K_TYPE, VIEW, UsageError, choice, integer, number, size_type
from .synth_occluder import add_occluder_arguments
from .synth_occluder import render as render_occluder_or_edge

__all__ = ["add_synth_arguments", "synth_specs", "cmd_synth", "MAX_MEGAPIXELS"]

#: The edge scene's ground scale when --ground-scale is not given (a real occluder's too). [m/px]
EDGE_GROUND_SCALE = 0.003

#: Largest synthetic image [megapixels] (synth's own limit: about 20 bytes per pixel to render).
MAX_MEGAPIXELS = synth.MAX_SYNTH_PIXELS / 1e6


def add_synth_arguments(y):
    """The options of ``sunangle synth`` on its sub-parser `y`."""
    y.add_argument("-o", "--output", required=True,
                   help="image file: .dng, .exr, .tif, or .jpg/.png (display encoded); the "
                   "truth goes beside it as <stem>.json")
    y.add_argument("--preset", **choice(synth.PRESETS), help="start from a bundled scene")
    g = y.add_mutually_exclusive_group()
    g.add_argument("--ratio", type=number("the ratio", 1, 1e7, lo_open=True),
                   help="true lit/shadow ratio, > 1")
    g.add_argument("--solid-angle", type=number("the solid angle", 0, 2 * math.pi, unit="sr",
                                                lo_open=True, hi_open=True),
                   metavar="SR", help="true sun solid angle [sr]")
    y.add_argument("--luminance-ratio", "-K", type=K_TYPE, metavar="K",
                   help="sun/sky luminance ratio (default 300000)")
    y.add_argument("--sun-zenith", metavar="DEG", help="sun zenith angle (default 0) [deg]",
                   type=number("the sun zenith angle", 0, 90, hi_open=True, **DEG))
    y.add_argument("--sky-view-lit", type=VIEW, metavar="V",
                   help="sky view factor of the lit patch, in (0, 1] (default 1)")
    y.add_argument("--sky-view-shadow", type=VIEW, metavar="V",
                   help="sky view factor of the shadow patch, in (0, 1] (default 1)")
    y.add_argument("--size", type=size_type, metavar="WxH", help="image size, even, at least "
                   "32x32 (default 800x600)")
    y.add_argument("--max-megapixels", type=number("--max-megapixels", 0, MAX_MEGAPIXELS,
                                                   lo_open=True), default=MAX_MEGAPIXELS,
                   metavar="MP",
                   help=f"refuse a larger --size (default and most {MAX_MEGAPIXELS:g})")
    y.add_argument("--cfa", **choice(synth.CFA_PATTERNS, str.upper),
                   help="colour filter array pattern (default RGGB)")
    y.add_argument("--texture", **choice(("uniform", "noise", "tiles")),
                   help="surface albedo: uniform (default), noise (log-normal) or tiles")
    y.add_argument("--texture-contrast", type=number("the texture contrast", 0, 3),
                   metavar="SD", help="log-albedo standard deviation (noise) or spread (tiles), "
                   "0 to 3 (default 0.2 with a texture)")
    y.add_argument("--texture-scale", type=number("the texture scale", 0, unit="px",
                                                  lo_open=True),
                   metavar="PX", help="texture correlation length or tile size, at most half "
                   "the smaller image side (default 6) [px]")
    y.add_argument("--noise", **choice(synth.NOISE_PRESETS),
                   help="camera noise preset (gain e-/DN, read noise DN)")
    y.add_argument("--clip-fraction", type=number("the clip fraction", 0, 1, hi_open=True),
                   metavar="F", help="expose so that this fraction of the lit region clips")
    y.add_argument("--lit-level", type=number("the lit level", 0, 1, lo_open=True), metavar="F",
                   help="median lit green level as a fraction of white (default 0.45)")
    y.add_argument("--shadow-fraction", metavar="F",
                   type=number("the shadow fraction", 0, 1, lo_open=True, hi_open=True),
                   help="fraction of the image width in shadow, in (0, 1) (default 0.5)")
    y.add_argument("--occluder-height", metavar="M",
                   type=number("the occluder height", 0, 1e4, unit="m", lo_open=True),
                   help="height of the shadow-casting edge above the ground, in metres as "
                   "measure takes it; with --ground-scale (default "
                   f"{EDGE_GROUND_SCALE:g} m/px) it sets the penumbra width (default "
                   f"{300 * EDGE_GROUND_SCALE:g} m = 300 px) [m]")
    y.add_argument("--vignetting", type=number("the vignetting", 0, 1, hi_open=True),
                   metavar="F", help="fractional fall-off at the corners, in [0, 1) (default 0)")
    y.add_argument("--gradient", type=number("the gradient", -1, 1, lo_open=True, hi_open=True),
                   metavar="F", help="fractional illumination change across the width, in "
                   "(-1, 1) (default 0)")
    y.add_argument("--seed", type=integer("the seed", 0, 2**63 - 1), metavar="N",
                   help="random seed, a whole number >= 0 (default 0)")
    y.add_argument("--spectrum", choices=synth.SPECTRA,
                   help="daylight: clear-sky sun and sky spectra through a real camera's "
                   "sensitivities (default without --preset; needs sunangle[spectral]); "
                   "grey: one colour for sun and sky, every channel the same ratio")
    y.add_argument("--camera-model", metavar="NAME",
                   help="camera sensitivities for --spectrum daylight (default Nikon 5100 (NPL))")
    y.add_argument("--surface", metavar="NAME",
                   help="surface reflectance for --spectrum daylight: grey (default) or a "
                   "ColorChecker patch, e.g. red, foliage, 'dark skin'")
    y.add_argument("--limb-darkening", type=number("the limb darkening", 0, 1), metavar="U",
                   help="linear limb-darkening coefficient of the sun's disk in the penumbra "
                   "(about 0.6 in the visible; default 0, a uniform disk)")
    y.add_argument("--blur-px", type=number("the lens blur", 0, 1e3, "px"), metavar="PX",
                   help="lens blur of the penumbra, Gaussian sd across the edge (default 0)")
    y.add_argument("--turbidity", type=number("the turbidity", 0, 2, lo_open=True), metavar="TAU",
                   help="aerosol optical depth at 500 nm of the clear sky (default 0.1)")
    y.add_argument("--lens", type=_lens, metavar="MAKE|MODEL|LENS|MM|F",
                   help="vignette with this lens's lensfun profile and write its EXIF, e.g. "
                   "'Canon|Canon EOS 600D|Canon EF-S 18-55mm f/3.5-5.6 IS|18|5.6' "
                   "(needs sunangle[lenses]; DNG output)")
    y.add_argument("--write-flat", action="store_true",
                   help="also write STEM_flat.dng: the flat-field frame of this camera and lens")
    y.add_argument("--gps", type=_gps, metavar="LAT,LON[,ALT]",
                   help="GPS position written into the DNG (deg north, deg east, m)")
    y.add_argument("--capture-time", metavar="YYYY-MM-DDTHH:MM:SS",
                   help="local capture time written into the DNG (EXIF DateTimeOriginal)")
    y.add_argument("--exif-utc-offset", metavar="+HH:MM",
                   help="the capture time's UTC offset written into the DNG (OffsetTimeOriginal)")
    _dng_variant_arguments(y)
    add_occluder_arguments(y)
    y.add_argument("--force", action="store_true", help="overwrite existing files")


def _dng_variant_arguments(y):
    """Phone, drone and converter DNGs (issue 27): estimator.synth.dng_variants."""
    y.add_argument("--dng-gain-map", choices=("opcodelist2", "opcodelist3", "radial"),
                   help="write the lens shading (--vignetting F) into the DNG for the reader "
                   "to undo: four per-cell GainMaps in OpcodeList2 (Android), one in "
                   "OpcodeList3 (DJI), or FixVignetteRadial (F at the corners)")
    y.add_argument("--linearization-table", action="store_true",
                   help="store square-root codes with a LinearizationTable")
    y.add_argument("--black-delta", action="store_true",
                   help="add per-column and per-row black offsets (BlackLevelDeltaH/V)")
    y.add_argument("--linear-raw", action="store_true",
                   help="write a LinearRaw (demosaiced, 3 samples per pixel) DNG")
    y.add_argument("--active-area", type=_margins, metavar="TOP,LEFT",
                   help="masked margins before the ActiveArea (even pixels)")


def _margins(text):
    try:
        top, left = (int(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--active-area must be TOP,LEFT, got {text!r}") from None
    if top < 0 or left < 0 or top % 2 or left % 2 or max(top, left) > 4096:
        raise argparse.ArgumentTypeError(f"--active-area margins must be even, 0..4096, got {text}")
    return top, left


def _dng_variant(args, spec):
    """(DngVariant or None, spec): the radial variant shades the scene itself."""
    from ..synth.dng_variants import DngVariant
    on = (args.dng_gain_map, args.linearization_table, args.black_delta, args.linear_raw,
          args.active_area)
    if not any(on):
        return None, spec
    if not args.output.lower().endswith(".dng"):
        raise UsageError("--dng-gain-map, --linearization-table, --black-delta, --linear-raw "
                         "and --active-area need a .dng output")
    falloff = 2.0 / 3.0
    if args.dng_gain_map == "radial":
        falloff = spec.vignetting or falloff
        spec = replace(spec, vignetting=0.0)
    return DngVariant(gain_map=args.dng_gain_map, radial_falloff=falloff,
                      linearization_table=args.linearization_table, black_delta=args.black_delta,
                      linear_raw=args.linear_raw, active_area=args.active_area), spec


def synth_specs(args):
    """(SceneSpec, CameraSpec) from the synth options; impossible scenes are refused."""
    if args.preset:
        spec, cam, _ = synth.preset(args.preset)
    else:
        spec, cam = synth.SceneSpec(), synth.CameraSpec()
    w, h = args.size if args.size else (spec.width, spec.height)
    if w * h > args.max_megapixels * 1e6:
        raise UsageError(f"--size {w}x{h} is {w * h / 1e6:.4g} MP, more than the "
                         f"{args.max_megapixels:g} MP budget; give a smaller --size")
    if args.texture_scale is not None and args.texture_scale > min(w, h) / 2:
        raise UsageError(f"--texture-scale {args.texture_scale:g} px is more than half the "
                         f"smaller image side ({min(w, h) // 2} px); give a smaller scale")
    k = args.luminance_ratio if args.luminance_ratio is not None else spec.luminance_ratio
    zen = math.radians(args.sun_zenith) if args.sun_zenith is not None else spec.sun_zenith_rad
    vl = args.sky_view_lit if args.sky_view_lit is not None else spec.sky_view_lit
    vs = args.sky_view_shadow if args.sky_view_shadow is not None else spec.sky_view_shadow
    omega = spec.solid_angle_sr
    if args.solid_angle is not None:
        omega = args.solid_angle
    elif args.ratio is not None:
        omega = sun_solid_angle(args.ratio, k, zen, vl, vs)
        if not omega < 2 * math.pi:  # named in the inputs, not in the cap's 4*pi bound
            raise UsageError(f"--ratio {args.ratio:g} with K {k:g} and the sun {math.degrees(zen):.10g} "
                             f"deg from the zenith means a sun of {omega:.4g} sr, more than the "
                             "whole sky (2*pi sr): give a smaller --ratio, a larger -K or a higher sun")
    radius = cap_half_angle(omega)
    if zen + radius >= math.radians(89.0):
        raise UsageError(f"--sun-zenith {math.degrees(zen):g} deg with a sun "
                         f"{math.degrees(radius):.3g} deg in radius puts the sun's rim within "
                         f"1 deg of the horizon: no shadow edge to render; give a zenith below "
                         f"{89.0 - math.degrees(radius):.4g} deg")
    spec = synth.with_overrides(
        spec, width=w, height=h, solid_angle_sr=omega, luminance_ratio=k, sun_zenith_rad=zen,
        sky_view_lit=vl, sky_view_shadow=vs, texture=args.texture,
        texture_contrast=args.texture_contrast, texture_scale_px=args.texture_scale,
        shadow_fraction=args.shadow_fraction, occluder_height_px=_occluder_px(args),
        vignetting=args.vignetting, gradient=args.gradient, seed=args.seed,
        spectrum=args.spectrum or (None if args.preset else "daylight"),
        camera_model=args.camera_model, surface=args.surface, turbidity=args.turbidity,
        limb_darkening=args.limb_darkening, blur_px=args.blur_px)
    if args.texture in ("noise", "tiles") and args.texture_contrast is None and not spec.texture_contrast:
        spec = synth.with_overrides(spec, texture_contrast=0.2)
    _refuse_ignored(args, spec)
    spec = _spectrum_available(args, spec)
    width = synth.penumbra_width_px(spec.occluder_height_px, zen, radius)
    if not (math.isfinite(width) and 0 < width < spec.width):
        raise UsageError(f"the penumbra would be {width:.4g} px wide in a {spec.width} px wide "
                         "image: no room for lit and shadow regions; lower --occluder-height "
                         "or --sun-zenith")
    noise = synth.NOISE_PRESETS[args.noise] if args.noise else (None, None)
    cam = synth.with_overrides(cam, cfa=args.cfa, clip_fraction=args.clip_fraction,
                               lit_level=args.lit_level, read_noise_dn=noise[1])
    if args.noise:
        cam = replace(cam, gain_e_per_dn=noise[0])
    return spec, cam


def _occluder_px(args):
    """The edge's height in pixels of ground: --occluder-height [m] over the ground scale."""
    scale = getattr(args, "ground_scale", None)
    if args.occluder_height is None:
        if scale is not None and getattr(args, "occluder", "edge") == "edge":
            raise UsageError("--ground-scale turns the edge's --occluder-height [m] into pixels: "
                             "give --occluder-height too, or drop it")
        return None
    return args.occluder_height / (scale or EDGE_GROUND_SCALE)


def _refuse_ignored(args, spec):
    """Synth options that the scene would not use are refused, not silently dropped."""
    unused = []
    if spec.texture == "uniform":
        unused += [o for o, v in (("--texture-contrast", args.texture_contrast),
                                  ("--texture-scale", args.texture_scale)) if v is not None]
    if spec.spectrum != "daylight":
        unused += [o for o, v in (("--camera-model", args.camera_model),
                                  ("--surface", args.surface), ("--turbidity", args.turbidity))
                   if v is not None]
    if unused:
        need = "--texture noise or tiles" if unused[0].startswith("--texture") else "--spectrum daylight"
        raise UsageError(f"{unused[0]} is not used by this scene; add {need} or drop it")
    if args.clip_fraction is not None and args.lit_level is not None:
        raise UsageError("--clip-fraction sets the exposure, so --lit-level would be ignored; "
                         "give one of them")


def _spectrum_available(args, spec):
    """A daylight scene without colour-science/pvlib: the default falls back to the grey world
    (so that the README's ``synth -o a.dng`` runs on the base install), with a note; a daylight
    scene asked for (``--spectrum daylight``, a preset, --camera-model/--surface/--turbidity)
    is refused with the install line before any rendering."""
    if spec.spectrum != "daylight":
        return spec
    missing = synth.spectral_missing()
    if missing is None:
        return spec
    asked = [o for o, v in (("--spectrum daylight", args.spectrum), (f"--preset {args.preset}", args.preset),
                            ("--camera-model", args.camera_model), ("--surface", args.surface),
                            ("--turbidity", args.turbidity)) if v is not None]
    if asked:
        raise UsageError(f"{asked[0]} asks for clear-sky daylight spectra, which need {missing} "
                         f"(not installed): {synth.SPECTRAL_INSTALL}, or give --spectrum grey")
    args.spectrum_note = (f"{missing} is not installed: rendered with --spectrum grey (one colour "
                          f"for sun and sky, every channel the same ratio); {synth.SPECTRAL_INSTALL} "
                          "for the default clear-sky daylight spectra")
    return replace(spec, spectrum="grey")


def _lens(text):
    parts = [p.strip() for p in text.split("|")]
    try:
        make, model, lens_model, focal, f_number = parts
        return make, model, lens_model, float(focal), float(f_number)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--lens must be MAKE|MODEL|LENS|MM|F, got {text!r}") from None


def _gps(text):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals) \
            or abs(vals[0]) > 90 or abs(vals[1]) > 180:
        raise argparse.ArgumentTypeError(f"--gps must be LAT,LON[,ALT] in degrees (and m), got {text!r}")
    return vals


def _capture_time(text):
    """The local capture time, ISO 8601 (or EXIF's YYYY:MM:DD HH:MM:SS), checked before rendering."""
    t = text.strip()
    if re.match(r"^\d{4}:\d{2}:\d{2}", t):
        t = t.replace(":", "-", 2)
    try:
        return dt.datetime.fromisoformat(t)
    except ValueError:
        raise UsageError(f"--capture-time must be a local time like 2026-06-21T12:00:00, got "
                         f"{text!r}") from None


def _exif_offset(text):
    """OffsetTimeOriginal must be +HH:MM within +-14 h (what EXIF and the reader take)."""
    t = text.strip()
    if t.upper() not in ("Z", "UTC", "GMT") and not re.fullmatch(r"[+-]\d{1,2}:?\d{2}", t):
        raise UsageError(f"--exif-utc-offset must look like +02:00 or -07:00, got {text!r}")
    try:
        return parse_utc_offset(t)
    except EstimatorError:
        raise UsageError(f"--exif-utc-offset must be within -14:00 and +14:00 with minutes "
                         f"under 60, got {text!r}") from None


def _exif_args(args):
    """EXIF fields to write from the synth options, or None."""
    exif = {}
    if args.gps:
        exif.update(gps_latitude_deg=args.gps[0], gps_longitude_deg=args.gps[1])
        if len(args.gps) == 3:
            exif["gps_altitude_m"] = args.gps[2]
    if args.capture_time:
        _capture_time(args.capture_time)
        exif["capture_time"] = args.capture_time
    if args.exif_utc_offset:
        _exif_offset(args.exif_utc_offset)
        exif["utc_offset"] = args.exif_utc_offset
    if exif:
        try:
            import exiv2  # noqa: F401  (lazy: optional extra; checked before rendering)
        except ImportError:
            raise UsageError('--gps, --capture-time and --exif-utc-offset write EXIF tags, which '
                             'needs python-exiv2: pip install "sunangle[lenses]"') from None
    if (exif or args.lens or args.write_flat) and not args.output.lower().endswith(".dng"):
        raise UsageError("--lens, --write-flat, --gps, --capture-time and --exif-utc-offset "
                         "need a .dng output")
    return exif or None


def cmd_synth(args, out):
    check_output([args.output], args.force, synth.OUTPUT_EXTENSIONS, "the synth output")
    check_output([synth.sidecar_path(args.output)], args.force)
    exif = _exif_args(args)
    flat_path = os.path.splitext(args.output)[0] + "_flat.dng" if args.write_flat else None
    if flat_path:
        check_output([flat_path], args.force)
    if exif and args.sun_zenith is None and {"gps_latitude_deg", "capture_time",
                                              "utc_offset"} <= set(exif):
        # the scene's sun where the EXIF puts it, so that the photo is consistent
        when = _capture_time(exif["capture_time"]).replace(tzinfo=_exif_offset(exif["utc_offset"]))
        pos = sun_position(when, exif["gps_latitude_deg"], exif["gps_longitude_deg"],
                           exif.get("gps_altitude_m", 0.0))
        args.sun_zenith = math.degrees(pos.zenith_rad)
    spec, cam = synth_specs(args)
    if args.lens:
        spec = replace(spec, lens=args.lens)
    variant, spec = _dng_variant(args, spec)
    command = "sunangle " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if sys.argv[1:] else None
    scene = render_occluder_or_edge(args, spec, cam)
    flat = (flat_path, synth.flat_frame(scene)) if flat_path else None
    img, side = synth.write_scene(scene, args.output, force=args.force, command=command,
                                  exif=exif, flat=flat, dng=variant)
    t = scene.truth()
    if getattr(args, "spectrum_note", None):
        print(f"sunangle synth: note: {args.spectrum_note}", file=sys.stderr)
    print(f"wrote {img} and {side}: ratio {t['ratio']:.6g}, solid angle "
          f"{t['solid_angle_sr']:.4g} sr, K {t['luminance_ratio']:.6g}, sun zenith "
          f"{t['sun_zenith_deg']:.4g} deg, penumbra {t['penumbra_width_px']:.2f} px, "
          f"lit clipped {100 * t['clipped_fraction_lit']:.1f}%", file=out)
    return 0
