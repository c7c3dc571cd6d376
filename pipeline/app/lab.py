"""``sunshade lab``: every exercise of the seed's radiometry lab, closed form vs numerical.

Each exercise of ``shared/seed/radiometry-lab.txt`` is an :class:`Exercise`:
its closed form (a :mod:`sunshade.physics.radiometry` function; the exercise ``id`` is
that function's name) and an independent numerical integration of the
integral the closed form comes from, evaluated twice, by adaptive cubature
and by randomised quasi-Monte Carlo (:mod:`sunshade.physics.integrate`).  A row
*agrees* when

* ``|quadrature - (closed + offset)| <= quadrature_error + FLOOR * |closed|``
* ``|qmc - (closed + offset)| <= QMC_Z * qmc_stderr + FLOOR * |closed|``

where ``offset`` is zero except for the rows whose closed form makes a stated
modelling approximation (Levoy's formula treats the sun as a point:
:math:`E_{sun} = L\\Omega\\cos\\theta_z`, while the integral over the solar disc
gives :math:`L\\Omega(1 - \\Omega/4\\pi)\\cos\\theta_z`); there the offset is
that exact difference, and the raw ``rel_error`` shows its size (3e-6).

``FLOOR`` (64 machine epsilons) covers the rounding of the integrators' own
float64 sums; ``QMC_Z = 4`` standard errors.

Top-level imports are stdlib and numpy only; scipy is imported by the
integrators when a row is evaluated.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sunshade.errors import UsageError, quote
from sunshade.physics import radiometry as rm
from sunshade.physics.integrate import (
    IntegrationResult,
    integrate_box,
    integrate_hemisphere,
    integrate_sphere,
)

__all__ = [
    "FLOOR",
    "QMC_Z",
    "MAX_QMC_SAMPLES",
    "LabSettings",
    "Exercise",
    "LabRow",
    "EXERCISES",
    "DEFAULT_ROWS",
    "evaluate",
    "run_table",
    "parse_params",
]


#: Relative floor for the integrators' float64 rounding [1].
FLOOR = 64 * np.finfo(np.float64).eps


#: Agreement threshold for QMC, in standard errors [1].
QMC_Z = 4.0

#: The most QMC points per replicate ``sunshade lab`` takes (a 2-D replicate is then 64 MB) [1].
MAX_QMC_SAMPLES = 1 << 22


@dataclass(frozen=True)
class LabSettings:
    """Integrator settings (benchmarked in ``benchmarks/bench_lab.py``).

    ``rtol=1e-10`` reaches the closed forms to ~1e-13 in a few milliseconds
    per smooth piece; 16 replicates of 4096 Sobol' points give a standard
    error of ~1e-7..1e-5 relative at ~10 ms per integral.
    """

    rtol: float = 1e-10
    qmc_n: int = 4096
    qmc_replicates: int = 16
    seed: int = 20201016

    def kwargs(self, method):
        return dict(method=method, rtol=self.rtol, n=self.qmc_n,
                    replicates=self.qmc_replicates, seed=self.seed)


@dataclass(frozen=True)
class Exercise:
    """One exercise: closed form, numerical integral, units, default parameters.

    ``numerical(params, method, settings)`` returns an
    :class:`~sunshade.physics.integrate.IntegrationResult`; ``offset(params, closed)``
    the exact difference the closed form's modelling approximation implies
    (0 for exact closed forms).
    """

    id: str
    seed_exercise: int
    title: str
    units: str
    defaults: dict[str, float]
    closed_form: Callable[..., float]
    numerical: Callable[[dict[str, float], str, LabSettings], IntegrationResult]
    offset: Callable[[dict[str, float], float], float] | None = None
    note: str = ""

    def closed(self, params):
        return float(self.closed_form(**params))


@dataclass(frozen=True)
class LabRow:
    """One evaluated row of the lab table."""

    id: str
    seed_exercise: int
    title: str
    params: dict[str, float]
    closed_form: float
    numerical: float
    numerical_error: float
    rel_error: float
    qmc: float
    qmc_stderr: float
    qmc_rel_error: float
    offset: float
    units: str
    agrees: bool
    seconds: float
    note: str = ""
    extra: dict = field(default_factory=dict)

    def to_dict(self):
        d = {
            "id": self.id,
            "params": dict(self.params),
            "closed_form": self.closed_form,
            "numerical": self.numerical,
            "rel_error": self.rel_error,
            "units": self.units,
            "numerical_error": self.numerical_error,
            "qmc": {"value": self.qmc, "stderr": self.qmc_stderr,
                    "rel_error": self.qmc_rel_error},
            "model_offset": self.offset,
            "agrees": self.agrees,
            "seconds": self.seconds,
            "seed_exercise": self.seed_exercise,
            "title": self.title,
        }
        if self.note:
            d["note"] = self.note
        if self.extra:
            d["extra"] = dict(self.extra)
        return d


#: QMC box = support x this factor; 1.5 puts the edge at 2/3 of the box, off
#: every dyadic stratum boundary (an edge at 1/2 would make each replicate's hit
#: count identical and the standard error meaninglessly small).
_SUPPORT_MARGIN = 1.5


def _ones(t, p):
    return np.ones_like(t)


def _const(c):
    return lambda t, p: np.full_like(t, c)


def _num_sphere_area(p, method, s):
    return integrate_sphere(_const(float(p["r"]) ** 2), **s.kwargs(method))


def _num_cap(p, method, s):
    return integrate_sphere(_ones, zenith_limits=(0.0, p["theta0"]), **s.kwargs(method))


def _num_wedge(p, method, s):
    return integrate_sphere(_ones, azimuth_limits=(0.0, p["phi0"]), **s.kwargs(method))


def _num_plane(p, method, s):
    # Omega = int_R2 h dA / (x^2 + y^2 + h^2)^(3/2): the plane's area element
    # projected onto the unit sphere around the point.
    h = float(p["h"])
    if method == "quadrature":
        def f(x):
            return h / (x[:, 0] ** 2 + x[:, 1] ** 2 + h * h) ** 1.5
        return integrate_box(f, [-np.inf, -np.inf], [np.inf, np.inf], **s.kwargs(method))

    # QMC needs a finite box: x = h tan(pi (u - 1/2)) maps (0, 1) onto the real line.
    def g(u):
        a = np.pi * (u - 0.5)
        x, y = h * np.tan(a[:, 0]), h * np.tan(a[:, 1])
        jac = (np.pi * h) ** 2 / (np.cos(a[:, 0]) ** 2 * np.cos(a[:, 1]) ** 2)
        return jac * h / (x * x + y * y + h * h) ** 1.5
    return integrate_box(g, [0.0, 0.0], [1.0, 1.0], **s.kwargs(method))


def _sphere_hit(R, D):
    """Indicator of the directions (zenith from the centre direction) whose ray meets the sphere."""
    def f(t, p):
        return ((D * np.sin(t) <= R) & (np.cos(t) > 0)).astype(float)
    return f


def _num_sphere_solid_angle(p, method, s):
    R, D = float(p["R"]), float(p["D"])
    edge = math.asin(min(1.0, R / D))
    # QMC samples a box around the support (the integrand is 0 outside it);
    # a non-dyadic margin keeps the edge off the Sobol' strata boundaries.
    top = 0.5 * np.pi if method == "quadrature" else min(0.5 * np.pi, _SUPPORT_MARGIN * edge)
    return integrate_sphere(_sphere_hit(R, D), zenith_limits=(0.0, top),
                               zenith_breaks=(edge,), **s.kwargs(method))


def _num_isotropic(p, method, s):
    return integrate_sphere(_const(float(p["I"])), **s.kwargs(method))


def _num_cosine_spot(p, method, s):
    I0, e = float(p["I0"]), float(p["s"])

    def f(t, ph):
        # cos(t)**s amplifies the rounding of cos(t) s-fold (1e-10 at s = 1e6);
        # exp(s log1p(-2 sin^2(t/2))) keeps the integrand to a few ulp.
        h = np.sin(0.5 * np.minimum(t, 0.5 * np.pi))
        with np.errstate(divide="ignore"):
            v = np.exp(e * np.log1p(-2 * h * h)) if e > 0 else np.ones_like(t)
        return np.where(np.cos(t) > 0, I0 * v, 0.0)
    # The lobe has width ~1/sqrt(s): break the zenith range on that scale so the
    # quadrature resolves it; beyond 12/sqrt(s) it is below exp(-72) of the peak.
    width = 1.0 / math.sqrt(e) if e > 1 else 1.0
    breaks = tuple(k * width for k in (0.5, 1, 2, 4, 8) if k * width < 0.5 * np.pi)
    top = min(0.5 * np.pi, 12 * width)
    if method == "quadrature":
        return integrate_sphere(f, zenith_limits=(0.0, np.pi),
                                   zenith_breaks=breaks + (top, 0.5 * np.pi), **s.kwargs(method))
    return integrate_sphere(f, zenith_limits=(0.0, top), **s.kwargs(method))


def _num_linear_spot(p, method, s):
    I0, a, b = float(p["I0"]), float(p["alpha"]), float(p["beta"])

    def f(t, ph):
        if b > a:
            ramp = np.clip((b - t) / (b - a), 0.0, 1.0)
        else:
            ramp = (t <= a).astype(float)
        return I0 * np.where(t <= a, 1.0, ramp)
    if method == "quadrature":
        return integrate_sphere(f, zenith_breaks=(a, b), **s.kwargs(method))
    # A box ending at beta would hide a ramp narrower than the point spacing
    # from every replicate alike (a bias the standard error cannot see).
    return integrate_sphere(f, zenith_limits=(0.0, min(np.pi, _SUPPORT_MARGIN * b)),
                               **s.kwargs(method))


def _num_point_irradiance(p, method, s):
    # A point source of intensity I is the far field of a Lambertian sphere of
    # radius r and radiance I / (pi r^2).  Its irradiance E = int L cos dw over
    # the sphere's cone is I cos(theta) / d^2 for *any* r whose cone stays above
    # the horizon, so integrating the radiance over that cone checks
    # I cos^3(theta) / h^2 with no limit to take.
    I, h, theta = float(p["I"]), float(p["h"]), float(p["theta"])
    d = h / math.cos(theta) if theta < 0.5 * np.pi else math.inf
    x = 0.5 * math.cos(theta)  # sin of the cone's half-angle: keeps it above the horizon
    if not math.isfinite(d) or x <= 0:
        return IntegrationResult(0.0, 0.0, method, 0)
    r = x * d
    radiance = I / (np.pi * r * r)
    return integrate_sphere(_const(radiance), weight="cosine", normal=(theta, 0.0),
                               zenith_limits=(0.0, math.asin(x)), **s.kwargs(method))


def _num_disc(p, method, s):
    L, a, d = float(p["L"]), float(p["radius"]), float(p["distance"])

    def hit(t, ph):  # the ray at zenith t meets the disc of radius a at height d
        return L * (d * np.sin(t) <= a * np.cos(t)).astype(float)
    edge = math.atan2(a, d)
    top = 0.5 * np.pi if method == "quadrature" else min(0.5 * np.pi, _SUPPORT_MARGIN * edge)
    return integrate_hemisphere(hit, zenith_limits=(0.0, top), zenith_breaks=(edge,),
                                   **s.kwargs(method))


def _num_sphere_irradiance(p, method, s):
    # Integrate the radiance over the sphere's cone in the frame whose pole
    # points at the centre; the receiver's normal is then tilted by theta.
    L, R, D, theta = (float(p[k]) for k in ("L", "R", "D", "theta"))
    edge = math.asin(min(1.0, R / D))
    return integrate_sphere(_const(L), weight="cosine", normal=(theta, 0.0),
                               zenith_limits=(0.0, edge), **s.kwargs(method))


def _scaled(res, c):
    return IntegrationResult(res.value * c, res.error * abs(c), res.method, res.n_evaluations)


def _num_hemisphere_radiance(p, method, s):
    return integrate_hemisphere(_const(float(p["L"])), **s.kwargs(method))


def _num_lambertian_flux(p, method, s):
    # Phi = int_A int_H L cos(theta) dw dA over a square of the given area.
    L, A = float(p["L"]), float(p["area"])
    side = math.sqrt(A)

    def f(x):
        t = x[:, 2]
        return L * np.cos(t) * np.sin(t)
    if method == "quadrature":
        hemi = integrate_hemisphere(_const(L), **s.kwargs(method))
        return _scaled(hemi, A)
    return integrate_box(f, [0, 0, 0, 0], [side, side, 0.5 * np.pi, 2 * np.pi],
                            **s.kwargs(method))


def _gauss_source(L0, sigma):
    return lambda x, y: L0 * np.exp(-(x * x + y * y) / (2 * sigma * sigma))


def _closed_gaussian_flux(L0, sigma, half_width, n=None):
    """Phi = pi L0 (sigma sqrt(2 pi) erf(w / (sigma sqrt 2)))^2 for a Gaussian on [-w, w]^2."""
    for name, v in (("L0", L0), ("sigma", sigma), ("half_width", half_width)):
        if not (v >= 0 and math.isfinite(v)) or (name != "L0" and v == 0):
            raise ValueError(f"{name} must be finite and {'>= 0' if name == 'L0' else '> 0'}, "
                             f"got {v!r}")
    if n is not None and (n < 3 or n != int(n)):
        raise ValueError(f"n must be an integer >= 3, got {n!r}")
    one = sigma * math.sqrt(2 * math.pi) * math.erf(half_width / (sigma * math.sqrt(2)))
    return math.pi * L0 * one * one


def _num_sampled_flux(p, method, s):
    L0, sigma, w = float(p["L0"]), float(p["sigma"]), float(p["half_width"])
    src = _gauss_source(L0, sigma)
    if method == "quadrature":
        # The library's sampled estimator on an n-node and a (2n-1)-node grid,
        # Richardson-extrapolated (the trapezoid's error is O(dx^2)); the size
        # of the correction is the error estimate.  The hemisphere factor is
        # integrated too, so nothing here is closed form.
        n = int(p["n"])
        hemi = integrate_hemisphere(_ones, **s.kwargs(method))
        fluxes = []
        for m in (n, 2 * n - 1):
            g = np.linspace(-w, w, m)
            fluxes.append(float(rm.sampled_lambertian_flux(src(*np.meshgrid(g, g)), g, g)))
        coarse, fine = (f / np.pi * hemi.value for f in fluxes)
        value = (4 * fine - coarse) / 3
        return IntegrationResult(value, abs(value - fine) + hemi.error / np.pi * fine,
                                    method, 2 * n * n + hemi.n_evaluations)

    def f(x):
        t = x[:, 2]
        return src(x[:, 0], x[:, 1]) * np.cos(t) * np.sin(t)
    return integrate_box(f, [-w, -w, 0, 0], [w, w, 0.5 * np.pi, 2 * np.pi], **s.kwargs(method))


def _cap_solid_angle_numeric(a, method, s):
    return integrate_sphere(_ones, zenith_limits=(0.0, a), **s.kwargs(method))


def _sun_irradiance_numeric(a, zenith, method, s):
    """int over a solar disc of half-angle a, luminance 1, of the horizontal receiver's cosine."""
    return integrate_sphere(_ones, weight="cosine", normal=(zenith, 0.0),
                               zenith_limits=(0.0, a), **s.kwargs(method))


def _levoy_numeric(k, rho, zenith_deg, V, method, s):
    """Solve the hemisphere integrals for the sun's solid angle.

    A uniform sky of luminance 1 plus a solar disc of luminance rho and
    half-angle a: E_lit = E_sun(a) + E_sky, E_shadow = V E_sky, all integrated
    numerically.  The root a of E_lit / E_shadow = k is found, and the disc's
    solid angle integrated numerically.
    """
    from scipy.optimize import brentq

    z = math.radians(zenith_deg)
    sky = integrate_hemisphere(_ones, **s.kwargs(method))
    target = (k * V - 1) * sky.value / rho  # the E_sun(a) that makes the ratio k
    if not target > 0:
        raise ValueError(f"k V = {k * V!r} <= 1: the data show no direct sun")
    top = 0.5 * np.pi - z

    def resid(a):
        return _sun_irradiance_numeric(a, z, method, s).value - target
    if resid(top) < 0:
        raise ValueError("the sun would have to be larger than the sky above the horizon")
    a = brentq(resid, 0.0, top, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)
    sun = _sun_irradiance_numeric(a, z, method, s)
    cap = _cap_solid_angle_numeric(a, method, s)
    if method == "quadrature":
        rel = sky.error / sky.value + sun.error / sun.value + cap.error / cap.value
    else:
        rel = math.hypot(sky.error / sky.value, sun.error / sun.value, cap.error / cap.value)
    return IntegrationResult(cap.value, rel * cap.value, method,
                                sky.n_evaluations + sun.n_evaluations + cap.n_evaluations)


def _point_sun_offset(omega_closed):
    """Exact num - closed for Levoy's formula: the disc's projected solid angle is
    Omega (1 - Omega / 4 pi) cos(z), not Omega cos(z); solve x (1 - x / 4 pi) = Omega."""
    q = omega_closed / np.pi  # x - Omega = Omega q / (1 + sqrt(1 - q))^2, with no cancellation
    return omega_closed * q / (1 + math.sqrt(1 - q)) ** 2


def _levoy_closed(rho, sun_fraction, zenith_deg, sky_view_factor):
    k = rm.sun_fraction_to_lit_shadow_ratio(sun_fraction)
    return rm.sun_solid_angle(rho, k, zenith_deg, sky_view_factor)


def _num_levoy(p, method, s):
    k = float(rm.sun_fraction_to_lit_shadow_ratio(p["sun_fraction"]))
    return _levoy_numeric(k, p["rho"], p["zenith_deg"], p["sky_view_factor"], method, s)


def _means_closed(lit_mean, shadow_mean, rho, zenith_deg, sky_view_factor):
    _check_means(lit_mean, shadow_mean)
    return rm.sun_solid_angle(rho, lit_mean / shadow_mean, zenith_deg, sky_view_factor)


def _check_means(lit_mean, shadow_mean):
    if not (shadow_mean > 0 and math.isfinite(shadow_mean)):
        raise ValueError(f"shadow_mean must be finite and > 0, got {shadow_mean!r}")
    if not (lit_mean > 0 and math.isfinite(lit_mean)):
        raise ValueError(f"lit_mean must be finite and > 0, got {lit_mean!r}")


def _num_means(p, method, s):
    _check_means(p["lit_mean"], p["shadow_mean"])
    return _levoy_numeric(p["lit_mean"] / p["shadow_mean"], p["rho"], p["zenith_deg"],
                          p["sky_view_factor"], method, s)


def _num_true_sun(p, method, s):
    D = float(p["distance_au"]) * rm.ASTRONOMICAL_UNIT_KM
    return _num_sphere_solid_angle({"R": rm.SOLAR_RADIUS_KM, "D": D}, method, s)


def _cap_half_angle_numeric(omega, method, s):
    """The half-angle whose numerically integrated cap has solid angle omega."""
    from scipy.optimize import brentq

    if omega == 0:
        return 0.0
    return brentq(lambda a: _cap_solid_angle_numeric(a, method, s).value - omega, 0.0, np.pi,
                  xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=200)


def _num_diameter(p, method, s):
    omega = float(p["solid_angle_sr"])
    a = _cap_half_angle_numeric(omega, method, s)
    cap = _cap_solid_angle_numeric(a, method, s)
    # d Omega / d a = 2 pi sin a, read off the integrand: the root's uncertainty.
    slope = 2 * np.pi * math.sin(a) if a > 0 else 1.0
    return IntegrationResult(2 * a, 2 * cap.error / slope, method, cap.n_evaluations)


def _num_luminance_ratio(p, method, s):
    omega = float(p["sun_solid_angle_sr"])
    k, zen, V = float(p["ratio_lit_shadow"]), float(p["zenith_deg"]), float(p["sky_view_factor"])
    a = _cap_half_angle_numeric(omega, method, s)
    cap = _cap_solid_angle_numeric(a, method, s)
    sky = integrate_hemisphere(_ones, **s.kwargs(method))
    sun = _sun_irradiance_numeric(a, math.radians(zen), method, s)
    value = (k * V - 1) * sky.value / sun.value
    parts = (sky.error / sky.value, sun.error / sun.value, cap.error / cap.value)
    rel = sum(parts) if method == "quadrature" else math.hypot(*parts)
    return IntegrationResult(value, abs(value) * rel, method,
                                sky.n_evaluations + sun.n_evaluations + cap.n_evaluations)


def _ratio_offset(p, closed):
    # rho_num = (kV - 1) pi / (Omega (1 - Omega / 4 pi) cos z) = rho / (1 - Omega / 4 pi)
    q = float(p["sun_solid_angle_sr"]) / (4 * np.pi)
    return closed * q / (1 - q)


_PI = np.pi


_POINT_SUN_NOTE = ("closed form treats the sun as a point; the disc's exact projected "
                   "solid angle is Omega (1 - Omega/4 pi) cos z, applied as model_offset")


_EXERCISE_LIST = [
    Exercise("sphere_area", 1, "Surface area of a sphere", "m^2", {"r": 1.0},
             rm.sphere_area, _num_sphere_area),
    Exercise("spherical_cap_area", 1, "Spherical cap theta <= theta0", "sr",
             {"theta0": _PI / 3}, rm.spherical_cap_area, _num_cap),
    Exercise("spherical_wedge_area", 1, "Spherical wedge (lune) of angle phi0", "sr",
             {"phi0": _PI / 4}, rm.spherical_wedge_area, _num_wedge),
    Exercise("plane_solid_angle", 2, "Infinite plane from a point at height h", "sr",
             {"h": 1.0}, lambda h: _plane_closed(h), _num_plane),
    Exercise("sphere_solid_angle", 2, "Sphere of radius R at distance D", "sr",
             {"R": 1.0, "D": 2.0}, rm.sphere_solid_angle, _num_sphere_solid_angle),
    Exercise("isotropic_point_flux", 3, "Isotropic point light", "W", {"I": 1.0},
             rm.isotropic_point_flux, _num_isotropic),
    Exercise("cosine_spot_flux", 3, "Cosine spot I0 max(0, w.d)^s", "W",
             {"I0": 1.0, "s": 10.0}, rm.cosine_spot_flux, _num_cosine_spot),
    Exercise("linear_spot_flux", 3, "Spot with linear fall-off (seed eq. 5)", "W",
             {"I0": 1.0, "alpha": _PI / 6, "beta": _PI / 3}, rm.linear_spot_flux,
             _num_linear_spot),
    Exercise("disc_irradiance", 4, "Lambertian disc on the normal axis", "W m^-2",
             {"L": 1.0, "radius": 1.0, "distance": 2.0}, rm.disc_irradiance, _num_disc),
    Exercise("sphere_irradiance", 4, "Lambertian sphere at zenith angle theta", "W m^-2",
             {"L": 1.0, "R": 1.0, "D": 3.0, "theta": _PI / 4}, rm.sphere_irradiance,
             _num_sphere_irradiance),
    Exercise("sky_irradiance", 4, "Uniform sky hemisphere, E = pi L", "W m^-2", {"L": 1.0},
             lambda L: rm.sky_irradiance(L), _num_hemisphere_radiance),
    Exercise("point_source_irradiance", 4, "Point source at height h, E = I cos^3/h^2",
             "W m^-2", {"I": 1.0, "h": 2.0, "theta": _PI / 6}, rm.point_source_irradiance,
             _num_point_irradiance),
    Exercise("lambertian_radiosity", 5, "Radiosity of a Lambertian emitter, B = pi L",
             "W m^-2", {"L": 1.0}, rm.lambertian_radiosity, _num_hemisphere_radiance),
    Exercise("lambertian_flux", 5, "Uniform Lambertian source, Phi = pi A L", "W",
             {"L": 1.0, "area": 2.0}, rm.lambertian_flux, _num_lambertian_flux),
    Exercise("sampled_lambertian_flux", 5,
             "Non-uniform source: Gaussian L_e sampled on n x n nodes", "W",
             {"L0": 1.0, "sigma": 0.5, "half_width": 1.0, "n": 65.0},
             _closed_gaussian_flux, _num_sampled_flux,
             note="closed form is the analytic Gaussian; numerical is the library's "
                  "sampled estimator, Richardson-extrapolated"),
    Exercise("levoy_sun_solid_angle", 6, "Levoy: sun's solid angle from rho and the split",
             "sr", {"rho": 300000.0, "sun_fraction": 0.8, "zenith_deg": 0.0,
                    "sky_view_factor": 1.0},
             _levoy_closed, _num_levoy, offset=lambda p, c: _point_sun_offset(c),
             note=_POINT_SUN_NOTE),
    Exercise("levoy_from_image_means", 6, "Levoy: the same from the image means 27 / 7",
             "sr", {"lit_mean": 27.0, "shadow_mean": 7.0, "rho": 300000.0, "zenith_deg": 0.0,
                    "sky_view_factor": 1.0},
             _means_closed, _num_means, offset=lambda p, c: _point_sun_offset(c),
             note=_POINT_SUN_NOTE + "; the means are taken as linear (RAW) values"),
    Exercise("true_sun_solid_angle", 6, "True solar disc at distance_au", "sr",
             {"distance_au": 1.0}, rm.true_sun_solid_angle, _num_true_sun),
    Exercise("sun_sky_luminance_ratio", 6, "rho implied by a solid angle and k", "1",
             {"sun_solid_angle_sr": float(rm.true_sun_solid_angle(1.0)),
              "ratio_lit_shadow": 5.0, "zenith_deg": 0.0, "sky_view_factor": 1.0},
             rm.sun_sky_luminance_ratio, _num_luminance_ratio, offset=_ratio_offset,
             note=_POINT_SUN_NOTE),
    Exercise("solid_angle_to_angular_diameter", 6, "Angular diameter of a cap of solid angle",
             "rad", {"solid_angle_sr": 4 * _PI / 300000.0},
             rm.solid_angle_to_angular_diameter, _num_diameter),
]


def _plane_closed(h):
    if not (h > 0 and math.isfinite(h)):
        raise ValueError(f"h must be finite and > 0, got {h!r}")
    return rm.plane_solid_angle()


#: Exercise id -> :class:`Exercise`.
EXERCISES = {e.id: e for e in _EXERCISE_LIST}


#: The rows of ``sunshade lab``: every exercise at its defaults, plus the
#: regimes where the naive closed forms fail (sun-sized caps, D >> R, beta ~ alpha).
DEFAULT_ROWS = [
    ("sphere_area", {}),
    ("spherical_cap_area", {}),
    ("spherical_cap_area", {"theta0": 4.65e-3}),
    ("spherical_cap_area", {"theta0": 1e-9}),
    ("spherical_wedge_area", {}),
    ("plane_solid_angle", {}),
    ("sphere_solid_angle", {}),
    ("sphere_solid_angle", {"R": 1.0, "D": 1e8}),
    ("isotropic_point_flux", {}),
    ("cosine_spot_flux", {}),
    ("cosine_spot_flux", {"s": 0.0}),
    ("cosine_spot_flux", {"s": 1e6}),
    ("linear_spot_flux", {}),
    ("linear_spot_flux", {"alpha": 0.5, "beta": 0.5 + 1e-9}),
    ("disc_irradiance", {}),
    ("sphere_irradiance", {}),
    ("sky_irradiance", {}),
    ("point_source_irradiance", {}),
    ("lambertian_radiosity", {}),
    ("lambertian_flux", {}),
    ("sampled_lambertian_flux", {}),
    ("levoy_sun_solid_angle", {}),
    ("levoy_from_image_means", {}),
    ("true_sun_solid_angle", {}),
    ("true_sun_solid_angle", {"distance_au": rm.PERIHELION_AU}),
    ("true_sun_solid_angle", {"distance_au": rm.APHELION_AU}),
    ("sun_sky_luminance_ratio", {}),
    ("solid_angle_to_angular_diameter", {}),
]


def _levoy_extra(omega):
    true_mean = float(rm.true_sun_solid_angle(1.0))
    return {
        "angular_diameter_deg": math.degrees(float(rm.solid_angle_to_angular_diameter(omega))),
        "true_solid_angle_mean_sr": true_mean,
        "true_solid_angle_perihelion_sr": float(rm.true_sun_solid_angle(rm.PERIHELION_AU)),
        "true_solid_angle_aphelion_sr": float(rm.true_sun_solid_angle(rm.APHELION_AU)),
        "true_angular_diameter_mean_deg":
            math.degrees(float(rm.solid_angle_to_angular_diameter(true_mean))),
        "ratio_to_true_mean": omega / true_mean,
    }


def _exercise(exercise_id):
    try:
        return EXERCISES[exercise_id]
    except KeyError:
        raise UsageError(f"unknown lab exercise {quote(exercise_id)}; valid exercises: "
                         f"{', '.join(EXERCISES)}") from None


def evaluate(exercise_id, params=None, settings=None):
    """Evaluate one exercise: closed form, quadrature and QMC.

    Parameters
    ----------
    exercise_id
        A key of :data:`EXERCISES` (the library function's name).
    params
        Overrides of the exercise's default parameters (units as in the
        library function's docstring).
    settings
        :class:`LabSettings`; the defaults are benchmarked for < 0.2 s a row.

    Returns
    -------
    LabRow

    Raises
    ------
    sunshade.errors.UsageError
        For an unknown id or parameter name, or a parameter value the closed
        form rejects (the message names the exercise and the argument).
    """
    ex = _exercise(exercise_id)
    settings = settings or LabSettings()
    p = dict(ex.defaults)
    for name, value in (params or {}).items():
        if name not in ex.defaults:
            raise UsageError(f"{exercise_id} has no parameter {quote(name)}; valid parameters: "
                             f"{', '.join(ex.defaults) or '(none)'}")
        p[name] = float(value)
        if math.isinf(p[name]):  # NaN is the closed forms' to refuse, with their own message
            raise UsageError(f"{exercise_id}: {name} must be finite, got {p[name]:g}")
    t0 = time.perf_counter()
    try:
        # Parameters near the float limits overflow: refused below, never a numpy warning line.
        with np.errstate(all="ignore"):
            closed = ex.closed(p)
            quad = ex.numerical(p, "quadrature", settings)
            qmc = ex.numerical(p, "qmc", settings)
            offset = float(ex.offset(p, closed)) if ex.offset else 0.0
    except ValueError as exc:
        raise UsageError(f"{exercise_id}: {exc}") from None
    except (OverflowError, FloatingPointError, ZeroDivisionError) as exc:
        raise UsageError(f"{exercise_id}: the parameters {_shown(params)} overflow a float "
                         f"({exc.args[-1] if exc.args else exc}); give values nearer the defaults") from None
    except RuntimeError as exc:  # scipy's root finders: "Failed to converge after 200 iterations"
        raise UsageError(f"{exercise_id}: no numerical solution for the parameters {_shown(params)} "
                         f"({exc}); give values nearer the defaults") from None
    seconds = time.perf_counter() - t0
    num, num_err = float(quad.value), float(quad.error)
    qv, qe = float(qmc.value), float(qmc.error)
    values = {"closed form": closed, "quadrature": num, "QMC": qv, "model offset": offset}
    if not all(math.isfinite(v) for v in values.values()):
        shown = ", ".join(f"{k} {v:g}" for k, v in values.items())
        raise UsageError(f"{exercise_id}: with the parameters {_shown(params)} a result is not a finite "
                         f"number ({shown}); give values nearer the defaults")
    expected = closed + offset
    floor = FLOOR * abs(closed)
    agrees = (abs(num - expected) <= num_err + floor) and (abs(qv - expected) <= QMC_Z * qe + floor)

    def rel(x):
        if closed == 0:
            return abs(x)
        return abs(x - closed) / abs(closed)
    extra = _levoy_extra(closed) if exercise_id.startswith("levoy_") else {}
    if exercise_id == "sun_sky_luminance_ratio":
        extra = {"implied_by_solid_angle_sr": p["sun_solid_angle_sr"]}
    return LabRow(ex.id, ex.seed_exercise, ex.title, p, closed, num, num_err, rel(num), qv, qe,
                  rel(qv), offset, ex.units, bool(agrees), seconds, ex.note, extra)


def _shown(params) -> str:
    return quote(", ".join(f"{k}={float(v):g}" for k, v in (params or {}).items()))


def run_table(rows=None, settings=None):
    """Evaluate the lab table (:data:`DEFAULT_ROWS` unless ``rows`` is given)."""
    return [evaluate(i, p, settings) for i, p in (DEFAULT_ROWS if rows is None else rows)]


_NUMBER = r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?"


_PI_EXPR = re.compile(rf"^(?:({_NUMBER})\s*\*?\s*)?pi(?:\s*/\s*({_NUMBER}))?$")


def _parse_value(text):
    text = text.strip()
    try:
        return float(text)
    except ValueError:
        pass
    m = _PI_EXPR.match(text.lower())
    if m:
        num = float(m.group(1)) if m.group(1) else 1.0
        den = float(m.group(2)) if m.group(2) else 1.0
        if den != 0:
            return num * np.pi / den
    raise ValueError(text)


def parse_params(items, exercise_id):
    """``["NAME=VALUE", ...]`` -> ``{name: float}``; values may be ``pi``, ``2pi``, ``pi/3``."""
    ex = _exercise(exercise_id)
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--param must be NAME=VALUE, got {quote(item)}; parameters of "
                             f"{exercise_id}: {', '.join(ex.defaults) or '(none)'}")
        if name not in ex.defaults:
            raise UsageError(f"{exercise_id} has no parameter {quote(name)}; valid parameters: "
                             f"{', '.join(ex.defaults) or '(none)'}")
        try:
            out[name] = _parse_value(value)
        except ValueError:
            raise UsageError(f"--param {name}: {quote(value)} is not a number "
                             "(use e.g. 1e-9, 0.5, pi/3)") from None
    return out
