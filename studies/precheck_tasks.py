"""The reachability precheck over every shared BPO24 task: which goals no base can reach, and why.

For each task under ``../shared/bpo24/tasks`` (simple tuning ``3g_3o``, hard ``5g_5o``, edge, real
``Liu2020``), places the robot's TCP-rigid geometry at every goal pose (``drake_bpo.pipeline.reachability``)
and prints the flagged goals: the body, the obstacle, the clearance at the goal pose and the best
within the tolerance [mm]. Then, per set, how many tasks are flagged, and which of the edge tasks the
study solved (``paper_results/edge_tuning_solved.csv``; target: none) are among them.

    python studies/precheck_tasks.py                    # every shared task
    python studies/precheck_tasks.py --out out/precheck.csv

``--out`` writes one row per goal (task, set, goal, at_goal_mm, best_mm, body, obstacle, reachable).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
SETS = {
    "simple": "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o",
    "hard": "Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o",
    "edge": "base_opt/edge_case",
    "real": "Liu2020/Case2b/variable_base_xyz_any_rot",
}


def task_files() -> list[tuple[str, Path]]:
    out = []
    for name, folder in SETS.items():
        files = sorted((BPO24 / "tasks" / folder).glob("*.json"),
                       key=lambda p: (p.stem.rstrip("0123456789"), int("0" + "".join(c for c in p.stem if c.isdigit())[-3:])))
        out += [(name, f) for f in files]
    return out


def check(path: Path, module_set: Path | None = None):
    from drake_bpo.model.robot import load_module_set, robot_spec
    from drake_bpo.pipeline.solver import SolverOptions, TaskSolver
    from drake_bpo.model.task import load_task

    task = load_task(path)
    spec = robot_spec(module_set=load_module_set(module_set)) if module_set else None
    solver = TaskSolver(task, spec, options=SolverOptions())
    return task, solver.precheck


def task_id(name: str, path: Path) -> str:
    return path.stem if name == "edge" else f"{name} {path.stem}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="CSV, one row per goal")
    ap.add_argument("--module-set", type=Path, default=None,
                    help="a module-set JSON (default: the bundled one), e.g. a variant written by "
                         "python models/make_modules.py FOLDER")
    args = ap.parse_args()
    solved = pd.read_csv(BPO24 / "paper_results" / "edge_tuning_solved.csv")
    study_solved = {t.split("/")[-1] for t in solved["task_id"]}
    rows = []
    t0 = time.process_time()
    for name, path in task_files():
        task, pc = check(path, args.module_set)
        for g in pc.goals:
            rows.append(dict(set=name, task=path.stem, goal=g.goal, at_goal_mm=1e3 * g.at_goal, best_mm=1e3 * g.best,
                             body=g.body, obstacle=g.obstacle, reachable=g.reachable, note=g.note))
        for g in pc.unreachable:
            print(f"{task_id(name, path)}: {g.sentence()}")
    df = pd.DataFrame(rows)
    print(f"\nTCP-rigid geometry: {', '.join(x.label for x in pc.geometries)}; "
          f"{time.process_time() - t0:.1f} s CPU for {df.task.nunique()} tasks")
    per_task = df.groupby(["set", "task"]).reachable.all().reset_index()
    for name in SETS:
        part = per_task[per_task.set == name]
        flagged = part[~part.reachable].task.tolist()
        print(f"{name}: {len(flagged)} of {len(part)} tasks flagged" + (f" ({', '.join(flagged)})" if flagged else ""))
    edge = per_task[(per_task.set == "edge") & ~per_task.reachable].task
    bad = sorted(set(edge) & study_solved)
    print(f"edge tasks the study solved that are flagged: {len(bad)} of {len(study_solved)}"
          + (f" ({', '.join(bad)})" if bad else ""))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(args.out, index=False)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
