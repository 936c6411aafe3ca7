"""Time-optimal, rest-to-rest timing of joint-space paths, and the sampled cycle trajectory.

Four layers:

* :func:`straight_line_time` / :func:`straight_line_times`: the exact minimum time [s] of the straight
  joint segment q_a → q_b from rest to rest under per-joint velocity and acceleration limits (closed
  form, numpy only; cheap enough to rank thousands of IK combinations).
* Timed segments (:class:`TimedSegment`): a joint trajectory on [0, duration] with exact (analytic)
  q [rad], dq [rad/s], ddq [rad/s²]. :func:`time_straight` gives the analytic synchronized
  trapezoid/triangle profile; :func:`time_path` runs Drake's Toppra on any path (optionally with joint
  torque limits); :func:`time_segment` picks the analytic profile for a straight segment when it is
  provably optimal and falls back to Toppra otherwise.
* :func:`sample_cycle`: the closed tour through the goals, with a dwell at rest at each goal, sampled at
  the task's time step: the trajectory of a solution file and its cost J (cycle time) [s].
* :func:`time_plan`: the timing policy of the solver's ``timing`` stage for a planned tour
  (``drake_bpo.pipeline.motion.MotionResult``): straight pieces by :func:`time_segment`, smooth ones by
  :func:`time_smooth_path` (Toppra against slightly scaled limits until the samples respect the true
  ones), then :func:`sample_cycle` with the dwells aligned to the time step.

Frames and configurations: arm joint vectors q are J1..Jn of the robot [rad]; the base pose X_WB is the
robot's base frame B in world W, bound once per evaluation in the placed scene that every function here
takes (``drake_bpo.geometry.scene.PlacedScene``, ``scene.at(X_WB)``). Toppra works over the scene plant's whole
position vector (virtual base joints + arm), with the base coordinates held constant
(:meth:`PlacedScene.full_q`).

Toppra accuracy and cost (Drake 1.58, 2-core machine, this robot; s = joint-space chord length):

* straight paths: Toppra's time exceeds the analytic optimum by ~5e-5 (relative) with 50 uniform
  gridpoints, 1.3e-5 with 100, 3e-6 with 200 (error ∝ 1/N²; never below the optimum);
* curved paths (3-waypoint splines, ~8 rad): +1% with 50, +0.6% with 100, +0.3% with 200 gridpoints
  relative to 2000 (∝ 1/N, conservative); sampled |ddq| stays within 1e-4 of a_max thanks to the
  end refinement (:func:`_refine_end`), without it up to +13% in the final interval;
* cost ~0.15–0.3 ms per gridpoint (≈ 8–20 ms for 60 points, 25–45 ms for 110, 45–90 ms for 210),
  torque limits add ~25%. The default grid (0.04 rad spacing, 50–200 points, + 10 end points) gives
  ~1e-5 on straight and ~0.3% on curved paths at 30–50 ms per call.

Importing this module loads numpy only; pydrake is imported when a Toppra or dynamics function runs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_bpo.console import quiet_drake

if TYPE_CHECKING:  # pragma: no cover
    from pydrake.trajectories import Trajectory

    from drake_bpo.model.robot import Limits
    from drake_bpo.geometry.scene import PlacedScene

#: Velocity [rad/s or m/s] and acceleration [rad/s² or m/s²] bound given to Toppra for the virtual base
#: coordinates (they do not move along a path, so the bound never binds; Toppra wants finite numbers).
BASE_KINEMATIC_BOUND = 1e3
#: Generalized-force bound [N or N·m] given to Toppra for the virtual base coordinates: they carry the
#: robot's weight and reaction moments, which no base actuator has to provide.
BASE_TORQUE_BOUND = 1e7
#: Default spacing [rad of joint-space arc length] of Toppra's gridpoints (see :func:`toppra_gridpoints`).
DEFAULT_GRID_STEP = 0.04
#: Default minimum and maximum number of Toppra gridpoints.
DEFAULT_MIN_GRIDPOINTS = 50
DEFAULT_MAX_GRIDPOINTS = 200
#: Sample spacing [s] at which the analytic profile's inverse-dynamics torques are checked.
TORQUE_CHECK_STEP = 0.01
#: The torque check screens every this many of its samples first (every 50 ms, and the phase switches
#: and the end always); see :func:`within_torque_limits`.
TORQUE_SCREEN_EVERY = 5
#: The screen accepts a segment whose screened torques all stay within this share of tau_max.
TORQUE_SCREEN_SHARE = 0.8


# ==== straight segments: closed form =================================================================

def _check_kinematic_limits(v_max: np.ndarray, a_max: np.ndarray) -> None:
    if np.any(~(v_max > 0)):
        raise ValueError(f"velocity limits must be > 0 (may be inf), got {v_max}")
    if np.any(~(a_max > 0)) or not np.all(np.isfinite(a_max)):
        raise ValueError(f"acceleration limits must be finite and > 0, got {a_max}")


def _unit_profile(dist: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> tuple[np.ndarray, ...]:
    """The synchronized rest-to-rest profile of the path parameter u ∈ [0, 1] for straight segments.

    Args:
        dist: |q_b − q_a| per joint, shape (m, n) [rad].
        v_max, a_max: per-joint limits, shape (n,) [rad/s, rad/s²].

    Returns:
        (A, Vp, t_acc, t_cruise, T), each shape (m,): the path acceleration A = min_i a_i/d_i [1/s²],
        the peak path speed Vp = min(min_i v_i/d_i, √A) [1/s], the acceleration (= deceleration) phase
        t_acc [s], the cruise phase t_cruise [s] (0 for a triangle) and the duration T [s]. Zero-length
        segments get A = inf, Vp = inf and all times 0.
    """
    moving = dist > 0
    with np.errstate(divide="ignore"):
        A = np.where(moving, a_max / np.where(moving, dist, 1.0), np.inf).min(axis=1)
        V = np.where(moving, v_max / np.where(moving, dist, 1.0), np.inf).min(axis=1)
    still = ~np.isfinite(A)
    A_ = np.where(still, 1.0, A)
    cruise = V * V < A_  # the velocity limit is reached before half way: trapezoid
    Vp = np.where(cruise, V, np.sqrt(A_))
    t_acc = Vp / A_
    t_cruise = np.where(cruise, np.maximum(1.0 - Vp * Vp / A_, 0.0) / Vp, 0.0)
    T = 2.0 * t_acc + t_cruise
    zero = np.zeros_like(T)
    return (A, np.where(still, np.inf, Vp), np.where(still, zero, t_acc), np.where(still, zero, t_cruise),
            np.where(still, zero, T))


def straight_line_times(Qa: np.ndarray, Qb: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> np.ndarray:
    """Minimum rest-to-rest times [s] of many straight joint segments Qa[i] → Qb[i] at once.

    Args:
        Qa, Qb: start and end configurations, shape (m, n) (or (n,)) [rad].
        v_max: per-joint velocity limits, shape (n,) [rad/s] (inf allowed).
        a_max: per-joint acceleration limits, shape (n,) [rad/s²] (finite).

    Returns:
        shape (m,) (a 0-d array for 1-d inputs): see :func:`straight_line_time`.
    """
    Qa, Qb = np.asarray(Qa, float), np.asarray(Qb, float)
    v_max, a_max = np.asarray(v_max, float), np.asarray(a_max, float)
    _check_kinematic_limits(v_max, a_max)
    single = Qa.ndim == 1 and Qb.ndim == 1
    dist = np.abs(np.atleast_2d(Qb) - np.atleast_2d(Qa))
    T = _unit_profile(dist, v_max, a_max)[-1]
    return T[0] if single else T


def straight_line_time(q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """Exact minimum time [s] to move along the straight joint segment q_a → q_b from rest to rest.

    All joints move in proportion (q = q_a + u (q_b − q_a)), so the path parameter u ∈ [0, 1] obeys
    |u̇| ≤ V = min_i v_i/d_i and |ü| ≤ A = min_i a_i/d_i (d_i = |q_b,i − q_a,i|); its bang-(coast-)bang
    profile takes T = 2/√A if 1 ≤ V²/A (triangle) else 1/V + V/A (trapezoid). This equals the slowest
    joint's own time (2√(d/a) if d ≤ v²/a else d/v + v/a) whenever one joint binds both limits or the
    profile is a triangle; otherwise it is slightly longer (see :func:`joint_time_lower_bound`, the
    bound valid for any path).

    Args:
        q_a, q_b: start and end configuration [rad].
        v_max: per-joint velocity limits [rad/s] (inf allowed); a_max: acceleration limits [rad/s²].
    """
    return float(straight_line_times(q_a, q_b, v_max, a_max))


def joint_time_lower_bound(q_a: np.ndarray, q_b: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> float:
    """max_i of each joint's own minimum rest-to-rest time [s] over its distance d_i: a lower bound on
    the time of ANY joint path from q_a to q_b (each joint alone needs at least that long). Never more
    than :func:`straight_line_time`."""
    d = np.abs(np.asarray(q_b, float) - np.asarray(q_a, float))
    v, a = np.asarray(v_max, float), np.asarray(a_max, float)
    _check_kinematic_limits(v, a)
    tri = d * a <= v * v
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(tri, 2.0 * np.sqrt(d / a), d / v + v / a)
    return float(t.max()) if t.size else 0.0


# ==== timed segments ===================================================================================

@dataclass(frozen=True, eq=False)
class TimedSegment:
    """A joint trajectory from rest at ``q_start`` to rest at ``q_end`` over [0, ``duration``].

    Attributes:
        duration: [s].
        q_start, q_end: arm configurations at t = 0 and t = duration [rad].
    """

    duration: float
    q_start: np.ndarray
    q_end: np.ndarray

    kind = "abstract"

    @property
    def num_joints(self) -> int:
        return int(np.asarray(self.q_start).size)

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact q [rad], dq [rad/s], ddq [rad/s²] at times t [s] (clipped to [0, duration]); arrays of
        shape (len(t), n). At a phase switch ddq is the value of the later phase, at t = duration that of
        the last phase."""
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class StraightSegment(TimedSegment):
    """The synchronized time-optimal profile along the straight joint segment (see
    :func:`straight_line_time`): q = q_start + u(t) (q_end − q_start) with u accelerating at A for
    ``t_acc``, cruising at ``v_peak`` for ``t_cruise``, decelerating at A for ``t_acc``.

    Attributes:
        accel: A, the path-parameter acceleration [1/s²] (inf for a zero-length segment).
        v_peak: the peak path-parameter speed [1/s].
        t_acc: duration of the acceleration phase (= deceleration phase) [s].
        t_cruise: duration of the constant-speed phase [s] (0: triangular profile).
    """

    accel: float = math.inf
    v_peak: float = math.inf
    t_acc: float = 0.0
    t_cruise: float = 0.0

    kind = "analytic"

    @property
    def switch_times(self) -> np.ndarray:
        """Times [s] where ddq jumps: 0, end of acceleration, start of deceleration, duration."""
        return np.array([0.0, self.t_acc, self.t_acc + self.t_cruise, self.duration])

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        qa, qb = np.asarray(self.q_start, float), np.asarray(self.q_end, float)
        D = qb - qa
        m = t.size
        if self.duration <= 0.0:
            return np.tile(qa, (m, 1)), np.zeros((m, qa.size)), np.zeros((m, qa.size))
        A, Vp, ta, tc = self.accel, self.v_peak, self.t_acc, self.t_cruise
        acc = t < ta
        dec = t >= ta + tc
        cru = ~acc & ~dec
        r = self.duration - t  # time left
        u = np.where(acc, 0.5 * A * t * t, np.where(cru, 0.5 * A * ta * ta + Vp * (t - ta), 0.0))
        left = np.where(dec, 0.5 * A * r * r, 0.0)  # 1 − u in the deceleration phase (exact end)
        ud = np.where(acc, A * t, np.where(cru, Vp, A * r))
        udd = np.where(acc, A, np.where(cru, 0.0, -A))
        q = np.where(dec[:, None], qb[None, :] - left[:, None] * D[None, :], qa[None, :] + u[:, None] * D[None, :])
        return q, ud[:, None] * D[None, :], udd[:, None] * D[None, :]


@dataclass(frozen=True, eq=False)
class ChainSegment(TimedSegment):
    """Rest-to-rest segments one after the other (the robot stops between them, e.g. at a via point).

    Attributes:
        parts: the segments; part k+1 starts where part k ends.
    """

    parts: tuple[TimedSegment, ...] = ()

    kind = "chain"

    @staticmethod
    def of(parts: Sequence[TimedSegment]) -> "TimedSegment":
        """One segment for the parts (the part itself when there is only one)."""
        if len(parts) == 1:
            return parts[0]
        return ChainSegment(float(sum(p.duration for p in parts)), parts[0].q_start, parts[-1].q_end, tuple(parts))

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        n = self.num_joints
        q, dq, ddq = np.zeros((t.size, n)), np.zeros((t.size, n)), np.zeros((t.size, n))
        starts = np.cumsum([0.0] + [p.duration for p in self.parts[:-1]])
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.parts) - 1)
        for k, part in enumerate(self.parts):
            sel = which == k
            if sel.any():
                q[sel], dq[sel], ddq[sel] = part.sample(t[sel] - starts[k])
        return q, dq, ddq


def time_straight(q_a: np.ndarray, q_b: np.ndarray, limits: Limits) -> StraightSegment:
    """The analytic time-optimal rest-to-rest profile along the straight segment q_a → q_b [rad] under
    ``limits.v_max`` [rad/s] and ``limits.a_max`` [rad/s²] (no torque limits)."""
    q_a, q_b = np.asarray(q_a, float).copy(), np.asarray(q_b, float).copy()
    v, a = np.asarray(limits.v_max, float), np.asarray(limits.a_max, float)
    _check_kinematic_limits(v, a)
    A, Vp, ta, tc, T = (float(x[0]) for x in _unit_profile(np.abs(q_b - q_a)[None, :], v, a))
    return StraightSegment(T, q_a, q_b, accel=A, v_peak=Vp, t_acc=ta, t_cruise=tc)


@dataclass(frozen=True, eq=False)
class ToppraSegment(TimedSegment):
    """A path p(s) (arm joint space) timed by Toppra: q = p(s(t)), dq = p'(s) ṡ, ddq = p''(s) ṡ² + p'(s) s̈.

    s(t) is piecewise quadratic: constant s̈ between consecutive gridpoints, rebuilt from Toppra's ṡ at
    the gridpoints so that it passes exactly through every gridpoint and ends at rest (ṡ = 0) at the
    path's end.

    Attributes:
        path: p(s), a pydrake Trajectory with n rows (arm joints) [rad]; s in [s_knots[0], s_knots[-1]].
        s_knots: the gridpoints (path parameter values), shape (N+1,).
        t_knots: the times [s] at which s(t) passes them (t_knots[0] = 0), shape (N+1,).
        sd_knots: ṡ at the gridpoints [1/s], shape (N+1,) (0 at both ends).
        sdd: s̈ on each grid interval [1/s²], shape (N,).
        torque_limited: whether the timing had joint-torque limits.
    """

    path: Any = None
    s_knots: np.ndarray | None = None
    t_knots: np.ndarray | None = None
    sd_knots: np.ndarray | None = None
    sdd: np.ndarray | None = None
    torque_limited: bool = False

    kind = "toppra"

    def __post_init__(self) -> None:
        object.__setattr__(self, "_d1", self.path.MakeDerivative(1))
        object.__setattr__(self, "_d2", self.path.MakeDerivative(2))

    def path_parameter(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, ṡ [1/s], s̈ [1/s²] at times t [s] (clipped to [0, duration])."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.t_knots, t, side="right") - 1, 0, self.sdd.size - 1)
        dt = t - self.t_knots[k]
        sdd = self.sdd[k]
        s = self.s_knots[k] + self.sd_knots[k] * dt + 0.5 * sdd * dt * dt
        sd = np.maximum(self.sd_knots[k] + sdd * dt, 0.0)
        end = t >= self.duration
        s = np.where(end, self.s_knots[-1], np.clip(s, self.s_knots[0], self.s_knots[-1]))
        sd = np.where(end, 0.0, sd)
        return s, sd, sdd

    def sample(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = self.path_parameter(t)
        p = np.asarray(self.path.vector_values(s)).T
        dp = np.asarray(self._d1.vector_values(s)).T
        ddp = np.asarray(self._d2.vector_values(s)).T
        return p, dp * sd[:, None], ddp * (sd * sd)[:, None] + dp * sdd[:, None]


# ==== Toppra ===========================================================================================

def arm_path(waypoints: np.ndarray) -> Trajectory:
    """The path used for joint-space waypoints (k, n) [rad]: parameterized by cumulative chord length s
    [rad] (Euclidean joint-space distance between consecutive waypoints); a straight line (first-order
    hold) for k = 2, a C² cubic spline with not-a-knot ends for k ≥ 3 (it passes through every waypoint;
    between them it may bulge slightly beyond the polyline). Repeated waypoints are dropped."""
    from pydrake.trajectories import PiecewisePolynomial

    W = np.atleast_2d(np.asarray(waypoints, float))
    keep = np.concatenate([[True], np.linalg.norm(np.diff(W, axis=0), axis=1) > 1e-12])
    W = W[keep]
    if W.shape[0] < 2:
        raise ValueError("a path needs at least two distinct waypoints")
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(W, axis=0), axis=1))])
    if W.shape[0] == 2:
        return PiecewisePolynomial.FirstOrderHold(s, W.T)
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, W.T, periodic_end_condition=False)


def _embed_path(placed: PlacedScene, path: Trajectory) -> Trajectory:
    """The arm path p(s) as a path over the scene plant's whole position vector, base coordinates
    constant at the placed scene's base. PiecewisePolynomial and BsplineTrajectory paths embed exactly."""
    from pydrake.polynomial import Polynomial
    from pydrake.trajectories import BsplineTrajectory, PiecewisePolynomial

    scene = placed.scene
    base = placed.full_q(np.zeros(scene.num_joints))
    arm = np.asarray(scene.arm_q_index)
    if isinstance(path, PiecewisePolynomial):
        mats = []
        for k in range(path.get_number_of_segments()):
            P = path.getPolynomialMatrix(k)
            F = np.empty((base.size, 1), dtype=object)
            for i, b in enumerate(base):
                F[i, 0] = Polynomial(float(b))
            for j, i in enumerate(arm):
                F[i, 0] = P[j, 0]
            mats.append(F)
        return PiecewisePolynomial(mats, path.get_segment_times())
    if isinstance(path, BsplineTrajectory):
        cps = []
        for c in path.control_points():
            full = base.copy()
            full[arm] = np.asarray(c).ravel()
            cps.append(full.reshape(-1, 1))
        return BsplineTrajectory(path.basis(), cps)
    raise TypeError(f"unsupported path type {type(path).__name__}: give a PiecewisePolynomial, a "
                    "BsplineTrajectory or waypoints (k, n)")


def toppra_gridpoints(path: Trajectory, gridpoints: int | np.ndarray | None = None, *,
                      step: float = DEFAULT_GRID_STEP, end_refinement: int = 10) -> np.ndarray:
    """Toppra's gridpoints over the path parameter.

    Args:
        path: the path (its parameter s is chord length [rad] for paths built by :func:`arm_path`).
        gridpoints: an explicit increasing array from path.start_time() to path.end_time(); or a number
            of uniformly spaced points; or None: uniform spacing ``step`` (in s units), clamped to
            [DEFAULT_MIN_GRIDPOINTS, DEFAULT_MAX_GRIDPOINTS] points.
        step: the default spacing [s units].
        end_refinement: for generated grids, halve the last interval this many times (adds as many
            points; see :func:`_refine_end`). Explicit arrays are used as given.
    """
    s0, s1 = path.start_time(), path.end_time()
    if gridpoints is None:
        n = int(np.clip(math.ceil((s1 - s0) / step) + 1, DEFAULT_MIN_GRIDPOINTS, DEFAULT_MAX_GRIDPOINTS))
        return _refine_end(np.linspace(s0, s1, n), end_refinement)
    if np.isscalar(gridpoints):
        return _refine_end(np.linspace(s0, s1, max(int(gridpoints), 2)), end_refinement)
    g = np.asarray(gridpoints, float).copy()
    g[0], g[-1] = s0, s1
    return g


def _refine_end(grid: np.ndarray, levels: int) -> np.ndarray:
    """Halve the last grid interval ``levels`` times. Drake's Toppra checks the last interval's
    constraints only at its left end, so on a curved path the deceleration into the final point can
    exceed the acceleration limit by up to ~10% on a coarse grid; a short last interval bounds that."""
    if grid.size < 2 or levels <= 0:
        return grid
    d = grid[-1] - grid[-2]
    extra = grid[-1] - d * 0.5 ** np.arange(1, levels + 1)
    return np.concatenate([grid[:-1], extra, grid[-1:]])


def time_path(placed: PlacedScene, path: Trajectory | np.ndarray, *, torque: bool,
              gridpoints: int | np.ndarray | None = None, limits: Limits | None = None) -> TimedSegment | None:
    """Time-optimal rest-to-rest timing of an arm path by Drake's Toppra.

    Args:
        placed: the scene at the base pose (its plant, with the task's gravity, gives the dynamics;
            the base coordinates are held constant along the path).
        path: p(s) over the arm joints (n rows) as a PiecewisePolynomial or BsplineTrajectory, or
            waypoints (k, n) [rad] (then :func:`arm_path`).
        torque: add joint-torque limits |τ| ≤ tau_max [N·m] on the arm joints, τ = M(q) v̇ + C(q, v) − g(q).
        gridpoints: see :func:`toppra_gridpoints`.
        limits: arm limits; default the scene's ``limits``.

    Returns:
        a :class:`ToppraSegment` (a zero-duration :class:`StraightSegment` for waypoints that never move),
        or None if Toppra fails (e.g. the torque limits cannot hold the arm still somewhere on the path).

    Raises:
        ValueError, TypeError: for a path of the wrong shape or type (a programming error, not a failed
            solve).
    """
    scene = placed.scene
    limits = limits or scene.limits
    if isinstance(path, (np.ndarray, list, tuple)):
        W = np.atleast_2d(np.asarray(path, float))
        if W.ndim != 2 or W.shape[1] != scene.num_joints or W.shape[0] < 2:
            raise ValueError(f"waypoints must have shape (k >= 2, {scene.num_joints}), got {W.shape}")
        if np.all(np.abs(W - W[0]) == 0.0):
            return time_straight(W[0], W[0], limits)
        path = arm_path(W)
    if path.rows() != scene.num_joints or path.cols() != 1:
        raise ValueError(f"path has shape ({path.rows()}, {path.cols()}), expected ({scene.num_joints}, 1)")
    if not path.end_time() > path.start_time():
        raise ValueError(f"path parameter interval [{path.start_time()}, {path.end_time()}] is empty")
    if not np.array_equal(scene.arm_q_index, scene.arm_v_index):
        raise ValueError("Toppra needs the arm's position and velocity indices to agree (q̇ = v)")
    full = _embed_path(placed, path)  # TypeError for unsupported path types
    grid = toppra_gridpoints(path, gridpoints)
    q_start = np.asarray(path.value(path.start_time()), float).ravel()
    q_end = np.asarray(path.value(path.end_time()), float).ravel()
    nv = scene.plant.num_velocities()
    arm = np.asarray(scene.arm_v_index)

    def bounds(arm_values: np.ndarray, base_value: float) -> np.ndarray:
        b = np.full(nv, base_value)
        vals = np.asarray(arm_values, float)
        b[arm] = np.where(np.isfinite(vals), vals, base_value)
        return b

    from pydrake.multibody.optimization import Toppra

    try:
        with quiet_drake():
            toppra = Toppra(full, scene.plant, grid)
            v = bounds(limits.v_max, BASE_KINEMATIC_BOUND)
            a = bounds(limits.a_max, BASE_KINEMATIC_BOUND)
            toppra.AddJointVelocityLimit(-v, v)
            toppra.AddJointAccelerationLimit(-a, a)
            if torque:
                tau = bounds(limits.tau_max, BASE_TORQUE_BOUND)
                toppra.AddJointTorqueLimit(-tau, tau)
            s_traj = toppra.SolvePathParameterization()
    except RuntimeError as e:  # Drake reports numerical trouble as RuntimeError
        logging.getLogger(__name__).debug("Toppra failed: %s", e)
        return None
    if s_traj is None:
        return None
    return _segment_from_toppra(path, grid, s_traj, q_start, q_end, torque)


def _segment_from_toppra(path: Trajectory, grid: np.ndarray, s_traj: Any, q_start: np.ndarray,
                         q_end: np.ndarray, torque: bool) -> ToppraSegment | None:
    """Rebuild a consistent piecewise-quadratic s(t) from Toppra's ṡ at the gridpoints."""
    breaks = np.asarray(s_traj.get_segment_times(), float)
    if breaks.size != grid.size:
        return None
    sd = np.array([float(s_traj.EvalDerivative(tk, 1)[0, 0]) for tk in breaks[:-1]] + [0.0])
    sd[0] = 0.0
    if not np.all(np.isfinite(sd)) or np.any(sd < -1e-9):
        return None
    sd = np.maximum(sd, 0.0)
    ds = np.diff(grid)
    avg = 0.5 * (sd[:-1] + sd[1:])
    if np.any(avg <= 0.0):
        return None
    dt = ds / avg
    t_knots = np.concatenate([[0.0], np.cumsum(dt)])
    sdd = (sd[1:] ** 2 - sd[:-1] ** 2) / (2.0 * ds)
    return ToppraSegment(float(t_knots[-1]), q_start, q_end, path=path, s_knots=np.asarray(grid, float),
                         t_knots=t_knots, sd_knots=sd, sdd=sdd, torque_limited=torque)


# ==== dynamics =========================================================================================

def inverse_dynamics(placed: PlacedScene, q: np.ndarray, dq: np.ndarray,
                     ddq: np.ndarray) -> np.ndarray:
    """Arm joint torques τ = M(q) q̈ + C(q, q̇) q̇ − g(q) [N·m] needed along samples (m, n) of q [rad],
    dq [rad/s], ddq [rad/s²] with the base fixed at the placed scene's base, under the scene's gravity
    (the same model as Toppra's torque constraint). Returns shape (m, n). Uses the scene's own context.

    One recursive-Newton–Euler pass per sample (``CalcInverseDynamics`` with the force elements,
    gravity, as applied forces): ~14 µs, against ~25 µs for forming M, C and g separately."""
    from pydrake.multibody.tree import MultibodyForces

    scene = placed.scene
    plant = scene.plant
    ctx = scene.plant_context()
    q, dq, ddq = (np.atleast_2d(np.asarray(x, float)) for x in (q, dq, ddq))
    arm_v = np.asarray(scene.arm_v_index)
    nq = plant.num_positions()
    x = np.zeros(nq + plant.num_velocities())
    x[:nq] = placed.full_q(np.zeros(scene.num_joints))
    arm_x = np.asarray(scene.arm_q_index)
    vd = np.zeros(plant.num_velocities())
    forces = MultibodyForces(plant)
    out = np.empty_like(q)
    for i in range(q.shape[0]):
        x[arm_x] = q[i]
        x[nq + arm_v] = dq[i]
        vd[arm_v] = ddq[i]
        plant.SetPositionsAndVelocities(ctx, x)
        plant.CalcForceElementsContribution(ctx, forces)
        out[i] = plant.CalcInverseDynamics(ctx, vd, forces)[arm_v]
    return out


def torque_check_times(segment: TimedSegment, step: float = TORQUE_CHECK_STEP,
                       every: int = 1) -> np.ndarray:
    """Times [s] at which a segment's torques are checked: every ``step`` (of those, every ``every``-th
    one) plus the phase switches (both sides of each ddq jump for the analytic profile) and the end."""
    T = segment.duration
    t = np.arange(0.0, T, step)[::every] if T > 0 else np.zeros(1)
    extra = [T]
    if isinstance(segment, StraightSegment):
        eps = 1e-9
        for ts in segment.switch_times:
            extra += [max(ts - eps, 0.0), min(ts, T)]
    return np.unique(np.clip(np.concatenate([t, extra]), 0.0, T))


def within_torque_limits(placed: PlacedScene, segment: TimedSegment,
                         limits: Limits | None = None, step: float = TORQUE_CHECK_STEP) -> bool:
    """True when |τ| ≤ tau_max [N·m] at every :func:`torque_check_times` sample of the segment.

    A screen first computes the torques at every :data:`TORQUE_SCREEN_EVERY`-th sample (50 ms apart),
    the phase switches and the end, one inverse-dynamics pass each (~15 µs): a sample over tau_max there
    is over it in the full check too (the screen's samples are among the full check's), so the segment
    fails at once; when all stay within :data:`TORQUE_SCREEN_SHARE` of tau_max, it passes at a fifth of
    the cost. Only in between are the other samples computed. The screen decides otherwise than the
    full check only if a torque rises by 20% of tau_max within 25 ms away from a phase switch (where
    ddq jumps, on both sides of which it samples): 8·tau_max per second, against the at most
    ~1.4·tau_max/s a gravity-dominated torque changes at 2.5 rad/s (the bundled robot: gravity is
    ≤ 53% of tau_max and the dynamic share ≤ 10% at the bench tasks' bases; ``studies/bench_eval.py``
    counts the cases where the screen and the full check disagree)."""
    limits = limits or placed.scene.limits
    tau_max = np.asarray(limits.tau_max, float)
    if not np.any(np.isfinite(tau_max)):
        return True
    t_screen = torque_check_times(segment, step, TORQUE_SCREEN_EVERY)
    usage = np.max(np.abs(inverse_dynamics(placed, *segment.sample(t_screen))) / tau_max[None, :])
    if usage > 1.0 or usage <= TORQUE_SCREEN_SHARE:
        return bool(usage <= 1.0)
    t = np.setdiff1d(torque_check_times(segment, step), t_screen, assume_unique=True)
    tau = inverse_dynamics(placed, *segment.sample(t))
    return bool(np.all(np.abs(tau) <= tau_max[None, :]))


def time_segment(placed: PlacedScene, q_a: np.ndarray, q_b: np.ndarray, *, torque: bool,
                 gridpoints: int | np.ndarray | None = None, limits: Limits | None = None) -> TimedSegment | None:
    """Time-optimal rest-to-rest timing of the straight joint segment q_a → q_b [rad].

    The analytic profile (:func:`time_straight`) is optimal under velocity and acceleration limits;
    adding torque limits can only slow it, so when ``torque`` is set and its inverse-dynamics torques
    stay within tau_max (checked every 10 ms and at the phase switches) it is returned as is. Otherwise
    Toppra times the straight path with torque limits (None if that fails).
    """
    limits = limits or placed.scene.limits
    seg = time_straight(q_a, q_b, limits)
    if not torque or seg.duration == 0.0 or within_torque_limits(placed, seg, limits):
        return seg
    return time_path(placed, np.vstack([q_a, q_b]), torque=True, gridpoints=gridpoints, limits=limits)


# ==== the cycle ========================================================================================

@dataclass(frozen=True)
class _Piece:
    """One piece of a cycle: a timed segment starting at ``start`` [s], or a rest at ``q_rest``."""

    start: float
    segment: TimedSegment | None
    q_rest: np.ndarray


@dataclass(frozen=True, eq=False)
class Cycle:
    """A sampled closed tour through the goals (unpacks as ``t, q, dq, ddq, goal2time, duration``).

    Attributes:
        t: sample times [s], shape (m,), strictly increasing, from 0 to ``duration``.
        q, dq, ddq: arm joint positions [rad], velocities [rad/s], accelerations [rad/s²], shape (m, n).
        goal2time: goal id → time [s] at the end of that goal's dwell.
        duration: the cycle time J [s].
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    goal2time: dict[str, float]
    duration: float
    pieces: tuple[_Piece, ...] = ()

    def __iter__(self) -> Iterator[Any]:
        return iter((self.t, self.q, self.dq, self.ddq, self.goal2time, self.duration))

    def evaluate(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact q [rad], dq [rad/s], ddq [rad/s²] at any times t [s] in [0, duration] (shape (len(t), n))."""
        return _evaluate_pieces(self.pieces, np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.duration))


def _evaluate_pieces(pieces: Sequence[_Piece], t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A time on a boundary takes the piece that starts there (the last of several that start there)."""
    starts = np.array([p.start for p in pieces])
    idx = np.searchsorted(starts, t, side="right") - 1
    n = pieces[0].q_rest.size
    q, dq, ddq = np.empty((t.size, n)), np.zeros((t.size, n)), np.zeros((t.size, n))
    for i, piece in enumerate(pieces):
        sel = idx == i
        if not np.any(sel):
            continue
        if piece.segment is None:
            q[sel] = piece.q_rest
        else:
            q[sel], dq[sel], ddq[sel] = piece.segment.sample(t[sel] - piece.start)
    return q, dq, ddq


def sample_times(duration: float, time_step: float) -> np.ndarray:
    """Multiples of ``time_step`` [s] below ``duration`` plus ``duration`` itself (strictly increasing;
    the last step may be shorter than time_step, never shorter than 1e-9 s)."""
    if time_step <= 0:
        raise ValueError(f"time_step must be > 0, got {time_step}")
    n = int(math.floor(duration / time_step + 1e-9)) + 1
    t = np.arange(n) * time_step
    t = t[t < duration - 1e-9]
    return np.append(t, duration)


def _check_tour(segments: Sequence[TimedSegment], goal_ids: Sequence[str], dwell: float, start_dwell: float,
                tol: float) -> None:
    if len(segments) != len(goal_ids) or not segments:
        raise ValueError(f"need one segment per goal, got {len(segments)} segments for {len(goal_ids)} goals")
    if len(set(goal_ids)) != len(goal_ids):
        raise ValueError(f"goal ids repeat: {list(goal_ids)}")
    if dwell < 0 or start_dwell < 0:
        raise ValueError("dwell times must be >= 0")
    for k, seg in enumerate(segments):
        prev = segments[k - 1]
        gap = float(np.max(np.abs(np.asarray(seg.q_start) - np.asarray(prev.q_end))))
        if gap > tol:
            raise ValueError(f"segment {k} starts {gap:.3g} rad away from where segment "
                             f"{(k - 1) % len(segments)} ends")


def sample_cycle(segments: Sequence[TimedSegment], goal_ids: Sequence[str], dwell: float = 0.1,
                 time_step: float = 0.01, *, start_dwell: float = 0.0, align_to_step: bool = False,
                 tol: float = 1e-6) -> Cycle:
    """Sample the closed tour through the goals in the given (task) order.

    Segment k moves from goal k−1 (the last goal for k = 0) to goal k, then the arm rests ``dwell`` [s] at
    goal k; goal2time[goal k] is the end of that dwell. The tour starts and ends at the last goal's
    configuration; an optional ``start_dwell`` [s] at rest precedes segment 0. The duration (cost J) is
    start_dwell + Σ segment durations + n_goals · dwell.

    Samples are the multiples of ``time_step`` [s] plus the final time (so the last step may be shorter);
    q, dq, ddq are exact there (dq = ddq = 0 during dwells). A sample exactly on a boundary takes the
    piece that starts there (q and dq are continuous: every boundary is at rest); the final time belongs
    to the last dwell. The goal2time marks are in general not sample times; use :meth:`Cycle.evaluate`
    for exact values there.

    Args:
        align_to_step: lengthen each dwell (by less than time_step) so that every goal2time mark, and so the
            end, falls on a multiple of time_step, as in the published solution (whose dwells are
            0.107–0.121 s); then every mark is a sample and the samples are uniformly spaced.

    Raises:
        ValueError: when the counts differ, goal ids repeat, or consecutive segments do not join
            (segment k must start where segment k−1 ends, segment 0 where the last one ends) within tol.
    """
    _check_tour(segments, goal_ids, dwell, start_dwell, tol)
    pieces = [_Piece(0.0, None, np.asarray(segments[-1].q_end, float))]
    t0 = float(start_dwell)
    ends = []
    for seg in segments:
        pieces.append(_Piece(t0, seg, np.asarray(seg.q_end, float)))
        pieces.append(_Piece(t0 + seg.duration, None, np.asarray(seg.q_end, float)))
        end = t0 + seg.duration + dwell
        if align_to_step:
            end = math.ceil(end / time_step - 1e-9) * time_step
        ends.append(end)
        t0 = end
    duration = float(ends[-1])
    t = sample_times(duration, time_step)
    q, dq, ddq = _evaluate_pieces(pieces, t)
    goal2time = {str(g): float(e) for g, e in zip(goal_ids, ends)}
    return Cycle(t, q, dq, ddq, goal2time, duration, tuple(pieces))


# ==== a planned tour ===================================================================================

#: The factors by which :func:`time_smooth_path` scales the limits for Toppra, tried in turn.
SMOOTH_LIMIT_SCALES = (0.995, 0.97, 0.9)
#: Sample spacing [s] at which :func:`time_smooth_path` checks a timing against the true limits.
SMOOTH_CHECK_STEP = 0.005


def time_smooth_path(placed: PlacedScene, path: Trajectory, *, torque: bool,
                     limits: Limits | None = None) -> TimedSegment | None:
    """Toppra on a smooth (curved) arm path. Toppra enforces the limits at its gridpoints only, so
    between them a curved path can exceed them slightly: time it against the limits scaled by each of
    :data:`SMOOTH_LIMIT_SCALES` in turn and keep the first timing whose samples (every
    :data:`SMOOTH_CHECK_STEP` s) respect the true velocity [rad/s] and acceleration [rad/s²] limits.
    None when Toppra fails or no scale suffices."""
    lim = limits or placed.scene.limits
    for f in SMOOTH_LIMIT_SCALES:
        scaled = replace(lim, v_max=f * lim.v_max, a_max=f * lim.a_max, tau_max=f * lim.tau_max)
        seg = time_path(placed, path, torque=torque, limits=scaled)
        if seg is None:
            return None
        _, dq, ddq = seg.sample(np.linspace(0.0, seg.duration, max(int(seg.duration / SMOOTH_CHECK_STEP), 2)))
        if np.all(np.abs(dq) <= lim.v_max) and np.all(np.abs(ddq) <= lim.a_max):
            return seg
    return None


def time_plan(placed: PlacedScene, plan: Any, goal_ids: Sequence[str], *, torque: bool,
              dwell: float, time_step: float) -> Cycle | None:
    """The timed, sampled cycle of a planned tour (a ``drake_bpo.pipeline.motion.MotionResult``): each straight
    piece by :func:`time_segment`, each smooth one by :func:`time_smooth_path`, the pieces of a segment
    one after the other (at rest between them), then :func:`sample_cycle` with every dwell aligned to
    the time step.

    Args:
        placed: the scene at the base pose (:meth:`drake_bpo.geometry.scene.Scene.at`).
        plan: the tour: ``plan.order`` (goal indices in visiting order) and ``plan.segments`` (per
            goal visited, the pieces that reach it: ``q_start``, ``q_end`` [rad], ``path`` None or a
            trajectory, ``fallback`` the pieces timed instead when a smooth path cannot be).
        goal_ids: the id of each goal, in task order (indexed by ``plan.order``).
        torque: respect the joint-torque limits too.
        dwell: rest [s] at each goal; time_step: the sample spacing [s].

    Returns:
        the :class:`Cycle`, or None when a piece cannot be timed or the segments do not form a tour.
    """
    def timed(p) -> list[TimedSegment] | None:
        if p.path is None:
            seg = time_segment(placed, p.q_start, p.q_end, torque=torque)
        else:
            seg = time_smooth_path(placed, p.path, torque=torque)
        if seg is not None:
            return [seg]
        fallback = [timed(f) for f in p.fallback]  # a smoothed via path: its vias
        return [s for f in fallback for s in f] if fallback and all(f is not None for f in fallback) else None

    segments = []
    for pieces in plan.segments:
        parts = []
        for p in pieces:
            seg = timed(p)
            if seg is None:
                return None
            parts += seg
        segments.append(ChainSegment.of(parts))
    try:
        return sample_cycle(segments, [goal_ids[k] for k in plan.order], dwell=dwell, time_step=time_step,
                            align_to_step=True)
    except ValueError:
        return None
