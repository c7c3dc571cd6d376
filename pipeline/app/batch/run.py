"""Running a batch: resume, progress, the summary; many photos in, one table out.

A run turns folders, globs and manifest CSVs into a list of :class:`Task`
(a lit/shadow pair or one image, with its own :class:`~sunshade.app.config.Settings`),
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

import contextlib
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from sunshade.app.batch.pool import DaskRunner, ProcessPool
from sunshade.app.batch.tasks import key_string, plan_tasks
from sunshade.app.config import Settings
from sunshade.errors import EXIT_INTERRUPTED, EXIT_OK, EXIT_ROWS_FAILED, UsageError, printable, quote
from sunshade.io.atomic import ensure_not_input
from sunshade.io.rows import RowWriter, output_format

__all__ = [
    "BatchSummary",
    "run_batch",
]


class _QuietOnFailure:
    """The progress stream, gone quiet after its first failed write.

    Progress is a courtesy: a closed pipe (``2>&1 | head -1``) or a full
    device on stderr stops the printing, never the run, whose rows and exit
    status are what matter.
    """

    def __init__(self, stream):
        self._stream = stream
        self.failed = False

    def write(self, text):
        if not self.failed:
            try:
                return self._stream.write(text)
            except (OSError, ValueError):  # ValueError: the stream was closed
                self.failed = True
        return len(text)

    def flush(self):
        if not self.failed:
            try:
                self._stream.flush()
            except (OSError, ValueError):
                self.failed = True

    def __getattr__(self, name):
        return getattr(self._stream, name)


class _Progress:
    """A rich bar with rate and ETA on a terminal; one log line per input otherwise."""

    def __init__(self, total: int, mode: str, *, stream=None):
        self.stream = _QuietOnFailure(stream or sys.stderr)
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "log"
        self.mode, self.total, self.done, self.failed = mode, total, 0, 0
        self.t0 = time.monotonic()
        self.bar = None
        if mode == "bar" and total:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                ProgressColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )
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
        text = printable(text)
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
            print(f"{head}  ok      {printable(row['input'])}  Omega = {om_s}", file=self.stream, flush=True)
        else:
            print(f"{head}  FAILED  {printable(row.get('error'))}", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            with contextlib.suppress(OSError, ValueError):  # a closed stream: nothing left to show
                self.bar.stop()
            self.bar = None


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
        head = f"batch: {self.total} inputs -> {printable(self.output)}: {self.ok} ok, {self.failed} failed"
        if self.skipped:
            head += f" ({self.skipped} already there, skipped)"
        if self.written:
            head += (f"; {self.written} rows written in {self.elapsed_s:.1f} s ({rate:.2f} files/s, "
                     f"{self.workers})")
        elif self.interrupted:  # stopped before its first row: there was something left to do
            head += f"; no rows written in {self.elapsed_s:.1f} s"
        else:
            head += "; nothing left to do"
        lines = [head]
        if self.duplicates:
            lines.append(f"  {self.duplicates} input(s) named more than once were run once")
        if self.failed:
            kinds = ", ".join(f"{n} {k}" for k, n in sorted(self.failures_by_kind.items(), key=lambda kv: -kv[1]))
            lines.append(f"  failed: {kinds}")
            lines += [f"  - {printable(m)}" for m in self.examples]
            if self.failed > len(self.examples):
                lines.append(f"  ... and {self.failed - len(self.examples)} more (see the error rows)")
        if self.interrupted:
            left = self.total - self.skipped - self.written
            lines.append(f"  interrupted: {left} input(s) not done; rerun with --resume to finish them")
        return "\n".join(lines)


def _damage_notes(out: Path, damaged: list[int]) -> list[str]:
    """What ``--resume`` did about lines of ``out`` it could not read, in words.

    Parameters
    ----------
    out
        The results file [file path].
    damaged
        :attr:`sunshade.io.rows.RowWriter.damaged`: -1 for a torn last line that
        was cut, the line numbers of unreadable lines left in place [-].
    """
    notes = []
    if -1 in damaged:
        notes.append(f"batch: {out}: cut a torn last line (an earlier run was killed mid-write); "
                     "its input is redone")
    lines = [n for n in damaged if n >= 0]
    if lines:
        shown = ", ".join(str(n) for n in lines[:5]) + (", ..." if len(lines) > 5 else "")
        notes.append(f"batch: {out}: {len(lines)} damaged line(s) that are not rows (line {shown}) "
                     "left as they are and skipped; their inputs are redone unless another row has them")
    return notes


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
              start_method: str | None = None, also_writes: Iterable = (), stream=None) -> BatchSummary:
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
    also_writes
        Other files the caller will write after the run (a plot): refused,
        like ``out``, when one of them is an input.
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
    out = Path(out)
    fmt = output_format(out, fmt)
    if jobs is not None and jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {jobs}")
    if timeout is not None and not timeout > 0:
        raise UsageError(f"--timeout must be > 0 seconds, got {timeout:g}")
    if progress not in ("auto", "bar", "log", "none"):
        raise UsageError(f"--progress must be auto, bar, log or none, got {quote(progress)}")
    if retry_failed and not resume:
        raise UsageError("--retry-failed goes with --resume")
    if resume and overwrite:
        raise UsageError("--resume and --overwrite contradict each other; choose one")
    jobs = jobs or _default_jobs()
    # The local pool first: its forkserver loads the solve pipeline while the tasks are planned.
    runner = None if scheduler else ProcessPool(jobs, start_method=start_method, timeout=timeout)
    tasks, duplicates = plan_tasks(inputs, settings=settings, recursive=recursive, allow_no_sun=allow_no_sun)
    ensure_not_input(out, [p for t in tasks for p in (t.input, t.shadow_input) if p])
    for other in also_writes:
        ensure_not_input(other, [p for t in tasks for p in (t.input, t.shadow_input) if p])
    if runner is None:
        runner = DaskRunner(scheduler, jobs=jobs)
    output = RowWriter(out, fmt, resume=resume, overwrite=overwrite)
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
        for note in _damage_notes(out, output.damaged):
            reporter.note(note)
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
    return summary
