"""Distance bounds: configurations certified free (or colliding) in a compiled batch.

The collision screen (:mod:`drake_bpo.geometry.collision_screen`) decides a configuration in 10–25 µs,
nearly all of it SceneGraph's boolean query over every shape. Most configurations an evaluation
checks are far from colliding, and a cheaper, coarser test settles them: this module bounds every
checked pair's distance from below and certifies a configuration free when each bound exceeds the
pair's padding by :data:`TOLERANCE` (the checker says "colliding" only when a pair is closer than its
padding, so a certified configuration is one the checker calls free).

The bounds come from enclosing shapes, so they can only under-estimate a distance:

* every robot geometry but a box is replaced by a capsule that holds it (a sphere is a capsule of
  length 0, a capsule itself, a cylinder's capsule, a convex hull's along its principal axis); a box
  stays a box and keeps the capsule along its longest axis too; all placed by the product of
  exponentials of the arm's revolute joints (frame V, the virtual base's last body, at q = 0);
* every obstacle (a geometry on the world) by an oriented box that holds it (a box itself, the box of
  a sphere, cylinder or capsule, the box of a convex hull's vertices in its frame), moved into V once
  per base pose;
* capsule–capsule distances are exact (segment–segment); capsule–box distances are bounded from below
  by a golden-section search of the convex point–box distance along the segment, less its Lipschitz
  constant (the segment's length) times the final bracket; box–box by the larger of the separating
  axes' gaps and the first box's capsule against the second; a bounding-sphere test prunes far pairs.

Where both shapes of a pair are exact (a robot sphere or capsule, a box obstacle), the same search
bounds the distance from above too: a pair closer than its padding less :data:`COLLISION_TOLERANCE`
certifies the configuration colliding. A configuration certified neither way goes on to the screen's
queries. The verdict stays the checker's; only its cost changes.

:func:`free_certificate` builds the certificate of a scene, or returns None where it does not apply:
an arm joint that is not revolute, another joint than the base's and the arm's, geometry on a
virtual base body, a shape it cannot enclose (an ellipsoid, a half space). The kernel
(:mod:`drake_bpo.geometry._distance_kernel`) is compiled by numba on first use and cached on disk
(~7 s once per machine; :func:`warm_up` loads it before a run's budget starts).
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box, Capsule, Convex, Cylinder, Mesh, Role, Sphere
from pydrake.multibody.tree import RevoluteJoint

#: Slack [m] a lower bound must exceed the padding by to certify a pair free. Drake's distances are
#: exact or over-estimate (GJK converges from above; measured: up to 4e-6 m for capsule–box).
TOLERANCE = 1e-5
#: Slack [m] an exact pair's distance must stay below the padding by to certify it colliding: ten
#: times the largest over-estimate measured, with TOLERANCE's margin again.
COLLISION_TOLERANCE = 1e-4


def _enclosing_capsule(shape) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(a_G, b_G, r): a capsule (segment a→b in the geometry frame G [m], radius r) holding ``shape``."""
    z = np.array([0.0, 0.0, 1.0])
    if isinstance(shape, Sphere):
        return np.zeros(3), np.zeros(3), shape.radius()
    if isinstance(shape, (Capsule, Cylinder)):
        half = z * shape.length() / 2
        return -half, half, shape.radius()
    if isinstance(shape, Box):
        tip, r = _box_capsule(np.array([shape.width(), shape.depth(), shape.height()]) / 2)
        return -tip, tip, r
    if isinstance(shape, (Convex, Mesh)):  # proximity treats a Mesh as its convex hull
        hull = shape.GetConvexHull()
        V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        c = V.mean(axis=0)
        _, _, vt = np.linalg.svd(V - c, full_matrices=False)
        u = vt[0]
        s = (V - c) @ u
        perp = (V - c) - np.outer(s, u)
        r = float(np.sqrt((perp * perp).sum(axis=1)).max())  # the line's distance is convex: max at a vertex
        return c + s.min() * u, c + s.max() * u, r
    return None


def _enclosing_box(shape) -> tuple[np.ndarray, np.ndarray] | None:
    """(center_G, half extents) [m] of a box, aligned with the geometry frame G, holding ``shape``."""
    if isinstance(shape, Box):
        return np.zeros(3), np.array([shape.width(), shape.depth(), shape.height()]) / 2
    if isinstance(shape, Sphere):
        return np.zeros(3), np.full(3, shape.radius())
    if isinstance(shape, Cylinder):
        r = shape.radius()
        return np.zeros(3), np.array([r, r, shape.length() / 2])
    if isinstance(shape, Capsule):
        r = shape.radius()
        return np.zeros(3), np.array([r, r, shape.length() / 2 + r])
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        V = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        lo, hi = V.min(axis=0), V.max(axis=0)
        return (lo + hi) / 2, (hi - lo) / 2
    return None


def _box_capsule(h: np.ndarray) -> tuple[np.ndarray, float]:
    """(tip, r): the capsule from −tip to tip (in the box's frame), radius r [m], that holds a box of
    half extents h: along its longest axis."""
    k = int(np.argmax(h))
    return np.eye(3)[k] * h[k], float(np.linalg.norm(np.delete(h, k)))


class FreeCertificate:
    """The certificate of one scene (see the module doc). Made by :func:`free_certificate`.

    Frames: V is the virtual base's last body (the robot's base B is welded to it), where the arm's
    kinematics are written; obstacles are moved into V once per base pose.
    """

    def __init__(self, plant, base_body, base_q_index: np.ndarray, arm_q_index: np.ndarray,
                 axes: np.ndarray, points: np.ndarray, geometry: dict, pairs: tuple):
        self._plant, self._base_body = plant, base_body
        self._context = plant.CreateDefaultContext()
        self._base_q_index, self._arm_q_index = base_q_index, arm_q_index
        self._W, self._P = axes, points
        self._g = geometry
        self._pairs = pairs
        self._base_key: bytes | None = None
        self._fixed: tuple | None = None

    def _fixed_in_base(self, q_full: np.ndarray) -> tuple:
        """The obstacles' boxes in V for the base coordinates in q_full (computed once per base)."""
        key = q_full[self._base_q_index].tobytes()
        if key != self._base_key:
            q = np.zeros(self._plant.num_positions())
            q[self._base_q_index] = q_full[self._base_q_index]
            self._plant.SetPositions(self._context, q)
            X_VW = self._plant.EvalBodyPoseInWorld(self._context, self._base_body).inverse()
            R, p = X_VW.rotation().matrix(), X_VW.translation()
            g = self._g
            self._fixed = (np.ascontiguousarray(g["a0"] @ R.T + p), np.ascontiguousarray(g["b0"] @ R.T + p),
                           np.ascontiguousarray(np.einsum("ij,njk->nik", R, g["R0"])))
            self._base_key = key
        return self._fixed

    def verdicts(self, samples_full: np.ndarray, stop: bool = False) -> np.ndarray:
        """For configurations q_full (N, num_positions) of one base pose: an int8 (N,), 1 where every
        pair is certified farther apart than its padding (the checker says free), −1 where a pair of
        exact shapes is certified closer than its padding (the checker says colliding), 0 where the
        bounds cannot tell. ``stop``: leave the configurations after the first colliding one at 0."""
        samples_full = np.atleast_2d(np.asarray(samples_full, float))
        fixed_a, fixed_b, fixed_R = self._fixed_in_base(samples_full[0])
        Q = np.ascontiguousarray(samples_full[:, self._arm_q_index])
        out = np.zeros(len(Q), dtype=np.int8)
        g = self._g
        _kernel()(Q, self._W, self._P, g["link"], g["is_box"], g["exact"], g["a0"], g["b0"], g["rad"], g["R0"],
                  g["half"], fixed_a, fixed_b, fixed_R, self._pairs[0], self._pairs[1], self._pairs[2],
                  TOLERANCE, COLLISION_TOLERANCE, stop, out)
        return out


def free_certificate(plant, scene_graph, checker, joints: list, base_body, base_q_index: np.ndarray,
                     arm_q_index: np.ndarray) -> FreeCertificate | None:
    """The certificate of a scene whose plant holds the virtual base joints (positions
    ``base_q_index``, last body ``base_body``) and the arm's ``joints`` in chain order (positions
    ``arm_q_index``); None where it does not apply (see the module doc)."""
    if not all(isinstance(j, RevoluteJoint) for j in joints):
        return None
    if plant.num_positions() != len(base_q_index) + len(arm_q_index):
        return None  # another joint moves something: the arm's kinematics alone would not place it
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, np.zeros(plant.num_positions()))  # V on the world frame, the arm at 0
    axes, points = [], []
    for j in joints:
        X_WF = j.frame_on_parent().CalcPoseInWorld(context)
        axes.append(X_WF.rotation().matrix() @ np.asarray(j.revolute_axis()))
        points.append(X_WF.translation())
    moved = [set(plant.GetBodiesKinematicallyAffectedBy([j.index()])) for j in joints]
    carried = {base_body.index()}  # V and what is outboard of it: the robot
    for k in plant.GetJointIndices():
        if plant.get_joint(k).child_body().index() == base_body.index():
            carried |= set(plant.GetBodiesKinematicallyAffectedBy([k]))
    model = scene_graph.model_inspector()
    ids = list(model.GetAllGeometryIds(Role.kProximity))
    world = plant.world_body().index()
    columns = {k: [] for k in ("link", "is_box", "exact", "a0", "b0", "rad", "R0", "half")}

    def add(shape, link, is_box, a, b, r, R, h):
        """One geometry's row; exact where the enclosing shape is the shape itself (a box obstacle, a
        sphere or capsule of the robot: the kernel may then also certify a collision)."""
        exact = isinstance(shape, Box) if link < 0 else isinstance(shape, (Sphere, Capsule))
        for k, v in zip(columns, (link, is_box, exact, a, b, r, R, h)):
            columns[k].append(v)

    for g in ids:
        body = plant.GetBodyFromFrameId(model.GetFrameId(g))
        shape = model.GetShape(g)
        X_WG = plant.EvalBodyPoseInWorld(context, body) @ model.GetPoseInFrame(g)
        R_WG = X_WG.rotation().matrix()
        if body.index() == world:
            link = -1
        elif body.index() not in carried:
            return None  # geometry on a virtual base body: not rigid with V
        else:
            chain = [k for k in range(len(joints)) if body.index() in moved[k]]
            if chain != list(range(len(chain))):
                return None  # not moved by a prefix of the chain
            link = len(chain)
        if link < 0 or isinstance(shape, Box):
            enclosing = _enclosing_box(shape)
            if enclosing is None:
                return None
            c, h = enclosing
            center = X_WG @ c
            tip, r = _box_capsule(h)
            add(shape, link, True, center, center + R_WG @ tip, r, R_WG, h)
            continue
        enclosing = _enclosing_capsule(shape)
        if enclosing is None:
            return None
        a, b, r = enclosing
        add(shape, link, False, X_WG @ a, X_WG @ b, r, np.eye(3), np.zeros(3))
    geometry = {
        "link": np.asarray(columns["link"], dtype=np.int64),
        "is_box": np.asarray(columns["is_box"], dtype=np.bool_),
        "exact": np.asarray(columns["exact"], dtype=np.bool_),
        "a0": np.asarray(columns["a0"], float).reshape(-1, 3),
        "b0": np.asarray(columns["b0"], float).reshape(-1, 3),
        "rad": np.asarray(columns["rad"], float),
        "R0": np.asarray(columns["R0"], float).reshape(-1, 3, 3),
        "half": np.asarray(columns["half"], float).reshape(-1, 3),
    }
    link, is_box = geometry["link"], geometry["is_box"]
    pi, pj, pad = [], [], []
    for k, a in enumerate(ids):
        for ib in range(k + 1, len(ids)):
            b = ids[ib]
            if link[k] < 0 and link[ib] < 0:
                continue
            if model.CollisionFiltered(a, b):
                continue
            i, j = k, ib
            if is_box[i] and not is_box[j] or link[i] < 0:
                i, j = j, i  # a capsule before a box; a moving box before a fixed one
            pi.append(i)
            pj.append(j)
            pad.append(checker.GetPaddingBetween(plant.GetBodyFromFrameId(model.GetFrameId(ids[i])),
                                                 plant.GetBodyFromFrameId(model.GetFrameId(ids[j]))))
    pairs = (np.asarray(pi, dtype=np.int64), np.asarray(pj, dtype=np.int64), np.asarray(pad, float))
    return FreeCertificate(plant, base_body, np.asarray(base_q_index), np.asarray(arm_q_index),
                           np.asarray(axes, float).reshape(-1, 3), np.asarray(points, float).reshape(-1, 3),
                           geometry, pairs)


_KERNEL = None


def warm_up() -> None:
    """Compile the kernel, or load it from numba's cache (~7 s CPU the first time on a machine, ~0.3 s
    after), so that a CPU budget started afterwards does not pay for it."""
    Z3, I = np.zeros((1, 3)), np.zeros(1, dtype=np.int64)
    _kernel()(np.zeros((0, 1)), Z3, Z3, I, np.zeros(1, np.bool_), np.zeros(1, np.bool_), Z3, Z3, np.zeros(1),
              np.zeros((1, 3, 3)), Z3, Z3, Z3, np.zeros((1, 3, 3)), I, I, np.zeros(1), TOLERANCE,
              COLLISION_TOLERANCE, False, np.zeros(0, np.int8))


def _kernel():
    """The compiled batch test (numba, cached on disk), compiled on first use."""
    global _KERNEL
    if _KERNEL is None:
        from drake_bpo.geometry import _distance_kernel
        _KERNEL = _distance_kernel.certify_free
    return _KERNEL
