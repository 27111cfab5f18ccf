"""Synthetic photos from known truth (grey or spectral scenes, a camera with its CFA, noise and
clipping), written as real DNG/EXR/JPEG files with their sidecars."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "scenes": ["SceneSpec", "CameraSpec", "SyntheticScene", "render_scene", "preset",
               "with_overrides", "flat_frame", "PRESETS"],
    "files": ["write_scene", "sidecar_path", "dng_bytes"],
})
