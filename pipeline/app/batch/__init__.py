"""``sunshade batch``: many inputs, crash-isolated workers, one appended row each (docs/batch.md).

:mod:`~sunshade.app.batch.tasks` plans the inputs, :mod:`~sunshade.app.batch.pool`
runs them (worker processes or Dask) from a light parent,
:mod:`~sunshade.app.batch.worker` solves one task in its own process, and
:mod:`~sunshade.app.batch.run` drives a run: resume, progress, summary.
"""
