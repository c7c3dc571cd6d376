"""The closed loop under real skies: render → DNG → ``solve`` with ρ from ``sky``.

For each panorama (the two sample panoramas where ``../shared/samples`` is
present, and a synthetic CIE clear sky always) and each IBL scene of
``configs/ibl-*.toml`` (box, wall, pole), the ground is rendered under the
panorama's light with the sun given the true solar Ω, recorded through the
camera model to a DNG, and solved under each sky model of
:func:`sunshade.synthetic.ibl.closed_loop`:

* ``seed``: ρ = 300000, V = 1;
* ``uniform_sky_v1``: ρ measured with the mean sky luminance, V = 1;
* ``uniform_sky``: the same ρ, V geometric (the render's uniform-sky V);
* ``rho_equivalent_V_geometric`` / ``rho_mean_V_radiance``: one half of the
  correction each;
* ``sky_distribution``: ρ with L_sky = E_sky/π and V radiance-weighted.

Writes ``benchmarks/results/sky_closed_loop.csv`` (one row per panorama,
scene and model) and prints the errors.  Standalone:
``.venv/bin/python benchmarks/bench_sky.py`` (about half a minute).
"""

from __future__ import annotations

import csv
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sunshade.app.sky import measure_panorama
from sunshade.physics.skygrid import latlong_grid
from sunshade.physics.skymodel import cie_relative_luminance
from sunshade.synthetic.ibl import closed_loop, load_ibl_config, paint_sun

RESULTS = ROOT / "benchmarks" / "results"
SAMPLES = ROOT.parent / "shared" / "samples"
PANORAMAS = ("rooitou-park-sky-1k.hdr", "kerner-parking-latlong.exr")
SCENES = ("box", "wall", "pole")
MODELS = ("seed", "uniform_sky_v1", "uniform_sky", "rho_equivalent_V_geometric",
          "rho_mean_V_radiance", "sky_distribution")
FIELDS = ("panorama", "scene", "model", "rho", "V", "k", "omega_sr", "omega_given_sr",
          "error_percent", "sun_zenith_deg", "sun_fraction", "sun_clipped",
          "rho_mean_sky", "rho_equivalent", "V_radiance", "V_geometric", "V_lit", "seconds")


def clear_sky_panorama(path: Path, rows: int = 256) -> Path:
    """A CIE clear sky with a true-size sun (zenith 45°, azimuth 150°) as an EXR."""
    from sunshade.image.colorimetry import SRGB_TO_XYZ
    from sunshade.physics.radiometry import true_sun_solid_angle
    from sunshade.synthetic.writers import write_exr

    sz, saz = math.radians(45.0), math.radians(150.0)
    grid = latlong_grid(rows, 2 * rows)
    lum = 5000.0 * cie_relative_luminance(grid.zenith, grid.azimuth, sz, saz, 12)  # type 12: clear
    lum = np.where(grid.zenith < np.pi / 2, lum, 500.0)
    blue = np.array([0.75, 1.0, 1.35])
    rgb = lum[..., None] * blue / (blue @ SRGB_TO_XYZ[1])
    # ~1.6e9 cd/m^2: the sun's luminance at 45° through a clear atmosphere.
    sun = np.array([1.08, 1.0, 0.9])
    sun = sun / (sun @ SRGB_TO_XYZ[1]) * 1.6e9
    pano = paint_sun(rgb, grid, zenith_deg=45.0, azimuth_deg=150.0,
                     solid_angle_sr=float(true_sun_solid_angle()), luminance=sun)
    return write_exr(path, pano.astype(np.float32))


def main() -> int:
    RESULTS.mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        panoramas = [(p, SAMPLES / p) for p in PANORAMAS if (SAMPLES / p).is_file()]
        panoramas.append(("cie-clear-sky (synthetic)", clear_sky_panorama(tmp / "clear.exr")))
        for label, path in panoramas:
            measured = measure_panorama(path, keep_arrays=True, return_rgb=True)
            for scene_name in SCENES:
                scene = load_ibl_config(ROOT / "configs" / f"ibl-{scene_name}.toml")
                t0 = time.perf_counter()
                r = closed_loop(path, tmp / f"{scene_name}-{Path(path).stem}", scene=scene,
                                bootstrap=200, measured=measured)
                dt = time.perf_counter() - t0
                tr, sk = r["truth"], r["sky"]
                for model in MODELS:
                    m = r["models"][model]
                    rows.append({
                        "panorama": label, "scene": scene_name, "model": model,
                        "rho": m["rho"], "V": m["V"], "k": m["k"], "omega_sr": m["omega_sr"],
                        "omega_given_sr": r["omega_given_sr"], "error_percent": m["error_percent"],
                        "sun_zenith_deg": sk["sun_zenith_deg"], "sun_fraction": sk["sun_fraction"],
                        "sun_clipped": sk["sun_clipped"],
                        "rho_mean_sky": sk["sun_sky_luminance_ratio"],
                        "rho_equivalent": sk["sun_sky_luminance_ratio_equivalent"],
                        "V_radiance": tr["sky_view_factor"],
                        "V_geometric": tr["sky_view_factor_geometric"],
                        "V_lit": tr["lit_sky_view_factor"], "seconds": dt,
                    })
                errs = "  ".join(f"{mm}={r['models'][mm]['error_percent']:+.1f}%" for mm in MODELS)
                print(f"{label:28s} {scene_name:5s} ({dt:4.1f} s)  {errs}", flush=True)
    out = RESULTS / "sky_closed_loop.csv"
    with open(out, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for row in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
    worst = max(abs(r["error_percent"]) for r in rows if r["model"] == "sky_distribution")
    print(f"wrote {out.relative_to(ROOT)}; worst sky_distribution error {worst:.2f} %")
    return 0 if worst < 2.0 else 1


if __name__ == "__main__":
    sys.exit(main())
