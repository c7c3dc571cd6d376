"""Shared fixtures: synthetic scenes (made once per session) and the real samples."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT.parent / "shared" / "samples"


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


@pytest.fixture(scope="session")
def demo_pair(tmp_path_factory):
    """A small noisy synthetic DNG pair with its truth (the `make demo` scene)."""
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("demo")
    truth = synthetic.make_pair(out, seed=1)
    return out, truth


def load_truth(folder: Path) -> dict:
    return json.loads((Path(folder) / "truth.json").read_text())
