"""The linear image every measurement reads: values or raw counts, saturation, CFA, metadata.

Coordinates
-----------
One frame for every mode: the sensor's *visible* frame as LibRaw reports it
(``raw_image_visible``), before any orientation flip; ``x`` is the column and
``y`` the row, both from the top-left corner. ``half`` mode data have one
pixel per 2x2 cell of that frame (``LinearImage.scale == 2``), so a region
drawn once selects the same scene patch in every mode.

Values
------
``(raw - black) / (white - black)`` per CFA cell, float32, so 1.0 is the
white level. A mosaic keeps its raw counts and normalises lazily:
:meth:`LinearImage.window` normalises only the pixels a measurement reads,
:attr:`LinearImage.data` the whole frame on first use, and
:meth:`LinearImage.raw_tile_sums` sums whole tiles of raw counts without any
float copy (the fast path of rectangle measurements).
"""

from __future__ import annotations

import dataclasses
import enum
import os
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from ..errors import DecodeError
from .corrections import Corrections

__all__ = ["Linearity", "Metadata", "LinearImage", "tile_pattern"]


class Linearity(str, enum.Enum):
    """How far the values are known to be proportional to irradiance."""

    LINEAR = "linear"            # camera RAW, DNG, float EXR/TIFF
    ASSUMED = "assumed"          # integer TIFF/PNG the user declared linear
    APPROXIMATE = "approximate"  # a display file decoded with the inverse sRGB curve


@dataclass(frozen=True)
class Metadata:
    """What the file says about the exposure; None where it says nothing.

    Attributes
    ----------
    exposure_time_s : float or None
        Shutter time. [s]
    f_number : float or None
    iso : float or None
    capture_time : str or None
        Capture time as written by the camera (ISO 8601, no time zone: EXIF
        times are local camera time unless an offset tag says otherwise).
    gps_latitude_deg, gps_longitude_deg, gps_altitude_m : float or None
        Position, north and east positive. [deg], [m]
    make, model : str or None
    flip : int
        LibRaw orientation code (0 none, 3 180 deg, 5 90 CCW, 6 90 CW); the
        data are *not* flipped.
    utc_offset : str or None
        The capture time's offset from UTC (EXIF OffsetTimeOriginal), when recorded.
    xyz_to_camera : tuple of 3 tuples of 3 floats, or None
        The photo's XYZ -> camera colour matrix (rows camera R, G, B), when known.
    color_matrix_source : str or None
        Where the matrix came from (DNG ColorMatrix, LibRaw's table, ...).
    """

    exposure_time_s: float | None = None
    f_number: float | None = None
    iso: float | None = None
    capture_time: str | None = None
    gps_latitude_deg: float | None = None
    gps_longitude_deg: float | None = None
    gps_altitude_m: float | None = None
    make: str | None = None
    model: str | None = None
    flip: int = 0
    utc_offset: str | None = None
    xyz_to_camera: tuple | None = None
    color_matrix_source: str | None = None
    lens_make: str | None = None
    lens_model: str | None = None
    focal_length_mm: float | None = None
    focal_length_35mm_mm: float | None = None
    focus_distance_m: float | None = None

    def to_dict(self):
        d = asdict(self)
        if self.xyz_to_camera is not None:
            d["xyz_to_camera"] = [list(row) for row in self.xyz_to_camera]
        return d


def tile_pattern(pattern, shape, y0=0, x0=0):
    """Broadcast a repeating (n, m) pattern over `shape`, its cell (0, 0) at (y0, x0)."""
    n, m = pattern.shape
    if n == 1 and m == 1:
        return pattern[0, 0]
    pattern = np.roll(pattern, (-(y0 % n), -(x0 % m)), axis=(0, 1))
    reps = (-(-shape[0] // n), -(-shape[1] // m))
    return np.tile(pattern, reps)[: shape[0], : shape[1]]


@dataclass(frozen=True, eq=False)
class LinearImage:
    """Linear image data with the facts needed to trust a ratio measured on it.

    Build one with :meth:`from_mosaic` or :meth:`from_values` (or
    :func:`estimator.io.decode.load_linear` from a file).

    Attributes
    ----------
    path : str or None
        Source file.
    source_format : str
        ``raw`` (camera RAW), ``dng``, ``exr``, ``tiff``, ``hdr``, ``png``,
        ``jpeg`` or ``array``.
    mode : str
        ``mosaic``, ``rgb``, ``half`` (RAW/DNG) or ``linear`` (other formats).
    frame_shape : (int, int)
        Rows and columns of the sensor's visible frame.
    scale : int
        Frame pixels per data pixel along each axis (2 in ``half`` mode).
    cfa_pattern : (n, n) ndarray of uint8 or None
        Channel index of each cell of the repeating CFA tile (mosaic mode).
    channel_names : tuple of str
        Names of the channel indices (``('R', 'G', 'B', 'G2')`` for Bayer).
    linearity : Linearity
    metadata : Metadata
    """

    path: str | None
    source_format: str
    mode: str
    frame_shape: tuple
    scale: int
    cfa_pattern: np.ndarray | None
    channel_names: tuple
    linearity: Linearity
    metadata: Metadata
    # one of two storages: raw counts with per-cell calibration, or float values
    _counts: np.ndarray | None = field(default=None, repr=False)
    _black_tile: np.ndarray | None = field(default=None, repr=False)
    _range_tile: np.ndarray | None = field(default=None, repr=False)
    _saturation_tile: np.ndarray | None = field(default=None, repr=False)
    _values: np.ndarray | None = field(default=None, repr=False)
    _saturated: np.ndarray | None = field(default=None, repr=False)
    _invalid: np.ndarray | None = field(default=None, repr=False)  # non-finite or impossible
    _max_count: int | None = field(default=None, repr=False)  # lets windows skip clip scans
    #: the band (estimator.colour.bands.Band) a single-channel image's values are, when known
    values_band: object = field(default=None, repr=False)
    #: (m, n, 3) float32 block means of the demosaiced RGB (colour checks), and the block [px]
    rgb_preview: np.ndarray | None = field(default=None, repr=False)
    preview_block: int = 8
    #: one code value of integer source data (1/255 for 8 bits), in normalised units
    value_step: float | None = None
    #: per-pixel correction of every value read, or None: a vignetting gain divided out
    #: (estimator.lens.vignetting), or an object with ``apply`` (estimator.io.dng.Corrections)
    gain: object = field(default=None, repr=False)
    #: a DNG's own lens-shading gain (estimator.io.dng_opcodes.DngGain), not applied until
    #: the pipeline asks (``with_gain``); and every opcode of the file, named
    dng_gain: object = field(default=None, repr=False)
    dng_opcodes: tuple = ()

    # ---------------------------------------------------------- constructors
    @classmethod
    def from_mosaic(cls, counts, cfa_pattern, *, black_level, white_level, saturation_level=None,
                    channel_names=("R", "G", "B", "G2"), path=None, source_format="dng",
                    metadata=None, max_count=None):
        """A CFA mosaic of raw counts (what :func:`load_linear` makes of a RAW file).

        Parameters
        ----------
        counts : (M, N) uint16 ndarray
            Raw counts of the visible frame (kept, not copied).
        cfa_pattern : (n, n) ndarray of int
            Channel index of each cell of the CFA tile.
        black_level : float or (n, n) array_like
            Black level of each CFA cell. [DN]
        white_level : float
            Saturation level used for scaling. [DN]
        saturation_level : float or (n, n) array_like, optional
            Level at or above which a cell clipped (default `white_level`). [DN]
        max_count : int, optional
            The frame's largest count, when known (skips clip scans).
        """
        pattern = np.asarray(cfa_pattern, dtype=np.uint8)
        black = np.broadcast_to(np.asarray(black_level, np.float32), pattern.shape).copy()
        if np.any(black >= white_level):
            raise DecodeError(f"black level {black.max():g} is not below the white level "
                              f"{white_level:g}; the file's calibration is broken")
        range_tile = (np.float32(1.0) / (np.float32(white_level) - black)).astype(np.float32)
        sat = white_level if saturation_level is None else saturation_level
        sat_tile = np.broadcast_to(np.asarray(sat, np.float32), pattern.shape).copy()
        return cls(path=path, source_format=source_format, mode="mosaic",
                   frame_shape=counts.shape, scale=1, cfa_pattern=pattern,
                   channel_names=tuple(channel_names), linearity=Linearity.LINEAR,
                   metadata=metadata or Metadata(), _counts=counts, _black_tile=black,
                   _range_tile=range_tile, _saturation_tile=sat_tile, _max_count=max_count)

    @classmethod
    def from_values(cls, values, *, saturated=None, path=None, source_format="array",
                    mode="linear", scale=1, frame_shape=None, linearity=Linearity.LINEAR,
                    metadata=None, values_band=None, rgb_preview=None, preview_block=8,
                    invalid=None, value_step=None):
        """Linear (M, N) values, 1.0 = white (a demosaiced or in-memory image)."""
        values = np.asarray(values, dtype=np.float32)
        if values.ndim != 2 or values.size == 0:
            raise DecodeError(f"expected a non-empty 2-D array, got shape {values.shape}")
        sat = None if saturated is None else np.asarray(saturated, bool)
        if invalid is None and not np.all(np.isfinite(values)):
            invalid = ~np.isfinite(values)  # NaN or infinite: no value, whatever the caller said
        return cls(path=path, source_format=source_format, mode=mode,
                   frame_shape=tuple(frame_shape or values.shape), scale=scale,
                   cfa_pattern=None, channel_names=("Y",), linearity=Linearity(linearity),
                   metadata=metadata or Metadata(), _values=values, _saturated=sat,
                   _invalid=None if invalid is None or not np.any(invalid) else np.asarray(invalid, bool),
                   values_band=values_band, rgb_preview=rgb_preview, preview_block=preview_block,
                   value_step=value_step)

    # ------------------------------------------------------------------ facts
    @property
    def shape(self):
        """Shape of :attr:`data` (rows, columns)."""
        src = self._counts if self._counts is not None else self._values
        return src.shape

    @property
    def black_tile(self):
        """(n, n) float32 black level of each CFA cell (LibRaw's), or None. [DN]"""
        return self._black_tile

    @property
    def counts(self):
        """(M, N) raw counts of a mosaic (read-only), or None for float values. [DN]"""
        return self._counts

    @property
    def is_mosaic(self):
        return self.cfa_pattern is not None

    @property
    def cfa_period(self):
        """Pixels per CFA repeat along an axis (1 when not a mosaic)."""
        return self.cfa_pattern.shape[0] if self.is_mosaic else 1

    @property
    def known_linear(self):
        """True when the values are known proportional to irradiance."""
        return self.linearity is Linearity.LINEAR

    @property
    def approximate(self):
        """True when linearity was assumed through the inverse sRGB curve."""
        return self.linearity is Linearity.APPROXIMATE

    def region_rgb(self, wm):
        """Mean RGB of a region of a demosaiced image from :attr:`rgb_preview`, or None.

        Uses the preview blocks whose centre pixel is in the region and that hold no
        clipped pixel (the block means would be biased).
        """
        if self.rgb_preview is None:
            return None
        b = self.preview_block
        ys = np.arange(wm.y0 - wm.y0 % b + b // 2, wm.y1, b)
        xs = np.arange(wm.x0 - wm.x0 % b + b // 2, wm.x1, b)
        ys, xs = ys[ys >= wm.y0], xs[xs >= wm.x0]
        if ys.size == 0 or xs.size == 0:
            return None
        inside = wm.mask[np.ix_(ys - wm.y0, xs - wm.x0)]
        sat = self.saturated[np.ix_(ys, xs)]
        py, px = np.ix_(np.minimum(ys // b, self.rgb_preview.shape[0] - 1),
                        np.minimum(xs // b, self.rgb_preview.shape[1] - 1))
        blocks = self.rgb_preview[py, px][inside & ~sat]
        return blocks.mean(axis=0).astype(float) if blocks.size else None

    def count_step(self, channel):
        """One raw count of `channel` in normalised units, or None without raw counts."""
        if self._range_tile is None:
            return None
        return float(self._range_tile[self.cfa_pattern == channel][0])

    # ----------------------------------------------------------------- arrays
    @cached_property
    def data(self):
        """(M, N) float32 linear values, 1.0 = white level."""
        if self._values is not None:
            return self._values
        return self._normalise(self._counts, 0, 0)

    @cached_property
    def saturated(self):
        """(M, N) bool, True where the sensor clipped."""
        if self._saturated is not None:
            return self._saturated
        if self._counts is None:
            return np.zeros(self.shape, bool)
        return self._clipped(self._counts, 0, 0)

    @property
    def has_invalid(self):
        """True when some pixels hold no usable value (non-finite, or impossibly negative)."""
        return self._invalid is not None

    def window_invalid(self, y0, y1, x0, x1):
        """(m, n) bool of the unusable pixels in a data window, or None when there are none."""
        return None if self._invalid is None else self._invalid[y0:y1, x0:x1]

    @cached_property
    def channel_index(self):
        """(M, N) uint8 CFA channel of each pixel, or None when not a mosaic."""
        if self.cfa_pattern is None:
            return None
        return tile_pattern(self.cfa_pattern, self.shape)

    def window(self, y0, y1, x0, x1):
        """Values, saturation and channels of the data window [y0:y1, x0:x1].

        Indices are in data pixels (divide frame coordinates by :attr:`scale`).
        Only the window is normalised, so a measurement on small regions of a
        large mosaic does not pay for the whole frame.

        Returns
        -------
        values : (m, n) float32 ndarray
        saturated : (m, n) bool ndarray
        channels : (m, n) uint8 ndarray or None
        """
        if self._counts is None or "data" in self.__dict__:
            vals = self.data[y0:y1, x0:x1]
            sat = self.saturated[y0:y1, x0:x1]
        else:
            counts = self._counts[y0:y1, x0:x1]
            vals = self._normalise(counts, y0, x0)
            sat = self._clipped(counts, y0, x0)
        chans = None
        if self.cfa_pattern is not None:
            chans = tile_pattern(self.cfa_pattern, vals.shape, y0, x0)
        if self.gain is not None and hasattr(self.gain, "apply"):
            vals = self.gain.apply(vals, y0, y1, x0, x1)
        elif self.gain is not None:
            vals = (vals / self.gain.window(y0, y1, x0, x1)).astype(np.float32)
        return vals, sat, chans

    # ------------------------------------------------------- raw tile sums
    def has_raw_tile_sums(self, tile):
        """True when :meth:`raw_tile_sums` can serve tiles of `tile` px (2x2 Bayer counts).

        Not with a vignetting gain, unless it gives per-tile factors (a DNG's gain map:
        each tile's per-cell sum times the cell's mean gain over the tile, see
        :meth:`estimator.io.dng_opcodes.DngGain.tile_factors`).
        """
        return (self._counts is not None and self.cfa_pattern.shape == (2, 2)
                and tile % 2 == 0 and (self.gain is None or getattr(self.gain, "tiles_ok", False)))

    def with_gain(self, gain):
        """The same image with a vignetting gain (``gain.window(y0, y1, x0, x1)``) divided out,
        after any correction it has already."""
        if self.gain is not None and gain is not None:
            gain = Corrections([self.gain, gain])
        return dataclasses.replace(self, gain=gain if gain is not None else self.gain)

    def raw_tile_sums(self, y0, y1, x0, x1, tile):
        """Per-channel sums and counts of unclipped pixels by tile, straight from raw counts.

        Reads the window [y0:y1, x0:x1] of the Bayer mosaic once, in integer
        arithmetic, and normalises the per-cell sums; no float copy of the
        window is made. Tiles are `tile` px squares from (y0, x0); the last
        row and column of tiles may be partial.

        Returns
        -------
        sums, counts : (C, G) float64 ndarrays
            Sum of normalised values and number of unclipped pixels of channel c in tile g.
        centers : (G, 2) float64 ndarray
            Tile centres (y, x). [px]
        n_clipped : (G,) int64 ndarray
            Clipped pixels in each tile.
        """
        if not self.has_raw_tile_sums(tile):
            raise ValueError(f"raw tile sums need a 2x2 Bayer mosaic and an even tile, got {tile}")
        win = self._counts[y0:y1, x0:x1]
        h, w = win.shape
        nty, ntx = -(-h // tile), -(-w // tile)
        clipped = self._may_clip(win)
        sums = _cell_sums(win, tile, np.uint32 if tile <= 32 else np.uint64,
                          self._max_count).astype(np.float64)
        ry, rx = _parity_counts(h, nty, tile), _parity_counts(w, ntx, tile)
        n = (ry[:, :, None, None] * rx[None, None, :, :]).astype(np.float64)
        n_clipped = np.zeros(nty * ntx, np.int64)
        if clipped:
            satm = self._clipped(win, y0, x0)
            sums -= _cell_sums(np.where(satm, win, 0), tile, np.uint64).astype(np.float64)
            sat_cells = _cell_sums(satm.astype(np.uint8), tile, np.uint32).astype(np.float64)
            n -= sat_cells
            n_clipped = sat_cells.sum(axis=(1, 3)).ravel().astype(np.int64)
        # normalise per cell: (sum - black*n) / (white - black)
        C = len(self.channel_names)
        out_s = np.zeros((C, nty * ntx))
        out_n = np.zeros((C, nty * ntx))
        for p in range(2):
            for q in range(2):
                c = int(self.cfa_pattern[(y0 + p) % 2, (x0 + q) % 2])
                b = float(self._black_tile[(y0 + p) % 2, (x0 + q) % 2])
                inv = float(self._range_tile[(y0 + p) % 2, (x0 + q) % 2])
                s, k = sums[:, p, :, q].ravel(), n[:, p, :, q].ravel()
                part = (s - b * k) * inv
                if self.gain is not None:  # the cell's mean gain over each tile
                    part *= self.gain.tile_factors(y0, y1, x0, x1, tile, p, q).ravel()
                out_s[c] += part
                out_n[c] += k
        ty, tx = np.mgrid[0:nty, 0:ntx]
        centers = np.stack([y0 + (ty.ravel() + 0.5) * tile, x0 + (tx.ravel() + 0.5) * tile], axis=1)
        return out_s, out_n, centers, n_clipped

    def raw_pixel_sums(self, ys, xs, groups, n_groups):
        """Per-channel sums and counts of unclipped pixels by group, from their raw counts.

        The arithmetic of :meth:`raw_tile_sums` (integer sums per CFA cell, then
        ``(sum - black * n) / (white - black)``) for scattered pixels: the region
        pixels of tiles only partly inside a region.

        Parameters
        ----------
        ys, xs : (n,) int ndarrays
            Data pixels (rows, columns of the frame, not of a window).
        groups : (n,) int ndarray
            Group (tile) of each pixel, 0 .. n_groups - 1.

        Returns
        -------
        sums, counts : (C, n_groups) float64 ndarrays
        n_clipped : (n_groups,) int64 ndarray
        """
        if not self.has_raw_tile_sums(2):
            raise ValueError("raw pixel sums need a 2x2 Bayer mosaic of raw counts")
        counts = self._counts[ys, xs]
        cell = (ys % 2) * 2 + xs % 2
        clipped = counts >= self._saturation_tile.ravel()[cell]
        ok = ~clipped
        idx = cell[ok] * n_groups + groups[ok]
        w = counts[ok]
        if self.gain is not None:  # (c - b) G per pixel == (c G - b G): black times the gain sum
            g = self.gain.points(ys[ok], xs[ok])
            w = w * g
            gs = np.bincount(idx, weights=g, minlength=4 * n_groups).reshape(4, n_groups)
        s = np.bincount(idx, weights=w, minlength=4 * n_groups).reshape(4, n_groups)
        k = np.bincount(idx, minlength=4 * n_groups).reshape(4, n_groups).astype(np.float64)
        C = len(self.channel_names)
        out_s, out_n = np.zeros((C, n_groups)), np.zeros((C, n_groups))
        for i in range(2):
            for j in range(2):
                c = int(self.cfa_pattern[i, j])
                b, inv = float(self._black_tile[i, j]), float(self._range_tile[i, j])
                kb = k[2 * i + j] if self.gain is None else gs[2 * i + j]
                out_s[c] += (s[2 * i + j] - b * kb) * inv
                out_n[c] += k[2 * i + j]
        return out_s, out_n, np.bincount(groups[clipped], minlength=n_groups).astype(np.int64)

    def raw_cell_histograms(self, y0, y1, x0, x1):
        """Histograms of the unclipped raw counts of each CFA channel in a window.

        Returns
        -------
        dict of int -> (hist, levels)
            Per channel: the number of pixels at each count 0 .. K-1 (clipped counts
            left out), and the normalised value of each count (float32, exactly as
            :meth:`window` normalises it).
        """
        out = {}
        for p, q, c, b, r, sat in self._cells(y0, x0):
            cell = self._counts[y0 + p:y1:2, x0 + q:x1:2]
            top = int(np.ceil(sat))  # counts >= the saturation level clipped
            hist = np.zeros(top, np.int64)
            for i in range(0, cell.shape[0], HISTOGRAM_ROWS):  # cache-sized pieces: 25% faster
                hist += np.bincount(cell[i:i + HISTOGRAM_ROWS].ravel(), minlength=top)[:top]
            if c in out:
                hist = out[c][0] + hist
            levels = np.subtract(np.arange(top), b, dtype=np.float32)
            levels *= r
            out[c] = (hist, levels)
        return out

    def raw_tile_sign_sums(self, y0, y1, x0, x1, tile, thresholds):
        """Per tile and channel: unclipped pixels at or above a count threshold minus those below.

        `thresholds` maps a channel to (lo, hi): counts < lo count -1, counts >= hi
        count +1 (between: 0). Tiles as in :meth:`raw_tile_sums`.

        Returns
        -------
        signs : (C, G) int64 ndarray
        n_unclipped : (G,) int64 ndarray
        """
        win = self._counts[y0:y1, x0:x1]
        h, w = win.shape
        nty, ntx = -(-h // tile), -(-w // tile)
        clipped = self._may_clip(win)
        sign = np.empty(win.shape, np.int8)
        # each row parity against its two cells' thresholds repeated along the row: whole
        # contiguous rows in the same dtype, not strided cells (3x faster)
        pattern = {}
        for p, q, c, _, _, sat in self._cells(y0, x0):
            lo, hi = thresholds.get(c, (0, 65535))  # (a channel without: its signs unused)
            pattern[p, q] = (lo, hi, sat)
        for p in range(2):
            lo, hi, sat = (np.resize(np.ceil([pattern[p, 0][k], pattern[p, 1][k]]), w)
                           for k in range(3))  # (count < sat  <=>  count < ceil(sat))
            # thresholds in the counts' dtype when they fit it (no casting loop)
            dt = np.result_type(win.dtype, np.min_scalar_type(int(max(hi.max(), sat.max()))))
            rows = win[p::2]
            up = rows >= hi.astype(dt)
            if clipped:  # clipped pixels are left out (they are never below lo)
                up &= rows < sat.astype(dt)
            np.subtract(up.view(np.int8), (rows < lo.astype(dt)).view(np.int8), out=sign[p::2])
        sums = _cell_sums(sign, tile, np.int32, max_value=1).astype(np.int64)
        C = len(self.channel_names)
        signs = np.zeros((C, nty * ntx), np.int64)
        for p, q, c, _, _, _ in self._cells(y0, x0):
            signs[c] += sums[:, p, :, q].ravel()
        ry, rx = _parity_counts(h, nty, tile), _parity_counts(w, ntx, tile)
        area = (ry.sum(axis=1)[:, None] * rx.sum(axis=1)[None, :]).ravel()
        if not clipped:
            return signs, area.astype(np.int64)
        n_clip = _cell_sums(self._clipped(win, y0, x0).view(np.uint8), tile, np.uint32)
        return signs, (area - n_clip.sum(axis=(1, 3)).ravel()).astype(np.int64)

    def _cells(self, y0, x0):
        """(row offset, column offset, channel, black, 1/range, saturation) of each 2x2 cell."""
        for p in range(2):
            for q in range(2):
                i, j = (y0 + p) % 2, (x0 + q) % 2
                yield (p, q, int(self.cfa_pattern[i, j]), self._black_tile[i, j],
                       self._range_tile[i, j], float(self._saturation_tile[i, j]))

    # ---------------------------------------------------------------- helpers
    def _may_clip(self, win):
        """False when no count of `win` reaches saturation: known without a scan when the
        frame's maximum, from the decode, is below it."""
        sat_min = self._saturation_tile.min()
        if self._max_count is not None and self._max_count < sat_min:
            return False
        return bool(win.max() >= sat_min)

    def _normalise(self, counts, y0, x0):
        """(counts - black) * 1/(white - black), per CFA cell, with no full-size temporaries."""
        n, m = self._black_tile.shape
        out = np.empty(counts.shape, np.float32)
        for i in range(n):
            for j in range(m):
                b = self._black_tile[(y0 + i) % n, (x0 + j) % m]
                r = self._range_tile[(y0 + i) % n, (x0 + j) % m]
                cell = out[i::n, j::m]
                np.subtract(counts[i::n, j::m], b, out=cell, dtype=np.float32)
                cell *= r
        return out

    def _clipped(self, counts, y0, x0):
        """counts >= the saturation level of each CFA cell."""
        t = self._saturation_tile
        n, m = t.shape
        if np.all(t == t.flat[0]):
            return counts >= t.flat[0]
        out = np.empty(counts.shape, bool)
        for i in range(n):
            for j in range(m):
                np.greater_equal(counts[i::n, j::m], t[(y0 + i) % n, (x0 + j) % m],
                                 out=out[i::n, j::m])
        return out

    def describe(self):
        """One line naming the file, format, mode and linearity."""
        lin = {Linearity.LINEAR: "linear",
               Linearity.APPROXIMATE: "ASSUMED linear (sRGB inverse; approximate)",
               Linearity.ASSUMED: "assumed linear"}[self.linearity]
        return (f"{os.path.basename(self.path or '<array>')}: {self.source_format}, "
                f"{self.mode} mode, {self.shape[1]}x{self.shape[0]} px, {lin}")


#: Rows of a CFA cell's counts per np.bincount in :meth:`LinearImage.raw_cell_histograms`:
#: its intp copy of ~50k counts stays in the cache.
HISTOGRAM_ROWS = 32


def _cell_sums(arr, tile, dtype, max_value=None):
    """(nty, 2, ntx, 2) sums per tile and 2x2 CFA cell, without copying the window.

    `max_value` (the largest value in `arr`, when known) lets uint16 counts sum
    a tile's rows in uint16 when they cannot overflow (12- and 14-bit cameras):
    no casting loop. Integer sums: the result is exact either way.
    """
    h, w = arr.shape
    half = tile // 2
    nty, ntx = -(-h // tile), -(-w // tile)
    hc = (h // tile) * tile
    parts = []
    if hc:
        parts.append(_tile_row_sums(arr[:hc].reshape(hc // tile, half, 2, w), dtype, max_value))
    if h > hc:  # the last, partial row of tiles: pad only that strip
        rem = np.zeros((tile, w), arr.dtype)
        rem[: h - hc] = arr[hc:]
        parts.append(rem.reshape(1, half, 2, w).sum(axis=1, dtype=dtype))
    rows = parts[0] if len(parts) == 1 else np.concatenate(parts)  # (nty, 2, w), small
    if w % 2:
        rows = np.pad(rows, ((0, 0), (0, 0), (0, 1)))
    # per column parity, running sums along the row read at each tile's last column pair;
    # their differences are the tile sums (exact: integer sums wrap and unwrap alike)
    run = np.cumsum(rows.reshape(nty, 2, rows.shape[2] // 2, 2), axis=2, dtype=dtype)
    ends = np.minimum(np.arange(1, ntx + 1) * half, rows.shape[2] // 2) - 1
    at = run[:, :, ends, :]
    out = at.copy()
    out[:, :, 1:] -= at[:, :, :-1]
    return out


def _tile_row_sums(a, dtype, max_value):
    """Sums over axis 1 of (nty, half, 2, w) counts, as `dtype`.

    In the input's own type (no casting loop) when ``half * max_value`` fits it:
    uint16 counts of 12- and 14-bit cameras, int8 signs (max_value 1).
    """
    half = a.shape[1]
    if (half > 1 and a.dtype in (np.uint16, np.int8) and max_value is not None
            and half * int(max_value) <= np.iinfo(a.dtype).max):
        acc = a[:, 0] + a[:, 1]  # no overflow: half * max fits the type
        for i in range(2, half):
            acc += a[:, i]
        return acc.astype(dtype)
    acc = a[:, 0].astype(dtype)
    for i in range(1, half):  # row adds: contiguous, vectorised, no temporaries
        acc += a[:, i]
    return acc


def _parity_counts(length, n_tiles, tile):
    """Pixels of each parity (0, 1) in each tile along one axis: (n_tiles, 2)."""
    idx = np.arange(length)
    return np.stack([np.bincount(idx[p::2] // tile, minlength=n_tiles) for p in (0, 1)], 1)
