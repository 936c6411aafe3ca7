"""The records of a benchmark: one run performed in this process (:func:`run_one`: ONE FLAT RECORD,
:data:`RUN_COLUMNS`, whatever happens), the records of runs that could not write their own, and the
tables read back from a results folder (:func:`load_runs`, :func:`load_evaluations`).

Layout of a results folder ``OUT``::

    OUT/index.csv                     the runs table (all runs finished so far, rewritten after each)
    OUT/runs/<run_id>/result.json     the run's record (written last, atomically: a run is finished
                                      exactly when this file exists)
    OUT/runs/<run_id>/trace.csv       one row per evaluation (drake_bpo.optimizers.base.TRACE_COLUMNS),
                                      appended as the run goes
    OUT/runs/<run_id>/solution.json   the best solution (CoBRA format), on success
    OUT/runs/<run_id>/log.txt         the run's stdout/stderr (local mode and Ray)
    OUT/runs/<run_id>/error.txt       the traceback, for status 'error'

An exception inside a run (bad task file, unsupported task, a bug) becomes ``status='error'`` with its
message; it is never raised to the sweep.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import socket
import time
import traceback
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from drake_bpo.errors import DrakeBpoError
from drake_bpo.files import write_atomic
from drake_bpo.run.run_config import versions
from drake_bpo.study.grid import RunSpec, load_plugins, task_set
from drake_bpo.run.task_run import run_task

# pandas, the optimizers and the task loader (Drake, numpy) are imported inside the functions: the driver of a
# benchmark imports this module and stays light, and each run process loads them once it runs


#: the statuses a run can end with
STATUSES = ("ok", "error", "crashed", "timeout")


#: the columns of the runs table (one flat record per run), in order
RUN_COLUMNS = (
    "run_id", "task_id", "task_file", "task_set", "optimizer", "space", "seed", "budget_s", "failure_cost",
    "goal_order", "params", "status", "error", "success", "best_cost", "first_success_cpu_s", "best_cpu_s", "best_eval",
    "n_evals", "cpu_s", "wall_s", "stopped", "valid", "invalid_reasons", "best_params", "exitcode",
    "hostname", "pid", "started", "finished", "unreachable", "robot", "versions", "config",
)


#: the run keys copied onto every evaluation row by :func:`load_evaluations`
EVAL_KEYS = ("run_id", "task_id", "task_set", "optimizer", "space", "seed")


_FLOAT_FIELDS = ("best_cost", "first_success_cpu_s", "best_cpu_s", "cpu_s", "wall_s")


def now_iso() -> str:
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def run_dir(out_dir: Path, run_id: str) -> Path:
    return Path(out_dir) / "runs" / run_id


def _base_record(spec: RunSpec) -> dict[str, Any]:
    task_id = spec.task_id
    rec: dict[str, Any] = {c: None for c in RUN_COLUMNS}
    rec.update({
        "run_id": spec.run_id, "task_id": task_id, "task_file": str(spec.task_file),
        "task_set": task_set(task_id) if task_id else task_set(spec.task_file.as_posix()),
        "optimizer": spec.optimizer, "space": spec.space, "seed": spec.seed, "budget_s": spec.budget_s,
        "failure_cost": spec.failure_cost, "goal_order": spec.goal_order, "params": spec.params_json, "status": None, "error": "",
        "success": False, "best_cost": spec.failure_cost, "first_success_cpu_s": math.nan,
        "best_cpu_s": math.nan, "best_eval": None, "n_evals": 0, "cpu_s": math.nan, "wall_s": math.nan,
        "stopped": "", "valid": None, "invalid_reasons": "", "best_params": "", "exitcode": None,
        "hostname": socket.gethostname(), "pid": os.getpid(), "unreachable": "",
        "robot": Path(spec.robot["path"]).name if spec.robot else "",
        "versions": json.dumps(versions(), sort_keys=True),  # config: set by the run (_perform)
    })
    return rec


def json_safe(rec: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}


def from_json(rec: dict) -> dict:
    for k in _FLOAT_FIELDS:
        if rec.get(k) is None:
            rec[k] = math.nan
    return rec


def write_record(path: Path, data: dict) -> None:
    """A record as JSON (NaN as null), written atomically."""
    write_atomic(path, json.dumps(json_safe(data), indent=1) + "\n")


def read_result(out_dir: str | Path, run_id: str) -> dict | None:
    """The record of a finished run (its ``result.json``), or None when the run is not finished."""
    path = run_dir(Path(out_dir), run_id) / "result.json"
    try:
        return from_json(json.loads(path.read_text()))
    except (OSError, ValueError):
        return None


def run_one(spec: RunSpec, out_dir: str | Path) -> dict[str, Any]:
    """Perform one run in the CURRENT process and return its flat record (:data:`RUN_COLUMNS`), also
    written atomically to ``out_dir/runs/<run_id>/result.json``.

    Loads the task and runs :func:`~drake_bpo.run.task_run.run_task` in ``runs/<run_id>/`` (the trace,
    and on success ``solution.json``, validated from scratch).
    ``cpu_s`` is the run's CPU time [s] (optimizer and solver, as the budget counts it); ``wall_s`` the
    wall-clock time [s] of the whole run including loading and validation. Any exception becomes
    ``status='error'`` with its message (the traceback goes to ``error.txt``). A KeyboardInterrupt is
    re-raised and nothing is recorded: the run is unfinished and will be redone.
    """
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    rec = _base_record(spec)
    rec["started"] = now_iso()
    folder = run_dir(out_dir, spec.run_id)
    folder.mkdir(parents=True, exist_ok=True)
    for stale in ("solution.json", "error.txt", "trace.csv"):
        (folder / stale).unlink(missing_ok=True)
    try:
        _perform(spec, folder, rec)
        rec["status"] = "ok"
    except KeyboardInterrupt:
        raise
    except Exception as e:  # noqa: BLE001 - one run never crashes the sweep
        rec["status"] = "error"
        rec["error"] = _error_message(e)
        (folder / "error.txt").write_text(traceback.format_exc())
    rec["finished"] = now_iso()
    rec["wall_s"] = time.perf_counter() - t0
    write_record(folder / "result.json", rec)
    return rec


def _error_message(e: BaseException) -> str:

    text = str(e) or repr(e)
    return text if isinstance(e, DrakeBpoError) else f"{type(e).__name__}: {text}"


def _perform(spec: RunSpec, folder: Path, rec: dict) -> None:
    """The run itself (``drake_bpo.run.task_run.run_task``), its figures into ``rec``."""
    from drake_bpo.optimizers.base import optimizer_class
    from drake_bpo.model.task import load_task

    load_plugins()
    # import every optimizer module now (skopt alone costs ~1 s CPU), before the budget starts counting
    optimizer_class(spec.optimizer)
    task = load_task(spec.task_file)
    rec["task_id"], rec["task_set"] = task.id, task_set(task)
    task.require_supported()
    config = spec.config()
    rec["config"] = json.dumps(config.to_json(), sort_keys=True)
    run = run_task(task, folder, config)
    if run.result.stopped == "interrupted":
        raise KeyboardInterrupt
    if run.result.stopped == "unreachable":  # the precheck: no base reaches some goal, nothing was searched
        rec["unreachable"] = run.solver.precheck.reason()
    figures = run.summary(spec.failure_cost)
    rec.update({k: figures[k] for k in ("success", "stopped", "n_evals", "cpu_s", "best_cost", "best_eval",
                                        "best_cpu_s", "first_success_cpu_s", "valid")})
    if figures["best_params"] is not None:
        rec["best_params"] = " ".join(f"{v:.9g}" for v in figures["best_params"])
    if run.report is not None:
        rec["invalid_reasons"] = "; ".join(figures["invalid_reasons"])


def _trace_summary(rows: list[dict], failure_cost: float) -> dict[str, Any]:
    """n_evals, first success, best evaluation from trace rows (as dicts, from a run or a trace.csv)."""
    from drake_bpo.optimizers.base import best_row

    out: dict[str, Any] = {"n_evals": len(rows)}
    succ = [r for r in rows if r["success"]]
    best = best_row(rows)  # the one rule: any success beats every failure
    if succ:
        out.update({"success": True, "best_cost": float(best["cost"]),
                    "first_success_cpu_s": float(succ[0]["cpu_time"])})
    else:
        out.update({"success": False, "best_cost": failure_cost})
    if best is not None:
        out.update({"best_eval": int(best["eval"]), "best_cpu_s": float(best["cpu_time"])})
        params = best["params"]
        out["best_params"] = params if isinstance(params, str) else " ".join(f"{v:.9g}" for v in params)
    if rows:
        out["cpu_s"] = float(rows[-1]["cpu_time"])
    return out


def failed_record(spec: RunSpec, out_dir: Path, status: str, error: str, *, exitcode: int | None = None,
                   started: str | None = None, wall_s: float = math.nan, local: bool = True) -> dict:
    """The record the runner writes for a run that could not write its own (crashed, timed out); what the
    run's trace.csv holds so far goes into it (evaluations, best cost, first success)."""
    rec = _base_record(spec)
    rec.update({"status": status, "error": error, "exitcode": exitcode, "started": started, "pid": None,
                "finished": now_iso(), "wall_s": wall_s})
    if not local:
        rec["hostname"] = None  # the Ray node that ran it is not known here
    from drake_bpo.run.task_run import read_trace

    rows = read_trace(run_dir(out_dir, spec.run_id) / "trace.csv", strict=False)  # a killed run's, so far
    rec.update(_trace_summary(rows, spec.failure_cost))
    rec["stopped"] = status
    return rec


def write_index(out_dir: Path, records: dict[str, dict]) -> None:
    """``OUT/index.csv``: the runs table of the records, written atomically."""
    write_atomic(Path(out_dir) / "index.csv", runs_frame(list(records.values())).to_csv(index=False))


def runs_frame(records: list[dict]):
    import pandas as pd

    frame = pd.DataFrame.from_records(records) if records else pd.DataFrame(columns=list(RUN_COLUMNS))
    cols = list(RUN_COLUMNS) + [c for c in frame.columns if c not in RUN_COLUMNS]
    return frame.reindex(columns=cols)


def load_records(out_dir: Path) -> list[dict]:
    recs = []
    for path in sorted((Path(out_dir) / "runs").glob("*/result.json")):
        try:
            recs.append(from_json(json.loads(path.read_text())))
        except (OSError, ValueError):
            continue  # a torn file cannot exist (atomic writes); a foreign one is ignored
    return recs


def load_runs(out_dir: str | Path):
    """The runs table of a results folder: one row per finished run (from the ``result.json`` files),
    columns :data:`RUN_COLUMNS`, sorted by run id."""
    frame = runs_frame(load_records(Path(out_dir)))
    return frame.sort_values("run_id", kind="stable").reset_index(drop=True)


def load_evaluations(out_dir: str | Path):
    """The evaluations table of a results folder: one row per evaluation of every finished run, the run's
    keys (:data:`EVAL_KEYS`) followed by the trace columns (``TRACE_COLUMNS``; ``params`` as a
    space-separated string)."""
    import pandas as pd

    from drake_bpo.optimizers.base import TRACE_COLUMNS

    runs = load_runs(out_dir)
    frames = []
    for rec in runs.to_dict("records"):
        path = run_dir(Path(out_dir), rec["run_id"]) / "trace.csv"
        if not path.is_file():
            continue
        try:
            tr = pd.read_csv(path, dtype={"params": str, "reason": str, "stage": str}, keep_default_na=False)
        except (pd.errors.EmptyDataError, pd.errors.ParserError):
            continue
        if tr.empty:
            continue
        tr = tr.reindex(columns=list(TRACE_COLUMNS))
        for k in reversed(EVAL_KEYS):
            tr.insert(0, k, rec[k])
        frames.append(tr)
    if not frames:
        return pd.DataFrame(columns=list(EVAL_KEYS) + list(TRACE_COLUMNS))
    return pd.concat(frames, ignore_index=True)


def summary_table(runs):
    """Per task set × optimizer × space: runs, ok runs, successes, success rate, mean best cost [s] over
    the successful runs, valid solutions."""
    import pandas as pd

    if runs.empty:
        return pd.DataFrame(columns=["task_set", "optimizer", "space", "runs", "ok", "successes", "success_rate",
                                     "mean_best_cost_s", "valid"])
    df = runs.copy()
    df["success"] = df["success"].astype(bool)
    df["is_ok"] = df["status"] == "ok"
    df["is_valid"] = df["valid"].map(lambda v: v is True or v == "True" or v == 1)
    df["cost_if_success"] = df["best_cost"].where(df["success"])
    g = df.groupby(["task_set", "optimizer", "space"], sort=True)
    out = g.agg(runs=("run_id", "size"), ok=("is_ok", "sum"), successes=("success", "sum"),
                success_rate=("success", "mean"), mean_best_cost_s=("cost_if_success", "mean"),
                valid=("is_valid", "sum")).reset_index()
    return out


def write_views(out_dir: str | Path) -> list[Path]:
    """Hook of ``drake-bpo bench --html``: static HTML views of the runs' best solutions.

    Calls ``drake_bpo.views.viz.write_bench_views(out_dir)`` and returns the pages it wrote; does nothing
    (returns []) while drake_bpo.views.viz, or that function in it, does not exist."""
    try:
        viz = importlib.import_module("drake_bpo.views.viz")
    except ModuleNotFoundError as e:
        if e.name in ("drake_bpo.views.viz",):
            return []
        raise
    fn = getattr(viz, "write_bench_views", None)
    return list(fn(Path(out_dir)) or []) if fn is not None else []
