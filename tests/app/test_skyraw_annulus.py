"""The tiles the image circle's rim can cut: the per-row runs are the whole-box test, tile for tile."""

from __future__ import annotations

import numpy as np

from sunshade.app.skyraw import _annulus_tiles


def _box(x, y, rows, cols, r):
    """The whole-box test the runs replace."""
    r0, c0 = int(rows[0]), int(cols[0])
    d2 = np.square(x[c0:cols[-1] + 1])[None, :] + np.square(y[r0:rows[-1] + 1])[:, None]
    near = (d2 < (r + 0.75) ** 2) & (d2 > max(r - 0.75, 0.0) ** 2)
    ii, jj = np.nonzero(near)
    return ii + r0, jj + c0


def _args(h, w, cx, cy, r):
    x, y = np.arange(w) + 0.5 - cx, np.arange(h) + 0.5 - cy
    return x, y, np.flatnonzero(np.abs(y) < r + 0.75), np.flatnonzero(np.abs(x) < r + 0.75), r


def test_known_ring():
    # Centre (2, 2) on a 4 x 4 grid, r = 1: tile centres at squared distance 0.5 and 2.5
    # lie in (0.0625, 3.0625), the corners' 4.5 does not.
    ii, jj = _annulus_tiles(*_args(4, 4, 2.0, 2.0, 1.0))
    assert ii.size == 12
    assert not {(0, 0), (0, 3), (3, 0), (3, 3)} & set(zip(ii.tolist(), jj.tolist()))


def test_runs_are_the_box_test():
    rng = np.random.default_rng(5)
    checked = 0
    for it in range(1500):
        h, w = (int(v) for v in rng.integers(1, 120, 2))
        cx, cy = rng.uniform(-20, w + 20), rng.uniform(-20, h + 20)
        if it % 10 == 0:  # centres on tile edges and centres: squared distances on the bounds
            cx, cy = round(cx) + 0.5 * (it % 3), float(round(cy))
        r = float(rng.choice([rng.uniform(0, 0.8), rng.uniform(0, 100),
                              rng.integers(0, 60) + rng.choice([0.0, 0.25, 0.75, -0.25])]))
        args = _args(h, w, cx, cy, r)
        if args[2].size == 0 or args[3].size == 0:
            continue
        (a0, a1), (b0, b1) = _box(*args), _annulus_tiles(*args)
        assert np.array_equal(a0, b0) and np.array_equal(a1, b1), (h, w, cx, cy, r)
        checked += 1
    assert checked > 1000
