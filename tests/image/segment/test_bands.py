"""sunshade.image.segment.bands: paired bands against global means (albedo gradients, darker
materials) and the albedo trend's least squares.
"""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.app.auto import _global_ratio
from sunshade.image.segment.bands import albedo_trend, paired_bands
from tests.image.conftest import scene_image
from tests.image.segment.conftest import segment_pairs


def test_paired_bands_beat_global_means_under_an_albedo_gradient():

    img, res = scene_image(7, occluder="edge", size=(640, 480), albedo_gradient=0.6, texture_amplitude=0.02,
                      penumbra_px=4)
    seg, smp, pairs = segment_pairs(img)
    k_true = res.truth["ratio_lit_shadow"]
    paired = pairs.ratio / k_true - 1
    global_ = _global_ratio(seg, smp, img.camera_to_xyz) / k_true - 1
    plain = paired_bands(seg, smp, img.camera_to_xyz, detrend=False).ratio / k_true - 1
    assert abs(paired) < 0.02, paired
    assert abs(plain) < 0.03, plain
    assert abs(global_) > 10 * abs(paired), (paired, global_)


def test_darker_material_is_not_read_as_darker_shadow():
    img, res = scene_image(11, occluder="blob", size=(640, 480), patch_albedo_factor=0.5, texture_amplitude=0.02)
    seg, smp, pairs = segment_pairs(img)

    k_true = res.truth["ratio_lit_shadow"]
    assert abs(pairs.ratio / k_true - 1) < 0.02
    assert abs(_global_ratio(seg, smp, img.camera_to_xyz) / k_true - 1) > 0.03


@pytest.mark.parametrize("scale", [1, 2])
def test_albedo_trend_equals_least_squares_on_the_cells(scale):
    """The marginal-sum normal equations give the least-squares plane (to 1e-10)."""
    from sunshade.image.colorimetry import camera_to_luminance

    img, _ = scene_image(6, occluder="edge", size=(640, 480), texture_amplitude=0.05, albedo_gradient=0.6)
    seg, smp, _ = segment_pairs(img, scale=scale)
    g = albedo_trend(seg, smp, img.camera_to_xyz)
    used = ~(smp.clipped | smp.floor | smp.nonfinite)
    y = camera_to_luminance(smp.rgb, np.asarray(img.camera_to_xyz, dtype=np.float32))
    rows, cols = np.nonzero((seg.lit_far | seg.shadow_far) & used & (y > 0))
    xs, ys = (cols + 0.5) * seg.unit, (rows + 0.5) * seg.unit
    a = np.column_stack([np.ones_like(xs), xs - xs.mean(), ys - ys.mean(),
                         seg.shadow_far[rows, cols].astype(float)])
    ref = np.linalg.lstsq(a, np.log(y[rows, cols].astype(float)), rcond=None)[0][1:3]
    assert abs(ref[0]) > 1e-4  # the scene has a gradient to find
    np.testing.assert_allclose(g, ref, rtol=1e-10)
