"""Tests of drake_bpo.geometry.meshes: convex decomposition of the CoBRA machine meshes and its disk cache.

The two Liu2020 machines are decomposed once per session into a temporary cache (about half a minute
each); everything else uses that cache or a tiny synthetic mesh.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from drake_bpo.geometry import meshes
from drake_bpo.errors import InputError
from tests.conftest import BPO24, NO_BPO24, bpo24_available

TASKS = BPO24 / "tasks"
LIU = TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot"
MACHINES = {"DMU_125P": LIU / "Schunk_DMU_125P_0.json", "QUASER_MV205": LIU / "Schunk_QUASER_MV205_v3_0.json"}

#: Every goal position must be at least this far [m] from every convex piece (a lower bound on the
#: true distance is tested, so the true distance is larger). The scanned meshes' own surfaces are
#: 0.20-0.70 m from the goals.
GOAL_CLEARANCE = 0.10


@dataclass
class Machine:
    name: str
    task_file: Path
    mesh_file: Path
    scale: tuple[float, float, float]
    X_WM: np.ndarray  # the obstacle's pose: mesh frame M in world W
    goals_W: np.ndarray  # (n, 3) goal positions in world
    vertices_M: np.ndarray  # the whole mesh's vertices, scaled, in M
    decomposition: meshes.Decomposition  # the first (uncached) call

    @property
    def goals_M(self) -> np.ndarray:
        X_MW = np.linalg.inv(self.X_WM)
        return self.goals_W @ X_MW[:3, :3].T + X_MW[:3, 3]


def _hull_planes(points: np.ndarray) -> np.ndarray:
    """(k, 4) outward unit half-spaces n.x + d <= 0 of the convex hull of the points."""
    from scipy.spatial import ConvexHull

    return ConvexHull(points).equations


def _plane_distance(planes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """max over the hull's planes of n.x + d: < 0 inside; > 0 outside, and then a lower bound on the
    Euclidean distance to the hull."""
    return (planes[:, :3] @ np.atleast_2d(points).T + planes[:, 3:4]).max(axis=0)


@pytest.fixture(scope="session")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("mesh_cache")


@pytest.fixture(scope="session")
def machines(cache) -> dict[str, Machine]:
    if not bpo24_available():
        pytest.skip(f"{NO_BPO24} (its Liu2020 machine meshes)")
    import trimesh

    out = {}
    for name, task_file in MACHINES.items():
        task = json.loads(task_file.read_text())
        (col,) = task["obstacles"][0]["collision"]
        assert col["type"] == "mesh"
        mesh_file = TASKS / col["parameters"]["file"]
        scale = tuple(col["parameters"]["scale"])
        goals = np.array([np.array(g["goalPose"]["nominal"])[:3, 3] for g in task["goals"]])
        mesh = trimesh.load(mesh_file, force="mesh")
        dec = meshes.decompose(mesh_file, scale, cache_dir=cache, source=task_file,
                               field="obstacles[0].collision[0]")
        out[name] = Machine(name, task_file, mesh_file, scale, np.array(col["pose"], float), goals,
                            np.asarray(mesh.vertices) * np.asarray(scale), dec)
    return out


@pytest.fixture(params=sorted(MACHINES))
def machine(request, machines) -> Machine:
    return machines[request.param]


# --- the decomposition -------------------------------------------------------------------------------


def test_pieces_load_as_drake_convex(machine):
    from pydrake.geometry import Convex

    dec = machine.decomposition
    assert not dec.cached
    assert 2 <= len(dec.paths) <= meshes.DEFAULT_MAX_PIECES
    assert all(p.suffix == ".obj" and p.parent == dec.entry for p in dec.paths)
    lo, hi = machine.vertices_M.min(axis=0), machine.vertices_M.max(axis=0)
    all_v = []
    for p in dec.paths:
        hull = Convex(str(p)).GetConvexHull()  # Drake parses the file and builds its hull
        assert hull.num_vertices() >= 4
        v = meshes.load_piece(p).vertices
        all_v.append(v)
    all_v = np.vstack(all_v)
    # scaled (metres) and in the mesh frame: the pieces span the mesh's box (to a few cm, CoACD's
    # remeshing of a non-manifold scan moves the surface a little)
    np.testing.assert_allclose(all_v.min(axis=0), lo, atol=0.05)
    np.testing.assert_allclose(all_v.max(axis=0), hi, atol=0.05)


def test_pieces_cover_the_mesh_surface(machine):
    """Fidelity the other way: the pieces do not drop parts of the machine."""
    import trimesh

    mesh = trimesh.load(machine.mesh_file, force="mesh")
    mesh.apply_scale(machine.scale)
    samples, _ = trimesh.sample.sample_surface(mesh, 3000, seed=1)
    d = np.min([_plane_distance(_hull_planes(meshes.load_piece(p).vertices), samples)
                for p in machine.decomposition.paths], axis=0)
    assert np.mean(d <= 0.02) > 0.99  # surface points within 2 cm of (or inside) a piece
    assert d.max() < 0.10


def test_opening_is_free(machine):
    """The goals lie in the machine's cavity: inside its convex hull, outside every convex piece."""
    goals = machine.goals_M
    inside_hull = _plane_distance(_hull_planes(machine.vertices_M), goals) < 0
    # the test is meaningful: a single convex hull of the machine would swallow these goals
    # (DMU: goals 1 and 3; QUASER: goals 0, 1 and 3; the others are in front of the machine)
    assert inside_hull.sum() >= 2, inside_hull
    clearance = np.min([_plane_distance(_hull_planes(meshes.load_piece(p).vertices), goals)
                        for p in machine.decomposition.paths], axis=0)
    assert np.all(clearance >= GOAL_CLEARANCE), dict(enumerate(np.round(clearance, 3)))


def _fibonacci_directions(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    polar, azimuth = np.arccos(1 - 2 * i / n), np.pi * (1 + 5**0.5) * i
    return np.c_[np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)]


def _ray_hits(planes: np.ndarray, origin: np.ndarray, dirs: np.ndarray, t_max: np.ndarray) -> np.ndarray:
    """Whether each ray origin + t dir, 0 <= t <= t_max, meets the polytope {x: n.x + d <= 0} (exact,
    by clipping the ray against each half-space)."""
    a = planes[:, :3] @ origin + planes[:, 3]  # (k,) value at t = 0
    b = dirs @ planes[:, :3].T  # (n, k) rate along each ray
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -a[None, :] / b
    t_in = np.where(b < 0, t, -np.inf).max(axis=1, initial=0.0)
    t_out = np.where(b > 0, t, np.inf).min(axis=1, initial=np.inf)
    parallel_outside = ((np.abs(b) < 1e-15) & (a[None, :] > 0)).any(axis=1)
    return (t_in <= np.minimum(t_out, t_max)) & ~parallel_outside


def test_the_way_in_is_open(machine):
    """From each goal in the cavity, a 5 cm thick straight tube leaves the machine's convex hull
    without touching a piece in a wide cone of directions (the open door). On the scanned mesh itself
    45-60 % of all directions are free (for thin rays); the pieces keep nearly all of that."""
    hull = _hull_planes(machine.vertices_M)
    radius = 0.05
    pieces = [_hull_planes(meshes.load_piece(p).vertices) - [0, 0, 0, radius]  # grown by the radius
              for p in machine.decomposition.paths]
    dirs = _fibonacci_directions(400)
    n_cavity = 0
    for k, g in enumerate(machine.goals_M):
        if _plane_distance(hull, g)[0] >= 0:
            continue  # in front of the machine
        n_cavity += 1
        b = dirs @ hull[:, :3].T
        with np.errstate(divide="ignore"):
            t_exit = np.where(b > 0, -(hull[:, :3] @ g + hull[:, 3]) / b, np.inf).min(axis=1)
        blocked = np.zeros(len(dirs), bool)
        for planes in pieces:
            blocked |= _ray_hits(planes, g, dirs, t_exit)
        assert np.mean(~blocked) >= 0.25, (k, np.mean(~blocked))
    assert n_cavity >= 2


def test_drake_sees_the_opening_free(machine):
    """End to end in Drake: the pieces welded at the obstacle's pose; a 5 cm sphere at each goal is
    collision-free, and one at a point inside the machine's material does collide."""
    from pydrake.geometry import Convex, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
    from pydrake.multibody.tree import SpatialInertia, UnitInertia
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    X_WM = RigidTransform(machine.X_WM)
    friction = CoulombFriction(0.5, 0.5)
    for i, p in enumerate(machine.decomposition.paths):
        plant.RegisterCollisionGeometry(plant.world_body(), X_WM, Convex(str(p)), f"piece{i}", friction)
    probe = plant.AddRigidBody("probe", SpatialInertia(1.0, np.zeros(3), UnitInertia(1e-3, 1e-3, 1e-3)))
    plant.RegisterCollisionGeometry(probe, RigidTransform(), Sphere(0.05), "probe", friction)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    sg_context = scene_graph.GetMyContextFromRoot(context)

    def min_distance(p_W: np.ndarray) -> float:
        plant.SetFreeBodyPose(plant_context, probe, RigidTransform(p_W))
        query = scene_graph.get_query_output_port().Eval(sg_context)
        return min(r.distance for r in query.ComputeSignedDistancePairwiseClosestPoints(10.0))

    for k, g in enumerate(machine.goals_W):
        assert min_distance(g) > 0.0, f"goal {k} collides"
    # the centroid of the biggest piece is inside the machine: the probe must collide there
    piece = max((meshes.load_piece(p) for p in machine.decomposition.paths),
                key=lambda pc: np.ptp(pc.vertices, axis=0).prod())
    c_M = piece.vertices.mean(axis=0)
    assert min_distance(machine.X_WM[:3, :3] @ c_M + machine.X_WM[:3, 3]) < 0.0


# --- the cache ---------------------------------------------------------------------------------------


def test_second_call_reads_the_cache(machine, machines, cache):
    first = machine.decomposition
    index = first.entry / "index.json"
    mtime = index.stat().st_mtime_ns
    second = meshes.decompose(machine.mesh_file, machine.scale, cache_dir=cache)
    assert second.cached
    assert second.paths == first.paths
    assert second.key == first.key
    assert index.stat().st_mtime_ns == mtime  # nothing was rewritten
    assert meshes.convex_pieces(machine.mesh_file, machine.scale, cache_dir=cache) == first.paths
    info = meshes.decomposition_info(machine.mesh_file, machine.scale, cache_dir=cache)
    assert info["cached"] and info["n_pieces"] == len(first.paths) and info["seconds"] == first.seconds
    assert info["n_triangles"] > 1000
    # one entry per machine, no temporary directories left behind
    assert sorted(p.name for p in cache.iterdir()) == sorted(m.decomposition.key for m in machines.values())


def test_cache_key_is_content_not_path(machine, cache, tmp_path):
    copy = tmp_path / "renamed_machine.stl"
    copy.write_bytes(machine.mesh_file.read_bytes())
    again = meshes.decompose(copy, machine.scale, cache_dir=cache)
    assert again.cached and again.paths == machine.decomposition.paths  # same content, same entry

    key = meshes.cache_key(machine.mesh_file, machine.scale)
    assert key == machine.decomposition.key
    assert meshes.cache_key(copy, machine.scale) == key
    assert meshes.cache_key(machine.mesh_file, (0.002, 0.001, 0.001)) != key
    assert meshes.cache_key(machine.mesh_file, machine.scale, threshold=0.2) != key
    assert meshes.cache_key(machine.mesh_file, machine.scale, max_pieces=8) != key
    data = bytearray(machine.mesh_file.read_bytes())
    data[200] ^= 0x01  # one bit of one vertex coordinate
    copy.write_bytes(bytes(data))
    assert meshes.cache_key(copy, machine.scale) != key


def _ring(path: Path, width: float = 1.0) -> Path:
    """A closed square ring (a 3 x 3 x 1 slab, x scaled by ``width``, with a 1 x 1 hole through it in z):
    non-convex, 2-manifold, decomposes in about a second."""
    import trimesh

    outer = np.array([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5]]) * [width, 1.0]
    inner = outer / 3.0
    # vertices: bottom outer 0-3, bottom inner 4-7, top outer 8-11, top inner 12-15
    v = np.array([[*p, z] for z in (-0.5, 0.5) for p in np.vstack([outer, inner])])
    f = []
    for a in range(4):
        b = (a + 1) % 4
        f += [[8 + a, 8 + b, 12 + b], [8 + a, 12 + b, 12 + a]]  # top
        f += [[a, 4 + b, b], [a, 4 + a, 4 + b]]  # bottom
        f += [[a, b, 8 + b], [a, 8 + b, 8 + a]]  # outer wall
        f += [[4 + a, 12 + b, 4 + b], [4 + a, 12 + a, 12 + b]]  # wall of the hole
    mesh = trimesh.Trimesh(v, np.array(f), process=False)
    assert mesh.is_watertight and mesh.volume > 0
    mesh.export(path)
    return path


def test_small_mesh_miss_hit_and_scale(tmp_path):
    mesh = _ring(tmp_path / "ring.stl")
    cache = tmp_path / "cache"
    a = meshes.decompose(mesh, cache_dir=cache)
    assert not a.cached and len(a.paths) >= 2
    b = meshes.decompose(mesh, cache_dir=cache)
    assert b.cached and b.paths == a.paths
    # the hole in the middle stays free; a single hull would fill it
    assert _plane_distance(_hull_planes(np.vstack([meshes.load_piece(p).vertices for p in a.paths])),
                           np.zeros(3))[0] < 0
    for p in a.paths:
        assert _plane_distance(_hull_planes(meshes.load_piece(p).vertices), np.zeros(3))[0] > 0.2

    s = meshes.decompose(mesh, (2.0, 1.0, 0.5), cache_dir=cache)
    assert not s.cached and s.key != a.key and s.entry != a.entry
    v = np.vstack([meshes.load_piece(p).vertices for p in s.paths])
    np.testing.assert_allclose(np.ptp(v, axis=0), [6.0, 3.0, 0.5], atol=0.05)

    _ring(mesh, width=1.2)  # new content at the same path
    c = meshes.decompose(mesh, cache_dir=cache)
    assert not c.cached and c.key != a.key
    assert a.entry.is_dir()  # the old entry is still there (keyed by content)
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]


def test_broken_entry_is_rebuilt(tmp_path):
    mesh = _ring(tmp_path / "ring.stl")
    cache = tmp_path / "cache"
    a = meshes.decompose(mesh, cache_dir=cache)
    a.paths[-1].unlink()
    b = meshes.decompose(mesh, cache_dir=cache)
    assert not b.cached and b.paths == a.paths and all(p.is_file() for p in b.paths)
    (b.entry / "index.json").write_text("{not json")
    c = meshes.decompose(mesh, cache_dir=cache)
    assert not c.cached and c.paths == a.paths
    assert meshes.decompose(mesh, cache_dir=cache).cached
    assert sorted(p.name for p in cache.iterdir()) == [a.key]


def _decompose_in_child(args: tuple[str, str]) -> list[str]:
    mesh, cache = args
    return [str(p) for p in meshes.convex_pieces(Path(mesh), cache_dir=Path(cache))]


def test_concurrent_writers(tmp_path):
    mesh = _ring(tmp_path / "ring.stl")
    cache = tmp_path / "cache"
    with mp.get_context("spawn").Pool(3) as pool:
        results = pool.map(_decompose_in_child, [(str(mesh), str(cache))] * 3)
    assert results[0] == results[1] == results[2]
    assert all(Path(p).is_file() for p in results[0])
    assert len(list(cache.iterdir())) == 1  # one entry, no temporary directories left over
    assert meshes.decompose(mesh, cache_dir=cache).cached


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("DRAKE_BPO_CACHE", str(tmp_path))
    assert meshes.default_cache_dir() == tmp_path / "meshes"
    monkeypatch.delenv("DRAKE_BPO_CACHE")
    assert meshes.default_cache_dir() == Path.home() / ".cache" / "drake_bpo" / "meshes"


def test_import_is_light():
    import subprocess
    import sys

    code = "import sys, drake_bpo.geometry.meshes; print('coacd' in sys.modules, 'trimesh' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1], env={**os.environ, "PYTHONPATH": "."})
    assert out.stdout.split() == ["False", "False"]


# --- errors ------------------------------------------------------------------------------------------


def test_missing_mesh_names_the_file(tmp_path):
    missing = tmp_path / "nowhere" / "machine.stl"
    with pytest.raises(InputError) as e:
        meshes.convex_pieces(missing, cache_dir=tmp_path)
    assert str(missing) in str(e.value)
    assert "does not exist" in str(e.value)

    with pytest.raises(InputError) as e:
        meshes.convex_pieces(missing, (0.001,) * 3, cache_dir=tmp_path, source="task.json",
                             field="obstacles[0].collision[0].parameters.file")
    assert e.value.file == "task.json"
    assert e.value.field == "obstacles[0].collision[0].parameters.file"
    assert str(missing) in e.value.reason
    assert str(e.value).startswith("task.json: obstacles[0].collision[0].parameters.file: ")


@pytest.mark.parametrize("content, words", [
    (b"", "is empty"),
    (b"solid nothing\nendsolid nothing\n", "no triangles"),
    (b"this is not a mesh at all \x00\x01\x02", "mesh"),
])
def test_bad_mesh_files(tmp_path, content, words):
    bad = tmp_path / "bad.stl"
    bad.write_bytes(content)
    with pytest.raises(InputError) as e:
        meshes.convex_pieces(bad, cache_dir=tmp_path / "cache")
    assert str(bad) in str(e.value) and words in str(e.value)
    assert not (tmp_path / "cache").exists() or not list((tmp_path / "cache").iterdir())


def test_a_directory_and_bad_scales(tmp_path):
    with pytest.raises(InputError, match="is not a file"):
        meshes.convex_pieces(tmp_path, cache_dir=tmp_path / "cache")
    mesh = _ring(tmp_path / "ring.stl")
    for scale in [(1.0, 1.0), (1.0, 0.0, 1.0), (1.0, float("nan"), 1.0), "abc"]:
        with pytest.raises(InputError, match="scale"):
            meshes.convex_pieces(mesh, scale, cache_dir=tmp_path / "cache")
