"""Shared by the synthetic tests: the Canon 5D Mark II's matrix, and one pair in every format."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.image.exposure import Exposure
from sunshade.synthetic.camera import get_camera
from sunshade.synthetic.scene import SceneParams, render_pair

M5D2 = np.array([[4716, 603, -830], [-7798, 15474, 2480], [-1496, 1937, 6651]]) / 1e4


@pytest.fixture(scope="session")
def all_formats(tmp_path_factory):
    """A noiseless pair as DNG, EXR, half EXR, TIFF, float TIFF and JPEG; its truth; the render."""
    out = tmp_path_factory.mktemp("formats")
    truth = synthetic.make_pair(out, size=(128, 96), seed=4, noise="none",
                                formats="dng,exr,exr-half,tiff,tiff-float,jpeg",
                                shadow_exposure={"exposure_time_s": 1 / 125, "f_number": 8, "iso": 100})
    p = SceneParams(size=(128, 96))
    r = render_pair(p, get_camera("canon-eos-5d-mark-ii"), np.random.default_rng(4), noise="none",
                    shadow_exposure=Exposure(exposure_time_s=1 / 125))
    return out, truth, r
