"""End-to-end: synthetic scenes with a known answer through decode → luminance →
regions → sun, for every CFA pattern, exposure settings and file format."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sunshade import cli, synthetic
from sunshade.app.config import Settings
from sunshade.app.result import JSON_KEYS
from sunshade.app.solve import solve

SMALL = (128, 96)


def _solve(folder, ext=".dng", **settings):
    st = Settings(**settings)
    return solve(folder / f"lit{ext}", folder / f"shadow{ext}", st)


@pytest.mark.parametrize("cfa", ["RGGB", "BGGR", "GRBG", "GBRG"])
def test_round_trip_each_cfa_low_noise(tmp_path, cfa):
    truth = synthetic.make_pair(tmp_path, cfa=cfa, noise="low", seed=3, size=SMALL)
    sol = _solve(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.005, (cfa, err)
    lo, hi = sol.sun.sun_solid_angle_ci_sr
    assert lo <= truth["sun_solid_angle_sr"] <= hi


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_round_trip_noisy_truth_inside_interval(tmp_path, seed):
    truth = synthetic.make_pair(tmp_path, noise="iso", seed=seed, size=(96, 64),
                                exposure={"exposure_time_s": 1 / 2000, "f_number": 8, "iso": 1600})
    sol = _solve(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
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
    s1, s2 = _solve(a), _solve(b)
    assert s2.shadow.exposure.iso == 200 and s2.shadow.exposure.f_number == 4
    assert s2.sun.sun_solid_angle_sr == pytest.approx(s1.sun.sun_solid_angle_sr, rel=5e-3)
    assert s2.sun.sun_solid_angle_sr == pytest.approx(t2["sun_solid_angle_sr"], rel=5e-3)
    assert t1["sun_solid_angle_sr"] == t2["sun_solid_angle_sr"]


def test_exposure_flags_override_metadata(tmp_path):
    synthetic.make_pair(tmp_path, noise="low", seed=6, size=SMALL, sun_zenith_deg=0.0)
    base = _solve(tmp_path)
    # Claim the shadow had twice the ISO: its luminance halves, k doubles.
    sol = _solve(tmp_path, shadow_iso=base.shadow.exposure.iso * 2)
    assert sol.shadow.exposure.sources["iso"] == "flag"
    assert sol.sun.ratio_lit_shadow == pytest.approx(2 * base.sun.ratio_lit_shadow, rel=1e-9)


@pytest.mark.parametrize("fmt, ext", [("exr", ".exr"), ("tiff", ".tif"), ("tiff-float", ".float.tif"),
                                      ("exr-half", ".half.exr")])
def test_round_trip_linear_formats(tmp_path, fmt, ext):
    truth = synthetic.make_pair(tmp_path, formats=fmt, noise="none", seed=4, size=SMALL)
    sol = _solve(tmp_path, ext=ext, sun_zenith_deg=truth["sun_zenith_deg"])
    assert sol.kinds == ("linear", "linear")
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.005, (fmt, err)
    assert not any("display-referred" in w for w in sol.warnings)


def test_jpeg_is_flagged_as_approximate(tmp_path):
    truth = synthetic.make_pair(tmp_path, formats="jpeg", noise="none", seed=4, size=SMALL)
    sol = _solve(tmp_path, ext=".jpg", sun_zenith_deg=truth["sun_zenith_deg"])
    assert sol.kinds == ("display", "display")
    assert sum("display-referred" in w for w in sol.warnings) == 2


def test_cfa_means_equal_full_demosaic(tmp_path):
    """Region means commute with the colour matrix: the CFA-domain luminance ratio equals
    rawpy's full demosaic to linear XYZ followed by a mean."""
    import rawpy

    synthetic.make_pair(tmp_path, noise="iso", seed=8, size=(256, 192))
    sol = _solve(tmp_path, bootstrap=0)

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
    sol = _solve(tmp_path, sun_zenith_deg=truth["sun_zenith_deg"])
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


def test_json_schema(tmp_path, capsys):
    truth = synthetic.make_pair(tmp_path, seed=1, size=SMALL, sun_zenith_deg=30.0)
    assert truth["sun_zenith_deg"] == 30.0
    code = cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"), "--json",
                    "--sun-zenith", "30", "--truth", str(tmp_path / "truth.json"),
                    "--sun-sky-ratio-sigma", "0.2"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in JSON_KEYS:
        assert key in d, key
    for key in ("ratio_lit_shadow", "sun_fraction", "sun_to_sky_irradiance", "sun_solid_angle_sr",
                "sun_angular_diameter_deg"):
        assert isinstance(d[key], float)
    assert len(d["sun_solid_angle_ci95_sr"]) == 2 and d["sun_solid_angle_ci95_sr"][0] < d["sun_solid_angle_ci95_sr"][1]
    tot, data = d["sun_solid_angle_ci95_total_sr"], d["sun_solid_angle_ci95_sr"]
    assert tot[1] - tot[0] > data[1] - data[0]  # rho's 20 % widens it
    for region in ("lit", "shadow"):
        r = d[region]
        assert r["path"].endswith(f"{region}.dng")
        assert r["samples_used"] > 0 and set(r["samples_excluded"]) >= {"clipped", "floor", "nonfinite"}
        assert r["mean_relative_luminance"] > 0
        assert set(r["exposure"]) >= {"exposure_time_s", "f_number", "iso", "sources"}
    assert isinstance(d["warnings"], list)
    assert abs(d["truth"]["sun_solid_angle_error_percent"]) < 3
    assert 0.5 < d["true_sun"]["solid_angle_sr"] * 1e4 < 0.7


def test_human_table(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL)
    assert cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")]) == 0
    out = capsys.readouterr().out
    assert "k = E_lit / E_shadow" in out and "sun solid angle" in out and " sr " in out


# ------------------------------------------------------------------- bad input


def _err(argv, capsys):
    code = cli.run(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return code, err


def test_truncated_dng(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL)
    data = (tmp_path / "lit.dng").read_bytes()
    bad = tmp_path / "cut.dng"
    bad.write_bytes(data[: len(data) // 3])
    code, err = _err(["solve", str(bad), str(tmp_path / "shadow.dng")], capsys)
    assert code == 3 and "cut.dng" in err


def test_roi_outside_the_frame(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL)
    code, err = _err(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"),
                      "--lit-roi", "100,50,100,100"], capsys)
    assert code == 5 and "lit ROI 100,50,100,100 extends outside the 128x96 frame" in err


def test_all_clipped_region(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL,
                        exposure={"exposure_time_s": 1 / 15, "f_number": 2, "iso": 800})
    code, err = _err(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")], capsys)
    assert code == 5 and "lit region" in err and "% clipped" in err and "lit.dng" in err


def test_no_direct_sun_is_not_a_negative_angle(tmp_path):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low")
    sol = solve(tmp_path / "shadow.dng", tmp_path / "lit.dng", Settings())  # swapped
    assert not sol.sun.direct_sun and sol.sun.sun_solid_angle_sr == 0.0
    assert any("no direct sun" in w for w in sol.warnings)
    d = sol.to_dict()
    assert d["sun_solid_angle_sr"] == 0.0 and d["sun_fraction"] == 0.0


def test_exif_time_without_zone_is_missing_metadata(tmp_path, capsys):
    """A file whose clock has no time zone cannot place the sun: exit 4 (metadata), naming
    the file and the flags that supply what is missing."""
    synthetic.make_pair(tmp_path, seed=1, size=(64, 48), offset_time="",
                        gps={"latitude": 48.14, "longitude": 11.58, "altitude": 520},
                        datetime_original="2024-06-21 13:00:00")
    code, err = _err(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")], capsys)
    assert code == 4 and "lit.dng" in err and "no time zone" in err and "--utc-offset" in err
    assert cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"),
                    "--utc-offset", "+02:00", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sun_position_source"] == "exif" and 20 < d["sun_zenith_deg"] < 30  # Munich, June noon


def test_no_direct_sun_through_the_cli_is_exit_6_with_the_result_printed(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low")
    swapped = [str(tmp_path / "shadow.dng"), str(tmp_path / "lit.dng")]
    code = cli.run(["solve", *swapped, "--json"])
    cap = capsys.readouterr()
    assert code == 6 and json.loads(cap.out)["direct_sun"] is False
    assert "no direct sun" in cap.err and "--allow-no-sun" in cap.err and cap.err.count("\n") == 1
    assert cli.run(["solve", *swapped, "--json", "--allow-no-sun"]) == 0


def test_colours_reach_the_plot_text(tmp_path):
    from sunshade.report.plots import summary_lines

    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low", sun_cct_k=5200.0, sky_cct_k=14000.0)
    sol = _solve(tmp_path, colour=True)
    text = "\n".join(summary_lines(sol))
    cct = {name: sol.extra["colours"][name]["cct_k"] for name in ("sun", "sky")}
    assert abs(cct["sun"] - 5200) < 100 and abs(cct["sky"] - 14000) < 100
    assert f"sun {cct['sun']:.0f} K" in text and f"sky {cct['sky']:.0f} K" in text
    assert "sun warmer than sky" in text
