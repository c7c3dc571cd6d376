"""Automatic regions on a 24 MP frame as a user pays for them: warm (batch) and cold (one command).

* **warm**: in one process, after one warm-up, the median time of decoding the frame
  and measuring it with automatic regions (:func:`sunshade.app.auto.measure_auto`, edge
  verification and bootstrap included) over the median time of LibRaw's unpack of the
  same file (``rawpy.imread(...).raw_image_visible``) in the same process.  Target ≤ 1.5×.
  Measured twice: with the process's two threads (a ``sunshade solve``'s, the ``warm``
  columns) and with one (``warm_1t``: a ``sunshade batch`` worker's, which
  :func:`sunshade.concurrency.limit_threads` holds to one core while ``--jobs`` workers
  fill the others, so its CPU time is what the batch pays per frame).
* **cold**: the whole ``sunshade solve FRAME --json --sun-zenith 30`` process, every
  import included, over the floor process (import numpy and rawpy, unpack the file)
  run next to it.  Target ≤ 3×.

Each ratio is the median over the rounds, with its minimum, in wall time and in process CPU time
(user + system: what the process itself used, the steadier figure on a shared machine; the warm
one counts every thread of the process).  The package's modules are byte-compiled first, as an
installed package's are (the floor's numpy and rawpy are), so a cold process does not pay for
compiling them when ``PYTHONDONTWRITEBYTECODE`` is set.

The same two ratios are measured on the compressed Blackmagic sample
(``../shared/samples/blackmagic-pocket4k-lake.dng``, lossy 12-bit DCT tiles), where it
exists; it is refused or weak (no cast shadow under cloud), which is what its time is for.
The 24 MP scene is synthetic (``benchmarks/.cache/single_24mp/``).  Writes
``benchmarks/results/auto_speed.csv``.

Usage::

    .venv/bin/python benchmarks/bench_auto_speed.py [--rounds 3]
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# As the ``sunshade`` console script and a batch worker run: BLAS/OpenMP pools at one thread
# (unless set), before numpy loads.  The floor process inherits it; it does no BLAS work.
from sunshade.concurrency import one_library_thread  # noqa: E402  (no numpy: before it loads)

one_library_thread()
CACHE = ROOT / "benchmarks" / ".cache" / "single_24mp"
RESULTS = ROOT / "benchmarks" / "results"
SAMPLE = ROOT.parent / "shared" / "samples" / "blackmagic-pocket4k-lake.dng"

FLOOR = ("import sys, numpy, rawpy\n"
         "with rawpy.imread(sys.argv[1]) as r:\n"
         "    r.raw_image_visible.sum()\n")


def _frame() -> Path:
    f = CACHE / "frame.dng"
    if not f.is_file():
        from sunshade import synthetic

        synthetic.make_single(CACHE, seed=1, size=(6000, 4000), noise="iso", penumbra_px=24)
    return f


def _proc_time(argv) -> tuple[float, float]:
    """(wall, CPU) seconds of one child process; CPU is its user + system time."""
    before = os.times()
    t0 = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=False)
    wall = time.perf_counter() - t0
    after = os.times()
    return wall, (after.children_user - before.children_user) + (after.children_system - before.children_system)


def _summary(ratios, cpu_ratios, secs) -> dict:
    """Median and minimum of the per-round ratios (wall and CPU), and the median seconds."""
    return {"ratio": statistics.median(ratios), "ratio_min": min(ratios),
            "cpu_ratio": statistics.median(cpu_ratios), "cpu_ratio_min": min(cpu_ratios),
            "s": statistics.median(secs)}


def cold(path: Path, rounds: int) -> dict:
    """The solve process over the floor process, run in turn (see :func:`_summary`)."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "pipeline"), str(ROOT / "synthetic")],
                   capture_output=True, check=False)
    solve = [sys.executable, "-m", "sunshade", "solve", str(path), "--json", "--sun-zenith", "30"]
    floor = [sys.executable, "-c", FLOOR, str(path)]
    _proc_time(floor), _proc_time(solve)  # warm the page cache
    ratios, cpu, secs = [], [], []
    for _ in range(rounds):
        f, fc = _proc_time(floor)
        s, sc = _proc_time(solve)
        ratios.append(s / f)
        cpu.append(sc / fc)
        secs.append(s)
    return _summary(ratios, cpu, secs)


def warm(path: Path, rounds: int, *, threads: int | None = None) -> dict:
    """Decode + automatic regions over LibRaw's unpack, in one process, in turn (see :func:`_summary`).

    ``threads``: the solve's thread limit (1: a batch worker's), None for the machine's cores.
    """
    from sunshade.concurrency import limit_threads

    before = limit_threads(threads)
    try:
        return _warm(path, rounds)
    finally:
        limit_threads(before)


def _warm(path: Path, rounds: int) -> dict:
    import rawpy

    from sunshade.app.auto import AutoRequest, _read, measure_auto
    from sunshade.app.config import Settings
    from sunshade.errors import RegionError

    req = AutoRequest.from_settings(Settings(sun_zenith_deg=30.0))

    def unpack():
        with rawpy.imread(str(path)) as r:
            r.raw_image_visible.sum()

    def auto():
        img = _read(path, req)
        try:
            measure_auto(img, req)
        except RegionError:
            pass  # a refusal costs what it costs
        img.release()

    unpack(), auto()
    ratios, cpu, secs = [], [], []
    for _ in range(rounds):
        t0, c0 = time.perf_counter(), time.process_time()
        unpack()
        t1, c1 = time.perf_counter(), time.process_time()
        auto()
        t2, c2 = time.perf_counter(), time.process_time()
        ratios.append((t2 - t1) / (t1 - t0))
        cpu.append((c2 - c1) / (c1 - c0))
        secs.append(t2 - t1)
    return _summary(ratios, cpu, secs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    rows = []
    cases = [("synthetic 24 MP", _frame())] + ([("blackmagic (lossy DCT)", SAMPLE)] if SAMPLE.is_file() else [])
    for name, path in cases:
        w = warm(path, args.rounds)
        w1 = warm(path, args.rounds, threads=1)
        c = cold(path, args.rounds)
        # The first columns are the ones make bench's table shows.
        rows.append({"case": name, "warm_ratio": w["ratio"], "warm_ratio_min": w["ratio_min"],
                     "warm_cpu_ratio": w["cpu_ratio"], "cold_ratio": c["ratio"], "cold_ratio_min": c["ratio_min"],
                     "cold_cpu_ratio": c["cpu_ratio"], "pass": w["ratio"] <= 1.5 and c["ratio"] <= 3.0,
                     "warm_s": w["s"], "cold_s": c["s"], "rounds": args.rounds,
                     "warm_cpu_ratio_min": w["cpu_ratio_min"], "cold_cpu_ratio_min": c["cpu_ratio_min"],
                     "warm_target": 1.5, "cold_target": 3.0,
                     "warm_1t_ratio": w1["ratio"], "warm_1t_ratio_min": w1["ratio_min"],
                     "warm_1t_cpu_ratio": w1["cpu_ratio"], "warm_1t_s": w1["s"],
                     "load_1min": os.getloadavg()[0]})
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "auto_speed.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"{r['case']}: warm {r['warm_ratio']:.2f}x LibRaw unpack (min {r['warm_ratio_min']:.2f}x; CPU "
              f"{r['warm_cpu_ratio']:.2f}x; {r['warm_s']:.2f} s; target 1.5x); cold {r['cold_ratio']:.2f}x the "
              f"floor process (min {r['cold_ratio_min']:.2f}x; CPU {r['cold_cpu_ratio']:.2f}x; "
              f"{r['cold_s']:.2f} s; target 3x); warm on one thread (a batch worker) "
              f"{r['warm_1t_ratio']:.2f}x (CPU {r['warm_1t_cpu_ratio']:.2f}x); load {r['load_1min']:.1f}"
              + ("" if r["pass"] else "  FAIL"))
    return 0 if all(r["pass"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
