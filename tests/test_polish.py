"""The polish stage (drake_bpo.optimizers.polish) on real solver runs: off, it leaves the optimizer's run as
it was, row for row; on, it starts where its share says, asks near the incumbent and only ever replaces
the incumbent by a better base."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from drake_bpo.model.generate import example_task_path
from drake_bpo.optimizers.base import Budget, make_optimizer, run
from drake_bpo.optimizers.polish import Polisher
from drake_bpo.run.run_config import PolishSettings, RunConfig, run_config_from_json
from drake_bpo.pipeline.solver import TaskSolver
from drake_bpo.model.space import make_space
from drake_bpo.model.task import load_task

#: the columns of a trace row that do not depend on the machine's speed
SAME = ("eval", "cost", "success", "stage", "reason", "params", "best_cost", "score")


@pytest.fixture(scope="module")
def solver():
    return TaskSolver(load_task(example_task_path("simple_1")))


def _run(solver, optimizer: str, max_evals: int, polish=None, seed: int = 4):
    space = make_space("xyz", solver.task)
    opt = make_optimizer(optimizer, space, seed, solver.kinematics)
    try:  # counted in evaluations: a budget far beyond what they take
        return run(opt, solver, Budget(600.0), max_evals=max_evals, polish=polish)
    finally:
        opt.close()


def _same(rows):
    return [tuple(json.dumps(r[c]) for c in SAME) for r in rows]


@pytest.mark.parametrize("optimizer", ["random", "ga"])
def test_without_the_polish_the_trace_is_the_plain_optimizers(solver, optimizer):
    plain = _run(solver, optimizer, 24)
    off = _run(solver, optimizer, 24, PolishSettings(share=0.0))
    assert _same(off.trace) == _same(plain.trace) and len(plain.trace) == 24
    assert {r["phase"] for r in off.trace} == {"search"}
    assert off.best_cost == plain.best_cost


def test_the_polish_starts_at_its_share_and_only_improves_the_incumbent(solver):
    n, share = 40, 0.5
    plain = _run(solver, "random", n)
    polished = _run(solver, "random", n, PolishSettings(share=share, sigma=0.02))
    switch = PolishSettings(share=share).search_evals(n)
    assert switch == 20
    assert any(r["success"] for r in plain.trace[:switch]), "the test needs a success before the switch"
    # the search part is the optimizer's, unchanged; from the switch on every candidate is the polish's
    assert _same(polished.trace[:switch]) == _same(plain.trace[:switch])
    assert [r["phase"] for r in polished.trace] == ["search"] * switch + ["polish"] * (n - switch)
    best_at_switch = polished.trace[switch - 1]["best_cost"]
    previous = best_at_switch
    for r in polished.trace[switch:]:
        assert r["best_cost"] <= previous  # never worse
        if r["best_cost"] < previous:  # replaced only by a better, successful base: this one
            assert r["success"] and r["cost"] == r["best_cost"]
        previous = r["best_cost"]
    assert polished.best_cost <= best_at_switch and polished.success
    # the polish asks near the incumbent: within a few steps of it in every coordinate
    space = make_space("xyz", solver.task)
    width = np.asarray(space.upper) - np.asarray(space.lower)
    center = np.asarray(next(r["params"] for r in polished.trace[:switch] if r["cost"] == best_at_switch and r["success"]))
    first = np.asarray(polished.trace[switch]["params"])
    assert np.all(np.abs(first - center) <= 6 * 0.02 * width + 1e-12)


def test_a_run_without_success_polishes_from_its_first_success(solver):
    """share 1: the polish is due at once, and starts with the first success."""
    res = _run(solver, "random", 30, PolishSettings(share=1.0))
    first = next(i for i, r in enumerate(res.trace) if r["success"])
    assert {r["phase"] for r in res.trace[:first + 1]} == {"search"}
    assert {r["phase"] for r in res.trace[first + 1:]} == {"polish"}


def test_the_polisher_stays_in_the_bounds_and_restarts_at_the_incumbent(solver):
    space = make_space("xyz_rotvec", solver.task)
    lower, upper = np.asarray(space.lower), np.asarray(space.upper)
    center = upper - 1e-3 * (upper - lower)  # at a corner: half its steps would leave the box
    from drake_bpo.optimizers.base import Evaluation

    p = Polisher(space, center, 10.0, seed=3, sigma=0.5)
    rng = np.random.default_rng(0)
    for _ in range(400):
        x = p.ask()
        assert np.all(x >= lower) and np.all(x <= upper)
        p.tell(x, Evaluation(float(10.0 + rng.uniform()), True))  # never better than the incumbent
    assert p.best_cost == 10.0 and np.array_equal(p.best_params, center)


def test_polish_settings_are_checked_and_travel_with_the_run_configuration():
    with pytest.raises(ValueError, match="share"):
        PolishSettings(share=1.5)
    with pytest.raises(ValueError, match="sigma"):
        PolishSettings(sigma=0.0)
    config = RunConfig(polish=PolishSettings(share=0.3, sigma=0.05))
    assert run_config_from_json(config.to_json()) == config
    old = config.to_json()
    del old["polish"]  # a configuration recorded before the stage existed: the plain optimizer
    assert run_config_from_json(old).polish == PolishSettings() and not PolishSettings().enabled


def test_solve_polishes_by_default_and_polish_0_switches_it_off(tmp_path):
    from drake_bpo.run.run_config import SOLVE_SHARE

    def solve(*flags):
        out = tmp_path / "-".join(flags or ("default",))
        p = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "solve", "--max-evals", "20", "--budget", "300",
                            "--top", "1", "--robust-samples", "0", "--no-progress", "--out", str(out), *flags],
                           capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        return json.loads((out / "run.json").read_text()), (out / "trace.csv").read_text().splitlines()

    on, trace_on = solve()
    off, trace_off = solve("--polish", "0")
    assert on["config"]["polish"]["share"] == SOLVE_SHARE and off["config"]["polish"]["share"] == 0.0
    assert sum(line.endswith(",polish") for line in trace_on) == 20 - PolishSettings(share=SOLVE_SHARE).search_evals(20)
    assert PolishSettings(share=0.1).search_evals(20) == 18 and PolishSettings(share=0.25).search_evals(10) == 8
    assert not any(line.endswith(",polish") for line in trace_off)
    bad = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "solve", "--polish", "1.5"], capture_output=True,
                         text=True, timeout=120)
    assert bad.returncode == 2 and "--polish" in bad.stderr and "Traceback" not in bad.stderr


def test_tune_polish_tunes_the_share_and_step_of_any_optimizer(tmp_path):
    """A real (tiny) tuning of random search's polish: the sampled settings are what its runs used and
    what best_polish_random.yaml says."""
    import yaml

    from drake_bpo.optimizers.polish import SCHEMA
    from drake_bpo.study.tune import tune

    task = example_task_path("simple_1")
    study = tune("random", [task], trials=2, budget_s=1.5, storage=f"sqlite:///{tmp_path / 'db'}", study_name="p",
                 seed=2, out_dir=tmp_path, polish=True)
    done = [t for t in study.trials if t.value is not None]
    assert done and all(set(t.params) == {"share", "sigma"} for t in done)
    share, sigma = (p.tune for p in SCHEMA)
    for t in done:
        assert share.low <= t.params["share"] <= share.high and sigma.low <= t.params["sigma"] <= sigma.high
    data = yaml.safe_load((tmp_path / "best_polish_random.yaml").read_text())
    assert data["params"] == {} and data["polish"] == study.best_trial.params
    assert data["config"]["polish"] == study.best_trial.params and data["config"]["optimizer"] == "random"
    refused = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "tune", "--optimizer", "random", "--tasks",
                              str(task), "--out", str(tmp_path / "t")], capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "--polish" in refused.stderr and "Traceback" not in refused.stderr
