"""The fisheye's image circle, found to a fraction of a pixel."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.errors import RegionError
from sunshade.image.circle import detect_image_circle


def _disc(h, w, cx, cy, r, sub=8):
    """A lit disc with exact pixel coverage (sub x sub samples per pixel) and a sky gradient."""
    o = (np.arange(sub) + 0.5) / sub
    yy = (np.arange(h)[:, None] + o[None, :]).reshape(-1)
    xx = (np.arange(w)[:, None] + o[None, :]).reshape(-1)
    inside = ((xx[None, :] - cx) ** 2 + (yy[:, None] - cy) ** 2) <= r * r
    cover = inside.reshape(h, sub, w, sub).mean(axis=(1, 3))
    Y, X = np.mgrid[0:h, 0:w]
    return cover * (1000.0 + 3.0 * X)


def test_circle_found_to_a_tenth_of_a_pixel():
    lum = _disc(300, 420, 205.3, 151.7, 131.4)
    c = detect_image_circle(lum)
    assert (c.cx, c.cy, c.radius) == pytest.approx((205.3, 151.7, 131.4), abs=0.1)
    assert c.rms_px < 0.2


def test_circle_cut_by_the_frame():
    lum = _disc(240, 400, 200.0, 120.0, 150.0)  # top and bottom cut off
    c = detect_image_circle(lum)
    assert (c.cx, c.cy, c.radius) == pytest.approx((200.0, 120.0, 150.0), abs=0.15)


def test_full_frame_image_has_no_circle():
    assert detect_image_circle(np.full((50, 80), 5.0)) is None


def test_not_a_disc_and_black_are_region_errors():
    lum = np.zeros((100, 100))
    lum[20:80, 10:30] = 1.0
    lum[40:50, 30:90] = 1.0
    with pytest.raises(RegionError, match="not a disc"):
        detect_image_circle(lum)
    with pytest.raises(RegionError, match="black"):
        detect_image_circle(np.zeros((10, 10)))
