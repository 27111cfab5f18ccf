"""Photo metadata from every RAW format through one reader: python-exiv2.

LibRaw (rawpy) stays the pixel decoder. exiv2 reads EXIF, maker notes and XMP from
CR2, CR3, NEF, ARW, RAF, ORF, RW2, PEF, DNG, KDC and TIFF, and writes them into
DNG/TIFF in place (so synthetic DNGs can carry GPS, time and lens tags).
:func:`read_metadata` returns plain values under :class:`estimator.io.image.Metadata`'s
names where they overlap, plus the lens fields; absent or unparsable fields are
None, a file exiv2 cannot open gives ``{}``; ``sources`` names each value's tag.

Tags read (first present wins)
------------------------------
capture_time
    Exif.Photo.DateTimeOriginal, Exif.Image.DateTimeOriginal (TIFF/EP),
    Exif.Photo.DateTimeDigitized, Xmp.exif.DateTimeOriginal,
    Xmp.photoshop.DateCreated, Exif.Image.DateTime (last resort: the file's
    change time, which cameras set to the capture time).
utc_offset
    The offset tag paired with the time tag used (OffsetTimeOriginal,
    OffsetTimeDigitized, OffsetTime), any of them, an offset inside an XMP
    time, then the camera's own time-zone setting in the maker note:
    Exif.CanonTi.TimeZone + Exif.CanonTi.DaylightSavings (minutes) and
    Exif.NikonWt.Timezone + Exif.NikonWt.DaylightSavings (the maker-note
    offsets are read as exiv2 documents them; not yet checked on real files).
gps_*
    Exif.GPSInfo.GPSLatitude/GPSLatitudeRef (S negative),
    GPSLongitude/GPSLongitudeRef (W negative), GPSAltitude/GPSAltitudeRef
    (1 = below sea level, negative); gps_time_utc from GPSDateStamp +
    GPSTimeStamp (UTC by definition).
focus_distance_m
    Exif.Photo.SubjectDistance, Exif.Image.SubjectDistance (0 = unknown,
    0xFFFFFFFF = infinity), Exif.NikonLd4.FocusDistance2
    (0.01 * 10^(v/256/40) m), Exif.NikonLd2/Ld3/Ld4.FocusDistance
    (0.01 * 10^(v/40) m), Exif.CanonFi.FocusDistanceUpper/Lower (v/100 m;
    their midpoint, or the lower bound when the upper is infinite). Not read:
    Canon ShotInfo SubjectDistance (its unit changes between models), Olympus,
    Sony, Fujifilm, Panasonic and Pentax focus data.

The other fields: see :data:`_KEYS` and :func:`_lens_model`.
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from fractions import Fraction

__all__ = ["read_metadata", "write_metadata", "FIELDS", "WRITABLE"]

#: The fields :func:`read_metadata` returns (besides ``sources``).
FIELDS = ("capture_time", "utc_offset", "gps_latitude_deg", "gps_longitude_deg",
          "gps_altitude_m", "gps_time_utc", "make", "model", "lens_make", "lens_model",
          "focal_length_mm", "focal_length_35mm_mm", "f_number", "focus_distance_m",
          "orientation", "exposure_time_s", "iso")

#: Tag lists of the simple fields, first present wins.
_KEYS = {
    "make": ("Exif.Image.Make", "Exif.PanasonicRaw.Make"),
    "model": ("Exif.Image.Model", "Exif.PanasonicRaw.Model"),
    "lens_make": ("Exif.Photo.LensMake",),
    "focal_length_mm": ("Exif.Photo.FocalLength", "Exif.Image.FocalLength"),
    "focal_length_35mm_mm": ("Exif.Photo.FocalLengthIn35mmFilm",),
    "f_number": ("Exif.Photo.FNumber", "Exif.Image.FNumber"),
    "aperture_value": ("Exif.Photo.ApertureValue", "Exif.Image.ApertureValue"),
    "exposure_time_s": ("Exif.Photo.ExposureTime", "Exif.Image.ExposureTime"),
    "shutter_speed_value": ("Exif.Photo.ShutterSpeedValue", "Exif.Image.ShutterSpeedValue"),
    "iso": ("Exif.Photo.ISOSpeedRatings", "Exif.Image.ISOSpeedRatings",
            "Exif.Photo.RecommendedExposureIndex", "Exif.Photo.StandardOutputSensitivity",
            "Exif.Photo.ISOSpeed", "Exif.CanonSi.ISOSpeed", "Exif.Nikon3.ISOSpeed",
            "Exif.Pentax.ISO", "Exif.Olympus.ISOSpeed"),
    "orientation": ("Exif.Image.Orientation",),
}
#: Lens name tags holding text as written by the camera.
_LENS_TEXT = ("Exif.Photo.LensModel", "Exif.Canon.LensModel", "Exif.OlympusEq.LensModel",
              "Exif.Panasonic.LensType")
#: Lens ID tags whose exiv2 interpretation (``print``) is the lens name.
_LENS_ID = ("Exif.CanonCs.LensType", "Exif.NikonLd4.LensID", "Exif.NikonLd4.LensIDNumber",
            "Exif.NikonLd3.LensIDNumber", "Exif.NikonLd2.LensIDNumber",
            "Exif.NikonLd1.LensIDNumber", "Exif.Pentax.LensType", "Exif.PentaxDng.LensType",
            "Exif.Sony2.LensID", "Exif.Sony1.LensID", "Exif.Minolta.LensID",
            "Exif.Samsung2.LensType")
_TIMES = (("Exif.Photo.DateTimeOriginal", "Exif.Photo.OffsetTimeOriginal"),
          ("Exif.Image.DateTimeOriginal", "Exif.Photo.OffsetTimeOriginal"),
          ("Exif.Photo.DateTimeDigitized", "Exif.Photo.OffsetTimeDigitized"),
          ("Xmp.exif.DateTimeOriginal", None),
          ("Xmp.photoshop.DateCreated", None),
          ("Exif.Image.DateTime", "Exif.Photo.OffsetTime"))
_OFFSET_KEYS = ("Exif.Photo.OffsetTimeOriginal", "Exif.Photo.OffsetTime",
                "Exif.Photo.OffsetTimeDigitized")
_NOT_A_LENS = re.compile(r"^(?:[-\s.]*|\(?[\d\s]+\)?|unknown.*|n/?a|none|0(?:\.0)? ?mm.*)$",
                         re.IGNORECASE)
_OFFSET = re.compile(r"^([+-])(\d{1,2}):?(\d{2})$")


def _exiv2():
    try:
        import exiv2  # lazy: optional extra, only metadata reading and writing need it
    except ImportError:
        raise ImportError('reading and writing photo metadata needs python-exiv2: '
                          'pip install "sunangle[lenses]"') from None
    return exiv2


# ------------------------------------------------------------------ reading
def read_metadata(path):
    """Capture time, offset, GPS, camera, lens and exposure of a photo, as plain values.

    Parameters
    ----------
    path : str or os.PathLike
        Any file exiv2 reads (camera RAW of every common make, DNG, TIFF, JPEG).

    Returns
    -------
    dict
        Keys :data:`FIELDS` and ``sources``:

        - ``capture_time`` : str, ISO 8601 local camera time, no zone ('2026-06-21T12:00:00');
        - ``utc_offset`` : str, '+HH:MM' / '-HH:MM';
        - ``gps_latitude_deg``, ``gps_longitude_deg`` : float, north and east positive [deg];
        - ``gps_altitude_m`` : float, negative below sea level [m];
        - ``gps_time_utc`` : str, ISO 8601 UTC time from the GPS receiver;
        - ``make``, ``model``, ``lens_make``, ``lens_model`` : str;
        - ``focal_length_mm``, ``focal_length_35mm_mm`` : float [mm];
        - ``f_number`` : float; ``focus_distance_m`` : float, ``inf`` at infinity [m];
        - ``orientation`` : int, EXIF 1..8; ``exposure_time_s`` : float [s]; ``iso`` : float;
        - ``sources`` : dict field -> the tag the value came from.

        Fields the file does not hold, or holds in a form that does not parse, are None.
        ``{}`` when exiv2 cannot open the file (missing, not an image, corrupt header).
        ImportError when python-exiv2 is not installed.
    """
    exiv2 = _exiv2()
    try:
        image = exiv2.ImageFactory.open(str(path))
        image.readMetadata()
        exif, xmp = image.exifData(), image.xmpData()
    except Exception:  # noqa: BLE001 - exiv2 raises Exiv2Error, OSError, UnicodeError ...
        return {}
    tags = _Tags(exiv2, exif, xmp)
    out, sources = {}, {}
    for name, reader in _READERS.items():
        try:
            result = reader(tags)
        except Exception:  # noqa: BLE001 - one bad tag never costs the other fields
            result = (None, None)
        # a reader gives (value, tag) or, for several fields, {field: (value, tag)}
        for field_name, (value, source) in (result.items() if isinstance(result, dict)
                                            else [(name, result)]):
            out[field_name] = value
            if value is not None:
                sources[field_name] = source
    out = {k: out.get(k) for k in FIELDS}
    out["sources"] = sources
    return out


class _Tags:
    """Safe look-ups in exiv2's EXIF and XMP containers (None for absent or invalid keys)."""

    def __init__(self, exiv2, exif, xmp):
        self.exiv2, self.exif, self.xmp = exiv2, exif, xmp

    def datum(self, key):
        try:
            if key.startswith("Xmp."):
                it = self.xmp.findKey(self.exiv2.XmpKey(key))
                return None if it == self.xmp.end() else it
            it = self.exif.findKey(self.exiv2.ExifKey(key))
            return None if it == self.exif.end() else it
        except Exception:  # noqa: BLE001 - a key this exiv2 does not know
            return None

    def text(self, key):
        d = self.datum(key)
        if d is None:
            return None
        s = d.toString().replace("\x00", " ").strip()
        return s or None

    def printed(self, key):
        """exiv2's interpretation of a tag (maker-note lens IDs print as lens names)."""
        d = self.datum(key)
        if d is None:
            return None
        s = d.print(self.exif).strip()
        return s or None

    def numbers(self, key):
        """All components of a numeric tag as floats (rationals divided; 0/0 is NaN)."""
        d = self.datum(key)
        if d is None:
            return None
        vals = []
        for i in range(d.count()):
            if "Rational" in d.typeName():
                num, den = d.toRational(i)
                vals.append(num / den if den else math.nan)
            else:
                vals.append(float(d.toInt64(i)) if hasattr(d, "toInt64") else d.toFloat(i))
        return vals

    def first(self, keys, convert):
        """The first of `keys` whose value `convert` accepts (not None): (value, key)."""
        for key in keys:
            try:
                v = convert(self, key)
            except Exception:  # noqa: BLE001 - try the next tag
                v = None
            if v is not None:
                return v, key
        return None, None


def _positive_number(tags, key):
    vals = tags.numbers(key)
    if not vals:
        return None
    v = vals[-1] if len(vals) == 2 and vals[0] == 0 else vals[0]  # Nikon3.ISOSpeed: (0, iso)
    return float(v) if math.isfinite(v) and v > 0 else None


def _clean_text(tags, key):
    s = tags.text(key)
    return None if s is None or _NOT_A_LENS.match(s) else s


def _simple(name, convert=_positive_number):
    return lambda tags: tags.first(_KEYS[name], convert)


def _orientation(tags):
    v, key = tags.first(_KEYS["orientation"], _positive_number)
    return (int(v), key) if v is not None and 1 <= v <= 8 else (None, None)


def _f_number(tags):
    v, key = tags.first(_KEYS["f_number"], _positive_number)
    if v is not None:
        return v, key
    av, key = tags.first(_KEYS["aperture_value"], lambda t, k: (t.numbers(k) or [None])[0])
    if av is None or not math.isfinite(av):
        return None, None
    return round(2.0 ** (av / 2.0), 2), key + " (APEX)"


def _exposure_time(tags):
    v, key = tags.first(_KEYS["exposure_time_s"], _positive_number)
    if v is not None:
        return v, key
    tv, key = tags.first(_KEYS["shutter_speed_value"], lambda t, k: (t.numbers(k) or [None])[0])
    if tv is None or not math.isfinite(tv):
        return None, None
    return 2.0 ** (-tv), key + " (APEX)"


def _lens_model(tags):
    """Lens name: text tags first, then exiv2's name for maker-note lens IDs, then XMP."""
    v, key = tags.first(_LENS_TEXT, _clean_text)
    if v is not None:
        return v, key

    def printed(t, k):
        s = t.printed(k)
        return None if s is None or _NOT_A_LENS.match(s) else s

    v, key = tags.first(_LENS_ID, printed)
    if v is not None:
        return v, key
    return tags.first(("Xmp.aux.Lens", "Xmp.exifEX.LensModel"), _clean_text)


def _lens_make(tags):
    return tags.first(_KEYS["lens_make"] + ("Xmp.exifEX.LensMake",), _clean_text)


def _parse_time(text):
    """EXIF 'YYYY:MM:DD HH:MM:SS' or XMP ISO 8601 -> (naive ISO string, offset or None)."""
    t = text.strip()
    m = re.match(r"^(\d{4})[:-](\d{2})[:-](\d{2})[ T](\d{2}):(\d{2})(?::(\d{2}))?(\.\d+)?"
                 r"\s*(Z|[+-]\d{2}:?\d{2})?$", t)
    if not m:
        return None, None
    y, mo, d, hh, mm, ss = (int(g or 0) for g in m.groups()[:6])
    naive = _dt.datetime(y, mo, d, hh, mm, ss)  # raises on 0000:00:00 and other nonsense
    off = m.group(8)
    return naive.isoformat(), (None if off is None else _normalise_offset(off))


def _normalise_offset(text):
    t = str(text).strip().replace("\x00", "")
    if t.upper() in ("Z", "UTC", "GMT"):
        return "+00:00"
    m = _OFFSET.match(t)
    if not m:
        return None
    hours, minutes = int(m.group(2)), int(m.group(3))
    if hours > 14 or minutes >= 60:
        return None
    return f"{m.group(1)}{hours:02d}:{minutes:02d}"


def _capture_time(tags):
    """capture_time and utc_offset: the offset paired with the time tag wins."""
    for key, offset_key in _TIMES:
        s = tags.text(key)
        if s is None:
            continue
        try:
            iso, inline = _parse_time(s)
        except ValueError:
            iso, inline = None, None
        if iso is None:
            continue
        offset, okey = inline, key if inline else None
        if offset is None:
            order = ((offset_key,) if offset_key else ()) + _OFFSET_KEYS
            offset, okey = tags.first(order, lambda t, k: _normalise_offset(t.text(k) or ""))
        if offset is None:
            offset, okey = _maker_offset(tags)
        return {"capture_time": (iso, key), "utc_offset": (offset, okey)}
    return {"capture_time": (None, None), "utc_offset": (None, None)}


def _maker_offset(tags):
    """The camera's time-zone setting from Canon or Nikon maker notes: ('+HH:MM', tags)."""
    for zone, dst, dst_minutes in (("Exif.CanonTi.TimeZone", "Exif.CanonTi.DaylightSavings", 1),
                                   ("Exif.NikonWt.Timezone", "Exif.NikonWt.DaylightSavings", 60)):
        z = tags.numbers(zone)
        if not z:
            continue
        minutes = int(z[0]) + int((tags.numbers(dst) or [0])[0]) * dst_minutes
        if abs(minutes) > 14 * 60:
            continue
        sign = "-" if minutes < 0 else "+"
        h, m = divmod(abs(minutes), 60)
        return f"{sign}{h:02d}:{m:02d}", f"{zone} + {dst} (camera time-zone setting)"
    return None, None


def _dms(tags, key):
    vals = tags.numbers(key)
    if not vals or not all(math.isfinite(v) for v in vals):
        return None
    deg = vals[0] + (vals[1] / 60.0 if len(vals) > 1 else 0.0) + (
        vals[2] / 3600.0 if len(vals) > 2 else 0.0)
    return deg


def _gps(tags):
    out = {"gps_latitude_deg": (None, None), "gps_longitude_deg": (None, None),
           "gps_altitude_m": (None, None)}
    lat, lon = _dms(tags, "Exif.GPSInfo.GPSLatitude"), _dms(tags, "Exif.GPSInfo.GPSLongitude")
    if lat is not None and lat <= 90:
        ref = (tags.text("Exif.GPSInfo.GPSLatitudeRef") or "N").upper()[:1]
        out["gps_latitude_deg"] = (-lat if ref == "S" else lat,
                                   "Exif.GPSInfo.GPSLatitude + GPSLatitudeRef")
    if lon is not None and lon <= 180:
        ref = (tags.text("Exif.GPSInfo.GPSLongitudeRef") or "E").upper()[:1]
        out["gps_longitude_deg"] = (-lon if ref == "W" else lon,
                                    "Exif.GPSInfo.GPSLongitude + GPSLongitudeRef")
    alt = tags.numbers("Exif.GPSInfo.GPSAltitude")
    if alt and math.isfinite(alt[0]):
        ref = tags.numbers("Exif.GPSInfo.GPSAltitudeRef") or [0]
        out["gps_altitude_m"] = (-alt[0] if int(ref[0]) == 1 else alt[0],
                                 "Exif.GPSInfo.GPSAltitude + GPSAltitudeRef")
    return out


def _gps_time(tags):
    date = tags.text("Exif.GPSInfo.GPSDateStamp")
    hms = tags.numbers("Exif.GPSInfo.GPSTimeStamp")
    if not date or not hms or len(hms) != 3:
        return None, None
    y, mo, d = (int(p) for p in re.split(r"[:-]", date.strip())[:3])
    h, m, s = hms
    t = _dt.datetime(y, mo, d) + _dt.timedelta(hours=h, minutes=m, seconds=s)
    return t.isoformat(), "Exif.GPSInfo.GPSDateStamp + GPSTimeStamp"


def _nikon_distance(tags, key):
    vals = tags.numbers(key)
    if not vals or vals[0] <= 0:
        return None
    v = vals[0] / 256.0 if key.endswith("FocusDistance2") else vals[0]
    return 0.01 * 10.0 ** (v / 40.0)


def _exif_distance(tags, key):
    d = tags.datum(key)
    if d is None or d.count() < 1:
        return None
    num, den = d.toRational(0)
    if num in (0xFFFFFFFF, -1):  # EXIF: 0xFFFFFFFF is infinity
        return math.inf
    v = num / den if den else math.nan
    return v if math.isfinite(v) and v > 0 else None  # 0 means unknown


def _focus_distance(tags):
    v, key = tags.first(("Exif.Photo.SubjectDistance", "Exif.Image.SubjectDistance"),
                        _exif_distance)
    if v is not None:
        return v, key
    v, key = tags.first(("Exif.NikonLd4.FocusDistance2", "Exif.NikonLd4.FocusDistance",
                         "Exif.NikonLd3.FocusDistance", "Exif.NikonLd2.FocusDistance"),
                        _nikon_distance)
    if v is not None:
        return v, key
    up = tags.numbers("Exif.CanonFi.FocusDistanceUpper")
    lo = tags.numbers("Exif.CanonFi.FocusDistanceLower")
    if up and lo and lo[0] > 0:
        upper, lower = up[0] / 100.0, lo[0] / 100.0
        if up[0] >= 65535 or up[0] < 0:  # the far limit at infinity: the near limit it is
            return lower, "Exif.CanonFi.FocusDistanceLower"
        return 0.5 * (upper + lower), "Exif.CanonFi.FocusDistanceUpper/Lower (midpoint)"
    return None, None


_READERS = {
    "capture_time": _capture_time,
    "gps": _gps,
    "gps_time_utc": _gps_time,
    "make": _simple("make", _Tags.text),
    "model": _simple("model", _Tags.text),
    "lens_make": _lens_make,
    "lens_model": _lens_model,
    "focal_length_mm": _simple("focal_length_mm"),
    "focal_length_35mm_mm": _simple("focal_length_35mm_mm"),
    "f_number": _f_number,
    "focus_distance_m": _focus_distance,
    "orientation": _orientation,
    "exposure_time_s": _exposure_time,
    "iso": _simple("iso"),
}


# ------------------------------------------------------------------ writing
#: Fields :func:`write_metadata` writes, and the tags they go to.
WRITABLE = {
    "capture_time": ("Exif.Photo.DateTimeOriginal",),
    "utc_offset": ("Exif.Photo.OffsetTimeOriginal",),
    "gps_latitude_deg": ("Exif.GPSInfo.GPSLatitude", "Exif.GPSInfo.GPSLatitudeRef"),
    "gps_longitude_deg": ("Exif.GPSInfo.GPSLongitude", "Exif.GPSInfo.GPSLongitudeRef"),
    "gps_altitude_m": ("Exif.GPSInfo.GPSAltitude", "Exif.GPSInfo.GPSAltitudeRef"),
    "make": ("Exif.Image.Make",),
    "model": ("Exif.Image.Model",),
    "lens_make": ("Exif.Photo.LensMake",),
    "lens_model": ("Exif.Photo.LensModel",),
    "focal_length_mm": ("Exif.Photo.FocalLength",),
    "focal_length_35mm_mm": ("Exif.Photo.FocalLengthIn35mmFilm",),
    "f_number": ("Exif.Photo.FNumber",),
    "focus_distance_m": ("Exif.Photo.SubjectDistance",),
    "exposure_time_s": ("Exif.Photo.ExposureTime",),
    "iso": ("Exif.Photo.ISOSpeedRatings",),
}
#: TIFF/EP copies in IFD0 (pidng writes some there) kept equal to what is written.
_IFD0_COPIES = {"Exif.Photo.DateTimeOriginal": "Exif.Image.DateTimeOriginal",
                "Exif.Photo.FNumber": "Exif.Image.FNumber",
                "Exif.Photo.ExposureTime": "Exif.Image.ExposureTime",
                "Exif.Photo.FocalLength": "Exif.Image.FocalLength",
                "Exif.Photo.SubjectDistance": "Exif.Image.SubjectDistance",
                "Exif.Photo.ISOSpeedRatings": "Exif.Image.ISOSpeedRatings"}


_INF = "4294967295/1"


def _rational(x, den=100_000):
    f = Fraction(float(x)).limit_denominator(den)
    return f"{f.numerator}/{f.denominator}"


def _dms_text(deg):
    deg = abs(float(deg))
    d = int(deg)
    m = int((deg - d) * 60.0)
    s = (deg - d - m / 60.0) * 3600.0
    return f"{d}/1 {m}/1 {_rational(max(s, 0.0), 1_000_000)}"


def _exif_time(value):
    """ISO 8601 or EXIF text or datetime -> ('YYYY:MM:DD HH:MM:SS', offset or None)."""
    if isinstance(value, _dt.datetime):
        t = value
    else:
        t = _dt.datetime.fromisoformat(str(value).strip().replace(":", "-", 2)
                                       if re.match(r"^\d{4}:\d{2}:\d{2}", str(value).strip())
                                       else str(value).strip())
    off = None
    if t.utcoffset() is not None:
        minutes = int(t.utcoffset().total_seconds() // 60)
        sign = "-" if minutes < 0 else "+"
        off = f"{sign}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"
    return t.strftime("%Y:%m:%d %H:%M:%S"), off


def _tag_values(name, value):
    """{tag: text} to write for one field (value not None)."""
    keys = WRITABLE[name]
    if name == "capture_time":
        text, _ = _exif_time(value)
        return {keys[0]: text}
    if name == "utc_offset":
        off = _normalise_offset(value)
        if off is None:
            raise ValueError(f"utc_offset must look like +02:00 or -07:00, got {value!r}")
        return {keys[0]: off}
    if name in ("gps_latitude_deg", "gps_longitude_deg"):
        v, limit = float(value), 90.0 if name == "gps_latitude_deg" else 180.0
        if not -limit <= v <= limit:
            raise ValueError(f"{name} must be within +-{limit:g} deg, got {value!r}")
        ref = ("N", "S") if name == "gps_latitude_deg" else ("E", "W")
        return {keys[0]: _dms_text(v), keys[1]: ref[v < 0]}
    if name == "gps_altitude_m":
        v = float(value)
        return {keys[0]: _rational(abs(v), 1000), keys[1]: "1" if v < 0 else "0"}
    if name == "focus_distance_m":
        v = float(value)
        return {keys[0]: _INF if math.isinf(v) else _rational(v, 1000)}
    if name in ("focal_length_35mm_mm", "iso"):
        return {keys[0]: str(int(round(float(value))))}
    if name in ("focal_length_mm", "f_number", "exposure_time_s"):
        if not float(value) > 0:
            raise ValueError(f"{name} must be positive, got {value!r}")
        return {keys[0]: _rational(value)}
    return {keys[0]: str(value)}


def write_metadata(path, values):
    """Write capture time, offset, GPS, camera and lens tags into a DNG or TIFF in place.

    Parameters
    ----------
    path : str or os.PathLike
        An existing file exiv2 can write (DNG, TIFF; also JPEG). Pixel data are
        not touched: a DNG decodes to the same raw counts afterwards.
    values : dict
        Field -> value, the names :func:`read_metadata` returns (:data:`WRITABLE`):
        ``capture_time`` (ISO 8601 text, EXIF text or datetime; a zone-aware
        time also writes its offset unless ``utc_offset`` is given),
        ``utc_offset`` ('+HH:MM'), ``gps_latitude_deg`` / ``gps_longitude_deg``
        (signed; S and W negative) [deg], ``gps_altitude_m`` (negative below sea
        level) [m], ``make``, ``model``, ``lens_make``, ``lens_model``,
        ``focal_length_mm`` [mm], ``focal_length_35mm_mm`` [mm], ``f_number``,
        ``focus_distance_m`` (``inf`` allowed) [m], ``exposure_time_s`` [s],
        ``iso``. A value of None removes the field's tags.

    Raises
    ------
    ValueError
        For an unknown field or a value out of range (nothing is written).
    OSError
        When exiv2 cannot open or write the file.
    ImportError
        When python-exiv2 is not installed.
    """
    unknown = sorted(set(values) - set(WRITABLE))
    if unknown:
        raise ValueError(f"write_metadata cannot write {', '.join(unknown)}; "
                         f"it writes {', '.join(WRITABLE)}")
    writes, removes = {}, []
    for name, value in values.items():
        if value is None:
            removes += list(WRITABLE[name])
            continue
        writes.update(_tag_values(name, value))
        if name == "capture_time" and "utc_offset" not in values:
            off = _exif_time(value)[1]
            if off is not None:
                writes[WRITABLE["utc_offset"][0]] = off
    if any(k.startswith("Exif.GPSInfo.") for k in writes):
        writes.setdefault("Exif.GPSInfo.GPSVersionID", "2 3 0 0")
        writes.setdefault("Exif.GPSInfo.GPSMapDatum", "WGS-84")
    _apply(path, writes, removes)


def _apply(path, writes, removes):
    exiv2 = _exiv2()
    try:
        image = exiv2.ImageFactory.open(str(path))
        image.readMetadata()
        exif = image.exifData()
        for key in removes + [_IFD0_COPIES[k] for k in removes if k in _IFD0_COPIES]:
            it = exif.findKey(exiv2.ExifKey(key))
            if it != exif.end():
                exif.erase(it)
        for key, text in writes.items():
            # exiv2 parses rationals as signed: EXIF's 0xFFFFFFFF (infinity) needs a value object
            exif[key] = exiv2.URationalValue([(0xFFFFFFFF, 1)]) if text == _INF else text
            copy = _IFD0_COPIES.get(key)
            if copy and exif.findKey(exiv2.ExifKey(copy)) != exif.end():
                exif[copy] = text
        image.writeMetadata()
    except exiv2.Exiv2Error as e:
        raise OSError(f"cannot write metadata into {path}: {e}") from None
