"""What of a frame is ground: not the sky, not outside a fisheye's image circle.

A cast shadow is measured with both sides on the ground.  Two parts of a
photograph are never ground, and their edges look like shadow edges to a
threshold:

* **outside a fisheye's image circle** (:func:`image_circle`): four dark
  corners around a lit disc, the disc's rim found and fitted by
  :func:`sunshade.image.circle.detect_image_circle`, everything beyond a
  margin inside it excluded.  It is found before the classes
  (:func:`sunshade.image.segment.classes.log_luminance` leaves it out of the
  threshold), so the dark ring makes no class edge at all;
* **the sky** (:func:`sky_mask`): a region touching the top of the frame (or
  a fisheye's upper rim) that is smooth (its local texture under half the
  ground's at the bottom of the frame: shadowed ground has the lit ground's
  texture, the sky has none), bluer than the lit ground, and brighter than
  shadowed ground (the sky is 1/albedo times brighter than the ground it
  lights), clipped cells joining it.

Both are conservative: what they miss, the tests of the edges themselves
(:mod:`sunshade.image.segment.evidence`) still reject.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.errors import RegionError
from sunshade.image import ndi
from sunshade.image.circle import detect_image_circle
from sunshade.image.robust import MAD_TO_SIGMA, median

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
                 margin_fraction: float = 0.015, margin_cells: float = 2.0):
    """A fisheye's image circle, if the frame has one: (cx, cy, radius) [px] and the cells outside it.

    The circle is found by :func:`sunshade.image.circle.detect_image_circle`
    (the one implementation, shared with the sky brackets) on the cells'
    luminance, and kept only if it is a fisheye's: the frame's four corners
    dark and outside it, its centre near the frame's, its radius at least
    a third of the short side.

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    used : numpy.ndarray
        (h, w) cells whose value is usable [bool] (clipped cells count as lit).
    unit_px : float
        Side of a cell [px].
    dark_fraction : float
        Each corner's median is at most this fraction of the frame's 90th
        percentile, or there is no dark surround [1].  Why 0.1: the dark ring
        of a fisheye holds only flare, a few per cent of the ground's signal.
        The rim itself is taken at three times the ring's level (and six of
        its noise's sd above it), under a cast shadow's 1/k of the lit ground.
    margin_fraction, margin_cells : float
        Cells beyond ``radius − (margin_fraction · radius + margin_cells cells)``
        are outside [1, cells]: the lens's falloff and flare at the rim, and
        the rim's mixed cells, are no ground.

    Returns
    -------
    circle : tuple or None
        (cx, cy, radius) [px]; None when the frame has no dark surround or it
        is not a fisheye's circle.
    outside : numpy.ndarray
        (h, w) cells outside the circle less the margin [bool]; all False without one.
    """
    h, w = y.shape
    none = (None, np.zeros((h, w), dtype=bool))
    finite = np.isfinite(y)
    if int((used & finite).sum()) < 64:
        return none
    lum = np.where(finite, y, 0.0)
    pos = lum[finite & (lum > 0)]
    if pos.size == 0:
        return none
    ch, cw = max(h // 20, 1), max(w // 20, 1)
    corners = np.concatenate([c.ravel() for c in (lum[:ch, :cw], lum[:ch, -cw:], lum[-ch:, :cw], lum[-ch:, -cw:])])
    # Cheap first: a fisheye's circle leaves the four corners dark, each of them.  The brightest
    # cell bounds the 90th percentile, so corners bright against it need no percentile.
    corner_max = max(float(median(c)) for c in np.split(corners, 4))
    if corner_max > dark_fraction * float(pos.max()):
        return none
    bright = float(np.percentile(pos, 90))
    if corner_max > dark_fraction * bright:
        return none
    ring = float(median(corners))
    from scipy import ndimage

    # The rim is found cell by cell: a 5 x 5 median takes out the dark ring's noise (a
    # high-ISO frame's flare is mostly noise) and keeps the rim where it is.
    smooth = ndimage.median_filter(lum, size=5, mode="nearest")
    c_s = np.concatenate([c.ravel() for c in (smooth[:ch, :cw], smooth[:ch, -cw:], smooth[-ch:, :cw],
                                               smooth[-ch:, -cw:])])
    ring_sd = MAD_TO_SIGMA * float(median(np.abs(c_s - median(c_s))))
    # The rim: well above the ring's flare and its noise, well below the ground (a cast
    # shadow on it is at 1/k of the lit ground, k ~ 2-10).
    level = max(3.0 * ring, ring + 6.0 * ring_sd, 0.02 * bright)
    try:
        found = detect_image_circle(smooth, level=level)
    except RegionError:
        return none
    if found is None:
        return none
    cx, cy, r = found.cx, found.cy, found.radius
    short = min(h, w)
    corner_r = np.hypot(np.array([0.0, w, 0.0, w]) - cx, np.array([0.0, 0.0, h, h]) - cy)
    if not (abs(cx - w / 2) < 0.15 * short and abs(cy - h / 2) < 0.15 * short and r > short / 3
            and np.all(corner_r > r)):
        return none
    yy = (np.arange(h) + 0.5)[:, None]
    xx = (np.arange(w) + 0.5)[None, :]
    outside = np.hypot(xx - cx, yy - cy) > r - (margin_fraction * r + margin_cells)
    u = float(unit_px)
    return (cx * u, cy * u, r * u), outside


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


#: The reference ground is the lowest part of the ground region: this fraction of
#: its rows [1].  Why: a photograph of a shadow on the ground has the ground nearest
#: the camera at the bottom, whatever else (a lake, the sky) its upper part shows.
GROUND_REFERENCE_ROWS = 0.4


#: A clear sky is at least this much bluer than sunlit ground, in ln(B/R) [1].  Why 0.3:
#: a 10000-16000 K sky over ground lit by a 5000-6000 K sun and that sky is 0.5-0.7 bluer
#: in the cameras' own channels (the synthetic scenes: 0.6); ground materials at the top of
#: a frame are rarely that much bluer than the ground at its bottom.
CLEAR_SKY_BLUER = 0.3

#: Cells beside an edge whose local texture (:func:`local_texture`) the edge raises [cells].
SKY_EDGE_CELLS = 5


def sky_mask(y: np.ndarray, rgb: np.ndarray, used: np.ndarray, clipped: np.ndarray, lit: np.ndarray,
             shadow: np.ndarray, inner: np.ndarray, *, min_fraction: float = 0.01) -> np.ndarray:
    """(h, w) cells taken for sky: smooth, bluer than the lit ground, brighter than its shade, at the top.

    The reference is the ground at the bottom of the region
    (:data:`GROUND_REFERENCE_ROWS`): its texture, both classes together (a
    cast shadow keeps the texture of its surface), and its colour, the lit
    class's if it holds a quarter of those cells, else the shadow class's
    there (the ground there in shade, an overcast frame, or one whose lit
    class is the sky and its reflection on water); colours are ratios of
    sums (a noisy cell's own ratio is biased).  Sky cells are smooth (texture under
    half the ground's, or under twice the ground's for a sky
    :data:`CLEAR_SKY_BLUER` bluer than sunlit ground: at high ISO noise is
    most of both), bluer (ln B/R 0.05 above sunlit ground, or above the
    shaded ground: a grey ground in shade has the sky's own colour, and that
    sky is not found) and brighter than the
    shadow class's median twice over; clipped cells join them.  The sky is their regions that
    touch the region's top in some column (the top of the frame, or the
    upper rim of a fisheye's image circle).

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    rgb : numpy.ndarray
        (h, w, 3) camera RGB of the cells.
    used, clipped, lit, shadow, inner : numpy.ndarray
        (h, w) usable cells, cells with a clipped sample, the two classes and
        the cells of the region (inside the frame border and the image circle) [bool].
    min_fraction : float
        A sky region covers at least this fraction of the frame [1].

    Returns
    -------
    numpy.ndarray
        (h, w) [bool]; all False when nothing qualifies.
    """
    from scipy import ndimage

    h, w = y.shape
    # Colours are ratios of sums over all usable cells: at high ISO a shadow's red channel
    # is often below zero in a cell, and keeping only positive cells would redden it.
    finite = np.isfinite(rgb)  # its three channels and-ed as columns: np.all over a last axis of 3 is slow
    valid = used & inner & np.isfinite(y) & finite[..., 0] & finite[..., 1] & finite[..., 2]
    good = valid & (y > 0)
    none = np.zeros((h, w), dtype=bool)
    rows = np.nonzero(inner.any(axis=1))[0]
    if rows.size < 8:
        return none
    low = np.zeros((h, w), dtype=bool)
    low[int(rows[-1] + 1 - GROUND_REFERENCE_ROWS * (rows[-1] + 1 - rows[0])):] = True
    ref = good & low
    if ref.sum() < 50:
        return none
    ref_lit = ref & lit
    sunlit = ref_lit.sum() >= max(50, 0.25 * ref.sum())
    ref_shade = ref & shadow
    ref_colour = ref_lit if sunlit else (ref_shade if ref_shade.sum() >= 50 else ref)
    ref_sh = good & shadow
    # The colour over the texture's 5-cell window: one cell's ln(B/R) is noisy at high ISO.
    b_sum = np.where(valid, rgb[..., 2], 0.0).astype(np.float64)
    r_sum = np.where(valid, rgb[..., 0], 0.0).astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        blue = np.log(ndimage.uniform_filter(b_sum, 5) / ndimage.uniform_filter(r_sum, 5))
        blue_ref = float(np.log(b_sum[ref_colour].sum() / r_sum[ref_colour].sum()))
    blue = np.where(good & np.isfinite(blue), blue, -np.inf)
    if not math.isfinite(blue_ref):
        return none
    shade = float(median(y[ref_sh])) if ref_sh.sum() >= 50 else 0.0
    # Bluer than sunlit ground; without any at the bottom (the ground there in shade, or an
    # overcast frame) bluer than the ground the sky alone lights: the sky's light is that
    # light's colour over the albedo's, which is warm for soil, asphalt, wood and plants.  (A
    # grey ground in shade under it has the sky's colour: that sky is not found, and its
    # edges are left to the edge tests.)
    bluer = blue > blue_ref + 0.05
    sky_like = good & bluer & (y > 2.0 * shade)
    # The region's top in each column: the frame's top row inside the border, or a
    # fisheye's upper rim.
    cols = np.nonzero(inner.any(axis=0))[0]
    first = np.argmax(inner[:, cols], axis=0)
    top = np.zeros((h, w), dtype=bool)
    for dr in range(3):
        top[np.minimum(first + dr, h - 1), cols] = True
    top &= inner
    eight = np.ones((3, 3), dtype=bool)
    min_cells = min_fraction * h * w
    # The candidates below are sky-like (or clipped) cells, opened: each of their regions lies
    # inside one region of the sky-like and clipped cells.  Without such a region that
    # touches the top and is large enough, none of theirs is, and the texture is not needed.
    if not _top_regions(sky_like | (clipped & inner), top, min_cells, eight)[1]:
        return none
    logy = np.log10(np.where(good, y, 1.0))
    tex = local_texture(logy, good)
    tex_ref = float(median(tex[ref]))
    smooth = tex < 0.5 * tex_ref
    if sunlit:
        # At high ISO the noise is most of any texture, the sky's and the ground's alike (the
        # sky is no brighter than sunlit ground, its noise as large): a clear sky, far bluer
        # than the sunlit ground, needs only not to be much more textured than the ground.
        smooth |= (tex < 2.0 * tex_ref) & (blue > blue_ref + CLEAR_SKY_BLUER)
    cand = sky_like & smooth
    cand |= clipped & inner
    cand = ndi.square_opening(cand)
    lab, keep = _top_regions(cand, top, min_cells, eight)
    if not keep:
        return none
    sky = np.isin(lab, keep)
    # Clipped cells alone (a sunlit white wall at the top) are no sky.
    if not (sky & ~clipped).any():
        return none
    sky = ndi.square_closing(sky, iterations=2)
    sky = ndi.fill_holes(sky)
    # Up to its edge: the texture (a 5-cell mean of a 3-cell high-pass, then the opening)
    # is high for SKY_EDGE_CELLS cells beside any edge, the skyline's too; so the sky grows
    # into the cells there that have its colour and brightness, and stops at the dark class
    # and at the sunlit ground.
    sky = ndimage.binary_dilation(sky, iterations=SKY_EDGE_CELLS, mask=sky_like & lit & ~shadow)
    return sky & inner


def _top_regions(mask: np.ndarray, top: np.ndarray, min_cells: float, structure: np.ndarray):
    """Labels of ``mask``'s regions and those of them that touch ``top`` with ``min_cells`` cells or more.

    Parameters
    ----------
    mask, top : numpy.ndarray
        (h, w) the cells, and the region's top rows [bool].
    min_cells : float
        Fewest cells of a region kept [cells].
    structure : numpy.ndarray
        The connectivity of ``scipy.ndimage.label``.

    Returns
    -------
    labels : numpy.ndarray
        (h, w) int labels (0 off ``mask``).
    keep : list of int
        The labels kept, in increasing order.
    """
    from scipy import ndimage

    lab, n = ndimage.label(mask, structure=structure)
    if n == 0:
        return lab, []
    touching = np.unique(lab[top & (lab > 0)])
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    return lab, [i for i in touching if sizes[i] >= min_cells]


def find_ground(y: np.ndarray, rgb: np.ndarray, used: np.ndarray, clipped: np.ndarray, lit: np.ndarray,
                shadow: np.ndarray, inner: np.ndarray, circle: tuple | None, outside: np.ndarray) -> Ground:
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
    circle, outside : tuple or None, numpy.ndarray
        A fisheye's image circle and the cells outside it, from :func:`image_circle`.

    Returns
    -------
    Ground
    """
    inside = ~outside
    sky = sky_mask(y, rgb, used & inside, clipped & inside, lit & inside, shadow & inside, inner & inside)
    return Ground(mask=inside & ~sky, sky=sky, outside_circle=outside, circle=circle)
