"""Numpy-only replacements for the few image primitives the segmentation uses.

The automatic segmentation (:mod:`sunshade.app.auto`) needs a disk footprint,
Otsu's threshold, a Gaussian blur, binary morphology, a distance transform and
4-connected labelling.  scipy.ndimage and scikit-image provide all of them, but
importing ``scipy.ndimage`` costs about 0.2 s and ``skimage`` another 0.2 s,
which is the caller's whole time budget.  This module reproduces exactly what
those functions return for the cases the segmentation uses (2-D arrays, odd
footprints, scipy's default ``reflect`` mode and ``border_value=0``) with numpy
alone, and must never import scipy or scikit-image, not even lazily;
``tests/image/test_ndi.py`` checks every function against the originals.

Where the result is not identical the docstring says so:
:func:`distance_transform` is *bounded* (exact up to ``max_distance``, ``inf``
beyond) and may break ties between equally near background elements
differently from scipy.
"""

from __future__ import annotations

import operator

import numpy as np

__all__ = [
    "disk",
    "threshold_otsu",
    "gaussian_filter",
    "binary_dilation",
    "binary_opening",
    "binary_closing",
    "distance_transform",
    "label",
    "remove_small_objects",
    "remove_small_holes",
]


def _as_2d(a, name: str, *, dtype=None) -> np.ndarray:
    arr = np.asarray(a) if dtype is None else np.asarray(a, dtype=dtype)
    if arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array; got {arr.ndim}-D with shape {arr.shape}")
    return arr


def _as_mask(mask, name: str = "mask") -> np.ndarray:
    arr = _as_2d(mask, name)
    return arr if arr.dtype == bool else arr != 0


def _as_footprint(footprint) -> tuple[np.ndarray, int, int]:
    fp = _as_2d(footprint, "footprint")
    fp = fp if fp.dtype == bool else fp != 0
    if fp.shape[0] % 2 == 0 or fp.shape[1] % 2 == 0:
        raise ValueError(f"footprint must have odd sizes (it is centred on its middle element); "
                         f"got shape {fp.shape}")
    if not fp.any():
        raise ValueError(f"footprint has no True element; got shape {fp.shape} all False")
    return fp, fp.shape[0] // 2, fp.shape[1] // 2


def _as_size(max_size) -> int:
    try:
        n = operator.index(max_size)
    except TypeError:
        raise ValueError(f"max_size must be an integer; got {max_size!r}") from None
    if n < 0:
        raise ValueError(f"max_size must be >= 0; got {n}")
    return n


def disk(radius: int) -> np.ndarray:
    """A disk-shaped footprint, as ``skimage.morphology.disk(radius)``.

    Parameters
    ----------
    radius : int
        Radius in elements, >= 0.

    Returns
    -------
    footprint : ndarray of bool, shape (2 * radius + 1, 2 * radius + 1)
        True where ``dy**2 + dx**2 <= radius**2`` (skimage's default,
        ``strict_radius=True``).
    """
    try:
        r = operator.index(radius)
    except TypeError:
        raise ValueError(f"radius must be an integer; got {radius!r}") from None
    if r < 0:
        raise ValueError(f"radius must be >= 0; got {r}")
    x = np.arange(-r, r + 1)
    return (x[:, None] ** 2 + x[None, :] ** 2) <= r * r


def threshold_otsu(values, *, nbins: int = 256) -> float:
    """Otsu's threshold, as ``skimage.filters.threshold_otsu(values, nbins=nbins)``.

    Parameters
    ----------
    values : array_like, shape (n,)
        Finite real values (any unit); n >= 1.
    nbins : int, optional
        Number of histogram bins spanning ``[values.min(), values.max()]``.
        Ignored for integer input, which (as in skimage) gets one bin per
        integer value.

    Returns
    -------
    threshold : float
        The centre of the bin that maximises the between-class variance, in
        the unit of `values`; values above it are the upper class.  If all
        values are equal, that value.

    Notes
    -----
    The histogram, the bin centres and the float32 counts are skimage's
    (0.26) exactly, so the result is the same float.
    """
    v = np.asarray(values)
    if v.ndim != 1:
        raise ValueError(f"values must be a 1-D array (use .ravel()); got {v.ndim}-D with shape {v.shape}")
    if v.size == 0:
        raise ValueError("values is empty; Otsu's threshold needs at least one value")
    if v.dtype == bool or not (np.issubdtype(v.dtype, np.integer) or np.issubdtype(v.dtype, np.floating)):
        raise ValueError(f"values must be real numbers (integer or float dtype); got dtype {v.dtype}")
    nb = operator.index(nbins)
    if nb < 1:
        raise ValueError(f"nbins must be >= 1; got {nb}")
    if np.issubdtype(v.dtype, np.floating):
        bad = int(np.count_nonzero(~np.isfinite(v)))
        if bad:
            raise ValueError(f"values must be finite; got {bad} non-finite of {v.size}")
    first = v[0]
    if np.all(v == first):
        return float(first)
    if np.issubdtype(v.dtype, np.integer):
        lo, hi = int(v.min()), int(v.max())
        counts = np.bincount((v.astype(np.int64) - lo), minlength=hi - lo + 1)
        centres = np.arange(lo, hi + 1)
    else:
        counts, edges = np.histogram(v, bins=nb)
        centres = (edges[:-1] + edges[1:]) / 2.0
    # skimage casts the counts to float32, so its class weights and their
    # products round in float32; doing the same keeps argmax's ties identical.
    counts = counts.astype(np.float32, copy=False)
    weight1 = np.cumsum(counts)
    weight2 = np.cumsum(counts[::-1])[::-1]
    mean1 = np.cumsum(counts * centres) / weight1
    mean2 = (np.cumsum((counts * centres)[::-1]) / weight2[::-1])[::-1]
    variance12 = weight1[:-1] * weight2[1:] * (mean1[:-1] - mean2[1:]) ** 2
    return float(centres[int(np.argmax(variance12))])


def _reflect_index(n: int, r: int) -> np.ndarray:
    # scipy's 'reflect' (d c b a | a b c d | d c b a) repeats with period 2n,
    # which also covers kernels wider than the axis.
    i = np.arange(-r, n + r) % (2 * n)
    return np.where(i >= n, 2 * n - 1 - i, i)


def _correlate(p: np.ndarray, weights: np.ndarray, axis: int, out: np.ndarray, tmp: np.ndarray) -> None:
    """Symmetric `weights` along `axis` of the padded `p` (2 r elements longer) into `out`."""
    r = weights.size // 2
    n = out.shape[axis]

    def window(k: int) -> np.ndarray:
        return p[k:k + n] if axis == 0 else p[:, k:k + n]

    np.multiply(window(r), weights[r], out=out)
    # Outermost pair first, each pair summed before weighting: the order of
    # scipy's symmetric-kernel loop, so the sums round the same way.
    for j in range(r, 0, -1):
        np.add(window(r - j), window(r + j), out=tmp)
        tmp *= weights[r + j]
        out += tmp


def gaussian_filter(a, sigma: float, *, truncate: float = 4.0) -> np.ndarray:
    """Gaussian blur, as ``scipy.ndimage.gaussian_filter(a.astype(float64), sigma, truncate=truncate)``.

    Parameters
    ----------
    a : array_like, shape (h, w)
        Real values, any unit.
    sigma : float
        Standard deviation of the kernel in elements, the same on both axes.
        ``sigma <= 1e-15`` (scipy's own cut-off, so in particular any
        ``sigma <= 0``) returns an unfiltered float64 copy.
    truncate : float, optional
        Kernel half-width in standard deviations; the radius in elements is
        ``int(truncate * sigma + 0.5)`` as in scipy.

    Returns
    -------
    out : ndarray of float64, shape (h, w)
        Separable filter (axis 0 first, then axis 1, as scipy), edges extended by scipy's
        ``reflect`` mode (half-sample symmetric).
    """
    arr = _as_2d(a, "a").astype(np.float64, copy=True)
    s = float(sigma)
    t = float(truncate)
    if not np.isfinite(s):
        raise ValueError(f"sigma must be finite; got {sigma!r}")
    if not (np.isfinite(t) and t >= 0):
        raise ValueError(f"truncate must be finite and >= 0; got {truncate!r}")
    if s <= 1e-15 or arr.size == 0:
        return arr
    radius = int(t * s + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (s * s) * x ** 2)
    weights = phi / phi.sum()
    h, w = arr.shape
    rows = _reflect_index(h, radius)
    cols = _reflect_index(w, radius)
    out = np.empty((h, w))
    # Both passes run on blocks of rows so that every temporary stays in
    # cache; that is about twice as fast as whole-array passes.
    block = max(8, (1 << 14) // (w + 2 * radius))
    vert = np.empty((min(block, h), w))
    vtmp = np.empty_like(vert)
    htmp = np.empty_like(vert)
    for r0 in range(0, h, block):
        r1 = min(r0 + block, h)
        nb = r1 - r0
        _correlate(arr[rows[r0:r1 + 2 * radius]], weights, 0, vert[:nb], vtmp[:nb])
        _correlate(np.take(vert[:nb], cols, axis=1), weights, 1, out[r0:r1], htmp[:nb])
    return out


def _shifted(mask: np.ndarray, fp: np.ndarray, ri: int, rj: int, *, dilate: bool) -> np.ndarray:
    h, w = mask.shape
    padded = np.zeros((h + 2 * ri, w + 2 * rj), dtype=bool)
    padded[ri:ri + h, rj:rj + w] = mask
    out = np.zeros((h, w), dtype=bool) if dilate else np.ones((h, w), dtype=bool)
    op = np.logical_or if dilate else np.logical_and
    for i, j in zip(*np.nonzero(fp)):
        di, dj = int(i) - ri, int(j) - rj
        # Dilation uses the footprint reflected, as scipy does; for symmetric
        # footprints the offsets are the same.
        if dilate:
            di, dj = -di, -dj
        op(out, padded[ri + di:ri + di + h, rj + dj:rj + dj + w], out=out)
    return out


def binary_dilation(mask, footprint) -> np.ndarray:
    """Binary dilation, as ``scipy.ndimage.binary_dilation(mask, structure=footprint)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
    footprint : array_like of bool, shape (2 * a + 1, 2 * b + 1)
        Neighbourhood, centred on its middle element; at least one True.

    Returns
    -------
    out : ndarray of bool, shape (h, w)
        True where any element of the reflected footprint placed there covers
        a True element; outside the array counts as False.
    """
    m = _as_mask(mask)
    fp, ri, rj = _as_footprint(footprint)
    return _shifted(m, fp, ri, rj, dilate=True)


def binary_opening(mask, footprint) -> np.ndarray:
    """Erosion then dilation, as ``scipy.ndimage.binary_opening(mask, structure=footprint)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
    footprint : array_like of bool, shape (2 * a + 1, 2 * b + 1)

    Returns
    -------
    out : ndarray of bool, shape (h, w)
    """
    m = _as_mask(mask)
    fp, ri, rj = _as_footprint(footprint)
    return _shifted(_shifted(m, fp, ri, rj, dilate=False), fp, ri, rj, dilate=True)


def binary_closing(mask, footprint) -> np.ndarray:
    """Dilation then erosion, as ``scipy.ndimage.binary_closing(mask, structure=footprint)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
    footprint : array_like of bool, shape (2 * a + 1, 2 * b + 1)

    Returns
    -------
    out : ndarray of bool, shape (h, w)
        Like scipy, the erosion treats outside the array as False, so True
        elements within the footprint's reach of the border can turn False;
        pad the mask first (e.g. ``mode="edge"``) if that is not wanted.
    """
    m = _as_mask(mask)
    fp, ri, rj = _as_footprint(footprint)
    return _shifted(_shifted(m, fp, ri, rj, dilate=True), fp, ri, rj, dilate=False)


def distance_transform(mask, *, sampling: float = 1.0, max_distance: float,
                       return_indices: bool = False):
    """Bounded exact Euclidean distance transform.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
        Distances are measured from each True element to the nearest False
        element.
    sampling : float, optional
        Grid spacing (the same on both axes), in the unit the distances are
        wanted in; > 0.
    max_distance : float
        Bound, in the unit of `sampling`; >= 0.  Distances up to and including
        it are exact; elements farther from every False element get ``inf``.
        ``inf`` makes the whole transform exact, at O(h * w * (h + w)) cost.
    return_indices : bool, optional
        Also return the nearest False element of each element.

    Returns
    -------
    d : ndarray of float64, shape (h, w)
        ``sqrt((dy * sampling)**2 + (dx * sampling)**2)`` to the nearest False
        element (the same expression as scipy's, so the same float), 0 at False
        elements, ``inf`` where it exceeds `max_distance` (and everywhere if
        there is no False element).
    indices : ndarray of int64, shape (2, h, w)
        Only with ``return_indices=True``: row and column of that nearest False
        element (a False element's own), -1 where `d` is ``inf``; the layout of
        ``scipy.ndimage.distance_transform_edt(..., return_indices=True)``.

    Notes
    -----
    Equals ``scipy.ndimage.distance_transform_edt(mask, sampling=sampling)``
    wherever that is <= `max_distance`.  When several False elements are
    equally near, the one returned may differ from scipy's (its distance is
    the same); with a sampling that is not a power of two their float
    distances can then differ in the last bit, which matters only for an
    element lying exactly at `max_distance`.

    The cost is O(h * w * max_distance / sampling): a row pass finds, in each
    row, the horizontal distance to the nearest False element; a column pass
    takes, for each vertical offset dy up to the bound R (in elements), the
    minimum of ``dy**2 + g(row + dy)**2``.  A nearest False element at most R
    away lies within R rows, so it is found; anything farther is reported as
    ``inf`` rather than searched for.  On a 750 x 500 grid with
    ``max_distance=16`` it takes about 15 ms.
    """
    m = _as_mask(mask)
    s = float(sampling)
    md = float(max_distance)
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"sampling must be finite and > 0; got {sampling!r}")
    if np.isnan(md) or md < 0:
        raise ValueError(f"max_distance must be >= 0; got {max_distance!r}")
    h, w = m.shape
    if m.all():
        d = np.full((h, w), np.inf)
        return (d, np.full((2, h, w), -1, dtype=np.int64)) if return_indices else d

    # R bounds |dy| and |dx| of any pair within max_distance; no distance in
    # the grid exceeds h + w, so a larger R only costs time.
    R = int(min(np.floor(md / s), h + w))
    while (R + 1) * s <= md and R < h + w:
        R += 1  # md / s rounded down across an integer
    gk, bits = _row_keys(~m, R)
    ktype = gk.dtype.type
    d = np.empty((h, w))
    idx = np.empty((2, h, w), dtype=np.int64) if return_indices else None
    # Row blocks keep the block's keys and every temporary in cache; on large
    # grids that is several times faster than whole-array passes.
    block = max(8, (1 << 17) // max(w, 1))
    best = np.empty((min(block, h), w), dtype=ktype)
    tmp = np.empty_like(best)
    for r0 in range(0, h, block):
        r1 = min(r0 + block, h)
        b = best[:r1 - r0]
        np.add(gk[r0:r1], ktype(R << 1), out=b)
        _column_pass(gk, b, tmp, r0, R, bits)
        _finish(b, r0, R, bits, s, md, d[r0:r1], None if idx is None else idx[:, r0:r1])
    return d if idx is None else (d, idx)


def _row_keys(feat: np.ndarray, R: int) -> tuple[np.ndarray, int]:
    """Per element, ``g**2 << (bits + 1) | (dx < 0)`` for the nearest feature of its own row.

    g is the horizontal distance in elements, clamped at R + 1: beyond the
    bound, and small enough to keep the keys (see :func:`_column_pass`) narrow.
    """
    h, w = feat.shape
    cap = R + 1
    itype = np.int16 if w + 2 * cap < 2 ** 15 else np.int32
    cols = np.arange(w, dtype=itype)
    dl = np.where(feat, cols, itype(-cap))
    np.maximum.accumulate(dl, axis=1, out=dl)
    np.subtract(cols, dl, out=dl)
    dr = np.where(feat[:, ::-1], cols[::-1], itype(w + cap))
    np.minimum.accumulate(dr, axis=1, out=dr)
    dr = dr[:, ::-1]
    np.subtract(dr, cols, out=dr)
    neg = dl < dr
    np.minimum(dl, dr, out=dl)
    np.minimum(dl, itype(cap), out=dl)
    del dr

    bits = max(int(2 * R).bit_length(), 1)
    kmax = ((cap * cap + R * R) << (bits + 1)) | (4 * R + 1)
    ktype = np.uint16 if kmax < 2 ** 16 else np.uint32 if kmax < 2 ** 32 else np.uint64
    gk = dl.astype(ktype)
    del dl
    gk *= gk
    gk <<= ktype(bits + 1)
    gk |= neg
    return gk, bits


def _column_pass(gk: np.ndarray, best: np.ndarray, tmp: np.ndarray, r0: int, R: int, bits: int) -> None:
    """Minimum over |dy| <= R of the keys ``(dy**2 + g**2) << (bits + 1) | (dy + R) << 1 | (dx < 0)``.

    One np.minimum then keeps the squared distance and, in the low bits, the
    offset it came from.  `best` holds rows r0.. and starts at dy = 0.
    """
    ktype = gk.dtype.type
    h = gk.shape[0]
    r1 = r0 + best.shape[0]
    for dy in range(1, min(R, h - 1) + 1):
        base = (dy * dy) << (bits + 1)
        # Row r takes the row distances of row r + dy, then of row r - dy.
        a1 = min(r1, h - dy)
        if a1 > r0:
            t = tmp[:a1 - r0]
            np.add(gk[r0 + dy:a1 + dy], ktype(base | ((R + dy) << 1)), out=t)
            np.minimum(best[:a1 - r0], t, out=best[:a1 - r0])
        b0 = max(r0, dy)
        if r1 > b0:
            t = tmp[:r1 - b0]
            np.add(gk[b0 - dy:r1 - dy], ktype(base | ((R - dy) << 1)), out=t)
            np.minimum(best[b0 - r0:], t, out=best[b0 - r0:])


def _finish(key: np.ndarray, r0: int, R: int, bits: int, s: float, md: float,
            d: np.ndarray, idx: np.ndarray | None) -> None:
    """Unpack the keys of rows r0.. into distances `d` and, if given, indices `idx`."""
    ktype = key.dtype.type
    d2 = (key >> ktype(bits + 1)).astype(np.float64)
    dyi = ((key >> ktype(1)) & ktype((1 << bits) - 1)).astype(np.int32)
    dyi -= R
    dyf = dyi.astype(np.float64)
    sq = dyf * dyf
    dxf = np.subtract(d2, sq, out=d2)
    # |dx| from the integer squared distance is exact (a perfect square), and
    # scipy's expression on (dy, dx) then gives scipy's float.
    np.sqrt(dxf, out=dxf)
    np.multiply(dyf, s, out=sq)
    np.multiply(sq, sq, out=sq)
    np.multiply(dxf, s, out=d)
    np.multiply(d, d, out=d)
    d += sq
    np.sqrt(d, out=d)
    # A key built on a clamped row distance (R + 1) gives d >= (R + 1) * s >
    # max_distance, so this one test also discards those.
    far = d > md
    np.copyto(d, np.inf, where=far)
    if idx is None:
        return
    h, w = key.shape
    np.add(np.arange(r0, r0 + h, dtype=np.int64)[:, None], dyi, out=idx[0])
    np.copyto(idx[1], dxf, casting="unsafe")
    np.negative(idx[1], out=idx[1], where=(key & ktype(1)).astype(bool))
    idx[1] += np.arange(w, dtype=np.int64)
    np.copyto(idx, -1, where=far)


def _runs(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal runs of True as flat keys ``row * (w + 1) + col`` (start, end exclusive)."""
    h, w = m.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = m
    step = np.diff(padded, axis=1).ravel()  # shape (h, w + 1), flattened
    return np.flatnonzero(step > 0), np.flatnonzero(step < 0)


def _components(starts: np.ndarray, ends: np.ndarray, w: int) -> np.ndarray:
    """Component number (1, 2, ... in raster order of first element) of each run."""
    n = starts.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    stride = w + 1
    # Runs are sorted by both start and end keys, so the runs of the next row
    # overlapping run a (start < a's end and end > a's start) are a contiguous
    # range found by two binary searches; shifting a's keys by one row stride
    # keeps the search inside the next row.
    lo = np.searchsorted(ends, starts + stride, side="right")
    hi = np.searchsorted(starts, ends + stride, side="left")
    cnt = np.maximum(hi - lo, 0)
    total = int(cnt.sum())
    a = np.repeat(np.arange(n), cnt)
    first = np.cumsum(cnt) - cnt
    b = np.repeat(lo, cnt) + (np.arange(total) - np.repeat(first, cnt))
    lab = np.arange(n)
    # Hook each root onto the smallest root it touches, then flatten; every
    # tree touching another merges each round, so the rounds are O(log n),
    # and labels only decrease, so the final root is the component's first run.
    while a.size:
        la, lb = lab[a], lab[b]
        diff = la != lb
        if not diff.any():
            break
        a, b, la, lb = a[diff], b[diff], la[diff], lb[diff]
        np.minimum.at(lab, np.maximum(la, lb), np.minimum(la, lb))
        while True:
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt
    number = np.cumsum(lab == np.arange(n))
    return number[lab]


def _paint(shape: tuple[int, int], starts: np.ndarray, ends: np.ndarray, values: np.ndarray,
           dtype) -> np.ndarray:
    h, w = shape
    flat = np.zeros(h * (w + 1), dtype=dtype)
    flat[starts] = values
    flat[ends] = -values
    np.cumsum(flat, out=flat)
    return np.ascontiguousarray(flat.reshape(h, w + 1)[:, :w])


def label(mask) -> tuple[np.ndarray, int]:
    """4-connected components, as ``skimage.measure.label(mask, connectivity=1)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)

    Returns
    -------
    labels : ndarray of int32 (int64 for arrays of 2**31 elements or more), shape (h, w)
        0 on False elements, 1..n on the components, numbered in raster order
        of their first element (as skimage and ``scipy.ndimage.label``).
    n : int
        Number of components.
    """
    m = _as_mask(mask)
    starts, ends = _runs(m)
    comp = _components(starts, ends, m.shape[1])
    dtype = np.int32 if m.size < 2 ** 31 else np.int64
    labels = _paint(m.shape, starts, ends, comp.astype(dtype), dtype)
    return labels, int(comp.max()) if comp.size else 0


def _drop_small(m: np.ndarray, max_size: int) -> np.ndarray:
    starts, ends = _runs(m)
    if starts.size == 0 or max_size == 0:
        return m.copy()
    comp = _components(starts, ends, m.shape[1])
    sizes = np.bincount(comp, weights=ends - starts)
    keep = (sizes[comp] > max_size).astype(np.int8)
    return _paint(m.shape, starts, ends, keep, np.int8).view(bool)


def remove_small_objects(mask, *, max_size: int) -> np.ndarray:
    """Drop small components, as ``skimage.morphology.remove_small_objects(mask, max_size=max_size)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
    max_size : int
        Components (4-connected, skimage's default ``connectivity=1``) of
        this many elements or fewer are removed; >= 0.

    Returns
    -------
    out : ndarray of bool, shape (h, w)
    """
    return _drop_small(_as_mask(mask), _as_size(max_size))


def remove_small_holes(mask, *, max_size: int) -> np.ndarray:
    """Fill small holes, as ``skimage.morphology.remove_small_holes(mask, max_size=max_size)``.

    Parameters
    ----------
    mask : array_like of bool, shape (h, w)
    max_size : int
        4-connected components of False of this many elements or fewer are
        set True; >= 0.  As in skimage (0.26), a False component touching the
        array's border counts as a hole too.

    Returns
    -------
    out : ndarray of bool, shape (h, w)
    """
    m = _as_mask(mask)
    return ~_drop_small(~m, _as_size(max_size))
