"""``sunshade preview`` and ``sunshade pick`` end to end: outputs, errors, what they import."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
import pytest

from sunshade import cli, synthetic
from tests.conftest import run_cli, sample


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    d = tmp_path_factory.mktemp("frame")
    synthetic.make_single(d, formats="dng,jpeg", seed=2, size=(240, 180), noise="iso")
    return d


def test_preview_writes_a_labelled_png_with_the_rois(frame, tmp_path, capsys):
    out = tmp_path / "p.png"
    assert cli.run(["preview", str(frame / "frame.dng"), str(out), "--lit-roi", "10,10,60,40",
                    "--shadow-roi", "150,100,60,40"]) == 0
    said = capsys.readouterr().out
    assert "wrote" in said and "240 x 180 px" in said and "sensor and viewer coordinates are the same" in said
    pic = mpimg.imread(out)
    assert pic.ndim == 3 and pic.shape[1] > 1000 and pic.shape[0] > 500
    # The lit ROI's orange outline and the shadow ROI's blue one are drawn.
    rgb = (pic[..., :3] * 255).astype(int)
    assert ((abs(rgb[..., 0] - 255) < 8) & (abs(rgb[..., 1] - 176) < 12) & (rgb[..., 2] < 20)).sum() > 100
    assert ((abs(rgb[..., 0] - 47) < 12) & (abs(rgb[..., 1] - 125) < 12) & (rgb[..., 2] > 240)).sum() > 100


def test_preview_of_a_jpeg_warns_that_it_is_display_referred(frame, tmp_path, capsys):
    assert cli.run(["preview", str(frame / "frame.jpg"), str(tmp_path / "j.png")]) == 0
    assert "display-referred" in capsys.readouterr().err


def test_pick_writes_the_page(frame, tmp_path, capsys):
    out = tmp_path / "pick.html"
    assert cli.run(["pick", str(frame / "frame.dng"), str(out), "--clip-threshold", "0.9"]) == 0
    said = capsys.readouterr().out
    assert "cells of" in said and out.stat().st_size > 10_000
    assert out.read_text(encoding="utf-8").startswith("<!doctype html>")


@pytest.mark.parametrize("argv, code, text", [
    (["preview", "{frame}/frame.dng", "{tmp}/x.jpg"], 2, "ending in .png"),
    (["pick", "{frame}/frame.dng", "{tmp}/x.png"], 2, "ending in .html"),
    (["preview", "{tmp}/none.dng", "{tmp}/x.png"], 3, "none.dng"),
    (["preview", "{frame}/frame.dng", "{tmp}/x.png", "--lit-roi", "1,2,3"], 2, "--lit-roi"),
    (["pick", "{frame}/frame.dng", "{tmp}/x.html", "--clip-threshold", "2"], 2, "--clip-threshold must be in"),
])
def test_errors_are_one_line_with_an_exit_code(frame, tmp_path, capsys, argv, code, text):
    argv = [a.format(frame=frame, tmp=tmp_path) for a in argv]
    assert cli.run(argv) == code
    err = capsys.readouterr().err
    assert text in err and err.count("\n") == 1 and "Traceback" not in err


def test_output_over_the_photo_is_refused(frame, tmp_path, capsys):
    photo = tmp_path / "photo.png"
    photo.write_bytes((frame / "frame.jpg").read_bytes())  # a PNG-named JPEG: read by content
    assert cli.run(["preview", str(photo), str(photo)]) == 2
    assert "one of the input files" in capsys.readouterr().err
    assert photo.read_bytes() == (frame / "frame.jpg").read_bytes()


def test_what_the_commands_import(frame, tmp_path):
    """`--help` loads no decoder; pick draws no matplotlib; preview needs it for the PNG."""
    for command in ("preview", "pick"):
        code, _, err, mods = run_cli(command, "--help")
        assert code == 0, err
        assert not mods & {"rawpy", "OpenImageIO", "colour", "matplotlib", "pvlib"}, sorted(mods)
    code, _, err, mods = run_cli("pick", frame / "frame.dng", tmp_path / "p.html")
    assert code == 0, err
    assert "rawpy" in mods and not mods & {"matplotlib", "colour", "pvlib", "OpenImageIO", "scipy"}, sorted(mods)


@pytest.mark.samples
def test_gopro_sample_preview_and_pick(tmp_path, capsys):
    dng = sample("gopro-hero6-walkway.dng")
    assert cli.run(["preview", str(dng), str(tmp_path / "g.png")]) == 0
    said = capsys.readouterr().out
    assert "4000 x 3000 px" in said and "viewer orientation (EXIF Orientation 2 applied)" in said
    assert cli.run(["pick", str(dng), str(tmp_path / "g.html")]) == 0
    assert "250 x 188 cells of 16 px" in capsys.readouterr().out
    pic = mpimg.imread(tmp_path / "g.png")
    red = (pic[..., 0] > 0.85) & (pic[..., 1] < 0.2) & (pic[..., 2] < 0.25)
    assert red.sum() > 1000  # the clipped sky through the roof is marked
    assert np.unique((pic[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0).shape[0] > 200
