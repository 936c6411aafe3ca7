"""Inverse kinematics per goal: pose-only IK, then collision-free IK, with Drake's InverseKinematics.

Two programs per goal are built once per scene and reused for every base pose (only the bounds that pin
the virtual base joints and the initial guess change):

1. pose: TCP position inside the goal's tolerance box (in the goal's nominal frame, shrunk by
   ``tolerance_fraction`` so the validator's exact check passes), orientation within the goal's
   ``Theta_R`` bound (shrunk likewise), joint position limits.
2. clearance: the same plus MinimumDistanceLowerBoundConstraint (robot–obstacle and robot–robot,
   neighbouring modules filtered) at ``margin``.

A pose-only answer is checked with the collision checker first and the clearance program runs only when
it is closer than the margin (MEASURED.md: the distance constraint inside SNOPT has a heavy tail; this
two-step is ~50× faster in most cases). Every accepted solution is re-checked with the collision checker
and, when the task has a ``tau`` constraint, for static (gravity) torque within the limits.

Units: m, rad, N·m. Frames: W world, B base, T TCP, G goal.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver

from drake_bpo.scene import Scene
from drake_bpo.task import Goal

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class IKOptions:
    """Settings of the per-goal IK.

    Attributes:
        restarts: pose-only attempts per goal (random starts after the warm starts).
        extra_restarts: further attempts when every pose-only answer so far collided (the goal is
            reachable but crowded: other arm postures may clear the obstacles).
        max_solutions: distinct collision-free solutions kept per goal.
        min_solutions: the clearance program runs only while fewer solutions than this were found.
        clearance_solves: at most this many clearance-program solves per goal.
        margin: clearance [m] every IK solution keeps from obstacles and from the robot itself.
        tolerance_fraction: the share of each goal tolerance that IK aims for (safety for validation).
        distinct: two solutions are distinct when some joint differs by more than this [rad] modulo 2π.
        time_per_goal: CPU-time cap [s] for one goal's search.
        major_iterations: SNOPT's major iteration limit per solve.
    """

    restarts: int = 10
    extra_restarts: int = 15
    max_solutions: int = 3
    min_solutions: int = 1
    clearance_solves: int = 3
    margin: float = 0.01
    tolerance_fraction: float = 0.5
    distinct: float = 0.3
    time_per_goal: float = 0.25
    major_iterations: int = 150


@dataclass
class GoalIKResult:
    """Solutions for one goal. ``pose_found`` says whether pose-only IK ever succeeded; ``offered``
    counts the solutions taken from :meth:`GoalIK.offer`; ``attempts`` the SNOPT pose solves."""

    solutions: list[np.ndarray] = field(default_factory=list)
    pose_found: bool = False
    attempts: int = 0
    offered: int = 0
    clearance_solves: int = 0
    reason: str = ""
    pose_seconds: float = 0.0
    clearance_seconds: float = 0.0


class _Program:
    """One InverseKinematics program and the binding that pins the base coordinates."""

    def __init__(self, scene: Scene, goal: Goal, options: IKOptions, clearance: bool):
        self.scene = scene
        plant = scene.plant
        self.context = scene.diagram.CreateDefaultContext()
        self.ik = InverseKinematics(plant, scene.plant_context(self.context), with_joint_limits=True)
        q = self.ik.q()
        tol = goal.tolerance
        box = tol.position_box()
        f = options.tolerance_fraction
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
        if clearance:
            self.ik.AddMinimumDistanceLowerBoundConstraint(options.margin, 0.05)
        self.prog = self.ik.get_mutable_prog()
        self.base_vars = q[scene.base_q_index]
        self.arm_vars = q[scene.arm_q_index]
        nb = len(scene.base_q_index)
        self.base_binding = self.prog.AddBoundingBoxConstraint(np.zeros(nb), np.zeros(nb), self.base_vars) if nb else None
        self.solver = SnoptSolver()
        self.prog.SetSolverOption(self.solver.solver_id(), "Major iterations limit", options.major_iterations)
        self.q_all = q

    def _pin_base(self, X_WB: RigidTransform | None) -> None:
        """Bound the virtual base coordinates to X_WB (nothing to do on a fixed-base scene)."""
        if self.base_binding is not None:
            b = self.scene.base_coordinates(X_WB)
            self.base_binding.evaluator().set_bounds(b, b)

    def solve(self, X_WB: RigidTransform | None, q0: np.ndarray) -> np.ndarray | None:
        """Solve from the arm start q0 at base X_WB; the arm q on success, else None."""
        self._pin_base(X_WB)
        guess = self.scene.full_q(X_WB, q0)
        try:
            result = self.solver.Solve(self.prog, guess, None)
        except RuntimeError:  # a Drake/SNOPT failure is a failed attempt, never an exception upward
            return None
        if not result.is_success():
            return None
        return result.GetSolution(self.arm_vars)

    def accepts(self, X_WB: RigidTransform | None, q: np.ndarray) -> bool:
        """True when the arm configuration q [rad] at base X_WB satisfies every constraint of this
        program (within 1e-6), i.e. it is an answer SNOPT could have returned (~0.04 ms)."""
        self._pin_base(X_WB)
        return bool(self.prog.CheckSatisfied(self.prog.GetAllConstraints(), self.scene.full_q(X_WB, q), 1e-6))


def dls_step(scene: Scene, context, X_WB: RigidTransform | None, q: np.ndarray, X_WG: RigidTransform,
             damping: float, max_step: float = math.inf) -> tuple[np.ndarray, RigidTransform, np.ndarray]:
    """One damped-least-squares IK step of the arm toward the TCP pose X_WG (world frame).

    Returns (q + Δq clipped to the joint limits, X_WT at q, the error e at q): e stacks the rotation
    vector [rad] and the position error [m] from the TCP to X_WG, both in W, and
    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e with J the TCP's spatial-velocity Jacobian in W and λ = ``damping``,
    scaled down so that no joint moves more than ``max_step`` [rad]."""
    from pydrake.multibody.tree import JacobianWrtVariable

    plant, frame, lim = scene.plant, scene.robot.tcp_frame, scene.limits
    pc = scene.set_configuration(X_WB, q, context)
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


def angular_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The largest joint difference between a and b modulo 2π [rad]."""
    d = np.abs((a - b + math.pi) % TWO_PI - math.pi)
    return float(d.max())


class GoalIK:
    """IK for every goal of a scene's task; programs are built on first use and reused.

    Example:
        >>> ik = GoalIK(scene)
        >>> res = ik.solve_goal(0, X_WB, rng)
        >>> res.solutions      # list of arm configurations [rad]
    """

    def __init__(self, scene: Scene, options: IKOptions | None = None):
        self.scene = scene
        self.options = options or IKOptions()
        self.goals = list(scene.task.ordered_goals())
        self._pose: dict[int, _Program] = {}
        self._clear: dict[int, _Program] = {}
        self.warm: dict[int, list[np.ndarray]] = {}
        self._offered: dict[int, tuple[RigidTransform | None, list[np.ndarray]]] = {}
        lim = scene.limits
        self._lo = np.maximum(lim.q_lower, -math.pi)
        self._hi = np.minimum(lim.q_upper, math.pi)
        self.check_torque = "tau" in scene.task.joint_limits

    def _program(self, i: int, clearance: bool) -> _Program:
        cache = self._clear if clearance else self._pose
        if i not in cache:
            cache[i] = _Program(self.scene, self.goals[i], self.options, clearance)
        return cache[i]

    def accepts(self, i: int, X_WB: RigidTransform | None, q: np.ndarray) -> bool:
        """True when q [rad] at base X_WB puts the TCP where goal i's pose-only program aims (inside
        ``tolerance_fraction`` of the goal's tolerance, joint limits): see :meth:`offer`."""
        return self._program(i, False).accepts(X_WB, q)

    def offer(self, i: int, X_WB: RigidTransform | None, answers: list[np.ndarray]) -> None:
        """Hand the next :meth:`solve_goal` of goal i at this base pose configurations [rad] found
        elsewhere (an optimizer's own IK). Those the pose-only program :meth:`accepts`, that are
        distinct and pass :meth:`check` become solutions without a SNOPT solve; when at least one
        does, the search ends there. An offer for another base pose is ignored; it is used once."""
        self._offered[i] = (X_WB, [np.asarray(q, float).copy() for q in answers])

    def forget(self) -> None:
        """Drop the warm starts of earlier calls and any pending offers (a fresh start, e.g. per run)."""
        self.warm.clear()
        self._offered.clear()

    def _take_offered(self, i: int, X_WB: RigidTransform | None, res: GoalIKResult,
                      new: Callable[[np.ndarray], bool]) -> list[np.ndarray]:
        """Judge the pending offer for goal i (see :meth:`offer`): accepted answers go to res; returns
        the offered configurations (warm starts should none be accepted)."""
        X_offer, answers = self._offered.pop(i, (None, []))
        same = X_offer is None if X_WB is None else (X_offer is not None and X_offer.IsNearlyEqualTo(X_WB, 1e-12))
        if not answers or not same:
            return []
        prog = self._program(i, False)
        for q in answers:
            if len(res.solutions) >= self.options.max_solutions:
                break
            if not prog.accepts(X_WB, q) or not new(q):
                continue
            res.pose_found = True
            why, _ = self.check(X_WB, q)
            if not why:
                res.solutions.append(q)
                res.offered += 1
        return answers

    def torque_ok(self, X_WB: RigidTransform | None, q: np.ndarray) -> bool:
        tau = self.scene.gravity_torque(X_WB, q)
        return bool(np.all(np.abs(tau) <= self.scene.limits.tau_max))

    def check(self, X_WB: RigidTransform | None, q: np.ndarray) -> tuple[str, float]:
        """('', d) when q keeps the margin (d = smallest distance, m) and the static torque limits;
        else ('clearance', d) or ('static torque over limit', d)."""
        d = self.scene.min_distance(X_WB, q, influence=self.options.margin + 0.05)
        # The checker's distances are less its padding; the margin is on the true distance.
        padding = max(self.scene.options.env_padding, self.scene.options.self_padding)
        if d + padding < 0.9 * self.options.margin:
            return "clearance", d
        if self.check_torque and not self.torque_ok(X_WB, q):
            return "static torque over limit", d
        return "", d

    def solve_from(self, i: int, X_WB: RigidTransform | None, starts: list[np.ndarray],
                   deadline: float | None = None) -> list[np.ndarray | None]:
        """Pose-only IK for goal i from each arm start [rad] (about 2 ms a solve): per start, the answer
        when it keeps the margin and the static torque limits, else None. SNOPT ends near its start,
        so a start taken from a neighbouring goal's configuration gives a solution close to it."""
        prog = self._program(i, False)
        out: list[np.ndarray | None] = []
        for q0 in starts:
            q = None
            if deadline is None or time.process_time() < deadline:
                q = prog.solve(X_WB, q0)
                if q is not None and self.check(X_WB, q)[0]:
                    q = None
            out.append(q)
        return out

    def solve_goal(self, i: int, X_WB: RigidTransform | None, rng: np.random.Generator,
                   deadline: float | None = None) -> GoalIKResult:
        """Search distinct collision-free IK solutions of goal i at base X_WB.

        Phase 0, the configurations offered for this base (:meth:`offer`): when one is accepted, the
        search ends there. Phase 1, pose-only IK (about 2 ms a solve) from the offered configurations and
        the warm starts of earlier calls for this goal,
        then from uniform random configurations; answers clear of collisions by the margin (and within
        the static torque limits) are kept. Phase 2, only while fewer than ``min_solutions`` were kept:
        the clearance program (about 30 ms a solve) from the colliding answers, closest to free first.
        Stops at ``max_solutions``, after the attempts, at ``time_per_goal`` CPU seconds, or at the
        absolute ``deadline`` (time.process_time())."""
        opt = self.options
        res = GoalIKResult()
        stop = time.process_time() + opt.time_per_goal
        if deadline is not None:
            stop = min(stop, deadline)
        colliding: list[tuple[float, np.ndarray]] = []

        def new(q: np.ndarray) -> bool:
            return not any(angular_distance(q, s) < opt.distinct for s in res.solutions)

        t0 = time.process_time()
        offered = self._take_offered(i, X_WB, res, new)
        res.pose_seconds += time.process_time() - t0
        if res.solutions:
            self.warm[i] = [s.copy() for s in res.solutions]
            return res
        starts = offered + list(self.warm.get(i, []))
        pose_prog = self._program(i, False)

        k = 0
        while k < len(starts) + opt.restarts + (opt.extra_restarts if colliding and not res.solutions else 0):
            k += 1
            if len(res.solutions) >= opt.max_solutions:
                break
            if time.process_time() > stop:
                res.reason = "IK time limit"
                break
            q0 = starts[k - 1] if k - 1 < len(starts) else rng.uniform(self._lo, self._hi)
            t0 = time.process_time()
            q = pose_prog.solve(X_WB, q0)
            res.pose_seconds += time.process_time() - t0
            res.attempts += 1
            if q is None or not new(q):
                continue
            res.pose_found = True
            why, d = self.check(X_WB, q)
            if not why:
                res.solutions.append(q)
            elif why == "clearance":
                colliding.append((d, q))
            else:
                res.reason = why
        if len(res.solutions) < opt.min_solutions and colliding:
            colliding.sort(key=lambda c: -c[0])
            for d, q0 in colliding[: opt.clearance_solves]:
                if len(res.solutions) >= opt.min_solutions or time.process_time() > stop:
                    break
                t0 = time.process_time()
                q = self._program(i, True).solve(X_WB, q0)
                res.clearance_seconds += time.process_time() - t0
                res.clearance_solves += 1
                if q is None or not new(q):
                    continue
                why, _ = self.check(X_WB, q)
                if not why:
                    res.solutions.append(q)
                else:
                    res.reason = why
        if res.solutions:
            res.reason = ""
            self.warm[i] = [s.copy() for s in res.solutions]
        elif not res.pose_found:
            res.reason = res.reason or "no IK solution for the goal pose"
        elif not res.reason or colliding:
            res.reason = "no collision-free IK solution"
        return res
