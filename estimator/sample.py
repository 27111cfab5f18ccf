"""Where the bundled sample photos are, installed or in a checkout."""

from __future__ import annotations

import os

from .errors import DecodeError

__all__ = ["sample_path", "sample_dir"]


def sample_dir():
    """Folder of the bundled samples: inside the installed package, else the checkout's."""
    # a path, not importlib.resources (8 ms to import): the wheel installs a real folder
    installed = os.path.join(os.path.dirname(os.path.abspath(__file__)), "sample_data")
    if os.path.isdir(installed):
        return installed
    checkout = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                            "sample_data")
    return checkout


def sample_path(name):
    """Path of one bundled sample file."""
    path = os.path.join(sample_dir(), name)
    if not os.path.exists(path):
        raise DecodeError(f"bundled sample {name} is missing from {sample_dir()}; "
                          "reinstall the package")
    return path
