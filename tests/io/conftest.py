"""Helpers of the io tests: small DNGs to read and to damage."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def small_mosaic(h=12, w=16, seed=0):
    return np.random.default_rng(seed).integers(2000, 9000, size=(h, w)).astype(np.uint16)


def seed_dng(tmp_path) -> Path:
    """An 8x8 Canon-like DNG with exposure, time and GPS tags."""
    from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
    from sunshade.synthetic.writers import write_dng

    return write_dng(tmp_path / "seed.dng", small_mosaic(8, 8), get_camera("canon-eos-5d-mark-ii"),
                     DEFAULT_EXPOSURE, gps={"latitude": 51.48, "longitude": -0.1, "altitude": 12})
