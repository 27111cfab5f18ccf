"""The lit-to-shadow ratio of one photo: regions (given, drawn or found), tile statistics,
the estimators (``METHODS``), the illumination surface, the interval and the flags."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "ratio": ["measure_ratio", "RatioMeasurement", "ChannelRatio"],
    "estimators": ["METHODS", "Estimator", "EstimatorInput", "Estimate", "register"],
    "regions": ["Rect", "Polygon", "MaskRegion", "load_regions_file", "to_window_mask"],
    "finder": ["find_regions", "AutoRegions"],
    "surface": ["same_surface", "SurfaceCheck"],
    "tiles": ["WindowMask", "TileStats"],
    "illumination": ["fit_illumination"],
    "flags": ["Flag"],
})
