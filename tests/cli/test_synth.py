"""``sunshade synth`` end to end: pairs and single frames, and usage errors naming the flag."""

from __future__ import annotations

import json

import pytest


def test_cli_pair_and_single(tmp_path, capsys):
    from sunshade import cli

    rc = cli.run(["synth", str(tmp_path / "p"), "--seed", "1", "--size", "64x48", "--noise", "none",
                  "--shadow-exposure-time", "0.008", "--cfa", "GRBG", "--bits", "12"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "lit.dng" in out and "shadow.dng" in out and "k = E_lit/E_shadow" in out
    truth = json.loads((tmp_path / "p" / "truth.json").read_text())
    assert truth["kind"] == "pair" and truth["camera"]["cfa"] == "GRBG" and truth["camera"]["bits"] == 12
    assert truth["images"]["shadow"]["exposure_time_s"] == 0.008
    rc = cli.run(["synth", str(tmp_path / "s"), "--kind", "single", "--size", "64x48", "--formats",
                  "dng,jpeg", "--occluder", "edge", "--penumbra", "4"])
    assert rc == 0
    assert (tmp_path / "s" / "frame.jpg").is_file() and (tmp_path / "s" / "umbra_mask.png").is_file()


@pytest.mark.parametrize("argv, flag", [
    (["--cfa", "RGBW"], "--cfa"),
    (["--size", "640"], "--size"),
    (["--sun-zenith", "95"], "--sun-zenith"),
    (["--sky-view-factor", "1.5"], "--sky-view-factor"),
    (["--formats", "dng,png"], "--formats"),
    (["--noise", "loud"], "--noise"),
    (["--iso", "-100"], "--iso"),
    (["--camera", "leica"], "--camera"),
    (["--penumbra", "-1"], "--penumbra"),
])
def test_cli_usage_errors_name_the_flag(tmp_path, capsys, argv, flag):
    from sunshade import cli
    from sunshade.errors import UsageError

    rc = cli.run(["synth", str(tmp_path / "x"), "--size", "64x48", *argv] if argv[0] != "--size"
                 else ["synth", str(tmp_path / "x"), *argv])
    assert rc == 2
    assert flag in capsys.readouterr().err
    parser = cli.build_parser("synth")
    args = parser.parse_args(["synth", str(tmp_path / "y"), "--size", "64x48", *argv]
                             if argv[0] != "--size" else ["synth", str(tmp_path / "y"), *argv])
    with pytest.raises(UsageError, match=flag):
        args.func(args)
    assert not (tmp_path / "y").exists()


def test_synth_writes_tiled_lossless_jpeg_dngs_read_in_part(tmp_path):
    """Issue 18: --dng-tile/--dng-compression make the layouts the partial reader is tested on."""
    import numpy as np
    import rawpy

    from sunshade.cli import run as cli
    from sunshade.io.partial import open_layout, read_rects

    out = tmp_path / "tiled"
    assert cli(["synth", str(out), "--size", "320x240", "--dng-tile", "64", "--dng-compression", "jpeg"]) == 0
    layout = open_layout(out / "lit.dng")
    assert layout.tiled and layout.compression == 7 and layout.segment_shape == (64, 64)
    with rawpy.imread(str(out / "lit.dng")) as raw:
        assert np.array_equal(read_rects(layout, [(1, 3, 200, 100)])[0], raw.raw_image_visible[3:103, 1:201])
    assert cli(["synth", str(tmp_path / "bad"), "--dng-tile", "50"]) == 2
