"""Benchmarks: speed against accuracy for every method, and where each method breaks down.

Not tests: the numbers depend on the machine. ``sunangle bench`` writes CSV
tables, charts and a summary into a folder; ``--quick`` is a small version.

A *method* is a decode mode x a region source x an estimator, plus two
baselines a user might try without this tool: the ratio of means on the
camera JPEG taken as linear, and on rawpy's linear postprocess (the careful
manual way). All methods run through the same files, timed side by side in
one process (median of repeats, interleaved so that machine noise hits all
alike), against the bare ``rawpy.imread(p).raw_image_visible.copy()``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import sys
import tempfile
import time
import tracemalloc
from dataclasses import dataclass, replace

import numpy as np

from ..errors import EstimatorError
from ..io.atomic import atomic_set, check_output, interruptible
from ..io.decode import load_linear
from ..measure.estimators import METHODS
from ..measure.regions import parse_region_list, rasterize
from ..pipeline import measure_photo
from ..report import save_figure, speed_accuracy_figure, stability_figure
from ..scene.model import SceneInputs, choose_scene_model, solve
from ..synth import scenes as synth
from .bands import band_rows
from .lenses import vignetting_rows, vignetting_text
from .penumbra import penumbra_rows, penumbra_text
from .processes import loop_row, process_rows, user_text

__all__ = ["BenchMethod", "BENCH_FILES", "all_methods", "bench_outputs", "run_bench",
           "cramer_rao_log_ratio_sd"]

SILENT_LIMIT = 0.05  # an error above 5% of the solid angle with no flag is a silent failure


@dataclass(frozen=True)
class BenchMethod:
    name: str
    mode: str | None
    regions: str          # "file" (the sidecar's rectangles) or "auto"
    estimator: str
    baseline: str | None = None  # "jpeg" or "manual"


def all_methods(quick=False):
    """Every decode mode x region source x estimator, and the two baselines."""
    out = []
    for mode in ("mosaic", "rgb", "half"):
        for regions in ("file", "auto"):
            for est in METHODS:
                out.append(BenchMethod(f"{mode}/{regions}/{est}", mode, regions, est))
    out.append(BenchMethod("baseline: JPEG as linear", None, "file", "mean", "jpeg"))
    out.append(BenchMethod("baseline: rawpy linear postprocess", None, "file", "mean", "manual"))
    return out


# ------------------------------------------------------------------ running
def _truth_scene(truth):
    """The scene a careful user states for a synthetic photo: its true angle and view factors."""
    return SceneInputs(
        sun_zenith_rad=math.radians(truth["sun_zenith_deg"]) or None,
        sky_view_lit=truth["sky_view_lit"] if truth["sky_view_lit"] != 1 else None,
        sky_view_shadow=truth["sky_view_shadow"] if truth["sky_view_shadow"] != 1 else None)


def _manual_baseline(dng, side, truth):
    """What a careful user does by hand: rawpy's linear postprocess, ratio of rectangle means."""
    import rawpy  # lazy: the bench's baselines only; LibRaw loads in decode otherwise

    with open(side) as f:
        doc = json.load(f)
    with rawpy.imread(dng) as raw:
        rgb = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16)
    lum = rgb.astype(np.float64).mean(axis=-1)

    def region_mean(key):
        vals = []
        for r in doc["regions"][key]:
            x0, y0, x1, y1 = r["rect"]
            vals.append(lum[y0:y1, x0:x1].ravel())
        return np.concatenate(vals).mean()

    ratio = region_mean("lit") / region_mean("shadow")
    sc = _truth_scene(truth)
    model = choose_scene_model(sc.sun_zenith_rad, sc.sky_view_lit, sc.sky_view_shadow)
    est = solve(ratio, truth["luminance_ratio"], model=model)
    return est.solid_angle_sr, None, []


def run_method(method, files, truth):
    """Run one method on one scene's files; return (seconds, omega, omega_ci, flags, error)."""
    t0 = time.perf_counter()
    try:
        if method.baseline == "manual":
            om, ci, flags = _manual_baseline(files["dng"], files["side"], truth)
        else:
            path = files["jpg"] if method.baseline == "jpeg" else files.get("photo", files["dng"])
            regions = {"regions_file": files["side"]} if method.regions == "file" else {"auto": True}
            mode = None if path.endswith((".jpg", ".exr")) else method.mode
            res = measure_photo(path, method=method.estimator, mode=mode,
                                assume_linear=files.get("assume_linear", method.baseline == "jpeg"),
                                assume_srgb=files.get("assume_srgb", False),
                                luminance_ratio=truth["luminance_ratio"],
                                scene=_truth_scene(truth), **regions)
            om, ci = res.estimate.solid_angle_sr, res.estimate.solid_angle_ci_sr
            flags = res.measurement.flag_names
        err = None
    except EstimatorError as exc:
        om, ci, flags, err = float("nan"), None, [], f"{exc.__class__.__name__}: {exc}"
    return time.perf_counter() - t0, om, ci, flags, err


def bare_decode(path):
    import rawpy  # lazy: the bench's baselines only; LibRaw loads in decode otherwise

    t0 = time.perf_counter()
    with rawpy.imread(path) as raw:
        raw.raw_image_visible.copy()
    return time.perf_counter() - t0


def write_scene_files(scene, folder, stem, jpeg=True):
    dng, side = synth.write_scene(scene, os.path.join(folder, f"{stem}.dng"), force=True)
    files = {"dng": dng, "side": side}
    if jpeg:
        jpg, _ = synth.write_scene(scene, os.path.join(folder, f"{stem}_display.jpg"), force=True)
        files["jpg"] = jpg
    return files


# ----------------------------------------------------------- Cramer-Rao bound
def cramer_rao_log_ratio_sd(scene, lit_mask, shadow_mask):
    """Lower bound on the standard deviation of log(r) for the camera noise model.

    Per channel and region, n pixels of mean mu [DN] with Poisson-Gaussian
    variance ``s2 = mu/g + read^2 + 1/12`` carry Fisher information
    ``n * (1/s2 + (1/g)^2 / (2 s2^2))`` about mu; the channel's log-ratio
    variance is at least ``1/(I_L mu_L^2) + 1/(I_S mu_S^2)``, and channels
    combine by adding information. Valid for uniform albedo (texture only
    adds variance). [unitless]
    """
    cam = scene.camera
    if cam.gain_e_per_dn is None:
        return 0.0
    g, rn = cam.gain_e_per_dn, cam.read_noise_dn
    span = cam.white_level - float(cam.black_tile().mean())
    chan = np.tile(synth.CFA_PATTERNS[cam.cfa], (scene.spec.height // 2, scene.spec.width // 2))
    info = 0.0
    for c in range(4):
        var = 0.0
        for mask in (lit_mask, shadow_mask):
            sel = mask & (chan == c)
            mu = float(scene.signal[sel].mean()) * span
            n = int(sel.sum())
            s2 = mu / g + rn * rn + 1.0 / 12.0
            fisher = n * (1.0 / s2 + (1.0 / g) ** 2 / (2.0 * s2 * s2))
            var += 1.0 / (fisher * mu * mu)
        info += 1.0 / var
    return math.sqrt(1.0 / info)


# ------------------------------------------------------------------ progress
class _Progress:
    def __init__(self, total, label, stream=None):
        self.total, self.n, self.label = total, 0, label
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._last = -1

    def step(self, what=""):
        self.n += 1
        frac = self.n / max(self.total, 1)
        pct = int(100 * frac)
        if self.tty:
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r{self.label} [{bar:<30}] {self.n}/{self.total} "
                              f"{time.perf_counter() - self.t0:5.0f}s {what[:30]:<30}")
            self.stream.flush()
        elif pct // 10 != self._last // 10 or self.n == self.total:
            self.stream.write(f"{self.label}: {pct}% ({self.n}/{self.total})\n")
            self._last = pct

    def close(self):
        if self.tty:
            self.stream.write("\n")


# -------------------------------------------------------------- the sections
def _speed(folder, sizes, repeats, methods, out):
    """Time every method and the bare decode on scenes of the given sizes (megapixels)."""
    rows = []
    prog = _Progress(len(sizes) * repeats * (len(methods) + 4), "speed")
    gen_times = {}
    for mp in sizes:
        h = int(round(math.sqrt(mp * 1e6 / 1.5) / 2)) * 2
        w = int(round(h * 1.5 / 2)) * 2
        spec = synth.SceneSpec(width=w, height=h, occluder_height_px=0.5 * h,
                               texture="noise", texture_contrast=0.1, seed=1)
        t0 = time.perf_counter()
        scene = synth.render_scene(spec, synth.CameraSpec())
        gen_times[mp] = time.perf_counter() - t0
        files = write_scene_files(scene, folder, f"speed_{mp:g}mp")
        truth = scene.truth()
        del scene
        timings = {m.name: [] for m in methods}
        timings.update({"bare rawpy decode": [], "decode mosaic": [], "decode rgb": [],
                        "decode half": []})
        for _ in range(repeats):
            prog.step(f"{mp:g} MP bare")
            # the bare decode is timed right before every other timing, so machine
            # noise at that moment hits both (and its median rests on many samples)
            for mode in ("mosaic", "rgb", "half"):
                timings["bare rawpy decode"].append(bare_decode(files["dng"]))
                t0 = time.perf_counter()
                load_linear(files["dng"], mode)
                timings[f"decode {mode}"].append(time.perf_counter() - t0)
                prog.step(f"{mp:g} MP decode {mode}")
            for m in methods:
                timings["bare rawpy decode"].append(bare_decode(files["dng"]))
                timings[m.name].append(run_method(m, files, truth)[0])
                prog.step(f"{mp:g} MP {m.name}")
        bare = float(np.median(timings["bare rawpy decode"]))
        for name, ts in timings.items():
            med = float(np.median(ts))
            rows.append({"megapixels": round(w * h / 1e6, 2), "width": w, "height": h,
                         "what": name, "seconds": med, "relative_to_bare_decode": med / bare,
                         "repeats": len(ts)})
        for f in files.values():
            os.remove(f)
    prog.close()
    return rows, gen_times


def _peak_memory(folder, mp=6.0):
    """Peak traced allocation of a mosaic decode, in float32 copies of the image."""

    h = int(round(math.sqrt(mp * 1e6 / 1.5) / 2)) * 2
    w = int(round(h * 1.5 / 2)) * 2
    scene = synth.render_scene(synth.SceneSpec(width=w, height=h), synth.CameraSpec())
    files = write_scene_files(scene, folder, "mem", jpeg=False)
    out = {}
    for mode in ("mosaic", "rgb", "half"):
        tracemalloc.start()
        img = load_linear(files["dng"], mode)
        if mode == "mosaic":
            _ = img.window(0, h, 0, w)  # what a whole-frame measurement reads
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out[mode] = peak / (w * h * 4)
    for f in files.values():
        os.remove(f)
    return out


ACCURACY_TEXTURES = {"uniform": dict(texture="uniform"),
                     "noise": dict(texture="noise", texture_contrast=0.1, texture_scale_px=6),
                     "tiles": dict(texture="tiles", texture_contrast=0.2, texture_scale_px=32)}


def _accuracy(folder, size, noises, seeds, methods):
    rows = []
    configs = [(tex, noise, seed) for tex in ACCURACY_TEXTURES for noise in noises
               for seed in range(seeds)]
    prog = _Progress(len(configs) * len(methods), "accuracy")
    for tex, noise, seed in configs:
        w, h = size
        spec = synth.SceneSpec(width=w, height=h, occluder_height_px=0.5 * h, seed=100 + seed,
                               **ACCURACY_TEXTURES[tex])
        gain, read = synth.NOISE_PRESETS[noise]
        scene = synth.render_scene(spec, synth.CameraSpec(gain_e_per_dn=gain, read_noise_dn=read))
        truth = scene.truth()
        lit = rasterize(parse_region_list(scene.regions["lit"], "lit"), (h, w))
        sh = rasterize(parse_region_list(scene.regions["shadow"], "shadow"), (h, w))
        crb = cramer_rao_log_ratio_sd(scene, lit, sh)
        r = truth["ratio"]
        crb_omega = crb * r / (r - 1.0)  # d(Omega)/Omega = d(log r) * r/(r - 1), textbook rung
        files = write_scene_files(scene, folder, f"acc_{tex}_{noise}_{seed}")
        for m in methods:
            secs, om, ci, flags, err = run_method(m, files, truth)
            rel = om / truth["solid_angle_sr"] - 1.0
            rows.append({"method": m.name, "texture": tex, "noise": noise, "seed": seed,
                         "seconds": secs, "rel_error": rel,
                         "covered": (ci is not None and ci[0] <= truth["solid_angle_sr"] <= ci[1]),
                         "has_interval": ci is not None, "flags": ";".join(flags),
                         "error": err or "", "crb_rel_sd": crb_omega})
            prog.step(m.name)
        for f in files.values():
            os.remove(f)
    prog.close()
    return rows


def stressors(quick):
    """name -> (x label, [(level value, SceneSpec changes, CameraSpec changes, extra)])."""
    n = 2 if quick == "tiny" else 4 if quick else 6

    def take(xs):
        return xs[:n]
    return {
        "shadow SNR": ("lit level [fraction of white]", [
            (v, {}, dict(lit_level=v, gain_e_per_dn=0.25, read_noise_dn=8.0), {})
            for v in take([0.45, 0.05, 0.01, 0.004, 0.002, 0.001])]),
        "clipped fraction": ("clipped fraction of the lit region", [
            (v, dict(texture="noise", texture_contrast=0.05), dict(clip_fraction=v or None), {})
            for v in take([0.0, 0.05, 0.15, 0.3, 0.5, 0.7])]),
        "shadow area": ("shadow fraction of the image width", [
            (v, dict(shadow_fraction=v), {}, {}) for v in take([0.5, 0.2, 0.1, 0.06, 0.04, 0.03])]),
        "texture contrast": ("albedo contrast (tiles, log sd)", [
            (v, dict(texture="tiles", texture_contrast=v, texture_scale_px=32), {}, {})
            for v in take([0.0, 0.2, 0.4, 0.6, 0.8, 1.0])]),
        "penumbra width": ("occluder height [px] (penumbra 7.3e-3 x height)", [
            (v, dict(occluder_height_px=v), {}, {}) for v in take([100, 2000, 6000, 12000, 20000, 30000])]),
        "illumination gradient": ("gradient across the width [fraction]", [
            (v, dict(gradient=v), {}, {}) for v in take([0.0, 0.1, 0.2, 0.4, 0.6, 0.8])]),
        "display encoding": ("0 linear DNG, 1 JPEG as linear, 2 JPEG inverse sRGB", [
            (0, {}, {}, {}), (1, {}, {}, {"photo": "jpg", "assume_linear": True}),
            (2, {}, {}, {"photo": "jpg", "assume_srgb": True})]),
        "regions in penumbra": ("region margin from the penumbra edge [px] (penumbra 44 px)", [
            (v, dict(occluder_height_px=6000), {}, {"margin": v})
            for v in take([8, 0, -8, -16, -24, -32])]),
    }


SHORT_UNITS = {"shadow SNR": "lit level", "clipped fraction": "of lit region",
               "shadow area": "of width", "texture contrast": "log sd, tiles",
               "penumbra width": "occluder height px", "illumination gradient": "across width",
               "display encoding": "1 JPEG, 2 inverse sRGB", "regions in penumbra": "margin px"}


def _stability(folder, size, seeds, methods, quick):
    rows = []
    table = stressors(quick)
    total = sum(len(levels) for _, levels in table.values()) * seeds * len(methods)
    prog = _Progress(total, "stability")
    w, h = size
    for sname, (_, levels) in table.items():
        for value, sp_kw, cam_kw, extra in levels:
            for seed in range(seeds):
                spec = replace(synth.SceneSpec(width=w, height=h, occluder_height_px=0.5 * h,
                                               seed=200 + seed), **sp_kw)
                cam = replace(synth.CameraSpec(), **cam_kw)
                try:
                    scene = synth.render_scene(spec, cam, region_margin_px=extra.get("margin"))
                except EstimatorError as exc:
                    for m in methods:
                        prog.step()
                    rows.append({"stressor": sname, "level": value, "method": "(scene)",
                                 "seed": seed, "rel_error": float("nan"), "flags": "",
                                 "error": str(exc), "silent": False})
                    continue
                truth = scene.truth()
                files = write_scene_files(scene, folder, "stab")
                if extra.get("photo") == "jpg":
                    files["photo"] = files["jpg"]
                    files["assume_linear"] = extra.get("assume_linear", False)
                    files["assume_srgb"] = extra.get("assume_srgb", False)
                for m in methods:
                    if files.get("photo") and m.baseline == "manual":
                        prog.step()
                        continue  # the manual baseline reads the DNG only
                    _, om, ci, flags, err = run_method(m, files, truth)
                    rel = om / truth["solid_angle_sr"] - 1.0
                    silent = bool(err is None and abs(rel) > SILENT_LIMIT and not flags)
                    rows.append({"stressor": sname, "level": value, "method": m.name,
                                 "seed": seed, "rel_error": rel, "flags": ";".join(flags),
                                 "error": err or "", "silent": silent})
                    prog.step(m.name)
    prog.close()
    return rows


# ------------------------------------------------------------------ outputs
def _write_csv(path, rows):
    """Write a table (a header only when there are no rows: every file of the set exists)."""
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def summarise_accuracy(acc_rows, speed_rows, methods):
    """Per method: time (largest speed scene), bias, RMSE, coverage, over all and uniform scenes."""
    largest = max(r["megapixels"] for r in speed_rows)
    times = {r["what"]: r for r in speed_rows if r["megapixels"] == largest}
    out = []
    for m in methods:
        rs = [r for r in acc_rows if r["method"] == m.name]
        ok = [r for r in rs if not r["error"]]
        errs = np.array([r["rel_error"] for r in ok]) if ok else np.array([np.nan])
        uni = np.array([r["rel_error"] for r in ok if r["texture"] == "uniform"] or [np.nan])
        crb = np.array([r["crb_rel_sd"] for r in rs if r["texture"] == "uniform"] or [np.nan])
        with_ci = [r for r in ok if r["has_interval"]]
        t = times.get(m.name)
        out.append({
            "method": m.name,
            "seconds_largest": t["seconds"] if t else float("nan"),
            "relative_to_bare_decode": t["relative_to_bare_decode"] if t else float("nan"),
            "bias": float(np.mean(errs)), "rmse": float(np.sqrt(np.mean(errs**2))),
            "rmse_uniform": float(np.sqrt(np.mean(uni**2))),
            "crb_uniform": float(np.sqrt(np.mean(crb**2))),
            "coverage": (float(np.mean([r["covered"] for r in with_ci])) if with_ci else float("nan")),
            "refused": len(rs) - len(ok), "runs": len(rs),
        })
    return out


def stability_matrix(stab_rows, methods, quick):
    """Per method and stressor: the first level where the error passes 5%, and how it failed.

    Returns
    -------
    (names, columns, status, labels)
        Method names, stressor column labels, a (methods, stressors) status array
        (0 never over 5%, 1 refused, 2 over and flagged, 3 over and silent) and the
        level text of each cell.
    """
    table = stressors(quick)
    names = [m.name for m in methods]
    snames = list(table)
    status = np.zeros((len(names), len(snames)))
    labels = [["" for _ in snames] for _ in names]
    for i, name in enumerate(names):
        for j, s in enumerate(snames):
            levels = [lv[0] for lv in table[s][1]]
            for lv in levels:
                rs = [r for r in stab_rows if r["method"] == name and r["stressor"] == s
                      and r["level"] == lv]
                if not rs:
                    continue
                bad = [r for r in rs if r["error"] or abs(r["rel_error"]) > SILENT_LIMIT]
                if bad:
                    silent = any(r["silent"] for r in rs)
                    status[i, j] = 3 if silent else (1 if all(r["error"] for r in bad) else 2)
                    labels[i][j] = f"{lv:g}"
                    break
    columns = [f"{s}\n[{SHORT_UNITS.get(s, '')}]" for s in snames]
    return names, columns, status, labels


def run_bench(folder, *, quick=False, force=False, out=None, tiny=False):
    """Run the benchmark and write tables, charts and a summary into `folder`.

    ``tiny`` is a seconds-long configuration for the test suite (a few methods, one
    seed, two levels per stressor); its numbers mean nothing.
    """
    out = out or sys.stdout
    paths = bench_outputs(folder)
    missing = synth.spectral_missing()  # the band and preset scenes are spectral
    if missing:
        raise EstimatorError(f"the bench renders clear-sky daylight scenes, which need {missing} "
                             f"(not installed): {synth.SPECTRAL_INSTALL}")
    check_output(paths, force, new_folder=True)  # before minutes of work
    with interruptible():
        summary, silent, text = _run(paths, quick, force, tiny, out)
    print(text, file=out)
    return summary, silent


#: The files a bench run writes, all of them or none.
BENCH_FILES = ("speed.csv", "processes.csv", "accuracy.csv", "accuracy_summary.csv",
               "bands.csv", "vignetting.csv", "penumbra.csv", "stability.csv", "speed_accuracy.png",
               "stability.png", "summary.md")


def bench_outputs(folder):
    """The paths `run_bench` writes into `folder`."""
    return [os.path.join(os.fspath(folder), n) for n in BENCH_FILES]


def _run(paths, quick, force, tiny, out):
    methods = all_methods()
    if tiny:
        keep = {"mosaic/file/mean", "mosaic/auto/mean", "mosaic/file/fit",
                "baseline: JPEG as linear", "baseline: rawpy linear postprocess"}
        methods = [m for m in methods if m.name in keep]
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="sunangle-bench-") as tmp:
        if tiny:
            speed_rows, gen = _speed(tmp, [0.05], 1, methods, out)
            proc_rows = process_rows(tmp, 0.05, 1, cases=("mean",))
            loop = loop_row(tmp, 0.05, 3)
            acc_rows = _accuracy(tmp, (200, 160), ["low"], 1, methods)
            band_tab = band_rows(tmp, (200, 160), [30], surfaces=("grey", "red"))
            vig_rows = vignetting_rows(tmp, (240, 160), levels=(0.5,))
            pen_rows = penumbra_rows(tmp, [20], [0.1])
            stab_rows = _stability(tmp, (200, 160), 1, methods, quick="tiny")
            mem = _peak_memory(tmp, 0.05)
        elif quick:
            speed_rows, gen = _speed(tmp, [0.3, 1.0], 1, methods, out)
            proc_rows = process_rows(tmp, 1.0, 2)
            loop = loop_row(tmp, 1.0, 6)
            acc_rows = _accuracy(tmp, (320, 240), ["low", "high"], 2, methods)
            band_tab = band_rows(tmp, (320, 240), [0, 45])
            vig_rows = vignetting_rows(tmp, (400, 300))
            pen_rows = penumbra_rows(tmp, [2, 10, 40], [0.0, 0.2])
            stab_rows = _stability(tmp, (240, 160), 1, methods, quick=True)
            mem = _peak_memory(tmp, 1.0)
        else:
            speed_rows, gen = _speed(tmp, [1.0, 6.0, 24.0], 5, methods, out)
            proc_rows = process_rows(tmp, 24.0, 5)
            loop = loop_row(tmp, 24.0, 20)
            acc_rows = _accuracy(tmp, (640, 480), ["low", "medium", "high"], 6, methods)
            band_tab = band_rows(tmp, (480, 360), [0, 30, 60])
            vig_rows = vignetting_rows(tmp, (600, 400), levels=(0.2, 0.4, 0.6))
            pen_rows = penumbra_rows(tmp, [2, 5, 10, 20, 50, 100], [0.0, 0.1, 0.2, 0.3, 0.5])
            stab_rows = _stability(tmp, (480, 320), 2, methods, quick=False)
            mem = _peak_memory(tmp, 24.0)
    summary = summarise_accuracy(acc_rows, speed_rows, methods)
    largest = max(r["megapixels"] for r in speed_rows)
    bare = [r for r in speed_rows if r["what"] == "bare rawpy decode" and r["megapixels"] == largest][0]
    silent = [r for r in stab_rows if r["silent"]]
    text = _summary_text(summary, speed_rows, gen, mem, silent, bare, largest, quick,
                         time.perf_counter() - t_start)
    text += user_text(proc_rows, loop, band_tab) + vignetting_text(vig_rows)
    text += penumbra_text(pen_rows)
    # the files appear together or not at all (full disk, Ctrl-C, a parallel run)
    with atomic_set(paths, force) as tmp:
        t = dict(zip(BENCH_FILES, tmp))
        for name, rows in (("speed.csv", speed_rows), ("processes.csv", proc_rows),
                           ("accuracy.csv", acc_rows), ("accuracy_summary.csv", summary),
                           ("bands.csv", band_tab), ("vignetting.csv", vig_rows),
                           ("penumbra.csv", pen_rows),
                           ("stability.csv", stab_rows)):
            _write_csv(t[name], rows)
        save_figure(speed_accuracy_figure(summary, bare["seconds"], largest),
                    t["speed_accuracy.png"])
        save_figure(stability_figure(*stability_matrix(stab_rows, methods, quick)),
                    t["stability.png"])
        with open(t["summary.md"], "w") as f:
            f.write(text)
    return summary, silent, text


def _summary_text(summary, speed_rows, gen, mem, silent, bare, largest, quick, seconds):
    lines = [f"# sunangle bench{' --quick' if quick else ''}", "",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python "
             f"{platform.python_version()}, numpy {np.__version__}; {seconds:.0f} s in all.", "",
             f"## Speed at {largest:g} MP (median of repeats, side by side)", "",
             "| what | seconds | x bare rawpy decode |", "|---|---:|---:|"]
    for r in speed_rows:
        if r["megapixels"] == largest and (r["what"].startswith(("bare", "decode"))
                                           or r["what"].startswith("mosaic/")
                                           or r["what"].startswith("baseline")):
            lines.append(f"| {r['what']} | {r['seconds']:.3f} | {r['relative_to_bare_decode']:.2f} |")
    lines += ["", "Scene generation: " + ", ".join(f"{k:g} MP {v:.2f} s" for k, v in gen.items()),
              "Peak traced memory of a decode, in float32 copies of the image: "
              + ", ".join(f"{k} {v:.2f}" for k, v in mem.items()), "",
              "## Accuracy of the solid angle (relative)", "",
              "| method | bias | RMSE | RMSE uniform | CRB uniform | coverage | refused |",
              "|---|---:|---:|---:|---:|---:|---:|"]
    for r in sorted(summary, key=lambda r: r["rmse"] if math.isfinite(r["rmse"]) else 9):
        lines.append(f"| {r['method']} | {r['bias']:+.4f} | {r['rmse']:.4f} | "
                     f"{r['rmse_uniform']:.4f} | {r['crb_uniform']:.4f} | "
                     f"{r['coverage']:.2f} | {r['refused']}/{r['runs']} |")
    lines += ["", f"## Silent failures (error over {100 * SILENT_LIMIT:.0f}% and no flag): "
              f"{len(silent)}", ""]
    for r in silent[:40]:
        lines.append(f"- {r['method']}, {r['stressor']} = {r['level']:g}: error "
                     f"{100 * r['rel_error']:+.1f}%")
    return "\n".join(lines) + "\n"
