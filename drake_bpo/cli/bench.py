"""``drake-bpo bench``: the grid tasks × optimizers × spaces × seeds (``drake_bpo.study``), its table."""

from __future__ import annotations

import math
import os
from pathlib import Path

from drake_bpo.cli.common import robot_arguments, robot_of, usage_error, usage_problem
from drake_bpo.run.config import load_solver_settings, params_for
from drake_bpo.errors import InputError
from drake_bpo.files import folder_problem
from drake_bpo.study.executors import run_grid
from drake_bpo.study.grid import (RunSpec, default_failure_cost, expand_tasks, load_plugins, parse_seeds,
                                  task_set_of_file)
from drake_bpo.study.records import STATUSES, summary_table, write_views

# the optimizers (Drake, numpy) are imported inside bench_cli: importing the CLI stays light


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
    from drake_bpo.optimizers.base import optimizer_names

    load_plugins()
    names = optimizer_names()
    prog = "drake-bpo bench"
    unknown = [o for o in args.optimizers if o not in names]
    if unknown:
        return usage_error(prog, f"unknown optimizer(s) {unknown}; choose from {names}")
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, wall_limit=args.wall_limit)
    if not problem and args.workers is not None and args.workers < 1:
        problem = f"--workers must be at least 1, but got {args.workers}"
    if not problem:
        problem = folder_problem(args.out)
    if not problem:
        try:
            seeds = parse_seeds(args.seeds)
        except InputError as e:
            problem = str(e)
    if problem:
        return usage_error(prog, problem)
    robot_of(args)  # a bad robot file fails here, once, not in every run; its assumptions said once
    tasks = expand_tasks(args.tasks)
    optimizers = list(dict.fromkeys(args.optimizers))
    spaces = list(dict.fromkeys(args.spaces))
    params = {o: params_for(args.params, o, names) for o in optimizers}  # checked: InputError names the field
    solver_settings = load_solver_settings(args.params)
    polish = {"share": args.polish, "sigma": args.polish_sigma} if getattr(args, "polish", 0) else {}
    specs = [RunSpec(t, o, sp, s, args.budget,
                     args.failure_cost if args.failure_cost is not None else default_failure_cost(task_set_of_file(t)),
                     params[o], getattr(args, "goal_order", "task"), robot_arguments(args), solver_settings, polish)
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
