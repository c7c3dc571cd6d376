"""Issue 18: a solve with ROIs reads only their strips or tiles, and its numbers are the full decode's.

Every comparison here is exact (``==``): the partial read's region statistics (per-block sums,
counts, means, the falloff gain) and k equal the LibRaw path's (``--full-decode``), for all eight
orientations with viewer ROIs at odd positions, for DNG GainMaps, for lossless-JPEG tiles, and for
the real GoPro sample (mirrored, four GainMaps).  The Blackmagic sample's DCT tiles fall back to
LibRaw and the plan says so.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import Settings, settings_from_keywords
from sunshade.app.partial import choose_readers, regions_by_path
from sunshade.app.plan import make_plan
from sunshade.app.solve import solve
from sunshade.errors import RegionError
from sunshade.image.exposure import Exposure
from sunshade.io.decode import WindowedMosaic, read_image, read_raw_regions
from sunshade.synthetic.camera import get_camera
from sunshade.synthetic.writers import write_dng
from tests.app.test_solve_orientation import window
from tests.conftest import sample

pytest.importorskip("imagecodecs")


def same_region(a, b):
    assert a.roi == b.roi and a.roi_viewer == b.roi_viewer
    assert (a.n_total, a.n_used, a.excluded, a.at_floor) == (b.n_total, b.n_used, b.excluded, b.at_floor)
    assert a.mean_value == b.mean_value and a.mean_rgb == b.mean_rgb
    assert np.array_equal(a.block_sums, b.block_sums) and np.array_equal(a.block_counts, b.block_counts)
    assert a.falloff_gain == b.falloff_gain and a.falloff_source == b.falloff_source
    assert a.orientation == b.orientation


def both(path, shadow=None, **kw):
    st = settings_from_keywords(dict(bootstrap=0, sun_zenith_deg=30.0, **kw))
    fast = solve(path, shadow, st, parallel_decode=False)
    full = solve(path, shadow, replace(st, full_decode=True), parallel_decode=False)
    same_region(fast.lit, full.lit)
    same_region(fast.shadow, full.shadow)
    assert fast.sun.ratio_lit_shadow == full.sun.ratio_lit_shadow
    assert fast.sun.sun_solid_angle_sr == full.sun.sun_solid_angle_sr
    return fast, full


@pytest.fixture(scope="module")
def oriented(tmp_path_factory):
    out = {}
    for o in range(1, 9):
        d = tmp_path_factory.mktemp(f"po{o}")
        synthetic.make_single(d, noise="iso", seed=3, size=(162, 122), occluder="edge", sun_zenith_deg=30.0,
                              orientation=o, albedo_gradient=0.0, texture_amplitude=0.05)
        out[o] = d
    return out


@pytest.mark.parametrize("orientation", range(1, 9))
def test_viewer_rois_in_every_orientation_are_exact(oriented, orientation):
    d = oriented[orientation]
    lit, umbra = np.load(d / "lit_mask.npy"), np.load(d / "umbra_mask.npy")
    x, y, w, h = window(lit, 25)
    sx, sy, sw, sh = window(umbra, 23)
    path = d / "frame.dng"
    regions = (("lit", (x, y, w, h)), ("shadow", (sx, sy, sw, sh)))
    assert choose_readers(Settings(lit_roi=regions[0][1], shadow_roi=regions[1][1]), path)[str(path)].partial
    fast, _ = both(path, lit_roi=(x, y, w, h), shadow_roi=(sx, sy, sw, sh))
    assert fast.lit.orientation == orientation
    img = read_raw_regions(path, regions)
    assert isinstance(img.mosaic, WindowedMosaic)
    full = read_image(path)
    assert (img.orientation, img.width, img.height) == (full.orientation, full.width, full.height)
    assert img.pattern.tolist() == full.pattern.tolist() and img.black.tolist() == full.black.tolist()
    assert img.white == full.white and np.array_equal(img.camera_to_xyz, full.camera_to_xyz)
    assert img.exposure == full.exposure and img.metadata == full.metadata


def test_gainmap_correction_is_exact(tmp_path):
    synthetic.make_single(tmp_path, noise="iso", seed=7, size=(320, 240), occluder="edge", sun_zenith_deg=30.0,
                          falloff_corner=0.55, albedo_gradient=0.0, texture_amplitude=0.0)
    lit, umbra = np.load(tmp_path / "lit_mask.npy"), np.load(tmp_path / "umbra_mask.npy")
    fast, _ = both(tmp_path / "frame.dng", lit_roi=window(lit, 31), shadow_roi=window(umbra, 27))
    assert fast.lit.falloff_source == "gainmap" and fast.shadow.falloff_gain != 1.0


def test_pair_with_odd_rois_is_exact(demo_pair):
    d, _ = demo_pair
    both(d / "lit.dng", d / "shadow.dng", lit_roi=(101, 51, 77, 63), shadow_roi=(33, 17, 91, 45))


def test_lossless_jpeg_tiles_are_exact_and_read_in_part(tmp_path):
    rng = np.random.default_rng(4)
    m = rng.integers(1500, 3000, (512, 640)).astype(np.uint16)
    m[:, 320:] = m[:, 320:] // 5 + 900
    cam = get_camera("canon-eos-5d-mark-ii").with_options(cfa="GBRG")
    p = write_dng(tmp_path / "t.dng", m, cam, Exposure(exposure_time_s=0.01, f_number=8.0, iso=100.0),
                  tile=64, compression="jpeg")
    rois = dict(lit_roi=(61, 63, 70, 5), shadow_roi=(447, 129, 130, 129))  # across tile edges
    choice = choose_readers(Settings(**rois), p)[str(p)]
    assert choice.partial and choice.touched.describe().startswith("reads 9 of 80 tiles (")
    both(p, **rois)


def test_gopro_sample_partial_equals_full_with_gainmaps():
    path = sample("gopro-hero6-walkway.dng")
    fast, _ = both(path, lit_roi=(101, 201, 301, 299), shadow_roi=(2001, 1501, 401, 399))
    assert fast.lit.orientation == 2 and fast.lit.falloff_source == "gainmap"
    assert fast.lit.roi == (4000 - 402, 202, 300, 298)  # mirrored, then shrunk to whole CFA tiles


def test_blackmagic_sample_falls_back_to_libraw_and_the_plan_says_so():
    path = sample("blackmagic-pocket4k-lake.dng")
    st = Settings(lit_roi=(100, 100, 200, 200), shadow_roi=(2100, 1500, 200, 200), bootstrap=0)
    choice = choose_readers(st, path)[str(path)]
    assert not choice.partial and "SOF1 DCT JPEG tiles" in choice.reason
    plan = make_plan([path], st)
    assert plan.runs("read-regions") is False and plan.runs("decode-raw") is True
    assert "SOF1" in plan.stage("read-regions").reason and "rawpy" in plan.modules_needed


def test_plan_reads_in_part_unless_full_decode(demo_pair):
    d, _ = demo_pair
    files = [d / "lit.dng", d / "shadow.dng"]
    st = Settings(lit_roi=(10, 10, 40, 40), shadow_roi=(60, 60, 40, 40))
    plan = make_plan(files, st)
    assert plan.runs("read-regions") is True and plan.runs("decode-raw") is False
    assert "rawpy" in plan.modules_skipped
    assert "reads 40 of " in plan.stage("read-regions").reason
    full = make_plan(files, replace(st, full_decode=True))
    assert full.runs("read-regions") is False and full.runs("decode-raw") is True
    assert "--full-decode" in full.stage("read-regions").reason
    # only the lit ROI given: the shadow frame is measured whole, through LibRaw
    half = make_plan(files, Settings(lit_roi=(10, 10, 40, 40)))
    assert half.runs("read-regions") is True and half.runs("decode-raw") is True


def test_regions_by_path():
    st = Settings(lit_roi=(0, 0, 4, 4), shadow_roi=(4, 4, 4, 4))
    assert regions_by_path(st, "a") == {"a": (("lit", (0, 0, 4, 4)), ("shadow", (4, 4, 4, 4)))}
    assert regions_by_path(st, "a", "b") == {"a": (("lit", (0, 0, 4, 4)),), "b": (("shadow", (4, 4, 4, 4)),)}
    assert regions_by_path(Settings(lit_roi=(0, 0, 4, 4)), "a", "b") == {"a": (("lit", (0, 0, 4, 4)),)}
    assert regions_by_path(Settings(lit_roi=(0, 0, 4, 4)), "a") == {}


def test_roi_outside_the_frame_is_the_same_region_error(demo_pair):
    d, _ = demo_pair
    st = Settings(lit_roi=(0, 0, 5000, 10), shadow_roi=(0, 0, 10, 10), bootstrap=0)
    with pytest.raises(RegionError) as fast:
        solve(d / "lit.dng", settings=st)
    with pytest.raises(RegionError) as full:
        solve(d / "lit.dng", settings=replace(st, full_decode=True))
    assert str(fast.value) == str(full.value)


def test_windowed_mosaic_refuses_pixels_it_did_not_read():
    m = WindowedMosaic((100, 100), [((10, 20, 8, 6), np.arange(48, dtype=np.uint16).reshape(6, 8))])
    assert m[20:26, 10:18].shape == (6, 8) and int(m[21:22, 11:12][0, 0]) == 9
    with pytest.raises(IndexError, match="not read"):
        m[0:10, 0:10]


def test_compressed_tiles_over_the_limit_go_to_libraw(tmp_path):
    from sunshade.app.partial import COMPRESSED_MAX_FRACTION

    m = np.full((256, 256), 2000, np.uint16)
    cam = get_camera("canon-eos-5d-mark-ii")
    exp = Exposure(exposure_time_s=0.01, f_number=8.0, iso=100.0)
    p = write_dng(tmp_path / "c.dng", m, cam, exp, tile=64, compression="jpeg")
    u = write_dng(tmp_path / "u.dng", m, cam, exp, tile=64)
    big = Settings(lit_roi=(0, 0, 256, 200), shadow_roi=(0, 200, 256, 56))  # all 16 tiles
    c = choose_readers(big, p)[str(p)]
    assert not c.partial and f"over {COMPRESSED_MAX_FRACTION:.0%} of the compressed data" in c.reason
    assert choose_readers(big, u)[str(u)].partial  # uncompressed: a memory map costs what it reads
