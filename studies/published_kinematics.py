"""What the study's published solution says about its robot's wrist, and where our robot puts the TCP.

The published solution (``../shared/bpo24/paper_results/sol_edge_case.json``, task
``base_opt/edge_case/mystic_field_hard_0``) holds a base pose and a joint path through three goals. The
three goals have the same orientation (tool axis along world x), so the study's robot holds one TCP
orientation at three very different configurations. That is a test of the arm's joint-axis
structure that needs no link length:

1. **Structure.** For each arrangement of the six axes (each next axis at ±90° about the common normal,
   or parallel), with each joint's sense ±1 and a free zero offset per joint, the least-squares misfit
   of "the same TCP orientation at the three goal configurations" [rad, largest component]. Printed:
   the best arrangement of each family — ``parallel`` (J2, J3, J4 parallel, a UR-style wrist) and
   ``spherical`` (J4 at 90° to J3: roll–pitch–roll). The goals' tolerance is 0.5°, so the study's robot
   fits to below 0.0087 rad.
2. **Our kinematics.** The published base and goal configurations put our TCP where? Position error
   [mm] and angle [deg] per goal (not expected to match: the link lengths and joint zeros are not
   published).

    python studies/published_kinematics.py               # both parts (~10 min CPU for part 1)
    python studies/published_kinematics.py --part tcp

Units: m, rad (printed mm, deg). Frames: W world, B base, T TCP.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
PUBLISHED = BPO24 / "paper_results" / "sol_edge_case.json"
TASK = BPO24 / "tasks" / "base_opt" / "edge_case" / "mystic_field_hard_0.json"


def goal_configurations() -> tuple[list[str], np.ndarray, np.ndarray]:
    """Goal ids in time order, the configuration at each ``goal2time`` mark [rad], and the base X_WB (4x4)."""
    raw = json.loads(PUBLISHED.read_text())
    tr = raw["trajectory"]
    t, q = np.asarray(tr["t"], float), np.asarray(tr["q"], float)
    ids = sorted(tr["goal2time"], key=lambda g: tr["goal2time"][g])
    idx = [int(np.argmin(np.abs(t - float(tr["goal2time"][g])))) for g in ids]
    return ids, q[idx], np.asarray(raw["basePose"][0], float)


def _rz(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_RX = {1: np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), -1: np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
       0: np.eye(3)}


def _orientation(twists, senses, offsets, q) -> np.ndarray:
    R = np.eye(3)
    for i in range(6):
        R = R @ _rz(senses[i] * q[i] + offsets[i])
        if i < 5:
            R = R @ _RX[twists[i]]
    return R


def structure_misfit(Q: np.ndarray, twists, senses, rng, restarts: int = 3) -> float:
    """Largest rotation-vector component [rad] of R(q_0)ᵀR(q_k) at the best zero offsets."""
    from scipy.optimize import least_squares
    from scipy.spatial.transform import Rotation

    def residual(x):
        o = np.concatenate([x, [0.0]])
        R0 = _orientation(twists, senses, o, Q[0])
        return np.concatenate([Rotation.from_matrix(_orientation(twists, senses, o, q).T @ R0).as_rotvec()
                               for q in Q[1:]])

    return min(float(np.max(np.abs(least_squares(residual, rng.uniform(-math.pi, math.pi, 5)).fun)))
               for _ in range(restarts))


def structure_part(Q: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    best: dict[str, tuple[float, tuple, tuple]] = {}
    for a1, a3, a4, a5 in itertools.product((1, -1), (0, 1, -1), (1, -1), (1, -1)):
        twists = (a1, 0, a3, a4, a5)  # J2 perpendicular to J1, J3 parallel to J2 (shoulder and elbow)
        family = "parallel" if a3 == 0 else "spherical"
        for senses in itertools.product((1, -1), repeat=6):
            m = structure_misfit(Q, twists, senses, rng)
            if family not in best or m < best[family][0]:
                best[family] = (m, twists, senses)
    for family, (m, twists, senses) in sorted(best.items(), key=lambda kv: kv[1][0]):
        print(f"  {family:9s}: misfit {m:.5f} rad ({math.degrees(m):.3f} deg); twists {twists}, senses {senses}")
    print("  (the goals' orientation tolerance: 0.0087 rad)")


def tcp_part(ids, Q, X_WB4) -> None:
    from pydrake.math import RigidTransform

    from drake_bpo.model.robot import Robot
    from drake_bpo.model.task import load_task

    robot = Robot()
    X_WB = RigidTransform(X_WB4)
    goals = {g.id: g.X_WG for g in load_task(TASK).goals}
    for gid, q in zip(ids, Q):
        X_WT = X_WB @ robot.tcp_pose(q)
        X_GT = goals[gid].InvertAndCompose(X_WT)
        angle = math.degrees(X_GT.rotation().ToAngleAxis().angle())
        print(f"  {gid}: our TCP {1e3 * np.linalg.norm(X_GT.translation()):.0f} mm and {angle:.0f} deg from the goal "
              f"(at {np.round(X_WT.translation(), 3)} m, goal {np.round(goals[gid].translation(), 3)} m)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--part", choices=["structure", "tcp", "both"], default="both")
    args = ap.parse_args(argv)
    if not PUBLISHED.is_file():
        print(f"published_kinematics: {PUBLISHED} is missing (is ../shared/bpo24 next to the project?)", file=sys.stderr)
        return 2
    ids, Q, X_WB4 = goal_configurations()
    if args.part in ("structure", "both"):
        print("1. the same TCP orientation at the three goal configurations, best fit per wrist family:")
        structure_part(Q)
    if args.part in ("tcp", "both"):
        print("2. the published base and goal configurations with our kinematics:")
        tcp_part(ids, Q, X_WB4)
    return 0


if __name__ == "__main__":
    sys.exit(main())
