"""Writers for the synthetic images: DNG, OpenEXR, TIFF, JPEG, PNG masks, JSON.

Every writer is atomic (:func:`sunshade.io.atomic.atomic_path`, the one the
commands use): it writes a temporary file in the destination folder and
:func:`os.replace` s it over the target, so a reader never sees half a file
and an interrupted run leaves no truncated output.  A folder that cannot be
written raises the ``OSError`` itself (``usage_error=False``), which
``sunshade synth`` reports with the OUTDIR it was given.

The DNG is the layout of the GoPro sample (the CFA mosaic in IFD0,
uncompressed, one strip) with the tags LibRaw needs to decode it and the
exposure tags in IFD0, which TIFF/EP and DNG allow; rawpy, exifread and
tifffile read it back (see the tests).

References
----------
.. [1] Adobe, Digital Negative (DNG) Specification 1.4.0.0 (2012).
.. [2] CIPA DC-008-2019, Exif 2.32 (tag numbers and the GPS IFD).
.. [3] IEC 61966-2-1:1999, sRGB (the display encoding of the JPEG).
"""

from __future__ import annotations

import json
import os
import struct
from fractions import Fraction
from pathlib import Path

import numpy as np

from sunshade.io.atomic import atomic_path
from sunshade.synthetic.scene import xy_to_XYZ

__all__ = [
    "write_dng",
    "gain_map_opcodes",
    "write_linear_dng",
    "exposure_attributes",
    "write_exr",
    "write_tiff",
    "write_jpeg",
    "write_mask_png",
    "write_npy",
    "write_json",
    "exif_datetime",
    "oiio_write",
]


_SOFTWARE = "sunshade synthetic"


def _rational(value, max_den=1_000_000) -> tuple[int, int]:
    f = Fraction(float(value)).limit_denominator(max_den)
    return f.numerator, f.denominator


def _exposure_time_rational(t: float) -> tuple[int, int]:
    # Cameras write 1/500 as 1/500, not 2/1000; keep short times as 1/n when exact.
    if t < 1:
        inv = 1.0 / t
        if abs(inv - round(inv)) < 1e-9 * inv:
            return 1, int(round(inv))
    return _rational(t, 100_000)


def _srational_flat(matrix, den=10000) -> list[int]:
    out = []
    for v in np.asarray(matrix, dtype=np.float64).ravel():
        out += [int(round(v * den)), den]
    return out


def _rational_flat(values, den=1_000_000) -> list[int]:
    out = []
    for v in np.atleast_1d(np.asarray(values, dtype=np.float64)):
        out += [int(round(v * den)), den]
    return out


def exif_datetime(dt: str) -> str:
    """Accept ISO 8601 or Exif ``YYYY:MM:DD HH:MM:SS``; return the Exif form."""
    s = str(dt).strip().replace("T", " ")
    if len(s) >= 19 and s[4] == "-" and s[7] == "-":
        s = s[:4] + ":" + s[5:7] + ":" + s[8:10] + s[10:19]
    s = s[:19]
    if len(s) != 19 or s[4] != ":" or s[7] != ":" or s[13] != ":" or s[16] != ":":
        raise ValueError(f"datetime_original must be 'YYYY-MM-DD HH:MM:SS', got {dt!r}")
    return s


def _build_ifd(entries, offset: int) -> bytes:
    """A little-endian IFD to be placed at file ``offset``; large values follow the entries.

    ``entries`` are ``(tag, type, count, payload_bytes)``, any order.
    """
    entries = sorted(entries, key=lambda e: e[0])
    n = len(entries)
    data_offset = offset + 2 + 12 * n + 4
    head = struct.pack("<H", n)
    extra = b""
    for tag, typ, count, payload in entries:
        if len(payload) <= 4:
            head += struct.pack("<HHI", tag, typ, count) + payload.ljust(4, b"\0")
        else:
            head += struct.pack("<HHII", tag, typ, count, data_offset + len(extra))
            extra += payload
            if len(extra) % 2:
                extra += b"\0"
    return head + struct.pack("<I", 0) + extra


def _ascii(text: str):
    b = text.encode("ascii") + b"\0"
    return 2, len(b), b


def _gps_entries(gps: dict):
    lat = float(gps["latitude"])
    lon = float(gps["longitude"])
    alt = float(gps.get("altitude", 0.0))
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ValueError(f"gps latitude/longitude out of range: {gps!r}")

    def dms(v):
        v = abs(v)
        d = int(v)
        m = int((v - d) * 60)
        s = (v - d - m / 60.0) * 3600.0
        return struct.pack("<6I", d, 1, m, 1, int(round(s * 10000)), 10000)

    entries = [
        (0, 1, 4, bytes([2, 3, 0, 0])),
        (1, *_ascii("N" if lat >= 0 else "S")),
        (2, 5, 3, dms(lat)),
        (3, *_ascii("E" if lon >= 0 else "W")),
        (4, 5, 3, dms(lon)),
        (5, 1, 1, bytes([0 if alt >= 0 else 1])),
        (6, 5, 1, struct.pack("<2I", *_rational(abs(alt), 1000))),
    ]
    if gps.get("utc") is not None:
        entries += _gps_time_entries(gps["utc"])
    return entries


def _gps_time_entries(utc) -> list:
    """GPSTimeStamp (7: hour, minute, second as RATIONAL) and GPSDateStamp (29: ``YYYY:MM:DD``), UTC.

    ``utc`` is ``"YYYY-MM-DD HH:MM:SS[.fff]"`` (or with ``T``, ``Z`` or
    ``+00:00``) in UTC; a stamp with another offset is converted.
    """
    from datetime import datetime, timezone

    when = datetime.fromisoformat(str(utc).strip().replace("Z", "+00:00"))
    when = when.replace(tzinfo=timezone.utc) if when.tzinfo is None else when.astimezone(timezone.utc)
    micro = when.second * 1_000_000 + when.microsecond
    sec = (micro, 1_000_000) if when.microsecond else (when.second, 1)
    return [(7, 5, 3, struct.pack("<6I", when.hour, 1, when.minute, 1, *sec)),
            (29, *_ascii(when.strftime("%Y:%m:%d")))]


def _exif_entries(exposure, dt: str, offset_time: str | None):
    entries = [
        (33434, 5, 1, struct.pack("<2I", *_exposure_time_rational(exposure.exposure_time_s))),
        (33437, 5, 1, struct.pack("<2I", *_rational(exposure.f_number, 1000))),
        (34855, 3, 1, struct.pack("<H", int(round(min(exposure.iso, 65535))))),
        (36864, 7, 4, b"0232"),
        (36867, *_ascii(dt)),
    ]
    if offset_time is not None:
        entries.append((36881, *_ascii(offset_time)))
    return entries


#: Private tag codes that stand in for the pointer tags tifffile will not write.
_PLACEHOLDER = {34665: 65000, 34853: 65001}


def _append_sub_ifds(path, sub_ifds: dict) -> None:
    """Append IFDs to a little-endian classic TIFF and point IFD0's placeholders at them."""
    with open(path, "r+b") as fh:
        head = fh.read(8)
        if head[:4] != b"II*\0":
            raise OSError(f"{path}: expected a little-endian classic TIFF from tifffile")
        ifd0 = struct.unpack("<I", head[4:8])[0]
        fh.seek(ifd0)
        n = struct.unpack("<H", fh.read(2))[0]
        entries = [bytearray(fh.read(12)) for _ in range(n)]
        codes = {struct.unpack("<H", e[:2])[0]: e for e in entries}
        for code, sub in sub_ifds.items():
            end = fh.seek(0, os.SEEK_END)
            pad = (-end) % 4
            fh.write(b"\0" * pad + _build_ifd(sub, end + pad))
            entry = codes[_PLACEHOLDER[code]]
            entry[0:2] = struct.pack("<H", code)
            entry[8:12] = struct.pack("<I", end + pad)
        # TIFF requires ascending tag order; the entries' values do not move.
        entries.sort(key=lambda e: struct.unpack("<H", e[:2])[0])
        fh.seek(ifd0 + 2)
        fh.write(b"".join(entries))


def gain_map_opcodes(maps) -> bytes:
    """An OpcodeList (big-endian, as the DNG specification stores every list) of GainMaps.

    Parameters
    ----------
    maps
        Iterable of dicts with ``gains`` ((points_v, points_h) or (v, h, planes)
        array [1]) and optional ``top``, ``left``, ``bottom``, ``right`` [px],
        ``plane``, ``planes``, ``row_pitch``, ``col_pitch``, ``spacing``
        ((v, h) [1], default ``1/(points-1)``), ``origin`` ((v, h) [1], default 0).
        The phone/GoPro layout is four maps with (top, left) = (0|1, 0|1)
        and pitch 2, one per CFA site.

    Returns
    -------
    bytes
        The tag's value (OpcodeList1/2/3).
    """
    out = b""
    n = 0
    for m in maps:
        g = np.asarray(m["gains"], dtype=np.float64)
        if g.ndim == 2:
            g = g[:, :, None]
        pv, ph, mp = g.shape
        sv, sh = m.get("spacing", (1.0 / max(pv - 1, 1), 1.0 / max(ph - 1, 1)))
        ov, oh = m.get("origin", (0.0, 0.0))
        params = struct.pack(">4i4I2I4dI", int(m.get("top", 0)), int(m.get("left", 0)), int(m.get("bottom", 0)),
                             int(m.get("right", 0)), int(m.get("plane", 0)), int(m.get("planes", 1)),
                             int(m.get("row_pitch", 1)), int(m.get("col_pitch", 1)), pv, ph, sv, sh, ov, oh, mp)
        params += g.astype(">f4").tobytes()
        out += struct.pack(">4I", 9, 0x01030000, 1, len(params)) + params
        n += 1
    return struct.pack(">I", n) + out


def write_dng(path, mosaic, camera, exposure, *, as_shot_neutral=None,
              datetime_original: str = "2024-06-21 12:00:00", offset_time: str | None = "+00:00",
              gps: dict | None = None, unique_camera_model: str | None = None, orientation: int = 1,
              opcode_lists: dict | None = None, tile: int | tuple[int, int] | None = None,
              rows_per_strip: int | None = None, compression: str | None = None,
              extra_tags: list | None = None) -> Path:
    """Write a Bayer DNG (uncompressed or lossless JPEG) that LibRaw/rawpy decodes.

    Parameters
    ----------
    path
        Destination ``.dng``.
    mosaic
        (H, W) uint16 CFA mosaic [DN], black level included.
    camera
        :class:`sunshade.synthetic.camera.CameraModel`: CFA, black/white levels and
        ``ColorMatrix1`` (XYZ -> camera, D65).
    exposure
        :class:`sunshade.image.exposure.Exposure`, written as ExposureTime (33434),
        FNumber (33437) and ISOSpeedRatings (34855) in IFD0.
    as_shot_neutral
        Camera-native neutral of the scene illuminant [1] (max 1), or None
        for D65's.
    datetime_original
        Capture time, ``YYYY-MM-DD HH:MM:SS`` (local time at ``offset_time``).
    offset_time
        UTC offset of ``datetime_original``, ``+HH:MM``, written as
        OffsetTimeOriginal; None writes no OffsetTimeOriginal (EXIF before 2.31,
        and many cameras since).
    gps
        Optional ``{"latitude": deg, "longitude": deg, "altitude": m}``
        (north/east positive), written as a GPS IFD; with ``"utc":
        "YYYY-MM-DD HH:MM:SS"`` also the GPSDateStamp and GPSTimeStamp of that
        UTC time (a GPS receiver's clock, independent of the camera's).
    unique_camera_model
        DNG ``UniqueCameraModel``; default ``"<make> <model> (sunshade synthetic)"``.
    orientation
        EXIF/TIFF Orientation [1–8] written in IFD0: how a viewer turns the mosaic.
    opcode_lists
        ``{1|2|3: bytes}`` OpcodeList1/2/3 (e.g. :func:`gain_map_opcodes`).
    tile
        Tile side, or (rows, columns) [px; multiples of 16], or None for strips.
    rows_per_strip
        Rows of each strip [px] (default: one strip); ignored with ``tile``.
    compression
        None (uncompressed) or "jpeg" (lossless JPEG, SOF3, as DNG compression 7).
    extra_tags
        More ``(code, dtype, count, value, True)`` tags for the raw IFD, in
        tifffile's ``extratags`` form, e.g. ActiveArea (50829),
        BlackLevelDeltaH/V (50715/50716) or a LinearizationTable (50712);
        a code given here replaces the writer's own.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import tifffile

    mosaic = np.ascontiguousarray(mosaic)
    if mosaic.ndim != 2 or mosaic.dtype != np.uint16:
        raise ValueError(f"mosaic must be a 2-D uint16 array, got {mosaic.dtype} {mosaic.shape}")
    if as_shot_neutral is None:
        as_shot_neutral = camera.neutral(xy_to_XYZ((0.31270, 0.32900)))
    dt = exif_datetime(datetime_original)
    black = camera.black_per_site
    per_site = len(set(black)) > 1
    if unique_camera_model is None:
        name = camera.model if camera.model.lower().startswith(camera.make.lower()) \
            else f"{camera.make} {camera.model}"
        unique_camera_model = f"{name} (sunshade synthetic)"
    ucm = unique_camera_model
    tags = [
        (271, "s", 0, camera.make, True),
        (272, "s", 0, camera.model, True),
        (274, "H", 1, int(orientation), True),
        (306, "s", 0, dt, True),
        (33421, "H", 2, (2, 2), True),
        (33422, "B", 4, bytes(camera.site_channels), True),
        (33434, "2I", 1, _exposure_time_rational(exposure.exposure_time_s), True),
        (33437, "2I", 1, _rational(exposure.f_number, 1000), True),
        (34855, "H", 1, int(round(min(exposure.iso, 65535))), True),
        (36867, "s", 0, dt, True),
        *([(36881, "s", 0, str(offset_time), True)] if offset_time is not None else []),
        (50706, "B", 4, bytes([1, 4, 0, 0]), True),
        (50707, "B", 4, bytes([1, 1, 0, 0]), True),
        (50708, "s", 0, ucm, True),
        (50710, "B", 3, bytes([0, 1, 2]), True),
        (50711, "H", 1, 1, True),
        (50713, "H", 2, (2, 2) if per_site else (1, 1), True),
        (50714, "I", 4 if per_site else 1, black if per_site else black[0], True),
        (50717, "I", 1, int(camera.white_level), True),
        (50721, "2i", 9, _srational_flat(camera.matrix), True),
        (50728, "2I", 3, _rational_flat(as_shot_neutral), True),
        (50778, "H", 1, 21, True),
    ]
    for number, tag in ((1, 51008), (2, 51009), (3, 51022)):
        if opcode_lists and number in opcode_lists:
            tags.append((tag, "B", len(opcode_lists[number]), bytes(opcode_lists[number]), True))
    # tifffile refuses to write the Exif/GPS pointer tags, so reserve them
    # under private placeholder codes, append the IFDs after the image and
    # patch IFD0 (LibRaw reads ISO only from the Exif IFD; exifread and
    # tifffile read the exposure from either place).
    sub_ifds = {34665: _exif_entries(exposure, dt, None if offset_time is None else str(offset_time))}
    if gps is not None:
        sub_ifds[34853] = _gps_entries(gps)
    for code in sub_ifds:
        tags.append((_PLACEHOLDER[code], "I", 1, 0, True))
    if extra_tags:
        given = {t[0] for t in extra_tags}
        tags = [t for t in tags if t[0] not in given] + list(extra_tags)
    tags.sort(key=lambda t: t[0])
    layout: dict = {"rowsperstrip": int(rows_per_strip or mosaic.shape[0])}
    if tile:
        layout = {"tile": (int(tile), int(tile)) if np.isscalar(tile) else tuple(int(v) for v in tile)}
    if compression == "jpeg":
        layout.update(compression="jpeg", compressionargs={"lossless": True, "bitspersample": 16})
    elif compression is not None:
        raise ValueError(f"compression must be None or 'jpeg', got {compression!r}")
    path = Path(path)
    with atomic_path(path, usage_error=False) as tmp:
        tifffile.imwrite(
            tmp, mosaic, photometric=tifffile.PHOTOMETRIC.CFA, subfiletype=0,
            software=_SOFTWARE, metadata=None, extratags=tags, bigtiff=False, **layout)
        _append_sub_ifds(tmp, sub_ifds)
    return path


def write_linear_dng(path, stored, camera, exposure, *, black=(0, 0, 0), white=(65535, 65535, 65535),
                     orientation: int = 1, compression: str | None = None, tile: int | None = None,
                     linearization_table=None, opcode_lists: dict | None = None,
                     as_shot_neutral=None) -> Path:
    """Write a LinearRaw DNG (PhotometricInterpretation 34892): camera RGB per pixel.

    Parameters
    ----------
    path
        Destination ``.dng``.
    stored
        (H, W, 3) uint16 stored values [DN], black included (before the
        LinearizationTable, if one is given).
    camera
        :class:`sunshade.synthetic.camera.CameraModel` (make, model, ColorMatrix1).
    exposure
        :class:`sunshade.image.exposure.Exposure`.
    black, white
        BlackLevel and WhiteLevel of each sample [DN].
    orientation
        EXIF/TIFF Orientation [1–8].
    compression
        None, ``"deflate"`` or ``"jpeg"`` (lossless, 16 bit; needs imagecodecs).
    tile
        Tile side [px] (a multiple of 16), or None for one strip.
    linearization_table
        Optional table of stored value → linear value [DN].
    opcode_lists
        ``{1|2|3: bytes}``.
    as_shot_neutral
        Camera-native neutral [1], default D65's.
    """
    import tifffile

    stored = np.ascontiguousarray(stored)
    if stored.ndim != 3 or stored.shape[2] != 3 or stored.dtype != np.uint16:
        raise ValueError(f"stored must be (H, W, 3) uint16, got {stored.dtype} {stored.shape}")
    if as_shot_neutral is None:
        as_shot_neutral = camera.neutral(xy_to_XYZ((0.31270, 0.32900)))
    tags = [
        (271, "s", 0, camera.make, True),
        (272, "s", 0, camera.model, True),
        (274, "H", 1, int(orientation), True),
        (33434, "2I", 1, _exposure_time_rational(exposure.exposure_time_s), True),
        (33437, "2I", 1, _rational(exposure.f_number, 1000), True),
        (34855, "H", 1, int(round(min(exposure.iso, 65535))), True),
        (50706, "B", 4, bytes([1, 4, 0, 0]), True),
        (50707, "B", 4, bytes([1, 1, 0, 0]), True),
        (50708, "s", 0, f"{camera.make} {camera.model} (sunshade synthetic)", True),
        (50713, "H", 2, (1, 1), True),
        (50714, "I", 3, tuple(int(b) for b in black), True),
        (50717, "I", 3, tuple(int(w) for w in white), True),
        (50721, "2i", 9, _srational_flat(camera.matrix), True),
        (50728, "2I", 3, _rational_flat(as_shot_neutral), True),
        (50778, "H", 1, 21, True),
    ]
    if linearization_table is not None:
        lut = tuple(int(v) for v in linearization_table)
        tags.append((50712, "H", len(lut), lut, True))
    for number, tag in ((1, 51008), (2, 51009), (3, 51022)):
        if opcode_lists and number in opcode_lists:
            tags.append((tag, "B", len(opcode_lists[number]), bytes(opcode_lists[number]), True))
    tags.sort(key=lambda t: t[0])
    kwargs: dict = {}
    if compression == "deflate":
        kwargs["compression"] = "deflate"
    elif compression == "jpeg":
        kwargs.update(compression="jpeg", compressionargs={"lossless": True, "bitspersample": 16})
    elif compression is not None:
        raise ValueError(f"compression must be None, 'deflate' or 'jpeg', got {compression!r}")
    if tile:
        kwargs["tile"] = (int(tile), int(tile))
    else:
        kwargs["rowsperstrip"] = stored.shape[0]
    path = Path(path)
    with atomic_path(path, usage_error=False) as tmp:
        tifffile.imwrite(tmp, stored, photometric=34892, subfiletype=0, planarconfig="contig",
                         software=_SOFTWARE, metadata=None, extratags=tags, bigtiff=False, **kwargs)
    return path


def exposure_attributes(exposure, *, datetime_original: str = "2024-06-21 12:00:00",
                        offset_time: str | None = "+00:00") -> dict:
    """OpenImageIO metadata names for an exposure (EXR/TIFF/JPEG headers).

    Parameters
    ----------
    exposure
        :class:`sunshade.image.exposure.Exposure`.
    datetime_original, offset_time
        As in :func:`write_dng`.
    """
    attrs = {
        "ExposureTime": float(exposure.exposure_time_s),
        "FNumber": float(exposure.f_number),
        "Exif:ISOSpeedRatings": int(round(exposure.iso)),
        "Exif:DateTimeOriginal": exif_datetime(datetime_original),
        "Exif:OffsetTimeOriginal": str(offset_time),
        "DateTime": exif_datetime(datetime_original),
        "Software": _SOFTWARE,
    }
    if offset_time is None:
        del attrs["Exif:OffsetTimeOriginal"]
    return attrs


def oiio_write(path, pixels, fmt: str, type_desc, attributes: dict | None) -> Path:
    import OpenImageIO as oiio

    if pixels.ndim == 2:  # OpenImageIO's Python binding misreads 2-D arrays
        pixels = pixels[:, :, None]
    pixels = np.ascontiguousarray(pixels)
    h, w = pixels.shape[:2]
    nch = pixels.shape[2]
    spec = oiio.ImageSpec(w, h, nch, type_desc)
    if nch == 3:
        spec.channelnames = ("R", "G", "B")
    for key, value in (attributes or {}).items():
        spec.attribute(key, value)
    path = Path(path)
    with atomic_path(path, usage_error=False) as tmp:
        out = oiio.ImageOutput.create(fmt)
        if out is None:
            raise OSError(f"{path}: OpenImageIO has no {fmt} writer: {oiio.geterror()}")
        if not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot open for writing: {out.geterror()}")
        ok = out.write_image(pixels)
        out.close()
        if not ok:
            raise OSError(f"{path}: write failed: {out.geterror()}")
    return path


def _check_rgb(rgb):
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got {rgb.shape}")
    return rgb


def write_exr(path, rgb, *, half: bool = False, attributes: dict | None = None) -> Path:
    """Write scene-linear Rec.709 RGB as OpenEXR (ZIP compressed).

    Parameters
    ----------
    path
        Destination ``.exr``.
    rgb
        (H, W, 3) linear Rec.709 values [1] (unclipped; 1.0 is the RAW
        white level of a D65 neutral at the same exposure).
    half
        Store 16-bit half floats instead of float32.
    attributes
        Extra header attributes (OpenImageIO names), e.g. from
        :func:`exposure_attributes`.
    """
    import OpenImageIO as oiio

    rgb = _check_rgb(rgb).astype(np.float16 if half else np.float32, copy=False)
    attrs = {"compression": "zip", "oiio:ColorSpace": "lin_rec709"}
    attrs.update(attributes or {})
    return oiio_write(path, rgb, "openexr", oiio.HALF if half else oiio.FLOAT, attrs)


def write_tiff(path, rgb, *, dtype: str = "uint16", attributes: dict | None = None) -> Path:
    """Write linear Rec.709 RGB as a TIFF, 16-bit integer or float32.

    Parameters
    ----------
    path
        Destination ``.tif``.
    rgb
        (H, W, 3) linear Rec.709 values [1].  ``uint16`` stores
        ``round(clip(rgb, 0, 1) * 65535)`` (linear, no transfer curve);
        ``float32`` stores the values unclipped.
    dtype
        ``"uint16"`` or ``"float32"``.
    attributes
        Extra metadata (OpenImageIO names; exposure goes to the Exif IFD).
    """
    import OpenImageIO as oiio

    rgb = _check_rgb(rgb)
    if dtype == "uint16":
        pixels = np.rint(np.clip(rgb, 0.0, 1.0) * 65535.0).astype(np.uint16)
        type_desc = oiio.UINT16
    elif dtype == "float32":
        pixels = rgb.astype(np.float32, copy=False)
        type_desc = oiio.FLOAT
    else:
        raise ValueError(f"dtype must be 'uint16' or 'float32', got {dtype!r}")
    attrs = {"compression": "zip", "oiio:ColorSpace": "lin_rec709"}
    attrs.update(attributes or {})
    return oiio_write(path, pixels, "tiff", type_desc, attrs)


def write_jpeg(path, rgb, *, quality: int = 95, attributes: dict | None = None) -> Path:
    """Write display-referred sRGB 8-bit JPEG from linear Rec.709 RGB.

    Parameters
    ----------
    path
        Destination ``.jpg``.
    rgb
        (H, W, 3) linear Rec.709 values [1], clipped to [0, 1] and encoded
        with the sRGB transfer function (colour-science's ``cctf_encoding``).
    quality
        JPEG quality [1], 1–100.
    attributes
        Extra metadata (OpenImageIO names; Exif in the APP1 segment).
    """
    import colour
    import OpenImageIO as oiio

    rgb = _check_rgb(rgb)
    encoded = colour.cctf_encoding(np.clip(rgb, 0.0, 1.0).astype(np.float64), function="sRGB")
    pixels = np.rint(encoded * 255.0).astype(np.uint8)
    attrs = {"Compression": f"jpeg:{int(quality)}", "oiio:ColorSpace": "sRGB"}
    attrs.update(attributes or {})
    return oiio_write(path, pixels, "jpeg", oiio.UINT8, attrs)


def write_mask_png(path, mask) -> Path:
    """Write a boolean mask as an 8-bit greyscale PNG (0 or 255).

    Parameters
    ----------
    path
        Destination ``.png``.
    mask
        (H, W) boolean array.
    """
    import OpenImageIO as oiio

    pixels = np.where(np.asarray(mask, dtype=bool), np.uint8(255), np.uint8(0))
    return oiio_write(path, pixels, "png", oiio.UINT8, None)


def write_npy(path, array) -> Path:
    """Save an array as ``.npy`` atomically."""
    path = Path(path)
    with atomic_path(path, usage_error=False) as tmp:
        with open(tmp, "wb") as fh:
            np.save(fh, np.asarray(array), allow_pickle=False)
    return path


def write_json(path, obj) -> Path:
    """Write ``obj`` as indented JSON atomically."""
    path = Path(path)
    with atomic_path(path, usage_error=False) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(obj, fh, indent=2, sort_keys=False, allow_nan=False)
            fh.write("\n")
    return path
