"""The per-goal IK on a real scene: every posture of a goal, found the same way whatever came before,
each inside the goal's tolerance, distinct modulo 2π, and clear by the margin."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.model.generate import example_task_path
from drake_bpo.pipeline.ik import POSTURE_FLIPS, SAME_POSTURE, GoalIK, IKOptions, Verdict, angular_distance, wrist_kind
from drake_bpo.model.robot import one_turn
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.task import load_task
from tests.conftest import first_pose, ik_feasible


@pytest.fixture(scope="module")
def feasible():
    """A solver, an IK-feasible base pose of the example task and its IK solutions per goal."""
    solver = TaskSolver(load_task(example_task_path()))
    X_WB, result = first_pose(solver, np.random.default_rng(2), ik_feasible, what="IK-feasible")
    return solver, X_WB, result.ik_solutions


@pytest.mark.parametrize("analytic", [True, False], ids=["closed_form", "numerical"])
def test_solutions_are_distinct_clear_and_inside_the_tolerance(feasible, analytic):
    """Both IKs: the closed form's postures exact and told apart at SAME_POSTURE, the numerical
    search's (SNOPT solves) at ``distinct``."""
    solver, X_WB, _ = feasible
    ik = solver.ik if analytic else GoalIK(solver.scene, IKOptions(analytic=False))
    assert (ik.closed_form is not None) == analytic
    apart = SAME_POSTURE if analytic else ik.options.distinct
    placed = solver.scene.at(X_WB)
    for i, goal in enumerate(solver.goals):
        r = ik.solve_goal(i, placed)
        assert r.solutions and r.postures >= len(r.solutions)
        assert (r.attempts == 0) if analytic else (r.attempts >= 1)
        for k, q in enumerate(r.solutions):
            assert goal.contains(placed.tcp_pose(q))
            assert ik.accepts(i, placed, q) and ik.check(placed, q)[0] is Verdict.OK
            assert np.all(np.abs(q) <= np.pi + 1e-9)  # wrapped near 0 (the limits are ±2π)
            assert all(angular_distance(q, p) >= apart for p in r.solutions[:k])


def test_the_closed_form_finds_every_posture_the_numerical_search_finds(feasible):
    """At the same base, each posture of the flip search (SNOPT, inside the pose tolerance) lies within
    its tolerance's reach of a closed-form posture of the nominal pose (≤ 0.05 rad), and the closed
    form has at least as many."""
    solver, X_WB, _ = feasible
    numerical = GoalIK(solver.scene, IKOptions(analytic=False))
    placed = solver.scene.at(X_WB)
    for i in range(len(solver.goals)):
        closed, solves = solver.ik.postures(i, placed)
        assert solves == 0
        flips = numerical.postures(i, placed)[0]
        assert len(closed) >= len(flips) >= 1
        for q in flips:
            assert min(angular_distance(q, c) for c in closed) < 0.05


def test_the_postures_do_not_depend_on_what_was_solved_before(feasible):
    solver, X_WB, _ = feasible
    ik = solver.ik
    first = [ik.postures(i, solver.scene.at(X_WB))[0] for i in range(len(solver.goals))]
    ik.postures(0, solver.scene.at(RigidTransform(X_WB.translation() + [0.05, -0.03, 0.02])))  # some other history
    fresh = TaskSolver(solver.task).ik
    for i in range(len(solver.goals)):
        again, other = ik.postures(i, solver.scene.at(X_WB))[0], fresh.postures(i, fresh.scene.at(X_WB))[0]
        assert len(again) == len(other) == len(first[i])
        for a, b, c in zip(first[i], again, other):
            np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(a, c)


def test_the_posture_search_finds_what_a_long_random_search_finds(feasible):
    """Against 60 uniform random starts of the same pose program at the same base: no posture missed."""
    solver, X_WB, _ = feasible
    assert_no_posture_missed(solver, X_WB)


def assert_no_posture_missed(solver, X_WB) -> None:
    """Every posture that 60 uniform random starts of each goal's pose program find at X_WB, the
    solver's posture search finds too (also used for the URDF arms, tests/test_urdf_robot.py)."""
    ik = solver.ik
    lim = solver.scene.limits
    rng = np.random.default_rng(7)
    placed = solver.scene.at(X_WB)
    for i in range(len(solver.goals)):
        found, solves = ik.postures(i, placed)
        assert found and solves <= ik.options.starts + ik.options.flip_solves
        prog = ik._program(i, False)
        long: list[np.ndarray] = []
        for q0 in rng.uniform(*one_turn(lim.q_lower, lim.q_upper), (60, 6)):
            q = prog.solve(placed, q0)
            if q is not None and not any(angular_distance(q, p) < ik.options.distinct for p in long):
                long.append(q)
        missed = [q for q in long if not any(angular_distance(q, p) < ik.options.distinct for p in found)]
        assert not missed, f"goal {i}: {len(missed)} of {len(long)} postures missed"


def test_posture_flips_are_involutions_modulo_two_pi():
    """Each flip applied twice gives back the posture (modulo 2π): the flips generate the 8 postures."""
    q = np.array([0.3, -1.1, 0.7, 2.0, -0.4, 1.3])
    assert set(POSTURE_FLIPS) == {"spherical", "parallel"}
    for flips in POSTURE_FLIPS.values():
        assert len(flips) == 7
        for flip in flips:
            assert angular_distance(flip(flip(q)), q) < 1e-12
            assert angular_distance(flip(q), q) > 0.3


def test_the_bundled_arm_has_a_parallel_wrist_and_its_ik_uses_those_flips(feasible):
    solver = feasible[0]
    assert wrist_kind(solver.scene) == "parallel"
    q = np.array([0.3, -1.1, 0.7, 2.0, -0.4, 1.3])
    assert [f(q).tolist() for f in solver.ik.flips] == [f(q).tolist() for f in POSTURE_FLIPS["parallel"]]


def test_an_arm_whose_joints_turn_the_same_way_gets_its_own_elbow_flip():
    """The parallel elbow flip keeps the tool's pitch (J2 + s3 J3 + s4 J4 about J2's axis) whatever the
    axis senses, and mirrors J3."""
    from drake_bpo.pipeline.ik import posture_flips

    q = np.array([0.3, -1.1, 0.7, 2.0, -0.4, 1.3])
    for s3, s4 in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
        elbow = posture_flips(True, s3, s4)[1]
        assert elbow.__name__ == "elbow"
        p = elbow(q)
        assert p[2] == -q[2]
        assert p[1] + s3 * p[2] + s4 * p[3] == pytest.approx(q[1] + s3 * q[2] + s4 * q[3], abs=1e-12)


def test_the_clearance_verdict_is_the_sign_of_the_distance(feasible):
    """``check`` decides by the collision test where it can (the scene's screen) and measures only
    the rest: its verdict is CLEARANCE exactly when the smallest distance less the margin is
    negative, and the distance it reports for such a posture is that one."""
    solver, X_WB, solutions = feasible
    placed = solver.scene.at(X_WB)
    rng = np.random.default_rng(4)
    postures = np.array([q for sols in solutions for q in sols])
    qs = np.vstack([postures + rng.normal(0.0, s, postures.shape) for s in (0.05, 0.2, 0.6) for _ in range(4)])
    verdicts = {Verdict.OK: 0, Verdict.CLEARANCE: 0}
    for q in qs:
        why, d = solver.ik.check(placed, q)
        exact = placed.min_distance(q, influence=0.05, exact_below=0.0)
        assert (why is Verdict.CLEARANCE) == (exact < 0), (q, exact)
        if why is Verdict.CLEARANCE:
            assert d == exact
        verdicts[why] = verdicts.get(why, 0) + 1
    assert verdicts[Verdict.OK] > 0 and verdicts[Verdict.CLEARANCE] > 0, verdicts
