"""The segmentation of one frame: :func:`segment` runs the steps of the package in order.

:func:`segment` checks its options, takes the frame's cells and runs steps
1–6 (:mod:`~sunshade.image.segment.classes`,
:mod:`~sunshade.image.segment.margins`, :mod:`~sunshade.image.segment.pairs`,
:mod:`~sunshade.image.segment.exclusions`); :class:`Segmentation` is what it
returns to the measurement, the plots and the masks.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sunshade.concurrency import TWO_THREAD_MIN_CELLS, background, threads
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.samples import cell_samples
from sunshade.image.segment.classes import check_split, clean_classes, log_luminance
from sunshade.image.segment.evidence import NoCastShadowError, verify_edges
from sunshade.image.segment.exclusions import SPECULAR_FACTOR, excluded_counts, frame_border_px, specular_mask
from sunshade.image.segment.ground import find_ground, image_circle
from sunshade.image.segment.margins import (
    class_distances,
    converged_margins,
    fixed_margins,
    reach_bounds_px,
)
from sunshade.image.segment.pairs import paired_tiles
from sunshade.image.segment.profiles import binned_sums, edge_cells, fit_profiles, segment_sums

__all__ = [
    "Segmentation",
    "segment",
    "check_grid",
]


#: Cells off the ground (sky, outside the image circle) are keyed to an edge, and
#: vote its tile off the ground, only within this many band depths of it [1].  Why 2: the
#: verification's bands end one band depth past a margin of about one band depth
#: (a 10-40 px penumbra's), and the sky's or the ring's own edge has its off-ground
#: cells right at the edge; farther cells are in no band (the sums skip them).
NEAR_GROUND_BANDS = 2.0


@dataclass(frozen=True)
class Segmentation:
    """Where the lit and shadowed parts of one image are and which samples are measured.

    All masks are (h, w) on the grid of cells (``unit`` px per cell, ``scale``
    samples per cell side; rows and columns beyond the last whole cell are not
    measured).

    Attributes
    ----------
    path
        The image file.
    unit
        Side of a cell [px].
    scale
        Side of a cell [samples].
    threshold_log10
        Otsu threshold on log10 of the camera luminance [log10 DN or file units].
    lit_median_log10, shadow_median_log10
        Medians of the two classes on the segmentation grid [log10 units].
    separability
        Otsu's between-class / total variance of the log-luminance [1].
    shadow, lit
        The cleaned shadow class and the lit class (everything else that is
        not a rejected dark speck).
    lit_band, shadow_band
        Samples measured: between the side's margin and margin + ``band_px``
        from the edge, in a kept pair, not rejected.
    lit_far, shadow_far
        Every usable sample of each class at least its side's margin from the
        edge (for the global-means comparison).
    tile
        (h, w) int32 pair index of each band sample, -1 elsewhere.
    tile_centres_px
        (n, 2) (x, y) centre of each pair's edge tile [px].
    margin_px, shadow_margin_px
        Penumbra margin on the lit and on the shadow side of the edge [px].
    band_px, tile_px, border_px
        Band depth, pair tile side and excluded border [px].
    penumbra_width_px
        Measured 10–90 % width of the edge profile [px] (None if not measured).
    margin_source
        ``"flag"`` or ``"converged"``.
    excluded
        Sample counts excluded by reason (border, specular, clipped, floor,
        nonfinite, penumbra ...; a cell excluded excludes all its samples) and
        pair counts dropped (``pairs_dropped_*``).
    histogram
        (counts, edges) of the smoothed log10 luminance on the segmentation grid.
    log_luminance
        (h, w) float32 smoothed log10 luminance on the cell grid (for plots).
    profile
        (distance_px, normalised_luminance) of the accepted segments' mean edge profile (for plots).
    evidence
        :class:`sunshade.image.segment.evidence.ShadowEvidence`: every edge
        segment's verdict, the accepted group and its colour signature.
    ground
        :class:`sunshade.image.segment.ground.Ground`: the sky and the outside
        of a fisheye's image circle, taken out.
    margins
        :class:`sunshade.image.segment.margins.Margins`: each segment's
        margins, the convergence steps and the uncertainty they leave.
    segment_px
        Side of an edge segment [px].
    """

    path: str
    unit: int
    scale: int
    threshold_log10: float
    lit_median_log10: float
    shadow_median_log10: float
    separability: float
    shadow: np.ndarray = field(repr=False)
    lit: np.ndarray = field(repr=False)
    lit_band: np.ndarray = field(repr=False)
    shadow_band: np.ndarray = field(repr=False)
    lit_far: np.ndarray = field(repr=False)
    shadow_far: np.ndarray = field(repr=False)
    tile: np.ndarray = field(repr=False)
    tile_centres_px: np.ndarray = field(repr=False)
    margin_px: float = 0.0
    shadow_margin_px: float = 0.0
    band_px: float = 0.0
    tile_px: float = 0.0
    border_px: float = 0.0
    penumbra_width_px: float | None = None
    margin_source: str = "converged"
    excluded: dict = field(default_factory=dict)
    histogram: tuple = field(default=(), repr=False)
    log_luminance: np.ndarray | None = field(default=None, repr=False)
    profile: tuple = field(default=(), repr=False)
    evidence: object = field(default=None, repr=False)
    ground: object = field(default=None, repr=False)
    margins: object = field(default=None, repr=False)
    segment_px: float = 0.0

    @property
    def contrast(self) -> float:
        """Ratio of the class medians [1]."""
        return float(10 ** (self.lit_median_log10 - self.shadow_median_log10))


def segment(image, *, scale: int = 1, penumbra_margin_px: float | None = None,
            band_px: float = 16.0, tile_px: float | None = None, border_px: float | None = None,
            clip_threshold: float = 0.98, max_clipped_fraction: float = 0.02,
            specular_factor: float = SPECULAR_FACTOR, min_contrast: float = 1.5, max_valley: float = 0.5,
            min_region_fraction: float = 0.002, smooth: float = 1.0, sky_view: float = 1.0,
            sun_zenith_deg: float = 0.0) -> tuple[Segmentation, object]:
    """Find the lit and shadowed parts of one image and the paired bands to measure.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image` (RAW, linear or display RGB).
    scale
        Side of a cell [samples] (1: one sample, i.e. a 2×2 CFA superpixel
        for Bayer RAW; 2, 4, 8 … coarser).  Segmentation, distances and band
        means all work on the cells; a cell with any clipped, floor or
        non-finite sample is not measured.
    penumbra_margin_px
        Measure only samples at least this far from the shadow edge [px]; None
        chooses each edge segment's margins from its own fitted profile and
        moves them outward until k stops changing within its noise
        (:func:`sunshade.image.segment.margins.converged_margins`).
    band_px
        Depth of each measured band beyond the margin [px].
    tile_px
        Side of a pair tile along the edge [px]; default ``band_px``.
    border_px
        Width of the excluded frame border [px]; default max(8 px, 1 % of the
        short side), see :func:`sunshade.image.segment.exclusions.frame_border_px`.
    clip_threshold
        See :func:`sunshade.image.samples.samples` [1].
    max_clipped_fraction
        A pair whose lit or shadow band is more than this fraction clipped is dropped [1].
    specular_factor
        Samples brighter than this factor times the lit class's median
        luminance (and two samples around them) are specular hot spots [1]
        (see :data:`sunshade.image.segment.exclusions.SPECULAR_FACTOR`).
    min_contrast
        Fail unless the lit class's median is at least this factor above the
        shadow class's [1].
    max_valley
        Fail unless the histogram's density at the threshold is at most this
        fraction of the smaller class's peak [1]: one surface's texture is
        unimodal, a shadow leaves a valley.
    min_region_fraction
        Shadow components, and each class as a whole, smaller than this
        fraction of the frame are dropped / refused [1].
    smooth
        Gaussian sigma of the linear-luminance smoothing before thresholding
        [segmentation cells].
    sky_view
        Sky view factor V of the shadowed ground [1] (the colour signature
        and the plausibility bound use it).
    sun_zenith_deg
        Solar zenith [°] for the plausibility bound on k (0, the loosest, when unknown).

    Returns
    -------
    seg : Segmentation
    samples : sunshade.image.samples.Samples
        The cells (reused by the measurement), see :func:`sunshade.image.samples.cell_samples`.

    Raises
    ------
    RegionError
        No shadow (or no lit area) large enough (:class:`NoShadowError`), no
        edge passes the tests of a cast shadow on one surface
        (:class:`~sunshade.image.segment.evidence.NoCastShadowError`), or no
        pair survives the rejection (:class:`NoEdgePairsError`).
    ValueError
        A parameter is out of range, or the cells leave a grid under 8 × 8
        (:func:`check_grid`).
    """
    scale = _checked_scale(image, scale, penumbra_margin_px, band_px)
    path = str(image.path)
    # Everything below works on cells of scale x scale samples: segmentation,
    # distances, bands and their means (exact cell means, see cell_samples).
    s = cell_samples(image, scale, clip_threshold=clip_threshold)
    if border_px is None:
        border_px = frame_border_px(image.width, image.height)
    # A fisheye's image circle first: Otsu's threshold, the classes and their edges are
    # those of the ground inside it, not of the dark ring around it.
    y = camera_to_luminance(s.rgb, image.camera_to_xyz.astype(np.float32))
    circle, outside = image_circle(y, ~s.rejected, s.unit)
    lum = log_luminance(image, s, border_px=border_px, smooth=smooth, luminance=y, outside=outside)
    cls = clean_classes(lum, s.clipped, smooth=smooth, min_region_fraction=min_region_fraction)
    check_split(path, lum, cls, min_region_fraction=min_region_fraction, min_contrast=min_contrast,
                max_valley=max_valley)
    u = float(s.unit)
    reach_px, _ = reach_bounds_px(u)

    def ground_of():
        return find_ground(lum.luminance, s.rgb, lum.used, s.clipped, cls.lit, cls.shadow_core, lum.inner,
                           circle, outside)

    # The sky's filters and the classes' distance transforms need only the classes: on a
    # large grid the sky is found on a second thread while the transforms run (whole-grid
    # numpy and scipy.ndimage passes, which release the GIL).
    job = background(ground_of) if cls.lit.size >= TWO_THREAD_MIN_CELLS and threads() >= 2 else None
    try:
        specular = specular_mask(lum.luminance, 10 ** cls.lit_median_log10, specular_factor)
        dist = class_distances(cls.lit, cls.shadow_core, u, reach_px + u)
        ground = job.result() if job is not None else ground_of()
    finally:
        if job is not None:
            job.wait()  # never leave it running past a failure
    measurable = lum.inner & ~specular & ground.mask  # what the profiles and the bands may use
    tile = float(tile_px) if tile_px is not None else float(band_px)
    # Off-ground cells far from an edge are not keyed to it (no band uses them, and they
    # would vote its tile off the ground): a shadow on the ground near the horizon or a
    # fisheye's rim reaches the sky or the ring only with its far cells, while the sky's
    # own edge has its sky cells next to it.
    near_px = NEAR_GROUND_BANDS * float(band_px)
    far_off = ~ground.mask & ((cls.lit & (dist.lit_px > near_px)) | (cls.shadow_core & (dist.shadow_px > near_px)))
    edge_cls = replace(cls, lit=cls.lit & ~far_off, shadow_core=cls.shadow_core & ~far_off)
    edges = edge_cells(edge_cls, dist, ground.mask, u, tile_px=tile, segment_px=max(2.0 * tile, 8.0 * u),
                       reach_px=reach_px)
    tile_sums = binned_sums(edges, lum.luminance, s.rgb, lum.used & measurable)
    seg_sums = segment_sums(edges, tile_sums)
    profiles = fit_profiles(seg_sums, u)
    evidence, ratios = verify_edges(edges, seg_sums, profiles, image.camera_to_xyz, band_px=band_px,
                                    sky_view=sky_view, zenith_deg=sun_zenith_deg,
                                    off_ground=off_ground_sides(edges, ground.mask, near_px))
    common = dict(path=path, unit=s.unit, scale=scale, threshold_log10=lum.threshold_log10,
                  lit_median_log10=cls.lit_median_log10, shadow_median_log10=cls.shadow_median_log10,
                  separability=lum.separability, shadow=cls.shadow, lit=cls.lit, border_px=float(border_px),
                  histogram=lum.histogram, log_luminance=lum.log_luminance, evidence=evidence, ground=ground,
                  segment_px=max(2.0 * tile, 8.0 * u), tile_px=edges.tile_px)
    if evidence.accepted_group is None:
        none = np.zeros_like(cls.lit)
        seg0 = Segmentation(lit_band=none, shadow_band=none, lit_far=none, shadow_far=none,
                            tile=np.full(cls.lit.shape, -1, dtype=np.int32), tile_centres_px=np.zeros((0, 2)),
                            **common)
        raise NoCastShadowError(f"no verified cast shadow found: {evidence.why_not()}", path=path,
                                evidence=evidence, segmentation=seg0)
    if penumbra_margin_px is None:
        margins = converged_margins(edges, tile_sums, seg_sums, profiles, evidence.accepted, ratios.k,
                                    image.camera_to_xyz, band_px=band_px)
    else:
        margins = fixed_margins(penumbra_margin_px, band_px, edges.n_segments)
    tile_ok = (edges.segment_of_tile >= 0) & evidence.accepted[np.maximum(edges.segment_of_tile, 0)]
    pairs = paired_tiles(path, s, lum.used, cls, edges, margins, tile_ok, measurable,
                         max_clipped_fraction=max_clipped_fraction, dist=dist)
    seg = Segmentation(
        lit_band=pairs.lit_band, shadow_band=pairs.shadow_band, lit_far=pairs.lit_far,
        shadow_far=pairs.shadow_far, tile=pairs.tile, tile_centres_px=pairs.tile_centres_px,
        margin_px=margins.lit_px, shadow_margin_px=margins.shadow_px, band_px=margins.band_px,
        penumbra_width_px=margins.width_px, margin_source=margins.source,
        excluded=excluded_counts(s, lum, cls, dist, margins, specular, pairs, ground), profile=margins.profile,
        margins=margins, **common)
    return seg, s


def off_ground_sides(edges, ground: np.ndarray, near_px: float) -> np.ndarray:
    """(n_segments,) segments one of whose sides is mostly off the ground near the edge.

    The sky's own edge (or a fisheye ring's) has its off-ground cells next to it, on one
    side; a cast shadow has ground on both sides where its bands are.

    Parameters
    ----------
    edges : sunshade.image.segment.profiles.EdgeCells
        The keyed cells (tile, side, signed distance).
    ground : numpy.ndarray
        (h, w) ground cells [bool].
    near_px : float
        Cells up to this distance from the edge are looked at [px].
    """
    n = edges.n_segments
    near = (edges.tile >= 0) & (np.abs(np.nan_to_num(edges.x_px, nan=np.inf)) <= near_px)
    seg = edges.segment_of_tile[edges.tile[near]]
    ok = seg >= 0
    seg, side, off = seg[ok], edges.side[near][ok], ~ground[near][ok]
    out = np.zeros(n, dtype=bool)
    for s_ in (1, -1):
        m = side == s_
        total = np.bincount(seg[m], minlength=n)
        bad = np.bincount(seg[m], weights=off[m], minlength=n)
        out |= bad > 0.5 * np.maximum(total, 1)
    return out


def _checked_scale(image, scale, penumbra_margin_px, band_px) -> int:
    """The cell side as an integer [samples], after the checks of :func:`segment`'s options.

    Parameters
    ----------
    image : sunshade.io.decode.Image
        The frame (its size [px] and sample side ``unit`` [px]).
    scale : int
        Side of a cell [samples].
    penumbra_margin_px : float or None
        The given margin [px].
    band_px : float
        Band depth [px].

    Raises
    ------
    ValueError
        An option is out of range, or the cells leave a grid under 8 × 8.
    """
    scale = int(scale)
    if penumbra_margin_px is not None and not penumbra_margin_px >= 0:
        raise ValueError(f"penumbra margin must be >= 0 px, got {penumbra_margin_px!r}")
    if not band_px > 0:
        raise ValueError(f"band width must be > 0 px, got {band_px!r}")
    check_grid(image.width, image.height, image.unit, scale)
    return scale


def check_grid(width_px: int, height_px: int, unit_px: int, scale: int) -> None:
    """Refuse cells so large that the frame holds fewer than 8 × 8 of them.

    Parameters
    ----------
    width_px, height_px
        Frame size [px].
    unit_px
        Side of a sample [px] (2 for a Bayer superpixel, 1 for RGB).
    scale
        Side of a cell [samples].

    Raises
    ------
    ValueError
        ``scale`` is below 1, or the grid would be under 8 × 8 cells (the
        message says the grid and the frame it came from).

    Examples
    --------
    >>> check_grid(640, 480, 2, 64)
    Traceback (most recent call last):
    ...
    ValueError: segment scale 64 leaves a 5x3 grid of a 320x240-sample frame
    """
    if scale < 1:
        raise ValueError(f"segment scale must be an integer >= 1 (binning of the sample grid), got {scale}")
    hs, ws = height_px // unit_px, width_px // unit_px
    if hs // scale < 8 or ws // scale < 8:
        raise ValueError(f"segment scale {scale} leaves a {ws // scale}x{hs // scale} grid of a "
                         f"{ws}x{hs}-sample frame")
