"""sunshade.physics.catalog: the CIE sky table and the names users choose skies by."""

from __future__ import annotations

import pytest

from sunshade.physics.skymodel import (
    CIE_SKY_PARAMETERS,
    parse_sky,
)


def test_cie_table_and_names():
    assert len(CIE_SKY_PARAMETERS) == 15
    assert CIE_SKY_PARAMETERS[12] == (-1.0, -0.32, 10.0, -3.0, 0.45)
    assert parse_sky("uniform") is None
    assert parse_sky("CIE-7") == 7 and parse_sky("cie-clear") == 12
    with pytest.raises(ValueError, match="unknown sky 'cie-16'"):
        parse_sky("cie-16")
