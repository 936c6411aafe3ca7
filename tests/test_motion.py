"""The motion stage: the tour search is exact (against enumeration), the coarse edge screen never
changes a verdict, retract configurations are what they claim, and tours that needed repairs (vias,
KTO) pass the independent validator."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from pydrake.math import BsplineBasis, KnotVectorType, RigidTransform

from drake_bpo.model.generate import example_task_path
from drake_bpo.pipeline.motion import (STRATEGIES, Edge, EdgeBook, MotionOptions, MotionPlanner, Piece, StraightSearch, TourGraph,
                              ViaSearch, best_cycle, cyclic_orders, default_strategies, held_karp_order, retract,
                              motion_key, retracts, reverse_piece)
from drake_bpo.model.robot import robot_spec
from drake_bpo.pipeline.solver import TaskSolver, pose_rng
from drake_bpo.model.task import load_task
from drake_bpo.pipeline.timing import straight_line_time
from drake_bpo.pipeline.validate import validate
from tests.conftest import SIMPLE, first_pose, ik_feasible, needs_bpo24


@pytest.fixture(scope="module")
def example():
    task = load_task(example_task_path())
    return task, TaskSolver(task)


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
        full = bool(scene.checker.CheckEdgeCollisionFree(scene.at(X_WB).full_q(qa), scene.at(X_WB).full_q(qb)))
        assert scene.at(X_WB).edge_free(qa, qb) == full
        if not scene.at(X_WB).edge_free(qa, qb, coarse=True):
            assert not full  # the screen rejects only edges that do collide
        else:  # passed the screen: the full pass alone gives the full verdict
            assert scene.at(X_WB).edge_free(qa, qb, screened=True) == full
        verdicts.append(full)
    assert 0 < sum(verdicts) < len(verdicts)  # both kinds of edges were exercised


def test_an_edge_and_its_2pi_twin_are_checked_once_with_the_same_verdict(example):
    """Both ends of an edge turned by 2π in a joint: the same configurations modulo 2π, one check,
    and the verdict the scene gives the twin itself; an edge with one end turned is another edge."""
    task, solver = example
    scene = solver.scene
    rng = np.random.default_rng(4)
    X_WB, sols = feasible_ik(solver, rng)
    placed = scene.at(X_WB)
    turn = np.zeros(6)
    lim = scene.limits
    verdicts = set()
    for trial in range(12):
        qa = np.clip(sols[trial % len(sols)][0], -np.pi, np.pi)
        qb = rng.uniform(-np.pi, np.pi, 6)
        k = trial % 6
        qb[k] = np.copysign(qb[k], qa[k])  # both on one side of 0: the twin turns both toward the other
        turn[:] = 0.0
        turn[k] = 2 * np.pi if qa[k] < 0 else -2 * np.pi
        assert np.all(lim.q_lower <= np.minimum(qa, qb) + turn) and np.all(np.maximum(qa, qb) + turn <= lim.q_upper)
        assert motion_key(qa, qb) == motion_key(qa + turn, qb + turn)
        assert motion_key(qa, qb) != motion_key(qa, qb + turn)
        graph = TourGraph([[qa, qa + turn], [qb, qb + turn, qb + turn]], lim.v_max, lim.a_max, None)
        book = EdgeBook(placed, graph)
        first = book.check(0, 0, 1, 0).state
        assert book.check(0, 1, 1, 1).state is first and book.checks == 1
        assert first is (Edge.FREE if placed.edge_free(qa + turn, qb + turn) else Edge.COLLIDING)
        book.check(0, 0, 1, 2)  # one end turned: a line through other configurations, checked
        assert book.checks == 2
        verdicts.add(first)
    assert verdicts == {Edge.FREE, Edge.COLLIDING}  # both kinds were exercised


def test_a_retract_moves_the_tcp_by_the_offset_and_keeps_its_orientation(example):
    task, solver = example
    scene = solver.scene
    X_WB, sols = feasible_ik(solver, np.random.default_rng(1))
    q = sols[0][0]
    X_WT = scene.at(X_WB).tcp_pose(q)
    offset = -0.1 * X_WT.rotation().matrix()[:, 2]  # 10 cm back along the tool axis
    placed = scene.at(X_WB)
    r = retract(placed, q, offset)
    X_WR = placed.tcp_pose(r)
    assert np.linalg.norm(X_WR.translation() - (X_WT.translation() + offset)) < 2e-3
    assert (X_WT.rotation().inverse() @ X_WR.rotation()).ToAngleAxis().angle() < 0.01
    for c in retracts(placed, q, solver.options.motion.retract_distances):
        assert placed.collision_free(c)


def test_the_strategies_run_in_order_and_one_runs_alone(example):
    """The default strategies in their order; each strategy runs alone on a fresh planning state: the
    straight search gives a tour of free straight edges where one exists (and a planner holding only
    it gives the cascade's tour there), the via search alone a tour of free or repaired edges where
    the straight search finds none; the first two strategies give the cascade's tour it found there."""
    task, solver = example
    assert [s.name for s in solver.motion.strategies] == ["straight", "vias", "shifted", "kto", "rescue"]
    straight_only = MotionPlanner(solver.scene, solver.options.motion, strategies=(StraightSearch(),))

    X_WB, sols = feasible_ik(solver, np.random.default_rng(0))  # an all-straight tour exists here
    placed = solver.scene.at(X_WB)
    state = straight_only.start(placed, sols, pose_rng(X_WB))
    tour = StraightSearch().run(state)
    assert tour is not None
    assert all(state.book.record(*e).state is Edge.FREE for e in tour.edges())
    r, full = straight_only.plan(placed, sols, pose_rng(X_WB)), solver.motion.plan(placed, sols, pose_rng(X_WB))
    assert r.success and r.strategy == full.strategy == "straight" and r.repairs == {"straight": len(sols)}
    assert r.order == full.order == list(tour.order) and r.lower_bound == full.lower_bound == tour.cost

    X_WB, sols = feasible_ik(solver, np.random.default_rng(2))  # here the cascade needs a via
    placed = solver.scene.at(X_WB)
    assert StraightSearch().run(straight_only.start(placed, sols, pose_rng(X_WB))) is None
    assert straight_only.plan(placed, sols, pose_rng(X_WB)).reason == "no collision-free motion found"
    state = straight_only.start(placed, sols, pose_rng(X_WB))
    tour = ViaSearch(repairs=12).run(state)
    assert tour is not None
    states = [state.book.record(*e).state for e in tour.edges()]
    assert set(states) <= {Edge.FREE, Edge.VIA} and Edge.VIA in states
    full = solver.motion.plan(placed, sols, pose_rng(X_WB))
    assert full.strategy == "vias"
    two = MotionPlanner(solver.scene, solver.options.motion, strategies=solver.motion.strategies[:2])
    r = two.plan(placed, sols, pose_rng(X_WB))
    assert (r.strategy, r.order, r.lower_bound, r.repairs) == (full.strategy, full.order, full.lower_bound, full.repairs)


def test_the_default_strategies_follow_the_list_and_take_their_settings_from_the_options():
    options = MotionOptions(max_repairs=5, max_kto=2, rescue_repairs=0, shifted=False)
    strategies = default_strategies(options)
    assert [type(s) for s in strategies] == list(STRATEGIES)
    assert [s.name for s in strategies] == ["straight", "vias", "shifted", "kto", "rescue"]
    assert [vars(s) for s in strategies] == [{}, {"repairs": 5}, {"enabled": False}, {"repairs": 2}, {"repairs": 0}]


def _brute_cycle(mats):
    """The cheapest closed walk through the layers by enumeration (reference for best_cycle)."""
    best = (np.inf, None)
    for nodes in itertools.product(*(range(m.shape[0]) for m in mats)):
        n = len(nodes)
        c = sum(mats[k][nodes[k], nodes[(k + 1) % n]] for k in range(n))
        if c < best[0] - 1e-12:
            best = (c, list(nodes))
    return best


@pytest.mark.parametrize("sizes", [(3,), (2, 4), (3, 1, 4), (2, 3, 4, 2, 3)])
def test_best_cycle_is_the_cheapest_closed_walk(sizes):
    rng = np.random.default_rng(len(sizes))
    n = len(sizes)
    mats = [rng.uniform(0.1, 2.0, (sizes[k], sizes[(k + 1) % n])) for k in range(n)]
    if n > 1:
        mats[0][0, :] = np.inf  # a blocked edge must be avoided
    value, nodes = best_cycle(mats)
    ref_value, ref_nodes = _brute_cycle(mats)
    assert value == pytest.approx(ref_value, rel=1e-12)
    assert nodes == ref_nodes


def test_cyclic_orders_and_held_karp():
    assert [len(cyclic_orders(n)) for n in range(1, 8)] == [1, 1, 1, 3, 12, 60, 360]
    rng = np.random.default_rng(3)
    P = rng.uniform(-1, 1, (7, 2))
    D = np.linalg.norm(P[:, None] - P[None], axis=2)

    def length(o):
        return sum(D[o[k - 1], o[k]] for k in range(len(o)))

    best = min(cyclic_orders(7), key=length)
    assert length(held_karp_order(D)) == pytest.approx(length(best), rel=1e-12)


def test_the_tour_graph_finds_the_best_order_and_nodes_and_avoids_blocked_edges():
    """A free order over 5 goals with 2–3 nodes each, against enumeration of every order and node
    choice; then with the best tour's first edge blocked."""
    rng = np.random.default_rng(5)
    v, a = np.full(6, 2.0), np.full(6, 1.0)
    nodes = [[rng.uniform(-2, 2, 6) for _ in range(int(rng.integers(2, 4)))] for _ in range(5)]
    graph = TourGraph([list(x) for x in nodes], v, a, None)

    def brute(blocked=()):
        best = (np.inf, None)
        for order in cyclic_orders(5):
            for choice in itertools.product(*(range(len(nodes[g])) for g in order)):
                c = 0.0
                for k in range(5):
                    ga, gb, i, j = order[k - 1], order[k], choice[k - 1], choice[k]
                    key = (ga, i, gb, j) if ga < gb else (gb, j, ga, i)
                    c += np.inf if key in blocked else straight_line_time(nodes[ga][i], nodes[gb][j], v, a)
                if c < best[0] - 1e-12:
                    best = (c, (order, list(choice)))
        return best

    tour = graph.best_tour()
    value, _ = brute()
    assert tour.cost == pytest.approx(value, rel=1e-12)
    a0, i0, b0, j0 = tour.edges()[0]
    graph.set_cost(a0, i0, b0, j0, np.inf)
    blocked = {(a0, i0, b0, j0) if a0 < b0 else (b0, j0, a0, i0)}
    again = graph.best_tour()
    assert again.cost == pytest.approx(brute(blocked)[0], rel=1e-12)
    assert (a0, i0, b0, j0) not in again.edges() and (b0, j0, a0, i0) not in again.edges()


def test_the_tour_graph_keeps_its_answers_exact_while_costs_rise():
    """Edges raised one after another (on the best tour and off it, to a finite cost or blocked): each
    answer equals that of a graph built afresh with the same costs, order, nodes and cost alike (the
    graph solves an order again only when an edge of its best tour rose)."""
    rng = np.random.default_rng(6)
    v, a = np.full(6, 2.0), np.full(6, 1.0)
    nodes = [[rng.uniform(-2, 2, 6) for _ in range(int(rng.integers(2, 4)))] for _ in range(5)]
    graph = TourGraph([list(x) for x in nodes], v, a, None)
    raised: dict = {}
    for step in range(40):
        tour = graph.best_tour()
        fresh = TourGraph([list(x) for x in nodes], v, a, None)
        for key, value in raised.items():
            fresh.set_cost(*key, value)
        expect = fresh.best_tour()
        if expect is None:
            assert tour is None
            break
        assert (tour.cost, tour.order, tour.nodes) == (expect.cost, expect.order, expect.nodes)
        if step % 3 == 2:  # an edge off the best tour
            ga, gb = rng.choice(5, 2, replace=False)
            key = (int(ga), int(rng.integers(len(nodes[ga]))), int(gb), int(rng.integers(len(nodes[gb]))))
        else:
            key = tour.edges()[int(rng.integers(5))]
        old = float(graph.cost(key[0], key[2])[key[1], key[3]])
        value = np.inf if step % 2 else old + 0.5
        graph.set_cost(*key, value)
        raised[key] = value
    assert len(raised) > 20


def test_a_reversed_kto_piece_runs_the_same_path_backwards():
    from pydrake.trajectories import BsplineTrajectory

    basis = BsplineBasis(4, 6, KnotVectorType.kClampedUniform, 0.0, 1.0)
    ctrl = [np.array([[k], [k * k], [1.0 - k]], float) for k in range(6)]
    path = BsplineTrajectory(basis, ctrl)
    piece = Piece(ctrl[0].ravel(), ctrl[-1].ravel(), path, "kto")
    back = reverse_piece(piece)
    for s in np.linspace(0, 1, 7):
        np.testing.assert_allclose(back.path.value(s), path.value(1 - s), atol=1e-12)
    np.testing.assert_array_equal(back.q_start, piece.q_end)


@needs_bpo24
def test_tours_with_repaired_segments_pass_the_validator():
    """Task 20 of the tuning set is crowded: many IK-feasible base poses need vias. Every success
    that used one (with or without KTO smoothing) must pass the validator."""
    task = load_task(SIMPLE / "20.json")
    solver = TaskSolver(task)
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
def test_a_configuration_fcl_cannot_check_counts_as_colliding(first_wrist):
    """FCL's GJK raises on this nearly touching capsule pair (task 66, found by the via search with
    the first stand-in wrist); the scene treats the configuration as colliding instead of raising, and
    so does every query."""
    task = load_task(SIMPLE / "66.json")
    scene = TaskSolver(task, robot_spec(module_set=first_wrist)).scene
    X_WB = RigidTransform([0.35618327202592637, 0.2836567334147566, -0.18774255252576788])
    q = np.array([-0.003073268528345441, -2.7518763314243744, -3.1513655080870695, -4.063095897942297,
                  -1.0789345831173023, -1.1536015413973186])
    with pytest.raises(RuntimeError):  # the reproducer still reproduces
        scene.checker.CheckConfigCollisionFree(scene.at(X_WB).full_q(q))
    assert scene.at(X_WB).collision_free(q) is False
    assert scene.at(X_WB).min_distance(q) == -np.inf
    assert scene.at(X_WB).edge_free(q, q + 0.01) is False


#: A base of task 66 where the cascade finds no motion under the 12 mm planning margin: the 38th
#: uniform sample of ``studies/bench_solver.py`` (seed 2024), recovered by ``studies/motion_failures.py``
#: (with the first stand-in wrist, as the next one).
TASK66_NO_CASCADE = [0.0935168611754742, 0.3028184711227888, -0.5008551223107147]
#: A base of task 66 whose tour the cascade finds with via repairs (sample 15; cycle 11.50 s).
TASK66_VIAS = [0.44839635075083506, 0.5754667139304159, 0.3061023280313562]


@pytest.fixture(scope="module")
def task66_solvers(first_wrist):
    """(task, solver without the rescue, solver with the defaults) on task 66 of the tuning set, with
    the robot the reproducers were found with."""
    from dataclasses import replace

    from drake_bpo.pipeline.solver import SolverOptions

    task = load_task(SIMPLE / "66.json")
    spec = robot_spec(module_set=first_wrist)
    base = SolverOptions()
    without = TaskSolver(task, spec, options=replace(base, motion=replace(base.motion, rescue_repairs=0)))
    return task, without, TaskSolver(task, spec)


@needs_bpo24
def test_the_rescue_completes_a_tour_where_the_cascade_fails(task66_solvers):
    """The cascade's via searches repair edges of many posture combinations but complete none; the
    rescue finishes one tour, and it passes the validator at the 1 cm margin."""
    task, without, solver = task66_solvers
    X_WB = RigidTransform(TASK66_NO_CASCADE)
    before = without.evaluate(X_WB)
    assert before.stage == "motion" and before.reason == "no collision-free motion found"
    r = solver.evaluate(X_WB)
    assert r.success, (r.stage, r.reason)
    assert set(r.motion_methods) - {"straight"}
    report = validate(task, r.to_solution(solver), module_set=solver.spec.module_set)
    assert report.valid, report.reasons
    again = solver.evaluate(X_WB)  # deterministic
    assert again.cost == r.cost and np.array_equal(again.trajectory.q, r.trajectory.q)


@needs_bpo24
def test_the_rescue_leaves_tours_the_cascade_finds_unchanged(task66_solvers):
    _, without, solver = task66_solvers
    X_WB = RigidTransform(TASK66_VIAS)
    a, b = without.evaluate(X_WB), solver.evaluate(X_WB)
    assert a.success and b.success and a.motion_methods == b.motion_methods
    assert abs(a.cost - 11.50) < 1e-9 and a.cost == b.cost
    np.testing.assert_array_equal(a.trajectory.q, b.trajectory.q)


def _held_karp_reference(D: np.ndarray) -> tuple[int, ...]:
    """Held–Karp in plain Python, the loop order and strict comparisons of the compiled kernel."""
    n = len(D)
    full = 1 << (n - 1)
    best = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=int)
    for j in range(1, n):
        best[1 << (j - 1), j] = D[0, j]
    for S in range(1, full):
        for j in range(1, n):
            if not S & (1 << (j - 1)) or not np.isfinite(best[S, j]):
                continue
            for k in range(1, n):
                kb = 1 << (k - 1)
                if not S & kb and best[S, j] + D[j, k] < best[S | kb, k]:
                    best[S | kb, k], parent[S | kb, k] = best[S, j] + D[j, k], j
    S, j = full - 1, int(np.argmin(best[full - 1, 1:] + D[1:, 0])) + 1
    tour = []
    while j > 0:
        tour.append(j)
        S, j = S & ~(1 << (j - 1)), parent[S, j]
    return (0, *reversed(tour))


def test_held_karp_breaks_ties_as_the_plain_dynamic_programme():
    """The compiled kernel chooses the same tour, ties included (integer costs tie often; an
    infinite cost is a blocked goal pair)."""
    rng = np.random.default_rng(11)
    for n in (4, 6, 8, 10):
        for _ in range(6):
            D = rng.integers(1, 4, (n, n)).astype(float)
            D = np.minimum(D, D.T)
            D[rng.random((n, n)) < 0.1] = np.inf
            D = np.minimum(D, D.T)
            np.fill_diagonal(D, 0.0)
            assert held_karp_order(D) == _held_karp_reference(D)
