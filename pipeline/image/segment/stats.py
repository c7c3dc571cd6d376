"""The interval of k from the pairs: block bootstrap, Student-t quantile, the ground's texture covariance.

:func:`ratio_replicates` is the entry point: the pair bootstrap of
:func:`bootstrap_pairs`, widened to the variance of ln k that the ground's
own texture gives the estimator (:func:`texture_variance`, from the lit
area's autocovariance, :func:`texture_covariance`): neighbouring pairs
share the texture, so the pairs' scatter alone understates it.
"""

from __future__ import annotations

import math

import numpy as np

from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.resample import resampled_sums
from sunshade.image.segment.bands import PairedBands, pair_blocks
from sunshade.image.segment.core import Segmentation

__all__ = [
    "bootstrap_pairs",
    "texture_covariance",
    "texture_variance",
    "ratio_replicates",
]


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
        from scipy.special import ndtri, stdtrit

        c = math.sqrt(nb / (nb - 1)) * float(stdtrit(nb - 1, q)) / float(ndtri(q))
        k = wl.sum() / ws.sum()
        boot = k * np.exp(c * np.log(boot / k))
    return boot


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
                       max_grid: int = 256, side: str = "both") -> dict | None:
    """Autocovariance of the detrended ln L of the lit (and of the shadowed) area, by FFT on a coarse grid.

    The first half of :func:`texture_variance`; it needs only the
    segmentation and the albedo gradient, not the pairs.

    Parameters
    ----------
    side
        ``"lit"``, ``"shadow"`` or ``"both"`` (a dict with the two).  The
        shadow side's own covariance holds its own noise (at lag 0: the
        shadow is k times darker, so its relative noise is larger); at other
        lags the texture is the same multiplicative field on both sides.

    Returns
    -------
    dict or None
        ``cov`` (its FFT grid, lags wrapped), ``shape`` of that grid, ``b``
        (cells per covariance cell) and the grid size ``hb``, ``wb``; None
        when fewer than 100 cells of that side are usable.  With
        ``side="both"``: ``{"lit": ..., "shadow": ...}``, or None without a
        lit covariance.
    """
    if side == "both":
        lit = texture_covariance(seg, samples, camera_to_xyz, gradient, max_grid=max_grid, side="lit")
        if lit is None:
            return None
        return {"lit": lit, "shadow": texture_covariance(seg, samples, camera_to_xyz, gradient,
                                                         max_grid=max_grid, side="shadow")}
    h, w = seg.tile.shape
    u = seg.unit
    b = max(1, int(math.ceil(max(h, w) / max_grid)))
    hb, wb = h // b, w // b
    used = ~samples.rejected
    gx, gy = gradient
    cx, cy = 0.5 * w * u, 0.5 * h * u

    # Whole-grid arithmetic and reshape sums (no index lists of the lit area).
    y = camera_to_luminance(samples.rgb.astype(np.float64), np.asarray(camera_to_xyz, float))
    sel = (seg.lit_far if side == "lit" else seg.shadow_far) & used & (y > 0)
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
    """Variance of ln k from the texture and noise of the bands, correlated within and between pairs.

    The estimator is ``ln k ≈ Σ W(a) ln L(a)`` over the band cells, with
    weights W ``+ w_p / n_L / Σw`` on pair p's lit cells and ``− w_p / n_S
    / Σw`` on its shadow cells.  With the autocovariance C(d) of the
    detrended ln L, measured where the light is uniform (masked FFT on a grid
    of at most ``max_grid`` cells a side), its variance is::

        total = Σ_d A_W(d) C_lit(d) + Σ_S W² (ν_shadow − ν_lit)

    A_W is the autocorrelation of all the weights: the lit area's covariance
    serves every lag (the texture is the same multiplicative field on both
    sides); the shadow cells add their extra white noise (the shadow is k
    times darker), the difference of the two areas' nuggets ν.  W includes
    the albedo plane's share (:func:`_plane_weights`): its slope is fitted to
    the same texture.  ``within`` is the part of each pair with itself,
    ``between`` the rest: the covariance of different pairs, which a
    bootstrap of whole pairs cannot see, and which also makes the pairs'
    own scatter about their mean too small — on mottled ground (a 640×480
    frame, texture 15 %) the pair bootstrap held a third to a half of the
    variance of ln k, so ``total`` replaces it rather than adding to it.

    Parameters
    ----------
    seg, samples, camera_to_xyz, pairs
        As for :func:`paired_bands`, and its result.
    max_grid
        Longest side of the covariance grid [cells].
    covariance
        The result of :func:`texture_covariance` for ``pairs.gradient`` if
        already computed (``side="both"``, or a lit-only dict), or a function
        returning it (e.g. the ``result`` of a computation running on another
        thread), called only when needed.

    Returns
    -------
    dict
        ``total``, ``within`` and ``between`` [ln-units²], ``cell`` [samples],
        ``shadow_noise_var``: the shadow cells' extra white variance [ln-units²].
    """
    if callable(covariance):
        covariance = covariance()
    cv = covariance if covariance is not None else texture_covariance(
        seg, samples, camera_to_xyz, pairs.gradient, max_grid=max_grid)
    cv_s = None
    if cv is not None and "lit" in cv:
        cv, cv_s = cv["lit"], cv["shadow"]
    if cv is None:
        return {"total": 0.0, "within": 0.0, "between": 0.0, "shadow_noise_var": 0.0,
                "cell": max(1, int(math.ceil(max(seg.tile.shape) / max_grid)))}
    cov, shape, b, hb, wb = cv["cov"], cv["shape"], cv["b"], cv["hb"], cv["wb"]
    used = ~samples.rejected

    def cells(mask):
        rows, cols = np.divmod(np.flatnonzero(mask), mask.shape[1])
        keep = (rows < hb * b) & (cols < wb * b)
        return rows[keep], cols[keep], (rows[keep] // b) * wb + cols[keep] // b

    pair_of_tile = np.full(int(seg.tile.max()) + 1, -1, dtype=np.int64)
    pair_of_tile[pairs.tiles] = np.arange(pairs.n)
    wsum = pairs.weight.sum()
    weights = np.zeros(hb * wb)
    shadow_weights = np.zeros(hb * wb)
    per_pair = []
    for band, n_side, sign in ((seg.lit_band, pairs.lit_n, 1.0), (seg.shadow_band, pairs.shadow_n, -1.0)):
        r, c, ci = cells(band & used)
        pidx = pair_of_tile[seg.tile[r, c]]
        ok = pidx >= 0
        r, c, ci, pidx = r[ok], c[ok], ci[ok], pidx[ok]
        om = sign * pairs.weight[pidx] / n_side[pidx] / wsum
        wc = np.bincount(ci, weights=om, minlength=hb * wb)
        weights += wc
        if sign < 0:
            shadow_weights = wc
        per_pair.append((r // b, c // b, pidx, om, sign))
    if any(pairs.gradient):
        # The albedo plane divided out is fitted to the same texture: its slope moves ln k by
        # −g·Δ, Δ the weights' lit-minus-shadow centroid offset, linear in ln L as well.
        lit_w, sh_w = _plane_weights(seg, samples, camera_to_xyz, weights, hb, wb, b)
        weights += lit_w + sh_w
        shadow_weights = shadow_weights + sh_w
    total = _lagged_sum(weights.reshape(hb, wb), cov, shape) if hb * wb else 0.0
    # The shadow's extra noise: white, so only its nugget (the jump of C at lag 0) differs from the
    # lit side's; its whole covariance would not do (the shadow weights do not sum to zero, so the
    # offset a small shadow area's own mean leaves in its covariance would not cancel).
    extra = max(_nugget(cv_s["cov"]) - _nugget(cov), 0.0) if cv_s is not None else 0.0
    total += extra * float(np.sum(shadow_weights ** 2))
    rb = np.concatenate([p[0] for p in per_pair])
    cb = np.concatenate([p[1] for p in per_pair])
    pb = np.concatenate([p[2] for p in per_pair])
    ob = np.concatenate([p[3] for p in per_pair])
    within = _pair_self_sum(rb, cb, pb, ob, pairs.n, hb, wb, shape, cov)
    if extra:
        sh = np.concatenate([np.full(p[0].size, p[4] < 0) for p in per_pair])
        _, inv = np.unique((pb[sh] * hb + rb[sh]) * wb + cb[sh], return_inverse=True)
        within += extra * float(np.sum(np.bincount(inv.ravel(), weights=ob[sh]) ** 2))
    total = max(total, 0.0)
    return {"total": total, "within": within, "between": max(total - within, 0.0), "cell": b,
            "shadow_noise_var": extra}


def _nugget(cov: np.ndarray) -> float:
    """C(0) less the mean of C at the four one-cell lags: the white part of the variance [ln-units²]."""
    return float(cov[0, 0] - 0.25 * (cov[1, 0] + cov[-1, 0] + cov[0, 1] + cov[0, -1]))


def _plane_weights(seg: Segmentation, samples, camera_to_xyz, weights, hb: int, wb: int, b: int):
    """The weights on ln L of the albedo plane's slope term in ln k, on the covariance grid.

    :func:`sunshade.image.segment.bands.albedo_trend` fits ``ln L = a + g·p
    + Δ [shadow]`` by least squares, ``g = G ln L``, and the pairs then read
    ``ln k − g·Δp`` with ``Δp = Σ W p`` (``weights`` on the grid): the plane
    adds ``−Δpᵀ G`` to the weights of every cell it was fitted on.

    Returns
    -------
    lit, shadow : numpy.ndarray
        (hb * wb,) the added weights on the lit and on the shadowed cells.
    """
    used = ~samples.rejected
    y = camera_to_luminance(samples.rgb, np.asarray(camera_to_xyz, dtype=np.float32))
    sel = (seg.lit_far | seg.shadow_far) & used & (y > 0)
    sel[hb * b:, :] = False
    sel[:, wb * b:] = False
    rows, cols = np.nonzero(sel)
    if rows.size < 100:
        return np.zeros(hb * wb), np.zeros(hb * wb)
    u = seg.unit
    px = (cols + 0.5) * u
    py = (rows + 0.5) * u
    cx, cy = px.mean(), py.mean()
    sh = seg.shadow_far[rows, cols].astype(np.float64)
    x = np.column_stack([np.ones(rows.size), px - cx, py - cy, sh])
    # Centroids of the estimator's weights (on the covariance cells' centres).
    gr, gc = np.divmod(np.arange(hb * wb), wb)
    dpx = float(weights @ ((gc + 0.5) * b * u - cx))
    dpy = float(weights @ ((gr + 0.5) * b * u - cy))
    try:
        coef = np.linalg.solve(x.T @ x, np.array([0.0, dpx, dpy, 0.0]))
    except np.linalg.LinAlgError:
        return np.zeros(hb * wb), np.zeros(hb * wb)
    infl = -(x @ coef)  # −Δpᵀ (XᵀX)⁻¹ Xᵀ, one value per fitted cell
    ci = (rows // b) * wb + cols // b
    s = sh > 0
    return (np.bincount(ci[~s], weights=infl[~s], minlength=hb * wb),
            np.bincount(ci[s], weights=infl[s], minlength=hb * wb))


def _pair_self_sum(rb, cb, pb, ob, n_pairs, hb, wb, shape, cov) -> float:
    """Σ_pairs Σ_{a,b in the pair} W_a W_b C(a − b), on the weights aggregated per (pair, covariance cell)."""
    if rb.size == 0:
        return 0.0
    key, inv = np.unique((pb * hb + rb) * wb + cb, return_inverse=True)
    wk = np.bincount(inv.ravel(), weights=ob, minlength=key.size)
    pk, rem = np.divmod(key, hb * wb)
    rk, ck = np.divmod(rem, wb)
    starts = np.searchsorted(pk, np.arange(n_pairs + 1))
    size = np.diff(starts)
    n_of = size[pk]  # cells in the pair of each cell
    i = np.repeat(np.arange(key.size), n_of)
    offs = np.arange(i.size) - np.repeat(np.cumsum(n_of) - n_of, n_of)
    j = starts[pk][i] + offs
    lag_r = (rk[i] - rk[j]) % shape[0]
    lag_c = (ck[i] - ck[j]) % shape[1]
    return float(np.sum(wk[i] * wk[j] * cov[lag_r, lag_c]))


def ratio_replicates(seg: Segmentation, samples, camera_to_xyz, pairs: PairedBands, n: int,
                     rng: np.random.Generator, *, texture: bool = True,
                     covariance: dict | None = None) -> tuple[np.ndarray, dict]:
    """Replicates of k for the interval: the pair bootstrap, widened to the bands' texture variance.

    The bootstrap replicates' spread in ln k is scaled by
    ``sqrt(max(var_boot, var_texture) / var_boot)``, with ``var_texture``
    the variance of ln k that the measured autocovariance of the ground
    gives the estimator (``total`` of :func:`texture_variance`: within and
    between pairs, noise included), so the percentile interval holds the
    larger.  The bootstrap stays the floor: it also sees what the
    covariance does not (a pair of two materials, partial sun in some bands).

    Returns
    -------
    replicates : numpy.ndarray
        (n,) replicates of k.
    info : dict
        ``bootstrap_var_ln_k``, ``texture_var_ln_k`` (the texture variance of
        the estimator), ``texture_between_var_ln_k`` (its part between pairs)
        and ``inflation``.
    """
    boot = bootstrap_pairs(pairs, n, rng)
    info = {"bootstrap_var_ln_k": None, "texture_var_ln_k": None, "texture_between_var_ln_k": None,
            "inflation": 1.0}
    if boot.size < 2:
        return boot, info
    k = pairs.ratio
    lb = np.log(boot / k)
    vb = float(np.var(lb))
    info["bootstrap_var_ln_k"] = vb
    if texture and vb > 0:
        tv = texture_variance(seg, samples, camera_to_xyz, pairs, covariance=covariance)
        f = math.sqrt(max(vb, tv["total"]) / vb)
        info.update(texture_var_ln_k=tv["total"], texture_between_var_ln_k=tv["between"], inflation=f)
        boot = k * np.exp(f * lb)
    return boot, info
