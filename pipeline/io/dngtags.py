"""The DNG raw image's own tags: which IFD holds the raw data, its levels, area and opcode lists.

:mod:`sunshade.io.tifftags` reads the capture metadata (IFD0 and the EXIF
IFD, exactly as exifread names them); a DNG's raw image, though, often sits
in a SubIFD (phones put a preview in IFD0), and its ActiveArea, per-sample
BlackLevel/WhiteLevel, LinearizationTable and the OpcodeList1/2/3 byte
blocks live there.  LibRaw applies the levels and the table but exposes
neither the per-sample white levels nor the opcode lists, so this module
reads them with tifffile (its IFD chain, SubIFDs and tag values; every value
offset checked against the file size), and never raises
(:func:`read_dng_info` returns None for anything it cannot read, and the
decoder goes on without).

The raw IFD (:func:`raw_page`) is the one with ``NewSubfileType == 0``
among IFD0 and its SubIFDs (tag 330), as the DNG specification defines the
main image; :mod:`sunshade.io.partial` reads the same one.

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.7.1.0 (2023), ch. 4 (tags) and ch. 7 (opcodes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from sunshade.io.tifftags import tifffile_messages

__all__ = [
    "CFA_PHOTOMETRIC",
    "LINEAR_RAW_PHOTOMETRIC",
    "MAX_OPCODE_BYTES",
    "DngInfo",
    "damaged_tags",
    "dng_info_of",
    "numbers",
    "raw_page",
    "read_dng_info",
]


CFA_PHOTOMETRIC = 32803


LINEAR_RAW_PHOTOMETRIC = 34892


#: Largest opcode list read [bytes] (LibRaw's own cap).
MAX_OPCODE_BYTES = 4 << 20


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
        return self.photometric == LINEAR_RAW_PHOTOMETRIC


def numbers(tag) -> tuple[float, ...]:
    """A tifffile tag's values as floats; tifffile gives (S)RATIONAL as flat (num, den, ...) pairs.

    A zero denominator is NaN (the callers treat it as a missing value).
    """
    v = tag.value
    if isinstance(v, (bytes, str)):
        raise TypeError(f"tag {tag.code} is not numeric")
    flat = [v] if isinstance(v, (int, float)) else list(v.ravel() if hasattr(v, "ravel") else v)
    if tag.dtype in (5, 10):
        return tuple(flat[i] / flat[i + 1] if flat[i + 1] else math.nan for i in range(0, len(flat) - 1, 2))
    return tuple(float(x) for x in flat)


def _one(tags, code: int, default):
    if code not in tags:
        return default
    v = numbers(tags[code])
    return v[0] if v else default


def raw_page(tf):
    """The main image's page of an open :class:`tifffile.TiffFile`, or None.

    ``NewSubfileType == 0`` in IFD0 or a SubIFD (two levels deep); of several,
    a CFA or LinearRaw one, the largest.  tifffile follows the SubIFDs; it
    does not pick the main image of a DNG (its ``series`` are of another kind).
    """
    found = []

    def visit(page, depth):
        if int(page.tags.valueof(254, 0)) == 0:
            found.append(page)
        if depth < 2:
            for sub in page.pages or ():
                visit(sub, depth + 1)

    for page in tf.pages[:1]:
        visit(page, 0)
    raw = [p for p in found if int(p.photometric) in (CFA_PHOTOMETRIC, LINEAR_RAW_PHOTOMETRIC)]
    if raw:
        return max(raw, key=lambda p: p.imagewidth * p.imagelength)
    return found[0] if found else None


def _info(tf) -> DngInfo | None:
    e0 = tf.pages[0].tags
    if 50706 not in e0:  # DNGVersion: not a DNG
        return None
    page = raw_page(tf)
    if page is None:
        return None
    e = page.tags
    w, h = int(page.imagewidth), int(page.imagelength)
    aa = tuple(int(v) for v in numbers(e[50829]))[:4] if 50829 in e else (0, 0, h, w)
    if len(aa) != 4:
        aa = (0, 0, h, w)
    crop = None
    if 50719 in e and 50720 in e:
        o, s = numbers(e[50719]), numbers(e[50720])
        if len(o) == 2 and len(s) == 2:
            crop = (float(o[0]), float(o[1]), float(s[0]), float(s[1]))
    lists = {}
    for number, code in ((1, 51008), (2, 51009), (3, 51022)):
        if code in e:
            if e[code].valuebytecount > MAX_OPCODE_BYTES:
                return None
            lists[number] = bytes(e[code].value)
    repeat = tuple(int(v) for v in numbers(e[50713]))[:2] if 50713 in e else (1, 1)

    def floats(code):
        return tuple(float(v) for v in numbers(e[code])) if code in e else ()

    return DngInfo(
        orientation=int(_one(e0, 274, 1)),
        photometric=int(_one(e, 262, CFA_PHOTOMETRIC)),
        width=w, height=h, samples_per_pixel=int(_one(e, 277, 1)),
        bits_per_sample=int(_one(e, 258, 16)),
        compression=int(_one(e, 259, 1)),
        tiled=322 in e,
        sample_format=int(_one(e, 339, 1)),
        active_area=aa,  # type: ignore[arg-type]
        black_repeat=repeat if len(repeat) == 2 else (1, 1),  # type: ignore[arg-type]
        black_level=floats(50714), black_delta_h=floats(50715), black_delta_v=floats(50716),
        white_level=floats(50717),
        linearization_table=tuple(int(v) for v in numbers(e[50712])) if 50712 in e else (),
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
    import tifffile

    try:
        with tifffile_messages() as messages, tifffile.TiffFile(path) as tf:
            return dng_info_of(tf, messages)
    except Exception:  # TiffFileError, OSError: the decoder goes on without
        return None


def dng_info_of(tf, messages) -> DngInfo | None:
    """:func:`read_dng_info` of a file already open (a :class:`tifffile.TiffFile`).

    ``messages``: what tifffile logged since it was opened
    (:func:`sunshade.io.tifftags.tifffile_messages`); a tag it dropped makes
    this None.  Never raises.
    """
    try:
        info = _info(tf) if not tf.is_bigtiff else None
    except Exception:  # TiffFileError, OSError, ValueError on odd values: the decoder goes on without
        return None
    return None if damaged_tags(messages) else info


def damaged_tags(messages) -> bool:
    """Whether tifffile dropped a tag it could not read (a value past the end of the file ...).

    tifffile logs such a tag and reads on without it; a missing BlackLevel or
    ActiveArea would then pass for an absent one.  An entry of an unknown type
    is skipped as the TIFF specification says readers should.
    """
    return any("TiffTag" in m and "invalid data type" not in m for m in messages)
