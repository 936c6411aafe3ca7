"""The Drake scene of one task: the robot on virtual base joints, the obstacles, a collision checker.

Built once per process and task; a base pose is set per query through the virtual base joints
(prismatic x, y, z in world, then a roll-pitch-yaw ball joint), so nothing is rebuilt per base pose.

Frames: W world, B the robot's base (its first module's ``base`` connector), T the TCP.
Configurations: ``q_full`` is the plant's whole position vector (base joints and arm joints);
``q`` is the arm's joint vector J1..Jn [rad]. :meth:`Scene.full_q` and :meth:`Scene.arm_q` convert.
Drake objects do not pickle: each worker process builds its own Scene.
"""

from __future__ import annotations

import math

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Box, Convex, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import (BallRpyJoint, PrismaticJoint, SpatialInertia, UnitInertia)
from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.framework import Context

from drake_bpo.robot import Limits, RobotInPlant, RobotSpec, add_robot, limits_of, robot_spec
from drake_bpo.task import Shape, Task

OBSTACLE_COLOR = np.array([0.8, 0.45, 0.2, 0.6])  # RGBA


@dataclass(frozen=True)
class SceneOptions:
    """Options of a scene.

    Attributes:
        edge_step_size: joint-space step [rad] at which the collision checker tests straight edges.
        coarse_edge_step: a first pass over each edge at this larger step [rad] rejects most colliding
            edges at a fraction of the cost (measured: 2.3x faster on the edges motion planning tests);
            edges it passes are then checked at ``edge_step_size``. 0 turns it off.
        env_padding: padding [m] added around every robot–obstacle pair in the checker's queries.
        self_padding: padding [m] between the robot's own bodies in the checker's queries.
    """

    edge_step_size: float = 0.05
    coarse_edge_step: float = 0.4
    env_padding: float = 0.0
    self_padding: float = 0.0


def _tiny_inertia() -> SpatialInertia:
    return SpatialInertia(1e-6, np.zeros(3), UnitInertia(1e-6, 1e-6, 1e-6))


class Scene:
    """Robot on virtual base joints plus the task's obstacles, with a SceneGraphCollisionChecker.

    Args:
        task: the task whose obstacles and gravity the scene holds.
        spec: the robot (module order); default the study's robot.
        options: collision-checker settings.
        fixed_base: weld the robot at this base pose X_WB instead of adding virtual base joints (the
            validator's scene).
    """

    def __init__(self, task: Task, spec: RobotSpec | None = None, options: SceneOptions | None = None,
                 fixed_base: RigidTransform | None = None):
        self.task = task
        self.spec = spec or robot_spec()
        self.options = options or SceneOptions()
        self.fixed_base = fixed_base
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(task.gravity, float))
        base_instance = plant.AddModelInstance("virtual_base")
        if fixed_base is None:
            names = ["base_x", "base_y", "base_z", "base_rot"]
            bodies = [plant.AddRigidBody(n, base_instance, _tiny_inertia()) for n in names]
            parent = plant.world_frame()
            self._prismatic = []
            for axis, body in zip(np.eye(3), bodies[:3]):
                j = plant.AddJoint(PrismaticJoint(f"{body.name()}_joint", parent, body.body_frame(), axis,
                                                  -1e3, 1e3))
                self._prismatic.append(j)
                parent = body.body_frame()
            self._ball = plant.AddJoint(BallRpyJoint("base_rot_joint", parent, bodies[3].body_frame()))
            self.robot: RobotInPlant = add_robot(plant, self.spec, bodies[3].body_frame())
        else:
            self._prismatic, self._ball = [], None
            self.robot = add_robot(plant, self.spec, plant.world_frame(), fixed_base)
        self._add_obstacles(plant)
        plant.Finalize()
        self.scene_graph = builder.scene_graph()
        self._exclude_adjacent_modules(plant, self.scene_graph)
        self.diagram = builder.Build()
        self.plant = plant
        self.base_instance = base_instance
        self.limits: Limits = limits_of(plant, self.robot)
        self.arm_q_index = self.robot.position_indices()
        self.arm_v_index = self.robot.velocity_indices()
        self.base_q_index = np.array([j.position_start() for j in self._prismatic]
                                     + ([self._ball.position_start() + k for k in range(3)] if self._ball else []),
                                     dtype=int)
        self.context = self.diagram.CreateDefaultContext()

    # ---- building ----------------------------------------------------------------------------------
    def _add_obstacles(self, plant) -> None:
        world = plant.world_body()
        for oi, obstacle in enumerate(self.task.obstacles):
            for si, shape in enumerate(obstacle.shapes):
                for pi, (geometry, X_WG) in enumerate(_drake_shapes(shape)):
                    name = f"obstacle_{oi}_{obstacle.id}_{si}_{pi}"
                    plant.RegisterCollisionGeometry(world, X_WG, geometry, name, _friction())
                    plant.RegisterVisualGeometry(world, X_WG, geometry, name, OBSTACLE_COLOR)

    def _module_groups(self) -> list[list]:
        """Bodies of each pair of neighbouring modules (each module with the next one)."""
        mods = self.robot.bodies_per_module
        return [mods[i] + (mods[i + 1] if i + 1 < len(mods) else []) for i in range(len(mods))]

    def _exclude_adjacent_modules(self, plant, scene_graph) -> None:
        """SceneGraph filters (used by IK's distance constraints): no collisions between neighbouring
        modules nor within a module. All other robot pairs and every robot–obstacle pair are checked."""
        from pydrake.geometry import CollisionFilterDeclaration

        manager = scene_graph.collision_filter_manager()
        for group in self._module_groups():
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(group)))

    @cached_property
    def checker(self) -> SceneGraphCollisionChecker:
        """The collision checker over the whole q_full (the base joints never move along an edge)."""
        import logging

        instances = [self.base_instance, *self.robot.instances]
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(logging.WARNING)  # the checker announces its context pool at INFO level
        checker = SceneGraphCollisionChecker(
            model=self.diagram, robot_model_instances=instances,
            edge_step_size=self.options.edge_step_size,
            env_collision_padding=self.options.env_padding,
            self_collision_padding=self.options.self_padding,
            implicit_context_parallelism=Parallelism(1))  # one worker = one core; no thread pool
        logger.setLevel(level)
        self._filter_adjacent_modules(checker)
        return checker

    def _filter_adjacent_modules(self, checker: SceneGraphCollisionChecker) -> None:
        """The same filters as :meth:`_exclude_adjacent_modules`, in the checker's own filter matrix."""
        for group in self._module_groups():
            for a in range(len(group)):
                for b in range(a + 1, len(group)):
                    checker.SetCollisionFilteredBetween(group[a], group[b], True)

    # ---- configurations ----------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.arm_q_index)

    def base_coordinates(self, X_WB: RigidTransform) -> np.ndarray:
        """Virtual base joint positions [x, y, z (m), roll, pitch, yaw (rad)] that place B at X_WB."""
        rpy = RollPitchYaw(X_WB.rotation()).vector()
        return np.concatenate([X_WB.translation(), rpy])

    def full_q(self, X_WB: RigidTransform | None, q: np.ndarray) -> np.ndarray:
        """The plant's position vector for base pose X_WB (ignored on a fixed-base scene) and arm q."""
        q_full = np.zeros(self.plant.num_positions())
        if self.base_q_index.size:
            q_full[self.base_q_index] = self.base_coordinates(X_WB if X_WB is not None else RigidTransform())
        q_full[self.arm_q_index] = q
        return q_full

    def arm_q(self, q_full: np.ndarray) -> np.ndarray:
        return np.asarray(q_full)[self.arm_q_index]

    def plant_context(self, context: Context | None = None) -> Context:
        """The plant's context inside a diagram context (default: the scene's own)."""
        return self.plant.GetMyMutableContextFromRoot(context or self.context)

    def set_configuration(self, X_WB: RigidTransform | None, q: np.ndarray, context: Context | None = None) -> Context:
        """Set base pose and arm q in a diagram context; returns the plant context."""
        pc = self.plant_context(context)
        self.plant.SetPositions(pc, self.full_q(X_WB, q))
        return pc

    def tcp_pose(self, X_WB: RigidTransform | None, q: np.ndarray, context: Context | None = None) -> RigidTransform:
        """X_WT: the TCP pose in world at base pose X_WB and arm q."""
        pc = self.set_configuration(X_WB, q, context)
        return self.robot.tcp_frame.CalcPoseInWorld(pc)

    def collision_free(self, X_WB: RigidTransform | None, q: np.ndarray) -> bool:
        """True when the robot at (X_WB, q) is free of obstacles and of itself (checker paddings).

        FCL's GJK can fail on a nearly touching pair (e.g. two capsules 1e-13 m apart raise "The
        origin is outside of the polytope"); a configuration that cannot be checked counts as
        colliding, here and in :meth:`edge_free` and :meth:`min_distance`."""
        try:
            return bool(self.checker.CheckConfigCollisionFree(self.full_q(X_WB, q)))
        except RuntimeError:
            return False

    def edge_free(self, X_WB: RigidTransform | None, q_a: np.ndarray, q_b: np.ndarray, coarse: bool = False) -> bool:
        """True when the straight joint-space segment q_a → q_b is collision-free (checked every
        ``edge_step_size`` rad, after a pass at ``coarse_edge_step``).

        ``coarse=True`` runs only the coarse pass: False is then certain, True means "probably free"
        (a screen for candidates that are fully checked later)."""
        checker, a, b = self.checker, self.full_q(X_WB, q_a), self.full_q(X_WB, q_b)
        step = self.options.coarse_edge_step
        try:
            if step > self.options.edge_step_size:
                checker.set_edge_step_size(step)
                try:
                    free = checker.CheckEdgeCollisionFree(a, b)
                finally:
                    checker.set_edge_step_size(self.options.edge_step_size)
                if not free or coarse:
                    return bool(free)
            return bool(checker.CheckEdgeCollisionFree(a, b))
        except RuntimeError:  # an uncheckable configuration on the edge (see collision_free)
            return False

    def min_distance(self, X_WB: RigidTransform | None, q: np.ndarray, influence: float = 0.1,
                     which: str = "all") -> float:
        """Smallest signed distance [m] (less the checker's padding) over the non-filtered pairs,
        capped at ``influence``: ``which`` = 'all', 'env' (robot–obstacle) or 'self' (robot–robot);
        −inf when the distance query fails (see :meth:`collision_free`)."""
        from pydrake.planning import RobotCollisionType

        try:
            clearance = self.checker.CalcRobotClearance(self.full_q(X_WB, q), influence)
        except RuntimeError:
            return -math.inf
        d = clearance.distances()
        if which != "all":
            wanted = RobotCollisionType.kEnvironmentCollision if which == "env" else RobotCollisionType.kSelfCollision
            d = d[[t == wanted for t in clearance.collision_types()]] if d.size else d
        return float(d.min()) if d.size else influence

    def gravity_torque(self, X_WB: RigidTransform | None, q: np.ndarray, context: Context | None = None) -> np.ndarray:
        """Static joint torques [N·m] needed to hold the arm still at q under the task's gravity."""
        pc = self.set_configuration(X_WB, q, context)
        tau_g = self.plant.CalcGravityGeneralizedForces(pc)
        return -tau_g[self.arm_v_index]


def _friction():
    from pydrake.multibody.plant import CoulombFriction

    return CoulombFriction(0.5, 0.5)


def _drake_shapes(shape: Shape) -> list[tuple[object, RigidTransform]]:
    """Drake geometries (with their poses in world) for one task shape. Meshes become convex pieces."""
    if shape.kind == "box":
        return [(Box(*shape.box), shape.X_WS)]
    if shape.kind == "sphere":
        return [(Sphere(shape.radius), shape.X_WS)]
    if shape.kind == "cylinder":
        return [(Cylinder(shape.radius, shape.length), shape.X_WS)]
    if shape.kind == "mesh":
        from drake_bpo.meshes import convex_pieces

        return [(Convex(str(p)), shape.X_WS) for p in convex_pieces(shape.mesh_file, tuple(shape.scale))]
    raise ValueError(f"unknown shape kind {shape.kind!r}")
