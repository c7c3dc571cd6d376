"""sunshade.image.ndi against the scipy / scikit-image functions it replaces.

Every primitive is compared with the original on random and structured
inputs: exact equality for the boolean and integer results, 1e-12 for the
floats (in practice they are bit-identical).  No timings are asserted here;
machines are too noisy for that.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import ndimage as sndi
from skimage import filters as sfilters
from skimage import measure as smeasure
from skimage import morphology as smorph

from sunshade.image import ndi

RNG_SEED = 20240611


def _rng(*salt: int) -> np.random.Generator:
    return np.random.default_rng([RNG_SEED, *salt])


def _blobs(shape, seed, *, n=6, scale=0.15):
    """A few overlapping discs and a sine band: large components with holes and edges."""
    rng = _rng(seed)
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    m = np.zeros(shape, dtype=bool)
    for _ in range(n):
        cy, cx = rng.uniform(0, h), rng.uniform(0, w)
        r = rng.uniform(0.3, 1.0) * scale * max(h, w)
        m ^= (yy - cy) ** 2 + (xx - cx) ** 2 < r * r
    m |= np.sin(xx / (w / 7 + 1)) + np.cos(yy / (h / 5 + 1)) > 1.5
    return m


MASK_SHAPES = [(1, 1), (1, 17), (17, 1), (2, 40), (40, 3), (31, 29), (64, 80)]
DENSITIES = [0.05, 0.3, 0.5, 0.7, 0.95]


def _random_masks():
    for i, shape in enumerate(MASK_SHAPES):
        for j, p in enumerate(DENSITIES):
            yield _rng(i, j).random(shape) < p


# --------------------------------------------------------------------------- import

def test_import_loads_neither_scipy_nor_skimage():
    code = ("import sys, sunshade.image.ndi; "
            "bad = [m for m in sys.modules if m.startswith(('scipy', 'skimage'))]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_source_has_no_import_of_scipy_or_skimage_even_lazily():
    import ast
    import inspect

    tree = ast.parse(inspect.getsource(ndi))
    imported = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            imported.append(node.module or "")
        elif isinstance(node, ast.Name) and node.id in ("__import__", "importlib"):
            imported.append(node.id)
    assert sorted(set(imported)) == ["__future__", "numpy", "operator"]


# --------------------------------------------------------------------------- disk

@pytest.mark.parametrize("radius", range(0, 11))
def test_disk_matches_skimage(radius):
    got = ndi.disk(radius)
    assert got.dtype == bool
    np.testing.assert_array_equal(got, smorph.disk(radius).astype(bool))


@pytest.mark.parametrize("radius, match", [(-1, r"radius must be >= 0; got -1"),
                                           (2.5, r"radius must be an integer; got 2.5")])
def test_disk_rejects_bad_radius(radius, match):
    with pytest.raises(ValueError, match=match):
        ndi.disk(radius)


# --------------------------------------------------------------------------- Otsu

def _otsu_inputs():
    rng = _rng(1)
    yield rng.normal(size=1000)
    yield np.concatenate([rng.normal(-2, 0.3, 4000), rng.normal(1, 0.6, 9000)])
    yield np.log10(rng.lognormal(3, 1.2, 20000))
    yield rng.uniform(-1e6, 1e6, 777)
    yield rng.normal(size=500).astype(np.float32)
    yield np.array([0.0, 1.0])
    yield np.array([5.0, 5.0, 5.0, 5.0 + 1e-9])
    yield np.repeat([1.0, 2.0, 3.0], [10, 1, 10])
    yield rng.integers(-40, 300, 2000)
    yield rng.integers(0, 2, 50).astype(np.uint8)


@pytest.mark.parametrize("nbins", [2, 16, 256, 1000])
def test_threshold_otsu_matches_skimage(nbins):
    for v in _otsu_inputs():
        got = ndi.threshold_otsu(v, nbins=nbins)
        want = float(sfilters.threshold_otsu(v, nbins=nbins))
        assert isinstance(got, float)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-12 * float(np.ptp(v))), (v.dtype, v.size)


@pytest.mark.parametrize("v", [np.array([3.25]), np.full(40, -7.5), np.full(9, 4, dtype=np.int16)])
def test_threshold_otsu_all_equal_returns_that_value(v):
    assert ndi.threshold_otsu(v) == float(sfilters.threshold_otsu(v)) == float(v[0])


@pytest.mark.parametrize("v, match", [
    (np.zeros((3, 3)), r"1-D array .*got 2-D with shape \(3, 3\)"),
    (np.array([]), r"values is empty"),
    (np.array([1.0, np.nan, np.inf]), r"must be finite; got 2 non-finite of 3"),
    (np.array([True, False]), r"real numbers .*got dtype bool"),
])
def test_threshold_otsu_rejects_bad_values(v, match):
    with pytest.raises(ValueError, match=match):
        ndi.threshold_otsu(v)


def test_threshold_otsu_rejects_bad_nbins():
    with pytest.raises(ValueError, match=r"nbins must be >= 1; got 0"):
        ndi.threshold_otsu(np.arange(5.0), nbins=0)


# --------------------------------------------------------------------------- Gaussian

@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 3), (5, 7), (40, 33), (120, 70)])
@pytest.mark.parametrize("sigma", [0.2, 0.5, 1.0, 2.0, 3.7, 9.0])
def test_gaussian_filter_matches_scipy(shape, sigma):
    a = _rng(2, *shape).normal(size=shape) * 100 + 50
    got = ndi.gaussian_filter(a, sigma)
    want = sndi.gaussian_filter(a, sigma)
    assert got.dtype == np.float64 and got.shape == shape
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(a).max())


@pytest.mark.parametrize("truncate", [0.0, 1.0, 2.5, 6.0])
def test_gaussian_filter_truncate(truncate):
    a = _rng(3).random((37, 41)).astype(np.float32)
    got = ndi.gaussian_filter(a, 1.6, truncate=truncate)
    want = sndi.gaussian_filter(a.astype(np.float64), 1.6, truncate=truncate)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_gaussian_filter_integer_and_bool_input_is_filtered_as_float64():
    a = _rng(4).integers(0, 4096, (30, 20)).astype(np.uint16)
    np.testing.assert_allclose(ndi.gaussian_filter(a, 2.0), sndi.gaussian_filter(a.astype(np.float64), 2.0),
                               rtol=1e-12)
    b = _blobs((30, 20), 4)
    np.testing.assert_allclose(ndi.gaussian_filter(b, 1.0), sndi.gaussian_filter(b.astype(np.float64), 1.0),
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("sigma", [0.0, -1.0, 1e-16])
def test_gaussian_filter_tiny_sigma_is_a_float64_copy(sigma):
    a = np.arange(12, dtype=np.int32).reshape(3, 4)
    got = ndi.gaussian_filter(a, sigma)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, a)
    np.testing.assert_array_equal(got, sndi.gaussian_filter(a.astype(np.float64), max(sigma, 0.0)))
    got[0, 0] = 99
    assert a[0, 0] == 0


@pytest.mark.parametrize("call, match", [
    (lambda: ndi.gaussian_filter(np.zeros(5), 1.0), r"a must be a 2-D array; got 1-D with shape \(5,\)"),
    (lambda: ndi.gaussian_filter(np.zeros((2, 2, 2)), 1.0), r"got 3-D"),
    (lambda: ndi.gaussian_filter(np.zeros((2, 2)), np.nan), r"sigma must be finite; got nan"),
    (lambda: ndi.gaussian_filter(np.zeros((2, 2)), 1.0, truncate=-1), r"truncate must be finite and >= 0"),
])
def test_gaussian_filter_rejects_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


# --------------------------------------------------------------------------- morphology

FOOTPRINTS = {
    "disk1": smorph.disk(1).astype(bool),
    "disk2": smorph.disk(2).astype(bool),
    "disk3": smorph.disk(3).astype(bool),
    "ones3": np.ones((3, 3), dtype=bool),
    "row5": np.ones((1, 5), dtype=bool),
    # Odd but asymmetric, without its centre: checks the reflection convention.
    "skew": np.array([[0, 1, 1], [0, 0, 0], [1, 0, 0]], dtype=bool),
}
MORPH = ["binary_dilation", "binary_opening", "binary_closing"]


@pytest.mark.parametrize("fp_name", list(FOOTPRINTS))
@pytest.mark.parametrize("op", MORPH)
def test_morphology_matches_scipy(op, fp_name):
    fp = FOOTPRINTS[fp_name]
    masks = list(_random_masks()) + [_blobs((70, 90), 5), _blobs((1, 60), 6), np.zeros((8, 9), bool),
                                     np.ones((8, 9), bool)]
    for m in masks:
        got = getattr(ndi, op)(m, fp)
        want = getattr(sndi, op)(m, structure=fp)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, want, err_msg=f"{op} {fp_name} shape {m.shape}")


def test_morphology_accepts_0_1_arrays():
    m = (_rng(6).random((20, 20)) < 0.5).astype(np.uint8)
    fp = ndi.disk(1).astype(np.uint8)
    np.testing.assert_array_equal(ndi.binary_closing(m, fp), sndi.binary_closing(m, structure=fp))


@pytest.mark.parametrize("mask, fp, match", [
    (np.zeros(5, bool), np.ones((3, 3), bool), r"mask must be a 2-D array; got 1-D"),
    (np.zeros((5, 5), bool), np.ones((2, 3), bool), r"footprint must have odd sizes.*got shape \(2, 3\)"),
    (np.zeros((5, 5), bool), np.zeros((3, 3), bool), r"footprint has no True element"),
    (np.zeros((5, 5), bool), np.ones(3, bool), r"footprint must be a 2-D array; got 1-D"),
])
@pytest.mark.parametrize("op", MORPH)
def test_morphology_rejects_bad_input(op, mask, fp, match):
    with pytest.raises(ValueError, match=match):
        getattr(ndi, op)(mask, fp)


# --------------------------------------------------------------------------- distance

def _check_distance(m, sampling, max_distance):
    # Ties between equally near background elements may be broken differently
    # from scipy, so indices are checked by what they point at.
    want = sndi.distance_transform_edt(m, sampling=sampling)
    d, idx = ndi.distance_transform(m, sampling=sampling, max_distance=max_distance, return_indices=True)
    d_only = ndi.distance_transform(m, sampling=sampling, max_distance=max_distance)
    assert d.dtype == np.float64 and d.shape == m.shape
    assert idx.dtype == np.int64 and idx.shape == (2,) + m.shape
    np.testing.assert_array_equal(d_only, d)
    if m.all():
        # scipy has no background to measure from; by contract everything is out of reach.
        assert np.isinf(d).all() and (idx == -1).all()
        return
    near = want <= max_distance
    np.testing.assert_array_equal(np.isinf(d), ~near)
    np.testing.assert_allclose(d[near], want[near], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(d[~m], 0.0)
    assert (idx[:, ~near] == -1).all()
    rows, cols = idx[0][near], idx[1][near]
    assert not m[rows, cols].any(), "an index points at a True element"
    yy, xx = np.nonzero(near)
    dist_of_index = np.sqrt(((rows - yy) * sampling) ** 2 + ((cols - xx) * sampling) ** 2)
    np.testing.assert_allclose(dist_of_index, d[near], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(idx[0][~m], np.nonzero(~m)[0])
    np.testing.assert_array_equal(idx[1][~m], np.nonzero(~m)[1])


@pytest.mark.parametrize("sampling", [1.0, 2.0, 8.0, 0.7])
@pytest.mark.parametrize("max_px", [0.0, 1.0, 2.5, 5.0, 16.0, 1e9])
def test_distance_transform_random_masks(sampling, max_px):
    for i, p in enumerate([0.5, 0.9, 0.99, 0.999]):
        m = _rng(7, i).random((53, 61)) < p
        _check_distance(m, sampling, max_px * sampling)


@pytest.mark.parametrize("sampling", [1.0, 2.0, 8.0])
@pytest.mark.parametrize("max_px", [3.0, 8.0, 24.0, np.inf])
def test_distance_transform_blobs_and_edges(sampling, max_px):
    masks = [_blobs((90, 70), 8), ~_blobs((90, 70), 9), _blobs((1, 80), 10), _blobs((80, 1), 11),
             _blobs((2, 50), 12)]
    edge = np.ones((40, 30), bool)
    edge[:, 0] = False  # one background column: distance is the column offset
    masks.append(edge)
    corner = np.ones((35, 45), bool)
    corner[-1, -1] = False
    masks.append(corner)
    for m in masks:
        _check_distance(m, sampling, max_px * sampling)


@pytest.mark.parametrize("sampling", [1.0, 2.0, 8.0])
def test_distance_transform_exact_boundary_is_included(sampling):
    # max_distance equal to a distance that occurs: those elements are kept
    # (<=), the next farther ones are inf.
    m = _rng(13).random((60, 60)) < 0.995
    want = sndi.distance_transform_edt(m, sampling=sampling)
    values = np.unique(want)
    for v in values[1:40:3]:
        d = ndi.distance_transform(m, sampling=sampling, max_distance=float(v))
        assert (d == v).sum() == (want == v).sum() > 0
        np.testing.assert_array_equal(np.isinf(d), want > v)


@pytest.mark.parametrize("k, sampling", [(3, 0.7), (15, 1.1), (24, 0.35)])
def test_distance_transform_bound_rounding(k, sampling):
    # k * sampling / sampling rounds to just below k here, yet the element k
    # away is at exactly max_distance and must be kept.
    md = k * sampling
    assert np.floor(md / sampling) < k
    m = np.ones((2 * k + 3, 2 * k + 3), bool)
    m[k + 1, k + 1] = False
    d = ndi.distance_transform(m, sampling=sampling, max_distance=md)
    assert d[1, k + 1] == d[k + 1, 1] == md
    _check_distance(m, sampling, md)


def test_distance_transform_single_background_pixel_exact_circle():
    m = np.ones((41, 41), bool)
    m[20, 20] = False
    d, idx = ndi.distance_transform(m, max_distance=10.0, return_indices=True)
    yy, xx = np.mgrid[:41, :41]
    r = np.hypot(yy - 20, xx - 20)
    np.testing.assert_array_equal(np.isinf(d), r > 10)
    np.testing.assert_array_equal(d[r <= 10], r[r <= 10])
    assert (idx[:, r <= 10] == 20).all()


def test_distance_transform_without_background_is_all_inf():
    d, idx = ndi.distance_transform(np.ones((4, 5), bool), max_distance=100.0, return_indices=True)
    assert np.isinf(d).all() and (idx == -1).all() and idx.shape == (2, 4, 5)


def test_distance_transform_all_background_is_zero():
    d, idx = ndi.distance_transform(np.zeros((3, 4), bool), max_distance=1.0, return_indices=True)
    assert (d == 0).all()
    np.testing.assert_array_equal(idx, np.indices((3, 4)))


@pytest.mark.parametrize("shape, max_distance, key_type", [
    ((40, 50), 16.0, np.uint32),
    ((40, 50), 6.0, np.uint16),
    ((12, 1500), 1e6, np.uint64),  # the bound is clipped to h + w = 1512
])
def test_distance_transform_key_widths(shape, max_distance, key_type):
    m = _rng(14).random(shape) < 0.999
    m[0, 0] = False
    r = int(min(max_distance, sum(shape)))
    assert ndi._row_keys(~m, r)[0].dtype == key_type
    _check_distance(m, 1.0, max_distance)


@pytest.mark.parametrize("kwargs, match", [
    (dict(max_distance=-1.0), r"max_distance must be >= 0; got -1.0"),
    (dict(max_distance=float("nan")), r"max_distance must be >= 0; got nan"),
    (dict(max_distance=4.0, sampling=0.0), r"sampling must be finite and > 0; got 0.0"),
])
def test_distance_transform_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ndi.distance_transform(np.ones((3, 3), bool), **kwargs)


def test_distance_transform_rejects_3d():
    with pytest.raises(ValueError, match=r"mask must be a 2-D array; got 3-D"):
        ndi.distance_transform(np.ones((2, 3, 3), bool), max_distance=1.0)


def test_distance_transform_needs_max_distance():
    with pytest.raises(TypeError):
        ndi.distance_transform(np.ones((3, 3), bool))


# --------------------------------------------------------------------------- labelling

def _label_masks():
    yield from _random_masks()
    for p in (0.4, 0.5, 0.593, 0.65):
        yield _rng(15, int(p * 1000)).random((200, 200)) < p
    yield _blobs((150, 120), 16)
    yield ~_blobs((150, 120), 17)
    # A spiral: one component that the run graph must chain through many rows.
    s = np.zeros((61, 61), bool)
    y0, x0, y1, x1 = 0, 0, 60, 60
    while y0 <= y1 and x0 <= x1:
        s[y0, x0:x1 + 1] = s[y0:y1 + 1, x1] = s[y1, x0:x1 + 1] = True
        s[y0 + 2:y1 + 1, x0] = True
        y0, x0, y1, x1 = y0 + 2, x0 + 2, y1 - 2, x1 - 2
        if y0 <= y1:
            s[y0, x0 - 2:x0] = True
    yield s
    # Diagonal neighbours only: 4-connectivity keeps them apart.
    yield np.indices((20, 20)).sum(axis=0) % 2 == 0
    yield np.zeros((5, 5), bool)
    yield np.ones((5, 5), bool)
    yield np.zeros((0, 4), bool)


def test_label_matches_skimage_and_scipy():
    for m in _label_masks():
        got, n = ndi.label(m)
        want, n_want = smeasure.label(m, connectivity=1, return_num=True)
        assert n == n_want and isinstance(n, int)
        assert np.issubdtype(got.dtype, np.integer) and got.shape == m.shape
        np.testing.assert_array_equal(got, want)
        if m.size:
            sc, n_sc = sndi.label(m)
            assert n_sc == n
            np.testing.assert_array_equal(got, sc)


@pytest.mark.parametrize("max_size", [0, 1, 2, 5, 20, 64, 500])
def test_remove_small_objects_and_holes_match_skimage(max_size):
    for m in _label_masks():
        if m.size == 0:
            continue
        got = ndi.remove_small_objects(m, max_size=max_size)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, smorph.remove_small_objects(m, max_size=max_size))
        got = ndi.remove_small_holes(m, max_size=max_size)
        assert got.dtype == bool
        np.testing.assert_array_equal(got, smorph.remove_small_holes(m, max_size=max_size))


def test_remove_small_holes_fills_small_background_at_the_border_too():
    # skimage 0.26 makes no exception for holes that touch the border.
    m = np.ones((10, 10), bool)
    m[0, :3] = False  # 3 elements, on the border
    m[5, 5] = False   # 1 element, enclosed
    m[:, 9] = False   # 10 elements, on the border
    got = ndi.remove_small_holes(m, max_size=3)
    np.testing.assert_array_equal(got, smorph.remove_small_holes(m, max_size=3))
    assert got[0, :3].all() and got[5, 5] and not got[:, 9].any()


def test_remove_small_objects_size_is_inclusive():
    m = np.zeros((6, 12), bool)
    m[1, 1:4] = True  # 3 elements
    m[3:5, 6:8] = True  # 4 elements
    got = ndi.remove_small_objects(m, max_size=3)
    assert not got[1].any() and got[3:5, 6:8].all()


def test_remove_small_objects_does_not_modify_its_input():
    m = _rng(18).random((30, 30)) < 0.5
    before = m.copy()
    ndi.remove_small_objects(m, max_size=5)
    ndi.remove_small_holes(m, max_size=5)
    ndi.label(m)
    np.testing.assert_array_equal(m, before)


@pytest.mark.parametrize("fn", [ndi.remove_small_objects, ndi.remove_small_holes])
@pytest.mark.parametrize("max_size, match", [(-1, r"max_size must be >= 0; got -1"),
                                             (2.5, r"max_size must be an integer; got 2.5")])
def test_remove_small_rejects_bad_max_size(fn, max_size, match):
    with pytest.raises(ValueError, match=match):
        fn(np.ones((3, 3), bool), max_size=max_size)


def test_label_rejects_1d():
    with pytest.raises(ValueError, match=r"mask must be a 2-D array; got 1-D with shape \(4,\)"):
        ndi.label(np.ones(4, bool))
