"""The image circle's level line: the fast partition is numpy's percentile-and-median expression, bit for bit."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sunshade.image.circle import _first_in_rows, _first_true, _upper_median, detect_image_circle


def _old_level(lum) -> float:
    """The expression the partition replaces."""
    pos = lum[lum > 0]
    pos = pos[pos < np.inf]
    return float(np.median(pos[pos >= np.percentile(pos, 50)]))


def _new_level(lum) -> float:
    flat = lum.ravel()
    n_inf = int(np.count_nonzero(flat == np.inf))
    return _upper_median(flat, int(np.count_nonzero(flat <= 0)), int(np.count_nonzero(flat > 0)) - n_inf)


#: Few distinct values (many ties), the specials, and neighbouring floats (where the
#: percentile's midpoint rounds onto one of its two values).
_SPECIAL = [0.0, -0.0, -1.0, np.nan, np.inf, -np.inf, 1.0, 2.0, 3.0, 1e-30, 3e38,
            float(np.nextafter(np.float32(1), np.float32(2))), float(np.nextafter(1.0, 2.0))]


@settings(max_examples=600, deadline=None)
@given(values=st.lists(st.one_of(st.sampled_from(_SPECIAL), st.floats(-5, 5, width=32),
                                 st.integers(0, 4).map(float)), min_size=1, max_size=41),
       dtype=st.sampled_from([np.float32, np.float64]), shape2=st.booleans())
def test_level_is_the_old_expression_bit_for_bit(values, dtype, shape2):
    with np.errstate(over="ignore"):
        lum = np.asarray(values, dtype=dtype)
    if shape2 and lum.size % 2 == 0:
        lum = lum.reshape(2, -1)
    if not ((lum > 0) & (lum < np.inf)).any():
        return
    with np.errstate(over="ignore"):  # 3e38 + 3e38 in float32, alike in both
        old, new = _old_level(lum), _new_level(lum)
    assert old == new or (np.isnan(old) and np.isnan(new)), (lum, old, new)


def test_level_known_answers():
    # Positive finite 1, 2, 2, 2, 5, 7: the percentile is 2 (tied), the top part 2, 2, 2, 5, 7.
    assert _new_level(np.array([0.0, np.nan, np.inf, 7.0, 2.0, -1.0, 2.0, 5.0, 1.0, 2.0])) == 2.0
    assert _new_level(np.array([4.0, 1.0, 3.0, 2.0], dtype=np.float32)) == 3.5  # above 2.5: 3, 4
    assert _new_level(np.array([5.0, 1.0, 3.0, 2.0, 4.0])) == 4.0  # from 3 on: 3, 4, 5
    assert _new_level(np.array([np.inf, 0.0, 6.0])) == 6.0


def test_level_on_a_large_tied_frame_odd_and_even():
    rng = np.random.default_rng(7)
    for n in (200_001, 200_000):
        for dtype in (np.float32, np.float64):
            lum = (rng.integers(-50, 300, n) * 0.37).astype(dtype)
            lum[rng.random(n) < 0.01] = np.nan
            lum[rng.random(n) < 0.001] = np.inf
            assert _new_level(lum) == _old_level(lum)


def test_circle_unchanged_with_inf_and_nan_in_the_surround():
    y, x = np.mgrid[0:200, 0:301]
    lum = np.where((x - 151.3) ** 2 + (y - 98.6) ** 2 <= 90.0 ** 2, 1000.0 + x, 0.0).astype(np.float32)
    lum[3, 5], lum[190, 290], lum[10, 280], lum[100, 150] = np.nan, np.inf, np.inf, np.nan
    c = detect_image_circle(lum)
    assert c == detect_image_circle(lum, level=0.02 * _old_level(lum))
    assert abs(c.cx - 151.3) < 0.6 and abs(c.cy - 98.6) < 0.6 and abs(c.radius - 90.0) < 0.6


def test_row_scans_are_argmax():
    rng = np.random.default_rng(11)
    for _ in range(200):
        h, w = (int(v) for v in rng.integers(1, 150, 2))
        lit = rng.random((h, w)) < rng.random() * 0.05
        for m in (lit, lit.T, lit[:, ::-1], lit.T[:, ::-1], np.asfortranarray(lit)):
            assert np.array_equal(_first_in_rows(m), np.argmax(m, axis=1))
        assert np.array_equal(_first_true(lit, block=int(rng.integers(1, 70))), np.argmax(lit, axis=0))
