"""Regions: which samples are measured, which are rejected, and their statistics.

A region is a rectangle (ROI, or the whole frame) or a boolean mask on the
sample grid.  Rejected samples — clipped in any channel, at the ADC floor,
non-finite, or outside a mask — are counted, never silently dropped, and a
region with more than a small clipped fraction is refused: a clipped lit area
reads too dark and would bias k low.

The statistics keep per-block sums so that :mod:`pipeline.sun` can bootstrap
over blocks, which respects the spatial correlation of texture and noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import RegionError
from pipeline.exposure import Exposure

__all__ = ["RegionStats", "align_roi", "measure", "block_size_for"]


@dataclass(frozen=True)
class RegionStats:
    """Statistics of one region of one image.

    Attributes
    ----------
    name
        "lit" or "shadow".
    path
        The image file.
    roi
        (x, y, w, h) [px] actually measured (aligned to the CFA tile), or None
        for a mask.
    unit
        Side of a sample [px].
    n_total, n_used
        Samples in the region, samples measured.
    excluded
        Samples excluded, by reason (clipped, floor, nonfinite, outside_mask ...).
    at_floor
        Samples with a site at raw 0 in a file whose black level is 0 (kept).
    mean_value
        Mean camera luminance of the used samples [DN or file units].
    mean_rgb
        Mean camera RGB of the used samples.
    exposure
        The exposure used for the normalisation.
    mean_luminance
        ``mean_value · exposure.scale``: relative scene luminance [arbitrary, common units].
    mean_xyz
        Relative XYZ of the mean, same scale as ``mean_luminance``.
    block_sums, block_counts
        Per-block sums of luminance (unscaled) and sample counts, for the bootstrap.
    block_size
        Side of a bootstrap block [samples].
    """

    name: str
    path: str
    roi: tuple[int, int, int, int] | None
    unit: int
    n_total: int
    n_used: int
    excluded: dict[str, int]
    at_floor: int
    mean_value: float
    mean_rgb: tuple[float, float, float]
    exposure: Exposure
    mean_luminance: float
    mean_xyz: tuple[float, float, float]
    block_sums: np.ndarray = field(repr=False)
    block_counts: np.ndarray = field(repr=False)
    block_size: int = 1
    warnings: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        return {
            "path": self.path,
            "roi": list(self.roi) if self.roi is not None else None,
            "sample_px": self.unit,
            "samples_total": self.n_total,
            "samples_used": self.n_used,
            "samples_excluded": dict(self.excluded),
            "pixels_used": self.n_used * self.unit * self.unit,
            "pixels_excluded": sum(self.excluded.values()) * self.unit * self.unit,
            "samples_at_floor_kept": self.at_floor,
            "mean_camera_value": self.mean_value,
            "mean_camera_rgb": list(self.mean_rgb),
            "mean_relative_luminance": self.mean_luminance,
            "mean_relative_xyz": list(self.mean_xyz),
            "exposure": self.exposure.as_dict(),
            "bootstrap_blocks": int(self.block_counts.size),
            "bootstrap_block_samples": self.block_size,
        }


def align_roi(roi, image, *, name: str) -> tuple[int, int, int, int]:
    """Validate an ROI against the frame and shrink it to whole CFA tiles.

    Raises
    ------
    RegionError
        If the ROI leaves the frame or holds less than one sample.
    """
    x, y, w, h = (int(v) for v in roi)
    W, H, u = image.width, image.height, image.unit
    if x < 0 or y < 0 or x + w > W or y + h > H:
        raise RegionError(
            f"{name} ROI {x},{y},{w},{h} extends outside the {W}x{H} frame; give X+W <= {W} and "
            f"Y+H <= {H}", path=image.path)
    x0 = -(-x // u) * u
    y0 = -(-y // u) * u
    w0 = ((x + w - x0) // u) * u
    h0 = ((y + h - y0) // u) * u
    if w0 < u or h0 < u:
        raise RegionError(f"{name} ROI {x},{y},{w},{h} is smaller than one {u}x{u} CFA tile; "
                          "give a larger region", path=image.path)
    return x0, y0, w0, h0


def block_size_for(shape: tuple[int, int], *, target_blocks: int = 400, minimum: int = 4,
                   maximum: int = 64) -> int:
    """Side of a square bootstrap block [samples] giving about ``target_blocks`` blocks.

    Blocks of at least ``minimum`` samples keep the bootstrap honest about
    spatially correlated texture; about 400 blocks make the percentile
    interval stable.
    """
    n = shape[0] * shape[1]
    b = int(round(math.sqrt(n / target_blocks))) if n > 0 else minimum
    return int(min(max(b, minimum), maximum))


def measure(image, *, name: str, roi=None, mask: np.ndarray | None = None,
            exposure: Exposure | None = None, clip_threshold: float = 0.98,
            max_clipped_fraction: float = 0.02, block_size: int | None = None) -> RegionStats:
    """Measure one region of an image.

    Parameters
    ----------
    image
        A :class:`pipeline.decode.Image`.
    name
        "lit" or "shadow" (used in messages).
    roi
        (x, y, w, h) [px] or None for the whole frame.
    mask
        Optional (h, w) bool on the sample grid of the ROI/frame: only True
        samples belong to the region.
    exposure
        Exposure to normalise with (default: the image's own).
    clip_threshold
        See :func:`pipeline.luminance.samples`.
    max_clipped_fraction
        Fail when more than this fraction of the region's samples is clipped.
    block_size
        Bootstrap block side [samples]; default from :func:`block_size_for`.

    Raises
    ------
    RegionError
        Too much of the region is clipped, or nothing usable is left.
    """
    from pipeline.luminance import camera_to_luminance, samples

    rect = align_roi(roi, image, name=name) if roi is not None else None
    s = samples(image, rect, clip_threshold=clip_threshold)
    inside = np.ones(s.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if inside.shape != s.shape:
        raise ValueError(f"mask shape {inside.shape} != sample grid {s.shape}")
    n_total = int(inside.sum())
    where = "whole frame" if rect is None else f"ROI {','.join(map(str, rect))}"
    if n_total == 0:
        raise RegionError(f"{name} region ({where}) is empty", path=image.path)
    clipped = s.clipped & inside
    nonfinite = s.nonfinite & inside
    floor = s.floor & inside & ~nonfinite
    n_clipped = int(clipped.sum())
    frac = n_clipped / n_total
    if frac > max_clipped_fraction:
        raise RegionError(
            f"{name} region ({where}) is {100 * frac:.1f} % clipped (limit "
            f"{100 * max_clipped_fraction:g} %): the ratio would be biased; shoot with less exposure "
            f"or choose an unclipped region", path=image.path)
    used = inside & ~(s.clipped | s.floor | s.nonfinite)
    n_used = int(used.sum())
    excluded = {"clipped": n_clipped, "floor": int((floor & ~clipped).sum()),
                "nonfinite": int(nonfinite.sum())}
    if n_used == 0:
        reasons = ", ".join(f"{v} {k}" for k, v in excluded.items() if v) or "none usable"
        raise RegionError(f"{name} region ({where}) has no usable samples ({reasons})",
                          path=image.path)
    rgb = s.rgb
    # float64 accumulation: a float32 running sum over millions of samples drifts.
    mean_rgb = np.array([np.sum(rgb[..., c][used], dtype=np.float64) for c in range(3)]) / n_used
    y = camera_to_luminance(rgb, image.camera_to_xyz.astype(np.float32))
    mean_value = float(np.dot(image.camera_to_xyz[1], mean_rgb))
    b = block_size or block_size_for(s.shape)
    rows, cols = np.nonzero(used)
    nbx = -(-s.shape[1] // b)
    block_id = (rows // b) * nbx + (cols // b)
    sums = np.bincount(block_id, weights=y[used].astype(np.float64))
    counts = np.bincount(block_id).astype(np.float64)
    keep = counts > 0
    exp = exposure or image.exposure
    scale = exp.scale
    mean_xyz = image.camera_to_xyz @ mean_rgb * scale
    warnings = []
    n_at_floor = int((s.at_floor & used).sum())
    if n_at_floor > 0.01 * n_used:
        warnings.append(
            f"{image.path.name}: {100 * n_at_floor / n_used:.1f} % of the {name} region reads 0 DN with a "
            "black level of 0 (noise clipped at the floor): its mean is biased high; expose longer")
    return RegionStats(
        name=name, path=str(image.path), roi=rect, unit=s.unit, n_total=n_total, n_used=n_used,
        excluded=excluded, at_floor=n_at_floor, mean_value=mean_value,
        mean_rgb=tuple(float(v) for v in mean_rgb), exposure=exp,
        mean_luminance=mean_value * scale, mean_xyz=tuple(float(v) for v in mean_xyz),
        block_sums=sums[keep], block_counts=counts[keep], block_size=b, warnings=tuple(warnings))
