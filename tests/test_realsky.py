"""The real sky (issue 5): solar position, tilted surfaces, CIE skies, the inverse mode, colours, tone curves.

Run alone: ``.venv/bin/python -m pytest -q tests/test_realsky.py``.  The
numbers quoted in docs/physics.md are what these tests measure.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import warnings
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
import pytest

from sunshade.app.config import load_config, merge_settings
from sunshade.app.realsky import RunRequest, prepare_run
from sunshade.app.sunpos import parse_location, parse_time, parse_utc_offset, resolve_sun_position
from sunshade.errors import MetadataError, PhysicsError, UsageError
from sunshade.io.response import parse_tone_curve
from sunshade.physics import radiometry
from sunshade.physics.skymodel import (
    CIE_SKY_PARAMETERS,
    cie_relative_luminance,
    cos_incidence,
    diffuse_factors,
    parse_sky,
    sky_integrals,
    sun_sky_luminance_ratio_general,
    sun_solid_angle_general,
)
from sunshade.physics.solar import earth_sun_distance_au, solar_position
from sunshade.physics.tone import filmic_decode, filmic_encode, srgb_decode

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT.parent / "shared" / "samples"
pvlib = pytest.importorskip("pvlib")


def _sample(name):
    p = SAMPLES / name
    if not p.is_file():
        pytest.skip(f"sample {name} is not present")
    return p


def _solve(folder, ext=".dng", **flags):
    from sunshade.app.solve import solve

    flags.setdefault("bootstrap", 300)
    st = merge_settings(flags=flags)
    return solve(Path(folder) / f"lit{ext}", Path(folder) / f"shadow{ext}", st)


# ------------------------------------------------------------------ 1. solar position

def test_spa_paper_test_case():
    """Reda & Andreas (2004), Table A5.1: 2003-10-17 12:30:30 -7 h, Golden CO, 820 mbar, 11 °C."""
    tz = timezone(timedelta(hours=-7))
    when = datetime(2003, 10, 17, 12, 30, 30, tzinfo=tz)
    p = solar_position(when, 39.742476, -105.1786, 1830.14, pressure_pa=82000, temperature_c=11)
    # Published: topocentric zenith 50.11162°, azimuth 194.34024°, R = 0.9965422974 AU.
    assert abs(p["apparent_zenith_deg"] - 50.11162) < 3e-4
    assert abs(p["azimuth_deg"] - 194.34024) < 3e-4
    assert abs(earth_sun_distance_au(when) - 0.9965422974) < 1e-8


def test_pvlib_ships_the_linke_turbidity_climatology():
    import importlib.util
    import os

    assert os.path.isfile(os.path.join(os.path.dirname(pvlib.__file__), "data", "LinkeTurbidities.h5"))
    assert importlib.util.find_spec("h5py") is not None  # what lookup_linke_turbidity reads it with


def test_time_parsing_and_zones():
    assert parse_time("2024-06-21T15:30+02:00").utcoffset() == timedelta(hours=2)
    assert parse_time("2024-06-21 13:30Z").utcoffset() == timedelta(0)
    assert parse_time("2016:01:01 23:07:27", utc_offset="-8").isoformat() == "2016-01-01T23:07:27-08:00"
    # The stamp's own zone wins over --utc-offset.
    assert parse_time("2024-06-21T15:30+02:00", utc_offset="+05:00").utcoffset() == timedelta(hours=2)
    with pytest.raises(UsageError, match="no time zone"):
        parse_time("2024-06-21T15:30")
    with pytest.raises(UsageError, match="ISO 8601"):
        parse_time("21/06/2024 15:30")
    assert parse_utc_offset("UTC+5:30") == timedelta(hours=5, minutes=30)
    with pytest.raises(UsageError):
        parse_utc_offset("+15:00")
    assert parse_location("37.93, -122.58") == (37.93, -122.58, 0.0)
    for bad in ("91,0", "0,181", "1", "a,b", "1,2,3,4"):
        with pytest.raises(UsageError):
            parse_location(bad)


_MUNICH = "48.1374,11.5755,520"
_AFTERNOON = "2024-06-21T15:30:00+02:00"


def _pos(flags=None, config=None, metadata=None):
    st = merge_settings(config=config, flags=flags)
    return resolve_sun_position(RunRequest.from_settings(st).sun, metadata)


def test_position_sources_and_their_precedence():
    ref = solar_position(parse_time(_AFTERNOON), 48.1374, 11.5755, 520)
    meta = {"datetime_original": "2024:06:21 15:30:00", "offset_time_original": "+02:00",
            "gps_latitude_deg": 48.1374, "gps_longitude_deg": 11.5755, "gps_altitude_m": 520.0}
    p = _pos(flags={"time": _AFTERNOON, "location": _MUNICH})
    assert p.source == "time+location"
    assert p.zenith_deg == pytest.approx(ref["apparent_zenith_deg"], abs=1e-9)
    assert p.azimuth_deg == pytest.approx(ref["azimuth_deg"], abs=1e-9)
    assert 30 < p.zenith_deg < 45 and 225 < p.azimuth_deg < 255  # a June afternoon, south-west
    e = _pos(metadata=meta)
    assert e.source == "exif" and e.zenith_deg == pytest.approx(p.zenith_deg, abs=1e-9)
    assert _pos(flags={"sun_zenith": 20.0}, metadata=meta).source == "flag"
    assert _pos(flags={"sun_zenith": 20.0}, metadata=meta).zenith_deg == 20.0
    assert _pos(config={"sun_zenith": 25.0}, metadata=meta).source == "config"
    assert _pos(config={"time": _AFTERNOON, "location": _MUNICH}).source == "config"
    # A flag's time beats the config's zenith; the place may come from the file.
    q = _pos(flags={"time": "2024-06-21T12:00:00+02:00"}, config={"sun_zenith": 25.0}, metadata=meta)
    assert q.source == "exif" and q.zenith_deg < p.zenith_deg
    assert _pos().source == "default" and _pos().zenith_deg == 0.0
    with pytest.raises(UsageError, match="--location is needed"):
        _pos(flags={"time": _AFTERNOON})
    naive = dict(meta, offset_time_original=None)
    with pytest.raises(MetadataError, match="no time zone"):
        _pos(metadata=naive)
    assert _pos(flags={"utc_offset": "+02:00"}, metadata=naive).zenith_deg == pytest.approx(p.zenith_deg)


def test_sun_below_the_horizon_is_a_physics_error():
    with pytest.raises(PhysicsError, match="below the horizon"):
        _pos(flags={"time": "2024-06-21T23:30:00+02:00", "location": _MUNICH})


def test_gopro_exif_puts_the_sun_below_the_horizon():
    from sunshade import cli

    dng = _sample("gopro-hero6-walkway.dng")
    rois = ["--lit-roi", "0,0,64,64", "--shadow-roi", "128,128,64,64"]
    # No OffsetTimeOriginal: for every plausible zone the sun is down, so the clock is wrong.
    assert cli.run(["solve", str(dng), *rois]) == 6
    assert cli.run(["solve", str(dng), *rois, "--utc-offset=-08:00"]) == 6  # '=': it starts with '-' 


def test_exr_header_time_and_place():
    from sunshade.io.decode import read_image

    img = read_image(_sample("mt-tam-west.exr"))
    meta = dict(img.metadata)
    img.release()
    p = _pos(metadata=meta)
    # utcOffset 25200 s means UTC = local + 7 h: 16:00 local is 16:00-07:00.
    assert p.source == "exif" and p.time == "2002-06-23T16:00:00-07:00"
    ref = solar_position(parse_time(p.time), meta["exr_latitude"], meta["exr_longitude"],
                               meta["exr_altitude"])
    assert p.zenith_deg == pytest.approx(ref["apparent_zenith_deg"], abs=1e-9)
    assert 30 < p.zenith_deg < 50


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


# ------------------------------------------------------------------ 2./3. sky model

def test_cie_table_and_names():
    assert len(CIE_SKY_PARAMETERS) == 15
    assert CIE_SKY_PARAMETERS[12] == (-1.0, -0.32, 10.0, -3.0, 0.45)
    assert parse_sky("uniform") is None
    assert parse_sky("CIE-7") == 7 and parse_sky("cie-clear") == 12
    with pytest.raises(ValueError, match="unknown sky 'cie-16'"):
        parse_sky("cie-16")


@pytest.mark.parametrize("sky_type", range(1, 16))
def test_cie_zenith_normalisation_and_symmetry(sky_type):
    rng = np.random.default_rng(sky_type)
    for zs, az_s in ((0.0, 0.0), (0.4, 1.0), (1.2, 4.0), (1.55, 2.5)):
        assert cie_relative_luminance(0.0, 0.0, zs, az_s, sky_type) == pytest.approx(1.0, rel=1e-14)
        z = rng.uniform(0, np.pi / 2, 64)
        d = rng.uniform(0, np.pi, 64)
        a = cie_relative_luminance(z, az_s + d, zs, az_s, sky_type)
        b = cie_relative_luminance(z, az_s - d, zs, az_s, sky_type)
        np.testing.assert_allclose(a, b, rtol=1e-13)  # mirror-symmetric about the solar meridian
        assert np.all(a > 0)


def test_cie_known_values():
    # Type 5 is the uniform sky: the seed's world exactly.
    z = np.linspace(0, np.pi / 2, 7)
    np.testing.assert_allclose(cie_relative_luminance(z, z, 0.7, 1.0, 5), 1.0, rtol=1e-15)
    # Type 1 (CIE standard overcast) is azimuthally uniform and about 1/3 of the zenith at the horizon.
    assert cie_relative_luminance(np.pi / 2, 0.0, 0.3, 0.0, 1) == pytest.approx(1 / 3, rel=0.01)
    a = cie_relative_luminance(0.8, np.array([0.0, 2.0, 4.0]), 0.5, 1.0, 1)
    np.testing.assert_allclose(a, a[0], rtol=1e-14)
    # Clear sky: the circumsolar region is brighter than the zenith, the anti-solar side darker.
    zs = math.radians(40)
    assert cie_relative_luminance(zs + 0.05, 0.0, zs, 0.0, 12) > 3
    assert cie_relative_luminance(zs, np.pi, zs, 0.0, 12) < 1


def _gauss_hemisphere(f, zs, az_s, weight, n=160):
    """Independent product Gauss-Legendre rule on (theta, phi), split at the sun."""
    x, w = np.polynomial.legendre.leggauss(n)

    def nodes(a, b):
        return 0.5 * (b - a) * x + 0.5 * (a + b), 0.5 * (b - a) * w

    tz = [nodes(0, zs), nodes(zs, np.pi / 2)] if 0 < zs < np.pi / 2 else [nodes(0, np.pi / 2)]
    pa = [nodes(0, az_s), nodes(az_s, 2 * np.pi)]
    total = 0.0
    for t, wt in tz:
        for p, wp in pa:
            T, P = np.meshgrid(t, p, indexing="ij")
            total += np.sum(f(T, P) * weight(T, P) * np.sin(T) * np.outer(wt, wp))
    return total


@pytest.mark.parametrize("sky_type,zen,az,tilt,surf_az", [
    (12, 35.0, 200.0, 0.0, 180.0), (12, 60.0, 250.0, 90.0, 225.0), (13, 20.0, 120.0, 45.0, 100.0),
    (1, 50.0, 180.0, 30.0, 0.0), (8, 70.0, 90.0, 60.0, 90.0)])
def test_cie_integrals_against_independent_quadrature(sky_type, zen, az, tilt, surf_az):
    zs, a = math.radians(zen), math.radians(az)
    r = sky_integrals(sky_type, zen, az, surface_tilt_deg=tilt, surface_azimuth_deg=surf_az, rtol=1e-9)

    def ell(t, p):
        return cie_relative_luminance(t, p, zs, a, sky_type)

    b, sa = math.radians(tilt), math.radians(surf_az)
    mean = _gauss_hemisphere(ell, zs, a, lambda t, p: 1.0) / (2 * np.pi)
    hor = _gauss_hemisphere(ell, zs, a, lambda t, p: np.cos(t)) / mean
    til = _gauss_hemisphere(ell, zs, a, lambda t, p: np.maximum(
        np.cos(t) * np.cos(b) + np.sin(t) * np.sin(b) * np.cos(p - sa), 0.0), n=400) / mean
    assert r.mean_over_zenith == pytest.approx(mean, rel=1e-7)
    assert r.horizontal == pytest.approx(hor, rel=1e-7)
    # The tilted plane's horizon is a kink the product rule does not follow: it converges slower.
    assert r.tilted == pytest.approx(til, rel=1e-5)


def test_cie_overcast_against_a_one_dimensional_integral():
    mpmath = pytest.importorskip("mpmath")
    a, b = 4.0, -0.7
    phi = lambda z: (1 + a * mpmath.exp(b / mpmath.cos(z))) / (1 + a * mpmath.exp(b))  # noqa: E731
    mean = mpmath.quad(lambda z: phi(z) * mpmath.sin(z), [0, mpmath.pi / 2])  # (1/2pi) * 2pi * ...
    hor = 2 * mpmath.pi * mpmath.quad(lambda z: phi(z) * mpmath.cos(z) * mpmath.sin(z), [0, mpmath.pi / 2])
    r = sky_integrals(1, 40.0, 180.0, rtol=1e-10)
    assert r.mean_over_zenith == pytest.approx(float(mean), rel=1e-9)
    assert r.horizontal == pytest.approx(float(hor / mean), rel=1e-9)


def test_uniform_sky_is_the_limit():
    for tilt in (0.0, 30.0, 90.0, 120.0):
        g = diffuse_factors(60.0, 180.0, sky="cie-5", surface_tilt_deg=tilt, surface_azimuth_deg=180.0,
                                     ground_albedo=0.3)
        u = diffuse_factors(60.0, 180.0, sky="uniform", surface_tilt_deg=tilt, surface_azimuth_deg=180.0,
                                     ground_albedo=0.3)
        assert g.sky_diffuse_tilted == pytest.approx(math.pi * (1 + math.cos(math.radians(tilt))) / 2, rel=1e-7)
        for f in ("sun_lit", "sun_shadow", "diffuse_lit", "diffuse_shadow"):
            assert getattr(g, f) == pytest.approx(getattr(u, f), rel=1e-7)


def test_general_model_reduces_to_the_seed_exactly():
    rng = np.random.default_rng(3)
    for _ in range(50):
        zen, v = rng.uniform(0, 80), rng.uniform(0.2, 1.0)
        k = rng.uniform(1.5, 20) / v
        rho = rng.uniform(1e4, 1e6)
        g = diffuse_factors(zen, sky_view_factor=v)
        seed = float(radiometry.sun_solid_angle(rho, k, zen, v))
        general = float(sun_solid_angle_general(rho, k, g))
        assert general == pytest.approx(seed, rel=1e-13, abs=0)
        om = float(radiometry.true_sun_solid_angle())
        assert float(sun_sky_luminance_ratio_general(om, k, g)) == pytest.approx(
            float(radiometry.sun_sky_luminance_ratio(om, k, zen, v)), rel=1e-13)


def test_infer_keeps_the_seed_path_bit_for_bit():
    from dataclasses import replace

    from sunshade.app.sun import SunParams, infer

    class R:  # the two numbers infer needs from a RegionStats, plus its bootstrap blocks
        def __init__(self, mean):
            self.mean_luminance = mean
            self.block_sums = np.full(8, mean * 10.0)
            self.block_counts = np.full(8, 10.0)
            self.block_size = 4
            self.exposure = type("E", (), {"scale": 1.0})()

    lit, shadow = R(6.0), R(1.0)
    p = SunParams(zenith_deg=35.0, sky_view_factor=0.9, bootstrap=0)
    seed = infer(lit, shadow, p)
    assert seed.sun_solid_angle_sr == float(radiometry.sun_solid_angle(p.sun_sky_ratio, 6.0, 35.0, 0.9))
    assert seed.sun_fraction == max(1.0 - 1.0 / (6.0 * 0.9), 0.0)
    gen = infer(lit, shadow, replace(p, geometry=diffuse_factors(35.0, sky_view_factor=0.9)))
    assert gen.sun_solid_angle_sr == pytest.approx(seed.sun_solid_angle_sr, rel=1e-13)
    assert gen.sun_fraction == pytest.approx(seed.sun_fraction, rel=1e-13)
    assert gen.implied_sun_sky_ratio == pytest.approx(seed.implied_sun_sky_ratio, rel=1e-13)


def test_surface_facing_away_is_a_physics_error():
    with pytest.raises(PhysicsError, match="faces away from the sun"):
        diffuse_factors(40.0, 180.0, surface_tilt_deg=90.0, surface_azimuth_deg=0.0)
    with pytest.raises(ValueError, match="sun_azimuth_deg"):
        diffuse_factors(40.0, None, surface_tilt_deg=30.0)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        diffuse_factors(40.0, 180.0, surface_tilt_deg=90.0, surface_azimuth_deg=95.0)
    assert any("grazing" in str(x.message) for x in w)


# ------------------------------------------------------------------ synthetic round trips

def test_tilted_surface_scene_recovers_omega(tmp_path):
    """A wall tilted 70°, facing 150°, sun at zenith 55°, azimuth 210°: incidence known, Ω recovered."""
    kw = dict(sun_zenith_deg=55.0, sun_azimuth_deg=210.0, surface_tilt_deg=70.0, surface_azimuth_deg=150.0,
              ground_albedo=0.3, sky_view_factor=0.85)
    from sunshade.synthetic.realsky import render_realsky_pair

    truth = render_realsky_pair(tmp_path, seed=2, **kw)
    ci = cos_incidence(55.0, 210.0, 70.0, 150.0)
    assert truth["incidence_deg"] == pytest.approx(math.degrees(math.acos(ci)), abs=1e-9)
    assert 40 < truth["incidence_deg"] < 60
    sol = _solve(tmp_path, sun_zenith=55.0, sun_azimuth=210.0, surface_tilt=70.0, surface_azimuth=150.0,
                 ground_albedo=0.3, sky_view_factor=0.85)
    err = sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.01, err
    lo, hi = sol.sun.sun_solid_angle_ci_sr
    assert lo <= truth["sun_solid_angle_sr"] <= hi
    # The seed's horizontal formula on the same photo is far off.
    flat = _solve(tmp_path, sun_zenith=55.0, sky_view_factor=0.85)
    assert abs(flat.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1) > 0.1
    assert sol.extra["geometry"]["incidence_deg"] == pytest.approx(truth["incidence_deg"], abs=1e-9)


def test_cie_sky_scene_from_time_and_place(tmp_path):
    """A clear-sky scene rendered for Munich at 15:30 CEST; the solver gets only the time and place."""
    from sunshade.synthetic.realsky import render_realsky_pair

    pos = solar_position(parse_time(_AFTERNOON), 48.1374, 11.5755, 520)
    truth = render_realsky_pair(tmp_path, sun_zenith_deg=pos["apparent_zenith_deg"],
                                sun_azimuth_deg=pos["azimuth_deg"], sky="cie-clear", seed=4,
                                sun_sky_luminance_ratio=200_000.0)
    sol = _solve(tmp_path, time=_AFTERNOON, location=_MUNICH, sky="cie-clear", sun_sky_ratio=200_000.0)
    assert sol.extra["sun_position_source"] == "time+location"
    assert sol.sun.params.zenith_deg == pytest.approx(pos["apparent_zenith_deg"], abs=1e-9)
    assert abs(sol.sun.sun_solid_angle_sr / truth["sun_solid_angle_sr"] - 1) < 0.01
    # The uniform-sky formula, same photo and sun: the sky model matters at the per-cent level.
    uni = _solve(tmp_path, time=_AFTERNOON, location=_MUNICH, sun_sky_ratio=200_000.0)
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

    table = format_table(_solve(tmp_path, sun_zenith=40.0, sun_solid_angle=om, bootstrap=50))
    assert "sr, given (flag)" in table and "rho = L_sun/L_sky" in table
    # --true-sun uses the photo's date (the synthetic EXIF says 21 June: near aphelion).
    rc = cli.run(["solve", str(tmp_path / "lit.dng"), str(tmp_path / "shadow.dng"), "--json",
                  "--sun-zenith", "40", "--true-sun", "--bootstrap", "50"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and d["sun_solid_angle_source"].startswith("true sun on 2024-06-21")
    assert d["sun_solid_angle_sr"] == pytest.approx(float(radiometry.true_sun_solid_angle(1.0163)), rel=1e-3)


def test_colours_of_sun_and_sky(tmp_path):
    pytest.importorskip("colour")
    from sunshade.synthetic.realsky import render_realsky_pair

    truth = render_realsky_pair(tmp_path, sun_zenith_deg=30.0, sun_cct_k=5200.0, sky_cct_k=14000.0,
                                sky_view_factor=0.8, seed=6, texture_amplitude=0.03)
    sol = _solve(tmp_path, sun_zenith=30.0, sky_view_factor=0.8, colour=True)
    col = sol.extra["colours"]
    assert abs(col["sun"]["cct_k"] - 5200.0) < 100, col["sun"]["cct_k"]
    assert abs(col["sky"]["cct_k"] - 14000.0) < 100, col["sky"]["cct_k"]
    assert col["sun_warmer_than_sky"] is True
    assert col["sky"]["cct_k"] == pytest.approx(col["shadow"]["cct_k"], rel=1e-9)  # same light, scaled
    assert col["sun"]["cct_k"] < col["lit"]["cct_k"] < col["sky"]["cct_k"]


def test_colours_warn_when_the_sun_is_bluer_than_the_sky():
    pytest.importorskip("colour")
    import colour

    from sunshade.physics.colours import illumination_colours

    sky = colour.xy_to_XYZ(colour.temperature.CCT_to_xy_CIE_D(5000.0))
    sun = colour.xy_to_XYZ(colour.temperature.CCT_to_xy_CIE_D(9000.0)) * 4
    out = illumination_colours(sun + sky, sky, diffuse_lit=math.pi, diffuse_shadow=math.pi)
    assert out["sun_warmer_than_sky"] is False and out["warnings"]


# ------------------------------------------------------------------ 6. display-referred input

def test_tone_curves():

    colour = pytest.importorskip("colour")
    v = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_decode(v), colour.cctf_decoding(v, function="sRGB"), atol=1e-12)
    x = np.geomspace(1e-4, 2.0, 50)
    np.testing.assert_allclose(filmic_decode(filmic_encode(x)), x, rtol=1e-10)
    assert float(parse_tone_curve("gamma 2.2")(0.5)) == pytest.approx(0.5 ** 2.2, rel=1e-6)
    with pytest.raises(UsageError):
        parse_tone_curve("gamma 9")
    with pytest.raises(UsageError, match="--response"):
        parse_tone_curve("response")


def test_jpeg_bias_in_k_and_omega(tmp_path):
    """The same scene as RAW and as a camera-like tone-mapped JPEG: the JPEG read as sRGB brightens
    the shadow, so k and Omega come out too small; a measured response removes most of it."""
    pytest.importorskip("colour")
    from sunshade.synthetic.realsky import render_realsky_pair, write_response_file

    truth = render_realsky_pair(tmp_path, sun_zenith_deg=30.0, formats=("dng", "jpeg"), seed=7,
                                jpeg_encode=filmic_encode, texture_amplitude=0.03, noise="low")
    raw = _solve(tmp_path, sun_zenith=30.0)
    jpg = _solve(tmp_path, ext=".jpg", sun_zenith=30.0)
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
    fixed = _solve(tmp_path, ext=".jpg", sun_zenith=30.0, tone_curve="response", response=str(resp))
    assert abs(fixed.sun.sun_solid_angle_sr / om_true - 1) < 0.05
    assert any("response" in w for w in fixed.warnings)


# ------------------------------------------------------------------ 8. configs

@pytest.mark.parametrize("name", ["zenith-sun", "afternoon-time-place", "tilted-wall", "overcast-reference"])
def test_shipped_configs_load(name):
    cfg = load_config(ROOT / "configs" / f"{name}.toml")
    st = merge_settings(config=cfg)
    assert dict(st.provenance)  # every key came from the file
    if "time" in cfg:
        pos = resolve_sun_position(RunRequest.from_settings(st).sun, None)
        assert pos.source == "config" and 0 < pos.zenith_deg < 90
        if st.surface_tilt_deg:
            g = diffuse_factors(pos.zenith_deg, pos.azimuth_deg, sky=st.sky,
                                surface_tilt_deg=st.surface_tilt_deg, surface_azimuth_deg=st.surface_azimuth_deg,
                                ground_albedo=st.ground_albedo)
            assert 0 < g.cos_incidence <= 1


def test_config_errors_name_the_key(tmp_path):
    from sunshade.errors import ConfigError

    for text, pattern in (('sky = "cie-99"', "'sky'"), ('location = "95,0"', "'location'"),
                          ("colour = 1", "'colour'"), ("surface_tilt = 200", "'surface_tilt'"),
                          ('utc_offset = "+25:00"', "'utc_offset'")):
        p = tmp_path / "c.toml"
        p.write_text(text + "\n")
        with pytest.raises(ConfigError, match=pattern):
            load_config(p)
