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


