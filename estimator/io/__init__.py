"""Files in and out: linear decoding of RAW/DNG/EXR/TIFF (and refusing what is not linear),
the image and its metadata, TIFF/EXIF tags, the early LibRaw unpack, and atomic output files."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "decode": ["load_linear", "read_mask", "RAW_MODES", "RAW_EXTENSIONS", "OIIO_EXTENSIONS"],
    "image": ["LinearImage", "Metadata", "Linearity"],
    "tiff_tags": ["read_tiff_tags"],
    "atomic": ["atomic_path", "write_text", "check_output"],
})
