"""A fisheye's image circle found in the frame: the lit disc inside the dark surround.

The lens throws a disc of light on the sensor; outside it the frame is
black (only noise and flare).  The disc's rim is taken where the luminance
rises above a small fraction of the frame's typical level, row by row and
column by column, and a circle is fitted to those rim points by least
squares (the algebraic fit of Kåsa, refined once without outliers).

References
----------
.. [1] Kåsa, I. "A circle fitting procedure and its error analysis", IEEE
   Trans. Instrum. Meas. IM-25 (1976).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sunshade.errors import RegionError

__all__ = [
    "ImageCircle",
    "detect_image_circle",
]


@dataclass(frozen=True)
class ImageCircle:
    """A detected image circle.

    Attributes
    ----------
    cx, cy, radius
        Centre and radius [px] (pixel edges at integers).
    rim_points
        Rim points the fit kept [1].
    rms_px
        RMS distance of those points from the circle [px].
    """

    cx: float
    cy: float
    radius: float
    rim_points: int
    rms_px: float

    def as_dict(self) -> dict:
        return {"cx_px": self.cx, "cy_px": self.cy, "radius_px": self.radius,
                "rim_points": self.rim_points, "rms_px": self.rms_px}


def _kasa(x, y):
    a = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    (p, q, r), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = p / 2, q / 2
    return cx, cy, float(np.sqrt(max(r + cx * cx + cy * cy, 0.0)))


def _first_true(m: np.ndarray, block: int = 64) -> np.ndarray:
    """``np.argmax(m, axis=0)`` of a boolean ``m``: each column's first True (0 where it has none).

    Scans blocks of ``block`` rows only until every column with a True has met it, and
    copies nothing: argmax along a strided axis (a column, or a row read backwards)
    copies the array first, 3–7 ms per scan of a 24 MP bracket's 6 M tiles.
    """
    first = np.zeros(m.shape[1], dtype=np.intp)
    todo = m.any(axis=0)
    for r0 in range(0, m.shape[0], block):
        if not todo.any():
            break
        rows = m[r0:r0 + block]
        hit = rows.any(axis=0)
        hit &= todo
        if hit.any():
            cols = np.flatnonzero(hit)
            first[cols] = r0 + np.argmax(rows[:, cols], axis=0)
            todo &= ~hit
    return first


def _first_in_rows(m: np.ndarray) -> np.ndarray:
    """``np.argmax(m, axis=1)`` of a boolean ``m``, by the cheaper of two scans.

    Along rows that lie in memory (forwards or backwards) argmax itself is the cheaper
    (its copy of a reversed frame included); down columns the block scan.
    """
    if abs(m.strides[1]) == m.itemsize:
        return np.argmax(m, axis=1)
    return _first_true(m.T)


def _rim_points(lit: np.ndarray, lum: np.ndarray):
    """Rim points (x, y) of the lit disc: where each row and column enters and leaves it.

    The first lit pixel of a row is only partly lit: its share (its value over
    the value two pixels further in) puts the rim inside it, to a fraction of a pixel.
    """
    xs, ys = [], []
    for axis in (1, 0):
        m = lit if axis == 1 else lit.T
        v = lum if axis == 1 else lum.T
        n = m.shape[1]
        any_lit = m.any(axis=1)
        first = _first_in_rows(m)
        last = n - 1 - _first_in_rows(m[:, ::-1])
        idx = np.nonzero(any_lit & (last - first >= 4))[0]
        f, l_ = first[idx], last[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            share_f = np.clip(v[idx, f] / v[idx, f + 2], 0.0, 1.0)
            share_l = np.clip(v[idx, l_] / v[idx, l_ - 2], 0.0, 1.0)
        # A rim on the frame's edge is the frame's, not the lens's.
        for edge, keep in ((f + 1.0 - share_f, f > 0), (l_ + share_l, l_ < n - 1)):
            keep = keep & np.isfinite(edge)
            u, w = edge[keep], idx[keep] + 0.5
            if axis == 1:
                xs.append(u)
                ys.append(w)
            else:
                xs.append(w)
                ys.append(u)
    return np.concatenate(xs), np.concatenate(ys)


def _upper_median(flat: np.ndarray, n_low: int, n_pos: int) -> float:
    """The median of the upper half of the positive finite values, by partition of the whole frame.

    Bit for bit ``np.median(pos[pos >= np.percentile(pos, 50)])`` with ``pos`` the
    positive finite values of ``flat`` (``n_low`` of ``flat`` are <= 0, ``n_pos`` positive
    and finite; the rest +inf or NaN, which a partition puts last), without copying
    ``pos`` out (two boolean masks and copies) nor partitioning it at two ranks at once
    (numpy's percentile), about 4x faster on a 24 MP bracket's tiles.
    """
    lo = (n_pos - 1) // 2
    k = n_low + lo
    p = np.partition(flat, k)
    x0 = p[k]
    upper = p[k + 1:]
    # The percentile's two ranks lo and lo + 1 (the least value above rank lo, NaN aside:
    # fmin skips it, and +inf only comes up when no positive value is above rank lo).
    x1 = np.fmin.reduce(upper) if n_pos > 1 else x0
    # numpy's own interpolation on the same two values with the same weight (0 or 1/2).
    p50 = np.percentile(np.array([x0, x1] if n_pos % 2 == 0 else [x0], dtype=flat.dtype), 50)
    # The interpolation is monotone: p50 in [x0, x1].  Above x0, the selection is ranks
    # lo + 1 on; at x0, the values tied with x0 below rank lo come in too.
    start = lo + 1 if p50 > x0 else int(np.count_nonzero(p[:k] < x0)) - n_low
    m = n_pos - start
    # Ranks start + m // 2 (and the one below for even m) are >= lo: at lo it is x0,
    # above it they are in ``upper`` (its ranks are lo + 1 on).
    j = start + m // 2 - (lo + 1)
    if j < 0:
        return float(x0)
    # Two ranks at once (j and its neighbour): numpy's single-rank partition (SIMD
    # quickselect) takes ~8x longer on what the first partition left of a frame's tiles.
    upper.partition([j - 1, j] if j > 0 else [j, j + 1] if j + 1 < upper.size else j)
    hi = upper[j]
    if m % 2:
        return float(hi)
    below = x0 if j == 0 else upper[j - 1]
    # np.median's mean of its two middle values, in the values' own float type.
    return float(np.mean(np.array([below, hi], dtype=flat.dtype)))


def detect_image_circle(luminance, *, level_fraction: float = 0.02, min_dark_fraction: float = 0.02,
                        level: float | None = None) -> ImageCircle | None:
    """The image circle of a fisheye frame, or None when the frame has no dark surround.

    Parameters
    ----------
    luminance
        (H, W) linear luminance [any unit].
    level_fraction
        The disc is where the luminance exceeds this fraction of its median
        over the frame's lit part [1].
    min_dark_fraction
        Below this share of dark pixels the frame is filled by the image (a
        full-frame fisheye or a rectilinear lens): None [1].
    level
        The disc is where the luminance exceeds this [the luminance's unit],
        instead of ``level_fraction`` of the median: for a caller that knows
        the dark surround's own level (its flare and noise).

    Returns
    -------
    ImageCircle or None

    Raises
    ------
    RegionError
        The frame is dark, or the rim points do not lie on a circle.
    """
    lum = np.asarray(luminance)
    if lum.dtype.kind != "f":
        lum = lum.astype(np.float64)
    # In its own float type (a raw frame's float32: no float64 copy of the frame); lum > 0
    # leaves NaN out, and +inf is no level.
    flat = lum.ravel()
    n_low = int(np.count_nonzero(flat <= 0))
    n_inf = int(np.count_nonzero(flat == np.inf))
    n_pos = int(np.count_nonzero(flat > 0)) - n_inf
    if n_pos == 0:
        raise RegionError("the frame is black: no image circle to find")
    if level is None:
        level = level_fraction * _upper_median(flat, n_low, n_pos)
    lit = lum > level
    if n_inf:
        lit &= lum < np.inf
    if 1.0 - np.count_nonzero(lit) / lit.size < min_dark_fraction:
        return None
    x, y = _rim_points(lit, lum)
    if x.size < 8:
        raise RegionError(f"only {x.size} rim points of the image circle: give the circle explicitly")
    cx, cy, r = _kasa(x, y)
    for _ in range(2):
        res = np.hypot(x - cx, y - cy) - r
        keep = np.abs(res) <= max(3.0, 3.0 * float(np.median(np.abs(res))) * 1.4826)
        x, y = x[keep], y[keep]
        cx, cy, r = _kasa(x, y)
    rms = float(np.sqrt(np.mean((np.hypot(x - cx, y - cy) - r) ** 2)))
    if not r > 0 or rms > 0.05 * r:
        raise RegionError(f"the lit area is not a disc (rim scatter {rms:.3g} px around radius {r:.4g} px): "
                          "give the circle explicitly")
    return ImageCircle(float(cx), float(cy), float(r), int(x.size), rms)
