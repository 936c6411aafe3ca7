"""The study's experiments as one command: the benchmark grid, then the report (Table 1, Figure 3,
Wilcoxon tests, the published numbers beside ours).

    python studies/protocol.py --scale small     # under an hour on 2 cores
    python studies/protocol.py --scale full      # the study's protocol on the BPO24 tasks here (days)

Protocols (task sets from ../shared/bpo24/tasks; the study's test splits are held back, so "simple" is
the tuning split here):

=======  ==========================================================  =======  =====  ======
scale    tasks                                                       budget   seeds  spaces
=======  ==========================================================  =======  =====  ======
full     simple 3g_3o/0..69, hard 5g_5o/0..9, real Liu2020 (2),       1200 s   1-5    both
         edge base_opt/edge_case (10 medium, 10 hard)
small    simple 0..3, hard 0..1, real DMU_125P, edge oven + cross      20 s     1      both
         (medium and hard)
=======  ==========================================================  =======  =====  ======

Failure cost 20 s on simple and 50 s elsewhere (the study); all five optimizers with their tuned
defaults (or ``--params``). Resumable: re-running the same command continues where it stopped.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT.parent / "shared" / "bpo24" / "tasks"
W = "Whitman2020/with_torque/variable_base_xyz_any_rot"

PROTOCOLS = {
    "full": {
        "tasks": [f"{W}/3g_3o/{i}.json" for i in range(70)] + [f"{W}/5g_5o/{i}.json" for i in range(10)]
        + ["Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_DMU_125P_0.json",
           "Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_QUASER_MV205_v3_0.json"]
        + [f"base_opt/edge_case/{t}_{lvl}_0.json" for t in ("XI_cube", "c_sim", "cross_cube", "cross", "equality_sim",
                                                          "house", "middle_oven", "mystic_cube", "mystic_field", "oven")
           for lvl in ("medium", "hard")],
        "budget": 1200.0, "seeds": "1-5",
    },
    "small": {
        "tasks": [f"{W}/3g_3o/{i}.json" for i in range(4)] + [f"{W}/5g_5o/{i}.json" for i in range(2)]
        + ["Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_DMU_125P_0.json"]
        + [f"base_opt/edge_case/{t}_{lvl}_0.json" for t in ("oven", "cross") for lvl in ("medium", "hard")],
        "budget": 20.0, "seeds": "1",
    },
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", choices=sorted(PROTOCOLS), default="small")
    ap.add_argument("--optimizers", nargs="+", default=["dummy", "random", "ga", "bo", "sgd"])
    ap.add_argument("--spaces", nargs="+", default=["xyz", "xyz_rotvec"])
    ap.add_argument("--budget", type=float, default=None, help="override the protocol's budget [s CPU]")
    ap.add_argument("--seeds", default=None, help="override the protocol's seeds, e.g. 1-5")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--params", type=Path, default=None, help="YAML of tuned hyperparameters")
    ap.add_argument("--ray", default=None, help="run on the Ray cluster at this address")
    ap.add_argument("--out", type=Path, default=None, help="results folder (default out/protocol_<scale>)")
    ap.add_argument("--free-order", action="store_true",
                    help="also run the grid with the goal order chosen by the solver (the study's runs keep "
                         "the task file's order) and print the gain, in OUT/free_order")
    args = ap.parse_args(argv)

    from drake_bpo.study.report import default_paper_dir, write_report
    from drake_bpo.study.runner import RunSpec, default_failure_cost, parse_seeds, run_grid, task_set_of_file
    from drake_bpo.run.config import load_params

    proto = PROTOCOLS[args.scale]
    tasks = [TASKS / t for t in proto["tasks"]]
    missing = [t for t in tasks if not t.is_file()]
    if missing:
        print(f"missing task files (is ../shared/bpo24 next to the project?): {missing[:3]}", file=sys.stderr)
        return 1
    budget = args.budget or proto["budget"]
    seeds = parse_seeds(args.seeds or proto["seeds"])
    out = args.out or ROOT / "out" / f"protocol_{args.scale}"
    # the task file's goal order, as in the study (its numbers stay comparable); --free-order measures the rest
    specs = [RunSpec(t, o, s, seed, budget, default_failure_cost(task_set_of_file(t)),
                     load_params(args.params, o) if args.params else {}, goal_order="file")
             for t in tasks for o in args.optimizers for s in args.spaces for seed in seeds]
    print(f"{len(specs)} runs ({len(tasks)} tasks x {len(args.optimizers)} optimizers x {len(args.spaces)} spaces "
          f"x {len(seeds)} seeds), {budget:g} s CPU each, {args.workers} workers; results in {out}", flush=True)
    runs = run_grid(specs, out, workers=args.workers, ray_address=args.ray)
    print(f"finished: {dict(runs['status'].value_counts())}")
    written = write_report(out, out / "report", paper_dir=default_paper_dir())
    print("report:", ", ".join(str(p) for p in written.values()))
    table = out / "report" / "table1.md"
    if table.is_file():
        print(table.read_text())
    if args.free_order:
        from dataclasses import replace

        free = run_grid([replace(s, goal_order="task") for s in specs], out / "free_order", workers=args.workers,
                        ray_address=args.ray)
        print_free_order_gain(runs, free)
    return 0


def print_free_order_gain(file_runs, free_runs) -> None:
    """Mean best cycle time per optimizer over the runs solved in both goal orders, and the gain [%]."""
    keys = ["task_file", "optimizer", "space", "seed"]
    both = file_runs.merge(free_runs, on=keys, suffixes=("_file", "_free"))
    both = both[both["success_file"].astype(bool) & both["success_free"].astype(bool)]
    print("\nfree goal order against the task file's order (runs solved in both):")
    for opt, g in both.groupby("optimizer"):
        a, b = g["best_cost_file"].mean(), g["best_cost_free"].mean()
        print(f"  {opt}: {a:.3f} s -> {b:.3f} s ({1 - b / a:+.1%}, {len(g)} runs)")


if __name__ == "__main__":
    sys.exit(main())
