"""Exact distances from the robot to the real triangles of the mesh obstacles.

The scene (``drake_bpo.geometry.scene``) stands each mesh obstacle in for its convex pieces
(``drake_bpo.geometry.meshes``): they cover the mesh's surface but stick out beyond it (on the CoBRA machines
by a median 3.6 cm, up to 21 cm), so the collision checker reports a robot near a machine closer than
it is, or colliding where it is clear. Drake cannot measure the mesh itself: a ``Mesh`` in the
proximity role is its convex hull in distance queries, which fills the machine's opening.
:class:`MeshDistance` measures it: every robot-piece pair is replaced by the distance from that robot
geometry to the mesh's own triangles (python-fcl, a BVH of the triangles), every other pair (robot
against a box, sphere or cylinder obstacle, robot against itself) is Drake's signed distance on the
scene's context, with the scene's collision filters (neighbouring modules are filtered).

Frames and units: W world, B the robot's base, G a robot collision geometry, S a mesh shape's frame
(its obstacle pose X_WS, triangles in S with the scale applied); distances in m, positive apart,
negative in penetration.

Penetration. fcl measures a triangle soup, which has no inside: for a shape that crosses a triangle
it reports 0, a denormal or -1 (by shape type), for a shape wholly inside a closed mesh the positive distance to
the nearest triangle. Here a shape crossing a triangle, or whose centre lies inside the mesh (its
generalized winding number is above 1/2, which holds for meshes with holes too), is in penetration:
its distance is the (negative) signed distance Drake reports to the convex pieces, at most -1e-6 m,
an estimate of the depth (the pieces hold the mesh), not the exact depth.

Pruning. The pieces cover the surface (to :data:`COVER_SLACK`), so the exact distance of a robot
geometry to a mesh is at least its distance to the mesh's pieces less that slack: only the robot
geometries within ``influence + COVER_SLACK`` of some piece are measured exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

from drake_bpo.geometry.meshes import load_mesh

if TYPE_CHECKING:
    from drake_bpo.geometry.scene import PlacedScene

# python-fcl and scipy.spatial are imported inside the functions that measure triangles: the module's plain
# records (PairDistance) and numpy helpers need neither

#: how far [m] the real surface may lie outside the convex pieces (measured on the CoBRA machines:
#: below 0.1 mm, studies/bench_meshes.py); pairs this much beyond the influence distance are measured
#: exactly too.
COVER_SLACK = 0.002

#: fcl distances [m] up to this are contact: for a crossing sphere it reports 0 or a denormal (9e-323)
TOUCH = 1e-9

#: the distance [m] reported for a penetration that Drake's pieces do not see as one
PENETRATION = -1e-6


@dataclass(frozen=True)
class PairDistance:
    """One pair's distance.

    Attributes:
        distance: signed distance [m] (negative: penetration).
        body: the robot body, ``<model instance>::<body>`` (e.g. ``robot_3_24::24_body``).
        other: the other side: an obstacle (``obstacle 'machine'``) or a robot body.
        kind: ``"mesh"`` (robot to a mesh obstacle's triangles), ``"env"`` (robot to another
            obstacle) or ``"self"`` (robot to robot).
        geometry: the robot side's GeometryId.
    """

    distance: float
    body: str
    other: str
    kind: str
    geometry: object = None

    def describe(self) -> str:
        """e.g. ``robot_3_24::24_body is 4.2 mm from obstacle 'machine'`` or ``... penetrates ...``."""
        if self.distance < 0:
            return f"{self.body} penetrates {self.other} ({1e3 * self.distance:.1f} mm)"
        return f"{self.body} is {1e3 * self.distance:.1f} mm from {self.other}"


def triangle_bvh(vertices: np.ndarray, faces: np.ndarray):
    """An fcl BVH model of triangles ((n, 3) vertices [m], (m, 3) 0-based indices)."""
    import fcl

    bvh = fcl.BVHModel()
    bvh.beginModel(len(vertices), len(faces))
    bvh.addSubModel(np.asarray(vertices, float), np.asarray(faces, np.int32))
    bvh.endModel()
    return bvh


def winding_numbers(triangles: np.ndarray, points: np.ndarray, chunk: int = 32) -> np.ndarray:
    """Generalized winding numbers of (k, 3) points about the (m, 3, 3) triangles, same frame: ~±1
    inside a closed mesh (the sign is the faces' orientation), ~0 outside, graded across holes."""
    points = np.atleast_2d(np.asarray(points, float))
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        a, b, c = (triangles[None, :, i, :] - points[s:s + chunk, None, :] for i in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=2) for x in (a, b, c))
        num = np.einsum("pij,pij->pi", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("pij,pij->pi", a, b) * lc + np.einsum("pij,pij->pi", b, c) * la
               + np.einsum("pij,pij->pi", c, a) * lb)
        out[s:s + chunk] = np.sum(2.0 * np.arctan2(num, den), axis=1) / (4.0 * math.pi)
    return out


class _Mesh:
    """One mesh shape's triangles: fcl BVH at X_WS, plus what the winding-number test needs."""

    def __init__(self, shape, label: str):
        import fcl

        vertices, faces = load_mesh(shape.mesh_file, tuple(shape.scale))
        self.label = label
        self.X_SW = shape.X_WS.inverse()
        R, p = shape.X_WS.rotation().matrix(), shape.X_WS.translation()
        self.obj = fcl.CollisionObject(triangle_bvh(vertices, faces), fcl.Transform(R, p))
        self.triangles = vertices[faces]  # (m, 3, 3) in S

    def winding(self, p_W: np.ndarray) -> float:
        """Generalized winding number of the point p_W [m, in W] about the mesh: ~1 (or -1 for faces
        oriented inwards) inside, ~0 outside."""
        return float(winding_numbers(self.triangles, self.X_SW @ np.asarray(p_W, float))[0])


def _fcl_geometry(shape):
    """The fcl geometry of a Drake shape (in its own frame G: same axes and sizes as Drake's) and a
    point inside it [m, in G]."""
    import fcl

    if isinstance(shape, Box):
        return fcl.Box(shape.width(), shape.depth(), shape.height()), np.zeros(3)
    if isinstance(shape, Sphere):
        return fcl.Sphere(shape.radius()), np.zeros(3)
    if isinstance(shape, Cylinder):
        return fcl.Cylinder(shape.radius(), shape.length()), np.zeros(3)
    if isinstance(shape, Capsule):
        return fcl.Capsule(shape.radius(), shape.length()), np.zeros(3)
    if isinstance(shape, Ellipsoid):
        return fcl.Ellipsoid(shape.a(), shape.b(), shape.c()), np.zeros(3)
    if isinstance(shape, (Convex, Mesh)):  # Drake's proximity role sees these as their convex hull
        from scipy.spatial import ConvexHull

        hull = shape.GetConvexHull()
        v = np.array([hull.vertex(i) for i in range(hull.num_vertices())], float)
        return triangle_bvh(v, ConvexHull(v).simplices), v.mean(axis=0)
    raise ValueError(f"mesh_distance: robot collision shape {type(shape).__name__} is not supported")


class MeshDistance:
    """Distances of the robot in ``scene`` to the obstacles and to itself, mesh obstacles measured on
    their real triangles (see the module doc).

    Queries take this scene placed at a base pose (:meth:`drake_bpo.geometry.scene.Scene.at`) and use (and set)
    the scene's own context. Built once per scene: reads each mesh file once
    (its BVH: ~10 ms for 13k triangles).

    Attributes:
        scene: the :class:`drake_bpo.geometry.scene.Scene`.
        has_meshes: whether the scene holds any convex piece of a mesh (else every query is Drake's).
    """

    def __init__(self, scene):
        self.scene = scene
        plant, inspector = scene.plant, scene.scene_graph.model_inspector()
        self._inspector = inspector
        self._piece_mesh = scene.mesh_pieces  # GeometryId of a piece -> (oi, si)
        self._meshes: dict[tuple[int, int], _Mesh] = {}
        for oi, si in scene.mesh_pieces.values():
            if (oi, si) not in self._meshes:
                obstacle = scene.task.obstacles[oi]
                self._meshes[(oi, si)] = _Mesh(obstacle.shapes[si], f"obstacle {obstacle.id!r}")
        self.has_meshes = bool(self._meshes)
        self._robot = {}  # GeometryId -> (fcl object, point inside [G], body label)
        import fcl

        for module in scene.robot.bodies_per_module:
            for body in module:
                label = f"{plant.GetModelInstanceName(body.model_instance())}::{body.name()}"
                for gid in plant.GetCollisionGeometriesForBody(body):
                    geometry, inside = _fcl_geometry(inspector.GetShape(gid))
                    self._robot[gid] = (fcl.CollisionObject(geometry, fcl.Transform()), inside, label)
        self._obstacle_label = {}
        for gid in inspector.GetAllGeometryIds():
            name = inspector.GetName(gid)
            if gid not in self._robot and name.startswith("obstacle_"):
                oi = int(name.split("_")[1])
                self._obstacle_label[gid] = f"obstacle {scene.task.obstacles[oi].id!r}"

    # ---- queries -----------------------------------------------------------------------------------
    def pairs(self, placed: PlacedScene, q: np.ndarray, influence: float,
              robot: set | None = None) -> list[PairDistance]:
        """Every unfiltered pair closer than ``influence`` [m] with the base where ``placed`` (this
        scene at a base pose, :meth:`drake_bpo.geometry.scene.Scene.at`) has it and the arm at q [rad]: one per
        robot geometry and mesh (exact), one per other pair (Drake).
        ``robot``: only the pairs with one of these robot GeometryIds on the robot side.

        Raises:
            RuntimeError: Drake's distance query failed (FCL's GJK on a nearly touching pair)."""
        import fcl

        scene = self.scene
        placed.set_configuration(q)
        query = scene.scene_graph.get_query_output_port().Eval(
            scene.scene_graph.GetMyContextFromRoot(scene.context))
        out: list[PairDistance] = []
        near: dict[tuple, float] = {}  # (robot gid, mesh key) -> smallest distance to its pieces
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(influence + COVER_SLACK):
            a, b, d = pair.id_A, pair.id_B, float(pair.distance)
            if a not in self._robot or (robot is not None and a not in robot):
                a, b = b, a
            if a not in self._robot or (robot is not None and a not in robot):
                continue  # obstacle-obstacle (never unfiltered; for safety), or not asked for
            if b in self._piece_mesh:
                key = (a, self._piece_mesh[b])
                near[key] = min(near.get(key, math.inf), d)
            elif d < influence:
                if b in self._robot:
                    out.append(PairDistance(d, self._robot[a][2], self._robot[b][2], "self", a))
                else:
                    out.append(PairDistance(d, self._robot[a][2], self._obstacle_label.get(b, "an obstacle"), "env", a))
        request = fcl.DistanceRequest()
        for (gid, mkey), d_pieces in near.items():
            obj, inside_G, label = self._robot[gid]
            mesh = self._meshes[mkey]
            X_WG = query.GetPoseInWorld(gid)
            obj.setTransform(fcl.Transform(X_WG.rotation().matrix(), X_WG.translation()))
            d = float(fcl.distance(obj, mesh.obj, request, fcl.DistanceResult()))
            if d <= TOUCH or (d_pieces <= 0.0 and abs(mesh.winding(X_WG @ inside_G)) > 0.5):
                d = min(PENETRATION, d_pieces)
            if d < influence:
                out.append(PairDistance(d, label, mesh.label, "mesh", gid))
        return out

    def closest(self, placed: PlacedScene, q: np.ndarray, influence: float = 0.1) -> PairDistance | None:
        """The closest pair within ``influence`` [m], or None."""
        found = self.pairs(placed, q, influence)
        return min(found, key=lambda p: p.distance) if found else None

    def clearance(self, placed: PlacedScene, q: np.ndarray, influence: float = 0.1) -> float:
        """The smallest signed distance [m] of the robot to the obstacles and to itself, capped at
        ``influence``; -inf when Drake's query fails."""
        try:
            best = self.closest(placed, q, influence)
        except RuntimeError:
            return -math.inf
        return influence if best is None else best.distance

    def too_close(self, placed: PlacedScene, q: np.ndarray, margin: float = 0.0,
                  self_margin: float | None = None) -> PairDistance | None:
        """The closest pair that breaks the margin: robot-obstacle pairs nearer than ``margin`` [m],
        robot-robot pairs nearer than ``self_margin`` [m] (default ``margin``); None when none does.
        Raises RuntimeError like :meth:`pairs`."""
        self_margin = margin if self_margin is None else self_margin
        bad = [p for p in self.pairs(placed, q, max(margin, self_margin) + 1e-9)
               if p.distance < (self_margin if p.kind == "self" else margin)]
        return min(bad, key=lambda p: p.distance) if bad else None

    def free(self, placed: PlacedScene, q: np.ndarray, margin: float = 0.0,
             self_margin: float | None = None) -> bool:
        """True when no pair breaks the margins (see :meth:`too_close`); a failed query is not free."""
        try:
            return self.too_close(placed, q, margin, self_margin) is None
        except RuntimeError:
            return False

    def edge_too_close(self, placed: PlacedScene, q_a: np.ndarray, q_b: np.ndarray, step: float,
                       margin: float = 0.0, self_margin: float | None = None) -> tuple[float, PairDistance | None] | None:
        """The first configuration on the straight joint-space segment q_a → q_b (every ``step`` rad
        of |q_b - q_a|, ends included) that breaks the margins: (s in [0, 1] along the segment, the
        pair; None when Drake's query failed there), or None when none does.

        The scene's collision checker screens the steps: a step it passes counts as free, so the
        margins must not exceed its padding (``SceneOptions.margin``)."""
        q_a, q_b = np.asarray(q_a, float), np.asarray(q_b, float)
        n = max(1, int(math.ceil(float(np.linalg.norm(q_b - q_a)) / step)))
        s_all = np.linspace(0.0, 1.0, n + 1)
        qs = [q_a + s * (q_b - q_a) for s in s_all]
        scene = self.scene
        try:
            screened = scene.checker.CheckConfigsCollisionFree([placed.full_q(q) for q in qs])
        except RuntimeError:
            screened = [placed.collision_free(q, exact=False) for q in qs]
        for s, q, ok in zip(s_all, qs, screened):
            if ok:
                continue
            try:
                bad = self.too_close(placed, q, margin, self_margin)
            except RuntimeError:
                return float(s), None
            if bad is not None:
                return float(s), bad
        return None
