"""The ask/tell contract of base.py, checked for every registered optimizer on both parameter spaces of the
bundled example task, with a cheap analytic objective standing in for the task solver (SGD gets the
task's real kinematics, ``drake_bpo.pipeline.kinematics``, and nothing more: a test fails if any optimizer uses
anything beyond the documented interface); then what is specific to the GA, BO, TPE and CMA-ES."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.math import RigidTransform

from drake_bpo.optimizers.base import (TRACE_COLUMNS, Budget, Evaluation, make_optimizer, optimizer_class,
                                      optimizer_names, run)
from drake_bpo.model.space import Space, make_space
from drake_bpo.model.generate import example_task_path
from drake_bpo.pipeline.kinematics import Kinematics

TASK_FILE = example_task_path("simple_0")
NAMES = optimizer_names()
CHEAP = NAMES  # every optimizer runs on the stand-in (SGD with the task's kinematics)
SPACES = ("xyz", "xyz_rotvec")

OPTIMUM = np.array([0.35, -0.45, 0.25])  # the stand-in's hidden best base position [m]
RADIUS = 0.5                             # success within this distance of it [m]
FAILURE_COST = 20.0


@dataclass
class Outcome:
    cost: float
    success: bool
    stage: str
    reason: str


class CheapObjective:
    """Stand-in for the task solver: J = 8 s + the base position's distance [m] to OPTIMUM when within
    RADIUS, else a failure at FAILURE_COST. Counts its calls."""

    def __init__(self) -> None:
        self.calls = 0

    def evaluate(self, X_WB: RigidTransform, deadline: float | None = None) -> Outcome:
        self.calls += 1
        d = float(np.linalg.norm(X_WB.translation() - OPTIMUM))
        if d < RADIUS:
            return Outcome(8.0 + d, True, "done", "")
        return Outcome(FAILURE_COST, False, "reach", "goal out of reach")

    def cost(self, space: Space, params: np.ndarray) -> float:
        return self.evaluate(space.to_pose(params)).cost


_KINEMATICS: list = []


def kinematics():
    """The bundled task's kinematics (``TaskSolver.kinematics``), built once."""
    if not _KINEMATICS:
        from drake_bpo.pipeline.solver import TaskSolver
        from drake_bpo.model.task import load_task

        _KINEMATICS.append(TaskSolver(load_task(TASK_FILE)).kinematics)
    return _KINEMATICS[0]


def make(name: str, space: Space, seed: int, **params):
    """make_optimizer with the kinematics an optimizer needs (the others get none)."""
    kin = kinematics() if optimizer_class(name).needs_kinematics else None
    return make_optimizer(name, space, seed, kin, **params)


@pytest.fixture(scope="module")
def spaces() -> dict[str, Space]:
    from drake_bpo.model.task import load_task

    task = load_task(TASK_FILE)
    return {name: make_space(name, task) for name in SPACES}


def close(opt) -> None:
    opt.close()


def told(cost: float) -> Evaluation:
    """What the run loop would tell for a stand-in cost [s]: a failure at the failure cost."""
    return Evaluation(float(cost), cost < FAILURE_COST)


def record_asks(opt) -> list[np.ndarray]:
    """Record what ask() returns, before run() clips it."""
    asked: list[np.ndarray] = []
    ask = opt.ask

    def recording_ask():
        x = ask()
        asked.append(np.array(x, copy=True))
        return x

    opt.ask = recording_ask
    return asked


_RUNS: dict = {}


def run_once(name: str, space: Space, seed: int, max_evals: int, **params):
    """run() on the cheap objective (cached per arguments): (raw asked vectors, RunResult)."""
    key = (name, space.name, seed, max_evals, tuple(sorted(params.items())))
    if key not in _RUNS:
        opt = make(name, space, seed, **params)
        asked = record_asks(opt)
        res = run(opt, CheapObjective(), Budget(600.0), max_evals=max_evals)
        close(opt)
        _RUNS[key] = (asked, res)
    return _RUNS[key]


def sequence(res) -> np.ndarray:
    return np.array([row["params"] for row in res.trace])


# ---- the contract, for every optimizer ------------------------------------------------------------------
@pytest.mark.parametrize("space_name", SPACES)
@pytest.mark.parametrize("name", CHEAP)
def test_asks_are_inside_the_bounds(name, space_name, spaces):
    space = spaces[space_name]
    asked, res = run_once(name, space, 1, 40)
    assert asked and len(asked) >= len(res.trace)
    for x in asked:
        assert x.shape == (space.dim,)
        assert np.all(np.isfinite(x))
        assert np.all(x >= space.lower) and np.all(x <= space.upper), x


@pytest.mark.parametrize("space_name", SPACES)
@pytest.mark.parametrize("name", CHEAP)
def test_same_seed_same_candidates(name, space_name, spaces):
    space = spaces[space_name]
    _, a = run_once(name, space, 1, 40)
    opt = make(name, space, 1)
    b = run(opt, CheapObjective(), Budget(600.0), max_evals=40)
    close(opt)
    assert len(a.trace) == len(b.trace) == (1 if name == "dummy" else 40)
    assert np.array_equal(sequence(a), sequence(b))
    _, c = run_once(name, space, 2, 40)
    if name == "dummy":
        assert np.array_equal(sequence(a), sequence(c))
    else:
        assert len(c.trace) == 40 and not np.array_equal(sequence(a), sequence(c))


@pytest.mark.parametrize("space_name", SPACES)
@pytest.mark.parametrize("name", CHEAP)
def test_anytime_stops_on_budget_with_the_best_so_far(name, space_name, spaces):
    space = spaces[space_name]
    opt = make(name, space, 3)
    seen: list[dict] = []
    budget = Budget(0.3)
    res = run(opt, CheapObjective(), budget, on_eval=seen.append)
    close(opt)
    assert res.stopped in ("budget", "done")
    assert res.stopped == "done" if name == "dummy" else True
    assert res.cpu_time < budget.seconds + 3.0  # one optimizer step may overrun the budget
    assert res.trace and seen == res.trace
    costs = [row["cost"] for row in res.trace]
    assert res.best_cost == min(costs) == opt.best_cost
    assert np.array_equal(res.best_params, res.trace[int(np.argmin(costs))]["params"])
    assert [row["best_cost"] for row in res.trace] == list(np.minimum.accumulate(costs))
    cpu = [row["cpu_time"] for row in res.trace]
    assert all(a <= b for a, b in zip(cpu, cpu[1:]))
    for i, row in enumerate(res.trace):
        assert tuple(row) == TRACE_COLUMNS and row["eval"] == i
        assert row["success"] == (row["cost"] < FAILURE_COST)


@pytest.mark.parametrize("space_name", SPACES)
@pytest.mark.parametrize("name", [n for n in CHEAP if n not in ("dummy", "sgd")])  # SGD seeks the goals, not the stand-in
def test_finds_a_success(name, space_name, spaces):
    # a uniform sample succeeds with p = 6.5 %: random search fails 150 times with p ~ 4e-5
    space = spaces[space_name]
    evals = 45 if name == "bo" else 150  # each BO step refits a GP
    _, res = run_once(name, space, 4, evals)
    assert len(res.trace) == evals
    assert res.success and res.best_cost < 8.0 + RADIUS


@pytest.mark.parametrize("name", NAMES)
def test_unknown_hyperparameter_is_named(name):
    space = Space("xyz", -np.ones(3), np.ones(3), RigidTransform())
    with pytest.raises(ValueError, match="no_such_knob"):
        optimizer_class(name)(space, 0, no_such_knob=1)


INVALID = {
    "ga": [("population_size", 1), ("population_size", 2.5), ("population_size", True),
           ("num_generations", 0), ("num_parents_mating", 0), ("num_parents_mating", 26), ("keep_parents", -2), ("keep_parents", 15),
           ("keep_elitism", -1), ("keep_elitism", 26), ("mutation_probability", 1.5),
           ("mutation_probability", "high"), ("crossover_type", "three_points"), ("parent_selection_type", "nsga2")],
    "bo": [("acq_func", "UCB"), ("xi", -0.1), ("xi", math.nan), ("kappa", 0), ("n_initial_points", 0),
           ("n_initial_points", 3.5), ("initial_point_generator", "grid"), ("acq_optimizer", "adam"),
           ("ask_strategy", "cl_median"), ("batch_size", 0)],
    "sgd": [("lr", 0), ("beta1", 1.0), ("beta2", -0.1), ("damping", 0), ("max_ik_step", 0), ("local_ik_iter", 0),
            ("start_tries", 0), ("extra_postures", -1), ("screen_collisions", "no"), ("descents_per_ask", 0),
            ("offer_postures", True)],
    "tpe": [("n_startup_trials", -1), ("n_startup_trials", 2.5), ("n_startup_trials", True), ("multivariate", "yes"),
            ("multivariate", 1)],
    "cmaes": [("sigma0", 0), ("sigma0", 1.5), ("sigma0", math.nan), ("sigma0", True), ("population_size", 3),
              ("population_size", -1), ("population_size", 7.5), ("inc_popsize", 0)],
}


@pytest.mark.parametrize("name,key,value", [(n, k, v) for n, cases in INVALID.items() for k, v in cases])
def test_invalid_hyperparameter_value(name, key, value):
    space = Space("xyz", -np.ones(3), np.ones(3), RigidTransform())
    with pytest.raises(ValueError, match=key):  # the class itself: values are checked before any solver is used
        optimizer_class(name)(space, 0, None, **{key: value})


# ---- the GA -----------------------------------------------------------------------------------------------
def box(half_width: float, dim: int = 3) -> Space:
    name = "xyz" if dim == 3 else "xyz_rotvec"
    return Space(name, np.full(dim, -half_width), np.full(dim, half_width), RigidTransform())


def drive(opt, space: Space, objective=None) -> list[np.ndarray]:
    """ask/tell until done; the asked vectors."""
    objective = objective or CheapObjective()
    asked = []
    while not opt.done:
        x = opt.ask()
        asked.append(x)
        opt.tell(x, told(objective.cost(space, x)))
        assert len(asked) < 100_000
    return asked


def distinct(vectors) -> int:
    return len({tuple(x) for x in vectors})


TINY = dict(population_size=6, num_generations=3, num_parents_mating=3, keep_parents=-1, keep_elitism=1)


def test_ga_respects_population_and_generations():
    space = box(1.0)
    opt = make_optimizer("ga", space, 5, **TINY)
    res = run(opt, CheapObjective(), Budget(60.0))
    assert opt.done and res.stopped == "done"
    assert opt.ga.generations_completed == 3
    asked = sequence(res)
    # the initial population, then at most population − elite new offspring per generation
    assert 6 < len(asked) <= 6 + 3 * 5
    assert distinct(asked) == len(asked)  # nothing is evaluated twice
    with pytest.raises(RuntimeError, match="done"):
        opt.ask()


def test_ga_initial_population_is_uniform_in_the_bounds():
    space = box(1.0, 6)
    opt = make_optimizer("ga", space, 6, population_size=50)
    first = []
    for _ in range(50):
        x = opt.ask()
        first.append(x)
        opt.tell(x, told(20.0))
    opt.close()
    first = np.array(first)
    assert np.array_equal(first, opt.ga.initial_population.astype(float))
    assert np.all(np.abs(first.mean(axis=0)) < 0.35) and np.all(first.std(axis=0) > 0.4)


def test_ga_without_mutation_only_recombines():
    # one parent: every offspring is a copy of it, so without mutation nothing new is ever proposed;
    # PyGAD keeps neither parents nor elites here, so it asks for the copies and the cost cache answers
    space = box(1.0)
    opt = make_optimizer("ga", space, 7, population_size=8, num_generations=5, num_parents_mating=1,
                         keep_parents=0, keep_elitism=0, mutation_probability=0.0)
    asked = drive(opt, space)
    assert len(asked) == 8 and opt.done
    assert opt.cache_hits == 5 * 8  # every offspring of every generation, answered without evaluation


def test_ga_mutation_adds_unit_gaussian_noise():
    # bounds far away (no clipping): a child of the single parent differs by N(0, 1) in every gene
    space = box(100.0)
    opt = make_optimizer("ga", space, 8, population_size=10, num_generations=20, num_parents_mating=1,
                         keep_parents=0, keep_elitism=1, mutation_probability=1.0)
    asked = np.array(drive(opt, space, objective=_Quadratic()))
    assert len(asked) == 10 + 20 * 9 and distinct(asked) == len(asked)
    steps = []
    for g in range(20):
        children = asked[10 + 9 * g: 10 + 9 * (g + 1)]
        previous = asked[: 10 + 9 * g]
        parent = previous[np.argmin([_Quadratic.f(x) for x in previous])]  # the elite = the one parent
        steps.append(children - parent)
    steps = np.concatenate(steps).ravel()
    assert abs(steps.mean()) < 0.15 and 0.85 < steps.std() < 1.15


def test_ga_mutation_probability_selects_genes():
    # one generation of 200 children of the best of 200, each gene mutated with p = 0.3; PyGAD keeps
    # neither parents nor elites here, so the unmutated copies of the parent reach the cost cache
    space = box(100.0)
    opt = make_optimizer("ga", space, 9, population_size=200, num_generations=1, num_parents_mating=1,
                         keep_parents=0, keep_elitism=0, mutation_probability=0.3)
    asked = np.array(drive(opt, space, objective=_Quadratic()))
    parent = asked[np.argmin([_Quadratic.f(x) for x in asked[:200]])]
    children = asked[200:]
    assert len(children) + opt.cache_hits == 200 and opt.cache_hits > 0
    changed = children != parent
    assert np.all(changed.any(axis=1))
    assert 0.22 < changed.sum() / (200 * 3) < 0.38


def test_ga_clips_to_tiny_bounds():
    space = box(0.01, 6)
    opt = make_optimizer("ga", space, 10, population_size=10, num_generations=15, mutation_probability=1.0,
                         num_parents_mating=5, keep_parents=-1, keep_elitism=2)
    asked = np.array(drive(opt, space))
    assert np.all(asked >= -0.01) and np.all(asked <= 0.01)
    # N(0, 1) noise sends almost every mutated gene to a bound
    mutated = asked[10:]
    assert np.mean(np.abs(mutated) == 0.01) > 0.9


def test_ga_close_ends_the_thread():
    import gc
    import threading

    space = box(1.0)
    before = threading.active_count()
    opt = make_optimizer("ga", space, 11)
    x = opt.ask()
    opt.tell(x, told(20.0))
    opt.ask()
    assert threading.active_count() == before + 1
    opt.close()
    assert threading.active_count() == before and opt.done
    opt = make_optimizer("ga", space, 11)
    opt.ask()
    del opt
    gc.collect()
    for _ in range(100):
        if threading.active_count() == before:
            break
        threading.Event().wait(0.01)
    assert threading.active_count() == before


def test_ga_tell_must_report_the_asked_vector():
    space = box(1.0)
    opt = make_optimizer("ga", space, 12)
    with pytest.raises(ValueError, match="without"):
        opt.tell(np.zeros(3), told(20.0))
    x = opt.ask()
    assert np.array_equal(opt.ask(), x)  # the same request until told
    with pytest.raises(ValueError, match="asked vector"):
        opt.tell(x + 0.001, told(20.0))
    opt.tell(x, told(20.0))
    opt.close()


class _Quadratic:
    """A smooth bowl for GA mechanics tests."""

    @staticmethod
    def f(x) -> float:
        return float(np.sum((np.asarray(x) - 1.0) ** 2))

    def cost(self, space, x) -> float:
        return self.f(x)


# ---- BO ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("space_name", SPACES)
def test_bo_starts_with_the_hammersley_points(space_name, spaces):
    from skopt.sampler import Hammersly

    space = spaces[space_name]
    asked, res = run_once("bo", space, 4, 45)
    dims = [(float(lo), float(hi)) for lo, hi in zip(space.lower, space.upper)]
    expected = np.array(Hammersly().generate(dims, 31))
    assert np.allclose(np.array(asked[:31]), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("space_name", SPACES)
def test_bo_exploits_after_the_initial_points(space_name, spaces):
    space = spaces[space_name]
    _, res = run_once("bo", space, 4, 45)
    d = np.linalg.norm(sequence(res)[:, :3] - OPTIMUM, axis=1)
    initial, model = d[:31], d[31:]
    # the model's proposals cluster around the successes: far closer than the space-filling start
    assert np.median(model) < 0.5 * np.median(initial)
    assert np.mean(model < RADIUS) > 2 * np.mean(initial < RADIUS)


def test_bo_fixed_coordinates_stay_fixed():
    space = Space("xyz", np.array([-1.0, 0.5, -1.0]), np.array([1.0, 0.5, 1.0]), RigidTransform())
    opt = make_optimizer("bo", space, 0, n_initial_points=3)
    for _ in range(5):
        x = opt.ask()
        assert x[1] == 0.5
        opt.tell(x, told(CheapObjective().cost(space, x)))
    point = Space("xyz", np.ones(3), np.ones(3), RigidTransform())
    opt = make_optimizer("bo", point, 0)
    res = run(opt, CheapObjective(), Budget(10.0))
    assert res.stopped == "done" and len(res.trace) == 1


def test_bo_batch_strategy_fits_once_per_batch():
    space = box(1.0)
    opt = make_optimizer("bo", space, 0, n_initial_points=3, ask_strategy="cl_min", batch_size=2)
    models = []
    for _ in range(7):
        x = opt.ask()
        opt.tell(x, told(CheapObjective().cost(space, x)))
        models.append(id(opt.opt.models[-1]) if opt.opt.models else None)
    assert len(opt.opt.Xi) == 7
    # batches of 2: no model before the 3 initial points are told; then one fit per completed batch
    a, b = models[3], models[5]
    assert models == [None, None, None, a, a, b, b] and a is not None and a != b


# ---- TPE --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("space_name", SPACES)
def test_tpe_starts_with_optunas_random_sampling(space_name, spaces):
    import optuna
    from optuna.distributions import FloatDistribution

    from drake_bpo.optimizers.tpe import COORDINATES

    space = spaces[space_name]
    asked, _ = run_once("tpe", space, 4, 60)
    seed = make_optimizer("tpe", space, 4).sampler_seed
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed))
    dists = {name: FloatDistribution(float(lo), float(hi)) for name, lo, hi in zip(COORDINATES, space.lower, space.upper)}
    expected = []
    for _ in range(11):
        trial = study.ask(dists)
        expected.append([trial.params[k] for k in dists])
        study.tell(trial, 0.0)
    # the n_startup_trials (10) first are the random sampler's; the next is the Parzen estimators'
    assert np.array_equal(np.array(asked[:10]), np.array(expected[:10]))
    assert not np.allclose(asked[10], expected[10])


@pytest.mark.parametrize("space_name", SPACES)
def test_tpe_concentrates_after_the_startup_trials(space_name, spaces):
    # pooled over 8 seeds: a single run may find no success among its 10 random startup trials (p ~ 0.5),
    # and then TPE has nothing to concentrate on (last run: 0.05 of the startup trials succeeded, 0.6-0.7
    # of trials 30-59; median distance to the optimum 1.2 m, then 0.3-0.4 m)
    space = spaces[space_name]
    d = np.array([np.linalg.norm(sequence(run_once("tpe", space, seed, 60)[1])[:, :3] - OPTIMUM, axis=1)
                  for seed in range(1, 9)])
    startup, model = d[:, :10], d[:, 30:]
    assert np.median(model) < 0.5 * np.median(startup)
    assert np.mean(model < RADIUS) > 0.4 and np.mean(model < RADIUS) > 4 * np.mean(startup < RADIUS)


def test_tpe_is_quiet_and_leaves_optunas_logging_as_it_was():
    import logging
    import warnings

    import optuna

    class Records(logging.Handler):
        def __init__(self):
            super().__init__(logging.DEBUG)
            self.records = []

        def emit(self, record):
            self.records.append(record)

    handler = Records()
    root = logging.getLogger("optuna")  # Optuna's own root logger (it does not propagate)
    root.addHandler(handler)
    before = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.INFO)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            drive_n(make_optimizer("tpe", box(1.0), 0, n_startup_trials=3), box(1.0), 6)
            ours = list(handler.records)
            optuna.create_study()  # Optuna's INFO outside our calls is kept
        assert optuna.logging.get_verbosity() == optuna.logging.INFO
    finally:
        optuna.logging.set_verbosity(before)
        root.removeHandler(handler)
    assert not [r for r in ours if r.levelno < logging.WARNING]
    assert [r for r in handler.records[len(ours):] if r.levelno == logging.INFO]
    assert not [w for w in caught if issubclass(w.category, optuna.exceptions.ExperimentalWarning)]


# ---- CMA-ES -----------------------------------------------------------------------------------------------
def drive_n(opt, space: Space, n: int, objective=None, each=None) -> list[np.ndarray]:
    """n ask/tell rounds; the asked vectors; ``each(opt)`` before every ask."""
    objective = objective or CheapObjective()
    asked = []
    for _ in range(n):
        if each:
            each(opt)
        x = opt.ask()
        asked.append(x)
        opt.tell(x, told(objective.cost(space, x)))
    return asked


def test_cmaes_tells_whole_generations():
    space = box(1.0)
    opt = make_optimizer("cmaes", space, 0)
    assert opt.cma.population_size == 7  # the library's 4 + floor(3 ln 3)
    generations = []
    drive_n(opt, space, 21, each=lambda o: generations.append(o.cma.generation))
    assert generations == [0] * 7 + [1] * 7 + [2] * 7 and opt.cma.generation == 3
    x = opt.ask()
    assert np.array_equal(opt.ask(), x)  # the same member until it is told
    with pytest.raises(ValueError, match="asked vector"):
        opt.tell(x + 0.001, told(20.0))


def test_cmaes_restarts_with_a_doubled_population_after_converging():
    space = box(2.0)  # the bowl's minimum (1, 1, 1) inside
    opt = make_optimizer("cmaes", space, 1)
    runs: list[tuple[int, np.ndarray]] = []  # (population, mean) of each run, as it ends

    def watch(o):
        if not runs or o.restarts > len(runs) - 1:
            runs.append((o.cma.population_size, None))
        runs[-1] = (o.cma.population_size, o.cma.mean.copy())

    asked = np.array(drive_n(opt, space, 6000, objective=_Quadratic(), each=watch))
    assert opt.restarts >= 2
    assert [pop for pop, _ in runs[:3]] == [7, 14, 28]
    assert np.allclose(runs[0][1], 1.0, atol=1e-4)  # the first run converged to the minimum before it
    assert np.all(asked >= -2.0) and np.all(asked <= 2.0)


def test_cmaes_restarts_a_run_that_only_fails():
    space = Space("xyz", np.full(3, 5.0), np.full(3, 6.0), RigidTransform())  # far beyond RADIUS of OPTIMUM
    opt = make_optimizer("cmaes", space, 2)
    means = []
    drive_n(opt, space, 7 * 30, each=lambda o: means.append((o.restarts, o.cma.mean.copy())))
    # flat costs for 10 + ceil(30 n / population) = 23 generations: should_stop, a new run elsewhere
    assert opt.restarts == 1 and opt.cma.population_size == 14
    first = [m for r, m in means if r == 0]
    assert len(first) == 7 * 24 and not np.allclose(means[-1][1], first[-1])


def test_cmaes_stays_inside_tiny_bounds_by_resampling():
    space = box(0.01, 6)
    opt = make_optimizer("cmaes", space, 3, sigma0=1.0, population_size=12, inc_popsize=1)
    asked = np.array(drive_n(opt, space, 600))
    assert np.all(asked >= -0.01) and np.all(asked <= 0.01)
    # sigma0 = the whole width: many draws fall outside and are drawn again, so few sit on a bound
    assert np.mean(np.abs(asked) == 0.01) < 0.05


@pytest.mark.parametrize("name", ["tpe", "cmaes"])
def test_fixed_coordinates_stay_fixed(name):
    space = Space("xyz", np.array([-1.0, 0.5, -1.0]), np.array([1.0, 0.5, 1.0]), RigidTransform())
    opt = make_optimizer(name, space, 0)
    asked = np.array(drive_n(opt, space, 40))
    assert np.all(asked[:, 1] == 0.5) and len({tuple(x) for x in asked[:, [0, 2]]}) == 40
    point = Space("xyz", np.ones(3), np.ones(3), RigidTransform())
    opt = make_optimizer(name, point, 0)
    res = run(opt, CheapObjective(), Budget(10.0))
    assert res.stopped == "done" and len(res.trace) == 1 and np.array_equal(res.best_params, np.ones(3))
    with pytest.raises(RuntimeError, match="done"):
        opt.ask()


@pytest.mark.parametrize("name,key,value", [(n, k, v) for n, cases in INVALID.items() for k, v in cases[:3]]
                         + [("sgd", "extra_postures", "many"), ("ga", "no_such_knob", 1)])
def test_a_bad_params_file_names_the_file_and_the_field(tmp_path, name, key, value):
    import yaml

    from drake_bpo.errors import InputError
    from drake_bpo.run.config import load_params

    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump({key: value}))
    with pytest.raises(InputError) as err:
        load_params(path, name)
    assert str(path) in str(err.value) and key in str(err.value)


def test_a_good_params_file_passes_its_values_through(tmp_path):
    from drake_bpo.run.config import load_params

    path = tmp_path / "params.yaml"
    path.write_text("lr: 0.1\nextra_postures: 1\nscreen_collisions: false\n")
    assert load_params(path, "sgd") == {"lr": 0.1, "extra_postures": 1, "screen_collisions": False}


# ---- the seam: nothing but ask/tell, the evaluator's evaluate and the documented kinematics ----------------
class StrictKinematics:
    """The real kinematics, refusing (and recording) any member outside ``Kinematics.INTERFACE``."""

    def __init__(self, inner):
        self._inner = inner
        self.used: set[str] = set()

    def __getattr__(self, name: str):
        self.used.add(name)
        if name not in Kinematics.INTERFACE:
            raise AttributeError(f"an optimizer used kinematics.{name}, which is not in Kinematics.INTERFACE")
        return getattr(self._inner, name)


class StrictEvaluator:
    """The stand-in objective with nothing but ``evaluate``."""

    __slots__ = ("_objective",)

    def __init__(self):
        self._objective = CheapObjective()

    def evaluate(self, X_WB, deadline=None):
        return self._objective.evaluate(X_WB, deadline)


@pytest.mark.parametrize("name", NAMES)
def test_optimizers_use_nothing_beyond_the_documented_interface(name, spaces):
    space = spaces["xyz_rotvec"]
    strict = StrictKinematics(kinematics())
    opt = make_optimizer(name, space, 2, strict)  # every optimizer gets it here: only SGD may use it
    res = run(opt, StrictEvaluator(), Budget(600.0), max_evals=6)
    opt.close()
    assert len(res.trace) == (1 if name == "dummy" else 6)
    if optimizer_class(name).needs_kinematics:
        assert strict.used and strict.used <= Kinematics.INTERFACE
    else:
        assert not strict.used, f"{name} used the kinematics ({sorted(strict.used)}) without needs_kinematics"


def test_an_optimizer_that_needs_kinematics_refuses_to_start_without():
    space = Space("xyz", -np.ones(3), np.ones(3), RigidTransform())
    with pytest.raises(ValueError, match="kinematics"):
        make_optimizer("sgd", space, 0)


def test_tell_takes_an_evaluation():
    space = Space("xyz", -np.ones(3), np.ones(3), RigidTransform())
    opt = make_optimizer("random", space, 0)
    x = opt.ask()
    with pytest.raises(TypeError, match="Evaluation"):
        opt.tell(x, 8.0)
    with pytest.raises(ValueError, match="finite"):
        opt.tell(x, Evaluation(math.inf, False))


def test_bo_cost_aware_acquisition_models_the_told_cpu_seconds():
    space = Space("xyz", -np.ones(3), np.ones(3), RigidTransform())
    opt = make_optimizer("bo", space, 0, acq_func="EIps", n_initial_points=2)
    for seconds in (0.5, 2.0):
        x = opt.ask()
        opt.tell(x, Evaluation(9.0, True, seconds))
    # skopt keeps the objective and the log of the time of each point
    assert np.allclose([y[1] for y in opt.opt.yi], np.log([0.5, 2.0]))


# ---- the schema: one declaration for validation, YAML files, tuning and the README's table ----------------
def test_defaults_come_from_the_schema_and_pass_it():
    from drake_bpo.optimizers.schema import check_params

    for name in NAMES:
        cls = optimizer_class(name)
        assert cls.defaults == {p.name: p.default for p in cls.schema}
        assert check_params(name, cls.schema, {}) == cls.defaults


#: the annotation of a constructor's hyperparameter, by its schema kind (CMA-ES's population_size also
#: takes None, YAML's null)
ANNOTATIONS = {"float": "float", "int": "int", "bool": "bool", "choice": "str"}


@pytest.mark.parametrize("name", NAMES)
def test_the_constructor_names_the_schemas_hyperparameters(name):
    import inspect

    from drake_bpo.optimizers.schema import signature_problem

    cls = optimizer_class(name)
    parameters = inspect.signature(cls.__init__).parameters
    named = {n: p for n, p in parameters.items() if p.kind is p.KEYWORD_ONLY}
    assert list(parameters)[:4] == ["self", "space", "seed", "kinematics"]
    assert [(n, p.default) for n, p in named.items()] == [(p.name, p.default) for p in cls.schema]
    assert signature_problem(name, cls.__init__, cls.schema) is None
    for p in cls.schema:
        assert named[p.name].annotation in (ANNOTATIONS[p.kind], f"{ANNOTATIONS[p.kind]} | None"), p.name
        assert f"{p.name} ({p.kind}, default " in cls.__init__.__doc__  # documented from the schema
    if cls.schema:  # the others' values pass on to the schema's check, which names them
        assert list(parameters)[-1] == "unknown" and parameters["unknown"].kind is inspect.Parameter.VAR_KEYWORD


def test_a_constructor_that_drifts_from_its_schema_is_refused():
    from drake_bpo.optimizers.base import Optimizer, register
    from drake_bpo.optimizers.schema import Param

    class Drifted(Optimizer):
        name = "test_drifted"
        schema = (Param("a", "int", 1), Param("b", "float", 0.5))

        def __init__(self, space, seed=0, kinematics=None, *, b: float = 0.5, a: int = 1, **unknown):
            super().__init__(space, seed, kinematics, a=a, b=b, **unknown)

    with pytest.raises(ValueError, match=r"test_drifted: the constructor's keyword-only parameters \{'b': 0.5, 'a': 1\} "
                                         r"differ from the schema's hyperparameters \{'a': 1, 'b': 0.5\}"):
        register(Drifted)
    assert "test_drifted" not in optimizer_names()


def test_docs_hyperparameter_table_is_the_schemas():
    from pathlib import Path

    from drake_bpo.optimizers.schema import markdown_table

    page = (Path(__file__).resolve().parents[1] / "docs" / "how_it_works.md").read_text()
    bundled = [optimizer_class(n) for n in NAMES if optimizer_class(n).__module__.startswith("drake_bpo.")]
    table = markdown_table(bundled)  # a plugin installed in this venv is not in the docs
    assert table in page, "docs/how_it_works.md's hyperparameter table differs from the schemas: paste markdown_table()'s output"
