"""``drake-bpo tune``: Optuna tuning of one optimizer's hyperparameters (``drake_bpo.study.tune``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_bpo.cli.common import usage_error, usage_problem
from drake_bpo.files import folder_problem
from drake_bpo.study.grid import expand_tasks
from drake_bpo.study.tune import best_params, tune

# Optuna is imported inside run: importing the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``tune --optimizer NAME --tasks PATH_OR_GLOB... [--polish] [--trials N] [--budget S] ...``."""
    s = subparsers.add_parser("tune", help="tune an optimizer's hyperparameters with Optuna (TPE, median pruner)")
    s.add_argument("--optimizer", required=True, metavar="NAME",
                   help="ga, bo, sgd, tpe or cmaes; with --polish any optimizer (random, ...)")
    s.add_argument("--polish", action="store_true",
                   help="tune the polish stage the optimizer ends with (its share of the budget and its step; "
                        "the optimizer's hyperparameters at their defaults) instead of its hyperparameters; "
                        "writes OUT/best_polish_NAME.yaml")
    s.add_argument("--tasks", nargs="+", required=True, metavar="PATH_OR_GLOB")
    s.add_argument("--trials", type=int, default=20)
    s.add_argument("--budget", type=float, default=60.0, help="CPU-time budget per task and trial [s]")
    s.add_argument("--space", default="xyz", choices=["xyz", "xyz_rotvec"])
    s.add_argument("--failure-cost", type=float, default=20.0)
    s.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///OUT/optuna.db)")
    s.add_argument("--study-name", default=None)
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--out", type=Path, default=Path("out/tune"), help="folder for the study and the best YAML")
    s.set_defaults(func=run)
    return s


def run(args) -> int:
    """``drake-bpo tune``: see ``drake-bpo tune --help``."""
    import optuna

    prog = "drake-bpo tune"
    if args.trials < 1:
        return usage_error(prog, f"--trials must be at least 1, got {args.trials}")
    problem = usage_problem(budget=args.budget, failure_cost=args.failure_cost, seed=args.seed) or folder_problem(args.out)
    if problem:
        return usage_error(prog, problem)
    tasks = expand_tasks(args.tasks)  # raises InputError naming an item that matches nothing
    polish = bool(getattr(args, "polish", False))
    from drake_bpo.optimizers.base import optimizer_names
    from drake_bpo.study.tune import TUNABLE

    allowed = optimizer_names() if polish else list(TUNABLE)
    if args.optimizer not in allowed:
        return usage_error(prog, f"--optimizer {args.optimizer!r}: choose one of {allowed}"
                                 + ("" if polish else " (or --polish: any optimizer's polish stage)"))
    print(f"tuning {'the polish stage of ' if polish else ''}{args.optimizer} on {len(tasks)} tasks ({args.space}, {args.budget:g} s CPU per task, "
          f"failure cost {args.failure_cost:g} s): {args.trials} trials")
    study = tune(args.optimizer, tasks, trials=args.trials, budget_s=args.budget, space=args.space,
                 failure_cost=args.failure_cost, storage=args.storage, study_name=args.study_name,
                 seed=args.seed, out_dir=args.out, polish=polish)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    print(f"study {study.study_name!r}: {len(study.trials)} trials, {len(complete)} complete")
    if not complete:
        print("no completed trial: nothing exported", file=sys.stderr)
        return 1
    best = study.best_trial
    print(f"best value {best.value:.3f} s (mean best cost, trial {best.number}, "
          f"success rate {best.user_attrs.get('success_rate', float('nan')):.3f})")
    for k, v in best_params(study, args.optimizer).items():
        print(f"  {k}: {v}")
    print(f"wrote {Path(args.out) / f'best_{'polish_' if polish else ''}{args.optimizer}.yaml'}")
    return 0


#: the old name of :func:`run`
tune_cli = run
