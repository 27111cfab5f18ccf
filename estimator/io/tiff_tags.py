"""The few TIFF/EXIF/GPS tags the decoder uses, read from a classic TIFF structure.

DNG, NEF, CR2, ARW, KDC and other TIFF-based RAW files keep their make, model,
time, exposure, GPS and DNG colour matrices in the first IFD and its EXIF and
GPS sub-IFDs. Importing tifffile to read a dozen tags costs about 15 ms of a
24 MP measurement's ~100 ms above the decode, so the decoder reads them here
(TIFF 6.0 and EXIF 2.32 layouts) and uses tifffile only for what this does not
read (BigTIFF, unusual headers). Values come out as tifffile gives them: text
as ``str``, one number as ``int``, several as a tuple (``bytes`` for BYTE and
UNDEFINED), rationals as flat (numerator, denominator, ...) tuples.
"""

from __future__ import annotations

import struct

__all__ = ["read_tiff_tags", "open_classic_tiff", "NotClassicTiff", "TAG_NAMES"]

#: Tags of the first IFD, by number (names as tifffile spells them).
TAG_NAMES = {271: "Make", 272: "Model", 306: "DateTime", 34665: "ExifTag", 34853: "GPSTag",
             50721: "ColorMatrix1", 50722: "ColorMatrix2", 50778: "CalibrationIlluminant1",
             50779: "CalibrationIlluminant2",
             # EXIF tags, also found in the first IFD of some DNG writers
             33434: "ExposureTime", 33437: "FNumber", 34855: "ISOSpeedRatings",
             36867: "DateTimeOriginal", 36880: "OffsetTime", 36881: "OffsetTimeOriginal"}
GPS_NAMES = {0: "GPSVersionID", 1: "GPSLatitudeRef", 2: "GPSLatitude", 3: "GPSLongitudeRef",
             4: "GPSLongitude", 5: "GPSAltitudeRef", 6: "GPSAltitude"}

# TIFF field types: struct code and size of one value
_TYPES = {1: "B", 2: "s", 3: "H", 4: "I", 5: "II", 6: "b", 7: "B", 8: "h", 9: "i", 10: "ii",
          11: "f", 12: "d", 13: "I"}
_MAX_ENTRIES = 4096  # more in one IFD means a corrupt file


class NotClassicTiff(ValueError):
    """The file does not start with a classic (32-bit offset) TIFF header."""


def open_classic_tiff(f):
    """(IFD reader, offset of the first IFD) of an open binary file; NotClassicTiff if it is not one."""
    data = f.read(8)
    order = {b"II": "<", b"MM": ">"}.get(data[:2])
    if order is None or len(data) < 8 or struct.unpack(order + "H", data[2:4])[0] != 42:
        raise NotClassicTiff("not a classic TIFF header")
    return _IfdReader(f, order), struct.unpack(order + "I", data[4:8])[0]


def read_tiff_tags(path):
    """The first IFD's :data:`TAG_NAMES` tags, with ``ExifTag``/``GPSTag`` as dicts.

    Raises
    ------
    NotClassicTiff
        Not a classic TIFF header (BigTIFF, ORF/RW2 variants, CR3, RAF, ...).
    ValueError
        A truncated or inconsistent structure.
    """
    with open(path, "rb") as f:
        reader, first = open_classic_tiff(f)
        tags = reader.ifd(first, TAG_NAMES)
        for key, names in (("ExifTag", TAG_NAMES), ("GPSTag", GPS_NAMES)):
            if isinstance(tags.get(key), int):
                tags[key] = reader.ifd(tags[key], names)
    return tags


class _IfdReader:
    def __init__(self, f, order):
        self.f, self.order = f, order
        f.seek(0, 2)
        self.size = f.tell()

    def read(self, offset, n):
        if offset < 0 or offset + n > self.size:
            raise ValueError("a TIFF offset points past the end of the file")
        self.f.seek(offset)
        return self.f.read(n)

    def ifd(self, offset, names):
        """The entries of the IFD at `offset` whose tag numbers are in `names`."""
        (n,) = struct.unpack(self.order + "H", self.read(offset, 2))
        if n > _MAX_ENTRIES:
            raise ValueError("a TIFF directory with too many entries")
        raw = self.read(offset + 2, 12 * n)
        out = {}
        for i in range(n):
            tag, typ, count, value = struct.unpack(self.order + "HHI4s", raw[12 * i:12 * i + 12])
            if tag in names and typ in _TYPES:
                out[names[tag]] = self.value(typ, count, value)
        return out

    def value(self, typ, count, inline):
        code = _TYPES[typ]
        size = struct.calcsize("<" + code) * count
        if size > 1 << 20:
            raise ValueError("a TIFF tag larger than 1 MiB")
        data = inline[:size] if size <= 4 else self.read(
            struct.unpack(self.order + "I", inline)[0], size)
        if typ == 2:  # ASCII: up to the first NUL
            return data.split(b"\x00", 1)[0].decode("utf-8", "replace")
        if typ == 7 or (typ == 1 and count > 1):  # UNDEFINED, or several BYTEs: bytes
            return bytes(data)
        vals = struct.unpack(self.order + code * count, data)
        return vals[0] if len(vals) == 1 else tuple(vals)
