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
