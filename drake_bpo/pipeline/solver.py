"""The task solver: the cost of one base pose.

The stages follow the study's filter order (its Figure 2); each rejects early with its reason:

=====================  =========================================================================
``base``               the base pose lies inside the task's basePlacement box
``reach``              every goal within the arm's reach (sphere and wrist tests, < 0.1 ms), and
                       the pedestal (the first module) clear of obstacles
``ik``                 pose-only IK per goal (``drake_bpo.pipeline.ik``)
``collision_free_ik``  IK solutions clear of obstacles and self by the margin, static torque ok
``motion``             collision-free tour through the goals without RRT (``drake_bpo.pipeline.motion``)
``timing``             time-optimal rest-to-rest timing and the sampled cycle
                       (``drake_bpo.pipeline.timing.time_plan``)
=====================  =========================================================================

Past the base stage the base pose is bound once, ``scene.at(X_WB)`` (a ``drake_bpo.geometry.scene.PlacedScene``):
the reach, IK, motion and timing stages take that, and their queries arm configurations only.

The cost J is the cycle time [s] of the closed tour (the last goal visited → the first → … → the last,
a dwell at each goal); a failure at any stage costs ``failure_cost``. Where the task leaves the order
of the goals free (``allGoalsFulfilled``), the solver chooses it too (``SolverOptions.goal_order``).

The cost is a function of the base pose: the same task, base pose and options give the same result in
any process and after any history (the IK searches every posture from fixed starts, the tour search is
exact and deterministic, and the random numbers of the via search are seeded from the pose itself, see
:func:`pose_rng`). CPU-time limits are the one exception: an evaluation cut short by its ``timeout`` or
by an optimizer's deadline fails where a longer one might not. The solver never raises for a base pose:
a failing Drake solve is a failed stage.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
from pydrake.math import RigidTransform
from pydrake.planning import RobotCollisionType

from drake_bpo.errors import check_ranges
from drake_bpo.pipeline.ik import GoalIK, IKOptions
from drake_bpo.pipeline.kinematics import Kinematics
from drake_bpo.pipeline.motion import MotionOptions, MotionPlanner
from drake_bpo.pipeline.reachability import Precheck, precheck
from drake_bpo.model.robot import Reach, Robot, RobotDescription, robot_spec
from drake_bpo.geometry.scene import DEFAULT_MARGIN, PlacedScene, Scene, SceneOptions
from drake_bpo.model.solution import Solution
from drake_bpo.model.space import rotation_to_rotvec
from drake_bpo.model.task import Task
from drake_bpo.pipeline.timing import Cycle, time_plan

STAGES = ("base", "reach", "ik", "collision_free_ik", "motion", "timing")


@dataclass(frozen=True)
class SolverOptions:
    """Settings of the task solver.

    Attributes:
        failure_cost: cost [s] of a base pose that fails any stage (the study: 20 s on simple, 50 s elsewhere).
        dwell: rest [s] at each goal (the published solution: ~0.1 s).
        timeout: CPU seconds [s] for one evaluation (the study: 10 s, 30 s on edge tasks).
        goal_order: ``"task"``: the solver chooses the order of the goals where the task leaves it
            free (``allGoalsFulfilled``) and keeps the task's order where it fixes it
            (``allGoalsFulfilledInOrder``); ``"file"``: always the order of the task file (the study's
            protocol).
        margin: the clearance [m] the solution keeps from obstacles and between robot bodies that are
            not neighbouring modules, as the validator checks it (``validate(margin=...)``, 1 cm by
            default). The pedestal keeps it too.
        margin_slack: the extra clearance [m] the planner demands where it checks (IK postures, every
            ``scene.edge_step_size`` rad along an edge, via and KTO samples): the timed trajectory's
            samples, which the validator checks, lie between those points. So the planning scene's
            margin is ``margin + margin_slack`` (12 mm by default); ``scene.margin`` is set from them.
        scene: collision-checker settings (edge steps [rad], culling) used while planning.
        precheck: check once, when the solver is built, whether the geometry rigid to the TCP keeps
            ``margin + margin_slack`` from the obstacles at some pose within each goal's tolerance
            (``drake_bpo.pipeline.reachability``); when it cannot at some goal, every base fails at the reach
            stage with that reason. False skips the check.
        ik, motion: stage settings.
    """

    failure_cost: float = 20.0
    dwell: float = 0.1
    timeout: float = 10.0
    goal_order: str = "task"
    margin: float = DEFAULT_MARGIN
    margin_slack: float = 0.002
    scene: SceneOptions = field(default_factory=lambda: SceneOptions(edge_step_size=0.02))
    precheck: bool = True
    ik: IKOptions = field(default_factory=IKOptions)
    motion: MotionOptions = field(default_factory=MotionOptions)

    def __post_init__(self) -> None:
        if self.goal_order not in GOAL_ORDERS:
            raise ValueError(f"goal_order must be one of {', '.join(GOAL_ORDERS)}, but got {self.goal_order!r}")
        check_ranges(self, positive=("timeout",))

    @property
    def planning_scene(self) -> SceneOptions:
        """``scene`` with the planning margin ``margin + margin_slack``."""
        return replace(self.scene, margin=self.margin + self.margin_slack)


#: values of SolverOptions.goal_order
GOAL_ORDERS = ("task", "file")


def pose_rng(X_WB: RigidTransform) -> np.random.Generator:
    """Random numbers for one evaluation, seeded from the base pose's 4×4 matrix rounded to 1e-9 (so
    that the same pose read back from a file or typed as a rotation vector draws the same numbers, and a
    pose 1 µm away draws others)."""
    M = np.round(X_WB.GetAsMatrix4(), 9) + 0.0  # + 0.0: -0.0 and 0.0 alike
    digest = hashlib.blake2b(np.ascontiguousarray(M).tobytes(), digest_size=8).digest()
    return np.random.default_rng(int.from_bytes(digest, "little"))


@dataclass
class Result:
    """The outcome of one evaluation.

    Attributes:
        success: every stage passed.
        cost: cycle time J [s] on success, else the failure cost.
        stage: the last stage reached: the failing one, or 'done'.
        reason: why that stage failed ('' on success).
        X_WB: the evaluated base pose (world frame).
        stage_times: CPU seconds [s] spent per stage.
        ik_solutions: per goal (task order), the collision-free IK postures found [rad].
        order: the goal IDs in the order the tour visits them (the cycle starts and ends at the last).
        configurations: per goal in visiting order, the configuration the tour uses [rad].
        trajectory: the sampled cycle on success (``drake_bpo.pipeline.timing.Cycle``: t [s], q [rad], dq, ddq, goal2time).
        motion_methods: how many segments each method produced ('straight', 'kto', 'via', ...).
        cpu_time: CPU seconds [s] of the whole evaluation.
        score: the value an objective other than the cycle time gave this base [s]
            (:class:`drake_bpo.run.placements.RobustObjective`), None for the plain objective; ``cost``
            stays the cycle time either way (a solution file's cost is its trajectory's duration).
    """

    success: bool
    cost: float
    stage: str
    reason: str
    X_WB: RigidTransform
    stage_times: dict[str, float] = field(default_factory=dict)
    ik_solutions: list[list[np.ndarray]] = field(default_factory=list)
    order: list[str] = field(default_factory=list)
    configurations: list[np.ndarray] = field(default_factory=list)
    trajectory: Cycle | None = None
    motion_methods: dict[str, int] = field(default_factory=dict)
    cpu_time: float = 0.0
    score: float | None = None

    @property
    def objective(self) -> float:
        """What the optimizer minimizes [s]: ``score`` when an objective set one, else ``cost``."""
        return self.cost if self.score is None else float(self.score)

    def summary_dict(self) -> dict:
        """JSON-ready summary (no trajectory)."""
        return {
            "success": self.success, "cost_s": self.cost, "stage": self.stage, "reason": self.reason,
            "base_xyz_m": self.X_WB.translation().tolist(),
            "base_rotvec_rad": rotation_to_rotvec(self.X_WB.rotation()).tolist(),
            "stage_cpu_s": {k: round(v, 6) for k, v in self.stage_times.items()},
            "cpu_s": round(self.cpu_time, 6),
            "ik_solutions_per_goal": [len(s) for s in self.ik_solutions],
            "goal_order": list(self.order),
            "motion_methods": self.motion_methods,
        }

    def report(self) -> str:
        d = self.summary_dict()
        head = (f"success: cycle time {self.cost:.3f} s" if self.success
                else f"failed at stage '{self.stage}': {self.reason} (cost {self.cost:.1f} s)")
        lines = [head,
                 f"base: xyz {np.round(d['base_xyz_m'], 4).tolist()} m, rotvec {np.round(d['base_rotvec_rad'], 4).tolist()} rad",
                 "stage CPU times: " + ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in self.stage_times.items())]
        if self.ik_solutions:
            lines.append(f"IK solutions per goal: {d['ik_solutions_per_goal']}")
        if self.order:
            lines.append("goal order: " + " -> ".join(self.order))
        if self.motion_methods:
            lines.append("motion: " + ", ".join(f"{k} {v}" for k, v in self.motion_methods.items()))
        return "\n".join(lines)

    def to_solution(self, solver: "TaskSolver"):
        """The CoBRA solution of a successful result."""
        if not self.success or self.trajectory is None:
            raise ValueError(f"only a successful result has a solution, but this one failed at {self.stage!r}")
        tr = self.trajectory
        return Solution(task_id=solver.task.id, X_WB=self.X_WB, **solver.spec.solution_fields(), t=tr.t, q=tr.q, dq=tr.dq, ddq=tr.ddq, goal2time=dict(tr.goal2time), cost=self.cost,
                        notes="found by drake_bpo")


_REACH_CACHE: dict[tuple, Reach] = {}


def reach_of(spec: RobotDescription) -> Reach:
    """The reach of a robot (computed once per process and robot)."""
    key = spec.key
    if key not in _REACH_CACHE:
        _REACH_CACHE[key] = Robot(spec).reach
    return _REACH_CACHE[key]


class TaskSolver:
    """Evaluates base poses of one task; builds the scene and its collision checker once.

    Args:
        task: the task (goals must be of type ``reach``; others raise UnsupportedError here).
        spec: the robot (a module order or a URDF robot, ``drake_bpo.model.urdf_robot``); default the study's module order.
        options: stage settings.
        progress: report the build of a large scene on stderr (default: see ``drake_bpo.geometry.scene``).

    The result of :meth:`evaluate` depends on the task, the base pose and the options only (see the
    module doc).
    """

    def __init__(self, task: Task, spec: RobotDescription | None = None, options: SolverOptions | None = None,
                 progress: bool | None = None):
        task.require_supported()
        self.task = task
        self.spec = spec or robot_spec()
        self.options = options or SolverOptions()
        # Every base the solver queries lies in the basePlacement box (the 'base' stage rejects the
        # others first), so the scene holds only the obstacles the robot can reach from there.
        self.scene = Scene(task, self.spec, self.options.planning_scene, base_region=task.base.position_bounds(),
                           progress=progress)
        # Built here, not in the first evaluation: a large scene's checker would use up that
        # evaluation's CPU timeout, and its cost would depend on what was evaluated before.
        self.scene.checker
        self.ik = GoalIK(self.scene, self.options.ik)
        self.motion = MotionPlanner(self.scene, self.options.motion)
        self.reach = reach_of(self.spec)
        self.goals = list(task.ordered_goals())
        self.free_order = self.options.goal_order == "task" and not task.goal_order
        self.torque = "tau" in task.joint_limits
        self._base_bodies = {b.index() for b in self.scene.robot.bodies_per_module[0]}
        #: the reachability precheck (``drake_bpo.pipeline.reachability.Precheck``), None when turned off
        self.precheck: Precheck | None = None
        if self.options.precheck:
            self.precheck = precheck(self.scene, self.goals, self.scene.options.margin)

    @cached_property
    def kinematics(self) -> Kinematics:
        """What an optimizer may know of the robot at this task (``drake_bpo.pipeline.kinematics``): TCP poses,
        DLS steps, the collision test and :meth:`reach_stage` as its reach test."""
        return Kinematics(self.scene, self.goals, self.reach_stage)

    # ---- cheap filters -------------------------------------------------------------------------------
    def reachable(self, X_WB: RigidTransform) -> str:
        """'' if every goal passes the reach tests from X_WB, else the reason."""
        X_BW = X_WB.inverse()
        for g in self.goals:
            X_BG = X_BW @ g.X_WG
            if not self.reach.can_reach(X_BG.translation(), X_BG.rotation().matrix()):
                return f"goal {g.id} out of reach ({np.linalg.norm(X_BG.translation() - self.reach.center):.3f} m from the shoulder)"
        return ""

    def pedestal_free(self, placed: PlacedScene) -> bool:
        """True when the pedestal (the first module, or a URDF's links that no joint moves) is clear of
        obstacles at the placed scene's base."""
        q_full = placed.full_q(np.zeros(self.scene.num_joints))
        try:
            clearance = self.scene.checker.CalcRobotClearance(q_full, 0.01)
        except RuntimeError:  # FCL's GJK failed on a touching pair: cannot be shown clear
            return False
        # obstacles only: at q = 0 an arm may be folded onto its pedestal (a Jaco), which says nothing
        # about the configurations it will take
        d, robot, kinds = clearance.distances(), clearance.robot_indices(), clearance.collision_types()
        env = RobotCollisionType.kEnvironmentCollision
        return not any(d[k] < 0 and robot[k] in self._base_bodies and kinds[k] == env for k in range(len(d)))

    def cheap_reject(self, X_WB: RigidTransform) -> str:
        """The reach stage at base pose X_WB (world frame): :meth:`reach_stage` of ``scene.at(X_WB)``."""
        return self.reach_stage(self.scene.at(X_WB))

    def reach_stage(self, placed: PlacedScene) -> str:
        """The reach stage: '' when every goal passes the reach tests from the placed scene's base and
        the pedestal is clear of obstacles, else the reason (~0.03 ms); every base fails here when the
        precheck found a goal that no base can reach."""
        if self.precheck is not None and not self.precheck.feasible:
            return self.precheck.reason()
        why = self.reachable(placed.X_WB)
        if not why and self.task.obstacles and not self.pedestal_free(placed):
            why = "the robot's base collides with an obstacle"
        return why

    # ---- the pipeline --------------------------------------------------------------------------------
    def evaluate(self, X_WB: RigidTransform, deadline: float | None = None, *,
                 check_base_box: bool = True) -> Result:
        """The cost of base pose X_WB (world frame); see the module doc for the stages.

        Args:
            deadline: absolute ``time.process_time()`` [s] after which the stages give up (an
                optimizer's budget); the solver's own ``timeout`` applies too.
            check_base_box: False skips the ``base`` stage: a base mounted slightly off a planned one
                (``drake_bpo.run.placements``) may lie just outside the basePlacement box. The scene holds
                every obstacle within ``SceneOptions.cull_margin`` (0.5 m) of the robot's reach from
                the box, so bases a few cm outside it are checked exactly.
        """
        opt = self.options
        t_start = time.process_time()
        deadline = min(t_start + opt.timeout, deadline if deadline is not None else math.inf)
        times: dict[str, float] = {}
        res = Result(False, opt.failure_cost, "base", "", X_WB, times)

        def done(stage: str, reason: str = "") -> Result:
            res.stage, res.reason = stage, reason
            res.cpu_time = time.process_time() - t_start
            return res

        t0 = time.process_time()
        if check_base_box and not self.task.base.contains(X_WB):
            times["base"] = time.process_time() - t0
            return done("base", "base pose outside the basePlacement box")
        times["base"] = time.process_time() - t0
        placed = self.scene.at(X_WB)  # the base pose, bound once for the stages below
        t0 = time.process_time()
        why = self.reach_stage(placed)
        times["reach"] = time.process_time() - t0
        if why:
            return done("reach", why)

        t0 = time.process_time()
        times["ik"] = times["collision_free_ik"] = 0.0
        solutions: list[list[np.ndarray]] = []
        for i, g in enumerate(self.goals):
            r = self.ik.solve_goal(i, placed, deadline)
            times["ik"] += r.pose_seconds
            times["collision_free_ik"] += r.clearance_seconds
            solutions.append(r.solutions)
            if not r.solutions:
                res.ik_solutions = solutions
                return done("ik" if not r.pose_found else "collision_free_ik", f"goal {g.id}: {r.reason}")
        # The collision checks of candidate answers count as collision-free IK; the rest is pose IK.
        ik_total = time.process_time() - t0
        times["collision_free_ik"] = max(ik_total - times["ik"], 0.0)
        res.ik_solutions = solutions

        t0 = time.process_time()
        try:
            plan = self.motion.plan(placed, solutions, pose_rng(X_WB), deadline, free_order=self.free_order)
        except RuntimeError as e:  # a Drake failure inside a repair is a failed stage
            times["motion"] = time.process_time() - t0
            return done("motion", f"motion planning failed: {e}")
        times["motion"] = time.process_time() - t0
        res.motion_methods = plan.repairs
        if not plan.success:
            return done("motion", plan.reason)
        res.configurations = plan.configurations
        res.order = [self.goals[k].id for k in plan.order]

        t0 = time.process_time()
        cycle = time_plan(placed, plan, [g.id for g in self.goals], torque=self.torque, dwell=opt.dwell,
                          time_step=self.task.time_step)
        times["timing"] = time.process_time() - t0
        if cycle is None:
            return done("timing", "time-optimal timing failed")
        res.trajectory = cycle
        res.success, res.cost = True, float(cycle.duration)
        return done("done")
