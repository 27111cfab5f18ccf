"""The lens's fall-off: a flat frame or a lensfun profile, applied where the ratio is measured."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "vignetting": ["flat_gain_map", "lensfun_profile", "FlatGain", "ProfileGain"],
})
