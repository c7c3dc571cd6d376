"""The checks a lit and a shadow region must pass, with or without the segmentation.

A solve with ``--lit-roi``/``--shadow-roi`` measures its regions and asks two things of them: is
a region part lit (two modes of luminance: :func:`bimodal_region`), and is the lit/shadow ratio
the one sunlight and skylight give (:func:`pair_signature`, through :func:`signature_test` on the
camera's :func:`daylight_signatures`).  The segmentation (:mod:`sunshade.image.segment`) asks the
same of every edge segment it finds and imports these from here: one implementation, and a solve
with ROIs loads none of the segmentation's modules (start-up, issue 18).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from sunshade.image.robust import median, percentile
from sunshade.physics.colours import (
    DAYLIGHT_SKY_CCT_RANGE_K,
    DAYLIGHT_SUN_CCT_RANGE_K,
    SKY_CCT_K,
    SUN_CCT_K,
    daylight_xy,
    xy_to_XYZ,
)

__all__ = [
    "REASONS",
    "MIN_SKY_SUN_MIRED",
    "daylight_signatures",
    "signature_test",
    "histogram_valley",
    "bimodal_region",
    "pair_signature",
]


#: Why a segment is not used, as the refusal and the JSON count them.
REASONS = {
    "accepted": "the cast shadow",
    "not_ground": "sky/ground or outside the image circle",
    "implausible": "k too large for a shadow on one surface (sky against ground, or a backlit object)",
    "no_direct_sun": "no step up in light (k V <= 1)",
    "flat": "material edge (the same ratio in every channel)",
    "lit_bluer": "the lit side is the bluer one (sky, or a material edge)",
    "not_daylight": "material edge (a colour ratio daylight cannot give)",
    "sharp": "sharp step (a material edge or an object in the frame)",
    "not_monotone": "not a monotone ramp (an object or a material edge)",
    "disagree": "ratios disagree along the edge",
    "too_small": "too few edge segments to compare",
    "too_thin": "no band fits past the penumbra (a thin strip)",
    "other_shadow": "a second consistent shadow group, not used",
}


def daylight_signatures(camera_to_xyz, *, n: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Camera-channel sun/sky signatures τ of daylight: the nominal one and the range real skies span.

    τ_c = (sun_c / sky_c) for sun and sky light of unit luminance in camera
    channel c, through the inverse of ``camera_to_xyz``: the per-channel
    ratio E_sun,c / E_sky,c over the luminance ratio E_sun / E_sky.  White
    balance cancels (it scales a channel on both sides).

    Parameters
    ----------
    camera_to_xyz : array_like
        (3, 3) camera RGB → CIE XYZ.
    n : int
        Grid points per CCT axis [1].

    Returns
    -------
    nominal : numpy.ndarray
        (3,) τ of a 5500 K sun and a 12000 K sky.
    grid : numpy.ndarray
        (n·n, 3) τ over sun 4000–6500 K × sky 6500–25000 K (mired-spaced).
    """
    m = np.ascontiguousarray(camera_to_xyz, dtype=np.float64)
    return _daylight_signatures(m.tobytes(), m.shape, n)


@functools.lru_cache(maxsize=8)
def _daylight_signatures(matrix: bytes, shape: tuple, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`daylight_signatures` of one matrix (its bytes), kept: every frame of a batch from
    one camera has the same matrix (0.6 ms a frame).  Read-only arrays, as they are shared."""
    to_cam = np.linalg.inv(np.frombuffer(matrix, dtype=np.float64).reshape(shape))

    def tau(sun_k, sky_k):
        s = xy_to_XYZ(daylight_xy(sun_k)) @ to_cam.T
        q = xy_to_XYZ(daylight_xy(sky_k)) @ to_cam.T
        return s / q

    sun_k = 1e6 / np.linspace(1e6 / DAYLIGHT_SUN_CCT_RANGE_K[0], 1e6 / DAYLIGHT_SUN_CCT_RANGE_K[1], n)
    sky_k = 1e6 / np.linspace(1e6 / DAYLIGHT_SKY_CCT_RANGE_K[0], 1e6 / DAYLIGHT_SKY_CCT_RANGE_K[1], n)
    ss, kk = np.meshgrid(sun_k, sky_k, indexing="ij")
    # The sky is bluer than the sun that shines through it: at least MIN_SKY_SUN_MIRED apart.
    keep = (1e6 / ss - 1e6 / kk) >= MIN_SKY_SUN_MIRED
    nominal, grid = tau(SUN_CCT_K, SKY_CCT_K), tau(ss[keep], kk[keep])
    nominal.setflags(write=False)
    grid.setflags(write=False)
    return nominal, grid


#: Least colour difference of a clear sky and its sun [mired]: a hazy 7000 K sky over
#: a 6000 K sun is 24 mired apart; sun and sky of one colour is an overcast sky, no sun.
MIN_SKY_SUN_MIRED = 20.0


def signature_test(tau, tau_sd: float, grid: np.ndarray) -> tuple[str | None, float]:
    """The illuminant signature of a lit/shadow ratio: None if daylight's, else why not.

    Parameters
    ----------
    tau : array_like
        (3,) measured τ [1].
    tau_sd : float
        Its standard error [1].
    grid : numpy.ndarray
        (m, 3) daylight signatures (:func:`daylight_signatures`).

    Returns
    -------
    reason : str or None
        ``"flat"`` (τ_R − τ_B within noise of 0: the same ratio in every
        channel), ``"lit_bluer"`` (τ_B > τ_R), ``"not_daylight"`` (farther
        than 0.06 + 3 sd from every daylight signature), or None.
    distance : float
        Distance of (τ_R, τ_B) to the nearest daylight signature [1].

    Examples
    --------
    >>> grid = np.array([[1.15, 0.86, 0.60], [1.06, 0.94, 0.80]])
    >>> signature_test([1.0, 1.0, 1.0], 0.01, grid)[0]
    'flat'
    >>> signature_test([1.12, 0.88, 0.63], 0.01, grid)[0] is None
    True
    """
    t = np.asarray(tau, dtype=np.float64)
    d = float(np.min(np.hypot(grid[:, 0] - t[0], grid[:, 2] - t[2])))
    blue = t[0] - t[2]
    # The least colour difference daylight gives this camera: a hazy sky's.
    least = float(np.min(grid[:, 0] - grid[:, 2]))
    if blue < -max(0.05, 3 * tau_sd):
        return "lit_bluer", d
    if blue < max(0.5 * least, 3 * tau_sd, 0.03):
        return "flat", d
    if d > 0.06 + 3 * tau_sd:
        return "not_daylight", d
    return None, d


def histogram_valley(counts: np.ndarray, edges: np.ndarray, threshold_log10: float) -> float:
    """Density at the threshold over the smaller class's peak, on the 5-bin smoothed histogram [1].

    Parameters
    ----------
    counts, edges : numpy.ndarray
        A histogram of log10 luminance (the segmentation's
        :attr:`sunshade.image.segment.classes.LogLuminance.histogram`) [cells], [log10 units].
    threshold_log10 : float
        The split between the two classes (Otsu's, or the ROI check's midpoint) [log10 units].
    """
    dens = np.convolve(counts.astype(float), np.ones(5) / 5, mode="same")
    centres_h = 0.5 * (edges[1:] + edges[:-1])
    i_t = int(np.clip(np.searchsorted(centres_h, threshold_log10), 0, len(dens) - 1))
    peak_lo = dens[:i_t].max() if i_t > 0 else 0.0
    peak_hi = dens[i_t:].max()
    return dens[max(i_t - 2, 0):i_t + 3].min() / max(min(peak_lo, peak_hi), 1e-12)


def bimodal_region(luminance: np.ndarray, *, min_contrast: float = 1.5, max_valley: float = 0.5,
                   min_fraction: float = 0.05) -> float | None:
    """The factor between the two modes of a region's luminance if it has two (part lit), else None.

    Split at the midpoint (in log10) of the 5th and 95th percentiles — not
    Otsu's threshold: a region measured with ROIs imports no scikit-image —
    and judged as the segmentation's split check
    (:func:`sunshade.image.segment.classes.check_split`, through
    :func:`histogram_valley`): the two parts at
    least ``min_contrast`` apart, a valley at the split at most ``max_valley``
    of the smaller peak, and the smaller part at least ``min_fraction`` of
    the region.

    Parameters
    ----------
    luminance : numpy.ndarray
        The region's usable sample luminances [DN or file units].
    min_contrast, max_valley, min_fraction : float
        See above [1].
    """
    y = np.asarray(luminance, dtype=np.float64).ravel()
    y = y[np.isfinite(y) & (y > 0)]
    if y.size < 64:
        return None
    v = np.log10(y)
    if float(v.max() - v.min()) <= 0:
        return None
    p5, p95 = percentile(v, [5, 95])
    t = 0.5 * float(p5 + p95)
    lo, hi = v[v < t], v[v >= t]
    if min(lo.size, hi.size) < min_fraction * v.size:
        return None
    contrast = float(10 ** (median(hi) - median(lo)))
    if contrast < min_contrast:  # one light (the usual ROI): no histogram needed
        return None
    counts, edges = np.histogram(v, bins=64)
    return contrast if histogram_valley(counts, edges, t) <= max_valley else None


def pair_signature(lit_rgb, shadow_rgb, camera_to_xyz, *, sky_view: float = 1.0) -> tuple[str | None, tuple]:
    """The illuminant signature of a lit and a shadow region: None if daylight's, else why not.

    Parameters
    ----------
    lit_rgb, shadow_rgb : array_like
        (3,) mean camera RGB of the two regions [DN].
    camera_to_xyz : array_like
        (3, 3) camera → XYZ [1].
    sky_view : float
        V of the shadow region [1].

    Returns
    -------
    reason : str or None
        A key of :data:`REASONS` (``"flat"``, ``"lit_bluer"``, ``"not_daylight"``,
        ``"no_direct_sun"``), or None.
    tau : tuple
        (3,) the measured τ [1].
    """
    m = np.asarray(camera_to_xyz, dtype=np.float64)
    lr = np.asarray(lit_rgb, dtype=np.float64)
    sr = np.asarray(shadow_rgb, dtype=np.float64)
    if not (np.all(lr > 0) and np.all(sr > 0)):
        return None, (math.nan,) * 3
    k = float(m[1] @ lr / (m[1] @ sr))
    if not k * sky_view > 1:
        return "no_direct_sun", (math.nan,) * 3
    tau = (sky_view * lr / sr - 1.0) / (sky_view * k - 1.0)
    reason, _ = signature_test(tau, 0.01, daylight_signatures(m)[1])
    return reason, tuple(float(t) for t in tau)
