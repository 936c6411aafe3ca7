"""One optimizer run on one task, as ``drake-bpo solve`` does it: solver, space, optimizer, budget,
trace written as it grows, the best solution written and validated at the end."""

from __future__ import annotations

import csv
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from drake_bpo.errors import InputError


def yaml_loader():
    """PyYAML's safe loader with YAML 1.2's floats: ``1e9`` and ``1E-3`` are numbers, not strings (YAML
    1.1, which PyYAML follows, wants a dot: ``1.0e9``)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
        list("-+0123456789."))
    return Loader


def read_yaml(path: Path) -> Any:
    """The YAML file at ``path`` (YAML 1.2 floats, see :func:`yaml_loader`); InputError naming the file
    when it cannot be read or parsed."""
    import yaml

    try:
        return yaml.load(Path(path).read_text(), Loader=yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except OSError as e:
        raise InputError(path, "", f"cannot read: {e.strerror or e}") from None
    except yaml.YAMLError as e:
        raise InputError(path, "", f"malformed YAML: {e}") from None


def load_params(path: Path | None, optimizer: str) -> dict[str, Any]:
    """Hyperparameters from a YAML file: either a flat mapping, or one keyed by optimizer name (as
    ``drake-bpo tune`` writes it: ``{optimizer: ga, params: {...}}`` also works)."""
    if path is None:
        return {}
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InputError(path, "", f"expected a mapping of hyperparameters, got {type(data).__name__}")
    if "params" in data and isinstance(data["params"], dict):
        if data.get("optimizer", optimizer) != optimizer:
            raise InputError(path, "optimizer", f"the file holds parameters for {data['optimizer']!r}, not {optimizer!r}")
        params = dict(data["params"])
    elif optimizer in data and isinstance(data[optimizer], dict):
        params = dict(data[optimizer])
    else:
        params = dict(data)
    _check_params(path, optimizer, params)
    return params


def _check_params(path: Path, optimizer: str, params: dict[str, Any]) -> None:
    """Let the optimizer's own constructor judge each key and value (unknown keys included; it checks
    them before it uses a solver), one key at a time so that the error names the field."""
    import math

    import numpy as np
    from pydrake.math import RigidTransform

    from drake_bpo.optimizers.base import optimizer_class
    from drake_bpo.space import Space

    cls = optimizer_class(optimizer)
    space = Space("xyz_rotvec", np.full(6, -math.pi), np.full(6, math.pi), RigidTransform())
    for key, value in params.items():
        try:
            opt = cls(space, 0, None, **{key: value})
        except (ValueError, TypeError) as e:
            raise InputError(path, key, str(e)) from None
        close = getattr(opt, "close", None)
        if close:
            close()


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


def solve_task(task, optimizer: str, space_name: str, budget_s: float, seed: int, *, failure_cost: float = 20.0,
               params: dict | None = None, trace_path: Path | None = None, progress: bool = False, solver=None,
               goal_order: str = "task", quiet: bool = False, objective=None, precheck: bool = True, robot=None):
    """Run one optimizer on one task; returns (RunResult, TaskSolver). ``seed`` seeds the optimizer (the
    solver has no randomness of its own); ``goal_order``: see ``SolverOptions.goal_order``; ``quiet``: no
    progress lines from building a large scene either; ``objective``: None for the cycle time, or
    :class:`~drake_bpo.placements.RobustSettings` for the robust objective (the optimizer and the run
    loop then see :class:`~drake_bpo.placements.RobustObjective`; the TaskSolver returned is the plain
    one it wraps); ``precheck``: when the reachability precheck (``drake_bpo.reachability``) finds a
    goal no base can reach, return at once, with no evaluation and ``stopped == "unreachable"``
    (``solver.precheck`` says why); False searches anyway (every base then fails at the reach stage
    unless the solver's options turn the check off); ``robot``: a robot description (a URDF robot of
    ``drake_bpo.urdf_robot``), default the study's modular robot."""
    from drake_bpo.optimizers.base import Budget, make_optimizer, optimizer_names, run
    from drake_bpo.solver import SolverOptions, TaskSolver
    from drake_bpo.space import make_space

    optimizer_names()  # import the optimizer modules (skopt, pygad: ~1 s) before the budget starts
    if solver is None:  # decompose new mesh obstacles before the budget starts (see meshes.prepare)
        from drake_bpo.meshes import prepare

        prepare(task, say=None if quiet else say)
    budget = Budget(budget_s)  # the budget covers building the scene (from the mesh cache) too
    if solver is None:
        solver = TaskSolver(task, robot, options=SolverOptions(failure_cost=failure_cost, goal_order=goal_order,
                                                        precheck=precheck),
                            progress=False if quiet else None)
    if precheck and solver.precheck is not None and not solver.precheck.feasible:
        from drake_bpo.optimizers.base import RunResult

        return RunResult(optimizer, space_name, seed, None, None, [], budget.used(), "unreachable"), solver
    evaluator = solver
    if objective is not None:
        from drake_bpo.placements import RobustObjective

        evaluator = RobustObjective(solver, objective)
    space = make_space(space_name, task)
    opt = make_optimizer(optimizer, space, seed=seed, solver=evaluator, **(params or {}))
    callbacks = []
    writer = TraceWriter(trace_path) if trace_path else None
    if writer:
        callbacks.append(writer)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(budget_s, 1), unit="s CPU", desc=f"{optimizer}/{space_name}",
                   bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s CPU [{elapsed}<{remaining}] {postfix}")

        def tick(row: dict) -> None:
            bar.n = min(round(row["cpu_time"], 1), bar.total)
            best = row["best_cost"]
            bar.set_postfix_str(f"evals {row['eval'] + 1}, best {best:.2f} s" + ("" if best < failure_cost else " (no success yet)"))

        callbacks.append(tick)
    try:
        result = run(opt, evaluator, budget, on_eval=lambda row: [cb(row) for cb in callbacks])
    finally:
        if writer:
            writer.close()
        if bar is not None:
            bar.close()
        close = getattr(opt, "close", None)
        if close:
            close()
    return result, solver


def robot_arguments(args) -> dict:
    """The :func:`drake_bpo.urdf_robot.load_robot` arguments of a command's ``--robot``, ``--tcp``,
    ``--limits`` and ``--package-path`` ({} without ``--robot``: the study's modular robot)."""
    path = getattr(args, "robot", None)
    if path is None:
        return {}
    # absolute paths: run.json and the bench's runs load the robot again from elsewhere
    return {"path": str(Path(path).resolve()), "tcp": args.tcp,
            "limits": None if args.limits is None else str(Path(args.limits).resolve()),
            "package_paths": [str(p) for p in args.package_path or []]}


def robot_of(args):
    """The robot of a command's arguments (:func:`robot_arguments`): a URDF robot, whose assumed limits
    are said on stderr, or None for the study's modular robot."""
    kw = robot_arguments(args)
    if not kw:
        return None
    from drake_bpo.urdf_robot import load_robot

    robot = load_robot(**kw)
    for line in robot.assumptions:
        say(line)
    return robot


def say(line: str) -> None:
    """A progress line on stderr, prefixed ``drake-bpo:`` (stdout is for the commands' results)."""
    print(f"drake-bpo: {line}", file=sys.stderr, flush=True)


def usage_problem(*, budget: float | None = None, failure_cost: float | None = None, seed: int | None = None,
                  wall_limit: float | None = None) -> str:
    """'' when the command-line numbers are usable, else what is wrong with the first bad one: a budget
    [s] positive and finite, a failure cost [s] positive and finite, a seed a non-negative integer, a
    wall-clock limit [s] finite and longer than the budget."""
    if budget is not None and not (math.isfinite(budget) and budget > 0):
        return f"--budget must be a positive, finite number of CPU seconds, but got {budget:g}"
    if failure_cost is not None and not (math.isfinite(failure_cost) and failure_cost > 0):
        return f"--failure-cost must be a positive, finite number of seconds, but got {failure_cost:g}"
    if seed is not None and seed < 0:
        return f"--seed must be a non-negative integer, but got {seed}"
    if wall_limit is not None:
        if not (math.isfinite(wall_limit) and wall_limit > 0):
            return f"--wall-limit must be a positive, finite number of seconds, but got {wall_limit:g}"
        if budget is not None and wall_limit <= budget:
            return (f"--wall-limit {wall_limit:g} s is not longer than the CPU budget {budget:g} s: every run "
                    f"would be killed before its budget is spent")
    return ""


#: the files ``solve`` writes into its output folder
SOLVE_FILES = ("solution.json", "trace.csv", "run.json")


def default_solve_folder(task: Path, optimizer: str, space: str, seed: int) -> Path:
    """``out/solve/<task file stem>-<optimizer>-<space>-s<seed>``: one folder per task and run setting."""
    return Path("out") / "solve" / f"{Path(task).stem}-{optimizer}-{space}-s{seed}"


def output_folder(given: Path | None, default: Path, *, overwrite: bool = False) -> Path | str:
    """The folder ``solve`` writes into, created; or the reason it cannot be used (a str).

    An explicit folder (``given``) that holds the results of an earlier run is refused unless
    ``overwrite``; the default folder gets a free ``-2``, ``-3``, … suffix instead, so no run destroys
    the results of another."""
    def taken(p: Path) -> bool:
        return p.is_dir() and any((p / f).exists() for f in SOLVE_FILES)

    if given is None:
        out, k = default, 2
        while taken(out) and not overwrite:
            out, k = default.with_name(f"{default.name}-{k}"), k + 1
    else:
        out = Path(given)
        if out.exists() and not out.is_dir():
            return f"--out {out}: is a file, not a folder"
        if taken(out) and not overwrite:
            held = ", ".join(f for f in SOLVE_FILES if (out / f).exists())
            return f"--out {out}: holds the results of an earlier run ({held}); choose another folder or add --overwrite"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return f"--out {out}: cannot create the folder: {e.strerror or e}"
    return out


def solve_cli(args) -> int:
    """``drake-bpo solve``: see ``drake-bpo solve --help``."""
    from drake_bpo.optimizers.base import optimizer_names
    from drake_bpo.solution import write_solution
    from drake_bpo.task import load_task
    from drake_bpo.validate import validate

    names = optimizer_names()
    prog = "drake-bpo solve"
    if args.optimizer not in names:
        print(f"{prog}: error: unknown optimizer {args.optimizer!r}; choose one of {names}", file=sys.stderr)
        return 2
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, seed=args.seed)
    if problem:
        print(f"{prog}: error: {problem}", file=sys.stderr)
        return 2
    if args.task is None:
        from drake_bpo.generate import example_task_path

        args.task = example_task_path()
    task = load_task(args.task)
    task.require_supported()
    params = load_params(args.params, args.optimizer)
    out = output_folder(args.out, default_solve_folder(args.task, args.optimizer, args.space, args.seed),
                        overwrite=args.overwrite)
    if isinstance(out, str):
        print(f"{prog}: error: {out}", file=sys.stderr)
        return 2
    progress = (not args.no_progress) and sys.stderr.isatty()
    objective = robust_settings(args)
    print(f"task {task.id} ({args.task}); optimizer {args.optimizer}, space {args.space}, "
          f"budget {args.budget:g} s CPU, seed {args.seed}, objective {args.objective}")
    result, solver = solve_task(task, args.optimizer, args.space, args.budget, args.seed,
                                failure_cost=args.failure_cost, params=params, trace_path=out / "trace.csv",
                                progress=progress, goal_order=args.goal_order, quiet=args.no_progress,
                                objective=objective, precheck=not args.no_precheck, robot=robot_of(args))
    robot_args = robot_arguments(args)
    summary: dict[str, Any] = {"task": task.id, "task_file": str(args.task), "optimizer": args.optimizer,
                               "goal_order": args.goal_order,
                               "space": args.space, "seed": args.seed, "budget_s": args.budget,
                               "params": params, "evaluations": len(result.trace), "stopped": result.stopped,
                               "cpu_s": result.cpu_time, "success": result.success,
                               "objective": args.objective,
                               "robust_objective": objective.to_json() if objective else None,
                               **({"robot": robot_args} if robot_args else {})}
    if result.stopped == "interrupted":
        print("interrupted: keeping the best so far", file=sys.stderr)
    if result.stopped == "unreachable":
        summary["unreachable"] = [g.sentence() for g in solver.precheck.unreachable]
        (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
        for line in summary["unreachable"]:
            print(f"{prog}: {args.task}: {line}", file=sys.stderr)
        print(f"{prog}: nothing to search: no base pose can reach every goal (the reachability precheck, "
              f"{solver.precheck.cpu_time:.2f} s CPU; --no-precheck searches anyway)", file=sys.stderr)
        return 1
    if not result.success:
        (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(f"no feasible base pose found in {len(result.trace)} evaluations ({result.cpu_time:.1f} s CPU); "
              f"trace in {out / 'trace.csv'}", file=sys.stderr)
        return 1
    from drake_bpo.optimizers.base import best_row as _best_row

    best = result.best
    first = next(r for r in result.trace if r["success"])
    best_row = _best_row(result.trace)
    notes = f"drake_bpo {args.optimizer} on {args.space}, seed {args.seed}, budget {args.budget:g} s CPU"
    solution = best.to_solution(solver)
    solution = replace(solution, computation_time=result.cpu_time, notes=notes)
    write_solution(solution, out / "solution.json")
    report = validate(task, solution, robot=solver.spec)
    summary.update({"best_cost_s": best.cost, "best_score_s": best.objective, "best_eval": best_row["eval"],
                    "best_cpu_s": best_row["cpu_time"],
                    "first_success_cpu_s": first["cpu_time"], "base_params": best_row["params"],
                    "valid": report.valid, "invalid_reasons": report.reasons})
    xyz = ", ".join(f"{v:.4f}" for v in best.X_WB.translation())
    score = f" (score {best.objective:.3f} s)" if args.objective != "plain" else ""
    print(f"best cycle time {best.cost:.3f} s{score}, found at evaluation {best_row['eval'] + 1} of {len(result.trace)} "
          f"after {best_row['cpu_time']:.1f} s CPU; base at ({xyz}) m")
    print(f"first success after {first['cpu_time']:.2f} s CPU; validator: {'valid' if report.valid else 'INVALID'}")
    placements = solve_placements(args, task, solver, result, best, solution, report, out, notes)
    summary.update(placements)
    (out / "run.json").write_text(json.dumps(summary, indent=2) + "\n")
    extra = "".join(f", {out / p['solution']}" for p in placements["placements"][1:] if p["solution"])
    print(f"wrote {out / 'solution.json'}{extra}, {out / 'trace.csv'}, {out / 'run.json'}")
    if getattr(args, "report", False):  # solve --report: the report page, from the files just written
        from drake_bpo.report_page import write_report

        print(f"wrote {write_report(out, task=task)}")
    return 0 if report.valid else 1


def robust_settings(args):
    """The robust objective's settings of ``solve``'s arguments, None for ``--objective plain``."""
    from drake_bpo.placements import RobustSettings

    if args.objective == "plain":
        return None
    return RobustSettings(probes=args.robust_probes, penalty_s=args.robust_penalty,
                          position_error_m=args.position_error, angle_error_deg=args.angle_error,
                          seed=args.robust_seed)


def solve_placements(args, task, solver, result, best, solution, report, out: Path, notes: str) -> dict[str, Any]:
    """``solve``'s placements (after the budget): the ``--top`` distinct best bases of the trace, the
    alternatives' solutions written and validated, the robustness of each; printed as a table, returned
    as run.json's ``placements`` and ``top`` keys."""
    from drake_bpo.placements import (RobustnessSettings, TopSettings, alternatives, distinct_top, placement_of,
                                      placements_table, robustness)
    from drake_bpo.space import make_space

    top = TopSettings(args.top, args.top_distance, args.top_angle)
    rows = distinct_top(result.trace, args.space, top.k, top.distance_m, top.angle_deg)
    first = placement_of(1, rows[0], best.X_WB, best.cost, best.cost)
    first.solution, first.valid, first.invalid_reasons = "solution.json", report.valid, list(report.reasons)
    found = [(first, solution)] + alternatives(task, solver, make_space(args.space, task), rows[1:], best.cost, out,
                                               notes=notes, computation_time=result.cpu_time, say=say)
    rob = RobustnessSettings(args.robust_samples, args.position_error, args.angle_error, args.robust_seed,
                             args.unchanged_margin)
    if rob.samples:
        for p, sol in found:
            if sol is None:
                continue
            say(f"robustness of placement {p.rank}: {rob.samples} mounting errors ...")
            p.robustness = robustness(task, sol, solver, samples=rob.samples, position_error=rob.position_error_m,
                                      angle_error=rob.angle_error_deg, seed=rob.seed, margin=rob.margin_m)
    placements = [p for p, _ in found]
    print(placements_table(placements, top, args.space))
    return {"placements": [p.to_json() for p in placements],
            "top": {"k": top.k, "found": len(placements), "distance_m": top.distance_m, "angle_deg": top.angle_deg}}
