r"""``sunshade sky``: the sun and the sky measured from a calibrated HDR panorama.

The shadow method needs :math:`\rho = L_{sun}/L_{sky}`; an HDR panorama of
the sky measures it.  The panorama is split into the sun (the brightest
compact region above a threshold relative to the sky) and the rest of the
upper hemisphere, and each part is integrated with *exact* per-pixel solid
angles and cosine weights:

* a latitude-longitude row between zenith angles :math:`\theta_t` and
  :math:`\theta_b` holds, per pixel, :math:`\Omega = \Delta\phi(\cos\theta_t
  - \cos\theta_b)` and :math:`\int\cos\theta\,d\omega = \Delta\phi
  (\sin^2\theta_b - \sin^2\theta_t)/2` (the band integrals, not a midpoint
  or endpoint rule), so a uniform sky gives :math:`\pi L` on a horizontal
  plane and the sphere :math:`4\pi` to rounding error at any resolution;
  both are evaluated in product (half-angle) form, which does not cancel;
* a fisheye pixel's solid angle is the integral of the projection's
  Jacobian over the pixel (Gauss-Legendre inside the image circle, a fine
  sub-grid on the pixels the circle cuts): numerical, not closed form.

Conventions
-----------
Rows of a latitude-longitude panorama are bands of equal height
:math:`\pi/H` from the zenith (top edge) to the nadir (bottom edge); the
columns are bands of :math:`2\pi/W`.  Pixel centres are never on a pole (the
OpenEXR envmap convention puts the first pixel *centre* on the pole: an
endpoint grid).  **Azimuth** is measured clockwise seen from above (to the
right in the panorama) from the panorama's centre column, plus
``--rotate``: give the compass bearing of the centre column and
``sun_azimuth_deg`` is a compass bearing (0 north, 90 east).  A fisheye
image looks at the zenith; azimuth 0 is the top of the frame and grows
counter-clockwise in the image (clockwise seen from above: with north at
the top, east is on the left).  ``--up y|z`` only chooses the frame of
``sun_direction_file``: OpenEXR's y-up latitude-longitude frame (longitude 0
toward +z, longitude :math:`\pi/2` toward +x) or the same rotated so that up
is +z (+z_y-up → −y).

Luminance is CIE Y from the file's RGB with the colourspace's RGB→XYZ
matrix (never an RGB average).  All quantities are in the panorama's own
units: luminances in the file's units, irradiances in those units × sr
(cd m⁻² and lx for a calibrated panorama).

References
----------
.. [1] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009).
.. [2] Stumpfel, J., Jones, A., Wenger, A., Tchou, C., Hawkins, T. and
   Debevec, P. "Direct HDR capture of the sun and sky", Afrigraph 2004:
   the sun saturates ordinary HDR captures and must be recovered.
.. [3] Inanici, M. "Evaluation of high dynamic range photography as a
   luminance data acquisition system", Lighting Res. Technol. 38 (2006):
   calibrating a fisheye luminance map against a measured illuminance.
.. [4] CIE S 011/E:2003, Spatial distribution of daylight — CIE standard
   general sky (the clear sky of the tests and benchmarks:
   :func:`sunshade.physics.skymodel.cie_relative_luminance`, type 12).
.. [5] OpenEXR, ``ImfEnvmap.h``: latitude-longitude map directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sunshade._version import __version__
from sunshade.concurrency import TWO_THREAD_MIN_CELLS, background, parallel, threads
from sunshade.errors import PhysicsError, UsageError, quote, usage_error
from sunshade.image.colorimetry import SRGB_TO_XYZ
from sunshade.io.panorama import read_panorama
from sunshade.io.rows import json_safe
from sunshade.physics.colours import chromaticity
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.physics.skygrid import PROJECTIONS, SkyGrid, check_fisheye, fisheye_grid, latlong_grid

__all__ = [
    "JSON_KEYS",
    "SkyLuminance",
    "SkyMeasurement",
    "SunFill",
    "SunFlux",
    "SunRegion",
    "SunSkyIntegrals",
    "check_options",
    "detect_sun",
    "fill_clipped_sun",
    "integrate_sun_and_sky",
    "measure_panorama",
    "measure_sky",
    "sky_luminance",
    "sun_and_sky_colours",
    "sun_flux",
]


#: Keys every ``sky --json`` object has.
JSON_KEYS = (
    "sun_found", "sun_zenith_deg", "sun_azimuth_deg", "sun_irradiance_horizontal",
    "sun_irradiance_normal", "sky_irradiance_horizontal", "total_irradiance_horizontal",
    "sun_fraction", "sky_mean_luminance", "sky_equivalent_luminance",
    "sun_sky_luminance_ratio", "sun_sky_luminance_ratio_apparent",
    "sun_sky_luminance_ratio_equivalent", "sun_apparent_solid_angle_sr", "sun_clipped",
    "sun_lower_bound", "not_sun",
)


@dataclass(frozen=True)
class SkyMeasurement:
    """The sun and the sky of one panorama (all in the panorama's units).

    Irradiances are on a horizontal plane unless named ``_normal``; ρ values
    are :math:`L_{sun}/L_{sky}` with three choices spelt out in
    :meth:`SkyMeasurement.to_dict`.
    """

    path: str | None
    projection: str
    shape: tuple[int, int]
    colourspace: str
    up: str
    rotate_deg: float
    fov_deg: float
    threshold: float
    sky_reference_luminance: float
    total_irradiance_horizontal: float
    sun_found: bool
    sun_zenith_deg: float | None
    sun_azimuth_deg: float | None
    sun_direction_enu: tuple[float, float, float] | None
    sun_direction_file: tuple[float, float, float] | None
    sun_irradiance_horizontal: float
    sun_irradiance_normal: float
    sun_apparent_solid_angle_sr: float
    sun_region_radius_deg: float | None
    sun_pixels: int
    sun_peak_luminance: float | None
    sun_centroid_px: tuple[float, float] | None
    sun_background_luminance: float
    sky_irradiance_horizontal: float
    sky_solid_angle_sr: float
    sky_mean_luminance: float
    sky_equivalent_luminance: float
    sun_fraction: float
    true_sun_solid_angle_sr: float
    sun_luminance: float | None
    sun_luminance_apparent: float | None
    sun_sky_luminance_ratio: float | None
    sun_sky_luminance_ratio_apparent: float | None
    sun_sky_luminance_ratio_equivalent: float | None
    sun_clipped: bool
    clip_reasons: tuple[str, ...]
    measured_illuminance: float | None
    sun_fill_factor: float | None
    hemisphere_coverage: float
    energy_budget_residual: float
    warnings: tuple[str, ...] = field(default=())
    not_sun: tuple[str, ...] = field(default=())
    bracket: dict | None = field(default=None, compare=False)
    sun_background_rgb: tuple | None = field(default=None, compare=False)
    colours: dict | None = field(default=None, compare=False)
    sun_mask: np.ndarray | None = field(default=None, repr=False, compare=False)
    luminance: np.ndarray | None = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """The JSON object of ``sky --json``.

        ``sun_sky_luminance_ratio`` is :math:`L_{sun}/\\bar L_{sky}` with
        :math:`L_{sun}` = the sun pixels' normal irradiance / the true solar Ω
        (6.79e-5 sr) and :math:`\\bar L_{sky}` the mean luminance of the upper
        hemisphere without the sun; ``_apparent`` uses the sun region's own
        solid angle (an upper bound on the sun's size at this resolution, so ρ is
        a lower bound); ``_equivalent`` uses the uniform sky that gives the same
        horizontal irradiance, :math:`E_{sky}/\\pi` — the ρ for which
        ``solve``'s formula is exact on a horizontal surface with the
        radiance-weighted sky view factor.
        """
        out = {
            "path": self.path,
            "projection": self.projection,
            "width": self.shape[1],
            "height": self.shape[0],
            "colourspace": self.colourspace,
            "up": self.up,
            "rotate_deg": self.rotate_deg,
            "azimuth_convention": ("clockwise seen from above, from the panorama's centre column "
                                   "(fisheye: from the top of the frame) plus rotate_deg; a compass "
                                   "bearing when rotate_deg is the centre column's bearing"),
            "units": "the panorama's own: luminance in file units, irradiance in file units x sr "
                     "(cd/m^2 and lx when calibrated)",
            "threshold_over_sky_median": self.threshold,
            "sky_median_luminance": self.sky_reference_luminance,
            "sun_found": self.sun_found,
            "sun_zenith_deg": self.sun_zenith_deg,
            "sun_elevation_deg": None if self.sun_zenith_deg is None else 90.0 - self.sun_zenith_deg,
            "sun_azimuth_deg": self.sun_azimuth_deg,
            "sun_direction_enu": self.sun_direction_enu,
            "sun_direction_file": self.sun_direction_file,
            "sun_centroid_px": self.sun_centroid_px,
            "sun_pixels": self.sun_pixels,
            "sun_peak_luminance": self.sun_peak_luminance,
            "sun_irradiance_horizontal": self.sun_irradiance_horizontal,
            "sun_irradiance_normal": self.sun_irradiance_normal,
            "sun_apparent_solid_angle_sr": self.sun_apparent_solid_angle_sr,
            "sun_apparent_solid_angle_note": "upper bound on the sun's size, set by the pixel size and "
                                             "the lens's spread, not the sun's 6.8e-5 sr",
            "sun_region_radius_deg": self.sun_region_radius_deg,
            # The sky behind the sun (a ring's median): the sun's flux is the excess over it.
            "sun_background_luminance": self.sun_background_luminance,
            "sky_irradiance_horizontal": self.sky_irradiance_horizontal,
            "total_irradiance_horizontal": self.total_irradiance_horizontal,
            "energy_budget_residual": self.energy_budget_residual,
            "sun_fraction": self.sun_fraction,
            "sky_mean_luminance": self.sky_mean_luminance,
            "sky_equivalent_luminance": self.sky_equivalent_luminance,
            # 1 for a uniform sky; how far the seed's E_sky = pi L_sky is off for this one.
            "sky_uniformity": (self.sky_equivalent_luminance / self.sky_mean_luminance
                               if self.sky_mean_luminance else None),
            "sky_solid_angle_sr": self.sky_solid_angle_sr,
            "true_sun_solid_angle_sr": self.true_sun_solid_angle_sr,
            "sun_luminance": self.sun_luminance,
            "sun_luminance_apparent": self.sun_luminance_apparent,
            "sun_sky_luminance_ratio": self.sun_sky_luminance_ratio,
            "sun_sky_luminance_ratio_apparent": self.sun_sky_luminance_ratio_apparent,
            "sun_sky_luminance_ratio_equivalent": self.sun_sky_luminance_ratio_equivalent,
            "sun_clipped": self.sun_clipped,
            "clip_reasons": list(self.clip_reasons),
            # A clipped sun left unfilled: E_sun, the share and every rho are floors.
            "sun_lower_bound": bool(self.sun_clipped and self.sun_fill_factor is None),
            "not_sun": list(self.not_sun),
            "measured_illuminance_lux": self.measured_illuminance,
            "sun_fill_factor": self.sun_fill_factor,
            "hemisphere_coverage": self.hemisphere_coverage,
            "warnings": list(self.warnings),
            "version": __version__,
        }
        if self.projection != "latlong":
            out["fov_deg"] = self.fov_deg
        if self.colours is not None:
            out["colours"] = self.colours
        if self.bracket is not None:
            out.update(self.bracket)
        return json_safe(out)


#: Above this many pixels the sky's median is taken on a regular sample of them [1].
MEDIAN_SAMPLE = 1_000_000


def _weighted_median(values, weights, mask):
    """The ``weights``-weighted median of ``values`` where ``mask`` [values' unit]."""
    idx = np.flatnonzero(mask)
    if idx.size > MEDIAN_SAMPLE:
        # A regular lattice of the pixels: the median of a sky moves by far less than the
        # threshold's factor of 1000 cares about, and a full sort of 10^7 values costs seconds.
        idx = idx[::-(-idx.size // MEDIAN_SAMPLE)]
    # By (row, column): np.ravel would copy a cropped (non-contiguous) array whole.
    at = np.unravel_index(idx, np.shape(mask))
    values, weights = np.asarray(values)[at], np.asarray(weights)[at]
    # Any sort order gives the same value: equal values are one run wherever they sit in it.
    order = np.argsort(values)
    c = np.cumsum(weights[order])
    return float(values[order][min(np.searchsorted(c, 0.5 * c[-1]), values.size - 1)])


def _bbox(mask, pad: int = 0) -> tuple[slice, slice] | None:
    """The rows and columns of ``mask``'s bounding box widened by ``pad`` (inside the
    array), or None when it is empty: work on a small region's box, not the whole image."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return (slice(max(int(rows[0]) - pad, 0), int(rows[-1]) + pad + 1),
            slice(max(int(cols[0]) - pad, 0), int(cols[-1]) + pad + 1))


def _grid_box(grid: SkyGrid, box) -> SkyGrid:
    """``grid``'s directions on ``box`` (views): its :meth:`SkyGrid.directions_at` on a box's mask."""
    return replace(grid, zenith=np.asarray(grid.zenith)[box], azimuth=np.asarray(grid.azimuth)[box])


def _label(mask, wrap):
    from scipy import ndimage

    structure = np.ones((3, 3), dtype=bool)
    if not wrap:
        return ndimage.label(mask, structure=structure)
    labels, n = ndimage.label(mask, structure=structure)
    # Join regions that meet across the 0/360° seam of a latitude-longitude map.
    left, right = labels[:, 0], labels[:, -1]
    parent = np.arange(n + 1)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    h = mask.shape[0]
    for i in range(h):
        if right[i]:
            for di in (-1, 0, 1):
                k = i + di
                if 0 <= k < h and left[k]:
                    ra, rb = find(right[i]), find(left[k])
                    if ra != rb:
                        parent[max(ra, rb)] = min(ra, rb)
    roots = np.array([find(a) for a in range(n + 1)])
    return roots[labels], n


def _clip_reasons(rgb_region, y_region, format_max, sky_neutral_fraction, *, flat_tolerance=2e-3,
                  min_flat=3):
    reasons = []
    peak_ch = rgb_region.max(axis=1)
    top = float(peak_ch.max())
    if format_max is not None and top >= 0.999 * format_max:
        reasons.append(f"peak at the file's maximum ({top:g} of {format_max:g})")
    flat = int(np.count_nonzero(peak_ch >= (1 - flat_tolerance) * top))
    if flat >= min_flat:
        reasons.append(f"flat top: {flat} pixels within {100 * flat_tolerance:g} % of the peak")
    core = y_region >= 0.05 * y_region.max()
    neutral = (rgb_region[:, 0] == rgb_region[:, 1]) & (rgb_region[:, 1] == rgb_region[:, 2])
    n_core = int(core.sum())
    n_neutral = int((neutral & core).sum())
    # A coloured sky with an exactly grey sun core: the capture clipped every
    # channel and the merge desaturated it, so the energy there is a floor.
    if n_core >= 2 and n_neutral >= max(2, n_core // 2) and sky_neutral_fraction < 0.01:
        reasons.append(f"desaturated core: {n_neutral} of {n_core} sun pixels are exactly R = G = B "
                       "in a coloured sky")
    return reasons


# --------------------------------------------------------------------------- step 1: luminance


@dataclass(frozen=True, eq=False)
class SkyLuminance:
    """Step 1 of :func:`measure_sky`: the panorama as CIE Y with its grid's weights.

    Attributes
    ----------
    luminance
        (H, W) CIE Y [panorama units]; non-finite pixels are 0.
    rgb
        The (H, W, 3) RGB it came from [panorama units], or None for a
        luminance input (clip detection looks at the channels).
    solid_angle_sr, upper_solid_angle_sr, cosine_weight_sr
        (H, W) float64 solid angle of each pixel, its part above the horizon
        and :math:`\\int\\max(\\cos\\theta, 0)\\,d\\omega` over it [sr].
    upper
        (H, W) pixels with a part above the horizon [bool].
    hemisphere_coverage
        Share of the upper hemisphere's 2π sr the image holds [1].
    total_irradiance_horizontal
        :math:`\\int L\\cos\\theta\\,d\\omega` over the image [panorama units × sr].
    warnings
        Non-finite and negative pixels, a partial hemisphere.
    """

    luminance: np.ndarray
    rgb: np.ndarray | None
    solid_angle_sr: np.ndarray
    upper_solid_angle_sr: np.ndarray
    cosine_weight_sr: np.ndarray
    upper: np.ndarray
    hemisphere_coverage: float
    total_irradiance_horizontal: float
    warnings: tuple[str, ...] = ()
    y_row: np.ndarray | None = None


def sky_luminance(rgb, grid: SkyGrid, *, camera_to_xyz=None) -> SkyLuminance:
    """CIE Y of a panorama on the upper hemisphere (step 1 of :func:`measure_sky`).

    Parameters
    ----------
    rgb
        (H, W, 3) scene-linear RGB, or (H, W) luminance [panorama units];
        float16 is read as it is (an overflowed half-float sun is inf, and
        so non-finite).
    grid
        Its :class:`SkyGrid`.
    camera_to_xyz
        (3, 3) RGB→XYZ matrix [1] (default linear sRGB/BT.709); only its Y row is used.

    Returns
    -------
    SkyLuminance

    Raises
    ------
    UsageError
        The image and the grid differ in size.
    PhysicsError
        The upper hemisphere is dark.
    """
    m = np.asarray(SRGB_TO_XYZ if camera_to_xyz is None else camera_to_xyz, dtype=np.float64)
    rgb = np.asarray(rgb)
    if rgb.shape[:2] != grid.shape:
        raise UsageError(f"panorama is {rgb.shape[1]}x{rgb.shape[0]} but the grid is "
                         f"{grid.shape[1]}x{grid.shape[0]}")
    rgb3 = None if rgb.ndim == 2 else rgb
    lum = np.empty(rgb.shape[:2])
    n_bands = 2 if lum.size >= TWO_THREAD_MIN_CELLS and threads() > 1 else 1
    cuts = [lum.shape[0] * i // n_bands for i in range(n_bands + 1)]

    def band(a, z):
        # Channel by channel into float64 (no float64 copy of the whole RGB frame), by bands
        # of rows on two threads: each pixel's value is the same.
        out = lum[a:z]
        if rgb3 is None:
            out[...] = rgb[a:z]
        else:
            np.multiply(rgb[a:z, :, 0], m[1, 0], out=out, dtype=np.float64)
            out += np.multiply(rgb[a:z, :, 1], m[1, 1], dtype=np.float64)
            out += np.multiply(rgb[a:z, :, 2], m[1, 2], dtype=np.float64)
        return bool(np.isfinite(out).all()), bool((out < 0).any())

    checks = parallel(*[(lambda a=cuts[i], z=cuts[i + 1]: band(a, z)) for i in range(n_bands)])
    warnings: list[str] = []
    if not all(ok for ok, _ in checks):
        finite = np.isfinite(lum)
        warnings.append(f"{int((~finite).sum())} non-finite pixels treated as 0")
        lum = np.where(finite, lum, 0.0)
        checks = [(True, bool((lum < 0).any()))]
    if any(neg for _, neg in checks):
        n = int((lum < 0).sum())
        warnings.append(f"{n} pixels with negative luminance (out-of-gamut RGB) kept as they are")
    om_up = np.asarray(grid.upper_solid_angle, dtype=np.float64)
    cw = np.asarray(grid.cosine_weight, dtype=np.float64)
    om = np.asarray(grid.solid_angle, dtype=np.float64)
    # The horizontal irradiance (a whole-image sum, as it always was) on a second thread.
    total = background(lambda: float(np.sum(lum * cw)))
    upper = om_up > 0
    lit = upper.any() and (lum[upper] > 0).any()
    coverage = float(om_up.sum() / (2 * np.pi))
    total_irradiance = total.result()
    if not lit:
        why = "; ".join(warnings)  # all non-finite, or all negative: say so rather than "black"
        raise PhysicsError("the upper hemisphere of the panorama is black" + (f" ({why})" if why else "")
                           + ": nothing to measure; check the file and --projection/--up")
    if coverage < 0.999:
        warnings.append(f"the image covers {100 * coverage:.1f} % of the upper hemisphere's solid "
                        "angle: the sky outside the field of view is missing from E_sky")
    return SkyLuminance(luminance=lum, rgb=rgb3, solid_angle_sr=om, upper_solid_angle_sr=om_up,
                        cosine_weight_sr=cw, upper=upper, hemisphere_coverage=coverage,
                        total_irradiance_horizontal=total_irradiance, warnings=tuple(warnings),
                        y_row=m[1].copy())


# --------------------------------------------------------------------------- step 2: the sun


@dataclass(frozen=True, eq=False)
class SunRegion:
    """Step 2 of :func:`measure_sky`: the sun's pixels, or none.

    Attributes
    ----------
    sky_median_luminance
        Solid-angle-weighted median luminance of the upper hemisphere
        [panorama units] (the mean of its lit part when that median is 0).
    mask
        (H, W) the sun's pixels [bool]; all False without a sun.
    direction_enu
        (3,) unit vector (east, north, up) of the region's flux centroid [1], or None.
    radius_deg
        Largest angle of a sun pixel from that direction [°], or None.
    warnings
        Why no sun was found, or which brighter regions were passed over.
    not_sun
        Bright compact sources that are not the sun (too large for the solar
        disc and the lens's spread, or below the horizon), and why.
    background_luminance
        The sky behind the sun: the median of a ring just outside the sun's
        pixels [panorama units]; the sun's flux is its excess over it.
    core_pixels
        Pixels above the threshold (the region before it is widened to the
        lens's skirt) [1].
    """

    sky_median_luminance: float
    mask: np.ndarray
    direction_enu: np.ndarray | None = None
    radius_deg: float | None = None
    warnings: tuple[str, ...] = ()
    not_sun: tuple[str, ...] = ()
    background_luminance: float = 0.0
    core_pixels: int = 0
    background_rgb: tuple | None = None

    @property
    def found(self) -> bool:
        return self.direction_enu is not None

    @property
    def zenith_deg(self) -> float | None:
        if self.direction_enu is None:
            return None
        return float(np.rad2deg(np.arccos(np.clip(self.direction_enu[2], -1, 1))))

    @property
    def azimuth_deg(self) -> float | None:
        """Clockwise from north seen from above [°], in [0, 360)."""
        if self.direction_enu is None:
            return None
        d = self.direction_enu
        return float(np.mod(np.rad2deg(np.arctan2(d[0], d[1])), 360.0))


def _brightest_compact_region(cand, lum, om, grid: SkyGrid, limit_deg: float):
    """(rank, mask, direction, radius [°]) of the brightest candidate region within
    ``limit_deg`` of its flux centroid, or None; rank counts the brighter ones passed over."""
    from scipy import ndimage

    wrap = grid.projection == "latlong"
    # On the candidates' box: the labels are the same (numbered in raster order), the
    # arrays far smaller; a latitude-longitude map keeps its width (its seam joins regions).
    cb = _bbox(cand)
    if wrap or cb is None:
        cb = (slice(0, cand.shape[0]), slice(0, cand.shape[1]))
    r0, c0 = cb[0].start, cb[1].start
    cand_b, lum_b, om_b = cand[cb], lum[cb], om[cb]
    labels, _ = _label(cand_b, wrap)
    ids, inv = np.unique(labels[cand_b], return_inverse=True)
    peak = np.full(ids.size, -np.inf)
    np.maximum.at(peak, inv, lum_b[cand_b])
    peaks = dict(zip(ids.tolist(), peak.tolist()))
    boxes = ndimage.find_objects(labels)
    # The few brightest candidates: a sun is among them or there is none.
    for rank, i in enumerate(sorted(peaks, key=peaks.get, reverse=True)[:20]):
        box = boxes[i - 1]
        if wrap and box[1].stop - box[1].start < labels.shape[1]:
            # A region joined across the seam has pixels outside its own label's box.
            box = (box[0], slice(0, labels.shape[1]))
        sub = labels[box] == i
        whole = (slice(box[0].start + r0, box[0].stop + r0), slice(box[1].start + c0, box[1].stop + c0))
        region = np.zeros(cand.shape, dtype=bool)
        region[whole] = sub
        wts = (lum_b[box] * om_b[box])[sub]
        dr = _grid_box(grid, whole).directions_at(sub)
        d = (dr * wts[:, None]).sum(axis=0)
        norm = np.linalg.norm(d)
        if not norm > 0:
            continue
        d = d / norm
        ang = np.rad2deg(np.arccos(np.clip(dr @ d, -1.0, 1.0)))
        if ang.max() <= limit_deg:
            return rank, region, d, float(ang.max())
    return None


def _sun_size_limit_sr(grid: SkyGrid, lens_spread_deg: float) -> float:
    """Largest solid angle a sun region can have: the disc, the lens's spread and two pixels [sr]."""
    disc = math.acos(1.0 - float(true_sun_solid_angle()) / (2 * math.pi))
    r = disc + math.radians(lens_spread_deg) + 2 * grid.pixel_pitch_rad
    return 2 * math.pi * (1.0 - math.cos(r))


def _zenith_of(d) -> float:
    return float(np.rad2deg(np.arccos(np.clip(d[2], -1, 1))))


def _below_horizon_source(sky: SkyLuminance, grid: SkyGrid, cand_level: float, limit: float,
                          brighter_than: float | None) -> str | None:
    """Why the brightest compact source below the horizon is not the sun, or None."""
    lower = (sky.solid_angle_sr > 0) & ~sky.upper & (sky.luminance > cand_level)
    if not lower.any():
        return None
    best = _brightest_compact_region(lower, sky.luminance, sky.solid_angle_sr, grid, limit)
    if best is None:
        return None
    _, region, d, _ = best
    peak = float(sky.luminance[region].max())
    if brighter_than is not None and peak <= brighter_than:
        return None
    return (f"a compact source at zenith {_zenith_of(d):.1f}° (below the horizon, peak {peak:.4g}) is not "
            "the sun: a reflection or a lamp, or the camera's tilt is wrong")


def detect_sun(sky: SkyLuminance, grid: SkyGrid, *, threshold: float = 1000.0,
               max_sun_radius_deg: float = 5.0, lens_spread_deg: float = 1.0,
               clipped_mask=None) -> SunRegion:
    """The sun: the brightest compact region far above the sky's median (step 2).

    A region larger than the solar disc widened by ``lens_spread_deg`` and two
    pixels is flagged as not the sun (a lamp, a bright cloud edge), and so
    is a brighter compact source below the horizon.

    Parameters
    ----------
    sky
        :func:`sky_luminance` of the panorama.
    grid
        Its :class:`SkyGrid`.
    threshold
        A pixel can be sun when its luminance exceeds ``threshold`` times the
        solid-angle-weighted median luminance of the upper hemisphere [1].
    max_sun_radius_deg
        The sun region must lie within this angle of its centroid [°] (at
        least three pixel pitches); a larger bright region is a cloud or a
        reflection, not the sun.
    lens_spread_deg
        How far the lens and the capture spread the sun's disc [°] (flare, blur).
    clipped_mask
        (H, W) pixels known to be clipped [bool]: candidates too, however
        low their clipped value (a single frame's sun).

    Returns
    -------
    SunRegion
    """
    lum, upper = sky.luminance, sky.upper
    ref = _weighted_median(lum, sky.upper_solid_angle_sr, upper)
    if not ref > 0:
        ref = float(np.mean(lum[upper][lum[upper] > 0]))
    cand = upper & (lum > threshold * ref)
    if clipped_mask is not None:
        cand |= upper & clipped_mask
    no_sun = np.zeros(lum.shape, dtype=bool)
    limit = max(float(max_sun_radius_deg), 3 * np.rad2deg(grid.pixel_pitch_rad))
    best = _brightest_compact_region(cand, lum, sky.solid_angle_sr, grid, limit) if cand.any() else None
    below = _below_horizon_source(sky, grid, threshold * ref, limit,
                                  None if best is None else float(lum[best[1]].max()))
    not_sun = () if below is None else (below,)
    if not cand.any():
        return SunRegion(ref, no_sun, warnings=(
            f"no pixel of the upper hemisphere exceeds {threshold:g} x the sky's median "
            f"luminance ({ref:.4g}): no direct sun in this panorama",) + not_sun, not_sun=not_sun)
    if clipped_mask is not None and (best is None or float(np.sum(sky.solid_angle_sr[best[1]]))
                                     > _sun_size_limit_sr(grid, lens_spread_deg)):
        wide = _clipped_sun_region(sky, grid, cand, clipped_mask, ref)
        if wide is not None:
            return wide
    if best is None:
        return SunRegion(ref, no_sun, warnings=(
            f"the bright regions above {threshold:g} x the sky's median are not compact "
            f"(wider than {limit:.3g}°): no sun found (overcast, or lower --threshold?)",) + not_sun,
            not_sun=not_sun)
    rank, region, direction, radius = best
    om_app, om_max = float(np.sum(sky.solid_angle_sr[region])), _sun_size_limit_sr(grid, lens_spread_deg)
    if om_app > om_max:
        why = (f"the brightest compact source (zenith {_zenith_of(direction):.1f}°) covers {om_app:.3g} sr, "
               f"{om_app / float(true_sun_solid_angle()):.0f}x the sun's solid angle and more than the disc "
               f"plus {lens_spread_deg:g}° of lens spread allows ({om_max:.3g} sr): it is not the sun "
               "(a lamp, a window or a bright cloud)")
        return SunRegion(ref, no_sun, warnings=(why,) + not_sun, not_sun=(why,) + not_sun)
    passed = (f"{rank} brighter region(s) above the threshold are not compact "
              f"(wider than {limit:.3g}° around their centre) and were taken as sky",)
    mask, radius, background = _sun_skirt(sky, grid, cand, direction, radius, limit, region)
    mask |= region
    if not _brighter_than(sky, mask, background):
        why = (f"the brightest compact source (zenith {_zenith_of(direction):.1f}°) adds no light over "
               f"the sky around it ({background:.4g}): it is not the sun")
        return SunRegion(ref, no_sun, warnings=(why,) + not_sun, not_sun=(why,) + not_sun)
    return SunRegion(ref, mask, direction, radius, (passed if rank else ()) + not_sun, not_sun,
                     background_luminance=background, core_pixels=int(region.sum()),
                     background_rgb=_background_rgb(sky, mask, background))


def _brighter_than(sky: SkyLuminance, mask, background: float) -> bool:
    """The region adds light over its background: a positive flux [bool]."""
    return float(np.sum((sky.luminance[mask] - background) * sky.solid_angle_sr[mask])) > 0


def _clipped_sun_region(sky: SkyLuminance, grid: SkyGrid, cand, clipped_mask, ref: float):
    """A sun clipped together with the sky around it: the candidate area with the most clipped pixels.

    Its direction is the clipped area's centre and its flux a floor (the
    clipped values are); None when no clipped pixel is above the horizon.
    """
    clipped = sky.upper & clipped_mask
    if not clipped.any():
        return None
    labels, _ = _label(cand, grid.projection == "latlong")
    ids, counts = np.unique(labels[clipped & (labels > 0)], return_counts=True)
    if ids.size == 0:
        return None
    region = labels == ids[np.argmax(counts)]
    wts = (sky.luminance * sky.solid_angle_sr)[region]
    dr = grid.directions_at(region)
    d = (dr * wts[:, None]).sum(axis=0)
    d = d / np.linalg.norm(d)
    radius = float(np.rad2deg(np.arccos(np.clip(dr @ d, -1.0, 1.0))).max())
    mask, radius, background = _sun_skirt(sky, grid, cand, d, radius, radius, region)
    if not _brighter_than(sky, mask | region, background):
        return None
    om = float(np.sum(sky.solid_angle_sr[region]))
    why = (f"the sun is clipped in every frame together with the sky around it ({om:.3g} sr, "
           f"{om / float(true_sun_solid_angle()):.0f}x the sun, within {radius:.2f}° of its centre): its "
           "direction is the clipped area's centre, and E_sun, the sun's share and rho are lower bounds; add "
           "shorter frames or one through an ND filter (--nd FILE=STOPS), or give --measured-illuminance")
    return SunRegion(ref, mask | region, d, radius, (why,), background_luminance=background,
                     core_pixels=int(region.sum()), background_rgb=_background_rgb(sky, mask | region, background))


def _sun_skirt(sky: SkyLuminance, grid: SkyGrid, cand, direction, radius_deg: float, limit_deg: float,
               region=None):
    """The sun's pixels widened to the lens's skirt, and the sky behind them.

    The region above the threshold misses the skirt of the lens's spread
    (a few % of the sun's flux for a blur of a pixel or two), which would
    otherwise count as sky: the region is widened to twice its radius (at
    least four pixel pitches more), and the median of a ring just outside
    it is the sky behind the sun, whose excess over it is the sun's flux.
    """
    pitch = float(np.rad2deg(grid.pixel_pitch_rad))
    r_s = min(max(2.0 * radius_deg, radius_deg + 4.0 * pitch), max(limit_deg, radius_deg))
    r_ring = r_s + max(1.0, 3.0 * pitch)
    # Only the pixels near the sun: a box around it in a fisheye image (its scale varies
    # by less than 3x across the circle); all of a latitude-longitude or rectilinear one.
    box = (slice(0, cand.shape[0]), slice(0, cand.shape[1]))
    if grid.projection not in ("latlong", "rectilinear") and region is not None:
        box = _bbox(region, int(math.ceil(3.0 * r_ring / pitch)) + 3)
    near = sky.upper[box]
    ang = np.full(near.shape, np.inf)
    ii, jj = np.nonzero(near)
    cosang = _grid_box(grid, box).directions_at(near) @ direction
    ang[ii, jj] = np.rad2deg(np.arccos(np.clip(cosang, -1.0, 1.0)))
    mask = np.zeros(cand.shape, dtype=bool)
    mask[box] = ang <= r_s
    ring = (ang > r_s) & (ang <= r_ring) & ~cand[box]
    background = float(np.median(sky.luminance[box][ring])) if ring.any() else 0.0
    return mask, r_s, background


def _background_rgb(sky: SkyLuminance, mask, ring_lum: float):
    """RGB of the sky behind the sun: the sun's surround's median colour at its luminance."""
    if sky.rgb is None or sky.y_row is None:
        return None
    box = _bbox(mask, 3)
    near = sky.upper[box] & ~mask[box]
    med = np.median(np.asarray(np.asarray(sky.rgb)[box][near], dtype=np.float64), axis=0) if near.any() \
        else np.ones(3)
    y = float(med @ sky.y_row)
    return tuple(float(v) for v in (med * (ring_lum / y) if y > 0 else np.zeros(3)))


# --------------------------------------------------------------------------- step 3: a clipped sun


@dataclass(frozen=True, eq=False)
class SunFill:
    """Step 3 of :func:`measure_sky`: clipping flags and the measured-illuminance fill.

    Attributes
    ----------
    luminance
        (H, W) luminance after the fill [panorama units] (step 1's array when
        nothing was filled).
    total_irradiance_horizontal
        Its :math:`\\int L\\cos\\theta\\,d\\omega` [panorama units × sr].
    clip_reasons
        Why the sun looks clipped; empty when it does not.
    fill_factor
        Factor on the disc's pixels [1], or None without ``measured_illuminance``.
    warnings
        A clipped sun left unfilled, or a fill that lowers the disc.
    """

    luminance: np.ndarray
    total_irradiance_horizontal: float
    clip_reasons: tuple[str, ...] = ()
    fill_factor: float | None = None
    warnings: tuple[str, ...] = ()

    @property
    def clipped(self) -> bool:
        return bool(self.clip_reasons)


def _sun_clip_reasons(sky: SkyLuminance, sun: SunRegion, format_max, clipped_mask=None) -> list[str]:
    if not sun.found:
        return []
    if clipped_mask is not None:
        # A raw bracket knows which samples clipped in every frame.
        n = int(np.count_nonzero(clipped_mask[sun.mask]))
        return [f"{n} of the sun's {int(sun.mask.sum())} pixels are clipped in every frame"] if n else []
    lum, mask = sky.luminance, sun.mask
    if sky.rgb is None:
        # Luminance alone has no channels to compare: only a flat top shows.
        vals = lum[mask]
        flat = int(np.count_nonzero(vals >= (1 - 2e-3) * vals.max()))
        return [f"flat top: {flat} pixels within 0.2 % of the peak"] if flat >= 3 else []
    rs = sky.rgb[sky.upper & ~mask]
    sky_neutral = float(np.mean((rs[:, 0] == rs[:, 1]) & (rs[:, 1] == rs[:, 2]))) if rs.size else 1.0
    return _clip_reasons(sky.rgb[mask].astype(np.float64), lum[mask], format_max, sky_neutral)


def fill_clipped_sun(sky: SkyLuminance, sun: SunRegion, *, measured_illuminance: float | None = None,
                     format_max: float | None = None, clipped_mask=None) -> SunFill:
    """Flag a clipped sun and, given a meter reading, fill its disc (step 3).

    Parameters
    ----------
    sky
        :func:`sky_luminance` of the panorama.
    sun
        :func:`detect_sun` of it.
    measured_illuminance
        Horizontal illuminance measured at the panorama's centre [lx]; the
        sun's disc (its pixels at ≥ 50 % of the peak) is scaled so the
        hemisphere integrates to it (the panorama must be in cd m⁻²).
    format_max
        Largest value the file's pixel type holds [panorama units] (clip detection).
    clipped_mask
        (H, W) pixels known to be clipped (a raw bracket's sites clipped in
        every frame) [bool]; None: judged from the RGB values.

    Returns
    -------
    SunFill

    Raises
    ------
    UsageError
        ``measured_illuminance`` is not a positive number.
    PhysicsError
        No sun to fill, or the measured illuminance is below what the sky
        alone already gives.
    """
    reasons = tuple(_sun_clip_reasons(sky, sun, format_max, clipped_mask))
    lum, total = sky.luminance, sky.total_irradiance_horizontal
    if measured_illuminance is None:
        unfilled = ("the sun looks clipped (" + "; ".join(reasons) + "): E_sun and rho are lower "
                    "bounds; give --measured-illuminance LUX (a meter reading at the camera) "
                    "to fill the sun's disc",)
        return SunFill(lum, total, reasons, None, unfilled if reasons else ())
    if not (measured_illuminance > 0 and math.isfinite(measured_illuminance)):
        raise UsageError(f"--measured-illuminance must be a positive number of lux, got "
                         f"{measured_illuminance!r}")
    if not sun.found:
        raise PhysicsError("--measured-illuminance fills the sun's disc, but no sun was found "
                           "in the panorama")
    cw = sky.cosine_weight_sr
    disc = sun.mask & (lum >= 0.5 * lum[sun.mask].max())
    e_disc = float(np.sum((lum * cw)[disc]))
    fill = 1.0 + (measured_illuminance - total) / e_disc
    if not fill > 0:
        raise PhysicsError(
            f"the measured illuminance {measured_illuminance:g} lx is below what the panorama's sky "
            f"already gives without the sun's disc ({total - e_disc:.6g}): the panorama is not "
            "calibrated in cd/m^2 or the measurement is of another moment")
    lowered = (f"--measured-illuminance lowers the sun's disc (x{fill:.4g}): the panorama "
               "reads more than the meter; check its calibration",)
    lum = np.where(disc, lum * fill, lum)
    return SunFill(lum, float(np.sum(lum * cw)), reasons, fill, lowered if fill < 1 else ())


# --------------------------------------------------------------------------- step 4: integrals


@dataclass(frozen=True)
class SunFlux:
    """The sun's pixels integrated (zeros and None without a sun).

    Attributes
    ----------
    irradiance_horizontal, irradiance_normal
        Its irradiance on a horizontal plane and normal to its direction
        [panorama units × sr].
    apparent_solid_angle_sr
        Solid angle of its pixels [sr].
    peak_luminance
        Brightest pixel [panorama units].
    centroid_px
        (x, y) flux-weighted centre in the image [px], pixel edges at integers.
    warnings
        A sun at the horizon, or of only one or two pixels.
    """

    irradiance_horizontal: float = 0.0
    irradiance_normal: float = 0.0
    apparent_solid_angle_sr: float = 0.0
    peak_luminance: float | None = None
    centroid_px: tuple[float, float] | None = None
    warnings: tuple[str, ...] = ()


def _flux_centroid_px(mask, lum, om, wrap: bool, width: int, origin=(0, 0)) -> tuple[float, float]:
    """(x, y) of the flux centre of ``mask`` on a box of the image at ``origin`` (row, column)
    of an image ``width`` wide [px]."""
    ii, jj = np.nonzero(mask)
    ii, jj = ii + origin[0], jj + origin[1]
    w = lum[mask] * om[mask]
    cy = float(np.sum(ii * w) / w.sum()) + 0.5
    if wrap:
        # A circular mean: a sun on the 0/360° seam has pixels at both edges.
        ang = 2 * np.pi * (jj + 0.5) / width
        cx = float(np.mod(np.arctan2(np.sum(np.sin(ang) * w), np.sum(np.cos(ang) * w)), 2 * np.pi)
                   / (2 * np.pi) * width)
    else:
        cx = float(np.sum(jj * w) / w.sum()) + 0.5
    return cx, cy


def sun_flux(sun: SunRegion, lum, sky: SkyLuminance, grid: SkyGrid) -> SunFlux:
    """Integrate the sun's pixels of ``lum`` (the luminance after :func:`fill_clipped_sun`).

    Parameters
    ----------
    sun
        :func:`detect_sun`'s region.
    lum
        (H, W) luminance [panorama units].
    sky
        :func:`sky_luminance` (the grid's weights).
    grid
        The :class:`SkyGrid`.

    Returns
    -------
    SunFlux
    """
    if not sun.found:
        return SunFlux()
    # On the sun's box: the same pixels in the same order, without whole-image passes.
    box = _bbox(sun.mask)
    mask, om, lum = sun.mask[box], sky.solid_angle_sr[box], np.asarray(lum)[box]
    cosg = np.clip(_grid_box(grid, box).directions_at(mask) @ sun.direction_enu, 0.0, 1.0)
    warnings = []
    if sun.zenith_deg > 89.0:
        warnings.append(f"the sun is at the horizon (zenith {sun.zenith_deg:.2f}°): the shadow method's "
                        "cos(zenith) makes Omega ill-conditioned")
    if np.sum(mask) <= 2:
        warnings.append("the sun covers only 1-2 pixels: its direction is quantised to the pixel grid")
    excess = lum[mask] - sun.background_luminance
    cx, cy = _flux_centroid_px(mask, lum, om, grid.projection == "latlong", sun.mask.shape[1],
                               (box[0].start, box[1].start))
    return SunFlux(
        irradiance_horizontal=float(np.sum(excess * sky.cosine_weight_sr[box][mask])),
        irradiance_normal=float(np.sum(excess * om[mask] * cosg)),
        apparent_solid_angle_sr=float(np.sum(om[mask])),
        peak_luminance=float(lum[mask].max()),
        centroid_px=(cx, cy),
        warnings=tuple(warnings))


@dataclass(frozen=True)
class SunSkyIntegrals:
    """Step 4 of :func:`measure_sky`: the hemisphere split into sun and sky, and ρ.

    Attributes
    ----------
    sun
        The sun's :class:`SunFlux`.
    sky_irradiance_horizontal
        The upper hemisphere without the sun, on a horizontal plane [panorama units × sr].
    sky_solid_angle_sr
        Its solid angle [sr].
    sky_mean_luminance
        Its mean luminance [panorama units] (NaN for no solid angle).
    sky_equivalent_luminance
        :math:`E_{sky}/\\pi`: the uniform sky of the same irradiance [panorama units].
    true_sun_solid_angle_sr
        The sun's true solid angle [sr].
    sun_luminance, sun_luminance_apparent
        Normal irradiance over the true Ω and over the region's Ω [panorama units], or None.
    rho, rho_apparent, rho_equivalent
        :math:`L_{sun}/\\bar L_{sky}`, with the apparent disc, and over
        :math:`E_{sky}/\\pi` [1] (see :meth:`SkyMeasurement.to_dict`), or None.
    sun_fraction
        :math:`E_{sun}/E_{total}` on a horizontal plane [1].
    energy_budget_residual
        :math:`(E_{sun} + E_{sky} - E_{total})/E_{total}` [1].
    """

    sun: SunFlux
    sky_irradiance_horizontal: float
    sky_solid_angle_sr: float
    sky_mean_luminance: float
    sky_equivalent_luminance: float
    true_sun_solid_angle_sr: float
    sun_luminance: float | None
    sun_luminance_apparent: float | None
    rho: float | None
    rho_apparent: float | None
    rho_equivalent: float | None
    sun_fraction: float
    energy_budget_residual: float


def integrate_sun_and_sky(sky: SkyLuminance, sun: SunRegion, fill: SunFill,
                          grid: SkyGrid) -> SunSkyIntegrals:
    """E_sun, E_sky, the sun's share and ρ three ways (step 4 of :func:`measure_sky`).

    Parameters
    ----------
    sky, sun, fill
        Steps 1-3 (:func:`sky_luminance`, :func:`detect_sun`, :func:`fill_clipped_sun`).
    grid
        The :class:`SkyGrid`.

    Returns
    -------
    SunSkyIntegrals
    """
    lum, total = fill.luminance, fill.total_irradiance_horizontal
    sky_px = sky.upper & ~sun.mask
    # The sky behind the sun (its ring's median) belongs to the sky.
    behind = sky.upper & sun.mask
    b = sun.background_luminance
    om_up, cw = sky.upper_solid_angle_sr, sky.cosine_weight_sr
    # Whole-image sums, each as it always was, two at a time on two threads.
    e_sky, (om_sky, lum_om) = parallel(
        lambda: float(np.sum((lum * cw)[sky_px]) + b * np.sum(cw[behind])),
        lambda: (float(np.sum(om_up[sky_px]) + np.sum(om_up[behind])),
                 np.sum((lum * om_up)[sky_px]) + b * np.sum(om_up[behind])))
    l_mean = float(lum_om) / om_sky if om_sky > 0 else math.nan
    l_eq = e_sky / math.pi
    omega_true = float(true_sun_solid_angle())
    flux = sun_flux(sun, lum, sky, grid)
    l_sun = l_sun_app = rho = rho_app = rho_eq = None
    if sun.found:
        l_sun = flux.irradiance_normal / omega_true
        l_sun_app = flux.irradiance_normal / flux.apparent_solid_angle_sr
        rho = l_sun / l_mean if l_mean > 0 else None
        rho_app = l_sun_app / l_mean if l_mean > 0 else None
        rho_eq = l_sun / l_eq if l_eq > 0 else None
    e_sun_h = flux.irradiance_horizontal
    residual = (e_sun_h + e_sky - total) / total if total else 0.0
    return SunSkyIntegrals(
        sun=flux, sky_irradiance_horizontal=e_sky, sky_solid_angle_sr=om_sky, sky_mean_luminance=l_mean,
        sky_equivalent_luminance=l_eq, true_sun_solid_angle_sr=omega_true, sun_luminance=l_sun,
        sun_luminance_apparent=l_sun_app, rho=rho, rho_apparent=rho_app, rho_equivalent=rho_eq,
        sun_fraction=e_sun_h / total if total else math.nan, energy_budget_residual=float(residual))


# --------------------------------------------------------------------------- colours (--colour)


def sun_and_sky_colours(sky: SkyLuminance, sun: SunRegion, fill: SunFill, camera_to_xyz=None) -> dict:
    """Chromaticity and CCT of the sun's and the sky's light on a horizontal plane.

    Each is the tristimulus value of its horizontal irradiance,
    :math:`M \\sum RGB\\,\\cos\\theta\\,\\Omega` over its pixels, in the same split as
    :func:`integrate_sun_and_sky`: the sun is its pixels' excess over the sky
    behind it (:attr:`SunRegion.background_rgb`), which belongs to the sky.
    The colour is that of the light a horizontal surface receives — what the
    shadow method's lit and shadowed regions see — not of a single direction.

    Parameters
    ----------
    sky, sun, fill
        Steps 1-3 of :func:`measure_sky`.
    camera_to_xyz
        (3, 3) RGB→XYZ [1] (default linear sRGB/BT.709).

    Returns
    -------
    dict
        ``sun`` and ``sky`` (each a :func:`sunshade.physics.colours.chromaticity`
        dict, or None with the reason in ``warnings``), ``sun_warmer_than_sky``,
        ``method``, ``warnings``.
    """
    m = np.asarray(SRGB_TO_XYZ if camera_to_xyz is None else camera_to_xyz, dtype=np.float64)
    out = {"method": "CIE 1960 uv, CCT and Duv by Ohno 2013 (colour-science) of the horizontal "
                     "irradiance's XYZ: sum of RGB x cos(zenith) x solid angle through the colour matrix; "
                     "the sun is its pixels' excess over the sky behind it",
           "sun": None, "sky": None, "sun_warmer_than_sky": None, "warnings": []}
    if sky.rgb is None:
        out["warnings"].append("the image has no colour channels: no colours")
        return out
    cw = sky.cosine_weight_sr
    bg = np.asarray(sun.background_rgb if sun.background_rgb is not None else (0.0, 0.0, 0.0))

    def irradiance_rgb(mask):
        # As integrate_sun_and_sky sums: float64 products, then the masked sum (einsum's
        # SIMD order depends on the arrays' alignment, so its last bits differ run to run).
        return np.array([np.sum((np.asarray(sky.rgb[..., c], dtype=np.float64) * cw)[mask]) for c in range(3)])

    sky_rgb = irradiance_rgb(sky.upper & ~sun.mask) + bg * float(np.sum(cw[sky.upper & sun.mask]))
    try:
        out["sky"] = chromaticity(m @ sky_rgb)
    except PhysicsError as exc:
        out["warnings"].append(f"sky colour not reported: {exc.message}")
    if not sun.found:
        out["warnings"].append("no sun: no sun colour")
    elif fill.clipped:
        # Clipped channels hold the white level, not the sun's colour.
        out["warnings"].append("sun colour not reported: the sun is clipped (" + "; ".join(fill.clip_reasons) + ")")
    else:
        sun_rgb = irradiance_rgb(sun.mask) - bg * float(np.sum(cw[sun.mask]))
        try:
            out["sun"] = chromaticity(m @ sun_rgb)
        except PhysicsError as exc:
            out["warnings"].append(f"sun colour not reported: {exc.message}")
    if out["sun"] is not None and out["sky"] is not None:
        out["sun_warmer_than_sky"] = bool(out["sun"]["cct_k"] < out["sky"]["cct_k"])
    return out


# --------------------------------------------------------------------------- the four steps


def measure_sky(rgb, grid: SkyGrid, *, camera_to_xyz=None, threshold: float = 1000.0,
                max_sun_radius_deg: float = 5.0, measured_illuminance: float | None = None,
                format_max: float | None = None, up: str = "y", colourspace: str = "sRGB",
                path=None, keep_arrays: bool = False, clipped_mask=None,
                lens_spread_deg: float = 1.0, colour: bool = False) -> SkyMeasurement:
    r"""Split a panorama into sun and sky and integrate both exactly.

    The steps: :func:`sky_luminance`, :func:`detect_sun`,
    :func:`fill_clipped_sun`, :func:`integrate_sun_and_sky`.

    Parameters
    ----------
    rgb
        (H, W, 3) scene-linear RGB, or (H, W) luminance [panorama units].
    grid
        Its :class:`SkyGrid`.
    camera_to_xyz
        (3, 3) RGB→XYZ matrix [1] (default linear sRGB/BT.709).
    threshold
        A pixel can be sun when its luminance exceeds ``threshold`` times the
        solid-angle-weighted median luminance of the upper hemisphere [1].
    max_sun_radius_deg
        The sun region must lie within this angle of its centroid [°]
        (at least three pixel pitches); a larger bright region is a cloud or
        a reflection, not the sun.
    measured_illuminance
        Horizontal illuminance measured at the panorama's centre [lx]; the
        sun's disc (its pixels at ≥ 50 % of the peak) is scaled so the
        hemisphere integrates to it (for a clipped sun; the panorama must be
        calibrated in cd m⁻²).
    format_max
        Largest value the file's pixel type holds [panorama units] (clip detection).
    up
        "y" or "z": the frame of ``sun_direction_file`` [-].
    colourspace
        Name of the RGB colourspace, recorded [-].
    path
        The file, recorded [-].
    keep_arrays
        Keep the sun mask and the (filled) luminance in the result [-].
    clipped_mask
        (H, W) pixels known to be clipped [bool] (a raw bracket's), or None.
    lens_spread_deg
        How far the lens spreads the sun's disc [°]; a larger "sun" is not the sun.
    colour
        Also report the sun's and the sky's chromaticity and CCT
        (:func:`sun_and_sky_colours`; imports colour-science) [-].

    Returns
    -------
    SkyMeasurement

    Raises
    ------
    PhysicsError
        The upper hemisphere is dark, or the measured illuminance is below
        what the sky alone already gives.
    """
    sky = sky_luminance(rgb, grid, camera_to_xyz=camera_to_xyz)
    sun = detect_sun(sky, grid, threshold=threshold, max_sun_radius_deg=max_sun_radius_deg,
                     lens_spread_deg=lens_spread_deg, clipped_mask=clipped_mask)
    fill = fill_clipped_sun(sky, sun, measured_illuminance=measured_illuminance, format_max=format_max,
                            clipped_mask=clipped_mask)
    parts = integrate_sun_and_sky(sky, sun, fill, grid)
    colours = sun_and_sky_colours(sky, sun, fill, camera_to_xyz) if colour else None
    flux, d = parts.sun, sun.direction_enu
    return SkyMeasurement(
        path=None if path is None else str(path), projection=grid.projection, shape=fill.luminance.shape,
        colourspace=colourspace, up=up, rotate_deg=grid.rotate_deg, fov_deg=grid.fov_deg,
        threshold=float(threshold), sky_reference_luminance=sun.sky_median_luminance,
        total_irradiance_horizontal=fill.total_irradiance_horizontal, sun_found=sun.found,
        sun_zenith_deg=sun.zenith_deg, sun_azimuth_deg=sun.azimuth_deg,
        sun_direction_enu=None if d is None else tuple(float(v) for v in d),
        sun_direction_file=(_file_direction(d, grid.rotate_deg, up)
                            if d is not None and grid.projection == "latlong" else None),
        sun_irradiance_horizontal=flux.irradiance_horizontal, sun_irradiance_normal=flux.irradiance_normal,
        sun_apparent_solid_angle_sr=flux.apparent_solid_angle_sr, sun_region_radius_deg=sun.radius_deg,
        sun_pixels=int(sun.mask.sum()), sun_peak_luminance=flux.peak_luminance,
        sun_centroid_px=flux.centroid_px, sun_background_luminance=sun.background_luminance,
        sky_irradiance_horizontal=parts.sky_irradiance_horizontal,
        sky_solid_angle_sr=parts.sky_solid_angle_sr, sky_mean_luminance=parts.sky_mean_luminance,
        sky_equivalent_luminance=parts.sky_equivalent_luminance, sun_fraction=parts.sun_fraction,
        true_sun_solid_angle_sr=parts.true_sun_solid_angle_sr, sun_luminance=parts.sun_luminance,
        sun_luminance_apparent=parts.sun_luminance_apparent, sun_sky_luminance_ratio=parts.rho,
        sun_sky_luminance_ratio_apparent=parts.rho_apparent,
        sun_sky_luminance_ratio_equivalent=parts.rho_equivalent, sun_clipped=fill.clipped,
        clip_reasons=fill.clip_reasons, measured_illuminance=measured_illuminance,
        sun_fill_factor=fill.fill_factor, hemisphere_coverage=sky.hemisphere_coverage,
        energy_budget_residual=parts.energy_budget_residual,
        warnings=sky.warnings + sun.warnings + fill.warnings + flux.warnings, not_sun=sun.not_sun,
        sun_background_rgb=sun.background_rgb, colours=colours,
        sun_mask=sun.mask if keep_arrays else None, luminance=fill.luminance if keep_arrays else None,
    )


def _file_direction(enu, rotate_deg, up):
    """ENU unit vector → the file's OpenEXR latitude-longitude frame."""
    e, n, u = enu
    az = math.atan2(e, n) - math.radians(rotate_deg)
    horiz = math.hypot(e, n)
    lon = -az  # OpenEXR longitude grows to the left; our azimuth to the right
    x, z, y = horiz * math.sin(lon), horiz * math.cos(lon), u
    if up == "z":
        return (float(x), float(-z), float(y))
    return (float(x), float(y), float(z))


#: The parameters of :func:`check_fisheye` and the ``sunshade sky`` flags that set them.
_FISHEYE_FLAGS = {"projection": "--projection", "fov_deg": "--fov"}


def _panorama_grid(img, projection: str, fov_deg: float, rotate_deg: float) -> SkyGrid:
    """The grid of a read panorama; a latitude-longitude map that is not 2:1 adds a warning to ``img``."""
    h, w = img.height, img.width
    if projection != "latlong":
        try:
            check_fisheye(projection, fov_deg)
        except ValueError as exc:
            raise usage_error(exc, _FISHEYE_FLAGS) from None
        return fisheye_grid(h, w, projection=projection, fov_deg=fov_deg, rotate_deg=rotate_deg)
    if w != 2 * h:
        img.warnings.append(f"a latitude-longitude panorama is normally 2:1; this one is {w}x{h} "
                            "(rows are still taken as equal zenith bands, columns as equal azimuth)")
    return latlong_grid(h, w, rotate_deg=rotate_deg)


#: The narrowest fisheye field of view ``sunshade sky`` takes [deg].
MIN_FISHEYE_FOV_DEG = 1.0


def check_options(projection, fov_deg, threshold, max_sun_radius_deg, rotate_deg=0.0) -> None:
    """The options a user sets, checked before the file is read (the CLI's and the API's)."""
    if projection not in PROJECTIONS:
        raise UsageError(f"--projection must be one of {', '.join(PROJECTIONS)}, got {quote(projection)}")
    if not threshold > 1:
        raise UsageError(f"--threshold must be above 1 (times the sky's median), got {threshold:g}")
    if not max_sun_radius_deg > 0:
        raise UsageError(f"--max-sun-radius must be positive, got {max_sun_radius_deg:g}")
    if projection != "latlong" and not MIN_FISHEYE_FOV_DEG <= fov_deg < 360:
        # Below a degree the image circle's pixels overflow the projection: no lens is that narrow.
        raise UsageError(f"--fov must be in [{MIN_FISHEYE_FOV_DEG:g}, 360) degrees, got {fov_deg:g}")
    if not math.isfinite(rotate_deg):
        raise UsageError(f"--rotate must be a finite number of degrees, got {rotate_deg:g}")


def measure_panorama(path, *, projection: str = "latlong", fov_deg: float = 180.0,
                     up: str | None = None, rotate_deg: float = 0.0, colourspace: str = "sRGB",
                     threshold: float = 1000.0, max_sun_radius_deg: float = 5.0,
                     measured_illuminance: float | None = None, max_megapixels: float = 400.0,
                     keep_arrays: bool = False, return_rgb: bool = False, lens_spread_deg: float = 1.0,
                     colour: bool = False):
    """Read a panorama file and :func:`measure_sky` it.

    Parameters
    ----------
    path
        The panorama (latitude-longitude, or a zenith-looking fisheye).
    projection
        One of :data:`PROJECTIONS`.
    fov_deg
        Fisheye field of view [°].
    up
        "y" or "z" for ``sun_direction_file``; None: the file's
        ``oiio:updirection``, else "y".
    rotate_deg
        Azimuth of the centre column (latitude-longitude) or of the top of the
        frame (fisheye) [°].
    colourspace
        RGB colourspace of the file [-] (default sRGB/BT.709).
    threshold, max_sun_radius_deg, measured_illuminance, keep_arrays
        As :func:`measure_sky` [1], [°], [lx], [-].
    max_megapixels
        Refuse larger frames [MP].
    return_rgb
        Also return the (H, W, 3) RGB and the RGB→XYZ matrix (for plotting and
        rendering) [-].
    lens_spread_deg, colour
        As :func:`measure_sky` [°], [-].

    Returns
    -------
    SkyMeasurement, or (SkyMeasurement, rgb, camera_to_xyz) with ``return_rgb``.
    """
    check_options(projection, fov_deg, threshold, max_sun_radius_deg, rotate_deg)
    img, info = read_panorama(path, colourspace=colourspace, max_megapixels=max_megapixels)
    if up is None:
        up = info["up_direction"] if info["up_direction"] in ("y", "z") else "y"
    if up not in ("y", "z"):
        raise UsageError(f"--up must be y or z, got {quote(up)}")
    grid = _panorama_grid(img, projection, fov_deg, rotate_deg)
    try:
        meas = measure_sky(img.rgb, grid, camera_to_xyz=img.camera_to_xyz, threshold=threshold,
                           max_sun_radius_deg=max_sun_radius_deg,
                           measured_illuminance=measured_illuminance, format_max=info["format_max"],
                           up=up, colourspace=colourspace, path=path, keep_arrays=keep_arrays,
                           lens_spread_deg=lens_spread_deg, colour=colour)
    except PhysicsError as exc:
        if exc.path is not None:
            raise
        raise PhysicsError(exc.message, path=path) from None  # the message names the file
    if img.warnings:
        meas = replace(meas, warnings=tuple(img.warnings) + meas.warnings)
    if return_rgb:
        return meas, img.rgb, img.camera_to_xyz
    return meas
