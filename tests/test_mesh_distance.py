"""Tests of drake_bpo.geometry.mesh_distance and its use by the validator and the scene: a robot next to a
non-convex mesh obstacle whose convex pieces stick out beyond the mesh.

The obstacle is built here (nothing is skipped): a thick half pipe (inner radius r_in, wall 0.43 m,
180°) around the upper-arm capsule of the default robot standing upright at q = 0. Its inner faces are
tangent to the circle of radius r_in about the capsule's axis, so the arm's exact clearance to the
triangles is r_in - r_capsule; CoACD's pieces cut chords across the bore and reach closer (checked
below, not assumed). All real: Drake scenes, CoACD, python-fcl, the validator.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.geometry.scene import Scene, SceneOptions
from drake_bpo.model.solution import Solution
from drake_bpo.model.task import load_task
from drake_bpo.pipeline.validate import validate
from tests.conftest import box_task_dict

CLEARANCE = 0.015  # m: the exact clearance the test scene is built with
UPPER_ARM = "robot_3_24::24_body"


def half_pipe(r_in: float, r_out: float, height: float, n: int = 48):
    """A closed, consistently oriented half pipe (angles -90°..90° about its z axis, so the wall is on
    the +x side) whose inner faces are tangent to the circle of radius r_in [m]."""
    import trimesh

    a = np.linspace(-np.pi / 2, np.pi / 2, n + 1)
    r_vertex = r_in / np.cos(0.5 * np.pi / n)
    verts = np.array([[r * np.cos(t), r * np.sin(t), z] for z in (-height / 2, height / 2)
                      for r in (r_vertex, r_out) for t in a])
    m = n + 1
    i0, o0, i1, o1 = 0, m, 2 * m, 3 * m
    faces, outward = [], []
    for i in range(n):
        radial = np.array([np.cos(a[i] + 0.5 * np.pi / n), np.sin(a[i] + 0.5 * np.pi / n), 0.0])
        for quad, nrm in (((i0 + i, i0 + i + 1, i1 + i + 1, i1 + i), -radial), ((o0 + i, o0 + i + 1, o1 + i + 1, o1 + i), radial),
                          ((i0 + i, i0 + i + 1, o0 + i + 1, o0 + i), (0, 0, -1)), ((i1 + i, i1 + i + 1, o1 + i + 1, o1 + i), (0, 0, 1))):
            faces += [quad[:3], (quad[0], quad[2], quad[3])]
            outward += [nrm, nrm]
    for j, sign in ((0, -1.0), (n, 1.0)):
        tangent = sign * np.array([-np.sin(a[j]), np.cos(a[j]), 0.0])
        faces += [(i0 + j, i1 + j, o1 + j), (i0 + j, o1 + j, o0 + j)]
        outward += [tangent, tangent]
    faces, outward = np.array(faces), np.array(outward, float)
    v0, v1, v2 = (verts[faces[:, k]] for k in range(3))
    flip = np.einsum("ij,ij->i", np.cross(v1 - v0, v2 - v0), outward) < 0
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(verts, faces, process=True)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """(folder, task dict without obstacles, the upper arm's pose X_WA at q = 0, the goal's q, r_in)."""
    root = tmp_path_factory.mktemp("pipe")
    (root / "test").mkdir()
    (root / "assets").mkdir()
    free = box_task_dict([((5.0, 5.0, 5.0), (0.1, 0.1, 0.1))])
    free["header"]["ID"] = "test/no_pipe"
    (root / "test/no_pipe.json").write_text(json.dumps(free))
    scene = Scene(load_task(root / "test/no_pipe.json"), fixed_base=RigidTransform())
    q0 = np.zeros(scene.num_joints)
    scene.at(None).set_configuration(q0)
    query = scene.scene_graph.get_query_output_port().Eval(scene.scene_graph.GetMyContextFromRoot(scene.context))
    inspector = scene.scene_graph.model_inspector()
    arm = [g for b in scene.robot.bodies_per_module[3] for g in scene.plant.GetCollisionGeometriesForBody(b)]
    capsule = max(arm, key=lambda g: inspector.GetShape(g).length())
    r_in = inspector.GetShape(capsule).radius() + CLEARANCE
    half_pipe(r_in, 0.5, 0.3).export(root / "assets/pipe.stl")
    X_WT = scene.at(None).tcp_pose(q0)
    free["goals"] = [{**free["goals"][0], "goalPose": {**free["goals"][0]["goalPose"],
                                                     "nominal": X_WT.GetAsMatrix4().tolist()}}]
    return root, free, query.GetPoseInWorld(capsule), q0


def pipe_task(setup, shift: float = 0.0):
    """The task with the pipe around the upper arm, its wall moved ``shift`` [m] towards the arm."""
    root, data, X_WA, _ = setup
    X_WS = RigidTransform(X_WA.rotation(), X_WA.translation() - shift * X_WA.rotation().matrix()[:, 0])
    data = json.loads(json.dumps(data))
    data["header"]["ID"] = name = f"test/pipe_{round(shift * 1e4)}"
    data["obstacles"] = [{"ID": "pipe", "name": None, "collision": [
        {"type": "mesh", "parameters": {"file": "assets/pipe.stl", "scale": [1.0, 1.0, 1.0]},
         "pose": X_WS.GetAsMatrix4().tolist()}]}]
    path = root / f"{name}.json"
    path.write_text(json.dumps(data))
    return load_task(path)


def still_solution(task, q0) -> Solution:
    """The robot at rest at q0 for three samples, reaching the task's goal at t = 0."""
    from drake_bpo.model.robot import robot_spec

    spec = robot_spec()
    conns, base = spec.cobra_connections()
    t = np.arange(3) * task.time_step
    q = np.tile(q0, (3, 1))
    return Solution(task_id=task.id, X_WB=RigidTransform(), module_set=spec.module_set.name,
                    module_order=tuple(spec.order), module_connection=conns, base_connection=base,
                    t=t, q=q, dq=np.zeros_like(q), ddq=np.zeros_like(q),
                    goal2time={task.goals[0].id: 0.0}, cost=float(t[-1]))


def test_exact_clearance_is_the_real_triangles_distance_where_the_pieces_stick_out(setup):
    q0 = setup[3]
    scene = Scene(pipe_task(setup), options=SceneOptions(exact_meshes=False), fixed_base=RigidTransform())
    pieces = scene.at(None).min_distance(q0, influence=0.1)  # the checker: convex pieces
    assert pieces < 0.01, f"the test's premise: the pieces reach within 1 cm of the arm, got {pieces:.4f} m"
    closest = scene.mesh_distance.closest(scene.at(None), q0, influence=0.1)
    assert closest.kind == "mesh" and closest.body == UPPER_ARM and closest.other == "obstacle 'pipe'"
    assert closest.distance == pytest.approx(CLEARANCE, abs=2e-4)
    assert scene.mesh_distance.clearance(scene.at(None), q0, 0.1) == pytest.approx(CLEARANCE, abs=2e-4)
    assert scene.mesh_distance.free(scene.at(None), q0, margin=0.01)
    assert not scene.mesh_distance.free(scene.at(None), q0, margin=0.02)


def test_a_body_wholly_inside_a_closed_mesh_penetrates_it(setup):
    """fcl sees no triangle near a body inside a closed mesh (a triangle soup has no inside): the
    winding number makes it a penetration."""
    import trimesh

    root, data, _, q0 = setup
    scene = Scene(load_task(root / "test/no_pipe.json"), fixed_base=RigidTransform())
    gripper = scene.robot.bodies_per_module[-1]
    label = f"{scene.plant.GetModelInstanceName(gripper[0].model_instance())}::{gripper[0].name()}"
    scene.at(None).set_configuration(q0)
    query = scene.scene_graph.get_query_output_port().Eval(scene.scene_graph.GetMyContextFromRoot(scene.context))
    centres = np.array([query.GetPoseInWorld(g).translation() for b in gripper
                        for g in scene.plant.GetCollisionGeometriesForBody(b)])
    centre = 0.5 * (centres.min(axis=0) + centres.max(axis=0))
    trimesh.creation.box((0.25, 0.25, 0.25)).export(root / "assets/cube.stl")
    data = json.loads(json.dumps(data))
    data["header"]["ID"] = "test/cube"
    data["obstacles"] = [{"ID": "cube", "name": None, "collision": [
        {"type": "mesh", "parameters": {"file": "assets/cube.stl", "scale": [1.0, 1.0, 1.0]},
         "pose": RigidTransform(centre).GetAsMatrix4().tolist()}]}]
    (root / "test/cube.json").write_text(json.dumps(data))
    scene = Scene(load_task(root / "test/cube.json"), fixed_base=RigidTransform())
    inside = [p for p in scene.mesh_distance.pairs(scene.at(None), q0, 0.1) if p.body == label]
    assert inside and all(p.kind == "mesh" and p.distance < 0 for p in inside), inside
    assert not scene.mesh_distance.free(scene.at(None), q0)


def test_validator_with_margin_accepts_a_clearance_the_pieces_reject(setup):
    task = pipe_task(setup)
    solution = still_solution(task, setup[3])
    assert validate(task, solution).valid  # the pieces alone put the arm inside the pipe's wall
    report = validate(task, solution, margin=0.01)
    assert report.valid, report.text()
    report = validate(task, solution, margin=0.02)  # the margin is honoured on the exact distance
    assert not report.valid and any(UPPER_ARM in r for r in report.reasons), report.text()


def test_validator_rejects_the_mesh_moved_into_the_robot_naming_body_and_time(setup):
    task = pipe_task(setup, shift=CLEARANCE + 0.005)  # the wall 5 mm inside the arm
    report = validate(task, still_solution(task, setup[3]), margin=0.01)
    assert not report.valid
    hits = [r for r in report.reasons if r.startswith("collision:")]
    assert hits and UPPER_ARM in hits[0] and "obstacle 'pipe'" in hits[0] and "penetrates" in hits[0], hits
    assert "t = 0.000 s" in hits[0], hits


def test_scene_option_decides_rejected_configurations_and_edges_on_the_triangles(setup):
    q0 = setup[3]
    task = pipe_task(setup)
    checker_only = Scene(task, options=SceneOptions(exact_meshes=False), fixed_base=RigidTransform())
    exact = Scene(task, options=SceneOptions(exact_meshes=True), fixed_base=RigidTransform())
    assert not checker_only.at(None).collision_free(q0)
    assert exact.at(None).collision_free(q0)
    assert exact.at(None).min_distance(q0, 0.1) == pytest.approx(CLEARANCE, abs=2e-4)
    # J1 turns the arm (0.16 m off the J1 axis) about the pipe's axis' neighbour: one way towards the
    # wall. Find the direction in which the exact clearance drops, then an edge into the wall.
    q_plus, q_minus = q0.copy(), q0.copy()
    q_plus[0], q_minus[0] = 0.03, -0.03
    towards = q_plus if (exact.mesh_distance.clearance(exact.at(None), q_plus, 0.1)
                         < exact.mesh_distance.clearance(exact.at(None), q_minus, 0.1)) else q_minus
    near = q0 + 0.5 * (towards - q0)  # ~2.4 mm towards the wall: still clear
    into = q0 + 6.0 * (towards - q0)  # ~29 mm: through the wall
    assert 0.0 < exact.mesh_distance.clearance(exact.at(None), near, 0.1) < CLEARANCE
    assert exact.mesh_distance.clearance(exact.at(None), into, 0.1) < 0.0
    assert not checker_only.at(None).edge_free(q0, near)
    assert exact.at(None).edge_free(q0, near) and exact.at(None).edge_free(q0, near, coarse=True)
    assert not exact.at(None).edge_free(q0, into) and not exact.at(None).collision_free(into)
    s, hit = exact.mesh_distance.edge_too_close(exact.at(None), q0, into, step=0.01)
    assert 0.0 < s < 1.0 and hit.body == UPPER_ARM and hit.distance < 0.0
