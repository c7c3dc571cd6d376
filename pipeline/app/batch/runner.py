"""sunshade.app.batch.runner."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any, Iterator

from sunshade.app import sunpos
from sunshade.app.batch.tasks import Task
from sunshade.app.result import solution_to_dict
from sunshade.app.solve import solve
from sunshade.concurrency import limit_threads
from sunshade.errors import (
    EXIT_INTERNAL,
    EXIT_PHYSICS,
    EXIT_USAGE,
    SunshadeError,
    UsageError,
)
from sunshade.io.exif import capture_time
from sunshade.io.rows import json_safe, one_line
from sunshade.physics import solar

__all__ = [
    "CRASH_HOOK_ENV",
    "DELAY_HOOK_ENV",
    "run_task",
    "run_task_isolated",
    "ProcessPool",
    "DaskRunner",
]


CRASH_HOOK_ENV = "SUNSHADE_BATCH_TEST_CRASH"


DELAY_HOOK_ENV = "SUNSHADE_BATCH_TEST_DELAY"


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _solar_zenith_deg(when: str | None, place: dict) -> float | None:
    """Solar zenith [°] at a capture time and GPS position, if pvlib is installed.

    Only times with a UTC offset are used: a bare local time could be off by
    hours, and a wrong zenith is worse than none.
    """
    if not when or "latitude_deg" not in place or not re.search(r"[+-]\d{2}:\d{2}$", when):
        return None

    try:
        pos = solar.solar_position(sunpos.parse_time(when, what="EXIF"), place["latitude_deg"],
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
        truth = None
        if task.truth:
            with contextlib.suppress(OSError, ValueError):
                truth = json.loads(Path(task.truth).read_text(encoding="utf-8"))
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
        return _error_row(task, exc.kind, one_line(str(exc)), exc.exit_code,
                          elapsed_s=time.perf_counter() - t0)
    except MemoryError:
        return _error_row(task, "internal", f"{task.input}: out of memory; lower --jobs or "
                          "--max-megapixels", EXIT_INTERNAL, elapsed_s=time.perf_counter() - t0)
    except Exception as exc:  # a bug must cost one row, not the run
        return _error_row(task, "internal", f"{task.input}: internal error: {type(exc).__name__}: "
                          f"{one_line(str(exc))} (please report it)", EXIT_INTERNAL,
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
    return json_safe(row)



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


class ProcessPool:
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
            self.ctx.set_forkserver_preload(["sunshade.app.batch.runner"])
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
                [sys.executable, "-c", "from sunshade.app.batch.runner import _helper_main; _helper_main()"],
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


class DaskRunner:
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
                                        f"({type(result).__name__}: {one_line(str(result))[:300]})",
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
