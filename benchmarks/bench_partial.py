"""Partial reads of the ROIs (issue 18): solve, batch and compressed tiles against a full LibRaw unpack.

Three rows, each measured side by side with its reference in one run (alternating, so that a busy
neighbour slows both alike; medians reported, minima beside them):

1. **ROI pair solve, 24 MP uncompressed pair** (6000x4000, two 400x400 ROIs): ``sunshade solve LIT
   SHADOW --lit-roi … --shadow-roi … --json`` as a fresh process, against the *floor* — a fresh
   python that imports numpy and rawpy and unpacks both files.  Target ≤ 0.6x the floor, with k
   identical (``==``) to the same command with ``--full-decode``.
2. **Fixed-ROI batch, 100 frames of 24 MP**: ``sunshade batch`` over 100 names of one rendered frame
   (hard links: distinct inputs and rows without 4.8 GB of copies; the page cache holds the one
   file for both configurations), with ``--lit-roi/--shadow-roi``, against the same batch with
   ``--full-decode``.  Target ≥ 10x the throughput, every row's k identical.
3. **Compressed tiled DNG**: the same 24 MP mosaic written as lossless-JPEG tiles of 256x256 px;
   the in-process time of reading ROIs that touch 1 … 384 tiles (:func:`sunshade.io.partial.read_rects`)
   against rawpy's unpack of the whole file, by the fraction of tiles touched.

Results: ``benchmarks/results/partial_reads.csv``.  Standalone:
``.venv/bin/python benchmarks/bench_partial.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CACHE = ROOT / "benchmarks" / ".cache"
RESULTS = ROOT / "benchmarks" / "results" / "partial_reads.csv"
PY = sys.executable
SUNSHADE = str(Path(PY).with_name("sunshade"))
SIZE = (6000, 4000)
N_FRAMES = 100
TILE = 256

TARGET_PAIR_RATIO = 0.6  #: ROI pair solve / floor, at most
TARGET_BATCH_SPEEDUP = 10.0  #: fixed-ROI batch throughput / full-unpack batch throughput, at least

FIELDS = ("case", "n", "fraction_touched", "time_median_s", "time_min_s", "reference", "reference_median_s",
          "reference_min_s", "ratio_median", "ratio_min", "k_identical", "target", "pass")


def env() -> dict:
    e = dict(os.environ)
    e.pop("PYTHONDONTWRITEBYTECODE", None)  # cached bytecode, as an installed package has it
    e.setdefault("PYTHONHASHSEED", "0")
    return e


def wall(cmd) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, env=env(), cwd=str(ROOT))
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd[:6]))} … failed ({r.returncode}): {r.stderr.strip()[-600:]}")
    return dt, r.stdout


def scene(kind: str) -> Path:
    """The 24 MP synthetic scene of ``bench_pipeline.py`` (same cache, same call)."""
    d = CACHE / f"{kind}_{SIZE[0]}x{SIZE[1]}_iso_s1"
    if not (d / "truth.json").is_file():
        code = (f"from sunshade import synthetic; synthetic.{'make_pair' if kind == 'pair' else 'make_single'}("
                f"{str(d)!r}, size={SIZE!r}, noise='iso', seed=1)")
        subprocess.run([PY, "-c", code], cwd=str(ROOT), check=True)
    return d


def window(mask, side: int) -> str:
    """An X,Y,W,H square inside ``mask`` nearest its centre of mass, as a flag value."""
    import numpy as np

    c = np.pad(np.cumsum(np.cumsum(mask.astype(np.int64), 0), 1), ((1, 0), (1, 0)))
    full = (c[side:, side:] - c[:-side, side:] - c[side:, :-side] + c[:-side, :-side]) == side * side
    ys, xs = np.nonzero(full)
    cy, cx = np.argwhere(mask).mean(axis=0)
    k = int(np.argmin((ys + side / 2 - cy) ** 2 + (xs + side / 2 - cx) ** 2))
    return f"{int(xs[k])},{int(ys[k])},{side},{side}"


def row(case, times, ref_name, ref_times, *, n, fraction="", k_identical="", target="", ok="") -> dict:
    ratios = [t / r for t, r in zip(times, ref_times)]
    return {"case": case, "n": n, "fraction_touched": fraction,
            "time_median_s": statistics.median(times), "time_min_s": min(times), "reference": ref_name,
            "reference_median_s": statistics.median(ref_times), "reference_min_s": min(ref_times),
            "ratio_median": statistics.median(ratios), "ratio_min": min(ratios),
            "k_identical": k_identical, "target": target, "pass": ok}


def bench_pair(rounds: int) -> dict:
    d = scene("pair")
    files = [str(d / "lit.dng"), str(d / "shadow.dng")]
    rois = ["--lit-roi", "1001,1001,400,400", "--shadow-roi", "4001,2501,400,400"]
    solve = [SUNSHADE, "solve", *files, *rois, "--json"]
    floor = [PY, "-c", "import sys, numpy, rawpy\nfor f in sys.argv[1:]:\n    with rawpy.imread(f) as r:\n"
             "        int(r.raw_image_visible[0, 0])", *files]
    wall(floor), wall(solve)  # warm the page cache and the bytecode
    t_solve, t_floor, t_full = [], [], []
    for _ in range(rounds):
        t_floor.append(wall(floor)[0])
        t, out = wall(solve)
        t_solve.append(t)
        t, out_full = wall(solve + ["--full-decode"])
        t_full.append(t)
    k = json.loads(out)["ratio_lit_shadow"]
    k_full = json.loads(out_full)["ratio_lit_shadow"]
    r = row("pair solve 24 MP uncompressed, 2 ROIs 400x400 (partial read)", t_solve, "floor: numpy+rawpy unpack x2",
            t_floor, n=rounds, fraction=f"{2 * 400 * 400 / (SIZE[0] * SIZE[1]):.4f}", k_identical=k == k_full,
            target=f"<= {TARGET_PAIR_RATIO}")
    r["pass"] = r["ratio_median"] <= TARGET_PAIR_RATIO and k == k_full
    full = row("pair solve 24 MP uncompressed, 2 ROIs, --full-decode", t_full, "floor: numpy+rawpy unpack x2",
               t_floor, n=rounds, fraction="1")
    print(f"pair: partial {statistics.median(t_solve):.3f} s, --full-decode {statistics.median(t_full):.3f} s, "
          f"floor {statistics.median(t_floor):.3f} s; ratio {r['ratio_median']:.3f} (min {r['ratio_min']:.3f}); "
          f"k {k!r} == {k_full!r}: {k == k_full}")
    return [r, full]


def bench_batch(tmp: Path, extra_flags=(), label="") -> list[dict]:
    import numpy as np

    d = scene("single")
    lit_roi, shadow_roi = window(np.load(d / "lit_mask.npy"), 400), window(np.load(d / "umbra_mask.npy"), 400)
    folder = tmp / "frames"
    if not folder.is_dir():
        folder.mkdir()
        for i in range(N_FRAMES):
            os.link(d / "frame.dng", folder / f"frame_{i:03d}.dng")
    base = [SUNSHADE, "batch", str(folder), "--lit-roi", lit_roi, "--shadow-roi", shadow_roi,
            "--sun-zenith", "30", "-q", "--overwrite", "--jobs", "2", *extra_flags]
    explain = wall(base[:2] + base[2:9] + ["--explain"])[1].splitlines()
    from sunshade.app.config import settings_from_keywords
    from sunshade.app.partial import choose_readers

    rois = {k: tuple(int(v) for v in r.split(",")) for k, r in (("lit_roi", lit_roi), ("shadow_roi", shadow_roi))}
    touched = choose_readers(settings_from_keywords(rois), d / "frame.dng")[str(d / "frame.dng")].touched
    print(f"batch --explain: {explain[1].strip()}")
    times = {"part": [], "full": []}
    ks = {}
    for config, extra in (("part", []), ("full", ["--full-decode"]), ("part", [])):
        out = tmp / f"{config}.jsonl"
        times[config].append(wall(base + extra + ["-o", str(out)])[0])
        rows = [json.loads(line) for line in out.read_text().splitlines() if line.strip()]
        assert len(rows) == N_FRAMES and all(r["ok"] for r in rows), rows[:1]
        ks[config] = {r["input"]: r["ratio_lit_shadow"] for r in rows}
    same = ks["part"] == ks["full"]
    part, full = statistics.median(times["part"]), times["full"][0]
    speedup = full / part
    r = {"case": f"batch {N_FRAMES} frames 24 MP fixed ROIs, --jobs 2{label} (partial read)", "n": len(times["part"]),
         "fraction_touched": f"{touched.fraction:.4f}",
         "time_median_s": part, "time_min_s": min(times["part"]), "reference": "same batch, --full-decode",
         "reference_median_s": full, "reference_min_s": full, "ratio_median": part / full,
         "ratio_min": min(times["part"]) / full, "k_identical": same,
         "target": "" if extra_flags else f"throughput >= {TARGET_BATCH_SPEEDUP}x (ratio <= {1 / TARGET_BATCH_SPEEDUP:g})",
         "pass": "" if extra_flags else speedup >= TARGET_BATCH_SPEEDUP and same}
    print(f"batch{label}: {N_FRAMES} frames partial {part:.2f} s ({N_FRAMES / part:.1f} files/s), full {full:.2f} s "
          f"({N_FRAMES / full:.2f} files/s): {speedup:.1f}x the throughput; k identical: {same}")
    return [r]


def bench_tiles(tmp: Path, rounds: int) -> list[dict]:
    import numpy as np
    import rawpy

    from sunshade.io.partial import open_layout, read_rects
    from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
    from sunshade.synthetic.make import DEFAULT_CAMERA
    from sunshade.synthetic.writers import write_dng

    d = scene("single")
    with rawpy.imread(str(d / "frame.dng")) as raw:
        mosaic = raw.raw_image_visible.copy()
    path = write_dng(tmp / "tiled.dng", mosaic, get_camera(DEFAULT_CAMERA), DEFAULT_EXPOSURE, tile=TILE,
                     compression="jpeg")
    layout = open_layout(path)
    total = len(layout.offsets)

    def libraw():
        with rawpy.imread(str(path)) as raw:
            return int(raw.raw_image_visible[0, 0])

    out = []
    libraw()
    for n in (1, 2, 4, 8, 12, 16, 24):  # 24: the whole frame, every tile
        side_x, side_y = min(n * TILE, SIZE[0]), min(n * TILE, SIZE[1])
        rects = [(0, 0, side_x, side_y)]
        touched = layout.touched(rects)
        got = read_rects(layout, rects)[0]
        assert np.array_equal(got, mosaic[:side_y, :side_x])
        t_part, t_raw = [], []
        for _ in range(rounds):
            t0 = time.perf_counter()
            read_rects(open_layout(path), rects)
            t_part.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            libraw()
            t_raw.append(time.perf_counter() - t0)
        out.append(row(f"lossless-JPEG tiles {TILE}px, 24 MP: ROI over {touched.segments} of {total} tiles",
                       t_part, "rawpy unpack of the whole file", t_raw, n=rounds,
                       fraction=f"{touched.segments / total:.4f}", k_identical="pixels equal"))
        print(f"tiles: {touched.segments:4d}/{total} ({touched.segments / total:6.1%}) partial "
              f"{statistics.median(t_part) * 1e3:7.1f} ms, LibRaw {statistics.median(t_raw) * 1e3:7.1f} ms")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--only", choices=("pair", "batch", "tiles"), nargs="+", default=("pair", "batch", "tiles"))
    args = ap.parse_args(argv)
    subprocess.run([PY, "-m", "compileall", "-q", str(ROOT / "pipeline"), str(ROOT / "synthetic")],
                   env=env(), check=False)
    rows = bench_pair(args.rounds) if "pair" in args.only else []
    with tempfile.TemporaryDirectory(dir=CACHE) as tmp:
        if "batch" in args.only:
            rows += bench_batch(Path(tmp))
            # the same with no interval: what the decoding alone is worth (the bootstrap costs both alike)
            rows += bench_batch(Path(tmp), ("--bootstrap", "0"), ", --bootstrap 0")
        if "tiles" in args.only:
            rows += bench_tiles(Path(tmp), args.rounds)
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    with open(RESULTS, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print("targets:")
    for r in rows:
        if r["target"]:
            print(f"  {'PASS' if r['pass'] else 'FAIL'}  {r['case']}: ratio {r['ratio_median']:.3f} "
                  f"(target {r['target']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
