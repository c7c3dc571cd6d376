"""Writing a merged sky as scene-linear OpenEXR, with its colourspace and projection in the header.

The merged bracket is in the camera's RGB; it is written in linear
ITU-R BT.709 / sRGB primaries (D65 white), the colourspace OpenColorIO calls
``lin_rec709_scene`` (``lin_rec709``; ``Linear Rec.709 (sRGB)`` in ACES configs), in cd m⁻², as
32-bit float.  The header names the colourspace (``oiio:ColorSpace`` and the
standard ``chromaticities``) and how the pixels map to directions:
``sunshade:projection``, ``sunshade:fov_deg``, the image circle, the
camera's tilt and the azimuth of the top of the frame — what Radiance
(``fisheye`` views), Blender (a fisheye panoramic camera) or another tool
needs to place the pixels on the sky.

References
----------
.. [1] OpenEXR, "Standard Attributes": ``chromaticities``, ``whiteLuminance``.
.. [2] OpenColorIO 2 built-in colourspace ``lin_rec709_scene``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sunshade.errors import UnreadableFileError
from sunshade.image.colorimetry import SRGB_TO_XYZ
from sunshade.io.atomic import atomic_path

__all__ = [
    "REC709_CHROMATICITIES",
    "camera_to_rec709",
    "write_sky_exr",
]


#: (red x, y, green x, y, blue x, y, white x, y) of linear BT.709 with a D65 white.
REC709_CHROMATICITIES = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)


def camera_to_rec709(rgb, camera_to_xyz) -> np.ndarray:
    """Camera RGB → linear BT.709 RGB through XYZ [same units], float32 (H, W, 3)."""
    m = np.linalg.solve(SRGB_TO_XYZ, np.asarray(camera_to_xyz, dtype=np.float64))
    return (np.asarray(rgb, dtype=np.float32) @ m.T.astype(np.float32)).astype(np.float32)


def write_sky_exr(path, rgb, camera_to_xyz, meas) -> Path:
    """Write a merged bracket as an OpenEXR in linear BT.709 with its projection.

    Parameters
    ----------
    path
        Destination ``.exr``.
    rgb
        (H, W, 3) camera RGB [cd m⁻²].
    camera_to_xyz
        (3, 3) camera RGB → XYZ [1].
    meas
        The :class:`sunshade.app.sky.SkyMeasurement` (projection, field of
        view, circle, tilt and rotation for the header).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    UnreadableFileError
        The file cannot be written (exit 3).
    """
    import OpenImageIO as oiio

    px = np.ascontiguousarray(camera_to_rec709(rgb, camera_to_xyz))
    h, w = px.shape[:2]
    spec = oiio.ImageSpec(w, h, 3, oiio.FLOAT)
    spec.channelnames = ("R", "G", "B")
    extra = meas.bracket or {}
    circle = extra.get("circle") or {}
    tile = float(extra.get("tile_px", 1))
    attrs = {
        "oiio:ColorSpace": "lin_rec709_scene",
        "sunshade:units": "cd/m^2",
        "sunshade:projection": meas.projection,
        "sunshade:fov_deg": float(meas.fov_deg),
        "sunshade:rotate_deg": float(meas.rotate_deg),
        "sunshade:camera_tilt_deg": float(extra.get("camera_tilt_deg", 0.0)),
        "sunshade:camera_azimuth_deg": float(extra.get("camera_azimuth_deg", 0.0)),
        "sunshade:azimuth_convention": "top of the frame at rotate_deg; azimuth grows counter-clockwise "
                                       "in the image (clockwise seen from above)",
        "sunshade:pixel_of_camera_px": tile,
    }
    if "cx_px" in circle:
        # In this file's pixels (one per CFA tile of the camera frame).
        attrs["sunshade:circle_cx_px"] = float(circle["cx_px"]) / tile
        attrs["sunshade:circle_cy_px"] = float(circle["cy_px"]) / tile
        attrs["sunshade:circle_radius_px"] = float(circle["radius_px"]) / tile
    for key, value in attrs.items():
        spec.attribute(key, value)
    spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), REC709_CHROMATICITIES)
    spec.attribute("compression", "zip")
    path = Path(path)
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create("openexr")
        if out is None or not out.open(str(tmp), spec):
            raise UnreadableFileError(f"cannot write the HDR ({oiio.geterror()})", path=path)
        ok = out.write_image(px)
        out.close()
        if not ok:
            raise UnreadableFileError(f"cannot write the HDR ({out.geterror()})", path=path)
    return path
