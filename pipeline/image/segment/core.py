"""sunshade.image.segment.core."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.concurrency import parallel as _parallel
from sunshade.concurrency import threads as _threads
from sunshade.errors import RegionError, UsageError
from sunshade.image import ndi
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.samples import cell_samples
from sunshade.image.segment.edges import (
    crossings_10_90,
    disk_footprint,
    edge_profile,
    edt_near_edges,
    median,
    penumbra_margins,
)

__all__ = [
    "Segmentation",
    "segment",
]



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


def _fail_no_shadow(path, what):
    raise RegionError(f"no shadow found automatically: {what}; give --lit-roi X,Y,W,H and "
                      "--shadow-roi X,Y,W,H, or photograph sunlit ground with a shadow on it", path=path)


def segment(image, *, scale: int = 1, penumbra_margin_px: float | None = None,
            band_px: float = 16.0, tile_px: float | None = None, border_px: float | None = None,
            clip_threshold: float = 0.98, max_clipped_fraction: float = 0.02,
            specular_factor: float = 4.0, min_contrast: float = 1.5, max_valley: float = 0.5,
            min_region_fraction: float = 0.002, smooth: float = 1.0) -> tuple[Segmentation, object]:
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
        See :func:`sunshade.image.samples.samples` [1].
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
    samples : sunshade.image.samples.Samples
        The cells (reused by the measurement), see :func:`sunshade.image.samples.cell_samples`.

    Raises
    ------
    RegionError
        No shadow (or no lit area) large enough, or no pair survives the rejection.
    UsageError
        A parameter is out of range.
    """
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
                          float(median(mean_b[used])))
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
    fp = disk_footprint(r)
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
    med_sh = float(median(logy[sh & usable])) if n_sh else -math.inf
    med_lit = float(median(logy[~sh & usable])) if n_lit else math.inf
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
            return edt_near_edges(mask, u, max_px)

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
    specular = ndi.binary_dilation(hot, disk_footprint(2)) if hot.any() else hot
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
            prof = edge_profile(y, in_profile, signed, u, reach)
            if prof is None:
                break
            profile = prof
            crossings = crossings_10_90(*prof)
            if crossings is None or max(penumbra_margins(crossings, pad)) <= reach / 2 or reach >= limit:
                break
            reach = min(2 * reach, limit)
        width = None if crossings is None else crossings[1] - crossings[0]
        margin, margin_sh = penumbra_margins(crossings, pad)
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
