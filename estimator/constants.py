"""Physical constants and textbook values, each with its source."""

import math
import os

#: Sun/sky luminance ratio K = L_sun / L_sky of the textbook exercise
#: (Levoy, Stanford CS178 radiometry notes; docs/physics.md). [unitless]
TEXTBOOK_LUMINANCE_RATIO = 300_000.0

#: Mean angular diameter of the sun seen from Earth, 0.533 deg
#: (IAU nominal solar radius 695,700 km at 1 au = 149,597,870.7 km). [rad]
SUN_ANGULAR_DIAMETER_RAD = 2.0 * math.asin(695_700.0 / 149_597_870.7)

#: Solid angle of the mean sun, 2*pi*(1 - cos(alpha)) = 6.79e-5. [sr]
SUN_SOLID_ANGLE_SR = 2.0 * math.pi * (1.0 - math.cos(SUN_ANGULAR_DIAMETER_RAD / 2.0))


#: Figure files the tool writes (matplotlib's vector and raster formats).
FIGURE_FORMATS = (".png", ".pdf", ".svg")


#: Files sent to rawpy/LibRaw (lower case, with the dot).
RAW_EXTENSIONS = frozenset(
    ".dng .cr2 .cr3 .crw .nef .nrw .arw .srf .sr2 .raf .orf .rw2 .pef .ptx .srw .kdc .dcr "
    ".k25 .mrw .mos .erf .3fr .fff .iiq .rwl .x3f .mef .raw .gpr".split())
#: Files sent to OpenImageIO.
OIIO_EXTENSIONS = frozenset(".exr .hdr .tif .tiff .png .jpg .jpeg .pfm".split())

#: The default and the least budget of SUNANGLE_MAX_MEGAPIXELS [MP]: below 1 MP every
#: camera's photo would be refused.
DEFAULT_MAX_MEGAPIXELS, MIN_MAX_MEGAPIXELS = 500.0, 1.0


def parse_max_megapixels(text):
    """SUNANGLE_MAX_MEGAPIXELS's text -> (pixels, None), or (the default's pixels, the problem)
    when it is not a finite number of at least 1 MP (the problem is then refused when an image
    is decoded, not at import: ``--version`` and ``--help`` still work)."""
    if text is None:
        return int(DEFAULT_MAX_MEGAPIXELS * 1e6), None
    try:
        mp = float(text)
    except ValueError:
        mp = math.nan
    if not (math.isfinite(mp) and mp >= MIN_MAX_MEGAPIXELS):
        return int(DEFAULT_MAX_MEGAPIXELS * 1e6), (
            f"SUNANGLE_MAX_MEGAPIXELS must be a number of megapixels >= {MIN_MAX_MEGAPIXELS:g}, "
            f"got {text!r}; unset it (default {DEFAULT_MAX_MEGAPIXELS:g}) or give e.g. 1000")
    return int(mp * 1e6), None


#: Largest image decoded, checked from the file's header before any pixel is read; a
#: header can declare far more pixels than the file holds (a decompression bomb).
MAX_PIXELS, MAX_PIXELS_PROBLEM = parse_max_megapixels(os.environ.get("SUNANGLE_MAX_MEGAPIXELS"))
