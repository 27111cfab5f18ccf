"""``sunangle synth --occluder plate|box|wall``: a real occluder under a sky (issue 25).

The default ``--occluder edge`` is synth's idealised half-plane (:func:`render_scene`);
the others render :func:`estimator.synth.occluded.render_occluded`, grey light only.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

from ..synth import scenes as synth
from ..synth.occluded import OCCLUDERS, OccluderSpec, render_occluded
from .args import DEG, UsageError, choice, number, sky_type

__all__ = ["add_occluder_arguments", "render"]


def _size(text):
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        vals = []
    if len(vals) not in (1, 3) or not all(math.isfinite(v) and 0 < v <= 1e3 for v in vals):
        raise argparse.ArgumentTypeError(f"--occluder-size must be W,L,H (plate, box) or H (wall), "
                                         f"metres in (0, 1000], got {text!r}")
    return tuple(vals)


def add_occluder_arguments(y):
    """The real-occluder options of ``sunangle synth``."""
    y.add_argument("--occluder", default="edge", **choice(("edge",) + OCCLUDERS),
                   help="edge (default: the idealised half-plane at --occluder-height px), or a "
                   "real occluder under --sky: plate (horizontal, at a height), box (standing on "
                   "the ground), wall (east-west, the sun in the south); the sidecar holds its "
                   "geometry and the true sky fractions F and view factors V per region")
    y.add_argument("--occluder-size", type=_size, metavar="W,L,H",
                   help="plate or box width (east-west), length (north-south) and height; a "
                   "wall's height alone (default 0.3,0.3,1 or 1) [m]")
    y.add_argument("--ground-scale", type=number("the ground scale", 0, 1, "m/px", lo_open=True),
                   metavar="M_PER_PX", help="ground distance per pixel of a real-occluder scene, "
                   "or of the edge's --occluder-height (default 0.003) [m/px]")
    y.add_argument("--sky", type=sky_type, metavar="SKY", help="sky of a real-occluder scene: "
                   "uniform (default, as measure assumes), clear (CIE type 12: measure it with "
                   "--sky clear --sun-azimuth DEG) or cie:N")
    y.add_argument("--sun-azimuth", type=number("the sun azimuth", -360, 360, **DEG),
                   metavar="DEG", help="sun azimuth east of north of a real-occluder scene "
                   "(default 180: the shadow falls up the image) [deg]")


#: Sun zenith of a wall or box scene when --sun-zenith is not given (at 0 the shadow is
#: under the occluder, out of a downward camera's sight). [deg]
DEFAULT_STANDING_ZENITH_DEG = 30.0

_OWN = ("occluder_size", "sky", "sun_azimuth")  # --ground-scale also scales the edge's height
#: Options an occluder scene does not render, and what they are for.
_NOT_RENDERED = (("sky_view_lit", "--sky-view-lit"), ("sky_view_shadow", "--sky-view-shadow"),
                 ("shadow_fraction", "--shadow-fraction"), ("occluder_height", "--occluder-height"),
                 ("ratio", "--ratio"), ("clip_fraction", "--clip-fraction"), ("lens", "--lens"),
                 ("vignetting", "--vignetting"), ("gradient", "--gradient"),
                 ("limb_darkening", "--limb-darkening"), ("blur_px", "--blur-px"))


def render(args, spec, cam):
    """The scene `sunangle synth` writes: the edge scene, or a real occluder's."""
    kind = getattr(args, "occluder", "edge")
    if kind == "edge":
        given = [o for o in _OWN if getattr(args, o, None) is not None]
        if given:
            raise UsageError(f"--{given[0].replace('_', '-')} is for a real occluder: add "
                             "--occluder plate, box or wall, or drop it")
        return synth.render_scene(spec, cam)
    bad = [flag for name, flag in _NOT_RENDERED if getattr(args, name, None) not in (None, 0, 0.0)]
    if bad:
        raise UsageError(f"{bad[0]} is not used by an --occluder {kind} scene (its sky fractions "
                         "come from the geometry); drop it")
    if args.spectrum == "daylight" or args.preset:
        raise UsageError(f"--occluder {kind} renders grey light only: drop --spectrum daylight / "
                         "--preset")
    size = args.occluder_size or ((1.0,) if kind == "wall" else (0.3, 0.3, 1.0))
    if (len(size) == 1) != (kind == "wall"):
        raise UsageError(f"--occluder-size for a {kind} is "
                         f"{'H' if kind == 'wall' else 'W,L,H'} in metres")
    w, l, h = (0.0, 0.0, size[0]) if kind == "wall" else size
    if kind in ("wall", "box") and args.sun_zenith is None:
        # a sun at the zenith hides a wall's or a box's shadow under it: a sun that casts one
        spec = replace(spec, sun_zenith_rad=math.radians(DEFAULT_STANDING_ZENITH_DEG))
    # the uniform sky by default, as `measure` assumes: a sidecar measured as is holds the truth
    occ = OccluderSpec(kind=kind, width=w, length=l, height=h, sky=args.sky or "uniform",
                       sun_azimuth_deg=args.sun_azimuth if args.sun_azimuth is not None else 180.0,
                       ground_scale_m_per_px=args.ground_scale or 0.003)
    return render_occluded(replace(spec, spectrum="grey"), cam, occ)
