"""Orientation of the inputs OpenImageIO reads that the synthetic scenes do not write: Radiance HDR
(its resolution string, one per orientation) and PNG (eXIf).  The pixels come back in stored order
with the Orientation that turns them into what a viewer shows."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.orient import to_viewer
from sunshade.io.decode import read_image
from sunshade.synthetic import writers

H, W = 6, 10
VIEW = np.random.default_rng(4).uniform(0.05, 1.0, size=(H, W, 3)).astype(np.float32)


def _stored(slow: str, fast: str) -> np.ndarray:
    """The scanlines a Radiance file with the resolution axes ``slow fast`` stores, written from the
    format's definition ("-Y" = from the top, "+X" = from the left), not from sunshade's tables."""
    r, c = np.arange(H), np.arange(W)
    axes = {"-Y": r, "+Y": r[::-1], "+X": c, "-X": c[::-1]}
    if slow[1] == "Y":  # scanlines are rows
        return VIEW[axes[slow]][:, axes[fast]]
    return VIEW.transpose(1, 0, 2)[axes[slow]][:, axes[fast]]  # scanlines are columns


#: Radiance resolution strings and the EXIF Orientation a viewer applies to the stored scanlines.
RADIANCE = {"-Y +X": 1, "-Y -X": 2, "+Y -X": 3, "+Y +X": 4, "+X -Y": 5, "-X -Y": 6, "-X +Y": 7, "+X +Y": 8}


@pytest.mark.parametrize("axes", list(RADIANCE))
def test_radiance_hdr_resolution_strings(tmp_path, axes):
    import OpenImageIO as oiio

    slow, fast = axes.split()
    stored = _stored(slow, fast)
    p = writers.oiio_write(tmp_path / "plain.hdr", stored, "hdr", oiio.FLOAT, None)
    data = p.read_bytes()
    line = f"-Y {stored.shape[0]} +X {stored.shape[1]}\n".encode()
    assert data.count(line) == 1
    turned = f"{slow} {stored.shape[0]} {fast} {stored.shape[1]}\n".encode()
    (tmp_path / "turned.hdr").write_bytes(data.replace(line, turned))
    img = read_image(tmp_path / "turned.hdr")
    assert img.orientation == RADIANCE[axes] and (img.height, img.width) == stored.shape[:2]
    # RGBE: 8-bit mantissas under a shared exponent.
    np.testing.assert_allclose(to_viewer(img.rgb, img.orientation), VIEW, atol=1 / 128)


@pytest.mark.parametrize("orientation", range(1, 9))
def test_png_orientation(tmp_path, orientation):
    import OpenImageIO as oiio

    from sunshade.image.orient import to_sensor

    stored = np.ascontiguousarray(to_sensor(VIEW, orientation))
    pixels = np.rint(stored * 65535).astype(np.uint16)
    p = writers.oiio_write(tmp_path / "frame.png", pixels, "png", oiio.UINT16, {"Orientation": orientation})
    img = read_image(p)
    assert img.orientation == orientation and (img.height, img.width) == stored.shape[:2]
    assert to_viewer(img.rgb, img.orientation).shape == VIEW.shape
