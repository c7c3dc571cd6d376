"""Picking regions: a photo's luminance as ``--lit-roi``/``--shadow-roi`` see it, and a statistics grid.

``sunshade preview`` and ``sunshade pick`` show a photo so that a person can
choose the lit and the shadowed rectangle and type them as flags.  What they
show is what ``solve`` measures:

* the **relative luminance** of every sample (CIE Y from the camera's own
  matrix, times the exposure scale N²/(t·S), the numbers of
  ``mean_relative_luminance``), so two photos of one scene at different
  exposures look alike;
* the **clipped** samples (any site at or above the clip level: ``solve``
  excludes them);
* in the **coordinates the ROI flags read** (:func:`to_roi_coordinates`), in
  full-resolution pixels;
* a coarse grid of per-cell sums (:class:`StatsGrid`), from which the mean
  and the clipped fraction of any rectangle on cell boundaries follow exactly:
  the same samples, the same exclusions as ``solve``'s ROI statistics.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sunshade.app.falloff import FalloffRequest, FalloffRun
from sunshade.app.sunpos import capture_time_place
from sunshade.errors import UsageError
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.orient import to_viewer
from sunshade.image.samples import samples
from sunshade.io.decode import read_image

__all__ = [
    "ROI_COORDINATES",
    "STATS_MAX_CELLS",
    "FrameLuminance",
    "Preview",
    "PreviewRequest",
    "RectStats",
    "StatsGrid",
    "frame_luminance",
    "preview",
    "rect_stats",
    "roi_plane",
    "stats_grid",
    "to_roi_coordinates",
]


#: Cells of the statistics grid along the frame's longer side [1]: about 48 000
#: cells for a 3:2 frame, ~1 MB in the page, cells of 16 px on a 12 MP frame.
STATS_MAX_CELLS = 256


@dataclass(frozen=True)
class PreviewRequest:
    """What ``preview`` and ``pick`` read a photo with (``solve``'s meanings and defaults).

    Attributes
    ----------
    max_megapixels
        Refuse larger frames [MP].
    colourspace
        RGB colourspace of linear RGB input [text].
    clip_threshold
        Fraction of the white level at or above which a value is clipped [1].
    stats_max_cells
        Cells of the statistics grid along the longer side [1].
    """

    max_megapixels: float = 400.0
    colourspace: str = "sRGB"
    clip_threshold: float = 0.98
    stats_max_cells: int = STATS_MAX_CELLS


@dataclass(frozen=True)
class FrameLuminance:
    """A photo's relative luminance on its sample grid, and what ``solve`` would exclude.

    Attributes
    ----------
    path
        The photo [file path].
    luminance
        (h, w) float32 relative luminance Y·N²/(t·S) of each sample [arbitrary, common units].
    clipped
        (h, w) bool: a site at or above the clip level (excluded by ``solve``).
    excluded
        (h, w) bool: at the ADC floor, not finite, or a negative luminance in a float file (also excluded; not clipped).
    unit
        Side of a sample [px] (2 for Bayer RAW, 1 for RGB images).
    orientation
        The file's EXIF/TIFF Orientation (1-8; 1 when it has none) [1].
    coordinates
        What the planes' rows and columns are: ``"sensor"`` or ``"viewer"`` [text].
    kind
        ``"raw"``, ``"linear"`` or ``"display"`` [text].
    info
        Text about the photo for the page and the plot: ``file``, ``make``,
        ``model``, ``time``, ``exposure`` [text].
    warnings
        What the reader must know (a display-referred file, missing exposure) [text].
    """

    path: Path
    luminance: np.ndarray = field(repr=False)
    clipped: np.ndarray = field(repr=False)
    excluded: np.ndarray = field(repr=False)
    unit: int
    orientation: int
    coordinates: str
    kind: str
    info: dict
    warnings: tuple[str, ...] = ()

    @property
    def width_px(self) -> int:
        """Width covered by whole samples [px] (an odd last column of a Bayer frame is left out)."""
        return self.luminance.shape[1] * self.unit

    @property
    def height_px(self) -> int:
        """Height covered by whole samples [px]."""
        return self.luminance.shape[0] * self.unit

    @property
    def used(self) -> np.ndarray:
        """(h, w) bool: the samples ``solve`` measures."""
        return ~(self.clipped | self.excluded)

    @property
    def orientation_note(self) -> str:
        """One line on the coordinates, for the page and the plot [text]."""
        if self.orientation == 1:
            return "EXIF Orientation 1: sensor and viewer coordinates are the same"
        if self.coordinates == "viewer":
            return f"viewer orientation (EXIF Orientation {self.orientation} applied)"
        return (f"sensor orientation (EXIF Orientation {self.orientation} not applied): "
                "give these coordinates with --roi-coords sensor")


def _exposure_text(e) -> str:
    """``1/455 s, f/2.8, ISO 100`` (``missing: iso`` where the file does not say)."""
    if e.missing:
        return "missing: " + ", ".join(e.missing)
    t = e.exposure_time_s
    shutter = f"1/{1 / t:.0f} s" if t < 0.5 else f"{t:g} s"
    return f"{shutter}, f/{e.f_number:g}, ISO {e.iso:g}"


def frame_luminance(path, request: PreviewRequest = PreviewRequest()) -> FrameLuminance:
    """Relative luminance and the clipped mask of every sample of a photo, in sensor orientation.

    Parameters
    ----------
    path
        A photo ``solve`` reads (RAW, TIFF, EXR, JPEG ...) [file path].
    request
        How to read it.

    Returns
    -------
    FrameLuminance
        ``coordinates == "sensor"``: rows and columns as the file stores them.

    Raises
    ------
    sunshade.errors.UnreadableFileError
        The file cannot be decoded.
    """
    img = read_image(path, max_megapixels=request.max_megapixels, colourspace=request.colourspace)
    warnings: list[str] = []
    try:
        # The page's means must be solve's: the same default falloff correction (the file's GainMap).
        FalloffRun(FalloffRequest(clip_threshold=request.clip_threshold, max_megapixels=request.max_megapixels,
                                  colourspace=request.colourspace)).prepare(img, warnings)
        s = samples(img, None, clip_threshold=request.clip_threshold)
        scale = np.float32(img.exposure.scale)
        lum = camera_to_luminance(s.rgb, img.camera_to_xyz.astype(np.float32)) * scale
        excluded = s.unmeasurable
        lum = np.where(excluded, np.float32(0.0), lum).astype(np.float32)
        meta = img.metadata or {}
        e = img.exposure
        info = {"file": img.path.name, "make": meta.get("make"), "model": meta.get("model"),
                "time": capture_time_place(meta).iso_time,
                "exposure": _exposure_text(e)}
        warnings = [*img.warnings, *warnings]
        if e.missing:
            warnings.append(f"{img.path.name}: no {', '.join(e.missing)} in the metadata: its luminance "
                            "is not comparable with another photo's")
        frame = FrameLuminance(img.path, lum, s.clipped.copy(), excluded.copy(), s.unit,
                               img.orientation, "sensor", img.kind, info, tuple(warnings))
    finally:
        img.release()
    return frame


#: The coordinates ``--lit-roi``/``--shadow-roi`` read by default, and so the
#: ones :func:`to_roi_coordinates` returns: ``"viewer"`` (``solve`` applies the
#: EXIF Orientation to ROIs unless ``--roi-coords sensor``) [text].
ROI_COORDINATES = "viewer"


def roi_plane(sensor_plane: np.ndarray, orientation: int) -> np.ndarray:
    """A sensor-space plane in the coordinates the ROI flags read: the one orientation step of preview and pick.

    ``--lit-roi``/``--shadow-roi`` read viewer coordinates
    (:data:`ROI_COORDINATES`), so the plane is turned by the EXIF Orientation
    (:func:`sunshade.image.orient.to_viewer`: flips and a transpose); nothing
    else in preview or pick turns pixels.

    Parameters
    ----------
    sensor_plane
        (h, w) array on the sensor's sample grid, as the file stores it [any].
    orientation
        The file's EXIF/TIFF Orientation [1-8].

    Returns
    -------
    numpy.ndarray
        The plane in :data:`ROI_COORDINATES`.
    """
    if not 1 <= int(orientation) <= 8:
        raise ValueError(f"orientation must be an EXIF Orientation 1-8, got {orientation!r}")
    return to_viewer(sensor_plane, int(orientation))


def to_roi_coordinates(frame: FrameLuminance) -> FrameLuminance:
    """The frame in the coordinates ``--lit-roi``/``--shadow-roi`` read (:data:`ROI_COORDINATES`).

    ``solve`` reads ROIs in these coordinates, so the preview, the page, the
    statistics grid and the flags they print all go through this call, which
    maps the planes (``luminance``, ``clipped``, ``excluded``) with
    :func:`roi_plane`.  In sensor coordinates, for any Orientation but 1,
    :attr:`FrameLuminance.orientation_note` says that the picture is not as a
    viewer shows it.

    Parameters
    ----------
    frame
        From :func:`frame_luminance` (``coordinates == "sensor"``).

    Returns
    -------
    FrameLuminance
    """
    if frame.coordinates != "sensor":
        raise ValueError(f"expected a frame in sensor coordinates, got {frame.coordinates!r}")
    planes = {name: roi_plane(getattr(frame, name), frame.orientation)
              for name in ("luminance", "clipped", "excluded")}
    return replace(frame, coordinates=ROI_COORDINATES, **planes)


@dataclass(frozen=True)
class StatsGrid:
    """Per-cell sums of a frame on a coarse grid, for exact rectangle statistics.

    Cell (i, j) covers samples ``[i·c, (i+1)·c) × [j·c, (j+1)·c)`` (the last row
    and column may be shorter), i.e. pixels ``[j·cell_px, ...)`` across.

    Attributes
    ----------
    cell_samples
        Side of a cell [samples].
    cell_px
        Side of a cell [px] (``cell_samples × unit``).
    width_px, height_px
        The frame covered by whole samples [px].
    sum_luminance
        (rows, cols) float64 sum of the used samples' relative luminance.
    used, clipped, total
        (rows, cols) int64 number of used, clipped and all samples.
    """

    cell_samples: int
    cell_px: int
    width_px: int
    height_px: int
    sum_luminance: np.ndarray = field(repr=False)
    used: np.ndarray = field(repr=False)
    clipped: np.ndarray = field(repr=False)
    total: np.ndarray = field(repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.used.shape


def _cell_sums(a: np.ndarray, c: int, dtype) -> np.ndarray:
    """Sums of ``a`` over c × c cells, the last row and column of cells possibly partial."""
    h, w = a.shape
    rows, cols = -(-h // c), -(-w // c)
    padded = np.zeros((rows * c, cols * c), dtype=dtype)
    padded[:h, :w] = a
    return padded.reshape(rows, c, cols, c).sum(axis=(1, 3), dtype=dtype)


def stats_grid(frame: FrameLuminance, *, max_cells: int = STATS_MAX_CELLS) -> StatsGrid:
    """The statistics grid of a frame: cells as small as ``max_cells`` along the longer side allows.

    Parameters
    ----------
    frame
        The frame, in the coordinates its rectangles are given in.
    max_cells
        Most cells along the longer side [1].

    Returns
    -------
    StatsGrid
    """
    if int(max_cells) < 1:
        raise ValueError(f"max_cells must be >= 1, got {max_cells!r}")
    h, w = frame.luminance.shape
    c = max(1, -(-max(h, w) // int(max_cells)))
    used = frame.used
    lum = np.where(used, frame.luminance, 0.0).astype(np.float64)
    return StatsGrid(c, c * frame.unit, frame.width_px, frame.height_px,
                     _cell_sums(lum, c, np.float64), _cell_sums(used, c, np.int64),
                     _cell_sums(frame.clipped, c, np.int64), _cell_sums(np.ones((h, w), bool), c, np.int64))


@dataclass(frozen=True)
class RectStats:
    """A rectangle's statistics from the grid (what the page shows).

    Attributes
    ----------
    roi
        (x, y, w, h) [px], on cell boundaries (clamped to the frame).
    mean_luminance
        Mean relative luminance of the used samples, or None when none is used.
    clipped_fraction
        Clipped samples / all samples [1].
    used, total
        Samples measured, samples in the rectangle [1].
    """

    roi: tuple[int, int, int, int]
    mean_luminance: float | None
    clipped_fraction: float
    used: int
    total: int


def rect_stats(grid: StatsGrid, roi) -> RectStats:
    """Statistics of a rectangle whose corners lie on cell boundaries (or the frame's edge).

    Parameters
    ----------
    grid
        :func:`stats_grid` of the frame.
    roi
        (x, y, w, h) [px].

    Returns
    -------
    RectStats

    Raises
    ------
    UsageError
        A corner off the cell grid, or a rectangle outside the frame.
    """
    x, y, w, h = (int(v) for v in roi)
    c = grid.cell_px
    x1, y1 = x + w, y + h
    if w <= 0 or h <= 0 or x < 0 or y < 0 or x1 > grid.width_px or y1 > grid.height_px:
        raise UsageError(f"rectangle {x},{y},{w},{h} is not inside the "
                         f"{grid.width_px}x{grid.height_px} frame")
    ends = ((x, None), (y, None), (x1, grid.width_px), (y1, grid.height_px))
    if not all(v % c == 0 or v == edge for v, edge in ends):
        raise UsageError(f"rectangle {x},{y},{w},{h} is not on the {c} px cell grid")
    cols = slice(x // c, -(-x1 // c))
    rows = slice(y // c, -(-y1 // c))
    used = int(grid.used[rows, cols].sum())
    total = int(grid.total[rows, cols].sum())
    s = float(grid.sum_luminance[rows, cols].sum())
    return RectStats((x, y, w, h), s / used if used else None,
                     int(grid.clipped[rows, cols].sum()) / total if total else 0.0, used, total)


@dataclass(frozen=True)
class Preview:
    """A photo ready to pick regions on: the frame in ROI coordinates and its statistics grid."""

    frame: FrameLuminance
    grid: StatsGrid


def preview(path, request: PreviewRequest = PreviewRequest()) -> Preview:
    """Read a photo for ``preview``/``pick``: luminance, clipping, ROI coordinates, statistics grid.

    Parameters
    ----------
    path
        The photo [file path].
    request
        How to read it.

    Returns
    -------
    Preview
    """
    frame = to_roi_coordinates(frame_luminance(path, request))
    if frame.luminance.size == 0:
        raise UsageError(f"{path}: the frame has no whole sample to show")
    return Preview(frame, stats_grid(frame, max_cells=request.stats_max_cells))

