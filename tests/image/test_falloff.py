"""GainMap evaluation against a per-pixel transcription of the DNG SDK's loop (area, plane, pitch,
map spacing and origin, bilinear interpolation, edge clamping, MapPlanes), and the radial models."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.image.falloff import GainComponent, GainField, GainMap, RadialGain


def sdk_gain(m: GainMap, row: int, col: int, shape, plane: int) -> float:
    """One pixel's gain as ``dng_opcode_GainMap::ProcessArea`` computes it (1.0 where it does not touch).

    Written pixel by pixel from the SDK (dng_gain_map.cpp, dng_area_spec::Overlap), independently of
    the vectorised code under test.
    """
    h, w = shape
    if not (m.plane <= plane < m.plane + m.planes):
        return 1.0
    if m.bottom > m.top and m.right > m.left:
        if not (max(m.top, 0) <= row < min(m.bottom, h) and max(m.left, 0) <= col < min(m.right, w)):
            return 1.0
        if (row - m.top) % m.row_pitch or (col - m.left) % m.col_pitch:
            return 1.0
    mp = min(plane, m.map_planes - 1)

    def index(rel, origin, spacing, n):
        f = (rel - origin) / spacing
        if f <= 0.0:
            return 0, 0, 0.0
        if f >= n - 1:
            return n - 1, n - 1, 0.0
        i = int(math.floor(f))
        return i, i + 1, f - i

    r1, r2, fr = index((row + 0.5) / h, m.origin_v, m.spacing_v, m.points_v)
    c1, c2, fc = index((col + 0.5) / w, m.origin_h, m.spacing_h, m.points_h)
    g = m.gains[:, :, mp]
    top = g[r1, c1] * (1 - fc) + g[r1, c2] * fc
    bottom = g[r2, c1] * (1 - fc) + g[r2, c2] * fc
    return float(top * (1 - fr) + bottom * fr)


def random_map(rng, **kw) -> GainMap:
    pv, ph, mp = kw.pop("points", (4, 5, 2))
    base = dict(top=1, left=2, bottom=17, right=21, plane=1, planes=2, row_pitch=2, col_pitch=3,
                points_v=pv, points_h=ph, spacing_v=0.3, spacing_h=0.22, origin_v=0.1, origin_h=-0.05,
                gains=rng.uniform(0.8, 2.2, size=(pv, ph, mp)))
    base.update(kw)
    return GainMap(**base)


SHAPE = (20, 24)


@pytest.mark.parametrize("case", [
    {},                                                      # area, pitch 2x3, planes 1-2, 2 map planes
    {"top": 0, "left": 0, "bottom": 0, "right": 0},          # empty area: the whole image
    {"points": (1, 3, 1)},                                   # one point down: spacing/origin forced
    {"points": (3, 3, 1), "plane": 0, "planes": 3},          # MapPlanes 1 serves every plane
    {"origin_v": 0.45, "spacing_v": 0.05, "spacing_h": 2.0},  # clamped beyond the map on both sides
    {"top": -3, "left": 5, "bottom": 40, "right": 9, "row_pitch": 1, "col_pitch": 1},  # area beyond the image
])
def test_gain_map_matches_the_sdk_pixel_by_pixel(case):
    rng = np.random.default_rng(11)
    kw = dict(case)
    if kw.get("points", (0, 0))[0] == 1:
        kw.update(spacing_v=1.0, origin_v=0.0)  # what the parser sets for a one-point axis
    m = random_map(rng, **kw)
    fld = GainField("gainmap", (GainComponent(m, (0, 0), SHAPE),), cfa=False)
    rows, cols = np.arange(SHAPE[0]), np.arange(SHAPE[1])
    for plane in range(3):
        ours = fld.gain(rows, cols, plane=plane)
        ref = np.array([[sdk_gain(m, r, c, SHAPE, plane) for c in cols] for r in rows])
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
    if not case:  # the area, the pitch and the planes all bite
        g = fld.gain(rows, cols, plane=1)
        assert g[0].tolist() == [1.0] * SHAPE[1] and g[1, 3] == 1.0 and g[1, 2] != 1.0
        assert np.all(fld.gain(rows, cols, plane=0) == 1.0)


def test_stage_offset_and_cfa_planes():
    """OpcodeList2 acts in ActiveArea coordinates on one plane; OpcodeList3 per colour."""
    rng = np.random.default_rng(3)
    m = random_map(rng, plane=0, planes=1, row_pitch=1, col_pitch=1, top=0, left=0, bottom=0, right=0,
                   points=(3, 4, 3))
    stage = (30, 40)
    offset = (2, 6)  # visible row 0 is stage row 2
    rows, cols = np.arange(5, 12), np.arange(0, 9)
    two = GainField("gainmap", (GainComponent(m, offset, stage),), cfa=True)
    ref = np.array([[sdk_gain(m, r + 2, c + 6, stage, 0) for c in cols] for r in rows])
    np.testing.assert_allclose(two.gain(rows, cols, colour=2), ref, rtol=1e-12)  # colour ignored: one plane
    three = GainField("gainmap", (GainComponent(m, offset, stage, by_colour=True),), cfa=True)
    for colour in range(3):
        ref = np.array([[sdk_gain(m, r + 2, c + 6, stage, colour) for c in cols] for r in rows])
        np.testing.assert_allclose(three.gain(rows, cols, colour=colour), ref, rtol=1e-12)
    # A map on plane 1 of a one-plane CFA stage does nothing (the SDK stops at buffer.Planes()).
    p1 = GainField("gainmap", (GainComponent(random_map(rng, plane=1, planes=1), offset, stage),), cfa=True)
    assert np.all(p1.gain(rows, cols) == 1.0)


def test_opcode_list1_gain_scales_the_black_level_too():
    """OpcodeList1 multiplies stored values (black included): dark' = g (v - b) + (g - 1) b."""
    m = GainMap(0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 1.0, 1.0, 0.0, 0.0, np.full((1, 1, 1), 1.5))
    fld = GainField("gainmap", (GainComponent(m, (0, 0), (4, 4), on_stored=True),), cfa=True)
    stored, black = 1100.0, 100.0
    out = fld.corrected(np.array([[stored - black]]), black, [0], [0])
    assert out[0, 0] == pytest.approx(1.5 * stored - black)


def test_radial_models():
    h, w = 41, 61
    dng = RadialGain("dng", (0.5, 0.0, 0.0, 0.0, 0.0))
    g = dng.gain(np.arange(h), np.arange(w), (h, w))
    assert g.min() == pytest.approx(1.0, abs=1e-3) and g.max() == pytest.approx(1.5, abs=0.02)
    assert g[h // 2, w // 2] == g.min()
    lf = RadialGain("lensfun", (-0.3, 0.0, 0.0))
    g = lf.gain(np.arange(h), np.arange(w), (h, w))
    assert g[0, 0] == pytest.approx(1 / 0.7) and g[h // 2, w // 2] == pytest.approx(1.0)
