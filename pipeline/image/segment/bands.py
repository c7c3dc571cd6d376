"""What is measured on a segmentation: per-pair band means, the albedo plane, blocks of pairs.

:func:`paired_bands` sums each pair's lit and shadow band (divided by the
albedo plane of :func:`albedo_trend`) and drops outlier pairs;
:func:`pair_blocks` groups pairs into spatial blocks for the bootstrap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.robust import MAD_TO_SIGMA, median
from sunshade.image.segment.core import Segmentation

__all__ = [
    "PairedBands",
    "albedo_trend",
    "paired_bands",
    "pair_blocks",
]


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
    used = ~samples.rejected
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
    (:data:`~sunshade.image.robust.MAD_TO_SIGMA` × MAD) from the median are
    dropped: a different material on one side of the edge, not the light,
    made them differ.

    Parameters
    ----------
    seg
        From :func:`segment`.
    samples
        The :class:`sunshade.image.samples.Samples` of the whole frame.
    camera_to_xyz
        (3, 3) camera→XYZ matrix.
    detrend
        Divide out the fitted albedo plane first.
    gradient
        (gx, gy) albedo trend to divide out [ln units per px], overriding
        ``detrend``.

    """
    used = ~samples.rejected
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
        med = median(lr[good])
        mad = MAD_TO_SIGMA * median(np.abs(lr[good] - med))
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
