"""Two cores, used without ceremony: plain threads for numpy passes and for imports.

numpy's loops and LibRaw's unpack release the GIL, so the whole-frame passes
of a RAW solve split across two threads, and the modules a solve needs after
decoding can be imported while LibRaw works.  Plain :mod:`threading`, not
:mod:`concurrent.futures`: its import (with :mod:`logging`'s) costs ~5 ms of
a solve that should cost little more than the unpack.
"""

from __future__ import annotations

import os

__all__ = [
    "threads",
    "limit_threads",
    "parallel",
    "background",
    "preload",
    "LIBRARY_THREAD_VARS",
    "one_library_thread",
    "TWO_THREAD_MIN_CELLS",
    "TWO_THREAD_MIN_SAMPLES",
]


_LIMIT: int | None = None


def threads() -> int:
    """Cores this process may use for one solve's own passes [1] (see :func:`limit_threads`)."""
    if _LIMIT is not None:
        return _LIMIT
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def limit_threads(n: int | None) -> int | None:
    """Use at most ``n`` threads per solve (None: the machine's cores); the previous limit.

    A batch worker sets 1: ``--jobs N`` is then N cores, not N times two.
    """
    global _LIMIT
    before, _LIMIT = _LIMIT, (None if n is None else max(int(n), 1))
    return before


def parallel(*fns) -> list:
    """Call each of ``fns`` (no arguments) on its own thread; their results, in order.

    The first function runs on the calling thread; the first exception raised
    by any of them is re-raised here after all have finished.
    """
    import threading

    results: list = [None] * len(fns)
    errors: list = [None] * len(fns)

    def run(i):
        try:
            results[i] = fns[i]()
        except BaseException as exc:  # re-raised in the caller's thread below
            errors[i] = exc

    workers = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(1, len(fns))]
    for t in workers:
        t.start()
    run(0)
    for t in workers:
        t.join()
    for exc in errors:
        if exc is not None:
            raise exc
    return results


class background:
    """Start ``fn()`` (no arguments) on a thread now; :meth:`result` waits for it.

    The calling thread goes on with other work meanwhile; ``result`` returns
    ``fn``'s value or re-raises its exception.
    """

    def __init__(self, fn):
        import threading

        self._value = None
        self._error: BaseException | None = None

        def run():
            try:
                self._value = fn()
            except BaseException as exc:  # re-raised by result()
                self._error = exc

        self._thread = threading.Thread(target=run, name="sunshade-background", daemon=True)
        self._thread.start()

    def result(self):
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value

    def wait(self) -> None:
        """Wait for the thread to end, without its value or error."""
        self._thread.join()


def preload(*modules: str):
    """Import ``modules`` on a background thread (e.g. while LibRaw unpacks a file).

    Only modules the caller will import anyway, and only later: an import
    error is left for that later import to raise, with its own message.

    Returns
    -------
    threading.Thread or None
        The importing thread (None if nothing is left to import): join it
        before the caller's own thread imports any of these packages, since
        two threads importing one package's modules at once can leave one of
        them with a partially initialised module (CPython's per-module import
        locks do not order a package's circular imports across threads).
    """
    import sys
    import threading

    todo = [m for m in modules if m not in sys.modules]
    if not todo or threads() < 2:
        return None

    def run():
        import importlib

        for name in todo:
            try:
                importlib.import_module(name)
            except Exception:  # the caller's own import reports it
                pass

    thread = threading.Thread(target=run, name="sunshade-preload", daemon=True)
    thread.start()
    return thread


#: Environment variables that set BLAS/OpenMP thread pools: pinned to 1 in a batch
#: worker, since N workers on N cores with threads inside each would oversubscribe them.
LIBRARY_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def one_library_thread(env=None):
    """Set :data:`LIBRARY_THREAD_VARS` to 1 in ``env`` (None: ``os.environ``), keeping any already set.

    sunshade runs its own threads; a BLAS/OpenMP pool on top of them only spins. It must be
    set before numpy loads in the process concerned: its pool starts then.
    """
    env = os.environ if env is None else env
    for var in LIBRARY_THREAD_VARS:
        env.setdefault(var, "1")
    return env


#: Whole-grid numpy passes on the segmentation's cells (the two classes' distance
#: transforms, the lit area's texture covariance) go to a second thread from this
#: many cells on [cells].  The value was set by hand when these passes were
#: threaded (no sweep is recorded); a check on a loaded 2-core machine (two
#: transforms of a 100 000-cell grid: 185 ms in turn, 98 ms on two threads; a
#: thread's start and join: 0.5 ms) says it could be lower, so read it as a floor
#: against threading small grids (the 640×480 test scenes have 76 800 cells), not
#: as a break-even point.
TWO_THREAD_MIN_CELLS = 100_000

#: Chunked passes over a RAW mosaic (per-site block sums, the rejection's
#: max/min) are split across two threads from this many samples on [samples],
#: about a 4 MP frame (a pass there costs some 10 ms, many times a thread's start
#: and join).  Set by hand when these passes were threaded; no sweep is recorded.
TWO_THREAD_MIN_SAMPLES = 4_000_000
