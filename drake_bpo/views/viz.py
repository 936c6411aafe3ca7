"""Meshcat views of a task, a base pose and a solution: live in a browser, or as one static HTML page.

:class:`Viewer` draws a task into a Drake :class:`~pydrake.geometry.Meshcat` (served on localhost,
port 7000 and up by default): the obstacles, the basePlacement box (the allowed base positions, a
translucent box with its edges drawn), and every goal pose as a coordinate triad (x red, y green,
z blue; each under its goal ID in Meshcat's scene tree). :meth:`Viewer.show_base` adds the robot at a
base pose, :meth:`Viewer.show_solution` plays a solution's trajectory as a Meshcat animation and draws
the TCP's path as a line, :meth:`Viewer.show_ghost_base` marks another base placement with a
translucent copy of the robot's first module, and :meth:`Viewer.static_html` writes everything,
animation included, as one self-contained HTML page (no server and no network needed to view it).

The robot is drawn from the illustration geometry of a :class:`~drake_bpo.geometry.scene.Scene` (the same
robot and obstacles the solver checks): each body is one Meshcat path whose pose is set from the
plant's forward kinematics, so no visualizer system has to be wired into the scene's diagram.

Frames: W world, B the robot's base, T the TCP, G a goal. Lengths in m, angles in rad, times in s.
Everything under the Meshcat path :data:`ROOT` belongs to the viewer (see :data:`PATHS`).

Nothing of Drake is imported until a viewer is made.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_bpo.errors import DrakeBpoError, InputError, RobotError, SolutionError

if TYPE_CHECKING:  # pragma: no cover
    from pydrake.geometry import Meshcat
    from pydrake.math import RigidTransform

    from drake_bpo.model.robot import RobotDescription
    from drake_bpo.geometry.scene import PlacedScene, Scene
    from drake_bpo.model.solution import Solution
    from drake_bpo.model.task import Task

ROOT = "/drake_bpo"
PATHS = {
    "obstacles": f"{ROOT}/obstacles",
    "base_placement": f"{ROOT}/base_placement",
    "goals": f"{ROOT}/goals",
    "robot": f"{ROOT}/robot",
    "tcp_path": f"{ROOT}/tcp_path",
    "ghost_bases": f"{ROOT}/ghost_bases",
}
"""Meshcat paths of what the viewer draws (a goal's triad is at ``goals/<goal ID>``, a ghost base at
``ghost_bases/<label>``)."""

BASE_PLACEMENT_COLOR = (0.25, 0.75, 0.35, 0.18)  # RGBA: translucent green
TCP_PATH_COLOR = (0.85, 0.1, 0.55, 1.0)  # RGBA: magenta
GHOST_COLOR = (0.6, 0.3, 0.85, 0.45)  # RGBA: translucent purple
GHOST_PIN_LENGTH = 0.5  # m: the pin above a ghost base that makes it easy to find
TRIAD_LENGTH = 0.1  # m
TRIAD_RADIUS = 0.005  # m

_SHARED: dict[int | None, Meshcat] = {}


def shared_meshcat(port: int | None = None) -> Meshcat:
    """One Meshcat per requested port and process, made on first use (each Meshcat serves its own port,
    so re-running a notebook cell does not open a new one each time).

    Args:
        port: the port to serve on; None: Drake's choice (the first free one from 7000).

    Raises:
        DrakeBpoError: when Meshcat cannot serve on the port (in use, or not allowed).
    """
    if port not in _SHARED:
        _SHARED[port] = new_meshcat(port)
        if port is None:
            _SHARED[_SHARED[None].port()] = _SHARED[None]
    return _SHARED[port]


def new_meshcat(port: int | None = None, *, quiet: bool = False) -> Meshcat:
    """A new Meshcat serving on localhost only.

    Args:
        port: the port; None: the first free one from 7000; 0: any free port.
        quiet: do not log Drake's "Meshcat listening for connections at ..." line (for a Meshcat that
            only makes a static page).

    Raises:
        DrakeBpoError: when Meshcat cannot serve on the port.
    """
    from pydrake.geometry import Meshcat, MeshcatParams

    if port is not None and port != 0 and not 1024 <= port <= 65535:
        raise InputError("--port", "", f"a Meshcat port must be 0 or in 1024..65535, got {port}")
    logger = logging.getLogger("drake")
    level = logger.level
    if quiet:
        logger.setLevel(logging.WARNING)
    try:
        return Meshcat(MeshcatParams(host="localhost", port=port))
    except RuntimeError as e:
        where = f"port {port}" if port else "any port from 7000 to 7999"
        raise DrakeBpoError(f"cannot start Meshcat on {where}: {e}") from None
    finally:
        logger.setLevel(level)


def _rgba(values) -> Any:
    from pydrake.geometry import Rgba

    return Rgba(*[float(v) for v in values])


def _name(text: str) -> str:
    """A Meshcat path element for a name (no '/', which separates path elements)."""
    return str(text).replace("/", "_").strip() or "_"


def as_pose(X_WB: Any) -> RigidTransform:
    """A base pose X_WB from a RigidTransform, a 4x4 matrix, or 3 (x y z [m]) or 6 numbers
    (x y z, then rx ry rz: an axis-angle vector [rad])."""
    from pydrake.math import RigidTransform

    if isinstance(X_WB, RigidTransform):
        return X_WB
    a = np.asarray(X_WB, dtype=float)
    if a.shape == (4, 4):
        return RigidTransform(a)
    if a.ndim == 1 and a.size in (3, 6) and np.isfinite(a).all():
        from drake_bpo.model.space import pose_from_xyz_rotvec

        return pose_from_xyz_rotvec(a)
    raise InputError("--base", "", "a base pose is 3 numbers (x y z in m) or 6 (x y z rx ry rz, axis-angle in "
                     f"rad), all finite, but got {a.tolist()}")


def write_page(path: str | Path, text: str) -> Path:
    """Write an HTML page (UTF-8), its folder created; returns the path. InputError naming the file
    when it cannot be written."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    except OSError as e:
        raise InputError(path, "", f"cannot write: {e.strerror or e}") from None
    return path


def check_solution(task: Task, solution: Solution, file: str | Path = "<solution>",
                   num_joints: int | None = None) -> None:
    """Raise SolutionError when a solution cannot be shown on a task: another task's ID, no samples, or
    (when ``num_joints`` is given) a joint trajectory whose width is not the robot's number of joints."""
    if solution.task_id != task.id:
        raise SolutionError(file, "header.ID", f"the solution is for task {solution.task_id!r}, not {task.id!r}")
    if solution.t.size == 0:
        raise SolutionError(file, "trajectory", "the solution has no trajectory samples")
    if num_joints is not None and solution.n_dof != num_joints:
        raise SolutionError(file, "trajectory.q", f"{solution.n_dof} joint columns, but the robot "
                            f"{list(solution.module_order)} has {num_joints} joints")


class Viewer:
    """A task drawn in Meshcat; the robot is added by :meth:`show_base` or :meth:`show_solution`.

    Args:
        task: the task whose obstacles, basePlacement box and goals are drawn.
        meshcat: draw into this Meshcat (default: the process's shared one for ``port``, see
            :func:`shared_meshcat`). What the viewer drew there before (under :data:`ROOT`) and
            Meshcat's recording are cleared.
        port: the port of the shared Meshcat (ignored when ``meshcat`` is given).
        spec: the robot (default the study's module order; a solution brings its own module order,
            and a solution for a URDF robot must be shown with that robot, ``drake_bpo.model.urdf_robot``).
        frames_per_second: frame rate of the animations [1/s].

    Attributes:
        meshcat: the Meshcat drawn into.
        task: the task.
    """

    def __init__(self, task: Task, *, meshcat: Meshcat | None = None, port: int | None = None,
                 spec: RobotDescription | None = None, frames_per_second: float = 30.0):
        from drake_bpo.model.robot import robot_spec

        self.task = task
        self.meshcat = meshcat if meshcat is not None else shared_meshcat(port)
        self.frames_per_second = float(frames_per_second)
        self._spec = spec or robot_spec()
        self._scenes: dict[tuple, Scene] = {}
        self._robot_drawn: tuple | None = None
        self._body_paths: list[tuple[Any, str]] = []  # (body, meshcat path) of the drawn robot
        self._animated = True  # a Meshcat given may be playing someone's animation: stop it
        self.meshcat.Delete(ROOT)
        self._clear_animation()
        self._draw_obstacles()
        self._draw_base_placement()
        self._draw_goals()
        self.set_default_camera()

    # ---- public -------------------------------------------------------------------------------------
    @property
    def url(self) -> str:
        """The http URL to open in a browser."""
        return self.meshcat.web_url()

    def show_base(self, X_WB: Any, q: np.ndarray | None = None) -> None:
        """Draw the robot with its base B at ``X_WB`` (see :func:`as_pose`) and arm joints ``q`` [rad]
        (default all zero: upright). Stops a solution's animation and removes its TCP path."""
        X_WB = as_pose(X_WB)
        scene = self._scene(self._spec)
        placed = scene.at(X_WB)
        q = np.zeros(scene.num_joints) if q is None else np.asarray(q, dtype=float).ravel()
        if q.size != scene.num_joints or not np.isfinite(q).all():
            raise InputError("q", "", f"expected {scene.num_joints} finite joint angles [rad], got {q.tolist()}")
        self._clear_animation()
        self.meshcat.Delete(PATHS["tcp_path"])
        self._draw_robot(scene)
        self._set_robot(placed, q)

    def show_solution(self, solution: Solution, *, file: str | Path = "<solution>") -> None:
        """Draw the robot at the solution's base pose, its trajectory as an animation (Meshcat's
        recording, played in a loop; the browser's Animations panel plays, pauses and scrubs it) and the
        TCP path as a line.

        Frames are the solution's own samples at ``t``, thinned to at most ``frames_per_second``.

        Args:
            solution: the solution.
            file: the solution's file, named in errors.

        Raises:
            SolutionError: when the solution is for another task or does not fit its robot.
            RobotError: when its module order is not a robot of the bundled module set.
        """
        check_solution(self.task, solution, file)
        spec = self._robot_of(solution, file)
        scene = self._scene(spec)
        check_solution(self.task, solution, file, scene.num_joints)
        self._spec = spec
        self._clear_animation()
        self._draw_robot(scene)
        placed = scene.at(solution.X_WB)
        t = solution.t - solution.t[0]
        idx = self._frame_indices(t)
        mc = self.meshcat
        mc.StartRecording(frames_per_second=self.frames_per_second, set_visualizations_while_recording=False)
        try:
            for i in idx:
                self._set_robot(placed, solution.q[i], time_in_recording=float(t[i]))
        finally:
            mc.StopRecording()
        animation = mc.get_mutable_recording()
        animation.set_loop_mode(type(animation).LoopMode.kLoopRepeat)
        animation.set_repetitions(1_000_000)
        animation.set_autoplay(True)
        mc.PublishRecording()
        self._animated = True
        self._set_robot(placed, solution.q[0])  # the pose shown before the animation plays
        p_WT = self.tcp_positions(solution)
        mc.SetLine(PATHS["tcp_path"], p_WT, line_width=3.0, rgba=_rgba(TCP_PATH_COLOR))

    def show_ghost_base(self, X_WB: Any, label: str, rgba: tuple[float, float, float, float] = GHOST_COLOR) -> str:
        """Draw a translucent "ghost" of the robot's first module (its pedestal) with base B at ``X_WB``
        (see :func:`as_pose`), and a pin of :data:`GHOST_PIN_LENGTH` along B's z above it, at
        ``ghost_bases/<label>`` (the label names it in Meshcat's scene tree). Another base placement
        than the one the robot stands on; the robot and its animation are left alone. Returns the path.
        """
        from pydrake.geometry import Cylinder, Role, Sphere
        from pydrake.math import RigidTransform

        X_WB = as_pose(X_WB)
        scene = self._scene(self._spec)
        placed = scene.at(X_WB)
        path = f"{PATHS['ghost_bases']}/{_name(label)}"
        self.meshcat.Delete(path)
        plant, inspector = scene.plant, scene.scene_graph.model_inspector()
        pc = placed.set_configuration(np.zeros(scene.num_joints))
        top = 0.0  # m: the highest point of the module above B, where the pin starts
        for bi in plant.GetBodyIndices(scene.robot.instances[0]):
            frame_id = plant.GetBodyFrameIdIfExists(bi)
            geometries = inspector.GetGeometries(frame_id, Role.kIllustration) if frame_id else []
            X_WBody = plant.EvalBodyPoseInWorld(pc, plant.get_body(bi))
            body_path = f"{path}/module/{_name(plant.get_body(bi).name())}"
            for k, gid in enumerate(geometries):
                self._set_geometry(inspector, gid, f"{body_path}/{k}", rgba)
                X_BG = X_WB.InvertAndCompose(X_WBody @ inspector.GetPoseInFrame(gid))
                top = max(top, float(_shape_points(inspector.GetShape(gid), X_BG)[:, 2].max()))
            self.meshcat.SetTransform(body_path, X_WBody)
        solid = _rgba((*rgba[:3], max(rgba[3], 0.8)))
        self.meshcat.SetObject(f"{path}/pin/stem", Cylinder(0.008, GHOST_PIN_LENGTH), solid)
        self.meshcat.SetTransform(f"{path}/pin/stem", RigidTransform([0.0, 0.0, GHOST_PIN_LENGTH / 2]))
        self.meshcat.SetObject(f"{path}/pin/head", Sphere(0.03), solid)
        self.meshcat.SetTransform(f"{path}/pin/head", RigidTransform([0.0, 0.0, GHOST_PIN_LENGTH]))
        self.meshcat.SetTransform(f"{path}/pin", X_WB @ RigidTransform([0.0, 0.0, top]))
        return path

    def tcp_positions(self, solution: Solution) -> np.ndarray:
        """p_WT [m] at every sample of the solution, shape (3, N)."""
        placed = self._scene(self._robot_of(solution)).at(solution.X_WB)
        return np.array([placed.tcp_pose(q).translation() for q in solution.q]).T

    def static_html(self, path: str | Path) -> Path:
        """Write what is shown (the animation included) as one self-contained HTML page; returns the path.

        Raises:
            InputError: when the file cannot be written.
        """
        return write_page(path, self.meshcat.StaticHtml())

    def set_default_camera(self) -> None:
        """Look at the task from the front right, above, far enough to see goals, obstacles and the
        basePlacement box."""
        lo, hi = self._extent()
        target = (lo + hi) / 2
        radius = max(float(np.linalg.norm(hi - lo)) / 2, 0.5)
        direction = np.array([1.0, -1.3, 0.9])
        camera = target + 1.9 * radius * direction / np.linalg.norm(direction)
        self.meshcat.SetCameraPose(camera, target)

    # ---- drawing ------------------------------------------------------------------------------------
    def _robot_of(self, solution: Solution, file: str | Path = "<solution>") -> RobotDescription:
        """The robot a solution was made for: the viewer's URDF robot when it is the solution's (else
        RobotError), or the solution's module order."""
        from drake_bpo.model.robot import RobotSpec, robot_spec

        if solution.robot is not None or not isinstance(self._spec, RobotSpec):
            why = self._spec.mismatch(solution)
            if why:
                raise RobotError(file, "robot", why)
            return self._spec
        return robot_spec(solution.module_order, source="moduleOrder")

    def _scene(self, spec: RobotDescription) -> Scene:
        from drake_bpo.geometry.scene import Scene

        if spec.key not in self._scenes:
            self._scenes[spec.key] = Scene(self.task, spec)
        return self._scenes[spec.key]

    def _draw_obstacles(self) -> None:
        """The obstacles as the scene holds them (world-fixed illustration geometry)."""
        from pydrake.geometry import Role

        scene = self._scene(self._spec)
        inspector = scene.scene_graph.model_inspector()
        for gid in inspector.GetGeometries(inspector.world_frame_id(), Role.kIllustration):
            path = f"{PATHS['obstacles']}/{_name(inspector.GetName(gid))}"
            self._set_geometry(inspector, gid, path)

    def _set_geometry(self, inspector, gid, path: str, rgba: Any = None) -> None:
        """One geometry at ``path``, in its illustration colour or in ``rgba`` (4 numbers)."""
        from pydrake.geometry import Rgba

        if rgba is None:
            props = inspector.GetIllustrationProperties(gid)
            rgba = props.GetPropertyOrDefault("phong", "diffuse", Rgba(0.9, 0.9, 0.9, 1.0))
        else:
            rgba = _rgba(rgba)
        self.meshcat.SetObject(path, inspector.GetShape(gid), rgba)
        self.meshcat.SetTransform(path, inspector.GetPoseInFrame(gid))

    def _draw_base_placement(self) -> None:
        """The allowed base positions: a translucent box in the nominal frame N, with its 12 edges."""
        from pydrake.geometry import Box
        from pydrake.math import RigidTransform

        base = self.task.base
        if not base.bounded:
            return
        lo, hi = base.nominal_bounds()
        size = np.maximum(hi - lo, 0.005)
        X_WC = base.X_W_nominal @ RigidTransform((lo + hi) / 2)
        path = PATHS["base_placement"]
        self.meshcat.SetObject(f"{path}/volume", Box(*size), _rgba(BASE_PLACEMENT_COLOR))
        # A translucent box that writes depth hides the translucent obstacles inside it; this one does not.
        self.meshcat.SetProperty(f"{path}/volume/<object>", "material.depthWrite", False)
        self.meshcat.SetTransform(path, X_WC)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size / 2
        edges = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
        start = np.array([corners[a] for a, _ in edges]).T
        end = np.array([corners[b] for _, b in edges]).T
        edge_rgba = _rgba((*BASE_PLACEMENT_COLOR[:3], 0.9))
        self.meshcat.SetLineSegments(f"{path}/edges", start, end, line_width=2.0, rgba=edge_rgba)

    def _draw_goals(self) -> None:
        """One triad per goal pose: x red, y green, z blue, at ``goals/<goal ID>``."""
        from pydrake.geometry import Cylinder, Sphere
        from pydrake.math import RigidTransform, RotationMatrix

        axes = {"x": (RotationMatrix.MakeYRotation(np.pi / 2), (0.9, 0.1, 0.1, 1.0)),
                "y": (RotationMatrix.MakeXRotation(-np.pi / 2), (0.1, 0.75, 0.1, 1.0)),
                "z": (RotationMatrix(), (0.1, 0.2, 0.95, 1.0))}
        for goal in self.task.goals:
            if goal.X_WG is None:
                continue
            path = f"{PATHS['goals']}/{_name(goal.id)}"
            for axis, (R, rgba) in axes.items():
                p = path + "/" + axis
                self.meshcat.SetObject(p, Cylinder(TRIAD_RADIUS, TRIAD_LENGTH), _rgba(rgba))
                # The cylinder's axis is its z; turn it onto the triad axis, from the origin outwards.
                self.meshcat.SetTransform(p, RigidTransform(R, R @ np.array([0.0, 0.0, TRIAD_LENGTH / 2])))
            self.meshcat.SetObject(path + "/origin", Sphere(1.6 * TRIAD_RADIUS), _rgba((0.95, 0.95, 0.95, 1.0)))
            self.meshcat.SetTransform(path, goal.X_WG)

    def _draw_robot(self, scene: Scene) -> None:
        """The robot's illustration geometry, one Meshcat path per body (drawn once per module order)."""
        from pydrake.geometry import Role

        if self._robot_drawn == scene.spec.key and self.meshcat.HasPath(PATHS["robot"]):
            return
        self.meshcat.Delete(PATHS["robot"])
        plant, inspector = scene.plant, scene.scene_graph.model_inspector()
        self._body_paths = []
        for instance in scene.robot.instances:
            for bi in plant.GetBodyIndices(instance):
                body = plant.get_body(bi)
                frame_id = plant.GetBodyFrameIdIfExists(bi)
                geometries = inspector.GetGeometries(frame_id, Role.kIllustration) if frame_id else []
                if not geometries:
                    continue
                path = f"{PATHS['robot']}/{_name(plant.GetModelInstanceName(instance))}/{_name(body.name())}"
                for k, gid in enumerate(geometries):
                    self._set_geometry(inspector, gid, f"{path}/{k}")
                self._body_paths.append((body, path))
        self._robot_drawn = scene.spec.key

    def _set_robot(self, placed: PlacedScene, q: np.ndarray, time_in_recording: float | None = None) -> None:
        """Pose every drawn body for the placed scene's base and arm q [rad] (recorded at
        ``time_in_recording`` [s])."""
        pc = placed.set_configuration(q)
        for body, path in self._body_paths:
            X_WBody = placed.scene.plant.EvalBodyPoseInWorld(pc, body)
            if time_in_recording is None:
                self.meshcat.SetTransform(path, X_WBody)
            else:
                self.meshcat.SetTransform(path, X_WBody, time_in_recording)

    def _frame_indices(self, t: np.ndarray) -> np.ndarray:
        """Indices of the samples to record: the first sample at or after each frame time, and the last."""
        frame_times = np.arange(0.0, t[-1] + 1e-9, 1.0 / self.frames_per_second)
        idx = np.searchsorted(t, frame_times - 1e-9)
        return np.unique(np.append(np.clip(idx, 0, len(t) - 1), len(t) - 1))

    def _clear_animation(self) -> None:
        """Forget Meshcat's recording and stop the browser's animation (by publishing an empty one)."""
        self.meshcat.DeleteRecording()
        if self._animated:
            self.meshcat.PublishRecording()
            self._animated = False

    def _extent(self) -> tuple[np.ndarray, np.ndarray]:
        """World box [m] around the goals, the obstacles (as the scene holds them) and the bounded
        basePlacement box."""
        from pydrake.geometry import Role

        points = [g.X_WG.translation() for g in self.task.goals if g.X_WG is not None]
        inspector = self._scene(self._spec).scene_graph.model_inspector()
        for gid in inspector.GetGeometries(inspector.world_frame_id(), Role.kIllustration):
            points += list(_shape_points(inspector.GetShape(gid), inspector.GetPoseInFrame(gid)))
        if self.task.base.bounded:
            points += list(self.task.base.position_bounds())
        if not points:
            return np.array([-1.0, -1.0, 0.0]), np.array([1.0, 1.0, 1.0])
        pts = np.array(points)
        return pts.min(axis=0), pts.max(axis=0)


def _shape_points(shape: Any, X_WG: RigidTransform) -> np.ndarray:
    """Points [m] in world whose bounding box holds a shape at pose X_WG, shape (k, 3)."""
    from pydrake.geometry import Box, Capsule, Convex, Cylinder, Ellipsoid, Mesh, Sphere

    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        p_GV = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
    else:
        if isinstance(shape, Box):
            half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        elif isinstance(shape, Sphere):
            half = np.full(3, shape.radius())
        elif isinstance(shape, Cylinder):
            half = np.array([shape.radius(), shape.radius(), shape.length() / 2])
        elif isinstance(shape, Capsule):
            half = np.array([shape.radius(), shape.radius(), shape.length() / 2 + shape.radius()])
        elif isinstance(shape, Ellipsoid):
            half = np.array([shape.a(), shape.b(), shape.c()])
        else:
            half = np.zeros(3)
        p_GV = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    return np.array([X_WG.multiply(p) for p in p_GV])


# ---- convenience functions ------------------------------------------------------------------------------
def _task(task: Task | str | Path) -> Task:
    from drake_bpo.model.task import Task, load_task

    return task if isinstance(task, Task) else load_task(task)


def _solution(solution: Solution | str | Path) -> Solution:
    from drake_bpo.model.solution import Solution, load_solution

    return solution if isinstance(solution, Solution) else load_solution(solution)


def show_base(task: Task | str | Path, X_WB: Any, q: np.ndarray | None = None, **kwargs: Any) -> Viewer:
    """A :class:`Viewer` of a task with the robot at base pose X_WB (see :func:`as_pose`) and arm q [rad]."""
    viewer = Viewer(_task(task), **kwargs)
    viewer.show_base(X_WB, q)
    return viewer


def show_solution(task: Task | str | Path, solution: Solution | str | Path, **kwargs: Any) -> Viewer:
    """A :class:`Viewer` of a task playing a solution (or solution file)."""
    viewer = Viewer(_task(task), **kwargs)
    file = solution if isinstance(solution, (str, Path)) else "<solution>"
    viewer.show_solution(_solution(solution), file=file)
    return viewer


def write_html(task: Task | str | Path, solution: Solution | str | Path | None, path: str | Path,
               X_WB: Any = None, *, port: int | None = 0, spec: Any = None) -> Path:
    """Write one self-contained HTML page of a task, with a solution's animation if given, or the robot at
    base pose X_WB if given (X_WB wins over the solution's base pose: the robot is shown there, upright).

    Uses a Meshcat of its own (on ``port``; default any free one), so a notebook's live viewer is left alone.
    ``spec``: the robot (see :class:`Viewer`). Returns the path written.
    """
    task = _task(task)
    viewer = Viewer(task, meshcat=new_meshcat(port, quiet=True), spec=spec)
    if X_WB is not None:
        viewer.show_base(X_WB)
    elif solution is not None:
        file = solution if isinstance(solution, (str, Path)) else "<solution>"
        viewer.show_solution(_solution(solution), file=file)
    return viewer.static_html(path)


# ---- the command line -----------------------------------------------------------------------------------


def write_bench_views(out_dir: str | Path) -> list[Path]:
    """One static HTML page per successful run of a results folder (``drake-bpo bench --html``):
    ``runs/<run_id>/view.html`` beside the run's ``solution.json``. Returns the pages written."""
    pages = []
    for result in sorted(Path(out_dir).glob("runs/*/result.json")):
        solution = result.parent / "solution.json"
        if not solution.is_file():
            continue
        try:
            task_file = json.loads(result.read_text())["task_file"]
        except (OSError, ValueError, KeyError):
            continue
        pages.append(write_html(task_file, solution, result.parent / "view.html"))
    return pages
