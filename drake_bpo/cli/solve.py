"""``drake-bpo solve``: one optimizer on one task (``drake_bpo.run.task_run``), then the placements an
integrator acts on (``drake_bpo.run.placements``), printed and written to the output folder."""

from __future__ import annotations

import itertools
import sys
from pathlib import Path
from typing import Any

from drake_bpo.cli.common import say, usage_error, usage_problem
from drake_bpo.errors import DrakeBpoError
from drake_bpo.files import FolderLock, folder_problem, signals_deferred
from drake_bpo.run.task_run import SOLUTION_FILE, TRACE_FILE, run_task

# the modules that load Drake or numpy are imported inside the functions: the CLI imports light

#: the files ``solve`` writes into its output folder (and solution_2.json … for the alternatives)
SOLVE_FILES = ("solution.json", "trace.csv", "run.json")


def default_solve_folder(task: Path, optimizer: str, space: str, seed: int) -> Path:
    """``out/solve/<task file stem>-<optimizer>-<space>-s<seed>``: one folder per task and run setting."""
    return Path("out") / "solve" / f"{Path(task).stem}-{optimizer}-{space}-s{seed}"


def output_folder(given: Path | None, default: Path, *, overwrite: bool = False) -> tuple[Path, FolderLock] | str:
    """The folder ``solve`` writes into, created and locked (:class:`~drake_bpo.files.FolderLock`: one
    solve at a time); or the reason it cannot be used (a str).

    An explicit folder (``given``) that holds the results of an earlier run is refused unless
    ``overwrite``, and one that another solve holds raises DrakeBpoError naming its pid; the default
    folder gets a free ``-2``, ``-3``, … suffix instead, so no run destroys the results of another. The
    earlier run is looked for once the lock is held (a folder in use is refused as such; an earlier run
    may have finished meanwhile)."""
    def taken(p: Path) -> bool:
        return bool(earlier_files(p))

    def refusal(p: Path) -> str:
        return (f"--out {p}: holds the results of an earlier run ({', '.join(earlier_files(p))}); choose another "
                f"folder or add --overwrite")

    candidates = [Path(given)] if given is not None else \
        (default.with_name(f"{default.name}-{k}") if k > 1 else default for k in itertools.count(1))
    for out in candidates:
        problem = folder_problem(out)
        if problem and given is not None:
            return problem
        if problem or (given is None and taken(out) and not overwrite):  # the default moves on untouched
            continue
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            return f"--out {out}: cannot create the folder: {e.strerror or e}"
        lock = FolderLock(out, "output folder", "wait for that solve to end (or stop it), or choose another --out")
        try:
            lock.__enter__()
        except DrakeBpoError:
            if given is not None:
                raise
            continue
        if taken(out) and not overwrite:  # an earlier run finished between the look and the lock
            lock.__exit__()
            if given is not None:
                return refusal(out)
            continue
        return out, lock
    raise AssertionError("unreachable: the default candidates never end")


def earlier_files(out: Path) -> list[str]:
    """The names of the files in ``out`` that a ``solve`` writes (and so would replace): run.json,
    trace.csv, solution.json, the alternatives solution_2.json …, report.html."""
    from drake_bpo.views.report_page import REPORT_FILE

    if not out.is_dir():
        return []
    alternatives = sorted((p.name for p in out.glob("solution_*.json") if p.stem.removeprefix("solution_").isdigit()),
                          key=lambda n: int(Path(n).stem.removeprefix("solution_")))
    return [n for n in (*SOLVE_FILES, REPORT_FILE) if (out / n).is_file()] + alternatives


def clear_earlier_run(out: Path) -> list[str]:
    """Remove what an earlier ``solve`` wrote into ``out`` (:func:`earlier_files`; ``--overwrite``), so
    that the folder never mixes two runs. Returns the names removed."""
    removed = earlier_files(out)
    for name in removed:
        (out / name).unlink()
    return removed


#: solve's settings that ``--config`` may replace (the budget: a rerun on another machine may want its own)
CONFIG_OVERRIDES = {"max_evals": "max_evals", "budget": "budget_s"}


def solve_config(args, prog: str):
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


def solve_cli(args) -> int:
    """``drake-bpo solve``: see ``drake-bpo solve --help``."""
    from drake_bpo.optimizers.base import optimizer_names

    prog = "drake-bpo solve"
    names = optimizer_names()
    if args.optimizer not in names:
        return usage_error(prog, f"unknown optimizer {args.optimizer!r}; choose one of {names}")
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, seed=args.seed)
    if problem:
        return usage_error(prog, problem)
    config = solve_config(args, prog)
    if isinstance(config, str):
        return usage_error(prog, config)
    if args.config is not None:
        print(f"the run configuration of {args.config}", file=sys.stderr)
    task = config.load_task(None, args.config)
    task_file = config.task or str(task_path_of(config))
    task.require_supported()
    if getattr(args, "best_known", None) is not None:  # a bad table fails now, not after the budget
        from drake_bpo.study.best_known import read_table

        args.best_known_table = read_table(args.best_known)
    claimed = output_folder(args.out, default_solve_folder(Path(task_file), config.optimizer, config.space,
                                                           config.seed), overwrite=args.overwrite)
    if isinstance(claimed, str):
        return usage_error(prog, claimed)
    out, lock = claimed  # held from here on
    try:
        if args.overwrite:
            clear_earlier_run(out)
        return _solve_locked(args, config, task, task_file, out, prog)
    finally:
        lock.__exit__()


def _solve_locked(args, config, task, task_file: str, out: Path, prog: str) -> int:
    """``solve`` of ``config`` into its claimed folder ``out``. A signal (Ctrl-C, SIGTERM) at any stage
    leaves run.json: in the search, the run keeps its best so far; before or after it (the setup, the
    validation, the alternatives and their robustness, the report page), run.json records what was done
    and ``interrupted`` names the stage cut short (:func:`record_interrupted`)."""
    from drake_bpo.run.run_config import versions

    progress = (not args.no_progress) and sys.stderr.isatty()
    print(f"task {task.id} ({task_file}); optimizer {config.optimizer}, space {config.space}, "
          f"budget {config.budget_s:g} s CPU" + ("" if config.max_evals is None else f", at most {config.max_evals} evaluations")
          + f", seed {config.seed}, objective {config.objective}"
          + (f", the last {config.polish.share:.0%} polished" if config.polish.enabled else ""))
    # task_file absolute: view DIR and the report page find the task from any working folder
    summary: dict[str, Any] = {"task": task.id, "task_file": str(Path(task_file).resolve()),
                               "optimizer": config.optimizer, "goal_order": config.solver.goal_order,
                               "space": config.space, "seed": config.seed, "budget_s": config.budget_s,
                               "params": config.params, "objective": config.objective,
                               "robust_objective": config.robust_objective.to_json() if config.robust_objective else None,
                               **({"robot": config.robot.load_arguments()} if config.robot.urdf else {}),
                               "config": config.to_json(), "versions": versions()}
    stage = "search"
    try:
        robot = config.load_robot(args.config)
        for line in getattr(robot, "assumptions", ()):
            say(line)
        run = run_task(task, out, config, progress=progress, quiet=args.no_progress, robot=robot)
        stage = "placements"
        return _solve_report(args, config, task, task_file, run, summary, out, prog)
    except KeyboardInterrupt:
        record_interrupted(out, summary, stage)
        print(f"{prog}: interrupted during the {stage}: what was done is recorded in {out / 'run.json'}",
              file=sys.stderr)
        raise


def record_interrupted(out: Path, summary: dict[str, Any], stage: str) -> None:
    """run.json of a solve that a signal cut short in ``stage`` ("search": before the search returned, its
    setup or the validation of its best; "placements": the alternatives, their robustness or the report
    page): ``summary`` with ``interrupted`` the stage; where the search had not returned, ``stopped``
    "interrupted" and the evaluations and success that trace.csv holds."""
    from drake_bpo.run.task_run import read_trace

    summary = {**summary, "interrupted": stage}
    if "evaluations" not in summary:
        rows = read_trace(out / TRACE_FILE, strict=False)
        summary.update({"evaluations": len(rows), "stopped": "interrupted", "success": False,
                        "successes_in_trace": sum(r["success"] for r in rows)})
    write_run_json(out, summary)


def _solve_report(args, config, task, task_file: str, run, summary: dict[str, Any], out: Path, prog: str) -> int:
    """After the search: run.json, the placements (alternatives, robustness), the report page; printed."""
    result, solver = run.result, run.solver
    summary.update({"evaluations": len(result.trace), "stopped": result.stopped, "cpu_s": result.cpu_time,
                    "success": result.success})
    if result.stopped == "interrupted":
        print("interrupted: keeping the best so far", file=sys.stderr)
    no_page = f"{prog}: no report page: the run found no feasible base pose to show" if args.report else ""
    if result.stopped == "unreachable":
        summary["unreachable"] = run.unreachable
        write_run_json(out, summary)
        for line in run.unreachable:
            print(f"{prog}: {task_file}: {line}", file=sys.stderr)
        print(f"{prog}: nothing to search: no base pose can reach every goal (the reachability precheck, "
              f"{solver.precheck.cpu_time:.2f} s CPU; --no-precheck searches anyway)", file=sys.stderr)
        if no_page:
            print(no_page, file=sys.stderr)
        return 1
    if not result.success:
        write_run_json(out, summary)
        print(f"no feasible base pose found in {len(result.trace)} evaluations ({result.cpu_time:.1f} s CPU); "
              f"trace in {out / TRACE_FILE}", file=sys.stderr)
        if no_page:
            print(no_page, file=sys.stderr)
        return 1
    best, report, figures = result.best, run.report, run.summary(config.failure_cost)
    summary.update({"best_cost_s": figures["best_cost"], "best_score_s": figures["best_score"],
                    "best_eval": figures["best_eval"], "best_cpu_s": figures["best_cpu_s"],
                    "first_success_cpu_s": figures["first_success_cpu_s"], "base_params": figures["best_params"],
                    "valid": report.valid, "invalid_reasons": report.reasons})
    xyz = ", ".join(f"{v:.4f}" for v in best.X_WB.translation())
    score = f" (score {best.objective:.3f} s)" if config.objective != "plain" else ""
    polished = result.trace[figures["best_eval"]].get("phase") == "polish"
    print(f"best cycle time {best.cost:.3f} s{score}, found at evaluation {figures['best_eval'] + 1} of "
          f"{len(result.trace)}{' (in the polish)' if polished else ''} after {figures['best_cpu_s']:.1f} s CPU; "
          f"base at ({xyz}) m")
    print(f"first success after {figures['first_success_cpu_s']:.2f} s CPU; "
          f"validator: {'valid' if report.valid else 'INVALID'}")
    if getattr(args, "best_known_table", None) is not None:
        from drake_bpo.study.best_known import gap_line

        print(gap_line(args.best_known_table, task.id, config, float(best.cost)))
    write_run_json(out, summary)  # the record of the search, before the placements stage
    placements = solve_placements(config, task, solver, result, best, run.solution, report, out)
    summary.update(placements)
    write_run_json(out, summary)
    extra = "".join(f", {out / p['solution']}" for p in placements["placements"][1:] if p["solution"])
    print(f"wrote {out / SOLUTION_FILE}{extra}, {out / TRACE_FILE}, {out / 'run.json'}")
    if args.report:  # solve --report: the report page, from the files just written
        from drake_bpo.views.report_page import write_report

        print(f"wrote {write_report(out, task=task)}")
    return 0 if report.valid else 1


def write_run_json(out: Path, summary: dict[str, Any]) -> None:
    """``run.json``: the run's settings and figures (atomically: a killed solve never leaves half a file;
    with SIGINT and SIGTERM held back meanwhile: a second Ctrl-C cannot cut the record short)."""
    from drake_bpo.model.jsonio import write_json_atomic

    with signals_deferred():
        write_json_atomic(out / "run.json", summary)


def task_path_of(config) -> Path:
    """The task file of a configuration (None: the bundled example)."""
    from drake_bpo.model.generate import example_task_path

    return Path(config.task) if config.task else example_task_path()


def solve_placements(config, task, solver, result, best, solution, report, out: Path) -> dict[str, Any]:
    """``solve``'s placements (after the budget): the ``--top`` distinct best bases of the trace, the
    alternatives' solutions written and validated, the robustness of each; printed as a table, returned
    as run.json's ``placements`` and ``top`` keys."""
    from drake_bpo.run.placements import alternatives, distinct_top, placement_of, placements_table, robustness
    from drake_bpo.optimizers.space import make_space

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
