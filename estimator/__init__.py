"""Estimate the solid angle of the sun from a linear photo of a shadow."""
import importlib

__version__ = "0.2.0.dev0"  # the distribution's version (pyproject reads it from here)


def __getattr__(name):
    """``estimator.pick``: the region picker, loaded (with matplotlib) on first use (PEP 562)."""
    if name == "pick":
        return importlib.import_module(".picker.window", __name__).pick
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
