"""sunshade.app.config: Settings from defaults, TOML config and flags, validated with the key named;
the shipped configs load.
"""

from __future__ import annotations

import pytest

from sunshade.app.config import load_config, merge_settings, parse_roi
from sunshade.app.realsky import RunRequest
from sunshade.app.sunpos import resolve_sun_position
from sunshade.errors import ConfigError, UsageError
from sunshade.physics.skymodel import (
    diffuse_factors,
)
from tests.conftest import ROOT


def test_settings_layering_defaults_config_flags(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[solve]\nsun_zenith = 30.0\nsun-sky-ratio = 250000\n")
    st = merge_settings(config=load_config(cfg), flags={"sun_zenith": 10.0, "iso": None})
    assert st.sun_zenith_deg == 10.0  # flag wins
    assert st.sun_sky_ratio == 250000.0  # config wins over default
    assert st.sky_view_factor == 1.0  # default


def test_config_unknown_key_names_it_and_suggests(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("sun_zenit = 30\n")
    with pytest.raises(ConfigError, match=r"unknown key 'sun_zenit'; did you mean 'sun_zenith'"):
        load_config(cfg)


@pytest.mark.parametrize("text, match", [
    ("sun_zenith = 95.0", r"'sun_zenith' must be in \[0, 90\)"),
    ("sun_sky_ratio = -1", r"'sun_sky_ratio' must be in \(0"),
    ("sun_sky_ratio = 'big'", r"'sun_sky_ratio' must be a number"),
    ("bootstrap = 1.5", r"'bootstrap' must be an integer"),
    ("lit_roi = '1,2,0,4'", r"positive size"),
    ("sun_zenith = [", r"not valid TOML"),
])
def test_config_bad_values(tmp_path, text, match):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text + "\n")
    with pytest.raises(ConfigError, match=match):
        load_config(cfg)


def test_shipped_levoy_config_is_the_seed():
    st = merge_settings(config=load_config(ROOT / "configs" / "levoy.toml"))
    assert (st.sun_sky_ratio, st.sun_zenith_deg, st.sky_view_factor) == (300000.0, 0.0, 1.0)


def test_parse_roi():
    assert parse_roi("1,2,3,4") == (1, 2, 3, 4)
    assert parse_roi([0, 0, 5, 5]) == (0, 0, 5, 5)
    for bad in ("1,2,3", "a,b,c,d", "1,2,-3,4", "-1,0,2,2"):
        with pytest.raises(UsageError):
            parse_roi(bad)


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
