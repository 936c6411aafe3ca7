"""Hyperparameter tuning: the study's search spaces, a tiny real tuning run on the bundled examples
(SQLite study, best YAML read back by load_params, a second run adding to the same study), the
median pruner wired to the running mean, and the ``drake-bpo tune`` command."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from drake_bpo.model.generate import example_task_path
from drake_bpo.optimizers.bo import ACQ_OPTIMIZERS as BO_ACQ_OPTIMIZERS
from drake_bpo.optimizers.bo import ASK_STRATEGIES as BO_ASK_STRATEGIES
from drake_bpo.optimizers.bo import INITIAL_POINT_GENERATORS as BO_INITIAL_POINT_GENERATORS
from drake_bpo.study.tune import SolveEvaluator, TaskScore, search_space, task_solver, tune, tuning_config

GA_CROSSOVER = ("single_point", "two_points")  # the study's choices

optuna = pytest.importorskip("optuna")

TASKS = [example_task_path("simple_0"), example_task_path("simple_1")]


def sampled(optimizer: str, n: int, seed: int = 0) -> list[dict]:
    """n hyperparameter sets of ``optimizer`` drawn by a real Optuna trial (random sampler)."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    out = []
    for _ in range(n):
        trial = study.ask()
        out.append(search_space(optimizer, trial))
        study.tell(trial, 0.0)
    return out


# ---- search spaces -------------------------------------------------------------------------------------
def test_ga_space_ranges_and_dependent_bounds():
    for p in sampled("ga", 300):
        assert set(p) == {"population_size", "num_parents_mating", "num_generations", "mutation_probability",
                          "crossover_type", "keep_elitism", "keep_parents"}
        assert 5 <= p["population_size"] <= 50
        assert 1 <= p["num_parents_mating"] <= p["population_size"]
        assert 10 <= p["num_generations"] <= 400
        assert 0.005 <= p["mutation_probability"] <= 0.3
        assert p["crossover_type"] in GA_CROSSOVER
        assert 1 <= p["keep_elitism"] <= 5
        assert -1 <= p["keep_parents"] <= p["num_parents_mating"]
        assert all(isinstance(p[k], int) for k in ("population_size", "num_parents_mating", "num_generations",
                                                   "keep_elitism", "keep_parents"))


def test_bo_space_ranges_and_conditionals():
    seen = set()
    for p in sampled("bo", 300):
        acq = p["acq_func"]
        seen.add(acq)
        assert acq in ("EI", "LCB", "PI", "gp_hedge", "EIps", "PIps")
        assert ("kappa" in p) == (acq == "LCB")
        assert ("xi" in p) == (acq in ("EI", "PI", "EIps", "PIps"))
        if "kappa" in p:
            assert 1.5 <= p["kappa"] <= 2.5
        if "xi" in p:
            assert 1e-4 <= p["xi"] <= 1e-1
        assert 5 <= p["n_initial_points"] <= 100
        assert p["initial_point_generator"] in BO_INITIAL_POINT_GENERATORS
        assert p["ask_strategy"] in BO_ASK_STRATEGIES
        assert ("batch_size" in p) == (p["ask_strategy"] != "default")
        if "batch_size" in p:
            assert 2 <= p["batch_size"] <= 50
        assert p["acq_optimizer"] in BO_ACQ_OPTIMIZERS
    assert {"EI", "LCB", "PI", "gp_hedge"} <= seen

    fixed = search_space("bo", optuna.trial.FixedTrial({
        "acq_func": "gp_hedge", "n_initial_points": 31, "initial_point_generator": "hammersly",
        "ask_strategy": "default", "acq_optimizer": "sampling"}))
    assert fixed == {"acq_func": "gp_hedge", "n_initial_points": 31, "initial_point_generator": "hammersly",
                     "ask_strategy": "default", "acq_optimizer": "sampling"}


def test_sgd_space_ranges_and_betas_below_one():
    for p in sampled("sgd", 300):
        assert set(p) == {"lr", "beta1", "beta2", "local_ik_iter", "local_opt_steps"}
        assert 1e-5 <= p["lr"] <= 1.0
        for b in ("beta1", "beta2"):
            assert 0.0 <= p[b] <= 1.0 - 1e-5 + 1e-12 and p[b] < 1.0
        assert 1 <= p["local_ik_iter"] <= 1000 and isinstance(p["local_ik_iter"], int)
        assert 1 <= p["local_opt_steps"] <= 1000 and isinstance(p["local_opt_steps"], int)
    # the bounds of 1 - beta: beta = 0 and beta = 1 - 1e-5
    edge = search_space("sgd", optuna.trial.FixedTrial({"lr": 1.0, "one_minus_beta1": 1.0, "one_minus_beta2": 1e-5,
                                                        "local_ik_iter": 1, "local_opt_steps": 1000}))
    assert edge["beta1"] == 0.0 and 0.0 < 1.0 - edge["beta2"] <= 1.0001e-5


def test_tpe_and_cmaes_spaces():
    seen = set()
    for p in sampled("tpe", 200):
        assert set(p) == {"n_startup_trials", "multivariate"}
        assert 1 <= p["n_startup_trials"] <= 100 and isinstance(p["n_startup_trials"], int)
        seen.add(p["multivariate"])
    assert seen == {False, True}
    for p in sampled("cmaes", 200):
        assert set(p) == {"sigma0", "population_size"}
        assert 0.02 <= p["sigma0"] <= 0.5
        assert 4 <= p["population_size"] <= 64 and isinstance(p["population_size"], int)


def test_unknown_optimizer_has_no_space():
    with pytest.raises(ValueError, match="tunable"):
        search_space("random", optuna.trial.FixedTrial({}))


@pytest.fixture(scope="module")
def space_and_solver():
    from drake_bpo.model.space import make_space

    task, solver = task_solver(TASKS[0], tuning_config("random", "xyz", 0.3, 20.0, 1))
    return make_space("xyz", task), solver


@pytest.mark.filterwarnings("ignore:The balance properties of Sobol")
@pytest.mark.parametrize("optimizer", ["ga", "bo", "sgd", "tpe", "cmaes"])
def test_every_sampled_set_is_accepted_by_the_optimizer(optimizer, space_and_solver):
    from drake_bpo.optimizers.base import Evaluation, make_optimizer, optimizer_class

    space, solver = space_and_solver
    known = set(optimizer_class(optimizer).defaults)
    for i, params in enumerate(sampled(optimizer, 25, seed=7)):
        assert set(params) <= known, f"{optimizer}: {sorted(set(params) - known)} are not hyperparameters"
        opt = make_optimizer(optimizer, space, seed=i, kinematics=solver.kinematics, **params)
        # and one ask/tell, where that is cheap: not an Adam descent (up to 10^6 IK steps at the upper
        # bounds), nor a constant-liar batch larger than BO's initial points (a GP fit per point)
        cheap = optimizer in ("ga", "tpe", "cmaes") or (optimizer == "bo" and
                                                         params.get("batch_size", 1) <= params["n_initial_points"])
        if cheap:
            x = space.clip(opt.ask())
            opt.tell(x, Evaluation(20.0, False))
        opt.close()


# ---- a tiny real tuning run ----------------------------------------------------------------------------
def test_tiny_sgd_tuning_end_to_end(tmp_path):
    from drake_bpo.run.config import load_params

    storage = f"sqlite:///{tmp_path / 'study.db'}"
    study = tune("sgd", TASKS, trials=3, budget_s=1.0, storage=storage, study_name="tiny", seed=3, out_dir=tmp_path)
    assert len(study.trials) == 3
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    assert done, [t.state for t in study.trials]
    for t in done:
        a = t.user_attrs
        assert a["tasks_done"] == 2 and len(a["costs"]) == 2
        assert math.isclose(t.value, sum(a["costs"]) / 2) and math.isclose(a["mean_cost"], t.value)
        assert 0.0 <= a["success_rate"] <= 1.0
        assert all(0.0 < c <= 20.0 for c in a["costs"])
        assert a["cpu_s"] >= a["run_cpu_s"] > 1.5  # two runs of a 1 s budget each
        assert t.intermediate_values.keys() == {0, 1}
        assert math.isclose(t.intermediate_values[0], a["costs"][0])

    yaml_path = tmp_path / "best_sgd.yaml"
    assert yaml_path.is_file()
    best = study.best_trial
    params = load_params(yaml_path, "sgd")
    assert params == best.user_attrs["params"]
    assert params == search_space("sgd", optuna.trial.FixedTrial(best.params))
    import yaml

    data = yaml.safe_load(yaml_path.read_text())
    assert data["optimizer"] == "sgd" and data["study_name"] == "tiny"
    assert data["best_value_s"] == pytest.approx(best.value) and data["n_trials"] == 3
    assert data["budget_s"] == 1.0 and data["tasks"] == [str(p) for p in TASKS]
    with pytest.raises(Exception, match="not 'ga'"):
        load_params(yaml_path, "ga")

    # the same storage and name: the trials add to the same study
    again = tune("sgd", TASKS, trials=1, budget_s=1.0, storage=storage, study_name="tiny", seed=3, out_dir=tmp_path)
    assert len(again.trials) == 4 and again.trials[0].params == study.trials[0].params
    assert optuna.study.get_all_study_names(storage) == ["tiny"]
    assert yaml.safe_load(yaml_path.read_text())["n_trials"] == 4


def test_the_evaluator_shares_one_solver_and_its_trials_do_not_depend_on_each_other():
    task, solver = task_solver(TASKS[1], tuning_config("random", "xyz", 0.3, 20.0, 5))
    assert task_solver(TASKS[1], tuning_config("ga", "xyz", 1.0, 20.0, 9))[1] is solver  # built once per process
    first = SolveEvaluator("random", "xyz", 0.3, 20.0, seed=5)
    score = first(TASKS[1], {})
    SolveEvaluator("random", "xyz", 0.3, 20.0, seed=9)(TASKS[1], {})  # another trial in between
    again = first(TASKS[1], {})
    assert again.cost == score.cost or again.evaluations != score.evaluations  # CPU budgets cut differently
    assert isinstance(score, TaskScore) and score.evaluations >= 1 and 0.3 <= score.cpu_s < 2.0


def test_a_study_of_another_configuration_is_refused(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    tune("sgd", TASKS, trials=1, budget_s=1.0, storage=storage, study_name="s", out_dir=tmp_path,
         evaluate=lambda path, params: 5.0)
    with pytest.raises(Exception, match="failure_cost"):
        tune("sgd", TASKS, trials=1, budget_s=1.0, failure_cost=50.0, storage=storage, study_name="s",
             out_dir=tmp_path, evaluate=lambda path, params: 5.0)


# ---- pruning -------------------------------------------------------------------------------------------
def test_the_median_pruner_stops_a_clearly_worse_trial_on_the_running_mean(tmp_path):
    tasks = []
    for i in range(4):  # the fake evaluation never opens them; tune only digests their contents
        tasks.append(tmp_path / f"task_{i}.json")
        tasks[-1].write_text("{}")
    calls: list[tuple[int, str]] = []

    def evaluate(path: Path, params: dict) -> TaskScore:
        trial_no = min(len(calls) // len(tasks), 5)
        calls.append((trial_no, path.name))
        if trial_no < 5:  # five good trials: 6, 10, 8, 8 s on the four tasks
            return TaskScore([6.0, 10.0, 8.0, 8.0][int(path.stem[-1])], True, 0.1, 3)
        return TaskScore(20.0, False, 0.1, 3)  # then one that fails everything

    study = tune("sgd", tasks, trials=6, budget_s=1.0, storage=f"sqlite:///{tmp_path / 'p.db'}", study_name="p",
                 out_dir=tmp_path, evaluate=evaluate, pruner_startup_trials=5, pruner_warmup_steps=1)
    states = [t.state for t in study.trials]
    assert states[:5] == [optuna.trial.TrialState.COMPLETE] * 5
    assert states[5] == optuna.trial.TrialState.PRUNED
    worse = study.trials[5]
    # reported after each task: the running mean; pruned after the second task (warm-up 1 step)
    assert worse.intermediate_values == {0: 20.0, 1: 20.0}
    assert [c for c in calls if c[0] == 5] == [(5, "task_0.json"), (5, "task_1.json")]
    assert worse.user_attrs["tasks_done"] == 2 and worse.user_attrs["success_rate"] == 0.0
    assert study.trials[0].intermediate_values == {0: 6.0, 1: 8.0, 2: 8.0, 3: 8.0}  # the running mean
    assert study.best_value == 8.0


# ---- the command line ----------------------------------------------------------------------------------
def test_tune_command(tmp_path, capsys):
    from drake_bpo.cli import main

    out = tmp_path / "tune"
    rc = main(["tune", "--optimizer", "sgd", "--tasks", str(TASKS[0]), "--trials", "1", "--budget", "0.5",
               "--out", str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert (out / "optuna.db").is_file() and (out / "best_sgd.yaml").is_file()
    assert "best value" in text and str(out / "best_sgd.yaml") in text and "lr:" in text
    rc = main(["tune", "--optimizer", "sgd", "--tasks", str(TASKS[0]), "--trials", "1", "--budget", "0.5",
               "--failure-cost", "50", "--out", str(out)])
    assert rc == 1 and "another configuration" in capsys.readouterr().err
