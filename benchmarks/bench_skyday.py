"""The closed loop (issue 17, item 6): ρ from a RAW sky bracket, then Ω from a shadow pair.

Each synthetic day (:func:`sunshade.synthetic.skyday.render_sky_day`: a 768x512
equisolid 180° bracket of 3 frames 3 EV apart, the shortest through an ND
filter, and a 640x480 lit/shadow pair of grey ground under the same sky, all
through the synthetic Canon's model with shot and read noise) is measured the
way the README's two commands do: :func:`sunshade.app.skyraw.measure_bracket`
gives the sun's zenith, ρ and the colours; :func:`sunshade.api.solve_pair`
with ``sun_sky_ratio`` = the equivalent ρ gives Ω.  Both skies (CIE clear,
type 12, and uniform, type 5), the sun at 15°, 35° and 60°.  Beside it, the Ω
the mean-sky ρ would give (off by the sky's uniformity), and the CCT errors
of the sun and the sky [mired].  Writes ``benchmarks/results/skyraw_closed_loop.csv``.

Standalone: ``.venv/bin/python benchmarks/bench_skyday.py [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sunshade.api import solve_pair  # noqa: E402
from sunshade.app.skyraw import BracketRequest, measure_bracket  # noqa: E402
from sunshade.synthetic.skybracket import SkyBracketSpec  # noqa: E402
from sunshade.synthetic.skyday import render_sky_day  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
FIELDS = ("case", "sky", "sun_zenith_deg", "sky_uniformity", "rho_equivalent", "rho_error_percent",
          "zenith_error_deg", "k", "omega_sr", "omega_true_sr", "omega_error_percent",
          "omega_error_mean_rho_percent", "sun_cct_error_mired", "sky_cct_error_mired", "seconds_sky",
          "seconds_solve")


def closed_loop(quick: bool) -> list[dict]:
    cases = [(sky, t, z) for sky, t in (("cie-clear", 12), ("uniform", 5)) for z in (15.0, 35.0, 60.0)]
    if quick:
        cases = cases[::3]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (sky, sky_type, zen) in enumerate(cases):
            d = Path(tmp) / f"day{i}"
            spec = SkyBracketSpec(sky_type=sky_type, sun_zenith_deg=zen, sun_azimuth_deg=150.0, seed=10 + i)
            truth = render_sky_day(d, spec)
            t0 = time.perf_counter()
            m = measure_bracket([d / f for f in truth["sky_files"]],
                                BracketRequest(nd_stops={k.split("/")[-1]: v for k, v in truth["nd"].items()},
                                               colour=True))
            t1 = time.perf_counter()
            rho = m.sun_sky_luminance_ratio_equivalent
            r = solve_pair(d / truth["lit"], d / truth["shadow"], sun_sky_ratio=rho,
                           sun_zenith_deg=m.sun_zenith_deg)
            t2 = time.perf_counter()
            om, om_true = r.sun.sun_solid_angle_sr, truth["sun_solid_angle_sr"]
            c = m.colours
            rows.append({
                "case": f"{sky} z{zen:g}", "sky": sky, "sun_zenith_deg": zen,
                "sky_uniformity": m.sky_equivalent_luminance / m.sky_mean_luminance,
                "rho_equivalent": rho, "rho_error_percent": 100 * (rho / truth["rho_for_solve"] - 1),
                "zenith_error_deg": m.sun_zenith_deg - zen, "k": r.sun.ratio_lit_shadow,
                "omega_sr": om, "omega_true_sr": om_true, "omega_error_percent": 100 * (om / om_true - 1),
                # Ω ∝ 1/ρ: what the mean-sky ρ would have given.
                "omega_error_mean_rho_percent": 100 * (om * rho / m.sun_sky_luminance_ratio / om_true - 1),
                "sun_cct_error_mired": 1e6 / c["sun"]["cct_k"] - 1e6 / truth["sun_cct_k"],
                "sky_cct_error_mired": 1e6 / c["sky"]["cct_k"] - 1e6 / truth["sky_cct_k"],
                "seconds_sky": t1 - t0, "seconds_solve": t2 - t1})
            x = rows[-1]
            print(f"  {x['case']:<16} rho {x['rho_error_percent']:+.3f} %  Omega {x['omega_error_percent']:+.3f} % "
                  f"(mean-sky rho: {x['omega_error_mean_rho_percent']:+.2f} %)  CCT sun "
                  f"{x['sun_cct_error_mired']:+.2f}, sky {x['sky_cct_error_mired']:+.2f} mired", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="two days")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    print("closed loop (sky bracket -> rho -> solve -> Omega):", flush=True)
    rows = closed_loop(args.quick)
    with open(RESULTS / "skyraw_closed_loop.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in FIELDS})
    worst = max(abs(r["omega_error_percent"]) for r in rows)
    print(f"worst |Omega error| {worst:.3f} % (target 2 %): {'PASS' if worst <= 2 else 'FAIL'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
