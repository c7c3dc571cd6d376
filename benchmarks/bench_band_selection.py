"""Does the automatic segmentation choose bands by the ground's texture?  The bias that choice leaves in k.

Each seed renders one scene twice with the same geometry (the render's
streams are independent): with the ground's texture and without it.  Three
estimates of ln k, all measured on the *textured* image:

* ``own``: the bands of the textured image's own segmentation (what
  ``sunshade solve`` does);
* ``flat``: the bands of the texture-free render's segmentation, so they
  cannot depend on the texture: any mean error left is the texture itself;
* ``ring``: no pipeline at all, the generator's mean albedo between the
  geometric rings at the own bands' distances from the true edge (lit over
  shadow): it is zero on average if the generator's texture is independent
  of its shadow.

``own - flat`` is then the bias the texture-dependent choice of the bands
(classes, edge cells, converged margins) adds.  With ``--margin PX`` both
segmentations use that fixed penumbra margin instead of converged ones,
which tells the class boundary's share from the margins' convergence's.
Noise is off, the sun fixed (zenith 30°), the albedo 0.25 with a 10 %
gradient, one occluder and one penumbra per run.

Writes ``benchmarks/results/band_selection.csv`` (one row per run,
appended) and prints the means with their standard errors.

Usage::

    .venv/bin/python benchmarks/bench_band_selection.py [--occluder blob] [--texture 0.15] [--n 60]
        [--size 1600x1200] [--penumbra 10] [--margin PX]
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
sys.path.insert(0, str(ROOT))

import numpy as np

from sunshade.app.auto import AutoRequest, _segment, _segment_options
from sunshade.app.config import Settings
from sunshade.errors import RegionError
from sunshade.image.segment.bands import albedo_trend, paired_bands
from sunshade.synthetic.scene import _segment_distance, rasterize_polygon
from tests.image.conftest import scene_image


def ring_step(res, seg) -> float:
    """ln of the generator's mean albedo in the lit ring over the shadow ring at the bands' distances [1]."""
    u = seg.unit
    h, w = seg.tile.shape
    a = np.asarray(res.frame.albedo, dtype=np.float64)[:h * u, :w * u].reshape(h, u, w, u).mean(axis=(1, 3))
    yy, xx = np.mgrid[:h, :w]
    inside = rasterize_polygon(res.polygon / u, (w, h))
    d = _segment_distance(((xx + 0.5) * u).ravel(), ((yy + 0.5) * u).ravel(), res.polygon,
                          cutoff=1e9).reshape(h, w)
    signed = np.where(inside, -d, d)
    lit = (signed >= seg.margin_px) & (signed < seg.margin_px + seg.band_px)
    sh = (signed <= -seg.shadow_margin_px) & (signed > -seg.shadow_margin_px - seg.band_px)
    return math.log(a[lit].mean() / a[sh].mean())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--occluder", default="blob", choices=("blob", "pole", "edge"))
    ap.add_argument("--texture", type=float, default=0.15)
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--size", default="1600x1200")
    ap.add_argument("--penumbra", type=float, default=10.0, help="penumbra width [px]")
    ap.add_argument("--margin", type=float, default=None, help="fixed penumbra margin [px] (default: converged)")
    args = ap.parse_args(argv)
    size = tuple(int(v) for v in args.size.lower().split("x"))
    extra = {} if args.margin is None else {"penumbra_margin_px": args.margin}
    req = AutoRequest.from_settings(Settings(sun_zenith_deg=30.0, **extra))
    scene = dict(occluder=args.occluder, albedo=0.25, albedo_gradient=0.1, sun_zenith_deg=30.0,
                 penumbra_px=args.penumbra)
    rows = []
    for s in range(args.n):
        img, res = scene_image(5000 + s, size=size, noise="none", texture_amplitude=args.texture, **scene)
        img0, _ = scene_image(5000 + s, size=size, noise="none", texture_amplitude=0.0, **scene)
        cam = img.camera_to_xyz
        try:
            seg, smp = _segment(img, _segment_options(req, img))
            seg0, _ = _segment(img0, _segment_options(req, img0))
        except RegionError:
            continue
        k_true = res.truth["ratio_lit_shadow"]
        own = paired_bands(seg, smp, cam, gradient=albedo_trend(seg, smp, cam)).ratio
        flat = paired_bands(seg0, smp, cam, gradient=albedo_trend(seg0, smp, cam)).ratio
        rows.append((math.log(own / k_true), math.log(flat / k_true), ring_step(res, seg)))
    r = np.array(rows)
    n = len(r)
    if n < 2:
        print("fewer than two scenes solved")
        return 1
    cols = {"own": r[:, 0], "flat": r[:, 1], "ring": r[:, 2], "own_minus_flat": r[:, 0] - r[:, 1]}
    out = {"occluder": args.occluder, "texture": args.texture, "size": args.size, "penumbra_px": args.penumbra,
           "margin_px": "converged" if args.margin is None else args.margin, "n": n}
    for name, v in cols.items():
        out[f"{name}_mean_ln_k"] = float(v.mean())
        out[f"{name}_se_ln_k"] = float(v.std(ddof=1) / math.sqrt(n))
        out[f"{name}_sd_ln_k"] = float(v.std(ddof=1))
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / "band_selection.csv"
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out))
        if new:
            w.writeheader()
        w.writerow(out)
    print(f"{args.occluder} texture {args.texture} {args.size} penumbra {args.penumbra} px, margins "
          f"{out['margin_px']}: n={n}")
    for name in cols:
        print(f"  {name:15s} mean ln k error {out[name + '_mean_ln_k']:+.4f} "
              f"(se {out[name + '_se_ln_k']:.4f}, sd {out[name + '_sd_ln_k']:.4f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
