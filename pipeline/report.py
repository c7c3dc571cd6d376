"""Report: the result as a JSON-ready dict and as a short aligned table."""

from __future__ import annotations

import json
import math
from typing import Any

from pipeline import __version__

__all__ = ["solution_to_dict", "format_table", "dumps", "JSON_KEYS"]

#: Keys every ``solve --json`` object has (checked by the schema test).
JSON_KEYS = (
    "ratio_lit_shadow", "ratio_lit_shadow_ci95", "sun_fraction", "sun_to_sky_irradiance",
    "sun_solid_angle_sr", "sun_solid_angle_ci95_sr", "sun_angular_diameter_deg",
    "sun_angular_diameter_ci95_deg", "direct_sun", "sun_resolved", "interval_method",
    "sun_sky_luminance_ratio", "sun_zenith_deg", "sky_view_factor", "true_sun",
    "lit", "shadow", "warnings", "version",
)


def _clean(value):
    """NaN/inf → None and tuples → lists, so the JSON is strict."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value


def solution_to_dict(sol) -> dict[str, Any]:
    """The JSON object of ``solve --json`` for a :class:`pipeline.solve.Solution`."""
    s = sol.sun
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
        "lit": dict(sol.lit.as_dict(), kind=sol.kinds[0], colour_matrix=sol.matrix_sources[0]),
        "shadow": dict(sol.shadow.as_dict(), kind=sol.kinds[1], colour_matrix=sol.matrix_sources[1]),
        "warnings": list(sol.warnings),
        "version": __version__,
    }
    if sol.truth is not None:
        out["truth"] = sol.truth
    out.update(sol.extra)
    return _clean(out)


def dumps(obj) -> str:
    return json.dumps(_clean(obj), indent=2, allow_nan=False)


def _g(x, digits=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return f"{x:.{digits}g}"


def format_table(sol) -> str:
    """The human-readable result: a short aligned table, then the warnings."""
    d = solution_to_dict(sol)
    s = sol.sun
    rows: list[tuple[str, str]] = []

    def region(name):
        r = d[name]
        ex = r["samples_excluded"]
        excl = ", ".join(f"{v} {k}" for k, v in ex.items() if v) or "none excluded"
        auto = "segmentation" in d or "auto_regions" in d  # a mask, not a rectangle
        where = ("ROI " + ",".join(map(str, r["roi"])) if r["roi"]
                 else "automatic region" if auto else "whole frame")
        return (f"{r['path']}  ({where}; {r['samples_used']} samples of {r['sample_px']}x"
                f"{r['sample_px']} px, {excl}); mean L = {_g(r['mean_relative_luminance'])}")

    rows.append(("lit", region("lit")))
    rows.append(("shadow", region("shadow")))
    ci = d["ratio_lit_shadow_ci95"]
    rows.append(("k = E_lit / E_shadow", f"{_g(s.ratio_lit_shadow, 5)}   95 % [{_g(ci[0], 5)}, {_g(ci[1], 5)}]"))
    rows.append(("sun share of lit", f"{100 * s.sun_fraction:.1f} %"))
    rows.append(("E_sun / E_sky", _g(s.sun_to_sky_irradiance)))
    oc = d["sun_solid_angle_ci95_sr"]
    if d.get("mode") == "inverse":  # Omega is given; rho is the answer (an extra row)
        rows.append(("sun solid angle", f"{_g(d['sun_solid_angle_sr'])} sr, given "
                     f"({d.get('sun_solid_angle_source')}); zenith {s.params.zenith_deg:g}°, "
                     f"V = {s.params.sky_view_factor:g}"))
    else:
        rows.append(("sun solid angle", f"{_g(s.sun_solid_angle_sr)} sr   95 % [{_g(oc[0])}, {_g(oc[1])}]"
                     f"   (rho = {_g(s.params.sun_sky_ratio)}, zenith {s.params.zenith_deg:g}°, "
                     f"V = {s.params.sky_view_factor:g})"))
    if d["sun_solid_angle_ci95_rho_sr"]:
        r = d["sun_solid_angle_ci95_rho_sr"]
        t = d["sun_solid_angle_ci95_total_sr"]
        rows.append(("  from rho's sigma", f"[{_g(r[0])}, {_g(r[1])}] sr; combined [{_g(t[0])}, {_g(t[1])}] sr"))
    dc = d["sun_angular_diameter_ci95_deg"]
    rows.append(("angular diameter", f"{d['sun_angular_diameter_deg']:.4f}°   95 % [{_g(dc[0])}, {_g(dc[1])}]°"))
    implied = s.implied_sun_sky_ratio
    rows.append(("true sun (1 AU)", f"{_g(s.true_sun_solid_angle_sr)} sr, {s.true_sun_angular_diameter_deg:.3f}°;"
                 f" measured/true = {_g(d['true_sun']['measured_over_true'], 3)}"
                 + (f"; rho implied by the true sun = {_g(implied, 4)}" if implied else "")))
    if sol.truth is not None:
        t = sol.truth
        rows.append(("ground truth", f"{_g(t.get('sun_solid_angle_sr'))} sr, k = {_g(t.get('ratio_lit_shadow'), 5)}"
                     f"; error in solid angle {t.get('sun_solid_angle_error_percent', float('nan')):+.3f} %"))
    for key, label in sol.extra_rows:
        rows.append((key, label))
    width = max(len(r[0]) for r in rows)
    lines = [f"sunshade {__version__}: the sun's solid angle from a shadow"]
    lines += [f"  {k.ljust(width)}  {v}" for k, v in rows]
    if d["warnings"]:
        lines.append("warnings:")
        lines += [f"  - {w}" for w in d["warnings"]]
    return "\n".join(lines)
