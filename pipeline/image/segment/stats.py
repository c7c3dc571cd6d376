"""The interval of k from the pairs: block bootstrap, Student-t quantile, texture between pairs.

:func:`ratio_replicates` is the entry point: the pair bootstrap of
:func:`bootstrap_pairs`, widened by the variance of texture correlated
between pairs (:func:`texture_variance`, from the lit area's autocovariance,
:func:`texture_covariance`).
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
    h, w = seg.tile.shape
    u = seg.unit
    b = max(1, int(math.ceil(max(h, w) / max_grid)))
    hb, wb = h // b, w // b
    used = ~samples.rejected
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
    used = ~samples.rejected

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
