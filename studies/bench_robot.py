"""Your own arm against ours: a URDF robot (default UR10 from PyPI's example-robot-data) and the study's
modular robot on the same tasks.

For every task of the chosen sets (shared BPO24 simple tuning ``3g_3o/0..69`` and real
``Liu2020/Case2b/*_0``, or ``--tasks``), runs one optimizer (default GA in ``xyz_rotvec``) with each robot,
a budget of 60 s CPU and seed 1, in file order (the study's protocol), each run in its own process
(``drake_bpo.study.runner.run_grid``: resumable, the modular robot's runs keep the ids they have in any
other study), and prints one row per set and robot:

- ``feasible``: the share of tasks with a feasible base at the end of the budget;
- ``mean best [s]``: the mean best cycle time over the tasks where that robot found one, and
  ``both [s]``: over the tasks where both robots did (the fair comparison);
- ``median eval CPU [s]``: the median CPU time of one successful evaluation (from the traces: the
  step of ``cpu_time`` to a successful row; the first row, which holds the scene build, left out).

    python studies/bench_robot.py                                   # 72 tasks x 2 robots x 60 s, ~2.5 CPU-h
    python studies/bench_robot.py --sets real --budget 20
    python studies/bench_robot.py --robot my_arm.urdf --tcp flange --limits my_arm.limits.yaml

Runs go to ``--out`` (default ``out/bench_robot``); the table also to ``bench_robot.csv`` there.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT.parent / "shared" / "bpo24" / "tasks"
SETS = {
    "simple": sorted((TASKS / "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o").glob("*.json"),
                     key=lambda p: int(p.stem)),
    "real": sorted((TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot").glob("*_0.json")),
}
FAILURE_COST = {"simple": 20.0, "real": 50.0, "tasks": 20.0}
MODULAR = "modular"


def default_urdf() -> Path | None:
    """UR10 of the installed example-robot-data (the optional ``[robots]`` dependency), or None."""
    from drake_bpo.model.urdf_robot import example_robots

    robots = example_robots()
    return None if robots is None else robots / "ur_description/urdf/ur10_robot.urdf"


def eval_cpu(trace: Path) -> list[float]:
    """CPU seconds of each successful evaluation of a run (``cpu_time`` steps; the first row left out)."""
    try:
        t = pd.read_csv(trace)
    except (OSError, pd.errors.EmptyDataError):
        return []
    if len(t) < 2:
        return []
    step = t.cpu_time.diff()
    ok = t.success.astype(str).str.lower().eq("true")
    return step[ok & step.notna()].tolist()


def table(runs: pd.DataFrame, out: Path) -> pd.DataFrame:
    """One row per (set, robot), see the module doc."""
    rows = []
    for name, part in runs.groupby("set", sort=False):
        solved = {r: set(p.task_file[p.success.astype(bool)]) for r, p in part.groupby("robot_label")}
        both = set.intersection(*solved.values()) if len(solved) > 1 else set()
        for robot, p in part.groupby("robot_label", sort=False):
            ok = p[p.success.astype(bool)]
            cpu = [c for rid in ok.run_id for c in eval_cpu(out / "runs" / rid / "trace.csv")]
            rows.append({"set": name, "robot": robot, "tasks": len(p),
                         "feasible": float(p.success.astype(bool).mean()),
                         "mean best [s]": float(ok.best_cost.mean()) if len(ok) else np.nan,
                         "both [s]": float(ok[ok.task_file.isin(both)].best_cost.mean()) if both else np.nan,
                         "tasks both": len(both),
                         "median eval CPU [s]": float(np.median(cpu)) if cpu else np.nan})
    return pd.DataFrame(rows)


def main(argv: list[str] | None = None) -> int:
    from drake_bpo.console import say
    from drake_bpo.study.runner import RunSpec, load_runs, run_grid
    from drake_bpo.model.urdf_robot import load_robot

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", nargs="+", choices=list(SETS), default=list(SETS))
    ap.add_argument("--tasks", nargs="+", type=Path, default=None, help="these task files instead of --sets")
    ap.add_argument("--robot", type=Path, default=None, help="the URDF arm (default: UR10 of example-robot-data)")
    ap.add_argument("--tcp", default=None)
    ap.add_argument("--limits", type=Path, default=None)
    ap.add_argument("--package-path", action="append", default=[])
    ap.add_argument("--optimizer", default="ga")
    ap.add_argument("--space", default="xyz_rotvec", choices=["xyz", "xyz_rotvec"])
    ap.add_argument("--budget", type=float, default=60.0, help="CPU seconds per run (default 60)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_robot")
    args = ap.parse_args(argv)
    urdf = args.robot or default_urdf()
    if urdf is None:
        print("bench_robot: no --robot, and example-robot-data is not installed (pip install -e '.[robots]')",
              file=sys.stderr)
        return 2
    robot = {"path": str(urdf), "tcp": args.tcp, "limits": None if args.limits is None else str(args.limits),
             "package_paths": [str(p) for p in args.package_path]}
    for line in load_robot(**robot).assumptions:  # a bad file fails here, once; its assumptions said once
        say(line)
    sets = {"tasks": list(args.tasks)} if args.tasks else {s: SETS[s] for s in args.sets}
    missing = [p for paths in sets.values() for p in paths if not p.is_file()]
    if missing or not any(sets.values()):
        print("bench_robot: tasks missing (is ../shared/bpo24 next to the project?): "
              f"{[str(p) for p in missing[:3]]}", file=sys.stderr)
        return 2
    specs, label = [], {}
    for name, paths in sets.items():
        for path in paths:
            for who, arm in ((MODULAR, {}), (Path(urdf).name, robot)):
                spec = RunSpec(path, args.optimizer, args.space, args.seed, args.budget, FAILURE_COST[name],
                               goal_order="file", robot=arm)
                specs.append(spec)
                label[spec.run_id] = (name, who)
    run_grid(specs, args.out, workers=args.workers)
    runs = load_runs(args.out)
    runs = runs[runs.run_id.isin(label)].copy()
    # in the order the runs were specified (set, task, modular robot first): load_runs lists them by
    # run id, a hash that holds the URDF's path, so its order changes from one checkout to the next
    position = {run_id: k for k, run_id in enumerate(label)}
    runs = runs.sort_values("run_id", key=lambda ids: ids.map(position), kind="stable")
    runs["set"] = runs.run_id.map(lambda r: label[r][0])
    runs["robot_label"] = runs.run_id.map(lambda r: label[r][1])
    result = table(runs, args.out)
    pd.set_option("display.width", 160)
    print(f"{args.optimizer} in {args.space}, {args.budget:g} s CPU, seed {args.seed}")
    print(result.to_string(index=False, formatters={"feasible": lambda v: f"{100 * v:.0f}%"}, float_format="{:.3f}".format))
    result.to_csv(args.out / "bench_robot.csv", index=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
