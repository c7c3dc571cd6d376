"""The DNG raw image's own tags: which IFD holds the raw data, its levels, area and opcode lists.

:mod:`sunshade.io.tifftags` reads the capture metadata (IFD0 and the EXIF
IFD, exactly as exifread names them); a DNG's raw image, though, often sits
in a SubIFD (phones put a preview in IFD0), and its ActiveArea, per-sample
BlackLevel/WhiteLevel, LinearizationTable and the OpcodeList1/2/3 byte
blocks live there.  LibRaw applies the levels and the table but exposes
neither the per-sample white levels nor the opcode lists, so this module
reads them: stdlib only, about a millisecond, every offset checked against
the file size, and never an exception (:func:`read_dng_info` returns None
for anything it cannot read, and the decoder goes on without).

The raw IFD is the one with ``NewSubfileType == 0`` among IFD0 and its
SubIFDs (tag 330), as the DNG specification defines the main image.

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.7.1.0 (2023), ch. 4 (tags) and ch. 7 (opcodes).
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field

__all__ = [
    "MAX_OPCODE_BYTES",
    "DngInfo",
    "read_dng_info",
]


#: Largest opcode list read [bytes] (LibRaw's own cap).
MAX_OPCODE_BYTES = 4 << 20


_TYPES = {1: (1, "B"), 2: (1, "s"), 3: (2, "H"), 4: (4, "I"), 5: (8, "I"), 6: (1, "b"), 7: (1, "B"),
          8: (2, "h"), 9: (4, "i"), 10: (8, "i"), 11: (4, "f"), 12: (8, "d"), 13: (4, "I")}


_MAX_VALUES = 1 << 20  #: values of one numeric entry (a LinearizationTable has at most 65536)


@dataclass(frozen=True)
class DngInfo:
    """What a DNG says about its raw image (tags of the raw IFD, Orientation of IFD0).

    Attributes
    ----------
    orientation
        EXIF/TIFF Orientation of IFD0 [1–8] (1 when absent).
    photometric
        PhotometricInterpretation of the raw IFD: 32803 CFA, 34892 LinearRaw.
    width, height
        Size of the stored raw image [px].
    samples_per_pixel
        1 for CFA, 3 (or 4) for LinearRaw.
    bits_per_sample
        Bits of each stored sample.
    compression
        TIFF Compression code (1 none, 7 JPEG, 8 Deflate, 34892 lossy JPEG ...).
    tiled
        The raw data are stored in tiles.
    sample_format
        TIFF SampleFormat (1 unsigned integer, 3 IEEE float).
    active_area
        (top, left, bottom, right) [px] of the ActiveArea; the whole image when absent.
    black_repeat
        BlackLevelRepeatDim (rows, columns).
    black_level
        BlackLevel values, ``rows x columns x samples`` (sample fastest) [DN].
    black_delta_h, black_delta_v
        BlackLevelDeltaH/V per column/row of the ActiveArea [DN], or empty.
    white_level
        WhiteLevel, one per sample [DN] (empty when absent).
    linearization_table
        LinearizationTable, or empty.
    default_crop
        (origin x, origin y, width, height) of the DefaultCrop [px], or None.
    opcode_lists
        {1: bytes, 2: bytes, 3: bytes} of the opcode lists present.
    """

    orientation: int = 1
    photometric: int = 32803
    width: int = 0
    height: int = 0
    samples_per_pixel: int = 1
    bits_per_sample: int = 16
    compression: int = 1
    tiled: bool = False
    sample_format: int = 1
    active_area: tuple[int, int, int, int] = (0, 0, 0, 0)
    black_repeat: tuple[int, int] = (1, 1)
    black_level: tuple[float, ...] = ()
    black_delta_h: tuple[float, ...] = ()
    black_delta_v: tuple[float, ...] = ()
    white_level: tuple[float, ...] = ()
    linearization_table: tuple[int, ...] = ()
    default_crop: tuple[float, float, float, float] | None = None
    opcode_lists: dict[int, bytes] = field(default_factory=dict)

    @property
    def linear_raw(self) -> bool:
        """PhotometricInterpretation LinearRaw (34892): demosaiced camera RGB."""
        return self.photometric == 34892


class _Bad(Exception):
    pass


class _File:
    def __init__(self, fh):
        self.fh = fh
        self.size = os.fstat(fh.fileno()).st_size
        head = self.get(0, 8)
        if head[:4] == b"II*\0":
            self.e = "<"
        elif head[:4] == b"MM\0*":
            self.e = ">"
        else:
            raise _Bad("not a classic TIFF")
        self.ifd0 = struct.unpack(self.e + "I", head[4:8])[0]

    def get(self, at: int, n: int) -> bytes:
        if at < 0 or n < 0 or at + n > self.size:
            raise _Bad("past the end")
        self.fh.seek(at)
        b = self.fh.read(n)
        if len(b) != n:
            raise _Bad("short read")
        return b

    def entries(self, ifd: int) -> dict[int, tuple[int, int, int]]:
        """{tag: (type, count, value offset)} of one IFD."""
        n = struct.unpack(self.e + "H", self.get(ifd, 2))[0]
        if n > 4096:
            raise _Bad("too many entries")
        block = self.get(ifd + 2, 12 * n)
        out = {}
        for k in range(n):
            tag, typ, count = struct.unpack_from(self.e + "HHI", block, 12 * k)
            spec = _TYPES.get(typ)
            if spec is None:
                continue
            nbytes = count * spec[0]
            at = struct.unpack_from(self.e + "I", block, 12 * k + 8)[0] if nbytes > 4 \
                else ifd + 10 + 12 * k
            out[tag] = (typ, count, at)
        return out

    def raw_bytes(self, entry, limit: int) -> bytes:
        typ, count, at = entry
        n = count * _TYPES[typ][0]
        if n > limit:
            raise _Bad("value too large")
        return self.get(at, n)

    def numbers(self, entry) -> tuple:
        typ, count, at = entry
        if count > _MAX_VALUES or typ == 2:
            raise _Bad("not numeric")
        size, code = _TYPES[typ]
        if typ in (5, 10):
            v = struct.unpack(f"{self.e}{2 * count}{code}", self.get(at, 8 * count))
            return tuple(v[k] / v[k + 1] if v[k + 1] else float("nan") for k in range(0, 2 * count, 2))
        return struct.unpack(f"{self.e}{count}{code}", self.get(at, size * count))


def _one(f: _File, e: dict, tag: int, default):
    if tag not in e:
        return default
    v = f.numbers(e[tag])
    return v[0] if v else default


def _raw_ifd(f: _File, e0: dict) -> dict:
    """The entries of the main image: NewSubfileType 0 among IFD0 and its SubIFDs."""
    if _one(f, e0, 254, 0) == 0:
        return e0
    if 330 in e0:
        for off in f.numbers(e0[330])[:16]:
            e = f.entries(int(off))
            if _one(f, e, 254, 0) == 0:
                return e
    raise _Bad("no main image IFD")


def _info(f: _File) -> DngInfo:
    e0 = f.entries(f.ifd0)
    if 50706 not in e0:  # DNGVersion: not a DNG
        raise _Bad("no DNGVersion")
    e = _raw_ifd(f, e0)
    w, h = int(_one(f, e, 256, 0)), int(_one(f, e, 257, 0))
    spp = int(_one(f, e, 277, 1))
    aa = tuple(int(v) for v in f.numbers(e[50829]))[:4] if 50829 in e else (0, 0, h, w)
    if len(aa) != 4:
        aa = (0, 0, h, w)
    crop = None
    if 50719 in e and 50720 in e:
        o, s = f.numbers(e[50719]), f.numbers(e[50720])
        if len(o) == 2 and len(s) == 2:
            crop = (float(o[0]), float(o[1]), float(s[0]), float(s[1]))
    lists = {}
    for number, tag in ((1, 51008), (2, 51009), (3, 51022)):
        if tag in e:
            lists[number] = f.raw_bytes(e[tag], MAX_OPCODE_BYTES)
    repeat = tuple(int(v) for v in f.numbers(e[50713]))[:2] if 50713 in e else (1, 1)
    return DngInfo(
        orientation=int(_one(f, e0, 274, 1)),
        photometric=int(_one(f, e, 262, 32803)),
        width=w, height=h, samples_per_pixel=spp,
        bits_per_sample=int(_one(f, e, 258, 16)),
        compression=int(_one(f, e, 259, 1)),
        tiled=322 in e,
        sample_format=int(_one(f, e, 339, 1)),
        active_area=aa,  # type: ignore[arg-type]
        black_repeat=repeat if len(repeat) == 2 else (1, 1),  # type: ignore[arg-type]
        black_level=tuple(float(v) for v in f.numbers(e[50714])) if 50714 in e else (),
        black_delta_h=tuple(float(v) for v in f.numbers(e[50715])) if 50715 in e else (),
        black_delta_v=tuple(float(v) for v in f.numbers(e[50716])) if 50716 in e else (),
        white_level=tuple(float(v) for v in f.numbers(e[50717])) if 50717 in e else (),
        linearization_table=tuple(int(v) for v in f.numbers(e[50712])) if 50712 in e else (),
        default_crop=crop,
        opcode_lists=lists,
    )


def read_dng_info(path) -> DngInfo | None:
    """The raw image's tags of a DNG (:class:`DngInfo`), or None.

    Parameters
    ----------
    path
        The file [file path].

    Returns
    -------
    DngInfo or None
        None when the file is not a classic-TIFF DNG or its structure cannot
        be read (damaged, truncated); never raises.
    """
    try:
        with open(path, "rb") as fh:
            return _info(_File(fh))
    except Exception:  # _Bad, OSError, struct.error, MemoryError: the decoder goes on without
        return None
