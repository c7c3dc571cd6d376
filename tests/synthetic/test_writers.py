"""sunshade.synthetic.writers: the DNG round trip through rawpy, exifread and tifffile, the linear
and display files through OpenImageIO, and writes that leave nothing behind on failure.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.exposure import Exposure
from sunshade.io.atomic import atomic_path
from sunshade.synthetic import scene as scene_mod
from sunshade.synthetic import writers
from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
from sunshade.synthetic.scene import SceneParams, render_pair
from tests.synthetic.conftest import M5D2

SMALL = (96, 64)


# LibRaw's sRGB -> XYZ constant (cam_xyz_coeff), for rawpy's colour matrix.
LIBRAW_XYZ_RGB = np.array([[0.412453, 0.357580, 0.180423],
                           [0.212671, 0.715160, 0.072169],
                           [0.019334, 0.119193, 0.950227]])


@pytest.mark.parametrize("cfa, bits, camera", [
    ("RGGB", 14, "canon-eos-5d-mark-ii"),
    ("BGGR", 12, "canon-eos-5d-mark-ii"),
    ("GRBG", 16, "nikon-d3"),
    ("GBRG", 16, "generic-16bit"),
])
def test_dng_rawpy_round_trip(tmp_path, cfa, bits, camera):
    import rawpy

    cam = get_camera(camera).with_options(cfa=cfa, bits=bits)
    p = SceneParams(size=SMALL)
    r = render_pair(p, cam, 1, noise="iso")
    neutral = cam.neutral(r.lit.light.E_sun_XYZ + r.lit.light.E_sky_XYZ)
    path = writers.write_dng(tmp_path / "x.dng", r.lit.mosaic, cam, r.lit.exposure, as_shot_neutral=neutral)
    with rawpy.imread(str(path)) as raw:
        np.testing.assert_array_equal(raw.raw_image_visible, r.lit.mosaic)
        assert raw.color_desc == b"RGBG"
        # rawpy numbers the second green 3; map it back to G.
        letters = np.array(list("RGBG"))[raw.raw_pattern]
        assert "".join(letters.ravel()) == cfa
        # black_level_per_channel is indexed by rawpy's colour index (R, G, B, G2).
        idx = raw.raw_pattern.ravel()
        expected_black = [None] * 4
        for site, c in enumerate(idx):
            expected_black[c] = cam.black_per_site[site]
        assert list(raw.black_level_per_channel) == expected_black
        assert raw.white_level == cam.white_level
        assert raw.num_colors == 3
        # LibRaw: cam_rgb = M @ xyz_rgb, rows normalised; pre_mul = 1/row sums; rgb_cam = inv.
        cam_rgb = cam.matrix @ LIBRAW_XYZ_RGB
        pre_mul = 1.0 / cam_rgb.sum(axis=1)
        dwb = np.array(raw.daylight_whitebalance[:3])
        np.testing.assert_allclose(dwb / dwb[1], pre_mul / pre_mul[1], rtol=1e-4)
        np.testing.assert_allclose(np.array(raw.color_matrix)[:, :3],
                                   np.linalg.inv(np.diag(pre_mul) @ cam_rgb), atol=2e-4)
        # The camera white balance is the inverse AsShotNeutral.
        cwb = np.array(raw.camera_whitebalance[:3])
        np.testing.assert_allclose(cwb / cwb[1], (1 / neutral) / (1 / neutral[1]), rtol=1e-4)
        other = raw.other
        assert other.shutter_speed == pytest.approx(1 / 500, rel=1e-6)
        assert other.aperture == pytest.approx(8.0)
        assert other.iso_speed == pytest.approx(100.0)


def test_rawpy_rgb_xyz_matrix_is_libraw_table_not_the_dng(tmp_path):
    """A trap for readers: rgb_xyz_matrix comes from LibRaw's built-in table keyed by
    Make/Model (zero for unknown cameras); color_matrix follows the DNG's ColorMatrix1."""
    import dataclasses

    import rawpy

    nikon = get_camera("nikon-d3")
    mosaic = np.full((32, 32), 3000, np.uint16)
    canon_body = dataclasses.replace(get_camera("canon-eos-5d-mark-ii"), XYZ_to_camera=nikon.XYZ_to_camera)
    for cam, table in ((canon_body, M5D2), (get_camera("generic-16bit"), np.zeros((3, 3)))):
        path = writers.write_dng(tmp_path / f"{cam.name}.dng", mosaic, cam, DEFAULT_EXPOSURE)
        with rawpy.imread(str(path)) as raw:
            np.testing.assert_allclose(raw.rgb_xyz_matrix[:3], table, atol=1e-4)
            cam_rgb = cam.matrix @ LIBRAW_XYZ_RGB
            expected = np.linalg.inv(np.diag(1 / cam_rgb.sum(axis=1)) @ cam_rgb)
            np.testing.assert_allclose(np.array(raw.color_matrix)[:, :3], expected, atol=2e-4)


def test_dng_exposure_tags_exifread_tifffile(tmp_path):
    import exifread
    import tifffile

    cam = get_camera("canon-eos-5d-mark-ii")
    mosaic = np.full((16, 16), 2000, np.uint16)
    e = Exposure(exposure_time_s=1 / 250, f_number=5.6, iso=320)
    path = writers.write_dng(tmp_path / "x.dng", mosaic, cam, e, datetime_original="2023-08-01T14:05:06",
                             offset_time="+02:00",
                             gps={"latitude": 50.0755, "longitude": -14.4378, "altitude": -12.0})
    with open(path, "rb") as fh:
        tags = exifread.process_file(fh, details=False)
    for prefix in ("Image", "EXIF"):  # IFD0 copies and the Exif IFD
        assert str(tags[f"{prefix} ExposureTime"]) == "1/250"
        assert float(tags[f"{prefix} FNumber"].values[0]) == pytest.approx(5.6)
        assert tags[f"{prefix} ISOSpeedRatings"].values[0] == 320
        assert str(tags[f"{prefix} DateTimeOriginal"]) == "2023:08:01 14:05:06"
        assert str(tags[f"{prefix} OffsetTimeOriginal"]) == "+02:00"
    assert str(tags["GPS GPSLatitudeRef"]) == "N" and str(tags["GPS GPSLongitudeRef"]) == "W"
    d, m, s = (float(v) for v in tags["GPS GPSLatitude"].values)
    assert d + m / 60 + s / 3600 == pytest.approx(50.0755, abs=1e-6)
    assert tags["GPS GPSAltitudeRef"].values[0] == 1  # below sea level
    with tifffile.TiffFile(path) as tf:
        page = tf.pages[0]
        t = page.tags
        assert t["NewSubfileType"].value == 0
        assert t["PhotometricInterpretation"].value == 32803
        assert t["ExposureTime"].value == (1, 250)
        assert t["ISOSpeedRatings"].value == 320
        assert t["DNGVersion"].value == b"\x01\x04\x00\x00"
        assert t["CalibrationIlluminant1"].value == 21
        assert t["ExifTag"].value["FNumber"] == (28, 5)
        assert t["UniqueCameraModel"].value.startswith("Canon EOS 5D Mark II")
        np.testing.assert_array_equal(page.asarray(), mosaic)
        codes = [tag.code for tag in t.values()]
        assert codes == sorted(codes)


def test_dng_per_site_black_levels(tmp_path):
    import tifffile

    cam = get_camera("generic-16bit")
    r = render_pair(SceneParams(size=SMALL), cam, 0, noise="none")
    path = writers.write_dng(tmp_path / "b.dng", r.shadow.mosaic, cam, r.shadow.exposure)
    with tifffile.TiffFile(path) as tf:
        assert tf.pages[0].tags["BlackLevelRepeatDim"].value == (2, 2)
        assert tf.pages[0].tags["BlackLevel"].value == cam.black_per_site


def _read_oiio(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    pixels = inp.read_image(format="float")
    inp.close()
    return pixels, spec


def test_exr_and_tiff_values(all_formats):
    out, truth, r = all_formats
    cam = get_camera("canon-eos-5d-mark-ii")
    to_y = np.linalg.inv(scene_mod.XYZ_to_RGB_BT709())[1]
    ys = {}
    for name, frame in (("lit", r.lit), ("shadow", r.shadow)):
        expected = frame.rgb(cam)
        exr, spec = _read_oiio(out / f"{name}.exr")
        np.testing.assert_array_equal(exr, expected)
        assert spec.getattribute("ExposureTime") == pytest.approx(frame.exposure.exposure_time_s)
        assert spec.getattribute("FNumber") == pytest.approx(8.0)
        half, _ = _read_oiio(out / f"{name}.half.exr")
        np.testing.assert_allclose(half, expected, rtol=1e-3, atol=1e-6)
        tf, spec = _read_oiio(out / f"{name}.float.tif")
        np.testing.assert_array_equal(tf, expected)
        assert spec.getattribute("ExposureTime") == pytest.approx(frame.exposure.exposure_time_s)
        t16, spec = _read_oiio(out / f"{name}.tif")
        assert spec.format.basetype == __import__("OpenImageIO").UINT16
        np.testing.assert_allclose(t16, np.clip(expected, 0, 1), atol=0.51 / 65535)
        # Normalised by exposure, luminance ratios are the truth's k.
        ys[name] = float((exr.reshape(-1, 3) @ to_y).mean()) / frame.exposure.luminance_exposure_s
    assert ys["lit"] / ys["shadow"] == pytest.approx(truth["ratio_lit_shadow"], rel=1e-5)


def test_jpeg_is_srgb_encoded(all_formats):
    import colour

    out, truth, r = all_formats
    jpg, spec = _read_oiio(out / "lit.jpg")
    assert spec.format.basetype == __import__("OpenImageIO").UINT8
    expected = colour.cctf_encoding(np.clip(r.lit.rgb(get_camera("canon-eos-5d-mark-ii")), 0, 1), function="sRGB")
    assert jpg.shape == expected.shape
    np.testing.assert_allclose(jpg.mean(axis=(0, 1)), expected.mean(axis=(0, 1)), atol=1.5 / 255)
    assert np.abs(jpg - expected).mean() < 3 / 255
    assert spec.getattribute("ExposureTime") == pytest.approx(1 / 500)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "a.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    writers.write_json(target, {"a": 1})
    assert target.stat().st_mode & 0o044  # readable by others, not mkstemp's 0600
    target.unlink()
    with pytest.raises(ValueError, match="uint16"):
        writers.write_dng(tmp_path / "a.dng", np.zeros((4, 4), np.float32), get_camera("nikon-d3"), DEFAULT_EXPOSURE)
    assert list(tmp_path.iterdir()) == []
    # A folder that cannot be made is the OSError itself, for `sunshade synth` to word.
    (tmp_path / "file").write_text("")
    with pytest.raises(OSError):
        writers.write_json(tmp_path / "file" / "a.json", {"a": 1})
