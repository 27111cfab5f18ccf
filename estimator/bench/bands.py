"""Bench part: the solid angle on a clear day by band, on spectral scenes (grey and coloured
surfaces, a few sun zeniths): why the ratio is measured in luminance; and the calibration
of the luminance band's systematic against the channels' spread (:func:`spread_calibration`)."""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np

from ..colour import spectral as sp
from ..colour.bands import BANDS
from ..errors import EstimatorError
from ..pipeline import measure_photo
from ..scene.model import SceneInputs
from ..synth import scenes as synth

__all__ = ["band_rows", "band_summary", "SURFACES", "spread_calibration", "BAYER_CAMERAS"]

#: The Bayer cameras of colour-science's sensitivity data (the Foveon Sigma is not covered).
BAYER_CAMERAS = ("Nikon 5100 (NPL)", "Canon EOS 5D Mark II (rawtoaces)")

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


def spread_calibration(cameras=BAYER_CAMERAS, zeniths_deg=(0, 10, 20, 30, 40, 50, 60, 70),
                       turbidities=(0.05, 0.1, 0.2, 0.3, 0.5), ozone=(0.25, 0.31, 0.40),
                       water=(0.5, 1.42, 3.0)):
    """Error of the 3x3 luminance in Omega against the channels' spread, on neutral surfaces.

    For every clear-sky pair (SPCTRL2) and neutral surface (flat grey, the six ColorChecker
    neutrals), a camera's luminance ratio ``w . lit / w . shadow`` (its D65 matrix, as
    docs/daylight.md) and its channels' excess ratios ``q_c = (r_c - 1) / (r_Y - 1)``:
    the Omega error ``e = (r_Y - 1) / (r_true - 1) - 1`` against ``dq = max q - min q``.
    ``SPREAD_SYSTEMATIC`` (estimator.colour.bands) is the largest ``|e| / dq``. Needs the
    spectral extra; about 1 s per camera on the full grid.

    Returns
    -------
    list of dict
        Per camera: ``dq_min``, ``dq_median``, ``dq_max``, ``max_abs_error``,
        ``max_error_per_spread`` and ``p95_error_per_spread``.
    """
    wl = sp.WAVELENGTHS_NM
    pairs = [sp.daylight_spectra(list(zeniths_deg), aerosol_turbidity_500nm=t, ozone_atm_cm=o,
                                 precipitable_water_cm=w, wavelengths_nm=wl)
             for t in turbidities for o in ozone for w in water]
    direct = np.concatenate([p.direct_w_m2_nm for p in pairs])
    diffuse = np.concatenate([p.diffuse_w_m2_nm for p in pairs])
    _, cc, names = sp.training_reflectances("colorchecker", wavelengths_nm=wl)
    refl = np.vstack([np.full(wl.shape, 0.3)] + [r for r, n in zip(cc, names)
                                                 if n.startswith(("white", "neutral", "black"))])
    y_lit = sp.tristimulus_XYZ(direct + diffuse, wavelengths_nm=wl)[:, 1]
    r_true = (y_lit / sp.tristimulus_XYZ(diffuse, wavelengths_nm=wl)[:, 1])[:, None]
    out = []
    for cam in cameras:
        _, sens = sp.camera_sensitivities(cam, wavelengths_nm=wl)
        m = sp.fit_xyz_to_camera(sens, illuminant="D65", wavelengths_nm=wl).xyz_to_camera
        lit = sp.channel_responses((direct + diffuse)[:, None], refl, sens, wavelengths_nm=wl)
        shadow = sp.channel_responses(diffuse[:, None], refl, sens, wavelengths_nm=wl)
        w = sp.luminance_weights(m)
        r_y = (lit @ w) / (shadow @ w)
        q = (lit / shadow - 1.0) / (r_y[..., None] - 1.0)
        dq = (q.max(-1) - q.min(-1)).ravel()
        err = np.abs((r_y - 1.0) / (r_true - 1.0) - 1.0).ravel()
        per = err / dq
        out.append({"camera": cam, "cases": int(err.size), "dq_min": float(dq.min()),
                    "dq_median": float(np.median(dq)), "dq_max": float(dq.max()),
                    "max_abs_error": float(err.max()), "max_error_per_spread": float(per.max()),
                    "p95_error_per_spread": float(np.percentile(per, 95))})
    return out
