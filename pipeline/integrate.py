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
:mod:`pipeline.radiometry`, which re-exports it) stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "IntegrationResult",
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

    if method == "quadrature":
        from scipy.integrate import cubature

        value, error, evals = 0.0, 0.0, 0
        for ta, tb in tpieces:
            for pa, pb in ppieces:
                res = cubature(lambda x: integrand(x[:, 0], x[:, 1]), [ta, pa], [tb, pb],
                               rule="gk21", rtol=rtol, atol=atol,
                               max_subdivisions=max_subdivisions)
                value = value + res.estimate
                error = error + res.error
                # gk21 x gk21 product rule: 441 points per region visited.
                evals += 441 * (1 + 2 * int(res.subdivisions))
        return IntegrationResult(value, error, "quadrature", evals)

    if method == "qmc":
        from scipy.stats import qmc

        if replicates < 2:
            raise ValueError(f"replicates must be >= 2 for a standard error, got {replicates!r}")
        if n < 2:
            raise ValueError(f"n must be >= 2, got {n!r}")
        m = int(np.ceil(np.log2(n)))
        ta, tb = (float(v) for v in zenith_limits)
        pa, pb = (float(v) for v in azimuth_limits)
        measure = (tb - ta) * (pb - pa)
        rng = np.random.default_rng(seed)
        estimates = []
        for _ in range(replicates):
            u = qmc.Sobol(d=2, scramble=True, rng=rng).random_base2(m)
            theta = ta + u[:, 0] * (tb - ta)
            phi = pa + u[:, 1] * (pb - pa)
            estimates.append(measure * np.mean(integrand(theta, phi), axis=0))
        estimates = np.asarray(estimates)
        value = estimates.mean(axis=0)
        error = estimates.std(axis=0, ddof=1) / np.sqrt(replicates)
        if np.ndim(value) == 0:
            value, error = float(value), float(error)
        return IntegrationResult(value, error, "qmc", replicates * 2**m)

    raise ValueError(f"method must be 'quadrature' or 'qmc', got {method!r}")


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
