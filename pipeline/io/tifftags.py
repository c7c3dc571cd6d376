"""The tags sunshade uses of a classic TIFF (DNG, TIFF, TIFF-based RAW), as exifread names them.

:func:`sunshade.io.exif.read_metadata` used to hand every file to exifread,
whose import and full parse (~12 ms on a warm disk cache, more on a cold one)
are a measurable part of a RAW solve.  tifffile -- which the partial reader
and the DNG raw-IFD reader (:mod:`sunshade.io.dngtags`) open anyway -- reads
the structure here: the header, the IFD chain (ending at a loop as exifread
does), every entry (code, type, count, where its value is; offsets checked
against the file size) and the numeric values.  What this module adds is
what tifffile does not do, so that :func:`read_tags` returns the same
``{name: values}`` pairs as ``exifread.process_file(fh, details=False,
strict=False)`` for the keys in :data:`KEYS` -- and no other key:

* exifread's names (tifffile's are TIFF's own) and the IFDs it visits, in
  its order: IFD0 is ``"Image"``, the EXIF IFD (0x8769 in IFD0) ``"EXIF"``,
  the GPS IFD (0x8825) ``"GPS"``; unknown tags ``"Tag 0xNNNN"``, e.g.
  ``"Image Tag 0xC621"``.  IFD1 and later IFDs of the chain are
  ``"Thumbnail"``, ``"IFD 2"``, ...; SubIFDs are not followed with
  ``details=False``.  The GPS IFD is read where a 0x8825 entry is met in any
  IFD of the chain or in the EXIF IFD (a later one overwrites an earlier
  one's keys); the EXIF IFD after the whole chain; a repeated tag: the last
  entry wins.  ``PhotographicSensitivity`` is no exifread name (0x8827 is
  ``ISOSpeedRatings``).
* exifread's values: ASCII as ``str`` up to the first NUL (``bytes`` when
  not UTF-8, ``""`` for a zero count) -- read from the entry's bytes, since
  tifffile strips and re-decodes text; every other type a list: ``int``,
  :class:`fractions.Fraction` for (S)RATIONAL (:class:`ZeroDenominator` for
  ``n/0``), a one-element ``tuple`` per FLOAT/DOUBLE value; an empty list for
  a count of 0 or of 1000 and more (exifread reads none of those).  A pointer
  (EXIF, GPS, Interoperability IFD) is the entry's first value of any integer
  type, as exifread takes it (tifffile reads the sub-IFD itself, into a
  ``{name: value}`` dict without the types exifread's values need).
* Entries of a type exifread does not know, and the tags it skips without
  details (0x02BC, 0x927C, 0x9286), are skipped.

Wherever exifread's result would depend on bytes past the end of the file
(it reads zeros there), on an odd pointer entry, or on anything tifffile
reports as damaged (it logs and goes on), this reader gives up:
:func:`read_tags` returns None and the caller uses exifread, so the result
never depends on which reader ran.  :func:`read_tags` never raises.
"""

from __future__ import annotations

import logging
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from fractions import Fraction
from typing import Any, NamedTuple

__all__ = [
    "KEYS",
    "MAX_ASCII",
    "MAX_ENTRIES",
    "MAX_IFDS",
    "GiveUp",
    "ZeroDenominator",
    "read_tags",
    "tags_of",
    "tifffile_messages",
]


#: EXIF_TAGS names (IFD0, EXIF IFD) of the standard tags sunshade reads.
_MAIN_NAMES = {
    0x0100: "ImageWidth",
    0x0101: "ImageLength",
    0x0102: "BitsPerSample",
    0x0103: "Compression",
    0x0106: "PhotometricInterpretation",
    0x010F: "Make",
    0x0110: "Model",
    0x0112: "Orientation",
    0x0115: "SamplesPerPixel",
    0x0117: "StripByteCounts",
    0x0132: "DateTime",
    0x828E: "CFAPattern",
    0x829A: "ExposureTime",
    0x829D: "FNumber",
    0x8827: "ISOSpeedRatings",
    0x8832: "RecommendedExposureIndex",
    0x9003: "DateTimeOriginal",
    0x9010: "OffsetTime",
    0x9011: "OffsetTimeOriginal",
    0x9206: "SubjectDistance",
    0x920A: "FocalLength",
    0xA433: "LensMake",
    0xA434: "LensModel",
}


#: DNG tags exifread does not name: UniqueCameraModel, CFAPlaneColor,
#: ColorMatrix1/2, CameraCalibration1/2, AnalogBalance, CalibrationIlluminant1/2.
_DNG_TAGS = (0xC614, 0xC616, 0xC621, 0xC622, 0xC623, 0xC624, 0xC627, 0xC65A, 0xC65B)


_GPS_NAMES = {
    0x0001: "GPSLatitudeRef",
    0x0002: "GPSLatitude",
    0x0003: "GPSLongitudeRef",
    0x0004: "GPSLongitude",
    0x0005: "GPSAltitudeRef",
    0x0006: "GPSAltitude",
    0x0007: "GPSTimeStamp",
    0x001D: "GPSDate",  # GPSDateStamp in the EXIF standard; exifread's name
}


_IMAGE_TAGS = (0x0100, 0x0101, 0x0102, 0x0103, 0x0106, 0x010F, 0x0110, 0x0112, 0x0115, 0x0117, 0x0132,
               0x828E, 0x829A, 0x829D, 0x8827, 0x9003, 0x920A)


_EXIF_TAGS = (0x829A, 0x829D, 0x8827, 0x8832, 0x9003, 0x9010, 0x9011, 0x9206, 0x920A, 0xA433, 0xA434)


#: ``{IFD name: {tag: key}}`` of what is kept.
_WANTED: dict[str, dict[int, str]] = {
    "Image": {**{t: "Image " + _MAIN_NAMES[t] for t in _IMAGE_TAGS},
              **{t: f"Image Tag 0x{t:04X}" for t in _DNG_TAGS}},
    "EXIF": {t: "EXIF " + _MAIN_NAMES[t] for t in _EXIF_TAGS},
    "GPS": {t: "GPS " + n for t, n in _GPS_NAMES.items()},
}


#: Every key :func:`read_tags` can return (the tags of exifread's output that
#: sunshade.io.decode, sunshade.image.exposure and sunshade.app.batch.run read).
KEYS = frozenset(k for names in _WANTED.values() for k in names.values())


#: TIFF field types exifread knows -> struct code of one value (ASCII: bytes).
_TYPES = {1: "B", 2: "s", 3: "H", 4: "I", 5: "2I", 6: "b", 7: "B", 8: "h", 9: "i", 10: "2i", 11: "f",
          12: "d", 13: "I"}


_ASCII = 2


_RATIONAL = (5, 10)


_FLOAT = (11, 12)


#: Types a pointer (IFD offset) may have here: exifread would seek to anything
#: else as well (or fail); those files go to exifread.
_POINTER_TYPES = (3, 4, 13)


#: Tags exifread skips with ``details=False`` (ApplicationNotes, MakerNote, UserComment).
_IGNORED = frozenset((0x02BC, 0x927C, 0x9286))


_EXIF_IFD, _GPS_IFD, _INTEROP_IFD = 0x8769, 0x8825, 0xA005


_JPEG_OFFSET, _JPEG_LENGTH = 0x0201, 0x0202


#: exifread reads no values of a non-ASCII entry with this many or more.
_EXIFREAD_MAX_COUNT = 1000


#: How tifffile's messages about the IFD chain begin (a bad link, a corrupted
#: IFD: the chain is cut short where exifread reads zeros or fails).  Its
#: messages about the image structure (strips, required tags) concern no tag
#: value, and the entries are decoded again here, validated.
_CHAIN_MESSAGE = "<tifffile.TiffPages"


#: ... but a loop ends exifread's chain too.
_LOOP_MESSAGE = "circular reference"


MAX_ENTRIES = 2048  #: entries of one IFD (real files: tens to a few hundred)


MAX_IFDS = 32  #: IFDs in the chain


MAX_ASCII = 1 << 16  #: bytes of one ASCII value that is kept


class GiveUp(Exception):
    """This file is left to exifread (damaged, or a layout not modelled here)."""


class ZeroDenominator(Fraction):
    """A RATIONAL with a zero denominator, kept as ``n/0`` as exifread's ``Ratio`` keeps it.

    ``float()`` raises ZeroDivisionError (the callers treat that as a missing
    value); ``str()`` is ``"n/0"``.
    """

    __slots__ = ()

    def __new__(cls, numerator: int):
        self = super().__new__(cls)
        self._numerator = numerator
        self._denominator = 0
        return self


class _Entry(NamedTuple):
    """One IFD entry: its tag, type, count, where it is [byte offset] and its 12 bytes."""

    code: int
    dtype: int
    count: int
    offset: int
    header: bytes


class _Messages(logging.Filter):
    """Keeps, instead of printing, what tifffile logs on a thread inside :func:`tifffile_messages`."""

    local = threading.local()

    def filter(self, record: logging.LogRecord) -> bool:
        kept = getattr(self.local, "kept", None)
        if kept is None:
            return True
        kept.append(record.getMessage())
        return False


_FILTER = _Messages()


@contextmanager
def tifffile_messages() -> Iterator[list[str]]:
    """The messages tifffile logs on this thread meanwhile (it logs damage and goes on), unprinted."""
    log = logging.getLogger("tifffile")
    if _FILTER not in log.filters:
        log.addFilter(_FILTER)
    outer = getattr(_Messages.local, "kept", None)
    _Messages.local.kept = kept = []
    try:
        yield kept
    finally:
        _Messages.local.kept = outer


class _Reader:
    def __init__(self, tf):
        if tf.is_bigtiff or tf.tiff.version != 42:
            raise GiveUp("not a classic TIFF")
        self.tf = tf
        self.fh = tf.filehandle
        self.size = self.fh.size
        self.e = tf.byteorder
        self.out: dict[str, Any] = {}
        self.exif_entry = None
        self.thumb: dict[int, Any] = {}

    # -- structure (tifffile)
    def chain(self) -> list[int]:
        """The IFD chain's offsets; tifffile ends it at a loop, as exifread's ``list_ifd`` does."""
        pages = self.tf.pages
        if len(pages) > MAX_IFDS:
            raise GiveUp("too many IFDs")
        return [pages[i].offset for i in range(len(pages))]

    def entries(self, ifd: int) -> list[_Entry]:
        """Every entry of one IFD that exifread reads, in file order."""
        tiff = self.tf.tiff
        (n,) = struct.unpack(tiff.tagnoformat, self._read(ifd, tiff.tagnosize))
        if n > MAX_ENTRIES:
            raise GiveUp("too many IFD entries")
        block = self._read(ifd + tiff.tagnosize, tiff.tagsize * n)
        out = []
        for k in range(n):
            header = block[tiff.tagsize * k:tiff.tagsize * (k + 1)]
            code, typ, count, value = struct.unpack(tiff.tagheaderformat, header)
            if code in _IGNORED or typ not in _TYPES:  # exifread skips unknown (and type-0) entries
                continue
            entry = _Entry(code, typ, count, ifd + tiff.tagnosize + tiff.tagsize * k, header)
            nbytes = count * struct.calcsize(_TYPES[typ])
            at = struct.unpack(self.e + "I", value)[0] if nbytes > tiff.tagoffsetthreshold else entry.offset + 8
            # exifread reads these bytes of every entry, kept or not (zeros past the end;
            # a short float read raises): a file whose entries point outside it is left to it.
            if (typ == _ASCII or count < _EXIFREAD_MAX_COUNT) and at + nbytes > self.size:
                raise GiveUp("entry points past the end of the file")
            out.append(entry)
        return out

    def _read(self, at: int, n: int) -> bytes:
        if at < 0 or at + n > self.size:
            raise GiveUp("past the end of the file")
        self.fh.seek(at)
        b = self.fh.read(n)
        if len(b) != n:
            raise GiveUp("short read")
        return b

    # -- values (exifread's)
    def raw(self, tag: _Entry) -> bytes:
        """The entry's value bytes as stored."""
        n = tag.count * struct.calcsize(_TYPES[tag.dtype])
        if n <= self.tf.tiff.tagoffsetthreshold:
            return self._read(tag.offset + 8, n)  # in the entry itself
        (at,) = struct.unpack(self.e + "I", self._read(tag.offset + 8, 4))
        return self._read(at, n)

    def values(self, tag: _Entry):
        """An entry's values as exifread's ``IfdTag.values`` has them."""
        if tag.dtype == _ASCII:
            if tag.count == 0:
                return ""
            if tag.count > MAX_ASCII:
                raise GiveUp("ASCII value too long")
            raw = self.raw(tag).split(b"\0", 1)[0]
            try:
                return raw.decode("utf-8")
            except UnicodeDecodeError:
                return raw
        if tag.count == 0 or tag.count >= _EXIFREAD_MAX_COUNT:
            return []
        import tifffile

        # tifffile decodes the numbers: a scalar, a tuple (flat (num, den) pairs), bytes, an enum.
        v = tifffile.TiffTag.fromfile(self.tf, offset=tag.offset, header=tag.header).value
        flat = list(v) if isinstance(v, (tuple, list, bytes)) else [v]
        if tag.dtype in _RATIONAL:
            return [Fraction(int(flat[k]), int(flat[k + 1])) if flat[k + 1] else ZeroDenominator(int(flat[k]))
                    for k in range(0, len(flat), 2)]
        if tag.dtype in _FLOAT:
            return [(float(x),) for x in flat]
        return [int(x) for x in flat]

    def pointer(self, tag) -> int:
        """exifread's IFD pointer: the entry's first value, read from its bytes (tifffile would
        follow it into a ``{name: value}`` dict, and reads a SHORT pointer as a LONG)."""
        if tag.dtype not in _POINTER_TYPES or not 0 < tag.count < _EXIFREAD_MAX_COUNT:
            raise GiveUp("odd pointer entry")
        return struct.unpack_from(self.e + _TYPES[tag.dtype], self.raw(tag))[0]

    def dump(self, ifd: int, name: str, main: bool) -> None:
        """exifread's ``dump_ifd`` for one IFD, keeping only the wanted keys.

        ``main``: the IFD is read with exifread's EXIF_TAGS (the chain and the
        EXIF IFD), where 0x8825 opens the GPS IFD; the GPS IFD is not.
        """
        wanted = _WANTED.get(name)
        for tag in self.entries(ifd):
            code = tag.code
            if main and code == _GPS_IFD:
                self.dump(self.pointer(tag), "GPS", main=False)
            elif main and code == _INTEROP_IFD:
                # exifread reads the Interoperability IFD too; nothing of it is kept,
                # and with an unsigned offset that read cannot fail.
                self.pointer(tag)
            if name == "Image" and code == _EXIF_IFD:
                self.exif_entry = tag
            elif name == "Thumbnail" and code in (_JPEG_OFFSET, _JPEG_LENGTH):
                self.thumb[code] = tag
            if wanted is not None:
                key = wanted.get(code)
                if key is not None:
                    self.out[key] = self.values(tag)

    def run(self) -> dict[str, Any]:
        ifds = self.chain()
        for i, ifd in enumerate(ifds):
            self.dump(ifd, "Image" if i == 0 else "Thumbnail" if i == 1 else f"IFD {i}", main=True)
        if self.exif_entry is not None:
            self.dump(self.pointer(self.exif_entry), "EXIF", main=True)
        # exifread then copies IFD1's JPEG thumbnail (nothing kept; it must not fail).
        if len(ifds) > 1 and _JPEG_OFFSET in self.thumb and _JPEG_LENGTH in self.thumb:
            off = self.pointer(self.thumb[_JPEG_OFFSET])
            length = self.pointer(self.thumb[_JPEG_LENGTH])
            if off + length > self.size:
                raise GiveUp("thumbnail past the end of the file")
        return self.out


def read_tags(path) -> dict[str, Any] | None:
    """The :data:`KEYS` tags of a classic TIFF, as exifread names and values them.

    Returns
    -------
    dict or None
        ``{key: values}`` for the keys present, or None when the file is not a
        classic TIFF or this reader gives up on it (damaged, truncated, an
        unmodelled layout): read it with exifread then.  Never raises.
    """
    try:
        import tifffile

        with tifffile_messages() as messages, tifffile.TiffFile(path) as tf:
            return tags_of(tf, messages)
    except Exception:  # TiffFileError, OSError, anything: exifread decides
        return None


def tags_of(tf, messages) -> dict[str, Any] | None:
    """:func:`read_tags` of a file already open (a :class:`tifffile.TiffFile`).

    Parameters
    ----------
    tf
        The open file.
    messages
        What tifffile logged since it was opened (:func:`tifffile_messages`), so
        far: damage it reported in the IFD chain makes this reader give up.

    Returns
    -------
    dict or None
        As :func:`read_tags`; never raises.
    """
    try:
        out = _Reader(tf).run()
    except Exception:  # GiveUp, TiffFileError, OSError, struct.error, anything: exifread decides
        return None
    if any(m.startswith(_CHAIN_MESSAGE) and _LOOP_MESSAGE not in m for m in messages):
        return None  # tifffile cut the chain short at a damaged link
    return out
