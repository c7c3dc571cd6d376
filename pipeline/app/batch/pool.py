"""Where a batch's tasks run: worker processes on this machine, or a Dask cluster.

This module is the parent's side and stays light (no numpy, rawpy or the
solve pipeline): workers import :mod:`sunshade.app.batch.worker` in their own
process, so a parent that only schedules never pays for the decoders.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import time
from typing import Iterator

from sunshade.app.batch.tasks import Task, error_row
from sunshade.concurrency import LIBRARY_THREAD_VARS, one_library_thread
from sunshade.errors import EXIT_INTERNAL, UsageError, one_line, quote


@contextlib.contextmanager
def _one_library_thread():
    """:data:`LIBRARY_THREAD_VARS` at 1 (unless set) in the environment of a process started here.

    A worker sets them too (:func:`~sunshade.app.batch.worker.worker_main`), but only after the
    forkserver (or a spawned worker) has imported numpy, whose OpenBLAS would start a thread per
    core there: ~40 ms of CPU on a core the other worker needs.  The parent's own environment is
    as it was afterwards.
    """
    before = {var: os.environ.get(var) for var in LIBRARY_THREAD_VARS}
    one_library_thread()
    try:
        yield
    finally:
        for var, value in before.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def signal_name(code: int | None) -> str:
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
                             f"{', '.join(m for m in methods if m != 'fork')}, got {quote(method)}")
        self.ctx = mp.get_context(method)
        if method == "forkserver":
            # The server imports the worker module (numpy, tifffile, the solve pipeline; rawpy
            # only when a file needs LibRaw) once, and every worker is forked from it.
            self.ctx.set_forkserver_preload(["sunshade.app.batch.worker"])
            # Started now, it imports them while the parent plans the tasks; the first worker's
            # start waits only for what is left of that.
            from multiprocessing import forkserver

            with _one_library_thread():
                forkserver.ensure_running()
        self.jobs, self.timeout = max(1, int(jobs)), timeout
        self.workers: list[dict] = []

    def _start(self) -> dict:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_entry, args=(child,), daemon=True, name="sunshade-batch")
        with _one_library_thread():
            proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "task": None, "since": 0.0}

    def _retire(self, w: dict) -> None:
        with contextlib.suppress(OSError):
            w["conn"].close()
        if w["proc"].is_alive():
            w["proc"].kill()
        w["proc"].join(5)

    def _assign(self, i: int, pending) -> None:
        """Send worker ``i`` the next pending task, if it is idle and one is left."""
        w = self.workers[i]
        if w["task"] is not None or not pending:
            return
        task = pending.popleft()
        for _attempt in range(2):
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

    def run(self, tasks: list[Task]) -> Iterator[tuple[Task, dict]]:
        from collections import deque
        from multiprocessing.connection import wait

        pending = deque(tasks)
        self.workers = [self._start() for _ in range(min(self.jobs, len(tasks)))]
        try:
            while pending or any(w["task"] is not None for w in self.workers):
                for i in range(len(self.workers)):
                    self._assign(i, pending)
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
                            row = crash_row(task, w["proc"].exitcode, time.monotonic() - w["since"])
                            self._retire(w)
                            self.workers[i] = w = self._start()
                    elif self.timeout and time.monotonic() - w["since"] > self.timeout:
                        row = error_row(task, "timeout",
                                         f"{task.input}: gave up after {self.timeout:g} s (--timeout); the "
                                         "file may be damaged in a way that stalls the decoder",
                                         EXIT_INTERNAL, elapsed_s=time.monotonic() - w["since"])
                        self._retire(w)
                        self.workers[i] = w = self._start()
                    if row is not None:
                        w["task"] = None
                        # The worker's next input goes out before this row is written: the row's
                        # fsync (~3 ms, as long as a partial-read solve) overlaps the next solve
                        # instead of idling the worker.  Still one input per worker at a time.
                        self._assign(i, pending)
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


def crash_row(task: Task, exitcode: int | None, elapsed: float) -> dict:
    return error_row(task, "crashed",
                      f"{task.input}: the worker decoding it died ({signal_name(exitcode)}); the file is "
                      "probably corrupt or hostile to the decoder (LibRaw)", EXIT_INTERNAL, elapsed_s=elapsed)


class _Helper:
    """One long-lived helper process; replaced when an input kills it."""

    def __init__(self):
        self.proc = None

    def run(self, task: Task) -> dict:
        import pickle
        import struct
        import subprocess

        if self.proc is None or self.proc.poll() is not None:
            env = one_library_thread(dict(os.environ))
            self.proc = subprocess.Popen(
                [sys.executable, "-c", "from sunshade.app.batch.worker import helper_main; helper_main()"],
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
        return crash_row(task, code, time.monotonic() - t0)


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
                    result = error_row(task, kind, f"{task.input}: the Dask task failed "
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


def _worker_entry(conn) -> None:
    """The target of a pool process: the worker's imports happen in the child, never in the parent."""
    from sunshade.app.batch.worker import worker_main  # lazy: the scheduling parent stays light

    worker_main(conn)
