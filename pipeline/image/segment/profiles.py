"""Step 5 of the segmentation: the cells near the edge by edge tile, segment and distance, and each
segment's penumbra profile.

Every cell within the profile's reach of the class boundary is keyed by the
edge point nearest to it (a lit cell by its nearest non-lit cell, a shadow
cell by the edge point of its nearest lit cell, so both sides of a tile meet
at the same place), by its side, and by its distance to the edge in bins of
one cell.  Sums per (tile, side, bin) — count, position, luminance and its
square, camera RGB — are all that the later steps read: the bands at any
margin are sums of bins, the segments (square blocks of tiles along the
edge) are sums of their tiles.

:func:`fit_profiles` fits each segment's luminance across the edge with a
blurred step ``S + (L − S) Φ((x − x0) / σ)``: its width σ, where it is
centred, whether it is a monotone ramp.  A disc's penumbra of full width w is
close to σ = 0.27 w; lens glare and the sun's aureole add the long tails an
erf has.  σ is measured on cells, so it includes the cells' own blur (their
box and the quantisation of the distances), which :func:`fit_profiles` takes
out to report the penumbra's width.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.concurrency import parallel, threads
from sunshade.image.segment.classes import Classes

__all__ = [
    "EDGE_SHADOW",
    "EDGE_NOT_GROUND",
    "EDGE_OTHER",
    "EdgeCells",
    "BinnedSums",
    "Profiles",
    "edge_cells",
    "binned_sums",
    "segment_sums",
    "fit_profiles",
    "band_sums",
    "cell_blur_sigma_px",
]


#: What the edge point of a tile is: the shadow class (a lit/shadow edge), a cell
#: that is not ground (the sky, outside a fisheye's image circle), anything else
#: (a dark speck, the border, a specular or clipped cell).
EDGE_SHADOW, EDGE_NOT_GROUND, EDGE_OTHER = 0, 1, 2

#: The profile fit's σ grid is split across two threads from this many elements of its
#: per-σ arrays on [1] (weighted bins × offsets): some 0.2 ms per σ, 7 ms for the grid's 36,
#: against 0.5 ms for a thread's start and join.  The 24 MP frame has 50 000, its fit
#: 20 ms of CPU; set by that measurement, not by a sweep.
TWO_THREAD_MIN_ERF = 20_000


@dataclass(frozen=True)
class EdgeCells:
    """The cells within reach of the edge: their tile, side and signed distance.

    Attributes
    ----------
    tile
        (h, w) int64 tile index of each cell [tiles], -1 off the edge's reach.
    side
        (h, w) int8: 1 lit, -1 shadow, 0 not near an edge.
    x_px
        (h, w) float32 signed distance of the cell's centre to the edge
        midline [px]: + lit, − shadow (a cell next to the edge is half a cell
        from it); NaN elsewhere.
    tile_cells, ntx, n_tiles
        Side of a tile [cells], tiles per row and in all [tiles].
    segment_of_tile
        (n_tiles,) int64 segment of each tile [segments], -1 for a tile with no cell.
    n_segments
        Number of segments [segments].
    segment_tiles
        Side of a segment [tiles].
    edge_kind
        (n_tiles,) int8 :data:`EDGE_SHADOW`, :data:`EDGE_NOT_GROUND` or
        :data:`EDGE_OTHER`: what the tile's edge point is (the majority of its cells').
    unit_px, reach_px
        Side of a cell = width of a distance bin [px], and the reach [px].
    nbins
        Distance bins per side [1].
    """

    tile: np.ndarray = field(repr=False)
    side: np.ndarray = field(repr=False)
    x_px: np.ndarray = field(repr=False)
    tile_cells: int
    ntx: int
    n_tiles: int
    segment_of_tile: np.ndarray = field(repr=False)
    n_segments: int
    segment_tiles: int
    edge_kind: np.ndarray = field(repr=False)
    unit_px: float
    reach_px: float
    nbins: int

    @property
    def tile_px(self) -> float:
        return self.tile_cells * self.unit_px

    def tile_centres_px(self, tiles=None) -> np.ndarray:
        """(n, 2) (x, y) centre of each tile [px] (all, or those in ``tiles``)."""
        t = np.arange(self.n_tiles) if tiles is None else np.asarray(tiles)
        ts, u = self.tile_cells, self.unit_px
        return np.column_stack([(t % self.ntx + 0.5) * ts * u, (t // self.ntx + 0.5) * ts * u])


@dataclass(frozen=True)
class BinnedSums:
    """Sums over the cells of each (tile or segment, side, distance bin).

    Arrays are (n, 2, nbins): side 0 is the shadow, 1 the lit side; ``rgb``
    is (n, 2, nbins, 3).

    Attributes
    ----------
    count
        Cells [cells].
    x
        Sum of the signed distance [px].
    y, y2
        Sums of the camera luminance and of its square [DN, DN²].
    rgb
        Sums of the camera RGB [DN].
    rows
        (n,) the tile of each row, for sums per tile (only the tiles that hold
        usable cells have a row: a 24 MP frame has ~10⁵ tiles, most far from
        any edge); None when row i is segment i.
    """

    count: np.ndarray = field(repr=False)
    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    y2: np.ndarray = field(repr=False)
    rgb: np.ndarray = field(repr=False)
    rows: np.ndarray | None = field(repr=False, default=None)

    @property
    def n(self) -> int:
        return int(self.count.shape[0])


@dataclass(frozen=True)
class Profiles:
    """Each segment's fitted edge profile ``S + (L − S) Φ((x − x0) / σ)``.

    Attributes
    ----------
    fitted
        (n,) the fit exists: bins on both sides, a step up [bool].
    sigma_cells_px
        (n,) σ of the fit on the cells [px] (the cells' blur included).
    sigma_px
        (n,) σ of the penumbra itself [px]: the cells' blur taken out.
    x0_px
        (n,) where the profile crosses its midpoint [px] from the detected edge.
    shadow_level, lit_level
        (n,) S and L [DN].
    overshoot
        (n,) largest excursion of the profile beyond its levels near the
        edge, beyond three standard errors, as a fraction of L − S [1]
        (0 for a monotone ramp).
    residual
        (n,) rms residual of the fit over L − S [1].
    """

    fitted: np.ndarray = field(repr=False)
    sigma_cells_px: np.ndarray = field(repr=False)
    sigma_px: np.ndarray = field(repr=False)
    x0_px: np.ndarray = field(repr=False)
    shadow_level: np.ndarray = field(repr=False)
    lit_level: np.ndarray = field(repr=False)
    overshoot: np.ndarray = field(repr=False)
    residual: np.ndarray = field(repr=False)


def cell_blur_sigma_px(unit_px: float) -> float:
    """σ [px] that cells alone give a sharp step's profile: their box and the quantised distances.

    A cell averages the image over its side u (variance u²/12), and its
    distance to the edge is that of its centre to the nearest cell of the
    other class, not to the true edge: off by up to half a cell either way
    (another u²/12).

    Parameters
    ----------
    unit_px : float
        Side of a cell [px].
    """
    return float(unit_px) / math.sqrt(6.0)


def edge_cells(cls: Classes, dist, ground: np.ndarray, unit_px: float, *, tile_px: float,
               segment_px: float, reach_px: float) -> EdgeCells:
    """Key the cells within ``reach_px`` of the edge by tile, side and distance.

    Parameters
    ----------
    cls : Classes
        The cleaned classes.
    dist : sunshade.image.segment.margins.Distances
        Distances of the lit and shadow-core cells, exact at least out to ``reach_px``.
    ground : numpy.ndarray
        (h, w) cells that show the ground (not sky, not outside a fisheye's image circle) [bool].
    unit_px : float
        Side of a cell [px].
    tile_px, segment_px : float
        Side of a pair tile and of an edge segment along the edge [px].
    reach_px : float
        Cells up to this distance from the edge are keyed [px].

    Returns
    -------
    EdgeCells
    """
    u = float(unit_px)
    h, w = cls.lit.shape
    ts = max(int(round(tile_px / u)), 1)
    g = max(int(round(segment_px / (ts * u))), 1)
    ntx = -(-w // ts)
    nt = (-(-h // ts)) * ntx
    lit = cls.lit & (dist.lit_px <= reach_px)
    sh = cls.shadow_core & (dist.shadow_px <= reach_px)
    i_lit, i_sh = dist.lit_nearest, dist.shadow_nearest
    er = np.full((h, w), -1, dtype=np.int64)
    ec = np.full((h, w), -1, dtype=np.int64)
    er[lit], ec[lit] = i_lit[0][lit], i_lit[1][lit]
    # A shadow cell's nearest lit cell is taken on to *its* nearest non-lit cell, so
    # both sides of a tile are keyed by the same edge point.
    rb, cb = i_sh[0][sh], i_sh[1][sh]
    ok = rb >= 0
    rr, cc = np.nonzero(sh)
    er[rr[ok], cc[ok]] = i_lit[0][rb[ok], cb[ok]]
    ec[rr[ok], cc[ok]] = i_lit[1][rb[ok], cb[ok]]
    keyed = er >= 0
    tile = np.full((h, w), -1, dtype=np.int64)
    tile[keyed] = (er[keyed] // ts) * ntx + ec[keyed] // ts
    side = np.zeros((h, w), dtype=np.int8)
    side[keyed & cls.lit] = 1
    side[keyed & cls.shadow_core] = -1
    x = np.full((h, w), np.nan, dtype=np.float32)
    x[keyed & cls.lit] = (dist.lit_px[keyed & cls.lit] - 0.5 * u).astype(np.float32)
    x[keyed & cls.shadow_core] = (0.5 * u - dist.shadow_px[keyed & cls.shadow_core]).astype(np.float32)
    # What each tile's edge point is, by majority of its cells.
    # A cell off the ground, or keyed to an edge point off it, votes its tile off the ground
    # (the sky's lit side meets shadowed ground: only its own cells say it is sky).
    ekr, ekc = er[keyed], ec[keyed]
    off = ~ground[ekr, ekc] | ~ground[keyed]
    kind_k = np.where(off, EDGE_NOT_GROUND,
                      np.where(cls.shadow_core[ekr, ekc], EDGE_SHADOW, EDGE_OTHER)).astype(np.int8)
    votes = np.bincount(tile[keyed] * 3 + kind_k, minlength=3 * nt).reshape(nt, 3)
    edge_kind = np.where(votes[:, EDGE_SHADOW] >= votes[:, EDGE_OTHER], EDGE_SHADOW, EDGE_OTHER)
    # The three columns added as columns: numpy's sum over a last axis of 3 costs ten times more.
    n_votes = votes[:, 0] + votes[:, 1] + votes[:, 2]
    edge_kind = np.where(votes[:, EDGE_NOT_GROUND] >= 0.3 * n_votes, EDGE_NOT_GROUND, edge_kind).astype(np.int8)
    # Segments: g x g blocks of tiles, numbered densely over the tiles that hold cells.
    has = n_votes > 0
    t_ids = np.nonzero(has)[0]
    block = (t_ids // ntx // g) * (-(-ntx // g)) + (t_ids % ntx) // g
    seg_of_tile = np.full(nt, -1, dtype=np.int64)
    if t_ids.size:
        uniq, dense = np.unique(block, return_inverse=True)
        seg_of_tile[t_ids] = dense.ravel()
        n_seg = int(uniq.size)
    else:
        n_seg = 0
    return EdgeCells(tile=tile, side=side, x_px=x, tile_cells=ts, ntx=ntx, n_tiles=nt,
                     segment_of_tile=seg_of_tile, n_segments=n_seg, segment_tiles=g, edge_kind=edge_kind,
                     unit_px=u, reach_px=float(reach_px), nbins=max(int(math.ceil(reach_px / u)), 1))


def binned_sums(edges: EdgeCells, y: np.ndarray, rgb: np.ndarray, usable: np.ndarray) -> BinnedSums:
    """Sums per (tile, side, distance bin) of the usable cells near the edge.

    Parameters
    ----------
    edges : EdgeCells
    y : numpy.ndarray
        (h, w) camera luminance of the cells [DN or file units].
    rgb : numpy.ndarray
        (h, w, 3) camera RGB of the cells [DN or file units].
    usable : numpy.ndarray
        (h, w) cells whose value may enter a mean (not clipped, floor, border
        or specular) [bool].
    """
    nb = edges.nbins
    m = usable & (edges.side != 0) & np.isfinite(y)
    tm = edges.tile[m]
    # The tiles present, in order, and each cell's rank among them: np.unique's values and
    # inverse, by counting (the tile numbers are below n_tiles) rather than by sorting.
    present = np.bincount(tm, minlength=edges.n_tiles) > 0
    rows = np.flatnonzero(present)
    t = (np.cumsum(present) - 1)[tm]
    s01 = (edges.side[m] > 0).astype(np.int64)
    x = edges.x_px[m].astype(np.float64)
    j = np.minimum((np.abs(x) / edges.unit_px).astype(np.int64), nb - 1)
    key = (t * 2 + s01) * nb + j
    nt = int(rows.size)
    size = nt * 2 * nb
    yv = y[m].astype(np.float64)

    def acc(weights=None):
        return np.bincount(key, weights=weights, minlength=size).reshape(nt, 2, nb)

    rgb_s = np.empty((nt, 2, nb, 3))
    for c in range(3):
        rgb_s[..., c] = acc(rgb[..., c][m])  # bincount takes the weights as float64
    return BinnedSums(count=acc(), x=acc(x), y=acc(yv), y2=acc(yv * yv), rgb=rgb_s, rows=rows)


def segment_sums(edges: EdgeCells, sums: BinnedSums) -> BinnedSums:
    """The tiles' sums added up per segment: (n_segments, 2, nbins) arrays."""
    seg_all = edges.segment_of_tile[sums.rows] if sums.rows is not None else edges.segment_of_tile
    ok = seg_all >= 0
    seg = seg_all[ok]
    n = edges.n_segments

    def add(a):
        flat = a[ok].reshape(seg.size, -1)
        out = np.zeros((n, flat.shape[1]))
        for col in range(flat.shape[1]):
            out[:, col] = np.bincount(seg, weights=flat[:, col], minlength=n)
        return out.reshape((n,) + a.shape[1:])

    return BinnedSums(count=add(sums.count), x=add(sums.x), y=add(sums.y), y2=add(sums.y2),
                      rgb=add(sums.rgb))


def _profile_arrays(sums: BinnedSums):
    """Per segment and bin (shadow bins reversed, then lit bins): position, mean, count, variance."""
    cnt = np.concatenate([sums.count[:, 0, ::-1], sums.count[:, 1]], axis=1)
    sx = np.concatenate([sums.x[:, 0, ::-1], sums.x[:, 1]], axis=1)
    sy = np.concatenate([sums.y[:, 0, ::-1], sums.y[:, 1]], axis=1)
    sy2 = np.concatenate([sums.y2[:, 0, ::-1], sums.y2[:, 1]], axis=1)
    n = np.maximum(cnt, 1.0)
    xb, yb = sx / n, sy / n
    var = np.maximum(sy2 / n - yb * yb, 0.0)
    return xb, yb, cnt, var


def fit_profiles(sums: BinnedSums, unit_px: float, *, min_cells: int = 4) -> Profiles:
    """Fit ``S + (L − S) Φ((x − x0) / σ)`` to each segment's binned profile, by grid search.

    σ runs over a geometric grid from a third of a cell to a third of the
    reach, x0 over −1.5 σ … 1.5 σ (the detected edge sits where the light is
    the geometric mean of sun and shade, inside the dark half of a soft
    penumbra); S and L are the weighted least-squares levels for each pair,
    and the pair with the least residual wins.  A grid, not an iteration:
    it has no starting values to get wrong, and a sharp step and a wide
    ramp are fitted alike.

    Parameters
    ----------
    sums : BinnedSums
        Per segment (:func:`segment_sums`).
    unit_px : float
        Side of a cell = width of a bin [px].
    min_cells : int
        Bins with fewer cells are ignored [cells].

    Returns
    -------
    Profiles
    """
    xb, yb, cnt, var = _profile_arrays(sums)
    wgt = np.where(cnt >= min_cells, cnt, 0.0)
    n_seg, nbin = xb.shape
    u = float(unit_px)
    reach = 0.5 * nbin * u
    sig_grid = np.geomspace(0.3 * u, max(reach / 3.0, 0.6 * u), 36)
    c_grid = np.linspace(-1.5, 1.5, 13)
    sw = wgt.sum(axis=1)
    swy = (wgt * yb).sum(axis=1)
    swyy = (wgt * yb * yb).sum(axis=1)
    # Only the weighted bins enter the sums, and most are empty (a 12 MP frame's 2841
    # segments x 64 bins are a fifth full): the erf is evaluated on those alone, laid out
    # flat segment after segment, and summed per segment with one reduceat.  The sums are
    # the same up to their rounding; where several σ fit exactly alike (a sharp step: every σ
    # well under a cell gives the same 0/1 profile) that rounding may pick another of them.
    rows, cols = np.nonzero(wgt)
    entries = (wgt[rows, cols], xb[rows, cols], yb[rows, cols])
    has = np.unique(rows)
    starts = np.searchsorted(rows, has)
    totals = (sw, swy, swyy)

    sse_of_sigma, c_of_sigma, s_of_sigma, l_of_sigma = _grid_sse(sig_grid, c_grid, entries, totals, has,
                                                                 starts, n_seg)
    # The first σ of least SSE, as a scan with a strict "<" would keep; none finite: no fit.
    v = np.where(np.isnan(sse_of_sigma), np.inf, sse_of_sigma)
    k_best = np.argmin(v, axis=0)
    idx = np.arange(n_seg)
    best = v[k_best, idx]
    found = np.isfinite(best)
    best_s = np.where(found, sig_grid[k_best], 0.0)
    best_c = np.where(found, c_of_sigma[k_best, idx], 0.0)
    best_lv = np.where(found[:, None], np.column_stack([s_of_sigma[k_best, idx], l_of_sigma[k_best, idx]]), 0.0)
    best_s = _refined_sigma(sig_grid, sse_of_sigma, best_s)
    both = ((wgt[:, :nbin // 2] > 0).sum(axis=1) >= 2) & ((wgt[:, nbin // 2:] > 0).sum(axis=1) >= 2)
    fitted = np.isfinite(best) & both & (best_lv[:, 1] > best_lv[:, 0])
    x0 = best_c * best_s
    step = np.maximum(best_lv[:, 1] - best_lv[:, 0], 1e-30)
    p = (yb - best_lv[:, :1]) / step[:, None]
    se = np.sqrt(var / np.maximum(cnt, 1.0)) / step[:, None]
    near = np.abs(xb - x0[:, None]) <= 4.0 * best_s[:, None] + 2.0 * u
    lit_side = np.arange(nbin)[None, :] >= nbin // 2
    over = np.where(near & lit_side & (wgt > 0), p - 1.0 - 3.0 * se, -np.inf)
    under = np.where(near & ~lit_side & (wgt > 0), -p - 3.0 * se, -np.inf)
    overshoot = np.maximum(np.maximum(over.max(axis=1), under.max(axis=1)), 0.0)
    resid = np.sqrt(np.maximum(best, 0.0) / np.maximum(sw, 1.0)) / step
    blur = cell_blur_sigma_px(u)
    sigma = np.sqrt(np.maximum(best_s ** 2 - blur ** 2, 0.0))
    return Profiles(fitted=fitted, sigma_cells_px=best_s, sigma_px=sigma, x0_px=x0,
                    shadow_level=best_lv[:, 0], lit_level=best_lv[:, 1], overshoot=overshoot,
                    residual=np.where(fitted, resid, np.inf))


def _grid_sse(sigmas, c_grid, entries, totals, has, starts, n_seg):
    """The least-squares levels and SSE of each segment at each σ of ``sigmas``, least over the offsets.

    Parameters
    ----------
    sigmas : numpy.ndarray
        (m,) σ [px].
    c_grid : numpy.ndarray
        (nc,) offsets of the centre [σ].
    entries : tuple of numpy.ndarray
        Weight, position [px] and mean luminance of each weighted bin, segment after segment.
    totals : tuple of numpy.ndarray
        (n_seg,) sums of the weights, of weight × luminance and of weight × luminance².
    has, starts : numpy.ndarray
        The segments with a weighted bin, and where each one's bins start in ``entries``.
    n_seg : int
        Segments [1].

    Returns
    -------
    sse, c, shadow, lit : numpy.ndarray
        (m, n_seg) least SSE over the offsets (inf where no step up fits), its offset [σ], S and L.
    """
    from scipy.special import ndtr

    w_e, x_e, y_e = entries
    sw, swy, swyy = totals
    out = [np.empty((sigmas.size, n_seg)) for _ in range(4)]
    idx = np.arange(n_seg)

    def per_segment(a):  # (nc, entries) -> (nc, n_seg) sums; 0 for a segment with no weighted bin
        o = np.zeros((a.shape[0], n_seg))
        if has.size:
            o[:, has] = np.add.reduceat(a, starts, axis=1)
        return o

    # Bins of different segments often share a mean position (a third to a half of them are
    # distinct): the erf, most of the fit's time, is evaluated once per position.  The same
    # inputs give the same values, so the fit is unchanged to the last bit.
    x_u, at = np.unique(x_e, return_inverse=True)
    at = at.ravel()

    def fit(ks):  # the σ of ``ks``: each fills its own row of ``out``
        # Empty segments give NaN levels, then an inf SSE.
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            for k in ks:
                sg = sigmas[k]
                f = np.take(ndtr((x_u[None, :] - c_grid[:, None] * sg) / sg), at, axis=1)  # (nc, entries)
                wf = w_e * f
                swf = per_segment(wf)
                swff = per_segment(wf * f)
                swfy = per_segment(wf * y_e)
                det = sw * swff - swf * swf
                s_lv = (swff * swy - swf * swfy) / det
                d_lv = (sw * swfy - swf * swy) / det
                sse = swyy - s_lv * swy - d_lv * swfy
                sse = np.where((det > 1e-9 * np.maximum(sw, 1) ** 2) & (d_lv > 0), sse, np.inf)
                i = np.argmin(sse, axis=0)
                out[0][k] = sse[i, idx]
                out[1][k] = c_grid[i]
                out[2][k] = s_lv[i, idx]
                out[3][k] = (s_lv + d_lv)[i, idx]

    if w_e.size * c_grid.size >= TWO_THREAD_MIN_ERF and threads() >= 2:
        # numpy's and scipy's ufuncs release the GIL: the σ alternate between two threads
        # (each row is the same as on one thread).
        parallel(lambda: fit(range(0, sigmas.size, 2)), lambda: fit(range(1, sigmas.size, 2)))
    else:
        fit(range(sigmas.size))
    return tuple(out)


def _refined_sigma(grid: np.ndarray, sse: np.ndarray, best: np.ndarray) -> np.ndarray:
    """σ refined between grid points: the vertex of the parabola through the least SSE and its
    neighbours, in log σ (the grid is geometric), kept within the neighbours."""
    n_g, n = sse.shape
    i = np.argmin(sse, axis=0)
    inner = (i > 0) & (i < n_g - 1)
    idx = np.arange(n)
    i0 = np.clip(i - 1, 0, n_g - 1)
    i2 = np.clip(i + 1, 0, n_g - 1)
    s0, s1, s2 = sse[i0, idx], sse[i, idx], sse[i2, idx]
    ok = inner & np.isfinite(s0) & np.isfinite(s1) & np.isfinite(s2)
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = s0 - 2.0 * s1 + s2
        shift = np.where(ok & (denom > 0), 0.5 * (s0 - s2) / denom, 0.0)
    step = np.log(grid[1] / grid[0]) if n_g > 1 else 0.0
    return np.where(np.isfinite(s1), grid[i] * np.exp(np.clip(shift, -0.5, 0.5) * step), best)


def band_sums(sums: BinnedSums, unit_px: float, margin_lit_px, margin_shadow_px, band_px: float):
    """Count and RGB sums of each row's lit and shadow band at its margins.

    The band of a side is the bins wholly beyond the margin, up to
    ``band_px`` further (at least one bin).

    Parameters
    ----------
    sums : BinnedSums
        Per tile or per segment, (n, 2, nbins).
    unit_px : float
        Width of a bin [px].
    margin_lit_px, margin_shadow_px : float or numpy.ndarray
        (n,) or scalar margins from the edge midline [px], >= 0.
    band_px : float
        Band depth [px].

    Returns
    -------
    n_lit, n_shadow : numpy.ndarray
        (n,) cells in each band [cells].
    rgb_lit, rgb_shadow : numpy.ndarray
        (n, 3) sums of the camera RGB in each band [DN].
    y2_lit, y2_shadow : numpy.ndarray
        (n,) sums of the squared luminance [DN²].
    """
    n, _, nb = sums.count.shape
    u = float(unit_px)
    nbands = max(int(round(band_px / u)), 1)

    def side(s, margin):
        m = np.broadcast_to(np.asarray(margin, dtype=np.float64), (n,))
        j0 = np.ceil(m / u - 1e-9).astype(np.int64)
        j = np.arange(nb)[None, :]
        sel = (j >= j0[:, None]) & (j < j0[:, None] + nbands)
        c = (sums.count[:, s] * sel).sum(axis=1)
        rgb = (sums.rgb[:, s] * sel[..., None]).sum(axis=1)
        y2 = (sums.y2[:, s] * sel).sum(axis=1)
        return c, rgb, y2

    n_l, rgb_l, y2_l = side(1, margin_lit_px)
    n_s, rgb_s, y2_s = side(0, margin_shadow_px)
    return n_l, n_s, rgb_l, rgb_s, y2_l, y2_s
