"""The study scripts' own code paths on the bundled example task (real solver, tiny budgets).

The figures of these scripts are measured by running them; these tests only keep them runnable and their
bookkeeping right when the library under them changes."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd

from drake_bpo.model.generate import example_task_path
from tests.conftest import SIMPLE, needs_bpo24

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "studies"))


def test_profile_first_success_runs_on_the_example_task():
    from profile_first_success import profile_one

    row = profile_one(str(example_task_path()), "random", "xyz", 1, 20.0)
    assert row["evals"] >= 1
    assert math.isfinite(row["first"]) and row["first"] >= row["scene"]
    assert row["ik"] > 0 and row["motion"] > 0


def test_bench_optimizers_counts_evaluations_to_the_first_success(tmp_path):
    out = tmp_path / "bench"
    proc = subprocess.run([sys.executable, str(ROOT / "studies" / "bench_optimizers.py"), "--tasks",
                           str(example_task_path()), "--optimizers", "random", "--spaces", "xyz", "--budget", "2",
                           "--out", str(out), "--no-progress"], capture_output=True, text=True, timeout=300)
    assert "evals to 1st" in proc.stdout, proc.stdout + proc.stderr
    summary = pd.read_csv(out / "summary.csv")
    from bench_optimizers import first_success_evals

    from drake_bpo.study.runner import load_evaluations

    ev = load_evaluations(out)
    counts = first_success_evals(ev)
    assert len(counts) == 1
    (run_id, n), = counts.items()
    flags = ev["success"].astype(str).str.lower().eq("true").tolist()
    expected = flags.index(True) + 1 if True in flags else math.inf
    assert n == expected
    assert summary["median_first_success_evals"].iloc[0] == n


def test_bench_verdicts_reads_solutions_and_finds_their_tasks(tmp_path):
    from bench_verdicts import solution_files, task_file_for, verdicts

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "solve", "--optimizer", "random", "--budget", "2",
                           "--seed", "3", "--top", "1", "--robust-samples", "0", "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    files = solution_files([str(tmp_path)])
    assert files == [out / "solution.json"]
    (row,) = verdicts(files)
    assert task_file_for(row["task"]) == example_task_path()
    assert row["valid"] is True and row["valid_contact"] is True, row


def test_bench_placements_runs_resumes_and_prints_its_figures(tmp_path):
    out = tmp_path / "placements"
    cmd = [sys.executable, str(ROOT / "studies" / "bench_placements.py"), "--tasks", str(example_task_path()),
           "--optimizers", "random", "--budget", "2", "--samples", "2", "--out", str(out)]
    proc = subprocess.run([*cmd, "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    for objective in ("plain", "robust"):
        run = json.loads((out / f"tasks-simple_0-random-{objective}" / "run.json").read_text())
        assert run["objective"] == objective and run["success"], run
        assert run["placements"][0]["robustness"]["samples"] == 2
    assert "alternatives (K=3, plain): solved 1/1" in proc.stdout, proc.stdout
    assert "feasible share median" in proc.stdout and "CPU per evaluation" in proc.stdout, proc.stdout
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and again.stdout.count("skip ") == 2, again.stdout + again.stderr
    bad = subprocess.run([*cmd, "--workers", "0"], capture_output=True, text=True, timeout=600)
    assert bad.returncode == 2 and "--workers must be at least 1" in bad.stderr, bad.stdout + bad.stderr


@needs_bpo24
def test_motion_failures_replays_bench_solvers_draws():
    """One draw per row, tasks in CSV order, each from its own basePlacement box: the bases
    bench_solver evaluated."""
    import numpy as np

    from drake_bpo.model.task import load_task
    from motion_failures import replay_bases, success_sample

    df = pd.DataFrame({"task": [0, 0, 1], "sample": [0, 1, 0], "stage": ["done", "motion", "done"],
                       "motion": ["straight:3", None, "straight:2;via:1"]})
    rng = np.random.default_rng(2024)
    expected = []
    for t, n in ((0, 2), (1, 1)):
        lo, hi = load_task(SIMPLE / f"{t}.json").base.position_bounds()
        expected += [rng.uniform(lo, hi) for _ in range(n)]
    np.testing.assert_array_equal(np.array(replay_bases(df)), np.array(expected))
    assert list(success_sample(df, 2).index) == [0, 2]  # one repaired success, one straight


def test_bench_robot_runs_both_robots_and_prints_its_figures(tmp_path):
    from drake_bpo.model.urdf_robot import example_robots

    if example_robots() is None:
        import pytest

        pytest.skip("example-robot-data is not installed (the optional test dependency: pip install -e '.[robots]')")
    out = tmp_path / "robot"
    cmd = [sys.executable, str(ROOT / "studies" / "bench_robot.py"), "--tasks", str(example_task_path()),
           "--optimizer", "random", "--space", "xyz", "--budget", "2", "--workers", "1", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    table = pd.read_csv(out / "bench_robot.csv")
    assert list(table.robot) == ["modular", "ur10_robot.urdf"]
    assert (table.tasks == 1).all() and table.feasible.between(0, 1).all()
    records = sorted((out / "runs").glob("*/result.json"))
    assert sorted(json.loads(r.read_text())["robot"] for r in records) == ["", "ur10_robot.urdf"]
    assert "median eval CPU [s]" in proc.stdout and "ur10_robot.urdf" in proc.stdout
    stamps = [r.stat().st_mtime_ns for r in records]
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)  # resumes: nothing to run
    assert again.returncode == 0 and [r.stat().st_mtime_ns for r in records] == stamps, again.stdout + again.stderr
