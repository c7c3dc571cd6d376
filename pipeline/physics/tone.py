r"""Tone curves: how display-referred code values (JPEG, 8-bit PNG/TIFF) map back to light.

A camera's JPEG is not the sRGB transfer function applied to scene light: its
picture style adds a toe, a shoulder and often a lift of the shadows, so
linearising it with the sRGB curve makes a shadow look far brighter relative
to the sunlit ground than it is, and k (and Ω) come out too small — the seed's
point about JPEGs.  ``--tone-curve`` names the decoding used:

* ``srgb`` (default): IEC 61966-2-1;
* ``gamma N`` (``gamma:2.2``, ``gamma-2.4``): :math:`V^N`;
* ``linear``: the code values are already linear;
* ``filmic``: the synthetic camera's curve (:func:`filmic_encode`), for tests;
* ``response``: a measured camera response, ``--response FILE`` (two columns,
  code value and relative linear exposure, e.g. from a grey-step chart or
  ``cv2.createCalibrateDebevec``), interpolated linearly and normalised so
  that the largest code maps to 1.

All curves here are numpy only (no colour-science import).

References
----------
.. [1] IEC 61966-2-1:1999, Multimedia systems and equipment — Colour
   measurement and management — Part 2-1: Default RGB colour space — sRGB.
.. [2] Reinhard, E. et al. "Photographic tone reproduction for digital
   images", ACM TOG 21 (2002) 267-276 (the extended operator used by
   :func:`filmic_encode`).
.. [3] Debevec, P., Malik, J. "Recovering high dynamic range radiance maps
   from photographs", SIGGRAPH 1997 (measuring a camera's response).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

__all__ = [
    "FILMIC_WHITE",
    "srgb_encode",
    "srgb_decode",
    "filmic_encode",
    "filmic_decode",
    "ToneCurve",
]



#: Default white point of :func:`filmic_encode` (scene value mapped to code 1) [1].
FILMIC_WHITE = 4.0


def srgb_encode(linear):
    """IEC 61966-2-1 encoding of linear values [1] in [0, 1] (clipped) to code values [1].

    Examples
    --------
    >>> round(float(srgb_encode(0.18)), 6)
    0.461356
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(code):
    """IEC 61966-2-1 decoding of code values [1] in [0, 1] (clipped) to linear values [1].

    Examples
    --------
    >>> round(float(srgb_decode(srgb_encode(0.18))), 12)
    0.18
    """
    v = np.clip(np.asarray(code, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


def filmic_encode(linear, *, white=FILMIC_WHITE, gain=2.0):
    """A camera-like tone curve: exposure gain, Reinhard shoulder, then sRGB.

    .. math:: y = \\frac{g x (1 + g x / w^2)}{1 + g x}, \\quad V = \\mathrm{sRGB}(y)

    The gain brightens mid-tones (as a camera's picture style does) and the
    shoulder compresses highlights so that :math:`g x = w` maps to code 1.

    Parameters
    ----------
    linear
        Scene-linear values [1], >= 0.
    white
        Scene value (after the gain) mapped to code 1 [1], > 1.
    gain
        Exposure gain before the curve [1], > 0.

    Returns
    -------
    numpy.ndarray
        Code values [1] in [0, 1].

    Examples
    --------
    >>> round(float(filmic_encode(2.0)), 12)  # g x = w: white
    1.0
    """
    x = np.maximum(np.asarray(linear, dtype=np.float64), 0.0) * gain
    y = x * (1.0 + x / (white * white)) / (1.0 + x)
    return srgb_encode(y)


def filmic_decode(code, *, white=FILMIC_WHITE, gain=2.0):
    """Exact inverse of :func:`filmic_encode` on [0, 1] [1].

    Examples
    --------
    >>> round(float(filmic_decode(filmic_encode(0.3))), 12)
    0.3
    """
    y = srgb_decode(code)
    # Solve x^2/w^2 + x (1 - y) - y = 0 for the positive root, written so that
    # nothing cancels as y -> 0.
    a = 1.0 / (white * white)
    b = 1.0 - y
    disc = np.sqrt(np.maximum(b * b + 4 * a * y, 0.0))
    x = 2 * y / (b + disc)
    return x / gain


@dataclass(frozen=True)
class ToneCurve:
    """A named decoding of display code values to relative linear light.

    Attributes
    ----------
    name
        ``"srgb"``, ``"gamma 2.2"``, ``"linear"``, ``"filmic"`` or ``"response <file>"``.
    decode
        Vectorised callable, code values [1] → linear values [1] (float32 out).
    """

    name: str
    decode: Callable[[np.ndarray], np.ndarray]

    def __call__(self, code):
        return np.asarray(self.decode(code), dtype=np.float32)


