"""``drake-bpo solve``: one optimizer on one task (``drake_bpo.run.task_run``), then the placements an
integrator acts on (``drake_bpo.run.placements``), printed and written to the output folder
(``drake_bpo.cli.solve_folder``).

The command line becomes a :class:`~drake_bpo.run.run_config.RunConfig` (what the run's result depends on:
:func:`solve_config`) and a :class:`SolveOutput` (where it is written and what is printed beside it);
:func:`solve` runs the one with the other."""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drake_bpo.cli.common import (at_least_zero, distance, goal_order_option, mounting_error_options, polish_options,
                                  robot_options, say, usage_error, usage_problem, whole)
from drake_bpo.cli.solve_folder import (SOLVE_FILES, clear_earlier_run, default_solve_folder, earlier_files,
                                        output_folder, record_interrupted, write_run_json)
from drake_bpo.run.task_run import SOLUTION_FILE, TRACE_FILE, run_task

if TYPE_CHECKING:  # imported where used (numpy, Drake): importing the CLI stays light
    from drake_bpo.run.run_config import RunConfig
    from drake_bpo.run.task_run import TaskRun

__all__ = ["SOLVE_FILES", "SolveOutput", "add_parser", "clear_earlier_run", "default_solve_folder", "earlier_files",
           "output_folder", "record_interrupted", "run", "solve", "solve_config", "solve_placements",
           "write_run_json"]

PROG = "drake-bpo solve"


# ---- the command line ----------------------------------------------------------------------------------
def add_parser(subparsers) -> argparse.ArgumentParser:
    """``solve [TASK] [--optimizer NAME] [--space S] [--budget S] [--seed N] [--config RUN.json] ...``."""
    from drake_bpo.run.run_config import SOLVE_SHARE

    s = subparsers.add_parser("solve", help="optimize the base pose of a task (default: the bundled example)")
    s.add_argument("task", type=Path, nargs="?", default=None, help="CoBRA task JSON (default: bundled example)")
    s.add_argument("--optimizer", default="random",
                   help="dummy, random, ga, bo, sgd, tpe or cmaes (default random)")
    s.add_argument("--space", default="xyz", choices=["xyz", "xyz_rotvec"], help="parameter space (default xyz)")
    s.add_argument("--budget", type=float, default=30.0, help="CPU-time budget [s] (default 30)")
    s.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    s.add_argument("--failure-cost", type=float, default=20.0, help="cost of a failed pose [s] (default 20)")
    s.add_argument("--params", type=Path, default=None, help="YAML file of optimizer hyperparameters")
    s.add_argument("--config", type=Path, default=None, metavar="RUN.json",
                   help="rerun the run whose configuration this file holds (a run.json, a solution, a benchmark "
                        "record): its task, robot, optimizer, seed, settings; only --max-evals and --budget may "
                        "change beside it")
    s.add_argument("--max-evals", type=whole(1), default=None, metavar="N",
                   help="stop after N evaluations (with a budget large enough, the same seed gives the same "
                        "trace, row for row)")
    s.add_argument("--out", type=Path, default=None,
                   help="output folder (default out/solve/<task>-<optimizer>-<space>-s<seed>, with a -2, -3, ... "
                        "suffix when that holds an earlier run); a folder with an earlier run's results is refused")
    s.add_argument("--overwrite", action="store_true", help="let --out replace the results of an earlier run (all "
                   "its files are removed first: solution_2.json ..., report.html too)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--no-precheck", action="store_true",
                   help="search even when the reachability precheck finds a goal that no base can reach (see "
                        "drake-bpo inspect --reach)")
    s.add_argument("--report", action="store_true", help="also write the report page DIR/report.html (as drake-bpo "
                   "view DIR does)")
    goal_order_option(s)
    polish_options(s, SOLVE_SHARE, f"default {SOLVE_SHARE:g}, tuned on the BPO24 tuning tasks")
    s.add_argument("--best-known", type=Path, default=None, metavar="FILE.csv",
                   help="a best-known table (studies/best_known.py): print the best base's gap to the best cycle "
                        "time known for the task in this space")
    placement_options(s)
    robot_options(s)
    s.set_defaults(func=run)
    return s


def placement_options(s: argparse.ArgumentParser) -> None:
    """--top, --robust-*, --objective: the run's ``TopSettings``, ``RobustnessSettings`` and robust
    objective (drake_bpo.run.placements)."""
    from drake_bpo.run import placements as pl

    s.add_argument("--top", type=whole(1, pl.MAX_TOP), default=pl.TOP_K, metavar="K",
                   help=f"report the K best pairwise distinct bases of the run, solution_2.json ... for the "
                        f"alternatives (default {pl.TOP_K}; 1: the best only; at most {pl.MAX_TOP})")
    s.add_argument("--top-distance", type=distance, default=pl.TOP_DISTANCE_M, metavar="M",
                   help=f"distinct: positions at least M m apart (default {pl.TOP_DISTANCE_M:g}) ...")
    s.add_argument("--top-angle", type=at_least_zero("deg"), default=pl.TOP_ANGLE_DEG, metavar="DEG",
                   help=f"... or, in space xyz_rotvec, rotations at least DEG deg apart (default {pl.TOP_ANGLE_DEG:g})")
    s.add_argument("--robust-samples", type=whole(0, pl.MAX_ROBUST_SAMPLES), default=pl.ROBUST_SAMPLES, metavar="N",
                   help=f"mounting errors to check each reported base at, after the budget (default "
                        f"{pl.ROBUST_SAMPLES}; 0: no robustness check; at most {pl.MAX_ROBUST_SAMPLES})")
    mounting_error_options(s)
    s.add_argument("--robust-seed", type=whole(0), default=pl.ROBUST_SEED, metavar="S",
                   help=f"seed of the mounting errors and of the robust objective's probes (default {pl.ROBUST_SEED})")
    s.add_argument("--unchanged-margin", type=distance, default=0.0, metavar="M",
                   help="clearance [m] the unchanged trajectory must keep at a mounting error (default 0: contact)")
    s.add_argument("--objective", choices=["plain", "robust"], default="plain",
                   help="plain: the cycle time (default); robust: the cycle time plus --robust-penalty times "
                        "the share of --robust-probes mounting errors at which the solver fails")
    s.add_argument("--robust-probes", type=whole(1, pl.MAX_ROBUST_PROBES), default=pl.ROBUST_PROBES, metavar="M",
                   help=f"robust objective: mounting errors per successful candidate, counted in the budget "
                        f"(default {pl.ROBUST_PROBES}; at most {pl.MAX_ROBUST_PROBES})")
    s.add_argument("--robust-penalty", type=at_least_zero("s"), default=pl.ROBUST_PENALTY_S, metavar="S",
                   help=f"robust objective: seconds added when every probe fails (default {pl.ROBUST_PENALTY_S:g})")


@dataclass(frozen=True)
class SolveOutput:
    """What ``solve`` does with a run beside its configuration: nothing here changes the run's result.

    Attributes:
        folder: ``--out``; None: :func:`~drake_bpo.cli.solve_folder.default_solve_folder`, suffixed
            ``-2``, ``-3``, … past earlier runs.
        overwrite: replace (remove first) an earlier run's files in ``folder``.
        progress: show the progress bar (on a terminal) and the optimizer's own output.
        report_page: also write the folder's report page (``--report``).
        best_known: a best-known table (CSV) to print the best base's gap to.
        config_file: the file the configuration was read from (``--config``), named in messages.
    """

    folder: Path | None = None
    overwrite: bool = False
    progress: bool = True
    report_page: bool = False
    best_known: Path | None = None
    config_file: Path | None = None

    @classmethod
    def of_args(cls, args: argparse.Namespace) -> "SolveOutput":
        return cls(args.out, args.overwrite, not args.no_progress, args.report, getattr(args, "best_known", None),
                   args.config)


#: solve's settings that ``--config`` may replace (the budget: a rerun on another machine may want its own)
CONFIG_OVERRIDES = {"max_evals": "max_evals", "budget": "budget_s"}


def run(args: argparse.Namespace) -> int:
    """``drake-bpo solve``: see ``drake-bpo solve --help``. Exit status 0 when the best base is valid, 1
    when none was found or it is invalid, 2 for a bad argument."""
    from drake_bpo.optimizers.base import optimizer_names

    names = optimizer_names()
    if args.optimizer not in names:
        return usage_error(PROG, f"unknown optimizer {args.optimizer!r}; choose one of {names}")
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, seed=args.seed)
    if problem:
        return usage_error(PROG, problem)
    config = solve_config(args)
    if isinstance(config, str):
        return usage_error(PROG, config)
    return solve(config, SolveOutput.of_args(args))


#: the old name of :func:`run`
solve_cli = run


def solve_config(args: argparse.Namespace, prog: str = PROG) -> "RunConfig | str":
    """The run configuration of ``solve``'s arguments (``drake_bpo.run.run_config.from_args``), or of
    ``--config FILE`` with ``--max-evals`` and ``--budget`` given beside it; a str saying what is wrong
    with the command line (another setting given beside ``--config``)."""
    from dataclasses import replace

    from drake_bpo.run.run_config import from_args, load_run_config

    if args.config is None:
        return from_args(args).check(args.params)
    given = getattr(args, "given", set())
    clash = sorted(given - {"config", "task", "out", "overwrite", "no_progress", "report", "best_known",
                            *CONFIG_OVERRIDES})
    if clash:
        flags = ", ".join("--" + name.replace("_", "-") for name in clash)
        return f"{flags}: set by the run configuration of --config {args.config} (only --max-evals and --budget " \
               f"may change beside it; edit a copy of the file for more)"
    config = load_run_config(args.config)
    changes = {attr: getattr(args, name) for name, attr in CONFIG_OVERRIDES.items() if name in given}
    if args.task is not None:
        changes["task"] = str(Path(args.task).resolve())
    return replace(config, **changes).check(args.config)


# ---- the run -------------------------------------------------------------------------------------------
def solve(config: "RunConfig", output: SolveOutput) -> int:
    """Run ``config`` into its output folder (claimed and locked meanwhile), then its placements; the
    command's exit status (2: the folder cannot be used)."""
    if output.config_file is not None:
        print(f"the run configuration of {output.config_file}", file=sys.stderr)
    task = config.load_task(None, output.config_file)
    task_file = config.task or str(task_path_of(config))
    task.require_supported()
    table = None
    if output.best_known is not None:  # a bad table fails now, not after the budget
        from drake_bpo.study.best_known import read_table

        table = read_table(output.best_known)
    claimed = output_folder(output.folder, default_solve_folder(Path(task_file), config.optimizer, config.space,
                                                                config.seed), overwrite=output.overwrite)
    if isinstance(claimed, str):
        return usage_error(PROG, claimed)
    out, lock = claimed  # held from here on
    try:
        if output.overwrite:
            clear_earlier_run(out)
        return _solve_locked(config, output, task, task_file, out, table)
    finally:
        lock.__exit__()


def _solve_locked(config: "RunConfig", output: SolveOutput, task, task_file: str, out: Path, table) -> int:
    """``solve`` of ``config`` into its claimed folder ``out``. A signal (Ctrl-C, SIGTERM) at any stage
    leaves run.json: in the search, the run keeps its best so far; before or after it (the setup, the
    validation, the alternatives and their robustness, the report page), run.json records what was done
    and ``interrupted`` names the stage cut short (:func:`record_interrupted`)."""
    print(_run_line(config, task, task_file))
    summary = _run_summary(config, task, task_file)
    stage = "search"
    try:
        robot = config.load_robot(output.config_file)
        for line in getattr(robot, "assumptions", ()):
            say(line)
        run = run_task(task, out, config, progress=output.progress and sys.stderr.isatty(),
                       quiet=not output.progress, robot=robot)
        stage = "placements"
        return _solve_report(config, output, task, task_file, run, summary, out, table)
    except KeyboardInterrupt:
        record_interrupted(out, summary, stage)
        print(f"{PROG}: interrupted during the {stage}: what was done is recorded in {out / 'run.json'}",
              file=sys.stderr)
        raise


def _run_line(config: "RunConfig", task, task_file: str) -> str:
    """The line ``solve`` starts with: the task, the optimizer and the run's settings."""
    evals = "" if config.max_evals is None else f", at most {config.max_evals} evaluations"
    polish = f", the last {config.polish.share:.0%} polished" if config.polish.enabled else ""
    return (f"task {task.id} ({task_file}); optimizer {config.optimizer}, space {config.space}, "
            f"budget {config.budget_s:g} s CPU{evals}, seed {config.seed}, objective {config.objective}{polish}")


def _run_summary(config: "RunConfig", task, task_file: str) -> dict[str, Any]:
    """run.json's settings, before the search: the task, the configuration whole and the versions."""
    from drake_bpo.run.run_config import versions

    # task_file absolute: view DIR and the report page find the task from any working folder
    return {"task": task.id, "task_file": str(Path(task_file).resolve()),
            "optimizer": config.optimizer, "goal_order": config.solver.goal_order,
            "space": config.space, "seed": config.seed, "budget_s": config.budget_s,
            "params": config.params, "objective": config.objective,
            "robust_objective": config.robust_objective.to_json() if config.robust_objective else None,
            **({"robot": config.robot.load_arguments()} if config.robot.urdf else {}),
            "config": config.to_json(), "versions": versions()}


def _solve_report(config: "RunConfig", output: SolveOutput, task, task_file: str, run: "TaskRun",
                  summary: dict[str, Any], out: Path, table) -> int:
    """After the search: run.json, the placements (alternatives, robustness), the report page; printed."""
    result = run.result
    summary.update({"evaluations": len(result.trace), "stopped": result.stopped, "cpu_s": result.cpu_time,
                    "success": result.success})
    if result.stopped == "interrupted":
        print("interrupted: keeping the best so far", file=sys.stderr)
    if result.stopped == "unreachable" or not result.success:
        return _nothing_found(output, task_file, run, summary, out)
    figures = run.summary(config.failure_cost)
    summary.update(_best_record(figures, run.report))
    _say_best(config, task, run, figures, table)
    write_run_json(out, summary)  # the record of the search, before the placements stage
    placements = solve_placements(config, task, run, out)
    summary.update(placements)
    write_run_json(out, summary)
    extra = "".join(f", {out / p['solution']}" for p in placements["placements"][1:] if p["solution"])
    print(f"wrote {out / SOLUTION_FILE}{extra}, {out / TRACE_FILE}, {out / 'run.json'}")
    if output.report_page:  # solve --report: the report page, from the files just written
        from drake_bpo.views.report_page import write_report

        print(f"wrote {write_report(out, task=task)}")
    return 0 if run.report.valid else 1


def _nothing_found(output: SolveOutput, task_file: str, run: "TaskRun", summary: dict[str, Any], out: Path) -> int:
    """A search that found no feasible base (or had none to search: the precheck found an unreachable
    goal): run.json, and why on stderr; exit status 1."""
    result = run.result
    if result.stopped == "unreachable":
        summary["unreachable"] = run.unreachable
        write_run_json(out, summary)
        for line in run.unreachable:
            print(f"{PROG}: {task_file}: {line}", file=sys.stderr)
        print(f"{PROG}: nothing to search: no base pose can reach every goal (the reachability precheck, "
              f"{run.solver.precheck.cpu_time:.2f} s CPU; --no-precheck searches anyway)", file=sys.stderr)
    else:
        write_run_json(out, summary)
        print(f"no feasible base pose found in {len(result.trace)} evaluations ({result.cpu_time:.1f} s CPU); "
              f"trace in {out / TRACE_FILE}", file=sys.stderr)
    if output.report_page:
        print(f"{PROG}: no report page: the run found no feasible base pose to show", file=sys.stderr)
    return 1


def _best_record(figures: dict[str, Any], report) -> dict[str, Any]:
    """run.json's figures of a successful run's best base (``TaskRun.summary``'s) and its validation."""
    return {"best_cost_s": figures["best_cost"], "best_score_s": figures["best_score"],
            "best_eval": figures["best_eval"], "best_cpu_s": figures["best_cpu_s"],
            "first_success_cpu_s": figures["first_success_cpu_s"], "base_params": figures["best_params"],
            "valid": report.valid, "invalid_reasons": report.reasons}


def _say_best(config: "RunConfig", task, run: "TaskRun", figures: dict[str, Any], table) -> None:
    """Print the best base of a successful run: its cycle time [s], where (base origin in world W [m]) and
    when it was found, the validator's verdict, and the gap to ``table``'s best known."""
    result = run.result
    best = result.best
    xyz = ", ".join(f"{v:.4f}" for v in best.X_WB.translation())
    score = f" (score {best.objective:.3f} s)" if config.objective != "plain" else ""
    polished = result.trace[figures["best_eval"]].get("phase") == "polish"
    print(f"best cycle time {best.cost:.3f} s{score}, found at evaluation {figures['best_eval'] + 1} of "
          f"{len(result.trace)}{' (in the polish)' if polished else ''} after {figures['best_cpu_s']:.1f} s CPU; "
          f"base at ({xyz}) m")
    print(f"first success after {figures['first_success_cpu_s']:.2f} s CPU; "
          f"validator: {'valid' if run.report.valid else 'INVALID'}")
    if table is not None:
        from drake_bpo.study.best_known import gap_line

        print(gap_line(table, task.id, config, float(best.cost)))


def task_path_of(config: "RunConfig") -> Path:
    """The task file of a configuration (None: the bundled example)."""
    from drake_bpo.model.generate import example_task_path

    return Path(config.task) if config.task else example_task_path()


# ---- the placements ------------------------------------------------------------------------------------
def solve_placements(config: "RunConfig", task, run: "TaskRun", out: Path) -> dict[str, Any]:
    """``solve``'s placements (after the budget) of a successful ``run`` of ``config`` (its ``top`` and
    ``robustness`` sections): the ``top.k`` distinct best bases of the trace, the alternatives' solutions
    written into ``out`` and validated, the robustness of each; printed as a table, returned as
    run.json's ``placements`` and ``top`` keys."""
    from drake_bpo.run.placements import alternatives, distinct_top, placement_of, placements_table, robustness
    from drake_bpo.model.space import make_space

    result, solver, solution, report = run.result, run.solver, run.solution, run.report
    best = result.best
    top = config.top
    rows = distinct_top(result.trace, config.space, top.k, top.distance_m, top.angle_deg)
    first = placement_of(1, rows[0], best.X_WB, best.cost, best.cost)
    first.solution, first.valid, first.invalid_reasons = "solution.json", report.valid, list(report.reasons)
    found = [(first, solution)] + alternatives(task, solver, make_space(config.space, task), rows[1:], best.cost, out,
                                               notes=solution.notes, computation_time=result.cpu_time, say=say,
                                               config=solution.config)
    rob = config.robustness
    if rob.samples:
        for p, sol in found:
            if sol is None:
                continue
            say(f"robustness of placement {p.rank}: {rob.samples} mounting errors ...")
            p.robustness = robustness(task, sol, solver, samples=rob.samples, position_error=rob.position_error_m,
                                      angle_error=rob.angle_error_deg, seed=rob.seed, margin=rob.margin_m)
    placements = [p for p, _ in found]
    print(placements_table(placements, top, config.space))
    return {"placements": [p.to_json() for p in placements],
            "top": {"k": top.k, "found": len(placements), "distance_m": top.distance_m, "angle_deg": top.angle_deg}}
