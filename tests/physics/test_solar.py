"""sunshade.physics.solar: NREL SPA through pvlib (the paper's test case) and its data."""

from __future__ import annotations

from datetime import datetime, timedelta, timezone

import pvlib

from sunshade.physics.solar import earth_sun_distance_au, solar_position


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
