"""Where the sun was for a run: the flags, the config, the photo's capture time and GPS, or the zenith.

The user's text (``--time``, ``--utc-offset``, ``--location``) is parsed
here, with messages that name the flag; the solar position itself is NREL's
SPA in :mod:`sunshade.physics.solar`.  :func:`resolve_sun_position` applies
the order of trust and names the source of the answer in
:class:`SunPosition` (``sun_position_source`` in the JSON).

The capture time of a photo (:func:`resolve_capture_time`), in order of
trust (docs/physics.md):

1. the GPS receiver's UTC stamps, GPSDateStamp + GPSTimeStamp (``"gps-utc"``);
2. DateTimeOriginal with OffsetTimeOriginal (``"exif+offset"``; an OpenEXR
   header's ``utcOffset``: ``"header+offset"``);
3. DateTimeOriginal with ``--utc-offset`` (``"exif+utc-offset"``);
4. DateTimeOriginal in the civil time zone of the GPS position, daylight
   saving included (``"exif+zone-from-gps (America/Los_Angeles)"``): the
   zone from tzfpy's offline boundaries, its rules from zoneinfo (the
   system's tz database, else the ``tzdata`` package).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, replace
from datetime import datetime, timedelta, timezone

from sunshade.errors import MetadataError, PhysicsError, UsageError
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
    "CLOCK_TOLERANCE_S",
    "zone_at",
    "CaptureTime",
    "resolve_capture_time",
    "SunRequest",
    "resolve_sun_position",
    "SunPosition",
    "source_is_the_file",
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
        raise UsageError(f"--utc-offset must be like +02:00 or -7, got {value!r}")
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
                                 f"got {value!r}") from None
    if not (math.isfinite(hours) and -14.0 <= hours <= 14.0):
        raise UsageError(f"--utc-offset must be within ±14 h, got {value!r}")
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
        raise UsageError(f"{what}: cannot read the time {raw!r}; use ISO 8601 with a time zone, "
                         "e.g. 2024-06-21T15:30:00+02:00") from None
    if when.tzinfo is None:
        if utc_offset is None:
            raise UsageError(f"{what}: the time {raw!r} has no time zone, so the sun's position is "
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
        raise UsageError(f"--location must be LAT,LON[,ALT], got {text!r}")
    try:
        values = [float(p) for p in parts]
    except (TypeError, ValueError):
        raise UsageError(f"--location must be numbers LAT,LON[,ALT] (degrees, metres), got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise UsageError(f"--location must be LAT,LON[,ALT], got {text!r}")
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
    gps_time_utc
        The GPS receiver's UTC date and time [ISO 8601 text] (GPSDateStamp +
        GPSTimeStamp), or None.
    gps_time_of_day_s
        GPSTimeStamp alone [s after UTC midnight], or None.
    offset_from
        Where ``utc_offset`` came from: ``"exif"`` (OffsetTimeOriginal) or
        ``"header"`` (an OpenEXR ``utcOffset``) [text].
    """

    time_text: str | None = None
    utc_offset: str | float | None = None
    latitude_deg: float | None = None
    longitude_deg: float | None = None
    altitude_m: float | None = None
    gps_time_utc: str | None = None
    gps_time_of_day_s: float | None = None
    offset_from: str = "exif"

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
    offset, offset_from = md.get("offset_time_original"), "exif"
    if offset is None and header and md.get("exr_utcOffset") is not None:
        # OpenEXR: UTC = local + utcOffset, so local - UTC = -utcOffset.
        offset, offset_from = -float(md["exr_utcOffset"]) / 3600.0, "header"

    def either(gps_key, exr_key):
        return md.get(gps_key, md.get(exr_key) if header else None)

    return CaptureTimePlace(md.get("datetime_original"), offset,
                            either("gps_latitude_deg", "exr_latitude"),
                            either("gps_longitude_deg", "exr_longitude"),
                            either("gps_altitude_m", "exr_altitude"),
                            md.get("gps_time_utc"), md.get("gps_time_of_day_s"), offset_from)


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


#: Largest disagreement between the camera's clock and the GPS time that passes
#: without a warning [s]: a minute moves the sun by 0.25° at most.
CLOCK_TOLERANCE_S = 60.0


def zone_at(latitude_deg: float, longitude_deg: float, *, path=None) -> str | None:
    """The IANA time zone in force at a place, from tzfpy's offline zone boundaries.

    Parameters
    ----------
    latitude_deg, longitude_deg
        Place [°], north and east positive.
    path
        The photo whose position it is, for messages [file path], or None.

    Returns
    -------
    str or None
        A canonical zone name (``"Europe/Madrid"``; ``"Etc/GMT+10"`` at sea,
        POSIX sign: UTC-10), or None where the data have none.

    Raises
    ------
    MetadataError
        tzfpy is not installed (a broken install: it is a dependency).

    Notes
    -----
    tzfpy's polygons are simplified to within about 100 m of the true border
    (timezone-boundary-builder data, ODbL); its first lookup builds the index
    (~0.5 s), later ones take microseconds.
    """
    try:
        import tzfpy
    except ImportError:
        where = f"{path}: " if path else ""
        raise MetadataError(f"{where}the time zone of the GPS position needs tzfpy, which a plain install "
                            "includes; reinstall sunshade (pip install -e .) or pip install tzfpy; "
                            "or give --utc-offset") from None
    return tzfpy.get_tz(float(longitude_deg), float(latitude_deg)) or None


@dataclass(frozen=True)
class CaptureTime:
    """When a photo was taken, resolved from its metadata, and from what.

    Attributes
    ----------
    when
        The capture time [time-zone aware datetime].
    source
        ``"gps-utc"``, ``"exif+offset"``, ``"header+offset"``,
        ``"exif+utc-offset"`` or ``"exif+zone-from-gps (ZONE)"`` [text]
        (:func:`resolve_capture_time`).
    zone
        The IANA zone name when the offset came from the GPS position, else None.
    warnings
        What the user must know: the camera's clock disagreeing with the GPS
        time, a local time that is ambiguous or missing at a DST change [text].
    """

    when: datetime
    source: str
    zone: str | None = None
    warnings: tuple[str, ...] = ()

    @property
    def from_zone_guess(self) -> bool:
        """True when the offset is the GPS position's zone rather than a stated one."""
        return self.zone is not None


def _naive_capture(text) -> datetime | None:
    """DateTimeOriginal as a naive datetime, or None when absent, unset or unreadable."""
    m = _CAPTURE_TIME.match(str(text)) if text else None
    if not m or m.group(1) == "0000":
        return None
    try:
        return datetime(*(int(g) for g in m.groups()))
    except ValueError:
        return None


def _local_in_zone(local: datetime, zone_name: str, what: str) -> tuple[datetime, list[str]]:
    """A naive local time in an IANA zone, with warnings where DST makes it ambiguous or missing."""
    from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

    try:
        zone = ZoneInfo(zone_name)
    except (ZoneInfoNotFoundError, ValueError):
        raise MetadataError(f"{what}: no rules for the time zone {zone_name!r} of the GPS position (the "
                            "tz database is missing: pip install tzdata); give --utc-offset") from None
    first, second = local.replace(tzinfo=zone, fold=0), local.replace(tzinfo=zone, fold=1)
    notes = []
    back = first.astimezone(timezone.utc).astimezone(zone).replace(tzinfo=None)
    if back != local:
        notes.append(f"{what}: the local time {local.isoformat()} does not exist in {zone_name} (the "
                     f"clocks went forward that night); read as UTC{_hm(first.utcoffset())}; give "
                     "--utc-offset if the camera said otherwise")
    elif first.utcoffset() != second.utcoffset():
        notes.append(f"{what}: the local time {local.isoformat()} happened twice in {zone_name} (the "
                     f"clocks went back that night); read as the first, UTC{_hm(first.utcoffset())}, "
                     f"not UTC{_hm(second.utcoffset())}; give --utc-offset for the other")
    return first, notes


def _hm(offset: timedelta) -> str:
    minutes = round(offset.total_seconds() / 60)
    return f"{'-' if minutes < 0 else '+'}{abs(minutes) // 60:02d}:{abs(minutes) % 60:02d}"


def _gps_when(capture: CaptureTimePlace, camera: datetime | None) -> tuple[datetime | None, str]:
    """The GPS UTC time: both stamps, or the time stamp with the date the camera's clock implies."""
    if capture.gps_time_utc:
        return datetime.fromisoformat(capture.gps_time_utc), "gps-utc"
    if capture.gps_time_of_day_s is None or camera is None:
        return None, ""
    # No GPSDateStamp: of the days around the camera's date, the one that puts the
    # GPS time nearest the camera's clock (its local time is within 14 h of UTC).
    midnight = datetime(camera.year, camera.month, camera.day, tzinfo=timezone.utc)
    guess = camera.replace(tzinfo=timezone.utc)
    days = [midnight + timedelta(days=d, seconds=capture.gps_time_of_day_s) for d in (-1, 0, 1)]
    return min(days, key=lambda t: abs(t - guess)), "gps-utc (date from the camera's clock)"


def _clock_check(gps: datetime, camera: datetime | None, offset_text: str | None, zone: str | None,
                 what: str) -> list[str]:
    """A warning when the camera's clock and the GPS time differ by more than :data:`CLOCK_TOLERANCE_S`."""
    if camera is None:
        return []
    if offset_text is not None:
        cam = camera.replace(tzinfo=timezone(parse_utc_offset(offset_text)))
        how = f"UTC{_hm(cam.utcoffset())}"
    elif zone is not None:
        cam, _ = _local_in_zone(camera, zone, what)
        how = f"{zone}, UTC{_hm(cam.utcoffset())}"
    else:
        # No zone for the camera's time: only a difference no whole zone explains
        # (zones are whole quarter hours) shows that the clock is off.
        diff = (camera.replace(tzinfo=timezone.utc) - gps).total_seconds()
        off = abs(diff - 900 * round(diff / 900))
        if off <= CLOCK_TOLERANCE_S:
            return []
        return [f"{what}: the camera's clock ({camera.isoformat()}, no zone) is {off / 60:.1f} min off "
                f"any time zone's reading of the GPS time {gps.isoformat()}: the GPS time is used"]
    diff = (cam - gps).total_seconds()
    if abs(diff) <= CLOCK_TOLERANCE_S:
        return []
    ahead = "ahead of" if diff > 0 else "behind"
    return [f"{what}: the camera's clock ({cam.isoformat()}, {how}) is {_span(abs(diff))} {ahead} the "
            f"GPS time {gps.isoformat()}: the GPS time is used"]


def _span(seconds: float) -> str:
    if seconds < 3600:
        return f"{seconds / 60:.1f} min"
    return f"{int(seconds // 3600)} h {seconds % 3600 / 60:.0f} min"


def resolve_capture_time(capture: CaptureTimePlace, *, utc_offset=None, path=None,
                         place_from: str = "gps") -> CaptureTime | None:
    """The capture time of a photo from its metadata, by the order of trust.

    1. GPSDateStamp + GPSTimeStamp, the GPS receiver's UTC (``"gps-utc"``);
    2. DateTimeOriginal with OffsetTimeOriginal (``"exif+offset"``, or an
       OpenEXR ``utcOffset``: ``"header+offset"``);
    3. DateTimeOriginal with ``utc_offset`` (``--utc-offset``: ``"exif+utc-offset"``);
    4. DateTimeOriginal in the civil zone of the GPS position, daylight saving
       included (``"exif+zone-from-gps (ZONE)"``).

    Parameters
    ----------
    capture
        :func:`capture_time_place` of the photo's metadata.
    utc_offset
        ``--utc-offset`` [text or hours] for a camera time without a zone, or None.
    path
        The photo, for messages.
    place_from
        What the place of ``capture`` is, for the source's name: ``"gps"``
        (the file's) or ``"location"`` (``--location``) [text].

    Returns
    -------
    CaptureTime or None
        None when the metadata have no usable time, or a camera time with
        neither a zone nor a GPS position.

    Raises
    ------
    MetadataError
        The zone lookup needs tzfpy or the tz database and they are missing.
    UsageError
        A DateTimeOriginal that cannot be read, when it is the only time.
    """
    what = f"{path or 'the image'}"
    camera = _naive_capture(capture.time_text)
    file_offset = capture.utc_offset
    offset_text = None if file_offset is None else (
        _hm(timedelta(hours=float(file_offset))) if isinstance(file_offset, (int, float)) else str(file_offset))
    gps, gps_source = _gps_when(capture, camera)
    place = capture.place
    if gps is not None:
        stated = offset_text if offset_text is not None else (
            None if utc_offset is None else str(utc_offset))
        zone = (zone_at(*place[:2], path=path)
                if stated is None and place is not None and camera is not None else None)
        return CaptureTime(gps, gps_source, None,
                           tuple(_clock_check(gps, camera, stated, zone, what)))
    if capture.time_text is None:
        return None
    if offset_text is not None:
        when = parse_time(capture.time_text, utc_offset=offset_text, what=f"{what} EXIF")
        return CaptureTime(when, f"{capture.offset_from}+offset")
    if utc_offset is not None:
        return CaptureTime(parse_time(capture.time_text, utc_offset=utc_offset, what=f"{what} EXIF"),
                           "exif+utc-offset")
    if place is None:
        return None
    local = parse_time(capture.time_text, utc_offset=0, what=f"{what} EXIF").replace(tzinfo=None)
    zone = zone_at(*place[:2], path=path)
    if zone is None:
        return None
    when, notes = _local_in_zone(local, zone, what)
    return CaptureTime(when, f"exif+zone-from-{place_from} ({zone})", zone, tuple(notes))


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
        ``source`` names where the answer came from: ``"flag"``, ``"config"``,
        ``"time+location"`` (both flags), ``"time+gps"`` (``--time`` with the
        file's position), a capture-time source of :func:`resolve_capture_time`
        (``"gps-utc"``, ``"exif+offset"``, ... with ``"+location"`` when the
        place is ``--location``), or ``"default"`` (the sun at the zenith, with
        a warning of what that does to Ω).

    Raises
    ------
    PhysicsError
        The time and place put the sun at or below the horizon.
    UsageError
        A ``--time`` without a time zone and no ``--utc-offset``; only one of
        time and place given and the other not in the file.
    MetadataError
        The file's time has no zone, no ``--utc-offset`` is given, and the zone
        of its position cannot be looked up (tzfpy or the tz database missing);
        or pvlib is needed and not installed.
    """
    src = request.source
    if src("sun_zenith_deg") == "flag":
        return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "flag")
    capture = capture_time_place(metadata or {})
    tp = (src("time"), src("location"))
    if "flag" in tp or (src("sun_zenith_deg") != "config" and "config" in tp):
        return _from_given(request, capture, tp, path)
    if src("sun_zenith_deg") == "config":
        return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "config")
    place = capture.place
    if place is not None:
        found = resolve_capture_time(capture, utc_offset=request.utc_offset, path=path)
        if found is not None:
            return _computed(found, place, found.source, path)
        if capture.time_text is not None:  # a zone-less time where no zone could be looked up
            raise MetadataError(
                f"{path or 'the image'}: EXIF DateTimeOriginal {capture.time_text!r} has no time zone "
                f"(no OffsetTimeOriginal) and the GPS position ({place[0]:.4f}, {place[1]:.4f}) has none "
                f"in the time-zone data; give --utc-offset (the longitude suggests about "
                f"{round(place[1] / 15):+d} h) or --sun-zenith")
    return SunPosition(float(request.sun_zenith_deg), request.sun_azimuth_deg, "default",
                       warnings=(_default_zenith_warning(capture),))


def _from_given(request: SunRequest, capture: CaptureTimePlace, tp, path) -> SunPosition:
    """The position from a given time and/or place, the rest from the file."""
    time_src, place_src = tp
    place = parse_location(request.location) if place_src else capture.place
    if time_src:
        when = parse_time(request.time, utc_offset=request.utc_offset, what="--time")
        source = ("time+gps" if not place_src else "config" if "flag" not in tp else "time+location")
        found = CaptureTime(when, source)
    else:
        if place_src:  # the zone of a zone-less camera time is the given place's
            capture = replace(capture, latitude_deg=place[0], longitude_deg=place[1], altitude_m=place[2])
        found = resolve_capture_time(capture, utc_offset=request.utc_offset, path=path,
                                     place_from="location" if place_src else "gps")
        if found is not None:
            found = replace(found, source=found.source + ("+location" if place_src else ""))
        elif capture.time_text is not None and place is not None:
            parse_time(capture.time_text, what=f"{path or 'image'} EXIF")  # raises: no time zone
    if found is None or place is None:
        missing = "--time" if found is None else "--location"
        raise UsageError(f"{missing} is needed too: the sun's position needs both the time and "
                         "the place, and the file does not have it")
    return _computed(found, place, found.source, path, from_file=not time_src)


def _default_zenith_warning(capture: CaptureTimePlace, typical_deg=(45.0, 60.0)) -> str:
    """What assuming the sun at the zenith does to Ω: Ω ∝ 1/cos θz, so it is cos θz too low."""
    has_time = bool(capture.time_text or capture.gps_time_utc)
    why = ("the file has a capture time but no GPS position" if has_time and capture.place is None
           else "the file has a GPS position but no capture time" if capture.place is not None
           else "the file has neither a capture time nor a GPS position")
    cos = [math.cos(math.radians(z)) for z in typical_deg]
    return (f"no sun position (no --sun-zenith, no --time/--location, and {why}): the sun is assumed at "
            f"the zenith (0°, cos = 1); Omega scales as 1/cos(zenith), so at a typical "
            f"{typical_deg[0]:g}° (cos {cos[0]:.3f}, overstated {100 * (1 / cos[0] - 1):.0f} %) Omega is "
            f"reported {100 * (1 - cos[0]):.0f} % low, at {typical_deg[1]:g}° {100 * (1 - cos[1]):.0f} % "
            "low; give --sun-zenith, or --time and --location")


def _below_for_every_plausible_zone(time_text, place, path, *, zone_spread_h=3, zone=None):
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
        at = f" (the zone there is {zone})" if zone else ""
        raise PhysicsError(
            f"{path or 'the image'}: the sun is below the horizon at EXIF DateTimeOriginal "
            f"{time_text!r} at GPS ({lat:.4f}°, {lon:.4f}°, {alt:.0f} m){at}, and for every time zone "
            f"from UTC{offsets[0]:+d} to UTC{offsets[-1]:+d} (elevation {elev.min():.1f}° to "
            f"{elev.max():.1f}°): the camera's clock is wrong; give --sun-zenith, or --time with "
            "the real capture time")


def _computed(found: CaptureTime, place, source, path, *, from_file: bool = True) -> SunPosition:
    lat, lon, alt = place
    when = found.when
    with pvlib_required():
        pos = solar_position(when, lat, lon, alt)
        distance_au = earth_sun_distance_au(when)
    zen = pos["apparent_zenith_deg"]
    if not zen < 90.0:
        if from_file and found.from_zone_guess:
            _below_for_every_plausible_zone(when.strftime("%Y:%m:%d %H:%M:%S"), place, path, zone=found.zone)
        where = f"{path}: " if path and from_file else ""
        raise PhysicsError(
            f"{where}the sun is below the horizon at {when.isoformat()} at "
            f"({lat:.4f}°, {lon:.4f}°, {alt:.0f} m) from {source}: apparent zenith {zen:.2f}° "
            f"(elevation {pos['apparent_elevation_deg']:.2f}°), so there is no direct sun and "
            "the zenith correction 1/cos would be negative; check the camera's clock and time "
            "zone, or give --sun-zenith")
    return SunPosition(zen, pos["azimuth_deg"], source, when.isoformat(), lat, lon, alt,
                       pos["zenith_deg"], distance_au, found.zone, found.warnings)


_EXIF_DATE = re.compile(r"^(\d{4}):(\d{2}):(\d{2})([ T].*)?$")


#: ``sun_position_source`` values where the time came from the run, not the photo.
_GIVEN_SOURCES = frozenset({"flag", "config", "default", "time+location", "time+gps"})


def source_is_the_file(source) -> bool:
    """True when a ``sun_position_source`` [text] names the photo's own capture time (``"gps-utc"``,
    ``"exif+offset"``, ``"header+offset"``, ...), not a flag, the config or the default."""
    return isinstance(source, str) and source not in _GIVEN_SOURCES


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
        Where the position came from (``sun_position_source``): ``"flag"``,
        ``"config"``, ``"time+location"``, ``"time+gps"``, a capture-time source
        of :func:`resolve_capture_time` (``"gps-utc"``, ``"exif+offset"``,
        ``"header+offset"``, ``"exif+utc-offset"``, ``"exif+zone-from-gps
        (ZONE)"``, with ``"+location"`` when the place is ``--location``) or
        ``"default"`` [text].
    time
        ISO 8601 time with its UTC offset, or None.
    latitude_deg, longitude_deg, altitude_m
        Place [°, °, m] or None.
    true_zenith_deg
        Geometric zenith without refraction [°], or None.
    earth_sun_distance_au
        Earth–Sun distance at ``time`` [AU], or None.
    time_zone
        The IANA zone of the place when it gave the time's UTC offset, or None.
    warnings
        What the user must know about this position [text] (a camera clock
        that disagrees with the GPS, the sun assumed at the zenith, ...); not
        part of :meth:`as_dict` (the run's warnings carry them).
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
    time_zone: str | None = None
    warnings: tuple[str, ...] = ()

    @property
    def has_time_and_place(self) -> bool:
        return self.time is not None and self.latitude_deg is not None

    @property
    def from_file(self) -> bool:
        """True when the photo's own time (and maybe place) gave the position."""
        return source_is_the_file(self.source)

    def as_dict(self) -> dict:
        out = asdict(self)
        del out["warnings"]
        return out
