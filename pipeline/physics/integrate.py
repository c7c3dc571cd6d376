"""Numerical integration over the sphere and the hemisphere.

Two independent estimators of

.. math:: I = \\int_{\\phi_a}^{\\phi_b}\\int_{\\theta_a}^{\\theta_b}
          f(\\theta, \\phi)\\, w(\\theta, \\phi)\\, \\sin\\theta\\, d\\theta\\, d\\phi

for a vectorised integrand :math:`f` of zenith :math:`\\theta` and azimuth
:math:`\\phi` [rad]:

* ``method="quadrature"``: adaptive Gauss-Kronrod product cubature
  (:func:`scipy.integrate.cubature`), with the zenith range split at
  ``zenith_breaks`` (put every discontinuity of :math:`f` there: a disc edge,
  a spot cone, the sun's limb) so that each piece is smooth.  The error is the
  cubature's own estimate.
* ``method="qmc"``: randomised quasi-Monte Carlo, ``replicates`` independent
  Owen-scrambled Sobol' sequences of ``n`` points each
  (:class:`scipy.stats.qmc.Sobol`), mapped linearly onto the
  :math:`(\\theta, \\phi)` rectangle; the estimate is the replicates' mean and
  the error its standard error.  It knows nothing about the integrand's
  structure, which is what makes it an independent check.

The :math:`(\\theta, \\phi)` rectangle is used rather than an area-preserving
map of the sphere on purpose: its measure :math:`\\Delta\\theta\\,\\Delta\\phi`
involves no spherical closed form, so integrating a constant over a cap does
not reproduce the cap-area formula by construction.

scipy is imported inside the functions so that importing this module (and
:mod:`sunshade.physics.radiometry`, which re-exports it) stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = [
    "IntegrationResult",
    "integrate_box",
    "integrate_sphere",
    "integrate_hemisphere",
]


@dataclass(frozen=True)
class IntegrationResult:
    """An integral and how well it is known.

    Attributes
    ----------
    value
        The estimate (float, or an array for array-valued integrands).
    error
        Absolute error estimate: the cubature's estimate for
        ``"quadrature"``, the standard error over replicates for ``"qmc"``.
    method
        ``"quadrature"`` or ``"qmc"``.
    n_evaluations
        Number of integrand evaluations (points), a cost measure.
    """

    value: float | np.ndarray
    error: float | np.ndarray
    method: str
    n_evaluations: int


def _direction_cosine(normal):
    """Return w(theta, phi) = max(0, omega . n) for a receiver normal (zenith, azimuth) [rad]."""
    tn, pn = (float(v) for v in normal)
    st, ct = np.sin(tn), np.cos(tn)

    def w(theta, phi):
        c = np.cos(theta) * ct + np.sin(theta) * st * np.cos(phi - pn)
        return np.maximum(c, 0.0)

    return w


def _weight_function(weight, normal):
    if callable(weight):
        if normal is not None:
            raise ValueError("normal is only used with weight='cosine'; "
                             "a callable weight must include its own normal")
        return weight
    if weight == "cosine":
        return _direction_cosine((0.0, 0.0) if normal is None else normal)
    if weight == "none":
        if normal is not None:
            raise ValueError("normal is only used with weight='cosine'")
        return None
    raise ValueError(f"weight must be 'cosine', 'none' or a callable w(zenith, azimuth), "
                     f"got {weight!r}")


def _pieces(lo, hi, breaks, name):
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi < lo:
        raise ValueError(f"{name} must be finite with lower <= upper, got ({lo!r}, {hi!r})")
    inner = sorted(float(b) for b in breaks if lo < float(b) < hi)
    edges = [lo, *inner, hi]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a]


@lru_cache(maxsize=16)
def _sobol_points(d, m, replicates, seed):
    """Scrambled Sobol' point sets, cached: the lab's root finders call the QMC
    estimator dozens of times with the same points, and reusing them also makes
    the estimate a smooth, deterministic function of the domain."""
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    # bits=52: with scipy's default 30 bits every point is a multiple of 2**-30,
    # which biases each estimate by ~1e-9 relative, far above the standard
    # error of a smooth integrand; 64 bits scrambles worse (measured: 1e4 x the
    # standard error of 52 bits on a sine).
    pts = np.stack([qmc.Sobol(d=d, scramble=True, bits=52, rng=rng).random_base2(m)
                    for _ in range(replicates)])
    pts.setflags(write=False)
    return pts


def integrate_box(func, lower, upper, *, method="quadrature", rtol=1e-10, atol=0.0,
                  n=4096, replicates=16, seed=0, max_subdivisions=10_000):
    """Integrate a vectorised ``func(x)`` over the box ``lower <= x <= upper``.

    The engine under :func:`integrate_sphere`, for integrals that are not over
    directions (an emitting area, an infinite plane).

    Parameters
    ----------
    func
        Callable taking ``x`` of shape ``(m, d)`` and returning shape
        ``(m,)`` or ``(m, ...)``.
    lower, upper
        Box corners, length ``d``; quadrature accepts infinite limits, QMC
        needs finite ones.
    method
        ``"quadrature"`` (adaptive Gauss-Kronrod product cubature, the error
        is its estimate) or ``"qmc"`` (``replicates`` scrambled Sobol' sets of
        ``n`` points, rounded up to a power of two; the error is the standard
        error of their mean).
    rtol, atol, max_subdivisions
        Quadrature tolerances [1] and [units of the result], subdivision cap.
    n, replicates, seed
        QMC sample size per replicate, number of replicates (>= 2), seed.

    Returns
    -------
    IntegrationResult

    Examples
    --------
    >>> r = integrate_box(lambda x: x[:, 0] * x[:, 1], [0, 0], [1, 2])
    >>> round(float(r.value), 12)
    1.0
    """
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    if lo.shape != hi.shape or lo.ndim != 1:
        raise ValueError(f"lower and upper must be 1-D of equal length, got {lo.shape}, {hi.shape}")
    if np.any(hi < lo):
        raise ValueError(f"upper must be >= lower, got lower={lower!r}, upper={upper!r}")
    if method == "quadrature":
        from scipy.integrate import cubature

        res = cubature(lambda x: np.asarray(func(x), dtype=np.float64), lo, hi, rule="gk21",
                       rtol=rtol, atol=atol, max_subdivisions=max_subdivisions)
        # gk21 product rule: 21**d points per region evaluated (the parent and two halves).
        evals = 21 ** lo.size * (1 + 2 * int(res.subdivisions))
        return IntegrationResult(res.estimate, res.error, "quadrature", evals)
    if method == "qmc":
        if replicates < 2:
            raise ValueError(f"replicates must be >= 2 for a standard error, got {replicates!r}")
        if n < 2:
            raise ValueError(f"n must be >= 2, got {n!r}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("qmc needs finite lower and upper limits; map the domain first")
        m = int(np.ceil(np.log2(n)))
        pts = _sobol_points(lo.size, m, int(replicates), seed)
        measure = float(np.prod(hi - lo))
        estimates = np.stack([measure * np.mean(np.asarray(func(lo + u * (hi - lo)),
                                                           dtype=np.float64), axis=0)
                              for u in pts])
        value = estimates.mean(axis=0)
        error = estimates.std(axis=0, ddof=1) / np.sqrt(replicates)
        if np.ndim(value) == 0:
            value, error = float(value), float(error)
        return IntegrationResult(value, error, "qmc", int(replicates) * 2**m)
    raise ValueError(f"method must be 'quadrature' or 'qmc', got {method!r}")


def integrate_sphere(func, *, weight="none", normal=None, zenith_limits=(0.0, np.pi),
                     azimuth_limits=(0.0, 2.0 * np.pi), zenith_breaks=(), azimuth_breaks=(),
                     method="quadrature", rtol=1e-10, atol=0.0, n=4096, replicates=16,
                     seed=0, max_subdivisions=10_000):
    """Integrate ``func(zenith, azimuth) * weight`` over a region of the unit sphere.

    Computes :math:`\\iint f(\\theta,\\phi)\\,w(\\theta,\\phi)\\,\\sin\\theta\\,
    d\\theta\\,d\\phi` over :math:`\\theta \\in` ``zenith_limits``,
    :math:`\\phi \\in` ``azimuth_limits``: the solid-angle measure
    :math:`d\\omega = \\sin\\theta\\,d\\theta\\,d\\phi` is built in, so a
    radiance [W m⁻² sr⁻¹] with ``weight="cosine"`` integrates to an
    irradiance [W m⁻²], an intensity [W sr⁻¹] with ``weight="none"`` to a
    flux [W], and ``func = 1`` to a solid angle [sr].

    Parameters
    ----------
    func
        Vectorised callable ``func(zenith, azimuth)`` taking two arrays of the
        same shape ``(m,)`` [rad] and returning an array of shape ``(m,)`` or
        ``(m, ...)`` (e.g. one column per wavelength).  It must not assume
        anything about the order or number of points.
    weight
        ``"none"`` (:math:`w = 1`), ``"cosine"`` (:math:`w = \\max(0,
        \\omega\\cdot n)`, the receiver's cosine; ``n`` is ``normal``), or a
        callable ``w(zenith, azimuth)``.
    normal
        Receiver normal as ``(zenith, azimuth)`` [rad] for ``weight="cosine"``;
        default the pole :math:`\\theta = 0`.  A tilted normal whose horizon
        crosses the domain gives the integrand a kink: add the crossing to
        ``zenith_breaks`` or expect more subdivisions.
    zenith_limits, azimuth_limits
        Integration rectangle in :math:`(\\theta, \\phi)` [rad].
    zenith_breaks, azimuth_breaks
        Angles [rad] where ``func`` is discontinuous or has a kink; the
        quadrature integrates each smooth piece separately.  QMC ignores them.
    method
        ``"quadrature"`` or ``"qmc"`` (see the module docstring).
    rtol, atol
        Quadrature tolerances (relative [1], absolute [units of the result]).
        ``rtol=1e-10`` costs a few milliseconds for smooth pieces; see
        ``benchmarks/bench_lab.py`` for time against error.
    n, replicates, seed
        QMC: points per replicate (rounded up to a power of two), number of
        independently scrambled replicates (>= 2, for the standard error) and
        the seed of the scrambling.
    max_subdivisions
        Quadrature: cap on adaptive subdivisions per piece.

    Returns
    -------
    IntegrationResult
        ``value``, absolute ``error`` estimate, ``method``, ``n_evaluations``.

    Raises
    ------
    ValueError
        For an unknown ``weight`` or ``method``, reversed limits,
        ``replicates < 2`` or ``n < 2``.

    Examples
    --------
    The whole sphere is :math:`4\\pi` sr; a constant radiance seen by a
    horizontal receiver over the hemisphere gives :math:`\\pi L`:

    >>> r = integrate_sphere(lambda t, p: np.ones_like(t))
    >>> round(float(r.value / np.pi), 12)
    4.0
    >>> r = integrate_hemisphere(lambda t, p: np.full_like(t, 2.0))
    >>> round(float(r.value / np.pi), 12)
    2.0
    >>> q = integrate_hemisphere(lambda t, p: np.full_like(t, 2.0), method="qmc")
    >>> abs(q.value - 2 * np.pi) < 4 * q.error
    True
    """
    w = _weight_function(weight, normal)

    def integrand(theta, phi):
        f = np.asarray(func(theta, phi), dtype=np.float64)
        jac = np.sin(theta) if w is None else np.sin(theta) * w(theta, phi)
        jac = np.asarray(jac, dtype=np.float64)
        if f.ndim > jac.ndim:
            jac = jac.reshape(jac.shape + (1,) * (f.ndim - jac.ndim))
        return f * jac

    tpieces = _pieces(*zenith_limits, zenith_breaks, "zenith_limits")
    ppieces = _pieces(*azimuth_limits, azimuth_breaks, "azimuth_limits")

    if method not in ("quadrature", "qmc"):
        raise ValueError(f"method must be 'quadrature' or 'qmc', got {method!r}")

    def f2(x):
        return integrand(x[:, 0], x[:, 1])

    common = dict(method=method, rtol=rtol, atol=atol, n=n, replicates=replicates, seed=seed,
                  max_subdivisions=max_subdivisions)
    if method == "qmc":
        # Breaks help only the quadrature; QMC samples the whole rectangle.
        (ta, tb), (pa, pb) = zenith_limits, azimuth_limits
        return integrate_box(f2, [ta, pa], [tb, pb], **common)
    boxes = [([ta, pa], [tb, pb]) for ta, tb in tpieces for pa, pb in ppieces]
    evals = 0
    if len(boxes) > 1:
        # A relative tolerance per piece would chase the digits of pieces that
        # are negligible (the far tail of a narrow lobe, ~1e-300): instead give
        # every piece an absolute tolerance from a one-region estimate of the
        # whole, so the total meets rtol.
        coarse = [integrate_box(f2, lo, hi, **{**common, "max_subdivisions": 0})
                  for lo, hi in boxes]
        evals += sum(c.n_evaluations for c in coarse)
        scale = float(np.max(np.sum([np.abs(c.value) for c in coarse], axis=0)))
        common["atol"] = max(atol, rtol * scale / len(boxes))
    value, error = 0.0, 0.0
    for lo, hi in boxes:
        res = integrate_box(f2, lo, hi, **common)
        value = value + res.value
        error = error + res.error
        evals += res.n_evaluations
    return IntegrationResult(value, error, "quadrature", evals)


def integrate_hemisphere(radiance, *, weight="cosine", normal=None,
                         zenith_limits=(0.0, 0.5 * np.pi), **kwargs):
    """Integrate a radiance distribution over the upper hemisphere.

    The same as :func:`integrate_sphere` with ``zenith_limits=(0, π/2)`` and
    ``weight="cosine"``: for a sky radiance (or luminance) distribution
    ``radiance(zenith, azimuth)`` [W m⁻² sr⁻¹] (or [cd m⁻²]) it returns the
    irradiance [W m⁻²] (or illuminance [lx]) on a horizontal surface,

    .. math:: E = \\int_0^{2\\pi}\\int_0^{\\pi/2} L(\\theta,\\phi)\\cos\\theta
              \\sin\\theta\\,d\\theta\\,d\\phi .

    With ``weight="none"`` it returns the integral over solid angle (a
    luminance-weighted solid angle, or a flux from an intensity); with a
    tilted ``normal=(zenith, azimuth)`` the irradiance on a tilted plane from
    the sky hemisphere (ground not included).

    Parameters
    ----------
    radiance
        Vectorised callable of ``(zenith, azimuth)`` [rad], as in
        :func:`integrate_sphere`.  For a sky with a sun, pass the solar
        position's zenith as a break when the distribution has a
        discontinuity there, and prefer quadrature over QMC for peaked
        circumsolar terms.
    weight, normal, zenith_limits
        As in :func:`integrate_sphere` (defaults: cosine, zenith normal,
        [0, π/2]).
    **kwargs
        Passed to :func:`integrate_sphere` (``method``, ``rtol``, ``n`` ...).

    Returns
    -------
    IntegrationResult

    Examples
    --------
    A uniform sky of radiance 1 gives :math:`E = \\pi`:

    >>> r = integrate_hemisphere(lambda t, p: np.ones_like(t))
    >>> round(float(r.value), 12) == round(np.pi, 12)
    True

    A sky brighter at the zenith, :math:`L = \\cos\\theta`, gives
    :math:`2\\pi/3`:

    >>> r = integrate_hemisphere(lambda t, p: np.cos(t))
    >>> round(float(r.value * 3 / (2 * np.pi)), 12)
    1.0
    """
    return integrate_sphere(radiance, weight=weight, normal=normal,
                            zenith_limits=zenith_limits, **kwargs)
