"""sunshade.synthetic.scene: the physics of the truth, the illuminants, the rendered mosaics,
determinism, shadows with penumbrae, albedo maps and the parameters' validation.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.image.exposure import Exposure
from sunshade.synthetic import scene as scene_mod
from sunshade.synthetic.camera import CFA_PATTERNS, get_camera
from sunshade.synthetic.scene import SceneParams, render_pair, render_single

SMALL = (96, 64)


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


@pytest.mark.parametrize("seed", range(4))
def test_a_pole_keeps_an_umbra_and_crosses_the_frame_whatever_its_penumbra(seed):
    """A pole's shadow is made wider than its penumbra (an erf tail counts as 6 sigma), and its
    base starts just below the frame: with sigma 15 px it still has an umbra wider than the tail
    needs, and a pole widened for an 80-px penumbra still crosses a good part of the frame."""
    cam = get_camera("canon-eos-5d-mark-ii")
    erf = render_single(SceneParams(size=(640, 480), occluder="pole", penumbra_px=0.0,
                                    penumbra_sigma_px=15.0, texture_amplitude=0.0), cam, seed)
    # Sun visibility under 1e-4 (1e-9 is the renderer's umbra, 6 sigma in).
    dark = float(np.mean(np.asarray(erf.frame.sun_visibility) < 1e-4))
    assert erf.truth["cast_shadow"] and dark > 0.03, dark
    default = render_single(SceneParams(size=(640, 480), occluder="pole", penumbra_px=8.0,
                                        texture_amplitude=0.0), cam, seed)
    wide = render_single(SceneParams(size=(640, 480), occluder="pole", penumbra_px=4.0, penumbra_end_px=80.0,
                                     texture_amplitude=0.0), cam, seed)
    assert wide.truth["umbra_fraction"] > 0.05, wide.truth["umbra_fraction"]
    # The default pole (0.12 of the frame's side wide) starts where it always did: 2 widths below.
    assert np.mean(default.polygon[[0, 3], 1]) == pytest.approx(480 + 2 * 0.12 * 480)
