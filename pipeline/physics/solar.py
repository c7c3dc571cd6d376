r"""Solar position from the photo's time and place, the Earth–Sun distance, and a clear-sky check.

The position comes from pvlib's implementation of NREL's Solar Position
Algorithm (``method="nrel_numpy"``, ±0.0003° over -2000 ... 6000), never a
hand-written almanac.  pvlib is a dependency of every install, but its import
costs 2-3 s (it loads pandas, scipy and h5py), so it is imported only when a
position has to be computed: a run given ``--sun-zenith`` does not load it.
The zenith used for the light is the *apparent* (refraction-corrected) one,
at the site's altitude pressure.

Where the time and place come from, and in which order they are trusted
(``sun_position_source``), is :mod:`sunshade.app.sunpos`'s business: the
flags, the config, the photo's GPS UTC stamps, its DateTimeOriginal with
OffsetTimeOriginal, or with the zone of its GPS position; else the sun at the
zenith (``"default"``, with a warning).

Azimuths are clockwise from north (pvlib's convention).

References
----------
.. [1] Reda, I., Andreas, A. "Solar position algorithm for solar radiation
   applications", Solar Energy 76 (2004) 577-589; NREL/TP-560-34302 (2008).
.. [2] Ineichen, P., Perez, R. "A new airmass independent formulation for the
   Linke turbidity coefficient", Solar Energy 73 (2002) 151-157.
.. [3] Holmgren, W. F., Hansen, C. W., Mikofski, M. A. "pvlib python: a python
   package for modeling solar energy systems", JOSS 3 (2018) 884.
.. [4] OpenEXR, "Standard Attributes": ``utcOffset`` is UTC minus local time [s].
"""

from __future__ import annotations

from datetime import datetime

__all__ = [
    "PVLIB_MISSING",
    "solar_position",
    "earth_sun_distance_au",
    "clear_sky_diffuse_fraction",
    "apparent_elevation_deg",
]


#: The message of the ImportError raised when pvlib is missing: a dependency of
#: every install, so only a broken one lacks it.
PVLIB_MISSING = ("computing the sun's position needs pvlib, which every install of sunshade includes: "
                 "this one is broken; reinstall it (pip install -e . in the checkout, or pip install pvlib)")


def _pvlib():
    try:
        import pandas as pd
        from pvlib import solarposition
    except ImportError:
        raise ModuleNotFoundError(PVLIB_MISSING, name="pvlib") from None
    return pd, solarposition


def _index(when: datetime):
    pd, _ = _pvlib()
    return pd.DatetimeIndex([pd.Timestamp(when).tz_convert("UTC")])


def solar_position(when: datetime, latitude_deg, longitude_deg, altitude_m=0.0, *,
                   pressure_pa=None, temperature_c=12.0) -> dict:
    """Solar position by NREL's SPA (pvlib ``nrel_numpy``).

    Parameters
    ----------
    when
        Time-zone aware datetime.
    latitude_deg, longitude_deg
        Place [°] (north, east positive).
    altitude_m
        Height above sea level [m]; sets the pressure of the refraction
        correction (pvlib's ``alt2pres``).
    temperature_c
        Air temperature for the refraction correction [°C].

    Returns
    -------
    dict
        ``apparent_zenith_deg``, ``zenith_deg``, ``azimuth_deg`` (clockwise
        from north), ``apparent_elevation_deg`` [°].

    Raises
    ------
    ValueError
        ``when`` has no time zone.
    ModuleNotFoundError
        pvlib is not installed (:data:`PVLIB_MISSING`).

    Examples
    --------
    NREL SPA paper's test case (2003-10-17 12:30:30 at -7 h, Golden CO):

    >>> tz = timezone(timedelta(hours=-7))
    >>> p = solar_position(datetime(2003, 10, 17, 12, 30, 30, tzinfo=tz), 39.742476, -105.1786,
    ...                    1830.14, pressure_pa=82000, temperature_c=11)
    >>> round(p["apparent_zenith_deg"], 4), round(p["azimuth_deg"], 4)  # paper: 50.11162, 194.34024
    (50.1116, 194.3402)
    """
    if when.tzinfo is None:
        raise ValueError("when must be a time-zone aware datetime")
    _, solarposition = _pvlib()
    pos = solarposition.get_solarposition(_index(when), float(latitude_deg), float(longitude_deg),
                                          altitude=float(altitude_m), method="nrel_numpy",
                                          pressure=None if pressure_pa is None else float(pressure_pa),
                                          temperature=float(temperature_c))
    row = pos.iloc[0]
    return {"apparent_zenith_deg": float(row["apparent_zenith"]), "zenith_deg": float(row["zenith"]),
            "azimuth_deg": float(row["azimuth"]) % 360.0,
            "apparent_elevation_deg": float(row["apparent_elevation"])}


def apparent_elevation_deg(times, latitude_deg, longitude_deg, altitude_m=0.0):
    """Apparent solar elevation at several times (NREL SPA via pvlib).

    Parameters
    ----------
    times
        Sequence of time-zone aware datetimes.
    latitude_deg, longitude_deg
        Place [°] (north, east positive).
    altitude_m
        Height above sea level [m].

    Returns
    -------
    numpy.ndarray
        Refraction-corrected elevation of the sun's centre [°], one per time.
    """
    pd, solarposition = _pvlib()
    index = pd.DatetimeIndex([pd.Timestamp(t).tz_convert("UTC") for t in times])
    pos = solarposition.get_solarposition(index, float(latitude_deg), float(longitude_deg),
                                          altitude=float(altitude_m), method="nrel_numpy")
    return pos["apparent_elevation"].to_numpy()


def earth_sun_distance_au(when: datetime | None) -> float:
    """Earth–Sun distance [AU] at ``when`` (NREL SPA via pvlib), 1.0 when unknown.

    Parameters
    ----------
    when
        Time-zone aware datetime, or None for the annual mean distance 1 AU
        (which gives the mean solar solid angle).
    """
    if when is None:
        return 1.0
    _, solarposition = _pvlib()
    return float(solarposition.nrel_earthsun_distance(_index(when)).iloc[0])


def clear_sky_diffuse_fraction(when, latitude_deg, longitude_deg, altitude_m=0.0) -> dict:
    """What a clear sky would give: pvlib's Ineichen–Perez model with its Linke turbidity climatology.

    Parameters
    ----------
    when
        Time-zone aware datetime.
    latitude_deg, longitude_deg
        Place [°].
    altitude_m
        Height above sea level [m].

    Returns
    -------
    dict
        ``ghi_w_m2``, ``dni_w_m2``, ``dhi_w_m2`` [W m⁻²], ``diffuse_fraction``
        (DHI/GHI) [1], ``linke_turbidity`` [1] and ``model``.

    Notes
    -----
    The Linke turbidity comes from the monthly climatology that ships with
    pvlib (``pvlib/data/LinkeTurbidities.h5``, read with h5py).  The model is
    broadband (300-4000 nm) while a photo's luminance is visible light, where
    the blue sky's share is larger: a clear day's measured sky share is
    expected somewhat above the model's DHI/GHI, a hazy or cloudy day well
    above it.
    """
    try:
        from pvlib import clearsky
        from pvlib.location import Location
    except ImportError:
        raise ModuleNotFoundError(PVLIB_MISSING.replace("computing the sun's position", "the clear-sky check"),
                                  name="pvlib") from None
    import warnings

    times = _index(when)
    loc = Location(float(latitude_deg), float(longitude_deg), tz="UTC", altitude=float(altitude_m))
    with warnings.catch_warnings():
        # pvlib 0.16 still calls DatetimeIndex.dayofyear; the deprecation is pvlib's, not the user's.
        warnings.filterwarnings("ignore", message=".*dayofyear.*")
        tl = float(clearsky.lookup_linke_turbidity(times, loc.latitude, loc.longitude).iloc[0])
        cs = loc.get_clearsky(times, model="ineichen", linke_turbidity=tl).iloc[0]
    ghi, dni, dhi = float(cs["ghi"]), float(cs["dni"]), float(cs["dhi"])
    return {"model": "Ineichen-Perez clear sky (pvlib), Linke turbidity from pvlib's climatology",
            "ghi_w_m2": ghi, "dni_w_m2": dni, "dhi_w_m2": dhi,
            "diffuse_fraction": dhi / ghi if ghi > 0 else None, "linke_turbidity": tl}
