"""Placements an integrator can act on: how many distinct alternatives a run finds, how robust its best
base is to a mounting error, and what the robust objective buys.

Runs ``drake-bpo solve`` (space ``xyz``, seed 1, ``--budget`` s CPU, default 60) with random search and
SGD on each task, once with ``--objective plain --top 3`` and once with ``--objective robust --top 1``,
every run with ``--robust-samples`` mounting errors (default 32, ±1 cm, ±1°, seed 0) on its reported
bases, each in its own process, and prints per optimizer:

- alternatives (plain): solved tasks, how many got 3 distinct alternatives (0.1 m apart), and the
  median cycle-time gap of the 2nd and the 3rd to the best [s, %];
- robustness of the best base (plain): the median share of perturbed bases that stay feasible
  (re-planned), the share of tasks whose unchanged trajectory survives every perturbation and the
  median survival share, the cycle-time spread (median over tasks of (worst − nominal) / nominal and
  of (p90 − median) [s]);
- robust against plain, over the tasks both solve: median feasible share of the best base, mean best
  cycle time [s], median CPU per evaluation and per successful evaluation [s] (from the traces).

Default tasks: the tuning tasks ``3g_3o/0..19`` and ``5g_5o/0..9`` and the two real ones (Liu2020 Case2b,
QUASER and DMU) under ``../shared/bpo24/tasks``. Resumable: each solve writes its folder
``OUT/<set>-<task>-<optimizer>-<objective>``, skipped when its run.json exists (delete the folder to
redo it). ``--workers N`` runs N solves at once (one per core; the budgets are CPU time, so the
figures do not depend on N). At 60 s the default grid takes ~2.7 CPU-h (83 min on 2 cores); a smoke run:

    python studies/bench_placements.py --tasks 3g_3o/0 3g_3o/1 --budget 5 --samples 8
    python studies/bench_placements.py --tasks path/to/task.json --optimizers random --budget 2

``--tasks`` takes task files, or ``SET/INDEX`` names under the variable-base BPO24 sets.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24" / "tasks"
VARIABLE = BPO24 / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot"
REAL = BPO24 / "Liu2020" / "Case2b" / "variable_base_xyz_any_rot"
OBJECTIVES = ("plain", "robust")


def default_tasks() -> list[Path]:
    """The tuning tasks 3g_3o/0..19, 5g_5o/0..9 and the two real machine-tending tasks."""
    return ([VARIABLE / "3g_3o" / f"{i}.json" for i in range(20)] + [VARIABLE / "5g_5o" / f"{i}.json" for i in range(10)]
            + [REAL / "Schunk_QUASER_MV205_v3_0.json", REAL / "Schunk_DMU_125P_0.json"])


def resolve(item: str) -> Path:
    """A task file, or ``SET/INDEX`` under the variable-base BPO24 sets (``3g_3o/4``)."""
    path = Path(item)
    if path.is_file():
        return path
    named = VARIABLE / f"{item}.json"
    if named.is_file():
        return named
    raise SystemExit(f"bench_placements: error: no task file {item!r} (nor {named})")


_SAY = threading.Lock()


def _say(line: str) -> None:
    """One progress line, whole, from any of ``--workers``' threads."""
    with _SAY:
        print(line, flush=True)


def run_name(task: Path, optimizer: str, objective: str) -> str:
    """``<set>-<task>-<optimizer>-<objective>``: tasks of different sets share stems (``0.json``)."""
    return f"{task.parent.name}-{task.stem}-{optimizer}-{objective}"


def solve_once(task: Path, optimizer: str, objective: str, out: Path, args) -> dict | None:
    """The run.json of one solve, run now unless its folder holds one; None when it wrote none."""
    folder = out / run_name(task, optimizer, objective)
    if (folder / "run.json").is_file():
        _say(f"skip {folder.name} (done)")
        return json.loads((folder / "run.json").read_text())
    cmd = [sys.executable, "-m", "drake_bpo.cli", "solve", str(task), "--optimizer", optimizer, "--space", "xyz",
           "--budget", str(args.budget), "--seed", "1", "--objective", objective,
           "--top", "3" if objective == "plain" else "1", "--robust-samples", str(args.samples),
           "--out", str(folder), "--overwrite", "--no-progress"]
    _say(f"run  {folder.name} ...")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    (out / f"{folder.name}.log").write_text(proc.stdout + proc.stderr)
    if not (folder / "run.json").is_file():
        _say(f"     {folder.name}: no run.json (exit {proc.returncode}); see {out / (folder.name + '.log')}")
        return None
    return json.loads((folder / "run.json").read_text())


def cpu_per_evaluation(folder: Path) -> tuple[float, float]:
    """Median CPU [s] per evaluation and per successful evaluation, from the trace's cumulative CPU (the
    first row, which holds the scene's build, left out)."""
    from drake_bpo.run.task_run import read_trace

    rows = read_trace(folder / "trace.csv")
    step = np.diff([r["cpu_time"] for r in rows])
    ok = np.array([r["success"] for r in rows[1:]], bool)
    return float(np.median(step)) if len(step) else math.nan, float(np.median(step[ok])) if ok.any() else math.nan


def _median(values) -> float:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return float(np.median(values)) if values else math.nan


def alternatives_figures(runs: list[dict]) -> str:
    """K = 3: tasks with 3 distinct alternatives, median gap of the 2nd and 3rd to the best."""
    solved = [r for r in runs if r.get("success")]
    three = [r for r in solved if r["top"]["found"] >= 3]
    out = [f"solved {len(solved)}/{len(runs)}, 3 distinct alternatives on {len(three)}/{len(solved)}"]
    for k in (2, 3):
        s = [r["placements"][k - 1]["gap_s"] for r in solved if len(r["placements"]) >= k]
        pct = [r["placements"][k - 1]["gap_pct"] for r in solved if len(r["placements"]) >= k]
        out.append(f"gap of #{k}: median {_median(s):.3f} s ({_median(pct):.1f}%) over {len(s)} tasks")
    return "; ".join(out)


def robustness_figures(runs: list[dict]) -> str:
    """Robustness of the best base: feasible share, unchanged survival, cycle-time spread."""
    robs = [(r["placements"][0]["cost_s"], r["placements"][0]["robustness"]) for r in runs
            if r.get("success") and r["placements"][0].get("robustness")]
    if not robs:
        return "no robustness figures (no solved task, or --samples 0)"
    feasible = _median([b["feasible_share"] for _, b in robs])
    all_survive = sum(b["unchanged_share"] == 1.0 for _, b in robs)
    survive = _median([b["unchanged_share"] for _, b in robs])
    kinds: dict[str, int] = {}
    for _, b in robs:
        for k, n in b["unchanged_failures"].items():
            kinds[k] = kinds.get(k, 0) + n
    worst = _median([(b["cost_worst_s"] - c) / c * 100 for c, b in robs if b["cost_worst_s"] is not None])
    p90 = _median([b["cost_p90_s"] - b["cost_median_s"] for _, b in robs if b["cost_p90_s"] is not None])
    miss = _median([b["unchanged_goal_miss_median_mm"] for _, b in robs if b.get("unchanged_goal_miss_median_mm") is not None])
    return (f"best base over {len(robs)} tasks: feasible share median {100 * feasible:.0f}%; unchanged trajectory "
            f"survives every error on {all_survive}/{len(robs)} tasks (median share {100 * survive:.0f}%; failures "
            f"{', '.join(f'{k} {n}' for k, n in sorted(kinds.items())) or 'none'}; its tool off the goals by "
            f"{miss:.1f} mm, median over tasks of the median); cycle time worst vs nominal "
            f"median +{worst:.1f}%, p90 - median {p90:.3f} s")


def objective_figures(plain: list[tuple[dict, Path]], robust: list[tuple[dict, Path]]) -> str:
    """Robust against plain over the tasks both solve: feasible share, cycle time, CPU per evaluation."""
    both = [(p, pf, r, rf) for (p, pf), (r, rf) in zip(plain, robust) if p and r and p.get("success") and r.get("success")]
    if not both:
        return "no task solved by both objectives"
    lines = []
    for name, i in (("plain", 0), ("robust", 2)):
        runs = [b[i] for b in both]
        folders = [b[i + 1] for b in both]
        cpu = [cpu_per_evaluation(f) for f in folders]
        share = _median([r["placements"][0]["robustness"]["feasible_share"] for r in runs
                         if r["placements"][0].get("robustness")])
        lines.append(f"{name:>6}: feasible share median {100 * share:.0f}%, mean best cycle "
                     f"{np.mean([r['best_cost_s'] for r in runs]):.3f} s, CPU per evaluation median "
                     f"{_median([c[0] for c in cpu]) * 1e3:.1f} ms (per success {_median([c[1] for c in cpu]) * 1e3:.1f} ms), "
                     f"evaluations median {_median([r['evaluations'] for r in runs]):.0f}")
    return f"over {len(both)} tasks both solve:\n    " + "\n    ".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=None, help="task files or SET/INDEX (default: see the module doc)")
    ap.add_argument("--optimizers", nargs="+", default=["random", "sgd"])
    ap.add_argument("--budget", type=float, default=60.0, help="CPU seconds per solve (default 60)")
    ap.add_argument("--samples", type=int, default=32, help="mounting errors per reported base (default 32)")
    ap.add_argument("--out", type=Path, default=Path("out/bench_placements"))
    ap.add_argument("--workers", type=int, default=1, help="solves at once, each its own process (default 1)")
    args = ap.parse_args(argv)
    if args.workers < 1:
        ap.error(f"--workers must be at least 1, but got {args.workers}")
    tasks = [resolve(t) for t in args.tasks] if args.tasks else default_tasks()
    missing = [t for t in tasks if not t.is_file()]
    if missing:
        print(f"bench_placements: error: missing task files, e.g. {missing[0]}", file=sys.stderr)
        return 1
    args.out.mkdir(parents=True, exist_ok=True)
    jobs = [(t, optimizer, objective) for optimizer in args.optimizers for objective in OBJECTIVES for t in tasks]
    pool = ThreadPoolExecutor(max_workers=args.workers)  # threads: every solve is its own process
    try:
        runs = [f.result() for f in [pool.submit(solve_once, *job, args.out, args) for job in jobs]]
    finally:
        pool.shutdown(cancel_futures=True)  # Ctrl-C: start no further solve; the running ones end
    results: dict[tuple[str, str], list[tuple[dict | None, Path]]] = {}
    for (t, optimizer, objective), run in zip(jobs, runs):
        results.setdefault((optimizer, objective), []).append((run, args.out / run_name(t, optimizer, objective)))
    print(f"\n{len(tasks)} tasks, space xyz, budget {args.budget:g} s CPU, seed 1, {args.samples} mounting errors "
          f"(±1 cm, ±1 deg, seed 0) per reported base")
    for optimizer in args.optimizers:
        plain = [r for r, _ in results[optimizer, "plain"] if r]
        print(f"\n{optimizer}")
        print(f"  alternatives (K=3, plain): {alternatives_figures(plain)}")
        print(f"  robustness (plain): {robustness_figures(plain)}")
        print(f"  objective: {objective_figures(results[optimizer, 'plain'], results[optimizer, 'robust'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
