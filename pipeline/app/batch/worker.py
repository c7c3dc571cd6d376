"""A batch worker: one task in, one row out (runs in the worker process, never in the parent)."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import sys
import time
from typing import Any

# What every solve loads on its first call, loaded here instead: the forkserver imports this
# module once and forks the workers from it, so they share these rather than each paying
# ~50 ms for them in its first input (tifffile reads a DNG's structure, numpy.random draws
# the bootstrap).
import numpy.random  # noqa: F401
import tifffile  # noqa: F401

from sunshade.app import sunpos
from sunshade.app.batch.tasks import Task, error_row
from sunshade.app.result import read_truth
from sunshade.app.solve import solve
from sunshade.concurrency import limit_threads, one_library_thread
from sunshade.errors import (
    EXIT_INTERNAL,
    EXIT_PHYSICS,
    EXIT_USAGE,
    SunshadeError,
    one_line,
)
from sunshade.io.decode import read_capture_metadata
from sunshade.io.rows import json_safe
from sunshade.physics import solar

__all__ = [
    "CRASH_HOOK_ENV",
    "DELAY_HOOK_ENV",
    "run_task",
    "worker_main",
    "helper_main",
]


CRASH_HOOK_ENV = "SUNSHADE_BATCH_TEST_CRASH"


DELAY_HOOK_ENV = "SUNSHADE_BATCH_TEST_DELAY"



def _solar_zenith_deg(when: str | None, place: dict) -> float | None:
    """Solar zenith [°] at a capture time and GPS position.

    Only times with a UTC offset are used: a bare local time could be off by
    hours, and a wrong zenith is worse than none.

    Parameters
    ----------
    when
        ISO 8601 capture time [text], or None.
    place
        :meth:`sunshade.app.sunpos.CaptureTimePlace.gps`: ``latitude_deg``,
        ``longitude_deg`` [°] and maybe ``altitude_m`` [m].
    """
    if not when or "latitude_deg" not in place or not re.search(r"[+-]\d{2}:\d{2}$", when):
        return None

    try:
        pos = solar.solar_position(sunpos.parse_time(when, what="EXIF"), place["latitude_deg"],
                                   place["longitude_deg"], place.get("altitude_m", 0.0))
    except (SunshadeError, ImportError, ValueError):  # an unreadable time, or a broken install: no column
        return None
    return pos["apparent_zenith_deg"]


def _capture(path, utc_offset=None, metadata=None) -> tuple[str | None, str | None, dict]:
    """The row's capture time (ISO 8601 text or None), where it came from, and the GPS columns.

    EXIF only (``header=False``): the ``time`` and ``gps`` columns report what
    the camera and its GPS wrote, not an OpenEXR header's zone or place.  The
    time is the one the sun's position uses
    (:func:`sunshade.app.sunpos.resolve_capture_time`: the GPS UTC stamps,
    then DateTimeOriginal with its offset, ``--utc-offset`` or the zone of the
    GPS position), else the camera's bare local time.  ``metadata``: the file's
    :func:`sunshade.io.decode.read_capture_metadata` if the solve has it already.
    """
    if metadata is None:
        metadata = read_capture_metadata(path)
    capture = sunpos.capture_time_place(metadata, header=False)
    found = None
    with contextlib.suppress(SunshadeError):  # no zone to be had: the bare local time
        found = sunpos.resolve_capture_time(capture, utc_offset=utc_offset, path=path)
    if found is not None:
        return found.when.isoformat(), found.source, capture.gps()
    return capture.iso_time, None, capture.gps()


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
        return error_row(task, kind, f"{task.input}: {message}", EXIT_USAGE, elapsed_s=0.0)
    hook = os.environ.get(CRASH_HOOK_ENV)
    if hook and hook in task.input:
        os.kill(os.getpid(), signal.SIGSEGV)
    delay = os.environ.get(DELAY_HOOK_ENV)
    if delay:
        time.sleep(float(delay))
    try:
        # A truth file that is not one JSON object is the row's usage error, as for 'solve --truth'.
        truth = read_truth(task.truth) if task.truth else None
        # Absolute paths from the key: a Dask worker's working directory is not the client's.
        lit_path = task.key["lit"]["path"]
        shadow_path = task.key["shadow"]["path"] if task.shadow_input else None
        # One core per worker: --jobs N is the parallelism, not N x the decode threads
        # or N x the threads of the frame passes.

        before = limit_threads(1)
        try:
            sol = solve(lit_path, shadow_path, task.settings, truth=truth, parallel_decode=False)
        finally:
            limit_threads(before)
        result = sol.to_dict()
        # A RAW file's Image.metadata is read_capture_metadata's (EXIF/DNG tags, plus the lens
        # keys, which the time and GPS ignore): the file's tags are not read a second time.
        lit_metadata = sol.artifacts.get("lit_metadata") if sol.kinds[0] == "raw" else None
        if not result.get("direct_sun", True) and not task.allow_no_sun:
            k = result.get("ratio_lit_shadow")
            return error_row(
                task, "physics",
                f"{task.input}: no direct sun (k = {k:.4g}): the shadow is not darker than the sky alone "
                "explains, so there is no shadow to measure (cloud over the sun, or the regions are not "
                "sun and shade); --allow-no-sun keeps such rows", EXIT_PHYSICS,
                ratio_lit_shadow=k, elapsed_s=time.perf_counter() - t0)
    except SunshadeError as exc:
        return error_row(task, exc.kind, one_line(str(exc)), exc.exit_code,
                          elapsed_s=time.perf_counter() - t0)
    except MemoryError:
        return error_row(task, "internal", f"{task.input}: out of memory; lower --jobs or "
                          "--max-megapixels", EXIT_INTERNAL, elapsed_s=time.perf_counter() - t0)
    except Exception as exc:  # a bug must cost one row, not the run
        return error_row(task, "internal", f"{task.input}: internal error: {type(exc).__name__}: "
                          f"{one_line(str(exc))} (please report it)", EXIT_INTERNAL,
                          elapsed_s=time.perf_counter() - t0)
    when, when_source, gps = None, None, {}
    with contextlib.suppress(Exception):  # the time is for the plot; a solved input stays solved
        when, when_source, gps = _capture(lit_path, task.settings.utc_offset, lit_metadata)
    row: dict[str, Any] = {"input": task.input, "shadow_input": task.shadow_input, "ok": True,
                           "time": when, "time_source": when_source}
    if task.label is not None:
        row["label"] = task.label
    if gps:
        row["gps"] = gps
    pos = result.get("sun_position") if isinstance(result.get("sun_position"), dict) else {}
    from_file = sunpos.source_is_the_file(pos.get("source")) and pos.get("time") is not None
    if from_file and when_source is None:
        # The row's EXIF alone had no zone (an OpenEXR header's utcOffset, say): the time the sun used.
        when, when_source = pos["time"], pos["source"]
        row["time"], row["time_source"] = when, when_source
    if from_file and pos.get("source") == when_source and pos.get("zenith_deg") is not None:
        row["exif_solar_zenith_deg"] = pos["zenith_deg"]  # solve already placed the sun at this time
    else:
        with contextlib.suppress(Exception):  # the zenith is a bonus for the plot, never a failure
            row["exif_solar_zenith_deg"] = _solar_zenith_deg(when, gps)
    if row["time"] is None and pos.get("time"):  # a --time given for a file without one
        row["time"], row["time_source"] = pos["time"], pos.get("source")
    # The result is json_safe already (Solution.to_dict): only the row's own columns are
    # cleaned, not the ~190 values of the result a second time (~0.6 ms a row).
    row = json_safe(row)
    row.update(result)
    row["index"] = task.index
    row["key"] = json_safe(task.key)
    row["elapsed_s"] = time.perf_counter() - t0
    return row



def worker_main(conn) -> None:
    """A pool worker: run the tasks the parent sends, one at a time, until told to stop."""
    # Ctrl-C reaches the whole process group; the parent decides how to stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # N workers on N cores: BLAS/OpenMP threads inside each would oversubscribe them.
    one_library_thread()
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



def helper_main() -> None:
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



