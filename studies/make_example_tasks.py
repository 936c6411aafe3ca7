"""Regenerate the bundled example tasks in ``drake_bpo/data/tasks/`` (and analyse the BPO24 tasks).

    .venv/bin/python studies/make_example_tasks.py            # write the examples
    .venv/bin/python studies/make_example_tasks.py --check    # compare only; exit 1 when stale
    .venv/bin/python studies/make_example_tasks.py --analyze  # statistics of ../shared/bpo24 tasks
    .venv/bin/python studies/make_example_tasks.py --verify   # pose-only IK from the hidden base

The examples are ``generate_task(kind, seed)`` with the default reach (the study robot's
``Robot().reach.tcp_from_center``), written with ``drake_bpo.model.generate.task_json``. Their seeds were chosen
so that every goal has a collision-free IK solution (static torque within limits) at the hidden base
(checked with ``drake_bpo.pipeline.ik.GoalIK`` on a fixed-base scene, see :func:`verify`).

Units: m, rad. Frames: W world, B robot base, G goal.
"""

from __future__ import annotations

import argparse
import glob
import itertools
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "drake_bpo" / "data" / "tasks"
BPO24 = ROOT.parent / "shared" / "bpo24" / "tasks"

#: Bundled example name -> (kind, seed). Simple seed 0 is left out: one of its goals has no collision-free
#: IK solution at the hidden base (the geometric rules miss ~1 % of simple and ~3 % of hard goals).
EXAMPLES: dict[str, tuple[str, int]] = {
    "simple_0": ("simple", 1),
    "simple_1": ("simple", 2),
    "simple_2": ("simple", 3),
    "hard_0": ("hard", 0),
    "edge_0": ("edge", 0),
}


def example_texts() -> dict[str, str]:
    """The JSON text of every bundled example as the generator produces it now."""
    from drake_bpo.model.generate import generate_task, task_json

    return {name: task_json(generate_task(kind, seed)) for name, (kind, seed) in EXAMPLES.items()}


def write_examples(out: Path = OUT) -> list[Path]:
    """Write every example to ``out/<name>.json``; returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, text in example_texts().items():
        path = out / f"{name}.json"
        path.write_text(text, encoding="utf-8")
        paths.append(path)
    return paths


def verify(task: dict, collision_free: bool = True, restarts: int = 30) -> list[str]:
    """Problems of a generated task: goals with no IK solution at the hidden base (identity rotation).

    With ``collision_free`` the check uses drake_bpo's scene and GoalIK (obstacles, self-collision,
    static torque); otherwise pose-only IK on the bare robot. An empty list means every goal is solvable.
    """
    from pydrake.math import RigidTransform

    from drake_bpo.model.generate import hidden_base

    X_WB = RigidTransform(hidden_base(task))
    problems = []
    if collision_free:
        from drake_bpo.pipeline.ik import GoalIK, IKOptions
        from drake_bpo.geometry.scene import Scene
        from drake_bpo.model.task import task_from_dict

        scene = Scene(task_from_dict(task), fixed_base=X_WB)
        ik = GoalIK(scene, IKOptions(starts=restarts))
        for i, goal in enumerate(ik.goals):
            res = ik.solve_goal(i, scene.at(None))
            if not res.solutions:
                problems.append(f"{goal.id}: {res.reason}")
        return problems
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from drake_bpo.model.robot import Robot

    robot = Robot()
    rng = np.random.default_rng(0)
    for g in task["goals"]:
        X_BG = np.array(g["goalPose"]["nominal"])
        X_BG[:3, 3] -= X_WB.translation()
        for _ in range(restarts):
            ik = InverseKinematics(robot.plant, with_joint_limits=True)
            p = X_BG[:3, 3]
            ik.AddPositionConstraint(robot.parts.tcp_frame, np.zeros(3), robot.parts.base_frame, p - 5e-4, p + 5e-4)
            ik.AddOrientationConstraint(robot.parts.tcp_frame, RotationMatrix(), robot.parts.base_frame,
                                        RotationMatrix(X_BG[:3, :3]), 0.004)
            ik.prog().SetInitialGuess(ik.q(), rng.uniform(-np.pi, np.pi, robot.num_joints))
            if Solve(ik.prog()).is_success():
                break
        else:
            problems.append(f"{g['ID']}: no pose-only IK solution")
    return problems


def _box_distance(p: np.ndarray, c: np.ndarray, half: np.ndarray) -> float:
    d = np.abs(p - c) - half
    return float(np.linalg.norm(np.maximum(d, 0.0)) + min(d.max(), 0.0))


def analyze(root: Path = BPO24) -> str:
    """Statistics of the BPO24 simple, hard and edge tasks under ``root`` that the generator imitates:
    goal distances from the origin, goal positions per axis, obstacle grid cells, goal orientations,
    goal distances to the nearest obstacle surface."""
    sets = {"simple": "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/*.json",
            "hard": "Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o/*.json",
            "edge": "base_opt/edge_case/*.json"}
    pct = (0, 10, 50, 90, 100)
    lines = []

    def q(a) -> str:
        return " ".join(f"{v:.3f}" for v in np.percentile(a, pct))

    for name, pattern in sets.items():
        files = sorted(glob.glob(str(root / pattern)))
        if not files:
            lines.append(f"{name}: no files under {root}")
            continue
        P, R, near, cells, n_obs, gaps = [], [], [], [], [], []
        for f in files:
            d = json.loads(Path(f).read_text())
            boxes = []
            for o in d["obstacles"]:
                for s in o["collision"]:
                    X = np.array(s["pose"])
                    boxes.append((X[:3, 3], np.array([s["parameters"][k] for k in "xyz"]) / 2))
                    cells.append(X[:3, 3])
            n_obs.append(len(boxes))
            ps = []
            for g in d["goals"]:
                X = np.array(g["goalPose"]["nominal"])
                P.append(X[:3, 3])
                R.append(X[:3, :3])
                ps.append(X[:3, 3])
                near.append(min(_box_distance(X[:3, 3], c, h) for c, h in boxes))
            gaps += [float(np.linalg.norm(a - b)) for a, b in itertools.combinations(ps, 2)]
        P, R, cells = np.array(P), np.array(R), np.array(cells)
        angles = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
        outside = np.mean(np.abs(P).max(axis=1) > 1.0)
        vals, counts = np.unique(np.round(cells, 3), return_counts=True)
        lines += [
            f"{name}: {len(files)} tasks, {len(P)} goals, obstacles per task {sorted(set(n_obs))}",
            f"  goal |p_WG| [m] (pct {pct}): {q(np.linalg.norm(P, axis=1))}",
            f"  goal x / y / z ranges [m]: " + " / ".join(f"[{P[:, k].min():.2f}, {P[:, k].max():.2f}]"
                                                      for k in range(3)),
            f"  goals outside the ±1 m base box: {outside:.0%}; goal-goal distance [m]: {q(gaps)}",
            f"  goal distance to nearest obstacle surface [m]: {q(near)}; < 0.1 m: {np.mean(np.array(near) < 0.1):.0%}",
            f"  obstacle centre coordinates (value: count): "
            + ", ".join(f"{v:g}: {c}" for v, c in zip(vals, counts)),
            f"  origin cell used: {int(np.sum(np.all(np.abs(cells) < 1e-9, axis=1)))} times",
            f"  goal rotation angle [rad]: {q(angles)} (uniform SO(3): median 2.31)",
            f"  approach axis z_G world-z component: {q(R[:, 2, 2])} (uniform SO(3): U[-1, 1]); "
            f"mean z_G {np.round(R[:, :, 2].mean(axis=0), 2).tolist()}",
        ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=OUT, help="output folder (default: the package data)")
    ap.add_argument("--check", action="store_true", help="only compare the bundled files; exit 1 if stale")
    ap.add_argument("--analyze", nargs="?", const=BPO24, type=Path, metavar="TASKS",
                    help="print statistics of the BPO24 tasks (default ../shared/bpo24/tasks)")
    ap.add_argument("--verify", action="store_true",
                    help="check every example with collision-free IK at its hidden base")
    args = ap.parse_args(argv)
    if args.analyze:
        print(analyze(args.analyze))
        return 0
    if args.check:
        stale = [n for n, t in example_texts().items()
                 if not (args.out / f"{n}.json").is_file() or (args.out / f"{n}.json").read_text() != t]
        print("stale: " + ", ".join(stale) if stale else "all examples up to date")
        return 1 if stale else 0
    if args.verify:
        from drake_bpo.model.generate import generate_task

        bad = 0
        for name, (kind, seed) in EXAMPLES.items():
            problems = verify(generate_task(kind, seed))
            bad += bool(problems)
            print(f"{name}: {'ok' if not problems else '; '.join(problems)}")
        return 1 if bad else 0
    for path in write_examples(args.out):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
