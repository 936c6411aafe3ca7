"""Benchmark of drake_bpo.geometry.meshes and drake_bpo.geometry.mesh_distance on the two Liu2020 CNC machines.

Per machine:

- triangles of the input mesh, convex pieces, the decomposition's wall and CPU time with a fresh
  (empty) cache (or ``--cache DIR``: reuse one), and the time of the same call once cached;
- excess: how far the pieces stick out beyond the real surface. Points sampled uniformly on the
  boundary of the pieces' union (piece surfaces, less the points inside another piece); a point
  inside the real solid (generalized winding number > 1/2) counts 0, one outside its distance to the
  real triangles (python-fcl). Median, p99, max [cm];
- coverage: points sampled on the real surface, their distance outside the pieces' union (0 inside
  any piece): the largest [mm] (target <= 0.1 mm);
- goal clearance: the smallest distance of a task goal position to the pieces (a lower bound, from
  the pieces' hull planes): the opening the robot reaches into must stay free;
- collision check per configuration [ms] at random bases of the task's box and random joint
  positions, on the solver's scene (its paddings): the checker alone, the exact distance
  (``MeshDistance.clearance``) alone, and ``Scene.collision_free`` with ``exact_meshes`` (the checker,
  then the exact check where it rejects near a mesh), with how many the checker rejects and how many
  of those the exact check clears.

    .venv/bin/python studies/bench_meshes.py [--threshold T] [--max-pieces N] [--samples N]
        [--configs N] [--cache DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from drake_bpo.geometry import meshes
from drake_bpo.geometry.mesh_distance import triangle_bvh, winding_numbers

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT.parent / "shared" / "bpo24" / "tasks"
LIU = TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot"
MACHINES = {"DMU_125P": LIU / "Schunk_DMU_125P_0.json", "QUASER_MV205": LIU / "Schunk_QUASER_MV205_v3_0.json"}


def _hull_planes(vertices: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    return ConvexHull(vertices).equations  # (k, 4): n·x + d <= 0 inside, |n| = 1


def _goal_clearance(task: dict, col: dict, planes: list[np.ndarray]) -> float:
    X_MW = np.linalg.inv(np.array(col["pose"], float))
    goals = np.array([(X_MW @ np.array(g["goalPose"]["nominal"]))[:3, 3] for g in task["goals"]])
    return min(float((eq[:, :3] @ goals.T + eq[:, 3:4]).max(axis=0).min()) for eq in planes)


def _bvh(vertices: np.ndarray, faces: np.ndarray):
    import fcl

    return fcl.CollisionObject(triangle_bvh(vertices, faces), fcl.Transform())


def _point_distances(obj, points: np.ndarray) -> np.ndarray:
    """Distance [m] of each point to the triangles of a BVH object (0 within 1e-9 m)."""
    import fcl

    probe = fcl.CollisionObject(fcl.Sphere(1e-9), fcl.Transform())
    request = fcl.DistanceRequest()
    out = np.empty(len(points))
    for i, p in enumerate(points):
        probe.setTranslation(p)
        out[i] = max(0.0, fcl.distance(probe, obj, request, fcl.DistanceResult()) + 1e-9)
    return out


def _excess_and_coverage(vertices, faces, pieces, n: int, rng) -> tuple[np.ndarray, float]:
    """(excess [m] of the union's boundary samples, largest distance [m] of a real-surface sample
    outside every piece)."""
    import trimesh

    hulls = [trimesh.Trimesh(p.vertices, p.faces).convex_hull for p in pieces]
    planes = [_hull_planes(h.vertices) for h in hulls]
    areas = np.array([h.area for h in hulls])
    counts = rng.multinomial(4 * n, areas / areas.sum())  # extra: interior points are dropped
    boundary = []
    for i, (h, k) in enumerate(zip(hulls, counts)):
        if not k:
            continue
        pts = trimesh.sample.sample_surface(h, int(k), seed=int(rng.integers(1 << 31)))[0]
        inside_other = np.zeros(len(pts), bool)
        for j, eq in enumerate(planes):
            if j != i:
                inside_other |= (eq[:, :3] @ pts.T + eq[:, 3:4]).max(axis=0) < -1e-6
        boundary.append(pts[~inside_other])
    boundary = np.concatenate(boundary)
    boundary = boundary[rng.permutation(len(boundary))[:n]]
    real = _bvh(vertices, faces)
    inside_real = np.abs(winding_numbers(vertices[faces], boundary)) > 0.5
    excess = np.where(inside_real, 0.0, _point_distances(real, boundary))

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    surface = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(1 << 31)))[0]
    plane = np.min([(eq[:, :3] @ surface.T + eq[:, 3:4]).max(axis=0) for eq in planes], axis=0)
    outside = np.flatnonzero(plane > 1e-9)  # a lower bound: measure those exactly
    worst = 0.0
    if outside.size:
        objs = [_bvh(h.vertices, h.faces) for h in hulls]
        d = np.min([_point_distances(o, surface[outside]) for o in objs], axis=0)
        worst = float(d.max())
    return excess, worst


def _check_times(task_file: Path, configs: int, rng) -> dict[str, float]:
    """Per-configuration times [ms] of the checker, the exact distance and the exact fallback."""
    from pydrake.math import RigidTransform

    from drake_bpo.geometry.scene import Scene
    from drake_bpo.pipeline.solver import SolverOptions
    from drake_bpo.model.task import load_task

    task = load_task(task_file)
    base = SolverOptions().scene
    region = task.base.position_bounds()
    plain = Scene(task, options=base, base_region=region)
    exact = Scene(task, options=replace(base, exact_meshes=True), base_region=region)
    lim = plain.limits
    lo, hi = region
    samples = [(RigidTransform(rng.uniform(lo, hi)), rng.uniform(np.maximum(lim.q_lower, -np.pi),
                                                                  np.minimum(lim.q_upper, np.pi)))
               for _ in range(configs)]
    _ = (plain.checker, exact.checker, exact.mesh_distance)  # built outside the timings
    t0 = time.process_time()
    checked = [plain.at(X).collision_free(q) for X, q in samples]
    t_checker = time.process_time() - t0
    t0 = time.process_time()
    for X, q in samples:
        exact.mesh_distance.clearance(exact.at(X), q, 0.1)
    t_clear = time.process_time() - t0
    t0 = time.process_time()
    decided = [exact.at(X).collision_free(q) for X, q in samples]
    t_exact = time.process_time() - t0
    rejected = [k for k, f in enumerate(checked) if not f]
    t0 = time.process_time()
    for k in rejected:
        X, q = samples[k]
        exact.mesh_distance.free(exact.at(X), q, base.env_padding, base.self_padding)
    t_fallback = time.process_time() - t0
    return {"checker": 1e3 * t_checker / configs, "clearance": 1e3 * t_clear / configs,
            "with_exact": 1e3 * t_exact / configs,
            "fallback": 1e3 * t_fallback / max(1, len(rejected)),
            "rejected": len(rejected), "cleared": sum(decided[k] for k in rejected), "configs": configs}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threshold", type=float, default=meshes.DEFAULT_THRESHOLD)
    ap.add_argument("--max-pieces", type=int, default=meshes.DEFAULT_MAX_PIECES)
    ap.add_argument("--samples", type=int, default=4000, help="surface samples for excess and coverage")
    ap.add_argument("--configs", type=int, default=300, help="random configurations for the check times")
    ap.add_argument("--cache", type=Path, default=None, help="reuse this cache folder (default: a fresh one)")
    ap.add_argument("--machines", nargs="*", default=list(MACHINES), choices=list(MACHINES))
    args = ap.parse_args(argv)
    kw = {"threshold": args.threshold, "max_pieces": args.max_pieces}
    print(f"{meshes.FORMAT_VERSION} coacd threshold={args.threshold} max_pieces={args.max_pieces} {meshes.COACD_OPTIONS}")
    print(f"cpus={os.cpu_count()} load={os.getloadavg()[0]:.2f} samples={args.samples} configs={args.configs}")
    rng = np.random.default_rng(2024)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_meshes_") as tmp:
        cache = args.cache or Path(tmp)
        for name in args.machines:
            task_file = MACHINES[name]
            task = json.loads(task_file.read_text())
            col = task["obstacles"][0]["collision"][0]
            mesh_file = TASKS / col["parameters"]["file"]
            scale = tuple(col["parameters"]["scale"])
            t0, c0 = time.perf_counter(), time.process_time()
            first = meshes.decompose(mesh_file, scale, cache_dir=cache, **kw)
            t_first, c_first = time.perf_counter() - t0, time.process_time() - c0
            if first.cached:
                t_first, c_first = first.seconds, float("nan")  # wall time when it was made
            t0 = time.perf_counter()
            again = meshes.decompose(mesh_file, scale, cache_dir=cache, **kw)
            t_cached = time.perf_counter() - t0
            assert again.cached and again.paths == first.paths
            pieces = [meshes.load_piece(p) for p in first.paths]
            clear = _goal_clearance(task, col, [_hull_planes(p.vertices) for p in pieces])
            vertices, faces = meshes.load_mesh(mesh_file, scale)
            c0 = time.process_time()
            excess, outside = _excess_and_coverage(vertices, faces, pieces, args.samples, rng)
            c_measure = time.process_time() - c0
            times = _check_times(task_file, args.configs, rng) if args.configs else {}
            rows.append((name, first.n_triangles, len(first.paths), t_first, c_first, 1e3 * t_cached, clear,
                         excess, outside, c_measure, times))
    print(f"{'machine':<13} {'tri':>6} {'pieces':>6} {'first [s]':>9} {'cpu [s]':>7} {'cached [ms]':>11} "
          f"{'goal clear [m]':>14} {'excess med/p99/max [cm]':>24} {'outside max [mm]':>16}")
    for name, tri, n, t_first, c_first, t_cached, clear, excess, outside, c_measure, _ in rows:
        ex = "/".join(f"{100 * v:.1f}" for v in (np.median(excess), np.percentile(excess, 99), excess.max()))
        print(f"{name:<13} {tri:>6} {n:>6} {t_first:>9.1f} {c_first:>7.1f} {t_cached:>11.2f} {clear:>14.3f} "
              f"{ex:>24} {1e3 * outside:>16.3f}   (measured in {c_measure:.0f} s CPU; "
              f"{np.mean(excess > 0.01):.1%} of the boundary > 1 cm out)")
    if args.configs:
        print(f"\n{'machine':<13} {'checker [ms]':>12} {'exact clearance [ms]':>20} {'checker+exact [ms]':>18} "
              f"{'fallback per rejected [ms]':>26} {'rejected':>8} {'cleared by exact':>16}")
        for name, *_, times in rows:
            print(f"{name:<13} {times['checker']:>12.3f} {times['clearance']:>20.3f} {times['with_exact']:>18.3f} "
                  f"{times['fallback']:>26.3f} {times['rejected']:>5}/{times['configs']:<3} {times['cleared']:>16}")


if __name__ == "__main__":
    main()
