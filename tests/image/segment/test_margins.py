"""sunshade.image.segment.margins: the measured penumbra width and the margins it sets."""

from __future__ import annotations

import numpy as np

from tests.image.conftest import scene_image
from tests.image.segment.conftest import segment_pairs


def test_measured_penumbra_width_follows_the_disc_profile():
    widths = {}
    for pen in (8, 20, 40):
        img, _ = scene_image(31, occluder="blob", size=(480, 360), penumbra_px=pen, texture_amplitude=0.02)
        seg, _, _ = segment_pairs(img)
        widths[pen] = seg.penumbra_width_px
        # 10-90 % of a disc's edge is 0.69 of its width; the profile is sampled at 2 px.
        assert abs(seg.penumbra_width_px - 0.69 * pen) <= 2.0 + 0.1 * pen, widths
        assert seg.margin_px > seg.shadow_margin_px  # the detected edge sits in the dark half
    assert widths[8] < widths[20] < widths[40]


def _vis_in_bands(res, seg):
    """(least sun visibility in the lit band, largest in the shadow band) over each cell's samples [1]."""
    vis = res.frame.sun_visibility
    v = vis.reshape(vis.shape[0] // 2, 2, vis.shape[1] // 2, 2)
    return float(v.min(axis=(1, 3))[seg.lit_band].min()), float(v.max(axis=(1, 3))[seg.shadow_band].max())


def test_widening_penumbra_is_measured_beyond_its_reach_everywhere():
    """A pole's penumbra widening from 4 to 60 px: no band cell sees partial sun anywhere along the
    edge, and over three scenes Ω is within 1 % on average (each within 2 %: 8-24 pairs of
    textured ground)."""
    from tests.image.segment.conftest import omega_from_k

    errs = []
    for seed in (41, 43, 44):
        img, res = scene_image(seed, occluder="pole", size=(640, 480), penumbra_px=4, penumbra_end_px=60,
                               texture_amplitude=0.02)
        seg, _, pairs = segment_pairs(img)
        errs.append(omega_from_k(pairs.ratio, res.truth) / res.truth["sun_solid_angle_sr"] - 1)
        lit_min, sh_max = _vis_in_bands(res, seg)
        assert lit_min == 1.0 and sh_max == 0.0, (seed, lit_min, sh_max)
        # Each segment has its own margins.
        m = seg.margins.segment_lit_px[np.isfinite(seg.margins.segment_lit_px)]
        assert m.size == seg.evidence.counts()["accepted"] and m.max() > m.min(), m
    assert max(abs(e) for e in errs) < 0.02 and abs(np.mean(errs)) < 0.01, errs


def test_long_erf_tails_are_cleared_and_what_is_left_enters_the_interval():
    from tests.image.segment.conftest import omega_from_k

    img, res = scene_image(42, occluder="blob", size=(640, 480), penumbra_px=0, penumbra_sigma_px=10,
                           texture_amplitude=0.02)
    seg, _, pairs = segment_pairs(img)
    err = omega_from_k(pairs.ratio, res.truth) / res.truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.01, err
    mg = seg.margins
    assert mg.source == "converged" and len(mg.steps) >= 2
    # The shadow band sits beyond 3 sigma of the erf (the 10-90 % width rule put it at 1.3 sigma).
    assert seg.shadow_margin_px > 3 * 10 - 5
    lit_min, sh_max = _vis_in_bands(res, seg)
    assert sh_max < 0.01 and lit_min > 0.98, (lit_min, sh_max)
    d = mg.as_dict()
    assert d["sd_ln_k"] == mg.sd_ln_k >= 0 and {"last_change_ln_k", "profile_tail_ln_k", "steps"} <= set(d)


def test_the_flag_sets_every_segments_margins():
    img, _ = scene_image(31, occluder="blob", size=(480, 360), penumbra_px=8, texture_amplitude=0.02)
    seg, _, _ = segment_pairs(img, penumbra_margin_px=20)
    assert seg.margin_source == "flag" and seg.margin_px == seg.shadow_margin_px == 20
    assert np.all(seg.margins.segment_lit_px == 20) and seg.margins.sd_ln_k == 0


def test_folds_are_a_checkerboard_of_blocks_halved_until_each_fold_has_three():
    from sunshade.image.segment.margins import fold_sides

    line = np.column_stack([np.arange(8, 1024, 16.0), np.full(64, 40.0)])
    assert fold_sides(line, 128.0) == 128.0  # 8 blocks along the edge, 4 a fold
    assert fold_sides(line[:16], 128.0) == 32.0  # 256 px: 2 blocks -> 4 -> 8 (4 a fold)
    assert fold_sides(line[:2], 128.0) is None  # 32 px of edge: never three blocks a fold


def test_block_noise_is_the_standard_error_of_the_blocks_means():
    from sunshade.image.segment.margins import block_se

    d = np.array([1.0, 1, 2, 2, 3, 3, 4, 4])
    # Block means 1..4 with equal weights: sd(ddof=1) / sqrt(4) = 1.2910 / 2.
    assert abs(block_se(d, np.ones(8), np.repeat([7, 3, 5, 9], 2)) - 0.645497) < 1e-6
    assert block_se(d, np.ones(8), np.zeros(8, dtype=int)) == 0.0  # one block: no estimate


def test_each_tile_takes_its_margins_from_the_other_folds_segments():
    from sunshade.image.segment.margins import other_fold_fits

    # Four segments of two tiles each along a line, 128-px blocks: segments 0, 2 in fold 0, 1, 3 in 1.
    x = np.array([20.0, 40, 150, 170, 280, 300, 410, 430])
    centres = np.column_stack([x, np.full(8, 10.0)])
    fold = (np.floor(x / 128).astype(int)) & 1
    tile_seg = np.repeat(np.arange(4), 2)
    (got,) = other_fold_fits(centres, fold, tile_seg, np.arange(4), (np.array([10.0, 20, 30, 40]),), 128.0,
                             n_near=2)
    # Fold 0's tiles get the median of fold 1's segments (20, 40), fold 1's of fold 0's (10, 30).
    assert np.allclose(got[fold == 0], 30.0) and np.allclose(got[fold == 1], 20.0), got


def test_the_margins_are_chosen_on_one_fold_and_measured_on_the_other():
    img, _ = scene_image(44, occluder="pole", size=(640, 480), penumbra_px=4, penumbra_end_px=60,
                         texture_amplitude=0.02)
    seg, _, _ = segment_pairs(img)
    mg = seg.margins
    assert mg.fold_block_px is not None and len(mg.chosen_sigmas) == 2
    assert {s[0] for s in mg.steps} == {0, 1}  # each fold stepped on its own
    finite = np.isfinite(mg.tile_lit_px)
    assert finite.sum() >= seg.evidence.counts()["accepted"] and np.all(mg.tile_shadow_px[finite] > 0)
    d = mg.as_dict()
    assert d["choice_ln_k"] == mg.choice_ln_k >= 0
    assert abs(mg.sd_ln_k ** 2 - (mg.last_change_ln_k ** 2 + mg.tail_ln_k ** 2 + mg.choice_ln_k ** 2)) < 1e-15


def test_bands_chosen_on_textured_ground_do_not_follow_its_texture():
    """benchmarks/bench_band_selection.py's worst scene (1600x1200, 15 % texture): the bands the textured
    image chose, against those of the same scene rendered without texture, both measured on the textured
    image.  Stepping and measuring on the same tiles followed the texture outward, +3.1 % in k; chosen on
    one fold and measured on the other, with the tiles' margins from the other fold's fits, +1.2 %."""
    import math

    from sunshade.image.segment.bands import albedo_trend, paired_bands

    scene = dict(occluder="blob", albedo=0.25, albedo_gradient=0.1, sun_zenith_deg=30.0, penumbra_px=10.0,
                 size=(1600, 1200), noise="none")
    img, _ = scene_image(5003, texture_amplitude=0.15, **scene)
    img0, _ = scene_image(5003, texture_amplitude=0.0, **scene)
    seg, smp, _ = segment_pairs(img)
    seg0, _, _ = segment_pairs(img0)
    cam = img.camera_to_xyz
    own = paired_bands(seg, smp, cam, gradient=albedo_trend(seg, smp, cam)).ratio
    flat = paired_bands(seg0, smp, cam, gradient=albedo_trend(seg0, smp, cam)).ratio
    assert abs(math.log(own / flat)) < 0.015, math.log(own / flat)
