"""The distance bounds (drake_bpo.geometry.distance_bounds): each primitive bound is a lower bound of
an independent distance and close to it (python-fcl for box–box and capsule–capsule; for
segment–box the point–box distance minimised along the segment by scipy, since python-fcl's GJK
over-estimates capsule–box distances by up to 5e-4 m); the enclosing shapes hold
their shapes; on real scenes every configuration the certificate calls free is free by the collision
checker, and the bounds certify most free configurations (they are not vacuous)."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from scipy.optimize import minimize_scalar
from scipy.spatial.transform import Rotation

from drake_bpo.geometry import _distance_kernel as kernel
from drake_bpo.geometry.distance_bounds import _enclosing_box, _enclosing_capsule, free_certificate
from drake_bpo.geometry.scene import Scene, SceneOptions
from drake_bpo.model.generate import generate_task
from drake_bpo.model.task import load_task, task_from_dict
from tests.conftest import needs_bpo24
from tests.test_collision_screen import HARD_0, _configurations


def _fcl(geometry, R: np.ndarray, p: np.ndarray) -> fcl.CollisionObject:
    return fcl.CollisionObject(geometry, fcl.Transform(R, p))


def _fcl_distance(a: fcl.CollisionObject, b: fcl.CollisionObject) -> float:
    return fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult())


def _random_box(rng):
    R = Rotation.random(random_state=rng).as_matrix()
    return rng.uniform(-0.5, 0.5, 3), R, rng.uniform(0.02, 0.3, 3)


def _segment_box_distance(a, b, c, R, h) -> float:
    """The segment a→b's distance to the box: the convex point–box distance minimised along it."""
    def f(t):
        return float(np.linalg.norm(np.maximum(np.abs((a + (b - a) * t - c) @ R) - h, 0.0)))
    coarse = min(np.linspace(0.0, 1.0, 401), key=f)
    lo, hi = max(coarse - 1 / 400, 0.0), min(coarse + 1 / 400, 1.0)
    return min(f(0.0), f(1.0), minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}).fun)


def test_each_bound_is_below_the_distance_and_close_to_it():
    rng = np.random.default_rng(0)
    gaps = {"segment–segment": [], "segment–box": [], "box–box": []}
    for _ in range(400):
        c, R, h = _random_box(rng)
        box = _fcl(fcl.Box(*(2 * h)), R, c)
        R2 = Rotation.random(random_state=rng).as_matrix()
        p, length, r = rng.uniform(-0.8, 0.8, 3), rng.uniform(0.0, 0.6, 1)[0], rng.uniform(0.01, 0.1, 1)[0]
        a, b = p - R2[:, 2] * length / 2, p + R2[:, 2] * length / 2
        capsule = _fcl(fcl.Capsule(r, length), R2, p)
        d = _segment_box_distance(a, b, c, R, h) - r
        if d > 1e-4:  # apart: the bound is below the distance, within the search's tolerance
            lower = kernel._segment_box(a, b, c, R, h, np.inf, -np.inf)[0] - r
            assert d - 1e-5 <= lower <= d + 1e-12, (lower, d)
            for clear, touch in ((d / 2 + r, -np.inf), (np.inf, d + 2 * r)):  # the early returns
                early, upper = kernel._segment_box(a, b, c, R, h, clear, touch)
                assert early - r <= d + 1e-12 <= upper - r + 2e-12
            assert lower <= _fcl_distance(capsule, box) + 1e-7
            gaps["segment–box"].append(d - lower)
        c2, R3, h2 = _random_box(rng)
        d = _fcl_distance(_fcl(fcl.Box(*(2 * h2)), R3, c2), box)
        if d > 1e-4:
            lower = kernel._box_box_lower(c2, R3, h2, c, R, h)
            assert 0.0 <= lower <= d + 1e-7, (lower, d)
            gaps["box–box"].append(d - lower)
        p2, r2 = rng.uniform(-0.8, 0.8, 3), rng.uniform(0.01, 0.1, 1)[0]
        R4 = Rotation.random(random_state=rng).as_matrix()
        d = _fcl_distance(capsule, _fcl(fcl.Capsule(r2, 0.3), R4, p2))
        if d > 1e-4:  # capsule–capsule is exact
            lower = kernel._segment_segment(a, b, p2 - R4[:, 2] * 0.15, p2 + R4[:, 2] * 0.15) - r - r2
            assert lower == pytest.approx(d, abs=1e-6)
            gaps["segment–segment"].append(d - lower)
    assert all(len(g) > 100 for g in gaps.values()), {k: len(g) for k, g in gaps.items()}
    # box–box by separating axes is exact when a face separates them: the median gap is small
    assert np.median(gaps["box–box"]) < 0.02


def _contains(points: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> bool:
    e = b - a
    t = np.clip((points - a) @ e / max(e @ e, 1e-300), 0.0, 1.0)
    return bool(np.all(np.linalg.norm(points - (a + t[:, None] * e), axis=1) <= r + 1e-12))


def test_the_enclosing_shapes_hold_their_shapes():
    rng = np.random.default_rng(1)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    box = Box(0.1, 0.3, 0.2)
    assert _contains(corners * [0.05, 0.15, 0.1], *_enclosing_capsule(box))
    cylinder = Cylinder(0.05, 0.4)
    rim = np.array([[0.05 * np.cos(t), 0.05 * np.sin(t), z]
                    for t in np.linspace(0, 2 * np.pi, 50) for z in (-0.2, 0.2)])
    assert _contains(rim, *_enclosing_capsule(cylinder))
    cloud = rng.normal(0.0, [0.3, 0.1, 0.05], (200, 3))
    convex = Convex(np.asfortranarray(cloud.T), "cloud")
    assert _contains(cloud, *_enclosing_capsule(convex))
    c, h = _enclosing_box(convex)
    assert np.all(np.abs(cloud - c) <= h + 1e-12)
    assert np.allclose(_enclosing_box(Capsule(0.1, 0.4))[1], [0.1, 0.1, 0.3])
    assert np.allclose(_enclosing_box(Sphere(0.2))[1], [0.2] * 3)
    assert _enclosing_box(Ellipsoid(0.1, 0.2, 0.3)) is None and _enclosing_capsule(Ellipsoid(0.1, 0.2, 0.3)) is None


def _certified_are_free(scene: Scene, X_WB: RigidTransform, seed: int = 0, count: int = 800) -> tuple[int, int]:
    """Uniform configurations and the free ones jittered (near contact): every one the certificate
    calls free is free by the checker, every one it calls colliding collides by the checker.
    Returns (certified free, free by the checker)."""
    certificate, checker, placed = scene.screen.certificate, scene.checker, scene.at(X_WB)
    assert certificate is not None
    rng = np.random.default_rng(seed)
    qs = _configurations(scene, rng, count)
    free0 = np.array([checker.CheckConfigCollisionFree(placed.full_q(q)) for q in qs])
    near = np.repeat(qs[free0], 3, axis=0)
    qs = np.vstack([qs, near + rng.normal(0.0, 0.05, near.shape)])
    full = np.array([placed.full_q(q) for q in qs])
    verdicts = certificate.verdicts(full)
    certified = verdicts == 1
    free = np.array([checker.CheckConfigCollisionFree(q) for q in full])
    wrong = np.nonzero(certified & ~free)[0]
    assert len(wrong) == 0, qs[wrong[:3]]
    wrong = np.nonzero((verdicts == -1) & free)[0]
    assert len(wrong) == 0, qs[wrong[:3]]
    return int(certified.sum()), int(free.sum())


@pytest.mark.parametrize("kind, seed, margin", [("simple", 0, 0.012), ("hard", 1, 0.012), ("hard", 2, 0.0)])
def test_what_the_bounds_certify_is_free_on_generated_tasks(kind, seed, margin):
    task = task_from_dict(generate_task(kind, seed))
    scene = Scene(task, options=SceneOptions(margin=margin))
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    certified, free = _certified_are_free(scene, X_WB, seed)
    assert certified >= 0.5 * free, (certified, free)
    # and it certifies collisions too: a uniform configuration of a hard task often collides
    placed = scene.at(X_WB)
    qs = _configurations(scene, np.random.default_rng(seed), 300)
    colliding = scene.screen.certificate.verdicts(np.array([placed.full_q(q) for q in qs])) == -1
    assert kind == "simple" or colliding.sum() > 0


@needs_bpo24
def test_what_the_bounds_certify_is_free_on_a_bpo24_hard_task():
    task = load_task(HARD_0)
    scene = Scene(task, options=SceneOptions(margin=0.012))
    certified, free = _certified_are_free(scene, RigidTransform(np.mean(task.base.position_bounds(), axis=0)))
    assert certified >= 0.5 * free, (certified, free)


from tests.test_mesh_distance import pipe_task, setup  # noqa: E402,F401  (the pipe task and its fixture)


def test_what_the_bounds_certify_is_free_next_to_a_mesh_obstacle(setup):  # noqa: F811
    """The pipe's convex pieces are bounded by boxes around their hulls."""
    scene = Scene(pipe_task(setup), options=SceneOptions(margin=0.012), fixed_base=RigidTransform())
    certified, free = _certified_are_free(scene, RigidTransform(), count=300)
    assert certified > 0


def test_the_bounds_move_with_the_base_and_stand_aside_where_they_do_not_apply():
    task = task_from_dict(generate_task("hard", 3))
    scene = Scene(task, options=SceneOptions(margin=0.012))
    lo, hi = task.base.position_bounds()
    for k, p in enumerate((lo, hi, (lo + hi) / 2)):  # one certificate, re-placed at each base
        X_WB = RigidTransform(RotationMatrix(Rotation.from_euler("z", k).as_matrix()), p)
        _certified_are_free(scene, X_WB, seed=k, count=200)
    off = Scene(task, options=SceneOptions(margin=0.012, bounds=False))
    assert off.screen is not None and off.screen.certificate is None
    # an arm described by a part of its joints: other joints would move geometry the bounds cannot place
    assert free_certificate(scene.plant, scene.scene_graph, scene.checker, scene.robot.joints[:5],
                            scene.plant.GetBodyByName("base_rot"), scene.base_q_index, scene.arm_q_index[:5]) is None


def test_what_the_bounds_certify_is_free_for_ur10s_mesh_links():
    """UR10's links are meshes (their convex hulls in a capsule along the principal axis)."""
    from drake_bpo.model.urdf_robot import example_robots, load_robot

    robots = example_robots()
    if robots is None:
        pytest.skip("example-robot-data is not installed (the optional test dependency: pip install -e '.[robots]')")
    ur10 = load_robot(robots / "ur_description/urdf/ur10_robot.urdf")
    task = task_from_dict(generate_task("hard", 4))
    scene = Scene(task, ur10, SceneOptions(margin=0.012))
    X_WB = RigidTransform(np.mean(task.base.position_bounds(), axis=0))
    certified, free = _certified_are_free(scene, X_WB, count=400)
    assert certified >= 0.3 * free, (certified, free)
    # where the bounds settle too few configurations (UR10's hulls inside capsules, 0.2 m of padding:
    # every pair is "near" and no mesh is exact), the screen drops them after its trial
    import drake_bpo.geometry.collision_screen as cs

    loose = Scene(task, ur10, SceneOptions(margin=0.2))
    screen, placed = loose.screen, loose.at(RigidTransform(np.mean(task.base.position_bounds(), axis=0)))
    assert screen.certificate is not None
    for q in _configurations(loose, np.random.default_rng(2), cs.BOUNDS_TRIAL + 10):
        full = placed.full_q(q)
        assert screen.config_free(full) == bool(loose.checker.CheckConfigCollisionFree(full))
    assert screen.certificate is None
