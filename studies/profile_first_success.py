"""Where the CPU time to the first success goes: scene, optimizer, and each solver stage.

For each optimizer (default ``random`` and ``sgd``), space and tuning task ``3g_3o/0..9`` it runs, in a
fresh process (so first-use costs count, as in ``studies/bench_optimizers.py``), the optimizer's
ask/evaluate/tell loop until the first success and prints per optimizer and space the medians over
the tasks of:

- ``first``: CPU time [s] from the start of the budget (scene building included) to the first success;
- ``scene``: building the task solver; ``ask``: the optimizer's own work over all its asks;
- ``evals``: evaluations up to the first success; then the stage times of the successful evaluation
  (``ik``, ``collision_free_ik``, ``motion``, ``timing``) and ``failed``: CPU time of the failed
  evaluations before it.

    python studies/profile_first_success.py                       # random and sgd, both spaces
    python studies/profile_first_success.py --optimizers sgd --tasks 0-3 --seed 2

Rows go to ``--out`` (default ``out/profile_first_success.csv``), one per task × optimizer × space.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

STAGE_COLUMNS = ("ik", "collision_free_ik", "motion", "timing")


def profile_one(task_path: str, optimizer: str, space_name: str, seed: int, limit_s: float) -> dict:
    """One run until the first success (or ``limit_s`` CPU seconds), in this process."""
    import time

    from drake_bpo.optimizers.base import Budget, Evaluation, make_optimizer, optimizer_names
    from drake_bpo.pipeline.solver import SolverOptions, TaskSolver
    from drake_bpo.model.space import make_space
    from drake_bpo.study.runner import default_failure_cost, task_set_of_file
    from drake_bpo.model.task import load_task

    task = load_task(Path(task_path))
    optimizer_names()  # imports before the budget starts, as solve_task does
    budget = Budget(limit_s)
    solver = TaskSolver(task, options=SolverOptions(failure_cost=default_failure_cost(task_set_of_file(Path(task_path))),
                                                    goal_order="file"))
    space = make_space(space_name, task)
    opt = make_optimizer(optimizer, space, seed, solver.kinematics)
    row = {"task": Path(task_path).stem, "optimizer": optimizer, "space": space_name, "seed": seed,
           "scene": budget.used(), "ask": 0.0, "evals": 0, "failed": 0.0, "first": float("nan")}
    while not budget.exhausted():
        t0 = time.process_time()
        params = space.clip(opt.ask())
        row["ask"] += time.process_time() - t0
        result = solver.evaluate(space.to_pose(params), deadline=budget.deadline)
        opt.tell(params, Evaluation(result.cost, result.success, result.cpu_time))
        row["evals"] += 1
        if result.success:
            row["first"] = budget.used()
            row.update({k: result.stage_times.get(k, 0.0) for k in STAGE_COLUMNS})
            break
        row["failed"] += result.cpu_time
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="0-9", help="tuning-task indices (default 0-9)")
    ap.add_argument("--optimizers", nargs="+", default=["random", "sgd"])
    ap.add_argument("--spaces", nargs="+", default=["xyz", "xyz_rotvec"], choices=["xyz", "xyz_rotvec"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--limit", type=float, default=10.0, help="CPU seconds per run before giving up (default 10)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/profile_first_success.csv"))
    ap.add_argument("--one", nargs=4, metavar=("TASK", "OPTIMIZER", "SPACE", "SEED"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(profile_one(args.one[0], args.one[1], args.one[2], int(args.one[3]), args.limit)))
        return 0

    import pandas as pd

    from bench_optimizers import resolve_tasks

    tasks = resolve_tasks([args.tasks])
    jobs = [(str(t), o, s) for o in args.optimizers for s in args.spaces for t in tasks]

    def run(job):
        cmd = [sys.executable, __file__, "--limit", str(args.limit), "--one", *job, str(args.seed)]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
        if out.returncode != 0:
            raise RuntimeError(f"{job}: {out.stderr.strip().splitlines()[-1] if out.stderr.strip() else out.returncode}")
        return json.loads(out.stdout.strip().splitlines()[-1])

    with ThreadPoolExecutor(args.workers) as pool:
        rows = list(pool.map(run, jobs))
    d = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    d.to_csv(args.out, index=False)
    cols = ["first", "scene", "ask", "evals", "failed", *STAGE_COLUMNS]
    med = d.groupby(["optimizer", "space"])[cols].median()
    solved = d.groupby(["optimizer", "space"])["first"].count().rename("solved")
    pd.set_option("display.width", 200)
    print(f"medians over {len(tasks)} tasks (CPU s; an unsolved task is left out of its medians), seed {args.seed}")
    print(pd.concat([solved, med], axis=1).round(4).to_string())
    print(f"\nrows in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
