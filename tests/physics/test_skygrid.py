"""sunshade.physics.skygrid: the exact solid angle and cosine weight of every panorama pixel.

Latitude-longitude bands integrate a uniform sky exactly at any resolution (the usual shortcuts do
not); fisheye projections cover the hemisphere.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sunshade.app.sky import measure_sky
from sunshade.physics.skygrid import (
    fisheye_grid,
    latlong_cosine_weights,
    latlong_grid,
    latlong_solid_angles,
)


@pytest.mark.parametrize("rows", [8, 9, 16, 17, 1024])
def test_latlong_uniform_sky_is_exact(rows):
    h, w = rows, 2 * rows
    om = latlong_solid_angles(h, w)
    up = latlong_solid_angles(h, w, upper_only=True)
    cw = latlong_cosine_weights(h, w)
    assert om.sum() * w == pytest.approx(4 * np.pi, rel=1e-12, abs=0)
    assert up.sum() * w == pytest.approx(2 * np.pi, rel=1e-12, abs=0)
    assert cw.sum() * w == pytest.approx(np.pi, rel=1e-12, abs=0)
    grid = latlong_grid(h, w)
    m = measure_sky(np.full((h, w), 2.5), grid)
    assert not m.sun_found
    assert m.total_irradiance_horizontal == pytest.approx(2.5 * np.pi, rel=1e-12, abs=0)
    assert m.sky_mean_luminance == pytest.approx(2.5, rel=1e-12, abs=0)
    assert m.sky_equivalent_luminance == pytest.approx(2.5, rel=1e-12, abs=0)


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 20000), w=st.integers(1, 64))
def test_any_resolution_is_exact(h, w):
    assert latlong_solid_angles(h, w).sum() * w == pytest.approx(4 * np.pi, rel=1e-12, abs=0)
    assert latlong_solid_angles(h, w, upper_only=True).sum() * w == pytest.approx(
        2 * np.pi, rel=1e-12, abs=0)
    assert latlong_cosine_weights(h, w).sum() * w == pytest.approx(np.pi, rel=1e-12, abs=0)


def test_endpoint_and_midpoint_grids_are_not_exact_at_16_rows():
    """The exactness above is not a property of any grid: the usual shortcuts miss."""
    h = 16
    # Endpoint grid: pixel centres on the poles (the OpenEXR envmap layout).
    t = np.arange(h) * np.pi / (h - 1)
    endpoint = 2 * np.pi * np.sum((np.cos(t) * np.sin(t))[t < np.pi / 2]) * np.pi / (h - 1)
    # Midpoint rule: cos θ sin θ Δθ Δφ at the pixel centre.
    tc = (np.arange(h // 2) + 0.5) * np.pi / h
    midpoint = 2 * np.pi * np.sum(np.cos(tc) * np.sin(tc)) * np.pi / h
    ours = latlong_cosine_weights(h, 2 * h).sum() * 2 * h
    assert abs(endpoint / np.pi - 1) > 1e-3
    assert abs(midpoint / np.pi - 1) > 1e-3
    assert abs(ours / np.pi - 1) < 1e-13


def test_thin_bands_do_not_cancel():
    # Rows a millionth of a radian tall: the product form keeps full precision.
    om = latlong_solid_angles(3_000_000, 2)
    assert om[0] > 0 and np.all(np.isfinite(om))
    assert om.sum() * 2 == pytest.approx(4 * np.pi, rel=1e-11)


@pytest.mark.parametrize("projection", ["equidistant", "equisolid", "stereographic"])
@pytest.mark.parametrize("n", [63, 128])
def test_fisheye_solid_angles(projection, n):
    g = fisheye_grid(n, n, projection=projection, fov_deg=180)
    assert g.upper_solid_angle.sum() == pytest.approx(2 * np.pi, rel=3e-5)
    assert g.cosine_weight.sum() == pytest.approx(np.pi, rel=1e-6)
    m = measure_sky(np.ones((n, n)), g)
    assert m.total_irradiance_horizontal == pytest.approx(np.pi, rel=1e-6)
    # Centre pixel looks at the zenith; the top edge of the circle at azimuth 0.
    assert g.zenith[n // 2, n // 2] < np.deg2rad(180 / n * 1.5)
    assert g.azimuth[1, n // 2] == pytest.approx(0.0, abs=0.05) or \
        g.azimuth[1, n // 2] == pytest.approx(2 * np.pi, abs=0.05)
