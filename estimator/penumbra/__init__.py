"""The sun's size from geometry: the limb-darkened penumbra model and its fit, and the
geometric estimate beside the photometric one (the K a photo implies)."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "profile": ["edge_profile", "fit_penumbra", "PenumbraFit", "geometric_solid_angle",
                "implied_luminance_ratio", "penumbra_width"],
    "geometry": ["geometric_estimate", "GeometricEstimate"],
})
