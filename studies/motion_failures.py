"""The motion failures of a bench_solver run, replayed: why they fail and how many the rescue saves.

``studies/bench_solver.py`` draws every base position from one generator (seed 2024), one
``rng.uniform(lo, hi)`` per row, tasks in order. This study replays those draws to recover the exact
base of every row of a bench_solver CSV, re-evaluates the rows whose stage is 'motion' (and a sample of
successes) and prints, per failure:

* the first tour by the straight-line bound and which of its edges collide,
* the repairs tried (via searches: one via found / two vias found / none; KTO; the rescue's via
  searches) and the edge states at the end (how many straight edges were checked and collided),
* the verdict without the rescue (``MotionOptions(rescue_repairs=0)``, the cascade as before) and with
  it (the defaults), with the CPU of each evaluation and the validator's verdict on each rescue.

Then the figures: rescued failures of the CSV, the median CPU of the rescued evaluations and the CPU of
the failures that stay failures, and the check that successes keep exactly their cost and trajectory
(against the CSV's cost and against the run without the rescue).

    python studies/motion_failures.py                      # every motion failure of bench_solver_s6.csv
    python studies/motion_failures.py --limit 5 --successes 20
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))

from bench_solver import SIMPLE  # noqa: E402  (the same task files)

DEFAULT_CSV = ROOT / "out" / "bench_solver_s6.csv"


def replay_bases(df: pd.DataFrame, seed: int = 2024) -> list[np.ndarray]:
    """The base position [m] of every row of a bench_solver CSV (rows in evaluation order): the
    generator's draws, one per row, from each task's basePlacement box."""
    from drake_bpo.model.task import load_task

    rng = np.random.default_rng(seed)
    bases: list[np.ndarray] = []
    for task, rows in df.groupby("task", sort=False):
        lo, hi = load_task(SIMPLE / f"{task}.json").base.position_bounds()
        bases += [rng.uniform(lo, hi) for _ in range(len(rows))]
    return bases


class Trace:
    """Records what one evaluation's motion stage tried, by wrapping the repair functions of
    ``drake_bpo.pipeline.motion.repairs`` while it runs, and keeping the EdgeBook the planner builds."""

    def __init__(self, planner):
        import drake_bpo.pipeline.motion.planner as motion
        import drake_bpo.pipeline.motion.repairs as repairs

        self.planner, self.motion, self.repairs = planner, motion, repairs
        self.events: list[tuple] = []
        self.books: list = []
        self._saved = {}

    def __enter__(self):
        p, ev, books = self.repairs, self.events, self.books
        names = ("via_path", "find_via", "find_two_vias", "kto_path")
        self._saved = {n: getattr(p, n) for n in names}

        def wrap(name, f):
            def g(*args, **kw):
                t0 = time.process_time()
                out = f(*args, **kw)
                kind = name
                if name == "kto_path":  # from the straight line (a repair) or smoothing a via path
                    kind = "kto" if kw.get("max_duration") is None else "smooth"
                ev.append((kind, out is not None, time.process_time() - t0))
                return out
            return g

        for n, f in self._saved.items():
            setattr(p, n, wrap(n, f))
        base = self.motion.EdgeBook

        class RecordingBook(base):
            def __init__(self, *a, **k):
                super().__init__(*a, **k)
                books.append(self)

        self._book_class = base
        self.motion.EdgeBook = RecordingBook
        return self

    def __exit__(self, *exc):
        for n, f in self._saved.items():
            setattr(self.repairs, n, f)  # back to the module's functions
        self.motion.EdgeBook = self._book_class
        return False

    def summary(self, max_repairs: int) -> str:
        """The via searches (each: one via found, two vias found, or neither) of the cascade and of the
        rescue (those after the first ``max_repairs``), KTO from the straight line, and the edge states."""
        searches, current = [], []
        for e in self.events:
            if e[0] in ("find_via", "find_two_vias"):
                current.append(e)
            elif e[0] == "via_path":
                searches.append((e, current))
                current = []

        def describe(group, name):
            if not group:
                return ""
            one = sum(any(x[0] == "find_via" and x[1] for x in sub) for _, sub in group)
            two = sum(any(x[0] == "find_two_vias" and x[1] for x in sub) for _, sub in group)
            cpu = sum(e[2] for e, _ in group)
            return (f"{name} {len(group)}: one via {one}, two vias {two}, none {len(group) - one - two} "
                    f"({cpu / len(group):.3f} s each)")

        ktos = [e for e in self.events if e[0] == "kto"]
        parts = [describe(searches[:max_repairs], "via searches") or "no via search",
                 f"KTO from the line {sum(e[1] for e in ktos)} of {len(ktos)}"]
        if searches[max_repairs:]:
            parts.append(describe(searches[max_repairs:], "rescue via searches"))
        if self.books:
            st = Counter(r.state.name for r in self.books[0].records.values())
            parts.append("edges " + ", ".join(f"{k} {v}" for k, v in sorted(st.items())))
        return "; ".join(parts)


def first_tour_edges(solver, X_WB, solutions) -> str:
    """The first tour by the straight-line bound and which of its straight edges collide."""
    from drake_bpo.pipeline.motion import TourGraph

    planner, scene = solver.motion, solver.scene
    n = len(solutions)
    graph = TourGraph(planner.nodes(solutions), planner.v_max, planner.a_max,
                      None if solver.free_order else [tuple(range(n))])
    tour = graph.best_tour()
    if tour is None:
        return "no tour"
    out = []
    for a, i, b, j in tour.edges():
        free = scene.at(X_WB).edge_free(graph.nodes[a][i], graph.nodes[b][j])
        out.append(f"{a}->{b} {'free' if free else 'COLLIDES'}")
    return f"bound {tour.cost:.2f} s: " + ", ".join(out)


def spread(rows: pd.DataFrame, n: int) -> pd.DataFrame:
    """n rows spread evenly over ``rows`` (all of them when there are fewer)."""
    if n >= len(rows):
        return rows
    return rows.iloc[np.linspace(0, len(rows) - 1, n).astype(int)] if n > 0 else rows.iloc[0:0]


def success_sample(df: pd.DataFrame, n: int) -> pd.DataFrame:
    """n successful rows for the unchanged check: up to half of them among the successes that needed a
    repair (their search went deepest: vias, KTO, shifted nodes), the rest among the all-straight ones,
    each spread over the tasks."""
    done = df[df["stage"] == "done"]
    repaired = done[done["motion"].fillna("") != "straight:3"]
    some = spread(repaired, n // 2)
    return pd.concat([some, spread(done.drop(some.index), n - len(some))]).sort_index()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--csv", type=Path, default=DEFAULT_CSV, help="a bench_solver CSV (rows in evaluation order)")
    ap.add_argument("--seed", type=int, default=2024, help="bench_solver's --seed")
    ap.add_argument("--limit", type=int, default=None, help="only the first N motion failures")
    ap.add_argument("--successes", type=int, default=100, help="successful rows re-evaluated for the unchanged check")
    args = ap.parse_args(argv)
    from pydrake.math import RigidTransform

    from drake_bpo.pipeline.solver import SolverOptions, TaskSolver
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    if not SIMPLE.is_dir() or not args.csv.is_file():
        print(f"needs {SIMPLE} and {args.csv}", file=sys.stderr)
        return 1
    df = pd.read_csv(args.csv)
    df["base"] = replay_bases(df, args.seed)
    fails = df[df["stage"] == "motion"]
    if args.limit is not None:
        fails = fails.head(args.limit)
    succ = success_sample(df, args.successes)

    new_opt = SolverOptions()
    old_opt = replace(new_opt, motion=replace(new_opt.motion, rescue_repairs=0))
    solvers: dict[tuple[str, int], TaskSolver] = {}

    def solver(task, which: int) -> TaskSolver:
        key = (str(task), which)
        if key not in solvers:
            solvers[key] = TaskSolver(load_task(SIMPLE / f"{task}.json"), options=(old_opt, new_opt)[which])
        return solvers[key]

    print(f"{len(fails)} motion failures of {args.csv} (of {int(df['stage'].isin(['motion', 'timing', 'done']).sum())} "
          f"IK-feasible rows)\n")
    rows = []
    for _, row in fails.iterrows():
        X_WB = RigidTransform(row["base"])
        old_s = solver(row["task"], 0)
        with Trace(old_s.motion) as tr_old:
            old = old_s.evaluate(X_WB)
        new_s = solver(row["task"], 1)
        with Trace(new_s.motion) as tr_new:
            new = new_s.evaluate(X_WB)
        valid = ""
        if new.success:
            rep = validate(new_s.task, new.to_solution(new_s))
            valid = "valid" if rep.valid else "INVALID: " + "; ".join(rep.reasons)
        rows.append({"task": row["task"], "sample": row["sample"], "old_stage": old.stage, "reproduced": old.stage == "motion",
                     "old_cpu": old.cpu_time, "rescued": new.success, "new_stage": new.stage, "new_cpu": new.cpu_time,
                     "valid": valid == "valid" if new.success else None, "cost": new.cost})
        print(f"task {row['task']} sample {row['sample']}: postures {[len(s) for s in old.ik_solutions]}; "
              f"first tour {first_tour_edges(old_s, X_WB, old.ik_solutions)}")
        print(f"  without rescue: {old.stage} ({old.reason or 'ok'}), {old.cpu_time:.2f} s CPU; {tr_old.summary(old_opt.motion.max_repairs)}")
        print(f"  with rescue:    {new.stage} ({new.reason or f'cycle {new.cost:.3f} s, {new.motion_methods}, {valid}'}), "
              f"{new.cpu_time:.2f} s CPU; {tr_new.summary(new_opt.motion.max_repairs)}", flush=True)

    res = pd.DataFrame(rows)
    print(f"\nreplay reproduces stage 'motion' (no rescue): {int(res['reproduced'].sum())} of {len(res)}")
    print(f"rescued without the change: {int((res['old_stage'] != 'motion').sum())} of {len(res)}")
    resc = res[res["rescued"]]
    stay = res[~res["rescued"]]
    print(f"rescued with the rescue (rescue_repairs={new_opt.motion.rescue_repairs}): {len(resc)} of {len(res)}; "
          f"valid at the {new_opt.margin * 1000:.0f} mm margin: {int(resc['valid'].sum())} of {len(resc)}")
    print(f"CPU of those failures without the rescue: median {res['old_cpu'].median():.2f} s, "
          f"range {res['old_cpu'].min():.2f}-{res['old_cpu'].max():.2f} s")
    if len(resc):
        print(f"CPU of the rescued evaluations: median {resc['new_cpu'].median():.2f} s, max {resc['new_cpu'].max():.2f} s")
    if len(stay):
        print(f"CPU of the failures that stay failures: median {stay['new_cpu'].median():.2f} s, "
              f"range {stay['new_cpu'].min():.2f}-{stay['new_cpu'].max():.2f} s")
    feasible = int(df["stage"].isin(["motion", "timing", "done"]).sum())
    ok = int(df["stage"].isin(["timing", "done"]).sum())
    print(f"motion share of the CSV: {ok} of {feasible} = {100 * ok / feasible:.1f}% -> with these rescues "
          f"{ok + len(resc)} of {feasible} = {100 * (ok + len(resc)) / feasible:.1f}%")

    # successes keep their cost and trajectory
    same = 0
    worst = 0.0
    for _, row in succ.iterrows():
        X_WB = RigidTransform(row["base"])
        old = solver(row["task"], 0).evaluate(X_WB)
        new = solver(row["task"], 1).evaluate(X_WB)
        d = max(abs(new.cost - row["cost"]), abs(new.cost - old.cost))
        worst = max(worst, d)
        traj_same = (new.trajectory is not None and old.trajectory is not None
                     and np.array_equal(new.trajectory.q, old.trajectory.q))
        same += bool(new.success and old.success and d <= 1e-9 and traj_same)
    print(f"successes unchanged (cost within 1e-9 s of the CSV and of the run without the rescue, same "
          f"trajectory): {same} of {len(succ)}; largest cost difference {worst:.2e} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
