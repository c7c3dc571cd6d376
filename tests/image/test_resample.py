"""sunshade.image.resample: whole blocks drawn with replacement — the resample weights (kept for
the next solve with the same seed) give the distribution of single draws, are deterministic per
seed, and the ROI interval of k keeps its coverage on synthetic regions with a known k.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy import stats

from sunshade.app.sun import SunParams, lit_shadow_ratio
from sunshade.image import resample
from sunshade.image.resample import WEIGHTS_CACHE_MAX_VALUES, bootstrap_means, resampled_sums


def single_draws(columns, n, rng):
    """The textbook bootstrap: nb block indices drawn one by one per resample."""
    cols = [np.asarray(c, dtype=np.float64) for c in columns]
    idx = rng.integers(0, cols[0].size, size=(n, cols[0].size))
    return [c[idx].sum(axis=1) for c in cols]


@pytest.mark.parametrize("nb", [2, 3, 37, 400, 1500])
def test_resampled_sums_have_the_moments_of_single_draws(nb):
    """Sum of nb iid draws from the blocks: mean nb·mean(c), variance nb·var(c) (population),
    and the same distribution as the textbook single draws (two-sample KS)."""
    rng = np.random.default_rng(nb)
    c = rng.gamma(2.0, 50.0, nb)
    n = 5000  # 1500 blocks: more than WEIGHTS_CACHE_MAX_VALUES, drawn in chunks and not kept
    assert (n * nb > WEIGHTS_CACHE_MAX_VALUES) == (nb == 1500)
    (got,) = resampled_sums((c,), n, np.random.default_rng(1))
    (ref,) = single_draws((c,), n, np.random.default_rng(2))
    mean, var = nb * c.mean(), nb * c.var()
    assert got.mean() == pytest.approx(mean, abs=5 * np.sqrt(var / n))
    # The sample variance's standard error: var·sqrt(2/(n-1)) for a near-normal sum.
    assert got.var(ddof=1) == pytest.approx(var, rel=6 * np.sqrt(2 / (n - 1)))
    # Rounded to 1e-9: the weights' product and a gather's sum differ in the last bits, which
    # would split the ties of a few blocks' discrete distribution.
    scale = mean
    assert stats.ks_2samp(np.round(got / scale, 9), np.round(ref / scale, 9)).pvalue > 1e-3


def test_kept_weights_give_the_same_resamples_and_leave_the_generator_where_draws_would():
    """The second solve with a seed reuses the first one's weights: equal sums, and the
    generator's next numbers are those after drawing (the Omega draws that follow)."""
    rng = np.random.default_rng(11)
    c = rng.random(400)
    resample._weights_cache.clear()
    g1 = np.random.default_rng(3)
    (first,) = resampled_sums((c,), 2000, g1)
    after_draws = g1.random(5)
    assert len(resample._weights_cache) == 1
    g2 = np.random.default_rng(3)
    (again,) = resampled_sums((c * 2,), 2000, g2)
    assert np.array_equal(again, first * 2)
    assert np.array_equal(g2.random(5), after_draws)
    # Another seed, another block count: new draws, and at most the set number of entries kept.
    for seed in range(8):
        resampled_sums((c[:300 + seed],), 2000, np.random.default_rng(seed))
    assert len(resample._weights_cache) <= resample.WEIGHTS_CACHE_MAX_ENTRIES


def test_resamples_are_sums_of_drawn_blocks():
    """Every resample of integer block values is an integer sum of nb of them (the weights are
    counts summing to nb)."""
    c = np.array([1.0, 10.0, 100.0, 1000.0, 10000.0])
    (s,) = resampled_sums((c,), 3000, np.random.default_rng(2))
    digits = np.array([[int(x) // 10 ** p % 10 for p in range(5)] for x in s])
    assert np.all(digits.sum(axis=1) == 5) and len(np.unique(s)) > 50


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
    # A bootstrap longer than the weights kept (drawn in chunks of 2621 resamples of 400 blocks).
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
    3 sigma of 95 % (91.7-98.3 %; measured 96.75 % with whole blocks, 95.25 % with cut blocks),
    within 3 points of the single-draw bootstrap's on the same regions (96.75 %, 95.25 %)."""
    params = SunParams(bootstrap=2000)
    hits = {"weights": 0, "single": 0}
    n = 400
    for trial in range(n):
        rng = np.random.default_rng(1000 + trial)
        lit, shadow = _region(rng, 40.0, 400, partial=partial), _region(rng, 1.0, 361, partial=partial)
        r = lit_shadow_ratio(lit, shadow, params, np.random.default_rng(trial), (2.5, 97.5))
        hits["weights"] += r.interval[0] <= 40.0 <= r.interval[1]
        g = np.random.default_rng(trial)
        ls, lc = single_draws((lit.block_sums, lit.block_counts), 2000, g)
        ss, sc = single_draws((shadow.block_sums, shadow.block_counts), 2000, g)
        lo, hi = np.percentile((ls / lc) / (ss / sc), [2.5, 97.5])
        hits["single"] += lo <= 40.0 <= hi
    coverage = {k: v / n for k, v in hits.items()}
    print(f"coverage of the 95 % ROI interval over {n} pairs (partial blocks: {partial}): {coverage}")
    assert 0.917 <= coverage["weights"] <= 0.983, coverage
    assert abs(coverage["weights"] - coverage["single"]) <= 0.03, coverage
