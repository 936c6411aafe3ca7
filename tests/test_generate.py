"""Tests of drake_bpo.model.generate: random CoBRA tasks like BPO24's simple, hard and edge sets, and the
bundled example tasks. Distances in m; poses as 4x4 lists in world W."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from drake_bpo.model import generate as gen
from drake_bpo.model.generate import (KINDS, example_task_path, generate_task, generator_info, hidden_base,
                                list_example_tasks, task_json, write_generated)

SEEDS = range(12)
HALF = 0.125  # half side of a 0.25 m cube
BUNDLED = {"simple_0", "simple_1", "simple_2", "hard_0", "edge_0"}


@pytest.fixture(scope="module")
def reach() -> float:
    return gen.default_reach()


@pytest.fixture(scope="module")
def tasks(reach) -> dict[tuple[str, int], dict]:
    return {(k, s): generate_task(k, s, reach=reach) for k in KINDS for s in SEEDS}


def cube_centers(task: dict) -> np.ndarray:
    out = []
    for o in task["obstacles"]:
        (shape,) = o["collision"]
        assert shape["type"] == "box"
        assert shape["parameters"] == {"x": 0.25, "y": 0.25, "z": 0.25}
        X = np.array(shape["pose"])
        np.testing.assert_array_equal(X[:3, :3], np.eye(3))
        out.append(X[:3, 3])
    return np.array(out)


def goal_poses(task: dict) -> list[np.ndarray]:
    return [np.array(g["goalPose"]["nominal"]) for g in task["goals"]]


def surface_distance(p: np.ndarray, c: np.ndarray) -> float:
    """Distance [m] from point p to the surface of the 0.25 m cube centred at c, negative inside."""
    d = np.abs(p - c) - HALF
    return float(np.linalg.norm(np.maximum(d, 0.0)) + min(d.max(), 0.0))


# ---------------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_gives_identical_dict(kind, reach):
    a = generate_task(kind, 7, reach=reach)
    b = generate_task(kind, 7, reach=reach)
    assert a == b
    assert task_json(a) == task_json(b)


@pytest.mark.parametrize("kind", KINDS)
def test_different_seeds_give_different_tasks(kind, tasks):
    texts = {json.dumps(tasks[(kind, s)]["goals"]) for s in SEEDS}
    assert len(texts) == len(SEEDS)
    assert tasks[(kind, 0)]["obstacles"] != tasks[(kind, 1)]["obstacles"]


def test_default_reach_is_the_robot_reach(reach):
    from drake_bpo.model.robot import Robot

    assert reach == pytest.approx(Robot().reach.tcp_from_center)
    assert generate_task("simple", 3) == generate_task("simple", 3, reach=reach)


def test_arm_model_matches_the_robot(reach):
    from drake_bpo.model.robot import Robot

    robot = Robot()
    r = robot.reach
    assert r.center[2] / reach == pytest.approx(gen.CENTER_HEIGHT_FRAC, abs=0.01)
    # The wrist point (where the last two joint axes meet) is the generator's, and its sampled largest
    # distance from the reach centre is just below the generator's bound.
    np.testing.assert_allclose(r.p_TW / reach, gen.WRIST_IN_TCP_FRAC, atol=0.002)
    rng = np.random.default_rng(0)
    far = 0.0
    for _ in range(400):
        q = rng.uniform(-np.pi, np.pi, robot.num_joints)
        p_BW = robot.tcp_pose(q) @ r.p_TW
        far = max(far, float(np.linalg.norm(p_BW - r.center)))
    assert gen.WRIST_REACH_FRAC - 0.05 <= far / reach <= gen.WRIST_REACH_FRAC + 0.005


def test_no_global_random_state(reach):
    np.random.seed(1)
    a = generate_task("hard", 4, reach=reach)
    np.random.seed(2)
    np.random.random(10)
    assert generate_task("hard", 4, reach=reach) == a


# ---------------------------------------------------------------------------------- format


@pytest.mark.parametrize("kind", KINDS)
def test_cobra_format(kind, tasks):
    t = tasks[(kind, 0)]
    assert set(t) == {"header", "frames", "constraints", "obstacles", "goals"}
    h = t["header"]
    assert h["ID"] == f"drake_bpo/generated/{kind}/0"
    assert h["version"] == "2022"
    assert h["timeStepSize"] == 0.01 and h["gravity"] == [0.0, 0.0, -9.81]
    assert h["author"] == ["drake_bpo generator seed 0"]
    assert len(h["email"]) == len(h["affiliation"]) == 1
    assert kind in h["tags"] and "drake_bpo generated" in h["tags"]
    assert isinstance(h["taskName"], str) and isinstance(h["date"], str)
    types = [c["type"] for c in t["constraints"]]
    if kind == "edge":
        assert types == ["joint", "collisionFree", "allGoalsFulfilled", "basePlacement"]
        assert t["constraints"][0]["parts"] == ["q", "dq", "tau"]
    else:
        assert types == ["joint", "allGoalsFulfilled", "joint", "collisionFree", "basePlacement"]
        assert t["constraints"][0]["parts"] == ["tau"] and t["constraints"][2]["parts"] == ["q"]
    base = t["constraints"][-1]["pose"]
    assert base["nominal"] == np.eye(4).tolist()
    assert base["toleranceProjection"] == ["x", "y", "z"]
    assert base["tolerance"] == [[-1.0, 1.0]] * 3
    ids = [o["ID"] for o in t["obstacles"]] + [g["ID"] for g in t["goals"]]
    assert len(set(ids)) == len(ids)
    for g in t["goals"]:
        assert g["type"] == "reach" and g["constraints"] == []
        gp = g["goalPose"]
        assert gp["toleranceProjection"] == ["x", "y", "z", "Theta_R"]
        assert gp["tolerance"] == [[-0.001, 0.001]] * 3 + [[0, 0.008726646259971549]]
        X = np.array(gp["nominal"])
        assert X.shape == (4, 4) and X[3].tolist() == [0.0, 0.0, 0.0, 1.0]
        np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)
        assert np.linalg.det(X[:3, :3]) == pytest.approx(1.0)
    # Plain JSON: survives a round trip through text unchanged.
    assert json.loads(task_json(t)) == t


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown task kind"):
        generate_task("medium", 0, reach=1.5)
    with pytest.raises(ValueError, match="seed"):
        generate_task("simple", -1, reach=1.5)
    with pytest.raises(ValueError, match="reach"):
        generate_task("simple", 0, reach=0.0)


def test_task_id_argument(reach):
    t = generate_task("edge", 2, reach=reach, task_id="my/tasks/e2")
    assert t["header"]["ID"] == "my/tasks/e2"
    t["header"]["ID"] = "drake_bpo/generated/edge/2"
    assert t == generate_task("edge", 2, reach=reach)


# ---------------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("kind", KINDS)
def test_counts(kind, tasks):
    for s in SEEDS:
        t = tasks[(kind, s)]
        n_goals, n_obs = len(t["goals"]), len(t["obstacles"])
        if kind == "simple":
            assert (n_goals, n_obs) == (3, 3)
        elif kind == "hard":
            assert (n_goals, n_obs) == (5, 5)
        else:
            assert n_goals == 3 and 6 <= n_obs <= 12
        assert f"{n_goals} goals" in t["header"]["tags"] and f"{n_obs} obstacles" in t["header"]["tags"]


@pytest.mark.parametrize("kind", KINDS)
def test_cubes_on_the_grid(kind, tasks):
    for s in SEEDS:
        c = cube_centers(tasks[(kind, s)])
        np.testing.assert_allclose(c / 0.25, np.round(c / 0.25), atol=1e-12)
        assert len(np.unique(np.round(c / 0.25), axis=0)) == len(c), "two cubes in one cell"
        if kind != "edge":
            assert np.abs(c).max() <= 0.5 + 1e-12
            assert not np.any(np.all(np.abs(c) < 1e-12, axis=1)), "the origin cell is never used (BPO24)"


@pytest.mark.parametrize("kind", KINDS)
def test_goals_clear_of_every_cube(kind, tasks):
    for s in SEEDS:
        t = tasks[(kind, s)]
        for X in goal_poses(t):
            for c in cube_centers(t):
                assert surface_distance(X[:3, 3], c) >= 0.1 - 1e-12, (kind, s)


@pytest.mark.parametrize("kind", KINDS)
def test_goals_within_reach_of_the_hidden_base(kind, tasks, reach):
    for s in SEEDS:
        t = tasks[(kind, s)]
        info = generator_info(t)
        assert (info.kind, info.seed, info.reach) == (kind, s, reach)
        p_WB = info.base
        assert np.abs(p_WB).max() <= 1.0, "hidden base outside the base box"
        center = p_WB + np.array([0.0, 0.0, gen.CENTER_HEIGHT_FRAC * reach])
        for X in goal_poses(t):
            d = np.linalg.norm(X[:3, 3] - center)
            assert 0.4 * reach <= d <= 0.85 * reach
            wrist = X[:3, 3] + X[:3, :3] @ (reach * np.array(gen.WRIST_IN_TCP_FRAC))
            assert np.linalg.norm(wrist - center) <= gen.WRIST_MARGIN * gen.WRIST_REACH_FRAC * reach + 1e-12
        # The pedestal (B up to the reach centre) keeps its clearance from the cubes.
        for k in np.linspace(0.0, 1.0, 21):
            p = p_WB + k * (center - p_WB)
            for c in cube_centers(t):
                assert surface_distance(p, c) >= 0.15 - 1e-12


@pytest.mark.parametrize("kind", ["simple", "hard"])
def test_simple_and_hard_goals_inside_the_base_box(kind, tasks):
    # BPO24: the goals of the simple and hard sets are uniform in the ±1 m box.
    for s in SEEDS:
        for X in goal_poses(tasks[(kind, s)]):
            assert np.abs(X[:3, 3]).max() <= 1.0


def test_edge_goals_outside_the_box_and_near_a_cube(tasks):
    for s in SEEDS:
        t = tasks[("edge", s)]
        centers = cube_centers(t)
        for X in goal_poses(t):
            p = X[:3, 3]
            assert np.abs(p).max() > 1.0, f"edge goal {p} inside the base box (seed {s})"
            near = min(surface_distance(p, c) for c in centers)
            assert 0.1 <= near <= 0.2, (s, near)


def test_edge_hidden_base_near_the_box_boundary(tasks):
    for s in SEEDS:
        base = hidden_base(tasks[("edge", s)])
        assert np.abs(base[:2]).max() >= 0.8


def test_orientations_spread_like_bpo24(reach):
    # BPO24 simple/hard goal rotations are consistent with uniform SO(3): the approach axis' world-z
    # component is spread over [-1, 1] with mean ~0.
    zs = np.array([X[2, 2] for s in range(60) for X in goal_poses(generate_task("simple", s, reach=reach))])
    assert abs(zs.mean()) < 0.15
    assert zs.min() < -0.8 and zs.max() > 0.8


def test_smaller_reach_gives_closer_goals():
    for s in range(5):
        t = generate_task("simple", s, reach=0.9)
        base = hidden_base(t)
        for X in goal_poses(t):
            assert np.linalg.norm(X[:3, 3] - base) <= 0.85 * 0.9 + gen.CENTER_HEIGHT_FRAC * 0.9 + 1e-9


def test_geometry_helpers():
    c = np.array([[0.0, 0.0, 0.0]])
    h = np.array([[0.125, 0.125, 0.125]])
    d = gen.box_distance(np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.225, 0.225, 0.125]]), c, h)
    np.testing.assert_allclose(d[:, 0], [0.375, -0.125, math.hypot(0.1, 0.1)])
    R = gen.uniform_rotation(np.random.default_rng(0))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    F = gen.frame_with_z(np.array([0.0, 0.0, -2.0]))
    np.testing.assert_allclose(F[:, 2], [0, 0, -1])
    assert np.linalg.det(F) == pytest.approx(1.0)
    pts = gen.segment_points(np.zeros(3), np.array([0.1, 0.0, 0.0]), step=0.01)
    assert len(pts) == 11 and pts[-1][0] == pytest.approx(0.1)


# ---------------------------------------------------------------------------------- files


def test_write_generated(tmp_path, reach):
    paths = write_generated("hard", [3, 1], tmp_path / "out", reach=reach)
    assert [p.name for p in paths] == ["hard_3.json", "hard_1.json"]
    assert json.loads(paths[0].read_text()) == generate_task("hard", 3, reach=reach)
    text = paths[1].read_text()
    assert text.startswith("{\n  \"header\": {\n    \"ID\"")  # 2-space indent


def _load_task():
    task_mod = pytest.importorskip("drake_bpo.model.task")
    return task_mod.load_task


@pytest.mark.parametrize("kind", KINDS)
def test_generated_tasks_load(kind, tmp_path, reach):
    load_task = _load_task()
    for path in write_generated(kind, range(4), tmp_path, reach=reach):
        raw = json.loads(path.read_text())
        task = load_task(path)
        assert task.id == raw["header"]["ID"]
        assert len(task.goals) == len(raw["goals"])
        for g, X in zip(task.goals, goal_poses(raw)):
            np.testing.assert_allclose(g.X_WG.GetAsMatrix4(), X, atol=1e-12)
        assert len(task.obstacles) == len(raw["obstacles"])
        for o, c in zip(task.obstacles, cube_centers(raw)):
            (shape,) = o.shapes
            assert shape.kind == "box" and tuple(shape.box) == (0.25, 0.25, 0.25)
            np.testing.assert_allclose(shape.X_WS.translation(), c)
        lo, hi = task.base.position_bounds()
        np.testing.assert_allclose(lo, [-1, -1, -1])
        np.testing.assert_allclose(hi, [1, 1, 1])
        assert task.base.contains(_rigid(hidden_base(raw)))


def _rigid(p):
    from pydrake.math import RigidTransform

    return RigidTransform(np.asarray(p, float))


# ---------------------------------------------------------------------------------- bundled examples


def test_bundled_examples_exist():
    names = list_example_tasks()
    assert BUNDLED <= set(names)
    assert example_task_path() == example_task_path("simple_0")
    assert example_task_path().is_file()
    with pytest.raises(FileNotFoundError, match="simple_0"):
        example_task_path("no_such_task")


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_example_equals_the_generator(name, tmp_path):
    path = example_task_path(name)
    bundled = json.loads(path.read_text())
    info = generator_info(bundled)
    assert name.startswith(info.kind + "_")
    assert bundled["header"]["ID"] == f"drake_bpo/generated/{info.kind}/{info.seed}"
    # Regenerate in tmp_path with the recorded reach: the same JSON value, every number to 1e-12 (m or
    # rad; a goal pose is a product of rotations, which other numpy/scipy builds round 1-2 ulps apart).
    (fresh,) = write_generated(info.kind, [info.seed], tmp_path, reach=info.reach)
    assert _json_differences(json.loads(fresh.read_text()), bundled, GENERATOR_TOL) == []


#: how far a regenerated number may be from the bundled one [m or rad]: far above rounding (~1e-16), far
#: below anything the generator chooses (mm and mrad)
GENERATOR_TOL = 1e-12


def _json_differences(a, b, tol: float, where: str = "") -> list[str]:
    """Where the JSON values ``a`` and ``b`` differ: structure, keys, strings, booleans exactly; numbers
    (not booleans) within ``tol``."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{where}: keys {sorted(a)} != {sorted(b)}"]
        return [d for k in a for d in _json_differences(a[k], b[k], tol, f"{where}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in _json_differences(x, y, tol, f"{where}[{i}]")]
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b))
    if numbers and abs(a - b) <= tol:
        return []
    return [] if not numbers and a == b and type(a) is type(b) else [f"{where}: {a!r} != {b!r}"]


def test_json_differences_tells_rounding_from_a_change():
    a = {"goals": [{"ID": "g0", "pose": [0.1, 0.2, True]}]}
    rounded = {"goals": [{"ID": "g0", "pose": [0.1 + 2e-16, 0.2, True]}]}
    assert _json_differences(a, rounded, GENERATOR_TOL) == []
    moved = {"goals": [{"ID": "g0", "pose": [0.1 + 1e-9, 0.2, True]}]}
    assert _json_differences(a, moved, GENERATOR_TOL) == [f".goals[0].pose[0]: 0.1 != {0.1 + 1e-9!r}"]
    assert _json_differences(a, {"goals": [{"ID": "g1", "pose": [0.1, 0.2, True]}]}, GENERATOR_TOL)
    assert _json_differences(a, {"goals": [{"ID": "g0", "pose": [0.1, 0.2, 1]}]}, GENERATOR_TOL)


def test_bundled_examples_use_the_robot_reach(reach):
    for name in BUNDLED:
        assert generator_info(example_task_path(name)).reach == pytest.approx(reach, abs=1e-9)


@pytest.mark.parametrize("name", sorted(BUNDLED))
def test_bundled_example_loads(name):
    load_task = _load_task()
    task = load_task(example_task_path(name))
    raw = json.loads(example_task_path(name).read_text())
    assert [g.id for g in task.goals] == [g["ID"] for g in raw["goals"]]
    assert all(g.X_WG is not None for g in task.goals)
    assert all(s.kind == "box" for o in task.obstacles for s in o.shapes)
    assert task.base.contains(_rigid(hidden_base(raw)))


def test_bundled_goals_have_ik_at_the_hidden_base():
    """Every goal of every bundled example has a (pose-only) IK solution at the hidden base."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    from drake_bpo.model.robot import Robot

    robot = Robot()
    rng = np.random.default_rng(0)
    for name in sorted(BUNDLED):
        raw = json.loads(example_task_path(name).read_text())
        base = hidden_base(raw)
        for X in goal_poses(raw):
            p_BG = X[:3, 3] - base
            for _ in range(30):
                ik = InverseKinematics(robot.plant, with_joint_limits=True)
                ik.AddPositionConstraint(robot.parts.tcp_frame, np.zeros(3), robot.parts.base_frame,
                                         p_BG - 5e-4, p_BG + 5e-4)
                ik.AddOrientationConstraint(robot.parts.tcp_frame, RotationMatrix(), robot.parts.base_frame,
                                            RotationMatrix(X[:3, :3]), 0.004)
                ik.prog().SetInitialGuess(ik.q(), rng.uniform(-np.pi, np.pi, robot.num_joints))
                if Solve(ik.prog()).is_success():
                    break
            else:
                pytest.fail(f"{name}: no IK solution at the hidden base for the goal at {X[:3, 3]}")


def test_generator_info_needs_notes():
    t = copy.deepcopy(generate_task("simple", 0, reach=1.5))
    del t["header"]["notes"]
    with pytest.raises(ValueError, match="notes"):
        generator_info(t)


def test_bundled_goals_have_collision_free_ik_at_the_hidden_base():
    """The bundled examples' seeds were picked so that every goal has a collision-free IK solution
    (static torque within limits) with the robot at the hidden base."""
    from pydrake.math import RigidTransform

    from drake_bpo.pipeline.ik import GoalIK, IKOptions
    from drake_bpo.geometry.scene import Scene
    from drake_bpo.model.task import load_task

    for name in sorted(BUNDLED):
        path = example_task_path(name)
        scene = Scene(load_task(path), fixed_base=RigidTransform(hidden_base(path)))
        ik = GoalIK(scene, IKOptions(starts=30))
        for i, goal in enumerate(ik.goals):
            res = ik.solve_goal(i, scene.at(None))
            assert res.solutions, f"{name} {goal.id}: {res.reason}"
