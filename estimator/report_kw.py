"""The K-Omega picture: which pairs (sun/sky luminance ratio K, sun solid angle Omega) a photo allows.

A photo of a shadow measures one product, ``Omega K = pi (r F_shadow - F_lit) / cos theta_i``
(docs/physics.md): on log-log axes a line of slope -1, a band from the ratio's
interval. Any one more fact picks a point on it: a K (the textbook's 300,000) gives
Omega; the real sun's Omega on the day gives K; the penumbra's width gives Omega
without K. :func:`kw_panel` draws it on an axes; :func:`estimator.report.kw_figure`
draws it alone, for one result or several side by side (the measure report has it at
the bottom). No pyplot here: the caller's axes (so :mod:`estimator.report` imports this
module, not the other way round).
"""

from __future__ import annotations

import math

import numpy as np

from . import radiometry as rad

__all__ = ["kw_panel", "kw_points"]

#: Okabe-Ito colours, the same roles as ``estimator.report.COLORS``.
COLORS = {"photo": "#0072B2", "penumbra": "#CC79A7", "sun": "#E69F00", "k": "#56B4E9",
          "sun_point": "#D55E00", "sky": "#009E73"}
_PHOTO, _PENUMBRA = COLORS["photo"], COLORS["penumbra"]


def _parts(result):
    """(SolidAngleEstimate, GeometricEstimate or None, title) of a PhotoResult or an estimate."""
    est = getattr(result, "estimate", result)
    geo = getattr(result, "geometry", None)
    image = getattr(result, "image", None)
    name = getattr(image, "path", None)
    title = name.replace("\\", "/").rsplit("/", 1)[-1] if name else f"ratio {est.ratio:.4g}"
    return est, geo, title


def _product(est, ratio):
    """Omega K that a ratio means under the estimate's scene model (None: no sun signal). [sr]"""
    m = est.model
    if ratio * m.sky_view_shadow <= m.sky_view_lit:
        return None
    return float(rad.sun_solid_angle(ratio, 1.0, m.incidence_rad, m.sky_view_lit, m.sky_view_shadow))


def kw_points(result):
    """The numbers the picture draws, as a dict (for tests and for people).

    Keys: ``product`` and ``product_ci`` (Omega K and its interval, [sr]); ``used``
    (K given, Omega it gives); ``real_sun`` (the sun's Omega on the day, the K it
    implies, and their intervals); ``penumbra`` (the penumbra's Omega and K) when
    measured, else None.
    """
    est, geo, _ = _parts(result)
    rci = est.ratio_ci or (est.ratio, est.ratio)
    lo = _product(est, rci[0])
    prod_ci = (lo if lo is not None else 0.0, _product(est, rci[1]))
    sun = est.sun
    out = {
        "product": _product(est, est.ratio), "product_ci": prod_ci,
        "used": {"K": est.luminance_ratio, "K_ci": est.luminance_ratio_ci,
                 "omega": est.solid_angle_sr, "omega_ci": est.solid_angle_ci_sr},
        "real_sun": {"omega": sun.solid_angle_sr, "omega_ci": sun.solid_angle_ci_sr,
                     "K": est.real_sun_luminance_ratio, "K_ci": est.real_sun_luminance_ratio_ci,
                     "day": sun.day},
        "penumbra": None,
    }
    if geo is not None and geo.solid_angle_sr is not None:
        out["penumbra"] = {"omega": geo.solid_angle_sr, "omega_ci": geo.solid_angle_ci_sr,
                           "K": geo.implied_luminance_ratio, "K_ci": geo.implied_luminance_ratio_ci}
    return out


def _limits(p):
    """Log ranges holding every point drawn, a factor 3 beyond them."""
    oms = [p["used"]["omega"], *p["real_sun"]["omega_ci"]]
    ks = [p["used"]["K"], p["real_sun"]["K"]]
    if p["penumbra"]:
        oms.append(p["penumbra"]["omega"])
        ks.append(p["penumbra"]["K"])
    oms, ks = [v for v in oms if v], [v for v in ks if v]
    return (min(oms) / 3, max(oms) * 3), (min(ks) / 3, max(ks) * 3)


def _k(v):
    """K to 4 significant figures with thousands separators, as the command line prints it."""
    return f"{float(f'{v:.4g}'):,.0f}"


def _k_ci(ci):
    return f" [{_k(ci[0])}, {_k(ci[1])}]" if ci else ""


def _ticks(ax, top):
    """Plain tick labels (2e-05 sr, 300,000, 0.53 deg) at 1, 2, 5 of each decade."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis, fmt in ((ax.xaxis, lambda v, _: f"{v:.0e}".replace("e-0", "e-")),
                      (ax.yaxis, lambda v, _: f"{v:,.0f}" if v >= 1 else f"{v:.2g}"),
                      (top.xaxis, lambda v, _: f"{v:.2g}")):
        axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(fmt))
        axis.set_minor_formatter(NullFormatter())


def _err(value, ci):
    return None if not ci else [[value - ci[0]], [ci[1] - value]]


def kw_panel(ax, result, *, legend=True, clear_sky=None):
    """Draw the K-Omega picture of one result on `ax`; returns :func:`kw_points`' dict.

    `clear_sky`: an :class:`estimator.colour.clearsky.ClearSkyBand` for the photo's sun
    height, drawn as the K band clear skies give (its K holds the sun's size it was made for).
    """
    est, _, title = _parts(result)
    p = kw_points(result)
    (x0, x1), (y0, y1) = _limits(p)
    if clear_sky is not None:  # the clear-sky band in view
        y0, y1 = min(y0, clear_sky.luminance_ratio[0] / 1.5), max(y1, clear_sky.luminance_ratio[1] * 1.5)
    x = np.geomspace(x0, x1, 200)
    c_lo, c_hi = p["product_ci"]
    ax.fill_between(x, np.maximum(c_lo / x, 1e-300), c_hi / x, color=_PHOTO, alpha=0.25, lw=0,
                    label="what the photo allows (band: 95% interval):\n\u03a9 K = \u03c0 (r F_shadow "
                    f"\u2212 F_lit) / cos \u03b8 = {p['product']:.3g} sr", gid="kw-photo-band")
    ax.plot(x, p["product"] / x, color=_PHOTO, lw=1.5, gid="kw-photo-line")
    u, s, pen = p["used"], p["real_sun"], p["penumbra"]
    if clear_sky is not None:
        k0, k1 = clear_sky.luminance_ratio
        ax.axhspan(k0, k1, color=COLORS["sky"], alpha=0.18, lw=0, gid="kw-clear-sky",
                   label=f"clear skies at sun zenith {clear_sky.sun_zenith_deg:.0f} deg (SPCTRL2, "
                   f"haze and water vapour): K {_k(k0)}-{_k(k1)}")
        p["clear_sky"] = {"K": clear_sky.luminance_ratio, "ratio": clear_sky.ratio,
                          "inside": clear_sky.holds_ratio(est.ratio)}
    ax.axhline(u["K"], color=COLORS["k"], ls=":", lw=2, gid="kw-k-used",
               label=f"K used: {_k(u['K'])}" + (" (the textbook's)" if u["K"] == 3e5 else "")
               + _k_ci(u["K_ci"]))
    if u["K_ci"]:
        ax.axhspan(*u["K_ci"], color=COLORS["k"], alpha=0.15, lw=0)
    ax.axvspan(*s["omega_ci"], color=COLORS["sun"], alpha=0.35, lw=0, gid="kw-sun-band")
    when = f"on {s['day']}" if s["day"] else "mean; the band spans the year"
    ax.axvline(s["omega"], color=COLORS["sun"], lw=1.5, gid="kw-sun-line",
               label=f"the real sun's \u03a9 ({when}): {s['omega']:.4g} sr")
    if pen:
        if pen["omega_ci"]:
            ax.axvspan(*pen["omega_ci"], color=_PENUMBRA, alpha=0.3, lw=0, gid="kw-penumbra-band")
        ax.axvline(pen["omega"], color=_PENUMBRA, lw=1.5, ls="--", gid="kw-penumbra-line",
                   label=f"the penumbra's \u03a9 (no K needed): {pen['omega']:.4g} sr")
    marks = [(u["omega"], u["K"], _err(u["omega"], u["omega_ci"]), None, "o", "0.1",
              f"K used \u2192 \u03a9 = {u['omega']:.3g} sr ({est.relative_to_sun:.2f}\u00d7 the real sun)"),
             (s["omega"], s["K"], None, _err(s["K"], s["K_ci"]), "s", COLORS["sun_point"],
              f"real sun \u2192 K = {_k(s['K'])}{_k_ci(s['K_ci'])}")]
    if pen:
        marks.append((pen["omega"], pen["K"], _err(pen["omega"], pen["omega_ci"]),
                      _err(pen["K"], pen["K_ci"]) if pen["K"] else None, "D", _PENUMBRA,
                      f"penumbra \u2192 K = {_k(pen['K'])}{_k_ci(pen['K_ci'])}" if pen["K"]
                      else "penumbra"))
    for i, (mx, my, xerr, yerr, marker, color, text) in enumerate(marks):
        if not my:
            continue
        if xerr or yerr:
            ax.errorbar([mx], [my], xerr=xerr, yerr=yerr, fmt="none", ecolor=color, capsize=4,
                        zorder=5)
        ax.plot([mx], [my], marker, color=color, ms=7, zorder=5, gid=f"kw-point-{i}")
        # the line falls to the right: above-right and below-left of a point are off it
        right = math.log(mx) > 0.5 * (math.log(x0) + math.log(x1))
        off = 7 + 12 * i  # staggered: points close together keep their labels apart
        ax.annotate(text, (mx, my), xytext=(-7, -off) if right else (7, off),
                    textcoords="offset points", ha="right" if right else "left",
                    va="top" if right else "bottom", fontsize=8, color=color, zorder=6)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("\u03a9: the sun's solid angle, how big it looks [sr]")
    ax.set_ylabel("K: how much brighter the sun's disk is than the sky")
    top = ax.secondary_xaxis("top", functions=(_diameter_deg, _solid_angle))
    top.set_xlabel("angular diameter [deg]", fontsize=8)
    _ticks(ax, top)
    ax.grid(True, which="both", alpha=0.2)
    ax.set_title(f"{title}: the pairs (\u03a9, K) this photo allows", fontsize=10)
    if legend:  # below the axes: it never covers data
        ax.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1,
                  frameon=False)
    return p


def _diameter_deg(om):
    om = np.clip(np.asarray(om, float), 1e-300, 4 * math.pi)
    return np.degrees(4.0 * np.arcsin(np.sqrt(om / (4.0 * math.pi))))


def _solid_angle(deg):
    d = np.clip(np.radians(np.asarray(deg, float)), 0.0, 2 * math.pi)
    return 4.0 * math.pi * np.sin(d / 4.0) ** 2
