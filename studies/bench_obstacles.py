"""How time and memory grow with the number of obstacles: one evaluation of a task with N boxes.

Each task is a copy of the bundled example ``simple_0`` (3 goals, 3 cubes) with N random boxes added
(0.05–0.4 m, axis-aligned, seeded by N), in one of two layouts:

``hall``  boxes anywhere in a 40 m × 40 m × 3 m hall (x, y in ±20 m, z in [-1, 2] m) but the 7 m × 7 m
          square around the origin (|x| and |y| below 3.5 m): a large cell around a robot whose base
          box is ±1 m.
``near``  every box where the robot could reach it from some base in the base box (within 2.4 m of
          the box), but kept 2.2 m + its half-diagonal from the generator's hidden base (the robot's
          geometry stays within 2.05 m of its base): the scene must hold them all.

Both leave the evaluation at the hidden base as it is without the boxes (the script checks the cost).
Each size runs in a fresh process (``--child``), limited to ``--memory-gb`` of address space and
``--timeout`` s: it loads the task, builds the solver (scene and collision checker), evaluates the
hidden base once, times ``--checks`` collision checks of random arm configurations there, and reports
its peak RSS (``getrusage``). Prints a Markdown table; rows go to ``--out`` as CSV.

    python studies/bench_obstacles.py                                  # hall and near, 10 ... 5000
    python studies/bench_obstacles.py --layouts hall --sizes 10 100 500 1000 2000
    python studies/bench_obstacles.py --code out/old --sizes 10 100 500   # another drake_bpo, e.g.
        # git archive 2e8dc4a drake_bpo | tar -x -C out/old  (the code before the change)
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = ("hall", "near")
SIZES = (10, 100, 500, 1000, 2000, 5000)
BOX_SIZE = (0.05, 0.4)  # m: range of each box side
HALL = (np.array([-20.0, -20.0, -1.0]), np.array([20.0, 20.0, 2.0]))  # m: the hall, world frame
HALL_KEEP_OUT = 3.5  # m: no hall box with |x| and |y| both below this
NEAR_GAP = 2.4  # m: near boxes lie within this of the base box
NEAR_CLEAR = 2.2  # m: near boxes keep this (plus their half-diagonal) from the hidden base


# ---- tasks --------------------------------------------------------------------------------------------
def _box(k: int, centre: np.ndarray, size: np.ndarray) -> dict:
    pose = [[1.0, 0.0, 0.0, float(centre[0])], [0.0, 1.0, 0.0, float(centre[1])],
            [0.0, 0.0, 1.0, float(centre[2])], [0.0, 0.0, 0.0, 1.0]]
    return {"ID": f"bench-box-{k}", "name": None,
            "collision": [{"type": "box", "parameters": dict(zip("xyz", map(float, size))), "pose": pose}]}


def _accept(layout: str, centre: np.ndarray, size: np.ndarray, base_box: tuple[np.ndarray, np.ndarray],
            p_WB: np.ndarray) -> bool:
    if layout == "hall":
        return bool(np.abs(centre[:2]).max() >= HALL_KEEP_OUT)
    gap = np.linalg.norm(centre - np.clip(centre, *base_box))
    return bool(gap <= NEAR_GAP and np.linalg.norm(centre - p_WB) - 0.5 * np.linalg.norm(size) >= NEAR_CLEAR)


def make_task(n: int, layout: str, out_dir: Path) -> tuple[Path, np.ndarray]:
    """Write ``simple_0`` plus n random boxes (``layout``, seed n) to out_dir; returns (path, the hidden
    base position p_WB [m], world frame)."""
    from drake_bpo.model.generate import example_task_path, hidden_base, task_json

    src = example_task_path("simple_0")
    task = json.loads(src.read_text())
    p_WB = hidden_base(src)
    base_box = (np.full(3, -1.0), np.full(3, 1.0))  # the example's basePlacement box [m]
    lo, hi = HALL if layout == "hall" else (base_box[0] - NEAR_GAP, base_box[1] + NEAR_GAP)
    rng = np.random.default_rng(n)
    boxes: list[dict] = []
    while len(boxes) < n:
        centre, size = rng.uniform(lo, hi), rng.uniform(*BOX_SIZE, 3)
        if _accept(layout, centre, size, base_box, p_WB):
            boxes.append(_box(len(boxes), centre, size))
    task["obstacles"] = task["obstacles"] + boxes
    task["header"]["ID"] = f"bench/obstacles_{layout}_{n}"
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{layout}_{n}.json"
    path.write_text(task_json(task), encoding="utf-8")
    return path, p_WB


# ---- one size, in its own process ---------------------------------------------------------------------
def child(task_path: Path, base: list[float], checks: int) -> dict:
    """Load, build, evaluate once, time collision checks; the figures as a dict (times in s, wall)."""
    from pydrake.math import RigidTransform

    from drake_bpo.pipeline.solver import TaskSolver
    from drake_bpo.model.task import load_task

    t0 = time.perf_counter()
    task = load_task(task_path)
    t_load = time.perf_counter() - t0
    t0 = time.perf_counter()
    solver = TaskSolver(task)
    solver.scene.checker  # the code before the change built it in the first evaluation
    t_build = time.perf_counter() - t0
    X_WB = RigidTransform(np.asarray(base, float))
    t0 = time.perf_counter()
    result = solver.evaluate(X_WB)
    t_eval = time.perf_counter() - t0
    scene = solver.scene
    rng = np.random.default_rng(0)
    qs = [rng.uniform(np.maximum(scene.limits.q_lower, -np.pi), np.minimum(scene.limits.q_upper, np.pi))
          for _ in range(checks)]
    t0 = time.perf_counter()
    free = sum(scene.at(X_WB).collision_free(q) for q in qs)
    t_check = (time.perf_counter() - t0) / max(checks, 1)
    shapes = sum(len(o.shapes) for o in task.obstacles)
    return {"obstacles": len(task.obstacles), "kept": getattr(scene, "obstacles_kept", shapes),
            "load_s": t_load, "build_s": t_build, "evaluate_s": t_eval, "check_ms": 1000 * t_check,
            "free_share": free / max(checks, 1), "success": result.success, "cost_s": result.cost,
            "stage": result.stage, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def run_child(python: str, code: Path | None, task_path: Path, base: np.ndarray, checks: int,
              memory_gb: float, timeout: float) -> dict:
    """:func:`child` in a fresh process (``python``, ``code`` first on its path), limited in address space
    and wall time; a row with ``error`` set when it fails."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(code.resolve()), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    limit = int(memory_gb * 2 ** 30)

    def limit_memory() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    cmd = [python, str(Path(__file__).resolve()), "--child", str(task_path), "--base", *map(str, base),
           "--checks", str(checks)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, text=True, timeout=timeout,
                              preexec_fn=limit_memory)
    except subprocess.TimeoutExpired:
        return {"error": f"over {timeout:.0f} s", "wall_s": time.perf_counter() - t0}
    wall = time.perf_counter() - t0
    if proc.returncode != 0 or not proc.stdout.strip():
        return {"error": f"exit {proc.returncode} (memory limit {memory_gb:g} GB?)", "wall_s": wall}
    row = json.loads(proc.stdout.strip().splitlines()[-1])
    row["wall_s"] = wall
    return row


# ---- the table ----------------------------------------------------------------------------------------
COLUMNS = ("layout", "obstacles", "kept", "load_s", "build_s", "evaluate_s", "peak_mb", "check_ms", "wall_s", "cost_s")


def _cell(row: dict, key: str) -> str:
    v = row.get(key)
    if v is None:
        return ""
    if key in ("peak_mb",):
        return f"{v:.0f}"
    if key == "check_ms":
        return f"{v:.3f}"
    if isinstance(v, float):
        return f"{v:.2f}"
    return str(v)


def print_table(rows: list[dict]) -> None:
    print("| layout | obstacles | in scene | load [s] | scene build [s] | first evaluation [s] | peak RSS [MB] "
          "| collision check [ms] | process [s] | cost [s] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        if "error" in r:
            print(f"| {r['layout']} | {r['obstacles']} | | | {r['error']} | | | | {r['wall_s']:.0f} | |")
        else:
            print("| " + " | ".join(_cell(r, k) for k in COLUMNS) + " |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--layouts", nargs="+", default=list(LAYOUTS), choices=LAYOUTS)
    ap.add_argument("--sizes", nargs="+", type=int, default=list(SIZES), help="numbers of added boxes")
    ap.add_argument("--checks", type=int, default=500, help="collision checks timed per size (default 500)")
    ap.add_argument("--memory-gb", type=float, default=8.0, help="address-space limit per run [GB] (default 8)")
    ap.add_argument("--timeout", type=float, default=600.0, help="wall-time limit per run [s] (default 600)")
    ap.add_argument("--python", default=sys.executable, help="interpreter of the runs (default this one)")
    ap.add_argument("--code", type=Path, default=None,
                    help="a folder holding the drake_bpo package to measure (put first on the runs' path)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench_obstacles", help="tasks and CSV folder")
    ap.add_argument("--child", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--base", nargs=3, type=float, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child is not None:
        print(json.dumps(child(args.child, args.base, args.checks)))
        return 0

    rows = []
    for layout in args.layouts:
        for n in args.sizes:
            path, p_WB = make_task(n, layout, args.out / "tasks")
            row = {"layout": layout, "obstacles": n + 3}
            row.update(run_child(args.python, args.code, path, p_WB, args.checks, args.memory_gb, args.timeout))
            row["layout"] = layout
            rows.append(row)
            print(f"{layout} {n}: " + ", ".join(f"{k} {row[k]:.3g}" if isinstance(row[k], float) else f"{k} {row[k]}"
                                                 for k in row if k != "layout"), file=sys.stderr, flush=True)
    print_table(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "rows.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=sorted({k for r in rows for k in r}))
        writer.writeheader()
        writer.writerows(rows)
    costs = {round(r["cost_s"], 9) for r in rows if "cost_s" in r}
    if len(costs) > 1:
        print(f"note: the evaluations differ in cost: {sorted(costs)} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
