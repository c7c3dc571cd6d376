"""sunshade.synthetic.make: pairs and single frames on disk with their truth.json and masks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.synthetic.camera import get_camera
from sunshade.synthetic.scene import SceneParams, XYZ_to_RGB_BT709, render_single
from tests.synthetic.conftest import M5D2

SMALL = (96, 64)


def test_clipping_at_white_level_is_recorded(tmp_path):
    truth = synthetic.make_pair(tmp_path, size=SMALL, noise="none", exposure={"exposure_time_s": 1 / 125,
                                                                           "f_number": 8, "iso": 200})
    import rawpy

    with rawpy.imread(str(tmp_path / "lit.dng")) as raw:
        img = raw.raw_image_visible
        assert img.max() == 15600
    assert truth["images"]["lit"]["clipped_fraction"] > 0.5
    assert truth["images"]["shadow"]["clipped_fraction"] < truth["images"]["lit"]["clipped_fraction"]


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
    # Luminance / albedo in umbra vs lit is k (the gradient and the patch cancel per pixel);
    # luminance up to the exposure's scale, from the linear RGB the EXR and TIFF writers save.
    cam = get_camera("canon-eos-5d-mark-ii")
    p = SceneParams(size=(160, 120), occluder=occluder, penumbra_px=10, albedo_gradient=0.3,
                    patch_albedo_factor=0.5, sky_view_factor=0.85)
    r = render_single(p, cam, np.random.default_rng(2), noise="none")
    y = r.frame.rgb(cam) @ np.linalg.inv(XYZ_to_RGB_BT709())[1]
    y_over_a = y / r.frame.albedo
    k = y_over_a[lit].mean() / y_over_a[umbra].mean()
    assert k == pytest.approx(truth["ratio_lit_shadow"], rel=1e-5)
    assert truth["ratio_lit_shadow"] == pytest.approx(
        (truth["illuminance_sun_lx"] + truth["illuminance_sky_lx"]) / (0.85 * truth["illuminance_sky_lx"]))
