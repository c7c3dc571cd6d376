"""What the segmentation cell costs in accuracy, over several synthetic scenes per frame size.

``bench_pipeline.py`` times every strategy on one scene per size; one scene
cannot tell a coarse grid's error from that scene's own texture (a textured
frame's Ω is off by a percent at the finest grid too, inside its interval).
This benchmark renders several seeds of the single-frame scene at 6 and
24 MP and solves each at cell sides 1, 2, 4 and 8 samples.  For each scale it
reports, over the seeds:

* ``added_err_max`` / ``added_err_rms``: |Ω_s / Ω_1 − 1|, the error the
  coarser grid adds to the same scene's finest-grid answer — the quantity
  :data:`SEGMENT_ERROR_BOUND` bounds;
* ``truth_err_rms``: |Ω_s / Ω_true − 1|;
* ``ci_half_width``: the mean 95 % half-width (relative), and ``coverage``:
  how many of the intervals hold the truth;
* ``time_s``: median in-process time of ``segment.solve_auto``.

It checks that the planner's default (``recommended_segment_scale``) is the
coarsest scale within the bound at each size, and writes
``benchmarks/results/segment_seeds.csv``.  Scenes are cached in
``benchmarks/.cache/seeds/`` (gitignored).

Usage::

    .venv/bin/python benchmarks/bench_segment_seeds.py [--seeds 5] [--sizes 6000x4000 3000x2000]
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "benchmarks" / ".cache" / "seeds"
RESULTS = ROOT / "benchmarks" / "results"
PY = sys.executable
SCALES = (1, 2, 4, 8)


def scene(w: int, h: int, seed: int) -> Path:
    d = CACHE / f"single_{w}x{h}_iso_s{seed}"
    if not (d / "truth.json").is_file():
        code = f"from sunshade import synthetic; synthetic.make_single({str(d)!r}, size=({w}, {h}), noise='iso', seed={seed})"
        subprocess.run([PY, "-c", code], cwd=str(ROOT), check=True)
    return d


def solve_all(d: Path) -> list[dict]:
    """Each scale in one child process (the driver stays small), timed in-process."""
    code = (
        "import json, sys, time\n"
        "from dataclasses import dataclass\n"
        "from sunshade.app import auto as segment\n"
        "from sunshade.app.config import Settings\n"
        "@dataclass(frozen=True)\n"
        "class S(Settings):\n"
        "    segment_scale: int = 1\n"
        "out = []\n"
        f"for s in {SCALES!r}:\n"
        "    t = time.perf_counter()\n"
        f"    sol = segment.solve_auto({str(d / 'frame.dng')!r}, S(segment_scale=s))\n"
        "    dt = time.perf_counter() - t\n"
        "    lo, hi = sol.sun.sun_solid_angle_ci_sr\n"
        "    out.append({'scale': s, 'omega': sol.sun.sun_solid_angle_sr, 'lo': lo, 'hi': hi, 'time_s': dt,\n"
        "                'pairs': sol.extra['segmentation']['pairs']})\n"
        "print(json.dumps(out))\n")
    r = subprocess.run([PY, "-c", code], cwd=str(ROOT), check=True, capture_output=True, text=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="scenes per size (default 5)")
    ap.add_argument("--sizes", nargs="+", default=["6000x4000", "3000x2000"])
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    from sunshade.app.plan import SEGMENT_ERROR_BOUND, recommended_segment_scale

    rows, ok = [], True
    for size in args.sizes:
        w, h = (int(v) for v in size.split("x"))
        per_scale: dict[int, list[dict]] = {s: [] for s in SCALES}
        for seed in range(2, 2 + args.seeds):
            d = scene(w, h, seed)
            om = json.loads((d / "truth.json").read_text())["sun_solid_angle_sr"]
            res = solve_all(d)
            base = next(r["omega"] for r in res if r["scale"] == 1)
            for r in res:
                per_scale[r["scale"]].append(dict(r, truth=om, base=base))
            print(f"  {size} seed {seed}: " + ", ".join(
                f"s{r['scale']} {r['omega'] / om - 1:+.2e}" for r in res), file=sys.stderr)
        chosen = 1
        for s in SCALES:
            runs = per_scale[s]
            added = [abs(r["omega"] / r["base"] - 1) for r in runs]
            truth = [r["omega"] / r["truth"] - 1 for r in runs]
            row = {"size_mp": round(w * h / 1e6, 1), "scale": s, "cells": (w // 2 // s) * (h // 2 // s),
                   "seeds": len(runs), "added_err_max": max(added),
                   "added_err_rms": math.sqrt(statistics.fmean(a * a for a in added)),
                   "truth_err_rms": math.sqrt(statistics.fmean(t * t for t in truth)),
                   "ci_half_width": statistics.fmean((r["hi"] - r["lo"]) / 2 / r["omega"] for r in runs),
                   "coverage": sum(r["lo"] <= r["truth"] <= r["hi"] for r in runs) / len(runs),
                   "time_s": statistics.median(r["time_s"] for r in runs),
                   "pairs": statistics.median(r["pairs"] for r in runs)}
            rows.append(row)
            if max(added) <= SEGMENT_ERROR_BOUND:
                chosen = s
        default = recommended_segment_scale(w, h)
        met = default == chosen
        ok &= met
        print(f"{'PASS' if met else 'FAIL'}  {w}x{h}: planner default scale {default}, coarsest scale "
              f"within |dO/O| <= {SEGMENT_ERROR_BOUND:g} of the finest grid over {args.seeds} scenes: {chosen}")
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "segment_seeds.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        for r in rows:
            wr.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    print(f"wrote {RESULTS / 'segment_seeds.csv'}", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    t0 = time.perf_counter()
    rc = main()
    print(f"bench_segment_seeds: {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    sys.exit(rc)
