"""``sunshade lab`` end to end: the table, JSON, user parameters, usage errors and disagreement."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from sunshade.app.lab import DEFAULT_ROWS, EXERCISES
from sunshade.cli import run

REQUIRED_KEYS = {"id", "params", "closed_form", "numerical", "rel_error", "units"}


def test_cli_table(capsys):
    assert run(["lab"]) == 0
    out = capsys.readouterr().out
    for word in ("exercise", "parameters", "closed form", "numerical", "rel diff", "units"):
        assert word in out
    for i in EXERCISES:
        assert i in out
    assert f"{len(DEFAULT_ROWS)}/{len(DEFAULT_ROWS)} rows agree" in out


def test_cli_json(capsys):
    assert run(["lab", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert isinstance(rows, list) and len(rows) == len(DEFAULT_ROWS)
    for row in rows:
        assert REQUIRED_KEYS <= set(row)
        assert isinstance(row["params"], dict)
        assert isinstance(row["closed_form"], float) and isinstance(row["numerical"], float)
        assert row["agrees"] is True


def test_cli_one_exercise_at_user_parameters(capsys):
    assert run(["lab", "spherical_cap_area", "--param", "theta0=1e-9", "--json"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert row["id"] == "spherical_cap_area" and row["params"] == {"theta0": 1e-9}
    assert row["closed_form"] == pytest.approx(math.pi * 1e-18, rel=1e-15)
    assert row["rel_error"] < 1e-12
    assert run(["lab", "linear_spot_flux", "--param", "alpha=pi/3", "--param", "beta=pi/3"]) == 0
    out = capsys.readouterr().out
    assert "linear_spot_flux" in out and "alpha=1.0472" in out and "1/1 rows agree" in out
    assert run(["lab", "sphere_solid_angle", "--param", "R=1", "--param", "D=1e15"]) == 0
    assert "3.14159265358979e-30" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["lab", "nope"], "unknown lab exercise 'nope'; valid exercises: sphere_area"),
    (["lab", "spherical_cap_area", "--param", "phi=1"], "has no parameter 'phi'; valid parameters: theta0"),
    (["lab", "spherical_cap_area", "--param", "theta0"], "--param must be NAME=VALUE"),
    (["lab", "spherical_cap_area", "--param", "theta0=abc"], "'abc' is not a number"),
    (["lab", "spherical_cap_area", "--param", "theta0=4"], "theta0 must be in [0.0, pi], got 4.0"),
    (["lab", "sphere_solid_angle", "--param", "R=2", "--param", "D=1"], "R must be <= D"),
    (["lab", "linear_spot_flux", "--param", "beta=0.1"], "beta must be >= alpha"),
    (["lab", "levoy_sun_solid_angle", "--param", "sun_fraction=0"], "no direct sun"),
    (["lab", "levoy_from_image_means", "--param", "shadow_mean=0"], "shadow_mean"),
    (["lab", "--param", "theta0=1"], "--param needs an EXERCISE"),
    (["lab", "--rtol", "0"], "--rtol must be > 0"),
])
def test_cli_usage_errors(capsys, argv, message):
    assert run(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("sunshade: error: ") and message in err
    assert err.count("\n") == 1  # one line, no traceback


def test_cli_reports_disagreement_with_exit_1(monkeypatch, capsys):
    ex = EXERCISES["sphere_area"]
    monkeypatch.setitem(EXERCISES, "sphere_area",
                        replace(ex, closed_form=lambda r: 4.1 * math.pi * r * r))
    assert run(["lab", "sphere_area"]) == 1
    captured = capsys.readouterr()
    assert "NO" in captured.out and "disagree for: sphere_area" in captured.err
