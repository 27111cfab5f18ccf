"""Regions as windows of the data, and their statistics by tile.

Every estimator reads a region through :class:`TileStats`: per-channel sums
and counts of unclipped pixels in square tiles. Tiles are the clusters of
the cluster-robust interval (:mod:`estimator.stats.robust`), and merging them
(:func:`coarsen`) changes no sum, so one pass over the pixels serves every
method and check.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import RegionError
from ..stats.nearest import bounding_box
from ..stats.robust import MAD_TO_SD, median
from ._parallel import both

__all__ = ["WindowMask", "TileStats", "check_disjoint", "window_tile_sums", "region_tile_stats",
           "edge_strip", "edge_strip_stats", "fine_tile_box",
           "noise_sigma", "region_values", "merge_grid", "coarsen", "texture", "block_stats",
           "MAX_COARSE_TILES"]


@dataclass(frozen=True)
class WindowMask:
    """A region as a boolean mask inside a window of the *data* array.

    Attributes
    ----------
    y0, y1, x0, x1 : int
        Window in data pixels.
    mask : (y1 - y0, x1 - x0) bool ndarray
    solid : bool
        Every pixel of the window is in the region (a rectangle).
    """

    y0: int
    y1: int
    x0: int
    x1: int
    mask: np.ndarray = field(repr=False)
    solid: bool = False

    @classmethod
    def rectangle(cls, y0, y1, x0, x1):
        """A solid window: no mask is built or scanned (a read-only broadcast view)."""
        return cls(y0, y1, x0, x1, np.broadcast_to(np.True_, (y1 - y0, x1 - x0)), solid=True)

    @property
    def is_solid(self):
        return self.solid or bool(self.mask.all())

    @property
    def count(self):
        if self.solid:
            return (self.y1 - self.y0) * (self.x1 - self.x0)
        return int(np.count_nonzero(self.mask))

    def full(self, shape):
        out = np.zeros(shape, bool)
        out[self.y0:self.y1, self.x0:self.x1] = self.mask
        return out


def check_disjoint(a, b):
    """Raise RegionError when two WindowMasks share pixels."""
    y0, y1 = max(a.y0, b.y0), min(a.y1, b.y1)
    x0, x1 = max(a.x0, b.x0), min(a.x1, b.x1)
    if y0 >= y1 or x0 >= x1:
        return
    ma = a.mask[y0 - a.y0:y1 - a.y0, x0 - a.x0:x1 - a.x0]
    mb = b.mask[y0 - b.y0:y1 - b.y0, x0 - b.x0:x1 - b.x0]
    n = int(np.count_nonzero(ma & mb))
    if n:
        raise RegionError(f"the lit and shadow regions overlap in {n} pixels; a pixel "
                          "cannot be both: redraw them apart")


@dataclass(frozen=True)
class TileStats:
    """Per-channel sums and counts of a region's unclipped pixels, by tile.

    Attributes
    ----------
    sums, counts : (C, G) float64 ndarray
        Sum of values and number of pixels of channel c in tile g.
    centers : (G, 2) float64 ndarray
        Tile centres (y, x) in data pixels.
    n_saturated : int
        Clipped pixels left out.
    n_invalid : int
        Pixels left out because they hold no usable value (non-finite, impossibly negative).
    noise_sigma : float
        Per-pixel noise (from same-channel neighbour differences). [white = 1]
    channel_names : tuple of str
    """

    sums: np.ndarray = field(repr=False)
    counts: np.ndarray = field(repr=False)
    centers: np.ndarray = field(repr=False)
    n_saturated: int
    noise_sigma: float
    channel_names: tuple
    n_invalid: int = 0

    @property
    def n_pixels(self):
        return int(self.counts.sum())

    @property
    def n_tiles(self):
        return int(self.sums.shape[1])

    @property
    def level(self):
        """Mean value of the region's unclipped pixels. [white = 1]"""
        return float(self.sums.sum() / self.counts.sum())


def _tile_centers(y0, x0, nty, ntx, tile):
    ty, tx = np.mgrid[0:nty, 0:ntx]
    return np.stack([y0 + (ty.ravel() + 0.5) * tile, x0 + (tx.ravel() + 0.5) * tile], axis=1)


def window_tile_sums(image, wm, tile):
    """Per-channel sums and counts by tile of a region's window, and clipped pixels by tile.

    Solid windows of a Bayer mosaic are summed straight from the raw counts
    (:meth:`LinearImage.raw_tile_sums`). Other regions of a Bayer mosaic (polygons,
    several rectangles, masks) are too, when no pixel is invalid: see
    :func:`_mosaic_region_sums`. Everything else is summed from normalised values.

    Returns
    -------
    sums, counts : (C, G) float64 ndarrays
    centers : (G, 2) float64 ndarray
    n_clipped : (G,) int64 ndarray
    """
    if wm.is_solid and image.has_raw_tile_sums(tile):
        return image.raw_tile_sums(wm.y0, wm.y1, wm.x0, wm.x1, tile)
    if image.has_raw_tile_sums(tile) and image.window_invalid(wm.y0, wm.y1, wm.x0, wm.x1) is None:
        return _mosaic_region_sums(image, wm, tile)
    vals, sat, chans = image.window(wm.y0, wm.y1, wm.x0, wm.x1)
    bad = image.window_invalid(wm.y0, wm.y1, wm.x0, wm.x1)
    if wm.is_solid and chans is None and bad is None and not sat.any():
        return _solid_value_sums(vals, wm, tile)
    use = wm.mask & ~sat if bad is None else wm.mask & ~sat & ~bad
    h, w = vals.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    ys, xs = np.nonzero(use)
    tid = (ys // tile) * ntx + xs // tile
    v = vals[ys, xs].astype(np.float64)
    C = len(image.channel_names)
    ch = chans[ys, xs] if chans is not None else np.zeros(ys.size, np.uint8)
    G = nty * ntx
    idx = ch.astype(np.int64) * G + tid
    sums = np.bincount(idx, weights=v, minlength=C * G).reshape(C, G)
    cnt = np.bincount(idx, minlength=C * G).reshape(C, G).astype(np.float64)
    sy, sx = np.nonzero(wm.mask & sat)
    n_clipped = np.bincount((sy // tile) * ntx + sx // tile, minlength=G)
    return sums, cnt, _tile_centers(wm.y0, wm.x0, nty, ntx, tile), n_clipped


def _mosaic_region_sums(image, wm, tile):
    """:func:`window_tile_sums` of any region of a 2x2 Bayer mosaic, in raw counts.

    Tiles wholly inside the region come from :meth:`LinearImage.raw_tile_sums` (over
    the bounding box of those tiles only); tiles partly inside from
    :meth:`LinearImage.raw_pixel_sums` of their region pixels, so only the region's
    boundary is read pixel by pixel. The tile grid is the generic one (from the
    window's y0, x0; the last row and column may be partial).

    Both sum integer counts per CFA cell and normalise the sums, as rectangles do:
    a tile's sum differs from the generic path's sum of float32 pixel values by
    that path's float32 rounding of each value (up to ~1e-8 relative per tile,
    ~1e-15 when 1 / (white - black) is a power of two); counts and clipped counts
    are the same.
    """
    h, w = wm.mask.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    C, G = len(image.channel_names), nty * ntx
    area = (np.minimum(tile, h - np.arange(nty) * tile)[:, None]
            * np.minimum(tile, w - np.arange(ntx) * tile)[None, :])
    inside = _mask_tile_counts(wm.mask, tile)
    full = inside == area
    sums, cnt = np.zeros((C, nty, ntx)), np.zeros((C, nty, ntx))
    n_clipped = np.zeros((nty, ntx), np.int64)
    if full.any():
        rows, cols = np.flatnonzero(full.any(axis=1)), np.flatnonzero(full.any(axis=0))
        a, b, c, d = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        s, n, _, k = image.raw_tile_sums(wm.y0 + a * tile, min(wm.y1, wm.y0 + b * tile),
                                         wm.x0 + c * tile, min(wm.x1, wm.x0 + d * tile), tile)
        f = full[a:b, c:d]
        sums[:, a:b, c:d] = np.where(f, s.reshape(C, b - a, d - c), 0.0)
        cnt[:, a:b, c:d] = np.where(f, n.reshape(C, b - a, d - c), 0.0)
        n_clipped[a:b, c:d] = np.where(f, k.reshape(b - a, d - c), 0)
    pty, ptx = np.nonzero((inside > 0) & ~full)
    if pty.size:
        off = np.arange(tile)
        ys = np.broadcast_to((pty * tile)[:, None, None] + off[None, :, None], (pty.size, tile, tile))
        xs = np.broadcast_to((ptx * tile)[:, None, None] + off[None, None, :], (pty.size, tile, tile))
        keep = (ys < h) & (xs < w)
        ys, xs = ys[keep], xs[keep]
        keep = wm.mask[ys, xs]
        ys, xs = ys[keep], xs[keep]
        s, n, k = image.raw_pixel_sums(wm.y0 + ys, wm.x0 + xs, (ys // tile) * ntx + xs // tile, G)
        sums += s.reshape(C, nty, ntx)  # zero wherever the other part wrote, so exact
        cnt += n.reshape(C, nty, ntx)
        n_clipped += k.reshape(nty, ntx)
    return (sums.reshape(C, G), cnt.reshape(C, G), _tile_centers(wm.y0, wm.x0, nty, ntx, tile),
            n_clipped.ravel())


def _mask_tile_counts(mask, tile):
    """(nty, ntx) pixels of a boolean mask in each tile (row adds: ~5 ms for 9 MP)."""
    h, w = mask.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    u = mask.view(np.uint8)
    rows = np.zeros((nty, ntx * tile), np.int32 if tile > 255 else np.uint16)
    hc = (h // tile) * tile
    acc = rows[: hc // tile, :w]
    for i in range(tile):  # contiguous adds; sum(axis=1) and reduceat are 20x slower here
        acc += u[i:hc:tile]
    if h > hc:
        rows[-1, :w] = u[hc:].sum(axis=0)
    return rows.reshape(nty, ntx, tile).sum(axis=2, dtype=np.int64)


def _solid_value_sums(vals, wm, tile):
    """:func:`window_tile_sums` of a solid, unclipped single-channel window, by reshaping."""
    h, w = vals.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    pad = np.zeros((nty * tile, ntx * tile), np.float64)
    pad[:h, :w] = vals
    sums = pad.reshape(nty, tile, ntx, tile).sum(axis=(1, 3)).reshape(1, -1)
    ry = np.minimum(tile, h - np.arange(nty) * tile)
    rx = np.minimum(tile, w - np.arange(ntx) * tile)
    cnt = (ry[:, None] * rx[None, :]).reshape(1, -1).astype(np.float64)
    return sums, cnt, _tile_centers(wm.y0, wm.x0, nty, ntx, tile), np.zeros(nty * ntx, np.int64)


def region_tile_stats(image, wm, tile=16, *, with_noise=True):
    """Tile statistics of one region of a LinearImage (see :class:`TileStats`).

    `with_noise=False` leaves the noise estimate out (NaN), for callers that only
    need the sums.
    """
    sums, cnt, centers, n_clipped = window_tile_sums(image, wm, tile)
    keep = cnt.sum(axis=0) > 0
    bad = image.window_invalid(wm.y0, wm.y1, wm.x0, wm.x1)
    noise = noise_sigma(image, wm) if with_noise else float("nan")
    # (the kept copies even when every tile is kept: their layout fixes the order of the
    # sums, so the numbers stay those of earlier versions to the last digit)
    return TileStats(sums=sums[:, keep], counts=cnt[:, keep], centers=centers[keep],
                     n_saturated=int(n_clipped.sum()), noise_sigma=noise,
                     channel_names=tuple(image.channel_names),
                     n_invalid=0 if bad is None else int(np.count_nonzero(wm.mask & bad)))


def edge_strip(wm, other, tile, reach):
    """The whole tiles of region `wm` within `reach` px of region `other`'s tiles.

    A WindowMask on `wm`'s own tile grid (whole tiles from its y0, x0; its last
    partial tiles stay as they are), so each tile's sums are those of the whole
    region's tiling; None when it would be all of `wm`. The strip holds every tile
    whose centre is within `reach` of a tile centre of `other`.
    """
    def span(a0, a1, o0, o1):
        n = -(-(a1 - a0) // tile)
        o1 = o0 + -(-(o1 - o0) // tile) * tile  # the other's tile grid holds its centres
        k0 = max(0, math.floor((o0 - reach - a0) / tile))
        k1 = min(n, math.ceil((o1 + reach - a0) / tile))
        return min(a1, a0 + k0 * tile), min(a1, a0 + max(k1, k0) * tile)

    y0, y1 = span(wm.y0, wm.y1, other.y0, other.y1)
    x0, x1 = span(wm.x0, wm.x1, other.x0, other.x1)
    if (y0, y1, x0, x1) == (wm.y0, wm.y1, wm.x0, wm.x1):
        return None
    if y1 <= y0 or x1 <= x0:  # nothing within reach: an empty strip
        y1, x1 = y0, x0
    if wm.solid:
        return WindowMask.rectangle(y0, y1, x0, x1)
    return WindowMask(y0, y1, x0, x1, wm.mask[y0 - wm.y0:y1 - wm.y0, x0 - wm.x0:x1 - wm.x0])


def fine_tile_box(image, wm, coarse, tile):
    """(lo, hi) corners of the centres of region `wm`'s tiles at `tile` px that hold pixels,
    from its TileStats `coarse` at 2 * `tile` px (the same origin) and four thin bands.

    The extreme fine rows and columns lie in the extreme coarse ones, as the first or
    the second half of them: a band of `tile` px at each of the four edges tells which.
    """
    lo, hi = bounding_box(coarse.centers)
    ends = (wm.y1, wm.x1)
    for axis in (0, 1):
        first = int(lo[axis] - tile)  # the first pixel of the first coarse line
        has = _band_counts(image, wm, axis, first, min(first + tile, ends[axis]))
        lo[axis] += -tile / 2 if has else tile / 2
        second = int(hi[axis])  # the second half of the last coarse line
        end = min(second + tile, ends[axis])
        has = second < end and _band_counts(image, wm, axis, second, end)
        hi[axis] += tile / 2 if has else -tile / 2
    return lo, hi


def _band_counts(image, wm, axis, b0, b1):
    """Whether region `wm` has a counted (unclipped, valid) pixel in rows (axis 0) or
    columns (axis 1) b0 .. b1 of the data."""
    if axis == 0:
        sub = WindowMask(b0, b1, wm.x0, wm.x1, wm.mask[b0 - wm.y0:b1 - wm.y0], wm.solid)
    else:
        sub = WindowMask(wm.y0, wm.y1, b0, b1, wm.mask[:, b0 - wm.x0:b1 - wm.x0], wm.solid)
    return bool(window_tile_sums(image, sub, 2)[1].sum() > 0)


def edge_strip_stats(image, lit, shadow, tile, reach):
    """(lit, shadow) TileStats of each region's :func:`edge_strip` facing the other.

    Sums and counts only (no noise estimate): what the edge method pairs.
    """
    out = []
    for wm, other in ((lit, shadow), (shadow, lit)):
        strip = edge_strip(wm, other, tile, reach)
        if strip is not None and strip.y1 == strip.y0:
            C = len(image.channel_names)
            out.append(TileStats(np.zeros((C, 0)), np.zeros((C, 0)), np.zeros((0, 2)), 0,
                                 float("nan"), tuple(image.channel_names)))
            continue
        out.append(region_tile_stats(image, strip or wm, tile, with_noise=False))
    return tuple(out)


def noise_sigma(image, wm, size=192):
    """Per-pixel noise from same-channel horizontal neighbour differences (robust MAD).

    Reads a central sub-window of at most size x size pixels. [white = 1]
    """
    if wm.is_solid:
        cy, cx = wm.mask.shape[0] // 2, wm.mask.shape[1] // 2
    else:  # the median row and column of the region (cheap on large masks)
        rows, cols = np.flatnonzero(wm.mask.any(axis=1)), np.flatnonzero(wm.mask.any(axis=0))
        cy, cx = int(median(rows)), int(median(cols))
    y0, x0 = max(0, cy - size // 2), max(0, cx - size // 2)
    y1, x1 = min(wm.mask.shape[0], y0 + size), min(wm.mask.shape[1], x0 + size)
    vals, sat, _ = image.window(wm.y0 + y0, wm.y0 + y1, wm.x0 + x0, wm.x0 + x1)
    m = wm.mask[y0:y1, x0:x1] & ~sat
    bad = image.window_invalid(wm.y0 + y0, wm.y0 + y1, wm.x0 + x0, wm.x0 + x1)
    if bad is not None:
        m &= ~bad
    lag = image.cfa_pattern.shape[1] if image.is_mosaic else 1
    both = m[:, lag:] & m[:, :-lag]
    d = (vals[:, lag:] - vals[:, :-lag])[both]
    if d.size < 16:
        return float("nan")
    mad = median(np.abs(d - median(d)))
    return float(MAD_TO_SD * mad / math.sqrt(2.0))  # a difference has twice the variance


def region_values(image, wm, tile):
    """Unclipped values of a region with their channels and tile ids (for the median).

    Returns
    -------
    values : (n,) float32, channels : (n,) uint8, tile_ids : (n,) int64,
    n_tiles : int, centers : (n_tiles, 2) float64
    """
    vals, sat, chans = image.window(wm.y0, wm.y1, wm.x0, wm.x1)
    bad = image.window_invalid(wm.y0, wm.y1, wm.x0, wm.x1)
    ys, xs = np.nonzero(wm.mask & ~sat if bad is None else wm.mask & ~sat & ~bad)
    ch = chans[ys, xs] if chans is not None else np.zeros(ys.size, np.uint8)
    ntx, nty = -(-(wm.x1 - wm.x0) // tile), -(-(wm.y1 - wm.y0) // tile)
    centers = _tile_centers(wm.y0, wm.x0, nty, ntx, tile)
    return vals[ys, xs], ch, (ys // tile) * ntx + xs // tile, nty * ntx, centers


def merge_grid(sums, counts, iy, ix, pitch):
    """Sum items that share a grid cell (iy, ix); cells of `pitch` px, centres on the grid.

    Parameters
    ----------
    sums, counts : (C, n) ndarrays
    iy, ix : (n,) int ndarrays
        Grid cell of each item.
    pitch : float
        Cell size. [px]

    Returns
    -------
    sums, counts : (C, K) ndarrays, centers : (K, 2) ndarray of the occupied cells (row-major).
    """
    iy0, ix0 = int(iy.min()), int(ix.min())
    width = int(ix.max()) - ix0 + 1
    cell = (iy - iy0) * width + (ix - ix0)
    # dense bincounts over the bounding grid, then its occupied cells: the same sums (items
    # added in the same order) as np.unique's inverse, without its sort
    size = int(cell.max()) + 1
    uniq = np.flatnonzero(np.bincount(cell, minlength=size))
    C = sums.shape[0]
    s = np.stack([np.bincount(cell, weights=sums[c], minlength=size)[uniq] for c in range(C)])
    n = np.stack([np.bincount(cell, weights=counts[c], minlength=size)[uniq] for c in range(C)])
    cy = (uniq // width + iy0 + 0.5) * pitch
    cx = (uniq % width + ix0 + 0.5) * pitch
    return s, n, np.stack([cy, cx], axis=1)


#: Above this many tiles per region, :func:`coarsen` merges tiles 2x2: the illumination
#: surface is smooth and the texture spread is told as well by 1500 tiles as by 40,000.
MAX_COARSE_TILES = 1500


#: The last few coarsenings, (weak reference to the TileStats, tile, result): the region
#: finder's same-surface check and the measurement coarsen the same sums (8 ms at 24 MP).
_COARSE_MEMO = []


def coarsen(stats, tile):
    """Merge tiles 2x2 until a region has at most MAX_COARSE_TILES; returns (stats, tile).

    The same `stats` object at the same `tile` gives the same result object (memoised)."""
    for ref, t, out in _COARSE_MEMO:
        if ref() is stats and t == tile:
            return out
    out = _coarsen(stats, tile)
    live = [m for m in _COARSE_MEMO if m[0]() is not None]
    _COARSE_MEMO[:] = [(weakref.ref(stats), tile, out)] + live[:3]
    return out


def _coarsen(stats, tile):
    while stats.sums.shape[1] > MAX_COARSE_TILES:
        iy = np.floor(stats.centers[:, 0] / (2 * tile)).astype(np.int64)
        ix = np.floor(stats.centers[:, 1] / (2 * tile)).astype(np.int64)
        sums, counts, centers = merge_grid(stats.sums, stats.counts, iy, ix, 2 * tile)
        stats = replace(stats, sums=sums, counts=counts, centers=centers)
        tile *= 2
    return stats, tile


def texture(stats):
    """Albedo spread between tiles: robust sd of log tile means less the noise share. [unitless]"""
    n = stats.counts.sum(axis=0)
    full = n >= 0.5 * n.max()
    if full.sum() < 4:
        return 0.0
    # channel-normalised tile means: divide each channel by its region mean
    chan_mean = stats.sums.sum(axis=1) / np.maximum(stats.counts.sum(axis=1), 1)
    ok = chan_mean > 0
    rel = ((stats.sums[ok] / chan_mean[ok, None]).sum(axis=0)
           / np.maximum(stats.counts[ok].sum(axis=0), 1))
    rel = rel[full]
    rel = rel[rel > 0]
    if rel.size < 4:
        return 0.0
    lr = np.log(rel)
    s = MAD_TO_SD * float(median(np.abs(lr - median(lr))))
    level = stats.level
    noise = (stats.noise_sigma / level) ** 2 / float(median(n[full])) if level > 0 else 0.0
    return math.sqrt(max(s * s - noise, 0.0))


def block_stats(image, block):
    """Per-channel sums and counts of unclipped pixels in each block, and clipped counts.

    On a Bayer mosaic this reads the raw counts once, so finding regions never
    builds a float copy of the frame.

    Returns
    -------
    sums, counts : (C, nby, nbx) float64 ndarrays
    n_clipped : (nby, nbx) int ndarray
    """
    nby, nbx = image.shape[0] // block, image.shape[1] // block
    if nby >= 2 and image.has_raw_tile_sums(block):
        # the top and bottom halves in two threads: each block's sums are the same, and
        # the halves' row-major blocks follow each other
        mid = (nby // 2) * block
        halves = both(lambda rows: window_tile_sums(
            image, WindowMask.rectangle(rows[0], rows[1], 0, nbx * block), block),
            (0, mid), (mid, nby * block))
        sums, counts, _, n_clipped = (np.concatenate(parts, axis=-1 if k < 2 else 0)
                                      for k, parts in enumerate(zip(*halves)))
    else:
        whole = WindowMask.rectangle(0, nby * block, 0, nbx * block)
        sums, counts, _, n_clipped = window_tile_sums(image, whole, block)
    C = sums.shape[0]
    return sums.reshape(C, nby, nbx), counts.reshape(C, nby, nbx), n_clipped.reshape(nby, nbx)
