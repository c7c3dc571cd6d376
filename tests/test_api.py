"""The Python API as a notebook user calls it: ``import sunshade``, keyword arguments with units,
typed results with ``to_dict()`` — and the command line printing the same objects."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

import sunshade
from sunshade.app.result import Solution
from sunshade.app.sky import SkyMeasurement
from sunshade.errors import RegionError, UsageError
from sunshade.synthetic.make import make_pair, make_single

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    d = tmp_path_factory.mktemp("api-pair")
    make_pair(d, seed=21, size=(320, 240), sun_zenith_deg=30.0)
    return d


def _same(a, b, *, rel: float = 1e-12) -> bool:
    """``a == b`` for JSON trees, floats to ``rel``: the CLI runs in a fresh process, and its floats
    may differ from this one's in the last bits (seen once in a loaded ``-n 2`` run: a CCT 1.3e-13
    apart, its uv equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], rel=rel) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y, rel=rel) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float):
        return a == pytest.approx(b, rel=rel, nan_ok=True)
    return a == b


def _cli_json(*args) -> dict:
    r = subprocess.run([sys.executable, "-m", "sunshade", *map(str, args), "--json"], capture_output=True,
                       text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_import_is_light_and_lists_its_entry_points():
    code = ("import sys, sunshade; print(sorted(m for m in ('numpy', 'rawpy', 'OpenImageIO', 'colour', "
            "'matplotlib', 'scipy') if m in sys.modules)); print(sorted(sunshade.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    heavy, names = out.splitlines()
    assert heavy == "[]"
    for name in ("solve_pair", "solve_frame", "measure_sky", "lab", "settings", "radiometry"):
        assert name in names
    assert callable(sunshade.solve_pair) and sunshade.radiometry.__name__ == "sunshade.physics.radiometry"
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sunshade.nope  # noqa: B018


def test_solve_pair_returns_a_typed_result_equal_to_the_cli_json(pair):
    r = sunshade.solve_pair(pair / "lit.dng", pair / "shadow.dng", sun_zenith_deg=30, bootstrap=300,
                            truth=pair / "truth.json")
    assert isinstance(r, Solution)
    truth = json.loads((pair / "truth.json").read_text())
    assert r.sun.sun_solid_angle_sr == pytest.approx(truth["sun_solid_angle_sr"], rel=0.02)
    lo, hi = r.sun.sun_solid_angle_ci_sr
    assert lo < r.sun.sun_solid_angle_sr < hi
    assert r.truth["truth_inside_ci95"] is True
    d = r.to_dict()
    assert d["sun_zenith_deg"] == 30.0 and d["truth"]["sun_solid_angle_sr"] == truth["sun_solid_angle_sr"]
    # The command line is a layer over the same call: the same object, number for number.
    cli = _cli_json("solve", pair / "lit.dng", pair / "shadow.dng", "--sun-zenith", "30", "--bootstrap", "300",
                    "--truth", pair / "truth.json")
    assert json.loads(json.dumps(d)) == cli


def test_keywords_carry_units_and_are_checked_like_flags(pair):
    with pytest.raises(TypeError, match="did you mean 'sun_zenith_deg'"):
        sunshade.solve_pair(pair / "lit.dng", pair / "shadow.dng", sun_zenit_deg=30.0)
    # The config-file names are accepted too (sun_zenith = 30 in a TOML file).
    assert sunshade.settings(sun_zenith=30).sun_zenith_deg == 30.0
    with pytest.raises(TypeError, match="unexpected keyword argument 'sun_zenit_deg'"):
        sunshade.settings(sun_zenit_deg=30)
    with pytest.raises(UsageError, match="'sun_zenith_deg' must be in \\[0, 90\\)"):
        sunshade.settings(sun_zenith_deg=95)
    with pytest.raises(UsageError, match="'bootstrap' must be an integer"):
        sunshade.settings(bootstrap=2.5)
    st = sunshade.settings(sun_zenith_deg=30, lit_roi=(0, 0, 64, 64), shadow_roi="64,64,64,64")
    assert st.sun_zenith_deg == 30.0 and st.lit_roi == (0, 0, 64, 64) and st.shadow_roi == (64, 64, 64, 64)
    # Given keywords win over the photo's EXIF time and place, as flags do.
    assert dict(st.provenance)["sun_zenith_deg"] == "flag"


def test_config_file_and_keywords_layer(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("sun_zenith = 20\nsun_sky_ratio = 250000\n")
    st = sunshade.settings(config=cfg, sun_zenith_deg=10)
    assert (st.sun_zenith_deg, st.sun_sky_ratio) == (10.0, 250_000.0)
    assert dict(st.provenance) == {"sun_zenith_deg": "flag", "sun_sky_ratio": "config"}


def test_solve_frame_with_rois_and_automatically(tmp_path):
    truth = make_single(tmp_path, seed=22, size=(640, 480), noise="low")
    r = sunshade.solve_frame(tmp_path / "frame.dng", bootstrap=200)
    assert r.sun.sun_solid_angle_sr == pytest.approx(truth["sun_solid_angle_sr"], rel=0.05)
    assert "segmentation" in r.to_dict()
    flat = tmp_path / "flat"
    make_pair(flat, seed=23, size=(128, 96))
    # A frame without a shadow is refused with the reason, not answered.
    with pytest.raises(RegionError):
        sunshade.solve_frame(flat / "lit.dng", bootstrap=0)


def test_truth_given_as_a_dict_or_a_bad_file(pair, tmp_path):
    truth = json.loads((pair / "truth.json").read_text())
    r = sunshade.solve_pair(pair / "lit.dng", pair / "shadow.dng", sun_zenith_deg=30, bootstrap=0, truth=truth)
    assert r.truth["sun_solid_angle_sr"] == truth["sun_solid_angle_sr"]
    bad = tmp_path / "t.json"
    bad.write_text("[1, 2]")
    with pytest.raises(UsageError, match="one JSON object"):
        sunshade.solve_pair(pair / "lit.dng", pair / "shadow.dng", truth=bad)


@pytest.mark.samples
def test_measure_sky_equals_the_cli(samples_dir):
    hdr = samples_dir / "rooitou-park-sky-1k.hdr"
    m = sunshade.measure_sky(hdr)
    assert isinstance(m, SkyMeasurement) and m.sun_found
    assert m.to_dict() == _cli_json("sky", hdr)
    with pytest.raises(UsageError, match="threshold must be above 1"):
        sunshade.measure_sky(hdr, threshold=0.5)


def test_lab_closed_forms_and_numerics():
    row = sunshade.lab("spherical_cap_area", theta0=0.3)
    assert row.agrees and row.closed_form == pytest.approx(2 * math.pi * (1 - math.cos(0.3)), rel=1e-15)
    assert row.to_dict()["id"] == "spherical_cap_area"
    with pytest.raises(TypeError, match="only with an exercise"):
        sunshade.lab(theta0=0.3)
    # Levoy's exercise in one call: the seed's 80/20 split, rho = 300000, sun overhead.
    assert sunshade.radiometry.sun_solid_angle(300_000.0, 5.0) == pytest.approx(4 * math.pi / 300_000)


def test_measure_sky_bracket_closes_the_loop_and_equals_the_cli(tmp_path):
    from sunshade.synthetic.skybracket import SkyBracketSpec
    from sunshade.synthetic.skyday import render_sky_day

    truth = render_sky_day(tmp_path, SkyBracketSpec(width=480, height=320, sun_zenith_deg=40.0, seed=4),
                           size=(256, 192))
    frames = [tmp_path / f for f in truth["sky_files"]]
    nd = {k.split("/")[-1]: v for k, v in truth["nd"].items()}
    m = sunshade.measure_sky_bracket(frames, projection="equisolid", fov_deg=180, nd_stops=nd, colour=True)
    assert isinstance(m, SkyMeasurement) and m.bracket["input"] == "raw bracket"
    assert m.sun_zenith_deg == pytest.approx(40.0, abs=0.3)
    assert m.colours["sun"]["cct_k"] == pytest.approx(5500.0, rel=0.02)
    cli = _cli_json("sky", *frames, "--projection", "equisolid", "--fov", "180",
                    *[f"--nd={k}={v:g}" for k, v in nd.items()], "--colour")
    assert _same(json.loads(json.dumps(m.to_dict())), cli)
    # The measured rho, as solve's sun_sky_ratio, gives the true sun.
    r = sunshade.solve_pair(tmp_path / truth["lit"], tmp_path / truth["shadow"],
                            sun_sky_ratio=m.sun_sky_luminance_ratio_equivalent, sun_zenith_deg=m.sun_zenith_deg)
    assert r.sun.sun_solid_angle_sr == pytest.approx(truth["sun_solid_angle_sr"], rel=0.02)
    with pytest.raises(UsageError, match="--nd nope.dng: not one of the frames given"):
        sunshade.measure_sky_bracket(frames, nd_stops={"nope.dng": 10})
    with pytest.raises(UsageError, match="latlong is for merged panoramas"):
        sunshade.measure_sky_bracket(frames, projection="latlong")
