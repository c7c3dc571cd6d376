"""Done-when of issue 15, item 1: regions picked as a viewer shows the photo, for all eight
EXIF orientations and every input kind (RAW DNG through LibRaw's flip, EXR/TIFF/JPEG through
OpenImageIO's Orientation attribute), give the scene's Ω within 1 %."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import Settings, settings_from_keywords
from sunshade.app.solve import solve
from sunshade.errors import RegionError
from tests.image.test_orient import VIEWER

SIZE = (162, 122)  # windows at odd viewer positions move the CFA phase when mirrored


def window(mask: np.ndarray, side: int) -> tuple[int, int, int, int]:
    """An X,Y,W,H square wholly inside ``mask``, the one nearest the mask's centre of mass."""
    c = np.pad(np.cumsum(np.cumsum(mask.astype(np.int64), 0), 1), ((1, 0), (1, 0)))
    full = (c[side:, side:] - c[:-side, side:] - c[side:, :-side] + c[:-side, :-side]) == side * side
    ys, xs = np.nonzero(full)
    assert ys.size, "no window fits"
    cy, cx = np.argwhere(mask).mean(axis=0)
    k = np.argmin((ys + side / 2 - cy) ** 2 + (xs + side / 2 - cx) ** 2)
    return int(xs[k]), int(ys[k]), side, side


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    out = {}
    for o in range(1, 9):
        d = tmp_path_factory.mktemp(f"orient{o}")
        truth = synthetic.make_single(d, formats="dng,exr,tiff,jpeg", noise="none", seed=5, size=SIZE,
                                      occluder="edge", sun_zenith_deg=30.0, orientation=o,
                                      albedo_gradient=0.0, texture_amplitude=0.02)
        out[o] = (d, truth)
    return out


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("fmt", ["dng", "exr", "tif"])
def test_viewer_rois_give_omega_within_1_percent(scenes, orientation, fmt):
    d, truth = scenes[orientation]
    umbra, lit = np.load(d / "umbra_mask.npy"), np.load(d / "lit_mask.npy")
    assert umbra.shape == VIEWER[orientation](np.zeros((SIZE[1], SIZE[0]))).shape  # written as a viewer shows it
    lit_roi, sh_roi = window(lit, 24), window(umbra, 24)
    st = Settings(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(d / f"frame.{fmt}", settings=st, truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    j = sol.to_dict()
    assert j["lit"]["orientation"] == orientation and j["lit"]["roi_coords"] == "viewer"
    assert j["lit"]["roi_given"] == list(lit_roi)
    # The measured rectangle lies inside the given one, in viewer coordinates.
    x, y, w, h = j["shadow"]["roi_viewer"]
    assert umbra[y:y + h, x:x + w].all() and j["shadow"]["roi"] == j["shadow"]["roi_viewer"]
    # The same pixels named in sensor coordinates give the same k.
    st2 = Settings(lit_roi=tuple(j["lit"]["roi_sensor"]), shadow_roi=tuple(j["shadow"]["roi_sensor"]),
                   sun_zenith_deg=30.0, bootstrap=0, roi_coords="sensor")
    sol2 = solve(d / f"frame.{fmt}", settings=st2)
    assert sol2.sun.ratio_lit_shadow == pytest.approx(sol.sun.ratio_lit_shadow, rel=1e-12)
    j2 = sol2.to_dict()
    assert j2["lit"]["roi"] == j["lit"]["roi_sensor"] and j2["lit"]["roi_viewer"] == j["lit"]["roi_viewer"]


@pytest.mark.parametrize("orientation", range(1, 9))
def test_jpeg_viewer_rois_match_sensor_rois(scenes, orientation):
    """JPEG is display-referred (its Ω is approximate), but its orientation is the same as the others'."""
    d, _ = scenes[orientation]
    umbra, lit = np.load(d / "umbra_mask.npy"), np.load(d / "lit_mask.npy")
    st = Settings(lit_roi=window(lit, 24), shadow_roi=window(umbra, 24), sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(d / "frame.jpg", settings=st)
    dng = solve(d / "frame.dng", settings=st)
    assert sol.lit.orientation == orientation
    assert sol.sun.ratio_lit_shadow == pytest.approx(dng.sun.ratio_lit_shadow, rel=0.15)


def test_sensor_rois_of_a_portrait_frame_fail_as_viewer_rois(scenes):
    d, _ = scenes[6]  # rotated 90 CW: the viewer frame is 122 wide, 162 tall
    with pytest.raises(RegionError, match=r"outside the 122x162 frame as a viewer shows it \(rotated 90° CW\)"
                       r".*--roi-coords sensor"):
        solve(d / "frame.dng", settings=Settings(lit_roi=(130, 10, 20, 20), shadow_roi=(0, 0, 20, 20),
                                                 bootstrap=0))


def test_gopro_is_mirrored(samples_dir):
    from sunshade.io.decode import read_image

    img = read_image(samples_dir / "gopro-hero6-walkway.dng")
    assert img.orientation == 2 and img.viewer_shape == (3000, 4000)
    # A viewer's left edge is the sensor's right edge.
    st = settings_from_keywords(dict(lit_roi=(0, 0, 100, 100), shadow_roi=(3900, 2900, 100, 100),
                                     sun_zenith_deg=30.0, bootstrap=0, gainmap=False))
    sol = solve(samples_dir / "gopro-hero6-walkway.dng", settings=st, parallel_decode=False)
    assert sol.lit.roi == (3900, 0, 100, 100) and sol.shadow.roi == (0, 2900, 100, 100)
    assert json.loads(json.dumps(sol.to_dict()))["lit"]["roi_sensor"] == [3900, 0, 100, 100]


#: Large enough for the edge verification to see enough edge segments (issue 14), odd so
#: that mirroring moves the CFA phase.
AUTO_SIZE = (482, 362)


@pytest.fixture(scope="module")
def auto_scenes(tmp_path_factory):
    out = {}
    for o in (1, 6, 7):
        d = tmp_path_factory.mktemp(f"auto{o}")
        truth = synthetic.make_single(d, formats="dng", noise="none", seed=5, size=AUTO_SIZE,
                                      occluder="edge", sun_zenith_deg=30.0, orientation=o,
                                      albedo_gradient=0.0, texture_amplitude=0.02)
        out[o] = (d, truth)
    return out


@pytest.mark.parametrize("orientation", [1, 6, 7])
def test_automatic_regions_and_masks_in_viewer_orientation(auto_scenes, orientation, tmp_path):
    """The automatic segmentation runs on the sensor; its masks come out as a viewer shows the photo."""
    import matplotlib.image as mpimg

    from sunshade.report.masks import save_masks
    from sunshade.report.plots import plot_solution

    d, truth = auto_scenes[orientation]
    png, masks = tmp_path / "plot.png", tmp_path / "masks"
    sol = solve(d / "frame.dng", settings=Settings(sun_zenith_deg=30.0, bootstrap=0), truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 2.5, sol.truth
    save_masks(sol, masks)
    umbra = np.load(d / "umbra_mask.npy")  # as a viewer shows the frame
    shadow = mpimg.imread(masks / "shadow.png")[..., 0] > 0.5
    assert shadow.shape == umbra.shape
    assert (shadow & umbra).sum() / (shadow | umbra).sum() > 0.8
    plot_solution(sol, png)
    assert png.stat().st_size > 20_000


@pytest.mark.parametrize("orientation", [5, 6])
def test_pair_of_turned_photos(tmp_path, orientation):
    """Two photos (sun, shade) with the same turned Orientation: one ROI per photo, in viewer coordinates."""
    truth = synthetic.make_pair(tmp_path, seed=2, size=SIZE, noise="none", sun_zenith_deg=30.0,
                                orientation=orientation)
    st = Settings(lit_roi=(10, 30, 60, 40), shadow_roi=(10, 30, 60, 40), sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(tmp_path / "lit.dng", tmp_path / "shadow.dng", settings=st, truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    j = sol.to_dict()
    assert j["lit"]["orientation"] == j["shadow"]["orientation"] == orientation
    assert j["lit"]["roi_viewer"] == [10, 30, 60, 40] and j["lit"]["roi_sensor"] != j["lit"]["roi_viewer"]


def test_automatic_pair_masks_in_viewer_orientation(tmp_path):
    """Two turned photos without ROIs: the regions found in each are saved as a viewer shows them."""
    import matplotlib.image as mpimg

    from sunshade.report.masks import save_masks

    truth = synthetic.make_pair(tmp_path, seed=2, size=SIZE, noise="none", sun_zenith_deg=30.0, orientation=6)
    sol = solve(tmp_path / "lit.dng", tmp_path / "shadow.dng", settings=Settings(sun_zenith_deg=30.0,
                                                                                 bootstrap=0), truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    for p in save_masks(sol, tmp_path / "masks"):
        assert mpimg.imread(p).shape[:2] == (SIZE[0], SIZE[1]), p.name  # viewer: 122 wide, 162 tall
