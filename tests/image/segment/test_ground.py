"""sunshade.image.segment.ground: a fisheye's image circle and the sky are not ground."""

from __future__ import annotations

import numpy as np

from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.samples import cell_samples
from sunshade.image.segment.core import segment
from tests.image.conftest import scene_image


def _cells(img):
    s = cell_samples(img, 1)
    y = camera_to_luminance(s.rgb, img.camera_to_xyz.astype(np.float32))
    return s, y, ~(s.clipped | s.floor | s.nonfinite)


def test_image_circle_is_found_where_the_scene_put_it():
    from sunshade.image.segment.ground import image_circle

    img, res = scene_image(7, size=(640, 480), occluder="blob", image_circle=0.9)
    _, y, used = _cells(img)
    circle, outside = image_circle(y, used, 2.0)
    assert circle is not None
    cx, cy, r = circle
    assert abs(cx - 320) < 6 and abs(cy - 240) < 6
    assert abs(r - 0.9 * 240) < 0.03 * 240, circle
    # Everything outside the circle is excluded, with a margin inside it for the lens's falloff.
    assert outside[0, 0] and outside[-1, -1] and not outside[120, 160]


def test_no_image_circle_in_an_ordinary_frame():
    from sunshade.image.segment.ground import image_circle

    img, _ = scene_image(7, size=(640, 480), occluder="blob")
    _, y, used = _cells(img)
    circle, outside = image_circle(y, used, 2.0)
    assert circle is None and not outside.any()


def test_the_sky_band_is_excluded_from_the_ground():
    img, res = scene_image(8, size=(640, 480), occluder="blob", sky_fraction=0.3, texture_amplitude=0.12)
    seg, _ = segment(img)
    g = seg.ground
    assert g.circle is None
    # The top rows (inside the frame border, 4 cells) are sky, the bottom ones ground; no
    # measured band is in the sky.
    assert g.sky[4:30, 4:-4].mean() > 0.9 and not g.sky[-60:].any()
    assert not (seg.lit_band & g.sky).any() and not (seg.shadow_band & g.sky).any()
    assert seg.excluded["sky"] > 0
