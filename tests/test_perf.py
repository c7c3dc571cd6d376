"""The planner, start-up imports, and numerical stress tests of the pipeline's own arithmetic.

No test here times anything: speed is measured by ``make bench``
(benchmarks/bench_pipeline.py).  These tests check *what* runs — the plan
for each kind of input, and that the heavy modules the plan skips are really
not imported (a subprocess and its ``sys.modules``) — and that the fast
integer-domain statistics are exact where the arithmetic could go wrong:
dark shadows a few DN above black, near-saturated regions, sums that
overflow 16/32-bit or float32, k → 1 and k ≫ 1, float32 EXR input.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sunshade.app.config import Settings
from sunshade.app.plan import HEAVY_MODULES, make_plan
from sunshade.errors import RegionError, UsageError
from sunshade.image.blocks import raw_rejection

ROOT = Path(__file__).resolve().parent.parent

# A plausible camera→XYZ matrix (Canon 5D Mark II-like, daylight); only its Y row matters here.
M = np.array([[0.62, 0.21, 0.12], [0.28, 0.85, -0.13], [0.01, -0.12, 1.08]])
Y_ROW = M[1]


def raw_image(mosaic, *, black=1024.0, white=16383.0, pattern=((0, 1), (1, 2)), name="x.dng"):
    """A decoded RAW :class:`Image` around a given mosaic."""
    from sunshade.image.exposure import Exposure
    from sunshade.io.decode import Image

    pat = np.asarray(pattern, dtype=np.int8)
    p = pat.shape[0]
    h, w = mosaic.shape
    blk = np.broadcast_to(np.asarray(black, dtype=np.float64), pat.shape).copy()
    return Image(path=Path(name), kind="raw", format="dng", width=w, height=h, unit=p,
                 camera_to_xyz=M.copy(), matrix_source="test", exposure=Exposure(1 / 100, 8.0, 100.0),
                 mosaic=mosaic, pattern=pat, black=blk, white=float(white))


def reference_stats(img, *, clip_threshold=0.98, mask=None, block=None):
    """Independent float64 reference: per-sample Y of every usable superpixel, its mean and block sums."""
    from sunshade.image.regions import block_size_for

    p = img.unit
    hs, ws = img.height // p, img.width // p
    sub = img.mosaic[:hs * p, :ws * p].astype(np.int64)
    rgb = np.zeros((hs, ws, 3))
    counts = np.bincount(img.pattern.ravel(), minlength=3)
    rejected = np.zeros((hs, ws), dtype=bool)
    for i in range(p):
        for j in range(p):
            site = sub[i::p, j::p]
            b = img.black[i, j]
            rejected |= site >= b + clip_threshold * (img.white - b)
            if b > 0:
                rejected |= site == 0
            rgb[..., img.pattern[i, j]] += (site - b) / counts[img.pattern[i, j]]
    used = ~rejected if mask is None else (~rejected & mask)
    y = rgb @ Y_ROW
    b = block or block_size_for((hs, ws))
    rows, cols = np.nonzero(used)
    bid = (rows // b) * (-(-ws // b)) + cols // b
    sums = np.bincount(bid, weights=y[used])
    cnt = np.bincount(bid)
    keep = cnt > 0
    return {"mean": float(y[used].mean()), "mean_rgb": rgb[used].mean(axis=0), "n_used": int(used.sum()),
            "block_sums": sums[keep], "block_counts": cnt[keep].astype(float)}


# --------------------------------------------------------------------------- the plan, per input kind


def _plan(inputs, requested=(), **settings):
    return make_plan(inputs, Settings(**settings), requested=requested)


def test_plan_raw_pair():
    p = _plan(["lit.dng", "shadow.dng"], requested={"json"})
    assert p.mode == "pair"
    assert p.runs("decode-raw") and p.runs("regions") and p.runs("bootstrap") and p.runs("report")
    for skipped in ("decode-rgb", "demosaic", "transfer-function", "colourspace", "segmentation",
                    "sky-model", "colour", "plot", "timing"):
        assert p.runs(skipped) is False, skipped
    assert "whole frame" in p.stage("regions").reason
    assert p.runs("solar-position") is None  # depends on the files' EXIF time and GPS
    assert {"OpenImageIO", "colour", "matplotlib", "scipy", "skimage"} <= p.modules_skipped
    assert "rawpy" in p.modules_needed
    # DNG tags come from the built-in TIFF reader; exifread only for other RAW containers.
    assert "exifread" in p.modules_skipped and "tifftags" in p.stage("decode-raw").reason
    assert "exifread" in _plan(["lit.cr3", "shadow.cr3"]).modules_needed
    assert p.as_dict()["stages"][0]["name"] == "decode-raw"


def test_plan_raw_with_rois_touches_only_the_rois():
    p = _plan(["frame.dng"], lit_roi=(0, 0, 100, 80), shadow_roi=(200, 0, 100, 80), sun_zenith_deg=30.0)
    assert p.mode == "single-roi"
    assert p.runs("segmentation") is False
    reason = p.stage("regions").reason
    assert "only the ROI pixels" in reason and "0,0,100,80" in reason and "200,0,100,80" in reason
    # A sun position given: no solar-position library.
    assert p.runs("solar-position") is False and "pvlib" in p.modules_skipped


def test_plan_single_raw_auto_segments_on_the_default_grid():
    p = _plan(["frame.dng"])
    assert p.mode == "single-auto" and p.runs("segmentation")
    # Before the header is read the frame size is unknown: the grid is chosen per frame.
    assert p.segment_scale is None and "coarsest grid" in p.stage("segmentation").reason
    assert _plan(["frame.dng"], segment_scale=2).segment_scale == 2
    # The segmentation is numpy only: scipy and scikit-image cost more to import than it takes.
    assert {"scipy", "skimage"} <= p.modules_skipped
    assert p.runs("demosaic") is False


def test_recommended_segment_scale_keeps_enough_cells():
    from sunshade.app.plan import SEGMENT_MIN_CELLS, recommended_segment_scale

    assert [recommended_segment_scale(w, h) for w, h in ((640, 480), (3000, 2000), (6000, 4000),
                                                          (12000, 8000), (24000, 16000))] == [1, 2, 4, 8, 8]
    for w, h in ((3000, 2000), (6000, 4000), (4000, 3000)):
        s = recommended_segment_scale(w, h)
        assert (w // 2) * (h // 2) / s**2 >= SEGMENT_MIN_CELLS
    assert recommended_segment_scale(3000, 2000, unit=1) == 4  # RGB: one pixel per sample


def test_plan_exr_is_linear_and_needs_no_rawpy():
    p = _plan(["lit.exr", "shadow.exr"])
    assert p.runs("decode-rgb") and not p.runs("decode-raw")
    assert p.runs("transfer-function") is False and p.runs("colourspace") is False
    assert {"rawpy", "exifread", "colour"} <= p.modules_skipped
    # A named colourspace needs colour-science.
    q = _plan(["lit.exr", "shadow.exr"], colourspace="ACEScg")
    assert q.runs("colourspace") and "colour" in q.modules_needed


def test_plan_jpeg_is_linearised():
    p = _plan(["lit.jpg", "shadow.jpg"])
    assert p.runs("transfer-function")
    assert "approximate" in p.stage("transfer-function").reason
    assert "rawpy" in p.modules_skipped


@pytest.mark.parametrize("product, stage, module", [
    ("colour", "colour", "colour"), ("plot", "plot", "matplotlib"), ("time", "timing", None),
    ("demosaic", "demosaic", None)])
def test_plan_products_switch_their_stage_on(product, stage, module):
    off = _plan(["lit.dng", "shadow.dng"])
    on = _plan(["lit.dng", "shadow.dng"], requested={product})
    assert off.runs(stage) is False and on.runs(stage) is True
    if module:
        assert module in off.modules_skipped and module in on.modules_needed


def test_plan_colour_setting_counts_as_requested():
    assert _plan(["lit.dng", "shadow.dng"], colour=True).runs("colour")


def test_plan_rejects_bad_requests():
    with pytest.raises(UsageError):
        _plan(["a.dng", "b.dng", "c.dng"])
    with pytest.raises(UsageError):
        _plan(["a.dng"], requested={"hologram"})


def test_plan_metadata_decides_the_solar_position():
    with_gps = {"datetime_original": "2024:06:21 12:00:00", "gps_latitude_deg": 37.4,
                "gps_longitude_deg": -122.2}
    assert make_plan(["a.dng", "b.dng"], metadata=with_gps).runs("solar-position") is True
    assert make_plan(["a.dng", "b.dng"], metadata={}).runs("solar-position") is False


def test_unexpected_modules_reports_a_violation():
    p = _plan(["lit.dng", "shadow.dng"])
    assert p.unexpected_modules(["numpy", "rawpy"]) == []
    assert p.unexpected_modules(["numpy", "rawpy", "exifread"]) == ["exifread"]
    assert _plan(["lit.cr3", "shadow.cr3"]).unexpected_modules(["numpy", "rawpy", "exifread"]) == []
    assert p.unexpected_modules(["numpy", "colour.models", "matplotlib.pyplot"]) == ["colour", "matplotlib"]


# --------------------------------------------------------------------------- the plan, followed

_RUNNER = ("import json, sys\n"
           "from sunshade.cli import run\n"
           "code = run(sys.argv[1:])\n"
           "sys.stdout.flush()\n"
           "print('@@MODULES@@' + json.dumps(sorted({m.split('.')[0] for m in sys.modules})), "
           "file=sys.stderr)\n"
           "sys.exit(code)\n")


def run_cli(*argv, timeout=120):
    """Run ``sunshade`` in a fresh interpreter: (exit code, stdout, stderr, top-level modules)."""
    env = dict(os.environ)  # OPENBLAS_* and the rest as they are
    r = subprocess.run([sys.executable, "-c", _RUNNER, *map(str, argv)], capture_output=True, text=True,
                       cwd=str(ROOT), env=env, timeout=timeout)
    marker = r.stderr.rfind("@@MODULES@@")
    assert marker >= 0, r.stderr[-2000:]
    mods = set(json.loads(r.stderr[marker + len("@@MODULES@@"):].strip()))
    return r.returncode, r.stdout, r.stderr[:marker], mods


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("perf")
    synthetic.make_pair(out / "pair", formats="dng,exr,jpeg", noise="low", seed=3, size=(256, 192))
    synthetic.make_single(out / "single", noise="low", seed=3, size=(320, 240))
    return out


@pytest.mark.parametrize("case", ["raw-pair", "raw-rois", "exr-pair", "jpeg-pair", "raw-pair-timing"])
def test_run_follows_the_plan(scenes, case):
    pair = scenes / "pair"
    argv = {
        "raw-pair": ["solve", pair / "lit.dng", pair / "shadow.dng", "--json"],
        "raw-rois": ["solve", pair / "lit.dng", "--lit-roi", "0,0,128,96", "--shadow-roi", "128,96,128,96",
                     "--sun-zenith", "20", "--json"],
        "exr-pair": ["solve", pair / "lit.exr", pair / "shadow.exr", "--json", "--sun-zenith", "0"],
        "jpeg-pair": ["solve", pair / "lit.jpg", pair / "shadow.jpg", "--json", "--sun-zenith", "0"],
        "raw-pair-timing": ["solve", pair / "lit.dng", pair / "shadow.dng", "--timing",
                            "--sun-zenith", "0"],
    }[case]
    code, out, err, mods = run_cli(*argv)
    assert code == 0, err
    from sunshade.app.config import merge_settings

    flags = {"sun_zenith": 20.0 if case == "raw-rois" else (0.0 if "--sun-zenith" in argv else None)}
    if case == "raw-rois":
        flags.update(lit_roi="0,0,128,96", shadow_roi="128,96,128,96")
    st = merge_settings(flags=flags)
    requested = {"json"} if "--json" in argv else {"table", "time"}
    plan = make_plan([a for a in argv[1:3] if str(a).endswith((".dng", ".exr", ".jpg"))], st,
                     requested=requested)
    assert plan.unexpected_modules(mods) == [], (plan.explain(), sorted(mods & set(HEAVY_MODULES)))
    # The plan is not vacuous: what it says is skipped includes the expensive libraries
    # (a JPEG's sRGB decoding is numpy's, so colour-science and matplotlib stay out).
    assert {"skimage", "matplotlib", "colour"} <= plan.modules_skipped
    assert "colour" not in mods and "matplotlib" not in mods
    if case.startswith("raw"):
        assert "OpenImageIO" not in mods and "colour" not in mods
    if case == "exr-pair":
        assert "rawpy" not in mods and "colour" not in mods
    if case == "raw-rois":
        assert "pvlib" not in mods
    if case == "raw-pair-timing":
        assert "plan check: ok" in err and "peak RSS" in err


def test_single_auto_follows_the_plan(scenes):
    pytest.importorskip("sunshade.app.auto")
    code, out, err, mods = run_cli("solve", scenes / "single" / "frame.dng", "--json", "--sun-zenith", "0")
    assert code == 0, err
    plan = make_plan([scenes / "single" / "frame.dng"], Settings(), requested={"json"})
    assert plan.runs("segmentation")
    assert plan.unexpected_modules(mods) == []
    assert not mods & {"matplotlib", "colour", "scipy", "skimage", "OpenImageIO"}, sorted(mods)


def test_explain_prints_the_plan_and_reads_no_pixels(scenes):
    code, out, err, mods = run_cli("solve", scenes / "pair" / "lit.dng", scenes / "pair" / "shadow.dng",
                                   "--explain")
    assert code == 0, err
    assert out.startswith("plan: pair, 2 input(s)")
    for name in ("decode-raw", "demosaic", "regions", "bootstrap", "not imported:"):
        assert name in out
    assert "skip  demosaic" in out
    assert "rawpy" not in mods  # a dry run: nothing decoded


@pytest.mark.parametrize("argv", [["--help"], ["lab"], ["solve", "--help"]])
def test_start_up_imports_no_heavy_module(argv):
    code, out, err, mods = run_cli(*argv)
    assert code == 0, err
    heavy = {"rawpy", "OpenImageIO", "colour", "skimage", "matplotlib"}
    assert not (mods & heavy), sorted(mods & heavy)


# --------------------------------------------------------------------------- exactness of the fast path


@pytest.mark.parametrize("pattern", [((0, 1), (1, 2)), ((1, 2), (0, 1)),
                                     ((1, 1, 0, 1, 1, 2), (1, 1, 2, 1, 1, 0), (2, 0, 1, 0, 2, 1),
                                      (1, 1, 2, 1, 1, 0), (1, 1, 0, 1, 1, 2), (0, 2, 1, 2, 0, 1))])
@pytest.mark.parametrize("defect", ["none", "clipped", "floor", "mask"])
def test_integer_statistics_equal_the_float64_reference(pattern, defect):
    """Bound: 1e-12 relative for the mean, the RGB means and every bootstrap block sum."""
    from sunshade.image.regions import measure

    rng = np.random.default_rng(7)
    p = len(pattern)
    h, w = 60 * p, 90 * p
    mos = (1024 + rng.gamma(2.0, 900.0, size=(h, w))).astype(np.uint16)
    mask = None
    if defect == "clipped":
        mos[:p, :5 * p] = 16383  # under 2 % of the samples
    elif defect == "floor":
        mos[10 * p:12 * p, 20 * p:40 * p] = 0
    elif defect == "mask":
        mask = rng.random((h // p, w // p)) < 0.3
    img = raw_image(mos, pattern=pattern)
    got = measure(img, name="lit", mask=mask)
    ref = reference_stats(img, mask=mask)
    assert got.n_used == ref["n_used"]
    assert got.mean_value == pytest.approx(ref["mean"], rel=1e-12)
    assert np.allclose(got.mean_rgb, ref["mean_rgb"], rtol=1e-12, atol=0)
    assert np.array_equal(got.block_counts, ref["block_counts"])
    assert np.allclose(got.block_sums, ref["block_sums"], rtol=1e-12, atol=1e-9)


def test_roi_statistics_ignore_everything_outside_the_roi():
    from sunshade.image.regions import measure

    mos = np.zeros((200, 300), dtype=np.uint16)  # floor everywhere ...
    mos[40:120, 60:200] = 3000  # ... but a clean patch
    mos[0:40, :] = 16383  # and clipped rows outside it
    r = measure(raw_image(mos), name="lit", roi=(60, 40, 140, 80))
    assert r.excluded == {"clipped": 0, "floor": 0, "nonfinite": 0}
    assert r.mean_value == pytest.approx((3000 - 1024) * Y_ROW.sum(), rel=1e-12)


# --------------------------------------------------------------------------- numerical stress


def test_dark_shadow_a_few_dn_above_black_is_unbiased():
    """Signal 2 DN above black 2048, read noise 3 DN: a third of the raw values fall below black.

    Bound: the mean is within 5 standard errors of 2 DN (negative values kept), while
    clipping at black would bias it by E[max(X, 0)] − μ = 0.45 DN (checked to 0.02 DN).
    """
    from sunshade.image.regions import measure

    rng = np.random.default_rng(11)
    h, w = 1000, 1000
    signal, sigma, black = 2.0, 3.0, 2048.0
    mos = np.rint(black + signal + sigma * rng.standard_normal((h, w))).astype(np.uint16)
    r = measure(raw_image(mos, black=black), name="shadow")
    assert r.excluded["floor"] == 0 and r.n_used == (h // 2) * (w // 2)
    # Superpixel RGB means: per-channel site means minus black.
    se = sigma / math.sqrt(h * w / 4)
    for c in (0, 2):
        assert abs(r.mean_rgb[c] - signal) < 5 * se
    assert abs(r.mean_rgb[1] - signal) < 5 * se / math.sqrt(2)
    assert r.mean_value == pytest.approx(signal * Y_ROW.sum(), abs=5 * se * np.abs(Y_ROW).sum())
    clipped_at_black = float(np.maximum(mos.astype(np.float64) - black, 0).mean())
    z = signal / sigma
    bias = signal * 0.5 * (1 + math.erf(z / math.sqrt(2))) + sigma * math.exp(-z * z / 2) / math.sqrt(
        2 * math.pi) - signal
    assert clipped_at_black - signal == pytest.approx(bias, abs=0.02)  # what a clip at 0 would do
    assert bias > 50 * se
    # Exactness of the black subtraction against integer arithmetic.
    exact = (mos[0::2, 0::2].astype(np.int64).sum() / mos[0::2, 0::2].size) - black
    assert r.mean_rgb[0] == pytest.approx(exact, rel=1e-12)


def test_negative_mean_is_kept_not_clipped():
    from sunshade.image.regions import measure

    mos = np.full((64, 64), 1020, dtype=np.uint16)  # 4 DN below black 1024
    r = measure(raw_image(mos), name="shadow")
    assert r.mean_rgb == pytest.approx((-4.0, -4.0, -4.0), rel=1e-12)


def test_near_saturated_region_counts_its_clipped_samples():
    """Sites at 97.9 % of the range are used, at 98 % are clipped; > 2 % clipped fails."""
    from sunshade.image.regions import measure

    black, white = 512.0, 16383.0
    thr = black + 0.98 * (white - black)
    mos = np.full((100, 100), math.ceil(thr) - 1, dtype=np.uint16)
    mos[0, 0:20:2] = math.ceil(thr)  # 10 R sites at the threshold: 10 of 2500 samples
    r = measure(raw_image(mos, black=black, white=white), name="lit")
    assert r.excluded["clipped"] == 10 and r.n_used == 2500 - 10
    assert r.mean_rgb[0] == pytest.approx(math.ceil(thr) - 1 - black, rel=1e-12)
    mos[0:4, :] = 16383  # 100 of 2500 samples = 4 %
    with pytest.raises(RegionError, match="clipped"):
        measure(raw_image(mos, black=black, white=white), name="lit")


def test_sums_do_not_overflow_16_32_bit_or_float32():
    """36 M sites at 65534 DN: the frame's sum (2.4e12) overflows uint32 and float32's 24-bit
    mantissa; the statistics must be exact (bound 1e-15 relative)."""
    from sunshade.image.regions import measure

    mos = np.full((6000, 6000), 65534, dtype=np.uint16)
    img = raw_image(mos, black=0.0, white=65535.0)
    r = measure(img, name="lit", clip_threshold=1.0)
    assert r.n_used == 3000 * 3000 and r.excluded["clipped"] == 0
    assert r.mean_rgb == pytest.approx((65534.0,) * 3, rel=1e-15)
    assert np.allclose(r.block_sums / r.block_counts, 65534.0 * Y_ROW.sum(), rtol=1e-15)
    # A float32 running sum of the same values is off by 3e-5 (deterministic IEEE arithmetic):
    # the reason for the int64/float64 accumulation.
    f32 = np.cumsum(np.full(9_000_000, 65534.0, dtype=np.float32), dtype=np.float32)[-1]
    assert abs(float(f32) / 9e6 / 65534.0 - 1) > 1e-5


def _stats(name, mean, blocks=400, rel_noise=1e-3, seed=0):
    """RegionStats with a given mean luminance and per-block scatter."""
    from sunshade.image.exposure import Exposure
    from sunshade.image.regions import RegionStats

    rng = np.random.default_rng(seed)
    counts = np.full(blocks, 100.0)
    sums = mean * counts * (1 + rel_noise * rng.standard_normal(blocks))
    m = float(sums.sum() / counts.sum())
    return RegionStats(name=name, path=f"{name}.dng", roi=None, unit=2, n_total=40000, n_used=40000,
                       excluded={}, at_floor=0, mean_value=m, mean_rgb=(m, m, m),
                       exposure=Exposure(1.0, 1.0, 1.0), mean_luminance=m, mean_xyz=(m, m, m),
                       block_sums=sums, block_counts=counts, block_size=10)


def test_k_to_one_reports_an_absolute_interval_and_an_unresolved_sun():
    """k = 1 within noise: Ω's relative error is unbounded, so the answer is an absolute
    interval [0, hi] in sr with hi ≈ π (k_hi − 1) / ρ, and the sun is flagged unresolved."""
    from sunshade.app.sun import SunParams, infer
    from sunshade.physics.radiometry import sun_solid_angle

    lit, shadow = _stats("lit", 1000.0, seed=1), _stats("shadow", 1000.0, seed=2)
    res = infer(lit, shadow, SunParams(bootstrap=2000, seed=3))
    lo, hi = res.sun_solid_angle_ci_sr
    assert not res.resolved
    assert any("not resolved" in w or "no direct sun" in w for w in res.warnings)
    assert lo == 0.0 and 0 < hi < 1e-7  # absolute bound [sr]; the true sun is 6.8e-5
    k_hi = res.ratio_lit_shadow_ci[1]
    assert hi == pytest.approx(max(float(sun_solid_angle(300000.0, k_hi, 0.0, 1.0)), 0.0), rel=1e-9)


def test_k_very_large_tiny_sky_is_stable():
    """k = 1e4 (a shadow lit by a tiny sky): Ω = (k − 1) π / ρ to 1e-12, interval finite."""
    from sunshade.app.sun import SunParams, infer
    from sunshade.image.regions import measure

    black = 1024
    lit = raw_image(np.full((400, 400), black + 12000, dtype=np.uint16), white=65535.0)
    shadow = raw_image(np.full((400, 400), black, dtype=np.uint16), white=65535.0)
    shadow.mosaic[::2, ::2] += 3  # 1.2 DN of luminance-weighted signal: k ~ 1e4
    ls, ss = measure(lit, name="lit"), measure(shadow, name="shadow")
    res = infer(ls, ss, SunParams(bootstrap=200))
    k = ls.mean_value / ss.mean_value
    assert k > 5e3
    assert res.ratio_lit_shadow == pytest.approx(k, rel=1e-12)
    assert res.sun_solid_angle_sr == pytest.approx((k - 1) * math.pi / 300000.0, rel=1e-12)
    assert all(math.isfinite(v) for v in res.sun_solid_angle_ci_sr)


def test_float32_exr_input_accumulates_in_float64(tmp_path):
    """float32 EXR values of 1e33: a float32 sum over the frame overflows to inf; the region
    mean must equal the float64 mean of the file's values (bound 1e-12 relative)."""
    pytest.importorskip("OpenImageIO")
    from sunshade.image.regions import measure
    from sunshade.io.decode import read_image
    from sunshade.synthetic import writers

    rng = np.random.default_rng(5)
    rgb = (1e33 * (1 + rng.random((600, 800, 3)))).astype(np.float32)
    path = writers.write_exr(tmp_path / "big.exr", rgb)
    img = read_image(path)
    assert img.rgb.dtype == np.float32
    with np.errstate(over="ignore"):
        assert not np.isfinite(img.rgb[..., 1].sum(dtype=np.float32))
    r = measure(img, name="lit")
    data = img.rgb.astype(np.float64)
    assert r.mean_rgb == pytest.approx(tuple(data.reshape(-1, 3).mean(axis=0)), rel=1e-12)
    assert r.mean_value == pytest.approx(float((data @ img.camera_to_xyz[1]).mean()), rel=1e-12)
    assert np.isfinite(r.block_sums).all()


def test_decoded_mosaic_is_read_in_place(scenes):
    """No copy of raw_image_visible: the mosaic is LibRaw's buffer, kept alive by its base."""
    import gc

    from sunshade.io.decode import read_image

    img = read_image(scenes / "pair" / "lit.dng")
    assert not img.mosaic.flags.owndata
    before = int(img.mosaic.sum(dtype=np.int64))
    gc.collect()
    assert int(img.mosaic.sum(dtype=np.int64)) == before
    img.release()
    assert img.mosaic is None


@pytest.mark.parametrize("p", [2, 6])
@pytest.mark.parametrize("b", [1, 3, 4, 16, 17, 150])
def test_site_block_sums_are_exact_near_full_scale(p, b):
    """The BLAS product that sums the interleaved sites is exact, in float32 (b <= 16) and float64."""
    from sunshade.image.blocks import site_block_sums

    rng = np.random.default_rng(b * 10 + p)
    m = rng.integers(60000, 65536, size=(p * 37 + 1, p * 53 + 3)).astype(np.uint16)
    hs, ws = m.shape[0] // p, m.shape[1] // p
    ref = np.zeros((-(-hs // b), -(-ws // b), p, p), dtype=np.int64)
    for i in range(p):
        for j in range(p):
            site = m[i::p, j::p][:hs, :ws].astype(np.int64)
            for bi in range(ref.shape[0]):
                for bj in range(ref.shape[1]):
                    ref[bi, bj, i, j] = site[bi * b:(bi + 1) * b, bj * b:(bj + 1) * b].sum()
    out = site_block_sums(m, p, b)
    assert out.dtype == np.int64
    np.testing.assert_array_equal(out, ref)


def test_percentile_by_partition_equals_numpy_bit_for_bit():
    """sun._percentile replaces np.percentile (whose np.unique imports numpy.ma) exactly."""
    from sunshade.app.sun import _percentile

    rng = np.random.default_rng(0)
    for n in [*range(1, 40), 1999, 2000, 2001]:
        a = rng.standard_normal(n) * rng.uniform(0.1, 1e5)
        for q in ((2.5, 97.5), (0.0, 100.0), (50.0,), (0.5, 99.5)):
            np.testing.assert_array_equal(_percentile(a, q), np.percentile(a, q))
    assert np.isnan(_percentile(np.array([1.0, np.nan]), (2.5, 97.5))).all()


def test_student_t_quantile_equals_scipy():
    """segment.student_t_quantile (stdlib) against scipy.special.stdtrit: 1e-12 relative."""
    special = pytest.importorskip("scipy.special")
    from sunshade.image.segment.stats import student_t_quantile

    for df in [*range(1, 40), 99, 100, 399, 400, 1001]:
        for q in (0.6, 0.9, 0.95, 0.975, 0.995, 0.9995, 0.025):
            assert student_t_quantile(q, df) == pytest.approx(float(special.stdtrit(df, q)), rel=1e-12)
    assert student_t_quantile(0.5, 7) == 0.0
    with pytest.raises(ValueError):
        student_t_quantile(1.0, 3)


@pytest.mark.parametrize("with_mask", [False, True])
def test_black_level_zero_counts_zeros_without_masks(with_mask):
    """A black level of 0 (GoPro): zeros are kept and counted; the count-only path gives the
    same statistics and at-floor count as the per-sample masks."""
    from sunshade.image.regions import measure

    rng = np.random.default_rng(11)
    mos = rng.poisson(3.0, size=(400, 600)).astype(np.uint16)  # many zeros, nothing clipped
    img = raw_image(mos, black=0.0, white=4095.0)
    mask = (rng.random((200, 300)) > 0.3) if with_mask else None
    r = measure(img, name="shadow", mask=mask)
    clipped, floor, at_floor = raw_rejection(img, mos, 0.98)
    inside = np.ones((200, 300), dtype=bool) if mask is None else mask
    assert not clipped.any() and not floor.any()
    assert r.at_floor == int((at_floor & inside).sum()) > 0.01 * r.n_used
    assert r.n_used == int(inside.sum())
    assert any("reads 0 DN with a black level of 0" in w for w in r.warnings)
    ref = reference_stats(img, mask=mask)
    assert r.mean_value == pytest.approx(ref["mean"], rel=1e-12)


@pytest.mark.parametrize("black", [((1024, 1000), (1030, 0)), ((0, 0), (0, 0)), ((64, 64), (64, 64))])
def test_rejection_masks_equal_the_per_site_reference(black):
    """Chunked, threaded per-sample max/min masks == the per-site comparisons (any black per site)."""

    rng = np.random.default_rng(2)
    mos = rng.integers(0, 16384, size=(2400, 2200)).astype(np.uint16)  # > 4 M values: two threads
    mos[rng.random(mos.shape) < 0.01] = 0
    img = raw_image(mos, black=np.asarray(black, dtype=float), white=16383.0)
    got = raw_rejection(img, mos, 0.9)
    hs, ws = 1200, 1100
    ref = [np.zeros((hs, ws), dtype=bool) for _ in range(3)]
    for i in range(2):
        for j in range(2):
            site = mos[i::2, j::2]
            b = float(black[i][j])
            ref[0] |= site >= math.ceil(b + 0.9 * (16383 - b))
            ref[1 if b > 0 else 2] |= site == 0
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g, r)
