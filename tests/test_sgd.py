"""Adam over IK solutions on real scenes: the AutoDiffXd gradient, the IK inner loop, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_bpo.model.generate import example_task_path
from drake_bpo.optimizers import Budget, make_optimizer, run
from drake_bpo.optimizers.sgd import delta_and_gradient, pose_distance
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.space import make_space
from drake_bpo.model.task import load_task
from tests.conftest import first_pose, ik_feasible


@pytest.fixture(scope="module")
def solver() -> TaskSolver:
    return TaskSolver(load_task(example_task_path()))


@pytest.mark.parametrize("space_name", ["xyz", "xyz_rotvec"])
def test_autodiff_gradient_matches_finite_differences(solver, space_name):
    space = make_space(space_name, solver.task)
    rng = np.random.default_rng(4)
    X_BT = RigidTransform(RollPitchYaw(0.3, -1.1, 0.7), [0.4, 0.2, 0.9])
    X_WG = RigidTransform(RollPitchYaw(-0.5, 0.2, 2.0), [0.8, -0.3, 0.5])
    for _ in range(3):
        x = rng.uniform(space.lower * 0.8, space.upper * 0.8)
        d, g = delta_and_gradient(space, x, X_BT, X_WG)
        assert d == pytest.approx(pose_distance(space.to_pose(x) @ X_BT, X_WG), abs=1e-9)
        h = 1e-6
        fd = np.array([(pose_distance(space.to_pose(x + h * e) @ X_BT, X_WG)
                        - pose_distance(space.to_pose(x - h * e) @ X_BT, X_WG)) / (2 * h) for e in np.eye(space.dim)])
        np.testing.assert_allclose(g, fd, atol=1e-5)


def test_pose_distance_weighs_5mm_like_1p8_degrees():
    X = RigidTransform()
    d_pos = pose_distance(RigidTransform([0.005, 0, 0]), X)
    d_rot = pose_distance(RigidTransform(RollPitchYaw(np.deg2rad(1.8), 0, 0), [0, 0, 0]), X)
    assert d_pos == pytest.approx(d_rot, rel=1e-9)


def test_ik_steps_reach_a_reachable_goal(solver):
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=0, kinematics=solver.kinematics)
    q_goal = np.array([0.3, 0.6, -0.9, 0.4, 0.8, -0.2])
    X_WB = RigidTransform([0.1, -0.2, 0.0])
    goal = solver.goals[0]
    # a goal the arm reaches exactly at q_goal, with the task goal's tolerance
    placed = solver.kinematics.at(X_WB)
    target = type(goal)(goal.id, goal.type, placed.tcp_pose(q_goal), goal.tolerance)
    q, ok = opt.ik_steps(placed, target, q_goal + 0.15, 33)
    assert ok and target.contains(placed.tcp_pose(q))


def test_sgd_run_is_deterministic_and_finds_a_valid_success(solver):
    from drake_bpo.pipeline.validate import validate

    def candidates(seed):
        opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=seed, kinematics=solver.kinematics)
        return run(opt, solver, Budget(60.0), max_evals=6)

    a, b = candidates(7), candidates(7)
    assert [r["params"] for r in a.trace] == [r["params"] for r in b.trace]
    assert [r["params"] for r in candidates(8).trace] != [r["params"] for r in a.trace]
    assert a.success, [r["reason"] for r in a.trace]
    assert validate(solver.task, a.best.to_solution(solver)).valid


def test_ik_steps_converge_from_random_starts_at_a_feasible_base(solver):
    """Clipped DLS steps converge from most random starts where the goals are reachable (full steps
    with a stall rule converged for 38% on the tuning tasks; clipped ones for 96%)."""
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=3, kinematics=solver.kinematics)
    rng = np.random.default_rng(3)
    X_WB, _ = first_pose(solver, rng, ik_feasible, tries=300, what="IK-feasible")
    lim = solver.scene.limits
    placed = solver.kinematics.at(X_WB)
    results = [opt.ik_steps(placed, g, rng.uniform(np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi)), 33)[1]
               for g in solver.goals for _ in range(10)]
    assert np.mean(results) >= 0.6, np.mean(results)


def test_the_cost_of_an_sgd_candidate_does_not_depend_on_who_proposed_it(solver):
    """SGD hands the solver nothing: its candidate costs what a fresh solver computes there."""
    opt = make_optimizer("sgd", make_space("xyz_rotvec", solver.task), seed=5, kinematics=solver.kinematics)
    X_WB = opt.space.to_pose(opt.ask())
    assert opt.converged >= 1
    r = solver.evaluate(X_WB)
    fresh = TaskSolver(solver.task).evaluate(X_WB)
    assert (r.success, r.cost, r.stage, r.reason) == (fresh.success, fresh.cost, fresh.stage, fresh.reason)
