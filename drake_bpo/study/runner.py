"""The benchmark runner: a grid of runs (task × optimizer × space × seed), each in its own process,
resumable, on a local process pool or on an existing Ray cluster — the public face of three modules:

- ``drake_bpo.study.grid``: what runs (:class:`RunSpec`, run ids, task sets and failure costs, task
  globs, seed ranges, optimizer plugins);
- ``drake_bpo.study.executors``: where it runs (:func:`run_grid`: local processes or Ray, wall-clock
  limits, crashed and timed-out runs, one owner per results folder);
- ``drake_bpo.study.records``: what a run leaves (:func:`run_one`: one flat record per run, the results
  folder's layout, :func:`load_runs`, :func:`load_evaluations`, the summary table).

One run is one :class:`RunSpec`; :func:`run_one` performs it in the current process (through
``drake_bpo.run.task_run.run_task``, as ``solve`` does) and returns ONE FLAT RECORD (:data:`RUN_COLUMNS`),
whatever happens. Nothing heavy is imported at module import: numpy, pandas, Drake and Ray load on use.
"""

from drake_bpo.study.executors import ResultsLock, default_wall_limit, run_grid
from drake_bpo.study.grid import (FAILURE_COST_OTHER, FAILURE_COST_SIMPLE, PLUGINS_ENV, RunSpec, default_failure_cost,
                                  expand_tasks, load_plugins, parse_seeds, task_fingerprint, task_set,
                                  task_set_of_file)
from drake_bpo.study.records import (EVAL_KEYS, RUN_COLUMNS, STATUSES, load_evaluations, load_runs, read_result,
                                     run_one, summary_table, write_views)

__all__ = ["EVAL_KEYS", "FAILURE_COST_OTHER", "FAILURE_COST_SIMPLE", "PLUGINS_ENV", "RUN_COLUMNS", "STATUSES",
           "ResultsLock", "RunSpec", "default_failure_cost", "default_wall_limit", "expand_tasks", "load_evaluations",
           "load_plugins", "load_runs", "parse_seeds", "read_result", "run_grid", "run_one", "summary_table",
           "task_fingerprint", "task_set", "task_set_of_file", "write_views"]
