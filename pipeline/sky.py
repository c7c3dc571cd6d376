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

import argparse
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.errors import PhysicsError, UsageError

__all__ = [
    "PROJECTIONS",
    "SkyGrid",
    "SkyMeasurement",
    "latlong_band_edges",
    "latlong_solid_angles",
    "latlong_cosine_weights",
    "latlong_grid",
    "fisheye_grid",
    "cie_clear_sky_luminance",
    "read_panorama",
    "measure_sky",
    "measure_panorama",
    "measurement_to_dict",
    "format_measurement",
    "plot_measurement",
    "JSON_KEYS",
    "add_parser",
    "run",
]

#: ``latlong`` (equirectangular) and the fisheye projections r(θ).
PROJECTIONS = ("latlong", "equidistant", "equisolid", "stereographic")

#: Keys every ``sky --json`` object has.
JSON_KEYS = (
    "sun_found", "sun_zenith_deg", "sun_azimuth_deg", "sun_irradiance_horizontal",
    "sun_irradiance_normal", "sky_irradiance_horizontal", "total_irradiance_horizontal",
    "sun_fraction", "sky_mean_luminance", "sky_equivalent_luminance",
    "sun_sky_luminance_ratio", "sun_sky_luminance_ratio_apparent",
    "sun_sky_luminance_ratio_equivalent", "sun_apparent_solid_angle_sr", "sun_clipped",
)

_HALF_MAX = 65504.0


# --------------------------------------------------------------------------- geometry


def latlong_band_edges(height: int) -> np.ndarray:
    """Zenith angles of the row edges of a latitude-longitude panorama [rad].

    Parameters
    ----------
    height
        Number of rows :math:`H` [px], ≥ 1.

    Returns
    -------
    numpy.ndarray
        (H + 1,) float64, :math:`\\theta_i = i\\pi/H`, 0 (zenith) to π (nadir).
    """
    if int(height) != height or height < 1:
        raise ValueError(f"height must be a positive integer, got {height!r}")
    return np.arange(int(height) + 1, dtype=np.float64) * (np.pi / int(height))


def _cos_difference(a, b):
    # cos a − cos b = 2 sin((a+b)/2) sin((b−a)/2): no cancellation for thin bands.
    return 2.0 * np.sin(0.5 * (a + b)) * np.sin(0.5 * (b - a))


def _sin2_difference(a, b):
    # sin²b − sin²a = sin(b−a) sin(b+a).
    return np.sin(b - a) * np.sin(b + a)


def latlong_solid_angles(height: int, width: int, *, upper_only: bool = False) -> np.ndarray:
    r"""Exact solid angle of one pixel of each row [sr].

    :math:`\Omega_{row} = \Delta\phi\,(\cos\theta_t - \cos\theta_b)` with
    :math:`\Delta\phi = 2\pi/W`: the band integral of :math:`\sin\theta\,
    d\theta\,d\phi`, so the rows sum to :math:`4\pi` (and the upper rows to
    :math:`2\pi`) to rounding error at any resolution.

    Parameters
    ----------
    height, width
        Panorama size [px].
    upper_only
        Keep only the part of each row above the horizon (a row that
        straddles it, for an odd height, counts its upper half).

    Returns
    -------
    numpy.ndarray
        (H,) float64 [sr].

    Examples
    --------
    >>> float(latlong_solid_angles(7, 14).sum() * 14 / (4 * np.pi))
    1.0
    """
    edges = latlong_band_edges(height)
    top, bottom = edges[:-1], edges[1:]
    if upper_only:
        top, bottom = np.minimum(top, np.pi / 2), np.minimum(bottom, np.pi / 2)
    return (2.0 * np.pi / width) * _cos_difference(top, bottom)


def latlong_cosine_weights(height: int, width: int) -> np.ndarray:
    r"""Exact :math:`\int_{pixel}\cos\theta\,d\omega` of one pixel of each row [sr].

    :math:`\Delta\phi\,(\sin^2\theta_b - \sin^2\theta_t)/2` over the part of
    the row above the horizon (0 below): the irradiance a pixel of luminance
    :math:`L` gives a horizontal plane is :math:`L` times this weight, and a
    uniform sky gives exactly :math:`\pi L`.

    Parameters
    ----------
    height, width
        Panorama size [px].

    Returns
    -------
    numpy.ndarray
        (H,) float64 [sr].

    Examples
    --------
    >>> float(latlong_cosine_weights(16, 32).sum() * 32 / np.pi)
    1.0
    """
    edges = np.minimum(latlong_band_edges(height), np.pi / 2)
    return (np.pi / width) * _sin2_difference(edges[:-1], edges[1:])


def _enu(zenith, azimuth):
    s = np.sin(zenith)
    return np.stack([s * np.sin(azimuth), s * np.cos(azimuth), np.cos(zenith)], axis=-1)


@dataclass(frozen=True)
class SkyGrid:
    """Per-pixel geometry of a panorama.

    Attributes
    ----------
    projection
        One of :data:`PROJECTIONS`.
    zenith, azimuth
        (H, W) direction of each pixel centre [rad] (azimuth clockwise from
        the azimuth origin seen from above; NaN outside a fisheye's circle).
    solid_angle
        (H, W) solid angle of each pixel [sr].
    upper_solid_angle
        (H, W) part of it above the horizon [sr].
    cosine_weight
        (H, W) :math:`\\int\\max(\\cos\\theta, 0)\\,d\\omega` over the pixel [sr].
    rotate_deg
        Azimuth of the azimuth origin [°].
    fov_deg
        Fisheye field of view [°] (360 for a latitude-longitude panorama).
    """

    projection: str
    zenith: np.ndarray
    azimuth: np.ndarray
    solid_angle: np.ndarray
    upper_solid_angle: np.ndarray
    cosine_weight: np.ndarray
    rotate_deg: float = 0.0
    fov_deg: float = 360.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.solid_angle.shape

    @property
    def directions(self) -> np.ndarray:
        """(H, W, 3) unit vectors (east, north, up) of the pixel centres."""
        return _enu(self.zenith, self.azimuth)

    def directions_at(self, mask) -> np.ndarray:
        """(n, 3) unit vectors of the pixels where ``mask`` is True (no full-frame array)."""
        return _enu(np.asarray(self.zenith)[mask], np.asarray(self.azimuth)[mask])

    @property
    def pixel_pitch_rad(self) -> float:
        """Angular size of a pixel near the horizon / image centre [rad]."""
        if self.projection == "latlong":
            return float(np.pi / self.shape[0])
        return float(np.deg2rad(self.fov_deg) / min(self.shape))


def latlong_grid(height: int, width: int, *, rotate_deg: float = 0.0) -> SkyGrid:
    """The :class:`SkyGrid` of a latitude-longitude panorama.

    Parameters
    ----------
    height, width
        Size [px]; any aspect is accepted (2:1 is the usual one).
    rotate_deg
        Azimuth of the centre column [°] (its compass bearing, for compass
        azimuths).
    """
    edges = latlong_band_edges(height)
    zen_row = 0.5 * (edges[:-1] + edges[1:])
    az_col = np.deg2rad(rotate_deg) + (np.arange(width) + 0.5) * (2 * np.pi / width) - np.pi
    az_col = np.mod(az_col, 2 * np.pi)
    shape = (height, width)

    def rows(v):
        return np.broadcast_to(np.asarray(v, dtype=np.float64)[:, None], shape)

    return SkyGrid(
        projection="latlong",
        zenith=rows(zen_row),
        azimuth=np.broadcast_to(az_col[None, :], shape),
        solid_angle=rows(latlong_solid_angles(height, width)),
        upper_solid_angle=rows(latlong_solid_angles(height, width, upper_only=True)),
        cosine_weight=rows(latlong_cosine_weights(height, width)),
        rotate_deg=float(rotate_deg),
    )


def _fisheye_theta(r, projection, R, half_fov):
    """Zenith angle of radius r [px] and the Jacobian dω/dA [sr px⁻²]."""
    if projection == "equidistant":
        f = R / half_fov
        theta = r / f
        with np.errstate(invalid="ignore", divide="ignore"):
            jac = np.where(theta > 1e-12, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0) / f ** 2
    elif projection == "equisolid":
        f = R / (2 * np.sin(half_fov / 2))
        theta = 2 * np.arcsin(np.clip(r / (2 * f), 0.0, 1.0))
        jac = np.full_like(theta, 1.0 / f ** 2)  # equal-area: dω = dA / f²
    elif projection == "stereographic":
        f = R / (2 * np.tan(half_fov / 2))
        theta = 2 * np.arctan(r / (2 * f))
        jac = np.cos(theta / 2) ** 4 / f ** 2
    else:
        raise UsageError(f"unknown projection {projection!r}; choose one of {', '.join(PROJECTIONS)}")
    return theta, jac


def fisheye_grid(height: int, width: int, *, projection: str, fov_deg: float = 180.0,
                 rotate_deg: float = 0.0, nodes: int = 6, edge_subdivisions: int = 48) -> SkyGrid:
    r"""The :class:`SkyGrid` of a zenith-looking fisheye image.

    The image circle is inscribed in the frame (radius :math:`R` = half the
    shorter side, centred) and spans ``fov_deg``.  Each pixel's solid angle
    is :math:`\iint_{pixel} d\omega/dA\,dA` with the projection's Jacobian
    (equidistant :math:`\sin\theta/(\theta f^2)`, equisolid :math:`1/f^2`,
    stereographic :math:`\cos^4(\theta/2)/f^2`), by ``nodes``² Gauss-Legendre
    points inside the circle and a ``edge_subdivisions``² midpoint grid on
    the pixels the circle cuts.

    Parameters
    ----------
    height, width
        Frame size [px].
    projection
        ``equidistant`` (r = fθ), ``equisolid`` (r = 2f sin θ/2) or
        ``stereographic`` (r = 2f tan θ/2).
    fov_deg
        Full field of view across the image circle [°], in (0, 360).
    rotate_deg
        Azimuth of the top of the frame [°].
    """
    if projection not in PROJECTIONS[1:]:
        raise UsageError(f"--projection {projection!r} is not a fisheye projection; choose one of "
                         f"{', '.join(PROJECTIONS[1:])}")
    if not (0 < fov_deg < 360) or (projection == "stereographic" and fov_deg >= 360):
        raise UsageError(f"--fov must be in (0, 360) degrees, got {fov_deg:g}")
    if projection == "equisolid" and fov_deg > 359:
        raise UsageError("--fov of an equisolid fisheye must be below 360 degrees")
    R = min(height, width) / 2.0
    cx, cy = width / 2.0, height / 2.0
    half = np.deg2rad(fov_deg) / 2
    shape = (height, width)
    x = np.arange(width) + 0.5 - cx
    y = np.arange(height) + 0.5 - cy
    X, Y = np.meshgrid(x, y)
    rc = np.hypot(X, Y)
    zen, _ = _fisheye_theta(np.minimum(rc, R), projection, R, half)
    az = np.mod(np.arctan2(-X, -Y) + np.deg2rad(rotate_deg), 2 * np.pi)
    # Pixels wholly inside / cut by the circle: corner radii bound the pixel's radii.
    ax, ay = np.abs(X), np.abs(Y)
    r_near = np.hypot(np.maximum(ax - 0.5, 0), np.maximum(ay - 0.5, 0))
    r_far = np.hypot(ax + 0.5, ay + 0.5)
    full = r_far <= R
    cut = (r_near < R) & ~full
    # A cut pixel whose centre lies outside the circle looks along the rim.
    zen = np.where(full | cut, zen, np.nan)
    az = np.where(full | cut, az, np.nan)
    omega = np.zeros(shape)
    upper = np.zeros(shape)
    cosw = np.zeros(shape)

    def integrate(mask, offs, wts, clip):
        idx = np.nonzero(mask)
        if idx[0].size == 0:
            return
        for start in range(0, idx[0].size, 20000):
            ii, jj = idx[0][start:start + 20000], idx[1][start:start + 20000]
            px = X[ii, jj][:, None, None] + offs[None, :, None]
            py = Y[ii, jj][:, None, None] + offs[None, None, :]
            r = np.hypot(px, py)
            theta, jac = _fisheye_theta(np.minimum(r, R), projection, R, half)
            w = jac * wts[None, :, None] * wts[None, None, :]
            if clip:
                w = np.where(r <= R, w, 0.0)
            above = theta < np.pi / 2
            omega[ii, jj] = w.sum(axis=(1, 2))
            upper[ii, jj] = np.where(above, w, 0.0).sum(axis=(1, 2))
            cosw[ii, jj] = np.where(above, w * np.cos(theta), 0.0).sum(axis=(1, 2))

    g, gw = np.polynomial.legendre.leggauss(int(nodes))
    integrate(full, 0.5 * g, 0.5 * gw, clip=False)
    m = int(edge_subdivisions)
    mid = (np.arange(m) + 0.5) / m - 0.5
    integrate(cut, mid, np.full(m, 1.0 / m), clip=True)
    return SkyGrid(projection=projection, zenith=zen, azimuth=az, solid_angle=omega,
                   upper_solid_angle=upper, cosine_weight=cosw, rotate_deg=float(rotate_deg),
                   fov_deg=float(fov_deg))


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


# --------------------------------------------------------------------------- reading


def read_panorama(path, *, colourspace: str = "sRGB", max_megapixels: float = 400.0):
    """Read a panorama's level-0 RGB and the header facts the sky needs.

    Parameters
    ----------
    path
        HDR, EXR (a mip-mapped environment map is read at level 0), TIFF or PFM.
    colourspace
        RGB colourspace of the file (colour-science name; "sRGB" = BT.709).

    Returns
    -------
    tuple
        (:class:`pipeline.decode.Image`, dict with ``format`` (pixel type),
        ``up_direction`` ("y", "z" or None), ``format_max`` (largest value the
        pixel type holds, None for 32-bit float / RGBE), ``texture_format``).
    """
    from pipeline.decode import read_image

    img = read_image(path, max_megapixels=max_megapixels, colourspace=colourspace)
    info = {"format": None, "up_direction": None, "format_max": None, "texture_format": None}
    try:
        import OpenImageIO as oiio

        inp = oiio.ImageInput.open(str(path))
        if inp is not None:
            try:
                spec = inp.spec()
                info["format"] = str(spec.format)
                up = spec.getattribute("oiio:updirection")
                info["up_direction"] = str(up).lower() if up else None
                tf = spec.getattribute("textureformat")
                info["texture_format"] = str(tf) if tf else None
            finally:
                inp.close()
    except ImportError:  # read_image already needed OpenImageIO; keep the header optional
        pass
    if img.clip_level is not None:
        info["format_max"] = float(img.clip_level)
    elif info["format"] == "half":
        info["format_max"] = _HALF_MAX
    if img.kind == "display":
        img.warnings.append(f"{Path(path).name} is display-referred: a panorama for sky radiometry "
                            "must be scene-linear HDR (EXR or Radiance HDR)")
    return img, info


# --------------------------------------------------------------------------- measurement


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
    from pipeline.decode import SRGB_TO_XYZ
    from pipeline.radiometry import true_sun_solid_angle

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


# --------------------------------------------------------------------------- output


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
    from pipeline.report import _clean
    from pipeline import __version__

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
    return _clean(out)


def _g(x, digits=4):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"


def format_measurement(m: SkyMeasurement) -> str:
    """The human-readable summary of ``sunshade sky``."""
    rows = [("panorama", f"{m.path} ({m.shape[1]}x{m.shape[0]} {m.projection}, {m.colourspace})")]
    if m.sun_found:
        rows.append(("sun", f"zenith {m.sun_zenith_deg:.2f}° (elevation {90 - m.sun_zenith_deg:.2f}°), "
                            f"azimuth {m.sun_azimuth_deg:.2f}°; {m.sun_pixels} px within "
                            f"{m.sun_region_radius_deg:.2f}°"))
        rows.append(("E_sun", f"{_g(m.sun_irradiance_horizontal)} horizontal, "
                              f"{_g(m.sun_irradiance_normal)} normal to the sun"))
        rows.append(("apparent sun", f"{_g(m.sun_apparent_solid_angle_sr)} sr (an upper bound set by "
                                     f"the pixels and the lens; the sun is {_g(m.true_sun_solid_angle_sr)} sr)"))
    else:
        rows.append(("sun", "not found"))
    rows.append(("E_sky", f"{_g(m.sky_irradiance_horizontal)} horizontal; mean L_sky "
                          f"{_g(m.sky_mean_luminance)}, E_sky/pi {_g(m.sky_equivalent_luminance)}"))
    if m.sky_mean_luminance:
        rows.append(("sky uniformity", f"E_sky / (pi mean L_sky) = "
                                       f"{m.sky_equivalent_luminance / m.sky_mean_luminance:.3f} "
                                       "(1 for the uniform sky the seed assumes)"))
    rows.append(("E_total", f"{_g(m.total_irradiance_horizontal)}; sun share "
                            f"{100 * m.sun_fraction:.1f} %"))
    if m.sun_found:
        rows.append(("rho = L_sun/L_sky", f"{_g(m.sun_sky_luminance_ratio)} (true Omega), "
                                           f"{_g(m.sun_sky_luminance_ratio_apparent)} (apparent Omega), "
                                           f"{_g(m.sun_sky_luminance_ratio_equivalent)} (true Omega, "
                                           "L_sky = E_sky/pi: use with solve)"))
    if m.sun_clipped:
        rows.append(("clipped", "; ".join(m.clip_reasons)))
    if m.sun_fill_factor is not None:
        rows.append(("sun disc fill", f"x{m.sun_fill_factor:.4g} to match {m.measured_illuminance:g} lx"))
    width = max(len(k) for k, _ in rows)
    lines = ["sunshade sky: sun and sky from an HDR panorama"]
    lines += [f"  {k.ljust(width)}  {v}" for k, v in rows]
    if m.warnings:
        lines.append("warnings:")
        lines += [f"  - {w}" for w in m.warnings]
    return "\n".join(lines)


def plot_measurement(m: SkyMeasurement, rgb, path, *, camera_to_xyz=None) -> Path:
    """Write a PNG: the tone-mapped panorama with the sun found, and a zoom on it.

    Parameters
    ----------
    m
        A measurement made with ``keep_arrays=True``.
    rgb
        (H, W, 3) linear RGB of the panorama.
    path
        Destination ``.png``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pipeline.errors import UnreadableFileError as _UE

    rgb = np.asarray(rgb, dtype=np.float64)
    ref = max(m.sky_reference_luminance, 1e-12)
    x = np.clip(rgb * (0.25 / ref), 0, None)
    x = x / (1.0 + x)  # Reinhard: the sun stays white, the sky keeps detail
    disp = np.clip(x, 0, 1) ** (1 / 2.2)
    h, w = m.shape
    fig = plt.figure(figsize=(12, 7.2), dpi=100)
    ax = fig.add_axes([0.04, 0.33, 0.92, 0.6])
    ax.imshow(disp, interpolation="bilinear")
    if m.projection == "latlong":
        ax.axhline(h / 2, color="w", lw=0.8, ls="--", alpha=0.7)
        ax.text(4, h / 2 - 4, "horizon", color="w", fontsize=8, va="bottom")
        for deg in (0, 90, 180, 270):
            col = (np.mod(deg - m.rotate_deg + 180, 360) / 360) * w
            ax.axvline(col, color="w", lw=0.5, ls=":", alpha=0.5)
            ax.text(col + 3, h - 6, f"az {deg}°", color="w", fontsize=7)
    else:
        from matplotlib.patches import Circle

        ax.add_patch(Circle((w / 2, h / 2), min(w, h) / 2, fill=False, ec="w", lw=0.8, ls="--"))
    title = f"{Path(m.path).name if m.path else 'panorama'}: "
    if m.sun_found:
        cx, cy = m.sun_centroid_px
        ax.contour(m.sun_mask.astype(float), levels=[0.5], colors="red", linewidths=1.0)
        r = max(4.0, 0.03 * w)
        ax.add_patch(plt.Circle((cx, cy), r, fill=False, ec="red", lw=1.5))
        ax.plot([cx - 2 * r, cx - r], [cy, cy], "r-", [cx + r, cx + 2 * r], [cy, cy], "r-", lw=1)
        ax.plot([cx, cx], [cy - 2 * r, cy - r], "r-", [cx, cx], [cy + r, cy + 2 * r], "r-", lw=1)
        ax.annotate(f"sun: elevation {90 - m.sun_zenith_deg:.1f}°, azimuth {m.sun_azimuth_deg:.1f}°",
                    (cx, cy), xytext=(cx + 2.5 * r, cy - 2.5 * r), color="yellow", fontsize=10,
                    ha="left" if cx < 0.7 * w else "right", arrowprops=dict(arrowstyle="-", color="yellow"))
        title += (f"sun share {100 * m.sun_fraction:.1f} %, rho = {m.sun_sky_luminance_ratio:.4g} "
                  f"(true Omega), {m.sun_sky_luminance_ratio_apparent:.4g} (apparent)")
        if m.sun_clipped:
            title += "  [sun clipped]"
    else:
        title += "no sun found"
    ax.set_title(title, fontsize=11)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_xticks([])
    ax.set_yticks([])
    # Zoom on the sun in log luminance, where the pixels and the threshold show.
    ax2 = fig.add_axes([0.06, 0.04, 0.25, 0.25])
    lum = m.luminance
    if m.sun_found:
        half = 12
        ci, cj = int(cy), int(cx)
        rows_ = np.clip(np.arange(ci - half, ci + half + 1), 0, h - 1)
        cols_ = np.arange(cj - half, cj + half + 1)
        cols_ = np.mod(cols_, w) if m.projection == "latlong" else np.clip(cols_, 0, w - 1)
        crop = lum[np.ix_(rows_, cols_)]
        im = ax2.imshow(np.log10(np.clip(crop, ref * 1e-2, None)), cmap="magma", interpolation="nearest")
        ax2.contour(m.sun_mask[np.ix_(rows_, cols_)].astype(float), levels=[0.5], colors="cyan",
                    linewidths=1.0)
        fig.colorbar(im, ax=ax2, fraction=0.046, pad=0.02, label="log10 luminance")
        ax2.set_title(f"sun region ({m.sun_pixels} px > {m.threshold:g} x sky median)", fontsize=9)
    else:
        ax2.axis("off")
    ax2.set_xticks([])
    ax2.set_yticks([])
    ax3 = fig.add_axes([0.40, 0.04, 0.56, 0.25])
    ax3.axis("off")
    lines = [
        f"E_sun (horizontal) = {_g(m.sun_irradiance_horizontal)}   E_sun (normal) = {_g(m.sun_irradiance_normal)}",
        f"E_sky (horizontal) = {_g(m.sky_irradiance_horizontal)}   total = {_g(m.total_irradiance_horizontal)}",
        f"mean sky luminance = {_g(m.sky_mean_luminance)}   E_sky/pi = {_g(m.sky_equivalent_luminance)}",
        f"apparent sun = {_g(m.sun_apparent_solid_angle_sr)} sr (upper bound; true 6.79e-5 sr)",
        f"rho: {_g(m.sun_sky_luminance_ratio)} (true Omega)   {_g(m.sun_sky_luminance_ratio_apparent)} "
        f"(apparent)   {_g(m.sun_sky_luminance_ratio_equivalent)} (E_sky/pi, for solve)",
    ]
    if m.sun_clipped:
        lines.append("clipped: " + "; ".join(m.clip_reasons))
    ax3.text(0, 1, "\n".join(lines), va="top", fontsize=9.5, family="monospace")
    from pipeline.io import atomic_path

    path = Path(path)
    try:
        # Atomic: an interrupted run must not leave half a PNG over the last good plot.
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    except OSError as exc:
        raise _UE(f"cannot write the plot ({exc.strerror or exc})", path=path) from None
    finally:
        plt.close(fig)
    return path


# --------------------------------------------------------------------------- CLI


def add_parser(subparsers, *, name: str = "sky", parents=()):
    p = subparsers.add_parser(
        name, parents=list(parents),
        help="measure the sun and the sky (E_sun, E_sky, rho) from an HDR panorama",
        description="Measure the sun and sky from a calibrated HDR panorama: the sun's direction, "
                    "E_sun and E_sky on a horizontal plane with exact per-pixel solid angles, and "
                    "rho = L_sun/L_sky for 'sunshade solve --sun-sky-ratio'.")
    p.add_argument("panorama", metavar="PANORAMA", help="latitude-longitude HDR/EXR, or a fisheye image")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    p.add_argument("--plot", metavar="FILE.png", default=None,
                   help="write the panorama with the sun found")
    p.add_argument("--projection", choices=PROJECTIONS, default="latlong",
                   help="latlong (default) or a zenith-looking fisheye projection")
    p.add_argument("--fov", dest="fov", type=float, default=180.0, metavar="DEG",
                   help="fisheye field of view across the image circle [deg] (default 180)")
    p.add_argument("--up", choices=("y", "z"), default=None,
                   help="up axis of the file's frame for sun_direction_file (default: the file's "
                        "oiio:updirection, else y)")
    p.add_argument("--rotate", type=float, default=0.0, metavar="DEG",
                   help="azimuth of the panorama's centre column (fisheye: top of the frame) [deg]; "
                        "its compass bearing gives compass azimuths (default 0)")
    p.add_argument("--colourspace", "--colorspace", dest="colourspace", default="sRGB", metavar="NAME",
                   help="RGB colourspace of the file (default sRGB/BT.709; e.g. ACEScg)")
    p.add_argument("--threshold", type=float, default=1000.0, metavar="F",
                   help="sun pixels exceed F x the sky's median luminance (default 1000)")
    p.add_argument("--max-sun-radius", dest="max_sun_radius", type=float, default=5.0, metavar="DEG",
                   help="the sun region must fit within this angle of its centre [deg] (default 5)")
    p.add_argument("--measured-illuminance", dest="measured_illuminance", type=float, default=None,
                   metavar="LUX", help="horizontal illuminance measured at the camera [lx]: fill a "
                                       "clipped sun's disc to match it (panorama in cd/m^2)")
    p.add_argument("--max-megapixels", dest="max_megapixels", type=float, default=400.0, metavar="MP",
                   help="refuse larger frames (default 400)")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    from pipeline.report import dumps

    if not args.threshold > 1:
        raise UsageError(f"--threshold must be above 1 (times the sky's median), got {args.threshold:g}")
    if not args.max_sun_radius > 0:
        raise UsageError(f"--max-sun-radius must be positive, got {args.max_sun_radius:g}")
    if args.projection != "latlong" and not 0 < args.fov < 360:
        raise UsageError(f"--fov must be in (0, 360) degrees, got {args.fov:g}")
    if args.plot and not str(args.plot).lower().endswith(".png"):
        raise UsageError(f"--plot writes a PNG; give a file name ending in .png, got {args.plot!r}")
    meas, rgb, m = measure_panorama(
        args.panorama, projection=args.projection, fov_deg=args.fov, up=args.up,
        rotate_deg=args.rotate, colourspace=args.colourspace, threshold=args.threshold,
        max_sun_radius_deg=args.max_sun_radius, measured_illuminance=args.measured_illuminance,
        max_megapixels=args.max_megapixels, keep_arrays=bool(args.plot), return_rgb=True)
    if args.plot:
        plot_measurement(meas, rgb, args.plot, camera_to_xyz=m)
    print(dumps(measurement_to_dict(meas)) if args.json else format_measurement(meas))
    return 0
