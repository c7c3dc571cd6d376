"""``sunshade batch`` and ``sunshade summarize``: many photos in, one table out.

A run turns folders, globs and manifest CSVs into a list of :class:`Task`
(a lit/shadow pair or one image, with its own :class:`~pipeline.config.Settings`),
solves them in worker processes (or on a Dask cluster) and appends one row per
input to a JSON-lines or CSV file as each finishes.  What it promises:

* **nothing lost** — every row is one ``write`` of one line, flushed and
  fsynced before the next input is reported; a bad input becomes an error row
  (message, kind, exit code) and the run goes on; a worker killed by a signal
  (LibRaw segfaulting on a hostile file) costs that input only;
* **resumable** — ``--resume`` skips every input that already has a row,
  keyed by path, size and modification time of its files (and a manifest
  row's own settings), so a killed run continues without redoing or
  duplicating rows;
* **clean stops** — Ctrl-C (or SIGTERM) stops the workers, keeps every row
  already written and exits with 130.

Why a hand-rolled pool rather than :class:`concurrent.futures.ProcessPoolExecutor`:
when one of its workers dies, the executor marks *every* pending future broken
and cannot say which input killed it.  Here each worker runs one input at a
time over its own pipe, so the parent knows exactly which input was running
when a worker died (or overran ``--timeout``), writes that input's error row
and starts a replacement worker; the other inputs are unaffected and nothing is
run twice.  Workers start with the ``forkserver`` method (``spawn`` where it is
unavailable): LibRaw's OpenMP runtime can deadlock in a child forked from a
process that has already used it.  Files are opened by the workers; only paths
and settings cross the pipe, and only a small dict comes back.

On Dask each task runs the solve in a helper process of the worker thread
(:func:`run_task_isolated`), for the same reason: a crash costs one input, not
a Dask worker and every task it held.

Folder and glob inputs are paired by name (see :func:`pair_files`):
``NAME_lit.EXT`` with ``NAME_shadow.EXT`` (``-``, ``.`` or a space also
separate), and ``lit.EXT`` with ``shadow.EXT`` in one folder (the layout of
``sunshade synth``); a ``NAME_truth.json`` / ``truth.json`` beside a pair is its
ground truth.  Any other image is a single frame for automatic regions, except
``*_mask.png`` (region masks that sunshade writes) and hidden files.

Test hooks (environment variables read by the workers, for the test suite):
``SUNSHADE_BATCH_TEST_CRASH=TEXT`` makes a worker kill itself with SIGSEGV
before decoding an input whose lit file path contains TEXT, standing in for
a decoder crash; ``SUNSHADE_BATCH_TEST_DELAY=SECONDS`` sleeps that long in
every input, so a test can kill a run part-way through.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import glob
import io
import json
import math
import os
import re
import signal
import sys
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Iterable, Iterator

from pipeline.config import Settings, validate_mapping
from pipeline.errors import (EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, EXIT_PHYSICS, EXIT_USAGE,
                             EXIT_ROWS_FAILED, ConfigError, SunshadeError, UnreadableFileError,
                             UsageError)

__all__ = [
    "FORMATS",
    "CSV_COLUMNS",
    "CRASH_HOOK_ENV",
    "DELAY_HOOK_ENV",
    "Task",
    "BatchSummary",
    "pair_files",
    "plan_tasks",
    "read_manifest",
    "file_key",
    "key_string",
    "run_task",
    "run_task_isolated",
    "capture_time",
    "run_batch",
    "read_rows",
    "flatten_row",
    "output_format",
    "add_parser",
    "run",
    "run_summarize",
]

#: Output formats, chosen by ``--format`` or the output's extension.
FORMATS = ("jsonl", "csv")
CRASH_HOOK_ENV = "SUNSHADE_BATCH_TEST_CRASH"
DELAY_HOOK_ENV = "SUNSHADE_BATCH_TEST_DELAY"

#: Columns of the CSV output, in order; a JSON-lines row holds the full solve
#: object instead, and :func:`flatten_row` maps it onto these.
CSV_COLUMNS = (
    "input", "shadow_input", "ok", "time",
    "sun_solid_angle_sr", "sun_solid_angle_ci95_lo_sr", "sun_solid_angle_ci95_hi_sr",
    "sun_fraction", "ratio_lit_shadow", "ratio_lit_shadow_ci95_lo", "ratio_lit_shadow_ci95_hi",
    "sun_angular_diameter_deg", "sun_zenith_deg", "exif_solar_zenith_deg", "sky_view_factor",
    "sun_sky_luminance_ratio", "direct_sun", "sun_resolved",
    "truth_sun_solid_angle_sr", "sun_solid_angle_error_percent",
    "error_kind", "exit_code", "error", "warnings", "elapsed_s", "index", "key",
)
_FLOAT_COLUMNS = frozenset({
    "sun_solid_angle_sr", "sun_solid_angle_ci95_lo_sr", "sun_solid_angle_ci95_hi_sr", "sun_fraction",
    "ratio_lit_shadow", "ratio_lit_shadow_ci95_lo", "ratio_lit_shadow_ci95_hi", "sun_angular_diameter_deg",
    "sun_zenith_deg", "exif_solar_zenith_deg", "sky_view_factor", "sun_sky_luminance_ratio",
    "truth_sun_solid_angle_sr", "sun_solid_angle_error_percent", "elapsed_s"})
_BOOL_COLUMNS = frozenset({"ok", "direct_sun", "sun_resolved"})
_INT_COLUMNS = frozenset({"exit_code", "index"})

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_GLOB_CHARS = re.compile(r"[*?\[]")
_ROLE = re.compile(r"^(?:(?P<base>.+?)(?P<sep>[_\-. ]))?(?P<role>lit|shadow)$", re.IGNORECASE)
_MANIFEST_SPECIAL = ("lit", "shadow", "truth", "label")
_MASK_NAME = re.compile(r"_mask\.png$", re.IGNORECASE)


# --------------------------------------------------------------------------- tasks


@dataclass(frozen=True)
class Task:
    """One unit of work: a pair or a single image, with its own settings.

    Attributes
    ----------
    index
        Position in the plan (0-based).
    input
        The lit image (or the single image) as the user named it.
    shadow_input
        The shadow image, or None for a single image.
    settings
        Settings for this input (flags, then the manifest row's columns).
    key
        Identity for ``--resume``: path, size [bytes] and modification time
        [ns] of each file, plus a manifest row's own settings.
    truth
        A ground-truth JSON file to compare with, or None.
    label
        Free text from a manifest's ``label`` column.
    allow_no_sun
        Keep a result without direct sun (k·V <= 1) as a good row.
    plan_error
        ``(kind, message)`` of a problem found while planning (an unpaired
        ``_lit`` file): the task is not run, its error row is written.
    """

    index: int
    input: str
    shadow_input: str | None
    settings: Settings
    key: dict
    truth: str | None = None
    label: str | None = None
    allow_no_sun: bool = False
    plan_error: tuple[str, str] | None = None


def file_key(path) -> dict:
    """``{"path", "size", "mtime_ns"}`` of a file; size and time None if it is missing."""
    p = Path(path)
    try:
        st = p.stat()
        size, mtime = int(st.st_size), int(st.st_mtime_ns)
    except OSError:
        size = mtime = None
    return {"path": os.path.abspath(p), "size": size, "mtime_ns": mtime}


def key_string(key: dict) -> str:
    """A canonical string of a task key, for set membership."""
    return json.dumps(key, sort_keys=True, separators=(",", ":"))


def _image_extensions() -> frozenset[str]:
    from pipeline.decode import DISPLAY_EXTENSIONS, LINEAR_EXTENSIONS, RAW_EXTENSIONS

    return RAW_EXTENSIONS | LINEAR_EXTENSIONS | DISPLAY_EXTENSIONS


def pair_files(paths: Iterable[Path]) -> list[tuple[Path, Path | None, Path | None, str | None]]:
    """Group image files into lit/shadow pairs and single frames by name.

    Two files in one folder with the same extension pair up when their stems
    are ``NAME<sep>lit`` and ``NAME<sep>shadow`` (``<sep>`` one of ``_ - .``
    or a space, case-insensitive), or exactly ``lit`` and ``shadow``.  When the
    extensions differ, a ``lit`` file pairs with the one ``shadow`` file of the
    same name if there is exactly one.  A pair's ground truth is
    ``NAME<sep>truth.json`` (``truth.json`` for the bare names) when it exists;
    a single frame's is ``STEM_truth.json``, or ``truth.json`` when it is the
    only image in its folder.

    Parameters
    ----------
    paths
        Image files, in the order to process them.

    Returns
    -------
    list of (lit, shadow, truth, problem)
        ``shadow`` None for a single frame; ``problem`` a message for a
        ``lit``/``shadow`` file without its partner (then ``shadow`` is None).
    """
    # A file found twice (a folder and a glob over it) must not look like a partnerless extra.
    unique: dict[str, Path] = {}
    for p in paths:
        unique.setdefault(os.path.abspath(p), Path(p))
    paths = list(unique.values())
    position = {p: i for i, p in enumerate(paths)}
    per_folder: dict[str, int] = {}
    for p in paths:
        per_folder[str(p.parent)] = per_folder.get(str(p.parent), 0) + 1
    groups: dict[tuple, dict[str, list[Path]]] = {}
    prefixes: dict[tuple, str] = {}
    out: list[tuple[int, tuple]] = []
    for i, p in enumerate(paths):
        m = _ROLE.match(p.stem)
        if not m:
            truth = p.parent / f"{p.stem}_truth.json"
            if not truth.is_file() and per_folder[str(p.parent)] == 1:
                truth = p.parent / "truth.json"  # the layout of 'sunshade synth --single'
            out.append((i, (p, None, truth if truth.is_file() else None, None)))
            continue
        base = m.group("base") or ""
        gkey = (str(p.parent), base.lower())
        if gkey not in groups:
            groups[gkey] = {"lit": [], "shadow": []}
            prefixes[gkey] = base + (m.group("sep") or "")
        groups[gkey][m.group("role").lower()].append(p)
    for gkey, roles in groups.items():
        lits, shadows = roles["lit"], list(roles["shadow"])
        prefix = prefixes[gkey]
        for lit in lits:
            same = [s for s in shadows if s.suffix.lower() == lit.suffix.lower()]
            match = same[0] if len(same) == 1 else (shadows[0] if len(shadows) == 1 and not same else None)
            if match is None:
                want = f"{prefix}shadow{lit.suffix}"
                problem = (f"no matching shadow file: '{lit.name}' needs '{want}' in the same folder; "
                           "add it, or rename the file to process it as a single frame")
                out.append((position.get(lit, 0), (lit, None, None, problem)))
                continue
            shadows.remove(match)
            truth = lit.parent / f"{prefix}truth.json"
            out.append((position.get(lit, 0), (lit, match, truth if truth.is_file() else None, None)))
        for sh in shadows:
            problem = (f"no matching lit file: '{sh.name}' needs '{prefix}lit{sh.suffix}' in the same "
                       "folder; add it, or rename the file to process it as a single frame")
            out.append((position.get(sh, 0), (sh, None, None, problem)))
    out.sort(key=lambda t: t[0])
    return [t for _, t in out]


def _scan_folder(folder: Path, *, recursive: bool, exts: frozenset[str]) -> list[Path]:
    found = []
    for root, dirs, files in os.walk(folder):
        # Hidden folders hold caches and editors' droppings, not photographs.
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")) if recursive else []
        for name in sorted(files):
            if name.startswith(".") or Path(name).suffix.lower() not in exts:
                continue
            if _MASK_NAME.search(name):
                continue  # region masks written by sunshade itself, not photographs
            found.append(Path(root) / name)
    return found


def _cell_value(name: str, text: str, *, where: str):
    """A manifest cell (always text) as the type its Settings field needs."""
    typ = str({f.name: f.type for f in fields(Settings)}[name])
    if name.endswith("_roi") or ("str" in typ and "float" not in typ):
        return text
    if typ.startswith("bool"):
        flag = text.strip().lower()
        if flag in ("true", "yes", "1", "on"):
            return True
        if flag in ("false", "no", "0", "off"):
            return False
        raise ConfigError(f"column '{name}' must be true or false, got {text!r}", path=where)
    try:
        if "int" in typ and "float" not in typ:
            return int(text)
        return float(text)
    except ValueError:
        what = "an integer" if "int" in typ and "float" not in typ else "a number"
        raise ConfigError(f"column '{name}' must be {what}, got {text!r}", path=where) from None


def read_manifest(path, *, base: Settings) -> list[dict]:
    """Read a manifest CSV: one input per row, with its own settings.

    Columns: ``lit`` (required), ``shadow`` (empty for a single image),
    ``truth`` (a ``truth.json``), ``label`` (free text), and any field of
    :class:`~pipeline.config.Settings` (``lit_roi``, ``shadow_roi`` as
    ``"X,Y,W,H"``, ``sun_zenith``, ``sky_view_factor`` ...; hyphens or
    underscores).  Relative paths are relative to the manifest's folder.
    An empty cell takes the value of the flags.

    Parameters
    ----------
    path
        The CSV file.
    base
        Settings from the config file and flags; a row's columns win.

    Returns
    -------
    list of dict
        ``{"lit", "shadow", "truth", "label", "settings", "overrides", "row"}``.

    Raises
    ------
    ConfigError
        Unknown column, missing ``lit`` or a bad value, naming the row.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise UsageError(f"cannot read the manifest ({exc.strerror or exc})", path=p) from None
    except UnicodeDecodeError:
        raise UsageError("the manifest is not UTF-8 text; save it as CSV (UTF-8)", path=p) from None
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise ConfigError("the manifest is empty; it needs a header row with a 'lit' column", path=p) from None
    except csv.Error as exc:
        raise ConfigError(f"not valid CSV ({exc})", path=p) from None
    columns = [h.strip().lower().replace("-", "_") for h in header]
    if "lit" not in columns:
        raise ConfigError(f"the manifest has no 'lit' column (header: {', '.join(header)}); the columns "
                          "are lit,shadow[,lit_roi,shadow_roi,sun_zenith,...]", path=p)
    setting_cols = [c for c in columns if c not in _MANIFEST_SPECIAL and c]
    # Unknown columns are refused up front, with the closest valid name, through the config machinery.
    known = {f.name for f in fields(Settings)}
    for c in setting_cols:
        if c not in known:
            try:
                validate_mapping({c: None}, source=str(p))
            except ConfigError as exc:
                raise ConfigError(f"column {exc.message.removeprefix('unknown key ')} (special columns: "
                                  f"{', '.join(_MANIFEST_SPECIAL)})", path=p) from None
    rows = []
    folder = p.parent
    try:
        for lineno, cells in enumerate(reader, start=2):
            if not any(c.strip() for c in cells):
                continue
            where = f"{p} row {lineno}"
            if len(cells) > len(columns):
                raise ConfigError(f"{len(cells)} cells but {len(columns)} columns; quote values that "
                                  "contain commas (\"X,Y,W,H\")", path=where)
            row = {c: v.strip() for c, v in zip(columns, cells)}
            if not row.get("lit"):
                raise ConfigError("empty 'lit' cell; every row names its lit (or single) image", path=where)
            values = {c: _cell_value(c, row[c], where=where) for c in setting_cols if row.get(c)}
            overrides = validate_mapping(values, source=where)
            row_settings = dataclasses.replace(base, **overrides)
            if hasattr(base, "provenance"):
                # A row's own value counts as given on the command line: it wins
                # over what the photo's metadata would imply (e.g. the zenith from EXIF).
                prov = dict(base.provenance)
                prov.update({k: "flag" for k in overrides})
                row_settings = dataclasses.replace(row_settings, provenance=tuple(sorted(prov.items())))
            rows.append({
                "lit": str(folder / row["lit"]) if not os.path.isabs(row["lit"]) else row["lit"],
                "shadow": (str(folder / row["shadow"]) if not os.path.isabs(row["shadow"]) else row["shadow"])
                if row.get("shadow") else None,
                "truth": (str(folder / row["truth"]) if not os.path.isabs(row["truth"]) else row["truth"])
                if row.get("truth") else None,
                "label": row.get("label") or None,
                "settings": row_settings,
                "overrides": {k: list(v) if isinstance(v, tuple) else v for k, v in overrides.items()},
                "row": lineno,
            })
    except csv.Error as exc:
        raise ConfigError(f"not valid CSV ({exc})", path=p) from None
    return rows


def plan_tasks(inputs: Iterable[str], *, settings: Settings | None = None, recursive: bool = True,
               allow_no_sun: bool = False) -> tuple[list[Task], int]:
    """Expand folders, globs, image files and manifests into tasks.

    Parameters
    ----------
    inputs
        Folders (scanned, recursively unless ``recursive`` is False), glob
        patterns, image files, or manifest ``.csv`` files.
    settings
        Settings for every input (defaults if None); manifest columns win.
    recursive
        Descend into sub-folders of folder inputs.
    allow_no_sun
        See :attr:`Task.allow_no_sun`.

    Returns
    -------
    (tasks, duplicates)
        The tasks in order, and how many inputs were dropped because an
        earlier input had the same key (a file named twice).

    Raises
    ------
    UsageError
        An input that does not exist, a glob that matches nothing, a folder
        without images, or a bad manifest.
    """
    base = settings or Settings()
    exts = _image_extensions()
    items: list[dict] = []
    loose: list[Path] = []  # files from folders, globs and the command line, paired together

    def flush():
        for lit, shadow, truth, problem in pair_files(loose):
            items.append({"lit": str(lit), "shadow": str(shadow) if shadow else None,
                          "truth": str(truth) if truth else None, "settings": base, "overrides": None,
                          "label": None, "problem": problem})
        loose.clear()

    for raw in inputs:
        text = str(raw)
        p = Path(text)
        if p.is_file() and p.suffix.lower() == ".csv":
            flush()
            items.extend(dict(r, problem=None) for r in read_manifest(p, base=base))
        elif p.is_dir():
            found = _scan_folder(p, recursive=recursive, exts=exts)
            if not found:
                raise UsageError(f"no image files in the folder (looked for {', '.join(sorted(exts))})"
                                 + ("" if recursive else " without descending into sub-folders"), path=p)
            loose.extend(found)
        elif p.exists():
            loose.append(p)
        elif _GLOB_CHARS.search(text):
            found = sorted(Path(m) for m in glob.glob(text, recursive=True)
                           if Path(m).is_file() and Path(m).suffix.lower() in exts)
            if not found:
                raise UsageError(f"the pattern '{text}' matches no image files")
            loose.extend(found)
        else:
            raise UsageError("no such file, folder or manifest; check the path", path=text)
    flush()
    tasks: list[Task] = []
    seen: set[str] = set()
    duplicates = 0
    for it in items:
        key = {"lit": file_key(it["lit"]), "shadow": file_key(it["shadow"]) if it["shadow"] else None}
        if it["overrides"]:
            key["overrides"] = it["overrides"]
        ks = key_string(key)
        if ks in seen:
            duplicates += 1
            continue
        seen.add(ks)
        tasks.append(Task(index=len(tasks), input=it["lit"], shadow_input=it["shadow"],
                          settings=it["settings"], key=key, truth=it["truth"], label=it["label"],
                          allow_no_sun=allow_no_sun,
                          plan_error=("usage", it["problem"]) if it["problem"] else None))
    return tasks, duplicates


# --------------------------------------------------------------------------- one input


def _exif_time(date: str | None, offset: str | None) -> str | None:
    if not date:
        return None
    m = re.match(r"^\s*(\d{4})[:\-](\d{2})[:\-](\d{2})[ T](\d{2}):(\d{2}):(\d{2})", str(date))
    if not m or m.group(1) == "0000":
        return None
    iso = "{}-{}-{}T{}:{}:{}".format(*m.groups())
    if offset and re.match(r"^[+-]\d{2}:\d{2}$", str(offset).strip()):
        iso += str(offset).strip()
    return iso


def capture_time(path) -> dict:
    """Capture time and place of an image from its metadata, for the time series.

    Parameters
    ----------
    path
        An image file.

    Returns
    -------
    dict
        ``time`` (ISO 8601, with the UTC offset where the file records one,
        or None) and, where the file has GPS, ``latitude_deg`` and
        ``longitude_deg`` [°, north/east positive] and ``altitude_m`` [m].
    """
    ext = Path(path).suffix.lower()
    date = offset = None
    out: dict[str, Any] = {}
    if ext in (".exr", ".hdr", ".pic", ".pfm"):
        with contextlib.suppress(Exception):
            import OpenImageIO as oiio

            inp = oiio.ImageInput.open(str(path))
            if inp:
                spec = inp.spec()
                date = spec.getattribute("Exif:DateTimeOriginal") or spec.getattribute("DateTime")
                offset = spec.getattribute("Exif:OffsetTimeOriginal")
                inp.close()
    else:
        from pipeline.decode import read_metadata

        tags = read_metadata(path)

        def text(key):
            v = tags.get(key)
            if v is None:
                return None
            if isinstance(v, list):
                v = "".join(chr(x) if isinstance(x, int) else str(x) for x in v)
            return str(v).strip().strip("\x00") or None

        date = text("EXIF DateTimeOriginal") or text("Image DateTimeOriginal") or text("Image DateTime")
        offset = text("EXIF OffsetTimeOriginal") or text("EXIF OffsetTime")

        def deg(key, ref_key, negative):
            v = tags.get(key)
            try:
                d, m_, s = (float(x) for x in v[:3])
            except (TypeError, ValueError, ZeroDivisionError, IndexError):
                return None
            ref = text(ref_key) or ""
            val = d + m_ / 60 + s / 3600
            return -val if ref.upper().startswith(negative) else val

        lat = deg("GPS GPSLatitude", "GPS GPSLatitudeRef", "S")
        lon = deg("GPS GPSLongitude", "GPS GPSLongitudeRef", "W")
        if lat is not None and lon is not None and math.isfinite(lat) and math.isfinite(lon):
            out["latitude_deg"], out["longitude_deg"] = lat, lon
            with contextlib.suppress(TypeError, ValueError, ZeroDivisionError, IndexError):
                out["altitude_m"] = float(tags.get("GPS GPSAltitude")[0])
    out["time"] = _exif_time(date, offset)
    return out


def _solar_zenith_deg(when: str | None, place: dict) -> float | None:
    """Solar zenith [°] at a capture time and GPS position, if pvlib is installed.

    Only times with a UTC offset are used: a bare local time could be off by
    hours, and a wrong zenith is worse than none.
    """
    if not when or "latitude_deg" not in place or not re.search(r"[+-]\d{2}:\d{2}$", when):
        return None
    from pipeline import solar
    from pipeline.errors import SunshadeError

    try:
        pos = solar.solar_position(solar.parse_time(when, what="EXIF"), place["latitude_deg"],
                                   place["longitude_deg"], place.get("altitude_m", 0.0))
    except SunshadeError:  # pvlib not installed, or an unreadable time: no zenith column
        return None
    return pos["apparent_zenith_deg"]


def _error_row(task: Task, kind: str, message: str, exit_code: int, **extra) -> dict:
    row = {"input": task.input, "shadow_input": task.shadow_input, "ok": False, "error": message,
           "error_kind": kind, "exit_code": int(exit_code)}
    if task.label is not None:
        row["label"] = task.label
    row.update(extra)
    row["index"] = task.index
    row["key"] = task.key
    return row


def run_task(task: Task) -> dict:
    """Solve one input and return its row; never raises for a bad input.

    Parameters
    ----------
    task
        A :class:`Task` from :func:`plan_tasks`.

    Returns
    -------
    dict
        A good row (``ok`` true, the ``solve --json`` object plus ``input``,
        ``shadow_input``, ``time``, ``index``, ``key``, ``elapsed_s``) or an
        error row (``ok`` false, ``error``, ``error_kind``, ``exit_code``).
    """
    t0 = time.perf_counter()
    if task.plan_error is not None:
        kind, message = task.plan_error
        return _error_row(task, kind, f"{task.input}: {message}", EXIT_USAGE, elapsed_s=0.0)
    hook = os.environ.get(CRASH_HOOK_ENV)
    if hook and hook in task.input:
        os.kill(os.getpid(), signal.SIGSEGV)
    delay = os.environ.get(DELAY_HOOK_ENV)
    if delay:
        time.sleep(float(delay))
    try:
        from pipeline.report import solution_to_dict
        from pipeline.solve import solve

        truth = None
        if task.truth:
            with contextlib.suppress(OSError, ValueError):
                truth = json.loads(Path(task.truth).read_text(encoding="utf-8"))
        # Absolute paths from the key: a Dask worker's working directory is not the client's.
        lit_path = task.key["lit"]["path"]
        shadow_path = task.key["shadow"]["path"] if task.shadow_input else None
        # One core per worker: --jobs N is the parallelism, not N x the decode threads
        # or N x the threads of the frame passes.
        from pipeline.concurrency import limit_threads

        before = limit_threads(1)
        try:
            sol = solve(lit_path, shadow_path, task.settings, truth=truth, parallel_decode=False)
        finally:
            limit_threads(before)
        result = solution_to_dict(sol)
        if not result.get("direct_sun", True) and not task.allow_no_sun:
            k = result.get("ratio_lit_shadow")
            return _error_row(
                task, "physics",
                f"{task.input}: no direct sun (k = {k:.4g}): the shadow is not darker than the sky alone "
                "explains, so there is no shadow to measure (cloud over the sun, or the regions are not "
                "sun and shade); --allow-no-sun keeps such rows", EXIT_PHYSICS,
                ratio_lit_shadow=k, elapsed_s=time.perf_counter() - t0)
    except SunshadeError as exc:
        return _error_row(task, exc.kind, _one_line(str(exc)), exc.exit_code,
                          elapsed_s=time.perf_counter() - t0)
    except MemoryError:
        return _error_row(task, "internal", f"{task.input}: out of memory; lower --jobs or "
                          "--max-megapixels", EXIT_INTERNAL, elapsed_s=time.perf_counter() - t0)
    except Exception as exc:  # a bug must cost one row, not the run
        return _error_row(task, "internal", f"{task.input}: internal error: {type(exc).__name__}: "
                          f"{_one_line(str(exc))} (please report it)", EXIT_INTERNAL,
                          elapsed_s=time.perf_counter() - t0)
    meta: dict = {}
    with contextlib.suppress(Exception):  # the time is for the plot; a solved input stays solved
        meta = capture_time(lit_path)
    row: dict[str, Any] = {"input": task.input, "shadow_input": task.shadow_input, "ok": True,
                           "time": meta.get("time")}
    if task.label is not None:
        row["label"] = task.label
    if "latitude_deg" in meta:
        row["gps"] = {k: meta[k] for k in ("latitude_deg", "longitude_deg", "altitude_m") if k in meta}
    pos = result.get("sun_position") if isinstance(result.get("sun_position"), dict) else {}
    if pos.get("source") == "exif" and pos.get("zenith_deg") is not None:
        row["exif_solar_zenith_deg"] = pos["zenith_deg"]  # solve already placed the sun from EXIF
    else:
        with contextlib.suppress(Exception):  # the zenith is a bonus for the plot, never a failure
            row["exif_solar_zenith_deg"] = _solar_zenith_deg(meta.get("time"), meta)
    if row["time"] is None and pos.get("time"):
        row["time"] = pos["time"]
    row.update(result)
    row["index"] = task.index
    row["key"] = task.key
    row["elapsed_s"] = time.perf_counter() - t0
    return _json_safe(row)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _json_safe(value):
    """Plain JSON types only (numpy scalars and arrays, tuples, paths), NaN and inf as None.

    Done in the worker, so that a result the parent cannot serialise can never
    stop the run while it writes.
    """
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [_json_safe(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):  # numpy scalar or array
        return _json_safe(value.tolist())
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


# --------------------------------------------------------------------------- output


def output_format(path, fmt: str | None = None) -> str:
    """``"jsonl"`` or ``"csv"``: ``fmt`` if given, else from the extension.

    Raises
    ------
    UsageError
        Neither says which.
    """
    if fmt:
        if fmt not in FORMATS:
            raise UsageError(f"--format must be one of {', '.join(FORMATS)}, got {fmt!r}")
        return fmt
    ext = Path(path).suffix.lower()
    if ext in (".jsonl", ".ndjson", ".json"):
        return "jsonl"
    if ext == ".csv":
        return "csv"
    raise UsageError(f"cannot tell the format of '{path}' from its extension; name it .jsonl or .csv, "
                     "or give --format jsonl|csv")


def flatten_row(row: dict) -> dict:
    """A row (JSON-lines or CSV) as the flat :data:`CSV_COLUMNS` dict."""
    if not isinstance(row.get("key"), dict):  # already flat (read from CSV)
        return {c: row.get(c) for c in CSV_COLUMNS}
    out = {c: row.get(c) for c in CSV_COLUMNS}
    for name, lo, hi in (("sun_solid_angle_ci95_sr", "sun_solid_angle_ci95_lo_sr", "sun_solid_angle_ci95_hi_sr"),
                         ("ratio_lit_shadow_ci95", "ratio_lit_shadow_ci95_lo", "ratio_lit_shadow_ci95_hi")):
        ci = row.get(name)
        if isinstance(ci, (list, tuple)) and len(ci) == 2:
            out[lo], out[hi] = ci
    truth = row.get("truth") or {}
    out["truth_sun_solid_angle_sr"] = truth.get("sun_solid_angle_sr")
    out["sun_solid_angle_error_percent"] = truth.get("sun_solid_angle_error_percent")
    w = row.get("warnings")
    out["warnings"] = " | ".join(_one_line(x) for x in w) if isinstance(w, list) else w
    if out["error"] is not None:
        out["error"] = _one_line(out["error"])
    out["key"] = key_string(row["key"]) if isinstance(row.get("key"), dict) else row.get("key")
    return out


def _csv_line(row: dict) -> str:
    flat = flatten_row(row)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        "" if flat[c] is None else ("true" if flat[c] is True else "false" if flat[c] is False else flat[c])
        for c in CSV_COLUMNS)
    return buf.getvalue()


def _csv_typed(rec: dict) -> dict:
    out: dict[str, Any] = {}
    for c in CSV_COLUMNS:
        v = rec.get(c)
        if v is None or v == "":
            out[c] = None
        elif c in _BOOL_COLUMNS:
            out[c] = v.strip().lower() == "true"
        elif c in _INT_COLUMNS:
            try:
                out[c] = int(v)
            except ValueError:
                out[c] = None
        elif c in _FLOAT_COLUMNS:
            try:
                out[c] = float(v)
            except ValueError:
                out[c] = None
        else:
            out[c] = v
    return out


def read_rows(path, fmt: str | None = None, *, damaged: list | None = None) -> list[dict]:
    """Read a batch output file.

    Parameters
    ----------
    path
        ``.jsonl`` or ``.csv`` written by ``sunshade batch``.
    fmt
        Force the format.
    damaged
        If a list, the line numbers of unparseable lines are appended to it
        (a run killed mid-write can leave a partial last line).

    Returns
    -------
    list of dict
        Rows in file order: full rows from JSON lines, typed
        :data:`CSV_COLUMNS` dicts from CSV (``key`` as its string).

    Raises
    ------
    UnreadableFileError
        Missing or unreadable file, or a CSV with another header.
    """
    p = Path(path)
    fmt = output_format(p, fmt)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UnreadableFileError("results file not found; check the path", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UnreadableFileError(f"cannot read the results ({exc})", path=p) from None
    rows = []
    if fmt == "jsonl":
        for n, line in enumerate(text.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except ValueError:
                obj = None
            if isinstance(obj, dict) and "input" in obj:
                rows.append(obj)
            elif damaged is not None:
                damaged.append(n)
        return rows
    if not text.strip():
        return rows
    reader = csv.DictReader(io.StringIO(text))
    if tuple(reader.fieldnames or ()) != CSV_COLUMNS:
        raise UnreadableFileError("not a sunshade batch CSV (its header differs); give a file written by "
                                  "'sunshade batch'", path=p)
    for n, rec in enumerate(reader, start=2):
        try:
            # A torn row can end inside the quoted key: only a whole key counts.
            whole = None not in rec and isinstance(json.loads(rec.get("key") or ""), dict)
        except ValueError:
            whole = False
        if not whole:
            if damaged is not None:
                damaged.append(n)
            continue
        rows.append(_csv_typed(rec))
    return rows


class _Output:
    """The results file, open for appending, locked against a second writer."""

    def __init__(self, path: Path, fmt: str, *, resume: bool, overwrite: bool):
        self.path, self.fmt = path, fmt
        existed = path.exists() and path.stat().st_size > 0
        if existed and not (resume or overwrite):
            raise UsageError(f"{path} already exists; add --resume to continue it, or --overwrite to "
                             "start it again")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        except OSError as exc:
            raise UsageError(f"cannot write {path} ({exc.strerror or exc}); check the folder exists and is "
                             "writable") from None
        try:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except ImportError:  # pragma: no cover - not POSIX: no advisory locks
            pass
        except OSError:
            os.close(self.fd)
            raise UsageError(f"{path} is being written by another 'sunshade batch'; wait for it or "
                             "choose another --out") from None
        self.rows: list[dict] = []
        self.damaged: list[int] = []
        try:
            if overwrite and not resume:
                os.ftruncate(self.fd, 0)
            elif existed:
                self._repair_tail()
                self.rows = read_rows(path, fmt, damaged=self.damaged)
            if fmt == "csv" and os.fstat(self.fd).st_size == 0:
                self._write(",".join(CSV_COLUMNS) + "\n")
        except BaseException:
            os.close(self.fd)
            raise

    def _repair_tail(self):
        """Cut a partial last line (a run killed mid-write) so the next row starts clean."""
        size = os.fstat(self.fd).st_size
        if size == 0:
            return
        chunk = min(size, 1 << 20)
        data = os.pread(self.fd, chunk, size - chunk)
        if data.endswith(b"\n"):
            return
        cut = data.rfind(b"\n")
        new_size = size - chunk + cut + 1 if cut >= 0 else (0 if chunk == size else size)
        os.ftruncate(self.fd, new_size)
        self.damaged.append(-1)

    def _write(self, text: str) -> None:
        data = text.encode("utf-8")
        # One write per row on an O_APPEND descriptor: a reader (or a killed
        # run) sees whole rows; fsync so that a power cut loses none either.
        while data:
            n = os.write(self.fd, data)
            data = data[n:]
        os.fsync(self.fd)

    def append(self, row: dict) -> None:
        row = _json_safe(row)
        if self.fmt == "jsonl":
            self._write(json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n")
        else:
            self._write(_csv_line(row))

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


# --------------------------------------------------------------------------- executors


def _worker_main(conn) -> None:
    """A pool worker: run the tasks the parent sends, one at a time, until told to stop."""
    # Ctrl-C reaches the whole process group; the parent decides how to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for var in _THREAD_VARS:
        # N workers on N cores: BLAS/OpenMP threads inside each would oversubscribe them.
        os.environ.setdefault(var, "1")
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone
        if task is None:
            return
        row = run_task(task)
        try:
            conn.send(row)
        except (OSError, ValueError):
            return


def _signal_name(code: int | None) -> str:
    if code is None:
        return "unknown cause"
    if code < 0:
        try:
            return f"signal {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit status {code}"


class _ProcessPool:
    """Persistent worker processes, one task each at a time, replaced when they die."""

    def __init__(self, jobs: int, *, start_method: str | None = None, timeout: float | None = None):
        import multiprocessing as mp

        methods = mp.get_all_start_methods()
        method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
        if method not in methods or method == "fork":
            raise UsageError(f"--start-method must be one of "
                             f"{', '.join(m for m in methods if m != 'fork')}, got {method!r}")
        self.ctx = mp.get_context(method)
        if method == "forkserver":
            # The server imports only this light module; numpy, rawpy and their
            # thread pools load in each child after the fork.
            self.ctx.set_forkserver_preload(["pipeline.batch"])
        self.jobs, self.timeout = max(1, int(jobs)), timeout
        self.workers: list[dict] = []

    def _start(self) -> dict:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_main, args=(child,), daemon=True, name="sunshade-batch")
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "task": None, "since": 0.0}

    def _retire(self, w: dict) -> None:
        with contextlib.suppress(OSError):
            w["conn"].close()
        if w["proc"].is_alive():
            w["proc"].kill()
        w["proc"].join(5)

    def run(self, tasks: list[Task]) -> Iterator[tuple[Task, dict]]:
        from collections import deque
        from multiprocessing.connection import wait

        pending = deque(tasks)
        self.workers = [self._start() for _ in range(min(self.jobs, len(tasks)))]
        try:
            while pending or any(w["task"] is not None for w in self.workers):
                for i, w in enumerate(self.workers):
                    if w["task"] is None and pending:
                        task = pending.popleft()
                        for attempt in range(2):
                            try:
                                w["conn"].send(task)
                                break
                            except (OSError, ValueError):
                                # It died idle (killed from outside): replace it, send again.
                                self._retire(w)
                                self.workers[i] = w = self._start()
                        else:
                            raise RuntimeError("cannot start batch worker processes")
                        w["task"], w["since"] = task, time.monotonic()
                busy = [w for w in self.workers if w["task"] is not None]
                ready = set(wait([w["conn"] for w in busy] + [w["proc"].sentinel for w in busy],
                                 timeout=0.5))
                for i, w in enumerate(self.workers):
                    task = w["task"]
                    if task is None:
                        continue
                    row = None
                    if w["conn"] in ready or w["proc"].sentinel in ready:
                        try:
                            if w["conn"].poll():
                                row = w["conn"].recv()
                        except (EOFError, OSError):
                            row = None
                        if row is None:
                            w["proc"].join(1)
                            row = _crash_row(task, w["proc"].exitcode, time.monotonic() - w["since"])
                            self._retire(w)
                            self.workers[i] = w = self._start()
                    elif self.timeout and time.monotonic() - w["since"] > self.timeout:
                        row = _error_row(task, "timeout",
                                         f"{task.input}: gave up after {self.timeout:g} s (--timeout); the "
                                         "file may be damaged in a way that stalls the decoder",
                                         EXIT_INTERNAL, elapsed_s=time.monotonic() - w["since"])
                        self._retire(w)
                        self.workers[i] = w = self._start()
                    if row is not None:
                        w["task"] = None
                        yield task, row
        finally:
            self.close()

    def close(self) -> None:
        for w in self.workers:
            if w["task"] is None and w["proc"].is_alive():
                with contextlib.suppress(OSError, ValueError):
                    w["conn"].send(None)
        deadline = time.monotonic() + 2.0
        for w in self.workers:
            if w["task"] is not None:
                w["proc"].kill()  # an interrupted input is redone by --resume
            w["proc"].join(max(0.0, deadline - time.monotonic()))
            if w["proc"].is_alive():
                w["proc"].kill()
                w["proc"].join(2)
            with contextlib.suppress(OSError):
                w["conn"].close()
        self.workers = []


def _crash_row(task: Task, exitcode: int | None, elapsed: float) -> dict:
    return _error_row(task, "crashed",
                      f"{task.input}: the worker decoding it died ({_signal_name(exitcode)}); the file is "
                      "probably corrupt or hostile to the decoder (LibRaw)", EXIT_INTERNAL, elapsed_s=elapsed)


def _helper_main() -> None:
    """The helper process behind :func:`run_task_isolated`: length-prefixed pickles on stdin/stdout."""
    import pickle
    import struct

    proto = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # anything a library prints goes to stderr, never into the protocol
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    inp = sys.stdin.buffer
    while True:
        head = inp.read(8)
        if len(head) < 8:
            return  # the Dask worker is gone
        task = pickle.loads(inp.read(struct.unpack("<Q", head)[0]))
        data = pickle.dumps(run_task(task))
        proto.write(struct.pack("<Q", len(data)) + data)
        proto.flush()


class _Helper:
    """One long-lived helper process; replaced when an input kills it."""

    def __init__(self):
        self.proc = None

    def run(self, task: Task) -> dict:
        import pickle
        import struct
        import subprocess

        if self.proc is None or self.proc.poll() is not None:
            env = dict(os.environ)
            for var in _THREAD_VARS:
                env.setdefault(var, "1")
            self.proc = subprocess.Popen(
                [sys.executable, "-c", "from pipeline.batch import _helper_main; _helper_main()"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env)
        t0 = time.monotonic()
        data = pickle.dumps(task)
        head = b""
        try:
            self.proc.stdin.write(struct.pack("<Q", len(data)) + data)
            self.proc.stdin.flush()
            head = self.proc.stdout.read(8)
            if len(head) == 8:
                return pickle.loads(self.proc.stdout.read(struct.unpack("<Q", head)[0]))
        except (OSError, EOFError, pickle.UnpicklingError):
            pass
        code = self.proc.wait()
        self.proc = None
        return _crash_row(task, code, time.monotonic() - t0)


_HELPERS = None


def run_task_isolated(task: Task) -> dict:
    """:func:`run_task` in a helper process, so that a decoder crash costs this input only.

    This is what a Dask task runs.  A segfault in LibRaw would otherwise kill
    the Dask worker, and the scheduler would count the death against every
    task that worker held, innocent ones included, until they too fail with
    ``KilledWorker``.  Here the helper dies, the task returns that input's
    ``crashed`` row, and the next task on this thread starts a new helper.
    Each worker thread keeps its own helper (no fork of the Dask worker, and
    it works in daemonic worker processes).
    """
    import threading

    global _HELPERS
    if _HELPERS is None:
        _HELPERS = threading.local()
    helper = getattr(_HELPERS, "helper", None)
    if helper is None:
        helper = _HELPERS.helper = _Helper()
    return helper.run(task)


class _DaskRunner:
    """The same tasks on a dask.distributed cluster; results come back to this process."""

    def __init__(self, scheduler: str, *, jobs: int):
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise UsageError("--scheduler/--dask needs dask.distributed: pip install 'sunshade[dask]'") from None
        self.scheduler, self.jobs = scheduler, jobs
        self.client = self.cluster = None

    def run(self, tasks: list[Task]) -> Iterator[tuple[Task, dict]]:
        import logging

        from distributed import Client, LocalCluster, as_completed

        try:
            if self.scheduler == "local":
                self.cluster = LocalCluster(n_workers=max(1, self.jobs), threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster)
            else:
                self.client = Client(self.scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise UsageError(f"cannot connect to the Dask scheduler at {self.scheduler} ({exc}); check the "
                             "address (tcp://HOST:PORT) and that 'dask scheduler' is running") from None
        futures: dict = {}
        try:
            for t in tasks:
                fut = self.client.submit(run_task_isolated, t, key=f"sunshade-batch-{os.getpid()}-{t.index}-"
                                         f"{time.monotonic_ns()}", pure=False)
                futures[fut.key] = (fut, t)
            for fut, result in as_completed([f for f, _ in futures.values()], with_results=True,
                                            raise_errors=False):
                task = futures.pop(fut.key)[1]
                if fut.status == "error":
                    # raise_errors=False hands back (type, exception, traceback).
                    result = result[1] if isinstance(result, tuple) and len(result) == 3 else result
                    result = result if isinstance(result, BaseException) else RuntimeError(str(result))
                if isinstance(result, BaseException):
                    # KilledWorker: the task took down workers more often than the
                    # scheduler's allowed-failures; anything else is a cluster problem.
                    kind = "crashed" if type(result).__name__ == "KilledWorker" else "internal"
                    result = _error_row(task, kind, f"{task.input}: the Dask task failed "
                                        f"({type(result).__name__}: {_one_line(str(result))[:300]})",
                                        EXIT_INTERNAL)
                yield task, result
        finally:
            self.close(futures.values())

    def close(self, left=()) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                left = [f for f, _ in left]
                if left:
                    self.client.cancel(left)
            with contextlib.suppress(Exception):
                self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()
        self.client = self.cluster = None


# --------------------------------------------------------------------------- progress


class _Progress:
    """A rich bar with rate and ETA on a terminal; one log line per input otherwise."""

    def __init__(self, total: int, mode: str, *, stream=None):
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.mode, self.total, self.done, self.failed = mode, total, 0, 0
        self.t0 = time.monotonic()
        self.bar = None
        if mode == "bar" and total:
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn,
                                       TextColumn, TimeElapsedColumn, TimeRemainingColumn)
            from rich.text import Text

            class RateColumn(ProgressColumn):
                def render(self, task):
                    speed = task.finished_speed or task.speed
                    return Text(f"{speed:.2f} files/s" if speed else "-- files/s", style="progress.data.speed")

            self.bar = Progress(TextColumn("batch"), BarColumn(), MofNCompleteColumn(), RateColumn(),
                                TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(),
                                TextColumn("ETA"), TimeRemainingColumn(),
                                console=Console(file=self.stream), transient=False)
            self.bar.start()
            self.task_id = self.bar.add_task("batch", total=total, failed=0)

    def note(self, text: str) -> None:
        if self.mode == "none":
            return
        if self.bar is not None:
            self.bar.console.print(text, markup=False, highlight=False)
        else:
            print(text, file=self.stream, flush=True)

    def advance(self, row: dict) -> None:
        self.done += 1
        self.failed += not row.get("ok")
        if self.bar is not None:
            self.bar.update(self.task_id, advance=1, failed=self.failed)
            if not row.get("ok"):
                self.note(f"failed: {row.get('error')}")
            return
        if self.mode != "log":
            return
        elapsed = time.monotonic() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.nan
        eta_s = time.strftime("%H:%M:%S", time.gmtime(eta)) if math.isfinite(eta) else "--:--:--"
        width = len(str(self.total))
        head = f"batch: [{self.done:>{width}}/{self.total}] {rate:.2f} files/s ETA {eta_s}"
        if row.get("ok"):
            om = row.get("sun_solid_angle_sr")
            om_s = f"{om:.4g} sr" if isinstance(om, (int, float)) else "n/a"
            print(f"{head}  ok      {row['input']}  Omega = {om_s}", file=self.stream, flush=True)
        else:
            print(f"{head}  FAILED  {row.get('error')}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None


# --------------------------------------------------------------------------- the run


@dataclass
class BatchSummary:
    """What a run did.

    Attributes
    ----------
    total
        Inputs in the plan.
    written
        Rows written by this run.
    skipped
        Inputs skipped because ``--resume`` found their row.
    ok, failed
        Good and error rows among the plan's inputs (this run's and the
        skipped ones').
    failures_by_kind
        ``{error_kind: count}``.
    examples
        A few error messages.
    interrupted
        The run was stopped by Ctrl-C / SIGTERM; ``total - skipped - written``
        inputs are left for ``--resume``.
    duplicates
        Inputs named twice, run once.
    elapsed_s
        Wall time of the solving [s].
    output
        The results file.
    """

    total: int = 0
    written: int = 0
    skipped: int = 0
    ok: int = 0
    failed: int = 0
    failures_by_kind: dict = field(default_factory=dict)
    examples: list = field(default_factory=list)
    interrupted: bool = False
    duplicates: int = 0
    elapsed_s: float = 0.0
    output: str = ""
    workers: str = ""

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return EXIT_INTERRUPTED
        return EXIT_ROWS_FAILED if self.failed else EXIT_OK

    def format(self) -> str:
        rate = self.written / self.elapsed_s if self.elapsed_s > 0 else 0.0
        head = f"batch: {self.total} inputs -> {self.output}: {self.ok} ok, {self.failed} failed"
        if self.skipped:
            head += f" ({self.skipped} already there, skipped)"
        if self.written:
            head += (f"; {self.written} rows written in {self.elapsed_s:.1f} s ({rate:.2f} files/s, "
                     f"{self.workers})")
        else:
            head += "; nothing left to do"
        lines = [head]
        if self.duplicates:
            lines.append(f"  {self.duplicates} input(s) named more than once were run once")
        if self.failed:
            kinds = ", ".join(f"{n} {k}" for k, n in sorted(self.failures_by_kind.items(), key=lambda kv: -kv[1]))
            lines.append(f"  failed: {kinds}")
            lines += [f"  - {m}" for m in self.examples]
            if self.failed > len(self.examples):
                lines.append(f"  ... and {self.failed - len(self.examples)} more (see the error rows)")
        if self.interrupted:
            left = self.total - self.skipped - self.written
            lines.append(f"  interrupted: {left} input(s) not done; rerun with --resume to finish them")
        return "\n".join(lines)


def _default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (a job scheduler's stop) takes the same clean path as Ctrl-C."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        old = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def run_batch(inputs: Iterable[str], *, out, fmt: str | None = None, settings: Settings | None = None,
              jobs: int | None = None, resume: bool = False, retry_failed: bool = False,
              overwrite: bool = False, scheduler: str | None = None, progress: str = "none",
              timeout: float | None = None, allow_no_sun: bool = False, recursive: bool = True,
              start_method: str | None = None, plot=None, stream=None) -> BatchSummary:
    """Solve many inputs and append one row each to ``out``.

    Parameters
    ----------
    inputs
        Folders, globs, image files, manifest CSVs (see :func:`plan_tasks`).
    out
        Results file, ``.jsonl`` or ``.csv``.
    fmt
        ``"jsonl"`` or ``"csv"``; default from ``out``'s extension.
    settings
        Settings for every input; manifest columns win.
    jobs
        Worker processes (default: the usable cores); Dask workers for
        ``scheduler="local"``.
    resume
        Skip inputs whose key already has a row in ``out``.
    retry_failed
        With ``resume``, redo inputs whose last row is an error row.
    overwrite
        Start ``out`` again if it exists.
    scheduler
        None for the local process pool, ``"local"`` for a Dask
        ``LocalCluster``, or a Dask scheduler address ``tcp://HOST:PORT``.
    progress
        ``"auto"``, ``"bar"``, ``"log"`` or ``"none"``.
    timeout
        Give up on an input after this many seconds [s] (process pool only).
    allow_no_sun
        Keep results without direct sun as good rows.
    recursive
        Descend into sub-folders.
    start_method
        ``"forkserver"`` or ``"spawn"`` (process pool).
    plot
        Also draw the time series of every good row in ``out`` to this PNG.
    stream
        Where progress goes (default stderr).

    Returns
    -------
    BatchSummary
        Its ``exit_code`` is 0, 1 (some rows failed) or 130 (interrupted).

    Raises
    ------
    UsageError
        Bad inputs or options, an output that exists without ``--resume`` or
        ``--overwrite``, or that is one of the inputs.
    """
    from pipeline.io import ensure_not_input

    out = Path(out)
    fmt = output_format(out, fmt)
    if jobs is not None and jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {jobs}")
    if timeout is not None and not timeout > 0:
        raise UsageError(f"--timeout must be > 0 seconds, got {timeout:g}")
    if progress not in ("auto", "bar", "log", "none"):
        raise UsageError(f"--progress must be auto, bar, log or none, got {progress!r}")
    if retry_failed and not resume:
        raise UsageError("--retry-failed goes with --resume")
    if resume and overwrite:
        raise UsageError("--resume and --overwrite contradict each other; choose one")
    jobs = jobs or _default_jobs()
    tasks, duplicates = plan_tasks(inputs, settings=settings, recursive=recursive, allow_no_sun=allow_no_sun)
    ensure_not_input(out, [p for t in tasks for p in (t.input, t.shadow_input) if p])
    if plot is not None:
        ensure_not_input(plot, [p for t in tasks for p in (t.input, t.shadow_input) if p])
    runner = (_DaskRunner(scheduler, jobs=jobs) if scheduler else
              _ProcessPool(jobs, start_method=start_method, timeout=timeout))
    output = _Output(out, fmt, resume=resume, overwrite=overwrite)
    summary = BatchSummary(total=len(tasks), duplicates=duplicates, output=str(out))
    status: dict[str, bool] = {}  # key -> ok, of the plan's inputs
    try:
        latest: dict[str, dict] = {}
        for r in output.rows:
            k = r.get("key")
            latest[key_string(k) if isinstance(k, dict) else str(k)] = r
        todo = []
        for t in tasks:
            prev = latest.get(key_string(t.key))
            if prev is not None and (prev.get("ok") or not retry_failed):
                summary.skipped += 1
                status[key_string(t.key)] = bool(prev.get("ok"))
                if not prev.get("ok") and len(summary.examples) < 5:
                    summary.examples.append(str(prev.get("error")))
                if not prev.get("ok"):
                    kind = prev.get("error_kind") or "error"
                    summary.failures_by_kind[kind] = summary.failures_by_kind.get(kind, 0) + 1
            else:
                todo.append(t)
        summary.workers = (f"Dask {'LocalCluster' if scheduler == 'local' else scheduler}" if scheduler
                           else f"{min(jobs, max(1, len(todo)))} worker process(es)")
        reporter = _Progress(len(todo), progress, stream=stream)
        if output.damaged:
            reporter.note(f"batch: {out}: dropped a damaged last row (an earlier run was killed mid-write); "
                          "its input is redone")
        if summary.skipped:
            reporter.note(f"batch: {summary.skipped} input(s) already in {out}, skipped")
        t0 = time.monotonic()
        try:
            with _sigterm_as_interrupt():
                rows = runner.run(todo) if todo else iter(())
                try:
                    for task, row in rows:
                        output.append(row)
                        summary.written += 1
                        status[key_string(task.key)] = bool(row.get("ok"))
                        if not row.get("ok"):
                            kind = row.get("error_kind") or "error"
                            summary.failures_by_kind[kind] = summary.failures_by_kind.get(kind, 0) + 1
                            if len(summary.examples) < 5:
                                summary.examples.append(str(row.get("error")))
                        reporter.advance(row)
                finally:
                    close = getattr(rows, "close", None)
                    if close:
                        close()
        except KeyboardInterrupt:
            summary.interrupted = True
        finally:
            reporter.close()
            summary.elapsed_s = time.monotonic() - t0
    finally:
        output.close()
    summary.ok = sum(status.values())
    summary.failed = len(status) - summary.ok
    if plot is not None and not summary.interrupted:
        from pipeline.timeseries import plot_rows

        plot_rows(read_rows(out, fmt), plot, title=f"sunshade batch: {out.name}")
    return summary


# --------------------------------------------------------------------------- CLI


def add_parser(subparsers, *, name: str = "batch", parents=()):
    """Add ``batch`` or ``summarize`` (the CLI registers this module under both names)."""
    if name == "summarize":
        p = subparsers.add_parser(
            name, parents=list(parents), help="statistics of a batch results file",
            description="Per-run statistics of 'sunshade batch' results: rows, failures by kind, median "
                        "solid angle, its robust spread, and the outliers.")
        p.add_argument("results", nargs="+", metavar="RESULTS", help="a .jsonl or .csv file from sunshade batch")
        p.add_argument("--json", action="store_true", help="print one JSON object instead of the text")
        p.add_argument("--plot", metavar="FILE.png", default=None, help="also draw the time series")
        p.add_argument("--outlier-z", type=float, default=3.5, metavar="Z",
                       help="modified z-score above which a row is an outlier (default 3.5)")
        p.set_defaults(func=run_summarize)
        return p
    from pipeline.solve import add_solve_options

    p = subparsers.add_parser(
        name, parents=list(parents), help="solve a folder, glob or manifest of photos into a table",
        description="Solve many lit/shadow pairs or single frames in parallel, appending one row per input "
                    "to a JSON-lines or CSV file as each finishes. Bad files become error rows; --resume "
                    "continues a stopped run. Pairs in folders: NAME_lit.EXT with NAME_shadow.EXT, or "
                    "lit.EXT with shadow.EXT. Exit status: 0 all rows fine, 1 some rows failed, 2 usage "
                    "error, 130 interrupted.")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="folders, glob patterns, image files, or a manifest .csv (lit,shadow[,lit_roi,...])")
    p.add_argument("--out", "-o", required=True, metavar="FILE", help="results file, .jsonl or .csv")
    p.add_argument("--format", dest="fmt", choices=FORMATS, default=None,
                   help="output format (default: from the --out extension)")
    g = p.add_argument_group("running")
    g.add_argument("--jobs", "-j", type=int, default=None, metavar="N",
                   help="worker processes (default: the number of cores)")
    g.add_argument("--resume", action="store_true",
                   help="skip inputs already in --out (same path, size and modification time)")
    g.add_argument("--retry-failed", action="store_true", help="with --resume, redo inputs whose row is an error")
    g.add_argument("--overwrite", action="store_true", help="start --out again if it exists")
    g.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up on an input after S seconds (an error row)")
    g.add_argument("--allow-no-sun", action="store_true",
                   help="keep results without direct sun (k*V <= 1) as good rows, Omega = 0")
    g.add_argument("--no-recursive", dest="recursive", action="store_false",
                   help="do not descend into sub-folders of folder inputs")
    g.add_argument("--progress", choices=("auto", "bar", "log", "none"), default="auto",
                   help="a progress bar on a terminal, log lines otherwise (default auto)")
    g.add_argument("--quiet", "-q", action="store_true", help="no progress, only the summary")
    g.add_argument("--start-method", choices=("forkserver", "spawn"), default=None,
                   help="how worker processes start (default forkserver where available)")
    g.add_argument("--plot", metavar="FILE.png", default=None,
                   help="draw Omega (with its interval), the sun's share and the solar zenith over time")
    d = g.add_mutually_exclusive_group()
    d.add_argument("--scheduler", metavar="tcp://HOST:PORT", default=None,
                   help="run on this Dask distributed scheduler (pip install 'sunshade[dask]')")
    d.add_argument("--dask", choices=("local",), default=None,
                   help="run on a Dask LocalCluster of --jobs worker processes")
    add_solve_options(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """``sunshade batch``: returns 0, 1 (some rows failed) or 130 (interrupted)."""
    from pipeline.solve import settings_from_args

    settings = settings_from_args(args)
    scheduler = "local" if args.dask == "local" else args.scheduler
    if scheduler and args.timeout:
        raise UsageError("--timeout works with the local process pool only; on Dask, set the cluster's "
                         "own limits")
    summary = run_batch(args.inputs, out=args.out, fmt=args.fmt, settings=settings, jobs=args.jobs,
                        resume=args.resume, retry_failed=args.retry_failed, overwrite=args.overwrite,
                        scheduler=scheduler, progress="none" if args.quiet else args.progress,
                        timeout=args.timeout, allow_no_sun=args.allow_no_sun, recursive=args.recursive,
                        start_method=args.start_method, plot=args.plot)
    print(summary.format(), file=sys.stderr, flush=True)
    return summary.exit_code


def run_summarize(args: argparse.Namespace) -> int:
    """``sunshade summarize``: per-file statistics; returns 0."""
    from pipeline.timeseries import format_summary, plot_rows, summarize_rows

    if not args.outlier_z > 0:
        raise UsageError(f"--outlier-z must be > 0, got {args.outlier_z:g}")
    summaries, all_rows = [], []
    for path in args.results:
        damaged: list[int] = []
        rows = read_rows(path, damaged=damaged)
        all_rows.extend(rows)
        s = summarize_rows(rows, outlier_z=args.outlier_z)
        s["file"] = str(path)
        s["damaged_lines"] = len(damaged)
        summaries.append(s)
    if args.json:
        from pipeline.report import dumps

        print(dumps(summaries[0] if len(summaries) == 1 else summaries))
    else:
        print("\n\n".join(format_summary(s) for s in summaries))
    if args.plot:
        plot_rows(all_rows, args.plot, title="sunshade: " + ", ".join(Path(p).name for p in args.results))
    return EXIT_OK
