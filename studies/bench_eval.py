"""What one evaluation of a base pose costs, old code against new, at the same bases, in one run.

Prints the figures of the issue "An evaluation in milliseconds" (closed-form IK, the rest of the
pipeline profiled to match):

``speed``      at the same bases (seeded uniform positions that pass the reach test: 20 per task of the
               BPO24 tuning tasks simple ``3g_3o/0..19`` and hard ``5g_5o/0..9``, 10 per generated task
               with 3, 5 and 10 goals, 5 tasks each), every base evaluated by the code before
               (``--python``: another checkout's interpreter, e.g. a ``git worktree`` of the old commit)
               and by this code, task by task in turn: the pose-IK stage per goal, evaluations that
               fail at IK, successful evaluations per set (median CPU [ms], ratio), the CPU per goal of
               the new code (linear in goals?), and the verdicts: feasible before → feasible after,
               and how the cost moved. With ``--robot`` (a URDF arm; no value: UR10 of
               example-robot-data) the same for that arm, 10 bases per task.
               The new code's straight segments kept by the torque screen are
               checked again at every torque sample (``timing.within_torque_limits``: disagreements).
``postures``   at IK-feasible bases of the tuning tasks (2 per task), the postures per goal of the
               closed form and of the numerical flip search (``IKOptions(analytic=False)``, the code
               before) against a 200-start random search of the same pose program (new code only).
``quality``    ``drake-bpo bench`` (``--optimizers``, ``--budget`` s CPU, seed 1, space xyz, file order)
               on simple 0–19 and hard 0–9 (``--sets``) with the code before (``--python``) and this
               code, task by task in turn (both under the same machine load): solved tasks, and the mean
               best cycle time and the evaluations over the tasks both codes solved, per set and optimizer.

    python studies/bench_eval.py speed postures --python ../old/.venv/bin/python
    python studies/bench_eval.py speed --robot --python ../old/.venv/bin/python --out out/bench_eval_ur10
    python studies/bench_eval.py quality --python ../old/.venv/bin/python --budget 60 --sets hard

Rows go to ``--out`` (default ``out/bench_eval``) as CSV; a finished part's CSV is read back, not
run again (delete it to re-run).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
TUNING = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot"
SETS = {"simple": [TUNING / "3g_3o" / f"{i}.json" for i in range(20)],
        "hard": [TUNING / "5g_5o" / f"{i}.json" for i in range(10)]}
GENERATED = {f"g{n}": n for n in (3, 5, 10)}
STAGES = ("ik", "collision_free_ik", "motion", "timing")


def task_files(out: Path) -> dict[str, list[Path]]:
    """The task files per set: the tuning sets and the generated ones (written to ``out/tasks``)."""
    from drake_bpo.model.generate import generate_task

    files = dict(SETS)
    folder = out / "tasks"
    folder.mkdir(parents=True, exist_ok=True)
    for name, n in GENERATED.items():
        files[name] = []
        for seed in range(5):
            path = folder / f"{name}_{seed}.json"
            if not path.exists():
                path.write_text(json.dumps(generate_task("simple", seed, goals=n)))
            files[name].append(path)
    return files


def reachable_bases(path: Path, count: int, seed: int, robot: str | None = None) -> list[list[float]]:
    """The first ``count`` seeded uniform base positions [m] of the task's box that pass the reach
    stage (the reach test is the same in the old and the new code) of the bundled robot, or of the
    URDF arm ``robot``."""
    from pydrake.math import RigidTransform

    from drake_bpo.model.task import load_task
    from drake_bpo.model.urdf_robot import load_robot
    from drake_bpo.pipeline.solver import TaskSolver

    task = load_task(path)
    solver = TaskSolver(task, load_robot(robot) if robot else None)
    rng = np.random.default_rng(seed)
    lo, hi = task.base.position_bounds()
    out = []
    for _ in range(200 * count):
        p = rng.uniform(lo, hi)
        if not solver.cheap_reject(RigidTransform(p)):
            out.append(p.tolist())
            if len(out) == count:
                break
    return out


# ---- the worker: runs under either interpreter ----------------------------------------------------
def worker(jobs_file: Path, rows_file: Path, audit: bool) -> None:
    """Evaluate every (set, task file, base) of ``jobs_file`` with this interpreter's drake_bpo; one
    JSON row per evaluation to ``rows_file``."""
    from pydrake.math import RigidTransform

    try:
        from drake_bpo.model.task import load_task
        from drake_bpo.model.urdf_robot import load_robot
        from drake_bpo.pipeline.solver import TaskSolver
    except ImportError:  # a checkout from before the layout by layer (the code before, --python)
        from drake_bpo.solver import TaskSolver  # old flat paths: the code before
        from drake_bpo.task import load_task  # old flat paths: the code before
        from drake_bpo.urdf_robot import load_robot  # old flat paths: the code before

    jobs = json.loads(jobs_file.read_text())
    with rows_file.open("w") as f:
        for job in jobs:
            robot = job.get("robot")
            solver = TaskSolver(load_task(job["task_file"]), load_robot(robot) if robot else None)
            for k, p in enumerate(job["bases"]):
                r = solver.evaluate(RigidTransform(np.asarray(p, float)))
                row = {"set": job["set"], "task": Path(job["task_file"]).stem, "base": k,
                       "goals": len(solver.goals), "success": bool(r.success), "cost": float(r.cost),
                       "stage": r.stage, "reason": r.reason, "cpu_s": r.cpu_time,
                       "ik_per_goal": [len(s) for s in r.ik_solutions],
                       "straight_only": bool(r.success) and set(r.motion_methods) <= {"straight"},
                       **{f"t_{s}": r.stage_times.get(s, math.nan) for s in STAGES}}
                if audit and r.success:
                    row["screen_disagrees"] = _screen_disagreements(solver, r)
                f.write(json.dumps(row) + "\n")


def _screen_disagreements(solver, result) -> int:
    """How many of the cycle's straight segments the torque screen kept that the full check (every
    torque sample) rejects."""
    import drake_bpo.pipeline.timing as tm

    if not solver.torque:
        return 0
    placed = solver.scene.at(result.X_WB)
    tau_max = solver.scene.limits.tau_max
    bad = 0
    for piece in result.trajectory.pieces:
        seg = piece.segment
        parts = getattr(seg, "parts", None) or [seg]
        for part in parts:
            if isinstance(part, tm.StraightSegment) and part.duration > 0:
                tau = tm.inverse_dynamics(placed, *part.sample(tm.torque_check_times(part)))
                bad += int(not np.all(np.abs(tau) <= tau_max[None, :]))
    return bad


def run_code(python: str, jobs: list[dict], out: Path, name: str, audit: bool) -> list[dict]:
    """Run :func:`worker` for these jobs under ``python``; its rows."""
    jobs_file, rows_file = out / f"jobs_{name}.json", out / f"rows_{name}.jsonl"
    jobs_file.write_text(json.dumps(jobs))
    cmd = [python, str(Path(__file__).resolve()), "_worker", str(jobs_file), str(rows_file)]
    subprocess.run(cmd + (["--audit"] if audit else []), check=True)
    return [json.loads(line) for line in rows_file.read_text().splitlines()]


def part_speed(args) -> list[dict]:
    out = Path(args.out)
    files = task_files(out)
    rows = []
    robot = str(args.robot) if args.robot else None
    for set_name, paths in files.items():
        count = 10 if set_name in GENERATED or robot else 20
        for i, path in enumerate(paths):
            jobs = [{"set": set_name, "task_file": str(path), "robot": robot,
                     "bases": reachable_bases(path, count, seed=i, robot=robot)}]
            tag = f"{set_name}_{path.stem}"
            codes = [("before", args.python), ("after", sys.executable)] if args.python else [("after", sys.executable)]
            for code, python in codes:  # old and new in turn, task by task: the same drift for both
                for r in run_code(python, jobs, out, f"{code}_{tag}", audit=code == "after"):
                    rows.append({"code": code, **r, "ik_per_goal": " ".join(map(str, r["ik_per_goal"]))})
            print(f"{tag}: done", flush=True)
    return rows


def part_postures(args) -> list[dict]:
    from dataclasses import replace

    from pydrake.math import RigidTransform

    from drake_bpo.pipeline.ik import GoalIK, IKOptions, angular_distance
    from drake_bpo.model.robot import one_turn
    from drake_bpo.pipeline.solver import TaskSolver
    from drake_bpo.model.task import load_task

    rows = []
    for set_name, paths in SETS.items():
        for path in paths:
            solver = TaskSolver(load_task(path))
            numerical = GoalIK(solver.scene, replace(solver.ik.options, analytic=False))
            ik, lim = solver.ik, solver.scene.limits
            rng = np.random.default_rng(int(path.stem))
            bases = 0
            for p in reachable_bases(path, 40, seed=int(path.stem)):
                placed = solver.scene.at(RigidTransform(np.asarray(p)))
                if bases == 2:
                    break
                if not all(ik.solve_goal(i, placed).solutions for i in range(len(solver.goals))):
                    continue
                bases += 1
                for i in range(len(solver.goals)):
                    closed = ik.postures(i, placed)[0]
                    flips = numerical.postures(i, placed)[0]
                    prog = ik._program(i, False)
                    long: list[np.ndarray] = []
                    for q0 in rng.uniform(*one_turn(lim.q_lower, lim.q_upper), (args.starts, len(lim.q_lower))):
                        q = prog.solve(placed, q0)
                        if q is not None and not any(angular_distance(q, x) < ik.options.distinct for x in long):
                            long.append(q)

                    def missed(found):
                        return sum(not any(angular_distance(q, x) < ik.options.distinct for x in found) for q in long)
                    rows.append({"set": set_name, "task": path.stem, "base": bases - 1, "goal": i,
                                 "closed_form": len(closed), "flips": len(flips), "random": len(long),
                                 "closed_form_missed": missed(closed), "flips_missed": missed(flips),
                                 "closed_form_extra": sum(not any(angular_distance(q, x) < ik.options.distinct
                                                                  for x in long) for q in closed)})
            print(f"{set_name} {path.stem}: {bases} bases", flush=True)
    return rows


def part_quality(args) -> list[dict]:
    """``drake-bpo bench`` per task, the code before and this code in turn (so that both see the same
    machine load), each task's runs in a folder of its own under ``--out`` (resumed when begun)."""
    import pandas as pd

    out = Path(args.out)
    rows = []
    codes = [("before", Path(args.python).parent), ("after", Path(sys.executable).parent)] if args.python \
        else [("after", Path(sys.executable).parent)]
    for set_name in args.sets:
        for path in SETS[set_name]:
            for code, bindir in codes:
                folder = out / f"quality_{code}_{set_name}" / path.stem
                cmd = [str(bindir / "drake-bpo"), "bench", "--tasks", str(path), "--optimizers",
                       *args.optimizers, "--spaces", "xyz", "--seeds", "1", "--budget", str(args.budget),
                       "--workers", str(args.workers), "--no-progress", "--goal-order", "file", "--out", str(folder)]
                print(f"{set_name} {path.stem} {code}: drake-bpo bench ... {folder}", flush=True)
                subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)  # resumes a folder it began
                index = folder / "index.csv"
                if not index.is_file():
                    continue
                for rec in pd.read_csv(index).to_dict("records"):
                    rows.append({"code": code, "set": set_name, "optimizer": rec["optimizer"],
                                 "task_file": rec["task_file"], "success": rec["success"],
                                 "best_cost": rec["best_cost"], "valid": rec["valid"],
                                 "evaluations": rec.get("n_evals", np.nan)})
    return rows


# ---- the figures ------------------------------------------------------------------------------------
def _ms(x) -> str:
    return f"{1000 * x:.1f} ms" if np.isfinite(x) else "-"


def summarize(part: str, df) -> None:
    import pandas as pd

    if part == "speed":
        codes = sorted(df["code"].unique())
        key = ["set", "task", "base"]
        print("\n== pose IK stage per goal (evaluations that reached IK), median CPU ==")
        reached = df[df["stage"] != "reach"]
        per_goal = {c: (reached[reached.code == c]["t_ik"] / reached[reached.code == c]["goals"]).median()
                    for c in codes}
        print("  " + ", ".join(f"{c} {_ms(v)}" for c, v in per_goal.items())
              + (f"; ratio {per_goal['before'] / per_goal['after']:.0f}x" if len(codes) == 2 else ""))
        wide = df.pivot_table(index=key, columns="code", values=["cpu_s", "success", "cost", "stage"],
                              aggfunc="first") if len(codes) == 2 else None
        if wide is not None:
            both_ik = wide[(wide[("stage", "before")] == "ik") & (wide[("stage", "after")] == "ik")]
            b, a = both_ik[("cpu_s", "before")].median(), both_ik[("cpu_s", "after")].median()
            print(f"\n== evaluations that fail at IK in both (n = {len(both_ik)}), median CPU ==\n"
                  f"  before {_ms(b)}, after {_ms(a)}; ratio {b / a:.0f}x")
        print("\n== successful evaluations, median CPU ==")
        for set_name, g in df[df.success].groupby("set", sort=False):
            m = {c: g[g.code == c]["cpu_s"].median() for c in codes}
            goals = int(g["goals"].iloc[0])
            stages = ", ".join(f"{s} {_ms(g[g.code == 'after'][f't_{s}'].median())}" for s in STAGES)
            print(f"  {set_name:7s} ({goals:2d} goals, n = {len(g[g.code == 'after'])}): "
                  + ", ".join(f"{c} {_ms(v)}" for c, v in m.items())
                  + (f"; ratio {m['before'] / m['after']:.1f}x" if len(codes) == 2 else "")
                  + f"; after per goal {_ms(m['after'] / goals)}; after's stages: {stages}")
        if wide is not None:
            sb, sa = wide[("success", "before")].astype(bool), wide[("success", "after")].astype(bool)
            cb, ca = wide[("cost", "before")], wide[("cost", "after")]
            both = sb & sa
            d = (ca - cb)[both]
            print(f"\n== verdicts at the same {len(wide)} bases ==\n"
                  f"  feasible before: {int(sb.sum())}; of those feasible after: {int((sb & sa).sum())}; "
                  f"feasible after only: {int((sa & ~sb).sum())}\n"
                  f"  cost after - before over the {int(both.sum())} feasible in both: "
                  f"<= +1e-6 s at {int((d <= 1e-6).sum())}, lower at {int((d < -1e-6).sum())} "
                  f"(by {(-d[d < -1e-6]).median() if (d < -1e-6).any() else 0:.3f} s median, "
                  f"{(-d[d < -1e-6]).max() if (d < -1e-6).any() else 0:.3f} s max), higher at "
                  f"{int((d > 1e-6).sum())} (by {d[d > 1e-6].max() if (d > 1e-6).any() else 0:.3f} s max)")
            so = df.pivot_table(index=key, columns="code", values="straight_only", aggfunc="first")
            higher = (d > 1e-6).reindex(so.index, fill_value=False)
            straight = so["before"].astype(bool) & so["after"].astype(bool)
            print(f"  higher where both tours are all straight: {int((higher & straight).sum())}; where a "
                  f"segment is repaired (vias/KTO: heuristic, seeded from the base): {int((higher & ~straight).sum())}")
            worse = wide[sb & ~sa]
            for idx, r in worse.iterrows():
                print(f"  feasible before only: {idx}, after stage {r[('stage', 'after')]}")
        if "screen_disagrees" in df:
            s = df[df.code == "after"]["screen_disagrees"].dropna()
            print(f"\n== torque screen: kept straight segments the full check rejects: {int(s.sum())} "
                  f"(over {len(s)} successful evaluations) ==")
    elif part == "postures":
        n = len(df)
        print(f"\n== postures per goal against a {ARGS.starts}-start random search, {n} goal-base pairs ==")
        for col in ("closed_form", "flips"):
            ok = int((df[f"{col}_missed"] == 0).sum())
            print(f"  {col:12s}: pairs with every random-search posture found {ok}/{n} "
                  f"({ok / n:.1%}); postures found {int(df[col].sum())}, missed {int(df[f'{col}_missed'].sum())}")
        print(f"  the random search's postures: {int(df['random'].sum())}; closed-form postures it did not "
              f"find: {int(df['closed_form_extra'].sum())}")
    elif part == "quality":
        print("\n== quality: solved tasks; mean best cycle time and evaluations over the tasks every code solved ==")
        codes = sorted(df["code"].unique(), key=lambda c: c != "before")
        for (set_name, opt), x in df.groupby(["set", "optimizer"], sort=False):
            solved = x[x["success"].astype(bool) & x["valid"].fillna(False).astype(bool)]
            common = set.intersection(*(set(solved[solved.code == c]["task_file"]) for c in codes))
            for code in codes:
                mine = x[x.code == code]
                s = solved[(solved.code == code) & solved["task_file"].isin(common)]
                print(f"  {set_name:6s} {opt:7s} {code:6s}: {len(solved[solved.code == code])}/{len(mine)} solved; "
                      f"over the {len(common)} solved by all: mean best {s['best_cost'].mean():.3f} s, "
                      f"evaluations {int(s['evaluations'].sum())}")


ARGS: argparse.Namespace


def main(argv: list[str] | None = None) -> int:
    global ARGS
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_worker"]:
        worker(Path(argv[1]), Path(argv[2]), "--audit" in argv)
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("parts", nargs="+", choices=("speed", "postures", "quality"))
    ap.add_argument("--python", help="the interpreter of the code before (its own drake_bpo)")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench_eval"))
    ap.add_argument("--starts", type=int, default=200, help="random starts per goal (postures)")
    ap.add_argument("--budget", type=float, default=60.0, help="CPU seconds per run (quality)")
    ap.add_argument("--workers", type=int, default=1, help="bench workers (quality)")
    ap.add_argument("--optimizers", nargs="+", default=["random", "sgd", "tpe"], help="(quality)")
    ap.add_argument("--sets", nargs="+", choices=tuple(SETS), default=list(SETS),
                    help="the tuning sets of the quality part (default: both)")
    ap.add_argument("--robot", nargs="?", const="ur10", default=None,
                    help="(speed) a URDF arm instead of the bundled robot; without a value UR10 of "
                         "example-robot-data (the robots extra); 10 bases per task")
    ARGS = args = ap.parse_args(argv)
    import pandas as pd

    if args.robot == "ur10":
        from drake_bpo.model.urdf_robot import example_robots

        robots = example_robots()
        if robots is None:
            ap.error("--robot without a file needs example-robot-data (pip install -e '.[robots]')")
        args.robot = robots / "ur_description/urdf/ur10_robot.urdf"

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for part in args.parts:
        csv = out / f"{part}.csv"
        if not csv.exists():
            rows = {"speed": part_speed, "postures": part_postures, "quality": part_quality}[part](args)
            pd.DataFrame(rows).to_csv(csv, index=False)
        summarize(part, pd.read_csv(csv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
