"""sunshade.app.sunpos: where the sun was, from flags, config, EXIF or the EXR header (time, zone,
place), and the capture columns of batch rows.
"""

from __future__ import annotations

from datetime import timedelta

import pytest

from sunshade.app.config import merge_settings
from sunshade.app.realsky import RunRequest
from sunshade.app.sunpos import parse_location, parse_time, parse_utc_offset, resolve_sun_position
from sunshade.errors import MetadataError, PhysicsError, UsageError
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
