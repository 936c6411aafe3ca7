"""The task model and the reader/writer of CoBRA task files (format version ``"2022"``).

Units: lengths in m, angles in rad, times in s. Frames: ``W`` is the world frame; a pose ``X_AB`` is the
pose of frame B in frame A (Drake's monogram notation), a :class:`pydrake.math.RigidTransform`. Raw 4x4
lists exist only at the JSON boundary (:mod:`drake_bpo.model.jsonio`, whose readers this module calls; jsonio
knows JSON types only). :class:`Tolerance` and the tolerated-pose reader live in :mod:`drake_bpo.model.tolerance`,
:class:`Goal` and the registry of goal types (one parser per type) in :mod:`drake_bpo.model.goals`; their names
are importable from here as well.

A task file lies at ``<package_dir>/<header.ID>.json``; mesh paths inside it are relative to that
package folder (for the BPO24 data: ``tasks/``) and must stay inside it.

Loading checks everything the rest of drake_bpo relies on and raises :class:`~drake_bpo.errors.TaskError`
naming the file and the field (e.g. ``goals[1].goalPose.nominal``). Valid input that drake_bpo cannot
solve yet (e.g. an ``at`` goal) loads fine; :meth:`Task.require_supported` raises
:class:`~drake_bpo.errors.UnsupportedError` for it (for goals, the goal registry says which types are solvable).
"""

from __future__ import annotations

import copy
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any, Mapping

import numpy as np
from pydrake.math import RigidTransform

from drake_bpo.errors import TaskError, UnsupportedError
from drake_bpo.model.goals import (
    GOAL_TYPES,
    SUPPORTED_GOAL_TYPES,
    Goal,
    read_goal_type,
    unsupported_reason,
)
from drake_bpo.model.jsonio import (
    Fields,
    Source,
    expect_number,
    join,
    parse_json_text,
    pose_to_json,
    read_json_file,
    write_json_atomic,
)
from drake_bpo.model.tolerance import PROJECTIONS, Tolerance, read_tolerated_pose
from drake_bpo.model.tolerance import rotation_angle  # noqa: F401  (the old import path)

__all__ = [
    "FORMAT_VERSION", "GOAL_TYPES", "SUPPORTED_GOAL_TYPES", "SHAPE_KINDS", "JOINT_PARTS", "PROJECTIONS",
    "Tolerance", "Goal", "Shape", "Obstacle", "BasePlacement", "Task",
    "load_task", "load_task_str", "task_from_dict", "task_to_dict", "write_task",
]

#: The only task format version drake_bpo reads and writes.
FORMAT_VERSION = "2022"
#: Obstacle geometry types the format defines.
SHAPE_KINDS = ("box", "sphere", "cylinder", "mesh")
#: Parts of a ``joint`` constraint: position, velocity, acceleration limits, static torque incl. gravity.
JOINT_PARTS = ("q", "dq", "ddq", "tau")
#: Constraint types the format defines.
CONSTRAINT_TYPES = ("joint", "collisionFree", "selfCollisionFree", "allGoalsFulfilled",
                    "allGoalsFulfilledInOrder", "basePlacement", "endEffector")
_TOP_LEVEL_KEYS = ("header", "frames", "obstacles", "objects", "constraints", "goals")
#: A base whose position may vary by at most this much per nominal axis [m] counts as fixed.
FIXED_BASE_TOL = 1e-3
_DEFAULT_TIME_STEP = 0.01
_DEFAULT_GRAVITY = (0.0, 0.0, -9.81)


# --------------------------------------------------------------------------------------- the model


@dataclass(frozen=True, eq=False)
class Shape:
    """One collision geometry of an obstacle, placed at ``X_WS`` (pose of shape frame S in world W).

    Geometry is centred on S: ``box`` holds full side lengths along S's x, y, z [m]; a sphere has
    ``radius`` [m]; a cylinder has ``radius`` and ``length`` (height along S's z) [m]; a mesh has an
    absolute, resolved ``mesh_file`` and a per-axis ``scale`` (mesh units to m, e.g. 0.001 for mm).
    """

    kind: str
    X_WS: RigidTransform
    box: tuple[float, float, float] | None = None
    radius: float | None = None
    length: float | None = None
    mesh_file: Path | None = None
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        needs = {"box": ("box",), "sphere": ("radius",), "cylinder": ("radius", "length"),
                 "mesh": ("mesh_file",)}
        if self.kind not in needs:
            raise ValueError(f"Shape: unknown kind {self.kind!r} (known: {', '.join(SHAPE_KINDS)})")
        for name in needs[self.kind]:
            if getattr(self, name) is None:
                raise ValueError(f"Shape: a {self.kind} needs {name}")
        sizes = list(self.box or ()) + [v for v in (self.radius, self.length) if v is not None]
        if any(not (math.isfinite(v) and v > 0) for v in list(sizes) + list(self.scale)):
            raise ValueError("Shape: sizes and scale must be positive and finite")


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A static obstacle: its ``ID``, optional name and collision shapes (world poses).

    ``raw`` is the obstacle's JSON object as read (visual geometry etc. is written back from it).
    """

    id: str
    name: str | None
    shapes: tuple[Shape, ...]
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)


@dataclass(frozen=True, eq=False)
class BasePlacement:
    """Where the robot base frame B may be: a nominal pose ``X_W_nominal`` (N) and a tolerance.

    ``projection``/``intervals`` as in :class:`Tolerance`: ``x, y, z`` bound ``p_NB`` in the NOMINAL
    frame's axes [m]; the base rotation is free unless a rotational projection (``Theta_R``) is listed.
    No projection (a CoBRA basePlacement without tolerance) means the base is fixed at the nominal pose.
    """

    X_W_nominal: RigidTransform
    projection: tuple[str, ...] = ()
    intervals: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    def __post_init__(self) -> None:
        tol = Tolerance(self.projection, self.intervals)  # validates, freezes the array
        object.__setattr__(self, "projection", tol.projection)
        object.__setattr__(self, "intervals", tol.intervals)

    @classmethod
    def unconstrained(cls) -> BasePlacement:
        """The base of a task without basePlacement constraint: anywhere, any rotation."""
        return cls(RigidTransform(), ("x", "y", "z"), np.array([[-np.inf, np.inf]] * 3))

    @property
    def tolerance(self) -> Tolerance:
        """The placement tolerance around ``X_W_nominal``."""
        return Tolerance(self.projection, self.intervals)

    def nominal_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower (3,), upper (3,))`` [m] of ``p_NB`` in the nominal frame's axes (±inf if free)."""
        return self.tolerance.nominal_box()

    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower (3,), upper (3,))`` [m] of the base position ``p_WB`` in WORLD coordinates.

        The tolerance box lives in the nominal frame's axes; for a rotated nominal this is the world
        axis-aligned bounding box of the rotated box (so it may contain positions that
        :meth:`contains` rejects). For the BPO24 tasks the nominal is the identity and both agree.
        """
        lo_n, hi_n = self.nominal_bounds()
        R = self.X_W_nominal.rotation().matrix()
        p = self.X_W_nominal.translation()
        with np.errstate(invalid="ignore"):
            a, b = R * lo_n[None, :], R * hi_n[None, :]
        a = np.where(R == 0.0, 0.0, a)
        b = np.where(R == 0.0, 0.0, b)
        return p + np.minimum(a, b).sum(axis=1), p + np.maximum(a, b).sum(axis=1)

    def contains(self, X_WB: RigidTransform, slack: float = 1e-9) -> bool:
        """True if the base pose ``X_WB`` satisfies the placement tolerance (each bound + slack)."""
        return self.tolerance.contains(self.X_W_nominal, X_WB, slack)

    @property
    def bounded(self) -> bool:
        """True if the allowed base positions lie in a finite box."""
        lo, hi = self.nominal_bounds()
        return bool(np.isfinite(lo).all() and np.isfinite(hi).all())

    @property
    def is_fixed(self) -> bool:
        """True when the base position cannot move: no tolerance, or every bound within 1 mm."""
        lo, hi = self.nominal_bounds()
        return bool(np.isfinite(lo).all() and np.isfinite(hi).all()
                    and max(np.abs(lo).max(), np.abs(hi).max()) <= FIXED_BASE_TOL + 1e-12)

    @property
    def rotation_free(self) -> bool:
        """True unless the placement constrains the base rotation."""
        return self.tolerance.max_angle() is None


@dataclass(frozen=True, eq=False)
class Task:
    """A CoBRA task.

    Attributes:
        id: ``header.ID``, e.g. ``'Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/0'``.
        path: absolute path of the task file (for a task read from a string: the given name).
        package_dir: absolute folder that mesh paths are relative to (the file is at ``<package_dir>/<id>.json``).
        version: the format version (always :data:`FORMAT_VERSION`).
        time_step: ``header.timeStepSize`` [s], the trajectory sample time.
        gravity: ``header.gravity`` [m/s², world frame], shape (3,).
        goals: in file order (see :meth:`ordered_goals`).
        obstacles: static obstacles.
        base: where the robot base may be placed.
        joint_limits: which joint limits apply: subset of ``{'q', 'dq', 'ddq', 'tau'}``.
        collision_free: robot must not collide with obstacles.
        self_collision_free: robot must not collide with itself.
        all_goals: every goal must be fulfilled (``allGoalsFulfilled`` or ``allGoalsFulfilledInOrder``).
        goal_order: goal IDs of ``allGoalsFulfilledInOrder``, or None if the order is free.
        header: the header object as read.
        raw: the whole task JSON as read (parsed, unchecked parts included).
    """

    id: str
    path: Path
    package_dir: Path
    version: str
    time_step: float
    gravity: np.ndarray
    goals: tuple[Goal, ...]
    obstacles: tuple[Obstacle, ...]
    base: BasePlacement
    joint_limits: frozenset[str]
    collision_free: bool
    self_collision_free: bool
    all_goals: bool
    goal_order: tuple[str, ...] | None
    header: dict = field(repr=False)
    raw: dict = field(repr=False)

    def goal(self, goal_id: str) -> Goal:
        """The goal with this ID (KeyError if there is none)."""
        for g in self.goals:
            if g.id == goal_id:
                return g
        raise KeyError(goal_id)

    def ordered_goals(self) -> tuple[Goal, ...]:
        """Goals in the order of ``allGoalsFulfilledInOrder`` (goals it does not list follow in file
        order), or in file order if no order is given."""
        if not self.goal_order:
            return self.goals
        by_id = {g.id: g for g in self.goals}
        first = [by_id[i] for i in self.goal_order]
        return tuple(first + [g for g in self.goals if g.id not in set(self.goal_order)])

    def unsupported(self) -> list[str]:
        """Messages ``"FILE: FIELD: reason"`` for everything in the task drake_bpo cannot solve yet."""
        where = str(self.path)
        out: list[str] = []
        if not self.goals:
            out.append(f"{where}: goals: the task has no goals")
        for i, g in enumerate(self.goals):
            reason = unsupported_reason(g.type)
            if reason:
                out.append(f"{where}: goals[{i}]: {reason}")
            if any(c for c in g.constraints):
                out.append(f"{where}: goals[{i}].constraints: goal-local constraints are not supported yet")
        for i, c in enumerate(self.raw.get("constraints") or []):
            if isinstance(c, dict) and c.get("type") == "endEffector":
                out.append(f"{where}: constraints[{i}]: constraint type 'endEffector' is not supported yet")
        if self.raw.get("objects"):
            out.append(f"{where}: objects: task objects are not supported yet")
        if not self.base.bounded:
            out.append(f"{where}: constraints: an unbounded base position (no basePlacement tolerance "
                       "box) is not supported yet")
        return out

    def require_supported(self) -> None:
        """Raise :class:`UnsupportedError` (first problem of :meth:`unsupported`) unless drake_bpo
        can solve this task: only goals of a type the registry marks supported (``reach``, see
        :mod:`drake_bpo.model.goals`), no goal-local or end-effector constraints, a bounded base box."""
        problems = self.unsupported()
        if problems:
            raise UnsupportedError(problems[0])

    def summary(self) -> str:
        """A multi-line human-readable summary (used by ``drake-bpo inspect``)."""
        goal_types = Counter(g.type for g in self.goals)
        shape_kinds = Counter(s.kind for o in self.obstacles for s in o.shapes)
        lines = [
            f"task {self.id}",
            f"  file: {self.path}",
            f"  package folder: {self.package_dir}",
            f"  format {self.version}, time step {self.time_step:g} s, gravity "
            f"[{', '.join(f'{v:g}' for v in self.gravity)}] m/s^2",
            f"  goals: {len(self.goals)} ({_counts(goal_types)})",
            "  goal order: " + (" -> ".join(g.id for g in self.ordered_goals())
                                + ("" if self.goal_order else " (file order; order is free)")),
            f"  obstacles: {len(self.obstacles)} with {sum(shape_kinds.values())} shapes"
            + (f" ({_counts(shape_kinds)})" if shape_kinds else ""),
            "  constraints: joint limits " + (", ".join(p for p in JOINT_PARTS if p in self.joint_limits)
                                              or "none")
            + f"; collision-free: {_yes(self.collision_free)}"
            + f"; self-collision-free: {_yes(self.self_collision_free)}"
            + f"; all goals: {_yes(self.all_goals)}" + (" (in order)" if self.goal_order else ""),
            "  base: " + _describe_base(self.base),
        ]
        problems = self.unsupported()
        lines.append("  supported: yes" if not problems
                     else "  supported: no: " + "; ".join(p.split(": ", 1)[1] for p in problems))
        return "\n".join(lines)


def _counts(counter: Counter) -> str:
    return ", ".join(f"{k}: {v}" for k, v in sorted(counter.items()))


def _yes(flag: bool) -> str:
    return "yes" if flag else "no"


def _describe_base(base: BasePlacement) -> str:
    p = base.X_W_nominal.translation()
    text = f"nominal position [{', '.join(f'{v:g}' for v in p)}] m"
    if base.tolerance.is_exact:
        return text + ", fixed (no tolerance)"
    parts = [f"{name} in [{lo:g}, {hi:g}]" for name, (lo, hi) in zip(base.projection, base.intervals)]
    text += ", tolerance " + ", ".join(parts) + " (nominal frame)"
    lo, hi = base.position_bounds()
    text += "; world box [" + ", ".join(f"{a:g}..{b:g}" for a, b in zip(lo, hi)) + "] m"
    text += "; fixed" if base.is_fixed else ""
    text += "; rotation free" if base.rotation_free else f"; rotation within {base.tolerance.max_angle():g} rad"
    return text


# ------------------------------------------------------------------------------------------- reading


def load_task(path: str | Path, package_dir: Path | None = None) -> Task:
    """Read a CoBRA task file.

    Args:
        path: the task JSON file.
        package_dir: folder that mesh paths are relative to. Default: derived from ``header.ID`` (the
            file lies at ``<package_dir>/<ID>.json``); if the path does not end with the ID, the
            file's own folder.

    Raises:
        TaskError: missing file, bad JSON or bad content; the message names the file and the field.
    """
    data = read_json_file(path, TaskError)
    return _Parser(Source(str(path), TaskError), Path(path), package_dir).task(data)


def load_task_str(text: str, name: str = "<string>", package_dir: Path | None = None) -> Task:
    """Parse a CoBRA task from JSON text; ``name`` stands for the file in messages and for deriving
    ``package_dir`` (default: the current folder)."""
    src = Source(name, TaskError)
    return _Parser(src, Path(name), package_dir).task(parse_json_text(text, src))


def task_from_dict(data: Any, path: str | Path = "<dict>", package_dir: Path | None = None) -> Task:
    """Build a :class:`Task` from parsed JSON (as :func:`load_task` does after reading the file)."""
    src = Source(str(path), TaskError)
    return _Parser(src, Path(path), package_dir).task(copy.deepcopy(data))


def _derive_package_dir(path: Path, task_id: str) -> Path:
    """``<package_dir>`` such that ``path == <package_dir>/<task_id>.json``, else ``path``'s folder."""
    file = path.resolve()
    pid = PurePosixPath(task_id)
    if file.suffix == ".json" and not pid.is_absolute() and not {"..", "."} & set(pid.parts):
        stem = file.with_suffix("").parts
        n = len(pid.parts)
        if len(stem) > n and tuple(stem[-n:]) == pid.parts:
            return Path(*stem[:-n])
    return file.parent


class _Parser:
    """Turns one task's parsed JSON into the model; every failure is a TaskError with a field path.

    The JSON walk is :class:`~drake_bpo.model.jsonio.Fields` (one call reads and checks a field); goals are read
    by their type's parser from the registry (:mod:`drake_bpo.model.goals`).
    """

    def __init__(self, src: Source, path: Path, package_dir: Path | None):
        self.src = src
        self.path = path
        self.package_dir = package_dir

    def fail(self, field: str, reason: str):
        self.src.fail(field, reason)

    # -- top level

    def task(self, data: Any) -> Task:
        root = Fields.of(data, "", self.src)
        for key in root.obj:
            if key not in _TOP_LEVEL_KEYS:
                self.fail(str(key), f"unknown top-level field (the format defines {', '.join(_TOP_LEVEL_KEYS)})")
        header = root.fields("header")
        version, task_id, time_step, gravity = self.header(header)
        pkg = self.package_dir if self.package_dir is not None else _derive_package_dir(self.path, task_id)
        try:
            pkg = Path(pkg).resolve()
        except (OSError, RuntimeError) as exc:
            self.fail("", f"cannot resolve the package folder {pkg}: {exc}")
        self.package_dir = pkg

        if root.has("frames") and not isinstance(root.obj["frames"], (dict, list)):
            root.fields("frames")  # an object or an array: fails as "expected an object"
        root.array("objects", optional=True)

        goals = self.goals(root.array("goals", min_length=1))
        obstacles = self.obstacles(root.array("obstacles", default=[]))
        cons = self.constraints(root.array("constraints", default=[]), goals)
        try:
            path = self.path.resolve() if self.path.name not in ("<string>", "<dict>") else self.path
        except (OSError, RuntimeError):
            path = self.path
        return Task(id=task_id, path=path, package_dir=pkg, version=version, time_step=time_step,
                    gravity=gravity, goals=goals, obstacles=obstacles, header=dict(header.obj), raw=root.obj,
                    **cons)

    def header(self, h: Fields) -> tuple[str, str, float, np.ndarray]:
        version = h.value("version")
        if not isinstance(version, str) or version != FORMAT_VERSION:
            h.fail("version", f"unsupported format version {version!r} "
                              f"(drake_bpo reads version {FORMAT_VERSION!r} only)")
        task_id = h.string("ID", nonempty=True)
        time_step = h.number("timeStepSize", default=_DEFAULT_TIME_STEP, positive=True)
        gravity = h.vector("gravity", default=list(_DEFAULT_GRAVITY), length=3)
        gravity.setflags(write=False)
        for key in ("taskName", "date"):
            h.string(key, optional=True)
        for key in ("author", "affiliation", "email", "tags"):
            h.strings(key, optional=True)
        return version, task_id, time_step, gravity

    @staticmethod
    def unique_id(fields: Fields, kind: str, seen: dict[str, int], i: int) -> str:
        """The ``ID`` of the ``i``-th goal or obstacle (``kind``), refused when an earlier one has it
        (``seen``: ID -> index, updated)."""
        item_id = fields.string("ID", nonempty=True)
        if item_id in seen:
            fields.fail("ID", f"{kind} ID {item_id!r} is used twice (also {kind}s[{seen[item_id]}])")
        seen[item_id] = i
        return item_id

    # -- goals

    def goals(self, items: list) -> tuple[Goal, ...]:
        """What every goal has (ID, type, returnToGoal, goal-local constraints); the rest is read by the
        parser of the goal's type (:func:`drake_bpo.model.goals.read_goal_type`)."""
        goals: list[Goal] = []
        seen: dict[str, int] = {}
        for i, item in enumerate(items):
            g = Fields.of(item, join("goals", i), self.src)
            gid = self.unique_id(g, "goal", seen, i)
            goal_type = read_goal_type(g)
            X, tol, duration = goal_type.parse(g)
            g.string("returnToGoal", optional=True)
            local = g.array("constraints", default=[])
            for j, c in enumerate(local):
                self.constraint_type(c, join(g.at("constraints"), j))
            goals.append(Goal(id=gid, type=goal_type.name, X_WG=X, tolerance=tol, duration=duration,
                              constraints=tuple(local), raw=g.obj))
        for i, goal in enumerate(goals):
            ref = goal.raw.get("returnToGoal")
            if ref is not None and ref not in seen:
                self.fail(join(join("goals", i), "returnToGoal"), f"refers to goal {ref!r}, which does not exist")
        return tuple(goals)

    # -- obstacles

    def obstacles(self, items: list) -> tuple[Obstacle, ...]:
        out: list[Obstacle] = []
        seen: dict[str, int] = {}
        for i, item in enumerate(items):
            o = Fields.of(item, join("obstacles", i), self.src)
            oid = self.unique_id(o, "obstacle", seen, i)
            name = o.string("name", optional=True)
            o.array("visual", optional=True)
            collision = o.array("collision", min_length=1)
            shapes = tuple(self.shape(c, join(o.at("collision"), j)) for j, c in enumerate(collision))
            out.append(Obstacle(id=oid, name=name, shapes=shapes, raw=o.obj))
        return tuple(out)

    def shape(self, value: Any, path: str) -> Shape:
        d = Fields.of(value, path, self.src)
        kind = d.string("type")
        if kind not in SHAPE_KINDS:
            d.fail("type", f"unknown obstacle type {kind!r} (the format defines {', '.join(SHAPE_KINDS)})")
        X = d.pose("pose") if d.has("pose") else RigidTransform()
        params = d.fields("parameters")

        def size(key: str) -> float:
            return params.number(key, positive=True)

        if kind == "box":
            return Shape(kind, X, box=(size("x"), size("y"), size("z")))
        if kind == "sphere":
            return Shape(kind, X, radius=size("r"))
        if kind == "cylinder":
            return Shape(kind, X, radius=size("r"), length=size("z"))
        scale_value = params.value("scale", default=1.0)
        if isinstance(scale_value, list):
            scale = tuple(float(v) for v in params.vector("scale", length=3))
            for k, v in enumerate(scale):
                if not v > 0:
                    self.fail(join(params.at("scale"), k), f"must be positive, got {v:g}")
        else:
            s = expect_number(scale_value, params.at("scale"), self.src, positive=True)
            scale = (s, s, s)
        mesh = self.mesh_file(params.string("file", nonempty=True), params.at("file"))
        return Shape(kind, X, mesh_file=mesh, scale=scale)  # type: ignore[arg-type]

    def mesh_file(self, rel: str, path: str) -> Path:
        """Resolve a mesh path (the string at ``path``) against the package folder; it must exist and lie
        inside it."""
        root = self.package_dir
        assert root is not None
        if PurePosixPath(rel).is_absolute() or PureWindowsPath(rel).is_absolute() or PureWindowsPath(rel).drive:
            self.fail(path, f"mesh file {rel!r} is an absolute path; it must be relative to the task's "
                            f"package folder {root}")
        try:
            full = (root / rel).resolve()
        except (OSError, RuntimeError) as exc:
            self.fail(path, f"mesh file {rel!r} cannot be resolved: {exc}")
        if not full.is_relative_to(root):
            self.fail(path, f"mesh file {rel!r} lies outside the task's package folder {root}")
        if not full.is_file():
            self.fail(path, f"mesh file {rel!r} does not exist (looked for {full})")
        return full

    # -- constraints

    def constraint_type(self, value: Any, path: str) -> str | None:
        """Check a constraint entry's shape; returns its type (None for the empty constraint)."""
        if value is None:
            return None
        d = Fields.of(value, path, self.src)
        if not d.obj:
            return None
        ctype = d.string("type")
        if ctype not in CONSTRAINT_TYPES:
            d.fail("type", f"unknown constraint type {ctype!r} (the format defines {', '.join(CONSTRAINT_TYPES)})")
        return ctype

    def constraints(self, items: list, goals: tuple[Goal, ...]) -> dict[str, Any]:
        joint: set[str] = set()
        collision = self_collision = all_goals = False
        order: tuple[str, ...] | None = None
        base: BasePlacement | None = None
        goal_ids = {g.id for g in goals}
        for i, c in enumerate(items):
            cp = join("constraints", i)
            ctype = self.constraint_type(c, cp)
            if ctype is None:
                continue
            f = Fields(c, cp, self.src)
            if ctype == "joint":
                joint.update(self.joint_parts(f))
            elif ctype == "collisionFree":
                collision = True
            elif ctype == "selfCollisionFree":
                self_collision = True
            elif ctype == "allGoalsFulfilled":
                all_goals = True
            elif ctype == "allGoalsFulfilledInOrder":
                if order is not None:
                    self.fail(cp, "more than one allGoalsFulfilledInOrder constraint")
                order = self.goal_order(f, goal_ids)
                all_goals = True
            elif ctype == "basePlacement":
                if base is not None:
                    self.fail(cp, "more than one basePlacement constraint")
                X, tol = read_tolerated_pose(f.fields("pose"))
                base = BasePlacement(X, tol.projection, tol.intervals)
        return dict(base=base or BasePlacement.unconstrained(), joint_limits=frozenset(joint),
                    collision_free=collision, self_collision_free=self_collision, all_goals=all_goals,
                    goal_order=order)

    def joint_parts(self, c: Fields) -> list[str]:
        """The ``parts`` of a ``joint`` constraint (each one of :data:`JOINT_PARTS`)."""
        parts = c.strings("parts")
        for j, part in enumerate(parts):
            if part not in JOINT_PARTS:
                self.fail(join(c.at("parts"), j), f"unknown joint constraint part {part!r} "
                                                  f"(the format defines {', '.join(JOINT_PARTS)})")
        return parts

    def goal_order(self, c: Fields, goal_ids: set[str]) -> tuple[str, ...]:
        """The ``order`` of an ``allGoalsFulfilledInOrder`` constraint: existing goal IDs, each once."""
        ids = c.strings("order")
        for j, gid in enumerate(ids):
            if gid not in goal_ids:
                self.fail(join(c.at("order"), j), f"refers to goal {gid!r}, which does not exist")
            if gid in ids[:j]:
                self.fail(join(c.at("order"), j), f"goal {gid!r} is listed twice")
        return tuple(ids)


# ------------------------------------------------------------------------------------------- writing


def _shape_to_dict(shape: Shape, package_dir: Path, file: str, path: str) -> dict[str, Any]:
    if shape.kind == "box":
        assert shape.box is not None
        params: dict[str, Any] = dict(zip(("x", "y", "z"), map(float, shape.box)))
    elif shape.kind == "sphere":
        params = {"r": float(shape.radius)}  # type: ignore[arg-type]
    elif shape.kind == "cylinder":
        params = {"r": float(shape.radius), "z": float(shape.length)}  # type: ignore[arg-type]
    else:
        mesh = Path(shape.mesh_file).resolve()  # type: ignore[arg-type]
        root = package_dir.resolve()
        if not mesh.is_relative_to(root):
            raise TaskError(file, join(path, "parameters.file"),
                            f"mesh file {mesh} lies outside the task's package folder {root}")
        params = {"file": mesh.relative_to(root).as_posix(), "scale": [float(v) for v in shape.scale]}
    return {"type": shape.kind, "parameters": params, "pose": pose_to_json(shape.X_WS)}


def _goal_to_dict(goal: Goal) -> dict[str, Any]:
    d = copy.deepcopy(dict(goal.raw))
    d["ID"] = goal.id
    d["type"] = goal.type
    if goal.constraints or "constraints" in d:
        d["constraints"] = copy.deepcopy(list(goal.constraints))
    if goal.X_WG is not None:
        tol = goal.tolerance or Tolerance.exact()
        d["goalPose"] = {"nominal": pose_to_json(goal.X_WG), **tol.to_json()}
    else:
        d.pop("goalPose", None)
    if goal.duration is not None:
        d["duration"] = float(goal.duration)
    else:
        d.pop("duration", None)
    return d


def task_to_dict(task: Task) -> dict[str, Any]:
    """The task as CoBRA JSON data (format ``"2022"``), built from the model fields.

    Parts the model does not hold (frames, obstacle visuals, goal-local and end-effector constraints,
    extra goal fields) are copied from ``task.raw`` / ``goal.raw`` / ``obstacle.raw``. Mesh paths are
    written relative to ``task.package_dir``. A base without finite tolerance box
    (:meth:`BasePlacement.unconstrained`) is written as no basePlacement constraint.
    """
    file = str(task.path)
    header = copy.deepcopy(dict(task.header))
    header.update(ID=task.id, version=task.version, timeStepSize=float(task.time_step),
                  gravity=[float(v) for v in task.gravity])
    constraints: list[Any] = []
    if task.joint_limits:
        constraints.append({"type": "joint", "parts": [p for p in JOINT_PARTS if p in task.joint_limits]})
    if task.collision_free:
        constraints.append({"type": "collisionFree"})
    if task.self_collision_free:
        constraints.append({"type": "selfCollisionFree"})
    if task.goal_order is not None:
        constraints.append({"type": "allGoalsFulfilledInOrder", "order": list(task.goal_order)})
    elif task.all_goals:
        constraints.append({"type": "allGoalsFulfilled"})
    if np.isfinite(task.base.intervals).all():
        constraints.append({"type": "basePlacement",
                            "pose": {"nominal": pose_to_json(task.base.X_W_nominal),
                                     **task.base.tolerance.to_json()}})
    for c in task.raw.get("constraints") or []:
        if isinstance(c, dict) and c.get("type") == "endEffector":
            constraints.append(copy.deepcopy(c))
    obstacles = []
    for i, o in enumerate(task.obstacles):
        d = copy.deepcopy(dict(o.raw))
        d.update(ID=o.id, name=o.name,
                 collision=[_shape_to_dict(s, task.package_dir, file, f"obstacles[{i}].collision[{j}]")
                            for j, s in enumerate(o.shapes)])
        obstacles.append(d)
    out: dict[str, Any] = {"header": header}
    for key in ("frames", "objects"):
        if task.raw.get(key) is not None:
            out[key] = copy.deepcopy(task.raw[key])
    out["obstacles"] = obstacles
    out["constraints"] = constraints
    out["goals"] = [_goal_to_dict(g) for g in task.goals]
    return out


def write_task(task: Task | Mapping[str, Any], path: str | Path, package_dir: Path | None = None,
               validate: bool = True) -> None:
    """Write a task (a :class:`Task` or CoBRA JSON data) to ``path`` (atomically).

    With ``validate`` (default) the data is first checked as :func:`load_task` would read it from
    ``path`` (``package_dir`` derived as there), so an invalid task is never written (TaskError).
    """
    data = task_to_dict(task) if isinstance(task, Task) else copy.deepcopy(dict(task))
    if validate:
        task_from_dict(data, path, package_dir)
    try:
        write_json_atomic(path, data)
    except (TypeError, ValueError) as exc:
        raise TaskError(str(path), "", f"cannot be written as JSON: {exc}") from None
