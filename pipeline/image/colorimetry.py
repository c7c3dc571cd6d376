"""Colorimetry: camera or file RGB → CIE XYZ, and luminance as the Y row of that matrix.

Luminance is the Y row of the camera's own camera→XYZ matrix: the green
channel, or an RGB average, weighs the bluer sky and the yellower sun
differently from the eye and gives a wrong ratio.  Linear sRGB/BT.709 input
uses a built-in matrix (:data:`SRGB_TO_XYZ`), so it never pays for importing
colour-science; any other named colourspace is looked up there.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "rgb_to_xyz_matrix",
    "camera_to_luminance",
    "SRGB_TO_XYZ",
]


def rgb_to_xyz_matrix(colourspace: str = "sRGB") -> tuple[np.ndarray, str]:
    """RGB→XYZ matrix of a named colourspace and a description of its source.

    "sRGB" (and its aliases) is answered from a constant without importing
    colour-science; any other name is looked up in colour-science's
    ``RGB_COLOURSPACES`` (e.g. "ACEScg", "ITU-R BT.2020", "Display P3").

    Parameters
    ----------
    colourspace
        The colourspace's name [text].

    Returns
    -------
    matrix : numpy.ndarray
        (3, 3) RGB→XYZ [1].
    source : str
        Where the matrix comes from [text].

    Raises
    ------
    ValueError
        A name colour-science does not know.
    """
    if colourspace.replace(" ", "").lower() in ("srgb", "rec709", "rec.709", "itu-rbt.709", "bt709",
                                                "linearsrgb", "lin_rec709"):
        return SRGB_TO_XYZ.copy(), "sRGB / ITU-R BT.709 primaries (D65)"
    import colour

    try:
        space = colour.RGB_COLOURSPACES[colourspace]
    except KeyError:
        names = sorted(k for k in colour.RGB_COLOURSPACES.keys() if k[:1].isalpha())
        raise ValueError(f"unknown colourspace '{colourspace}'; choose one of colour-science's "
                         f"RGB_COLOURSPACES, e.g. sRGB, ACEScg, ITU-R BT.2020 "
                         f"({len(names)} names)") from None
    return np.asarray(space.matrix_RGB_to_XYZ, dtype=np.float64), f"{space.name} (colour-science)"




def camera_to_luminance(rgb: np.ndarray, camera_to_xyz: np.ndarray) -> np.ndarray:
    """CIE Y of camera RGB: ``rgb @ camera_to_xyz[1]``.

    Parameters
    ----------
    rgb
        (..., 3) camera RGB.
    camera_to_xyz
        (3, 3) camera→XYZ matrix.

    Returns
    -------
    numpy.ndarray
        (...) luminance, in the dtype of ``rgb`` when it is floating point.
    """
    rgb = np.asarray(rgb)
    dtype = rgb.dtype if rgb.dtype.kind == "f" else np.float64
    return rgb @ np.asarray(camera_to_xyz[1], dtype=dtype)


#: Linear sRGB / ITU-R BT.709 (D65) to CIE XYZ as IEC 61966-2-1:1999 publishes it
#: (four decimals; the same array as colour-science's
#: ``RGB_COLOURSPACES['sRGB'].matrix_RGB_to_XYZ``, tested), kept here so linear
#: sRGB input never pays for importing colour-science.
SRGB_TO_XYZ = np.array(
    [
        [0.4124, 0.3576, 0.1805],
        [0.2126, 0.7152, 0.0722],
        [0.0193, 0.1192, 0.9505],
    ]
)
