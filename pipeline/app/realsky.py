"""The real sky around one solve: sun position, tilted surface, CIE sky, ground, the true sun.

:func:`prepare_run` turns the settings and the photo's metadata into a
:class:`RunModel` before any pixel is measured (so a sun below the horizon
fails fast): where the sun is (:mod:`sunshade.app.sunpos`), and the diffuse
factors of a tilted surface under a uniform or CIE sky
(:mod:`sunshade.physics.skymodel`).  :func:`report_run` adds what the model
says about the measured k: the JSON keys and table rows of the sun position,
the general model, the inverse mode (Ω given → ρ), the colours of the light
and the clear-sky comparison (docs/physics.md).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from datetime import datetime
from typing import TYPE_CHECKING

from sunshade import physics
from sunshade.app import sunpos
from sunshade.app.config import Settings
from sunshade.app.sun import check_sun_zenith
from sunshade.errors import PhysicsError, UsageError
from sunshade.physics import colours, radiometry, solar
from sunshade.physics.catalog import parse_sky

if TYPE_CHECKING:  # annotations only: the skies load on first use (physics/__init__.py)
    from sunshade.physics.skymodel import Geometry

__all__ = [
    "RunRequest",
    "RunModel",
    "prepare_run",
    "DISPLAY_BIAS_NOTE",
    "report_run",
]


@dataclass(frozen=True)
class RunRequest:
    """The settings of the real sky around one solve, built once by the entry point.

    Attributes
    ----------
    sun
        Where the run says the sun is (:class:`sunshade.app.sunpos.SunRequest`).
    sky
        Sky model name [text] (``uniform``, ``cie-N`` or an alias).
    surface_tilt_deg, surface_azimuth_deg
        The measured surface's tilt from horizontal and the azimuth it faces [°].
    sky_view_factor
        V of the shadowed point [1].
    ground_albedo
        Albedo of the ground a tilted surface sees [1].
    sun_solid_angle_sr
        Inverse mode's Ω [sr], or None.
    true_sun
        Inverse mode with the true sun's Ω for the date [bool].
    colour
        Report the colours of the light [bool].
    tone_curve, response
        Decoding of display-referred input [text], and the response file [path].
    """

    sun: sunpos.SunRequest = sunpos.SunRequest()
    sky: str = "uniform"
    surface_tilt_deg: float = 0.0
    surface_azimuth_deg: float = 180.0
    sky_view_factor: float = 1.0
    ground_albedo: float = 0.2
    sun_solid_angle_sr: float | None = None
    true_sun: bool = False
    colour: bool = False
    tone_curve: str | None = None
    response: str | None = None

    @classmethod
    def from_settings(cls, settings: Settings) -> RunRequest:
        """The request of a run's settings (the sun's position with where each value came from)."""
        st = settings
        sun = sunpos.SunRequest(st.sun_zenith_deg, st.sun_azimuth_deg, st.time, st.utc_offset, st.location,
                                tuple(st.provenance))
        return cls(sun, st.sky, st.surface_tilt_deg, st.surface_azimuth_deg, st.sky_view_factor,
                   st.ground_albedo, st.sun_solid_angle_sr, st.true_sun, st.colour, st.tone_curve,
                   st.response)


@dataclass(frozen=True)
class RunModel:
    """What :func:`prepare_run` decided for one ``solve`` run.

    Attributes
    ----------
    position
        :class:`sunshade.app.sunpos.SunPosition`.
    geometry
        :class:`Geometry`, or None for the seed's world (horizontal, uniform sky).
    sun_solid_angle_sr
        Ω [sr] of the inverse mode, or None.
    sun_solid_angle_source
        ``"flag"``, ``"true sun on <date> (<d> AU)"``, ``"true sun, annual mean (1 AU)"`` or None.
    warnings
        Messages for the result.
    """

    position: sunpos.SunPosition
    geometry: Geometry | None
    sun_solid_angle_sr: float | None
    sun_solid_angle_source: str | None
    warnings: tuple[str, ...] = ()

    def sun_params(self) -> dict:
        """Keyword arguments for :class:`sunshade.app.sun.SunParams`."""
        out = {"zenith_deg": float(self.position.zenith_deg)}
        if self.geometry is not None:
            out["geometry"] = self.geometry
        if self.sun_solid_angle_sr is not None:
            out["sun_solid_angle_sr"] = float(self.sun_solid_angle_sr)
        return out


_NEEDS_AZIMUTH = ("a tilted surface or a CIE sky needs the sun's azimuth: give --sun-azimuth with "
                  "--sun-zenith, or --time and --location (or a photo with EXIF time and GPS)")


def prepare_run(request: RunRequest, metadata=None, *, path=None) -> RunModel:
    """Sun position, geometry and inverse-mode Ω for a run and the lit image's metadata.

    pvlib is imported only when a position (or a date's Earth–Sun distance)
    has to be computed.

    Parameters
    ----------
    request
        The run's real-sky settings.
    metadata
        The lit image's metadata, or None.
    path
        The lit image, for messages.

    Raises
    ------
    PhysicsError, UsageError
        As :func:`sunshade.app.sunpos.resolve_sun_position` and :func:`sunshade.physics.skymodel.diffuse_factors`;
        a tilted surface or CIE sky without the sun's azimuth is a UsageError.
    """
    r = request
    pos = sunpos.resolve_sun_position(r.sun, metadata, path=path)
    notes: list[str] = list(pos.warnings)
    if pos.zenith_deg < 90.0:  # below the horizon: the messages below say so in their words
        check_sun_zenith(pos.zenith_deg, path=path)
    seed_world = (r.surface_tilt_deg == 0.0 and parse_sky(r.sky) is None)
    geometry = None
    if not seed_world:
        if pos.azimuth_deg is None and physics.skymodel.needs_sun_azimuth(pos.zenith_deg, r.sky, r.surface_tilt_deg):
            raise UsageError(_NEEDS_AZIMUTH)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                geometry = physics.skymodel.diffuse_factors(pos.zenith_deg, pos.azimuth_deg, sky=r.sky,
                                                            surface_tilt_deg=r.surface_tilt_deg,
                                                            surface_azimuth_deg=r.surface_azimuth_deg,
                                                            sky_view_factor=r.sky_view_factor,
                                                            ground_albedo=r.ground_albedo)
            except physics.skymodel.SurfaceFacesAwayError as exc:
                raise exc.with_hint("; check --surface-azimuth (clockwise from north)") from exc
        notes += [str(w.message) for w in caught]
    elif not pos.zenith_deg < 90.0:
        raise PhysicsError(f"the sun is below the horizon (zenith {pos.zenith_deg:.2f}°)")
    omega, source = _given_omega(r, pos, metadata)
    return RunModel(pos, geometry, omega, source, tuple(notes))


def _given_omega(r: RunRequest, pos: sunpos.SunPosition, metadata) -> tuple[float | None, str | None]:
    """The inverse mode's Ω [sr] and where it came from: the flag, the true sun on the date, or neither."""
    if r.sun_solid_angle_sr is not None:
        return float(r.sun_solid_angle_sr), "flag"
    if not r.true_sun:
        return None, None
    when = None
    if pos.time is not None:
        when = pos.time
        d = pos.earth_sun_distance_au
    else:
        f_time, f_offset, _ = sunpos.time_place_from_metadata(metadata or {})
        text = r.sun.time or f_time
        if text is not None:
            # The distance changes by < 1e-6 AU an hour: a missing zone does not matter here.
            t = sunpos.parse_time(text, utc_offset=r.sun.utc_offset or f_offset or 0)
            with sunpos.pvlib_required():
                d = solar.earth_sun_distance_au(t)
            when = t.isoformat()
    if when is None:
        return float(radiometry.true_sun_solid_angle(1.0)), "true sun, annual mean (1 AU)"
    return float(radiometry.true_sun_solid_angle(d)), f"true sun on {when[:10]} ({d:.6f} AU)"


#: Bias of a camera-like tone-mapped JPEG read with the sRGB curve, measured by
#: ``tests/app/test_realsky.py::test_jpeg_bias_in_k_and_omega`` (docs/physics.md).
DISPLAY_BIAS_NOTE = ("a camera-like tone curve (gain, shoulder) read as sRGB made k 31 % and Omega "
                     "36 % too small in the synthetic test (the shadow looks far brighter than it "
                     "is); a plain sRGB JPEG was biased +2 % by 8-bit quantisation of the shadow; a "
                     "measured response (--tone-curve response --response FILE) brought it to 0.1 %")


def report_run(request: RunRequest, model: RunModel, sun, lit, shadow, *, kinds=()) -> tuple[dict, list, list]:
    """JSON keys, table rows and warnings of the real-sky parts of a result.

    Parameters
    ----------
    request
        The run's real-sky settings (tone curve, colour, sky view factor).
    model
        :class:`RunModel` from :func:`prepare_run`.
    sun
        :class:`sunshade.app.sun.SunResult`.
    lit, shadow
        :class:`sunshade.image.regions.RegionStats` (``mean_xyz`` exposure-normalised).
    kinds
        The images' kinds (``"raw"``, ``"linear"``, ``"display"``).

    Returns
    -------
    tuple
        ``(extra, rows, warnings)`` for :class:`sunshade.app.result.Solution`.
    """
    pos, g = model.position, model.geometry
    notes: list[str] = list(model.warnings)
    rows: list[tuple[str, str]] = []
    az = pos.azimuth_deg
    extra: dict = {
        "sun_azimuth_deg": az,
        "sun_position_source": pos.source,
        "sun_position": pos.as_dict(),
        "model": "seed: horizontal surface, uniform sky" if g is None else "general (docs/physics.md)",
    }
    if g is not None:
        extra["geometry"] = g.as_dict()
    rows.append(("sun position", f"zenith {pos.zenith_deg:.3f}°"
                 + (f", azimuth {az:.3f}°" if az is not None else "") + f" (from {pos.source}"
                 + (f": {pos.time} at {pos.latitude_deg:.4f}, {pos.longitude_deg:.4f}" if pos.time else "")
                 + ")"))
    if g is not None:
        rows.append(("surface and sky", f"tilt {g.surface_tilt_deg:g}°, azimuth {g.surface_azimuth_deg:g}°, "
                     f"incidence {g.incidence_deg:.2f}°; sky {g.sky} (D_lit {g.diffuse_lit:.4g}, "
                     f"D_shadow {g.diffuse_shadow:.4g} sr, mean/zenith {g.sky_mean_over_zenith:.4g})"))
    if model.sun_solid_angle_sr is not None:
        om = model.sun_solid_angle_sr
        ci = sun.sun_sky_luminance_ratio_ci
        extra.update({
            "mode": "inverse",
            "sun_sky_luminance_ratio": sun.sun_sky_luminance_ratio,
            "sun_sky_luminance_ratio_ci95": list(ci) if ci else None,
            "sun_sky_luminance_ratio_assumed_for_omega": None,
            "sun_solid_angle_sr": om,
            "sun_solid_angle_ci95_sr": [om, om],
            "sun_solid_angle_ci95_total_sr": [om, om],
            "sun_solid_angle_ci95_rho_sr": None,
            "sun_solid_angle_source": model.sun_solid_angle_source,
        })

        diameter = math.degrees(float(radiometry.solid_angle_to_angular_diameter(om)))
        extra["sun_angular_diameter_deg"] = diameter
        extra["sun_angular_diameter_ci95_deg"] = [diameter, diameter]
        rows.append(("rho = L_sun/L_sky", f"{sun.sun_sky_luminance_ratio:.5g}   95 % "
                     f"[{ci[0]:.5g}, {ci[1]:.5g}]   (Omega = {om:.5g} sr, {model.sun_solid_angle_source}; "
                     "the seed says 300000)"))
    else:
        extra["mode"] = "solid_angle"
    if "display" in tuple(kinds):
        curve = request.tone_curve or ("response" if request.response else "srgb")
        extra["display_referred"] = {"tone_curve": curve, "response": request.response,
                                     "bias": DISPLAY_BIAS_NOTE}
        rows.append(("tone curve", f"{curve}: {DISPLAY_BIAS_NOTE}"))
    if request.colour:
        d_lit = g.diffuse_lit if g is not None else math.pi
        d_sh = g.diffuse_shadow if g is not None else math.pi * request.sky_view_factor
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            col = colours.illumination_colours(lit.mean_xyz, shadow.mean_xyz, diffuse_lit=d_lit,
                                               diffuse_shadow=d_sh)
        notes += col["warnings"] + [str(w.message) for w in caught]
        extra["colours"] = col
        parts = [f"{name} {col[name]['cct_k']:.0f} K" for name in ("lit", "shadow", "sky", "sun")
                 if col.get(name)]
        rows.append(("colour temperature", ", ".join(parts)))
    if pos.has_time_and_place:
        extra["clear_sky_check"] = _clear_sky_check(pos, g, sun, request.sky_view_factor, notes)
        c = extra["clear_sky_check"]
        if c and c.get("predicted_diffuse_fraction") is not None:
            rows.append(("clear-sky check", f"sky share of horizontal illuminance: measured "
                         f"{100 * c['measured_diffuse_fraction']:.1f} %, clear-sky model "
                         f"{100 * c['predicted_diffuse_fraction']:.1f} % (Ineichen, TL "
                         f"{c['linke_turbidity']:.2f}): {c['verdict']}"))
    return extra, rows, notes


def _clear_sky_check(pos, g, sun, sky_view_factor: float, notes, *, clear_range=(0.7, 1.5)) -> dict | None:
    """The photo's horizontal sky share next to the Ineichen clear sky's DHI/GHI.

    ``sky_view_factor`` [1]: V of the shadowed point (the seed's world).

    ``clear_range`` [1]: the measured/predicted ratio taken as "consistent
    with a clear sky" (the visible sky share runs above the broadband one;
    below the range the regions or V are suspect, above it the day was hazy
    or cloudy).
    """
    try:
        cs = solar.clear_sky_diffuse_fraction(datetime.fromisoformat(pos.time), pos.latitude_deg, pos.longitude_deg,
                                              pos.altitude_m or 0.0)
    except ImportError as exc:  # pvlib is optional: the check is a bonus, never a failure
        notes.append(f"clear-sky check skipped: {exc}")
        return None
    cos_z = math.cos(math.radians(pos.zenith_deg))
    k = sun.ratio_lit_shadow
    if g is None:
        d_h = math.pi
        x = max((k * sky_view_factor - 1.0) * math.pi / cos_z, 0.0)
    else:
        d_h = g.sky_diffuse_horizontal
        x = max(float(physics.skymodel.sun_solid_angle_general(1.0, k, g)), 0.0)
    measured = d_h / (x * cos_z + d_h)
    pred = cs["diffuse_fraction"]
    out = dict(cs)
    ratio = measured / pred if pred else None
    if ratio is None:
        verdict = None
    elif ratio < clear_range[0]:
        verdict = ("less sky light than a clear sky gives: check the sky view factor and that the "
                   "shadowed region sees the sky")
    elif ratio <= clear_range[1]:
        verdict = "consistent with a clear sky"
    else:
        verdict = "more sky light than a clear sky gives: haze or cloud"
    out.update({"measured_diffuse_fraction": measured, "predicted_diffuse_fraction": pred,
                "measured_over_predicted": ratio, "verdict": verdict,
                "note": "measured: the photo's sky share of the illuminance a horizontal surface "
                        "would get (luminance, visible); predicted: DHI/GHI of a clear sky "
                        "(broadband), which is a little lower than the visible share on a clear "
                        "day; a ratio well above 1.5 means haze or cloud"})
    return out
