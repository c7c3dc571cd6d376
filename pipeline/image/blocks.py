"""Exact integer block sums of a CFA mosaic, per site, and the clipping and floor masks.

Region statistics and the automatic regions' cells come from these sums:
integer arithmetic on the raw values (no float plane of the whole frame),
chunked along the rows so each chunk is summed while it is in cache, on two
threads when the frame is large enough to pay for them.
"""

from __future__ import annotations

import math

import numpy as np

from sunshade.concurrency import TWO_THREAD_MIN_SAMPLES
from sunshade.concurrency import parallel as _parallel
from sunshade.concurrency import threads as _threads

__all__ = [
    "site_block_sums_rows",
    "raw_rejection",
]


def site_block_sums_rows(sub: np.ndarray, p: int, b: int, *, each=None,
                          extrema: list | None = None) -> np.ndarray | None:
    """Sum of each CFA site over each block of b×b samples, (nby, p, nbx, p) float64
    (exact integers): ``[:, i, :, j]`` is site (i, j), a strided view (no transposed copy).
    The last block row and column may be short.

    ``each(r0, r1, sums)``, if given, receives each chunk of block rows
    r0..r1 as it is computed, (r1 - r0, p, nbx, p), while it is still in
    cache, and nothing is returned.  ``extrema``, if given, is a list that
    gets the (max, min) of each chunk of the mosaic, read while it is in cache
    (for :func:`raw_rejection`).
    """
    hs, ws = sub.shape[0] // p, sub.shape[1] // p
    nby, nbx = -(-hs // b), -(-ws // b)
    nfx = ws // b
    # uint32 holds b rows of uint16 exactly for any b < 65537.
    acc = np.uint32 if b <= 65536 else np.uint64
    # The column groups interleave the CFA sites; a float product with a 0/1 site
    # selector sums them in one BLAS pass, several times faster than a strided
    # integer reduce.  float32 is exact while every sum stays below 2**24 (b <= 16
    # for uint16 data) and halves the memory traffic; float64 otherwise (exact
    # below 2**53).
    top = np.iinfo(sub.dtype).max if sub.dtype.kind in "ui" else 2 ** 53
    ft = np.float32 if b * b * float(top) < 2 ** 24 else np.float64
    sel = np.zeros((b * p, p), dtype=ft)
    for j in range(p):
        sel[j::p, j] = 1.0
    out = np.empty((nby, p, nbx, p), dtype=np.float64) if each is None else None

    def block_rows(r0: int, r1: int) -> None:
        # Sample rows r0*b .. min(r1*b, hs): whole blocks, or the short last one.
        s0, s1 = r0 * b, min(r1 * b, hs)
        n = r1 - r0
        part = sub[s0 * p:s1 * p]
        k = (s1 - s0) // n  # sample rows per block in this chunk
        rows = part.reshape(n, k, p, part.shape[1]).sum(axis=1, dtype=acc)  # (n, p, w)
        if extrema is not None:
            extrema.append((int(part.max()), int(part.min())))  # list.append is atomic
        dst = out[r0:r1] if each is None else np.empty((n, p, nbx, p))
        if nfx:
            dst[:, :, :nfx, :] = rows[:, :, :nfx * b * p].reshape(n, p, nfx, b * p).astype(ft) @ sel
        if nfx < nbx:
            dst[:, :, nfx, :] = rows[:, :, nfx * b * p:ws * p].reshape(n, p, ws - nfx * b, p).sum(
                axis=2, dtype=np.float64)
        if each is not None:
            each(r0, r1, dst)

    # Chunks of about a million values stay in cache; on two threads when the
    # frame is large (numpy's loops release the GIL).
    nfy = hs // b
    step = max(1, 1_000_000 // max(b * p * sub.shape[1], 1))
    chunks = [(r, min(r + step, nfy)) for r in range(0, nfy, step)]
    if nfy < nby:
        chunks.append((nfy, nby))
    if sub.size >= TWO_THREAD_MIN_SAMPLES and len(chunks) >= 2 and _threads() >= 2:
        _parallel(*(lambda cs=chunks[k::2]: [block_rows(*c) for c in cs] for k in range(2)))
    else:
        for c in chunks:
            block_rows(*c)
    return out


def raw_rejection(image, sub: np.ndarray, clip_threshold: float, *, hi_lo=None):
    """Per-sample clipped / floor / at-floor masks, or None when no sample can be rejected.

    A site is clipped at or above ``black + clip_threshold · (white − black)``;
    raw values are integers, so the comparison is made against the ceiling of
    that level, exactly as the float comparison of :func:`sunshade.image.samples.samples`.
    ``hi_lo`` is the (max, min) of ``sub`` when the caller has it already;
    without it the chunks' own max and min decide, in the same pass, where a
    comparison is needed at all.
    """
    p = image.unit
    hs, ws = sub.shape[0] // p, sub.shape[1] // p
    white = float(image.white)
    thr = [[math.ceil(float(image.black[i, j]) + clip_threshold * (white - float(image.black[i, j])))
            for j in range(p)] for i in range(p)]
    if hi_lo is None:
        hi, lo = math.inf, 0
    else:
        hi, lo = hi_lo
    may_clip = hi >= min(min(r) for r in thr)
    may_floor = lo == 0
    if not (may_clip or may_floor):
        return None
    flagged: list = []
    clipped = np.zeros((hs, ws), dtype=bool)
    floor = np.zeros((hs, ws), dtype=bool)
    at_floor = np.zeros((hs, ws), dtype=bool)
    sites = [(i, j) for i in range(p) for j in range(p)]
    clip_sites = [(i, j) for i, j in sites if may_clip and thr[i][j] <= hi]
    one_thr = len({thr[i][j] for i, j in clip_sites}) == 1
    lowest_thr = min((thr[i][j] for i, j in clip_sites), default=0)
    floor_sites = [(i, j) for i, j in sites if may_floor and float(image.black[i, j]) > 0]
    zero_sites = [(i, j) for i, j in sites if may_floor and float(image.black[i, j]) <= 0]

    def extreme(views, fn):
        out = views[0].copy()
        for v in views[1:]:
            fn(out, v, out=out)
        return out

    def rows(a: int, b: int) -> None:
        # Sample rows a..b: the per-sample max (min) over the sites, one
        # comparison each, on a chunk that stays in cache.
        part = sub[a * p:b * p]

        def view(i, j):
            return part[i::p, j::p][:, :ws]

        # A chunk whose max (min) cannot clip (reach 0) needs no comparison at all:
        # highlights and zeros are usually in a few places of the frame.
        if clip_sites and int(part.max()) >= lowest_thr:
            flagged.append(True)  # list.append is atomic
            if one_thr:
                i, j = clip_sites[0]
                np.greater_equal(extreme([view(*s) for s in clip_sites], np.maximum), thr[i][j],
                                 out=clipped[a:b])
            else:
                for i, j in clip_sites:
                    clipped[a:b] |= view(i, j) >= thr[i][j]
        if (floor_sites or zero_sites) and int(part.min()) == 0:
            flagged.append(True)
            if floor_sites:
                np.equal(extreme([view(*s) for s in floor_sites], np.minimum), 0, out=floor[a:b])
            if zero_sites:
                np.equal(extreme([view(*s) for s in zero_sites], np.minimum), 0, out=at_floor[a:b])

    step = max(1, 250_000 // max(ws, 1))
    chunks = [(a, min(a + step, hs)) for a in range(0, hs, step)]
    if sub.size >= TWO_THREAD_MIN_SAMPLES and len(chunks) >= 2 and _threads() >= 2:
        _parallel(*(lambda cs=chunks[k::2]: [rows(*c) for c in cs] for k in range(2)))
    else:
        for c in chunks:
            rows(*c)
    if not flagged:
        return None
    return clipped, floor, at_floor
