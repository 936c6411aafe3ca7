"""Scenes: obstacles from a task, the virtual base joints, collision queries against hand-computed
distances."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_bpo.model.robot import Robot
from drake_bpo.geometry.scene import Scene
from drake_bpo.model.task import task_from_dict
from tests.conftest import SIMPLE, box_task_dict, needs_bpo24


def scene_with_box(centre, size=(0.1, 0.1, 0.1)) -> Scene:
    return Scene(task_from_dict(box_task_dict([(centre, size)])))


def test_signed_distance_to_a_box_matches_the_hand_computed_value():
    # Pedestal (module 105): a 0.16 m box from z = 0 to 0.10 at the base origin. A 0.1 m cube centred at
    # x = 0.30, z = 0.05 has its near face at x = 0.25: 0.25 - 0.08 = 0.17 m from the pedestal, which is
    # nearer than any other robot part in the candle configuration (J1's housing: 0.193 m).
    scene = scene_with_box((0.30, 0.0, 0.05))
    d = scene.at(RigidTransform()).min_distance(np.zeros(6), influence=0.5, which="env")
    assert d == pytest.approx(0.17, abs=1e-6)
    assert scene.at(RigidTransform()).collision_free(np.zeros(6))


def test_a_box_overlapping_the_pedestal_collides():
    scene = scene_with_box((0.12, 0.0, 0.05))
    assert not scene.at(RigidTransform()).collision_free(np.zeros(6))


def test_the_base_pose_moves_the_robot_without_rebuilding():
    scene = scene_with_box((0.30, 0.0, 0.05))
    # Moving the base 0.1 m toward the box closes the gap to 0.07 m; 0.2 m makes them overlap.
    assert scene.at(RigidTransform([0.1, 0, 0])).min_distance(np.zeros(6), influence=0.5, which="env") == pytest.approx(0.07, abs=1e-6)
    assert not scene.at(RigidTransform([0.2, 0, 0])).collision_free(np.zeros(6))


def test_a_placed_scene_queries_the_checker_at_its_base_coordinates():
    """scene.at(X_WB) binds the base once: its full configurations hold X_WB's base coordinates and the
    arm's q, its collision verdicts are the checker's on those, its TCP pose is X_WB composed with the
    forward kinematics, and queries at another placed base in between change none of its answers
    (every query sets the scene's one context)."""
    scene = scene_with_box((0.30, 0.0, 0.05))
    robot = Robot()
    X_WB = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.1, 0.0, 0.0])
    placed, other = scene.at(X_WB), scene.at(RigidTransform([0.2, 0.0, 0.0]))
    assert placed.X_WB is X_WB and scene.at(None).X_WB.IsExactlyIdentity()
    np.testing.assert_array_equal(placed.base_coordinates, scene.base_coordinates(X_WB))
    rng = np.random.default_rng(0)
    lim = scene.limits
    qs = [np.zeros(6)] + [rng.uniform(np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi))
                          for _ in range(5)]
    for qa, qb in zip(qs, qs[1:]):
        q_full = placed.full_q(qa)
        np.testing.assert_array_equal(q_full[scene.base_q_index], scene.base_coordinates(X_WB))
        np.testing.assert_array_equal(scene.arm_q(q_full), qa)
        d, tau = placed.min_distance(qa, influence=0.5), placed.gravity_torque(qa)
        other.min_distance(qb, influence=0.5), other.tcp_pose(qb), other.gravity_torque(qb)
        assert placed.min_distance(qa, influence=0.5) == d
        np.testing.assert_array_equal(placed.gravity_torque(qa), tau)
        assert placed.collision_free(qa) == bool(scene.checker.CheckConfigCollisionFree(q_full))
        assert placed.edge_free(qa, qb) == bool(scene.checker.CheckEdgeCollisionFree(q_full, placed.full_q(qb)))
        assert placed.tcp_pose(qa).IsNearlyEqualTo(X_WB @ robot.tcp_pose(qa), 1e-10)


def test_a_fixed_base_scene_places_none_at_its_fixed_base():
    X_WB = RigidTransform([0.1, 0.0, 0.0])
    scene = Scene(task_from_dict(box_task_dict([((0.30, 0.0, 0.05), (0.1, 0.1, 0.1))])), fixed_base=X_WB)
    assert scene.at(None).X_WB is X_WB
    # the box is 0.07 m from the pedestal with the base at x = 0.1 (0.17 m at the identity)
    assert scene.at(None).min_distance(np.zeros(6), influence=0.5, which="env") == pytest.approx(0.07, abs=1e-6)


def test_tcp_pose_composes_base_pose_and_forward_kinematics():
    scene = scene_with_box((3.0, 0.0, 0.0))
    robot = Robot()
    X_WB = RigidTransform(RollPitchYaw(0.3, -0.2, 1.1), [0.4, -0.5, 0.2])
    q = np.array([0.1, -0.7, 1.2, 0.4, -0.9, 2.0])
    assert scene.at(X_WB).tcp_pose(q).IsNearlyEqualTo(X_WB @ robot.tcp_pose(q), 1e-10)
    np.testing.assert_allclose(scene.arm_q(scene.at(X_WB).full_q(q)), q)


def test_self_collision_is_checked_between_non_adjacent_modules():
    scene = scene_with_box((3.0, 0.0, 0.0))
    assert scene.at(None).collision_free(np.zeros(6))
    # Folding the elbow fully back drives the forearm into the upper arm and shoulder.
    q = np.array([0.0, 0.0, np.pi, 0.0, 0.0, 0.0])
    assert not scene.at(None).collision_free(q)


def test_gravity_torque_of_the_stretched_arm_is_plausible():
    scene = scene_with_box((3.0, 0.0, 0.0))
    tau_up = scene.at(None).gravity_torque(np.zeros(6))
    np.testing.assert_allclose(tau_up, 0.0, atol=1e-9)  # the candle needs no torque
    tau = scene.at(None).gravity_torque(np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0]))
    assert 40.0 < abs(tau[1]) < scene.limits.tau_max[1]  # ~19 kg arm held out horizontally


@needs_bpo24
def test_a_bpo24_scene_builds_with_its_obstacles():
    from drake_bpo.model.task import load_task

    task = load_task(SIMPLE / "0.json")
    scene = Scene(task)
    inspector = scene.scene_graph.model_inspector()
    names = [inspector.GetName(g) for g in inspector.GetAllGeometryIds()]
    assert sum(n.startswith("obstacle_") for n in names) == 2 * len(task.obstacles)  # collision + visual
    # The base placed inside obstacle-1 (a cube at (0.25, 0, 0.25)) collides whatever the arm does.
    assert not scene.at(RigidTransform([0.25, 0.0, 0.2])).collision_free(np.zeros(6))
