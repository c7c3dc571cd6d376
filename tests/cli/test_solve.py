"""``sunshade solve`` end to end: the JSON and the table, errors with their exit codes and one line,
the sun's position from EXIF, the inverse mode, a single frame's plot and masks, and what a run
imports against its plan (a fresh interpreter and its ``sys.modules``).
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from sunshade import cli, synthetic
from sunshade.app.config import Settings
from sunshade.app.plan import HEAVY_MODULES, make_plan
from sunshade.app.result import JSON_KEYS, REGION_JSON_KEYS
from sunshade.physics import radiometry
from tests.conftest import ROOT, run_cli, sample, solve_with_flags

SMALL = (128, 96)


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
        for key in REGION_JSON_KEYS:
            assert key in r, key
        assert r["falloff_source"] == "none" and r["falloff_gain"] == 1.0 and r["orientation"] == 1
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


def test_inverse_mode_recovers_rho(tmp_path, capsys):
    from sunshade import cli
    from sunshade.synthetic.realsky import render_realsky_pair

    om = 6.8e-5
    truth = render_realsky_pair(tmp_path, sun_zenith_deg=40.0, sun_sky_luminance_ratio=120_000.0,
                                sun_solid_angle_sr=om, seed=5)
    rc = cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"), "--json",
                  "--sun-zenith", "40", "--sun-solid-angle", str(om), "--bootstrap", "400"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["mode"] == "inverse" and d["sun_solid_angle_sr"] == om
    rho, (lo, hi) = d["sun_sky_luminance_ratio"], d["sun_sky_luminance_ratio_ci95"]
    assert abs(rho / truth["sun_sky_luminance_ratio"] - 1) < 0.01
    assert lo <= truth["sun_sky_luminance_ratio"] <= hi and lo < rho < hi
    from sunshade.report.tables import format_table

    table = format_table(solve_with_flags(tmp_path, sun_zenith=40.0, sun_solid_angle=om, bootstrap=50))
    assert "sr, given (flag)" in table and "rho = L_sun/L_sky" in table
    # --true-sun uses the photo's date (the synthetic EXIF says 21 June: near aphelion).
    rc = cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"), "--json",
                  "--sun-zenith", "40", "--true-sun", "--bootstrap", "50"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["sun_solid_angle_source"].startswith("true sun on 2024-06-21")
    assert d["sun_solid_angle_sr"] == pytest.approx(float(radiometry.true_sun_solid_angle(1.0163)), rel=1e-3)


def test_cli_single_frame_plot_masks_and_json(single_dng, tmp_path, capsys):
    import matplotlib.image as mpimg

    from sunshade.cli import run

    out, truth = single_dng
    png = tmp_path / "out.png"
    masks = tmp_path / "masks"
    code = run(["solve", str(out / "frame.dng"), "--plot", str(png), "--save-masks", str(masks), "--json",
                "--truth", str(out / "truth.json"), "--bootstrap", "300", "--penumbra-margin", "10",
                "--segment-scale", "2"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    seg = d["segmentation"]
    assert seg["penumbra_margin_px"] == 10 and seg["penumbra_margin_source"] == "flag"
    assert seg["segment_scale"] == 2
    assert abs(d["truth"]["sun_solid_angle_error_percent"]) < 2.5
    picture = mpimg.imread(png)
    assert picture.ndim == 3 and picture.shape[0] > 600 and picture.shape[1] > 1000
    # The picture is not blank: the false-colour panel spans many colours.
    assert np.unique((picture[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0).shape[0] > 500
    h, w = truth["image_size"]["height"], truth["image_size"]["width"]
    for name in ("shadow", "lit", "shadow_measured", "lit_measured"):
        m = mpimg.imread(masks / f"{name}.png")
        assert m.shape[:2] == (h, w), name
    shadow = mpimg.imread(masks / "shadow.png")[..., 0] > 0.5
    umbra = np.load(out / "umbra_mask.npy")
    assert (shadow & umbra).sum() / (shadow | umbra).sum() > 0.9
    assert not list(tmp_path.glob(".*.tmp"))


@pytest.mark.samples
def test_blackmagic_dng_without_exposure_tags_warns_in_a_pair(capsys, tmp_path):
    p = str(sample("blackmagic-pocket4k-lake.dng"))
    other = tmp_path / "same frame.dng"  # a second name: a pair, not one image
    other.symlink_to(p)
    code = cli.run(["solve", p, str(other), "--lit-roi", "100,100,200,200", "--shadow-roi",
                    "100,100,200,200", "--json", "--bootstrap", "50", "--allow-no-sun"])
    out = capsys.readouterr().out
    assert code == 0
    d = json.loads(out)
    assert d["lit"]["exposure"]["sources"]["iso"] == "missing"
    assert any("ISO in the metadata" in w and "--iso" in w for w in d["warnings"])
    assert np.all(np.asarray(d["lit"]["mean_camera_rgb"]) > 0)


def test_gopro_exif_puts_the_sun_below_the_horizon():
    from sunshade import cli

    dng = sample("gopro-hero6-walkway.dng")
    rois = ["--lit-roi", "0,0,64,64", "--shadow-roi", "128,128,64,64"]
    # No OffsetTimeOriginal: for every plausible zone the sun is down, so the clock is wrong.
    assert cli.run(["solve", str(dng), *rois]) == 6
    assert cli.run(["solve", str(dng), *rois, "--utc-offset=-08:00"]) == 6  # '=': it starts with '-' 


# ------------------------------------------------------------------------------------------ errors


def _run(argv, capsys):
    code = cli.run(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_missing_file(tmp_path, capsys):
    code, _, err = _run(["solve", str(tmp_path / "nope.dng"), str(tmp_path / "nope2.dng")], capsys)
    assert code == 3 and "nope.dng: file not found" in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_text_file_named_dng(tmp_path, capsys):
    f = tmp_path / "notes.dng"
    f.write_text("this is not a raw file\n" * 20)
    code, _, err = _run(["solve", str(f), str(f)], capsys)
    assert code == 3 and "notes.dng" in err and "RAW" in err and err.count("\n") == 1


def test_unsupported_extension(tmp_path, capsys):
    f = tmp_path / "x.docx"
    f.write_bytes(b"PK")
    code, _, err = _run(["solve", str(f), str(f)], capsys)
    assert code == 3 and "unsupported file type '.docx'" in err


def test_usage_errors(capsys):
    code, _, err = _run(["solve"], capsys)
    assert code == 2 and "IMAGE" in err
    code, _, err = _run(["solve", "a.dng", "--sun-zenith", "95"], capsys)
    assert code == 2 and "--sun-zenith must be in [0, 90)" in err
    code, _, err = _run(["solve", "a", "b", "c"], capsys)
    assert code == 2 and "one or two images" in err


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


def test_roi_coords_of_a_turned_photo(tmp_path, capsys):
    """Orientation 6 (rotated 90° CW): ROIs as a viewer shows the photo, or --roi-coords sensor."""
    from sunshade.cli import run

    synthetic.make_pair(tmp_path, seed=1, size=SMALL, orientation=6)  # stored 128x96, viewer 96x128
    pair = [str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")]
    assert run(["solve", *pair, "--lit-roi", "10,20,30,40", "--shadow-roi", "10,20,30,40", "--bootstrap", "0",
                "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    # The viewer's (x, y, w, h) is the sensor's (y, H - x - w, h, w) for a 90° CW rotation.
    assert d["lit"]["roi"] == d["lit"]["roi_viewer"] == [10, 20, 30, 40]
    assert d["lit"]["roi_sensor"] == [20, 96 - 10 - 30, 40, 30] and d["lit"]["roi_coords"] == "viewer"
    assert run(["solve", *pair, "--lit-roi", "20,56,40,30", "--shadow-roi", "20,56,40,30", "--bootstrap", "0",
                "--json", "--roi-coords", "sensor"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["lit"]["roi"] == s["lit"]["roi_sensor"] == [20, 56, 40, 30]
    assert s["lit"]["roi_coords"] == "sensor"
    assert s["lit"]["roi_viewer"] == [10, 20, 30, 40] and s["ratio_lit_shadow"] == d["ratio_lit_shadow"]
    assert run(["solve", *pair, "--lit-roi", "10,20,30,40", "--shadow-roi", "10,20,30,40",
                "--bootstrap", "0"]) == 0
    table = capsys.readouterr().out
    assert ("lit ROI               viewer 10,20,30,40, sensor 20,56,40,30 (rotated 90° CW; given in "
            "viewer coordinates)") in table
    assert ("lens falloff          not corrected (no GainMap in the file; give --flat or "
            "--lens-profile)") in table
    code, err = _err(["solve", *pair, "--lit-roi", "100,10,20,20"], capsys)
    assert code == 5 and "extends outside the 96x128 frame as a viewer shows it (rotated 90° CW)" in err
    assert "--roi-coords sensor" in err


def test_all_clipped_region(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL,
                        exposure={"exposure_time_s": 1 / 15, "f_number": 2, "iso": 800})
    code, err = _err(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")], capsys)
    assert code == 5 and "lit region" in err and "% clipped" in err and "lit.dng" in err


def test_exif_time_without_zone_takes_the_zone_of_its_gps(tmp_path, capsys, monkeypatch):
    """A DNG with GPS and no OffsetTimeOriginal: the zone of its position (CEST in June), not exit 4.

    Without the zone lookup (a broken install, tzfpy missing) it is metadata missing (exit 4),
    naming the file and the flag that supplies it.
    """
    synthetic.make_pair(tmp_path, seed=1, size=(64, 48), offset_time=None,
                        gps={"latitude": 48.14, "longitude": 11.58, "altitude": 520},
                        datetime_original="2024-06-21 13:00:00")
    pair = [str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")]
    assert cli.run(["solve", *pair, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sun_position_source"] == "exif+zone-from-gps (Europe/Berlin)"
    assert d["sun_position"]["time"] == "2024-06-21T13:00:00+02:00" and 20 < d["sun_zenith_deg"] < 30
    assert cli.run(["solve", *pair, "--utc-offset", "+01:00", "--json"]) == 0  # the flag beats the guess
    d = json.loads(capsys.readouterr().out)
    assert d["sun_position_source"] == "exif+utc-offset"
    assert d["sun_position"]["time"] == "2024-06-21T13:00:00+01:00"
    monkeypatch.setitem(sys.modules, "tzfpy", None)  # import tzfpy raises ImportError
    code, err = _err(["solve", *pair], capsys)
    assert code == 4 and "lit.dng: the time zone" in err and "tzfpy" in err and "--utc-offset" in err


def test_no_direct_sun_through_the_cli_is_exit_6_with_the_result_printed(tmp_path, capsys):
    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low")
    swapped = [str(tmp_path / "shadow.dng"), str(tmp_path / "lit.dng")]
    code = cli.run(["solve", *swapped, "--json"])
    cap = capsys.readouterr()
    assert code == 6 and json.loads(cap.out)["direct_sun"] is False
    assert "no direct sun" in cap.err and "--allow-no-sun" in cap.err and cap.err.count("\n") == 1
    assert cli.run(["solve", *swapped, "--json", "--allow-no-sun"]) == 0


# ------------------------------------------------------------------------------ the plan, followed


@pytest.mark.parametrize("case", ["raw-pair", "raw-rois", "exr-pair", "jpeg-pair", "raw-pair-timing"])
def test_run_follows_the_plan(scenes, case):
    pair = scenes / "pair"
    argv = {
        "raw-pair": ["solve", pair / "lit.dng", pair / "shadow.dng", "--json"],
        "raw-rois": ["solve", pair / "lit.dng", "--lit-roi", "0,0,128,96", "--shadow-roi", "128,96,128,96",
                     "--sun-zenith", "20", "--json"],
        "exr-pair": ["solve", pair / "lit.exr", pair / "shadow.exr", "--json", "--sun-zenith", "0"],
        "jpeg-pair": ["solve", pair / "lit.jpg", pair / "shadow.jpg", "--json", "--sun-zenith", "0"],
        "raw-pair-timing": ["solve", pair / "lit.dng", pair / "shadow.dng", "--timing",
                            "--sun-zenith", "0"],
    }[case]
    code, out, err, mods = run_cli(*argv)
    assert code == 0, err
    from sunshade.app.config import merge_settings

    flags = {"sun_zenith": 20.0 if case == "raw-rois" else (0.0 if "--sun-zenith" in argv else None)}
    if case == "raw-rois":
        flags.update(lit_roi="0,0,128,96", shadow_roi="128,96,128,96")
    st = merge_settings(flags=flags)
    requested = {"json"} if "--json" in argv else {"table", "time"}
    plan = make_plan([a for a in argv[1:3] if str(a).endswith((".dng", ".exr", ".jpg"))], st,
                     requested=requested)
    assert plan.unexpected_modules(mods) == [], (plan.explain(), sorted(mods & set(HEAVY_MODULES)))
    # The plan is not vacuous: what it says is skipped includes the expensive libraries
    # (a JPEG's sRGB decoding is numpy's, so colour-science and matplotlib stay out).
    assert {"skimage", "matplotlib", "colour"} <= plan.modules_skipped
    assert "colour" not in mods and "matplotlib" not in mods
    if case.startswith("raw"):
        assert "OpenImageIO" not in mods and "colour" not in mods
    if case == "exr-pair":
        assert "rawpy" not in mods and "colour" not in mods
    if case == "raw-rois":
        assert "pvlib" not in mods
    if case == "raw-pair-timing":
        assert "plan check: ok" in err and "peak RSS" in err


def test_single_auto_follows_the_plan(scenes):
    pytest.importorskip("sunshade.app.auto")
    code, out, err, mods = run_cli("solve", scenes / "single" / "frame.dng", "--json", "--sun-zenith", "0")
    assert code == 0, err
    plan = make_plan([scenes / "single" / "frame.dng"], Settings(), requested={"json"})
    assert plan.runs("segmentation")
    assert plan.unexpected_modules(mods) == []
    # The segmentation's primitives are scipy's and scikit-image's; nothing else heavy loads.
    assert not mods & {"matplotlib", "colour", "OpenImageIO"}, sorted(mods)
    assert {"scipy", "skimage"} <= mods


def test_explain_prints_the_plan_and_reads_no_pixels(scenes):
    code, out, err, mods = run_cli("solve", scenes / "pair" / "lit.dng", scenes / "pair" / "shadow.dng",
                                   "--explain")
    assert code == 0, err
    assert out.startswith("plan: pair, 2 input(s)")
    for name in ("decode-raw", "demosaic", "regions", "bootstrap", "not imported:"):
        assert name in out
    assert "skip  demosaic" in out
    assert "rawpy" not in mods  # a dry run: nothing decoded


def test_flag_zenith_imports_neither_pvlib_nor_colour(tmp_path):
    from sunshade.synthetic.realsky import render_realsky_pair

    render_realsky_pair(tmp_path, sun_zenith_deg=30.0, size=(32, 32), noise="none")
    code = (f"import sys; from sunshade import cli\n"
            f"rc = cli.run(['solve', r'{tmp_path / 'lit.dng'}', r'{tmp_path / 'shadow.dng'}', "
            f"'--sun-zenith', '30', '--bootstrap', '50', '--json'])\n"
            f"print('RESULT', rc, [m for m in ('pvlib', 'colour', 'pandas') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         timeout=120).stdout
    assert "RESULT 0 []" in out


def test_explain_reads_the_header_for_the_solar_position(tmp_path, capsys):
    """--explain reads the lit file's tags (no pixels) and says which capture time will place the sun."""
    synthetic.make_pair(tmp_path, seed=1, size=(64, 48), offset_time=None,
                        gps={"latitude": 48.14, "longitude": 11.58, "altitude": 520})
    assert cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"), "--explain"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "solar-position" in ln)
    assert line.split()[0] == "run" and "time zone of its GPS position" in line and "import ~2 s" in line


def test_no_sun_position_warns_what_the_zenith_assumption_does(tmp_path, capsys):
    """No GPS and no --sun-zenith: the run says it assumed the sun at the zenith and what that does
    to Omega; with a zenith given it does not."""
    synthetic.make_pair(tmp_path, seed=1, size=(64, 48))  # a capture time, no GPS
    pair = [str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng")]
    assert cli.run(["solve", *pair, "--json", "--bootstrap", "0"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sun_position_source"] == "default"
    (w,) = [w for w in d["warnings"] if "assumed at the zenith" in w]
    assert "29 % low" in w and "no GPS position" in w
    assert cli.run(["solve", *pair, "--bootstrap", "0"]) == 0
    assert "assumed at the zenith" in capsys.readouterr().out  # the table shows it too
    assert cli.run(["solve", *pair, "--json", "--bootstrap", "0", "--sun-zenith", "0"]) == 0
    assert not any("zenith" in w for w in json.loads(capsys.readouterr().out)["warnings"])
