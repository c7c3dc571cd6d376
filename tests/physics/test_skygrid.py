"""sunshade.physics.skygrid: the exact solid angle and cosine weight of every panorama pixel.

Latitude-longitude bands integrate a uniform sky exactly at any resolution (the usual shortcuts do
not); fisheye projections cover the hemisphere.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sunshade.app.sky import measure_sky
from sunshade.physics.skygrid import (
    camera_rotation,
    check_fisheye,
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


# ------------------------------------------------------------------ lenses: rectilinear, circle, tilt


def test_rectilinear_frame_solid_angle_is_the_pyramids():
    # A square frame spanning ±a on both axes subtends 4 arcsin(sin² a).
    g = fisheye_grid(120, 120, projection="rectilinear", fov_deg=90)
    a = math.radians(45)
    assert g.solid_angle.sum() == pytest.approx(4 * math.asin(math.sin(a) ** 2), rel=1e-5)
    assert np.isfinite(g.zenith).all() and np.nanmax(g.zenith) < math.pi / 2
    with pytest.raises(ValueError, match="rectilinear"):
        check_fisheye("rectilinear", 179.5)


def test_circle_given_moves_and_scales_the_image():
    # A 180° equisolid circle of radius 40 px centred off the frame's centre: still 2π sr.
    g = fisheye_grid(100, 160, projection="equisolid", fov_deg=180, circle=(70.0, 45.0, 40.0))
    assert g.solid_angle.sum() == pytest.approx(2 * math.pi, rel=1e-4)
    assert g.circle_radius_px == 40.0
    assert np.isnan(g.zenith[0, 159]) and g.zenith[45, 70] < 0.05
    # A full-frame fisheye: the circle is larger than the frame, only what the frame holds counts.
    big = fisheye_grid(100, 100, projection="equisolid", fov_deg=180, circle=(50.0, 50.0, 70.0))
    assert 0 < big.solid_angle.sum() < 2 * math.pi


def test_tilted_camera_sees_a_lune_of_sky_and_the_ground_drops_out():
    # A 180° lens tilted by t sees sky over a lune of 2(π − t) sr; the rest is ground.
    t = math.radians(30)
    g = fisheye_grid(200, 200, projection="equisolid", fov_deg=180, tilt_deg=30, tilt_azimuth_deg=90)
    assert g.solid_angle.sum() == pytest.approx(2 * math.pi, rel=1e-4)
    assert g.upper_solid_angle.sum() == pytest.approx(2 * (math.pi - t), rel=2e-3)
    # The optical axis looks 30° from the zenith toward the east.
    i, j = 100, 100
    assert math.degrees(g.zenith[i, j]) == pytest.approx(30, abs=0.5)
    assert math.degrees(g.azimuth[i, j]) == pytest.approx(90, abs=1.0)


def test_camera_rotation_takes_the_zenith_to_the_axis():
    r = camera_rotation(40, 200)
    axis = r @ np.array([0.0, 0.0, 1.0])
    assert axis[2] == pytest.approx(math.cos(math.radians(40)))
    assert math.degrees(math.atan2(axis[0], axis[1])) % 360 == pytest.approx(200)
    assert r @ r.T == pytest.approx(np.eye(3))


def test_lens_directions_takes_scalars_as_arrays_of_one():
    from sunshade.physics.skygrid import lens_directions

    one = lens_directions(10.0, 5.0, "equisolid", 100.0, math.pi / 2, 0.3, None)
    arr = lens_directions(np.array([10.0]), np.array([5.0]), "equisolid", 100.0, math.pi / 2, 0.3, None)
    for s, a in zip(one, arr):
        assert float(s) == a[0]
