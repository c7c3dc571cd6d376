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
   less than ``MODEL_BIAS`` for two steps in a row;
3. what the choice leaves uncertain — the change over the last step and the
   tail the profile fit extrapolates beyond the final bands — is a
   variance of ln k the interval adds (:attr:`Margins.sd_ln_k`).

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
    steps
        ((offset_sigmas, k, standard error of the change), ...) of the convergence [1].
    converged
        k stopped changing within its noise before the bands ran out of reach.
    last_change_ln_k
        |Δ ln k| over the step past the chosen margins [1].
    tail_ln_k
        The bias of ln k the fitted profiles leave at the chosen margins [1].
    """

    lit_px: float
    shadow_px: float
    band_px: float
    width_px: float | None
    source: str
    segment_lit_px: np.ndarray = field(repr=False, default=None)
    segment_shadow_px: np.ndarray = field(repr=False, default=None)
    profile: tuple = field(repr=False, default=())
    steps: tuple = ()
    converged: bool = True
    last_change_ln_k: float = 0.0
    tail_ln_k: float = 0.0

    @property
    def sd_ln_k(self) -> float:
        """What the margin choice leaves uncertain, as a standard deviation of ln k [1]."""
        return float(math.hypot(self.last_change_ln_k, self.tail_ln_k))

    def as_dict(self) -> dict:
        return {"source": self.source, "converged": self.converged,
                "steps": [{"offset_sigmas": s, "k": k, "change_se_ln_k": e} for s, k, e in self.steps],
                "last_change_ln_k": self.last_change_ln_k, "profile_tail_ln_k": self.tail_ln_k,
                "sd_ln_k": self.sd_ln_k}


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


def _tile_bands(tile_sums, edges, seg_lit, seg_sh, band_px: float, tiles: np.ndarray, y_row: np.ndarray):
    """Per row ``tiles`` of the tile sums: pair weight and the lit and shadow band luminances at its
    segment's margins."""
    seg = edges.segment_of_tile[tile_sums.rows[tiles]]
    sub = type(tile_sums)(count=tile_sums.count[tiles], x=tile_sums.x[tiles], y=tile_sums.y[tiles],
                          y2=tile_sums.y2[tiles], rgb=tile_sums.rgb[tiles])
    n_l, n_s, rgb_l, rgb_s, _, _ = band_sums(sub, edges.unit_px, seg_lit[seg], seg_sh[seg], band_px)
    with np.errstate(divide="ignore", invalid="ignore"):
        yl = (rgb_l @ y_row) / n_l
        ys = (rgb_s @ y_row) / n_s
    ok = (n_l > 0) & (n_s > 0) & (yl > 0) & (ys > 0)
    w = np.where(ok, n_l * n_s / np.maximum(n_l + n_s, 1.0), 0.0)
    return w, np.where(ok, yl, np.nan), np.where(ok, ys, np.nan), ok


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
                      max_steps: int = 12) -> Margins:
    """Margins of the accepted segments: from their profiles, moved outward until k stops changing.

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
    seg_rows = edges.segment_of_tile[tile_sums.rows]
    tiles = np.nonzero((seg_rows >= 0) & in_acc[np.maximum(seg_rows, 0)])[0]  # rows of the tile sums
    limit = edges.reach_px - band_px
    steps: list = []  # (offset [sigmas], k, standard error of the change, change of ln k)
    prev, chosen, calm = None, None, 0
    for j in range(max_steps + 1):
        t = j * step_sigmas
        m_l, m_s = base_l + t * sig, base_s + t * sig
        if j and float(median(np.maximum(m_l[seg], m_s[seg]))) > limit:
            break
        w, yl, ys, ok = _tile_bands(tile_sums, edges, m_l, m_s, band_px, tiles, y_row)
        if ok.sum() < 2:
            break
        k = float(np.sum(w[ok] * yl[ok]) / np.sum(w[ok] * ys[ok]))
        if prev is None:
            steps.append((t, k, math.nan, 0.0))
            chosen = (j, m_l, m_s, k)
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
            steps.append((t, k, se, change))
            # Calm: within the noise, or under MODEL_BIAS (an albedo gradient across the edge
            # moves k steadily as the bands move apart: that is not partial sun).
            if abs(change) <= max(2.0 * se, MODEL_BIAS):
                calm += 1
            else:
                calm, chosen = 0, (j, m_l, m_s, k)
        prev = (w, yl, ys, ok)
        if calm >= 2:
            break
    if chosen is None:
        chosen = (0, base_l, base_s, math.nan)
    j_c, m_l, m_s, k_c = chosen
    converged = calm >= 2
    if not math.isfinite(k_c):
        k_c = float(median(np.asarray(k_segments)[seg])) if seg.size else 2.0
    after = [s for s in steps if s[0] > j_c * step_sigmas]
    last = abs(after[0][3]) if after else 0.0
    tail = _tail_ln_k(profiles, seg, m_l, m_s, max(k_c, 1.0 + 1e-6), band_px, u, floor) if seg.size else 0.0
    seg_l = np.full(n_seg, np.nan)
    seg_s = np.full(n_seg, np.nan)
    seg_l[seg], seg_s[seg] = m_l[seg], m_s[seg]
    width = float(np.percentile(profiles.sigma_px[seg], 90)) * ERF_10_90 if seg.size else None
    return Margins(lit_px=float(median(m_l[seg])), shadow_px=float(median(m_s[seg])), band_px=float(band_px),
                   width_px=width, source="converged", segment_lit_px=seg_l, segment_shadow_px=seg_s,
                   profile=_group_profile(seg_sums, profiles, seg),
                   steps=tuple((float(s[0]), float(s[1]), float(s[2])) for s in steps), converged=converged,
                   last_change_ln_k=float(last), tail_ln_k=float(tail))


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
