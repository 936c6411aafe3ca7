"""Inverse kinematics per goal: every arm posture (IK branch) of each goal.

For a 6-axis arm a goal pose has a small finite set of postures: shoulder, elbow and wrist flips, 8 for
the default robot. The search finds them deterministically, so the set found at a base pose depends on
the task, the base and the options only — never on a random seed or on what was evaluated before.

An arm with a closed form (``drake_bpo.pipeline.analytic_ik``: the bundled robot, UR arms, spherical wrists) gets
every posture of the goal's nominal pose from it in microseconds (``IKOptions.analytic``), each checked
against the same pose program the numerical search solves (step 1) and kept modulo 2π (step 3); then
step 4 as below. Any other arm gets the numerical search, steps 1–3:

1. Pose-only IK (SNOPT, ~2 ms a solve) aimed at the goal's nominal pose (``pose_tolerance``, 1% of the
   goal's tolerance box and angle), from a fixed, diverse set of starts (a scrambled Halton sequence
   with a fixed seed) until the first posture is found.
2. From each posture found, its flips (:data:`POSTURE_FLIPS`: shoulder, elbow, wrist and their
   combinations, as approximate joint maps) seed further solves, until every flip image is found or
   ``flip_solves`` is spent. Measured at 50 reachable bases of two tuning tasks: 8 postures per goal in
   8 solves (~9 ms), none missed against a 150-start random search (``studies/bench_cost.py``).
3. Postures are kept modulo 2π (the joint values wrapped near 0 within the limits, see
   :func:`canonical`); their 2π-shifted twins are nodes of the tour search (``drake_bpo.pipeline.motion``), not
   separate solves. Since every posture is aimed at the nominal pose, each is a point, not a region, and
   it moves continuously with the base.
4. Each posture is checked with the collision checker (the scene's ``margin`` to obstacles and to the robot
   itself)
   and, when the task has a ``tau`` constraint, for static (gravity) torque; the clear ones are the
   goal's solutions. Only when none is clear, the clearance program (the same plus
   MinimumDistanceLowerBoundConstraint, inside ``clearance_tolerance`` of the goal's tolerance) re-solves
   from the closest colliding postures (MEASURED.md: the distance constraint inside SNOPT has a heavy
   tail; this two-step is ~50× faster in most cases).

Units: m, rad, N·m. Frames: W world, B base, T TCP, G goal.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import SnoptSolver
from pydrake.systems.framework import Context

from drake_bpo.pipeline.analytic_ik import ClosedFormArm, closed_form
from drake_bpo.errors import check_ranges
from drake_bpo.model.robot import one_turn, wrap_angle
from drake_bpo.geometry.scene import PlacedScene, Scene
from drake_bpo.model.task import Goal

# scipy.stats (~0.6 s to import) is imported inside fixed_starts, the one function that needs it

TWO_PI = 2.0 * math.pi
#: Two closed-form postures closer than this [rad] modulo 2π (some joint) are one (a singular pose's
#: repeated solutions).
SAME_POSTURE = 1e-6


def _flip(shoulder: bool, elbow: bool, wrist: bool, parallel: bool = False, s3: float = -1.0,
          s4: float = -1.0, offsets: tuple[float, float, float] = (0.0, 0.0, 0.0),
          lengths: tuple[float, float] | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """One flip map: of an arm with a roll–pitch–roll wrist, or with ``parallel`` of one whose J2, J3
    and J4 are parallel (a UR-style wrist). ``s3``, ``s4``: the sense of J3's and J4's axis relative to
    J2's (+1 the same way, -1 the other), so that ``φ_k = s_k q_k`` are the joint angles about J2's axis.
    ``offsets`` (α0, β0, γ0) [rad]: the angles about J2's axis at q = 0 from J1's axis to the upper arm
    (J2 → J3), from the upper arm to the forearm (J3 → J4) and, for ``parallel``, from the forearm to
    the wrist (J4 → TCP): 0 for an arm upright and straight at q = 0 (the bundled robot), α0 = π/2
    for one that stretches out horizontally (UR). ``lengths`` (L1, L2) [m]: the upper arm and the
    forearm (to the wrist) in that plane; given, the elbow flip swings J2 by twice the angle ψ between
    the upper arm and the shoulder–wrist line, which keeps the wrist where it was; None swings it by
    the elbow angle (2ψ for equal lengths)."""
    a0, b0, g0 = offsets

    def f(q: np.ndarray) -> np.ndarray:
        q = np.array(q, float)
        if elbow:  # the other elbow: J3 mirrored, J2 swung by the elbow angle (J4 keeps the pitch)
            phi3 = s3 * q[2] + b0
            swing = phi3 if lengths is None else 2 * math.atan2(lengths[1] * math.sin(phi3),
                                                                  lengths[0] + lengths[1] * math.cos(phi3))
            q[1], q[2] = q[1] + swing, -q[2] - 2 * s3 * b0
            if parallel:
                q[3] = q[3] + s4 * (2 * phi3 - swing)
        if shoulder:  # reach over the top: J1 turned by π, J2 and J3 mirrored
            q[0], q[1], q[2] = q[0] + math.pi, -q[1] - 2 * a0, -q[2] - 2 * s3 * b0
            if parallel:  # J4 and J5 mirrored
                q[3], q[4] = -q[3] - 2 * s4 * g0, -q[4]
            else:  # J4 turned by π
                q[3] = q[3] + math.pi
        if wrist:  # the other wrist: J4 and J6 turned by π, J5 mirrored
            q[3], q[4], q[5] = q[3] + math.pi, -q[4], q[5] + math.pi
        return q
    f.__name__ = "+".join(n for n, on in (("shoulder", shoulder), ("elbow", elbow), ("wrist", wrist)) if on)
    return f


def posture_flips(parallel: bool, s3: float = -1.0, s4: float = -1.0,
                  offsets: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  lengths: tuple[float, float] | None = None) -> tuple[Callable[[np.ndarray], np.ndarray], ...]:
    """The 7 flip maps (every combination of shoulder, elbow and wrist) of an arm of that kind."""
    return tuple(_flip(s, e, w, parallel, s3, s4, offsets, lengths)
                 for s in (False, True) for e in (False, True) for w in (False, True) if s or e or w)


#: Approximate maps from one posture of a 6-axis arm (J1 vertical, J2 and J3 parallel, a wrist J4–J6)
#: to its shoulder, elbow and wrist flips: not exact IK, but starts from which SNOPT lands on the
#: flipped posture (measured: every flip image found from the first posture in 7 solves), for the
#: bundled modules' axis senses (J3 and J4 turn the other way from J2); :func:`arm_flips` gives those
#: of any arm. ``"spherical"``: J4 rolls about the forearm; ``"parallel"``: J4 parallel to J3
#: (UR-style, the bundled robot).
POSTURE_FLIPS: dict[str, tuple[Callable[[np.ndarray], np.ndarray], ...]] = {
    "spherical": posture_flips(False), "parallel": posture_flips(True)}


def _at_identity(scene: Scene, q: np.ndarray | None = None, context: Context | None = None) -> Context:
    """A plant context (``context``, else a new one) with the arm at q [rad] (default 0) and the base B
    at the identity (B = W): the arm's own geometry, whatever the base pose."""
    context = context or scene.plant.CreateDefaultContext()
    q = np.zeros(scene.num_joints) if q is None else q
    scene.plant.SetPositions(context, scene.at(RigidTransform()).full_q(q))
    return context


def _axes(scene: Scene) -> list[np.ndarray]:
    """The arm's joint axes in W at q = 0 with the base at the identity."""
    context = _at_identity(scene)
    return [j.frame_on_parent().CalcPoseInWorld(context).rotation() @ np.asarray(j.revolute_axis(), float)
            for j in scene.robot.joints]


def wrist_kind(scene: Scene) -> str:
    """``"parallel"`` when J4's axis is parallel to J3's at q = 0 (a UR-style wrist), else
    ``"spherical"``; the key of :data:`POSTURE_FLIPS`."""
    axes = _axes(scene)
    if len(axes) < 4:
        return "spherical"
    return "parallel" if np.linalg.norm(np.cross(axes[2], axes[3])) < 1e-9 else "spherical"


def arm_flips(scene: Scene) -> tuple[Callable[[np.ndarray], np.ndarray], ...]:
    """The flip maps of the scene's arm: its kind of wrist, the senses of J3 and J4 against J2 and the
    angles of its links at q = 0 (:func:`zero_offsets`); for a robot whose description asks for it
    (``kinematic_flips``: a URDF arm), elbow flips from its link lengths (:func:`_arm_lengths`) and,
    when its arm plane passes by J1's axis, shoulder flips that turn J1 on by the offset's angle
    (:func:`_shoulder_turned`). The bundled robot keeps the maps its results were measured with (its
    plane passes 0.1 m by J1's axis and its links differ, so the corrections would move its flip
    starts by ~0.1 rad)."""
    axes = _axes(scene)
    if len(axes) < 5:
        return POSTURE_FLIPS["spherical"]
    s3, s4 = (float(np.sign(axes[1] @ axes[k])) or 1.0 for k in (2, 3))
    parallel = wrist_kind(scene) == "parallel"
    if not scene.spec.kinematic_flips:
        return posture_flips(parallel, s3, s4, zero_offsets(scene))
    flips = posture_flips(parallel, s3, s4, zero_offsets(scene), _arm_lengths(scene))
    if _lateral_offset(scene) < 1e-9:
        return flips
    return tuple(_shoulder_turned(f, scene) if "shoulder" in f.__name__ else f for f in flips)


def _arm_lengths(scene: Scene) -> tuple[float, float]:
    """(L1, L2) [m] of :func:`_flip`: J2 → J3 and J3 → J4 (J3 → J5 for a spherical wrist, whose centre
    J5 is on), projected onto the plane normal to J2's axis, at q = 0."""
    u = _axes(scene)[1]
    u = u / np.linalg.norm(u)
    p = [_axis_line(scene, k)[0] for k in range(5)]
    wrist = p[3] if wrist_kind(scene) == "parallel" else p[4]

    def planar(v: np.ndarray) -> float:
        return float(np.linalg.norm(v - u * (v @ u)))
    return planar(p[2] - p[1]), planar(wrist - p[2])


def _lateral_offset(scene: Scene) -> float:
    """How far [m] the arm's plane (J2 → J3 → J4) passes by J1's axis, at q = 0: 0.097 m for the
    bundled robot (which keeps its measured maps, see :func:`arm_flips`), 0.164 m for a UR10 (its
    shoulder and elbow offsets)."""
    p1, u1 = _axis_line(scene, 0)
    u2 = _axes(scene)[1]
    u2 = u2 / np.linalg.norm(u2)
    p4 = _axis_line(scene, 3)[0]
    return float(abs((p4 - p1) @ u2))


def _axis_line(scene: Scene, k: int, q: np.ndarray | None = None, context=None) -> tuple[np.ndarray, np.ndarray]:
    """Joint k's origin and unit axis in W, at q (default 0), the base at the identity."""
    context = _at_identity(scene, q, context)
    j = scene.robot.joints[k]
    X = j.frame_on_child().CalcPoseInWorld(context)
    u = X.rotation() @ np.asarray(j.revolute_axis(), float)
    return X.translation(), u / np.linalg.norm(u)


def _shoulder_turned(flip: Callable[[np.ndarray], np.ndarray], scene: Scene) -> Callable[[np.ndarray], np.ndarray]:
    """A shoulder flip of an arm whose plane passes by J1's axis: J1 turned by π is then off by
    2·atan(offset / reach), so J1 is turned on until J4's origin is where it was (forward kinematics
    on a context of its own)."""
    context = scene.plant.CreateDefaultContext()
    o, u = _axis_line(scene, 0, context=context)

    def azimuth(q: np.ndarray) -> np.ndarray:
        p = _axis_line(scene, 3, q, context)[0] - o
        return p - u * (p @ u)

    def f(q: np.ndarray) -> np.ndarray:
        out = flip(q)
        a, b = azimuth(out), azimuth(np.asarray(q, float))
        out[0] += math.atan2(u @ np.cross(a, b), a @ b)
        return out
    f.__name__ = flip.__name__
    return f


def zero_offsets(scene: Scene) -> tuple[float, float, float]:
    """(α0, β0, γ0) [rad] of :func:`_flip`: at q = 0, the signed angles about J2's axis from J1's axis
    to J2 → J3, from there to J3 → J4 and to J4 → TCP (joint origins projected onto the plane normal to
    J2's axis); an angle below 1e-9 rad (or between a vanishing projection) is 0."""
    context = _at_identity(scene)
    frames = [j.frame_on_child().CalcPoseInWorld(context) for j in scene.robot.joints[:4]]
    p = [X.translation() for X in frames]
    u = _axes(scene)[1]
    u = u / np.linalg.norm(u)

    def angle(a: np.ndarray, b: np.ndarray) -> float:
        a, b = a - u * (a @ u), b - u * (b @ u)
        if np.linalg.norm(a) < 1e-9 or np.linalg.norm(b) < 1e-9:
            return 0.0
        x = float(math.atan2(u @ np.cross(a, b), a @ b))
        return 0.0 if abs(x) < 1e-9 else x

    p_tcp = scene.robot.tcp_frame.CalcPoseInWorld(context).translation()
    v = [_axes(scene)[0], p[2] - p[1], p[3] - p[2], p_tcp - p[3]]
    return angle(v[0], v[1]), angle(v[1], v[2]), angle(v[2], v[3])


def shift_near(q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 2π-equivalent of q (joint by joint) closest to ref that stays within [lower, upper] [rad]."""
    out = np.array(q, float)
    k = np.round((ref - out) / TWO_PI)
    cand = out + k * TWO_PI
    ok = (cand >= lower) & (cand <= upper)
    out[ok] = cand[ok]
    return out


def angular_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The largest joint difference between a and b modulo 2π [rad]."""
    return float(np.abs(wrap_angle(np.asarray(a) - b)).max())


def angular_distances(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """:func:`angular_distance` of every row of A (m, n) to every row of B (k, n) [rad], shape (m, k)."""
    return np.abs(wrap_angle(np.asarray(A)[:, None, :] - np.asarray(B)[None, :, :])).max(axis=2)


def fixed_starts(count: int, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    """``count`` diverse arm configurations [rad] in the box [lower, upper] (each joint clipped to
    [-π, π]): a scrambled Halton sequence with a fixed seed, the same in every process."""
    from scipy.stats import qmc

    lo, hi = one_turn(lower, upper)
    if count <= 0:
        return []
    pts = qmc.Halton(len(lo), scramble=True, seed=20240917).random(count)
    return [lo + p * (hi - lo) for p in pts]


@dataclass(frozen=True)
class IKOptions:
    """Settings of the per-goal IK.

    Attributes:
        starts: fixed diverse starts (see :func:`fixed_starts`) tried, in order, until a first posture
            is found; a goal with no answer from any of them counts as out of IK reach.
        flip_solves: at most this many solves from posture flips per goal (``POSTURE_FLIPS``).
        flips: use ``POSTURE_FLIPS`` (for the arm's kind of wrist, :func:`wrist_kind`); without them
            every start is tried.
        clearance_solves: at most this many clearance-program solves per goal (only when no posture
            is clear).
        clearance_share: the clearance program demands the scene's margin plus this [m], so that its
            answers (SNOPT's constraint tolerance ~1e-6) pass the collision check at the margin.
        pose_tolerance: the share of each goal tolerance that the posture search aims for: the
            postures are the nominal pose's, to within this share of the tolerance.
        clearance_tolerance: the share of each goal tolerance the clearance program may use to clear
            an obstacle (safety for validation).
        distinct: two postures of the numerical search are distinct when some joint differs by more
            than this [rad] modulo 2π (closed-form postures are exact: :data:`SAME_POSTURE`).
        major_iterations: SNOPT's major iteration limit per solve.
        analytic: an arm with a closed form (``drake_bpo.pipeline.analytic_ik``) takes its postures from it;
            False forces the numerical search (``starts``, ``flip_solves``, ``flips``) for every arm.
    """

    starts: int = 12
    flip_solves: int = 10
    flips: bool = True
    clearance_solves: int = 3
    clearance_share: float = 0.001
    pose_tolerance: float = 0.01
    clearance_tolerance: float = 0.5
    distinct: float = 0.3
    major_iterations: int = 150
    analytic: bool = True

    def __post_init__(self) -> None:
        check_ranges(self, positive=("distinct", "major_iterations"),
                     fractions=("pose_tolerance", "clearance_tolerance"))


@dataclass
class GoalIKResult:
    """Solutions for one goal: the collision-free postures [rad] (wrapped near 0 within the limits), in
    the order the search found them. ``postures`` counts every posture found (colliding ones too);
    ``pose_found`` says whether pose-only IK ever succeeded; ``attempts`` counts the SNOPT pose solves
    (0 for an arm with a closed form)."""

    solutions: list[np.ndarray] = field(default_factory=list)
    postures: int = 0
    pose_found: bool = False
    attempts: int = 0
    clearance_solves: int = 0
    reason: str = ""
    pose_seconds: float = 0.0
    clearance_seconds: float = 0.0


class _Program:
    """One InverseKinematics program and the binding that pins the base coordinates."""

    def __init__(self, scene: Scene, goal: Goal, options: IKOptions, clearance: bool, context: Context):
        """The pose program aims within ``options.pose_tolerance`` of the goal's tolerance, the clearance
        program within ``options.clearance_tolerance`` (and keeps the scene's margin plus
        ``options.clearance_share``). ``context``: the
        diagram context the program evaluates its constraints in (set from the decision variables at
        every evaluation, so programs that never solve at the same time can share one)."""
        self.scene = scene
        plant = scene.plant
        self.context = context
        self.ik = InverseKinematics(plant, scene.plant_context(self.context), with_joint_limits=True)
        q = self.ik.q()
        tol = goal.tolerance
        box = tol.position_box()
        f = options.clearance_tolerance if clearance else options.pose_tolerance
        if box is not None:
            lo, hi = box
        else:
            r = tol.max_distance() if tol.max_distance() is not None else 1e-3
            lo, hi = -np.full(3, r / math.sqrt(3)), np.full(3, r / math.sqrt(3))
        self.ik.AddPositionConstraint(scene.robot.tcp_frame, np.zeros(3), plant.world_frame(), goal.X_WG,
                                      f * np.asarray(lo), f * np.asarray(hi))
        angle = tol.max_angle()
        if angle is not None:
            self.ik.AddOrientationConstraint(plant.world_frame(), goal.X_WG.rotation(), scene.robot.tcp_frame,
                                             RigidTransform().rotation(), f * angle)
        self.prog = self.ik.get_mutable_prog()
        if clearance:  # what ik.AddMinimumDistanceLowerBoundConstraint adds, built once per scene
            bound = scene.options.margin + options.clearance_share
            self.prog.AddConstraint(scene.minimum_distance_constraint(bound, 0.05), q)
        self.base_vars = q[scene.base_q_index]
        self.arm_vars = q[scene.arm_q_index]
        nb = len(scene.base_q_index)
        self.base_binding = self.prog.AddBoundingBoxConstraint(np.zeros(nb), np.zeros(nb), self.base_vars)
        self.solver = SnoptSolver()
        self.prog.SetSolverOption(self.solver.solver_id(), "Major iterations limit", options.major_iterations)
        self.q_all = q

    def _pin_base(self, placed: PlacedScene) -> None:
        """Bound the virtual base coordinates to the placed scene's base."""
        b = placed.base_coordinates
        self.base_binding.evaluator().set_bounds(b, b)

    def solve(self, placed: PlacedScene, q0: np.ndarray) -> np.ndarray | None:
        """Solve from the arm start q0 [rad] with the base where the placed scene has it; the arm q on
        success, else None."""
        self._pin_base(placed)
        guess = placed.full_q(q0)
        try:
            result = self.solver.Solve(self.prog, guess, None)
        except RuntimeError:  # a Drake/SNOPT failure is a failed attempt, never an exception upward
            return None
        if not result.is_success():
            return None
        return result.GetSolution(self.arm_vars)

    def accepts(self, placed: PlacedScene, q: np.ndarray) -> bool:
        """True when the arm configuration q [rad] at the placed scene's base satisfies every
        constraint of this program (within 1e-6), i.e. it is an answer SNOPT could have returned
        (~0.04 ms)."""
        return self.accepts_all(placed, [q])[0]

    def accepts_all(self, placed: PlacedScene, qs: "list[np.ndarray] | np.ndarray") -> list[bool]:
        """:meth:`accepts` of each arm configuration, the base pinned once."""
        self._pin_base(placed)
        constraints = self.prog.GetAllConstraints()
        return [bool(self.prog.CheckSatisfied(constraints, placed.full_q(q), 1e-6)) for q in qs]


def dls_step_at(placed: PlacedScene, context, q: np.ndarray, X_WG: RigidTransform, damping: float,
                max_step: float = math.inf) -> tuple[np.ndarray, RigidTransform, np.ndarray]:
    """One damped-least-squares IK step of the arm of a placed scene toward the TCP pose X_WG (world
    frame), evaluated in ``context`` (a diagram context of the scene).

    Returns (q + Δq clipped to the joint limits, X_WT at q, the error e at q): e stacks the rotation
    vector [rad] and the position error [m] from the TCP to X_WG, both in W, and
    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e with J the TCP's spatial-velocity Jacobian in W and λ = ``damping``,
    scaled down so that no joint moves more than ``max_step`` [rad]."""
    scene = placed.scene
    plant, frame, lim = scene.plant, scene.robot.tcp_frame, scene.limits
    pc = placed.set_configuration(q, context)
    X_WT = frame.CalcPoseInWorld(pc)
    rot = (X_WG.rotation() @ X_WT.rotation().inverse()).ToAngleAxis()
    e = np.concatenate([rot.axis() * rot.angle(), X_WG.translation() - X_WT.translation()])
    J = plant.CalcJacobianSpatialVelocity(pc, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(),
                                          plant.world_frame())[:, scene.arm_v_index]
    dq = J.T @ np.linalg.solve(J @ J.T + damping ** 2 * np.eye(6), e)
    largest = np.abs(dq).max()
    if largest > max_step:
        dq *= max_step / largest
    return np.clip(q + dq, lim.q_lower, lim.q_upper), X_WT, e


class Verdict(enum.Enum):
    """What :meth:`GoalIK.check` says of a posture; the value is the reason a result reports."""

    OK = ""
    CLEARANCE = "clearance"
    TORQUE = "static torque over limit"


class GoalIK:
    """IK for every goal of a scene's task; programs are built on first use and reused.

    :meth:`solve_goal` is a function of the goal, the base pose and the options: it keeps no state
    between calls but the programs.

    Example:
        >>> ik = GoalIK(scene)
        >>> res = ik.solve_goal(0, scene.at(X_WB))
        >>> res.solutions      # list of arm configurations [rad]
    """

    def __init__(self, scene: Scene, options: IKOptions | None = None):
        self.scene = scene
        self.options = options or IKOptions()
        self.goals = list(scene.task.ordered_goals())
        self._pose: dict[int, _Program] = {}
        self._clear: dict[int, _Program] = {}
        # The scene's context for every program (they solve one at a time): a diagram context holds a
        # copy of SceneGraph's state, which grows with the obstacles (see drake_bpo.geometry.scene).
        self._context = scene.context
        lim = scene.limits
        self._lower, self._upper = lim.q_lower, lim.q_upper
        self._starts = fixed_starts(self.options.starts, lim.q_lower, lim.q_upper)
        self.check_torque = "tau" in scene.task.joint_limits
        self.flips = arm_flips(scene)
        #: the arm's closed-form IK (``drake_bpo.pipeline.analytic_ik``), None when it has none or
        #: ``options.analytic`` is off: then the numerical search finds the postures
        self.closed_form: ClosedFormArm | None = None
        if self.options.analytic:
            self.closed_form = closed_form(scene.plant, scene.robot, scene.plant.CreateDefaultContext())

    def _program(self, i: int, clearance: bool) -> _Program:
        cache = self._clear if clearance else self._pose
        if i not in cache:
            cache[i] = _Program(self.scene, self.goals[i], self.options, clearance, self._context)
        return cache[i]

    def canonical(self, q: np.ndarray) -> np.ndarray:
        """q with each joint moved by multiples of 2π as near 0 as its limits allow [rad]: the one
        representative of a posture and its 2π twins (inside a range that leaves out 0, such as
        [0.8, 5.5], the twin inside it). Takes one configuration (n,) or several (m, n)."""
        lo, hi = self._lower, self._upper
        out = shift_near(q, np.zeros_like(q), lo, hi)
        for turn in (TWO_PI, -TWO_PI):  # a joint still outside: its twin one turn up, else down
            twin = out + turn
            out = np.where(((out < lo) | (out > hi)) & (twin >= lo) & (twin <= hi), twin, out)
        return out

    def accepts(self, i: int, placed: PlacedScene, q: np.ndarray) -> bool:
        """True when q [rad] at the placed scene's base puts the TCP where goal i's posture search aims
        (inside ``pose_tolerance`` of the goal's tolerance) within the joint limits."""
        return self._program(i, False).accepts(placed, q)

    def torque_ok(self, placed: PlacedScene, q: np.ndarray) -> bool:
        """True when the static (gravity) torque [N·m] at arm q [rad] is within the limits."""
        tau = placed.gravity_torque(q)
        return bool(np.all(np.abs(tau) <= self.scene.limits.tau_max))

    def check(self, placed: PlacedScene, q: np.ndarray) -> tuple[Verdict, float]:
        """(verdict, d): :attr:`Verdict.OK` when q keeps the scene's margin and the static torque
        limits, else :attr:`Verdict.CLEARANCE` or :attr:`Verdict.TORQUE`; d [m] is the smallest distance
        less the margin (the checker's), so the margin holds exactly when d >= 0.

        The collision test (the scene's screen, ~20 µs) decides first where it is the same test (no
        exact mesh distances): a configuration it finds free keeps the margin, d is then not computed
        (+inf); only the others are measured (~150 µs), d ranking them for the clearance program."""
        d = math.inf
        if placed.scene.measures_meshes or not placed.collision_free(q):
            d = placed.min_distance(q, influence=0.05, exact_below=0.0)
        if d < 0:
            return Verdict.CLEARANCE, d
        if self.check_torque and not self.torque_ok(placed, q):
            return Verdict.TORQUE, d
        return Verdict.OK, d

    def postures(self, i: int, placed: PlacedScene, deadline: float | None = None) -> tuple[list[np.ndarray], int]:
        """Every posture of goal i at the placed scene's base that the search finds (see the module
        doc, steps 1–3): (postures wrapped near 0 [rad] in the order found, SNOPT solves made). Stops
        early at the absolute ``deadline`` (time.process_time())."""
        prog = self._program(i, False)
        if self.closed_form is not None:
            return self._closed_form_postures(i, prog, placed), 0
        found: list[np.ndarray] = []
        solves = 0

        def late() -> bool:
            return deadline is not None and time.process_time() > deadline

        def known(q: np.ndarray) -> bool:
            return any(angular_distance(q, p) < self.options.distinct for p in found)

        def solve(q0: np.ndarray) -> None:
            nonlocal solves
            solves += 1
            q = prog.solve(placed, q0)
            if q is not None:
                c = self.canonical(q)
                if not known(c):
                    found.append(c)

        for q0 in self._starts:
            if late():
                return found, solves
            solve(q0)
            if found and self.options.flips:
                break
        flip_solves = 0
        tried: list[np.ndarray] = []
        k = 0
        while self.options.flips and k < len(found) and flip_solves < self.options.flip_solves:
            for flip in self.flips:
                if flip_solves >= self.options.flip_solves or late():
                    return found, solves
                start = self.canonical(flip(found[k]))
                # the flip image of an earlier posture already found, or a start tried before: skip
                if k > 0 and (known(start) or any(angular_distance(start, t) < 1e-9 for t in tried)):
                    continue
                tried.append(start)
                flip_solves += 1
                solve(start)
            k += 1
        return found, solves

    def _closed_form_postures(self, i: int, prog: _Program, placed: PlacedScene) -> list[np.ndarray]:
        """Every posture of goal i's nominal pose from the closed form, wrapped near 0 within the joint
        limits (:meth:`canonical`), kept when the pose program accepts it (the TCP inside
        ``pose_tolerance`` of the goal's tolerance, by forward kinematics; every joint within its
        limits) and it is not one kept before (within :data:`SAME_POSTURE`). Unlike the numerical
        search's (``options.distinct``), two exact postures near each other are both kept: near a
        singularity (the elbow almost straight) two branches lie 0.1–0.3 rad apart, and the tour may
        need either."""
        X_BG = placed.X_WB.inverse() @ self.goals[i].X_WG
        Q = self.canonical(self.closed_form.candidates(X_BG))
        Q = Q[np.all((Q >= self._lower) & (Q <= self._upper), axis=1)]
        ok = prog.accepts_all(placed, Q)
        same = angular_distances(Q, Q) < SAME_POSTURE
        kept: list[int] = []
        for k in range(len(Q)):  # in eaik's order, as angular_distance pair by pair
            if ok[k] and not any(same[k, j] for j in kept):
                kept.append(k)
        return [Q[k] for k in kept]

    def solve_goal(self, i: int, placed: PlacedScene, deadline: float | None = None) -> GoalIKResult:
        """The collision-free postures of goal i at the placed scene's base (see the module doc):
        every posture the search finds that keeps the margin and the static torque limits; when none
        does, up to ``clearance_solves`` solutions of the clearance program started from the colliding
        postures, closest to clear first. ``deadline``: absolute time.process_time() [s] after which it
        gives up."""
        opt = self.options
        res = GoalIKResult()
        t0 = time.process_time()
        found, res.attempts = self.postures(i, placed, deadline)
        res.pose_found, res.postures = bool(found), len(found)
        res.pose_seconds = time.process_time() - t0
        t0 = time.process_time()
        colliding: list[tuple[float, int, np.ndarray]] = []
        for k, q in enumerate(found):
            why, d = self.check(placed, q)
            if why is Verdict.OK:
                res.solutions.append(q)
            elif why is Verdict.CLEARANCE:
                colliding.append((d, k, q))
            else:
                res.reason = why.value
        if not res.solutions and colliding:
            colliding.sort(key=lambda c: (-c[0], c[1]))
            for _, _, q0 in colliding[: opt.clearance_solves]:
                if deadline is not None and time.process_time() > deadline:
                    break
                q = self._program(i, True).solve(placed, q0)
                res.clearance_solves += 1
                if q is None:
                    continue
                q = self.canonical(q)
                if any(angular_distance(q, s) < opt.distinct for s in res.solutions):
                    continue
                why, _ = self.check(placed, q)
                if why is Verdict.OK:
                    res.solutions.append(q)
                else:
                    res.reason = why.value
        res.clearance_seconds = time.process_time() - t0
        if res.solutions:
            res.reason = ""
        elif not res.pose_found:
            res.reason = res.reason or "no IK solution for the goal pose"
        elif not res.reason or colliding:
            res.reason = "no collision-free IK solution"
        return res
