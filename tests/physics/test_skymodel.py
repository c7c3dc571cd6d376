"""sunshade.physics.skymodel: the CIE general skies, their integrals, tilted surfaces, and the
general model that reduces to the seed's formula (the numbers of docs/physics.md).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from sunshade.errors import PhysicsError
from sunshade.physics import radiometry
from sunshade.physics.skymodel import (
    cie_relative_luminance,
    diffuse_factors,
    sky_integrals,
    sun_sky_luminance_ratio_general,
    sun_solid_angle_general,
)


@pytest.mark.parametrize("sky_type", range(1, 16))
def test_cie_zenith_normalisation_and_symmetry(sky_type):
    rng = np.random.default_rng(sky_type)
    for zs, az_s in ((0.0, 0.0), (0.4, 1.0), (1.2, 4.0), (1.55, 2.5)):
        assert cie_relative_luminance(0.0, 0.0, zs, az_s, sky_type) == pytest.approx(1.0, rel=1e-14)
        z = rng.uniform(0, np.pi / 2, 64)
        d = rng.uniform(0, np.pi, 64)
        a = cie_relative_luminance(z, az_s + d, zs, az_s, sky_type)
        b = cie_relative_luminance(z, az_s - d, zs, az_s, sky_type)
        np.testing.assert_allclose(a, b, rtol=1e-13)  # mirror-symmetric about the solar meridian
        assert np.all(a > 0)


def test_cie_known_values():
    # Type 5 is the uniform sky: the seed's world exactly.
    z = np.linspace(0, np.pi / 2, 7)
    np.testing.assert_allclose(cie_relative_luminance(z, z, 0.7, 1.0, 5), 1.0, rtol=1e-15)
    # Type 1 (CIE standard overcast) is azimuthally uniform and about 1/3 of the zenith at the horizon.
    assert cie_relative_luminance(np.pi / 2, 0.0, 0.3, 0.0, 1) == pytest.approx(1 / 3, rel=0.01)
    a = cie_relative_luminance(0.8, np.array([0.0, 2.0, 4.0]), 0.5, 1.0, 1)
    np.testing.assert_allclose(a, a[0], rtol=1e-14)
    # Clear sky: the circumsolar region is brighter than the zenith, the anti-solar side darker.
    zs = math.radians(40)
    assert cie_relative_luminance(zs + 0.05, 0.0, zs, 0.0, 12) > 3
    assert cie_relative_luminance(zs, np.pi, zs, 0.0, 12) < 1


def _gauss_hemisphere(f, zs, az_s, weight, n=160):
    """Independent product Gauss-Legendre rule on (theta, phi), split at the sun."""
    x, w = np.polynomial.legendre.leggauss(n)

    def nodes(a, b):
        return 0.5 * (b - a) * x + 0.5 * (a + b), 0.5 * (b - a) * w

    tz = [nodes(0, zs), nodes(zs, np.pi / 2)] if 0 < zs < np.pi / 2 else [nodes(0, np.pi / 2)]
    pa = [nodes(0, az_s), nodes(az_s, 2 * np.pi)]
    total = 0.0
    for t, wt in tz:
        for p, wp in pa:
            T, P = np.meshgrid(t, p, indexing="ij")
            total += np.sum(f(T, P) * weight(T, P) * np.sin(T) * np.outer(wt, wp))
    return total


@pytest.mark.parametrize("sky_type,zen,az,tilt,surf_az", [
    (12, 35.0, 200.0, 0.0, 180.0), (12, 60.0, 250.0, 90.0, 225.0), (13, 20.0, 120.0, 45.0, 100.0),
    (1, 50.0, 180.0, 30.0, 0.0), (8, 70.0, 90.0, 60.0, 90.0)])
def test_cie_integrals_against_independent_quadrature(sky_type, zen, az, tilt, surf_az):
    zs, a = math.radians(zen), math.radians(az)
    r = sky_integrals(sky_type, zen, az, surface_tilt_deg=tilt, surface_azimuth_deg=surf_az, rtol=1e-9)

    def ell(t, p):
        return cie_relative_luminance(t, p, zs, a, sky_type)

    b, sa = math.radians(tilt), math.radians(surf_az)
    mean = _gauss_hemisphere(ell, zs, a, lambda t, p: 1.0) / (2 * np.pi)
    hor = _gauss_hemisphere(ell, zs, a, lambda t, p: np.cos(t)) / mean
    til = _gauss_hemisphere(ell, zs, a, lambda t, p: np.maximum(
        np.cos(t) * np.cos(b) + np.sin(t) * np.sin(b) * np.cos(p - sa), 0.0), n=400) / mean
    assert r.mean_over_zenith == pytest.approx(mean, rel=1e-7)
    assert r.horizontal == pytest.approx(hor, rel=1e-7)
    # The tilted plane's horizon is a kink the product rule does not follow: it converges slower.
    assert r.tilted == pytest.approx(til, rel=1e-5)


def test_cie_overcast_against_a_one_dimensional_integral():
    mpmath = pytest.importorskip("mpmath")
    a, b = 4.0, -0.7
    phi = lambda z: (1 + a * mpmath.exp(b / mpmath.cos(z))) / (1 + a * mpmath.exp(b))  # noqa: E731
    mean = mpmath.quad(lambda z: phi(z) * mpmath.sin(z), [0, mpmath.pi / 2])  # (1/2pi) * 2pi * ...
    hor = 2 * mpmath.pi * mpmath.quad(lambda z: phi(z) * mpmath.cos(z) * mpmath.sin(z), [0, mpmath.pi / 2])
    r = sky_integrals(1, 40.0, 180.0, rtol=1e-10)
    assert r.mean_over_zenith == pytest.approx(float(mean), rel=1e-9)
    assert r.horizontal == pytest.approx(float(hor / mean), rel=1e-9)


def test_uniform_sky_is_the_limit():
    for tilt in (0.0, 30.0, 90.0, 120.0):
        g = diffuse_factors(60.0, 180.0, sky="cie-5", surface_tilt_deg=tilt, surface_azimuth_deg=180.0,
                                     ground_albedo=0.3)
        u = diffuse_factors(60.0, 180.0, sky="uniform", surface_tilt_deg=tilt, surface_azimuth_deg=180.0,
                                     ground_albedo=0.3)
        assert g.sky_diffuse_tilted == pytest.approx(math.pi * (1 + math.cos(math.radians(tilt))) / 2, rel=1e-7)
        for f in ("sun_lit", "sun_shadow", "diffuse_lit", "diffuse_shadow"):
            assert getattr(g, f) == pytest.approx(getattr(u, f), rel=1e-7)


def test_general_model_reduces_to_the_seed_exactly():
    rng = np.random.default_rng(3)
    for _ in range(50):
        zen, v = rng.uniform(0, 80), rng.uniform(0.2, 1.0)
        k = rng.uniform(1.5, 20) / v
        rho = rng.uniform(1e4, 1e6)
        g = diffuse_factors(zen, sky_view_factor=v)
        seed = float(radiometry.sun_solid_angle(rho, k, zen, v))
        general = float(sun_solid_angle_general(rho, k, g))
        assert general == pytest.approx(seed, rel=1e-13, abs=0)
        om = float(radiometry.true_sun_solid_angle())
        assert float(sun_sky_luminance_ratio_general(om, k, g)) == pytest.approx(
            float(radiometry.sun_sky_luminance_ratio(om, k, zen, v)), rel=1e-13)


def test_surface_facing_away_is_a_physics_error():
    with pytest.raises(PhysicsError, match="faces away from the sun"):
        diffuse_factors(40.0, 180.0, surface_tilt_deg=90.0, surface_azimuth_deg=0.0)
    with pytest.raises(ValueError, match="sun_azimuth_deg"):
        diffuse_factors(40.0, None, surface_tilt_deg=30.0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        diffuse_factors(40.0, 180.0, surface_tilt_deg=90.0, surface_azimuth_deg=95.0)
    assert any("grazing" in str(x.message) for x in w)
