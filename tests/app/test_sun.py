"""sunshade.app.sun: k, Ω and their intervals from two regions' statistics (k → 1, k ≫ 1, the seed's
path kept bit for bit, the percentile that replaces numpy's).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.physics import radiometry
from sunshade.physics.skymodel import (
    diffuse_factors,
)
from tests.conftest import raw_image


def _stats(name, mean, blocks=400, rel_noise=1e-3, seed=0):
    """RegionStats with a given mean luminance and per-block scatter."""
    from sunshade.image.exposure import Exposure
    from sunshade.image.regions import RegionStats

    rng = np.random.default_rng(seed)
    counts = np.full(blocks, 100.0)
    sums = mean * counts * (1 + rel_noise * rng.standard_normal(blocks))
    m = float(sums.sum() / counts.sum())
    return RegionStats(name=name, path=f"{name}.dng", roi=None, unit=2, n_total=40000, n_used=40000,
                       excluded={}, at_floor=0, mean_value=m, mean_rgb=(m, m, m),
                       exposure=Exposure(1.0, 1.0, 1.0), mean_luminance=m, mean_xyz=(m, m, m),
                       block_sums=sums, block_counts=counts, block_size=10)


def test_k_to_one_reports_an_absolute_interval_and_an_unresolved_sun():
    """k = 1 within noise: Ω's relative error is unbounded, so the answer is an absolute
    interval [0, hi] in sr with hi ≈ π (k_hi − 1) / ρ, and the sun is flagged unresolved."""
    from sunshade.app.sun import SunParams, infer
    from sunshade.physics.radiometry import sun_solid_angle

    lit, shadow = _stats("lit", 1000.0, seed=1), _stats("shadow", 1000.0, seed=2)
    res = infer(lit, shadow, SunParams(bootstrap=2000, seed=3))
    lo, hi = res.sun_solid_angle_ci_sr
    assert not res.resolved
    assert any("not resolved" in w or "no direct sun" in w for w in res.warnings)
    assert lo == 0.0 and 0 < hi < 1e-7  # absolute bound [sr]; the true sun is 6.8e-5
    k_hi = res.ratio_lit_shadow_ci[1]
    assert hi == pytest.approx(max(float(sun_solid_angle(300000.0, k_hi, 0.0, 1.0)), 0.0), rel=1e-9)


def test_k_very_large_tiny_sky_is_stable():
    """k = 1e4 (a shadow lit by a tiny sky): Ω = (k − 1) π / ρ to 1e-12, interval finite."""
    from sunshade.app.sun import SunParams, infer
    from sunshade.image.regions import measure

    black = 1024
    lit = raw_image(np.full((400, 400), black + 12000, dtype=np.uint16), white=65535.0)
    shadow = raw_image(np.full((400, 400), black, dtype=np.uint16), white=65535.0)
    shadow.mosaic[::2, ::2] += 3  # 1.2 DN of luminance-weighted signal: k ~ 1e4
    ls, ss = measure(lit, name="lit"), measure(shadow, name="shadow")
    res = infer(ls, ss, SunParams(bootstrap=200))
    k = ls.mean_value / ss.mean_value
    assert k > 5e3
    assert res.ratio_lit_shadow == pytest.approx(k, rel=1e-12)
    assert res.sun_solid_angle_sr == pytest.approx((k - 1) * math.pi / 300000.0, rel=1e-12)
    assert all(math.isfinite(v) for v in res.sun_solid_angle_ci_sr)


def test_percentile_by_partition_equals_numpy_bit_for_bit():
    """robust.percentile replaces np.percentile (whose np.unique imports numpy.ma) exactly."""
    from sunshade.image.robust import percentile

    rng = np.random.default_rng(0)
    for n in [*range(1, 40), 1999, 2000, 2001]:
        a = rng.standard_normal(n) * rng.uniform(0.1, 1e5)
        for q in ((2.5, 97.5), (0.0, 100.0), (50.0,), (0.5, 99.5)):
            np.testing.assert_array_equal(percentile(a, q), np.percentile(a, q))
        assert percentile(a, 37.0) == np.percentile(a, 37.0)
    assert np.isnan(percentile(np.array([1.0, np.nan]), (2.5, 97.5))).all()


def test_median_by_partition_equals_numpy_bit_for_bit():
    """robust.median (one single-kth partition) gives np.median's value exactly, ties and all."""
    from sunshade.image.robust import median

    rng = np.random.default_rng(1)
    for n in [*range(1, 40), 1999, 2000, 40000]:
        a = rng.standard_normal(n) * rng.uniform(0.1, 1e5)
        assert median(a) == np.median(a)
        ties = rng.integers(0, 3, n).astype(np.float64)
        assert median(ties) == np.median(ties)
    assert math.isnan(median(np.array([])))


def test_infer_keeps_the_seed_path_bit_for_bit():
    from dataclasses import replace

    from sunshade.app.sun import SunParams, infer

    class R:  # the two numbers infer needs from a RegionStats, plus its bootstrap blocks
        def __init__(self, mean):
            self.mean_luminance = mean
            self.block_sums = np.full(8, mean * 10.0)
            self.block_counts = np.full(8, 10.0)
            self.block_size = 4
            self.exposure = type("E", (), {"scale": 1.0})()

    lit, shadow = R(6.0), R(1.0)
    p = SunParams(zenith_deg=35.0, sky_view_factor=0.9, bootstrap=0)
    seed = infer(lit, shadow, p)
    assert seed.sun_solid_angle_sr == float(radiometry.sun_solid_angle(p.sun_sky_ratio, 6.0, 35.0, 0.9))
    assert seed.sun_fraction == max(1.0 - 1.0 / (6.0 * 0.9), 0.0)
    gen = infer(lit, shadow, replace(p, geometry=diffuse_factors(35.0, sky_view_factor=0.9)))
    assert gen.sun_solid_angle_sr == pytest.approx(seed.sun_solid_angle_sr, rel=1e-13)
    assert gen.sun_fraction == pytest.approx(seed.sun_fraction, rel=1e-13)
    assert gen.implied_sun_sky_ratio == pytest.approx(seed.implied_sun_sky_ratio, rel=1e-13)
