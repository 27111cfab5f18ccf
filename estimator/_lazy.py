"""A subpackage's public names, each loaded from its module on first use (PEP 562).

Importing a subpackage then costs nothing a command does not use: `sunangle measure`
imports ``estimator.io.decode`` without loading ``estimator.io.exif`` (exiv2).
"""

from __future__ import annotations

import importlib

__all__ = ["attach"]


def attach(package, exports):
    """``(__getattr__, __dir__, __all__)`` for `package` from ``{module: names}``."""
    where = {name: module for module, names in exports.items() for name in names}

    def __getattr__(name):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{module}"), name)

    def __dir__():
        return sorted(where)

    return __getattr__, __dir__, sorted(where)
