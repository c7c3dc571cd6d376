"""What the automatic regions need of image primitives and scipy / scikit-image do not offer as such.

Every primitive the segmentation uses comes from a library: Otsu's
threshold from scikit-image (``skimage.filters``), the Gaussian blur, binary
morphology, labelling and the Euclidean distance transform from
``scipy.ndimage``.  Four things are kept here:

:func:`distance_transform`
    ``scipy.ndimage.distance_transform_edt`` computes the distance of every
    element of the whole array.  The segmentation needs distances only out
    to the bands' far side (tens of cells), and only near the class
    boundary: a True element within ``max_distance`` of a False one lies
    within ``max_distance`` of the boundary, and its nearest False element is
    a boundary element, so the transform of the boundary's bounding box grown
    by ``max_distance`` is exact there.  This function runs scipy's transform
    on that box only and marks everything beyond the bound ``inf`` (index
    -1), the convention every caller relies on.  Measured on the 750 × 500
    cell grid of a 24 MP frame with a shadow over a third of it: the box is
    about half the grid, and the transform costs half as much.

:func:`remove_small_objects`, :func:`remove_small_holes`, :func:`disk`
    scikit-image's functions of these names (``skimage.morphology``), as
    they are written there: ``scipy.ndimage.label``, a ``bincount`` of the
    labels, and the disc ``x² + y² <= r²``.  Importing ``skimage.morphology``
    for them imports all of ``skimage.morphology`` and ``scipy.spatial`` (with
    ``scipy.sparse`` and ``scipy.linalg``) at once; ``tests/image/test_ndi.py``
    checks them against scikit-image's on random masks.  (The cross-fitted
    margins now use ``scipy.spatial``'s KD-tree, so a cold automatic solve
    pays scipy.spatial's ~0.1 s import again, for a tool it uses.)

:func:`fill_holes`
    ``scipy.ndimage.binary_fill_holes`` by one labelling of the background
    instead of scipy's dilation from the edge repeated until it stops (a
    sky's holes on a 9 MP frame's grid: 14 → 4 ms); tested equal to scipy's.

:func:`square_opening`, :func:`square_closing`
    scipy's binary opening and closing by the 3 × 3 square, from its
    separable minimum and maximum filters (19 → 9 ms for the sky's closing
    on a 9 MP frame's grid); tested equal to scipy's.

Why not the hand-written numpy copies this module used to hold (issue 14):
they existed to save the 0.3–0.6 s that importing scipy.ndimage and
scikit-image takes; the automatic regions now import them while LibRaw
unpacks the file (:data:`LIBRARY_MODULES`, preloaded by
:func:`sunshade.app.auto.solve_auto`), and the verification of the shadow
edges needs more primitives than it would be wise to copy.  The libraries
are imported inside the functions that use them, so importing the
segmentation's modules (which ``sunshade solve`` of a pair does) costs
nothing.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "LIBRARY_MODULES",
    "distance_transform",
    "remove_small_objects",
    "remove_small_holes",
    "fill_holes",
    "square_opening",
    "square_closing",
    "disk",
]


#: The library modules the automatic regions import (inside the functions that
#: use them, so that ``import sunshade.app.auto`` stays light): importing them
#: costs 0.3–0.6 s, which :func:`sunshade.app.auto.solve_auto` hides by
#: importing them while LibRaw unpacks the file.
LIBRARY_MODULES = ("scipy.ndimage", "scipy.special", "skimage.filters.thresholding")


def remove_small_objects(mask: np.ndarray, max_size: int) -> np.ndarray:
    """``mask`` less its 4-connected components of at most ``max_size`` elements.

    ``skimage.morphology.remove_small_objects(mask, max_size=max_size)`` of a
    bool mask (connectivity 1), without importing ``skimage.morphology``.

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) [bool].
    max_size : int
        Components of this many elements or fewer are removed [elements].

    Returns
    -------
    numpy.ndarray
        (h, w) a new bool array.

    Examples
    --------
    >>> a = np.array([[0, 0, 0, 1, 0], [1, 1, 1, 0, 0], [1, 1, 1, 0, 1]], bool)
    >>> remove_small_objects(a, 5).astype(int)
    array([[0, 0, 0, 0, 0],
           [1, 1, 1, 0, 0],
           [1, 1, 1, 0, 0]])
    """
    from scipy import ndimage

    out = np.array(mask, dtype=bool)
    if max_size <= 0:
        return out
    labels = np.zeros(out.shape, dtype=np.int32)
    ndimage.label(out, ndimage.generate_binary_structure(out.ndim, 1), output=labels)
    out[(np.bincount(labels.ravel()) <= max_size)[labels]] = False
    return out


def remove_small_holes(mask: np.ndarray, max_size: int) -> np.ndarray:
    """``mask`` with its 4-connected holes (components of ``~mask``) of at most ``max_size`` elements filled.

    ``skimage.morphology.remove_small_holes(mask, max_size=max_size)`` of a
    bool mask (connectivity 1): :func:`remove_small_objects` of the complement.

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) [bool].
    max_size : int
        Holes of this many elements or fewer are filled [elements].
    """
    return ~remove_small_objects(~np.asarray(mask, dtype=bool), max_size)


def fill_holes(mask: np.ndarray) -> np.ndarray:
    """``scipy.ndimage.binary_fill_holes(mask)``: the background not 4-connected to the array's edge, filled.

    scipy grows the background from the edge by one binary dilation after another until it
    stops, one pass per cell of the longest background path (14 ms on the 540 × 1024 grid of a
    9 MP frame); one labelling of the background gives the same mask (4 ms).

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) [bool].

    Returns
    -------
    numpy.ndarray
        (h, w) a new bool array.

    Examples
    --------
    >>> ring = np.array([[1, 1, 1, 0], [1, 0, 1, 0], [1, 1, 1, 0]], bool)
    >>> fill_holes(ring).astype(int)
    array([[1, 1, 1, 0],
           [1, 1, 1, 0],
           [1, 1, 1, 0]])
    """
    from scipy import ndimage

    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2 or m.size == 0:
        return ndimage.binary_fill_holes(m)
    labels, n = ndimage.label(~m)  # scipy's default structure: 4-connected, as binary_fill_holes'
    open_ = np.zeros(n + 1, dtype=bool)
    open_[np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])] = True
    open_[0] = False
    return ~open_[labels]


def square_opening(mask: np.ndarray, iterations: int = 1) -> np.ndarray:
    """``scipy.ndimage.binary_opening(mask, np.ones((3, 3)), iterations)``, by separable filters.

    ``iterations`` erosions by the 3 × 3 square are one by the (2n + 1)² square, and so are
    the dilations; scipy's binary morphology takes every element of the structure in turn,
    ``minimum_filter``/``maximum_filter`` one axis at a time (half the time on a 9 MP frame's
    grid).  Outside the array counts as False, as for scipy's default ``border_value=0``.

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) [bool].
    iterations : int
        Erosions, then as many dilations, by the 3 × 3 square [1], >= 1.
    """
    from scipy import ndimage

    size = 2 * int(iterations) + 1
    m = np.asarray(mask, dtype=bool)
    return ndimage.maximum_filter(ndimage.minimum_filter(m, size, mode="constant", cval=0), size,
                                  mode="constant", cval=0)


def square_closing(mask: np.ndarray, iterations: int = 1) -> np.ndarray:
    """``scipy.ndimage.binary_closing(mask, np.ones((3, 3)), iterations)``, by separable filters.

    The dilations first, then the erosions; see :func:`square_opening`.

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) [bool].
    iterations : int
        Dilations, then as many erosions, by the 3 × 3 square [1], >= 1.
    """
    from scipy import ndimage

    size = 2 * int(iterations) + 1
    m = np.asarray(mask, dtype=bool)
    return ndimage.minimum_filter(ndimage.maximum_filter(m, size, mode="constant", cval=0), size,
                                  mode="constant", cval=0)


def disk(radius: int) -> np.ndarray:
    """(2r + 1, 2r + 1) bool disc: ``x² + y² <= r²``, ``skimage.morphology.disk(r)``.

    Parameters
    ----------
    radius : int
        r [elements].
    """
    r = np.arange(-radius, radius + 1)
    return r[None, :] ** 2 + r[:, None] ** 2 <= radius ** 2


def distance_transform(mask, *, sampling: float = 1.0, max_distance: float,
                       return_indices: bool = False):
    """Euclidean distance of each True element to the nearest False one, exact up to ``max_distance``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
        Distances are measured from each True element to the nearest False element.
    sampling : float
        Grid spacing, the same on both axes, in the unit wanted [px or cells]; > 0.
    max_distance : float
        Bound, in the unit of ``sampling``, >= 0.  Distances up to it are
        scipy's; farther elements get ``inf``.  ``inf`` transforms the whole array.
    return_indices : bool
        Also return the nearest False element of each element.

    Returns
    -------
    d : numpy.ndarray
        (h, w) float64 distance [unit of ``sampling``]: 0 at False elements,
        ``inf`` beyond ``max_distance`` (everywhere with no False element).
    indices : numpy.ndarray
        Only with ``return_indices``: (2, h, w) int64 row and column of that
        nearest False element [elements] (its own at a False element), -1
        where ``d`` is ``inf``.

    Raises
    ------
    ValueError
        ``mask`` is not 2-D, ``sampling`` is not finite and positive, or
        ``max_distance`` is negative or NaN.

    Examples
    --------
    >>> m = np.ones((5, 5), dtype=bool); m[2, 0] = False
    >>> distance_transform(m, max_distance=2.0)[2]
    array([ 0.,  1.,  2., inf, inf])
    """
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"mask must be a 2-D array; got {m.ndim}-D with shape {m.shape}")
    m = m if m.dtype == bool else m != 0
    s, md = float(sampling), float(max_distance)
    if not (math.isfinite(s) and s > 0):
        raise ValueError(f"sampling must be finite and > 0; got {sampling!r}")
    if math.isnan(md) or md < 0:
        raise ValueError(f"max_distance must be >= 0; got {max_distance!r}")
    h, w = m.shape
    d = np.where(m, np.inf, 0.0)
    idx = None
    if return_indices:
        idx = np.empty((2, h, w), dtype=np.int64)
        idx[0] = np.where(m, -1, np.arange(h)[:, None])
        idx[1] = np.where(m, -1, np.arange(w)[None, :])
    box = _boundary_box(m, md / s)
    if box is not None:
        from scipy import ndimage

        r0, r1, c0, c1 = box
        sub = m[r0:r1, c0:c1]
        if return_indices:
            dc, ic = ndimage.distance_transform_edt(sub, sampling=s, return_indices=True)
        else:
            dc, ic = ndimage.distance_transform_edt(sub, sampling=s), None
        far = dc > md
        dc[far] = np.inf
        d[r0:r1, c0:c1] = dc
        if return_indices:
            idx[0, r0:r1, c0:c1] = np.where(far, -1, ic[0] + r0)
            idx[1, r0:r1, c0:c1] = np.where(far, -1, ic[1] + c0)
    return (d, idx) if return_indices else d


def _boundary_box(mask: np.ndarray, grow: float):
    """(r0, r1, c0, c1) of the True/False boundary grown by ``grow`` elements, or None.

    None when there is no False element (every distance is inf) or no True
    one (every distance is 0).
    """
    if mask.all() or not mask.any():
        return None
    h, w = mask.shape
    edge_r = np.zeros(h, dtype=bool)
    edge_c = np.zeros(w, dtype=bool)
    dy = mask[1:] != mask[:-1]
    dx = mask[:, 1:] != mask[:, :-1]
    edge_r[1:] |= dy.any(axis=1)
    edge_r[:-1] |= dy.any(axis=1)
    edge_c[:-1] |= dx.any(axis=0)
    edge_c[1:] |= dx.any(axis=0)
    # A row holding a horizontal boundary marks its columns too, and vice versa.
    edge_r |= dx.any(axis=1)
    cols_dy = dy.any(axis=0)
    edge_c |= cols_dy
    rows, cols = np.nonzero(edge_r)[0], np.nonzero(edge_c)[0]
    g = int(math.ceil(grow)) + 1 if math.isfinite(grow) else max(h, w)
    return (max(int(rows[0]) - g, 0), min(int(rows[-1]) + g + 1, h),
            max(int(cols[0]) - g, 0), min(int(cols[-1]) + g + 1, w))
