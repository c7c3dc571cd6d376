"""sunshade.image.blocks: exact per-site block sums and the clipping/floor masks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.image.blocks import raw_rejection
from tests.conftest import raw_image


@pytest.mark.parametrize("p", [2, 6])
@pytest.mark.parametrize("b", [1, 3, 4, 16, 17, 150])
def test_site_block_sums_are_exact_near_full_scale(p, b):
    """The BLAS product that sums the interleaved sites is exact, in float32 (b <= 16) and float64."""
    from sunshade.image.blocks import site_block_sums_rows

    rng = np.random.default_rng(b * 10 + p)
    m = rng.integers(60000, 65536, size=(p * 37 + 1, p * 53 + 3)).astype(np.uint16)
    hs, ws = m.shape[0] // p, m.shape[1] // p
    ref = np.zeros((-(-hs // b), -(-ws // b), p, p), dtype=np.int64)
    for i in range(p):
        for j in range(p):
            site = m[i::p, j::p][:hs, :ws].astype(np.int64)
            for bi in range(ref.shape[0]):
                for bj in range(ref.shape[1]):
                    ref[bi, bj, i, j] = site[bi * b:(bi + 1) * b, bj * b:(bj + 1) * b].sum()
    out = site_block_sums_rows(m, p, b)
    assert out.dtype == np.float64 and out.shape == (ref.shape[0], p, ref.shape[1], p)
    np.testing.assert_array_equal(out.transpose(0, 2, 1, 3), ref)  # exact: every sum an integer


@pytest.mark.parametrize("black", [((1024, 1000), (1030, 0)), ((0, 0), (0, 0)), ((64, 64), (64, 64))])
def test_rejection_masks_equal_the_per_site_reference(black):
    """Chunked, threaded per-sample max/min masks == the per-site comparisons (any black per site)."""

    rng = np.random.default_rng(2)
    mos = rng.integers(0, 16384, size=(2400, 2200)).astype(np.uint16)  # > 4 M values: two threads
    mos[rng.random(mos.shape) < 0.01] = 0
    img = raw_image(mos, black=np.asarray(black, dtype=float), white=16383.0)
    got = raw_rejection(img, mos, 0.9)
    hs, ws = 1200, 1100
    ref = [np.zeros((hs, ws), dtype=bool) for _ in range(3)]
    for i in range(2):
        for j in range(2):
            site = mos[i::2, j::2]
            b = float(black[i][j])
            ref[0] |= site >= math.ceil(b + 0.9 * (16383 - b))
            ref[1 if b > 0 else 2] |= site == 0
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g, r)
