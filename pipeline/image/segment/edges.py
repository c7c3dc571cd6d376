"""Edge primitives of the segmentation: footprints, bounded distances, the edge profile, penumbra margins.

Nothing here knows about classes or pairs: :mod:`sunshade.image.segment.margins`
and the cleaning of :mod:`sunshade.image.segment.classes` build on it.
"""

from __future__ import annotations

import numpy as np

from sunshade.image import ndi
from sunshade.image.robust import median

__all__ = [
    "disk_footprint",
    "edge_profile",
    "edt_near_edges",
    "crossings_10_90",
    "penumbra_margins",
]


def disk_footprint(radius: int) -> np.ndarray:
    """Disc structuring element of ``radius`` (at least 1) [cells]: ``skimage.morphology.disk``."""
    from skimage.morphology import disk

    return disk(max(int(radius), 1)).astype(bool)


def edge_profile(y, used, signed_px, unit, reach_px):
    """Median luminance vs signed distance to the edge, normalised 0 (shadow) to 1 (lit).

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) luminance of the cells [DN or file units].
    used : numpy.ndarray
        (h, w) cells that enter the profile [bool].
    signed_px : numpy.ndarray
        (h, w) distance to the edge, + on the lit side, - on the shadow side [px].
    unit : float
        Bin width: the side of a cell [px].
    reach_px : float
        Cells up to this distance enter [px]; the outer halves of the reach on
        each side give the 0 and 1 levels.

    Returns
    -------
    tuple or None
        (bin centres [px], normalised median luminance [1]); None with fewer
        than 6 bins of 8 cells, no bin in either outer half, or no step up.
    """
    step = float(unit)
    sel = used & (np.abs(signed_px) <= reach_px)
    d = signed_px[sel]
    v = y[sel]
    if d.size == 0:
        return None
    idx = np.floor(d / step).astype(np.int64)
    lo_i, hi_i = int(idx.min()), int(idx.max())
    order = np.argsort(idx, kind="stable")
    idx_s, v_s = idx[order], v[order]
    starts = np.searchsorted(idx_s, np.arange(lo_i, hi_i + 2))
    centres, meds = [], []
    for j, b in enumerate(range(lo_i, hi_i + 1)):
        a0, a1 = starts[j], starts[j + 1]
        if a1 - a0 >= 8:
            centres.append((b + 0.5) * step)
            meds.append(float(median(v_s[a0:a1])))
    if len(centres) < 6:
        return None
    centres, meds = np.array(centres), np.array(meds)
    far_sh = centres <= -reach_px / 2
    far_lit = centres >= reach_px / 2
    if not far_sh.any() or not far_lit.any():
        return None
    lo, hi = median(meds[far_sh]), median(meds[far_lit])
    if not hi > lo:
        return None
    return centres, (meds - lo) / (hi - lo)


def edt_near_edges(mask: np.ndarray, unit: float, max_px: float):
    """:func:`sunshade.image.ndi.distance_transform` with indices: distances exact out to ``max_px``.

    The transform runs only on the box around the class boundary (a shadow
    covering a third of the frame costs about a third of the whole-frame
    transform); the conventions are its: 0 and its own index at a False
    cell, inf and -1 beyond ``max_px``.

    Parameters
    ----------
    mask : numpy.ndarray
        (h, w) the class whose cells get a distance [bool].
    unit : float
        Side of a cell [px].
    max_px : float
        Distance out to which the transform is exact [px].

    Returns
    -------
    d : numpy.ndarray
        (h, w) distance to the nearest False cell [px].
    idx : numpy.ndarray
        (2, h, w) int64 row and column of that cell [cells].
    """
    return ndi.distance_transform(mask, sampling=unit, max_distance=max_px, return_indices=True)


def crossings_10_90(centres, p):
    """Signed distances of the first crossings of 10 % and 90 % [px], or None.

    Parameters
    ----------
    centres : numpy.ndarray
        (n,) bin centres of an :func:`edge_profile` [px].
    p : numpy.ndarray
        (n,) its normalised luminance [1].
    """
    above10 = np.nonzero(p > 0.1)[0]
    above90 = np.nonzero(p > 0.9)[0]
    if above10.size == 0 or above90.size == 0:
        return None
    d10, d90 = float(centres[above10[0]]), float(centres[above90[0]])
    return d10, max(d90, d10)


def penumbra_margins(crossings, pad):
    """(lit, shadow) margins [px] clearing a disc-edge penumbra centred between the crossings.

    A disc's edge profile rises from 10 % to 90 % over 0.69 of its full
    width w, symmetrically about its midpoint; the detected edge sits where
    the light is the geometric mean of sun and shade, inside the dark half,
    so the lit side needs more margin than the shadow side.

    Parameters
    ----------
    crossings : tuple of float or None
        (d10, d90) from :func:`crossings_10_90` [px]; None gives ``pad`` on both sides.
    pad : float
        Added to each side: the segmented edge's own jitter [px].
    """
    if crossings is None:
        return pad, pad
    d10, d90 = crossings
    half = 0.5 * (d90 - d10) / DISC_10_90
    mid = 0.5 * (d10 + d90)
    return max(mid + half, 0.0) + pad, max(half - mid, 0.0) + pad


#: 10–90 % width of a disc's edge profile over its full width: a shadow's
#: penumbra of full width w rises from 10 % to 90 % over 0.69 w.
DISC_10_90 = 0.69
