"""Nearest points between two sets of tile centres on a grid: exact, without a KD-tree import."""

from __future__ import annotations

import numpy as np

__all__ = ["nearest_distance", "nearest_within", "grid_distance", "bounding_box"]


def nearest_distance(points, others, chunk=2048, brute_force_limit=4_000_000):
    """Distance from each of `points` (n, 2) to the nearest of `others` (m, 2), and its index.

    Brute force in chunks while n*m is small (the few thousand tile centres of a
    coarse fit): faster than importing a KD-tree. Larger sets use scipy's KD-tree.

    Returns
    -------
    (ndarray, ndarray)
        Distances [px] and indices into `others`.
    """
    points, others = np.asarray(points, float), np.asarray(others, float)
    if points.shape[0] * others.shape[0] > brute_force_limit:
        from scipy.spatial import cKDTree  # lazy: 0.2 s to import, only for large sets
        return cKDTree(others).query(points)
    dist = np.empty(points.shape[0])
    index = np.empty(points.shape[0], np.int64)
    chunk = max(1, min(chunk, 4_000_000 // max(others.shape[0], 1)))  # <= 32 MB of pairs
    for i in range(0, points.shape[0], chunk):
        p = points[i:i + chunk]
        d2 = ((p[:, None, 0] - others[None, :, 0]) ** 2 + (p[:, None, 1] - others[None, :, 1]) ** 2)
        index[i:i + chunk] = np.argmin(d2, axis=1)
        dist[i:i + chunk] = np.sqrt(d2[np.arange(p.shape[0]), index[i:i + chunk]])
    return dist, index


def _interior_cells(points, others, pitch):
    """(interior, inside): which of the grid set `others` have all four neighbours, and
    which `points` lie in (or on the edge of) the cell of such an interior point.

    From a point outside those cells, a step from an interior point towards it is
    strictly closer, so an interior point is never its nearest (not even tied); a point
    inside one must be compared with every point of the set.
    """
    lo = bounding_box(others)[0]
    idx = np.rint((others - lo) / pitch).astype(np.int64) + 1  # exact: grid points
    occ = np.zeros((int(idx[:, 0].max()) + 2, int(idx[:, 1].max()) + 2), bool)
    iy, ix = idx[:, 0], idx[:, 1]
    occ[iy, ix] = True
    inner = occ[iy - 1, ix] & occ[iy + 1, ix] & occ[iy, ix - 1] & occ[iy, ix + 1]
    interior = np.zeros_like(occ)
    interior[iy[inner], ix[inner]] = True
    # the cells each point lies in, two along an axis where it is on (or, within rounding,
    # near) a cell's edge: cell i holds t in [i, i + 1]
    t = (points - lo) / pitch + 0.5
    tol = 1e-9  # [cells] far above float rounding, far below any real offset
    inside = np.zeros(points.shape[0], bool)
    for cy in (np.floor(t[:, 0] + tol), np.ceil(t[:, 0] - tol) - 1):
        for cx in (np.floor(t[:, 1] + tol), np.ceil(t[:, 1] - tol) - 1):
            ok = (cy >= 0) & (cy < occ.shape[0] - 1) & (cx >= 0) & (cx < occ.shape[1] - 1)
            hit = np.zeros_like(ok)
            hit[ok] = interior[cy[ok].astype(np.int64) + 1, cx[ok].astype(np.int64) + 1]
            inside |= hit
    return inner, inside


def _nearest_in_neighbourhood(points, others, pitch):
    """``nearest_distance(points, others)`` for points inside an interior cell of the grid
    set `others` (:func:`_interior_cells`), from the 4 x 4 cells around each.

    Such a point is within pitch/sqrt(2) of its cell's grid point, so its nearest (and
    every point tied with it) lies in those cells; ties go to the lowest index, as
    np.argmin's, and the distances are computed as nearest_distance computes them.
    """
    lo = bounding_box(others)[0]
    idx = np.rint((others - lo) / pitch).astype(np.int64) + 2  # margin of 2 cells
    top = np.iinfo(np.int64).max
    owner = np.full((int(idx[:, 0].max()) + 4, int(idx[:, 1].max()) + 4), top, np.int64)
    np.minimum.at(owner, (idx[:, 0], idx[:, 1]), np.arange(others.shape[0]))  # repeats: lowest
    owner[owner == top] = -1
    base = np.floor((points - lo) / pitch).astype(np.int64) + 1  # 2 cells: -1 .. +2
    off = np.arange(4)
    cy = np.clip(base[:, 0, None] + off, 0, owner.shape[0] - 1)
    cx = np.clip(base[:, 1, None] + off, 0, owner.shape[1] - 1)
    cand = owner[cy[:, :, None], cx[:, None, :]].reshape(points.shape[0], -1)
    o = others[np.maximum(cand, 0)]
    d2 = (points[:, None, 0] - o[:, :, 0]) ** 2 + (points[:, None, 1] - o[:, :, 1]) ** 2
    d2[cand < 0] = np.inf
    best = d2.min(axis=1)
    near = np.where(d2 == best[:, None], cand, np.iinfo(np.int64).max).min(axis=1)
    return np.sqrt(best), near


def grid_distance(points, others, pitch):
    """``nearest_distance(points, others)[0]`` for `others` on a grid of pitch `pitch`.

    Only the set's boundary points can be the nearest of a point outside the cells of
    its interior points (:func:`_interior_cells`); the few points inside such a cell are
    compared with every point. The same numbers, from a tenth of the pairs for the
    compact tile sets of a region.
    """
    points, others = np.asarray(points, float), np.asarray(others, float)
    if others.shape[0] < 5 or points.shape[0] == 0:
        return nearest_distance(points, others)[0]
    inner, inside = _interior_cells(points, others, pitch)
    dist = nearest_distance(points, others[~inner], brute_force_limit=np.inf)[0]
    if inside.any():
        dist[inside] = _nearest_in_neighbourhood(points[inside], others, pitch)[0]
    return dist


def bounding_box(points):
    """(lo, hi) corners of (n, 2) points: min and max of each column.

    Column by column: a reduction along axis 0 of an (n, 2) array is 12x slower.
    """
    p = np.asarray(points)
    return (np.array([p[:, 0].min(), p[:, 1].min()]),
            np.array([p[:, 0].max(), p[:, 1].max()]))


def _within_box(others, idx, points, margin):
    """The indices `idx` of `others` inside the bounding box of `points` grown by `margin`."""
    lo, hi = bounding_box(points)
    lo, hi = lo - margin, hi + margin
    o = others[idx]
    return idx[np.all((o >= lo) & (o <= hi), axis=1)]


def nearest_within(points, others, pitch, reach_of):
    """Points within reach of a grid set: the smallest distance and who is near whom.

    Parameters
    ----------
    points : (n, 2) ndarray
    others : (m, 2) ndarray
        Centres on a regular grid of pitch `pitch`. [px]
    reach_of : callable
        ``reach_of(dmin)``: how far beyond the smallest distance a point still counts.

    Returns
    -------
    dmin : float
        Smallest distance from a point to `others`. [px]
    picked : (k,) int ndarray
        Points with distance <= ``reach_of(dmin)``.
    near : (k,) int ndarray
        The nearest of `others` for each picked point.
    """
    points, others = np.asarray(points, float), np.asarray(others, float)
    if points.shape[0] * others.shape[0] <= 4_000_000:
        dist, near = nearest_distance(points, others)
        pick = np.flatnonzero(dist <= reach_of(dist.min()))
        return float(dist.min()), pick, near[pick]
    inner, inside = _interior_cells(points, others, pitch)
    edge = np.flatnonzero(~inner)
    lo, hi = bounding_box(others)
    # distance to the set's bounding box: a lower bound of the distance to the set
    gap = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    bound = np.hypot(gap[:, 0], gap[:, 1])
    # points inside an interior point's cell: their nearest may be any point of the set
    d_in, near_in = (_nearest_in_neighbourhood(points[inside], others, pitch)
                     if inside.any() else (np.empty(0), np.empty(0, np.int64)))
    # the exact minimum: the point of smallest bound gives an upper bound u of it; a point
    # nearer than u has bound <= u, and its nearest boundary point lies within u of it
    u = float(nearest_distance(points[[int(np.argmin(bound))]], others[edge])[0][0])
    sel = (bound <= u) & ~inside
    dmin = float(d_in.min(initial=np.inf))
    if sel.any():
        edge_u = _within_box(others, edge, points[sel], u)
        dmin = min(dmin, float(nearest_distance(points[sel], others[edge_u],
                                                brute_force_limit=np.inf)[0].min()))
    reach = reach_of(dmin)
    cand = np.flatnonzero((bound <= reach) & ~inside)
    # only boundary points within reach of the candidates can be the nearest of one that
    # counts (their order, hence ties, unchanged)
    edge = _within_box(others, edge, points[cand], reach) if cand.size else edge[:0]
    if cand.size == 0:
        dist, near = np.empty(0), np.empty(0, np.int64)
    else:  # brute force, however many pairs: a KD-tree breaks ties its own way
        dist, near_edge = nearest_distance(points[cand], others[edge], brute_force_limit=np.inf)
        near = edge[near_edge]
    # with the points inside interior cells, in the order of `points`
    cand = np.concatenate([cand, np.flatnonzero(inside)])
    dist, near = np.concatenate([dist, d_in]), np.concatenate([near, near_in])
    order = np.argsort(cand, kind="stable")
    cand, dist, near = cand[order], dist[order], near[order]
    keep = dist <= reach_of(dmin)
    return dmin, cand[keep], near[keep]
