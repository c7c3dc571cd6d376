"""sunshade.physics.radiometry: the lab's closed forms and Levoy's Ω.

Reference values, edges, dtypes, NaN, and stability against mpmath at 50 digits (hypothesis);
the module's doctests (and the integrator's) run here too.
"""

from __future__ import annotations

import doctest
import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import sunshade.physics.integrate as qi
import sunshade.physics.radiometry as rm

PI = np.pi


ULP_BOUND = 8  # the bound, float64 and float32 alike


PROPERTY = settings(deadline=None, max_examples=120, derandomize=True)


# ------------------------------------------ Helpers: ulp error against a 50-digit mpmath reference


def ulp_error(got, ref, dtype):
    """|got - ref| in units of the spacing of ref rounded to dtype."""
    ref_rounded = dtype(float(ref))
    if ref_rounded == 0:
        return 0.0 if float(got) == 0 else math.inf
    spacing = mp.mpf(float(np.spacing(np.abs(ref_rounded))))
    return float(abs(mp.mpf(float(got)) - ref) / spacing)


def mpf(x):
    return mp.mpf(float(x))  # float32 -> float is exact, so the reference sees the true input


def ref_cap(t):
    with mp.workdps(50):
        return 2 * mp.pi * (1 - mp.cos(mpf(t)))


def ref_sphere(R, D):
    with mp.workdps(50):
        R, D = mpf(R), mpf(D)
        return 2 * mp.pi * (1 - mp.sqrt(1 - (R / D) ** 2))


def ref_linear(a, b):
    with mp.workdps(50):
        a, b = mpf(a), mpf(b)
        if a == b:
            return 2 * mp.pi * (1 - mp.cos(a))
        return 2 * mp.pi * (1 - (mp.sin(b) - mp.sin(a)) / (b - a))


def ref_cosine_spot(I0, s):
    with mp.workdps(50):
        return 2 * mp.pi * mpf(I0) / (mpf(s) + 1)


def ref_disc(L, r, d):
    with mp.workdps(50):
        r, d = mpf(r), mpf(d)
        return mp.pi * mpf(L) * r * r / (r * r + d * d)


def log_uniform(lo, hi):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0 ** e)


DTYPES = st.sampled_from([np.float64, np.float32])


# ---------------------------------------- Stability properties (hypothesis vs mpmath at 50 digits)


@PROPERTY
@given(theta0=log_uniform(1e-12, PI), dtype=DTYPES)
def test_cap_area_within_8_ulp(theta0, dtype):
    t = dtype(min(theta0, PI))
    got = rm.spherical_cap_area(t)
    assert got.dtype == dtype
    assert ulp_error(got, ref_cap(t), dtype) <= ULP_BOUND


@PROPERTY
@given(excess=log_uniform(1e-12, 1e15), R=log_uniform(1e-3, 1e3), dtype=DTYPES)
def test_sphere_solid_angle_within_8_ulp(excess, R, dtype):
    # D/R - 1 from 1e-12 to 1e15: grazing to the sun and far beyond.
    r = dtype(R)
    d = dtype(float(r) * (1.0 + excess)) if excess < 1 else dtype(float(r) * excess)
    d = max(d, r)
    got = rm.sphere_solid_angle(r, d)
    assert got.dtype == dtype
    assert ulp_error(got, ref_sphere(r, d), dtype) <= ULP_BOUND


@PROPERTY
@given(s=st.one_of(st.just(0.0), log_uniform(1e-12, 1e8)), I0=log_uniform(1e-3, 1e3),
       dtype=DTYPES)
def test_cosine_spot_within_8_ulp(s, I0, dtype):
    got = rm.cosine_spot_flux(dtype(I0), dtype(s))
    assert got.dtype == dtype
    assert ulp_error(got, ref_cosine_spot(dtype(I0), dtype(s)), dtype) <= ULP_BOUND


@PROPERTY
@given(width=log_uniform(1e-14, PI), where=st.floats(0, 1), small=st.booleans(), dtype=DTYPES)
def test_linear_spot_within_8_ulp(width, where, small, dtype):
    # beta - alpha from 1e-14 to pi; alpha anywhere in [0, pi - width], and
    # also tiny (a narrow spot, where the outer 1 - . cancels as well).
    alpha = 10.0 ** (-12 * where) * 1e-2 if small else where * (PI - width)
    a = dtype(alpha)
    b = dtype(min(float(a) + width, PI))
    b = max(a, b)
    got = rm.linear_spot_flux(dtype(1), a, b)
    assert got.dtype == dtype
    assert ulp_error(got, ref_linear(a, b), dtype) <= ULP_BOUND


@PROPERTY
@given(ratio=log_uniform(1e-12, 1e12), dtype=DTYPES)
def test_disc_irradiance_within_8_ulp(ratio, dtype):
    r, d = dtype(ratio), dtype(1)
    got = rm.disc_irradiance(dtype(1), r, d)
    assert got.dtype == dtype
    assert ulp_error(got, ref_disc(1, r, d), dtype) <= ULP_BOUND


def test_naive_forms_fail_where_the_stable_ones_hold():
    """The regimes of the issue: the naive forms really lose the digits."""
    sun = np.float32(4.65e-3)
    naive32 = np.float32(2 * PI) * (np.float32(1) - np.cos(sun))
    assert abs(float(naive32) / float(ref_cap(sun)) - 1) > 1e-3
    assert ulp_error(rm.spherical_cap_area(sun), ref_cap(sun), np.float32) <= ULP_BOUND
    naive64 = 2 * PI * (1 - math.sqrt(1 - (1 / 1e9) ** 2))
    assert naive64 == 0.0
    assert ulp_error(rm.sphere_solid_angle(1.0, 1e9), ref_sphere(1.0, 1e9), np.float64) <= 1
    a, b = 0.5, 0.5 + 1e-13
    naive = 2 * PI * (1 - (math.sin(b) - math.sin(a)) / (b - a))
    assert abs(naive / float(ref_linear(a, b)) - 1) > 1e-4
    assert ulp_error(rm.linear_spot_flux(1.0, a, b), ref_linear(a, b), np.float64) <= ULP_BOUND


# --------------------------------------------------------------- Reference values and exact limits


@pytest.mark.parametrize("func, args, expected", [
    (rm.sphere_area, (1.0,), 4 * PI),
    (rm.sphere_area, (2.0,), 16 * PI),
    (rm.spherical_cap_area, (PI / 2,), 2 * PI),
    (rm.spherical_cap_area, (PI / 3,), PI),
    (rm.spherical_wedge_area, (PI / 4,), PI / 2),
    (rm.sphere_solid_angle, (1.0, 2.0), 2 * PI * (1 - math.sqrt(3) / 2)),
    (rm.isotropic_point_flux, (2.0,), 8 * PI),
    (rm.cosine_spot_flux, (1.0, 1.0), PI),
    (rm.cosine_spot_flux, (3.0, 2.0), 2 * PI),
    (rm.linear_spot_flux, (1.0, 0.0, PI), 2 * PI),
    (rm.linear_spot_flux, (1.0, PI / 6, PI / 3), 2 * PI * (1 - (math.sqrt(3) / 2 - 0.5) / (PI / 6))),
    (rm.point_source_irradiance, (8.0, 1.0, PI / 3), 1.0),
    (rm.point_source_irradiance, (4.0, 2.0, 0.0), 1.0),
    (rm.disc_irradiance, (1.0, 1.0, 1.0), PI / 2),
    (rm.disc_irradiance, (2.0, 1.0, 0.0), 2 * PI),
    (rm.sphere_irradiance, (1.0, 1.0, 2.0, 0.0), PI / 4),
    (rm.sphere_irradiance, (1.0, 1.0, 2.0, PI / 3), PI / 8),
    (rm.projected_cap_solid_angle, (PI / 2, 0.0), PI),
    (rm.area_source_irradiance, (2.0, PI / 2), PI),
    (rm.sky_irradiance, (1.0,), PI),
    (rm.sky_irradiance, (1.0, 0.5), PI / 2),
    (rm.lambertian_radiosity, (3.0,), 3 * PI),
    (rm.lambertian_flux, (1.0, 2.0), 2 * PI),
    (rm.sun_fraction_to_lit_shadow_ratio, (0.8,), 5.0),
])
def test_reference_values(func, args, expected):
    # 8 ulp: the expected values are themselves rounded float64 expressions.
    assert float(func(*args)) == pytest.approx(expected, rel=8 * np.finfo(float).eps, abs=0)


def test_exact_limits():
    assert rm.spherical_cap_area(0.0) == 0.0
    assert rm.spherical_cap_area(np.float32(0)) == 0.0
    assert rm.spherical_cap_area(PI) == 4 * PI
    assert rm.spherical_cap_area(np.float32(PI)) == np.float32(4 * PI)
    assert rm.sphere_solid_angle(3.0, 3.0) == 2 * PI
    assert rm.sphere_solid_angle(np.float32(3), np.float32(3)) == np.float32(2 * PI)
    assert rm.sphere_solid_angle(0.0, 5.0) == 0.0
    assert rm.cosine_spot_flux(1.5, 0.0) == 2 * PI * 1.5  # the hemisphere
    assert rm.plane_solid_angle() == 2 * PI
    assert rm.spherical_wedge_area(2 * PI) == 4 * PI
    assert rm.disc_irradiance(1.0, 0.0, 1.0) == 0.0
    assert rm.linear_spot_flux(1.0, 0.0, 0.0) == 0.0
    for a in (1e-9, 0.3, 2.0, PI):
        assert rm.linear_spot_flux(1.0, a, a) == pytest.approx(2 * PI * (1 - math.cos(a)),
                                                               rel=4e-16)
    # beta -> alpha is continuous: no jump between alpha = beta and a 1e-15 gap.
    assert rm.linear_spot_flux(1.0, 0.7, 0.7 + 1e-15) == pytest.approx(
        float(rm.linear_spot_flux(1.0, 0.7, 0.7)), rel=1e-14)


def test_true_sun_and_levoy_numbers():
    mean = rm.true_sun_solid_angle(1.0)
    assert mean == pytest.approx(6.794e-5, rel=1e-3)
    assert rm.true_sun_solid_angle(rm.PERIHELION_AU) > mean > rm.true_sun_solid_angle(rm.APHELION_AU)
    assert rm.true_sun_solid_angle(1.0) == pytest.approx(
        float(rm.sphere_solid_angle(rm.SOLAR_RADIUS_KM, rm.ASTRONOMICAL_UNIT_KM)), rel=1e-15)
    omega = rm.sun_solid_angle(300000, rm.sun_fraction_to_lit_shadow_ratio(0.8))
    assert omega == pytest.approx(4 * PI / 300000, rel=1e-15)
    assert np.rad2deg(rm.solid_angle_to_angular_diameter(omega)) == pytest.approx(0.41842, abs=1e-5)
    assert rm.sun_solid_angle(300000, 27 / 7) == pytest.approx((27 / 7 - 1) * PI / 300000, rel=1e-15)
    rho = rm.sun_sky_luminance_ratio(mean, 5.0)
    assert rho == pytest.approx(4 * PI / mean, rel=1e-15)
    assert 184_000 < rho < 186_000


def test_sun_solid_angle_keeps_its_semantics():
    assert rm.sun_solid_angle(300000, 1.0) == 0.0  # kV <= 1: no direct sun, not an error
    assert rm.sun_solid_angle(300000, 0.5) < 0
    assert rm.sun_solid_angle(300000, 5.0, zenith_deg=60) == pytest.approx(8 * PI / 300000)
    for kwargs, name in [(dict(sun_sky_luminance_ratio=0, ratio_lit_shadow=5), "sun_sky_luminance_ratio"),
                         (dict(sun_sky_luminance_ratio=1, ratio_lit_shadow=5, zenith_deg=90), "zenith_deg"),
                         (dict(sun_sky_luminance_ratio=1, ratio_lit_shadow=5, sky_view_factor=0), "sky_view_factor")]:
        with pytest.raises(ValueError, match=name):
            rm.sun_solid_angle(**kwargs)


# ----------------------------------------------------------- Shapes, dtypes, NaN and invalid input


def test_n_dimensional_and_broadcasting():
    t = np.linspace(0, PI, 24).reshape(2, 3, 4)
    out = rm.spherical_cap_area(t)
    assert out.shape == (2, 3, 4)
    np.testing.assert_allclose(out, 2 * PI * (1 - np.cos(t)), rtol=1e-13, atol=1e-15)
    R = np.array([[1.0], [2.0]])
    D = np.array([2.0, 4.0, 8.0])
    om = rm.sphere_solid_angle(R, D)
    assert om.shape == (2, 3)
    assert om[1, 1] == pytest.approx(float(rm.sphere_solid_angle(1.0, 2.0)), rel=1e-15)
    flux = rm.linear_spot_flux(np.ones((5, 1)), np.zeros((1, 3)), np.full((5, 3), 1.0))
    assert flux.shape == (5, 3)
    assert isinstance(rm.spherical_cap_area(0.5), np.floating)  # 0-d comes back as a scalar


@pytest.mark.parametrize("func, args", [
    (rm.sphere_area, (2.0,)),
    (rm.spherical_cap_area, (0.1,)),
    (rm.spherical_wedge_area, (0.1,)),
    (rm.sphere_solid_angle, (1.0, 3.0)),
    (rm.isotropic_point_flux, (1.0,)),
    (rm.cosine_spot_flux, (1.0, 3.0)),
    (rm.linear_spot_flux, (1.0, 0.2, 0.4)),
    (rm.point_source_irradiance, (1.0, 2.0, 0.3)),
    (rm.projected_cap_solid_angle, (0.2, 0.3)),
    (rm.area_source_irradiance, (1.0, 0.5)),
    (rm.disc_irradiance, (1.0, 1.0, 2.0)),
    (rm.sphere_irradiance, (1.0, 1.0, 3.0, 0.2)),
    (rm.sky_irradiance, (1.0,)),
    (rm.lambertian_radiosity, (1.0,)),
    (rm.lambertian_flux, (1.0, 2.0)),
    (rm.sun_fraction_to_lit_shadow_ratio, (0.8,)),
])
def test_float32_in_float32_out(func, args):
    out32 = func(*(np.float32(a) for a in args))
    assert out32.dtype == np.float32
    out64 = func(*args)
    assert np.asarray(out64).dtype == np.float64
    assert np.asarray(func(*(int(a) if float(a).is_integer() else a for a in args))).dtype \
        == np.float64  # integers compute in float64
    if len(args) > 1:
        mixed = func(*((np.float32(a) if i == 0 else a) for i, a in enumerate(args)))
        assert np.asarray(mixed).dtype == np.float64  # any float64 input promotes
    assert float(out32) == pytest.approx(float(out64), rel=8 * float(np.finfo(np.float32).eps))
    arr32 = func(*(np.full((2, 2), a, dtype=np.float32) for a in args))
    assert arr32.dtype == np.float32 and arr32.shape == (2, 2)


@pytest.mark.parametrize("func, args, name", [
    (rm.sphere_area, (-1.0,), "r"),
    (rm.spherical_cap_area, (-0.1,), "theta0"),
    (rm.spherical_cap_area, (3.2,), "theta0"),
    (rm.spherical_wedge_area, (7.0,), "phi0"),
    (rm.sphere_solid_angle, (2.0, 1.0), "R must be <= D"),
    (rm.sphere_solid_angle, (-1.0, 1.0), "R"),
    (rm.sphere_solid_angle, (0.0, 0.0), "D"),
    (rm.sphere_solid_angle, (1.0, np.inf), "D"),
    (rm.isotropic_point_flux, (-1.0,), "I"),
    (rm.cosine_spot_flux, (1.0, -0.5), "s"),
    (rm.cosine_spot_flux, (-1.0, 1.0), "I0"),
    (rm.linear_spot_flux, (1.0, 0.5, 0.4), "beta must be >= alpha"),
    (rm.linear_spot_flux, (1.0, -0.1, 0.4), "alpha"),
    (rm.linear_spot_flux, (1.0, 0.1, 4.0), "beta"),
    (rm.point_source_irradiance, (1.0, 0.0, 0.1), "h"),
    (rm.point_source_irradiance, (1.0, 1.0, 2.0), "theta"),
    (rm.projected_cap_solid_angle, (1.0, 1.0), "half_angle \\+ zenith"),
    (rm.area_source_irradiance, (1.0, 4.0), "projected_solid_angle"),
    (rm.disc_irradiance, (1.0, -1.0, 1.0), "radius"),
    (rm.disc_irradiance, (1.0, 1.0, -1.0), "distance"),
    (rm.sphere_irradiance, (1.0, 1.0, 2.0, 1.2), "above the horizon"),
    (rm.sphere_irradiance, (1.0, 3.0, 2.0, 0.0), "R must be <= D"),
    (rm.sky_irradiance, (1.0, 1.5), "sky_view_factor"),
    (rm.lambertian_radiosity, (-1.0,), "L"),
    (rm.lambertian_flux, (1.0, -2.0), "area"),
    (rm.sun_fraction_to_lit_shadow_ratio, (1.0,), "sun_fraction"),
    (rm.spherical_cap_area, ("abc",), "theta0 must be numeric"),
])
def test_invalid_input_names_the_argument(func, args, name):
    with pytest.raises(ValueError, match=name):
        func(*args)


@pytest.mark.parametrize("func, args, position, name", [
    (rm.spherical_cap_area, (0.5,), 0, "theta0"),
    (rm.sphere_solid_angle, (1.0, 2.0), 0, "R"),
    (rm.sphere_solid_angle, (1.0, 2.0), 1, "D"),
    (rm.linear_spot_flux, (1.0, 0.2, 0.4), 2, "beta"),
    (rm.cosine_spot_flux, (1.0, 2.0), 1, "s"),
    (rm.disc_irradiance, (1.0, 1.0, 2.0), 2, "distance"),
])
def test_nan_scalar_raises_mixed_array_propagates(func, args, position, name):
    bad = list(args)
    bad[position] = np.nan
    with pytest.raises(ValueError, match=f"{name} is NaN"):
        func(*bad)
    mixed = list(args)
    mixed[position] = np.array([args[position], np.nan, args[position]])
    out = func(*mixed)
    assert np.isnan(out[1])
    assert out[0] == out[2] == func(*args)


def test_nan_does_not_hide_invalid_values():
    with pytest.raises(ValueError, match="theta0"):
        rm.spherical_cap_area(np.array([np.nan, 5.0]))
    with pytest.raises(ValueError, match="R must be <= D"):
        rm.sphere_solid_angle(np.array([np.nan, 3.0]), np.array([1.0, 2.0]))


def test_sampled_lambertian_flux():
    g = np.linspace(0, 2, 9)
    bilinear = 1 + np.add.outer(g, 2 * g)  # L = 1 + y + 2x: trapezoid is exact
    assert rm.sampled_lambertian_flux(bilinear, g, g) == pytest.approx(PI * (4 + 4 + 8), rel=1e-15)
    stack = np.stack([np.ones((9, 9)), 2 * np.ones((9, 9))]).astype(np.float32)
    out = rm.sampled_lambertian_flux(stack, g, g)
    assert out.shape == (2,) and out.dtype == np.float32
    np.testing.assert_allclose(out, [4 * PI, 8 * PI], rtol=1e-7)
    with_nan = np.ones((2, 9, 9))
    with_nan[1, 3, 3] = np.nan
    assert np.isnan(rm.sampled_lambertian_flux(with_nan, g, g)[1])
    with pytest.raises(ValueError, match="radiance must have shape"):
        rm.sampled_lambertian_flux(np.ones((9, 8)), g, g)
    with pytest.raises(ValueError, match="x must be finite and strictly increasing"):
        rm.sampled_lambertian_flux(np.ones((9, 9)), g[::-1], g)
    with pytest.raises(ValueError, match="radiance"):
        rm.sampled_lambertian_flux(-np.ones((9, 9)), g, g)


# ---------------------------------------------------------------------------------------- Doctests


def test_doctests():
    for module in (rm, qi):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.attempted > 0 and result.failed == 0, module.__name__
