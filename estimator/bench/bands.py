"""Bench part: the solid angle on a clear day by band, on spectral scenes (grey and coloured
surfaces, a few sun zeniths): why the ratio is measured in luminance."""

from __future__ import annotations

import math
import os
from dataclasses import replace

from ..colour.bands import BANDS
from ..errors import EstimatorError
from ..pipeline import measure_photo
from ..scene.model import SceneInputs
from ..synth import scenes as synth

__all__ = ["band_rows", "band_summary", "SURFACES"]

#: Surfaces of the band bench: greys, then colours from neutral-ish to saturated.
SURFACES = ("grey", "neutral 5 (.70 D)", "foliage", "dark skin", "blue sky", "red")


def band_rows(folder, size, zeniths_deg, surfaces=SURFACES, bands=BANDS, seed=1):
    """One row per scene x band: relative solid-angle error, covered, flags."""
    w, h = size
    base = synth.SceneSpec(width=w, height=h, spectrum="daylight", solid_angle_sr=6.8e-5,
                           occluder_height_px=0.5 * h, seed=seed)
    rows = []
    for zen in zeniths_deg:
        for surface in surfaces:
            spec = replace(base, sun_zenith_rad=math.radians(zen), surface=surface)
            scene = synth.render_scene(spec, synth.CameraSpec(lit_level=0.2))
            dng, side = synth.write_scene(scene, os.path.join(folder, "band.dng"), force=True)
            truth = scene.truth()["solid_angle_sr"]
            for band in bands:
                try:
                    res = measure_photo(dng, regions_file=side, band=band,
                                        scene=SceneInputs(sun_zenith_rad=spec.sun_zenith_rad))
                except EstimatorError as exc:
                    rows.append({"zenith_deg": zen, "surface": surface, "band": band,
                                 "rel_error": float("nan"), "covered": False,
                                 "flags": f"error: {exc}"})
                    continue
                ci = res.estimate.solid_angle_ci_sr
                rows.append({"zenith_deg": zen, "surface": surface, "band": band,
                             "rel_error": res.estimate.solid_angle_sr / truth - 1.0,
                             "covered": bool(ci and ci[0] <= truth <= ci[1]),
                             "flags": ";".join(res.measurement.flag_names)})
            os.remove(dng)
            os.remove(side)
    return rows


def band_summary(rows):
    """Per band and surface kind (grey / coloured): mean and max |error|, coverage, flagged share."""
    out = []
    for band in dict.fromkeys(r["band"] for r in rows):
        for kind, pick in (("grey", lambda s: s in ("grey", "neutral 5 (.70 D)")),
                           ("coloured", lambda s: s not in ("grey", "neutral 5 (.70 D)"))):
            rs = [r for r in rows if r["band"] == band and pick(r["surface"])
                  and math.isfinite(r["rel_error"])]
            if not rs:
                continue
            errs = [abs(r["rel_error"]) for r in rs]
            bad = [r for r in rs if abs(r["rel_error"]) > 0.03]
            out.append({"band": band, "surfaces": kind, "scenes": len(rs),
                        "mean_abs_error": sum(errs) / len(errs), "max_abs_error": max(errs),
                        "coverage": sum(r["covered"] for r in rs) / len(rs),
                        "over_3pct_unflagged": sum("coloured_surface" not in r["flags"]
                                                   for r in bad)})
    return out
