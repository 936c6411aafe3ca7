"""Every result reproduces from its own files (drake_bpo.run.run_config): ``evaluate --base-of`` and
``robustness`` re-evaluate a solution with its run's settings and robot, ``solve --config`` reruns a run,
benchmark and tuning records carry the same configuration, and each names the versions that made it.
Real runs of the real CLI, each in a fresh process. Costs in s."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from drake_bpo.model.generate import example_task_path

#: how closely a re-evaluation in another process must give a solution's cost [s]
REPRODUCE_S = 1e-6


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *map(str, args)], capture_output=True, text=True)


def params_file(folder: Path, text: str) -> Path:
    path = folder / "params.yaml"
    path.write_text(text)
    return path


def solve(out: Path, *extra, task: str = "simple_1", optimizer: tuple[str, ...] = ("--optimizer", "dummy")) -> dict:
    """``solve`` (default: the dummy on simple_1, whose nominal base is feasible: one evaluation), no
    alternatives, no robustness check; returns run.json."""
    done = cli("solve", example_task_path(task), *optimizer, "--budget", "120", "--out", out,
               "--top", "1", "--robust-samples", "0", "--no-progress", *extra)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "run.json").read_text())


def evaluate_json(*args, task: str = "simple_1") -> tuple[dict, str]:
    done = cli("evaluate", example_task_path(task), *args, "--json")
    assert done.returncode in (0, 1) and "Traceback" not in done.stderr, done.stderr
    return json.loads(done.stdout), done.stderr


@pytest.fixture(scope="module")
def exported_arm(tmp_path_factory) -> tuple[Path, Path]:
    """The modular robot exported as a plain URDF and its limits file: a ``--robot`` arm that needs no
    optional package."""
    folder = tmp_path_factory.mktemp("arm")
    urdf = folder / "arm.urdf"
    done = cli("robot", "--urdf", urdf)
    assert done.returncode == 0, done.stderr
    return urdf, folder / "arm.limits.yaml"


OPTION_SETS = {
    # the issue's: random search, seed 3, on the bundled example, no repairs and fewer IK flips (main
    # re-evaluated its 11.040 s as 10.900 s with the default options); Drake's IK instead of the closed
    # form, whose postures do not depend on the flips; the search without the polish, as the issue ran it
    "repairs_and_flips": ("simple_0", ("--optimizer", "random", "--seed", "3", "--max-evals", "30"),
                          "solver:\n  motion: {max_repairs: 0}\n  ik: {analytic: false, flip_solves: 2}\n",
                          ["--polish", "0"]),
    # the robust objective, the file's goal order, another failure cost, longer dwells
    "robust": ("simple_1", ("--optimizer", "dummy"), "solver:\n  timeout: 8.0\n  dwell: 0.2\n",
               ["--objective", "robust", "--robust-probes", "2", "--goal-order", "file", "--failure-cost", "30"]),
}


@pytest.mark.parametrize("name", sorted(OPTION_SETS))
def test_evaluate_base_of_reproduces_a_cost_made_with_other_solver_options(name, tmp_path):
    task, optimizer, text, flags = OPTION_SETS[name]
    run = solve(tmp_path / "run", "--params", params_file(tmp_path, text), *flags, task=task, optimizer=optimizer)
    solution = tmp_path / "run" / "solution.json"
    again, said = evaluate_json("--base-of", solution, task=task)
    assert abs(again["cost_s"] - run["best_cost_s"]) <= REPRODUCE_S
    assert "with the settings and robot of" in said and str(solution) in said
    # the defaults give another cost: the settings are what reproduces it
    xyz = [str(v) for v in run["base_params"]]
    plain, _ = evaluate_json("--base", *xyz, task=task)
    assert abs(plain["cost_s"] - run["best_cost_s"]) > 1e-3


def test_evaluate_base_of_reproduces_a_urdf_arms_cost_without_robot(tmp_path, exported_arm):
    urdf, limits = exported_arm
    run = solve(tmp_path / "run", "--robot", urdf, "--limits", limits,
                "--params", params_file(tmp_path, "solver:\n  margin_slack: 0.003\n  dwell: 0.15\n"))
    assert run["config"]["robot"]["urdf"] == str(urdf.resolve()) and run["config"]["robot"]["urdf_sha256"]
    solution = tmp_path / "run" / "solution.json"
    again, said = evaluate_json("--base-of", solution)  # no --robot: the solution's own
    assert abs(again["cost_s"] - run["best_cost_s"]) <= REPRODUCE_S and "arm.urdf" in said
    # the solution's settings are its own: flags that would change them are refused, not mixed in
    refused = cli("evaluate", example_task_path("simple_1"), "--base-of", solution, "--robot", urdf)
    assert refused.returncode == 2 and "--robot" in refused.stderr and "Traceback" not in refused.stderr
    # a URDF that changed since the run is refused, naming the field
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")
    try:
        changed = cli("evaluate", example_task_path("simple_1"), "--base-of", solution)
        assert changed.returncode == 1 and f"{solution}: drakeBpoConfig.robot.urdf_sha256" in changed.stderr
        assert "has changed" in changed.stderr and "Traceback" not in changed.stderr
    finally:
        urdf.write_text(urdf.read_text().replace("\n<!-- edited -->\n", ""))


def test_robustness_uses_the_solutions_settings_and_says_so(tmp_path):
    solve(tmp_path / "run", "--params", params_file(tmp_path, "solver:\n  dwell: 0.25\n"))
    solution = tmp_path / "run" / "solution.json"
    done = cli("robustness", example_task_path("simple_1"), solution, "--samples", "2", "--json")
    assert done.returncode == 0, done.stderr
    assert "with the settings and robot of" in done.stderr and json.loads(done.stdout)["samples"] == 2
    refused = cli("robustness", example_task_path("simple_1"), solution, "--failure-cost", "30")
    assert refused.returncode == 2 and "--failure-cost" in refused.stderr


def test_a_params_section_the_command_cannot_use_is_an_error(tmp_path):
    hyper = params_file(tmp_path, "lr: 0.1\nsolver: {dwell: 0.2}\n")
    done = cli("evaluate", example_task_path("simple_1"), "--base", "0", "0", "0", "--params", hyper)
    assert done.returncode == 1 and "params.yaml: lr:" in done.stderr and "only a solver: section" in done.stderr
    # a solver: section alone applies
    solver_only = params_file(tmp_path, "solver: {dwell: 0.2}\n")
    base = [str(v) for v in solve(tmp_path / "run")["base_params"]]
    plain, _ = evaluate_json("--base", *base)
    slower, _ = evaluate_json("--base", *base, "--params", solver_only)
    assert slower["cost_s"] > plain["cost_s"] + 0.1


def _trace(folder: Path) -> list[dict]:
    """trace.csv without the columns that measure time."""
    with open(folder / "trace.csv", newline="") as fh:
        return [{k: v for k, v in row.items() if k not in ("cpu_time", "wall_time")} for row in csv.DictReader(fh)]


def test_solve_config_reruns_a_run_row_for_row(tmp_path):
    """A random search counted in evaluations, with a solver section and the robust objective: its
    run.json reruns it, in another folder, to the same trace."""
    first = tmp_path / "first"
    done = cli("solve", example_task_path("simple_0"), "--optimizer", "cmaes", "--seed", "4", "--budget", "300",
               "--max-evals", "12", "--out", first, "--top", "2", "--robust-samples", "0", "--no-progress",
               "--params", params_file(tmp_path, "sigma0: 0.3\nsolver: {dwell: 0.2, motion: {max_repairs: 2}}\n"))
    assert done.returncode in (0, 1), done.stderr
    run = json.loads((first / "run.json").read_text())
    assert run["evaluations"] == 12 and run["stopped"] == "max_evals" and run["config"]["max_evals"] == 12
    again = tmp_path / "again"
    rerun = cli("solve", "--config", first / "run.json", "--out", again, "--no-progress")
    assert rerun.returncode == done.returncode, rerun.stderr
    assert "the run configuration of" in rerun.stderr
    assert json.loads((again / "run.json").read_text())["config"] == run["config"]
    rows = _trace(first)
    assert len(rows) == 12 and _trace(again) == rows
    # fewer evaluations: the same first rows, up to where the polish takes its share of the five
    fewer = cli("solve", "--config", first / "run.json", "--out", tmp_path / "fewer", "--max-evals", "5",
                "--no-progress")
    assert fewer.returncode in (0, 1), fewer.stderr
    from drake_bpo.run.run_config import PolishSettings

    searched = PolishSettings(share=run["config"]["polish"]["share"]).search_evals(5)
    assert [r["phase"] for r in rows[:searched]] == ["search"] * searched
    assert _trace(tmp_path / "fewer")[:searched] == rows[:searched] and len(_trace(tmp_path / "fewer")) == 5
    # another setting beside --config is refused, naming it
    clash = cli("solve", "--config", first / "run.json", "--out", tmp_path / "clash", "--seed", "5")
    assert clash.returncode == 2 and "--seed" in clash.stderr and not (tmp_path / "clash" / "run.json").exists()


def test_a_bad_configuration_names_the_file_and_the_field(tmp_path):
    run = solve(tmp_path / "run")
    data = json.loads((tmp_path / "run" / "run.json").read_text())
    data["config"]["solver"]["motion"]["max_repairz"] = 3
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    done = cli("solve", "--config", bad, "--out", tmp_path / "x")
    assert done.returncode == 1 and f"{bad}: config.solver.motion.max_repairz: unknown setting" in done.stderr
    data["config"] = {**run["config"], "budget_s": -1}
    bad.write_text(json.dumps(data))
    done = cli("solve", "--config", bad, "--out", tmp_path / "x")
    assert done.returncode == 1 and f"{bad}: config.budget_s:" in done.stderr and "Traceback" not in done.stderr


def test_run_json_and_a_benchmark_record_carry_the_configuration_and_the_versions(tmp_path):
    from importlib import metadata

    from drake_bpo.run.run_config import load_run_config, versions
    from drake_bpo.study.grid import RunSpec
    from drake_bpo.study.records import run_dir, run_one

    run = solve(tmp_path / "solve")
    for name in ("drake", "numpy", "scipy", "optuna", "scikit-optimize", "pygad", "drake_bpo"):
        assert run["versions"][name] == metadata.version(name)
    assert "eaik" in run["versions"] and "drake_bpo_commit" in run["versions"]
    root = Path(__file__).resolve().parents[1]
    if (root / ".git").exists():
        head = subprocess.run(["git", "-C", root, "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
        assert run["versions"]["drake_bpo_commit"].startswith(head)
    spec = RunSpec(example_task_path("simple_1"), "dummy", "xyz", 1, 20.0, 20.0, solver={"dwell": 0.2},
                   goal_order="file")
    rec = run_one(spec, tmp_path / "bench")
    assert rec["status"] == "ok" and json.loads(rec["versions"]) == versions()
    folder = run_dir(tmp_path / "bench", spec.run_id)
    config = load_run_config(folder / "result.json")
    assert config == spec.config() and config.solver.dwell == 0.2 and config.solver.goal_order == "file"
    assert load_run_config(folder / "solution.json") == config  # the solution carries it too
    # the benchmark run's solution re-evaluates to its cost in a fresh process
    again, _ = evaluate_json("--base-of", folder / "solution.json")
    assert abs(again["cost_s"] - rec["best_cost"]) <= REPRODUCE_S
