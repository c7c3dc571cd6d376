"""Bootstrap resampling of block sums: the interval of k that respects spatial correlation.

Whole blocks (or whole edge pairs) are drawn with replacement, so texture
and noise correlated within a block stay together in every replicate.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "resampled_sums",
    "bootstrap_means",
]


def resampled_sums(columns, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Sums of whole blocks drawn with replacement, ``n`` times, for several columns at once.

    Parameters
    ----------
    columns
        Sequence of (nb,) per-block values (e.g. sums and counts); the same
        draws are used for every column, so ratios of them are resampled ratios.
    n
        Number of resamples.
    rng
        The random generator.

    Returns
    -------
    list of numpy.ndarray
        One (n,) array per column: the sum over each resample's nb drawn blocks.
    """
    cols = [np.asarray(c, dtype=np.float64) for c in columns]
    nb = cols[0].size
    out = [np.empty(n, dtype=np.float64) for _ in cols]
    # Drawing block indices and gathering is several times faster than
    # multinomial counts; chunks bound the (rows, nb) index array at 32 MB, so
    # --bootstrap 1000000 over 400 blocks never allocates gigabytes at once.
    step = max(1, (1 << 22) // max(nb, 1))
    for i in range(0, n, step):
        # int32 indices: half the memory traffic of the draw and of the gathers.
        idx = rng.integers(0, nb, size=(min(step, n - i), nb), dtype=np.int32)
        for c, o in zip(cols, out):
            o[i:i + idx.shape[0]] = c[idx].sum(axis=1)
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
