"""What the scene adds to the ratio: the scene model's rung ladder and solver, the sun's
position (SPA) and the sky the shadow sees."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "model": ["SceneInputs", "SceneModel", "SolidAngleEstimate", "MODELS", "resolve_scene_model",
              "solve"],
    "sun": ["sun_position", "sun_from_metadata", "incidence_angle"],
    "skyview": ["sky_view_from_geometry"],
    "sky": ["parse_sky", "relative_luminance", "CIE_SKY_TYPES"],
    "occluders": ["sky_fraction", "SkyFraction"],
    "fractions": ["geometry_fractions", "GeometryFractions"],
    "footprint": ["footprint_geometry", "footprint_model"],
})
