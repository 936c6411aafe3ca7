"""The collision screen: the checker's padded verdict, bounded by two boolean queries.

The collision checker (``SceneGraphCollisionChecker``) decides a configuration by signed distances:
colliding when some non-filtered pair is closer than its padding (the scene's ``margin``). A signed
distance costs a GJK (and, between penetrating shapes, an EPA) per pair near each other: measured on
the BPO24 hard tasks, 35–65 µs per free configuration and 110–180 µs per colliding one. A boolean
query (``QueryObject.HasCollisions``) costs 10–20 µs. The screen asks two of them first:

* **inner** — the scene's own geometry: a penetration there is a distance below 0 ≤ padding, so the
  checker says "colliding" for certain;
* **outer** — every geometry grown by half the self padding (the robot's) or by the rest of the
  environment padding (the obstacles'), each to a shape that holds the exact Minkowski sum (a sphere,
  capsule or cylinder one radius larger, a box or convex hull grown by a cube): no collision there
  means every pair is farther apart than its padding, so the checker says "free" for certain.

Only a configuration between the two (closer than the padding, not touching) goes to the checker.
Before both, where the scene allows it, a compiled batch of distance lower bounds
(:mod:`drake_bpo.geometry.distance_bounds`, ~2.5 µs a configuration) certifies most configurations
free, and many colliding ones colliding: only those it cannot certify reach the boolean queries.
The verdict is the checker's, configuration by configuration; the screen only skips signed distances
whose outcome is already known. It is used when it can be exact: every proximity shape can be grown,
the checker's collision filters equal SceneGraph's, and the scene holds at most
:data:`MAX_SCREEN_GEOMETRIES` geometries (its second context copies SceneGraph's filter state, O(N²));
otherwise :func:`collision_screen` returns None and the checker decides alone.

Edges are checked at the checker's own samples (``CollisionChecker.CheckEdgeCollisionFree``: the end,
then the start and ``n − 1`` evenly spaced configurations between, ``n = ceil(distance / step)``), in
bisection order (a collision inside an edge is found in a few queries), so an edge's verdict is the
checker's too.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from pydrake.geometry import (Box, Capsule, CollisionFilterDeclaration, Convex, Cylinder, GeometrySet, Mesh, Role,
                              Sphere)
from pydrake.planning import SceneGraphCollisionChecker

from drake_bpo.geometry.distance_bounds import FreeCertificate

#: Scenes with more proximity geometries than this are decided by the checker alone.
MAX_SCREEN_GEOMETRIES = 400
#: The distance bounds are dropped for the rest of a scene's life when, of the first
#: BOUNDS_TRIAL configurations they were asked, they settled fewer than BOUNDS_MIN_SHARE: shapes
#: whose enclosures are too loose (UR10's meshes, neighbouring links' capsules overlapping at every
#: configuration) would only add their cost. A count, not a clock: the verdicts are the same either way.
BOUNDS_TRIAL = 1000
BOUNDS_MIN_SHARE = 0.25

_CUBE = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)


def grown_shape(shape, r: float):
    """A shape holding ``shape`` ⊕ ball(r) [m] (r ≥ 0), in the same geometry frame, or None for a
    shape the screen cannot grow (an ellipsoid, a half space)."""
    if r == 0.0:
        return shape
    if isinstance(shape, Sphere):
        return Sphere(shape.radius() + r)
    if isinstance(shape, Capsule):
        return Capsule(shape.radius() + r, shape.length())
    if isinstance(shape, Cylinder):
        return Cylinder(shape.radius() + r, shape.length() + 2 * r)
    if isinstance(shape, Box):
        return Box(shape.width() + 2 * r, shape.depth() + 2 * r, shape.height() + 2 * r)
    if isinstance(shape, (Convex, Mesh)):  # proximity treats a Mesh as its convex hull too
        hull = shape.GetConvexHull()
        V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        points = (V[:, None, :] + r * _CUBE[None, :, :]).reshape(-1, 3)
        return Convex(np.asfortranarray(points.T), "collision_screen_hull")
    return None


@lru_cache(maxsize=256)
def bisection_order(n: int) -> tuple[int, ...]:
    """The sample indices 0..n of an edge with n steps, coarse to fine: the end (n) and start (0)
    first, then the midpoints of ever smaller intervals."""
    order, seen = [n, 0], {0, n}
    intervals = [(0, n)]
    while intervals:
        nxt = []
        for lo, hi in intervals:
            if hi - lo < 2:
                continue
            mid = (lo + hi) // 2
            if mid not in seen:
                seen.add(mid)
                order.append(mid)
            nxt += [(lo, mid), (mid, hi)]
        intervals = nxt
    return tuple(order)


class CollisionScreen:
    """The screen of one scene (see the module doc): two diagram contexts of the scene's diagram,
    the inner with its geometry, the outer with the grown geometry. Made by :func:`collision_screen`.

    Attributes:
        checker: the scene's collision checker, which decides what the screen cannot.
        robot_growth, obstacle_growth: how much [m] the outer context grows robot and world geometry.
        certificate: the distance bounds tried before both queries, or None (also once dropped: see
            :data:`BOUNDS_TRIAL`).
        queries: counts of configurations decided by each test ("certified", "outer", "inner", "checker").
    """

    def __init__(self, diagram, plant, scene_graph, checker: SceneGraphCollisionChecker,
                 robot_growth: float, obstacle_growth: float, grown: dict,
                 certificate: FreeCertificate | None = None):
        self.checker, self.plant, self.certificate = checker, plant, certificate
        self._bounds_asked = self._bounds_settled = 0
        self.robot_growth, self.obstacle_growth = robot_growth, obstacle_growth
        self._port = scene_graph.get_query_output_port()
        self._inner = diagram.CreateDefaultContext()
        self._outer = diagram.CreateDefaultContext()
        self._sg_inner = scene_graph.GetMyContextFromRoot(self._inner)
        self._sg_outer = scene_graph.GetMyMutableContextFromRoot(self._outer)
        self._p_inner = plant.GetMyMutableContextFromRoot(self._inner)
        self._p_outer = plant.GetMyMutableContextFromRoot(self._outer)
        source = plant.get_source_id()
        for gid, shape in grown.items():
            scene_graph.ChangeShape(self._sg_outer, source, gid, shape)
        self.queries = {"certified": 0, "outer": 0, "inner": 0, "checker": 0}

    def _restore_filters(self, scene_graph, ids: list, world_ids: list) -> bool:
        """A changed shape loses its collision filters in the context: declare the model's again;
        True when the outer context then filters exactly the model's pairs."""
        model = scene_graph.model_inspector()
        manager = scene_graph.collision_filter_manager(self._sg_outer)
        if len(world_ids) > 1:
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(world_ids)))
        outer = self._port.Eval(self._sg_outer).inspector()
        world = set(world_ids)
        for k, a in enumerate(ids):
            for b in ids[k + 1:]:
                if a in world and b in world:
                    continue
                if model.CollisionFiltered(a, b) and not outer.CollisionFiltered(a, b):
                    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(GeometrySet(a), GeometrySet(b)))
        outer = self._port.Eval(self._sg_outer).inspector()
        return all(model.CollisionFiltered(a, b) == outer.CollisionFiltered(a, b)
                   for k, a in enumerate(ids) for b in ids[k + 1:] if not (a in world and b in world))

    def config_free(self, q_full: np.ndarray) -> bool:
        """The checker's ``CheckConfigCollisionFree(q_full)``, screened. Raises RuntimeError where the
        checker would (a query FCL cannot answer)."""
        if self.certificate is not None:
            verdict = self.certificate.verdicts(q_full)[0]
            self._review_bounds(1, int(verdict != 0))
            if verdict != 0:
                self.queries["certified"] += 1
                return bool(verdict > 0)
        return self._queried(q_full)

    def _review_bounds(self, asked: int, settled: int) -> None:
        """Count what the bounds settled; drop them after their trial if they settled too few."""
        before = self._bounds_asked
        self._bounds_asked += asked
        self._bounds_settled += settled
        trial_ends = before < BOUNDS_TRIAL <= self._bounds_asked
        if trial_ends and self._bounds_settled < BOUNDS_MIN_SHARE * self._bounds_asked:
            self.certificate = None

    def _queried(self, q_full: np.ndarray) -> bool:
        """:meth:`config_free` by the outer query, then the inner one and the checker."""
        try:
            self.plant.SetPositions(self._p_outer, q_full)
            if not self._port.Eval(self._sg_outer).HasCollisions():
                self.queries["outer"] += 1
                return True
        except RuntimeError:
            pass
        return self._after_outer(q_full)

    def _after_outer(self, q_full: np.ndarray) -> bool:
        """:meth:`config_free` of a configuration the outer query did not clear."""
        try:
            self.plant.SetPositions(self._p_inner, q_full)
            if self._port.Eval(self._sg_inner).HasCollisions():
                self.queries["inner"] += 1
                return False
        except RuntimeError:
            pass  # a boolean query FCL cannot answer: the checker decides (and may raise too)
        self.queries["checker"] += 1
        return bool(self.checker.CheckConfigCollisionFree(q_full))

    def edge_free(self, a_full: np.ndarray, b_full: np.ndarray, step: float,
                  known_free: "set[bytes] | None" = None) -> bool:
        """The checker's ``CheckEdgeCollisionFree(a_full, b_full)`` at edge step ``step`` [rad]:
        its samples, screened, in :func:`bisection_order`. ``known_free`` holds the ``tobytes()`` of
        configurations already found free (the edge's ends are skipped when in it; ends found free
        are added)."""
        distance = self.checker.ComputeConfigurationDistance(a_full, b_full)
        n = int(max(1.0, math.ceil(distance / step)))
        ends = [b_full, a_full]
        if known_free is not None:
            ends = [q for q in ends if q.tobytes() not in known_free]
        if n >= 2:
            k = np.asarray(bisection_order(n)[2:], float)
            samples = a_full[None, :] + (k / n)[:, None] * (b_full - a_full)[None, :]
        else:
            samples = np.zeros((0, len(a_full)))
        certified = np.zeros(len(ends) + len(samples), dtype=np.int8)
        if self.certificate is not None and len(certified):  # one batch: the ends and every sample between
            certified = self.certificate.verdicts(np.vstack([*ends, samples]) if ends else samples, stop=True)
            colliding = np.flatnonzero(certified < 0)
            if len(colliding):  # a sample collides for certain: so does the edge
                self._review_bounds(int(colliding[0]) + 1, int(np.count_nonzero(certified)))
                self.queries["certified"] += 1
                return False
            self._review_bounds(len(certified), int(certified.sum()))
            self.queries["certified"] += int(certified.sum())
        for q, free in zip(ends, certified):
            if not free and not self._queried(q):
                return False
            if known_free is not None:
                known_free.add(q.tobytes())
        set_outer, outer, port = self.plant.SetPositions, self._p_outer, self._port
        sg_outer, outer_free = self._sg_outer, 0
        try:
            for q, free in zip(samples, certified[len(ends):]):
                if free:
                    continue
                try:  # the outer query inline: it decides most of what the certificate leaves
                    set_outer(outer, q)
                    if not port.Eval(sg_outer).HasCollisions():
                        outer_free += 1
                        continue
                except RuntimeError:
                    pass
                if not self._after_outer(q):
                    return False
        finally:
            self.queries["outer"] += outer_free
        return True


def collision_screen(diagram, plant, scene_graph, checker: SceneGraphCollisionChecker,
                     certificate: FreeCertificate | None = None) -> CollisionScreen | None:
    """The scene's collision screen, or None where it could not reproduce the checker's verdicts
    exactly (see the module doc); ``certificate`` (the scene's distance bounds) goes before its queries."""
    model = scene_graph.model_inspector()
    ids = list(model.GetAllGeometryIds(Role.kProximity))
    if len(ids) > MAX_SCREEN_GEOMETRIES:
        return None
    world = model.world_frame_id()
    body = {g: plant.GetBodyFromFrameId(model.GetFrameId(g)) for g in ids}
    world_ids = [g for g in ids if model.GetFrameId(g) == world]
    on_world = set(world_ids)
    self_padding = env_padding = 0.0
    for k, a in enumerate(ids):
        for b in ids[k + 1:]:
            if a in on_world and b in on_world:
                continue
            ba, bb = body[a], body[b]
            if checker.IsCollisionFilteredBetween(ba, bb) != model.CollisionFiltered(a, b):
                return None  # the checker filters another set of pairs than SceneGraph
            pad = checker.GetPaddingBetween(ba, bb)
            if a in on_world or b in on_world:
                env_padding = max(env_padding, pad)
            else:
                self_padding = max(self_padding, pad)
    if min(self_padding, env_padding) < 0:
        return None
    robot_growth = self_padding / 2
    obstacle_growth = max(env_padding - robot_growth, 0.0)
    grown = {}
    for g in ids:
        r = obstacle_growth if g in on_world else robot_growth
        shape = grown_shape(model.GetShape(g), r)
        if shape is None:
            return None
        if r > 0:
            grown[g] = shape
    screen = CollisionScreen(diagram, plant, scene_graph, checker, robot_growth, obstacle_growth, grown, certificate)
    if not screen._restore_filters(scene_graph, ids, world_ids):
        return None
    return screen
