"""The study's tuning protocol: tune GA, BO and Adam (sgd) with Optuna on the 70 tuning tasks.

Protocol (``../shared/bpo24/STUDY_PROTOCOL.md``): the simple tasks ``3g_3o/0..69`` in that order, TPE
sampler, median pruner on the running mean cost, objective the mean best cost [s] (failure cost 20 s),
400 trials per optimizer, a CPU budget per task and trial, one SQLite study per optimizer shared by
parallel workers. The full protocol is days of CPU; scale it down with the options:

    python studies/tune_study.py --tasks 2 --trials 2 --budget 2          # a smoke run (minutes)
    python studies/tune_study.py --optimizers sgd --trials 400 --budget 1200   # one optimizer, in full

Run the same command in several processes (or on several machines with ``--storage postgresql://...``)
to add trials to the same studies in parallel. Prints, per optimizer, the best value and parameters;
the best of each is in ``<out>/best_<optimizer>.yaml`` (``drake-bpo solve --params`` reads it).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
SIMPLE = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot" / "3g_3o"
N_TUNING = 70  # the first 70% of the 100 simple tasks
PROTOCOL_TRIALS = 400
PROTOCOL_BUDGET_S = 1200.0


def tuning_tasks(n: int) -> list[Path]:
    """The first ``n`` of the study's tuning tasks, ``3g_3o/0.json`` .. ``3g_3o/{n-1}.json``."""
    if not 1 <= n <= N_TUNING:
        raise SystemExit(f"--tasks must lie in 1..{N_TUNING}, got {n}")
    paths = [SIMPLE / f"{i}.json" for i in range(n)]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise SystemExit(f"missing tuning tasks, e.g. {missing[0]} (is ../shared/bpo24 next to the project?)")
    return paths


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--optimizers", nargs="+", default=["ga", "bo", "sgd"], choices=["ga", "bo", "sgd"])
    ap.add_argument("--tasks", type=int, default=N_TUNING, help=f"the first N tuning tasks (default {N_TUNING})")
    ap.add_argument("--trials", type=int, default=PROTOCOL_TRIALS,
                    help=f"trials this process adds per optimizer (default {PROTOCOL_TRIALS})")
    ap.add_argument("--budget", type=float, default=PROTOCOL_BUDGET_S,
                    help=f"CPU-time budget per task and trial [s] (default {PROTOCOL_BUDGET_S:g})")
    ap.add_argument("--space", default="xyz", choices=["xyz", "xyz_rotvec"])
    ap.add_argument("--failure-cost", type=float, default=20.0, help="cost of a failure [s] (default 20)")
    ap.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///OUT/optuna.db)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "tune_study")
    args = ap.parse_args(argv)

    import optuna

    from drake_bpo.study.tune import best_params, tune

    tasks = tuning_tasks(args.tasks)
    full = args.tasks == N_TUNING and args.trials >= PROTOCOL_TRIALS and args.budget >= PROTOCOL_BUDGET_S
    print(f"{'the full protocol' if full else 'a scaled-down protocol'}: {len(tasks)} tasks, {args.trials} trials, "
          f"{args.budget:g} s CPU per task and trial, space {args.space}; at most "
          f"{len(tasks) * args.trials * args.budget / 3600:.3g} h CPU per optimizer (pruning cuts it)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    summary = []
    for name in args.optimizers:
        t0 = time.perf_counter()
        study = tune(name, tasks, trials=args.trials, budget_s=args.budget, space=args.space,
                     failure_cost=args.failure_cost, storage=args.storage, seed=args.seed, out_dir=args.out,
                     study_name=f"bpo24_{name}_{args.space}_{len(tasks)}tasks_{args.budget:g}s")
        states = [t.state for t in study.trials]
        n_done = states.count(optuna.trial.TrialState.COMPLETE)
        n_pruned = states.count(optuna.trial.TrialState.PRUNED)
        wall = time.perf_counter() - t0
        if not n_done:
            print(f"{name}: no completed trial ({len(states)} trials, {n_pruned} pruned)")
            summary.append((name, None, None, len(states)))
            continue
        best = study.best_trial
        params = best_params(study, name)
        print(f"{name}: best mean cost {best.value:.3f} s (reward {-best.value:.3f}), success rate "
              f"{best.user_attrs.get('success_rate', float('nan')):.3f}, trial {best.number} of {len(states)} "
              f"({n_done} complete, {n_pruned} pruned), {wall:.0f} s wall")
        for k, v in params.items():
            print(f"    {k}: {v}")
        print(f"    -> {args.out / f'best_{name}.yaml'}")
        summary.append((name, best.value, best.user_attrs.get("success_rate"), len(states)))
    print("\noptimizer  best mean cost [s]  success rate  trials")
    for name, value, rate, n in summary:
        v = f"{value:18.3f}" if value is not None else f"{'-':>18}"
        r = f"{rate:12.3f}" if rate is not None else f"{'-':>12}"
        print(f"{name:<9}  {v}  {r}  {n:6d}")
    print("(the study's tuned scores: GA -13.52, success 0.929; BO -14.24, success 0.843 - at 1200 s and 70 tasks)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
