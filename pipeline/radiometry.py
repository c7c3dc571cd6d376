"""Radiometry: the closed forms shared by the lab exercises and the photo pipeline.

Every formula the pipeline uses lives here once; :mod:`pipeline.sun` and the
``sunshade lab`` command both import it.  Functions are plain numpy functions
over numbers and arrays (float32 in, float32 out; float64 otherwise).  Angles
are in radians unless the name says ``_deg``.

References
----------
.. [1] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009), as
   quoted in the NPGR010 radiometry lab (``shared/seed/radiometry-lab.txt``).
.. [2] IAU 2015 Resolution B3 (nominal solar radius 695 700 km) and IAU 2012
   Resolution B2 (astronomical unit 149 597 870.7 km).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SOLAR_RADIUS_KM",
    "ASTRONOMICAL_UNIT_KM",
    "PERIHELION_AU",
    "APHELION_AU",
    "DEFAULT_SUN_SKY_LUMINANCE_RATIO",
    "sun_solid_angle",
    "sun_sky_luminance_ratio",
    "solid_angle_to_angular_diameter",
    "angular_diameter_to_solid_angle",
    "true_sun_solid_angle",
]

SOLAR_RADIUS_KM = 695_700.0
ASTRONOMICAL_UNIT_KM = 149_597_870.7
# Earth's orbit (J2000 mean elements): a(1 -/+ e), e = 0.0167086.
PERIHELION_AU = 1.0 - 0.0167086
APHELION_AU = 1.0 + 0.0167086
DEFAULT_SUN_SKY_LUMINANCE_RATIO = 300_000.0


def _float_dtype(*values):
    """float32 if every input is float32, else float64 (colour-science style)."""
    arrays = [np.asarray(v) for v in values]
    if arrays and all(a.dtype == np.float32 for a in arrays):
        return np.float32
    return np.float64


def _as_float(value, dtype, name):
    a = np.asarray(value)
    if a.dtype.kind not in "fiub":
        raise ValueError(f"{name} must be numeric, got {a.dtype} ({value!r})")
    return a.astype(dtype, copy=False)


def _out(a):
    return a[()] if isinstance(a, np.ndarray) and a.ndim == 0 else a


def sun_solid_angle(sun_sky_luminance_ratio, ratio_lit_shadow, zenith_deg=0.0,
                    sky_view_factor=1.0):
    """Solid angle of the sun from the lit/shadow illuminance ratio.

    A horizontal surface lit by a sun of luminance :math:`L_{sun}` subtending
    :math:`\\Omega` at zenith angle :math:`\\theta_z` and a uniform sky of
    luminance :math:`L_{sky}` receives :math:`E_{lit} = L_{sun}\\Omega\\cos\\theta_z
    + \\pi L_{sky}`; a shadowed point that sees a fraction :math:`V` of the sky
    receives :math:`E_{shadow} = V\\pi L_{sky}`.  With :math:`k = E_{lit}/E_{shadow}`
    and :math:`\\rho = L_{sun}/L_{sky}`:

    .. math:: \\Omega = \\frac{(kV - 1)\\,\\pi}{\\rho\\cos\\theta_z}

    Parameters
    ----------
    sun_sky_luminance_ratio
        :math:`\\rho = L_{sun}/L_{sky}` [1], > 0 (Levoy: 300 000).
    ratio_lit_shadow
        :math:`k = E_{lit}/E_{shadow}` [1].
    zenith_deg
        Solar zenith angle :math:`\\theta_z` [°], in [0, 90).
    sky_view_factor
        Fraction :math:`V` of the uniform sky's irradiance that reaches the
        shadowed point [1], in (0, 1].

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Omega` [sr].  A value <= 0 means :math:`kV \\le 1`: the data
        show no direct sun, and the caller must say so rather than report it.

    Raises
    ------
    ValueError
        If :math:`\\rho \\le 0`, the zenith is outside [0, 90) or :math:`V`
        outside (0, 1]; the message names the argument.

    References
    ----------
    :cite:`Levoy2009`, see [1]_ in the module docstring.

    Examples
    --------
    The seed's split, 80 % sun and 20 % sky, is k = 5:

    >>> float(sun_solid_angle(300000, 5.0))  # 4 pi / 300000
    4.18879020...e-05
    """
    dtype = _float_dtype(sun_sky_luminance_ratio, ratio_lit_shadow)
    rho = _as_float(sun_sky_luminance_ratio, dtype, "sun_sky_luminance_ratio")
    k = _as_float(ratio_lit_shadow, dtype, "ratio_lit_shadow")
    z = _as_float(zenith_deg, np.float64, "zenith_deg")
    v = _as_float(sky_view_factor, np.float64, "sky_view_factor")
    if np.any(rho <= 0):
        raise ValueError(f"sun_sky_luminance_ratio must be > 0, got {sun_sky_luminance_ratio!r}")
    if np.any((z < 0) | (z >= 90)):
        raise ValueError(f"zenith_deg must be in [0, 90), got {zenith_deg!r}: "
                         "the sun must be above the horizon")
    if np.any((v <= 0) | (v > 1)):
        raise ValueError(f"sky_view_factor must be in (0, 1], got {sky_view_factor!r}")
    cos_z = np.cos(np.deg2rad(z))
    omega = (k * v - 1.0) * np.pi / (rho * cos_z)
    return _out(np.asarray(omega, dtype=dtype))


def sun_sky_luminance_ratio(sun_solid_angle_sr, ratio_lit_shadow, zenith_deg=0.0,
                            sky_view_factor=1.0):
    """The inverse question: :math:`\\rho = (kV - 1)\\pi / (\\Omega\\cos\\theta_z)`.

    Parameters
    ----------
    sun_solid_angle_sr
        :math:`\\Omega` [sr], > 0.
    ratio_lit_shadow, zenith_deg, sky_view_factor
        As in :func:`sun_solid_angle`.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\rho = L_{sun}/L_{sky}` [1].

    Examples
    --------
    >>> round(float(sun_sky_luminance_ratio(6.8e-5, 5.0)))
    184800
    """
    # The formula is symmetric in rho and Omega, so one implementation serves both.
    return sun_solid_angle(sun_solid_angle_sr, ratio_lit_shadow, zenith_deg, sky_view_factor)


def solid_angle_to_angular_diameter(solid_angle_sr):
    """Apparent angular diameter [rad] of a disc (spherical cap) of solid angle Ω.

    :math:`\\Omega = 2\\pi(1 - \\cos a) = 4\\pi\\sin^2(a/2)` for half-angle
    :math:`a`, so the diameter is :math:`4\\arcsin\\sqrt{\\Omega / 4\\pi}`:
    the half-angle form keeps every digit for a sun-sized cap.

    Parameters
    ----------
    solid_angle_sr
        Ω [sr], in [0, 4π]; NaN propagates.

    Returns
    -------
    numpy.ndarray or float
        Angular diameter [rad].

    Examples
    --------
    >>> float(np.rad2deg(solid_angle_to_angular_diameter(6.794e-5)))  # doctest: +ELLIPSIS
    0.5329...
    """
    dtype = _float_dtype(solid_angle_sr)
    om = _as_float(solid_angle_sr, dtype, "solid_angle_sr")
    if np.any(om < 0) or np.any(om > 4 * np.pi * (1 + 1e-12)):
        raise ValueError(f"solid_angle_sr must be in [0, 4 pi], got {solid_angle_sr!r}")
    s = np.sqrt(np.clip(om / (4 * np.pi), 0.0, 1.0))
    return _out(np.asarray(4.0 * np.arcsin(s), dtype=dtype))


def angular_diameter_to_solid_angle(diameter):
    """Solid angle [sr] of a cap of angular diameter ``diameter`` [rad]: 4π sin²(d/4).

    Examples
    --------
    >>> float(angular_diameter_to_solid_angle(np.deg2rad(0.533)))  # doctest: +ELLIPSIS
    6.80...e-05
    """
    dtype = _float_dtype(diameter)
    d = _as_float(diameter, dtype, "diameter")
    if np.any(d < 0) or np.any(d > 2 * np.pi * (1 + 1e-12)):
        raise ValueError(f"diameter must be in [0, 2 pi], got {diameter!r}")
    return _out(np.asarray(4 * np.pi * np.sin(d / 4.0) ** 2, dtype=dtype))


def true_sun_solid_angle(distance_au=1.0):
    """Solid angle [sr] of the solar disc seen from ``distance_au`` [AU].

    The cap half-angle is :math:`\\arcsin(R_\\odot/D)`; :math:`2\\pi(1-\\cos a)`
    is evaluated as :math:`2\\pi x^2 / (1 + \\sqrt{1 - x^2})` with
    :math:`x = R_\\odot/D` so that nothing cancels.

    Parameters
    ----------
    distance_au
        Earth-Sun distance [AU]; 1 gives the annual mean (about 6.794e-5 sr),
        :data:`PERIHELION_AU` and :data:`APHELION_AU` the yearly extremes.

    Examples
    --------
    >>> float(true_sun_solid_angle())  # doctest: +ELLIPSIS
    6.794...e-05
    """
    d = np.asarray(distance_au, dtype=np.float64)
    if np.any(d * ASTRONOMICAL_UNIT_KM <= SOLAR_RADIUS_KM):
        raise ValueError(f"distance_au must exceed the solar radius, got {distance_au!r}")
    x = SOLAR_RADIUS_KM / (d * ASTRONOMICAL_UNIT_KM)
    return _out(2 * np.pi * x * x / (1.0 + np.sqrt(1.0 - x * x)))
