"""sunshade.app.sky: measuring the sun and sky of a panorama.

Analytic skies integrated to second order, the sun recovered from a synthetic panorama (across
the seam, rotated, clipped and filled from a measured illuminance), and the real sample panoramas.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.app.sky import measure_panorama, measure_sky
from sunshade.errors import PhysicsError
from sunshade.physics.skygrid import (
    fisheye_grid,
    latlong_band_edges,
    latlong_grid,
)
from sunshade.physics.skymodel import cie_relative_luminance
from tests.conftest import CIE_CLEAR, OMEGA_SUN, sample, srgb_y, synthetic_panorama


@pytest.mark.parametrize("rows", [8, 16, 1024])
def test_cosine_sky_flux_exact_and_irradiance_second_order(rows):
    """L = L0 cos θ stored as band averages: the flux πL0 is exact; E converges as h²."""
    L0 = 3.0
    edges = latlong_band_edges(rows)
    t, b = np.minimum(edges[:-1], np.pi / 2), np.minimum(edges[1:], np.pi / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        avg = np.where(b > t, L0 * 0.5 * (np.sin(b) ** 2 - np.sin(t) ** 2) / (np.cos(t) - np.cos(b)), 0.0)
    img = np.broadcast_to(avg[:, None], (rows, 2 * rows)).copy()
    m = measure_sky(img, latlong_grid(rows, 2 * rows))
    assert m.sky_mean_luminance * 2 * np.pi == pytest.approx(np.pi * L0, rel=1e-12)
    err = m.total_irradiance_horizontal / (2 * np.pi * L0 / 3) - 1
    if rows < 1024:
        # The same image on a 4x finer grid (values repeated): the exact weights
        # of the sub-bands add up to the coarse ones, so the answer is unchanged.
        fine = np.repeat(np.repeat(img, 4, axis=0), 4, axis=1)
        m4 = measure_sky(fine, latlong_grid(4 * rows, 8 * rows))
        assert m4.total_irradiance_horizontal == pytest.approx(m.total_irradiance_horizontal, rel=1e-12)
    assert abs(err) < 2.0 / rows ** 2


def _cie_reference(sun_zenith, sun_azimuth):
    from scipy import integrate

    def f(th, ph):
        lum = float(cie_relative_luminance(th, ph, sun_zenith, sun_azimuth, CIE_CLEAR))
        return lum * math.cos(th) * math.sin(th)

    val, _ = integrate.dblquad(f, sun_azimuth - math.pi, sun_azimuth + math.pi, 0, math.pi / 2,
                               epsabs=1e-11, epsrel=1e-11)
    return val


def _cie_image(rows, sun_zenith, sun_azimuth):
    g = latlong_grid(rows, 2 * rows)
    return cie_relative_luminance(g.zenith, g.azimuth, sun_zenith, sun_azimuth, CIE_CLEAR), g


@pytest.mark.slow
def test_cie_clear_sky_converges_at_second_order():
    sz, saz = math.radians(50), math.radians(100)
    ref = _cie_reference(sz, saz)
    errs = []
    for rows in (64, 256, 1024):
        img, g = _cie_image(rows, sz, saz)
        m = measure_sky(img, g, threshold=1e6)
        errs.append(abs(m.total_irradiance_horizontal / ref - 1))
    assert errs[-1] < 1e-6
    assert errs[0] / errs[1] > 8 and errs[1] / errs[2] > 8


def test_fisheye_narrow_field_reports_coverage():
    g = fisheye_grid(64, 96, projection="equisolid", fov_deg=120)
    assert g.solid_angle.sum() == pytest.approx(2 * np.pi * (1 - math.cos(math.radians(60))), rel=3e-5)
    m = measure_sky(np.ones(g.shape), g)
    assert m.hemisphere_coverage == pytest.approx(0.5, rel=1e-4)
    assert any("covers" in w for w in m.warnings)


# ------------------------------------------------------------------------------------ sun recovery


def test_synthetic_sun_recovered():
    pano, sky_only, grid, l_sun = synthetic_panorama()
    m = measure_sky(pano, grid, keep_arrays=True)
    assert m.sun_found and not m.sun_clipped
    pitch = 180 / grid.shape[0]
    assert m.sun_zenith_deg == pytest.approx(40.0, abs=pitch / 2)
    assert m.sun_azimuth_deg == pytest.approx(120.0, abs=pitch)
    # The sun's flux normal to it is L Ω (the sky under the sun's pixels adds ~1e-4).
    assert m.sun_irradiance_normal == pytest.approx(l_sun * OMEGA_SUN, rel=1e-3)
    assert m.sun_luminance == pytest.approx(l_sun, rel=1e-3)
    # The sky's mean luminance: the unpainted sky off the sun's pixels, and the ring's
    # median (the sky behind the sun) on them.
    y = sky_only @ srgb_y()
    up = grid.upper_solid_angle > 0
    keep = up & ~m.sun_mask
    b = m.sun_background_luminance
    om = grid.upper_solid_angle
    l_sky = (np.sum((y * om)[keep]) + b * np.sum(om[up & m.sun_mask])) / np.sum(om[up])
    assert m.sky_mean_luminance == pytest.approx(l_sky, rel=1e-9)
    # ... which is the whole sky's mean, the sun's pixels interpolated.
    assert m.sky_mean_luminance == pytest.approx(np.sum((y * om)[up]) / np.sum(om[up]), rel=1e-3)
    assert m.sun_sky_luminance_ratio == pytest.approx(l_sun / l_sky, rel=1e-3)
    # The apparent disc is at least a pixel, so rho with it is lower.
    assert m.sun_apparent_solid_angle_sr >= OMEGA_SUN
    assert m.sun_sky_luminance_ratio_apparent < m.sun_sky_luminance_ratio
    assert m.sun_irradiance_horizontal + m.sky_irradiance_horizontal == pytest.approx(
        m.total_irradiance_horizontal, rel=1e-12)
    e_sky = np.sum((y * grid.cosine_weight)[keep]) + b * np.sum(grid.cosine_weight[m.sun_mask])
    assert m.sky_irradiance_horizontal == pytest.approx(e_sky, rel=1e-9)


def test_large_sun_apparent_solid_angle_is_an_upper_bound_that_tightens():
    omega = 3e-3  # a 3.5° disc, several pixels across
    excess = []
    for rows in (256, 512):
        pano, _, grid, l_sun = synthetic_panorama(rows=rows, omega=omega, sun_over_zenith=1e4)
        m = measure_sky(pano, grid, threshold=100)
        assert m.sun_apparent_solid_angle_sr >= omega
        assert m.sun_irradiance_normal == pytest.approx(l_sun * omega, rel=2e-3)
        excess.append(m.sun_apparent_solid_angle_sr - omega)
    # The excess is the ring of pixels the edge cuts: it shrinks with the pixel size.
    assert excess[1] < 0.7 * excess[0]


def test_sun_across_the_seam_and_rotation():
    pano, _, grid, _ = synthetic_panorama(sun_azimuth_deg=180.0, rotate_deg=0.0)
    m = measure_sky(pano, grid)
    assert m.sun_found
    assert min(abs(m.sun_azimuth_deg - 180.0), abs(m.sun_azimuth_deg + 180.0)) < 1.0
    # Rotating the azimuth origin moves the answer, not the pixels' meaning.
    pano2, _, grid2, _ = synthetic_panorama(sun_azimuth_deg=200.0, rotate_deg=30.0)
    m2 = measure_sky(pano2, grid2)
    assert m2.sun_azimuth_deg == pytest.approx(200.0, abs=1.0)
    assert m2.sun_centroid_px[0] == pytest.approx((200 - 30 + 180) / 360 * grid2.shape[1], abs=1.0)


def test_clipped_sun_detected_and_filled():
    pano, _, grid, _ = synthetic_panorama(sun_over_zenith=2e5)
    truth = measure_sky(pano, grid)
    peak = pano.max()
    clipped = np.minimum(pano, 0.02 * peak)
    m = measure_sky(clipped, grid)
    assert m.sun_clipped and any("flat top" in r for r in m.clip_reasons)
    assert m.sun_irradiance_horizontal < truth.sun_irradiance_horizontal
    assert any("measured-illuminance" in w for w in m.warnings)
    filled = measure_sky(clipped, grid, measured_illuminance=truth.total_irradiance_horizontal)
    assert filled.total_irradiance_horizontal == pytest.approx(truth.total_irradiance_horizontal, rel=1e-12)
    # Exact but for the sky behind the sun: a ring's median around a centroid the clipping
    # moves by a fraction of a pixel (the sky there is 1e-4 of the sun's flux).
    assert filled.sun_irradiance_horizontal == pytest.approx(truth.sun_irradiance_horizontal, rel=1e-4)
    assert filled.sun_fill_factor > 1
    with pytest.raises(PhysicsError, match="below what the panorama"):
        measure_sky(clipped, grid, measured_illuminance=1e-3 * truth.sky_irradiance_horizontal)


def test_clip_at_format_maximum():
    pano, _, grid, _ = synthetic_panorama()
    top = float(pano.max())
    m = measure_sky(pano, grid, format_max=top)
    assert m.sun_clipped and any("file's maximum" in r for r in m.clip_reasons)


def test_dark_panorama_is_a_physics_error():
    with pytest.raises(PhysicsError, match="black"):
        measure_sky(np.zeros((8, 16)), latlong_grid(8, 16))


def test_no_compact_sun_is_reported():
    # A bright band across the sky is not a sun, however bright.
    img = np.ones((64, 128))
    img[10:14, :] = 1e5
    m = measure_sky(img, latlong_grid(64, 128))
    assert not m.sun_found and m.sun_sky_luminance_ratio is None
    assert any("not compact" in w for w in m.warnings)


# ---------------------------------------------------------------------------------- real panoramas


@pytest.mark.samples
@pytest.mark.parametrize("name, elevation", [("rooitou-park-sky-1k.hdr", (5, 20)),
                                             ("kerner-parking-latlong.exr", (10, 35))])
def test_real_panoramas(name, elevation):
    m = measure_panorama(sample(name))
    assert m.shape == (512, 1024)  # the EXR's MIP level 0, not a reduced level
    assert m.sun_found
    assert elevation[0] < 90 - m.sun_zenith_deg < elevation[1]
    assert abs(m.energy_budget_residual) < 1e-9
    assert m.sun_irradiance_horizontal + m.sky_irradiance_horizontal == pytest.approx(
        m.total_irradiance_horizontal, rel=1e-9)
    assert 0 < m.sun_fraction < 1
    assert m.sun_sky_luminance_ratio > m.sun_sky_luminance_ratio_apparent > 0
    assert m.sun_apparent_solid_angle_sr > OMEGA_SUN


@pytest.mark.samples
def test_kerner_sun_core_is_flagged_and_up_direction_read():
    m = measure_panorama(sample("kerner-parking-latlong.exr"))
    assert m.up == "y"  # from the file's oiio:updirection
    assert m.sun_clipped and any("desaturated" in r for r in m.clip_reasons)
    mz = measure_panorama(sample("kerner-parking-latlong.exr"), up="z")
    x, y, z = m.sun_direction_file
    assert mz.sun_direction_file == pytest.approx((x, -z, y))
    # y-up: the sun is above the horizon, so +y.
    assert y == pytest.approx(math.cos(math.radians(m.sun_zenith_deg)))


@pytest.mark.samples
def test_rooitou_unclipped():
    m = measure_panorama(sample("rooitou-park-sky-1k.hdr"))
    assert not m.sun_clipped


# ------------------------------------------------------------------------------------ not the sun


def test_a_lamp_far_larger_than_the_sun_is_not_the_sun():
    # An indoor studio light: 58x the sun's solid angle (a 2° disc) at 50.7° elevation.
    pano, _, grid, _ = synthetic_panorama(rows=512, sun_zenith_deg=39.3, omega=58 * OMEGA_SUN,
                                          sun_over_zenith=1e4)
    m = measure_sky(pano, grid)
    assert not m.sun_found and m.sun_sky_luminance_ratio is None
    # Its pixels cover a little more than the disc (the pixels its edge cuts).
    assert len(m.not_sun) == 1 and "x the sun's solid angle" in m.not_sun[0]
    assert "not the sun" in m.to_dict()["not_sun"][0]
    # The same source is the sun when the lens is known to spread it that much.
    assert measure_sky(pano, grid, lens_spread_deg=3.0).sun_found


def test_a_bright_source_below_the_horizon_is_not_the_sun():
    pano, _, grid, _ = synthetic_panorama(rows=256, sun_zenith_deg=120.0, sun_over_zenith=1e5)
    m = measure_sky(pano, grid)
    assert not m.sun_found
    assert any("below the horizon" in w for w in m.not_sun)
    assert any("below the horizon" in w for w in m.warnings)
