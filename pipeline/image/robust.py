"""Robust statistics shared by the segmentation, the solve's warnings and the batch summary.

:func:`median` is a partition median: :func:`numpy.median` (and
:func:`numpy.percentile`) import :mod:`numpy.ma` for their NaN check, about
15 ms of a solve that should cost little more than LibRaw's unpack.
:data:`MAD_TO_SIGMA` turns a median absolute deviation into the standard
deviation it estimates.

This module imports numpy only when :func:`median` is called, so that
:mod:`sunshade.app.timeseries` (whose import stays numpy-free) can take the
constant from here.
"""

from __future__ import annotations

import math

__all__ = [
    "MAD_TO_SIGMA",
    "median",
]


#: Standard deviation per median absolute deviation of a normal distribution [1]:
#: the MAD of N(μ, σ²) is σ Φ⁻¹(3/4), so σ = MAD / Φ⁻¹(3/4) = 1.482602… MAD.  The
#: customary four decimals are kept (every result so far was computed with them).
MAD_TO_SIGMA = 1.4826


def median(a) -> float:
    """Median of finite values by partition.

    Parameters
    ----------
    a : array_like
        Values, any shape (flattened) [any unit].

    Returns
    -------
    float
        Their median [the unit of ``a``]; NaN when ``a`` is empty.
    """
    import numpy as np

    a = np.asarray(a).ravel()
    n = a.size
    if n == 0:
        return math.nan
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    p = np.partition(a, (k - 1, k))
    return 0.5 * (float(p[k - 1]) + float(p[k]))
