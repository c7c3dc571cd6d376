"""Fuzz the file readers, the config loader and the command line, isolated
from the C decoders.

``python tools/fuzz.py --seconds 600`` (``make fuzz``) mutates small synthetic
seed files — DNG, OpenEXR (float and half), TIFF (uint16, float32 with NaN and
Inf), JPEG, TOML configs, and ``sunshade solve`` argument lists over those
images — and runs each mutant through :func:`read_image` plus
a whole-frame :func:`measure`, through
:func:`sunshade.app.config.load_config`, or through :func:`sunshade.cli.run`
(where any exit code but 70 is fine, with one line on stderr).

LibRaw and OpenImageIO are C/C++: a mutant can crash or hang them, so the
fuzzer never decodes in its own process.  A fork server (this file run with
``--worker``) imports the decoders once and forks one child per input; the
child runs under ``RLIMIT_AS`` (memory) and is killed after a timeout.  Each
outcome is classified:

``ok``       decoded and measured;
``error``    a clean :class:`~sunshade.errors.SunshadeError` (what we want for bad input);
``bug``      any other Python exception, or a message that is not one line: our code is wrong;
``crash``    the child died from a signal (LibRaw/OIIO memory-safety bug, or C++ abort on OOM);
``hang``     the child exceeded the timeout.

``bug``, ``crash`` and ``hang`` inputs are saved (one per distinct signature)
under ``--out`` with a ``.json`` sidecar; the ones we fixed are copied to
``tests/data/fuzz-regressions/`` and replayed by ``tests/cli/test_hostile.py``.

Mutation engine: deterministic (``random.Random(seed)``, so a run is
reproducible from ``--seed``), with structure-aware mutators that know where
the TIFF/DNG tags, the EXR header attributes and the JPEG frame header live
(dimensions, bit depth, CFA pattern, black/white level, exposure time, data
offsets), plus bit flips, truncations and chunk edits.  Not atheris: its
coverage feedback cannot see the forked children that do the decoding (and
``atheris.Mutate`` only works inside ``atheris.Fuzz``), and the C decoders it
would need to instrument are prebuilt wheels.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
REGRESSIONS = ROOT / "tests" / "data" / "fuzz-regressions"

#: The decode target refuses frames over this many megapixels, so a mutated
#: header can never make a child allocate more than ~50 MB of pixels.
FUZZ_MAX_MEGAPIXELS = 4.0
DEFAULT_TIMEOUT_S = 15.0
DEFAULT_MEMORY_MB = 768

FAILURE_STATUSES = ("bug", "crash", "hang")

# --------------------------------------------------------------------------- seeds

_CONFIG_SEEDS = [
    b'sun_sky_ratio = 300000\nsun_zenith = 30.0\nsky_view_factor = 1.0\n'
    b'lit_roi = "0,0,32,24"\nshadow_roi = [32, 24, 32, 24]\nbootstrap = 200\n',
    b'[solve]\nsun-sky-ratio = 250000.0\nsun_sky_ratio_sigma = 0.2\nexposure_time = 0.002\n'
    b'f_number = 8\niso = 100\nclip_threshold = 0.98\nconfidence = 0.9\nseed = 3\n'
    b'colourspace = "sRGB"\nmax_megapixels = 50\n[batch]\nworkers = 2\n',
]


def _smooth_rgb(h: int, w: int, seed: int):
    import numpy as np

    # Smooth content compresses well, which keeps the seeds (and every mutant) small.
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    rng = np.random.default_rng(seed)
    base = 0.05 + 0.4 * (x / w)[..., None] * np.array([1.0, 0.8, 0.6], np.float32)
    base[y >= h // 2] *= 0.2
    return (base + rng.normal(0, 0.002, base.shape)).astype(np.float32)


def _write_oiio(path: Path, pixels, fmt: str, attrs: dict) -> None:
    import OpenImageIO as oiio

    tdesc = {"float32": oiio.FLOAT, "float16": oiio.HALF, "uint16": oiio.UINT16,
             "uint8": oiio.UINT8}[str(pixels.dtype)]
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], tdesc)
    for k, v in attrs.items():
        spec.attribute(k, v)
    out = oiio.ImageOutput.create(fmt)
    if out is None or not out.open(str(path), spec) or not out.write_image(pixels):
        raise OSError(f"cannot write seed {path}: {oiio.geterror()}")
    out.close()


def _write_dng_fallback(path: Path, mosaic, *, black: int, white: int, cfa: bytes) -> None:
    import tifffile

    tags = [
        (271, "s", 0, "Canon", True), (272, "s", 0, "Canon EOS 5D Mark II", True),
        (33421, "H", 2, (2, 2), True), (33422, "B", 4, cfa, True),
        (33434, "2I", 1, (1, 500), True), (33437, "2I", 1, (8, 1), True),
        (34855, "H", 1, 100, True), (50706, "B", 4, bytes([1, 4, 0, 0]), True),
        (50708, "s", 0, "sunshade fuzz seed", True), (50710, "B", 3, bytes([0, 1, 2]), True),
        (50714, "I", 1, black, True), (50717, "I", 1, white, True),
        (50721, "2i", 9, (4716, 10000, 603, 10000, -830, 10000, -7798, 10000, 15474, 10000,
                          2480, 10000, -1496, 10000, 1937, 10000, 6651, 10000), True),
        (50778, "H", 1, 21, True),
    ]
    tifffile.imwrite(path, mosaic, photometric=tifffile.PHOTOMETRIC.CFA, compression=None,
                     metadata=None, extratags=tags, rowsperstrip=mosaic.shape[0])


def make_seeds(outdir) -> dict[str, Path]:
    """Write the seed corpus (a few KB each) into ``outdir``.

    Returns ``{role: path}`` with roles ``dng`` (RGGB, one black level),
    ``dng16`` (BGGR, 16-bit, per-site black levels), ``exr`` (float),
    ``exr-half-nan``, ``tif`` (uint16), ``tiff-f32-nan``, ``jpg``, ``toml0``, ``toml1``,
    and ``argv0``, ``argv1`` (JSON lists of ``sunshade`` arguments over the seed images).
    """
    import numpy as np

    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    h, w = 48, 64
    rgb = _smooth_rgb(h, w, 0)
    rgb_bad = rgb.copy()
    rgb_bad[0:4, 0:4] = np.nan
    rgb_bad[4:6, 0:3] = np.inf
    rng = np.random.default_rng(1)
    seeds = {}
    try:
        from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
        from sunshade.synthetic.writers import (
            exposure_attributes,
            write_dng,
            write_exr,
            write_jpeg,
            write_tiff,
        )
    except ImportError:  # the synthetic package is optional for the fuzzer
        write_dng = None
    if write_dng is not None:
        exp = DEFAULT_EXPOSURE
        attrs = exposure_attributes(exp)
        for role, name in (("dng", "canon-eos-5d-mark-ii"), ("dng16", "generic-16bit")):
            cam = get_camera(name)
            lo = max(cam.black_per_site) + 50
            hi = lo + (cam.white_level - lo) // 2
            mosaic = rng.integers(lo, hi, size=(h, w)).astype(np.uint16)
            seeds[role] = write_dng(out / f"seed-{name}.dng", mosaic, cam, exp,
                                    gps={"latitude": 51.48, "longitude": 0.0, "altitude": 10})
        seeds["exr"] = write_exr(out / "seed-float.exr", rgb, attributes=attrs)
        seeds["exr-half-nan"] = write_exr(out / "seed-half-nan.exr", rgb_bad, half=True)
        seeds["tif"] = write_tiff(out / "seed-u16.tif", rgb, attributes=attrs)
        seeds["tiff-f32-nan"] = write_tiff(out / "seed-f32-nan.tiff", rgb_bad, dtype="float32")
        seeds["jpg"] = write_jpeg(out / "seed.jpg", rgb, quality=80, attributes=attrs)
    else:
        mosaic = rng.integers(1100, 8000, size=(h, w)).astype(np.uint16)
        seeds["dng"] = out / "seed-rggb.dng"
        seeds["dng16"] = out / "seed-bggr.dng"
        seeds["exr"] = out / "seed-float.exr"
        seeds["exr-half-nan"] = out / "seed-half-nan.exr"
        seeds["tif"] = out / "seed-u16.tif"
        seeds["tiff-f32-nan"] = out / "seed-f32-nan.tiff"
        seeds["jpg"] = out / "seed.jpg"
        _write_dng_fallback(seeds["dng"], mosaic, black=1024, white=15600, cfa=bytes([0, 1, 1, 2]))
        _write_dng_fallback(seeds["dng16"], mosaic, black=1024, white=15600, cfa=bytes([2, 1, 1, 0]))
        exif = {"ExposureTime": 0.002, "FNumber": 8.0, "Exif:ISOSpeedRatings": 100}
        _write_oiio(seeds["exr"], rgb, "openexr", {"compression": "zip", **exif})
        _write_oiio(seeds["exr-half-nan"], rgb_bad.astype(np.float16), "openexr",
                    {"compression": "piz"})
        _write_oiio(seeds["tif"], np.rint(np.clip(rgb, 0, 1) * 65535).astype(np.uint16),
                    "tiff", {"compression": "zip", **exif})
        _write_oiio(seeds["tiff-f32-nan"], rgb_bad, "tiff", {"compression": "none"})
        _write_oiio(seeds["jpg"], np.rint(np.clip(rgb, 0, 1) ** (1 / 2.2) * 255).astype(np.uint8),
                    "jpeg", {"Compression": "jpeg:80", **exif})
    for i, text in enumerate(_CONFIG_SEEDS):
        seeds[f"toml{i}"] = out / f"seed-{i}.toml"
        seeds[f"toml{i}"].write_bytes(text)
    # --allow-no-sun: the seed scenes are flat, and a seed must run clean (exit 0) so that
    # every mutant's outcome is the mutation's.
    argvs = [["solve", str(seeds["dng"]), str(seeds["dng16"]), "--bootstrap", "50", "--json",
              "--allow-no-sun"],
             ["solve", str(seeds["exr"]), "--lit-roi", "0,0,32,24", "--shadow-roi", "0,24,32,24",
              "--bootstrap", "50", "--config", str(seeds["toml0"]), "--allow-no-sun"]]
    for i, argv in enumerate(argvs):
        seeds[f"argv{i}"] = out / f"seed-argv{i}.json"
        seeds[f"argv{i}"].write_text(json.dumps(argv))
    return {k: Path(v) for k, v in seeds.items()}


# --------------------------------------------------------------------------- structure


@dataclass(frozen=True)
class Field:
    """A header field of a seed: where its bytes are and how wide one value is."""

    name: str
    offset: int
    size: int  # bytes of one value
    count: int
    big_endian: bool = False


def tiff_fields(path) -> list[Field]:
    """Tag value locations of every IFD of a TIFF/DNG (parsed with tifffile)."""
    import tifffile

    out = []
    with tifffile.TiffFile(path) as tf:
        be = tf.byteorder == ">"
        sub_ifds = []
        for page in tf.pages:
            # The IFD's entry count and next-IFD link: loops and runaway counts.
            out.append(Field("IFDCount", page.offset, 2, 1, be))
            out.append(Field("NextIFD", page.offset + 2 + 12 * len(page.tags), 4, 1, be))
            for tag in page.tags.values():
                _tag_fields(out, tag.name, int(tag.dtype), tag.count, tag.offset, tag.valueoffset, be)
                if tag.code in (34665, 34853):  # Exif and GPS IFDs: tifffile reads them as dicts
                    sub_ifds.append(tag.offset + 8)
    data = Path(path).read_bytes()
    e = ">" if be else "<"
    sub_ifds = [struct.unpack_from(e + "I", data, at)[0] for at in sub_ifds]
    for ifd in sub_ifds:
        if not 0 < ifd < len(data) - 2:
            continue
        (n,) = struct.unpack_from(e + "H", data, ifd)
        for k in range(min(n, 200)):
            entry = ifd + 2 + 12 * k
            if entry + 12 > len(data):
                break
            code, typ, count = struct.unpack_from(e + "HHI", data, entry)
            size = _TIFF_SIZES.get(typ, 1) * count * (2 if typ in (5, 10) else 1)
            value = entry + 8 if size <= 4 else struct.unpack_from(e + "I", data, entry + 8)[0]
            name = tifffile.TIFF.TAGS.get(code, str(code))
            _tag_fields(out, name, typ, count, entry, value, be)
    return out


_TIFF_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 1, 7: 1, 8: 2, 9: 4, 10: 4, 11: 4, 12: 8, 16: 8}


def _tag_fields(out, name, typ, count, entry, value, be) -> None:
    size = _TIFF_SIZES.get(typ, 1)
    out.append(Field(name, value, size, count * (2 if typ in (5, 10) else 1), be))
    # The entry itself: type and count words, which readers trust for sizes.
    out.append(Field(name + ".type", entry + 2, 2, 1, be))
    out.append(Field(name + ".count", entry + 4, 4, 1, be))


def exr_fields(data: bytes) -> list[Field]:
    """Header attribute values of a single-part scanline OpenEXR file."""
    out = []
    pos = 8  # magic + version
    while pos < len(data) and data[pos] != 0:
        end = data.index(b"\0", pos)
        name = data[pos:end].decode("ascii", "replace")
        tend = data.index(b"\0", end + 1)
        typ = data[end + 1:tend].decode("ascii", "replace")
        (size,) = struct.unpack_from("<i", data, tend + 1)
        value = tend + 5
        width = 4 if typ in ("box2i", "int", "float", "v2i", "v2f", "box2f") else 1
        out.append(Field(f"{name}:{typ}", value, width, max(size // width, 1)))
        out.append(Field(f"{name}.size", tend + 1, 4, 1))
        pos = value + size
    out.append(Field("offset-table", pos + 1, 8, 4))
    return out


def jpeg_fields(data: bytes) -> list[Field]:
    """The frame header (SOFn: precision, height, width, components) and segment lengths."""
    out = []
    pos = 2
    while pos + 4 <= len(data) and data[pos] == 0xFF:
        marker = data[pos + 1]
        (length,) = struct.unpack_from(">H", data, pos + 2)
        out.append(Field(f"seg{marker:02x}.len", pos + 2, 2, 1, True))
        if 0xC0 <= marker <= 0xC3:
            out.append(Field("precision", pos + 4, 1, 1, True))
            out.append(Field("height", pos + 5, 2, 1, True))
            out.append(Field("width", pos + 7, 2, 1, True))
            out.append(Field("ncomp", pos + 9, 1, 1, True))
            out.append(Field("sampling", pos + 11, 1, 3 * 3, True))
        if marker == 0xDA:
            break
        pos += 2 + length
    return out


def fields_for(path: Path, data: bytes) -> list[Field]:
    ext = path.suffix.lower()
    try:
        if ext in (".dng", ".tif", ".tiff"):
            return tiff_fields(path)
        if ext == ".exr":
            return exr_fields(data)
        if ext in (".jpg", ".jpeg"):
            return jpeg_fields(data)
    except Exception:  # a seed we cannot parse just gets the byte-level mutators
        return []
    return []


def patch_fields(path, out, changes: dict) -> Path:
    """Copy ``path`` to ``out`` with header fields rewritten: ``{field name: [values]}``.

    Every field of that name is patched (a TIFF tag may be in IFD0 and in the
    Exif IFD).  Used to craft files such as a 1e9-pixel declared frame.
    """
    data = bytearray(Path(path).read_bytes())
    m = Mutator(random.Random(0))
    hit = set()
    for f in fields_for(Path(path), bytes(data)):
        if f.name in changes:
            for i, v in enumerate(changes[f.name]):
                m._put(data, f, i, v)
            hit.add(f.name)
    missing = set(changes) - hit
    if missing:
        raise KeyError(f"{path}: no header field {', '.join(sorted(missing))}")
    Path(out).write_bytes(data)
    return Path(out)


# --------------------------------------------------------------------------- mutators

# Values that break size arithmetic: zero, one, sign boundaries, and the
# 40000x25000 = 1e9-pixel frame the size limit must refuse.
_INTERESTING = [0, 1, 2, 3, 7, 15, 16, 17, 31, 32, 64, 255, 256, 1023, 1024, 4095, 16383, 16384,
                25000, 32767, 32768, 40000, 65535, 65536, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF]
_DNG_SEMANTIC = {
    # (tag name, values to write); each models a real-world damaged or odd file.
    "ImageWidth": [0, 1, 3, 40000, 65535, 0xFFFFFFFF],
    "ImageLength": [0, 1, 3, 25000, 65535, 0xFFFFFFFF],
    "BitsPerSample": [0, 1, 8, 12, 14, 15, 17, 32, 64, 65535],
    "Compression": [0, 2, 5, 7, 8, 34892, 65535],
    "SamplesPerPixel": [0, 2, 3, 4, 65535],
    "PhotometricInterpretation": [0, 1, 2, 32803, 34892, 65535],
    "RowsPerStrip": [0, 1, 0xFFFFFFFF],
    "StripOffsets": [0, 8, 0xFFFFFFF0],
    "StripByteCounts": [0, 1, 0xFFFFFFFF],
    "CFARepeatPatternDim": [0, 1, 3, 6, 16, 255],
    "CFAPattern": [0, 1, 2, 3, 4, 6, 255],
    "BlackLevel": [0, 15600, 15601, 65000, 65535, 0xFFFFFFFF],
    "BlackLevelRepeatDim": [0, 2, 16, 65535],
    "WhiteLevel": [0, 1, 1024, 1025, 4096, 0xFFFFFFFF],
    "ExposureTime": [0, 1, 0xFFFFFFFF],
    "FNumber": [0, 1],
    "ISOSpeedRatings": [0, 1, 65535],
    "ColorMatrix1": [0, 0x80000000, 0x7FFFFFFF],
    "AsShotNeutral": [0],
    "CalibrationIlluminant1": [0, 255, 65535],
    "DNGVersion": [0, 1, 2, 255],
    "IFDCount": [0, 1, 0xFFFF],
    "NextIFD": [1, 8, 0xFFFFFFFF],  # 8: the first IFD again, a loop
}
_EXR_SEMANTIC = {
    "dataWindow:box2i": [0, 1, 24999, 39999, -1, -40000, 0x7FFFFFFF, -0x80000000],
    "displayWindow:box2i": [0, 24999, 39999, -1, 0x7FFFFFFF],
    "compression:compression": [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 255],
    "channels:chlist": [0, 1, 2, 3, 255],
    "lineOrder:lineOrder": [0, 1, 2, 255],
    "offset-table": [0, 8, 0x7FFFFFFF, -1],
}

_TOML_VALUES = [b"-1", b"0", b"1e400", b"nan", b"inf", b"-inf", b'"x"', b"[]", b"[0, 0, 0, 0]",
                b'"0,0,0,0"', b'"1,1,-5,5"', b"{a = 1}", b"true", b"90", b"90.0", b"89.999",
                b"1e-300", b"9999999999999999999999", b'"\xc3\xa9t\xc3\xa9"', b"1979-05-27",
                b'"0,0,1e9,1"', b"[1, 2, 3]", b'"\\u0000"']
_TOML_KEYS = [b"sun_zenith", b"sun_zenit", b"lit_roi", b"shadow-roi", b"sun_sky_ratio",
              b"sky_view_factor", b"bootstrap", b"max_megapixels", b"exposure_time", b"unknown",
              b"confidence", b"seed", b"colourspace", b"\xff\xfe", b"solve.sun_zenith",
              b'"quoted key"']


_ARGV_FLAGS = ["--sun-sky-ratio", "--sun-sky-ratio-sigma", "--sun-zenith", "--sky-view-factor",
               "--lit-roi", "--shadow-roi", "--clip-threshold", "--max-clipped-fraction",
               "--exposure-time", "--f-number", "--iso", "--lit-exposure-time", "--shadow-iso",
               "--shadow-f-number", "--colourspace", "--bootstrap", "--confidence", "--seed",
               "--max-megapixels", "--config", "--truth", "--json"]
_ARGV_VALUES = ["-1", "0", "1", "2", "89.9999", "90", "1e-300", "1e309", "nan", "inf", "-inf", "",
                " ", "0x10", "1_000", "3e5", "0,0,0,0", "0,0,2,2", "1,1,1,1", "0,0,64,48", "0,0,65,48",
                "-2,0,4,4", "a,b,c,d", "0,0,4", "0;0;4;4", "63,47,1,1", "62,46,2,2", "0 0 8 8",
                "1000000", "999999999999", "ACEScg", "ITU-R BT.2020", "nosuchspace", "sRGB",
                "é☀", "--", "-h", "/dev/null", "/nonexistent/x.toml", "\x00"]


class Mutator:
    """Deterministic mutations of one seed's bytes (``random.Random`` driven)."""

    def __init__(self, rng: random.Random):
        self.rng = rng

    def mutate(self, data: bytes, fields: list[Field], kind: str) -> tuple[bytes, str]:
        """Return (mutant, description); one to three stacked mutations."""
        r = self.rng
        notes = []
        buf = bytearray(data)
        for _ in range(r.choice((1, 1, 1, 2, 3))):
            if kind == "argv":
                op = self._argv
            elif kind == "config":
                op = r.choice((self._toml_value, self._toml_key, self._toml_line,
                               self._bitflip, self._truncate, self._bytes))
            else:
                ops = [self._bitflip, self._truncate, self._bytes, self._word, self._chunk]
                if fields:
                    ops += [self._field, self._field, self._semantic, self._semantic, self._semantic]
                op = r.choice(ops)
            buf, note = op(buf, fields)
            notes.append(note)
        return bytes(buf), "; ".join(notes)

    # -- byte level
    def _bitflip(self, buf, fields):
        n = self.rng.choice((1, 2, 4, 8))
        for _ in range(n):
            if buf:
                i = self.rng.randrange(len(buf))
                buf[i] ^= 1 << self.rng.randrange(8)
        return buf, f"flip {n} bits"

    def _truncate(self, buf, fields):
        r = self.rng
        cut = r.choice((r.randrange(max(len(buf), 1)), len(buf) // 2, len(buf) - 1, 8, 16,
                        len(buf) - r.randrange(1, 200)))
        cut = max(0, min(cut, len(buf)))
        return buf[:cut], f"truncate to {cut}"

    def _bytes(self, buf, fields):
        if not buf:
            return buf, "noop"
        i = self.rng.randrange(len(buf))
        v = self.rng.choice((0, 0xFF, 0x7F, 0x80, self.rng.randrange(256)))
        n = self.rng.choice((1, 1, 4, 16))
        buf[i:i + n] = bytes([v]) * len(buf[i:i + n])
        return buf, f"set {n} bytes at {i} to {v:#x}"

    def _word(self, buf, fields):
        if len(buf) < 4:
            return buf, "noop"
        i = self.rng.randrange(len(buf) - 3)
        v = self.rng.choice(_INTERESTING)
        fmt = self.rng.choice(("<I", ">I", "<H", ">H"))
        struct.pack_into(fmt, buf, i, v & (0xFFFF if "H" in fmt else 0xFFFFFFFF))
        return buf, f"word {v} at {i}"

    def _chunk(self, buf, fields):
        r = self.rng
        if len(buf) < 8:
            return buf, "noop"
        i = r.randrange(len(buf))
        n = r.randrange(1, min(512, len(buf) - i) + 1)
        op = r.choice(("delete", "duplicate", "insert"))
        if op == "delete":
            del buf[i:i + n]
        elif op == "duplicate":
            buf[i:i] = buf[i:i + n]
        else:
            buf[i:i] = bytes(r.randrange(256) for _ in range(n))
        return buf, f"{op} {n} bytes at {i}"

    # -- structure aware
    def _put(self, buf, f: Field, index: int, value: int) -> None:
        off = f.offset + index * f.size
        if off < 0 or off + f.size > len(buf):
            return
        code = {1: "B", 2: "H", 4: "I", 8: "Q"}[f.size]
        value &= (1 << (8 * f.size)) - 1
        struct.pack_into((">" if f.big_endian else "<") + code, buf, off, value)

    def _field(self, buf, fields):
        f = self.rng.choice(fields)
        i = self.rng.randrange(max(f.count, 1))
        v = self.rng.choice(_INTERESTING)
        self._put(buf, f, i, v)
        return buf, f"{f.name}[{i}] = {v}"

    def _semantic(self, buf, fields):
        table = {**_DNG_SEMANTIC, **_EXR_SEMANTIC}
        named = [f for f in fields if f.name in table] or fields
        f = self.rng.choice(named)
        values = table.get(f.name, _INTERESTING)
        if f.name in ("ExposureTime", "FNumber"):  # rational: zero numerator or zero denominator
            i = self.rng.randrange(2)
        elif f.name == "dataWindow:box2i" or self.rng.random() < 0.5:
            i = self.rng.randrange(max(f.count, 1))
        else:  # the same value everywhere (all-equal CFA pattern, uniform black level)
            v = self.rng.choice(values)
            for j in range(f.count):
                self._put(buf, f, j, v)
            return buf, f"{f.name}[*] = {v}"
        v = self.rng.choice(values)
        self._put(buf, f, i, v)
        return buf, f"{f.name}[{i}] = {v}"

    # -- command line
    def _argv(self, buf, fields):
        r = self.rng
        argv = json.loads(bytes(buf))
        op = r.choice(("value", "value", "flag", "flag", "delete", "path"))
        if op == "value" and len(argv) > 1:
            i = r.randrange(1, len(argv))
            argv[i] = r.choice(_ARGV_VALUES)
            note = f"argv[{i}] = {argv[i]!r}"
        elif op == "delete" and len(argv) > 1:
            i = r.randrange(1, len(argv))
            note = f"delete argv[{i}] {argv.pop(i)!r}"
        elif op == "path" and len(argv) > 1:
            files = [a for a in argv if a.startswith("/")] or argv[1:]
            target = r.choice(files)
            folder = Path(target).parent
            new = r.choice([str(folder), str(folder / "absent.dng"), str(folder / "seed-0.toml"),
                            str(folder / "seed.jpg"), str(folder / "seed-half-nan.exr"),
                            str(folder / "seed-f32-nan.tiff"), str(folder / "seed-argv0.json"),
                            "/dev/null", "-", ""])
            argv[argv.index(target)] = new
            note = f"path {new!r}"
        else:
            flag = r.choice(_ARGV_FLAGS)
            i = r.randrange(1, len(argv) + 1)
            argv[i:i] = [flag] if flag == "--json" else [flag, r.choice(_ARGV_VALUES)]
            note = f"insert {argv[i:i + 2]!r}"
        return bytearray(json.dumps(argv).encode()), note

    # -- config text
    def _toml_value(self, buf, fields):
        lines = bytes(buf).split(b"\n")
        idx = [i for i, ln in enumerate(lines) if b"=" in ln]
        if not idx:
            return buf, "noop"
        i = self.rng.choice(idx)
        key = lines[i].split(b"=", 1)[0]
        v = self.rng.choice(_TOML_VALUES)
        lines[i] = key + b"= " + v
        return bytearray(b"\n".join(lines)), f"value {v!r}"

    def _toml_key(self, buf, fields):
        k = self.rng.choice(_TOML_KEYS)
        v = self.rng.choice(_TOML_VALUES)
        return buf + b"\n" + k + b" = " + v + b"\n", f"key {k!r} = {v!r}"

    def _toml_line(self, buf, fields):
        lines = bytes(buf).split(b"\n")
        i = self.rng.randrange(len(lines))
        op = self.rng.choice(("delete", "duplicate"))
        if op == "delete":
            del lines[i]
        else:
            lines.insert(i, lines[i])
        return bytearray(b"\n".join(lines)), f"{op} line {i}"


# --------------------------------------------------------------------------- fork server


@dataclass
class Outcome:
    status: str  # ok | error | bug | crash | hang
    detail: str = ""
    exit_code: int | None = None
    signature: str = ""

    @property
    def failed(self) -> bool:
        return self.status in FAILURE_STATUSES


def _run_target(target: str, path: str) -> dict:
    """Run one input in this (child) process; return its classified outcome."""
    import traceback

    from sunshade.errors import SunshadeError

    try:
        if target.startswith("test-") and os.environ.get("SUNSHADE_FUZZ_TEST_HOOKS"):
            _test_hook(target)
        elif target == "config":
            from sunshade.app.config import load_config, merge_settings

            merge_settings(config=load_config(path))
        elif target == "argv":
            return _run_cli(json.loads(Path(path).read_text()))
        else:
            from sunshade.image.regions import measure
            from sunshade.io.decode import read_image

            img = read_image(path, max_megapixels=FUZZ_MAX_MEGAPIXELS)
            measure(img, name="lit")
        return {"status": "ok"}
    except SunshadeError as exc:
        msg = str(exc)
        if "\n" in msg or "\r" in msg:
            return {"status": "bug", "detail": f"multi-line message: {msg!r}"[:500],
                    "signature": f"multiline:{type(exc).__name__}"}
        return {"status": "error", "detail": msg[:500], "exit_code": exc.exit_code,
                "signature": type(exc).__name__}
    except BaseException as exc:  # noqa: BLE001 - anything else is a bug to record
        frames = traceback.extract_tb(exc.__traceback__)
        ours = [f for f in frames if "/pipeline/" in f.filename or "/synthetic/" in f.filename] or frames
        where = f"{Path(ours[-1].filename).name}:{ours[-1].lineno}" if ours else "?"
        last = f"{Path(frames[-1].filename).name}:{frames[-1].lineno}" if frames else "?"
        return {"status": "bug", "detail": f"{type(exc).__name__}: {exc}"[:500] + f" at {where} ({last})",
                "signature": f"{type(exc).__name__}@{where}@{last}",
                "traceback": "".join(traceback.format_exception(exc))[-4000:]}


def _run_cli(argv: list[str]) -> dict:
    """The whole command line in the child: any exit code but 70, one line on stderr."""
    import contextlib
    import io

    from sunshade.cli import run

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = run(argv)
    text = err.getvalue()
    lines = [ln for ln in text.splitlines() if ln.strip()]
    if code == 70 or "Traceback" in text or (code not in (0, 2) and len(lines) != 1):
        first = lines[0] if lines else ""
        sig = first.split(":", 3)[2].strip() if first.count(":") >= 3 else first[:60]
        return {"status": "bug", "detail": f"exit {code}: {text.strip()[:400]}",
                "signature": f"cli:{code}:{sig}"}
    if code == 0:
        return {"status": "ok"}
    return {"status": "error", "exit_code": code, "detail": text.strip()[:500],
            "signature": f"cli:{code}"}


def _test_hook(target: str) -> None:
    # Stand-ins for a decoder that segfaults, hangs or allocates without bound,
    # so the test suite can check the fork server's isolation.
    if target == "test-segv":
        os.kill(os.getpid(), signal.SIGSEGV)
    elif target == "test-hang":
        time.sleep(3600)
    elif target == "test-alloc":
        bytearray(64 << 30)  # over RLIMIT_AS: MemoryError, as an unbounded decoder would get


def _vm_bytes() -> int:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


def worker_main(memory_mb: int, timeout_s: float, *, preload: bool = True) -> int:
    """Fork server: JSON lines in (``{"target", "path"}``), JSON lines out."""
    # What the targets import lazily (colour-science for display input, pvlib and
    # pandas for the sun's position) costs seconds per child unless loaded here.
    import importlib
    import resource

    # Import (never use) the decoders before forking, so each child starts in
    # milliseconds; no OpenImageIO thread pool exists yet to be broken by fork.
    import exifread  # noqa: F401
    import numpy  # noqa: F401
    import OpenImageIO as oiio
    import rawpy  # noqa: F401
    import tifffile  # noqa: F401

    import sunshade.app.config  # noqa: F401
    import sunshade.app.solve  # noqa: F401  # noqa: F401
    import sunshade.app.sun  # noqa: F401
    import sunshade.cli  # noqa: F401
    import sunshade.image.regions  # noqa: F401
    import sunshade.image.samples  # noqa: F401
    import sunshade.io.decode  # noqa: F401

    for name in ("colour", "pvlib", "sunshade.physics.solar", "sunshade.physics.skymodel") if preload else ():
        try:
            importlib.import_module(name)
        except ImportError:
            pass
    oiio.attribute("threads", 1)
    limit = _vm_bytes() + memory_mb * 1024 * 1024
    out = sys.stdout
    for line in sys.stdin:
        req = json.loads(line)
        rfd, wfd = os.pipe()
        pid = os.fork()
        if pid == 0:  # child
            os.close(rfd)
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 1)
                os.dup2(devnull, 2)
                resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
                resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
                res = _run_target(req["target"], req["path"])
                os.write(wfd, json.dumps(res).encode())
            finally:
                os._exit(0)
        os.close(wfd)
        chunks = []
        deadline = time.monotonic() + timeout_s
        status = None
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                status = {"status": "hang", "detail": f"no result after {timeout_s:g} s",
                          "signature": "hang"}
                break
            ready, _, _ = select.select([rfd], [], [], min(left, 0.5))
            if ready:
                chunk = os.read(rfd, 65536)
                if chunk:
                    chunks.append(chunk)
                    continue
                _, wstatus = os.waitpid(pid, 0)
                if os.WIFSIGNALED(wstatus):
                    sig = signal.Signals(os.WTERMSIG(wstatus)).name
                    status = {"status": "crash", "detail": f"decoder child killed by {sig}",
                              "signature": f"signal:{sig}"}
                elif not chunks:
                    status = {"status": "crash", "detail": "child exited without a result "
                              f"(exit status {os.WEXITSTATUS(wstatus)})", "signature": "noresult"}
                else:
                    status = json.loads(b"".join(chunks))
                break
        os.close(rfd)
        out.write(json.dumps(status) + "\n")
        out.flush()
    return 0


class ForkServer:
    """Parent side of the fork server; survives the server's own death by restarting it."""

    def __init__(self, *, memory_mb: int = DEFAULT_MEMORY_MB, timeout_s: float = DEFAULT_TIMEOUT_S,
                 preload: bool = True):
        self.memory_mb = memory_mb
        self.timeout_s = timeout_s
        self.preload = preload
        self.proc = None

    def _start(self):
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
                   PYTHONHASHSEED="0")
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker",
             "--memory-mb", str(self.memory_mb), "--timeout", str(self.timeout_s)]
            + ([] if self.preload else ["--no-preload"]),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=str(ROOT))

    def run(self, path, target: str = "image") -> Outcome:
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        try:
            self.proc.stdin.write(json.dumps({"target": target, "path": str(path)}) + "\n")
            self.proc.stdin.flush()
            line = self.proc.stdout.readline()
        except BrokenPipeError:
            line = ""
        if not line:
            self.close()
            return Outcome("crash", "fork server died", signature="server")
        d = json.loads(line)
        return Outcome(d["status"], d.get("detail", ""), d.get("exit_code"),
                       d.get("signature", d["status"]))

    def close(self):
        if self.proc is not None:
            try:
                self.proc.stdin.close()
            except OSError:
                pass
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.proc = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def target_of(path: Path) -> str:
    ext = path.suffix.lower()
    return "config" if ext == ".toml" else "argv" if ext == ".json" else "image"


# --------------------------------------------------------------------------- driver


@dataclass
class Summary:
    tried: int = 0
    counts: dict = field(default_factory=dict)
    failures: list = field(default_factory=list)  # (saved path, Outcome, description)
    seconds: float = 0.0
    interrupted: bool = False

    def line(self) -> str:
        parts = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))
        return (f"fuzz: {self.tried} inputs in {self.seconds:.0f} s ({parts}); "
                f"{len(self.failures)} distinct failures{' (interrupted)' if self.interrupted else ''}")


def fuzz(*, seconds: float, seed: int = 0, out=None, max_inputs: int | None = None,
         memory_mb: int = DEFAULT_MEMORY_MB,
         timeout_s: float = DEFAULT_TIMEOUT_S, log=None) -> Summary:
    """Mutate the seeds for ``seconds`` (or ``max_inputs``); return what happened.

    Failures (bug/crash/hang) are saved once per signature in ``out``.
    """
    mut = Mutator(random.Random(seed))
    summary = Summary()
    work = Path(tempfile.mkdtemp(prefix="sunshade-fuzz-"))
    out = Path(out) if out is not None else None
    seen: set[str] = set()
    t0 = time.monotonic()
    try:
        seeds = make_seeds(work / "seeds")
        corpus = []
        for s in seeds.values():
            data = s.read_bytes()
            corpus.append((s, data, fields_for(s, data)))
        with ForkServer(memory_mb=memory_mb, timeout_s=timeout_s) as server:
            # The seeds themselves must decode cleanly, or the fuzzer is testing nothing.
            for s, _, _ in corpus:
                o = server.run(s, target_of(s))
                if o.status != "ok" and not (o.status == "error" and s.suffix == ".toml"):
                    raise RuntimeError(f"seed {s.name} does not decode: {o.status} {o.detail}")
            # The budget is for mutants: on a busy machine setup alone can take seconds.
            t0 = time.monotonic()
            i = 0
            try:
                while time.monotonic() - t0 < seconds and (max_inputs is None or i < max_inputs):
                    s, data, flds = corpus[i % len(corpus)]
                    kind = target_of(s)
                    mutant, desc = mut.mutate(data, flds, kind if kind != "image" else s.suffix)
                    name = work / f"in{s.suffix}"
                    name.write_bytes(mutant)
                    o = server.run(name, kind)
                    i += 1
                    summary.tried += 1
                    summary.counts[o.status] = summary.counts.get(o.status, 0) + 1
                    if o.failed:
                        sig = f"{s.suffix}:{o.signature}"
                        if sig in seen:
                            continue
                        seen.add(sig)
                        saved = None
                        if out is not None:
                            out.mkdir(parents=True, exist_ok=True)
                            h = hashlib.sha1(mutant).hexdigest()[:12]
                            saved = out / f"{o.status}-{h}{s.suffix}"
                            saved.write_bytes(mutant)
                            saved.with_suffix(saved.suffix + ".json").write_text(json.dumps(
                                {"status": o.status, "detail": o.detail, "signature": o.signature,
                                 "seed_file": s.name, "mutation": desc}, indent=2) + "\n")
                        summary.failures.append((saved, o, desc))
                        if log:
                            log(f"fuzz: {o.status} from {s.name} ({desc}): {o.detail}")
            except KeyboardInterrupt:  # Ctrl-C: stop, and still report what was tried
                summary.interrupted = True
    finally:
        shutil.rmtree(work, ignore_errors=True)
        summary.seconds = time.monotonic() - t0
    return summary


def replay(paths, *, memory_mb: int = DEFAULT_MEMORY_MB, timeout_s: float = DEFAULT_TIMEOUT_S):
    """Classify given files; yields (path, Outcome)."""
    with ForkServer(memory_mb=memory_mb, timeout_s=timeout_s) as server:
        for p in paths:
            p = Path(p)
            yield p, server.run(p, target_of(p))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/fuzz.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to fuzz [s]")
    ap.add_argument("--max-inputs", type=int, default=None, help="stop after this many inputs")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the mutation engine")
    ap.add_argument("--out", default="build/fuzz", help="folder for failing inputs")
    ap.add_argument("--memory-mb", type=int, default=DEFAULT_MEMORY_MB,
                    help="address-space budget of each decode child [MB]")
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT_S,
                    help="seconds before a decode counts as a hang")
    ap.add_argument("--replay", nargs="+", metavar="FILE", help="classify these files and exit")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--no-preload", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker_main(args.memory_mb, args.timeout, preload=not args.no_preload)
    if args.replay:
        bad = 0
        for p, o in replay(args.replay, memory_mb=args.memory_mb, timeout_s=args.timeout):
            bad += o.failed
            print(f"{p}: {o.status}{f' (exit {o.exit_code})' if o.exit_code else ''}: {o.detail}")
        return 1 if bad else 0
    s = fuzz(seconds=args.seconds, seed=args.seed, out=args.out, max_inputs=args.max_inputs,
             memory_mb=args.memory_mb, timeout_s=args.timeout,
             log=lambda m: print(m, flush=True))
    print(s.line())
    return 1 if s.failures else 130 if s.interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
