"""Speed and correctness of the task solver on the BPO24 tuning tasks.

Evaluates the 70 tuning tasks (``3g_3o/0..69``) at uniformly random base positions from each task's
basePlacement box (fixed seed, one process) and prints, per stage, the median and p90 CPU time and the
share of poses that pass it; per task whether any sampled pose succeeded (tasks without a success get a
second search of up to ``--max-samples`` poses, stopped at the first success); and the validator's
verdict on every success. Also re-times the published joint path against its 9.70 s.

    python studies/bench_solver.py                 # all 70 tasks, 150 poses each
    python studies/bench_solver.py --tasks 0-9 --samples 50

Every evaluation is written as one row to ``--out`` (CSV) so the figures can be re-derived.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
SIMPLE = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot" / "3g_3o"


def parse_range(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def evaluate_task(path: Path, samples: int, max_samples: int, rng: np.random.Generator, validate_all: bool):
    from pydrake.math import RigidTransform

    from drake_bpo.pipeline.solver import STAGES, TaskSolver
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    task = load_task(path)
    solver = TaskSolver(task)
    lo, hi = task.base.position_bounds()
    rows = []
    k = 0
    found = False
    while k < samples or (not found and k < max_samples):
        X_WB = RigidTransform(rng.uniform(lo, hi))
        r = solver.evaluate(X_WB)
        row = {"task": path.stem, "sample": k, "phase": "uniform" if k < samples else "search",
               "success": r.success, "stage": r.stage, "reason": r.reason, "cost": r.cost, "cpu": r.cpu_time,
               "n_goals": len(task.goals), **{f"t_{s}": r.stage_times.get(s, np.nan) for s in STAGES},
               "motion": ";".join(f"{m}:{c}" for m, c in sorted(r.motion_methods.items()))}
        if r.success:
            found = True
            if validate_all or row["phase"] == "search" or not any(x["success"] for x in rows):
                rep = validate(task, r.to_solution(solver))
                row["valid"] = rep.valid
                row["invalid_reason"] = "; ".join(rep.reasons)
        rows.append(row)
        k += 1
    return rows


def stage_table(df: pd.DataFrame) -> str:
    from drake_bpo.pipeline.solver import STAGES

    lines = ["stage               reached   passed  pass%   median ms   p90 ms"]
    order = list(STAGES) + ["done"]
    for i, s in enumerate(STAGES):
        reached = df[df["stage"].map(lambda x: order.index(x) >= i)]
        passed = reached[reached["stage"].map(lambda x: order.index(x) > i)]
        t = reached[f"t_{s}"].dropna() * 1000
        lines.append(f"{s:18s} {len(reached):8d} {len(passed):8d} {100 * len(passed) / max(len(reached), 1):6.1f}"
                     f" {t.median() if len(t) else float('nan'):11.3f} {t.quantile(0.9) if len(t) else float('nan'):8.3f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--tasks", default="0-69", help="task numbers of 3g_3o, e.g. 0-69 or 0,5,7-9")
    ap.add_argument("--samples", type=int, default=150, help="uniform poses per task")
    ap.add_argument("--max-samples", type=int, default=1500, help="poses per task when searching for a first success")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--validate-all", action="store_true", default=True)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_solver.csv")
    args = ap.parse_args(argv)
    if not SIMPLE.is_dir():
        print(f"BPO24 tasks not found at {SIMPLE}", file=sys.stderr)
        return 1
    rng = np.random.default_rng(args.seed)
    rows = []
    t0 = time.time()
    tasks = parse_range(args.tasks)
    for n, i in enumerate(tasks):
        task_rows = evaluate_task(SIMPLE / f"{i}.json", args.samples, args.max_samples, rng, args.validate_all)
        rows += task_rows
        ok = sum(r["success"] for r in task_rows)
        print(f"[{n + 1}/{len(tasks)}] task {i}: {ok} successes in {len(task_rows)} poses "
              f"({time.time() - t0:.0f} s)", flush=True)
    df = pd.DataFrame(rows)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(args.out, index=False)

    uni = df[df["phase"] == "uniform"]
    print("\n== per stage (uniform poses) ==")
    print(stage_table(uni))
    reach_rejected = uni[uni["stage"] == "reach"]["t_reach"] * 1000
    print(f"\nreach rejection: median {reach_rejected.median():.3f} ms, p90 {reach_rejected.quantile(0.9):.3f} ms (target < 1 ms)")
    past_reach = uni[uni["stage"].isin(["ik", "collision_free_ik", "motion", "timing", "done"])]
    per_goal = (past_reach["t_ik"] + past_reach["t_collision_free_ik"]) / past_reach["n_goals"] * 1000
    print(f"IK + collision-free IK per goal (poses past reach): median {per_goal.median():.1f} ms, "
          f"p90 {per_goal.quantile(0.9):.1f} ms (target <= 20 ms)")
    ik_ok = df[df["stage"].isin(["motion", "timing", "done"])]
    motion_ok = ik_ok[ik_ok["stage"].isin(["timing", "done"])]
    print(f"motion found: {len(motion_ok)} of {len(ik_ok)} IK-feasible poses = "
          f"{100 * len(motion_ok) / max(len(ik_ok), 1):.1f}% (target >= 98%)")
    timing_ok = motion_ok[motion_ok["stage"] == "done"]
    print(f"timing found: {len(timing_ok)} of {len(motion_ok)} poses with motion")
    succ = df[df["success"]]
    full3 = succ[succ["n_goals"] == 3]["cpu"]
    print(f"full successful evaluation (3 goals): median {full3.median():.3f} s, p90 {full3.quantile(0.9):.3f} s "
          f"(target <= 0.3 s); motion methods: {succ['motion'].value_counts().to_dict()}")
    print(f"cycle time of successes: median {succ['cost'].median():.2f} s")
    per_task = df.groupby("task")["success"].any()
    print(f"feasible base found: {int(per_task.sum())} of {len(per_task)} tasks = {100 * per_task.mean():.1f}% "
          f"(target >= 95%); in the uniform phase alone: {int(uni.groupby('task')['success'].any().sum())}")
    missing = sorted(per_task[~per_task].index, key=int)
    if missing:
        print(f"  tasks without a feasible base: {missing}")
        for name in missing:
            st = df[df["task"] == name]["stage"].value_counts().to_dict()
            print(f"    {name}: stages {st}")
    checked = succ.dropna(subset=["valid"]) if "valid" in succ else succ.iloc[0:0]
    print(f"validator: {int(checked['valid'].sum())} of {len(checked)} successes valid = "
          f"{100 * checked['valid'].mean() if len(checked) else float('nan'):.1f}%")
    bad = checked[~checked["valid"].astype(bool)]
    for _, r in bad.head(5).iterrows():
        print(f"  invalid: task {r['task']} sample {r['sample']}: {r['invalid_reason']}")
    print(f"\nrows written to {args.out}; wall time {time.time() - t0:.0f} s")
    try:
        sys.path.insert(0, str(ROOT / "studies"))
        import retime_published

        print("\n== re-timed published joint path ==")
        retime_published.main()
    except Exception as e:  # the figure above stands on its own
        print(f"(re-timing the published path failed: {e})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
