"""sunshade.synthetic.camera: presets, exposure calibration and noise that follows the gain."""

from __future__ import annotations

import numpy as np
import pytest

import sunshade.cli.synth
from sunshade.image.exposure import Exposure
from sunshade.synthetic import camera as cam_mod
from sunshade.synthetic.camera import CAMERAS, DEFAULT_EXPOSURE, CameraModel, get_camera
from sunshade.synthetic.scene import SceneParams, render_pair
from tests.synthetic.conftest import M5D2

SMALL = (96, 64)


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
