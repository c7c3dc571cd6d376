"""sunshade.image.segment.margins: the measured penumbra width and the margins it sets."""

from __future__ import annotations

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
