"""Tests of the synthetic generator itself: physics of the truth, determinism,
camera model, DNG round trip through rawpy/exifread/tifffile, the linear and
display writers through OpenImageIO, masks, and ``sunshade synth``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import sunshade.cli.synth
from sunshade import synthetic
from sunshade.image.exposure import Exposure
from sunshade.io.atomic import atomic_path
from sunshade.synthetic import camera as cam_mod
from sunshade.synthetic import scene as scene_mod
from sunshade.synthetic import writers
from sunshade.synthetic.camera import CAMERAS, CFA_PATTERNS, DEFAULT_EXPOSURE, CameraModel, get_camera
from sunshade.synthetic.scene import SceneParams, render_pair, render_single

SMALL = (96, 64)
M5D2 = np.array([[4716, 603, -830], [-7798, 15474, 2480], [-1496, 1937, 6651]]) / 1e4
# LibRaw's sRGB -> XYZ constant (cam_xyz_coeff), for rawpy's colour matrix.
LIBRAW_XYZ_RGB = np.array([[0.412453, 0.357580, 0.180423],
                           [0.212671, 0.715160, 0.072169],
                           [0.019334, 0.119193, 0.950227]])


def superpixel_camera_means(mosaic, camera, exposure, mask=None):
    """Mean camera-native signal (R, G, B) [cd m-2] over 2x2 superpixels (optionally masked)."""
    h, w = mosaic.shape
    planes = {0: [], 1: [], 2: []}
    scale = camera.dn_per_signal(exposure)
    for site, ch in enumerate(camera.site_channels):
        dy, dx = divmod(site, 2)
        p = (mosaic[dy::2, dx::2].astype(np.float64) - camera.black_per_site[site]) / scale
        planes[ch].append(p)
    sp = np.stack([planes[0][0], np.mean(planes[1], axis=0), planes[2][0]], axis=-1)
    if mask is not None:
        sp = sp[mask]
    return sp.reshape(-1, 3).mean(axis=0)


def luminance(cam_rgb, camera):
    return float((np.linalg.inv(camera.matrix) @ cam_rgb)[1])


# ------------------------------------------------------------------ physics of the truth
def test_truth_physics_closed_forms():
    from sunshade.physics.radiometry import sun_solid_angle

    p = SceneParams(size=SMALL, sun_solid_angle_sr=6.8e-5, sun_sky_luminance_ratio=250000,
                    sun_zenith_deg=40.0, sky_view_factor=0.8, sky_luminance_cd_m2=4000)
    cam = get_camera("canon-eos-5d-mark-ii")
    t = render_pair(p, cam, 0, noise="none").truth
    L = 4000.0
    e_sky = np.pi * L
    e_sun = 250000 * L * 6.8e-5 * np.cos(np.deg2rad(40.0))
    assert t["illuminance_sky_lx"] == pytest.approx(e_sky)
    assert t["illuminance_sun_lx"] == pytest.approx(e_sun)
    assert t["ratio_lit_shadow"] == pytest.approx((e_sun + e_sky) / (0.8 * e_sky))
    assert t["sun_fraction"] == pytest.approx(e_sun / (e_sun + e_sky))
    assert t["sun_to_sky_irradiance"] == pytest.approx(e_sun / e_sky)
    # The solver's closed form inverts the generator exactly.
    omega = sun_solid_angle(250000, t["ratio_lit_shadow"], 40.0, 0.8)
    assert float(omega) == pytest.approx(6.8e-5, rel=1e-12)
    assert t["sun_luminance_cd_m2"] == pytest.approx(250000 * L)


def test_illuminant_colours_are_daylight_and_differ():
    import colour

    light = scene_mod.illumination(SceneParams(size=SMALL))
    np.testing.assert_allclose(light.sun_xy, colour.temperature.CCT_to_xy_CIE_D(5500), atol=1e-12)
    np.testing.assert_allclose(light.sky_xy, colour.temperature.CCT_to_xy_CIE_D(12000), atol=1e-12)
    x, y = light.sky_xy
    np.testing.assert_allclose(light.E_sky_XYZ, light.E_sky_lx * np.array([x / y, 1, (1 - x - y) / y]))
    assert light.E_sun_XYZ[1] == pytest.approx(light.E_sun_lx)
    assert light.sky_xy[1] < light.sun_xy[1] and light.sky_xy[0] < light.sun_xy[0]  # bluer sky
    with pytest.raises(ValueError, match="sun_cct_k and sky_cct_k must differ"):
        SceneParams(size=SMALL, sun_cct_k=6500, sky_cct_k=6500)


def test_green_channel_ratio_is_visibly_wrong_and_recorded():
    from sunshade.physics.radiometry import sun_solid_angle

    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=SMALL)
    t = render_pair(p, cam, 0, noise="none").truth
    k, kg = t["ratio_lit_shadow"], t["ratio_lit_shadow_green"]
    assert abs(kg / k - 1) > 0.02
    assert t["green_ratio_relative_error"] == pytest.approx(kg / k - 1)
    assert t["sun_solid_angle_from_green_sr"] == pytest.approx(
        float(sun_solid_angle(p.sun_sky_luminance_ratio, kg, p.sun_zenith_deg, p.sky_view_factor)))
    assert t["ratio_lit_shadow_camera_rgb"][1] == kg


@pytest.mark.parametrize("cfa", CFA_PATTERNS)
def test_pair_mosaic_reproduces_k_and_green_ratio(cfa):
    """Luminance from the colour matrix gives k; the green channel gives the recorded green ratio."""
    cam = get_camera("canon-eos-5d-mark-ii").with_options(cfa=cfa)
    p = SceneParams(size=(128, 96), albedo_tint=(1.03, 0.9), albedo_gradient=0.3)
    lit_exp = Exposure(exposure_time_s=1 / 500, f_number=8, iso=100)
    sh_exp = Exposure(exposure_time_s=1 / 125, f_number=5.6, iso=200)
    r = render_pair(p, cam, 3, exposure=lit_exp, shadow_exposure=sh_exp, noise="none")
    c_lit = superpixel_camera_means(r.lit.mosaic, cam, lit_exp)
    c_sh = superpixel_camera_means(r.shadow.mosaic, cam, sh_exp)
    assert luminance(c_lit, cam) / luminance(c_sh, cam) == pytest.approx(r.truth["ratio_lit_shadow"], rel=2e-4)
    assert c_lit[1] / c_sh[1] == pytest.approx(r.truth["ratio_lit_shadow_green"], rel=2e-4)
    np.testing.assert_allclose(c_lit / c_sh, r.truth["ratio_lit_shadow_camera_rgb"], rtol=2e-4)


def test_exposure_scaling_and_default_level():
    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=SMALL, texture_amplitude=0.0, albedo_gradient=0.0)
    e1 = DEFAULT_EXPOSURE
    e2 = Exposure(exposure_time_s=e1.exposure_time_s * 2, f_number=e1.f_number * 2, iso=e1.iso * 8)
    r = render_pair(p, cam, 0, exposure=e1, shadow_exposure=e2, noise="none")
    dn_lit = r.lit.mosaic.astype(float) - 1024
    # Default exposure: a grey card in sun sits at a sensible fraction of full scale.
    frac = dn_lit.max() / (cam.white_level - 1024)
    assert 0.08 < frac < 0.5
    # DN ∝ L t ISO / N^2: the shadow with 4x the exposure scale is 4x brighter than at e1.
    r1 = render_pair(p, cam, 0, exposure=e1, noise="none")
    sh1 = r1.shadow.mosaic.astype(float) - 1024
    sh2 = r.shadow.mosaic.astype(float) - 1024
    assert sh2.mean() / sh1.mean() == pytest.approx(4.0, rel=2e-3)
    # The calibration: camera-native channel c at L t S / N^2 = 120 cd s m-2 is the white level.
    assert cam.dn_per_signal(e1) == pytest.approx((cam.white_level - 1024) * e1.luminance_exposure_s / 120.0)


def test_clipping_at_white_level_is_recorded(tmp_path):
    truth = synthetic.make_pair(tmp_path, size=SMALL, noise="none", exposure={"exposure_time_s": 1 / 125,
                                                                           "f_number": 8, "iso": 200})
    import rawpy

    with rawpy.imread(str(tmp_path / "lit.dng")) as raw:
        img = raw.raw_image_visible
        assert img.max() == 15600
    assert truth["images"]["lit"]["clipped_fraction"] > 0.5
    assert truth["images"]["shadow"]["clipped_fraction"] < truth["images"]["lit"]["clipped_fraction"]


# ------------------------------------------------------------------ camera model
def test_camera_presets_and_options():
    assert set(CAMERAS) == set(sunshade.cli.synth._CAMERA_NAMES)
    c = get_camera("canon-eos-5d-mark-ii")
    np.testing.assert_allclose(c.matrix, M5D2)
    c12 = c.with_options(bits=12, cfa="gbrg")
    assert (c12.bits, c12.cfa, c12.black_level, c12.white_level) == (12, "GBRG", 256, 3899)
    c16 = c.with_options(bits=16)
    assert (c16.black_level, c16.white_level) == (4096, 62403)
    assert cam_mod.cfa_site_channels("BGGR") == (2, 1, 1, 0)
    with pytest.raises(ValueError, match="cfa"):
        c.with_options(cfa="RGBG")
    with pytest.raises(ValueError, match="black_level < white_level"):
        CameraModel(name="x", make="x", model="x", XYZ_to_camera=np.eye(3), black_level=5000,
                    white_level=4000, bits=12)
    with pytest.raises(KeyError, match="unknown camera"):
        get_camera("leica")
    with pytest.raises(ValueError, match="iso must be"):
        Exposure(iso=0)
    assert DEFAULT_EXPOSURE == Exposure(exposure_time_s=1 / 500, f_number=8.0, iso=100.0)


def test_noise_statistics_follow_the_gain():
    """Shot noise is Poisson in electrons; the gain (e-/DN) falls as the ISO rises."""
    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=(256, 192), texture_amplitude=0.0, albedo_gradient=0.0)
    e = Exposure(exposure_time_s=1 / 500, f_number=8, iso=400)
    exact = render_pair(p, cam, 5, exposure=e, noise="none").lit.mosaic
    for mode in ("iso", "low"):
        noisy = render_pair(p, cam, 5, exposure=e, noise=mode).lit.mosaic
        g = cam.electrons_per_dn(e.iso, mode)
        for site in range(4):
            dy, dx = divmod(site, 2)
            ref = exact[dy::2, dx::2].astype(float) - 1024
            got = noisy[dy::2, dx::2].astype(float)
            expected_var = ref.mean() / g + (cam.read_noise_e / g) ** 2 + 1 / 12
            assert got.var() == pytest.approx(expected_var, rel=0.12)
            assert got.mean() - 1024 == pytest.approx(ref.mean(), rel=3e-3)
    assert cam.electrons_per_dn(400, "iso") == pytest.approx(cam.electrons_per_dn(100, "iso") / 4)
    assert cam.electrons_per_dn(400, "low") == cam.electrons_per_dn(100, "iso")


# ------------------------------------------------------------------ determinism
def test_deterministic_given_seed(tmp_path):
    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=SMALL)
    a = render_single(p, cam, 7, noise="iso")
    b = render_single(p, cam, 7, noise="iso")
    c = render_single(p, cam, 8, noise="iso")
    np.testing.assert_array_equal(a.frame.mosaic, b.frame.mosaic)
    assert not np.array_equal(a.frame.mosaic, c.frame.mosaic)
    # The texture and shadow do not depend on the noise switch.
    d = render_single(p, cam, 7, noise="none")
    np.testing.assert_array_equal(a.frame.albedo, d.frame.albedo)
    np.testing.assert_array_equal(a.umbra_mask, d.umbra_mask)
    t1 = synthetic.make_pair(tmp_path / "1", size=SMALL, seed=2)
    t2 = synthetic.make_pair(tmp_path / "2", size=SMALL, seed=2)
    assert t1 == t2
    assert (tmp_path / "1" / "lit.dng").read_bytes() == (tmp_path / "2" / "lit.dng").read_bytes()


# ------------------------------------------------------------------ DNG round trip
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


# ------------------------------------------------------------------ linear and display files
@pytest.fixture(scope="module")
def all_formats(tmp_path_factory):
    out = tmp_path_factory.mktemp("formats")
    truth = synthetic.make_pair(out, size=(128, 96), seed=4, noise="none",
                                formats="dng,exr,exr-half,tiff,tiff-float,jpeg",
                                shadow_exposure={"exposure_time_s": 1 / 125, "f_number": 8, "iso": 100})
    p = SceneParams(size=(128, 96))
    r = render_pair(p, get_camera("canon-eos-5d-mark-ii"), np.random.default_rng(4), noise="none",
                    shadow_exposure=Exposure(exposure_time_s=1 / 125))
    return out, truth, r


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


def test_truth_json_contents(all_formats):
    out, truth, _ = all_formats
    on_disk = json.loads((out / "truth.json").read_text())
    assert on_disk == truth
    for key in ("sun_solid_angle_sr", "sun_sky_luminance_ratio", "sun_zenith_deg", "sky_view_factor",
                "ratio_lit_shadow", "ratio_lit_shadow_green", "sun_fraction", "sun_to_sky_irradiance",
                "sky_luminance_cd_m2", "sun_xy", "sky_xy", "sun_cct_k", "sky_cct_k", "camera", "noise",
                "seed", "image_size", "files", "images"):
        assert key in truth, key
    assert truth["images"]["shadow"]["exposure_time_s"] == pytest.approx(1 / 125)
    assert truth["images"]["lit"]["files"]["dng"] == "lit.dng"
    assert truth["camera"]["color_matrix_XYZ_to_camera"] == M5D2.tolist()
    for name in truth["files"]:
        assert (out / name).is_file()
    # No temporary files left behind by the atomic writers.
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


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


# ------------------------------------------------------------------ single frame and masks
@pytest.mark.parametrize("occluder", ["blob", "pole", "edge"])
def test_single_frame_masks_and_physics(tmp_path, occluder):
    import OpenImageIO as oiio

    truth = synthetic.make_single(tmp_path, size=(160, 120), seed=2, noise="none", occluder=occluder,
                                  penumbra_px=10, albedo_gradient=0.3, patch_albedo_factor=0.5,
                                  sky_view_factor=0.85)
    umbra = np.load(tmp_path / truth["masks"]["umbra_npy"])
    lit = np.load(tmp_path / truth["masks"]["lit_npy"])
    vis = np.load(tmp_path / truth["masks"]["sun_visibility_npy"])
    np.testing.assert_array_equal(umbra, vis == 0)
    np.testing.assert_array_equal(lit, vis == 1)
    assert umbra.any() and lit.any() and not (umbra & lit).any()
    png = oiio.ImageBuf(str(tmp_path / truth["masks"]["umbra_png"])).get_pixels(oiio.UINT8)
    np.testing.assert_array_equal(png.reshape(umbra.shape) > 127, umbra)
    assert truth["umbra_fraction"] == pytest.approx(umbra.mean())
    assert truth["penumbra_px"] == 10
    # Luminance / albedo in umbra vs lit is k (the gradient and the patch cancel per pixel).
    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=(160, 120), occluder=occluder, penumbra_px=10, albedo_gradient=0.3,
                    patch_albedo_factor=0.5, sky_view_factor=0.85)
    r = render_single(p, cam, np.random.default_rng(2), noise="none")
    xyz = r.frame.radiance_XYZ()
    y_over_a = xyz[..., 1] / r.frame.albedo
    k = y_over_a[lit].mean() / y_over_a[umbra].mean()
    assert k == pytest.approx(truth["ratio_lit_shadow"], rel=1e-5)
    assert truth["ratio_lit_shadow"] == pytest.approx(
        (truth["illuminance_sun_lx"] + truth["illuminance_sky_lx"]) / (0.85 * truth["illuminance_sky_lx"]))


def test_penumbra_width_and_profile():
    from scipy import ndimage

    poly = np.array([[-1000.0, 60.25], [1000.0, 60.25], [1000.0, 2000.0], [-1000.0, 2000.0]])
    vis = scene_mod.sun_visibility(poly, (64, 120), 20.0)
    col = vis[:, 10]
    # A disc sun: visibility falls from 1 to 0 over 20 px centred on the geometric edge.
    y = np.arange(120) + 0.5
    assert np.all(col[y < 60.25 - 10] == 1) and np.all(col[y > 60.25 + 10] == 0)
    np.testing.assert_allclose(col, scene_mod._disc_edge_fraction((60.25 - y) / 10.0), atol=1e-6)
    assert 0.4 < col[60] < 0.6
    # For any shape, umbra and fully lit pixels are at least one penumbra width apart.
    blob = scene_mod.occluder_polygon("blob", (200, 160), np.random.default_rng(0))
    v2 = scene_mod.sun_visibility(blob, (200, 160), 16.0)
    dist = ndimage.distance_transform_edt(v2 != 1)
    assert dist[v2 == 0].min() >= 15.0
    hard = scene_mod.sun_visibility(blob, (200, 160), 0.0)
    assert set(np.unique(hard)) <= {0.0, 1.0}


def test_rasterize_polygon_area():
    sq = np.array([[10.0, 10.0], [50.0, 10.0], [50.0, 30.0], [10.0, 30.0]])
    m = scene_mod.rasterize_polygon(sq, (64, 48))
    assert m.sum() == 40 * 20 and m[10, 10] and not m[30, 50]
    tri = np.array([[0.0, 0.0], [64.0, 0.0], [0.0, 48.0]])
    assert scene_mod.rasterize_polygon(tri, (64, 48)).sum() == pytest.approx(64 * 48 / 2, rel=0.02)


def test_albedo_map_gradient_and_texture():
    p = SceneParams(size=(200, 100), albedo=0.2, texture_amplitude=0.1, albedo_gradient=0.4)
    a, patch, info = scene_mod.albedo_map(p, np.random.default_rng(1))
    assert a.dtype == np.float32 and a.shape == (100, 200) and patch is None
    assert a.mean() == pytest.approx(0.2, rel=0.05)
    flat = scene_mod.albedo_map(SceneParams(size=(200, 100), texture_amplitude=0.0, albedo_gradient=0.4),
                                np.random.default_rng(1))[0]
    assert flat.max() / flat.min() == pytest.approx(1.2 / 0.8, rel=0.02)  # +-20 % corner to corner
    assert SceneParams(size=(200, 100)).as_dict()["size"] == [200, 100]


@pytest.mark.parametrize("kwargs, match", [
    ({"size": (15, 20)}, "size"),
    ({"sun_zenith_deg": 90}, "sun_zenith_deg"),
    ({"sky_view_factor": 0}, "sky_view_factor"),
    ({"occluder": "tree"}, "occluder"),
    ({"patch_albedo_factor": 1.5}, "patch_albedo_factor"),
])
def test_scene_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SceneParams(**kwargs)


# ------------------------------------------------------------------ CLI
def test_cli_pair_and_single(tmp_path, capsys):
    from sunshade import cli

    rc = cli.run(["synth", str(tmp_path / "p"), "--seed", "1", "--size", "64x48", "--noise", "none",
                  "--shadow-exposure-time", "0.008", "--cfa", "GRBG", "--bits", "12"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "lit.dng" in out and "shadow.dng" in out and "k = E_lit/E_shadow" in out
    truth = json.loads((tmp_path / "p" / "truth.json").read_text())
    assert truth["kind"] == "pair" and truth["camera"]["cfa"] == "GRBG" and truth["camera"]["bits"] == 12
    assert truth["images"]["shadow"]["exposure_time_s"] == 0.008
    rc = cli.run(["synth", str(tmp_path / "s"), "--kind", "single", "--size", "64x48", "--formats",
                  "dng,jpeg", "--occluder", "edge", "--penumbra", "4"])
    assert rc == 0
    assert (tmp_path / "s" / "frame.jpg").is_file() and (tmp_path / "s" / "umbra_mask.png").is_file()


@pytest.mark.parametrize("argv, flag", [
    (["--cfa", "RGBW"], "--cfa"),
    (["--size", "640"], "--size"),
    (["--sun-zenith", "95"], "--sun-zenith"),
    (["--sky-view-factor", "1.5"], "--sky-view-factor"),
    (["--formats", "dng,png"], "--formats"),
    (["--noise", "loud"], "--noise"),
    (["--iso", "-100"], "--iso"),
    (["--camera", "leica"], "--camera"),
    (["--penumbra", "-1"], "--penumbra"),
])
def test_cli_usage_errors_name_the_flag(tmp_path, capsys, argv, flag):
    from sunshade import cli
    from sunshade.errors import UsageError

    rc = cli.run(["synth", str(tmp_path / "x"), "--size", "64x48", *argv] if argv[0] != "--size"
                 else ["synth", str(tmp_path / "x"), *argv])
    assert rc == 2
    assert flag in capsys.readouterr().err
    parser = cli.build_parser("synth")
    args = parser.parse_args(["synth", str(tmp_path / "y"), "--size", "64x48", *argv]
                             if argv[0] != "--size" else ["synth", str(tmp_path / "y"), *argv])
    with pytest.raises(UsageError, match=flag):
        args.func(args)
    assert not (tmp_path / "y").exists()


def test_cli_import_is_light():
    """``sunshade --help`` lists ``synth`` without importing it; ``synth --help`` loads no decoder."""
    code = ("import sys, sunshade.synthetic, sunshade.cli as c; c.build_parser(); "
            "heavy = [m for m in ('numpy', 'OpenImageIO', 'colour', 'tifffile', 'rawpy', 'scipy') "
            "if m in sys.modules]; c.build_parser('synth'); "
            "heavy += [m for m in ('OpenImageIO', 'colour', 'tifffile', 'rawpy', 'scipy') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
