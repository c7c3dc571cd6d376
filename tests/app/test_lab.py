"""sunshade.app.lab: every seed exercise, its closed form against quadrature and quasi-Monte Carlo."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import sunshade.physics.radiometry as rm
from sunshade.app.lab import EXERCISES, FLOOR, QMC_Z, evaluate, parse_params, run_table
from sunshade.errors import UsageError


@pytest.fixture(scope="module")
def table():
    return run_table()


def test_every_exercise_of_the_seed_is_in_the_table(table):
    ids = {r.id for r in table}
    assert ids == set(EXERCISES)
    assert {e.seed_exercise for e in EXERCISES.values()} == {1, 2, 3, 4, 5, 6}
    for required in ("sphere_area", "spherical_cap_area", "spherical_wedge_area",
                     "plane_solid_angle", "sphere_solid_angle", "isotropic_point_flux",
                     "cosine_spot_flux", "linear_spot_flux", "point_source_irradiance",
                     "disc_irradiance", "sphere_irradiance", "sky_irradiance",
                     "lambertian_radiosity", "lambertian_flux", "sampled_lambertian_flux",
                     "levoy_sun_solid_angle", "levoy_from_image_means"):
        assert required in ids
    # ids are the library's function names (Levoy's two are the lab's own).
    for i in ids - {"levoy_sun_solid_angle", "levoy_from_image_means"}:
        assert i in rm.__all__ and callable(getattr(rm, i))


def test_closed_form_and_both_integrators_agree(table):
    for r in table:
        assert r.agrees, r
        expected = r.closed_form + r.offset
        assert abs(r.numerical - expected) <= r.numerical_error + FLOOR * abs(r.closed_form), r
        assert abs(r.qmc - expected) <= QMC_Z * r.qmc_stderr + FLOOR * abs(r.closed_form), r
        assert r.numerical_error >= 0 and r.qmc_stderr >= 0


def test_quadrature_is_tight_where_the_closed_form_is_exact(table):
    # Not merely "within its own error estimate": the cubature matches to ~1e-10
    # except the sampled-grid row, whose error is the grid's.
    for r in table:
        if r.offset == 0 and r.id != "sampled_lambertian_flux":
            assert r.rel_error < 1e-9, r


def test_the_stable_regimes_are_in_the_table(table):
    params = {(r.id, tuple(sorted(r.params.items()))) for r in table}
    assert ("spherical_cap_area", (("theta0", 4.65e-3),)) in params
    assert any(r.id == "sphere_solid_angle" and r.params["D"] / r.params["R"] >= 1e8 for r in table)
    assert any(r.id == "linear_spot_flux" and 0 < r.params["beta"] - r.params["alpha"] < 1e-8
               for r in table)
    assert any(r.id == "cosine_spot_flux" and r.params["s"] == 0 for r in table)


def test_levoy_numbers(table):
    rows = {r.id: r for r in table}
    levoy = rows["levoy_sun_solid_angle"]
    assert levoy.closed_form == pytest.approx(4 * math.pi / 300000, rel=1e-15)
    assert levoy.closed_form == pytest.approx(4.19e-5, rel=1e-3)
    assert levoy.extra["angular_diameter_deg"] == pytest.approx(0.4184, abs=1e-4)
    assert levoy.extra["true_solid_angle_mean_sr"] == pytest.approx(6.794e-5, rel=1e-3)
    assert (levoy.extra["true_solid_angle_perihelion_sr"] > levoy.extra["true_solid_angle_mean_sr"]
            > levoy.extra["true_solid_angle_aphelion_sr"])
    assert levoy.extra["ratio_to_true_mean"] == pytest.approx(0.6165, abs=1e-3)
    # The point-sun approximation is the only gap, and it is Omega / 4 pi.
    assert levoy.rel_error == pytest.approx(levoy.closed_form / (4 * math.pi), rel=1e-3)
    means = rows["levoy_from_image_means"]
    assert means.closed_form == pytest.approx((27 / 7 - 1) * math.pi / 300000, rel=1e-15)
    rho = rows["sun_sky_luminance_ratio"]
    assert rho.closed_form == pytest.approx(184954.3, rel=1e-5)
    years = sorted(r.closed_form for r in table if r.id == "true_sun_solid_angle")
    assert years[0] == pytest.approx(6.573e-5, rel=1e-3) and years[-1] == pytest.approx(7.027e-5, rel=1e-3)


def test_a_wrong_closed_form_is_caught(monkeypatch):
    ex = EXERCISES["spherical_cap_area"]
    wrong = replace(ex, closed_form=lambda theta0: rm.spherical_cap_area(theta0) * (1 + 1e-7))
    monkeypatch.setitem(EXERCISES, "spherical_cap_area", wrong)
    assert not evaluate("spherical_cap_area").agrees
    # The naive form is caught too, in the sun regime.
    naive = replace(ex, closed_form=lambda theta0: np.float32(2 * np.pi) * (
        np.float32(1) - np.cos(np.float32(theta0))))
    monkeypatch.setitem(EXERCISES, "spherical_cap_area", naive)
    assert not evaluate("spherical_cap_area", {"theta0": 4.65e-3}).agrees


def test_library_usage_error_type():
    with pytest.raises(UsageError, match="valid exercises"):
        evaluate("cap")
    with pytest.raises(UsageError, match="valid parameters: r"):
        evaluate("sphere_area", {"radius": 2})
    assert parse_params(["theta0=2pi/4", "theta0=1e-3"], "spherical_cap_area") == {"theta0": 1e-3}
    assert parse_params(["theta0=2pi/4"], "spherical_cap_area")["theta0"] == pytest.approx(math.pi / 2)
