"""sunshade.image.segment.profiles: cells keyed by edge tile and distance, each segment's fitted profile."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from sunshade.image.segment.profiles import BinnedSums, cell_blur_sigma_px, fit_profiles


def _sums(sigma_px, x0_px, unit, nbins=40, lo=100.0, hi=700.0, n=50):
    """Binned sums of an exact erf edge profile, one segment."""
    j = np.arange(nbins)
    x_lit = (j + 0.5) * unit
    x_sh = -(j + 0.5) * unit
    y_lit = lo + (hi - lo) * ndtr((x_lit - x0_px) / sigma_px)
    y_sh = lo + (hi - lo) * ndtr((x_sh - x0_px) / sigma_px)
    count = np.full((1, 2, nbins), float(n))
    x = np.stack([x_sh, x_lit])[None] * n
    y = np.stack([y_sh, y_lit])[None] * n
    rgb = np.repeat(y[..., None], 3, axis=-1)
    return BinnedSums(count=count, x=x, y=y, y2=y * y / n, rgb=rgb)


@pytest.mark.parametrize("sigma,x0", [(3.0, 0.0), (8.0, -2.0), (15.0, 3.0)])
def test_erf_fit_recovers_sigma_and_centre(sigma, x0):
    p = fit_profiles(_sums(sigma, x0, 2.0), 2.0)
    assert p.fitted[0]
    assert abs(p.sigma_cells_px[0] / sigma - 1) < 0.05, p.sigma_cells_px
    assert abs(p.x0_px[0] - x0) < 0.2 * sigma + 0.5
    assert abs(p.shadow_level[0] - 100) < 5 and abs(p.lit_level[0] - 700) < 5
    assert p.overshoot[0] < 0.01  # a monotone ramp (the fit's grid leaves a few parts in a thousand)


def test_cells_blur_is_their_box_and_quantised_distance():
    assert cell_blur_sigma_px(2.0) == pytest.approx(2.0 / np.sqrt(6.0))
