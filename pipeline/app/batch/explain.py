"""``sunshade batch --explain``: how each input would be read, without reading any pixels.

Kept apart from :mod:`sunshade.app.batch.run`, whose scheduling parent imports
no numpy: the reader choice (:mod:`sunshade.app.partial`) reads DNG headers
with tifffile and numpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from sunshade.app.batch.tasks import plan_tasks
from sunshade.app.config import Settings
from sunshade.app.partial import choose_readers

__all__ = [
    "EXPLAIN_LINES",
    "explain_batch",
]


#: Inputs :func:`explain_batch` lists one by one before it summarises the rest.
EXPLAIN_LINES = 40


def explain_batch(inputs: Iterable[str], *, settings: Settings | None = None, recursive: bool = True,
                  allow_no_sun: bool = False) -> str:
    """How ``sunshade batch`` would read each input, without reading any pixels.

    A fixed-ROI time-lapse of DNGs is read in part (only the strips or tiles
    under the ROIs, :mod:`sunshade.app.partial`); each line says what that
    costs, e.g. ``reads 2 of 96 tiles (1.3 MB of 48 MB)``, or why LibRaw
    decodes the whole frame instead.

    Parameters
    ----------
    inputs, settings, recursive, allow_no_sun
        As :func:`sunshade.app.batch.run.run_batch`.

    Returns
    -------
    str
        The plan, one line per input (the first :data:`EXPLAIN_LINES`) and a summary.
    """
    tasks, duplicates = plan_tasks(inputs, settings=settings, recursive=recursive, allow_no_sun=allow_no_sun)
    lines = [f"batch plan: {len(tasks)} input(s)" + (f", {duplicates} duplicate(s) dropped" if duplicates else "")]
    n_partial = n_files = 0
    nbytes = total = 0
    for t in tasks:
        if t.plan_error is not None:
            if len(lines) <= EXPLAIN_LINES:
                lines.append(f"  skip  {Path(t.input).name}: not run ({t.plan_error[1]})")
            continue
        for path, c in choose_readers(t.settings, t.input, t.shadow_input).items():
            n_files += 1
            n_partial += c.partial
            if c.touched is not None:
                nbytes, total = nbytes + c.touched.nbytes, total + c.touched.total_bytes
            if len(lines) <= EXPLAIN_LINES:
                lines.append(f"  {'part' if c.partial else 'full'}  {Path(path).name}: {c.reason}")
    if len(lines) > EXPLAIN_LINES:
        lines.append(f"  ... ({n_files} files in all)")
    summary = f"read in part: {n_partial} of {n_files} file(s)"
    if total:
        summary += f", {nbytes / 1e6:.1f} MB of their {total / 1e6:.0f} MB"
    lines.append(summary + f"; LibRaw full decode: {n_files - n_partial}")
    return "\n".join(lines)
