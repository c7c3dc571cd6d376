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

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from pipeline.errors import UsageError

__all__ = [
    "ToneCurve",
    "srgb_encode",
    "srgb_decode",
    "filmic_encode",
    "filmic_decode",
    "read_response",
    "parse_tone_curve",
    "TONE_CURVES",
]

TONE_CURVES = ("srgb", "gamma N", "linear", "filmic", "response")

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


def read_response(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a measured response: two columns, code value and relative linear value.

    Code values may be 0-1, 0-255 or 0-65535 (scaled by the largest power-of-two
    range that holds them); lines starting with ``#`` and a header line are
    skipped; commas, semicolons or whitespace separate the columns.

    Returns
    -------
    tuple of numpy.ndarray
        Codes [1] in [0, 1], strictly increasing, and linear values [1]
        normalised so that the last is 1.

    Raises
    ------
    UsageError
        Unreadable file, fewer than two rows, or a response that is not
        increasing.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{p}: cannot read the response file ({exc.strerror})") from None
    rows = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [x for x in re.split(r"[,;\s]+", line) if x]
        try:
            rows.append((float(parts[0]), float(parts[1])))
        except (ValueError, IndexError):
            if rows:
                raise UsageError(f"{p}: cannot read the line {line!r}; need two numbers "
                                 "(code value, linear value)") from None
    if len(rows) < 2:
        raise UsageError(f"{p}: a response needs at least two rows of 'code, linear value'")
    arr = np.asarray(rows, dtype=np.float64)
    codes, lin = arr[:, 0], arr[:, 1]
    if not (np.all(np.isfinite(arr)) and np.all(np.diff(codes) > 0) and np.all(np.diff(lin) > 0)):
        raise UsageError(f"{p}: code values and linear values must both be finite and strictly "
                         "increasing (a camera response is monotonic)")
    top = codes[-1]
    scale = 1.0 if top <= 1.0 else 255.0 if top <= 255.0 else 65535.0
    if codes[0] < 0 or top > scale:
        raise UsageError(f"{p}: code values must lie in 0-1, 0-255 or 0-65535")
    return codes / scale, lin / lin[-1]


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


def parse_tone_curve(spec, *, response=None) -> ToneCurve:
    """A :class:`ToneCurve` from ``--tone-curve`` (and ``--response``).

    Parameters
    ----------
    spec
        ``"srgb"``, ``"gamma N"`` (N in [1, 5]), ``"linear"``, ``"filmic"``
        or ``"response"``; None with a ``response`` file means ``"response"``.
    response
        Path of a measured response (for ``"response"``).

    Raises
    ------
    UsageError
        For an unknown name, a bad gamma or a missing response file.

    Examples
    --------
    >>> parse_tone_curve("gamma 2.2").name
    'gamma 2.2'
    >>> float(parse_tone_curve("gamma:2")(0.5))
    0.25
    """
    name = "response" if spec is None and response is not None else str(spec or "srgb").strip().lower()
    if name in ("srgb", "s-rgb", "iec 61966-2-1"):
        return ToneCurve("srgb", srgb_decode)
    if name == "linear":
        return ToneCurve("linear", lambda v: np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0))
    if name == "filmic":
        return ToneCurve("filmic", filmic_decode)
    m = re.fullmatch(r"gamma[\s:=_-]*([0-9.]+)", name)
    if m:
        try:
            g = float(m.group(1))
        except ValueError:
            g = math.nan
        if not (1.0 <= g <= 5.0):
            raise UsageError(f"--tone-curve gamma must be in [1, 5], got {m.group(1)!r}")
        return ToneCurve(f"gamma {g:g}",
                         lambda v: np.power(np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0), g))
    if name == "response":
        if response is None:
            raise UsageError("--tone-curve response needs --response FILE (code value, linear value)")
        codes, lin = read_response(response)
        return ToneCurve(f"response {Path(response).name}",
                         lambda v: np.interp(np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0),
                                             codes, lin))
    raise UsageError(f"unknown --tone-curve {spec!r}: use srgb, 'gamma N', linear, filmic or "
                     "response (with --response FILE)")
