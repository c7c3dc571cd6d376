"""sunshade.image.resample: whole blocks drawn with replacement — the pair-table draws have the
distribution of single draws, are deterministic per seed, and the ROI interval of k keeps its
coverage on synthetic regions with a known k.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from sunshade.app.sun import SunParams, lit_shadow_ratio
from sunshade.image.resample import PAIR_TABLE_MAX_BLOCKS, bootstrap_means, resampled_sums


def single_draws(columns, n, rng):
    """The textbook bootstrap: nb block indices drawn one by one per resample."""
    cols = [np.asarray(c, dtype=np.float64) for c in columns]
    idx = rng.integers(0, cols[0].size, size=(n, cols[0].size))
    return [c[idx].sum(axis=1) for c in cols]


@pytest.mark.parametrize("nb", [2, 3, 37, 400, 401, PAIR_TABLE_MAX_BLOCKS + 5])
def test_resampled_sums_have_the_moments_of_single_draws(nb):
    """Sum of nb iid draws from the blocks: mean nb·mean(c), variance nb·var(c) (population),
    and the same distribution as the textbook single draws (two-sample KS)."""
    rng = np.random.default_rng(nb)
    c = rng.gamma(2.0, 50.0, nb)
    n = 20000 if nb <= 401 else 4000
    (got,) = resampled_sums((c,), n, np.random.default_rng(1))
    (ref,) = single_draws((c,), n, np.random.default_rng(2))
    mean, var = nb * c.mean(), nb * c.var()
    assert got.mean() == pytest.approx(mean, abs=5 * np.sqrt(var / n))
    # The sample variance's standard error: var·sqrt(2/(n-1)) for a near-normal sum.
    assert got.var(ddof=1) == pytest.approx(var, rel=6 * np.sqrt(2 / (n - 1)))
    assert stats.ks_2samp(got, ref).pvalue > 1e-3


def test_the_same_draws_serve_every_column():
    """A column equal to another (scaled) resamples to the same sums (scaled): one draw per
    resample for all columns, so their ratio is a resampled ratio."""
    rng = np.random.default_rng(3)
    c = rng.random(50)
    a, b, d = resampled_sums((c, 3 * c, c + 1), 500, np.random.default_rng(4))
    np.testing.assert_allclose(b, 3 * a, rtol=1e-12)
    np.testing.assert_allclose(d, a + 50, rtol=1e-12)


def test_equal_blocks_need_no_draw_and_unequal_counts_are_resampled():
    c = np.arange(10.0)
    s, k = resampled_sums((c, np.full(10, 256.0)), 100, np.random.default_rng(0))
    assert np.all(k == 2560.0) and s.std() > 0
    counts = np.full(10, 256.0)
    counts[3] = 100.0
    _, k = resampled_sums((c, counts), 2000, np.random.default_rng(0))
    assert k.min() < 2560.0 and k.max() <= 2560.0
    # Every draw is a block's count: a resample's count total is 2560 - 156·(times block 3 drawn).
    assert np.all(np.isclose((2560.0 - k) / 156.0 % 1, 0) | np.isclose((2560.0 - k) / 156.0 % 1, 1))


def test_deterministic_per_seed_and_the_seed_matters():
    c = np.random.default_rng(5).random(400)
    a = bootstrap_means(c, np.ones(400), 2000, np.random.default_rng(7))
    b = bootstrap_means(c, np.ones(400), 2000, np.random.default_rng(7))
    d = bootstrap_means(c, np.ones(400), 2000, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a, d)
    # A bootstrap longer than one chunk of draws (5242 resamples of 400 blocks).
    long = bootstrap_means(c, np.ones(400), 12000, np.random.default_rng(7))
    assert long.shape == (12000,) and np.all((long >= c.min()) & (long <= c.max()))


def test_one_block_and_no_resample():
    (s,) = resampled_sums((np.array([4.0]),), 5, np.random.default_rng(0))
    assert np.array_equal(s, np.full(5, 4.0))
    (s,) = resampled_sums((np.array([1.0, 2.0]),), 0, np.random.default_rng(0))
    assert s.shape == (0,)


def _region(rng, mu, nb, block=16, texture=0.05, noise=0.2, partial=False):
    """Block sums of a region whose per-sample mean is ``mu`` (known): each block has its own
    texture level (correlated within the block) and per-sample noise."""
    counts = np.full(nb, float(block * block))
    if partial:  # an ROI edge: some blocks are cut short
        counts[rng.random(nb) < 0.1] = block * block / 2
    level = mu * (1 + texture * rng.standard_normal(nb))
    sums = level * counts + mu * noise * np.sqrt(counts) * rng.standard_normal(nb)
    return SimpleNamespace(block_sums=sums, block_counts=counts, block_size=block,
                           mean_luminance=sums.sum() / counts.sum(), exposure=SimpleNamespace(scale=1.0))


@pytest.mark.slow
@pytest.mark.parametrize("partial", [False, True])
def test_roi_interval_coverage_on_regions_with_a_known_k(partial):
    """400 synthetic lit/shadow ROI pairs of 400 and 361 blocks with known k = 40: the 95 %
    percentile interval of :func:`sunshade.app.sun.lit_shadow_ratio` covers k within binomial
    3 sigma of 95 % (91.7-98.3 %; measured 96.75 % whole blocks, 95.0 % with cut blocks), within
    3 points of the single-draw bootstrap's on the same regions (96.75 %, 95.25 %)."""
    params = SunParams(bootstrap=2000)
    hits = {"pairs": 0, "single": 0}
    n = 400
    for trial in range(n):
        rng = np.random.default_rng(1000 + trial)
        lit, shadow = _region(rng, 40.0, 400, partial=partial), _region(rng, 1.0, 361, partial=partial)
        r = lit_shadow_ratio(lit, shadow, params, np.random.default_rng(trial), (2.5, 97.5))
        hits["pairs"] += r.interval[0] <= 40.0 <= r.interval[1]
        g = np.random.default_rng(trial)
        ls, lc = single_draws((lit.block_sums, lit.block_counts), 2000, g)
        ss, sc = single_draws((shadow.block_sums, shadow.block_counts), 2000, g)
        lo, hi = np.percentile((ls / lc) / (ss / sc), [2.5, 97.5])
        hits["single"] += lo <= 40.0 <= hi
    coverage = {k: v / n for k, v in hits.items()}
    print(f"coverage of the 95 % ROI interval over {n} pairs (partial blocks: {partial}): {coverage}")
    assert 0.917 <= coverage["pairs"] <= 0.983, coverage
    assert abs(coverage["pairs"] - coverage["single"]) <= 0.03, coverage
