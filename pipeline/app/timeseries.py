"""Batch results over time: per-run statistics and the time-series plot.

Both work on the rows of a ``sunshade batch`` output (JSON lines or CSV),
after :func:`latest_rows` keeps the last row of each input (a ``--resume
--retry-failed`` run appends a newer row for an input instead of rewriting the
file).

The spread of the solid angle is robust: :math:`1.4826\\,\\mathrm{MAD}`
(:data:`sunshade.image.robust.MAD_TO_SIGMA` times the median absolute
deviation) estimates the standard deviation of normal data and ignores a few
wild rows, and an outlier is a row whose modified z-score
:math:`0.6745\\,|\\Omega - \\tilde\\Omega| / \\mathrm{MAD}` exceeds 3.5 [1]_.

References
----------
.. [1] Iglewicz, B. and Hoaglin, D. C., "How to Detect and Handle Outliers",
   ASQC Basic References in Quality Control 16 (1993), section 3.
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from typing import Any

from sunshade.image.robust import MAD_TO_SIGMA
from sunshade.io.rows import finite_number, flatten_row

__all__ = [
    "latest_rows",
    "row_times",
    "summarize_rows",
]


def _input_identity(row: dict) -> str:
    """Which input a row is of: its key without the files' sizes and times.

    A file that changed since its row was written gets a new key (so
    ``--resume`` solves it again), and its new row supersedes the old one
    (docs/batch.md): the paths and a manifest row's settings say which input
    it is, the size and time only which version of it.
    """
    key = row.get("key")
    try:
        k = json.loads(key) if isinstance(key, str) else key
    except (ValueError, RecursionError):
        k = None
    if not isinstance(k, dict):  # no key (not written by sunshade batch): the names say it
        return json.dumps([row.get("input"), row.get("shadow_input")], default=str)
    ident = {name: part.get("path") if isinstance(part, dict) else part for name, part in k.items()}
    return json.dumps(ident, sort_keys=True, default=str)


def latest_rows(rows) -> list[dict]:
    """Flat rows (:data:`sunshade.io.rows.CSV_COLUMNS`), the last one of each input, in file order.

    An input is its files' paths and a manifest row's own settings (not their
    sizes and times): a re-solved file's newer row supersedes the older.
    """
    last: dict[str, int] = {}
    flat = [flatten_row(r) for r in rows]
    for i, r in enumerate(flat):
        last[_input_identity(r)] = i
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



def summarize_rows(rows, *, outlier_z: float = 3.5) -> dict[str, Any]:
    """Statistics of one results file.

    Parameters
    ----------
    rows
        Rows from :func:`sunshade.io.rows.read_rows`.
    outlier_z
        Modified z-score [1] above which a good row is an outlier.

    Returns
    -------
    dict
        ``rows``, ``ok``, ``failed``, ``failures_by_kind``; over the good
        rows: ``sun_solid_angle_sr`` (``median``, ``robust_sigma`` =
        :data:`~sunshade.image.robust.MAD_TO_SIGMA` × MAD, ``relative_spread``
        = robust_sigma / median, ``iqr``, ``min``, ``max``), ``median_ci95_width_sr``, ``median_sun_fraction``,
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
    om_rows = [(r, finite_number(r.get("sun_solid_angle_sr"))) for r in good]
    om_rows = [(r, v) for r, v in om_rows if v is not None]
    if om_rows:
        om = np.array([v for _, v in om_rows], dtype=np.float64)
        med = float(np.median(om))
        mad = float(np.median(np.abs(om - med)))
        q25, q75 = (float(x) for x in np.percentile(om, [25, 75]))
        out["sun_solid_angle_sr"] = {
            "median": med, "robust_sigma": MAD_TO_SIGMA * mad,
            "relative_spread": MAD_TO_SIGMA * mad / med if med > 0 else None,
            "iqr": [q25, q75], "min": float(om.min()), "max": float(om.max()), "n": int(om.size)}
        widths = [(finite_number(r.get("sun_solid_angle_ci95_hi_sr")), finite_number(r.get("sun_solid_angle_ci95_lo_sr")))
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
        vals = [v for v in (finite_number(r.get(col)) for r in good) if v is not None]
        out[name] = float(np.median(vals)) if vals else None
    errs = [abs(v) for v in (finite_number(r.get("sun_solid_angle_error_percent")) for r in good) if v is not None]
    out["median_abs_error_percent"] = float(np.median(errs)) if errs else None
    times = [t for t in (_parse_time(r.get("time")) for r in good) if t is not None]
    try:
        out["time_first"] = min(times).isoformat() if times else None
        out["time_last"] = max(times).isoformat() if times else None
    except TypeError:  # aware and naive times cannot be ordered together
        out["time_first"] = out["time_last"] = None
    return out
