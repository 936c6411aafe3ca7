"""The repairs of a colliding edge, as functions: via paths (:func:`via_path`) and KTO
(:func:`kto_path`), and the edge repairs a search hands its colliding edges to (:class:`ViaRepair`,
:class:`KtoRepair`, each with its budget).

* **Vias.** One via (the tool's retract poses — the TCP moved back along its tool axis, up, or
  sideways, :func:`retracts` — then samples around the segment, :func:`find_via`), else two vias
  (:func:`find_two_vias`); every straight edge of the via path is collision-free. A repaired edge costs
  its via path's time (:func:`path_time`). ~0.1 s per via search that finds nothing (200 samples and
  the two-via search).
* **KTO.** Drake's KinematicTrajectoryOptimization from the straight line (a repair) or from a via path
  (:func:`via_pieces`, the smoothing of a chosen tour's via paths, kept when it is faster), each result
  re-checked densely (MEASURED.md: KTO from a via comes within ~1% of the straight-line bound).

Every choice is deterministic: via samples come from the generator of :class:`RepairKit` (seeded by
the caller, see ``drake_bpo.pipeline.solver``). Units: rad, s, m; configurations are arm joint vectors q
(J1..Jn) at the placed scene's base pose.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np
from pydrake.math import RigidTransform
from pydrake.planning import KinematicTrajectoryOptimization
from pydrake.solvers import SnoptSolver
from pydrake.trajectories import BsplineTrajectory, PiecewisePolynomial

from drake_bpo.pipeline.ik import dls_step_at
from drake_bpo.pipeline.motion.edge_book import Edge, EdgeBook, EdgeRecord
from drake_bpo.pipeline.motion.options import KtoOptions, ViaOptions
from drake_bpo.pipeline.motion.segments import Method, Piece
from drake_bpo.model.robot import Limits, sample_configuration
from drake_bpo.geometry.scene import PlacedScene
from drake_bpo.pipeline.timing import straight_line_time


def path_time(qs: list[np.ndarray], limits: Limits) -> float:
    """The time [s] of the straight path through the configurations qs, at rest at each of them."""
    return sum(straight_line_time(qs[i], qs[i + 1], limits.v_max, limits.a_max) for i in range(len(qs) - 1))


# ---- vias ---------------------------------------------------------------------------------------
#: retract directions: (frame, unit vector) — back along the tool axis first, then up, then sideways
RETRACT_DIRECTIONS = (("T", (0.0, 0.0, -1.0)), ("W", (0.0, 0.0, 1.0)), ("T", (1.0, 0.0, 0.0)),
                      ("T", (-1.0, 0.0, 0.0)), ("T", (0.0, 1.0, 0.0)), ("T", (0.0, -1.0, 0.0)))


def retract(placed: PlacedScene, q: np.ndarray, offset_W: np.ndarray, steps: int = 8) -> np.ndarray:
    """A configuration that moves the TCP from its pose at q by ``offset_W`` [m, world frame] with
    its orientation kept: damped-least-squares steps from q in the scene's context (approximate after
    ``steps``; a via needs no precision)."""
    context = placed.scene.context
    X_WT0 = placed.tcp_pose(q, context)
    target = RigidTransform(X_WT0.rotation(), X_WT0.translation() + np.asarray(offset_W, float))
    qk = np.array(q, float)
    for _ in range(steps):
        q_next, _, e = dls_step_at(placed, context, qk, target, damping=0.01)
        if np.linalg.norm(e) < 1e-4:
            break
        qk = q_next
    return qk


def retracts(placed: PlacedScene, q: np.ndarray, distances: tuple[float, ...]) -> list[np.ndarray]:
    """Retract configurations of q: the TCP moved back along its tool axis (−z of T), up (+z of
    W), then along ±x and ±y of T, by each of ``distances`` [m] (``retract_distances``), orientation
    kept. Only those that are collision-free and reachable from q by a free straight edge (coarse
    screen), in that order; along one direction, farther ones only after nearer ones passed."""
    R_WT = placed.tcp_pose(q, placed.scene.context).rotation().matrix()
    out = []
    for frame, u in RETRACT_DIRECTIONS:
        direction = R_WT @ np.asarray(u) if frame == "T" else np.asarray(u)
        for d in distances:
            r = retract(placed, q, d * direction)
            if not (placed.collision_free(r) and placed.edge_free(q, r, coarse=True)):
                break
            out.append(r)
    return out


def sample_vias(qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, count: int, options: ViaOptions,
                limits: Limits) -> Iterator[np.ndarray]:
    """``count`` via samples for the edge qa → qb: normal around its midpoint (``spread`` [rad]), the
    last ``uniform_share`` of them uniform in the joint box; clipped to the joint limits."""
    mid = 0.5 * (qa + qb)
    n_near = int(round(count * (1.0 - options.uniform_share)))
    for i in range(count):
        if i < n_near:
            v = mid + rng.normal(0.0, options.spread, size=mid.shape)
        else:
            v = sample_configuration(rng, limits.q_lower, limits.q_upper)
        yield np.clip(v, limits.q_lower, limits.q_upper)


def free_vias(placed: PlacedScene, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator,
              options: ViaOptions) -> Iterator[np.ndarray]:
    """The collision-free ones of ``samples`` via samples for the edge qa → qb (:func:`sample_vias`)."""
    for v in sample_vias(qa, qb, rng, options.samples, options, placed.scene.limits):
        if placed.collision_free(v):
            yield v


def find_via(placed: PlacedScene, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, stop: float,
             options: ViaOptions, first: list[np.ndarray] = ()) -> np.ndarray | None:
    """A configuration v with qa → v and v → qb both straight and free: the fastest of the first
    three found (the ``first`` candidates, then samples), screened with the coarse edge check and
    confirmed at full resolution; None when none is found before the CPU time ``stop`` [s]."""
    found: list[tuple[float, np.ndarray]] = []
    limits = placed.scene.limits
    for v in itertools.chain(first, free_vias(placed, qa, qb, rng, options)):
        if time.process_time() > stop or len(found) >= 3:
            break
        if placed.edge_free(qa, v, coarse=True) and placed.edge_free(v, qb, coarse=True):
            found.append((path_time([qa, v, qb], limits), v))
    for _, v in sorted(found, key=lambda f: f[0]):
        if placed.edge_free(qa, v, screened=True) and placed.edge_free(v, qb, screened=True):
            return v
    return None


def find_two_vias(placed: PlacedScene, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, stop: float,
                  options: ViaOptions, retracts_a: list[np.ndarray] = (),
                  retracts_b: list[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray] | None:
    """Two via configurations v1, v2: qa → v1 → v2 → qb all straight and free. Candidates are the
    retract configurations of qa (for v1) and qb (for v2) and samples; each new candidate is tested
    only against those kept so far (every pair once, at most ``two_via_keep`` from each end), with the
    coarse screen, and the first pair found is confirmed at full resolution."""
    from_a: list[np.ndarray] = []
    to_b: list[np.ndarray] = []
    keep = options.two_via_keep

    def confirmed(v1, v2) -> bool:
        return placed.edge_free(qa, v1) and placed.edge_free(v1, v2) and placed.edge_free(v2, qb)

    def stream():
        yield from ((v, "a") for v in retracts_a)
        yield from ((v, "b") for v in retracts_b)
        yield from ((v, "ab") for v in free_vias(placed, qa, qb, rng, options))

    for v, side in stream():
        if time.process_time() > stop:
            return None
        if "a" in side and len(from_a) < keep and placed.edge_free(qa, v, coarse=True):
            for v2 in to_b:
                if placed.edge_free(v, v2, coarse=True) and confirmed(v, v2):
                    return v, v2
            from_a.append(v)
        if "b" in side and len(to_b) < keep and placed.edge_free(v, qb, coarse=True):
            for v1 in from_a:
                if v1 is not v and placed.edge_free(v1, v, coarse=True) and confirmed(v1, v):
                    return v1, v
            to_b.append(v)
    return None


def via_path(placed: PlacedScene, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator, stop: float,
             options: ViaOptions) -> list[np.ndarray] | None:
    """[qa, via…, qb] with every straight edge collision-free (one via, else two), or None."""
    distances = options.retract_distances
    ra, rb = retracts(placed, qa, distances), retracts(placed, qb, distances)
    via = find_via(placed, qa, qb, rng, stop, options, ra + rb)
    if via is not None:
        return [qa, via, qb]
    vias = find_two_vias(placed, qa, qb, rng, stop, options, ra, rb)
    if vias is not None:
        return [qa, *vias, qb]
    return None


# ---- KTO ----------------------------------------------------------------------------------------
def kto_path(placed: PlacedScene, waypoints: list[np.ndarray], options: KtoOptions,
             max_duration: float | None = None) -> BsplineTrajectory | None:
    """KTO from qa to qb (first and last waypoint), warm-started from the waypoint polyline, with
    velocity/acceleration bounds, a duration cost and clearance constraints; re-checked densely.
    ``max_duration`` [s] bounds the duration (a smoothed via path must beat the via path).
    Returns the path q(s), s ∈ [0, 1], as a BsplineTrajectory over the arm joints, or None."""
    scene = placed.scene
    kto, prog = _kto_program(placed, waypoints, options, max_duration)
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
    return path if _densely_free(placed, path, waypoints[0], waypoints[-1], options.dense_samples) else None


def _kto_program(placed: PlacedScene, waypoints: list[np.ndarray], options: KtoOptions,
                 max_duration: float | None) -> tuple[KinematicTrajectoryOptimization, object]:
    """KTO's problem for :func:`kto_path` (over the plant's positions, the base's held at the placed
    pose) and its mathematical program, with the initial guess set."""
    scene, opt = placed.scene, options
    lim = scene.limits
    plant = scene.plant
    nq = plant.num_positions()
    qa, qb = waypoints[0], waypoints[-1]
    full = [placed.full_q(w) for w in waypoints]
    lb_time = path_time(waypoints, lim)  # the polyline's time, stopping at every waypoint
    n_ctrl = max(opt.control_points, 2 * len(waypoints) + 2)  # room to bend at every via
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
    vmax[scene.arm_v_index] = lim.v_max
    amax[scene.arm_v_index] = lim.a_max
    kto.AddVelocityBounds(-vmax, vmax)
    kto.AddAccelerationBounds(-amax, amax)
    kto.AddDurationConstraint(0.5 * straight_line_time(qa, qb, lim.v_max, lim.a_max),
                              max_duration if max_duration is not None else max(4.0 * lb_time, 1.0))
    kto.AddPathPositionConstraint(full[0], full[0], 0.0)
    kto.AddPathPositionConstraint(full[-1], full[-1], 1.0)
    # No zero path-velocity at the ends: Toppra makes the motion rest-to-rest through ṡ, and a path
    # whose dq/ds vanishes at an end point is degenerate for it.
    # One constraint per scene, in its context: building one (or a context) visits every pair of
    # obstacles, per call.
    collision = scene.minimum_distance_constraint(scene.options.margin + opt.margin_share, 0.05)
    for s in np.linspace(0.0, 1.0, opt.clearance_samples)[1:-1]:
        kto.AddPathPositionConstraint(collision, float(s))
    # Warm start: the polyline through the waypoints, as control points.
    s_way = np.linspace(0.0, 1.0, len(full))
    guess_pp = PiecewisePolynomial.FirstOrderHold(s_way, np.array(full).T)
    ctrl0 = [guess_pp.value(s).reshape(nq, 1) for s in np.linspace(0.0, 1.0, n_ctrl)]
    kto.SetInitialGuess(BsplineTrajectory(kto.basis(), ctrl0))
    prog.SetInitialGuess(kto.duration(), max(min(lb_time, max_duration or lb_time), 0.1))
    return kto, prog


def _densely_free(placed: PlacedScene, path: BsplineTrajectory, qa: np.ndarray, qb: np.ndarray,
                  samples: int) -> bool:
    """True when the path starts at qa and ends at qb (1e-6 rad) and the straight edges between
    ``samples`` points along it are collision-free (the dense re-check)."""
    ss = np.linspace(0.0, 1.0, samples)
    arm = np.array([path.value(s).ravel() for s in ss])
    if np.abs(arm[0] - qa).max() > 1e-6 or np.abs(arm[-1] - qb).max() > 1e-6:
        return False
    for k in range(len(arm) - 1):
        if not placed.edge_free(arm[k], arm[k + 1]):
            return False
    return True


def via_pieces(placed: PlacedScene, way: list[np.ndarray], stop: float, kto: KtoOptions | None) -> list[Piece]:
    """The pieces of a via path ``way`` = [qa, via…, qb]: one path smoothed by KTO (``kto``; None: no
    smoothing) when KTO succeeds before the CPU time ``stop`` [s] and is faster, else the via path
    itself (straight pieces, stopping at each via). A smoothed path keeps the via path as its
    fallback."""
    vias = len(way) - 2
    straight = [Piece(way[i], way[i + 1], None, Method.of_vias(vias) if i == 0 else Method.STRAIGHT)
                for i in range(len(way) - 1)]
    if kto is not None and time.process_time() < stop:
        path = kto_path(placed, way, kto, max_duration=path_time(way, placed.scene.limits))
        if path is not None:
            return [Piece(way[0], way[-1], path, Method.of_vias(vias, smoothed=True), tuple(straight))]
    return straight


# ---- the edge repairs a search uses -------------------------------------------------------------
@dataclass(frozen=True)
class RepairKit:
    """What the repairs at one base pose work with: the placed scene, the via search's and KTO's
    settings, the via samples' random numbers (seeded by the caller) and the CPU stop time [s]
    (``time.process_time()``; inf: none)."""

    placed: PlacedScene
    vias: ViaOptions
    kto: KtoOptions
    rng: np.random.Generator
    stop: float

    @property
    def limits(self) -> Limits:
        """The arm's joint limits (q [rad], v [rad/s], a [rad/s²])."""
        return self.placed.scene.limits

    def in_time(self) -> bool:
        """True while the stop time has not come."""
        return time.process_time() < self.stop


@dataclass
class EdgeRepair:
    """A repair a search tries on the colliding edges it meets (``drake_bpo.pipeline.motion.searches``): on edges
    in the :attr:`tries` states only (the search first lets those cost their straight-line time again),
    at most ``budget`` times. Calling it sets the edge's record and returns the edge's new cost [s]."""

    kit: RepairKit
    budget: int
    #: the edge states this repair is tried on
    tries = ()

    def __call__(self, book: EdgeBook, a: int, i: int, b: int, j: int) -> float:
        """Try to repair the edge: its new cost [s], inf when it cannot be used (not in a state this
        repair tries, no repair left, or the repair failed)."""
        rec = book.record(a, i, b, j)
        if rec.state not in self.tries or self.budget <= 0:
            return math.inf
        self.budget -= 1
        qa, qb = book.ends(a, i, b, j)
        return self.fix(rec, qa, qb)

    def fix(self, rec: EdgeRecord, qa: np.ndarray, qb: np.ndarray) -> float:
        """Repair the edge qa → qb (from its lower goal): set ``rec`` and return the cost [s]."""
        raise NotImplementedError


class ViaRepair(EdgeRepair):
    """A via search (:func:`via_path`) on colliding edges none was tried on; a failed one is NO_VIA."""

    tries = (Edge.COLLIDING,)

    def fix(self, rec: EdgeRecord, qa: np.ndarray, qb: np.ndarray) -> float:
        kit = self.kit
        way = via_path(kit.placed, qa, qb, kit.rng, kit.stop, kit.vias)
        if way is None:
            rec.state = Edge.NO_VIA
            return math.inf
        rec.state, rec.repair = Edge.VIA, way
        return path_time(way, kit.limits)


class KtoRepair(EdgeRepair):
    """KTO from the straight line (:func:`kto_path`) on colliding edges, also those whose via search
    failed; a failed one is FAILED. A KTO edge costs its straight-line time (its lower bound)."""

    tries = (Edge.COLLIDING, Edge.NO_VIA)

    def fix(self, rec: EdgeRecord, qa: np.ndarray, qb: np.ndarray) -> float:
        kit = self.kit
        path = kto_path(kit.placed, [qa, qb], kit.kto)
        if path is None:
            rec.state = Edge.FAILED
            return math.inf
        rec.state, rec.repair = Edge.KTO, Piece(qa, qb, path, Method.KTO)
        return straight_line_time(qa, qb, kit.limits.v_max, kit.limits.a_max)
