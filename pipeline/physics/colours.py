r"""Colours of the light: chromaticity and CCT of the lit, shadowed, sky-only and sun-only illumination.

Region means are linear in scene radiance, so the tristimulus values of the
illumination components follow by linear algebra on the regions'
exposure-normalised mean XYZ (the surface's albedo colour is common to both
regions and cancels in chromaticity only for a grey surface — use a grey or
white target for colours):

* lit: :math:`XYZ_{lit}`; shadowed: :math:`XYZ_{shadow}`;
* sky only (the sky's contribution to the lit point):
  :math:`XYZ_{sky} = XYZ_{shadow}\,D_{lit}/D_{shadow}` — for the seed's
  world :math:`XYZ_{shadow}/V`;
* sun only: :math:`XYZ_{sun} = XYZ_{lit} - XYZ_{sky}`, per channel.

The correlated colour temperature is Ohno's (2013) method on CIE 1960 UCS
(u, v) by colour-science, with :math:`D_{uv}` (the distance from the
Planckian locus; daylight lies a little above it).  colour-science is
imported only here, and only for ``--colour``.

References
----------
.. [1] Ohno, Y. "Practical use and calculation of CCT and Duv", LEUKOS 10
   (2014) 47-55.
.. [2] CIE 015:2018, Colorimetry, 4th edition.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from sunshade.errors import PhysicsError

__all__ = [
    "SUN_CCT_K",
    "SKY_CCT_K",
    "DAYLIGHT_SUN_CCT_RANGE_K",
    "DAYLIGHT_SKY_CCT_RANGE_K",
    "daylight_xy",
    "xy_to_XYZ",
    "chromaticity",
    "illumination_colours",
]


#: Nominal colours of direct sunlight and of a clear blue sky [K] (CIE daylight
#: locus): the sun at mid elevations, a clear sky away from the sun.
SUN_CCT_K = 5500.0
SKY_CCT_K = 12000.0

#: What real daylight spans [K]: the sun from low in a hazy sky (4000 K, the
#: daylight locus's lower end) to high in a clean one (6500 K); the sky from a
#: hazy white (6500 K) to a deep polar blue (25000 K, the locus's upper end).
DAYLIGHT_SUN_CCT_RANGE_K = (4000.0, 6500.0)
DAYLIGHT_SKY_CCT_RANGE_K = (6500.0, 25000.0)


def daylight_xy(cct_k):
    """Chromaticity of CIE daylight of correlated colour temperature ``cct_k``.

    The CIE D-series daylight locus: x from a cubic in 1/T (two branches,
    split at 7000 K), y = −3x² + 2.870x − 0.275.  numpy only (colour-science
    gives the same, ``colour.temperature.CCT_to_xy_CIE_D``, but costs a second
    to import).

    Parameters
    ----------
    cct_k : float or array_like
        Correlated colour temperature [K], in [4000, 25000].

    Returns
    -------
    numpy.ndarray
        (..., 2) CIE 1931 (x, y) [1].

    Raises
    ------
    ValueError
        A temperature outside the locus's range.

    References
    ----------
    .. [1] CIE 015:2018, Colorimetry, 4th ed., Section 4.1.2 (daylight locus).

    Examples
    --------
    >>> [round(float(v), 4) for v in daylight_xy(6504)]
    [0.3127, 0.3291]
    """
    t = np.asarray(cct_k, dtype=np.float64)
    if np.any(~np.isfinite(t)) or np.any((t < 4000.0) | (t > 25000.0)):
        raise ValueError(f"cct_k must be in [4000, 25000] K (CIE daylight locus), got {cct_k!r}")
    x = np.where(t <= 7000.0,
                 -4.6070e9 / t ** 3 + 2.9678e6 / t ** 2 + 0.09911e3 / t + 0.244063,
                 -2.0064e9 / t ** 3 + 1.9018e6 / t ** 2 + 0.24748e3 / t + 0.23704)
    y = -3.0 * x ** 2 + 2.870 * x - 0.275
    return np.stack([x, y], axis=-1)


def xy_to_XYZ(xy, Y=1.0) -> np.ndarray:
    """Tristimulus values Y (x/y, 1, (1 − x − y)/y) of chromaticity ``xy`` [1] at luminance ``Y``.

    Parameters
    ----------
    xy : array_like
        (..., 2) chromaticity [1], y > 0.
    Y : float or array_like
        Luminance [any unit].

    Returns
    -------
    numpy.ndarray
        (..., 3) XYZ [unit of ``Y``].
    """
    xy = np.asarray(xy, dtype=np.float64)
    x, y = xy[..., 0], xy[..., 1]
    Y = np.asarray(Y, dtype=np.float64)
    return np.stack([Y * (x / y), Y * np.ones_like(x), Y * ((1.0 - x - y) / y)], axis=-1)


def chromaticity(XYZ, *, cct_range_k=(1667.0, 25000.0)) -> dict:
    """Chromaticity, CCT and Duv of tristimulus values.

    Parameters
    ----------
    XYZ
        Tristimulus values [any unit, e.g. cd m⁻² or lx], Y > 0.
    cct_range_k
        Range [K] where a CCT is meaningful for daylight; outside it a
        warning is issued (the CCT is still reported).

    Returns
    -------
    dict
        ``XYZ`` (as given), ``xy`` [1], ``uv_1960`` [1], ``cct_k`` [K], ``duv`` [1].

    Raises
    ------
    PhysicsError
        If Y <= 0 or a component is negative beyond noise (a sun-only
        estimate of a shadow darker than the sky explains).

    Examples
    --------
    >>> import colour
    >>> xy = colour.temperature.CCT_to_xy_CIE_D(6504)
    >>> round(chromaticity(colour.xy_to_XYZ(xy))["cct_k"])  # doctest: +SKIP
    6504
    """
    import colour

    xyz = np.asarray(XYZ, dtype=np.float64)
    if not (np.all(np.isfinite(xyz)) and xyz[1] > 0 and xyz.sum() > 0):
        raise PhysicsError(f"tristimulus values {xyz.tolist()} have no positive luminance; "
                           "no chromaticity")
    if np.any(xyz < -1e-6 * xyz[1]):
        raise PhysicsError(f"tristimulus values {xyz.tolist()} have a negative component; "
                           "the sun-only colour needs the lit region brighter in every channel")
    xy = colour.XYZ_to_xy(np.maximum(xyz, 0.0))
    uv = colour.xy_to_UCS_uv(xy)
    cct, duv = colour.temperature.uv_to_CCT(uv, method="Ohno 2013")
    if not (cct_range_k[0] <= cct <= cct_range_k[1]):
        warnings.warn(f"CCT {cct:.0f} K lies outside [{cct_range_k[0]:g}, {cct_range_k[1]:g}] K, "
                      "where a daylight CCT is meaningful", stacklevel=2)
    return {"XYZ": [float(v) for v in xyz], "xy": [float(v) for v in xy],
            "uv_1960": [float(v) for v in uv], "cct_k": float(cct), "duv": float(duv)}


def illumination_colours(lit_xyz, shadow_xyz, *, diffuse_lit, diffuse_shadow,
                         min_sun_share=0.05) -> dict:
    """Colours of the lit, shadowed, sky-only and sun-only illumination.

    Parameters
    ----------
    lit_xyz, shadow_xyz
        Exposure-normalised mean XYZ of the lit and shadowed regions
        [relative cd m⁻²].
    diffuse_lit, diffuse_shadow
        :math:`D_{lit}`, :math:`D_{shadow}` of the general model [sr]
        (:class:`sunshade.physics.skymodel.Geometry`); π and Vπ in the seed's world.
    min_sun_share
        Guard [1]: if the sun-only luminance is below this share of the lit
        one, the sun's colour is too uncertain and is not reported.

    Returns
    -------
    dict
        ``lit``, ``shadow``, ``sky``, ``sun`` (each a :func:`chromaticity`
        dict or None), ``sun_warmer_than_sky`` (bool or None), ``method``
        and ``warnings``.
    """
    lit = np.asarray(lit_xyz, dtype=np.float64)
    sh = np.asarray(shadow_xyz, dtype=np.float64)
    notes: list[str] = []
    sky = sh * (float(diffuse_lit) / float(diffuse_shadow))
    sun = lit - sky
    out = {"method": "CIE 1960 uv, CCT and Duv by Ohno 2013 (colour-science); sky = shadow * "
                     "D_lit/D_shadow, sun = lit - sky, per XYZ channel",
           "lit": chromaticity(lit), "shadow": chromaticity(sh), "sky": chromaticity(sky)}
    share = sun[1] / lit[1] if lit[1] > 0 else -math.inf
    if share < min_sun_share or np.any(sun < 0):
        notes.append(f"sun-only colour not reported: the sun gives {100 * share:.1f} % of the lit "
                     f"luminance (< {100 * min_sun_share:g} %) or a channel is negative")
        out["sun"] = None
        out["sun_warmer_than_sky"] = None
    else:
        out["sun"] = chromaticity(sun)
        warmer = out["sun"]["cct_k"] < out["sky"]["cct_k"]
        out["sun_warmer_than_sky"] = bool(warmer)
        if not warmer:
            notes.append(f"the sun-only light ({out['sun']['cct_k']:.0f} K) is not warmer than the "
                         f"sky ({out['sky']['cct_k']:.0f} K): daylight never looks like this; check "
                         "the white balance / colour matrix and that both regions are the same grey "
                         "surface")
    out["sun_share_of_lit_luminance"] = float(share)
    out["warnings"] = notes
    return out
