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


def test_gain_of_rows_in_any_order():
    """Sorted rows broadcast each pair of map rows, rows in no order gather them: the same gains, bit
    for bit, and none for no rows."""
    rng = np.random.default_rng(4)
    m = random_map(rng, points=(40, 6, 1), spacing_v=1 / 39)
    shape = (400, 30)
    rows, cols = np.arange(400), np.arange(30)
    g = m.gain(rows, cols, shape, 1)
    order = rng.permutation(400)
    assert np.array_equal(m.gain(rows[order], cols, shape, 1), g[order])
    assert m.gain(rows[:0], cols, shape, 1).shape == (0, 30)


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


# ------------------------------------------------------------------ region sums without a gain per pixel


def reference_block_sums(fld, values, black, rows, cols, block, used, **where):
    """Per-block sums of :meth:`GainField.corrected` evaluated pixel by pixel (the reference)."""
    v = fld.corrected(values.astype(np.float64) - black, black, rows, cols, **where)
    if used is not None:
        v = np.where(used, v, 0.0)
    out = np.zeros((-(-v.shape[0] // block), -(-v.shape[1] // block)))
    np.add.at(out, (np.arange(v.shape[0])[:, None] // block, np.arange(v.shape[1])[None, :] // block), v)
    return out


def per_site_maps(rng, stage, points=(5, 7), pitch=2):
    """Four GainMaps, one per site of a 2x2 CFA tile, as a GoPro's or a phone's OpcodeList2 has."""
    return tuple(random_map(rng, top=i, left=j, bottom=stage[0], right=stage[1], plane=0, planes=1,
                            row_pitch=pitch, col_pitch=pitch, points=(*points, 1),
                            spacing_v=1 / (points[0] - 1), spacing_h=1 / (points[1] - 1),
                            origin_v=0.0, origin_h=0.0)
                 for i in range(2) for j in range(2))


def one_plane(rng, **kw) -> GainMap:
    """A pitch-1 map on plane 0; an axis of one point gets the spacing and origin the parser sets."""
    kw = {"plane": 0, "planes": 1, "row_pitch": 1, "col_pitch": 1, **kw}
    pv, ph, _ = kw.get("points", (4, 5, 2))
    if pv == 1:
        kw.update(spacing_v=1.0, origin_v=0.0)
    if ph == 1:
        kw.update(spacing_h=1.0, origin_h=0.0)
    return random_map(rng, **kw)


def _fields(rng):
    stage = (64, 90)
    whole = {"top": 0, "left": 0, "bottom": 0, "right": 0}
    four = per_site_maps(rng, stage)
    left = one_plane(rng, top=0, left=0, bottom=64, right=40)
    right = one_plane(rng, top=0, left=40, bottom=64, right=90)

    def field(*maps, offset=(0, 0), **kw):
        return GainField("gainmap", tuple(GainComponent(m, offset, stage, **kw) for m in maps))

    return {
        # separable: each site plane is touched by at most one map, or by maps on disjoint pixels
        "per-site maps, pitch 2": (field(*four, offset=(2, 6)), True),
        "MapPointsV = 1": (field(one_plane(rng, points=(1, 4, 1), **whole)), True),
        "MapPointsH = 1": (field(one_plane(rng, points=(3, 1, 1), **whole)), True),
        "MapPoints 1 x 1": (field(one_plane(rng, points=(1, 1, 1), **whole)), True),
        "area inside the frame": (field(one_plane(rng, top=5, left=3, bottom=23, right=31)), True),
        "pitch 3 across sites": (field(one_plane(rng, top=1, left=0, bottom=60, right=80, row_pitch=3,
                                                 col_pitch=3), offset=(1, 0)), True),
        "clamped beyond the map": (field(one_plane(rng, origin_v=0.45, spacing_v=0.05, spacing_h=2.0,
                                                   **whole)), True),
        "two maps side by side": (field(left, right), True),
        "OpcodeList3 per colour": (field(one_plane(rng, planes=3, points=(4, 5, 3), **whole), offset=(2, 6),
                                         by_colour=True), True),
        "RGB planes": (GainField("gainmap", (GainComponent(
            one_plane(rng, planes=3, points=(4, 5, 3), **whole), (0, 0), stage),), cfa=False), True),
        # not separable: evaluated pixel by pixel
        "overlapping maps": (field(left, one_plane(rng, **whole)), False),
        "radial": (GainField("lensfun", (GainComponent(RadialGain("lensfun", (-0.3, 0.05)), (0, 0), stage),)),
                   False),
        "OpcodeList1": (field(four[3], offset=(2, 6), on_stored=True), False),
    }


@pytest.mark.parametrize("name", list(_fields(np.random.default_rng(0))))
@pytest.mark.parametrize("block", [1, 5, 1000])
@pytest.mark.parametrize("masked", [False, True])
def test_corrected_block_sums_equal_the_per_pixel_gain(name, block, masked):
    """The separable sums agree with the per-pixel gain to float64 rounding, for every site of a
    2x2 CFA region at an odd offset, partial blocks, a rejection mask, every map shape."""
    rng = np.random.default_rng(5)
    fld, separable = _fields(np.random.default_rng(0))[name]
    y0, x0, hs, ws = 3, 5, 29, 41
    mosaic = rng.integers(0, 4096, size=(2 * hs + y0, 2 * ws + x0)).astype(np.uint16)
    used = rng.random((hs, ws)) > 0.2 if masked else None
    worst = 0.0
    for i in range(2):
        for j in range(2):
            rows, cols = y0 + i + 2 * np.arange(hs), x0 + j + 2 * np.arange(ws)
            values = mosaic[y0 + i::2, x0 + j::2][:hs, :ws]
            where = {"colour": (i + j) % 3, "plane": (i + 2 * j) % 3}
            parts = fld._separable_parts(rows, cols, where["plane"], where["colour"])
            assert (parts is not None) == separable
            ours = fld.corrected_block_sums(values, 64.0, rows, cols, block, used=used, **where)
            ref = reference_block_sums(fld, values, 64.0, rows, cols, block, used, **where)
            assert ours.shape == ref.shape
            worst = max(worst, float(np.max(np.abs(ours - ref) / np.maximum(np.abs(ref), 1.0))))
    assert worst < 1e-12


def test_corrected_block_sums_of_a_large_plane_are_the_same_on_two_threads():
    """A 12 MP frame's site plane (1500 x 2000): its rows of blocks split across two threads give the
    one-thread sums bit for bit, and a mask in a few bands (clipped highlights) masks only those."""
    from sunshade.concurrency import limit_threads

    rng = np.random.default_rng(7)
    stage = (3000, 4000)
    fld = GainField("gainmap", tuple(GainComponent(m, (0, 0), stage)
                                     for m in per_site_maps(rng, stage, points=(23, 23))))
    hs, ws = 1500, 2000
    values = rng.integers(0, 4096, size=(hs, ws)).astype(np.uint16)
    used = np.ones((hs, ws), dtype=bool)
    used[40:52, 100:900] = False  # a highlight: 12 rows of one band
    used[1203, 1999] = False
    rows, cols = 2 * np.arange(hs), 1 + 2 * np.arange(ws)
    before = limit_threads(1)
    try:
        one = fld.corrected_block_sums(values, 64.0, rows, cols, 87, used=used)
        limit_threads(2)
        two = fld.corrected_block_sums(values, 64.0, rows, cols, 87, used=used)
    finally:
        limit_threads(before)
    assert one.shape == (18, 23) and one.tobytes() == two.tobytes()
    ref = reference_block_sums(fld, values, 64.0, rows, cols, 87, used)
    np.testing.assert_allclose(two, ref, rtol=1e-12)
    # The masked samples are out of their blocks' sums (the reference without the mask differs there only).
    full = reference_block_sums(fld, values, 64.0, rows, cols, 87, None)
    differs = np.argwhere(~np.isclose(full, ref, rtol=1e-12, atol=0))
    assert sorted(map(tuple, differs.tolist())) == [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5), (0, 6), (0, 7),
                                                    (0, 8), (0, 9), (0, 10), (13, 22)]


def test_corrected_takes_the_gain_the_caller_has():
    """``gain=`` is the gain :meth:`GainField.gain` gives (not evaluated again); ``out=`` casts into it.
    An OpcodeList1 field evaluates its two parts itself: the product of both is not enough."""
    rng = np.random.default_rng(4)
    stage = (40, 60)
    maps = per_site_maps(rng, stage)
    fld = GainField("gainmap", tuple(GainComponent(m, (0, 0), stage) for m in maps))
    rows, cols = 1 + 2 * np.arange(20), 2 * np.arange(30)
    dark = rng.uniform(-5.0, 3000.0, (20, 30)).astype(np.float32)
    g = fld.gain(rows, cols)
    assert np.all(g != 1.0)  # the site's map touches every pixel
    np.testing.assert_array_equal(fld.corrected(dark, 64.0, rows, cols, gain=g), dark * g)
    np.testing.assert_array_equal(fld.corrected(dark, 64.0, rows, cols), dark * g)
    out = dark.copy()
    assert fld.corrected(out, 64.0, rows, cols, gain=g, out=out) is out
    np.testing.assert_array_equal(out, (dark * g).astype(np.float32))
    stored = GainField("gainmap", (GainComponent(maps[2], (0, 0), stage, on_stored=True),))
    g1 = stored.gain(rows, cols)
    expect = g1 * dark + (g1 - 1.0) * 64.0
    np.testing.assert_array_equal(stored.corrected(dark, 64.0, rows, cols, gain=np.ones_like(g1)), expect)


def test_corrected_block_sums_read_wide_planes_in_chunks():
    """A plane wider than a chunk is summed in row bands inside each block (the GoPro's 2000 columns)."""
    rng = np.random.default_rng(2)
    stage = (80, 9000)
    fld = GainField("gainmap", tuple(GainComponent(m, (0, 0), stage)
                                     for m in per_site_maps(rng, stage, points=(23, 23))))
    hs, ws = 40, 4500
    mosaic = rng.integers(0, 65535, size=(2 * hs, 2 * ws)).astype(np.uint16)
    for i, j in ((0, 0), (1, 1)):
        rows, cols = i + 2 * np.arange(hs), j + 2 * np.arange(ws)
        values = mosaic[i::2, j::2]
        ours = fld.corrected_block_sums(values, 512.0, rows, cols, 13)
        ref = reference_block_sums(fld, values, 512.0, rows, cols, 13, None)
        np.testing.assert_allclose(ours, ref, rtol=1e-12)
        # The gains are not trivially 1: the map moves the sums.
        plain = reference_block_sums(GainField("none", ()), values, 512.0, rows, cols, 13, None)
        assert np.max(np.abs(ref / plain - 1)) > 0.05
