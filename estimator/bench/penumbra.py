"""Bench part: the geometric estimate's error against the penumbra's width [px] and the blur."""

from __future__ import annotations

import math
import os

from ..constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from ..errors import EstimatorError
from ..pipeline import measure_photo
from ..synth import scenes as synth

__all__ = ["penumbra_rows", "penumbra_text"]

K = 350_000.0
SCALE = 0.001  # m of ground per px


def penumbra_rows(folder, widths_px, blur_fractions, size=(600, 400), seed=2):
    """One row per penumbra width x blur (a fraction of the width): diameter error, covered, K."""
    rows = []
    truth = math.degrees(SUN_ANGULAR_DIAMETER_RAD)
    for width in widths_px:
        h_px = width / (2 * math.tan(SUN_ANGULAR_DIAMETER_RAD / 2))
        for frac in blur_fractions:
            spec = synth.SceneSpec(width=size[0], height=size[1], solid_angle_sr=SUN_SOLID_ANGLE_SR,
                                   occluder_height_px=h_px, limb_darkening=0.6, luminance_ratio=K,
                                   blur_px=frac * width, seed=seed)
            scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0))
            dng, side = synth.write_scene(scene, os.path.join(folder, "pen.dng"), force=True)
            row = {"width_px": width, "blur_px": frac * width, "diameter_error": float("nan"),
                   "covered": False, "implied_k_error": float("nan"), "flags": ""}
            try:
                res = measure_photo(dng, regions_file=side, luminance_ratio=K,
                                    penumbra=dict(occluder_height_m=h_px * SCALE,
                                                  ground_scale_m_per_px=SCALE))
                d = res.to_dict()
                row["flags"] = ";".join(res.measurement.flag_names)
                if d["geometric_angular_diameter_deg"] is not None:
                    lo, hi = d["geometric_angular_diameter_ci_deg"]
                    row.update(diameter_error=d["geometric_angular_diameter_deg"] / truth - 1,
                               covered=lo <= truth <= hi,
                               implied_k_error=d["implied_luminance_ratio"] / K - 1)
            except EstimatorError as exc:
                row["flags"] = f"error: {exc}"
            rows.append(row)
            os.remove(dng)
            os.remove(side)
    return rows


def penumbra_text(rows):
    """The summary.md section of :func:`penumbra_rows`."""
    lines = ["", "## The sun's size from the penumbra (limb-darkened disk, K = 350000)", "",
             "| penumbra [px] | blur [px] | diameter error | truth in interval | implied K error | flags |",
             "|---:|---:|---:|---|---:|---|"]
    for r in rows:
        err = "no number" if math.isnan(r["diameter_error"]) else f"{100 * r['diameter_error']:+.2f}%"
        kerr = "" if math.isnan(r["implied_k_error"]) else f"{100 * r['implied_k_error']:+.2f}%"
        lines.append(f"| {r['width_px']:g} | {r['blur_px']:.1f} | {err} | {r['covered']} | {kerr} | "
                     f"{r['flags'] or 'none'} |")
    return "\n".join(lines) + "\n"
