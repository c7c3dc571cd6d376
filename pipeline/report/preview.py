"""``sunshade preview PHOTO OUT.png``: the photo as the ROI flags see it, on a labelled pixel grid.

The picture is the relative luminance of every sample (exposure-normalised,
:mod:`sunshade.app.preview`), tone-mapped with the sRGB curve from a white at
the 99.5th percentile, with the clipped samples in red, and axes and grid
lines in full-resolution pixel coordinates: the numbers ``--lit-roi X,Y,W,H``
takes.  :func:`display_image` is also the picture embedded in ``sunshade
pick``'s page.  matplotlib is imported only to draw the PNG.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sunshade.errors import UsageError
from sunshade.io.atomic import atomic_path
from sunshade.physics.tone import srgb_decode, srgb_encode

__all__ = [
    "CLIPPED_RGB",
    "DISPLAY_MAX_PX",
    "DisplayImage",
    "display_image",
    "write_preview_png",
]


#: Colour of a display pixel that holds a clipped sample [8-bit sRGB].
CLIPPED_RGB = (235, 30, 45)


#: Longest side of the displayed picture [display pixels]; a display pixel is
#: the mean of a square block of samples.
DISPLAY_MAX_PX = 1400


@dataclass(frozen=True)
class DisplayImage:
    """A frame reduced for display: 8-bit sRGB pixels, each the mean of a square block of samples.

    Attributes
    ----------
    rgb
        (H, W, 3) uint8 display pixels; a block with any clipped sample is :data:`CLIPPED_RGB`.
    block_px
        Side of a display pixel [full-resolution px].
    white
        Relative luminance shown as white [same units as the frame].
    clipped_fraction
        Clipped samples / all samples of the frame [1].
    """

    rgb: np.ndarray = field(repr=False)
    block_px: int
    white: float
    clipped_fraction: float


def _block_sums(a: np.ndarray, b: int) -> np.ndarray:
    h, w = a.shape
    rows, cols = -(-h // b), -(-w // b)
    padded = np.zeros((rows * b, cols * b), dtype=np.float64)
    padded[:h, :w] = a
    return padded.reshape(rows, b, cols, b).sum(axis=(1, 3))


def display_image(frame, *, max_px: int = DISPLAY_MAX_PX) -> DisplayImage:
    """The frame as a small sRGB picture: block means of the used samples, clipped blocks in red.

    Parameters
    ----------
    frame
        :class:`sunshade.app.preview.FrameLuminance`.
    max_px
        Longest side of the picture [display pixels].

    Returns
    -------
    DisplayImage
    """
    h, w = frame.luminance.shape
    b = max(1, -(-max(h, w) // int(max_px)))
    used = frame.used
    sums = _block_sums(np.where(used, frame.luminance, 0.0), b)
    counts = _block_sums(used, b)
    clipped = _block_sums(frame.clipped, b) > 0
    mean = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
    good = frame.luminance[used]
    white = float(np.percentile(good, 99.5)) if good.size else 1.0
    white = white if white > 0 else 1.0
    grey = np.rint(srgb_encode(mean / white) * 255.0).astype(np.uint8)
    rgb = np.repeat(grey[..., None], 3, axis=2)
    rgb[clipped] = CLIPPED_RGB
    frac = float(np.count_nonzero(frame.clipped)) / frame.clipped.size if frame.clipped.size else 0.0
    return DisplayImage(rgb, b * frame.unit, white, frac)


def write_preview_png(frame, path, *, rois=None) -> Path:
    """Write the preview PNG: the picture, a pixel grid in full-resolution coordinates, a luminance scale.

    Parameters
    ----------
    frame
        :class:`sunshade.app.preview.FrameLuminance`.
    path
        Destination ``.png`` [file path]; written atomically, never over the photo.
    rois
        ``{"lit": (x, y, w, h), "shadow": ...}`` [px] to outline, or None.

    Returns
    -------
    pathlib.Path
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import FuncNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle
    from matplotlib.ticker import AutoMinorLocator, MaxNLocator

    out = Path(path)
    if out.suffix.lower() != ".png":
        raise UsageError(f"{path}: the preview is a PNG; give a file name ending in .png")
    disp = display_image(frame)
    W, H = frame.width_px, frame.height_px
    aspect = H / W
    fig = Figure(figsize=(12.5, max(4.0, 11.0 * aspect + 1.6)), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.07, 0.08, 0.8, 0.84))
    # The last display pixel of a row may hold a partial block: the picture spans whole blocks.
    rows, cols = disp.rgb.shape[:2]
    ax.imshow(disp.rgb, extent=(0, cols * disp.block_px, rows * disp.block_px, 0), interpolation="nearest")
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_locator(MaxNLocator(nbins=12, steps=[1, 2, 2.5, 5, 10], integer=True))
        axis.set_minor_locator(AutoMinorLocator())
    ax.tick_params(axis="x", top=True, labeltop=True, labelsize=8, which="both")
    ax.tick_params(axis="y", right=True, labelsize=8, which="both")
    ax.grid(True, which="major", color="#40c0ff", alpha=0.45, lw=0.6)
    ax.grid(True, which="minor", color="#40c0ff", alpha=0.18, lw=0.4)
    ax.set_xlim(0, W)
    ax.set_ylim(H, 0)
    ax.set_xlabel("x [px]  (--lit-roi X,Y,W,H: X, W along this axis)")
    ax.set_ylabel("y [px]")
    for name, colour in (("lit", "#ffb000"), ("shadow", "#2f7dff")):
        roi = (rois or {}).get(name)
        if roi is not None:
            x, y, rw, rh = roi
            ax.add_patch(Rectangle((x, y), rw, rh, fill=False, ec=colour, lw=2.0,
                                   label=f"{name} {x},{y},{rw},{rh}"))
    if rois:
        ax.legend(loc="lower right", fontsize=8, framealpha=0.8)
    info = frame.info
    camera = " ".join(v for v in (info.get("make"), info.get("model")) if v)
    title = f"{info.get('file')}: {W} x {H} px" + (f", {camera}" if camera else "") + \
        (f", {info['time']}" if info.get("time") else "")
    ax.set_title(title + f"\n{frame.orientation_note}; red: clipped ({100 * disp.clipped_fraction:.2f} % of "
                 "samples)", fontsize=9, pad=24)
    white = disp.white
    norm = FuncNorm((lambda v: srgb_encode(np.asarray(v) / white),
                     lambda c: srgb_decode(np.asarray(c)) * white), vmin=0.0, vmax=white)
    cax = fig.add_axes((0.9, 0.08, 0.018, 0.84))
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap="gray"), cax=cax)
    cb.set_label("relative luminance Y N^2/(t S) (exposure-normalised; sRGB display)", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    with atomic_path(out, inputs=(frame.path,)) as tmp:
        fig.savefig(tmp, format="png")
    return out
