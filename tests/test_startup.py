"""Start-up: what ``sunshade --help``, ``import sunshade.cli``, a command's parser and the lab load.

Each test starts a fresh interpreter and reads its ``sys.modules``: the heavy libraries (rawpy,
OpenImageIO, colour-science, matplotlib, scikit-image, scipy) are imported only by the stage that
needs them.  What a run loads against its plan is ``tests/cli/test_solve.py``'s.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT, run_cli


def test_light_imports():
    """`sunshade --help` and `sunshade lab` must not import the heavy libraries."""
    heavy = ["rawpy", "OpenImageIO", "colour", "skimage", "matplotlib", "pvlib", "dask", "tifffile", "numba"]
    code = ("import sys, sunshade.cli as c\n"
            "c.build_parser(full=True)\n"
            f"print([m for m in {heavy!r} if m in sys.modules])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("argv", [["--help"], ["lab"], ["solve", "--help"]])
def test_start_up_imports_no_heavy_module(argv):
    code, out, err, mods = run_cli(*argv)
    assert code == 0, err
    heavy = {"rawpy", "OpenImageIO", "colour", "skimage", "matplotlib"}
    assert not (mods & heavy), sorted(mods & heavy)


def test_lab_imports_no_heavy_modules():
    code = ("import sys, sunshade.cli, sunshade.app.lab\n"
            "heavy = [m for m in ('rawpy', 'OpenImageIO', 'colour', 'skimage', 'matplotlib', 'scipy')"
            " if m in sys.modules]\n"
            "print(heavy)\n"
            "sunshade.cli.run(['lab', 'sphere_area'])\n"
            "print([m for m in ('rawpy', 'OpenImageIO', 'colour', 'skimage', 'matplotlib')"
            " if m in sys.modules])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "[]" and lines[-1] == "[]"


def test_import_stays_light():
    code = ("import sys, sunshade.app.sky, sunshade.cli; heavy = [m for m in ('OpenImageIO', 'colour', "
            "'matplotlib', 'rawpy', 'skimage') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout.strip()
    assert out == "[]"


def test_heavy_imports_stay_lazy():
    code = ("import sys, sunshade.app.auto, sunshade.report.plots, sunshade.cli; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('skimage', 'matplotlib', 'rawpy', 'OpenImageIO', 'colour') or m == 'scipy.ndimage'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


def test_cli_import_is_light():
    """``sunshade --help`` lists ``synth`` without importing it; ``synth --help`` loads no decoder."""
    code = ("import sys, sunshade.synthetic, sunshade.cli as c; c.build_parser(); "
            "heavy = [m for m in ('numpy', 'OpenImageIO', 'colour', 'tifffile', 'rawpy', 'scipy') "
            "if m in sys.modules]; c.build_parser('synth'); "
            "heavy += [m for m in ('OpenImageIO', 'colour', 'tifffile', 'rawpy', 'scipy') "
            "if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("sun", [["--sun-zenith", "30"], []], ids=["sun-zenith", "sun-from-the-files"])
def test_partial_read_solve_imports_no_decoder(demo_pair, sun):
    """Issue 18: a DNG pair with ROIs is read in part: no rawpy, no colour-science, no exifread.

    With the sun's zenith given, and with the sun placed from the files' own time and GPS (as
    benchmarks/bench_partial.py runs it); tifffile reads the headers, rawpy only with --full-decode.
    """
    d, _ = demo_pair
    argv = ["solve", d / "lit.dng", d / "shadow.dng", "--lit-roi", "20,20,60,40", "--shadow-roi",
            "100,60,60,40", *sun, "--json"]
    code, out, err, mods = run_cli(*argv)
    assert code in (0, 6), err
    assert json.loads(out)["ratio_lit_shadow"] > 0
    heavy = {"rawpy", "colour", "OpenImageIO", "exifread", "scipy", "matplotlib", "skimage", "pvlib", "numba"}
    assert not (mods & heavy), sorted(mods & heavy)
    assert "tifffile" in mods
    code, out, err, mods = run_cli(*argv, "--full-decode")
    # A solve never imports numba: only a sky bracket's merge does.
    assert "rawpy" in mods and "colour" not in mods and "exifread" not in mods and "numba" not in mods


def test_roi_solve_imports_no_segmentation(demo_pair):
    """A solve with ROIs checks its regions (part lit? daylight's signature?) through
    ``sunshade.image.checks`` and loads none of the segmentation's modules; in the seed's world
    (horizontal, uniform sky) it loads no CIE sky model either (issue 18: start-up)."""
    d, _ = demo_pair
    code = ("import sys\n"
            "from sunshade.cli import run\n"
            "code = run(sys.argv[1:])\n"
            "print(code, sorted(m for m in sys.modules if m.startswith(('sunshade.image.segment', "
            "'sunshade.image.checks', 'sunshade.app.auto', 'sunshade.physics.skymodel', "
            "'sunshade.physics.integrate'))))\n")
    argv = ["solve", d / "lit.dng", d / "shadow.dng", "--lit-roi", "20,20,60,40", "--shadow-roi",
            "100,60,60,40", "--sun-zenith", "30", "--json"]
    r = subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    assert last == "0 ['sunshade.image.checks']", last


def test_batch_parent_imports_no_numpy_and_its_workers_preload_the_first_solve(demo_pair, tmp_path):
    """``sunshade batch`` schedules from a light parent: its parser and a whole fixed-ROI run
    import no numpy, tifffile, rawpy or the solve pipeline there (the workers do, in their own
    processes); the worker module, which the forkserver imports once for every worker it forks,
    brings what a first partial-read solve would otherwise load in each worker."""
    code = ("import sys, sunshade.cli as c\n"
            "c.build_parser('batch')\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'tifffile', 'rawpy')"
            " or m in ('sunshade.app.solve', 'sunshade.app.batch.explain', 'sunshade.report.plots')))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    d, _ = demo_pair
    out = tmp_path / "rows.jsonl"
    code, _out, err, mods = run_cli("batch", d, "--lit-roi", "20,20,60,40", "--shadow-roi",
                                    "100,60,60,40", "--sun-zenith", "30", "-q", "--jobs", "1", "-o", out)
    assert code == 0, err
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 1 and rows[0]["ok"] and rows[0]["ratio_lit_shadow"] > 0
    assert not (mods & {"numpy", "tifffile", "rawpy", "colour", "scipy", "matplotlib"}), sorted(mods)
    code = ("import sys, sunshade.app.batch.worker\n"
            "print(all(m in sys.modules for m in ('tifffile', 'numpy.random', 'sunshade.app.solve')), "
            "'rawpy' in sys.modules)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "False"]


def test_automatic_regions_import_no_unused_scipy_subpackage(scenes):
    """Issue 14 item 7: a solve with automatic regions imports scipy.ndimage and Otsu's threshold,
    not ``skimage.morphology`` (``sunshade.image.ndi`` has its three functions). scipy.spatial
    (with scipy.sparse and scipy.linalg, ~0.1 s of a cold solve) comes only with the cross-fitted
    margins' KD-tree (``segment.margins.other_fold_fits``), which uses it."""
    code = ("import json, sys\nfrom sunshade.cli import run\n"
            "code = run(sys.argv[1:])\nsys.stdout.flush()\n"
            "print('@@MODULES@@' + json.dumps(sorted(sys.modules)), file=sys.stderr)\nsys.exit(code)\n")
    r = subprocess.run([sys.executable, "-c", code, "solve", str(scenes / "single" / "frame.dng"), "--sun-zenith",
                        "30", "--json"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["segmentation"]["pairs"] > 0
    mods = set(json.loads(r.stderr[r.stderr.rfind("@@MODULES@@") + len("@@MODULES@@"):]))
    assert {"scipy.ndimage", "skimage.filters.thresholding"} <= mods
    unused = sorted(m for m in mods if m.split(".")[:2] == ["skimage", "morphology"])
    assert not unused, unused
    assert "scipy.spatial" in mods and "scipy.spatial._ckdtree" in mods


@pytest.mark.parametrize("given", [None, "3"])
def test_console_script_pins_blas_threads_before_numpy(given):
    """The console script sets the BLAS/OpenMP pools to one thread (sunshade threads itself)
    before numpy loads, keeping a value the user gave; run() from Python changes nothing."""
    code = ("import os, sys\nfrom sunshade.cli import main, run\n"
            "print(os.environ.get('OPENBLAS_NUM_THREADS'), 'numpy' in sys.modules)\n"
            "run(['--version'])\nprint(os.environ.get('OPENBLAS_NUM_THREADS'))\n"
            "sys.argv = ['sunshade', '--version']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\n"
            "import numpy\nprint(os.environ.get('OPENBLAS_NUM_THREADS'))\n")
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                            "MKL_NUM_THREADS")}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env)
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if not line.startswith("sunshade ")]
    assert lines == [f"{given} False", str(given), given or "1"], r.stdout


def test_one_library_thread_sets_only_what_is_unset():
    from sunshade.concurrency import LIBRARY_THREAD_VARS, one_library_thread

    env = {"OPENBLAS_NUM_THREADS": "3", "PATH": "/bin"}
    assert one_library_thread(env) is env
    assert env == {"PATH": "/bin", "OPENBLAS_NUM_THREADS": "3",
                   **{v: "1" for v in LIBRARY_THREAD_VARS if v != "OPENBLAS_NUM_THREADS"}}
