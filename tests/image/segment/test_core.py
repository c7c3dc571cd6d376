"""sunshade.image.segment.core: the automatic segmentation as a whole.

Ω within 2 % on low-noise scenes of every occluder (the margin clears the penumbra), the coarse
grids, and the options it refuses.  Scenes are rendered in memory and wrapped as a decoded RAW
image (tests/image/conftest.py), so a hundred scenes cost no file I/O.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.segment.core import segment
from tests.image.conftest import scene_image
from tests.image.segment.conftest import omega_from_k, segment_pairs

#: Low-noise scenes: every occluder, penumbrae 2-40 px, 12 and 14 bit, slow gradients, mild texture.
LOW_NOISE = [
    dict(occluder="blob", penumbra_px=2, bits=14, albedo_gradient=0.1),
    dict(occluder="blob", penumbra_px=20, bits=12, albedo_gradient=0.3),
    dict(occluder="blob", penumbra_px=40, bits=14, albedo_gradient=0.2),
    dict(occluder="pole", penumbra_px=8, bits=12, albedo_gradient=0.1),
    dict(occluder="pole", penumbra_px=40, bits=14, albedo_gradient=0.3),
    dict(occluder="edge", penumbra_px=2, bits=12, albedo_gradient=0.3),
    dict(occluder="edge", penumbra_px=20, bits=14, albedo_gradient=0.1),
    dict(occluder="edge", penumbra_px=40, bits=12, albedo_gradient=0.2),
]


@pytest.mark.parametrize("i,case", list(enumerate(LOW_NOISE)))
def test_omega_within_2_percent_on_low_noise_scenes(i, case):
    img, res = scene_image(200 + i, size=(640, 480), texture_amplitude=0.02, **case)
    seg, _, pairs = segment_pairs(img)
    om = omega_from_k(pairs.ratio, res.truth)
    err = om / res.truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.02, f"{case}: Omega off by {100 * err:+.2f} % (margin {seg.margin_px:.1f} px)"
    # The margin clears the penumbra: no measured sample sees a partial sun.
    vis = res.frame.sun_visibility
    vis_s = vis.reshape(vis.shape[0] // 2, 2, vis.shape[1] // 2, 2)
    assert vis_s.min(axis=(1, 3))[seg.lit_band].min() == 1.0
    assert vis_s.max(axis=(1, 3))[seg.shadow_band].max() == 0.0


def test_coarse_segmentation_scale_measures_on_cells():
    from sunshade.image.samples import samples

    img, res = scene_image(3, occluder="blob", size=(640, 480), texture_amplitude=0.02)
    k_true = res.truth["ratio_lit_shadow"]
    full = samples(img).rgb.astype(np.float64)
    for scale in (1, 2, 4):
        seg, smp, pairs = segment_pairs(img, scale=scale)
        assert seg.shadow.shape == (240 // scale, 320 // scale) == smp.shape
        assert seg.scale == scale and seg.unit == 2 * scale
        # Each cell is the exact mean of its samples.
        ref = full.reshape(240 // scale, scale, 320 // scale, scale, 3).mean(axis=(1, 3))
        np.testing.assert_allclose(smp.rgb, ref, rtol=1e-6, atol=1e-3)
        assert abs(pairs.ratio / k_true - 1) < 0.02, (scale, pairs.ratio / k_true)


def test_bad_segmentation_options_are_value_errors():

    img, _ = scene_image(4, occluder="blob", size=(320, 240))
    with pytest.raises(ValueError, match="segment scale must be an integer >= 1"):
        segment(img, scale=0)
    with pytest.raises(ValueError, match="segment scale 64 leaves a 2x1 grid"):
        segment(img, scale=64)
    with pytest.raises(ValueError, match="penumbra margin must be >= 0"):
        segment(img, penumbra_margin_px=-1)
