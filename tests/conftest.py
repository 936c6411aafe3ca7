"""Shared fixtures: paths to the reference data and small helpers. Everything is real: real task
files, real Drake scenes, real solvers."""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

# A test run started as a background job of a non-interactive shell (`pytest ... &` in a script, some CI
# runners) inherits SIGINT ignored (POSIX), and so would every command the tests start: the tests that
# send a command Ctrl-C would wait for it in vain. The commands start as from a terminal instead.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

ROOT = Path(__file__).resolve().parents[1]
BPO24 = ROOT.parent / "shared" / "bpo24"
SIMPLE = BPO24 / "tasks" / "Whitman2020" / "with_torque" / "variable_base_xyz_any_rot" / "3g_3o"


def bpo24_available() -> bool:
    return SIMPLE.is_dir()


#: why a case that needs the BPO24 data skips on a machine without it
NO_BPO24 = "../shared/bpo24 is not next to the project"
needs_bpo24 = pytest.mark.skipif(not bpo24_available(), reason=NO_BPO24)


@pytest.fixture(scope="session")
def first_wrist(tmp_path_factory):
    """The module set of the first stand-in wrist (``models/make_modules.py``'s ``FIRST_WRIST``, the
    bundled one until 2026-12-16), written to a temporary folder: the reproducers found with that
    robot (an FCL failure, motion-stage cases) stay reproducers."""
    import contextlib
    import io
    import sys

    from drake_bpo.model.robot import load_module_set

    sys.path.insert(0, str(ROOT / "models"))
    import make_modules

    folder = tmp_path_factory.mktemp("first_wrist")
    with contextlib.redirect_stdout(io.StringIO()):
        make_modules.main(folder, make_modules.FIRST_WRIST)
    return load_module_set(folder / "modrob_gen2.json")


def box_task_dict(boxes: list[tuple[tuple[float, float, float], tuple[float, float, float]]],
                  goals: list[list[list[float]]] | None = None, base_box: float = 1.0) -> dict:
    """A minimal CoBRA task: boxes given as (centre, full size) [m], goals as 4x4 poses."""
    def pose(p):
        return [[1.0, 0.0, 0.0, p[0]], [0.0, 1.0, 0.0, p[1]], [0.0, 0.0, 1.0, p[2]], [0.0, 0.0, 0.0, 1.0]]

    goals = goals or [pose((0.8, 0.0, 0.5))]
    return {
        "header": {"ID": "test/box_task", "version": "2022", "taskName": "box task", "tags": [], "date": "2026-12-12",
                   "timeStepSize": 0.01, "gravity": [0.0, 0.0, -9.81], "author": ["tests"], "email": [""],
                   "affiliation": [""]},
        "constraints": [{"type": "joint", "parts": ["q", "tau"]}, {"type": "collisionFree"},
                        {"type": "allGoalsFulfilled"},
                        {"type": "basePlacement", "pose": {"nominal": pose((0, 0, 0)), "toleranceProjection": ["x", "y", "z"],
                                                           "tolerance": [[-base_box, base_box]] * 3}}],
        "obstacles": [{"ID": f"box-{i}", "name": None,
                       "collision": [{"type": "box", "parameters": {"x": s[0], "y": s[1], "z": s[2]}, "pose": pose(c)}]}
                      for i, (c, s) in enumerate(boxes)],
        "goals": [{"ID": f"goal-{i}", "type": "reach", "constraints": [],
                   "goalPose": {"nominal": g, "toleranceProjection": ["x", "y", "z", "Theta_R"],
                                "tolerance": [[-0.001, 0.001]] * 3 + [[0.0, 0.008726646259971549]]}}
                  for i, g in enumerate(goals)],
    }


def first_pose(solver, rng, accept, tries: int = 400, what: str = "successful"):
    """(X_WB, result): the first of ``tries`` uniform base positions of the solver's task box whose
    evaluation ``accept(result)`` takes; fails the test when there is none."""
    from pydrake.math import RigidTransform

    lo, hi = solver.task.base.position_bounds()
    for _ in range(tries):
        X_WB = RigidTransform(rng.uniform(lo, hi))
        result = solver.evaluate(X_WB)
        if accept(result):
            return X_WB, result
    pytest.fail(f"no {what} base pose among {tries} random ones on {solver.task.id}")


def ik_feasible(result) -> bool:
    """The evaluation got past collision-free IK (motion was attempted)."""
    return result.stage in ("motion", "timing", "done")


def first_success(task, seed: int = 3, tries: int = 400):
    """(solver, result): a TaskSolver on ``task`` and its first success among seeded uniform base
    positions of the task's box; fails the test when there is none."""
    import numpy as np

    from drake_bpo.pipeline.solver import TaskSolver

    solver = TaskSolver(task)
    _, result = first_pose(solver, np.random.default_rng(seed), lambda r: r.success, tries)
    return solver, result
