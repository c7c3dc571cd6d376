"""Regions: which samples are measured, which are rejected, and their statistics.

A region is a rectangle (ROI, or the whole frame) or a boolean mask on the
sample grid.  Rejected samples — clipped in any channel, at the ADC floor,
non-finite, or outside a mask — are counted, never silently dropped, and a
region with more than a small clipped fraction is refused: a clipped lit area
reads too dark and would bias k low.

The statistics keep per-block sums so that :mod:`sunshade.app.sun` can bootstrap
over blocks, which respects the spatial correlation of texture and noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sunshade.errors import RegionError
from sunshade.image.blocks import raw_rejection, site_block_sums_rows
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.exposure import Exposure
from sunshade.image.orient import (
    ORIENTATION_NAMES,
    sensor_to_viewer_rect,
    viewer_shape,
    viewer_to_sensor_rect,
)
from sunshade.image.samples import samples

__all__ = [
    "ROI_COORDS",
    "RegionStats",
    "RoiPlacement",
    "place_roi",
    "align_roi",
    "block_size_for",
    "measure",
    "measure_samples",
]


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
        Side of a sample [px] (of a cell, for the automatic regions' cells).
    n_total, n_used
        Samples (cells) in the region, samples (cells) measured.
    excluded
        Samples excluded, by reason (clipped, floor, nonfinite, outside_mask ...).
    at_floor
        Samples with a site at raw 0 in a file whose black level is 0 (kept); always
        counted in samples.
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
    roi_viewer
        The measured rectangle in viewer coordinates [px] (EXIF Orientation
        applied), or None for a mask.
    roi_given
        The rectangle as the user gave it [px], or None.
    roi_coords
        "viewer" or "sensor": the coordinates ``roi_given`` was given in.
    orientation
        EXIF Orientation of the image [1–8].
    falloff_gain
        Ratio of the region's mean luminance with the lens-falloff correction
        to the mean without it [1] (1 when none was applied).
    falloff_source
        Where the correction came from: "gainmap", "flat", "lensfun" or "none".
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
    roi_viewer: tuple[int, int, int, int] | None = None
    roi_given: tuple[int, int, int, int] | None = None
    roi_coords: str = "sensor"
    orientation: int = 1
    falloff_gain: float = 1.0
    falloff_source: str = "none"

    def as_dict(self) -> dict:
        """The region's JSON object.

        ``roi`` is the measured rectangle (shrunk to whole CFA tiles) in the
        coordinates the ROI was given in (``roi_coords``); ``roi_viewer`` and
        ``roi_sensor`` give it in both, ``roi_given`` is what the user gave.
        """
        viewer = self.roi_viewer if self.roi_viewer is not None else self.roi
        shown = self.roi if self.roi_coords == "sensor" else viewer
        return {
            "path": self.path,
            "roi": list(shown) if shown is not None else None,
            "roi_coords": self.roi_coords,
            "roi_viewer": list(viewer) if viewer is not None else None,
            "roi_sensor": list(self.roi) if self.roi is not None else None,
            "roi_given": list(self.roi_given) if self.roi_given is not None else None,
            "orientation": self.orientation,
            "orientation_name": ORIENTATION_NAMES.get(self.orientation, "normal"),
            "falloff_gain": self.falloff_gain,
            "falloff_source": self.falloff_source,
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


#: The coordinates an ROI may be given in: what an image viewer shows (EXIF
#: Orientation applied) or the stored (sensor) pixel order.
ROI_COORDS = ("viewer", "sensor")


@dataclass(frozen=True)
class RoiPlacement:
    """An ROI in both coordinate systems.

    Attributes
    ----------
    sensor
        (x, y, w, h) measured in the stored frame, shrunk to whole CFA tiles [px].
    viewer
        The same pixels in viewer coordinates [px].
    given
        The rectangle as given [px].
    coords
        "viewer" or "sensor": what ``given`` is in.
    """

    sensor: tuple[int, int, int, int]
    viewer: tuple[int, int, int, int]
    given: tuple[int, int, int, int]
    coords: str


def place_roi(roi, image, *, name: str, coords: str = "viewer") -> RoiPlacement:
    """Map an ROI to the sensor, check it against the frame, and align it to the CFA tile.

    The rectangle is checked against the frame as it is seen in ``coords``
    (a portrait photo's viewer frame is taller than wide), mapped to the
    stored frame (:func:`sunshade.image.orient.viewer_to_sensor_rect`) and
    shrunk there to whole CFA tiles (:func:`align_roi`): the CFA phase is a
    property of the sensor, and mirroring an odd width moves it in the viewer.

    Parameters
    ----------
    roi
        (x, y, w, h) [px].
    image
        A :class:`sunshade.io.decode.Image` (its ``orientation``, size and CFA tile).
    name
        "lit" or "shadow" (used in messages).
    coords
        One of :data:`ROI_COORDS`.

    Raises
    ------
    ValueError
        An unknown ``coords``.
    RegionError
        If the ROI leaves the frame or holds less than one sample.
    """
    if coords not in ROI_COORDS:
        raise ValueError(f"coords must be one of {', '.join(ROI_COORDS)}, got {coords!r}")
    given = tuple(int(v) for v in roi)
    orientation = getattr(image, "orientation", 1) if coords == "viewer" else 1
    sensor_shape = (image.height, image.width)
    vh, vw = viewer_shape(sensor_shape, orientation)
    x, y, w, h = given
    if x < 0 or y < 0 or x + w > vw or y + h > vh:
        turned = "" if orientation == 1 else f" as a viewer shows it ({ORIENTATION_NAMES[orientation]})"
        raise RegionError(
            f"{name} ROI {x},{y},{w},{h} extends outside the {vw}x{vh} frame{turned}; give X+W <= {vw} and "
            f"Y+H <= {vh}", path=image.path)
    sensor = align_roi(viewer_to_sensor_rect(given, orientation, sensor_shape), image, name=name)
    # The viewer rectangle is the photo's as a viewer shows it, whatever coordinates were given.
    shown = getattr(image, "orientation", 1)
    return RoiPlacement(sensor=sensor, viewer=sensor_to_viewer_rect(sensor, shown, sensor_shape),
                        given=given, coords=coords)  # type: ignore[arg-type]


def block_size_for(shape: tuple[int, int], *, target_blocks: int = 400, minimum: int = 4,
                   maximum: int = 512) -> int:
    """Side of a square bootstrap block [samples] giving about ``target_blocks`` blocks.

    Blocks of at least ``minimum`` samples keep the bootstrap honest about
    spatially correlated texture; about 400 blocks make the percentile
    interval stable.  ``maximum`` only guards absurd frames: a cap that binds
    at ordinary sizes (it was 64, binding above 6.5 MP) multiplies the blocks
    — 1500 for a 24 MP frame — and the bootstrap's cost with them, for no
    gain in the interval.
    """
    n = shape[0] * shape[1]
    b = int(round(math.sqrt(n / target_blocks))) if n > 0 else minimum
    return int(min(max(b, minimum), maximum))


def _refuse_clipped(image, name, where, n_clipped, n_total, max_clipped_fraction) -> None:
    """A clipped lit area reads too dark and would bias k low: refuse rather than report it."""
    frac = n_clipped / n_total
    if frac > max_clipped_fraction:
        raise RegionError(
            f"{name} region ({where}) is {100 * frac:.1f} % clipped (limit "
            f"{100 * max_clipped_fraction:g} %): the ratio would be biased; shoot with less exposure "
            f"or choose an unclipped region", path=image.path)


def _refuse_empty(image, name, where, excluded) -> None:
    reasons = ", ".join(f"{v} {k}" for k, v in excluded.items() if v) or "none usable"
    raise RegionError(f"{name} region ({where}) has no usable samples ({reasons}); choose a "
                      "region of finite, unclipped pixels above the black level", path=image.path)


def measure(image, *, name: str, roi=None, mask: np.ndarray | None = None,
            exposure: Exposure | None = None, clip_threshold: float = 0.98,
            max_clipped_fraction: float = 0.02, block_size: int | None = None,
            coords: str = "sensor") -> RegionStats:
    """Measure one region of an image.

    Parameters
    ----------
    image
        A :class:`sunshade.io.decode.Image`.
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
        See :func:`sunshade.image.samples.samples`.
    max_clipped_fraction
        Fail when more than this fraction of the region's samples is clipped.
    block_size
        Bootstrap block side [samples]; default from :func:`block_size_for`.
    coords
        What ``roi`` is in: "sensor" (the stored pixel order) or "viewer"
        (the image's EXIF Orientation applied); see :func:`place_roi`.

    Raises
    ------
    RegionError
        Too much of the region is clipped, or nothing usable is left.
    """
    placed = place_roi(roi, image, name=name, coords=coords) if roi is not None else None
    rect = placed.sensor if placed is not None else None
    if image.kind == "raw":
        stats = _measure_raw(image, name=name, rect=rect, mask=mask, exposure=exposure,
                             clip_threshold=clip_threshold,
                             max_clipped_fraction=max_clipped_fraction, block_size=block_size)
    else:
        s = samples(image, rect, clip_threshold=clip_threshold)
        where = "whole frame" if rect is None else f"ROI {','.join(map(str, rect))}"
        stats = measure_samples(image, s, name=name, mask=mask, exposure=exposure, where=where,
                                max_clipped_fraction=max_clipped_fraction, block_size=block_size, roi=rect)
    if placed is None:
        return stats
    return replace(stats, roi_viewer=placed.viewer, roi_given=placed.given, roi_coords=placed.coords)


def measure_samples(image, s, *, name: str, mask: np.ndarray | None = None,
                    exposure: Exposure | None = None, max_clipped_fraction: float = 0.02,
                    block_size: int | None = None, where: str = "mask", roi=None) -> RegionStats:
    """Measure a region of already computed samples (or cells) of an image.

    Parameters
    ----------
    image
        The :class:`sunshade.io.decode.Image` the samples came from (its matrix,
        exposure and path).
    s
        :class:`sunshade.image.samples.Samples`, e.g. the cells of
        :func:`sunshade.image.samples.cell_samples`; counts are in its units.
    name, mask, exposure, max_clipped_fraction, block_size
        As for :func:`measure`; ``mask`` is on the grid of ``s``.
    where
        How the region is named in messages.
    roi
        The ROI recorded in the result [px], if any.
    """
    rect = roi
    inside = np.ones(s.shape, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if inside.shape != s.shape:
        raise ValueError(f"mask shape {inside.shape} != sample grid {s.shape}")
    n_total = int(inside.sum())
    if n_total == 0:
        raise RegionError(f"{name} region ({where}) is empty", path=image.path)
    clipped = s.clipped & inside
    nonfinite = s.nonfinite & inside
    floor = s.floor & inside & ~nonfinite
    n_clipped = int(clipped.sum())
    # The clipped fraction is of samples (a cell with one clipped sample of 16 is
    # excluded whole, but counts as 1/16 of a cell here).
    _refuse_clipped(image, name, where, s.count("clipped", inside), n_total * s.per_cell,
                    max_clipped_fraction)
    used = inside & ~s.rejected
    n_used = int(used.sum())
    excluded = {"clipped": n_clipped, "floor": int((floor & ~clipped).sum()),
                "nonfinite": int(nonfinite.sum())}
    n_negative = 0 if s.negative is None else int((s.negative & inside & ~s.clipped).sum())
    if n_negative:
        excluded["negative"] = n_negative
    if n_used == 0:
        _refuse_empty(image, name, where, excluded)
    rgb = s.rgb
    # float64 accumulation: a float32 running sum over millions of samples drifts.
    mean_rgb = np.array([np.sum(rgb[..., c][used], dtype=np.float64) for c in range(3)]) / n_used
    y = camera_to_luminance(rgb, image.camera_to_xyz.astype(np.float32))
    mean_value = float(np.dot(image.camera_to_xyz[1], mean_rgb))
    falloff_gain = 1.0
    if s.gain is not None:
        plain = np.array([np.sum((rgb[..., c] / s.gain[..., c])[used], dtype=np.float64)
                          for c in range(3)]) / n_used
        falloff_gain = _gain_ratio(mean_value, float(np.dot(image.camera_to_xyz[1], plain)))
    b = block_size or block_size_for(s.shape)
    rows, cols = np.divmod(np.flatnonzero(used), used.shape[1])
    nbx = -(-s.shape[1] // b)
    block_id = (rows // b) * nbx + (cols // b)
    sums = np.bincount(block_id, weights=y[used].astype(np.float64))
    counts = np.bincount(block_id).astype(np.float64)
    keep = counts > 0
    exp = exposure or image.exposure
    scale = exp.scale
    mean_xyz = image.camera_to_xyz @ mean_rgb * scale
    warnings = []
    if n_negative:
        warnings.append(
            f"{image.path.name}: {n_negative} of the {n_total} samples of the {name} region ({where}) have a "
            "negative luminance, which no radiance has (a processed or damaged file): excluded; if they "
            "are noise around black the region's mean is biased high")
    n_at_floor = s.count("at_floor", used)
    if n_at_floor > 0.01 * n_used * s.per_cell:
        warnings.append(
            f"{image.path.name}: {100 * n_at_floor / (n_used * s.per_cell):.1f} % of the {name} region reads 0 DN with a "
            "black level of 0 (noise clipped at the floor): its mean is biased high; expose longer")
    return RegionStats(
        name=name, path=str(image.path), roi=rect, unit=s.unit, n_total=n_total, n_used=n_used,
        excluded=excluded, at_floor=n_at_floor, mean_value=mean_value,
        mean_rgb=tuple(float(v) for v in mean_rgb), exposure=exp,
        mean_luminance=mean_value * scale, mean_xyz=tuple(float(v) for v in mean_xyz),
        block_sums=sums[keep], block_counts=counts[keep], block_size=b, warnings=tuple(warnings),
        orientation=getattr(image, "orientation", 1), falloff_gain=falloff_gain,
        falloff_source=_falloff_source(image))


def _falloff_source(image) -> str:
    fld = getattr(image, "falloff", None)
    return fld.source if fld is not None else "none"


def _gain_ratio(corrected: float, plain: float) -> float:
    """corrected / plain mean luminance, or 1 where the plain mean is 0 (nothing to scale) [1]."""
    return corrected / plain if plain != 0 and math.isfinite(plain) else 1.0


def _mean_site_gain(image, p, hs, ws, used, x0, y0, site_weight) -> float:
    """Luminance-weighted mean over the CFA sites of each site's mean falloff gain over ``used`` [1]."""
    fld = image.falloff
    total = 0.0
    for i in range(p):
        for j in range(p):
            rows, cols = y0 + i + p * np.arange(hs), x0 + j + p * np.arange(ws)
            g = fld.gain(rows, cols, colour=int(image.pattern[i, j]))
            total += site_weight[i, j] * float(g.mean() if used is None else g[used].mean())
    return total / float(site_weight.sum())


def _corrected_site_sums(image, sub, p, hs, ws, b, nb, used, x0, y0) -> np.ndarray:
    """(nb, p, p) per-block sums of each site's black-subtracted values times its falloff gain.

    The gain differs from site to site, so the sums are of the corrected
    values (:meth:`sunshade.image.falloff.GainField.corrected_block_sums`).
    """
    fld = image.falloff
    out = np.zeros((nb, p, p))
    for i in range(p):
        for j in range(p):
            rows, cols = y0 + i + p * np.arange(hs), x0 + j + p * np.arange(ws)
            out[:, i, j] = fld.corrected_block_sums(sub[i::p, j::p][:hs, :ws], float(image.black[i, j]),
                                                    rows, cols, b, used=used,
                                                    colour=int(image.pattern[i, j])).ravel()
    return out


def _measure_raw(image, *, name, rect, mask, exposure, clip_threshold, max_clipped_fraction,
                 block_size) -> RegionStats:
    p = image.unit
    if rect is None:
        x0, y0, w, h = 0, 0, (image.width // p) * p, (image.height // p) * p
    else:
        x0, y0, w, h = rect
    sub = image.mosaic[y0:y0 + h, x0:x0 + w]
    hs, ws = h // p, w // p
    if mask is not None:
        inside = np.asarray(mask, dtype=bool)
        if inside.shape != (hs, ws):
            raise ValueError(f"mask shape {inside.shape} != sample grid {(hs, ws)}")
        n_total = int(inside.sum())
    else:
        inside = None
        n_total = hs * ws
    where = "whole frame" if rect is None else f"ROI {','.join(map(str, rect))}"
    if n_total == 0:
        raise RegionError(f"{name} region ({where}) is empty", path=image.path)
    rej = raw_rejection(image, sub, clip_threshold)
    if rej is None:
        n_clipped = n_floor = n_at_floor = 0
        used = inside
    else:
        clipped, floor, at_floor = rej
        # count_nonzero, and no mask arithmetic for a mask that is empty.
        any_floor = bool(np.count_nonzero(floor))
        clipped_in = clipped if inside is None else clipped & inside
        n_clipped = int(np.count_nonzero(clipped_in))
        n_floor = int(np.count_nonzero((floor if inside is None else floor & inside) & ~clipped_in)) \
            if any_floor else 0
        used = ~(clipped | floor) if any_floor else ~clipped
        if inside is not None:
            used &= inside
        n_at_floor = int(np.count_nonzero(at_floor & used)) if np.count_nonzero(at_floor) else 0
    _refuse_clipped(image, name, where, n_clipped, n_total, max_clipped_fraction)
    n_used = hs * ws if used is None else int(np.count_nonzero(used))
    excluded = {"clipped": n_clipped, "floor": n_floor, "nonfinite": 0}
    if n_used == 0:
        _refuse_empty(image, name, where, excluded)
    b = block_size or block_size_for((hs, ws))
    nby, nbx = -(-hs // b), -(-ws // b)
    nb = nby * nbx
    n_unused = hs * ws - n_used
    if n_unused <= hs * ws // 2:
        # Sum every sample, then take away the few rejected ones (clipped highlights, a mask's
        # outside): the cost stays one pass over the mosaic.
        # float64 straight from the exact sums (no int64 round trip).
        sums = site_block_sums_rows(sub, p, b).transpose(0, 2, 1, 3).reshape(nb, p, p)
        bh = np.minimum(b, hs - np.arange(nby) * b)
        bw = np.minimum(b, ws - np.arange(nbx) * b)
        counts = np.outer(bh, bw).ravel().astype(np.float64)
        sign, sel = -1.0, (None if used is None else ~used)
    else:
        sums = np.zeros((nb, p, p))
        counts = np.zeros(nb)
        sign, sel = 1.0, used
    if sel is not None and (sign > 0 or n_unused):
        # One flat index array and a divmod: cheaper than np.nonzero's two.
        rows, cols = np.divmod(np.flatnonzero(sel), ws)
        bid = (rows // b) * nbx + (cols // b)
        counts += sign * np.bincount(bid, minlength=nb)
        for i in range(p):
            for j in range(p):
                # float64 weights hold these integer sums exactly (< 2**53).
                vals = sub[rows * p + i, cols * p + j]
                sums[:, i, j] += sign * np.bincount(bid, weights=vals, minlength=nb)
    black = np.asarray(image.black, dtype=np.float64)
    pattern = np.asarray(image.pattern)
    per_colour = np.bincount(pattern.ravel(), minlength=3).astype(np.float64)
    # Black is subtracted from the exact integer sums before any weighting, so a shadow a
    # few DN above black keeps its precision; negative means are kept, never clipped at 0.
    dark = sums - black[None] * counts[:, None, None]
    y_row = np.asarray(image.camera_to_xyz[1], dtype=np.float64)
    falloff_gain = 1.0
    if getattr(image, "falloff", None) is not None:
        totals = dark.sum(axis=0)
        plain = np.array([totals[pattern == c].sum() for c in range(3)]) / per_colour / n_used
        dark = _corrected_site_sums(image, sub, p, hs, ws, b, nb, used, x0, y0)
    totals = dark.sum(axis=0)
    mean_rgb = np.array([totals[pattern == c].sum() for c in range(3)]) / per_colour / n_used
    site_weight = y_row[pattern] / per_colour[pattern]
    block_y = dark.reshape(nb, p * p) @ site_weight.ravel()
    keep = counts > 0
    mean_value = float(np.dot(y_row, mean_rgb))
    if getattr(image, "falloff", None) is not None:
        falloff_gain = _gain_ratio(mean_value, float(np.dot(y_row, plain)))
        if image.falloff.on_stored:
            # An OpcodeList1 gain also scales the black level, so corrected/plain is no gain
            # (the plain dark mean can be <= 0): report the sites' mean gain instead.
            falloff_gain = _mean_site_gain(image, p, hs, ws, used, x0, y0, site_weight)
    exp = exposure or image.exposure
    scale = exp.scale
    mean_xyz = image.camera_to_xyz @ mean_rgb * scale
    warnings = []
    if n_at_floor > 0.01 * n_used:
        warnings.append(
            f"{image.path.name}: {100 * n_at_floor / n_used:.1f} % of the {name} region reads 0 DN with a "
            "black level of 0 (noise clipped at the floor): its mean is biased high; expose longer")
    return RegionStats(
        name=name, path=str(image.path), roi=rect, unit=p, n_total=n_total, n_used=n_used,
        excluded=excluded, at_floor=n_at_floor, mean_value=mean_value,
        mean_rgb=tuple(float(v) for v in mean_rgb), exposure=exp,
        mean_luminance=mean_value * scale, mean_xyz=tuple(float(v) for v in mean_xyz),
        block_sums=block_y[keep], block_counts=counts[keep], block_size=b, warnings=tuple(warnings),
        orientation=getattr(image, "orientation", 1), falloff_gain=falloff_gain,
        falloff_source=_falloff_source(image))
