"""Benchmark of drake_bpo.meshes on the two Liu2020 CNC machines.

For each machine: triangles of the input mesh, convex pieces, the decomposition's wall time with a
fresh (empty) cache, and the time of the same call once cached. Also the smallest clearance between
the task's goal positions and the pieces (a lower bound, from the pieces' hull planes): the opening the
robot reaches into must stay free.

    .venv/bin/python studies/bench_meshes.py [--threshold T] [--max-pieces N]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from drake_bpo import meshes

TASKS = Path("/work/shared/bpo24/tasks")
LIU = TASKS / "Liu2020/Case2b/variable_base_xyz_any_rot"
MACHINES = {"DMU_125P": LIU / "Schunk_DMU_125P_0.json", "QUASER_MV205": LIU / "Schunk_QUASER_MV205_v3_0.json"}


def _goal_clearance(task: dict, col: dict, paths: list[Path]) -> float:
    from scipy.spatial import ConvexHull

    X_MW = np.linalg.inv(np.array(col["pose"], float))
    goals = np.array([(X_MW @ np.array(g["goalPose"]["nominal"]))[:3, 3] for g in task["goals"]])
    best = np.inf
    for p in paths:
        eq = ConvexHull(meshes.load_piece(p).vertices).equations
        best = min(best, float((eq[:, :3] @ goals.T + eq[:, 3:4]).max(axis=0).min()))
    return best


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threshold", type=float, default=meshes.DEFAULT_THRESHOLD)
    ap.add_argument("--max-pieces", type=int, default=meshes.DEFAULT_MAX_PIECES)
    args = ap.parse_args(argv)
    kw = {"threshold": args.threshold, "max_pieces": args.max_pieces}
    print(f"coacd threshold={args.threshold} max_pieces={args.max_pieces} {meshes.COACD_OPTIONS}")
    print(f"cpus={os.cpu_count()} load={os.getloadavg()[0]:.2f}")
    header = f"{'machine':<14} {'triangles':>9} {'pieces':>6} {'first [s]':>9} {'cpu [s]':>8} " \
             f"{'cached [ms]':>11} {'goal clear [m]':>14}"
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_meshes_") as tmp:
        cache = Path(tmp)
        for name, task_file in MACHINES.items():
            task = json.loads(task_file.read_text())
            col = task["obstacles"][0]["collision"][0]
            mesh_file = TASKS / col["parameters"]["file"]
            scale = tuple(col["parameters"]["scale"])
            t0, c0 = time.perf_counter(), time.process_time()
            first = meshes.decompose(mesh_file, scale, cache_dir=cache, **kw)
            t_first, c_first = time.perf_counter() - t0, time.process_time() - c0
            assert not first.cached
            t0 = time.perf_counter()
            again = meshes.decompose(mesh_file, scale, cache_dir=cache, **kw)
            t_cached = time.perf_counter() - t0
            assert again.cached and again.paths == first.paths
            clear = _goal_clearance(task, col, first.paths)
            rows.append(f"{name:<14} {first.n_triangles:>9} {len(first.paths):>6} {t_first:>9.1f} "
                        f"{c_first:>8.1f} {1e3 * t_cached:>11.2f} {clear:>14.3f}")
    print(header)
    print("-" * len(header))
    for r in rows:
        print(r)


if __name__ == "__main__":
    main()
