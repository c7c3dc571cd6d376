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
