"""Orientation: the sensor's pixel order and the one an image viewer shows.

A camera stores its pixels in the sensor's order and records how to turn
them for display in the EXIF/TIFF ``Orientation`` tag (1–8).  LibRaw reports
the same as ``sizes.flip``, a bit field: 4 = transpose (rows become columns),
2 = flip the rows, 1 = flip the columns, applied in that order to the
viewer's coordinates to find the sensor pixel (``flip_index`` in LibRaw).
EXIF → flip is ``int("50132467"[orientation & 7])``.

sunshade measures in sensor coordinates (the CFA tile and every DNG
opcode live there) and shows and takes rectangles in viewer coordinates:
an ROI picked in a viewer is mapped to the sensor here, and masks and
plots are turned to the viewer with :func:`to_viewer` (numpy views, no
copy).

Rectangles are ``(x, y, w, h)`` [px], half-open, as everywhere in sunshade.

References
----------
.. [1] CIPA DC-008-2019, Exif 2.32, tag 0x0112 Orientation.
.. [2] LibRaw, ``src/metadata/tiff.cpp`` (``"50132467"[get2() & 7]``) and
   ``flip_index`` in ``src/write/file_write.cpp``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "ORIENTATION_NAMES",
    "EXIF_TO_FLIP",
    "FLIP_TO_EXIF",
    "flip_of",
    "orientation_of_flip",
    "viewer_shape",
    "viewer_to_sensor_rect",
    "sensor_to_viewer_rect",
    "to_viewer",
    "to_sensor",
]


#: What a viewer does with each EXIF Orientation value.
ORIENTATION_NAMES = {
    1: "normal",
    2: "mirrored left-right",
    3: "rotated 180°",
    4: "mirrored top-bottom",
    5: "transposed (mirrored and rotated 90° CCW)",
    6: "rotated 90° CW",
    7: "transverse (mirrored and rotated 90° CW)",
    8: "rotated 90° CCW",
}


#: EXIF Orientation → LibRaw ``flip`` (LibRaw's own table).
EXIF_TO_FLIP = {o: int("50132467"[o & 7]) for o in range(1, 9)}


#: LibRaw ``flip`` → EXIF Orientation.
FLIP_TO_EXIF = {f: o for o, f in EXIF_TO_FLIP.items()}


def flip_of(orientation: int) -> int:
    """LibRaw's ``flip`` bits of an EXIF Orientation [1–8]; anything else counts as 1 (normal).

    Examples
    --------
    >>> [flip_of(o) for o in range(1, 9)]
    [0, 1, 3, 2, 4, 6, 7, 5]
    """
    try:
        return EXIF_TO_FLIP.get(int(orientation), 0)
    except (TypeError, ValueError):
        return 0


def orientation_of_flip(flip: int) -> int:
    """EXIF Orientation [1–8] of LibRaw's ``flip`` bits [0–7]; anything else is 1.

    Examples
    --------
    >>> orientation_of_flip(6), orientation_of_flip(5)
    (6, 8)
    """
    try:
        return FLIP_TO_EXIF.get(int(flip), 1)
    except (TypeError, ValueError):
        return 1


def viewer_shape(sensor_shape, orientation: int) -> tuple[int, int]:
    """(height, width) a viewer shows for a sensor frame of ``sensor_shape`` (height, width) [px]."""
    h, w = int(sensor_shape[0]), int(sensor_shape[1])
    return (w, h) if flip_of(orientation) & 4 else (h, w)


def viewer_to_sensor_rect(rect, orientation: int, sensor_shape) -> tuple[int, int, int, int]:
    """The sensor rectangle of a viewer rectangle (the same pixels).

    Parameters
    ----------
    rect
        (x, y, w, h) in viewer coordinates [px].
    orientation
        EXIF Orientation of the frame [1–8].
    sensor_shape
        (height, width) of the sensor frame [px].

    Returns
    -------
    tuple of int
        (x, y, w, h) in sensor coordinates [px].

    Examples
    --------
    A 90° CW rotation of a 40 x 60 (h x w) sensor frame: the viewer's top-left
    corner is the sensor's bottom-left.

    >>> viewer_to_sensor_rect((0, 0, 10, 5), 6, (40, 60))
    (0, 30, 5, 10)
    """
    x, y, w, h = (int(v) for v in rect)
    t, l, b, r = y, x, y + h, x + w
    flip = flip_of(orientation)
    H, W = int(sensor_shape[0]), int(sensor_shape[1])
    if flip & 4:
        t, l, b, r = l, t, r, b
    if flip & 2:
        t, b = H - b, H - t
    if flip & 1:
        l, r = W - r, W - l
    return l, t, r - l, b - t


def sensor_to_viewer_rect(rect, orientation: int, sensor_shape) -> tuple[int, int, int, int]:
    """The viewer rectangle of a sensor rectangle (inverse of :func:`viewer_to_sensor_rect`).

    Examples
    --------
    >>> sensor_to_viewer_rect((0, 30, 5, 10), 6, (40, 60))
    (0, 0, 10, 5)
    """
    x, y, w, h = (int(v) for v in rect)
    t, l, b, r = y, x, y + h, x + w
    flip = flip_of(orientation)
    H, W = int(sensor_shape[0]), int(sensor_shape[1])
    if flip & 2:
        t, b = H - b, H - t
    if flip & 1:
        l, r = W - r, W - l
    if flip & 4:
        t, l, b, r = l, t, r, b
    return l, t, r - l, b - t


def to_viewer(array: np.ndarray, orientation: int) -> np.ndarray:
    """An array on the sensor's grid (rows, columns, ...) as a viewer shows it (a view).

    Works on any grid aligned with the frame (pixels, CFA samples, cells):
    only the axis order and direction change.

    Examples
    --------
    >>> a = np.arange(6).reshape(2, 3)
    >>> to_viewer(a, 6).tolist()   # rotated 90° CW
    [[3, 0], [4, 1], [5, 2]]
    """
    a = np.asarray(array)
    flip = flip_of(orientation)
    if flip & 1:
        a = a[:, ::-1]
    if flip & 2:
        a = a[::-1, :]
    if flip & 4:
        a = a.swapaxes(0, 1)
    return a


def to_sensor(array: np.ndarray, orientation: int) -> np.ndarray:
    """The inverse of :func:`to_viewer`: a viewer-oriented array on the sensor's grid (a view).

    Examples
    --------
    >>> a = np.arange(6).reshape(2, 3)
    >>> bool((to_sensor(to_viewer(a, 7), 7) == a).all())
    True
    """
    a = np.asarray(array)
    flip = flip_of(orientation)
    if flip & 4:
        a = a.swapaxes(0, 1)
    if flip & 2:
        a = a[::-1, :]
    if flip & 1:
        a = a[:, ::-1]
    return a
