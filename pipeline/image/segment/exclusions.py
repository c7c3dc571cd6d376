"""What the automatic regions never measure, and step 6: the counts of what was excluded and why.

The frame border (:func:`frame_border_px`) and specular hot spots
(:data:`SPECULAR_FACTOR`, :func:`specular_mask`) are excluded from the
segmentation's bands and from the whole-frame fallback region of
:mod:`sunshade.app.auto` alike, so both take them from here.
"""

from __future__ import annotations

import numpy as np

from sunshade.image.segment.classes import Classes, LogLuminance
from sunshade.image.segment.edges import disk_footprint
from sunshade.image.segment.margins import Distances, Margins
from sunshade.image.segment.pairs import Pairs

__all__ = [
    "BORDER_MIN_PX",
    "BORDER_FRACTION",
    "SPECULAR_FACTOR",
    "frame_border_px",
    "specular_mask",
    "excluded_counts",
]


#: The excluded frame border is at least this wide [px] and this fraction of the
#: frame's short side [1].  Why: the outermost rows and columns are where lens
#: falloff is strongest and where the smoothing and the cleaning read an edge
#: that is not there (mirrored by the Gaussian, replicated by the opening and
#: closing); 8 px keeps that out of a small frame, 1 % scales it with a large one.
#: Chosen with the automatic regions (issue 4); no sweep is recorded.
BORDER_MIN_PX = 8.0
BORDER_FRACTION = 0.01

#: A cell brighter than this factor times the lit level (the lit class's median
#: in the segmentation, the frame's median in the fallback region) is a specular
#: hot spot [1], excluded with the two cells around it.  Why 4: diffuse ground's
#: albedo texture stays well within a factor of two of its median (the synthetic
#: scenes' default is 12 % relative spread), while a glint off water, glass or
#: metal is many times brighter and is not the Lambertian reflection the ratio k
#: assumes.  Chosen with the automatic regions (issue 4); no sweep is recorded.
SPECULAR_FACTOR = 4.0


def frame_border_px(width_px: int, height_px: int) -> float:
    """Width of the excluded frame border [px]: max(8 px, 1 % of the short side).

    Parameters
    ----------
    width_px, height_px : int
        The frame's size [px].
    """
    return max(BORDER_MIN_PX, BORDER_FRACTION * min(width_px, height_px))


def specular_mask(luminance: np.ndarray, lit_level: float, factor: float = SPECULAR_FACTOR) -> np.ndarray:
    """(h, w) hot spots: cells above ``factor`` × ``lit_level``, and two cells around them.

    Parameters
    ----------
    luminance : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    lit_level : float
        The lit class's median luminance [DN or file units].
    factor : float
        See :data:`SPECULAR_FACTOR` [1].
    """
    from scipy import ndimage

    hot = (luminance > factor * lit_level) & np.isfinite(luminance)
    return ndimage.binary_dilation(hot, disk_footprint(2)) if hot.any() else hot


def excluded_counts(cells, lum: LogLuminance, cls: Classes, dist: Distances, margins: Margins,
                    specular: np.ndarray, pairs: Pairs, ground=None) -> dict:
    """Step 6: samples excluded by reason, and pairs dropped.

    Parameters
    ----------
    cells : sunshade.image.samples.Samples
        The cells (their clipped, floor and non-finite flags, ``per_cell`` [samples]).
    lum, cls, dist, margins, pairs : LogLuminance, Classes, Distances, Margins, Pairs
        From steps 1, 2, 4 and 5.
    specular : numpy.ndarray
        (h, w) hot-spot cells, from :func:`specular_mask` [bool].
    ground : sunshade.image.segment.ground.Ground, optional
        The sky and outside-the-image-circle cells, counted as ``sky`` and
        ``outside_image_circle``.

    Returns
    -------
    dict
        ``border``, ``specular``, ``clipped``, ``floor``, ``nonfinite``,
        ``penumbra``, ``dark_specks``, ``bright_specks`` (and ``negative``
        for a float file that has any) [samples: a cell
        excluded for a reason excludes all of its samples], then
        ``below_noise_floor_cells`` [cells], ``pairs_dropped_clipped`` and
        ``pairs_dropped_one_sided`` [pairs].
    """
    # lum.inner leaves out a fisheye's outside too: that is counted as outside_image_circle.
    border = ~lum.inner if ground is None else ~lum.inner & ~ground.outside_circle
    penumbra = (cls.lit & (dist.lit_px < margins.lit_px)) | (cls.shadow_core & (dist.shadow_px < margins.shadow_px))
    excluded = {k: v * cells.per_cell for k, v in {
        "border": int(border.sum()),
        "specular": int((specular & ~border).sum()),
        "clipped": int((cells.clipped & ~border & ~specular).sum()),
        "floor": int((cells.floor & ~cells.clipped & ~border).sum()),
        "nonfinite": int((cells.nonfinite & ~border).sum()),
        "penumbra": int(penumbra.sum()),
        "dark_specks": int(cls.dark_specks.sum()),
        "bright_specks": int(cls.bright_specks.sum()),
    }.items()}
    if cells.negative is not None:  # a float file's negative luminances (image.samples)
        excluded["negative"] = int((cells.negative & ~border).sum()) * cells.per_cell
    if ground is not None:
        excluded["sky"] = int((ground.sky & ~border).sum()) * cells.per_cell
        excluded["outside_image_circle"] = int(ground.outside_circle.sum()) * cells.per_cell
    excluded.update(below_noise_floor_cells=int((lum.used & ~lum.positive).sum()),
                    pairs_dropped_clipped=pairs.dropped_clipped,
                    pairs_dropped_one_sided=pairs.dropped_one_sided)
    return excluded
