"""Fixtures and helpers shared by test files in different folders.

``tests/`` mirrors the package: ``tests/<layer>/test_<module>.py`` tests ``sunshade.<layer>.<module>``,
``tests/cli/`` runs whole commands, and this file holds what several of them use — the paths,
the real samples (skipped where ``../shared/samples`` is absent), synthetic scenes made once per
session, a decoded RAW image around a given mosaic, a fresh-interpreter CLI runner, and the
fuzzer (``tools/fuzz.py``, a tool beside the package, not part of it).  A folder's own
``conftest.py`` holds what only its files share.

Every test folder is a package (``__init__.py``), so two folders may each have a
``test_sky.py``; helpers are imported by their full name: ``from tests.conftest import ROOT``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sunshade.physics.radiometry import true_sun_solid_angle

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT.parent / "shared" / "samples"
TOOLS = ROOT / "tools"


# --------------------------------------------------------------------------- the real samples


@pytest.fixture(scope="session")
def samples_dir() -> Path:
    """../shared/samples, or skip where it is absent (a user's clone)."""
    if not SAMPLES.is_dir():
        pytest.skip("../shared/samples is not present")
    return SAMPLES


def sample(name: str) -> Path:
    p = SAMPLES / name
    if not p.is_file():
        pytest.skip(f"sample {name} is not present")
    return p


# --------------------------------------------------------------------------- synthetic scenes


@pytest.fixture(scope="session")
def demo_pair(tmp_path_factory):
    """A small noisy synthetic DNG pair with its truth (the `make demo` scene)."""
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("demo")
    truth = synthetic.make_pair(out, seed=1)
    return out, truth


def load_truth(folder: Path) -> dict:
    return json.loads((Path(folder) / "truth.json").read_text())


@pytest.fixture(scope="session")
def scenes(tmp_path_factory):
    """A low-noise pair as DNG, EXR and JPEG (``pair/``) and a single DNG frame (``single/``)."""
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("perf")
    synthetic.make_pair(out / "pair", formats="dng,exr,jpeg", noise="low", seed=3, size=(256, 192))
    synthetic.make_single(out / "single", noise="low", seed=3, size=(320, 240))
    return out


@pytest.fixture(scope="session")
def single_dng(tmp_path_factory):
    """One low-noise single frame on disk (DNG, EXR, TIFF, JPEG) with its truth."""
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("single")
    truth = synthetic.make_single(out, formats=("dng", "exr", "tiff", "jpeg"), seed=5, noise="low",
                                  texture_amplitude=0.03, penumbra_px=6)
    return out, truth


def solve_with_settings(folder, ext=".dng", **settings):
    """Solve ``folder``'s lit/shadow pair with :class:`Settings` fields (units in their names)."""
    from sunshade.app.config import Settings
    from sunshade.app.solve import solve

    st = Settings(**settings)
    return solve(folder / f"lit{ext}", folder / f"shadow{ext}", st)


def solve_with_flags(folder, ext=".dng", **flags):
    """Solve ``folder``'s lit/shadow pair with flag values, as the command line merges them."""
    from sunshade.app.config import merge_settings
    from sunshade.app.solve import solve

    flags.setdefault("bootstrap", 300)
    st = merge_settings(flags=flags)
    return solve(Path(folder) / f"lit{ext}", Path(folder) / f"shadow{ext}", st)


# --------------------------------------------------------------------------- a decoded RAW image

# A plausible camera→XYZ matrix (Canon 5D Mark II-like, daylight); only its Y row matters here.
CAMERA_TO_XYZ = np.array([[0.62, 0.21, 0.12], [0.28, 0.85, -0.13], [0.01, -0.12, 1.08]])


def raw_image(mosaic, *, black=1024.0, white=16383.0, pattern=((0, 1), (1, 2)), name="x.dng"):
    """A decoded RAW :class:`Image` around a given mosaic."""
    from sunshade.image.exposure import Exposure
    from sunshade.io.decode import Image

    pat = np.asarray(pattern, dtype=np.int8)
    p = pat.shape[0]
    h, w = mosaic.shape
    blk = np.broadcast_to(np.asarray(black, dtype=np.float64), pat.shape).copy()
    return Image(path=Path(name), kind="raw", format="dng", width=w, height=h, unit=p,
                 camera_to_xyz=CAMERA_TO_XYZ.copy(), matrix_source="test",
                 exposure=Exposure(1 / 100, 8.0, 100.0),
                 mosaic=mosaic, pattern=pat, black=blk, white=float(white))


# --------------------------------------------------------------------------- a synthetic sky panorama

OMEGA_SUN = float(true_sun_solid_angle())
CIE_CLEAR = 12  # CIE S 011 type 12: the standard clear sky


def synthetic_panorama(rows=256, *, sun_zenith_deg=40.0, sun_azimuth_deg=120.0, omega=OMEGA_SUN,
                       sun_over_zenith=2e5, rotate_deg=0.0):
    """(painted panorama, the sky without the sun, its grid, the sun's luminance / the zenith's)."""
    from sunshade.physics.skygrid import latlong_grid
    from sunshade.physics.skymodel import cie_relative_luminance
    from sunshade.synthetic.ibl import paint_sun

    sz, saz = math.radians(sun_zenith_deg), math.radians(sun_azimuth_deg)
    grid = latlong_grid(rows, 2 * rows, rotate_deg=rotate_deg)
    lum = cie_relative_luminance(grid.zenith, grid.azimuth, sz, saz, CIE_CLEAR)  # zenith luminance 1
    lum = np.where(grid.zenith < np.pi / 2, lum, 0.05)  # a dark ground below the horizon
    colour = np.array([0.8, 1.0, 1.3])
    rgb = lum[..., None] * colour / (colour @ srgb_y())
    sun_rgb = np.array([1.1, 1.0, 0.85])
    sun_rgb = sun_rgb / (sun_rgb @ srgb_y()) * sun_over_zenith
    painted = paint_sun(rgb, grid, zenith_deg=sun_zenith_deg, azimuth_deg=sun_azimuth_deg,
                        solid_angle_sr=omega, luminance=sun_rgb)
    return painted, rgb, grid, sun_over_zenith


def srgb_y():
    from sunshade.image.colorimetry import SRGB_TO_XYZ

    return SRGB_TO_XYZ[1]


# --------------------------------------------------------------------------- sunshade in a fresh interpreter

_RUNNER = ("import json, sys\n"
           "from sunshade.cli import run\n"
           "code = run(sys.argv[1:])\n"
           "sys.stdout.flush()\n"
           "print('@@MODULES@@' + json.dumps(sorted({m.split('.')[0] for m in sys.modules})), "
           "file=sys.stderr)\n"
           "sys.exit(code)\n")


def run_cli(*argv, timeout=120):
    """Run ``sunshade`` in a fresh interpreter: (exit code, stdout, stderr, top-level modules)."""
    env = dict(os.environ)  # OPENBLAS_* and the rest as they are
    r = subprocess.run([sys.executable, "-c", _RUNNER, *map(str, argv)], capture_output=True, text=True,
                       cwd=str(ROOT), env=env, timeout=timeout)
    marker = r.stderr.rfind("@@MODULES@@")
    assert marker >= 0, r.stderr[-2000:]
    mods = set(json.loads(r.stderr[marker + len("@@MODULES@@"):].strip()))
    return r.returncode, r.stdout, r.stderr[:marker], mods


# --------------------------------------------------------------------------- the fuzzer


def fuzz_module():
    """``tools/fuzz.py``: its seeds, structure-aware file patching, fork server and replay."""
    if str(TOOLS) not in sys.path:
        sys.path.insert(0, str(TOOLS))
    import fuzz

    return fuzz


@pytest.fixture(scope="session")
def seeds(tmp_path_factory) -> dict[str, Path]:
    """The fuzzer's seed inputs (64x48 px), ``{role: path}``: ``dng``, ``dng16``, ``exr``, ``tif``, ``jpg``, …"""
    return fuzz_module().make_seeds(tmp_path_factory.mktemp("seeds"))
