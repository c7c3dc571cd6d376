"""sunshade.app.batch.pool: a worker gets its next input as soon as it hands back a row."""

from __future__ import annotations

from sunshade.app.batch.pool import ProcessPool
from sunshade.app.batch.tasks import Task
from sunshade.app.config import Settings


def test_next_input_goes_out_before_the_row_is_handled():
    """The parent writes (and fsyncs) a row while the worker already solves the next input: at
    each row, the one worker holds the next task, and every task comes back once, in order."""
    tasks = [Task(index=i, input=f"in{i}.dng", shadow_input=None, settings=Settings(), key={"i": i},
                  plan_error=("usage", "planned to fail")) for i in range(4)]
    pool = ProcessPool(1, start_method="spawn")
    seen, held = [], []
    for task, row in pool.run(tasks):
        seen.append((task.index, row["ok"], row["error_kind"]))
        held.append(pool.workers[0]["task"].index if pool.workers[0]["task"] is not None else None)
    assert seen == [(i, False, "usage") for i in range(4)]
    assert held == [1, 2, 3, None]
    assert pool.workers == []
