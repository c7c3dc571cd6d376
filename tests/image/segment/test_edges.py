"""sunshade.image.segment.edges: the distance transform near the edges equals the whole frame's."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.segment.edges import edt_near_edges


@pytest.mark.parametrize("shape", ["blob", "stripe", "none", "all"])
def test_edt_near_edges_equals_the_whole_frame_transform(shape):
    """The boundary-box transform gives the whole-grid distances, and valid nearest cells."""
    from scipy import ndimage

    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[:300, :400]
    mask = {"blob": (yy - 150) ** 2 + (xx - 220) ** 2 > 60 ** 2,
            "stripe": np.abs(xx - 100) > 12,
            "none": np.ones((300, 400), dtype=bool),
            "all": np.zeros((300, 400), dtype=bool)}[shape]
    if shape == "blob":
        mask &= rng.random(mask.shape) > 0.001  # specks far from the edge grow the box
    for unit, max_px in ((1.0, 20.0), (8.0, 136.0)):
        d, idx = edt_near_edges(mask, unit, max_px)
        ref = ndimage.distance_transform_edt(mask, sampling=unit) if (~mask).any() else np.full(mask.shape, np.inf)
        ref = np.where(ref <= max_px, ref, np.inf)
        np.testing.assert_array_equal(d, ref)
        np.testing.assert_array_equal(idx[:, ~mask], np.indices(mask.shape)[:, ~mask])  # a False cell: itself
        np.testing.assert_array_equal(idx[:, ~np.isfinite(d)], -1)
        fin = np.isfinite(d) & mask
        r, c = idx[0][fin], idx[1][fin]
        assert not mask[r, c].any()
        rr, cc = np.nonzero(fin)
        np.testing.assert_allclose(np.hypot((rr - r) * unit, (cc - c) * unit), d[fin], rtol=1e-12)
