"""Tone curves from the user's words: ``--tone-curve`` and a measured ``--response FILE``.

The curve grammar is :func:`sunshade.physics.catalog.parse_tone_spec` and
the curves themselves :mod:`sunshade.physics.tone`; this module reads the
response table (two columns: code value, relative linear value) and builds
the :class:`~sunshade.physics.tone.ToneCurve` a display-referred image is
decoded with.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from sunshade.errors import UsageError, quote
from sunshade.physics.catalog import parse_tone_spec
from sunshade.physics.tone import ToneCurve, filmic_decode, srgb_decode

__all__ = [
    "read_response",
    "parse_tone_curve",
]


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
        raise UsageError(f"cannot read the response file ({exc.strerror})", path=p) from None
    except UnicodeDecodeError:  # an image or other binary file given as --response
        raise UsageError("is not a response table (not text); give a text file of 'code value, linear "
                         "value' rows", path=p) from None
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
                raise UsageError(f"cannot read the line {quote(line)}; need two numbers "
                                 "(code value, linear value)", path=p) from None
    if len(rows) < 2:
        raise UsageError("a response needs at least two rows of 'code, linear value'", path=p)
    arr = np.asarray(rows, dtype=np.float64)
    codes, lin = arr[:, 0], arr[:, 1]
    if not (np.all(np.isfinite(arr)) and np.all(np.diff(codes) > 0) and np.all(np.diff(lin) > 0)):
        raise UsageError("code values and linear values must both be finite and strictly "
                         "increasing (a camera response is monotonic)", path=p)
    if lin[0] < 0:
        raise UsageError(f"linear values must be >= 0 (light is not negative), got {lin[0]:g}", path=p)
    top = codes[-1]
    scale = 1.0 if top <= 1.0 else 255.0 if top <= 255.0 else 65535.0
    if codes[0] < 0 or top > scale:
        raise UsageError("code values must lie in 0-1, 0-255 or 0-65535", path=p)
    return codes / scale, lin / lin[-1]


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
    if spec is None and response is not None:
        spec = "response"
    try:
        kind, gamma = parse_tone_spec(spec)
    except ValueError as exc:
        raise UsageError(f"--tone-curve: {exc}") from None
    if kind == "srgb":
        return ToneCurve("srgb", srgb_decode)
    if kind == "linear":
        return ToneCurve("linear", lambda v: np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0))
    if kind == "filmic":
        return ToneCurve("filmic", filmic_decode)
    if kind == "gamma":
        return ToneCurve(f"gamma {gamma:g}",
                         lambda v: np.power(np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0), gamma))
    if response is None:
        raise UsageError("--tone-curve response needs --response FILE (code value, linear value)")
    codes, lin = read_response(response)
    return ToneCurve(f"response {Path(response).name}",
                     lambda v: np.interp(np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0), codes, lin))
