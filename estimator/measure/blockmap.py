"""Image operations on the region finder's block map, in numpy.

The automatic region finder works on a map of a few hundred thousand blocks.
It needs a Gaussian smoothing, Otsu's threshold, a binary opening, the
largest connected component and distances to a class. scipy.ndimage and
scikit-image have them, but importing them costs about 0.3 s, more than the
whole measurement of a 24 MP photo; these are the same operations (the same
numbers: tests compare them with scipy and scikit-image) for the one case
the finder uses.
"""

import math

import numpy as np


def gaussian_nearest(a, sigma=1.0, truncate=4.0):
    """Gaussian smoothing of a 2-D float array, edges extended with the nearest value.

    The same as ``scipy.ndimage.gaussian_filter(a, sigma, mode="nearest", truncate=truncate)``
    (and scikit-image's ``filters.gaussian``), to the last bit: the same weights,
    summed in the same order, rows first.
    """
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    w = np.exp(-0.5 / (float(sigma) * float(sigma)) * x**2)
    w = w / w.sum()
    out = np.asarray(a, dtype=np.float64)
    for axis in (0, 1):
        out = _correlate_symmetric(out, w[radius:], radius, axis)
    return out


def _correlate_symmetric(a, half, radius, axis):
    """Correlate along `axis` with a symmetric kernel ``half`` = weights 0..radius."""
    p = np.pad(a if axis == 1 else a.T, [(0, 0), (radius, radius)], mode="edge")
    n = p.shape[1] - 2 * radius
    out = p[:, radius:radius + n] * half[0]
    for j in range(radius, 0, -1):  # outermost first, as scipy's correlate1d sums
        out += (p[:, radius - j:radius - j + n] + p[:, radius + j:radius + j + n]) * half[j]
    return out if axis == 1 else np.ascontiguousarray(out.T)


def otsu_threshold(values, nbins=256):
    """Otsu's threshold of a set of values (scikit-image's ``threshold_otsu``, same result).

    A 256-bin histogram over the values' range; the threshold is the bin centre
    that maximises the between-class variance.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    if np.all(v == v[0]):
        return float(v[0])
    counts, edges = np.histogram(v, bins=nbins)
    centers = (edges[:-1] + edges[1:]) / 2.0
    counts = counts.astype(np.float32)  # scikit-image's precision, for the same argmax
    weight1 = np.cumsum(counts)
    weight2 = np.cumsum(counts[::-1])[::-1]
    mean1 = np.cumsum(counts * centers) / weight1
    mean2 = (np.cumsum((counts * centers)[::-1]) / weight2[::-1])[::-1]
    variance12 = weight1[:-1] * weight2[1:] * (mean1[:-1] - mean2[1:]) ** 2
    return float(centers[int(np.argmax(variance12))])


def _cross_neighbours(m, combine, outside):
    """`combine` of a boolean map with its four neighbours (outside the map: `outside`)."""
    p = np.pad(m, 1, constant_values=outside)
    return combine.reduce([p[1:-1, 1:-1], p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])


def binary_opening_cross(mask):
    """Binary opening with the 3x3 cross (``ndimage.binary_opening(mask, disk(1))``).

    Outside the map counts as background, as in scipy.
    """
    m = np.asarray(mask, dtype=bool)
    eroded = _cross_neighbours(m, np.logical_and, False)
    return _cross_neighbours(eroded, np.logical_or, False)


def _row_runs(mask):
    """Runs of True along each row: (row, start, end) arrays in raster order."""
    h, w = mask.shape
    p = np.zeros((h, w + 2), np.int8)
    p[:, 1:-1] = mask
    d = np.diff(p, axis=1)
    rs, starts = np.nonzero(d == 1)
    _, ends = np.nonzero(d == -1)
    return rs, starts, ends


def _touching_runs(rs, starts, ends, width):
    """Pairs (a, b) of runs in consecutive rows that share a column (4-connectivity)."""
    key = (rs.astype(np.int64) * (width + 1))
    nxt = key + (width + 1)
    lo = np.searchsorted(key + ends, nxt + starts, side="right")
    hi = np.searchsorted(key + starts, nxt + ends, side="left")
    n = np.maximum(hi - lo, 0)
    a = np.repeat(np.arange(rs.size), n)
    offset = np.arange(a.size) - np.repeat(np.cumsum(n) - n, n)
    return a, np.repeat(lo, n) + offset


def _roots(n, a, b):
    """Union-find over n nodes joined by edges (a, b): each node's smallest member."""
    parent = np.arange(n)
    while True:
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            return parent
        np.minimum.at(parent, np.maximum(pa, pb)[differ], np.minimum(pa, pb)[differ])
        while True:  # every node points at its root again
            up = parent[parent]
            if np.array_equal(up, parent):
                break
            parent = up


def largest_component(mask):
    """The largest 4-connected component of a boolean map (ties: the first in raster order).

    The same choice as labelling with ``skimage.measure.label(mask, connectivity=1)``
    and taking the label with most pixels; an empty map is returned as it is.
    """
    m = np.asarray(mask, dtype=bool)
    rs, starts, ends = _row_runs(m)
    if rs.size == 0:
        return m
    a, b = _touching_runs(rs, starts, ends, m.shape[1])
    root = _roots(rs.size, a, b)  # the smallest run index = the first pixel in raster order
    sizes = np.bincount(root, weights=ends - starts, minlength=rs.size)
    keep = root == int(np.argmax(sizes))
    edges = np.zeros((m.shape[0], m.shape[1] + 1), np.int32)
    np.add.at(edges, (rs[keep], starts[keep]), 1)
    np.add.at(edges, (rs[keep], ends[keep]), -1)
    return np.cumsum(edges[:, :-1], axis=1) > 0


def distance_to(mask, limit):
    """Euclidean distance from every cell to the nearest True cell, exact up to `limit`.

    Equals ``ndimage.distance_transform_edt(~mask)`` wherever that is <= `limit`;
    farther cells get a value above `limit` (how far above is not computed). [cells]
    """
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        raise ValueError("distance_to needs at least one True cell")
    cap = int(math.ceil(limit)) + 1
    h, w = m.shape
    x = np.arange(w)
    last = np.maximum.accumulate(np.where(m, x, -(2 * cap + w)), axis=1)
    first = np.minimum.accumulate(np.where(m, x, 2 * cap + 2 * w)[:, ::-1], axis=1)[:, ::-1]
    along = np.minimum(np.minimum(x - last, first - x), cap)
    # int16 holds cap**2 + dy**2 for caps up to 127: half the memory traffic of int32
    g2 = (along * along).astype(np.int16 if 2 * cap * cap <= np.iinfo(np.int16).max else np.int32)
    best = g2.copy()
    tmp = np.empty_like(g2)
    for dy in range(1, min(cap, h - 1) + 1):  # only rows within the cap can be nearer
        np.add(g2[:-dy], dy * dy, out=tmp[:-dy])
        np.minimum(best[dy:], tmp[:-dy], out=best[dy:])
        np.add(g2[dy:], dy * dy, out=tmp[dy:])
        np.minimum(best[:-dy], tmp[dy:], out=best[:-dy])
    return np.sqrt(best, dtype=np.float64)
