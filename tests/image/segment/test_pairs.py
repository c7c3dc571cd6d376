"""sunshade.image.segment.pairs: lit/shadow tile pairs along the edge, and a shadow too small for them."""

from __future__ import annotations

import pytest

from sunshade.errors import RegionError
from sunshade.image.segment.core import segment
from tests.image.conftest import scene_image


def test_shadow_too_small_for_the_margin_fails_clearly():

    # 480x360: a 320x240 pole's shadow has too few edge segments to be verified at all.
    img, _ = scene_image(4, occluder="pole", size=(480, 360), penumbra_px=2)
    with pytest.raises(RegionError, match="too small or too thin for the margin"):
        segment(img, penumbra_margin_px=60)
