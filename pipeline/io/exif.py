"""EXIF and DNG tags: reading them (:func:`read_metadata`) and the one parser of
the capture metadata in them (:func:`capture_metadata`: make, model, capture
time and its UTC offset, GPS position) that decoding and the batch table share.
"""

from __future__ import annotations

import math
import re
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any

from sunshade.io.tifftags import read_tags

__all__ = [
    "read_metadata",
    "tag_numbers",
    "as_float",
    "capture_metadata",
    "lens_metadata",
]


def as_float(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError, ZeroDivisionError):
        return math.nan


def read_metadata(path: str | Path) -> dict[str, Any]:
    """EXIF and DNG tags, a flat ``{tag name: values}`` dict with exifread's names and values.

    A classic TIFF (DNG, TIFF, TIFF-based RAW) is read by
    :func:`sunshade.io.tifftags.read_tags`, which returns only the keys in
    :data:`sunshade.io.tifftags.KEYS` (the ones sunshade reads), equal to what
    exifread gives for them, without importing exifread (~10 ms saved).  Anything
    else, or a file that reader gives up on (damaged, unmodelled layout), goes
    through exifread, all of whose tags come back; callers read only ``KEYS``.

    Unreadable metadata is not an error here (the decoder decides whether the
    file is usable); an empty dict comes back instead.
    """
    fast = read_tags(path)
    if fast is not None:
        return fast
    import logging

    import exifread

    # exifread logs every odd tag at WARNING; a user's run should not show them.
    logging.getLogger("exifread").setLevel(logging.ERROR)
    try:
        with open(path, "rb") as fh:
            tags = exifread.process_file(fh, details=False, strict=False)
    except Exception:  # exifread raises bare exceptions on damaged headers
        return {}
    out = {}
    for key, tag in tags.items():
        values = getattr(tag, "values", None)
        out[key] = values if values is not None else str(tag)
    return out


def tag_numbers(tags: dict, key: str) -> list[float] | None:
    values = tags.get(key)
    if values is None or isinstance(values, (str, bytes)):
        return None
    try:
        return [as_float(v) for v in values]
    except TypeError:
        return None


def capture_metadata(tags: dict) -> dict[str, Any]:
    """Make, model, capture time and GPS position from exifread-style tags.

    Parameters
    ----------
    tags
        ``{exifread tag name: values}`` [as stored], from :func:`read_metadata`
        (or OpenImageIO attributes under those names).

    Returns
    -------
    dict
        The keys present of ``make``, ``model`` [text], ``datetime_original``
        (EXIF ``YYYY:MM:DD HH:MM:SS`` as written) and ``offset_time_original``
        (``±HH:MM``) [text], ``gps_latitude_deg`` and ``gps_longitude_deg``
        [°, north and east positive], ``gps_altitude_m`` [m, negative below sea
        level when ``GPSAltitudeRef`` is 1] and ``gps_altitude_below_sea_level``
        [bool].  :func:`sunshade.app.sunpos.capture_time_place` turns them into
        a time and a place.  From the GPS receiver's clock (UTC, independent of
        the camera's): ``gps_time_utc`` (ISO 8601 ``YYYY-MM-DDTHH:MM:SS+00:00``,
        from GPSDateStamp and GPSTimeStamp) and ``gps_time_of_day_s`` [s after
        UTC midnight] (GPSTimeStamp alone; some receivers write no date).
        Unset stamps (``0000:00:00``, out-of-range fields) are left out.
    """
    def text(key):
        v = tags.get(key)
        if v is None:
            return None
        s = v if isinstance(v, str) else (v.decode("ascii", "replace") if isinstance(v, bytes) else
                                          " ".join(str(x) for x in v) if isinstance(v, list) else str(v))
        s = s.strip().strip("\x00").strip()
        return s or None

    meta: dict[str, Any] = {}
    meta["make"] = text("Image Make")
    meta["model"] = text("Image Model") or text("Image Tag 0xC614")
    meta["datetime_original"] = text("EXIF DateTimeOriginal") or text("Image DateTimeOriginal") \
        or text("Image DateTime")
    meta["offset_time_original"] = text("EXIF OffsetTimeOriginal") or text("EXIF OffsetTime")
    lat = _gps_degrees(tags, "GPS GPSLatitude", "GPS GPSLatitudeRef", "S")
    lon = _gps_degrees(tags, "GPS GPSLongitude", "GPS GPSLongitudeRef", "W")
    if lat is not None and lon is not None:
        meta["gps_latitude_deg"] = lat
        meta["gps_longitude_deg"] = lon
        alt = tag_numbers(tags, "GPS GPSAltitude")
        if alt:
            ref = tag_numbers(tags, "GPS GPSAltitudeRef")
            below = bool(ref and ref[0] == 1)
            meta["gps_altitude_m"] = -alt[0] if below else alt[0]
            meta["gps_altitude_below_sea_level"] = below
    meta.update(_gps_time(tags, text("GPS GPSDate")))
    return {k: v for k, v in meta.items() if v is not None}


def _gps_time(tags, date_text) -> dict[str, Any]:
    """``gps_time_of_day_s`` and ``gps_time_utc`` from GPSTimeStamp (h, m, s) and GPSDateStamp."""
    hms = tag_numbers(tags, "GPS GPSTimeStamp")
    if not hms or len(hms) < 3 or not all(math.isfinite(v) for v in hms[:3]):
        return {}
    h, m, sec = hms[:3]
    if not (h == int(h) and m == int(m) and 0 <= h < 24 and 0 <= m < 60 and 0 <= sec < 61):
        return {}
    out: dict[str, Any] = {"gps_time_of_day_s": 3600 * h + 60 * m + sec}
    try:
        # "YYYY:MM:DD" as Exif says; some receivers write dashes.
        y, mo, d = (int(x) for x in re.split(r"[:\-]", str(date_text or "").strip()))
        day = datetime(y, mo, d, tzinfo=timezone.utc)
    except ValueError:  # no date, or the unset 0000:00:00 of a receiver without a fix
        return out
    out["gps_time_utc"] = (day + timedelta(seconds=out["gps_time_of_day_s"])).isoformat()
    return out


def _gps_degrees(tags, key, ref_key, negative) -> float | None:
    v = tag_numbers(tags, key)
    if not v or len(v) < 3 or not all(math.isfinite(x) for x in v[:3]):
        return None
    deg = v[0] + v[1] / 60 + v[2] / 3600
    ref = tags.get(ref_key)
    ref = ref if isinstance(ref, str) else (ref[0] if isinstance(ref, list) and ref else "")
    return -deg if str(ref).upper().startswith(negative) else deg


def lens_metadata(tags: dict) -> dict[str, Any]:
    """The lens and focus of a capture, for a lens-profile lookup.

    Parameters
    ----------
    tags
        ``{exifread tag name: values}`` [as stored], from :func:`read_metadata`
        (or OpenImageIO attributes under those names).

    Returns
    -------
    dict
        The keys present of ``lens_make``, ``lens_model`` [text],
        ``focal_length_mm`` [mm] and ``subject_distance_m`` [m] (EXIF
        SubjectDistance, when finite and positive).
    """
    out: dict[str, Any] = {}
    for key, name in (("EXIF LensMake", "lens_make"), ("EXIF LensModel", "lens_model")):
        v = tags.get(key)
        if isinstance(v, bytes):
            v = v.decode("ascii", "replace")
        if isinstance(v, str) and v.strip().strip("\x00").strip():
            out[name] = v.strip().strip("\x00").strip()
    for key, name in (("EXIF FocalLength", "focal_length_mm"), ("Image FocalLength", "focal_length_mm"),
                      ("EXIF SubjectDistance", "subject_distance_m")):
        v = tag_numbers(tags, key)
        if v and math.isfinite(v[0]) and v[0] > 0 and name not in out:
            out[name] = float(v[0])
    return out
