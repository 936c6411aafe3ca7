"""Adam over IK solutions on real scenes: the AutoDiffXd gradient, the IK inner loop, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_bpo.generate import example_task_path
from drake_bpo.optimizers import Budget, make_optimizer, run
from drake_bpo.ik import angular_distance
from drake_bpo.optimizers.sgd import AdamSGD, delta_and_gradient, pose_distance
from drake_bpo.solver import TaskSolver
from drake_bpo.space import make_space
from drake_bpo.task import load_task
from tests.conftest import first_pose, ik_feasible


@pytest.fixture(scope="module")
def solver() -> TaskSolver:
    return TaskSolver(load_task(example_task_path()), seed=0)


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
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=0, solver=solver)
    q_goal = np.array([0.3, 0.6, -0.9, 0.4, 0.8, -0.2])
    X_WB = RigidTransform([0.1, -0.2, 0.0])
    goal = solver.goals[0]
    # a goal the arm reaches exactly at q_goal, with the task goal's tolerance
    target = type(goal)(goal.id, goal.type, solver.scene.tcp_pose(X_WB, q_goal), goal.tolerance)
    q, ok = opt.ik_steps(X_WB, target, q_goal + 0.15, 33)
    assert ok and target.contains(solver.scene.tcp_pose(X_WB, q))


def test_sgd_run_is_deterministic_and_finds_a_valid_success(solver):
    from drake_bpo.validate import validate

    def candidates(seed):
        solver.ik.forget()
        opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=seed, solver=solver)
        return run(opt, solver, Budget(60.0), max_evals=6)

    a, b = candidates(7), candidates(7)
    assert [r["params"] for r in a.trace] == [r["params"] for r in b.trace]
    assert [r["params"] for r in candidates(8).trace] != [r["params"] for r in a.trace]
    assert a.success, [r["reason"] for r in a.trace]
    assert validate(solver.task, a.best.to_solution(solver)).valid


def test_ik_steps_converge_from_random_starts_at_a_feasible_base(solver):
    """Clipped DLS steps converge from most random starts where the goals are reachable (full steps
    with a stall rule converged for 38% on the tuning tasks; clipped ones for 96%)."""
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=3, solver=solver)
    rng = np.random.default_rng(3)
    X_WB, _ = first_pose(solver, rng, ik_feasible, tries=300, what="IK-feasible")
    lim = solver.scene.limits
    results = [opt.ik_steps(X_WB, g, rng.uniform(np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi)), 33)[1]
               for g in solver.goals for _ in range(10)]
    assert np.mean(results) >= 0.6, np.mean(results)


def test_ask_hands_collision_free_postures_to_the_solver_ik(solver):
    opt = make_optimizer("sgd", make_space("xyz_rotvec", solver.task), seed=5, solver=solver)
    solver.ik.forget()
    x = opt.ask()
    X_WB = opt.space.to_pose(x)
    assert opt.converged >= 1 and set(solver.ik.warm) == set(range(len(solver.goals)))
    for i, goal in enumerate(solver.goals):
        for q in solver.ik.warm[i]:
            assert goal.tolerance.contains(goal.X_WG, solver.scene.tcp_pose(X_WB, q))
            assert solver.scene.collision_free(X_WB, q)
    # the settled postures are offered: the solver's IK takes them without solving again
    rng = np.random.default_rng(0)
    for i, goal in enumerate(solver.goals):
        r = solver.ik.solve_goal(i, X_WB, rng)
        assert r.offered >= 1 and r.attempts == 0, (i, r.reason)
        for q in r.solutions:
            assert goal.contains(solver.scene.tcp_pose(X_WB, q)) and solver.ik.check(X_WB, q)[0] == ""


def test_settle_brings_a_converged_posture_inside_the_shrunk_tolerance(solver):
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=6, solver=solver)
    x, qs = None, None
    for _ in range(20):
        x, qs = opt.descend()
        if qs is not None:
            break
    assert qs is not None, "no descent converged in 20 tries"
    X_WB = opt.space.to_pose(x)
    for i, goal in enumerate(solver.goals):
        q = opt.settle(i, X_WB, qs[i])
        assert q is not None and solver.ik.accepts(i, X_WB, q)
        assert angular_distance(q, qs[i]) < 0.1  # a few small steps, the same posture


def test_the_plain_variant_only_warm_starts_the_solver_ik(solver):
    opt = make_optimizer("sgd", make_space("xyz", solver.task), seed=5, solver=solver, **AdamSGD.PLAIN)
    solver.ik.forget()
    X_WB = opt.space.to_pose(opt.ask())
    r = solver.ik.solve_goal(0, X_WB, np.random.default_rng(0))
    assert r.offered == 0 and r.attempts >= 1
