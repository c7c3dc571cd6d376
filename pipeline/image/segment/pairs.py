"""Step 5 of the segmentation: the bands on each side of the edge, paired by edge tile.

Cells between a side's margin and margin + band are keyed by the tile of
their nearest edge point; a tile with enough usable cells on both sides, and
neither side too clipped, is a pair: the same patch of ground in sun and in
shade, a few tens of pixels apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sunshade.errors import RegionError
from sunshade.image.segment.classes import Classes
from sunshade.image.segment.margins import Margins, band_masks

__all__ = [
    "NoEdgePairsError",
    "Pairs",
    "far_masks",
    "paired_tiles",
]


class NoEdgePairsError(RegionError):
    """A shadow was found but no edge tile keeps both a lit and a shadow band.

    Its own class so that the app can name what to change (the penumbra
    margin, or regions given by hand).
    """


@dataclass(frozen=True)
class Pairs:
    """The measured bands and the pair each of their cells belongs to.

    Attributes
    ----------
    lit_far, shadow_far
        (h, w) measurable cells of each class at least its side's margin from the edge.
    lit_band, shadow_band
        (h, w) the cells of those within the band depth, in a kept pair.
    tile
        (h, w) int32 dense pair index of each band cell, -1 elsewhere.
    tile_centres_px
        (n, 2) (x, y) centre of each pair's edge tile [px].
    tile_px
        Side of a pair tile [px] (a whole number of cells).
    dropped_clipped, dropped_one_sided
        Pairs dropped as clipped, and tiles with band cells on one side only [pairs].
    """

    lit_far: np.ndarray = field(repr=False)
    shadow_far: np.ndarray = field(repr=False)
    lit_band: np.ndarray = field(repr=False)
    shadow_band: np.ndarray = field(repr=False)
    tile: np.ndarray = field(repr=False)
    tile_centres_px: np.ndarray = field(repr=False)
    tile_px: float
    dropped_clipped: int
    dropped_one_sided: int


def paired_tiles(path: str, cells, used: np.ndarray, cls: Classes, edges, margins: Margins,
                 tile_ok: np.ndarray, measurable: np.ndarray, *, max_clipped_fraction: float,
                 dist=None) -> Pairs:
    """Step 8: the band cells of each side at their segment's margins, grouped into pairs by edge tile.

    Parameters
    ----------
    path : str
        The image file [path].
    cells : sunshade.image.samples.Samples
        The cells (their clipped flags and counts, ``unit`` [px] and ``per_cell`` [samples]).
    used : numpy.ndarray
        (h, w) cells whose value enters a mean [bool].
    cls : Classes
        The cleaned classes (for the refusal's message).
    edges : sunshade.image.segment.profiles.EdgeCells
        The cells near the edge, keyed by tile and distance.
    margins : Margins
        Each segment's margins and the band depth.
    tile_ok : numpy.ndarray
        (n_tiles,) tiles of the verified cast shadow's segments [bool].
    measurable : numpy.ndarray
        (h, w) cells neither in the border, specular nor off the ground [bool].
    max_clipped_fraction : float
        A pair whose lit or shadow band has more than this fraction of its
        samples clipped is dropped [1].
    dist : sunshade.image.segment.margins.Distances, optional
        The classes' distances to the edge: with them the far masks reach
        beyond the edge cells (see :func:`far_masks`).

    Raises
    ------
    NoEdgePairsError
        No pair is kept.
    """
    band = margins.band_px
    lit_band_all, sh_band_all, lit_far, sh_far = band_masks(edges, margins, tile_ok, measurable)
    tile_map = np.where(lit_band_all | sh_band_all, edges.tile, -1)
    nt = edges.n_tiles
    keep, n_clipped, n_one_sided = _kept_pairs(tile_map, nt, lit_band_all, sh_band_all, used, cells,
                                               max_clipped_fraction)
    if not keep.any():
        m_lit, m_sh = margins.lit_px, margins.shadow_px
        why = (f"{n_clipped} pairs were dropped as clipped (expose less)" if n_clipped
               else f"no edge tile has both a lit band {m_lit:.0f}-{m_lit + band:.0f} px and a shadow "
                    f"band {m_sh:.0f}-{m_sh + band:.0f} px from the edge (the shadow is too "
                    "small or too thin for the margin)")
        raise NoEdgePairsError(f"found a shadow ({100 * cls.n_shadow / cls.n_usable:.1f} % of the frame, "
                               f"x{cls.contrast:.2f} darker) but {why}", path=path)
    kept_tile = keep[np.clip(tile_map, 0, None)] & (tile_map >= 0)
    # Dense pair ids 0..n-1 in tile order.
    kept_ids = np.nonzero(keep)[0]
    remap = np.full(nt, -1, dtype=np.int64)
    remap[kept_ids] = np.arange(kept_ids.size)
    tile_dense = np.full(tile_map.shape, -1, dtype=np.int32)
    tile_dense[kept_tile] = remap[tile_map[kept_tile]]
    if dist is not None:
        lit_far, sh_far = far_masks(cls, dist, edges, margins, measurable, lit_far, sh_far,
                                    lit_band_all & kept_tile, sh_band_all & kept_tile)
    return Pairs(lit_far=lit_far, shadow_far=sh_far, lit_band=lit_band_all & kept_tile,
                 shadow_band=sh_band_all & kept_tile, tile=tile_dense,
                 tile_centres_px=edges.tile_centres_px(kept_ids), tile_px=edges.tile_px,
                 dropped_clipped=n_clipped, dropped_one_sided=n_one_sided)


def far_masks(cls: Classes, dist, edges, margins: Margins, measurable: np.ndarray, near_lit: np.ndarray,
              near_shadow: np.ndarray, lit_band: np.ndarray, shadow_band: np.ndarray):
    """(lit_far, shadow_far): every measurable cell of the verified shadow's surface beyond the margins.

    The edge cells (within the profiles' reach) are far beyond their own
    segment's margins (``near_*``, from :func:`band_masks`); the cells beyond
    that reach are far by their distance to the edge.  Only the connected
    parts of each class that hold a measured band count: they are the
    surface the verified shadow falls on and that shadow (a paint stripe, a
    dark object elsewhere in the frame is not).  The albedo gradient and the
    texture between pairs are estimated over these masks; a strip of 128 px
    along the edge would see neither the surface's slope over the frame nor
    its texture at the scale of the shadow (the strip's own mean takes it out).

    Parameters
    ----------
    cls : Classes
    dist : sunshade.image.segment.margins.Distances
    edges : sunshade.image.segment.profiles.EdgeCells
    margins : Margins
    measurable : numpy.ndarray
        (h, w) cells that may be measured [bool].
    near_lit, near_shadow : numpy.ndarray
        (h, w) the edge cells beyond their segment's margins [bool].
    lit_band, shadow_band : numpy.ndarray
        (h, w) the kept pairs' band cells [bool].
    """
    from scipy import ndimage

    off_edge = edges.side == 0
    out = []
    for cl, d, m_px, near, band in ((cls.lit, dist.lit_px, margins.lit_px, near_lit, lit_band),
                                    (cls.shadow_core, dist.shadow_px, margins.shadow_px, near_shadow,
                                     shadow_band)):
        far = near | (cl & off_edge & measurable & (d >= m_px))
        lab, n = ndimage.label(cl)
        hold = np.zeros(n + 1, dtype=bool)
        hold[np.unique(lab[band])] = True
        hold[0] = False
        out.append(far & hold[lab])
    return out[0], out[1]


def _kept_pairs(tile_map: np.ndarray, nt: int, lit_band: np.ndarray, sh_band: np.ndarray,
                used: np.ndarray, cells, max_clipped_fraction: float):
    """Which tiles are kept pairs: at least 8 usable samples a side, neither side too clipped.

    Parameters
    ----------
    tile_map : numpy.ndarray
        (h, w) int64 tile index of each band cell [tiles].
    nt : int
        Number of tiles [tiles].
    lit_band, sh_band, used : numpy.ndarray
        (h, w) band cells before pairing, and the cells whose value enters a mean [bool].
    cells : sunshade.image.samples.Samples
        Their clipped flags and per-cell clipped counts.
    max_clipped_fraction : float
        See :func:`paired_tiles` [1].

    Returns
    -------
    keep : numpy.ndarray
        (nt,) kept tiles [bool].
    n_clipped, n_one_sided : int
        Tiles dropped as clipped, and tiles with usable band samples on one side only [pairs].
    """
    cell_n = cells.per_cell  # samples per cell: the counts below are in samples
    lit_tot = _samples_per_tile(tile_map, lit_band, nt, cell_n)
    sh_tot = _samples_per_tile(tile_map, sh_band, nt, cell_n)
    # Clipped *samples* per pair (a cell is excluded for one, but counts one).
    clip_n = cells.clipped_count if cells.clipped_count is not None else cells.clipped.astype(np.int32)
    lit_clip = np.bincount(tile_map[lit_band], weights=clip_n[lit_band], minlength=nt)
    sh_clip = np.bincount(tile_map[sh_band], weights=clip_n[sh_band], minlength=nt)
    lit_use = _samples_per_tile(tile_map, lit_band & used, nt, cell_n)
    sh_use = _samples_per_tile(tile_map, sh_band & used, nt, cell_n)
    both = (lit_use >= 8) & (sh_use >= 8)
    clipped_pair = both & ((lit_clip > max_clipped_fraction * np.maximum(lit_tot, 1))
                           | (sh_clip > max_clipped_fraction * np.maximum(sh_tot, 1)))
    n_one_sided = int(((lit_use > 0) | (sh_use > 0)).sum() - both.sum())
    return both & ~clipped_pair, int(clipped_pair.sum()), n_one_sided


def _samples_per_tile(tile_map: np.ndarray, mask: np.ndarray, nt: int, cell_n: int) -> np.ndarray:
    """(nt,) samples of ``mask`` in each tile [samples].

    Parameters
    ----------
    tile_map : numpy.ndarray
        (h, w) int64 tile index, >= 0 on ``mask`` [tiles].
    mask : numpy.ndarray
        (h, w) cells to count [bool].
    nt : int
        Number of tiles [tiles].
    cell_n : int
        Samples per cell [samples].
    """
    return np.bincount(tile_map[mask], minlength=nt) * cell_n
