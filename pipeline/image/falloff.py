"""Lens falloff (vignetting): a gain per pixel, as a function of where it sits on the sensor.

A lens passes less light to the corners of the frame than to its centre; a
lit region at the centre and a shadow near a corner then read as if the
shadow were darker than it is, and k (hence Ω) comes out high.  The
correction is a multiplicative gain on the black-subtracted linear values,
one per pixel (per CFA site, per colour plane), from one of:

* the DNG's own **GainMap** opcodes (ID 9; what phones and GoPros write in
  OpcodeList2): :class:`GainMap`, evaluated exactly as the DNG SDK's
  ``dng_gain_map_interpolator`` does (pixel centres, coordinates relative to
  the image the list acts on, bilinear, clamped to the map's edges);
* a **flat-field** frame (:func:`flat_gain_maps`): the normalised response of
  each CFA site (or colour plane) to a uniform field, averaged over blocks
  and turned into the same kind of map;
* a **radial** model (:class:`RadialGain`): lensfun's ``pa`` vignetting model
  ``1/(1 + k1 r² + k2 r⁴ + k3 r⁶)`` or the DNG FixVignetteRadial opcode's
  ``1 + k0 r² + … + k4 r¹⁰``.

:class:`GainField` combines them for one frame and maps the frame's
(visible, sensor) pixel coordinates to the coordinates of each stage.
Region means stay sums over the CFA sites: :func:`sunshade.image.regions.measure`
multiplies each site by its gain, and :func:`sunshade.image.samples.cell_samples`
applies each cell's gain (the mean of a bilinear function over a cell's
sites is its value at their centroid).  Saturation is judged on the raw
values, before any gain.

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.7.1.0 (2023), ch. 7: GainMap,
   FixVignetteRadial; DNG SDK 1.7.1 ``dng_gain_map.cpp``, ``dng_lens_correction.cpp``.
.. [2] lensfun 0.3.4, ``mod-color.cpp`` (the ``pa`` model, r = 1 at half the diagonal).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade.concurrency import parallel as _parallel
from sunshade.concurrency import threads as _threads
from sunshade.errors import RegionError
from sunshade.image.blocks import raw_rejection, site_block_sums_rows

__all__ = [
    "GainMap",
    "RadialGain",
    "GainComponent",
    "GainField",
    "TYPICAL_FALLOFF_K",
    "typical_relative_illumination",
    "rect_radius",
    "mask_radius",
    "mean_gain",
    "flat_gain_maps",
    "FLAT_MAX_CLIPPED_FRACTION",
    "FLAT_MIN_LEVEL",
    "flat_field",
]


#: Values per band of rows in :meth:`GainField.corrected_block_sums`: half a MB of float64, so
#: every step of a band reads it from cache.
_BAND_VALUES = 1 << 16

#: :meth:`GainField.corrected_block_sums` splits a plane's rows of blocks across two threads from
#: this many values on [values]: a 4 MP Bayer frame's site plane, whose sums cost some 3 ms (a
#: 12 MP frame's, 3 M values: 7-10 ms on one thread), against a thread's start and join of ~0.5 ms.
_TWO_THREAD_MIN_VALUES = 1_000_000


def _axis(rel, origin: float, spacing: float, n: int):
    """Index pair and fraction along one map axis, clamped to the map (edge replication)."""
    f = np.clip((rel - origin) / spacing, 0.0, n - 1)
    i0 = np.minimum(np.floor(f).astype(np.int64), max(n - 2, 0))
    return i0, np.minimum(i0 + 1, n - 1), f - i0


@dataclass(frozen=True, eq=False)
class GainMap:
    """One DNG GainMap opcode (or a flat field written as one).

    Attributes
    ----------
    top, left, bottom, right
        The area the map acts on, in the coordinates of the image the list
        acts on [px]; an empty area (bottom <= top or right <= left) is the whole image.
    plane, planes
        First plane and number of planes it acts on.
    row_pitch, col_pitch
        Every ``row_pitch``-th row / ``col_pitch``-th column from top/left is
        touched [px] (2 and 2 with a (0|1, 0|1) origin select one Bayer site).
    points_v, points_h
        Map points down and across.
    spacing_v, spacing_h, origin_v, origin_h
        Map spacing and origin, relative to the image height/width [1].
    gains
        (points_v, points_h, map_planes) gains [1].
    """

    top: int
    left: int
    bottom: int
    right: int
    plane: int
    planes: int
    row_pitch: int
    col_pitch: int
    points_v: int
    points_h: int
    spacing_v: float
    spacing_h: float
    origin_v: float
    origin_h: float
    gains: np.ndarray = field(repr=False)

    @property
    def map_planes(self) -> int:
        return int(self.gains.shape[2])

    def acts_on(self, plane: int) -> bool:
        """Whether plane ``plane`` of the image is one this map touches."""
        return self.plane <= plane < self.plane + self.planes

    def touched(self, idx: np.ndarray, start: int, stop: int, pitch: int, size: int) -> np.ndarray:
        """Which of the stage coordinates ``idx`` [px] this map touches along one axis."""
        if self.bottom <= self.top or self.right <= self.left:
            return np.ones(idx.shape, dtype=bool)
        lo, hi = max(start, 0), min(stop, size)
        return (idx >= lo) & (idx < hi) & ((idx - start) % pitch == 0)

    def row_weights(self, rows, height: int):
        """Bilinear weights of the map's rows at pixel centres ``rows`` [px] of a stage ``height`` px high.

        Returns
        -------
        (i0, i1, f)
            Map rows and the weight ``f`` of ``i1`` (``1 - f`` of ``i0``) for each row [1].
        """
        rel = (np.asarray(rows, dtype=np.float64) + 0.5) / height
        return _axis(rel, self.origin_v, self.spacing_v, self.points_v)

    def column_gains(self, cols, width: int, plane: int) -> np.ndarray:
        """The map's rows interpolated to pixel centres ``cols`` [px] of a stage ``width`` px wide.

        Returns
        -------
        numpy.ndarray
            (points_v, len(cols)) float64 [1]: the gain at (map row a, column j)
            is ``out[a, j]``; :meth:`gain` blends two of its rows.
        """
        g = self.gains[:, :, min(int(plane), self.map_planes - 1)]
        c0, c1, fc = _axis((np.asarray(cols, dtype=np.float64) + 0.5) / width, self.origin_h,
                           self.spacing_h, self.points_h)
        return g[:, c0] * (1 - fc) + g[:, c1] * fc

    def gain(self, rows, cols, shape, plane: int) -> np.ndarray:
        """Gain at pixel centres ``rows`` x ``cols`` (stage coordinates, float allowed) [1].

        Parameters
        ----------
        rows, cols
            1-D stage coordinates [px]; the gain is evaluated at (row + 0.5, col + 0.5).
        shape
            (height, width) of the stage image [px].
        plane
            Image plane (the map plane is ``min(plane, map_planes - 1)``).

        Returns
        -------
        numpy.ndarray
            (len(rows), len(cols)) float64, bilinear between map points and
            constant beyond them.
        """
        h, w = shape
        gc = self.column_gains(cols, w, plane)
        r0, r1, fr = self.row_weights(rows, h)
        cut = np.flatnonzero((np.diff(r0) != 0) | (np.diff(r1) != 0)) + 1
        if cut.size > 64 or fr.size == 0:  # rows in no order: gather the map rows
            out = gc[r0]
            out *= (1 - fr)[:, None]
            other = gc[r1]
            other *= fr[:, None]
            out += other
            return out
        # Rows between two map rows (sorted rows: a few dozen runs) broadcast those two map rows,
        # the same products as gathering them, without the copies.
        out = np.empty((fr.size, gc.shape[1]))
        for a, b in zip(np.r_[0, cut], np.r_[cut, fr.size]):
            np.multiply(gc[r0[a]], (1 - fr[a:b])[:, None], out=out[a:b])
            out[a:b] += gc[r1[a]] * fr[a:b, None]
        return out

    def range(self) -> tuple[float, float]:
        """(smallest, largest) gain of the map [1]."""
        return float(self.gains.min()), float(self.gains.max())


@dataclass(frozen=True)
class RadialGain:
    """A radial gain about the frame centre.

    ``kind="lensfun"``: ``1 / (1 + k1 r² + k2 r⁴ + k3 r⁶)`` with r = 1 at half
    the diagonal of the lens's calibration frame (``r_scale`` = lens crop /
    camera crop); ``kind="dng"``: FixVignetteRadial ``1 + k0 r² + … + k4 r¹⁰``
    with r = 1 at the corner farthest from the centre (``centre`` relative
    to the frame, (0.5, 0.5) the middle).

    Attributes
    ----------
    kind
        "lensfun" or "dng".
    terms
        The model's coefficients [1].
    centre
        (relative x, relative y) of the optical centre [1].
    r_scale
        Multiplier of the normalised radius [1].
    """

    kind: str
    terms: tuple[float, ...]
    centre: tuple[float, float] = (0.5, 0.5)
    r_scale: float = 1.0

    def gain(self, rows, cols, shape, plane: int = 0) -> np.ndarray:
        """Gain at ``rows`` x ``cols`` (stage coordinates, pixel centres) [1]; see :meth:`GainMap.gain`."""
        h, w = shape
        y = np.asarray(rows, dtype=np.float64)[:, None]
        x = np.asarray(cols, dtype=np.float64)[None, :]
        if self.kind == "lensfun":
            # lensfun's modifier: pixel centres of a (W-1) x (H-1) span, r = 1 at half its diagonal.
            cx, cy = (w - 1) * self.centre[0], (h - 1) * self.centre[1]
            half_diagonal2 = ((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2
            r2 = ((x - cx) ** 2 + (y - cy) ** 2) / half_diagonal2 * self.r_scale ** 2
            k1, k2, k3 = (tuple(self.terms) + (0.0, 0.0, 0.0))[:3]
            return 1.0 / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3)))
        cx, cy = self.centre[0] * w, self.centre[1] * h
        rmax2 = max(cx, w - cx) ** 2 + max(cy, h - cy) ** 2
        r2 = ((x + 0.5 - cx) ** 2 + (y + 0.5 - cy) ** 2) / rmax2 * self.r_scale ** 2
        out = np.zeros(r2.shape, dtype=np.float64)
        for k in reversed(tuple(self.terms)[:5]):
            out = (out + k) * r2
        return 1.0 + out

    def acts_on(self, plane: int) -> bool:
        return True


@dataclass(frozen=True)
class GainComponent:
    """One gain of a :class:`GainField`, with the stage it acts in.

    Attributes
    ----------
    gain
        A :class:`GainMap` or :class:`RadialGain`.
    offset
        (rows, columns) to add to a visible-frame coordinate to get this
        stage's coordinate [px] (LibRaw's margins less the ActiveArea origin
        for OpcodeList2; the margins for OpcodeList1).
    shape
        (height, width) of the stage image [px].
    by_colour
        The planes are colours (OpcodeList3 acts after demosaic): a CFA
        site takes the plane of its colour; otherwise a CFA frame is plane 0.
    on_stored
        The gain multiplies the stored value, black level included
        (OpcodeList1): dark' = g·(v − b) + (g − 1)·b.
    """

    gain: GainMap | RadialGain
    offset: tuple[int, int] = (0, 0)
    shape: tuple[int, int] = (1, 1)
    by_colour: bool = False
    on_stored: bool = False


@dataclass(frozen=True)
class GainField:
    """The falloff correction of one frame.

    Attributes
    ----------
    source
        "gainmap" (the DNG's opcodes), "flat" (a flat-field frame) or "lensfun".
    components
        The gains whose product is applied.
    description
        What was applied, for the report [text].
    cfa
        The frame is a CFA mosaic (plane 0 for OpcodeList1/2, the site's
        colour for OpcodeList3) rather than an RGB image (plane = channel).
    """

    source: str
    components: tuple[GainComponent, ...]
    description: str = ""
    cfa: bool = True

    def gain(self, rows, cols, *, plane: int = 0, colour: int = 0, shift=(0.0, 0.0),
             stored: bool | None = None) -> np.ndarray:
        """Gain of the pixels ``rows`` x ``cols`` of the visible frame [1].

        Parameters
        ----------
        rows, cols
            1-D integer visible-frame coordinates [px]: they decide which maps
            touch the pixels (area, pitch).
        plane
            Image plane: 0 for a CFA frame, the channel of an RGB image.
        colour
            Colour of the pixels (0 R, 1 G, 2 B), for maps that act after demosaic.
        shift
            (rows, columns) added to the coordinates where the gain is
            evaluated [px] (a cell's centroid).
        stored
            None: every component; True: only those on the stored values
            (OpcodeList1); False: only the others.

        Returns
        -------
        numpy.ndarray
            (len(rows), len(cols)) float64.
        """
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        out = None  # all ones, until a gain touches the pixels
        for comp in self.components:
            if stored is not None and comp.on_stored != stored:
                continue
            p = self._plane(comp, plane, colour)
            if not comp.gain.acts_on(p):
                continue
            sr, sc = rows + comp.offset[0], cols + comp.offset[1]
            if isinstance(comp.gain, GainMap):
                # Evaluated only where the map's area and pitch touch: a phone's or GoPro's four
                # per-site maps each touch one site in four, and the rest would be thrown away.
                m = comp.gain
                tr = m.touched(sr, m.top, m.bottom, m.row_pitch, comp.shape[0])
                tc = m.touched(sc, m.left, m.right, m.col_pitch, comp.shape[1])
                if not (tr.any() and tc.any()):
                    continue
                g = m.gain(sr[tr] + shift[0], sc[tc] + shift[1], comp.shape, p)
                if tr.all() and tc.all():
                    out = g if out is None else out * g
                else:
                    out = np.ones((rows.size, cols.size)) if out is None else out
                    out[np.ix_(tr, tc)] *= g
                continue
            g = comp.gain.gain(sr + shift[0], sc + shift[1], comp.shape, p)
            out = g if out is None else out * g
        return np.ones((rows.size, cols.size)) if out is None else out

    def corrected(self, dark, black: float, rows, cols, *, gain: np.ndarray | None = None,
                  out: np.ndarray | None = None, **where) -> np.ndarray:
        """Black-subtracted values ``dark`` of the pixels ``rows`` x ``cols``, corrected [DN].

        ``dark`` may be a sum over ``n`` pixels with ``black`` then ``n`` times
        the black level; ``where`` are :meth:`gain`'s keywords.  The
        correction is ``g · dark``; a gain on the stored values (OpcodeList1)
        scales the black level too: ``g₂ · (g₁ · dark + (g₁ − 1) · black)``.

        Parameters
        ----------
        gain
            :meth:`gain` of these pixels with ``where`` (every component),
            when the caller has it already (e.g. to report it): not evaluated
            again.  A field with gains on the stored values evaluates its two
            parts itself.
        out
            Where to write the result, cast to its dtype as numpy's ``out``
            is (``dark`` itself may be given) [DN].
        """
        if not self.on_stored:
            g = self.gain(rows, cols, **where) if gain is None else gain
            return np.multiply(dark, g, out=out, casting="same_kind")
        g1 = self.gain(rows, cols, stored=True, **where)
        return np.multiply(self.gain(rows, cols, stored=False, **where), g1 * dark + (g1 - 1.0) * black,
                           out=out, casting="same_kind")

    def _plane(self, comp: GainComponent, plane: int, colour: int) -> int:
        """The stage plane a component sees for image plane ``plane`` / site colour ``colour``."""
        return colour if (comp.by_colour and self.cfa) else (plane if not self.cfa or comp.by_colour else 0)

    def corrected_block_sums(self, values, black: float, rows, cols, block: int, *, used=None,
                             plane: int = 0, colour: int = 0) -> np.ndarray:
        """Per-block sums of :meth:`corrected` ``(values - black)`` over one plane's pixels [DN].

        The sums a region's mean and its bootstrap blocks need, without a gain
        per pixel: where the maps that touch the pixels are GainMaps on
        disjoint sets of them (the GoPro's and the phones' four per-site maps,
        a flat field), the gain is separable, ``g_ij = Σ_a W_ia · gc_aj``
        (``W`` the two-point bilinear row weights, ``gc`` the map's rows
        interpolated to the columns, :meth:`GainMap.column_gains`), so a block's
        sum is ``Σ_j Σ_a (Wᵀ·D)_aj · gc_aj``: one small product per band of
        rows.  Anything else (a radial model, maps that overlap, OpcodeList1
        gains) is evaluated pixel by pixel with :meth:`corrected`.  Both agree
        to float64 rounding.

        Parameters
        ----------
        values
            (len(rows), len(cols)) stored values of the pixels (an integer
            mosaic's site view, or floats) [DN].
        black
            Black level of the pixels [DN].
        rows, cols
            1-D integer visible-frame coordinates of the pixels [px].
        block
            Side of a block [pixels of ``values``]; the last row and column of
            blocks may be partial.
        used
            (len(rows), len(cols)) bool, the pixels summed; None for all.
        plane, colour
            See :meth:`gain`.

        Returns
        -------
        numpy.ndarray
            (ceil(len(rows) / block), ceil(len(cols) / block)) float64 [DN].
        """
        rows = np.asarray(rows, dtype=np.int64)
        cols = np.asarray(cols, dtype=np.int64)
        h, w = rows.size, cols.size
        starts = np.arange(0, w, block)
        parts = self._separable_parts(rows, cols, plane, colour)
        out = np.empty((-(-h // block), starts.size))
        if parts is None:
            g = self.gain(rows, cols, plane=plane, colour=colour) if not self.on_stored else None
            for k, r in enumerate(range(0, h, block)):
                dark = np.asarray(values[r:r + block], dtype=np.float64) - black
                v = (dark * g[r:r + block] if g is not None else
                     self.corrected(dark, black, rows[r:r + block], cols, plane=plane, colour=colour))
                if used is not None:
                    v = np.where(used[r:r + block], v, 0.0)
                out[k] = np.add.reduceat(v.sum(axis=0), starts)
            return out
        parts, whole = parts
        # Each map's row weights as a (map rows x pixel rows) matrix, so that a band of rows' weighted
        # sums, Wᵀ·D, is one product on the few map rows the band reaches.
        mats = []
        for gcx, i0, i1, w0, w1 in parts:
            wm = np.zeros((gcx.shape[0], h))
            wm[i0, np.arange(h)] += w0
            wm[i1, np.arange(h)] += w1
            mats.append((gcx, wm, i0, i1))
        step = max(1, min(block, _BAND_VALUES // max(w, 1)))
        # Only a band with a row that holds an unused pixel is masked: a product with 1 leaves the others
        # as they are (clipped highlights are usually in a few places of the frame).
        masked = None if used is None else ~np.logical_and.reduce(used, axis=1)

        def block_rows(ks) -> None:
            # One band buffer per thread, reused: a fresh half-MB array for every band costs more in
            # page faults than the subtraction that fills it (5x on a 12 MP frame).
            buf = np.empty((min(step, h), w))
            for k in ks:
                r = k * block
                col_sums = np.zeros(w)
                for a in range(r, min(r + block, h), step):
                    b = min(a + step, r + block, h)
                    # A copy, then the black level: the same float64 values as one subtraction that
                    # casts, at less than half its cost on a strided integer view (and no subtraction
                    # for a black level of 0).
                    dark = buf[:b - a]
                    np.copyto(dark, values[a:b])
                    if black != 0.0:
                        dark -= black
                    if masked is not None and masked[a:b].any():
                        dark *= used[a:b]
                    if not whole:
                        col_sums += dark.sum(axis=0)
                    for gcx, wm, i0, i1 in mats:
                        lo, hi = int(i0[a:b].min()), int(i1[a:b].max()) + 1
                        col_sums += np.einsum("aj,aj->j", wm[lo:hi, a:b] @ dark, gcx[lo:hi])
                out[k] = np.add.reduceat(col_sums, starts)

        # Each row of blocks is its own sum, the same on any thread (numpy's loops and BLAS release
        # the GIL): two threads for a large plane.
        ks = range(out.shape[0])
        if h * w >= _TWO_THREAD_MIN_VALUES and len(ks) >= 2 and _threads() >= 2:
            _parallel(*(lambda part=ks[i::2]: block_rows(part) for i in range(2)))
        else:
            block_rows(ks)
        return out

    def _separable_parts(self, rows, cols, plane: int, colour: int):
        """The separable form of the gain of pixels ``rows`` x ``cols``, or None.

        Returns
        -------
        None
            Some gain that touches the pixels is not a GainMap, acts on the
            stored values, or overlaps another's pixels: the product of two
            bilinear maps is not one.
        (parts, whole)
            ``parts``: per GainMap that touches the pixels, (gc, i0, i1, w0,
            w1): its rows interpolated to the columns (:meth:`GainMap.column_gains`),
            and each pixel row's two map rows and their weights (0 for a row it
            does not touch).  ``whole``: one map touches every pixel, and
            ``gc`` is its gain; otherwise ``gc`` is the gain less 1 (0 on the
            columns a map does not touch), to be added to the plain values.
        """
        found, seen = [], []
        for comp in self.components:
            p = self._plane(comp, plane, colour)
            if not comp.gain.acts_on(p):
                continue
            if not isinstance(comp.gain, GainMap) or comp.on_stored:
                return None
            m = comp.gain
            sr, sc = rows + comp.offset[0], cols + comp.offset[1]
            tr = m.touched(sr, m.top, m.bottom, m.row_pitch, comp.shape[0])
            tc = m.touched(sc, m.left, m.right, m.col_pitch, comp.shape[1])
            if not (tr.any() and tc.any()):
                continue
            if any((tr & r).any() and (tc & c).any() for r, c in seen):
                return None
            seen.append((tr, tc))
            found.append((m, p, sr, sc, tr, tc, comp.shape))
        whole = len(found) == 1 and found[0][4].all() and found[0][5].all()
        parts = []
        for m, p, sr, sc, tr, tc, shape in found:
            gc = m.column_gains(sc, shape[1], p)
            if not whole:
                gc -= 1.0
                gc[:, ~tc] = 0.0
            i0, i1, f = m.row_weights(sr, shape[0])
            parts.append((gc, i0, i1, np.where(tr, 1.0 - f, 0.0), np.where(tr, f, 0.0)))
        return parts, whole

    @property
    def on_stored(self) -> bool:
        """Some gain multiplies the stored values with their black level (OpcodeList1)."""
        return any(c.on_stored for c in self.components)

    def pitches_divide(self, unit: int) -> bool:
        """Every map touches whole CFA sites: its pitches divide the CFA tile [px]."""
        return all(unit % c.gain.row_pitch == 0 and unit % c.gain.col_pitch == 0
                   for c in self.components if isinstance(c.gain, GainMap))


#: The relative illumination a typical lens gives at radius r (1 at half the
#: diagonal): about 1 − 0.3 r², half a stop at the corners, what a lens
#: stopped down a little shows; wide open most lenses lose more.  Used only to
#: warn when no correction is available.
TYPICAL_FALLOFF_K = 0.3


def typical_relative_illumination(r: float) -> float:
    """The relative illumination of a typical lens at radius ``r`` [half-diagonals] [1]."""
    return max(1.0 - TYPICAL_FALLOFF_K * float(r) ** 2, 0.05)


def rect_radius(rect, shape) -> float:
    """RMS radius of a rectangle's pixels from the frame centre [half-diagonals].

    Parameters
    ----------
    rect
        (x, y, w, h) [px], or None for the whole frame.
    shape
        (height, width) of the frame [px].

    Examples
    --------
    >>> round(rect_radius(None, (100, 100)), 3)   # mean r² of a square frame is 1/3 of the corner's
    0.577
    """
    h, w = shape
    x, y, rw, rh = rect if rect is not None else (0, 0, w, h)
    cx, cy = w / 2.0, h / 2.0

    def mean_sq(a, b, c):  # mean of (t - c)^2 for t uniform on [a, b]
        return ((b - c) ** 3 - (a - c) ** 3) / (3.0 * (b - a)) if b > a else (a - c) ** 2

    r2 = mean_sq(x, x + rw, cx) + mean_sq(y, y + rh, cy)
    return math.sqrt(r2 / (cx * cx + cy * cy))


def flat_gain_maps(means: np.ndarray, *, block_px: tuple[float, float], first_px: tuple[float, float],
                   frame_shape: tuple[int, int], site: tuple[int, int] = (0, 0), pitch: int = 1,
                   plane: int = 0) -> GainMap:
    """A :class:`GainMap` that flattens a flat field's block means.

    The gain is 1 at the frame centre and ``centre / response`` elsewhere;
    a ring of points is extrapolated linearly beyond the outermost block
    centres so that the frame's edges follow the falloff's slope instead of
    being held at the last block's value.

    Parameters
    ----------
    means
        (rows, columns) mean black-subtracted response of one site (or
        plane) in each block [DN], all > 0.
    block_px
        (height, width) of a block [px].
    first_px
        (row, column) of the first block's centroid [px] (of the site's pixels).
    frame_shape
        (height, width) of the frame [px].
    site, pitch
        The CFA site (row, column) and tile the map touches ((0, 0) and 1 for
        every pixel of an RGB plane).
    plane
        Plane of the map (RGB: the channel).

    Returns
    -------
    GainMap
    """
    m = np.asarray(means, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] < 2 or m.shape[1] < 2 or not np.all(m > 0):
        raise ValueError("flat-field block means must be a positive grid of at least 2 x 2")
    padded = np.empty((m.shape[0] + 2, m.shape[1] + 2))
    padded[1:-1, 1:-1] = m
    padded[0, 1:-1] = 2 * m[0] - m[1]
    padded[-1, 1:-1] = 2 * m[-1] - m[-2]
    padded[:, 0] = 2 * padded[:, 1] - padded[:, 2]
    padded[:, -1] = 2 * padded[:, -2] - padded[:, -3]
    h, w = frame_shape
    bh, bw = block_px
    # Map point k sits at pixel (first - block + k * block) (+0.5: GainMap evaluates pixel centres).
    origin_v = (first_px[0] - bh + 0.5) / h
    origin_h = (first_px[1] - bw + 0.5) / w
    gm = GainMap(0, 0, 0, 0, plane, 1, pitch, pitch, padded.shape[0], padded.shape[1], bh / h, bw / w,
                 origin_v, origin_h, padded[:, :, None])
    centre = float(gm.gain([h / 2 - 0.5], [w / 2 - 0.5], frame_shape, 0)[0, 0])
    # Extrapolation can reach 0 at a far corner of a very steep falloff: keep the gain finite.
    response = np.maximum(padded / centre, 0.05 * padded[1:-1, 1:-1].min() / centre)
    return GainMap(site[0], site[1], h, w, plane, 1, pitch, pitch, padded.shape[0], padded.shape[1],
                   bh / h, bw / w, origin_v, origin_h, (1.0 / response)[:, :, None])


def mask_radius(mask: np.ndarray, unit: int, shape) -> float | None:
    """RMS radius of a mask's samples (cells) from the frame centre [half-diagonals], or None if empty.

    Parameters
    ----------
    mask
        (h, w) bool on a grid of ``unit``-px samples or cells.
    unit
        Side of one entry [px].
    shape
        (height, width) of the frame [px].
    """
    rows, cols = np.nonzero(np.asarray(mask, dtype=bool))
    if rows.size == 0:
        return None
    h, w = shape
    y = (rows + 0.5) * unit - h / 2.0
    x = (cols + 0.5) * unit - w / 2.0
    return float(np.sqrt(np.mean(x * x + y * y) / ((w / 2.0) ** 2 + (h / 2.0) ** 2)))


def mean_gain(fld: GainField, rect, shape, *, points: int = 48) -> float:
    """Mean gain of a field over a rectangle (or the frame), from a grid of points [1].

    Parameters
    ----------
    fld
        The :class:`GainField`.
    rect
        (x, y, w, h) [px] in the stored frame, or None for the whole frame.
    shape
        (height, width) of the frame [px].
    points
        Points along each side of the grid.
    """
    h, w = shape
    x, y, rw, rh = rect if rect is not None else (0, 0, w, h)
    # Even coordinates: the first CFA site of each 2x2 tile (the sites' gains differ by < 1 %).
    rows = np.unique((y + (np.arange(points) + 0.5) * rh / points).astype(np.int64) // 2 * 2)
    cols = np.unique((x + (np.arange(points) + 0.5) * rw / points).astype(np.int64) // 2 * 2)
    return float(fld.gain(rows, cols, colour=1, plane=1 if not fld.cfa else 0).mean())


#: A flat field with more clipped samples than this is refused [1].
FLAT_MAX_CLIPPED_FRACTION = 1e-3


#: A flat field whose brightest block sits below this fraction of full scale is
#: refused: its black level and noise would dominate the ratio [1].
FLAT_MIN_LEVEL = 0.02


def _flat_raw_blocks(flat, cell: int, clip_threshold: float):
    """Per-site block means of a CFA flat [DN above black], the clipped fraction, and the full scale."""
    u = flat.unit
    hs, ws = flat.height // u, flat.width // u
    hc, wc = hs // cell, ws // cell
    sub = flat.mosaic[:hc * cell * u, :wc * cell * u]
    sums = site_block_sums_rows(sub, u, cell)  # (hc, u, wc, u)
    rej = raw_rejection(flat, sub, clip_threshold)
    clipped = 0.0 if rej is None else float(np.count_nonzero(rej[0])) / rej[0].size
    means = {}
    for i in range(u):
        for j in range(u):
            means[(i, j)] = sums[:, i, :, j] / (cell * cell) - float(flat.black[i, j])
    full = float(flat.white) - float(np.max(flat.black))
    return means, clipped, full


def _flat_rgb_blocks(flat, cell: int, clip_threshold: float):
    """Per-channel block means of an RGB flat, the clipped fraction, and the full scale (None: float)."""
    hc, wc = flat.height // cell, flat.width // cell
    rgb = flat.rgb[:hc * cell, :wc * cell]
    means = {c: rgb[..., c].reshape(hc, cell, wc, cell).mean(axis=(1, 3), dtype=np.float64)
             for c in range(3)}
    clipped, full = 0.0, None
    if flat.clip_level is not None:
        level = np.asarray(flat.clip_level, dtype=np.float32)
        clipped = float(np.count_nonzero((rgb >= clip_threshold * level).any(axis=2))) / (rgb.size // 3)
        full = float(np.min(level))
    return means, clipped, full


def _roughness(m: np.ndarray) -> float:
    """Median relative difference of each interior block from the mean of its four neighbours [1]."""
    if m.shape[0] < 3 or m.shape[1] < 3:
        return 0.0
    inner = m[1:-1, 1:-1]
    around = (m[:-2, 1:-1] + m[2:, 1:-1] + m[1:-1, :-2] + m[1:-1, 2:]) / 4.0
    return float(np.median(np.abs(inner / around - 1.0)))


def flat_field(flat, *, clip_threshold: float = 0.98, blocks_across: int = 32) -> tuple[GainField, dict]:
    """The falloff correction a flat-field frame gives: its normalised response, per CFA site.

    The flat (a uniform diffuser over the lens, or an evenly overcast sky,
    shot at the same focal length, aperture and focus as the photo) is
    averaged over blocks about 1/``blocks_across`` of the frame's long side
    — thousands of samples each, so its noise and texture average out —
    per CFA site (per channel of an RGB image); each site's response is
    normalised at the frame centre, so its own colour cancels, and its
    inverse is the gain (:func:`flat_gain_maps`).

    Parameters
    ----------
    flat
        The decoded flat-field frame (:class:`sunshade.io.decode.Image`).
    clip_threshold
        See :func:`sunshade.image.samples.samples` [1].
    blocks_across
        Blocks along the frame's long side.

    Returns
    -------
    field : GainField
    info : dict
        ``level_fraction`` (the centre's level over full scale [1], None for
        float data), ``clipped_fraction`` [1], ``roughness`` (median
        block-to-neighbours difference [1]), ``block_px`` [px],
        ``range`` ((min, max) gain [1]).

    Raises
    ------
    RegionError
        The flat is clipped, too dark, or has a block with no signal.
    """
    u = flat.unit
    hs, ws = flat.height // u, flat.width // u
    cell = max(4, int(round(max(hs, ws) / blocks_across)))
    if hs // cell < 2 or ws // cell < 2:
        raise RegionError(f"flat field of {flat.width}x{flat.height} px is too small for a falloff "
                          "map; use a full-size frame", path=flat.path)
    raw = flat.kind == "raw"
    means, clipped, full = (_flat_raw_blocks if raw else _flat_rgb_blocks)(flat, cell, clip_threshold)
    if clipped > FLAT_MAX_CLIPPED_FRACTION:
        raise RegionError(f"flat field is {100 * clipped:.2f} % clipped (limit "
                          f"{100 * FLAT_MAX_CLIPPED_FRACTION:g} %): shoot it darker", path=flat.path)
    level = max(float(np.max(m)) for m in means.values())
    if full is not None and level < FLAT_MIN_LEVEL * full:
        raise RegionError(f"flat field peaks at {100 * level / full:.2f} % of full scale (limit "
                          f"{100 * FLAT_MIN_LEVEL:g} %): its black level and noise would dominate; "
                          "expose it brighter", path=flat.path)
    if not all(np.all(m > 0) for m in means.values()):
        raise RegionError("flat field has blocks with no signal (black corners, or something in front "
                          "of the lens): it cannot give a falloff map", path=flat.path)
    comps = []
    shape = (flat.height, flat.width)
    first = u * (cell - 1) / 2.0
    for key, m in means.items():
        site, plane, pitch = ((key, 0, u) if raw else ((0, 0), key, 1))
        gm = flat_gain_maps(m, block_px=(cell * u, cell * u),
                            first_px=(site[0] + first, site[1] + first), frame_shape=shape,
                            site=site, pitch=pitch, plane=plane)
        comps.append(GainComponent(gm, (0, 0), shape))
    fld = GainField("flat", tuple(comps), f"flat field {flat.path.name}", cfa=raw)
    lo = min(c.gain.range()[0] for c in comps)
    hi = max(c.gain.range()[1] for c in comps)
    centre = max(float(np.max(m)) for m in means.values())
    return fld, {"level_fraction": None if full is None else centre / full, "clipped_fraction": clipped,
                 "roughness": max(_roughness(m) for m in means.values()), "block_px": cell * u,
                 "range": (lo, hi)}
