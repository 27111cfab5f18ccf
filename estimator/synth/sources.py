"""What a synthetic scene needs from outside: colour-science and pvlib for the daylight
spectra, the named camera and surface, lensfun's profile of the named lens; checked
before any rendering so that a wrong name costs no time."""

from __future__ import annotations

import importlib

from ..colour.spectral import LUTHER_CAMERA, camera_names, surface_names
from ..errors import InputValueError
from ..lens.vignetting import lensfun_profile

__all__ = ["SPECTRAL_MODULES", "SPECTRAL_INSTALL", "spectral_missing", "validate_sources"]


#: colour-science and pvlib, which the daylight spectra need (import name, distribution).
SPECTRAL_MODULES = (("colour", "colour-science"), ("pvlib", "pvlib"))
SPECTRAL_INSTALL = 'pip install "sunangle[spectral]"'


def spectral_missing():
    """The distribution of the first of colour-science and pvlib that does not import, or None."""
    for module, dist in SPECTRAL_MODULES:
        try:
            importlib.import_module(module)  # a real import: an installed but broken one fails too
        except ImportError:
            return dist
    return None


def validate_sources(spec):
    """The named camera, surface and lens exist (checked before any rendering)."""
    if spec.spectrum == "daylight":
        try:
            cameras, surfaces = [*camera_names(), LUTHER_CAMERA], surface_names()
        except ImportError as exc:  # its message is the install line
            raise InputValueError(f"the daylight spectrum: {exc}") from None
        if spec.camera_model not in cameras:
            raise InputValueError(f"unknown camera model {spec.camera_model!r}; use one of "
                                  + ", ".join(repr(c) for c in cameras))
        if isinstance(spec.surface, str) and spec.surface not in surfaces:
            raise InputValueError(f"unknown surface {spec.surface!r}; use one of "
                                  + ", ".join(repr(c) for c in surfaces))
    if spec.lens is not None:
        make, model, lens_model, focal, f_number = spec.lens
        try:
            lensfun_profile(make, model, lens_model, focal, f_number, None, (spec.height, spec.width))
        except ImportError as exc:
            raise InputValueError(str(exc)) from None
        except (LookupError, ValueError) as exc:
            raise InputValueError(f"no lensfun profile for the lens {make}|{model}|{lens_model}|"
                                  f"{focal:g}|{f_number:g}: {exc}; give a lens, focal length and "
                                  "aperture lensfun has a profile of") from None
