r"""Sky model: the CIE standard general sky, tilted surfaces and the general model.

The seed's world is a horizontal surface under a uniform sky.  This module
generalises it to a sun at any position, a surface of any tilt and azimuth,
ground-reflected light, and a sky whose luminance distribution is one of the
15 CIE standard general skies (ISO 15469:2004 / CIE S 011/E:2003).

The general model
-----------------
With :math:`\bar L` the sky's **mean luminance over the upper hemisphere**
(:math:`\bar L = \frac{1}{2\pi}\int_{H^2} L\,d\omega`) and
:math:`\rho = L_{sun}/\bar L`, a Lambertian surface receives

.. math::

    E_{lit}    &= \bar L\,[\rho\Omega\,(\cos i + g\cos\theta_z) + D_{sky} + g D_h] \\
    E_{shadow} &= \bar L\,[\rho\Omega\,g\cos\theta_z + V D_{sky} + g D_h]

with :math:`i` the angle of incidence of the sun on the surface,
:math:`D_{sky} = \int_{H^2} (L/\bar L)\max(0, \omega\cdot n)\,d\omega` the
dimensionless diffuse factor of the sky seen by the tilted surface,
:math:`D_h` the same for a horizontal one, :math:`V` the sky view factor of
the shadowed point and :math:`g = a_g(1-\cos\beta)/2` the ground term of a
surface tilted by :math:`\beta` over a Lambertian ground of albedo
:math:`a_g` lit by the sun and the sky (the ground the shadowed point sees is
assumed lit).  For a uniform sky :math:`D_h = \pi` and
:math:`D_{sky} = \pi(1+\cos\beta)/2`.  Solving :math:`k = E_{lit}/E_{shadow}`:

.. math:: \rho\Omega = \frac{k D_{shadow} - D_{lit}}{c_{lit} - k\,c_{shadow}}

with :math:`D_{lit} = D_{sky} + g D_h`, :math:`D_{shadow} = V D_{sky} + g D_h`,
:math:`c_{lit} = \cos i + g\cos\theta_z` and :math:`c_{shadow} = g\cos\theta_z`.
A horizontal surface under a uniform sky gives the seed's
:math:`\Omega = (kV - 1)\pi / (\rho\cos\theta_z)`.

Azimuths are measured clockwise from north (pvlib's convention: 90° east,
180° south); a surface's azimuth is the direction its normal faces.

References
----------
.. [1] ISO 15469:2004(E) / CIE S 011/E:2003, Spatial distribution of daylight —
   CIE standard general sky.
.. [2] Darula, S., Kittler, R. "CIE general sky standard defining luminance
   distributions", Proc. eSim 2002, pp. 11-13.
.. [3] Liu, B. Y. H., Jordan, R. C. "The long-term average performance of
   flat-plate solar-energy collectors", Solar Energy 7 (1963) 53-74
   (the isotropic sky and ground view factors :math:`(1\pm\cos\beta)/2`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass

import numpy as np

from sunshade.errors import PhysicsError
from sunshade.physics.catalog import CIE_SKY_PARAMETERS, parse_sky
from sunshade.physics.integrate import integrate_hemisphere

__all__ = [
    "CIE_SKY_PARAMETERS",
    "gradation",
    "indicatrix",
    "cie_relative_luminance",
    "SkyIntegrals",
    "sky_integrals",
    "cos_incidence",
    "Geometry",
    "SurfaceFacesAwayError",
    "needs_sun_azimuth",
    "diffuse_factors",
    "sun_solid_angle_general",
    "sun_sky_luminance_ratio_general",
]



def gradation(zenith, a, b):
    """CIE gradation function :math:`\\varphi(Z) = 1 + a\\exp(b/\\cos Z)`.

    Parameters
    ----------
    zenith
        Zenith angle of the sky element :math:`Z` [rad], in [0, π/2]; at the
        horizon the limit :math:`\\varphi(\\pi/2) = 1` is returned (b < 0).
    a, b
        Gradation parameters [1] of :data:`CIE_SKY_PARAMETERS`.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\varphi` [1].

    Examples
    --------
    >>> round(float(gradation(0.0, -1.0, -0.32)), 6)  # 1 - e^-0.32
    0.273851
    >>> float(gradation(np.pi / 2, 4.0, -0.7))
    1.0
    """
    z = np.asarray(zenith, dtype=np.float64)
    c = np.cos(z)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        term = np.where(c > 0, np.exp(b / np.where(c > 0, c, 1.0)), 0.0)
    out = 1.0 + a * term
    return out[()] if out.ndim == 0 else out


def indicatrix(chi, c, d, e):
    """CIE scattering indicatrix :math:`f(\\chi) = 1 + c[e^{d\\chi} - e^{d\\pi/2}] + e\\cos^2\\chi`.

    Parameters
    ----------
    chi
        Angular distance between the sky element and the sun [rad], in [0, π].
    c, d, e
        Indicatrix parameters [1] of :data:`CIE_SKY_PARAMETERS`.

    Returns
    -------
    numpy.ndarray or float
        :math:`f` [1].

    Examples
    --------
    >>> float(indicatrix(np.pi / 2, 10.0, -3.0, 0.45))  # 90° from the sun
    1.0
    """
    x = np.asarray(chi, dtype=np.float64)
    out = 1.0 + c * (np.exp(d * x) - math.exp(d * math.pi / 2)) + e * np.cos(x) ** 2
    return out[()] if out.ndim == 0 else out


def _angular_distance(zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad):
    cos_chi = (np.cos(zenith_rad) * np.cos(sun_zenith_rad)
               + np.sin(zenith_rad) * np.sin(sun_zenith_rad) * np.cos(azimuth_rad - sun_azimuth_rad))
    return np.arccos(np.clip(cos_chi, -1.0, 1.0))


def cie_relative_luminance(zenith_rad, azimuth_rad, sun_zenith_rad, sun_azimuth_rad, sky_type):
    """Luminance of a CIE general sky relative to its zenith, :math:`L/L_z`.

    .. math:: \\frac{L(Z, \\alpha)}{L_z} = \\frac{f(\\chi)\\,\\varphi(Z)}
              {f(Z_s)\\,\\varphi(0)}

    Parameters
    ----------
    zenith_rad, azimuth_rad
        Direction of the sky element [rad] (azimuth clockwise from north).
    sun_zenith_rad, sun_azimuth_rad
        Solar position [rad], zenith in [0, π/2].
    sky_type
        CIE standard general sky type, 1-15.

    Returns
    -------
    numpy.ndarray or float
        :math:`L/L_z` [1]; exactly 1 at the zenith.

    References
    ----------
    ISO 15469:2004 / CIE S 011/E:2003, see [1]_ in the module docstring.

    Examples
    --------
    >>> float(cie_relative_luminance(0.0, 0.0, 0.6, 1.0, 12))
    1.0
    >>> float(cie_relative_luminance(0.7, 2.0, 0.6, 1.0, 5))  # the uniform type
    1.0
    """
    if sky_type not in CIE_SKY_PARAMETERS:
        raise ValueError(f"sky_type must be 1 ... 15, got {sky_type!r}")
    a, b, c, d, e = CIE_SKY_PARAMETERS[sky_type]
    z = np.asarray(zenith_rad, dtype=np.float64)
    chi = _angular_distance(z, np.asarray(azimuth_rad, dtype=np.float64), sun_zenith_rad, sun_azimuth_rad)
    norm = indicatrix(sun_zenith_rad, c, d, e) * gradation(0.0, a, b)
    out = indicatrix(chi, c, d, e) * gradation(z, a, b) / norm
    return out[()] if np.ndim(out) == 0 else out


def _integrate(func, *, normal, sun_zenith_rad, sun_azimuth_rad, rtol, weight="cosine"):
    # The indicatrix has a cusp (e^{d chi}) at the sun: break the cubature there.
    breaks_z = (sun_zenith_rad,) if 0.0 < sun_zenith_rad < 0.5 * np.pi else ()
    breaks_a = (sun_azimuth_rad % (2 * np.pi),) if sun_zenith_rad > 0 else ()
    breaks_a = tuple(b for b in breaks_a if 0.0 < b < 2 * np.pi)
    return integrate_hemisphere(func, weight=weight, normal=normal, zenith_breaks=breaks_z,
                                azimuth_breaks=breaks_a, rtol=rtol)


@dataclass(frozen=True)
class SkyIntegrals:
    """Hemisphere integrals of a sky's relative luminance :math:`\\ell = L/L_z`.

    Attributes
    ----------
    mean_over_zenith
        :math:`\\bar L/L_z = \\frac{1}{2\\pi}\\int \\ell\\,d\\omega` [1].
    horizontal
        :math:`D_h = \\int (L/\\bar L)\\cos Z\\,d\\omega` [sr] (π for a uniform sky).
    tilted
        :math:`D_{sky} = \\int (L/\\bar L)\\max(0, \\omega\\cdot n)\\,d\\omega` [sr].
    error
        Largest relative error estimate of the cubatures [1].
    """

    mean_over_zenith: float
    horizontal: float
    tilted: float
    error: float


def sky_integrals(sky_type, sun_zenith_deg, sun_azimuth_deg, *, surface_tilt_deg=0.0,
                  surface_azimuth_deg=180.0, rtol=1e-7) -> SkyIntegrals:
    """Mean luminance and diffuse factors of a CIE sky, by adaptive cubature.

    Parameters
    ----------
    sky_type
        CIE standard general sky type, 1-15.
    sun_zenith_deg, sun_azimuth_deg
        Solar position [°], zenith in [0, 90].
    surface_tilt_deg, surface_azimuth_deg
        Surface tilt from horizontal [°] in [0, 180] and the azimuth its
        normal faces [°], clockwise from north.
    rtol
        Relative tolerance of the cubature [1].

    Returns
    -------
    SkyIntegrals

    Examples
    --------
    >>> r = sky_integrals(5, 30.0, 180.0)
    >>> round(r.mean_over_zenith, 10), round(r.horizontal / np.pi, 10)
    (1.0, 1.0)
    """
    zs, az = math.radians(sun_zenith_deg), math.radians(sun_azimuth_deg)

    def ell(t, p):
        return cie_relative_luminance(t, p, zs, az, sky_type)

    mean = _integrate(ell, normal=None, sun_zenith_rad=zs, sun_azimuth_rad=az, rtol=rtol, weight="none")
    hor = _integrate(ell, normal=None, sun_zenith_rad=zs, sun_azimuth_rad=az, rtol=rtol)
    lbar = float(mean.value) / (2 * np.pi)
    errs = [mean.error / abs(mean.value), hor.error / abs(hor.value)]
    if surface_tilt_deg == 0.0:
        tilted = float(hor.value)
    else:
        til = _integrate(ell, normal=(math.radians(surface_tilt_deg), math.radians(surface_azimuth_deg)),
                         sun_zenith_rad=zs, sun_azimuth_rad=az, rtol=rtol)
        tilted = float(til.value)
        errs.append(til.error / max(abs(til.value), 1e-300))
    return SkyIntegrals(lbar, float(hor.value) / lbar, tilted / lbar, float(max(errs)))


def cos_incidence(sun_zenith_deg, sun_azimuth_deg, surface_tilt_deg=0.0, surface_azimuth_deg=180.0):
    """Cosine of the sun's angle of incidence on a tilted plane (not clipped).

    .. math:: \\cos i = \\cos\\theta_z\\cos\\beta + \\sin\\theta_z\\sin\\beta
              \\cos(\\phi_s - \\phi_n)

    Parameters
    ----------
    sun_zenith_deg, sun_azimuth_deg
        Solar position [°] (azimuth clockwise from north).
    surface_tilt_deg, surface_azimuth_deg
        Tilt [°] and facing azimuth [°] of the surface normal.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\cos i` [1], in [-1, 1] (negative: the surface faces away).

    Examples
    --------
    >>> round(float(cos_incidence(60.0, 180.0, 60.0, 180.0)), 12)  # facing the sun
    1.0
    """
    zs, az = np.deg2rad(sun_zenith_deg), np.deg2rad(sun_azimuth_deg)
    b, an = np.deg2rad(surface_tilt_deg), np.deg2rad(surface_azimuth_deg)
    c = np.cos(zs) * np.cos(b) + np.sin(zs) * np.sin(b) * np.cos(az - an)
    return np.clip(c, -1.0, 1.0)[()]


@dataclass(frozen=True)
class Geometry:
    """Coefficients of the general model (see the module docstring).

    Attributes
    ----------
    sun_lit, sun_shadow
        :math:`c_{lit} = \\cos i + g\\cos\\theta_z` and
        :math:`c_{shadow} = g\\cos\\theta_z` [1]: multiply :math:`L_{sun}\\Omega`.
    diffuse_lit, diffuse_shadow
        :math:`D_{lit}`, :math:`D_{shadow}` [sr]: multiply :math:`\\bar L`.
    cos_incidence
        :math:`\\cos i` [1], clipped at 0.
    incidence_deg, sun_zenith_deg, sun_azimuth_deg, surface_tilt_deg, surface_azimuth_deg
        Angles [°].
    sky
        ``"uniform"`` or ``"cie-N"``.
    sky_view_factor, ground_albedo, ground_factor
        :math:`V`, :math:`a_g` and :math:`g` [1].
    sky_diffuse_tilted, sky_diffuse_horizontal
        :math:`D_{sky}` and :math:`D_h` [sr].
    sky_mean_over_zenith
        :math:`\\bar L/L_z` [1] (1 for a uniform sky).
    integration_error
        Relative error estimate of the sky integrals [1] (0 for closed forms).
    """

    sun_lit: float
    sun_shadow: float
    diffuse_lit: float
    diffuse_shadow: float
    cos_incidence: float
    incidence_deg: float
    sun_zenith_deg: float
    sun_azimuth_deg: float | None
    surface_tilt_deg: float
    surface_azimuth_deg: float
    sky: str
    sky_view_factor: float
    ground_albedo: float
    ground_factor: float
    sky_diffuse_tilted: float
    sky_diffuse_horizontal: float
    sky_mean_over_zenith: float
    integration_error: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


class SurfaceFacesAwayError(PhysicsError):
    """The measured surface faces away from the sun: its 'lit' region gets no direct sun.

    A :class:`PhysicsError` of its own so that the app can add what to check
    (the surface azimuth flag) without catching a sun below the horizon too.
    """


def needs_sun_azimuth(sun_zenith_deg, sky="uniform", surface_tilt_deg=0.0) -> bool:
    """Whether :func:`diffuse_factors` needs the sun's azimuth for this sun, sky and surface.

    Parameters
    ----------
    sun_zenith_deg
        Solar zenith [°].
    sky
        Sky name, as :func:`diffuse_factors` takes it [text].
    surface_tilt_deg
        Tilt of the surface from horizontal [°].

    Returns
    -------
    bool
        True for a tilted surface, or a CIE sky with the sun off the zenith:
        both depend on where the sun is around the horizon.

    Examples
    --------
    >>> needs_sun_azimuth(30.0), needs_sun_azimuth(30.0, "cie-clear"), needs_sun_azimuth(0.0, "cie-clear")
    (False, True, False)
    """
    return surface_tilt_deg != 0.0 or (parse_sky(sky) is not None and sun_zenith_deg > 0.0)


def diffuse_factors(sun_zenith_deg, sun_azimuth_deg=None, *, sky="uniform", surface_tilt_deg=0.0,
                    surface_azimuth_deg=180.0, sky_view_factor=1.0, ground_albedo=0.2,
                    min_cos_incidence=0.0, grazing_cos_incidence=0.1, rtol=1e-7) -> Geometry:
    """The general model's coefficients for one sun, surface and sky.

    Parameters
    ----------
    sun_zenith_deg
        Solar zenith :math:`\\theta_z` [°], in [0, 90).
    sun_azimuth_deg
        Solar azimuth [°], clockwise from north; needed for a tilted surface
        or a CIE sky (None: unknown, allowed only for a horizontal surface
        under a uniform sky).
    sky
        ``"uniform"``, ``"cie-1"`` ... ``"cie-15"`` or an alias of
        :data:`SKY_ALIASES`.
    surface_tilt_deg, surface_azimuth_deg
        Tilt of the surface from horizontal [°], in [0, 180], and the azimuth
        its normal faces [°].
    sky_view_factor
        :math:`V` of the shadowed point [1], in (0, 1].
    ground_albedo
        Lambertian albedo of the ground in front of a tilted surface [1], in [0, 1].
    min_cos_incidence
        Guard [1]: :math:`\\cos i` at or below it means the surface faces away
        from the sun (PhysicsError).
    grazing_cos_incidence
        Below this :math:`\\cos i` [1] a warning says the incidence is grazing
        (:math:`\\Omega \\propto 1/\\cos i` amplifies every error).
    rtol
        Relative tolerance of the CIE sky cubature [1].

    Returns
    -------
    Geometry

    Raises
    ------
    PhysicsError
        The sun is below the horizon, or (:class:`SurfaceFacesAwayError`)
        the surface faces away from it.
    ValueError
        An unknown sky, a tilt, albedo or sky view factor out of range, or a
        tilted surface / CIE sky without the sun's azimuth
        (:func:`needs_sun_azimuth`).

    Examples
    --------
    The seed's world (horizontal, uniform sky):

    >>> g = diffuse_factors(0.0)
    >>> (g.sun_lit, g.diffuse_lit / np.pi, g.diffuse_shadow / np.pi)
    (1.0, 1.0, 1.0)
    """
    cie = parse_sky(sky)
    if not (0.0 <= sun_zenith_deg < 90.0):
        raise PhysicsError(f"the sun is below the horizon (zenith {sun_zenith_deg:.2f}°): there is no "
                           "direct sun and no shadow to measure; check the time, the time zone "
                           "and the place")
    if not (0.0 <= surface_tilt_deg <= 180.0):
        raise ValueError(f"surface_tilt_deg must be in [0, 180]°, got {surface_tilt_deg!r}")
    if not (0.0 <= ground_albedo <= 1.0):
        raise ValueError(f"ground_albedo must be in [0, 1], got {ground_albedo!r}")
    if not (0.0 < sky_view_factor <= 1.0):
        raise ValueError(f"sky_view_factor must be in (0, 1], got {sky_view_factor!r}")
    if sun_azimuth_deg is None and needs_sun_azimuth(sun_zenith_deg, sky, surface_tilt_deg):
        raise ValueError("sun_azimuth_deg is needed: a tilted surface or a CIE sky depends on the "
                         "sun's azimuth")
    az = 180.0 if sun_azimuth_deg is None else float(sun_azimuth_deg)
    beta = math.radians(surface_tilt_deg)
    cos_z = math.cos(math.radians(sun_zenith_deg))
    ci_raw = float(cos_incidence(sun_zenith_deg, az, surface_tilt_deg, surface_azimuth_deg))
    if ci_raw <= min_cos_incidence:
        raise SurfaceFacesAwayError(
            f"the surface faces away from the sun: angle of incidence "
            f"{math.degrees(math.acos(ci_raw)):.1f}° >= 90° (sun zenith {sun_zenith_deg:.1f}°, "
            f"azimuth {az:.1f}°; surface tilt {surface_tilt_deg:g}°, azimuth {surface_azimuth_deg:g}°), "
            "so the 'lit' region gets no direct sun")
    ci = max(ci_raw, 0.0)
    if ci < grazing_cos_incidence:
        warnings.warn(f"grazing incidence (cos i = {ci:.3f} < {grazing_cos_incidence:g}): the solid "
                      "angle scales with 1/cos i and every error with it", stacklevel=2)
    if cie is None:
        d_h = math.pi
        # cos^2(beta/2) = (1 + cos beta)/2 without cancelling near beta = pi
        d_sky = math.pi * math.cos(beta / 2) ** 2
        mean, err = 1.0, 0.0
    else:
        r = sky_integrals(cie, sun_zenith_deg, az, surface_tilt_deg=surface_tilt_deg,
                          surface_azimuth_deg=surface_azimuth_deg, rtol=rtol)
        d_h, d_sky, mean, err = r.horizontal, r.tilted, r.mean_over_zenith, r.error
    g = ground_albedo * math.sin(beta / 2) ** 2  # a_g (1 - cos beta)/2
    return Geometry(
        sun_lit=ci + g * cos_z, sun_shadow=g * cos_z,
        diffuse_lit=d_sky + g * d_h, diffuse_shadow=sky_view_factor * d_sky + g * d_h,
        cos_incidence=ci, incidence_deg=math.degrees(math.acos(min(ci, 1.0))),
        sun_zenith_deg=float(sun_zenith_deg),
        sun_azimuth_deg=None if sun_azimuth_deg is None else float(sun_azimuth_deg),
        surface_tilt_deg=float(surface_tilt_deg), surface_azimuth_deg=float(surface_azimuth_deg),
        sky="uniform" if cie is None else f"cie-{cie}", sky_view_factor=float(sky_view_factor),
        ground_albedo=float(ground_albedo), ground_factor=g, sky_diffuse_tilted=d_sky,
        sky_diffuse_horizontal=d_h, sky_mean_over_zenith=mean, integration_error=err)


def sun_solid_angle_general(sun_sky_luminance_ratio, ratio_lit_shadow, geometry: Geometry):
    """Solid angle of the sun under the general model.

    .. math:: \\Omega = \\frac{k D_{shadow} - D_{lit}}{\\rho\\,(c_{lit} - k\\,c_{shadow})}

    Parameters
    ----------
    sun_sky_luminance_ratio
        :math:`\\rho = L_{sun}/\\bar L` [1], > 0.
    ratio_lit_shadow
        :math:`k = E_{lit}/E_{shadow}` [1].
    geometry
        :class:`Geometry` from :func:`diffuse_factors`.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Omega` [sr]; <= 0 means no direct sun; NaN where
        :math:`c_{lit} \\le k c_{shadow}` (the shadow is darker than the
        ground-reflected sun alone allows).

    Examples
    --------
    >>> g = diffuse_factors(0.0)
    >>> round(float(sun_solid_angle_general(300000, 5.0, g)) * 300000 / np.pi, 12)
    4.0
    """
    k = np.asarray(ratio_lit_shadow, dtype=np.float64)
    rho = np.asarray(sun_sky_luminance_ratio, dtype=np.float64)
    if np.any(rho <= 0):
        raise ValueError(f"sun_sky_luminance_ratio must be > 0, got {sun_sky_luminance_ratio!r}")
    num = k * geometry.diffuse_shadow - geometry.diffuse_lit
    den = geometry.sun_lit - k * geometry.sun_shadow
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(den > 0, num / (rho * np.where(den > 0, den, 1.0)), np.nan)
    return out[()] if out.ndim == 0 else out


def sun_sky_luminance_ratio_general(sun_solid_angle_sr, ratio_lit_shadow, geometry: Geometry):
    """The inverse question: :math:`\\rho = L_{sun}/\\bar L` from a known Ω.

    Parameters
    ----------
    sun_solid_angle_sr
        :math:`\\Omega` [sr], > 0.
    ratio_lit_shadow, geometry
        As in :func:`sun_solid_angle_general`.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\rho` [1].

    Examples
    --------
    >>> g = diffuse_factors(0.0)
    >>> round(float(sun_sky_luminance_ratio_general(4 * np.pi / 300000, 5.0, g)))
    300000
    """
    # rho and Omega enter only as their product.
    return sun_solid_angle_general(sun_solid_angle_sr, ratio_lit_shadow, geometry)
