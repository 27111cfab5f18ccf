"""File readers: the only module that opens image files.

Camera RAW and DNG go through rawpy (LibRaw); EXR, HDR, TIFF, PNG and JPEG
through OpenImageIO; mask images for regions too. Every image ends in a
:class:`estimator.io.image.LinearImage` (coordinates and values are described
there). See ``docs/raw_decoding.md`` for the LibRaw settings and why.
"""

from __future__ import annotations

import datetime as _dt
import math
import os

import numpy as np

from ..colour.bands import Band, rgb_weights
from ..constants import MAX_PIXELS, MAX_PIXELS_PROBLEM, OIIO_EXTENSIONS, RAW_EXTENSIONS
from ..errors import DecodeError, NonLinearInputError, UnsupportedFormatError
from ..stats.robust import MAD_TO_SD, median
from .dng import attach_info, dng_compression_problem, dng_info, linear_raw_image
from .image import LinearImage, Linearity, Metadata
from .prefetch import take as take_prefetched
from .raw_metadata import exiv2_metadata, matrix_tuple, oiio_primaries_matrix, positive, tiff_metadata

__all__ = ["load_linear", "read_mask", "RAW_MODES", "RAW_EXTENSIONS", "OIIO_EXTENSIONS"]

RAW_MODES = ("mosaic", "rgb", "half")

_DISPLAY_FORMATS = {"jpeg", "png"}


# ==================================================================== public
def load_linear(path, mode=None, *, assume_linear=False, assume_srgb=False, band="luminance"):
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
    band : str
        For demosaiced data (``rgb``/``half`` modes, EXR, TIFF): which single
        value a pixel holds (see :mod:`estimator.colour.bands`). A mosaic keeps its
        channels; the band is applied when it is measured.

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
        return _load_raw(path, mode or "mosaic", band)
    if ext in OIIO_EXTENSIONS:
        return _load_oiio(path, mode, assume_linear, assume_srgb, band)
    # Unknown extension: let LibRaw try, then OpenImageIO.
    try:
        return _load_raw(path, mode or "mosaic", band)
    except UnsupportedFormatError:
        pass
    try:
        return _load_oiio(path, mode, assume_linear, assume_srgb, band)
    except UnsupportedFormatError:
        raise UnsupportedFormatError(
            f"{path}: neither LibRaw nor OpenImageIO reads this format; use a camera RAW, "
            "DNG, EXR or TIFF file") from None


# ====================================================================== RAW
def _rawpy_error(path, exc):
    import rawpy  # lazy, as in _load_raw
    why = dng_compression_problem(path) if path.lower().endswith(".dng") else None
    if why:
        return UnsupportedFormatError(f"{path}: {why}")
    if isinstance(exc, (rawpy.LibRawFileUnsupportedError,)):
        return UnsupportedFormatError(
            f"{path}: LibRaw does not recognise this file as a camera RAW "
            f"({exc.__class__.__name__}); is it corrupt or another format?")
    # rawpy's messages are bytes (b'Input/output error'): shown as text
    text = "; ".join(a.decode("utf-8", "replace") if isinstance(a, bytes) else str(a)
                     for a in exc.args) or exc.__class__.__name__
    if isinstance(exc, (rawpy.LibRawIOError, rawpy.LibRawDataError)):
        return DecodeError(f"{path}: the RAW data are truncated or corrupt "
                           f"({exc.__class__.__name__}: {text})")
    return DecodeError(f"{path}: LibRaw could not decode the file ({exc.__class__.__name__}: {text})")


def _check_pixel_budget(path, width, height, channels=1):
    if MAX_PIXELS_PROBLEM:  # a bad SUNANGLE_MAX_MEGAPIXELS is refused, not replaced
        raise DecodeError(MAX_PIXELS_PROBLEM)
    if width * height * channels > MAX_PIXELS:
        raise DecodeError(f"{path}: the header declares {width}x{height} pixels "
                          f"({width * height / 1e6:.0f} MP), over the {MAX_PIXELS / 1e6:.0f} MP "
                          "budget; if the image is real, raise SUNANGLE_MAX_MEGAPIXELS")


def _load_raw(path, mode, band="luminance"):
    import rawpy  # lazy: EXR/TIFF users and `solve` need no LibRaw

    raw = take_prefetched(path)  # unpacked while the program loaded (estimator.io.prefetch)
    try:
        if raw is None:
            raw = rawpy.imread(path)
    except rawpy.LibRawError as exc:
        raise _rawpy_error(path, exc) from None
    except OSError as exc:
        raise DecodeError(f"{path}: cannot read the file ({exc.strerror or exc})") from None
    try:
        _check_pixel_budget(path, raw.sizes.raw_width, raw.sizes.raw_height)
        if (info := dng_info(path) if path.lower().endswith(".dng") else None) and info.linear_raw:
            return linear_raw_image(path, raw, info, mode, _raw_metadata(path, raw), lambda v, s, m:
                                    _single_channel(v, s, band, m), _rgb_preview)
        image, sat_tile, max_count = _mosaic_image(path, raw)
        extras = (raw.sizes, raw.black_level_per_channel, raw.white_level)
        if mode == "mosaic":
            # the counts are a view into LibRaw's buffer: the view keeps the handle alive
            # (no copy), and the handle is never closed while the image lives
            return attach_info(image, info, *extras, path)
        if abs(raw.sizes.pixel_aspect - 1.0) > 1e-3:  # from the header, before the demosaic
            raise DecodeError(f"{path}: the pixels are not square (aspect "
                              f"{raw.sizes.pixel_aspect:.4g}): {mode} mode would stretch the frame; "
                              "use --mode mosaic")
        params = dict(gamma=(1, 1), no_auto_bright=True, output_bps=16, user_wb=[1.0] * 4,
                      output_color=rawpy.ColorSpace.raw, adjust_maximum_thr=0.0, user_flip=0,
                      highlight_mode=rawpy.HighlightMode.Clip, half_size=(mode == "half"))
        shape = image.shape
        # clipped raw samples, before postprocess reuses the buffer; none when the max is below
        raw_sat = image.saturated.copy() if max_count >= sat_tile.min() else None
        try:
            rgb = raw.postprocess(**params)
        except rawpy.LibRawError as exc:
            raise _rawpy_error(path, exc) from None
    except BaseException:
        raw.close()
        raise
    raw.close()
    meta, fmt = image.metadata, image.source_format
    h2, w2 = (shape[0] + 1) // 2, (shape[1] + 1) // 2
    scale = 2 if mode == "half" else 1
    if raw_sat is None:  # nothing clipped: no full-frame mask to build
        sat = np.zeros((h2, w2) if mode == "half" else shape, bool)
    elif mode == "half":
        pad = np.zeros((2 * h2, 2 * w2), bool)
        pad[: shape[0], : shape[1]] = raw_sat
        sat = pad.reshape(h2, 2, w2, 2).any(axis=(1, 3))
    else:
        from scipy import ndimage  # lazy: rgb mode with clipping only (0.1 s to import)
        # demosaicing spreads a clipped sample over its 3x3 neighbourhood
        sat = ndimage.binary_dilation(raw_sat, np.ones((3, 3), bool))
    if rgb.shape[:2] != sat.shape:
        raise DecodeError(
            f"{path}: LibRaw's {mode} output is {rgb.shape[1]}x{rgb.shape[0]}, not the sensor "
            f"frame {sat.shape[1]}x{sat.shape[0]} (non-square pixels or a rotated sensor); "
            "use --mode mosaic")
    lum, values_band = _single_channel(rgb, np.float32(1.0 / 65535), band, meta)
    if rgb.max() == 65535:
        sat |= (rgb == 65535).any(axis=-1)
    return attach_info(LinearImage.from_values(
        lum, saturated=sat, path=path, source_format=fmt, mode=mode, scale=scale, frame_shape=shape,
        metadata=meta, values_band=values_band, rgb_preview=_rgb_preview(rgb, 1.0 / 65535)),
        info, *extras, path)


def _single_channel(rgb, scale, band, meta):
    """One float32 value per pixel of (M, N, 3) RGB data for `band`, and the Band it is."""
    weights, source, m, fallback = rgb_weights(band, meta)
    if weights == (0.25, 0.5, 0.25):
        # v0.1's mix, computed as it was: (R + 2G + B) / 4
        rgb32 = rgb.astype(np.float32, copy=False)
        lum = (rgb32[..., 0] + 2.0 * rgb32[..., 1] + rgb32[..., 2]) * (scale * np.float32(0.25))
        lum = np.ascontiguousarray(lum, dtype=np.float32)
    else:
        lum = _weighted_sum(rgb, [(k, np.float32(w)) for k, w in enumerate(weights) if w], scale)
    return lum, Band(band, (1.0,), source, m, fallback)


def _weighted_sum(rgb, weights, scale, rows=16):
    """float32 sum of w * channel over (k, w), times `scale`, a few rows at a time.

    The same float32 operations in the same order as one whole-array expression,
    4x faster: the rows stay in the cache between the operations.
    """
    out = np.empty(rgb.shape[:2], np.float32)
    tmp = np.empty((rows, rgb.shape[1]), np.float32)
    if not weights:
        out.fill(0.0)
        return out
    for i in range(0, rgb.shape[0], rows):
        block = rgb[i:i + rows].astype(np.float32, copy=False)
        o, t = out[i:i + rows], tmp[:min(rows, rgb.shape[0] - i)]
        np.multiply(block[..., weights[0][0]], weights[0][1], out=o)
        for k, w in weights[1:]:
            np.multiply(block[..., k], w, out=t)
            o += t
        o *= scale
    return out


def _rgb_preview(rgb, scale, block=8):
    """(m, n, 3) float32 block means of RGB data, for the colour checks (1/64 of the pixels)."""
    h, w = rgb.shape[0] // block, rgb.shape[1] // block
    part = rgb[: h * block, : w * block]
    if not np.issubdtype(part.dtype, np.integer):
        return (part.astype(np.float32, copy=False).reshape(h, block, w, block, 3)
                .mean(axis=(1, 3), dtype=np.float64) * float(scale)).astype(np.float32)
    # integer counts: integer sums, 5x faster than a float mean over two strided axes, and
    # the same numbers (both sums are exact, then the same division and scaling)
    rows = part.reshape(h, block, w * block, 3).sum(axis=1, dtype=np.uint64)
    sums = rows.reshape(h, w, block, 3).sum(axis=2, dtype=np.uint64)
    return (sums / float(block * block) * float(scale)).astype(np.float32)


def _mosaic_image(path, raw):
    """The RAW's visible mosaic as a LinearImage holding LibRaw's buffer, its clip levels and
    its largest count."""
    import rawpy  # lazy, as in _load_raw

    try:
        counts = raw.raw_image_visible
    except rawpy.LibRawError as exc:
        raise _rawpy_error(path, exc) from None
    if counts is None or counts.size == 0:
        raise DecodeError(f"{path}: the RAW file holds an empty image")
    if raw.raw_type != rawpy.RawType.Flat or raw.raw_pattern is None:
        raise UnsupportedFormatError(
            f"{path}: not a single-plane CFA RAW (raw type {raw.raw_type.name}); "
            "Foveon/sRAW/linear-DNG files are not supported, export a CFA DNG or EXR")
    pattern = np.array(raw.raw_pattern, dtype=np.uint8)
    black = np.asarray(raw.black_level_per_channel, dtype=np.float32)
    if pattern.size == 0 or int(pattern.max()) >= black.size or pattern.shape[0] != pattern.shape[1]:
        raise DecodeError(f"{path}: the file's CFA pattern {pattern.ravel().tolist()} names "
                          f"colours it does not have ({black.size}); the file is corrupt")
    white = float(raw.white_level)
    linear_max = raw.camera_white_level_per_channel
    sat_levels = np.full(black.shape, white, np.float32)
    if linear_max is not None:
        lm = np.asarray(linear_max, dtype=np.float32)
        sat_levels = np.where((lm > black) & (lm < white), lm, sat_levels)
    sat_tile = sat_levels[pattern]
    counts.flags.writeable = False
    hi = int(counts.max())
    # every pixel clipped: the minimum is only needed when the maximum clips
    if hi >= sat_tile.min() and int(counts.min()) >= int(sat_tile.min()):
        raise DecodeError(f"{path}: every pixel is saturated (at the white level "
                          f"{white:g}); the photo is overexposed, use a shorter exposure")
    desc = raw.color_desc.decode("ascii", "replace")
    fmt = "dng" if path.lower().endswith(".dng") else "raw"
    try:
        image = LinearImage.from_mosaic(
            counts, pattern, black_level=black[pattern], white_level=white,
            saturation_level=sat_tile, channel_names=tuple(_channel_names(desc, black.size)),
            path=path, source_format=fmt, metadata=_raw_metadata(path, raw), max_count=hi)
    except DecodeError as exc:
        raise DecodeError(f"{path}: {exc}") from None
    return image, sat_tile, hi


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
        exposure_time_s=positive(other.shutter_speed),
        f_number=positive(other.aperture),
        iso=positive(other.iso_speed),
        capture_time=capture,
        flip=int(raw.sizes.flip),
    )
    exif = tiff_metadata(path)
    if not any(k in exif for k in ("make", "capture_time", "gps_latitude_deg")):
        exif = {**exif, **exiv2_metadata(path)}  # not TIFF-structured (CR3, RAF, ...): exiv2
    for key, value in exif.items():
        if meta.get(key) is None:
            meta[key] = value
    if meta.get("xyz_to_camera") is None:
        table = np.asarray(raw.rgb_xyz_matrix, dtype=float)[:3]
        if table.shape == (3, 3) and np.all(np.isfinite(table)) and np.any(table):
            meta["xyz_to_camera"] = matrix_tuple(table)
            meta["color_matrix_source"] = "LibRaw's colour table for this camera"
    return Metadata(**meta)


# ============================================================ OpenImageIO
def _srgb_to_linear(v):
    """Inverse sRGB transfer function (IEC 61966-2-1), v in [0, 1]."""
    v = np.asarray(v, dtype=np.float32)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4).astype(np.float32)


def _load_oiio(path, mode, assume_linear, assume_srgb, band="luminance"):
    import OpenImageIO as oiio  # lazy: RAW photos need no OpenImageIO

    if mode not in (None, "rgb"):
        raise DecodeError(f"{path}: mode {mode!r} needs a camera RAW or DNG; this file is "
                          "already demosaiced, omit --mode")
    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = " ".join((oiio.geterror() or "unknown error").split())[:300]  # one line
        ext = os.path.splitext(path)[1].lower()
        if ext in OIIO_EXTENSIONS:
            raise DecodeError(f"{path}: cannot open the image ({msg.strip()}); is it corrupt?")
        raise UnsupportedFormatError(f"{path}: OpenImageIO cannot read it ({msg.strip()})")
    try:
        spec = inp.spec()
        _check_pixel_budget(path, spec.width, spec.height, max(spec.nchannels, 1))
        fmt_name = inp.format_name().lower()
        pixels = inp.read_image(format="float")
        if pixels is None or inp.has_error:  # (a truncated JPEG reads as grey, with an error)
            msg = " ".join(((inp.geterror() if inp.has_error else "") or oiio.geterror()).split())
            raise DecodeError(f"{path}: cannot read all the pixels ({msg[:300]}); the file is "
                              "probably truncated or corrupt")
        primaries, primaries_source = oiio_primaries_matrix(spec.getattribute("chromaticities"))
        base = str(spec.format)
        meta = Metadata(
            exposure_time_s=positive(spec.getattribute("ExposureTime")),
            f_number=positive(spec.getattribute("FNumber")),
            iso=positive(spec.getattribute("Exif:PhotographicSensitivity")
                          or spec.getattribute("Exif:ISOSpeedRatings")),
            capture_time=_oiio_time(spec.getattribute("DateTime")),
            make=spec.getattribute("Make") or None,
            model=spec.getattribute("Model") or None,
            xyz_to_camera=primaries, color_matrix_source=primaries_source,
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
    integer = not is_float
    pixels, approximate = _linearise(path, pixels, fmt, base, integer, assume_linear,
                                     assume_srgb)
    chans = pixels.shape[-1]
    color = pixels[..., :3] if chans >= 3 else pixels[..., :1]
    invalid = None
    if integer:
        sat = (color >= 1.0).any(axis=-1)
    else:
        # +inf overflowed (saturated); NaN and -inf hold no value at all
        sat = np.isposinf(color).any(axis=-1)
        # NaN, -inf and finite values no linear image holds (their sums overflow)
        huge = np.abs(color) > LARGEST_VALUE
        invalid = (np.isnan(color) | np.isneginf(color) | (huge & np.isfinite(color))).any(axis=-1)
        color = np.where(np.isfinite(color) & ~huge, color, np.float32(0.0))
    preview = None
    if color.shape[-1] == 3:
        lum, values_band = _single_channel(color, np.float32(1.0), band, meta)
        preview = _rgb_preview(color, 1.0)
    else:
        lum = np.ascontiguousarray(color[..., 0], dtype=np.float32)
        values_band = Band(band, (1.0,), "a single-channel image", None, False)
    if invalid is not None:
        invalid |= _impossibly_negative(lum, invalid | sat)
    if invalid is not None and np.all(invalid | sat):
        raise DecodeError(f"{path}: no pixel holds a usable value (all NaN, infinite or "
                          "negative): the file is corrupt or was exported wrongly")
    if np.all(sat):
        raise DecodeError(f"{path}: every pixel is saturated; the photo is overexposed")
    linearity = (Linearity.LINEAR if is_float else
                 Linearity.APPROXIMATE if approximate else Linearity.ASSUMED)
    return LinearImage.from_values(lum, saturated=sat, path=path, source_format=fmt,
                                   linearity=linearity, metadata=meta, values_band=values_band,
                                   rgb_preview=preview, invalid=invalid,
                                   value_step=_code_step(base) if integer and not approximate else None)


def _code_step(base):
    """One code value of integer pixel data, normalised to 1 = full scale."""
    bits = {"uint8": 8, "int8": 7, "uint16": 16, "int16": 15, "uint32": 32, "int32": 31}.get(base, 8)
    return 1.0 / (2 ** bits - 1)


#: Values beyond this (1.0 = the file's white) are no light a camera or renderer records (50
#: stops above white; float32 sums of them overflow): no value, left out, counted, flagged.
LARGEST_VALUE = np.float32(1e15)

#: Pixels more than this many noise standard deviations below zero are impossible in a
#: linear image (noise straddles zero only near the black level): left out, counted, flagged.
NEGATIVE_SIGMAS = 5.0


def _impossibly_negative(values, excluded):
    """Pixels below -NEGATIVE_SIGMAS noise sd: noise from horizontal neighbour differences."""
    v = values[::4]  # every 4th row is plenty for one robust number
    ok = ~excluded[::4]
    d = (v[:, 1:] - v[:, :-1])[ok[:, 1:] & ok[:, :-1]]
    if d.size < 16:
        return np.zeros(values.shape, bool)
    sigma = MAD_TO_SD * float(median(np.abs(d - median(d)))) / math.sqrt(2.0)
    return values < -NEGATIVE_SIGMAS * max(sigma, 1e-12)


def _linearise(path, pixels, fmt, base, integer, assume_linear, assume_srgb):
    """Refuse display-encoded or integer data unless told how to read them; (pixels, approx)."""
    display = fmt in _DISPLAY_FORMATS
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
    return pixels, approximate


def _oiio_time(value):
    if not value:
        return None
    try:
        return _dt.datetime.strptime(str(value)[:19], "%Y:%m:%d %H:%M:%S").isoformat()
    except ValueError:
        return None


def read_mask(path):
    """A mask image (any format OpenImageIO reads) as a bool array: nonzero pixels are True."""
    import OpenImageIO as oiio  # lazy: only mask files and non-RAW photos need it

    inp = oiio.ImageInput.open(path)
    if inp is None:
        msg = " ".join((oiio.geterror() or "unknown error").split())[:300]
        raise DecodeError(f"{path}: cannot read the mask image ({msg})")
    try:
        spec = inp.spec()
        _check_pixel_budget(path, spec.width, spec.height, max(spec.nchannels, 1))
        pix = inp.read_image(format="float")
    finally:
        inp.close()
    if pix is None:
        raise DecodeError(f"{path}: cannot read the mask pixels")
    pix = np.asarray(pix)
    return pix.reshape(pix.shape[0], pix.shape[1], -1)[..., 0] > 0.5
