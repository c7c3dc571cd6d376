"""``make bench``: run every ``benchmarks/bench_*.py``, collect their CSVs, print one table.

Each benchmark runs in its own process (``bench_pipeline.py`` spawns one per
measured run and times it next to the LibRaw floor).  Their CSVs in
``benchmarks/results/`` written or updated by this run are then printed, one
block per file, with the columns that say how fast and how accurate; the
pipeline's targets (ratios to the floor, agreement with a full demosaic,
memory) are printed by ``bench_pipeline.py`` itself as PASS/FAIL lines and
repeated at the end.

Usage::

    .venv/bin/python benchmarks/run.py              # everything
    .venv/bin/python benchmarks/run.py --quick      # quick pipeline benchmark (debugging)
    .venv/bin/python benchmarks/run.py --only pipeline lab
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
RESULTS = BENCH / "results"

#: Columns worth a terminal's width, in order of preference, when a CSV has many.
PREFERRED = ("scene", "strategy", "method", "integrator", "case", "name", "function",
             "ratio_median", "ratio_min", "ratio_max", "time_median_s", "time_s", "seconds",
             "mem_ratio_raw", "rel_err_truth", "rel_err_ref", "error", "abs_error",
             "rel_error", "max_rel_error", "n", "rtol", "samples", "size_mp", "noise", "peak_rss_mib")
MAX_COLUMNS = 11


def _fmt(value: str) -> str:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return str(value)[:40]
    if x != x:
        return "-"
    if x in (float("inf"), float("-inf")):
        return "inf" if x > 0 else "-inf"
    if x == int(x) and abs(x) < 1e9:
        return str(int(x))
    return f"{x:.3g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.2e}"


def format_csv(path: Path, *, max_rows: int = 60) -> str:
    """A CSV as an aligned text table (the preferred columns when there are many)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return f"{path.name}: (empty)"
    cols = list(rows[0])
    if len(cols) > MAX_COLUMNS:
        pick = [c for c in PREFERRED if c in cols]
        cols = (pick + [c for c in cols if c not in pick])[:MAX_COLUMNS]
    cells = [[_fmt(r.get(c, "")) for c in cols] for r in rows[:max_rows]]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    lines = ["  ".join(c.ljust(w) for c, w in zip(cols, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(v.ljust(w) for v, w in zip(row, widths)) for row in cells]
    if len(rows) > max_rows:
        lines.append(f"... {len(rows) - max_rows} more rows in {path}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="pass --quick to bench_pipeline.py")
    ap.add_argument("--only", nargs="+", metavar="NAME",
                    help="run only these benchmarks (bench_NAME.py)")
    args = ap.parse_args(argv)
    scripts = sorted(BENCH.glob("bench_*.py"))
    if args.only:
        wanted = {n.removeprefix("bench_").removesuffix(".py") for n in args.only}
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in wanted]
    if not scripts:
        print("no benchmarks/bench_*.py to run", file=sys.stderr)
        return 2
    RESULTS.mkdir(parents=True, exist_ok=True)
    started = time.time()
    failures = []
    pipeline_out = ""
    for script in scripts:
        cmd = [sys.executable, str(script)]
        if args.quick and script.stem == "bench_pipeline":
            cmd.append("--quick")
        print(f"== {script.relative_to(ROOT)}", flush=True)
        t0 = time.perf_counter()
        r = subprocess.run(cmd, cwd=str(ROOT), capture_output=True, text=True)
        dt = time.perf_counter() - t0
        if r.returncode != 0:
            failures.append(script.name)
            print(f"   FAILED ({r.returncode}) after {dt:.0f} s:\n{r.stderr.strip()[-1500:]}")
            continue
        print(f"   done in {dt:.0f} s")
        if script.stem == "bench_pipeline":
            pipeline_out = r.stdout
    dirs = [RESULTS] + ([BENCH / ".cache" / "quick-results"] if args.quick else [])
    fresh = sorted(p for d in dirs for p in d.glob("*.csv") if p.stat().st_mtime >= started - 1)
    for path in fresh:
        print(f"\n== {path.relative_to(ROOT)}")
        print(format_csv(path))
    if pipeline_out:
        tail = pipeline_out[pipeline_out.find("\nsegmentation:"):] if "\nsegmentation:" in pipeline_out \
            else pipeline_out[pipeline_out.find("\ntargets:"):]
        print("\n== pipeline targets (bench_pipeline.py)" + tail.rstrip())
    if failures:
        print(f"\nfailed: {', '.join(failures)}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
