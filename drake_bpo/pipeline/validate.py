"""The independent validator: re-checks a CoBRA solution from scratch.

It shares nothing with the solver but the task reader, the robot assembly and Drake: it builds a fresh
scene with the robot held at the solution's base pose and checks, sample by sample,

- the base pose lies inside the task's basePlacement box;
- the module order is a valid robot of the bundled module set, or the solution was made for the URDF
  robot it is checked with (the file's content hash, the TCP frame, the limits file);
- the trajectory is well formed: the task's time step is respected, the robot starts and ends at rest;
- every goal is reached within its tolerance and at rest at its ``goal2time`` (in order, when the task
  asks for it; every goal when it asks for all);
- joint positions, velocities and accelerations stay within the robot's limits everywhere, and joint
  torques (inverse dynamics, incl. gravity) too when the task has a ``tau`` joint constraint;
- q, dq and ddq agree with each other (trapezoidal finite differences at the time step, with a bound
  that follows from the acceleration limits), so a jump between samples cannot hide;
- the clearance ``margin`` (1 cm by default; 0 checks contact only) at every sample and on the straight
  joint-space motion between consecutive samples (every ``edge_step`` rad), between every robot body and
  every obstacle — the pedestal included — and between robot bodies that are not neighbouring modules;
  where the checker finds a mesh obstacle's convex pieces too close, the distance to the mesh's real
  triangles decides (``drake_bpo.geometry.mesh_distance``); the reason names the robot body, the obstacle or
  other body, the distance and the time;
- the reported cost equals the trajectory's duration (cost function ``cyc``).

Units: m, rad, rad/s, rad/s², N·m, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from drake_bpo.errors import DrakeBpoError
from drake_bpo.model.robot import robot_spec
from drake_bpo.geometry.scene import DEFAULT_MARGIN, PlacedScene, Scene, SceneOptions
from drake_bpo.model.solution import Solution
from drake_bpo.model.task import Task

#: relative slack on velocity/acceleration/torque limits and absolute slacks per quantity
REL = 1e-6
Q_ABS = 1e-9  # rad
V_ABS = 1e-6  # rad/s
A_ABS = 1e-5  # rad/s²
REST = 1e-4  # rad/s: "at rest"
TIME_ABS = 1e-6  # s


@dataclass
class ValidationReport:
    """What the validator found: ``valid`` and, otherwise, one reason per failed check (each starting
    with a short tag such as ``collision:`` or ``limit dq:``)."""

    valid: bool = True
    reasons: list[str] = field(default_factory=list)
    checked: dict[str, int] = field(default_factory=dict)

    def fail(self, reason: str) -> None:
        self.valid = False
        if reason not in self.reasons:
            self.reasons.append(reason)

    def text(self) -> str:
        checks = ", ".join(f"{k} {v}" for k, v in self.checked.items())
        if self.valid:
            return f"valid ({checks})"
        return "invalid:\n" + "\n".join(f"  - {r}" for r in self.reasons) + (f"\n  ({checks})" if checks else "")


def _first_index(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def validate(task: Task, solution: Solution, *, margin: float = DEFAULT_MARGIN, edge_step: float = 0.01,
             max_reasons_per_check: int = 3, check_base_box: bool = True, module_set=None,
             robot=None) -> ValidationReport:
    """Check ``solution`` against ``task`` (see the module doc). Never raises on a bad solution.

    Args:
        margin: the clearance [m] demanded between the robot and the obstacles and between robot
            bodies that are not neighbouring modules (0: contact only).
        edge_step: the joint-space step [rad] of the check between consecutive samples.
        check_base_box: False leaves out the basePlacement check, and only it: the robustness check
            (``drake_bpo.run.placements``) validates a solution's unchanged trajectory at a base mounted
            slightly off, which may lie outside the box.
        module_set: the :class:`drake_bpo.model.robot.ModuleSet` the solution's module order is assembled
            from (default: the bundled one).
        robot: the robot to check with (a :class:`drake_bpo.model.robot.RobotDescription`, e.g. a URDF robot
            of ``drake_bpo.model.urdf_robot``); default: the solution's module order. A solution made for
            another robot (another URDF file's content, TCP frame or limits file, or a modular robot
            for a URDF one and back) is invalid.
    """
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"validate: margin must be a distance >= 0 [m], but got {margin!r}")

    rep = ValidationReport()
    if solution.task_id != task.id:
        rep.fail(f"task: the solution is for {solution.task_id!r}, the task is {task.id!r}")
    X_WB = solution.X_WB
    if check_base_box and not task.base.contains(X_WB):
        rep.fail(f"base: base position {np.round(X_WB.translation(), 4).tolist()} m lies outside the basePlacement box")
    spec, why = robot_of_solution(solution, robot, module_set)
    if why:
        rep.fail(f"robot: {why}")
        return rep
    # The edges between samples are short: the planner's coarse pre-pass would only repeat end points.
    scene = Scene(task, spec, SceneOptions(edge_step_size=edge_step, coarse_edge_step=0.0, margin=margin,
                                               screen=False),
                  fixed_base=X_WB)
    lim = scene.limits
    t, q, dq, ddq = (np.asarray(a, float) for a in (solution.t, solution.q, solution.dq, solution.ddq))
    why = shape_problem(solution, scene.num_joints)
    if why:
        rep.fail(f"trajectory: {why}")
        return rep
    if len(t) < 2:
        rep.fail("trajectory: fewer than two samples")
        return rep
    h = np.diff(t)
    if np.any(h <= 0):
        rep.fail(f"trajectory: time not strictly increasing at sample {_first_index(h <= 0) + 1}")
        return rep
    if np.any(h > task.time_step + TIME_ABS):
        k = _first_index(h > task.time_step + TIME_ABS)
        rep.fail(f"trajectory: step {h[k]:.4f} s between samples {k} and {k + 1} exceeds the task's time step {task.time_step} s")
    for name, k in (("start", 0), ("end", -1)):
        if np.abs(dq[k]).max() > REST:
            rep.fail(f"rest: the robot is not at rest at the {name} (|dq| = {np.abs(dq[k]).max():.3g} rad/s)")
    rep.checked["samples"] = len(t)

    _check_limits(rep, t, q, dq, ddq, lim)
    _check_consistency(rep, t, q, dq, ddq, lim)
    placed = scene.at(X_WB)  # the solution's base pose, bound once for the checks below
    _check_goals(rep, task, placed, solution, t, q, dq)
    if "tau" in task.joint_limits:
        _check_torque(rep, placed, t, q, dq, ddq)
    jump = step_problem(t, q, lim)
    if jump:  # its motion would take unbounded work to sample, and no motion within the limits makes it
        rep.fail(f"trajectory: {jump}; its motion between the samples is not checked for collisions")
    _check_collisions(rep, placed, t, q, max_reasons_per_check, between=not jump)
    duration = float(t[-1] - t[0])
    if solution.cost_function == "cyc" and abs(solution.cost - duration) > max(1e-6, 1e-6 * duration):
        rep.fail(f"cost: reported cost {solution.cost:.4f} s differs from the trajectory's duration {duration:.4f} s")
    return rep


def robot_of_solution(solution: Solution, robot=None, module_set=None) -> tuple[object | None, str]:
    """The robot to check ``solution`` with and '' , or (None, why it cannot be checked): ``robot``
    when the solution was made for it, else the solution's module order (see :func:`validate`'s
    ``robot``)."""
    if robot is not None:
        why = robot.mismatch(solution)
        return (None, why) if why else (robot, "")
    if solution.robot is not None:
        return None, (f"the solution is for the URDF robot {solution.robot['urdf']!r} "
                      f"(sha256 {solution.robot['sha256'][:12]}…); give that file with --robot")
    try:
        return robot_spec(solution.module_order, module_set, source="moduleOrder"), ""
    except DrakeBpoError as e:
        return None, str(e)


def shape_problem(solution: Solution, num_joints: int) -> str:
    """'' when the solution's q, dq and ddq each hold one row of ``num_joints`` values per sample time,
    else what they hold instead."""
    t, q, dq, ddq = (np.asarray(a, float) for a in (solution.t, solution.q, solution.dq, solution.ddq))
    if q.ndim != 2 or q.shape[1] != num_joints or dq.shape != q.shape or ddq.shape != q.shape or len(t) != len(q):
        return (f"expected {len(t)} samples of {num_joints} joints in q, dq, ddq, got {q.shape}, {dq.shape}, "
                f"{ddq.shape}")
    return ""


def step_problem(t: np.ndarray, q: np.ndarray, lim) -> str:
    """'' when every step of q between samples is one that a motion within the velocity and acceleration
    limits can make (|Δq| ≤ h v_max + h² a_max / 2, the bound the limit and consistency checks imply,
    with their slack), else the first step that is not (a jump: sampling its motion would take work that
    grows with the jump). ``t`` [s] strictly increasing, ``q`` [rad] one row per sample."""
    h = np.diff(t)[:, None]
    step = np.abs(np.diff(q, axis=0))
    bound = h * (lim.v_max[None, :] * (1 + REL) + V_ABS) + 0.5 * h * h * lim.a_max[None, :] * 1.001 + 2e-6
    bad = ~(step <= bound)  # NaN counts as a jump
    if not bad.any():
        return ""
    k, j = np.argwhere(bad)[0]
    return (f"q of J{j + 1} jumps by {q[k + 1, j] - q[k, j]:.5g} rad between t = {t[k]:.3f} and {t[k + 1]:.3f} s, "
            f"more than its velocity limit {lim.v_max[j]:.4g} rad/s allows in {h[k, 0]:.4g} s")


def _check_limits(rep, t, q, dq, ddq, lim) -> None:
    for name, arr, lo, hi in (("q", q, lim.q_lower - Q_ABS, lim.q_upper + Q_ABS),
                              ("dq", dq, -lim.v_max * (1 + REL) - V_ABS, lim.v_max * (1 + REL) + V_ABS),
                              ("ddq", ddq, -lim.a_max * (1 + REL) - A_ABS, lim.a_max * (1 + REL) + A_ABS)):
        bad = (arr < lo) | (arr > hi)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            rep.fail(f"limit {name}: joint J{j + 1} = {arr[k, j]:.5g} at t = {t[k]:.3f} s is outside "
                     f"[{lo[j]:.5g}, {hi[j]:.5g}]")


def _check_consistency(rep, t, q, dq, ddq, lim) -> None:
    """Between samples, any motion with |ddq| ≤ a satisfies |q[k+1] - q[k] - h (dq[k] + dq[k+1]) / 2|
    ≤ h² a / 4 (trapezoidal rule) and |dq[k+1] - dq[k]| ≤ h a. Larger gaps mean samples that do not
    belong to one motion within the limits (a jump); the bounds used here are twice and 1.001 times
    those."""
    h = np.diff(t)[:, None]
    a = lim.a_max[None, :]
    err_q = np.abs(np.diff(q, axis=0) - h * 0.5 * (dq[1:] + dq[:-1]))
    bound_q = 0.5 * h * h * a + 1e-6
    if (err_q > bound_q).any():
        k, j = np.argwhere(err_q > bound_q)[0]
        rep.fail(f"consistency: q of J{j + 1} changes by {q[k + 1, j] - q[k, j]:.5g} rad between t = {t[k]:.3f} "
                 f"and {t[k + 1]:.3f} s, but dq integrates to {h[k, 0] * 0.5 * (dq[k, j] + dq[k + 1, j]):.5g} rad")
    err_v = np.abs(np.diff(dq, axis=0))
    bound_v = 1.001 * h * a + 1e-6
    if (err_v > bound_v).any():
        k, j = np.argwhere(err_v > bound_v)[0]
        rep.fail(f"consistency: dq of J{j + 1} changes by {dq[k + 1, j] - dq[k, j]:.5g} rad/s between t = {t[k]:.3f} "
                 f"and {t[k + 1]:.3f} s, more than the acceleration limit allows")
    rep.checked["intervals"] = len(t) - 1


def _sample_at(t: np.ndarray, time: float) -> int | None:
    k = int(np.argmin(np.abs(t - time)))
    return k if abs(t[k] - time) <= TIME_ABS else None


def _check_goals(rep, task, placed: PlacedScene, solution, t, q, dq) -> None:
    goals = task.ordered_goals()
    missing = [g.id for g in goals if g.id not in solution.goal2time]
    if (task.all_goals or task.goal_order) and missing:
        rep.fail(f"goal: goals {missing} have no entry in goal2time")
    unknown = [k for k in solution.goal2time if k not in {g.id for g in goals}]
    if unknown:
        rep.fail(f"goal: goal2time names goals {unknown} that the task does not have")
    times = []
    for g in goals:
        if g.id not in solution.goal2time:
            continue
        tg = float(solution.goal2time[g.id])
        k = _sample_at(t, tg)
        if k is None:
            rep.fail(f"goal {g.id}: goal2time {tg:.4f} s is not a sample time of the trajectory")
            continue
        X_WT = placed.tcp_pose(q[k])
        if not g.contains(X_WT):
            errs = g.tolerance.errors(g.X_WG, X_WT)
            shown = ", ".join(f"{name} {val:.4g}" for name, val in errs.items())
            rep.fail(f"goal {g.id}: not reached at t = {tg:.3f} s ({shown})")
        if np.abs(dq[k]).max() > REST:
            rep.fail(f"goal {g.id}: not at rest at t = {tg:.3f} s (|dq| = {np.abs(dq[k]).max():.3g} rad/s)")
        times.append(tg)
    if task.goal_order and times != sorted(times):
        rep.fail(f"goal: goals are not reached in the required order {list(task.goal_order)}")
    rep.checked["goals"] = len(times)


def _check_torque(rep, placed: PlacedScene, t, q, dq, ddq) -> None:
    """Inverse dynamics torque (M ddq + C dq - tau_g) on every sample within the actuator limits."""
    scene = placed.scene
    plant = scene.plant
    pc = scene.plant_context()
    forces = MultibodyForces(plant)
    tau_max = scene.limits.tau_max
    for k in range(len(t)):
        plant.SetPositions(pc, placed.full_q(q[k]))
        v = np.zeros(plant.num_velocities())
        a = np.zeros(plant.num_velocities())
        v[scene.arm_v_index], a[scene.arm_v_index] = dq[k], ddq[k]
        plant.SetVelocities(pc, v)
        forces.SetZero()
        plant.CalcForceElementsContribution(pc, forces)
        tau = plant.CalcInverseDynamics(pc, a, forces)[scene.arm_v_index]
        over = np.abs(tau) > tau_max * (1 + REL) + 1e-6
        if over.any():
            j = int(np.flatnonzero(over)[0])
            rep.fail(f"limit tau: joint J{j + 1} needs {tau[j]:.4g} N·m at t = {t[k]:.3f} s, limit {tau_max[j]:.4g} N·m")
            return


def _check_collisions(rep, placed: PlacedScene, t, q, max_reasons: int, between: bool = True) -> None:
    """The checker (paddings = the scene's margin [m]) at every sample and, with ``between``, along every
    edge; what it rejects is measured pair by pair (:class:`drake_bpo.geometry.mesh_distance.MeshDistance`), which
    names the pair and, near a mesh obstacle, decides on the mesh's real triangles. The samples alone
    take work bounded by their number; the edges are left out of a trajectory that jumps."""
    scene = placed.scene
    try:
        free = list(scene.checker.CheckConfigsCollisionFree([placed.full_q(qk) for qk in q]))
    except RuntimeError:  # FCL's GJK failed somewhere: check one by one (failures count as collisions)
        free = [placed.collision_free(qk, exact=False) for qk in q]
    margin = scene.options.margin
    shown = 0
    for k in (k for k, f in enumerate(free) if not f):
        hit = _hit(placed, q[k], margin)
        if hit is None and scene.mesh_pieces:  # the pieces were too close, the real triangles are not
            free[k] = True
            continue
        if shown < max_reasons:
            shown += 1
            rep.fail(f"collision: {_describe(hit, margin)} at t = {t[k]:.3f} s")
    edges = 0
    if not between:
        rep.checked["edges"] = edges
        return
    for k in range(len(q) - 1):
        if not free[k] or not free[k + 1]:
            continue
        edges += 1
        if placed.edge_free(q[k], q[k + 1], exact=False):
            continue
        found = scene.mesh_distance.edge_too_close(placed, q[k], q[k + 1], scene.options.edge_step_size, margin)
        if found is None and scene.mesh_pieces:  # near a mesh: free on the real triangles
            continue
        s, hit = found if found is not None else (0.5, "too close between the check points")
        hit = "a distance query failed" if hit is None else hit
        rep.fail(f"collision: the motion between t = {t[k]:.3f} and {t[k + 1]:.3f} s comes too close: "
                 f"{_describe(hit, margin)} at t = {t[k] + s * (t[k + 1] - t[k]):.3f} s")
        break
    rep.checked["edges"] = edges


def _hit(placed: PlacedScene, q, margin: float):
    """The closest pair that breaks the margin [m] at arm q [rad] on the placed base
    (:meth:`MeshDistance.too_close`), None when none does, or the string "a distance query failed"."""
    try:
        return placed.scene.mesh_distance.too_close(placed, q, margin)
    except RuntimeError:
        return "a distance query failed"


def _describe(hit, margin: float) -> str:
    """A reason's words for a pair (or a string) that breaks the margin [m]."""
    if hit is None or isinstance(hit, str):
        return f"the robot cannot be checked ({hit or 'no pair found within the margin'})"
    return f"{hit.describe()} (margin {margin * 1e3:.1f} mm)"
