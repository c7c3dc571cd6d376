"""A small, stdlib-only TIFF/DNG tag reader: the tags sunshade uses, as exifread names them.

:func:`sunshade.io.exif.read_metadata` used to hand every file to exifread,
whose import and full parse (~12 ms on a warm disk cache, more on a cold one)
are a measurable part of a RAW solve that should cost little more than
LibRaw's unpack; this module takes ~2 ms, most of it ``import fractions``.  For a classic TIFF (``II*\\0``
or ``MM\\0*``: DNG, TIFF, and TIFF-based RAW such as NEF, CR2, ARW, PEF) this
module reads only the IFD entries that matter and returns the same
``{name: values}`` pairs that ``exifread.process_file(fh, details=False,
strict=False)`` gives for the keys in :data:`KEYS` -- and no other key.

What it reproduces of exifread 3.5.1 (read against its source):

* Names: IFD0 is ``"Image"``, the EXIF IFD (0x8769 in IFD0) ``"EXIF"``, the
  GPS IFD (0x8825) ``"GPS"``; tags exifread does not know are
  ``"Tag 0xNNNN"`` (upper-case hex), e.g. ``"Image Tag 0xC621"``.  IFD1 and
  later IFDs of the chain are ``"Thumbnail"``, ``"IFD 2"``, ...; SubIFDs
  (0x014A) are not followed with ``details=False``, so a DNG's raw-image
  SubIFD contributes nothing.  ``PhotographicSensitivity`` is no exifread name
  (0x8827 is ``ISOSpeedRatings``): those keys never appear, from either reader.
* Order, hence which IFD wins: the IFD chain in order; the GPS IFD is read at
  the point a 0x8825 entry is met in any IFD of the chain or in the EXIF IFD
  (a later one overwrites an earlier one's keys); the EXIF IFD after the
  whole chain.  Within an IFD a repeated tag: the last entry wins.
* Values: ASCII as ``str`` up to the first NUL (``bytes`` when not UTF-8,
  ``""`` for a zero count); every other type a list -- ``int`` for the
  integer types, :class:`fractions.Fraction` for (S)RATIONAL, and, as
  exifread has it, a one-element ``tuple`` per FLOAT/DOUBLE value; an empty
  list for a count of 0 or of 1000 and more (exifread does not read those).
  A zero denominator gives a :class:`ZeroDenominator` (``n/0``) whose
  ``float()`` raises ZeroDivisionError like exifread's ``Ratio``.
* Entries of an unknown field type, and the tags exifread skips without
  details (0x02BC, 0x927C, 0x9286), are skipped.

Robustness: every offset and count is checked against the file size; entry
counts, chained IFDs and string lengths are capped; an IFD loop ends the
chain as it ends exifread's.  Wherever exifread's behaviour would depend on
bytes past the end of the file (it reads zeros there), on an odd pointer tag
(wrong type, no value) or on a layout this reader does not model, it gives
up: :func:`read_tags` then returns None and the caller uses exifread, so the
result never depends on which reader ran.  :func:`read_tags` never raises.
"""

from __future__ import annotations

import os
import struct
from fractions import Fraction
from typing import Any

__all__ = [
    "KEYS",
    "MAX_ENTRIES",
    "MAX_IFDS",
    "MAX_ASCII",
    "GiveUp",
    "ZeroDenominator",
    "read_tags",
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


#: TIFF field type -> (bytes per value, struct code); ASCII has no code.
_TYPES = {1: (1, "B"), 2: (1, ""), 3: (2, "H"), 4: (4, "I"), 5: (8, "I"), 6: (1, "b"),
          7: (1, "B"), 8: (2, "h"), 9: (4, "i"), 10: (8, "i"), 11: (4, "f"), 12: (8, "d"),
          13: (4, "I")}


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


MAX_ENTRIES = 2048  #: entries of one IFD (real files: tens to a few hundred)


MAX_IFDS = 32  #: IFDs in the chain


MAX_ASCII = 1 << 16  #: bytes of one ASCII value that is kept


_HEAD = 1 << 16  #: bytes read at once from the start of the file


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


class _Reader:
    def __init__(self, fh):
        self.fh = fh
        self.size = os.fstat(fh.fileno()).st_size
        self.head = fh.read(min(self.size, _HEAD))
        if len(self.head) < 8:
            raise GiveUp("shorter than a TIFF header")
        magic = self.head[:4]
        if magic == b"II*\0":
            self.e = "<"
        elif magic == b"MM\0*":
            self.e = ">"
        else:
            raise GiveUp("not a classic TIFF")
        self.out: dict[str, Any] = {}
        self.exif_entry = None
        self.thumb: dict[int, tuple] = {}

    # -- bytes
    def get(self, at: int, n: int) -> bytes:
        end = at + n
        if at < 0 or end > self.size:
            raise GiveUp("past the end of the file")
        if end <= len(self.head):
            return self.head[at:end]
        self.fh.seek(at)
        b = self.fh.read(n)
        if len(b) != n:
            raise GiveUp("short read")
        return b

    def u16(self, at: int) -> int:
        return struct.unpack(self.e + "H", self.get(at, 2))[0]

    def u32(self, at: int) -> int:
        return struct.unpack(self.e + "I", self.get(at, 4))[0]

    # -- structure
    def chain(self) -> list[int]:
        """exifread's ``list_ifd``: follow next-IFD links; a link to itself or a loop ends it."""
        ifds: list[int] = []
        seen = set()
        i = self.u32(4)
        while i:
            if i in seen:
                break
            if len(ifds) >= MAX_IFDS:
                raise GiveUp("too many IFDs")
            seen.add(i)
            ifds.append(i)
            n = self.u16(i)
            nxt = self.u32(i + 2 + 12 * n)
            i = 0 if nxt == i else nxt
        return ifds

    def values(self, typ: int, count: int, at: int):
        """An entry's values as exifread's ``IfdTag.values`` has them."""
        if typ == _ASCII:
            if count == 0:
                return ""
            if count > MAX_ASCII:
                raise GiveUp("ASCII value too long")
            raw = self.get(at, count).split(b"\0", 1)[0]
            try:
                return raw.decode("utf-8")
            except UnicodeDecodeError:
                return raw
        if count == 0 or count >= _EXIFREAD_MAX_COUNT:
            return []
        size, code = _TYPES[typ]
        if typ in _RATIONAL:
            v = struct.unpack(f"{self.e}{2 * count}{code}", self.get(at, 8 * count))
            return [Fraction(v[k], v[k + 1]) if v[k + 1] else ZeroDenominator(v[k])
                    for k in range(0, 2 * count, 2)]
        v = struct.unpack(f"{self.e}{count}{code}", self.get(at, size * count))
        if typ in _FLOAT:
            return [(x,) for x in v]
        return list(v)

    def pointer(self, typ: int, count: int, at: int) -> int:
        if typ not in _POINTER_TYPES or not 0 < count < _EXIFREAD_MAX_COUNT:
            raise GiveUp("odd pointer entry")
        return self.values(typ, count, at)[0]

    def dump(self, ifd: int, name: str, main: bool) -> None:
        """exifread's ``dump_ifd`` for one IFD, keeping only the wanted keys.

        ``main``: the IFD is read with exifread's EXIF_TAGS (the chain and the
        EXIF IFD), where 0x8825 opens the GPS IFD; the GPS IFD is not.
        """
        e = self.e
        n = self.u16(ifd)
        if n > MAX_ENTRIES:
            raise GiveUp("too many IFD entries")
        block = self.get(ifd + 2, 12 * n)
        wanted = _WANTED.get(name)
        for k in range(n):
            tag, typ, count = struct.unpack_from(e + "HHI", block, 12 * k)
            if tag in _IGNORED:
                continue
            spec = _TYPES.get(typ)
            if spec is None:  # exifread skips unknown (and type-0) entries
                continue
            nbytes = count * spec[0]
            at = struct.unpack_from(e + "I", block, 12 * k + 8)[0] if nbytes > 4 else ifd + 10 + 12 * k
            # exifread reads these bytes (zeros past the end, a float short read
            # raises): a file whose entries point outside it is left to exifread.
            if (typ == _ASCII or count < _EXIFREAD_MAX_COUNT) and at + nbytes > self.size:
                raise GiveUp("entry points past the end of the file")
            if main and tag == _GPS_IFD:
                self.dump(self.pointer(typ, count, at), "GPS", main=False)
            elif main and tag == _INTEROP_IFD:
                # exifread reads the Interoperability IFD too; nothing of it is kept,
                # and with an unsigned offset that read cannot fail.
                self.pointer(typ, count, at)
            if name == "Image" and tag == _EXIF_IFD:
                self.exif_entry = (typ, count, at)
            elif name == "Thumbnail" and tag in (_JPEG_OFFSET, _JPEG_LENGTH):
                self.thumb[tag] = (typ, count, at)
            if wanted is not None:
                key = wanted.get(tag)
                if key is not None:
                    self.out[key] = self.values(typ, count, at)

    def run(self) -> dict[str, Any]:
        ifds = self.chain()
        for i, ifd in enumerate(ifds):
            self.dump(ifd, "Image" if i == 0 else "Thumbnail" if i == 1 else f"IFD {i}", main=True)
        if self.exif_entry is not None:
            self.dump(self.pointer(*self.exif_entry), "EXIF", main=True)
        # exifread then copies IFD1's JPEG thumbnail (nothing kept; it must not fail).
        if len(ifds) > 1 and _JPEG_OFFSET in self.thumb and _JPEG_LENGTH in self.thumb:
            off = self.pointer(*self.thumb[_JPEG_OFFSET])
            length = self.pointer(*self.thumb[_JPEG_LENGTH])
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
        with open(path, "rb") as fh:
            return _Reader(fh).run()
    except Exception:  # GiveUp, OSError, struct.error, MemoryError, anything: exifread decides
        return None
