"""Which light a ratio measures: luminance weights from the camera's colour matrix or one
channel (numpy only), and the daylight spectra, camera sensitivities and reflectances of the
spectral simulation (colour-science and pvlib, the ``spectral`` extra, loaded when used)."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "bands": ["BANDS", "Band", "image_band", "rgb_weights", "LUMINANCE_SYSTEMATIC"],
    "spectral": ["luminance_weights", "daylight_spectra", "camera_sensitivities", "camera_names",
                 "surface_reflectance", "fit_xyz_to_camera", "spectral_scene", "SpectralScene"],
    "clearsky": ["clear_sky_band", "ClearSkyBand"],
})
