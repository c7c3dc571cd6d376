"""Automatic lit/shadow regions in one photo: segmentation, paired edge bands, bootstrap.

A single photo of sunlit ground with a shadow on it holds both halves of
Levoy's measurement.  This module finds them and measures them so that the
ratio compares the same surface in sun and in shade:

1. **Segmentation** on a grid of cells of ``scale`` × ``scale`` samples (a
   sample is the 2×2 CFA superpixel for RAW, one pixel for RGB); the cell means
   come straight from integer block sums of the mosaic, and every later step —
   distances, bands, their means — works on the same cells, so a 24 MP frame
   costs a 375 000-cell problem (``pipeline.plan.recommended_segment_scale``
   picks the cell from the benchmark's time-vs-error curve).  Luminance is smoothed in
   *linear* units (so noise does not bias it) and split on log-luminance by
   Otsu's threshold: sun and shade differ by a factor while albedo texture is
   multiplicative, so in log units the two classes are two modes of similar
   width and Otsu's between-class-variance criterion places the cut in the
   valley without any distribution model.  Morphological opening/closing and
   removal of small components clean the masks.
2. **Penumbra**: the distance transform of the shadow mask gives each sample
   its distance to the shadow edge; the mean luminance profile across the
   edge gives the penumbra's 10–90 % width W, and only samples at least a
   margin (the disc profile's full width W / 0.69 plus two segmentation
   cells for the edge's own jitter) from the edge are measured.
3. **Paired bands**: samples between ``margin`` and ``margin + band`` on
   either side are grouped by the boundary tile their nearest edge point
   falls in, so each tile holds a lit and a shadow band of the same patch
   of ground.  k is the ratio of pair-weighted means; a slow albedo gradient
   or a different material elsewhere in the frame cancels within each pair.
4. **Rejection**: clipped samples, the ADC floor, non-finite values, specular
   hot spots and the frame border are excluded and counted; a pair whose lit
   or shadow band is more than ``max_clipped_fraction`` clipped is dropped
   (a partly clipped band reads too dark).
5. **Uncertainty**: a block bootstrap resamples whole pairs (each a spatial
   block on both sides of the edge, so each pair's albedo cancellation is
   kept), and the interval is widened by the variance of texture correlated
   *between* pairs, estimated from the lit area's autocovariance.

References
----------
.. [1] Otsu, N. "A threshold selection method from gray-level histograms",
   IEEE Trans. Systems, Man, and Cybernetics 9 (1), 62–66 (1979).
.. [2] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from pipeline.errors import RegionError, UsageError

__all__ = [
    "Segmentation",
    "PairedBands",
    "segment",
    "albedo_trend",
    "paired_bands",
    "pair_blocks",
    "bootstrap_pairs",
    "student_t_quantile",
    "texture_covariance",
    "texture_variance",
    "ratio_replicates",
    "measure_auto",
    "solve_auto",
    "solve_auto_pair",
    "save_masks",
]

#: 10–90 % width of a disc's edge profile over its full width: a shadow's
#: penumbra of full width w rises from 10 % to 90 % over 0.69 w.
_DISC_10_90 = 0.69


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
        ``"flag"`` or ``"measured"``.
    excluded
        Sample counts excluded by reason (border, specular, clipped, floor,
        nonfinite, penumbra ...; a cell excluded excludes all its samples) and
        pair counts dropped (``pairs_dropped_*``).
    histogram
        (counts, edges) of the smoothed log10 luminance on the segmentation grid.
    log_luminance
        (h, w) float32 smoothed log10 luminance on the cell grid (for plots).
    profile
        (distance_px, normalised_luminance) of the edge profile (for plots).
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
    margin_source: str = "measured"
    excluded: dict = field(default_factory=dict)
    histogram: tuple = field(default=(), repr=False)
    log_luminance: np.ndarray | None = field(default=None, repr=False)
    profile: tuple = field(default=(), repr=False)

    @property
    def contrast(self) -> float:
        """Ratio of the class medians [1]."""
        return float(10 ** (self.lit_median_log10 - self.shadow_median_log10))


@dataclass(frozen=True)
class PairedBands:
    """Per-pair sums of the lit and shadow bands.

    Attributes
    ----------
    lit_mean, shadow_mean
        (n,) mean camera luminance of each pair's lit / shadow band [DN or file units].
    lit_rgb, shadow_rgb
        (n, 3) mean camera RGB of each band.
    lit_n, shadow_n
        (n,) samples in each band.
    weight
        (n,) pair weight ``n_lit n_shadow / (n_lit + n_shadow)`` [samples].
    gradient
        (gx, gy) albedo trend divided out [ln units per px].
    position
        (n, 2) (x, y) centre of each pair's edge tile [px].
    tiles
        (n,) index of each pair in :attr:`Segmentation.tile`.
    rejected_outliers
        Pairs dropped because their log-ratio is more than 5 robust sigma from the median.
    """

    lit_mean: np.ndarray
    shadow_mean: np.ndarray
    lit_rgb: np.ndarray
    shadow_rgb: np.ndarray
    lit_n: np.ndarray
    shadow_n: np.ndarray
    weight: np.ndarray
    rejected_outliers: int = 0
    gradient: tuple[float, float] = (0.0, 0.0)
    position: np.ndarray | None = None
    tiles: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.weight.size)

    @property
    def ratio(self) -> float:
        """k = Σ w L̄ / Σ w S̄ [1]: exact for a surface whose albedo is the same on both sides of each pair."""
        return float(np.dot(self.weight, self.lit_mean) / np.dot(self.weight, self.shadow_mean))

    def weighted_means(self) -> tuple[float, float, np.ndarray, np.ndarray]:
        """Pair-weighted lit and shadow luminance and RGB (their ratio is :attr:`ratio`)."""
        w = self.weight / self.weight.sum()
        return (float(w @ self.lit_mean), float(w @ self.shadow_mean),
                w @ self.lit_rgb, w @ self.shadow_rgb)


# --------------------------------------------------------------------------- helpers

def _median(a) -> float:
    """Median of finite values by partition (np.median imports numpy.ma, ~15 ms, for its NaN check)."""
    a = np.asarray(a).ravel()
    n = a.size
    if n == 0:
        return math.nan
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    p = np.partition(a, (k - 1, k))
    return 0.5 * (float(p[k - 1]) + float(p[k]))


def _disk(radius: int) -> np.ndarray:
    from pipeline.ndi import disk

    return disk(max(int(radius), 1))


def _edge_profile(y, used, signed_px, unit, reach_px):
    """Median luminance vs signed distance to the edge, normalised 0 (shadow) to 1 (lit)."""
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
            meds.append(float(_median(v_s[a0:a1])))
    if len(centres) < 6:
        return None
    centres, meds = np.array(centres), np.array(meds)
    far_sh = centres <= -reach_px / 2
    far_lit = centres >= reach_px / 2
    if not far_sh.any() or not far_lit.any():
        return None
    lo, hi = _median(meds[far_sh]), _median(meds[far_lit])
    if not hi > lo:
        return None
    return centres, (meds - lo) / (hi - lo)


def _edt_near_edges(mask: np.ndarray, unit: float, max_px: float):
    """:func:`pipeline.ndi.distance_transform` (with indices) computed only where it can be finite.

    A True cell within ``max_px`` of a False one is within ``max_px`` of the
    mask's boundary, and its nearest False cell is a boundary cell (the first
    False cell on the straight line to it is at least as near), so the
    transform of the boundary's bounding box grown by ``max_px`` is exact
    there; every True cell outside it is farther (inf).  A shadow covering a
    third of the frame costs a third of the whole-frame transform.  The
    conventions are the whole transform's: 0 and its own index at a False
    cell, inf and -1 beyond ``max_px``.
    """
    from pipeline import ndi

    h, w = mask.shape
    edge = np.zeros((h, w), dtype=bool)
    dy = mask[1:] != mask[:-1]
    edge[1:] |= dy
    edge[:-1] |= dy
    dx = mask[:, 1:] != mask[:, :-1]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    d = np.where(mask, np.inf, 0.0)
    idx = np.empty((2, h, w), dtype=np.int64)
    idx[0] = np.where(mask, -1, np.arange(h)[:, None])
    idx[1] = np.where(mask, -1, np.arange(w)[None, :])
    rows = np.nonzero(edge.any(axis=1))[0]
    if rows.size == 0:
        return d, idx
    cols = np.nonzero(edge.any(axis=0))[0]
    grow = int(math.ceil(max_px / unit)) + 1
    r0, r1 = max(int(rows[0]) - grow, 0), min(int(rows[-1]) + grow + 1, h)
    c0, c1 = max(int(cols[0]) - grow, 0), min(int(cols[-1]) + grow + 1, w)
    dc, ic = ndi.distance_transform(mask[r0:r1, c0:c1], sampling=unit, max_distance=max_px,
                                    return_indices=True)
    d[r0:r1, c0:c1] = dc
    ok = ic[0] >= 0
    idx[0, r0:r1, c0:c1] = np.where(ok, ic[0] + r0, -1)
    idx[1, r0:r1, c0:c1] = np.where(ok, ic[1] + c0, -1)
    return d, idx


def _crossings_10_90(centres, p):
    """Signed distances of the first crossings of 10 % and 90 % [px], or None."""
    above10 = np.nonzero(p > 0.1)[0]
    above90 = np.nonzero(p > 0.9)[0]
    if above10.size == 0 or above90.size == 0:
        return None
    d10, d90 = float(centres[above10[0]]), float(centres[above90[0]])
    return d10, max(d90, d10)


def _margins(crossings, pad):
    """(lit, shadow) margins [px] clearing a disc-edge penumbra centred between the crossings.

    A disc's edge profile rises from 10 % to 90 % over 0.69 of its full
    width w, symmetrically about its midpoint; the detected edge sits where
    the light is the geometric mean of sun and shade, inside the dark half,
    so the lit side needs more margin than the shadow side.
    """
    if crossings is None:
        return pad, pad
    d10, d90 = crossings
    half = 0.5 * (d90 - d10) / _DISC_10_90
    mid = 0.5 * (d10 + d90)
    return max(mid + half, 0.0) + pad, max(half - mid, 0.0) + pad


def _fail_no_shadow(path, what):
    raise RegionError(f"no shadow found automatically: {what}; give --lit-roi X,Y,W,H and "
                      "--shadow-roi X,Y,W,H, or photograph sunlit ground with a shadow on it", path=path)


# --------------------------------------------------------------------------- segmentation

def segment(image, *, scale: int = 1, penumbra_margin_px: float | None = None,
            band_px: float = 16.0, tile_px: float | None = None, border_px: float | None = None,
            clip_threshold: float = 0.98, max_clipped_fraction: float = 0.02,
            specular_factor: float = 4.0, min_contrast: float = 1.5, max_valley: float = 0.5,
            min_region_fraction: float = 0.002, smooth: float = 1.0) -> tuple[Segmentation, object]:
    """Find the lit and shadowed parts of one image and the paired bands to measure.

    Parameters
    ----------
    image
        A :class:`pipeline.decode.Image` (RAW, linear or display RGB).
    scale
        Side of a cell [samples] (1: one sample, i.e. a 2×2 CFA superpixel
        for Bayer RAW; 2, 4, 8 … coarser).  Segmentation, distances and band
        means all work on the cells; a cell with any clipped, floor or
        non-finite sample is not measured.
    penumbra_margin_px
        Measure only samples at least this far from the shadow edge [px]; None
        measures the edge profile's 10 % and 90 % crossings and clears the
        disc-edge penumbra they imply (full width W / 0.69 about their
        midpoint) plus two segmentation cells, on each side separately.
    band_px
        Depth of each measured band beyond the margin [px].
    tile_px
        Side of a pair tile along the edge [px]; default ``band_px``.
    border_px
        Width of the excluded frame border [px]; default max(8 px, 1 % of the
        short side).
    clip_threshold
        See :func:`pipeline.luminance.samples` [1].
    max_clipped_fraction
        A pair whose lit or shadow band is more than this fraction clipped is dropped [1].
    specular_factor
        Samples brighter than this factor times the lit class's median
        luminance (and two samples around them) are specular hot spots [1].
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

    Returns
    -------
    seg : Segmentation
    samples : pipeline.luminance.Samples
        The cells (reused by the measurement), see :func:`pipeline.luminance.cell_samples`.

    Raises
    ------
    RegionError
        No shadow (or no lit area) large enough, or no pair survives the rejection.
    UsageError
        A parameter is out of range.
    """
    from pipeline import ndi
    from pipeline.luminance import camera_to_luminance, cell_samples
    from pipeline.concurrency import parallel as _parallel, threads as _threads

    scale = int(scale)
    if scale < 1:
        raise UsageError(f"segment scale must be an integer >= 1 (binning of the sample grid), got {scale}")
    if penumbra_margin_px is not None and not penumbra_margin_px >= 0:
        raise UsageError(f"penumbra margin must be >= 0 px, got {penumbra_margin_px!r}")
    if not band_px > 0:
        raise UsageError(f"band width must be > 0 px, got {band_px!r}")
    path = str(image.path)
    hs, ws = image.height // image.unit, image.width // image.unit
    if hs // scale < 8 or ws // scale < 8:
        raise UsageError(f"segment scale {scale} leaves a {ws // scale}x{hs // scale} grid of a "
                         f"{ws}x{hs}-sample frame; choose a smaller --segment-scale")
    # Everything below works on cells of scale x scale samples: segmentation,
    # distances, bands and their means (exact cell means, see cell_samples).
    s = cell_samples(image, scale, clip_threshold=clip_threshold)
    u = s.unit
    h, w = s.shape
    y = camera_to_luminance(s.rgb, image.camera_to_xyz.astype(np.float32))
    bad = s.clipped | s.floor | s.nonfinite | ~np.isfinite(y)
    used = ~bad  # cells whose value enters a mean
    if not used.any():
        raise RegionError("no usable samples (all clipped, at the floor or not finite)", path=path)
    mean_b = np.where(used, y, 0.0)
    # Smooth in linear units (unbiased under noise), filling unusable cells
    # from their nearest usable neighbour (within 8 cells; the median beyond)
    # so they do not drag the edge.
    if bad.any():
        d_fill, idx = ndi.distance_transform(bad, max_distance=8.0, return_indices=True)
        near = np.isfinite(d_fill)
        filled = np.where(near, mean_b[np.maximum(idx[0], 0), np.maximum(idx[1], 0)],
                          float(_median(mean_b[used])))
    else:
        filled = mean_b
    ys = ndi.gaussian_filter(filled, smooth) if smooth > 0 else filled
    positive = ys > 0
    logy = np.where(positive, np.log10(np.where(positive, ys, 1.0)), -np.inf).astype(np.float32)

    short = min(image.width, image.height)
    if border_px is None:
        border_px = max(8.0, 0.01 * short)
    bc = int(math.ceil(border_px / u))
    inner = np.zeros((h, w), dtype=bool)
    inner[bc:h - bc, bc:w - bc] = True
    usable = used & positive & inner
    if usable.sum() < 64:
        raise RegionError(f"only {int(usable.sum())} usable cells after excluding a {border_px:g}-px "
                          "border and clipped or dark samples; use a larger image", path=path)
    vals = logy[usable]
    t = float(ndi.threshold_otsu(vals, nbins=256))
    counts, edges = np.histogram(vals, bins=128)
    below = vals < t
    var_t = float(vals.var())
    sep = (float(below.mean() * (1 - below.mean()) * (vals[below].mean() - vals[~below].mean()) ** 2)
           / var_t) if var_t > 0 and 0 < below.mean() < 1 else 0.0

    shadow_raw = (logy < t) & ~s.clipped  # a clipped cell is bright, whatever its mean
    r = max(1, int(round(smooth)))
    fp = _disk(r)
    # Padding by edge replication keeps a shadow that runs off the frame from
    # being eroded at the frame's edge.
    pad = np.pad(shadow_raw, r + 1, mode="edge")
    pad = ndi.binary_closing(ndi.binary_opening(pad, fp), fp)
    sh = pad[r + 1:-(r + 1), r + 1:-(r + 1)]
    min_cells = max(int(min_region_fraction * h * w), 4)
    sh = ndi.remove_small_objects(sh, max_size=min_cells - 1)
    sh = ndi.remove_small_holes(sh, max_size=min_cells - 1)
    n_sh, n_lit = int((sh & usable).sum()), int((~sh & usable).sum())
    n_us = int(usable.sum())
    med_sh = float(_median(logy[sh & usable])) if n_sh else -math.inf
    med_lit = float(_median(logy[~sh & usable])) if n_lit else math.inf
    contrast = 10 ** (med_lit - med_sh) if n_sh and n_lit else math.inf

    if n_sh < min_region_fraction * n_us or n_sh == 0:
        _fail_no_shadow(path, f"the darker class covers {100 * n_sh / n_us:.2f} % of the usable frame "
                        f"after cleaning (need {100 * min_region_fraction:g} %): the frame looks all lit")
    if n_lit < min_region_fraction * n_us or n_lit == 0:
        _fail_no_shadow(path, f"the brighter class covers {100 * n_lit / n_us:.2f} % of the usable frame "
                        f"after cleaning (need {100 * min_region_fraction:g} %): the frame looks all "
                        "shadow, with no sunlit ground to compare")
    # A unimodal histogram (texture of one surface) is split by Otsu too; a
    # real shadow puts the classes a factor apart with a valley between them.
    dens = np.convolve(counts.astype(float), np.ones(5) / 5, mode="same")
    centres_h = 0.5 * (edges[1:] + edges[:-1])
    i_t = int(np.clip(np.searchsorted(centres_h, t), 0, len(dens) - 1))
    peak_lo = dens[:i_t].max() if i_t > 0 else 0.0
    peak_hi = dens[i_t:].max()
    valley = dens[max(i_t - 2, 0):i_t + 3].min() / max(min(peak_lo, peak_hi), 1e-12)
    # The valley test is what tells one surface's broad texture from sun and
    # shade; classes more than twice the minimum contrast apart are not one
    # surface's texture, and a real scene's many materials fill the valley.
    if contrast < min_contrast or (valley > max_valley and contrast < 2 * min_contrast):
        _fail_no_shadow(path, f"the log-luminance histogram shows no sun/shade split: its two Otsu classes "
                        f"are x{contrast:.2f} apart (need x{min_contrast:g}, or x{2 * min_contrast:g} "
                        f"without a valley) and the density at the threshold is "
                        f"{100 * min(valley, 1):.0f} % of the smaller peak (need <= {100 * max_valley:g} %); "
                        "the frame looks all lit or all shadow")

    dark_speck = shadow_raw & ~sh
    bright_speck = ~shadow_raw & sh
    lit_cls = ~sh & ~dark_speck
    sh_core = sh & ~bright_speck
    # Distances are needed out to the profile's reach and the bands' far side
    # only: a bounded transform, recomputed further out if the margins need it.
    cap = max(128.0, 16.0 * u)

    def distances(max_px):
        def edt(mask):
            return _edt_near_edges(mask, u, max_px)

        if lit_cls.size >= 100_000 and _threads() >= 2:
            # Two independent transforms of whole-grid numpy passes: two threads.
            (d_l, i_l), (d_s, i_s) = _parallel(lambda: edt(lit_cls), lambda: edt(sh_core))
        else:
            (d_l, i_l), (d_s, i_s) = edt(lit_cls), edt(sh_core)
        return d_l, i_l, d_s, i_s

    reach0 = max(16.0, 8.0 * u)
    # One doubling of the reach (the usual case) is covered from the start.
    reach_d = (min(2 * reach0, cap) + u if penumbra_margin_px is None
               else float(penumbra_margin_px) + band_px + u)
    d_lit, i_lit, d_sh, i_sh = distances(reach_d)

    border = ~inner
    lit_level = 10 ** med_lit
    hot = (y > specular_factor * lit_level) & np.isfinite(y)
    specular = ndi.binary_dilation(hot, _disk(2)) if hot.any() else hot
    measurable = ~border & ~specular

    width = None
    profile = ()
    if penumbra_margin_px is None:
        reach = reach0
        pad = 2.0 * u  # the segmented edge's own jitter
        crossings = None

        def reach_limit():
            # Beyond ~128 px (or 16 cells) the profile is that of other edges in
            # the scene, not of this penumbra; a thin shadow ends it sooner.
            # (A distance beyond the bounded transform reads inf: it is more
            # than the reach, which is all the loop below needs to know.)
            return max(min(float(d_lit.max()), float(d_sh.max()), cap), reach0)

        limit = reach_limit()
        in_profile = used & measurable & (lit_cls | sh_core)
        signed = None
        while True:
            if reach + u > reach_d:
                reach_d = reach + u
                d_lit, i_lit, d_sh, i_sh = distances(reach_d)
                limit = reach_limit()
                reach = min(reach, limit)
                signed = None
            if signed is None:
                signed = np.where(lit_cls, d_lit, np.where(sh_core, -d_sh, 0.0))
            prof = _edge_profile(y, in_profile, signed, u, reach)
            if prof is None:
                break
            profile = prof
            crossings = _crossings_10_90(*prof)
            if crossings is None or max(_margins(crossings, pad)) <= reach / 2 or reach >= limit:
                break
            reach = min(2 * reach, limit)
        width = None if crossings is None else crossings[1] - crossings[0]
        margin, margin_sh = _margins(crossings, pad)
        margin_source = "measured"
    else:
        margin = margin_sh = float(penumbra_margin_px)
        margin_source = "flag"
    band = float(band_px)
    if max(margin, margin_sh) + band + u > reach_d:
        reach_d = max(margin, margin_sh) + band + u
        d_lit, i_lit, d_sh, i_sh = distances(reach_d)
    # A thin shadow (a pole's) cannot hold a full band past the margin: take
    # what its core offers rather than nothing.
    core = float(d_sh[measurable & sh_core].max()) if (measurable & sh_core).any() else 0.0
    if margin_sh + band > core + u and core - margin_sh >= 2 * u:
        band = core - margin_sh + u
    tile = float(tile_px) if tile_px is not None else float(band_px)
    ts = max(int(round(tile / u)), 1)

    lit_far = lit_cls & (d_lit >= margin) & measurable
    sh_far = sh_core & (d_sh >= margin_sh) & measurable
    lit_band_all = lit_far & (d_lit < margin + band)
    sh_band_all = sh_far & (d_sh < margin_sh + band)

    ntx = -(-w // ts)
    tile_map = np.full((h, w), -1, dtype=np.int64)
    tile_map[lit_band_all] = (i_lit[0][lit_band_all] // ts) * ntx + i_lit[1][lit_band_all] // ts
    # A shadow sample's nearest lit sample is taken on to *its* nearest dark
    # sample, so both sides of a pair are keyed by the same edge point (the
    # two nearest points lie on opposite sides of a tile edge otherwise).
    rb, cb = i_sh[0][sh_band_all], i_sh[1][sh_band_all]
    tile_map[sh_band_all] = (i_lit[0][rb, cb] // ts) * ntx + i_lit[1][rb, cb] // ts
    nt = (-(-h // ts)) * ntx

    cell_n = scale * scale  # samples per cell: counts below are in samples

    def tally(mask):
        ids = tile_map[mask]
        return np.bincount(ids, minlength=nt) * cell_n

    lit_tot, sh_tot = tally(lit_band_all), tally(sh_band_all)
    # Clipped *samples* per pair (a cell is excluded for one, but counts one).
    clip_n = s.clipped_count if s.clipped_count is not None else s.clipped.astype(np.int32)
    lit_clip = np.bincount(tile_map[lit_band_all], weights=clip_n[lit_band_all], minlength=nt)
    sh_clip = np.bincount(tile_map[sh_band_all], weights=clip_n[sh_band_all], minlength=nt)
    lit_use, sh_use = tally(lit_band_all & used), tally(sh_band_all & used)
    both = (lit_use >= 8) & (sh_use >= 8)
    clipped_pair = both & ((lit_clip > max_clipped_fraction * np.maximum(lit_tot, 1))
                           | (sh_clip > max_clipped_fraction * np.maximum(sh_tot, 1)))
    keep = both & ~clipped_pair
    if not keep.any():
        why = (f"{int(clipped_pair.sum())} pairs were dropped as clipped (expose less)" if clipped_pair.any()
               else f"no edge tile has both a lit band {margin:.0f}-{margin + band:.0f} px and a shadow "
                    f"band {margin_sh:.0f}-{margin_sh + band:.0f} px from the edge (the shadow is too "
                    "small or too thin for the margin)")
        raise RegionError(f"found a shadow ({100 * n_sh / n_us:.1f} % of the frame, x{contrast:.2f} "
                          f"darker) but {why}; give --penumbra-margin smaller or ROIs", path=path)
    kept_tile = keep[np.clip(tile_map, 0, None)] & (tile_map >= 0)
    lit_band = lit_band_all & kept_tile
    sh_band = sh_band_all & kept_tile
    # Dense pair ids 0..n-1 in tile order.
    kept_ids = np.nonzero(keep)[0]
    remap = np.full(nt, -1, dtype=np.int64)
    remap[kept_ids] = np.arange(kept_ids.size)
    tile_dense = np.full((h, w), -1, dtype=np.int32)
    tile_dense[kept_tile] = remap[tile_map[kept_tile]]
    centres = np.column_stack([(kept_ids % ntx + 0.5) * ts * u, (kept_ids // ntx + 0.5) * ts * u])

    # In samples: a cell excluded for a reason excludes all of its samples.
    excluded = {k: v * cell_n for k, v in {
        "border": int(border.sum()),
        "specular": int((specular & ~border).sum()),
        "clipped": int((s.clipped & ~border & ~specular).sum()),
        "floor": int((s.floor & ~s.clipped & ~border).sum()),
        "nonfinite": int((s.nonfinite & ~border).sum()),
        "penumbra": int(((lit_cls & (d_lit < margin)) | (sh_core & (d_sh < margin_sh))).sum()),
        "dark_specks": int(dark_speck.sum()),
        "bright_specks": int(bright_speck.sum()),
    }.items()}
    excluded.update(below_noise_floor_cells=int((used & ~positive).sum()),
                    pairs_dropped_clipped=int(clipped_pair.sum()),
                    pairs_dropped_one_sided=int(((lit_use > 0) | (sh_use > 0)).sum() - both.sum()))
    seg = Segmentation(
        path=path, unit=u, scale=scale, threshold_log10=t, lit_median_log10=med_lit,
        shadow_median_log10=med_sh, separability=sep, shadow=sh, lit=lit_cls, lit_band=lit_band,
        shadow_band=sh_band, lit_far=lit_far, shadow_far=sh_far, tile=tile_dense,
        tile_centres_px=centres, margin_px=margin, shadow_margin_px=margin_sh,
        band_px=band, tile_px=ts * u, border_px=float(border_px), penumbra_width_px=width,
        margin_source=margin_source, excluded=excluded, histogram=(counts, edges),
        log_luminance=logy, profile=profile)
    return seg, s


def albedo_trend(seg: Segmentation, samples, camera_to_xyz) -> np.ndarray:
    """Plane fitted to ln L over both classes with a class offset: the frame's albedo gradient.

    ``ln L = a + gx x + gy y + Δ [shadow]`` by least squares over the usable
    cells of both classes beyond the penumbra margin.  The light is uniform
    within each class, so the common slope is the surface's; it is what the
    two bands of a pair, ``2 (margin + band / 2)`` apart, would otherwise see
    as darker shadow.

    The normal equations are assembled from row and column marginals of the
    grid (x depends on the column only, y on the row only), so no design
    matrix is built; the coordinates are centred first, which keeps the 4 × 4
    system well conditioned.

    Returns
    -------
    numpy.ndarray
        (gx, gy) [ln units per px].
    """
    from pipeline.luminance import camera_to_luminance

    used = ~(samples.clipped | samples.floor | samples.nonfinite)
    y = camera_to_luminance(samples.rgb, np.asarray(camera_to_xyz, dtype=np.float32))
    sel = (seg.lit_far | seg.shadow_far) & used & (y > 0)
    n = int(sel.sum())
    if n < 100:
        return np.zeros(2)
    u = seg.unit
    h, w = sel.shape
    m = sel.astype(np.float64)
    sh = (seg.shadow_far & sel).astype(np.float64)
    ly = np.log(np.where(sel, y, 1.0).astype(np.float64)) * m
    col_m, row_m = m.sum(axis=0), m.sum(axis=1)
    xc = (np.arange(w) + 0.5) * u
    yc = (np.arange(h) + 0.5) * u
    xc -= (col_m @ xc) / n
    yc -= (row_m @ yc) / n
    col_s, row_s = sh.sum(axis=0), sh.sum(axis=1)
    ns = float(col_s.sum())
    sx, sy = col_m @ xc, row_m @ yc
    sxx, syy = col_m @ (xc * xc), row_m @ (yc * yc)
    sxy = yc @ (m @ xc)
    sxs, sys_ = col_s @ xc, row_s @ yc
    ata = np.array([[n, sx, sy, ns],
                    [sx, sxx, sxy, sxs],
                    [sy, sxy, syy, sys_],
                    [ns, sxs, sys_, ns]], dtype=np.float64)
    rhs = np.array([ly.sum(), ly.sum(axis=0) @ xc, ly.sum(axis=1) @ yc, float((ly * sh).sum())])
    norm = np.sqrt(np.diag(ata))
    norm[norm == 0] = 1.0
    try:
        coef = np.linalg.solve(ata / np.outer(norm, norm), rhs / norm) / norm
    except np.linalg.LinAlgError:  # one class only, or a single row or column of cells
        coef = np.linalg.lstsq(ata, rhs, rcond=None)[0]
    return coef[1:3]


def paired_bands(seg: Segmentation, samples, camera_to_xyz, *, detrend: bool = True,
                 gradient=None) -> PairedBands:
    """Per-pair means of the lit and shadow bands of a :class:`Segmentation`.

    With ``detrend`` (the default) each sample is first divided by the
    albedo trend ``exp(gx x + gy y)`` (see :func:`albedo_trend`): the pairs
    alone leave a bias of about ``2 g (margin + band/2)`` for a gradient g
    across the edge, which the plane removes to first order
    (docs/segmentation.md has the measured effect).
    Pairs whose log-ratio lies more than 5 robust standard deviations
    (1.4826 × MAD) from the median are dropped: a different material on one
    side of the edge, not the light, made them differ.

    Parameters
    ----------
    seg
        From :func:`segment`.
    samples
        The :class:`pipeline.luminance.Samples` of the whole frame.
    camera_to_xyz
        (3, 3) camera→XYZ matrix.
    detrend
        Divide out the fitted albedo plane first.
    gradient
        (gx, gy) albedo trend to divide out [ln units per px], overriding
        ``detrend``.

    """
    from pipeline.luminance import camera_to_luminance

    used = ~(samples.clipped | samples.floor | samples.nonfinite)
    n = int(seg.tile.max()) + 1
    rgb = samples.rgb
    if gradient is not None:
        g = np.asarray(gradient, dtype=np.float64)
    elif detrend:
        g = albedo_trend(seg, samples, camera_to_xyz)
    else:
        g = np.zeros(2)
    u = seg.unit
    h, w = seg.tile.shape
    cx, cy = 0.5 * w * u, 0.5 * h * u

    def sums(mask):
        m = mask & used
        ids = seg.tile[m]
        rows, cols = np.divmod(np.flatnonzero(m), m.shape[1])
        f = np.exp(-(g[0] * ((cols + 0.5) * u - cx) + g[1] * ((rows + 0.5) * u - cy)))
        cnt = np.bincount(ids, minlength=n).astype(np.float64)
        rgb_s = np.stack([np.bincount(ids, weights=rgb[..., c][m].astype(np.float64) * f, minlength=n)
                          for c in range(3)], axis=1)
        return cnt, rgb_s

    ln, lrgb = sums(seg.lit_band)
    sn, srgb = sums(seg.shadow_band)
    ok = (ln > 0) & (sn > 0)
    pos = np.asarray(seg.tile_centres_px, dtype=np.float64)[ok]
    tiles = np.nonzero(ok)[0]
    lrgb = lrgb[ok] / ln[ok, None]
    srgb = srgb[ok] / sn[ok, None]
    ln, sn = ln[ok], sn[ok]
    m = np.asarray(camera_to_xyz, dtype=np.float64)
    lmean = camera_to_luminance(lrgb, m)
    smean = camera_to_luminance(srgb, m)
    good = (lmean > 0) & (smean > 0)
    lr = np.log(np.where(good, lmean, 1.0) / np.where(good, smean, 1.0))
    if good.sum() >= 5:
        med = _median(lr[good])
        mad = 1.4826 * _median(np.abs(lr[good] - med))
        # The floor keeps a noise-free scene (MAD near 0) from rejecting pairs
        # that differ only by rounding.
        tol = 5.0 * max(mad, 1e-3)
        good &= np.abs(lr - med) <= tol
    weight = ln * sn / (ln + sn)
    return PairedBands(gradient=(float(g[0]), float(g[1])), position=pos[good], tiles=tiles[good], lit_mean=lmean[good], shadow_mean=smean[good], lit_rgb=lrgb[good],
                       shadow_rgb=srgb[good], lit_n=ln[good], shadow_n=sn[good], weight=weight[good],
                       rejected_outliers=int((~good).sum()))


def pair_blocks(pairs: PairedBands, block_px: float | None, *, min_blocks: int = 12) -> np.ndarray | None:
    """(n,) block index of each pair: pairs whose tile centres share a square of side ``block_px`` [px].

    The side is halved until there are at least ``min_blocks`` blocks (or one
    pair per block): a bootstrap over three or four blocks says nothing about
    the spread.
    """
    if block_px is None or pairs.position is None or pairs.n == 0:
        return None
    side = float(block_px)
    while True:
        cell = np.floor(pairs.position / side).astype(np.int64)
        _, block = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_inverse=True)
        nb = int(block.max()) + 1
        if nb >= min(min_blocks, pairs.n) or side <= 1.0:
            return block.ravel()
        side /= 2.0


def bootstrap_pairs(pairs: PairedBands, n: int, rng: np.random.Generator, *,
                    block_px: float | None = None, expand: bool = True) -> np.ndarray:
    """Bootstrap replicates of k, resampling whole blocks of pairs with replacement.

    Parameters
    ----------
    pairs
        From :func:`paired_bands`.
    n
        Number of resamples.
    rng
        Random generator.
    block_px
        Pairs whose tile centres fall in the same ``block_px`` square form one
        block, so texture correlated over that distance along the edge is
        resampled together [px]; None (the default): each pair — itself a
        spatial block spanning both sides of the edge — is a block.  On the
        synthetic scenes of docs/segmentation.md grouping pairs lowered the
        coverage (fewer, noisier blocks) instead of raising it.
    expand
        Widen the replicates' spread about the estimate (in log k) by
        ``sqrt(nb / (nb - 1)) · t(nb - 1) / z``, Hesterberg's expanded
        percentile interval: the plain percentile interval is too narrow with
        few blocks.

    Returns
    -------
    numpy.ndarray
        (n,) replicates of :attr:`PairedBands.ratio`.

    References
    ----------
    .. [1] Hesterberg, T. C. "What teachers should know about the bootstrap",
       The American Statistician 69 (4), 371–386 (2015), Section 5.2.
    """
    from pipeline.sun import resampled_sums

    if n <= 0 or pairs.n == 0:
        return np.empty(0)
    wl = pairs.weight * pairs.lit_mean
    ws = pairs.weight * pairs.shadow_mean
    block = pair_blocks(pairs, block_px)
    if block is not None:
        nb = int(block.max()) + 1
        wl = np.bincount(block, weights=wl, minlength=nb)
        ws = np.bincount(block, weights=ws, minlength=nb)
    nb = wl.size
    sl, ss = resampled_sums((wl, ws), n, rng)
    boot = sl / ss
    if expand and nb >= 2:
        q = 0.975
        c = math.sqrt(nb / (nb - 1)) * student_t_quantile(q, nb - 1) / _normal_quantile(q)
        k = wl.sum() / ws.sum()
        boot = k * np.exp(c * np.log(boot / k))
    return boot


def _normal_quantile(q: float) -> float:
    from statistics import NormalDist

    return NormalDist().inv_cdf(q)


def student_t_quantile(q: float, df: int) -> float:
    """Quantile of Student's t distribution with an integer number of degrees of freedom.

    The closed forms of the two-sided probability A(t | ν) (Abramowitz &
    Stegun 26.7.3 and 26.7.4, finite sums in θ = arctan(t / √ν)) inverted by
    bisection in θ: stdlib only, because importing scipy for one quantile
    costs more than the whole automatic measurement of a 24 MP frame.

    Parameters
    ----------
    q
        Probability, 0 < q < 1 [1].
    df
        Degrees of freedom, an integer >= 1 [1].

    Returns
    -------
    float
        t with P(T <= t) = q: to about 1e-12 relative for moderate q (0.6–0.9995, the
        interval's 0.975 included); 1 - q and 2q - 1 lose digits for q near 1/2 or
        near 0 and 1 (5e-8 at q = 1e-9).

    References
    ----------
    .. [1] Abramowitz, M. and Stegun, I. A. *Handbook of Mathematical Functions*,
       26.7.3–26.7.4 (1964).

    Examples
    --------
    >>> round(student_t_quantile(0.975, 10), 6)
    2.228139
    """
    df = int(df)
    if df < 1 or not 0.0 < q < 1.0:
        raise ValueError(f"need 0 < q < 1 and an integer df >= 1, got q={q!r}, df={df!r}")
    if q < 0.5:
        return -student_t_quantile(1.0 - q, df)
    if q == 0.5:
        return 0.0
    target = 2.0 * q - 1.0  # A(t | df) = P(-t < T < t)

    def two_sided(theta: float) -> float:
        c2 = math.cos(theta) ** 2
        if df % 2 == 0:
            term, total = 1.0, 1.0
            for k in range(2, df - 1, 2):
                term *= c2 * (k - 1) / k
                total += term
            return math.sin(theta) * total
        if df == 1:
            return 2.0 * theta / math.pi
        term = math.cos(theta)
        total = term
        for k in range(3, df - 1, 2):
            term *= c2 * (k - 1) / k
            total += term
        return 2.0 / math.pi * (theta + math.sin(theta) * total)

    lo, hi = 0.0, math.pi / 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if two_sided(mid) < target:
            lo = mid
        else:
            hi = mid
    return math.sqrt(df) * math.tan(0.5 * (lo + hi))


def _fft_size(n: int) -> int:
    """Smallest 2^a 3^b 5^c >= n."""
    best = 1 << max(int(n) - 1, 0).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best


def _lagged_sum(a, c_full, full_shape):
    """Σ_d autocorr(a)(d) · C(d) for a small window ``a`` and a covariance on a larger FFT grid."""
    hh, ww = a.shape
    sh = (2 * hh, 2 * ww)
    f = np.fft.rfft2(a, s=sh)
    acorr = np.fft.irfft2(f * np.conj(f), s=sh)
    li = np.r_[0:hh, -hh + 1:0] if hh > 1 else np.r_[0:1]
    lj = np.r_[0:ww, -ww + 1:0] if ww > 1 else np.r_[0:1]
    return float((acorr[np.ix_(li % sh[0], lj % sh[1])]
                  * c_full[np.ix_(li % full_shape[0], lj % full_shape[1])]).sum())


def texture_covariance(seg: Segmentation, samples, camera_to_xyz, gradient, *,
                       max_grid: int = 256) -> dict | None:
    """Autocovariance of the detrended ln L of the lit area, by FFT on a coarse grid.

    The first half of :func:`texture_variance`; it needs only the
    segmentation and the albedo gradient, not the pairs.

    Returns
    -------
    dict or None
        ``cov`` (its FFT grid, lags wrapped), ``shape`` of that grid, ``b``
        (cells per covariance cell) and the grid size ``hb``, ``wb``; None
        when fewer than 100 lit cells are usable.
    """
    from pipeline.luminance import camera_to_luminance

    h, w = seg.tile.shape
    u = seg.unit
    b = max(1, int(math.ceil(max(h, w) / max_grid)))
    hb, wb = h // b, w // b
    used = ~(samples.clipped | samples.floor | samples.nonfinite)
    gx, gy = gradient
    cx, cy = 0.5 * w * u, 0.5 * h * u

    # Whole-grid arithmetic and reshape sums (no index lists of the lit area).
    y = camera_to_luminance(samples.rgb.astype(np.float64), np.asarray(camera_to_xyz, float))
    sel = seg.lit_far & used & (y > 0)
    n_sel = int(sel.sum())
    if n_sel < 100:
        return None
    plane = gx * ((np.arange(w) + 0.5) * u - cx)[None, :] + gy * ((np.arange(h) + 0.5) * u - cy)[:, None]
    x = np.where(sel, np.log(np.where(sel, y, 1.0)) - plane, 0.0)
    x = np.where(sel, x - x.sum() / n_sel, 0.0)
    m = sel[:hb * b, :wb * b].reshape(hb, b, wb, b).sum(axis=(1, 3), dtype=np.float64)
    xs = x[:hb * b, :wb * b].reshape(hb, b, wb, b).sum(axis=(1, 3))
    occupied = m > 0
    xb = np.where(occupied, xs / np.maximum(m, 1), 0.0)
    # Any size >= 2n - 1 gives the linear (not circular) correlation; a
    # 5-smooth one keeps pocketfft off its slow prime-length path.
    shape = (_fft_size(2 * hb), _fft_size(2 * wb))
    fx = np.fft.rfft2(xb, s=shape)
    fm = np.fft.rfft2(occupied.astype(np.float64), s=shape)
    num = np.fft.irfft2(fx * np.conj(fx), s=shape)
    den = np.fft.irfft2(fm * np.conj(fm), s=shape)
    # Lags seen by fewer than 20 cell pairs are too noisy to use.
    cov = np.where(den > 20, num / np.maximum(den, 1.0), 0.0)
    return {"cov": cov, "shape": shape, "b": b, "hb": hb, "wb": wb}


def texture_variance(seg: Segmentation, samples, camera_to_xyz, pairs: PairedBands, *,
                     max_grid: int = 256, covariance: dict | None = None) -> dict:
    """Variance of ln k from albedo texture correlated *between* pairs, which resampling pairs misses.

    The pair bootstrap sees each pair's own scatter; texture that is
    correlated over more than a pair (mottling at the scale of the shadow)
    moves all pairs together.  Its share is estimated from the lit area
    itself, where the light is uniform: the autocovariance C(d) of its
    detrended ln L (masked, by FFT, on a grid of at most ``max_grid`` cells
    a side) is summed against the autocorrelation A(d) of the estimator's
    weights (+ on lit bands, − on shadow bands)::

        var_between = Σ_d A(d) C(d) − Σ_pairs Σ_d A_p(d) C(d)

    The second sum (each pair with itself) is what the bootstrap already
    holds, white noise included, so it is taken out.

    Parameters
    ----------
    seg, samples, camera_to_xyz, pairs
        As for :func:`paired_bands`, and its result.
    max_grid
        Longest side of the covariance grid [cells].
    covariance
        The result of :func:`texture_covariance` for ``pairs.gradient`` if
        already computed, or a function returning it (e.g. the ``result`` of a
        computation running on another thread), called only when needed.

    Returns
    -------
    dict
        ``total``, ``within`` and ``between`` [ln-units²], ``cell`` [samples].
    """
    if callable(covariance):
        covariance = covariance()
    cv = covariance if covariance is not None else texture_covariance(
        seg, samples, camera_to_xyz, pairs.gradient, max_grid=max_grid)
    if cv is None:
        return {"total": 0.0, "within": 0.0, "between": 0.0,
                "cell": max(1, int(math.ceil(max(seg.tile.shape) / max_grid)))}
    cov, shape, b, hb, wb = cv["cov"], cv["shape"], cv["b"], cv["hb"], cv["wb"]
    used = ~(samples.clipped | samples.floor | samples.nonfinite)

    def cells(mask):
        rows, cols = np.divmod(np.flatnonzero(mask), mask.shape[1])
        keep = (rows < hb * b) & (cols < wb * b)
        return rows[keep], cols[keep], (rows[keep] // b) * wb + cols[keep] // b

    pair_of_tile = np.full(int(seg.tile.max()) + 1, -1, dtype=np.int64)
    pair_of_tile[pairs.tiles] = np.arange(pairs.n)
    wsum = pairs.weight.sum()
    weights = np.zeros(hb * wb)
    per_pair = []
    for band, n_side, sign in ((seg.lit_band, pairs.lit_n, 1.0), (seg.shadow_band, pairs.shadow_n, -1.0)):
        r, c, ci = cells(band & used)
        pidx = pair_of_tile[seg.tile[r, c]]
        ok = pidx >= 0
        r, c, ci, pidx = r[ok], c[ok], ci[ok], pidx[ok]
        om = sign * pairs.weight[pidx] / n_side[pidx] / wsum
        weights += np.bincount(ci, weights=om, minlength=hb * wb)
        per_pair.append((r // b, c // b, pidx, om))
    total = _lagged_sum(weights.reshape(hb, wb), cov, shape) if hb * wb else 0.0
    rb = np.concatenate([p[0] for p in per_pair])
    cb = np.concatenate([p[1] for p in per_pair])
    pb = np.concatenate([p[2] for p in per_pair])
    ob = np.concatenate([p[3] for p in per_pair])
    # Each pair with itself: sum over its cells of W_a W_b C(a - b), on the
    # weights aggregated per (pair, covariance cell) — a few cells per pair.
    key, inv = np.unique((pb * hb + rb) * wb + cb, return_inverse=True)
    wk = np.bincount(inv.ravel(), weights=ob, minlength=key.size)
    pk, rem = np.divmod(key, hb * wb)
    rk, ck = np.divmod(rem, wb)
    starts = np.searchsorted(pk, np.arange(pairs.n + 1))
    size = np.diff(starts)
    n_of = size[pk]  # cells in the pair of each cell
    i = np.repeat(np.arange(key.size), n_of)
    offs = np.arange(i.size) - np.repeat(np.cumsum(n_of) - n_of, n_of)
    j = starts[pk][i] + offs
    lag_r = (rk[i] - rk[j]) % shape[0]
    lag_c = (ck[i] - ck[j]) % shape[1]
    within = float(np.sum(wk[i] * wk[j] * cov[lag_r, lag_c]))
    return {"total": total, "within": within, "between": max(total - within, 0.0), "cell": b}


def ratio_replicates(seg: Segmentation, samples, camera_to_xyz, pairs: PairedBands, n: int,
                     rng: np.random.Generator, *, texture: bool = True,
                     covariance: dict | None = None) -> tuple[np.ndarray, dict]:
    """Replicates of k for the interval: the pair bootstrap, widened for between-pair texture.

    The bootstrap replicates' spread in ln k is scaled by
    ``sqrt((var_boot + var_between) / var_boot)`` (see
    :func:`texture_variance`), so the percentile interval holds both.

    Returns
    -------
    replicates : numpy.ndarray
        (n,) replicates of k.
    info : dict
        ``bootstrap_var_ln_k``, ``texture_var_ln_k`` and ``inflation``.
    """
    boot = bootstrap_pairs(pairs, n, rng)
    info = {"bootstrap_var_ln_k": None, "texture_var_ln_k": None, "inflation": 1.0}
    if boot.size < 2:
        return boot, info
    k = pairs.ratio
    lb = np.log(boot / k)
    vb = float(np.var(lb))
    info["bootstrap_var_ln_k"] = vb
    if texture and vb > 0:
        tv = texture_variance(seg, samples, camera_to_xyz, pairs, covariance=covariance)
        f = math.sqrt((vb + tv["between"]) / vb)
        info.update(texture_var_ln_k=tv["between"], inflation=f)
        boot = k * np.exp(f * lb)
    return boot, info


def _segment_options(st, image) -> dict:
    scale = getattr(st, "segment_scale", None)
    if not scale:
        # The coarsest grid that keeps the benchmark's error bound (docs/performance.md).
        from pipeline.plan import recommended_segment_scale

        scale = recommended_segment_scale(image.width, image.height, image.unit)
    opts = {"scale": int(scale),
            "penumbra_margin_px": getattr(st, "penumbra_margin", None),
            "clip_threshold": st.clip_threshold, "max_clipped_fraction": st.max_clipped_fraction}
    band = getattr(st, "band_width", None)
    if band is not None:
        opts["band_px"] = band
    return opts


def _region_from_pairs(stats, lmean_rgb, camera_to_xyz):
    """RegionStats whose mean is the pair-weighted mean (so lit/shadow is the paired k)."""
    m = np.asarray(camera_to_xyz, dtype=np.float64)
    mean_value = float(m[1] @ lmean_rgb)
    scale = stats.exposure.scale
    return replace(stats, mean_value=mean_value, mean_rgb=tuple(float(v) for v in lmean_rgb),
                   mean_luminance=mean_value * scale,
                   mean_xyz=tuple(float(v) for v in (m @ lmean_rgb) * scale))


def _read(path, st, *, preload=()):
    """Decode as :func:`pipeline.solve.solve` does (tone curve of display input included)."""
    from pipeline.decode import read_image

    opts = {"preload": preload}
    if getattr(st, "tone_curve", None) is not None or getattr(st, "response", None) is not None:
        from pipeline.tone import parse_tone_curve

        opts["tone_curve"] = parse_tone_curve(st.tone_curve, response=st.response)
    return read_image(path, max_megapixels=st.max_megapixels, colourspace=st.colourspace, **opts)


def _sun_model(st, image):
    """SunParams and the real-sky run model (sun position from EXIF, tilt ...) when available."""
    from pipeline.sun import SunParams

    base = dict(sun_sky_ratio=st.sun_sky_ratio, sun_sky_ratio_sigma=st.sun_sky_ratio_sigma,
                sky_view_factor=st.sky_view_factor, bootstrap=st.bootstrap,
                confidence=st.confidence, seed=st.seed)
    try:
        from pipeline.skymodel import prepare_run
    except ImportError:
        return SunParams(zenith_deg=st.sun_zenith, **base), None
    model = prepare_run(st, getattr(image, "metadata", None), path=image.path)
    return SunParams(**base, **model.sun_params()), model


def _report_model(sol, st, model) -> None:
    if model is None:
        return
    from pipeline.skymodel import report_run

    extra, rows, notes = report_run(st, model, sol.sun, sol.lit, sol.shadow)
    sol.extra.update(extra)
    sol.extra_rows.extend(rows)
    sol.warnings.extend(notes)


def measure_auto(image, settings, *, exposure=None, params=None):
    """Segment one decoded image and infer the sun from its paired bands.

    Parameters
    ----------
    image
        A :class:`pipeline.decode.Image`.
    settings
        :class:`pipeline.config.Settings`.
    exposure
        Exposure to normalise with (default: the image's own; it cancels in k).
    params
        :class:`pipeline.sun.SunParams`; default from ``settings``.

    Returns
    -------
    lit, shadow : pipeline.regions.RegionStats
        Region statistics of the measured bands, with the pair-weighted means.
    sun : pipeline.sun.SunResult
    seg : Segmentation
    pairs : PairedBands
    warnings : list of str
    info : dict
        Bootstrap and texture variances of ln k and the widening applied
        (see :func:`ratio_replicates`), and ``global_means_ratio``: k from the
        plain means of each whole class beyond the margins, for comparison.
    """
    from pipeline.concurrency import background, threads

    st = settings
    warns: list[str] = []
    seg, smp = segment(image, **_segment_options(st, image))

    gradient = albedo_trend(seg, smp, image.camera_to_xyz)
    # The lit area's texture covariance needs only the segmentation and the
    # gradient: for a large grid it is computed on a second thread while the
    # pairs, the regions and the bootstrap are computed on this one.
    n_boot = params.bootstrap if params is not None else st.bootstrap
    job = (background(lambda: texture_covariance(seg, smp, image.camera_to_xyz, gradient))
           if seg.tile.size >= 100_000 and threads() >= 2 and n_boot > 0 else None)
    try:
        pairs = paired_bands(seg, smp, image.camera_to_xyz, gradient=gradient)
        if pairs.n < 2:
            raise RegionError(f"found a shadow but only {pairs.n} usable edge pair(s) after rejection; "
                              "give ROIs or a larger shadow", path=image.path)
        return _measure_pairs(image, st, seg, smp, pairs, warns, exposure, params,
                              None if job is None else job.result)
    finally:
        if job is not None:
            job.wait()  # never leave it running past a failure (it would take a core)


def _measure_pairs(image, st, seg, smp, pairs, warns, exposure, params, covariance):
    """The rest of :func:`measure_auto`: regions, bootstrap and the sun, from the pairs."""
    from pipeline.regions import measure_samples
    from pipeline.sun import infer

    name = Path(seg.path).name
    if pairs.n < 20:
        warns.append(f"{name}: only {pairs.n} edge pairs: the bootstrap interval is "
                     "rough (a longer shadow edge gives a better one)")
    if seg.margin_source == "measured" and seg.penumbra_width_px is not None and seg.profile and \
            seg.margin_px > 0.5 * float(np.max(np.abs(seg.profile[0]))):
        warns.append(f"{name}: the luminance across the detected edges does not level off within "
                     f"{float(np.max(np.abs(seg.profile[0]))):.0f} px (margin {seg.margin_px:.0f} px): "
                     "these look like material edges or a very soft shadow, not one surface in sun "
                     "and shade; check --plot, or give --penumbra-margin or ROIs")
    lr = np.log(pairs.lit_mean / pairs.shadow_mean)
    scatter = 1.4826 * float(_median(np.abs(lr - _median(lr)))) if lr.size >= 3 else 0.0
    if scatter > 0.15:
        warns.append(f"{name}: the edge pairs disagree (robust sd of their ratios {100 * scatter:.0f} %): "
                     "the edges found are not all the same surface in sun and shade; check --plot")
    # measure_samples() sees the band cells with their clipped ones, so its counts
    # and its clipped-fraction rule are those of every other region.
    common = dict(exposure=exposure, max_clipped_fraction=st.max_clipped_fraction)
    if params is None:
        params = _sun_model(st, image)[0]
    rng = np.random.default_rng([params.seed, 4])

    lit0 = measure_samples(image, smp, name="lit", mask=seg.lit_band, where="lit bands", **common)
    sh0 = measure_samples(image, smp, name="shadow", mask=seg.shadow_band, where="shadow bands", **common)
    global_k = _global_ratio(seg, smp, image.camera_to_xyz)
    boot, boot_info = (ratio_replicates(seg, smp, image.camera_to_xyz, pairs, params.bootstrap, rng,
                                        covariance=covariance)
                       if params.bootstrap > 0 else (None, {}))
    warns.extend(lit0.warnings)
    warns.extend(sh0.warnings)
    _, _, lrgb, srgb = pairs.weighted_means()
    lit = _region_from_pairs(lit0, lrgb, image.camera_to_xyz)
    shadow = _region_from_pairs(sh0, srgb, image.camera_to_xyz)
    sun = infer(lit, shadow, params, ratio_boot=boot)
    if boot is not None:
        sun = replace(sun, interval_method=(
            f"paired block bootstrap over {pairs.n} edge pairs ({seg.tile_px:g}-px tiles, "
            f"bands from {seg.margin_px:.1f} (lit) / {seg.shadow_margin_px:.1f} (shadow) px to "
            f"{seg.band_px:g} px further from the edge), {params.bootstrap} resamples of whole "
            "pairs, expanded percentile interval, widened x"
            f"{boot_info.get('inflation', 1.0):.2f} for texture correlated between pairs (lit-area "
            "autocovariance)"))
    warns.extend(sun.warnings)
    boot_info = dict(boot_info, global_means_ratio=global_k)
    return lit, shadow, sun, seg, pairs, warns, boot_info


def _global_ratio(seg, smp, camera_to_xyz) -> float:
    from pipeline.luminance import camera_to_luminance

    used = ~(smp.clipped | smp.floor | smp.nonfinite)
    # Y is linear in RGB: the ratio of mean Y is that of Y of the mean RGB.
    y = camera_to_luminance(smp.rgb, np.asarray(camera_to_xyz, dtype=np.float32))

    def mean(mask):
        return float(np.sum(y[mask & used], dtype=np.float64)) / max(int((mask & used).sum()), 1)

    return mean(seg.lit_far) / mean(seg.shadow_far)


def _seg_extra(seg: Segmentation, pairs: PairedBands, global_k: float | None) -> dict:
    return {
        "method": ("Otsu threshold on smoothed log10 luminance; paired edge bands; pair bootstrap "
                   "widened for texture correlated between pairs"),
        "segment_scale": seg.scale,
        "sample_px": seg.unit // seg.scale,
        "cell_px": seg.unit,
        "threshold_log10_luminance": seg.threshold_log10,
        "class_contrast": seg.contrast,
        "separability": seg.separability,
        "penumbra_width_10_90_px": seg.penumbra_width_px,
        "penumbra_margin_px": seg.margin_px,
        "penumbra_margin_shadow_px": seg.shadow_margin_px,
        "penumbra_margin_source": seg.margin_source,
        "band_px": seg.band_px,
        "tile_px": seg.tile_px,
        "border_px": seg.border_px,
        "pairs": pairs.n,
        "pairs_rejected_outliers": pairs.rejected_outliers,
        "albedo_gradient_per_px": list(pairs.gradient),
        "shadow_fraction": float(seg.shadow.mean()),
        "lit_band_samples": int(seg.lit_band.sum()) * seg.scale ** 2,
        "shadow_band_samples": int(seg.shadow_band.sum()) * seg.scale ** 2,
        "samples_excluded": dict(seg.excluded),
        "global_means_ratio": global_k,
    }


def _rows(seg, pairs, global_k, k):
    ex = seg.excluded
    excl = ", ".join(f"{v} {k_.replace('_', ' ')}" for k_, v in ex.items() if v and not k_.startswith("pairs"))
    rows = [
        ("segmentation", f"Otsu on log10 L at {seg.scale}x{seg.scale} samples: threshold "
                         f"{seg.threshold_log10:.3f}, classes x{seg.contrast:.2f} apart, shadow "
                         f"{100 * seg.shadow.mean():.1f} % of the frame"),
        ("penumbra", (f"10-90 % width {seg.penumbra_width_px:.1f} px; " if seg.penumbra_width_px is not None
                      else "") + f"margin {seg.margin_px:.1f} px lit / {seg.shadow_margin_px:.1f} px "
                                 f"shadow ({seg.margin_source}), "
                                 f"bands {seg.band_px:g} px deep"),
        ("edge pairs", f"{pairs.n} pairs of {seg.tile_px:g}-px tiles ({pairs.rejected_outliers} outliers, "
                       f"{ex['pairs_dropped_clipped']} clipped dropped)"),
        ("excluded samples", excl or "none"),
    ]
    if global_k is not None and math.isfinite(global_k):
        rows.append(("global means k", f"{global_k:.5g} (paired bands: {k:.5g}; a difference means "
                                       "the albedo varies across the frame)"))
    return rows


def solve_auto(path, settings=None, *, truth: dict | None = None):
    """``sunshade solve IMAGE`` with no ROI: find the regions, measure, infer.

    Parameters
    ----------
    path
        The single image (RAW, EXR, TIFF, JPEG ...).
    settings
        :class:`pipeline.config.Settings`; defaults if None.
    truth
        Optional synthetic ``truth.json`` dict to compare with.

    Returns
    -------
    pipeline.solve.Solution
        With ``extra["segmentation"]`` (threshold, margin, pairs, exclusion
        counts, global-means ratio) and the :class:`Segmentation` in
        ``artifacts["segmentation"]`` for plots and masks.

    Raises
    ------
    RegionError
        No shadow or no lit area large enough, or nothing left to measure.
    """
    from pipeline.config import Settings
    from pipeline.exposure import apply_overrides
    from pipeline.solve import Solution, compare_with_truth

    st = settings or Settings()
    # Imported while LibRaw unpacks the file.
    img = _read(path, st, preload=("numpy.random", "numpy.fft", "statistics", "pipeline.ndi",
                                   "pipeline.sun", "pipeline.skymodel"))
    warns = list(img.warnings)
    # Before any pixels are measured: a sun below the horizon fails fast.
    params, model = _sun_model(st, img)
    exp = apply_overrides(img.exposure, st.exposure_overrides("lit"))
    lit, shadow, sun, seg, pairs, w2, boot_info = measure_auto(img, st, exposure=exp, params=params)
    warns.extend(w2)
    global_k = boot_info.pop("global_means_ratio")
    kind, src = img.kind, img.matrix_source
    img.release()
    rows = _rows(seg, pairs, global_k, sun.ratio_lit_shadow)
    if boot_info.get("texture_var_ln_k") is not None:
        rows.append(("interval", f"pair bootstrap sd of ln k {math.sqrt(boot_info['bootstrap_var_ln_k']):.4f}"
                                 f", texture between pairs {math.sqrt(boot_info['texture_var_ln_k']):.4f}: "
                                 f"widened x{boot_info['inflation']:.2f}"))
    sol = Solution(lit=lit, shadow=shadow, sun=sun, kinds=(kind, kind), matrix_sources=(src, src),
                   warnings=warns, settings=st,
                   extra={"segmentation": dict(_seg_extra(seg, pairs, global_k), **{
                       "interval_" + key: value for key, value in boot_info.items()})},
                   extra_rows=rows)
    _set_artifacts(sol, {"segmentation": seg})
    _report_model(sol, st, model)
    if truth is not None:
        sol.truth = compare_with_truth(sol, truth)
    return sol


def _set_artifacts(sol, value: dict) -> None:
    if hasattr(sol, "artifacts") and isinstance(getattr(sol, "artifacts"), dict):
        sol.artifacts.update(value)
    else:
        sol.artifacts = dict(value)


def _auto_region_mask(image, which: str, st):
    """The measurable part of one image of a pair: the requested class if a shadow is
    found, otherwise every usable sample away from the border and hot spots.

    Returns the mask, the :class:`Segmentation` (or None), how the region was
    chosen, and the samples (or cells) the mask is on.
    """
    from pipeline.luminance import camera_to_luminance, cell_samples
    from pipeline.ndi import binary_dilation

    opts = _segment_options(st, image)
    try:
        seg, smp = segment(image, **opts)
        mask = seg.lit_far if which == "lit" else seg.shadow_far
        return mask, seg, f"{which} class of a detected shadow edge", smp
    except RegionError:
        pass
    s = cell_samples(image, opts["scale"], clip_threshold=st.clip_threshold)
    h, w = s.shape
    u = s.unit
    border_px = max(8.0, 0.01 * min(image.width, image.height))
    bs = int(math.ceil(border_px / u))
    mask = np.zeros((h, w), dtype=bool)
    mask[bs:h - bs, bs:w - bs] = True
    y = camera_to_luminance(s.rgb, image.camera_to_xyz.astype(np.float32))
    good = ~(s.clipped | s.floor | s.nonfinite) & np.isfinite(y)
    if good.any():
        hot = y > 4.0 * _median(y[good])
        mask &= ~binary_dilation(hot, _disk(2))
    return mask, None, "whole frame less border and hot spots (one light in the frame)", s


def solve_auto_pair(lit_path, shadow_path, settings=None, *, truth: dict | None = None):
    """A LIT SHADOW pair with ``--auto-regions``: automatic regions inside each image.

    In the lit image the lit class (or, with no shadow in it, the whole
    usable frame) is measured; in the shadow image the shadow class (or the
    whole usable frame).  Border, hot spots, clipped and floor samples are
    excluded in both.  The two regions are in different frames, so the
    bootstrap resamples their blocks independently.

    Returns
    -------
    pipeline.solve.Solution
    """
    from pipeline.config import Settings
    from pipeline.exposure import apply_overrides
    from pipeline.regions import measure_samples
    from pipeline.solve import Solution, _reconcile_exposures, compare_with_truth
    from pipeline.sun import infer

    st = settings or Settings()
    warns: list[str] = []
    common = dict(max_clipped_fraction=st.max_clipped_fraction)
    img = _read(lit_path, st)
    warns.extend(img.warnings)
    params, model = _sun_model(st, img)
    lit_exp = apply_overrides(img.exposure, st.exposure_overrides("lit"))
    mask, seg_l, how_l, smp = _auto_region_mask(img, "lit", st)
    lit_pre = measure_samples(img, smp, name="lit", mask=mask, exposure=lit_exp, where=how_l, **common)
    del smp
    kinds0, src0, lit_p = img.kind, img.matrix_source, img.path
    img.release()
    img2 = _read(shadow_path, st)
    warns.extend(img2.warnings)
    sh_exp = apply_overrides(img2.exposure, st.exposure_overrides("shadow"))
    lit_exp2, sh_exp2 = _reconcile_exposures(lit_exp, sh_exp, lit_p, img2.path, warns)
    mask2, seg_s, how_s, smp2 = _auto_region_mask(img2, "shadow", st)
    shadow = measure_samples(img2, smp2, name="shadow", mask=mask2, exposure=sh_exp2, where=how_s, **common)
    del smp2
    kinds1, src1 = img2.kind, img2.matrix_source
    img2.release()
    lit = replace(lit_pre, exposure=lit_exp2, mean_luminance=lit_pre.mean_value * lit_exp2.scale,
                  mean_xyz=tuple(v / lit_exp.scale * lit_exp2.scale for v in lit_pre.mean_xyz))
    warns.extend(lit.warnings)
    warns.extend(shadow.warnings)
    if kinds0 != kinds1:
        warns.append(f"the lit image is {kinds0} and the shadow image {kinds1}: their units differ "
                     "unless both were calibrated alike")
    sun = infer(lit, shadow, params)
    warns.extend(sun.warnings)
    sol = Solution(lit=lit, shadow=shadow, sun=sun, kinds=(kinds0, kinds1), matrix_sources=(src0, src1),
                   warnings=warns, settings=st,
                   extra={"auto_regions": {"lit": how_l, "shadow": how_s}},
                   extra_rows=[("auto regions", f"lit image: {how_l}; shadow image: {how_s}")])
    _set_artifacts(sol, {"pair_masks": (mask, mask2), "pair_segmentations": (seg_l, seg_s)})
    _report_model(sol, st, model)
    if truth is not None:
        sol.truth = compare_with_truth(sol, truth)
    return sol


# --------------------------------------------------------------------------- masks on disk

def _write_png(path: Path, mask: np.ndarray, unit: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import image as mpimg

    full = np.repeat(np.repeat(np.asarray(mask, dtype=bool), unit, axis=0), unit, axis=1)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        mpimg.imsave(tmp, np.where(full, 255, 0).astype(np.uint8), cmap="gray", vmin=0, vmax=255,
                     format="png")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def save_masks(sol, outdir) -> list[Path]:
    """Write the masks of a solution as 8-bit PNGs (255 inside) at the image's pixel size.

    Auto regions: ``shadow.png`` and ``lit.png`` (the detected classes),
    ``shadow_measured.png`` and ``lit_measured.png`` (the paired bands that
    were measured).  ROIs: the two measured rectangles.

    Parameters
    ----------
    sol
        A :class:`pipeline.solve.Solution`.
    outdir
        Folder (created).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the mask folder ({exc.strerror})") from None
    art = getattr(sol, "artifacts", None) or {}
    written = []
    seg = art.get("segmentation")
    if seg is not None:
        for name, m in (("shadow", seg.shadow), ("lit", seg.lit), ("shadow_measured", seg.shadow_band),
                        ("lit_measured", seg.lit_band)):
            p = out / f"{name}.png"
            _write_png(p, m, seg.unit)
            written.append(p)
        return written
    if "pair_masks" in art:
        for name, m, reg in (("lit_measured", art["pair_masks"][0], sol.lit),
                             ("shadow_measured", art["pair_masks"][1], sol.shadow)):
            p = out / f"{name}.png"
            _write_png(p, m, reg.unit)
            written.append(p)
        return written
    from pipeline.decode import read_image

    for name, reg in (("lit_measured", sol.lit), ("shadow_measured", sol.shadow)):
        img = read_image(reg.path, max_megapixels=sol.settings.max_megapixels,
                         colourspace=sol.settings.colourspace)
        u = img.unit
        m = np.zeros((img.height // u, img.width // u), dtype=bool)
        if reg.roi is not None:
            x, y, w_, h_ = reg.roi
            m[y // u:(y + h_) // u, x // u:(x + w_) // u] = True
        else:
            m[:] = True
        img.release()
        p = out / f"{name}.png"
        _write_png(p, m, u)
        written.append(p)
    return written
