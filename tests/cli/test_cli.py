"""sunshade.cli itself: --version, --help, and --debug's traceback."""

from __future__ import annotations

import subprocess
import sys

from sunshade import cli
from tests.conftest import ROOT


def test_version_and_help(capsys):
    assert cli.run(["--version"]) == 0
    assert "sunshade 0.1.0" in capsys.readouterr().out
    assert cli.run(["solve", "--help"]) == 0
    assert "--sun-sky-ratio" in capsys.readouterr().out


def test_debug_shows_traceback(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sunshade", "solve", str(tmp_path / "x.dng"),
                        str(tmp_path / "y.dng"), "--debug"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_flags_take_negative_values(tmp_path, capsys):
    """`--flag -value` works for every option that takes a value (argparse alone took `-07:00` for an
    option and said "expected one argument"); an option where a value should be is still an error."""
    import json

    # synth: a southern-hemisphere, western-zone GPS and offset, written with spaces, not '='.
    out = tmp_path / "santiago"
    assert cli.run(["synth", str(out), "--size", "64x48", "--gps", "-33.45,-70.67,520", "--utc-offset", "-04:00",
                    "--datetime", "2024-07-15 12:30:00", "--sun-zenith", "60"]) == 0
    truth = json.loads((out / "truth.json").read_text())
    assert truth["gps"]["latitude"] == -33.45 and truth["offset_time_original"] == "-04:00"
    pair = [str(out / "lit.dng"), str(out / "shadow.dng")]
    capsys.readouterr()
    # solve: --utc-offset and --location with leading minus signs, --json after them.
    assert cli.run(["solve", *pair, "--time", "2024-07-15T12:30:00", "--utc-offset", "-04:00",
                    "--location", "-33.45,-70.67,520", "--json", "--bootstrap", "0"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sun_position_source"] == "time+location"
    assert d["sun_position"]["time"] == "2024-07-15T12:30:00-04:00" and d["sun_position"]["latitude_deg"] == -33.45
    # A negative number already worked; its range check still speaks (azimuth is clockwise from north).
    assert cli.run(["solve", *pair, "--sun-zenith", "30", "--sun-azimuth", "-10"]) == 2
    assert "--sun-azimuth must be in [0, 360)" in capsys.readouterr().err
    # An option where the value should be: still "expected one argument"; so is a short option (-q).
    assert cli.run(["solve", *pair, "--plot", "--json"]) == 2
    assert "--plot: expected one argument" in capsys.readouterr().err
    assert cli.run(["batch", str(out), "--out", "-q"]) == 2
    assert "--out/-o: expected one argument" in capsys.readouterr().err


def test_rejoin_negative_values_rules():
    takes, known = {"--utc-offset", "-j", "--location"}, {"--utc-offset", "-j", "--location", "-q", "--json"}
    rejoin = cli.rejoin_negative_values
    assert rejoin(["--utc-offset", "-0700", "--location", "-1,-2"], takes, known) == \
        ["--utc-offset=-0700", "--location=-1,-2"]
    assert rejoin(["--utc-offset", "-q"], takes, known) == ["--utc-offset", "-q"]        # an option
    assert rejoin(["--utc-offset", "-q3"], takes, known) == ["--utc-offset", "-q3"]      # -q with a value
    assert rejoin(["--utc-offset", "--json"], takes, known) == ["--utc-offset", "--json"]
    assert rejoin(["--utc-offset", "-"], takes, known) == ["--utc-offset", "-"]          # stdin's name
    assert rejoin(["--", "--utc-offset", "-7"], takes, known) == ["--", "--utc-offset", "-7"]
    assert rejoin(["--json", "-7"], takes, known) == ["--json", "-7"]                    # takes no value
