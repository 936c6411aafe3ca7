"""The closed-form IK (drake_bpo.pipeline.analytic_ik) on real Drake plants and a real eaik: every posture it
returns matches forward kinematics, the bundled robot's anti-parallel axes are handled, and an arm
without a closed form falls back to the numerical search."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_bpo.pipeline.analytic_ik import NUMERICAL, _axes_and_offsets, _round, closed_form, ik_kind
from drake_bpo.pipeline.ik import angular_distance
from drake_bpo.model.robot import Robot, one_turn
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.task import load_task
from drake_bpo.model.urdf_robot import load_robot
from tests.conftest import box_task_dict


@pytest.fixture(scope="module")
def robot():
    return Robot()


def _pose_error(robot: Robot, q: np.ndarray, X_BT: RigidTransform) -> float:
    return float(np.abs(robot.tcp_pose(q).GetAsMatrix4() - X_BT.GetAsMatrix4()).max())


def test_every_posture_matches_forward_kinematics_and_the_configuration_is_among_them(robot):
    """300 random configurations within the limits: the postures of each one's TCP pose that Drake's
    forward kinematics puts at that pose (to 1e-9) include the configuration itself (modulo 2π,
    1e-5 rad). Some answers are not exact (least-squares ones, where a branch does not reach the
    pose): the solver keeps only those its pose program accepts (drake_bpo.pipeline.ik)."""
    arm = robot.closed_form
    assert arm is not None and arm.family == "6R-THREE_INNER_PARALLEL"
    lo, hi = one_turn(robot.limits.q_lower, robot.limits.q_upper)
    rng = np.random.default_rng(0)
    counts = []
    for q in rng.uniform(lo, hi, (300, 6)):
        X_BT = robot.tcp_pose(q)
        exact = [p for p in arm.candidates(X_BT) if _pose_error(robot, p, X_BT) < 1e-9]
        assert min(angular_distance(q, p) for p in exact) < 1e-5
        counts.append(len(exact))
    assert max(counts) == 8 and np.mean(counts) > 4


def test_anti_parallel_axes_are_turned_and_without_that_the_answers_are_wrong(robot):
    """The bundled robot's J3, J4 and J6 turn against J2: eaik sees them turned (signs -1) and the
    joint values come back negated. Given the axes as they are, eaik's answers miss the pose."""
    from eaik.pybindings import EAIK

    arm = robot.closed_form
    assert arm.signs.tolist() == [1.0, 1.0, -1.0, -1.0, 1.0, -1.0]
    H, P, R_T0 = _axes_and_offsets(robot.plant, robot.parts, robot.plant.CreateDefaultContext())
    raw = EAIK.Robot(_round(H).T, _round(P).T, np.eye(3), [], True)
    q = np.array([0.4, -0.7, 1.1, 0.3, -0.9, 0.5])
    X_BT = robot.tcp_pose(q)
    M = X_BT.GetAsMatrix4()
    M[:3, :3] = M[:3, :3] @ R_T0.T
    unturned = np.asarray(raw.calculate_IK(M).Q).reshape(-1, 6)
    assert len(unturned) and min(_pose_error(robot, p, X_BT) for p in unturned) > 1e-3
    assert max(_pose_error(robot, p, X_BT) for p in arm.candidates(X_BT)) < 1e-9


def test_the_solver_takes_its_postures_from_the_closed_form_and_says_so(robot):
    assert "closed form (eaik, family 6R-THREE_INNER_PARALLEL)" in robot.summary()


SKEWED = """<?xml version="1.0"?>
<robot name="skewed">
  {links}
  {joints}
</robot>"""


def skewed_arm_urdf() -> str:
    """A 6R arm whose axes neither meet nor run parallel in any pattern eaik decomposes."""
    axes = ["0 0 1", "0 1 0", "0 0.6 0.8", "1 0 0", "0.6 0 0.8", "0 0.8 0.6"]
    offsets = ["0 0 0.2", "0.05 0.03 0.3", "0.02 -0.06 0.35", "0.1 0.04 0.15", "0.03 0.07 0.12", "0.04 -0.02 0.1"]
    links = "".join(f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                    f'ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><sphere radius="0.03"/></geometry>'
                    f'</collision></link>' for i in range(7))
    joints = "".join(f'<joint name="j{i + 1}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
                     f'<origin xyz="{offsets[i]}"/><axis xyz="{axes[i]}"/>'
                     f'<limit lower="-3" upper="3" velocity="2" effort="100"/></joint>' for i in range(6))
    return SKEWED.format(links=links, joints=joints)


def test_an_arm_without_a_closed_form_keeps_the_numerical_search(tmp_path):
    """The skewed arm: no decomposition, so `robot` says numerical, and the solver's IK finds the
    postures of a goal with SNOPT (solves counted), each inside the goal's tolerance."""
    urdf = tmp_path / "skewed.urdf"
    urdf.write_text(skewed_arm_urdf())
    spec = load_robot(urdf)
    robot = Robot(spec)
    assert robot.closed_form is None and ik_kind(None) == NUMERICAL
    assert f"IK: {NUMERICAL}" in robot.summary()
    q0 = np.array([0.3, 0.5, -0.4, 0.8, 0.2, -0.6])
    X_BT = robot.tcp_pose(q0)
    goal = X_BT.GetAsMatrix4().tolist()
    task_file = tmp_path / "task.json"
    task_file.write_text(json.dumps(box_task_dict([((2.0, 2.0, 2.0), (0.1, 0.1, 0.1))], [goal], base_box=0.01)))
    solver = TaskSolver(load_task(task_file), spec)
    assert solver.ik.closed_form is None
    placed = solver.scene.at(RigidTransform())
    found, solves = solver.ik.postures(0, placed)
    assert found and solves >= 1
    assert all(solver.goals[0].contains(placed.tcp_pose(q)) for q in found)


def test_a_rotated_base_gets_the_same_postures_as_its_goal_pose_in_the_base_frame(robot, tmp_path):
    """The solver's closed-form postures at a tilted, shifted base are those of the goal expressed in
    the base frame B (and each puts the TCP on the goal in world)."""
    q0 = np.array([-0.5, 0.4, 0.9, -0.2, 0.7, 1.0])
    X_WB = RigidTransform(RollPitchYaw(0.2, -0.1, 0.7), [0.1, -0.05, 0.02])
    X_WG = X_WB @ robot.tcp_pose(q0)
    task_file = tmp_path / "task.json"
    task_file.write_text(json.dumps(box_task_dict([((2.0, 2.0, 2.0), (0.1, 0.1, 0.1))],
                                                  [X_WG.GetAsMatrix4().tolist()], base_box=0.2)))
    solver = TaskSolver(load_task(task_file))
    placed = solver.scene.at(X_WB)
    found, solves = solver.ik.postures(0, placed)
    assert solves == 0 and found
    assert min(angular_distance(q0, q) for q in found) < 1e-6
    for q in found:
        assert np.abs(placed.tcp_pose(q).GetAsMatrix4() - X_WG.GetAsMatrix4()).max() < 1e-9


def test_closed_form_of_a_plant_without_six_joints_is_none(robot):
    """Not a 6R arm: no closed form (the numerical IK handles it, or the loader refuses it)."""
    from dataclasses import replace

    parts = replace(robot.parts, joints=robot.parts.joints[:5])
    assert closed_form(robot.plant, parts, robot.plant.CreateDefaultContext()) is None


def test_robot_and_inspect_print_which_ik_the_arm_gets(tmp_path):
    """The commands a user asks: `robot` for the bundled arm (closed form), `inspect --robot` for the
    skewed one (numerical)."""
    import subprocess
    import sys

    from drake_bpo.model.generate import example_task_path

    def cli(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *args], capture_output=True, text=True)

    out = cli("robot")
    assert out.returncode == 0 and "IK: closed form (eaik, family 6R-THREE_INNER_PARALLEL)" in out.stdout
    urdf = tmp_path / "skewed.urdf"
    urdf.write_text(skewed_arm_urdf())
    out = cli("inspect", str(example_task_path()), "--robot", str(urdf))
    assert out.returncode == 0, out.stderr
    assert f"IK: {NUMERICAL}" in out.stdout
