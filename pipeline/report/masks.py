"""``--save-masks DIR``: the measured regions of an automatic solve as PNG masks at full resolution."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sunshade.errors import UsageError
from sunshade.image.orient import to_viewer
from sunshade.io.decode import read_image

__all__ = [
    "save_masks",
]


def _write_png(path: Path, mask: np.ndarray, unit: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import image as mpimg

    full = np.repeat(np.repeat(np.asarray(mask, dtype=bool), unit, axis=0), unit, axis=1)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        mpimg.imsave(tmp, np.where(full, 255, 0).astype(np.uint8), cmap="gray", vmin=0, vmax=255,
                     format="png")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def save_masks(sol, outdir) -> list[Path]:
    """Write the masks of a solution as 8-bit PNGs (255 inside) at the image's pixel size.

    Auto regions: ``shadow.png`` and ``lit.png`` (the detected classes),
    ``shadow_measured.png`` and ``lit_measured.png`` (the paired bands that
    were measured).  ROIs: the two measured rectangles.  Every mask is as an
    image viewer shows the photo (its EXIF Orientation applied).

    Parameters
    ----------
    sol
        A :class:`sunshade.app.result.Solution`.
    outdir
        Folder (created).

    Returns
    -------
    list of pathlib.Path
        The files written.
    """
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{out}: cannot create the mask folder ({exc.strerror})") from None
    art = getattr(sol, "artifacts", None) or {}
    orient = art.get("orientation") or (1, 1)
    written = []
    seg = art.get("segmentation")
    if seg is not None:
        for name, m in (("shadow", seg.shadow), ("lit", seg.lit), ("shadow_measured", seg.shadow_band),
                        ("lit_measured", seg.lit_band)):
            p = out / f"{name}.png"
            _write_png(p, to_viewer(m, orient[0]), seg.unit)
            written.append(p)
        return written
    if "pair_masks" in art:
        for name, m, reg, o in (("lit_measured", art["pair_masks"][0], sol.lit, orient[0]),
                                ("shadow_measured", art["pair_masks"][1], sol.shadow, orient[1])):
            p = out / f"{name}.png"
            _write_png(p, to_viewer(m, o), reg.unit)
            written.append(p)
        return written

    for name, reg in (("lit_measured", sol.lit), ("shadow_measured", sol.shadow)):
        img = read_image(reg.path, max_megapixels=sol.settings.max_megapixels,
                         colourspace=sol.settings.colourspace)
        u = img.unit
        m = np.zeros((img.height // u, img.width // u), dtype=bool)
        if reg.roi is not None:
            x, y, w_, h_ = reg.roi
            m[y // u:(y + h_) // u, x // u:(x + w_) // u] = True
        else:
            m[:] = True
        o = img.orientation
        img.release()
        p = out / f"{name}.png"
        _write_png(p, to_viewer(m, o), u)
        written.append(p)
    return written
