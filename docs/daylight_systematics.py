#!/usr/bin/env python
"""Daylight systematics of the lit/shadow ratio measured through a camera's 3x3 matrix.

Simulates every camera in colour-science's sensitivity data (plus the ideal
Luther camera as a reference) under clear-sky SPCTRL2 spectra over sun zenith
0-70 deg, aerosol turbidity, ozone and water vapour, on neutral surfaces,
ColorChecker patches, tilted greys and the 190 rawtoaces patches, and prints
Markdown tables of:

* the error of the camera's luminance ratio ``w . lit / w . shadow`` against
  the true illuminance ratio, as a relative error of the solid angle (which
  is proportional to ``r - 1``, so the error does not depend on the sun's
  strength), for neutral and coloured surfaces, split into the physical
  surface-colour part and the 3x3 (Luther) part;
* the same for the green channel alone, and for other colour matrices;
* the band of per-channel ratio excesses ``q_c = (ratio_c - 1) / (ratio_Y - 1)``
  daylight produces (for the channel_disagreement flag), and how well the
  camera matrix alone predicts it;
* the solid-angle error against the lit patch's u'v' distance from D55, and
  candidate thresholds for a coloured_surface flag.

Usage: ``python docs/daylight_systematics.py [--json FILE]`` (needs
``pip install "sunangle[spectral]"``; a few seconds).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from estimator.colour import spectral as sp  # noqa: E402

ZENITHS_DEG = np.arange(0.0, 71.0, 10.0)
TURBIDITIES = (0.05, 0.1, 0.2, 0.3, 0.5)
OZONE_ATM_CM = (0.25, 0.31, 0.40)
WATER_CM = (0.5, 1.42, 3.0)
DEFAULT_ATMOSPHERE = (0.31, 1.42)   # ozone, water of the default pairs
TILTS_PER_100NM = (-0.1, -0.05, 0.05, 0.1, 0.2, 0.3)
DUV_BINS = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.15, 0.40)
DUV_THRESHOLDS = (0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05)
ERROR_LIMITS = (0.03, 0.05, 0.10)
Q_MARGINS = (0.0, 0.02, 0.05)
NAMED = ("flat grey 0.3", "neutral 5 (.70 D)", "foliage", "green", "red", "blue", "yellow",
         "blue sky", "dark skin")


# ------------------------------------------------------------------ inputs
def daylight_ensemble(wl):
    """Direct and diffuse spectra (P, N) and their (zenith, turbidity, ozone, water)."""
    direct, diffuse, meta = [], [], []
    for tau in TURBIDITIES:
        for oz in OZONE_ATM_CM:
            for w in WATER_CM:
                d = sp.daylight_spectra(ZENITHS_DEG, aerosol_turbidity_500nm=tau,
                                        ozone_atm_cm=oz, precipitable_water_cm=w,
                                        wavelengths_nm=wl)
                direct.append(d.direct_w_m2_nm)
                diffuse.append(d.diffuse_w_m2_nm)
                meta += [(z, tau, oz, w) for z in ZENITHS_DEG]
    return np.concatenate(direct), np.concatenate(diffuse), np.array(meta)


def surface_set(wl):
    """Reflectances (M, N), names and group labels."""
    refl, names, groups = [np.full(wl.shape, 0.3)], ["flat grey 0.3"], ["neutral"]
    _, cc, cc_names = sp.training_reflectances("colorchecker", wavelengths_nm=wl)
    for r, n in zip(cc, cc_names):
        refl.append(r)
        names.append(n)
        groups.append("neutral" if n.startswith(("white", "neutral", "black")) else
                      "ColorChecker colour")
    # near-neutral materials (concrete, sand, asphalt) redden or blue gently
    for k in TILTS_PER_100NM:
        refl.append(0.3 * (1.0 + k * (wl - 560.0) / 100.0))
        names.append(f"tilted grey {k:+.2f}/100 nm")
        groups.append("tilted grey")
    _, r190, n190 = sp.training_reflectances("rawtoaces190", wavelengths_nm=wl)
    refl += list(r190)
    names += [f"rawtoaces {n}" for n in n190]
    groups += ["rawtoaces 190"] * len(n190)
    return np.array(refl), names, np.array(groups)


def simulate(sens, matrix, wl, direct, diffuse, refl):
    """Raw responses (P, M, 3) of every surface under every pair, and the camera's ratio."""
    lit = sp.channel_responses((direct + diffuse)[:, None], refl, sens, wavelengths_nm=wl)
    shadow = sp.channel_responses(diffuse[:, None], refl, sens, wavelengths_nm=wl)
    w = sp.luminance_weights(matrix)
    return lit, shadow, (lit @ w) / (shadow @ w)


def omega_error(ratio, truth):
    """Relative solid-angle error of using `ratio` for `truth` (open sky: Omega ~ r - 1)."""
    return (ratio - 1.0) / (truth - 1.0) - 1.0


# --------------------------------------------------------------- formatting
STATS_HEAD = "median / 95th pct abs / max abs"


def stats(x):
    a = np.abs(x)
    return f"{np.median(x):+.2%} / {np.percentile(a, 95):.2%} / {a.max():.2%}"


def span(x):
    return f"{x.min():+.2%} .. {x.max():+.2%}"


def band(x):
    return f"{x.min():.3f} .. {np.median(x):.3f} .. {x.max():.3f}"


def table(title, header, rows):
    out = [f"\n#### {title}\n", "| " + " | ".join(header) + " |",
           "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def short_name(cam):
    if cam == sp.LUTHER_CAMERA:
        return "Luther (CIE CMFs)"
    return cam.replace(" (NPL)", "").replace(" (rawtoaces)", "")


def xy_of(x):
    return x[..., :2] / x.sum(-1, keepdims=True)


# ----------------------------------------------------------------- report
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="also write the summary numbers to this file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    import colour  # the spectral extra: needed by estimator.colour.spectral anyway
    wl = sp.WAVELENGTHS_NM
    direct, diffuse, meta = daylight_ensemble(wl)
    refl, names, groups = surface_set(wl)
    xyz_d = sp.tristimulus_XYZ(direct, wavelengths_nm=wl)
    xyz_s = sp.tristimulus_XYZ(diffuse, wavelengths_nm=wl)
    xyz_lit = xyz_d + xyz_s
    r_true = xyz_lit[:, 1] / xyz_s[:, 1]
    rt = r_true[:, None]
    # reflected luminance ratio: what a perfect (Luther) camera measures
    y_lit = sp.tristimulus_XYZ(refl[None] * (direct + diffuse)[:, None], wavelengths_nm=wl)[..., 1]
    y_sh = sp.tristimulus_XYZ(refl[None] * diffuse[:, None], wavelengths_nm=wl)[..., 1]
    r_refl = y_lit / y_sh
    eps_phys = omega_error(r_refl, rt)
    neutral = groups == "neutral"
    chromatic = groups == "ColorChecker colour"
    default = (meta[:, 2] == DEFAULT_ATMOSPHERE[0]) & (meta[:, 3] == DEFAULT_ATMOSPHERE[1])

    def cct(x):
        return colour.temperature.xy_to_CCT_McCamy1992(xy_of(x))

    out = [f"Daylight ensemble: {len(meta)} sun/sky pairs (zenith {ZENITHS_DEG[0]:g}-"
           f"{ZENITHS_DEG[-1]:g} deg step 10; aerosol turbidity at 500 nm "
           f"{', '.join(map(str, TURBIDITIES))}; ozone {', '.join(map(str, OZONE_ATM_CM))} "
           f"atm-cm; water {', '.join(map(str, WATER_CM))} cm); {len(names)} surfaces "
           f"(flat grey, 24 ColorChecker, {len(TILTS_PER_100NM)} tilted greys, 190 rawtoaces); "
           f"grid {wl[0]:g}-{wl[-1]:g} nm step {wl[1] - wl[0]:g}; colour matrices fitted on the "
           "ColorChecker under D65, white preserving, unless said otherwise."]
    rows = []
    for label, x in (("direct sun (horizontal)", xyz_d), ("sky (diffuse)", xyz_s),
                     ("sun + sky (lit patch)", xyz_lit)):
        c, k = xy_of(x), cct(x)
        rows.append([label, f"{c[:, 0].min():.4f} .. {c[:, 0].max():.4f}",
                     f"{c[:, 1].min():.4f} .. {c[:, 1].max():.4f}",
                     f"{k.min():.0f} .. {np.median(k):.0f} .. {k.max():.0f}"])
    out.append(table("Daylight chromaticities (CIE 1931 xy; CCT by McCamy)",
                     ["light", "x", "y", "CCT min .. median .. max [K]"], rows))
    corner = default & np.isin(meta[:, 0], (0, 70)) & np.isin(meta[:, 1], (0.05, 0.5))
    out.append(table("Corner daylight pairs (default ozone 0.31, water 1.42): enough for the "
                     "camera-adaptive channel band", ["zenith", "turbidity", "direct xy", "sky xy"],
                     [[f"{m[0]:g}", f"{m[1]:g}", "%.4f, %.4f" % tuple(xy_of(d)),
                       "%.4f, %.4f" % tuple(xy_of(s))]
                      for m, d, s in zip(meta[corner], xyz_d[corner], xyz_s[corner])]))
    out.append(f"\nNatural illuminance ratio E_lit/E_shadow (SPCTRL2's own sun, open sky): "
               f"{band(r_true)} (min .. median .. max).")
    out.append(f"\nPhysical surface-colour part, any camera (reflected luminance ratio "
               f"against illuminance ratio), solid-angle error, {STATS_HEAD} [range]: "
               f"neutrals {stats(eps_phys[:, neutral])} [{span(eps_phys[:, neutral])}]; "
               f"tilted greys {stats(eps_phys[:, groups == 'tilted grey'])} "
               f"[{span(eps_phys[:, groups == 'tilted grey'])}]; ColorChecker colours "
               f"{stats(eps_phys[:, chromatic])} [{span(eps_phys[:, chromatic])}]; rawtoaces 190 "
               f"{stats(eps_phys[:, groups == 'rawtoaces 190'])}.")

    summary = {"pairs": int(len(meta)), "surfaces": int(len(names)), "cameras": {},
               "daylight_xy_default_atmosphere": [
                   {"zenith_deg": float(m[0]), "turbidity": float(m[1]),
                    "direct_xy": [round(float(v), 5) for v in xy_of(d)],
                    "sky_xy": [round(float(v), 5) for v in xy_of(s)]}
                   for m, d, s in zip(meta[default], xyz_d[default], xyz_s[default])]}
    rows_neu, rows_zen, rows_g, rows_var, rows_col, rows_named = [], [], [], [], [], []
    rows_q, rows_pred = [], []
    pooled = {"duv": [], "err": [], "duv_vec": []}
    for cam in sp.camera_names() + [sp.LUTHER_CAMERA]:
        name = short_name(cam)
        cs = summary["cameras"].setdefault(name, {})
        _, sens = sp.camera_sensitivities(cam, wavelengths_nm=wl)
        m = sp.fit_xyz_to_camera(sens, illuminant="D65", wavelengths_nm=wl).xyz_to_camera
        lit, shadow, cam_ratio = simulate(sens, m, wl, direct, diffuse, refl)
        ratios = lit / shadow
        eps = omega_error(cam_ratio, rt)                     # camera's way, total
        eps_3x3 = omega_error(cam_ratio, r_refl)             # against what Luther would see
        eps_g = omega_error(ratios[..., 1], rt)
        qhat = (ratios - 1) / (cam_ratio[..., None] - 1)     # as a measurement sees them
        duv = sp.surface_chroma_duv(lit, m)
        e_n = eps[:, neutral]
        cs["xyz_to_camera_D65"] = np.round(m, 4).tolist()
        cs["neutral_omega_error"] = {"median": float(np.median(e_n)),
                                     "p95_abs": float(np.percentile(abs(e_n), 95)),
                                     "min": float(e_n.min()), "max": float(e_n.max())}
        rows_neu.append([name, stats(e_n), span(e_n),
                         stats(cam_ratio[:, neutral] / rt - 1)])
        sel = default & (meta[:, 1] == 0.1)
        rows_zen.append([name] + [f"{e:+.2%}" for e in eps[sel, 0]])
        rows_g.append([name, stats(eps_g[:, neutral]), span(eps_g[:, neutral]),
                       stats(eps_g[:, chromatic])])
        rows_col.append([name, stats(eps[:, chromatic]), span(eps[:, chromatic]),
                         stats(eps_3x3[:, chromatic]), stats(eps[:, groups == "tilted grey"]),
                         stats(eps[:, groups == "rawtoaces 190"])])

        # other matrices a photo may carry
        fits = {"D55 fit": dict(illuminant="D55"), "A fit": dict(illuminant="A"),
                "not white preserving": dict(white_preserving=False),
                "fit in camera space": dict(space="camera"),
                "190-patch training": dict(training="rawtoaces190")}
        mats = {k: sp.fit_xyz_to_camera(sens, wavelengths_nm=wl, **kw).xyz_to_camera
                for k, kw in fits.items()}
        k_lit = cct(xyz_lit)
        # a DNG reader blends ColorMatrix1 (A) and 2 (D65) at the scene's CCT
        w_dng = np.array([sp.luminance_weights(sp.interpolate_color_matrix(
            mats["A fit"], m, sp.light_source_cct_k(17), sp.light_source_cct_k(21), k))
            for k in k_lit])
        c_dng = (np.einsum("pmc,pc->pm", lit[:, neutral], w_dng)
                 / np.einsum("pmc,pc->pm", shadow[:, neutral], w_dng))
        vrow = [name, f"{np.median(e_n):+.2%} / {abs(e_n).max():.2%}"]
        for ev in [omega_error(c_dng, rt)] + [
                omega_error((lit[:, neutral] @ sp.luminance_weights(mv))
                            / (shadow[:, neutral] @ sp.luminance_weights(mv)), rt)
                for mv in mats.values()]:
            vrow.append(f"{np.median(ev):+.2%} / {abs(ev).max():.2%}")
        rows_var.append(vrow)

        i30 = np.flatnonzero(sel & (meta[:, 0] == 30))[0]
        for n in NAMED:
            j = names.index(n)
            rows_named.append([name, n, f"{duv[i30, j]:.3f}", f"{eps_phys[i30, j]:+.1%}",
                               f"{eps_3x3[i30, j]:+.1%}", f"{eps[i30, j]:+.1%}",
                               f"{eps_g[i30, j]:+.1%}",
                               " / ".join(f"{v:.2f}" for v in ratios[i30, j]),
                               f"{cam_ratio[i30, j]:.2f}"])

        # channel excess ratios and the matrix-only (camera-adaptive) band
        q_pred = sp.channel_excess_ratios(m, xyz_d, xyz_s)           # (P, 3)
        lo, hi = q_pred.min(0), q_pred.max(0)
        for label, mask in (("neutral", neutral), ("all", np.ones_like(neutral))):
            qq = qhat[:, mask].reshape(-1, 3)
            inside = [f"{np.mean(np.all((qq >= lo - d) & (qq <= hi + d), axis=1)):.1%}"
                      for d in Q_MARGINS]
            rows_q.append([name, label] + [band(qq[:, c]) for c in range(3)] + inside)
            cs[f"q_band_{label}"] = [[float(qq[:, c].min()), float(qq[:, c].max())]
                                     for c in range(3)]
        dq = qhat[:, neutral] - q_pred[:, None]
        qc = q_pred[corner]
        rows_pred.append([name] + [f"{lo[c]:.3f} .. {hi[c]:.3f}" for c in range(3)]
                         + [f"{qc[:, c].min():.3f} .. {qc[:, c].max():.3f}" for c in range(3)]
                         + [f"{np.median(dq[..., c]):+.3f} / {abs(dq[..., c]).max():.3f}"
                            for c in range(3)])
        cs["q_predicted_band"] = [[float(lo[c]), float(hi[c])] for c in range(3)]
        if cam != sp.LUTHER_CAMERA and "Sigma" not in cam:   # Bayer cameras, pooled
            pooled["duv"].append(duv.ravel())
            pooled["err"].append(eps.ravel())
            d55_uv = sp.chromaticity_uv(np.array([sp.D55_XY[0], sp.D55_XY[1],
                                                  1 - sum(sp.D55_XY)]) / sp.D55_XY[1])
            pooled["duv_vec"].append((sp.chromaticity_uv(lit @ np.linalg.inv(m).T)
                                      - d55_uv).reshape(-1, 2))
        if "Sigma" in cam:
            sig = (duv.ravel(), eps.ravel())

    out.append(table("Neutral surfaces (flat grey + 6 ColorChecker neutrals): camera's "
                     "luminance ratio against the illuminance ratio",
                     ["camera", f"solid angle, {STATS_HEAD}", "solid angle, range",
                      f"ratio itself, {STATS_HEAD}"], rows_neu))
    out.append(table("Flat grey, turbidity 0.1, default ozone/water: solid-angle error "
                     "against sun zenith", ["camera"] + [f"{z:g} deg" for z in ZENITHS_DEG],
                     rows_zen))
    out.append(table("Green channel alone: solid-angle error",
                     ["camera", f"neutral, {STATS_HEAD}", "neutral, range",
                      f"ColorChecker colours, {STATS_HEAD}"], rows_g))
    out.append(table("Other colour matrices, neutral surfaces: solid-angle error "
                     "(median / max abs)",
                     ["camera", "D65 fit (default)", "A & D65 blended at the lit CCT (DNG)",
                      *fits], rows_var))
    out.append(table("Coloured surfaces: solid-angle error of the camera's way",
                     ["camera", f"ColorChecker colours, {STATS_HEAD}", "same, range",
                      "same, 3x3 part only", "tilted greys", "rawtoaces 190"], rows_col))
    out.append(table("Named surfaces, zenith 30 deg, turbidity 0.1 (solid-angle errors)",
                     ["camera", "surface", "duv", "physical", "3x3", "total", "green alone",
                      "R / G / B ratios", "camera luminance ratio"], rows_named))
    out.append(f"\n(true illuminance ratio of that pair: {r_true[i30]:.3f})")
    out.append(table("Channel excess ratios q_c = (ratio_c - 1)/(camera luminance ratio - 1) "
                     "over the daylight ensemble (min .. median .. max), and the share of "
                     "cases inside the matrix-predicted band widened by "
                     + ", ".join(f"{d:g}" for d in Q_MARGINS),
                     ["camera", "surfaces", "R", "G", "B"]
                     + [f"inside +{d:g}" for d in Q_MARGINS], rows_q))
    out.append(table("Matrix-predicted q_c band (channel_excess_ratios over the ensemble's "
                     "daylight XYZ), the same from 4 corner pairs only (zenith 0/70 x "
                     "turbidity 0.05/0.5), and measured-minus-predicted q_c on neutral "
                     "surfaces (median / max abs)",
                     ["camera", "R", "G", "B", "R corners", "G corners", "B corners",
                      "dR", "dG", "dB"], rows_pred))

    # coloured-surface rule: error against u'v' distance from D55
    duv, err = np.concatenate(pooled["duv"]), np.concatenate(pooled["err"])
    rows = []
    for lo_, hi_ in zip(DUV_BINS[:-1], DUV_BINS[1:]):
        k = (duv >= lo_) & (duv < hi_)
        a = np.abs(err[k])
        rows.append([f"{lo_:.2f} .. {hi_:.2f}", int(k.sum()), f"{np.median(a):.2%}",
                     f"{np.percentile(a, 95):.2%}", f"{np.percentile(a, 99):.2%}",
                     f"{a.max():.2%}"] + [f"{np.mean(a > e):.1%}" for e in ERROR_LIMITS])
    out.append(table("Solid-angle error against the lit patch's u'v' distance from D55 "
                     "(Nikon and Canon pooled, every surface and daylight pair)",
                     ["duv", "N", "median abs", "95th pct abs", "99th pct abs", "max abs"]
                     + [f"share > {e:.0%}" for e in ERROR_LIMITS], rows))
    rows = []
    summary["coloured_thresholds"] = []
    for thr in DUV_THRESHOLDS:
        ok, flag = duv < thr, duv >= thr
        a = np.abs(err)
        row = [f"{thr:.3f}", f"{flag.mean():.1%}", f"{np.percentile(a[ok], 99):.2%}",
               f"{a[ok].max():.2%}"] + [f"{np.mean(flag[a > e]):.1%}" for e in ERROR_LIMITS]
        s_ok = sig[0] < thr
        row.append(f"{np.abs(sig[1][s_ok]).max():.2%}" if s_ok.any() else "-")
        rows.append(row)
        summary["coloured_thresholds"].append(
            {"duv": thr, "flagged": float(flag.mean()),
             "p99_abs_unflagged": float(np.percentile(a[ok], 99)),
             "max_abs_unflagged": float(a[ok].max())})
    out.append(table("Candidate coloured_surface thresholds (flag when duv >= threshold), "
                     "Nikon and Canon pooled",
                     ["threshold", "flagged", "99th pct abs error unflagged",
                      "max abs error unflagged"]
                     + [f"caught of errors > {e:.0%}" for e in ERROR_LIMITS]
                     + ["Sigma: max abs unflagged"], rows))
    uv = np.concatenate(pooled["duv_vec"])
    low = duv < 0.08
    coef = np.linalg.lstsq(np.c_[np.ones(low.sum()), uv[low]], err[low], rcond=None)[0]
    res = err[low] - np.c_[np.ones(low.sum()), uv[low]] @ coef
    out.append(f"\nLow-chroma error model (duv < 0.08, Nikon and Canon pooled): solid-angle "
               f"error = {coef[0]:+.4f} {coef[1]:+.3f} du' {coef[2]:+.3f} dv' (du', dv' from "
               f"D55); residual 95th pct abs {np.percentile(abs(res), 95):.2%}, max "
               f"{abs(res).max():.2%}.")
    pred = np.c_[np.ones(len(err)), uv] @ coef
    rows = []
    for thr in (0.02, 0.03, 0.04):
        flag = np.abs(pred) >= thr
        a = np.abs(err)
        rows.append([f"{thr:.2f}", f"{flag.mean():.1%}", f"{np.percentile(a[~flag], 99):.2%}",
                     f"{a[~flag].max():.2%}"] + [f"{np.mean(flag[a > e]):.1%}"
                                                 for e in ERROR_LIMITS])
    out.append(table("Alternative rule: flag when the model's |predicted error| >= threshold",
                     ["threshold", "flagged", "99th pct abs error unflagged",
                      "max abs error unflagged"]
                     + [f"caught of errors > {e:.0%}" for e in ERROR_LIMITS], rows))
    summary["low_chroma_error_model"] = [float(c) for c in coef]
    out.append(f"\n(run time {time.perf_counter() - t0:.1f} s)")
    print("\n".join(out))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + "\n")


if __name__ == "__main__":
    main()
