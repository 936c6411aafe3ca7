"""One optimizer run on one task, the one way every command does it (``solve``, ``bench``, ``tune``).

:func:`solve_task` builds the task solver (or reuses one), the space and the optimizer, runs the loop of
``drake_bpo.optimizers.base.run`` within a CPU-time budget and writes the trace as it grows.
:func:`run_task` does that into a run folder and then, on success, writes the best solution
(``solution.json``, CoBRA format) and validates it from scratch; its :class:`TaskRun` holds the one
summary of the run that both ``solve``'s ``run.json`` and the benchmark's records are made of — so
"best", "first success" and "valid" mean the same everywhere:

- the best evaluation is the best by the optimizer's objective (any success beats every failure, then
  the lower score; ``drake_bpo.optimizers.base.better``), the same one the run loop keeps;
- the first success is the first successful evaluation of the trace;
- valid is the validator's verdict on the written solution.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from drake_bpo.console import say
from drake_bpo.run.run_config import RunConfig, build_solver

# the optimizers, the solver and the validator (Drake, numpy) and tqdm are imported inside the functions:
# importing this module (the CLI and the benchmark's driver do) stays light

#: the files a run writes into its folder
TRACE_FILE, SOLUTION_FILE = "trace.csv", "solution.json"


class TraceWriter:
    """Appends trace rows to a CSV file as they come (so a killed run keeps what it did)."""

    def __init__(self, path: Path):
        from drake_bpo.optimizers.base import TRACE_COLUMNS

        path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(path, "w", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=list(TRACE_COLUMNS))
        self._writer.writeheader()

    def __call__(self, row: dict) -> None:
        self._writer.writerow({**row, "params": " ".join(f"{v:.9g}" for v in row["params"])})
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def read_trace(path: Path, *, strict: bool = True) -> list[dict]:
    """The rows of a trace.csv (:class:`TraceWriter`'s), typed: ``eval`` (int), ``cpu_time`` [s],
    ``cost`` [s], ``success`` (bool), ``params`` (list of floats), ``score`` [s] (the cost where an
    older trace has none), ``stage``, ``reason`` and ``phase`` (str; ``search`` where an older trace has
    none).

    ``strict``: InputError naming the file, the line and the column of the first row that cannot be
    read (a file that cannot be read at all too). Otherwise the rows up to the first unreadable one,
    which is what a run killed mid-write leaves (a torn last line), and [] for a missing file."""
    from drake_bpo.errors import InputError

    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as e:
        if not strict:
            return []
        raise InputError(path, "", f"cannot read: {e.strerror or e}") from None
    out = []
    for line, row in enumerate(rows, start=2):
        try:
            out.append(_typed_row(row))
        except KeyError as e:
            if not strict:
                break
            raise InputError(path, str(e.args[0]), "column missing") from None
        except (TypeError, ValueError, AttributeError):
            if not strict:
                break
            bad = _bad_column(row)
            raise InputError(path, f"line {line}: {bad}", f"not a number: {row.get(bad)!r}") from None
    return out


def _typed_row(row: dict) -> dict:
    cost = float(row["cost"])
    score = row.get("score")
    return {"eval": int(row["eval"]), "cpu_time": float(row["cpu_time"]), "cost": cost,
            "success": str(row["success"]).strip().lower() in ("true", "1"),
            "params": [float(v) for v in (row.get("params") or "").split()],
            "score": float(score) if score not in (None, "") else cost,
            "stage": row.get("stage") or "", "reason": row.get("reason") or "",
            "phase": row.get("phase") or "search"}


def _bad_column(row: dict) -> str:
    """The first column of ``row`` that :func:`_typed_row` cannot read (an empty or missing ``score``, as
    older traces have, is read as the cost)."""
    for key, read in (("eval", int), ("cpu_time", float), ("cost", float), ("score", float)):
        text = row.get(key)
        if key == "score" and text in (None, ""):
            continue
        try:
            read(text)
        except (TypeError, ValueError):
            return key
    return "params"


def solve_task(task, config: RunConfig, *, trace_path: Path | None = None, progress: bool = False, solver=None,
               quiet: bool = False, robot=None):
    """Run one optimizer on one task as ``config`` says (:class:`~drake_bpo.run.run_config.RunConfig`: the
    optimizer, its hyperparameters and seed, the space, the CPU budget [s] and ``max_evals``, the
    objective, the robot and the solver's options); returns (RunResult, TaskSolver).

    ``solver``: a TaskSolver of ``task`` built by :func:`~drake_bpo.run.run_config.build_solver` to reuse
    (``tune`` shares one across trials); else one is built here, with ``robot`` (already loaded from the
    configuration) or the configuration's. ``quiet``: no progress lines from building a large scene
    either. With the robust objective the run loop sees
    :class:`~drake_bpo.run.placements.RobustObjective`; the TaskSolver returned is the plain one it wraps.
    When the reachability precheck (``SolverOptions.precheck``) finds a goal no base can reach, returns
    at once, with no evaluation and ``stopped == "unreachable"`` (``solver.precheck`` says why)."""
    from drake_bpo.optimizers.base import Budget, RunResult, make_optimizer, optimizer_names, run
    from drake_bpo.run.kernels import warm_up
    from drake_bpo.model.space import make_space

    optimizer, space_name, seed = config.optimizer, config.space, config.seed
    optimizer_names()  # import the optimizer modules (skopt, pygad: ~1 s) before the budget starts
    warm_up()  # and compile (or load) the numba kernels
    if solver is None:  # decompose new mesh obstacles before the budget starts (see meshes.prepare)
        from drake_bpo.geometry.meshes import prepare

        prepare(task, say=None if quiet else say)
    budget = Budget(config.budget_s)  # the budget covers building the scene (from the mesh cache) too
    if solver is None:
        solver = build_solver(config, task, robot=robot, progress=False if quiet else None)
    if config.solver.precheck and solver.precheck is not None and not solver.precheck.feasible:
        return RunResult(optimizer, space_name, seed, None, None, [], budget.used(), "unreachable"), solver
    evaluator = solver
    if config.robust_objective is not None:
        from drake_bpo.run.placements import RobustObjective

        evaluator = RobustObjective(solver, config.robust_objective)
    space = make_space(space_name, task)
    opt = make_optimizer(optimizer, space, seed, solver.kinematics, **config.params)
    callbacks = []
    writer = TraceWriter(trace_path) if trace_path else None
    if writer:
        callbacks.append(writer)
    bar = _ProgressBar(optimizer, space_name, config.budget_s, config.failure_cost) if progress else None
    if bar is not None:
        callbacks.append(bar.tick)
    try:
        result = run(opt, evaluator, budget, on_eval=lambda row: [cb(row) for cb in callbacks],
                     max_evals=config.max_evals, polish=config.polish)
    finally:
        if writer:
            writer.close()
        if bar is not None:
            bar.close()
        opt.close()
    return result, solver


class _ProgressBar:
    """A tqdm bar over the CPU budget, with the evaluations and the best so far."""

    def __init__(self, optimizer: str, space_name: str, budget_s: float, failure_cost: float):
        from tqdm import tqdm

        self.failure_cost = failure_cost
        self.bar = tqdm(total=round(budget_s, 1), unit="s CPU", desc=f"{optimizer}/{space_name}",
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s CPU "
                                   "[{elapsed}<{remaining}] {postfix}")

    def tick(self, row: dict) -> None:
        self.bar.n = min(round(row["cpu_time"], 1), self.bar.total)
        best = row["best_cost"]
        self.bar.set_postfix_str(f"evals {row['eval'] + 1}, best {best:.2f} s"
                                 + ("" if best < self.failure_cost else " (no success yet)"))

    def close(self) -> None:
        self.bar.close()


@dataclass
class TaskRun:
    """What one run of :func:`run_task` produced.

    Attributes:
        result: the optimizer run (``drake_bpo.optimizers.base.RunResult``: best Result, trace, CPU, stop).
        solver: the task solver it used.
        solution: the best solution (written to the run folder), on success.
        report: the validator's report on ``solution``.
        unreachable: on ``stopped == "unreachable"``, the precheck's sentence per goal no base can reach.
    """

    result: Any
    solver: Any
    solution: Any = None
    report: Any = None
    unreachable: list[str] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.result.success

    def summary(self, failure_cost: float) -> dict[str, Any]:
        """The run's figures, the same for ``solve`` and ``bench``: ``success``, ``stopped``,
        ``n_evals``, ``cpu_s`` [s], ``best_cost`` [s] (the best's cycle time; the failure cost without
        a success), ``best_score`` [s] (what the optimizer minimized), ``best_eval``, ``best_cpu_s``
        [s], ``best_params`` (the best's parameter vector), ``first_success_cpu_s`` [s] (NaN without a
        success), ``valid`` (None without a solution) and ``invalid_reasons``."""
        from drake_bpo.optimizers.base import best_row as best_row_of

        res = self.result
        trace = res.trace
        first = next((r for r in trace if r["success"]), None)
        best_row = best_row_of(trace, key="score")
        out: dict[str, Any] = {
            "success": res.success, "stopped": res.stopped, "n_evals": len(trace), "cpu_s": res.cpu_time,
            "best_cost": float(res.best.cost) if res.success else float(failure_cost),
            "best_score": float(res.best.objective) if res.best is not None else float(failure_cost),
            "best_eval": None if best_row is None else int(best_row["eval"]),
            "best_cpu_s": math.nan if best_row is None else float(best_row["cpu_time"]),
            "best_params": None if res.best_params is None else [float(v) for v in res.best_params],
            "first_success_cpu_s": math.nan if first is None else float(first["cpu_time"]),
            "valid": None if self.report is None else bool(self.report.valid),
            "invalid_reasons": [] if self.report is None else list(self.report.reasons),
        }
        return out


def run_notes(config: RunConfig) -> str:
    """A solution's ``notes``: what ran."""
    return (f"drake_bpo {config.optimizer} on {config.space}, seed {config.seed}, budget {config.budget_s:g} s CPU"
            + ("" if config.max_evals is None else f", at most {config.max_evals} evaluations")
            + (f", the last {config.polish.share:.0%} polished" if config.polish.enabled else ""))


def run_task(task, folder: Path, config: RunConfig, *, notes: str | None = None, **kwargs: Any) -> TaskRun:
    """:func:`solve_task` with its trace at ``folder/trace.csv``, then, on success, the best solution
    written to ``folder/solution.json`` (its ``computation_time`` the run's CPU seconds, its notes
    ``notes`` or what ran, the run configuration whole) and validated from scratch. ``kwargs`` are
    :func:`solve_task`'s."""
    from drake_bpo.model.solution import write_solution
    from drake_bpo.pipeline.validate import validate

    folder = Path(folder)
    result, solver = solve_task(task, config, trace_path=folder / TRACE_FILE, **kwargs)
    run = TaskRun(result, solver)
    if result.stopped == "unreachable":
        run.unreachable = [g.sentence() for g in solver.precheck.unreachable]
    if result.success:
        run.solution = replace(result.best.to_solution(solver), computation_time=result.cpu_time,
                               notes=notes or run_notes(config), config=config.to_json())
        write_solution(run.solution, folder / SOLUTION_FILE)
        run.report = validate(task, run.solution, robot=solver.spec)
    return run
