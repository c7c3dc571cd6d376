"""``sunshade sky`` end to end: JSON, plot, rotation, fisheye flags and usage errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sunshade.app.sky import JSON_KEYS
from sunshade.errors import EXIT_UNREADABLE, EXIT_USAGE
from sunshade.physics.skygrid import (
    fisheye_grid,
)
from tests.conftest import sample


@pytest.mark.samples
def test_cli_json_and_plot(tmp_path, capsys):
    from sunshade.cli import run

    out = tmp_path / "sky.png"
    code = run(["sky", str(sample("rooitou-park-sky-1k.hdr")), "--json", "--plot", str(out)])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in JSON_KEYS:
        assert key in d
    assert d["sun_sky_luminance_ratio"] > 1e4
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code = run(["sky", str(sample("rooitou-park-sky-1k.hdr")), "--rotate", "90"])
    assert code == 0
    assert "azimuth" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    from sunshade.cli import run

    assert run(["sky", str(tmp_path / "missing.hdr")]) == EXIT_UNREADABLE
    assert "not found" in capsys.readouterr().err
    assert run(["sky", "x.hdr", "--projection", "equisolid", "--fov", "400"]) == EXIT_USAGE
    assert run(["sky", "x.hdr", "--threshold", "0.5"]) == EXIT_USAGE
    assert run(["sky", "x.hdr", "--plot", "out.jpg"]) == EXIT_USAGE
    capsys.readouterr()


def test_fisheye_cli_on_written_file(tmp_path, capsys):
    """A fisheye written to disk goes through the reader and the projection flags."""
    from sunshade.cli import run
    from sunshade.synthetic.writers import write_exr

    n = 96
    g = fisheye_grid(n, n, projection="equidistant", fov_deg=180)
    img = np.where(np.isfinite(g.zenith), 1.0, 0.0)
    sz = math.radians(30)
    centre = np.argmin(np.where(np.isfinite(g.zenith), np.abs(g.zenith - sz) + np.abs(
        np.mod(g.azimuth - math.radians(90) + np.pi, 2 * np.pi) - np.pi), np.inf))
    img.flat[centre] = 1e6
    path = tmp_path / "fish.exr"
    write_exr(path, np.repeat(img[..., None], 3, axis=2).astype(np.float32))
    plot = tmp_path / "fish.png"
    assert run(["sky", str(path), "--projection", "equidistant", "--fov", "180", "--json",
                "--plot", str(plot)]) == 0
    assert plot.stat().st_size > 5_000
    d = json.loads(capsys.readouterr().out)
    assert d["sun_found"]
    assert d["sun_zenith_deg"] == pytest.approx(30, abs=2.5)
    assert d["sun_azimuth_deg"] == pytest.approx(90, abs=4)
    assert d["total_irradiance_horizontal"] == pytest.approx(
        np.pi + 1e6 * float(g.cosine_weight.flat[centre]) - float(g.cosine_weight.flat[centre]), rel=1e-5)


# ------------------------------------------------------------------------------------ RAW brackets


@pytest.fixture(scope="module")
def bracket(tmp_path_factory):
    from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket

    spec = SkyBracketSpec(width=480, height=320, frames=3, stops=3.0, sun_zenith_deg=40.0,
                          sun_azimuth_deg=200.0)
    return render_sky_bracket(spec, tmp_path_factory.mktemp("bracket"))


def test_cli_bracket_json_hdr_and_plot(bracket, tmp_path, capsys):
    import OpenImageIO as oiio

    from sunshade.cli import run

    paths, truth = bracket
    (nd_file, stops), = truth["nd"].items()
    exr, png = tmp_path / "sky.exr", tmp_path / "sky.png"
    argv = ["sky", *map(str, paths), "--projection", "equisolid", "--fov", "180",
            "--nd", f"{nd_file}={stops:g}", "--json", "--hdr-out", str(exr), "--plot", str(png)]
    assert run(argv) == 0
    d = json.loads(capsys.readouterr().out)
    for key in JSON_KEYS:
        assert key in d
    assert d["sun_zenith_deg"] == pytest.approx(40.0, abs=0.3)
    assert d["sun_sky_luminance_ratio"] == pytest.approx(truth["sun_sky_luminance_ratio"], rel=0.02)
    assert [f["nd_stops"] for f in d["frames"]] == [0, 0, stops]
    for f in d["frames"]:
        assert {"clipped_fraction", "near_black_fraction", "used_fraction", "energy_share",
                "exposure_factor_s"} <= set(f)
    # The HDR: scene-linear float, named colourspace, the projection in its header.
    inp = oiio.ImageInput.open(str(exr))
    spec = inp.spec()
    pix = inp.read_image("float")
    inp.close()
    assert spec.getattribute("oiio:ColorSpace") == "lin_rec709_scene"
    assert spec.getattribute("sunshade:projection") == "equisolid"
    assert spec.getattribute("sunshade:fov_deg") == 180.0
    assert spec.getattribute("sunshade:circle_radius_px") == pytest.approx(80.0, abs=0.3)
    assert (spec.width, spec.height) == (240, 160)
    assert float(np.max(pix)) > 1e7  # the sun, unclipped, in cd/m^2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # The summary names the frames.
    assert run(["sky", *map(str, paths), "--projection", "equisolid", "--nd", f"{nd_file}={stops:g}"]) == 0
    out = capsys.readouterr().out
    assert "frame" in out and nd_file in out


def test_cli_single_raw_frame_clipped_sun_is_flagged(bracket, capsys):
    from sunshade.cli import run

    paths, _ = bracket
    assert run(["sky", str(paths[0]), "--projection", "equisolid", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["input"] == "raw frame"
    assert d["sun_clipped"] and d["sun_lower_bound"]


def test_cli_bracket_usage_errors(bracket, tmp_path, capsys):
    from sunshade.cli import run

    paths, _ = bracket
    p = [str(x) for x in paths]
    assert run(["sky", *p]) == EXIT_USAGE
    assert "--projection" in capsys.readouterr().err
    assert run(["sky", *p, "--projection", "equisolid", "--nd", "other.dng=3"]) == EXIT_USAGE
    assert "not one of the frames" in capsys.readouterr().err
    assert run(["sky", *p, "--projection", "equisolid", "--nd", "sky_2.dng"]) == EXIT_USAGE
    assert run(["sky", *p, "--projection", "equisolid", "--circle", "1,2"]) == EXIT_USAGE
    assert run(["sky", *p, "--projection", "equisolid", "--hdr-out", "x.hdr"]) == EXIT_USAGE
    assert run(["sky", p[0], str(sample_or_exr(tmp_path)), "--projection", "equisolid"]) == EXIT_USAGE
    assert "RAW frames only" in capsys.readouterr().err
    exr = str(sample_or_exr(tmp_path))
    assert run(["sky", exr, exr]) == EXIT_USAGE
    assert run(["sky", exr, "--nd", "a=1"]) == EXIT_USAGE
    capsys.readouterr()


def sample_or_exr(tmp_path):
    from sunshade.synthetic.writers import write_exr

    path = tmp_path / "pano.exr"
    if not path.exists():
        write_exr(path, np.ones((16, 32, 3), np.float32))
    return path
