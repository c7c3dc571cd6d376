"""sunshade.io.dngtags: the DNG raw image's tags through tifffile.

Known answers: the tags a synthetic DNG was written with (ActiveArea, a 2x2 BlackLevel pattern with
fractions, BlackLevelDeltaH/V, WhiteLevel, LinearizationTable, DefaultCrop, an opcode list,
Orientation), the real samples' values as the stdlib reader that tifffile replaced read them, and
None (never an exception) for a file tifffile cannot read whole.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sunshade.image.exposure import Exposure
from sunshade.io.dngtags import read_dng_info
from sunshade.synthetic.camera import get_camera
from sunshade.synthetic.writers import write_dng
from tests.conftest import SAMPLES

EXPOSURE = Exposure(exposure_time_s=0.01, f_number=8.0, iso=100.0)

LEVELS = [(50829, "I", 4, (2, 4, 62, 92), True),  # ActiveArea
          (50713, "H", 2, (2, 2), True),  # BlackLevelRepeatDim
          (50714, "2I", 4, (2001, 2, 1000, 1, 1003, 1, 998, 1), True),  # BlackLevel 1000.5 ...
          (50715, "2i", 88, tuple(v for i in range(88) for v in ((i % 5) - 2, 1)), True),  # DeltaH
          (50716, "2i", 60, tuple(v for i in range(60) for v in (3, 2)), True),  # DeltaV 1.5
          (50717, "I", 1, 15000, True),  # WhiteLevel
          (50712, "H", 5, (0, 10, 100, 1000, 10000), True)]  # LinearizationTable


def _write(tmp_path, **kw):
    m = np.random.default_rng(3).integers(0, 4000, (64, 96)).astype(np.uint16)
    return write_dng(tmp_path / "x.dng", m, get_camera("canon-eos-5d-mark-ii"), EXPOSURE, **kw)


@pytest.mark.parametrize("layout", [{}, {"tile": 32}, {"rows_per_strip": 7}])
def test_the_tags_it_was_written_with(tmp_path, layout):
    ops = {2: bytes(range(40)), 3: b"\0\0\0\0"}
    p = _write(tmp_path, extra_tags=LEVELS, orientation=6, opcode_lists=ops, **layout)
    info = read_dng_info(p)
    assert (info.width, info.height, info.orientation, info.photometric) == (96, 64, 6, 32803)
    assert info.active_area == (2, 4, 62, 92) and info.black_repeat == (2, 2)
    assert info.black_level == (1000.5, 1000.0, 1003.0, 998.0)
    assert info.black_delta_h == tuple(float((i % 5) - 2) for i in range(88))
    assert info.black_delta_v == (1.5,) * 60
    assert info.white_level == (15000.0,) and info.linearization_table == (0, 10, 100, 1000, 10000)
    assert info.opcode_lists == ops and info.tiled == ("tile" in layout)
    assert (info.bits_per_sample, info.compression, info.sample_format, info.samples_per_pixel) == (16, 1, 1, 1)


def test_not_a_dng_truncated_or_damaged_is_none(tmp_path):
    p = _write(tmp_path, extra_tags=LEVELS)
    data = p.read_bytes()
    assert read_dng_info(tmp_path / "absent.dng") is None
    for cut in (0, 7, 100, len(data) // 2):
        q = tmp_path / f"cut{cut}.dng"
        q.write_bytes(data[:cut])
        assert read_dng_info(q) is None, cut
    # the BlackLevelDeltaH values moved past the end: tifffile drops the tag, this reader gives up
    at = data.find(struct.pack("<HHI", 50715, 10, 88))
    assert at > 0
    buf = bytearray(data)
    struct.pack_into("<I", buf, at + 8, len(data) + 16)
    q = tmp_path / "damaged.dng"
    q.write_bytes(bytes(buf))
    assert read_dng_info(q) is None
    tif = tmp_path / "plain.tif"
    __import__("tifffile").imwrite(tif, np.zeros((4, 4), np.uint16))
    assert read_dng_info(tif) is None


#: What the stdlib reader (before tifffile) read from the samples.
SAMPLE_INFO = {
    "gopro-hero6-walkway.dng": {
        "orientation": 2, "width": 4000, "height": 3000, "bits_per_sample": 16, "compression": 1,
        "tiled": False, "active_area": (0, 0, 3000, 4000), "black_repeat": (2, 2),
        "black_level": (0.0, 0.0, 0.0, 0.0), "white_level": (16383.0,),
        "default_crop": (0.0, 0.0, 4000.0, 3000.0), "linearization_table": (),
        "opcodes": {2: (8836, "00000004000000090104000000000003")}},
    "blackmagic-pocket4k-lake.dng": {
        "orientation": 1, "width": 4128, "height": 2176, "bits_per_sample": 12, "compression": 7,
        "tiled": True, "active_area": (0, 0, 2176, 4128), "black_repeat": (1, 1), "black_level": (512.0,),
        "white_level": (65535.0,), "default_crop": (16.0, 8.0, 4096.0, 2160.0), "opcodes": {}},
}


@pytest.mark.parametrize("name", sorted(SAMPLE_INFO))
def test_real_samples(name):
    p = SAMPLES / name
    if not p.is_file():
        pytest.skip(f"../shared/samples/{name} is not present")
    info = read_dng_info(p)
    want = dict(SAMPLE_INFO[name])
    ops = want.pop("opcodes")
    for k, v in want.items():
        assert getattr(info, k) == v, k
    assert {k: (len(v), v[:16].hex()) for k, v in info.opcode_lists.items()} == ops
    if name.startswith("blackmagic"):
        t = info.linearization_table
        assert (len(t), t[:4], t[-2:], sum(t)) == (4096, (0, 1, 2, 3), (65408, 65472), 50036736)
