"""Distances to the shadow edge, and the penumbra margins: per edge segment, where the profile has converged.

The distances come from bounded transforms (:func:`class_distances`), exact
out to the reach asked for.  The margins (:func:`converged_margins`) are
chosen per edge segment of the accepted shadow group, not from one median
profile of the frame (a widening or long-tailed penumbra would leave partial
sun in the bands where it is wider):

1. each segment's fitted profile ``S + (L − S) Φ((x − x0)/σ)``
   (:func:`sunshade.image.segment.profiles.fit_profiles`) puts its bands
   where the model leaves a bias below ``MODEL_BIAS`` in k
   (:func:`model_margins`: the shadow side needs more, its partial sun is
   amplified by k − 1); σ is at least the group's quartile, so a segment
   whose fit came out narrow by noise does not stay inside its penumbra;
2. the bands then move outward in steps of half a σ until k stops changing
   within its noise (the paired per-tile changes' standard error) or by
   less than ``MODEL_BIAS`` for two steps in a row — cross-fitted: the
   edge tiles are split into two folds (a checkerboard of blocks along the
   edge), each fold steps alone, and each is measured at the margins the
   other chose, so the choice does not see the noise it is measured with;
3. what the choice leaves uncertain — the change over the next step, the
   tail the profile fit extrapolates beyond the final bands, and half the
   difference the two folds' choices make — is a variance of ln k the
   interval adds (:attr:`Margins.sd_ln_k`).

``--penumbra-margin`` sets both margins instead (no convergence).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from sunshade.concurrency import TWO_THREAD_MIN_CELLS, parallel, threads
from sunshade.image.robust import median
from sunshade.image.segment.edges import edt_near_edges
from sunshade.image.segment.profiles import band_sums

__all__ = [
    "MODEL_BIAS",
    "ERF_10_90",
    "Distances",
    "Margins",
    "class_distances",
    "reach_bounds_px",
    "model_margins",
    "converged_margins",
    "fold_sides",
    "other_fold_fits",
    "block_se",
    "fixed_margins",
    "band_masks",
]


#: Relative bias of k the fitted profile may leave in the bands [1] (the
#: starting margins; the convergence takes them further if k still moves).
MODEL_BIAS = 1e-3

#: 10–90 % width of an erf profile over its σ: 2 Φ⁻¹(0.9) [1].
ERF_10_90 = 2.5631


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
    """The penumbra margins of the accepted segments, the bands beyond them, and their uncertainty.

    Attributes
    ----------
    lit_px, shadow_px
        Median margin on the lit and on the shadow side over the accepted
        segments [px] (for the report; each segment has its own).
    segment_lit_px, segment_shadow_px
        (n_segments,) margin of each segment [px] (NaN for segments not used).
    band_px
        Depth of the measured bands beyond the margins [px].
    width_px
        10–90 % width of the widest accepted penumbrae (their 90th percentile) [px], or None.
    source
        ``"converged"`` or ``"flag"``.
    profile
        (distance_px, normalised_luminance) of the accepted segments' mean profile, () if none.
    tile_lit_px, tile_shadow_px
        (n_tiles,) the margins each edge tile is measured at [px]: its
        segment's, at the offset the other fold chose (NaN for tiles not
        used); None with the flag (the segment's margins serve).
    steps
        ((fold, offset_sigmas, k, standard error of the change), ...) of each
        fold's convergence [1].
    converged
        k stopped changing within its noise before the bands ran out of reach (in every fold).
    last_change_ln_k
        |Δ ln k| over the step past the measured margins, all tiles [1].
    tail_ln_k
        The bias of ln k the fitted profiles leave at the chosen margins [1].
    choice_ln_k
        Half the difference of ln k (all tiles) between the two folds' choices [1].
    chosen_sigmas
        The offset each fold chose beyond the model margins [σ] (one value without cross-fitting).
    fold_block_px
        Side of the folds' checkerboard blocks [px]; None without cross-fitting.
    """

    lit_px: float
    shadow_px: float
    band_px: float
    width_px: float | None
    source: str
    segment_lit_px: np.ndarray = field(repr=False, default=None)
    segment_shadow_px: np.ndarray = field(repr=False, default=None)
    tile_lit_px: np.ndarray | None = field(repr=False, default=None)
    tile_shadow_px: np.ndarray | None = field(repr=False, default=None)
    profile: tuple = field(repr=False, default=())
    steps: tuple = ()
    converged: bool = True
    last_change_ln_k: float = 0.0
    tail_ln_k: float = 0.0
    choice_ln_k: float = 0.0
    chosen_sigmas: tuple = ()
    fold_block_px: float | None = None

    @property
    def sd_ln_k(self) -> float:
        """What the margin choice leaves uncertain, as a standard deviation of ln k [1]."""
        return float(math.sqrt(self.last_change_ln_k ** 2 + self.tail_ln_k ** 2 + self.choice_ln_k ** 2))

    def as_dict(self) -> dict:
        return {"source": self.source, "converged": self.converged,
                "steps": [{"fold": f, "offset_sigmas": s, "k": k, "change_se_ln_k": e}
                          for f, s, k, e in self.steps],
                "chosen_offset_sigmas": list(self.chosen_sigmas), "fold_block_px": self.fold_block_px,
                "last_change_ln_k": self.last_change_ln_k, "profile_tail_ln_k": self.tail_ln_k,
                "choice_ln_k": self.choice_ln_k, "sd_ln_k": self.sd_ln_k}


def reach_bounds_px(unit_px: float) -> tuple[float, float]:
    """The profile's reach [px], and the largest the margins may grow to.

    Parameters
    ----------
    unit_px : float
        Side of a segmentation cell [px].

    Returns
    -------
    first, cap : float
        128 px (at least 16 cells) to start with: an erf penumbra of σ = 15 px
        needs its shadow band beyond 55 px; 256 px (at least 32 cells) at
        most: beyond it the profile is other edges', not this penumbra's.
    """
    return max(128.0, 16.0 * unit_px), max(256.0, 32.0 * unit_px)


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
        # Two independent transforms of whole-grid passes (scipy releases the GIL): two threads.
        (d_l, i_l), (d_s, i_s) = parallel(partial(edt_near_edges, lit, unit_px, reach_px),
                                          partial(edt_near_edges, shadow_core, unit_px, reach_px))
    else:
        (d_l, i_l), (d_s, i_s) = (edt_near_edges(lit, unit_px, reach_px),
                                  edt_near_edges(shadow_core, unit_px, reach_px))
    return Distances(lit_px=d_l, lit_nearest=i_l, shadow_px=d_s, shadow_nearest=i_s, reach_px=reach_px)


def model_margins(profiles, k, unit_px: float, *, bias: float = MODEL_BIAS, sigma_floor_px=0.0):
    """(lit, shadow) margins [px] of each segment where its fitted profile leaves ``bias`` in k.

    The lit band reads ``(1 − 1/k)(1 − Φ)`` too dark, the shadow band
    ``(k − 1) Φ`` too bright, with Φ the profile's sun fraction there; each
    margin is where that falls to ``bias``, plus half a cell (the cells'
    own reach across the edge).

    Parameters
    ----------
    profiles : sunshade.image.segment.profiles.Profiles
        The segments' fits (σ on the cells, x0).
    k : numpy.ndarray or float
        The segments' lit/shadow ratio [1].
    unit_px : float
        Side of a cell [px].
    bias : float
        The relative bias allowed [1].
    sigma_floor_px : float or numpy.ndarray
        σ is at least this [px].
    """
    from scipy.special import ndtri

    k = np.maximum(np.asarray(k, dtype=np.float64), 1.0 + 1e-6)
    sig = np.fmax(np.asarray(profiles.sigma_cells_px, dtype=np.float64), sigma_floor_px)
    x0 = np.asarray(profiles.x0_px, dtype=np.float64)
    a_sh = -ndtri(np.clip(bias / (k - 1.0), 1e-15, 0.5))
    a_lit = -ndtri(np.clip(bias * k / (k - 1.0), 1e-15, 0.5))
    pad = 0.5 * float(unit_px)
    return np.maximum(x0 + a_lit * sig, 0.0) + pad, np.maximum(a_sh * sig - x0, 0.0) + pad


def _tile_bands(tile_sums, unit_px: float, m_lit, m_sh, band_px: float, tiles: np.ndarray, y_row: np.ndarray):
    """Per row ``tiles`` of the tile sums: pair weight and the lit and shadow band luminances at the
    margins ``m_lit``, ``m_sh`` (one per row of ``tiles``) [px]."""
    sub = type(tile_sums)(count=tile_sums.count[tiles], x=tile_sums.x[tiles], y=tile_sums.y[tiles],
                          y2=tile_sums.y2[tiles], rgb=tile_sums.rgb[tiles])
    n_l, n_s, rgb_l, rgb_s, _, _ = band_sums(sub, unit_px, m_lit, m_sh, band_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        yl = (rgb_l @ y_row) / n_l
        ys = (rgb_s @ y_row) / n_s
    ok = (n_l > 0) & (n_s > 0) & (yl > 0) & (ys > 0)
    w = np.where(ok, n_l * n_s / np.maximum(n_l + n_s, 1.0), 0.0)
    return w, np.where(ok, yl, np.nan), np.where(ok, ys, np.nan), ok


def _pooled_ln_k(tile_sums, unit_px, m_lit, m_sh, band_px, tiles, y_row) -> float:
    """ln of the pair-weighted k of the rows ``tiles`` at per-row margins [1] (NaN with under two pairs)."""
    w, yl, ys, ok = _tile_bands(tile_sums, unit_px, m_lit, m_sh, band_px, tiles, y_row)
    if ok.sum() < 2:
        return math.nan
    return math.log(np.sum(w[ok] * yl[ok]) / np.sum(w[ok] * ys[ok]))


def _step_outward(tile_sums, unit_px, tiles, base_l, base_s, sig, limit_px, band_px, y_row,
                  step_sigmas, max_steps, row_block=None):
    """Move the bands of the rows ``tiles`` outward until k stops changing: (chosen step, steps, converged).

    The chosen step is the last one whose change of k exceeded the noise (or
    ``MODEL_BIAS``); the loop ends after two calm steps in a row.  ``steps``
    is ((offset [σ], k, standard error of the change, change of ln k), ...).
    ``base_l``, ``base_s`` and ``sig`` are per row of ``tiles`` [px].  With ``row_block`` (a block index per row) the noise is also taken from
    the scatter of the blocks' changes, the larger of the two: the ground's
    texture is coherent over many tiles along the edge, so the tiles'
    scatter alone calls a change of the texture with distance significant,
    and the bands followed it outward (+0.5 % in k on 1600×1200 frames of
    15 % texture, docs/segmentation.md).
    """
    steps: list = []
    prev, chosen, calm = None, None, 0
    for j in range(max_steps + 1):
        t = j * step_sigmas
        m_l, m_s = base_l + t * sig, base_s + t * sig
        if j and float(median(np.maximum(m_l, m_s))) > limit_px:
            break
        w, yl, ys, ok = _tile_bands(tile_sums, unit_px, m_l, m_s, band_px, tiles, y_row)
        if ok.sum() < 2:
            break
        k = float(np.sum(w[ok] * yl[ok]) / np.sum(w[ok] * ys[ok]))
        if prev is None:
            steps.append((t, k, math.nan, 0.0))
            chosen = j
        else:
            both = ok & prev[3]
            if both.sum() < 2:
                break
            ww = prev[0][both]
            change = math.log(np.sum(ww * yl[both]) / np.sum(ww * ys[both])
                              / (np.sum(ww * prev[1][both]) / np.sum(ww * prev[2][both])))
            d = np.log(yl[both] / ys[both]) - np.log(prev[1][both] / prev[2][both])
            # The weighted mean change's standard error, from the tiles' scatter of changes.
            se = float(np.sqrt(np.sum(ww ** 2 * (d - np.average(d, weights=ww)) ** 2)) / ww.sum())
            if row_block is not None:
                se = max(se, block_se(d, ww, row_block[both]))
            steps.append((t, k, se, change))
            # Calm: within the noise, or under MODEL_BIAS (an albedo gradient across the edge
            # moves k steadily as the bands move apart: that is not partial sun).
            if abs(change) <= max(2.0 * se, MODEL_BIAS):
                calm += 1
            else:
                calm, chosen = 0, j
        prev = (w, yl, ys, ok)
        if calm >= 2:
            break
    return chosen, steps, calm >= 2


def block_se(d: np.ndarray, w: np.ndarray, block: np.ndarray, *, min_blocks: int = 3) -> float:
    """Standard error of the weighted mean of ``d`` from the scatter of its blocks' means (0 under
    ``min_blocks`` blocks)."""
    _, b = np.unique(block, return_inverse=True)
    b = b.ravel()
    wb = np.bincount(b, weights=w)
    keep = wb > 0
    if keep.sum() < min_blocks:
        return 0.0
    db = np.bincount(b, weights=w * d)[keep] / wb[keep]
    wb = wb[keep]
    n = wb.size
    mean = np.sum(wb * db) / wb.sum()
    # n / (n − 1): the blocks' own mean is fitted.
    return float(np.sqrt(np.sum(wb ** 2 * (db - mean) ** 2) * n / (n - 1)) / wb.sum())


def other_fold_fits(centres_px: np.ndarray, fold: np.ndarray, tile_seg: np.ndarray, seg: np.ndarray,
                     per_segment: tuple, side_px: float, *, n_near: int = 4) -> tuple:
    """Per tile, the median of ``per_segment`` arrays over the ``n_near`` segments of the other fold
    nearest to it (by their centres).

    Parameters
    ----------
    centres_px : numpy.ndarray
        (n, 2) tile centres [px].
    fold : numpy.ndarray
        (n,) each tile's fold, 0 or 1.
    tile_seg : numpy.ndarray
        (n,) each tile's segment.
    seg : numpy.ndarray
        The accepted segments.
    per_segment : tuple of numpy.ndarray
        (n_segments,) arrays (margins, σ) to carry over.
    side_px : float
        Side of the folds' blocks [px]: a segment's fold is its centre's.
    n_near : int
        Segments of the other fold to take the median over [1].

    Returns
    -------
    tuple of numpy.ndarray
        (n,) one per ``per_segment`` array.
    """
    from scipy.spatial import cKDTree

    n_seg = int(max(int(seg.max()) + 1, int(tile_seg.max()) + 1))
    cnt = np.bincount(tile_seg, minlength=n_seg).astype(np.float64)
    cx = np.bincount(tile_seg, weights=centres_px[:, 0], minlength=n_seg)
    cy = np.bincount(tile_seg, weights=centres_px[:, 1], minlength=n_seg)
    has = cnt > 0
    seg_c = np.column_stack([cx[has] / cnt[has], cy[has] / cnt[has]])
    seg_id = np.nonzero(has)[0]
    seg_fold = _parity(seg_c, side_px)
    out = [np.empty(fold.size) for _ in per_segment]
    for f in (0, 1):
        tiles_f = fold == f
        donors = seg_id[seg_fold != f]
        if donors.size == 0:  # every segment's centre in this fold: its own fits
            for o, a in zip(out, per_segment):
                o[tiles_f] = a[tile_seg[tiles_f]]
            continue
        k = min(n_near, donors.size)
        _, idx = cKDTree(seg_c[seg_fold != f]).query(centres_px[tiles_f], k=k)
        idx = np.asarray(idx).reshape(-1, k)
        for o, a in zip(out, per_segment):
            o[tiles_f] = np.median(a[donors][idx], axis=1)
    return tuple(out)


def fold_sides(centres_px: np.ndarray, block_px: float, *, min_blocks: int = 3) -> float | None:
    """Side of the square blocks whose checkerboard splits the tiles into two folds [px].

    ``block_px``, halved (down to 16 px) until each fold holds at least
    ``min_blocks`` blocks; None when even then it does not.  A block spans
    several tiles along the edge, so a fold's bands share little texture
    with the other fold's (only across the blocks' borders).

    Parameters
    ----------
    centres_px : numpy.ndarray
        (n, 2) (x, y) tile centres [px].
    block_px : float
        Side of a block to start from [px].
    min_blocks : int
        Fewest blocks per fold [1].
    """
    side = float(block_px)
    while side >= 16.0:
        cell = np.floor(centres_px / side).astype(np.int64)
        _, first = np.unique(cell[:, 0] * 1_000_003 + cell[:, 1], return_index=True)
        per_fold = np.bincount((cell[first, 0] + cell[first, 1]) & 1, minlength=2)
        if per_fold.min() >= min_blocks:
            return side
        side /= 2.0
    return None


def _parity(centres_px: np.ndarray, side_px: float) -> np.ndarray:
    """(n,) fold 0 or 1 of each centre: the colour of its block on the checkerboard of side ``side_px``."""
    cell = np.floor(np.asarray(centres_px) / side_px).astype(np.int64)
    return (cell[:, 0] + cell[:, 1]) & 1


def _tail_ln_k(profiles, seg: np.ndarray, m_lit, m_sh, k: float, band_px: float, unit_px: float,
               sigma_floor_px) -> float:
    """Bias of ln k that the fitted profiles predict in the bands at these margins [1]."""
    from scipy.special import ndtr

    sig = np.fmax(profiles.sigma_cells_px[seg], sigma_floor_px)
    x0 = profiles.x0_px[seg]
    nb = max(int(round(band_px / unit_px)), 1)
    offs = (np.arange(nb) + 0.5) * unit_px
    j_l = np.ceil(m_lit[seg] / unit_px - 1e-9)[:, None] * unit_px + offs[None, :]
    j_s = np.ceil(m_sh[seg] / unit_px - 1e-9)[:, None] * unit_px + offs[None, :]
    lit_def = (1.0 - 1.0 / k) * (1.0 - ndtr((j_l - x0[:, None]) / sig[:, None])).mean(axis=1)
    sh_exc = (k - 1.0) * ndtr((-j_s - x0[:, None]) / sig[:, None]).mean(axis=1)
    return float(median(lit_def + sh_exc))


def _group_profile(seg_sums, profiles, seg: np.ndarray) -> tuple:
    """(distance_px, normalised luminance) averaged over the segments ``seg``, each by its own levels."""
    cnt = np.concatenate([seg_sums.count[seg, 0, ::-1], seg_sums.count[seg, 1]], axis=1)
    sx = np.concatenate([seg_sums.x[seg, 0, ::-1], seg_sums.x[seg, 1]], axis=1)
    sy = np.concatenate([seg_sums.y[seg, 0, ::-1], seg_sums.y[seg, 1]], axis=1)
    s_lv = profiles.shadow_level[seg][:, None]
    step = np.maximum(profiles.lit_level[seg] - profiles.shadow_level[seg], 1e-30)[:, None]
    norm = (sy - cnt * s_lv) / step
    n = cnt.sum(axis=0)
    ok = n > 0
    if ok.sum() < 4:
        return ()
    return (sx.sum(axis=0)[ok] / n[ok], norm.sum(axis=0)[ok] / n[ok])


def fixed_margins(margin_px: float, band_px: float, n_segments: int) -> Margins:
    """``--penumbra-margin``: the same margin on both sides of every segment, no convergence.

    Parameters
    ----------
    margin_px : float
        The margin [px].
    band_px : float
        Band depth [px].
    n_segments : int
        Number of edge segments [segments].
    """
    full = np.full(n_segments, float(margin_px))
    return Margins(lit_px=float(margin_px), shadow_px=float(margin_px), band_px=float(band_px), width_px=None,
                   source="flag", segment_lit_px=full, segment_shadow_px=full.copy())


def converged_margins(edges, tile_sums, seg_sums, profiles, accepted: np.ndarray, k_segments,
                      camera_to_xyz, *, band_px: float, step_sigmas: float = 0.5,
                      max_steps: int = 12, cross_fit: bool = True, fold_block_px: float | None = None,
                      block_noise: bool = True) -> Margins:
    """Margins of the accepted segments: from their profiles, moved outward until k stops changing.

    Cross-fitted: the edge tiles are split into two folds, a checkerboard of
    square blocks (:func:`fold_sides`); the outward stepping runs on each
    fold alone, and each fold's bands are measured at the margins the
    *other* fold chose.  Stepping and measuring on the same tiles stops on a
    fluctuation that made k jump (the last step whose change beat the noise
    is kept), so the bands it keeps are those whose texture happened to
    raise k: on 1600×1200 frames with 15 % texture that winner's curse was
    +0.5 % in k (benchmarks/bench_band_selection.py, docs/segmentation.md).
    The two folds' choices differ by their noise; half that difference in
    ln k is a term of :attr:`Margins.sd_ln_k`.

    Parameters
    ----------
    edges : sunshade.image.segment.profiles.EdgeCells
    tile_sums, seg_sums : sunshade.image.segment.profiles.BinnedSums
        Per tile and per segment.
    profiles : sunshade.image.segment.profiles.Profiles
        The segments' fits.
    accepted : numpy.ndarray
        (n_segments,) the cast shadow's segments [bool].
    k_segments : numpy.ndarray
        (n_segments,) their lit/shadow ratio at the verification's bands [1].
    camera_to_xyz : array_like
        (3, 3) camera → XYZ.
    band_px : float
        Band depth [px].
    step_sigmas : float
        Step of the bands outward [σ of each segment].
    max_steps : int
        Most steps [1].
    cross_fit : bool
        Choose on one fold, measure on the other (False: one stepping over
        all tiles, measured on them, as before the cross-fitting).
    fold_block_px : float or None
        Side of the folds' blocks [px]; default max(128 px, 4 segments).
    block_noise : bool
        Judge each step's change against the scatter of the blocks' changes
        too (:func:`_step_outward`).

    Returns
    -------
    Margins
    """
    u = edges.unit_px
    y_row = np.asarray(camera_to_xyz, dtype=np.float64)[1]
    seg = np.nonzero(accepted)[0]
    n_seg = edges.n_segments
    sig_all = profiles.sigma_cells_px
    floor = float(np.percentile(sig_all[seg], 25)) if seg.size else 0.0
    sig = np.fmax(sig_all, floor)
    base_l, base_s = model_margins(profiles, k_segments, u, sigma_floor_px=floor)
    in_acc = np.zeros(n_seg, dtype=bool)
    in_acc[seg] = True
    # Every tile of the accepted segments; the rows of the tile sums among them are what is measured.
    acc_tiles = np.nonzero((edges.segment_of_tile >= 0) & in_acc[np.maximum(edges.segment_of_tile, 0)])[0]
    centres = edges.tile_centres_px(acc_tiles)
    seg_rows = edges.segment_of_tile[tile_sums.rows]
    tiles = np.nonzero((seg_rows >= 0) & in_acc[np.maximum(seg_rows, 0)])[0]  # rows of the tile sums
    at = np.searchsorted(acc_tiles, tile_sums.rows[tiles])  # each row's place in acc_tiles
    side = None
    if cross_fit and tiles.size >= 8:
        block = fold_block_px if fold_block_px is not None else max(
            128.0, 4.0 * edges.segment_tiles * edges.tile_px)
        side = fold_sides(centres[at], block)
    if side is not None:
        fold = _parity(centres, side)
        # Each tile's margins from the fits of the other fold's segments near it: its own
        # segment's fit follows the texture its bands see (+0.3 % in k, docs/segmentation.md).
        bl, bs, sg = other_fold_fits(centres, fold, edges.segment_of_tile[acc_tiles], seg,
                                      (base_l, base_s, sig), side)
        cell = np.floor(centres / side).astype(np.int64)
        block_id = cell[:, 0] * 1_000_003 + cell[:, 1]
    else:
        fold = np.zeros(acc_tiles.size, dtype=np.int64)
        ts = edges.segment_of_tile[acc_tiles]
        bl, bs, sg = base_l[ts], base_s[ts], sig[ts]
        block_id = None
    step = partial(_step_outward, tile_sums, u, limit_px=edges.reach_px - band_px, band_px=band_px,
                   y_row=y_row, step_sigmas=step_sigmas, max_steps=max_steps)

    def run(sel):
        r = at[sel]
        return step(tiles[sel], bl[r], bs[r], sg[r],
                    row_block=block_id[r] if (block_id is not None and block_noise) else None)

    row_fold = fold[at]
    runs = None
    if side is not None:
        runs = [run(row_fold == f) for f in (0, 1)]
        if any(r[0] is None for r in runs):
            runs = None
    if runs is None:  # too few tiles for two folds, or one fold had no pair
        side = None
        fold = np.zeros(acc_tiles.size, dtype=np.int64)
        ts = edges.segment_of_tile[acc_tiles]
        bl, bs, sg = base_l[ts], base_s[ts], sig[ts]
        row_fold = fold[at]
        runs = [step(tiles, bl[at], bs[at], sg[at])]
    chosen = np.array([r[0] if r[0] is not None else 0 for r in runs], dtype=np.float64) * step_sigmas
    # Each fold is measured at the other fold's choice (one fold: at its own).
    measured_at = chosen[::-1] if chosen.size == 2 else chosen
    tile_l = np.full(edges.n_tiles, np.nan)
    tile_s = np.full(edges.n_tiles, np.nan)
    tile_l[acc_tiles] = bl + measured_at[fold] * sg
    tile_s[acc_tiles] = bs + measured_at[fold] * sg
    rl, rs, rg = bl[at], bs[at], sg[at]
    pool = partial(_pooled_ln_k, tile_sums, u, band_px=band_px, tiles=tiles, y_row=y_row)
    off_rows = measured_at[row_fold]
    ln_k = pool(rl + off_rows * rg, rs + off_rows * rg)
    ln_next = pool(rl + (off_rows + step_sigmas) * rg, rs + (off_rows + step_sigmas) * rg)
    last = abs(ln_next - ln_k) if math.isfinite(ln_next) and math.isfinite(ln_k) else 0.0
    choice = 0.0
    if chosen.size == 2 and chosen[0] != chosen[1]:
        a, b = (pool(rl + c * rg, rs + c * rg) for c in chosen)
        choice = 0.5 * abs(a - b) if math.isfinite(a) and math.isfinite(b) else 0.0
    k_c = math.exp(ln_k) if math.isfinite(ln_k) else float(median(np.asarray(k_segments)[seg]))
    tail = float(np.mean([_tail_ln_k(profiles, seg, base_l + c * sig, base_s + c * sig, max(k_c, 1.0 + 1e-6),
                                     band_px, u, floor) for c in chosen]))
    # Per segment (the report, and where the far masks start): the furthest of its tiles' margins.
    seg_l = np.full(n_seg, np.nan)
    seg_s = np.full(n_seg, np.nan)
    ts = edges.segment_of_tile[acc_tiles]
    seg_l[seg], seg_s[seg] = -np.inf, -np.inf
    np.maximum.at(seg_l, ts, tile_l[acc_tiles])
    np.maximum.at(seg_s, ts, tile_s[acc_tiles])
    seg_l[np.isneginf(seg_l)] = np.nan
    seg_s[np.isneginf(seg_s)] = np.nan
    width = float(np.percentile(profiles.sigma_px[seg], 90)) * ERF_10_90 if seg.size else None
    steps = tuple((f, float(s[0]), float(s[1]), float(s[2])) for f, r in enumerate(runs) for s in r[1])
    return Margins(lit_px=float(median(seg_l[seg])), shadow_px=float(median(seg_s[seg])),
                   band_px=float(band_px), width_px=width, source="converged", segment_lit_px=seg_l,
                   segment_shadow_px=seg_s, tile_lit_px=tile_l, tile_shadow_px=tile_s,
                   profile=_group_profile(seg_sums, profiles, seg), steps=steps,
                   converged=all(r[2] for r in runs), last_change_ln_k=float(last), tail_ln_k=float(tail),
                   choice_ln_k=float(choice), chosen_sigmas=tuple(float(c) for c in chosen),
                   fold_block_px=side)


def band_masks(edges, margins: Margins, tile_ok: np.ndarray, used: np.ndarray):
    """(lit_band, shadow_band, lit_far, shadow_far) cell masks at each segment's margins.

    Parameters
    ----------
    edges : sunshade.image.segment.profiles.EdgeCells
    margins : Margins
    tile_ok : numpy.ndarray
        (n_tiles,) tiles whose bands are measured [bool].
    used : numpy.ndarray
        (h, w) cells that may be measured [bool].
    """
    u = edges.unit_px
    t = np.maximum(edges.tile, 0)
    seg = np.where(edges.tile >= 0, edges.segment_of_tile[t], -1)
    segc = np.maximum(seg, 0)
    if margins.tile_lit_px is not None:  # cross-fitted: each tile at the other fold's choice
        m_l = np.where(edges.tile >= 0, margins.tile_lit_px[t], np.nan)
        m_s = np.where(edges.tile >= 0, margins.tile_shadow_px[t], np.nan)
    else:
        m_l = np.where(seg >= 0, margins.segment_lit_px[segc], np.nan)
        m_s = np.where(seg >= 0, margins.segment_shadow_px[segc], np.nan)
    j = np.floor(np.abs(np.nan_to_num(edges.x_px, nan=0.0)) / u)
    nb = max(int(round(margins.band_px / u)), 1)
    with np.errstate(invalid="ignore"):
        j0_l = np.ceil(m_l / u - 1e-9)
        j0_s = np.ceil(m_s / u - 1e-9)
        beyond_l = (edges.side == 1) & (j >= j0_l)
        beyond_s = (edges.side == -1) & (j >= j0_s)
    kept = (edges.tile >= 0) & tile_ok[t] & used
    lit_band = kept & beyond_l & (j < j0_l + nb)
    sh_band = kept & beyond_s & (j < j0_s + nb)
    # Far from the edges: beyond the margins, with the median margins near edges not used.
    with np.errstate(invalid="ignore"):
        far_l = beyond_l | ((edges.side == 1) & np.isnan(m_l) & (j >= math.ceil(margins.lit_px / u)))
        far_s = beyond_s | ((edges.side == -1) & np.isnan(m_s) & (j >= math.ceil(margins.shadow_px / u)))
    return lit_band, sh_band, far_l & used, far_s & used
