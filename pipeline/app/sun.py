"""Sun: from the lit and shadow statistics to the sun's solid angle.

k = E_lit / E_shadow is the ratio of the regions' exposure-normalised mean
luminances (a Lambertian surface's luminance is albedo · E / π, so for the
same surface the luminance ratio is the illuminance ratio).  Ω follows from
:func:`sunshade.physics.radiometry.sun_solid_angle` — the one implementation the lab
uses too.  The interval comes from a block bootstrap: whole blocks of samples
are resampled, so spatially correlated texture and noise widen it honestly.
An uncertain ρ (log-normal, relative σ) gives a separate interval and a
combined one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from sunshade import physics
from sunshade.app.config import Settings
from sunshade.errors import PhysicsError
from sunshade.image.resample import bootstrap_means
from sunshade.image.robust import percentile
from sunshade.physics import radiometry

if TYPE_CHECKING:  # annotations only: the skies load on first use (physics/__init__.py)
    from sunshade.physics.skymodel import Geometry

__all__ = [
    "SunParams",
    "SunResult",
    "LitShadowRatio",
    "OmegaIntervals",
    "SunVerdict",
    "lit_shadow_ratio",
    "omega_intervals",
    "sun_verdict",
    "infer",
    "check_sun_zenith",
    "LOW_SUN_ZENITH_DEG",
]


@dataclass(frozen=True)
class SunParams:
    """The model's inputs besides the photo.

    Attributes
    ----------
    sun_sky_ratio
        ρ = L_sun / L_sky [1].
    sun_sky_ratio_sigma
        Relative 1-σ uncertainty of ρ [1] (0: exact).
    zenith_deg
        Solar zenith [°], in [0, 90).
    sky_view_factor
        V of the shadowed point [1], in (0, 1].
    bootstrap
        Number of bootstrap resamples (0: no interval).
    confidence
        Confidence level of the intervals.
    seed
        Seed of the bootstrap's random generator.
    geometry
        :class:`sunshade.physics.skymodel.Geometry` of a tilted surface, a CIE sky or
        ground-reflected light; None (default) is the seed's world and keeps
        its formula bit for bit.
    sun_solid_angle_sr
        Inverse mode: the sun's solid angle Ω [sr]; the result then also
        gives ρ = L_sun / L_sky with its interval.
    """

    sun_sky_ratio: float = radiometry.DEFAULT_SUN_SKY_LUMINANCE_RATIO
    sun_sky_ratio_sigma: float = 0.0
    zenith_deg: float = 0.0
    sky_view_factor: float = 1.0
    bootstrap: int = 2000
    confidence: float = 0.95
    seed: int = 0
    geometry: Geometry | None = None
    sun_solid_angle_sr: float | None = None

    @classmethod
    def from_settings(cls, settings: Settings) -> SunParams:
        """The parameters a run's settings give, before the real sky sets the zenith's
        geometry (:meth:`sunshade.app.realsky.RunModel.sun_params`)."""
        return cls(sun_sky_ratio=settings.sun_sky_ratio, sun_sky_ratio_sigma=settings.sun_sky_ratio_sigma,
                   zenith_deg=settings.sun_zenith_deg, sky_view_factor=settings.sky_view_factor,
                   bootstrap=settings.bootstrap, confidence=settings.confidence, seed=settings.seed)


@dataclass(frozen=True)
class SunResult:
    """What :func:`infer` finds: k, the sun's share, Ω and its intervals, against the true sun.

    The fields are those of the ``--json`` output (``sun_solid_angle_ci_sr`` there is
    ``sun_solid_angle_ci95_sr``): the lit/shadow ratio k [1] and its interval, the sun's fraction
    of the lit side's light and E_sun/E_sky [1], Ω [sr] with the intervals from the noise, from ρ
    and both, the angular diameter [°], the verdicts of :class:`SunVerdict` (direct sun, resolved),
    the interval's method [text], the true sun's Ω [sr] and diameter [°], the ρ the true sun
    implies [1], the inference's :class:`SunParams`, its warnings [text], and the ρ measured when
    Ω is given [1].
    """

    ratio_lit_shadow: float
    ratio_lit_shadow_ci: tuple[float, float]
    sun_fraction: float
    sun_to_sky_irradiance: float
    sun_solid_angle_sr: float
    sun_solid_angle_ci_sr: tuple[float, float]
    sun_solid_angle_ci_rho_sr: tuple[float, float] | None
    sun_solid_angle_ci_total_sr: tuple[float, float]
    sun_angular_diameter_deg: float
    sun_angular_diameter_ci_deg: tuple[float, float]
    direct_sun: bool
    resolved: bool
    interval_method: str
    true_sun_solid_angle_sr: float
    true_sun_angular_diameter_deg: float
    implied_sun_sky_ratio: float | None
    params: SunParams
    warnings: tuple[str, ...] = field(default=())
    sun_sky_luminance_ratio: float | None = None
    sun_sky_luminance_ratio_ci: tuple[float, float] | None = None


def _omega(rho, k, p: SunParams):
    if p.geometry is not None:
        return physics.skymodel.sun_solid_angle_general(rho, k, p.geometry)
    return radiometry.sun_solid_angle(rho, k, p.zenith_deg, p.sky_view_factor)


def _rho(omega, k, p: SunParams):
    if p.geometry is not None:
        return physics.skymodel.sun_sky_luminance_ratio_general(omega, k, p.geometry)
    return radiometry.sun_sky_luminance_ratio(omega, k, p.zenith_deg, p.sky_view_factor)


def _diameter_deg(omega):
    om = np.clip(np.asarray(omega, dtype=np.float64), 0.0, 4 * np.pi)
    return np.rad2deg(radiometry.solid_angle_to_angular_diameter(om))


def _clip_ci(pair):
    """An interval with both ends at least 0 (None stays None)."""
    return (max(pair[0], 0.0), max(pair[1], 0.0)) if pair else pair


#: Above this solar zenith [°] the result carries a warning: Ω ∝ 1/cos θz, so a 0.1° error
#: of the zenith moves Ω by tan θz · 0.1° (1 % at 80°, 6 % at 89°).
LOW_SUN_ZENITH_DEG = 80.0


def check_sun_zenith(zenith_deg: float, *, path=None) -> None:
    """Refuse a sun the model cannot use: below the horizon, or with part of its disc below it.

    The limit is :data:`sunshade.physics.radiometry.SUN_DISC_ABOVE_HORIZON_ZENITH_DEG`
    (89.729°): the sun's apparent radius from 90°.  Beyond it the horizontal
    irradiance is no longer L_sun Ω cos θz, and 1/cos θz has no precision left.

    Parameters
    ----------
    zenith_deg
        Solar zenith [°].
    path
        The image, for the message [file path].

    Raises
    ------
    PhysicsError
        Exit 6, with what to check.
    """
    limit = radiometry.SUN_DISC_ABOVE_HORIZON_ZENITH_DEG
    if not (0.0 <= zenith_deg < 90.0):
        raise PhysicsError(f"solar zenith {zenith_deg:g}° is not above the horizon: "
                           "the sun must be up for a shadow; check --sun-zenith or the time and place",
                           path=path)
    if zenith_deg > limit:
        raise PhysicsError(
            f"solar zenith {zenith_deg:.12g}° puts part of the sun's disc below the horizon (the model "
            f"needs all of it above: zenith <= {limit:.3f}°, 90° less the sun's radius); there "
            "Omega = (kV - 1) pi / (rho cos zenith) no longer holds and 1/cos zenith amplifies any error "
            "without bound; check --sun-zenith or the time and place", path=path)


def _check_inputs(lit, shadow, params: SunParams) -> None:
    check_sun_zenith(params.zenith_deg, path=getattr(lit, "path", None))
    if not (shadow.mean_luminance > 0 and math.isfinite(shadow.mean_luminance)):
        raise PhysicsError(f"shadow region's mean luminance is {shadow.mean_luminance:g}: not above "
                           "black, so the ratio is undefined; expose the shadow longer",
                           path=getattr(shadow, "path", None))
    if not (lit.mean_luminance > 0 and math.isfinite(lit.mean_luminance)):
        raise PhysicsError(f"lit region's mean luminance is {lit.mean_luminance:g}: not above black, so "
                           "the ratio is undefined; check the lit region is sunlit and the file's levels",
                           path=getattr(lit, "path", None))


def _check_omega(omega_sr: float, k: float, params: SunParams, path) -> None:
    """Refuse an Ω no sun can have: larger than the sky above the horizon, or not finite.

    Ω grows without bound as ρ or cos θz shrink (``--sun-sky-ratio 1`` gave
    20 sr, ``--sun-zenith 89.9999999999`` 3.9e7 sr); a disc centred at the
    zenith angle must fit above the horizon
    (:func:`sunshade.physics.radiometry.largest_cap_above_horizon`), as the lab
    refuses such inputs (:mod:`sunshade.app.lab`).
    """
    cap = float(radiometry.largest_cap_above_horizon(params.zenith_deg))
    if math.isfinite(omega_sr) and omega_sr <= cap:
        return
    om = f"Omega = {omega_sr:.4g} sr" if math.isfinite(omega_sr) else "an infinite Omega"
    raise PhysicsError(
        f"the sun would have to be larger than the sky above the horizon: k = {k:.6g} with rho = "
        f"{params.sun_sky_ratio:g} and zenith {params.zenith_deg:g}° gives {om}, but a disc "
        f"there holds at most {cap:.4g} sr; check --sun-sky-ratio (Levoy's clear sky: 300000), the zenith, "
        "and that the regions are the same surface in sun and in shade", path=path)


@dataclass(frozen=True, eq=False)
class LitShadowRatio:
    """k = E_lit / E_shadow and its bootstrap (step 1 of :func:`infer`).

    Attributes
    ----------
    k
        The ratio of the regions' exposure-normalised mean luminances [1].
    replicates
        Its bootstrap replicates [1] (float64), or None without any.
    interval
        The percentile interval of ``replicates`` [1] (NaN without them).
    method
        How the interval was made, for the report.
    """

    k: float
    replicates: np.ndarray | None
    interval: tuple[float, float]
    method: str


def lit_shadow_ratio(lit, shadow, params: SunParams, rng, q, *, ratio_boot=None) -> LitShadowRatio:
    """k and its interval: a block bootstrap of both regions, or the caller's replicates.

    Parameters
    ----------
    lit, shadow
        :class:`~sunshade.image.regions.RegionStats` [exposure-normalised luminance].
    params
        :class:`SunParams` (``bootstrap`` resamples) [-].
    rng
        :class:`numpy.random.Generator`; the lit blocks draw first, then the shadow's [-].
    q
        The interval's two percentiles [%].
    ratio_boot
        Precomputed replicates of k [1] (e.g. a paired bootstrap over matched bands).

    Returns
    -------
    LitShadowRatio
    """
    k = lit.mean_luminance / shadow.mean_luminance
    if ratio_boot is None and params.bootstrap > 0:
        lb = bootstrap_means(lit.block_sums, lit.block_counts, params.bootstrap, rng)
        sb = bootstrap_means(shadow.block_sums, shadow.block_counts, params.bootstrap, rng)
        ratio_boot = (lb * lit.exposure.scale) / (sb * shadow.exposure.scale)
        n_blocks = (lit.block_counts.size, shadow.block_counts.size)
        method = (f"block bootstrap, {params.bootstrap} resamples of {n_blocks[0]} lit and "
                  f"{n_blocks[1]} shadow blocks ({lit.block_size}x{lit.block_size} and "
                  f"{shadow.block_size}x{shadow.block_size} samples), percentile interval")
    elif ratio_boot is not None:
        method = f"paired block bootstrap, {len(ratio_boot)} resamples, percentile interval"
    else:
        method = "none (bootstrap disabled)"
    if ratio_boot is None or not len(ratio_boot):
        return LitShadowRatio(k, None, (math.nan, math.nan), method)
    ratio_boot = np.asarray(ratio_boot, dtype=np.float64)
    return LitShadowRatio(k, ratio_boot, tuple(float(x) for x in percentile(ratio_boot, q)), method)


@dataclass(frozen=True)
class OmegaIntervals:
    """Ω and its intervals (step 2 of :func:`infer`), before clipping at 0.

    Attributes
    ----------
    omega_sr
        Ω from k and ρ [sr]; negative without a direct sun.
    ci_sr
        From k's replicates alone [sr] (NaN without them).
    ci_rho_sr
        From ρ's uncertainty alone [sr], or None when ρ is exact.
    ci_total_sr
        From both [sr].
    """

    omega_sr: float
    ci_sr: tuple[float, float]
    ci_rho_sr: tuple[float, float] | None
    ci_total_sr: tuple[float, float]


def omega_intervals(ratio: LitShadowRatio, params: SunParams, rng, q) -> OmegaIntervals:
    """Ω from k, with intervals from k's replicates and from ρ's (log-normal) uncertainty.

    Parameters
    ----------
    ratio
        :func:`lit_shadow_ratio`'s k.
    params
        :class:`SunParams` (ρ and its relative σ) [-].
    rng
        The generator :func:`lit_shadow_ratio` drew from: ρ's draws come after [-].
    q
        The intervals' two percentiles [%].

    Returns
    -------
    OmegaIntervals
    """
    rho, k, boot = params.sun_sky_ratio, ratio.k, ratio.replicates
    omega = float(_omega(rho, k, params))
    if boot is None:
        nan = (math.nan, math.nan)
        return OmegaIntervals(omega, nan, None, nan)
    om_ci = tuple(float(x) for x in percentile(_omega(rho, boot, params), q))
    if not params.sun_sky_ratio_sigma > 0:
        return OmegaIntervals(omega, om_ci, None, om_ci)
    z = rng.standard_normal(boot.size)
    # Log-normal: a relative sigma that keeps rho positive.
    rho_draw = rho * np.exp(params.sun_sky_ratio_sigma * z)
    om_ci_rho = tuple(float(x) for x in percentile(_omega(rho_draw, k, params), q))
    om_ci_tot = tuple(float(x) for x in percentile(_omega(rho_draw, boot, params), q))
    return OmegaIntervals(omega, om_ci, om_ci_rho, om_ci_tot)


def _rho_for_given_omega(ratio: LitShadowRatio, params: SunParams, q):
    """Inverse mode: ρ and its interval for the given Ω (None, None without one)."""
    if params.sun_solid_angle_sr is None:
        return None, None
    rho = float(_rho(params.sun_solid_angle_sr, ratio.k, params))
    if ratio.replicates is None:
        return rho, (math.nan, math.nan)
    return rho, tuple(float(x) for x in np.nanpercentile(
        _rho(params.sun_solid_angle_sr, ratio.replicates, params), q))


@dataclass(frozen=True)
class SunVerdict:
    """Step 3 of :func:`infer`: is there a direct sun, is it resolved, and against the true sun.

    Attributes
    ----------
    direct
        k says the lit region gets more than the sky [-].
    resolved
        ... and the interval of Ω excludes 0 [-].
    true_omega_sr
        The true sun's solid angle [sr].
    implied_sun_sky_ratio
        The ρ the true sun implies with this k [1], or None without a direct sun.
    sun_fraction, sun_to_sky
        The sun's share of the lit irradiance and its ratio to the sky's [1].
    warnings
        No direct sun, or one not resolved.
    """

    direct: bool
    resolved: bool
    true_omega_sr: float
    implied_sun_sky_ratio: float | None
    sun_fraction: float
    sun_to_sky: float
    warnings: tuple[str, ...] = ()


def _sun_warnings(k: float, params: SunParams, direct: bool, resolved: bool) -> tuple[str, ...]:
    warnings = []
    if not direct:
        warnings.append(
            f"no direct sun: k·V = {k * params.sky_view_factor:.4g} <= 1, the lit region is not brighter "
            "than the sky alone explains; the sun's solid angle is reported as 0 (check the regions are "
            "the same surface in sun and in shadow)")
    if direct and not resolved:
        warnings.append(
            f"the sun is not resolved: the {100 * params.confidence:g} % interval of the solid angle "
            "includes 0 (k is too close to 1/V for the data's noise); the upper bound is meaningful")
    return tuple(warnings)


def sun_verdict(k: float, omega: OmegaIntervals, params: SunParams) -> SunVerdict:
    """Direct sun or not, resolved or not, the ρ the true sun implies, and the energy shares.

    Parameters
    ----------
    k
        E_lit / E_shadow [1].
    omega
        :func:`omega_intervals` [sr].
    params
        :class:`SunParams` [-].

    Returns
    -------
    SunVerdict
    """
    g, v = params.geometry, params.sky_view_factor
    direct = k * v > 1.0 if g is None else k * g.diffuse_shadow > g.diffuse_lit
    lower = omega.ci_sr[0]
    resolved = direct and lower > 0 if math.isfinite(lower) else direct
    true_omega = float(radiometry.true_sun_solid_angle())
    # The rho the true sun implies: the same formula, solved the other way (one implementation).
    implied = float(_rho(true_omega, k, params)) if direct else None
    sun_fraction = float(max(1.0 - 1.0 / (k * v), 0.0))
    sun_to_sky = float(max(k * v - 1.0, 0.0))
    if g is not None:
        # rho*Omega is what k measures; the shares follow from it without rho.
        x = max(float(_omega(1.0, k, params)), 0.0) if direct else 0.0
        sun_direct = x * g.cos_incidence
        sun_fraction = sun_direct / (x * g.sun_lit + g.diffuse_lit)
        sun_to_sky = sun_direct / (x * (g.sun_lit - g.cos_incidence) + g.diffuse_lit)
    return SunVerdict(bool(direct), bool(resolved), true_omega, implied, sun_fraction, sun_to_sky,
                      _sun_warnings(k, params, direct, resolved))


def infer(lit, shadow, params: SunParams, *, ratio_boot=None) -> SunResult:
    """Infer the sun's solid angle from two :class:`~sunshade.image.regions.RegionStats`.

    The steps: :func:`lit_shadow_ratio` (k and its bootstrap),
    :func:`omega_intervals` (Ω and ρ's uncertainty), the inverse mode's ρ,
    :func:`sun_verdict` (direct and resolved, the true sun, warnings).

    Parameters
    ----------
    lit, shadow
        Region statistics (``mean_luminance`` is exposure-normalised).
    params
        :class:`SunParams`.
    ratio_boot
        Optional precomputed bootstrap replicates of k [1] (e.g. a paired
        bootstrap over matched bands); otherwise lit and shadow blocks are
        resampled independently.

    Raises
    ------
    PhysicsError
        If the shadow is not darker than zero or the zenith is out of range.
    """
    _check_inputs(lit, shadow, params)
    alpha = 1.0 - params.confidence
    q = (100 * alpha / 2, 100 * (1 - alpha / 2))
    # One generator for every draw, in a fixed order: the same seed gives the same intervals.
    rng = np.random.default_rng(params.seed)
    # Extreme but valid inputs (rho = 1e-308) overflow to inf: _check_omega refuses the
    # result in words, so numpy's own warnings would only be noise.
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        ratio = lit_shadow_ratio(lit, shadow, params, rng, q, ratio_boot=ratio_boot)
        omega = omega_intervals(ratio, params, rng, q)
        _check_omega(omega.omega_sr, ratio.k, params, getattr(lit, "path", None))
        rho_meas, rho_meas_ci = _rho_for_given_omega(ratio, params, q)
        verdict = sun_verdict(ratio.k, omega, params)
    omega_rep = max(omega.omega_sr, 0.0)
    if params.zenith_deg > LOW_SUN_ZENITH_DEG:
        per_tenth = 100 * math.tan(math.radians(params.zenith_deg)) * math.radians(0.1)
        verdict = replace(verdict, warnings=verdict.warnings + (
            f"the sun is low (zenith {params.zenith_deg:.2f}°): Omega is proportional to 1/cos zenith, "
            f"so each 0.1° of zenith error moves it by {per_tenth:.1f} %, and a real sky near the "
            "horizon is far from uniform; give the zenith precisely (--time and --location) or "
            "measure with the sun higher",))
    om_ci = _clip_ci(omega.ci_sr)
    return SunResult(
        ratio_lit_shadow=float(ratio.k),
        ratio_lit_shadow_ci=ratio.interval,
        sun_fraction=verdict.sun_fraction,
        sun_to_sky_irradiance=verdict.sun_to_sky,
        sun_solid_angle_sr=omega_rep,
        sun_solid_angle_ci_sr=om_ci,
        sun_solid_angle_ci_rho_sr=_clip_ci(omega.ci_rho_sr),
        sun_solid_angle_ci_total_sr=_clip_ci(omega.ci_total_sr),
        sun_angular_diameter_deg=float(_diameter_deg(omega_rep)),
        sun_angular_diameter_ci_deg=tuple(float(_diameter_deg(x)) if math.isfinite(x) else math.nan
                                          for x in om_ci),
        direct_sun=verdict.direct,
        resolved=verdict.resolved,
        interval_method=ratio.method,
        true_sun_solid_angle_sr=verdict.true_omega_sr,
        true_sun_angular_diameter_deg=float(_diameter_deg(verdict.true_omega_sr)),
        implied_sun_sky_ratio=verdict.implied_sun_sky_ratio,
        params=params,
        warnings=verdict.warnings,
        sun_sky_luminance_ratio=rho_meas,
        sun_sky_luminance_ratio_ci=rho_meas_ci,
    )
