"""The reachability precheck (drake_bpo.pipeline.reachability): the geometry rigid to the TCP found from the
kinematics, its clearance at the goal poses, and solve/bench/inspect stopping on an unreachable goal.
Real scenes, real tasks written to disk, the real CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.pipeline.reachability import INFLUENCE, precheck, tcp_rigid_geometries
from drake_bpo.geometry.scene import Scene
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.task import load_task
from tests.conftest import ROOT, box_task_dict

NEEDED = 0.012  # the solver's planning clearance [m]
GOAL = (0.8, 0.0, 0.5)  # the goal's TCP position; the tool's z axis points up, the gripper hangs below it


def _pose(p):
    return [[1.0, 0.0, 0.0, p[0]], [0.0, 1.0, 0.0, p[1]], [0.0, 0.0, 1.0, p[2]], [0.0, 0.0, 0.0, 1.0]]


def _task(tmp_path, boxes, name="task", tolerance=None):
    d = box_task_dict(boxes, goals=[_pose(GOAL)])
    if tolerance is not None:
        d["goals"][0]["goalPose"]["tolerance"] = tolerance
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(d))
    return path


@pytest.fixture(scope="module")
def scene():
    from drake_bpo.model.generate import example_task_path

    return Scene(load_task(example_task_path()))


def _poses_in_tcp(scene, q):
    """Every robot collision geometry's pose in the TCP frame at arm q (base at the identity)."""
    plant, inspector = scene.plant, scene.scene_graph.model_inspector()
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, scene.at(RigidTransform()).full_q(q))
    X_TW = scene.robot.tcp_frame.CalcPoseInWorld(context).inverse()
    out = {}
    for bodies in scene.robot.bodies_per_module:
        for body in bodies:
            for gid in plant.GetCollisionGeometriesForBody(body):
                X_WG = body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(gid)
                out[gid] = X_TW @ X_WG
    return out


def test_the_tcp_rigid_geometry_is_exactly_the_geometry_no_joint_moves_in_the_tcp_frame(scene):
    rigid = {g.geometry: g for g in tcp_rigid_geometries(scene)}
    zero = _poses_in_tcp(scene, np.zeros(6))
    rng = np.random.default_rng(4)
    moved = set()
    for _ in range(5):
        now = _poses_in_tcp(scene, rng.uniform(-3, 3, 6))
        for gid, X in now.items():
            shape = scene.scene_graph.model_inspector().GetShape(gid)
            # a sphere's or capsule's pose about its own symmetry axis does not matter: compare what it occupies
            same_place = np.linalg.norm(X.translation() - zero[gid].translation()) < 1e-9
            if type(shape).__name__ != "Sphere":
                same_place &= np.linalg.norm(X.rotation().col(2) - zero[gid].rotation().col(2)) < 1e-9
            if not same_place:
                moved.add(gid)
    assert rigid, "no TCP-rigid geometry found"
    assert not moved & set(rigid), "a geometry called rigid moved in the TCP frame"
    assert moved | set(rigid) == set(zero), "a geometry no joint moves was not found rigid"
    gripper = {gid for b in scene.robot.bodies_per_module[-1]
               for gid in scene.plant.GetCollisionGeometriesForBody(b)}
    assert gripper <= set(rigid)
    for gid, g in rigid.items():  # X_TG as reported
        assert g.X_TG.IsNearlyEqualTo(zero[gid], 1e-9)


def test_a_box_around_the_gripper_at_the_goal_makes_the_goal_unreachable_from_every_base(tmp_path):
    # the gripper hangs 10–89 mm below the TCP: a box from 0.25 to 0.45 m high holds its lower part
    task = load_task(_task(tmp_path, [((0.8, 0.0, 0.35), (0.2, 0.2, 0.2))]))
    solver = TaskSolver(task)
    pc = solver.precheck
    assert not pc.feasible and [g.goal for g in pc.unreachable] == ["goal-0"]
    g = pc.unreachable[0]
    assert g.at_goal < 0 and g.at_goal <= g.best < NEEDED
    assert g.body in {r.label for r in pc.geometries} and "box-0" in g.obstacle
    assert g.sentence().startswith(f"goal goal-0 cannot be reached from any base: the {g.body} intersects")
    lo, hi = task.base.position_bounds()
    for p in np.random.default_rng(0).uniform(lo, hi, (5, 3)):
        result = solver.evaluate(RigidTransform(p))
        assert (result.success, result.stage, result.reason) == (False, "reach", pc.reason())


def test_a_goal_far_from_every_obstacle_is_reachable(tmp_path):
    task = load_task(_task(tmp_path, [((-1.5, 1.5, 0.1), (0.2, 0.2, 0.2))]))
    pc = TaskSolver(task).precheck
    assert pc.feasible and pc.goals[0].at_goal == INFLUENCE == pc.goals[0].best and pc.reason() == ""


def test_the_search_within_the_tolerance_finds_the_clearance_the_goal_pose_lacks(tmp_path):
    # a wall beside the TCP-rigid geometry, moved to 5 mm from it: short of the 12 mm at the goal pose;
    # a tolerance of ±30 mm in x lets the TCP move away from the wall
    def wall(face_x):
        return [((face_x + 0.05, 0.0, 0.43), (0.1, 0.4, 0.3))]

    probe = precheck(*_scene_and_goals(tmp_path, wall(GOAL[0] + 0.06), "probe"), NEEDED).goals[0].at_goal
    assert 0.01 < probe < 0.06
    boxes = wall(GOAL[0] + 0.06 - probe + 0.005)
    tight = precheck(*_scene_and_goals(tmp_path, boxes, "tight"), NEEDED)
    wide = precheck(*_scene_and_goals(tmp_path, boxes, "wide",
                                      [[-0.03, 0.03], [-0.001, 0.001], [-0.001, 0.001], [0.0, 0.0087]]), NEEDED)
    assert tight.goals[0].at_goal == pytest.approx(0.005, abs=1e-6)
    assert not tight.feasible and tight.goals[0].best < NEEDED
    assert wide.goals[0].at_goal == pytest.approx(0.005, abs=1e-6)
    assert wide.feasible and wide.goals[0].best >= NEEDED


def _scene_and_goals(tmp_path, boxes, name, tolerance=None):
    task = load_task(_task(tmp_path, boxes, name, tolerance))
    return Scene(task, base_region=task.base.position_bounds()), list(task.goals)


def _cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def test_solve_stops_at_once_on_an_unreachable_goal_and_inspect_says_why(tmp_path):
    path = _task(tmp_path, [((0.8, 0.0, 0.35), (0.2, 0.2, 0.2))])
    out = tmp_path / "run"
    r = _cli("solve", path, "--budget", "30", "--out", out, "--no-progress")
    assert r.returncode == 1, r.stderr
    assert "goal goal-0 cannot be reached from any base: the " in r.stderr and "Traceback" not in r.stderr
    assert "--no-precheck" in r.stderr
    run = json.loads((out / "run.json").read_text())
    assert run["stopped"] == "unreachable" and run["evaluations"] == 0 and run["cpu_s"] < 30
    assert run["unreachable"][0].startswith("goal goal-0 cannot be reached")
    r = _cli("solve", path, "--budget", "2", "--out", tmp_path / "anyway", "--no-progress", "--no-precheck",
             "--top", "1", "--robust-samples", "0")
    run = json.loads((tmp_path / "anyway" / "run.json").read_text())
    assert run["evaluations"] > 0 and run["stopped"] != "unreachable"
    r = _cli("inspect", "--reach", path)
    assert r.returncode == 0, r.stderr
    assert "1 goal(s) cannot be reached from any base" in r.stdout and "TCP-rigid geometry:" in r.stdout


def test_a_bench_run_on_an_unreachable_task_is_recorded_without_searching(tmp_path):
    from drake_bpo.study.runner import RunSpec, run_one

    path = _task(tmp_path, [((0.8, 0.0, 0.35), (0.2, 0.2, 0.2))])
    rec = run_one(RunSpec(path, "random", "xyz", 1, 30.0, 20.0), tmp_path / "bench")
    assert rec["status"] == "ok" and rec["success"] is False and rec["stopped"] == "unreachable"
    assert rec["n_evals"] == 0 and rec["cpu_s"] < 30 and "cannot be reached from any base" in rec["unreachable"]
