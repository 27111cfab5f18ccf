"""Synthetic scenes written as real files: a CFA DNG, float EXR/TIFF, or a camera-like JPEG/PNG.

Every DNG is round-tripped through rawpy in the tests (pidng's 14-bit packing is
broken, so counts are written as 16-bit samples; ``docs/raw_decoding.md``).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from ..errors import InputValueError
from ..io.atomic import atomic_set
from ..io.exif import write_metadata
from .dng_variants import check_variant, variant_dng_args

__all__ = ["dng_bytes", "write_oiio", "write_scene", "sidecar_path", "srgb_encode",
           "display_encode", "grey_world_matrix", "OUTPUT_EXTENSIONS"]

#: DNG CFAPattern codes (0 R, 1 G, 2 B) of each layout, in reading order.
_DNG_CFA = {"RGGB": [0, 1, 1, 2], "BGGR": [2, 1, 1, 0], "GRBG": [1, 0, 2, 1], "GBRG": [1, 2, 0, 1]}

#: CIE XYZ of the D65 white (Y = 1), CIE 15:2004 table T.3.
D65_XYZ = (0.95047, 1.0, 1.08883)


def grey_world_matrix(camera):
    """The XYZ -> camera matrix of a grey-world camera: the D65 white maps to its channel gains.

    Such a camera sees every colour as its gains times one luminance, so its
    luminance weights are the green channel's, and a grey surface is white.
    """
    g = np.asarray(camera.channel_gains, dtype=float)
    return np.diag(g / np.asarray(D65_XYZ))


def _srational(m, den=10_000):
    return [[int(round(float(v) * den)), den] for v in np.asarray(m, dtype=float).ravel()]


def srgb_encode(linear):
    """sRGB transfer function (IEC 61966-2-1) on values clipped to [0, 1]."""
    v = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)


def display_encode(rgb, camera, contrast=1.6):
    """What a camera JPEG does to linear RGB: white balance, sRGB curve, an S-shaped "look".

    The S-curve (a normalised tanh around mid-grey) stands for the camera's
    own tone curve, which is *not* sRGB: inverting sRGB alone does not undo
    it. Returns values in [0, 1].
    """
    balanced = np.asarray(rgb) / np.asarray(camera.channel_gains, np.float32)
    s = srgb_encode(balanced)
    k = contrast
    return np.clip(0.5 + 0.5 * np.tanh(k * (s - 0.5)) / math.tanh(k * 0.5), 0.0, 1.0)


# ----------------------------------------------------------------- writing
def dng_bytes(counts, camera, capture_time="2026:06:21 12:00:00", xyz_to_camera=None, *,
              opcode_lists=None, linearization_table=None, black_delta=None, active_area=None,
              linear_raw=False):
    """An uncompressed 16-bit DNG of raw `counts` with the camera's levels and matrix.

    `xyz_to_camera` is written as ColorMatrix1 (CalibrationIlluminant1 D65);
    default: :func:`grey_world_matrix`. The variants phones, drones and
    converters write (every one round-tripped through rawpy in tests/test_dng_*.py):

    - `opcode_lists`: {1, 2, 3: bytes} as OpcodeList1/2/3
      (:func:`estimator.io.dng_opcodes.encode_opcode_list`);
    - `linearization_table`: LinearizationTable (counts are then the stored codes);
    - `black_delta`: (per-column, per-row) offsets [DN] as BlackLevelDeltaH/V
      (SRATIONAL over 1000: give multiples of 0.001);
    - `active_area`: (top, left, bottom, right) ActiveArea of the stored `counts`;
    - `linear_raw`: (H, W, 3) counts as a LinearRaw (demosaiced) DNG, black level
      per sample (the camera's mean black).
    """
    # lazy: only DNG writing needs pidng
    from pidng.core import RAW2DNG, DNGTags, Tag
    from pidng.defs import (
        CalibrationIlluminant,
        DNGVersion,
        Orientation,
        PhotometricInterpretation,
        PreviewColorSpace,
    )
    from pidng.dng import Type

    h, w = counts.shape[:2]
    t = DNGTags()
    t.set(Tag.ImageWidth, w)
    t.set(Tag.ImageLength, h)
    t.set(Tag.TileWidth, w)
    t.set(Tag.TileLength, h)
    t.set(Tag.Orientation, Orientation.Horizontal)
    # 16-bit samples: pidng's 14-bit packing is broken (docs/raw_decoding.md)
    if linear_raw:
        t.set(Tag.PhotometricInterpretation, 34892)  # LinearRaw
        t.set(Tag.SamplesPerPixel, 3)
        t.set(Tag.BitsPerSample, [16, 16, 16])
        t.set(Tag.BlackLevel, [int(round(float(camera.black_tile().mean())))] * 3)
    else:
        t.set(Tag.PhotometricInterpretation, PhotometricInterpretation.Color_Filter_Array)
        t.set(Tag.SamplesPerPixel, 1)
        t.set(Tag.BitsPerSample, 16)
        t.set(Tag.CFARepeatPatternDim, [2, 2])
        t.set(Tag.CFAPattern, _DNG_CFA[camera.cfa])
        t.set(Tag.BlackLevelRepeatDim, [2, 2])
        t.set(Tag.BlackLevel, [int(v) for v in camera.black_tile().ravel()])
    t.set(Tag.WhiteLevel, int(camera.white_level))
    m = grey_world_matrix(camera) if xyz_to_camera is None else xyz_to_camera
    t.set(Tag.ColorMatrix1, _srational(m))
    t.set(Tag.CalibrationIlluminant1, CalibrationIlluminant.D65)
    t.set(Tag.AsShotNeutral, [[1, 1], [1, 1], [1, 1]])
    t.set(Tag.BaselineExposure, [[0, 100]])
    t.set(Tag.Make, "estimator")
    t.set(Tag.Model, "synthetic scene")
    t.set(Tag.UniqueCameraModel, "estimator synthetic scene")
    t.set(Tag.DNGVersion, DNGVersion.V1_4)
    t.set(Tag.DNGBackwardVersion, DNGVersion.V1_2)
    t.set(Tag.PreviewColorSpace, PreviewColorSpace.sRGB)
    t.set(Tag.ExposureTime, [[1, 1000]])
    t.set(Tag.FNumber, [[8, 1]])
    t.set(Tag.DateTimeOriginal, capture_time)
    t.set((34855, Type.Short), 100)  # ISOSpeedRatings, not in pidng's tag table
    for k, data in sorted((opcode_lists or {}).items()):
        t.set(({1: 51008, 2: 51009, 3: 51022}[k], Type.Undefined), list(bytes(data)))
    if linearization_table is not None:
        t.set(Tag.LinearizationTable, [int(v) for v in linearization_table])
    if black_delta is not None:
        for tag, d in ((50715, black_delta[0]), (50716, black_delta[1])):
            t.set((tag, Type.Srational), [[int(round(float(v) * 1000)), 1000] for v in d])
    if active_area is not None:
        t.set(Tag.ActiveArea, [int(v) for v in active_area])
    writer = RAW2DNG()
    writer.options(t, path="", compress=False)  # lossless JPEG has crashed (docs/raw_decoding.md)
    return bytes(writer.convert(np.ascontiguousarray(counts, dtype=np.uint16)))


def write_oiio(tmp, pixels, fmt):
    import OpenImageIO as oiio  # lazy: only EXR/TIFF/JPEG writing needs it

    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.channelnames = ("R", "G", "B")[:c]
    if fmt == "float":
        spec.attribute("compression", "zip")
    if str(tmp).lower().endswith((".jpg", ".jpeg")):
        spec.attribute("Compression", "jpeg:95")
    out = oiio.ImageOutput.create(tmp)
    if out is None:
        raise InputValueError(f"cannot write {tmp}: {oiio.geterror()}")
    try:
        if not out.open(tmp, spec) or not out.write_image(pixels):
            raise InputValueError(f"cannot write {tmp}: {out.geterror()}")
    finally:
        out.close()


OUTPUT_EXTENSIONS = (".dng", ".exr", ".tif", ".tiff", ".jpg", ".jpeg", ".png")


def sidecar_path(image_path):
    return os.path.splitext(os.fspath(image_path))[0] + ".json"


def write_scene(scene, path, *, force=False, command=None, exif=None, flat=None, dng=None):
    """Write a scene as an image file plus its JSON truth sidecar (``<stem>.json``).

    The extension picks the file: ``.dng`` holds the raw mosaic (noise,
    black level, clipping, quantisation); ``.exr`` / ``.tif`` hold float linear
    RGB (the noise-free signal, plus Gaussian noise of the camera model when
    noise is on; no clipping, no quantisation); ``.jpg`` / ``.png`` hold the
    display-encoded pitfall (white balanced, sRGB, 8 bits).

    `exif` (field -> value, see :func:`estimator.io.exif.write_metadata`: GPS, time,
    offset, camera, lens) is written into a DNG; a scene with a lens profile gets its
    lens tags. `flat` = (path, counts) also writes a flat-field frame DNG (e.g.
    :func:`estimator.synth.scenes.flat_frame`), in the same set. `dng` (a
    :class:`estimator.synth.dng_variants.DngVariant`) writes a phone/drone/converter DNG.

    Returns
    -------
    (str, str)
        The image and sidecar paths.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in OUTPUT_EXTENSIONS:
        raise InputValueError(f"{path}: output must end in one of {', '.join(OUTPUT_EXTENSIONS)}")
    side = sidecar_path(path)
    doc = scene.sidecar(os.path.basename(path), command)
    doc["encoding"] = ("display-sRGB-8bit" if ext in (".jpg", ".jpeg", ".png") else "linear")
    if dng is not None:
        check_variant(dng, ext)
        doc["dng"] = dng.describe()
    # the image and its truth appear together or not at all (a full disk, Ctrl-C, a rival run)
    exif = dict(exif or {})
    if scene.spec.lens is not None:
        make, model, lens_model, focal, f_number = scene.spec.lens
        exif = {"make": make, "model": model, "lens_model": lens_model,
                "focal_length_mm": focal, "f_number": f_number, **exif}
    if exif and ext != ".dng":
        raise InputValueError("EXIF tags (GPS, time, lens) are written into DNG output only")
    paths = [path, side] + ([os.fspath(flat[0])] if flat is not None else [])
    with atomic_set(paths, force) as tmps:
        tmp_img, tmp_side = tmps[0], tmps[1]
        if flat is not None:
            with open(tmps[2], "wb") as f:
                f.write(dng_bytes(flat[1], scene.camera, xyz_to_camera=scene.xyz_to_camera))
            if exif:
                write_metadata(tmps[2], exif)
        if ext == ".dng":
            counts, kw = scene.counts, {}
            if dng is not None:
                counts, kw = variant_dng_args(scene, dng)
            with open(tmp_img, "wb") as f:
                f.write(dng_bytes(counts, scene.camera, xyz_to_camera=scene.xyz_to_camera, **kw))
            if exif:
                write_metadata(tmp_img, exif)
        elif ext in (".exr", ".tif", ".tiff"):
            write_oiio(tmp_img, _linear_rgb(scene), "float")
        else:
            code = np.rint(display_encode(scene.rgb, scene.camera) * 255).astype(np.uint8)
            write_oiio(tmp_img, code, "uint8")
        with open(tmp_side, "w", encoding="utf-8") as f:
            f.write(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    return path, side


#: XYZ -> linear Rec. 709 RGB (IEC 61966-2-1, D65 white).
XYZ_TO_REC709 = np.array([[3.2406, -1.5372, -0.4986], [-0.9689, 1.8758, 0.0415],
                          [0.0557, -0.2040, 1.0570]])


def _linear_rgb(scene):
    """Float RGB for EXR/TIFF: the noise-free signal, with camera-model noise when enabled.

    A daylight scene is written scene-referred in Rec. 709 primaries (the OpenEXR
    default): camera RGB -> XYZ through the camera's matrix, then -> Rec. 709.
    A grey-world scene goes through its grey-world matrix, so its grey is white.
    """
    rgb = scene.rgb.astype(np.float64)
    m = scene.xyz_to_camera if scene.xyz_to_camera is not None else grey_world_matrix(scene.camera)
    rgb = rgb @ (XYZ_TO_REC709 @ np.linalg.inv(m)).T
    cam = scene.camera
    if cam.gain_e_per_dn is not None:
        rng = np.random.default_rng(scene.spec.seed + 1)
        span = cam.white_level - float(cam.black_tile().mean())
        var = np.clip(rgb, 0, None) / (cam.gain_e_per_dn * span) + (cam.read_noise_dn / span) ** 2
        rgb = rgb + rng.standard_normal(rgb.shape) * np.sqrt(var)
    return rgb.astype(np.float32)
