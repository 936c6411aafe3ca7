"""The Drake scene of one task: the robot on virtual base joints, the obstacles, a collision checker.

Built once per process and task; a base pose is set per query through the virtual base joints
(prismatic x, y, z in world, then a roll-pitch-yaw ball joint), so nothing is rebuilt per base pose.

Frames: W world, B the robot's base (its first module's ``base`` connector, or a URDF arm's root link),
T the TCP.
Configurations: ``q_full`` is the plant's whole position vector (base joints and arm joints);
``q`` is the arm's joint vector J1..Jn [rad]. :meth:`PlacedScene.full_q` and :meth:`Scene.arm_q` convert.
One evaluation binds its base pose once: ``scene.at(X_WB)`` is a :class:`PlacedScene`, whose queries
(collision and edge checks, distances, the TCP pose, gravity torques) take arm configurations only. It
is the scene's one per-pose API: no query of the Scene itself takes a base pose.
Drake objects do not pickle: each worker process builds its own Scene.

Large scenes. SceneGraph keeps one filtered pair for every two proximity geometries on the same frame
(all obstacles are on the world frame), in the model and in every context: N obstacles cost O(N²)
memory and registration time per copy (measured: ~60 MB per copy at 1000 boxes, ~240 MB at 2000).
So a scene given the region its base can be in (``base_region``, or a ``fixed_base``) holds only the
obstacles that some robot geometry can come within ``SceneOptions.cull_margin`` of from some base in
that region (:func:`robot_radius`: a bound over every joint configuration); the others cannot change
any collision verdict or any distance up to that margin. Scenes with at least
:data:`PROGRESS_OBSTACLES` obstacle shapes report their build on stderr.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections import deque
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydrake.common import Parallelism
from pydrake.geometry import Box, Capsule, CollisionFilterDeclaration, Convex, Cylinder, Ellipsoid, Mesh, Sphere
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint
from pydrake.multibody.plant import CoulombFriction
from pydrake.multibody.tree import (BallRpyJoint, PrismaticJoint, RevoluteJoint, SpatialInertia, UnitInertia,
                                    WeldJoint)
from pydrake.planning import RobotCollisionType, RobotDiagramBuilder, SceneGraphCollisionChecker
from pydrake.systems.framework import Context

from drake_bpo.errors import check_ranges
from drake_bpo.geometry.collision_screen import CollisionScreen, collision_screen
from drake_bpo.geometry.distance_bounds import free_certificate
from drake_bpo.geometry.mesh_distance import MeshDistance
from drake_bpo.geometry.meshes import convex_pieces
from drake_bpo.model.robot import Limits, RobotDescription, RobotInPlant, add_robot, limits_of, robot_spec
from drake_bpo.model.task import Shape, Task

# tqdm is imported inside _add_obstacles, for its progress bar on large scenes

OBSTACLE_COLOR = np.array([0.8, 0.45, 0.2, 0.6])  # RGBA

#: The clearance [m] a solution keeps from obstacles and between non-neighbouring robot bodies, as the
#: validator checks it and the solver plans it (``SolverOptions.margin``, ``validate(margin=...)``).
DEFAULT_MARGIN = 0.01

#: Scenes with at least this many obstacle shapes print their build progress on stderr.
PROGRESS_OBSTACLES = 200


@dataclass(frozen=True)
class SceneOptions:
    """Options of a scene.

    Attributes:
        edge_step_size: joint-space step [rad] at which the collision checker tests straight edges.
        coarse_edge_step: a first pass over each edge at this larger step [rad] rejects most colliding
            edges at a fraction of the cost (measured: 2.3x faster on the edges motion planning tests);
            edges it passes are then checked at ``edge_step_size``. 0 turns it off.
        margin: the clearance [m] every collision query of the scene demands, robot–obstacle and
            robot–robot (between bodies that are not neighbouring modules): the collision checker's
            environment and self padding, so "collision-free" means "at least this far apart" and
            :meth:`PlacedScene.min_distance` reports distances less it. 0 checks contact only.
        cull_margin: a scene with a base region leaves out the obstacles farther than this [m] from
            every point the robot's geometry can reach from it; distance queries up to this influence
            distance are exact (the solver's largest is 0.1 m).
        exact_meshes: where the checker finds a configuration too close and a mesh obstacle's convex
            piece may be why, :meth:`PlacedScene.collision_free`, :meth:`PlacedScene.edge_free` and
            :meth:`PlacedScene.min_distance` measure the mesh's real triangles instead
            (:class:`drake_bpo.geometry.mesh_distance.MeshDistance`, same paddings); the pieces stick out
            beyond the mesh by centimetres.
        screen: decide configurations by two boolean collision queries where they settle the
            checker's verdict, and by the checker's signed distances only where they do not
            (:mod:`drake_bpo.geometry.collision_screen`: the same verdicts, 2-5x fewer microseconds per
            configuration). False: the checker decides every configuration (the validator's scene).
        bounds: with the screen, settle configurations first by distance bounds between enclosing
            capsules and boxes, compiled (:mod:`drake_bpo.geometry.distance_bounds`): free for certain,
            or colliding for certain between exact shapes; the same verdicts, ~2 µs a configuration
            against the screen's 10–25 µs. Dropped where they settle too few (see the screen).
    """

    edge_step_size: float = 0.05
    coarse_edge_step: float = 0.4
    margin: float = 0.0
    cull_margin: float = 0.5
    exact_meshes: bool = False
    screen: bool = True
    bounds: bool = True

    def __post_init__(self) -> None:
        check_ranges(self, positive=("edge_step_size",))


def _tiny_inertia() -> SpatialInertia:
    return SpatialInertia(1e-6, np.zeros(3), UnitInertia(1e-6, 1e-6, 1e-6))


class Scene:
    """Robot on virtual base joints plus the task's obstacles, with a SceneGraphCollisionChecker.

    Args:
        task: the task whose obstacles and gravity the scene holds.
        spec: the robot (a module order or a URDF robot); default the study's robot.
        options: collision-checker settings.
        fixed_base: hold the robot at this base pose X_WB (the validator's scene): a query with
            ``scene.at(None)`` places the base there. The base stays on the virtual joints rather than
            welded to the world, because a weld puts the robot's first module in the world's weld
            group, and Drake filters collisions within a weld group: the pedestal would never be
            checked against the obstacles (which are on the world body).
        base_region: (lower (3,), upper (3,)) [m]: the box of world positions p_WB the base will be
            queried at (the solver's: the task's basePlacement box). The scene then holds only the
            obstacles the robot can come near from there (see the module doc); queries at bases
            outside the region may miss obstacles. Default: the fixed base's position, else no
            region (every obstacle).
        progress: report the build on stderr; default when the task has at least
            :data:`PROGRESS_OBSTACLES` obstacle shapes.

    Attributes:
        obstacle_shapes: obstacle geometries of the task (mesh obstacles count their convex pieces).
        obstacles_kept: those the scene holds (the others are out of the robot's reach).
        mesh_pieces: GeometryId of every convex piece the scene holds -> (obstacle index, shape index)
            of the mesh shape it is a piece of (``task.obstacles[oi].shapes[si]``).
        robot_radius: bound [m] on the distance of any robot collision geometry from B's origin.
        context: the scene's diagram context, shared by everything that evaluates the plant one query
            at a time (these methods by default, the IK programs, the motion planner, SGD): each use
            sets the configuration it needs before it reads. One context, because each holds a copy
            of SceneGraph's state, which grows with the obstacles (see the module doc).
    """

    def __init__(self, task: Task, spec: RobotDescription | None = None, options: SceneOptions | None = None,
                 fixed_base: RigidTransform | None = None,
                 base_region: tuple[np.ndarray, np.ndarray] | None = None, progress: bool | None = None):
        t_start = time.perf_counter()
        self.task = task
        self.spec = spec or robot_spec()
        self.options = options or SceneOptions()
        self.fixed_base = fixed_base
        if base_region is None and fixed_base is not None:
            p = fixed_base.translation()
            base_region = (p, p)
        self.base_region = None if base_region is None else (np.asarray(base_region[0], float),
                                                              np.asarray(base_region[1], float))
        n_shapes = sum(len(o.shapes) for o in task.obstacles)
        self.progress = n_shapes >= PROGRESS_OBSTACLES if progress is None else bool(progress)
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(task.gravity, float))
        base_instance = plant.AddModelInstance("virtual_base")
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
        self._base_body = bodies[3]  # V: the robot's base B is welded to it
        self.robot: RobotInPlant = add_robot(plant, self.spec, bodies[3].body_frame())
        self.scene_graph = builder.scene_graph()
        self.robot_radius = robot_radius(plant, self.robot, self.scene_graph.model_inspector())
        self.obstacle_shapes = n_shapes
        self.obstacles_kept = self._add_obstacles(plant)
        plant.Finalize()
        self._exclude_adjacent_modules(plant, self.scene_graph)
        self.diagram = builder.Build()
        self.plant = plant
        self.base_instance = base_instance
        self.limits: Limits = limits_of(plant, self.robot)
        self.arm_q_index = self.robot.position_indices()
        self.arm_v_index = self.robot.velocity_indices()
        self.base_q_index = np.array([j.position_start() for j in self._prismatic]
                                     + [self._ball.position_start() + k for k in range(3)], dtype=int)
        self.context = self.diagram.CreateDefaultContext()
        self._min_distance: dict[tuple[float, float], MinimumDistanceLowerBoundConstraint] = {}
        self._say(f"scene built in {time.perf_counter() - t_start:.1f} s")

    # ---- building ----------------------------------------------------------------------------------
    def _say(self, line: str) -> None:
        """A progress line on stderr (stdout is for the commands' machine-readable output)."""
        if self.progress:
            print(f"drake-bpo: {line}", file=sys.stderr, flush=True)

    def _within_reach(self, X_WG: RigidTransform, geometry) -> bool:
        """True when geometry G (pose X_WG) may come within ``cull_margin`` of the robot from some
        base position in the base region (always True without a region)."""
        if self.base_region is None:
            return True
        lo, hi = self.base_region
        p = X_WG.translation()
        gap = float(np.linalg.norm(p - np.clip(p, lo, hi)))  # from G's origin to the region [m]
        return gap <= self.robot_radius + bounding_radius(geometry) + self.options.cull_margin

    def _add_obstacles(self, plant) -> int:
        """Register the obstacle geometries on the world body (those within reach of the base region);
        returns how many were registered."""
        from tqdm import tqdm

        world = plant.world_body()
        shapes = [(oi, obstacle, si, shape) for oi, obstacle in enumerate(self.task.obstacles)
                  for si, shape in enumerate(obstacle.shapes)]
        if self.progress:
            where = "" if self.base_region is None else " (keeping those within the robot's reach of the base region)"
            self._say(f"building the scene: {len(shapes)} obstacle shapes{where} …")
        kept = 0
        self.mesh_pieces = {}
        # A bar on a terminal only: in a log, its redraws would be noise between the two lines.
        bar = tqdm(shapes, desc="drake-bpo: obstacles", unit="shape", file=sys.stderr, mininterval=1.0,
                   leave=False, disable=not (self.progress and sys.stderr.isatty()))
        for oi, obstacle, si, shape in bar:
            for pi, (geometry, X_WG) in enumerate(_drake_shapes(shape)):
                if not self._within_reach(X_WG, geometry):
                    continue
                name = f"obstacle_{oi}_{obstacle.id}_{si}_{pi}"
                gid = plant.RegisterCollisionGeometry(world, X_WG, geometry, name, _friction())
                if shape.kind == "mesh":
                    self.mesh_pieces[gid] = (oi, si)
                plant.RegisterVisualGeometry(world, X_WG, geometry, name, OBSTACLE_COLOR)
                kept += 1
        bar.close()
        if self.progress and self.base_region is not None:
            self._say(f"{kept} obstacle geometries within reach of the base region, the others left out")
        return kept

    def _module_groups(self) -> list[list]:
        """The robot's collision-filter groups: each pair of neighbouring modules, or each URDF link
        with its parent link (``RobotInPlant.filter_groups``)."""
        return self.robot.filter_groups

    def _exclude_adjacent_modules(self, plant, scene_graph) -> None:
        """SceneGraph filters (used by IK's distance constraints): no collisions between neighbouring
        modules nor within a module. All other robot pairs and every robot–obstacle pair are checked."""
        manager = scene_graph.collision_filter_manager()
        for group in self._module_groups():
            manager.Apply(CollisionFilterDeclaration().ExcludeWithin(plant.CollectRegisteredGeometries(group)))

    @cached_property
    def checker(self) -> SceneGraphCollisionChecker:
        """The collision checker over the whole q_full (the base joints never move along an edge).

        Its filters are SceneGraph's (:meth:`_exclude_adjacent_modules`), which it reads when built:
        setting them again pair by pair changed only pairs of bodies without collision geometry and
        re-applied the whole filter matrix to each of its contexts per pair, O(N²) in the obstacles
        each time (9.5 s of the 11 s build at 1000 boxes)."""
        t0 = time.perf_counter()
        self._say("building the collision checker …")
        instances = [self.base_instance, *self.robot.instances]
        logger = logging.getLogger("drake")
        level = logger.level
        logger.setLevel(logging.WARNING)  # the checker announces its context pool at INFO level
        checker = SceneGraphCollisionChecker(
            model=self.diagram, robot_model_instances=instances,
            edge_step_size=self.options.edge_step_size,
            env_collision_padding=self.options.margin,
            self_collision_padding=self.options.margin,
            implicit_context_parallelism=Parallelism(1))  # one worker = one core; no thread pool
        logger.setLevel(level)
        self._say(f"collision checker built in {time.perf_counter() - t0:.1f} s")
        return checker

    @cached_property
    def screen(self) -> CollisionScreen | None:
        """The collision screen in front of :attr:`checker` (``options.screen``), None where it is off
        or could not reproduce the checker's verdicts (:func:`collision_screen`)."""
        if not self.options.screen:
            return None
        certificate = None
        if self.options.bounds:
            certificate = free_certificate(self.plant, self.scene_graph, self.checker, self.robot.joints,
                                           self._base_body, self.base_q_index, self.arm_q_index)
        return collision_screen(self.diagram, self.plant, self.scene_graph, self.checker, certificate)

    def minimum_distance_constraint(self, bound: float, influence: float) -> MinimumDistanceLowerBoundConstraint:
        """MinimumDistanceLowerBoundConstraint(bound [m], influence offset [m]) over q_full, evaluated in
        :attr:`context`; one per (bound, influence), shared by every program that adds it (building one
        visits every pair of proximity geometries: ~0.3 s at 1000 obstacles in reach)."""
        key = (float(bound), float(influence))
        if key not in self._min_distance:
            self._min_distance[key] = MinimumDistanceLowerBoundConstraint(
                self.plant, key[0], self.plant_context(), None, key[1])
        return self._min_distance[key]

    # ---- configurations ----------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.arm_q_index)

    def base_coordinates(self, X_WB: RigidTransform) -> np.ndarray:
        """Virtual base joint positions [x, y, z (m), roll, pitch, yaw (rad)] that place B at X_WB."""
        rpy = RollPitchYaw(X_WB.rotation()).vector()
        return np.concatenate([X_WB.translation(), rpy])

    def base_pose(self, X_WB: RigidTransform | None = None) -> RigidTransform:
        """X_WB itself, or for ``None`` the scene's ``fixed_base`` (the identity on a scene without one)."""
        if X_WB is not None:
            return X_WB
        return self.fixed_base if self.fixed_base is not None else RigidTransform()

    def at(self, X_WB: RigidTransform | None) -> "PlacedScene":
        """The scene with its base B at X_WB (world frame W; ``None``: the scene's ``fixed_base``, the
        identity on a scene without one): the one way to query the scene at a base pose, whose queries
        take arm configurations only. Bind it once per evaluation, where the base pose enters."""
        return PlacedScene(self, X_WB)

    def arm_q(self, q_full: np.ndarray) -> np.ndarray:
        return np.asarray(q_full)[self.arm_q_index]

    def plant_context(self, context: Context | None = None) -> Context:
        """The plant's context inside a diagram context (default: the scene's own)."""
        return self.plant.GetMyMutableContextFromRoot(context or self.context)

    @cached_property
    def mesh_distance(self):
        """The exact distances to the mesh obstacles' triangles
        (:class:`drake_bpo.geometry.mesh_distance.MeshDistance`), built on first use."""
        return MeshDistance(self)

    @property
    def measures_meshes(self) -> bool:
        """True when the scene's collision queries decide near mesh obstacles on their triangles
        (``options.exact_meshes`` and mesh pieces present): then :meth:`PlacedScene.collision_free`
        and the sign of :meth:`PlacedScene.min_distance` are two different exact tests."""
        return self._exact(None)

    def _exact(self, exact: bool | None) -> bool:
        """Whether a rejected configuration goes to the exact mesh check (``exact``, default
        ``options.exact_meshes``): only when the scene holds mesh pieces."""
        return bool(self.mesh_pieces) and (self.options.exact_meshes if exact is None else exact)


class PlacedScene:
    """A scene with its base at one pose X_WB (world frame), for the queries of one evaluation: each
    takes arm configurations q [rad] only. The base coordinates are computed once, here; ``X_WB`` None
    is the scene's ``fixed_base`` (the identity on a scene without one). Made by :meth:`Scene.at`.

    Attributes:
        scene: the scene.
        X_WB: the base pose B in W (a given None resolved: the scene's fixed base, else the identity).
    """

    def __init__(self, scene: Scene, X_WB: RigidTransform | None):
        self.scene, self.X_WB = scene, scene.base_pose(X_WB)
        self._q_base = np.zeros(scene.plant.num_positions())  # the base's coordinates, the arm at 0
        self._q_base[scene.base_q_index] = scene.base_coordinates(self.X_WB)
        self._free_ends: set[bytes] = set()  # edge ends the screen found free (q_full.tobytes())

    @property
    def base_coordinates(self) -> np.ndarray:
        """Virtual base joint positions [x, y, z (m), roll, pitch, yaw (rad)] of the base pose."""
        return self._q_base[self.scene.base_q_index].copy()

    def full_q(self, q: np.ndarray) -> np.ndarray:
        """The plant's position vector for arm q at this base."""
        q_full = self._q_base.copy()
        q_full[self.scene.arm_q_index] = q
        return q_full

    def set_configuration(self, q: np.ndarray, context: Context | None = None) -> Context:
        """Set this base and arm q in a diagram context (default: the scene's own); returns the plant
        context."""
        scene = self.scene
        pc = scene.plant_context(context)
        scene.plant.SetPositions(pc, self.full_q(q))
        return pc

    def tcp_pose(self, q: np.ndarray, context: Context | None = None) -> RigidTransform:
        """X_WT: the TCP pose in world at arm q."""
        return self.scene.robot.tcp_frame.CalcPoseInWorld(self.set_configuration(q, context))

    def gravity_torque(self, q: np.ndarray, context: Context | None = None) -> np.ndarray:
        """Static joint torques [N·m] needed to hold the arm still at q under the task's gravity."""
        scene = self.scene
        tau_g = scene.plant.CalcGravityGeneralizedForces(self.set_configuration(q, context))
        return -tau_g[scene.arm_v_index]

    def collision_free(self, q: np.ndarray, exact: bool | None = None) -> bool:
        """True when the robot at arm q is free of obstacles and of itself (checker paddings); with
        ``exact`` (default ``options.exact_meshes``) a rejection near a mesh obstacle is decided on the
        mesh's triangles.

        FCL's GJK can fail on a nearly touching pair (e.g. two capsules 1e-13 m apart raise "The
        origin is outside of the polytope"); a configuration that cannot be checked counts as
        colliding, here and in :meth:`edge_free` and :meth:`min_distance`."""
        scene = self.scene
        try:
            q_full = self.full_q(q)
            screen = scene.screen
            free = screen.config_free(q_full) if screen is not None else bool(scene.checker.CheckConfigCollisionFree(q_full))
        except RuntimeError:
            free = False
        if free or not scene._exact(exact):
            return free
        return scene.mesh_distance.free(self, q, scene.options.margin)

    def edge_free(self, q_a: np.ndarray, q_b: np.ndarray, coarse: bool = False, exact: bool | None = None,
                  screened: bool = False) -> bool:
        """True when the straight joint-space segment q_a → q_b [rad] is collision-free (checked every
        ``edge_step_size`` rad, after a pass at ``coarse_edge_step``).

        ``coarse=True`` runs only the coarse pass: False is then certain, True means "probably free"
        (a screen for candidates that are fully checked later). ``screened=True`` says the coarse pass
        already passed this segment: only the full pass runs (the same verdict). With ``exact`` (default
        ``options.exact_meshes``) a rejected edge is checked again step by step, the steps the checker
        rejects on the mesh obstacles' triangles."""
        scene = self.scene
        free = self._checker_edge_free(q_a, q_b, coarse, screened and not coarse)
        if free or not scene._exact(exact):
            return free
        opt = scene.options
        step = opt.coarse_edge_step if coarse and opt.coarse_edge_step > opt.edge_step_size else opt.edge_step_size
        return scene.mesh_distance.edge_too_close(self, q_a, q_b, step, opt.margin) is None

    def _checker_edge_free(self, q_a: np.ndarray, q_b: np.ndarray, coarse: bool, screened: bool = False) -> bool:
        """:meth:`edge_free` by the collision checker alone (``screened``: without the coarse pass)."""
        scene = self.scene
        checker, a, b = scene.checker, self.full_q(q_a), self.full_q(q_b)
        step = 0.0 if screened else scene.options.coarse_edge_step
        fine = scene.options.edge_step_size
        screen = scene.screen
        try:
            if screen is not None:  # the same passes, screened
                if step > fine:
                    free = screen.edge_free(a, b, step, self._free_ends)
                    if not free or coarse:
                        return free
                return screen.edge_free(a, b, fine, self._free_ends)
            if step > scene.options.edge_step_size:
                checker.set_edge_step_size(step)
                try:
                    free = checker.CheckEdgeCollisionFree(a, b)
                finally:
                    checker.set_edge_step_size(scene.options.edge_step_size)
                if not free or coarse:
                    return bool(free)
            return bool(checker.CheckEdgeCollisionFree(a, b))
        except RuntimeError:  # an uncheckable configuration on the edge (see collision_free)
            return False

    def min_distance(self, q: np.ndarray, influence: float = 0.1, which: str = "all",
                     exact_below: float | None = None) -> float:
        """Smallest signed distance [m] less the scene's ``margin`` over the non-filtered pairs at arm q,
        capped at ``influence``: ``which`` = 'all', 'env' (robot–obstacle) or 'self' (robot–robot);
        −inf when the distance query fails (see :meth:`collision_free`). With
        ``options.exact_meshes`` a mesh obstacle is measured on its triangles when the checker's
        distance is below ``exact_below`` [m] (default ``influence``): a caller that only compares
        the distance with a threshold passes it and skips the exact query where it cannot matter.

        Raises:
            ValueError: when ``influence`` exceeds ``cull_margin`` on a scene that left obstacles out
                (a distance that far could be to an obstacle it does not hold)."""
        scene = self.scene
        if influence > scene.options.cull_margin and scene.obstacles_kept < scene.obstacle_shapes:
            raise ValueError(f"min_distance: influence {influence} m exceeds the scene's cull_margin "
                             f"{scene.options.cull_margin} m, within which it holds every obstacle")

        try:
            clearance = scene.checker.CalcRobotClearance(self.full_q(q), influence)
        except RuntimeError:
            return -math.inf
        d = clearance.distances()
        if which != "all":
            wanted = RobotCollisionType.kEnvironmentCollision if which == "env" else RobotCollisionType.kSelfCollision
            d = d[[t == wanted for t in clearance.collision_types()]] if d.size else d
        d_min = float(d.min()) if d.size else influence
        if d_min >= (influence if exact_below is None else exact_below) or not scene._exact(None) or which == "self":
            return d_min
        return self._exact_min_distance(q, influence, which)

    def _exact_min_distance(self, q: np.ndarray, influence: float, which: str) -> float:
        """:meth:`min_distance` with the mesh obstacles' triangles instead of their pieces."""
        margin = self.scene.options.margin
        try:
            pairs = self.scene.mesh_distance.pairs(self, q, influence + margin)
        except RuntimeError:
            return -math.inf
        d = [p.distance - margin for p in pairs if which == "all" or p.kind != "self"]
        return min([influence, *d])


def _friction():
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
        return [(Convex(str(p)), shape.X_WS) for p in convex_pieces(shape.mesh_file, tuple(shape.scale))]
    raise ValueError(f"unknown shape kind {shape.kind!r}")


def bounding_radius(shape) -> float:
    """Radius [m] of a ball about the shape's frame origin that holds the shape (inf if unknown)."""
    if isinstance(shape, Box):
        return 0.5 * float(np.linalg.norm([shape.width(), shape.depth(), shape.height()]))
    if isinstance(shape, Sphere):
        return float(shape.radius())
    if isinstance(shape, Cylinder):
        return float(math.hypot(shape.radius(), 0.5 * shape.length()))
    if isinstance(shape, Capsule):
        return float(shape.radius() + 0.5 * shape.length())
    if isinstance(shape, Ellipsoid):
        return float(max(shape.a(), shape.b(), shape.c()))
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        return float(max(np.linalg.norm(hull.vertex(i)) for i in range(hull.num_vertices())))
    return math.inf


def _joint_offset(joint) -> float:
    """Bound [m] on the distance between the origins of a joint's parent and child bodies, over the
    joint's whole range: |p_PF| + |p_FM| + |p_MC| (inf for joint types not handled here)."""
    offset = (np.linalg.norm(joint.frame_on_parent().GetFixedPoseInBodyFrame().translation())
              + np.linalg.norm(joint.frame_on_child().GetFixedPoseInBodyFrame().translation()))
    if isinstance(joint, RevoluteJoint):
        return float(offset)
    if isinstance(joint, WeldJoint):
        return float(offset + np.linalg.norm(joint.X_FM().translation()))
    if isinstance(joint, PrismaticJoint):
        return float(offset + max(abs(joint.position_lower_limit()), abs(joint.position_upper_limit())))
    return math.inf


def robot_radius(plant, robot: RobotInPlant, inspector) -> float:
    """Bound [m] on the distance from the base frame B's origin of any point of the robot's collision
    geometry, for every joint configuration: the joint offsets summed along the kinematic tree from
    B's body (triangle inequality), plus each geometry's offset and bounding radius. Works on an
    unfinalized plant."""
    bodies = {int(b.index()): b for module in robot.bodies_per_module for b in module}
    root = robot.base_frame.body()
    reach = {int(root.index()): float(np.linalg.norm(robot.base_frame.GetFixedPoseInBodyFrame().translation()))}
    edges: dict[int, list[tuple[int, float]]] = {i: [] for i in bodies}
    for ji in plant.GetJointIndices():
        joint = plant.get_joint(ji)
        a, b = int(joint.parent_body().index()), int(joint.child_body().index())
        if a in bodies and b in bodies:
            d = _joint_offset(joint)
            edges[a].append((b, d))
            edges[b].append((a, d))
    queue = deque([int(root.index())])
    while queue:  # a tree: the first path found to a body is its only one
        a = queue.popleft()
        for b, d in edges[a]:
            if b not in reach:
                reach[b] = reach[a] + d
                queue.append(b)
    radius = 0.0
    for i, body in bodies.items():
        for g in plant.GetCollisionGeometriesForBody(body):
            extent = np.linalg.norm(inspector.GetPoseInFrame(g).translation()) + bounding_radius(inspector.GetShape(g))
            radius = max(radius, reach.get(i, math.inf) + float(extent))
    return radius
