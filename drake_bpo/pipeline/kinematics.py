"""What an optimizer may know of the robot at a task besides ask/tell: its kinematics.

SGD descends on the base parameters through IK solutions, so it needs more than a score per base pose:
the TCP pose (and its Jacobian) at a base pose and arm configuration, whether a configuration is
collision-free, and the solver's cheap reach test. :class:`Kinematics` is that interface, and all of it:
a base pose enters once, ``kinematics.at(X_WB)``, and every query takes the robot placed there.
an optimizer gets this object (``TaskSolver.kinematics``), never the task solver, so nothing it does can
change how the solver scores a base pose. :data:`Kinematics.INTERFACE` lists the members; a test fails
if an optimizer uses anything else.

Frames: W world, B the robot's base, T the TCP, G a goal. Units: m, rad.
"""

from __future__ import annotations

from functools import cached_property
from typing import Callable, ClassVar

import numpy as np
from pydrake.math import RigidTransform

from drake_bpo.pipeline.ik import dls_step_at
from drake_bpo.geometry.scene import PlacedScene, Scene
from drake_bpo.model.task import Goal


class Kinematics:
    """The robot of a scene at a task's goals, for optimizers (see the module doc).

    Args:
        scene: the task's scene (robot on its virtual base joints, obstacles, collision checker).
        goals: the goals in the solver's order.
        reach_test: the solver's reach stage: ``reach_test(placed)`` is '' when every goal passes the
            reach tests from the placed scene's base and the pedestal is clear, else the reason
            (``TaskSolver.reach_stage``).
    """

    #: the members an optimizer may use
    INTERFACE: ClassVar[frozenset[str]] = frozenset(
        {"goals", "q_lower", "q_upper", "at", "tcp_pose", "tcp_in_base", "dls_step", "collision_free",
         "reach_test"})

    def __init__(self, scene: Scene, goals: list[Goal], reach_test: Callable[[PlacedScene], str]):
        self._scene = scene
        self._reach_test = reach_test
        #: the goals (``drake_bpo.model.task.Goal``: ``X_WG``, ``tolerance``), in the solver's order
        self.goals: tuple[Goal, ...] = tuple(goals)
        #: the arm's joint limits [rad]
        self.q_lower: np.ndarray = np.asarray(scene.limits.q_lower, float)
        self.q_upper: np.ndarray = np.asarray(scene.limits.q_upper, float)

    @cached_property
    def _context(self):
        """A diagram context of its own (made on first use: optimizers that need none pay nothing)."""
        return self._scene.diagram.CreateDefaultContext()

    def at(self, X_WB: RigidTransform) -> PlacedScene:
        """The robot with its base B at X_WB (world frame W), for the queries below: bind it once per
        base pose."""
        return self._scene.at(X_WB)

    def tcp_pose(self, placed: PlacedScene, q: np.ndarray) -> RigidTransform:
        """X_WT: the TCP pose in world at the placed base and arm configuration q [rad]."""
        return placed.tcp_pose(q, self._context)

    def tcp_in_base(self, placed: PlacedScene, q: np.ndarray) -> RigidTransform:
        """X_BT: the TCP pose in the base frame at arm configuration q [rad]; it does not depend on the
        base pose but through rounding: Drake composes it from the world poses at the placed base."""
        pc = placed.set_configuration(q, self._context)
        robot = self._scene.robot
        return robot.tcp_frame.CalcPose(pc, robot.base_frame)

    def dls_step(self, placed: PlacedScene, q: np.ndarray, X_WG: RigidTransform, damping: float,
                 max_step: float) -> tuple[np.ndarray, RigidTransform, np.ndarray]:
        """One damped-least-squares IK step toward X_WG from q at the placed base, with the TCP's
        spatial-velocity Jacobian in W: (next q within the limits, X_WT at q, the error at q); see
        :func:`drake_bpo.pipeline.ik.dls_step_at`."""
        return dls_step_at(placed, self._context, q, X_WG, damping, max_step)

    def collision_free(self, placed: PlacedScene, q: np.ndarray) -> bool:
        """True when the robot at arm q [rad] on the placed base keeps the planning margin from
        obstacles and itself."""
        return placed.collision_free(q)

    def reach_test(self, placed: PlacedScene) -> str:
        """'' when every goal passes the solver's reach tests from the placed base (and the pedestal is
        clear), else the reason (~0.03 ms)."""
        return self._reach_test(placed)
