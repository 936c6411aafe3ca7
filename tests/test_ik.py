"""The per-goal IK on a real scene: answers inside the shrunk tolerance, and offers of answers found
elsewhere (taken without a SNOPT solve only when they pass the same tests)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.generate import example_task_path
from drake_bpo.ik import angular_distance
from drake_bpo.solver import TaskSolver
from drake_bpo.task import load_task
from tests.conftest import first_pose, ik_feasible


@pytest.fixture(scope="module")
def feasible():
    """A solver, an IK-feasible base pose of the example task and its IK solutions per goal."""
    solver = TaskSolver(load_task(example_task_path()), seed=2)
    X_WB, result = first_pose(solver, np.random.default_rng(2), ik_feasible, what="IK-feasible")
    return solver, X_WB, result.ik_solutions


def test_solutions_are_distinct_clear_and_inside_the_tolerance(feasible):
    solver, X_WB, _ = feasible
    ik = solver.ik
    ik.forget()
    for i, goal in enumerate(solver.goals):
        r = ik.solve_goal(i, X_WB, np.random.default_rng(i))
        assert r.solutions and r.attempts >= 1 and r.offered == 0
        for k, q in enumerate(r.solutions):
            assert goal.contains(solver.scene.tcp_pose(X_WB, q))
            assert ik.accepts(i, X_WB, q) and ik.check(X_WB, q)[0] == ""
            assert all(angular_distance(q, p) >= ik.options.distinct for p in r.solutions[:k])


def test_an_accepted_offer_replaces_the_search_once(feasible):
    solver, X_WB, sols = feasible
    ik = solver.ik
    ik.forget()
    q = sols[0][0]
    ik.offer(0, X_WB, [q, q + 1e-4])  # the second is the same posture: not distinct
    r = ik.solve_goal(0, X_WB, np.random.default_rng(0))
    assert (r.offered, r.attempts, len(r.solutions)) == (1, 0, 1)
    np.testing.assert_array_equal(r.solutions[0], q)
    again = ik.solve_goal(0, X_WB, np.random.default_rng(0))
    assert again.offered == 0 and again.attempts >= 1


def test_an_offer_off_the_goal_or_for_another_base_is_not_taken(feasible):
    solver, X_WB, sols = feasible
    ik = solver.ik
    q = sols[0][0]
    off = q.copy()
    off[0] += 0.05  # swings the TCP by centimetres: outside the goal's tolerance
    assert ik.accepts(0, X_WB, q) and not ik.accepts(0, X_WB, off)
    ik.forget()
    ik.offer(0, X_WB, [off])
    r = ik.solve_goal(0, X_WB, np.random.default_rng(0))
    assert r.offered == 0 and r.attempts >= 1 and r.solutions  # it was a start, then SNOPT
    assert all(ik.accepts(0, X_WB, s) for s in r.solutions)
    ik.forget()
    ik.offer(0, X_WB, [q])
    moved = RigidTransform(X_WB.translation() + [0.01, 0.0, 0.0])
    r = ik.solve_goal(0, moved, np.random.default_rng(0))
    assert r.offered == 0 and r.attempts >= 1
