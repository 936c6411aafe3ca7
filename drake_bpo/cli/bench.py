"""``drake-bpo bench``: the grid tasks × optimizers × spaces × seeds (``drake_bpo.study``), its table."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from drake_bpo.cli.common import (goal_order_option, polish_options, robot_arguments, robot_of, robot_options,
                                  usage_error, usage_problem)
from drake_bpo.run.config import load_solver_settings, params_for
from drake_bpo.errors import InputError
from drake_bpo.files import folder_problem
from drake_bpo.study.executors import run_grid
from drake_bpo.study.grid import (RunSpec, default_failure_cost, expand_tasks, load_plugins, parse_seeds,
                                  task_set_of_file)
from drake_bpo.study.records import STATUSES, summary_table, write_views

# the optimizers (Drake, numpy) are imported inside run: importing the CLI stays light

PROG = "drake-bpo bench"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``bench --tasks PATH_OR_GLOB... --out DIR [--optimizers NAME...] [--spaces S...] [--seeds R] ...``."""
    s = subparsers.add_parser("bench", help="run a grid task x optimizer x space x seed, resumable, locally or on Ray")
    s.add_argument("--tasks", nargs="+", required=True, metavar="PATH_OR_GLOB", help="task files, folders or globs")
    s.add_argument("--optimizers", nargs="+", default=["dummy", "random", "ga", "bo", "sgd"], metavar="NAME",
                   help="dummy, random, ga, bo, sgd, tpe, cmaes (default: the study's five, dummy to sgd)")
    s.add_argument("--spaces", nargs="+", default=["xyz", "xyz_rotvec"], choices=["xyz", "xyz_rotvec"])
    s.add_argument("--seeds", default="1-5", help="seeds, e.g. 1-5 or 1,3,7 (default 1-5)")
    s.add_argument("--budget", type=float, default=60.0, help="CPU-time budget per run [s] (default 60)")
    s.add_argument("--failure-cost", type=float, default=None,
                   help="cost of a failed pose [s] (default: 20 on simple tasks, 50 elsewhere, as in the study)")
    s.add_argument("--params", type=Path, default=None, help="YAML of hyperparameters (per optimizer name)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    s.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on an existing Ray cluster at ADDRESS (host:port of its head); a cluster with "
                   "token authentication needs its token in RAY_AUTH_TOKEN, in the file RAY_AUTH_TOKEN_PATH "
                   "names, or in ~/.ray/auth_token")
    s.add_argument("--wall-limit", type=float, default=None,
                   help="hard wall-clock limit per run [s] (default 3 x budget + 120)")
    s.add_argument("--redo", nargs="+", default=(), choices=["error", "crashed", "timeout"], metavar="STATUS",
                   help="run again the finished runs with these statuses (error, crashed, timeout)")
    s.add_argument("--html", action="store_true", help="also write a static HTML view of each best solution")
    s.add_argument("--out", type=Path, required=True, help="results folder (re-run the same command to resume)")
    s.add_argument("--no-progress", action="store_true")
    goal_order_option(s)
    polish_options(s, 0.0, "default: the optimizers as the study ran them")
    s.set_defaults(func=run)
    robot_options(s)
    return s


def _fmt_table(df) -> str:
    df = df.copy()
    if "success_rate" in df:
        df["success_rate"] = df["success_rate"].map(lambda v: f"{100 * v:.0f}%")
    for c in df.columns:
        if c.endswith("_s"):
            df[c] = df[c].map(lambda v: "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}")
    return df.to_string(index=False)


def run(args) -> int:
    """``drake-bpo bench``: the grid tasks × optimizers × spaces × seeds (see ``drake-bpo bench --help``).

    Exit status 0 when every run has status ok (a run without success is still ok), 1 otherwise, 2 for a
    bad argument."""
    from drake_bpo.optimizers.base import optimizer_names

    load_plugins()
    names = optimizer_names()
    unknown = [o for o in args.optimizers if o not in names]
    if unknown:
        return usage_error(PROG, f"unknown optimizer(s) {unknown}; choose from {names}")
    seeds = checked_seeds(args)
    if isinstance(seeds, str):
        return usage_error(PROG, seeds)
    robot_of(args)  # a bad robot file fails here, once, not in every run; its assumptions said once
    tasks = expand_tasks(args.tasks)
    optimizers = list(dict.fromkeys(args.optimizers))
    spaces = list(dict.fromkeys(args.spaces))
    specs = run_specs(args, tasks, optimizers, spaces, seeds, names)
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
    return print_outcome(runs, out)


#: the old name of :func:`run`
bench_cli = run


def checked_seeds(args) -> list[int] | str:
    """The seeds of ``--seeds``, or the first problem with the command line's numbers and ``--out`` (a str)."""
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, wall_limit=args.wall_limit)
    if not problem and args.workers is not None and args.workers < 1:
        problem = f"--workers must be at least 1, but got {args.workers}"
    if not problem:
        problem = folder_problem(args.out)
    if problem:
        return problem
    try:
        return parse_seeds(args.seeds)
    except InputError as e:
        return str(e)


def run_specs(args, tasks: list, optimizers: list[str], spaces: list[str], seeds: list[int],
              names: list[str]) -> list[RunSpec]:
    """The grid's runs, task-major; each optimizer's ``--params`` checked (InputError naming the field)."""
    params = {o: params_for(args.params, o, names) for o in optimizers}
    solver_settings = load_solver_settings(args.params)
    polish = {"share": args.polish, "sigma": args.polish_sigma} if getattr(args, "polish", 0) else {}
    return [RunSpec(t, o, sp, s, args.budget,
                    args.failure_cost if args.failure_cost is not None else default_failure_cost(task_set_of_file(t)),
                    params[o], getattr(args, "goal_order", "task"), robot_arguments(args), solver_settings, polish)
            for t in tasks for o in optimizers for sp in spaces for s in seeds]


def print_outcome(runs, out: Path) -> int:
    """The summary table, the status counts and the first failed runs of the grid; the exit status."""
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
