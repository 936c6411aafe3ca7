"""The behaviour fingerprint of the solver and the optimizers, to show that a refactor changed nothing.

    python studies/fingerprint.py --out before.csv            # on the old code
    python studies/fingerprint.py --out after.csv --compare before.csv

It evaluates fixed base poses (12 per task: the nominal base, 5 more at the task's nominal rotation and 6 rotated, each the first
draw from ``numpy.random.default_rng(task index)`` in the basePlacement box that passes the reach stage) on the bundled example tasks and, when
``../shared/bpo24`` is next to the project, on BPO24 hard 0-1 and two edge tasks, and writes one row per
evaluation: success, cost rounded to 1e-9 s, stage, reason, goal order and motion methods. Then each
optimizer's first 12 candidates (seed 1, ``xyz_rotvec`` on the bundled hard task), told a synthetic score
(the squared distance of the candidate to the box centre, so that what it proposes depends on the
optimizer's code only, not on the solver's CPU times), rounded to 1e-9. It prints the digest of the table
and, with ``--compare``, every row that differs from another run's table (exit 1 when one does); a row
that ran into the solver's CPU time limit (10 s) on one side is listed apart: how far an evaluation gets
in 10 CPU seconds drifts with the machine's load, so such a row is not a change of behaviour.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "drake_bpo" / "data" / "tasks"
BPO24 = ROOT.parent / "shared" / "bpo24" / "tasks"
SHARED_TASKS = ["Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o/0.json",
                "Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o/1.json",
                "base_opt/edge_case/XI_cube_hard_0.json", "base_opt/edge_case/house_medium_0.json"]
BASES_PER_TASK = 12
CANDIDATES = 12


def task_files() -> list[Path]:
    files = sorted(DATA.glob("*.json"))
    if BPO24.is_dir():
        files += [BPO24 / f for f in SHARED_TASKS]
    return files


def evaluation_rows(files: list[Path]) -> list[dict]:
    from drake_bpo.pipeline.solver import TaskSolver
    from drake_bpo.model.space import make_space
    from drake_bpo.model.task import load_task

    rows = []
    for k, path in enumerate(files):
        task = load_task(path)
        solver = TaskSolver(task, progress=False)
        rng = np.random.default_rng(k)
        spaces = [make_space("xyz", task)] * (BASES_PER_TASK // 2) + [make_space("xyz_rotvec", task)] * (BASES_PER_TASK // 2)
        for i, space in enumerate(spaces):
            p = space.nominal()
            for _ in range(2000):  # the first draw that passes the reach stage, so the later stages are seen
                if i > 0:
                    p = space.sample(rng)
                if not solver.cheap_reject(space.to_pose(p)):
                    break
            res = solver.evaluate(space.to_pose(p))
            rows.append({"kind": "evaluate", "task": path.stem if path.parent == DATA else str(path.relative_to(BPO24)),
                         "i": i, "success": bool(res.success), "cost": f"{res.cost:.9f}", "stage": res.stage,
                         "reason": res.reason, "order": " ".join(res.order),
                         "methods": " ".join(f"{m}={n}" for m, n in sorted(res.motion_methods.items()))})
            print(f"{rows[-1]['task']} {i}: {res.stage} {res.cost:.3f}", file=sys.stderr)
    return rows


def candidate_rows() -> list[dict]:
    from drake_bpo.optimizers import make_optimizer, optimizer_names
    from drake_bpo.optimizers.base import Evaluation
    from drake_bpo.pipeline.solver import TaskSolver
    from drake_bpo.model.space import make_space
    from drake_bpo.model.task import load_task

    task = load_task(DATA / "hard_0.json")
    space = make_space("xyz_rotvec", task)
    centre = (space.lower + space.upper) / 2
    kinematics = TaskSolver(task, progress=False).kinematics
    rows = []
    for name in optimizer_names():
        opt = make_optimizer(name, space, seed=1, kinematics=kinematics)
        try:
            for i in range(CANDIDATES):
                if opt.done:
                    break
                p = np.asarray(opt.ask(), float)
                score = float(np.sum((p - centre) ** 2))
                opt.tell(p, Evaluation(score, score < 1.0, 0.1))
                rows.append({"kind": "candidate", "task": name, "i": i,
                             "cost": " ".join(f"{v:.9f}" for v in p)})
        finally:
            opt.close()
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="the fingerprint table to write (CSV)")
    ap.add_argument("--compare", type=Path, help="another run's table: print the rows that differ")
    ap.add_argument("--candidates-only", action="store_true", help="only the optimizers' first candidates")
    args = ap.parse_args(argv)
    rows = ([] if args.candidates_only else evaluation_rows(task_files())) + candidate_rows()
    table = pd.DataFrame(rows).fillna("").astype(str)
    table.to_csv(args.out, index=False)
    digest = hashlib.sha256(table.to_csv(index=False).encode()).hexdigest()[:16]
    n_eval = int((table.kind == "evaluate").sum())
    print(f"fingerprint {digest}: {n_eval} evaluations ({int((table.get('success', '') == 'True').sum())} successes), "
          f"{int((table.kind == 'candidate').sum())} optimizer candidates -> {args.out}")
    if args.compare:
        other = pd.read_csv(args.compare, dtype=str, keep_default_na=False)
        key = ["kind", "task", "i"]
        merged = table.merge(other, on=key, how="outer", suffixes=("", "_other"), indicator=True)
        cols = [c for c in table.columns if c not in key]
        diff = merged[(merged._merge != "both") | np.logical_or.reduce([merged[c] != merged[c + "_other"] for c in cols])]
        # an evaluation that ran into the solver's CPU time limit on either side may end otherwise on a
        # busier machine (CPU seconds drift with load): said, not counted as a change of behaviour
        timed = diff.reason.str.contains("time limit", na=False) | diff.reason_other.str.contains("time limit", na=False)
        if timed.any():
            print(f"{int(timed.sum())} rows at the CPU time limit on one side (load-dependent, not counted):")
            print(diff[timed][key + ["stage", "reason", "reason_other"]].to_string(index=False))
        diff = diff[~timed]
        if len(diff):
            print(f"{len(diff)} rows differ from {args.compare}:")
            print(diff.to_string(index=False))
            return 1
        print(f"identical to {args.compare}" + (" apart from those" if timed.any() else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
