"""The collision screen (drake_bpo.geometry.collision_screen): its verdicts are the checker's, for
configurations and for edges, on real scenes (generated tasks, a mesh obstacle, a BPO24 hard task), and
the scene falls back to the checker where the screen cannot be exact."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Sphere
from pydrake.math import RigidTransform

import drake_bpo.geometry.collision_screen as cs
from drake_bpo.geometry.scene import Scene, SceneOptions
from drake_bpo.model.generate import generate_task
from drake_bpo.model.task import load_task, task_from_dict
from tests.conftest import BPO24, needs_bpo24

HARD_0 = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot" / "5g_5o" / "0.json"


def _configurations(scene: Scene, rng, count: int) -> np.ndarray:
    """Uniform arm configurations [rad] within the limits (and ±π)."""
    lim = scene.limits
    lo, hi = np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi)
    return rng.uniform(lo, hi, (count, scene.num_joints))


def _agree_on_configurations(scene: Scene, X_WB: RigidTransform, seed: int = 0, count: int = 600):
    """Uniform configurations and, three times over, the free ones jittered (near contact, where
    the outer and inner queries disagree and the checker decides): the screen's verdict is the
    checker's at each. Returns how many each query decided."""
    placed, screen, checker = scene.at(X_WB), scene.screen, scene.checker
    rng = np.random.default_rng(seed)
    qs = _configurations(scene, rng, count)
    near = np.array([q for q in qs if checker.CheckConfigCollisionFree(placed.full_q(q))])
    qs = np.vstack([qs, np.repeat(near, 3, axis=0) + rng.normal(0.0, 0.05, (3 * len(near), scene.num_joints))])
    before = dict(screen.queries)
    for q in qs:
        full = placed.full_q(q)
        assert screen.config_free(full) == bool(checker.CheckConfigCollisionFree(full)), q
    return {k: screen.queries[k] - before[k] for k in before}


def _agree_on_edges(scene: Scene, X_WB: RigidTransform, seed: int = 1, count: int = 150):
    placed, screen, checker = scene.at(X_WB), scene.screen, scene.checker
    rng = np.random.default_rng(seed)
    A = _configurations(scene, rng, count)
    B = A + rng.normal(0.0, 0.6, A.shape)
    verdicts = []
    for step in (0.05, 0.4):
        checker.set_edge_step_size(step)
        try:
            for a, b in zip(A, B):
                fa, fb = placed.full_q(a), placed.full_q(b)
                want = bool(checker.CheckEdgeCollisionFree(fa, fb))
                assert screen.edge_free(fa, fb, step) == want, (step, a, b)
                assert screen.edge_free(fa, fb, step, known_free=set()) == want
                verdicts.append(want)
        finally:
            checker.set_edge_step_size(scene.options.edge_step_size)
    return verdicts


#: The tests that every query decides some configurations, with and without the distance bounds
#: in front (with them, the bounds clear most of what the outer query would).
BRANCHES = {False: ("outer", "inner", "checker"), True: ("certified", "inner", "checker")}


@pytest.mark.parametrize("kind, seed, bounds", [("simple", 0, False), ("hard", 1, False), ("hard", 1, True)])
def test_the_screen_decides_as_the_checker_on_generated_tasks(kind, seed, bounds):
    task = task_from_dict(generate_task(kind, seed))
    scene = Scene(task, options=SceneOptions(margin=0.012, bounds=bounds))
    assert scene.screen is not None
    assert scene.screen.robot_growth == pytest.approx(0.006) and scene.screen.obstacle_growth == pytest.approx(0.006)
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    counts = _agree_on_configurations(scene, X_WB, seed)
    # every branch was taken: cleared by the outer query, rejected by the inner, decided by the checker
    assert all(counts[k] > 0 for k in BRANCHES[bounds]), counts
    verdicts = _agree_on_edges(scene, X_WB, seed)
    assert 0 < sum(verdicts) < len(verdicts)


@needs_bpo24
def test_the_screen_decides_as_the_checker_on_a_bpo24_hard_task():
    task = load_task(HARD_0)
    scene = Scene(task, options=SceneOptions(margin=0.012, bounds=False))
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    counts = _agree_on_configurations(scene, X_WB)
    assert all(counts[k] > 0 for k in BRANCHES[False]), counts
    _agree_on_edges(scene, X_WB)


def test_a_placed_scene_answers_the_same_with_and_without_the_screen_and_the_bounds():
    task = task_from_dict(generate_task("hard", 2))
    on, queries, off = (Scene(task, options=SceneOptions(margin=0.012, screen=s, bounds=b))
                        for s, b in ((True, True), (True, False), (False, False)))
    assert on.screen.certificate is not None and queries.screen.certificate is None and off.screen is None
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    placed = [scene.at(X_WB) for scene in (on, queries, off)]
    rng = np.random.default_rng(5)
    qs = _configurations(on, rng, 120)
    for q in qs:
        assert len({p.collision_free(q) for p in placed}) == 1
    for a, b in zip(qs[:60], qs[60:]):
        for coarse in (True, False):
            assert len({p.edge_free(a, b, coarse=coarse) for p in placed}) == 1


def test_a_grown_shape_holds_the_minkowski_sum():
    r = 0.01
    sphere, capsule = cs.grown_shape(Sphere(0.1), r), cs.grown_shape(Capsule(0.05, 0.3), r)
    assert sphere.radius() == pytest.approx(0.11) and (capsule.radius(), capsule.length()) == pytest.approx((0.06, 0.3))
    cyl = cs.grown_shape(Cylinder(0.05, 0.3), r)
    assert (cyl.radius(), cyl.length()) == pytest.approx((0.06, 0.32))
    box = cs.grown_shape(Box(0.1, 0.2, 0.3), r)
    assert (box.width(), box.depth(), box.height()) == pytest.approx((0.12, 0.22, 0.32))
    # a convex hull grows by a cube: the tetrahedron's vertices move out by r on every axis
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    hull = cs.grown_shape(Convex(np.asfortranarray(tet.T), "tet"), r).GetConvexHull()
    V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
    assert V.min(axis=0) == pytest.approx([-r] * 3) and V.max(axis=0) == pytest.approx([1 + r] * 3)
    assert cs.grown_shape(Ellipsoid(0.1, 0.2, 0.3), r) is None  # not grown: the scene would fall back
    assert cs.grown_shape(Box(0.1, 0.2, 0.3), 0.0).width() == 0.1


def test_the_scene_falls_back_to_the_checker_where_the_screen_cannot_be_exact(monkeypatch):
    task = task_from_dict(generate_task("simple", 3))
    monkeypatch.setattr(cs, "MAX_SCREEN_GEOMETRIES", 3)  # a scene "too large" for a second context
    scene = Scene(task, options=SceneOptions(margin=0.012))
    assert scene.screen is None
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    placed = scene.at(X_WB)
    q = np.zeros(scene.num_joints)
    assert placed.collision_free(q) == bool(scene.checker.CheckConfigCollisionFree(placed.full_q(q)))


def test_bisection_order_visits_every_sample_once_ends_first():
    for n in (1, 2, 3, 7, 64, 201):
        order = cs.bisection_order(n)
        assert order[:2] == (n, 0) and sorted(order) == list(range(n + 1))
    assert cs.bisection_order(8)[2] == 4


from tests.test_mesh_distance import pipe_task, setup  # noqa: E402,F401  (the pipe task and its fixture)


def test_the_screen_decides_as_the_checker_next_to_a_mesh_obstacle(setup):  # noqa: F811
    """A half pipe around the upper arm, 15 mm off, registered as convex pieces: the outer query grows
    each piece's hull by a cube."""
    scene = Scene(pipe_task(setup), options=SceneOptions(margin=0.012, bounds=False), fixed_base=RigidTransform())
    assert scene.screen is not None and scene.mesh_pieces
    counts = _agree_on_configurations(scene, RigidTransform(), count=300)
    assert all(counts[k] > 0 for k in BRANCHES[False]), counts
    _agree_on_edges(scene, RigidTransform(), count=80)
