"""Write synthetic scenes to disk with their ground truth (``truth.json``).

:func:`make_pair` writes ``lit.*`` and ``shadow.*``; :func:`make_single`
writes ``frame.*`` plus the truth masks.  Both return the truth dictionary
that they also save as ``truth.json`` (written last, so a folder with a
``truth.json`` is complete).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sunshade.image.orient import to_viewer
from sunshade.synthetic import writers
from sunshade.synthetic.camera import CameraModel, exposure_truth, get_camera
from sunshade.synthetic.lens import apply_falloff, phone_gain_maps
from sunshade.synthetic.scene import SceneParams, render_pair, render_single

__all__ = [
    "FORMATS",
    "DEFAULT_CAMERA",
    "parse_formats",
    "make_pair",
    "make_single",
]


#: Output format -> file-name suffix.
FORMATS = {
    "dng": ".dng",
    "exr": ".exr",
    "exr-half": ".half.exr",
    "tiff": ".tif",
    "tiff-float": ".float.tif",
    "jpeg": ".jpg",
}


DEFAULT_CAMERA = "canon-eos-5d-mark-ii"


_VERSION = "sunshade-synthetic 1"


def parse_formats(formats) -> tuple[str, ...]:
    """Normalise ``"dng,exr"`` or an iterable to a tuple of known format names."""
    if isinstance(formats, str):
        formats = [f for f in formats.replace(" ", "").split(",") if f]
    aliases = {"jpg": "jpeg", "tif": "tiff", "tiff16": "tiff", "tiff32": "tiff-float",
               "exr16": "exr-half", "half": "exr-half"}
    out = []
    for f in formats:
        f = aliases.get(str(f).lower(), str(f).lower())
        if f not in FORMATS:
            raise ValueError(f"unknown format {f!r}; choose from {', '.join(FORMATS)}")
        if f not in out:
            out.append(f)
    if not out:
        raise ValueError("formats is empty; choose from " + ", ".join(FORMATS))
    return tuple(out)


def _camera(camera, cfa, bits):
    cam = camera if isinstance(camera, CameraModel) else get_camera(camera)
    return cam.with_options(cfa=cfa, bits=bits)


def _params(params, size, scene_options):
    if params is None:
        opts = dict(scene_options)
        if size is not None:
            opts["size"] = tuple(size)
        return SceneParams(**opts)
    if scene_options or size is not None:
        import dataclasses

        opts = dict(scene_options)
        if size is not None:
            opts["size"] = tuple(size)
        return dataclasses.replace(params, **opts)
    return params


def _write_frame(outdir: Path, stem: str, frame, camera, formats, *, neutral, meta) -> dict:
    files = {}
    attrs = writers.exposure_attributes(frame.exposure, datetime_original=meta["datetime_original"],
                                        offset_time=meta["offset_time"])
    attrs["Make"], attrs["Model"] = camera.make, camera.model
    orientation = meta.get("orientation", 1)
    if orientation != 1:
        attrs["Orientation"] = int(orientation)
    ops = None
    if meta.get("falloff_corner") is not None and meta.get("gainmap", True):
        ops = {2: writers.gain_map_opcodes(phone_gain_maps(frame.mosaic.shape, meta["falloff_corner"]))}
    rgb = None
    for fmt in formats:
        name = stem + FORMATS[fmt]
        path = outdir / name
        if fmt == "dng":
            writers.write_dng(path, frame.mosaic, camera, frame.exposure, as_shot_neutral=neutral,
                              datetime_original=meta["datetime_original"],
                              offset_time=meta["offset_time"], gps=meta["gps"], orientation=orientation,
                              opcode_lists=ops, tile=meta.get("dng_tile"),
                              compression=meta.get("dng_compression"))
        else:
            if rgb is None:
                rgb = frame.rgb(camera)
            if fmt == "exr":
                writers.write_exr(path, rgb, attributes=attrs)
            elif fmt == "exr-half":
                writers.write_exr(path, rgb, half=True, attributes=attrs)
            elif fmt == "tiff":
                writers.write_tiff(path, rgb, dtype="uint16", attributes=attrs)
            elif fmt == "tiff-float":
                writers.write_tiff(path, rgb, dtype="float32", attributes=attrs)
            elif fmt == "jpeg":
                writers.write_jpeg(path, rgb, attributes=attrs)
        files[fmt] = name
    return files


def _image_truth(frame, camera, noise, neutral, files) -> dict:
    e = frame.exposure
    mosaic = frame.mosaic
    return {
        **exposure_truth(e),
        "as_shot_neutral": [float(v) for v in neutral],
        "dn_per_camera_signal": camera.dn_per_signal(e),
        "electrons_per_dn": None if noise == "none" else camera.electrons_per_dn(e.iso, noise),
        "clipped_fraction": float(np.count_nonzero(mosaic >= camera.white_level)) / mosaic.size,
        "files": files,
    }


def _common_truth(kind, params, camera, noise, seed, meta, formats) -> dict:
    return {
        "kind": kind,
        "generator": _VERSION,
        "seed": seed,
        "image_size": {"width": params.width, "height": params.height},
        "camera": camera.as_dict(),
        "noise": {"mode": noise, "read_noise_e": 0.0 if noise == "none" else camera.read_noise_e,
                  "full_well_e": camera.full_well_e, "base_iso": camera.base_iso,
                  "quantisation": "round to integer DN", "clipping": [0, camera.white_level]},
        "formats": list(formats),
        "datetime_original": meta["datetime_original"],
        "offset_time_original": meta["offset_time"],
        "gps": meta["gps"],
        "orientation": meta.get("orientation", 1),
        "lens_falloff_corner": meta.get("falloff_corner"),
        "gainmap_written": bool(meta.get("falloff_corner") is not None and meta.get("gainmap", True)
                                and "dng" in formats),
        "rgb_encoding": ("exr/tiff: linear ITU-R BT.709 (D65, no white balance) = radiance RGB "
                         "[cd m-2] * exposure_scale_s / saturation_luminance_exposure, noise-free; "
                         "tiff uint16 = round(clip(value, 0, 1) * 65535); jpeg = sRGB-encoded 8-bit "
                         "of the clipped value; dng: noisy CFA mosaic [DN]"),
        "scene": params.as_dict(),
    }


def _setup(outdir, formats, camera, cfa, bits, params, size, scene_options, datetime_original,
           offset_time, gps, orientation=1, falloff_corner=None, gainmap=True, dng_tile=None,
           dng_compression=None):
    """The inputs every scene kind shares: folder, formats, camera, scene and capture metadata."""
    if int(orientation) not in range(1, 9):
        raise ValueError(f"orientation must be an EXIF Orientation 1..8, got {orientation!r}")
    if dng_tile is not None and (int(dng_tile) < 16 or int(dng_tile) % 16):
        raise ValueError(f"dng_tile must be a multiple of 16 px, got {dng_tile!r}")
    if dng_compression not in (None, "jpeg"):
        raise ValueError(f"dng_compression must be None or 'jpeg', got {dng_compression!r}")
    meta = {"datetime_original": writers.exif_datetime(datetime_original),
            "offset_time": offset_time, "gps": gps, "orientation": int(orientation),
            "falloff_corner": falloff_corner, "gainmap": gainmap,
            "dng_tile": None if dng_tile is None else int(dng_tile), "dng_compression": dng_compression}
    return (Path(outdir), parse_formats(formats), _camera(camera, cfa, bits),
            _params(params, size, scene_options), meta)


def make_pair(outdir, *, formats=("dng",), camera=DEFAULT_CAMERA, cfa: str | None = None,
              bits: int | None = None, size=None, noise: str = "iso", seed: int = 0,
              exposure=None, shadow_exposure=None, params=None,
              datetime_original: str = "2024-06-21 12:00:00", offset_time: str | None = "+00:00",
              gps: dict | None = None, orientation: int = 1, falloff_corner: float | None = None,
              gainmap: bool = True, dng_tile: int | None = None, dng_compression: str | None = None,
              **scene_options) -> dict:
    """Write a lit/shadow pair of the same target and its ``truth.json``.

    Parameters
    ----------
    outdir
        Output folder (created).
    formats
        Names from :data:`FORMATS` or a comma-separated string.
    camera
        Preset name in :data:`sunshade.synthetic.camera.CAMERAS` or a ``CameraModel``.
    cfa, bits
        Override the camera's CFA layout / bit depth [bit].
    size
        (width, height) [px]; default 640x480.
    noise
        ``"none"``, ``"low"`` or ``"iso"``.
    seed
        Random seed [1]; the output is a deterministic function of it.
    exposure, shadow_exposure
        :class:`sunshade.image.exposure.Exposure` or dict with ``exposure_time_s``
        [s], ``f_number`` [1], ``iso`` [1]; the shadow image defaults to the
        lit image's settings.
    params
        A :class:`sunshade.synthetic.scene.SceneParams`; ``scene_options`` override it.
    datetime_original, offset_time, gps
        Capture metadata, see :func:`sunshade.synthetic.writers.write_dng`.
    orientation
        EXIF Orientation [1–8] every file is written with (the pixels stay in
        sensor order; the truth masks are written as a viewer shows them).
    falloff_corner
        Lens falloff: the fraction of the centre's light reaching the corners
        (:func:`sunshade.synthetic.lens.relative_illumination`), or None for none.
    gainmap
        With ``falloff_corner``: write the four GainMaps that undo it in the DNG's OpcodeList2.
    dng_tile, dng_compression
        The DNG's layout: tiles of this side [px; a multiple of 16] instead of one strip, and
        None (uncompressed) or "jpeg" (lossless JPEG); see :func:`sunshade.synthetic.writers.write_dng`.
    **scene_options
        Fields of :class:`sunshade.synthetic.scene.SceneParams` (``sun_solid_angle_sr``,
        ``sun_sky_luminance_ratio``, ``sun_zenith_deg``, ``sky_view_factor``, ...).

    Returns
    -------
    dict
        The truth, as written to ``outdir/truth.json``.
    """
    outdir, formats, cam, p, meta = _setup(outdir, formats, camera, cfa, bits, params, size,
                                           scene_options, datetime_original, offset_time, gps,
                                           orientation, falloff_corner, gainmap, dng_tile, dng_compression)
    result = render_pair(p, cam, np.random.default_rng(seed), exposure=exposure,
                         shadow_exposure=shadow_exposure, noise=noise)
    if falloff_corner is not None:
        for k, fr in enumerate((result.lit, result.shadow)):
            apply_falloff(fr, falloff_corner)
            fr.expose(cam, noise=noise, rng=np.random.default_rng([seed, 11, k]))
    lit_neutral = cam.neutral(result.lit.light.E_sun_XYZ
                              + p.sky_view_factor_lit * result.lit.light.E_sky_XYZ)
    sh_neutral = cam.neutral(result.shadow.light.E_sky_XYZ)
    outdir.mkdir(parents=True, exist_ok=True)
    files_lit = _write_frame(outdir, "lit", result.lit, cam, formats, neutral=lit_neutral, meta=meta)
    files_sh = _write_frame(outdir, "shadow", result.shadow, cam, formats, neutral=sh_neutral, meta=meta)
    truth = _common_truth("pair", p, cam, noise, seed, meta, formats)
    truth.update(result.truth)
    truth["images"] = {
        "lit": _image_truth(result.lit, cam, noise, lit_neutral, files_lit),
        "shadow": _image_truth(result.shadow, cam, noise, sh_neutral, files_sh),
    }
    truth["files"] = sorted(list(files_lit.values()) + list(files_sh.values()) + ["truth.json"])
    writers.write_json(outdir / "truth.json", truth)
    return truth


def make_single(outdir, *, formats=("dng",), camera=DEFAULT_CAMERA, cfa: str | None = None,
                bits: int | None = None, size=None, noise: str = "iso", seed: int = 0,
                exposure=None, params=None, datetime_original: str = "2024-06-21 12:00:00",
                offset_time: str | None = "+00:00", gps: dict | None = None,
                save_visibility: bool = True, orientation: int = 1, falloff_corner: float | None = None,
                gainmap: bool = True, dng_tile: int | None = None, dng_compression: str | None = None,
                **scene_options) -> dict:
    """Write one frame with a cast shadow, its truth masks and ``truth.json``.

    Parameters
    ----------
    outdir, formats, camera, cfa, bits, size, noise, seed, params, datetime_original, offset_time, gps
        As in :func:`make_pair`.
    orientation, falloff_corner, gainmap, dng_tile, dng_compression
        As in :func:`make_pair`; the masks are written as a viewer shows the frame.
    exposure
        :class:`sunshade.image.exposure.Exposure` or dict.
    save_visibility
        Also save the float32 sun-visibility map as ``sun_visibility.npy``.
    **scene_options
        Fields of :class:`sunshade.synthetic.scene.SceneParams`, notably ``occluder``
        (``"blob"``, ``"pole"``, ``"edge"``), ``penumbra_px`` [px],
        ``albedo_gradient`` [1] and ``patch_albedo_factor`` [1].

    Returns
    -------
    dict
        The truth, as written to ``outdir/truth.json``; ``masks`` names the
        mask files (umbra: sun visibility 0, lit: visibility 1).
    """
    outdir, formats, cam, p, meta = _setup(outdir, formats, camera, cfa, bits, params, size,
                                           scene_options, datetime_original, offset_time, gps,
                                           orientation, falloff_corner, gainmap, dng_tile, dng_compression)
    result = render_single(p, cam, np.random.default_rng(seed), exposure=exposure, noise=noise)
    frame = result.frame
    if falloff_corner is not None:
        apply_falloff(frame, falloff_corner)
        frame.expose(cam, noise=noise, rng=np.random.default_rng([seed, 11]))
    neutral = cam.neutral(frame.light.E_sun_XYZ + p.sky_view_factor_lit * frame.light.E_sky_XYZ)
    outdir.mkdir(parents=True, exist_ok=True)
    files = _write_frame(outdir, "frame", frame, cam, formats, neutral=neutral, meta=meta)
    masks = {}
    for key, mask in (("umbra", result.umbra_mask), ("lit", result.lit_mask),
                      ("material", result.patch_mask)):
        if mask is None:
            continue
        mask = to_viewer(mask, orientation)  # as a viewer shows the frame
        writers.write_mask_png(outdir / f"{key}_mask.png", mask)
        writers.write_npy(outdir / f"{key}_mask.npy", mask)
        masks[f"{key}_png"] = f"{key}_mask.png"
        masks[f"{key}_npy"] = f"{key}_mask.npy"
    if save_visibility:
        writers.write_npy(outdir / "sun_visibility.npy", to_viewer(frame.sun_visibility, orientation))
        masks["sun_visibility_npy"] = "sun_visibility.npy"
    truth = _common_truth("single", p, cam, noise, seed, meta, formats)
    truth.update(result.truth)
    truth["occluder_polygon_px"] = [[float(x), float(y)] for x, y in result.polygon]
    truth["images"] = {"frame": _image_truth(frame, cam, noise, neutral, files)}
    truth["masks"] = masks
    truth["masks_orientation"] = "viewer"
    truth["files"] = sorted(list(files.values()) + list(masks.values()) + ["truth.json"])
    writers.write_json(outdir / "truth.json", truth)
    return truth
