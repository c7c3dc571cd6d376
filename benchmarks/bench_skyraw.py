"""RAW sky brackets: ρ error against bracket count and spacing, and time against the unpack floor.

Accuracy: synthetic fisheye brackets (:mod:`sunshade.synthetic.skybracket`,
768x512, equisolid 180°, shot and read noise, the shortest frame through an
ND filter that keeps the sun unclipped) at 2–5 frames and 1–4 stops spacing,
under a CIE clear sky (sun at 35°) and a uniform sky (sun at 60°), both skies
with the sun at 15°, 35° and 60°, and one frame without ND (the sun clipped,
which must be flagged); each row gives the errors of ρ (mean-sky and
equivalent), the sun's zenith and its share of the horizontal light against
the truth, and the seconds the measurement took.  Writes
``benchmarks/results/skyraw_accuracy.csv`` and, per bracket count, the
seconds against the ρ error, ``benchmarks/results/skyraw_time_error.csv``.

Speed: a 5-frame 24 MP bracket (6000x4000, 2 stops apart; rendered once
into ``benchmarks/.cache/skyraw24``) measured by ``measure_bracket`` next to
the floor of unpacking the five files with rawpy (open, unpack, touch the
mosaic), alternating, in one warm process, median of five runs, in wall and in
process CPU seconds.  Target: ≤ 1.5x the floor (wall).  Writes
``benchmarks/results/skyraw_speed.csv`` (``--speed-only``: only this part).

Standalone: ``.venv/bin/python benchmarks/bench_skyraw.py [--quick]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import statistics
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
# As the ``sunshade`` console script runs (``cli.main``): BLAS/OpenMP pools at one thread
# (unless set), before numpy loads; the floor in this process does no BLAS work.
from sunshade.concurrency import one_library_thread  # noqa: E402  (no numpy: before it loads)

one_library_thread()

from sunshade.app.skyraw import BracketRequest, measure_bracket  # noqa: E402
from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
CACHE = ROOT / "benchmarks" / ".cache" / "skyraw24"
ACC_FIELDS = ("case", "sky", "sun_zenith_deg", "frames", "stops", "nd_stops", "rho_error_percent",
              "zenith_error_deg", "share_error_percent", "sky_error_percent", "seconds",
              "rho_equivalent_error_percent", "sun_clipped", "sun_lower_bound")
TIME_FIELDS = ("frames", "cases", "seconds_median", "seconds_max", "rho_abs_error_median_percent",
               "rho_abs_error_worst_percent", "sun_clipped_cases")
SPEED_FIELDS = ("case", "size_mp", "frames", "floor_median_s", "time_median_s", "ratio_median",
                "ratio_min", "runs", "rho_error_percent", "target_ratio", "pass")


def _measure(spec: SkyBracketSpec, tmp: Path):
    paths, truth = render_sky_bracket(spec, tmp)
    req = BracketRequest(projection=spec.projection, fov_deg=spec.fov_deg, nd_stops=truth["nd"])
    t0 = time.perf_counter()
    m = measure_bracket(paths, req)
    dt = time.perf_counter() - t0
    return m, truth, dt


def accuracy(quick: bool) -> list[dict]:
    cases = [("cie-clear", 12, 35.0, n, s, None) for n in (2, 3, 4, 5) for s in (1.0, 2.0, 3.0, 4.0)]
    cases += [("uniform", 5, 60.0, n, s, None) for n in (2, 5) for s in (1.0, 4.0)]
    # Both skies at three sun zeniths (the default 3 frames 3 EV apart).
    cases += [(sky, t, z, 3, 3.0, None) for sky, t in (("cie-clear", 12), ("uniform", 5))
              for z in (15.0, 35.0, 60.0) if (sky, z) != ("cie-clear", 35.0)]
    # One frame, no ND: the sun is clipped, and must be flagged (sun_clipped, sun_lower_bound).
    cases += [("cie-clear", 12, 35.0, 1, 0.0, 0.0)]
    if quick:
        cases = cases[::5] + cases[-1:]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (sky, sky_type, zen, n, stops, nd) in enumerate(cases):
            spec = SkyBracketSpec(sky_type=sky_type, sun_zenith_deg=zen, sun_azimuth_deg=150.0, frames=n,
                                  stops=stops, nd_stops=nd, seed=i)
            d = Path(tmp) / f"c{i}"
            m, truth, dt = _measure(spec, d)
            shutil.rmtree(d, ignore_errors=True)
            rho, rho_eq = m.sun_sky_luminance_ratio, m.sun_sky_luminance_ratio_equivalent
            rows.append({
                "case": f"{sky} z{zen:g} {n}x{stops:g}EV" + (" clipped sun" if m.sun_clipped else ""),
                "sky": sky, "sun_zenith_deg": zen, "frames": n,
                "stops": stops, "nd_stops": truth["nd_stops_shortest"],
                "sun_clipped": m.sun_clipped, "sun_lower_bound": m.to_dict()["sun_lower_bound"],
                "rho_equivalent_error_percent": (100 * (rho_eq / truth["sun_sky_luminance_ratio_equivalent"] - 1)
                                                 if rho_eq else float("nan")),
                "rho_error_percent": 100 * (rho / truth["sun_sky_luminance_ratio"] - 1) if rho else float("nan"),
                "zenith_error_deg": (m.sun_zenith_deg - zen) if m.sun_found else float("nan"),
                "share_error_percent": 100 * (m.sun_fraction - truth["sun_fraction"]),
                "sky_error_percent": 100 * (m.sky_irradiance_horizontal / truth["sky_irradiance_horizontal"] - 1),
                "seconds": dt})
            print(f"  {rows[-1]['case']:<24} rho {rows[-1]['rho_error_percent']:+.3f} %  zenith "
                  f"{rows[-1]['zenith_error_deg']:+.3f}°  share {rows[-1]['share_error_percent']:+.3f} %  "
                  f"{dt:.2f} s", flush=True)
    return rows


def time_against_error(rows: list[dict]) -> list[dict]:
    """Per bracket count: the seconds a measurement took and the ρ error it reached (the clipped
    single frame apart: its ρ is a flagged lower bound, not an error)."""
    out = []
    for n in sorted({r["frames"] for r in rows}):
        group = [r for r in rows if r["frames"] == n]
        ok = [abs(r["rho_error_percent"]) for r in group if not r["sun_clipped"]]
        secs = [r["seconds"] for r in group]
        out.append({"frames": n, "cases": len(group), "seconds_median": statistics.median(secs),
                    "seconds_max": max(secs),
                    "rho_abs_error_median_percent": statistics.median(ok) if ok else float("nan"),
                    "rho_abs_error_worst_percent": max(ok) if ok else float("nan"),
                    "sun_clipped_cases": sum(bool(r["sun_clipped"]) for r in group)})
    return out


def _floor(paths) -> float:
    import rawpy

    t0 = time.perf_counter()
    for p in paths:
        with rawpy.imread(str(p)) as raw:
            raw.raw_image_visible[0, 0]  # noqa: B018 - unpacked and touched
    return time.perf_counter() - t0


#: The same times in process CPU seconds (user + system, both threads of the measurement):
#: on a machine shared with other work the wall clock of each waits for the CPU.
SPEED_CPU_FIELDS = ("floor_cpu_median_s", "time_cpu_median_s", "cpu_ratio_median")


def speed(quick: bool) -> dict:
    spec = SkyBracketSpec(width=6000, height=4000, frames=5, stops=2.0, seed=1)
    stamp = CACHE / "spec.json"
    want = {k: v for k, v in asdict(spec).items()}
    if not (stamp.is_file() and json.loads(stamp.read_text()) == want):
        shutil.rmtree(CACHE, ignore_errors=True)
        print("  rendering the 24 MP bracket once (about a minute) ...", flush=True)
        render_sky_bracket(spec, CACHE)
        stamp.write_text(json.dumps(want))
    truth = json.loads((CACHE / "truth.json").read_text())
    paths = [CACHE / f for f in truth["files"]]
    req = BracketRequest(projection="equisolid", nd_stops=truth["nd"])
    measure_bracket(paths, req)  # warm: imports, the page cache and the merge kernel (numba), as the floor's
    _floor(paths)
    floors, times, cpu_floors, cpu_times, m = [], [], [], [], None
    for _ in range(1 if quick else 5):
        c0 = time.process_time()
        floors.append(_floor(paths))
        c1 = time.process_time()
        t0 = time.perf_counter()
        m = measure_bracket(paths, req)
        times.append(time.perf_counter() - t0)
        cpu_floors.append(c1 - c0)
        cpu_times.append(time.process_time() - c1)
    ratios = [t / f for t, f in zip(times, floors)]
    row = {"case": "5-frame 24 MP bracket, 2 EV", "size_mp": 24.0, "frames": 5,
           "floor_median_s": statistics.median(floors), "time_median_s": statistics.median(times),
           "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "runs": len(ratios),
           "rho_error_percent": 100 * (m.sun_sky_luminance_ratio / truth["sun_sky_luminance_ratio"] - 1),
           "target_ratio": 1.5}
    row["pass"] = row["ratio_median"] <= 1.5
    row.update(floor_cpu_median_s=statistics.median(cpu_floors), time_cpu_median_s=statistics.median(cpu_times),
               cpu_ratio_median=statistics.median(t / f for t, f in zip(cpu_times, cpu_floors)))
    return row


def _speed_line(sp: dict) -> str:
    return (f"  floor {sp['floor_median_s']:.2f} s, measure {sp['time_median_s']:.2f} s: "
            f"{sp['ratio_median']:.2f}x the unpack floor ({'PASS' if sp['pass'] else 'FAIL'}, target 1.5x); "
            f"CPU {sp['floor_cpu_median_s']:.2f} s and {sp['time_cpu_median_s']:.2f} s: {sp['cpu_ratio_median']:.2f}x")


def _write(path: Path, fields, rows) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: r[k] for k in fields})


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few cases and one timed run")
    ap.add_argument("--speed-only", action="store_true", help="only the 24 MP speed part")
    args = ap.parse_args(argv)
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.speed_only:
        sp = speed(args.quick)
        _write(RESULTS / "skyraw_speed.csv", SPEED_FIELDS + SPEED_CPU_FIELDS, [sp])
        print(_speed_line(sp))
        return 0
    print("accuracy (768x512 equisolid fisheye brackets, noise on):", flush=True)
    acc = accuracy(args.quick)
    _write(RESULTS / "skyraw_accuracy.csv", ACC_FIELDS, acc)
    _write(RESULTS / "skyraw_time_error.csv", TIME_FIELDS, time_against_error(acc))
    good = [r for r in acc if not r["sun_clipped"]]
    worst = max(abs(r["rho_error_percent"]) for r in good)
    print(f"worst |rho error| {worst:.3f} % (target 2 %), worst |zenith error| "
          f"{max(abs(r['zenith_error_deg']) for r in good):.3f}° (target 0.3°), worst |share error| "
          f"{max(abs(r['share_error_percent']) for r in good):.3f} % (target 1 %); "
          f"{sum(r['sun_clipped'] for r in acc)} clipped-sun case(s), all flagged as lower bounds: "
          f"{all(r['sun_lower_bound'] for r in acc if r['sun_clipped'])}")
    print("speed:", flush=True)
    sp = speed(args.quick)
    _write(RESULTS / "skyraw_speed.csv", SPEED_FIELDS + SPEED_CPU_FIELDS, [sp])
    print(_speed_line(sp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
