"""Image-side scene model: a constant ratio, or one over a smooth illumination surface.

Each region's tiles give a log mean (channels averaged, so a tile is one
observation). The models are

``constant``   log m_t = a + beta*[t is lit]
``planar``     ... + b1*u + b2*v
``quadratic``  ... + b3*u^2 + b4*u*v + b5*v^2

with (u, v) the tile centre in frame units about the frame centre, fitted by
least squares. The model with the lowest Bayesian information criterion
``BIC = N*log(RSS/N) + k*log(N)`` is used: a gradient (vignetting, a sky
gradient, uneven light) is modelled only when the data need it, and
``exp(beta)`` is the ratio. The standard error of beta comes
from a cluster sandwich over blocks of tiles (see :func:`estimator.stats.robust.blocked_var`).

References
----------
.. [1] G. Schwarz, "Estimating the dimension of a model," *Ann. Statist.*,
   vol. 6, no. 2, pp. 461-464, 1978, doi:10.1214/aos/1176344136.
.. [2] R. E. Kass and A. E. Raftery, "Bayes factors," *J. Amer. Statist.
   Assoc.*, vol. 90, pp. 773-795, 1995, doi:10.1080/01621459.1995.10476572
   (a BIC difference above 10 is "very strong" evidence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..stats.nearest import grid_distance, nearest_distance
from ..stats.robust import blocked_var

__all__ = ["SURFACES", "IlluminationFit", "fit_illumination", "tile_log_means", "step_confounding"]

SURFACES = ("constant", "planar", "quadratic")


@dataclass(frozen=True)
class IlluminationFit:
    """Result of :func:`fit_illumination`.

    Attributes
    ----------
    surface : str
        The BIC choice (or the forced surface).
    log_ratio, log_ratio_se : float
        beta and its standard error under that surface. [unitless]
    dof : int
        Residual degrees of freedom.
    bic : dict
        BIC of every surface fitted.
    delta_bic : float
        BIC(constant) - BIC(chosen): how strongly the data ask for the gradient.
    edge_residual_lit, edge_residual_shadow : float
        Mean residual of the tiles nearest the other region (penumbra check).
    edge_residual_se_lit, edge_residual_se_shadow : float
    step_confounding : float
        R^2 of the lit/shadow indicator on the chosen surface's gradient terms: how well a
        gradient alone can mimic the step (:func:`step_confounding`).
    """

    surface: str
    log_ratio: float
    log_ratio_se: float
    dof: int
    bic: dict
    delta_bic: float
    edge_residual_lit: float
    edge_residual_shadow: float
    edge_residual_se_lit: float
    edge_residual_se_shadow: float
    step_confounding: float = 0.0


def tile_log_means(stats, min_fill=0.5, channel=None, weights=None):
    """Per-tile log mean with channels averaged (or of one channel, or of a band's value).

    `weights` (one per channel) makes a tile's value ``log(sum(w_c m_c))``, the
    band's value (:mod:`estimator.colour.bands`); default: the mean of the channels' logs.
    Well-filled tiles only.

    Returns
    -------
    (y, centers, n) : ndarrays of the kept tiles
    """
    chans = [c for c in range(stats.sums.shape[0]) if stats.counts[c].sum() > 0]
    if channel is not None:
        chans = [channel]
    elif weights is not None:
        chans = [c for c in chans if weights[c]]
    counts = stats.counts[chans]
    full = counts.sum(axis=0)
    keep = (full >= min_fill * full.max()) & np.all(counts > 0, axis=0)
    means = stats.sums[chans][:, keep] / counts[:, keep]
    keep_pos = np.all(means > 0, axis=0)
    if weights is not None and channel is None:
        w = np.array([weights[c] for c in chans])[:, None]
        y = np.log(np.sum(w * means[:, keep_pos], axis=0))
    else:
        y = np.log(means[:, keep_pos]).mean(axis=0)
    idx = np.flatnonzero(keep)[keep_pos]
    return y, stats.centers[idx], full[idx]


def _design(lit_flag, uv, surface):
    cols = [np.ones_like(lit_flag), lit_flag]
    u, v = uv[:, 0], uv[:, 1]
    if surface in ("planar", "quadratic"):
        cols += [u, v]
    if surface == "quadratic":
        cols += [u * u, u * v, v * v]
    return np.column_stack(cols)


def _ols(X, y, centers, tile):
    """Least squares; the ratio term's variance is a blocked cluster sandwich."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    n, k = X.shape
    rss = float(resid @ resid)
    try:
        xtx_inv = np.linalg.inv(X.T @ X)
    except np.linalg.LinAlgError:
        return beta, float("inf"), resid, rss, 0, float("inf")
    # influence of each tile on beta[1]: row 1 of (X'X)^-1 X' times the residual
    infl = (X @ xtx_inv[1]) * resid * n / max(n - k, 1)  # small-sample (n/(n-k)) correction
    var, units = blocked_var(infl, centers, tile)
    bic = n * math.log(max(rss, 1e-300) / n) + k * math.log(n)
    return beta, var, resid, rss, min(units, n) - k, bic


def step_confounding(X):
    """R^2 of the lit indicator (column 1 of the design `X`) on the other columns.

    0 when position says nothing about which region a tile is in (the regions interleave),
    0.75 for two halves of a frame side by side (a step against a ramp), 12/13 = 0.92 for
    two regions a gap of their own width apart, 0.96 for a gap of twice it: the nearer 1,
    the more a smooth surface extrapolated across the gap can pass for the step (the
    variance inflation 1/(1 - R^2) of the ratio term is what the data cannot separate).
    """
    lit = X[:, 1]
    rest = np.delete(X, 1, axis=1)
    coef, *_ = np.linalg.lstsq(rest, lit, rcond=None)
    res, dev = lit - rest @ coef, lit - lit.mean()
    return float(1.0 - (res @ res) / (dev @ dev)) if dev @ dev > 0 else 1.0


def fit_illumination(lit_stats, shadow_stats, tile, data_shape, *, surface=None,
                     edge_tiles=1.0, channel=None, weights=None, pitches=None):
    """Fit the constant and gradient surfaces to tile log means; choose by BIC.

    Parameters
    ----------
    lit_stats, shadow_stats : TileStats
        Tile statistics, at most a few thousand tiles each (see
        :func:`estimator.measure.tiles.coarsen`).
    tile : float
        Tile pitch of the statistics (the blocking unit of the interval). [px]
    data_shape : (int, int)
        Data-array shape (for normalising coordinates).
    surface : str, optional
        Force one surface instead of choosing by BIC.
    edge_tiles : float
        Tiles within this many tile widths of the nearest tile of the other
        region count as "at the edge" for the penumbra check.
    channel : int, optional
        Fit one CFA channel instead of the channel average.
    weights : sequence of float, optional
        Fit a band's value (see :func:`tile_log_means`).
    pitches : (float, float), optional
        Tile pitch of the lit and of the shadow statistics, when each is a regular
        grid: the distances to the other region are then found from its boundary
        tiles (the same numbers, fewer pairs). [px]

    Returns
    -------
    IlluminationFit or None
        None when there are too few tiles to fit the quadratic surface.
    """
    yl, cl, _ = tile_log_means(lit_stats, channel=channel, weights=weights)
    ys, cs, _ = tile_log_means(shadow_stats, channel=channel, weights=weights)
    n = yl.size + ys.size
    if yl.size < 4 or ys.size < 4 or n < 16:
        return None
    y = np.concatenate([yl, ys])
    centers = np.concatenate([cl, cs])
    h, w = data_shape
    uv = np.column_stack([(centers[:, 1] - w / 2) / w, (centers[:, 0] - h / 2) / h])
    lit_flag = np.concatenate([np.ones(yl.size), np.zeros(ys.size)])
    fits = {}
    for s in SURFACES:
        X = _design(lit_flag, uv, s)
        if X.shape[0] > X.shape[1] + 2:
            fits[s] = _ols(X, y, centers, tile)
    if surface is None:
        chosen = min(fits, key=lambda s: fits[s][5])
    else:
        chosen = surface
    beta, var, resid, _, dof, _ = fits[chosen]
    confounding = step_confounding(_design(lit_flag, uv, chosen)) if chosen != "constant" else 0.0
    const = fits["constant"]
    # penumbra check: residuals of the tiles nearest the other region
    if pitches is None:
        d_l, d_s = nearest_distance(cl, cs)[0], nearest_distance(cs, cl)[0]
    else:
        d_l, d_s = grid_distance(cl, cs, pitches[1]), grid_distance(cs, cl, pitches[0])
    rl, rs = resid[: yl.size], resid[yl.size:]
    s_res = math.sqrt(max(float(resid @ resid) / max(dof, 1), 0.0))

    def edge(res, d):
        # mean residual of the strip of tiles nearest the other region, against the
        # spread of equally wide strips further in (the null includes texture that
        # is correlated over several tiles, which a per-tile standard error misses)
        width = edge_tiles * tile
        band = np.floor((d - d.min()) / width).astype(int)
        means = [float(res[band == k].mean()) for k in range(band.max() + 1)
                 if np.count_nonzero(band == k) >= 3]
        if len(means) < 4 or np.count_nonzero(band == 0) < 3:
            return 0.0, float("inf")
        return means[0], float(np.std(means[1:], ddof=1)) or s_res

    el, sel = edge(rl, d_l)
    es, ses = edge(rs, d_s)
    return IlluminationFit(
        surface=chosen, log_ratio=float(beta[1]), log_ratio_se=float(math.sqrt(var)),
        dof=int(dof), bic={s: float(f[5]) for s, f in fits.items()},
        delta_bic=float(const[5] - fits[chosen][5]),
        edge_residual_lit=el, edge_residual_shadow=es, edge_residual_se_lit=sel,
        edge_residual_se_shadow=ses, step_confounding=confounding)
