"""The best-known table: per task and space, the best valid cycle time of every run in the folders given.

    python studies/best_known.py out/best_known out/polish27 --out studies/best_known.csv

Reads every ``drake-bpo bench`` results folder (``index.csv``) and ``drake-bpo solve`` folder
(``run.json``) at or under the paths given (``drake_bpo.study.best_known``), writes the table (one row per task,
space, goal order and robot: the best cycle time [s], the run that found it — folder, optimizer, budget [s], polish share,
seed — and the code it ran on) to ``--out``, every run with its gap to the table to ``--runs``, and
prints both: the table, and per optimizer, budget and polish share the median, p90 and max gap and the
success rate. ``drake-bpo solve --best-known TABLE.csv`` prints a run's gap to it.

Filling it (the issue "within 2% of the best known"): random and ga at 300 s CPU, seed 1, ``xyz_rotvec``
on hard 0-9, edge ``_0`` and the two Liu2020 tasks (``out/best_known/long_runs.sh``; ~5.3 CPU-hours,
resumable: the same command continues), then every run of ``studies/bench_polish.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("paths", nargs="+", type=Path, help="bench results folders, solve folders, or folders holding them")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "best_known" / "table.csv", help="the table (CSV)")
    p.add_argument("--runs", type=Path, default=None, help="every run with its gap (CSV; default: beside --out)")
    args = p.parse_args(argv)
    import pandas as pd

    from drake_bpo.study.best_known import best_known, collect_runs, gaps
    from drake_bpo.errors import InputError
    from drake_bpo.files import write_atomic

    try:
        runs = collect_runs(args.paths)
    except InputError as e:
        print(f"best_known.py: {e}", file=sys.stderr)
        return 2
    table = best_known(runs)
    with_gaps = gaps(runs, table)
    runs_path = args.runs or args.out.with_name(args.out.stem + "_runs.csv")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out, table.to_csv(index=False))
    write_atomic(runs_path, with_gaps.to_csv(index=False))
    pd.set_option("display.width", 200)
    print(f"{len(runs)} runs, {len(table)} task-space entries; wrote {args.out} and {runs_path}\n")
    print(table[["task_id", "space", "goal_order", "best_cost_s", "optimizer", "budget_s", "polish", "runs",
                 "code"]].to_string(index=False))
    print("\ngap to the best known (runs with a valid success), success rate over all runs:")
    rows = []
    for key, g in with_gaps.groupby(["optimizer", "budget_s", "polish", "space", "goal_order"]):
        gap = g["gap"].dropna()
        rows.append({"optimizer": key[0], "budget_s": key[1], "polish": key[2], "space": key[3], "order": key[4], "runs": len(g),
                     "success": f"{(g['success'] & g['valid']).mean():.0%}",
                     "median": f"{gap.median():.1%}" if len(gap) else "-",
                     "p90": f"{gap.quantile(0.9):.1%}" if len(gap) else "-",
                     "max": f"{gap.max():.1%}" if len(gap) else "-"})
    print(pd.DataFrame(rows).to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
