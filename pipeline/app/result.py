"""The result of ``solve``: :class:`Solution`, its JSON object, and its comparison with a known truth."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sunshade._version import __version__
from sunshade.app.config import Settings
from sunshade.app.sun import SunResult
from sunshade.errors import UsageError, one_line, quote
from sunshade.image.exposure import SETTING_NAMES, Exposure
from sunshade.image.regions import RegionStats
from sunshade.io.rows import json_safe

__all__ = ["JSON_KEYS", "REGION_JSON_KEYS", "Solution", "reconcile_exposures", "compare_with_truth", "read_truth"]

#: Keys every ``solve --json`` object has (checked by the schema test).
JSON_KEYS = (
    "ratio_lit_shadow", "ratio_lit_shadow_ci95", "sun_fraction", "sun_to_sky_irradiance",
    "sun_solid_angle_sr", "sun_solid_angle_ci95_sr", "sun_angular_diameter_deg",
    "sun_angular_diameter_ci95_deg", "direct_sun", "sun_resolved", "interval_method",
    "sun_sky_luminance_ratio", "sun_zenith_deg", "sky_view_factor", "true_sun",
    "lit", "shadow", "falloff", "warnings", "version",
)


#: Keys every region object (``lit``, ``shadow``) of ``solve --json`` has.
REGION_JSON_KEYS = (
    "path", "roi", "roi_coords", "roi_viewer", "roi_sensor", "roi_given", "orientation", "orientation_name",
    "falloff_gain", "falloff_source", "sample_px", "samples_used", "mean_relative_luminance", "kind",
    "colour_matrix",
)


@dataclass
class Solution:
    """Everything ``solve`` measured and inferred.

    Attributes
    ----------
    lit, shadow
        The two regions' statistics (``mean_xyz`` exposure-normalised).
    sun
        The inference from their ratio.
    kinds
        ``"raw"``, ``"linear"`` or ``"display"`` of the lit and the shadow image.
    matrix_sources
        Where each image's colour matrix came from [text].
    warnings
        Messages for the user [text].
    settings
        The settings of the run.
    truth
        The comparison with a synthetic scene's ``truth.json``, or None.
    extra
        More JSON keys (the real sky, the segmentation ...).
    extra_rows
        (label, text) rows for the table.
    artifacts
        In-memory outputs for plots and mask files (never in the JSON), e.g.
        the :class:`sunshade.image.segment.core.Segmentation` of automatic regions, or
        ``lit_metadata``, the lit image's :attr:`sunshade.io.decode.Image.metadata` (a
        batch's time and GPS columns read it instead of the file a second time).
    """

    lit: RegionStats
    shadow: RegionStats
    sun: SunResult
    kinds: tuple[str, str]
    matrix_sources: tuple[str, str]
    warnings: list[str]
    settings: Settings
    truth: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    extra_rows: list[tuple[str, str]] = field(default_factory=list)
    artifacts: dict[str, Any] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``solve --json``."""
        s = self.sun
        p = s.params
        out: dict[str, Any] = {
            "ratio_lit_shadow": s.ratio_lit_shadow,
            "ratio_lit_shadow_ci95": list(s.ratio_lit_shadow_ci),
            "sun_fraction": s.sun_fraction,
            "sun_to_sky_irradiance": s.sun_to_sky_irradiance,
            "sun_solid_angle_sr": s.sun_solid_angle_sr,
            "sun_solid_angle_ci95_sr": list(s.sun_solid_angle_ci_sr),
            "sun_solid_angle_ci95_rho_sr": (list(s.sun_solid_angle_ci_rho_sr)
                                            if s.sun_solid_angle_ci_rho_sr else None),
            "sun_solid_angle_ci95_total_sr": list(s.sun_solid_angle_ci_total_sr),
            "sun_angular_diameter_deg": s.sun_angular_diameter_deg,
            "sun_angular_diameter_ci95_deg": list(s.sun_angular_diameter_ci_deg),
            "direct_sun": s.direct_sun,
            "sun_resolved": s.resolved,
            "interval_method": s.interval_method,
            "confidence": p.confidence,
            "sun_sky_luminance_ratio": p.sun_sky_ratio,
            "sun_sky_luminance_ratio_sigma": p.sun_sky_ratio_sigma,
            "sun_zenith_deg": p.zenith_deg,
            "sky_view_factor": p.sky_view_factor,
            "true_sun": {
                "solid_angle_sr": s.true_sun_solid_angle_sr,
                "angular_diameter_deg": s.true_sun_angular_diameter_deg,
                "measured_over_true": s.sun_solid_angle_sr / s.true_sun_solid_angle_sr,
                "implied_sun_sky_luminance_ratio": s.implied_sun_sky_ratio,
            },
            "lit": dict(self.lit.as_dict(), kind=self.kinds[0], colour_matrix=self.matrix_sources[0]),
            "shadow": dict(self.shadow.as_dict(), kind=self.kinds[1], colour_matrix=self.matrix_sources[1]),
            "warnings": list(self.warnings),
            "version": __version__,
        }
        if self.truth is not None:
            out["truth"] = self.truth
        out.update(self.extra)
        return json_safe(out)


def reconcile_exposures(lit_exp, shadow_exp, lit_path, shadow_path, warnings):
    """A value missing in either image is dropped from both, with a warning.

    Using it on one side only would scale one image by, say, its ISO and the
    other by 1.  Dropping it assumes the missing setting was equal in both —
    which the warning says.

    Parameters
    ----------
    lit_exp, shadow_exp
        :class:`sunshade.image.exposure.Exposure` of each image, flags applied.
    lit_path, shadow_path
        The image files [file paths], for the warning.
    warnings
        List the warning is appended to [text].

    Returns
    -------
    tuple of Exposure
        The lit and shadow exposures with the one-sided values dropped.
    """
    # Field -> (what the warning calls it, the flag that supplies it: the setting's name).
    names = {n: (label, "--" + SETTING_NAMES[n].replace("_", "-"))
             for n, label in (("exposure_time_s", "exposure time"), ("f_number", "f-number"), ("iso", "ISO"))}
    same_file = lit_path == shadow_path
    lit_vals = {n: getattr(lit_exp, n) for n in names}
    sh_vals = {n: getattr(shadow_exp, n) for n in names}
    dropped: dict[tuple[str, ...], list[str]] = {}
    for n in names:
        if lit_vals[n] is None or sh_vals[n] is None:
            which = tuple(str(p) for p, v in ((lit_path, lit_vals[n]), (shadow_path, sh_vals[n]))
                          if v is None)
            dropped.setdefault(which, []).append(n)
            lit_vals[n] = sh_vals[n] = None
    if not same_file:
        for which, missing in dropped.items():
            labels = ", ".join(names[n][0] for n in missing)
            flags = "/".join(names[n][1] for n in missing)
            warnings.append(f"{' and '.join(which)}: no {labels} in the metadata and no {flags}: "
                            "assumed equal in both images")
    lit_new = Exposure(**lit_vals, sources=dict(lit_exp.sources))
    sh_new = Exposure(**sh_vals, sources=dict(shadow_exp.sources))
    return lit_new, sh_new


#: The keys of a ``truth.json`` that are compared or echoed, and their lower bound (each a finite number).
_TRUTH_NUMBERS = {"sun_solid_angle_sr": 0.0, "ratio_lit_shadow": 0.0, "sun_sky_luminance_ratio": 0.0,
                  "sun_zenith_deg": None, "sky_view_factor": None}


def compare_with_truth(sol: Solution, truth: dict) -> dict:
    """Errors of the result against a synthetic scene's ``truth.json``."""
    out = {k: truth[k] for k in _TRUTH_NUMBERS if k in truth}
    om = truth.get("sun_solid_angle_sr")
    if om:
        out["sun_solid_angle_error_percent"] = 100 * (sol.sun.sun_solid_angle_sr / om - 1)
        lo, hi = sol.sun.sun_solid_angle_ci_sr
        out["truth_inside_ci95"] = bool(lo <= om <= hi) if math.isfinite(lo) else None
    k = truth.get("ratio_lit_shadow")
    if k:
        out["ratio_lit_shadow_error_percent"] = 100 * (sol.sun.ratio_lit_shadow / k - 1)
    return out


def read_truth(path) -> dict:
    """A synthetic scene's ``truth.json``, for :func:`compare_with_truth`.

    Raises
    ------
    UsageError
        When the file cannot be read, is not JSON, or is not one JSON object.
    """
    try:
        value = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise UsageError(f"cannot read the truth file ({one_line(exc)[:200]}); give a synthetic scene's "
                         "truth.json", path=path) from None
    except RecursionError:
        raise UsageError("cannot read the truth file (nested too deeply to be a truth.json); give a "
                         "synthetic scene's truth.json", path=path) from None
    if not isinstance(value, dict):
        raise UsageError(f"a truth file holds one JSON object (a synthetic scene's truth.json), "
                         f"got a JSON {type(value).__name__}", path=path)
    for key, low in _TRUTH_NUMBERS.items():
        v = value.get(key)
        # Compared by division: a string, list, bool or NaN there is the file's mistake, not ours.
        if key in value and not (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                 and (low is None or v > low)):
            must = "a finite number" + ("" if low is None else f" > {low:g}")
            raise UsageError(f"'{key}' must be {must}, got {quote(v)}; give a synthetic "
                             "scene's truth.json", path=path)
    return value
