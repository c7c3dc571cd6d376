"""sunshade.app.realsky: the real sky around a solve — tilted surfaces, CIE skies from time and
place, the true sun, the colours of sun and sky, display-referred input (the numbers quoted in
docs/physics.md are what these tests measure).
"""

from __future__ import annotations

import math
import re

import pytest

from sunshade.app.config import merge_settings
from sunshade.app.realsky import RunRequest, prepare_run
from sunshade.app.sunpos import parse_time
from sunshade.physics import radiometry
from sunshade.physics.skymodel import (
    cos_incidence,
)
from sunshade.physics.solar import solar_position
from sunshade.physics.tone import filmic_encode
from tests.app.conftest import AFTERNOON, MUNICH
from tests.conftest import solve_with_flags


def test_tilted_surface_scene_recovers_omega(tmp_path):
    """A wall tilted 70°, facing 150°, sun at zenith 55°, azimuth 210°: incidence known, Ω recovered."""
    kw = dict(sun_zenith_deg=55.0, sun_azimuth_deg=210.0, surface_tilt_deg=70.0, surface_azimuth_deg=150.0,
              ground_albedo=0.3, sky_view_factor=0.85)
    from sunshade.synthetic.realsky import render_realsky_pair

    truth = render_realsky_pair(tmp_path, seed=2, **kw)
    ci = cos_incidence(55.0, 210.0, 70.0, 150.0)
    assert truth["incidence_deg"] == pytest.approx(math.degrees(math.acos(ci)), abs=1e-9)
    assert 40 < truth["incidence_deg"] < 60
    sol = solve_with_flags(tmp_path, sun_zenith=55.0, sun_azimuth=210.0, surface_tilt=70.0, surface_azimuth=150.0,
                 ground_albedo=0.3, sky_view_factor=0.85)
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.01, err
    lo, hi = sol.sun.sun_solid_angle_ci_sr
    assert lo <= truth["sun_solid_angle_sr"] <= hi
    # The seed's horizontal formula on the same photo is far off.
    flat = solve_with_flags(tmp_path, sun_zenith=55.0, sky_view_factor=0.85)
    assert abs(flat.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1) > 0.1
    assert sol.extra["geometry"]["incidence_deg"] == pytest.approx(truth["incidence_deg"], abs=1e-9)


def test_cie_sky_scene_from_time_and_place(tmp_path):
    """A clear-sky scene rendered for Munich at 15:30 CEST; the solver gets only the time and place."""
    from sunshade.synthetic.realsky import render_realsky_pair

    pos = solar_position(parse_time(AFTERNOON), 48.1374, 11.5755, 520)
    truth = render_realsky_pair(tmp_path, sun_zenith_deg=pos["apparent_zenith_deg"],
                                sun_azimuth_deg=pos["azimuth_deg"], sky="cie-clear", seed=4,
                                sun_sky_luminance_ratio=200_000.0)
    sol = solve_with_flags(tmp_path, time=AFTERNOON, location=MUNICH, sky="cie-clear", sun_sky_ratio=200_000.0)
    assert sol.extra["sun_position_source"] == "time+location"
    assert sol.sun.params.zenith_deg == pytest.approx(pos["apparent_zenith_deg"], abs=1e-9)
    assert abs(sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1) < 0.01
    # The uniform-sky formula, same photo and sun: the sky model matters at the per-cent level.
    uni = solve_with_flags(tmp_path, time=AFTERNOON, location=MUNICH, sun_sky_ratio=200_000.0)
    assert abs(uni.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1) > 0.02
    c = sol.extra["clear_sky_check"]
    assert 0.05 < c["predicted_diffuse_fraction"] < 0.4 and 1 < c["linke_turbidity"] < 8
    assert 0 < c["measured_diffuse_fraction"] < 1
    assert c["verdict"] == "consistent with a clear sky"  # rho 200 000: a clear day's split


def test_true_sun_without_a_date_is_the_annual_mean():
    st = merge_settings(flags={"sun_zenith": 30.0, "true_sun": True})
    m = prepare_run(RunRequest.from_settings(st), {})
    assert m.sun_solid_angle_source == "true sun, annual mean (1 AU)"
    assert m.sun_solid_angle_sr == float(radiometry.true_sun_solid_angle(1.0))
    assert prepare_run(RunRequest.from_settings(merge_settings(flags={"sun_zenith": 30.0})), {}).sun_params() == {
        "zenith_deg": 30.0}  # the seed's world: no geometry, no inverse mode


def test_colours_of_sun_and_sky(tmp_path):
    pytest.importorskip("colour")
    from sunshade.synthetic.realsky import render_realsky_pair

    render_realsky_pair(tmp_path, sun_zenith_deg=30.0, sun_cct_k=5200.0, sky_cct_k=14000.0,
                        sky_view_factor=0.8, seed=6, texture_amplitude=0.03)
    sol = solve_with_flags(tmp_path, sun_zenith=30.0, sky_view_factor=0.8, colour=True)
    col = sol.extra["colours"]
    assert abs(col["sun"]["cct_k"] - 5200.0) < 100, col["sun"]["cct_k"]
    assert abs(col["sky"]["cct_k"] - 14000.0) < 100, col["sky"]["cct_k"]
    assert col["sun_warmer_than_sky"] is True
    assert col["sky"]["cct_k"] == pytest.approx(col["shadow"]["cct_k"], rel=1e-9)  # same light, scaled
    assert col["sun"]["cct_k"] < col["lit"]["cct_k"] < col["sky"]["cct_k"]


def test_jpeg_bias_in_k_and_omega(tmp_path):
    """The same scene as RAW and as a camera-like tone-mapped JPEG: the JPEG read as sRGB brightens
    the shadow, so k and Omega come out too small; a measured response removes most of it."""
    pytest.importorskip("colour")
    from sunshade.synthetic.realsky import render_realsky_pair, write_response_file

    truth = render_realsky_pair(tmp_path, sun_zenith_deg=30.0, formats=("dng", "jpeg"), seed=7,
                                jpeg_encode=filmic_encode, texture_amplitude=0.03, noise="low")
    raw = solve_with_flags(tmp_path, sun_zenith=30.0)
    jpg = solve_with_flags(tmp_path, ext=".jpg", sun_zenith=30.0)
    k_true, om_true = truth["ratio_lit_shadow"], truth["sun_solid_angle_sr"]
    assert abs(raw.sun.ratio_lit_shadow / k_true - 1) < 0.01
    assert abs(raw.sun.sun_solid_angle_sr / om_true - 1) < 0.01
    k_bias = jpg.sun.ratio_lit_shadow / k_true - 1
    om_bias = jpg.sun.sun_solid_angle_sr / om_true - 1
    assert k_bias < -0.25 and om_bias < -0.3, (k_bias, om_bias)  # shadows look far brighter
    assert jpg.extra["display_referred"]["tone_curve"] == "srgb"
    # The result quotes the bias this test measures: keep the two in step.
    stated = re.search(r"k (\d+) % and Omega\s+(\d+) %", jpg.extra["display_referred"]["bias"])
    assert abs(100 * k_bias + int(stated.group(1))) < 2 and abs(100 * om_bias + int(stated.group(2))) < 2
    assert any(key == "tone curve" for key, _ in jpg.extra_rows)
    resp = write_response_file(tmp_path / "response.txt", filmic_encode)
    fixed = solve_with_flags(tmp_path, ext=".jpg", sun_zenith=30.0, tone_curve="response", response=str(resp))
    assert abs(fixed.sun.sun_solid_angle_sr / om_true - 1) < 0.05
    assert any("response" in w for w in fixed.warnings)
