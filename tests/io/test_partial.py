"""Issue 18, exactness of the partial reader (sunshade.io.partial) against LibRaw's full decode.

Every DNG here is written by sunshade.synthetic.writers.write_dng in the layout under test and
decoded by rawpy: the partial read of a rectangle must equal ``raw_image_visible`` there value for
value, and the CFA phase, black and white levels must be the ones rawpy reports, for every CFA
pattern, odd rectangle offsets, rectangles across strip and tile boundaries (padded edge tiles
included), lossless-JPEG tiles, an odd ActiveArea, a 2x2 BlackLevel pattern with fractions,
BlackLevelDeltaH/V and a LinearizationTable.  Layouts LibRaw decodes differently (DCT JPEG tiles
of the Blackmagic sample, MaskedAreas) are refused.
"""

from __future__ import annotations

import numpy as np
import pytest

rawpy = pytest.importorskip("rawpy")
pytest.importorskip("imagecodecs")

from sunshade.image.exposure import Exposure  # noqa: E402
from sunshade.io.partial import FullDecodeNeeded, open_layout, read_rects  # noqa: E402
from sunshade.synthetic.camera import CFA_PATTERNS, get_camera  # noqa: E402
from sunshade.synthetic.writers import write_dng  # noqa: E402
from tests.conftest import sample  # noqa: E402

EXPOSURE = Exposure(exposure_time_s=0.01, f_number=8.0, iso=100.0)
H, W = 300, 412  # 412 = 6 tiles of 64 + 28: a padded edge tile

LAYOUTS = {
    "one-strip": {},
    "strips-7-rows": {"rows_per_strip": 7},
    "tiles-64": {"tile": 64},
    "tiles-48x80": {"tile": (48, 80)},
    "ljpeg-tiles-64": {"tile": 64, "compression": "jpeg"},
    "ljpeg-strip": {"compression": "jpeg"},
}

#: Rectangles (x, y, w, h) in the visible frame: odd offsets and sizes, across strip rows 7k and
#: tile edges 64k / 48k, 80k, the bottom-right corner, a single pixel and the whole frame.
RECTS = [(0, 0, 9, 7), (1, 1, 401, 279), (63, 47, 3, 3), (127, 6, 66, 9), (5, 95, 157, 2),
         (395, 280, 5, 3), (201, 149, 1, 1), (0, 0, 400, 284)]


def mosaic(seed=0, top=16000):
    rng = np.random.default_rng(seed)
    return rng.integers(0, top, (H, W)).astype(np.uint16)


def write(tmp_path, name, m, *, cfa="RGGB", **kw):
    cam = get_camera("canon-eos-5d-mark-ii")
    cam = cam.with_options(cfa=cfa)
    return write_dng(tmp_path / f"{name}.dng", m, cam, EXPOSURE, **kw)


def check_against_rawpy(path, rects=RECTS):
    layout = open_layout(path)
    with rawpy.imread(str(path)) as raw:
        visible = raw.raw_image_visible
        pattern = np.asarray(raw.raw_pattern)
        assert layout.shape == visible.shape
        assert layout.cfa.tolist() == np.where(pattern == 3, 1, pattern).tolist()
        assert layout.black.tolist() == np.asarray(raw.black_level_per_channel, float)[pattern].tolist()
        assert layout.white == raw.white_level
        hh, ww = visible.shape
        rects = [(x, y, min(w, ww - x), min(h, hh - y)) for x, y, w, h in rects if x < ww and y < hh]
        got = read_rects(layout, rects)
        for (x, y, w, h), a in zip(rects, got):
            ref = visible[y:y + h, x:x + w]
            assert a.dtype == np.uint16 and np.array_equal(a, ref), (path.name, (x, y, w, h))
            # per-site black-subtracted sums, as the regions compute them: equal, not close
            for i in range(2):
                for j in range(2):
                    b = layout.black[(y + i) % 2, (x + j) % 2]
                    assert a[i::2, j::2].sum(dtype=np.int64) - b * a[i::2, j::2].size == \
                        ref[i::2, j::2].sum(dtype=np.int64) - b * ref[i::2, j::2].size
    return layout


@pytest.mark.parametrize("cfa", CFA_PATTERNS)
@pytest.mark.parametrize("layout", LAYOUTS)
def test_every_cfa_and_layout_is_exact(tmp_path, cfa, layout):
    path = write(tmp_path, f"{cfa}-{layout}", mosaic(), cfa=cfa, **LAYOUTS[layout])
    got = check_against_rawpy(path)
    assert got.tiled == ("tile" in LAYOUTS[layout])
    assert got.compression == (7 if "compression" in LAYOUTS[layout] else 1)


@pytest.mark.parametrize("cfa", CFA_PATTERNS)
@pytest.mark.parametrize("layout", ["one-strip", "ljpeg-tiles-64"])
def test_odd_active_area_moves_origin_and_phase_like_libraw(tmp_path, cfa, layout):
    # ActiveArea (3, 5, 284, 402): LibRaw rounds the origin up to (4, 6), so the phase moves by one
    extra = [(50829, "I", 4, (3, 5, 284, 402), True),
             (50713, "H", 2, (2, 2), True), (50714, "I", 4, (10, 20, 30, 40), True)]
    path = write(tmp_path, f"aa-{cfa}-{layout}", mosaic(1), cfa=cfa, extra_tags=extra, **LAYOUTS[layout])
    got = check_against_rawpy(path)
    assert got.origin == (4, 6) and got.shape == (280, 396)


def test_fractional_black_pattern_deltas_and_linearization(tmp_path):
    table = np.minimum(np.arange(4096) * 3 + 7, 65535).astype(np.uint16)  # shorter than the data range
    extra = [(50713, "H", 2, (2, 2), True),
             (50714, "2I", 4, (1006, 10, 2004, 10, 3005, 10, 409, 10), True),  # 100.6 20.04 300.5 40.9
             (50715, "2i", W, tuple(v for k in range(W) for v in ((k % 13) - 3, 1)), True),
             (50716, "2i", H, tuple(v for k in range(H) for v in ((k % 5), 1)), True),
             (50712, "H", table.size, table.tobytes(), True),
             (50717, "I", 1, 12000, True)]
    path = write(tmp_path, "levels", mosaic(2, top=5000), extra_tags=extra, tile=64)
    got = check_against_rawpy(path)
    assert got.linearization is not None and got.linearization.size == 4096


def test_gopro_sample_is_exact():
    path = sample("gopro-hero6-walkway.dng")
    check_against_rawpy(path, [(0, 0, 400, 400), (1, 1, 401, 399), (3992, 2994, 8, 6),
                               (1234, 2345, 567, 321), (2001, 1499, 1, 1)])


def test_blackmagic_dct_tiles_are_refused():
    """Its tiles are lossy 12-bit DCT JPEG (SOF1): only LibRaw's own IDCT reproduces LibRaw."""
    with pytest.raises(FullDecodeNeeded, match="SOF1 DCT"):
        open_layout(sample("blackmagic-pocket4k-lake.dng"))


def test_masked_areas_are_refused(tmp_path):
    path = write(tmp_path, "masked", mosaic(), extra_tags=[(50830, "I", 4, (0, 0, 300, 12), True)])
    with pytest.raises(FullDecodeNeeded, match="MaskedAreas"):
        open_layout(path)


def test_not_a_dng_and_damaged_headers_are_refused(tmp_path):
    p = tmp_path / "x.dng"
    p.write_bytes(b"II*\0" + b"\0" * 100)
    with pytest.raises(FullDecodeNeeded):
        open_layout(p)
    good = write(tmp_path, "short", mosaic())
    data = bytearray(good.read_bytes())
    (tmp_path / "trunc.dng").write_bytes(bytes(data[:len(data) // 2]))
    with pytest.raises(FullDecodeNeeded):
        open_layout(tmp_path / "trunc.dng")


def test_rectangle_outside_the_frame_is_a_value_error(tmp_path):
    layout = open_layout(write(tmp_path, "r", mosaic()))
    with pytest.raises(ValueError, match="outside"):
        read_rects(layout, [(400, 290, 20, 20)])


def test_touched_counts_tiles_and_bytes(tmp_path):
    layout = open_layout(write(tmp_path, "t", mosaic(), tile=64))
    t = layout.touched([(0, 0, 64, 64), (63, 63, 2, 2)])  # tile 0, and the 4 tiles around (64, 64)
    assert (t.segments, t.total_segments, t.unit) == (4, 5 * 7, "tile")
    assert t.nbytes == 4 * 64 * 64 * 2 and t.total_bytes == 35 * 64 * 64 * 2
    assert t.describe() == "reads 4 of 35 tiles (0.033 MB of 0.29 MB)"
    strips = open_layout(write(tmp_path, "s", mosaic(), rows_per_strip=10)).touched([(0, 5, 10, 10)])
    assert (strips.segments, strips.rows, strips.total_rows, strips.nbytes) == (2, 10, H, 10 * W * 2)


def test_a_file_with_the_same_header_bytes_gets_the_structure_without_a_parse(tmp_path, monkeypatch):
    """A time-lapse's frames: the second file of the same size whose header bytes (every byte
    tifffile read) are the first's gets its layout, with its own path, and no tifffile parse;
    its pixels are its own."""
    import tifffile

    from sunshade.io import partial

    partial._layout_cache.clear()
    a, b = write(tmp_path, "a", mosaic(1), tile=64), write(tmp_path, "b", mosaic(2), tile=64)
    first = open_layout(a)
    partial._layout_cache.clear()
    fresh_b = open_layout(b)
    partial._layout_cache.clear()
    open_layout(a)
    monkeypatch.setattr(tifffile, "TiffFile", None)  # a parse would fail now
    got = open_layout(b)
    assert got.path == b and first.path == a
    assert (got.offsets, got.counts, got.origin, got.shape, got.tags) == \
        (fresh_b.offsets, fresh_b.counts, fresh_b.origin, fresh_b.shape, fresh_b.tags)
    assert np.array_equal(got.cfa, fresh_b.cfa) and np.array_equal(got.black, fresh_b.black)
    rect = [(5, 7, 100, 60)]
    assert np.array_equal(read_rects(got, rect)[0], mosaic(2)[7:67, 5:105])


@pytest.mark.parametrize("change", ["exposure", "cfa", "size"])
def test_a_header_that_differs_anywhere_read_is_parsed_again(tmp_path, change):
    """Same size, one tag value different (the exposure time, the CFA pattern), or another size:
    a miss, and the layout is the file's own."""
    from sunshade.io import partial

    partial._layout_cache.clear()
    a = write(tmp_path, "a", mosaic(1))
    open_layout(a)
    cam = get_camera("canon-eos-5d-mark-ii")
    if change == "exposure":
        b = write_dng(tmp_path / "b.dng", mosaic(2), cam, Exposure(exposure_time_s=0.02, f_number=8.0,
                                                                     iso=100.0))
    elif change == "cfa":
        b = write(tmp_path, "b", mosaic(2), cfa="BGGR")
    else:
        b = write(tmp_path, "b", mosaic(2)[:-2])
    if change != "size":
        assert b.stat().st_size == a.stat().st_size
    got = open_layout(b)
    partial._layout_cache.clear()
    ref = open_layout(b)
    assert got.tags == ref.tags and np.array_equal(got.cfa, ref.cfa) and got.shape == ref.shape
    if change == "exposure":
        assert got.tags["EXIF ExposureTime"] != open_layout(a).tags["EXIF ExposureTime"]
    if change == "cfa":
        assert not np.array_equal(got.cfa, open_layout(a).cfa)
