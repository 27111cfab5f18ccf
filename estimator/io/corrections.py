"""Per-pixel corrections of the values a LinearImage reads, applied in order."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Corrections"]


class Corrections:
    """Per-pixel corrections applied in order to every value a LinearImage reads.

    Each part has ``apply(values, y0, y1, x0, x1)`` or, like the flat and profile
    gains, ``window(y0, y1, x0, x1)`` (a gain divided out).
    """

    def __init__(self, parts):
        flat = []
        for p in parts:
            flat.extend(p.parts if isinstance(p, Corrections) else [p])
        self.parts = tuple(flat)

    @property
    def rel_sd(self):
        return math.sqrt(sum(float(getattr(p, "rel_sd", 0.0)) ** 2 for p in self.parts))

    @property
    def source(self):
        return "; ".join(str(getattr(p, "source", type(p).__name__)) for p in self.parts)

    def apply(self, values, y0, y1, x0, x1):
        for p in self.parts:
            if hasattr(p, "apply"):
                values = p.apply(values, y0, y1, x0, x1)
            else:
                values = (values / p.window(y0, y1, x0, x1)).astype(np.float32)
        return values
