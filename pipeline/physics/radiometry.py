r"""Radiometry: the closed forms shared by the lab exercises and the photo pipeline.

Every formula the pipeline uses lives here once; :mod:`sunshade.app.sun` and the
``sunshade lab`` command both import it.  Functions are plain numpy functions
over numbers and arrays (float32 in, float32 out; float64 otherwise).  Angles
are in radians unless the name says ``_deg``.

Numerical stability: the textbook forms of the cap area
:math:`2\pi(1-\cos\theta_0)`, the sphere's solid angle
:math:`2\pi(1-\sqrt{1-(R/D)^2})` and the linear spot's
:math:`(\sin\beta-\sin\alpha)/(\beta-\alpha)` cancel catastrophically for a
sun-sized cap (4.65e-3 rad), :math:`D \gg R` and :math:`\beta \to \alpha`.
The functions here use half-angle, rationalised and series forms instead; they
are accurate to a few ulp over the whole domain (``docs/stability.md`` has the
measured errors of both forms; ``tests/physics/test_radiometry.py`` checks them against
mpmath).

Invalid input: an out-of-range argument raises :class:`ValueError` naming it.
NaN policy: a NaN scalar, or an array that is NaN throughout, raises
:class:`ValueError` (it is a bug upstream, not data); an array that mixes valid
values and NaN propagates NaN elementwise (missing samples stay missing) and
range checks look at the valid elements only.

References
----------
.. [1] Levoy, M. "How dark are outdoor shadows?", Stanford CS178 (2009), as
   quoted in the NPGR010 radiometry lab (``shared/seed/radiometry-lab.txt``).
.. [2] IAU 2015 Resolution B3 (nominal solar radius 695 700 km) and IAU 2012
   Resolution B2 (astronomical unit 149 597 870.7 km).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "SOLAR_RADIUS_KM",
    "ASTRONOMICAL_UNIT_KM",
    "PERIHELION_AU",
    "APHELION_AU",
    "DEFAULT_SUN_SKY_LUMINANCE_RATIO",
    "SUN_DISC_ABOVE_HORIZON_ZENITH_DEG",
    "largest_cap_above_horizon",
    "sun_solid_angle",
    "sun_sky_luminance_ratio",
    "solid_angle_to_angular_diameter",
    "true_sun_solid_angle",
    "sphere_area",
    "spherical_cap_area",
    "spherical_wedge_area",
    "plane_solid_angle",
    "sphere_solid_angle",
    "isotropic_point_flux",
    "cosine_spot_flux",
    "linear_spot_flux",
    "point_source_irradiance",
    "projected_cap_solid_angle",
    "area_source_irradiance",
    "disc_irradiance",
    "sphere_irradiance",
    "sky_irradiance",
    "lambertian_radiosity",
    "lambertian_flux",
    "sampled_lambertian_flux",
    "sun_fraction_to_lit_shadow_ratio",
]


SOLAR_RADIUS_KM = 695_700.0


ASTRONOMICAL_UNIT_KM = 149_597_870.7


# Earth's orbit (J2000 mean elements): a(1 -/+ e), e = 0.0167086.
PERIHELION_AU = 1.0 - 0.0167086


APHELION_AU = 1.0 + 0.0167086


DEFAULT_SUN_SKY_LUMINANCE_RATIO = 300_000.0


#: The largest solar zenith [°] at which the whole solar disc is above a level horizon: 90° less
#: the sun's largest apparent radius, asin(R_sun / d) at perihelion (0.2710°), so 89.729°.
#: Beyond it part of the disc is below the horizon and the horizontal irradiance is no longer
#: L_sun Ω cos θz (exact, up to 1 - Ω/4π, only for a whole cap above the plane: see
#: :func:`projected_cap_solid_angle`), and Ω ∝ 1/cos θz has lost its precision: there a
#: 0.01° zenith error moves Ω by 3.7 %.
SUN_DISC_ABOVE_HORIZON_ZENITH_DEG = 90.0 - math.degrees(
    math.asin(SOLAR_RADIUS_KM / (PERIHELION_AU * ASTRONOMICAL_UNIT_KM)))


def largest_cap_above_horizon(zenith_deg):
    """The largest solid angle [sr] of a disc centred ``zenith_deg`` from the zenith, wholly above the horizon.

    A spherical cap of half-angle :math:`a` centred at zenith angle :math:`\\theta`
    stays above the horizon while :math:`\\theta + a \\le 90°`, so its solid
    angle :math:`2\\pi(1 - \\cos a)` is at most :math:`2\\pi(1 - \\sin\\theta)`:
    the whole hemisphere for a sun overhead, nothing at the horizon.  A sun
    inferred larger than this would have to be larger than the sky above the
    horizon (the lab's refusal in :mod:`sunshade.app.lab`).

    Parameters
    ----------
    zenith_deg
        Zenith angle of the disc's centre [°], in [0, 90].

    Returns
    -------
    numpy.ndarray or float
        :math:`2\\pi(1 - \\sin\\theta)` [sr], evaluated as
        :math:`2\\pi\\cos^2\\theta / (1 + \\sin\\theta)` so that nothing cancels near the horizon.

    Examples
    --------
    >>> round(float(largest_cap_above_horizon(0.0)), 6)  # the hemisphere
    6.283185
    >>> float(largest_cap_above_horizon(SUN_DISC_ABOVE_HORIZON_ZENITH_DEG)) > float(true_sun_solid_angle())
    True
    """
    z = _checked(zenith_deg, np.float64, "zenith_deg", lo=0.0, hi=90.0)
    t = np.deg2rad(z)
    return _out(2 * np.pi * np.cos(t) ** 2 / (1.0 + np.sin(t)))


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
    >>> round(float(np.rad2deg(solid_angle_to_angular_diameter(6.794e-5))), 4)
    0.5329
    """
    dtype = _float_dtype(solid_angle_sr)
    om = _as_float(solid_angle_sr, dtype, "solid_angle_sr")
    if np.any(om < 0) or np.any(om > 4 * np.pi * (1 + 1e-12)):
        raise ValueError(f"solid_angle_sr must be in [0, 4 pi], got {solid_angle_sr!r}")
    s = np.sqrt(np.clip(om / (4 * np.pi), 0.0, 1.0))
    return _out(np.asarray(4.0 * np.arcsin(s), dtype=dtype))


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


def _checked(value, dtype, name, *, lo=None, hi=None, lo_open=False, hi_open=False):
    """``value`` as a ``dtype`` array; ValueError naming ``name`` if out of range.

    NaN elements are skipped by the range check (they propagate), but an input
    that is NaN throughout is rejected: there is nothing valid to propagate.
    """
    a = _as_float(value, dtype, name)
    nan = np.isnan(a)
    if a.size and nan.all():
        raise ValueError(f"{name} is NaN ({value!r}); NaN is accepted only inside an array "
                         "that also holds valid values, where it propagates")
    valid = a[~nan]
    bad = np.zeros(valid.shape, dtype=bool)
    if lo is not None:
        bad |= (valid <= lo) if lo_open else (valid < lo)
    if hi is not None:
        bad |= (valid >= hi) if hi_open else (valid > hi)
    if bad.any():
        if lo is not None and hi is not None:
            rng = f"in {'(' if lo_open else '['}{_fmt(lo)}, {_fmt(hi)}{')' if hi_open else ']'}"
        elif lo is not None:
            rng = f"{'>' if lo_open else '>='} {_fmt(lo)}"
        else:
            rng = f"{'<' if hi_open else '<='} {_fmt(hi)}"
        raise ValueError(f"{name} must be {rng}, got {float(valid[bad][0])!r}")
    return a


def _fmt(x):
    for text, v in (("pi", np.pi), ("pi/2", np.pi / 2), ("2 pi", 2 * np.pi)):
        if float(x) == float(np.float32(v)) or float(x) == v:
            return text
    return repr(float(x))


def _first_bad(mask, *arrays):
    idx = np.argwhere(np.broadcast_to(mask, np.broadcast(*arrays).shape))[0]
    return tuple(float(np.broadcast_to(a, mask.shape)[tuple(idx)]) for a in arrays)


def sphere_area(r=1.0):
    """Surface area of a sphere of radius ``r``: :math:`A = 4\\pi r^2`.

    .. math:: A = \\int_0^{2\\pi}\\int_0^{\\pi} r^2\\sin\\theta\\,d\\theta\\,d\\phi

    Parameters
    ----------
    r
        Radius [m] (any length unit), >= 0.

    Returns
    -------
    numpy.ndarray or float
        Area [m²] (the unit squared); for ``r = 1`` the full solid angle [sr].

    Examples
    --------
    >>> float(sphere_area()) / np.pi
    4.0
    >>> sphere_area(np.float32(2)).dtype
    dtype('float32')
    """
    dtype = _float_dtype(r)
    a = _checked(r, dtype, "r", lo=0)
    return _out(np.asarray(dtype(4 * np.pi) * a * a, dtype=dtype))


def spherical_cap_area(theta0):
    """Area of the unit-sphere cap :math:`\\theta \\le \\theta_0` (its solid angle).

    .. math:: A = \\int_0^{2\\pi}\\int_0^{\\theta_0}\\sin\\theta\\,d\\theta\\,d\\phi
              = 2\\pi(1-\\cos\\theta_0) = 4\\pi\\sin^2(\\theta_0/2)

    The half-angle form is used: :math:`1-\\cos\\theta_0` loses every digit in
    float32 and half of them in float64 for a sun-sized cap
    (:math:`\\theta_0 = 4.65\\times10^{-3}`), and is 0 for
    :math:`\\theta_0 < 10^{-8}`; :math:`\\sin^2` keeps full precision.

    Parameters
    ----------
    theta0
        Cap half-angle (polar angle from the pole) [rad], in [0, π].

    Returns
    -------
    numpy.ndarray or float
        Area of the cap [sr] (multiply by :math:`r^2` for a sphere of radius
        :math:`r`); 0 for :math:`\\theta_0 = 0`, :math:`4\\pi` for
        :math:`\\theta_0 = \\pi`.

    Examples
    --------
    >>> round(float(spherical_cap_area(np.pi / 2)) / np.pi, 15)  # a hemisphere
    2.0
    >>> print(f"{float(spherical_cap_area(1e-9)):.15g}")  # pi theta0^2; 1 - cos gives 0
    3.14159265358979e-18
    """
    dtype = _float_dtype(theta0)
    t = _checked(theta0, dtype, "theta0", lo=0, hi=dtype(np.pi))
    s = np.sin(t / dtype(2))
    return _out(np.asarray(dtype(4 * np.pi) * s * s, dtype=dtype))


def spherical_wedge_area(phi0):
    """Area of the unit-sphere wedge (lune) :math:`0 \\le \\phi \\le \\phi_0`.

    .. math:: A = \\int_0^{\\phi_0}\\int_0^{\\pi}\\sin\\theta\\,d\\theta\\,d\\phi
              = 2\\phi_0

    Parameters
    ----------
    phi0
        Dihedral angle of the wedge [rad], in [0, 2π].

    Returns
    -------
    numpy.ndarray or float
        Area [sr] (exact: one multiplication by 2).

    Examples
    --------
    >>> float(spherical_wedge_area(np.pi)) / np.pi
    2.0
    """
    dtype = _float_dtype(phi0)
    p = _checked(phi0, dtype, "phi0", lo=0, hi=dtype(2 * np.pi))
    return _out(np.asarray(2 * p, dtype=dtype))


def plane_solid_angle():
    """Solid angle of an infinite plane seen from any point off it: :math:`2\\pi`.

    .. math:: \\Omega = \\int_{\\mathbb{R}^2}\\frac{h\\,dA}{(h^2 + \\rho^2)^{3/2}}
              = \\int_0^{\\infty}\\frac{2\\pi h\\rho\\,d\\rho}{(h^2+\\rho^2)^{3/2}}
              = 2\\pi,

    independent of the distance :math:`h > 0`: every direction of the half
    space towards the plane meets it.

    Returns
    -------
    float
        :math:`2\\pi` [sr].

    Examples
    --------
    >>> plane_solid_angle() == 2 * np.pi
    True
    """
    return 2.0 * np.pi


def sphere_solid_angle(R, D):
    """Solid angle of a sphere of radius ``R`` whose centre is at distance ``D``.

    The sphere fills the cone of half-angle :math:`a = \\arcsin(R/D)`:

    .. math:: \\Omega = 2\\pi\\left(1-\\sqrt{1-(R/D)^2}\\right)
              = \\frac{2\\pi x^2}{1 + \\sqrt{\\frac{D-R}{D}(1+x)}},\\quad x = R/D

    The rationalised right-hand form has no cancellation: the naive one is 0
    for :math:`D/R > 10^8` in float64 (the sun seen from the Earth,
    :math:`D/R \\approx 215`, already loses 5 digits), and :math:`D - R` is
    exact for :math:`D \\le 2R`, so :math:`D \\to R` keeps full precision too.

    Parameters
    ----------
    R
        Sphere radius [m], >= 0.
    D
        Distance from the observer to the centre [m], > 0 and >= ``R``
        (the observer is outside or on the sphere).

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Omega` [sr]: 0 for ``R = 0``, :math:`2\\pi` for ``D = R``,
        :math:`\\approx \\pi (R/D)^2` for :math:`D \\gg R`.

    Raises
    ------
    ValueError
        If ``R < 0``, ``D <= 0`` or ``R > D``; the message names the argument.

    Examples
    --------
    >>> round(float(sphere_solid_angle(1.0, 2.0)) / np.pi, 15)  # 2 (1 - sqrt(3)/2)
    0.267949192431123
    >>> print(f"{float(sphere_solid_angle(1.0, 1e10)) / np.pi:.15g}")  # (R/D)^2; naive: 0
    1e-20
    """
    dtype = _float_dtype(R, D)
    r = _checked(R, dtype, "R", lo=0)
    d = _checked(D, dtype, "D", lo=0, lo_open=True, hi=np.finfo(dtype).max)
    inside = r > d
    if np.any(inside):
        rv, dv = _first_bad(inside, r, d)
        raise ValueError(f"R must be <= D (the observer would be inside the sphere), "
                         f"got R={rv!r}, D={dv!r}")
    x = r / d
    c = np.sqrt((d - r) / d * (1 + x))
    return _out(np.asarray(dtype(2 * np.pi) * (x * x) / (1 + c), dtype=dtype))


def isotropic_point_flux(I):
    """Flux of an isotropic point light: :math:`\\Phi = \\int_{S^2} I\\,d\\omega = 4\\pi I`.

    Parameters
    ----------
    I
        Radiant intensity [W sr⁻¹] (or [cd] for luminous flux in [lm]), >= 0.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Phi` [W].

    Examples
    --------
    >>> float(isotropic_point_flux(1.0)) / np.pi
    4.0
    """
    dtype = _float_dtype(I)
    i = _checked(I, dtype, "I", lo=0)
    return _out(np.asarray(dtype(4 * np.pi) * i, dtype=dtype))


def cosine_spot_flux(I0, s):
    """Flux of a cosine spot light :math:`I(\\omega) = I_0\\max(0, \\omega\\cdot d)^s`.

    .. math:: \\Phi = I_0\\int_0^{2\\pi}\\int_0^{\\pi/2}\\cos^s\\theta\\sin\\theta
              \\,d\\theta\\,d\\phi = \\frac{2\\pi I_0}{s+1}

    The closed form has no cancellation for any :math:`s \\ge 0`; ``s = 0`` is
    a hemisphere of constant intensity, :math:`2\\pi I_0`.

    Parameters
    ----------
    I0
        On-axis intensity [W sr⁻¹], >= 0.
    s
        Fall-off exponent [1], >= 0.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Phi` [W].

    Examples
    --------
    >>> float(cosine_spot_flux(1.0, 0.0)) / np.pi
    2.0
    >>> float(cosine_spot_flux(1.0, 1.0)) / np.pi  # a Lambertian emitter: pi I0
    1.0
    """
    dtype = _float_dtype(I0, s)
    i = _checked(I0, dtype, "I0", lo=0)
    e = _checked(s, dtype, "s", lo=0)
    return _out(np.asarray(dtype(2 * np.pi) * i / (1 + e), dtype=dtype))


# Taylor coefficients of g(h) = 1 - sin(h)/h = sum_k (-1)^(k+1) h^(2k) / (2k+1)!,
# enough terms that the truncation is below 2^-53 relative for h <= 1.5.
_ONE_MINUS_SINC_COEFFS = tuple((-1) ** (k + 1) / float(np.prod(np.arange(1, 2 * k + 2, dtype=float)))
                               for k in range(1, 13))


_ONE_MINUS_SINC_SERIES_MAX = 1.5


def _one_minus_sinc(h):
    """``1 - sin(h)/h`` for ``h >= 0`` without cancellation at small ``h``."""
    dtype = h.dtype.type
    t = h * h
    acc = np.zeros_like(h)
    for c in reversed(_ONE_MINUS_SINC_COEFFS):
        acc = dtype(c) + t * acc
    series = t * acc
    # Beyond 1.5 the direct form loses < 2 bits, and only where the
    # 2 sin^2(m/2) >= 0.9 term of the linear spot dominates anyway.
    with np.errstate(divide="ignore", invalid="ignore"):
        direct = 1 - np.sin(h) / h
    return np.where(h <= _ONE_MINUS_SINC_SERIES_MAX, series, direct)


def linear_spot_flux(I0, alpha, beta):
    """Flux of a spot light with a linear angular fall-off between α and β.

    :math:`I(\\theta) = I_0` for :math:`\\theta \\le \\alpha`,
    :math:`I_0(\\beta-\\theta)/(\\beta-\\alpha)` for :math:`\\alpha<\\theta<\\beta`,
    0 beyond; the seed's equation (5):

    .. math:: \\Phi = 2\\pi I_0\\left[1 - \\frac{\\sin\\beta - \\sin\\alpha}
              {\\beta - \\alpha}\\right]
              = 2\\pi I_0\\left[2\\sin^2\\frac{m}{2} + \\cos m\\,
              \\left(1 - \\frac{\\sin h}{h}\\right)\\right]

    with :math:`m = (\\alpha+\\beta)/2`, :math:`h = (\\beta-\\alpha)/2`, from
    :math:`\\sin\\beta-\\sin\\alpha = 2\\cos m\\sin h`.  The difference quotient
    of (5) cancels as :math:`\\beta \\to \\alpha` (it is 0/0 at
    :math:`\\alpha = \\beta`) and the outer :math:`1 - \\cdot` cancels for a
    narrow spot; here :math:`1 - \\sin h / h` comes from its Taylor series for
    :math:`h \\le 1.5`, and for :math:`m > \\pi/3` (where
    :math:`f \\ge 1/2` cannot cancel) the equivalent
    :math:`1 - \\cos m\\,(\\sin h/h)` is used.
    :math:`\\alpha = \\beta` gives the hard-edged cone
    :math:`2\\pi I_0(1-\\cos\\alpha)`.

    Parameters
    ----------
    I0
        Intensity inside the inner cone [W sr⁻¹], >= 0.
    alpha
        Inner cone half-angle [rad], in [0, π].
    beta
        Outer cone half-angle [rad], in [α, π].

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Phi` [W].

    Raises
    ------
    ValueError
        If ``beta < alpha`` or an angle is outside [0, π]; names the argument.

    Examples
    --------
    >>> round(float(linear_spot_flux(1.0, 0.0, np.pi)) / np.pi, 15)  # 2 pi (1 - 0)
    2.0
    >>> a = 0.3
    >>> bool(np.isclose(linear_spot_flux(1.0, a, a), 2 * np.pi * (1 - np.cos(a)), rtol=1e-15))
    True
    """
    dtype = _float_dtype(I0, alpha, beta)
    i = _checked(I0, dtype, "I0", lo=0)
    a = _checked(alpha, dtype, "alpha", lo=0, hi=dtype(np.pi))
    b = _checked(beta, dtype, "beta", lo=0, hi=dtype(np.pi))
    reversed_ = b < a
    if np.any(reversed_):
        av, bv = _first_bad(reversed_, a, b)
        raise ValueError(f"beta must be >= alpha (the fall-off ends after it starts), "
                         f"got alpha={av!r}, beta={bv!r}")
    h = (b - a) / dtype(2)
    m = a + h
    g = _one_minus_sinc(h)
    c = np.cos(m)
    sm = np.sin(m / dtype(2))
    # Sum of positive terms for a narrow cone (m < pi/3, where 1 - cos m would
    # cancel); beyond it f >= 1/2 and 1 - cos(m) sinc(h) loses at most a bit.
    f = np.where(c >= dtype(0.5), 2 * sm * sm + c * g, 1 - c * (1 - g))
    return _out(np.asarray(dtype(2 * np.pi) * i * f, dtype=dtype))


def point_source_irradiance(I, h, theta):
    """Irradiance on a plane from a point source at height ``h``.

    .. math:: E = \\frac{d\\Phi}{dA} = I\\frac{d\\omega}{dA}
              = I\\frac{\\cos\\theta}{\\lVert p - x\\rVert^2}
              = I\\frac{\\cos^3\\theta}{h^2}

    where θ is the angle between the plane's normal and the direction from
    the point :math:`x` to the source :math:`p`.

    Parameters
    ----------
    I
        Intensity of the source towards :math:`x` [W sr⁻¹], >= 0.
    h
        Height of the source above the plane [m], > 0.
    theta
        Angle of incidence at :math:`x` [rad], in [0, π/2].

    Returns
    -------
    numpy.ndarray or float
        :math:`E` [W m⁻²].

    Examples
    --------
    >>> float(point_source_irradiance(4.0, 2.0, 0.0))
    1.0
    >>> round(float(point_source_irradiance(8.0, 1.0, np.pi / 3)), 12)  # 8 / 2^3
    1.0
    """
    dtype = _float_dtype(I, h, theta)
    i = _checked(I, dtype, "I", lo=0)
    hh = _checked(h, dtype, "h", lo=0, lo_open=True)
    t = _checked(theta, dtype, "theta", lo=0, hi=dtype(np.pi / 2))
    c = np.cos(t)
    q = c / hh  # squared after the division so that small h does not overflow first
    return _out(np.asarray(i * c * q * q, dtype=dtype))


def projected_cap_solid_angle(half_angle, zenith=0.0):
    """Projected solid angle of a cone of half-angle ``a`` centred at zenith θ.

    For a cap entirely above the receiver's horizon
    (:math:`a + \\theta \\le \\pi/2`),

    .. math:: \\tilde\\Omega = \\int_{cap}\\cos\\theta'\\,d\\omega
              = \\pi\\sin^2 a\\,\\cos\\theta

    (the seed's :math:`\\tilde\\Omega` of a uniform area source).

    Parameters
    ----------
    half_angle
        Cone half-angle :math:`a` [rad], in [0, π/2].
    zenith
        Angle θ between the receiver's normal and the cone axis [rad], in
        [0, π/2], with :math:`a + \\theta \\le \\pi/2`.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\tilde\\Omega` [sr].

    Examples
    --------
    >>> float(projected_cap_solid_angle(np.pi / 2)) / np.pi  # the hemisphere
    1.0
    """
    dtype = _float_dtype(half_angle, zenith)
    a = _checked(half_angle, dtype, "half_angle", lo=0, hi=dtype(np.pi / 2))
    z = _checked(zenith, dtype, "zenith", lo=0, hi=dtype(np.pi / 2))
    below = a + z > dtype(np.pi / 2) * (1 + 4 * np.finfo(dtype).eps)
    if np.any(below):
        av, zv = _first_bad(below, a, z)
        raise ValueError(f"half_angle + zenith must be <= pi/2 (the cap must lie above the "
                         f"horizon), got half_angle={av!r}, zenith={zv!r}")
    s = np.sin(a)
    return _out(np.asarray(dtype(np.pi) * s * s * np.cos(z), dtype=dtype))


def area_source_irradiance(L, projected_solid_angle):
    """Irradiance from a uniform Lambertian source: :math:`E = L\\tilde\\Omega`.

    .. math:: E = \\int_{H^2} L\\cos\\theta\\,d\\omega
              = L\\int_{\\Omega}\\cos\\theta\\,d\\omega = L\\tilde\\Omega

    Parameters
    ----------
    L
        Radiance of the source [W m⁻² sr⁻¹], >= 0.
    projected_solid_angle
        :math:`\\tilde\\Omega` [sr], in [0, π] (e.g. from
        :func:`projected_cap_solid_angle`).

    Returns
    -------
    numpy.ndarray or float
        :math:`E` [W m⁻²].

    Examples
    --------
    >>> float(area_source_irradiance(2.0, np.pi)) / np.pi
    2.0
    """
    dtype = _float_dtype(L, projected_solid_angle)
    lum = _checked(L, dtype, "L", lo=0)
    om = _checked(projected_solid_angle, dtype, "projected_solid_angle", lo=0, hi=dtype(np.pi))
    return _out(np.asarray(lum * om, dtype=dtype))


def disc_irradiance(L, radius, distance):
    """Irradiance on the axis of a uniform Lambertian disc facing the receiver.

    The disc subtends a cone of half-angle :math:`a` with
    :math:`\\sin a = r/\\sqrt{r^2 + d^2}`, so

    .. math:: E = \\pi L\\sin^2 a = \\frac{\\pi L r^2}{r^2 + d^2}

    computed as :math:`\\pi L\\,(r/\\mathrm{hypot}(r, d))^2`; the naive
    :math:`\\pi L(1-\\cos^2 a)` cancels for :math:`r \\ll d`.

    Parameters
    ----------
    L
        Radiance of the disc [W m⁻² sr⁻¹], >= 0.
    radius
        Disc radius :math:`r` [m], >= 0.
    distance
        Distance :math:`d` from the receiver to the disc's centre along the
        common normal [m], >= 0 (0: the disc touches the receiver and fills
        its hemisphere, :math:`E = \\pi L`).

    Returns
    -------
    numpy.ndarray or float
        :math:`E` [W m⁻²]; 0 for ``radius = 0``.

    Examples
    --------
    >>> round(float(disc_irradiance(1.0, 1.0, 1.0)) / np.pi, 15)
    0.5
    >>> print(f"{float(disc_irradiance(1.0, 1e-10, 1.0)) / np.pi:.15g}")  # (r/d)^2
    1e-20
    """
    dtype = _float_dtype(L, radius, distance)
    lum = _checked(L, dtype, "L", lo=0)
    r = _checked(radius, dtype, "radius", lo=0)
    d = _checked(distance, dtype, "distance", lo=0)
    hyp = np.hypot(r, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(hyp == 0, dtype(0), r / hyp)  # NaN must stay NaN, not become 0
    return _out(np.asarray(dtype(np.pi) * lum * s * s, dtype=dtype))


def sphere_irradiance(L, R, D, theta):
    """Irradiance from a uniform Lambertian sphere at zenith angle θ.

    A sphere of radius :math:`R` at distance :math:`D` fills a cone of
    half-angle :math:`\\arcsin(R/D)`; entirely above the horizon
    (:math:`\\arcsin(R/D) + \\theta \\le \\pi/2`) its projected solid angle is
    :math:`\\pi (R/D)^2\\cos\\theta`:

    .. math:: E = \\pi L\\left(\\frac{R}{D}\\right)^2\\cos\\theta

    Parameters
    ----------
    L
        Radiance of the sphere [W m⁻² sr⁻¹], >= 0.
    R
        Radius [m], >= 0.
    D
        Distance to the centre [m], > 0, >= ``R``.
    theta
        Zenith angle of the centre seen from the receiver [rad], in [0, π/2].

    Returns
    -------
    numpy.ndarray or float
        :math:`E` [W m⁻²].

    Raises
    ------
    ValueError
        If the sphere dips below the horizon (the formula would then need the
        clipped cap), or an argument is out of range.

    Examples
    --------
    >>> float(sphere_irradiance(1.0, 1.0, 2.0, 0.0)) / np.pi
    0.25
    """
    dtype = _float_dtype(L, R, D, theta)
    lum = _checked(L, dtype, "L", lo=0)
    r = _checked(R, dtype, "R", lo=0)
    d = _checked(D, dtype, "D", lo=0, lo_open=True)
    t = _checked(theta, dtype, "theta", lo=0, hi=dtype(np.pi / 2))
    inside = r > d
    if np.any(inside):
        rv, dv = _first_bad(inside, r, d)
        raise ValueError(f"R must be <= D (the receiver would be inside the sphere), "
                         f"got R={rv!r}, D={dv!r}")
    x = r / d
    below = np.arcsin(np.clip(x, 0, 1)) + t > dtype(np.pi / 2) * (1 + 4 * np.finfo(dtype).eps)
    if np.any(below):
        xv, tv = _first_bad(below, x, t)
        raise ValueError(f"theta + arcsin(R/D) must be <= pi/2 (the sphere must lie above the "
                         f"horizon), got theta={tv!r}, arcsin(R/D)={float(np.arcsin(xv))!r}")
    return _out(np.asarray(dtype(np.pi) * lum * x * x * np.cos(t), dtype=dtype))


def sky_irradiance(L, sky_view_factor=1.0):
    """Irradiance on a horizontal plane under a uniform sky: :math:`E = \\pi L V`.

    .. math:: E = \\int_0^{2\\pi}\\int_0^{\\pi/2} L\\cos\\theta\\sin\\theta
              \\,d\\theta\\,d\\phi = \\pi L

    Parameters
    ----------
    L
        Sky radiance [W m⁻² sr⁻¹] (or luminance [cd m⁻²]), >= 0.
    sky_view_factor
        Fraction :math:`V` of the sky's irradiance that reaches the point [1],
        in [0, 1].

    Returns
    -------
    numpy.ndarray or float
        :math:`E` [W m⁻²] (or [lx]).

    Examples
    --------
    >>> float(sky_irradiance(1.0)) == np.pi
    True
    """
    dtype = _float_dtype(L)  # the default V = 1.0 must not promote float32 input
    lum = _checked(L, dtype, "L", lo=0)
    v = _checked(sky_view_factor, dtype, "sky_view_factor", lo=0, hi=1)
    return _out(np.asarray(dtype(np.pi) * lum * v, dtype=dtype))


def lambertian_radiosity(L):
    """Radiant exitance (radiosity) of a Lambertian emitter: :math:`B = \\pi L`.

    .. math:: B = \\int_{H^2} L\\cos\\theta\\,d\\omega = \\pi L

    Parameters
    ----------
    L
        Emitted radiance [W m⁻² sr⁻¹], >= 0.

    Returns
    -------
    numpy.ndarray or float
        :math:`B` [W m⁻²].

    Examples
    --------
    >>> float(lambertian_radiosity(1.0)) == np.pi
    True
    """
    dtype = _float_dtype(L)
    lum = _checked(L, dtype, "L", lo=0)
    return _out(np.asarray(dtype(np.pi) * lum, dtype=dtype))


def lambertian_flux(L, area):
    """Total flux of a uniform Lambertian source: :math:`\\Phi = A B = \\pi A L`.

    .. math:: \\Phi = \\int_A\\int_{H^2} L\\cos\\theta\\,d\\omega\\,dA = \\pi A L

    Parameters
    ----------
    L
        Emitted radiance [W m⁻² sr⁻¹], >= 0.
    area
        Emitting area [m²], >= 0.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Phi` [W].

    Examples
    --------
    >>> float(lambertian_flux(1.0, 2.0)) / np.pi
    2.0
    """
    dtype = _float_dtype(L, area)
    lum = _checked(L, dtype, "L", lo=0)
    a = _checked(area, dtype, "area", lo=0)
    return _out(np.asarray(dtype(np.pi) * a * lum, dtype=dtype))


def _trapezoid_weights(x, name):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"{name} must be a 1-D array of at least 2 sample positions, "
                         f"got shape {x.shape}")
    if not np.all(np.isfinite(x)) or np.any(np.diff(x) <= 0):
        raise ValueError(f"{name} must be finite and strictly increasing")
    dx = np.diff(x)
    w = np.zeros_like(x)
    w[:-1] += dx / 2
    w[1:] += dx / 2
    return w


def sampled_lambertian_flux(radiance, x, y):
    """Flux of a non-uniform Lambertian source sampled on a rectilinear grid.

    .. math:: \\Phi = \\int_A\\int_{H^2} L_e(x)\\cos\\theta\\,d\\omega\\,dA
              = \\pi\\int_A L_e(x)\\,dA

    The area integral is the 2-D trapezoidal rule over the samples (exact for
    bilinear :math:`L_e`, error :math:`O(\\Delta x^2)` otherwise), accumulated
    in float64.

    Parameters
    ----------
    radiance
        :math:`L_e` [W m⁻² sr⁻¹] sampled at the grid nodes, shape
        ``(..., len(y), len(x))`` (leading axes, e.g. channels, are kept), >= 0.
        NaN samples propagate to the flux of their slice.
    x, y
        Strictly increasing sample positions [m] along the last and
        second-to-last axes.

    Returns
    -------
    numpy.ndarray or float
        :math:`\\Phi` [W], shape ``radiance.shape[:-2]``.

    Examples
    --------
    A uniform unit square of radiance 1 emits :math:`\\pi`:

    >>> g = np.linspace(0, 1, 5)
    >>> float(sampled_lambertian_flux(np.ones((5, 5)), g, g)) == np.pi
    True
    """
    dtype = _float_dtype(radiance)
    lum = _checked(radiance, np.float64, "radiance", lo=0)
    wx = _trapezoid_weights(x, "x")
    wy = _trapezoid_weights(y, "y")
    if lum.ndim < 2 or lum.shape[-2:] != (wy.size, wx.size):
        raise ValueError(f"radiance must have shape (..., len(y), len(x)) = "
                         f"(..., {wy.size}, {wx.size}), got {lum.shape}")
    integral = np.einsum("...ij,i,j->...", lum, wy, wx)
    return _out(np.asarray(np.pi * integral, dtype=dtype))


def sun_fraction_to_lit_shadow_ratio(sun_fraction):
    """Lit/shadow illuminance ratio from the sun's share of the illuminance.

    If the sun gives a fraction :math:`f` of a lit point's illuminance and the
    sky the rest (and all of the shadowed point's), :math:`k = 1/(1-f)`;
    Levoy's 80 % / 20 % gives :math:`k = 5` (shadows 2.3 stops darker).

    Parameters
    ----------
    sun_fraction
        :math:`f = E_{sun}/E_{lit}` [1], in [0, 1).

    Returns
    -------
    numpy.ndarray or float
        :math:`k = E_{lit}/E_{shadow}` [1].

    Examples
    --------
    >>> float(sun_fraction_to_lit_shadow_ratio(0.8))
    5.000000000000001
    """
    dtype = _float_dtype(sun_fraction)
    f = _checked(sun_fraction, dtype, "sun_fraction", lo=0, hi=1, hi_open=True)
    return _out(np.asarray(1 / (1 - f), dtype=dtype))
