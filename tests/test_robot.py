"""The modular robot: module files, assembly, forward kinematics against hand-computed values, limits,
reach, URDF export."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml
from pydrake.geometry import Box, Capsule, Cylinder, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from drake_bpo.model import robot as rb
from drake_bpo.errors import RobotError
from drake_bpo.model.robot import STUDY_ORDER, Robot, add_robot, export_urdf, load_module_set, models_dir, robot_spec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


def test_module_files_match_their_generator():
    sys.path.insert(0, str(ROOT / "models"))
    import make_modules

    for name, text in make_modules.files().items():
        assert (models_dir() / name).read_text() == text, f"models/{name} is stale: run python models/make_modules.py"


def test_default_robot_is_the_study_order(robot):
    assert robot.spec.order == STUDY_ORDER
    assert robot.num_joints == 6
    conns, base = robot.spec.cobra_connections()
    assert conns[0] == [0, "105_base", 1, "2_c_in"]
    assert conns[-1] == [8, "1_c_out", 9, "gripper_in"]
    assert base == [[0, "base", 0]]


def test_forward_kinematics_at_zero_is_the_hand_computed_candle(robot):
    # Hand-computed from models/make_modules.py: pedestal 0.10; each L module adds r sideways and L - r
    # along its axis (large: r 0.065, L 0.16; small: r 0.042, L 0.09); link 24 goes up 0.645 and 0.12
    # back; link 25 up 0.64; the TCP lies 0.08875 past the gripper flange.
    X = robot.tcp_pose(np.zeros(6))
    np.testing.assert_allclose(X.translation(), [0.0, -0.27575, 1.748], atol=1e-9)
    np.testing.assert_allclose(X.rotation().matrix(), [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-9)
    np.testing.assert_allclose(robot.joint_origin(1), [0.0, 0.065, 0.195], atol=1e-9)
    np.testing.assert_allclose(robot.joint_origin(2), [0.0, 0.04, 0.905], atol=1e-9)


def test_forward_kinematics_of_single_joint_motions(robot):
    # J1 turns the whole arm about the world z axis.
    q = np.zeros(6)
    q[0] = math.pi / 2
    np.testing.assert_allclose(robot.tcp_pose(q).translation(), [0.27575, 0.0, 1.748], atol=1e-9)
    # J2 (axis +y through (0, 0.065, 0.195)) tips the arm forward by 90°: the 1.553 m above the shoulder
    # becomes 1.553 m along +x.
    q = np.zeros(6)
    q[1] = math.pi / 2
    np.testing.assert_allclose(robot.tcp_pose(q).translation(), [1.553, -0.27575, 0.195], atol=1e-9)


def test_limits_come_from_the_module_urdfs(robot):
    lim = robot.limits
    np.testing.assert_allclose(lim.a_max, [0.9, 0.9, 0.9, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(lim.v_max, [2.0, 2.0, 2.0, 2.5, 2.5, 2.5])
    np.testing.assert_allclose(lim.q_upper, 2 * math.pi)
    assert np.all(lim.tau_max[:3] > lim.tau_max[3:])


def test_reach_bounds_every_sampled_tcp_position(robot):
    reach = robot.reach
    rng = np.random.default_rng(0)
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, 6)
        X = robot.tcp_pose(q)
        assert np.linalg.norm(X.translation() - reach.center) <= reach.tcp_from_center + 1e-9
        assert np.linalg.norm(X @ reach.p_TW - reach.center) <= reach.wrist_from_center + 1e-9
    assert reach.tcp_from_center > 1.45  # the study's robot reaches at least ~1.45 m


def test_wrist_point_is_fixed_in_the_tcp_frame(robot):
    p_TW = robot.reach.p_TW
    rng = np.random.default_rng(1)
    q = rng.uniform(-3, 3, 6)
    W = robot.tcp_pose(q) @ p_TW
    q[4:] = rng.uniform(-3, 3, 2)  # the last two joints do not move the wrist point
    np.testing.assert_allclose(robot.tcp_pose(q) @ p_TW, W, atol=1e-12)


@pytest.mark.parametrize("order, field, words", [
    (["105", "2", "X9", "GEP2010IL"], "moduleOrder[2]", "unknown module 'X9'"),
    (["2", "2", "GEP2010IL"], "moduleOrder[0]", "must be a base"),
    (["105", "2", "2"], "moduleOrder[2]", "must be a gripper"),
    (["105", "1", "GEP2010IL"], "moduleOrder[1]", "connectors do not fit"),
    (["105", "2", "2", "25", "2", "GEP2010IL"], "moduleOrder[4]", "connectors do not fit"),
])
def test_invalid_orders_are_clear_errors(order, field, words):
    with pytest.raises(RobotError) as e:
        robot_spec(order)
    assert field in str(e.value) and words in str(e.value) and "modrob_gen2.json" in str(e.value)


def test_other_valid_orders_assemble():
    r = Robot(robot_spec(["105", "2", "2", "24", "2", "25", "1", "GEP2010IL"]))
    assert r.num_joints == 4


# ---- URDF export: the exported file against the built-in assembly --------------------------------------

URDF_GEOMETRY = {"box", "cylinder", "sphere", "mesh"}  # URDF's own geometry elements


@pytest.fixture(scope="module")
def exported(robot, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("urdf") / "robot.urdf"
    export_urdf(robot.spec, path)
    return path


def _plant_with_geometry(load):
    """A finalized plant with a SceneGraph (for the collision shapes); ``load(plant)`` adds the robot."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    out = load(plant)
    plant.Finalize()
    return plant, scene_graph.model_inspector(), out


@pytest.fixture(scope="module")
def original(robot):
    """The built-in assembly (drake_bpo.model.robot.add_robot), with its geometry."""
    return _plant_with_geometry(lambda plant: add_robot(plant, robot.spec))


@pytest.fixture(scope="module")
def reloaded(exported):
    """The exported file as Drake's parser reads it, its 'base' link welded to the world."""
    def load(plant):
        (inst,) = Parser(plant).AddModels(str(exported))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", inst))
        return inst
    return _plant_with_geometry(load)


def _exported_name(parts, element) -> str:
    """The exported name of a body or joint of the built-in assembly: ``m{module index}_{name}``."""
    return f"m{parts.instances.index(element.model_instance())}_{element.name()}"


def _bodies(parts):
    """(built-in body, exported body name) for every body of the robot."""
    return [(b, _exported_name(parts, b)) for bodies in parts.bodies_per_module for b in bodies]


def _shapes(plant, inspector, body) -> list[tuple[str, tuple, RigidTransform]]:
    """The body's collision shapes as (kind, dimensions [m], X_BG pose in the body frame)."""
    out = []
    for gid in inspector.GetGeometries(plant.GetBodyFrameIdOrThrow(body.index()), Role.kProximity):
        s, X = inspector.GetShape(gid), inspector.GetPoseInFrame(gid)
        if isinstance(s, Box):
            out.append(("box", (s.width(), s.depth(), s.height()), X))
        elif isinstance(s, Sphere):
            out.append(("sphere", (s.radius(),), X))
        elif isinstance(s, Cylinder):
            out.append(("cylinder", (s.radius(), s.length()), X))
        elif isinstance(s, Capsule):
            out.append(("capsule", (s.radius(), s.length()), X))
        else:
            out.append((type(s).__name__, (), X))
    return out


def _split(kind, dims, X):
    """What a shape should become in plain URDF: a capsule (axis z of its frame) is a cylinder of the
    same radius and length in the same frame plus a sphere of that radius at each end."""
    if kind != "capsule":
        return [(kind, dims, X)]
    r, length = dims
    return [("cylinder", (r, length), X)] + [("sphere", (r,), X @ RigidTransform([0.0, 0.0, s * length / 2]))
                                             for s in (1.0, -1.0)]


def _same_shape(a, b) -> bool:
    (ka, da, Xa), (kb, db, Xb) = a, b
    if ka != kb or not np.allclose(da, db, rtol=0, atol=1e-12):
        return False
    if ka == "sphere":  # a sphere's orientation does not matter
        return np.allclose(Xa.translation(), Xb.translation(), rtol=0, atol=1e-9)
    return Xa.IsNearlyEqualTo(Xb, 1e-9)


def _signed_distance(shape, p_B: np.ndarray) -> float:
    """Signed distance [m] from point p_B (body frame) to a sphere, cylinder or capsule (axis z)."""
    kind, dims, X = shape
    x, y, z = X.inverse() @ p_B
    if kind == "sphere":
        return float(np.linalg.norm([x, y, z]) - dims[0])
    r, half = dims[0], dims[1] / 2
    if kind == "capsule":
        return float(np.linalg.norm([x, y, z - np.clip(z, -half, half)]) - r)
    assert kind == "cylinder"
    d_r, d_z = math.hypot(x, y) - r, abs(z) - half
    return float(min(max(d_r, d_z), 0.0) + math.hypot(max(d_r, 0.0), max(d_z, 0.0)))


def _surface_points(shape, n: int = 24) -> list[np.ndarray]:
    """Points on the surface of a sphere, cylinder or capsule (axis z), in the body frame."""
    kind, dims, X = shape
    r = dims[0]
    half = dims[1] / 2 if kind != "sphere" else 0.0
    ring = [(math.cos(2 * math.pi * k / n), math.sin(2 * math.pi * k / n)) for k in range(n)]
    pts = [(r * c, r * s, z) for c, s in ring for z in np.linspace(-half, half, 5)] if kind != "sphere" else []
    for e in np.linspace(-math.pi / 2, math.pi / 2, 9):  # the end caps (a sphere: all of it)
        for c, s in ring:
            v = np.array([r * math.cos(e) * c, r * math.cos(e) * s, r * math.sin(e)])
            if kind == "sphere":
                pts.append(tuple(v))
            elif kind == "capsule":
                pts.append(tuple(v + [0, 0, half if v[2] >= 0 else -half]))
    if kind == "cylinder":  # flat ends
        pts += [(f * r * c, f * r * s, sz * half) for c, s in ring for f in (0.0, 0.5, 1.0) for sz in (1, -1)]
    return [X @ np.array(p, float) for p in pts]


def test_exported_urdf_is_well_formed_xml_with_only_urdf_geometry(exported):
    root = ET.parse(exported).getroot()  # the old file's comment held '--': ill-formed XML
    assert root.tag == "robot"
    kinds = [child.tag for g in root.iter("geometry") for child in g]
    assert kinds and set(kinds) <= URDF_GEOMETRY, sorted(set(kinds) - URDF_GEOMETRY)
    assert {"box", "cylinder", "sphere"} <= set(kinds)
    assert "<frame" not in exported.read_text()  # no Drake-only frames either
    # Drake's acceleration limit stays where Drake's parser reads it: /robot/joint/limit/@drake:acceleration.
    limits = [j.find("limit") for j in root.iter("joint") if j.get("type") == "revolute"]
    assert len(limits) == 6 and all(lim.get("{http://drake.mit.edu}acceleration") for lim in limits)


def test_xml_comments_never_hold_a_double_hyphen():
    for text in ["drake-bpo robot --urdf FILE", "a---b-", "-", "--", "x -- y -->"]:
        comment = rb._xml_comment(text)
        assert comment.startswith("<!--") and comment.endswith("-->")
        assert "--" not in comment[4:-3] and not comment[4:-3].endswith("-")
        ET.fromstring(f"<r>{comment}</r>")  # well-formed


def test_exported_urdf_reloads_in_drake_as_the_same_robot(robot, original, reloaded):
    (p0, _, parts), (p1, _, _) = original, reloaded
    c0, c1 = p0.CreateDefaultContext(), p1.CreateDefaultContext()
    bodies = _bodies(parts)
    assert len(bodies) == 16
    # Kinematics: every body and the TCP at random joint configurations, to 1e-9 m / rad.
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-3, 3, 6)
        p0.SetPositions(c0, q)
        for k, j in enumerate(parts.joints):
            p1.GetJointByName(_exported_name(parts, j)).set_angle(c1, q[k])
        X_tcp = p1.GetFrameByName("tcp").CalcPoseInWorld(c1)
        assert X_tcp.IsNearlyEqualTo(robot.tcp_pose(q), 1e-9)
        assert X_tcp.IsNearlyEqualTo(parts.tcp_frame.CalcPoseInWorld(c0), 1e-9)
        for b, name in bodies:
            assert p1.GetBodyByName(name).EvalPoseInWorld(c1).IsNearlyEqualTo(b.EvalPoseInWorld(c0), 1e-9), name
    # Masses and inertias, body by body.
    for b, name in bodies:
        m0, m1 = b.default_spatial_inertia(), p1.GetBodyByName(name).default_spatial_inertia()
        assert m1.get_mass() == pytest.approx(m0.get_mass(), abs=1e-12), name
        np.testing.assert_allclose(m1.get_com(), m0.get_com(), atol=1e-12)
        np.testing.assert_allclose(m1.CalcRotationalInertia().CopyToFullMatrix3(),
                                   m0.CalcRotationalInertia().CopyToFullMatrix3(), atol=1e-12)
    # Joint limits: position [rad], velocity [rad/s], acceleration [rad/s²], effort [N·m].
    effort = {p1.get_joint_actuator(a).joint().name(): p1.get_joint_actuator(a).effort_limit()
              for a in p1.GetJointActuatorIndices()}
    lim = robot.limits
    for k, j in enumerate(parts.joints):
        j1 = p1.GetJointByName(_exported_name(parts, j))
        assert (j1.position_lower_limits()[0], j1.position_upper_limits()[0]) == (lim.q_lower[k], lim.q_upper[k])
        assert (j1.velocity_lower_limits()[0], j1.velocity_upper_limits()[0]) == (-lim.v_max[k], lim.v_max[k])
        assert (j1.acceleration_lower_limits()[0], j1.acceleration_upper_limits()[0]) == (-lim.a_max[k], lim.a_max[k])
        assert effort[j1.name()] == lim.tau_max[k]
    np.testing.assert_array_equal(p1.GetAccelerationUpperLimits(), lim.a_max)


def test_exported_urdf_has_the_same_collision_shapes_with_capsules_split(original, reloaded):
    (p0, i0, parts), (p1, i1, _) = original, reloaded
    capsules = shapes = 0
    for b, name in _bodies(parts):
        old, new = _shapes(p0, i0, b), _shapes(p1, i1, p1.GetBodyByName(name))
        n_caps = sum(s[0] == "capsule" for s in old)
        capsules, shapes = capsules + n_caps, shapes + len(old)
        assert len(new) == len(old) + 2 * n_caps, name  # each capsule: a cylinder and two spheres
        assert not any(s[0] == "capsule" for s in new)
        unused = list(new)
        for shape in old:
            pieces = []
            for want in _split(*shape):
                match = next((s for s in unused if _same_shape(s, want)), None)
                assert match is not None, f"{name}: no {want[0]} {want[1]} for its {shape[0]} {shape[1]}"
                unused.remove(match)
                pieces.append(match)
            if shape[0] == "capsule":
                # The pieces' union is the capsule: every point of the capsule's surface lies on the
                # union's surface, and every point of a piece's surface lies in the capsule.
                for p in _surface_points(shape):
                    assert abs(min(_signed_distance(s, p) for s in pieces)) < 1e-9
                for piece in pieces:
                    for p in _surface_points(piece):
                        assert _signed_distance(shape, p) < 1e-9
        assert not unused
    assert (capsules, shapes) == (9, 19)  # the study robot's collision capsules and shapes


def test_exported_urdf_can_keep_drake_capsules(robot, original, tmp_path):
    path = tmp_path / "robot.urdf"
    text = export_urdf(robot.spec, path, capsules="drake")
    kinds = {child.tag for g in ET.fromstring(text).iter("geometry") for child in g}
    assert "{http://drake.mit.edu}capsule" in kinds and "cylinder" not in kinds
    p0, i0, parts = original
    p1, i1, _ = _plant_with_geometry(lambda plant: Parser(plant).AddModels(str(path)))
    for b, name in _bodies(parts):
        old, new = _shapes(p0, i0, b), _shapes(p1, i1, p1.GetBodyByName(name))
        assert len(new) == len(old) and all(any(_same_shape(s, t) for t in new) for s in old), name
    with pytest.raises(ValueError, match="capsules"):
        export_urdf(robot.spec, capsules="cone")


def test_limits_sidecar_round_trips(robot, exported, reloaded):
    sidecar = rb.limits_path(exported)
    assert sidecar == exported.with_name("robot.limits.yaml") and sidecar.is_file()
    raw = yaml.safe_load(sidecar.read_text())  # plain YAML for other tools
    assert raw["urdf"] == "robot.urdf"
    assert raw["units"] == {"velocity": "rad/s", "acceleration": "rad/s^2", "effort": "N*m"}
    limits = rb.read_limits(sidecar)
    p1, _, _ = reloaded
    names = list(limits)
    assert names == [_exported_name(robot.parts, j) for j in robot.parts.joints]  # chain order, J1 first
    lim = robot.limits
    for k, name in enumerate(names):
        assert limits[name] == {"velocity": lim.v_max[k], "acceleration": lim.a_max[k], "effort": lim.tau_max[k]}
        assert p1.GetJointByName(name).acceleration_upper_limits()[0] == limits[name]["acceleration"]
    bad = exported.parent / "bad.limits.yaml"
    bad.write_text("joints:\n- {name: J1, velocity: 2.0, acceleration: -1, effort: 1}\n")
    with pytest.raises(RobotError, match=r"bad.limits.yaml: joints\[0\].acceleration"):
        rb.read_limits(bad)


def test_module_set_file_errors(tmp_path):
    bad = tmp_path / "set.json"
    bad.write_text("{not json")
    with pytest.raises(RobotError, match="set.json.*malformed JSON"):
        load_module_set(bad)
