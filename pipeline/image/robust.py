"""Robust statistics shared by the segmentation, the solve's warnings and the batch summary.

:func:`median` and :func:`percentile` partition: :func:`numpy.median` and
:func:`numpy.percentile` import :mod:`numpy.ma` (for the NaN check, and
through np.unique), about 10–15 ms of a solve that should cost little more
than reading its ROIs.
:data:`MAD_TO_SIGMA` turns a median absolute deviation into the standard
deviation it estimates.

This module imports numpy only when a function is called, so that
:mod:`sunshade.app.timeseries` (whose import stays numpy-free) can take the
constant from here.
"""

from __future__ import annotations

import math

__all__ = [
    "MAD_TO_SIGMA",
    "median",
    "percentile",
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


def percentile(a, q):
    """``np.percentile(a, q)`` (its default linear method, bit for bit) by partition.

    Parameters
    ----------
    a : array_like
        Values, any shape (flattened) [any unit].
    q : array_like
        Percentiles [%].

    Returns
    -------
    numpy.ndarray
        float64, the shape of ``q`` [the unit of ``a``]; all NaN if ``a`` holds a NaN.

    Raises
    ------
    ValueError
        If ``a`` is empty.
    """
    import numpy as np

    a = np.asarray(a, dtype=np.float64).ravel()
    q = np.asarray(q, dtype=np.float64) / 100.0
    if a.size == 0:
        raise ValueError("percentile of an empty array")
    if np.isnan(a).any():
        return np.full(q.shape, np.nan)
    n = a.size
    virtual = (n - 1) * q
    lo = np.floor(virtual).astype(np.intp)
    hi = np.minimum(lo + 1, n - 1)
    part = np.partition(a, sorted({*lo.tolist(), *hi.tolist()}))
    x0, x1 = part[lo], part[hi]
    t = virtual - lo
    diff = x1 - x0
    # numpy's _lerp: from the nearer end, so the result is monotone and exact at the ends.
    return np.where(t >= 0.5, x1 - diff * (1 - t), x0 + diff * t)
