"""sunshade.physics.tone: the sRGB and filmic curves (and io.response's parser that names them)."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.errors import UsageError
from sunshade.io.response import parse_tone_curve
from sunshade.physics.tone import filmic_decode, filmic_encode, srgb_decode


def test_tone_curves():

    colour = pytest.importorskip("colour")
    v = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_decode(v), colour.cctf_decoding(v, function="sRGB"), atol=1e-12)
    x = np.geomspace(1e-4, 2.0, 50)
    np.testing.assert_allclose(filmic_decode(filmic_encode(x)), x, rtol=1e-10)
    assert float(parse_tone_curve("gamma 2.2")(0.5)) == pytest.approx(0.5 ** 2.2, rel=1e-6)
    with pytest.raises(UsageError):
        parse_tone_curve("gamma 9")
    with pytest.raises(UsageError, match="--response"):
        parse_tone_curve("response")
