"""Scenes with hundreds of obstacles: they build, leave out only what the robot cannot reach, answer
collision queries as the full scene does, and report their build on stderr (never on stdout)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.model.generate import example_task_path, hidden_base
from drake_bpo.geometry.scene import PROGRESS_OBSTACLES, Scene, bounding_radius
from drake_bpo.model.task import task_from_dict
from tests.conftest import box_task_dict

BASE_BOX = (np.full(3, -1.0), np.full(3, 1.0))  # m: box_task_dict's basePlacement box


def boxes(n: int, seed: int = 0, reach: tuple[float, float] = (2.5, 6.0)) -> list:
    """n boxes (centre, size) [m]: 0.05–0.3 m sides, centres 2.5–6 m from the origin in random
    directions, so that many lie near the edge of what the robot can reach from the base box."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        u = rng.normal(size=3)
        centre = rng.uniform(*reach) * u / np.linalg.norm(u)
        out.append((tuple(centre), tuple(rng.uniform(0.05, 0.3, 3))))
    return out


@pytest.fixture(scope="module")
def scenes() -> tuple[Scene, Scene]:
    """(every obstacle, only those within reach of the base box) for 300 boxes plus a 0.1 m cube 0.17 m
    from the pedestal."""
    task = task_from_dict(box_task_dict([((0.30, 0.0, 0.05), (0.1, 0.1, 0.1))] + boxes(300)))
    return Scene(task, progress=False), Scene(task, base_region=BASE_BOX, progress=False)


def test_a_scene_of_300_boxes_builds_and_answers_a_collision_query(scenes):
    full, culled = scenes
    assert full.obstacles_kept == full.obstacle_shapes == 301
    inspector = full.scene_graph.model_inspector()
    names = [inspector.GetName(g) for g in inspector.GetAllGeometryIds()]
    assert sum(n.startswith("obstacle_") for n in names) == 2 * 301  # collision + visual
    # The cube's near face is 0.17 m from the pedestal (see test_scene): clear in the candle pose,
    # hit when the base moves 0.2 m toward it.
    for scene in scenes:
        assert scene.at(RigidTransform()).min_distance(np.zeros(6), influence=0.5, which="env") == pytest.approx(0.17, abs=1e-6)
        assert scene.at(RigidTransform()).collision_free(np.zeros(6))
        assert not scene.at(RigidTransform([0.2, 0.0, 0.0])).collision_free(np.zeros(6))


def test_the_region_leaves_out_only_boxes_beyond_the_robots_reach(scenes):
    full, culled = scenes
    assert 0 < culled.obstacles_kept < full.obstacles_kept
    assert culled.robot_radius == pytest.approx(full.robot_radius)
    kept = {culled.scene_graph.model_inspector().GetName(g) for g in culled.scene_graph.model_inspector().GetAllGeometryIds()}
    for oi, obstacle in enumerate(full.task.obstacles):
        shape = obstacle.shapes[0]
        p = shape.X_WS.translation()
        gap = np.linalg.norm(p - np.clip(p, *BASE_BOX)) - 0.5 * np.linalg.norm(shape.box)
        # in reach with margin to spare: kept; beyond the bound: left out
        if gap < culled.robot_radius + culled.options.cull_margin - 1e-6:
            assert f"obstacle_{oi}_{obstacle.id}_0_0" in kept


def test_the_culled_scene_gives_the_full_scenes_verdicts_and_distances(scenes):
    full, culled = scenes
    rng = np.random.default_rng(3)
    lim = full.limits
    lo, hi = np.maximum(lim.q_lower, -np.pi), np.minimum(lim.q_upper, np.pi)
    hits = 0
    for k in range(200):
        X_WB = RigidTransform(rng.uniform(*BASE_BOX))
        if k % 2:  # the arm stretched out sideways (J2 near ±90°), where it reaches the farthest boxes
            q = np.array([rng.uniform(-np.pi, np.pi), rng.choice([-1, 1]) * rng.uniform(1.2, 1.9),
                          rng.uniform(-0.3, 0.3), 0.0, 0.0, 0.0])
        else:
            q = rng.uniform(lo, hi)
        d = full.at(X_WB).min_distance(q, influence=0.1, which="env")
        hits += d < 0
        assert culled.at(X_WB).min_distance(q, influence=0.1, which="env") == pytest.approx(d, abs=1e-9)
        assert culled.at(X_WB).collision_free(q) == full.at(X_WB).collision_free(q)
    assert hits > 0  # the sample hits obstacles


def test_a_distance_beyond_the_cull_margin_is_refused_where_boxes_were_left_out(scenes):
    full, culled = scenes
    assert full.at(RigidTransform()).min_distance(np.zeros(6), influence=1.0, which="env") > 0
    with pytest.raises(ValueError, match="cull_margin"):
        culled.at(RigidTransform()).min_distance(np.zeros(6), influence=1.0)


def test_robot_radius_bounds_every_robot_geometry_in_any_configuration(scenes):
    scene = scenes[0]
    plant, inspector = scene.plant, scene.scene_graph.model_inspector()
    rng = np.random.default_rng(5)
    lim = scene.limits
    X_WB = RigidTransform([0.3, -0.2, 0.1])
    farthest = 0.0
    for _ in range(200):
        pc = scene.at(X_WB).set_configuration(rng.uniform(lim.q_lower, lim.q_upper))
        for module in scene.robot.bodies_per_module:
            for body in module:
                X_WBody = plant.EvalBodyPoseInWorld(pc, body)
                for g in plant.GetCollisionGeometriesForBody(body):
                    p = (X_WBody @ inspector.GetPoseInFrame(g)).translation()
                    farthest = max(farthest, np.linalg.norm(p - X_WB.translation()) + bounding_radius(inspector.GetShape(g)))
    assert farthest <= scene.robot_radius
    assert farthest > 0.8 * scene.robot_radius  # a bound, but not a loose one


def test_the_checker_filters_every_neighbouring_module_pair_that_has_geometry(scenes):
    # The checker takes these filters from SceneGraph (Scene._exclude_adjacent_modules): bodies that
    # have collision geometry in neighbouring modules never count as colliding.
    scene = scenes[0]
    matrix = scene.checker.GetFilteredCollisionMatrix()
    pairs = 0
    for group in scene._module_groups():
        with_geometry = [b for b in group if scene.plant.GetCollisionGeometriesForBody(b)]
        for a in with_geometry:
            for b in with_geometry:
                if a.index() != b.index():
                    assert matrix[int(a.index()), int(b.index())] != 0
                    pairs += 1
    assert pairs > 0


def test_a_large_scene_reports_its_build_on_stderr(capsys):
    task = task_from_dict(box_task_dict(boxes(PROGRESS_OBSTACLES, seed=1, reach=(8.0, 20.0))))
    scene = Scene(task, base_region=BASE_BOX)
    scene.checker
    out, err = capsys.readouterr()
    assert out == ""
    assert f"building the scene: {PROGRESS_OBSTACLES} obstacle shapes" in err
    assert "0 obstacle geometries within reach" in err and "collision checker built" in err
    Scene(task_from_dict(box_task_dict(boxes(3))))  # a small scene says nothing
    assert capsys.readouterr() == ("", "")


def test_evaluate_of_a_task_with_250_more_boxes_keeps_stdout_machine_readable(tmp_path):
    src = example_task_path("simple_0")
    task = json.loads(src.read_text())
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps(task))
    rng = np.random.default_rng(2)
    for k in range(250):  # in a 40 m hall, none within 3.5 m (x or y) of the base box's centre
        c = rng.uniform([-20, -20, -1], [20, 20, 2])
        c[0] = c[0] if abs(c[0]) >= 3.5 or abs(c[1]) >= 3.5 else 3.5 + abs(c[0])
        task["obstacles"].append({"ID": f"hall-{k}", "name": None, "collision": [{
            "type": "box", "parameters": {"x": 0.3, "y": 0.2, "z": 0.4},
            "pose": [[1.0, 0, 0, c[0]], [0, 1.0, 0, c[1]], [0, 0, 1.0, c[2]], [0, 0, 0, 1.0]]}]})
    big = tmp_path / "big.json"
    big.write_text(json.dumps(task))
    base = [str(v) for v in hidden_base(src)]
    runs = [subprocess.run([sys.executable, "-m", "drake_bpo.cli", "evaluate", str(p), "--json", "--base", *base],
                           capture_output=True, text=True) for p in (plain, big)]
    assert [r.returncode for r in runs] == [0, 0], runs[1].stderr
    summaries = [json.loads(r.stdout) for r in runs]  # stdout is the JSON and nothing else
    assert summaries[1]["cost_s"] == summaries[0]["cost_s"]
    assert "building the scene: 253 obstacle shapes" in runs[1].stderr
    assert "building the scene" not in runs[0].stderr
