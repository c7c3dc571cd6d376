"""One number formatter for every table and plot label: ``n/a`` for a missing or non-finite value."""

from __future__ import annotations

import math

__all__ = [
    "g",
]


def g(x, digits=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"
