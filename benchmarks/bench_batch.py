"""Throughput of ``sunshade batch``: ``--jobs 1`` against ``--jobs 2`` (and Dask).

Standalone: ``.venv/bin/python benchmarks/bench_batch.py`` (about a minute on
two idle cores).  It renders 4 synthetic DNG pairs of 4000x3000 px (12 MP,
a camera's frame), links them into 40 pairs under distinct names (hard links:
each input has its own path and so its own row, without 2 GB of copies), and
runs the real command line on the folder, alternating the
configurations so that a busy neighbour slows all of them alike:

* ``--jobs 1`` and ``--jobs 2`` with the process pool,
* with ``--dask``, also ``--dask local --jobs 2`` (a Dask LocalCluster of two
  worker processes).

Each configuration runs three times; the wall time of the whole command
(start-up, worker start, decoding, bootstrap, writing) is the measure, and
the median of the three is reported.  Before and after, two spinning
processes are timed against one: that factor is what the machine gave two
processes at the time (2 on two idle cores), the ceiling of any speed-up
measured here, and it goes to the CSV too.  The frames are large enough that the
fixed start-up (about 0.8 s: interpreter, imports, worker start) is a small
part of a run, as it is for a real folder of camera RAW files.  The issue asks for at least 1.7x from
one to two workers on two cores; the measured factor is printed and written
with the raw times to ``benchmarks/results/batch_throughput.csv``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "benchmarks" / "results" / "batch_throughput.csv"
SIZE = (4000, 3000)
N_RENDER, N_PAIRS, REPEATS = 4, 40, 3
TARGET = 1.7


def make_folder(root: Path) -> Path:
    from sunshade import synthetic

    src = root / "src"
    for i in range(N_RENDER):
        synthetic.make_pair(src / f"{i}", seed=i, size=SIZE)
    shots = root / "shots"
    for j in range(N_PAIRS):
        dest = shots / f"pair_{j:03d}"
        dest.mkdir(parents=True)
        for f in (src / f"{j % N_RENDER}").iterdir():
            try:
                os.link(f, dest / f.name)
            except OSError:  # no hard links on this file system
                shutil.copy2(f, dest / f.name)
    return shots


def run_once(shots: Path, out: Path, extra: list[str]) -> tuple[float, float, float]:
    """Wall time [s] of one run, the sum of the inputs' own times [s], and the load average before it."""
    import json

    cmd = [sys.executable, "-m", "sunshade", "batch", str(shots), "--out", str(out), "--overwrite", "-q", *extra]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"benchmark run failed ({proc.returncode}): {proc.stderr.strip()}")
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    if len(rows) != N_PAIRS:
        raise SystemExit(f"expected {N_PAIRS} rows, got {len(rows)}")
    return wall, sum(r["elapsed_s"] for r in rows), load


def _spin(n: int, ready=None, go=None) -> None:
    if ready is not None:
        ready.set()
        go.wait()
    x = 0
    for i in range(n):
        x += i * i


def machine_parallelism(n: int = 6_000_000) -> float:
    """How many times more CPU-bound work two processes get done than one, right now [1].

    2.0 on two idle cores; less when other work shares them.  The batch
    speed-up cannot exceed it, so it is printed next to the measurement.
    """
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    t0 = time.perf_counter()
    _spin(n)
    one = time.perf_counter() - t0
    go = ctx.Event()
    ready = [ctx.Event() for _ in range(2)]
    procs = [ctx.Process(target=_spin, args=(n, r, go)) for r in ready]
    for p in procs:
        p.start()
    for r in ready:  # time the work, not the interpreters' start-up
        r.wait()
    t0 = time.perf_counter()
    go.set()
    for p in procs:
        p.join()
    two = time.perf_counter() - t0
    return 2 * one / two


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dask", action="store_true", help="also time a Dask LocalCluster of two workers")
    args = ap.parse_args(argv)
    configs = [("jobs=1", ["--jobs", "1"]), ("jobs=2", ["--jobs", "2"])]
    if args.dask:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise SystemExit("--dask needs dask.distributed: pip install 'sunshade[dask]'") from None
        configs.append(("dask-local jobs=2", ["--dask", "local", "--jobs", "2"]))
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    with tempfile.TemporaryDirectory(prefix="sunshade-bench-batch-") as tmp:
        tmp = Path(tmp)
        t0 = time.perf_counter()
        shots = make_folder(tmp)
        print(f"rendered {N_RENDER} pairs of {SIZE[0]}x{SIZE[1]} px and linked them to {N_PAIRS} inputs in "
              f"{time.perf_counter() - t0:.1f} s; {cores} usable cores")
        times: dict[str, list[float]] = {name: [] for name, _ in configs}
        busy: dict[str, list[float]] = {name: [] for name, _ in configs}
        loads: dict[str, list[float]] = {name: [] for name, _ in configs}
        parallel = [machine_parallelism()]
        for rep in range(REPEATS):
            for name, extra in configs:
                wall, work, load = run_once(shots, tmp / "out.jsonl", extra)
                times[name].append(wall)
                busy[name].append(work)
                loads[name].append(load)
                print(f"  run {rep + 1}/{REPEATS} {name:<18} {wall:6.2f} s  {N_PAIRS / wall:5.2f} files/s  "
                      f"(inputs' own time {work:5.1f} s; load average before {load:.1f})")
        parallel.append(machine_parallelism())
    med = {name: statistics.median(v) for name, v in times.items()}
    speedup = med["jobs=1"] / med["jobs=2"]
    rows = []
    for name, values in times.items():
        for rep, wall in enumerate(values, start=1):
            rows.append({"config": name, "repeat": rep, "inputs": N_PAIRS, "size_px": f"{SIZE[0]}x{SIZE[1]}",
                         "cores": cores, "wall_s": f"{wall:.3f}", "files_per_s": f"{N_PAIRS / wall:.3f}",
                         "inputs_time_s": f"{busy[name][rep - 1]:.3f}",
                         "load_average_before": f"{loads[name][rep - 1]:.2f}", "speedup_vs_jobs1": "",
                         "machine_parallelism": ""})
        rows.append({"config": name, "repeat": "median", "inputs": N_PAIRS, "size_px": f"{SIZE[0]}x{SIZE[1]}",
                     "cores": cores, "wall_s": f"{med[name]:.3f}", "files_per_s": f"{N_PAIRS / med[name]:.3f}",
                     "inputs_time_s": f"{statistics.median(busy[name]):.3f}",
                     "load_average_before": f"{statistics.median(loads[name]):.2f}",
                     "speedup_vs_jobs1": f"{med['jobs=1'] / med[name]:.3f}",
                     "machine_parallelism": f"{statistics.mean(parallel):.3f}"})
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with RESULTS.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for name in times:
        print(f"{name:<18} median {med[name]:6.2f} s  {N_PAIRS / med[name]:5.2f} files/s  "
              f"x{med['jobs=1'] / med[name]:.2f} vs jobs=1")
    verdict = "meets" if speedup >= TARGET else "MISSES"
    print(f"--jobs 2 vs --jobs 1: x{speedup:.2f} ({verdict} the x{TARGET} target on {cores} cores); "
          f"written to {RESULTS.relative_to(ROOT)}")
    print(f"two spinning processes did x{min(parallel):.2f}..x{max(parallel):.2f} the work of one on this machine "
          "before and after (2.00 on two idle cores): the ceiling of any speed-up measured here")
    worst = max(max(v) for v in loads.values())
    if cores and worst > 0.5 * cores:
        # Other processes on the cores take CPU from the two workers, not from one: the
        # factor is then a floor of what an idle machine gives.
        print(f"note: the load average reached {worst:.1f} on {cores} cores before a run, so other "
              "work shared the cores; rerun on an idle machine for the scaling of batch alone")
    return 0


if __name__ == "__main__":
    sys.exit(main())
