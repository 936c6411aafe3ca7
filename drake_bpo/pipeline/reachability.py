"""Which goals no base pose can reach: the geometry rigid to the TCP, placed at each goal pose.

Some of the robot's collision geometry keeps its pose in the TCP frame T whatever the joints do: the
shapes on the bodies beyond the last joint (the gripper), and, on the bodies before it, every shape that
each joint in between leaves in place, i.e. a sphere centred on all of their axes, or a capsule or
cylinder along all of them. :func:`tcp_rigid_geometries` finds that geometry from the kinematics (the
joints' axes and which bodies each joint moves), not from names. With the TCP at a goal pose X_WG, that
geometry sits at one place in the world for every base and every configuration; if it is closer to an
obstacle than the planner's clearance at every TCP pose within the goal's tolerance, no base can reach
the goal, and a search for one spends its whole budget in vain.

:func:`precheck` measures, per goal, the clearance of that geometry at the goal pose and the best it
finds within the tolerance (a random sample of poses within it, then a local search from the best few).
The best is a lower estimate of the true best, so a goal is only reported unreachable when the estimate
misses the needed clearance by more than :data:`FLAG_SLACK`. The solver's reach stage uses the verdict
(``TaskSolver.cheap_reject``), ``solve`` and ``bench`` stop before their budgets, and ``drake-bpo
inspect --reach`` prints it per goal.

Placing the geometry needs no separate scene: the scene's base is free (virtual joints), so the robot
is put at the reference configuration q = 0 with its base wherever that puts the TCP at the pose; only
the pairs of TCP-rigid geometry with obstacles are read (mesh obstacles on their triangles,
:class:`drake_bpo.geometry.mesh_distance.MeshDistance`).

Units: m, rad. Frames: W world, B base, T TCP, G goal.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform, RotationMatrix

from drake_bpo.geometry.mesh_distance import PairDistance

# scipy.optimize (~0.4 s to import) is imported inside _best_within, the one function that needs it

#: distances beyond this [m] are not measured (reported as this much)
INFLUENCE = 0.1

#: a goal is unreachable only when its best clearance misses the needed one by more than this [m]:
#: the search within the tolerance may miss its true best by a little
FLAG_SLACK = 5e-4

#: a point this close [m] to an axis lies on it; an axis this close [rad] in direction is parallel
ON_AXIS = 1e-6


@dataclass(frozen=True)
class RigidGeometry:
    """A robot collision geometry whose pose in the TCP frame no joint changes.

    Attributes:
        geometry: its GeometryId in the scene.
        label: what to call it in a message, e.g. ``J5 module (sphere)`` or ``gripper GEP2010IL (box)``.
        X_TG: its pose in the TCP frame T [m].
    """

    geometry: object
    label: str
    X_TG: RigidTransform


@dataclass(frozen=True)
class GoalClearance:
    """The TCP-rigid geometry's clearance at one goal.

    Attributes:
        goal: the goal's ID.
        at_goal: smallest signed distance [m] of the TCP-rigid geometry to the obstacles with the TCP at
            the nominal goal pose (negative: penetration), capped at :data:`INFLUENCE`.
        best: the largest such clearance found at TCP poses within the goal's tolerance [m].
        body, obstacle: the closest pair at the goal pose ('' when nothing is within the influence).
        needed: the clearance the planner demands [m].
        note: why the goal was not checked ('' when it was), e.g. a tolerance that leaves the
            position free.
    """

    goal: str
    at_goal: float
    best: float
    body: str
    obstacle: str
    needed: float
    note: str = ""

    @property
    def reachable(self) -> bool:
        """False when no base can reach the goal (see the module doc for the slack)."""
        return bool(self.note) or self.best >= self.needed - FLAG_SLACK

    def sentence(self) -> str:
        """e.g. ``goal Goal 2 cannot be reached from any base: the J5 module (sphere) intersects obstacle
        'Obstacle 5' by 6.5 mm at the goal pose (4.1 mm at best within the tolerance); 12 mm clearance
        needed``."""
        if self.note:
            return f"goal {self.goal}: not checked ({self.note})"
        where = _relation(self.body, self.at_goal, self.obstacle) if self.body else "nothing within 0.1 m"
        best = f"{_mm(self.best)} at best within the tolerance"
        if self.reachable:
            return f"goal {self.goal}: {where} at the goal pose ({best}); {_mm(self.needed)} needed"
        return (f"goal {self.goal} cannot be reached from any base: {where} at the goal pose ({best}); "
                f"{_mm(self.needed)} clearance needed")


def _mm(d: float) -> str:
    return f"{1e3 * d:.1f} mm" if d < 0 or d < INFLUENCE else f">= {1e3 * INFLUENCE:.0f} mm"


def _relation(body: str, d: float, obstacle: str) -> str:
    if d < 0:
        return f"the {body} intersects {obstacle} by {1e3 * -d:.1f} mm"
    return f"the {body} is {1e3 * d:.1f} mm from {obstacle}"


@dataclass(frozen=True)
class Precheck:
    """The TCP-rigid geometry's clearance at every goal of a task (see the module doc).

    Attributes:
        goals: one :class:`GoalClearance` per goal with a pose, in the task's order.
        geometries: the TCP-rigid geometry that was placed.
        cpu_time: CPU seconds the check took [s].
    """

    goals: tuple[GoalClearance, ...]
    geometries: tuple[RigidGeometry, ...] = field(repr=False, default=())
    cpu_time: float = 0.0

    @property
    def unreachable(self) -> list[GoalClearance]:
        """The goals no base can reach."""
        return [g for g in self.goals if not g.reachable]

    @property
    def feasible(self) -> bool:
        """False when some goal cannot be reached from any base."""
        return not self.unreachable

    def reason(self) -> str:
        """One line naming the unreachable goals ('' when there are none): the solver's reach stage's
        reason."""
        bad = self.unreachable
        if not bad:
            return ""
        first = bad[0].sentence()
        return first if len(bad) == 1 else f"{first} (and {len(bad) - 1} more goal(s))"

    def report(self) -> str:
        """One line per goal, for ``drake-bpo inspect --reach``."""
        labels = ", ".join(g.label for g in self.geometries) or "none"
        lines = [f"TCP-rigid geometry: {labels}"]
        lines += ["  " + g.sentence() for g in self.goals]
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------- geometry
def _module_labels(scene) -> dict[int, str]:
    """Body index -> a part's name in messages (``RobotDescription.part_label``): ``J5 module`` for the
    module holding joint 5, ``gripper GEP2010IL``, ``link module 24``, ``base module 105``; a URDF
    robot's link name."""
    joint_of = {j.child_body().index(): k + 1 for k, j in enumerate(scene.robot.joints)}
    out: dict[int, str] = {}
    for i, bodies in enumerate(scene.robot.bodies_per_module):
        numbers = sorted(joint_of[b.index()] for b in bodies if b.index() in joint_of)
        name = scene.spec.part_label(i, numbers[0] if numbers else None)
        for b in bodies:
            out[b.index()] = name
    return out


def _shape_kind(shape) -> str:
    return type(shape).__name__.lower()


def _invariant(shape, X_WS: RigidTransform, axes: list[tuple[np.ndarray, np.ndarray]]) -> bool:
    """True when a rotation about each axis (point, unit direction, in W) leaves the shape in place."""
    if not axes:
        return True
    centre = X_WS.translation()
    def on(p, point, direction):
        d = p - point
        return np.linalg.norm(d - direction * (d @ direction)) <= ON_AXIS
    if isinstance(shape, Sphere):
        return all(on(centre, p, u) for p, u in axes)
    if isinstance(shape, (Capsule, Cylinder)):
        z = X_WS.rotation().col(2)
        return all(on(centre, p, u) and np.linalg.norm(np.cross(z, u)) <= ON_AXIS for p, u in axes)
    return False


def tcp_rigid_geometries(scene) -> list[RigidGeometry]:
    """The robot's collision geometry whose pose in the TCP frame no joint changes (see the module
    doc), found at the reference configuration q = 0 with the base at the identity."""
    plant, inspector = scene.plant, scene.scene_graph.model_inspector()
    context = scene.plant.CreateDefaultContext()
    plant.SetPositions(context, scene.at(RigidTransform()).full_q(np.zeros(scene.num_joints)))
    tcp_body = scene.robot.tcp_frame.body().index()
    moved = []  # per joint: its axis in W and the bodies it moves
    for j in scene.robot.joints:
        X_WF = j.frame_on_parent().CalcPoseInWorld(context)
        u = X_WF.rotation() @ np.asarray(j.revolute_axis(), float)
        outboard = set(plant.GetBodiesKinematicallyAffectedBy([j.index()]))
        moved.append((X_WF.translation(), u / np.linalg.norm(u), outboard))
    X_WT = scene.robot.tcp_frame.CalcPoseInWorld(context)
    names = _module_labels(scene)
    out = []
    for bodies in scene.robot.bodies_per_module:
        for body in bodies:
            b = body.index()
            axes = [(p, u) for p, u, outboard in moved if (b in outboard) != (tcp_body in outboard)]
            X_WBody = body.EvalPoseInWorld(context)
            for gid in plant.GetCollisionGeometriesForBody(body):
                shape = inspector.GetShape(gid)
                X_WS = X_WBody @ inspector.GetPoseInFrame(gid)
                if _invariant(shape, X_WS, axes):
                    out.append(RigidGeometry(gid, f"{names.get(b, body.name())} ({_shape_kind(shape)})",
                                             X_WT.InvertAndCompose(X_WS)))
    return out


# ---------------------------------------------------------------------------------------- clearance
class _Placer:
    """Clearance of the TCP-rigid geometry with the TCP at a pose X_WT."""

    def __init__(self, scene, geometries: list[RigidGeometry]):
        self.scene = scene
        self.q0 = np.zeros(scene.num_joints)
        self.X_TB = scene.at(RigidTransform()).tcp_pose(self.q0).inverse()  # T -> B at q = 0
        self.ids = {g.geometry for g in geometries}
        self.label = {g.geometry: g.label for g in geometries}

    def closest(self, X_WT: RigidTransform):
        """The closest (TCP-rigid geometry, obstacle) pair within the influence, or None; on a failed
        distance query a pair at -inf."""
        if not self.ids:
            return None
        placed = self.scene.at(X_WT @ self.X_TB)  # the base that puts the TCP at X_WT (arm at q0)
        try:
            pairs = self.scene.mesh_distance.pairs(placed, self.q0, INFLUENCE, robot=self.ids)
        except RuntimeError:
            return PairDistance(-math.inf, "", "an obstacle", "env")
        pairs = [p for p in pairs if p.kind != "self"]
        return min(pairs, key=lambda p: p.distance) if pairs else None

    def clearance(self, X_WT: RigidTransform) -> float:
        best = self.closest(X_WT)
        return INFLUENCE if best is None else min(INFLUENCE, best.distance)


def _random_rotation(rng: np.random.Generator, max_angle: float | None) -> RotationMatrix:
    """A rotation within ``max_angle`` [rad] of the identity (uniform axis, angle weighted towards the
    bound); any rotation when ``max_angle`` is None."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    bound = math.pi if max_angle is None else max_angle
    angle = bound * rng.uniform() ** (1 / 3)
    return RotationMatrix(AngleAxis(angle, axis))


def _offset(x: np.ndarray) -> RigidTransform:
    """The pose (rotation vector x[:3] [rad], translation x[3:] [m]) relative to the nominal pose."""
    angle = float(np.linalg.norm(x[:3]))
    R = RotationMatrix() if angle < 1e-12 else RotationMatrix(AngleAxis(angle, x[:3] / angle))
    return RigidTransform(R, x[3:])


def _best_within(placer: _Placer, goal, rng: np.random.Generator, samples: int, refine: int) -> float:
    """The largest clearance found at TCP poses within the goal's tolerance [m]."""
    from scipy.optimize import minimize

    tol, X_WG = goal.tolerance, goal.X_WG
    lo, hi = tol.nominal_box()
    max_angle = tol.max_angle()

    def score(x: np.ndarray) -> float:
        X = X_WG @ _offset(x)
        if not tol.contains(X_WG, X):
            return -math.inf
        return placer.clearance(X)

    found = []
    for _ in range(samples):
        R = _random_rotation(rng, max_angle)
        p = rng.uniform(lo, hi)
        X = RigidTransform(R, p)
        if not tol.contains(RigidTransform(), X):
            continue
        aa = R.ToAngleAxis()
        rv = np.asarray(aa.axis()) * aa.angle()
        x = np.concatenate([rv, p])
        found.append((score(x), x))
    found.sort(key=lambda t: -t[0])
    best = found[0][0] if found else -math.inf
    for s0, x0 in found[:refine]:
        scale = np.concatenate([np.full(3, 0.3 * (max_angle if max_angle is not None else 1.0)),
                                0.3 * (hi - lo)])
        simplex = np.vstack([x0] + [x0 + np.diag(scale)[k] for k in range(6)])
        r = minimize(lambda x: -score(x), x0, method="Nelder-Mead",
                     options={"initial_simplex": simplex, "maxfev": 120, "xatol": 1e-5, "fatol": 1e-5})
        best = max(best, -float(r.fun))
    return best


def precheck(scene, goals, needed: float, *, samples: int = 48, refine: int = 2, seed: int = 0) -> Precheck:
    """The TCP-rigid geometry's clearance at every goal with a pose (see the module doc).

    Args:
        scene: a :class:`drake_bpo.geometry.scene.Scene` of the task holding the obstacles near the goals
            (a solver's scene does: its base region reaches every goal it can reach).
        goals: the task's goals.
        needed: the clearance [m] the planner demands (the solver's ``margin + margin_slack``).
        samples: TCP poses drawn within a goal's tolerance when the goal pose itself lacks the
            clearance; ``refine``: local searches from the best of them.
        seed: of those draws (the verdict depends on the task and these arguments only).
    """
    t0 = time.process_time()
    geometries = tcp_rigid_geometries(scene)
    placer = _Placer(scene, geometries)
    rng = np.random.default_rng(seed)
    out = []
    for goal in goals:
        if goal.X_WG is None:
            continue
        pair = placer.closest(goal.X_WG)
        at_goal = INFLUENCE if pair is None else min(INFLUENCE, pair.distance)
        body = placer.label.get(pair.geometry, pair.body) if pair is not None else ""
        obstacle = pair.other if pair is not None else ""
        note = ""
        best = at_goal
        if at_goal < needed and not goal.tolerance.is_exact:
            lo, hi = goal.tolerance.nominal_box()
            if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
                note = "its tolerance leaves the position free"
            else:
                best = max(at_goal, _best_within(placer, goal, rng, samples, refine))
        out.append(GoalClearance(goal.id, at_goal, best, body, obstacle, needed, note))
    return Precheck(tuple(out), tuple(geometries), time.process_time() - t0)
