"""Tests of drake_bpo.model.task: the task model and the CoBRA task reader/writer, on the BPO24 task files."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from drake_bpo.errors import TaskError, UnsupportedError
from drake_bpo.model.goals import (
    GoalFields,
    goal_type,
    goal_type_names,
    register,
    supported_goal_types,
    unsupported_reason,
)
from drake_bpo.model.jsonio import pose_from_json, pose_to_json
from drake_bpo.model.task import (
    GOAL_TYPES,
    SUPPORTED_GOAL_TYPES,
    BasePlacement,
    Goal,
    Task,
    Tolerance,
    load_task,
    load_task_str,
    task_from_dict,
    task_to_dict,
    write_task,
)
from tests.conftest import BPO24

TASKS = BPO24 / "tasks"
ALL_TASKS = sorted(TASKS.rglob("*.json"))
SIMPLE_0 = TASKS / "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/0.json"
SIMPLE_34 = TASKS / "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/34.json"
FIXED_0 = TASKS / "Whitman2020/with_torque/3g_3o/0.json"
PTP_1 = TASKS / "simple/PTP_1.json"
LIU_DMU = TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_DMU_125P_0.json"
LIU_QUASER = TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_QUASER_MV205_v3_0.json"
EDGE = TASKS / "base_opt/edge_case/mystic_field_hard_0.json"

pytestmark = pytest.mark.skipif(not SIMPLE_0.is_file(), reason="BPO24 reference data not found")


IDENTITY = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]


def raw(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def X(rpy=(0.0, 0.0, 0.0), p=(0.0, 0.0, 0.0)) -> RigidTransform:
    return RigidTransform(RollPitchYaw(*rpy), np.asarray(p, dtype=float))


# ----------------------------------------------------------------------------------- the reference data


def test_the_reference_set_is_complete():
    assert len(ALL_TASKS) == 107


@pytest.mark.parametrize("path", ALL_TASKS, ids=lambda p: str(p.relative_to(TASKS)))
def test_every_reference_task_loads(path: Path):
    task = load_task(path)
    data = raw(path)
    assert task.id == data["header"]["ID"]
    assert task.package_dir == TASKS.resolve()
    assert task.path == path.resolve()
    assert task.version == "2022"
    assert len(task.goals) == len(data["goals"]) > 0
    assert [g.id for g in task.goals] == [g["ID"] for g in data["goals"]]
    assert len(task.obstacles) == len(data["obstacles"])
    assert task.time_step == pytest.approx(0.01)
    np.testing.assert_allclose(task.gravity, [0.0, 0.0, -9.81])
    for g, gd in zip(task.goals, data["goals"]):
        np.testing.assert_allclose(g.X_WG.GetAsMatrix4(), np.array(gd["goalPose"]["nominal"]), atol=1e-7)
    lo, hi = task.base.position_bounds()
    assert np.isfinite(lo).all() and np.isfinite(hi).all() and (lo <= hi).all()
    assert task.summary().startswith(f"task {task.id}\n")


def test_simple_task_model():
    task = load_task(SIMPLE_0)
    assert task.id == "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/0"
    assert [g.id for g in task.goals] == ["goal-2", "goal-1", "goal-0"]
    assert [g.type for g in task.goals] == ["reach"] * 3
    assert task.goal_order is None
    assert [g.id for g in task.ordered_goals()] == ["goal-2", "goal-1", "goal-0"]
    assert task.joint_limits == frozenset({"q", "tau"})
    assert task.collision_free and not task.self_collision_free and task.all_goals
    assert len(task.obstacles) == 3
    for o in task.obstacles:
        assert o.name is None
        (shape,) = o.shapes
        assert shape.kind == "box" and shape.box == (0.25, 0.25, 0.25)
    goal = task.goals[0]
    assert goal.tolerance.projection == ("x", "y", "z", "Theta_R")
    lo, hi = goal.tolerance.position_box()
    np.testing.assert_allclose(lo, [-0.001] * 3)
    np.testing.assert_allclose(hi, [0.001] * 3)
    assert goal.tolerance.max_angle() == pytest.approx(math.radians(0.5))
    assert goal.contains(goal.X_WG)
    assert not goal.contains(goal.X_WG @ X(p=(0.0, 0.0, 0.002)))
    base = task.base
    lo, hi = base.position_bounds()
    np.testing.assert_allclose(lo, [-1, -1, -1])
    np.testing.assert_allclose(hi, [1, 1, 1])
    assert base.rotation_free and not base.is_fixed and base.bounded
    assert base.contains(X(rpy=(3.0, 1.0, -2.0), p=(0.9, -0.9, 0.5)))
    assert not base.contains(X(p=(1.1, 0.0, 0.0)))
    task.require_supported()
    assert task.unsupported() == []


def test_goal_order_of_the_real_tasks():
    for path in (LIU_DMU, LIU_QUASER):
        task = load_task(path)
        assert task.goal_order == ("0", "1", "2", "3")
        assert [g.id for g in task.ordered_goals()] == ["0", "1", "2", "3"]
        assert task.all_goals and task.self_collision_free


def test_ordered_goals_follow_the_in_order_constraint(tmp_path: Path):
    data = raw(SIMPLE_0)
    data["constraints"].append({"type": "allGoalsFulfilledInOrder", "order": ["goal-0", "goal-2"]})
    task = task_from_dict(data, tmp_path / "t.json")
    assert task.goal_order == ("goal-0", "goal-2")
    assert [g.id for g in task.ordered_goals()] == ["goal-0", "goal-2", "goal-1"]
    assert [g.id for g in task.goals] == ["goal-2", "goal-1", "goal-0"]


def test_mesh_obstacles_resolve_against_the_package_folder():
    task = load_task(LIU_DMU)
    (obstacle,) = task.obstacles
    (shape,) = obstacle.shapes
    assert shape.kind == "mesh"
    assert shape.mesh_file == (TASKS / "assets/DMU_125P_compress.stl").resolve()
    assert shape.mesh_file.is_absolute() and shape.mesh_file.is_file()
    assert shape.scale == (0.001, 0.001, 0.001)
    np.testing.assert_allclose(shape.X_WS.translation(), [-0.75, 1.75, 1.2])
    assert "mesh: 1" in task.summary()


def test_fixed_base_tasks():
    for path in sorted((TASKS / "Whitman2020/with_torque/3g_3o").glob("*.json")):
        base = load_task(path).base
        assert base.is_fixed, path
        assert not base.rotation_free, path
        assert base.tolerance.max_angle() == pytest.approx(math.radians(0.5))
        lo, hi = base.position_bounds()
        np.testing.assert_allclose(hi - lo, [0.002] * 3)
    ptp = load_task(PTP_1)
    assert ptp.base.is_fixed and not ptp.base.rotation_free
    assert ptp.base.tolerance.is_exact
    lo, hi = ptp.base.position_bounds()
    np.testing.assert_allclose(lo, [1, 2, 3])
    np.testing.assert_allclose(hi, [1, 2, 3])
    assert ptp.base.contains(X(p=(1, 2, 3)))
    assert not ptp.base.contains(X(p=(1, 2, 3.01)))
    assert not ptp.base.contains(X(rpy=(0, 0, 0.1), p=(1, 2, 3)))
    assert not load_task(SIMPLE_0).base.is_fixed


def test_at_goal_loads_but_is_not_supported():
    task = load_task(PTP_1)
    assert [g.type for g in task.goals] == ["at", "reach"]
    assert task.goals[0].tolerance.projection == ("r_sph", "Theta_R")
    with pytest.raises(UnsupportedError) as err:
        task.require_supported()
    assert str(err.value) == f"{PTP_1.resolve()}: goals[0]: goal type 'at' is not supported yet"
    assert "supported: no" in task.summary()


def test_other_known_goal_types_load(tmp_path: Path):
    data = raw(SIMPLE_0)
    data["goals"].append({"ID": "rest", "type": "pause", "duration": 0.5})
    data["goals"].append({"ID": "back", "type": "returnTo", "returnToGoal": "goal-2"})
    task = task_from_dict(data, tmp_path / "t.json")
    assert task.goals[3].type == "pause" and task.goals[3].duration == 0.5 and task.goals[3].X_WG is None
    assert task.goals[4].type == "returnTo"
    with pytest.raises(UnsupportedError, match=r"goals\[3\]: goal type 'pause' is not supported yet"):
        task.require_supported()


def test_the_goal_registry_holds_the_format_types():
    assert goal_type_names() == GOAL_TYPES == ("at", "reach", "returnTo", "pause", "pick", "place", "follow",
                                               "leave", "cover")
    assert supported_goal_types() == SUPPORTED_GOAL_TYPES == frozenset({"reach"})
    assert [goal_type(n).name for n in GOAL_TYPES] == list(GOAL_TYPES)
    assert [c[0] for c in GOAL_TYPE_CASES] == list(GOAL_TYPES)  # the case table below covers every type
    assert unsupported_reason("reach") is None
    assert unsupported_reason("follow") == "goal type 'follow' is not supported yet"
    with pytest.raises(KeyError):
        goal_type("teleport")
    with pytest.raises(ValueError, match="registered twice"):
        register("reach")(lambda g: GoalFields(None, None, None))
    assert goal_type("reach").supported  # the failed registration left the registry as it was


# A goal of each type with only ID and type: the first required field it misses (None: it loads), then the
# fields that make it complete.
_POSE = {"nominal": IDENTITY, "toleranceProjection": ["r_sph"], "tolerance": [[0.0, 0.01]]}
GOAL_TYPE_CASES = [
    ("at", "goalPose", {"goalPose": _POSE}),
    ("reach", "goalPose", {"goalPose": _POSE}),
    ("returnTo", None, {"returnToGoal": "goal-0"}),
    ("pause", "duration", {"duration": 1.5}),
    ("pick", "objectID", {"objectID": "part"}),
    ("place", "goalPose", {"goalPose": _POSE, "objectID": "part"}),
    ("follow", "trajectory", {"trajectory": {"pose": []}}),
    ("leave", "duration", {"duration": 2.0, "occupiedSpace": [{}]}),
    ("cover", "volume", {"volume": {}, "tool": "brush"}),
]


@pytest.mark.parametrize("gtype,missing,complete", GOAL_TYPE_CASES, ids=[c[0] for c in GOAL_TYPE_CASES])
def test_each_goal_type_reads_its_fields(tmp_path: Path, gtype: str, missing: str | None,
                                         complete: dict[str, Any]):
    bare = {"ID": "new", "type": gtype}
    if missing is None:
        assert task_from_dict({**raw(SIMPLE_0), "goals": raw(SIMPLE_0)["goals"] + [bare]}, tmp_path / "t.json")
    else:
        _expect_error(_variant(tmp_path, lambda d: d["goals"].append(bare)), f"goals[3].{missing}",
                      "required field is missing")
    task = load_task(_variant(tmp_path, lambda d: d["goals"].append({**bare, **complete}), name="full.json"))
    goal = task.goal("new")
    assert goal.type == gtype
    assert (goal.X_WG is not None) == ("goalPose" in complete)
    assert goal.duration == complete.get("duration")
    assert task_to_dict(task)["goals"][3] == {**bare, **complete}
    if gtype == "reach":
        task.require_supported()
    else:
        with pytest.raises(UnsupportedError, match=rf"goals\[3\]: goal type '{gtype}' is not supported yet"):
            task.require_supported()


def test_leave_needs_an_occupied_space(tmp_path: Path):
    path = _variant(tmp_path, lambda d: d["goals"].append({"ID": "l", "type": "leave", "duration": 1.0,
                                                            "occupiedSpace": []}))
    _expect_error(path, "goals[3].occupiedSpace", "expected at least 1 item(s), got 0")


def test_a_goal_with_position_tolerance_only():
    # 3g_3o/34 goal-2 is the one reference goal with a ±1 m box and free rotation.
    goal = load_task(SIMPLE_34).goal("goal-2")
    assert goal.tolerance.projection == ("x", "y", "z")
    assert goal.tolerance.max_angle() is None
    assert goal.contains(goal.X_WG @ X(rpy=(1.0, 2.0, 3.0), p=(0.5, -0.5, 0.9)))


def test_edge_task_with_tolerance_frame_field_loads():
    task = load_task(EDGE)
    assert task.raw["constraints"][3]["pose"]["frame"] == ["nominal"] * 3
    assert [g.id for g in task.goals] == ["Goal 0", "Goal 1", "Goal 2"]
    assert task.base.bounded and task.base.rotation_free


# -------------------------------------------------------------------------------------------- tolerances


def test_position_errors_are_in_the_nominal_frame():
    X_WN = X(rpy=(0.0, 0.0, math.pi / 2), p=(1.0, 2.0, 3.0))  # nominal x axis = world y axis
    X_WA = X(p=(1.0, 2.5, 3.0))  # 0.5 m along world y = nominal x
    tol = Tolerance(("x", "y", "z", "r_sph", "r_cyl", "Theta_R"), np.array([[-1, 1]] * 6))
    errs = tol.errors(X_WN, X_WA)
    assert errs["x"] == pytest.approx(0.5)
    assert errs["y"] == pytest.approx(0.0, abs=1e-12)
    assert errs["z"] == pytest.approx(0.0, abs=1e-12)
    assert errs["r_sph"] == pytest.approx(0.5)
    assert errs["r_cyl"] == pytest.approx(0.5)
    assert errs["Theta_R"] == pytest.approx(math.pi / 2)


def test_rotation_angle_is_accurate_near_zero_and_pi():
    tol = Tolerance(("Theta_R",), np.array([[0.0, 1.0]]))
    for angle in (1e-9, 1e-4, 0.5, math.pi - 1e-7):
        X_WA = RigidTransform(RotationMatrix.MakeYRotation(angle) @ RotationMatrix(RollPitchYaw(0.3, 0.2, 0.1)),
                              [0.0, 0.0, 0.0])
        X_WN = RigidTransform(RollPitchYaw(0.3, 0.2, 0.1), [0.0, 0.0, 0.0])
        assert tol.errors(X_WN, X_WA)["Theta_R"] == pytest.approx(angle, rel=1e-6, abs=1e-12)


def test_contains_and_slack():
    tol = Tolerance(("x", "Theta_R"), np.array([[0.0, 0.1], [0.0, 0.01]]))
    assert tol.contains(X(), X(p=(0.05, 5.0, -5.0)))  # y, z unconstrained
    assert not tol.contains(X(), X(p=(0.12, 0.0, 0.0)))
    assert tol.contains(X(), X(p=(0.12, 0.0, 0.0)), slack=0.03)
    assert not tol.contains(X(), X(rpy=(0.02, 0.0, 0.0)))
    assert not tol.contains(X(), X(p=(-0.01, 0.0, 0.0)))


def test_bounds_helpers():
    box = Tolerance(("x", "y", "z"), np.array([[-0.1, 0.2], [-0.3, 0.0], [0.0, 0.0]]))
    assert box.max_angle() is None
    assert box.max_distance() == pytest.approx(math.hypot(0.2, 0.3))
    sph = Tolerance(("r_sph", "Theta_R"), np.array([[0.0, 0.01], [0.0, 0.1]]))
    assert sph.position_box() is None
    assert sph.max_distance() == pytest.approx(0.01)
    assert sph.max_angle() == pytest.approx(0.1)
    only_x = Tolerance(("x",), np.array([[-1.0, 1.0]]))
    lo, hi = only_x.position_box()
    assert lo[0] == -1.0 and hi[0] == 1.0 and np.isinf(lo[1:]).all() and np.isinf(hi[1:]).all()
    assert math.isinf(only_x.max_distance())
    exact = Tolerance.exact()
    assert exact.is_exact and exact.max_distance() == 0.0 and exact.max_angle() == 0.0
    assert exact.contains(X(p=(1, 2, 3)), X(p=(1, 2, 3)))
    assert not exact.contains(X(p=(1, 2, 3)), X(p=(1, 2, 3.001)))


def test_tolerance_rejects_bad_construction():
    with pytest.raises(ValueError, match="lower <= upper"):
        Tolerance(("x",), np.array([[1.0, 0.0]]))
    with pytest.raises(ValueError, match="unknown tolerance projection 'q'"):
        Tolerance(("q",), np.array([[0.0, 1.0]]))
    with pytest.raises(ValueError, match="shape"):
        Tolerance(("x", "y"), np.array([[0.0, 1.0]]))
    tol = Tolerance(("x",), [[0.0, 1.0]])
    with pytest.raises(ValueError):
        tol.intervals[0, 0] = 5.0  # read-only


def test_rotated_base_nominal_gives_world_bounding_box():
    R = RotationMatrix.MakeZRotation(math.pi / 4)
    base = BasePlacement(RigidTransform(R, [1.0, 0.0, 0.0]), ("x", "y", "z"),
                         np.array([[-1.0, 1.0], [-0.5, 0.5], [0.0, 0.2]]))
    lo, hi = base.position_bounds()
    half = (1.0 + 0.5) / math.sqrt(2)
    np.testing.assert_allclose(lo, [1.0 - half, -half, 0.0], atol=1e-12)
    np.testing.assert_allclose(hi, [1.0 + half, half, 0.2], atol=1e-12)
    # a point in the world box but outside the rotated box
    assert not base.contains(RigidTransform([1.0 + 0.95 * half, 0.95 * half, 0.1]))
    assert base.contains(RigidTransform(R, [1.0, 0.0, 0.1]) @ RigidTransform([0.9, -0.4, 0.0]))


def test_unconstrained_base():
    base = BasePlacement.unconstrained()
    lo, hi = base.position_bounds()
    assert np.isneginf(lo).all() and np.isposinf(hi).all()
    assert not base.bounded and base.rotation_free and not base.is_fixed
    data = raw(SIMPLE_0)
    data["constraints"] = [c for c in data["constraints"] if c["type"] != "basePlacement"]
    task = task_from_dict(data, "no_base.json")
    assert not task.base.bounded
    with pytest.raises(UnsupportedError, match="unbounded base"):
        task.require_supported()
    assert all(c["type"] != "basePlacement" for c in task_to_dict(task)["constraints"])


# ------------------------------------------------------------------------------- package dir, strings


def test_package_dir_is_derived_from_the_id(tmp_path: Path):
    data = raw(SIMPLE_0)
    nested = tmp_path / "pkg" / (data["header"]["ID"] + ".json")
    nested.parent.mkdir(parents=True)
    nested.write_text(json.dumps(data))
    assert load_task(nested).package_dir == (tmp_path / "pkg").resolve()
    flat = tmp_path / "elsewhere.json"
    flat.write_text(json.dumps(data))
    assert load_task(flat).package_dir == tmp_path.resolve()
    other = tmp_path / "explicit"
    assert load_task(flat, package_dir=other).package_dir == other.resolve()


def test_load_task_str():
    task = load_task_str(SIMPLE_0.read_text(), name="simple0", package_dir=TASKS)
    assert task.id.endswith("3g_3o/0") and len(task.goals) == 3
    with pytest.raises(TaskError, match=r"^simple0: header\.version: "):
        load_task_str(SIMPLE_0.read_text().replace('"2022"', '"2020b"'), name="simple0")


# ------------------------------------------------------------------------------------------ round trip


def _assert_json_close(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        for k in a:
            _assert_json_close(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_json_close(x, y, f"{where}[{i}]")
    elif isinstance(a, (int, float)) and not isinstance(a, bool):
        assert b == pytest.approx(a, abs=1e-7), where
    else:
        assert a == b, where


def _normalized(data: dict) -> dict:
    """The reference JSON with constraints as task_to_dict orders and merges them."""
    d = copy.deepcopy(data)
    d.setdefault("obstacles", [])
    parts = [p for c in d["constraints"] if c["type"] == "joint" for p in c["parts"]]
    order = {"joint": 0, "collisionFree": 1, "selfCollisionFree": 2, "allGoalsFulfilledInOrder": 3,
             "allGoalsFulfilled": 3, "basePlacement": 4}
    cons = [c for c in d["constraints"] if c["type"] != "joint"]
    if parts:
        cons.append({"type": "joint", "parts": [p for p in ("q", "dq", "ddq", "tau") if p in parts]})
    poses = [c["pose"] for c in cons if c["type"] == "basePlacement"] + [g["goalPose"] for g in d["goals"]]
    for pose in poses:  # tolerance frames are all "nominal", the default, and are not written back
        assert all(f == "nominal" for key in ("frame", "toleranceFrame") for f in pose.pop(key, []))
    d["constraints"] = sorted(cons, key=lambda c: order[c["type"]])
    return d


@pytest.mark.parametrize("path", [SIMPLE_0, FIXED_0, PTP_1, LIU_DMU, EDGE], ids=lambda p: p.stem)
def test_task_to_dict_reproduces_the_file(path: Path):
    _assert_json_close(_normalized(raw(path)), task_to_dict(load_task(path)))


def test_write_task_round_trip(tmp_path: Path):
    task = load_task(SIMPLE_0)
    out = tmp_path / "tasks" / f"{task.id}.json"
    write_task(task, out)
    again = load_task(out)
    assert again.package_dir == (tmp_path / "tasks").resolve()
    assert task_to_dict(again) == task_to_dict(task)
    for a, b in zip(task.goals, again.goals):
        np.testing.assert_array_equal(a.X_WG.GetAsMatrix4(), b.X_WG.GetAsMatrix4())
        np.testing.assert_array_equal(a.tolerance.intervals, b.tolerance.intervals)


def test_write_task_from_a_dict_validates_first(tmp_path: Path):
    data = raw(SIMPLE_0)
    out = tmp_path / "t.json"
    write_task(data, out)
    assert load_task(out).id == data["header"]["ID"]
    data["goals"][0]["type"] = "teleport"
    bad = tmp_path / "bad.json"
    with pytest.raises(TaskError, match=r"goals\[0\]\.type"):
        write_task(data, bad)
    assert not bad.exists()


def test_pose_json_helpers_round_trip():
    X_AB = X(rpy=(0.1, -0.2, 0.3), p=(1.0, -2.0, 0.5))
    back = pose_from_json(pose_to_json(X_AB), "f", "pose")
    np.testing.assert_array_equal(back.GetAsMatrix4(), X_AB.GetAsMatrix4())


# ------------------------------------------------------------------------------------------ bad input

Mutation = Callable[[dict], Any]


def _variant(tmp_path: Path, mutate: Mutation, base: Path = SIMPLE_0, name: str = "variant.json") -> Path:
    data = raw(base)
    mutate(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _expect_error(path: Path, field: str, *words: str) -> TaskError:
    with pytest.raises(TaskError) as err:
        load_task(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    assert err.value.file == str(path)
    assert err.value.field == field, msg
    assert f": {field}: " in msg or not field, msg
    for w in words:
        assert w in msg, msg
    return err.value


def test_missing_file(tmp_path: Path):
    path = tmp_path / "nope.json"
    _expect_error(path, "", "does not exist")


def test_directory_instead_of_file(tmp_path: Path):
    _expect_error(tmp_path, "", "not a regular file")


def test_malformed_json_names_line_and_column(tmp_path: Path):
    path = tmp_path / "broken.json"
    text = SIMPLE_0.read_text().splitlines()
    text[3] = text[3] + ","  # "version": "2022",,  -> error on line 4
    path.write_text("\n".join(text))
    err = _expect_error(path, "", "malformed JSON", "line 4, column")
    assert "column" in err.reason


def test_not_utf8(tmp_path: Path):
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"header": "\xe9"}')
    _expect_error(path, "", "not UTF-8")


def test_top_level_not_an_object(tmp_path: Path):
    path = tmp_path / "list.json"
    path.write_text("[1, 2]")
    _expect_error(path, "", "expected an object, got array")


def set_path(data: Any, keys: tuple, value: Any) -> None:
    for k in keys[:-1]:
        data = data[k]
    data[keys[-1]] = value


def del_path(data: Any, keys: tuple) -> None:
    for k in keys[:-1]:
        data = data[k]
    del data[keys[-1]]


NON_ORTHONORMAL = [[1, 0.01, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
REFLECTION = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]
BAD_LAST_ROW = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]

# (test id, mutation, expected field, words in the message)
BAD_CASES: list[tuple[str, Mutation, str, tuple[str, ...]]] = [
    ("unknown top-level key", lambda d: d.update(obstacle=[]), "obstacle", ("unknown top-level field",)),
    ("header missing", lambda d: d.pop("header"), "header", ("required field is missing",)),
    ("goals missing", lambda d: d.pop("goals"), "goals", ("required field is missing",)),
    ("goals not a list", lambda d: d.update(goals={}), "goals", ("expected an array, got object",)),
    ("version 2020b", lambda d: set_path(d, ("header", "version"), "2020b"), "header.version",
     ("unsupported format version '2020b'", "'2022'")),
    ("version number", lambda d: set_path(d, ("header", "version"), 2022), "header.version",
     ("unsupported format version 2022",)),
    ("version missing", lambda d: del_path(d, ("header", "version")), "header.version", ("missing",)),
    ("ID missing", lambda d: del_path(d, ("header", "ID")), "header.ID", ("required field is missing",)),
    ("ID not a string", lambda d: set_path(d, ("header", "ID"), 7), "header.ID", ("expected a string",)),
    ("time step is a string", lambda d: set_path(d, ("header", "timeStepSize"), "0.01"),
     "header.timeStepSize", ("expected a number, got string",)),
    ("time step is a bool", lambda d: set_path(d, ("header", "timeStepSize"), True),
     "header.timeStepSize", ("expected a number, got boolean",)),
    ("time step zero", lambda d: set_path(d, ("header", "timeStepSize"), 0), "header.timeStepSize",
     ("must be positive",)),
    ("gravity wrong length", lambda d: set_path(d, ("header", "gravity"), [0, -9.81]), "header.gravity",
     ("expected an array of 3 items, got 2",)),
    ("author not a list", lambda d: set_path(d, ("header", "author"), "me"), "header.author",
     ("expected an array",)),
    ("goal ID missing", lambda d: del_path(d, ("goals", 1, "ID")), "goals[1].ID", ("missing",)),
    ("duplicate goal ID", lambda d: set_path(d, ("goals", 1, "ID"), "goal-2"), "goals[1].ID",
     ("used twice",)),
    ("unknown goal type", lambda d: set_path(d, ("goals", 2, "type"), "teleport"), "goals[2].type",
     ("unknown goal type 'teleport'",)),
    ("reach without pose", lambda d: del_path(d, ("goals", 1, "goalPose")), "goals[1].goalPose",
     ("required field is missing",)),
    ("pose missing nominal", lambda d: del_path(d, ("goals", 1, "goalPose", "nominal")),
     "goals[1].goalPose.nominal", ("missing",)),
    ("pose 3 rows", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal"), IDENTITY[:3]),
     "goals[1].goalPose.nominal", ("expected an array of 4 items, got 3",)),
    ("pose row of 3", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal", 2), [0, 0, 1]),
     "goals[1].goalPose.nominal[2]", ("4 items, got 3",)),
    ("pose entry string", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal", 0, 3), "0.5"),
     "goals[1].goalPose.nominal[0][3]", ("expected a number, got string",)),
    ("pose not a list", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal"), "eye(4)"),
     "goals[1].goalPose.nominal", ("expected an array, got string",)),
    ("pose last row", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal"), BAD_LAST_ROW),
     "goals[1].goalPose.nominal", ("last row must be [0, 0, 0, 1]",)),
    ("pose not orthonormal", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal"), NON_ORTHONORMAL),
     "goals[1].goalPose.nominal", ("not orthonormal",)),
    ("pose reflection", lambda d: set_path(d, ("goals", 1, "goalPose", "nominal"), REFLECTION),
     "goals[1].goalPose.nominal", ("determinant -1",)),
    ("obstacle pose reflection", lambda d: set_path(d, ("obstacles", 0, "collision", 0, "pose"), REFLECTION),
     "obstacles[0].collision[0].pose", ("determinant -1",)),
    ("base pose not rigid", lambda d: set_path(d, ("constraints", 4, "pose", "nominal"), NON_ORTHONORMAL),
     "constraints[4].pose.nominal", ("not a rigid transform",)),
    ("inverted tolerance", lambda d: set_path(d, ("goals", 0, "goalPose", "tolerance", 2), [0.001, -0.001]),
     "goals[0].goalPose.tolerance[2]", ("inverted interval", "lower bound 0.001 > upper bound -0.001")),
    ("inverted base tolerance", lambda d: set_path(d, ("constraints", 4, "pose", "tolerance", 1), [1, -1]),
     "constraints[4].pose.tolerance[1]", ("inverted interval",)),
    ("tolerance length mismatch", lambda d: d["goals"][0]["goalPose"]["tolerance"].pop(),
     "goals[0].goalPose.tolerance", ("has 3 interval(s)", "4 name(s)")),
    ("tolerance without projection", lambda d: del_path(d, ("goals", 0, "goalPose", "toleranceProjection")),
     "goals[0].goalPose.toleranceProjection", ("missing",)),
    ("interval of 3", lambda d: set_path(d, ("goals", 0, "goalPose", "tolerance", 0), [-1, 0, 1]),
     "goals[0].goalPose.tolerance[0]", ("expected an array of 2 items, got 3",)),
    ("interval string", lambda d: set_path(d, ("goals", 0, "goalPose", "tolerance", 0, 1), "1mm"),
     "goals[0].goalPose.tolerance[0][1]", ("expected a number",)),
    ("unknown projection", lambda d: set_path(d, ("goals", 0, "goalPose", "toleranceProjection", 3), "angle"),
     "goals[0].goalPose.toleranceProjection[3]", ("unknown tolerance projection 'angle'",)),
    ("unsupported projection", lambda d: set_path(d, ("goals", 0, "goalPose", "toleranceProjection", 3), "R"),
     "goals[0].goalPose.toleranceProjection[3]", ("'R' is not supported yet",)),
    ("repeated projection", lambda d: set_path(d, ("goals", 0, "goalPose", "toleranceProjection", 1), "x"),
     "goals[0].goalPose.toleranceProjection[1]", ("listed twice",)),
    ("unknown obstacle type", lambda d: set_path(d, ("obstacles", 2, "collision", 0, "type"), "cone"),
     "obstacles[2].collision[0].type", ("unknown obstacle type 'cone'",)),
    ("box size missing", lambda d: del_path(d, ("obstacles", 0, "collision", 0, "parameters", "y")),
     "obstacles[0].collision[0].parameters.y", ("missing",)),
    ("box size string", lambda d: set_path(d, ("obstacles", 0, "collision", 0, "parameters", "x"), "big"),
     "obstacles[0].collision[0].parameters.x", ("expected a number, got string",)),
    ("box size negative", lambda d: set_path(d, ("obstacles", 0, "collision", 0, "parameters", "x"), -0.25),
     "obstacles[0].collision[0].parameters.x", ("must be positive",)),
    ("sphere radius zero", lambda d: set_path(d, ("obstacles", 1, "collision", 0),
                                              {"type": "sphere", "parameters": {"r": 0}, "pose": IDENTITY}),
     "obstacles[1].collision[0].parameters.r", ("must be positive",)),
    ("cylinder without height", lambda d: set_path(d, ("obstacles", 1, "collision", 0),
                                                   {"type": "cylinder", "parameters": {"r": 0.1}}),
     "obstacles[1].collision[0].parameters.z", ("missing",)),
    ("collision empty", lambda d: set_path(d, ("obstacles", 0, "collision"), []), "obstacles[0].collision",
     ("at least 1",)),
    ("duplicate obstacle ID", lambda d: set_path(d, ("obstacles", 1, "ID"), d["obstacles"][0]["ID"]),
     "obstacles[1].ID", ("used twice",)),
    ("unknown constraint", lambda d: set_path(d, ("constraints", 0, "type"), "beFast"), "constraints[0].type",
     ("unknown constraint type 'beFast'",)),
    ("unknown joint part", lambda d: set_path(d, ("constraints", 0, "parts"), ["jerk"]),
     "constraints[0].parts[0]", ("unknown joint constraint part 'jerk'",)),
    ("two base placements", lambda d: d["constraints"].append(copy.deepcopy(d["constraints"][4])),
     "constraints[5]", ("more than one basePlacement",)),
    ("order with unknown goal", lambda d: d["constraints"].append({"type": "allGoalsFulfilledInOrder",
                                                                   "order": ["goal-0", "goal-9"]}),
     "constraints[5].order[1]", ("'goal-9', which does not exist",)),
    ("pause without duration", lambda d: d["goals"].append({"ID": "p", "type": "pause"}), "goals[3].duration",
     ("missing",)),
    ("pause negative duration", lambda d: d["goals"].append({"ID": "p", "type": "pause", "duration": -1}),
     "goals[3].duration", ("must be positive",)),
    ("returnTo unknown goal", lambda d: d["goals"].append({"ID": "r", "type": "returnTo",
                                                           "returnToGoal": "nowhere"}),
     "goals[3].returnToGoal", ("'nowhere', which does not exist",)),
    ("tolerance frame world", lambda d: set_path(d, ("constraints", 4, "pose", "frame"), ["world"] * 3),
     "constraints[4].pose.frame[0]", ("'world' is not supported",)),
]


@pytest.mark.parametrize("mutate,field,words", [c[1:] for c in BAD_CASES], ids=[c[0] for c in BAD_CASES])
def test_bad_input_names_file_and_field(tmp_path: Path, mutate: Mutation, field: str, words: tuple[str, ...]):
    data = raw(SIMPLE_0)
    assert data["constraints"][4]["type"] == "basePlacement"  # the cases above rely on this layout
    _expect_error(_variant(tmp_path, mutate), field, *words)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_rejected(tmp_path: Path, literal: str):
    data = raw(SIMPLE_0)
    data["goals"][1]["goalPose"]["nominal"][0][3] = 12345.678
    path = tmp_path / "nonfinite.json"
    path.write_text(json.dumps(data).replace("12345.678", literal))
    assert literal in path.read_text()
    _expect_error(path, "goals[1].goalPose.nominal[0][3]", "not finite")


def test_non_finite_number_in_an_unread_field(tmp_path: Path):
    data = raw(SIMPLE_0)
    data["header"]["extra"] = 12345.678
    path = tmp_path / "nonfinite.json"
    path.write_text(json.dumps(data).replace("12345.678", "NaN"))
    _expect_error(path, "header.extra", "not finite")


def test_slightly_non_orthonormal_rotation_is_accepted_and_repaired(tmp_path: Path):
    c, s = math.cos(0.3), math.sin(0.3)
    nominal = [[c, -s + 2e-7, 0, 0.5], [s, c, 0, 0], [0, 0, 1 + 1e-7, 0], [0, 0, 0, 1]]
    path = _variant(tmp_path, lambda d: set_path(d, ("goals", 0, "goalPose", "nominal"), nominal))
    R = load_task(path).goals[0].X_WG.rotation().matrix()
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(R, np.array(nominal)[:3, :3], atol=1e-6)


# ------------------------------------------------------------------------------------------ mesh files


def _mesh_task(tmp_path: Path, file: str) -> Path:
    """A copy of the DMU task in tmp_path/pkg with a dummy mesh asset and the given mesh path."""
    pkg = tmp_path / "pkg"
    (pkg / "assets").mkdir(parents=True)
    (pkg / "assets" / "DMU_125P_compress.stl").write_text("solid dummy\nendsolid dummy\n")
    data = raw(LIU_DMU)
    data["obstacles"][0]["collision"][0]["parameters"]["file"] = file
    path = pkg / "task.json"
    path.write_text(json.dumps(data))
    return path


def test_mesh_in_a_copied_package(tmp_path: Path):
    path = _mesh_task(tmp_path, "assets/DMU_125P_compress.stl")
    shape = load_task(path).obstacles[0].shapes[0]
    assert shape.mesh_file == (tmp_path / "pkg/assets/DMU_125P_compress.stl").resolve()
    d = task_to_dict(load_task(path))
    assert d["obstacles"][0]["collision"][0]["parameters"]["file"] == "assets/DMU_125P_compress.stl"


def test_missing_mesh_file(tmp_path: Path):
    path = _mesh_task(tmp_path, "assets/missing.stl")
    _expect_error(path, "obstacles[0].collision[0].parameters.file", "'assets/missing.stl' does not exist")


def test_mesh_path_escaping_the_package(tmp_path: Path):
    (tmp_path / "secret.stl").write_text("solid x\nendsolid x\n")  # exists, but outside the package
    path = _mesh_task(tmp_path, "../secret.stl")
    _expect_error(path, "obstacles[0].collision[0].parameters.file", "lies outside the task's package folder")
    path2 = _mesh_task(tmp_path / "b", "../../etc/passwd")
    _expect_error(path2, "obstacles[0].collision[0].parameters.file", "lies outside")
    path3 = _mesh_task(tmp_path / "c", "assets/../../secret.stl")
    _expect_error(path3, "obstacles[0].collision[0].parameters.file", "lies outside")


def test_mesh_absolute_path(tmp_path: Path):
    path = _mesh_task(tmp_path, str(tmp_path / "pkg" / "assets" / "DMU_125P_compress.stl"))
    _expect_error(path, "obstacles[0].collision[0].parameters.file", "is an absolute path")


def test_mesh_symlink_out_of_the_package(tmp_path: Path):
    (tmp_path / "outside.stl").write_text("solid x\nendsolid x\n")
    path = _mesh_task(tmp_path, "assets/link.stl")
    (tmp_path / "pkg" / "assets" / "link.stl").symlink_to(tmp_path / "outside.stl")
    _expect_error(path, "obstacles[0].collision[0].parameters.file", "lies outside")


def test_mesh_scale_checks(tmp_path: Path):
    path = _mesh_task(tmp_path, "assets/DMU_125P_compress.stl")
    data = json.loads(path.read_text())
    data["obstacles"][0]["collision"][0]["parameters"]["scale"] = [0.001, 0.0, 0.001]
    path.write_text(json.dumps(data))
    _expect_error(path, "obstacles[0].collision[0].parameters.scale[1]", "must be positive")
    data["obstacles"][0]["collision"][0]["parameters"]["scale"] = 0.01
    path.write_text(json.dumps(data))
    assert load_task(path).obstacles[0].shapes[0].scale == (0.01, 0.01, 0.01)


def test_goal_is_frozen():
    goal = load_task(SIMPLE_0).goals[0]
    assert isinstance(goal, Goal)
    with pytest.raises(AttributeError):
        goal.id = "other"  # type: ignore[misc]
    assert isinstance(load_task(SIMPLE_0), Task)
