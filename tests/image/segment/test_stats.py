"""sunshade.image.segment.stats: the paired bootstrap's intervals (calibrated, widened by
correlated texture and by noise) and the stdlib Student-t quantile.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.segment.stats import bootstrap_pairs, ratio_replicates
from tests.image.conftest import scene_image
from tests.image.segment.conftest import segment_pairs


@pytest.mark.slow
def test_interval_coverage_is_calibrated():
    """160 small noisy scenes (ISO 400-6400): the 95 % interval of k (hence of Omega, a
    monotonic function of k) covers the truth 90-99 % of the time."""

    hits, n = 0, 0
    for seed in range(160):
        occ = ("blob", "pole", "edge")[seed % 3]
        iso = (400, 1600, 3200, 6400)[seed % 4]
        img, res = scene_image(5000 + seed, occluder=occ, noise="iso", iso=iso, size=(320, 240),
                          texture_amplitude=0.02, penumbra_px=(2, 6, 12)[seed % 3],
                          albedo_gradient=0.2)
        seg, smp, pairs = segment_pairs(img)
        boot, _ = ratio_replicates(seg, smp, img.camera_to_xyz, pairs, 300,
                                           np.random.default_rng(seed))
        lo, hi = np.percentile(boot, [2.5, 97.5])
        hits += bool(lo <= res.truth["ratio_lit_shadow"] <= hi)
        n += 1
    coverage = hits / n
    print(f"coverage of the 95 % interval over {n} scenes: {100 * coverage:.1f} %")
    assert 0.90 <= coverage <= 0.99, coverage


def test_texture_correlated_between_pairs_widens_the_interval():

    factors = {}
    for tex in (0.0, 0.12):
        img, _ = scene_image(23, occluder="blob", size=(480, 360), texture_amplitude=tex)
        seg, smp, pairs = segment_pairs(img)
        _, info = ratio_replicates(seg, smp, img.camera_to_xyz, pairs, 300, np.random.default_rng(0))
        factors[tex] = info["inflation"]
    assert factors[0.0] < 1.15 and factors[0.12] > 1.5, factors


def test_noisier_scene_gives_a_wider_interval():

    widths = []
    for iso in (100, 6400):
        img, _ = scene_image(21, occluder="blob", noise="iso", iso=iso, size=(480, 360), texture_amplitude=0.02)
        _, _, pairs = segment_pairs(img)
        b = bootstrap_pairs(pairs, 400, np.random.default_rng(0))
        widths.append(np.subtract(*np.percentile(b, [97.5, 2.5])) / pairs.ratio)
    assert widths[1] > 2 * widths[0], widths




def test_texture_variance_matches_a_correlated_field_of_known_statistics():
    """A straight shadow edge, the same segmentation, 200 log-normal albedo fields correlated over
    ~30 px (a Gaussian-filtered white field, sd 0.1 in ln units): the variance of ln k over the
    fields is what :func:`texture_variance` predicts from one field's own autocovariance (its
    plane and its shadow noise included), while the pair bootstrap alone sees a fraction of it
    (neighbouring pairs share the texture)."""
    from dataclasses import replace

    from scipy.ndimage import gaussian_filter

    from sunshade.image.segment.bands import paired_bands
    from sunshade.image.segment.stats import texture_variance

    img, _ = scene_image(31, occluder="edge", size=(480, 360), texture_amplitude=0.0, penumbra_px=4.0,
                         albedo_gradient=0.0)
    seg, smp, _ = segment_pairs(img)
    rng = np.random.default_rng(5)
    ln_k, est, boot = [], [], []
    for r in range(200):
        f = gaussian_filter(rng.standard_normal(smp.rgb.shape[:2]), 15.0 / seg.unit, mode="wrap")
        f *= 0.1 / f.std()
        s2 = replace(smp, rgb=(smp.rgb * np.exp(f)[..., None]).astype(np.float32))
        p2 = paired_bands(seg, s2, img.camera_to_xyz)
        ln_k.append(np.log(p2.ratio))
        if r < 30:
            est.append(texture_variance(seg, s2, img.camera_to_xyz, p2)["total"])
            b = bootstrap_pairs(p2, 300, np.random.default_rng(r), expand=False)
            boot.append(np.var(np.log(b / p2.ratio)))
    mc = float(np.var(ln_k))
    ratio, boot_ratio = float(np.mean(est)) / mc, float(np.mean(boot)) / mc
    print(f"sd of ln k over the fields {np.sqrt(mc):.4f}; predicted / true variance {ratio:.2f}, "
          f"pair bootstrap / true {boot_ratio:.2f}")
    assert 0.75 <= ratio <= 1.35, ratio
    assert boot_ratio < 0.6, boot_ratio


@pytest.mark.slow
def test_interval_is_honest_on_mottled_ground_along_a_straight_edge():
    """20 straight shadow edges on ground of 15 % texture (mottled at 1/3, 1/12 and 1/48 of the
    frame): the error of ln k over the interval's sd has the median |z| of a standard normal (0.67)
    and 95 % intervals cover."""
    z, hits = [], 0
    for seed in range(20):
        img, res = scene_image(7100 + seed, occluder="edge", size=(640, 480), texture_amplitude=0.15,
                               penumbra_px=(4, 10, 20)[seed % 3], albedo_gradient=0.1)
        seg, smp, pairs = segment_pairs(img)
        boot, _ = ratio_replicates(seg, smp, img.camera_to_xyz, pairs, 400, np.random.default_rng(seed))
        lo, hi = np.percentile(boot, [2.5, 97.5])
        k = res.truth["ratio_lit_shadow"]
        hits += bool(lo <= k <= hi)
        z.append(np.log(pairs.ratio / k) / (np.log(hi / lo) / (2 * 1.96)))
    med = float(np.median(np.abs(z)))
    print(f"median |z| {med:.2f} (0.67 for an honest interval), coverage {hits}/20", np.round(z, 2))
    assert 0.45 <= med <= 0.95 and hits >= 17, (med, hits)
