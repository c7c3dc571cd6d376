"""Automatic regions on synthetic scenes with known answers: the right answers and the refusals.

Every scene is rendered in memory (no file I/O) and solved as ``sunshade
solve PHOTO`` solves one frame (:func:`sunshade.app.auto.measure_auto`, the
edge verification, the converged margins and the pair bootstrap).  Two kinds
of family:

* **penumbra families** (a cast shadow; ``--n`` scenes each, texture 5 % and
  15 %, three noise levels): ``disc`` (a disc-edge penumbra 2–40 px),
  ``erf_tail`` (an erf profile, σ 3–15 px: the long tails of the aureole and
  lens glare), ``widening`` (a pole's penumbra widening from 4 to 40–80 px
  along the edge), ``sharp`` (0.5–2 px).  Reported: the Ω error against the
  truth (median |error|, largest |error|), the 95 % interval's coverage of
  the truth, its median relative half-width, and how many were refused;
* **traps** (``--n`` scenes each): a cast shadow beside paint stripes of
  several albedos and hues, a sky band, a fisheye image circle, an object
  standing in the frame, strong texture (30 %) — the shadow must be chosen
  and Ω within 2 %; and scenes with **no cast shadow** (paint stripes only,
  of several albedos and hues; a fisheye's dark ring; plain ground) — they
  must be refused (a region error, exit 5).

``half_width_bootstrap_median_pct`` is what the half-width would be with
the pair bootstrap alone (the interval divided by its widening for the
ground's texture and for the margins): the difference is what honesty costs.
``z_rms`` is the rms of the error in ln k over the interval's standard
deviation (its half-width / 1.96): 1 for an honest interval, above 1 for
one too narrow.

Writes ``benchmarks/results/shadow_evidence.csv`` (and ``_scenes.csv``, one
row per scene) and prints the table.

Usage::

    .venv/bin/python benchmarks/bench_shadow_evidence.py [--n 50] [--jobs 2] [--size 1600x1200]
        [--only disc erf_tail] [--out STEM] [--from-partial]

Each scene's row is also written as it comes to ``STEM_scenes.partial.jsonl`` (removed at the end), so a
long run at a camera's size can be summarised part-way with ``--from-partial``; the scenes run scene by
scene across the families, so a part-way run holds every family to the same count.  At 2400×1800 a
scene takes ~3.5 s (600 scenes with ``--jobs 2``: ~30 min).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"

#: (name, has a cast shadow, what is checked).
FAMILIES = (
    ("disc", True, "coverage"),
    ("erf_tail", True, "coverage"),
    ("widening", True, "coverage"),
    ("sharp", True, "coverage"),
    ("stripes_and_shadow", True, "trap"),
    ("sky_band", True, "trap"),
    ("fisheye_circle", True, "trap"),
    ("standing_object", True, "trap"),
    ("strong_texture", True, "trap"),
    ("stripes_only", False, "refusal"),
    ("fisheye_no_shadow", False, "refusal"),
    ("plain_ground", False, "refusal"),
)

#: Noise levels: (noise mode, ISO).
NOISE = (("low", 100.0), ("iso", 400.0), ("iso", 1600.0))


def scene_options(family: str, i: int) -> tuple[dict, str, float]:
    """(SceneParams options, noise mode, ISO) of scene ``i`` of ``family``, varied deterministically."""
    import numpy as np

    r = np.random.default_rng([14, i, sum(map(ord, family))])
    noise, iso = NOISE[i % 3]
    tex = (0.05, 0.15)[(i // 3) % 2]
    base = dict(texture_amplitude=tex, albedo_gradient=float(r.uniform(0.0, 0.3)),
                albedo=float(r.uniform(0.1, 0.4)), sun_zenith_deg=float(r.uniform(0, 60)),
                sun_cct_k=float(r.uniform(4800, 6000)), sky_cct_k=float(r.uniform(9000, 16000)))
    occ = ("blob", "pole", "edge")[i % 3]
    stripe = dict(stripe_albedo_factor=float(r.choice([0.3, 0.5, 0.7, 1.6])),
                  stripe_tint=tuple(float(v) for v in r.choice([(1.0, 1.0), (1.15, 0.8), (0.9, 1.2),
                                                                (1.1, 1.1)])),
                  stripes=int(r.integers(1, 4)))
    opts = {
        "disc": dict(occluder=occ, penumbra_px=float(r.uniform(2, 40))),
        "erf_tail": dict(occluder=occ, penumbra_px=0.0, penumbra_sigma_px=float(r.uniform(3, 15))),
        "widening": dict(occluder="pole", penumbra_px=4.0, penumbra_end_px=float(r.uniform(40, 80))),
        "sharp": dict(occluder=occ, penumbra_px=float(r.uniform(0.5, 2))),
        "stripes_and_shadow": dict(occluder=occ, penumbra_px=float(r.uniform(4, 20)), **stripe),
        "sky_band": dict(occluder=occ, penumbra_px=float(r.uniform(4, 20)), sky_fraction=float(r.uniform(0.2, 0.4))),
        "fisheye_circle": dict(occluder=occ, penumbra_px=float(r.uniform(4, 20)),
                               image_circle=float(r.uniform(0.85, 1.1))),
        "standing_object": dict(occluder="pole", penumbra_px=float(r.uniform(4, 20)), standing_object=True),
        "strong_texture": dict(occluder=occ, penumbra_px=float(r.uniform(4, 20))),
        "stripes_only": dict(occluder="none", **stripe),
        "fisheye_no_shadow": dict(occluder="none", image_circle=float(r.uniform(0.85, 1.1))),
        "plain_ground": dict(occluder="none"),
    }[family]
    if family == "strong_texture":
        base["texture_amplitude"] = 0.3
    return {**base, **opts}, noise, iso


def solve_one(job: tuple) -> dict:
    """Render and solve one scene (``(family, i)`` or ``(family, i, (width, height))``); its outcome as a row."""
    family, i = job[:2]
    size = tuple(job[2]) if len(job) > 2 else (640, 480)
    sys.path.insert(0, str(ROOT))
    import numpy as np

    from sunshade.app.auto import AutoRequest, measure_auto
    from sunshade.app.config import Settings
    from sunshade.errors import RegionError
    from tests.image.conftest import scene_image

    opts, noise, iso = scene_options(family, i)
    # Each family its own textures and shapes: with one seed for scene i in every family, the families'
    # errors were correlated (z 0.70-0.84 between disc, erf_tail and sharp) and a pooled coverage
    # counted about half as many independent scenes as it said.
    fam_index = [f[0] for f in FAMILIES].index(family)
    img, res = scene_image(1400 + 1000 * fam_index + i, size=size, noise=noise, iso=iso, **opts)
    truth = res.truth
    st = Settings(sun_zenith_deg=opts["sun_zenith_deg"])
    t0 = time.perf_counter()
    row = {"family": family, "i": i, "noise": f"{noise}@{iso:g}", "texture": opts["texture_amplitude"],
           "size": f"{size[0]}x{size[1]}"}
    try:
        _, _, sun, seg, pairs, _, info = measure_auto(img, AutoRequest.from_settings(st))
    except RegionError as exc:
        row.update(refused=1, reason=str(exc)[:160], seconds=time.perf_counter() - t0)
        return row
    om_true = truth["sun_solid_angle_sr"]
    lo, hi = sun.sun_solid_angle_ci_sr
    k_lo, k_hi = sun.ratio_lit_shadow_ci
    # The error in ln k in units of the interval's sd (its half-width / 1.96): about N(0, 1) when honest.
    z = math.log(sun.ratio_lit_shadow / truth["ratio_lit_shadow"]) / (math.log(k_hi / k_lo) / (2 * 1.96))
    row.update(refused=0, err=sun.sun_solid_angle_sr / om_true - 1, covered=int(lo <= om_true <= hi), z_ln_k=z,
               half_width=0.5 * (hi - lo) / sun.sun_solid_angle_sr, resolved=int(sun.resolved),
               margin_lit_px=seg.margin_px, margin_shadow_px=seg.shadow_margin_px, pairs=pairs.n,
               margin_sd_ln_k=seg.margins.sd_ln_k if seg.margins is not None else float("nan"),
               widening=info.get("inflation", 1.0) * info.get("margin_inflation", 1.0),
               seconds=time.perf_counter() - t0)
    del np
    return row


def summarise(rows: list[dict]) -> list[dict]:
    """One line per family: errors, coverage, interval width, refusals."""
    out = []
    for name, has_shadow, check in FAMILIES:
        rs = [r for r in rows if r["family"] == name]
        if not rs:
            continue
        solved = [r for r in rs if not r["refused"]]
        errs = [abs(r["err"]) for r in solved]
        line = {"family": name, "check": check, "n": len(rs), "refused": len(rs) - len(solved),
                "refusal_rate": (len(rs) - len(solved)) / len(rs)}
        if solved:
            line.update(err_median_pct=100 * statistics.median(errs), err_max_pct=100 * max(errs),
                        err_mean_signed_pct=100 * statistics.fmean(r["err"] for r in solved),
                        within_2pct=sum(e <= 0.02 for e in errs) / len(errs),
                        within_1pct=sum(e <= 0.01 for e in errs) / len(errs),
                        coverage=sum(r["covered"] for r in solved) / len(solved),
                        half_width_median_pct=100 * statistics.median(r["half_width"] for r in solved),
                        half_width_bootstrap_median_pct=100 * statistics.median(
                            r["half_width"] / r["widening"] for r in solved),
                        z_rms=math.sqrt(statistics.fmean(r["z_ln_k"] ** 2 for r in solved)))
        line["seconds_median"] = statistics.median(r["seconds"] for r in rs)
        if check == "refusal":
            line["pass"] = line["refused"] == len(rs)
        elif check == "trap":
            line["pass"] = line["refused"] == 0 and line.get("within_2pct", 0) >= 0.9
        else:
            line["pass"] = line["refused"] == 0 and 0.90 <= line.get("coverage", 0) <= 0.99 + 1e-9
        out.append(line)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=50, help="scenes per family (the issue asks >= 50)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--only", nargs="*", default=None, help="families to run")
    ap.add_argument("--size", default="640x480",
                    help="frame WIDTHxHEIGHT [px] (default 640x480; a real photo is 4000x3000 and more)")
    ap.add_argument("--out", default="shadow_evidence",
                    help="stem of the csv files in benchmarks/results (default shadow_evidence)")
    ap.add_argument("--from-partial", action="store_true",
                    help="summarise the rows a run has written so far (STEM_scenes.partial.jsonl), run nothing")
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    fams = [f for f in FAMILIES if args.only is None or f[0] in args.only]
    # Scene-major, so a run stopped part-way holds every family to the same count.
    jobs = [(f[0], i, size) for i in range(args.n) for f in fams]
    t0 = time.perf_counter()
    RESULTS.mkdir(parents=True, exist_ok=True)
    # Each scene's row as it comes (a long run at a camera's size can be summarised part-way:
    # ``--from-partial``).
    partial = RESULTS / f"{args.out}_scenes.partial.jsonl"
    if args.from_partial:
        rows = [json.loads(line) for line in partial.read_text().splitlines() if line.strip()]
    else:
        rows = []
        with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as ex, \
                open(partial, "w") as fh:
            for row in ex.map(solve_one, jobs, chunksize=1):
                rows.append(row)
                fh.write(json.dumps(row) + "\n")
                fh.flush()
    summary = summarise(rows)
    cols = ["family", "check", "n", "refused", "refusal_rate", "err_median_pct", "err_max_pct",
            "err_mean_signed_pct", "within_1pct", "within_2pct", "coverage", "half_width_median_pct",
            "half_width_bootstrap_median_pct", "z_rms", "seconds_median", "pass"]
    with open(RESULTS / f"{args.out}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        w.writerows(summary)
    with open(RESULTS / f"{args.out}_scenes.csv", "w", newline="") as fh:
        keys = sorted({k for r in rows for k in r})
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    if not args.from_partial:
        partial.unlink()
    print(f"{len(rows)} scenes in {time.perf_counter() - t0:.0f} s")
    for s in summary:
        print("  ".join(f"{k}={v:.3g}" if isinstance(v, float) and not isinstance(v, bool) else f"{k}={v}"
                        for k, v in s.items() if not (isinstance(v, float) and math.isnan(v))))
    return 0 if all(s["pass"] for s in summary) else 1


if __name__ == "__main__":
    sys.exit(main())
