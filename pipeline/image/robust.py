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
    # One kth, and the one below it as the largest of the k smallest: numpy partitions at
    # (k - 1, k) ~7x slower than at k (0.47 vs 0.07 ms for 40 000 values), same values.
    p = np.partition(a, k)
    return 0.5 * (float(p[:k].max()) + float(p[k]))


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
    # Ranks lo and lo + 1 from one single-kth partition each (rank lo + 1 is the least of
    # the values above rank lo): a partition at several kth is ~10x slower.
    pairs = {}
    for k in set(lo.ravel().tolist()):
        p = np.partition(a, k)
        pairs[k] = (p[k], p[k + 1:].min() if k + 1 < n else p[k])
    x0 = np.array([pairs[k][0] for k in lo.ravel().tolist()], dtype=np.float64).reshape(lo.shape)
    x1 = np.array([pairs[k][1] for k in lo.ravel().tolist()], dtype=np.float64).reshape(lo.shape)
    t = virtual - lo
    diff = x1 - x0
    # numpy's _lerp: from the nearer end, so the result is monotone and exact at the ends.
    return np.where(t >= 0.5, x1 - diff * (1 - t), x0 + diff * t)
