"""Collision-free motion between consecutive goals, without RRT.

Given a few IK solutions per goal, pick one per goal so that the closed tour (last goal → goal 0 → … →
last goal) is collision-free and as fast as possible:

1. Rank every combination of IK solutions by the exact rest-to-rest straight-line time (a lower bound
   for any path between two configurations under per-joint velocity/acceleration limits).
2. Take the best-ranked combination whose straight edges are all collision-free (edge checks cached).
3. Otherwise, when the caller can solve IK from given starts (``more_solutions``), add IK solutions of
   each goal seeded from its neighbours' configurations: they lie close to the neighbour in joint
   space, so the straight edge to it is short and often free; then step 2 again.
4. Otherwise make the colliding edges of the best-ranked combinations feasible with via
   configurations, cheapest first: one via (the tool's retract poses — the TCP moved back along its
   tool axis, up, or sideways — then samples around the segment), then two vias (a retract of each
   end, or sampled pairs). Repairs are cached per edge, so combinations that share an edge repair
   it once.
5. Smooth each via path of the chosen combination with Drake's KinematicTrajectoryOptimization (KTO)
   warm-started from it, while time remains; a smoothed path replaces the via path when KTO succeeds,
   is faster, and passes a dense re-check (MEASURED.md: KTO from a via comes within ~1% of the
   straight-line bound; 18 of 85 KTO "successes" collided between its clearance samples).
6. Last resorts, when no via repairs an edge: the 2π-shifted versions of the candidates in J1–J3
   (going the other way round often clears the robot's own links; all straight), then KTO from the
   straight line.

Finding vias first and optimizing only the chosen combination keeps the stage's time for feasibility:
KTO costs ~0.1–0.5 s a call, a via search a few ms. Candidate edges are screened with the scene's
coarse edge check and the chosen ones checked at full resolution.

Measured on the 70 tuning tasks (``studies/bench_solver.py``): motion found for 98.3% of the IK-feasible
poses (97.1% without step 6; 90.7% with KTO repairs inside the search and without steps 3 and 6);
more than half of the colliding straight edges collide with the robot itself, not with obstacles. What is left fails in
crowded cells where only a chain of several vias gets through: a 1500-node roadmap found those, in
seconds, so it is not used.

A segment is a list of :class:`Piece` s: straight joint lines or smooth paths (KTO's B-splines), each
timed rest-to-rest by ``drake_bpo.timing``.

Units: rad, s, m. Configurations are arm joint vectors q (J1..Jn).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.trajectories import PiecewisePolynomial

from drake_bpo.ik import dls_step
from drake_bpo.scene import Scene
from drake_bpo.timing import straight_line_time, straight_line_times

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class MotionOptions:
    """Settings of the motion stage.

    Attributes:
        max_combinations: how many IK combinations (in lower-bound order) are tried for repair.
        seeded_starts: per goal and neighbour, how many of the neighbour's configurations seed extra IK
            solutions when no straight combination is free (0: off).
        kto_control_points: control points of a KTO segment.
        kto_clearance_samples: normalized times at which KTO constrains the clearance.
        margin: clearance [m] that KTO keeps (robot–obstacle and robot–robot).
        dense_samples: samples along an optimized path for the dense re-check (plus edge checks
            between consecutive samples at the checker's step).
        retract_distances: distances [m] by which the TCP moves away (see :meth:`MotionPlanner.retracts`)
            to make the retract via configurations of an edge's end points.
        via_samples: random via configurations tried per colliding edge (one-via and two-via search each).
        via_spread: standard deviation [rad] of via samples around the segment's midpoint.
        via_uniform_share: the share of via samples drawn uniformly from the joint box instead.
        two_via_keep: how many one-sided via candidates the two-via search keeps from each end.
        shifted: when via repairs fail, try the 2π-shifted versions of the candidates in J1–J3 (all
            straight) before KTO from the straight line.
        smooth: optimize the via paths of the chosen combination with KTO.
        time_limit: CPU seconds for the whole motion stage of one base pose.
    """

    max_combinations: int = 6
    seeded_starts: int = 3
    kto_control_points: int = 10
    kto_clearance_samples: int = 24
    margin: float = 0.005
    dense_samples: int = 200
    retract_distances: tuple[float, ...] = (0.1, 0.2, 0.35)
    via_samples: int = 200
    via_spread: float = 0.8
    via_uniform_share: float = 0.25
    two_via_keep: int = 12
    shifted: bool = True
    smooth: bool = True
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
    ``segments[k]`` moves from goal k-1 (the last goal for k = 0) to goal k.

    ``repairs`` counts segments per method ('straight', 'via', 'two vias', 'via+kto', 'two vias+kto',
    'kto'); ``seeded_solutions`` is the number of IK solutions added from neighbour seeds."""

    success: bool
    configurations: list[np.ndarray] = field(default_factory=list)
    segments: list[list[Piece]] = field(default_factory=list)
    lower_bound: float = math.inf  # sum of straight-line times of the chosen combination [s]
    reason: str = ""
    repairs: dict[str, int] = field(default_factory=dict)
    edge_checks: int = 0
    seeded_solutions: int = 0


def shift_near(q: np.ndarray, ref: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The 2π-equivalent of q (joint by joint) closest to ref that stays within [lower, upper] [rad]."""
    out = np.array(q, float)
    k = np.round((ref - out) / TWO_PI)
    cand = out + k * TWO_PI
    ok = (cand >= lower) & (cand <= upper)
    out[ok] = cand[ok]
    return out


#: IK for goal i from each of the given arm starts: per start a collision-free solution [rad] or None
MoreSolutions = Callable[[int, list[np.ndarray]], list["np.ndarray | None"]]


class MotionPlanner:
    """Plans the collision-free tour for one base pose (see the module doc)."""

    def __init__(self, scene: Scene, options: MotionOptions | None = None):
        self.scene = scene
        self.options = options or MotionOptions()
        lim = scene.limits
        self.v_max, self.a_max = lim.v_max, lim.a_max
        self.lower, self.upper = lim.q_lower, lim.q_upper
        self._context = scene.diagram.CreateDefaultContext()

    def _time(self, qa: np.ndarray, qb: np.ndarray) -> float:
        return straight_line_time(qa, qb, self.v_max, self.a_max)

    def _path_time(self, qs: list[np.ndarray]) -> float:
        return sum(self._time(qs[i], qs[i + 1]) for i in range(len(qs) - 1))

    # ---- combination search ------------------------------------------------------------------------
    def candidates(self, solutions: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """Per goal, each IK solution and the 2π-shifts of it that bring it nearest to the other goals'
        first solutions (wide joint ranges allow several equivalent configurations)."""
        out = []
        for i, sols in enumerate(solutions):
            cands: list[np.ndarray] = []
            for s in sols:
                for ref in (np.zeros_like(s), *(solutions[j][0] for j in range(len(solutions)) if j != i)):
                    self._add_candidate(cands, shift_near(s, ref, self.lower, self.upper))
            out.append(cands)
        return out

    @staticmethod
    def _add_candidate(cands: list[np.ndarray], q: np.ndarray) -> bool:
        if any(np.allclose(q, c) for c in cands):
            return False
        cands.append(q)
        return True

    def ranked_combinations(self, cands: list[list[np.ndarray]]):
        """Every combination of one candidate per goal, by the tour's straight-line time (ascending):
        yields (lower bound [s], index tuple). Vectorized: 10⁵ combinations rank in ~10 ms."""
        n = len(cands)
        shape = tuple(len(c) for c in cands)
        T = []
        for k in range(n):
            A, B = np.array(cands[k - 1]), np.array(cands[k])
            t = straight_line_times(np.repeat(A, len(B), axis=0), np.tile(B, (len(A), 1)), self.v_max, self.a_max)
            T.append(np.asarray(t).reshape(len(A), len(B)))
        if n == 1:
            total = np.diagonal(T[0]).copy()
        else:
            total = np.zeros(shape)
            for k in range(n):
                view = [1] * n
                view[k - 1], view[k] = shape[k - 1], shape[k]
                total = total + T[k].reshape(view)
        order = np.argsort(total, axis=None, kind="stable")
        flat = total.ravel()
        for i in order:
            yield float(flat[i]), tuple(int(j) for j in np.unravel_index(i, shape))

    def shifted_candidates(self, cands: list[list[np.ndarray]], joints: tuple[int, ...] = (0, 1, 2),
                           max_combinations: int = 200_000) -> int:
        """Add the 2π-shifted versions (within the limits) of each candidate in the first three
        joints: going the other way round at the base, shoulder or elbow often clears the robot's own
        links where the short way hits them (measured: 8 of 18 failing tours of crowded tasks had an
        all-straight free tour among these). Skipped when the tour would have more than
        ``max_combinations`` combinations. Returns how many were added."""
        grown = []
        for c in cands:
            out = list(c)
            for q in c:
                opts = [[q[j] + m * TWO_PI for m in (-1, 0, 1)
                         if self.lower[j] <= q[j] + m * TWO_PI <= self.upper[j]] for j in joints]
                for values in itertools.product(*opts):
                    v = np.array(q, float)
                    v[list(joints)] = values
                    self._add_candidate(out, v)
            grown.append(out)
        if math.prod(len(c) for c in grown) > max_combinations:
            return 0
        added = sum(len(g) - len(c) for g, c in zip(grown, cands))
        for c, g in zip(cands, grown):
            c[:] = g
        return added

    def seed_candidates(self, cands: list[list[np.ndarray]], more_solutions: MoreSolutions,
                        stop: float) -> int:
        """Add, per goal, IK solutions started from its neighbours' first configurations (each shifted
        by 2π toward its seed). Returns how many were added. (Uniform starts here, measured, did not
        help: the neighbour seeds are what makes short free edges.)"""
        n, m = len(cands), self.options.seeded_starts
        added = 0
        originals = [list(c) for c in cands]
        for k in range(n):
            if time.process_time() > stop:
                break
            seeds = [q for j in sorted({(k - 1) % n, (k + 1) % n} - {k}) for q in originals[j][:m]]
            for q, seed in zip(more_solutions(k, seeds), seeds):
                if q is not None:
                    added += self._add_candidate(cands[k], shift_near(q, seed, self.lower, self.upper))
        return added

    def plan(self, X_WB: RigidTransform | None, solutions: list[list[np.ndarray]], rng: np.random.Generator,
             deadline: float | None = None, more_solutions: MoreSolutions | None = None) -> MotionResult:
        """Choose configurations and collision-free segments for the closed tour.

        Args:
            solutions: per goal (task order), collision-free IK solutions [rad].
            deadline: absolute ``time.process_time()`` [s] after which planning gives up.
            more_solutions: IK for goal i from given starts (see the module doc, step 3); optional.
        """
        opt = self.options
        stop = time.process_time() + opt.time_limit
        if deadline is not None:
            stop = min(stop, deadline)
        cands = self.candidates(solutions)
        n = len(cands)
        free_cache: dict[tuple, bool] = {}
        checks = 0
        seeded = 0

        def edge_free(k: int, ia: int, ib: int) -> bool:
            nonlocal checks
            key = (k, ia, ib)
            if key not in free_cache:
                checks += 1
                free_cache[key] = self.scene.edge_free(X_WB, cands[(k - 1) % n][ia], cands[k][ib])
            return free_cache[key]

        def fail(reason: str) -> MotionResult:
            return MotionResult(False, reason=reason, repairs=repairs, edge_checks=checks, seeded_solutions=seeded)

        def straight() -> MotionResult | None:
            # in lower-bound order, so the first all-free combination is the fastest
            for lb, idx in combos:
                if time.process_time() > stop:
                    return None
                if all(edge_free(k, idx[k - 1], idx[k]) for k in range(n)):
                    qs = [cands[k][idx[k]] for k in range(n)]
                    return MotionResult(True, qs, [[Piece(qs[k - 1], qs[k])] for k in range(n)], lb, "",
                                        {"straight": n}, checks, seeded)
            return None

        repairs: dict[str, int] = {}
        combos = self.ranked_combinations(cands)
        if (found := straight()) is not None:
            return found
        if more_solutions is not None and opt.seeded_starts > 0 and time.process_time() < stop:
            seeded = self.seed_candidates(cands, more_solutions, stop)
            if seeded:
                combos = self.ranked_combinations(cands)
                if (found := straight()) is not None:
                    return found
        if time.process_time() > stop:
            return fail("motion time limit")

        # Feasibility first: via repairs of the best few combinations' colliding edges.
        # per edge: its via path, a KTO Piece, None (no via; KTO not tried yet) or False (KTO failed too)
        repaired: dict[tuple, list[np.ndarray] | Piece | None | bool] = {}
        top = list(itertools.islice(self.ranked_combinations(cands), opt.max_combinations))

        for last_resort in (False, True):
            if last_resort and opt.shifted and time.process_time() < stop and self.shifted_candidates(cands):
                combos = self.ranked_combinations(cands)  # indices of the old candidates are kept
                if (found := straight()) is not None:
                    return found
            for lb, idx in top:
                qs = [cands[k][idx[k]] for k in range(n)]
                ways: list[list[np.ndarray] | Piece] = []
                for k in range(n):
                    if time.process_time() > stop:
                        return fail("motion time limit")
                    if edge_free(k, idx[k - 1], idx[k]):
                        ways.append([qs[k - 1], qs[k]])
                        continue
                    key = (k, idx[k - 1], idx[k])
                    if key not in repaired:
                        repaired[key] = self.via_path(X_WB, qs[k - 1], qs[k], rng, stop)
                    if repaired[key] is None and last_resort:
                        path = self.optimize(X_WB, [qs[k - 1], qs[k]])
                        repaired[key] = Piece(qs[k - 1], qs[k], path, "kto") if path is not None else False
                    if not repaired[key]:
                        break
                    ways.append(repaired[key])
                if len(ways) == n:
                    segs = [self.finish(X_WB, w, stop) for w in ways]
                    for pieces in segs:
                        method = pieces[0].method
                        repairs[method] = repairs.get(method, 0) + 1
                    return MotionResult(True, qs, segs, lb, "", repairs, checks, seeded)
        return fail("no collision-free motion found")

    def finish(self, X_WB, way: "list[np.ndarray] | Piece", stop: float) -> list[Piece]:
        """The pieces of one segment: a straight line, a via path smoothed by KTO when that succeeds
        and is faster, or the via path itself (stopping at each via)."""
        if isinstance(way, Piece):
            return [way]
        if len(way) == 2:
            return [Piece(way[0], way[1])]
        name = "via" if len(way) == 3 else "two vias"
        if self.options.smooth and time.process_time() < stop:
            path = self.optimize(X_WB, way, max_duration=self._path_time(way))
            if path is not None:
                return [Piece(way[0], way[-1], path, name + "+kto")]
        return [Piece(way[i], way[i + 1], None, name if i == 0 else "straight") for i in range(len(way) - 1)]

    # ---- via repairs -------------------------------------------------------------------------------
    def via_path(self, X_WB, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator,
                 stop: float) -> list[np.ndarray] | None:
        """[qa, via…, qb] with every straight edge collision-free (one via, else two), or None."""
        ra, rb = self.retracts(X_WB, qa), self.retracts(X_WB, qb)
        via = self.find_via(X_WB, qa, qb, rng, stop, ra + rb)
        if via is not None:
            return [qa, via, qb]
        vias = self.find_two_vias(X_WB, qa, qb, rng, stop, ra, rb)
        if vias is not None:
            return [qa, *vias, qb]
        return None

    #: retract directions: (frame, unit vector) — back along the tool axis first, then up, then sideways
    RETRACT_DIRECTIONS = (("T", (0.0, 0.0, -1.0)), ("W", (0.0, 0.0, 1.0)), ("T", (1.0, 0.0, 0.0)),
                          ("T", (-1.0, 0.0, 0.0)), ("T", (0.0, 1.0, 0.0)), ("T", (0.0, -1.0, 0.0)))

    def retract(self, X_WB, q: np.ndarray, offset_W: np.ndarray, steps: int = 8) -> np.ndarray:
        """A configuration that moves the TCP from its pose at q by ``offset_W`` [m, world frame] with
        its orientation kept: damped-least-squares steps from q (approximate after ``steps``; a via
        needs no precision)."""
        X_WT0 = self.scene.tcp_pose(X_WB, q, self._context)
        target = RigidTransform(X_WT0.rotation(), X_WT0.translation() + np.asarray(offset_W, float))
        qk = np.array(q, float)
        for _ in range(steps):
            q_next, _, e = dls_step(self.scene, self._context, X_WB, qk, target, damping=0.01)
            if np.linalg.norm(e) < 1e-4:
                break
            qk = q_next
        return qk

    def retracts(self, X_WB, q: np.ndarray) -> list[np.ndarray]:
        """Retract configurations of q: the TCP moved back along its tool axis (−z of T), up (+z of
        W), then along ±x and ±y of T, by each of ``retract_distances`` [m], orientation kept. Only
        those that are collision-free and reachable from q by a free straight edge (coarse screen),
        in that order; along one direction, farther ones only after nearer ones passed."""
        R_WT = self.scene.tcp_pose(X_WB, q, self._context).rotation().matrix()
        out = []
        for frame, u in self.RETRACT_DIRECTIONS:
            direction = R_WT @ np.asarray(u) if frame == "T" else np.asarray(u)
            for d in self.options.retract_distances:
                r = self.retract(X_WB, q, d * direction)
                if not (self.scene.collision_free(X_WB, r) and self.scene.edge_free(X_WB, q, r, coarse=True)):
                    break
                out.append(r)
        return out

    def _free_vias(self, X_WB, qa, qb, rng):
        """``via_samples`` via samples for the edge qa → qb (see ``via_spread``), the collision-free ones."""
        for v in self._sample_vias(qa, qb, rng, self.options.via_samples):
            if self.scene.collision_free(X_WB, v):
                yield v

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

    def find_via(self, X_WB, qa, qb, rng, stop, first: list[np.ndarray] = ()) -> np.ndarray | None:
        """A configuration v with qa → v and v → qb both straight and free: the fastest of the first
        three found (the ``first`` candidates, then samples), screened with the coarse edge check and
        confirmed at full resolution."""
        scene = self.scene
        found: list[tuple[float, np.ndarray]] = []

        for v in itertools.chain(first, self._free_vias(X_WB, qa, qb, rng)):
            if time.process_time() > stop or len(found) >= 3:
                break
            if scene.edge_free(X_WB, qa, v, coarse=True) and scene.edge_free(X_WB, v, qb, coarse=True):
                found.append((self._path_time([qa, v, qb]), v))
        for _, v in sorted(found, key=lambda f: f[0]):
            if scene.edge_free(X_WB, qa, v) and scene.edge_free(X_WB, v, qb):
                return v
        return None

    def find_two_vias(self, X_WB, qa, qb, rng, stop, retracts_a: list[np.ndarray] = (),
                      retracts_b: list[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray] | None:
        """Two via configurations v1, v2: qa → v1 → v2 → qb all straight and free. Candidates are the
        retract configurations of qa (for v1) and qb (for v2) and samples; each new candidate is tested
        only against those kept so far (every pair once), with the coarse screen, and the first pair
        found is confirmed at full resolution."""
        scene = self.scene
        from_a: list[np.ndarray] = []
        to_b: list[np.ndarray] = []
        keep = self.options.two_via_keep

        def confirmed(v1, v2) -> bool:
            return scene.edge_free(X_WB, qa, v1) and scene.edge_free(X_WB, v1, v2) and scene.edge_free(X_WB, v2, qb)

        def stream():
            yield from ((v, "a") for v in retracts_a)
            yield from ((v, "b") for v in retracts_b)
            yield from ((v, "ab") for v in self._free_vias(X_WB, qa, qb, rng))

        for v, side in stream():
            if time.process_time() > stop:
                return None
            if "a" in side and len(from_a) < keep and scene.edge_free(X_WB, qa, v, coarse=True):
                for v2 in to_b:
                    if scene.edge_free(X_WB, v, v2, coarse=True) and confirmed(v, v2):
                        return v, v2
                from_a.append(v)
            if "b" in side and len(to_b) < keep and scene.edge_free(X_WB, v, qb, coarse=True):
                for v1 in from_a:
                    if v1 is not v and scene.edge_free(X_WB, v1, v, coarse=True) and confirmed(v1, v):
                        return v1, v
                to_b.append(v)
        return None

    def optimize(self, X_WB, waypoints: list[np.ndarray], max_duration: float | None = None):
        """KTO from qa to qb (first and last waypoint), warm-started from the waypoint polyline, with
        velocity/acceleration bounds, a duration cost and clearance constraints; re-checked densely.
        ``max_duration`` [s] bounds the duration (a smoothed via path must beat the via path).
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
        lb_time = self._path_time(waypoints)  # the polyline's time, stopping at every waypoint
        n_ctrl = max(opt.kto_control_points, 2 * len(waypoints) + 2)  # room to bend at every via
        kto = KinematicTrajectoryOptimization(nq, n_ctrl, spline_order=4)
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
        kto.AddDurationConstraint(0.5 * self._time(qa, qb),
                                  max_duration if max_duration is not None else max(4.0 * lb_time, 1.0))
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
        ctrl0 = [guess_pp.value(s).reshape(nq, 1) for s in np.linspace(0.0, 1.0, n_ctrl)]
        kto.SetInitialGuess(BsplineTrajectory(kto.basis(), ctrl0))
        prog.SetInitialGuess(kto.duration(), max(min(lb_time, max_duration or lb_time), 0.1))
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
