"""Partial reads of a DNG's raw data: only the strips or tiles that a set of rectangles touches.

A region's statistics are sums over its pixels, so a solve with known ROIs
needs nothing outside them.  LibRaw unpacks the whole frame (0.1–0.5 s for
24 MP); this module reads the TIFF structure with tifffile (about a
millisecond), then only the touched data:

* uncompressed strips or tiles (16-bit containers, or packed 10/12/14-bit
  rows) through a memory map, so only the pages under the rectangles are
  read from the disk;
* lossless-JPEG (SOF3) tiles or strips through imagecodecs, one touched tile
  at a time.

Everything else — DCT JPEG tiles (SOF0/SOF1, e.g. Blackmagic's lossy
CinemaDNG, which LibRaw decodes with its own float IDCT), Deflate, lossy
DNG, LinearRaw, X-Trans, MaskedAreas (LibRaw then takes the black level from
the masked pixels), FillOrder 2, a horizontal predictor on uncompressed data
— raises :class:`FullDecodeNeeded` with the reason, and the caller decodes
the file with LibRaw.

What it reproduces of LibRaw 0.21–0.22 (``rawpy.raw_image_visible``), so that
region sums are bit-identical to the full decode:

* the visible origin is the ActiveArea's top-left, each coordinate rounded
  up to even when odd (a 2x2 CFA; the size shrinks by one); DefaultCrop is
  not applied;
* CFAPattern is anchored at the ActiveArea, so the visible phase is the
  pattern rolled by that rounding;
* the black level is BlackLevel truncated to an integer, its RepeatDim
  pattern anchored at the visible origin, plus the rounded means of
  BlackLevelDeltaH and BlackLevelDeltaV for every pixel;
* the LinearizationTable is applied as ``table[min(v, len - 1)]``; the
  white level is WhiteLevel, else ``2**BitsPerSample - 1``.

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.7.1.0 (2023), ch. 4.
.. [2] LibRaw 0.22 ``src/utils/open.cpp`` (margins), ``src/metadata/tiff.cpp``
   (cases 0xc61a–0xc61c, 0xc68d), ``src/utils/utils_libraw.cpp`` (``adjust_bl``),
   ``src/decoders/dng.cpp`` (``packed_dng_load_raw``, ``lossless_dng_load_raw``).
"""

from __future__ import annotations

import io
import math
import mmap
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from sunshade.io.dngtags import (
    CFA_PHOTOMETRIC,
    LINEAR_RAW_PHOTOMETRIC,
    DngInfo,
    damaged_tags,
    dng_info_of,
    numbers,
    raw_page,
)
from sunshade.io.tifftags import tags_of, tifffile_messages

__all__ = [
    "CFA_PHOTOMETRIC",
    "FullDecodeNeeded",
    "RawLayout",
    "Touched",
    "open_layout",
    "read_rects",
]


#: Bits per sample of uncompressed data this reader unpacks (checked against LibRaw).
_UNCOMPRESSED_BITS = (10, 12, 14, 16)


class FullDecodeNeeded(Exception):
    """The file is outside what the partial reader reproduces exactly: decode it with LibRaw.

    The message says why, in a few words (the plan prints it).
    """


@dataclass(frozen=True)
class Touched:
    """What reading a set of rectangles costs.

    Attributes
    ----------
    segments, total_segments
        Strips or tiles read, and in the file [1].
    unit
        "tile" or "strip".
    rows, total_rows
        Rows of the stored frame read, and in it [px] (strips only; 0 for tiles).
    nbytes, total_bytes
        Bytes of the touched data (whole tiles; the touched rows of a strip), and of all
        the raw data [bytes].
    """

    segments: int
    total_segments: int
    unit: str
    rows: int
    total_rows: int
    nbytes: int
    total_bytes: int

    @property
    def fraction(self) -> float:
        """Share of the raw data's bytes read [1]."""
        return self.nbytes / self.total_bytes if self.total_bytes else 1.0

    def describe(self) -> str:
        """``reads 2 of 96 tiles (1.3 MB of 48 MB)``."""
        total = self.total_bytes / 1e6
        mb = f"({self.nbytes / 1e6:.1f} MB of {total:.0f} MB)" if total >= 10 else \
            f"({self.nbytes / 1e6:.2g} MB of {total:.2g} MB)"
        if self.unit == "tile":
            return f"reads {self.segments} of {self.total_segments} tiles {mb}"
        return (f"reads {self.rows} of {self.total_rows} rows in {self.segments} of {self.total_segments} "
                f"strip{'s' if self.total_segments != 1 else ''} {mb}")


@dataclass(frozen=True)
class RawLayout:
    """Where a DNG's raw data are and what LibRaw makes of them.

    Attributes
    ----------
    path
        The file.
    width, height
        Stored raw frame [px].
    bits
        BitsPerSample [bit].
    compression
        1 (none) or 7 (lossless JPEG).
    byteorder
        "<" or ">".
    tiled
        Tiles (True) or strips.
    segment_shape
        (rows, columns) of a tile, or (RowsPerStrip, width) [px].
    offsets, counts
        Byte offset and length of every strip or tile [bytes].
    origin
        (top, left) of LibRaw's visible frame in the stored one [px].
    shape
        (height, width) of the visible frame [px].
    cfa
        (2, 2) DNG CFA codes (0 R, 1 G, 2 B) at the visible phase.
    black
        (2, 2) black level of each visible site, as LibRaw reports it [DN].
    white
        White level [DN].
    linearization
        The LinearizationTable, or None.
    info
        The raw IFD's tags (:class:`sunshade.io.dngtags.DngInfo`), read with the
        layout, or None when they could not be read.
    tags
        The capture metadata as :func:`sunshade.io.exif.read_metadata` has them
        (:func:`sunshade.io.tifftags.tags_of`), read with the layout, or None when
        that reader gave up on the file (exifread reads it then).
    """

    path: Path
    width: int
    height: int
    bits: int
    compression: int
    byteorder: str
    tiled: bool
    segment_shape: tuple[int, int]
    offsets: tuple[int, ...]
    counts: tuple[int, ...]
    origin: tuple[int, int]
    shape: tuple[int, int]
    cfa: np.ndarray
    black: np.ndarray
    white: float
    linearization: np.ndarray | None
    info: DngInfo | None = None
    tags: dict | None = None

    def _row_bytes(self) -> int:
        return (self.segment_shape[1] * self.bits + 7) // 8

    def segments(self, rect):
        """(index, top, left, rows, (r0, r1), (c0, c1)) of each segment a visible rectangle touches.

        ``rect`` is (x, y, w, h) [px] in the visible frame; rows and columns
        are relative to the segment.
        """
        x, y, w, h = rect
        X, Y = x + self.origin[1], y + self.origin[0]
        sh, sw = self.segment_shape
        across = math.ceil(self.width / sw)
        for sy in range(Y // sh, (Y + h - 1) // sh + 1):
            for sx in range(X // sw, (X + w - 1) // sw + 1):
                ty, tx = sy * sh, sx * sw
                rows = sh if self.tiled else min(sh, self.height - ty)
                yield (sy * across + sx, ty, tx, rows,
                       (max(Y, ty) - ty, min(Y + h, ty + rows) - ty),
                       (max(X, tx) - tx, min(X + w, tx + sw) - tx))

    def touched(self, rects) -> Touched:
        """What reading ``rects`` (visible (x, y, w, h) [px]) costs (:class:`Touched`)."""
        segs: set[int] = set()
        rows: dict[int, set[int]] = {}
        for rect in rects:
            for idx, ty, _tx, _n, (r0, r1), _c in self.segments(rect):
                segs.add(idx)
                rows.setdefault(idx, set()).update(range(ty + r0, ty + r1))
        total = int(sum(self.counts))
        if self.tiled or self.compression != 1:
            nbytes = sum(self.counts[i] for i in segs)
        else:
            nbytes = sum(len(r) for r in rows.values()) * self._row_bytes()
        nrows = len(set().union(*rows.values())) if rows and not self.tiled else 0
        return Touched(segments=len(segs), total_segments=len(self.offsets),
                       unit="tile" if self.tiled else "strip", rows=nrows,
                       total_rows=0 if self.tiled else self.height, nbytes=int(nbytes), total_bytes=total)


def _jpeg_frame(head: bytes) -> int:
    """The SOF marker's number (0xC0 + n) of a JPEG stream, or -1."""
    i = 2
    while i + 4 <= len(head) and head[i] == 0xFF:
        marker = head[i + 1]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            return marker
        if marker == 0xDA:
            return -1
        i += 2 + int.from_bytes(head[i + 2:i + 4], "big")
    return -1


def _check_page(page, tags) -> int:
    """The compression, or :class:`FullDecodeNeeded` for a layout this reader does not reproduce."""
    if page.photometric != CFA_PHOTOMETRIC:
        raise FullDecodeNeeded("LinearRaw (demosaiced) data")
    if int(page.samplesperpixel) != 1:
        raise FullDecodeNeeded(f"{page.samplesperpixel} samples per pixel")
    if int(page.fillorder) != 1:
        raise FullDecodeNeeded("FillOrder 2 (LibRaw ignores it)")
    if 50830 in tags:
        raise FullDecodeNeeded("MaskedAreas (LibRaw measures the black level in them)")
    if int(page.sampleformat) != 1:
        raise FullDecodeNeeded("floating-point samples")
    comp = int(page.compression)
    if comp == 1:
        if int(page.predictor) != 1:
            raise FullDecodeNeeded("a predictor on uncompressed data (LibRaw ignores it)")
        if page.bitspersample not in _UNCOMPRESSED_BITS:
            raise FullDecodeNeeded(f"{page.bitspersample}-bit uncompressed samples")
    elif comp != 7:
        raise FullDecodeNeeded(f"TIFF compression {comp}")
    return comp


def _cfa_codes(tags) -> np.ndarray:
    dim = [int(v) for v in np.atleast_1d(tags.valueof(33421, (2, 2)))]
    if dim != [2, 2] or 33422 not in tags:
        raise FullDecodeNeeded(f"CFA repeat {dim[0]}x{dim[-1]} (only 2x2 Bayer is read in part)")
    codes = np.frombuffer(bytes(tags.valueof(33422)), np.uint8)
    if codes.size != 4:
        raise FullDecodeNeeded("CFAPattern is not 4 entries")
    planes = bytes(tags.valueof(50710, bytes([0, 1, 2])))
    if codes.max() >= len(planes) or sorted(set(planes[c] for c in codes)) != [0, 1, 2]:
        raise FullDecodeNeeded("CFAPattern does not name red, green and blue")
    return np.array([planes[c] for c in codes], dtype=np.int8).reshape(2, 2)


def _black(tags) -> np.ndarray:
    """(2, 2) black of each visible site, as LibRaw 0.22 makes it (see the module docstring).

    LibRaw anchors the RepeatDim pattern at the visible origin, not at the
    ActiveArea as the DNG specification does; the two differ only for an odd
    ActiveArea origin, and bit-identity with the full decode follows LibRaw.
    """
    dim = [int(v) for v in np.atleast_1d(tags.valueof(50713, (1, 1)))]
    if len(dim) != 2 or dim[0] not in (1, 2) or dim[1] not in (1, 2):
        raise FullDecodeNeeded(f"BlackLevelRepeatDim {dim}")
    vals = np.asarray(list(numbers(tags[50714])) if 50714 in tags else [0.0])
    if not np.all(np.isfinite(vals)):
        raise FullDecodeNeeded("a BlackLevel that is not a number")
    n = dim[0] * dim[1]
    pattern = np.trunc(vals[:n]).reshape(dim) if vals.size >= n else np.trunc(vals[:1]).reshape(1, 1)
    add = 0
    for code in (50715, 50716):  # BlackLevelDeltaH/V: LibRaw adds their rounded means everywhere
        if code in tags:
            deltas = numbers(tags[code])
            if deltas:
                add += math.floor(float(np.mean(deltas)) + 0.5)
    return np.array([[pattern[i % pattern.shape[0], j % pattern.shape[1]] + add for j in range(2)]
                     for i in range(2)], dtype=np.float64)


class _RecordingReader(io.RawIOBase):
    """A file read through, noting every byte range read: what a structure was parsed from."""

    def __init__(self, fh, name: str):
        self._fh, self.name, self.ranges = fh, name, []

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return True

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._fh.seek(offset, whence)

    def tell(self) -> int:
        return self._fh.tell()

    def readinto(self, buffer) -> int:
        at = self._fh.tell()
        n = self._fh.readinto(buffer)
        if n:
            self.ranges.append((at, n))
        return n

    def extents(self, fd: int, gap: int = 4096) -> tuple[tuple[int, bytes], ...]:
        """The ranges read, merged across gaps of up to ``gap`` bytes, with their bytes now."""
        merged: list[list[int]] = []
        for at, n in sorted(self.ranges):
            if merged and at <= merged[-1][1] + gap:
                merged[-1][1] = max(merged[-1][1], at + n)
            else:
                merged.append([at, at + n])
        return tuple((a, os.pread(fd, b - a, a)) for a, b in merged)


@dataclass(frozen=True)
class _KnownLayout:
    """A structure read by :func:`open_layout`, with every byte it was read from."""

    size: int
    extents: tuple[tuple[int, bytes], ...]
    layout: RawLayout

    def matches(self, fd: int, size: int) -> bool:
        return size == self.size and all(os.pread(fd, len(b), a) == b for a, b in self.extents)


#: Structures read lately (:func:`open_layout`), at most this many: the next file of the same
#: size whose bytes are those the structure was read from has that structure — a time-lapse's
#: frames from one camera, when their headers are identical — and tifffile is not run again.
LAYOUT_CACHE_MAX_ENTRIES = 4
_layout_cache: list[_KnownLayout] = []


def open_layout(path) -> RawLayout:
    """Read a DNG's structure and levels with tifffile, without its pixels.

    tifffile's parse (and this module's checks) is a function of the bytes it read and of the
    file's size: they are noted, and a later file of the same size with the same bytes in
    those places gets the same layout (its own path) without a parse — verified byte for byte,
    a few kilobytes, never assumed from a name or a size alone.

    Parameters
    ----------
    path
        The DNG [file path].

    Returns
    -------
    RawLayout

    Raises
    ------
    FullDecodeNeeded
        The file is not a DNG this reader reproduces exactly (the message says why).
    """
    p = Path(path)
    with open(p, "rb", buffering=0) as fh:
        fd = fh.fileno()
        size = os.fstat(fd).st_size
        for known in _layout_cache:
            if known.matches(fd, size):
                lay = known.layout
                return replace(lay, path=p, tags=None if lay.tags is None else dict(lay.tags))
        rec = _RecordingReader(fh, str(p))
        layout = _read_layout(p, rec, size)
        if len(_layout_cache) >= LAYOUT_CACHE_MAX_ENTRIES:
            _layout_cache.pop(0)
        _layout_cache.append(_KnownLayout(size, rec.extents(fd), layout))
    return layout


def _read_layout(p: Path, fh: _RecordingReader, size: int) -> RawLayout:
    """:func:`open_layout`'s parse of the open file ``fh`` (``size`` bytes)."""
    import tifffile

    try:
        with tifffile_messages() as log, tifffile.TiffFile(fh) as tf:
            if not tf.is_dng:
                raise FullDecodeNeeded("not a DNG")
            page = raw_page(tf)
            if page is None or int(page.photometric) not in (CFA_PHOTOMETRIC, LINEAR_RAW_PHOTOMETRIC):
                raise FullDecodeNeeded("no CFA raw image found by tifffile")
            tags = page.tags
            comp = _check_page(page, tags)
            cfa = _cfa_codes(tags)
            H, W = int(page.imagelength), int(page.imagewidth)
            aa = [int(v) for v in np.atleast_1d(tags.valueof(50829, (0, 0, H, W)))]
            if len(aa) != 4 or not (0 <= aa[0] < aa[2] <= H and 0 <= aa[1] < aa[3] <= W):
                raise FullDecodeNeeded(f"ActiveArea {aa} outside the {W}x{H} frame")
            top, left = aa[0] + (aa[0] & 1), aa[1] + (aa[1] & 1)
            black = _black(tags)
            lin = tags.valueof(50712, None)
            lin = None if lin is None else np.asarray(lin, dtype=np.uint16).ravel()
            white_v = np.atleast_1d(tags.valueof(50717, (1 << page.bitspersample) - 1))
            layout = RawLayout(
                path=p, width=W, height=H, bits=int(page.bitspersample), compression=comp,
                byteorder=tf.byteorder, tiled=bool(page.is_tiled),
                segment_shape=(int(page.tilelength), int(page.tilewidth)) if page.is_tiled
                else (min(int(page.rowsperstrip or H), H), W),
                offsets=tuple(int(v) for v in page.dataoffsets),
                counts=tuple(int(v) for v in page.databytecounts),
                origin=(top, left), shape=(aa[2] - top, aa[3] - left),
                cfa=np.roll(cfa, (-(top - aa[0]), -(left - aa[1])), axis=(0, 1)),
                black=black, white=float(white_v[0]), linearization=lin,
                # The same open file gives the raw IFD's tags and the metadata: one header read.
                info=dng_info_of(tf, log), tags=tags_of(tf, log))
    except FullDecodeNeeded:
        raise
    except Exception as exc:  # tifffile on a damaged header: LibRaw decides and says what is wrong
        raise FullDecodeNeeded(f"tifffile cannot read the structure ({type(exc).__name__})") from None
    if damaged_tags(log):
        raise FullDecodeNeeded("tifffile dropped a damaged tag of the raw image")
    _check_counts(layout, size)
    if comp == 7:
        fh.seek(layout.offsets[0])
        frame = _jpeg_frame(fh.read(min(layout.counts[0], 1 << 16)))
        if frame != 0xC3:
            kind = f"SOF{frame - 0xC0} DCT" if frame > 0 else "unrecognised"
            raise FullDecodeNeeded(f"{kind} JPEG tiles (LibRaw decodes DCT JPEG with its own IDCT)")
    return layout


def _check_counts(layout: RawLayout, size: int) -> None:
    sh, _sw = layout.segment_shape
    across = math.ceil(layout.width / layout.segment_shape[1])
    down = math.ceil(layout.height / sh)
    if len(layout.offsets) != across * down or len(layout.counts) != len(layout.offsets):
        raise FullDecodeNeeded(f"{len(layout.offsets)} segments for a {across}x{down} grid")
    for i, (off, n) in enumerate(zip(layout.offsets, layout.counts)):
        rows = sh if layout.tiled else min(sh, layout.height - (i // across) * sh)
        need = rows * layout._row_bytes() if layout.compression == 1 else 1
        if n < need or off + n > size:
            raise FullDecodeNeeded(f"segment {i} holds {n} bytes at {off}, the header needs {need}")


def _unpack(buf: np.ndarray, bits: int, first: int, n: int) -> np.ndarray:
    """Samples ``first .. first + n - 1`` of rows of MSB-first packed data.

    ``buf`` holds, per row, the bytes from the one that holds bit
    ``first * bits`` on (LibRaw's ``packed_dng_load_raw``: each row starts on a
    byte boundary, samples MSB first whatever the byte order).
    """
    pad = np.zeros((buf.shape[0], buf.shape[1] + 8), np.uint8)
    pad[:, :buf.shape[1]] = buf
    bit = (first * bits) % 8 + np.arange(n, dtype=np.int64) * bits
    win = np.zeros((buf.shape[0], n), np.uint64)
    for k in range(8):
        win = (win << np.uint64(8)) | pad[:, (bit >> 3) + k]
    shift = np.uint64(64 - bits) - (bit & 7).astype(np.uint64)
    return ((win >> shift) & np.uint64((1 << bits) - 1)).astype(np.uint16)


def _decode_jpeg(data: bytes, rows: int, cols: int, where: str) -> np.ndarray:
    import imagecodecs

    if _jpeg_frame(bytes(data[:1 << 16])) != 0xC3:
        raise FullDecodeNeeded(f"{where} is not lossless (SOF3) JPEG")
    a = imagecodecs.jpeg_decode(data)  # lossless (SOF3): exact whatever the library
    # DNG writers often code a tile as 2 components of half the width: the pixel order is row-major.
    if a.size < rows * cols:
        raise FullDecodeNeeded(f"{where} decodes to {a.shape}, expected {rows}x{cols}")
    return np.asarray(a, dtype=np.uint16).reshape(-1)[:rows * cols].reshape(rows, cols)


def _read_one(layout: RawLayout, rect, mm) -> np.ndarray:
    x, y, w, h = rect
    X, Y = x + layout.origin[1], y + layout.origin[0]
    out = np.empty((h, w), np.uint16)
    sw = layout.segment_shape[1]
    for idx, ty, tx, rows, (r0, r1), (c0, c1) in layout.segments(rect):
        dst = out[ty + r0 - Y:ty + r1 - Y, tx + c0 - X:tx + c1 - X]
        off = layout.offsets[idx]
        if layout.compression == 7:
            data = mm[off:off + layout.counts[idx]]
            dst[...] = _decode_jpeg(data, rows, sw, f"tile {idx}")[r0:r1, c0:c1]
        elif layout.bits == 16:
            seg = np.ndarray((rows, sw), layout.byteorder + "u2", buffer=mm, offset=off)
            dst[...] = seg[r0:r1, c0:c1]
            del seg  # a view of the map must not outlive it
        else:
            seg = np.ndarray((rows, layout._row_bytes()), np.uint8, buffer=mm, offset=off)
            b0, b1 = c0 * layout.bits // 8, (c1 * layout.bits + 7) // 8
            dst[...] = _unpack(np.array(seg[r0:r1, b0:b1]), layout.bits, c0, c1 - c0)
            del seg
    if layout.linearization is not None:  # LibRaw's curve[]: values past the table take its last entry
        lin = layout.linearization
        out = lin[np.minimum(out, lin.size - 1)]
    return out


def read_rects(layout: RawLayout, rects) -> list[np.ndarray]:
    """The visible raw values of each rectangle, as LibRaw's ``raw_image_visible`` has them.

    Parameters
    ----------
    layout
        From :func:`open_layout`.
    rects
        (x, y, w, h) [px] in the visible frame, each inside it.

    Returns
    -------
    list of numpy.ndarray
        (h, w) uint16 per rectangle.

    Raises
    ------
    ValueError
        A rectangle outside the visible frame.
    FullDecodeNeeded
        A tile is not what the header says.
    OSError
        The file cannot be read.
    """
    H, W = layout.shape
    for x, y, w, h in rects:
        if x < 0 or y < 0 or w <= 0 or h <= 0 or x + w > W or y + h > H:
            raise ValueError(f"rectangle {x},{y},{w},{h} outside the {W}x{H} visible frame")
    with open(layout.path, "rb") as fh:
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
        try:
            return [_read_one(layout, rect, mm) for rect in rects]
        finally:
            mm.close()
