"""Estimate the solid angle of the sun from a linear photo of a shadow."""
import importlib

__version__ = "0.1.0"


def __getattr__(name):
    """``estimator.pick``: the region picker, loaded (with matplotlib) on first use (PEP 562)."""
    if name == "pick":
        return importlib.import_module(".picker.window", __name__).pick
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
