"""The named models a user chooses by name: the fifteen CIE standard general skies and the tone curves.

Pure data and name grammar, without numpy, so that settings can be
validated (a config file, a batch manifest) before anything heavy loads.
The models themselves are :mod:`sunshade.physics.skymodel` and
:mod:`sunshade.physics.tone`.

References
----------
.. [1] CIE S 011/E:2003 (ISO 15469:2004), Spatial distribution of daylight —
   CIE standard general sky, Table 1 (gradation a, b and indicatrix c, d, e).
"""

from __future__ import annotations

import math
import re

from sunshade.errors import quote

__all__ = [
    "CIE_SKY_PARAMETERS",
    "CIE_SKY_DESCRIPTIONS",
    "SKY_ALIASES",
    "TONE_CURVES",
    "GAMMA_RANGE",
    "parse_sky",
    "parse_tone_spec",
]


#: (a, b, c, d, e) of the 15 CIE standard general skies (CIE S 011, Table 1):
#: six gradation groups (a, b) combined with six indicatrix groups (c, d, e).
CIE_SKY_PARAMETERS = {
    1: (4.0, -0.70, 0.0, -1.0, 0.00),
    2: (4.0, -0.70, 2.0, -1.5, 0.15),
    3: (1.1, -0.80, 0.0, -1.0, 0.00),
    4: (1.1, -0.80, 2.0, -1.5, 0.15),
    5: (0.0, -1.00, 0.0, -1.0, 0.00),
    6: (0.0, -1.00, 2.0, -1.5, 0.15),
    7: (0.0, -1.00, 5.0, -2.5, 0.30),
    8: (0.0, -1.00, 10.0, -3.0, 0.45),
    9: (-1.0, -0.55, 2.0, -1.5, 0.15),
    10: (-1.0, -0.55, 5.0, -2.5, 0.30),
    11: (-1.0, -0.55, 10.0, -3.0, 0.45),
    12: (-1.0, -0.32, 10.0, -3.0, 0.45),
    13: (-1.0, -0.32, 16.0, -3.0, 0.30),
    14: (-1.0, -0.15, 16.0, -3.0, 0.30),
    15: (-1.0, -0.15, 24.0, -2.8, 0.15),
}


CIE_SKY_DESCRIPTIONS = {
    1: "overcast, steep gradation, azimuthal uniformity (CIE standard overcast)",
    2: "overcast, steep gradation, slight brightening towards the sun",
    3: "overcast, moderately graded, azimuthal uniformity",
    4: "overcast, moderately graded, slight brightening towards the sun",
    5: "sky of uniform luminance",
    6: "partly cloudy, no gradation towards zenith, slight brightening towards the sun",
    7: "partly cloudy, no gradation towards zenith, brighter circumsolar region",
    8: "partly cloudy, no gradation towards zenith, distinct solar corona",
    9: "partly cloudy, with the obscured sun",
    10: "partly cloudy, with brighter circumsolar region",
    11: "white-blue sky with distinct solar corona",
    12: "CIE standard clear sky, low illuminance turbidity",
    13: "CIE standard clear sky, polluted atmosphere",
    14: "cloudless turbid sky with broad solar corona",
    15: "white-blue turbid sky with broad solar corona",
}


#: Names accepted by ``--sky`` besides ``uniform`` and ``cie-1`` ... ``cie-15``.
SKY_ALIASES = {
    "cie-overcast": 1,
    "cie-uniform": 5,
    "cie-clear": 12,
    "cie-polluted": 13,
    "cie-turbid": 14,
    "cie-white-blue": 15,
}


def parse_sky(text) -> int | None:
    """``"uniform"`` → None, ``"cie-N"`` or an alias → the CIE type N (1-15).

    Raises
    ------
    ValueError
        For any other name (the message lists the valid ones).
    """
    name = str(text).strip().lower().replace("_", "-").replace(" ", "-")
    if name == "uniform":
        return None
    if name in SKY_ALIASES:
        return SKY_ALIASES[name]
    if name.startswith("cie-") and name[4:].isdigit() and int(name[4:]) in CIE_SKY_PARAMETERS:
        return int(name[4:])
    raise ValueError(f"unknown sky {quote(text)}: use 'uniform', 'cie-1' ... 'cie-15' or one of "
                     f"{', '.join(SKY_ALIASES)}")


TONE_CURVES = ("srgb", "gamma N", "linear", "filmic", "response")


#: Exponents a ``gamma N`` tone curve may have [1].
GAMMA_RANGE = (1.0, 5.0)


def parse_tone_spec(spec) -> tuple[str, float | None]:
    """The tone curve a name asks for: ``(kind, gamma)``.

    Parameters
    ----------
    spec
        ``"srgb"`` (None too), ``"gamma N"`` (``gamma:2.2``, ``gamma-2.4``),
        ``"linear"``, ``"filmic"`` or ``"response"``.

    Returns
    -------
    tuple
        ``kind`` is one of ``"srgb"``, ``"gamma"``, ``"linear"``, ``"filmic"``,
        ``"response"``; ``gamma`` [1] is the exponent for ``"gamma"``, else None.

    Raises
    ------
    ValueError
        For an unknown name or a gamma outside :data:`GAMMA_RANGE`.

    Examples
    --------
    >>> parse_tone_spec("Gamma:2.2")
    ('gamma', 2.2)
    >>> parse_tone_spec(None)
    ('srgb', None)
    """
    name = str(spec or "srgb").strip().lower()
    if name in ("srgb", "s-rgb", "iec 61966-2-1"):
        return "srgb", None
    if name in ("linear", "filmic", "response"):
        return name, None
    # The separator is '-' (gamma-2.4) or any of space : = _ (gamma:2.2); the number keeps its
    # sign, so 'gamma:-2' is refused as out of range rather than read as gamma 2.
    m = re.fullmatch(r"gamma(?:-|[\s:=_]*)([-+]?[0-9.]+(?:e[-+]?[0-9]+)?|nan|[-+]?inf(?:inity)?)", name)
    if m:
        try:
            g = float(m.group(1))
        except ValueError:
            g = math.nan
        if not (GAMMA_RANGE[0] <= g <= GAMMA_RANGE[1]):
            raise ValueError(f"a gamma tone curve's exponent must be in [{GAMMA_RANGE[0]:g}, "
                             f"{GAMMA_RANGE[1]:g}], got {quote(m.group(1))}")
        return "gamma", g
    raise ValueError(f"unknown tone curve {quote(spec)}: use srgb, 'gamma N', linear, filmic or response")
