"""What the polish stage buys: single 60-s runs with and without it, their gap to the best known.

    python studies/bench_polish.py run                  # the runs (resumable: the same command continues)
    python studies/bench_polish.py figures              # the figures from what has run so far
    python studies/bench_polish.py run figures --tasks hard --optimizers random

``run``: ``drake-bpo bench`` of each optimizer (``--optimizers``, default random, tpe and sgd) at seed 1,
``--budget`` s CPU (default 60), space ``xyz_rotvec``, free goal order, on hard 0-9 and edge ``_0`` of
``../shared/bpo24`` (30 tasks), once with ``--polish 0`` (into ``OUT/plain``) and once with the polish
(``--polish``, default ``solve``'s tuned share, into ``OUT/polish``), task by task, so that the pairs
grow together and a stopped study has complete pairs.

``figures``: the best-known table of every run under ``--best-known-from`` (default ``out/best_known``,
the long runs, and OUT; ``drake_bpo.study.best_known``), then per optimizer and overall, with and without the
polish: the median and p90 gap of the runs with a valid success; the one-sided Wilcoxon signed-rank test
of the pairs (polish < plain, per task; a failed run counts with the failure cost); the success rate per
set (hard, edge medium, edge hard). Only complete pairs count, and not those where both runs failed. Which code ran each: the ``code`` column of the runs.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
BPO24 = ROOT.parent / "shared" / "bpo24"
HARD = [BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot" / "5g_5o" / f"{i}.json"
        for i in range(10)]
EDGE = sorted((BPO24 / "tasks" / "base_opt" / "edge_case").glob("*_0.json"))
SETS = {"hard": HARD, "edge": EDGE}


def _tasks(names: list[str]) -> list[Path]:
    return [t for n in names for t in SETS[n]]


def run(args) -> None:
    from drake_bpo.run.run_config import SOLVE_SHARE

    share = SOLVE_SHARE if args.share is None else args.share
    exe = Path(sys.executable).with_name("drake-bpo")
    for task in _tasks(args.tasks):
        for kind, polish in (("plain", 0.0), ("polish", share)):
            if kind not in args.kinds:
                continue
            cmd = [str(exe), "bench", "--tasks", str(task), "--optimizers", *args.optimizers, "--spaces", "xyz_rotvec",
                   "--seeds", "1", "--budget", f"{args.budget:g}", "--workers", str(args.workers), "--no-progress",
                   "--polish", f"{polish:g}", "--out", str(args.out / kind)]
            print(f"{kind:6s} {task.relative_to(BPO24)}", flush=True)
            subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)


def figures(args) -> None:
    import pandas as pd
    from scipy.stats import wilcoxon

    from drake_bpo.study.best_known import best_known, collect_runs, gaps
    from drake_bpo.study.grid import task_set

    sources = [p for p in [*args.best_known_from, args.out] if p.exists()]
    every = collect_runs(sources)
    table = best_known(every)
    runs = gaps(collect_runs([args.out]), table)
    runs = runs[runs["budget_s"] == args.budget]
    runs["kind"] = runs["folder"].map(lambda f: Path(f).name)
    runs["set"] = runs["task_id"].map(task_set)
    runs["ok"] = runs["success"] & runs["valid"]
    # complete pairs only (a study under way has the plain half of its last task), and not the pairs where
    # both failed (a task no base can reach: the precheck stops both at once)
    key = ["task_id", "optimizer"]
    halves = runs.groupby(key)["kind"].transform("nunique")
    some = runs.groupby(key)["ok"].transform("any")
    unreachable = runs[(halves == 2) & ~some].drop_duplicates("task_id")["task_id"].tolist()
    runs = runs[(halves == 2) & some]
    long = every[every["budget_s"] > args.budget]
    print(f"best known from {len(every)} runs ({len(long)} longer than {args.budget:g} s) in "
          f"{', '.join(map(str, sources))}: {len(table)} entries")
    print(f"code: {', '.join(sorted(set(runs['code'])))}; {runs['task_id'].nunique()} tasks with complete pairs, "
          f"{len(unreachable)} where both halves failed left out: {', '.join(t.split('/')[-1] for t in unreachable) or '-'}\n")
    pd.set_option("display.width", 200)
    rows = []
    for opt in [*sorted(set(runs["optimizer"])), "all"]:
        sel = runs if opt == "all" else runs[runs["optimizer"] == opt]
        pairs = sel.pivot_table(index=["task_id", "optimizer"], columns="kind", values="cost_s", aggfunc="first").dropna()
        row = {"optimizer": opt, "pairs": len(pairs)}
        for kind in ("plain", "polish"):
            g = sel[sel["kind"] == kind]["gap"].dropna()
            row[f"{kind} median"] = f"{g.median():.1%}" if len(g) else "-"
            row[f"{kind} p90"] = f"{g.quantile(0.9):.1%}" if len(g) else "-"
        diff = (pairs["polish"] - pairs["plain"]) if len(pairs) else pd.Series(dtype=float)
        row["better/equal/worse"] = f"{(diff < 0).sum()}/{(diff == 0).sum()}/{(diff > 0).sum()}"
        nonzero = diff[diff != 0]
        row["wilcoxon p (polish < plain)"] = (f"{wilcoxon(pairs['polish'], pairs['plain'], alternative='less').pvalue:.3g}"
                                              if len(nonzero) >= 1 else "-")
        rows.append(row)
    print("gap to the best known, single runs (valid successes), and the paired test per task:")
    print(pd.DataFrame(rows).to_string(index=False))
    print("\nsuccess rate per set (the tasks where some half succeeded):")
    rate = runs.pivot_table(index=["set", "optimizer"], columns="kind", values="ok", aggfunc="mean")
    print(rate.map(lambda v: f"{v:.0%}").to_string())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("parts", nargs="+", choices=["run", "figures"])
    p.add_argument("--tasks", nargs="+", choices=list(SETS), default=list(SETS))
    p.add_argument("--optimizers", nargs="+", default=["random", "tpe", "sgd"])
    p.add_argument("--budget", type=float, default=60.0, help="CPU-time budget per run [s] (default 60)")
    p.add_argument("--share", type=float, default=None, help="the polish's share (default: solve's)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--kinds", nargs="+", choices=["plain", "polish"], default=["plain", "polish"],
                   help="run only these halves of the pairs (default both)")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "polish27")
    p.add_argument("--best-known-from", nargs="*", type=Path, default=[ROOT / "out" / "best_known"],
                   help="further folders whose runs count toward the best known (default out/best_known)")
    args = p.parse_args(argv)
    if "run" in args.parts:
        run(args)
    if "figures" in args.parts:
        figures(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
