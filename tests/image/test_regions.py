"""sunshade.image.regions: region statistics in the integer domain, exact where the arithmetic
could go wrong.

Against an independent float64 reference: dark shadows a few DN above black, near-saturated
regions, sums that overflow 16/32-bit or float32, float32 EXR input, a black level of 0, and the
clipped fraction of cells judged per sample.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.errors import RegionError
from sunshade.image.blocks import raw_rejection
from tests.conftest import CAMERA_TO_XYZ, raw_image
from tests.image.conftest import scene_image

Y_ROW = CAMERA_TO_XYZ[1]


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


# -------------------------------------------------------------------------------- numerical stress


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


def test_clipped_fraction_is_of_samples_not_cells():
    """Sparse glints: a cell with one clipped sample is excluded whole, but the clipped
    fraction the refusal rule judges is of samples (0.4 % here, under the 2 % limit)."""
    from sunshade.image.regions import measure_samples
    from sunshade.image.samples import cell_samples

    img, _ = scene_image(3, occluder="blob", size=(640, 480))
    mos = img.mosaic.copy()
    rng = np.random.default_rng(1)
    rows, cols = rng.integers(0, 240, 300) * 2, rng.integers(0, 320, 300) * 2
    mos[rows, cols] = int(img.white)  # one R site in ~0.4 % of the samples
    img.mosaic = mos
    cells = cell_samples(img, 4)
    assert cells.clipped.mean() > 0.02  # as a fraction of cells it would be refused
    r = measure_samples(img, cells, name="lit", max_clipped_fraction=0.02)
    n_clip = cells.count("clipped", np.ones(cells.shape, dtype=bool))
    assert n_clip == len(set(zip(rows.tolist(), cols.tolist())))
    assert r.n_used == int((~cells.clipped).sum())


@pytest.mark.parametrize("density", [0.0, 1e-3, 0.5])
@pytest.mark.parametrize("cell", [1, 2, 3])
def test_cell_counts_are_the_samples_flagged_in_each_whole_cell(density, cell):
    """Sparse masks are counted from their True samples, dense ones by strided slices: both
    give each whole cell's count (the last partial row and column of cells left out)."""
    from sunshade.image.samples import _cell_count

    rng = np.random.default_rng(7)
    m = rng.random((101, 153)) < density
    m[0, 0] = m[5, 7] = True  # at least two, in known cells
    h, w = 101 // cell, 153 // cell
    want = np.array([[m[i * cell:(i + 1) * cell, j * cell:(j + 1) * cell].sum() for j in range(w)]
                     for i in range(h)])
    got = _cell_count(m, cell)
    assert got.dtype == np.int32 and got.shape == (h, w)
    assert np.array_equal(got, want)
