"""sunshade.image.colorimetry: camera/file RGB → XYZ matrices against colour-science."""

from __future__ import annotations

import numpy as np
import pytest


def test_srgb_matrix_matches_colour_science():
    import colour

    from sunshade.image.colorimetry import SRGB_TO_XYZ

    np.testing.assert_allclose(SRGB_TO_XYZ, colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ,
                               rtol=0, atol=1e-12)


def test_other_colourspace_from_colour_science():
    from sunshade.image.colorimetry import rgb_to_xyz_matrix

    m, src = rgb_to_xyz_matrix("ACEScg")
    assert m[1].sum() == pytest.approx(1.0, abs=1e-6) and "ACEScg" in src
    with pytest.raises(ValueError, match="unknown colourspace"):
        rgb_to_xyz_matrix("NoSuchSpace")
