r"""``sunshade sky F0.dng F1.dng …``: the sky from your own camera's RAW bracket.

The frames of one bracket (or a single RAW frame) are merged in the raw
domain, per CFA site (:mod:`sunshade.image.bracket`): black and white
levels from the file, the exposure :math:`tS/N^2` of each frame from its
EXIF (or ``--exposure``), an ND filter's stops (``--nd``), clipped and
near-black samples left out, weights optimal for shot and read noise.  The
merged sites make camera RGB per CFA tile (no demosaic), the camera's colour
matrix makes CIE Y, the lens falloff is corrected (the DNG's GainMap, a flat
field or lensfun, :mod:`sunshade.app.falloff`), the fisheye's image circle
is found (or given) and the lens grid (:func:`sunshade.physics.skygrid.fisheye_grid`,
with the camera's tilt) gives each tile its direction, solid angle and
cosine weight, so that the ground below the horizon drops out.  Then the
panorama's own measurement (:func:`sunshade.app.sky.measure_sky`) finds
the sun and integrates sun and sky — one implementation for panoramas and
brackets — and a sun clipped in every frame is flagged from the samples
themselves.

Units: luminance is absolute on the ISO 12232 saturation scale — a raw value
at the white level is :math:`L\,tS/N^2` = 78/0.65 cd s m⁻² — which is exact
for the synthetic camera and nominal (often within ±30 %) for a real one;
ρ and the sun's share are ratios and do not depend on it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sunshade.app.falloff import FalloffRequest, FalloffRun
from sunshade.app.sky import check_options, measure_sky
from sunshade.concurrency import background, parallel, threads
from sunshade.errors import MetadataError, RegionError, UnreadableFileError, UsageError
from sunshade.image.bracket import BracketFrame, merge_bracket, typical_noise
from sunshade.image.circle import detect_image_circle
from sunshade.image.exposure import exposure_from_exif
from sunshade.image.orient import to_sensor, to_viewer
from sunshade.io.decode import read_image
from sunshade.io.exif import read_metadata
from sunshade.physics.skygrid import check_fisheye, fisheye_grid, lens_directions

__all__ = [
    "SATURATION_LUMINANCE_EXPOSURE",
    "GAP_WARN_FRACTION",
    "MIN_RIM_COVERAGE",
    "Bracket",
    "BracketRequest",
    "measure_bracket",
    "read_bracket",
]


#: Warn when more of the image than this falls in a gap of the bracket [1].
GAP_WARN_FRACTION = 1e-3


#: ISO 12232 saturation-based calibration: :math:`L\,tS/N^2` at the white level [cd s m⁻²].
SATURATION_LUMINANCE_EXPOSURE = 78.0 / 0.65


@dataclass(frozen=True)
class BracketRequest:
    """What a bracket's measurement uses of the user's options.

    Attributes
    ----------
    projection, fov_deg
        Lens projection and field of view across the image circle [text, °].
    circle
        (cx, cy, R) of the image circle in the viewer's full-resolution
        pixels [px], or None to detect it.
    rotate_deg
        Azimuth of the top of the frame (of the level camera) [°].
    camera_tilt_deg, camera_azimuth_deg
        Tilt of the optical axis from the zenith and the azimuth it tilts toward [°].
    nd_stops
        Frame (path or file name) → ND filter [stops].
    exposure_time_s
        Frame (path or file name) → exposure time [s] replacing the EXIF one.
    threshold, max_sun_radius_deg, lens_spread_deg, measured_illuminance
        As :func:`sunshade.app.sky.measure_sky` [1, °, °, lx].
    clip_threshold
        A stored value at or above black + this × (white − black) is clipped [1].
    floor_sigmas
        A sample within this many read-noise sigmas of black is near black [1].
    falloff
        The lens falloff correction (:class:`sunshade.app.falloff.FalloffRequest`).
    max_megapixels
        Refuse larger frames [MP].
    colour
        Also report the sun's and the sky's CCT (``--colour``), from the
        merged CFA sites through the camera's colour matrix [-].
    """

    projection: str = "equisolid"
    fov_deg: float = 180.0
    circle: tuple[float, float, float] | None = None
    rotate_deg: float = 0.0
    camera_tilt_deg: float = 0.0
    camera_azimuth_deg: float = 0.0
    nd_stops: dict = field(default_factory=dict)
    exposure_time_s: dict = field(default_factory=dict)
    threshold: float = 1000.0
    max_sun_radius_deg: float = 5.0
    lens_spread_deg: float = 1.0
    measured_illuminance: float | None = None
    clip_threshold: float = 0.98
    floor_sigmas: float = 3.0
    falloff: FalloffRequest = field(default_factory=FalloffRequest)
    max_megapixels: float = 400.0
    colour: bool = False


@dataclass(frozen=True, eq=False)
class Bracket:
    """A merged bracket, on the CFA-tile grid as a viewer shows it.

    Attributes
    ----------
    rgb
        (h, w, 3) camera RGB per tile [cd m⁻² on the saturation scale].
    camera_to_xyz
        (3, 3) camera RGB → XYZ [1].
    clipped
        (h, w) tiles with a site clipped in every frame [bool].
    unit
        Side of a tile [px].
    frames
        Per frame: path, exposure, ND, factor, usage statistics [JSON-ready].
    falloff
        What corrected the lens falloff [JSON-ready].
    gap_fraction
        Share of the sites in a gap of the bracket [1].
    warnings
        Things the user must know.
    """

    rgb: np.ndarray
    camera_to_xyz: np.ndarray
    clipped: np.ndarray
    unit: int
    frames: list
    falloff: dict
    gap_fraction: float = 0.0
    warnings: tuple[str, ...] = ()


def _lookup(table: dict, path: Path):
    for key in (str(path), path.name):
        if key in table:
            return table[key]
    return None


def _check_matching(images) -> None:
    ref = images[0]
    for img in images[1:]:
        same = (img.kind == ref.kind and (img.height, img.width) == (ref.height, ref.width)
                and img.orientation == ref.orientation
                and (ref.pattern is None or np.array_equal(img.pattern, ref.pattern)))
        if not same:
            raise UsageError(f"{img.path.name} is not a frame of the same camera as {ref.path.name} "
                             f"({img.kind} {img.width}x{img.height}, orientation {img.orientation} vs "
                             f"{ref.kind} {ref.width}x{ref.height}, orientation {ref.orientation}): "
                             "a bracket's frames come from one camera at one position")


def _exposure_factor(img, req: BracketRequest, *, single: bool, warnings: list) -> tuple[float, dict]:
    ex = img.exposure
    t = _lookup(req.exposure_time_s, img.path)
    if t is not None:
        ex = replace(ex, exposure_time_s=float(t), sources=dict(ex.sources, exposure_time_s="flag"))
    if ex.exposure_time_s is None:
        if not single:
            raise MetadataError(f"{img.path.name} has no exposure time: give --exposure "
                                f"{img.path.name}=SECONDS (a bracket's frames are merged by it)",
                                path=img.path)
        warnings.append(f"{img.path.name} has no exposure time: 1 s is assumed, so luminances and "
                        "irradiances are relative (rho and the sun's share are not affected); give "
                        f"--exposure {img.path.name}=SECONDS for absolute units")
    nd = float(_lookup(req.nd_stops, img.path) or 0.0)
    factor = ex.luminance_exposure_s * 2.0 ** (-nd)
    return factor, {"path": str(img.path), "exposure": ex.as_dict(), "nd_stops": nd,
                    "exposure_factor_s": factor}


def _frame_samples(img):
    """(samples, tile, black, span, colours, sites) of a RAW or LinearRaw frame.

    The samples are the frame's own array, no copy: a CFA mosaic cropped to whole
    tiles, or a LinearRaw frame's RGB as (h, 3w) interleaved channels (a tile of 1 x 3).
    """
    if img.kind == "raw" and img.mosaic is not None:
        p, q = img.pattern.shape
        h, w = (img.height // p) * p, (img.width // q) * q
        sites = [(dy, dx) for dy in range(p) for dx in range(q)]
        black = tuple(float(img.black[dy, dx]) for dy, dx in sites)
        span = tuple(float(img.white) - b for b in black)
        colours = tuple(int(img.pattern[dy, dx]) for dy, dx in sites)
        return img.mosaic[:h, :w], (p, q), black, span, colours, sites
    if img.rgb is not None and img.floor_level is not None:
        # A LinearRaw frame's RGB is already black-subtracted; clip_level is white - black.
        span = np.broadcast_to(np.asarray(img.clip_level, dtype=np.float64), (3,))
        h, w = img.rgb.shape[:2]
        return (img.rgb.reshape(h, 3 * w), (1, 3), (0.0, 0.0, 0.0), tuple(float(v) for v in span), (0, 1, 2),
                [(0, 0)] * 3)
    raise UnreadableFileError("is not a camera RAW frame (a CFA mosaic or LinearRaw DNG): a bracket "
                              "is merged from RAW files; measure a merged HDR panorama on its own",
                              path=img.path)


def _gain_planes(img, sites, colours, shape, warnings):
    """The falloff gain of each site's plane as one (sites, h, w) float32 array, or None."""
    fld = img.falloff
    if fld is None:
        return None
    if fld.on_stored:
        warnings.append(f"{img.path.name}: the GainMap acts on the stored values (OpcodeList1); its "
                        "black-level term is left out of the merge (below 0.1 % of the signal)")
    h, w = shape
    out = np.empty((len(sites), h, w), dtype=np.float32)
    for s, ((dy, dx), ch) in enumerate(zip(sites, colours)):
        if img.kind == "raw":
            p, q = img.pattern.shape
            rows, cols = np.arange(dy, dy + h * p, p), np.arange(dx, dx + w * q, q)
            out[s] = fld.gain(rows, cols, plane=0, colour=ch)
        else:
            out[s] = fld.gain(np.arange(h), np.arange(w), plane=ch, colour=ch)
    return out


def _preview_luminance(planes, black, colours, camera_to_xyz, orientation):
    """CIE Y per tile of one frame (the longest) alone, as a viewer shows it [relative]: where the image is."""
    # Y = Σ_sites y[colour] (sample - black) / (sites of that colour): the tile's mean camera
    # RGB through the matrix's Y row, one pass per site, no RGB array.
    y_row = np.asarray(camera_to_xyz, dtype=np.float64)[1]
    n = np.bincount(np.asarray(colours), minlength=3)
    lum = None
    for pl, b, ch in zip(planes, black, colours):
        term = np.subtract(pl, np.float32(b), dtype=np.float32)
        term *= np.float32(y_row[ch] / n[ch])
        if lum is None:
            lum = term
        else:
            lum += term
    return to_viewer(lum, orientation)


def _located(img, ref, locate):
    """``locate`` on ``img``'s preview with ``ref``'s matrix and orientation: the sensor mask of the image."""
    samples, tile, black, _, colours, _ = _frame_samples(img)
    unit = 1 if ref.kind != "raw" else int(ref.pattern.shape[0])
    p, q = tile
    planes = [samples[dy::p, dx::q] for dy in range(p) for dx in range(q)]
    view = locate(_preview_luminance(planes, black, colours, ref.camera_to_xyz, ref.orientation), unit)
    return np.ascontiguousarray(to_sensor(view, ref.orientation))


def _located_key(img, ref) -> tuple:
    """What :func:`_located` depends on: the frame, the reference's matrix and orientation, the levels.

    Plain values (the matrix as a tuple of floats), so that two keys compare with ``==``.
    """
    _, _, black, _, colours, _ = _frame_samples(img)
    matrix = tuple(np.asarray(ref.camera_to_xyz, dtype=np.float64).ravel().tolist())
    return (img.path, matrix, ref.orientation, colours, black)


def _longest_by_exif(paths, req: BracketRequest):
    """Index of the frame the EXIF (and the flags) say is the longest, or None when one lacks a time.

    Only a guess to decode that frame first: the merge checks it against the decoded exposures.
    """
    factors = []
    for p in paths:
        path = Path(p)
        ex = exposure_from_exif(read_metadata(path))
        t = _lookup(req.exposure_time_s, path)
        t = ex.exposure_time_s if t is None else float(t)
        if t is None or not (math.isfinite(t) and t > 0):
            return None
        ex = replace(ex, exposure_time_s=t)
        factors.append(ex.luminance_exposure_s * 2.0 ** (-float(_lookup(req.nd_stops, path) or 0.0)))
    return max(range(len(factors)), key=factors.__getitem__)


class _SharedDecode:
    """Frames decoded by whichever thread is free: each takes the next one not yet taken.

    A thread that has other work first (the longest frame's circle and grid) joins when it is
    done, so the decodes do not wait on one thread while the other idles.  Errors are kept
    per frame and :meth:`images` raises the first frame's in ``paths`` order (what decoding
    them in turn would raise), whichever thread met it first.
    """

    def __init__(self, paths, req: BracketRequest):
        self._paths, self._req = list(paths), req
        self._next = itertools.count()  # next() on it is atomic under the GIL
        self._out: list = [None] * len(self._paths)
        self._err: list = [None] * len(self._paths)

    def work(self) -> None:
        while (i := next(self._next)) < len(self._paths):
            if any(e is not None for e in self._err):
                return  # a frame failed: the bracket fails, no more decoding
            try:
                self._out[i] = read_image(self._paths[i], max_megapixels=self._req.max_megapixels)
            except Exception as exc:  # noqa: BLE001 - raised in order by images()
                self._err[i] = exc

    def images(self) -> list:
        for exc in self._err:
            if exc is not None:
                raise exc
        return self._out


def _decode(paths, req: BracketRequest, n: int) -> list:
    """Decode ``paths`` on ``n`` threads (LibRaw's unpack releases the GIL), in order."""
    shared = _SharedDecode(paths, req)
    parallel(*[shared.work] * max(1, min(n, len(paths))))
    return shared.images()


def read_bracket(paths, req: BracketRequest, *, locate=None) -> Bracket:
    """Decode and merge a bracket (module docstring).

    Parameters
    ----------
    paths
        The RAW frames of one bracket [file paths].
    req
        The options.
    locate
        ``f(luminance, tile_px) -> mask``: given the longest frame's luminance per
        tile (viewer orientation), the tiles of the image (the circle): only they
        are merged (the others' RGB is 0) and the frames' usage is counted over
        them [-]; None: all.

    Returns
    -------
    Bracket

    Raises
    ------
    UsageError, UnreadableFileError, MetadataError
        Frames of different cameras, a non-RAW file, a missing exposure time.
    """
    paths = list(paths)
    first = _longest_by_exif(paths, req) if locate is not None and len(paths) > 1 and threads() > 1 else None
    early = None
    if first is None:
        images = _decode(paths, req, threads())
    else:
        # The longest frame first: while the others decode on another thread, its preview
        # finds the image circle and the lens grid is computed.
        shared = _SharedDecode(paths[:first] + paths[first + 1:], req)
        rest = [background(shared.work) for _ in range(max(threads() - 1, 1))]
        try:
            img = read_image(paths[first], max_megapixels=req.max_megapixels)
            # Its own matrix and orientation stand for the first frame's, checked below; what
            # it raises counts only if the guess was right.
            try:
                early = (_located(img, img, locate), _located_key(img, img))
            except Exception as exc:  # noqa: BLE001 - re-raised below when the guess was right
                early = (exc, _located_key(img, img))
            shared.work()  # then the frames no other thread has taken yet
        finally:
            for t in rest:
                t.wait()
        others = shared.images()
        images = others[:first] + [img] + others[first:]
    _check_matching(images)
    warnings: list[str] = []
    for img in images:
        warnings += [f"{img.path.name}: {w}" for w in img.warnings]
    run = FalloffRun(req.falloff)
    run.prepare(images[0], warnings)
    frames, infos = [], []
    for img in images:
        samples, tile, black, span, colours, sites = _frame_samples(img)
        k, info = _exposure_factor(img, req, single=len(images) == 1, warnings=warnings)
        noise = typical_noise(max(span), img.exposure.iso)
        clip = tuple(b + req.clip_threshold * s for b, s in zip(black, span))
        frames.append(BracketFrame(samples=samples, tile=tile, black=black, clip=clip, exposure=k, noise=noise,
                                   floor_dn=req.floor_sigmas * math.sqrt(noise.read_var_dn2)))
        infos.append(info)
    gains = _gain_planes(images[0], sites, colours, frames[0].planes[0].shape, warnings)
    ref = images[0]
    unit = 1 if ref.kind != "raw" else int(ref.pattern.shape[0])
    inside = None
    if locate is not None:
        longest = max(range(len(frames)), key=lambda i: frames[i].exposure)
        if early is not None and early[1] == _located_key(images[longest], ref):
            if isinstance(early[0], Exception):
                raise early[0]
            inside = early[0]
        else:
            inside = _located(images[longest], ref, locate)
    # DN per exposure [DN / s] → cd/m^2: full scale is the saturation luminance exposure.
    merged = merge_bracket(frames, gains=gains, inside=inside, threads=threads(), colours=colours,
                           scale=[SATURATION_LUMINANCE_EXPOSURE / s for s in span], planes=False,
                           only_inside=inside is not None)
    rgb, clipped = merged.rgb, merged.clipped_tiles
    for info, use in zip(infos, merged.usage):
        info.update(use.as_dict())
    if merged.gap_fraction > GAP_WARN_FRACTION:
        warnings.append(f"{100 * merged.gap_fraction:.2f} % of the image is clipped in the longer frames and "
                        "near black in the shorter ones: the bracket has a gap there, measured only by "
                        "noise; shoot frames between (fewer stops apart, or a weaker ND filter)")
    falloff = run.images.get(str(ref.path), {"source": "none"})
    out = Bracket(rgb=to_viewer(rgb, ref.orientation), camera_to_xyz=np.asarray(ref.camera_to_xyz),
                  clipped=to_viewer(clipped, ref.orientation), unit=unit, frames=infos,
                  falloff=falloff, gap_fraction=merged.gap_fraction, warnings=tuple(warnings))
    for img in images:
        img.release()
    return out


def _circle(req: BracketRequest, lum_y, u: int) -> tuple[tuple[float, float, float] | None, dict]:
    """The image circle on the tile grid (``u`` px per tile), and what the JSON says of it."""
    if req.circle is not None:
        cx, cy, r = req.circle
        return (cx / u, cy / u, r / u), {"source": "--circle", "cx_px": cx, "cy_px": cy, "radius_px": r}
    if req.projection == "rectilinear":
        return None, {"source": "none (rectilinear: the whole frame)"}
    try:
        found = detect_image_circle(lum_y)
    except RegionError as exc:
        raise RegionError(f"{exc.message}; give --circle CX,CY,R") from None
    if found is None:
        return None, {"source": "none found: the image fills the frame (the inscribed circle is used; "
                                "give --circle CX,CY,R for a full-frame fisheye)"}
    d = found.as_dict()
    d.update(source="detected", cx_px=found.cx * u, cy_px=found.cy * u, radius_px=found.radius * u)
    return (found.cx, found.cy, found.radius), d


#: A tile the image circle's rim cuts is dropped when less than this share of it is lit [1].
MIN_RIM_COVERAGE = 0.25


def _annulus_tiles(x, y, rows, cols, r: float):
    """Tiles (rows, cols, row-major) of the box ``rows`` x ``cols`` whose centre's squared
    distance ``x² + y²`` lies strictly between (r - 0.75)² and (r + 0.75)².

    The test is made only on each row's two runs of columns that can pass it (found by a
    square root per row, widened by a tile so that rounding cannot leave one out), not on
    the whole box: the same tiles, ~20 ms less on a 24 MP bracket.
    """
    c0, c1 = int(cols[0]), int(cols[-1])
    ii = np.arange(int(rows[0]), int(rows[-1]) + 1)
    y2 = np.square(y[ii])
    cx = 0.5 - x[0]  # x[j] = j + 0.5 - cx
    outer = np.sqrt(np.maximum((r + 0.75) ** 2 - y2, 0.0)) + 1.0
    inner = np.sqrt(np.maximum(max(r - 0.75, 0.0) ** 2 - y2, 0.0)) - 1.0
    a = np.maximum(np.ceil(cx - 0.5 - outer), c0).astype(np.intp)
    b = np.minimum(np.floor(cx - 0.5 + outer), c1).astype(np.intp)
    hole = inner > 0
    left_end = np.where(hole, np.minimum(np.floor(cx - 0.5 - inner).astype(np.intp), b), b)
    right_start = np.maximum(np.where(hole, np.ceil(cx - 0.5 + inner).astype(np.intp), b + 1), np.maximum(left_end + 1, a))
    starts = np.column_stack([a, right_start]).ravel()
    lengths = np.maximum(np.column_stack([left_end, b]).ravel() - starts + 1, 0)
    offsets = np.cumsum(lengths) - lengths
    total = int(lengths.sum())
    jj = np.arange(total) - np.repeat(offsets - starts, lengths)
    ii = np.repeat(np.repeat(ii, 2), lengths)
    d2 = np.square(x[jj]) + np.square(y[ii])
    near = d2 < (r + 0.75) ** 2
    near &= d2 > max(r - 0.75, 0.0) ** 2
    return ii[near], jj[near]


def _rim_coverage(grid, circle, req: BracketRequest):
    """Drop from ``grid`` the tiles the rim barely touches; the rim tiles kept with each one's lit share.

    The grid's solid angle, upper solid angle and cosine weight of a dropped tile are set
    to 0 in place (the grid is the caller's own, just made).

    Returns
    -------
    tuple
        ((rows, cols, share): the tiles the rim cuts that are kept and their lit share [1],
        (rows, cols): the tiles dropped).
    """
    h, w = grid.shape
    if req.projection == "rectilinear":
        none = np.zeros(0, dtype=np.intp)
        return (none, none, np.zeros(0, dtype=np.float32)), (none, none)
    cx, cy, r = circle
    # Only the tiles within a half-diagonal of the rim can be cut by it: |dist - r| < 0.75,
    # compared as squares (no square root per tile), on the rows and columns that reach it.
    x, y = np.arange(w) + 0.5 - cx, np.arange(h) + 0.5 - cy
    rows, cols = np.flatnonzero(np.abs(y) < r + 0.75), np.flatnonzero(np.abs(x) < r + 0.75)
    if rows.size == 0 or cols.size == 0:
        none = np.zeros(0, dtype=np.intp)
        return (none, none, np.zeros(0, dtype=np.float32)), (none, none)
    ii, jj = _annulus_tiles(x, y, rows, cols, r)
    _, _, _, jac = lens_directions(x[jj], y[ii], req.projection, r, math.radians(req.fov_deg) / 2, 0.0, None)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.clip(grid.solid_angle[ii, jj] / jac, 0.0, 1.0)
    cut = (share < 0.999) & (grid.solid_angle[ii, jj] > 0)
    # A rim tile with exactly a quarter of its grid's sub-points lit (16 of 8 x 8) sits on the
    # threshold: rounding in the sum of its solid angle must not decide whether it is kept.
    drop = cut & (share < MIN_RIM_COVERAGE - 1e-9)
    keep = cut & ~drop
    di, dj = ii[drop], jj[drop]
    for name in ("solid_angle", "upper_solid_angle", "cosine_weight"):
        getattr(grid, name)[di, dj] = 0.0
    return (ii[keep], jj[keep], share[keep].astype(np.float32)), (di, dj)


def _box(mask) -> tuple[slice, slice]:
    """The rows and columns of ``mask``'s bounding box (the whole array when it is empty)."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return slice(None), slice(None)
    return slice(int(rows[0]), int(rows[-1]) + 1), slice(int(cols[0]), int(cols[-1]) + 1)


def _crop(grid, box):
    """``grid`` on ``box`` (views)."""
    return replace(grid, **{name: getattr(grid, name)[box] for name in (
        "zenith", "azimuth", "solid_angle", "upper_solid_angle", "cosine_weight")})


def _uncrop(meas, box, shape):
    """A measurement made on ``box`` in the coordinates of the whole (h, w) tile grid."""
    r0, c0 = box[0].start or 0, box[1].start or 0

    def pad(a, fill):
        if a is None:
            return None
        out = np.full(shape, fill, dtype=a.dtype)
        out[box] = a
        return out

    centroid = meas.sun_centroid_px
    return replace(meas, shape=tuple(shape),
                   sun_centroid_px=None if centroid is None else (centroid[0] + c0, centroid[1] + r0),
                   sun_mask=pad(meas.sun_mask, False), luminance=pad(meas.luminance, 0.0))


def measure_bracket(paths, req: BracketRequest, *, keep_arrays: bool = False, return_rgb: bool = False):
    """Merge a RAW bracket and measure its sun and sky.

    Parameters
    ----------
    paths
        The RAW frames [file paths], one or more.
    req
        The options.
    keep_arrays, return_rgb
        As :func:`sunshade.app.sky.measure_panorama` [-].

    Returns
    -------
    SkyMeasurement, or (SkyMeasurement, rgb, camera_to_xyz, grid) with ``return_rgb``.
    """
    check_options(req.projection, req.fov_deg, req.threshold, req.max_sun_radius_deg)
    if req.projection == "latlong":
        raise UsageError("--projection latlong is for merged panoramas; a RAW bracket is shot through a "
                         "lens: give --projection equisolid|equidistant|stereographic|rectilinear and --fov")
    try:
        check_fisheye(req.projection, req.fov_deg)
    except ValueError as exc:
        raise UsageError(f"--fov: {exc}") from None
    found = {}

    def locate(lum, unit):
        # While the other frames decode: the circle, the lens grid, the rim tiles and the box.
        h, w = lum.shape
        circle, found["circle"] = _circle(req, lum, unit)
        circle_px = circle if circle is not None else (w / 2.0, h / 2.0, min(h, w) / 2.0)
        big = h * w > 1_000_000
        grid = fisheye_grid(h, w, projection=req.projection, fov_deg=req.fov_deg, rotate_deg=req.rotate_deg,
                            circle=circle, tilt_deg=req.camera_tilt_deg, tilt_azimuth_deg=req.camera_azimuth_deg,
                            nodes=1 if big else 4, edge_subdivisions=8 if big else 24, threads=threads())
        inside = grid.solid_angle > 0
        found["rim"], found["dropped"] = _rim_coverage(grid, circle_px, req)
        found["grid"] = grid
        # The sky is measured on the box round the image circle: outside it nothing is seen.
        found["box"] = _box(grid.solid_angle > 0)
        return inside

    br = read_bracket(paths, req, locate=locate)
    grid, (ri, rj, share), (di, dj), box = found["grid"], found["rim"], found["dropped"], found["box"]
    circle_info = found["circle"]
    m = br.camera_to_xyz
    # Outside the image there is only noise: it is no part of the sky (the merge left the
    # tiles outside it 0, and the rim's barely lit tiles are dropped).  A tile the rim cuts
    # recorded its lit part's light spread over the whole tile: over its lit share, it is
    # the sky's luminance there.
    rgb = br.rgb
    rgb[ri, rj] /= share[:, None]
    rgb[di, dj] = 0.0
    meas = measure_sky(rgb[box], _crop(grid, box), camera_to_xyz=m, threshold=req.threshold,
                       max_sun_radius_deg=req.max_sun_radius_deg,
                       measured_illuminance=req.measured_illuminance, up="z",
                       colourspace="camera RGB (the file's colour matrix)", path=str(paths[0]),
                       keep_arrays=keep_arrays, clipped_mask=br.clipped[box],
                       lens_spread_deg=req.lens_spread_deg, colour=req.colour)
    extra = {
        "input": "raw bracket" if len(paths) > 1 else "raw frame",
        "paths": [str(p) for p in paths],
        "frames": br.frames,
        "tile_px": br.unit,
        "bracket_gap_fraction": br.gap_fraction,
        "circle": circle_info,
        "camera_tilt_deg": req.camera_tilt_deg,
        "camera_azimuth_deg": req.camera_azimuth_deg,
        "falloff": br.falloff,
        "units": "cd/m^2 (luminance) and lx (irradiance) on the ISO 12232 saturation scale: exact for "
                 "sunshade's synthetic camera, nominal for a real one; rho and sun_fraction are ratios",
    }
    meas = replace(_uncrop(meas, box, grid.shape), bracket=extra, warnings=br.warnings + meas.warnings)
    if return_rgb:
        return meas, rgb, m, grid
    return meas
