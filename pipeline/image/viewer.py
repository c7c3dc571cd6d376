"""The frame as an image viewer shows it: luminance per sample, clipped samples, and the ROI mapping.

What a preview, a region picker or a plot needs of a decoded image, in one
call: :func:`viewer_frame` gives the exposure-normalised luminance of every
sample (2×2 CFA superpixel for Bayer RAW, one pixel for RGB), the mask of
clipped samples, both turned to the viewer's orientation (EXIF Orientation
applied), and the mapping of rectangles between viewer and sensor
coordinates (the one :func:`sunshade.image.regions.place_roi` uses).  The
lens-falloff correction attached to the image (``Image.falloff``) is
applied, as it is to every measured region.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.orient import (
    ORIENTATION_NAMES,
    sensor_to_viewer_rect,
    to_viewer,
    viewer_shape,
    viewer_to_sensor_rect,
)
from sunshade.image.samples import samples

__all__ = [
    "ViewerFrame",
    "viewer_frame",
]


@dataclass(frozen=True)
class ViewerFrame:
    """A decoded frame on its sample grid, in viewer orientation.

    Attributes
    ----------
    luminance
        (h, w) float32 relative luminance per sample, exposure-normalised
        (camera Y x the exposure's scale), viewer orientation [relative].
    clipped
        (h, w) bool: a sample with a site/channel at or above the clip level.
    unit
        Side of a sample [px] (2 for Bayer RAW, 1 for RGB).
    orientation
        EXIF Orientation [1–8].
    sensor_shape
        (height, width) of the stored frame [px].
    """

    luminance: np.ndarray
    clipped: np.ndarray
    unit: int
    orientation: int
    sensor_shape: tuple[int, int]

    @property
    def viewer_shape(self) -> tuple[int, int]:
        """(height, width) of the frame as a viewer shows it [px]."""
        return viewer_shape(self.sensor_shape, self.orientation)

    @property
    def orientation_name(self) -> str:
        return ORIENTATION_NAMES.get(self.orientation, "normal")

    def viewer_to_sensor(self, rect) -> tuple[int, int, int, int]:
        """(x, y, w, h) in viewer coordinates → the same pixels in sensor coordinates [px]."""
        return viewer_to_sensor_rect(rect, self.orientation, self.sensor_shape)

    def sensor_to_viewer(self, rect) -> tuple[int, int, int, int]:
        """(x, y, w, h) in sensor coordinates → viewer coordinates [px]."""
        return sensor_to_viewer_rect(rect, self.orientation, self.sensor_shape)


def viewer_frame(image, *, clip_threshold: float = 0.98, exposure=None) -> ViewerFrame:
    """The whole frame's luminance and clipped samples as a viewer shows them.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image` (pixels not released).
    clip_threshold
        See :func:`sunshade.image.samples.samples` [1].
    exposure
        :class:`sunshade.image.exposure.Exposure` to normalise with (default the image's own).

    Returns
    -------
    ViewerFrame
        The arrays are views turned to the viewer (no copy beyond the samples).
    """
    s = samples(image, None, clip_threshold=clip_threshold)
    y = camera_to_luminance(s.rgb, np.asarray(image.camera_to_xyz, dtype=np.float32))
    scale = (exposure or image.exposure).scale
    lum = (y * np.float32(scale)).astype(np.float32, copy=False)
    o = getattr(image, "orientation", 1)
    return ViewerFrame(luminance=to_viewer(lum, o), clipped=to_viewer(s.clipped, o), unit=s.unit,
                       orientation=o, sensor_shape=(image.height, image.width))
