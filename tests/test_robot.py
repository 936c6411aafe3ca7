"""The modular robot: module files, assembly, forward kinematics against hand-computed values, limits,
reach, URDF export."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_bpo.errors import RobotError
from drake_bpo.robot import STUDY_ORDER, Robot, export_urdf, load_module_set, models_dir, robot_spec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def test_module_files_match_their_generator():
    sys.path.insert(0, str(ROOT / "models"))
    import make_modules

    for name, text in make_modules.files().items():
        assert (models_dir() / name).read_text() == text, f"models/{name} is stale: run python models/make_modules.py"


def test_default_robot_is_the_study_order(robot):
    assert robot.spec.order == STUDY_ORDER
    assert robot.num_joints == 6
    conns, base = robot.spec.cobra_connections()
    assert conns[0] == [0, "105_base", 1, "2_c_in"]
    assert conns[-1] == [8, "1_c_out", 9, "gripper_in"]
    assert base == [[0, "base", 0]]


def test_forward_kinematics_at_zero_is_the_hand_computed_candle(robot):
    # Hand-computed from models/make_modules.py: pedestal 0.10; each L module adds r sideways and L - r
    # along its axis (large: r 0.065, L 0.16; small: r 0.042, L 0.09); link 24 goes up 0.645 and 0.12
    # back; link 25 up 0.64; the TCP lies 0.08875 past the gripper flange.
    X = robot.tcp_pose(np.zeros(6))
    np.testing.assert_allclose(X.translation(), [0.0, -0.27575, 1.748], atol=1e-9)
    np.testing.assert_allclose(X.rotation().matrix(), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-9)
    np.testing.assert_allclose(robot.joint_origin(1), [0.0, 0.065, 0.195], atol=1e-9)
    np.testing.assert_allclose(robot.joint_origin(2), [0.0, 0.04, 0.905], atol=1e-9)


def test_forward_kinematics_of_single_joint_motions(robot):
    # J1 turns the whole arm about the world z axis.
    q = np.zeros(6)
    q[0] = math.pi / 2
    np.testing.assert_allclose(robot.tcp_pose(q).translation(), [0.27575, 0.0, 1.748], atol=1e-9)
    # J2 (axis +y through (0, 0.065, 0.195)) tips the arm forward by 90°: the 1.553 m above the shoulder
    # becomes 1.553 m along +x.
    q = np.zeros(6)
    q[1] = math.pi / 2
    np.testing.assert_allclose(robot.tcp_pose(q).translation(), [1.553, -0.27575, 0.195], atol=1e-9)


def test_limits_come_from_the_module_urdfs(robot):
    lim = robot.limits
    np.testing.assert_allclose(lim.a_max, [0.9, 0.9, 0.9, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(lim.v_max, [2.0, 2.0, 2.0, 2.5, 2.5, 2.5])
    np.testing.assert_allclose(lim.q_upper, 2 * math.pi)
    assert np.all(lim.tau_max[:3] > lim.tau_max[3:])


def test_reach_bounds_every_sampled_tcp_position(robot):
    reach = robot.reach
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, 6)
        X = robot.tcp_pose(q)
        assert np.linalg.norm(X.translation() - reach.center) <= reach.tcp_from_center + 1e-9
        assert np.linalg.norm(X @ reach.p_TW - reach.center) <= reach.wrist_from_center + 1e-9
    assert reach.tcp_from_center > 1.45  # the study's robot reaches at least ~1.45 m


def test_wrist_point_is_fixed_in_the_tcp_frame(robot):
    p_TW = robot.reach.p_TW
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, 6)
    W = robot.tcp_pose(q) @ p_TW
    q[4:] = rng.uniform(-3, 3, 2)  # the last two joints do not move the wrist point
    np.testing.assert_allclose(robot.tcp_pose(q) @ p_TW, W, atol=1e-12)


@pytest.mark.parametrize("order, field, words", [
    (["105", "2", "X9", "GEP2010IL"], "moduleOrder[2]", "unknown module 'X9'"),
    (["2", "2", "GEP2010IL"], "moduleOrder[0]", "must be a base"),
    (["105", "2", "2"], "moduleOrder[2]", "must be a gripper"),
    (["105", "1", "GEP2010IL"], "moduleOrder[1]", "connectors do not fit"),
    (["105", "2", "2", "25", "2", "GEP2010IL"], "moduleOrder[4]", "connectors do not fit"),
])
def test_invalid_orders_are_clear_errors(order, field, words):
    with pytest.raises(RobotError) as e:
        robot_spec(order)
    assert field in str(e.value) and words in str(e.value) and "modrob_gen2.json" in str(e.value)


def test_other_valid_orders_assemble():
    r = Robot(robot_spec(["105", "2", "2", "24", "2", "25", "1", "GEP2010IL"]))
    assert r.num_joints == 4


def test_exported_urdf_is_the_same_robot(robot, tmp_path):
    path = tmp_path / "robot.urdf"
    export_urdf(robot.spec, path)
    text = path.read_text()
    assert "<frame" not in text  # plain URDF, no Drake-only frames
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(path))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base"))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-3, 3, 6)
        plant.SetPositions(ctx, q)
        X = plant.GetFrameByName("tcp").CalcPoseInWorld(ctx)
        assert X.IsNearlyEqualTo(robot.tcp_pose(q), 1e-9)
    np.testing.assert_allclose(plant.GetAccelerationUpperLimits(), robot.limits.a_max)


def test_module_set_file_errors(tmp_path):
    bad = tmp_path / "set.json"
    bad.write_text("{not json")
    with pytest.raises(RobotError, match="set.json.*malformed JSON"):
        load_module_set(bad)
