"""Is the cost of a base pose a function of the base? Spread, reproduction, completeness, speed, quality.

Runs on the BPO24 tuning tasks (``../shared/bpo24``: simple ``3g_3o/0..19``, hard ``5g_5o/0..9``) and
prints the figures of the issue "the cost of a base pose is a function of the base":

``spread``        per task, the first 2 successful bases among seeded uniform samples that pass the reach
                  test; at each, the cost again under 5 solver seeds (code that has seeds) or 5 times
                  (code that has none) and at 5 bases within 10 µm (uniform in a 10 µm cube);
                  (max − min)/min per base, its median over the bases, and the share of "success" bases
                  that fail on re-evaluation. Also the median CPU of a successful evaluation per goal
                  count. ``--python`` runs the same part with another checkout's interpreter (the code
                  before the change, in a ``git worktree``), so both print side by side in one run.
``complete``      at the same bases: the postures the IK finds against a 150-start random search of the
                  same pose program (new code only).
``scaling``       the solver's CPU per stage for generated tasks with 3, 5 and 10 goals (free order).
``quality``       ``drake-bpo bench`` of random and sgd (``--budget`` s CPU, seed 1, space xyz) on both
                  sets with the code before (``--python``) and after, in file order, and after in free
                  order on hard; mean best cycle time per set and the free-order gain.
``reproduce``     every ``solution.json`` of the ``quality`` runs of this code (or of the bench results
                  folder ``--runs``), evaluated again in a fresh ``drake-bpo evaluate --base-of`` process:
                  the share whose cost it reproduces to 1e-6 s, and the validator's verdicts (from the
                  runs' records).

    python studies/bench_cost.py spread complete scaling
    python studies/bench_cost.py spread --python ../old/.venv/bin/python      # the old code, same bases
    python studies/bench_cost.py quality reproduce --python ../old/.venv/bin/python --budget 60

Rows go to ``--out`` (default ``out/bench_cost``) as CSV.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
TUNING = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot"
SETS = {"simple": [TUNING / "3g_3o" / f"{i}.json" for i in range(20)],
        "hard": [TUNING / "5g_5o" / f"{i}.json" for i in range(10)]}
PERTURBATION = 1e-5  # m: the half-width of the cube of nearby bases


def _has_seeds() -> bool:
    from drake_bpo.pipeline.solver import TaskSolver

    return "rng" in inspect.signature(TaskSolver.evaluate).parameters


def _solver(task):
    from drake_bpo.pipeline.solver import TaskSolver

    return TaskSolver(task)


def _evaluate(solver, X_WB, seed: int | None = None):
    if _has_seeds():
        return solver.evaluate(X_WB, rng=np.random.default_rng(0 if seed is None else seed))
    return solver.evaluate(X_WB)


def successful_bases(path: Path, count: int = 2, tries: int = 80):
    """(solver, [(X_WB, result)]): the first ``count`` successes among seeded uniform base positions of
    the task's box that pass the reach test (the same samples for any version of the code)."""
    from pydrake.math import RigidTransform

    from drake_bpo.model.task import load_task

    task = load_task(path)
    solver = _solver(task)
    rng = np.random.default_rng(int(path.stem) + (1000 if "5g" in str(path) else 0))
    lo, hi = task.base.position_bounds()
    out, k = [], 0
    while len(out) < count and k < tries:
        X_WB = RigidTransform(rng.uniform(lo, hi))
        if solver.cheap_reject(X_WB):
            continue
        k += 1
        r = _evaluate(solver, X_WB)
        if r.success:
            out.append((X_WB, r))
    return solver, out


def part_spread(args) -> list[dict]:
    from pydrake.math import RigidTransform

    rows = []
    seeds = _has_seeds()
    for set_name, paths in SETS.items():
        for path in paths:
            solver, bases = successful_bases(path)
            for b, (X_WB, first) in enumerate(bases):
                again = [_evaluate(solver, X_WB, s) for s in range(5)]
                rng = np.random.default_rng(b)
                near = [_evaluate(solver, RigidTransform(X_WB.rotation(), X_WB.translation()
                                                         + rng.uniform(-PERTURBATION, PERTURBATION, 3)))
                        for _ in range(5)]
                costs = [first.cost] + [r.cost for r in again + near]
                rows.append({"set": set_name, "task": path.stem, "base": b, "goals": len(solver.goals),
                             "cost": first.cost, "cpu_s": first.cpu_time,
                             "costs": " ".join(f"{c:.4f}" for c in costs),
                             "spread": (max(costs) - min(costs)) / min(costs),
                             "refail": sum(not r.success for r in again + near),
                             "same_base_spread": (max(r.cost for r in [first] + again) - first.cost) / first.cost,
                             "seeds": seeds})
                print(f"{set_name} {path.stem} base {b}: {costs[0]:.3f} s, spread {rows[-1]['spread']:.2%}, "
                      f"refail {rows[-1]['refail']}", flush=True)
    return rows


def part_complete(args) -> list[dict]:
    from drake_bpo.pipeline.ik import angular_distance

    rows = []
    for set_name, paths in SETS.items():
        for path in paths[: args.complete_tasks]:
            solver, bases = successful_bases(path)
            ik, lim = solver.ik, solver.scene.limits
            lo, hi = np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi)
            rng = np.random.default_rng(int(path.stem))
            for b, (X_WB, _) in enumerate(bases):
                placed = solver.scene.at(X_WB)
                for i in range(len(solver.goals)):
                    t0 = time.process_time()
                    found, solves = ik.postures(i, placed)
                    cpu = time.process_time() - t0
                    prog = ik._program(i, False)
                    long: list[np.ndarray] = []
                    for q0 in rng.uniform(lo, hi, (150, len(lo))):
                        q = prog.solve(placed, q0)
                        if q is not None and not any(angular_distance(q, p) < ik.options.distinct for p in long):
                            long.append(q)
                    missed = sum(not any(angular_distance(q, p) < ik.options.distinct for p in found) for q in long)
                    rows.append({"set": set_name, "task": path.stem, "base": b, "goal": i, "found": len(found),
                                 "long": len(long), "missed": missed, "solves": solves, "cpu_s": cpu})
    return rows


def part_scaling(args) -> list[dict]:
    from pydrake.math import RigidTransform

    from drake_bpo.model.generate import generate_task
    from drake_bpo.model.task import load_task

    rows = []
    out = Path(args.out) / "scaling_tasks"
    out.mkdir(parents=True, exist_ok=True)
    for n in (3, 5, 10):
        for seed in range(args.scaling_tasks):
            path = out / f"g{n}_{seed}.json"
            path.write_text(json.dumps(generate_task("simple", seed, goals=n)))
            task = load_task(path)
            solver = _solver(task)
            rng = np.random.default_rng(seed)
            lo, hi = task.base.position_bounds()
            ok = k = 0
            while ok < 5 and k < 300:
                X_WB = RigidTransform(rng.uniform(lo, hi))
                if solver.cheap_reject(X_WB):
                    continue
                k += 1
                r = _evaluate(solver, X_WB)
                if r.stage in ("motion", "timing", "done"):
                    ok += r.success
                    rows.append({"goals": n, "task": seed, "success": r.success, "cpu_s": r.cpu_time,
                                 **{f"t_{s}": r.stage_times.get(s, math.nan) for s in ("ik", "collision_free_ik", "motion", "timing")}})
    return rows


def part_quality(args) -> list[dict]:
    import pandas as pd

    out = Path(args.out)
    jobs = []
    for set_name, paths in SETS.items():
        tasks = [str(p) for p in paths]
        if args.python:
            jobs.append(("before", "file", set_name, Path(args.python).parent / "drake-bpo", tasks, []))
        jobs.append(("after", "file", set_name, Path(sys.executable).parent / "drake-bpo", tasks, ["--goal-order", "file"]))
        if set_name == "hard":
            jobs.append(("after", "task", set_name, Path(sys.executable).parent / "drake-bpo", tasks, ["--goal-order", "task"]))
    rows = []
    for code, order, set_name, exe, tasks, extra in jobs:
        folder = out / f"quality_{code}_{order}_{set_name}"
        cmd = [str(exe), "bench", "--tasks", *tasks, "--optimizers", "random", "sgd", "--spaces", "xyz",
               "--seeds", "1", "--budget", str(args.budget), "--workers", str(args.workers), "--no-progress",
               "--out", str(folder), *extra]
        print(" ".join(cmd[:2]), "...", folder, flush=True)
        subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
        runs = pd.read_csv(folder / "index.csv")
        for rec in runs.to_dict("records"):
            rows.append({"code": code, "goal_order": order, "set": set_name, "optimizer": rec["optimizer"],
                         "task_file": rec["task_file"], "success": rec["success"], "best_cost": rec["best_cost"],
                         "valid": rec["valid"], "first_success_cpu_s": rec["first_success_cpu_s"],
                         "folder": str(folder), "run_id": rec["run_id"]})
    return rows


def part_reproduce(args) -> list[dict]:
    import pandas as pd

    if args.runs is not None:  # any results folder of drake-bpo bench
        from drake_bpo.study.runner import load_runs

        runs = load_runs(args.runs)
        runs = runs[runs["success"].astype(bool)].assign(folder=str(args.runs), set=runs["task_set"])
    else:
        q = Path(args.out) / "quality.csv"
        if not q.is_file():
            raise SystemExit(f"{q} is missing: run the quality part first (or give --runs)")
        runs = pd.read_csv(q)
        runs = runs[(runs["code"] == "after") & runs["success"].astype(bool)]
    rows = []
    for rec in runs.to_dict("records"):
        sol = Path(rec["folder"]) / "runs" / rec["run_id"] / "solution.json"
        order = rec["goal_order"]
        out = subprocess.run([str(Path(sys.executable).parent / "drake-bpo"), "evaluate", rec["task_file"],
                              "--base-of", str(sol), "--json", "--goal-order", order],
                             capture_output=True, text=True)
        cost = json.loads(out.stdout)["cost_s"] if out.stdout.strip() else math.nan
        stored = json.loads(sol.read_text())["cost"]
        rows.append({"set": rec["set"], "optimizer": rec["optimizer"], "goal_order": order,
                     "task_file": rec["task_file"], "solution_cost": stored, "evaluate_cost": cost,
                     "reproduced": abs(cost - stored) <= 1e-6, "valid": rec["valid"]})
    return rows


def summarize(part: str, rows: list[dict]) -> None:
    import pandas as pd

    df = pd.DataFrame(rows)
    if df.empty:
        print(f"{part}: no rows")
        return
    if part == "spread":
        print(f"\nspread over {len(df)} successful bases (code with solver seeds: {bool(df['seeds'].iloc[0])}):")
        for key, g in [("all", df), *df.groupby("set")]:
            print(f"  {key}: median (max-min)/min {g['spread'].median():.2%} (p90 {g['spread'].quantile(0.9):.2%}), "
                  f"same base only {g['same_base_spread'].median():.2%}; bases failing on re-evaluation "
                  f"{(g['refail'] > 0).mean():.0%}")
        for n, g in df.groupby("goals"):
            print(f"  {n} goals: median CPU of a successful evaluation {g['cpu_s'].median():.3f} s "
                  f"(p90 {g['cpu_s'].quantile(0.9):.3f} s, {len(g)} bases)")
    elif part == "complete":
        print(f"\ncompleteness over {len(df)} goal-base pairs: postures found {df['found'].sum()}, by the "
              f"150-start search {df['long'].sum()}, missed {df['missed'].sum()} "
              f"({(df['missed'] > 0).mean():.1%} of the pairs incomplete); median {df['solves'].median():.0f} "
              f"solves, {df['cpu_s'].median() * 1000:.1f} ms a goal")
    elif part == "scaling":
        print("\nsolver cost by number of goals (generated tasks, IK-feasible bases, free order; CPU s, median):")
        print(df.groupby("goals").agg(evals=("cpu_s", "size"), success=("success", "mean"), total=("cpu_s", "median"),
                                      ik=("t_ik", "median"), cf_ik=("t_collision_free_ik", "median"),
                                      motion=("t_motion", "median"), timing=("t_timing", "median")).round(4).to_string())
    elif part == "quality":
        print("\nmean best cycle time [s] over the runs that succeeded (random and sgd, seed 1, xyz):")
        t = df.groupby(["set", "optimizer", "code", "goal_order"]).agg(
            runs=("success", "size"), success=("success", "sum"), mean_best=("best_cost", lambda s: s[df.loc[s.index, "success"].astype(bool)].mean()))
        print(t.round(3).to_string())
        hard = df[(df["set"] == "hard") & (df["code"] == "after")]
        for opt, g in hard.groupby("optimizer"):
            f = g[g["goal_order"] == "file"].set_index("task_file")
            a = g[g["goal_order"] == "task"].set_index("task_file")
            both = f.index[(f["success"].astype(bool)) & (a.reindex(f.index)["success"].fillna(False).astype(bool))]
            if len(both):
                gain = 1 - a.loc[both, "best_cost"].mean() / f.loc[both, "best_cost"].mean()
                print(f"  free order on hard, {opt}: {gain:+.1%} mean best cycle time vs file order ({len(both)} tasks solved in both)")
    elif part == "reproduce":
        print(f"\nreproduction: {int(df['reproduced'].sum())} of {len(df)} solutions' costs reproduced by a fresh "
              f"`drake-bpo evaluate --base-of` to 1e-6 s; valid {int((df['valid'] == True).sum())} of {len(df)}")  # noqa: E712


PARTS = {"spread": part_spread, "complete": part_complete, "scaling": part_scaling, "quality": part_quality,
         "reproduce": part_reproduce}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("parts", nargs="+", choices=list(PARTS))
    ap.add_argument("--python", default=None, help="the interpreter of another checkout (the code before)")
    ap.add_argument("--budget", type=float, default=60.0, help="quality: CPU seconds per run (default 60)")
    ap.add_argument("--workers", type=int, default=2, help="quality: bench workers (default 2)")
    ap.add_argument("--complete-tasks", type=int, default=5, help="complete: tasks per set (default 5)")
    ap.add_argument("--scaling-tasks", type=int, default=3, help="scaling: generated tasks per goal count")
    ap.add_argument("--runs", type=Path, default=None,
                    help="reproduce: the solutions of this bench results folder instead of the quality runs'")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_cost")
    args = ap.parse_args(argv)
    if not TUNING.is_dir():
        raise SystemExit(f"{TUNING} not found: the BPO24 tasks must lie in ../shared/bpo24")
    args.out.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    for part in args.parts:
        if part == "spread" and args.python:  # the same part, in the other checkout's interpreter
            subprocess.run([args.python, __file__, "spread", "--out", str(args.out / "before")], check=False)
        rows = PARTS[part](args)
        pd.DataFrame(rows).to_csv(args.out / f"{part}.csv", index=False)
        summarize(part, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
