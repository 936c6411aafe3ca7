"""Your own arm: a 6-axis robot read from a URDF file (``drake-bpo ... --robot FILE.urdf``).

:class:`UrdfRobot` is the URDF counterpart of a module order (:class:`drake_bpo.model.robot.RobotSpec`): both
are a :class:`drake_bpo.model.robot.RobotDescription`, so the scene, the solver and the validator do not care
where the robot came from. :func:`load_robot` reads and checks the file once:

- **Frames.** The base frame B is the root link's frame (a ``world`` link and the joints to it are
  left out: the solver places the base). The TCP frame T is ``--tcp FRAME`` (any link or
  ``drake:frame`` of the file), by default the last link (in file order) that the last joint moves and
  that has no geometry of its own (a tool frame such as UR's ``tool0``), else the last link it moves.
- **Joints.** Exactly 6 actuated joints, all revolute (``continuous`` counts: unlimited), in a serial
  chain; a 7-axis arm (redundant) or any other count is refused with the joints named.
- **Limits.** Position [rad] from the URDF; velocity [rad/s], acceleration [rad/s²] and effort [N·m]
  from ``--limits FILE.yaml`` where it gives them (the format of :func:`drake_bpo.model.robot.export_limits`,
  any of the three per joint), else from the URDF (``<limit velocity effort>``,
  ``drake:acceleration``). A missing velocity is an error. A missing acceleration is assumed to be
  the velocity limit reached in :data:`ASSUMED_RAMP_S` (1 s), a missing effort to be unlimited (the
  torque then goes unchecked for that joint); each assumption is listed in
  :attr:`UrdfRobot.assumptions`, which the commands print.
- **Meshes.** ``package://NAME/...`` resolves through Drake's ``PackageMap``: the folders given as
  ``--package-path FOLDER`` (searched for ``package.xml``) or ``--package-path NAME=FOLDER``, the
  package holding the URDF file (the folder of the nearest ``package.xml`` above it, under the name
  in that file and under the folder's own name, as a package installed to ``share/NAME`` is known),
  and ``ROS_PACKAGE_PATH``. Meshes Drake cannot read (anything but .obj,
  .gltf, .glb, .vtk, e.g. .stl, .dae) are converted to .obj once with trimesh and cached by content
  (``drake_bpo.cache``, subfolder ``robot_meshes``). Drake checks a collision mesh as its convex hull.
- **Parts.** Part 0 (the pedestal, checked against the obstacles in the reach stage) holds the links
  no joint moves, part k the links joint k moves but joint k+1 does not. Collisions are not checked
  between a link and its parent link.

Units: m, rad, rad/s, rad/s², N·m.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, RevoluteJoint

from drake_bpo import cache
from drake_bpo.console import quiet_drake
from drake_bpo.errors import RobotError, UnsupportedError
from drake_bpo.files import write_atomic
from drake_bpo.model.robot import DRAKE_BPO_NS, LIMITS_UNITS, RobotInPlant, read_limits
# Drake's parser warns about every ROS/Gazebo element it ignores (transmission interfaces, plugins):
# those stay off stderr while parsing; parse errors still raise.

# trimesh is imported inside the mesh conversion, which runs only for a mesh format Drake cannot read

#: the number of actuated joints drake_bpo's IK handles
AXES = 6
#: a missing acceleration limit is assumed to be the velocity limit reached in this time [s]
ASSUMED_RAMP_S = 1.0
#: mesh formats Drake reads itself; others are converted to .obj
DRAKE_MESHES = (".obj", ".gltf", ".glb", ".vtk")
#: bump when the conversion changes, so that old cached meshes are not read
CONVERT_VERSION = "robot-mesh-1"


@dataclass(frozen=True)
class JointLimits:
    """Limits of one arm joint: v [rad/s], a [rad/s²], tau [N·m] (inf: none), symmetric."""

    name: str
    velocity: float
    acceleration: float
    effort: float


@dataclass(frozen=True)
class UrdfRobot:
    """A 6-axis arm from a URDF file; build with :func:`load_robot`.

    Attributes:
        path: the URDF file.
        tcp: the name of the TCP frame T.
        limits_file: the ``--limits`` file, if any.
        text: the URDF as Drake parses it (meshes resolved to absolute paths, ``world`` left out).
        sha256: the hash of the URDF file's content.
        limits_sha256: the hash of the limits file's content, None without one.
        joints: the arm's joints in chain order (J1 first) with the limits applied.
        root: the root link (the base frame B).
        parts: per part (see the module doc), the names of its links.
        link_parent: link name -> its parent link's name (the root has none).
        assumptions: what was assumed for limits the files do not give, one sentence each.
        kinematic_flips: see below.
    """

    path: Path
    tcp: str
    limits_file: Path | None
    text: str
    sha256: str
    limits_sha256: str | None
    joints: tuple[JointLimits, ...]
    root: str
    parts: tuple[tuple[str, ...], ...]
    link_parent: tuple[tuple[str, str], ...]
    assumptions: tuple[str, ...] = ()
    #: IK: flip maps from the kinematics: link lengths, a shoulder offset from J1 (``drake_bpo.pipeline.ik.arm_flips``);
    #: False for a robot exported by ``drake-bpo robot --urdf`` (its ``<drake_bpo:ik flips="bundled">``),
    #: which so reproduces the bundled robot's results
    kinematic_flips: bool = True

    # ---- the robot-description interface (drake_bpo.model.robot.RobotDescription) ----------------------
    @property
    def name(self) -> str:
        return f"{self.path.name} (TCP {self.tcp})"

    @property
    def key(self) -> tuple:
        return ("urdf", self.content_hash())

    def content_hash(self) -> str:
        """A hash of the URDF file, the TCP frame and the limits applied."""
        h = hashlib.sha256(self.sha256.encode() + b"\0" + self.tcp.encode() + b"\0")
        h.update(json.dumps([[j.name, j.velocity, j.acceleration, j.effort] for j in self.joints]).encode())
        return h.hexdigest()

    def add_to(self, plant: MultibodyPlant, parent_frame: Frame | None = None, X_PB: RigidTransform | None = None,
               prefix: str = "robot") -> RobotInPlant:
        """Parse the robot into an unfinalized plant (model instance ``{prefix}_urdf``), its root link
        welded to ``parent_frame`` (default the world) at ``X_PB``, and apply the limits."""
        parser = Parser(plant)
        parser.SetAutoRenaming(True)
        with quiet_drake():
            (inst,) = parser.AddModelsFromString(self.text, "urdf")
        plant.RenameModelInstance(inst, f"{prefix}_urdf")
        root = plant.GetBodyByName(self.root, inst)
        plant.WeldFrames(parent_frame or plant.world_frame(), root.body_frame(), X_PB or RigidTransform())
        joints = [plant.GetJointByName(j.name, inst) for j in self.joints]
        for joint, lim in zip(joints, self.joints):
            joint.set_velocity_limits([-lim.velocity], [lim.velocity])
            joint.set_acceleration_limits([-lim.acceleration], [lim.acceleration])
        actuated = {int(plant.get_joint_actuator(a).joint().index()): plant.get_joint_actuator(a)
                    for a in plant.GetJointActuatorIndices()}  # (per instance: empty before Finalize)
        for joint, lim in zip(joints, self.joints):
            act = actuated.get(int(joint.index()))
            if act is not None:
                act.set_effort_limit(lim.effort)
            elif math.isfinite(lim.effort):
                plant.AddJointActuator(f"{joint.name()}_actuator", joint, lim.effort)
        body = {name: plant.GetBodyByName(name, inst) for part in self.parts for name in part}
        parts = [[body[n] for n in part] for part in self.parts]
        groups = [[body[child], body[parent]] for child, parent in self.link_parent]
        return RobotInPlant(self, [inst], root.body_frame(), plant.GetFrameByName(self.tcp, inst), joints, parts,
                            groups)

    def part_label(self, i: int, joint: int | None = None) -> str:
        links = ", ".join(self.parts[i])
        return f"J{joint} link {links}" if joint is not None else f"link {links}"

    def solution_fields(self) -> dict:
        return {"module_set": f"urdf:{self.path.stem}", "module_order": (self.path.name,),
                "module_connection": [], "base_connection": [[0, self.root, 0]], "robot": self.solution_robot()}

    def solution_robot(self) -> dict:
        """The ``robot`` object of a solution made for this robot."""
        return {"urdf": self.path.name, "sha256": self.sha256, "tcp": self.tcp,
                "limits": self.limits_file.name if self.limits_file else None, "limitsSha256": self.limits_sha256}

    def mismatch(self, solution) -> str:
        mine, theirs = self.solution_robot(), solution.robot
        if theirs is None:
            return (f"the solution is for the modular robot {solution.module_set} {' '.join(solution.module_order)}, "
                    f"not for {self.path.name}")
        for key, what in (("sha256", "URDF file"), ("tcp", "TCP frame"), ("limitsSha256", "limits file")):
            if theirs.get(key) != mine[key]:
                return (f"the solution is for another robot: its {what} is {_described(theirs, key)}, this one's "
                        f"{_described(mine, key)}")
        return ""


def _described(robot: dict, key: str) -> str:
    """A ``robot`` object's value for ``key`` in a message (a hash shortened, the URDF's name before its hash)."""
    value = robot.get(key)
    text = "none" if value is None else f"sha256 {value[:12]}…" if len(value) == 64 else repr(value)
    return f"{robot.get('urdf')} {text}" if key == "sha256" else text


# ---- loading -----------------------------------------------------------------------------------------

def load_robot(path: str | Path, tcp: str | None = None, limits: str | Path | None = None,
               package_paths: tuple[str | Path, ...] | list = ()) -> UrdfRobot:
    """Read and check a 6-axis arm's URDF file (see the module doc).

    Args:
        tcp: the TCP frame's name (default: see the module doc).
        limits: a YAML file of joint limits (velocity, acceleration, effort per joint name).
        package_paths: folders searched for the packages that ``package://`` URLs name.

    Raises:
        RobotError: naming the file and the field: unreadable or malformed, an unknown package or TCP
            frame, a joint without a velocity limit, a joint that is not revolute, a bad limits file.
        UnsupportedError: not 6 actuated joints (a 7-axis arm: redundant), or not a serial chain.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise RobotError(path, "", f"cannot read the robot file: {e.strerror or e}") from None
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as e:
        raise RobotError(path, "", f"malformed XML: {e}") from None
    if root.tag != "robot":
        raise RobotError(path, "", f"expected a URDF <robot>, but the root element is <{root.tag}>")
    _drop_world(root)
    bundled_flips = _take_ik_hint(root)
    _unique_materials(root)
    package_map = _package_map(path, package_paths)
    _resolve_meshes(root, path, package_map)
    ET.register_namespace("drake", "http://drake.mit.edu")
    text = ET.tostring(root, encoding="unicode")
    links = [el.get("name") for el in root.iter("link")]
    geometric = {el.get("name") for el in root.iter("link") if el.find("visual") is not None or el.find("collision") is not None}
    plant = MultibodyPlant(0.0)
    scene_graph = SceneGraph()  # kept alive with the plant: it holds a pointer
    plant.RegisterAsSourceForSceneGraph(scene_graph)  # so that geometry errors surface here too
    parser = Parser(plant)
    try:
        with quiet_drake():
            (inst,) = parser.AddModelsFromString(text, "urdf")
    except RuntimeError as e:
        raise RobotError(path, "", f"Drake cannot load it: {str(e).strip().splitlines()[0]}") from None
    bodies = [plant.get_body(b) for b in plant.GetBodyIndices(inst)]
    child_bodies = {plant.get_joint(j).child_body().index() for j in plant.GetJointIndices(inst)}
    roots = [b for b in bodies if b.index() not in child_bodies]
    if len(roots) != 1:
        names = [b.name() for b in roots]
        free = [j for j in root.iter("joint") if j.find("child") is not None and j.find("child").get("link") in names]
        if free:  # Drake leaves out a floating or planar joint: its child is loaded as a free body
            j = free[0]
            raise RobotError(path, f"joint[{j.get('name')}]", f"a {j.get('type')} joint (parent "
                             f"{j.find('parent').get('link') if j.find('parent') is not None else '?'}, child "
                             f"{j.find('child').get('link')}); drake_bpo handles one chain of revolute and fixed joints")
        raise RobotError(path, "link", f"expected one root link, but {names} have no parent joint")
    plant.WeldFrames(plant.world_frame(), roots[0].body_frame())
    actuated = [plant.get_joint(j) for j in plant.GetJointIndices(inst) if plant.get_joint(j).num_velocities() > 0]
    revolute = [j for j in actuated if isinstance(j, RevoluteJoint)]
    if len(revolute) == 7:
        others = [j.name() for j in actuated if j not in revolute]
        raise UnsupportedError(f"{path}: a 7-axis arm (joints {', '.join(j.name() for j in revolute)}"
                               + (f"; and {', '.join(others)}" if others else "") + "): redundant, with infinitely "
                               f"many IK solutions per goal; drake_bpo's IK handles {AXES}-axis arms only (see "
                               "docs/own_arm.md)")
    for j in actuated:
        if not isinstance(j, RevoluteJoint):
            raise RobotError(path, f"joint[{j.name()}]", f"a {j.type_name()} joint; drake_bpo handles revolute arms only")
    names = [j.name() for j in actuated]
    if len(actuated) != AXES:
        raise UnsupportedError(f"{path}: {len(actuated)} actuated joints ({', '.join(names) or 'none'}); drake_bpo "
                               f"handles {AXES}-axis arms only")
    plant.Finalize()
    moved = {j.name(): {plant.get_body(b).name() for b in plant.GetBodiesKinematicallyAffectedBy([j.index()])}
             for j in actuated}
    chain = sorted(actuated, key=lambda j: -len(moved[j.name()]))
    for a, b in zip(chain, chain[1:]):
        if b.child_body().name() not in moved[a.name()] or len(moved[b.name()]) == len(moved[a.name()]):
            raise UnsupportedError(f"{path}: joints {a.name()} and {b.name()} are not in one serial chain; drake_bpo "
                                   "handles serial arms only")
    last = moved[chain[-1].name()]
    tcp = tcp or _default_tcp(links, last, geometric)
    if not plant.HasFrameNamed(tcp, inst):
        frames = sorted(plant.get_frame(f).name() for f in plant.GetFrameIndices(inst) if plant.get_frame(f).name())
        raise RobotError(path, "--tcp", f"no frame {tcp!r} in the file; it has {frames}")
    if plant.GetFrameByName(tcp, inst).body().name() not in last:
        raise RobotError(path, "--tcp", f"frame {tcp!r} is not moved by the last joint {chain[-1].name()}; the TCP "
                                        f"must be on the last link ({', '.join(l for l in links if l in last)})")
    overrides, limits_sha = _read_overrides(limits, names) if limits is not None else ({}, None)
    joint_limits, assumptions = _resolve_limits(path, root, plant, chain, overrides)
    depth = {b.name(): sum(b.name() in moved[j.name()] for j in chain) for b in bodies}
    parts = tuple(tuple(l for l in links if depth.get(l) == k) for k in range(AXES + 1))
    parent_of = {plant.get_joint(j).child_body().name(): plant.get_joint(j).parent_body().name()
                 for j in plant.GetJointIndices(inst) if plant.get_joint(j).parent_body().model_instance() == inst}
    return UrdfRobot(path, tcp, Path(limits) if limits is not None else None, text,
                     hashlib.sha256(raw).hexdigest(), limits_sha, joint_limits, roots[0].name(), parts,
                     tuple(parent_of.items()), assumptions, not bundled_flips)


def _default_tcp(links: list[str], last: set[str], geometric: set[str]) -> str:
    """The last link (file order) the last joint moves that has no geometry, else the last it moves."""
    on_last = [l for l in links if l in last]
    bare = [l for l in on_last if l not in geometric]
    return (bare or on_last)[-1]


def _drop_world(root: ET.Element) -> None:
    """Leave out a ``world`` link and the joints to it (the solver places the base) and Gazebo's
    elements."""
    for el in list(root):
        if el.tag == "gazebo" or (el.tag == "link" and el.get("name") == "world"):
            root.remove(el)
        elif el.tag == "joint":
            ends = {el.find(t).get("link") for t in ("parent", "child") if el.find(t) is not None}
            if "world" in ends:
                root.remove(el)


def _take_ik_hint(root: ET.Element) -> bool:
    """Remove ``<drake_bpo:ik flips="bundled"/>`` (written by :func:`drake_bpo.model.robot.export_urdf`);
    True when it was there."""
    found = False
    for el in root.findall(f"{{{DRAKE_BPO_NS}}}ik"):
        found = found or el.get("flips") == "bundled"
        root.remove(el)
    return found


def _unique_materials(root: ET.Element) -> None:
    """Rename a visual's ``<material name>`` that an earlier one defined otherwise (``name_2``, …):
    URDF lets it redefine the name, Drake refuses."""
    seen: dict[str, bytes] = {}
    for material in root.iter("material"):
        name = material.get("name")
        if not name or not len(material):  # a reference to a named material
            continue
        body = b"".join(ET.tostring(el) for el in material)
        k, unique = 1, name
        while unique in seen and seen[unique] != body:
            k += 1
            unique = f"{name}_{k}"
        seen[unique] = body
        material.set("name", unique)


def _package_map(path: Path, package_paths) -> PackageMap:
    """Drake's PackageMap over ``package_paths``, the package holding ``path`` and ``ROS_PACKAGE_PATH``."""
    pm = PackageMap()
    for entry in package_paths:
        name, _, folder = str(entry).rpartition("=")
        if not Path(folder).is_dir():
            raise RobotError(entry, "--package-path", "not a folder")
        if name:
            _add(pm, name, Path(folder))
        else:
            pm.PopulateFromFolder(str(Path(folder).resolve()))
    for parent in path.resolve().parents:
        xml = parent / "package.xml"
        if xml.is_file():
            for name in (_package_name(xml), parent.name):  # installed as share/<folder name> too
                if name:
                    _add(pm, name, parent)
            break
    if os.environ.get("ROS_PACKAGE_PATH"):
        pm.PopulateFromRosPackagePath()
    return pm


def _add(pm: PackageMap, name: str, folder: Path) -> None:
    """Add package ``name`` at ``folder`` unless the map knows it already."""
    if not pm.Contains(name):
        pm.Add(name, str(folder.resolve()))


def _package_name(xml: Path) -> str | None:
    try:
        el = ET.parse(xml).getroot().find("name")
    except (OSError, ET.ParseError):
        return None
    return el.text.strip() if el is not None and el.text else None


def _resolve_meshes(root: ET.Element, path: Path, package_map: PackageMap) -> None:
    """Point every ``<mesh filename>`` at a file Drake reads: resolve URLs and relative paths, convert
    other formats (see the module doc). A visual mesh that cannot be converted is left out."""
    for link in root.iter("link"):
        for role in ("collision", "visual"):
            for el in list(link.findall(role)):
                mesh = el.find("geometry/mesh")
                if mesh is None:
                    continue
                field = f"link[{link.get('name')}].{role}.geometry.mesh.filename"
                source = _mesh_file(mesh.get("filename", ""), path, package_map, field)
                try:
                    mesh.set("filename", readable_mesh(source).resolve().as_uri())
                except ValueError as e:
                    if role == "visual":
                        link.remove(el)
                        continue
                    raise RobotError(path, field, str(e)) from None


def _mesh_file(url: str, path: Path, package_map: PackageMap, field: str) -> Path:
    if "://" in url and not url.startswith("file://"):
        try:
            found = Path(package_map.ResolveUrl(url))
        except RuntimeError as e:
            raise RobotError(path, field, f"cannot resolve {url!r} ({str(e).strip().splitlines()[0]}); give the "
                                          "package's folder with --package-path") from None
    else:
        found = Path(url.removeprefix("file://"))
        found = found if found.is_absolute() else path.resolve().parent / found
    if not found.is_file():
        raise RobotError(path, field, f"mesh file {found} does not exist")
    return found


def readable_mesh(source: Path) -> Path:
    """``source`` itself when Drake reads its format, else its conversion to .obj (trimesh), cached by
    the file's content.

    Raises:
        ValueError: trimesh cannot read the file or it holds no triangles."""
    if source.suffix.lower() in DRAKE_MESHES:
        return source
    data = source.read_bytes()
    key = hashlib.sha256(CONVERT_VERSION.encode() + source.suffix.lower().encode() + b"\0" + data).hexdigest()[:32]
    folder = cache.cache_root() / "robot_meshes"
    out = folder / f"{key}.obj"
    if out.is_file():
        return out
    import trimesh

    try:
        with warnings.catch_warnings():  # pycollada's NumPy deprecation warnings, not the user's concern
            warnings.simplefilter("ignore", DeprecationWarning)
            mesh = trimesh.load(str(source), force="mesh")
    except Exception as e:  # trimesh raises many kinds (ValueError, KeyError, collada's own) on bad files
        raise ValueError(f"cannot convert mesh {source}: {type(e).__name__}: {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"cannot convert mesh {source}: no triangles")
    return write_atomic(out, mesh.export(file_type="obj"))


def _read_overrides(limits: str | Path, names: list[str]) -> tuple[dict[str, dict[str, float]], str]:
    """The limits file's values per joint name (checked against the arm's joints) and its hash."""
    values = read_limits(limits, partial=True)
    for i, name in enumerate(values):
        if name not in names:
            raise RobotError(limits, f"joints[{i}].name", f"no joint {name!r} in the robot; its joints: {names}")
    return values, hashlib.sha256(Path(limits).read_bytes()).hexdigest()


def _urdf_efforts(root: ET.Element) -> dict[str, float]:
    """Joint name -> ``<limit effort>`` [N·m] of the URDF, where it is a positive number."""
    out = {}
    for j in root.iter("joint"):
        lim = j.find("limit")
        try:
            effort = float(lim.get("effort")) if lim is not None and lim.get("effort") is not None else 0.0
        except ValueError:
            continue
        if effort > 0:
            out[j.get("name")] = effort
    return out


def _resolve_limits(path: Path, root: ET.Element, plant: MultibodyPlant, chain, overrides) -> tuple[tuple[JointLimits, ...], tuple[str, ...]]:
    """Velocity, acceleration and effort of each joint: the limits file, else the URDF, else the
    assumptions of the module doc (listed)."""
    efforts = _urdf_efforts(root)
    actuators = {plant.get_joint_actuator(a).joint().name(): plant.get_joint_actuator(a).effort_limit()
                 for a in plant.GetJointActuatorIndices()}
    out, no_acc, no_tau = [], [], []
    for j in chain:
        given = overrides.get(j.name(), {})
        v = given.get("velocity", float(j.velocity_upper_limits()[0]))
        if not (math.isfinite(v) and v > 0):
            raise RobotError(path, f"joint[{j.name()}].limit.velocity",
                             f"no velocity limit [{LIMITS_UNITS['velocity']}]; give it in the file or with --limits")
        a = given.get("acceleration", float(j.acceleration_upper_limits()[0]))
        if not (math.isfinite(a) and a > 0):
            a = v / ASSUMED_RAMP_S
            no_acc.append(f"{j.name()} {a:.3g}")
        tau = given.get("effort", actuators.get(j.name(), efforts.get(j.name(), math.inf)))
        if not (tau > 0 and math.isfinite(tau)):
            tau = math.inf
            no_tau.append(j.name())
        out.append(JointLimits(j.name(), v, a, tau))
    notes = []
    if no_acc:
        notes.append(f"{path.name}: no acceleration limit for {len(no_acc)} joint(s); assumed the velocity limit "
                     f"reached in {ASSUMED_RAMP_S:g} s: {', '.join(no_acc)} rad/s² (give them with --limits FILE.yaml)")
    if no_tau:
        notes.append(f"{path.name}: no torque limit for {', '.join(no_tau)}: assumed unlimited, so a task's torque "
                     "constraint goes unchecked for them (give them with --limits FILE.yaml)")
    return tuple(out), tuple(notes)


def example_robots() -> Path | None:
    """``share/example-robot-data/robots`` of the installed example-robot-data wheel (PyPI, the optional
    ``[robots]`` dependency: UR3/5/10, Kinova, Panda, … URDF files with their meshes), or None."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        if str(f).endswith("share/example-robot-data/package.xml"):
            return Path(dist.locate_file(f)).parent / "robots"
    return None
