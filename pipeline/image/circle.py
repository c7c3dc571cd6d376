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
        first = np.argmax(m, axis=1)
        last = n - 1 - np.argmax(m[:, ::-1], axis=1)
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
    pos = lum[lum > 0]
    pos = pos[pos < np.inf]
    if pos.size == 0:
        raise RegionError("the frame is black: no image circle to find")
    if level is None:
        level = level_fraction * float(np.median(pos[pos >= np.percentile(pos, 50)]))
    lit = (lum > level) & (lum < np.inf)
    if 1.0 - lit.mean() < min_dark_fraction:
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
