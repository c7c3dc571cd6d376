"""What of a frame is ground: not the sky, not outside a fisheye's image circle.

A cast shadow is measured with both sides on the ground.  Two parts of a
photograph are never ground, and their edges look like shadow edges to a
threshold:

* **outside a fisheye's image circle** (:func:`image_circle`): dark corners
  joined into one region whose boundary is a circle.  The circle is fitted
  to the boundary with RANSAC (``skimage.measure.ransac`` with a
  ``CircleModel``), and everything beyond a margin inside it is excluded;
* **the sky** (:func:`sky_mask`): a region touching the top of the frame that
  is smooth (its local texture under half the ground's: shadowed ground has
  the lit ground's texture, the sky has none), bluer than the lit ground, and
  brighter than shadowed ground (the sky is 1/albedo times brighter than the
  ground it lights), clipped cells joining it.

Both are conservative: what they miss, the tests of the edges themselves
(:mod:`sunshade.image.segment.evidence`) still reject.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sunshade.image.robust import median

__all__ = [
    "Ground",
    "find_ground",
    "image_circle",
    "sky_mask",
    "local_texture",
]


@dataclass(frozen=True)
class Ground:
    """The cells that show ground, and what was taken out.

    Attributes
    ----------
    mask
        (h, w) ground cells [bool].
    sky
        (h, w) cells taken for sky [bool].
    outside_circle
        (h, w) cells outside (or at the edge of) a fisheye's image circle [bool].
    circle
        (cx, cy, radius) of the image circle [px], or None.
    """

    mask: np.ndarray = field(repr=False)
    sky: np.ndarray = field(repr=False)
    outside_circle: np.ndarray = field(repr=False)
    circle: tuple | None = None

    def as_dict(self, per_cell: int) -> dict:
        return {"sky_samples": int(self.sky.sum()) * per_cell,
                "outside_image_circle_samples": int(self.outside_circle.sum()) * per_cell,
                "image_circle_px": None if self.circle is None else [float(v) for v in self.circle]}


def image_circle(y: np.ndarray, used: np.ndarray, unit_px: float, *, dark_fraction: float = 0.1,
                 seed: int = 0):
    """A fisheye's image circle, if the frame has one: (cx, cy, radius) [px] and the cells outside it.

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    used : numpy.ndarray
        (h, w) cells whose value is usable [bool].
    unit_px : float
        Side of a cell [px].
    dark_fraction : float
        Cells under this fraction of the frame's 90th-percentile luminance are dark [1].
    seed : int
        Seed of RANSAC's sampling.

    Returns
    -------
    circle : tuple or None
        (cx, cy, radius) [px]; None when the four corners are not all dark or
        the dark region's edge is no circle.
    outside : numpy.ndarray
        (h, w) cells outside the circle less a margin of 1.5 % of its radius
        and two cells (its lens falloff and flare) [bool]; all False without one.
    """
    from scipy import ndimage

    h, w = y.shape
    none = (None, np.zeros((h, w), dtype=bool))
    good = used & np.isfinite(y)
    if good.sum() < 64:
        return none
    ref = float(np.percentile(y[good], 90))
    dark = ~good | (y < dark_fraction * ref)
    ch, cw = max(h // 20, 1), max(w // 20, 1)
    corners = [dark[:ch, :cw], dark[:ch, -cw:], dark[-ch:, :cw], dark[-ch:, -cw:]]
    if min(float(c.mean()) for c in corners) < 0.9:
        return none
    lab, _ = ndimage.label(dark, structure=np.ones((3, 3), dtype=bool))
    ids = np.unique(np.concatenate([c.ravel() for c in (lab[:ch, :cw], lab[:ch, -cw:], lab[-ch:, :cw],
                                                          lab[-ch:, -cw:])]))
    outside = np.isin(lab, ids[ids > 0])
    edge = outside & ~ndimage.binary_erosion(outside, border_value=1)
    edge[[0, -1], :] = False
    edge[:, [0, -1]] = False
    rr, cc = np.nonzero(edge)
    if rr.size < 20:
        return none
    pts = np.column_stack([(cc + 0.5) * unit_px, (rr + 0.5) * unit_px])
    from skimage.measure import CircleModel, ransac

    model, inliers = ransac(pts, CircleModel, min_samples=3, residual_threshold=2.0 * unit_px,
                            max_trials=200, rng=seed)
    if model is None or inliers is None or inliers.mean() < 0.6:
        return none
    cx, cy, r = (float(v) for v in (*model.center, model.radius))
    if not (abs(cx - w * unit_px / 2) < 0.15 * min(h, w) * unit_px
            and abs(cy - h * unit_px / 2) < 0.15 * min(h, w) * unit_px and r > 0.15 * min(h, w) * unit_px):
        return none
    yy = (np.arange(h) + 0.5)[:, None] * unit_px
    xx = (np.arange(w) + 0.5)[None, :] * unit_px
    beyond = np.hypot(xx - cx, yy - cy) > r - (0.015 * r + 2.0 * unit_px)
    return (cx, cy, r), beyond


def local_texture(log_y: np.ndarray, good: np.ndarray, *, size: int = 5) -> np.ndarray:
    """(h, w) local texture: the mean |log10 y − its 3×3 mean| over a ``size``² window [log10 units].

    Parameters
    ----------
    log_y : numpy.ndarray
        (h, w) log10 luminance of the cells (finite where ``good``) [log10 units].
    good : numpy.ndarray
        (h, w) cells with a value [bool].
    size : int
        Side of the averaging window [cells].
    """
    from scipy import ndimage

    v = np.where(good, log_y, 0.0).astype(np.float64)
    g = good.astype(np.float64)
    wsum = np.maximum(ndimage.uniform_filter(g, 3), 1e-9)
    hp = np.abs(v - ndimage.uniform_filter(v, 3) / wsum) * g
    return ndimage.uniform_filter(hp, size) / np.maximum(ndimage.uniform_filter(g, size), 1e-9)


def sky_mask(y: np.ndarray, rgb: np.ndarray, used: np.ndarray, clipped: np.ndarray, lit: np.ndarray,
             shadow: np.ndarray, inner: np.ndarray, *, min_fraction: float = 0.01) -> np.ndarray:
    """(h, w) cells taken for sky: smooth, bluer than the lit ground, brighter than its shade, at the top.

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    rgb : numpy.ndarray
        (h, w, 3) camera RGB of the cells.
    used, clipped, lit, shadow, inner : numpy.ndarray
        (h, w) usable cells, cells with a clipped sample, the two classes and
        the cells inside the frame border [bool].
    min_fraction : float
        A sky region covers at least this fraction of the frame [1].

    Returns
    -------
    numpy.ndarray
        (h, w) [bool]; all False when nothing qualifies.
    """
    from scipy import ndimage

    h, w = y.shape
    good = used & np.isfinite(y) & (y > 0) & np.all(rgb > 0, axis=-1)
    none = np.zeros((h, w), dtype=bool)
    # The reference ground: the lower half of the frame (the sky is above the horizon).
    low = np.zeros((h, w), dtype=bool)
    low[h // 2:] = True
    ref_lit = good & lit & low & inner
    ref_sh = good & shadow & inner
    if ref_lit.sum() < 50:
        return none
    logy = np.log10(np.where(good, y, 1.0))
    tex = local_texture(logy, good)
    blue = np.log(np.where(good, rgb[..., 2], 1.0) / np.where(good, rgb[..., 0], 1.0))
    tex_ref = float(median(tex[ref_lit]))
    blue_ref = float(median(blue[ref_lit]))
    shade = float(median(y[ref_sh])) if ref_sh.sum() >= 50 else 0.0
    cand = good & (tex < 0.5 * tex_ref) & (blue > blue_ref + 0.05) & (y > 2.0 * shade)
    cand |= clipped
    cand = ndimage.binary_opening(cand, structure=np.ones((3, 3), dtype=bool))
    lab, n = ndimage.label(cand, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        return none
    top = np.nonzero(inner.any(axis=1))[0]
    row0 = int(top[0]) if top.size else 0
    touching = np.unique(lab[row0:row0 + 3][lab[row0:row0 + 3] > 0])
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    keep = [i for i in touching if sizes[i] >= min_fraction * h * w]
    if not keep:
        return none
    sky = np.isin(lab, keep)
    # Clipped cells alone (a sunlit white wall at the top) are no sky.
    if not (sky & ~clipped).any():
        return none
    sky = ndimage.binary_closing(sky, structure=np.ones((3, 3), dtype=bool), iterations=2)
    return ndimage.binary_fill_holes(sky)


def find_ground(y: np.ndarray, rgb: np.ndarray, used: np.ndarray, clipped: np.ndarray, lit: np.ndarray,
                shadow: np.ndarray, inner: np.ndarray, unit_px: float) -> Ground:
    """The ground cells of a frame: neither outside a fisheye's image circle nor sky.

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    rgb : numpy.ndarray
        (h, w, 3) camera RGB of the cells.
    used, clipped, lit, shadow, inner : numpy.ndarray
        (h, w) usable cells, cells with a clipped sample, the two classes and
        the cells inside the frame border [bool].
    unit_px : float
        Side of a cell [px].

    Returns
    -------
    Ground
    """
    circle, outside = image_circle(y, used, unit_px)
    inside = ~outside
    sky = sky_mask(y, rgb, used & inside, clipped & inside, lit & inside, shadow & inside, inner & inside)
    return Ground(mask=inside & ~sky, sky=sky, outside_circle=outside, circle=circle)
