"""Bench part: the geometric estimate's error against the penumbra's width [px] and the blur."""

from __future__ import annotations

import math
import os

from ..constants import SUN_ANGULAR_DIAMETER_RAD, SUN_SOLID_ANGLE_SR
from ..errors import EstimatorError
from ..penumbra import profile as P
from ..pipeline import measure_photo
from ..synth import scenes as synth

__all__ = ["penumbra_rows", "penumbra_text", "coverage_rows", "coverage_table"]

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


def _edge_case(width, frac, u_true, seed, *, theta, rows=160, noise=0.01, angle=0.07):
    """A rendered edge (render_edge: the exact model box-integrated) and its geometry."""
    alpha = SUN_ANGULAR_DIAMETER_RAD / 2
    H = width / P.penumbra_width(1.0, theta, alpha)
    half = int(max(40, 1.2 * width + 5 * frac * width + 20))
    img = P.render_edge((rows, 2 * half + 20), alpha=alpha, H_px=H, theta=theta, u=u_true,
                        blur_px=frac * width, edge_angle=angle, levels=(0.2, 1.0),
                        noise_sd=noise, seed=seed)
    return img, half, H, alpha


def coverage_rows(widths_px=(10, 20, 50, 100), blur_fractions=(0.0, 0.1, 0.2, 0.3),
                  u_true=(0.4, 0.6, 0.8), draws=10, *, u_fit=None, u_range=None,
                  theta_deg=30.0, seed=0):
    """The penumbra interval's coverage of the true radius over widths, blurs and limb darkening.

    Each case: a rendered edge (160 px along it, noise 1 % of the lit level, lit/shadow 5,
    ``theta_deg``), found by ``find_edge``, profiled in 1 px bins, fitted with the blur free
    and the limb darkening ``u_fit`` (default the fit's) +- ``u_range`` (default the fit's),
    ``draws`` noise realisations. One row per draw: width, blur fraction, u, error of alpha,
    covered, half-width, flagged.
    """
    theta = math.radians(theta_deg)
    kw = {} if u_fit is None else {"u": u_fit}
    if u_range is not None:
        kw["u_range"] = u_range
    out = []
    for width in widths_px:
        for frac in blur_fractions:
            for u in u_true:
                for k in range(draws):
                    img, half, H, alpha = _edge_case(width, frac, u, seed + 1000 * k, theta=theta)
                    edge = P.find_edge(img)
                    prof = P.measure_profile(img, None, edge.point, edge.angle_rad, bin_px=1.0,
                                             half_length=half)
                    fit = P.fit_penumbra(prof, H=H * 1e-3, theta=theta, ground_scale=1e-3, **kw)
                    row = {"width_px": width, "blur_fraction": frac, "u": u, "draw": k,
                           "flagged": fit.alpha_rad is None, "error": float("nan"),
                           "covered": False, "half_width": float("nan")}
                    if fit.alpha_rad is not None:
                        lo, hi = fit.alpha_ci_rad
                        row.update(error=float(fit.alpha_rad / alpha - 1),
                                   covered=bool(lo <= alpha <= hi),
                                   half_width=float((hi - lo) / 2 / alpha))
                    out.append(row)
    return out


def coverage_table(rows):
    """Markdown: per width x blur, over the u values and draws: mean and sd of the error,
    mean half-width, covered / unflagged."""
    lines = ["| width [px] | blur / width | u | flagged | mean error | sd | half-width | covered |",
             "|---|---|---|---|---|---|---|---|"]
    keys = dict.fromkeys((r["width_px"], r["blur_fraction"]) for r in rows)
    for w, f in keys:
        rs = [r for r in rows if (r["width_px"], r["blur_fraction"]) == (w, f)]
        ok = [r for r in rs if not r["flagged"]]
        us = sorted({r["u"] for r in rs})
        if ok:
            e = [r["error"] for r in ok]
            m = sum(e) / len(e)
            sd = math.sqrt(sum((x - m) ** 2 for x in e) / max(len(e) - 1, 1))
            hw = sum(r["half_width"] for r in ok) / len(ok)
            cov = sum(r["covered"] for r in ok)
            lines.append(f"| {w:g} | {f:g} | {us[0]:g}-{us[-1]:g} | {len(rs) - len(ok)}/{len(rs)} | "
                         f"{100 * m:+.2f} % | {100 * sd:.2f} % | {100 * hw:.2f} % | "
                         f"{cov}/{len(ok)} ({100 * cov / len(ok):.0f} %) |")
        else:
            lines.append(f"| {w:g} | {f:g} | {us[0]:g}-{us[-1]:g} | {len(rs)}/{len(rs)} | - | - | - | - |")
    return "\n".join(lines)
