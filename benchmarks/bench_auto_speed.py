"""Automatic regions on a 24 MP frame as a user pays for them: warm (batch) and cold (one command).

* **warm**: in one process, after one warm-up, the median time of decoding the frame
  and measuring it with automatic regions (:func:`sunshade.app.auto.measure_auto`, edge
  verification and bootstrap included) over the median time of LibRaw's unpack of the
  same file (``rawpy.imread(...).raw_image_visible``) in the same process — what
  a batch pays per frame.  Target ≤ 1.5×.
* **cold**: the whole ``sunshade solve FRAME --json --sun-zenith 30`` process, every
  import included, over the floor process (import numpy and rawpy, unpack the file)
  run next to it.  Target ≤ 3×.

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
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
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


def _proc_time(argv) -> float:
    t0 = time.perf_counter()
    subprocess.run(argv, capture_output=True, check=False)
    return time.perf_counter() - t0


def cold(path: Path, rounds: int) -> tuple[float, float]:
    """(median ratio of the solve process to the floor process, median solve seconds)."""
    solve = [sys.executable, "-m", "sunshade", "solve", str(path), "--json", "--sun-zenith", "30"]
    floor = [sys.executable, "-c", FLOOR, str(path)]
    _proc_time(floor), _proc_time(solve)  # warm the page cache
    ratios, secs = [], []
    for _ in range(rounds):
        f = _proc_time(floor)
        s = _proc_time(solve)
        ratios.append(s / f)
        secs.append(s)
    return statistics.median(ratios), statistics.median(secs)


def warm(path: Path, rounds: int) -> tuple[float, float]:
    """(median ratio of decode + automatic regions to LibRaw's unpack in one process, median seconds)."""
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
    ratios, secs = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        unpack()
        t1 = time.perf_counter()
        auto()
        t2 = time.perf_counter()
        ratios.append((t2 - t1) / (t1 - t0))
        secs.append(t2 - t1)
    return statistics.median(ratios), statistics.median(secs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    rows = []
    cases = [("synthetic 24 MP", _frame())] + ([("blackmagic (lossy DCT)", SAMPLE)] if SAMPLE.is_file() else [])
    for name, path in cases:
        wr, ws = warm(path, args.rounds)
        cr, cs = cold(path, args.rounds)
        rows.append({"case": name, "warm_ratio": wr, "warm_s": ws, "warm_target": 1.5, "cold_ratio": cr,
                     "cold_s": cs, "cold_target": 3.0, "pass": wr <= 1.5 and cr <= 3.0})
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / "auto_speed.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"{r['case']}: warm {r['warm_ratio']:.2f}x LibRaw unpack ({r['warm_s']:.2f} s, target 1.5x); "
              f"cold {r['cold_ratio']:.2f}x the floor process ({r['cold_s']:.2f} s, target 3x)"
              + ("" if r["pass"] else "  FAIL"))
    return 0 if all(r["pass"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
