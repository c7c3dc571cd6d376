"""Measure the lab's closed forms and integrators; regenerate docs/stability.md.

Two measurements, standalone (``.venv/bin/python benchmarks/bench_lab.py``,
well under a minute on one core):

1. Stability: the worst error of each stable closed form of
   :mod:`sunshade.physics.radiometry` and of its textbook ("naive") form, against
   mpmath at 50 digits, over log-uniform inputs spanning the issue's ranges,
   in float64 and float32 (float32 arithmetic for float32 inputs).  Written to
   ``benchmarks/results/stability.csv`` and, as a table, ``docs/stability.md``.
2. Integrators: time against actual and estimated error of the adaptive
   cubature (over ``rtol``) and of the randomised QMC estimator (over the
   sample count), on representative lab integrals, and the time of the whole
   ``sunshade lab`` table at the default settings.  Written to
   ``benchmarks/results/lab_integrators.csv``.
"""

from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

import mpmath as mp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sunshade.app.lab import EXERCISES, LabSettings, run_table
from sunshade.physics import radiometry as rm
from sunshade.report.tables import _fmt_params

RESULTS = ROOT / "benchmarks" / "results"
DOCS = ROOT / "docs" / "stability.md"
N_SAMPLES = 3000
mp.mp.dps = 50
TWO_PI = 2 * np.pi


def mpf(x):
    return mp.mpf(float(x))


def log_uniform(rng, lo, hi, n):
    return 10.0 ** rng.uniform(math.log10(lo), math.log10(hi), n)


# Each case: name, formula text, naive text, sampler(rng, n) -> tuple of float64 arrays,
# stable(*args), naive(*args) (both evaluated in the inputs' dtype), reference(*mpf args).

def _cap_inputs(rng, n):
    return (log_uniform(rng, 1e-12, np.pi, n),)


def _naive_cap(t):
    return t.dtype.type(TWO_PI) * (1 - np.cos(t))


def _sphere_inputs(rng, n):
    excess = log_uniform(rng, 1e-12, 1e15, n)
    R = log_uniform(rng, 1e-3, 1e3, n)
    D = np.where(excess < 1, R * (1 + excess), R * excess)
    return R, D


def _naive_sphere(R, D):
    x = R / D
    return R.dtype.type(TWO_PI) * (1 - np.sqrt(1 - x * x))


def _linear_inputs(rng, n):
    width = log_uniform(rng, 1e-14, np.pi, n)
    alpha = np.where(rng.random(n) < 0.5, rng.random(n) * (np.pi - width),
                     log_uniform(rng, 1e-12, 1e-2, n))
    beta = np.minimum(alpha + width, np.pi)
    return np.ones(n), alpha, beta


def _naive_linear(I0, a, b):
    with np.errstate(invalid="ignore", divide="ignore"):
        return I0.dtype.type(TWO_PI) * I0 * (1 - (np.sin(b) - np.sin(a)) / (b - a))


def _ref_linear(I0, a, b):
    if a == b:
        return 2 * mp.pi * I0 * (1 - mp.cos(a))
    return 2 * mp.pi * I0 * (1 - (mp.sin(b) - mp.sin(a)) / (b - a))


def _cosine_inputs(rng, n):
    return log_uniform(rng, 1e-3, 1e3, n), np.concatenate([[0.0], log_uniform(rng, 1e-12, 1e8, n - 1)])


def _disc_inputs(rng, n):
    return np.ones(n), log_uniform(rng, 1e-12, 1e12, n), np.ones(n)


def _naive_disc(L, r, d):
    c = d / np.sqrt(r * r + d * d)
    return L.dtype.type(np.pi) * L * (1 - c * c)


def _diameter_inputs(rng, n):
    return (log_uniform(rng, 1e-12, 4 * np.pi, n),)


def _naive_diameter(om):
    return 2 * np.arccos(np.clip(1 - om / om.dtype.type(TWO_PI), -1, 1))


CASES = [
    ("spherical_cap_area", "4π sin²(θ0/2)", "2π(1 − cos θ0)", "θ0 ∈ [1e-12, π]",
     _cap_inputs, rm.spherical_cap_area, _naive_cap, lambda t: 2 * mp.pi * (1 - mp.cos(t))),
    ("sphere_solid_angle", "2πx² / (1 + √((D−R)/D · (1+x))), x = R/D", "2π(1 − √(1 − (R/D)²))",
     "D/R − 1 ∈ [1e-12, 1e15]", _sphere_inputs, rm.sphere_solid_angle, _naive_sphere,
     lambda R, D: 2 * mp.pi * (1 - mp.sqrt(1 - (R / D) ** 2))),
    ("linear_spot_flux", "2πI0 [2 sin²(m/2) + cos m · (1 − sinc h)] (series for h ≤ 1.5)",
     "2πI0 [1 − (sin β − sin α)/(β − α)]", "β − α ∈ [1e-14, π]",
     _linear_inputs, rm.linear_spot_flux, _naive_linear, _ref_linear),
    ("cosine_spot_flux", "2πI0 / (1 + s)", "(same: no cancellation)", "s ∈ {0} ∪ [1e-12, 1e8]",
     _cosine_inputs, rm.cosine_spot_flux, None, lambda I0, s: 2 * mp.pi * I0 / (s + 1)),
    ("disc_irradiance", "πL (r / hypot(r, d))²", "πL (1 − cos² a), cos a = d/√(r² + d²)",
     "r/d ∈ [1e-12, 1e12]", _disc_inputs, rm.disc_irradiance, _naive_disc,
     lambda L, r, d: mp.pi * L * r * r / (r * r + d * d)),
    ("solid_angle_to_angular_diameter", "4 arcsin √(Ω/4π)", "2 arccos(1 − Ω/2π)",
     "Ω ∈ [1e-12, 4π]", _diameter_inputs, rm.solid_angle_to_angular_diameter, _naive_diameter,
     lambda om: 4 * mp.asin(mp.sqrt(om / (4 * mp.pi)))),
]


def _errors(values, refs, dtype):
    """(worst ulp, worst relative error); a NaN or 0-for-nonzero result counts as relative 1."""
    worst_ulp, worst_rel = 0.0, 0.0
    for v, ref in zip(values, refs):
        ref_d = dtype(float(ref))
        if not np.isfinite(v):
            worst_ulp, worst_rel = math.inf, max(worst_rel, 1.0)
            continue
        rel = float(abs(mpf(v) - ref) / abs(ref)) if ref != 0 else float(v != 0)
        ulp = float(abs(mpf(v) - ref) / mpf(np.spacing(abs(ref_d)))) if ref_d != 0 else 0.0
        worst_ulp, worst_rel = max(worst_ulp, ulp), max(worst_rel, rel)
    return worst_ulp, worst_rel


def measure_stability(n=N_SAMPLES, seed=1):
    rng = np.random.default_rng(seed)
    rows = []
    for name, stable_text, naive_text, domain, sampler, stable, naive, ref in CASES:
        inputs64 = sampler(rng, n)
        for dtype in (np.float64, np.float32):
            args = [np.asarray(a, dtype=dtype) for a in inputs64]
            if name == "linear_spot_flux":  # rounding may reorder alpha, beta in float32
                args[2] = np.maximum(args[1], args[2])
            if name == "sphere_solid_angle":
                args[1] = np.maximum(args[0], args[1])
            refs = [ref(*(mpf(a[i]) for a in args)) for i in range(n)]
            s_ulp, s_rel = _errors(np.asarray(stable(*args)), refs, dtype)
            if naive is None:
                n_ulp, n_rel = s_ulp, s_rel
            else:
                with np.errstate(all="ignore"):
                    n_ulp, n_rel = _errors(np.asarray(naive(*args)), refs, dtype)
            rows.append(dict(function=name, dtype=np.dtype(dtype).name, domain=domain,
                             stable_form=stable_text, naive_form=naive_text,
                             stable_max_ulp=s_ulp, stable_max_rel=s_rel,
                             naive_max_ulp=n_ulp, naive_max_rel=n_rel, samples=n))
    return rows


def _time(f, repeat=3):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


INTEGRALS = [
    ("cap theta0=pi/3", "spherical_cap_area", {"theta0": np.pi / 3}),
    ("cap theta0=4.65e-3 (sun)", "spherical_cap_area", {"theta0": 4.65e-3}),
    ("sphere D/R=1e8", "sphere_solid_angle", {"R": 1.0, "D": 1e8}),
    ("cosine spot s=10", "cosine_spot_flux", {"I0": 1.0, "s": 10.0}),
    ("cosine spot s=1e6", "cosine_spot_flux", {"I0": 1.0, "s": 1e6}),
    ("linear spot pi/6..pi/3", "linear_spot_flux", {"I0": 1.0, "alpha": np.pi / 6, "beta": np.pi / 3}),
    ("sphere irradiance tilted", "sphere_irradiance", {"L": 1.0, "R": 1.0, "D": 3.0, "theta": np.pi / 4}),
    ("plane (infinite domain)", "plane_solid_angle", {"h": 1.0}),
    ("Levoy root (80/20)", "levoy_sun_solid_angle", {}),
]


def measure_integrators():
    rows = []
    for label, ex_id, params in INTEGRALS:
        ex = EXERCISES[ex_id]
        p = {**ex.defaults, **params}
        closed = ex.closed(p)
        expected = closed + (ex.offset(p, closed) if ex.offset else 0.0)
        for rtol in (1e-6, 1e-8, 1e-10, 1e-12):
            s = LabSettings(rtol=rtol)
            t, res = _time(lambda: ex.numerical(p, "quadrature", s))
            rows.append(dict(integral=label, method="quadrature", setting=f"rtol={rtol:g}",
                             seconds=t, evaluations=res.n_evaluations,
                             actual_rel_error=abs(res.value - expected) / abs(closed),
                             estimated_rel_error=res.error / abs(closed)))
        for n in (256, 1024, 4096, 16384):
            s = LabSettings(qmc_n=n)
            t, res = _time(lambda: ex.numerical(p, "qmc", s))
            rows.append(dict(integral=label, method="qmc", setting=f"n={n}x{s.qmc_replicates}",
                             seconds=t, evaluations=res.n_evaluations,
                             actual_rel_error=abs(res.value - expected) / abs(closed),
                             estimated_rel_error=res.error / abs(closed)))
    return rows


def _fmt_err(x):
    if math.isinf(x):
        return "NaN/inf"
    return f"{x:.2g}"


def write_docs(stab, table_seconds, slowest_row):
    lines = [
        "# Numerical stability of the lab's closed forms",
        "",
        "Generated by `benchmarks/bench_lab.py` (do not edit by hand): the worst error over "
        f"{stab[0]['samples']} log-uniform inputs per function and dtype, against mpmath at 50 "
        "digits evaluated at the exact (rounded) inputs.  float32 rows compute in float32 "
        "(float32 in → float32 out).  *ulp* is |error| / spacing(reference in that dtype); "
        "*rel* is |error| / |reference|, 1 meaning every digit lost (0, or NaN, for a nonzero "
        "answer).  `tests/physics/test_radiometry.py` checks the stable forms at ≤ 8 ulp with hypothesis.",
        "",
        "| function | stable form | naive form | domain | dtype | stable worst ulp | stable worst rel | naive worst ulp | naive worst rel |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in stab:
        lines.append(f"| `{r['function']}` | {r['stable_form']} | {r['naive_form']} | {r['domain']} | "
                     f"{r['dtype']} | {r['stable_max_ulp']:.2f} | {r['stable_max_rel']:.2g} | "
                     f"{_fmt_err(r['naive_max_ulp'])} | {r['naive_max_rel']:.2g} |")
    lines += [
        "",
        "Where the naive forms fail:",
        "",
        "* `2π(1 − cos θ0)`: `cos θ0` rounds to 1 for θ0 < 1.1e-8 (float64) or 2.4e-4 (float32); "
        "for the sun (θ0 = 4.65e-3) float64 keeps ~11 of its 16 digits and float32 ~2 of 7.",
        "* `1 − √(1 − (R/D)²)`: the same cancellation for D ≫ R; zero beyond D/R ≈ 1e8 "
        "(float64) and 4e3 (float32).  The rationalised form also keeps D → R exact, because "
        "D − R is exact there (Sterbenz) where `1 − x²` would not be.",
        "* `(sin β − sin α)/(β − α)`: 0/0 (NaN) at α = β, which float32 rounding of a tiny "
        "β − α produces, and noise for β − α below ~1e-8; the outer `1 − ·` cancels again for a "
        "narrow spot (α, β small).",
        "* `1 − cos² a` on the disc's axis: the disc as seen from far away.",
        "* `arccos(1 − Ω/2π)`: arccos is ill-conditioned next to 1, i.e. for every small source.",
        "",
        "The numerical column of `sunshade lab` also needed care: `cos(θ)^s` amplifies the "
        "rounding of `cos θ` s-fold (1e-10 relative at s = 1e6), so the cosine-spot integrand "
        "is evaluated as `exp(s · log1p(−2 sin²(θ/2)))`; scipy's Sobol' points default to 30 "
        "bits, which biases a QMC mean by ~1e-9 relative, so the integrator draws 52-bit points.",
        "",
        f"Whole `sunshade lab` table at the default settings: {table_seconds:.2f} s on one core "
        f"(slowest row {slowest_row[1]:.3f} s: {slowest_row[0]}; the first row also pays scipy's "
        "import).  Integrator time against error: `benchmarks/results/lab_integrators.csv`.",
        "",
    ]
    DOCS.parent.mkdir(parents=True, exist_ok=True)
    DOCS.write_text("\n".join(lines), encoding="utf-8")


def _write_csv(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def main():
    t0 = time.perf_counter()
    stab = measure_stability()
    _write_csv(RESULTS / "stability.csv", stab)
    for r in stab:
        print(f"{r['function']:34s} {r['dtype']:8s} stable {r['stable_max_ulp']:6.2f} ulp "
              f"(rel {r['stable_max_rel']:.1e})   naive rel {r['naive_max_rel']:.1e}")
    run_table()  # warm up: scipy's import is not the table's cost
    t1 = time.perf_counter()
    rows = run_table()
    table_seconds = time.perf_counter() - t1
    slowest = max(rows, key=lambda r: r.seconds)
    assert all(r.agrees for r in rows), [r.id for r in rows if not r.agrees]
    integ = measure_integrators()
    _write_csv(RESULTS / "lab_integrators.csv", integ)
    for r in integ:
        print(f"{r['integral']:28s} {r['method']:10s} {r['setting']:12s} {r['seconds'] * 1e3:8.2f} ms "
              f"actual {r['actual_rel_error']:.1e} estimated {r['estimated_rel_error']:.1e}")
    write_docs(stab, table_seconds, (f"{slowest.id} {_fmt_params(slowest.params)}", slowest.seconds))
    print(f"lab table: {table_seconds:.2f} s; benchmark total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
