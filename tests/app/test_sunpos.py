"""sunshade.app.sunpos: where the sun was, from flags, config, EXIF or the EXR header (time, zone,
place), and the capture columns of batch rows.
"""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import pytest

from sunshade.app.config import merge_settings
from sunshade.app.realsky import RunRequest
from sunshade.app.sunpos import parse_location, parse_time, parse_utc_offset, resolve_sun_position
from sunshade.errors import PhysicsError, UsageError
from sunshade.physics.solar import solar_position
from tests.app.conftest import AFTERNOON, MUNICH
from tests.conftest import sample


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


def _pos(flags=None, config=None, metadata=None):
    st = merge_settings(config=config, flags=flags)
    return resolve_sun_position(RunRequest.from_settings(st).sun, metadata)


def test_position_sources_and_their_precedence():
    ref = solar_position(parse_time(AFTERNOON), 48.1374, 11.5755, 520)
    meta = {"datetime_original": "2024:06:21 15:30:00", "offset_time_original": "+02:00",
            "gps_latitude_deg": 48.1374, "gps_longitude_deg": 11.5755, "gps_altitude_m": 520.0}
    p = _pos(flags={"time": AFTERNOON, "location": MUNICH})
    assert p.source == "time+location"
    assert p.zenith_deg == pytest.approx(ref["apparent_zenith_deg"], abs=1e-9)
    assert p.azimuth_deg == pytest.approx(ref["azimuth_deg"], abs=1e-9)
    assert 30 < p.zenith_deg < 45 and 225 < p.azimuth_deg < 255  # a June afternoon, south-west
    e = _pos(metadata=meta)
    assert e.source == "exif+offset" and e.zenith_deg == pytest.approx(p.zenith_deg, abs=1e-9)
    assert _pos(flags={"sun_zenith": 20.0}, metadata=meta).source == "flag"
    assert _pos(flags={"sun_zenith": 20.0}, metadata=meta).zenith_deg == 20.0
    assert _pos(config={"sun_zenith": 25.0}, metadata=meta).source == "config"
    assert _pos(config={"time": AFTERNOON, "location": MUNICH}).source == "config"
    # A flag's time beats the config's zenith; the place may come from the file.
    q = _pos(flags={"time": "2024-06-21T12:00:00+02:00"}, config={"sun_zenith": 25.0}, metadata=meta)
    assert q.source == "time+gps" and q.zenith_deg < p.zenith_deg
    assert _pos().source == "default" and _pos().zenith_deg == 0.0
    with pytest.raises(UsageError, match="--location is needed"):
        _pos(flags={"time": AFTERNOON})
    # No OffsetTimeOriginal: the zone of the GPS position (CEST in June), or --utc-offset.
    naive = dict(meta, offset_time_original=None)
    z = _pos(metadata=naive)
    assert z.source == "exif+zone-from-gps (Europe/Berlin)" and z.time == "2024-06-21T15:30:00+02:00"
    assert z.zenith_deg == pytest.approx(p.zenith_deg, abs=1e-9) and z.time_zone == "Europe/Berlin"
    u = _pos(flags={"utc_offset": "+02:00"}, metadata=naive)
    assert u.source == "exif+utc-offset" and u.zenith_deg == pytest.approx(p.zenith_deg, abs=1e-9)
    # --location with a zone-less camera time: the zone of the given place.
    loc = _pos(flags={"location": MUNICH}, metadata={"datetime_original": "2024:06:21 15:30:00"})
    assert loc.source == "exif+zone-from-location (Europe/Berlin)+location"
    assert loc.zenith_deg == pytest.approx(p.zenith_deg, abs=1e-9)


def test_sun_below_the_horizon_is_a_physics_error():
    with pytest.raises(PhysicsError, match="below the horizon"):
        _pos(flags={"time": "2024-06-21T23:30:00+02:00", "location": MUNICH})


def test_exr_header_time_and_place():
    from sunshade.io.decode import read_image

    img = read_image(sample("mt-tam-west.exr"))
    meta = dict(img.metadata)
    img.release()
    p = _pos(metadata=meta)
    # utcOffset 25200 s means UTC = local + 7 h: 16:00 local is 16:00-07:00.
    assert p.source == "header+offset" and p.time == "2002-06-23T16:00:00-07:00"
    ref = solar_position(parse_time(p.time), meta["exr_latitude"], meta["exr_longitude"],
                               meta["exr_altitude"])
    assert p.zenith_deg == pytest.approx(ref["apparent_zenith_deg"], abs=1e-9)
    assert 30 < p.zenith_deg < 50


def test_capture_columns_of_the_real_samples(samples_dir):
    """The GoPro's GPSAltitudeRef says below sea level; the EXR's header has a zone and a place.

    The row columns read EXIF only (``header=False``), as they always have;
    the sun's position also reads the OpenEXR header.
    """
    from sunshade.app.sunpos import capture_time_place, time_place_from_metadata
    from sunshade.io.decode import read_capture_metadata

    gopro = read_capture_metadata(samples_dir / "gopro-hero6-walkway.dng")
    row = capture_time_place(gopro, header=False)
    assert row.iso_time == "2016-01-01T23:07:27"  # no OffsetTimeOriginal in the file
    assert row.gps() == {"latitude_deg": pytest.approx(33.126891), "longitude_deg": pytest.approx(-117.326646),
                         "altitude_m": pytest.approx(-14.287)}
    assert capture_time_place(gopro) == row
    exr = read_capture_metadata(samples_dir / "mt-tam-west.exr")
    row = capture_time_place(exr, header=False)
    assert (row.iso_time, row.gps()) == ("2002-06-23T16:00:00", {})
    sun = capture_time_place(exr)
    assert sun.iso_time == "2002-06-23T16:00:00-07:00"
    assert sun.place == (pytest.approx(37.929, abs=1e-3), pytest.approx(-122.579, abs=1e-3), 716.0)
    assert time_place_from_metadata(exr) == ("2002:06:23 16:00:00", -7.0, sun.place)


# ---------------------------------------------------------------- the capture time, by order of trust

#: (name, latitude, longitude, altitude, {season: (date, local UTC offset)}): offsets written out,
#: not looked up, so the zone-from-position cases check tzfpy + zoneinfo against known answers.
PLACES = {
    "los-angeles": (34.0522, -118.2437, 90.0, {"summer": ("2024-06-21", "-07:00"),
                                               "winter": ("2024-12-21", "-08:00")}),
    "sydney": (-33.8688, 151.2093, 20.0, {"summer": ("2024-12-21", "+11:00"),
                                          "winter": ("2024-06-21", "+10:00")}),
}

ZONES = {"los-angeles": "America/Los_Angeles", "sydney": "Australia/Sydney"}


def _utc(date: str, local_hm: str, offset: str):
    from datetime import datetime

    return datetime.fromisoformat(f"{date}T{local_hm}:00{offset}").astimezone(timezone.utc)


@pytest.mark.parametrize("place", sorted(PLACES))
@pytest.mark.parametrize("season", ["summer", "winter"])
@pytest.mark.parametrize("case", ["gps-utc", "exif+offset", "zone-from-gps"])
def test_capture_time_cases_recover_omega(tmp_path, place, season, case):
    """A DNG pair rendered under the sun pvlib puts at the true instant; written as each case's camera
    writes it; solved with no flag: the source is named, the zenith is pvlib's, Ω within 1 %."""
    import pvlib

    from sunshade import synthetic
    from tests.conftest import solve_with_flags

    lat, lon, alt, seasons = PLACES[place]
    date, offset = seasons[season]
    when = _utc(date, "11:00", offset)
    ref = pvlib.solarposition.get_solarposition(pd_index(when), lat, lon, altitude=alt, method="nrel_numpy")
    zenith = float(ref["apparent_zenith"].iloc[0])
    assert 10 < zenith < 80
    gps = {"latitude": lat, "longitude": lon, "altitude": alt}
    local = f"{date} 11:00:00"
    meta = {"gps-utc": dict(offset_time=None, gps=dict(gps, utc=when.strftime("%Y-%m-%d %H:%M:%S"))),
            "exif+offset": dict(offset_time=offset, gps=gps),
            "zone-from-gps": dict(offset_time=None, gps=gps)}[case]
    truth = synthetic.make_pair(tmp_path, seed=7, size=(160, 120), datetime_original=local,
                                sun_zenith_deg=zenith, **meta)
    d = solve_with_flags(tmp_path, bootstrap=0).to_dict()
    expected = {"gps-utc": "gps-utc", "exif+offset": "exif+offset",
                "zone-from-gps": f"exif+zone-from-gps ({ZONES[place]})"}[case]
    assert d["sun_position_source"] == expected
    assert datetime.fromisoformat(d["sun_position"]["time"]) == when
    assert d["sun_zenith_deg"] == pytest.approx(zenith, abs=1e-6)
    err = d["sun_solid_angle_sr"] / truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.01, (case, place, season, err)
    assert not any("clock" in w or "zenith (0" in w for w in d["warnings"]), d["warnings"]


def pd_index(when):
    import pandas as pd

    return pd.DatetimeIndex([pd.Timestamp(when)])


def _capture(**kw):
    from sunshade.app.sunpos import CaptureTimePlace

    return CaptureTimePlace(**kw)


def test_gps_time_beats_a_wrong_camera_clock_with_a_warning():
    from sunshade.app.sunpos import resolve_capture_time

    gps = dict(latitude_deg=34.0522, longitude_deg=-118.2437, gps_time_utc="2024-06-21T18:00:00+00:00")
    # Camera clock 5 min fast, with its offset; then without one (the zone of the position).
    for offset in ("-07:00", None):
        t = resolve_capture_time(_capture(time_text="2024:06:21 11:05:00", utc_offset=offset, **gps))
        assert t.source == "gps-utc" and t.when.isoformat() == "2024-06-21T18:00:00+00:00"
        (w,) = t.warnings
        assert "5.0 min ahead of the GPS time" in w and "the GPS time is used" in w
    # Within a minute: no warning.  No position, no zone: only a non-whole-zone difference shows.
    assert resolve_capture_time(_capture(time_text="2024:06:21 11:00:40", utc_offset="-07:00", **gps)).warnings == ()
    bare = dict(gps_time_utc=gps["gps_time_utc"])
    assert resolve_capture_time(_capture(time_text="2024:06:21 20:00:00", **bare)).warnings == ()  # UTC+2
    (w,) = resolve_capture_time(_capture(time_text="2024:06:21 20:07:00", **bare)).warnings
    assert "7.0 min off any time zone's reading" in w
    # A camera set to another zone (the traveller's home time): hours apart, said so.
    (w,) = resolve_capture_time(_capture(time_text="2024:06:21 20:00:00", **gps)).warnings
    assert "America/Los_Angeles" in w and "9 h 0 min ahead of" in w


def test_gps_time_stamp_without_a_date_takes_the_camera_day():
    from sunshade.app.sunpos import resolve_capture_time

    # 23:30 local on 21 June in Los Angeles is 06:30 UTC on the 22nd.
    t = resolve_capture_time(_capture(time_text="2024:06:21 23:30:00", latitude_deg=34.05,
                                      longitude_deg=-118.24, gps_time_of_day_s=6.5 * 3600))
    assert t.when.isoformat() == "2024-06-22T06:30:00+00:00" and "date from the camera" in t.source
    assert t.warnings == ()


def test_zone_from_position_at_dst_changes_and_at_sea():
    from sunshade.app.sunpos import resolve_capture_time, zone_at

    assert zone_at(38.88, -6.97) == "Europe/Madrid" and zone_at(38.88, -7.16) == "Europe/Lisbon"
    assert zone_at(-33.45, -70.67) == "America/Santiago" and zone_at(0.0, -150.0) == "Etc/GMT+10"
    at_sea = resolve_capture_time(_capture(time_text="2024:03:01 12:00:00", latitude_deg=0.0,
                                           longitude_deg=-150.0))
    assert at_sea.when.isoformat() == "2024-03-01T12:00:00-10:00"
    la = dict(latitude_deg=34.05, longitude_deg=-118.24)
    (w,) = resolve_capture_time(_capture(time_text="2024:11:03 01:30:00", **la)).warnings
    assert "happened twice" in w and "UTC-07:00" in w and "UTC-08:00" in w
    (w,) = resolve_capture_time(_capture(time_text="2024:03:10 02:30:00", **la)).warnings
    assert "does not exist" in w
    # Santiago, southern winter and summer (UTC-4 / UTC-3).
    cl = dict(latitude_deg=-33.45, longitude_deg=-70.67)
    assert resolve_capture_time(_capture(time_text="2024:07:15 12:00:00", **cl)).when.utcoffset() == \
        timedelta(hours=-4)
    assert resolve_capture_time(_capture(time_text="2024:01:15 12:00:00", **cl)).when.utcoffset() == \
        timedelta(hours=-3)


def test_zoneinfo_falls_back_to_the_tzdata_package(tmp_path):
    """No system tz database (a slim image): the tzdata package (a dependency) supplies the rules."""
    import subprocess
    import sys

    code = ("import zoneinfo; zoneinfo.reset_tzpath(['/nonexistent']); "
            "from sunshade.app.sunpos import resolve_capture_time, CaptureTimePlace as C; "
            "t = resolve_capture_time(C(time_text='2024:12:21 11:00:00', latitude_deg=-33.87, "
            "longitude_deg=151.21)); print(t.when.isoformat(), t.source)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "2024-12-21T11:00:00+11:00 exif+zone-from-gps (Australia/Sydney)"


def test_sun_at_the_zenith_by_default_is_a_quantified_warning():
    p = _pos(metadata={"datetime_original": "2024:06:21 12:00:00", "offset_time_original": "+00:00"})
    assert p.source == "default" and p.zenith_deg == 0.0
    (w,) = p.warnings
    # Omega ~ 1/cos(zenith): at 45° cos = 0.707 is overstated 41 %, so Omega is 29 % low; at 60°, 50 %.
    assert "assumed at the zenith" in w and "cos 0.707, overstated 41 %" in w and "29 % low" in w
    assert "at 60° 50 % low" in w and "--sun-zenith" in w and "no GPS position" in w
    (w,) = _pos(metadata={"gps_latitude_deg": 48.1, "gps_longitude_deg": 11.6}).warnings
    assert "the file has a GPS position but no capture time" in w
    (w,) = _pos().warnings
    assert "the file has neither a capture time nor a GPS position" in w
    assert _pos(config={"sun_zenith": 0.0}).warnings == ()  # a zenith given (even 0) is no assumption
    assert _pos(flags={"sun_zenith": 0.0}).warnings == ()


def test_the_plain_install_computes_solar_positions():
    """pvlib, tzfpy and tzdata are ordinary dependencies (what `make demo`'s `pip install -e .` installs),
    not extras: the installed distribution requires them with no extra marker, and they import."""
    import importlib
    import importlib.metadata
    import re
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    plain = {re.split(r"[<>=!~\[ ;]", d, maxsplit=1)[0].lower() for d in project["dependencies"]}
    assert {"pvlib", "tzfpy", "tzdata"} <= plain
    installed = {re.split(r"[<>=!~\[ ;(]", r, maxsplit=1)[0].lower()
                 for r in importlib.metadata.requires("sunshade") or [] if "extra ==" not in r}
    assert {"pvlib", "tzfpy", "tzdata"} <= installed
    for name in ("pvlib", "tzfpy", "tzdata"):
        importlib.import_module(name)
