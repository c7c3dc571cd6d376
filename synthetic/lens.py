"""A lens for the synthetic camera: radial falloff (vignetting) and the GainMaps that undo it.

:func:`relative_illumination` is the fraction of the centre's light the lens
passes to each pixel, ``1 − (1 − corner) r²`` with r = 1 at the corners
(the form of a typical lens's falloff; ``corner`` is what reaches a corner);
:func:`apply_falloff` darkens a rendered frame by it before the camera
records it, and :func:`phone_gain_maps` writes its inverse as a phone or
GoPro does: four GainMaps in OpcodeList2, one per CFA site (pitch 2), on a
grid of map points from edge to edge.

References
----------
.. [1] Adobe, DNG Specification 1.7.1.0, ch. 7 (GainMap); AOSP ``DngCreator``
   (``OpcodeListBuilder::addBayerGainMapsForMetadata``).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "relative_illumination",
    "apply_falloff",
    "phone_gain_maps",
    "linear_stack",
]


def relative_illumination(shape, corner: float, rows=None, cols=None) -> np.ndarray:
    """The light the lens passes to each pixel, relative to the centre [1].

    Parameters
    ----------
    shape
        (height, width) of the frame [px].
    corner
        Relative illumination at the corners, in (0, 1] [1].
    rows, cols
        Pixel coordinates to evaluate at [px] (pixel centres at +0.5); default every pixel.

    Returns
    -------
    numpy.ndarray
        (len(rows), len(cols)) float64.
    """
    if not 0 < corner <= 1:
        raise ValueError(f"corner must be in (0, 1], got {corner!r}")
    h, w = shape
    rows = np.arange(h) if rows is None else np.asarray(rows, dtype=np.float64)
    cols = np.arange(w) if cols is None else np.asarray(cols, dtype=np.float64)
    y = (rows + 0.5 - h / 2) / (h / 2)
    x = (cols + 0.5 - w / 2) / (w / 2)
    r2 = (y[:, None] ** 2 + x[None, :] ** 2) / 2.0
    return 1.0 - (1.0 - corner) * r2


def apply_falloff(frame, corner: float) -> None:
    """Darken a :class:`sunshade.synthetic.scene.Frame` by the lens falloff (in place, on its albedo)."""
    shape = np.shape(frame.albedo)
    frame.albedo = (np.asarray(frame.albedo) * relative_illumination(shape, corner)).astype(np.float32)


def phone_gain_maps(shape, corner: float, *, points: int = 17) -> list[dict]:
    """Four OpcodeList2 GainMaps (one per CFA site, pitch 2) that undo :func:`relative_illumination`.

    Parameters
    ----------
    shape
        (height, width) of the ActiveArea [px].
    corner
        As for :func:`relative_illumination` [1].
    points
        Map points along each side.

    Returns
    -------
    list of dict
        For :func:`sunshade.synthetic.writers.gain_map_opcodes`.
    """
    h, w = shape
    rel = np.linspace(0.0, 1.0, points)
    # The DNG SDK evaluates a map at (row + 0.5) / H: the map point at relative v is pixel v H - 0.5.
    gains = 1.0 / relative_illumination(shape, corner, rows=rel * h - 0.5, cols=rel * w - 0.5)
    return [{"top": t, "left": l, "bottom": h, "right": w, "row_pitch": 2, "col_pitch": 2, "gains": gains}
            for t in (0, 1) for l in (0, 1)]


def linear_stack(frame, camera, *, black, white, rng=None, noise: str = "none") -> np.ndarray:
    """The stored (H, W, 3) uint16 camera RGB of a frame, as a LinearRaw DNG holds it [DN].

    Camera-native signal of every channel at every pixel (the demosaiced
    image a phone's computational RAW stores), scaled as the CFA camera
    scales it, plus ``black``, rounded and clipped to ``white`` (per channel).
    ``noise="low"`` adds Gaussian noise of the shot-noise size.
    """
    m = camera.matrix
    s_sun = m @ (frame.tint * frame.light.E_sun_XYZ)
    s_sky = m @ (frame.tint * frame.light.E_sky_XYZ)
    scale = camera.dn_per_signal(frame.exposure)
    out = []
    for c in range(3):
        dn = np.asarray(frame._signal(s_sun[c], s_sky[c]), dtype=np.float64) * scale
        if noise != "none":
            dn = dn + rng.normal(0.0, 1.0, dn.shape) * np.sqrt(np.clip(dn, 1.0, None) / 4.0)
        out.append(np.clip(np.rint(dn + black[c]), 0, white[c]))
    return np.stack(out, axis=2).astype(np.uint16)
