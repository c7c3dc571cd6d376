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
[DN²] the read-noise variance and :math:`\tilde x` the reading of the
longest unclipped frame (the best single estimate), so the weights of the
other frames do not depend on their own noise.  Which samples are near black is decided from the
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

from sunshade.concurrency import parallel

__all__ = [
    "BracketFrame",
    "CHUNK_SAMPLES",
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
    gap_fraction
        Share of the sites (of ``inside``) clipped in a longer frame and near
        black in every shorter one: measured only by noise [1].
    """

    planes: tuple[np.ndarray, ...]
    clipped_all: tuple[np.ndarray, ...]
    dark_all: tuple[np.ndarray, ...]
    usage: tuple[FrameUsage, ...] = field(default=())
    gap_fraction: float = 0.0


#: Samples per piece of a plane merged at once: its temporaries stay in the cache.
CHUNK_SAMPLES = 1 << 18


def _merge_rows(frames, p, rows: slice, inside):
    """Merge rows ``rows`` of plane p; (x, clipped_all, dark_all, counts (F, 3), energy (F,))."""
    order = sorted(range(len(frames)), key=lambda i: frames[i].exposure)
    raws = [fr.planes[p][rows] for fr in frames]
    unclipped = [r < fr.clip[p] for r, fr in zip(raws, frames)]
    inside = inside[rows]
    # The longest unclipped frame's reading predicts every frame's signal: a sample is near
    # black when its *predicted* signal is, so the choice does not follow its own noise;
    # the same prediction sets the weights.
    ref = np.zeros(raws[0].shape, dtype=np.float32)
    ref_floor = np.full(ref.shape, np.inf, dtype=np.float32)
    for i in order:
        fr = frames[i]
        u = unclipped[i]
        np.copyto(ref, np.subtract(raws[i], np.float32(fr.black[p]), dtype=np.float32)
                  * np.float32(1.0 / fr.exposure), where=u)
        np.copyto(ref_floor, np.float32(fr.floor_dn / fr.exposure), where=u)
    clipped_all = np.isinf(ref_floor)
    dark_all = ~clipped_all & (ref <= ref_floor)
    # Clipped in a longer frame, near black in every shorter one: a gap in the bracket.
    gap = dark_all & ~np.logical_and.reduce(unclipped)
    np.maximum(ref, 0, out=ref)
    wsum = np.zeros_like(ref)
    acc = np.zeros_like(ref)
    contribs = []
    counts = np.zeros((len(frames), 3))
    for n, (fr, raw, u) in enumerate(zip(frames, raws, unclipped)):
        k = np.float32(fr.exposure)
        used = u & ((ref > np.float32(fr.floor_dn / fr.exposure)) | dark_all)
        var = ref * (k * np.float32(fr.noise.shot_dn))
        var += np.float32(fr.noise.read_var_dn2)
        # w d / k with w = k² / var: (d · k) / var.
        w = np.divide(k * k, var, where=used, out=np.zeros_like(ref))
        c = np.subtract(raw, np.float32(fr.black[p]), dtype=np.float32)
        c *= w
        c *= np.float32(1.0 / fr.exposure)
        wsum += w
        acc += c
        contribs.append(c)
        counts[n] = (np.count_nonzero(~u & inside), np.count_nonzero(u & ~used & inside),
                     np.count_nonzero(used & inside))
    x = np.zeros_like(ref)
    live = wsum > 0
    np.divide(acc, wsum, out=x, where=live)
    inv = np.zeros_like(ref)
    np.divide(1.0, wsum, out=inv, where=live & inside)
    energy = np.array([float(np.dot(c.ravel(), inv.ravel())) for c in contribs])
    if clipped_all.any():
        # The tightest lower bound: the largest clip level over k among the frames.
        lb = max((fr.clip[p] - fr.black[p]) / fr.exposure for fr in frames)
        x[clipped_all] = np.float32(lb)
    return x, clipped_all, dark_all, counts, energy, int(np.count_nonzero(gap & inside))


def merge_bracket(frames, *, inside=None, gains=None, threads: int = 1) -> MergedBracket:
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
    threads
        Threads to merge on [1] (numpy releases the GIL; pieces of rows each).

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
    planes = [np.empty(shape, dtype=np.float32) for _ in range(n_planes)]
    clipped = [np.empty(shape, dtype=bool) for _ in range(n_planes)]
    dark = [np.empty(shape, dtype=bool) for _ in range(n_planes)]
    step = max(1, CHUNK_SAMPLES // max(shape[1], 1))
    tasks = [(p, slice(r, min(r + step, shape[0]))) for p in range(n_planes) for r in range(0, shape[0], step)]
    counts = np.zeros((len(frames), 3))
    energy = np.zeros(len(frames))
    gaps = [0] * len(tasks)

    def work(part):
        c, e = np.zeros_like(counts), np.zeros_like(energy)
        for t, (p, rows) in part:
            x, c_all, d_all, cnt, en, gaps[t] = _merge_rows(frames, p, rows, inside)
            if gains is not None and gains[p] is not None:
                x *= np.asarray(gains[p][rows], dtype=np.float32)
            planes[p][rows], clipped[p][rows], dark[p][rows] = x, c_all, d_all
            c += cnt
            e += en
        return c, e

    n = max(1, min(int(threads), len(tasks)))
    numbered = list(enumerate(tasks))
    for c, e in parallel(*[(lambda part=numbered[i::n]: work(part)) for i in range(n)]):
        counts += c
        energy += e
    total = float(energy.sum()) or 1.0
    usage = tuple(FrameUsage(float(c[0] / n_inside), float(c[1] / n_inside), float(c[2] / n_inside),
                             float(e / total)) for c, e in zip(counts, energy))
    return MergedBracket(tuple(planes), tuple(clipped), tuple(dark), usage, sum(gaps) / n_inside)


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
