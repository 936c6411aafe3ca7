"""Params files: optimizer hyperparameters and the solver's options from one YAML file (drake_bpo.run.config),
and their way into a solve and a benchmark run."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from drake_bpo.run.config import load_params, load_solver_settings, params_for, solver_options
from drake_bpo.errors import InputError
from drake_bpo.model.generate import example_task_path
from drake_bpo.pipeline.solver import SolverOptions


def write(tmp_path, text: str):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_a_solver_section_sets_nested_options_and_leaves_the_hyperparameters_alone(tmp_path):
    path = write(tmp_path, "lr: 0.2\nsolver:\n  timeout: 5\n  motion: {max_repairs: 3, retract_distances: [0.05, 0.1]}\n"
                           "  ik: {flips: false}\n")
    assert load_params(path, "sgd") == {"lr": 0.2}
    settings = load_solver_settings(path)
    options = solver_options(settings, failure_cost=50.0, goal_order="file", precheck=True)
    default = SolverOptions()
    assert options.timeout == 5.0 and isinstance(options.timeout, float)
    assert options.motion.max_repairs == 3 and options.motion.retract_distances == (0.05, 0.1)
    assert options.ik.flips is False and options.ik.starts == default.ik.starts
    assert options.failure_cost == 50.0 and options.goal_order == "file"
    assert options.scene == default.scene  # untouched groups keep their defaults (edge_step_size 0.02)


def test_a_file_without_a_solver_section_gives_the_defaults(tmp_path):
    assert load_solver_settings(write(tmp_path, "lr: 0.2\n")) == {}
    assert load_solver_settings(None) == {}
    assert solver_options({}, failure_cost=20.0) == SolverOptions()


@pytest.mark.parametrize("text,field", [
    ("solver: {motion: {max_repairz: 3}}", "solver.motion.max_repairz"),
    ("solver: {motion: {max_repairs: 2.5}}", "solver.motion.max_repairs"),
    ("solver: {timeout: fast}", "solver.timeout"),
    ("solver: {ik: {flips: 1}}", "solver.ik.flips"),
    ("solver: {motion: {retract_distances: 0.1}}", "solver.motion.retract_distances"),
    ("solver: {failure_cost: 30}", "solver.failure_cost"),
    ("solver: {goal_order: file}", "solver.goal_order"),
    ("solver: {margin: -0.01}", "solver"),
    ("solver: [1, 2]", "solver"),
])
def test_a_bad_solver_option_names_the_file_and_the_field(tmp_path, text, field):
    path = write(tmp_path, text + "\n")
    with pytest.raises(InputError) as err:
        load_solver_settings(path)
    assert err.value.file == str(path) and err.value.field == field


def test_a_keyed_file_gives_each_optimizer_its_own_and_every_run_the_solver_section(tmp_path):
    path = write(tmp_path, "ga: {population_size: 30}\nsgd: {lr: 0.1}\nsolver: {timeout: 4}\n")
    names = ["ga", "sgd", "random"]
    assert params_for(path, "ga", names) == {"population_size": 30}
    assert params_for(path, "random", names) == {}
    assert load_solver_settings(path) == {"timeout": 4}


def test_solver_settings_enter_the_run_id_only_when_given():
    from drake_bpo.study.grid import RunSpec

    task = example_task_path("simple_0")
    plain = RunSpec(task, "random", "xyz", 1, 1.0, 20.0)
    assert plain.run_id == RunSpec(task, "random", "xyz", 1, 1.0, 20.0, solver={}).run_id
    assert plain.run_id != RunSpec(task, "random", "xyz", 1, 1.0, 20.0, solver={"timeout": 4}).run_id


def solve_dummy(out, *extra):
    """``solve`` with the dummy on simple_1, whose nominal base is feasible (one evaluation: no budget race)."""
    done = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "solve", str(example_task_path("simple_1")),
                           "--optimizer", "dummy", "--budget", "20", "--out", str(out), "--top", "1",
                           "--robust-samples", "0", "--no-progress", *extra], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads((out / "run.json").read_text())


def test_solve_records_the_solver_section_and_applies_it(tmp_path):
    from drake_bpo.model.task import load_task

    task = load_task(example_task_path("simple_1"))
    plain = solve_dummy(tmp_path / "plain")
    longer = solve_dummy(tmp_path / "dwell", "--params", str(write(tmp_path, "solver:\n  dwell: 0.3\n")))
    # run.json holds the solver's options whole, in its configuration
    from drake_bpo.pipeline.solver import SolverOptions

    assert plain["config"]["solver"]["dwell"] == SolverOptions().dwell and longer["config"]["solver"]["dwell"] == 0.3
    assert {k: v for k, v in longer["config"]["solver"].items() if k != "dwell"} == \
        {k: v for k, v in plain["config"]["solver"].items() if k != "dwell"}
    # the same base and tour, each goal's dwell 0.2 s longer (the cycle is aligned to the task's time step)
    assert longer["base_params"] == plain["base_params"]
    extra = longer["best_cost_s"] - plain["best_cost_s"]
    assert abs(extra - 0.2 * len(task.goals)) <= task.time_step + 1e-9
