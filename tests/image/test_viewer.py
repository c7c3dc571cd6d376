"""sunshade.image.viewer: the whole frame's luminance and clipped samples as a viewer shows them
(what plots, previews and region pickers draw), with the lens-falloff correction of the run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.image.viewer import viewer_frame
from sunshade.io.decode import read_image


@pytest.mark.parametrize("orientation", [1, 2, 6, 8])
def test_viewer_frame_is_the_sensor_frame_turned(tmp_path, orientation):
    synthetic.make_single(tmp_path, formats="dng,exr", noise="none", seed=3, size=(96, 64), occluder="edge",
                          orientation=orientation)
    umbra = np.load(tmp_path / "umbra_mask.npy")  # as a viewer shows the frame
    for name, unit in (("frame.dng", 2), ("frame.exr", 1)):
        img = read_image(tmp_path / name)
        vf = viewer_frame(img)
        assert vf.orientation == orientation and vf.unit == unit
        assert vf.viewer_shape == umbra.shape and vf.sensor_shape == (64, 96)
        assert vf.luminance.shape == (umbra.shape[0] // unit, umbra.shape[1] // unit) == vf.clipped.shape
        # Dark where the viewer's umbra is: the turn is the viewer's.
        shade = umbra[unit // 2::unit, unit // 2::unit]
        assert np.median(vf.luminance[shade]) < 0.5 * np.median(vf.luminance[~shade])
        rect = (4, 6, 10, 8)
        assert vf.sensor_to_viewer(vf.viewer_to_sensor(rect)) == rect
        assert not vf.clipped.any()
        img.release()


def test_viewer_frame_applies_the_falloff_and_exposure(tmp_path):
    synthetic.make_single(tmp_path, noise="none", seed=3, size=(160, 120), occluder="edge",
                          falloff_corner=0.5, texture_amplitude=0.0, albedo_gradient=0.0)
    from sunshade.app.falloff import FalloffRequest, FalloffRun

    img = read_image(tmp_path / "frame.dng")
    plain = viewer_frame(img)
    FalloffRun(FalloffRequest()).prepare(img, [])  # the file's GainMaps, as a run applies them
    corrected = viewer_frame(img)
    ratio = corrected.luminance / plain.luminance
    h, w = ratio.shape
    assert ratio[0, 0] > 1.8 and ratio[h // 2, w // 2] == pytest.approx(1.0, abs=0.01)
    brighter = replace(img.exposure, exposure_time_s=img.exposure.exposure_time_s / 2)
    np.testing.assert_allclose(viewer_frame(img, exposure=brighter).luminance, 2 * corrected.luminance,
                               rtol=1e-5)
    img.release()
