"""sunshade.physics.colours: chromaticity and CCT of the sun's and the sky's light."""

from __future__ import annotations

import math

import pytest


def test_colours_warn_when_the_sun_is_bluer_than_the_sky():
    pytest.importorskip("colour")
    import colour

    from sunshade.physics.colours import illumination_colours

    sky = colour.xy_to_XYZ(colour.temperature.CCT_to_xy_CIE_D(5000.0))
    sun = colour.xy_to_XYZ(colour.temperature.CCT_to_xy_CIE_D(9000.0)) * 4
    out = illumination_colours(sun + sky, sky, diffuse_lit=math.pi, diffuse_shadow=math.pi)
    assert out["sun_warmer_than_sky"] is False and out["warnings"]
