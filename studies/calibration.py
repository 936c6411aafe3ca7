"""Calibration against the study: does our robot find what the study's robot found, set by set?

For every set of shared BPO24 tasks (simple tuning ``3g_3o/0..69``, hard ``5g_5o/0..9``, edge ``*_0``,
real ``*_0``), runs the dummy (the nominal base) and one optimizer (default GA in ``xyz_rotvec``, the
best mean cycle time of ``studies/bench_optimizers.py``) with a budget of 60 s CPU and seed 1, in file
order (the study's protocol), each run in its own process (``drake_bpo.study.runner.run_grid``:
resumable), and prints one row per set:

- tasks, and how many the reachability precheck flags (a goal no base can reach);
- our dummy's success and our optimizer's success at 60 s;
- the study's dummy success and its best success at 1200 s (``paper_results/final_1200s_summary.csv``,
  its Table 1, test sets: the closest set of each kind; edge is the mean of medium and hard);

then the edge tasks the study solved (``paper_results/edge_tuning_solved.csv``) that we did not, with
why (the precheck's sentence, or the stage at which most of the run's evaluations failed).

    python studies/calibration.py                       # ~102 tasks x 2 runs, ~1.8 CPU-h
    python studies/calibration.py --sets edge real --budget 20

Runs go to ``--out`` (default ``out/calibration``); the table also to ``calibration.csv`` there.
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
TASKS = BPO24 / "tasks"
SETS = {
    "simple": sorted((TASKS / "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o").glob("*.json"),
                     key=lambda p: int(p.stem)),
    "hard": [TASKS / "Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o" / f"{i}.json" for i in range(10)],
    "edge": sorted((TASKS / "base_opt/edge_case").glob("*_0.json")),
    "real": sorted((TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot").glob("*_0.json")),
}
#: the study's test set that stands for each of our sets in its Table 1
STUDY_SET = {"simple": ["test_simple"], "hard": ["test_hard"], "edge": ["test_edge_medium", "test_edge_hard"],
             "real": ["test_realworld"]}
FAILURE_COST = {"simple": 20.0, "hard": 50.0, "edge": 50.0, "real": 50.0}


def study_figures(space: str) -> dict[str, tuple[float, float]]:
    """Per set: (the study's dummy success, its best optimizer's success) in ``space``, at 1200 s."""
    t1 = pd.read_csv(BPO24 / "paper_results" / "final_1200s_summary.csv")
    t1 = t1[t1.action_space == space]
    out = {}
    for name, sets in STUDY_SET.items():
        part = t1[t1.set.isin(sets)].groupby("alg").mean_success_rate.mean()
        out[name] = (float(part.get("Dummy", float("nan"))), float(part.drop("Dummy", errors="ignore").max()))
    return out


def why_failed(run_dir: Path) -> str:
    """The stage at which most evaluations of a run failed, from its trace.csv."""
    try:
        trace = pd.read_csv(run_dir / "trace.csv")
    except (OSError, pd.errors.EmptyDataError):
        return "no evaluations"
    stages = Counter(trace.loc[~trace.success.astype(bool), "stage"])
    if not stages:
        return "no evaluations"
    stage, n = stages.most_common(1)[0]
    return f"{n} of {len(trace)} evaluations failed at {stage}"


def main(argv: list[str] | None = None) -> int:
    from drake_bpo.study.runner import RunSpec, load_runs, run_grid

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sets", nargs="+", choices=list(SETS), default=list(SETS))
    ap.add_argument("--optimizer", default="ga")
    ap.add_argument("--space", default="xyz_rotvec", choices=["xyz", "xyz_rotvec"])
    ap.add_argument("--budget", type=float, default=60.0, help="CPU seconds per run (default 60)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "calibration")
    args = ap.parse_args(argv)
    missing = [p for s in args.sets for p in SETS[s] if not p.is_file()]
    if missing or not any(SETS[s] for s in args.sets):
        print(f"calibration: the shared BPO24 tasks are missing (is ../shared/bpo24 next to the project?)",
              file=sys.stderr)
        return 2
    specs, set_of = [], {}
    for name in args.sets:
        for path in SETS[name]:
            for opt, space in (("dummy", "xyz"), (args.optimizer, args.space)):
                spec = RunSpec(path, opt, space, 1, args.budget, FAILURE_COST[name], goal_order="file")
                specs.append(spec)
                set_of[spec.run_id] = name
    run_grid(specs, args.out, workers=args.workers)
    runs = load_runs(args.out)
    runs = runs[runs.run_id.isin(set_of)].copy()
    runs["set"] = runs.run_id.map(set_of)
    study = study_figures(args.space)
    rows = []
    for name in args.sets:
        part = runs[runs.set == name]
        dummy, ours = part[part.optimizer == "dummy"], part[part.optimizer == args.optimizer]
        flagged = int((dummy.unreachable.fillna("") != "").sum()) if "unreachable" in dummy else 0
        rows.append({"set": name, "tasks": len(SETS[name]), "flagged": flagged,
                     "dummy": float(dummy.success.astype(bool).mean()),
                     f"{args.optimizer}_{args.space}": float(ours.success.astype(bool).mean()),
                     "study_dummy": study[name][0], "study_best_1200s": study[name][1]})
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 160)
    print(table.to_string(index=False, float_format=lambda v: f"{100 * v:.0f}%"))
    table.to_csv(args.out / "calibration.csv", index=False)
    if "edge" in args.sets:
        solved = pd.read_csv(BPO24 / "paper_results" / "edge_tuning_solved.csv")
        solved = set(solved[solved.action_space == args.space].task_id)
        ours = runs[(runs.set == "edge") & (runs.optimizer == args.optimizer)]
        lost = ours[ours.task_id.isin(solved) & ~ours.success.astype(bool)]
        print(f"\nedge tasks the study solved in {args.space} ({len(solved)}) that {args.optimizer} did not "
              f"in {args.budget:g} s: {len(lost)}")
        for _, r in lost.sort_values("task_id").iterrows():
            reason = r.get("unreachable") or why_failed(args.out / "runs" / r.run_id)
            print(f"  {r.task_id}: {reason}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
