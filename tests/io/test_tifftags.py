"""sunshade.io.tifftags: the stdlib TIFF/DNG tag reader behind read_metadata.

Its contract is exifread's output for the keys sunshade reads
(``tifftags.KEYS``): the same keys, numerically equal values (equal strings),
on every synthetic DNG and TIFF, the real sample DNGs, handcrafted big- and
little-endian files, and every damaged file it does not hand back to exifread;
read_metadata's own contract (never raises, falls back, no exifread on a DNG) is
tests/io/test_exif.py's.
"""

from __future__ import annotations

import math
import random
import struct
from fractions import Fraction
from pathlib import Path

import pytest

from sunshade.io import tifftags
from sunshade.io.exif import read_metadata
from sunshade.io.tifftags import KEYS, ZeroDenominator, read_tags
from tests.conftest import SAMPLES, fuzz_module
from tests.io.conftest import seed_dng, small_mosaic

fuzz = fuzz_module()  # tools/fuzz.py: its seeds and mutators


# --------------------------------------------------------------------------- helpers

def exifread_tags(path, monkeypatch) -> dict:
    """read_metadata's exifread path (the fast reader switched off), restricted to KEYS."""
    with monkeypatch.context() as m:
        m.setattr(tifftags, "read_tags", lambda p: None)
        tags = read_metadata(path)
    return {k: v for k, v in tags.items() if k in KEYS}


def _number(x):
    if isinstance(x, tuple):  # exifread's FLOAT/DOUBLE values
        return tuple(_number(v) for v in x)
    try:
        v = float(x)
    except ZeroDivisionError:
        return ("n/0", str(x))
    return "nan" if math.isnan(v) else v


def _norm(v):
    if isinstance(v, str):
        return ("str", v.strip().strip("\x00"))
    if isinstance(v, bytes):
        return ("bytes", v)
    return ("list", [_number(x) for x in v])


def assert_same(fast: dict, ref: dict, what="") -> None:
    assert set(fast) == set(ref), (what, sorted(set(fast) ^ set(ref)))
    for k in ref:
        assert _norm(fast[k]) == _norm(ref[k]), (what, k, fast[k], ref[k])


def assert_matches_exifread(path, monkeypatch, *, fast_expected=True) -> dict | None:
    fast = read_tags(path)
    if fast_expected:
        assert fast is not None, f"{path}: the fast reader gave up"
    if fast is not None:
        assert_same(fast, exifread_tags(path, monkeypatch), str(path))
    return fast


# --------------------------------------------------------------------------- names

def test_key_names_are_exifreads():
    from exifread.tags.exif import EXIF_TAGS, GPS_TAGS

    for ifd, names in tifftags._WANTED.items():
        table = GPS_TAGS if ifd == "GPS" else EXIF_TAGS
        for tag, key in names.items():
            name = table[tag][0] if tag in table else f"Tag 0x{tag:04X}"
            assert key == f"{ifd} {name}"
            # no other tag carries the same name (it would overwrite this one)
            assert [t for t, v in table.items() if v[0] == name] in ([tag], [])
    # the callers' keys this reader knows of
    for key in ("Image Make", "Image Model", "Image Tag 0xC614", "EXIF DateTimeOriginal",
                "EXIF OffsetTimeOriginal", "EXIF ExposureTime", "EXIF FNumber", "EXIF ISOSpeedRatings",
                "GPS GPSLatitude", "GPS GPSAltitudeRef", "Image CFAPattern", "Image Tag 0xC621",
                "Image Tag 0xC65B", "Image StripByteCounts", "Image SamplesPerPixel"):
        assert key in KEYS


# --------------------------------------------------------------------------- synthetic files

@pytest.mark.parametrize("camera", ["canon-eos-5d-mark-ii", "nikon-d3", "gopro-hero6", "generic-16bit"])
@pytest.mark.parametrize("cfa", ["RGGB", "GBRG"])
@pytest.mark.parametrize("gps", [None, {"latitude": -33.9, "longitude": -118.4, "altitude": -3.5},
                                 {"latitude": 51.48, "longitude": 0.0}])
def test_synthetic_dngs_match_exifread(tmp_path, monkeypatch, camera, cfa, gps):
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.writers import write_dng

    cam = get_camera(camera).with_options(cfa=cfa)
    exp = Exposure(exposure_time_s=1 / 320, f_number=5.6, iso=400)
    p = write_dng(tmp_path / "x.dng", small_mosaic(), cam, exp, gps=gps,
                  datetime_original="2023-03-04 05:06:07", offset_time="-07:00")
    fast = assert_matches_exifread(p, monkeypatch)
    assert fast["Image Make"] == cam.make and fast["EXIF OffsetTimeOriginal"] == "-07:00"
    assert ("GPS GPSLatitude" in fast) == (gps is not None)


def test_generated_pair_in_every_format(tmp_path, monkeypatch):
    from sunshade import synthetic

    synthetic.make_pair(tmp_path, formats="dng,tiff,tiff-float,jpeg,exr", noise="none", seed=2,
                        size=(48, 32), gps={"latitude": 37.4, "longitude": -122.2, "altitude": 30})
    for name in ("lit.dng", "shadow.dng", "lit.tif", "shadow.float.tif"):
        fast = assert_matches_exifread(tmp_path / name, monkeypatch)
        assert "EXIF ExposureTime" in fast or "Image ExposureTime" in fast, name
    # Not TIFF: exifread reads them.
    assert read_tags(tmp_path / "lit.jpg") is None and read_tags(tmp_path / "lit.exr") is None
    assert "EXIF ExposureTime" in read_metadata(tmp_path / "lit.jpg")


def test_fuzz_seeds_match_exifread(tmp_path, monkeypatch):
    seeds = fuzz.make_seeds(tmp_path)
    for role in ("dng", "dng16", "tif", "tiff-f32-nan"):
        assert_matches_exifread(seeds[role], monkeypatch)
    for role in ("jpg", "exr"):
        assert read_tags(seeds[role]) is None


@pytest.mark.parametrize("name", ["gopro-hero6-walkway.dng", "blackmagic-pocket4k-lake.dng"])
def test_real_sample_dngs_match_exifread(monkeypatch, name):
    p = SAMPLES / name
    if not p.is_file():
        pytest.skip(f"../shared/samples/{name} is not present")
    fast = assert_matches_exifread(p, monkeypatch)
    assert "Image Tag 0xC621" in fast and "Image Tag 0xC614" in fast


# --------------------------------------------------------------------------- handcrafted files

_CODES = {1: "B", 3: "H", 4: "I", 5: "I", 6: "b", 7: "B", 8: "h", 9: "i", 10: "i", 11: "f", 12: "d",
          13: "I"}
_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 6: 1, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8, 13: 4}


class TiffBuilder:
    """A classic TIFF, IFD by IFD, in either byte order; entries are (tag, type, values[, count])."""

    def __init__(self, endian: str):
        self.e = endian
        self.buf = bytearray(b"II*\0" if endian == "<" else b"MM\0*") + bytes(4)

    def payload(self, typ, values) -> bytes:
        if typ == 2:
            return values if isinstance(values, bytes) else values.encode() + b"\0"
        if isinstance(values, bytes):
            return values
        flat = [x for v in values for x in (v if typ in (5, 10) else (v,))]
        return struct.pack(f"{self.e}{len(flat)}{_CODES[typ]}", *flat)

    def ifd(self, entries, next_ifd=0) -> int:
        if len(self.buf) % 2:
            self.buf += b"\0"
        at = len(self.buf)
        data_at = at + 2 + 12 * len(entries) + 4
        head = struct.pack(self.e + "H", len(entries))
        extra = b""
        for entry in entries:
            tag, typ, values = entry[:3]
            body = self.payload(typ, values)
            count = entry[3] if len(entry) > 3 else len(body) // _SIZES.get(typ, 1)
            if len(body) <= 4:
                head += struct.pack(self.e + "HHI", tag, typ, count) + body.ljust(4, b"\0")
            else:
                head += struct.pack(self.e + "HHII", tag, typ, count, data_at + len(extra))
                extra += body + b"\0" * (len(body) % 2)
        self.buf += head + struct.pack(self.e + "I", next_ifd) + extra
        return at

    def patch_next(self, ifd: int, next_ifd: int) -> None:
        n = struct.unpack_from(self.e + "H", self.buf, ifd)[0]
        struct.pack_into(self.e + "I", self.buf, ifd + 2 + 12 * n, next_ifd)

    def finish(self, path: Path, first: int) -> Path:
        struct.pack_into(self.e + "I", self.buf, 4, first)
        path.write_bytes(bytes(self.buf))
        return path


def handcrafted(path: Path, endian: str, *, variant: int = 0) -> Path:
    b = TiffBuilder(endian)
    gps = b.ifd([(1, 2, "S"), (2, 5, [(33, 1), (52, 1), (1234, 100)]), (3, 2, "W"),
                 (4, 5, [(151, 1), (12, 1), (0, 0)]), (5, 1, [1]), (6, 5, [(0, 0)])])
    gps2 = b.ifd([(1, 2, "N"), (2, 5, [(10, 1), (20, 1), (30, 1)]), (6, 5, [(125, 10)])])
    interop = b.ifd([(1, 2, "R98")])
    exif = [(0x829A, 5, [(1, 4000)]), (0x829D, 5, [(28, 10)]), (0x8827, 3, [200]),
            (0x8832, 4, [250]), (0x9003, 2, "2024:01:02 03:04:05"), (0x9010, 2, "+05:30"),
            (0x9011, 2, "+05:45"), (0xA005, 4, [interop])]
    if variant == 1:
        exif.append((0x8825, 4, [gps2]))  # a GPS IFD opened from the EXIF IFD wins
    exif_at = b.ifd(exif)
    thumb_data = len(b.buf)
    b.buf += b"\xff\xd8\xff\xd9"
    ifd2 = b.ifd([(0x010F, 2, "third IFD"), (0x8825, 4, [gps2])] if variant == 2 else
                 [(0x010F, 2, "third IFD")])
    ifd1 = b.ifd([(0x0103, 3, [6]), (0x010F, 2, "thumb make"), (0x0201, 4, [thumb_data]),
                  (0x0202, 4, [4])], next_ifd=ifd2)
    ifd0 = [
        (0x0100, 3, [16]), (0x0101, 4, [12]), (0x0102, 3, [16]), (0x0103, 3, [1]),
        (0x0106, 3, [32803]), (0x010F, 2, "Big Endian Optics"), (0x0110, 2, b"\xff\xfeNot UTF-8\0"),
        (0x0115, 3, [1]), (0x0117, 4, [384] * 1200), (0x0132, 2, b"", 0),
        (0x828E, 1, bytes([1, 0, 2, 1])), (0x829A, 12, [0.002]), (0x829D, 11, [8.0, 2.5]),
        (0x8827, 3, [100, 200]), (0x9003, 2, "2024:01:02 03:04:05\0junk"),
        (0x8769, 4, [exif_at]), (0x8825, 3, [gps]),
        (0xC614, 2, "Handcrafted Cam"), (0xC616, 1, bytes([0, 1, 2])),
        (0xC621, 10, [(9000, 10000), (-3000, 10000), (-500, 10000), (-4000, 10000), (12000, 10000),
                      (1000, 10000), (-200, 10000), (1500, 10000), (6000, 10000)]),
        (0xC622, 10, [(1, 1), (0, 1), (0, 1), (0, 1), (1, 1), (0, 1), (0, 1), (0, 1), (1, 1)]),
        (0xC623, 10, [(11, 10)] * 9), (0xC624, 10, [(-7, -2)] * 9),
        (0xC627, 5, [(1, 1), (3, 2), (0, 0)]), (0xC65A, 3, [17]), (0xC65B, 3, [21]),
        (0x9286, 7, b"ignored user comment"), (0x1234, 99, b"\0" * 8),  # skipped: ignored, bad type
    ]
    if variant == 3:
        # a repeated tag: the last entry of a known type wins
        ifd0 += [(0x010F, 2, "second make"), (0x0110, 99, b"bad type")]
    b.patch_next(b.ifd([]), 0)  # an empty IFD nobody points at
    first = b.ifd(sorted(ifd0, key=lambda e: e[0]), next_ifd=ifd1)
    return b.finish(path, first)


@pytest.mark.parametrize("endian", ["<", ">"])
@pytest.mark.parametrize("variant", [0, 1, 2, 3])
def test_handcrafted_tiff_matches_exifread(tmp_path, monkeypatch, endian, variant):
    p = handcrafted(tmp_path / "h.tif", endian, variant=variant)
    fast = assert_matches_exifread(p, monkeypatch)
    assert fast["Image Make"] == ("second make" if variant == 3 else "Big Endian Optics")
    assert fast["Image Model"] == b"\xff\xfeNot UTF-8"  # not UTF-8: bytes, as exifread
    assert fast["Image DateTime"] == "" and fast["Image DateTimeOriginal"] == "2024:01:02 03:04:05"
    assert fast["Image StripByteCounts"] == []  # 1000 values or more: exifread reads none
    assert [float(x) for x in fast["Image Tag 0xC621"]][:2] == [0.9, -0.3]
    assert float(fast["Image Tag 0xC624"][0]) == 3.5
    assert fast["Image ExposureTime"] == [(0.002,)]  # FLOAT/DOUBLE: one-element tuples
    assert fast["EXIF ExposureTime"] == [Fraction(1, 4000)]
    assert fast["EXIF OffsetTimeOriginal"] == "+05:45"
    if variant in (0, 3):
        assert isinstance(fast["GPS GPSAltitude"][0], ZeroDenominator)
        assert str(fast["GPS GPSAltitude"][0]) == "0/0"
    else:  # the second GPS IFD (from the EXIF IFD or from IFD 2) overwrote the first one's keys
        assert fast["GPS GPSAltitude"] == [12.5] and fast["GPS GPSLongitudeRef"] == "W"
    with pytest.raises(ZeroDivisionError):
        float(fast["Image Tag 0xC627"][2])
    assert fast["GPS GPSLatitudeRef"] == ("N" if variant in (1, 2) else "S")
    assert "Thumbnail Make" not in fast and "Image Tag 0x1234" not in fast


def test_zero_denominators_read_as_missing(tmp_path):
    from sunshade.image.exposure import exposure_from_exif
    from sunshade.io.exif import capture_metadata

    tags = read_tags(handcrafted(tmp_path / "h.tif", ">"))
    meta = capture_metadata(tags)
    # latitude 33 52' 12.34" S, longitude has a 0/0 seconds field: no position at all
    assert "gps_latitude_deg" not in meta and meta["make"] == "Big Endian Optics"
    assert exposure_from_exif(tags).exposure_time_s == 1 / 4000


# --------------------------------------------------------------------------- damaged files

def _check_damaged(path: Path, monkeypatch, what: str, *, fallback: bool = True) -> bool:
    """The fast reader gives up or agrees with exifread; read_metadata returns a dict.

    ``fallback=False``: skip read_metadata where the fast reader gave up (that
    is exifread alone, which tests/cli/test_hostile.py covers; slow on mutants).
    """
    fast = read_tags(path)
    if fast is not None:
        assert_same(fast, exifread_tags(path, monkeypatch), what)
        assert_same(read_metadata(path), fast, what)
    elif fallback:
        assert isinstance(read_metadata(path), dict), what
    return fast is not None


def test_truncated_files(tmp_path, monkeypatch):
    seed = seed_dng(tmp_path)
    data = seed.read_bytes()
    p = tmp_path / "cut.dng"
    cuts = sorted(set(range(0, 300)) | set(range(300, len(data) - 300, 11))
                  | set(range(len(data) - 300, len(data))))
    fast = 0
    for cut in cuts:
        p.write_bytes(data[:cut])
        fast += _check_damaged(p, monkeypatch, f"cut at {cut}")
    # the sub-IFDs are at the end: a file cut anywhere before it is left to exifread
    assert fast == 0


def test_byte_flips_in_the_header(tmp_path, monkeypatch):
    seed = seed_dng(tmp_path)
    data = seed.read_bytes()
    tail = len(data) - 400
    rng = random.Random(5)
    p = tmp_path / "flip.dng"
    for i in range(400):
        buf = bytearray(data)
        for _ in range(rng.choice((1, 2, 4))):
            at = rng.randrange(0, 600) if rng.random() < 0.6 else rng.randrange(tail, len(data))
            buf[at] ^= 1 << rng.randrange(8)
        p.write_bytes(bytes(buf))
        _check_damaged(p, monkeypatch, f"flip {i}")


def test_fuzzer_mutants(tmp_path, monkeypatch):
    seeds = fuzz.make_seeds(tmp_path / "seeds")
    rng = random.Random(11)
    mutator = fuzz.Mutator(rng)
    n_fast = 0
    for role in ("dng", "dng16", "tif"):
        data = seeds[role].read_bytes()
        fields = fuzz.fields_for(seeds[role], data)
        p = tmp_path / f"mutant{seeds[role].suffix}"
        for i in range(200):
            mutant, note = mutator.mutate(data, fields, "image")
            p.write_bytes(mutant)
            n_fast += _check_damaged(p, monkeypatch, f"{role}: {note}", fallback=i % 10 == 0)
    assert n_fast > 200  # most mutants leave the metadata readable


def _entries(data: bytes, ifd: int, e="<"):
    n = struct.unpack_from(e + "H", data, ifd)[0]
    return n, [ifd + 2 + 12 * k for k in range(n)]


def _entry_of(data: bytes, ifd: int, tag: int) -> int:
    for at in _entries(data, ifd)[1]:
        if struct.unpack_from("<H", data, at)[0] == tag:
            return at
    raise KeyError(tag)


@pytest.mark.parametrize("case", ["self-loop", "ifd1-back-to-ifd0", "exif-is-ifd0", "gps-is-exif",
                                  "exif-at-zero", "entry-count-ffff", "count-ffffffff",
                                  "pointer-ffffffff", "exif-pointer-rational", "gps-count-0",
                                  "long-chain", "first-ifd-past-end", "ascii-huge"])
def test_structural_damage(tmp_path, monkeypatch, case):
    seed = seed_dng(tmp_path)
    buf = bytearray(seed.read_bytes())
    ifd0 = struct.unpack_from("<I", buf, 4)[0]
    n0, ents = _entries(buf, ifd0)
    next_at = ifd0 + 2 + 12 * n0
    exif_entry, gps_entry = _entry_of(buf, ifd0, 0x8769), _entry_of(buf, ifd0, 0x8825)
    exif = struct.unpack_from("<I", buf, exif_entry + 8)[0]
    gives_up = True
    if case == "self-loop":
        struct.pack_into("<I", buf, next_at, ifd0)
        gives_up = False
    elif case == "ifd1-back-to-ifd0":
        # IFD0 -> EXIF IFD (as IFD1) -> IFD0: a loop
        struct.pack_into("<I", buf, next_at, exif)
        n1 = struct.unpack_from("<H", buf, exif)[0]
        struct.pack_into("<I", buf, exif + 2 + 12 * n1, ifd0)
        gives_up = False
    elif case == "exif-is-ifd0":
        struct.pack_into("<I", buf, exif_entry + 8, ifd0)
        gives_up = False
    elif case == "gps-is-exif":
        struct.pack_into("<I", buf, gps_entry + 8, exif)
        gives_up = False
    elif case == "exif-at-zero":
        struct.pack_into("<I", buf, exif_entry + 8, 0)
    elif case == "entry-count-ffff":
        struct.pack_into("<H", buf, ifd0, 0xFFFF)
    elif case == "count-ffffffff":
        # exifread reads no value of a count >= 1000: an empty list, from both readers
        struct.pack_into("<I", buf, _entry_of(buf, ifd0, 0xC621) + 4, 0xFFFFFFFF)
        gives_up = False
    elif case == "pointer-ffffffff":
        struct.pack_into("<I", buf, _entry_of(buf, ifd0, 0xC621) + 8, 0xFFFFFFFF)
    elif case == "exif-pointer-rational":
        struct.pack_into("<H", buf, exif_entry + 2, 5)
    elif case == "gps-count-0":
        struct.pack_into("<I", buf, gps_entry + 4, 0)
    elif case == "long-chain":
        # 40 empty IFDs chained after IFD0
        at = len(buf) + (len(buf) % 2)
        buf += b"\0" * (len(buf) % 2)
        struct.pack_into("<I", buf, next_at, at)
        for k in range(40):
            buf += struct.pack("<HI", 0, at + 6 if k < 39 else 0)
            at += 6
    elif case == "first-ifd-past-end":
        struct.pack_into("<I", buf, 4, len(buf) + 10)
    elif case == "ascii-huge":
        at = _entry_of(buf, ifd0, 0x010F)
        struct.pack_into("<I", buf, at + 4, 0x7FFFFFFF)
    p = tmp_path / "damaged.dng"
    p.write_bytes(bytes(buf))
    assert _check_damaged(p, monkeypatch, case) is not gives_up


