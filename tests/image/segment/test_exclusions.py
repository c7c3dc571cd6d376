"""sunshade.image.segment.exclusions: the border, specular and penumbra exclusions, counted."""

from __future__ import annotations

import numpy as np

from sunshade.image.segment.core import segment
from tests.image.conftest import scene_image


def test_rejections_are_counted():

    img, _ = scene_image(9, occluder="blob", size=(480, 360), texture_amplitude=0.02)
    m = img.mosaic.copy()
    # A specular hot spot on the lit ground and a clipped blob, both away from the shadow.
    m[20:36, 20:36] = np.minimum(m[20:36, 20:36].astype(np.int64) * 6, 15600).astype(np.uint16)
    m[300:312, 400:412] = 15600
    img.mosaic = m
    seg, _ = segment(img)
    ex = seg.excluded
    assert ex["specular"] > 0 and ex["border"] > 0 and ex["penumbra"] > 0
    rim = int(np.ceil(seg.border_px / seg.unit))
    assert not (seg.lit_band & (np.arange(seg.lit.shape[0])[:, None] < rim)).any()
    hot = np.zeros(seg.lit.shape, dtype=bool)
    hot[10:18, 10:18] = True
    assert not (seg.lit_band & hot).any() and not (seg.lit_far & hot).any()
