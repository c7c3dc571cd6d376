"""Run time against error for the pipeline's strategies, against the LibRaw floor.

Every strategy runs in its own Python process, so every time below includes
the interpreter's start-up and imports, exactly as a user's command does.
The *floor* is the cheapest process that can possibly answer: it imports
numpy and rawpy, opens each file and reads ``raw_image_visible`` (LibRaw's
unpack); it runs immediately before every measured run, and each run's ratio
is its time over the floor measured next to it, so a machine that slows down
mid-benchmark slows both.  Each strategy is measured ``--rounds`` times, in a
shuffled order per round, after one warm-up (the files are then in the page
cache for the floor and for the strategy alike).  Peak memory is the child's
``ru_maxrss`` from ``os.wait4``.

Scenes are synthetic (:mod:`synthetic`) with a known Ω, cached in
``benchmarks/.cache/`` (gitignored): pairs and single frames, several sizes
and noise levels.  Strategies:

pairs
    ``solve`` (the CLI as a user runs it: ``sunshade solve LIT SHADOW --json``),
    ``solve --bootstrap 0`` (the pixel pipeline alone), ``libraw-demosaic`` (rawpy
    ``postprocess`` to linear 16-bit XYZ, AHD, then the mean of Y: what a user
    would otherwise write), ``libraw-half`` (``half_size=True``),
    ``float-demosaic`` (a float64 bilinear demosaic, camera matrix, mean: the
    reference without LibRaw's 16-bit rounding), ``cfa-mean`` (the pipeline's
    region statistics), ``stride-s`` (every s-th superpixel, s = 2, 4, 8),
    ``cfa-median`` and ``cfa-trimmed`` (median / 10 %-trimmed mean of the
    superpixel luminance instead of the mean);
single frames
    ``solve-auto`` (``sunshade solve FRAME --json``) and ``segment-s`` (the
    automatic regions on a 1/s grid, s = 1, 2, 4, 8).

Error is |ΔΩ/Ω| against the scene's truth and, for pairs, against the
float-demosaic reference.  Results: ``benchmarks/results/pipeline.csv``,
``pipeline_scaling.csv``, ``pareto.png`` (time ratio vs error, log-log, the
defaults marked) and ``scaling.png`` (time vs megapixels).

Usage::

    .venv/bin/python benchmarks/bench_pipeline.py            # full (make bench)
    .venv/bin/python benchmarks/bench_pipeline.py --quick    # small scenes, to debug
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CACHE = ROOT / "benchmarks" / ".cache"
RESULTS = ROOT / "benchmarks" / "results"
PY = sys.executable
SUNSHADE = str(Path(PY).with_name("sunshade"))

#: Targets of issue 6 (ratios to the floor, relative error, memory ratio).
TARGET_PAIR_RATIO = 1.25
TARGET_SINGLE_RATIO = 2.0
TARGET_DEMOSAIC_AGREEMENT = 1e-4
TARGET_MEMORY_RATIO = 3.0

#: The segmentation scales compared; the planner's default is the coarsest
#: whose |ΔΩ/Ω| against the truth stays within SEGMENT_ERROR_BOUND.
SEGMENT_SCALES = (1, 2, 4, 8)
STRIDES = (2, 4, 8)

#: Columns of pipeline.csv and pipeline_scaling.csv.
ROW_FIELDS = ("scene", "kind", "size_mp", "noise", "strategy", "family", "default", "runs",
              "time_median_s", "time_min_s", "time_max_s", "floor_median_s", "ratio_median",
              "ratio_min", "ratio_max", "peak_rss_mib", "floor_rss_mib", "raw_buffers_mib",
              "mem_ratio_raw", "k", "omega_sr", "omega_true_sr", "rel_err_truth", "rel_err_ref", "note")


# --------------------------------------------------------------------------- scenes


def scene(kind: str, width: int, height: int, noise: str, seed: int = 1) -> Path:
    """A cached synthetic scene (generated on first use, in a child process).

    The driver itself stays a small process: on Linux a child's ``ru_maxrss``
    starts from its parent's resident size at ``fork`` (and survives
    ``execve``), so a driver that had rendered a 24 MP scene would inflate
    every peak-memory figure below.
    """
    d = CACHE / f"{kind}_{width}x{height}_{noise}_s{seed}"
    if not (d / "truth.json").is_file():
        t0 = time.perf_counter()
        code = (f"from sunshade import synthetic; synthetic.{'make_pair' if kind == 'pair' else 'make_single'}("
                f"{str(d)!r}, size=({width}, {height}), noise={noise!r}, seed={seed})")
        subprocess.run([PY, "-c", code], cwd=str(ROOT), check=True)
        print(f"  generated {d.name} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return d


def scene_files(d: Path) -> list[str]:
    truth = json.loads((d / "truth.json").read_text())
    if truth["kind"] == "pair":
        return [str(d / "lit.dng"), str(d / "shadow.dng")]
    return [str(d / "frame.dng")]


# --------------------------------------------------------------------------- workers
#
# Each runs in a fresh process: `bench_pipeline.py --worker NAME SCENE [PARAM]`,
# prints one JSON object {"k": ..., "omega": ...} (or {} for the floor).


def _truth(d):
    return json.loads((Path(d) / "truth.json").read_text())


def _omega(truth, k):
    from sunshade.physics import radiometry

    return float(radiometry.sun_solid_angle(truth["sun_sky_luminance_ratio"], k,
                                            truth["sun_zenith_deg"], truth["sky_view_factor"]))


def w_floor(files, param):
    # Nothing of sunshade's at the top of this file: every worker, the floor's too, imports it, and
    # the floor would then pay a solve's imports (sunshade.app.auto: ~0.13 s CPU of its ~0.38 s).
    import numpy  # noqa: F401  (the floor imports what any answer needs)
    import rawpy

    for f in files:
        with rawpy.imread(f) as raw:
            a = raw.raw_image_visible
            int(a[0, 0])
    return {}


def _exposure_scale(path):
    from sunshade.image.exposure import exposure_from_exif
    from sunshade.io.exif import read_metadata

    return exposure_from_exif(read_metadata(path)).scale


def w_libraw(files, param):
    """rawpy postprocess (demosaic) to linear XYZ, then the mean of Y: the user's script."""
    import numpy as np
    import rawpy

    means = []
    for f in files:
        with rawpy.imread(f) as raw:
            xyz = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_color=rawpy.ColorSpace.XYZ,
                                  output_bps=16, use_camera_wb=False, use_auto_wb=False,
                                  adjust_maximum_thr=0.0, user_flip=0, half_size=param == "half",
                                  highlight_mode=rawpy.HighlightMode.Clip)
        means.append(float(xyz[..., 1].mean(dtype=np.float64)) * _exposure_scale(f))
    return {"k": means[0] / means[1]}


def _bilinear_y(img):
    """Mean Y of a float64 bilinear demosaic (normalised convolution, mirror borders)."""
    import numpy as np
    from scipy import ndimage

    p = img.unit
    h, w = (img.height // p) * p, (img.width // p) * p
    mos = img.mosaic[:h, :w].astype(np.float64)
    mos -= np.tile(img.black, (h // p, w // p))
    sites = np.tile(img.pattern, (h // p, w // p))
    kernel = np.array([[1.0, 2.0, 1.0], [2.0, 4.0, 2.0], [1.0, 2.0, 1.0]])
    y = np.zeros((h, w))
    m1 = img.camera_to_xyz[1]
    for c in range(3):
        mask = (sites == c).astype(np.float64)
        num = ndimage.convolve(mos * mask, kernel, mode="mirror")
        den = ndimage.convolve(mask, kernel, mode="mirror")
        # Keep the measured value where the site has this colour: a demosaic interpolates
        # only the missing colours.
        plane = np.where(mask > 0, mos, num / den)
        y += m1[c] * plane
        del num, den, plane, mask
    return float(y.mean())


def w_float_demosaic(files, param):
    from sunshade.io.decode import read_image

    means = []
    for f in files:
        img = read_image(f)
        means.append(_bilinear_y(img) * img.exposure.scale)
        img.release()
    return {"k": means[0] / means[1]}


def w_cfa(files, param):
    """The pipeline's region statistics (measure), whole frames."""
    from sunshade.image.regions import measure
    from sunshade.io.decode import read_image

    means = []
    for f in files:
        img = read_image(f)
        means.append(measure(img, name="lit").mean_luminance)
        img.release()
    return {"k": means[0] / means[1]}


def _superpixel_y(img, stride=1):
    import numpy as np

    p = img.unit
    hs, ws = img.height // p, img.width // p
    v = img.mosaic[:hs * p, :ws * p].reshape(hs, p, ws, p)[::stride, :, ::stride, :]
    counts = np.bincount(img.pattern.ravel(), minlength=3)
    y = np.zeros(v[:, 0, :, 0].shape)
    m1 = img.camera_to_xyz[1]
    for i in range(p):
        for j in range(p):
            c = int(img.pattern[i, j])
            y += (m1[c] / counts[c]) * (v[:, i, :, j] - float(img.black[i, j]))
    return y


def w_stride(files, param):
    """CFA means of every s-th superpixel in each direction."""
    from sunshade.io.decode import read_image

    s = int(param)
    means = []
    for f in files:
        img = read_image(f)
        means.append(float(_superpixel_y(img, s).mean()) * img.exposure.scale)
        img.release()
    return {"k": means[0] / means[1]}


def w_estimator(files, param):
    """Median or 10 %-trimmed mean of the superpixel luminance instead of the mean."""
    import numpy as np

    from sunshade.io.decode import read_image

    vals = []
    for f in files:
        img = read_image(f)
        y = _superpixel_y(img).ravel()
        if param == "median":
            v = float(np.median(y))
        else:
            from scipy.stats import trim_mean

            v = float(trim_mean(y, 0.1))
        vals.append(v * img.exposure.scale)
        img.release()
    return {"k": vals[0] / vals[1]}


def w_segment(files, param):
    """The automatic regions of one frame on a 1/s segmentation grid."""
    from dataclasses import dataclass

    from sunshade.app.auto import solve_auto
    from sunshade.app.config import Settings

    @dataclass(frozen=True)
    class _Scaled(Settings):
        segment_scale: int = 1

    st = Settings() if param in (None, "", "default") else _Scaled(segment_scale=int(param))
    sol = solve_auto(files[0], st)
    return {"k": sol.sun.ratio_lit_shadow, "omega_reported": sol.sun.sun_solid_angle_sr}


WORKERS = {
    "floor": w_floor,
    "libraw": w_libraw,
    "float-demosaic": w_float_demosaic,
    "cfa": w_cfa,
    "stride": w_stride,
    "estimator": w_estimator,
    "segment": w_segment,
}


def worker_main(name, scene_dir, param):
    if name == "floor-files":  # real photos: the "scene" is the file, read twice like a pair
        w_floor([scene_dir, scene_dir], None)
        print("{}")
        return
    files = scene_files(Path(scene_dir))
    out = WORKERS[name](files, param)
    print(json.dumps(out))


# --------------------------------------------------------------------------- driver


class Strategy:
    """A command to time, and how to read its answer."""

    def __init__(self, label, cmd, *, kind, default=False, family=None, rounds=None):
        self.label, self.cmd, self.kind, self.default = label, cmd, kind, default
        self.family = family or label
        self.rounds = rounds

    @staticmethod
    def worker(label, name, scene_dir, param=None, **kw):
        cmd = [PY, str(Path(__file__).resolve()), "--worker", name, str(scene_dir)]
        if param is not None:
            cmd.append(str(param))
        return Strategy(label, cmd, **kw)


def run_process(cmd) -> tuple[float, float, str]:
    """(wall time [s], peak RSS [MiB], stdout) of one child process."""
    env = dict(os.environ)
    env.setdefault("PYTHONHASHSEED", "0")
    with tempfile.TemporaryFile() as fo, tempfile.TemporaryFile() as fe:
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=fo, stderr=fe, env=env, cwd=str(ROOT))
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        fo.seek(0)
        fe.seek(0)
        out, err = fo.read().decode(), fe.read().decode()
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[-4:])} failed ({p.returncode}): {err.strip()[-400:]}")
    return wall, ru.ru_maxrss / 1024.0, out


def _answer(stdout: str) -> dict:
    text = stdout.strip()
    if not text:
        return {}
    d = json.loads(text[text.index("{"):])
    if "sun_solid_angle_sr" in d:  # the CLI's JSON
        return {"k": d["ratio_lit_shadow"], "omega_reported": d["sun_solid_angle_sr"]}
    return d


def measure_scene(scene_dir: Path, strategies: list[Strategy], rounds: int, *, seed: int = 0,
                  log=print) -> list[dict]:
    """Time every strategy ``rounds`` times, each run right after a floor run."""
    files = scene_files(scene_dir)
    truth = _truth(scene_dir)
    floor = Strategy.worker("floor", "floor", scene_dir, kind="floor")
    rng = random.Random(seed)
    run_process(floor.cmd)
    failed = {}
    for s in strategies:  # warm-up: page cache, .pyc files; a strategy that fails is reported
        try:
            run_process(s.cmd)
        except RuntimeError as exc:
            failed[s.label] = str(exc).splitlines()[-1][-160:]
            log(f"    {s.label}: failed: {failed[s.label]}")
    all_strategies = strategies
    strategies = [s for s in strategies if s.label not in failed]
    runs = {s.label: [] for s in strategies}
    answers = {}
    max_rounds = max(s.rounds or rounds for s in strategies)
    for r in range(max_rounds):
        order = [s for s in strategies if r < (s.rounds or rounds)]
        rng.shuffle(order)
        for s in order:
            tf, mf, _ = run_process(floor.cmd)
            ts, ms, out = run_process(s.cmd)
            runs[s.label].append((ts, tf, ms, mf))
            answers[s.label] = _answer(out)
        log(f"    round {r + 1}/{max_rounds} done")
    size_mp = truth["image_size"]["width"] * truth["image_size"]["height"] / 1e6
    raw_bytes = sum(truth["image_size"]["width"] * truth["image_size"]["height"] * 2 for _ in files)
    om_true = truth["sun_solid_angle_sr"]
    rows = []
    for s in strategies:
        rr = runs[s.label]
        ratios = [ts / tf for ts, tf, _, _ in rr]
        ans = answers[s.label]
        k = ans.get("k")
        om = _omega(truth, k) if k is not None else math.nan
        rows.append({
            "scene": scene_dir.name, "kind": truth["kind"], "size_mp": round(size_mp, 2),
            "noise": truth["noise"]["mode"], "strategy": s.label, "family": s.family,
            "default": int(s.default), "runs": len(rr),
            "time_median_s": statistics.median(t for t, _, _, _ in rr),
            "time_min_s": min(t for t, _, _, _ in rr), "time_max_s": max(t for t, _, _, _ in rr),
            "floor_median_s": statistics.median(f for _, f, _, _ in rr),
            "ratio_median": statistics.median(ratios), "ratio_min": min(ratios),
            "ratio_max": max(ratios),
            "peak_rss_mib": max(m for _, _, m, _ in rr),
            "floor_rss_mib": max(m for _, _, _, m in rr),
            "raw_buffers_mib": raw_bytes / 2**20,
            "mem_ratio_raw": max(m for _, _, m, _ in rr) / (raw_bytes / 2**20),
            "k": k, "omega_sr": om, "omega_true_sr": om_true,
            "rel_err_truth": abs(om / om_true - 1) if k is not None else math.nan,
            "rel_err_ref": math.nan, "note": "",
        })
    for s in all_strategies:
        if s.label in failed:
            rows.append({**dict.fromkeys(ROW_FIELDS, math.nan), "scene": scene_dir.name,
                         "kind": truth["kind"], "size_mp": round(size_mp, 2),
                         "noise": truth["noise"]["mode"], "strategy": s.label, "family": s.family,
                         "default": int(s.default), "runs": 0, "note": "failed: " + failed[s.label]})
    ref = next((r for r in rows if r["strategy"] == "float-demosaic"), None)
    if ref is not None:
        for r in rows:
            r["rel_err_ref"] = abs(r["omega_sr"] / ref["omega_sr"] - 1)
    return rows


def measure_real(path: Path, rounds: int, *, seed: int = 0) -> list[dict]:
    """Floor vs ``sunshade solve F F --json --sun-zenith 0`` on a real RAW file (no known Ω).

    The same file as LIT and SHADOW costs what a pair of such files costs; the
    zenith is given because a real file's EXIF clock may put the sun below the
    horizon, which is an error, not a benchmark.
    """
    floor = [PY, str(Path(__file__).resolve()), "--worker", "floor-files", str(path)]
    # The same file as LIT and SHADOW (k = 1): no direct sun, which solve refuses unless told.
    cmd = [SUNSHADE, "solve", str(path), str(path), "--json", "--sun-zenith", "0", "--allow-no-sun"]
    run_process(floor)
    run_process(cmd)
    rr = []
    for _ in range(rounds):
        tf, mf, _ = run_process(floor)
        ts, ms, _ = run_process(cmd)
        rr.append((ts, tf, ms, mf))
    size = subprocess.run([PY, "-c", "import sys, rawpy; r = rawpy.imread(sys.argv[1]); "
                           "print(*r.raw_image_visible.shape)", str(path)],
                          capture_output=True, text=True, check=True).stdout.split()
    h, w = int(size[0]), int(size[1])
    raw_mib = 2 * w * h * 2 / 2**20
    ratios = [ts / tf for ts, tf, _, _ in rr]
    row = dict.fromkeys(ROW_FIELDS, math.nan)
    row.update({
        "scene": f"real:{path.name}", "kind": "real", "size_mp": round(w * h / 1e6, 2), "noise": "real",
        "strategy": "solve", "family": "solve CLI", "default": 1, "runs": len(rr),
        "time_median_s": statistics.median(t for t, _, _, _ in rr),
        "time_min_s": min(t for t, _, _, _ in rr), "time_max_s": max(t for t, _, _, _ in rr),
        "floor_median_s": statistics.median(f for _, f, _, _ in rr),
        "ratio_median": statistics.median(ratios), "ratio_min": min(ratios), "ratio_max": max(ratios),
        "peak_rss_mib": max(m for _, _, m, _ in rr), "floor_rss_mib": max(m for _, _, _, m in rr),
        "raw_buffers_mib": raw_mib, "mem_ratio_raw": max(m for _, _, m, _ in rr) / raw_mib,
        "note": f"{path.stat().st_size / 2**20:.1f} MiB file, read as LIT and SHADOW; no known answer",
    })
    return [row]


def pair_strategies(d: Path, *, heavy: bool = True) -> list[Strategy]:
    files = scene_files(d)
    solve = [SUNSHADE, "solve", *files, "--json"]
    st = [
        Strategy("solve", solve, kind="cli", default=True, family="solve CLI"),
        Strategy("solve --bootstrap 0", solve + ["--bootstrap", "0"], kind="cli", family="solve CLI"),
        Strategy.worker("cfa-mean", "cfa", d, kind="inproc", default=True, family="CFA mean"),
        Strategy.worker("cfa-median", "estimator", d, "median", kind="inproc", family="estimator"),
        Strategy.worker("cfa-trimmed10", "estimator", d, "trimmed", kind="inproc", family="estimator",
                        rounds=3),
    ]
    st += [Strategy.worker(f"stride-{s}", "stride", d, s, kind="inproc", family="stride")
           for s in STRIDES]
    if heavy:
        st += [
            Strategy.worker("libraw-demosaic", "libraw", d, "full", kind="inproc", family="LibRaw",
                            rounds=3),
            Strategy.worker("libraw-half", "libraw", d, "half", kind="inproc", family="LibRaw"),
            Strategy.worker("float-demosaic", "float-demosaic", d, kind="inproc", family="reference",
                            rounds=1),
        ]
    return st


def single_strategies(d: Path) -> list[Strategy]:
    from sunshade.app.plan import recommended_segment_scale

    files = scene_files(d)
    # The planner's cell for this frame is the default (what solve-auto runs).
    default_scale = recommended_segment_scale(*_frame_size(d.name))
    # A headline target: the full number of rounds (the segment-s rows get 3).
    st = [Strategy("solve-auto", [SUNSHADE, "solve", *files, "--json"], kind="cli",
                   default=True, family="solve CLI")]
    st += [Strategy.worker(f"segment-{s}", "segment", d, s, kind="inproc",
                           default=s == default_scale, family="segmentation", rounds=3)
           for s in SEGMENT_SCALES]
    return st


# --------------------------------------------------------------------------- output


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def read_csv(path: Path) -> list[dict]:
    """Rows of a CSV this script wrote, numbers as floats (for --replot)."""
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if k in ("scene", "kind", "noise", "strategy", "family", "note"):
                    row[k] = v
                else:
                    try:
                        row[k] = float(v)
                    except ValueError:
                        row[k] = math.nan
            row["default"] = int(row["default"]) if _finite(row["default"]) else 0
            out.append(row)
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROW_FIELDS))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    os.replace(tmp, path)


def pareto_front(points: list[tuple[float, float]]) -> list[bool]:
    """True for points no other point beats in both time and error."""
    out = []
    for i, (t, e) in enumerate(points):
        dominated = any((t2 <= t and e2 <= e) and (t2 < t or e2 < e)
                        for j, (t2, e2) in enumerate(points) if j != i)
        out.append(not dominated)
    return out


def plot_pareto(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenes = sorted({(r["kind"], r["scene"]) for r in rows if r["kind"] in ("pair", "single")},
                    key=lambda s: (s[0], -float(s[1].split("_")[1].split("x")[0]), s[1]))
    ncol = min(3, max(len(scenes), 1))
    nrow = -(-len(scenes) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5.4 * ncol, 4.4 * nrow), squeeze=False)
    for ax in axes.ravel()[len(scenes):]:
        ax.set_visible(False)
    for ax, (kind, name) in zip(axes.ravel(), scenes):
        # Estimators compared on equal terms (each a process of its own); the CLI rows use the
        # cfa-mean estimator and are in the table.
        rs = [r for r in rows if r["scene"] == name and _finite(r["rel_err_truth"])
              and r["family"] != "solve CLI"]
        pts = [(r["ratio_median"], max(r["rel_err_truth"], 1e-7)) for r in rs]
        front = pareto_front(pts)
        for r, (t, e), f in zip(rs, pts, front):
            ax.scatter(t, e, s=60 if r["default"] else 28, marker="*" if r["default"] else "o",
                       color="C3" if r["default"] else ("C0" if f else "0.6"), zorder=3)
            ax.annotate(r["strategy"], (t, e), fontsize=7, xytext=(4, 3), textcoords="offset points")
        fp = sorted(p for p, f in zip(pts, front) if f)
        if fp:
            ax.step([p[0] for p in fp], [p[1] for p in fp], where="post", color="C0", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        from matplotlib.ticker import FormatStrFormatter

        ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
        ax.xaxis.set_minor_formatter(FormatStrFormatter("%g"))
        ax.tick_params(axis="x", which="minor", labelsize=6)
        ax.set_xlabel("time / floor (median) [1]")
        ax.set_ylabel("|ΔΩ/Ω| vs truth [1]")
        r0 = rs[0] if rs else {"size_mp": 0, "noise": "?"}
        ax.set_title(f"{kind} {r0['size_mp']:g} MP, noise {r0['noise']}", fontsize=9)
        ax.grid(True, which="both", lw=0.3)
    fig.suptitle("sunshade: run time vs error (red stars: defaults; blue: Pareto front)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_scaling(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for i, label in enumerate(sorted({r["strategy"] for r in rows})):
        rs = sorted((r for r in rows if r["strategy"] == label), key=lambda r: r["size_mp"])
        ax.errorbar([r["size_mp"] for r in rs], [r["time_median_s"] for r in rs],
                    yerr=[[r["time_median_s"] - r["time_min_s"] for r in rs],
                          [r["time_max_s"] - r["time_median_s"] for r in rs]],
                    marker="o", ms=4, capsize=2, label=label, color=f"C{i}")
    fl = sorted({(r["size_mp"], r["floor_median_s"]) for r in rows if r["strategy"] == "solve"})
    ax.plot([a for a, _ in fl], [b for _, b in fl], "k--", lw=1, label="floor (LibRaw unpack)")
    ax.set_xlabel("frame size [MP] (a pair of DNGs)")
    ax.set_ylabel("wall time per process [s]")
    ax.set_title("cost vs pixels (median, min-max)", fontsize=10)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _frame_size(scene_name: str) -> tuple[int, int]:
    """(width, height) from a cached scene's name, e.g. ``single_6000x4000_iso_s1``."""
    w, h = scene_name.split("_")[1].split("x")
    return int(w), int(h)


def choose_segment_scale(rows: list[dict], bound: float) -> int | None:
    """Coarsest scale whose |ΔΩ/Ω| against the truth is at most ``bound`` on every single scene.

    Scale 1 is the fallback when no scale meets the bound (the finest grid is then the
    best there is).
    """
    seg = [r for r in rows if r["family"] == "segmentation"]
    if not seg:
        return None
    best = 1
    for s in SEGMENT_SCALES:
        this = [r for r in seg if r["strategy"] == f"segment-{s}"]
        scenes = {r["scene"] for r in seg}
        if len(this) == len(scenes) and all(_finite(r["rel_err_truth"]) and r["rel_err_truth"] <= bound
                                            for r in this):
            best = s
    return best


def fmt_table(rows: list[dict]) -> str:
    head = (f"{'scene':<28} {'strategy':<34} {'ratio med [min-max]':>22} {'time s':>7} "
            f"{'RSS/raw':>7} {'|dO/O| truth':>12} {'vs ref':>9}")
    lines = [head, "-" * len(head)]
    for r in rows:
        ref = r["rel_err_ref"]
        lines.append(
            f"{r['scene']:<28} {('* ' if r['default'] else '  ') + r['strategy']:<34} "
            f"{r['ratio_median']:>6.2f} [{r['ratio_min']:.2f}-{r['ratio_max']:.2f}]{'':>4} "
            f"{r['time_median_s']:>7.2f} {r['mem_ratio_raw']:>7.2f} {r['rel_err_truth']:>12.2e} "
            f"{(f'{ref:.1e}' if math.isfinite(ref) else '-'):>9}")
    return "\n".join(lines)


def verdicts(rows: list[dict], scaling: list[dict]) -> list[tuple[str, bool, str]]:
    out = []
    # The headline scene: the largest noisy pair (a real photo's case).
    big = max((r["size_mp"] for r in rows if r["kind"] == "pair"), default=None)
    rows = [r for r in rows if r["kind"] != "pair" or (r["size_mp"] == big and r["noise"] == "iso")]
    for r in rows:
        if r["kind"] == "pair" and r["size_mp"] == big and r["strategy"] == "solve":
            out.append((f"solve pair {big:g} MP: time <= {TARGET_PAIR_RATIO} x floor",
                        r["ratio_median"] <= TARGET_PAIR_RATIO,
                        f"median {r['ratio_median']:.2f} (min {r['ratio_min']:.2f}, max {r['ratio_max']:.2f})"))
            out.append((f"solve pair {big:g} MP: peak memory <= {TARGET_MEMORY_RATIO} x raw buffers",
                        r["mem_ratio_raw"] <= TARGET_MEMORY_RATIO,
                        f"{r['peak_rss_mib']:.0f} MiB = {r['mem_ratio_raw']:.2f} x {r['raw_buffers_mib']:.0f} MiB"))
            if math.isfinite(r["rel_err_ref"]):
                out.append((f"solve pair {big:g} MP: same Omega as the float demosaic to "
                            f"{TARGET_DEMOSAIC_AGREEMENT:g}", r["rel_err_ref"] <= TARGET_DEMOSAIC_AGREEMENT,
                            f"|dO/O| = {r['rel_err_ref']:.1e}"))
        if r["kind"] == "pair" and r["size_mp"] == big and r["strategy"] == "solve --bootstrap 0":
            out.append((f"solve --bootstrap 0 pair {big:g} MP (pixel pipeline): <= {TARGET_PAIR_RATIO} x floor",
                        r["ratio_median"] <= TARGET_PAIR_RATIO,
                        f"median {r['ratio_median']:.2f} (min {r['ratio_min']:.2f}, max {r['ratio_max']:.2f})"))
    big_s = max((r["size_mp"] for r in rows if r["kind"] == "single"), default=None)
    for r in rows:
        if r["kind"] == "single" and r["size_mp"] == big_s and r["strategy"] == "solve-auto":
            out.append((f"solve-auto single {big_s:g} MP: time <= {TARGET_SINGLE_RATIO} x floor",
                        r["ratio_median"] <= TARGET_SINGLE_RATIO,
                        f"median {r['ratio_median']:.2f} (min {r['ratio_min']:.2f}, max {r['ratio_max']:.2f})"))
    for r in rows:
        if r["kind"] == "real":
            out.append((f"solve on {r['scene']} ({r['size_mp']:g} MP): time <= {TARGET_PAIR_RATIO} x floor",
                        r["ratio_median"] <= TARGET_PAIR_RATIO,
                        f"median {r['ratio_median']:.2f} (min {r['ratio_min']:.2f}, max {r['ratio_max']:.2f})"))
    sc = sorted((r for r in scaling if r["strategy"] == "solve --bootstrap 0"), key=lambda r: r["size_mp"])
    if len(sc) >= 3:
        import numpy as np

        x = np.array([r["size_mp"] for r in sc])
        y = np.array([r["time_median_s"] - r["floor_median_s"] for r in sc])
        slope, icpt = np.polyfit(x, y, 1)
        resid = float(np.max(np.abs(y - (slope * x + icpt))))
        out.append(("cost above the floor grows linearly with pixels", resid < 0.1 + 0.1 * float(y.max()),
                    f"{1e3 * slope:.1f} ms/MP + {1e3 * icpt:.0f} ms, max residual {1e3 * resid:.0f} ms"))
    return out


def main(argv=None) -> int:
    global RESULTS
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small scenes and 2 rounds (debugging)")
    ap.add_argument("--rounds", type=int, default=None, help="runs per strategy (default 5, quick 2)")
    ap.add_argument("--no-scaling", action="store_true", help="skip the time-vs-megapixels sweep")
    ap.add_argument("--no-single", action="store_true", help="skip the single-frame segmentation scenes")
    ap.add_argument("--headline", action="store_true",
                    help="re-measure only the 24 MP noisy pair and single frame, the real files and the "
                         "sweep; other "
                         "scenes' rows of the last pipeline.csv are kept")
    ap.add_argument("--replot", action="store_true",
                    help="only redraw the plots and reprint the table from the CSVs of the last run")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        name, scene_dir, *rest = args.worker
        worker_main(name, scene_dir, rest[0] if rest else None)
        return 0
    from sunshade.app.plan import SEGMENT_ERROR_BOUND

    if args.replot:
        rows = read_csv(RESULTS / "pipeline.csv")
        scaling = read_csv(RESULTS / "pipeline_scaling.csv") if (RESULTS / "pipeline_scaling.csv").is_file() \
            else []
        report(rows, scaling, SEGMENT_ERROR_BOUND, replot=True)
        return 0
    if args.quick:
        # A debugging run must not overwrite the committed results.
        RESULTS = CACHE / "quick-results"
        print(f"bench_pipeline --quick: results go to {RESULTS}", file=sys.stderr)
    rounds = args.rounds or (2 if args.quick else 5)
    if args.quick:
        pairs = [(1200, 800, "iso"), (1200, 800, "none")]
        singles = [(1200, 800, "iso")]
        sweep = [(600, 400), (1200, 800), (2400, 1600)]
    else:
        pairs = [(6000, 4000, "iso"), (6000, 4000, "none"), (3000, 2000, "low"), (3000, 2000, "iso")]
        singles = [(6000, 4000, "iso"), (3000, 2000, "low")]
        sweep = [(1224, 816), (2100, 1400), (3000, 2000), (4242, 2828), (6000, 4000), (8484, 5656)]
    if args.headline:
        pairs, singles = [(6000, 4000, "iso")], [(6000, 4000, "iso")]
    import importlib.util

    # find_spec, not an import: the driver must stay small (see scene()).
    have_segment = importlib.util.find_spec("sunshade.app.auto") is not None and not args.no_single
    rows: list[dict] = []
    print(f"bench_pipeline: {rounds} rounds; every run is timed next to a floor run", file=sys.stderr)
    for w, h, noise in pairs:
        d = scene("pair", w, h, noise)
        print(f"  pair {d.name}", file=sys.stderr)
        rows += measure_scene(d, pair_strategies(d), rounds, log=lambda m: print(m, file=sys.stderr))
    if have_segment:
        for w, h, noise in singles:
            d = scene("single", w, h, noise)
            print(f"  single {d.name}", file=sys.stderr)
            rows += measure_scene(d, single_strategies(d), rounds,
                                  log=lambda m: print(m, file=sys.stderr))
    samples = ROOT.parent / "shared" / "samples"
    for f in sorted(samples.glob("*.dng")) if samples.is_dir() and not args.quick else ():
        print(f"  real {f.name}", file=sys.stderr)
        try:
            rows += measure_real(f, rounds)
        except RuntimeError as exc:
            print(f"    failed: {exc}", file=sys.stderr)
    RESULTS.mkdir(parents=True, exist_ok=True)
    if args.headline and (RESULTS / "pipeline.csv").is_file():
        fresh = {r["scene"] for r in rows}
        rows = [r for r in read_csv(RESULTS / "pipeline.csv") if r["scene"] not in fresh] + rows
        order = {"pair": 0, "single": 1, "real": 2}
        rows.sort(key=lambda r: order.get(r["kind"], 3))
    write_csv(RESULTS / "pipeline.csv", rows)
    scaling: list[dict] = []
    if not args.no_scaling:
        for w, h in sweep:
            d = scene("pair", w, h, "iso")
            print(f"  scaling {d.name}", file=sys.stderr)
            files = scene_files(d)
            solve = [SUNSHADE, "solve", *files, "--json"]
            scaling += measure_scene(d, [Strategy("solve", solve, kind="cli", default=True),
                                         Strategy("solve --bootstrap 0", solve + ["--bootstrap", "0"],
                                                  kind="cli")],
                                     max(3, rounds - 2), log=lambda m: None)
        write_csv(RESULTS / "pipeline_scaling.csv", scaling)
    report(rows, scaling, SEGMENT_ERROR_BOUND)
    return 0


def report(rows, scaling, bound, *, replot=False):
    """Plots, the table, the segmentation choice and the PASS/FAIL lines of the targets."""
    if scaling:
        plot_scaling(scaling, RESULTS / "scaling.png")
    plot_pareto(rows, RESULTS / "pareto.png")
    print(fmt_table(rows))
    chosen = choose_segment_scale(rows, bound)
    if chosen is not None:
        from sunshade.app.plan import recommended_segment_scale

        defaults = ", ".join(f"{r['size_mp']:g} MP: {recommended_segment_scale(*_frame_size(r['scene']))}"
                             for r in rows if r["kind"] == "single" and r["strategy"] == "solve-auto")
        print(f"\nsegmentation: coarsest scale with |dO/O| <= {bound:g} against the truth on every "
              f"single scene here: {chosen}; planner defaults {defaults}, chosen on the error a coarser "
              "cell adds over five scenes per size (bench_segment_seeds.py: one scene cannot tell the "
              "grid's error from its own texture's)")
    print("\ntargets:")
    results = verdicts(rows, scaling)
    for what, ok, detail in results:
        print(f"  [{'PASS' if ok else 'FAIL'}] {what}: {detail}")
    print(f"  {sum(ok for _, ok, _ in results)} of {len(results)} targets met")
    print(f"\n{'redrew' if replot else 'wrote'} {RESULTS / 'pipeline.csv'}, {RESULTS / 'pareto.png'}"
          + (f", {RESULTS / 'pipeline_scaling.csv'}, {RESULTS / 'scaling.png'}" if scaling else ""))


if __name__ == "__main__":
    sys.exit(main())
