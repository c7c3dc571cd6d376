"""sunshade.physics.integrate: quadrature and quasi-Monte Carlo on the hemisphere and the sphere."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sunshade.physics.integrate as qi

PI = np.pi


def test_integrator_reproduces_known_integrals():
    r = qi.integrate_hemisphere(lambda t, p: 1 + 2 * np.cos(t))
    assert r.value == pytest.approx(PI + 4 * PI / 3, rel=1e-12)
    assert r.method == "quadrature" and r.error < 1e-9 and r.n_evaluations > 0
    r = qi.integrate_sphere(lambda t, p: np.cos(p) ** 2 * np.cos(t) ** 2)
    assert r.value == pytest.approx(2 * PI / 3, rel=1e-12)  # (2/3) * pi
    r = qi.integrate_hemisphere(lambda t, p: np.ones_like(t), weight="none")
    assert r.value == pytest.approx(2 * PI, rel=1e-13)


def test_integrator_tilted_receiver_under_uniform_sky():
    # Sky view factor of a plane tilted by beta: (1 + cos beta) / 2.
    beta = 0.7
    r = qi.integrate_hemisphere(lambda t, p: np.ones_like(t), normal=(beta, 0.3), rtol=1e-8)
    assert r.value == pytest.approx(PI * (1 + math.cos(beta)) / 2, rel=1e-7)


def test_integrator_vector_valued_and_callable_weight():
    def spectral(t, p):
        return np.stack([np.ones_like(t), np.cos(t)], axis=-1)
    r = qi.integrate_hemisphere(spectral)
    np.testing.assert_allclose(r.value, [PI, 2 * PI / 3], rtol=1e-12)
    q = qi.integrate_hemisphere(spectral, method="qmc")
    assert np.all(np.abs(q.value - [PI, 2 * PI / 3]) <= 4 * q.error)
    w = qi.integrate_hemisphere(lambda t, p: np.ones_like(t), weight=lambda t, p: np.cos(t) ** 2)
    assert w.value == pytest.approx(2 * PI / 3, rel=1e-12)


def test_integrator_breaks_for_discontinuities():
    edge = 0.3
    f = lambda t, p: (t <= edge).astype(float)  # noqa: E731
    r = qi.integrate_sphere(f, zenith_breaks=(edge,))
    assert r.value == pytest.approx(2 * PI * (1 - math.cos(edge)), rel=1e-12)


def test_integrator_qmc_standard_error_is_honest():
    f = lambda t, p: np.exp(-t) * (1 + np.cos(p))  # noqa: E731
    exact = qi.integrate_hemisphere(f).value
    errs = [(qi.integrate_hemisphere(f, method="qmc", seed=s, n=1024, replicates=8))
            for s in range(5)]
    z = [abs(e.value - exact) / e.error for e in errs]
    assert max(z) < 5 and all(e.error > 0 for e in errs)
    assert errs[0].n_evaluations == 8 * 1024


@pytest.mark.parametrize("kwargs, match", [
    (dict(weight="sine"), "weight must be"),
    (dict(method="mc"), "method must be"),
    (dict(method="qmc", replicates=1), "replicates"),
    (dict(zenith_limits=(1.0, 0.5)), "zenith_limits"),
    (dict(weight="none", normal=(0.1, 0.0)), "normal is only used"),
])
def test_integrator_rejects_bad_options(kwargs, match):
    with pytest.raises(ValueError, match=match):
        qi.integrate_sphere(lambda t, p: np.ones_like(t), **kwargs)
