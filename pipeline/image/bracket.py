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
The merge also makes camera RGB per CFA tile (the mean of the tile's sites of
each colour), which the colour matrix turns into luminance.

The merge is one compiled pass (numba) over the frames' rows: every site's
estimate in float32, in the formula's order, with its statistics summed per
column; only a bracket imports numba.

References
----------
.. [1] Granados, M., Ajdin, B., Wand, M., Theobalt, C., Seidel, H.-P. and
   Lensch, H. "Optimal HDR reconstruction with linear digital cameras",
   CVPR 2010.
.. [2] Debevec, P. and Malik, J. "Recovering high dynamic range radiance maps
   from photographs", SIGGRAPH 1997 (merging a bracket with weights).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from sunshade.concurrency import parallel

__all__ = [
    "BracketFrame",
    "FrameNoise",
    "FrameUsage",
    "MergedBracket",
    "merge_bracket",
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
        With ``colours``: per CFA tile, the mean of each colour's merged sites
        (h, w, 3), and the tiles with a site clipped in every frame (h, w), made in
        the merge's own pass [radiance units, bool].
    """

    planes: tuple[np.ndarray, ...]
    clipped_all: tuple[np.ndarray, ...]
    dark_all: tuple[np.ndarray, ...]
    usage: tuple[FrameUsage, ...] = field(default=())
    gap_fraction: float = 0.0
    rgb: np.ndarray | None = None
    clipped_tiles: np.ndarray | None = None


#: Columns of a row the kernel's passes work on at once: every temporary of a chunk
#: (about 30 bytes a column for five frames) stays in the core's L1/L2 cache.
CHUNK_COLUMNS = 1024


def _sum_products(a, b, n):
    """sum(a[:n] * b[:n]) of float32 products in float64: four running sums in a fixed order,
    so the additions overlap (compiled with the kernel)."""
    e0 = e1 = e2 = e3 = 0.0
    c = 0
    while c + 4 <= n:
        e0 += np.float64(a[c] * b[c])
        e1 += np.float64(a[c + 1] * b[c + 1])
        e2 += np.float64(a[c + 2] * b[c + 2])
        e3 += np.float64(a[c + 3] * b[c + 3])
        c += 4
    while c < n:
        e0 += np.float64(a[c] * b[c])
        c += 1
    return (e0 + e1) + (e2 + e3)


def _tile_rgb(x, clipped, rgb, tiles, ins, crop, colours, first, n_colour, q, ja, jz):
    """Tiles ``ja:jz`` of one tile row (``x``, ``clipped``: its p rows of sites): each colour's
    sites summed in site order, then their mean, the camera RGB (compiled with the kernel)."""
    for s in range(colours.size):
        xr, cr, dx, ch = x[s // q], clipped[s // q], s % q, colours[s]
        for j in range(ja, jz):
            v = xr[j * q + dx]
            rgb[j, ch] = v if first[s] else rgb[j, ch] + v
            tiles[j] = cr[j * q + dx] if s == 0 else tiles[j] | cr[j * q + dx]
    for ch in range(3):
        if n_colour[ch] != 1:
            for j in range(ja, jz):
                rgb[j, ch] = rgb[j, ch] / n_colour[ch]
    if crop:
        for j in range(ja, jz):
            if not ins[j]:
                rgb[j] = 0
                tiles[j] = 0


# The kernel works a row at a time, in chunks of CHUNK_COLUMNS columns, in passes whose
# temporaries stay in the cache (each pass a plain loop over the columns that the compiler
# vectorises): the frames' dark-subtracted values and unclipped flags; the prediction of the
# longest unclipped frame (a sample is near black when its *predicted* signal is, so the
# choice does not follow its own noise); the weighted sums, w = k q and w d / k = d q with
# q = 1 / (shot ref + read / k); the merged value; and, per tile row, the camera RGB.  Every
# value is float32 in the order of the formula, frame by frame in the input order, so the
# values depend on neither the threads nor the chunks.  ``thr`` is the clip level as the
# smallest value of the samples' comparison type at or above it (``v < thr`` exactly when the
# stored ``v`` is below the clip level); ``flat`` says a frame's black and clip levels are the
# same at every site.
def _merge_tiles(raws, n_frames, order, black, thr, flat, inv_k, k, floor, shot, read_over_k, lower, scale,
                 gains, has_gains, ins, has_ins, colours, n_colour, p, q, t0, t1, x, clipped, dark, rgb, tiles,
                 has_rgb, keep, crop):
    """Merge the tile rows ``t0:t1`` of the mosaic (compiled by :func:`_kernel`; see the comment above).

    Returns (counts (F, 2): unclipped and used sites of ``ins``; energy (F,): each frame's part of
    the merged signal over ``ins``, float64; gap sites of ``ins``; sites of ``ins``).
    """
    n_sites = p * q
    width = x.shape[1]
    w = width // q
    chunk = max(CHUNK_COLUMNS // q, 1) * q
    zero, one = np.float32(0.0), np.float32(1.0)
    f32 = np.float32
    first = np.zeros(n_sites, np.bool_)
    seen = np.zeros(3, np.bool_)
    for s in range(n_sites):
        first[s] = not seen[colours[s]]
        seen[colours[s]] = True
    # The masks are 0/1 bytes combined with & | ^: branch-free, so the loops vectorise.
    u8, one8 = np.uint8, np.uint8(1)
    d = np.empty((n_frames, chunk), f32)
    u = np.empty((n_frames, chunk), u8)
    ref = np.empty(chunk, f32)
    have = np.empty(chunk, u8)
    dk = np.empty(chunk, u8)
    allu = np.empty(chunk, u8)
    acc = np.empty(chunk, f32)
    wsum = np.empty(chunk, f32)
    qi = np.empty(chunk, f32)
    gain = np.ones(chunk, f32)
    inside = np.ones(chunk, u8)
    n_u = np.zeros(n_frames, np.int64)
    n_used = np.zeros(n_frames, np.int64)
    energy = np.zeros(n_frames, np.float64)
    n_gap = 0
    n_in = 0
    for t in range(t0, t1):
        # The tiles merged: all, or (``crop``) the span of the row's tiles inside.
        j0, j1 = 0, w
        if crop:
            j0, j1 = w, 0
            for j in range(w):
                if ins[t, j]:
                    j0, j1 = min(j0, j), j + 1
            j0 = min(j0, j1)
            if has_rgb:
                rgb[t, :j0] = zero
                rgb[t, j1:] = zero
                tiles[t, :j0] = 0
                tiles[t, j1:] = 0
        for cc in range(j0 * q, j1 * q, chunk):
            n = min(chunk, j1 * q - cc)
            if has_ins:
                for c in range(n):
                    inside[c] = ins[t, (cc + c) // q]
                    n_in += inside[c]
            else:
                n_in += n
            for dy in range(p):
                r = t * p + dy
                for i in range(n_frames):
                    row, di, ui = raws[i][r, cc:cc + n], d[i], u[i]
                    if flat[i]:
                        b, th = black[i, 0], thr[i, 0]
                        for c in range(n):
                            di[c] = f32(row[c]) - b
                            ui[c] = u8(row[c] < th)
                    else:
                        for dx in range(q):
                            b, th = black[i, dy * q + dx], thr[i, dy * q + dx]
                            for c in range(dx, n, q):
                                di[c] = f32(row[c]) - b
                                ui[c] = u8(row[c] < th)
                # Longest first: the first unclipped reading of a site is its prediction.
                ref[:n] = zero
                have[:n] = 0
                dk[:n] = 0
                allu[:n] = 1
                for m in range(n_frames - 1, -1, -1):
                    i = order[m]
                    ik, fl, di, ui = inv_k[i], floor[i], d[i], u[i]
                    for c in range(n):
                        new = ui[c] & (have[c] ^ one8)
                        pred = di[c] * ik
                        ref[c] = pred if new else ref[c]
                        dk[c] = (u8(pred <= fl) & new) | (dk[c] & (new ^ one8))
                        have[c] |= ui[c]
                        allu[c] &= ui[c]
                for c in range(n):
                    ref[c] = ref[c] if ref[c] > zero else zero
                acc[:n] = zero
                wsum[:n] = zero
                for f in range(n_frames):
                    fl, sh, rk, kf = floor[f], shot[f], read_over_k[f], k[f]
                    df, uf = d[f], u[f]
                    cu = 0
                    cused = 0
                    for c in range(n):
                        used = (u8(ref[c] > fl) | dk[c]) & uf[c]
                        qf = one / (ref[c] * sh + rk)
                        qf = qf if used else zero
                        dq = df[c] * qf
                        df[c] = dq
                        acc[c] += dq
                        wsum[c] += qf * kf
                        cu += uf[c] & inside[c]
                        cused += used & inside[c]
                    n_u[f] += cu
                    n_used[f] += cused
                if has_gains:
                    for dx in range(q):
                        for c in range(dx, n, q):
                            gain[c] = gains[dy * q + dx, t, (cc + c) // q]
                # Without ``keep`` the planes are one tile row's buffers (rows 0:p).
                rr = r if keep else dy
                xr, cr, kr = x[rr, cc:cc + n], clipped[rr, cc:cc + n], dark[rr, cc:cc + n]
                gap = 0
                for c in range(n):
                    # Sites no frame measured (wsum 0) divide by 1: their sum is 0 too.
                    ws = wsum[c] + one if wsum[c] <= zero else wsum[c]
                    xr[c] = acc[c] / ws
                    cr[c] = have[c] ^ one8
                    kr[c] = dk[c]
                    qi[c] = one / ws if inside[c] else zero
                    # Clipped in a longer frame, near black in every shorter one: a gap.
                    gap += (allu[c] ^ one8) & dk[c] & inside[c]
                n_gap += gap
                for dx in range(q):
                    sc, lo = scale[dy * q + dx], lower[dy * q + dx]
                    for c in range(dx, n, q):
                        # Clipped in every frame: the tightest lower bound, the largest clip
                        # level over k.
                        xv = xr[c] * sc
                        xv = xv if have[c] else xv + lo
                        xr[c] = xv * gain[c] if has_gains else xv
                for f in range(n_frames):
                    energy[f] += _sum_products(d[f], qi, n)
            if has_rgb:
                _tile_rgb(x[t * p:t * p + p] if keep else x, clipped[t * p:t * p + p] if keep else clipped,
                          rgb[t], tiles[t], ins[t] if crop else ins[0], crop, colours, first, n_colour, q,
                          cc // q, cc // q + n // q)
    counts = np.empty((n_frames, 2), np.int64)
    counts[:, 0] = n_u
    counts[:, 1] = n_used
    return counts, energy, n_gap, n_in * p


_KERNEL = []
_KERNEL_LOCK = threading.Lock()


def _kernel():
    """:func:`_merge_tiles` compiled by numba (imported here: only a bracket needs it).

    ``cache=True`` keeps the machine code next to this module (``__pycache__``): the first
    merge of each kind of bracket (frame count, sample type) compiles it once, later
    processes load it.  ``nogil``: the caller's threads merge bands of rows at once.
    """
    # Under a lock: two threads' first merges would both rebind the helpers below, and numba
    # refuses to jit a function that is already jitted.
    with _KERNEL_LOCK:
        if not _KERNEL:
            import numba

            jit = numba.njit(nogil=True, cache=True, fastmath=False, error_model="numpy")
            # The kernel's helpers are compiled first and stand in for the Python functions of
            # the same name (the kernel finds them among this module's globals when compiled).
            for name in ("_sum_products", "_tile_rgb"):
                globals()[name] = jit(globals()[name])
            _KERNEL.append(jit(_merge_tiles))
    return _KERNEL[0]


def merge_bracket(frames, *, inside=None, gains=None, scale=None, colours=None,
                  threads: int = 1, planes: bool = True, only_inside: bool = False) -> MergedBracket:
    """Merge a bracket per sample site with noise-optimal weights (module docstring).

    Parameters
    ----------
    frames
        :class:`BracketFrame` s of one scene, of equal mosaics and tiles.
    inside
        (h, w) plane-shaped mask of the sites the usage statistics count [bool]
        (None: all).
    gains
        Per plane, a falloff gain to multiply the merged radiance by (or None: 1), or
        one (planes, h, w) float32 array of them [1]; None: no gain.
    scale
        Per plane, a factor from DN per unit exposure to the caller's unit, applied
        in the same pass [unit per DN s⁻¹], or None (DN per unit exposure).
    colours
        Colour of each site (0 R, 1 G, 2 B) to make :attr:`MergedBracket.rgb`
        per tile in the same pass [1], or None.
    threads
        Threads to merge on [1] (the compiled kernel releases the GIL; a band of rows each).
    planes
        Keep the merged planes and their clipped and dark sites; False (with
        ``colours``) keeps only the RGB per tile, and the planes are empty tuples.
    only_inside
        Merge only the tiles of ``inside`` (each tile row's span of them; needs
        ``planes=False``): the RGB of the others is 0 and they are not clipped.

    Returns
    -------
    MergedBracket

    Raises
    ------
    ValueError
        No frames, frames whose mosaics differ, a non-positive exposure,
        neither planes nor colours, or ``only_inside`` without ``inside`` or with planes.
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
    scale = [1.0] * n_planes if scale is None else [float(v) for v in scale]
    n_frames = len(frames)
    f32 = np.float32
    # Per frame and site, the constants as the float32 passes use them (the clip level in
    # float64: a sample is compared as it is stored).
    black = np.array([fr.black for fr in frames], dtype=f32)
    clip = np.array([fr.clip for fr in frames], dtype=np.float64)
    flat = np.array([len(set(fr.black)) == 1 and len(set(fr.clip)) == 1 for fr in frames], dtype=np.uint8)
    dtype = ref.samples.dtype
    if dtype.kind in "ui" and dtype.itemsize <= 2 or dtype == np.float32:
        # Samples a float32 holds exactly: the smallest float32 at or above the clip level
        # makes `v < thr` the same test as `v < clip`, in float32.
        thr = clip.astype(f32)
        thr = np.where(thr < clip, np.nextafter(thr, f32(np.inf)), thr).astype(f32)
    else:
        thr = clip
    inv_k = np.array([1.0 / fr.exposure for fr in frames], dtype=f32)
    k = np.array([fr.exposure for fr in frames], dtype=f32)
    floor = np.array([fr.floor_dn / fr.exposure for fr in frames], dtype=f32)
    shot = np.array([fr.noise.shot_dn for fr in frames], dtype=f32)
    read_over_k = np.array([fr.noise.read_var_dn2 / fr.exposure for fr in frames], dtype=f32)
    lower = np.array([max((fr.clip[s] - fr.black[s]) / fr.exposure for fr in frames) * scale[s]
                      for s in range(n_planes)], dtype=f32)
    order = np.array(sorted(range(n_frames), key=lambda i: frames[i].exposure), dtype=np.int64)
    samples = [fr.samples for fr in frames]
    if len({a.flags.c_contiguous for a in samples}) > 1:
        samples = [np.ascontiguousarray(a) for a in samples]
    if len({a.flags.writeable for a in samples}) > 1:
        # numba types a read-only array apart from a writable one, and a tuple of both cannot
        # be indexed at run time: read-only views of them all (the kernel only reads them).
        samples = [a.view() for a in samples]
        for a in samples:
            a.flags.writeable = False
    # The frames as one tuple of a power-of-two length (padded with the first): a compiled
    # kernel serves brackets of 3 and 4 frames alike.
    raws = tuple(samples) + (samples[0],) * ((1 << (n_frames - 1).bit_length()) - n_frames)
    if gains is None:
        gain_planes, has_gains = np.ones((n_planes, 1, 1), dtype=f32), False
    elif isinstance(gains, np.ndarray) and gains.shape == (n_planes,) + plane_shape:
        gain_planes, has_gains = np.ascontiguousarray(gains, dtype=f32), True
    else:
        gain_planes, has_gains = np.empty((n_planes,) + plane_shape, dtype=f32), True
        for s, g in enumerate(gains):
            gain_planes[s] = 1.0 if g is None else g
    ins = np.ones((1, 1), dtype=np.uint8) if inside is None else np.ascontiguousarray(inside).view(np.uint8)
    has_rgb = colours is not None
    if has_rgb:
        colours = np.asarray(colours, dtype=np.int64)
        n_colour = np.bincount(colours, minlength=3)
        if colours.size != n_planes or n_colour.size > 3 or not (n_colour > 0).all():
            raise ValueError(f"the planes' colours {tuple(colours.tolist())} do not cover R, G and B")
    else:
        colours, n_colour = np.zeros(n_planes, dtype=np.int64), np.ones(3)
    if not (planes or has_rgb):
        raise ValueError("a merge keeps its planes, or their colours per tile, or both")
    if only_inside and (inside is None or planes):
        raise ValueError("only_inside merges the tiles of inside, without planes")
    rgb = np.empty(plane_shape + (3,) if has_rgb else (1, 1, 3), dtype=f32)
    tiles = np.empty(plane_shape if has_rgb else (1, 1), dtype=bool)
    kernel = _kernel()
    n = max(1, min(int(threads), plane_shape[0]))
    # Each thread a contiguous band of tile rows: its rows stay in its own core's cache.
    cuts = [plane_shape[0] * i // n for i in range(n + 1)]
    # The planes, or (without ``planes``) one tile row's buffers for each thread.
    out = [(np.empty((H if planes else p, W), dtype=f32), np.empty((H if planes else p, W), dtype=bool),
            np.empty((H if planes else p, W), dtype=bool)) for _ in range(1 if planes else n)]
    constants = (order, black, thr, flat, inv_k, k, floor, shot, read_over_k, lower, np.asarray(scale, dtype=f32),
                 gain_planes, has_gains, ins, inside is not None, colours, n_colour.astype(f32), p, q)

    def band(i):
        x, clipped, dark = out[0 if planes else i]
        return kernel(raws, n_frames, *constants, cuts[i], cuts[i + 1], x, clipped.view(np.uint8),
                      dark.view(np.uint8), rgb, tiles.view(np.uint8), has_rgb, planes, only_inside)

    parts = parallel(*[(lambda i=i: band(i)) for i in range(n)])
    counts = sum(c for c, _, _, _ in parts)
    energy = sum(e for _, e, _, _ in parts)
    gaps = sum(g for _, _, g, _ in parts)
    n_inside = max(sum(m for _, _, _, m in parts), 1)
    total = float(energy.sum()) or 1.0
    usage = tuple(FrameUsage(float((n_inside - n_u) / n_inside), float((n_u - n_used) / n_inside),
                             float(n_used / n_inside), float(e / total))
                  for (n_u, n_used), e in zip(counts.tolist(), energy.tolist()))
    x, clipped, dark = out[0] if planes else ((), (), ())
    return MergedBracket(_planes(x, ref.tile) if planes else (), _planes(clipped, ref.tile) if planes else (),
                         _planes(dark, ref.tile) if planes else (), usage, gaps / n_inside,
                         rgb if has_rgb else None, tiles if has_rgb else None)
