"""Result rows: strict JSON, the JSON-lines and CSV schema, and the append-only results file.

One JSON cleaner (:func:`json_safe`: NaN and inf as null, numpy values as
plain numbers) serves ``solve --json``, ``sky --json`` and the batch rows.
:class:`RowWriter` appends one fsynced line per row under an advisory lock,
repairs a partial last line, and reads back what is there for ``--resume``
(:func:`read_rows`); :func:`file_key` and :func:`key_string` identify an
input across runs.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any

from sunshade.errors import UnreadableFileError, UsageError, one_line, printable, quote

__all__ = [
    "json_safe",
    "dumps",
    "FORMATS",
    "CSV_COLUMNS",
    "output_format",
    "flatten_row",
    "read_rows",
    "RowWriter",
    "file_key",
    "key_string",
    "finite_number",
]



def dumps(obj) -> str:
    return json.dumps(json_safe(obj), indent=2, allow_nan=False)


#: Output formats, chosen by ``--format`` or the output's extension.
FORMATS = ("jsonl", "csv")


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


def json_safe(value):
    """Plain JSON types only (numpy scalars and arrays, tuples, paths), NaN and inf as None.

    Done in the worker, so that a result the parent cannot serialise can never
    stop the run while it writes.  Text goes through
    :func:`sunshade.errors.printable`: a file name's bytes that are not UTF-8
    become ``\\xNN`` (and a newline ``\\n``), so that every row is valid UTF-8
    (JSON and CSV alike) and names the file as the error lines do.
    """
    if isinstance(value, dict):
        return {printable(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [json_safe(v) for v in value]
    if isinstance(value, str):
        return printable(value)
    if isinstance(value, bool) or value is None:
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if hasattr(value, "tolist"):  # numpy scalar or array
        return json_safe(value.tolist())
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return str(value)


def output_format(path, fmt: str | None = None) -> str:
    """``"jsonl"`` or ``"csv"``: ``fmt`` if given, else from the extension.

    Raises
    ------
    UsageError
        Neither says which.
    """
    if fmt:
        if fmt not in FORMATS:
            raise UsageError(f"--format must be one of {', '.join(FORMATS)}, got {quote(fmt)}")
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
    out["warnings"] = " | ".join(one_line(x) for x in w) if isinstance(w, list) else w
    if out["error"] is not None:
        out["error"] = one_line(out["error"])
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
            except (ValueError, RecursionError):  # RecursionError: a line of 100000 '['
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
        except (ValueError, RecursionError):
            whole = False
        if not whole:
            if damaged is not None:
                damaged.append(n)
            continue
        rows.append(_csv_typed(rec))
    return rows


class RowWriter:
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
        row = json_safe(row)
        if self.fmt == "jsonl":
            self._write(json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n")
        else:
            self._write(_csv_line(row))

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.close(self.fd)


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
    """A canonical string of a task key, for set membership.

    The key's paths are escaped as the rows write them (:func:`json_safe`), so
    a planned task's key (its paths as the file system gave them) and the key
    read back from ``--out`` are the same string for a name that is not UTF-8.
    """
    return json.dumps(json_safe(key), sort_keys=True, separators=(",", ":"))


def finite_number(v):
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None
