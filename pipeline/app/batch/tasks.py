"""What a batch will do: inputs (folders, globs, files, manifest CSVs) paired into :class:`Task` s.

Folder and glob inputs are paired by name (:func:`pair_files`); manifest
rows carry their own settings, validated like a config file; every task has
a key (path, size and modification time of its files, and a manifest row's
settings) so that ``--resume`` can tell what is already done.  Light on
purpose: the batch's scheduling parent imports this, never the decoders.
"""

from __future__ import annotations

import csv
import dataclasses
import glob
import io
import json
import os
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Iterable

from sunshade.app.config import Settings, setting_field, setting_key, validate_mapping
from sunshade.errors import ConfigError, UsageError, quote
from sunshade.io.formats import DISPLAY_EXTENSIONS, LINEAR_EXTENSIONS, RAW_EXTENSIONS
from sunshade.io.rows import file_key, key_string

__all__ = [
    "Task",
    "file_key",
    "key_string",
    "pair_files",
    "read_manifest",
    "plan_tasks",
    "error_row",
]


_GLOB_CHARS = re.compile(r"[*?\[]")


_ROLE = re.compile(r"^(?:(?P<base>.+?)(?P<sep>[_\-. ]))?(?P<role>lit|shadow)$", re.IGNORECASE | re.DOTALL)


_MANIFEST_SPECIAL = ("lit", "shadow", "truth", "label")


_MASK_NAME = re.compile(r"_mask\.png$", re.IGNORECASE)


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



def _image_extensions() -> frozenset[str]:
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
    """A manifest cell (always text) as the type its Settings field needs; ``name`` is the column."""
    typ = str({f.name: f.type for f in fields(Settings)}[setting_field(name)])
    if name.endswith("_roi") or ("str" in typ and "float" not in typ):
        return text
    if typ.startswith("bool"):
        flag = text.strip().lower()
        if flag in ("true", "yes", "1", "on"):
            return True
        if flag in ("false", "no", "0", "off"):
            return False
        raise ConfigError(f"column '{name}' must be true or false, got {quote(text)}", path=where)
    try:
        if "int" in typ and "float" not in typ:
            return int(text)
        return float(text)
    except ValueError:
        what = "an integer" if "int" in typ and "float" not in typ else "a number"
        raise ConfigError(f"column '{name}' must be {what}, got {quote(text)}", path=where) from None


def read_manifest(path, *, base: Settings) -> list[dict]:
    """Read a manifest CSV: one input per row, with its own settings.

    Columns: ``lit`` (required), ``shadow`` (empty for a single image),
    ``truth`` (a ``truth.json``), ``label`` (free text), and any field of
    :class:`~sunshade.app.config.Settings` (``lit_roi``, ``shadow_roi`` as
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
    # strict: an unterminated quote is an error naming its row, not a path that runs to the end of the file
    reader = csv.reader(io.StringIO(text), strict=True)
    try:
        header = next(reader)
    except StopIteration:
        raise ConfigError("the manifest is empty; it needs a header row with a 'lit' column", path=p) from None
    except csv.Error as exc:
        raise ConfigError(f"not valid CSV ({exc})", path=p) from None
    columns = [h.strip().lower().replace("-", "_") for h in header]
    if "lit" not in columns:
        raise ConfigError(f"the manifest has no 'lit' column (header: {quote(', '.join(header))}); the columns "
                          "are lit,shadow[,lit_roi,shadow_roi,sun_zenith,...]", path=p)
    setting_cols = [c for c in columns if c not in _MANIFEST_SPECIAL and c]
    # Unknown columns are refused up front, with the closest valid name, through the config machinery.
    for c in setting_cols:
        if setting_field(c) is None:
            try:
                validate_mapping({c: None}, source=str(p))
            except ConfigError as exc:
                raise ConfigError(f"column {exc.message.removeprefix('unknown key ')} (special columns: "
                                  f"{', '.join(_MANIFEST_SPECIAL)})", path=p) from None
    rows = []
    folder = p.parent
    row_start = reader.line_num + 1
    lineno = 1
    try:
        while True:
            row_start, lineno = reader.line_num + 1, lineno + 1
            cells = next(reader, None)
            if cells is None:
                break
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
                prov.update({name: "flag" for name in overrides})
                row_settings = dataclasses.replace(row_settings, provenance=tuple(sorted(prov.items())))
            rows.append({
                "lit": str(folder / row["lit"]) if not os.path.isabs(row["lit"]) else row["lit"],
                "shadow": (str(folder / row["shadow"]) if not os.path.isabs(row["shadow"]) else row["shadow"])
                if row.get("shadow") else None,
                "truth": (str(folder / row["truth"]) if not os.path.isabs(row["truth"]) else row["truth"])
                if row.get("truth") else None,
                "label": row.get("label") or None,
                "settings": row_settings,
                # Keyed as the user knows the settings (and as resume keys have always been).
                "overrides": {setting_key(name): list(v) if isinstance(v, tuple) else v
                              for name, v in overrides.items()},
                "row": lineno,
            })
    except csv.Error as exc:
        # reader.line_num is the physical line the reader stopped at; a quote opened on an
        # earlier line runs to it, so both are named.
        lines = f"line {row_start}" + (f"-{reader.line_num}" if reader.line_num > row_start else "")
        hint = (f"a cell holds at most {csv.field_size_limit()} characters" if "field limit" in str(exc)
                else "close the quote of a quoted cell (\"X,Y,W,H\") or remove the stray quote")
        raise ConfigError(f"row {lineno} ({lines}): not valid CSV ({exc}); {hint}", path=p) from None
    if not rows:
        raise ConfigError("the manifest has a header but no rows with a 'lit' image; add one row per "
                          "input (lit,shadow,...)", path=p)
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
                raise UsageError(f"the pattern {quote(text)} matches no image files")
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
        # The file system's names, not the rows' escaped ones: two files whose escaped
        # names coincide ("a\xff" and a name with the byte 0xff) are two inputs.
        ks = json.dumps(key, sort_keys=True, default=str)
        if ks in seen:
            duplicates += 1
            continue
        seen.add(ks)
        tasks.append(Task(index=len(tasks), input=it["lit"], shadow_input=it["shadow"],
                          settings=it["settings"], key=key, truth=it["truth"], label=it["label"],
                          allow_no_sun=allow_no_sun,
                          plan_error=("usage", it["problem"]) if it["problem"] else None))
    return tasks, duplicates


def error_row(task: Task, kind: str, message: str, exit_code: int, **extra) -> dict:
    row = {"input": task.input, "shadow_input": task.shadow_input, "ok": False, "error": message,
           "error_kind": kind, "exit_code": int(exit_code)}
    if task.label is not None:
        row["label"] = task.label
    row.update(extra)
    row["index"] = task.index
    row["key"] = task.key
    return row
