"""sunshade.io.exif."""

from __future__ import annotations

import contextlib
import math
import re
from pathlib import Path
from typing import Any

from sunshade.io.tifftags import read_tags

__all__ = [
    "read_metadata",
    "tag_numbers",
    "capture_time",
    "as_float",
    "capture_metadata",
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
    return {k: v for k, v in meta.items() if v is not None}


def _gps_degrees(tags, key, ref_key, negative) -> float | None:
    v = tag_numbers(tags, key)
    if not v or len(v) < 3 or not all(math.isfinite(x) for x in v[:3]):
        return None
    deg = v[0] + v[1] / 60 + v[2] / 3600
    ref = tags.get(ref_key)
    ref = ref if isinstance(ref, str) else (ref[0] if isinstance(ref, list) and ref else "")
    return -deg if str(ref).upper().startswith(negative) else deg


def _exif_time(date: str | None, offset: str | None) -> str | None:
    if not date:
        return None
    m = re.match(r"^\s*(\d{4})[:\-](\d{2})[:\-](\d{2})[ T](\d{2}):(\d{2}):(\d{2})", str(date))
    if not m or m.group(1) == "0000":
        return None
    iso = "{}-{}-{}T{}:{}:{}".format(*m.groups())
    if offset and re.match(r"^[+-]\d{2}:\d{2}$", str(offset).strip()):
        iso += str(offset).strip()
    return iso


def capture_time(path) -> dict:
    """Capture time and place of an image from its metadata, for the time series.

    Parameters
    ----------
    path
        An image file.

    Returns
    -------
    dict
        ``time`` (ISO 8601, with the UTC offset where the file records one,
        or None) and, where the file has GPS, ``latitude_deg`` and
        ``longitude_deg`` [°, north/east positive] and ``altitude_m`` [m].
    """
    ext = Path(path).suffix.lower()
    date = offset = None
    out: dict[str, Any] = {}
    if ext in (".exr", ".hdr", ".pic", ".pfm"):
        with contextlib.suppress(Exception):
            import OpenImageIO as oiio

            inp = oiio.ImageInput.open(str(path))
            if inp:
                spec = inp.spec()
                date = spec.getattribute("Exif:DateTimeOriginal") or spec.getattribute("DateTime")
                offset = spec.getattribute("Exif:OffsetTimeOriginal")
                inp.close()
    else:
        tags = read_metadata(path)

        def text(key):
            v = tags.get(key)
            if v is None:
                return None
            if isinstance(v, list):
                v = "".join(chr(x) if isinstance(x, int) else str(x) for x in v)
            return str(v).strip().strip("\x00") or None

        date = text("EXIF DateTimeOriginal") or text("Image DateTimeOriginal") or text("Image DateTime")
        offset = text("EXIF OffsetTimeOriginal") or text("EXIF OffsetTime")

        def deg(key, ref_key, negative):
            v = tags.get(key)
            try:
                d, m_, s = (float(x) for x in v[:3])
            except (TypeError, ValueError, ZeroDivisionError, IndexError):
                return None
            ref = text(ref_key) or ""
            val = d + m_ / 60 + s / 3600
            return -val if ref.upper().startswith(negative) else val

        lat = deg("GPS GPSLatitude", "GPS GPSLatitudeRef", "S")
        lon = deg("GPS GPSLongitude", "GPS GPSLongitudeRef", "W")
        if lat is not None and lon is not None and math.isfinite(lat) and math.isfinite(lon):
            out["latitude_deg"], out["longitude_deg"] = lat, lon
            with contextlib.suppress(TypeError, ValueError, ZeroDivisionError, IndexError):
                out["altitude_m"] = float(tags.get("GPS GPSAltitude")[0])
    out["time"] = _exif_time(date, offset)
    return out
