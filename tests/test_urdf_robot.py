"""Your own arm (drake_bpo.model.urdf_robot): real arm descriptions from PyPI's example-robot-data (UR10 and
Kinova's 6-axis Jaco 2, whose collision meshes are Collada files Drake cannot read), small URDF files
written here for the errors, and the project's own exported modular robot reloaded through --robot
against the built-in assembly."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.geometry import Mesh
from pydrake.math import RigidTransform

from drake_bpo.errors import RobotError, UnsupportedError
from drake_bpo.model.generate import example_task_path
from drake_bpo.pipeline.ik import wrist_kind
from drake_bpo.model.robot import Robot, export_urdf, robot_spec
from drake_bpo.geometry.scene import Scene
from drake_bpo.model.solution import load_solution, write_solution
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.study.runner import RunSpec
from drake_bpo.model.task import load_task
from drake_bpo.model.urdf_robot import ASSUMED_RAMP_S, example_robots, load_robot
from drake_bpo.pipeline.validate import validate
from tests.conftest import box_task_dict, first_pose, ik_feasible
from tests.test_ik import assert_no_posture_missed


ROBOTS = example_robots()
needs_robots = pytest.mark.skipif(ROBOTS is None, reason="example-robot-data is not installed (the optional "
                                                         "test dependency: pip install -e '.[robots]')")
KINOVA_TCP = "j2s6s200_end_effector"


@pytest.fixture(scope="module")
def ur10_file() -> Path:
    return ROBOTS / "ur_description/urdf/ur10_robot.urdf"


@pytest.fixture(scope="module")
def ur10(ur10_file):
    return load_robot(ur10_file)


@pytest.fixture(scope="module")
def kinova():
    return load_robot(ROBOTS / "kinova_description/robots/kinova.urdf", tcp=KINOVA_TCP)


def chain_urdf(n: int, kind: str = "revolute", world: bool = False, mesh: str | None = None) -> str:
    """A serial arm of ``n`` joints of ``kind`` about alternating axes, 0.2 m boxes as links."""
    links = [f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
             f'ixz="0" iyz="0"/></inertial><collision><geometry><box size="0.05 0.05 0.2"/></geometry></collision>'
             f'</link>' for i in range(n + 1)]
    if mesh:
        links[0] = links[0].replace('<box size="0.05 0.05 0.2"/>', f'<mesh filename="{mesh}"/>')
    joints = [f'<joint name="j{i + 1}" type="{kind}"><parent link="l{i}"/><child link="l{i + 1}"/>'
              f'<origin xyz="0 0 0.2"/><axis xyz="{"0 0 1" if i % 2 == 0 else "0 1 0"}"/>'
              f'<limit lower="-3" upper="3" velocity="2" effort="10"/></joint>' for i in range(n)]
    extra = '<link name="world"/><joint name="fix" type="fixed"><parent link="world"/><child link="l0"/></joint>' \
        if world else ""
    return f'<?xml version="1.0"?><robot name="chain">{extra}{"".join(links)}{"".join(joints)}</robot>'


# ---- loading ----------------------------------------------------------------------------------------
@needs_robots
def test_ur10_loads_with_its_tool_frame_limits_and_stated_assumptions(ur10):
    assert ur10.tcp == "tool0" and ur10.root == "base_link"
    assert [j.name for j in ur10.joints] == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                                             "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    robot = Robot(ur10)
    lim = robot.limits
    np.testing.assert_allclose(lim.v_max, [2.16, 2.16, 3.15, 3.2, 3.2, 3.2])
    np.testing.assert_allclose(lim.tau_max, [330, 330, 150, 54, 54, 54])
    # the URDF has no acceleration limits: assumed, and said
    np.testing.assert_allclose(lim.a_max, lim.v_max / ASSUMED_RAMP_S)
    assert len(ur10.assumptions) == 1 and "no acceleration limit for 6 joint(s)" in ur10.assumptions[0]
    # the published UR10 kinematics (a2 + a3 = 1.1843 m, d4 + d6 = 0.2561 m, d1 - d5 = 0.0116 m at q = 0; tool0 0.0922
    # beyond the wrist); the last two axes meet, so reach has a wrist point
    assert robot.tcp_pose(np.zeros(6)).translation() == pytest.approx([1.1843, 0.2561, 0.0116], abs=1e-3)
    assert robot.reach.center == pytest.approx([0, 0, 0.1273], abs=1e-4)
    assert robot.reach.p_TW is not None and robot.reach.p_TW == pytest.approx([0, 0, -0.0922], abs=1e-4)
    assert robot.reach.tcp_from_center == pytest.approx(1.3, abs=0.06)
    assert ur10.parts[0] == ("base_link", "base") and ur10.parts[-1] == ("wrist_3_link", "ee_link", "tool0")


@needs_robots
def test_a_limits_file_gives_what_the_urdf_lacks(ur10_file, tmp_path):
    limits = tmp_path / "ur10.limits.yaml"
    limits.write_text(yaml.safe_dump({"joints": [{"name": "shoulder_pan_joint", "acceleration": 1.5},
                                                 {"name": "elbow_joint", "effort": 100.0, "velocity": 2.0}]}))
    robot = load_robot(ur10_file, limits=limits)
    by_name = {j.name: j for j in robot.joints}
    assert by_name["shoulder_pan_joint"].acceleration == 1.5
    assert (by_name["elbow_joint"].velocity, by_name["elbow_joint"].effort) == (2.0, 100.0)
    assert by_name["elbow_joint"].acceleration == 2.0 / ASSUMED_RAMP_S  # assumed from the given velocity
    assert "no acceleration limit for 5 joint(s)" in robot.assumptions[0]
    lim = Robot(robot).limits
    assert (lim.a_max[0], lim.v_max[2], lim.tau_max[2]) == (1.5, 2.0, 100.0)
    limits.write_text(yaml.safe_dump({"joints": [{"name": "elbow", "acceleration": 1.0}]}))
    with pytest.raises(RobotError, match=r"ur10.limits.yaml: joints\[0\].name: no joint 'elbow'"):
        load_robot(ur10_file, limits=limits)
    limits.write_text(yaml.safe_dump({"joints": [{"name": "elbow_joint", "acceleration": -1.0}]}))
    with pytest.raises(RobotError, match=r"joints\[0\].acceleration: expected a positive number"):
        load_robot(ur10_file, limits=limits)


@needs_robots
def test_collada_collision_meshes_are_converted_once_and_cached(tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKE_BPO_CACHE", str(tmp_path / "cache"))
    path = ROBOTS / "kinova_description/robots/kinova.urdf"
    robot = load_robot(path, tcp=KINOVA_TCP)
    converted = sorted((tmp_path / "cache" / "robot_meshes").glob("*.obj"))
    assert converted and all(f.stat().st_size > 0 for f in converted)
    stamps = {f: f.stat().st_mtime_ns for f in converted}
    assert load_robot(path, tcp=KINOVA_TCP).text == robot.text  # read from the cache, not converted again
    assert {f: f.stat().st_mtime_ns for f in converted} == stamps
    scene = Scene(load_task(example_task_path()), robot)
    inspector = scene.scene_graph.model_inspector()
    body = scene.plant.GetBodyByName("j2s6s200_link_2", scene.robot.instances[0])
    (gid,) = scene.plant.GetCollisionGeometriesForBody(body)
    shape = inspector.GetShape(gid)
    assert isinstance(shape, Mesh) and Path(shape.source().path()) in converted
    # Drake checks it as its convex hull: the extent of the Collada file's triangles (the Jaco's upper
    # arm: 0.41 m between its joints, plus their housings)
    import trimesh

    hull = shape.GetConvexHull()
    extent = np.ptp([hull.vertex(i) for i in range(hull.num_vertices())], axis=0)
    with warnings.catch_warnings():  # pycollada's NumPy deprecation warnings
        warnings.simplefilter("ignore", DeprecationWarning)
        source = trimesh.load(ROBOTS / "kinova_description/meshes/arm.dae", force="mesh")
    np.testing.assert_allclose(extent, source.extents, atol=1e-6)
    assert 0.41 < extent.max() < 0.5


@needs_robots
def test_kinova_is_a_six_axis_arm_with_a_spherical_wrist(kinova):
    robot = Robot(kinova)
    assert robot.num_joints == 6 and kinova.tcp == KINOVA_TCP
    assert robot.reach.p_TW is not None  # J5 and J6 meet
    lim = robot.limits
    assert lim.q_lower[1] == pytest.approx(0.8203, abs=1e-4) and lim.q_upper[1] == pytest.approx(5.4629, abs=1e-4)
    scene = Scene(load_task(example_task_path()), kinova)
    assert wrist_kind(scene) == "spherical"


@needs_robots
@pytest.mark.parametrize("file", ["xarm_description/urdf/xarm7.urdf", "panda_description/urdf/panda.urdf"])
def test_real_seven_axis_arms_are_clear_errors(file):
    with pytest.raises(UnsupportedError, match=rf"{file}: a 7-axis arm \(joints .*\): redundant"):
        load_robot(ROBOTS / file)


def test_a_seven_axis_arm_is_a_clear_error(tmp_path):
    path = tmp_path / "arm7.urdf"
    path.write_text(chain_urdf(7))
    with pytest.raises(UnsupportedError, match=rf"{path}: a 7-axis arm \(joints j1, .*, j7\): redundant"):
        load_robot(path)
    path.write_text(chain_urdf(5))
    with pytest.raises(UnsupportedError, match=r"5 actuated joints .* 6-axis arms only"):
        load_robot(path)


def test_bad_robot_files_name_the_file_and_the_field(tmp_path):
    path = tmp_path / "arm.urdf"
    path.write_text(chain_urdf(6, kind="prismatic"))
    with pytest.raises(RobotError, match=r"arm.urdf: joint\[j1\]: a prismatic joint"):
        load_robot(path)
    path.write_text(chain_urdf(6, world=True))  # a world link is left out: the solver places the base
    robot = load_robot(path)
    assert robot.root == "l0" and robot.tcp == "l6"
    with pytest.raises(RobotError, match=r"arm.urdf: --tcp: no frame 'flange' in the file"):
        load_robot(path, tcp="flange")
    with pytest.raises(RobotError, match=r"--tcp: frame 'l3' is not moved by the last joint j6"):
        load_robot(path, tcp="l3")
    path.write_text(chain_urdf(6, mesh="package://no_such_package/base.stl"))
    with pytest.raises(RobotError, match=r"link\[l0\].collision.geometry.mesh.filename: cannot resolve .* "
                                         r"--package-path"):
        load_robot(path)
    path.write_text(chain_urdf(6).replace('velocity="2"', 'velocity="0"'))
    with pytest.raises(RobotError, match=r"joint\[j1\].limit.velocity: no velocity limit"):
        load_robot(path)
    path.write_text("<robot")
    with pytest.raises(RobotError, match="arm.urdf: malformed XML"):
        load_robot(path)
    with pytest.raises(RobotError, match="cannot read the robot file"):
        load_robot(tmp_path / "missing.urdf")


def test_a_package_path_resolves_meshes_and_stl_is_converted(tmp_path, monkeypatch):
    import trimesh

    monkeypatch.setenv("DRAKE_BPO_CACHE", str(tmp_path / "cache"))
    pkg = tmp_path / "pkgs" / "my_arm"
    (pkg / "meshes").mkdir(parents=True)
    trimesh.creation.box((0.1, 0.2, 0.3)).export(pkg / "meshes" / "base.stl")
    (pkg / "package.xml").write_text('<?xml version="1.0"?><package format="3"><name>my_arm</name></package>')
    path = tmp_path / "arm.urdf"  # outside the package: found through --package-path only
    path.write_text(chain_urdf(6, mesh="package://my_arm/meshes/base.stl"))
    for entry in (tmp_path / "pkgs", f"my_arm={pkg}"):
        robot = load_robot(path, package_paths=[entry])
        assert (tmp_path / "cache" / "robot_meshes").is_dir() and ".stl" not in robot.text
        scene = Scene(load_task(example_task_path()), robot)
        (gid,) = scene.plant.GetCollisionGeometriesForBody(scene.plant.GetBodyByName("l0", scene.robot.instances[0]))
        hull = scene.scene_graph.model_inspector().GetShape(gid).GetConvexHull()
        assert np.ptp([hull.vertex(i) for i in range(hull.num_vertices())], axis=0) == pytest.approx([0.1, 0.2, 0.3])


# ---- the solver and the validator -------------------------------------------------------------------
@pytest.fixture(scope="module")
def ur10_solved(ur10):
    """A UR10 solver on the example task and a successful base pose with its solution."""
    solver = TaskSolver(load_task(example_task_path()), ur10)
    X_WB, result = first_pose(solver, np.random.default_rng(4), lambda r: r.success)
    return solver, X_WB, result.to_solution(solver)


@needs_robots
def test_ur10_solves_and_its_solution_names_the_robot_file(ur10_solved, ur10, ur10_file, tmp_path):
    solver, X_WB, solution = ur10_solved
    assert solution.robot == {"urdf": "ur10_robot.urdf", "sha256": ur10.sha256, "tcp": "tool0", "limits": None,
                              "limitsSha256": None}
    write_solution(solution, tmp_path / "sol.json")
    back = load_solution(tmp_path / "sol.json")
    assert back.robot == solution.robot and back.module_order == ("ur10_robot.urdf",)
    task = solver.task
    assert validate(task, back, robot=ur10).valid
    report = validate(task, back)  # the modular robot
    assert not report.valid and "give that file with --robot" in report.reasons[0]
    other = load_robot(ROBOTS / "ur_description/urdf/ur10_joint_limited_robot.urdf")
    report = validate(task, back, robot=other)
    assert not report.valid and "its URDF file is ur10_robot.urdf" in report.reasons[0]
    report = validate(task, back, robot=load_robot(ur10_file, tcp="ee_link"))
    assert not report.valid and "TCP frame" in report.reasons[0]
    limits = tmp_path / "l.yaml"
    limits.write_text(yaml.safe_dump({"joints": [{"name": "elbow_joint", "acceleration": 3.15}]}))
    report = validate(task, back, robot=load_robot(ur10_file, limits=limits))  # the same values, but said
    assert not report.valid and "limits file" in report.reasons[0]
    modular = TaskSolver(task)
    X_m, r_m = first_pose(modular, np.random.default_rng(2), lambda r: r.success)
    report = validate(task, r_m.to_solution(modular), robot=ur10)
    assert not report.valid and "is for the modular robot" in report.reasons[0]


@needs_robots
def test_ur10_ik_misses_no_posture(ur10_solved):
    solver, X_WB, _ = ur10_solved
    assert wrist_kind(solver.scene) == "parallel"  # UR: J2, J3 and J4 parallel
    assert solver.ik.closed_form is not None and solver.ik.closed_form.family == "6R-THREE_INNER_PARALLEL"
    assert_no_posture_missed(solver, X_WB)


@needs_robots
def test_kinova_ik_misses_no_posture(kinova, tmp_path):
    """The Jaco's zero configuration is folded (forearm back along the upper arm, β0 = π), its upper
    arm and forearm differ (the elbow flip from the link lengths) and three of its joints range over
    less than a turn that leaves out 0 (flip starts moved into it by 2π)."""
    down = [[1.0, 0.0, 0.0, 0.45], [0.0, -1.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.3], [0.0, 0.0, 0.0, 1.0]]
    side = [[0.0, 0.0, 1.0, 0.2], [0.0, 1.0, 0.0, -0.4], [-1.0, 0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0]]
    task_file = tmp_path / "near.json"
    task_file.write_text(json.dumps(box_task_dict([((0.0, 0.6, 0.2), (0.1, 0.1, 0.1))], [down, side], base_box=0.05)))
    solver = TaskSolver(load_task(task_file), kinova)
    assert solver.ik.closed_form is not None  # a spherical wrist: closed form
    X_WB, _ = first_pose(solver, np.random.default_rng(5), ik_feasible, what="IK-feasible")
    assert_no_posture_missed(solver, X_WB)


def test_the_exported_modular_robot_through_robot_costs_what_the_built_in_one_does(tmp_path):
    """Reloaded from its plain-URDF export (capsules split), the same cost, stage and IK postures."""
    path = tmp_path / "robot.urdf"
    export_urdf(robot_spec(), path)
    reloaded = load_robot(path)
    assert reloaded.tcp == "tcp" and reloaded.assumptions == ()  # every limit is in the file
    task = load_task(example_task_path())
    built_in, urdf = TaskSolver(task), TaskSolver(task, reloaded)
    rng = np.random.default_rng(11)
    lo, hi = task.base.position_bounds()
    seen = set()
    for X_WB in [RigidTransform(rng.uniform(lo, hi)) for _ in range(40)]:
        a, b = built_in.evaluate(X_WB), urdf.evaluate(X_WB)
        assert (a.stage, a.success) == (b.stage, b.success)
        assert abs(a.cost - b.cost) <= 1e-9
        for qa, qb in zip(a.ik_solutions, b.ik_solutions):
            assert len(qa) == len(qb)
            for x, y in zip(qa, qb):
                np.testing.assert_allclose(x, y, atol=1e-3)  # SNOPT stops anywhere in the goal's tolerance
        seen.add(a.stage)
        if a.success and len(seen) >= 3:
            break
    assert "done" in seen and len(seen) >= 3, seen


# ---- the commands ------------------------------------------------------------------------------------
def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *args], capture_output=True, text=True,
                          cwd=Path(__file__).resolve().parents[1], timeout=600)


@needs_robots
def test_evaluate_and_validate_take_the_robot(ur10_solved, ur10_file, tmp_path):
    _, X_WB, _ = ur10_solved
    task = str(example_task_path())
    base = [f"{v:.17g}" for v in X_WB.translation()]
    out = tmp_path / "sol.json"
    r = _cli("evaluate", task, "--base", *base, "--robot", str(ur10_file), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "success: cycle time" in r.stdout and "assumed the velocity limit reached in 1 s" in r.stderr
    r = _cli("validate", task, str(out), "--robot", str(ur10_file))
    assert r.returncode == 0 and r.stdout.startswith("valid"), r.stdout + r.stderr
    r = _cli("validate", task, str(out))
    assert r.returncode == 1 and "give that file with --robot" in r.stdout
    r = _cli("evaluate", task, "--base", *base, "--robot", str(tmp_path / "nope.urdf"))
    assert r.returncode == 1 and r.stderr.strip().splitlines()[-1].startswith("drake-bpo evaluate: error: ")
    assert "Traceback" not in r.stderr and "nope.urdf: cannot read the robot file" in r.stderr
    r = _cli("evaluate", task, "--base", *base, "--tcp", "tool0")
    assert r.returncode == 2 and "need --robot" in r.stderr


def test_a_run_without_a_robot_keeps_its_id(tmp_path):
    task = example_task_path()
    plain = RunSpec(task, "random", "xyz", 1, 5.0, 20.0)
    assert plain.run_id == "simple-1__random__xyz__s1__7fb8e98c"  # as drake_bpo named it before RunSpec.robot
    path = tmp_path / "arm.urdf"
    path.write_text(chain_urdf(6))
    with_robot = replace(plain, robot={"path": str(path)})
    first = with_robot.run_id
    assert first != plain.run_id and with_robot.load_robot().tcp == "l6"
    path.write_text(chain_urdf(6).replace('effort="10"', 'effort="11"'))
    assert with_robot.run_id != first  # the file's content counts, not only its name
