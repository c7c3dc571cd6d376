"""sunshade.app.plan: which stages run and which modules load, for each kind of input.

No test here runs anything: what a run really imports against its plan is tests/cli/test_solve.py's.
"""

from __future__ import annotations

import pytest

from sunshade.app.config import Settings, merge_settings
from sunshade.app.plan import make_plan
from sunshade.errors import UsageError


def _plan(inputs, requested=(), **settings):
    return make_plan(inputs, Settings(**settings), requested=requested)


def test_plan_raw_pair():
    p = _plan(["lit.dng", "shadow.dng"], requested={"json"})
    assert p.mode == "pair"
    assert p.runs("decode-raw") and p.runs("regions") and p.runs("bootstrap") and p.runs("report")
    for skipped in ("decode-rgb", "demosaic", "transfer-function", "colourspace", "segmentation",
                    "sky-model", "colour", "plot", "timing"):
        assert p.runs(skipped) is False, skipped
    assert "whole frame" in p.stage("regions").reason
    assert p.runs("solar-position") is None  # depends on the files' EXIF time and GPS
    assert {"OpenImageIO", "colour", "matplotlib", "scipy", "skimage"} <= p.modules_skipped
    assert "rawpy" in p.modules_needed
    # DNG tags come from the built-in TIFF reader; exifread only for other RAW containers.
    assert "exifread" in p.modules_skipped and "tifftags" in p.stage("decode-raw").reason
    assert "exifread" in _plan(["lit.cr3", "shadow.cr3"]).modules_needed
    assert p.as_dict()["stages"][0]["name"] == "decode-raw"


def test_plan_raw_with_rois_touches_only_the_rois():
    p = _plan(["frame.dng"], lit_roi=(0, 0, 100, 80), shadow_roi=(200, 0, 100, 80), sun_zenith_deg=30.0)
    assert p.mode == "single-roi"
    assert p.runs("segmentation") is False
    reason = p.stage("regions").reason
    assert "only the ROI pixels" in reason and "0,0,100,80" in reason and "200,0,100,80" in reason
    # A sun position given: no solar-position library.
    assert p.runs("solar-position") is False and "pvlib" in p.modules_skipped


@pytest.mark.parametrize(("falloff", "sums"), [
    ({}, "integer per-site sums of the uint16 mosaic (gain-weighted float64 sums where the DNG's GainMap"),
    ({"gainmap": False}, "integer per-site sums of the uint16 mosaic, rejection"),
    ({"flat": "flat.dng"}, "gain-weighted float64 per-site sums"),
    ({"lens_profile": "auto"}, "gain-weighted float64 per-site sums"),
])
def test_plan_says_when_a_falloff_makes_the_region_sums_float(falloff, sums):
    """A falloff correction weights each sample by its gain: the sums are no longer integers."""
    reason = _plan(["lit.dng", "shadow.dng"], lit_roi=(0, 0, 8, 8), shadow_roi=(8, 0, 8, 8),
                   **falloff).stage("regions").reason
    assert sums in reason, reason
    if falloff.get("flat") or falloff.get("lens_profile"):
        assert "integer" not in reason


def test_plan_single_raw_auto_segments_on_the_default_grid():
    p = _plan(["frame.dng"])
    assert p.mode == "single-auto" and p.runs("segmentation")
    # Before the header is read the frame size is unknown: the grid is chosen per frame.
    assert p.segment_scale is None and "coarsest grid" in p.stage("segmentation").reason
    assert _plan(["frame.dng"], segment_scale=2).segment_scale == 2
    # The segmentation's image primitives are scipy.ndimage's and scikit-image's (issue 14).
    assert {"scipy", "skimage"} <= set(p.stage("segmentation").modules)
    assert {"scipy", "skimage"}.isdisjoint(p.modules_skipped)
    assert p.runs("demosaic") is False


def test_recommended_segment_scale_keeps_enough_cells():
    from sunshade.app.plan import SEGMENT_MIN_CELLS, recommended_segment_scale

    assert [recommended_segment_scale(w, h) for w, h in ((640, 480), (3000, 2000), (6000, 4000),
                                                          (12000, 8000), (24000, 16000))] == [1, 2, 4, 8, 8]
    for w, h in ((3000, 2000), (6000, 4000), (4000, 3000)):
        s = recommended_segment_scale(w, h)
        assert (w // 2) * (h // 2) / s**2 >= SEGMENT_MIN_CELLS
    assert recommended_segment_scale(3000, 2000, unit=1) == 4  # RGB: one pixel per sample


def test_plan_exr_is_linear_and_needs_no_rawpy():
    p = _plan(["lit.exr", "shadow.exr"])
    assert p.runs("decode-rgb") and not p.runs("decode-raw")
    assert p.runs("transfer-function") is False and p.runs("colourspace") is False
    assert {"rawpy", "exifread", "colour"} <= p.modules_skipped
    # A named colourspace needs colour-science.
    q = _plan(["lit.exr", "shadow.exr"], colourspace="ACEScg")
    assert q.runs("colourspace") and "colour" in q.modules_needed


def test_plan_jpeg_is_linearised():
    p = _plan(["lit.jpg", "shadow.jpg"])
    assert p.runs("transfer-function")
    assert "approximate" in p.stage("transfer-function").reason
    assert "rawpy" in p.modules_skipped


@pytest.mark.parametrize("product, stage, module", [
    ("colour", "colour", "colour"), ("plot", "plot", "matplotlib"), ("time", "timing", None),
    ("demosaic", "demosaic", None)])
def test_plan_products_switch_their_stage_on(product, stage, module):
    off = _plan(["lit.dng", "shadow.dng"])
    on = _plan(["lit.dng", "shadow.dng"], requested={product})
    assert off.runs(stage) is False and on.runs(stage) is True
    if module:
        assert module in off.modules_skipped and module in on.modules_needed


def test_plan_colour_setting_counts_as_requested():
    assert _plan(["lit.dng", "shadow.dng"], colour=True).runs("colour")


def test_plan_rejects_bad_requests():
    with pytest.raises(UsageError):
        _plan(["a.dng", "b.dng", "c.dng"])
    with pytest.raises(UsageError):
        _plan(["a.dng"], requested={"hologram"})


def test_plan_metadata_decides_the_solar_position():
    with_gps = {"datetime_original": "2024:06:21 12:00:00", "gps_latitude_deg": 37.4,
                "gps_longitude_deg": -122.2}
    assert make_plan(["a.dng", "b.dng"], metadata=with_gps).runs("solar-position") is True
    assert make_plan(["a.dng", "b.dng"], metadata={}).runs("solar-position") is False


def test_unexpected_modules_reports_a_violation():
    p = _plan(["lit.dng", "shadow.dng"])
    assert p.unexpected_modules(["numpy", "rawpy"]) == []
    assert p.unexpected_modules(["numpy", "rawpy", "exifread"]) == ["exifread"]
    assert _plan(["lit.cr3", "shadow.cr3"]).unexpected_modules(["numpy", "rawpy", "exifread"]) == []
    assert p.unexpected_modules(["numpy", "colour.models", "matplotlib.pyplot"]) == ["colour", "matplotlib"]


def test_explain_says_where_the_capture_time_comes_from_and_what_it_costs():
    place = {"gps_latitude_deg": 37.4, "gps_longitude_deg": -122.2}
    dto = {"datetime_original": "2024:06:21 12:00:00"}
    cases = {"GPS UTC time stamps": {**place, "gps_time_utc": "2024-06-21T19:00:00+00:00"},
             "with its UTC offset": {**place, **dto, "offset_time_original": "-07:00"},
             "time zone of its GPS position (tzfpy": {**place, **dto}}
    for text, md in cases.items():
        stage = make_plan(["a.dng", "b.dng"], metadata=md).stage("solar-position")
        assert stage.run is True and text in stage.reason and "pvlib, import ~2 s" in stage.reason, stage
    off = make_plan(["a.dng", "b.dng"], merge_settings(flags={"utc_offset": "-07:00"}), metadata={**place, **dto})
    assert "--utc-offset" in off.stage("solar-position").reason
    none = make_plan(["a.dng", "b.dng"], metadata=dto).stage("solar-position")
    assert none.run is False and "zenith" in none.reason and "warning" in none.reason
