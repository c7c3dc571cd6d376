"""The closed loop (issue 17, item 6): ``sunshade synth --kind day`` writes a sky bracket and a
shadow pair under the same CIE sky; ``sunshade sky`` measures ρ from the bracket and
``sunshade solve --sun-sky-ratio ρ`` gives Ω within 2 % of the true sun — with the
equivalent ρ (L_sun over E_sky/π), the one the solve's formula needs."""

from __future__ import annotations

import json

import pytest

from sunshade.errors import EXIT_USAGE


def _json(capsys, argv):
    from sunshade.cli import run

    assert run(argv) == 0
    return json.loads(capsys.readouterr().out)


def _day(tmp_path, capsys, *flags):
    from sunshade.cli import run

    out = tmp_path / "day"
    assert run(["synth", str(out), "--size", "256x192", "--sky-size", "480x320", *flags]) == 0
    text = capsys.readouterr().out
    return out, json.loads((out / "truth.json").read_text()), text


@pytest.mark.parametrize("sky_type, zenith", [("clear", 50.0), ("uniform", 20.0)])
def test_sky_then_solve_gives_the_true_sun(tmp_path, capsys, sky_type, zenith):
    out, truth, text = _day(tmp_path, capsys, "--kind", "day", "--sky-type", sky_type,
                            "--sun-zenith", f"{zenith:g}", "--seed", "3")
    assert "sunshade sky" in text and "sunshade solve" in text and truth["rho_key"] in text
    nd = [f"--nd={name.split('/')[-1]}={stops:g}" for name, stops in truth["nd"].items()]
    sky = _json(capsys, ["sky", *(str(out / f) for f in truth["sky_files"]), "--projection", "equisolid",
                         "--fov", "180", *nd, "--json"])
    assert sky["sun_zenith_deg"] == pytest.approx(zenith, abs=0.3)
    rho = sky[truth["rho_key"]]
    assert rho == pytest.approx(truth["rho_for_solve"], rel=0.02)
    solve = _json(capsys, ["solve", str(out / truth["lit"]), str(out / truth["shadow"]), "--sun-sky-ratio",
                           repr(rho), "--sun-zenith", repr(sky["sun_zenith_deg"]), "--json"])
    assert solve["sun_solid_angle_sr"] == pytest.approx(truth["sun_solid_angle_sr"], rel=0.02)
    # The mean-luminance rho is off by the sky's uniformity E_sky/(pi mean L): 0.86 for the
    # clear sky at 50° (1.06 overhead, 0.79 at 60°), so it would miss the sun by that much;
    # the uniform sky has none.
    uniformity = sky["sky_uniformity"]
    assert uniformity == pytest.approx(truth["sky_uniformity"], rel=0.01)
    omega_mean = solve["sun_solid_angle_sr"] * rho / sky["sun_sky_luminance_ratio"]
    assert omega_mean / truth["sun_solid_angle_sr"] - 1 == pytest.approx(1 / uniformity - 1, abs=0.02)
    if sky_type == "clear":
        assert abs(1 / uniformity - 1) > 0.1
    else:
        assert uniformity == pytest.approx(1.0, abs=0.005)


def test_day_truth_and_files(tmp_path, capsys):
    out, truth, _ = _day(tmp_path, capsys, "--kind", "day", "--bracket-frames", "2", "--bracket-stops", "4",
                         "--sun-cct", "5000", "--sky-cct", "15000", "--sun-azimuth", "-90")
    assert len(truth["sky_files"]) == 2 and all((out / f).is_file() for f in truth["sky_files"])
    assert (out / truth["lit"]).is_file() and (out / truth["shadow"]).is_file()
    assert truth["sun_azimuth_deg"] == 270.0 and truth["sky_type"] == 12
    ground = json.loads((out / "ground" / "truth.json").read_text())
    # The ground is lit by the sky's whole irradiance and the same sun, in the same colours.
    sky = truth["sky"]
    assert ground["scene"]["sky_luminance_cd_m2"] * 3.141592653589793 == pytest.approx(
        sky["sky_irradiance_horizontal"], rel=1e-12)
    assert ground["scene"]["sun_sky_luminance_ratio"] == truth["rho_for_solve"]
    assert ground["scene"]["sun_cct_k"] == 5000.0 and sky["sun_cct_k"] == 5000.0
    assert ground["scene"]["sky_cct_k"] == 15000.0 and sky["sky_cct_k"] == 15000.0
    assert ground["sun_solid_angle_sr"] == truth["sun_solid_angle_sr"]
    # k = 1 + E_sun/E_sky for V = 1.
    assert truth["ratio_lit_shadow"] == pytest.approx(
        1 + sky["sun_irradiance_horizontal"] / sky["sky_irradiance_horizontal"], rel=1e-9)


@pytest.mark.parametrize("flags, message", [
    (["--sky-type", "sunny"], "--sky-type must be clear, uniform or a CIE type 1-15"),
    (["--sky-type", "16"], "--sky-type must be clear, uniform or a CIE type 1-15"),
    (["--bracket-frames", "0"], "--bracket-frames must be 1-9"),
    (["--bracket-stops", "0"], "--bracket-stops must be in"),
    (["--sun-zenith", "88"], "--sun-zenith must be in [0, 85)"),
    (["--cfa", "BGGR"], "--cfa is not for --kind day"),
    (["--sun-solid-angle", "1e-4"], "--sun-solid-angle is not for --kind day"),
    (["--fov", "60"], "--fov must be in [90, 230]"),
    (["--sky-view-factor", "1.5"], "--sky-view-factor"),
])
def test_day_usage_errors(tmp_path, capsys, flags, message):
    from sunshade.cli import run

    assert run(["synth", str(tmp_path / "d"), "--kind", "day", *flags]) == EXIT_USAGE
    assert message in capsys.readouterr().err


def test_a_bad_sky_size_names_its_own_flag(tmp_path, capsys):
    from sunshade.cli import run

    assert run(["synth", str(tmp_path / "d"), "--kind", "day", "--sky-size", "7x5"]) == 2
    err = capsys.readouterr().err
    assert "--sky-size must be even" in err and "--size must" not in err
