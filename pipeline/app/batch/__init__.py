"""``sunshade batch``: many inputs, crash-isolated workers, one appended row each (docs/batch.md).

:mod:`~sunshade.app.batch.tasks` plans the inputs, :mod:`~sunshade.app.batch.pool`
runs them (worker processes or Dask) from a light parent,
:mod:`~sunshade.app.batch.worker` solves one task in its own process, and
:mod:`~sunshade.app.batch.run` drives a run: resume, progress, summary.
"""

import importlib

#: The submodules, imported on first attribute access: ``batch --explain`` needs
#: :mod:`~sunshade.app.batch.explain` (the partial-read planner, numpy), which the
#: scheduling parent of a run never loads.
_SUBMODULES = frozenset({"explain", "pool", "run", "tasks", "worker"})


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
