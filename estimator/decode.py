"""Linear decoding: the only module that opens image files.

Camera RAW and DNG go through rawpy (LibRaw); EXR, HDR, TIFF, PNG and JPEG
through OpenImageIO. Every path ends in a :class:`LinearImage`.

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
white level. In ``mosaic`` mode the normalisation is deferred: the decoder
copies the raw counts out of LibRaw (the one unavoidable cost) and
:meth:`LinearImage.window` normalises only the pixels a measurement reads;
:attr:`LinearImage.data` normalises the whole frame on first use.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
from dataclasses import asdict, dataclass, field
from functools import cached_property

import numpy as np

from .errors import DecodeError, NonLinearInputError, UnsupportedFormatError

__all__ = ["LinearImage", "Metadata", "load_linear", "from_array", "RAW_MODES",
           "RAW_EXTENSIONS", "OIIO_EXTENSIONS"]

RAW_MODES = ("mosaic", "rgb", "half")

#: Files sent to rawpy/LibRaw (lower case, with the dot).
RAW_EXTENSIONS = frozenset(
    ".dng .cr2 .cr3 .crw .nef .nrw .arw .srf .sr2 .raf .orf .rw2 .pef .ptx .srw .kdc .dcr "
    ".k25 .mrw .mos .erf .3fr .fff .iiq .rwl .x3f .mef .raw .gpr".split())
#: Files sent to OpenImageIO.
OIIO_EXTENSIONS = frozenset(".exr .hdr .tif .tiff .png .jpg .jpeg .pfm".split())

_DISPLAY_FORMATS = {"jpeg", "png"}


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

    def to_dict(self):
        return asdict(self)


@dataclass(frozen=True, eq=False)
class LinearImage:
    """Linear image data with the facts needed to trust a ratio measured on it.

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
    known_linear : bool
        True when the values are known proportional to irradiance.
    approximate : bool
        True when linearity was assumed (sRGB inverse of a display file).
    metadata : Metadata
    """

    path: str | None
    source_format: str
    mode: str
    frame_shape: tuple
    scale: int
    cfa_pattern: np.ndarray | None
    channel_names: tuple
    known_linear: bool
    approximate: bool
    metadata: Metadata
    # one of the two storages: raw counts with per-cell calibration, or values
    _counts: np.ndarray | None = field(default=None, repr=False)
    _black_tile: np.ndarray | None = field(default=None, repr=False)
    _range_tile: np.ndarray | None = field(default=None, repr=False)
    _saturation_tile: np.ndarray | None = field(default=None, repr=False)
    _values: np.ndarray | None = field(default=None, repr=False)
    _saturated: np.ndarray | None = field(default=None, repr=False)
    _max_count: int | None = field(default=None, repr=False)  # lets windows skip clip scans

    # ---------------------------------------------------------------- shape
    @property
    def shape(self):
        """Shape of :attr:`data` (rows, columns)."""
        src = self._counts if self._counts is not None else self._values
        return src.shape

    @property
    def is_mosaic(self):
        return self.cfa_pattern is not None

    # --------------------------------------------------------------- arrays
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

    @cached_property
    def channel_index(self):
        """(M, N) uint8 CFA channel of each pixel, or None when not a mosaic."""
        if self.cfa_pattern is None:
            return None
        return self._tile(self.cfa_pattern, self.shape, 0, 0)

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
            chans = self._tile(self.cfa_pattern, vals.shape, y0, x0)
        return vals, sat, chans

    # -------------------------------------------------------------- helpers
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

    @staticmethod
    def _tile(tile, shape, y0, x0):
        """Broadcast a repeating (n, n) tile over `shape` starting at (y0, x0)."""
        n, m = tile.shape
        if n == 1 and m == 1:
            return tile[0, 0]
        tile = np.roll(tile, (-(y0 % n), -(x0 % m)), axis=(0, 1))
        reps = (-(-shape[0] // n), -(-shape[1] // m))
        return np.tile(tile, reps)[: shape[0], : shape[1]]

    def describe(self):
        """One line naming the file, format, mode and linearity."""
        lin = ("linear" if self.known_linear else
               "ASSUMED linear (sRGB inverse; approximate)" if self.approximate else
               "assumed linear")
        return (f"{os.path.basename(self.path or '<array>')}: {self.source_format}, "
                f"{self.mode} mode, {self.shape[1]}x{self.shape[0]} px, {lin}")


# ==================================================================== public
def load_linear(path, mode=None, *, assume_linear=False, assume_srgb=False):
    """Decode an image file into linear values.

    Parameters
    ----------
    path : str or os.PathLike
        Camera RAW, DNG, EXR, HDR, TIFF, PNG or JPEG file.
    mode : {'mosaic', 'rgb', 'half'}, optional
        RAW/DNG decode mode; default ``mosaic``. ``rgb`` demosaics with LibRaw
        (linear: gamma 1, no auto brightness, unit white balance, camera
        colour space, no flip); ``half`` does the same at half size. Other
        formats accept only None or ``rgb``.
    assume_linear : bool
        Treat integer TIFF/PNG values as linear (e.g. a linear 16-bit TIFF
        export).
    assume_srgb : bool
        Decode a display-encoded PNG/JPEG with the inverse sRGB transfer
        function; the result is marked approximate.

    Returns
    -------
    LinearImage

    Raises
    ------
    DecodeError
        Missing, unreadable, corrupt, empty or entirely saturated file.
    UnsupportedFormatError
        A format neither rawpy nor OpenImageIO reads.
    NonLinearInputError
        A display-encoded file without ``assume_srgb``/``assume_linear``.
    """
    path = os.fspath(path)
    if not os.path.exists(path):
        raise DecodeError(f"{path}: file not found; check the path")
    if os.path.isdir(path):
        raise DecodeError(f"{path}: is a directory, not an image file")
    if os.path.getsize(path) == 0:
        raise DecodeError(f"{path}: file is empty (0 bytes)")
    if mode is not None and mode not in RAW_MODES:
        raise DecodeError(f"unknown decode mode {mode!r}; use one of {', '.join(RAW_MODES)}")
    ext = os.path.splitext(path)[1].lower()
    if ext in RAW_EXTENSIONS:
        return _load_raw(path, mode or "mosaic")
    if ext in OIIO_EXTENSIONS:
        return _load_oiio(path, mode, assume_linear, assume_srgb)
    # Unknown extension: let LibRaw try, then OpenImageIO.
    try:
        return _load_raw(path, mode or "mosaic")
    except UnsupportedFormatError:
        pass
    try:
        return _load_oiio(path, mode, assume_linear, assume_srgb)
    except UnsupportedFormatError:
        raise UnsupportedFormatError(
            f"{path}: neither LibRaw nor OpenImageIO reads this format; use a camera RAW, "
            "DNG, EXR or TIFF file") from None


def from_array(values, *, saturated=None, path=None, known_linear=True, metadata=None):
    """Wrap an in-memory linear (M, N) array as a LinearImage (for notebooks and tests)."""
    values = np.asarray(values, dtype=np.float32)
    if values.ndim != 2 or values.size == 0:
        raise DecodeError(f"expected a non-empty 2-D array, got shape {values.shape}")
    sat = None if saturated is None else np.asarray(saturated, bool)
    return LinearImage(path=path, source_format="array", mode="linear",
                       frame_shape=values.shape, scale=1, cfa_pattern=None,
                       channel_names=("Y",), known_linear=known_linear, approximate=False,
                       metadata=metadata or Metadata(), _values=values, _saturated=sat)


# ====================================================================== RAW
def _rawpy_error(path, exc):
    import rawpy
    if isinstance(exc, (rawpy.LibRawFileUnsupportedError,)):
        return UnsupportedFormatError(
            f"{path}: LibRaw does not recognise this file as a camera RAW "
            f"({exc.__class__.__name__}); is it corrupt or another format?")
    if isinstance(exc, (rawpy.LibRawIOError, rawpy.LibRawDataError)):
        return DecodeError(f"{path}: the RAW data are truncated or corrupt "
                           f"({exc.__class__.__name__}: {exc})")
    return DecodeError(f"{path}: LibRaw could not decode the file ({exc.__class__.__name__}: {exc})")


def _load_raw(path, mode):
    import rawpy

    try:
        raw = rawpy.imread(path)
    except rawpy.LibRawError as exc:
        raise _rawpy_error(path, exc) from None
    except OSError as exc:
        raise DecodeError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    with raw:
        try:
            counts_view = raw.raw_image_visible
        except rawpy.LibRawError as exc:
            raise _rawpy_error(path, exc) from None
        if counts_view is None or counts_view.size == 0:
            raise DecodeError(f"{path}: the RAW file holds an empty image")
        if raw.raw_type != rawpy.RawType.Flat or raw.raw_pattern is None:
            raise UnsupportedFormatError(
                f"{path}: not a single-plane CFA RAW (raw type {raw.raw_type.name}); "
                "Foveon/sRAW/linear-DNG files are not supported, export a CFA DNG or EXR")
        pattern = np.array(raw.raw_pattern, dtype=np.uint8)
        black = np.asarray(raw.black_level_per_channel, dtype=np.float32)
        white = float(raw.white_level)
        linear_max = raw.camera_white_level_per_channel
        desc = raw.color_desc.decode("ascii", "replace")
        fmt = "dng" if path.lower().endswith(".dng") else "raw"
        meta = _raw_metadata(path, raw)

        black_tile = black[pattern]
        if np.any(black_tile >= white):
            raise DecodeError(f"{path}: black level {black_tile.max():g} is not below the "
                              f"white level {white:g}; the file's calibration is broken")
        range_tile = (np.float32(1.0) / (np.float32(white) - black_tile)).astype(np.float32)
        sat_levels = np.full(black.shape, white, np.float32)
        if linear_max is not None:
            lm = np.asarray(linear_max, dtype=np.float32)
            sat_levels = np.where((lm > black) & (lm < white), lm, sat_levels)
        sat_tile = sat_levels[pattern]
        names = tuple(_channel_names(desc, black.size))
        # the one unavoidable copy: LibRaw's buffer dies with the handle
        counts = counts_view.copy()
        lo, hi = int(counts.min()), int(counts.max())
        if lo >= int(sat_tile.min()):
            raise DecodeError(f"{path}: every pixel is saturated (at the white level "
                              f"{white:g}); the photo is overexposed, use a shorter exposure")

        common = dict(path=path, source_format=fmt, frame_shape=counts.shape,
                      channel_names=names, known_linear=True, approximate=False, metadata=meta)
        if mode == "mosaic":
            return LinearImage(mode="mosaic", scale=1, cfa_pattern=pattern, _counts=counts,
                               _black_tile=black_tile, _range_tile=range_tile,
                               _saturation_tile=sat_tile, _max_count=hi, **common)

        params = dict(gamma=(1, 1), no_auto_bright=True, output_bps=16, user_wb=[1.0] * 4,
                      output_color=rawpy.ColorSpace.raw, adjust_maximum_thr=0.0, user_flip=0,
                      highlight_mode=rawpy.HighlightMode.Clip, half_size=(mode == "half"))
        try:
            rgb = raw.postprocess(**params)
        except rawpy.LibRawError as exc:
            raise _rawpy_error(path, exc) from None

    raw_sat = counts >= LinearImage._tile(sat_tile, counts.shape, 0, 0)
    if mode == "half":
        h2, w2 = (counts.shape[0] + 1) // 2, (counts.shape[1] + 1) // 2
        pad = np.zeros((2 * h2, 2 * w2), bool)
        pad[: counts.shape[0], : counts.shape[1]] = raw_sat
        sat = pad.reshape(h2, 2, w2, 2).any(axis=(1, 3))
        scale = 2
    else:
        from scipy import ndimage
        # demosaicing spreads a clipped sample over its 3x3 neighbourhood
        sat = ndimage.binary_dilation(raw_sat, np.ones((3, 3), bool))
        scale = 1
    if rgb.shape[:2] != sat.shape:
        raise DecodeError(
            f"{path}: LibRaw's {mode} output is {rgb.shape[1]}x{rgb.shape[0]}, not the sensor "
            f"frame {sat.shape[1]}x{sat.shape[0]} (non-square pixels or a rotated sensor); "
            "use --mode mosaic")
    # (R + 2G + B) / 4 weights the channels as a Bayer mosaic does, so rgb and
    # mosaic ratios agree when the channel ratios do.
    rgb32 = rgb.astype(np.float32)
    lum = (rgb32[..., 0] + 2.0 * rgb32[..., 1] + rgb32[..., 2]) * np.float32(1.0 / (4 * 65535))
    sat |= (rgb == 65535).any(axis=-1)
    return LinearImage(mode=mode, scale=scale, cfa_pattern=None, _values=lum, _saturated=sat,
                       **{**common, "channel_names": ("Y",)})


def _channel_names(desc, n):
    names, seen = [], {}
    for c in desc[:n]:
        seen[c] = seen.get(c, 0) + 1
        names.append(c if seen[c] == 1 else f"{c}{seen[c]}")
    while len(names) < n:
        names.append(f"C{len(names)}")
    return names


def _raw_metadata(path, raw):
    """Exposure facts from LibRaw, completed from the TIFF/EXIF tags where the file has them."""
    other = raw.other
    ts = other.timestamp
    capture = None
    if isinstance(ts, _dt.datetime) and ts.year > 1970:
        capture = ts.isoformat()
    meta = dict(
        exposure_time_s=_positive(other.shutter_speed),
        f_number=_positive(other.aperture),
        iso=_positive(other.iso_speed),
        capture_time=capture,
        flip=int(raw.sizes.flip),
    )
    exif = _tiff_metadata(path)
    for key, value in exif.items():
        if meta.get(key) is None:
            meta[key] = value
    return Metadata(**meta)


def _positive(value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v > 0 else None


def _rational(value):
    try:
        if isinstance(value, (tuple, list)) and len(value) == 2:
            return float(value[0]) / float(value[1]) if value[1] else None
        return float(value)
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def _tiff_metadata(path):
    """Make, model, time, ISO, exposure and GPS from TIFF-based RAW files (best effort).

    LibRaw (through rawpy) exposes no make/model or GPS; tifffile reads the
    tags of TIFF-based RAW files (DNG, NEF, CR2, ARW, KDC, ...). Any failure
    means "no metadata", never an error.
    """
    try:
        import tifffile

        with tifffile.TiffFile(path) as tif:
            tags = {}
            for page in tif.pages[:1]:
                tags = {t.name: t.value for t in page.tags.values()}
            exif = tags.get("ExifTag") or {}
            gps = tags.get("GPSTag") or {}
    except Exception:  # noqa: BLE001 - metadata is optional, any parser failure means none
        return {}
    if isinstance(exif, dict):
        tags = {**exif, **tags}
    out = {}
    for key in ("Make", "Model"):
        v = tags.get(key)
        if isinstance(v, str) and v.strip():
            out[key.lower()] = v.strip().strip("\x00")
    t = tags.get("DateTimeOriginal") or tags.get("DateTime")
    if isinstance(t, str):
        try:
            out["capture_time"] = _dt.datetime.strptime(t.strip()[:19], "%Y:%m:%d %H:%M:%S").isoformat()
        except ValueError:
            pass
    off = tags.get("OffsetTimeOriginal") or tags.get("OffsetTime")
    if isinstance(off, str) and off.strip():
        out["utc_offset"] = off.strip().strip("\x00")
    iso = tags.get("ISOSpeedRatings") or tags.get("PhotographicSensitivity")
    if isinstance(iso, (tuple, list)):
        iso = iso[0] if iso else None
    if iso is not None:
        out["iso"] = _positive(iso)
    if "ExposureTime" in tags:
        out["exposure_time_s"] = _rational(tags["ExposureTime"])
    if "FNumber" in tags:
        out["f_number"] = _rational(tags["FNumber"])
    if isinstance(gps, dict) and "GPSLatitude" in gps and "GPSLongitude" in gps:
        try:
            lat = _dms(gps["GPSLatitude"]) * (-1 if gps.get("GPSLatitudeRef", "N") == "S" else 1)
            lon = _dms(gps["GPSLongitude"]) * (-1 if gps.get("GPSLongitudeRef", "E") == "W" else 1)
            out["gps_latitude_deg"], out["gps_longitude_deg"] = lat, lon
            if "GPSAltitude" in gps:
                alt = _rational(gps["GPSAltitude"])
                ref = gps.get("GPSAltitudeRef", 0)
                ref = ref[0] if isinstance(ref, (bytes, tuple)) else ref
                out["gps_altitude_m"] = -alt if alt is not None and ref == 1 else alt
        except (TypeError, ValueError, ZeroDivisionError, IndexError):
            pass
    return {k: v for k, v in out.items() if v is not None}


def _dms(values):
    """Degrees from EXIF (deg, min, sec) rationals, given flat or as pairs."""
    vals = list(values)
    if len(vals) == 6:
        vals = [vals[0] / vals[1], vals[2] / vals[3], vals[4] / vals[5]]
    else:
        vals = [_rational(v) for v in vals]
    return vals[0] + vals[1] / 60.0 + vals[2] / 3600.0


# ============================================================ OpenImageIO
def _srgb_to_linear(v):
    """Inverse sRGB transfer function (IEC 61966-2-1), v in [0, 1]."""
    v = np.asarray(v, dtype=np.float32)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _load_oiio(path, mode, assume_linear, assume_srgb):
    import OpenImageIO as oiio

    if mode not in (None, "rgb"):
        raise DecodeError(f"{path}: mode {mode!r} needs a camera RAW or DNG; this file is "
                          "already demosaiced, omit --mode")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = oiio.geterror() or "unknown error"
        ext = os.path.splitext(path)[1].lower()
        if ext in OIIO_EXTENSIONS:
            raise DecodeError(f"{path}: cannot open the image ({msg.strip()}); is it corrupt?")
        raise UnsupportedFormatError(f"{path}: OpenImageIO cannot read it ({msg.strip()})")
    try:
        spec = inp.spec()
        fmt_name = inp.format_name().lower()
        pixels = inp.read_image(format="float")
        if pixels is None:
            raise DecodeError(f"{path}: cannot read the pixels ({oiio.geterror().strip()}); "
                              "the file is probably truncated")
        base = str(spec.format)
        meta = Metadata(
            exposure_time_s=_positive(spec.getattribute("ExposureTime")),
            f_number=_positive(spec.getattribute("FNumber")),
            iso=_positive(spec.getattribute("Exif:PhotographicSensitivity")
                          or spec.getattribute("Exif:ISOSpeedRatings")),
            capture_time=_oiio_time(spec.getattribute("DateTime")),
            make=spec.getattribute("Make") or None,
            model=spec.getattribute("Model") or None,
        )
    finally:
        inp.close()
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.size == 0:
        raise DecodeError(f"{path}: the image is empty")
    fmt = {"openexr": "exr", "tiff": "tiff", "hdr": "hdr", "png": "png", "jpeg": "jpeg",
           "pnm": "pfm"}.get(fmt_name, fmt_name)
    is_float = base in ("float", "half", "double")
    display = fmt in _DISPLAY_FORMATS
    integer = not is_float
    approximate = False
    if display or integer:
        if assume_srgb:
            pixels = _srgb_to_linear(pixels)
            approximate = True
        elif not assume_linear:
            if display:
                raise NonLinearInputError(
                    f"{path}: {fmt.upper()} is display encoded (a tone curve, not linear), "
                    "so a lit/shadow ratio measured on it is wrong (about the 1/2.2 power of "
                    "the true one); measure the camera RAW instead, or pass --assume-srgb "
                    "for a rough, flagged estimate")
            raise NonLinearInputError(
                f"{path}: {base} integer {fmt.upper()} may be gamma encoded; pass "
                "--assume-linear if it is a linear export, or use the camera RAW")
    chans = pixels.shape[-1]
    color = pixels[..., :3] if chans >= 3 else pixels[..., :1]
    if integer:
        sat = (color >= 1.0).any(axis=-1)
    else:
        sat = ~np.isfinite(color).all(axis=-1)
    if color.shape[-1] == 3:
        lum = (color[..., 0] + 2.0 * color[..., 1] + color[..., 2]) * np.float32(0.25)
    else:
        lum = color[..., 0].copy()
    lum = np.ascontiguousarray(lum, dtype=np.float32)
    if np.all(sat):
        raise DecodeError(f"{path}: every pixel is saturated; the photo is overexposed")
    return LinearImage(path=path, source_format=fmt, mode="linear", frame_shape=lum.shape,
                       scale=1, cfa_pattern=None, channel_names=("Y",),
                       known_linear=is_float, approximate=approximate, metadata=meta, _values=lum, _saturated=sat)


def _oiio_time(value):
    if not value:
        return None
    try:
        return _dt.datetime.strptime(str(value)[:19], "%Y:%m:%d %H:%M:%S").isoformat()
    except ValueError:
        return None
