"""Bench part: what a user waits for. Whole `sunangle` processes against a bare decode process,
and many photos in one warm process against in-process bare decodes."""

from __future__ import annotations

import math
import os
import shutil

from ..batch.run import BatchOptions, measure_many
from ..pipeline import measure_photo
from ..synth import scenes as synth
from . import timing
from .bands import band_summary

__all__ = ["process_rows", "loop_row", "user_text"]


def _scene_files(folder, mp):
    h = int(round(math.sqrt(mp * 1e6 / 1.5) / 2)) * 2
    w = int(round(h * 1.5 / 2)) * 2
    spec = synth.SceneSpec(width=w, height=h, occluder_height_px=0.5 * h, texture="noise",
                           texture_contrast=0.1, seed=1)
    dng, side = synth.write_scene(synth.render_scene(spec, synth.CameraSpec()),
                                  os.path.join(folder, f"process_{mp:g}mp.dng"), force=True)
    return dng, side, round(w * h / 1e6, 2)


def process_rows(folder, mp, repeats, cases=None):
    """Rows of :func:`estimator.bench.timing.interleaved` for the measure commands at `mp` megapixels.

    `cases` picks some of: mean, median, edge, fit, auto, half, rgb (default all).
    """
    dng, side, mpx = _scene_files(folder, mp)
    argv = {
        "mean": ("--regions", side), "median": ("--regions", side, "--method", "median"),
        "edge": ("--regions", side, "--method", "edge"), "fit": ("--regions", side, "--method", "fit"),
        "auto": ("--auto",), "half": ("--regions", side, "--mode", "half"),
        "rgb": ("--regions", side, "--mode", "rgb"),
    }
    chosen = {k: v for k, v in argv.items() if cases is None or k in cases}
    commands = {f"sunangle measure ({k})": timing.sunangle_command("measure", dng, *v, "--json")
                for k, v in chosen.items()}
    rows = timing.interleaved(commands, timing.bare_decode_command(dng), repeats=repeats)
    for r in rows:
        r["megapixels"] = mpx
    os.remove(dng)
    os.remove(side)
    return rows


def loop_row(folder, mp, n_photos):
    """Many photos in one process: per-photo `measure_photo` against an in-process bare decode."""
    import rawpy  # lazy: only this bench part decodes by hand

    dng, side, mpx = _scene_files(folder, mp)

    def decode(p):
        with rawpy.imread(p) as raw:
            raw.raw_image_visible.copy()

    row = timing.in_process_loop([dng] * n_photos, lambda p: measure_photo(p, regions_file=side),
                                 decode)
    # measure_many: the next photo unpacks while one is measured (distinct files, as a batch)
    copies = [dng] + [os.path.join(folder, f"series_{k}.dng") for k in range(1, n_photos)]
    for c in copies[1:]:
        try:
            os.link(dng, c)  # the same bytes under other names, without n copies on disk
        except OSError:
            shutil.copyfile(dng, c)
    opts = BatchOptions(regions=side)
    try:
        row.update(timing.in_process_series(copies, lambda ps: list(measure_many(ps, opts)),
                                            decode))
    finally:
        for c in copies[1:]:
            os.remove(c)
    os.remove(dng)
    os.remove(side)
    return {"megapixels": mpx, **row}


def user_text(proc_rows, loop, band_tab):
    """The summary.md sections for the process timings, the warm loop and the bands."""
    mp = proc_rows[0]["megapixels"] if proc_rows else 0
    lines = ["", f"## What a user waits for: whole processes at {mp:g} MP", "",
             "Each `sunangle measure` process alternates with a process that only decodes "
             "(`rawpy.imread(f).raw_image_visible.copy()`); medians of the pairwise ratios "
             "of wall time and of CPU time (user + system: the work done, which a shared "
             "machine's load moves much less).", "",
             "| command | seconds | x bare decode process (wall) | x bare (CPU) | "
             "peak RSS [MiB] (bare) |",
             "|---|---:|---:|---:|---:|"]
    for r in proc_rows:
        lines.append(f"| {r['what']} | {r['seconds']:.3f} | {r['relative_to_bare_decode']:.2f} | "
                     f"{r.get('cpu_relative_to_bare_decode', float('nan')):.2f} | "
                     f"{r['peak_rss_mib']:.0f} ({r['bare_peak_rss_mib']:.0f}) |")
    lines += ["", f"{loop['photos']} photos of {loop['megapixels']:g} MP in one process: "
              f"{loop['measure_seconds']:.3f} s per photo against {loop['decode_seconds']:.3f} s "
              f"for an in-process bare decode ({loop['relative']:.2f}x, after the first); "
              f"through `measure_many` (the next photo unpacked meanwhile) "
              f"{loop['series_seconds']:.3f} s per photo against {loop['decodes_seconds']:.3f} s "
              f"({loop['series_relative']:.2f}x).", "",
              "## The solid angle by band on clear-day spectral scenes", "",
              "| band | surfaces | scenes | mean abs error | max abs error | coverage | over 3% and not flagged coloured |",
              "|---|---|---:|---:|---:|---:|---:|"]
    for r in band_summary(band_tab):
        lines.append(f"| {r['band']} | {r['surfaces']} | {r['scenes']} | "
                     f"{100 * r['mean_abs_error']:.1f}% | {100 * r['max_abs_error']:.1f}% | "
                     f"{r['coverage']:.2f} | {r['over_3pct_unflagged']} |")
    return "\n".join(lines) + "\n"
