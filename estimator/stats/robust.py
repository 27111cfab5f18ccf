"""Robust statistics of tile means: the exact median, t quantiles, cluster-robust variances."""

from __future__ import annotations

import numpy as np

from .distributions import t_ppf

__all__ = ["median", "t_quantile", "cluster_var", "blocked_var", "blocked_var_rows", "BlockIndex",
           "MIN_BLOCKS", "MAD_TO_SD"]

#: Median absolute deviation -> standard deviation for normal data: 1 / Phi^-1(3/4)
#: (F. R. Hampel, J. Amer. Statist. Assoc. 69, 383 (1974), doi:10.1080/01621459.1974.10482962).
MAD_TO_SD = 1.4826


def median(values):
    """``np.median`` of an array (flattened), the same number, NaN if any value is NaN.

    numpy's median loads ``numpy.ma`` on first use (10 ms of a measurement's
    ~100); this partitions exactly as it does and averages the middle pair with
    ``np.mean``, so the result (and its type) is identical.
    """
    a = np.asarray(values).ravel()
    n = a.size
    if n == 0:
        return np.float64("nan")
    k = n // 2
    kth = [k - 1, k] if n % 2 == 0 else [k]
    nan_aware = np.issubdtype(a.dtype, np.inexact)
    part = np.partition(a, kth + [n - 1] if nan_aware else kth)
    if nan_aware and np.isnan(part[-1]):
        return a.dtype.type("nan")
    return np.mean(part[k - 1 if n % 2 == 0 else k:k + 1])


def t_quantile(confidence, dof):
    """Two-sided Student-t quantile for `confidence` with `dof` (at least 1) degrees of freedom."""
    return t_ppf(0.5 + confidence / 2.0, max(dof, 1))


def cluster_var(infl):
    """Cluster-robust variance from per-tile influence values: G/(G-1) * sum(z^2)."""
    g = infl.size
    if g < 2:
        return float("inf")
    return float(g / (g - 1) * np.sum(infl**2))


#: Fewest blocks a coarser blocking level needs to count in :func:`blocked_var`.
MIN_BLOCKS = 10


class BlockIndex:
    """Block keys of tile centres at blocking levels 2, 4, 8 ... (computed once per region)."""

    def __init__(self, centers, tile):
        iy = np.floor(centers[:, 0] / tile).astype(np.int64)
        ix = np.floor(centers[:, 1] / tile).astype(np.int64)
        if iy.size:
            iy -= iy.min()
            ix -= ix.min()
        self.levels = []  # (key, occupied, number of blocks)
        b = 2
        while iy.size:
            ky, kx = iy // b, ix // b
            key = ky * (int(kx.max()) + 1) + kx
            occupied = np.bincount(key) > 0
            g = int(np.count_nonzero(occupied))
            if g < MIN_BLOCKS:
                break
            self.levels.append((key, occupied, g))
            b *= 2


def blocked_var(infl, centers, tile, index=None):
    """Cluster-robust variance that respects spatial correlation, by blocking.

    Tiles are merged into blocks of 1, 2, 4, 8 ... tiles a side and the
    cluster variance is computed at each level; correlated texture makes it
    grow until blocks are wider than the correlation length, so the largest
    value over the levels that still have ``MIN_BLOCKS`` blocks is used (the
    blocking method of Flyvbjerg and Petersen, J. Chem. Phys. 91, 461 (1989),
    doi:10.1063/1.457480, in two dimensions).

    Parameters
    ----------
    infl : (G,) ndarray
        Each tile's influence on the estimate.
    centers : (G, 2) ndarray
        Tile centres (y, x). [px]
    tile : float
        Tile pitch. [px]
    index : BlockIndex, optional
        Precomputed block keys for these centres (reused across calls).

    Returns
    -------
    (float, int)
        Variance, and the number of blocks at the level used (its units).
    """
    best, units = cluster_var(infl), infl.size
    index = index if index is not None else BlockIndex(centers, tile)
    for key, occupied, g in index.levels:
        v = cluster_var(np.bincount(key, weights=infl)[occupied])
        if v > best:
            best, units = v, g
    return best, units


def blocked_var_rows(infl_rows, index):
    """:func:`blocked_var` for several influence rows (C, G) over the same tiles at once.

    Returns
    -------
    (ndarray, ndarray)
        Variance and units of each row.
    """
    rows = np.atleast_2d(np.asarray(infl_rows, dtype=float))
    C, G = rows.shape
    g1 = G
    best = g1 / (g1 - 1) * np.sum(rows**2, axis=1) if g1 >= 2 else np.full(C, np.inf)
    units = np.full(C, G)
    for key, occupied, g in index.levels:
        K = occupied.size
        flat = (key[None, :] + K * np.arange(C)[:, None]).ravel()
        sums = np.bincount(flat, weights=rows.ravel(), minlength=C * K).reshape(C, K)[:, occupied]
        v = g / (g - 1) * np.sum(sums**2, axis=1)
        better = v > best
        best = np.where(better, v, best)
        units = np.where(better, g, units)
    return best, units
