"""sunshade.image.exposure: exposure normalisation, its sources and its validation."""

from __future__ import annotations

import pytest

from sunshade.image.exposure import Exposure, apply_overrides, exposure_from_exif


def test_exposure_scale_and_sources():
    e = exposure_from_exif({"EXIF ExposureTime": [0.01], "EXIF FNumber": [8.0],
                            "EXIF ISOSpeedRatings": [200]})
    assert e.scale == pytest.approx(64 / (0.01 * 200))
    assert e.sources == {"exposure_time_s": "exif", "f_number": "exif", "iso": "exif"}
    e2 = apply_overrides(e, {"iso": 400.0})
    assert e2.iso == 400.0 and e2.sources["iso"] == "flag"
    # The JSON keeps its keys: the settings' names under "sources".
    d = e2.as_dict()
    assert d["exposure_time_s"] == 0.01 and d["scale"] == pytest.approx(64 / (0.01 * 400))
    assert d["sources"] == {"exposure_time": "exif", "f_number": "exif", "iso": "flag"}


def test_exposure_validates_given_values_and_has_one_scale():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="f_number must be a finite number > 0"):
            Exposure(exposure_time_s=0.01, f_number=bad, iso=100.0)
    assert Exposure().missing == ["exposure_time_s", "f_number", "iso"]
    e = Exposure(exposure_time_s=1 / 250, f_number=5.6, iso=320)
    # scale turns a raw value into luminance; luminance_exposure_s is its reciprocal
    # (what the synthetic camera multiplies luminance by), computed directly.
    assert e.scale == pytest.approx(5.6 ** 2 / (320 / 250))
    assert e.luminance_exposure_s == (1 / 250) * 320 / 5.6 ** 2
    assert e.scale * e.luminance_exposure_s == pytest.approx(1.0, rel=1e-15)


def test_libraw_iso_zero_is_missing():
    class Other:
        iso_speed = 0.0
        shutter_speed = 0.004
        aperture = 5.6

    e = exposure_from_exif({}, libraw_other=Other())
    assert e.iso is None and e.sources["iso"] == "missing"
    assert e.exposure_time_s == 0.004 and e.sources["exposure_time_s"] == "libraw"


def test_equal_settings_cancel():
    a = Exposure(0.01, 4.0, 100.0)
    b = Exposure(0.04, 8.0, 100.0)  # 4x time, 4x N^2: same scale
    assert a.scale == pytest.approx(b.scale)
