"""``sunshade sky`` on RAW brackets: synthetic fisheye brackets with known answers.

The brackets are rendered through the synthetic camera (colour matrix, black
and white levels, shot and read noise, clipping) under CIE skies with a
true-size sun spread by the lens; the truth is integrated on a fine
latitude-longitude grid, independently of the lens grid the measurement uses.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sunshade.app.falloff import FalloffRequest
from sunshade.app.skyraw import BracketRequest, measure_bracket
from sunshade.errors import MetadataError, UnreadableFileError, UsageError
from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket

SMALL = {"width": 576, "height": 384}


def _run(tmp_path, spec, **req):
    paths, truth = render_sky_bracket(spec, tmp_path)
    kw = dict(projection=spec.projection, fov_deg=spec.fov_deg, nd_stops=truth["nd"],
              camera_tilt_deg=spec.tilt_deg, camera_azimuth_deg=spec.tilt_azimuth_deg)
    kw.update(req)
    return measure_bracket(paths, BracketRequest(**kw)), truth, paths


def _assert_done_when(m, truth):
    """The issue's targets: zenith within 0.3°, rho within 2 %, the sun's share within 1 %."""
    assert m.sun_found and not m.sun_clipped
    assert m.sun_zenith_deg == pytest.approx(truth["sun_zenith_deg"], abs=0.3)
    assert m.sun_azimuth_deg == pytest.approx(truth["sun_azimuth_deg"], abs=0.3 / math.sin(
        math.radians(max(truth["sun_zenith_deg"], 1.0))))
    assert m.sun_sky_luminance_ratio == pytest.approx(truth["sun_sky_luminance_ratio"], rel=0.02)
    assert m.sun_fraction == pytest.approx(truth["sun_fraction"], abs=0.01)


@pytest.mark.parametrize("zenith, sky_type", [(10.0, 5), (35.0, 12), (65.0, 12), (50.0, 5)])
def test_fisheye_bracket_meets_the_targets(tmp_path, zenith, sky_type):
    spec = SkyBracketSpec(**SMALL, sun_zenith_deg=zenith, sun_azimuth_deg=210.0, sky_type=sky_type,
                          frames=3, stops=3.0, seed=int(zenith))
    m, truth, paths = _run(tmp_path, spec)
    _assert_done_when(m, truth)
    assert m.sky_irradiance_horizontal == pytest.approx(truth["sky_irradiance_horizontal"], rel=0.01)
    assert m.sun_irradiance_horizontal == pytest.approx(truth["sun_irradiance_horizontal"], rel=0.01)
    d = m.to_dict()
    assert d["input"] == "raw bracket" and len(d["frames"]) == 3
    assert d["circle"]["source"] == "detected"
    assert d["circle"]["radius_px"] == pytest.approx(192.0, abs=0.5)
    # The ND frame carries the sun: most of the merged energy comes from it.
    nd_frame = d["frames"][-1]
    assert nd_frame["nd_stops"] == truth["nd_stops_shortest"] > 0
    assert sum(f["energy_share"] for f in d["frames"]) == pytest.approx(1.0, rel=1e-6)
    assert nd_frame["energy_share"] > 0.5
    assert d["frames"][0]["clipped_fraction"] > 0 and d["frames"][-1]["clipped_fraction"] == 0


@pytest.mark.parametrize("frames, stops", [(2, 4.0), (5, 1.0)])
def test_bracket_count_and_spacing(tmp_path, frames, stops):
    spec = SkyBracketSpec(**SMALL, frames=frames, stops=stops, seed=frames)
    m, truth, _ = _run(tmp_path, spec)
    _assert_done_when(m, truth)


def test_a_gap_between_the_sky_frame_and_the_nd_frame_is_warned(tmp_path):
    # Two frames, the second 14 stops down: the sky round the sun clips in the first and is
    # near black in the second.
    spec = SkyBracketSpec(**SMALL, frames=2, stops=1.0)
    m, truth, _ = _run(tmp_path, spec)
    assert m.to_dict()["bracket_gap_fraction"] > 1e-3
    assert any("gap" in w for w in m.warnings)
    # Still within the targets: the gap is small and unbiased, only noisy.
    _assert_done_when(m, truth)


@pytest.mark.parametrize("projection, fov", [("equidistant", 190.0), ("stereographic", 180.0)])
def test_other_projections(tmp_path, projection, fov):
    spec = SkyBracketSpec(**SMALL, projection=projection, fov_deg=fov)
    m, truth, _ = _run(tmp_path, spec)
    _assert_done_when(m, truth)
    # Beyond 180° the lens sees ground, which is no part of the sky.
    assert m.hemisphere_coverage == pytest.approx(1.0, abs=2e-3)


def test_tilted_camera_with_a_wide_lens(tmp_path):
    spec = SkyBracketSpec(**SMALL, projection="equidistant", fov_deg=220.0, tilt_deg=20.0,
                          tilt_azimuth_deg=135.0)
    m, truth, _ = _run(tmp_path, spec)
    _assert_done_when(m, truth)
    # Told the wrong tilt, the sun's direction is off by about the tilt.
    wrong, _, _ = _run(tmp_path / "wrong", spec, camera_tilt_deg=0.0)
    assert abs(wrong.sun_zenith_deg - truth["sun_zenith_deg"]) > 5


def test_gainmap_falloff_is_corrected(tmp_path):
    spec = SkyBracketSpec(**SMALL, falloff_corner=0.5)
    m, truth, _ = _run(tmp_path, spec)
    _assert_done_when(m, truth)
    assert m.to_dict()["falloff"]["source"] == "gainmap"
    raw, _, _ = _run(tmp_path / "off", spec, falloff=FalloffRequest(gainmap=False))
    err_on = abs(m.sky_irradiance_horizontal / truth["sky_irradiance_horizontal"] - 1)
    err_off = abs(raw.sky_irradiance_horizontal / truth["sky_irradiance_horizontal"] - 1)
    assert err_off > 0.04 and err_on < err_off / 8


def test_single_frame_with_a_clipped_sun_is_flagged(tmp_path):
    spec = SkyBracketSpec(**SMALL, frames=1, nd_stops=0.0)
    m, truth, _ = _run(tmp_path, spec)
    d = m.to_dict()
    assert d["input"] == "raw frame"
    assert d["sun_found"] and d["sun_clipped"] and d["sun_lower_bound"]
    assert any("clipped in every frame" in r for r in d["clip_reasons"])
    assert any("lower bound" in w for w in d["warnings"])
    # A lower bound indeed.
    assert d["sun_sky_luminance_ratio"] < truth["sun_sky_luminance_ratio"]
    assert d["sun_fraction"] < truth["sun_fraction"]


def test_clipped_sun_filled_from_the_measured_illuminance(tmp_path):
    spec = SkyBracketSpec(**SMALL, frames=2, stops=3.0, nd_stops=0.0, sky_level=0.02, noise="none")
    paths, truth = render_sky_bracket(spec, tmp_path)
    base = BracketRequest(projection="equisolid", fov_deg=180.0)
    m = measure_bracket(paths, base)
    assert m.sun_clipped and m.to_dict()["sun_lower_bound"]
    e_total = truth["sun_irradiance_horizontal"] + truth["sky_irradiance_horizontal"]
    filled = measure_bracket(paths, BracketRequest(projection="equisolid", measured_illuminance=e_total))
    assert not filled.to_dict()["sun_lower_bound"]
    assert filled.total_irradiance_horizontal == pytest.approx(e_total, rel=1e-9)
    assert filled.sun_fraction == pytest.approx(truth["sun_fraction"], abs=0.01)


def test_circle_given_and_rotation_to_north(tmp_path):
    spec = SkyBracketSpec(**SMALL, sun_azimuth_deg=100.0)
    paths, truth = render_sky_bracket(spec, tmp_path)
    req = BracketRequest(projection="equisolid", nd_stops=truth["nd"], circle=(288.0, 192.0, 192.0),
                         rotate_deg=30.0)
    m = measure_bracket(paths, req)
    assert m.to_dict()["circle"]["source"] == "--circle"
    # The top of the frame points 30° east of north: every azimuth turns by 30°.
    assert m.sun_azimuth_deg == pytest.approx(130.0, abs=0.5)


def test_bad_brackets(tmp_path):
    spec = SkyBracketSpec(**SMALL, frames=2)
    paths, truth = render_sky_bracket(spec, tmp_path / "a")
    other, _ = render_sky_bracket(SkyBracketSpec(width=384, height=256, frames=1), tmp_path / "b")
    req = BracketRequest(projection="equisolid")
    with pytest.raises(UsageError, match="same camera"):
        measure_bracket([paths[0], other[0]], req)
    with pytest.raises(UsageError, match="latlong"):
        measure_bracket(paths, BracketRequest(projection="latlong"))
    exr = tmp_path / "x.exr"
    from sunshade.synthetic.writers import write_exr

    write_exr(exr, np.ones((8, 8, 3), np.float32))
    with pytest.raises(UnreadableFileError, match="RAW"):
        measure_bracket([exr], req)


def test_exposure_from_the_flag_when_exif_has_none(tmp_path):
    spec = SkyBracketSpec(**SMALL, frames=2)
    paths, truth = render_sky_bracket(spec, tmp_path)
    # Strip the exposure time: a frame whose EXIF lost it must be given one.
    import dataclasses

    from sunshade.app import skyraw

    real = skyraw.read_image

    def no_time(p, **kw):
        img = real(p, **kw)
        img.exposure = dataclasses.replace(img.exposure, exposure_time_s=None)
        return img

    skyraw.read_image = no_time
    try:
        with pytest.raises(MetadataError, match="--exposure"):
            measure_bracket(paths, BracketRequest(projection="equisolid", nd_stops=truth["nd"]))
        times = dict(zip([p.name for p in paths], truth["exposure_times_s"]))
        m = measure_bracket(paths, BracketRequest(projection="equisolid", nd_stops=truth["nd"],
                                                  exposure_time_s=times))
    finally:
        skyraw.read_image = real
    _assert_done_when(m, truth)
    assert m.to_dict()["frames"][0]["exposure"]["sources"]


def test_a_linear_raw_dng_frame(tmp_path):
    # A LinearRaw DNG (camera RGB per pixel, black-subtracted by the decoder) is merged per channel.
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.writers import write_linear_dng

    h, w = 200, 300
    yy, xx = np.mgrid[0:h, 0:w]
    inside = (xx + 0.5 - 150) ** 2 + (yy + 0.5 - 100) ** 2 <= 100 ** 2
    stored = np.repeat(np.where(inside, 130, 100)[..., None], 3, axis=2).astype(np.uint16)
    stored[98:102, 148:152] = 60000  # the sun at the zenith, 2000x the sky
    path = write_linear_dng(tmp_path / "lin.dng", stored, get_camera("canon-eos-5d-mark-ii"),
                            Exposure(0.001, 8.0, 100.0), black=(100, 100, 100), white=(65535,) * 3)
    m = measure_bracket([path], BracketRequest(projection="equisolid"))
    d = m.to_dict()
    assert d["circle"]["source"] == "detected"
    assert d["circle"]["radius_px"] == pytest.approx(100.0, abs=0.5)
    assert d["tile_px"] == 1
    assert m.sun_found and m.sun_zenith_deg < 1.0


def test_damaged_frames_report_the_first_in_order_whichever_thread_decodes_them(tmp_path):
    """The frames other than the longest are decoded by whichever thread is free; the error
    raised is the first damaged frame's in the order given, as decoding them in turn would."""
    from sunshade.app import skyraw
    from sunshade.concurrency import limit_threads

    spec = SkyBracketSpec(**SMALL, frames=4)
    paths, truth = render_sky_bracket(spec, tmp_path)
    req = BracketRequest(projection=spec.projection, fov_deg=spec.fov_deg, nd_stops=truth["nd"])
    longest = skyraw._longest_by_exif(paths, req)
    assert longest is not None
    damaged = [p for i, p in enumerate(paths) if i != longest][1:]
    for p in damaged:
        data = Path(p).read_bytes()
        Path(p).write_bytes(data[: len(data) // 3])
    before = limit_threads(2)
    try:
        for _ in range(4):
            with pytest.raises(UnreadableFileError) as err:
                measure_bracket(paths, req)
            assert Path(damaged[0]).name in str(err.value)
            assert Path(damaged[1]).name not in str(err.value)
    finally:
        limit_threads(before)
