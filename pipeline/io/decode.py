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
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sunshade.concurrency import preload as _preload
from sunshade.errors import UnreadableFileError, UsageError
from sunshade.image.colorimetry import SRGB_TO_XYZ, rgb_to_xyz_matrix
from sunshade.image.exposure import Exposure, exposure_from_exif
from sunshade.image.falloff import GainField
from sunshade.image.orient import ORIENTATION_NAMES, orientation_of_flip, viewer_shape
from sunshade.image.regions import place_roi
from sunshade.io.dngtags import LINEAR_RAW_PHOTOMETRIC, DngInfo, raw_page, read_dng_info
from sunshade.io.exif import as_float, capture_metadata, lens_metadata, read_metadata, tag_numbers
from sunshade.io.formats import image_kind
from sunshade.io.native import native_stderr, openable_path
from sunshade.io.opcodes import OpcodeReport, dng_gain_field
from sunshade.io.partial import FullDecodeNeeded, RawLayout, open_layout, read_rects
from sunshade.physics.tone import srgb_decode

__all__ = [
    "Image",
    "WindowedMosaic",
    "image_kind",
    "read_image",
    "read_raw_regions",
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
        level, e.g. float EXR); a LinearRaw DNG has one per channel
        (white − black of each sample).
    floor_level
        Per channel, the value of a stored 0 (− black) of a LinearRaw DNG or
        sRAW, whose ``rgb`` is black-subtracted camera RGB; None for other files.
    orientation
        EXIF/TIFF Orientation [1–8]: how a viewer turns the stored pixels
        (:mod:`sunshade.image.orient`); ``width``/``height`` and every
        array are in the stored (sensor) order.
    orientation_source
        Where it came from [text].
    falloff
        The lens-falloff correction applied to every sample
        (:class:`sunshade.image.falloff.GainField`), or None; the app sets it.
    opcodes
        What the DNG's opcode lists hold and what the decoder made of them
        (:class:`sunshade.io.opcodes.OpcodeReport`), or None.
    dng
        The DNG raw image's tags (:class:`sunshade.io.dngtags.DngInfo`), or None.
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
    clip_level: Any = None
    floor_level: np.ndarray | None = None
    orientation: int = 1
    orientation_source: str = "none in the file"
    falloff: GainField | None = None
    opcodes: OpcodeReport | None = None
    dng: DngInfo | None = None
    warnings: list[str] = field(default_factory=list)

    @property
    def sensor_shape(self) -> tuple[int, int]:
        """(height, width) of the stored frame [px]."""
        return self.height, self.width

    @property
    def viewer_shape(self) -> tuple[int, int]:
        """(height, width) of the frame as a viewer shows it [px]."""
        return viewer_shape((self.height, self.width), self.orientation)

    @property
    def orientation_name(self) -> str:
        return ORIENTATION_NAMES.get(self.orientation, "normal")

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
    dng = path.suffix.lower() in (".dng", ".gpr")
    info = read_dng_info(path) if dng else None
    if dng:
        _check_dng_cfa(tags, path)
        _check_dng_strips(tags, path)
    with openable_path(path) as name:
        return _decode_raw(rawpy, path, name, tags, info, dng, max_megapixels=max_megapixels, preload=preload)


def _libraw_said(lines: list[str], name: str) -> str:
    """LibRaw's own stderr lines (``<name>: Unexpected end of file``) as one clause, without the name."""
    return "; ".join(ln.removeprefix(f"{name}: ") for ln in lines)[:300]


def _decode_raw(rawpy, path: Path, name: str, tags: dict, info, dng: bool, *, max_megapixels: float,
                preload: tuple[str, ...]) -> Image:
    """:func:`_read_raw` once the file has a ``name`` LibRaw can open (:func:`openable_path`)."""
    raw = rawpy.RawPy()
    decoded = False
    failure = None
    with native_stderr(name) as said:
        try:
            raw.open_file(name)
        except (rawpy.LibRawError, OSError) as exc:
            failure = exc
    if failure is not None and info is not None and info.linear_raw:
        return _read_linear_dng(path, info, tags, max_megapixels=max_megapixels)
    if isinstance(failure, rawpy.LibRawFileUnsupportedError):
        raise UnreadableFileError(
            "not a RAW file LibRaw can read (unsupported camera or not a RAW file); "
            "check it is a complete camera RAW or convert it to DNG", path=path) from None
    if failure is not None:
        said = f"LibRaw: {_libraw_said(said, name)}; " if said else ""
        raise UnreadableFileError(f"cannot open RAW file ({said}{type(failure).__name__}: {failure}); "
                                  "the file may be damaged or truncated", path=path) from None
    warnings = [f"{path.name}: LibRaw reported '{_libraw_said(said, name)}' while opening it; "
                "the file may be damaged"] if said else []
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
        with native_stderr(name) as said:
            try:
                raw.unpack()
                mosaic = raw.raw_image_visible
            except (rawpy.LibRawError, MemoryError, ValueError) as exc:
                failure = exc
        if failure is not None:
            if info is not None and info.linear_raw:
                raw.close()
                decoded = True
                return _read_linear_dng(path, info, tags, max_megapixels=max_megapixels)
            said = f"LibRaw: {_libraw_said(said, name)}; " if said else ""
            raise UnreadableFileError(f"cannot decode the RAW data ({said}{type(failure).__name__}: {failure}); "
                                      "the file is probably truncated or corrupt: copy it again",
                                      path=path) from None
        if said:  # decoded, but LibRaw met damaged data on the way: the pixels may be wrong
            warnings.append(f"{path.name}: LibRaw reported '{_libraw_said(said, name)}' while "
                            "decoding it; the file may be damaged: check the result, or copy it again")
        orientation = orientation_of_flip(sizes.flip)
        if mosaic is not None and mosaic.ndim == 3 and mosaic.shape[2] in (3, 4) and mosaic.size:
            img = _libraw_stack(raw, mosaic, path, tags, info)
            img.orientation, img.orientation_source = orientation, "LibRaw flip (EXIF/TIFF Orientation)"
            img.warnings = [*warnings, *img.warnings]
            decoded = True
            return img
        if mosaic is None or mosaic.ndim != 2 or mosaic.size == 0:
            raise UnreadableFileError(
                "not a CFA (Bayer/X-Trans) or LinearRaw image: multi-channel RAW data of this kind "
                "are not supported; export a linear 16-bit TIFF instead", path=path)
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
        camera_to_xyz, source = _camera_matrix(raw, tags, path, dng)
        exposure = exposure_from_exif(tags, libraw_other=getattr(raw, "other", None))
        metadata = capture_metadata(tags)
        metadata.update(lens_metadata(tags))
        opcodes = None
        if info is not None and info.opcode_lists:
            opcodes = dng_gain_field(info.opcode_lists, visible_origin=(sizes.top_margin, sizes.left_margin),
                                     raw_shape=(sizes.raw_height, sizes.raw_width),
                                     active_area=info.active_area, cfa=True,
                                     has_linearization=bool(info.linearization_table))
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
                black=black, white=white, orientation=orientation,
                orientation_source="LibRaw flip (EXIF/TIFF Orientation)", opcodes=opcodes, dng=info,
                warnings=warnings)
    if p != q:
        raise UnreadableFileError(f"non-square CFA tile {p}x{q} is not supported", path=path)
    if loader is not None:
        loader.join()  # the caller imports the same packages next (see preload)
    return img


def _camera_matrix(raw, tags: dict, path: Path, dng: bool) -> tuple[np.ndarray, str]:
    """camera RGB → XYZ: the DNG's ColorMatrix, else LibRaw's tables."""
    xyz_to_cam = dng_xyz_to_camera(tags) if dng else None
    if xyz_to_cam is not None:
        return np.linalg.inv(xyz_to_cam), "DNG ColorMatrix"
    if raw is None:
        raise UnreadableFileError("no ColorMatrix in the DNG: luminance cannot be computed; re-export "
                                  "the DNG with its colour profile", path=path)
    return _libraw_camera_to_xyz(raw, path)


def _stack_image(path: Path, stored: np.ndarray, *, black, white, tags: dict, info: DngInfo | None,
                 camera_to_xyz, source: str, exposure: Exposure, orientation: int, orientation_source: str,
                 warnings: list[str]) -> Image:
    """An :class:`Image` of demosaiced camera RGB (LinearRaw DNG, sRAW): one sample per pixel.

    ``rgb`` is the black-subtracted camera RGB; ``clip_level`` is each channel's
    white − black, so a sample clips where its stored value reaches the
    channel's own white level, and ``floor_level`` is where a stored 0 lands.
    """
    black = np.broadcast_to(np.asarray(black, dtype=np.float64), (3,)).copy()
    white = np.broadcast_to(np.asarray(white, dtype=np.float64), (3,)).copy()
    if not np.all(black < white):
        raise UnreadableFileError(f"black levels {black.tolist()} are not below the white levels "
                                  f"{white.tolist()}: the file's levels are corrupt", path=path)
    rgb = np.empty(stored.shape[:2] + (3,), dtype=np.float32)
    for c in range(3):
        np.subtract(stored[..., c], np.float32(black[c]), out=rgb[..., c], dtype=np.float32)
    metadata = capture_metadata(tags)
    metadata.update(lens_metadata(tags))
    h, w = rgb.shape[:2]
    return Image(path=path, kind="linear", format=path.suffix.lower().lstrip("."), width=w, height=h,
                 unit=1, camera_to_xyz=camera_to_xyz, matrix_source=source, exposure=exposure,
                 metadata=metadata, rgb=rgb, clip_level=(white - black).astype(np.float32),
                 floor_level=(-black).astype(np.float32), orientation=orientation,
                 orientation_source=orientation_source, dng=info, warnings=warnings)


def _libraw_stack(raw, stored, path: Path, tags: dict, info: DngInfo | None) -> Image:
    """LibRaw's multi-channel data: a LinearRaw DNG, or an sRAW/mRAW LibRaw has turned to RGB."""
    if int(getattr(raw, "num_colors", 3)) != 3:
        raise UnreadableFileError(f"multi-channel RAW data with {raw.num_colors} colours: only 3 (RGB) "
                                  "are supported", path=path)
    dng = info is not None
    black = np.asarray(raw.black_level_per_channel, dtype=np.float64)[:3]
    # LibRaw reports one white level, the largest; a DNG has one per sample.
    white = np.full(3, float(raw.white_level))
    if dng and len(info.white_level) in (1, 3):
        white = np.broadcast_to(np.asarray(info.white_level, dtype=np.float64), (3,)).copy()
    warnings = []
    if not (dng and info.linear_raw):
        warnings.append(f"{path.name}: multi-channel RAW (sRAW/mRAW): the camera has already "
                        "interpolated its colours; ratios are fine, but it is not the sensor's raw data")
    camera_to_xyz, source = _camera_matrix(raw, tags, path, dng)
    exposure = exposure_from_exif(tags, libraw_other=getattr(raw, "other", None))
    img = _stack_image(path, stored[..., :3], black=black, white=white, tags=tags, info=info,
                       camera_to_xyz=camera_to_xyz, source=source, exposure=exposure, orientation=1,
                       orientation_source="", warnings=warnings)
    if dng and info.opcode_lists:
        img.opcodes = dng_gain_field(info.opcode_lists,
                                     visible_origin=(raw.sizes.top_margin, raw.sizes.left_margin),
                                     raw_shape=(raw.sizes.raw_height, raw.sizes.raw_width),
                                     active_area=info.active_area, cfa=False,
                                     has_linearization=bool(info.linearization_table))
    raw.close()
    return img


def _read_linear_dng(path: Path, info: DngInfo, tags: dict, *, max_megapixels: float) -> Image:
    """A LinearRaw DNG LibRaw refuses (tiled, Deflate, floating point ...): tifffile and imagecodecs."""
    import tifffile

    mp = info.width * info.height / 1e6
    if mp > max_megapixels:
        raise UnreadableFileError(
            f"declared frame is {info.width}x{info.height} ({mp:.0f} MP), over the {max_megapixels:g} MP "
            "limit; raise --max-megapixels if the file is genuine", path=path)
    try:
        with tifffile.TiffFile(path) as tf:
            # The one rule for the main image, so the pixels come from the page whose ActiveArea
            # and linearisation table ``info`` holds.
            page = raw_page(tf)
            if page is None or int(page.photometric) != LINEAR_RAW_PHOTOMETRIC:
                raise UnreadableFileError("LinearRaw DNG has no main image", path=path)
            data = page.asarray()
    except UnreadableFileError:
        raise
    except Exception as exc:  # tifffile and its codecs raise many kinds on damaged data
        raise UnreadableFileError(f"cannot decode the LinearRaw data ({type(exc).__name__}: "
                                  f"{str(exc)[:150]}); the file is damaged, or its compression needs "
                                  "imagecodecs (pip install imagecodecs)", path=path) from None
    if data.ndim != 3 or data.shape[2] < 3:
        raise UnreadableFileError(f"LinearRaw image of shape {data.shape}: expected 3 samples per pixel",
                                  path=path)
    data = data[..., :3]
    if info.linearization_table and data.dtype.kind in "ui":
        lut = np.asarray(info.linearization_table, dtype=np.float64)
        data = lut[np.minimum(data, lut.size - 1)]
    t, l, b, r = info.active_area
    data = data[t:b, l:r]
    spp = 3
    black_vals = np.asarray(info.black_level or (0.0,), dtype=np.float64)
    rows, cols = info.black_repeat
    if black_vals.size == rows * cols * spp:
        black = black_vals.reshape(rows * cols, spp).mean(axis=0)
    else:
        black = np.broadcast_to(black_vals[:1], (3,))
    default_white = 1.0 if data.dtype.kind == "f" else float(2 ** min(info.bits_per_sample, 32) - 1)
    white = np.asarray(info.white_level or (default_white,), dtype=np.float64)[:3]
    camera_to_xyz, source = _camera_matrix(None, tags, path, True)
    img = _stack_image(path, data, black=black, white=white if white.size in (1, 3) else white[:1],
                       tags=tags, info=info, camera_to_xyz=camera_to_xyz, source=source,
                       exposure=exposure_from_exif(tags), orientation=info.orientation,
                       orientation_source="TIFF Orientation (read by tifffile: LibRaw refused the file)",
                       warnings=[])
    if info.opcode_lists:
        img.opcodes = dng_gain_field(info.opcode_lists, visible_origin=(t, l),
                                     raw_shape=(info.height, info.width), active_area=info.active_area,
                                     cfa=False, has_linearization=bool(info.linearization_table))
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

    with openable_path(path) as name:
        inp = oiio.ImageInput.open(name)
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
        reader = inp.format_name()
        if reader in ("jpeg", "png", "webp", "bmp", "gif"):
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
    # OpenImageIO reports the EXIF/TIFF Orientation (and writes it into EXR headers) but
    # reads the pixels in stored order.
    orientation, osrc = 1, "none in the file"
    try:
        o = int(attrs.get("Orientation", 1))
    except (TypeError, ValueError):
        o = 1
    if 1 <= o <= 8 and "Orientation" in attrs:
        orientation, osrc = o, "Orientation attribute (OpenImageIO)"
    if reader == "hdr":
        # OpenImageIO's RGBE reader swaps 6 and 8 for the column-major strings: read them here.
        radiance = _radiance_orientation(path)
        if radiance is not None:
            orientation, osrc = radiance, "Radiance resolution string"
    return Image(path=path, kind=kind, format=path.suffix.lower().lstrip("."), width=w, height=h,
                 unit=1, camera_to_xyz=camera_to_xyz, matrix_source=source, exposure=exposure,
                 metadata=metadata, rgb=rgb, clip_level=clip_level, warnings=warnings,
                 orientation=orientation, orientation_source=osrc)


#: Radiance resolution axes (scanlines first; -Y from the top, +X from the left) → the EXIF
#: Orientation a viewer applies to the stored scanlines (stored row 0 = which visual side).
_RADIANCE_ORIENTATION = {("-Y", "+X"): 1, ("-Y", "-X"): 2, ("+Y", "-X"): 3, ("+Y", "+X"): 4,
                        ("+X", "-Y"): 5, ("-X", "-Y"): 6, ("-X", "+Y"): 7, ("+X", "+Y"): 8}


def _radiance_orientation(path: Path) -> int | None:
    """EXIF Orientation [1–8] of a Radiance HDR file's resolution string, or None if unreadable.

    References
    ----------
    .. [1] G. Ward, "The RADIANCE Picture File Format" (Radiance reference manual):
       "-Y N +X M" is the standard order; "+X M +Y N" stores columns from the left, bottom to top.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(65536)
    except OSError:
        return None
    end = head.find(b"\n\n")
    m = re.match(rb"\s*([-+][XY]) +\d+ +([-+][XY]) +\d+", head[end + 2:end + 80]) if end >= 0 else None
    if m is None:
        return None
    return _RADIANCE_ORIENTATION.get((m.group(1).decode(), m.group(2).decode()))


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

    with openable_path(p) as name:
        inp = oiio.ImageInput.open(name)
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


class WindowedMosaic:
    """The visible mosaic of a partial read: only the rectangles that were read are there.

    Slicing one of them (``m[y0:y0 + h, x0:x0 + w]`` inside a read window)
    returns its values; anything else raises, so code that would need pixels
    outside the regions fails loudly instead of reading wrong ones.

    Attributes
    ----------
    shape
        (height, width) of the visible frame [px].
    windows
        ((x, y, w, h), (h, w) uint16 array) of each rectangle read.
    """

    dtype = np.dtype(np.uint16)
    ndim = 2

    def __init__(self, shape: tuple[int, int], windows):
        self.shape = tuple(shape)
        self.windows = list(windows)

    def __getitem__(self, key):
        ys, xs = key
        for (x, y, w, h), a in self.windows:
            if (ys.step in (None, 1) and xs.step in (None, 1) and y <= ys.start and ys.stop <= y + h
                    and x <= xs.start and xs.stop <= x + w):
                return a[ys.start - y:ys.stop - y, xs.start - x:xs.stop - x]
        raise IndexError(f"pixels {key} were not read (partial read of {[r for r, _ in self.windows]})")


def read_raw_regions(path: str | Path, regions, *, coords: str = "viewer",
                     max_megapixels: float = 400.0, layout: RawLayout | None = None) -> Image:
    """Decode only the regions of a DNG that a solve measures (:mod:`sunshade.io.partial`).

    The :class:`Image` has everything :func:`read_image` gives for the file
    — levels, CFA phase, colour matrix, exposure, metadata, orientation and
    opcode lists — but its ``mosaic`` is a :class:`WindowedMosaic` holding
    only the regions' CFA-aligned sensor rectangles, with the same values
    LibRaw's full decode has there.

    Parameters
    ----------
    path
        The DNG [file path].
    regions
        ((name, (x, y, w, h)), ...) the ROIs a solve will measure [px].
    coords
        What the ROIs are in, "viewer" or "sensor" (:func:`sunshade.image.regions.place_roi`).
    max_megapixels
        As for :func:`read_image` [MP].
    layout
        The file's :func:`sunshade.io.partial.open_layout`, if already read.

    Returns
    -------
    Image

    Raises
    ------
    FullDecodeNeeded
        The file needs LibRaw (the message says why); nothing was read.
    UnreadableFileError, RegionError
        As :func:`read_image` and :func:`sunshade.image.regions.measure` raise them.
    """
    p = Path(path)
    _check_file(p)
    if image_kind(p) != "raw" or p.suffix.lower() != ".dng":
        raise FullDecodeNeeded("not a DNG")
    layout = layout or open_layout(p)
    # Read with the layout from the same open file; exifread where the TIFF reader gave up.
    tags = layout.tags if layout.tags is not None else read_metadata(p)
    info = layout.info
    if info is None:
        raise FullDecodeNeeded("the DNG's raw IFD tags cannot be read")
    _check_dng_cfa(tags, p)
    _check_dng_strips(tags, p)
    mp = layout.width * layout.height / 1e6
    if mp > max_megapixels:
        raise UnreadableFileError(
            f"declared frame is {layout.width}x{layout.height} ({mp:.0f} MP), over the "
            f"{max_megapixels:g} MP limit; raise --max-megapixels if the file is genuine", path=p)
    xyz_to_cam = dng_xyz_to_camera(tags)
    if xyz_to_cam is None:
        raise FullDecodeNeeded("no DNG ColorMatrix (LibRaw's tables give the matrix)")
    exposure = exposure_from_exif(tags)
    if "missing" in exposure.sources.values():
        raise FullDecodeNeeded("exposure incomplete in EXIF (LibRaw may know it)")
    black, white = layout.black, float(layout.white)
    if not np.all(black < white):
        raise FullDecodeNeeded("black level not below the white level")
    metadata = capture_metadata(tags)
    metadata.update(lens_metadata(tags))
    opcodes = None
    if info.opcode_lists:
        opcodes = dng_gain_field(info.opcode_lists, visible_origin=layout.origin,
                                 raw_shape=(layout.height, layout.width), active_area=info.active_area,
                                 cfa=True, has_linearization=bool(info.linearization_table))
    h, w = layout.shape
    img = Image(path=p, kind="raw", format="dng", width=w, height=h, unit=2,
                camera_to_xyz=np.linalg.inv(xyz_to_cam), matrix_source="DNG ColorMatrix",
                exposure=exposure, metadata=metadata, mosaic=None,
                pattern=layout.cfa.astype(np.int8), black=black, white=white,
                orientation=info.orientation if 1 <= info.orientation <= 8 else 1,
                orientation_source="TIFF Orientation (partial read)", opcodes=opcodes, dng=info)
    rects = [place_roi(roi, img, name=name, coords=coords).sensor for name, roi in regions]
    img.mosaic = WindowedMosaic((h, w), zip(rects, read_rects(layout, rects)))
    return img
