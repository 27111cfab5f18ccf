"""Report figures: the only module that draws. Functions take results and return Figures.

Colours are the Okabe-Ito palette (safe for the common colour-vision
deficiencies); every figure is drawn headless (Agg) and is deterministic for
the same input (no dates in PDF/SVG metadata, fixed SVG ids).
"""

from __future__ import annotations

import io
import math
import os
import sys
import textwrap

import numpy as np

from .constants import FIGURE_FORMATS, SUN_SOLID_ANGLE_SR, TEXTBOOK_LUMINANCE_RATIO
from .errors import EstimatorError
from .io.atomic import atomic_path, check_output
from .penumbra.profile import edge_profile
from .report_kw import kw_panel

__all__ = ["measurement_figure", "kw_figure", "pitfall_figure", "speed_accuracy_figure", "stability_figure",
           "save_figure", "pyplot", "COLORS"]

#: Okabe-Ito colours by role.
COLORS = {
    "lit": "#E69F00",        # orange
    "shadow": "#0072B2",     # blue
    "clipped": "#D55E00",    # vermillion
    "band": "#F0E442",       # yellow
    "floor": "#CC79A7",      # reddish purple
    "truth": "#009E73",      # bluish green
    "sun": "#000000",
    "textbook": "#56B4E9",   # sky blue
}


def pyplot():
    """matplotlib.pyplot, on the headless Agg backend unless a session chose its own.

    A session has chosen when pyplot is already loaded (a notebook's ``%matplotlib``,
    a picker window) or MPLBACKEND names a backend: that one is kept, so drawing a
    report never takes a notebook's or a window's backend away. Otherwise (the
    command line, a script) figures are drawn off screen and written to files.
    """
    import matplotlib  # lazy: 0.3 s to import, and only figures need it

    if "matplotlib.pyplot" not in sys.modules and not os.environ.get("MPLBACKEND"):
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _display_image(image, max_px=1200):
    """Tone-mapped (display only) grey image, binned over CFA cells, and its frame extent."""
    data = image.data
    period = image.cfa_pattern.shape[0] if image.is_mosaic else 1
    f = period * max(1, int(math.ceil(max(data.shape) / max_px / period)))
    h, w = data.shape[0] // f, data.shape[1] // f
    binned = data[: h * f, : w * f].reshape(h, f, w, f).mean(axis=(1, 3))
    hi = 1.25 * float(np.percentile(binned, 99.5)) or 1.0  # headroom: lit is not pure white
    disp = np.sqrt(np.clip(binned / hi, 0.0, 1.0))
    s = image.scale
    extent = (0, w * f * s, h * f * s, 0)
    return disp, extent


def pixel_aspect(image):
    """Width / height of a photo's pixels (LibRaw's pixel_aspect; 1 for other files): the
    figures draw the frame with it, so that non-square pixels are not shown squashed."""
    if image.path is None or image.source_format not in ("raw", "dng"):
        return 1.0
    try:
        import rawpy  # lazy: the header only, as the decode read it

        with rawpy.imread(image.path) as raw:
            aspect = float(raw.sizes.pixel_aspect)
    except Exception:  # noqa: BLE001 - the file changed since: drawn square rather than not at all
        return 1.0
    return aspect if math.isfinite(aspect) and aspect > 0 else 1.0


def _outline(ax, wm, scale, color, gid, label):
    """Draw a region's outline in frame coordinates; tag it with `gid`."""
    import matplotlib.patches as mpatches

    if wm.is_solid:
        r = mpatches.Rectangle((wm.x0 * scale, wm.y0 * scale), (wm.x1 - wm.x0) * scale,
                               (wm.y1 - wm.y0) * scale, fill=False, lw=1.8, ec=color, label=label)
        r.set_gid(gid)
        ax.add_patch(r)
        return
    m = wm.mask
    # contour the mask at half level, on a grid of pixel centres
    ys = (np.arange(wm.y0, wm.y1) + 0.5) * scale
    xs = (np.arange(wm.x0, wm.x1) + 0.5) * scale
    step = max(1, int(max(m.shape) / 800))
    cs = ax.contour(xs[::step], ys[::step], m[::step, ::step].astype(float), levels=[0.5],
                    colors=[color], linewidths=1.8)
    cs.set_gid(gid)
    ax.plot([], [], color=color, lw=1.8, label=label)


def _mark_pixels(ax, mask_full, extent, color, label, gid):
    """Overlay a boolean frame mask (saturated pixels ...) in one colour."""
    from matplotlib.colors import ListedColormap

    if not mask_full.any():
        return
    ax.imshow(np.ma.masked_where(~mask_full, mask_full), cmap=ListedColormap([color]),
              extent=extent, interpolation="nearest", alpha=0.9, vmin=0, vmax=1).set_gid(gid)
    ax.plot([], [], "s", color=color, label=label)


def _region_sample(image, wm, limit=200_000, seed=0):
    """Unsaturated values of a region, green/luminance channel, subsampled for histograms."""
    vals, sat, chans = image.window(wm.y0, wm.y1, wm.x0, wm.x1)
    use = wm.mask & ~sat
    if chans is not None:
        use &= (chans == 1)
    v = vals[use]
    v = v[v > 0]
    if v.size > limit:
        v = np.random.default_rng(seed).choice(v, limit, replace=False)
    return v


def measurement_figure(result, *, truth=None):
    """The figure a user looks at after ``sunangle measure``.

    Parameters
    ----------
    result : PhotoResult
        From :func:`estimator.pipeline.measure_photo`.
    truth : dict, optional
        Known truth (``ratio``, ``solid_angle_sr``); defaults to the sidecar's.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    truth = truth if truth is not None else result.truth
    img, m, est = result.image, result.measurement, result.estimate
    auto = result.auto is not None
    geo = getattr(result, "geometry", None)
    rows = 3 if geo is not None and geo.profile is not None else 2
    fig = plt.figure(figsize=(14, (8.5 if rows == 2 else 12) + 5), layout="constrained")
    gs = fig.add_gridspec(rows + 1, 3 if auto else 2, height_ratios=[1.25, 1, 1][:rows] + [1.3])
    if rows == 3:
        _penumbra_panel(fig.add_subplot(gs[2, 0]), fig.add_subplot(gs[2, 1:] if auto else gs[2, 1]),
                        geo)
    ax_img = fig.add_subplot(gs[0, 0])
    ax_seg = fig.add_subplot(gs[0, 1]) if auto else None
    ax_hist = fig.add_subplot(gs[0, -1])
    ax_ratio = fig.add_subplot(gs[1, 0])
    ax_sun = fig.add_subplot(gs[1, 1:] if auto else gs[1, 1])

    _image_panel(ax_img, result)
    if auto:
        _segmentation_panel(ax_seg, result.auto, img.scale)
    _histogram_panel(ax_hist, img, result, m)
    _ratio_panel(ax_ratio, m, truth)
    # --- solid angle against the real sun, model, flags
    _sun_panel(ax_sun, est, m, truth)
    kw_panel(fig.add_subplot(gs[rows, :]), result)  # the K-Omega picture, full width
    fig.suptitle("sun solid angle from a lit/shadow ratio", fontsize=14)
    return fig


def kw_figure(results):
    """The K-Omega picture (:mod:`estimator.report_kw`) of a result, or of several side by side.

    Parameters
    ----------
    results : PhotoResult or SolidAngleEstimate, or a list of them

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    items = list(results) if isinstance(results, (list, tuple)) else [results]
    fig, axes = plt.subplots(1, len(items), figsize=(5.6 * len(items), 6.4), layout="constrained",
                             squeeze=False)
    for ax, r in zip(axes[0], items):
        kw_panel(ax, r)
    fig.suptitle("A shadow photo measures \u03a9 \u00d7 K;" + (" " if len(items) > 1 else "\n")
                 + "the sun's size or K picks the point", fontsize=12)
    return fig


def _image_panel(ax_img, result):
    """The photo with its regions and the pixels left out."""
    img, m, auto = result.image, result.measurement, result.auto is not None
    disp, extent = _display_image(img)
    ax_img.imshow(disp, cmap="gray", extent=extent, interpolation="nearest", vmin=0, vmax=1,
                  aspect=1.0 / pixel_aspect(img))  # a pixel twice as wide is drawn so
    s = img.scale
    _outline(ax_img, result.lit, s, COLORS["lit"], "region-lit", f"lit ({m.n_lit} px)")
    _outline(ax_img, result.shadow, s, COLORS["shadow"], "region-shadow",
             f"shadow ({m.n_shadow} px)")
    sat = img.saturated
    if s > 1:
        sat = np.repeat(np.repeat(sat, s, axis=0), s, axis=1)
    left_out = m.n_lit_saturated + m.n_shadow_saturated  # those in the regions; others are not used
    _mark_pixels(ax_img, sat, (0, sat.shape[1], sat.shape[0], 0), COLORS["clipped"],
                 f"clipped ({int(img.saturated.sum())} px; "
                 + (f"{left_out} in the regions, left out)" if left_out else "none in the regions)"),
                 "excluded-clipped")
    if auto:
        lab = result.auto.labels
        band = np.kron(lab == 3, np.ones((result.auto.block * s,) * 2, bool))
        _mark_pixels(ax_img, band, (0, band.shape[1], band.shape[0], 0), COLORS["band"],
                     "edge band (penumbra, left out)", "excluded-band")
    ax_img.set_title(f"{os.path.basename(img.path or 'image')}: {img.source_format}, "
                     f"{img.mode} mode\n(display: sqrt tone map; analysis is linear)")
    ax_img.set_xlabel("x (column) [px]")
    ax_img.set_ylabel("y (row) [px]")
    ax_img.legend(loc="lower left", fontsize=8, framealpha=0.85)


def _segmentation_panel(ax_seg, a, s):
    """The region finder's block labels."""
    from matplotlib.colors import ListedColormap

    cmap = ListedColormap(["#FFFFFF", COLORS["shadow"], COLORS["lit"], COLORS["band"],
                           COLORS["clipped"], COLORS["floor"]])
    h, w = a.labels.shape
    ax_seg.imshow(a.labels, cmap=cmap, vmin=-0.5, vmax=5.5, interpolation="nearest",
                  extent=(0, w * a.block * s, h * a.block * s, 0)).set_gid("segmentation")
    for k, name in a.LABELS.items():
        ax_seg.plot([], [], "s", color=cmap(k), label=name, mec="0.5")
    ax_seg.legend(loc="lower left", fontsize=8, framealpha=0.85)
    ax_seg.set_title(f"automatic regions: Otsu on log value\nclasses {a.separation:.1f} "
                     f"sd apart; edge band {a.band_blocks} blocks of {a.block} px")
    ax_seg.set_xlabel("x (column) [px]")
    ax_seg.set_ylabel("y (row) [px]")


def _histogram_panel(ax_hist, img, result, m):
    """Histograms of log values of both regions: the ratio is their gap."""
    lv, sv = _region_sample(img, result.lit), _region_sample(img, result.shadow, seed=1)
    band = "combined" if m.band is None or m.band.fallback else m.band.name
    green = [c.ratio for c in m.channels if c.channel == "G"]
    # a mosaic's histogram is of its green pixels: the title gives their ratio, then the band's
    chan, shown = ("green channel", green[0]) if img.is_mosaic and green else (band, m.ratio)
    gap = f"log10 r = {math.log10(shown):.4f} ({chan})" if shown > 0 else f"r = {shown:.4g} ({chan})"
    if shown is not m.ratio:
        gap += f"; {band}: {math.log10(m.ratio):.4f}" if m.ratio > 0 else f"; {band}: r = {m.ratio:.4g}"
    both = np.log10(np.concatenate([lv, sv])) if lv.size and sv.size else np.array([0.0])
    bins = np.linspace(both.min(), both.max() + 1e-9, 120)
    for v, key, name in ((lv, "lit", "lit"), (sv, "shadow", "shadow")):
        if v.size:
            ax_hist.hist(np.log10(v), bins=bins, color=COLORS[key], alpha=0.75, label=name)
            ax_hist.axvline(np.log10(v.mean()), color=COLORS[key], lw=1.5, ls="-")
            ax_hist.axvline(np.log10(np.median(v)), color=COLORS[key], lw=1.5, ls="--")
    ax_hist.plot([], [], color="0.3", ls="-", label="mean")
    ax_hist.plot([], [], color="0.3", ls="--", label="median")
    ax_hist.set_xlabel(f"log10 value ({chan}; 1.0 = white level)")
    ax_hist.set_ylabel("pixels per bin")
    ax_hist.set_title(f"region values: the ratio is their gap\n{gap}")
    ax_hist.legend(fontsize=8)


def _ratio_panel(ax_ratio, m, truth):
    """Each channel's ratio beside the band's (luminance by default), with intervals.

    A clear day gives R > G > B: the sun is yellower than the sky, which is why
    the band, not any channel, is the ratio the solver needs.
    """
    band = "combined" if m.band is None or m.band.fallback else m.band.name  # not luminance
    names = [c.channel for c in m.channels] + [band]
    vals = [c.ratio for c in m.channels] + [m.ratio]
    los = [c.ratio_ci[0] for c in m.channels] + [m.ratio_ci[0]]
    his = [c.ratio_ci[1] for c in m.channels] + [m.ratio_ci[1]]
    y = np.arange(len(names))
    err = np.array([np.array(vals) - np.array(los), np.array(his) - np.array(vals)])
    ax_ratio.errorbar(vals, y, xerr=err, fmt="o", color="0.2", capsize=4, gid="ratio-points")
    ax_ratio.axvspan(m.ratio_ci[0], m.ratio_ci[1], color=COLORS["lit"], alpha=0.25,
                     label=f"{100 * m.confidence:.0f}% interval")
    if truth and "ratio" in truth:
        ax_ratio.axvline(truth["ratio"], color=COLORS["truth"], lw=2, label="truth (illuminance)")
    ax_ratio.set_yticks(y, names)
    ax_ratio.set_xlabel("lit / shadow ratio r [unitless]")
    ax_ratio.set_title(f"ratio ({m.method} method): {m.ratio:.4f} "
                       f"[{m.ratio_ci[0]:.4f}, {m.ratio_ci[1]:.4f}]")
    ax_ratio.legend(fontsize=8, loc="best")
    ax_ratio.margins(x=0.3)


def _penumbra_panel(ax, ax_res, geo):
    """The measured profile across the edge with the fitted penumbra model, and residuals."""
    prof, fit, pitch = geo.profile, geo.fit, geo.pitch_px
    x = np.asarray(prof.centres_px, float)
    model = edge_profile(x, **fit.model_args)
    ax.errorbar(x * pitch, prof.means, yerr=prof.se, fmt=".", color="0.3", ms=3,
                label="measured (strip means)", gid="penumbra-profile")
    fine = np.linspace(x.min(), x.max(), 600)
    ax.plot(fine * pitch, edge_profile(fine, **fit.model_args), color=COLORS["lit"], lw=2,
            label="limb-darkened disk, blurred", gid="penumbra-model")
    d = geo.to_dict()
    title = ("penumbra: no confident size (see the flags)" if d["geometric_solid_angle_sr"] is None
             else f"penumbra {d['penumbra_width_px']:.1f} px: sun diameter "
                  f"{d['geometric_angular_diameter_deg']:.4f} deg, implied K "
                  f"{d['implied_luminance_ratio']:.3g}")
    ax.set_title(title)
    ax.set_xlabel("distance across the edge, lit side positive [px]")
    ax.set_ylabel("band value (luminance) [relative]")
    ax.legend(fontsize=8)
    ax_res.axhline(0, color="0.5", lw=1)
    ax_res.errorbar(x * pitch, (prof.means - model) / np.maximum(prof.se, 1e-12), fmt=".",
                    color="0.3", ms=3, gid="penumbra-residuals")
    ax_res.set_xlabel("distance across the edge [px]")
    ax_res.set_ylabel("residual / standard error")
    ax_res.set_title(f"fit residuals: chi2 {fit.chi2:.0f} for {fit.dof} degrees of freedom")


def _sun_panel(ax, est, m, truth):
    om = est.solid_angle_sr
    ci = est.solid_angle_ci_sr
    ax.set_yticks([])
    ax.errorbar([om], [0.82], xerr=[[om - ci[0]], [ci[1] - om]] if ci else None, fmt="o",
                color="0.1", capsize=5, ms=8, label="this photo", gid="solid-angle")
    sun = est.sun.solid_angle_sr  # on the photo's day when known
    ax.axvline(sun, color=COLORS["sun"], ls="--", lw=1.5, label=f"real sun {sun:.3g} sr")
    ax.axvline(4 * math.pi / TEXTBOOK_LUMINANCE_RATIO, color=COLORS["textbook"], ls=":", lw=2,
               label="textbook 4\u03c0/300000")
    if truth and "solid_angle_sr" in truth:
        ax.axvline(truth["solid_angle_sr"], color=COLORS["truth"], lw=2, alpha=0.7,
                   label="truth (synthetic)")
    lo = min(om if not ci else ci[0], sun, 4 * math.pi / 3e5)
    hi = max(om if not ci else ci[1], sun)
    ax.set_xlim(max(0.0, lo - 0.25 * (hi - lo) - 1e-6), hi + 0.25 * (hi - lo) + 1e-6)
    ax.set_ylim(0, 1)
    ax.set_xlabel("sun solid angle \u03a9 [sr]")
    ax.legend(fontsize=8, loc="upper right")
    d = est.to_dict()
    lines = [
        f"\u03a9 = {om:.4g} sr" + (f"  [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else ""),
        f"angular diameter {d['angular_diameter_deg']:.4f} deg (real sun "
        f"{d['real_sun_angular_diameter_deg']:.4f} deg); {d['relative_to_sun']:.3f} x the real sun",
        f"model: {d['model']}: {d['model_reason']}",
        f"K = {d['luminance_ratio']:.6g}",
        "flags: " + (", ".join(m.flag_names) if m.flags else "none"),
    ]
    ax.text(0.01, 0.02, "\n".join(_wrap(t, 78) for t in lines), transform=ax.transAxes,
            fontsize=8.5, va="bottom", family="monospace", gid="summary-text",
            bbox=dict(facecolor="white", alpha=0.9, edgecolor="0.8"))
    ax.set_title("solid angle against the real sun")


def _wrap(text, width):
    return "\n   ".join(textwrap.wrap(text, width)) or text


def pitfall_figure(raw, naive, srgb):
    """The JPEG-vs-RAW pitfall: the same scene measured linearly and display encoded.

    Parameters
    ----------
    raw, naive, srgb : PhotoResult
        The RAW measured linearly, the JPEG taken as linear, and the JPEG through
        the inverse sRGB curve (see :func:`estimator.pipeline.pitfall_results`);
        `raw` carries the truth.
    """
    plt = pyplot()
    truth = raw.truth
    fig = plt.figure(figsize=(14, 5.2), layout="constrained")
    gs = fig.add_gridspec(1, 3, width_ratios=[1, 1, 1.2])
    for k, (res, title) in enumerate(((raw, "RAW (DNG), decoded linearly"),
                                      (naive, "camera JPEG, values taken as linear"))):
        ax = fig.add_subplot(gs[0, k])
        disp, extent = _display_image(res.image)
        if res.image.source_format == "jpeg":
            disp = res.image.data / max(float(res.image.data.max()), 1e-9)  # as a viewer shows it
        ax.imshow(disp, cmap="gray", extent=extent, vmin=0, vmax=1)
        _outline(ax, res.lit, res.image.scale, COLORS["lit"], "region-lit", "lit")
        _outline(ax, res.shadow, res.image.scale, COLORS["shadow"], "region-shadow", "shadow")
        ax.set_title(f"{title}\nratio {res.measurement.ratio:.3f}, \u03a9 = "
                     f"{res.estimate.solid_angle_sr:.3g} sr")
        ax.set_xlabel("x (column) [px]")
        ax.set_ylabel("y (row) [px]")
        ax.legend(loc="lower left", fontsize=8)
    ax = fig.add_subplot(gs[0, 2])
    labels = ["RAW, linear", "JPEG as linear", "JPEG, inverse sRGB"]
    results = [raw, naive, srgb]
    oms = [r.estimate.solid_angle_sr for r in results]
    colors = [COLORS["truth"], COLORS["clipped"], COLORS["lit"]]
    bars = ax.barh(labels, oms, color=colors, gid="pitfall-bars")
    for b, r in zip(bars, results):
        ax.text(b.get_width(), b.get_y() + b.get_height() / 2,
                f" r={r.measurement.ratio:.2f}, {r.estimate.solid_angle_sr / truth['solid_angle_sr'] - 1:+.0%}",
                va="center", fontsize=9)
    ax.axvline(truth["solid_angle_sr"], color="0.1", ls="--", label=f"truth {truth['solid_angle_sr']:.3g} sr")
    ax.set_xlabel("sun solid angle \u03a9 [sr]")
    ax.set_title("the same scene, three ways")
    ax.legend(fontsize=8, loc="lower right")
    ax.margins(x=0.45)
    ax.invert_yaxis()
    fig.suptitle("pitfall: a display-encoded photo gives the wrong solid angle", fontsize=14)
    return fig


def save_figure(fig, path, *, force=False, dpi=110):
    """Write a figure atomically (png, pdf or svg by extension); refuse to overwrite without force."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in FIGURE_FORMATS:
        raise EstimatorError(f"{path}: report must end in .png, .pdf or .svg")
    import matplotlib

    meta = {".png": {"Software": None}, ".pdf": {"CreationDate": None, "Producer": None},
            ".svg": {"Date": None}}[ext]
    # rendered in memory first: a backend whose write fails (a full disk) raises its own errors
    # (the PDF writer: "Error -2 while flushing", AttributeError); a plain write fails cleanly
    check_output([path], force)  # before the rendering
    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "estimator"}):
        fig.savefig(buf, format=ext[1:], dpi=dpi, metadata=meta)
    with atomic_path(path, force) as tmp, open(tmp, "wb") as f:
        f.write(buf.getbuffer())
    pyplot().close(fig)
    return path


def pareto_front(points):
    """Indices of the points not dominated in (time, error), sorted by time."""
    idx = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], float("inf")
    for i in idx:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def speed_accuracy_figure(summary, bare_seconds, megapixels):
    """Speed against accuracy of every bench method, with the Pareto front and the bare decode.

    `summary` is the bench's accuracy summary (rows with method, seconds_largest,
    rmse, rmse_uniform, crb_uniform).
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(14, 6), layout="constrained")
    est_colors = {"mean": COLORS["shadow"], "median": COLORS["lit"], "edge": COLORS["truth"],
                  "fit": COLORS["floor"]}
    markers = {"mosaic": "o", "rgb": "s", "half": "^"}
    for ax, key, title in ((axes[0], "rmse_uniform", "uniform scenes (the Cramer-Rao bound applies)"),
                           (axes[1], "rmse", "all scenes (uniform, noise texture, tiles)")):
        pts = []
        for row in summary:
            t, e = row["seconds_largest"], row[key]
            if not (math.isfinite(t) and math.isfinite(e)):
                continue
            name = row["method"]
            if name.startswith("baseline"):
                ax.scatter(t, e, marker="X", s=120, color=COLORS["clipped"], zorder=3)
                ax.annotate(name.replace("baseline: ", ""), (t, e), fontsize=8,
                            xytext=(5, 5), textcoords="offset points")
            else:
                mode, regions, est = name.split("/")
                ax.scatter(t, e, marker=markers[mode], s=60, zorder=3,
                           color=est_colors[est], facecolors=est_colors[est] if regions == "file" else "none")
            pts.append((t, e, name))
        front = pareto_front([(p[0], p[1]) for p in pts])
        fx = [pts[i][0] for i in front]
        fy = [pts[i][1] for i in front]
        ax.step(fx, fy, where="post", color="0.3", lw=1, ls="--", label="Pareto front", gid="pareto")
        for i in front:
            ax.annotate(pts[i][2], (pts[i][0], pts[i][1]), fontsize=7, color="0.25",
                        xytext=(4, -10), textcoords="offset points")
        if key == "rmse_uniform":
            crb = np.nanmean([r["crb_uniform"] for r in summary])
            ax.axhline(crb, color="0.1", ls=":", label=f"Cramer-Rao bound {crb:.2g}")
        ax.axvline(bare_seconds, color=COLORS["textbook"], lw=2, alpha=0.6,
                   label=f"bare rawpy decode {bare_seconds * 1000:.0f} ms")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(f"time per photo at {megapixels:g} MP [s]")
        ax.set_ylabel("RMSE of the solid angle [relative]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    for est, col in est_colors.items():
        axes[1].scatter([], [], color=col, label=f"estimator {est}")
    for mode, mk in markers.items():
        axes[1].scatter([], [], marker=mk, color="0.4", label=f"decode {mode}")
    axes[1].scatter([], [], marker="o", facecolors="none", color="0.4", label="auto regions (hollow)")
    axes[1].scatter([], [], marker="X", color=COLORS["clipped"], label="baselines")
    axes[0].legend(fontsize=8, loc="upper left")
    axes[1].legend(fontsize=8, loc="upper left", ncol=2)
    fig.suptitle("speed against accuracy: every method on the same synthetic scenes", fontsize=13)
    return fig


def stability_figure(names, columns, status, labels):
    """Where each method breaks down: a (methods, stressors) map from the bench's stability matrix."""
    from matplotlib.colors import ListedColormap

    plt = pyplot()
    cmap = ListedColormap(["#009E73", "#56B4E9", "#E69F00", "#D55E00"])
    fig, ax = plt.subplots(figsize=(13, 0.36 * len(names) + 2.5), layout="constrained")
    ax.imshow(status, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto", gid="stability-map")
    for i in range(len(names)):
        for j in range(len(columns)):
            ax.text(j, i, labels[i][j], ha="center", va="center", fontsize=8)
    ax.set_xticks(range(len(columns)), columns, fontsize=8, rotation=25, ha="right")
    ax.set_yticks(range(len(names)), names, fontsize=8)
    for k, lab in enumerate(["never over 5%", "refused (error, no number)",
                             "over 5%, flagged", "over 5%, SILENT"]):
        ax.scatter([], [], marker="s", s=80, color=cmap(k), label=lab)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, fontsize=8, frameon=False)
    ax.set_title("where each method breaks down: the first stress level with a solid-angle error "
                 "over 5% (cell text), and whether it said so", pad=28, fontsize=10)
    return fig


# --------------------------------------------------------- a series of photos (batch)
def series_figure(rows, combined=None, used=(), axis=None):
    """The figure of ``sunangle batch --report``: solid angle and ratio of every photo.

    Parameters
    ----------
    rows : list of dict
        RESULTS rows (:data:`estimator.batch.results.COLUMNS`).
    combined : dict, optional
        ``Combined.to_dict()`` of the series: drawn as a band with its summary as title.
    used : iterable of str
        Paths of the photos in the combined estimate (filled markers); the other
        ok photos are drawn hollow with their flags.
    axis : (list, str), optional
        x of every ok row (numbers or datetimes) and its label; default: the
        photos in order, named by file.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = pyplot()
    ok = [r for r in rows if r["status"] == "ok" and r["solid_angle_sr"] is not None]
    used = set(used)
    x, xlabel = axis or (list(range(len(ok))), "photo (sorted by path)")
    names = [os.path.basename(r["path"]) for r in ok] if axis is None and len(ok) <= 40 else None
    fig, (ax_om, ax_r) = plt.subplots(2, 1, figsize=(11, 7.5), sharex=True, layout="constrained")
    for ax, key, ci_key, label in ((ax_om, "solid_angle_sr", "solid_angle_ci_sr",
                                    "solid angle [sr]"), (ax_r, "ratio", "ratio_ci", "ratio")):
        for inside in (True, False):
            sel = [i for i, r in enumerate(ok) if (r["path"] in used) == inside]
            if not sel:
                continue
            y = np.array([ok[i][key] for i in sel], float)
            ci = np.array([[ok[i][f"{ci_key}_lo"], ok[i][f"{ci_key}_hi"]] for i in sel], float)
            color = COLORS["shadow"] if inside else COLORS["clipped"]
            ax.errorbar([x[i] for i in sel], y, yerr=np.nan_to_num(np.abs(ci.T - y)), fmt="o",
                        color=color, mfc=color if inside else "none", capsize=3, lw=1,
                        label="in the combined estimate" if inside else "flagged (left out)", gid=f"{key}-{inside}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for xi, r in zip(x, ok):
        if r["path"] not in used and r["flags"]:
            ax_om.annotate(r["flags"].replace(";", "\n"), (xi, r["solid_angle_sr"]), fontsize=6,
                           color=COLORS["clipped"], xytext=(4, 4), textcoords="offset points")
    truth = [(xi, r["truth_solid_angle_sr"]) for xi, r in zip(x, ok) if r.get("truth_solid_angle_sr")]
    if truth:
        ax_om.scatter(*zip(*truth), marker="_", s=200, color=COLORS["truth"], label="truth", zorder=3)
    ax_om.axhline(SUN_SOLID_ANGLE_SR, color=COLORS["sun"], ls="--", lw=1,
                  label=f"real sun {SUN_SOLID_ANGLE_SR:.3g} sr")
    title = f"{len(ok)} photos measured, {len(rows) - len(ok)} failed (not drawn)"
    if combined:
        lo, hi = combined["solid_angle_ci_sr"]
        ax_om.axhspan(lo, hi, color=COLORS["textbook"], alpha=0.25, gid="combined-band")
        ax_om.axhline(combined["solid_angle_sr"], color=COLORS["textbook"], lw=2,
                      label=f"combined {combined['solid_angle_sr']:.4g} sr")
        title += "\ncombined: " + _wrap(combined["summary"], 130)
    ax_om.legend(fontsize=8, loc="best")
    ax_r.set_xlabel(xlabel)
    if names is not None:
        ax_r.set_xticks(x, names, rotation=40, ha="right", fontsize=7)
    fig.suptitle(title, fontsize=10)
    return fig


__all__ += ["series_figure"]
