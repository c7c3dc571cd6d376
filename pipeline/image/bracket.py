r"""An exposure bracket merged in the raw domain, per CFA site, without a demosaic.

Each frame :math:`i` records at a site the dark-subtracted value
:math:`d_i = k_i x + n_i` [DN] of the scene's radiance :math:`x` with the
frame's exposure factor :math:`k_i` (:math:`t S / N^2` and the ND filter's
:math:`2^{-stops}`).  A sample is *used* when it is below the clip level and
above a near-black floor.  The merge is the minimum-variance unbiased
combination for shot and read noise (Granados et al. 2010):

.. math:: \hat x = \frac{\sum_i w_i d_i / k_i}{\sum_i w_i},\qquad
          w_i = \frac{k_i^2}{a_i k_i \tilde x + b_i}

with :math:`a_i` [DN] the shot-noise coefficient (1/gain), :math:`b_i`
[DN²] the read-noise variance and :math:`\tilde x = \sum d_i / \sum k_i`
(over the used samples) the first-pass estimate — itself the maximum-
likelihood estimate for pure shot noise — so the weights do not depend on
each sample's own noise.  Which samples are near black is decided from the
signal the longest unclipped frame *predicts* for each frame, not from the
sample's own (noisy) value, so the choice does not bias the merge; a site
whose longest unclipped frame is itself near black merges every unclipped
sample (negatives included, unbiased).  A site clipped in every frame keeps
the largest lower bound (the shortest frame's clip level over its
:math:`k`) and is flagged.

Planes are whole CFA sub-grids (``[dy::p, dx::q]``) of a Bayer mosaic, or
the channels of a LinearRaw frame: one value per sample, never interpolated.
:func:`tile_rgb` turns the merged planes into camera RGB per CFA tile (the
mean of the tile's sites of each colour), which the colour matrix turns into
luminance.

References
----------
.. [1] Granados, M., Ajdin, B., Wand, M., Theobalt, C., Seidel, H.-P. and
   Lensch, H. "Optimal HDR reconstruction with linear digital cameras",
   CVPR 2010.
.. [2] Debevec, P. and Malik, J. "Recovering high dynamic range radiance maps
   from photographs", SIGGRAPH 1997 (merging a bracket with weights).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "BracketFrame",
    "FrameNoise",
    "FrameUsage",
    "MergedBracket",
    "merge_bracket",
    "tile_rgb",
    "typical_noise",
]


@dataclass(frozen=True)
class FrameNoise:
    """Noise of one frame in DN: variance = ``shot_dn`` × signal + ``read_var_dn2``.

    Attributes
    ----------
    shot_dn
        Shot-noise coefficient, 1 / conversion gain [DN per DN of signal].
    read_var_dn2
        Read-noise variance [DN²].
    """

    shot_dn: float
    read_var_dn2: float


def typical_noise(white_minus_black: float, iso: float | None, *, full_well_e: float = 30000.0,
                  read_noise_e: float = 3.0, base_iso: float = 100.0) -> FrameNoise:
    """A typical sensor's noise when the file gives none (only the weights depend on it).

    Parameters
    ----------
    white_minus_black
        Raw range [DN].
    iso
        ISO speed [1] (None: the base ISO).
    full_well_e, read_noise_e, base_iso
        Electrons at full scale at the base ISO [e⁻], read noise [e⁻], base ISO [1].
    """
    gain_e_per_dn = full_well_e / float(white_minus_black) * base_iso / max(float(iso or base_iso), 1.0)
    return FrameNoise(1.0 / gain_e_per_dn, (read_noise_e / gain_e_per_dn) ** 2)


@dataclass(frozen=True, eq=False)
class BracketFrame:
    """One frame of a bracket, as planes of samples.

    Attributes
    ----------
    planes
        The frame's sample planes (CFA sub-grids or channels), all the same shape [DN].
    black
        Black level of each plane [DN].
    clip
        Value at or above which a stored sample is clipped, per plane [DN].
    exposure
        Exposure factor :math:`k` (relative; :math:`t S/N^2 \\cdot 2^{-ND}`) [s].
    noise
        Its :class:`FrameNoise`.
    floor_dn
        Dark-subtracted values at or below this are near black [DN].
    """

    planes: tuple[np.ndarray, ...]
    black: tuple[float, ...]
    clip: tuple[float, ...]
    exposure: float
    noise: FrameNoise
    floor_dn: float


@dataclass(frozen=True)
class FrameUsage:
    """What one frame gave the merge (over the sites of ``inside``).

    Attributes
    ----------
    clipped_fraction, near_black_fraction, used_fraction
        Share of the sites clipped, near black, and used [1].
    energy_share
        Share of the merged signal :math:`\\sum_{sites} w_i d_i/k_i / \\sum w`
        that came from this frame [1].
    """

    clipped_fraction: float
    near_black_fraction: float
    used_fraction: float
    energy_share: float

    def as_dict(self) -> dict:
        return {"clipped_fraction": self.clipped_fraction, "near_black_fraction": self.near_black_fraction,
                "used_fraction": self.used_fraction, "energy_share": self.energy_share}


@dataclass(frozen=True, eq=False)
class MergedBracket:
    """:func:`merge_bracket`'s result.

    Attributes
    ----------
    planes
        Merged radiance of each plane [DN per unit exposure], float32.
    clipped_all
        Per plane, sites clipped in every frame (their value is a lower bound) [bool].
    dark_all
        Per plane, sites near black in every frame [bool].
    usage
        One :class:`FrameUsage` per frame, in the input order.
    """

    planes: tuple[np.ndarray, ...]
    clipped_all: tuple[np.ndarray, ...]
    dark_all: tuple[np.ndarray, ...]
    usage: tuple[FrameUsage, ...] = field(default=())


def _plane(frames, p, inside):
    """Merge plane p of every frame; return (x, clipped_all, dark_all, per-frame counts, energy)."""
    shape = frames[0].planes[p].shape
    order = sorted(range(len(frames)), key=lambda i: frames[i].exposure)
    darks = [np.subtract(fr.planes[p], np.float32(fr.black[p]), dtype=np.float32) for fr in frames]
    unclipped = [fr.planes[p] < fr.clip[p] for fr in frames]
    # The longest unclipped frame's reading predicts every frame's signal: a sample is near
    # black when its *predicted* signal is, so the choice does not follow its own noise.
    ref = np.zeros(shape, dtype=np.float32)
    ref_k = np.zeros(shape, dtype=np.float32)
    ref_floor = np.zeros(shape, dtype=np.float32)
    for i in order:
        fr = frames[i]
        u = unclipped[i]
        ref = np.where(u, darks[i] / np.float32(fr.exposure), ref)
        ref_k = np.where(u, np.float32(fr.exposure), ref_k)
        ref_floor = np.where(u, np.float32(fr.floor_dn), ref_floor)
    clipped_all = ref_k == 0
    dark_all = ~clipped_all & (ref * ref_k <= ref_floor)
    num = np.zeros(shape, dtype=np.float32)
    den = np.zeros(shape, dtype=np.float32)
    used_masks, counts = [], []
    for fr, d, u in zip(frames, darks, unclipped):
        used = u & ((np.float32(fr.exposure) * ref > np.float32(fr.floor_dn)) | dark_all)
        num += np.where(used, d, np.float32(0))
        den += np.where(used, np.float32(fr.exposure), np.float32(0))
        used_masks.append(used)
        counts.append((np.count_nonzero(~u[inside]), np.count_nonzero((u & ~used)[inside]),
                       np.count_nonzero(used[inside])))
    with np.errstate(invalid="ignore", divide="ignore"):
        first = np.where(den > 0, num / den, np.float32(0)).astype(np.float32)
    first = np.maximum(first, np.float32(0))
    wsum = np.zeros_like(num)
    acc = np.zeros_like(num)
    shares = []
    for fr, d, used in zip(frames, darks, used_masks):
        k = np.float32(fr.exposure)
        var = np.maximum(k * np.float32(fr.noise.shot_dn) * first + np.float32(fr.noise.read_var_dn2),
                         np.float32(1e-12))
        w = np.where(used, k * k / var, np.float32(0))
        contrib = w * d / k
        wsum += w
        acc += contrib
        shares.append(contrib)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.where(wsum > 0, acc / wsum, np.float32(0)).astype(np.float32)
        energy = [float(np.sum(np.where(wsum > 0, c / wsum, 0)[inside], dtype=np.float64)) for c in shares]
    if clipped_all.any():
        # The tightest lower bound: the largest clip level over k among the frames.
        lb = max((fr.clip[p] - fr.black[p]) / fr.exposure for fr in frames)
        x = np.where(clipped_all, np.float32(lb), x)
    return x, clipped_all, dark_all, counts, energy


def merge_bracket(frames, *, inside=None, gains=None) -> MergedBracket:
    """Merge a bracket per plane with noise-optimal weights (module docstring).

    Parameters
    ----------
    frames
        :class:`BracketFrame` s of one scene, planes of equal shapes.
    inside
        (h, w) plane-shaped mask of the sites the usage statistics count [bool]
        (None: all).
    gains
        Per plane, a falloff gain to multiply the merged radiance by [1], or None.

    Returns
    -------
    MergedBracket

    Raises
    ------
    ValueError
        No frames, frames whose planes differ, or a non-positive exposure.
    """
    frames = list(frames)
    if not frames:
        raise ValueError("a bracket needs at least one frame")
    n_planes = len(frames[0].planes)
    shape = frames[0].planes[0].shape
    for fr in frames:
        if len(fr.planes) != n_planes or any(pl.shape != shape for pl in fr.planes):
            raise ValueError("every frame of a bracket must have the same planes and size")
        if not fr.exposure > 0:
            raise ValueError(f"exposure must be positive, got {fr.exposure!r}")
    inside = np.ones(shape, dtype=bool) if inside is None else np.asarray(inside, dtype=bool)
    n_inside = max(int(np.count_nonzero(inside)) * n_planes, 1)
    planes, clipped, dark = [], [], []
    counts = np.zeros((len(frames), 3))
    energy = np.zeros(len(frames))
    for p in range(n_planes):
        x, c_all, d_all, cnt, en = _plane(frames, p, inside)
        if gains is not None and gains[p] is not None:
            x *= np.asarray(gains[p], dtype=np.float32)
        planes.append(x)
        clipped.append(c_all)
        dark.append(d_all)
        counts += np.asarray(cnt, dtype=np.float64)
        energy += np.asarray(en)
    total = float(energy.sum()) or 1.0
    usage = tuple(FrameUsage(float(c[0] / n_inside), float(c[1] / n_inside), float(c[2] / n_inside),
                             float(e / total)) for c, e in zip(counts, energy))
    return MergedBracket(tuple(planes), tuple(clipped), tuple(dark), usage)


def tile_rgb(planes, channels, *, clipped=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Camera RGB per CFA tile: the mean of each colour's planes (no interpolation).

    Parameters
    ----------
    planes
        Merged planes (:attr:`MergedBracket.planes`) [radiance units].
    channels
        Colour of each plane (0 R, 1 G, 2 B) [1].
    clipped
        Per plane, sites clipped in every frame [bool], or None.

    Returns
    -------
    tuple
        (h, w, 3) float32 camera RGB, and the (h, w) tiles with a site
        clipped in every frame (None without ``clipped``).
    """
    h, w = planes[0].shape
    rgb = np.zeros((h, w, 3), dtype=np.float32)
    n = np.zeros(3)
    for pl, ch in zip(planes, channels):
        rgb[..., ch] += pl
        n[ch] += 1
    if not (n > 0).all():
        raise ValueError(f"the planes' colours {tuple(channels)} do not cover R, G and B")
    for ch in range(3):
        if n[ch] != 1:
            rgb[..., ch] /= np.float32(n[ch])
    tiles_clipped = None
    if clipped is not None:
        tiles_clipped = np.zeros((h, w), dtype=bool)
        for c in clipped:
            tiles_clipped |= c
    return rgb, tiles_clipped
