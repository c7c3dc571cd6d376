"""Bootstrap resampling of block sums: the interval of k that respects spatial correlation.

Whole blocks (or whole edge pairs) are drawn with replacement, so texture
and noise correlated within a block stay together in every replicate.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "PAIR_TABLE_MAX_BLOCKS",
    "bootstrap_means",
    "resampled_sums",
]


#: Largest number of blocks drawn in pairs: the table of pair sums holds nb² values per column
#: (1024 blocks: 8 MB a column); beyond it blocks are drawn one by one.
PAIR_TABLE_MAX_BLOCKS = 1024


def resampled_sums(columns, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Sums of whole blocks drawn with replacement, ``n`` times, for several columns at once.

    Each resample is nb blocks drawn uniformly with replacement, its value the sum of the
    drawn blocks'.  Up to :data:`PAIR_TABLE_MAX_BLOCKS` blocks, the blocks are drawn two at
    a time: one uniform integer r in [0, nb²) is the pair (r // nb, r % nb) of two independent
    uniform block indices, and a table of the nb² pair sums turns it into their sum — the
    same distribution as nb single draws, at half the random numbers and half the gathers
    (the draw and the gather are all of a 2000-resample bootstrap's time).  A column whose
    blocks are all equal (the sample counts of a rectangle's whole blocks) needs no draw:
    every resample sums to nb times the value.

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
       (1993), Section 6.2 (resampling with replacement) and Appendix (multinomial weights).
    """
    cols = [np.asarray(c, dtype=np.float64) for c in columns]
    nb = cols[0].size
    out = [np.full(n, nb * c[0]) if nb and np.all(c == c[0]) else None for c in cols]
    varying = [i for i, o in enumerate(out) if o is None]
    if not varying:
        return out
    paired = 2 <= nb <= PAIR_TABLE_MAX_BLOCKS
    if paired:
        # Row-major nb x nb table: entry r is block r // nb plus block r % nb.
        tables = [(cols[i][:, None] + cols[i][None, :]).ravel() for i in varying]
        draws, high = nb // 2, nb * nb
        single = nb % 2  # an odd nb takes one more block drawn alone
    else:
        tables = [cols[i] for i in varying]
        draws, high, single = nb, nb, 0
    for i in varying:
        out[i] = np.empty(n, dtype=np.float64)
    # Chunks bound the (rows, draws) index array at 8 MB, so --bootstrap 1000000 never
    # allocates gigabytes at once.
    step = max(1, (1 << 20) // max(draws, 1))
    for i in range(0, n, step):
        rows = min(step, n - i)
        # intp indices: fancy indexing converts any other type to intp first (measured
        # slower with int32 draws than with the default int64).
        idx = rng.integers(0, high, size=(rows, draws))
        extra = rng.integers(0, nb, size=rows) if single else None
        for j, t in zip(varying, tables):
            o = out[j]
            o[i:i + rows] = t[idx].sum(axis=1)
            if extra is not None:
                o[i:i + rows] += cols[j][extra]
    return out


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
