"""Decode: RAW files through rawpy (LibRaw), other images through OpenImageIO.

RAW data stay linear and in the CFA domain: the visible mosaic, the colour of
each site of the CFA repeat tile, the per-site black level and the white
level.  No demosaic, no white balance, no tone curve: those are the places a
hand-written script loses linearity (rawpy's ``postprocess`` defaults apply
gamma, auto-brightening and ``adjust_maximum_thr``).

The colour matrix that takes camera RGB to CIE XYZ comes, in order of
preference, from the DNG's own ColorMatrix tags, from LibRaw's
``rgb_xyz_matrix`` (its table of Adobe matrices for non-DNG RAW), or from
LibRaw's ``color_matrix`` (camera→sRGB for data white-balanced with the
daylight multipliers), because rawpy 0.28 reports ``rgb_xyz_matrix`` as all
zeros for a DNG without a built-in camera profile.

Scene-linear files (OpenEXR, Radiance HDR, float or 16-bit TIFF, PFM) are read
as they are; display-referred files (JPEG, 8-bit PNG/TIFF) are linearised with
the sRGB transfer function and carry a warning: a camera's tone curve is not
the sRGB curve, so their ratios are approximate.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sunshade.concurrency import preload as _preload
from sunshade.errors import UnreadableFileError, UsageError
from sunshade.image.colorimetry import SRGB_TO_XYZ, rgb_to_xyz_matrix
from sunshade.image.exposure import Exposure, exposure_from_exif
from sunshade.io.exif import as_float, capture_metadata, read_metadata, tag_numbers
from sunshade.io.formats import image_kind
from sunshade.physics.tone import srgb_decode

__all__ = [
    "Image",
    "image_kind",
    "read_image",
    "read_capture_metadata",
    "dng_xyz_to_camera",
]



# DNG CalibrationIlluminant codes (EXIF LightSource) -> correlated colour temperature [K].
_ILLUMINANT_CCT = {
    1: 5500.0, 2: 4150.0, 3: 2856.0, 4: 5500.0, 9: 5500.0, 10: 6500.0, 11: 7500.0,
    12: 6430.0, 13: 5000.0, 14: 4150.0, 15: 3450.0, 17: 2856.0, 18: 4874.0,
    19: 6774.0, 20: 5503.0, 21: 6504.0, 22: 7504.0, 23: 5003.0, 24: 3200.0,
}


#: Daylight scenes: the DNG matrices are interpolated (in inverse CCT, as the
#: DNG specification does) for a D65 white.
_TARGET_CCT = 6504.0


@dataclass
class Image:
    """A decoded image, still linear and (for RAW) still a CFA mosaic.

    Attributes
    ----------
    path
        The file.
    kind
        ``"raw"`` (CFA mosaic), ``"linear"`` (scene-linear RGB) or
        ``"display"`` (display-referred RGB, linearised here).
    width, height
        Size of the visible image [px].
    unit
        Side of one sample [px]: the CFA repeat tile (2 for Bayer, 6 for
        X-Trans), 1 for RGB images.
    camera_to_xyz
        (3, 3) matrix from the camera's (or the file's) RGB to CIE XYZ.
    matrix_source
        Where ``camera_to_xyz`` came from.
    exposure
        Exposure read from the file's metadata (flags are applied later).
    metadata
        Capture time, GPS, make and model where present.
    mosaic
        (H, W) uint16 visible CFA data, RAW only.
    pattern
        (p, q) colour of each site of the CFA tile: 0 R, 1 G, 2 B.
    black
        (p, q) black level of each site [DN].
    white
        White level [DN].
    rgb
        (H, W, 3) float32 linear RGB, RGB images only.
    clip_level
        Value at or above which an RGB sample is clipped (None: no clipping
        level, e.g. float EXR).
    warnings
        Things the user must know about this file.
    """

    path: Path
    kind: str
    format: str
    width: int
    height: int
    unit: int
    camera_to_xyz: np.ndarray
    matrix_source: str
    exposure: Exposure
    metadata: dict[str, Any] = field(default_factory=dict)
    mosaic: np.ndarray | None = None
    pattern: np.ndarray | None = None
    black: np.ndarray | None = None
    white: float | None = None
    rgb: np.ndarray | None = None
    clip_level: float | None = None
    warnings: list[str] = field(default_factory=list)

    def release(self) -> None:
        """Drop the pixel buffers (a batch keeps only the statistics)."""
        self.mosaic = None
        self.rgb = None



def _check_file(path: Path) -> None:
    if "\0" in str(path):  # no OS can open it, and Path.exists() raises ValueError (found by fuzzing)
        raise UnreadableFileError("file name contains a NUL byte; check the path",
                                  path=str(path).replace("\0", "\\0"))
    if not path.exists():
        raise UnreadableFileError("file not found; check the path", path=path)
    if path.is_dir():
        raise UnreadableFileError("is a folder, not an image file", path=path)
    if not os.access(path, os.R_OK):
        raise UnreadableFileError("permission denied; check the file's permissions", path=path)
    if path.stat().st_size == 0:
        raise UnreadableFileError("file is empty (0 bytes); copy it again from the camera", path=path)


def read_image(path: str | Path, *, max_megapixels: float = 400.0,
               colourspace: str = "sRGB", tone_curve=None, preload: tuple[str, ...] = ()) -> Image:
    """Decode one image file, keeping it linear.

    Parameters
    ----------
    path
        The file.
    max_megapixels
        Refuse frames whose declared size exceeds this [MP], before any pixel
        buffer is allocated.
    colourspace
        RGB colourspace of RGB (non-RAW) input, a name of colour-science's
        ``RGB_COLOURSPACES``; "sRGB" (BT.709 primaries) needs no colour-science.
    tone_curve
        :class:`sunshade.physics.tone.ToneCurve` that linearises display-referred
        input (JPEG, 8-bit PNG/TIFF); None: the sRGB curve.
    preload
        Modules the caller needs next, imported on another thread while
        LibRaw unpacks a RAW file (it releases the GIL); see
        :func:`sunshade.concurrency.preload`.

    Returns
    -------
    Image

    Raises
    ------
    UnreadableFileError
        Missing, empty, truncated, corrupt or unsupported file, or a frame too
        large.
    """
    p = Path(path)
    _check_file(p)
    kind = image_kind(p)
    if kind == "raw":
        return _read_raw(p, max_megapixels=max_megapixels, preload=preload)
    return _read_rgb(p, kind=kind, max_megapixels=max_megapixels, colourspace=colourspace,
                     tone_curve=tone_curve)


def dng_xyz_to_camera(tags: dict, *, target_cct: float = _TARGET_CCT) -> np.ndarray | None:
    """XYZ→camera matrix from a DNG's ColorMatrix1/2 tags (exifread names).

    Interpolates between ColorMatrix1 and ColorMatrix2 linearly in inverse
    correlated colour temperature for ``target_cct`` [K] (DNG 1.6 §6.3), then
    applies CameraCalibration and AnalogBalance when present:
    camera = AB · CC · CM · XYZ.

    Returns
    -------
    numpy.ndarray or None
        (3, 3), or None when the file has no usable ColorMatrix.
    """
    cm1 = tag_numbers(tags, "Image Tag 0xC621")
    cm2 = tag_numbers(tags, "Image Tag 0xC622")

    def mat(v):
        if v is None or len(v) < 9 or not all(math.isfinite(x) for x in v[:9]):
            return None
        m = np.array(v[:9], dtype=np.float64).reshape(3, 3)
        return m if abs(np.linalg.det(m)) > 1e-12 else None

    m1, m2 = mat(cm1), mat(cm2)
    if m1 is None and m2 is None:
        return None
    if m1 is None or m2 is None:
        cm = m1 if m1 is not None else m2
    else:
        i1 = tag_numbers(tags, "Image Tag 0xC65A") or [21]
        i2 = tag_numbers(tags, "Image Tag 0xC65B") or [21]
        t1 = _ILLUMINANT_CCT.get(int(i1[0]), 5500.0)
        t2 = _ILLUMINANT_CCT.get(int(i2[0]), 5500.0)
        if t1 == t2:
            cm = m2
        else:
            w = (1 / target_cct - 1 / t2) / (1 / t1 - 1 / t2)
            w = float(np.clip(w, 0.0, 1.0))
            cm = w * m1 + (1 - w) * m2
    cc = None
    for key in ("Image Tag 0xC623", "Image Tag 0xC624"):
        c = mat(tag_numbers(tags, key))
        if c is not None:
            cc = c
            break
    ab = tag_numbers(tags, "Image Tag 0xC627")
    out = cm
    if cc is not None:
        out = cc @ out
    if ab is not None and len(ab) >= 3 and all(math.isfinite(x) and x > 0 for x in ab[:3]):
        out = np.diag(ab[:3]) @ out
    return out


def _colour_indices(desc: bytes, pattern: np.ndarray, path: Path) -> np.ndarray:
    letters = desc.decode("ascii", "replace")
    lut = {"R": 0, "G": 1, "B": 2}
    try:
        per_index = [lut[ch] for ch in letters]
    except KeyError:
        raise UnreadableFileError(
            f"CFA colours '{letters}' are not R, G, B (e.g. a CMYG sensor): not supported", path=path
        ) from None
    out = np.array([[per_index[int(c)] for c in row] for row in pattern], dtype=np.int8)
    # A set of the tile's few entries, not np.unique: that imports numpy.ma (~20 ms).
    if set(out.ravel().tolist()) != {0, 1, 2}:
        raise UnreadableFileError(f"CFA pattern {out.tolist()} lacks one of R, G, B", path=path)
    return out


def _check_dng_cfa(tags: dict, path: Path) -> None:
    """A DNG's CFAPattern must name red, green and blue, and only those.

    LibRaw silently maps codes it does not expect (3 cyan, 4 magenta, 5 yellow)
    onto R, G, B (found by fuzzing: [3, 4, 5, 3] decoded as R G / B R), which
    would give a wrong luminance with no error.
    """
    pattern = tag_numbers(tags, "Image CFAPattern")
    if not pattern:
        return
    planes = tag_numbers(tags, "Image Tag 0xC616") or [0.0, 1.0, 2.0]  # CFAPlaneColor
    colours = [planes[int(v)] if math.isfinite(v) and v == int(v) and 0 <= v < len(planes) else -1
               for v in pattern]
    if not set(colours) == {0, 1, 2}:
        raise UnreadableFileError(
            f"CFAPattern {[int(v) if math.isfinite(v) else v for v in pattern]} does not name exactly "
            "red, green and blue (DNG codes 0, 1, 2): damaged header or a non-RGB sensor, "
            "which is not supported", path=path)


def _check_dng_strips(tags: dict, path: Path) -> None:
    """An uncompressed CFA image in IFD0 must hold exactly width x height x bits of data.

    LibRaw trusts BitsPerSample and reads past StripByteCounts (found with the
    fuzzer's header mutations: a 16-bit file relabelled 8, 12, 14 or 0 bits
    decodes without an error into a plausible-looking but wrong mosaic).  Compressed, tiled and
    SubIFD layouts are left to LibRaw.
    """
    def one(key):
        v = tag_numbers(tags, key)
        return v[0] if v and len(v) == 1 and math.isfinite(v[0]) else None

    if one("Image PhotometricInterpretation") != 32803 or one("Image Compression") != 1:
        return
    counts = tag_numbers(tags, "Image StripByteCounts")
    w, h, bits = one("Image ImageWidth"), one("Image ImageLength"), one("Image BitsPerSample")
    spp = one("Image SamplesPerPixel") or 1
    if not counts or None in (w, h, bits) or not all(math.isfinite(c) for c in counts):
        return
    if not 8 <= bits <= 32:
        raise UnreadableFileError(f"declares {bits:g} bits per sample: the header is damaged; "
                                  "copy the file again or re-export the DNG", path=path)
    need = math.ceil(w * spp * bits / 8) * h
    if sum(counts) != need:
        raise UnreadableFileError(
            f"header is inconsistent: {int(w)}x{int(h)} at {bits:g} bits needs {int(need)} bytes of "
            f"image data, the strips hold {int(sum(counts))}; the file is damaged: copy it again or "
            "re-export the DNG", path=path)


def _read_raw(path: Path, *, max_megapixels: float, preload: tuple[str, ...] = ()) -> Image:
    import rawpy

    tags = read_metadata(path)
    if path.suffix.lower() in (".dng", ".gpr"):
        _check_dng_cfa(tags, path)
        _check_dng_strips(tags, path)
    raw = rawpy.RawPy()
    decoded = False
    try:
        raw.open_file(str(path))
    except rawpy.LibRawFileUnsupportedError:
        raise UnreadableFileError(
            "not a RAW file LibRaw can read (unsupported camera or not a RAW file); "
            "check it is a complete camera RAW or convert it to DNG", path=path) from None
    except (rawpy.LibRawError, OSError) as exc:
        raise UnreadableFileError(f"cannot open RAW file ({type(exc).__name__}: {exc}); "
                                  "the file may be damaged or truncated", path=path) from None
    try:
        sizes = raw.sizes
        mp = sizes.raw_width * sizes.raw_height / 1e6
        if mp > max_megapixels:
            raise UnreadableFileError(
                f"declared frame is {sizes.raw_width}x{sizes.raw_height} ({mp:.0f} MP), over the "
                f"{max_megapixels:g} MP limit; raise --max-megapixels if the file is genuine", path=path)
        if sizes.width == 0 or sizes.height == 0:
            raise UnreadableFileError("RAW file declares an empty image", path=path)
        loader = _preload(*preload) if preload else None
        try:
            raw.unpack()
            mosaic = raw.raw_image_visible
        except (rawpy.LibRawError, MemoryError, ValueError) as exc:
            raise UnreadableFileError(f"cannot decode the RAW data ({type(exc).__name__}: {exc}); "
                                      "the file is probably truncated or corrupt: copy it again",
                                      path=path) from None
        if mosaic is None or mosaic.ndim != 2 or mosaic.size == 0:
            raise UnreadableFileError(
                "not a CFA (Bayer/X-Trans) RAW file: linear or multi-channel RAW data are not supported; "
                "export a linear 16-bit TIFF instead", path=path)
        pattern_idx = np.asarray(raw.raw_pattern)
        if pattern_idx is None or pattern_idx.ndim != 2:
            raise UnreadableFileError("RAW file has no CFA pattern", path=path)
        p, q = pattern_idx.shape
        pattern = _colour_indices(raw.color_desc, pattern_idx, path)
        black_per_channel = np.asarray(raw.black_level_per_channel, dtype=np.float64)
        black = black_per_channel[pattern_idx] if pattern_idx.max() < len(black_per_channel) else \
            np.full((p, q), float(black_per_channel[0]))
        white = float(raw.white_level)
        if not np.all(black < white):
            raise UnreadableFileError(
                f"black level {black.max():g} is not below the white level {white:g}: the file's "
                "levels are corrupt", path=path)
        xyz_to_cam = dng_xyz_to_camera(tags) if path.suffix.lower() in (".dng", ".gpr") else None
        if xyz_to_cam is not None:
            camera_to_xyz = np.linalg.inv(xyz_to_cam)
            source = "DNG ColorMatrix"
        else:
            camera_to_xyz, source = _libraw_camera_to_xyz(raw, path)
        exposure = exposure_from_exif(tags, libraw_other=getattr(raw, "other", None))
        metadata = capture_metadata(tags)
        # No copy: the visible mosaic is a view of LibRaw's buffer whose numpy base
        # is the RawPy object, so LibRaw's memory lives exactly as long as an array
        # refers to it and is freed when Image.release() drops the last view.  A
        # copy would cost a pass over the frame and 2 bytes per pixel more.
        mosaic = np.asarray(mosaic, dtype=np.uint16)
        decoded = True
    finally:
        if not decoded:
            raw.close()
    h, w = mosaic.shape
    img = Image(path=path, kind="raw", format=path.suffix.lower().lstrip("."), width=w, height=h,
                unit=max(p, q), camera_to_xyz=camera_to_xyz, matrix_source=source,
                exposure=exposure, metadata=metadata, mosaic=mosaic, pattern=pattern,
                black=black, white=white)
    if p != q:
        raise UnreadableFileError(f"non-square CFA tile {p}x{q} is not supported", path=path)
    if loader is not None:
        loader.join()  # the caller imports the same packages next (see preload)
    return img


def _libraw_camera_to_xyz(raw, path: Path) -> tuple[np.ndarray, str]:
    xyz_cam = np.asarray(raw.rgb_xyz_matrix, dtype=np.float64)[:3, :3]
    if np.any(xyz_cam != 0) and abs(np.linalg.det(xyz_cam)) > 1e-12:
        return np.linalg.inv(xyz_cam), "LibRaw rgb_xyz_matrix"
    # color_matrix is camera->sRGB for data scaled by the daylight multipliers:
    # sRGB = CM . diag(daylight) . cam, so XYZ = SRGB_TO_XYZ . CM . diag(daylight) . cam.
    cm = np.asarray(raw.color_matrix, dtype=np.float64)[:3, :3]
    dwb = np.asarray(raw.daylight_whitebalance, dtype=np.float64)[:3]
    if np.any(cm != 0) and np.all(dwb > 0) and abs(np.linalg.det(cm)) > 1e-12:
        return SRGB_TO_XYZ @ cm @ np.diag(dwb), "LibRaw color_matrix with daylight multipliers"
    raise UnreadableFileError(
        "no colour matrix for this camera (neither DNG ColorMatrix nor LibRaw's tables): "
        "luminance cannot be computed; convert the file to DNG with Adobe DNG Converter", path=path)


def _oiio_message(*getters) -> str:
    """The first non-empty OpenImageIO error message, as one line.

    OIIO quotes header bytes (channel and attribute names) in its messages, and
    pybind11 raises UnicodeDecodeError converting a damaged one to ``str``
    (found by fuzzing), which would escape as an internal error.
    """
    for get in getters:
        try:
            msg = get()
        except UnicodeDecodeError:
            return "error text not decodable: the header is damaged"
        lines = [ln.strip() for ln in (msg or "").splitlines() if ln.strip()]
        if lines:
            return lines[0][:200]
    return ""


def _oiio_attributes(spec) -> dict:
    out = {}
    for a in spec.extra_attribs:
        try:
            out[a.name] = a.value
        except UnicodeDecodeError:  # one damaged text attribute; the pixels may be fine
            continue
    return out


def _read_rgb(path: Path, *, kind: str, max_megapixels: float, colourspace: str,
              tone_curve=None) -> Image:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        msg = _oiio_message(oiio.geterror) or "unknown error"
        raise UnreadableFileError(f"cannot open image ({msg.strip().splitlines()[0][:200]}); "
                                  "the file may be damaged, truncated or of another type", path=path)
    try:
        spec = inp.spec()
        w, h, nch = spec.width, spec.height, spec.nchannels
        if w <= 0 or h <= 0 or nch <= 0:
            raise UnreadableFileError("image declares an empty size", path=path)
        # OpenImageIO picks the reader by content, so a renamed DNG would be
        # read as a grey linear image: its CFA mosaic, black level and all.
        if spec.get_int_attribute("tiff:PhotometricInterpretation", 0) in (32803, 34892):
            raise UnreadableFileError(
                f"is camera RAW data (a DNG or CFA TIFF) under a '{path.suffix}' name; rename it "
                "to .dng so it is decoded as RAW", path=path)
        if inp.format_name() in ("jpeg", "png", "webp", "bmp", "gif"):
            kind = "display"  # display-referred content whatever the file is called
        if w * h / 1e6 > max_megapixels:
            raise UnreadableFileError(
                f"declared frame is {w}x{h} ({w * h / 1e6:.0f} MP), over the {max_megapixels:g} MP "
                "limit; raise --max-megapixels if the file is genuine", path=path)
        fmt = str(spec.format)
        # Read level 0 of subimage 0 explicitly: mip-mapped EXR environment maps
        # must not be read at a reduced level.
        inp.seek_subimage(0, 0)
        pixels = inp.read_image(0, 0, 0, min(nch, 3), "float")
        if pixels is None or (isinstance(pixels, np.ndarray) and pixels.size == 0):
            msg = _oiio_message(inp.geterror, oiio.geterror) or "no pixel data"
            raise UnreadableFileError(f"cannot read pixels ({msg.strip().splitlines()[0][:200]}); "
                                      "the file is probably truncated", path=path)
        err = _oiio_message(inp.geterror)
        if err:
            raise UnreadableFileError(f"image data damaged ({err.strip().splitlines()[0][:200]}); "
                                      "copy the file again", path=path)
        attrs = _oiio_attributes(spec)
    finally:
        inp.close()
    rgb = np.asarray(pixels, dtype=np.float32).reshape(h, w, -1)
    if rgb.shape[2] == 1:
        rgb = np.repeat(rgb, 3, axis=2)
    elif rgb.shape[2] == 2:
        rgb = np.repeat(rgb[..., :1], 3, axis=2)
    warnings: list[str] = []
    integer_format = fmt in ("uint8", "uint16", "int8", "int16", "uint32", "int32")
    if kind == "linear" and fmt == "uint8":
        kind = "display"  # an 8-bit TIFF is display-referred whatever its name
    clip_level = 1.0 if integer_format else None
    if kind == "display" and tone_curve is not None:
        rgb = tone_curve(rgb)
        warnings.append(
            f"{path.name} is display-referred ({path.suffix.lower().lstrip('.')}, {fmt}): "
            f"linearised with the {tone_curve.name} tone curve (--tone-curve); ratios are only as "
            "good as that curve matches the camera's")
    elif kind == "display":
        rgb = np.asarray(srgb_decode(rgb), dtype=np.float32)
        warnings.append(
            f"{path.name} is display-referred ({path.suffix.lower().lstrip('.')}, {fmt}): "
            "linearised with the sRGB curve, but a camera's tone curve differs, so the ratio is "
            "approximate (typically shadows read too bright); use the RAW file")

    try:
        camera_to_xyz, source = rgb_to_xyz_matrix(colourspace)
    except ValueError as exc:  # a name colour-science does not know: the --colourspace the user gave
        raise UsageError(str(exc)) from None
    exposure = exposure_from_exif(_oiio_exif(attrs))
    metadata = _header_metadata(attrs)
    return Image(path=path, kind=kind, format=path.suffix.lower().lstrip("."), width=w, height=h,
                 unit=1, camera_to_xyz=camera_to_xyz, matrix_source=source, exposure=exposure,
                 metadata=metadata, rgb=rgb, clip_level=clip_level, warnings=warnings)


def _header_metadata(attrs: dict) -> dict[str, Any]:
    """:attr:`Image.metadata` from an OpenImageIO header: EXIF-style fields
    (:func:`sunshade.io.exif.capture_metadata`) plus the OpenEXR standard
    attributes ``latitude``, ``longitude`` [°], ``altitude`` [m] and
    ``utcOffset`` [s] as ``exr_*``."""
    metadata = capture_metadata(_oiio_exif(attrs))
    for key in ("latitude", "longitude", "altitude", "utcOffset"):
        if key in attrs:
            metadata[f"exr_{key}"] = as_float(attrs[key])
    return metadata


#: Files whose capture metadata are header attributes OpenImageIO reads, not
#: TIFF/EXIF tags.
_HEADER_SUFFIXES = (".exr", ".hdr", ".pic", ".pfm")


def read_capture_metadata(path: str | Path) -> dict[str, Any]:
    """Capture time, place, make and model of an image file, without decoding its pixels.

    RAW, TIFF and JPEG files: their EXIF/TIFF tags
    (:func:`sunshade.io.exif.read_metadata`, then
    :func:`sunshade.io.exif.capture_metadata`, as :func:`read_image` reads
    RAW files).  OpenEXR, Radiance HDR and PFM: the header attributes, as
    :func:`read_image` reads them (``exr_latitude`` ... included).

    Parameters
    ----------
    path
        The image file [file path].

    Returns
    -------
    dict
        The :attr:`Image.metadata` fields; empty when the file or its header
        cannot be read (the caller treats metadata as optional).
    """
    p = Path(path)
    if p.suffix.lower() not in _HEADER_SUFFIXES:
        return capture_metadata(read_metadata(p))
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        oiio.geterror()  # read, so that OpenImageIO does not print it at exit
        return {}
    try:
        attrs = _oiio_attributes(inp.spec())
    finally:
        inp.close()
    return _header_metadata(attrs)


def _oiio_exif(attrs: dict) -> dict:
    """OpenImageIO attribute names → the exifread-style names the readers use."""
    mapping = {
        "ExposureTime": "EXIF ExposureTime",
        "FNumber": "EXIF FNumber",
        "Exif:ISOSpeedRatings": "EXIF ISOSpeedRatings",
        "Exif:PhotographicSensitivity": "EXIF PhotographicSensitivity",
        "Exif:DateTimeOriginal": "EXIF DateTimeOriginal",
        "DateTime": "Image DateTime",
        "Exif:OffsetTimeOriginal": "EXIF OffsetTimeOriginal",
        "Make": "Image Make",
        "Model": "Image Model",
    }
    out = {}
    for src, dst in mapping.items():
        if src in attrs:
            v = attrs[src]
            out[dst] = v if isinstance(v, str) else [v] if np.isscalar(v) else list(v)
    return out
