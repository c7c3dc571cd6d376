"""sunshade.app.batch.run: the scheduling parent imports no decoder (the workers do)."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import ROOT


def test_batch_module_is_light():
    code = ("import sys, sunshade.app.batch.run, sunshade.app.timeseries\n"
            "heavy = {'numpy', 'rawpy', 'OpenImageIO', 'colour', 'skimage', 'matplotlib', 'dask',"
            " 'distributed', 'rich', 'pandas', 'pvlib'}\n"
            "print(sorted(heavy & set(sys.modules)))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
