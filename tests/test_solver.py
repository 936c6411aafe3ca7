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
from drake_bpo.model.generate import example_task_path
from drake_bpo.model.solution import load_solution, write_solution
from drake_bpo.pipeline.solver import STAGES, TaskSolver
from drake_bpo.model.task import load_task
from drake_bpo.pipeline.validate import validate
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
    # Each goal's configuration (in visiting order) puts the TCP inside the goal's tolerance.
    by_id = {g.id: g for g in task.goals}
    assert sorted(result.order) == sorted(by_id) and list(solution.goal2time) == result.order
    for goal_id, q in zip(result.order, result.configurations):
        assert by_id[goal_id].contains(solver.scene.at(result.X_WB).tcp_pose(q))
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
        if scene.at(result.X_WB).min_distance(q_bad, which="env") < 0:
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
    from drake_bpo.model.task import task_from_dict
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
    solver = TaskSolver(task)
    rng = np.random.default_rng(1)
    lo, hi = task.base.position_bounds()
    stages = set()
    for _ in range(40):
        r = solver.evaluate(RigidTransform(rng.uniform(lo, hi)))
        stages.add(r.stage)
        assert r.cost == (r.cost if r.success else solver.options.failure_cost)
    assert stages <= set(STAGES) | {"done"}


def test_the_cost_is_a_function_of_the_base(solved, tmp_path):
    """The same base pose costs the same after other evaluations, in a fresh solver, and in a fresh
    ``drake-bpo evaluate --base-of`` process; the tour is the same too."""
    import json

    task, solver, result = solved
    rng = np.random.default_rng(5)
    lo, hi = task.base.position_bounds()
    for _ in range(5):  # some history
        solver.evaluate(RigidTransform(rng.uniform(lo, hi)))
    again = solver.evaluate(result.X_WB)
    fresh = TaskSolver(task).evaluate(result.X_WB)
    for r in (again, fresh):
        assert r.success and r.cost == result.cost and r.order == result.order
        np.testing.assert_array_equal(r.trajectory.q, result.trajectory.q)
    path = tmp_path / "solution.json"
    write_solution(result.to_solution(solver), path)
    out = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "evaluate", str(example_task_path()), "--base-of",
                          str(path), "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert abs(json.loads(out.stdout)["cost_s"] - result.cost) <= 1e-6


def _hard_example_success(goal_order: str = "task", order=None):
    """(task, solver, result): the first success of the bundled 5-goal example among seeded base poses,
    with the given solver goal order and, if ``order`` is given, that order required by the task."""
    import json

    from drake_bpo.pipeline.solver import SolverOptions
    from drake_bpo.model.task import task_from_dict

    data = json.loads(example_task_path("hard_0").read_text())
    if order is not None:
        data["constraints"] = [c for c in data["constraints"] if c["type"] != "allGoalsFulfilled"]
        data["constraints"].append({"type": "allGoalsFulfilledInOrder", "order": list(order)})
    task = task_from_dict(data)
    solver = TaskSolver(task, options=SolverOptions(goal_order=goal_order))
    rng = np.random.default_rng(4)
    lo, hi = task.base.position_bounds()
    for _ in range(300):
        r = solver.evaluate(RigidTransform(rng.uniform(lo, hi)))
        if r.success:
            return task, solver, r
    pytest.fail("no success among 300 base poses of the 5-goal example")


def test_a_free_goal_order_is_chosen_and_never_slower_on_straight_tours():
    task, solver, free = _hard_example_success("task")
    assert validate(task, free.to_solution(solver)).valid
    from drake_bpo.pipeline.solver import SolverOptions

    file_order = TaskSolver(task, options=SolverOptions(goal_order="file")).evaluate(free.X_WB)
    assert file_order.order == [g.id for g in task.ordered_goals()]
    if file_order.success and set(file_order.motion_methods) == set(free.motion_methods) == {"straight"}:
        assert free.cost <= file_order.cost + 1e-9  # the free search includes the file's order


def test_a_required_goal_order_is_kept_and_enforced():
    ids = [g["ID"] for g in __import__("json").loads(example_task_path("hard_0").read_text())["goals"]]
    order = ids[::-1][1:] + ids[-1:]  # another order than the file's
    task, solver, r = _hard_example_success("task", order)
    assert r.order == order
    sol = r.to_solution(solver)
    assert validate(task, sol).valid
    t = dict(sol.goal2time)
    first, second = order[0], order[1]
    t[first], t[second] = t[second], t[first]  # claim the first two goals the other way round
    reasons = validate(task, _corrupt(sol, goal2time=t)).reasons
    assert any("order" in r for r in reasons), reasons


def _with_cube(task_path, centre_W, size: float, tmp_path):
    """The task file at ``task_path`` plus a cube of edge ``size`` [m] centred at ``centre_W``."""
    import json

    from drake_bpo.model.task import load_task

    d = json.loads(task_path.read_text())
    c = [float(v) for v in centre_W]
    d["obstacles"].append({"ID": "intruder", "name": None, "collision": [{
        "type": "box", "parameters": {"x": size, "y": size, "z": size},
        "pose": [[1.0, 0.0, 0.0, c[0]], [0.0, 1.0, 0.0, c[1]], [0.0, 0.0, 1.0, c[2]], [0.0, 0.0, 0.0, 1.0]]}]})
    path = tmp_path / "with_cube.json"
    path.write_text(json.dumps(d))
    return load_task(path)


def test_the_validator_sees_an_obstacle_inside_the_pedestal(solved, tmp_path):
    # The pedestal (module 105) is a 0.16 m box from z = 0 to 0.10 m in the base frame: a 6 cm cube at
    # its centre lies wholly inside it and touches nothing else.
    task, solver, result = solved
    sol = result.to_solution(solver)
    centre = result.X_WB @ np.array([0.0, 0.0, 0.05])
    reasons = assert_rejected(_with_cube(example_task_path(), centre, 0.06, tmp_path), sol, "collision")
    assert any("'intruder'" in r and "penetrates" in r and "105_" in r for r in reasons), reasons
    # The solver agrees: its reach stage rejects the base.
    assert TaskSolver(_with_cube(example_task_path(), centre, 0.06, tmp_path)).cheap_reject(result.X_WB)


def test_the_validator_demands_the_margin(solved, tmp_path):
    # A cube beside the pedestal, 6 mm from its side: inside the 1 cm margin but clear of contact.
    task, solver, result = solved
    sol = result.to_solution(solver)
    gap, size = 0.006, 0.04
    centre = result.X_WB @ np.array([0.08 + gap + size / 2, 0.0, 0.05])
    near = _with_cube(example_task_path(), centre, size, tmp_path)
    reasons = assert_rejected(near, sol, "collision")
    assert any("is 6.0 mm from obstacle 'intruder' (margin 10.0 mm)" in r for r in reasons), reasons
    assert validate(near, sol, margin=0.005).valid
    assert validate(near, sol, margin=0.0).valid
