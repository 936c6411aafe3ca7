"""The task solver end to end on real scenes, judged by the independent validator; and the validator
rejecting solutions corrupted on purpose, each with the right reason."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.errors import UnsupportedError
from drake_bpo.generate import example_task_path
from drake_bpo.solution import load_solution, write_solution
from drake_bpo.solver import STAGES, TaskSolver
from drake_bpo.task import load_task
from drake_bpo.validate import validate
from tests.conftest import BPO24, SIMPLE, first_success, needs_bpo24


@pytest.fixture(scope="module")
def solved():
    """A solver on the bundled example task and its first success among seeded random base poses."""
    task = load_task(example_task_path())
    solver, result = first_success(task)
    return task, solver, result


def test_a_success_is_valid_and_consistent(solved):
    task, solver, result = solved
    assert result.stage == "done" and result.reason == ""
    solution = result.to_solution(solver)
    report = validate(task, solution)
    assert report.valid, report.text()
    tr = result.trajectory
    assert result.cost == pytest.approx(tr.t[-1])
    # Each goal's configuration puts the TCP inside the goal's tolerance.
    for goal, q in zip(task.ordered_goals(), result.configurations):
        assert goal.contains(solver.scene.tcp_pose(result.X_WB, q))
    # Every stage reports its CPU time.
    assert set(result.stage_times) == set(STAGES)


def test_a_solution_round_trips_through_the_cli_validator(solved, tmp_path):
    task, solver, result = solved
    path = tmp_path / "solution.json"
    write_solution(result.to_solution(solver), path)
    again = load_solution(path)
    np.testing.assert_allclose(again.q, result.trajectory.q)
    out = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "validate", str(example_task_path()), str(path)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    assert out.stdout.startswith("valid")


def _corrupt(solution, **changes):
    return dataclasses.replace(solution, **{k: np.array(v) if isinstance(v, np.ndarray) else v for k, v in changes.items()})


def assert_rejected(task, solution, tag: str) -> list[str]:
    """The validator rejects ``solution`` with a reason starting with ``tag``; returns the reasons."""
    report = validate(task, solution)
    assert not report.valid
    assert any(r.startswith(tag) for r in report.reasons), report.reasons
    return report.reasons


def test_the_validator_rejects_a_sample_moved_into_an_obstacle(solved):
    task, solver, result = solved
    sol = result.to_solution(solver)
    scene = solver.scene
    rng = np.random.default_rng(0)
    lim = scene.limits
    for _ in range(5000):  # a configuration that hits an obstacle at this base pose
        q_bad = rng.uniform(-np.pi, np.pi, 6)
        if scene.min_distance(result.X_WB, q_bad, which="env") < 0:
            break
    else:
        pytest.fail("found no colliding configuration")
    q = sol.q.copy()
    k = len(q) // 2
    q[k] = np.clip(q_bad, lim.q_lower, lim.q_upper)
    reasons = assert_rejected(task, _corrupt(sol, q=q), "collision")
    assert any(r.startswith("consistency") for r in reasons), reasons


def test_the_validator_rejects_a_limit_exceeded(solved):
    task, solver, result = solved
    sol = result.to_solution(solver)
    dq = sol.dq.copy()
    k = int(np.argmax(np.abs(dq).max(axis=1)))
    dq[k] *= 1.0 + 2.0 * solver.scene.limits.v_max.max() / max(np.abs(dq[k]).max(), 1e-9)
    assert_rejected(task, _corrupt(sol, dq=dq), "limit dq")


def test_the_validator_rejects_a_goal_missed(solved):
    task, solver, result = solved
    sol = result.to_solution(solver)
    goal = task.ordered_goals()[0]
    k = int(np.argmin(np.abs(sol.t - sol.goal2time[goal.id])))
    q = sol.q.copy()
    q[k, 0] += 0.01  # 10 mrad at J1 moves the TCP by several mm
    assert_rejected(task, _corrupt(sol, q=q), f"goal {goal.id}: not reached")


def test_the_validator_rejects_a_base_outside_the_box(solved):
    task, solver, result = solved
    sol = result.to_solution(solver)
    X = RigidTransform(result.X_WB.rotation(), result.X_WB.translation() + np.array([2.5, 0.0, 0.0]))
    assert_rejected(task, _corrupt(sol, X_WB=X), "base")


def test_the_validator_rejects_a_wrong_cost(solved):
    task, solver, result = solved
    sol = result.to_solution(solver)
    assert_rejected(task, _corrupt(sol, cost=sol.cost - 1.0), "cost")


def test_early_stages_reject_with_their_reason():
    from drake_bpo.task import task_from_dict
    from tests.conftest import box_task_dict

    # One goal at (0.8, 0, 0.5); a cube at (0, 0.6, 0).
    task = task_from_dict(box_task_dict([((0.0, 0.6, 0.0), (0.25, 0.25, 0.25))]))
    solver = TaskSolver(task)
    outside = solver.evaluate(RigidTransform([3.0, 0.0, 0.0]))
    assert outside.stage == "base" and not outside.success and outside.cost == solver.options.failure_cost
    far = solver.evaluate(RigidTransform([-1.0, -1.0, -1.0]))  # 2.5 m from the goal
    assert far.stage == "reach" and "out of reach" in far.reason
    inside = solver.evaluate(RigidTransform([0.0, 0.6, 0.0]))  # the pedestal inside the cube
    assert inside.stage == "reach" and "collides" in inside.reason
    ok = solver.evaluate(RigidTransform([0.0, 0.0, 0.0]))
    assert ok.success, ok.report()


def test_unsupported_goals_are_refused_at_construction():
    if not (BPO24 / "tasks" / "simple" / "PTP_1.json").is_file():
        pytest.skip("BPO24 not available")
    with pytest.raises(UnsupportedError, match="'at' is not supported"):
        TaskSolver(load_task(BPO24 / "tasks" / "simple" / "PTP_1.json"))


@needs_bpo24
def test_the_solver_never_raises_on_poses_inside_the_box():
    task = load_task(SIMPLE / "4.json")  # goal-2 lies 1 mm from a cube: hard IK
    solver = TaskSolver(task, seed=1)
    rng = np.random.default_rng(1)
    lo, hi = task.base.position_bounds()
    stages = set()
    for _ in range(40):
        r = solver.evaluate(RigidTransform(rng.uniform(lo, hi)))
        stages.add(r.stage)
        assert r.cost == (r.cost if r.success else solver.options.failure_cost)
    assert stages <= set(STAGES) | {"done"}
