"""The motion stage on real scenes: the coarse edge screen never changes a verdict, retract and
seeded-IK configurations are what they claim, and tours that needed repairs (vias, KTO) pass the
independent validator."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.generate import example_task_path
from drake_bpo.solver import TaskSolver
from drake_bpo.task import load_task
from drake_bpo.validate import validate
from tests.conftest import SIMPLE, first_pose, ik_feasible, needs_bpo24


@pytest.fixture(scope="module")
def example():
    task = load_task(example_task_path())
    return task, TaskSolver(task, seed=5)


def feasible_ik(solver, rng):
    """A base pose (world) and the IK solutions per goal of the first random pose whose IK succeeds."""
    X_WB, result = first_pose(solver, rng, ik_feasible, tries=300, what="IK-feasible")
    return X_WB, result.ik_solutions


def test_the_coarse_screen_agrees_with_the_full_edge_check(example):
    task, solver = example
    scene = solver.scene
    rng = np.random.default_rng(0)
    X_WB, sols = feasible_ik(solver, rng)
    lim = scene.limits
    verdicts = []
    for _ in range(150):
        qa = sols[rng.integers(len(sols))][0]
        qb = rng.uniform(np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi))
        full = bool(scene.checker.CheckEdgeCollisionFree(scene.full_q(X_WB, qa), scene.full_q(X_WB, qb)))
        assert scene.edge_free(X_WB, qa, qb) == full
        if not scene.edge_free(X_WB, qa, qb, coarse=True):
            assert not full  # the screen rejects only edges that do collide
        verdicts.append(full)
    assert 0 < sum(verdicts) < len(verdicts)  # both kinds of edges were exercised


def test_a_retract_moves_the_tcp_by_the_offset_and_keeps_its_orientation(example):
    task, solver = example
    scene, planner = solver.scene, solver.motion
    X_WB, sols = feasible_ik(solver, np.random.default_rng(1))
    q = sols[0][0]
    X_WT = scene.tcp_pose(X_WB, q)
    offset = -0.1 * X_WT.rotation().matrix()[:, 2]  # 10 cm back along the tool axis
    r = planner.retract(X_WB, q, offset)
    X_WR = scene.tcp_pose(X_WB, r)
    assert np.linalg.norm(X_WR.translation() - (X_WT.translation() + offset)) < 2e-3
    assert (X_WT.rotation().inverse() @ X_WR.rotation()).ToAngleAxis().angle() < 0.01
    for c in planner.retracts(X_WB, q):
        assert scene.collision_free(X_WB, c)


def test_seeded_ik_solutions_reach_their_goal_collision_free(example):
    task, solver = example
    scene = solver.scene
    X_WB, sols = feasible_ik(solver, np.random.default_rng(2))
    for i, goal in enumerate(solver.goals):
        seeds = [s for k, ss in enumerate(sols) if k != i for s in ss]
        answers = solver.ik.solve_from(i, X_WB, seeds)
        assert len(answers) == len(seeds)
        assert any(a is not None for a in answers)
        for q in answers:
            if q is not None:
                assert goal.tolerance.contains(goal.X_WG, scene.tcp_pose(X_WB, q))
                assert scene.collision_free(X_WB, q)


@needs_bpo24
def test_tours_with_repaired_segments_pass_the_validator():
    """Task 20 of the tuning set is crowded: many IK-feasible base poses need vias. Every success
    that used one (with or without KTO smoothing) must pass the validator."""
    task = load_task(SIMPLE / "20.json")
    solver = TaskSolver(task, seed=11)
    rng = np.random.default_rng(11)
    lo, hi = task.base.position_bounds()
    repaired = []
    for _ in range(400):
        r = solver.evaluate(RigidTransform(rng.uniform(lo, hi)))
        if r.success and set(r.motion_methods) - {"straight"}:
            repaired.append(r)
            report = validate(task, r.to_solution(solver))
            assert report.valid, (r.motion_methods, report.reasons)
            if len(repaired) >= 3:
                break
    assert repaired, "no repaired tour among 400 poses of task 20"


@needs_bpo24
def test_a_configuration_fcl_cannot_check_counts_as_colliding():
    """FCL's GJK raises on this nearly touching capsule pair (task 66, found by the via search);
    the scene treats the configuration as colliding instead of raising, and so does every query."""
    task = load_task(SIMPLE / "66.json")
    scene = TaskSolver(task).scene
    X_WB = RigidTransform([0.35618327202592637, 0.2836567334147566, -0.18774255252576788])
    q = np.array([-0.003073268528345441, -2.7518763314243744, -3.1513655080870695, -4.063095897942297,
                  -1.0789345831173023, -1.1536015413973186])
    with pytest.raises(RuntimeError):  # the reproducer still reproduces
        scene.checker.CheckConfigCollisionFree(scene.full_q(X_WB, q))
    assert scene.collision_free(X_WB, q) is False
    assert scene.min_distance(X_WB, q) == -np.inf
    assert scene.edge_free(X_WB, q, q + 0.01) is False
