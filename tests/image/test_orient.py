"""Orientation: viewer <-> sensor rectangles and arrays, against numpy's own rotations (EXIF's definitions)."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.orient import (
    EXIF_TO_FLIP,
    flip_of,
    orientation_of_flip,
    sensor_to_viewer_rect,
    to_sensor,
    to_viewer,
    viewer_shape,
    viewer_to_sensor_rect,
)

#: What a viewer shows for each EXIF Orientation, written with numpy's rotations (CIPA DC-008 table).
VIEWER = {
    1: lambda a: a,
    2: lambda a: a[:, ::-1],
    3: lambda a: np.rot90(a, 2),
    4: lambda a: a[::-1],
    5: lambda a: a.T,
    6: lambda a: np.rot90(a, -1),
    7: lambda a: np.rot90(a, 2).T,
    8: lambda a: np.rot90(a, 1),
}


def test_libraw_flip_table():
    assert EXIF_TO_FLIP == {1: 0, 2: 1, 3: 3, 4: 2, 5: 4, 6: 6, 7: 7, 8: 5}
    assert all(orientation_of_flip(flip_of(o)) == o for o in range(1, 9))
    assert flip_of(0) == 0 and flip_of("x") == 0 and flip_of(9) == 0


@pytest.mark.parametrize("orientation", range(1, 9))
def test_arrays_turn_as_a_viewer_does(orientation):
    a = np.arange(7 * 11).reshape(7, 11)
    v = to_viewer(a, orientation)
    assert np.array_equal(v, VIEWER[orientation](a))
    assert v.shape == viewer_shape(a.shape, orientation)
    assert np.array_equal(to_sensor(v, orientation), a)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_rectangles_select_the_same_pixels(orientation):
    rng = np.random.default_rng(orientation)
    sensor = np.arange(7 * 11).reshape(7, 11)
    viewer = VIEWER[orientation](sensor)
    vh, vw = viewer.shape
    for _ in range(50):
        x, y = int(rng.integers(0, vw)), int(rng.integers(0, vh))
        w, h = int(rng.integers(1, vw - x + 1)), int(rng.integers(1, vh - y + 1))
        sx, sy, sw, sh = viewer_to_sensor_rect((x, y, w, h), orientation, sensor.shape)
        picked = set(viewer[y:y + h, x:x + w].ravel().tolist())
        assert picked == set(sensor[sy:sy + sh, sx:sx + sw].ravel().tolist())
        assert sensor_to_viewer_rect((sx, sy, sw, sh), orientation, sensor.shape) == (x, y, w, h)
