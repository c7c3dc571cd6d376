"""Where the sun was for a run: the flags, the config, the photo's EXIF time and GPS, or the zenith.

The user's text (``--time``, ``--utc-offset``, ``--location``) is parsed
here, with messages that name the flag; the solar position itself is NREL's
SPA in :mod:`sunshade.physics.solar`.  :func:`resolve_sun_position` applies
the order of trust and names the source of the answer in
:class:`SunPosition` (``sun_position_source`` in the JSON).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from datetime import datetime, timedelta, timezone

from sunshade.errors import MetadataError, PhysicsError, UsageError, quote
from sunshade.physics.solar import (
    apparent_elevation_deg,
    earth_sun_distance_au,
    solar_position,
)

__all__ = [
    "parse_utc_offset",
    "parse_time",
    "parse_location",
    "CaptureTimePlace",
    "capture_time_place",
    "time_place_from_metadata",
    "SunRequest",
    "resolve_sun_position",
    "SunPosition",
    "pvlib_required",
]


@contextmanager
def pvlib_required() -> Iterator[None]:
    """Run a solar-position computation; pvlib missing is metadata the user can give instead.

    :mod:`sunshade.physics.solar` raises an ImportError without pvlib; the
    command line reports it as a :class:`MetadataError` (exit 4) that says
    which flag makes pvlib unnecessary.
    """
    try:
        yield
    except ImportError as exc:
        raise MetadataError(f"{exc}; or give --sun-zenith") from None


def parse_utc_offset(value) -> timedelta:
    """A UTC offset from ``"+02:00"``, ``"-0700"``, ``"UTC+2"``, ``"Z"`` or hours (``-7``, ``5.5``).

    Parameters
    ----------
    value
        Text or a number of hours [h].

    Returns
    -------
    datetime.timedelta
        Local time minus UTC, within ±14 h.

    Raises
    ------
    UsageError
        For anything else.

    Examples
    --------
    >>> parse_utc_offset("+05:30")
    datetime.timedelta(seconds=19800)
    >>> parse_utc_offset(-7) == -timedelta(hours=7)
    True
    """
    if isinstance(value, bool):
        raise UsageError(f"--utc-offset must be like +02:00 or -7, got {quote(value)}")
    if isinstance(value, (int, float)):
        hours = float(value)
    else:
        text = str(value).strip().upper().replace("UTC", "").replace("GMT", "")
        if text in ("", "Z"):
            return timedelta(0)
        m = re.fullmatch(r"([+-])(\d{1,2}):?(\d{2})", text)
        if m:
            sign = -1 if m.group(1) == "-" else 1
            hours = sign * (int(m.group(2)) + int(m.group(3)) / 60)
        else:
            try:
                hours = float(text)
            except ValueError:
                raise UsageError(f"--utc-offset must be like +02:00, -0700, UTC+2 or -7 (hours), "
                                 f"got {quote(value)}") from None
    if not (math.isfinite(hours) and -14.0 <= hours <= 14.0):
        raise UsageError(f"--utc-offset must be within ±14 h, got {quote(value)}")
    return timedelta(minutes=round(hours * 60))


def parse_time(text, *, utc_offset=None, what: str = "--time") -> datetime:
    """An aware datetime from ISO 8601 (or EXIF ``YYYY:MM:DD HH:MM:SS``) text.

    Parameters
    ----------
    text
        ``2024-06-21T15:30:00+02:00``, ``2024-06-21 13:30Z``, ``2016:01:01 23:07:27`` ...
    utc_offset
        Offset (anything :func:`parse_utc_offset` takes) for a time stamp
        without one; ignored when the text has its own.
    what
        Where the text came from, for messages.

    Returns
    -------
    datetime.datetime
        Time-zone aware.

    Raises
    ------
    UsageError
        Unparseable text, or no time zone and no ``utc_offset``.

    Examples
    --------
    >>> parse_time("2024-06-21T15:30+02:00").isoformat()
    '2024-06-21T15:30:00+02:00'
    >>> parse_time("2016:01:01 23:07:27", utc_offset="-08:00").isoformat()
    '2016-01-01T23:07:27-08:00'
    """
    raw = str(text).strip()
    m = _EXIF_DATE.match(raw)
    norm = f"{m.group(1)}-{m.group(2)}-{m.group(3)}{m.group(4) or ''}" if m else raw
    try:
        when = datetime.fromisoformat(norm)
    except ValueError:
        raise UsageError(f"{what}: cannot read the time {quote(raw)}; use ISO 8601 with a time zone, "
                         "e.g. 2024-06-21T15:30:00+02:00") from None
    if when.tzinfo is None:
        if utc_offset is None:
            raise UsageError(f"{what}: the time {quote(raw)} has no time zone, so the sun's position is "
                             "unknown by up to hours; add one (e.g. +02:00 or Z) or give "
                             "--utc-offset")
        when = when.replace(tzinfo=timezone(parse_utc_offset(utc_offset)))
    return when


def parse_location(text) -> tuple[float, float, float]:
    """``"LAT,LON[,ALT]"`` (or a 2/3-sequence) → (latitude [°], longitude [°], altitude [m]).

    Latitude north-positive in [-90, 90], longitude east-positive in [-180, 180],
    altitude above sea level (default 0).

    Raises
    ------
    UsageError
        Wrong count, non-numbers or out of range.

    Examples
    --------
    >>> parse_location("37.93,-122.58,716")
    (37.93, -122.58, 716.0)
    """
    if isinstance(text, str):
        parts = [p for p in re.split(r"[,\s]+", text.strip()) if p]
    elif isinstance(text, (list, tuple)):
        parts = list(text)
    else:
        raise UsageError(f"--location must be LAT,LON[,ALT], got {quote(text)}")
    try:
        values = [float(p) for p in parts]
    except (TypeError, ValueError):
        raise UsageError(f"--location must be numbers LAT,LON[,ALT] (degrees, metres), got {quote(text)}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--location must be LAT,LON[,ALT], got {quote(text)}")
    lat, lon = values[0], values[1]
    alt = values[2] if len(values) == 3 else 0.0
    if not -90.0 <= lat <= 90.0:
        raise UsageError(f"--location latitude must be in [-90, 90]°, got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise UsageError(f"--location longitude must be in [-180, 180]° (east positive), got {lon!r}")
    if not -500.0 <= alt <= 9000.0:
        raise UsageError(f"--location altitude must be in [-500, 9000] m, got {alt!r}")
    return lat, lon, alt


@dataclass(frozen=True)
class CaptureTimePlace:
    """When and where a photograph was taken, as its metadata state it.

    Parameters
    ----------
    time_text
        Capture time as the file writes it [text], e.g. EXIF
        ``"2016:01:01 23:07:27"``, or None.
    utc_offset
        Local time minus UTC of ``time_text``: EXIF ``OffsetTimeOriginal``
        text (``"-08:00"``), or hours [h] from an OpenEXR ``utcOffset``, or
        None when the file does not say.
    latitude_deg, longitude_deg
        Position [°], north and east positive, or None.
    altitude_m
        Altitude [m] above sea level (negative below), or None when not
        recorded.
    """

    time_text: str | None = None
    utc_offset: str | float | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    altitude_m: float | None = None

    @property
    def place(self) -> tuple[float, float, float] | None:
        """(latitude [°], longitude [°], altitude [m]), a missing altitude as 0; None without a position."""
        if self.latitude_deg is None or self.longitude_deg is None:
            return None
        alt = float(self.altitude_m) if self.altitude_m is not None else 0.0
        return float(self.latitude_deg), float(self.longitude_deg), alt

    @property
    def iso_time(self) -> str | None:
        """``time_text`` as ISO 8601 ``YYYY-MM-DDTHH:MM:SS``, with ``±HH:MM`` where the offset is known.

        None when there is no time or it is not a date (a camera with an
        unset clock writes ``0000:00:00 00:00:00``).  Unlike
        :func:`parse_time` this never raises: it is for tables, not for the
        sun's position.
        """
        m = _CAPTURE_TIME.match(str(self.time_text)) if self.time_text else None
        if not m or m.group(1) == "0000":
            return None
        iso = "{}-{}-{}T{}:{}:{}".format(*m.groups())
        offset = self.utc_offset
        if isinstance(offset, (int, float)) and math.isfinite(offset):
            minutes = round(offset * 60)
            offset = f"{'-' if minutes < 0 else '+'}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"
        if isinstance(offset, str) and _OFFSET_TEXT.match(offset.strip()):
            iso += offset.strip()
        return iso

    def gps(self) -> dict[str, float]:
        """``latitude_deg``, ``longitude_deg`` [°] and, when recorded, ``altitude_m`` [m]; empty without a position."""
        if self.place is None:
            return {}
        out = {"latitude_deg": self.latitude_deg, "longitude_deg": self.longitude_deg}
        # An unreadable altitude (a 0/0 rational) is left out, not written as NaN.
        if self.altitude_m is not None and math.isfinite(self.altitude_m):
            out["altitude_m"] = self.altitude_m
        return out


_CAPTURE_TIME = re.compile(r"^\s*(\d{4})[:\-](\d{2})[:\-](\d{2})[ T](\d{2}):(\d{2}):(\d{2})")
_OFFSET_TEXT = re.compile(r"^[+-]\d{2}:\d{2}$")


def capture_time_place(metadata: dict, *, header: bool = True) -> CaptureTimePlace:
    """The one reading of an image's capture time and place from its metadata.

    Parameters
    ----------
    metadata
        :attr:`sunshade.io.decode.Image.metadata`, or
        :func:`sunshade.io.decode.read_capture_metadata` of the file.
    header
        Fall back to the OpenEXR header's ``utcOffset``, ``latitude``,
        ``longitude`` and ``altitude`` where the EXIF fields are absent [bool]
        (the sun's position does); False: EXIF alone (the batch table's
        ``time`` and ``gps`` columns, which have always reported EXIF only).

    Returns
    -------
    CaptureTimePlace
    """
    md = metadata or {}
    offset = md.get("offset_time_original")
    if offset is None and header and md.get("exr_utcOffset") is not None:
        # OpenEXR: UTC = local + utcOffset, so local - UTC = -utcOffset.
        offset = -float(md["exr_utcOffset"]) / 3600.0

    def either(gps_key, exr_key):
        return md.get(gps_key, md.get(exr_key) if header else None)

    return CaptureTimePlace(md.get("datetime_original"), offset,
                            either("gps_latitude_deg", "exr_latitude"),
                            either("gps_longitude_deg", "exr_longitude"),
                            either("gps_altitude_m", "exr_altitude"))


def time_place_from_metadata(metadata: dict, *, utc_offset=None):
    """Capture time and place from an image's metadata (EXIF or OpenEXR header).

    Parameters
    ----------
    metadata
        :attr:`sunshade.io.decode.Image.metadata`.
    utc_offset
        Offset for a time stamp without one (``--utc-offset``).

    Returns
    -------
    tuple
        ``(time_text_or_None, time_offset_or_None, (lat, lon, alt) or None)``:
        the time is returned unparsed with the offset the file states, so the
        caller decides whether a missing zone is an error; see
        :func:`capture_time_place`.
    """
    capture = capture_time_place(metadata)
    return capture.time_text, capture.utc_offset, capture.place


@dataclass(frozen=True)
class SunRequest:
    """What a run says about where the sun is, built once from the settings by the entry point.

    Attributes
    ----------
    sun_zenith_deg
        The given (or default) solar zenith [°].
    sun_azimuth_deg
        The given solar azimuth [°] clockwise from north, or None.
    time
        Capture time as given [ISO 8601 text], or None.
    utc_offset
        Offset for a time stamp without one [text or hours], or None.
    location
        ``"LAT,LON[,ALT]"`` as given [text], or None.
    given
        (field, ``"flag"`` | ``"config"``) for the settings that were given
        (:attr:`sunshade.app.config.Settings.provenance`); others are defaults.
    """

    sun_zenith_deg: float = 0.0
    sun_azimuth_deg: float | None = None
    time: str | None = None
    utc_offset: str | None = None
    location: str | None = None
    given: tuple[tuple[str, str], ...] = ()

    def source(self, name: str) -> str | None:
        """``"flag"`` / ``"config"`` where the field ``name`` has a value that was given, else None."""
        return dict(self.given).get(name) if getattr(self, name) is not None else None


def resolve_sun_position(request: SunRequest, metadata: dict | None = None, *, path=None) -> SunPosition:
    """The sun's position for a run: flags, then config, then the file, then the zenith.

    Parameters
    ----------
    request
        The zenith, azimuth, time, offset and place the run was given, and where
        each came from.
    metadata
        The lit image's metadata, or None.
    path
        The image, for messages.

    Returns
    -------
    SunPosition

    Raises
    ------
    PhysicsError
        The time and place put the sun at or below the horizon.
    UsageError
        A ``--time`` without a time zone and no ``--utc-offset``; only one of
        time and place given and the other not in the file.
    MetadataError
        The file's EXIF time has no time zone and no ``--utc-offset`` is given;
        or pvlib is needed and not installed.
    """
    src = request.source
    if src("sun_zenith_deg") == "flag":
        return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "flag")
    f_time, f_offset, f_place = time_place_from_metadata(metadata or {})
    tp = (src("time"), src("location"))
    if "flag" in tp or (src("sun_zenith_deg") != "config" and "config" in tp):
        time_text = request.time if tp[0] else f_time
        place = parse_location(request.location) if tp[1] else f_place
        if time_text is None or place is None:
            missing = "--time" if time_text is None else "--location"
            raise UsageError(f"{missing} is needed too: the sun's position needs both the time and "
                             "the place, and the file does not have it")
        offset = request.utc_offset
        if not tp[0] and offset is None:
            offset = f_offset
        when = parse_time(time_text, utc_offset=offset,
                          what="--time" if tp[0] else f"{path or 'image'} EXIF")
        source = ("exif" if None in tp else "time+location" if "flag" in tp else "config")
        return _computed(when, place, source, path)
    if src("sun_zenith_deg") == "config":
        return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "config")
    if f_time is not None and f_place is not None:
        offset = f_offset if f_offset is not None else request.utc_offset
        if offset is None:
            _below_for_every_plausible_zone(f_time, f_place, path)
            # The file lacks what the computation needs: metadata missing (exit 4),
            # as opposed to a --time flag given without a zone (a usage error).
            raise MetadataError(
                f"{path or 'the image'}: EXIF DateTimeOriginal {quote(f_time)} has no time zone "
                f"(no OffsetTimeOriginal), so the sun's position from its GPS "
                f"({f_place[0]:.4f}, {f_place[1]:.4f}) is unknown by hours; give --utc-offset "
                f"(the longitude suggests about {round(f_place[1] / 15):+d} h) or --sun-zenith")
        when = parse_time(f_time, utc_offset=offset, what=f"{path or 'image'} EXIF")
        return _computed(when, f_place, "exif", path)
    return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "default")


def _below_for_every_plausible_zone(time_text, place, path, *, zone_spread_h=3):
    """PhysicsError if a zone-less time puts the sun below the horizon in every plausible zone.

    Civil time zones lie within a few hours of the longitude's nominal one
    (lon/15 h; daylight saving and political zones add up to about 3 h), so
    when the sun is down for all of them the clock, not the zone, is wrong —
    which the user needs to hear rather than a request for --utc-offset.
    """
    lat, lon, alt = place
    nominal = round(lon / 15.0)
    offsets = range(nominal - zone_spread_h, nominal + zone_spread_h + 1)
    naive = parse_time(time_text, utc_offset=0, what="EXIF").replace(tzinfo=None)
    with pvlib_required():
        elev = apparent_elevation_deg([(naive - timedelta(hours=h)).replace(tzinfo=timezone.utc)
                                       for h in offsets], lat, lon, alt)
    if (elev <= 0).all():
        raise PhysicsError(
            f"{path or 'the image'}: the sun is below the horizon at EXIF DateTimeOriginal "
            f"{quote(time_text)} at GPS ({lat:.4f}°, {lon:.4f}°, {alt:.0f} m) for every time zone from "
            f"UTC{offsets[0]:+d} to UTC{offsets[-1]:+d} (elevation {elev.min():.1f}° to "
            f"{elev.max():.1f}°): the camera's clock is wrong; give --sun-zenith, or --time with "
            "the real capture time")


def _computed(when, place, source, path) -> SunPosition:
    lat, lon, alt = place
    with pvlib_required():
        pos = solar_position(when, lat, lon, alt)
        distance_au = earth_sun_distance_au(when)
    zen = pos["apparent_zenith_deg"]
    if not zen < 90.0:
        where = f"{path}: " if path and source == "exif" else ""
        raise PhysicsError(
            f"{where}the sun is below the horizon at {when.isoformat()} at "
            f"({lat:.4f}°, {lon:.4f}°, {alt:.0f} m) from {source}: apparent zenith {zen:.2f}° "
            f"(elevation {pos['apparent_elevation_deg']:.2f}°), so there is no direct sun and "
            "the zenith correction 1/cos would be negative; check the camera's clock and time "
            "zone, or give --sun-zenith")
    return SunPosition(zen, pos["azimuth_deg"], source, when.isoformat(), lat, lon, alt,
                       pos["zenith_deg"], distance_au)


_EXIF_DATE = re.compile(r"^(\d{4}):(\d{2}):(\d{2})([ T].*)?$")


@dataclass(frozen=True)
class SunPosition:
    """Where the sun was, and where that answer came from.

    Attributes
    ----------
    zenith_deg
        Apparent solar zenith [°] (refraction-corrected when computed).
    azimuth_deg
        Solar azimuth [°] clockwise from north, or None when only a zenith was given.
    source
        ``"flag"``, ``"time+location"``, ``"config"``, ``"exif"`` or ``"default"``.
    time
        ISO 8601 time with its UTC offset, or None.
    latitude_deg, longitude_deg, altitude_m
        Place [°, °, m] or None.
    true_zenith_deg
        Geometric zenith without refraction [°], or None.
    earth_sun_distance_au
        Earth–Sun distance at ``time`` [AU], or None.
    """

    zenith_deg: float
    azimuth_deg: float | None
    source: str
    time: str | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    altitude_m: float | None = None
    true_zenith_deg: float | None = None
    earth_sun_distance_au: float | None = None

    @property
    def has_time_and_place(self) -> bool:
        return self.time is not None and self.latitude_deg is not None

    def as_dict(self) -> dict:
        return asdict(self)
