"""Step 4 of the segmentation: distances to the shadow edge and the penumbra margins.

The distances come from bounded transforms (:func:`class_distances`), exact
out to the distance asked for and recomputed further out only when a later
step needs it.  The margins are either the flag's, or measured
(:func:`edge_margins`): the edge profile's 10 % and 90 % crossings, with the
profile's reach doubled until the margins they imply fit in half of it.  A
shadow too thin for a full band past its margin gets a shorter band.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import numpy as np

from sunshade.concurrency import TWO_THREAD_MIN_CELLS, parallel, threads
from sunshade.image.segment.classes import Classes, LogLuminance
from sunshade.image.segment.edges import crossings_10_90, edge_profile, edt_near_edges, penumbra_margins

__all__ = [
    "Distances",
    "Margins",
    "class_distances",
    "edge_margins",
    "reach_bounds_px",
]


@dataclass(frozen=True)
class Distances:
    """Distances of each class's cells to the other side of the edge, exact out to ``reach_px``.

    Attributes
    ----------
    lit_px, shadow_px
        (h, w) distance of each lit / shadow-core cell to the nearest cell
        outside its class [px]: 0 outside the class, inf beyond ``reach_px``.
    lit_nearest, shadow_nearest
        (2, h, w) int64 row and column of that nearest cell [cells] (-1 beyond ``reach_px``).
    reach_px
        Distance out to which the transforms are exact [px].
    """

    lit_px: np.ndarray = field(repr=False)
    lit_nearest: np.ndarray = field(repr=False)
    shadow_px: np.ndarray = field(repr=False)
    shadow_nearest: np.ndarray = field(repr=False)
    reach_px: float


@dataclass(frozen=True)
class Margins:
    """The penumbra margins on each side of the edge and the band beyond them.

    Attributes
    ----------
    lit_px, shadow_px
        Margin on the lit and on the shadow side [px].
    band_px
        Depth of the measured bands beyond the margins [px] (shortened for a
        thin shadow).
    width_px
        Measured 10–90 % width of the edge profile [px] (None if not measured).
    source
        ``"flag"`` or ``"measured"``.
    profile
        (distance_px, normalised_luminance) of the edge profile, () if none.
    """

    lit_px: float
    shadow_px: float
    band_px: float
    width_px: float | None
    source: str
    profile: tuple = field(repr=False)


def reach_bounds_px(unit_px: float) -> tuple[float, float]:
    """First and largest reach of the edge profile [px].

    Parameters
    ----------
    unit_px : float
        Side of a segmentation cell [px].

    Returns
    -------
    first, cap : float
        16 px (at least 8 cells) to start with; 128 px (at least 16 cells) at
        most: beyond it the profile is that of other edges in the scene, not of
        this penumbra.
    """
    return max(16.0, 8.0 * unit_px), max(128.0, 16.0 * unit_px)


def class_distances(lit: np.ndarray, shadow_core: np.ndarray, unit_px: float,
                    reach_px: float) -> Distances:
    """Bounded distance transforms of the lit class and of the shadow core.

    Parameters
    ----------
    lit, shadow_core : numpy.ndarray
        (h, w) the two classes [bool].
    unit_px : float
        Side of a cell [px].
    reach_px : float
        Distance out to which the transforms are exact [px].
    """
    if lit.size >= TWO_THREAD_MIN_CELLS and threads() >= 2:
        # Two independent transforms of whole-grid numpy passes: two threads.
        (d_l, i_l), (d_s, i_s) = parallel(partial(edt_near_edges, lit, unit_px, reach_px),
                                          partial(edt_near_edges, shadow_core, unit_px, reach_px))
    else:
        (d_l, i_l), (d_s, i_s) = (edt_near_edges(lit, unit_px, reach_px),
                                  edt_near_edges(shadow_core, unit_px, reach_px))
    return Distances(lit_px=d_l, lit_nearest=i_l, shadow_px=d_s, shadow_nearest=i_s, reach_px=reach_px)


def _reaching(dist: Distances, cls: Classes, unit_px: float, reach_px: float) -> Distances:
    """``dist`` if it is exact out to ``reach_px`` [px], else the transforms recomputed out to it."""
    if reach_px <= dist.reach_px:
        return dist
    return class_distances(cls.lit, cls.shadow_core, unit_px, reach_px)


def edge_margins(lum: LogLuminance, cls: Classes, measurable: np.ndarray, unit_px: float, *,
                 penumbra_margin_px: float | None, band_px: float) -> tuple[Margins, Distances]:
    """Step 4: the margins on each side of the edge, and distances that reach past the bands.

    Parameters
    ----------
    lum, cls : LogLuminance, Classes
        From steps 1 and 2.
    measurable : numpy.ndarray
        (h, w) cells neither in the border nor specular [bool].
    unit_px : float
        Side of a cell [px].
    penumbra_margin_px : float or None
        Both margins [px]; None measures them from the edge profile.
    band_px : float
        Depth of each band beyond its margin [px].

    Returns
    -------
    margins : Margins
    distances : Distances
        Exact at least out to the larger margin plus the band and a cell.
    """
    u = unit_px
    first_px, cap_px = reach_bounds_px(u)
    if penumbra_margin_px is None:
        # One doubling of the reach (the usual case) is covered from the start.
        dist = class_distances(cls.lit, cls.shadow_core, u, min(2 * first_px, cap_px) + u)
        in_profile = lum.used & measurable & (cls.lit | cls.shadow_core)
        profile, crossings, dist = _widening_profile(lum.luminance, in_profile, cls, dist, u,
                                                     first_px, cap_px)
        width = None if crossings is None else crossings[1] - crossings[0]
        margin, margin_sh = penumbra_margins(crossings, 2.0 * u)  # pad: the edge's own jitter
        source = "measured"
    else:
        dist = class_distances(cls.lit, cls.shadow_core, u, float(penumbra_margin_px) + band_px + u)
        margin = margin_sh = float(penumbra_margin_px)
        width, profile, source = None, (), "flag"
    band = float(band_px)
    dist = _reaching(dist, cls, u, max(margin, margin_sh) + band + u)
    band = _thin_shadow_band_px(dist.shadow_px, measurable & cls.shadow_core, margin_sh, band, u)
    return Margins(lit_px=margin, shadow_px=margin_sh, band_px=band, width_px=width, source=source,
                   profile=profile), dist


def _reach_limit_px(dist: Distances, first_px: float, cap_px: float) -> float:
    """Largest useful reach of the profile [px]: ``cap_px``, or less for a thin shadow or lit strip.

    A distance beyond the bounded transform reads inf: it is more than the
    reach, which is all the profile's loop needs to know.
    """
    return max(min(float(dist.lit_px.max()), float(dist.shadow_px.max()), cap_px), first_px)


def _widening_profile(y: np.ndarray, in_profile: np.ndarray, cls: Classes, dist: Distances,
                      unit_px: float, first_px: float, cap_px: float):
    """The edge profile, its reach doubled until the margins it implies fit in half of it.

    Parameters
    ----------
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    in_profile : numpy.ndarray
        (h, w) cells that enter the profile [bool].
    cls : Classes
        The classes (their distances are recomputed if the reach outgrows ``dist``).
    dist : Distances
        The distances computed so far.
    unit_px, first_px, cap_px : float
        Cell side, first reach and largest reach [px].

    Returns
    -------
    profile : tuple
        (distance_px, normalised_luminance) of the last profile measured, () if none.
    crossings : tuple of float or None
        Its 10 % and 90 % crossings [px].
    dist : Distances
        The distances, exact at least out to the last reach.
    """
    u = unit_px
    pad = 2.0 * u  # the segmented edge's own jitter
    reach, limit = first_px, _reach_limit_px(dist, first_px, cap_px)
    profile, crossings, signed = (), None, None
    while True:
        if reach + u > dist.reach_px:
            dist = class_distances(cls.lit, cls.shadow_core, u, reach + u)
            limit = _reach_limit_px(dist, first_px, cap_px)
            reach = min(reach, limit)
            signed = None
        if signed is None:
            signed = np.where(cls.lit, dist.lit_px, np.where(cls.shadow_core, -dist.shadow_px, 0.0))
        prof = edge_profile(y, in_profile, signed, u, reach)
        if prof is None:
            break
        profile = prof
        crossings = crossings_10_90(*prof)
        if crossings is None or max(penumbra_margins(crossings, pad)) <= reach / 2 or reach >= limit:
            break
        reach = min(2 * reach, limit)
    return profile, crossings, dist


def _thin_shadow_band_px(shadow_px: np.ndarray, core: np.ndarray, margin_sh: float, band: float,
                         unit_px: float) -> float:
    """The band depth [px], shortened to what a thin shadow's core offers past its margin.

    A thin shadow (a pole's) cannot hold a full band past the margin: it takes
    what its core offers rather than nothing.

    Parameters
    ----------
    shadow_px : numpy.ndarray
        (h, w) distances of the shadow core's cells to the edge [px].
    core : numpy.ndarray
        (h, w) measurable cells of the shadow core [bool].
    margin_sh, band, unit_px : float
        Shadow-side margin, band depth and cell side [px].
    """
    deepest = float(shadow_px[core].max()) if core.any() else 0.0
    if margin_sh + band > deepest + unit_px and deepest - margin_sh >= 2 * unit_px:
        band = deepest - margin_sh + unit_px
    return band
