"""Small statistics helpers shared by the estimators."""

from __future__ import annotations

import numpy as np

__all__ = ["t_quantile", "cluster_var", "blocked_var", "MIN_BLOCKS"]


def t_quantile(confidence, dof):
    from scipy import stats
    return float(stats.t.ppf(0.5 + confidence / 2.0, max(dof, 1)))


def cluster_var(infl):
    """Cluster-robust variance from per-tile influence values: G/(G-1) * sum(z^2)."""
    g = infl.size
    if g < 2:
        return float("inf")
    return float(g / (g - 1) * np.sum(infl**2))


#: Fewest blocks a coarser blocking level needs to count in :func:`blocked_var`.
MIN_BLOCKS = 10


def blocked_var(infl, centers, tile):
    """Cluster-robust variance that respects spatial correlation, by blocking.

    Tiles are merged into blocks of 1, 2, 4, 8 ... tiles a side and the
    cluster variance is computed at each level; correlated texture makes it
    grow until blocks are wider than the correlation length, so the largest
    value over the levels that still have ``MIN_BLOCKS`` blocks is used (the
    blocking method of Flyvbjerg and Petersen, J. Chem. Phys. 91, 461 (1989),
    doi:10.1063/1.457480, in two dimensions).

    Returns
    -------
    (float, int)
        Variance, and the number of blocks at the level used (its units).
    """
    best, units = cluster_var(infl), infl.size
    b = 2
    while True:
        key_y = np.floor(centers[:, 0] / (b * tile)).astype(np.int64)
        key_x = np.floor(centers[:, 1] / (b * tile)).astype(np.int64)
        _, inv = np.unique(key_y * 1_000_003 + key_x, return_inverse=True)
        g = int(inv.max()) + 1 if inv.size else 0
        if g < MIN_BLOCKS:
            break
        v = cluster_var(np.bincount(inv, weights=infl))
        if v > best:
            best, units = v, g
        b *= 2
    return best, units
