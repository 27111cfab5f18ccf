"""Bench part: vignetting corrected by each option (none, the fit method, a flat frame, the
lens profile), with the lit region near the optical axis and the shadow at the frame's edge."""

from __future__ import annotations

import os
from dataclasses import replace

from ..errors import EstimatorError
from ..measure.regions import Rect
from ..pipeline import measure_photo
from ..synth import scenes as synth

__all__ = ["vignetting_rows", "vignetting_text", "BENCH_LENS"]

#: A lens lensfun knows (the Canon kit zoom at its widest): vignetting from its profile.
BENCH_LENS = ("Canon", "Canon EOS 600D", "Canon EF-S 18-55mm f/3.5-5.6 IS", 18.0, 5.6)


def _cases(levels):
    yield "lens profile", None, BENCH_LENS
    for v in levels:
        yield f"fall-off {v:g}", v, None


def vignetting_rows(folder, size, levels=(0.3, 0.6)):
    """One row per vignetting x correction: the relative error of the ratio and the flags."""
    w, h = size
    lit = [Rect(int(0.55 * w), int(0.35 * h), int(0.7 * w), int(0.65 * h))]
    shadow = [Rect(int(0.03 * w), int(0.03 * h), int(0.3 * w), int(0.97 * h))]
    rows = []
    for name, fall_off, lens in _cases(levels):
        spec = replace(synth.SceneSpec(width=w, height=h, occluder_height_px=0.5 * h, seed=5),
                       vignetting=fall_off or 0.0, lens=lens)
        try:
            scene = synth.render_scene(spec, synth.CameraSpec(lit_level=0.3))
        except ImportError:  # no lensfunpy: the lens case cannot be rendered
            continue
        dng = os.path.join(folder, "vig.dng")
        flat = os.path.join(folder, "vig_flat.dng")
        synth.write_scene(scene, dng, force=True, flat=(flat, synth.flat_frame(scene)))
        options = [("none", {}), ("fit method", {"method": "fit"}),
                   ("flat frame", {"vignetting": "flat", "flat": flat})]
        if lens is not None:
            options.append(("lens profile", {"vignetting": "lensfun"}))
        for label, kw in options:
            try:
                res = measure_photo(dng, lit=lit, shadow=shadow, **kw)
                err, flags = res.measurement.ratio / spec.ratio - 1.0, res.measurement.flag_names
            except (EstimatorError, ImportError) as exc:
                err, flags = float("nan"), [f"error: {exc}"]
            rows.append({"vignetting": name, "correction": label, "rel_error": err,
                         "flags": ";".join(flags)})
        for p in (dng, flat, synth.sidecar_path(dng)):
            os.remove(p)
    return rows


def vignetting_text(rows):
    """The summary.md section of :func:`vignetting_rows`."""
    lines = ["", "## Vignetting corrected by each option (lit region on axis, shadow at the edge)",
             "", "| vignetting | correction | ratio error | flags |", "|---|---|---:|---|"]
    for r in rows:
        lines.append(f"| {r['vignetting']} | {r['correction']} | {100 * r['rel_error']:+.2f}% | "
                     f"{r['flags'] or 'none'} |")
    return "\n".join(lines) + "\n"
