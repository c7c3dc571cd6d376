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
