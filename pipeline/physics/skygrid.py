r"""Sky grids: the direction, exact solid angle and cosine weight of every panorama pixel.

A latitude-longitude row between zenith angles :math:`\theta_t` and
:math:`\theta_b` holds, per pixel, :math:`\Omega = \Delta\phi(\cos\theta_t
- \cos\theta_b)` and :math:`\int\cos\theta\,d\omega = \Delta\phi
(\sin^2\theta_b - \sin^2\theta_t)/2` (band integrals in product form, which
do not cancel), so a uniform sky gives :math:`\pi L` on a horizontal plane at
any resolution.  A fisheye pixel's solid angle is the integral of its
projection's Jacobian over the pixel (:data:`PROJECTIONS`).  Conventions are
those of :mod:`sunshade.app.sky` (docs/sky.md).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from sunshade.concurrency import parallel

__all__ = [
    "PROJECTIONS",
    "SkyGrid",
    "camera_rotation",
    "check_fisheye",
    "fisheye_grid",
    "latlong_band_edges",
    "latlong_cosine_weights",
    "latlong_grid",
    "latlong_solid_angles",
    "lens_directions",
]


#: ``latlong`` (equirectangular), the fisheye projections r(θ) and the
#: rectilinear (pinhole) lens r = f tan θ.
PROJECTIONS = ("latlong", "equidistant", "equisolid", "stereographic", "rectilinear")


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
    circle_radius_px
        Radius of a lens image's circle (half its field of view) [px], or
        None for the inscribed one.
    """

    projection: str
    zenith: np.ndarray
    azimuth: np.ndarray
    solid_angle: np.ndarray
    upper_solid_angle: np.ndarray
    cosine_weight: np.ndarray
    rotate_deg: float = 0.0
    fov_deg: float = 360.0
    circle_radius_px: float | None = None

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
        across = 2 * self.circle_radius_px if self.circle_radius_px else min(self.shape)
        return float(np.deg2rad(self.fov_deg) / across)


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


def _focal(projection, R, half_fov):
    """Focal length [px] of a lens whose image circle of radius R [px] spans half_fov [rad] off axis."""
    if projection == "equidistant":
        return R / half_fov
    if projection == "equisolid":
        return R / (2 * np.sin(half_fov / 2))
    if projection == "stereographic":
        return R / (2 * np.tan(half_fov / 2))
    if projection == "rectilinear":
        return R / np.tan(half_fov)
    raise ValueError(f"projection {projection!r} is unknown; choose one of {', '.join(PROJECTIONS)}")


def _fisheye_theta(r, projection, R, half_fov):
    """Zenith angle of radius r [px] and the Jacobian dω/dA [sr px⁻²]."""
    f = _focal(projection, R, half_fov)
    if projection == "equidistant":
        theta = r / f
        with np.errstate(invalid="ignore", divide="ignore"):
            jac = np.where(theta > 1e-12, np.sin(theta) / np.where(theta > 0, theta, 1.0), 1.0) / f ** 2
    elif projection == "equisolid":
        theta = 2 * np.arcsin(np.clip(r / (2 * f), 0.0, 1.0))
        jac = np.full_like(theta, 1.0 / f ** 2)  # equal-area: dω = dA / f²
    elif projection == "stereographic":
        theta = 2 * np.arctan(r / (2 * f))
        jac = np.cos(theta / 2) ** 4 / f ** 2
    else:
        theta = np.arctan(r / f)
        jac = np.cos(theta) ** 3 / f ** 2  # dA = f² dω / cos³θ on a plane at distance f
    return theta, jac


def check_fisheye(projection: str, fov_deg: float) -> None:
    """Refuse a lens projection or field of view :func:`fisheye_grid` cannot map.

    Parameters
    ----------
    projection
        ``equidistant``, ``equisolid``, ``stereographic`` or ``rectilinear`` [text].
    fov_deg
        Full field of view across the image circle [°].

    Raises
    ------
    ValueError
        Not a fisheye projection, a field of view outside (0, 360)°, or an
        equisolid one above 359° (its image circle's rim would be the nadir),
        or a rectilinear one of 180° or more; the message starts with the
        parameter's name.
    """
    if projection not in PROJECTIONS[1:]:
        raise ValueError(f"projection {projection!r} is not a lens projection; choose one of "
                         f"{', '.join(PROJECTIONS[1:])}")
    if not (0 < fov_deg < 360) or (projection == "stereographic" and fov_deg >= 360):
        raise ValueError(f"fov_deg must be in (0, 360) degrees, got {fov_deg:g}")
    if projection == "rectilinear" and fov_deg >= 179:
        raise ValueError(f"fov_deg of a rectilinear lens must be below 179 degrees, got {fov_deg:g}")
    if projection == "equisolid" and fov_deg > 359:
        raise ValueError("fov_deg of an equisolid fisheye must be below 360 degrees")


def camera_rotation(tilt_deg: float, tilt_azimuth_deg: float) -> np.ndarray:
    """The rotation that takes a zenith-looking camera's frame to a tilted one.

    Parameters
    ----------
    tilt_deg
        Angle of the optical axis from the zenith [°].
    tilt_azimuth_deg
        Compass azimuth the axis tilts toward [°].

    Returns
    -------
    numpy.ndarray
        (3, 3) float64 rotation of (east, north, up) vectors: the zenith goes
        to the optical axis (Rodrigues' formula about the horizontal axis
        at right angles to the tilt's azimuth).
    """
    t, a = np.deg2rad(float(tilt_deg)), np.deg2rad(float(tilt_azimuth_deg))
    k = np.array([-np.cos(a), np.sin(a), 0.0])
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(t) * kx + (1.0 - np.cos(t)) * (kx @ kx)


def _wrap_2pi(phi):
    """``phi`` in [0, 2π) [rad], in place: arctan2's range plus a rotation needs one turn at most."""
    phi = np.asarray(phi)  # a 0-d array, not a numpy scalar, can be written in place
    np.add(phi, 2 * np.pi, out=phi, where=phi < 0)
    np.subtract(phi, 2 * np.pi, out=phi, where=phi >= 2 * np.pi)
    return phi


def lens_directions(px, py, projection, R, half, rot, tilt, *, azimuth: bool = True):
    """Where a lens image's points look.

    Parameters
    ----------
    px, py
        Offsets from the image circle's centre, x right and y down [px]
        (arrays that broadcast: a row of x and a column of y make the grid).
    projection
        One of :data:`PROJECTIONS` but ``latlong``.
    R
        Radius of the image circle [px].
    half
        Half the field of view across the circle [rad].
    rot
        Azimuth of the top of the frame (of the level camera) [rad].
    tilt
        (3, 3) :func:`camera_rotation`, or None for a zenith-looking camera.
    azimuth
        False: a zenith-looking camera's azimuths are not needed (None is returned).

    Returns
    -------
    tuple
        Polar angle from the optical axis, world zenith angle and azimuth
        (clockwise from the azimuth origin seen from above) [rad], and the
        Jacobian dω/dA [sr px⁻²].
    """
    px, py = np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64)
    # sqrt(x² + y²), not hypot: a tenth of the time, and x, y are pixel offsets far from overflow.
    # asarray again: for scalar px, py numpy returns scalars, and the in-place ops need arrays.
    r = np.asarray(np.sqrt(np.square(px) + np.square(py)))
    theta, jac = _fisheye_theta(np.minimum(r, R, out=r) if projection != "rectilinear" else r,
                                projection, R, half)
    if tilt is None and not azimuth:
        return theta, theta, None, jac
    # rot in [0, 2π) keeps arctan2 + rot within one turn of [0, 2π).
    phi = _wrap_2pi(np.arctan2(-px, -py) + float(np.mod(rot, 2 * np.pi)))
    if tilt is None:
        return theta, theta, phi, jac
    s = np.sin(theta)
    d = np.stack([s * np.sin(phi), s * np.cos(phi), np.cos(theta)], axis=-1) @ tilt.T
    zen = np.arccos(np.clip(d[..., 2], -1.0, 1.0))
    return theta, zen, _wrap_2pi(np.arctan2(d[..., 0], d[..., 1])), jac


def _within(offsets, reach):
    """The slice of the pixels whose centre ``offsets`` lie within ``reach`` of 0 [px]."""
    idx = np.nonzero(np.abs(offsets) < reach)[0]
    return slice(int(idx[0]), int(idx[-1]) + 1) if idx.size else slice(0, 0)


def fisheye_grid(height: int, width: int, *, projection: str, fov_deg: float = 180.0,
                 rotate_deg: float = 0.0, nodes: int = 6, edge_subdivisions: int = 48,
                 circle: tuple[float, float, float] | None = None, tilt_deg: float = 0.0,
                 tilt_azimuth_deg: float = 0.0, threads: int = 1) -> SkyGrid:
    r"""The :class:`SkyGrid` of a fisheye (or rectilinear) image, zenith-looking or tilted.

    The image circle (by default inscribed in the frame: radius :math:`R` =
    half the shorter side, centred) spans ``fov_deg``; for a rectilinear lens
    the circle only sets the scale (its radius is ``fov_deg``/2 off axis) and
    every pixel of the frame is used.  Each pixel's solid angle is
    :math:`\iint_{pixel} d\omega/dA\,dA` with the projection's Jacobian
    (equidistant :math:`\sin\theta/(\theta f^2)`, equisolid :math:`1/f^2`,
    stereographic :math:`\cos^4(\theta/2)/f^2`, rectilinear
    :math:`\cos^3\theta/f^2`), by ``nodes``² Gauss-Legendre points inside
    the circle and a ``edge_subdivisions``² midpoint grid on the pixels the
    circle cuts; the part above the horizon and the cosine weight use each
    point's direction in the world, so a tilted camera's ground is excluded.

    Parameters
    ----------
    height, width
        Frame size [px].
    projection
        ``equidistant`` (r = fθ), ``equisolid`` (r = 2f sin θ/2),
        ``stereographic`` (r = 2f tan θ/2) or ``rectilinear`` (r = f tan θ).
    fov_deg
        Full field of view across the image circle [°], in (0, 360).
    rotate_deg
        Azimuth of the top of the frame [°] (of a level camera: the rotation
        about the optical axis, applied before the tilt).
    nodes, edge_subdivisions
        Quadrature points per pixel side inside the circle and on its rim [1].
    circle
        (cx, cy, R) of the image circle [px] (pixel edges at integers), or
        None for the inscribed one; R may exceed the frame (a full-frame fisheye).
    tilt_deg, tilt_azimuth_deg
        The optical axis's angle from the zenith and the compass azimuth it
        tilts toward [°] (:func:`camera_rotation`).
    threads
        Threads to compute it on [1] (bands of rows; numpy releases the GIL).
    """
    check_fisheye(projection, fov_deg)
    if circle is None:
        cx, cy, R = width / 2.0, height / 2.0, min(height, width) / 2.0
    else:
        cx, cy, R = (float(v) for v in circle)
        if not (R > 0 and np.isfinite([cx, cy, R]).all()):
            raise ValueError(f"circle must be (cx, cy, R) with R > 0 [px], got {circle!r}")
    half = np.deg2rad(fov_deg) / 2
    rot = np.deg2rad(rotate_deg)
    tilt = camera_rotation(tilt_deg, tilt_azimuth_deg) if tilt_deg else None
    shape = (height, width)
    x = np.arange(width) + 0.5 - cx
    y = np.arange(height) + 0.5 - cy
    zen = np.full(shape, np.nan)
    az = np.full(shape, np.nan)
    omega = np.zeros(shape)
    upper = np.zeros(shape)
    cosw = np.zeros(shape)
    # Only the box round the circle holds pixels it touches: outside it the arrays stay NaN and 0.
    if projection == "rectilinear":
        rows, cols = slice(0, height), slice(0, width)
    else:
        rows, cols = _within(y, R + 0.5), _within(x, R + 0.5)
    bands = [slice(a, b) for a, b in _bands(rows, threads)]
    parallel(*[(lambda band=band: _fisheye_band(
        band, cols, x, y, projection, R, half, rot, tilt, int(nodes), int(edge_subdivisions),
        (zen, az, omega, upper, cosw))) for band in bands])
    return SkyGrid(projection=projection, zenith=zen, azimuth=az, solid_angle=omega,
                   upper_solid_angle=upper, cosine_weight=cosw, rotate_deg=float(rotate_deg),
                   fov_deg=float(fov_deg), circle_radius_px=float(R))


def _bands(rows: slice, n: int) -> list[tuple[int, int]]:
    """``rows`` cut into ``n`` bands of about equal height (none empty)."""
    a, b = rows.start, rows.stop
    n = max(1, min(int(n), b - a))
    edges = [a + (b - a) * i // n for i in range(n + 1)]
    return list(pairwise(edges))


def _fisheye_band(rows, cols, x, y, projection, R, half, rot, tilt, nodes, edge_subdivisions, out):
    """Fill rows ``rows`` × columns ``cols`` of :func:`fisheye_grid`'s arrays ``out`` in place."""
    zen, az, omega, upper, cosw = (a[rows, cols] for a in out)
    xb, yb = x[cols], y[rows]
    if nodes == 1 and tilt is None:
        # The centres, and the rim's sub-points, in one compiled pass.
        f = float(_focal(projection, R, half))
        _centre_kernel()(xb, yb, PROJECTIONS.index(projection), float(R), f, f ** 2, float(np.mod(rot, 2 * np.pi)),
                         int(edge_subdivisions), zen, az, omega, upper, cosw)
        return
    if projection == "rectilinear":
        full = np.ones(zen.shape, dtype=bool)
        cut = np.zeros(zen.shape, dtype=bool)
    else:
        # Pixels wholly inside / cut by the circle: corner radii bound the pixel's radii.
        ax, ay = np.abs(xb), np.abs(yb)
        r2 = R * R
        full = np.square(ax + 0.5)[None, :] + np.square(ay + 0.5)[:, None] <= r2
        near = np.square(np.maximum(ax - 0.5, 0.0))[None, :] + np.square(np.maximum(ay - 0.5, 0.0))[:, None]
        cut = (near < r2) & ~full
        del near
    # A cut pixel whose centre lies outside the circle looks along the rim.
    _, zen_c, az_c, jac_c = lens_directions(xb[None, :], yb[:, None], projection, R, half, rot, tilt)
    inside = full | cut
    np.copyto(zen, zen_c, where=inside)
    np.copyto(az, np.broadcast_to(az_c, zen.shape), where=inside)
    del az_c

    def integrate(mask, offs, wts, clip):
        _integrate(mask, offs, wts, clip, xb, yb, projection, R, half, rot, tilt, (omega, upper, cosw))

    if nodes == 1:
        # One Gauss point is the pixel's centre, already computed.
        above = full & (zen_c < np.pi / 2)
        jac_c = np.broadcast_to(jac_c, zen.shape)
        np.copyto(omega, jac_c, where=full)
        np.copyto(upper, jac_c, where=above)
        np.cos(zen_c, out=cosw, where=above)
        np.multiply(cosw, jac_c, out=cosw, where=above)
    else:
        g, gw = np.polynomial.legendre.leggauss(nodes)
        integrate(full, 0.5 * g, 0.5 * gw, clip=False)
    _integrate_rim(cut, xb, yb, projection, R, half, rot, tilt, edge_subdivisions, (omega, upper, cosw))


def _integrate(mask, offs, wts, clip, xb, yb, projection, R, half, rot, tilt, out):
    """Sum the pixels ``mask`` of the band (columns ``xb``, rows ``yb``) over the sub-points
    ``offs`` × ``offs`` [px] of weights ``wts`` into ``out`` = (omega, upper, cosw), in place;
    ``clip``: only the sub-points inside the circle count."""
    omega, upper, cosw = out
    idx = np.nonzero(mask)
    if idx[0].size == 0:
        return
    step = max(1, 400000 // offs.size ** 2)
    for start in range(0, idx[0].size, step):
        ii, jj = idx[0][start:start + step], idx[1][start:start + step]
        px = xb[jj][:, None, None] + offs[None, :, None]
        py = yb[ii][:, None, None] + offs[None, None, :]
        # The sums need each sub-point's zenith only: no arctan2 for a zenith-looking camera.
        _, zw, _, jac = lens_directions(px, py, projection, R, half, rot, tilt, azimuth=False)
        w = jac * wts[None, :, None] * wts[None, None, :]
        if clip:
            w = np.where(np.square(px) + np.square(py) <= R * R, w, 0.0)
        above = zw < np.pi / 2
        omega[ii, jj] = w.sum(axis=(1, 2))
        upper[ii, jj] = np.where(above, w, 0.0).sum(axis=(1, 2))
        cosw[ii, jj] = np.where(above, w * np.cos(zw), 0.0).sum(axis=(1, 2))


def _integrate_rim(cut, xb, yb, projection, R, half, rot, tilt, m, out):
    """The pixels ``cut`` by the circle on an ``m`` × ``m`` midpoint grid (:func:`_integrate`)."""
    mid = (np.arange(m) + 0.5) / m - 0.5
    _integrate(cut, mid, np.full(m, 1.0 / m), True, xb, yb, projection, R, half, rot, tilt, out)


def _lens_point(r, code, R, f, f2):  # pragma: no cover - compiled
    """:func:`_fisheye_theta` at one radius ``r`` [px]: (θ [rad], dω/dA [sr px⁻²], cos θ).

    The same formulas in the same order (``code``: the projection's index in
    :data:`PROJECTIONS`; ``f``, ``f2`` = ``f ** 2``: its focal length [px, px²]), but an
    equisolid lens's cos θ is 1 − 2 sin²(θ/2), which needs no cosine.
    """
    if code == 1:  # equidistant
        theta = min(r, R) / f
        return theta, (math.sin(theta) / theta if theta > 1e-12 else 1.0) / f2, math.cos(theta)
    if code == 2:  # equisolid
        s = min(max(min(r, R) / (2 * f), 0.0), 1.0)
        return 2 * math.asin(s), 1.0 / f2, 1.0 - 2.0 * (s * s)
    if code == 3:  # stereographic
        theta = 2 * math.atan(min(r, R) / (2 * f))
        return theta, math.cos(theta / 2) ** 4.0 / f2, math.cos(theta)
    theta = math.atan(r / f)  # rectilinear: the frame, not a circle, bounds it
    return theta, math.cos(theta) ** 3.0 / f2, math.cos(theta)


def _centres(xb, yb, code, R, f, f2, rot, m, zen, az, omega, upper, cosw):  # pragma: no cover - compiled
    """:func:`_fisheye_band` for one Gauss point (the pixel's centre) and a zenith-looking camera.

    The formulas of :func:`lens_directions` and :func:`_fisheye_band` one pixel at a time
    (:func:`_lens_point`; ``rot`` in [0, 2π)): a pixel wholly inside the circle gets its
    centre's direction, Jacobian, upper part and cosine weight; a pixel the circle cuts
    gets its (rim-clamped) centre's direction and the sums over its ``m`` × ``m`` midpoint
    sub-points inside the circle; the others are left alone.  Compiled by
    :func:`_centre_kernel`.
    """
    r2 = R * R
    wt = 1.0 / m
    for i in range(yb.size):
        y = yb[i]
        ay = abs(y)
        for j in range(xb.size):
            x = xb[j]
            ax = abs(x)
            full = code == 4 or (ax + 0.5) ** 2 + (ay + 0.5) ** 2 <= r2
            if not full and max(ax - 0.5, 0.0) ** 2 + max(ay - 0.5, 0.0) ** 2 >= r2:
                continue
            theta, jac, cos_theta = _lens_point(math.sqrt(x * x + y * y), code, R, f, f2)
            phi = math.atan2(-x, -y) + rot
            if phi < 0:
                phi += 2 * math.pi
            if phi >= 2 * math.pi:
                phi -= 2 * math.pi
            zen[i, j] = theta
            az[i, j] = phi
            if full:
                omega[i, j] = jac
                if theta < math.pi / 2:
                    upper[i, j] = jac
                    cosw[i, j] = cos_theta * jac
                continue
            om = up = cw = 0.0
            for a in range(m):
                px = x + ((a + 0.5) / m - 0.5)
                for b in range(m):
                    py = y + ((b + 0.5) / m - 0.5)
                    d2 = px * px + py * py
                    if d2 > r2:
                        continue
                    t, jc, c = _lens_point(math.sqrt(d2), code, R, f, f2)
                    w = jc * wt * wt
                    om += w
                    if t < math.pi / 2:
                        up += w
                        cw += w * c
            omega[i, j] = om
            upper[i, j] = up
            cosw[i, j] = cw


_KERNEL = []
_KERNEL_LOCK = threading.Lock()


def _centre_kernel():
    """:func:`_centres` compiled by numba (imported here: only a large RAW bracket's grid needs it).

    ``cache=True`` keeps the machine code in ``__pycache__``; ``nogil``: the bands of
    :func:`fisheye_grid` run on threads at once.  :func:`_lens_point` is compiled first and
    stands in for the Python function of that name (the kernel finds it among this
    module's globals when it is compiled).
    """
    # Under a lock: the bands' threads call this at once on a process's first grid, and two
    # would both rebind _lens_point (numba refuses to jit a function that is already jitted).
    with _KERNEL_LOCK:
        if not _KERNEL:
            import numba

            jit = numba.njit(nogil=True, cache=True, fastmath=False, error_model="numpy")
            globals()["_lens_point"] = jit(_lens_point)
            _KERNEL.append(jit(_centres))
    return _KERNEL[0]
