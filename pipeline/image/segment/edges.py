"""Edge primitives of the segmentation: footprints and bounded distances.

Nothing here knows about classes or pairs: :mod:`sunshade.image.segment.margins`
and the cleaning of :mod:`sunshade.image.segment.classes` build on it.
"""

from __future__ import annotations

import numpy as np

from sunshade.image import ndi

__all__ = [
    "disk_footprint",
    "edt_near_edges",
]


def disk_footprint(radius: int) -> np.ndarray:
    """Disc structuring element of ``radius`` (at least 1) [cells]: :func:`sunshade.image.ndi.disk`."""
    return ndi.disk(max(int(radius), 1))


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
