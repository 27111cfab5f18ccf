"""Metadata of RAW and image files beside the pixels: TIFF/EXIF/GPS tags, DNG colour matrices,
exiv2's fields, an RGB file's primaries (moved out of :mod:`estimator.io.decode`)."""

from __future__ import annotations

import datetime as _dt
import math
import struct

import numpy as np

from ..colour.spectral import interpolate_color_matrix, light_source_cct_k
from .tiff_tags import read_tiff_tags

__all__ = [
    "DAYLIGHT_CCT_K",
    "EXIV2_FIELDS",
    "exiv2_metadata",
    "matrix_tuple",
    "oiio_primaries_matrix",
    "positive",
    "tiff_metadata",
]


#: Scene temperature at which a DNG's two colour matrices are blended: D55, the
#: colour of sun plus sky on a lit patch (docs/daylight.md). [K]
DAYLIGHT_CCT_K = 5500.0


def matrix_tuple(m):
    return tuple(tuple(float(v) for v in row) for row in np.asarray(m, dtype=float))


#: A DNG ColorMatrix (XYZ -> camera, scaled so that white maps near 1) has entries of
#: order 1; one beyond this is a broken tag, not a camera.
MAX_MATRIX_ENTRY = 1e3


def _dng_color_matrix(tags):
    """(matrix, source) from DNG ColorMatrix1/2 tags, blended at daylight; (None, None) if absent."""
    mats, temps = [], []
    for k in (1, 2):
        raw_cm = tags.get(f"ColorMatrix{k}")
        if raw_cm is None:
            continue
        vals = [_rational(v) for v in _pairs(raw_cm)]
        if len(vals) != 9 or any(v is None or not math.isfinite(v) for v in vals):
            continue  # a 4-colour camera or a broken tag: no 3x3 matrix
        m = np.reshape(vals, (3, 3))
        if np.abs(m).max() > MAX_MATRIX_ENTRY or np.linalg.cond(m) > 1e8:
            continue  # broken: a luminance from it would be off by its scale or its rank
        mats.append(m)
        code = tags.get(f"CalibrationIlluminant{k}")
        temps.append(light_source_cct_k(code) if isinstance(code, int) else None)
    if not mats or not np.any(mats[0]):
        return None, None
    if len(mats) == 1:
        return matrix_tuple(mats[0]), "DNG ColorMatrix1"
    m = interpolate_color_matrix(mats[0], mats[1], temps[0], temps[1], DAYLIGHT_CCT_K)
    return matrix_tuple(m), f"DNG ColorMatrix1/2 blended at {DAYLIGHT_CCT_K:.0f} K"


def _pairs(values):
    """Rationals given flat (num, den, num, den, ...) or as pairs."""
    vals = list(values)
    if vals and not isinstance(vals[0], (tuple, list)):
        return [(vals[i], vals[i + 1]) for i in range(0, len(vals) - 1, 2)]
    return vals


def positive(value):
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


#: Metadata fields exiv2 fills in (estimator.io.exif) when LibRaw and the TIFF tags lack them.
EXIV2_FIELDS = ("capture_time", "utc_offset", "gps_latitude_deg", "gps_longitude_deg",
                "gps_altitude_m", "make", "model", "lens_make", "lens_model", "focal_length_mm",
                "focal_length_35mm_mm", "focus_distance_m", "f_number", "exposure_time_s", "iso")


def exiv2_metadata(path):
    """The :data:`EXIV2_FIELDS` exiv2 reads from any RAW format; {} without python-exiv2."""
    try:
        from .exif import read_metadata  # optional feature: files tiff_tags cannot read
        md = read_metadata(path)
    except ImportError:
        return {}
    return {k: md[k] for k in EXIV2_FIELDS if md.get(k) is not None}


def tiff_metadata(path):
    """Make, model, time, ISO, exposure and GPS from TIFF-based RAW files (best effort).

    LibRaw (through rawpy) exposes no make/model or GPS; tifffile reads the
    tags of TIFF-based RAW files (DNG, NEF, CR2, ARW, KDC, ...). Any failure
    means "no metadata", never an error.
    """
    tags = _first_ifd_tags(path)
    if tags is None:
        return {}
    exif = tags.get("ExifTag") or {}
    gps = tags.get("GPSTag") or {}
    if isinstance(exif, dict):
        tags = {**exif, **tags}
    out = {}
    out["xyz_to_camera"], out["color_matrix_source"] = _dng_color_matrix(tags)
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
        out["iso"] = positive(iso)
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


def _first_ifd_tags(path):
    """The first IFD's tags by name, None when the file has no readable TIFF structure.

    estimator.io.tiff_tags reads classic TIFF in well under a millisecond; tifffile
    (15 ms to import) reads what that does not, as it did before.
    """
    try:
        return read_tiff_tags(path)
    except (OSError, ValueError, struct.error):
        pass
    try:
        import tifffile  # lazy: BigTIFF, unusual headers or a structure tiff_tags refused

        with tifffile.TiffFile(path) as tif:
            for page in tif.pages[:1]:
                return {t.name: t.value for t in page.tags.values()}
        return {}
    except Exception:  # noqa: BLE001 - metadata is optional, any parser failure means none
        return None


def _dms(values):
    """Degrees from EXIF (deg, min, sec) rationals, given flat or as pairs."""
    vals = list(values)
    if len(vals) == 6:
        vals = [vals[0] / vals[1], vals[2] / vals[3], vals[4] / vals[5]]
    else:
        vals = [_rational(v) for v in vals]
    return vals[0] + vals[1] / 60.0 + vals[2] / 3600.0


#: CIE xy of the Rec. 709 / sRGB primaries and D65 white (ITU-R BT.709-6).
_REC709_XY = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)


def oiio_primaries_matrix(chromaticities):
    """(XYZ -> RGB, source) of an RGB space given as 8 CIE xy values (R, G, B, white).

    Rec. 709 when the file has none; (None, reason) when the file's values cannot be
    primaries (not 8 finite numbers, a y of 0, primaries on one line): the luminance
    then falls back to the channel mix, flagged ``no_colour_matrix``.
    """
    if not chromaticities:
        return oiio_primaries_matrix(_REC709_XY)[0], "Rec. 709 primaries (assumed: the file names none; the OpenEXR default)"
    try:
        xy = [float(v) for v in chromaticities]
    except (TypeError, ValueError):
        xy = []
    bad = "none: the file's chromaticities are not 8 finite CIE xy values"
    if len(xy) != 8 or not all(math.isfinite(v) for v in xy):
        return None, bad
    if min(abs(y) for y in xy[1::2]) < 1e-6 or xy[7] <= 0:
        return None, "none: the file's chromaticities have a y of 0 (a degenerate colour space)"
    prim = np.array([[x / y, 1.0, (1 - x - y) / y] for x, y in zip(xy[0:6:2], xy[1:6:2])]).T
    white = np.array([xy[6] / xy[7], 1.0, (1 - xy[6] - xy[7]) / xy[7]])
    if np.linalg.cond(prim) > 1e8:
        return None, "none: the file's chromaticities put the primaries on one line (degenerate)"
    scale = np.linalg.solve(prim, white)
    rgb_to_xyz = prim * scale[None, :]
    if not np.all(np.isfinite(rgb_to_xyz)) or np.linalg.cond(rgb_to_xyz) > 1e8:
        return None, "none: the file's chromaticities give a singular colour space"
    return matrix_tuple(np.linalg.inv(rgb_to_xyz)), "the file's chromaticities"
