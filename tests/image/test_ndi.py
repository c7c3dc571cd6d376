"""sunshade.image.ndi: the distance transform bounded to the box around the boundary, against scipy's,
and the small-object / small-hole removal and the disc, against scikit-image's.

The segmentation's other primitives are scipy.ndimage's and scikit-image's
own; what this module adds is the bound (``inf`` and index -1 beyond
``max_distance``) and the box it computes in, so the distances are checked
against ``scipy.ndimage.distance_transform_edt`` of the whole array; and
``skimage.morphology``'s three functions without its import, checked element
for element against it.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import ndimage as sndi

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


def test_import_is_light():
    """The libraries load when a transform runs, not when the module is imported."""
    code = ("import sys, sunshade.image.ndi, sunshade.image.segment.core, sunshade.app.auto; "
            "bad = [m for m in sys.modules if m.startswith(('scipy', 'skimage'))]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_library_modules_are_importable():
    import importlib

    for name in ndi.LIBRARY_MODULES:
        importlib.import_module(name)


def test_the_segmentation_does_not_import_skimage_morphology():
    """skimage.morphology imports scipy.spatial (0.1 s of a cold solve); the segmentation uses ndi's."""
    code = ("import sys, numpy as np; from sunshade.image import ndi; from sunshade.image.segment import classes; "
            "m = np.random.default_rng(0).random((40, 50)) < 0.5; ndi.remove_small_holes(ndi.remove_small_objects("
            "m, 5), 5); ndi.disk(2); bad = [m for m in sys.modules if m.startswith(('skimage.morphology', "
            "'scipy.spatial'))]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("max_size", [0, 1, 3, 10, 60])
def test_small_objects_and_holes_are_scikit_images(max_size):
    from skimage import morphology

    masks = [_rng(21, i).random((47, 63)) < p for i, p in enumerate([0.3, 0.5, 0.6, 0.9])]
    masks += [_blobs((90, 70), 22), ~_blobs((90, 70), 23), np.zeros((5, 6), bool), np.ones((5, 6), bool)]
    for m in masks:
        got = ndi.remove_small_objects(m, max_size)
        assert got is not m and got.dtype == bool
        np.testing.assert_array_equal(got, morphology.remove_small_objects(m, max_size=max_size))
        np.testing.assert_array_equal(ndi.remove_small_holes(m, max_size),
                                      morphology.remove_small_holes(m, max_size=max_size))
    a = np.array([[0, 0, 0, 1, 0], [1, 1, 1, 0, 0], [1, 1, 1, 0, 1]], bool)
    # 4-connected: the diagonal pixel at (0, 3) is its own 1-element object.
    assert ndi.remove_small_objects(a, 1).sum() == 6 and ndi.remove_small_objects(a, 0).sum() == 8


@pytest.mark.parametrize("iterations", [1, 2, 3])
def test_square_opening_and_closing_are_scipys(iterations):
    sq = np.ones((3, 3), bool)
    masks = [_blobs((90, 70), 30), ~_blobs((90, 70), 31), _blobs((1, 80), 32), _blobs((80, 1), 33),
             np.zeros((5, 6), bool), np.ones((5, 6), bool)]
    masks += [_rng(34, i).random((37, 41)) < p for i, p in enumerate([0.2, 0.5, 0.8, 0.95])]
    for m in masks:
        np.testing.assert_array_equal(ndi.square_opening(m, iterations),
                                      sndi.binary_opening(m, sq, iterations=iterations))
        np.testing.assert_array_equal(ndi.square_closing(m, iterations),
                                      sndi.binary_closing(m, sq, iterations=iterations))


def test_fill_holes_is_scipys():
    masks = [_blobs((90, 70), 24), ~_blobs((90, 70), 25), _blobs((1, 80), 26), _blobs((80, 1), 27),
             np.zeros((5, 6), bool), np.ones((5, 6), bool), np.zeros((0, 4), bool)]
    for i in range(60):
        shape = tuple(int(v) for v in _rng(28, i).integers(1, 50, 2))
        smooth = sndi.gaussian_filter(_rng(29, i).random(shape), i % 3)
        masks.append(smooth > np.quantile(smooth, 0.2 + 0.01 * i))
    ring = np.ones((7, 7), bool)
    ring[2:5, 2:5] = False
    ring[3, 3] = True
    masks.append(ring)  # a hole with an island inside it
    for m in masks:
        got = ndi.fill_holes(m)
        assert got is not m and got.dtype == bool
        np.testing.assert_array_equal(got, sndi.binary_fill_holes(m))
    assert ndi.fill_holes(ring).all()


@pytest.mark.parametrize("radius", [0, 1, 2, 3, 5, 8])
def test_disk_is_scikit_images(radius):
    from skimage import morphology

    np.testing.assert_array_equal(ndi.disk(radius), morphology.disk(radius).astype(bool))
    assert ndi.disk(radius).dtype == bool


def test_the_box_is_smaller_than_the_grid_for_a_small_shadow():
    m = np.ones((200, 300), bool)
    m[90:110, 140:160] = False
    r0, r1, c0, c1 = ndi._boundary_box(m, 10.0)
    assert (r0, r1, c0, c1) == (78, 122, 128, 172)
    _check_distance(m, 1.0, 10.0)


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
