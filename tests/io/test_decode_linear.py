"""Done-when of issue 15, item 3: a LinearRaw DNG (three samples per pixel, per-sample black and white
levels) is measured as camera RGB with samples of one pixel, Ω within 1 %, through LibRaw and, for
the files LibRaw refuses (Deflate), through tifffile."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.app.config import Settings
from sunshade.app.solve import solve
from sunshade.io.decode import read_image
from sunshade.synthetic.camera import get_camera
from sunshade.synthetic.lens import linear_stack
from sunshade.synthetic.make import DEFAULT_CAMERA
from sunshade.synthetic.scene import SceneParams, render_single
from sunshade.synthetic.writers import write_linear_dng
from tests.app.test_falloff import nearest_window

BLACK, WHITE = (100, 110, 120), (14000, 15000, 16000)


@pytest.fixture(scope="module")
def scene():
    cam = get_camera(DEFAULT_CAMERA)
    p = SceneParams(size=(192, 144), occluder="edge", sun_zenith_deg=30.0, albedo_gradient=0.0,
                    texture_amplitude=0.0)
    r = render_single(p, cam, np.random.default_rng(3), noise="none")
    stored = linear_stack(r.frame, cam, black=BLACK, white=WHITE)
    return cam, r, stored


@pytest.mark.parametrize("compression,tile,reader", [(None, None, "LibRaw"), ("jpeg", 16, "LibRaw"),
                                                     ("deflate", None, "tifffile")])
def test_linear_dng_gives_omega_within_1_percent(tmp_path, scene, compression, tile, reader):
    cam, r, stored = scene
    path = write_linear_dng(tmp_path / "linear.dng", stored, cam, r.frame.exposure, black=BLACK, white=WHITE,
                            compression=compression, tile=tile, orientation=8)
    img = read_image(path)
    assert img.kind == "linear" and img.unit == 1 and img.matrix_source == "DNG ColorMatrix"
    assert img.orientation == 8 and (reader in img.orientation_source or reader == "LibRaw")
    assert np.array_equal(img.clip_level, np.float32(np.subtract(WHITE, BLACK)))
    assert np.array_equal(img.rgb[0, 0], stored[0, 0].astype(np.float32) - np.float32(BLACK))
    # Regions picked in the viewer (rotated 90° CCW).
    lit, umbra = np.rot90(r.lit_mask), np.rot90(r.umbra_mask)
    h, w = lit.shape
    st = Settings(lit_roi=nearest_window(lit, 24, (h / 2, w / 2)), shadow_roi=nearest_window(umbra, 24, (h / 2, w / 2)),
                  sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(path, settings=st, truth=r.truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    assert sol.to_dict()["lit"]["kind"] == "linear" and sol.lit.unit == 1


def test_per_sample_white_levels_clip_each_channel(tmp_path, scene):
    cam, r, _ = scene
    stored = np.zeros((64, 64, 3), np.uint16)
    stored[...] = (5000, 5000, 5000)
    stored[:32, :, 0] = WHITE[0]  # red at its own white level: clipped, though below the others'
    path = write_linear_dng(tmp_path / "clip.dng", stored, cam, r.frame.exposure, black=BLACK, white=WHITE)
    from sunshade.image.samples import samples

    s = samples(read_image(path), None)
    assert s.clipped[:32].all() and not s.clipped[32:].any()
    stored[...] = BLACK
    stored[:, :8] = 0  # the ADC floor below a black level of 100
    path = write_linear_dng(tmp_path / "floor.dng", stored, cam, r.frame.exposure, black=BLACK, white=WHITE)
    s = samples(read_image(path), None)
    assert s.floor[:, :8].all() and not s.floor[:, 8:].any()


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("compression", [None, "deflate"])  # LibRaw's flip; tifffile's Orientation tag
def test_linear_dng_in_every_orientation(tmp_path, scene, orientation, compression):
    from tests.image.test_orient import VIEWER

    cam, r, stored = scene
    path = write_linear_dng(tmp_path / "linear.dng", stored, cam, r.frame.exposure, black=BLACK, white=WHITE,
                            compression=compression, orientation=orientation)
    lit, umbra = VIEWER[orientation](r.lit_mask), VIEWER[orientation](r.umbra_mask)
    h, w = lit.shape
    st = Settings(lit_roi=nearest_window(lit, 24, (h / 2, w / 2)),
                  shadow_roi=nearest_window(umbra, 24, (h / 2, w / 2)), sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(path, settings=st, truth=r.truth)
    assert sol.lit.orientation == orientation
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth


@pytest.mark.parametrize("compression", [None, "deflate"])
def test_linearization_table(tmp_path, scene, compression):
    """Stored codes go through the LinearizationTable before the (linear) black and white levels."""
    cam, r, stored = scene
    table = np.rint((np.arange(4096) / 4095.0) ** 2 * 16383).astype(np.uint16)  # square-law coding
    codes = np.clip(np.searchsorted(table, stored), 0, 4095)
    lower = np.clip(codes - 1, 0, 4095)  # the nearest code, not the next one up
    codes = np.where(np.abs(table[lower].astype(int) - stored) < np.abs(table[codes].astype(int) - stored),
                     lower, codes).astype(np.uint16)
    path = write_linear_dng(tmp_path / "lut.dng", codes, cam, r.frame.exposure, black=BLACK, white=WHITE,
                            compression=compression, linearization_table=table)
    img = read_image(path)
    assert np.array_equal(img.rgb[5, 7], table[codes[5, 7]].astype(np.float32) - np.float32(BLACK))
    h, w = r.lit_mask.shape
    st = Settings(lit_roi=nearest_window(r.lit_mask, 24, (h / 2, w / 2)),
                  shadow_roi=nearest_window(r.umbra_mask, 24, (h / 2, w / 2)), sun_zenith_deg=30.0,
                  bootstrap=0)
    sol = solve(path, settings=st, truth=r.truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
