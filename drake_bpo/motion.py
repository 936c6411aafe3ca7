"""Collision-free motion between consecutive goals, without RRT.

Given a few IK solutions per goal, pick one per goal so that the closed tour (last goal → goal 0 → … →
last goal) is collision-free and as fast as possible:

1. Rank every combination of IK solutions by the exact rest-to-rest straight-line time (a lower bound
   for any path between two configurations under per-joint velocity/acceleration limits).
2. Take the best-ranked combination whose straight edges are all collision-free (edge checks cached).
3. Otherwise repair the colliding edges of the best-ranked combinations, in lower-bound order, with
   (a) a collision-free via configuration, then Drake's KinematicTrajectoryOptimization (KTO)
   warm-started from the via path; (b) the via path itself (stopping at the via point) when KTO fails;
   (c) two via configurations, smoothed likewise; (d) KTO from the straight line. Repairs are cached per
   edge, so combinations that share an edge repair it once. (MEASURED.md: a via point is found in
   ~9 ms for 94% of colliding edges, and KTO from it in ~36 ms comes within ~1% of the straight-line
   bound; KTO from the straight line succeeds less often and costs ~0.1 s.) Every optimized segment is re-checked densely before it is
   accepted (MEASURED.md: 18 of 85 KTO "successes" collided between its clearance samples).

A segment is a list of :class:`Piece` s: straight joint lines or smooth paths (KTO's B-splines), each
timed rest-to-rest by ``drake_bpo.timing``. Combinations are ranked by the exact synchronized
straight-line time, which is what a combination costs when its straight edges are free.

Units: rad, s. Configurations are arm joint vectors q (J1..Jn).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from drake_bpo.scene import Scene
from drake_bpo.timing import straight_line_time

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class MotionOptions:
    """Settings of the motion stage.

    Attributes:
        max_combinations: how many IK combinations (in lower-bound order) are tried for repair.
        kto_control_points: control points of a KTO segment.
        kto_clearance_samples: normalized times at which KTO constrains the clearance.
        margin: clearance [m] that KTO keeps (robot–obstacle and robot–robot).
        dense_samples: samples along an optimized path for the dense re-check (plus edge checks
            between consecutive samples at the checker's step).
        via_samples: random via configurations tried per colliding edge.
        via_spread: standard deviation [rad] of via samples around the segment's midpoint.
        via_uniform_share: the share of via samples drawn uniformly from the joint box instead.
        two_via_keep: how many one-sided via candidates the two-via search keeps from each end.
        time_limit: CPU seconds for the whole motion stage of one base pose.
    """

    max_combinations: int = 3
    kto_control_points: int = 10
    kto_clearance_samples: int = 24
    margin: float = 0.005
    dense_samples: int = 200
    via_samples: int = 200
    via_spread: float = 0.8
    via_uniform_share: float = 0.25
    two_via_keep: int = 12
    time_limit: float = 2.0


@dataclass
class Piece:
    """One rest-to-rest piece of motion: a straight line (``path`` None) or a smooth path q(s),
    s ∈ [0, 1], as a pydrake trajectory (a B-spline) in arm joint space [rad]."""

    q_start: np.ndarray
    q_end: np.ndarray
    path: object | None = None
    method: str = "straight"


@dataclass
class MotionResult:
    """The chosen configuration per goal (task order) and the pieces of each cycle segment:
    ``segments[k]`` moves from goal k-1 (the last goal for k = 0) to goal k."""

    success: bool
    configurations: list[np.ndarray] = field(default_factory=list)
    segments: list[list[Piece]] = field(default_factory=list)
    lower_bound: float = math.inf  # sum of straight-line times of the chosen combination [s]
    reason: str = ""
    repairs: dict[str, int] = field(default_factory=dict)
    edge_checks: int = 0


def shift_near(q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 2π-equivalent of q (joint by joint) closest to ref that stays within [lower, upper] [rad]."""
    out = np.array(q, float)
    k = np.round((ref - out) / TWO_PI)
    cand = out + k * TWO_PI
    ok = (cand >= lower) & (cand <= upper)
    out[ok] = cand[ok]
    return out


class MotionPlanner:
    """Plans the collision-free tour for one base pose (see the module doc)."""

    def __init__(self, scene: Scene, options: MotionOptions | None = None):
        self.scene = scene
        self.options = options or MotionOptions()
        lim = scene.limits
        self.v_max, self.a_max = lim.v_max, lim.a_max
        self.lower, self.upper = lim.q_lower, lim.q_upper

    # ---- combination search ------------------------------------------------------------------------
    def candidates(self, solutions: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """Per goal, each IK solution and the 2π-shifts of it that bring it nearest to the other goals'
        first solutions (wide joint ranges allow several equivalent configurations)."""
        out = []
        for i, sols in enumerate(solutions):
            cands: list[np.ndarray] = []
            for s in sols:
                for ref in (np.zeros_like(s), *(solutions[j][0] for j in range(len(solutions)) if j != i)):
                    c = shift_near(s, ref, self.lower, self.upper)
                    if not any(np.allclose(c, d) for d in cands):
                        cands.append(c)
            out.append(cands)
        return out

    def ranked_combinations(self, cands: list[list[np.ndarray]]) -> list[tuple[float, tuple[int, ...]]]:
        n = len(cands)
        # Straight-line time between every candidate of goal k-1 and of goal k.
        times = []
        for k in range(n):
            a, b = cands[k - 1], cands[k]
            times.append(np.array([[straight_line_time(qa, qb, self.v_max, self.a_max) for qb in b] for qa in a]))
        combos = []
        for idx in itertools.product(*(range(len(c)) for c in cands)):
            combos.append((sum(times[k][idx[k - 1], idx[k]] for k in range(n)), idx))
        combos.sort(key=lambda c: c[0])
        return combos

    def plan(self, X_WB: RigidTransform | None, solutions: list[list[np.ndarray]], rng: np.random.Generator,
             deadline: float | None = None) -> MotionResult:
        """Choose configurations and collision-free segments for the closed tour."""
        opt = self.options
        stop = time.process_time() + opt.time_limit
        if deadline is not None:
            stop = min(stop, deadline)
        cands = self.candidates(solutions)
        combos = self.ranked_combinations(cands)
        n = len(cands)
        free_cache: dict[tuple, bool] = {}
        checks = 0

        def edge_free(k: int, ia: int, ib: int) -> bool:
            nonlocal checks
            key = (k, ia, ib)
            if key not in free_cache:
                checks += 1
                free_cache[key] = self.scene.edge_free(X_WB, cands[(k - 1) % n][ia], cands[k][ib])
            return free_cache[key]

        # 1. the fastest all-straight combination (in lower-bound order, so the first hit is optimal)
        for lb, idx in combos:
            if time.process_time() > stop:
                break
            if all(edge_free(k, idx[k - 1], idx[k]) for k in range(n)):
                qs = [cands[k][idx[k]] for k in range(n)]
                segs = [[Piece(qs[k - 1], qs[k])] for k in range(n)]
                return MotionResult(True, qs, segs, lb, "", {"straight": n}, checks)
        # 2. repair the colliding edges of the best few combinations
        repairs: dict[str, int] = {}
        repaired: dict[tuple, list[Piece] | None] = {}
        for lb, idx in combos[: opt.max_combinations]:
            qs = [cands[k][idx[k]] for k in range(n)]
            segs: list[list[Piece]] = []
            for k in range(n):
                if time.process_time() > stop:
                    return MotionResult(False, reason="motion time limit", repairs=repairs, edge_checks=checks)
                if edge_free(k, idx[k - 1], idx[k]):
                    segs.append([Piece(qs[k - 1], qs[k])])
                    continue
                key = (k, idx[k - 1], idx[k])
                if key not in repaired:
                    repaired[key] = self.repair(X_WB, qs[k - 1], qs[k], rng, stop)
                pieces = repaired[key]
                if pieces is None:
                    break
                repairs[pieces[0].method] = repairs.get(pieces[0].method, 0) + 1
                segs.append(pieces)
            if len(segs) == n:
                return MotionResult(True, qs, segs, lb, "", repairs, checks)
        return MotionResult(False, reason="no collision-free motion found", repairs=repairs, edge_checks=checks)

    # ---- repairs -----------------------------------------------------------------------------------
    def repair(self, X_WB, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, stop: float) -> list[Piece] | None:
        """A collision-free replacement for the colliding straight segment qa → qb, or None.

        Cheapest first: a via configuration (a few ms) and KTO warm-started from the via path (tens of
        ms, and close to the straight-line time), or the via path itself when KTO fails; then two via
        configurations (likewise smoothed by KTO when it can); KTO from the straight line last (it
        succeeds less often and can take a second)."""
        via = self.find_via(X_WB, qa, qb, rng, stop)
        if via is not None:
            path = self.optimize(X_WB, [qa, via, qb])
            if path is not None:
                return [Piece(qa, qb, path, "via+kto")]
            return [Piece(qa, via, None, "via"), Piece(via, qb)]
        vias = self.find_two_vias(X_WB, qa, qb, rng, stop)
        if vias is not None:
            v1, v2 = vias
            path = self.optimize(X_WB, [qa, v1, v2, qb])
            if path is not None:
                return [Piece(qa, qb, path, "two vias+kto")]
            return [Piece(qa, v1, None, "two vias"), Piece(v1, v2), Piece(v2, qb)]
        if time.process_time() < stop:
            path = self.optimize(X_WB, [qa, qb])
            if path is not None:
                return [Piece(qa, qb, path, "kto")]
        return None

    def _sample_vias(self, qa, qb, rng, count):
        mid = 0.5 * (qa + qb)
        lo, hi = np.maximum(self.lower, -math.pi), np.minimum(self.upper, math.pi)
        n_near = int(round(count * (1.0 - self.options.via_uniform_share)))
        for i in range(count):
            if i < n_near:
                v = mid + rng.normal(0.0, self.options.via_spread, size=mid.shape)
            else:
                v = rng.uniform(lo, hi)
            yield np.clip(v, self.lower, self.upper)

    def find_via(self, X_WB, qa, qb, rng, stop) -> np.ndarray | None:
        """A configuration v with qa → v and v → qb both straight and free; the fastest of a few."""
        best, best_t = None, math.inf
        found = 0
        for v in self._sample_vias(qa, qb, rng, self.options.via_samples):
            if time.process_time() > stop:
                break
            if not self.scene.collision_free(X_WB, v):
                continue
            t = straight_line_time(qa, v, self.v_max, self.a_max) + straight_line_time(v, qb, self.v_max, self.a_max)
            if t >= best_t:
                continue
            if self.scene.edge_free(X_WB, qa, v) and self.scene.edge_free(X_WB, v, qb):
                best, best_t = v, t
                found += 1
                if found >= 3:
                    break
        return best

    def find_two_vias(self, X_WB, qa, qb, rng, stop) -> tuple[np.ndarray, np.ndarray] | None:
        """Two via configurations v1, v2: qa → v1 → v2 → qb all straight and free. Each new sample is
        checked only against the samples kept so far (every pair is tested once)."""
        from_a: list[np.ndarray] = []
        to_b: list[np.ndarray] = []
        for v in self._sample_vias(qa, qb, rng, self.options.via_samples):
            if time.process_time() > stop:
                return None
            if not self.scene.collision_free(X_WB, v):
                continue
            if len(from_a) < self.options.two_via_keep and self.scene.edge_free(X_WB, qa, v):
                for v2 in to_b:
                    if self.scene.edge_free(X_WB, v, v2):
                        return v, v2
                from_a.append(v)
            if len(to_b) < self.options.two_via_keep and self.scene.edge_free(X_WB, v, qb):
                for v1 in from_a:
                    if v1 is not v and self.scene.edge_free(X_WB, v1, v):
                        return v1, v
                to_b.append(v)
        return None

    def optimize(self, X_WB, waypoints: list[np.ndarray]):
        """KTO from qa to qb (first and last waypoint), warm-started from the waypoint polyline, with
        velocity/acceleration bounds, a duration cost and clearance constraints; re-checked densely.
        Returns the path q(s), s ∈ [0, 1], as a BsplineTrajectory over the arm joints, or None."""
        from pydrake.planning import KinematicTrajectoryOptimization
        from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint
        from pydrake.solvers import SnoptSolver
        from pydrake.trajectories import BsplineTrajectory

        scene, opt = self.scene, self.options
        plant = scene.plant
        nq = plant.num_positions()
        qa, qb = waypoints[0], waypoints[-1]
        full = [scene.full_q(X_WB, w) for w in waypoints]
        lb_time = sum(straight_line_time(waypoints[i], waypoints[i + 1], self.v_max, self.a_max)
                      for i in range(len(waypoints) - 1))
        kto = KinematicTrajectoryOptimization(nq, opt.kto_control_points, spline_order=4)
        prog = kto.get_mutable_prog()
        kto.AddDurationCost(1.0)
        lo = plant.GetPositionLowerLimits().copy()
        hi = plant.GetPositionUpperLimits().copy()
        lo[scene.base_q_index] = full[0][scene.base_q_index]
        hi[scene.base_q_index] = full[0][scene.base_q_index]
        kto.AddPositionBounds(lo, hi)
        vmax = np.full(nq, 1e-6)
        amax = np.full(nq, 1e-6)
        vmax[scene.arm_v_index] = self.v_max
        amax[scene.arm_v_index] = self.a_max
        kto.AddVelocityBounds(-vmax, vmax)
        kto.AddAccelerationBounds(-amax, amax)
        kto.AddDurationConstraint(0.5 * lb_time, max(4.0 * lb_time, 1.0))
        kto.AddPathPositionConstraint(full[0], full[0], 0.0)
        kto.AddPathPositionConstraint(full[-1], full[-1], 1.0)
        # No zero path-velocity at the ends: Toppra makes the motion rest-to-rest through ṡ, and a path
        # whose dq/ds vanishes at an end point is degenerate for it.
        context = scene.diagram.CreateDefaultContext()
        pc = scene.plant_context(context)
        collision = MinimumDistanceLowerBoundConstraint(plant, opt.margin, pc, None, 0.05)
        for s in np.linspace(0.0, 1.0, opt.kto_clearance_samples)[1:-1]:
            kto.AddPathPositionConstraint(collision, float(s))
        # Warm start: the polyline through the waypoints, as control points.
        s_way = np.linspace(0.0, 1.0, len(full))
        guess_pp = PiecewisePolynomial.FirstOrderHold(s_way, np.array(full).T)
        ctrl0 = [guess_pp.value(s).reshape(nq, 1) for s in np.linspace(0.0, 1.0, opt.kto_control_points)]
        kto.SetInitialGuess(BsplineTrajectory(kto.basis(), ctrl0))
        prog.SetInitialGuess(kto.duration(), max(lb_time, 0.1))
        solver = SnoptSolver()
        prog.SetSolverOption(solver.solver_id(), "Major iterations limit", 60)
        try:
            result = solver.Solve(prog)
        except RuntimeError:
            return None
        if not result.is_success():
            return None
        # The path q(s), s in [0, 1]: KTO's own B-spline (C2, so Toppra sees its true curvature),
        # restricted to the arm's joints.
        ctrl = np.asarray(result.GetSolution(kto.control_points()))
        path = BsplineTrajectory(kto.basis(), [ctrl[scene.arm_q_index, k].reshape(-1, 1)
                                               for k in range(ctrl.shape[1])])
        ss = np.linspace(0.0, 1.0, opt.dense_samples)
        arm = np.array([path.value(s).ravel() for s in ss])
        if np.abs(arm[0] - qa).max() > 1e-6 or np.abs(arm[-1] - qb).max() > 1e-6:
            return None
        for k in range(len(arm) - 1):
            if not scene.edge_free(X_WB, arm[k], arm[k + 1]):
                return None
        return path
