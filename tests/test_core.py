"""Core pipeline pieces that need no synthetic scene: config, exposure,
colour matrices, decoding the real samples, and the CLI's error paths."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, sample

from sunshade import cli
from sunshade.app.config import load_config, merge_settings, parse_roi
from sunshade.errors import ConfigError, UsageError
from sunshade.image.exposure import Exposure, apply_overrides, exposure_from_exif

# --------------------------------------------------------------------- config


def test_settings_layering_defaults_config_flags(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[solve]\nsun_zenith = 30.0\nsun-sky-ratio = 250000\n")
    st = merge_settings(config=load_config(cfg), flags={"sun_zenith": 10.0, "iso": None})
    assert st.sun_zenith_deg == 10.0  # flag wins
    assert st.sun_sky_ratio == 250000.0  # config wins over default
    assert st.sky_view_factor == 1.0  # default


def test_config_unknown_key_names_it_and_suggests(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("sun_zenit = 30\n")
    with pytest.raises(ConfigError, match=r"unknown key 'sun_zenit'; did you mean 'sun_zenith'"):
        load_config(cfg)


@pytest.mark.parametrize("text, match", [
    ("sun_zenith = 95.0", r"'sun_zenith' must be in \[0, 90\)"),
    ("sun_sky_ratio = -1", r"'sun_sky_ratio' must be in \(0"),
    ("sun_sky_ratio = 'big'", r"'sun_sky_ratio' must be a number"),
    ("bootstrap = 1.5", r"'bootstrap' must be an integer"),
    ("lit_roi = '1,2,0,4'", r"positive size"),
    ("sun_zenith = [", r"not valid TOML"),
])
def test_config_bad_values(tmp_path, text, match):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text + "\n")
    with pytest.raises(ConfigError, match=match):
        load_config(cfg)


def test_shipped_levoy_config_is_the_seed():
    st = merge_settings(config=load_config(ROOT / "configs" / "levoy.toml"))
    assert (st.sun_sky_ratio, st.sun_zenith_deg, st.sky_view_factor) == (300000.0, 0.0, 1.0)


def test_parse_roi():
    assert parse_roi("1,2,3,4") == (1, 2, 3, 4)
    assert parse_roi([0, 0, 5, 5]) == (0, 0, 5, 5)
    for bad in ("1,2,3", "a,b,c,d", "1,2,-3,4", "-1,0,2,2"):
        with pytest.raises(UsageError):
            parse_roi(bad)


# --------------------------------------------------------------------- exposure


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


# --------------------------------------------------------------------- colour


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


# --------------------------------------------------------------------- real samples


@pytest.mark.samples
def test_gopro_dng_decodes_linear_with_dng_matrix():
    from sunshade.io.decode import read_image

    img = read_image(sample("gopro-hero6-walkway.dng"))
    assert img.kind == "raw" and img.unit == 2
    assert img.mosaic.shape == (3000, 4000) and img.mosaic.dtype == np.uint16
    assert img.white == 16383 and np.all(img.black == 0)
    assert img.matrix_source == "DNG ColorMatrix"  # rawpy's rgb_xyz_matrix is all zeros here
    assert sorted(img.pattern.ravel().tolist()) == [0, 1, 1, 2]
    # D65 white in camera space must map back to a white of luminance 1 (up to the matrix scale):
    # the Y row of camera->XYZ weights green most, and is positive overall.
    assert img.luminance_row[1] > 0 and img.luminance_row.sum() > 0
    e = img.exposure
    assert (e.exposure_time_s, e.f_number, e.iso) == (pytest.approx(1 / 455), pytest.approx(2.8), 100)
    assert img.metadata["gps_altitude_below_sea_level"] is True


@pytest.mark.samples
def test_gopro_matrix_agrees_with_libraw_color_matrix():
    """The brief's trap: rawpy's color_matrix with the daylight multipliers must give the same
    luminance weights (up to scale) as the DNG's own ColorMatrix interpolated to D65."""
    import rawpy

    from sunshade.image.colorimetry import SRGB_TO_XYZ
    from sunshade.io.decode import read_image

    img = read_image(sample("gopro-hero6-walkway.dng"))
    with rawpy.imread(str(sample("gopro-hero6-walkway.dng"))) as raw:
        cm = np.asarray(raw.color_matrix)[:3, :3]
        dwb = np.asarray(raw.daylight_whitebalance)[:3]
    lib = (SRGB_TO_XYZ @ cm @ np.diag(dwb))[1]
    ours = img.luminance_row
    np.testing.assert_allclose(lib / lib.sum(), ours / ours.sum(), atol=0.03)


@pytest.mark.samples
def test_blackmagic_dng_without_exposure_tags_warns_in_a_pair(capsys, tmp_path):
    p = str(sample("blackmagic-pocket4k-lake.dng"))
    other = tmp_path / "same frame.dng"  # a second name: a pair, not one image
    other.symlink_to(p)
    code = cli.run(["solve", p, str(other), "--lit-roi", "100,100,200,200", "--shadow-roi",
                    "100,100,200,200", "--json", "--bootstrap", "50", "--allow-no-sun"])
    out = capsys.readouterr().out
    assert code == 0
    d = json.loads(out)
    assert d["lit"]["exposure"]["sources"]["iso"] == "missing"
    assert any("ISO in the metadata" in w and "--iso" in w for w in d["warnings"])
    assert np.all(np.asarray(d["lit"]["mean_camera_rgb"]) > 0)


@pytest.mark.samples
def test_mipmapped_exr_reads_level_zero():
    from sunshade.io.decode import read_image

    img = read_image(sample("kerner-parking-latlong.exr"))
    assert (img.width, img.height) == (1024, 512) and img.rgb.shape == (512, 1024, 3)
    assert img.kind == "linear" and img.clip_level is None


@pytest.mark.samples
def test_exr_header_location_is_kept():
    from sunshade.io.decode import read_image

    img = read_image(sample("mt-tam-west.exr"))
    assert img.metadata["exr_latitude"] == pytest.approx(37.929, abs=1e-3)
    assert img.metadata["exr_longitude"] == pytest.approx(-122.579, abs=1e-3)


# --------------------------------------------------------------------- CLI errors


def _run(argv, capsys):
    code = cli.run(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_missing_file(tmp_path, capsys):
    code, _, err = _run(["solve", str(tmp_path / "nope.dng"), str(tmp_path / "nope2.dng")], capsys)
    assert code == 3 and "nope.dng: file not found" in err and "Traceback" not in err
    assert err.count("\n") == 1


def test_text_file_named_dng(tmp_path, capsys):
    f = tmp_path / "notes.dng"
    f.write_text("this is not a raw file\n" * 20)
    code, _, err = _run(["solve", str(f), str(f)], capsys)
    assert code == 3 and "notes.dng" in err and "RAW" in err and err.count("\n") == 1


def test_unsupported_extension(tmp_path, capsys):
    f = tmp_path / "x.docx"
    f.write_bytes(b"PK")
    code, _, err = _run(["solve", str(f), str(f)], capsys)
    assert code == 3 and "unsupported file type '.docx'" in err


def test_usage_errors(capsys):
    code, _, err = _run(["solve"], capsys)
    assert code == 2 and "IMAGE" in err
    code, _, err = _run(["solve", "a.dng", "--sun-zenith", "95"], capsys)
    assert code == 2 and "--sun-zenith must be in [0, 90)" in err
    code, _, err = _run(["solve", "a", "b", "c"], capsys)
    assert code == 2 and "one or two images" in err


def test_version_and_help(capsys):
    assert cli.run(["--version"]) == 0
    assert "sunshade 0.1.0" in capsys.readouterr().out
    assert cli.run(["solve", "--help"]) == 0
    assert "--sun-sky-ratio" in capsys.readouterr().out


def test_debug_shows_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sunshade", "solve", str(tmp_path / "x.dng"),
                        str(tmp_path / "y.dng"), "--debug"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_light_imports():
    """`sunshade --help` and `sunshade lab` must not import the heavy libraries."""
    heavy = ["rawpy", "OpenImageIO", "colour", "skimage", "matplotlib", "pvlib", "dask", "tifffile"]
    code = ("import sys, sunshade.cli as c\n"
            "c.build_parser(full=True)\n"
            f"print([m for m in {heavy!r} if m in sys.modules])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
