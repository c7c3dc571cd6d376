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
   general sky (the clear sky of :func:`cie_clear_sky_luminance`).
.. [5] OpenEXR, ``ImfEnvmap.h``: latitude-longitude map directions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from sunshade._version import __version__
from sunshade.errors import PhysicsError, UsageError
from sunshade.image.colorimetry import SRGB_TO_XYZ
from sunshade.io.panorama import read_panorama
from sunshade.io.rows import json_safe
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.physics.skygrid import PROJECTIONS, SkyGrid, fisheye_grid, latlong_grid

__all__ = [
    "JSON_KEYS",
    "cie_clear_sky_luminance",
    "SkyMeasurement",
    "measure_sky",
    "measure_panorama",
    "measurement_to_dict",
]


#: Keys every ``sky --json`` object has.
JSON_KEYS = (
    "sun_found", "sun_zenith_deg", "sun_azimuth_deg", "sun_irradiance_horizontal",
    "sun_irradiance_normal", "sky_irradiance_horizontal", "total_irradiance_horizontal",
    "sun_fraction", "sky_mean_luminance", "sky_equivalent_luminance",
    "sun_sky_luminance_ratio", "sun_sky_luminance_ratio_apparent",
    "sun_sky_luminance_ratio_equivalent", "sun_apparent_solid_angle_sr", "sun_clipped",
)


def cie_clear_sky_luminance(zenith, gamma, sun_zenith, *, zenith_luminance: float = 1.0):
    r"""CIE standard clear sky (type 12): relative luminance of a sky element.

    .. math:: L = L_z \frac{(0.91 + 10 e^{-3\gamma} + 0.45\cos^2\gamma)
              (1 - e^{-0.32/\cos\theta})}{(0.91 + 10 e^{-3\theta_s} +
              0.45\cos^2\theta_s)(1 - e^{-0.32})}

    Parameters
    ----------
    zenith
        Zenith angle of the element [rad], below π/2 (0 returned at and below
        the horizon).
    gamma
        Angle between the element and the sun [rad].
    sun_zenith
        Solar zenith angle [rad].
    zenith_luminance
        :math:`L_z` [cd m⁻²].

    Returns
    -------
    numpy.ndarray
        Luminance [cd m⁻²].

    Examples
    --------
    >>> float(cie_clear_sky_luminance(0.3, 0.3, 0.3) / cie_clear_sky_luminance(0.0, 0.3, 0.3))
    1.0
    """
    zenith = np.asarray(zenith, dtype=np.float64)
    gamma = np.asarray(gamma, dtype=np.float64)

    def indicatrix(g):
        return 0.91 + 10.0 * np.exp(-3.0 * g) + 0.45 * np.cos(g) ** 2

    c = np.cos(zenith)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        gradation = np.where(c > 0, -np.expm1(-0.32 / np.where(c > 0, c, 1.0)), 0.0)
    norm = indicatrix(sun_zenith) * -math.expm1(-0.32)
    return zenith_luminance * indicatrix(gamma) * gradation / norm


@dataclass(frozen=True)
class SkyMeasurement:
    """The sun and the sky of one panorama (all in the panorama's units).

    Irradiances are on a horizontal plane unless named ``_normal``; ρ values
    are :math:`L_{sun}/L_{sky}` with three choices spelt out in
    :func:`measurement_to_dict`.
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
    sun_mask: np.ndarray | None = field(default=None, repr=False, compare=False)
    luminance: np.ndarray | None = field(default=None, repr=False, compare=False)


def _weighted_median(values, weights):
    order = np.argsort(values, kind="stable")
    c = np.cumsum(weights[order])
    return float(values[order][min(np.searchsorted(c, 0.5 * c[-1]), values.size - 1)])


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


def measure_sky(rgb, grid: SkyGrid, *, camera_to_xyz=None, threshold: float = 1000.0,
                max_sun_radius_deg: float = 5.0, measured_illuminance: float | None = None,
                format_max: float | None = None, up: str = "y", colourspace: str = "sRGB",
                path=None, keep_arrays: bool = False) -> SkyMeasurement:
    r"""Split a panorama into sun and sky and integrate both exactly.

    Parameters
    ----------
    rgb
        (H, W, 3) scene-linear RGB, or (H, W) luminance [panorama units].
    grid
        Its :class:`SkyGrid`.
    camera_to_xyz
        (3, 3) RGB→XYZ matrix (default linear sRGB/BT.709).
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
        Largest value the file's pixel type holds (clip detection).

    Returns
    -------
    SkyMeasurement

    Raises
    ------
    PhysicsError
        The upper hemisphere is dark, or the measured illuminance is below
        what the sky alone already gives.
    """
    m = np.asarray(SRGB_TO_XYZ if camera_to_xyz is None else camera_to_xyz, dtype=np.float64)
    rgb = np.asarray(rgb)
    if rgb.ndim == 2:
        lum = rgb.astype(np.float64)
        rgb3 = None
    else:
        rgb3 = rgb
        # Channel by channel into float64: no float64 copy of the whole RGB frame.
        lum = np.multiply(rgb[..., 0], m[1, 0], dtype=np.float64)
        lum += np.multiply(rgb[..., 1], m[1, 1], dtype=np.float64)
        lum += np.multiply(rgb[..., 2], m[1, 2], dtype=np.float64)
    if lum.shape != grid.shape:
        raise UsageError(f"panorama is {lum.shape[1]}x{lum.shape[0]} but the grid is "
                         f"{grid.shape[1]}x{grid.shape[0]}")
    warnings: list[str] = []
    finite = np.isfinite(lum)
    if not finite.all():
        warnings.append(f"{int((~finite).sum())} non-finite pixels treated as 0")
        lum = np.where(finite, lum, 0.0)
    if (lum < 0).any():
        n = int((lum < 0).sum())
        warnings.append(f"{n} pixels with negative luminance (out-of-gamut RGB) kept as they are")
    om_up = np.asarray(grid.upper_solid_angle, dtype=np.float64)
    cw = np.asarray(grid.cosine_weight, dtype=np.float64)
    om = np.asarray(grid.solid_angle, dtype=np.float64)
    upper = om_up > 0
    if not upper.any() or not (lum[upper] > 0).any():
        raise PhysicsError("the upper hemisphere of the panorama is black: nothing to measure; "
                           "check the file and --projection/--up")
    coverage = float(om_up.sum() / (2 * np.pi))
    if coverage < 0.999:
        warnings.append(f"the image covers {100 * coverage:.1f} % of the upper hemisphere's solid "
                        "angle: the sky outside the field of view is missing from E_sky")
    ref = _weighted_median(lum[upper], om_up[upper])
    if not ref > 0:
        ref = float(np.mean(lum[upper][lum[upper] > 0]))
    total = float(np.sum(lum * cw))

    # ---- sun detection
    wrap = grid.projection == "latlong"
    cand = upper & (lum > threshold * ref)
    sun_mask = np.zeros(lum.shape, dtype=bool)
    sun_dir = None
    radius = None
    if cand.any():
        from scipy import ndimage

        labels, n = _label(cand, wrap)
        ids = np.unique(labels[cand])
        peaks = dict(zip(ids.tolist(), np.atleast_1d(ndimage.maximum(lum, labels, ids)).tolist()))
        limit = max(float(max_sun_radius_deg), 3 * np.rad2deg(grid.pixel_pitch_rad))
        # The few brightest candidates: a sun is among them or there is none.
        for rank, i in enumerate(sorted(peaks, key=peaks.get, reverse=True)[:20]):
            region = labels == i
            wts = (lum * om)[region]
            dr = grid.directions_at(region)
            d = (dr * wts[:, None]).sum(axis=0)
            norm = np.linalg.norm(d)
            if not norm > 0:
                continue
            d = d / norm
            ang = np.rad2deg(np.arccos(np.clip(dr @ d, -1.0, 1.0)))
            if ang.max() <= limit:
                sun_mask, sun_dir, radius = region, d, float(ang.max())
                if rank:
                    warnings.append(f"{rank} brighter region(s) above the threshold are not compact "
                                    f"(wider than {limit:.3g}° around their centre) and were taken as sky")
                break
        else:
            warnings.append(f"the bright regions above {threshold:g} x the sky's median are not compact "
                            f"(wider than {limit:.3g}°): no sun found (overcast, or lower --threshold?)")
    else:
        warnings.append(f"no pixel of the upper hemisphere exceeds {threshold:g} x the sky's median "
                        f"luminance ({ref:.4g}): no direct sun in this panorama")
    found = sun_dir is not None

    # ---- clipping and the measured-illuminance fill
    reasons: list[str] = []
    fill = None
    if found and rgb3 is not None:
        sky_px = upper & ~sun_mask
        rs = rgb3[sky_px]
        sky_neutral = float(np.mean((rs[:, 0] == rs[:, 1]) & (rs[:, 1] == rs[:, 2]))) if rs.size else 1.0
        reasons = _clip_reasons(rgb3[sun_mask].astype(np.float64), lum[sun_mask], format_max, sky_neutral)
    elif found:
        vals = lum[sun_mask]
        flat = int(np.count_nonzero(vals >= (1 - 2e-3) * vals.max()))
        if flat >= 3:
            reasons.append(f"flat top: {flat} pixels within 0.2 % of the peak")
    clipped = bool(reasons)
    if measured_illuminance is not None:
        if not (measured_illuminance > 0 and math.isfinite(measured_illuminance)):
            raise UsageError(f"--measured-illuminance must be a positive number of lux, got "
                             f"{measured_illuminance!r}")
        if not found:
            raise PhysicsError("--measured-illuminance fills the sun's disc, but no sun was found "
                               "in the panorama")
        disc = sun_mask & (lum >= 0.5 * lum[sun_mask].max())
        e_disc = float(np.sum((lum * cw)[disc]))
        fill = 1.0 + (measured_illuminance - total) / e_disc
        if not fill > 0:
            raise PhysicsError(
                f"the measured illuminance {measured_illuminance:g} lx is below what the panorama's sky "
                f"already gives without the sun's disc ({total - e_disc:.6g}): the panorama is not "
                "calibrated in cd/m^2 or the measurement is of another moment")
        if fill < 1:
            warnings.append(f"--measured-illuminance lowers the sun's disc (x{fill:.4g}): the panorama "
                            "reads more than the meter; check its calibration")
        lum = np.where(disc, lum * fill, lum)
        total = float(np.sum(lum * cw))
    elif clipped:
        warnings.append("the sun looks clipped (" + "; ".join(reasons) + "): E_sun and rho are lower "
                        "bounds; give --measured-illuminance LUX (a meter reading at the camera) "
                        "to fill the sun's disc")

    # ---- integrals
    sky_px = upper & ~sun_mask
    e_sky = float(np.sum((lum * cw)[sky_px]))
    om_sky = float(np.sum(om_up[sky_px]))
    l_mean = float(np.sum((lum * om_up)[sky_px]) / om_sky) if om_sky > 0 else math.nan
    l_eq = e_sky / math.pi
    omega_true = float(true_sun_solid_angle())
    if found:
        e_sun_h = float(np.sum((lum * cw)[sun_mask]))
        cosg = np.clip(grid.directions_at(sun_mask) @ sun_dir, 0.0, 1.0)
        e_sun_n = float(np.sum((lum * om)[sun_mask] * cosg))
        om_app = float(np.sum(om[sun_mask]))
        l_sun = e_sun_n / omega_true
        l_sun_app = e_sun_n / om_app
        zen = float(np.rad2deg(np.arccos(np.clip(sun_dir[2], -1, 1))))
        az = float(np.mod(np.rad2deg(np.arctan2(sun_dir[0], sun_dir[1])), 360.0))
        if zen > 89.0:
            warnings.append(f"the sun is at the horizon (zenith {zen:.2f}°): the shadow method's "
                            "cos(zenith) makes Omega ill-conditioned")
        ii, jj = np.nonzero(sun_mask)
        w = lum[sun_mask] * om[sun_mask]
        cy = float(np.sum(ii * w) / w.sum()) + 0.5
        if wrap:
            ang = 2 * np.pi * (jj + 0.5) / lum.shape[1]
            cx = float(np.mod(np.arctan2(np.sum(np.sin(ang) * w), np.sum(np.cos(ang) * w)), 2 * np.pi)
                       / (2 * np.pi) * lum.shape[1])
        else:
            cx = float(np.sum(jj * w) / w.sum()) + 0.5
        rho = l_sun / l_mean if l_mean > 0 else None
        rho_app = l_sun_app / l_mean if l_mean > 0 else None
        rho_eq = l_sun / l_eq if l_eq > 0 else None
        d_file = _file_direction(sun_dir, grid.rotate_deg, up) if grid.projection == "latlong" else None
        peak = float(lum[sun_mask].max())
        if np.sum(sun_mask) <= 2:
            warnings.append("the sun covers only 1-2 pixels: its direction is quantised to the pixel grid")
    else:
        e_sun_h = e_sun_n = om_app = 0.0
        l_sun = l_sun_app = rho = rho_app = rho_eq = None
        zen = az = None
        cx = cy = None
        d_file = None
        peak = None
    residual = (e_sun_h + e_sky - total) / total if total else 0.0
    return SkyMeasurement(
        path=None if path is None else str(path), projection=grid.projection, shape=lum.shape,
        colourspace=colourspace, up=up, rotate_deg=grid.rotate_deg, fov_deg=grid.fov_deg,
        threshold=float(threshold), sky_reference_luminance=ref,
        total_irradiance_horizontal=total, sun_found=found,
        sun_zenith_deg=zen, sun_azimuth_deg=az,
        sun_direction_enu=None if sun_dir is None else tuple(float(v) for v in sun_dir),
        sun_direction_file=d_file,
        sun_irradiance_horizontal=e_sun_h, sun_irradiance_normal=e_sun_n,
        sun_apparent_solid_angle_sr=om_app, sun_region_radius_deg=radius,
        sun_pixels=int(sun_mask.sum()), sun_peak_luminance=peak,
        sun_centroid_px=None if cx is None else (cx, cy),
        sky_irradiance_horizontal=e_sky, sky_solid_angle_sr=om_sky, sky_mean_luminance=l_mean,
        sky_equivalent_luminance=l_eq, sun_fraction=e_sun_h / total if total else math.nan,
        true_sun_solid_angle_sr=omega_true, sun_luminance=l_sun, sun_luminance_apparent=l_sun_app,
        sun_sky_luminance_ratio=rho, sun_sky_luminance_ratio_apparent=rho_app,
        sun_sky_luminance_ratio_equivalent=rho_eq, sun_clipped=clipped, clip_reasons=tuple(reasons),
        measured_illuminance=measured_illuminance, sun_fill_factor=fill,
        hemisphere_coverage=coverage, energy_budget_residual=float(residual),
        warnings=tuple(warnings),
        sun_mask=sun_mask if keep_arrays else None, luminance=lum if keep_arrays else None,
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


def measure_panorama(path, *, projection: str = "latlong", fov_deg: float = 180.0,
                     up: str | None = None, rotate_deg: float = 0.0, colourspace: str = "sRGB",
                     threshold: float = 1000.0, max_sun_radius_deg: float = 5.0,
                     measured_illuminance: float | None = None, max_megapixels: float = 400.0,
                     keep_arrays: bool = False, return_rgb: bool = False):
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
    return_rgb
        Also return the (H, W, 3) RGB and the RGB→XYZ matrix (for plotting and
        rendering).

    Returns
    -------
    SkyMeasurement, or (SkyMeasurement, rgb, camera_to_xyz) with ``return_rgb``.
    """
    if projection not in PROJECTIONS:
        raise UsageError(f"--projection must be one of {', '.join(PROJECTIONS)}, got {projection!r}")
    img, info = read_panorama(path, colourspace=colourspace, max_megapixels=max_megapixels)
    h, w = img.height, img.width
    if up is None:
        up = info["up_direction"] if info["up_direction"] in ("y", "z") else "y"
    if up not in ("y", "z"):
        raise UsageError(f"--up must be y or z, got {up!r}")
    if projection == "latlong":
        if w != 2 * h:
            img.warnings.append(f"a latitude-longitude panorama is normally 2:1; this one is {w}x{h} "
                                "(rows are still taken as equal zenith bands, columns as equal azimuth)")
        grid = latlong_grid(h, w, rotate_deg=rotate_deg)
    else:
        grid = fisheye_grid(h, w, projection=projection, fov_deg=fov_deg, rotate_deg=rotate_deg)
    meas = measure_sky(img.rgb, grid, camera_to_xyz=img.camera_to_xyz, threshold=threshold,
                       max_sun_radius_deg=max_sun_radius_deg,
                       measured_illuminance=measured_illuminance, format_max=info["format_max"],
                       up=up, colourspace=colourspace, path=path, keep_arrays=keep_arrays)
    if img.warnings:
        from dataclasses import replace

        meas = replace(meas, warnings=tuple(img.warnings) + meas.warnings)
    if return_rgb:
        return meas, img.rgb, img.camera_to_xyz
    return meas


def measurement_to_dict(m: SkyMeasurement) -> dict:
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
        "path": m.path,
        "projection": m.projection,
        "width": m.shape[1],
        "height": m.shape[0],
        "colourspace": m.colourspace,
        "up": m.up,
        "rotate_deg": m.rotate_deg,
        "azimuth_convention": ("clockwise seen from above, from the panorama's centre column "
                               "(fisheye: from the top of the frame) plus rotate_deg; a compass "
                               "bearing when rotate_deg is the centre column's bearing"),
        "units": "the panorama's own: luminance in file units, irradiance in file units x sr "
                 "(cd/m^2 and lx when calibrated)",
        "threshold_over_sky_median": m.threshold,
        "sky_median_luminance": m.sky_reference_luminance,
        "sun_found": m.sun_found,
        "sun_zenith_deg": m.sun_zenith_deg,
        "sun_elevation_deg": None if m.sun_zenith_deg is None else 90.0 - m.sun_zenith_deg,
        "sun_azimuth_deg": m.sun_azimuth_deg,
        "sun_direction_enu": m.sun_direction_enu,
        "sun_direction_file": m.sun_direction_file,
        "sun_centroid_px": m.sun_centroid_px,
        "sun_pixels": m.sun_pixels,
        "sun_peak_luminance": m.sun_peak_luminance,
        "sun_irradiance_horizontal": m.sun_irradiance_horizontal,
        "sun_irradiance_normal": m.sun_irradiance_normal,
        "sun_apparent_solid_angle_sr": m.sun_apparent_solid_angle_sr,
        "sun_apparent_solid_angle_note": "upper bound on the sun's size, set by the pixel size and "
                                         "the lens's spread, not the sun's 6.8e-5 sr",
        "sun_region_radius_deg": m.sun_region_radius_deg,
        "sky_irradiance_horizontal": m.sky_irradiance_horizontal,
        "total_irradiance_horizontal": m.total_irradiance_horizontal,
        "energy_budget_residual": m.energy_budget_residual,
        "sun_fraction": m.sun_fraction,
        "sky_mean_luminance": m.sky_mean_luminance,
        "sky_equivalent_luminance": m.sky_equivalent_luminance,
        # 1 for a uniform sky; how far the seed's E_sky = pi L_sky is off for this one.
        "sky_uniformity": (m.sky_equivalent_luminance / m.sky_mean_luminance
                           if m.sky_mean_luminance else None),
        "sky_solid_angle_sr": m.sky_solid_angle_sr,
        "true_sun_solid_angle_sr": m.true_sun_solid_angle_sr,
        "sun_luminance": m.sun_luminance,
        "sun_luminance_apparent": m.sun_luminance_apparent,
        "sun_sky_luminance_ratio": m.sun_sky_luminance_ratio,
        "sun_sky_luminance_ratio_apparent": m.sun_sky_luminance_ratio_apparent,
        "sun_sky_luminance_ratio_equivalent": m.sun_sky_luminance_ratio_equivalent,
        "sun_clipped": m.sun_clipped,
        "clip_reasons": list(m.clip_reasons),
        "measured_illuminance_lux": m.measured_illuminance,
        "sun_fill_factor": m.sun_fill_factor,
        "hemisphere_coverage": m.hemisphere_coverage,
        "warnings": list(m.warnings),
        "version": __version__,
    }
    if m.projection != "latlong":
        out["fov_deg"] = m.fov_deg
    return json_safe(out)
