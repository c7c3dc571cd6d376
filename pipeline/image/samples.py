"""Samples: camera (or file) RGB on the sample grid, with the masks of what is rejected.

A *sample* is the unit every later stage works on: one CFA repeat tile of a
RAW file (2×2 for Bayer: R, the mean of the two G, B; 6×6 for X-Trans), or
one pixel of an RGB image.  Because Y is a linear function of camera RGB, the
mean of Y over a region equals Y of the mean RGB, so no demosaic is needed
for a region statistic.  Luminance is the Y row of the camera's own
camera→XYZ matrix: the green channel, or an RGB average, weighs the bluer sky
and the yellower sun differently from the eye and gives a wrong ratio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sunshade.image.blocks import raw_rejection, site_block_sums_rows

__all__ = [
    "Samples",
    "samples",
    "cell_samples",
]


@dataclass
class Samples:
    """A rectangle of the sample grid with its rejection masks.

    Attributes
    ----------
    rgb
        (h, w, 3) float32 camera RGB: black-subtracted DN for RAW (negative
        values kept: clipping them at zero would bias a dark shadow's mean),
        linear values for RGB images.
    clipped
        (h, w) bool: a site/channel at or above the clipping level.
    floor
        (h, w) bool: a site at the ADC floor (raw value 0 with a black level
        above 0; an 8-bit 0) — excluded.
    at_floor
        (h, w) bool: a site at raw 0 in a file whose black level is 0, where
        the floor cannot be told from signal: counted, kept, warned about.
    nonfinite
        (h, w) bool: NaN or infinite values.
    negative
        (h, w) bool: a negative luminance in a float file (EXR, float TIFF): no
        radiance is negative, so the file was processed or damaged; excluded
        and counted, like non-finite values.  None: there are none.
    origin
        (x, y) of the rectangle's top-left corner [px of the file].
    unit
        Side of a sample [px] (of a cell, for :func:`cell_samples`).
    per_cell
        Samples per entry: 1, or the cell's scale² for :func:`cell_samples`.
    clipped_count, at_floor_count
        For cells: (h, w) number of clipped / at-floor samples in each cell (the
        fractions the clipping and floor rules judge are fractions of samples,
        not of cells); None for samples (the masks are the counts).
    gain
        (h, w, 3) float32 lens-falloff gain applied to each sample's R, G, B
        (the image's :attr:`~sunshade.io.decode.Image.falloff`), or None when
        none was: ``rgb / gain`` is the uncorrected value.
    """

    rgb: np.ndarray
    clipped: np.ndarray
    floor: np.ndarray
    at_floor: np.ndarray
    nonfinite: np.ndarray
    origin: tuple[int, int]
    unit: int
    per_cell: int = 1
    clipped_count: np.ndarray | None = None
    at_floor_count: np.ndarray | None = None
    gain: np.ndarray | None = None
    negative: np.ndarray | None = None

    @property
    def unmeasurable(self) -> np.ndarray:
        """(h, w) bool: the samples rejected for another reason than clipping (floor, non-finite, negative)."""
        bad = self.floor | self.nonfinite
        return bad if self.negative is None else bad | self.negative

    @property
    def rejected(self) -> np.ndarray:
        """(h, w) bool: the samples no statistic uses (clipped, floor, non-finite, negative)."""
        return self.clipped | self.unmeasurable

    def count(self, which: str, mask: np.ndarray) -> int:
        """Samples that are ``which`` ("clipped" or "at_floor") under ``mask``."""
        c = getattr(self, f"{which}_count")
        if c is None:
            return int(np.count_nonzero(getattr(self, which) & mask))
        return int(c[mask].sum())

    @property
    def shape(self) -> tuple[int, int]:
        return self.rgb.shape[:2]


def samples(image, rect: tuple[int, int, int, int] | None = None, *,
            clip_threshold: float = 0.98) -> Samples:
    """Camera RGB on the sample grid for a rectangle of an image.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image`.
    rect
        (x, y, w, h) [px], already aligned to the CFA tile (see
        :func:`sunshade.image.regions.align_roi`); None for the whole frame.
    clip_threshold
        A raw value at or above ``black + clip_threshold · (white − black)``
        counts as clipped [1]; for integer RGB files, a value at or above
        ``clip_threshold`` of full scale.

    Returns
    -------
    Samples
        Only the rectangle's pixels are read.
    """
    u = image.unit
    if rect is None:
        rect = (0, 0, (image.width // u) * u, (image.height // u) * u)
    x0, y0, w, h = rect
    if image.kind == "raw":
        return _raw_samples(image, x0, y0, w, h, clip_threshold)
    rgb = image.rgb[y0:y0 + h, x0:x0 + w]
    nonfinite = ~np.isfinite(rgb).all(axis=2)
    at_floor = np.zeros(rgb.shape[:2], dtype=bool)
    floor_level = getattr(image, "floor_level", None)
    negative = None
    if image.clip_level is not None:
        clipped = (rgb >= clip_threshold * np.asarray(image.clip_level, dtype=np.float32)).any(axis=2)
        if floor_level is None:
            floor = (rgb <= 0).any(axis=2) & ~nonfinite
        else:
            # Black-subtracted camera RGB (LinearRaw DNG): a stored 0 is the ADC floor when the
            # black level is above 0, and cannot be told from signal when it is 0 (as for CFA data).
            level = np.asarray(floor_level, dtype=np.float32)
            zero = rgb <= level + np.float32(0.5)
            floor = (zero & (level < 0)).any(axis=2)
            at_floor = (zero & (level >= 0)).any(axis=2)
    else:
        clipped = np.zeros(rgb.shape[:2], dtype=bool)
        floor = np.zeros(rgb.shape[:2], dtype=bool)
        if rgb.size and np.nanmin(np.where(nonfinite[..., None], 0.0, rgb)) < 0:
            # One channel below 0 can be an out-of-gamut colour with a true, positive
            # luminance; a negative luminance is no radiance at all.
            with np.errstate(invalid="ignore", over="ignore"):
                y = rgb @ np.asarray(image.camera_to_xyz[1], dtype=np.float32)
            negative = (y < 0) & ~nonfinite
    gain = None
    fld = getattr(image, "falloff", None)
    if fld is not None:
        rows, cols = np.arange(y0, y0 + h), np.arange(x0, x0 + w)
        gain = np.stack([fld.gain(rows, cols, plane=c, colour=c) for c in range(3)], axis=2).astype(np.float32)
        rgb = rgb * gain  # saturation was judged above, on the stored values
    return Samples(rgb=rgb, clipped=clipped, floor=floor, at_floor=at_floor, nonfinite=nonfinite,
                   origin=(x0, y0), unit=1, gain=gain, negative=negative)


def _raw_samples(image, x0, y0, w, h, clip_threshold) -> Samples:
    p = image.unit
    sub = image.mosaic[y0:y0 + h, x0:x0 + w]
    hs, ws = h // p, w // p

    rgb = np.empty((hs, ws, 3), dtype=np.float32)
    # Rejection masks from integer comparisons, and none at all when the region's
    # min/max show that nothing is clipped or at 0.
    rej = raw_rejection(image, sub[:hs * p, :ws * p], clip_threshold)
    if rej is None:
        clipped = np.zeros((hs, ws), dtype=bool)
        floor = np.zeros((hs, ws), dtype=bool)
        at_floor = np.zeros((hs, ws), dtype=bool)
    else:
        clipped, floor, at_floor = rej
    pattern = image.pattern
    counts = np.bincount(pattern.ravel(), minlength=3)
    # Each colour is accumulated in a contiguous float32 plane, in the same order and
    # with the same float32 roundings as an in-place sum into the interleaved array,
    # and written into it once.
    plane = np.empty((hs, ws), dtype=np.float32)
    term = np.empty((hs, ws), dtype=np.float32)
    fld = getattr(image, "falloff", None)
    gain = None if fld is None else np.zeros((hs, ws, 3), dtype=np.float32)
    for c in range(3):
        first = True
        for i in range(p):
            for j in range(p):
                if int(pattern[i, j]) != c:
                    continue
                site = sub[i::p, j::p][:hs, :ws]
                out = plane if first else term
                np.subtract(site, np.float32(image.black[i, j]), out=out, dtype=np.float32)
                if fld is not None:
                    rows, cols = y0 + i + p * np.arange(hs), x0 + j + p * np.arange(ws)
                    # The gain is reported too: evaluated once, and handed to corrected().
                    g = fld.gain(rows, cols, colour=c)
                    fld.corrected(out, float(image.black[i, j]), rows, cols, gain=g, out=out, colour=c)
                    gain[..., c] += (g / counts[c]).astype(np.float32)
                out *= np.float32(1.0 / counts[c])
                if not first:
                    plane += term
                first = False
        rgb[..., c] = plane
    return Samples(rgb=rgb, clipped=clipped, floor=floor, at_floor=at_floor,
                   nonfinite=np.zeros((hs, ws), dtype=bool), origin=(x0, y0), unit=p, gain=gain)


def cell_samples(image, cell: int, *, clip_threshold: float = 0.98) -> Samples:
    """Mean camera RGB over square cells of ``cell`` × ``cell`` samples of the whole frame.

    The automatic regions of a large frame work on this grid: a cell's mean is
    the exact mean of its samples (linear statistics), and for RAW it comes from
    integer per-site block sums of the mosaic, so the frame is read once and no
    per-sample float plane is made (that plane alone costs more than LibRaw's
    unpacking at 24 MP).  Rows and columns beyond the last whole cell are left out.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image`.
    cell
        Side of a cell [samples]; 1 returns :func:`samples` of the whole frame.
    clip_threshold
        See :func:`samples` [1].

    Returns
    -------
    Samples
        (h // cell, w // cell) cells with ``unit = image.unit * cell`` [px]; a
        cell is flagged clipped / floor / nonfinite when any of its samples
        is, and such a cell is never measured; ``at_floor`` cells are kept.
        ``clipped_count`` and ``at_floor_count`` give the samples per cell.
    """
    cell = int(cell)
    if cell < 1:
        raise ValueError(f"cell side must be an integer >= 1 sample, got {cell}")
    if cell == 1:
        return samples(image, None, clip_threshold=clip_threshold)
    u = image.unit
    hs, ws = image.height // u, image.width // u
    hc, wc = hs // cell, ws // cell
    if image.kind != "raw":
        s = samples(image, (0, 0, wc * cell, hc * cell), clip_threshold=clip_threshold)
        rgb = s.rgb.reshape(hc, cell, wc, cell, 3)
        mean = rgb.sum(axis=(1, 3), dtype=np.float64) / (cell * cell)

        flags = _cell_flags((s.clipped, s.floor, s.at_floor), cell)
        gain = None
        if s.gain is not None:
            gain = (s.gain.reshape(hc, cell, wc, cell, 3).mean(axis=(1, 3), dtype=np.float64)
                    .astype(np.float32))
        return Samples(rgb=mean.astype(np.float32), **flags,
                       nonfinite=_cell_any(s.nonfinite, cell) | ~np.isfinite(mean).all(axis=2),
                       origin=(0, 0), unit=u * cell, per_cell=cell * cell, gain=gain,
                       negative=None if s.negative is None else _cell_any(s.negative, cell))

    sub = image.mosaic[:hc * cell * u, :wc * cell * u]
    pattern = image.pattern
    counts = np.bincount(pattern.ravel(), minlength=3)
    n = cell * cell
    # Mean of each colour's sites less black, as one (sites x 3) product per
    # chunk of exact integer sums, while the chunk is in cache.
    coef = np.zeros((u * u, 3))
    offset = np.zeros(3)
    for i in range(u):
        for j in range(u):
            c = int(pattern[i, j])
            coef[i * u + j, c] = 1.0 / (counts[c] * n)
            offset[c] -= float(image.black[i, j]) / counts[c]
    rgb = np.empty((hc, wc, 3), dtype=np.float32)
    fld = getattr(image, "falloff", None)
    site_gain = gain = None
    if fld is not None:
        site_gain, gain = _cell_gains(image, fld, cell, hc, wc, coef)
        dark = np.array([float(image.black[i, j]) * n for i in range(u) for j in range(u)])

    def colours(r0, r1, sums):
        flat = sums.transpose(0, 2, 1, 3).reshape((r1 - r0) * wc, u * u)
        if site_gain is None:
            rgb[r0:r1] = (flat @ coef + offset).reshape(r1 - r0, wc, 3)
            return
        # Each site's sum less its black, times the site's gain over the cell.
        shape = ((r1 - r0) * wc, u * u)
        if fld.on_stored:
            g, g1 = (x[r0:r1].reshape(shape) for x in site_gain)
            corrected = g * (g1 * (flat - dark) + (g1 - 1.0) * dark)
        else:
            corrected = (flat - dark) * site_gain[r0:r1].reshape(shape)
        rgb[r0:r1] = (corrected @ coef).reshape(r1 - r0, wc, 3)

    extrema: list = []
    site_block_sums_rows(sub, u, cell, each=colours, extrema=extrema)
    hi_lo = (max(e[0] for e in extrema), min(e[1] for e in extrema))
    rej = raw_rejection(image, sub, clip_threshold, hi_lo=hi_lo)
    if rej is None:
        none = np.zeros((hc, wc), dtype=bool)
        zero = np.zeros((hc, wc), dtype=np.int32)
        flags = dict(clipped=none, floor=none, at_floor=none, clipped_count=zero, at_floor_count=zero)
    else:
        flags = _cell_flags(rej, cell)
    return Samples(rgb=rgb, **flags, nonfinite=np.zeros((hc, wc), dtype=bool), origin=(0, 0),
                   unit=u * cell, per_cell=cell * cell, gain=gain)


def _cell_gains(image, fld, cell: int, hc: int, wc: int, coef: np.ndarray):
    """Per-cell gain of each CFA site, and the per-colour mean the Samples report.

    A bilinear map's mean over a cell's sites (a rectangular grid of them) is
    its value at their centroid, so each site's gain is evaluated once per
    cell, there.  A map whose pitch does not divide the CFA tile touches only
    some of a site's pixels: its gain is then averaged over every site pixel.

    Returns
    -------
    site_gain
        (hc, wc, u*u) float64 gains, or for a field with gains on the stored
        values (OpcodeList1) the pair (others, stored).
    gain
        (hc, wc, 3) float32 mean gain of each colour's sites.
    """
    u = image.unit
    pattern = image.pattern
    shift = u * (cell - 1) / 2.0

    def one(stored):
        out = np.empty((hc, wc, u * u))
        for i in range(u):
            for j in range(u):
                c = int(pattern[i, j])
                if fld.pitches_divide(u):
                    rows = i + u * cell * np.arange(hc)
                    cols = j + u * cell * np.arange(wc)
                    g = fld.gain(rows, cols, colour=c, shift=(shift, shift), stored=stored)
                else:
                    g = fld.gain(i + u * np.arange(hc * cell), j + u * np.arange(wc * cell), colour=c,
                                 stored=stored).reshape(hc, cell, wc, cell).mean(axis=(1, 3))
                out[..., i * u + j] = g
        return out

    site_gain = one(None) if not fld.on_stored else (one(False), one(True))
    total = site_gain if not fld.on_stored else site_gain[0] * site_gain[1]
    weights = (coef > 0) / np.maximum((coef > 0).sum(axis=0), 1)
    return site_gain, (total @ weights).astype(np.float32)


def _cell_count(mask: np.ndarray, cell: int) -> np.ndarray:
    """(h // cell, w // cell) int32 True samples of each whole cell of ``mask``.

    Clipped and floor samples are few: those of a sparse mask are found and
    counted per cell (a pass that reads the mask once), which is many times
    faster than numpy's reduction over a reshape's two strided axes; a dense
    mask is summed as ``cell``² strided slices.
    """
    h, w = mask.shape[0] // cell, mask.shape[1] // cell
    m = mask[:h * cell, :w * cell]
    n = int(np.count_nonzero(m))
    if n == 0:
        return np.zeros((h, w), dtype=np.int32)
    if n <= m.size // 16:
        k = np.flatnonzero(m)  # on the cropped view: its own row-major index
        r, c = np.divmod(k, w * cell)
        return np.bincount((r // cell) * w + c // cell, minlength=h * w).reshape(h, w).astype(np.int32)
    out = np.zeros((h, w), dtype=np.int32)
    for i in range(cell):
        for j in range(cell):
            out += m[i::cell, j::cell]
    return out


def _cell_any(mask: np.ndarray, cell: int) -> np.ndarray:
    return _cell_count(mask, cell) > 0


def _cell_flags(masks, cell: int) -> dict:
    """Per-cell flags (any sample) and, for clipped and at-floor, sample counts, from the
    per-sample (clipped, floor, at_floor) masks."""
    clipped, floor, at_floor = masks
    n_clip, n_zero = _cell_count(clipped, cell), _cell_count(at_floor, cell)
    return dict(clipped=n_clip > 0, floor=_cell_any(floor, cell), at_floor=n_zero > 0,
                clipped_count=n_clip, at_floor_count=n_zero)
