"""Batch results over time: per-run statistics and the time-series plot.

Both work on the rows of a ``sunshade batch`` output (JSON lines or CSV),
after :func:`latest_rows` keeps the last row of each input (a ``--resume
--retry-failed`` run appends a newer row for an input instead of rewriting the
file).

The spread of the solid angle is robust: :math:`1.4826\\,\\mathrm{MAD}`
estimates the standard deviation of normal data and ignores a few wild rows,
and an outlier is a row whose modified z-score
:math:`0.6745\\,|\\Omega - \\tilde\\Omega| / \\mathrm{MAD}` exceeds 3.5 [1]_.

References
----------
.. [1] Iglewicz, B. and Hoaglin, D. C., "How to Detect and Handle Outliers",
   ASQC Basic References in Quality Control 16 (1993), section 3.
"""

from __future__ import annotations

import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from pipeline.batch import flatten_row

__all__ = ["latest_rows", "summarize_rows", "format_summary", "plot_rows", "row_times"]


def latest_rows(rows) -> list[dict]:
    """Flat rows (:data:`pipeline.batch.CSV_COLUMNS`), the last one of each input key, in file order."""
    last: dict[str, int] = {}
    flat = [flatten_row(r) for r in rows]
    for i, r in enumerate(flat):
        last[str(r.get("key"))] = i
    keep = sorted(last.values())
    return [flat[i] for i in keep]


def _parse_time(text):
    if not text:
        return None
    try:
        return datetime.fromisoformat(str(text))
    except ValueError:
        return None


def row_times(rows) -> list | None:
    """Capture times of flat rows as datetimes, or None unless every row has one.

    Times with a UTC offset are converted to UTC; naive (local) times are
    kept as they are, but a mix of both cannot share an axis and gives None.
    """
    times = [_parse_time(r.get("time")) for r in rows]
    if not times or any(t is None for t in times):
        return None
    aware = [t.tzinfo is not None for t in times]
    if all(aware):
        return [t.astimezone(timezone.utc) for t in times]
    if not any(aware):
        return times
    return None


def _num(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def summarize_rows(rows, *, outlier_z: float = 3.5) -> dict[str, Any]:
    """Statistics of one results file.

    Parameters
    ----------
    rows
        Rows from :func:`pipeline.batch.read_rows`.
    outlier_z
        Modified z-score [1] above which a good row is an outlier.

    Returns
    -------
    dict
        ``rows``, ``ok``, ``failed``, ``failures_by_kind``; over the good
        rows: ``sun_solid_angle_sr`` (``median``, ``robust_sigma`` =
        1.4826 MAD, ``relative_spread`` = robust_sigma / median, ``iqr``,
        ``min``, ``max``), ``median_ci95_width_sr``, ``median_sun_fraction``,
        ``median_ratio_lit_shadow``, ``time_first``/``time_last``,
        ``outliers`` (input, Ω [sr], z) and, where truths are known,
        ``median_abs_error_percent``.
    """
    import numpy as np

    flat = latest_rows(rows)
    good = [r for r in flat if r.get("ok")]
    bad = [r for r in flat if not r.get("ok")]
    kinds: dict[str, int] = {}
    for r in bad:
        k = r.get("error_kind") or "error"
        kinds[k] = kinds.get(k, 0) + 1
    out: dict[str, Any] = {"rows": len(flat), "ok": len(good), "failed": len(bad),
                           "failures_by_kind": kinds,
                           "failure_examples": [r.get("error") for r in bad[:5]]}
    om_rows = [(r, _num(r.get("sun_solid_angle_sr"))) for r in good]
    om_rows = [(r, v) for r, v in om_rows if v is not None]
    if om_rows:
        om = np.array([v for _, v in om_rows], dtype=np.float64)
        med = float(np.median(om))
        mad = float(np.median(np.abs(om - med)))
        q25, q75 = (float(x) for x in np.percentile(om, [25, 75]))
        out["sun_solid_angle_sr"] = {
            "median": med, "robust_sigma": 1.4826 * mad,
            "relative_spread": 1.4826 * mad / med if med > 0 else None,
            "iqr": [q25, q75], "min": float(om.min()), "max": float(om.max()), "n": int(om.size)}
        widths = [(_num(r.get("sun_solid_angle_ci95_hi_sr")), _num(r.get("sun_solid_angle_ci95_lo_sr")))
                  for r, _ in om_rows]
        widths = [h - lo for h, lo in widths if h is not None and lo is not None]
        out["median_ci95_width_sr"] = float(np.median(widths)) if widths else None
        outliers = []
        if mad > 0:
            z = 0.6745 * np.abs(om - med) / mad
            outliers = [{"input": r["input"], "sun_solid_angle_sr": v, "z": float(zi)}
                        for (r, v), zi in zip(om_rows, z) if zi > outlier_z]
        out["outliers"] = sorted(outliers, key=lambda o: -o["z"])
    else:
        out["sun_solid_angle_sr"] = None
        out["median_ci95_width_sr"] = None
        out["outliers"] = []
    for name, col in (("median_sun_fraction", "sun_fraction"), ("median_ratio_lit_shadow", "ratio_lit_shadow")):
        vals = [v for v in (_num(r.get(col)) for r in good) if v is not None]
        out[name] = float(np.median(vals)) if vals else None
    errs = [abs(v) for v in (_num(r.get("sun_solid_angle_error_percent")) for r in good) if v is not None]
    out["median_abs_error_percent"] = float(np.median(errs)) if errs else None
    times = [t for t in (_parse_time(r.get("time")) for r in good) if t is not None]
    try:
        out["time_first"] = min(times).isoformat() if times else None
        out["time_last"] = max(times).isoformat() if times else None
    except TypeError:  # aware and naive times cannot be ordered together
        out["time_first"] = out["time_last"] = None
    return out


def _g(x, digits=4):
    return "n/a" if x is None else f"{x:.{digits}g}"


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
        lines.append(f"  sun solid angle: median {_g(om['median'])} sr, robust sigma {_g(om['robust_sigma'])} sr"
                     + (f" ({100 * rel:.1f} %)" if rel is not None else "")
                     + f", IQR [{_g(om['iqr'][0])}, {_g(om['iqr'][1])}] sr, range [{_g(om['min'])}, "
                       f"{_g(om['max'])}] sr over {om['n']} rows")
        lines.append(f"  median 95 % interval width {_g(s['median_ci95_width_sr'])} sr; median sun share "
                     + (f"{100 * s['median_sun_fraction']:.1f} %" if s["median_sun_fraction"] is not None else "n/a")
                     + f"; median k {_g(s['median_ratio_lit_shadow'], 5)}")
    if s.get("median_abs_error_percent") is not None:
        lines.append(f"  against the ground truth: median |error| {s['median_abs_error_percent']:.3g} %")
    if s.get("time_first"):
        lines.append(f"  captured {s['time_first']} to {s['time_last']}")
    if s.get("outliers"):
        lines.append(f"  outliers ({len(s['outliers'])}):")
        lines += [f"    - {o['input']}: {_g(o['sun_solid_angle_sr'])} sr (z = {o['z']:.1f})"
                  for o in s["outliers"][:20]]
    elif om:
        lines.append("  no outliers")
    return "\n".join(lines)


def plot_rows(rows, path, *, title: str = "sunshade batch") -> Path:
    """Draw Ω with its interval, the sun's share and the solar zenith over the capture time.

    The x axis is the capture time where every good row has one (UTC where
    the files record their UTC offset), the input number otherwise.  The
    zenith panel shows the zenith computed from the EXIF time and GPS where
    known, else the zenith each row was solved with.

    Parameters
    ----------
    rows
        Rows from :func:`pipeline.batch.read_rows`.
    path
        PNG to write (atomically).
    title
        Figure title.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from pipeline.io import atomic_path
    from pipeline.radiometry import true_sun_solid_angle

    flat = latest_rows(rows)
    good = [r for r in flat if r.get("ok") and _num(r.get("sun_solid_angle_sr")) is not None]
    times = row_times(good)
    if times is not None:
        order = sorted(range(len(good)), key=lambda i: times[i])
    else:
        order = sorted(range(len(good)), key=lambda i: (good[i].get("index") is None, good[i].get("index") or 0))
    good = [good[i] for i in order]
    x = [times[i] for i in order] if times is not None else list(range(1, len(good) + 1))

    def col(name):
        return np.array([np.nan if _num(r.get(name)) is None else _num(r.get(name)) for r in good], dtype=float)

    fig = Figure(figsize=(9, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    failed = len(flat) - sum(1 for r in flat if r.get("ok"))
    fig.suptitle(f"{title}: {len(good)} good rows" + (f", {failed} failed" if failed else ""))
    om, lo, hi = col("sun_solid_angle_sr"), col("sun_solid_angle_ci95_lo_sr"), col("sun_solid_angle_ci95_hi_sr")
    ax = axes[0]
    if good:
        yerr = np.vstack([np.where(np.isfinite(lo), om - lo, 0), np.where(np.isfinite(hi), hi - om, 0)])
        ax.errorbar(x, om, yerr=np.clip(yerr, 0, None), fmt="o", ms=3, lw=0.8, capsize=2,
                    label="measured, 95 % interval")
    ax.axhline(float(true_sun_solid_angle()), color="tab:orange", ls="--", lw=1, label="true sun (1 au)")
    ax.set_ylabel("sun solid angle Ω [sr]")
    ax.legend(loc="best", fontsize="small")
    ax = axes[1]
    ax.plot(x, 100 * col("sun_fraction"), "o-", ms=3, lw=0.8, color="tab:green")
    ax.set_ylabel("sun's share of lit [%]")
    ax = axes[2]
    zen_exif = col("exif_solar_zenith_deg")
    if good and np.isfinite(zen_exif).any():
        ax.plot(x, zen_exif, "o-", ms=3, lw=0.8, color="tab:red", label="from EXIF time and GPS")
    if good:
        ax.plot(x, col("sun_zenith_deg"), ".", ms=3, color="tab:gray", label="used in the solve")
        ax.legend(loc="best", fontsize="small")
    ax.set_ylabel("solar zenith [°]")
    ax.set_xlabel("capture time (UTC)" if times is not None and times and times[0].tzinfo is not None
                  else "capture time" if times is not None else "input")
    if not good:
        axes[0].text(0.5, 0.5, "no good rows", transform=axes[0].transAxes, ha="center", va="center")
    if times is not None:
        fig.autofmt_xdate()
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path
