"""Do the validator's verdicts near a mesh obstacle follow the real triangles? The CoBRA machines, moved.

For each real task (the two Liu2020 CNC machines): a solution (``--solutions DIR`` holding
``<task stem>/solution.json``, else ``drake-bpo solve`` with random search for ``--budget`` s), then the
machine is moved toward the robot (a translation along the horizontal direction from the machine's
origin to the base) until the trajectory's real clearance to the machine's triangles, the smallest over
every sample, is 1.5 cm, and again 0.5 cm farther than contact (the robot up to 5 mm inside; bisection
on the shift, on every ``--every``-th sample, the figures then on all; the
clearance at a shift is the clearance of the trajectory with the base moved the other way). Each moved
task is written next to the original's folder layout under ``--out`` and the solution validated
against it (margin 1 cm). Prints per machine and target: the shift [m], the real clearance [mm], what
the convex pieces report [mm], the verdict and its first reason. Expected: valid at 1.5 cm, invalid at
-0.5 cm with the body and the time.

    python studies/check_mesh_verdicts.py --solutions out/real60 --out out/check_mesh_verdicts
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
LIU = ROOT.parent / "shared" / "bpo24" / "tasks" / "Liu2020" / "Case2b" / "variable_base_xyz_any_rot"
TASKS = ("Schunk_DMU_125P_0", "Schunk_QUASER_MV205_v3_0")
TARGETS = (0.015, -0.005)  # real clearance [m] after the move


def _mesh_obstacle(data: dict) -> tuple[int, int]:
    for oi, ob in enumerate(data["obstacles"]):
        for si, c in enumerate(ob["collision"]):
            if c["type"] == "mesh":
                return oi, si
    raise ValueError("the task has no mesh obstacle")


def clearance(md, X_WB, qs, influence: float = 0.5) -> float:
    """Smallest exact distance [m] between the robot (at base X_WB, each arm q) and the mesh triangles."""
    best = influence
    for q in qs:
        for p in md.pairs(X_WB, q, influence):
            if p.kind == "mesh":
                best = min(best, p.distance)
    return best


def pieces_clearance(scene, X_WB, qs, influence: float = 0.5) -> float:
    """Smallest distance [m] the collision checker reports between the robot and the obstacles (the
    mesh as its convex pieces)."""
    return min(scene.at(X_WB).min_distance(q, influence=influence, which="env") for q in qs)


def shifted(X_WB, u: np.ndarray, s: float):
    from pydrake.math import RigidTransform

    return RigidTransform(X_WB.rotation(), X_WB.translation() - s * u)


def solve(task_path: Path, budget: float, out: Path) -> Path:
    run = out / "solve" / task_path.stem
    subprocess.run([str(Path(sys.executable).parent / "drake-bpo"), "solve", str(task_path), "--optimizer", "random",
                    "--budget", str(budget), "--seed", "1", "--out", str(run), "--overwrite"], check=True,
                   capture_output=True)
    return run / "solution.json"


def main(argv: list[str] | None = None) -> int:
    from drake_bpo.geometry.scene import Scene, SceneOptions
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--solutions", type=Path, default=None,
                    help="folder with <task stem>/solution.json (or <label>-<task stem>/ with --label)")
    ap.add_argument("--label", default="", help="the solutions' folder prefix (e.g. after)")
    ap.add_argument("--budget", type=float, default=20.0, help="CPU s of the solve when no solution is given")
    ap.add_argument("--every", type=int, default=4, help="bisect on every n-th sample (all for the final figure)")
    ap.add_argument("--out", type=Path, default=Path("out/check_mesh_verdicts"))
    args = ap.parse_args(argv)
    ok = True
    for stem in TASKS:
        task_path = LIU / f"{stem}.json"
        name = f"{args.label}-{stem}" if args.label else stem
        given = args.solutions / name / "solution.json" if args.solutions else None
        sol_path = given if given is not None and given.is_file() else solve(task_path, args.budget, args.out)
        sol = load_solution(sol_path)
        task = load_task(task_path)
        data = json.loads(task_path.read_text())
        oi, si = _mesh_obstacle(data)
        X_WM = np.array(data["obstacles"][oi]["collision"][si]["pose"], float)
        scene = Scene(task, options=SceneOptions(margin=0.0))
        md = scene.mesh_distance
        d = sol.X_WB.translation() - X_WM[:3, 3]
        u = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d[:2])
        qs_all = list(np.asarray(sol.q, float))
        qs = qs_all[::max(1, args.every)]
        c0 = clearance(md, sol.X_WB, qs_all)
        print(f"{stem}: solution {sol_path}, real clearance to the machine {c0 * 1e3:.1f} mm, "
              f"pieces {pieces_clearance(scene, sol.X_WB, qs_all) * 1e3:.1f} mm", flush=True)
        for target in TARGETS:
            # A penetration's depth is not measured (the exact check reports the pieces' depth), so a
            # target inside the mesh is reached by moving that much farther than contact.
            aim = max(target, 1e-4)
            lo, hi = 0.0, max(c0 - aim, 0.01)
            while clearance(md, shifted(sol.X_WB, u, hi), qs) > aim and hi < 2.0:
                lo, hi = hi, 1.5 * hi  # until clearance(lo) > aim >= clearance(hi)
            for _ in range(16):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if clearance(md, shifted(sol.X_WB, u, mid), qs) > aim else (lo, mid)
            s = 0.5 * (lo + hi) + max(0.0, -target)
            X = shifted(sol.X_WB, u, s)
            real, pieces = clearance(md, X, qs_all), pieces_clearance(scene, X, qs_all)
            moved = json.loads(json.dumps(data))
            pose = np.array(moved["obstacles"][oi]["collision"][si]["pose"], float)
            pose[:3, 3] += s * u
            moved["obstacles"][oi]["collision"][si]["pose"] = pose.tolist()
            # the same package layout, so the mesh path resolves: <out>/tasks/<ID>.json, the mesh copied
            tasks_dir = args.out / "tasks"
            path = tasks_dir / f"{data['header']['ID']}.json"
            path.parent.mkdir(parents=True, exist_ok=True)
            for c in moved["obstacles"][oi]["collision"][si:si + 1]:
                mesh = tasks_dir / c["parameters"]["file"]
                if not mesh.exists():
                    mesh.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(LIU.parents[2] / c["parameters"]["file"], mesh)
            path.write_text(json.dumps(moved))
            rep = validate(load_task(path, package_dir=tasks_dir), sol)
            expect = target > 0.01
            ok &= rep.valid == expect
            first = rep.reasons[0] if rep.reasons else ""
            print(f"  moved {s * 100:.2f} cm: real clearance {real * 1e3:.1f} mm, pieces {pieces * 1e3:.1f} mm -> "
                  f"{'valid' if rep.valid else 'invalid'} (expected {'valid' if expect else 'invalid'}) {first}",
                  flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
