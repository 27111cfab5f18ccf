"""What a DNG says beyond LibRaw: opcode gain maps, per-row/column black deltas, LinearRaw.

Checked with rawpy 0.28 / LibRaw 0.22 on files written with each tag
(``tests/test_dng_tags.py``; docs/raw_decoding.md has the table):

- ``LinearizationTable``: LibRaw applies it (``raw_image`` holds ``table[code]``);
  nothing to do.
- per-cell ``BlackLevel`` with ``BlackLevelRepeatDim``: LibRaw reads it
  (``black_level_per_channel``); nothing to do.
- ``BlackLevelDeltaH/V``: LibRaw adds their *means* to the black level and
  leaves the rows and columns uneven: :class:`BlackDelta` applies them per pixel.
- ``ActiveArea``: LibRaw's visible frame *is* the active area, so OpcodeList2/3
  and the deltas (which refer to it) line up with the measurement's frame;
  OpcodeList1 refers to the whole stored image and is shifted by the margins.
- ``DefaultCropOrigin/Size``: recorded by LibRaw, not applied; regions may reach
  outside the default crop (the frame stays the active area).
- OpcodeList1/2/3: LibRaw applies none; :func:`estimator.io.dng_opcodes.decode_opcodes`.
- ``PhotometricInterpretation`` LinearRaw (34892): LibRaw gives a 4-plane
  ``raw_image`` of which the first 3 are the file's samples; read as linear RGB.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass

import numpy as np

from ..errors import DecodeError
from .image import LinearImage
from .tiff_tags import open_classic_tiff

__all__ = [
    "LINEAR_RAW",
    "BlackDelta",
    "DngInfo",
    "attach_info",
    "dng_compression_problem",
    "dng_info",
    "linear_raw_image",
    "read_raw_ifd_tags",
]

LINEAR_RAW = 34892

#: Tags of the raw IFD that LibRaw does not (fully) apply, by number.
RAW_TAGS = {254: "NewSubfileType", 259: "Compression", 262: "PhotometricInterpretation",
            277: "SamplesPerPixel", 330: "SubIFDs", 50712: "LinearizationTable",
            50713: "BlackLevelRepeatDim", 50714: "BlackLevel", 50715: "BlackLevelDeltaH",
            50716: "BlackLevelDeltaV", 50717: "WhiteLevel", 50719: "DefaultCropOrigin",
            50720: "DefaultCropSize", 50829: "ActiveArea", 51008: "OpcodeList1",
            51009: "OpcodeList2", 51022: "OpcodeList3"}


def read_raw_ifd_tags(path):
    """The :data:`RAW_TAGS` of a DNG's raw image IFD (NewSubfileType 0: IFD0 or a SubIFD).

    ValueError / OSError / struct.error for a structure it cannot read.
    """
    with open(path, "rb") as f:
        reader, first = open_classic_tiff(f)  # NotClassicTiff is a ValueError
        ifd0 = reader.ifd(first, RAW_TAGS)
        if ifd0.get("NewSubfileType", 0) == 0:
            return ifd0
        subs = ifd0.get("SubIFDs")
        for off in (subs,) if isinstance(subs, int) else (subs or ()):
            sub = reader.ifd(off, RAW_TAGS)
            if sub.get("NewSubfileType", 0) == 0:
                return {**{k: v for k, v in ifd0.items() if k.startswith("Opcode")}, **sub}
        return ifd0


def _numbers(value):
    """Tag values as a float64 array: rationals (flat num, den pairs) divided."""
    if value is None:
        return None
    vals = np.atleast_1d(np.asarray(value, dtype=np.float64))
    return vals


def _rationals(value, count):
    """SRATIONAL/RATIONAL tag values (flat pairs) as floats, or plain numbers when count matches."""
    vals = _numbers(value)
    if vals is None:
        return None
    if vals.size == 2 * count:
        den = vals[1::2]
        if np.any(den == 0):
            raise DecodeError("a BlackLevelDelta tag with a zero denominator: the file is corrupt")
        return vals[0::2] / den
    if vals.size == count:
        return vals
    raise DecodeError(f"a BlackLevelDelta tag with {vals.size} values for {count} rows or "
                      "columns: the file is corrupt")


@dataclass(frozen=True)
class DngInfo:
    """What the DNG's raw IFD adds to LibRaw's decode.

    Attributes
    ----------
    opcodes : tuple of str
        Every opcode named, with what was done with it.
    gain_ops : dict
        List number -> GainMap / FixVignetteRadial objects (not applied yet).
    tags : dict
        The raw IFD's :data:`RAW_TAGS`.
    """

    opcodes: tuple
    gain_ops: dict
    tags: dict

    @property
    def linear_raw(self):
        return self.tags.get("PhotometricInterpretation") == LINEAR_RAW

    def gain(self, data_shape, stored_shape=None, margins=(0, 0), scale=1, cfa=True):
        """A :class:`DngGain` of every gain opcode (lists 1, 2, 3 in order), or None.

        `data_shape` is the data (the active area, or half of it in ``half`` mode);
        OpcodeList1 refers to the stored image, `stored_shape`, with the active
        area at `margins` (row, column) in it.
        """
        if not self.gain_ops:
            return None
        if 1 in self.gain_ops and any(k != 1 for k in self.gain_ops):
            raise DecodeError("a DNG with gain opcodes in OpcodeList1 and in a later list: "
                              "not supported; convert it with Adobe DNG Converter")
        ops, parts = [], []
        for k in sorted(self.gain_ops):
            ops.extend(self.gain_ops[k])
            names = [type(o).__name__ for o in self.gain_ops[k]]
            parts.append(f"OpcodeList{k} " + ", ".join(
                f"{n} x{names.count(n)}" if names.count(n) > 1 else n for n in dict.fromkeys(names)))
        frame, offset = (data_shape[0] * scale, data_shape[1] * scale), (0, 0)
        if 1 in self.gain_ops:  # the stored image, masked borders included
            frame, offset = tuple(stored_shape or frame), tuple(margins)
        from .dng_opcodes import DngGain  # optional feature: a DNG with gain opcodes only
        return DngGain(ops, frame, offset=offset, scale=scale, cfa_planes=cfa,
                       source="; ".join(parts))


#: DNG compressions LibRaw 0.22 reads (TIFF 6.0 / DNG 1.7 codes).
LIBRAW_DNG_COMPRESSIONS = {1: "uncompressed", 7: "lossless JPEG", 8: "deflate",
                           34892: "lossy JPEG"}
COMPRESSION_NAMES = {52546: "JPEG XL", 34712: "JPEG 2000", 5: "LZW", 32773: "PackBits"}


def dng_compression_problem(path):
    """One line naming a DNG raw image's compression LibRaw cannot read, or None."""
    try:
        comp = read_raw_ifd_tags(path).get("Compression")
    except (OSError, ValueError, struct.error):
        return None
    if not isinstance(comp, int) or comp in LIBRAW_DNG_COMPRESSIONS:
        return None
    name = COMPRESSION_NAMES.get(comp, "unknown")
    return (f"the DNG's raw image uses compression {comp} ({name}), which LibRaw does not "
            "read; convert it with Adobe DNG Converter (compatibility: lossless JPEG)")


def dng_info(path):
    """The :class:`DngInfo` of a DNG, or None when its TIFF structure cannot be read.

    Raises DecodeError for a malformed opcode list and UnknownOpcodeError for a
    non-optional opcode that is not applied.
    """
    try:
        tags = read_raw_ifd_tags(path)
    except (OSError, ValueError, struct.error):
        return None
    lists = {k: tags[f"OpcodeList{k}"] for k in (1, 2, 3)
             if isinstance(tags.get(f"OpcodeList{k}"), (bytes, bytearray))}
    lossy = tags.get("Compression") == 34892  # LibRaw maps these through OpcodeList2's curves
    gains, names = {}, ()
    if lists:
        from .dng_opcodes import decode_opcodes  # optional feature: a DNG with opcode lists only
        gains, names = decode_opcodes(lists, path, ((2, 8),) if lossy else ())
    return DngInfo(names, gains, tags)


class BlackDelta:
    """BlackLevelDeltaH/V per pixel: ``(v - e) / (1 - e)``, e the pixel's extra black.

    With LibRaw's black b (which holds the deltas' rounded means) a value is
    ``v = (raw - b) / (W - b)``; the file's black at a pixel is
    ``B = BlackLevel[cell] + dH[x] + dV[y]`` and its linear value
    ``(raw - B) / (W - B) = (v - e) / (1 - e)`` with ``e = (B - b) / (W - b)``.
    """

    rel_sd = 0.0
    source = "BlackLevelDeltaH/V"

    def __init__(self, tag_black, libraw_black, white, dh, dv):
        self.tag_black = np.asarray(tag_black, np.float64)      # (n, m) per cell [DN]
        self.libraw_black = np.asarray(libraw_black, np.float64)
        self.white = float(white)
        self.dh, self.dv = np.asarray(dh, np.float64), np.asarray(dv, np.float64)

    def excess(self, y0, y1, x0, x1):
        """e of a data window (float64)."""
        n, m = self.tag_black.shape
        ys, xs = np.arange(y0, y1), np.arange(x0, x1)
        cell_b = self.tag_black[np.ix_(ys % n, xs % m)]
        lib_b = self.libraw_black[np.ix_(ys % n, xs % m)]
        extra = cell_b + self.dv[ys][:, None] + self.dh[xs][None, :] - lib_b
        return extra / (self.white - lib_b)

    def apply(self, values, y0, y1, x0, x1):
        e = self.excess(y0, y1, x0, x1)
        return ((values - e) / (1.0 - e)).astype(np.float32)


def black_delta(info, raw_black_tile, white, shape):
    """A :class:`BlackDelta` for a mosaic of `shape` when the DNG has deltas, else None."""
    dh, dv = info.tags.get("BlackLevelDeltaH"), info.tags.get("BlackLevelDeltaV")
    if dh is None and dv is None:
        return None
    h, w = shape
    dh = np.zeros(w) if dh is None else _rationals(dh, w)
    dv = np.zeros(h) if dv is None else _rationals(dv, h)
    if not (np.all(np.isfinite(dh)) and np.all(np.isfinite(dv))):
        raise DecodeError("a BlackLevelDelta tag that is not finite: the file is corrupt")
    n, m = raw_black_tile.shape
    tag = _tag_black_tile(info.tags, (n, m))
    if tag is None:  # a layout LibRaw folded differently: its black minus the deltas' means
        tag = raw_black_tile - dh.mean() - dv.mean()
    return BlackDelta(tag, raw_black_tile, white, dh, dv)


def _tag_black_tile(tags, cell_shape):
    """BlackLevel per CFA cell from the tags (repeat 1x1 or the CFA's), or None."""
    bl = _numbers(tags.get("BlackLevel"))
    if bl is None:
        return np.zeros(cell_shape)
    rep = tags.get("BlackLevelRepeatDim", (1, 1))
    rep = tuple(rep) if isinstance(rep, tuple) else (1, 1)
    if bl.size == 2 * rep[0] * rep[1]:  # RATIONAL black levels
        bl = bl[0::2] / np.where(bl[1::2] == 0, 1, bl[1::2])
    if bl.size != rep[0] * rep[1] or cell_shape[0] % rep[0] or cell_shape[1] % rep[1]:
        return None
    return np.tile(bl.reshape(rep), (cell_shape[0] // rep[0], cell_shape[1] // rep[1]))


def linear_raw_image(path, raw, info, mode, metadata, single_channel, preview):
    """A LinearRaw DNG (demosaiced, 3 samples per pixel) as linear values of one band.

    ``(raw - black) / (white - black)`` per sample from LibRaw's ``raw_image_visible``
    (its first 3 planes are the file's samples), combined by `single_channel`
    (decode's band weights from the file's own colour matrix); its gain opcodes are
    attached as for a mosaic (the planes' mean gain where the maps differ by plane).
    """
    if mode == "half":
        raise DecodeError(f"{path}: a LinearRaw DNG is already demosaiced: omit --mode half")
    planes = np.asarray(raw.raw_image_visible)
    if planes.ndim != 3 or planes.shape[2] < 3:
        raise DecodeError(f"{path}: a LinearRaw DNG with samples of shape {planes.shape}: "
                          "3 per pixel expected")
    white = float(raw.white_level)
    black = np.asarray(raw.black_level_per_channel, np.float32)[:3]
    if np.any(black >= white):
        raise DecodeError(f"{path}: black level {black.max():g} is not below the white level "
                          f"{white:g}; the file's calibration is broken")
    rgb = planes[..., :3]
    sat = (rgb >= white).any(axis=-1)
    vals = (rgb.astype(np.float32) - black) / (np.float32(white) - black)
    raw.close()
    if np.all(sat):
        raise DecodeError(f"{path}: every pixel is saturated; the photo is overexposed")
    lum, band = single_channel(vals, np.float32(1.0), metadata)
    image = LinearImage.from_values(lum, saturated=sat, path=path, source_format="dng",
                                    mode="rgb", metadata=metadata, values_band=band,
                                    rgb_preview=preview(vals, 1.0))
    return dataclasses.replace(image, dng_gain=info.gain(lum.shape, cfa=False),
                               dng_opcodes=info.opcodes + ("PhotometricInterpretation LinearRaw",))


def attach_info(image, info, sizes, raw_black, white, path):
    """A decoded DNG's LinearImage with its black deltas applied and its gain opcodes attached
    (``dng_gain``, applied only when the pipeline asks) and named (``dng_opcodes``)."""
    if info is None:
        return image
    margins = (int(sizes.top_margin), int(sizes.left_margin))
    stored = (int(sizes.raw_height), int(sizes.raw_width))
    mosaic = image.mode == "mosaic"
    if 1 in info.gain_ops and np.any(np.asarray(raw_black) != 0):
        raise DecodeError(f"{path}: a GainMap in OpcodeList1 (before the black level is taken "
                          "off) on a file with a black level: not supported; convert the file "
                          "with Adobe DNG Converter")
    gain = info.gain(image.shape, stored, margins, image.scale, cfa=mosaic)
    corr = None
    if mosaic:
        corr = black_delta(info, image.black_tile, float(white), image.shape)
    elif info.tags.get("BlackLevelDeltaH") is not None or info.tags.get("BlackLevelDeltaV") is not None:
        raise DecodeError(f"{path}: the DNG's BlackLevelDeltaH/V (per-column and per-row black "
                          "levels) are applied on the mosaic only: use --mode mosaic")
    return dataclasses.replace(image, dng_gain=gain, dng_opcodes=info.opcodes,
                               gain=corr if corr is not None else image.gain)
