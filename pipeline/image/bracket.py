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

import math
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

    def __post_init__(self):
        # A zero read variance gives a dark site an infinite weight (inf * 0 = NaN in the merge).
        if not (self.shot_dn >= 0 and self.read_var_dn2 > 0):
            raise ValueError(f"FrameNoise needs shot_dn >= 0 and read_var_dn2 > 0 [DN²], got "
                             f"shot_dn={self.shot_dn!r}, read_var_dn2={self.read_var_dn2!r}")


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
    """One frame of a bracket: a mosaic of sample sites repeating in tiles.

    Attributes
    ----------
    samples
        (H, W) the frame's samples [DN]: a CFA mosaic (tile = the CFA pattern),
        a LinearRaw frame's (h, 3w) interleaved channels (tile (1, 3)), or one plane
        (tile (1, 1)); H and W are multiples of the tile.
    black
        Black level of each site of the tile, row by row [DN].
    clip
        Value at or above which a stored sample is clipped, per site [DN].
    exposure
        Exposure factor :math:`k` (relative; :math:`t S/N^2 \\cdot 2^{-ND}`) [s].
    noise
        Its :class:`FrameNoise`.
    floor_dn
        Dark-subtracted values at or below this are near black [DN].
    tile
        (p, q): rows and columns of the repeating tile [1].
    """

    samples: np.ndarray
    black: tuple[float, ...]
    clip: tuple[float, ...]
    exposure: float
    noise: FrameNoise
    floor_dn: float
    tile: tuple[int, int] = (1, 1)

    @property
    def planes(self) -> tuple[np.ndarray, ...]:
        """The sub-grid of each site of the tile, row by row (views) [DN]."""
        return _planes(self.samples, self.tile)


def _planes(mosaic, tile) -> tuple:
    p, q = tile
    return tuple(mosaic[dy::p, dx::q] for dy in range(p) for dx in range(q))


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
    rgb, clipped_tiles
        With ``colours``: :func:`tile_rgb` of the planes and of ``clipped_all``,
        made piece by piece in the merge's own pass [radiance units, bool].
    """

    planes: tuple[np.ndarray, ...]
    clipped_all: tuple[np.ndarray, ...]
    dark_all: tuple[np.ndarray, ...]
    usage: tuple[FrameUsage, ...] = field(default=())
    gap_fraction: float = 0.0
    rgb: np.ndarray | None = None
    clipped_tiles: np.ndarray | None = None


#: Samples per piece of the mosaic merged at once: the pieces of every frame and their
#: temporaries (about 50 bytes a sample for five frames: 3 MB) stay in the cache, and the
#: few dozen numpy calls per piece cost little beside the arithmetic.
CHUNK_SAMPLES = 1 << 16


def _site_row(values, tile, width: int, dtype):
    """Per-site constants as a (p, W) row pattern that broadcasts over a (n/p, p, W)
    piece of the mosaic, or a scalar when every site has the same value."""
    values = [float(v) for v in values]
    if all(v == values[0] for v in values):
        return np.dtype(dtype).type(values[0])
    p, q = tile
    return np.tile(np.asarray(values, dtype=dtype).reshape(p, q), (1, width // q))


def _clip_threshold(values, tile, width: int, dtype):
    """(threshold, all_below): ``samples < threshold`` is unclipped.  For an integer mosaic
    the threshold is an integer of its own type (v < c <=> v < ceil(c)), so the comparison
    needs no float conversion; all_below says every value is below the clip level."""
    if np.dtype(dtype).kind not in "ui":
        return _site_row(values, tile, width, np.float64), False
    info = np.iinfo(dtype)
    t = [min(max(math.ceil(v), int(info.min)), int(info.max) + 1) for v in values]
    if all(v > info.max for v in t):
        return None, True
    if any(v > info.max for v in t):
        return _site_row(t, tile, width, np.int64), False
    return _site_row(t, tile, width, dtype), False


@dataclass(frozen=True)
class _Frame:
    """One frame's constants as the merge's float32 passes use them."""

    black: object       # per site [DN]: float32 or a (p, W) row pattern
    clip: object        # samples < clip are unclipped (None: all are)
    inv_k: np.float32
    k: np.float32
    floor: np.float32   # near-black floor over k [DN per unit exposure]
    shot: np.float32    # shot-noise coefficient [DN per DN]
    read_over_k: np.float32  # read-noise variance over k [DN² per unit exposure]


class _Workspace:
    """One thread's buffers for a piece of the mosaic, reused piece after piece."""

    def __init__(self, n_frames: int, size: int):
        f32 = np.float32
        self.d = [np.empty(size, f32) for _ in range(n_frames)]
        self.u = [np.empty(size, bool) for _ in range(n_frames)]
        self.f = {name: np.empty(size, f32) for name in ("ref", "wsum", "acc", "var", "q")}
        self.b = {name: np.empty(size, bool) for name in ("have", "new", "dark", "allu", "used", "tmp")}

    def views(self, shape):
        n = math.prod(shape)
        return ([a[:n].reshape(shape) for a in self.d], [a[:n].reshape(shape) for a in self.u],
                {k: a[:n].reshape(shape) for k, a in self.f.items()},
                {k: a[:n].reshape(shape) for k, a in self.b.items()})


def _merge_piece(raws, consts, order, ins, ws: _Workspace, out, lower_bound, scale):
    """Merge one piece of the mosaic (arrays (n/p, p, W)) into ``out`` = (x, clipped_all, dark_all).

    Returns (counts (F, 3), energy (F,), gap sites) over ``ins`` (None: every site).
    """
    x_out, clipped_out, dark_out = out
    shape = x_out.shape
    d, u, f, b = ws.views(shape)
    n_in = math.prod(shape) if ins is None else int(np.count_nonzero(ins))
    ref, have, new, dark, allu, tmp = f["ref"], b["have"], b["new"], b["dark"], b["allu"], b["tmp"]
    ref.fill(0.0)
    have.fill(False)
    dark.fill(False)
    allu.fill(True)
    # The longest unclipped frame's reading predicts every frame's signal: a sample is near
    # black when its *predicted* signal is, so the choice does not follow its own noise;
    # the same prediction sets the weights.  Longest first: the first unclipped reading of
    # a site is its prediction.  Selections are products with 0/1 masks (exact), not
    # masked loops, which are many times slower on the noisy masks of dark areas.
    v = f["var"]
    for i in reversed(order):
        c = consts[i]
        np.subtract(raws[i], c.black, out=d[i], dtype=np.float32)
        if c.clip is None:
            u[i].fill(True)
        else:
            np.less(raws[i], c.clip, out=u[i])
        np.logical_not(have, out=new)
        new &= u[i]
        np.multiply(d[i], c.inv_k, out=v)
        v *= new
        ref += v
        np.less_equal(v, c.floor, out=tmp)
        tmp &= new
        dark |= tmp
        have |= u[i]
        allu &= u[i]
    clipped_all = np.logical_not(have, out=clipped_out)
    dark_all = dark
    np.copyto(dark_out, dark_all)
    # Clipped in a longer frame, near black in every shorter one: a gap in the bracket.
    np.logical_not(allu, out=allu)
    allu &= dark_all
    if ins is not None:
        allu &= ins
    n_gap = int(np.count_nonzero(allu))
    np.maximum(ref, 0, out=ref)
    wsum, acc, var, q, used = f["wsum"], f["acc"], f["var"], f["q"], b["used"]
    wsum.fill(0.0)
    acc.fill(0.0)
    counts = np.zeros((len(consts), 3))
    for n, c in enumerate(consts):
        np.greater(ref, c.floor, out=used)
        used |= dark_all
        used &= u[n]
        # w = k² / var and w d / k = d k / var with var = k shot ref + read: one
        # quotient q = 1 / (shot ref + read / k) makes both, w = k q and w d / k = d q.
        np.multiply(ref, c.shot, out=var)
        var += c.read_over_k
        np.reciprocal(var, out=q)
        q *= used
        np.multiply(d[n], q, out=d[n])
        acc += d[n]
        q *= c.k
        wsum += q
        if ins is None:
            n_u, n_used = np.count_nonzero(u[n]), np.count_nonzero(used)
        else:
            n_u = np.count_nonzero(np.logical_and(u[n], ins, out=tmp))
            n_used = np.count_nonzero(np.logical_and(used, ins, out=tmp))
        # used is a part of unclipped: clipped, near black and used add up to the inside.
        counts[n] = (n_in - n_u, n_u - n_used, n_used)
    # Sites no frame measured (wsum 0) divide by 1: their sum is 0 too.
    np.less_equal(wsum, 0, out=tmp)
    wsum += tmp
    np.divide(acc, wsum, out=x_out)
    np.reciprocal(wsum, out=q)
    if ins is not None:
        q *= ins
    flat_q = q.reshape(-1)
    energy = np.array([float(np.dot(c.reshape(-1), flat_q)) for c in d])
    x_out *= scale
    if clipped_all.any():
        # The tightest lower bound: the largest clip level over k among the frames.
        np.multiply(clipped_all, lower_bound, out=var)
        x_out += var
    return counts, energy, n_gap


def merge_bracket(frames, *, inside=None, gains=None, scale=None, colours=None,
                  threads: int = 1) -> MergedBracket:
    """Merge a bracket per sample site with noise-optimal weights (module docstring).

    Parameters
    ----------
    frames
        :class:`BracketFrame` s of one scene, of equal mosaics and tiles.
    inside
        (h, w) plane-shaped mask of the sites the usage statistics count [bool]
        (None: all).
    gains
        Per plane, a falloff gain to multiply the merged radiance by [1], or None.
    scale
        Per plane, a factor from DN per unit exposure to the caller's unit, applied
        in the same pass [unit per DN s⁻¹], or None (DN per unit exposure).
    colours
        Colour of each site (0 R, 1 G, 2 B) to make :attr:`MergedBracket.rgb`
        per tile while each piece is in the cache [1], or None.
    threads
        Threads to merge on [1] (numpy releases the GIL; bands of rows each).

    Returns
    -------
    MergedBracket

    Raises
    ------
    ValueError
        No frames, frames whose mosaics differ, or a non-positive exposure.
    """
    frames = list(frames)
    if not frames:
        raise ValueError("a bracket needs at least one frame")
    ref = frames[0]
    p, q = ref.tile
    H, W = ref.samples.shape
    for fr in frames:
        if (fr.samples.shape != (H, W) or fr.tile != ref.tile or fr.samples.dtype != ref.samples.dtype
                or H % p or W % q or len(fr.black) != p * q or len(fr.clip) != p * q):
            raise ValueError("every frame of a bracket must have the same planes and size")
        if not fr.exposure > 0:
            raise ValueError(f"exposure must be positive, got {fr.exposure!r}")
    n_planes = p * q
    plane_shape = (H // p, W // q)
    if inside is not None:
        inside = np.asarray(inside, dtype=bool)
        if inside.shape != plane_shape:
            raise ValueError(f"inside is {inside.shape}, the planes are {plane_shape}")
    n_inside = max((plane_shape[0] * plane_shape[1] if inside is None else int(np.count_nonzero(inside)))
                   * n_planes, 1)
    scale = [1.0] * n_planes if scale is None else [float(v) for v in scale]
    dtype = ref.samples.dtype
    consts = []
    for fr in frames:
        clip, all_below = _clip_threshold(fr.clip, ref.tile, W, dtype)
        consts.append(_Frame(black=_site_row(fr.black, ref.tile, W, np.float32),
                             clip=None if all_below else clip,
                             inv_k=np.float32(1.0 / fr.exposure), k=np.float32(fr.exposure),
                             floor=np.float32(fr.floor_dn / fr.exposure), shot=np.float32(fr.noise.shot_dn),
                             read_over_k=np.float32(fr.noise.read_var_dn2 / fr.exposure)))
    lower = [max((fr.clip[s] - fr.black[s]) / fr.exposure for fr in frames) * scale[s] for s in range(n_planes)]
    lower_row = _site_row(lower, ref.tile, W, np.float32)
    scale_row = _site_row(scale, ref.tile, W, np.float32)
    order = sorted(range(len(frames)), key=lambda i: frames[i].exposure)
    ins_mosaic = None if inside is None else np.repeat(np.repeat(inside, p, axis=0), q, axis=1)
    x = np.empty((H, W), dtype=np.float32)
    clipped = np.empty((H, W), dtype=bool)
    dark = np.empty((H, W), dtype=bool)
    rgb = None if colours is None else np.empty(plane_shape + (3,), dtype=np.float32)
    tiles = None if colours is None else np.empty(plane_shape, dtype=bool)
    step = max(p, CHUNK_SAMPLES // max(W, 1) // p * p)
    bands = [(r, min(r + step, H)) for r in range(0, H, step)]

    def work(part):
        ws = _Workspace(len(frames), step * W)
        c, e, g = np.zeros((len(frames), 3)), np.zeros(len(frames)), 0
        for a, z in part:
            shape = ((z - a) // p, p, W)
            raws = [fr.samples[a:z].reshape(shape) for fr in frames]
            ins = None if ins_mosaic is None else ins_mosaic[a:z].reshape(shape)
            out = (x[a:z].reshape(shape), clipped[a:z].reshape(shape), dark[a:z].reshape(shape))
            cnt, en, gap = _merge_piece(raws, consts, order, ins, ws, out, lower_row, scale_row)
            if gains is not None:
                for (dy, dx), gain in zip(((i, j) for i in range(p) for j in range(q)), gains):
                    if gain is not None:
                        x[a + dy:z:p, dx::q] *= np.asarray(gain[a // p:z // p], dtype=np.float32)
            if colours is not None:
                tile_rgb(_planes(x[a:z], ref.tile), colours, clipped=_planes(clipped[a:z], ref.tile),
                         out=(rgb[a // p:z // p], tiles[a // p:z // p]))
            c += cnt
            e += en
            g += gap
        return c, e, g

    n = max(1, min(int(threads), len(bands)))
    # Each thread a contiguous share of the bands: its rows stay in its own core's cache.
    cuts = [len(bands) * i // n for i in range(n + 1)]
    counts, energy, gaps = np.zeros((len(frames), 3)), np.zeros(len(frames)), 0
    for c, e, g in parallel(*[(lambda part=bands[cuts[i]:cuts[i + 1]]: work(part)) for i in range(n)]):
        counts += c
        energy += e
        gaps += g
    total = float(energy.sum()) or 1.0
    usage = tuple(FrameUsage(float(c[0] / n_inside), float(c[1] / n_inside), float(c[2] / n_inside),
                             float(e / total)) for c, e in zip(counts, energy))
    return MergedBracket(_planes(x, ref.tile), _planes(clipped, ref.tile), _planes(dark, ref.tile), usage,
                         gaps / n_inside, rgb, tiles)


def tile_rgb(planes, channels, *, clipped=None, out=None) -> tuple[np.ndarray, np.ndarray | None]:
    """Camera RGB per CFA tile: the mean of each colour's planes (no interpolation).

    Parameters
    ----------
    planes
        Merged planes (:attr:`MergedBracket.planes`) [radiance units].
    channels
        Colour of each plane (0 R, 1 G, 2 B) [1].
    clipped
        Per plane, sites clipped in every frame [bool], or None.
    out
        (rgb, tiles) arrays to write into instead of new ones (tiles may be None).

    Returns
    -------
    tuple
        (h, w, 3) float32 camera RGB, and the (h, w) tiles with a site
        clipped in every frame (None without ``clipped``).
    """
    h, w = planes[0].shape
    n = np.bincount(np.asarray(channels, dtype=np.intp), minlength=3)
    if not (n[:3] > 0).all() or n.size > 3:
        raise ValueError(f"the planes' colours {tuple(channels)} do not cover R, G and B")
    rgb = np.empty((h, w, 3), dtype=np.float32) if out is None else out[0]
    seen = [False] * 3
    for pl, ch in zip(planes, channels):
        if seen[ch]:
            rgb[..., ch] += pl
        else:
            rgb[..., ch] = pl
            seen[ch] = True
    for ch in range(3):
        if n[ch] != 1:
            rgb[..., ch] /= np.float32(n[ch])
    tiles_clipped = None
    if clipped is not None:
        tiles_clipped = np.zeros((h, w), dtype=bool) if out is None or out[1] is None else out[1]
        tiles_clipped[...] = clipped[0]
        for c in clipped[1:]:
            tiles_clipped |= c
    return rgb, tiles_clipped
