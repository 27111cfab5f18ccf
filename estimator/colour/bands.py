"""Which light a ratio measures: luminance (CIE Y) from the photo's colour matrix, or one channel.

K, the sun/sky ratio, is a ratio of *luminances*, so the solver needs the ratio
of illuminance (CIE Y) on the lit and shadow patches. A camera's raw channels
see the yellow sun and the blue sky differently (R/B ratios differ by 1.3-1.7 on
a clear day), so no single channel and no statistical blend of channels is that
ratio. Camera -> XYZ is the inverse of the photo's XYZ -> camera matrix; the Y
weights are its middle row, applied to black-subtracted raw means (white balance
does not enter). See ``docs/physics.md`` and ``docs/daylight.md``.

Bands
-----
``luminance``  Y from the colour matrix (default). Without a matrix: the channels
               combination, flagged ``no_colour_matrix``.
``green``, ``red``, ``blue``  one colour (both greens for ``green``).
``channels``   v0.1's inverse-variance combination of the CFA channels (kept for
               comparison; it estimates no physical quantity).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .spectral import luminance_weights

__all__ = ["BANDS", "Band", "band_for_mosaic", "image_band", "rgb_weights", "REC709_Y",
           "LUMINANCE_SYSTEMATIC", "SPREAD_SYSTEMATIC", "SYSTEMATIC_FLOOR", "channel_spread",
           "evidence_systematic"]

BANDS = ("luminance", "green", "red", "blue", "channels")

#: Y row of linear Rec. 709 / sRGB RGB -> XYZ (ITU-R BT.709-6): OpenEXR's default primaries.
REC709_Y = (0.2126, 0.7152, 0.0722)

#: Relative error in Omega (95%) of a 3x3 colour matrix's luminance on neutral surfaces
#: under clear-sky daylight: the largest of the two Bayer cameras simulated (1.9% and
#: 3.0%; docs/daylight.md). It enters every luminance interval.
LUMINANCE_SYSTEMATIC = 0.03

#: Relative error in Omega (95%) per unit of the channels' spread in excess ratio,
#: ``dq = max_c q_c - min_c q_c`` with ``q_c = (r_c - b) / (r_Y - b)``: the largest
#: |error| / dq of the two Bayer cameras on neutral surfaces over the 360 clear-sky pairs
#: (Nikon D5100 0.029, Canon 5D Mark II 0.045; dq 0.38-0.69 there, so 1.8-3.2 %; docs/daylight.md,
#: "Intervals as wide as the evidence"). A 3x3 matrix can bias Y only as far as sun and sky
#: differ in colour, and the channels' spread is that difference as the camera sees it.
SPREAD_SYSTEMATIC = 0.046

#: The floor, what the spread cannot see: a colour difference within the spread's own 95%
#: resolution (from the channels' standard errors) counts as present. With every channel
#: alike (a grey world) the matrix cannot bias the ratio at all, and a fixed floor would
#: dominate a quiet photo's interval (the bundled textbook scene's is +-0.01 %), so the
#: floor is this resolution, in units of the spread, not a constant.
SYSTEMATIC_FLOOR = 1.96

#: v0.1's single-channel value for demosaiced RGB: (R + 2G + B) / 4, as a Bayer mosaic weights them.
_BAYER_MIX = (0.25, 0.5, 0.25)


@dataclass(frozen=True)
class Band:
    """The band a measurement combines its channels into.

    Attributes
    ----------
    name : str
        One of :data:`BANDS`.
    weights : tuple of float or None
        Weight of each image channel's normalised mean in the band's value;
        None for the ``channels`` combination.
    source : str
        Where the weights came from, for people.
    xyz_to_camera : (3, 3) ndarray or None
        The colour matrix behind a luminance band.
    fallback : bool
        Luminance was asked for but the photo has no colour matrix.
    """

    name: str
    weights: tuple | None
    source: str
    xyz_to_camera: np.ndarray | None = None
    fallback: bool = False

    @property
    def systematic(self):
        """Relative 95% systematic error of the band as a luminance estimate (0 if none)."""
        return LUMINANCE_SYSTEMATIC if self.name == "luminance" and not self.fallback else 0.0


def channel_spread(channel_ratios, ratio, no_sun=1.0):
    """Spread of the channels' excess ratios and its standard error (None without two colours).

    ``q_c = (r_c - b) / (r - b)`` depends on the colours of sun and sky only (not on the
    sun's strength or the view factors, docs/daylight.md); both greens count as one colour
    (their log ratios averaged). The spread is ``max q_c - min q_c``.

    Parameters
    ----------
    channel_ratios : iterable of (channel name, ratio, variance of its log ratio)
        Names as the image's (``R``, ``G``, ``B``, ``G2``).
    ratio : float
        The band's (luminance) ratio r. [unitless]
    no_sun : float
        V_lit / V_shadow. [unitless]

    Returns
    -------
    (float, float) or None
        ``(dq, se of dq)``.
    """
    logs = {}
    for name, r, var in channel_ratios:
        if r > 0 and math.isfinite(r) and name[:1].upper() in "RGB":
            logs.setdefault(name[:1].upper(), []).append((math.log(r), var))
    if len(logs) < 2 or not ratio > no_sun:
        return None
    q = []
    for v in logs.values():
        r_c = math.exp(sum(x for x, _ in v) / len(v))
        var = sum(s for _, s in v) / len(v) ** 2
        sd = math.sqrt(var) if var >= 0 and math.isfinite(var) else 0.0
        q.append(((r_c - no_sun) / (ratio - no_sun), sd * r_c / (ratio - no_sun)))
    hi, lo = max(q), min(q)
    return hi[0] - lo[0], math.hypot(hi[1], lo[1])


def evidence_systematic(band, channel_ratios, ratio, no_sun=1.0):
    """The band's 95% relative systematic in Omega, as wide as the evidence of colour.

    A luminance from a 3x3 matrix errs only where sun and sky differ in colour: the
    channels' spread (:func:`channel_spread`) times :data:`SPREAD_SYSTEMATIC`, the spread
    taken at least at its own resolution (:data:`SYSTEMATIC_FLOOR` standard errors). Without
    two colours to compare (a one-channel image) the simulated size,
    :data:`LUMINANCE_SYSTEMATIC`, stands; 0 for a band that is not luminance.

    Parameters
    ----------
    band : Band
    channel_ratios : iterable of (name, ratio, variance of the log ratio)
    ratio, no_sun : float
        The band's ratio and V_lit / V_shadow. [unitless]
    """
    if not band.systematic:
        return 0.0
    spread = channel_spread(channel_ratios, ratio, no_sun)
    if spread is None:
        return band.systematic
    dq, se = spread
    return SPREAD_SYSTEMATIC * max(dq, SYSTEMATIC_FLOOR * se)


def _matrix(metadata):
    m = metadata.xyz_to_camera
    if m is None:
        return None
    m = np.asarray(m, dtype=float)
    try:
        luminance_weights(m)
    except ValueError:
        return None  # a singular or broken matrix is no matrix
    return m


def rgb_weights(band, metadata):
    """(weights on camera R, G, B, source, matrix, fallback) for a band, from the photo's matrix."""
    if band == "channels":
        return _BAYER_MIX, "v0.1 channel mix (R + 2G + B) / 4", None, False
    if band in ("red", "green", "blue"):
        w = [0.0, 0.0, 0.0]
        w["rgb".index(band[0])] = 1.0
        return tuple(w), f"the {band} channel", None, False
    m = _matrix(metadata)
    if m is None:
        return _BAYER_MIX, "no colour matrix: v0.1 channel mix", None, True
    src = metadata.color_matrix_source or "colour matrix"
    the = "" if src.startswith("the ") or src.split()[0].endswith("'s") else "the "  # no "the the"
    return tuple(float(v) for v in luminance_weights(m)), f"Y from {the}{src}", m, False


def band_for_mosaic(image, band):
    """The :class:`Band` for a CFA mosaic: weights per CFA channel on normalised means.

    A channel's normalised mean is its black-subtracted raw mean times
    ``1 / (white - black)``, so each weight is divided by that channel's step;
    colours that two CFA channels share (the greens) get half each.
    """
    if band not in BANDS:
        raise ValueError(f"unknown band {band!r}; use one of {', '.join(BANDS)}")
    colours = [name[0].upper() for name in image.channel_names]
    if band == "channels" or any(c not in "RGB" for c in colours):
        fallback = band == "luminance"
        return Band("channels" if not fallback else "luminance", None,
                    "inverse-variance channel combination", None, fallback)
    w_rgb, source, m, fallback = rgb_weights(band, image.metadata)
    if fallback:
        return Band("luminance", None, "no colour matrix: inverse-variance channel combination",
                    None, True)
    weights = tuple(w_rgb["RGB".index(col)] / colours.count(col) / image.count_step(c)
                    for c, col in enumerate(colours))
    return Band(band, weights, source, m, False)


def image_band(image, band):
    """The :class:`Band` a measurement of `image` uses for the requested `band` name.

    A mosaic combines its CFA channels (:func:`band_for_mosaic`); demosaiced data
    hold one value per pixel, chosen when they were decoded (``image.values_band``).
    """
    if band not in BANDS:
        raise ValueError(f"unknown band {band!r}; use one of {', '.join(BANDS)}")
    if image.is_mosaic:
        return band_for_mosaic(image, band)
    vb = image.values_band
    if vb is not None:
        return vb
    return Band(band, (1.0,), "the image's single channel")
