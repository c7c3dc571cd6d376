"""DNG opcode lists: parsing, and GainMaps in OpcodeList1 (stored values, black included) and
OpcodeList3 (per colour, after demosaic) giving Ω within 1 % where the lens passes 0.65 of the
centre's light to the shadow."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import Settings
from sunshade.app.solve import solve
from sunshade.image.falloff import GainMap
from sunshade.io.opcodes import dng_gain_field, parse_opcode_list
from sunshade.synthetic import writers
from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
from sunshade.synthetic.lens import phone_gain_maps, relative_illumination
from sunshade.synthetic.make import DEFAULT_CAMERA
from tests.app.test_falloff import CORNER, SCENE, centre_and_corner_rois


def test_parse_round_trip():
    gains = np.arange(12, dtype=np.float64).reshape(2, 3, 2) / 10 + 1
    buf = writers.gain_map_opcodes([{"top": 1, "left": 0, "bottom": 9, "right": 8, "plane": 1, "planes": 2,
                                     "row_pitch": 2, "col_pitch": 4, "gains": gains,
                                     "spacing": (0.5, 0.25), "origin": (0.1, -0.2)}])
    (op,) = parse_opcode_list(buf, 2)
    m = op.gain
    assert op.name == "GainMap" and op.optional and isinstance(m, GainMap)
    assert (m.top, m.left, m.bottom, m.right) == (1, 0, 9, 8)
    assert (m.plane, m.planes, m.row_pitch, m.col_pitch) == (1, 2, 2, 4)
    assert (m.points_v, m.points_h, m.map_planes) == (2, 3, 2)
    assert (m.spacing_v, m.spacing_h, m.origin_v, m.origin_h) == (0.5, 0.25, 0.1, -0.2)
    np.testing.assert_allclose(m.gains, gains, rtol=1e-7)


def test_damaged_lists_are_reported_not_applied():
    with pytest.raises(ValueError, match="truncated|past the end"):
        parse_opcode_list(writers.gain_map_opcodes([{"gains": np.ones((2, 2))}])[:-8], 2)
    bad = struct.pack(">I", 1) + struct.pack(">4I", 9, 0x01030000, 1, 8) + b"\0" * 8
    rep = dng_gain_field({2: bad, 1: b"\0\0"}, visible_origin=(0, 0), raw_shape=(8, 8),
                         active_area=(0, 0, 8, 8), cfa=True)
    assert rep.field is None and rep.applied == ()
    assert rep.not_applied == ("OpcodeList1 unreadable (opcode list shorter than its count)",
                               "OpcodeList2 GainMap (damaged parameters)")


@pytest.fixture(scope="module")
def vignetted(tmp_path_factory):
    """A frame whose lens passes CORNER of the centre's light to the corners, with no opcodes."""
    d = tmp_path_factory.mktemp("vignetted")
    truth = synthetic.make_single(d, falloff_corner=CORNER, gainmap=False, **SCENE)
    import rawpy

    with rawpy.imread(str(d / "frame.dng")) as raw:
        mosaic = raw.raw_image_visible.astype(np.float64)
    return d, truth, mosaic


def solve_with(path, d, truth):
    lit_roi, sh_roi = centre_and_corner_rois(d)
    st = Settings(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0, bootstrap=0)
    return solve(path, settings=st, truth=truth)


def test_opcode_list1_gain_map(vignetted, tmp_path):
    """OpcodeList1 acts on the stored values: a camera that writes it stores ri (dark + black)."""
    d, truth, mosaic = vignetted
    cam = get_camera(DEFAULT_CAMERA)
    black = np.empty(mosaic.shape)
    for site in range(4):
        dy, dx = divmod(site, 2)
        black[dy::2, dx::2] = cam.black_per_site[site]
    ri = relative_illumination(mosaic.shape, CORNER)
    stored = np.rint(mosaic - black * (1 - ri)).astype(np.uint16)  # mosaic = black + ri dark
    ops = {1: writers.gain_map_opcodes(phone_gain_maps(mosaic.shape, CORNER, points=33))}
    p = writers.write_dng(tmp_path / "list1.dng", stored, cam, DEFAULT_EXPOSURE, opcode_lists=ops)
    sol = solve_with(p, d, truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    assert sol.to_dict()["falloff"]["lit"]["opcodes"]["applied"][0].startswith("OpcodeList1 GainMap x4")
    assert sol.shadow.falloff_gain > 1.4


def test_opcode_list3_gain_map_per_colour(vignetted, tmp_path):
    """OpcodeList3 acts after demosaic: one map with Planes 3 and MapPlanes 1 scales every colour."""
    d, truth, mosaic = vignetted
    cam = get_camera(DEFAULT_CAMERA)
    h, w = mosaic.shape
    (one,) = [m for m in phone_gain_maps(mosaic.shape, CORNER, points=33) if m["top"] == m["left"] == 0]
    maps = [dict(one, top=0, left=0, bottom=h, right=w, row_pitch=1, col_pitch=1, plane=0, planes=3)]
    p = writers.write_dng(tmp_path / "list3.dng", mosaic.astype(np.uint16), cam, DEFAULT_EXPOSURE,
                          opcode_lists={3: writers.gain_map_opcodes(maps)})
    sol = solve_with(p, d, truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    applied = sol.to_dict()["falloff"]["lit"]["opcodes"]["applied"]
    assert applied == ["OpcodeList3 GainMap (gains 1.000-1.818)"]
    # Maps on planes 0 and 2 only: the green sites keep their falloff, and k moves off.
    rb = [dict(maps[0], plane=c, planes=1) for c in (0, 2)]
    p2 = writers.write_dng(tmp_path / "list3rb.dng", mosaic.astype(np.uint16), cam, DEFAULT_EXPOSURE,
                           opcode_lists={3: writers.gain_map_opcodes(rb)})
    part = solve_with(p2, d, truth)
    assert part.truth["sun_solid_angle_error_percent"] > 10
