"""The benchmark runner: a grid of runs (task × optimizer × space × seed), each in its own process,
resumable, on a local process pool or on an existing Ray cluster.

One run is one :class:`RunSpec`; :func:`run_one` performs it in the current process and returns ONE FLAT
RECORD (:data:`RUN_COLUMNS`), whatever happens: an exception inside the run (bad task file, unsupported
task, a bug) becomes ``status='error'`` with its message; it is never raised to the sweep.
:func:`run_grid` runs many specs, each in a fresh process, and adds what a run cannot say about itself:
``status='crashed'`` (the process died without writing its result: segfault, ``os._exit``, OOM kill) and
``status='timeout'`` (it outlived the hard wall-clock limit and was killed).

Layout of a results folder ``OUT``::

    OUT/index.csv                     the runs table (all runs finished so far, rewritten after each)
    OUT/runs/<run_id>/result.json     the run's record (written last, atomically: a run is finished
                                      exactly when this file exists)
    OUT/runs/<run_id>/trace.csv       one row per evaluation (drake_bpo.optimizers.base.TRACE_COLUMNS),
                                      appended as the run goes
    OUT/runs/<run_id>/solution.json   the best solution (CoBRA format), on success
    OUT/runs/<run_id>/log.txt         the run's stdout/stderr (local mode and Ray)
    OUT/runs/<run_id>/error.txt       the traceback, for status 'error'

Resume: a spec whose ``result.json`` exists is not run again, so killing a study at any point and running
the same command again neither loses nor reruns finished runs; the half-written folders of unfinished
runs are simply redone. The run id contains a hash of the task file's content, the budget, the failure
cost and the hyperparameters, so changing any of these makes new runs beside the old ones.

Plugins: the environment variable ``DRAKE_BPO_PLUGINS`` (a comma-separated list of importable modules)
names modules that every run imports before building its optimizer, so that third-party optimizers can
register themselves (``@drake_bpo.optimizers.base.register``) and be benchmarked by name. Child processes
and Ray workers inherit it.

Nothing heavy is imported at module import: numpy, pandas, Drake and Ray load on use.
"""

from __future__ import annotations

import csv
import glob as _glob
import hashlib
import importlib
import json
import math
import os
import re
import signal
import socket
import sys
import tempfile
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable

from drake_bpo.errors import DrakeBpoError, InputError

#: environment variable: comma-separated modules every run imports first (optimizer plugins)
PLUGINS_ENV = "DRAKE_BPO_PLUGINS"
#: set in every run's process before numpy loads: one BLAS/OpenMP thread per run
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: the statuses a run can end with
STATUSES = ("ok", "error", "crashed", "timeout")
#: the columns of the runs table (one flat record per run), in order
RUN_COLUMNS = (
    "run_id", "task_id", "task_file", "task_set", "optimizer", "space", "seed", "budget_s", "failure_cost",
    "goal_order", "params", "status", "error", "success", "best_cost", "first_success_cpu_s", "best_cpu_s", "best_eval",
    "n_evals", "cpu_s", "wall_s", "stopped", "valid", "invalid_reasons", "best_params", "exitcode",
    "hostname", "pid", "started", "finished", "unreachable", "robot",
)
#: the run keys copied onto every evaluation row by :func:`load_evaluations`
EVAL_KEYS = ("run_id", "task_id", "task_set", "optimizer", "space", "seed")
#: the failure cost [s] of the study on simple tasks, and everywhere else
FAILURE_COST_SIMPLE = 20.0
FAILURE_COST_OTHER = 50.0
#: grace period [s] between SIGTERM and SIGKILL for a run past its wall-clock limit
KILL_GRACE_S = 5.0

_FLOAT_FIELDS = ("best_cost", "first_success_cpu_s", "best_cpu_s", "cpu_s", "wall_s")


# ---- specs and task sets --------------------------------------------------------------------------------
@lru_cache(maxsize=4096)
def _fingerprint_cached(path: str, mtime_ns: int, size: int) -> tuple[str, str | None]:
    data = Path(path).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    try:
        task_id = json.loads(data)["header"]["ID"]
        task_id = task_id if isinstance(task_id, str) and task_id else None
    except Exception:  # noqa: BLE001 - an unreadable task still gets an id; its run reports the error
        task_id = None
    return digest, task_id


def task_fingerprint(path: str | Path) -> tuple[str, str | None]:
    """(sha256 of the file's bytes, ``header.ID`` or None when the file cannot be read as a task);
    a missing file gives ``("missing", None)``. Cached per (path, mtime, size)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return "missing", None
    try:
        return _fingerprint_cached(str(p.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        return "unreadable", None


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "task"


@dataclass(frozen=True)
class RunSpec:
    """One benchmark run: one optimizer on one task file in one space with one seed.

    Attributes:
        task_file: the CoBRA task JSON.
        optimizer: a registered optimizer name (``dummy``, ``random``, ``ga``, ``bo``, ``sgd``, plugins).
        space: ``xyz`` or ``xyz_rotvec``.
        seed: the run's seed (optimizer and solver).
        budget_s: CPU-time budget of the run [s] (``time.process_time``).
        failure_cost: cost of a failed base pose [s].
        params: the optimizer's hyperparameters (default: its own defaults).
        goal_order: ``task`` (the solver chooses the order where the task leaves it free) or ``file``
            (always the task file's order, the study's protocol); see ``SolverOptions.goal_order``.
        robot: a URDF robot, as the arguments of :func:`drake_bpo.urdf_robot.load_robot`
            (``{"path": FILE, "tcp": ..., "limits": ..., "package_paths": [...]}``); empty: the
            study's modular robot.
    """

    task_file: Path
    optimizer: str
    space: str
    seed: int
    budget_s: float
    failure_cost: float
    params: dict = field(default_factory=dict)
    goal_order: str = "task"
    robot: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "task_file", Path(self.task_file))
        object.__setattr__(self, "robot", dict(self.robot or {}))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "budget_s", float(self.budget_s))
        object.__setattr__(self, "failure_cost", float(self.failure_cost))
        object.__setattr__(self, "params", dict(self.params or {}))
        if not self.budget_s > 0:
            raise ValueError(f"RunSpec: budget_s must be positive, but got {self.budget_s=}")
        if not self.failure_cost > 0:
            raise ValueError(f"RunSpec: failure_cost must be positive, but got {self.failure_cost=}")
        from drake_bpo.solver import GOAL_ORDERS

        if self.goal_order not in GOAL_ORDERS:
            raise ValueError(f"RunSpec: goal_order must be one of {GOAL_ORDERS}, but got {self.goal_order!r}")

    __hash__ = None  # params is a dict

    @property
    def params_json(self) -> str:
        """The hyperparameters as canonical JSON (sorted keys)."""
        return json.dumps(self.params, sort_keys=True, default=str)

    @property
    def robot_json(self) -> str:
        """The robot's arguments as canonical JSON (sorted keys)."""
        return json.dumps(self.robot, sort_keys=True, default=str)

    def load_robot(self):
        """The run's robot: a :class:`drake_bpo.urdf_robot.UrdfRobot`, or None for the modular robot."""
        if not self.robot:
            return None
        from drake_bpo.urdf_robot import load_robot

        return load_robot(**self.robot)

    @property
    def task_id(self) -> str | None:
        """``header.ID`` of the task file, or None when the file cannot be read."""
        return task_fingerprint(self.task_file)[1]

    @property
    def run_id(self) -> str:
        """``<task>__<optimizer>__<space>__s<seed>__<hash>``: readable and deterministic. ``<task>`` is the
        last two parts of the task ID (without ``variable_base*`` and ``with_torque``; the file stem when
        the file cannot be read); the 8-hex ``<hash>``
        covers the task file's content, the budget, the failure cost, the hyperparameters, the goal
        order and, for a URDF robot only (so the ids of the modular robot's runs stay as they were), the
        robot's arguments and the URDF file's content."""
        digest, task_id = task_fingerprint(self.task_file)
        if task_id:  # the last two telling parts: 3g_3o-0, Case2b-Schunk_DMU_125P_0, edge_case-oven_hard_0
            parts = [p for p in task_id.split("/") if p and not p.startswith("variable_base") and p != "with_torque"]
            name = "-".join(parts[-2:]) or task_id
        else:
            name = self.task_file.stem
        fields = [digest, repr(self.budget_s), repr(self.failure_cost), self.params_json, self.goal_order]
        if self.robot:
            fields.append(self.robot_json)
            fields.append(_file_digest(self.robot.get("path")))
        key = json.dumps(fields)
        h = hashlib.sha1(key.encode()).hexdigest()[:8]
        return f"{_slug(name)}__{_slug(self.optimizer)}__{_slug(self.space)}__s{self.seed}__{h}"


def _file_digest(path) -> str:
    """sha256 of a file's content ('' when it cannot be read)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except (OSError, TypeError):
        return ""


def task_set(task: Any) -> str:
    """The benchmark set of a task (a :class:`~drake_bpo.task.Task`, a task ID or a task file path):
    ``simple`` (``.../variable_base.../3g_3o/...``), ``hard`` (``5g_5o``), ``real`` (``Liu2020``),
    ``edge_medium`` / ``edge_hard`` (``base_opt/edge_case/*_medium_*`` / ``*_hard_*``),
    ``generated_<kind>`` (``drake_bpo/generated/<kind>/...``), else ``other``."""
    tid = str(getattr(task, "id", task)).replace("\\", "/")
    if tid.endswith(".json"):
        tid = tid[:-5]
    parts = tid.split("/")
    m = re.search(r"(?:^|/)drake_bpo/generated/([^/]+)/", tid)
    if m:
        return f"generated_{m.group(1)}"
    if "Liu2020" in parts:
        return "real"
    if "base_opt/edge_case/" in tid:
        name = parts[-1]
        if "_medium_" in f"{name}_":
            return "edge_medium"
        if "_hard_" in f"{name}_":
            return "edge_hard"
        return "other"
    if any(p.startswith("variable_base") for p in parts):
        if "3g_3o" in parts:
            return "simple"
        if "5g_5o" in parts:
            return "hard"
    return "other"


def default_failure_cost(set_name: str) -> float:
    """The study's failure cost [s] for a task set: 20 on simple (and generated_simple), 50 elsewhere."""
    return FAILURE_COST_SIMPLE if set_name in ("simple", "generated_simple") else FAILURE_COST_OTHER


def task_set_of_file(path: str | Path) -> str:
    """:func:`task_set` of a task file, from its ``header.ID`` (its path when it cannot be read)."""
    task_id = task_fingerprint(path)[1]
    return task_set(task_id if task_id else Path(path).as_posix())


def _natural_key(p: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(p))]


def expand_tasks(paths_or_globs: Iterable[str | Path]) -> list[Path]:
    """Task files from files, folders (every ``*.json`` below) and globs (``**`` allowed); unique and
    sorted (numbers in natural order: ``2.json`` before ``10.json``).

    Raises:
        InputError: an item that matches no file (naming it), or no item at all.
    """
    out: dict[str, Path] = {}
    items = list(paths_or_globs)
    if not items:
        raise InputError("--tasks", "", "no task files given")
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = [q for q in p.rglob("*.json") if q.is_file()]
        elif p.is_file():
            found = [p]
        elif _glob.has_magic(str(item)):
            found = []
            for g in _glob.glob(str(item), recursive=True):
                q = Path(g)
                found += [r for r in q.rglob("*.json") if r.is_file()] if q.is_dir() else [q] if q.is_file() else []
        else:
            found = []
        if not found:
            raise InputError(item, "", "no task file matches (expected a file, a folder with *.json files, or a glob)")
        for q in found:
            out.setdefault(str(q.resolve()), q)
    return sorted(out.values(), key=_natural_key)


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"1-5"``, ``"1,3,7"`` or a mix (``"1-3,7"``); unique, in the given order.

    Raises:
        InputError: anything else.
    """
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        if part.startswith("-") and re.fullmatch(r"-\d+", part):
            raise InputError("--seeds", "", f"seeds are non-negative integers, but got {part!r} in {text!r}")
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise InputError("--seeds", "", f"expected non-negative seeds such as 1-5 or 1,3,7, but got {text!r}")
        a, b = int(m.group(1)), int(m.group(2)) if m.group(2) is not None else int(m.group(1))
        if b < a:
            raise InputError("--seeds", "", f"empty seed range {part!r} in {text!r}")
        seeds += [s for s in range(a, b + 1) if s not in seeds]
    return seeds


def load_plugins(modules: str | None = None) -> list[str]:
    """Import the plugin modules named in ``modules`` (default: ``$DRAKE_BPO_PLUGINS``), a comma-separated
    list, so that their optimizers register themselves. Returns the module names imported."""
    text = os.environ.get(PLUGINS_ENV, "") if modules is None else modules
    names = [m.strip() for m in text.split(",") if m.strip()]
    for name in names:
        importlib.import_module(name)
    return names


# ---- one run in this process ------------------------------------------------------------------------------
def _now_iso() -> str:
    return datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds")


def _run_dir(out_dir: Path, run_id: str) -> Path:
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
    })
    return rec


def _json_safe(rec: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in rec.items()}


def _from_json(rec: dict) -> dict:
    for k in _FLOAT_FIELDS:
        if rec.get(k) is None:
            rec[k] = math.nan
    return rec


def _write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(_json_safe(data), fh, indent=1)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_result(out_dir: str | Path, run_id: str) -> dict | None:
    """The record of a finished run (its ``result.json``), or None when the run is not finished."""
    path = _run_dir(Path(out_dir), run_id) / "result.json"
    try:
        return _from_json(json.loads(path.read_text()))
    except (OSError, ValueError):
        return None


def run_one(spec: RunSpec, out_dir: str | Path) -> dict[str, Any]:
    """Perform one run in the CURRENT process and return its flat record (:data:`RUN_COLUMNS`), also
    written atomically to ``out_dir/runs/<run_id>/result.json``.

    Loads the task, runs :func:`~drake_bpo.optimizers.run.solve_task` with the trace at
    ``runs/<run_id>/trace.csv``; on success writes ``solution.json`` and validates it from scratch.
    ``cpu_s`` is the run's CPU time [s] (optimizer and solver, as the budget counts it); ``wall_s`` the
    wall-clock time [s] of the whole run including loading and validation. Any exception becomes
    ``status='error'`` with its message (the traceback goes to ``error.txt``). A KeyboardInterrupt is
    re-raised and nothing is recorded: the run is unfinished and will be redone.
    """
    out_dir = Path(out_dir)
    t0 = time.perf_counter()
    rec = _base_record(spec)
    rec["started"] = _now_iso()
    run_dir = _run_dir(out_dir, spec.run_id)
    run_dir.mkdir(parents=True, exist_ok=True)
    for stale in ("solution.json", "error.txt", "trace.csv"):
        (run_dir / stale).unlink(missing_ok=True)
    try:
        _perform(spec, run_dir, rec)
        rec["status"] = "ok"
    except KeyboardInterrupt:
        raise
    except Exception as e:  # noqa: BLE001 - one run never crashes the sweep
        rec["status"] = "error"
        rec["error"] = _error_message(e)
        (run_dir / "error.txt").write_text(traceback.format_exc())
    rec["finished"] = _now_iso()
    rec["wall_s"] = time.perf_counter() - t0
    _write_json_atomic(run_dir / "result.json", rec)
    return rec


def _error_message(e: BaseException) -> str:
    from drake_bpo.errors import DrakeBpoError

    text = str(e) or repr(e)
    return text if isinstance(e, DrakeBpoError) else f"{type(e).__name__}: {text}"


def _perform(spec: RunSpec, run_dir: Path, rec: dict) -> None:
    from dataclasses import replace

    load_plugins()
    from drake_bpo.optimizers.base import optimizer_class
    from drake_bpo.optimizers.run import solve_task
    from drake_bpo.solution import write_solution
    from drake_bpo.task import load_task
    from drake_bpo.validate import validate

    # import every optimizer module now (skopt alone costs ~1 s CPU), before the budget starts counting
    optimizer_class(spec.optimizer)
    task = load_task(spec.task_file)
    rec["task_id"], rec["task_set"] = task.id, task_set(task)
    task.require_supported()
    result, solver = solve_task(task, spec.optimizer, spec.space, spec.budget_s, spec.seed,
                                failure_cost=spec.failure_cost, params=spec.params, goal_order=spec.goal_order,
                                trace_path=run_dir / "trace.csv", robot=spec.load_robot())
    if result.stopped == "interrupted":
        raise KeyboardInterrupt
    if result.stopped == "unreachable":  # the precheck: no base reaches some goal, nothing was searched
        rec["unreachable"] = solver.precheck.reason()
    rec.update(_trace_summary(result.trace, spec.failure_cost))
    rec.update({"success": result.success, "cpu_s": result.cpu_time, "stopped": result.stopped,
                "best_cost": result.best_cost if result.success else spec.failure_cost})
    if result.best_params is not None:
        rec["best_params"] = " ".join(f"{v:.9g}" for v in result.best_params)
    if result.success:
        solution = replace(result.best.to_solution(solver), computation_time=result.cpu_time,
                           notes=f"drake_bpo {spec.optimizer} on {spec.space}, seed {spec.seed}, "
                                 f"budget {spec.budget_s:g} s CPU")
        write_solution(solution, run_dir / "solution.json")
        report = validate(task, solution, robot=solver.spec)
        rec["valid"] = bool(report.valid)
        rec["invalid_reasons"] = "; ".join(report.reasons)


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


def _read_trace_rows(path: Path) -> list[dict]:
    """The rows of a (possibly half-written) trace.csv; a torn last line is dropped."""
    rows: list[dict] = []
    try:
        with open(path, newline="") as fh:
            for r in csv.DictReader(fh):
                try:
                    rows.append({"eval": int(r["eval"]), "cpu_time": float(r["cpu_time"]), "cost": float(r["cost"]),
                                 "success": r["success"] == "True", "params": r["params"]})
                except (TypeError, ValueError, KeyError):
                    break
    except OSError:
        pass
    return rows


def _failed_record(spec: RunSpec, out_dir: Path, status: str, error: str, *, exitcode: int | None = None,
                   started: str | None = None, wall_s: float = math.nan, local: bool = True) -> dict:
    """The record the runner writes for a run that could not write its own (crashed, timed out); what the
    run's trace.csv holds so far goes into it (evaluations, best cost, first success)."""
    rec = _base_record(spec)
    rec.update({"status": status, "error": error, "exitcode": exitcode, "started": started, "pid": None,
                "finished": _now_iso(), "wall_s": wall_s})
    if not local:
        rec["hostname"] = None  # the Ray node that ran it is not known here
    rows = _read_trace_rows(_run_dir(out_dir, spec.run_id) / "trace.csv")
    rec.update(_trace_summary(rows, spec.failure_cost))
    rec["stopped"] = status
    return rec


# ---- many runs, each in its own process -------------------------------------------------------------------
def _redirect_output(run_dir: Path) -> None:
    """Send this process's stdout and stderr (file descriptors 1 and 2, so Drake's too) to log.txt."""
    run_dir.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(run_dir / "log.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to send this process SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``), so a run
    never outlives a killed driver and keeps writing into its results folder; exit at once if the parent
    is gone already. Elsewhere (no prctl) the driver's own cleanup is all there is."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:
        os._exit(1)


def _child_main(spec: RunSpec, out_dir: str, parent_pid: int | None = None) -> None:
    """Entry point of a local run process (spawned): SIGINT is left to the parent, the process dies with
    its parent, output goes to log.txt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the driver's terminate() ends a run at once
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    _redirect_output(_run_dir(Path(out_dir), spec.run_id))
    run_one(spec, out_dir)


def _ray_main(spec: RunSpec, out_dir: str) -> dict:
    """Entry point of a Ray task: one run in a fresh worker process; returns its record."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    _redirect_output(_run_dir(Path(out_dir), spec.run_id))
    rec = run_one(spec, out_dir)
    sys.stdout.flush()
    sys.stderr.flush()
    return _json_safe(rec)


class _ChildEnv:
    """Sets :data:`THREAD_ENV` in ``os.environ`` while children are spawned (they inherit it before numpy
    loads), then restores the parent's values."""

    def __enter__(self) -> None:
        self._old = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)

    def __exit__(self, *exc) -> None:
        for k, v in self._old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def default_wall_limit(budget_s: float) -> float:
    """The default hard wall-clock limit of a run [s]: 3 × its CPU budget + 120 s."""
    return 3.0 * budget_s + 120.0


def _write_index(out_dir: Path, records: dict[str, dict]) -> None:
    frame = _runs_frame(list(records.values()))
    fd, tmp = tempfile.mkstemp(prefix=".index.csv.", suffix=".tmp", dir=out_dir)
    os.close(fd)
    try:
        frame.to_csv(tmp, index=False)
        os.replace(tmp, out_dir / "index.csv")
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _runs_frame(records: list[dict]):
    import pandas as pd

    frame = pd.DataFrame.from_records(records) if records else pd.DataFrame(columns=list(RUN_COLUMNS))
    cols = list(RUN_COLUMNS) + [c for c in frame.columns if c not in RUN_COLUMNS]
    return frame.reindex(columns=cols)


class _Progress:
    """A tqdm bar with ETA on stderr when it is a terminal; otherwise one line per finished run."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.enabled = enabled
        self.total, self.done = total, done
        self.counts: dict[str, int] = {}
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", desc="bench", file=sys.stderr,
                            dynamic_ncols=True, smoothing=0.05)

    def update(self, rec: dict) -> None:
        self.done += 1
        self.counts[rec["status"]] = self.counts.get(rec["status"], 0) + 1
        if self.bar is not None:
            self.bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())), refresh=False)
            self.bar.update(1)
        elif self.enabled:
            extra = f"best {rec['best_cost']:.2f} s" if rec.get("success") else "no success"
            if rec["status"] != "ok":
                extra = (rec.get("error") or "").splitlines()[0][:120] if rec.get("error") else ""
            print(f"[{self.done}/{self.total}] {rec['run_id']}: {rec['status']}, {extra}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_grid(specs: Iterable[RunSpec], out_dir: str | Path, *, workers: int | None = None,
             ray_address: str | None = None, wall_limit: float | None = None, progress: bool = True,
             redo: Iterable[str] = ()) -> Any:
    """Run every spec, each in its own process, and return the runs table (a pandas DataFrame, one row
    per spec, in spec order; duplicate specs run once).

    Args:
        specs: the runs.
        out_dir: the results folder (see the module doc); running the same grid again resumes it.
        workers: runs at the same time (default: the CPU count; on Ray, the cluster's CPU count).
        ray_address: run on the existing Ray cluster at this address (``ray.init(address=...)``) instead
            of local processes; one remote task per run, each in a fresh worker process
            (``max_calls=1``, ``max_retries=0``). Workers write their run folders into ``out_dir``
            themselves, so ``out_dir`` must be on a filesystem shared by the driver and every node; the
            driver writes the records it receives (and crashed/timeout records) and the index. A
            cluster with token authentication (Ray >= 2.52) needs its token here, where Ray looks for
            it: ``RAY_AUTH_TOKEN``, else the file ``RAY_AUTH_TOKEN_PATH`` names, else ``~/.ray/auth_token``.
        wall_limit: hard wall-clock limit per run [s] (default :func:`default_wall_limit` of its budget);
            a run past it is killed and recorded as ``timeout``. On Ray it counts from submission; the
            driver keeps at most ``workers`` runs in flight so that a run starts when it is submitted.
        progress: show a progress bar (tqdm, on stderr when it is a terminal; else one line per run).
        redo: statuses of finished runs to run again (e.g. ``("crashed", "timeout")``); default none.
    """
    out_dir = Path(out_dir)
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    unique: dict[str, RunSpec] = {}
    for s in specs:
        unique.setdefault(s.run_id, s)
    redo = set(redo)
    bad = redo - set(STATUSES)
    if bad:
        raise ValueError(f"run_grid: redo takes statuses from {STATUSES}, but got {sorted(bad)}")
    if workers is not None and workers < 1:
        raise ValueError(f"run_grid: workers must be at least 1, but got {workers=}")
    if wall_limit is not None and not wall_limit > 0:
        raise ValueError(f"run_grid: wall_limit must be positive, but got {wall_limit=}")

    with ResultsLock(out_dir):
        return _run_grid_locked(unique, out_dir, workers, ray_address, wall_limit, progress, redo)


class ResultsLock:
    """One owner per results folder at a time: ``OUT/.lock``, held with ``flock`` while a grid runs and
    holding the owner's pid, host and start time for the message a second process gets. The kernel
    releases the lock when its owner dies however it dies (SIGKILL too), so a stale lock file is simply
    taken over. (On a network filesystem this relies on its ``flock`` support.)"""

    def __init__(self, out_dir: Path):
        self.path = Path(out_dir) / ".lock"
        self._fd: int | None = None

    def __enter__(self) -> "ResultsLock":
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                owner = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
            except (ValueError, OSError):
                owner = {}
            os.close(fd)
            who = (f"pid {owner.get('pid')} on {owner.get('host')} since {owner.get('started')}" if owner
                   else "another process")
            raise DrakeBpoError(f"{self.path.parent}: the results folder is in use by {who}; wait for that "
                                f"study to end (or stop it), or choose another --out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": _now_iso()}).encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            os.close(self._fd)  # releases the flock
            self._fd = None


def _run_grid_locked(unique: dict[str, RunSpec], out_dir: Path, workers, ray_address, wall_limit, progress,
                     redo: set) -> Any:
    records: dict[str, dict] = {r["run_id"]: r for r in _load_records(out_dir)}
    todo: deque[RunSpec] = deque()
    for rid, s in unique.items():
        rec = records.get(rid)
        if rec is None or rec.get("status") in redo:
            records.pop(rid, None)
            (_run_dir(out_dir, rid) / "result.json").unlink(missing_ok=True)
            todo.append(s)
    bar = _Progress(len(unique), len(unique) - len(todo), progress)

    def finish(rec: dict) -> None:
        records[rec["run_id"]] = rec
        _write_index(out_dir, records)
        bar.update(rec)

    try:
        if todo:
            limit = (lambda s: wall_limit) if wall_limit is not None else (lambda s: default_wall_limit(s.budget_s))
            if ray_address:
                _run_ray(todo, out_dir, workers, ray_address, limit, finish)
            else:
                _run_local(todo, out_dir, workers or os.cpu_count() or 1, limit, finish)
        _write_index(out_dir, records)
    finally:
        bar.close()
    return _runs_frame([records[rid] for rid in unique])


@dataclass
class _Running:
    spec: RunSpec
    proc: Any
    started: str
    t0: float
    deadline: float
    killed_at: float | None = None


def _run_local(todo: deque, out_dir: Path, workers: int, limit, finish) -> None:
    import multiprocessing as mp
    from multiprocessing.connection import wait

    ctx = mp.get_context("spawn")
    running: dict[str, _Running] = {}
    try:
        while todo or running:
            while todo and len(running) < workers:
                spec = todo.popleft()
                proc = ctx.Process(target=_child_main, args=(spec, str(out_dir), os.getpid()),
                                   name=f"drake_bpo run {spec.run_id}")
                with _ChildEnv():
                    proc.start()
                now = time.monotonic()
                running[spec.run_id] = _Running(spec, proc, _now_iso(), now, now + limit(spec))
            wait([r.proc.sentinel for r in running.values()], timeout=0.5)
            now = time.monotonic()
            for rid, r in list(running.items()):
                if r.proc.exitcode is not None:
                    r.proc.join()
                    del running[rid]
                    finish(_collect_local(r, out_dir, now))
                elif r.killed_at is None and now > r.deadline:
                    r.proc.terminate()
                    r.killed_at = now
                elif r.killed_at is not None and now - r.killed_at > KILL_GRACE_S:
                    r.proc.kill()
    finally:  # interrupted (Ctrl-C) or failed: leave no run behind; unfinished runs are redone next time
        for r in running.values():
            if r.proc.is_alive():
                r.proc.terminate()
        for r in running.values():
            r.proc.join(KILL_GRACE_S)
            if r.proc.is_alive():
                r.proc.kill()
                r.proc.join()


def _collect_local(r: _Running, out_dir: Path, now: float) -> dict:
    rec = read_result(out_dir, r.spec.run_id)
    if rec is not None:
        return rec
    code = r.proc.exitcode
    if r.killed_at is not None:
        limit = r.deadline - r.t0
        rec = _failed_record(r.spec, out_dir, "timeout", f"killed after the wall-clock limit of {limit:g} s",
                             exitcode=code, started=r.started, wall_s=now - r.t0)
    else:
        how = (f"killed by signal {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
               else f"exit code {code}")
        rec = _failed_record(r.spec, out_dir, "crashed", f"the run's process died without a result ({how})",
                             exitcode=code, started=r.started, wall_s=now - r.t0)
    _write_json_atomic(_run_dir(out_dir, r.spec.run_id) / "result.json", rec)
    return rec


def _run_ray(todo: deque, out_dir: Path, workers: int | None, address: str, limit, finish) -> None:
    """:func:`run_grid` on the Ray cluster at ``address``: one remote task per spec of ``todo``, at most
    ``workers`` (default: the cluster's CPUs) in flight, each cancelled ``limit(spec)`` seconds after
    its submission; ``finish`` gets every record."""
    try:
        import ray
        from ray import exceptions as rex
    except ImportError as e:
        raise RuntimeError("run_grid: ray_address given but Ray is not installed (pip install ray)") from e

    env = dict(THREAD_ENV)
    if os.environ.get(PLUGINS_ENV):
        env[PLUGINS_ENV] = os.environ[PLUGINS_ENV]
    owner = not ray.is_initialized()
    if owner:
        _connect_ray(ray, rex, address)
    try:
        remote = ray.remote(max_retries=0, max_calls=1, num_cpus=1, runtime_env={"env_vars": env})(_ray_main)
        capacity = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        running: dict[Any, _Running] = {}
        try:
            while todo or running:
                while todo and len(running) < capacity:
                    spec = todo.popleft()
                    ref = remote.remote(spec, str(out_dir))
                    now = time.monotonic()
                    running[ref] = _Running(spec, None, _now_iso(), now, now + limit(spec))
                ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
                now = time.monotonic()
                for ref in ready:
                    r = running.pop(ref)
                    finish(_collect_ray(ray, rex, ref, r, out_dir, now))
                for ref, r in running.items():
                    if r.killed_at is None and now > r.deadline:
                        ray.cancel(ref, force=True)
                        r.killed_at = now
        finally:
            for ref in running:
                ray.cancel(ref, force=True)
    finally:
        if owner:
            ray.shutdown()


#: what to do when a Ray cluster refuses this driver's authentication token (or the lack of one)
RAY_TOKEN_HELP = ("put the cluster's token (`ray get-auth-token` on its head node) in ~/.ray/auth_token, or in a "
                  "file that RAY_AUTH_TOKEN_PATH names, or in RAY_AUTH_TOKEN itself; for a cluster started with "
                  "RAY_AUTH_MODE=disabled, set RAY_AUTH_MODE=disabled here too")


def _connect_ray(ray, rex, address: str) -> None:
    """``ray.init`` to the existing cluster at ``address`` (``host:port`` of its head's GCS).

    Raises:
        DrakeBpoError: the connection failed, in one line; when the cluster uses token authentication
            and this driver has no token or the wrong one, the line says where the token goes
            (:data:`RAY_TOKEN_HELP`).
    """
    from drake_bpo.errors import DrakeBpoError

    auth_error = getattr(rex, "AuthenticationError", None)  # Ray >= 2.52: clusters with token authentication
    try:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    except Exception as e:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError...
        if auth_error is not None and isinstance(e, auth_error):
            raise DrakeBpoError(f"cannot connect to the Ray cluster at {address!r}: {_ray_auth_reason(e)}; "
                                f"{RAY_TOKEN_HELP}") from None
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise DrakeBpoError(f"cannot connect to the Ray cluster at {address!r}: {first}") from None


def _ray_auth_reason(err: Exception) -> str:
    """Ray's own reason for an ``AuthenticationError``, without the advice Ray appends to it (which names
    only the token file and the documentation) and without a final full stop."""
    text = " ".join(str(getattr(err, "message", None) or err).split())
    return text.split(" To connect to a cluster with token authentication")[0].rstrip(".") or type(err).__name__


def _collect_ray(ray, rex, ref, r: _Running, out_dir: Path, now: float) -> dict:
    path = _run_dir(out_dir, r.spec.run_id) / "result.json"
    try:
        rec = _from_json(ray.get(ref))
        if not path.exists():  # not a shared filesystem: keep the record at the driver at least
            _write_json_atomic(path, rec)
        return rec
    except Exception as e:  # noqa: BLE001 - sorted into timeout / crashed / error below
        err = e
    if r.killed_at is not None:
        status = "timeout"
        msg = f"cancelled after the wall-clock limit of {r.deadline - r.t0:g} s"
    elif isinstance(err, rex.RayTaskError) and not isinstance(err, (rex.WorkerCrashedError,)):
        status, msg = "error", f"{type(err).__name__}: {str(err).strip().splitlines()[-1] if str(err).strip() else ''}"
    else:  # WorkerCrashedError, OutOfMemoryError, NodeDiedError, LocalRayletDiedError, ObjectLostError...
        status = "crashed"
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        msg = f"the run's Ray worker died without a result ({type(err).__name__}: {first})"
    rec = _failed_record(r.spec, out_dir, status, msg, started=r.started, wall_s=now - r.t0, local=False)
    _write_json_atomic(path, rec)
    return rec


# ---- tidy loaders ----------------------------------------------------------------------------------------
def _load_records(out_dir: Path) -> list[dict]:
    recs = []
    for path in sorted((Path(out_dir) / "runs").glob("*/result.json")):
        try:
            recs.append(_from_json(json.loads(path.read_text())))
        except (OSError, ValueError):
            continue  # a torn file cannot exist (atomic writes); a foreign one is ignored
    return recs


def load_runs(out_dir: str | Path):
    """The runs table of a results folder: one row per finished run (from the ``result.json`` files),
    columns :data:`RUN_COLUMNS`, sorted by run id."""
    frame = _runs_frame(_load_records(Path(out_dir)))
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
        path = _run_dir(Path(out_dir), rec["run_id"]) / "trace.csv"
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


# ---- the bench command -----------------------------------------------------------------------------------
def write_views(out_dir: str | Path) -> list[Path]:
    """Hook of ``drake-bpo bench --html``: static HTML views of the runs' best solutions.

    Calls ``drake_bpo.viz.write_bench_views(out_dir)`` and returns the pages it wrote; does nothing
    (returns []) while drake_bpo.viz, or that function in it, does not exist."""
    try:
        viz = importlib.import_module("drake_bpo.viz")
    except ModuleNotFoundError as e:
        if e.name in ("drake_bpo.viz",):
            return []
        raise
    fn = getattr(viz, "write_bench_views", None)
    return list(fn(Path(out_dir)) or []) if fn is not None else []


def _params_for(path: Path | None, optimizer: str, names: list[str]) -> dict:
    """The hyperparameters of ``optimizer`` from ``--params``: a file keyed by optimizer name gives the
    optimizers it does not name their defaults ({}); a ``{optimizer: X, params: {...}}`` file (as
    ``drake-bpo tune`` writes it) applies to X only; a flat mapping applies to every optimizer."""
    from drake_bpo.optimizers.run import load_params, read_yaml

    if path is None:
        return {}
    data = read_yaml(path)  # raises the InputError that names the file
    if isinstance(data, dict):
        if isinstance(data.get("params"), dict) and "optimizer" in data and data["optimizer"] != optimizer:
            return {}
        keyed = any(k in names and isinstance(v, dict) for k, v in data.items())
        if keyed and not isinstance(data.get(optimizer), dict):
            return {}
    return load_params(path, optimizer)


def _fmt_table(df) -> str:
    df = df.copy()
    if "success_rate" in df:
        df["success_rate"] = df["success_rate"].map(lambda v: f"{100 * v:.0f}%")
    for c in df.columns:
        if c.endswith("_s"):
            df[c] = df[c].map(lambda v: "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}")
    return df.to_string(index=False)


def bench_cli(args) -> int:
    """``drake-bpo bench``: the grid tasks × optimizers × spaces × seeds (see ``drake-bpo bench --help``).

    Exit status 0 when every run has status ok (a run without success is still ok), 1 otherwise, 2 for a
    bad argument."""
    from drake_bpo.optimizers.base import optimizer_class, optimizer_names

    load_plugins()
    names = optimizer_names()
    prog = "drake-bpo bench"
    unknown = [o for o in args.optimizers if o not in names]
    if unknown:
        print(f"{prog}: error: unknown optimizer(s) {unknown}; choose from {names}", file=sys.stderr)
        return 2
    from drake_bpo.optimizers.run import robot_arguments, robot_of, usage_problem

    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, wall_limit=args.wall_limit)
    if not problem and args.workers is not None and args.workers < 1:
        problem = f"--workers must be at least 1, but got {args.workers}"
    if problem:
        print(f"{prog}: error: {problem}", file=sys.stderr)
        return 2
    robot_of(args)  # a bad robot file fails here, once, not in every run; its assumptions said once
    tasks = expand_tasks(args.tasks)
    seeds = parse_seeds(args.seeds)
    optimizers = list(dict.fromkeys(args.optimizers))
    spaces = list(dict.fromkeys(args.spaces))
    params = {o: _params_for(args.params, o, names) for o in optimizers}
    for o, p in params.items():
        known = optimizer_class(o).defaults
        bad = sorted(set(p) - set(known))
        if bad:
            print(f"{prog}: error: {args.params}: unknown hyperparameters {bad} for {o!r}; known: {sorted(known)}",
                  file=sys.stderr)
            return 2
    specs = [RunSpec(t, o, sp, s, args.budget,
                     args.failure_cost if args.failure_cost is not None else default_failure_cost(task_set_of_file(t)),
                     params[o], getattr(args, "goal_order", "task"), robot_arguments(args))
             for t in tasks for o in optimizers for sp in spaces for s in seeds]
    out: Path = args.out
    where = f"on Ray at {args.ray}" if args.ray else f"{args.workers or os.cpu_count()} local workers"
    print(f"{len(specs)} runs = {len(tasks)} tasks x {len(optimizers)} optimizers x {len(spaces)} spaces x "
          f"{len(seeds)} seeds; budget {args.budget:g} s CPU each; {where}; results in {out}", flush=True)
    runs = run_grid(specs, out, workers=args.workers, ray_address=args.ray, wall_limit=args.wall_limit,
                    progress=not args.no_progress, redo=tuple(getattr(args, "redo", None) or ()))
    if args.html:
        pages = write_views(out)
        if pages:
            print(f"wrote {len(pages)} HTML views")
    print()
    print(_fmt_table(summary_table(runs)))
    counts = runs["status"].value_counts().to_dict()
    print("\nstatus: " + ", ".join(f"{k} {counts[k]}" for k in STATUSES if k in counts))
    failed = runs[runs["status"] != "ok"]
    for rec in failed.head(10).to_dict("records"):
        print(f"  {rec['run_id']}: {rec['status']}: {rec['error']}")
    if len(failed) > 10:
        print(f"  ... and {len(failed) - 10} more (see {out / 'index.csv'})")
    print(f"runs table {out / 'index.csv'}; per run {out / 'runs'}/<run_id>/ (result.json, trace.csv, solution.json)")
    return 0 if failed.empty else 1
