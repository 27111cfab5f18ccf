"""The ``sunangle`` command: parsing and printing only; each sub-command's module loads when
that command runs."""

from .._lazy import attach

__getattr__, __dir__, __all__ = attach(__name__, {
    "command": ["main", "run", "build_parser"],
})
