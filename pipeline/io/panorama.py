"""Reading an HDR panorama (latitude-longitude or fisheye) into scene-linear RGB through OpenImageIO.

Multi-resolution (mip-mapped) OpenEXR files are read at level 0; half-float
files are checked for values at the format's maximum (a clipped sun).
"""

from __future__ import annotations

from pathlib import Path

from sunshade.errors import UnreadableFileError
from sunshade.io.decode import read_image
from sunshade.io.formats import image_kind
from sunshade.io.native import openable_path

__all__ = [
    "read_panorama",
]


_HALF_MAX = 65504.0


def read_panorama(path, *, colourspace: str = "sRGB", max_megapixels: float = 400.0):
    """Read a panorama's level-0 RGB and the header facts the sky needs.

    Parameters
    ----------
    path
        HDR, EXR (a mip-mapped environment map is read at level 0), TIFF or PFM.
    colourspace
        RGB colourspace of the file (colour-science name; "sRGB" = BT.709).

    Returns
    -------
    tuple
        (:class:`sunshade.io.decode.Image`, dict with ``format`` (pixel type),
        ``up_direction`` ("y", "z" or None), ``format_max`` (largest value the
        pixel type holds, None for 32-bit float / RGBE), ``texture_format``).
    """
    if image_kind(Path(path)) == "raw":
        raise UnreadableFileError(
            "a RAW file is not a panorama; sky radiometry needs a scene-linear HDR latitude-longitude "
            "or fisheye image (EXR or Radiance HDR): merge the brackets into one first", path=path)
    img = read_image(path, max_megapixels=max_megapixels, colourspace=colourspace)
    if img.rgb is None:  # decoded as CFA data after all (a RAW file under another name)
        raise UnreadableFileError("is camera RAW data, not a panorama; sky radiometry needs a scene-linear "
                                  "HDR image (EXR or Radiance HDR)", path=path)
    info = {"format": None, "up_direction": None, "format_max": None, "texture_format": None}
    try:
        import OpenImageIO as oiio

        with openable_path(path) as name:
            inp = oiio.ImageInput.open(name)
        if inp is not None:
            try:
                spec = inp.spec()
                info["format"] = str(spec.format)
                up = spec.getattribute("oiio:updirection")
                info["up_direction"] = str(up).lower() if up else None
                tf = spec.getattribute("textureformat")
                info["texture_format"] = str(tf) if tf else None
            finally:
                inp.close()
    except ImportError:  # read_image already needed OpenImageIO; keep the header optional
        pass
    if img.clip_level is not None:
        info["format_max"] = float(img.clip_level)
    elif info["format"] == "half":
        info["format_max"] = _HALF_MAX
    if img.kind == "display":
        img.warnings.append(f"{Path(path).name} is display-referred: a panorama for sky radiometry "
                            "must be scene-linear HDR (EXR or Radiance HDR)")
    return img, info
