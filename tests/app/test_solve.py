"""sunshade.app.solve: synthetic scenes with a known answer through decode → luminance → regions →
sun, for every CFA pattern, exposure settings and file format.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import Settings
from sunshade.app.solve import solve
from tests.conftest import solve_with_settings

SMALL = (128, 96)


@pytest.mark.parametrize("cfa", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_round_trip_each_cfa_low_noise(tmp_path, cfa):
    truth = synthetic.make_pair(tmp_path, cfa=cfa, noise="low", seed=3, size=SMALL)
    sol = solve_with_settings(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.005, (cfa, err)
    lo, hi = sol.sun.sun_solid_angle_ci_sr
    assert lo <= truth["sun_solid_angle_sr"] <= hi


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_round_trip_noisy_truth_inside_interval(tmp_path, seed):
    truth = synthetic.make_pair(tmp_path, noise="iso", seed=seed, size=(96, 64),
                                exposure={"exposure_time_s": 1 / 2000, "f_number": 8, "iso": 1600})
    sol = solve_with_settings(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
    lo, hi = sol.sun.sun_solid_angle_ci_sr
    assert lo <= truth["sun_solid_angle_sr"] <= hi
    assert hi > lo > 0


def test_different_exposure_settings_same_answer(tmp_path):
    a, b = tmp_path / "same", tmp_path / "diff"
    kw = dict(noise="low", seed=5, size=SMALL, sun_zenith_deg=0.0)
    t1 = synthetic.make_pair(a, **kw)
    # Shadow given 16x the exposure: 4x time, half the f-number squared (f/8 -> f/4 is 4x), same ISO... and 1x ISO.
    t2 = synthetic.make_pair(b, **kw, exposure={"exposure_time_s": 1 / 1000, "f_number": 8, "iso": 100},
                             shadow_exposure={"exposure_time_s": 1 / 250, "f_number": 4, "iso": 200})
    s1, s2 = solve_with_settings(a), solve_with_settings(b)
    assert s2.shadow.exposure.iso == 200 and s2.shadow.exposure.f_number == 4
    assert s2.sun.sun_solid_angle_sr == pytest.approx(s1.sun.sun_solid_angle_sr, rel=5e-3)
    assert s2.sun.sun_solid_angle_sr == pytest.approx(t2["sun_solid_angle_sr"], rel=5e-3)
    assert t1["sun_solid_angle_sr"] == t2["sun_solid_angle_sr"]


def test_exposure_flags_override_metadata(tmp_path):
    synthetic.make_pair(tmp_path, noise="low", seed=6, size=SMALL, sun_zenith_deg=0.0)
    base = solve_with_settings(tmp_path)
    # Claim the shadow had twice the ISO: its luminance halves, k doubles.
    sol = solve_with_settings(tmp_path, shadow_iso=base.shadow.exposure.iso * 2)
    assert sol.shadow.exposure.sources["iso"] == "flag"
    assert sol.sun.ratio_lit_shadow == pytest.approx(2 * base.sun.ratio_lit_shadow, rel=1e-9)


@pytest.mark.parametrize("fmt, ext", [("exr", ".exr"), ("tiff", ".tif"), ("tiff-float", ".float.tif"),
                                      ("exr-half", ".half.exr")])
def test_round_trip_linear_formats(tmp_path, fmt, ext):
    truth = synthetic.make_pair(tmp_path, formats=fmt, noise="none", seed=4, size=SMALL)
    sol = solve_with_settings(tmp_path, ext=ext, sun_zenith_deg=truth["sun_zenith_deg"])
    assert sol.kinds == ("linear", "linear")
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.005, (fmt, err)
    assert not any("display-referred" in w for w in sol.warnings)


def test_jpeg_is_flagged_as_approximate(tmp_path):
    truth = synthetic.make_pair(tmp_path, formats="jpeg", noise="none", seed=4, size=SMALL)
    sol = solve_with_settings(tmp_path, ext=".jpg", sun_zenith_deg=truth["sun_zenith_deg"])
    assert sol.kinds == ("display", "display")
    assert sum("display-referred" in w for w in sol.warnings) == 2


def test_cfa_means_equal_full_demosaic(tmp_path):
    """Region means commute with the colour matrix: the CFA-domain luminance ratio equals
    rawpy's full demosaic to linear XYZ followed by a mean."""
    import rawpy

    synthetic.make_pair(tmp_path, noise="iso", seed=8, size=(256, 192))
    sol = solve_with_settings(tmp_path, bootstrap=0)

    def demosaic_mean_y(path):
        with rawpy.imread(str(path)) as raw:
            xyz = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_color=rawpy.ColorSpace.XYZ,
                                  output_bps=16, use_camera_wb=False, use_auto_wb=False,
                                  # LibRaw's XYZ output assumes data scaled by its daylight
                                  # multipliers (its default user_wb); [1,1,1,1] would skew Y.
                                  adjust_maximum_thr=0.0, user_flip=0,
                                  highlight_mode=rawpy.HighlightMode.Clip)
        return xyz[..., 1].astype(np.float64).mean()

    k_demosaic = demosaic_mean_y(tmp_path / "lit.dng") / demosaic_mean_y(tmp_path / "shadow.dng")
    assert sol.sun.ratio_lit_shadow == pytest.approx(k_demosaic, rel=1e-3)


def test_green_channel_is_wrong_luminance_is_right(tmp_path):
    truth = synthetic.make_pair(tmp_path, noise="low", seed=9, size=SMALL)
    sol = solve_with_settings(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
    k_true = truth["ratio_lit_shadow"]
    k_green = (sol.lit.mean_rgb[1] * sol.lit.exposure.scale) / (sol.shadow.mean_rgb[1] * sol.shadow.exposure.scale)
    k_rgb_avg = (np.mean(sol.lit.mean_rgb) * sol.lit.exposure.scale) / (
        np.mean(sol.shadow.mean_rgb) * sol.shadow.exposure.scale)
    assert abs(sol.sun.ratio_lit_shadow / k_true - 1) < 0.003
    assert abs(k_green / k_true - 1) > 0.05  # about -12 % for a 5500 K sun and a 12000 K sky
    assert abs(k_rgb_avg / k_true - 1) > 0.05
    assert k_green == pytest.approx(truth["ratio_lit_shadow_green"], rel=0.01)


def test_single_image_with_two_rois(tmp_path):
    truth = synthetic.make_single(tmp_path, noise="low", seed=2, size=(320, 240), occluder="edge",
                                  albedo_gradient=0.0, texture_amplitude=0.0, penumbra_px=2)
    umbra = np.load(tmp_path / truth["masks"]["umbra_npy"])
    lit = np.load(tmp_path / truth["masks"]["lit_npy"])
    # The largest axis-aligned boxes well inside each mask, found from the truth masks.
    ys, xs = np.nonzero(umbra)
    yl, xl = np.nonzero(lit)
    sh_roi = f"{int(np.percentile(xs, 35))},{int(np.percentile(ys, 35))},20,20"
    lit_roi = f"{int(np.percentile(xl, 35))},{int(np.percentile(yl, 35))},20,20"
    st = Settings(lit_roi=tuple(map(int, lit_roi.split(","))), shadow_roi=tuple(map(int, sh_roi.split(","))),
                  sun_zenith_deg=truth["sun_zenith_deg"])
    x, y, w, h = st.shadow_roi
    assert umbra[y:y + h, x:x + w].all() and lit[st.lit_roi[1]:st.lit_roi[1] + 20, st.lit_roi[0]:st.lit_roi[0] + 20].all()
    sol = solve(tmp_path / "frame.dng", None, st)
    assert sol.sun.sun_solid_angle_sr == pytest.approx(truth["sun_solid_angle_sr"], rel=0.02)


def test_no_direct_sun_is_not_a_negative_angle(tmp_path):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low")
    sol = solve(tmp_path / "shadow.dng", tmp_path / "lit.dng", Settings())  # swapped
    assert not sol.sun.direct_sun and sol.sun.sun_solid_angle_sr == 0.0
    assert any("no direct sun" in w for w in sol.warnings)
    d = sol.to_dict()
    assert d["sun_solid_angle_sr"] == 0.0 and d["sun_fraction"] == 0.0
