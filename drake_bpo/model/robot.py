"""Modular robots: the module set, a module order, and its assembly into a Drake MultibodyPlant.

A module set (``models/modrob_gen2.json``) lists modules, each a URDF file with named connector frames
(conventions in ``models/make_modules.py``). A module order such as the study's
``105, 2, 2, 24, 2, 25, 1, 1, 1, GEP2010IL`` is assembled by welding each module's output connector to
the next module's input connector with the identity transform. The first module's ``base`` connector is
the robot's base frame B; the gripper's TCP frame is T.

Units: m, rad, rad/s, rad/s², N·m.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Protocol

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex, RevoluteJoint
import yaml

from drake_bpo import cache
from drake_bpo.errors import RobotError

# scipy.optimize (~0.4 s to import) is imported inside compute_reach, which runs only on a reach-cache miss

STUDY_ORDER: tuple[str, ...] = ("105", "2", "2", "24", "2", "25", "1", "1", "1", "GEP2010IL")


def models_dir() -> Path:
    """The folder that holds the bundled module URDFs (``models/`` of the source tree)."""
    return Path(str(resources.files("drake_bpo.models")))


@dataclass(frozen=True)
class Connector:
    """A named connector frame of a module: ``role`` is 'in' or 'out'; two connectors fit when their
    ``type`` and ``size`` are equal and one is 'out', the other 'in'."""

    name: str
    role: str
    type: str
    size: str


@dataclass(frozen=True)
class ModuleSpec:
    """One module of a set: its URDF file, kind ('base', 'joint', 'link', 'gripper') and connectors."""

    id: str
    file: Path
    kind: str
    connectors: tuple[Connector, ...]
    tcp: str | None = None

    def connector(self, role: str) -> Connector | None:
        found = [c for c in self.connectors if c.role == role]
        return found[0] if found else None


@dataclass(frozen=True)
class ModuleSet:
    """A module set description (``modrob_gen2.json``)."""

    name: str
    path: Path
    modules: dict[str, ModuleSpec]
    default_order: tuple[str, ...]


def load_module_set(path: str | Path | None = None) -> ModuleSet:
    """Read a module-set file; defaults to the bundled modrob-gen2 stand-in."""
    path = Path(path) if path is not None else models_dir() / "modrob_gen2.json"
    try:
        raw = json.loads(path.read_text())
    except OSError as e:
        raise RobotError(path, "", f"cannot read module set: {e.strerror or e}") from None
    except json.JSONDecodeError as e:
        raise RobotError(path, "", f"malformed JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
    try:
        modules = {}
        for mid, m in raw["modules"].items():
            file = (path.parent / m["file"]).resolve()
            if not file.is_file():
                raise RobotError(path, f"modules.{mid}.file", f"module file {file} does not exist")
            connectors = tuple(Connector(c["name"], c["role"], c["type"], c["size"]) for c in m["connectors"])
            modules[str(mid)] = ModuleSpec(str(mid), file, m["kind"], connectors, m.get("tcp"))
        return ModuleSet(raw["name"], path, modules, tuple(raw["defaultOrder"]))
    except (KeyError, TypeError) as e:
        raise RobotError(path, "", f"missing or mistyped field {e}") from None


@dataclass(frozen=True)
class Connection:
    """Module ``parent`` (index in the order) connects its connector ``parent_connector`` to the
    connector ``child_connector`` of module ``parent + 1``."""

    parent: int
    parent_connector: str
    child: int
    child_connector: str


@dataclass(frozen=True)
class RobotSpec:
    """A module set and a valid module order. Build with :func:`robot_spec`."""

    module_set: ModuleSet
    order: tuple[str, ...]
    connections: tuple[Connection, ...]

    @property
    def modules(self) -> list[ModuleSpec]:
        return [self.module_set.modules[m] for m in self.order]

    def cobra_connections(self) -> tuple[list, list]:
        """``moduleConnection`` and ``baseConnection`` of a CoBRA solution file."""
        conns = [[c.parent, c.parent_connector, c.child, c.child_connector] for c in self.connections]
        base = [[0, self.modules[0].connector("in").name, 0]]
        return conns, base

    # ---- the robot-description interface (shared with drake_bpo.model.urdf_robot.UrdfRobot) -------------
    #: IK: keep the flip maps this robot's results were measured with (``drake_bpo.pipeline.ik.arm_flips``)
    kinematic_flips = False

    @property
    def name(self) -> str:
        """How messages name the robot: the module set and the order."""
        return f"{self.module_set.name} modules {' '.join(self.order)}"

    @property
    def key(self) -> tuple:
        """A hashable key that tells robots apart within a process (module-set file and order)."""
        return ("modules", str(self.module_set.path), self.order)

    def content_hash(self) -> str:
        """A hash of everything the robot is built from (the module files and the order): the key of
        on-disk caches (the reach)."""
        h = hashlib.sha256()
        for m in self.modules:
            h.update(m.id.encode() + b"\0" + m.file.read_bytes())
        return h.hexdigest()

    def add_to(self, plant: MultibodyPlant, parent_frame: Frame | None = None, X_PB: RigidTransform | None = None,
               prefix: str = "robot") -> "RobotInPlant":
        """:func:`add_robot` of this module order."""
        return _add_modules(plant, self, parent_frame, X_PB, prefix)

    def part_label(self, i: int, joint: int | None = None) -> str:
        """The name of part i (``bodies_per_module[i]``) in messages; ``joint``: the number of the
        first joint (1-based) whose child body the part holds, if any."""
        if joint is not None:
            return f"J{joint} module"
        module = self.modules[i]
        name = {"gripper": "gripper", "base": "base module", "link": "link module"}.get(module.kind, "module")
        return f"{name} {module.id}"

    def solution_fields(self) -> dict:
        """The robot's fields of a CoBRA solution (:class:`drake_bpo.model.solution.Solution`)."""
        conns, base = self.cobra_connections()
        return {"module_set": self.module_set.name, "module_order": tuple(self.order),
                "module_connection": conns, "base_connection": base, "robot": None}

    def mismatch(self, solution) -> str:
        """'' when ``solution`` was made for this robot, else why not."""
        if solution.robot is not None:
            return (f"the solution is for the URDF robot {solution.robot.get('urdf')!r}, not for {self.name}; "
                    "give its file with --robot")
        if tuple(solution.module_order) != tuple(self.order):
            return f"the solution is for modules {' '.join(solution.module_order)}, not for {self.name}"
        return ""


def robot_spec(order: tuple[str, ...] | list[str] | None = None, module_set: ModuleSet | None = None,
               source: str = "moduleOrder") -> RobotSpec:
    """Check a module order against a module set and return the assembled description.

    Raises:
        RobotError: naming the module set file and ``moduleOrder[i]`` when a module is unknown, the first
            module is not a base, the last is not a gripper, or two neighbours' connectors do not fit.
    """
    ms = module_set or load_module_set()
    order = tuple(str(m) for m in (order if order is not None else ms.default_order))
    if len(order) < 2:
        raise RobotError(ms.path, source, f"a robot needs at least a base and a gripper, but got {list(order)}")
    for i, m in enumerate(order):
        if m not in ms.modules:
            raise RobotError(ms.path, f"{source}[{i}]",
                             f"unknown module {m!r}; the set {ms.name!r} has {sorted(ms.modules)}")
    specs = [ms.modules[m] for m in order]
    if specs[0].kind != "base":
        raise RobotError(ms.path, f"{source}[0]", f"the first module must be a base, but {order[0]!r} is a {specs[0].kind}")
    if specs[-1].kind != "gripper" or not specs[-1].tcp:
        raise RobotError(ms.path, f"{source}[{len(order) - 1}]",
                         f"the last module must be a gripper with a TCP, but {order[-1]!r} is a {specs[-1].kind}")
    for i, s in enumerate(specs[1:-1], start=1):
        if s.kind in ("base", "gripper"):
            raise RobotError(ms.path, f"{source}[{i}]", f"a {s.kind} module ({order[i]!r}) can only be at the {'start' if s.kind == 'base' else 'end'}")
    connections = []
    for i in range(len(specs) - 1):
        out, inn = specs[i].connector("out"), specs[i + 1].connector("in")
        if out is None or inn is None or (out.type, out.size) != (inn.type, inn.size):
            got = f"{order[i]!r} out {out and (out.type, out.size)} vs {order[i + 1]!r} in {inn and (inn.type, inn.size)}"
            raise RobotError(ms.path, f"{source}[{i + 1}]", f"connectors do not fit: {got}")
        connections.append(Connection(i, out.name, i + 1, inn.name))
    if not any(s.kind == "joint" for s in specs):
        raise RobotError(ms.path, source, "the module order has no joint module")
    return RobotSpec(ms, order, tuple(connections))


@dataclass
class RobotInPlant:
    """The robot's parts inside a MultibodyPlant (see :func:`add_robot`)."""

    spec: RobotSpec
    instances: list[ModelInstanceIndex]
    base_frame: Frame  # B: the first module's 'base' connector
    tcp_frame: Frame  # T: the gripper's TCP
    joints: list[RevoluteJoint]  # in chain order: J1 ... Jn
    #: the robot's bodies in parts (modules, or a URDF's links); part 0 is the pedestal, the bodies no
    #: joint moves
    bodies_per_module: list[list] = field(default_factory=list)
    #: groups of bodies between which collisions are not checked (neighbouring modules, or each link
    #: with its parent link)
    filter_groups: list[list] = field(default_factory=list)

    def position_indices(self) -> np.ndarray:
        return np.array([j.position_start() for j in self.joints])

    def velocity_indices(self) -> np.ndarray:
        return np.array([j.velocity_start() for j in self.joints])


def add_robot(plant: MultibodyPlant, spec: "RobotDescription", parent_frame: Frame | None = None,
              X_PB: RigidTransform | None = None, prefix: str = "robot") -> RobotInPlant:
    """Add the robot (a module order or a URDF robot, :class:`RobotDescription`) to an unfinalized
    plant, its base frame B welded to ``parent_frame`` (default the world) at ``X_PB`` (default
    identity). A module order's model instances are named ``{prefix}_{i}_{module}``."""
    return spec.add_to(plant, parent_frame, X_PB, prefix)


def _add_modules(plant: MultibodyPlant, spec: RobotSpec, parent_frame: Frame | None,
                 X_PB: RigidTransform | None, prefix: str) -> RobotInPlant:
    parser = Parser(plant)
    instances: list[ModelInstanceIndex] = []
    for i, m in enumerate(spec.modules):
        xml = m.file.read_text()
        (inst,) = parser.AddModelsFromString(xml, "urdf")
        plant.RenameModelInstance(inst, f"{prefix}_{i}_{m.id}")
        instances.append(inst)
    parent_frame = parent_frame or plant.world_frame()
    base = plant.GetFrameByName(spec.modules[0].connector("in").name, instances[0])
    plant.WeldFrames(parent_frame, base, X_PB or RigidTransform())
    for c in spec.connections:
        plant.WeldFrames(plant.GetFrameByName(c.parent_connector, instances[c.parent]),
                         plant.GetFrameByName(c.child_connector, instances[c.child]), RigidTransform())
    joints = []
    bodies = []
    for inst in instances:
        for ji in plant.GetJointIndices(inst):
            j = plant.get_joint(ji)
            if isinstance(j, RevoluteJoint):
                joints.append(j)
        bodies.append([plant.get_body(b) for b in plant.GetBodyIndices(inst)])
    tcp = plant.GetFrameByName(spec.modules[-1].tcp, instances[-1])
    groups = [bodies[i] + (bodies[i + 1] if i + 1 < len(bodies) else []) for i in range(len(bodies))]
    return RobotInPlant(spec, instances, base, tcp, joints, bodies, groups)


class RobotDescription(Protocol):
    """What the scene, the solver and the validator need of a robot, whether assembled from modules
    (:class:`RobotSpec`) or read from a URDF file (:class:`drake_bpo.model.urdf_robot.UrdfRobot`)."""

    #: whether the IK's flips follow the kinematics (link lengths, a shoulder offset from J1), drake_bpo.pipeline.ik.arm_flips
    kinematic_flips: bool

    @property
    def name(self) -> str: ...

    @property
    def key(self) -> tuple: ...

    def content_hash(self) -> str: ...

    def add_to(self, plant: MultibodyPlant, parent_frame: Frame | None = None, X_PB: RigidTransform | None = None,
               prefix: str = "robot") -> RobotInPlant: ...

    def part_label(self, i: int, joint: int | None = None) -> str: ...

    def solution_fields(self) -> dict: ...

    def mismatch(self, solution) -> str: ...


@dataclass(frozen=True)
class Limits:
    """Per-joint limits of the arm, J1..Jn: q [rad], v [rad/s], a [rad/s²], tau [N·m] (symmetric)."""

    q_lower: np.ndarray
    q_upper: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray


class Robot:
    """A robot assembled from modules, welded at the world origin, for queries that need no task:
    forward kinematics, limits, reach, URDF export. Scenes (``drake_bpo.geometry.scene``) build their own plant.

    Example:
        >>> robot = Robot()                     # the study's module order
        >>> robot.limits.a_max                  # rad/s²
    """

    def __init__(self, spec: "RobotDescription | None" = None):
        self.spec = spec or robot_spec()
        self.plant = MultibodyPlant(0.0)
        self.parts = add_robot(self.plant, self.spec)
        self.plant.Finalize()
        self._context = self.plant.CreateDefaultContext()

    @property
    def num_joints(self) -> int:
        return len(self.parts.joints)

    @property
    def joint_names(self) -> list[str]:
        return [f"J{i + 1} ({j.name()} of {self.plant.GetModelInstanceName(j.model_instance())})"
                for i, j in enumerate(self.parts.joints)]

    @cached_property
    def limits(self) -> Limits:
        return limits_of(self.plant, self.parts)

    def tcp_pose(self, q: np.ndarray) -> RigidTransform:
        """X_BT: the TCP pose in the base frame at joint positions q [rad]."""
        self.plant.SetPositions(self._context, np.asarray(q, float))
        return self.parts.tcp_frame.CalcPose(self._context, self.parts.base_frame)

    def joint_origin(self, i: int, q: np.ndarray | None = None) -> np.ndarray:
        """p_BJi: the origin of joint i (0-based) in the base frame [m]."""
        self.plant.SetPositions(self._context, np.zeros(self.num_joints) if q is None else np.asarray(q, float))
        return self.parts.joints[i].frame_on_child().CalcPose(self._context, self.parts.base_frame).translation()

    @cached_property
    def reach(self) -> "Reach":
        """The arm's reach (computed once per module order and module files, then read from the cache)."""
        return cached_reach(self)

    def summary(self) -> str:
        from drake_bpo.pipeline.analytic_ik import ik_kind

        lim, r = self.limits, self.reach
        lines = [f"robot: {self.spec.name}",
                 f"  {self.num_joints} revolute joints; TCP frame '{self.parts.tcp_frame.name()}'",
                 "  joint                          q range [rad]       v max [rad/s]  a max [rad/s²]  tau max [N·m]"]
        for i, name in enumerate(self.joint_names):
            lines.append(f"  {name:30s} [{lim.q_lower[i]:+7.3f}, {lim.q_upper[i]:+7.3f}]   {lim.v_max[i]:6.2f}"
                         f"         {lim.a_max[i]:6.2f}          {lim.tau_max[i]:6.1f}")
        lines += [f"  reach: TCP up to {r.tcp_from_center:.3f} m from the reach centre "
                  f"({r.center[2]:.3f} m above B on the J1 axis); " + (
                      f"wrist point up to {r.wrist_from_center:.3f} m" if r.p_TW is not None else
                      "the last two joint axes do not meet: no wrist point, reach bounded by the TCP sphere alone"),
                  f"  TCP farthest from the base origin: {r.tcp_from_base:.3f} m; "
                  f"mass {self.mass():.2f} kg",
                  f"  IK: {ik_kind(self.closed_form)}"]
        return "\n".join(lines)

    @cached_property
    def closed_form(self):
        """The arm's closed-form IK (``drake_bpo.pipeline.analytic_ik.ClosedFormArm``), None when it has none."""
        from drake_bpo.pipeline.analytic_ik import closed_form

        return closed_form(self.plant, self.parts, self.plant.CreateDefaultContext())

    def mass(self) -> float:
        return float(sum(self.plant.get_body(b).default_mass() for inst in self.parts.instances
                         for b in self.plant.GetBodyIndices(inst)))


def limits_of(plant: MultibodyPlant, parts: RobotInPlant) -> Limits:
    """Read the arm's limits from a finalized plant (URDF ``<limit>`` incl. ``drake:acceleration``)."""
    qi = parts.position_indices()
    vi = parts.velocity_indices()
    lower, upper = plant.GetPositionLowerLimits()[qi], plant.GetPositionUpperLimits()[qi]
    v = plant.GetVelocityUpperLimits()[vi]
    a = plant.GetAccelerationUpperLimits()[vi]
    tau = np.full(len(parts.joints), np.inf)
    for ai in plant.GetJointActuatorIndices():
        act = plant.get_joint_actuator(ai)
        for k, j in enumerate(parts.joints):
            if act.joint().index() == j.index():
                tau[k] = act.effort_limit()
    return Limits(lower, upper, v, a, tau)


@dataclass(frozen=True)
class Reach:
    """Reach of the arm in its base frame B [m]: every TCP position lies within ``tcp_from_center`` of
    ``center`` (a point on the J1 axis at shoulder height), and within ``tcp_from_base`` of B's origin.

    ``p_TW`` is the wrist point W (where the last two joint axes meet) in the TCP frame T, fixed for
    every q; W lies within ``wrist_from_center`` of ``center``. None when those axes do not meet."""

    center: np.ndarray
    tcp_from_center: float
    wrist_from_center: float
    tcp_from_base: float
    p_TW: np.ndarray | None = None

    def can_reach(self, p_BG: np.ndarray, R_BG: np.ndarray | None = None, slack: float = 5e-3) -> bool:
        """Necessary condition for the TCP to reach position p_BG [m] (with orientation R_BG, which
        makes the wrist test available) from the base frame B."""
        if np.linalg.norm(p_BG - self.center) > self.tcp_from_center + slack:
            return False
        if R_BG is not None and self.p_TW is not None:
            p_BW = p_BG + R_BG @ self.p_TW
            return bool(np.linalg.norm(p_BW - self.center) <= self.wrist_from_center + slack)
        return True


def compute_reach(robot: Robot, samples: int = 4000, seed: int = 0) -> Reach:
    """Maximum TCP distance by sampling joint space and polishing the best samples with a local search.

    The centre is J2's origin projected onto the J1 axis (at q = 0, in B)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    lim = robot.limits
    n = robot.num_joints
    p_j2 = robot.joint_origin(1 if n > 1 else 0)
    center = _on_first_axis(robot, p_j2)

    def tcp(q):
        return robot.tcp_pose(q).translation()

    lo, hi = one_turn(lim.q_lower, lim.q_upper)  # the sample box, and the bounds of the refinement below
    qs = rng.uniform(lo, hi, size=(samples, n))

    p_TW = wrist_point(robot)

    def wrist(q):
        X_BT = robot.tcp_pose(q)
        return X_BT @ p_TW

    def best(fn):
        d = np.array([np.linalg.norm(fn(q) - center) for q in qs])
        top = qs[np.argsort(d)[-5:]]
        out = d.max()
        for q0 in top:
            res = minimize(lambda q: -np.linalg.norm(fn(q) - center), q0, bounds=list(zip(lo, hi)),
                           method="L-BFGS-B")
            out = max(out, -res.fun)
        return float(out)

    d_base = np.array([np.linalg.norm(tcp(q)) for q in qs])
    top = qs[np.argsort(d_base)[-5:]]
    from_base = d_base.max()
    for q0 in top:
        res = minimize(lambda q: -np.linalg.norm(tcp(q)), q0, bounds=list(zip(lo, hi)), method="L-BFGS-B")
        from_base = max(from_base, -res.fun)
    wrist_reach = best(wrist) if p_TW is not None else best(tcp)
    return Reach(center, best(tcp), wrist_reach, float(from_base), p_TW)


def wrap_angle(x: np.ndarray | float) -> np.ndarray:
    """Angles [rad] (any shape) wrapped to [−π, π): a revolute joint's value modulo 2π, or the shortest
    signed turn of a joint difference."""
    return (np.asarray(x, float) + math.pi) % (2 * math.pi) - math.pi


def one_turn(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The part of each joint's range [lower, upper] [rad] that samples need: at most one turn, from
    max(lower, -π) on (so a range of ±2π or unlimited gives [-π, π], a range [0.8, 5.5] all of it)."""
    lo = np.maximum(lower, -math.pi)
    return lo, np.minimum(upper, lo + 2 * math.pi)


def sample_configuration(rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
                         size: tuple[int, ...] | None = None) -> np.ndarray:
    """Arm configuration(s) [rad] drawn uniformly from :func:`one_turn` of the joint limits: one, or
    ``size + (n,)`` of them."""
    lo, hi = one_turn(lower, upper)
    return rng.uniform(lo, hi) if size is None else rng.uniform(lo, hi, size=tuple(size) + lo.shape)


def _on_first_axis(robot: Robot, p_B: np.ndarray) -> np.ndarray:
    """p_B [m] projected onto J1's axis (a line in B at q = 0)."""
    robot.plant.SetPositions(robot._context, np.zeros(robot.num_joints))
    j1 = robot.parts.joints[0]
    X_BJ = j1.frame_on_child().CalcPose(robot._context, robot.parts.base_frame)
    u = X_BJ.rotation().matrix() @ np.asarray(j1.revolute_axis(), float)
    u = u / np.linalg.norm(u)
    o = X_BJ.translation()
    center = o + u * ((p_B - o) @ u)
    return np.where(np.abs(center) < 1e-12, 0.0, center)


REACH_VERSION = "reach-1"


def cached_reach(robot: Robot) -> Reach:
    """:func:`compute_reach`, cached on disk (``drake_bpo.cache``) by a hash of the module files and order."""
    h = hashlib.sha256(REACH_VERSION.encode())
    h.update(robot.spec.content_hash().encode())
    key = h.hexdigest()[:32]
    hit = cache.read_json("reach", key)
    if hit is not None:
        p_TW = np.array(hit["p_TW"]) if hit.get("p_TW") is not None else None
        return Reach(np.array(hit["center"]), hit["tcp_from_center"], hit["wrist_from_center"], hit["tcp_from_base"], p_TW)
    r = compute_reach(robot)
    cache.write_json("reach", key, {"center": r.center.tolist(), "tcp_from_center": r.tcp_from_center,
                                    "wrist_from_center": r.wrist_from_center, "tcp_from_base": r.tcp_from_base,
                                    "p_TW": None if r.p_TW is None else r.p_TW.tolist()})
    return r


def wrist_point(robot: Robot) -> np.ndarray | None:
    """W in the TCP frame: the point where the axes of the last two joints meet (None if they miss)."""
    if robot.num_joints < 2:
        return None
    q = np.zeros(robot.num_joints)
    robot.plant.SetPositions(robot._context, q)
    lines = []
    for j in robot.parts.joints[-2:]:
        X_BJ = j.frame_on_child().CalcPose(robot._context, robot.parts.base_frame)
        lines.append((X_BJ.translation(), X_BJ.rotation().matrix() @ np.asarray(j.revolute_axis())))
    (p1, u1), (p2, u2) = lines
    # Closest points of two lines p1 + s u1, p2 + t u2.
    w0 = p1 - p2
    a, b, c, d, e = u1 @ u1, u1 @ u2, u2 @ u2, u1 @ w0, u2 @ w0
    den = a * c - b * b
    if abs(den) < 1e-12:
        return None
    s_, t_ = (b * e - c * d) / den, (a * e - b * d) / den
    c1, c2 = p1 + s_ * u1, p2 + t_ * u2
    if np.linalg.norm(c1 - c2) > 1e-9:
        return None
    return robot.tcp_pose(q).inverse() @ c1


# ---- URDF export ---------------------------------------------------------------------------------

def _origin_attrs(X: RigidTransform) -> dict[str, str]:
    rpy = RollPitchYaw(X.rotation()).vector()
    return {"xyz": " ".join(f"{v:.17g}" for v in X.translation()), "rpy": " ".join(f"{v:.17g}" for v in rpy)}


def _frame_pose(el: ET.Element) -> RigidTransform:
    xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in el.get("rpy", "0 0 0").split()]
    return RigidTransform(RollPitchYaw(rpy), xyz)


#: URDF elements copied into an exported robot, and the attributes of their children that name other
#: elements (all get the module's prefix, so that modules of the same type do not clash)
_RENAMED = {"link": {"visual": "name", "collision": "name", "material": "name"},
            "joint": {"parent": "link", "child": "link"},
            "transmission": {"joint": "name", "actuator": "name"}}


#: what :func:`export_urdf` does with a capsule: "split" writes URDF's own geometry (a cylinder and a
#: sphere at each end), "drake" keeps it as Drake's ``<drake:capsule>`` (read by Drake, dropped by others)
CAPSULE_FORMS = ("split", "drake")

DRAKE_NS = "http://drake.mit.edu"
#: drake_bpo's own URDF elements (``drake_bpo.model.urdf_robot``), ignored by other tools
DRAKE_BPO_NS = "https://drake-bpo.invalid/urdf"


def _xml_comment(text: str) -> str:
    """``<!-- text -->``, well-formed whatever ``text`` holds: XML forbids ``--`` inside a comment, so every
    run of hyphens is spaced out (``--urdf`` becomes ``- -urdf``); the spaces around the text keep a ``-``
    at either end of it off the delimiters."""
    while "--" in text:
        text = text.replace("--", "- -")
    return f"<!-- {text} -->"


def _split_capsules(link: ET.Element, form: str) -> None:
    """Replace each ``<capsule radius length>`` of the link's visuals and collisions (axis z of the
    element's ``<origin>`` frame, ``length`` between the centres of its end caps) by URDF geometry: the
    cylinder of that radius and length in the same frame and one sphere of that radius at each end, whose
    union is exactly the capsule. The pieces are named ``{name}_cylinder``, ``{name}_sphere_plus_z`` and
    ``{name}_sphere_minus_z``. With ``form="drake"`` the capsule stays, as ``<drake:capsule>``."""
    for el in list(link):
        if el.tag not in ("visual", "collision"):
            continue
        geometry = el.find("geometry")
        capsule = geometry.find("capsule") if geometry is not None else None
        if capsule is None:
            continue
        if form == "drake":
            capsule.tag = f"{{{DRAKE_NS}}}capsule"
            continue
        radius, length = capsule.get("radius"), float(capsule.get("length"))
        origin = el.find("origin")
        X_LC = _frame_pose(origin) if origin is not None else RigidTransform()
        pieces = [("cylinder", "cylinder", {"radius": radius, "length": capsule.get("length")}, None)] if length > 0 else []
        pieces += [(f"sphere_{side}_z", "sphere", {"radius": radius}, X_LC @ RigidTransform([0.0, 0.0, s * length / 2]))
                   for side, s in (("plus", 1.0), ("minus", -1.0))]
        at = list(link).index(el)
        link.remove(el)
        for k, (suffix, tag, attrs, X) in enumerate(pieces):
            piece = copy.deepcopy(el)
            if el.get("name"):
                piece.set("name", f"{el.get('name')}_{suffix}")
            if X is not None:
                piece_origin = piece.find("origin")
                if piece_origin is None:
                    piece_origin = ET.SubElement(piece, "origin")
                piece_origin.attrib.clear()
                piece_origin.attrib.update(_origin_attrs(X))
            g = piece.find("geometry")
            g.clear()
            ET.SubElement(g, tag, attrs)
            link.insert(at + k, piece)


def _module_filter_groups(robot: ET.Element, spec: RobotSpec) -> None:
    """Drake's ``<drake:collision_filter_group>`` per pair of neighbouring modules (their links), each
    ignoring itself: reloaded in Drake (``--robot``), the robot's collisions are filtered as the built-in
    assembly's are (``RobotInPlant.filter_groups``); other tools ignore these elements."""
    links = [[el.get("name") for el in robot.iter("link") if el.get("name", "").startswith(f"m{i}_")]
             for i in range(len(spec.modules))]
    for i in range(len(links) - 1):
        name = f"modules_{i}_{i + 1}"
        group = ET.SubElement(robot, f"{{{DRAKE_NS}}}collision_filter_group", {"name": name})
        for link in links[i] + links[i + 1]:
            ET.SubElement(group, f"{{{DRAKE_NS}}}member", {"link": link})
        ET.SubElement(group, f"{{{DRAKE_NS}}}ignored_collision_filter_group", {"name": name})


def export_urdf(spec: RobotSpec, path: str | Path | None = None, name: str | None = None,
                capsules: str = "split") -> str:
    """One self-contained URDF of the assembled robot, as well-formed XML in plain URDF (no Drake-only
    frames, only box, cylinder, sphere and mesh geometry), loadable by MoveIt, pybullet or Pinocchio.
    Returns the URDF text; with ``path``, writes it there and the joint limits beside it
    (:func:`export_limits` to :func:`limits_path`, ``robot.urdf`` → ``robot.limits.yaml``).

    Link names are ``m{i}_{module link}`` (i: the module's index in the order); joints, visuals and
    collisions likewise. Link ``base`` is the robot's base frame B (the first module's ``base``
    connector), link ``tcp`` the TCP frame T. Welds become fixed joints; connector frames are folded into
    the fixed joints' origins. Each pair of neighbouring modules is a Drake collision filter group
    (``drake:collision_filter_group``, which other tools ignore), so that Drake reloading the file
    checks the same robot pairs as in the built-in assembly. Units: m, rad, kg, kg·m².

    Args:
        capsules: "split" (default): each capsule becomes a cylinder of its radius and length in the same
            frame plus a sphere of its radius at each end of the axis (their union is the capsule, so
            collision checks agree; Drake sees 3 geometries instead of 1). "drake": keep it as Drake's
            ``<drake:capsule>``, for Drake-only use; other tools then drop those shapes.

    The acceleration limits [rad/s²] stay where Drake's URDF parser reads them, the ``drake:acceleration``
    attribute of each joint's ``<limit>`` (``/robot/joint/limit/@drake:acceleration``), which other tools
    ignore; the limits file carries them (with velocity and effort) for every tool.
    """
    if capsules not in CAPSULE_FORMS:
        raise ValueError(f"capsules must be one of {CAPSULE_FORMS}, but got {capsules!r}")
    ET.register_namespace("drake", DRAKE_NS)
    robot = ET.Element("robot", {"name": name or f"{spec.module_set.name}_" + "_".join(spec.order)})
    frames: list[dict[str, tuple[str, RigidTransform]]] = []  # per module: frame name -> (link, X_LF)
    for i, m in enumerate(spec.modules):
        root = ET.fromstring(m.file.read_text())
        pre = f"m{i}_"
        fr: dict[str, tuple[str, RigidTransform]] = {}
        for el in root:
            tag = el.tag
            if tag in _RENAMED:
                el.set("name", pre + el.get("name"))
                for sub in el.iter():
                    attr = _RENAMED[tag].get(sub.tag)
                    if attr and sub.get(attr):
                        sub.set(attr, pre + sub.get(attr))
                if tag == "link":
                    _split_capsules(el, capsules)
                robot.append(el)
            elif tag == "frame":
                fr[el.get("name")] = (pre + el.get("link"), _frame_pose(el))
        frames.append(fr)
    # The 'base' connector becomes the root link's frame via a fixed joint from a link named 'base'.
    ET.SubElement(robot, "link", {"name": "base"})
    base_link, X_L_base = frames[0][spec.modules[0].connector("in").name]
    j = ET.SubElement(robot, "joint", {"name": "base_to_m0", "type": "fixed"})
    ET.SubElement(j, "parent", {"link": "base"})
    ET.SubElement(j, "child", {"link": base_link})
    ET.SubElement(j, "origin", _origin_attrs(X_L_base.inverse()))
    for c in spec.connections:
        p_link, X_P_out = frames[c.parent][c.parent_connector]
        c_link, X_C_in = frames[c.child][c.child_connector]
        j = ET.SubElement(robot, "joint", {"name": f"m{c.parent}_to_m{c.child}", "type": "fixed"})
        ET.SubElement(j, "parent", {"link": p_link})
        ET.SubElement(j, "child", {"link": c_link})
        ET.SubElement(j, "origin", _origin_attrs(X_P_out @ X_C_in.inverse()))
    _module_filter_groups(robot, spec)
    # reloaded through --robot, the IK uses the bundled robot's flip maps (drake_bpo.pipeline.ik.arm_flips)
    ET.register_namespace("drake_bpo", DRAKE_BPO_NS)
    ET.SubElement(robot, f"{{{DRAKE_BPO_NS}}}ik", {"flips": "bundled"})
    tcp_link, X_L_tcp = frames[-1][spec.modules[-1].tcp]
    ET.SubElement(robot, "link", {"name": "tcp"})
    j = ET.SubElement(robot, "joint", {"name": "tcp_joint", "type": "fixed"})
    ET.SubElement(j, "parent", {"link": tcp_link})
    ET.SubElement(j, "child", {"link": "tcp"})
    ET.SubElement(j, "origin", _origin_attrs(X_L_tcp))
    ET.indent(robot)
    note = (f"Exported by drake_bpo from module set {spec.module_set.name}, module order {' '.join(spec.order)}; "
            + ("capsules split into a cylinder and two spheres" if capsules == "split" else "capsules as drake:capsule")
            + "; acceleration limits [rad/s^2] as drake:acceleration and, with velocity and effort, in the limits file"
            + (f" {limits_path(path).name}." if path is not None else " (drake_bpo.model.robot.export_limits)."))
    text = '<?xml version="1.0"?>\n' + _xml_comment(note) + "\n" + ET.tostring(robot, encoding="unicode") + "\n"
    if path is not None:
        Path(path).write_text(text)
        export_limits(spec, limits_path(path), urdf=Path(path).name)
    return text


# ---- the limits file (sidecar of an exported URDF) -----------------------------------------------------

LIMITS_UNITS = {"velocity": "rad/s", "acceleration": "rad/s^2", "effort": "N*m"}


def limits_path(urdf_path: str | Path) -> Path:
    """Where :func:`export_urdf` writes the limits of ``urdf_path``: ``robot.urdf`` → ``robot.limits.yaml``."""
    return Path(urdf_path).with_suffix(".limits.yaml")


def export_limits(spec: RobotSpec, path: str | Path | None = None, urdf: str | None = None) -> str:
    """The arm's joint limits as plain YAML that any tool reads; returns the text, and writes it to ``path``.

    ``joints`` lists every actuated joint in chain order (J1 first), named as in :func:`export_urdf`'s
    URDF (``m{i}_{module joint}``), each with symmetric limits: ``velocity`` |q̇| [rad/s],
    ``acceleration`` |q̈| [rad/s²], ``effort`` |τ| [N·m] (``.inf``: none). ``urdf`` names the URDF file
    they belong to. Position limits stay in the URDF's ``<limit lower upper>``. Read it with
    :func:`read_limits`."""
    robot = Robot(spec)
    lim = robot.limits
    joints = [{"name": f"m{robot.parts.instances.index(j.model_instance())}_{j.name()}",
               "velocity": float(lim.v_max[k]), "acceleration": float(lim.a_max[k]), "effort": float(lim.tau_max[k])}
              for k, j in enumerate(robot.parts.joints)]
    data = {"robot": f"{spec.module_set.name}_" + "_".join(spec.order), "urdf": urdf,
            "units": dict(LIMITS_UNITS), "joints": joints}
    text = ("# Joint limits of a drake_bpo robot, joints in chain order (J1 first), symmetric:\n"
            "# |joint velocity| <= velocity [rad/s], |joint acceleration| <= acceleration [rad/s^2],\n"
            "# |joint torque| <= effort [N*m]. Position limits: the URDF's <limit lower upper> [rad].\n"
            + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=120))
    if path is not None:
        Path(path).write_text(text)
    return text


#: the top-level keys of a limits file (:func:`export_limits`)
LIMITS_FILE_KEYS = ("robot", "urdf", "units", "joints")


def read_limits(path: str | Path, partial: bool = False) -> dict[str, dict[str, float]]:
    """Read a limits file (:func:`export_limits`): joint name → ``{"velocity", "acceleration", "effort"}``
    in rad/s, rad/s², N·m, in the file's (chain) order. ``partial``: a joint may leave out any of the
    three (the ``--limits`` file of a URDF robot, ``drake_bpo.model.urdf_robot``).

    Raises:
        RobotError: naming the file and the field (``joints[i].acceleration``) when it cannot be read (one
            line for malformed YAML), a field is missing or unknown (a misspelt key), a value is not a
            positive number (``.inf``: no limit), or a joint name repeats.
    """
    from drake_bpo.run.config import read_yaml

    raw = read_yaml(Path(path), RobotError)  # YAML 1.2 numbers (1e9), like --params; one line when malformed
    if isinstance(raw, dict):
        unknown = [k for k in raw if k not in LIMITS_FILE_KEYS]
        if unknown:
            raise RobotError(path, str(unknown[0]), f"unknown key; a limits file has {', '.join(LIMITS_FILE_KEYS)}")
    joints = raw.get("joints") if isinstance(raw, dict) else None
    if not isinstance(joints, list) or not joints:
        raise RobotError(path, "joints", "expected a non-empty list of joints")
    out: dict[str, dict[str, float]] = {}
    for i, j in enumerate(joints):
        if not isinstance(j, dict) or not isinstance(j.get("name"), str):
            raise RobotError(path, f"joints[{i}].name", "expected a joint with a name")
        if j["name"] in out:
            raise RobotError(path, f"joints[{i}].name", f"joint {j['name']!r} is listed twice")
        unknown = [k for k in j if k != "name" and k not in LIMITS_UNITS]
        if unknown:
            raise RobotError(path, f"joints[{i}].{unknown[0]}", f"unknown key; a joint has name, "
                                                                f"{', '.join(LIMITS_UNITS)}")
        values = {}
        for key in LIMITS_UNITS:
            v = j.get(key)
            if partial and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise RobotError(path, f"joints[{i}].{key}", f"expected a positive number [{LIMITS_UNITS[key]}], "
                                                             f"but got {v!r}")
            values[key] = float(v)
        out[j["name"]] = values
    return out
