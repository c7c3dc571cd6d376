"""Helpers of the image tests: synthetic scenes rendered in memory and wrapped as a decoded RAW
image, so a hundred scenes cost no file I/O."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def as_image(mosaic, camera, exposure, name="scene.dng"):
    """A decoded-RAW :class:`Image` of a synthetic mosaic."""
    from sunshade.io.decode import Image

    return Image(path=Path(name), kind="raw", format="dng", width=mosaic.shape[1], height=mosaic.shape[0],
                 unit=2, camera_to_xyz=np.linalg.inv(camera.matrix), matrix_source="synthetic",
                 exposure=exposure,
                 mosaic=mosaic, pattern=np.array(camera.site_channels).reshape(2, 2),
                 black=np.array(camera.black_per_site, dtype=float).reshape(2, 2),
                 white=float(camera.white_level))


def scene_image(seed, *, bits=14, noise="low", iso=100.0, camera="canon-eos-5d-mark-ii", **params):
    """(image, render) of one single-frame scene; the exposure keeps the DN level fixed across ISO."""
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.scene import SceneParams, render_single

    cam = get_camera(camera).with_options(bits=bits)
    exp = Exposure(exposure_time_s=(1 / 500) * 100 / iso, f_number=8.0, iso=iso)
    res = render_single(SceneParams(**params), cam, np.random.default_rng(seed), exposure=exp, noise=noise)
    return as_image(res.frame.mosaic, cam, res.frame.exposure), res
