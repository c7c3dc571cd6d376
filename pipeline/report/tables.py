"""The human-readable results: the tables of ``solve``, ``sky``, ``lab``, ``summarize`` and ``--timing``.

Every number goes through :func:`sunshade.report.format.g`, so a missing or
non-finite value prints as ``n/a`` everywhere.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

from sunshade._version import __version__
from sunshade.app.plan import Plan
from sunshade.report.format import g

if TYPE_CHECKING:  # annotations only: importing app.sky costs a solve's start-up ~25 ms
    from sunshade.app.sky import SkyMeasurement

__all__ = [
    "format_table",
    "timing_report",
    "format_lab_table",
    "format_measurement",
    "format_summary",
]


def format_table(sol) -> str:
    """The human-readable result: a short aligned table, then the warnings."""
    d = sol.to_dict()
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
                f"{r['sample_px']} px, {excl}); mean L = {g(r['mean_relative_luminance'])}")

    rows.append(("lit", region("lit")))
    rows.append(("shadow", region("shadow")))
    ci = d["ratio_lit_shadow_ci95"]
    rows.append(("k = E_lit / E_shadow", f"{g(s.ratio_lit_shadow, 5)}   95 % [{g(ci[0], 5)}, {g(ci[1], 5)}]"))
    rows.append(("sun share of lit", f"{100 * s.sun_fraction:.1f} %"))
    rows.append(("E_sun / E_sky", g(s.sun_to_sky_irradiance)))
    oc = d["sun_solid_angle_ci95_sr"]
    if d.get("mode") == "inverse":  # Omega is given; rho is the answer (an extra row)
        rows.append(("sun solid angle", f"{g(d['sun_solid_angle_sr'])} sr, given "
                     f"({d.get('sun_solid_angle_source')}); zenith {s.params.zenith_deg:g}°, "
                     f"V = {s.params.sky_view_factor:g}"))
    else:
        rows.append(("sun solid angle", f"{g(s.sun_solid_angle_sr)} sr   95 % [{g(oc[0])}, {g(oc[1])}]"
                     f"   (rho = {g(s.params.sun_sky_ratio)}, zenith {s.params.zenith_deg:g}°, "
                     f"V = {s.params.sky_view_factor:g})"))
    if d["sun_solid_angle_ci95_rho_sr"]:
        r = d["sun_solid_angle_ci95_rho_sr"]
        t = d["sun_solid_angle_ci95_total_sr"]
        rows.append(("  from rho's sigma", f"[{g(r[0])}, {g(r[1])}] sr; combined [{g(t[0])}, {g(t[1])}] sr"))
    dc = d["sun_angular_diameter_ci95_deg"]
    rows.append(("angular diameter", f"{d['sun_angular_diameter_deg']:.4f}°   95 % [{g(dc[0])}, {g(dc[1])}]°"))
    implied = s.implied_sun_sky_ratio
    rows.append(("true sun (1 AU)", f"{g(s.true_sun_solid_angle_sr)} sr, {s.true_sun_angular_diameter_deg:.3f}°;"
                 f" measured/true = {g(d['true_sun']['measured_over_true'], 3)}"
                 + (f"; rho implied by the true sun = {g(implied, 4)}" if implied else "")))
    if sol.truth is not None:
        t = sol.truth
        rows.append(("ground truth", f"{g(t.get('sun_solid_angle_sr'))} sr, k = {g(t.get('ratio_lit_shadow'), 5)}"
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


def timing_report(plan: Plan) -> str:
    """Wall time since the interpreter started, CPU time, peak RSS and the plan check.

    Returns
    -------
    str
        Lines for stderr: ``time: wall … s, cpu … s, peak RSS … MiB`` and
        ``plan check: ok`` or the heavy modules loaded against the plan.
    """
    import os
    import resource
    import time

    ru = resource.getrusage(resource.RUSAGE_SELF)
    # ru_maxrss is in KiB on Linux (bytes on macOS).
    peak_mib = ru.ru_maxrss / (1024 * 1024 if sys.platform == "darwin" else 1024)
    try:
        with open(f"/proc/{os.getpid()}/stat") as fh:
            start_ticks = int(fh.read().rsplit(")", 1)[1].split()[19])
        with open("/proc/uptime") as fh:
            uptime = float(fh.read().split()[0])
        wall = uptime - start_ticks / os.sysconf("SC_CLK_TCK")
        wall_text = f"wall {wall:.2f} s since process start"
    except (OSError, ValueError, IndexError):
        wall_text = f"wall {time.perf_counter():.2f} s (perf counter)"
    cpu = ru.ru_utime + ru.ru_stime
    bad = plan.unexpected_modules()
    check = "ok (no heavy module outside the plan was imported)" if not bad else \
        "VIOLATED: imported although the plan skipped them: " + ", ".join(bad)
    return (f"time: {wall_text}, cpu {cpu:.2f} s, peak RSS {peak_mib:.0f} MiB\n"
            f"plan check: {check}")


def _fmt_params(p):
    return ", ".join(f"{k}={v:.6g}" for k, v in p.items())


def format_lab_table(rows):
    """The human table: one line per row, then the Levoy comparison."""
    head = ("exercise", "parameters", "closed form", "numerical", "rel diff", "QMC (± se)",
            "units", "ok")
    body = [(r.id, _fmt_params(r.params), f"{r.closed_form:.15g}", f"{r.numerical:.15g}",
             f"{r.rel_error:.1e}", f"{r.qmc:.9g} ± {r.qmc_stderr:.1e}", r.units,
             "yes" if r.agrees else "NO") for r in rows]
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(head, widths)),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(c.ljust(w) for c, w in zip(line, widths)) for line in body]
    notes = sorted({r.note for r in rows if r.note})
    for r in rows:
        if r.offset:
            lines.append(f"  {r.id}: model_offset {r.offset:+.3e} ({r.offset / r.closed_form:+.2e} "
                         "relative) expected from the point-sun approximation")
    for r in rows:
        if r.id.startswith("levoy_") and r.extra:
            e = r.extra
            lines.append(
                f"  {r.id}: Omega = {r.closed_form:.4g} sr, diameter {e['angular_diameter_deg']:.4f} deg; "
                f"true sun {e['true_solid_angle_mean_sr']:.4g} sr "
                f"({e['true_angular_diameter_mean_deg']:.4f} deg; perihelion "
                f"{e['true_solid_angle_perihelion_sr']:.4g}, aphelion "
                f"{e['true_solid_angle_aphelion_sr']:.4g}); ratio {e['ratio_to_true_mean']:.3f}")
    lines += [f"  note: {n}" for n in notes]
    total = sum(r.seconds for r in rows)
    lines.append(f"{sum(r.agrees for r in rows)}/{len(rows)} rows agree; {total:.2f} s")
    return "\n".join(lines)


def _bracket_rows(m: SkyMeasurement) -> list[tuple[str, str]]:
    """A RAW bracket's circle, falloff and frames."""
    b = m.bracket
    if b is None:
        return []
    c = b["circle"]
    circle = c["source"] + (f": centre ({c['cx_px']:.1f}, {c['cy_px']:.1f}) px, radius {c['radius_px']:.1f} px"
                            if "cx_px" in c else "")
    rows = [("image circle", circle), ("falloff", str(b["falloff"].get("source", "none")))]
    if b["camera_tilt_deg"]:
        rows.append(("camera tilt", f"{b['camera_tilt_deg']:g}° toward azimuth {b['camera_azimuth_deg']:g}°"))
    for i, f in enumerate(b["frames"]):
        ex = f["exposure"]
        rows.append((f"frame {i}", f"{Path(f['path']).name}: t {g(ex['exposure_time_s'])} s, f/{g(ex['f_number'])}, "
                                   f"ISO {g(ex['iso'])}, ND {g(f['nd_stops'])}; clipped "
                                   f"{100 * f['clipped_fraction']:.2f} %, near black "
                                   f"{100 * f['near_black_fraction']:.1f} %, used {100 * f['used_fraction']:.1f} %, "
                                   f"{100 * f['energy_share']:.1f} % of the light"))
    return rows


def format_measurement(m: SkyMeasurement) -> str:
    """The human-readable summary of ``sunshade sky``."""
    rows = [("panorama", f"{m.path} ({m.shape[1]}x{m.shape[0]} {m.projection}, {m.colourspace})")]
    if m.sun_found:
        rows.append(("sun", f"zenith {m.sun_zenith_deg:.2f}° (elevation {90 - m.sun_zenith_deg:.2f}°), "
                            f"azimuth {m.sun_azimuth_deg:.2f}°; {m.sun_pixels} px within "
                            f"{m.sun_region_radius_deg:.2f}°"))
        rows.append(("E_sun", f"{g(m.sun_irradiance_horizontal)} horizontal, "
                              f"{g(m.sun_irradiance_normal)} normal to the sun"))
        rows.append(("apparent sun", f"{g(m.sun_apparent_solid_angle_sr)} sr (an upper bound set by "
                                     f"the pixels and the lens; the sun is {g(m.true_sun_solid_angle_sr)} sr)"))
    else:
        rows.append(("sun", "not found"))
    rows.append(("E_sky", f"{g(m.sky_irradiance_horizontal)} horizontal; mean L_sky "
                          f"{g(m.sky_mean_luminance)}, E_sky/pi {g(m.sky_equivalent_luminance)}"))
    if m.sky_mean_luminance:
        rows.append(("sky uniformity", f"E_sky / (pi mean L_sky) = "
                                       f"{m.sky_equivalent_luminance / m.sky_mean_luminance:.3f} "
                                       "(1 for the uniform sky the seed assumes)"))
    rows.append(("E_total", f"{g(m.total_irradiance_horizontal)}; sun share "
                            f"{100 * m.sun_fraction:.1f} %"))
    if m.sun_found:
        rows.append(("rho = L_sun/L_sky", f"{g(m.sun_sky_luminance_ratio)} (true Omega), "
                                           f"{g(m.sun_sky_luminance_ratio_apparent)} (apparent Omega), "
                                           f"{g(m.sun_sky_luminance_ratio_equivalent)} (true Omega, "
                                           "L_sky = E_sky/pi: use with solve)"))
    if m.sun_clipped:
        rows.append(("clipped", "; ".join(m.clip_reasons)))
    if m.sun_fill_factor is not None:
        rows.append(("sun disc fill", f"x{m.sun_fill_factor:.4g} to match {m.measured_illuminance:g} lx"))
    rows += [("not the sun", w) for w in m.not_sun]
    if m.colours is not None:
        parts = [f"{name} {m.colours[name]['cct_k']:.0f} K (Duv {m.colours[name]['duv']:+.4f})"
                 for name in ("sun", "sky") if m.colours.get(name)]
        rows.append(("colours", ", ".join(parts) or "none"))
        rows += [("colour note", w) for w in m.colours["warnings"]]
    rows += _bracket_rows(m)
    width = max(len(k) for k, _ in rows)
    source = "an HDR panorama" if m.bracket is None else f"a {m.bracket['input']} (cd/m^2, lx)"
    lines = [f"sunshade sky: sun and sky from {source}"]
    lines += [f"  {k.ljust(width)}  {v}" for k, v in rows]
    if m.warnings:
        lines.append("warnings:")
        lines += [f"  - {w}" for w in m.warnings]
    return "\n".join(lines)


def format_summary(s: dict) -> str:
    """The text of ``sunshade summarize`` for one :func:`summarize_rows` result."""
    lines = [f"{s.get('file', 'results')}: {s['rows']} inputs, {s['ok']} ok, {s['failed']} failed"]
    if s.get("damaged_lines"):
        lines.append(f"  {s['damaged_lines']} damaged line(s) skipped")
    if s["failed"]:
        lines.append("  failed: " + ", ".join(f"{n} {k}" for k, n in
                                              sorted(s["failures_by_kind"].items(), key=lambda kv: -kv[1])))
        lines += [f"    - {m}" for m in s["failure_examples"]]
    om = s.get("sun_solid_angle_sr")
    if om:
        rel = om["relative_spread"]
        lines.append(f"  sun solid angle: median {g(om['median'])} sr, robust sigma {g(om['robust_sigma'])} sr"
                     + (f" ({100 * rel:.1f} %)" if rel is not None else "")
                     + f", IQR [{g(om['iqr'][0])}, {g(om['iqr'][1])}] sr, range [{g(om['min'])}, "
                       f"{g(om['max'])}] sr over {om['n']} rows")
        lines.append(f"  median 95 % interval width {g(s['median_ci95_width_sr'])} sr; median sun share "
                     + (f"{100 * s['median_sun_fraction']:.1f} %" if s["median_sun_fraction"] is not None else "n/a")
                     + f"; median k {g(s['median_ratio_lit_shadow'], 5)}")
    if s.get("median_abs_error_percent") is not None:
        lines.append(f"  against the ground truth: median |error| {s['median_abs_error_percent']:.3g} %")
    if s.get("time_first"):
        lines.append(f"  captured {s['time_first']} to {s['time_last']}")
    if s.get("outliers"):
        lines.append(f"  outliers ({len(s['outliers'])}):")
        lines += [f"    - {o['input']}: {g(o['sun_solid_angle_sr'])} sr (z = {o['z']:.1f})"
                  for o in s["outliers"][:20]]
    elif om:
        lines.append("  no outliers")
    return "\n".join(lines)
