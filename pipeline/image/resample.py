"""Bootstrap resampling of block sums: the interval of k that respects spatial correlation.

Whole blocks (or whole edge pairs) are drawn with replacement, so texture
and noise correlated within a block stay together in every replicate.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "WEIGHTS_CACHE_MAX_ENTRIES",
    "WEIGHTS_CACHE_MAX_VALUES",
    "bootstrap_means",
    "resampled_sums",
]


#: Resample weights kept per process for the next solve with the same seed: at most this many
#: (n, nb) matrices, each of at most :data:`WEIGHTS_CACHE_MAX_VALUES` values (16 MB).
WEIGHTS_CACHE_MAX_ENTRIES = 4
WEIGHTS_CACHE_MAX_VALUES = 1 << 21
_weights_cache: dict[tuple, tuple[np.ndarray, dict]] = {}


def _draw_weights(rng: np.random.Generator, rows: int, nb: int) -> np.ndarray:
    """(rows, nb) float64 multinomial weights: how often each block is drawn in each resample."""
    idx = rng.integers(0, nb, size=(rows, nb))
    idx += (np.arange(rows) * nb)[:, None]  # one bincount for all rows
    counts = np.bincount(idx.ravel(), minlength=rows * nb)
    # The weights go into the indices' 8-byte cells (mapped already: a fresh process's first
    # solve faults in 6 MB less, ~2 ms a draw); the counts are exact in float64.
    weights = idx.view(np.float64)
    np.copyto(weights.reshape(-1), counts, casting="unsafe")
    return weights


#: Rows of weights per matrix-vector product: small enough that OpenBLAS runs each on one thread
#: (a 2000 x 400 product spread over busy cores took 24 ms, in 64-row pieces 1 ms).
_PRODUCT_ROWS = 64


def _weighted_sums(weights: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """``out[:] = weights @ values`` for one column, in pieces of :data:`_PRODUCT_ROWS` rows.

    One column at a time: a matrix-vector product is a dot product per resample, the same
    whatever the thread count or the piece size, and 3x faster than OpenBLAS's matrix product
    with two columns (0.16 vs 0.53 ms for 2000 x 400).
    """
    for j in range(0, weights.shape[0], _PRODUCT_ROWS):
        np.matmul(weights[j:j + _PRODUCT_ROWS], values, out=out[j:j + _PRODUCT_ROWS])


def _column_sums(weights: np.ndarray, column: np.ndarray, out: np.ndarray) -> None:
    """The resampled sums of one column into ``out``.

    A column of one integer value (every block's sample count, in a region of whole blocks)
    needs no product: each resample's weights are counts that sum to nb, so the product is
    nb times that value exactly (every partial sum is an integer below 2**53).
    """
    c = column[0]
    nb = column.shape[0]
    if c == int(c) and abs(c) * nb < 2.0 ** 53 and np.all(column == c):
        out[:] = c * nb
    else:
        _weighted_sums(weights, column, out)


def resampled_sums(columns, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Sums of whole blocks drawn with replacement, ``n`` times, for several columns at once.

    Each resample is nb blocks drawn uniformly with replacement (nb block indices per
    resample, as ever); its value is the sum of the drawn blocks', computed as the
    resample's weights (how often each block was drawn, a multinomial count vector [1])
    times the column: one matrix-vector product per column for all resamples instead of a
    gather of n·nb values.  The draws depend only on the generator's state, so the
    weights are kept (:data:`WEIGHTS_CACHE_MAX_ENTRIES`): the next solve with the same seed —
    every frame of a fixed-ROI batch — skips the draw and pays only the product, and the
    generator is left where the draws would have left it.  Same seed, same resamples.

    Parameters
    ----------
    columns
        Sequence of (nb,) per-block values (e.g. sums and counts); the same
        draws are used for every column, so ratios of them are resampled ratios.
    n
        Number of resamples [-].
    rng
        The random generator; the same seed gives the same resamples [-].

    Returns
    -------
    list of numpy.ndarray
        One (n,) array per column: the sum over each resample's nb drawn blocks.

    References
    ----------
    .. [1] Efron, B. and Tibshirani, R. J. "An Introduction to the Bootstrap", Chapman & Hall
       (1993), Section 6.2 and Chapter 21 (the bootstrap as multinomial resampling weights).
    """
    values = np.stack([np.asarray(c, dtype=np.float64) for c in columns], axis=1)
    nb = values.shape[0]
    if n <= 0 or nb == 0:
        return [np.zeros(max(n, 0)) for _ in columns]
    key = None
    if n * nb <= WEIGHTS_CACHE_MAX_VALUES:
        key = (nb, n, repr(rng.bit_generator.state))
        hit = _weights_cache.get(key)
        if hit is not None:
            weights, after = hit
            rng.bit_generator.state = after
        else:
            weights = _draw_weights(rng, n, nb)
            if len(_weights_cache) >= WEIGHTS_CACHE_MAX_ENTRIES:
                _weights_cache.pop(next(iter(_weights_cache)))
            _weights_cache[key] = (weights, rng.bit_generator.state)
    cols = np.ascontiguousarray(values.T)
    out = np.empty((cols.shape[0], n))
    if key is not None:
        for c, o in zip(cols, out):
            _column_sums(weights, c, o)
        return list(out)
    # A long bootstrap: chunks bound the (rows, nb) weights at 8 MB, never kept.
    step = max(1, (1 << 20) // nb)
    for i in range(0, n, step):
        rows = min(step, n - i)
        w = _draw_weights(rng, rows, nb)
        for c, o in zip(cols, out):
            _column_sums(w, c, o[i:i + rows])
    return list(out)


def bootstrap_means(sums: np.ndarray, counts: np.ndarray, n: int,
                    rng: np.random.Generator) -> np.ndarray:
    """Ratio-of-sums means over ``n`` resamples of whole blocks (with replacement).

    Parameters
    ----------
    sums, counts
        (nb,) per-block sums and sample counts.
    n
        Number of resamples.

    Returns
    -------
    numpy.ndarray
        (n,) resampled means.
    """
    s, c = resampled_sums((sums, counts), n, rng)
    return s / c
