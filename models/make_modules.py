"""Write the module URDFs and the module-set file of drake_bpo's modrob-gen2-like module set.

The study's robot is assembled from modrob-gen2 modules whose kinematic and inertial data are not
public (../shared/bpo24/robot/modrob_gen2_known_facts.json). This script is the single place where the
stand-in modules are sized; it writes one URDF per module and ``modrob_gen2.json`` next to itself:

    python models/make_modules.py

The written files are committed; ``tests/test_robot.py`` checks that they match this script.

Conventions, shared by every module:
- Lengths in m, masses in kg, angles in rad, velocities in rad/s, accelerations in rad/s², torques in N·m.
- A connector is a frame. An input connector (``*_c_in``, ``gripper_in``, ``base``) has its z axis
  pointing into the module, along the kinematic chain; an output connector (``*_c_out``, ``105_base``)
  has its z axis pointing out of the module, along the chain. Two modules are joined by welding an
  output connector to the next module's input connector with the identity transform.
- A joint module is an "L": its output leaves at 90°, the output connector's z axis is the input's +y
  axis and its y axis the input's z axis. The large module (2) turns at its input connector, about the
  input's z axis: J1 yaw, J2 shoulder and J3 elbow (parallel to J2 through link 24's bend). The small
  module (1) turns at its output connector, about the output's z axis, which passes through the
  centre of its housing's end sphere: after the forearm, J4 is parallel to J3, J5 at 90°, and J6 turns
  the gripper about the tool axis (a UR-style wrist, the wrist point on the tool axis 0.131 m behind
  the TCP). The study's published solution supports that arrangement: it holds one TCP orientation at
  three goal configurations, which an arm with J2, J3, J4 parallel fits to 0.0005 rad and a
  roll-pitch-roll wrist only to 0.21 rad, against the goals' 0.0087 rad
  (``studies/published_kinematics.py``). :data:`FIRST_WRIST` is the
  first stand-in's small module, turning at its input (J4 rolling about the forearm).
- Collision geometry is spheres, capsules and boxes only (a cylinder–cylinder signed distance inside
  SNOPT raised a GJK exception here, see MEASURED.md). Visual geometry uses the same shapes.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent

# ---- the sizes: every number that shapes the robot -------------------------------------------------
BASE_HEIGHT = 0.10  # module 105: pedestal height [m]
BASE_RADIUS = 0.08

LARGE = dict(length=0.16, radius=0.065, mass=2.6,  # module 2: large joint module
             q_limit=2 * math.pi, velocity=2.0, acceleration=0.9, effort=180.0)
SMALL = dict(length=0.09, radius=0.042, mass=1.1, joint_at="output",  # module 1: small joint module
             q_limit=2 * math.pi, velocity=2.5, acceleration=1.0, effort=40.0)

#: The first stand-in's wrist (until 2026-12-16): each small module's joint at its input, so J4 rolls
#: about the forearm and the tool axis is at 90° to J6, with the wrist point 90 mm off the tool axis.
#: Kept for the tests' reproducers that were found with it; write it with ``main(folder, FIRST_WRIST)``.
FIRST_WRIST = dict(SMALL, joint_at="input")

LINK24 = dict(length=0.70, bend=0.12, radius=0.055, mass=2.1)  # upper arm: straight, then an L bend
LINK25 = dict(length=0.64, radius=0.050, mass=1.5)  # forearm: straight, large to small connector

GRIPPER = dict(height=0.078, width=0.0538, depth=0.026, finger_height=0.0215, mass=0.31)  # Zimmer GEP2010IL


@dataclass
class Shape:
    """A collision and visual primitive in a link frame."""

    kind: str  # "box" (size x y z), "capsule" (radius, length along z), "sphere" (radius)
    dims: tuple[float, ...]
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def geometry(self) -> str:
        if self.kind == "box":
            return f'<box size="{_f(self.dims[0])} {_f(self.dims[1])} {_f(self.dims[2])}"/>'
        if self.kind == "capsule":
            return f'<capsule radius="{_f(self.dims[0])}" length="{_f(self.dims[1])}"/>'
        if self.kind == "sphere":
            return f'<sphere radius="{_f(self.dims[0])}"/>'
        raise ValueError(self.kind)


@dataclass
class Link:
    name: str
    mass: float
    com: tuple[float, float, float]
    inertia: tuple[float, float, float]  # principal moments about the COM, link axes [kg m²]
    shapes: list[Shape] = field(default_factory=list)
    color: str = "0.85 0.85 0.88 1"


def _f(x: float) -> str:
    return f"{x:.12g}"


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Solid cylinder along z."""
    ixx = m * (3 * r * r + h * h) / 12.0
    return (ixx, ixx, 0.5 * m * r * r)


def _box_inertia(m: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    return (m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0)


def _capsule_z(r: float, z0: float, z1: float) -> Shape:
    """A capsule whose axis runs along z from z0 to z1 (cap centres), in the link frame."""
    return Shape("capsule", (r, abs(z1 - z0)), (0.0, 0.0, 0.5 * (z0 + z1)))


def _capsule_y(r: float, y0: float, y1: float, z: float) -> Shape:
    """A capsule along y from y0 to y1 at height z."""
    return Shape("capsule", (r, abs(y1 - y0)), (0.0, 0.5 * (y0 + y1), z), (math.pi / 2, 0.0, 0.0))


def _link_xml(link: Link) -> str:
    ixx, iyy, izz = link.inertia
    parts = [f'  <link name="{link.name}">',
             "    <inertial>",
             f'      <origin xyz="{_vec(link.com)}" rpy="0 0 0"/>',
             f'      <mass value="{_f(link.mass)}"/>',
             f'      <inertia ixx="{_f(ixx)}" iyy="{_f(iyy)}" izz="{_f(izz)}" ixy="0" ixz="0" iyz="0"/>',
             "    </inertial>"]
    for i, s in enumerate(link.shapes):
        origin = f'<origin xyz="{_vec(s.xyz)}" rpy="{_vec(s.rpy)}"/>'
        parts += [f'    <visual name="{link.name}_visual_{i}">', f"      {origin}",
                  f"      <geometry>{s.geometry()}</geometry>",
                  f'      <material name="{link.name}_material"><color rgba="{link.color}"/></material>',
                  "    </visual>",
                  f'    <collision name="{link.name}_collision_{i}">', f"      {origin}",
                  f"      <geometry>{s.geometry()}</geometry>", "    </collision>"]
    parts.append("  </link>")
    return "\n".join(parts)


def _frame_xml(name: str, link: str, xyz, rpy=(0.0, 0.0, 0.0)) -> str:
    return f'  <frame name="{name}" link="{link}" xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _urdf(name: str, body: list[str]) -> str:
    return "\n".join(['<?xml version="1.0"?>',
                      f"<!-- Generated by models/make_modules.py; edit that script, not this file. -->",
                      f'<robot name="{name}" xmlns:drake="http://drake.mit.edu">', *body, "</robot>", ""])


# The output of an L module: a half turn about (0, 1, 1)/√2, so z_out = +y_in, y_out = +z_in and
# x_out = -x_in. Two L modules in a row then give an upright arm at q = 0 (z_out of the second = z_in of
# the first), so the zero configuration is a "candle".
L_TURN_RPY = (math.pi / 2, 0.0, math.pi)


def base_module() -> str:
    h, r = BASE_HEIGHT, BASE_RADIUS
    body = Link("105_body", 4.0, (0, 0, h / 2), _box_inertia(4.0, 2 * r, 2 * r, h),
                [Shape("box", (2 * r, 2 * r, h), (0, 0, h / 2))], color="0.3 0.3 0.32 1")
    return _urdf("105", [_link_xml(body),
                         _frame_xml("base", "105_body", (0, 0, 0)),
                         _frame_xml("105_base", "105_body", (0, 0, h))])


def _joint_xml(name: str, p: dict, xyz, rpy) -> tuple[str, str]:
    """The revolute joint ``{name}_joint`` from ``{name}_proximal`` to ``{name}_distal`` at (xyz, rpy)
    in the proximal link, about its z axis, with the limits of ``p``; and its transmission."""
    joint = (f'  <joint name="{name}_joint" type="revolute">\n'
             f'    <parent link="{name}_proximal"/>\n    <child link="{name}_distal"/>\n'
             f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n    <axis xyz="0 0 1"/>\n'
             f'    <limit lower="{_f(-p["q_limit"])}" upper="{_f(p["q_limit"])}" velocity="{_f(p["velocity"])}"'
             f' effort="{_f(p["effort"])}" drake:acceleration="{_f(p["acceleration"])}"/>\n'
             f"  </joint>")
    transmission = (f'  <transmission name="{name}_transmission">\n'
                    f"    <type>transmission_interface/SimpleTransmission</type>\n"
                    f'    <joint name="{name}_joint"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>\n'
                    f'    <actuator name="{name}_motor"><mechanicalReduction>1</mechanicalReduction></actuator>\n'
                    f"  </transmission>")
    return joint, transmission


def joint_module(name: str, p: dict) -> str:
    """An L joint module: the revolute joint at the input (about the input's z) or, with
    ``p["joint_at"] == "output"``, at the output (about the output's z); the output at 90° at the far
    end either way."""
    if p.get("joint_at", "input") == "output":
        return joint_module_at_output(name, p)
    length, r, m = p["length"], p["radius"], p["mass"]
    flange = Link(f"{name}_proximal", 0.1 * m, (0, 0, 0.005), _cylinder_inertia(0.1 * m, r, 0.01))
    # The housing: a capsule along the input axis, ending in a sphere where the output leaves sideways.
    # Its cap centre sits one radius in from the input face, so the housing stays inside the module.
    housing = [_capsule_z(r, r, length - r), Shape("sphere", (r,), (0, 0, length - r))]
    distal = Link(f"{name}_distal", 0.9 * m, (0, 0, length / 2), _cylinder_inertia(0.9 * m, r, length),
                  housing, color="0.15 0.35 0.75 1")
    joint, transmission = _joint_xml(name, p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    # The output face: the side of the end sphere, one radius off the axis, facing +y.
    out_xyz = (0.0, r, length - r)
    return _urdf(name, [_link_xml(flange), _link_xml(distal), joint, transmission,
                        _frame_xml(f"{name}_c_in", f"{name}_proximal", (0, 0, 0)),
                        _frame_xml(f"{name}_c_out", f"{name}_distal", out_xyz, L_TURN_RPY)])


def joint_module_at_output(name: str, p: dict) -> str:
    """An L joint module whose joint turns its output flange: the housing (a capsule along the input
    axis ending in a sphere) is fixed to the input, and the joint axis is the output's z, through the
    sphere's centre. Three in a row after the forearm give a UR-style wrist: the first axis parallel
    to the elbow, each next one at 90°, the last one along the tool axis."""
    length, r, m = p["length"], p["radius"], p["mass"]
    housing = [_capsule_z(r, r, length - r), Shape("sphere", (r,), (0, 0, length - r))]
    body = Link(f"{name}_proximal", 0.9 * m, (0, 0, length / 2), _cylinder_inertia(0.9 * m, r, length),
                housing, color="0.15 0.35 0.75 1")
    # The flange: a disc on the output face; inside the housing's envelope, so no collision shape.
    flange = Link(f"{name}_distal", 0.1 * m, (0, 0, -0.005), _cylinder_inertia(0.1 * m, r, 0.01))
    out_xyz = (0.0, r, length - r)
    joint, transmission = _joint_xml(name, p, out_xyz, L_TURN_RPY)
    return _urdf(name, [_link_xml(body), _link_xml(flange), joint, transmission,
                        _frame_xml(f"{name}_c_in", f"{name}_proximal", (0, 0, 0)),
                        _frame_xml(f"{name}_c_out", f"{name}_distal", (0, 0, 0))])


def link24() -> str:
    """Upper arm: straight along the input z, then an L bend so that the next joint axis is parallel to
    the previous one (the elbow axis parallel to the shoulder axis)."""
    L, b, r, m = LINK24["length"], LINK24["bend"], LINK24["radius"], LINK24["mass"]
    shapes = [_capsule_z(r, r, L - r), _capsule_y(r, 0.0, -b, L - r)]
    body = Link("24_body", m, (0, -b / 4, L / 2), _cylinder_inertia(m, r, L), shapes)
    # Out at the end of the bend, facing -y: z_out = -y_in, so the next joint axis is parallel to the
    # joint axis before this link (the elbow parallel to the shoulder).
    out_rpy = (math.pi / 2, 0.0, 0.0)  # RotX(+90°) maps z to -y
    return _urdf("24", [_link_xml(body),
                        _frame_xml("24_c_in", "24_body", (0, 0, 0)),
                        _frame_xml("24_c_out", "24_body", (0, -b, L - r), out_rpy)])


def link25() -> str:
    """Forearm: a straight tube from a large to a small connector."""
    L, r, m = LINK25["length"], LINK25["radius"], LINK25["mass"]
    body = Link("25_body", m, (0, 0, L / 2), _cylinder_inertia(m, r, L), [_capsule_z(r, r, L - r)])
    return _urdf("25", [_link_xml(body),
                        _frame_xml("25_c_in", "25_body", (0, 0, 0)),
                        _frame_xml("25_c_out", "25_body", (0, 0, L))])


def gripper() -> str:
    g = GRIPPER
    h, w, d, fh, m = g["height"], g["width"], g["depth"], g["finger_height"], g["mass"]
    shapes = [Shape("box", (w, d, h), (0, 0, h / 2)),
              Shape("box", (0.012, d, fh), (-w / 2 + 0.006, 0, h + fh / 2)),
              Shape("box", (0.012, d, fh), (w / 2 - 0.006, 0, h + fh / 2))]
    body = Link("GEP2010IL_body", m, (0, 0, h / 2), _box_inertia(m, w, d, h), shapes, color="0.2 0.2 0.2 1")
    # TCP between the fingers: half a finger above the body's top face (timor's 'between_fingers').
    return _urdf("GEP2010IL", [_link_xml(body),
                               _frame_xml("gripper_in", "GEP2010IL_body", (0, 0, 0)),
                               _frame_xml("between_fingers", "GEP2010IL_body", (0, 0, h + fh / 2))])


def module_set() -> dict:
    """The module-set description: which file holds each module and how its connectors fit."""
    def conn(name, role, kind, size):
        return {"name": name, "role": role, "type": kind, "size": size}

    return {
        "name": "modrob-gen2",
        "note": "drake_bpo's stand-in for the modrob-gen2 modules; sizes from models/make_modules.py",
        "defaultOrder": ["105", "2", "2", "24", "2", "25", "1", "1", "1", "GEP2010IL"],
        "modules": {
            "105": {"file": "105.urdf", "kind": "base",
                    "connectors": [conn("base", "in", "base", "world"), conn("105_base", "out", "flange", "large")]},
            "2": {"file": "2.urdf", "kind": "joint",
                  "connectors": [conn("2_c_in", "in", "flange", "large"), conn("2_c_out", "out", "flange", "large")]},
            "24": {"file": "24.urdf", "kind": "link",
                   "connectors": [conn("24_c_in", "in", "flange", "large"), conn("24_c_out", "out", "flange", "large")]},
            "25": {"file": "25.urdf", "kind": "link",
                   "connectors": [conn("25_c_in", "in", "flange", "large"), conn("25_c_out", "out", "flange", "small")]},
            "1": {"file": "1.urdf", "kind": "joint",
                  "connectors": [conn("1_c_in", "in", "flange", "small"), conn("1_c_out", "out", "flange", "small")]},
            "GEP2010IL": {"file": "GEP2010IL.urdf", "kind": "gripper", "tcp": "between_fingers",
                          "connectors": [conn("gripper_in", "in", "flange", "small")]},
        },
    }


def files(small: dict | None = None) -> dict[str, str]:
    """Every file this script writes, name to text; ``small``: the small joint module's sizes
    (default :data:`SMALL`)."""
    return {
        "105.urdf": base_module(),
        "2.urdf": joint_module("2", LARGE),
        "24.urdf": link24(),
        "25.urdf": link25(),
        "1.urdf": joint_module("1", small or SMALL),
        "GEP2010IL.urdf": gripper(),
        "modrob_gen2.json": json.dumps(module_set(), indent=2) + "\n",
    }


def main(folder: Path = HERE, small: dict | None = None) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files(small).items():
        (folder / name).write_text(text)
        print(f"wrote {folder / name}")


if __name__ == "__main__":
    import sys

    # python models/make_modules.py [FOLDER [first-wrist]]: the bundled files, or a variant elsewhere
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else HERE,
         FIRST_WRIST if sys.argv[2:3] == ["first-wrist"] else None)
