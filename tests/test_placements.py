"""The K best distinct placements of a run, their robustness to a mounting error, and the robust
objective: real Drake, the real solver and CLI, the bundled example task, small budgets."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.model.generate import example_task_path
from drake_bpo.run.placements import (MountingError, RobustObjective, RobustSettings, distinct_top, perturb, robustness,
                                  row_params)
from drake_bpo.model.solution import load_solution
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.space import make_space
from drake_bpo.model.task import load_task
from drake_bpo.run.task_run import read_trace
from drake_bpo.pipeline.validate import validate

TASK = example_task_path()
CLI = [sys.executable, "-m", "drake_bpo.cli"]


def cli(*args) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def task():
    return load_task(TASK)


@pytest.fixture(scope="module")
def solver(task):
    return TaskSolver(task)


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A `drake-bpo solve` folder: random search, 3 s, the 3 best distinct bases, 3 mounting errors."""
    out = tmp_path_factory.mktemp("solve") / "run"
    proc = cli("solve", TASK, "--budget", "3", "--seed", "2", "--top", "3", "--robust-samples", "3", "--out", out,
               "--no-progress")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "placements:" in proc.stdout and "rank" in proc.stdout, proc.stdout
    return out


def run_json(folder: Path) -> dict:
    return json.loads((folder / "run.json").read_text())


def trace_rows(folder: Path) -> list[dict]:
    return read_trace(folder / "trace.csv")


# ---- distinct alternatives ----------------------------------------------------------------------------------
def test_the_alternatives_are_pairwise_distinct_and_greedy_in_cost_order(solved):
    run = run_json(solved)
    places = run["placements"]
    assert run["top"] == {"k": 3, "found": len(places), "distance_m": 0.1, "angle_deg": 15.0}
    assert len(places) == 3, "the example task has many distinct feasible bases in 3 s"
    assert [p["rank"] for p in places] == [1, 2, 3]
    for a, b in itertools.combinations(places, 2):
        assert np.linalg.norm(np.subtract(a["base_xyz_m"], b["base_xyz_m"])) >= 0.1
    scores = [p["score_s"] for p in places]
    assert scores == sorted(scores) and places[0]["cost_s"] == run["best_cost_s"]
    assert places[0]["eval"] == run["best_eval"] and places[0]["solution"] == "solution.json"
    # Greedy: every success not kept (and better than the last kept, when K were found) lies within
    # 0.1 m of a kept base at least as good.
    rows = trace_rows(solved)
    kept = [(p["score_s"], np.array(p["base_xyz_m"])) for p in places]
    evals = {p["eval"] for p in places}
    for r in rows:
        if not r["success"] or r["eval"] in evals or r["score"] >= scores[-1]:
            continue
        xyz = row_params(r)[:3]
        assert any(s <= float(r["score"]) and np.linalg.norm(p - xyz) < 0.1 for s, p in kept), r
    assert [int(r["eval"]) for r in distinct_top(rows, "xyz", 3)] == [p["eval"] for p in places]
    for p in places:
        assert math.isclose(p["gap_s"], p["cost_s"] - places[0]["cost_s"], abs_tol=1e-12)
        assert math.isclose(p["gap_pct"], 100 * p["gap_s"] / places[0]["cost_s"], abs_tol=1e-9)


def test_the_alternatives_solutions_are_valid_and_reproduce_their_trace_rows(solved, task, solver):
    run = run_json(solved)
    rows = {int(r["eval"]): r for r in trace_rows(solved)}
    space = make_space("xyz", task)
    for p in run["placements"][1:]:
        assert p["solution"] == f"solution_{p['rank']}.json" and p["valid"] and not p["invalid_reasons"]
        sol = load_solution(solved / p["solution"])
        assert validate(task, sol).valid
        row = rows[p["eval"]]
        assert np.allclose(sol.X_WB.translation(), space.to_pose(row_params(row)).translation(), atol=1e-12)
        again = solver.evaluate(sol.X_WB)
        assert again.success and abs(again.cost - float(row["cost"])) <= 1e-6
        assert abs(sol.cost - float(row["cost"])) <= 1e-6 and p["cost_s"] == sol.cost


def test_distinct_top_keeps_rotations_apart_in_xyz_rotvec_and_breaks_ties_by_evaluation():
    def row(i, cost, rz_deg, x=0.0, success=True):
        return {"eval": i, "cost": cost, "score": cost, "success": success,
                "params": [x, 0.0, 0.0, 0.0, 0.0, math.radians(rz_deg)]}

    rows = [row(0, 9.0, 0.0), row(1, 8.0, 10.0), row(2, 8.0, 0.0), row(3, 7.0, 30.0, success=False),
            row(4, 8.5, 25.0), row(5, 9.5, 0.0, x=0.2)]
    top = distinct_top(rows, "xyz_rotvec", 4, 0.1, 15.0)
    # 1 and 2 tie at 8 s: 1 (earlier) first; 2 is 10 deg from 1 (not distinct); 4 is 15 deg from 1;
    # 0 is 10 deg from 1; 5 is 0.2 m away; the failure never counts.
    assert [r["eval"] for r in top] == [1, 4, 5]
    assert [r["eval"] for r in distinct_top(rows, "xyz", 4, 0.1, 15.0)] == [1, 5]
    assert [r["eval"] for r in distinct_top(rows, "xyz", 1)] == [1]


# ---- robustness ------------------------------------------------------------------------------------------
def test_the_robustness_dict_is_consistent(solved):
    for p in run_json(solved)["placements"]:
        rob = p["robustness"]
        assert rob["samples"] == 3 and 0 <= rob["feasible"] <= 3
        assert rob["feasible_share"] == rob["feasible"] / 3 and rob["unchanged_share"] == rob["unchanged_survived"] / 3
        assert rob["position_error_m"] == 0.01 and rob["angle_error_deg"] == 1.0 and rob["seed"] == 0
        assert rob["unchanged_margin_m"] == 0.0 and rob["cpu_s"] > 0
        if rob["feasible"]:
            assert rob["cost_median_s"] <= rob["cost_p90_s"] <= rob["cost_worst_s"]
        else:
            assert rob["cost_median_s"] is rob["cost_p90_s"] is rob["cost_worst_s"] is None
        failed = 3 - rob["unchanged_survived"]
        assert all(0 < n <= failed for n in rob["unchanged_failures"].values())
        assert (failed == 0) == (not rob["unchanged_failures"])
        # A 1 cm error moves the TCP beyond the goals' 1 mm tolerance: the unchanged trajectory misses,
        # by at least the smallest position error's effect and at most what a 1 cm shift plus a 1 deg
        # turn (each axis) at the arm's reach can do.
        assert rob["unchanged_failures"].get("goal") == 3
        assert 1.0 < rob["unchanged_goal_miss_median_mm"] <= rob["unchanged_goal_miss_worst_mm"]
        assert rob["unchanged_goal_miss_worst_mm"] < 1e3 * (0.01 * math.sqrt(3) + math.radians(1.0) * math.sqrt(3) * 1.5)


def test_zero_mounting_error_keeps_a_valid_solution_feasible_and_its_trajectory_working(solved, task, solver):
    sol = load_solution(solved / "solution.json")
    rob = robustness(task, sol, solver, samples=3, position_error=0.0, angle_error=0.0, seed=5)
    assert rob["feasible_share"] == 1.0 and rob["unchanged_share"] == 1.0 and rob["unchanged_failures"] == {}
    assert rob["unchanged_goal_miss_worst_mm"] <= math.sqrt(3) + 1e-9  # inside the ±1 mm per axis, as validated
    assert abs(rob["cost_worst_s"] - sol.cost) <= 1e-6 and abs(rob["cost_median_s"] - sol.cost) <= 1e-6


def test_mounting_errors_are_seeded_bounded_and_applied_at_the_base_origin():
    X_WB = RigidTransform(RigidTransform(np.array([0.3, -0.2, 0.1])).rotation(), [0.3, -0.2, 0.1])
    errors = MountingError(0.01, 1.0).offsets(50, 7)
    assert all(np.abs(e.translation()).max() <= 0.01 for e in errors)
    assert all(e.rotation().ToAngleAxis().angle() <= math.radians(1.0) * math.sqrt(3) + 1e-12 for e in errors)
    again = MountingError(0.01, 1.0).offsets(50, 7)
    assert all(np.array_equal(a.GetAsMatrix4(), b.GetAsMatrix4()) for a, b in zip(errors, again))
    X = perturb(X_WB, errors[0])
    assert np.allclose(X.translation() - X_WB.translation(), errors[0].translation())
    assert np.allclose(X.rotation().matrix(), errors[0].rotation().matrix() @ X_WB.rotation().matrix())
    # Common random numbers: the same pattern at every size, none at size 0.
    half = MountingError(0.005, 0.5).offsets(50, 7)
    assert np.allclose(half[3].translation(), 0.5 * errors[3].translation())
    assert all(np.allclose(e.GetAsMatrix4(), np.eye(4)) for e in MountingError(0.0, 0.0).offsets(5, 7))


def test_validate_can_leave_the_base_box_out_and_only_it(solved, task):
    sol = load_solution(solved / "solution.json")
    outside = replace(sol, X_WB=RigidTransform(sol.X_WB.rotation(), sol.X_WB.translation() + [0.0, 0.0, 5.0]))
    boxed = validate(task, outside, margin=0.0)
    assert any(r.startswith("base:") for r in boxed.reasons)
    unboxed = validate(task, outside, margin=0.0, check_base_box=False)
    assert not any(r.startswith("base:") for r in unboxed.reasons)
    assert any(r.startswith("goal") for r in unboxed.reasons)  # 5 m up: no goal reached
    assert validate(task, sol, check_base_box=False).valid


# ---- the robust objective ------------------------------------------------------------------------------------
def test_the_robust_score_is_the_cycle_time_plus_the_failed_share_of_the_penalty(solved, task, solver):
    sol = load_solution(solved / "solution.json")
    plain = solver.evaluate(sol.X_WB)
    for settings in (RobustSettings(probes=3, penalty_s=5.0), RobustSettings(probes=4, penalty_s=4.0,
                                                                             position_error_m=1.5, angle_error_deg=20.0)):
        res = RobustObjective(solver, settings).evaluate(sol.X_WB)
        assert res.success and res.cost == plain.cost and res.objective == res.score >= res.cost
        failed = (res.score - res.cost) / settings.penalty_s * settings.probes
        assert abs(failed - round(failed)) < 1e-9 and 0 <= round(failed) <= settings.probes
    # up to 1.5 m and 20 deg off: some probe fails (seeded, so always the same probes)
    assert res.score > res.cost
    failure = RobustObjective(solver).evaluate(RigidTransform([0.0, 0.0, 50.0]))
    assert not failure.success and failure.score is None and failure.objective == failure.cost


def test_sgd_runs_with_the_robust_objective_and_sees_its_score(task):
    from drake_bpo.run.run_config import RunConfig
    from drake_bpo.run.task_run import solve_task

    config = RunConfig(optimizer="sgd", budget_s=4.0, seed=1, objective="robust", robust=RobustSettings(probes=2))
    result, solver = solve_task(task, config, quiet=True)
    assert isinstance(solver, TaskSolver) and result.trace
    for r in result.trace:
        assert r["score"] >= r["cost"] if r["success"] else r["score"] == r["cost"]
    if result.success:
        best = min(r["score"] for r in result.trace if r["success"])
        assert result.best.objective == best and result.best.cost <= best
        assert result.best.to_solution(solver).cost == result.best.cost


# ---- the command line --------------------------------------------------------------------------------------
def test_robustness_command_reproduces_solves_figures(solved):
    proc = cli("robustness", TASK, solved / "solution.json", "--samples", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    rob = json.loads(proc.stdout)
    nominal = run_json(solved)["placements"][0]["robustness"]
    assert {k: v for k, v in rob.items() if k != "cpu_s"} == {k: v for k, v in nominal.items() if k != "cpu_s"}
    text = cli("robustness", TASK, solved / "solution_2.json", "--samples", "2")
    assert text.returncode == 0 and "re-planned feasible" in text.stdout and "unchanged trajectory" in text.stdout


def _clean_error(proc, code: int, *words: str) -> None:
    text = proc.stdout + proc.stderr
    assert proc.returncode == code and "Traceback" not in text, text
    assert all(w in proc.stderr for w in words), proc.stderr
    assert len([l for l in proc.stderr.splitlines() if ": error:" in l]) == 1, proc.stderr


def test_robustness_command_errors_name_the_file_and_field(solved, tmp_path):
    _clean_error(cli("robustness", TASK, tmp_path / "missing.json"), 1, "missing.json")
    _clean_error(cli("robustness", TASK, solved / "solution.json", "--position-error", "-0.01"), 2, "--position-error")
    _clean_error(cli("robustness", TASK, solved / "solution.json", "--samples", "0"), 2, "--samples")
    other = json.loads((solved / "solution.json").read_text())
    other["taskID"] = "another/task"
    (tmp_path / "other.json").write_text(json.dumps(other))
    _clean_error(cli("robustness", TASK, tmp_path / "other.json"), 1, "other.json", "taskID")
    _clean_error(cli("solve", TASK, "--budget", "1", "--position-error", "-1", "--out", tmp_path / "x"), 2,
                 "--position-error")
    _clean_error(cli("solve", TASK, "--budget", "1", "--top", "0", "--out", tmp_path / "y"), 2, "--top")
