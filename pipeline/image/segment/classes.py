"""Steps 1–3 of the segmentation: the two classes of a frame, cleaned, and whether they are sun and shade.

1. :func:`log_luminance`: CIE Y of each cell, the usable cells, unusable
   cells filled, Gaussian smoothing in linear units, log10, the frame border,
   Otsu's threshold with the histogram and the separability.
2. :func:`clean_classes`: the raw shadow mask opened and closed (edge-padded),
   small objects and holes dropped, the specks that cleaning changed, the class
   medians and their contrast.
3. :func:`check_split`: the refusals of a frame that looks all lit, all
   shadow, or has no valley between its classes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.errors import RegionError
from sunshade.image import ndi
from sunshade.image.checks import histogram_valley
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.robust import median
from sunshade.image.segment.edges import disk_footprint

__all__ = [
    "NoShadowError",
    "LogLuminance",
    "Classes",
    "log_luminance",
    "clean_classes",
    "check_split",
    "histogram_valley",
]


class NoShadowError(RegionError):
    """The frame shows no sun/shade split to segment (all lit, all shadow, or no valley).

    Its own class so that the app can say what to do instead (give the
    regions) without catching every other region error too.
    """


@dataclass(frozen=True)
class LogLuminance:
    """Step 1: the cells' luminance and Otsu's split of its smoothed log.

    Attributes
    ----------
    luminance
        (h, w) camera luminance of each cell, unsmoothed [DN or file units].
    used
        (h, w) cells whose value enters a mean (no clipped, floor or
        non-finite sample, finite luminance).
    positive
        (h, w) cells whose smoothed luminance is > 0 (has a log).
    log_luminance
        (h, w) float32 smoothed log10 luminance, -inf where not positive [log10 units].
    inner
        (h, w) cells inside the excluded frame border (and inside a fisheye's
        image circle, when ``outside`` was given).
    usable
        ``used & positive & inner``: the cells the threshold is computed on.
    border_px
        Width of the excluded frame border [px].
    threshold_log10
        Otsu's threshold on the usable cells' log luminance [log10 units].
    histogram
        (counts, edges) of the usable cells' log luminance, 128 bins.
    separability
        Otsu's between-class / total variance [1].
    """

    luminance: np.ndarray = field(repr=False)
    used: np.ndarray = field(repr=False)
    positive: np.ndarray = field(repr=False)
    log_luminance: np.ndarray = field(repr=False)
    inner: np.ndarray = field(repr=False)
    usable: np.ndarray = field(repr=False)
    border_px: float
    threshold_log10: float
    histogram: tuple = field(repr=False)
    separability: float


@dataclass(frozen=True)
class Classes:
    """Step 2: the cleaned classes, what cleaning changed, and the class medians.

    Attributes
    ----------
    shadow
        (h, w) the cleaned shadow class.
    lit
        (h, w) the lit class: not shadow and not a dropped dark speck.
    shadow_core
        (h, w) the shadow class less the bright specks cleaning filled.
    dark_specks, bright_specks
        (h, w) dark cells cleaning dropped, bright cells it filled: neither lit
        nor shadow, and the distances are measured to them too.
    n_shadow, n_lit, n_usable
        Usable cells in the shadow class, in the rest, and in all [cells].
    shadow_median_log10, lit_median_log10
        Medians of the usable cells of each class [log10 units] (-inf / +inf
        for an empty class).
    contrast
        ``10 ** (lit - shadow median)`` [1] (inf if a class is empty).
    """

    shadow: np.ndarray = field(repr=False)
    lit: np.ndarray = field(repr=False)
    shadow_core: np.ndarray = field(repr=False)
    dark_specks: np.ndarray = field(repr=False)
    bright_specks: np.ndarray = field(repr=False)
    n_shadow: int
    n_lit: int
    n_usable: int
    shadow_median_log10: float
    lit_median_log10: float
    contrast: float


def _fail_no_shadow(path: str, what: str):
    """Raise the :class:`NoShadowError` of a frame with no usable shadow, saying ``what`` was found.

    Parameters
    ----------
    path : str
        The image file [path].
    what : str
        What the frame looked like [text].
    """
    raise NoShadowError(f"no shadow found automatically: {what}", path=path)


def log_luminance(image, cells, *, border_px: float, smooth: float, luminance: np.ndarray | None = None,
                  outside: np.ndarray | None = None) -> LogLuminance:
    """Step 1: luminance of the cells, smoothed, in log10, split by Otsu's threshold.

    Parameters
    ----------
    image : sunshade.io.decode.Image
        The frame (its path, size and camera matrix).
    cells : sunshade.image.samples.Samples
        Its cells, from :func:`sunshade.image.samples.cell_samples`.
    border_px : float
        Width of the excluded frame border [px].
    smooth : float
        Gaussian sigma of the linear-luminance smoothing [cells]; 0 for none.
    luminance : numpy.ndarray, optional
        (h, w) the cells' camera luminance, if already computed [DN or file units].
    outside : numpy.ndarray, optional
        (h, w) cells outside a fisheye's image circle [bool]: never used, out
        of the threshold's histogram and of the smoothing (the dark ring would
        drag the rim dark), and given their nearest inside cell's smoothed
        value, so that no class edge runs along the rim.

    Raises
    ------
    RegionError
        No usable cell, or fewer than 64 inside the border.
    """
    path = str(image.path)
    y = (camera_to_luminance(cells.rgb, image.camera_to_xyz.astype(np.float32)) if luminance is None
         else luminance)
    bad = cells.rejected | ~np.isfinite(y)
    ring = outside is not None and bool(outside.any())
    if ring:
        bad = bad | outside
    used = ~bad
    if not used.any():
        raise RegionError("no usable samples (all clipped, at the floor or not finite)", path=path)
    ys = _smoothed(np.where(used, y, 0.0), used, smooth)
    if ring:
        from scipy import ndimage

        _, (ri, ci) = ndimage.distance_transform_edt(outside, return_indices=True)
        ys = ys[ri, ci]
    positive = ys > 0
    logy = np.where(positive, np.log10(np.where(positive, ys, 1.0)), -np.inf).astype(np.float32)
    h, w = cells.shape
    bc = int(math.ceil(border_px / cells.unit))
    inner = np.zeros((h, w), dtype=bool)
    inner[bc:h - bc, bc:w - bc] = True
    if ring:
        inner &= ~outside
    usable = used & positive & inner
    if usable.sum() < 64:
        raise RegionError(f"only {int(usable.sum())} usable cells after excluding a {border_px:g}-px "
                          "border and clipped or dark samples; use a larger image", path=path)
    vals = logy[usable]
    from skimage.filters import threshold_otsu

    t = float(threshold_otsu(vals, nbins=256))
    return LogLuminance(luminance=y, used=used, positive=positive, log_luminance=logy, inner=inner,
                        usable=usable, border_px=border_px, threshold_log10=t,
                        histogram=np.histogram(vals, bins=128), separability=_separability(vals, t))


def _smoothed(mean_b: np.ndarray, used: np.ndarray, smooth: float) -> np.ndarray:
    """Gaussian-smoothed cell luminance, its unusable cells filled first.

    Smoothing in linear units is unbiased under noise (log values would bias
    a noisy shadow dark).  An unusable cell takes its nearest usable
    neighbour's value (within 8 cells; the median beyond) so that it does not
    drag the edge.

    Parameters
    ----------
    mean_b : numpy.ndarray
        (h, w) cell luminance, 0 where not used [DN or file units].
    used : numpy.ndarray
        (h, w) cells whose value is usable [bool].
    smooth : float
        Gaussian sigma [cells]; 0 for none.
    """
    bad = ~used
    if bad.any():
        d_fill, idx = ndi.distance_transform(bad, max_distance=8.0, return_indices=True)
        near = np.isfinite(d_fill)
        filled = np.where(near, mean_b[np.maximum(idx[0], 0), np.maximum(idx[1], 0)],
                          float(median(mean_b[used])))
    else:
        filled = mean_b
    from scipy import ndimage

    return ndimage.gaussian_filter(filled, smooth) if smooth > 0 else filled


def _separability(vals: np.ndarray, threshold: float) -> float:
    """Otsu's criterion: between-class over total variance of ``vals`` split at ``threshold`` [1].

    Parameters
    ----------
    vals : numpy.ndarray
        (n,) log luminance of the usable cells [log10 units].
    threshold : float
        The split [log10 units].
    """
    below = vals < threshold
    var_t = float(vals.var())
    return (float(below.mean() * (1 - below.mean()) * (vals[below].mean() - vals[~below].mean()) ** 2)
            / var_t) if var_t > 0 and 0 < below.mean() < 1 else 0.0


def clean_classes(lum: LogLuminance, clipped: np.ndarray, *, smooth: float,
                  min_region_fraction: float) -> Classes:
    """Step 2: the thresholded shadow mask cleaned, and the classes' medians.

    Parameters
    ----------
    lum : LogLuminance
        From :func:`log_luminance`.
    clipped : numpy.ndarray
        (h, w) cells with a clipped sample: bright, whatever their mean [bool].
    smooth : float
        The smoothing sigma [cells]; the opening/closing disc has its radius
        (at least 1).
    min_region_fraction : float
        Shadow components and holes smaller than this fraction of the grid
        (at least 4 cells) are dropped / filled [1].
    """
    from scipy import ndimage

    shadow_raw = (lum.log_luminance < lum.threshold_log10) & ~clipped
    r = max(1, int(round(smooth)))
    fp = disk_footprint(r)
    # Padding by edge replication keeps a shadow that runs off the frame from
    # being eroded at the frame's edge.
    pad = np.pad(shadow_raw, r + 1, mode="edge")
    pad = ndimage.binary_closing(ndimage.binary_opening(pad, fp), fp)
    sh = pad[r + 1:-(r + 1), r + 1:-(r + 1)]
    h, w = sh.shape
    min_cells = max(int(min_region_fraction * h * w), 4)
    sh = ndi.remove_small_objects(sh, min_cells - 1)
    sh = ndi.remove_small_holes(sh, min_cells - 1)
    usable, logy = lum.usable, lum.log_luminance
    n_sh, n_lit = int((sh & usable).sum()), int((~sh & usable).sum())
    med_sh = float(median(logy[sh & usable])) if n_sh else -math.inf
    med_lit = float(median(logy[~sh & usable])) if n_lit else math.inf
    dark_speck = shadow_raw & ~sh
    bright_speck = ~shadow_raw & sh
    return Classes(shadow=sh, lit=~sh & ~dark_speck, shadow_core=sh & ~bright_speck,
                   dark_specks=dark_speck, bright_specks=bright_speck, n_shadow=n_sh, n_lit=n_lit,
                   n_usable=int(usable.sum()), shadow_median_log10=med_sh, lit_median_log10=med_lit,
                   contrast=10 ** (med_lit - med_sh) if n_sh and n_lit else math.inf)


def check_split(path: str, lum: LogLuminance, cls: Classes, *, min_region_fraction: float,
                min_contrast: float, max_valley: float) -> None:
    """Step 3: refuse a frame whose two classes are not sun and shade.

    Parameters
    ----------
    path : str
        The image file [path].
    lum, cls : LogLuminance, Classes
        From :func:`log_luminance` and :func:`clean_classes`.
    min_region_fraction : float
        Each class must cover at least this fraction of the usable cells [1].
    min_contrast : float
        The lit median must be at least this factor above the shadow's [1].
    max_valley : float
        Unless the classes are twice ``min_contrast`` apart, the density at the
        threshold must be at most this fraction of the smaller peak [1].

    Raises
    ------
    NoShadowError
        The frame looks all lit, all shadow, or shows no sun/shade split.
    """
    n_sh, n_lit, n_us = cls.n_shadow, cls.n_lit, cls.n_usable
    if n_sh < min_region_fraction * n_us or n_sh == 0:
        _fail_no_shadow(path, f"the darker class covers {100 * n_sh / n_us:.2f} % of the usable frame "
                       f"after cleaning (need {100 * min_region_fraction:g} %): the frame looks all lit")
    if n_lit < min_region_fraction * n_us or n_lit == 0:
        _fail_no_shadow(path, f"the brighter class covers {100 * n_lit / n_us:.2f} % of the usable frame "
                       f"after cleaning (need {100 * min_region_fraction:g} %): the frame looks all "
                       "shadow, with no sunlit ground to compare")
    # A unimodal histogram (texture of one surface) is split by Otsu too; a
    # real shadow puts the classes a factor apart with a valley between them.
    valley = histogram_valley(*lum.histogram, lum.threshold_log10)
    contrast = cls.contrast
    # The valley test is what tells one surface's broad texture from sun and
    # shade; classes more than twice the minimum contrast apart are not one
    # surface's texture, and a real scene's many materials fill the valley.
    if contrast < min_contrast or (valley > max_valley and contrast < 2 * min_contrast):
        _fail_no_shadow(path, f"the log-luminance histogram shows no sun/shade split: its two Otsu classes "
                       f"are x{contrast:.2f} apart (need x{min_contrast:g}, or x{2 * min_contrast:g} "
                       f"without a valley) and the density at the threshold is "
                       f"{100 * min(valley, 1):.0f} % of the smaller peak (need <= {100 * max_valley:g} %); "
                       "the frame looks all lit or all shadow")
