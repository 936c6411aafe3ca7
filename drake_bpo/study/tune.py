"""Hyperparameter tuning with Optuna, as the study did it (``drake-bpo tune``).

Protocol (``STUDY_PROTOCOL.md``, "Tuning"): TPE sampler, median pruner; a trial runs the optimizer with
the trial's hyperparameters on every tuning task in a fixed order, one CPU-time budget per task; the
intermediate value reported after task ``i`` is the running mean of the tasks' best costs so far; the
objective is the mean best cost J [s] over the tasks (the cycle time, the failure cost on failure).
We *minimize* the cost; the study maximized the reward −J, which is the same thing.

Storage: an Optuna RDB URL, SQLite ``sqlite:///<out>/optuna.db`` by default. The study is created with
``load_if_exists=True``: running the same command again, or in several processes, or on several
machines sharing a PostgreSQL URL, adds trials to the same study. The study records its configuration
(optimizer, space, budget, failure cost, a digest of the tasks' contents) and refuses to mix trials of
a different configuration under the same name.

After every completed trial (and at the end) the best hyperparameters so far are written to
``<out>/best_<optimizer>.yaml`` in the format :func:`drake_bpo.run.config.load_params` reads
(``optimizer``, ``params``, plus provenance keys), so a killed tuning keeps its best so far.

Nothing heavy is imported at module import: Optuna, Drake and the optimizers load on first use.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import math
import os
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import yaml

from drake_bpo.errors import DrakeBpoError
from drake_bpo.files import write_atomic
from drake_bpo.run.task_run import solve_task

#: the optimizers with tuned hyperparameters (their schemas' ``tune`` entries)
TUNABLE = ("ga", "bo", "sgd", "tpe", "cmaes")


# ---- the search spaces: from each optimizer's schema ---------------------------------------------------
def polish_space(trial) -> dict[str, Any]:
    """Sample the polish stage's settings (``share``, ``sigma``: ``drake_bpo.optimizers.polish.SCHEMA``)
    on an Optuna trial, for ``drake-bpo tune --polish``."""
    from drake_bpo.optimizers.polish import SCHEMA
    from drake_bpo.optimizers.schema import suggest

    return suggest("polish", SCHEMA, trial)


def search_space(optimizer: str, trial) -> dict[str, Any]:
    """Sample one hyperparameter set of ``optimizer`` from its search space (define-by-run).

    The space is the optimizer's schema (``drake_bpo.optimizers.schema``: each parameter's ``Tune``;
    the hyperparameter table of docs/how_it_works.md lists them): the study's spaces for GA, BO and SGD, ours for TPE
    and CMA-ES. ``trial`` is an Optuna trial (``optuna.Trial`` or ``optuna.trial.FixedTrial``).
    Returns the optimizer's own hyperparameter names and values (what ``make_optimizer`` takes); the
    Optuna parameter names are the same except where the schema maps them (Adam's
    ``one_minus_beta1``/``one_minus_beta2``: β = 1 − that, so β ∈ [0, 1 − 1e-5]). Conditional
    parameters are sampled only when they apply (BO's ``kappa`` for LCB, ``xi`` for EI/PI(s),
    ``batch_size`` unless ``ask_strategy`` is default), bounds taken from other parameters after those
    (GA's ``num_parents_mating`` ≤ ``population_size``, ``keep_parents`` ≤ ``num_parents_mating``).
    """
    from drake_bpo.optimizers.base import optimizer_class
    from drake_bpo.optimizers.schema import suggest

    if optimizer not in TUNABLE:
        raise ValueError(f"no search space for optimizer {optimizer!r}; tunable: {list(TUNABLE)}")
    return suggest(optimizer, optimizer_class(optimizer).schema, trial)


# ---- evaluating one hyperparameter set on one task ------------------------------------------------------
@dataclass(frozen=True)
class TaskScore:
    """The outcome of one optimizer run on one tuning task.

    Attributes:
        cost: the run's best cost J [s] (the failure cost when nothing succeeded).
        success: a feasible base pose was found.
        cpu_s: CPU seconds [s] the run used.
        evaluations: base poses evaluated.
    """

    cost: float
    success: bool
    cpu_s: float = 0.0
    evaluations: int = 0


#: an evaluation function: (task path, hyperparameters) -> TaskScore (or just the cost [s])
Evaluate = Callable[[Path, dict], "TaskScore | float"]

#: (resolved task path, the solver's options as JSON) -> (Task, TaskSolver), built once per process
_SOLVERS: dict[tuple[str, str], tuple[Any, Any]] = {}


def tuning_config(optimizer: str, space: str, budget_s: float, failure_cost: float, seed: int):
    """The run configuration of a tuning's runs (``drake_bpo.run.run_config.RunConfig``, the one every
    command runs by): the trial's hyperparameters and the task go in per run."""
    from drake_bpo.run.config import solver_options
    from drake_bpo.run.run_config import RunConfig

    return RunConfig(optimizer=optimizer, space=space, budget_s=float(budget_s), seed=int(seed),
                     solver=solver_options(failure_cost=float(failure_cost)))


def task_solver(path: Path, config):
    """The (Task, TaskSolver) of a task file for ``config`` (``drake_bpo.run.run_config.build_solver``),
    built once per process and reused (scenes are costly)."""
    import json

    key = (str(Path(path).resolve()), json.dumps(config.to_json()["solver"], sort_keys=True))
    if key not in _SOLVERS:
        from drake_bpo.run.run_config import build_solver
        from drake_bpo.model.task import load_task

        task = load_task(path)
        task.require_supported()
        _SOLVERS[key] = (task, build_solver(config, task))
    return _SOLVERS[key]


class SolveEvaluator:
    """The real evaluation: one ``solve_task`` run of the optimizer on a task with the given
    hyperparameters, its budget ``budget_s`` [s] of CPU time (:func:`tuning_config`).

    The task's solver is shared across trials (see :func:`task_solver`); it keeps no state between
    evaluations (a base pose's cost is a function of the pose), so trials stay independent of each
    other and of their order."""

    def __init__(self, optimizer: str, space: str, budget_s: float, failure_cost: float, seed: int,
                 polish: bool = False):
        self.config = tuning_config(optimizer, space, budget_s, failure_cost, seed)
        self.failure_cost = float(failure_cost)
        #: the sampled set is the polish stage's (``share``, ``sigma``), the optimizer's hyperparameters
        #: keep their defaults
        self.polish = bool(polish)

    def __call__(self, path: Path, params: dict) -> TaskScore:
        from dataclasses import replace

        from drake_bpo.run.run_config import PolishSettings

        task, solver = task_solver(path, self.config)
        config = replace(self.config, task=str(Path(path).resolve()),
                         **({"polish": PolishSettings(**params)} if self.polish else {"params": dict(params)}))
        result, _ = solve_task(task, config, solver=solver)
        if result.stopped == "interrupted":  # run() keeps the best so far on Ctrl-C; a tuning must stop
            raise KeyboardInterrupt
        cost = result.best_cost if result.best is not None else self.failure_cost
        return TaskScore(float(cost), bool(result.success), float(result.cpu_time), len(result.trace))


class _DropAfterInterrupt(logging.Filter):
    """Drops Optuna's report of the trial a Ctrl-C (or SIGTERM) stopped: its traceback of the
    KeyboardInterrupt and the "failed with value None" line after it (the command says "interrupted")."""

    def __init__(self) -> None:
        super().__init__()
        self.interrupted = False

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and isinstance(record.exc_info[1], KeyboardInterrupt):
            self.interrupted = True
        return not self.interrupted


@contextlib.contextmanager
def _quiet_interrupt():
    """While a study optimizes: an interrupted trial is not reported with a traceback."""
    logger = logging.getLogger("optuna.study._optimize")
    drop = _DropAfterInterrupt()
    logger.addFilter(drop)
    try:
        yield
    finally:
        logger.removeFilter(drop)


def _as_score(value: "TaskScore | float") -> TaskScore:
    if isinstance(value, TaskScore):
        return value
    return TaskScore(float(value), True)


# ---- tasks -----------------------------------------------------------------------------------------------
def tasks_digest(tasks: list[Path]) -> str:
    """A digest of the tasks' contents in order (the same on every machine, whatever the paths)."""
    h = hashlib.sha256()
    for p in tasks:
        h.update(hashlib.sha256(Path(p).read_bytes()).digest())
    return h.hexdigest()[:16]


# ---- the study -------------------------------------------------------------------------------------------
def default_storage(out_dir: Path) -> str:
    """``sqlite:///<out>/optuna.db`` (absolute path)."""
    return f"sqlite:///{(Path(out_dir).resolve() / 'optuna.db').as_posix()}"


def default_study_name(optimizer: str, space: str, budget_s: float) -> str:
    return f"tune_{optimizer}_{space}_{budget_s:g}s"


def _redact(url: str) -> str:
    """The storage URL without its password."""
    return re.sub(r"(://[^:/@]+):[^@]*@", r"\1:***@", url)


def _storage(url: str):
    """An RDB storage with heartbeats, so the trials of a killed worker are marked failed (by the
    next worker that starts a trial) instead of staying RUNNING forever."""
    import optuna

    if url.startswith("sqlite:///"):
        Path(url[len("sqlite:///"):]).parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():  # heartbeats are "experimental" in Optuna, and stable enough for this
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(url, heartbeat_interval=60, grace_period=180)


def best_params(study, optimizer: str) -> dict[str, Any]:
    """The optimizer hyperparameters (the polish stage's settings, for a study of ``tune --polish``) of
    the study's best trial (mapped from the Optuna parameters)."""
    import optuna

    best = study.best_trial
    params = best.user_attrs.get("params")
    if params is None:
        fixed = optuna.trial.FixedTrial(best.params)
        params = polish_space(fixed) if study.user_attrs.get("tunes") == "polish" else search_space(optimizer, fixed)
    return dict(params)


def _plain(v: Any) -> Any:
    """A YAML-safe plain value (numpy scalars to Python)."""
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        return v.item()
    return v


def export_best(study, optimizer: str, path: Path, provenance: dict[str, Any] | None = None) -> Path | None:
    """Write the best trial's hyperparameters to ``path`` (atomically) as YAML that ``load_params``
    reads: ``optimizer``, ``params``, then the study name, best value [s], trial counts and the
    provenance given. Returns the path, or None when the study has no completed trial yet."""
    import optuna

    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        return None
    best = study.best_trial
    params = {k: _plain(v) for k, v in best_params(study, optimizer).items()}
    counts = {s.name.lower(): sum(t.state == s for t in trials) for s in optuna.trial.TrialState}
    polish = study.user_attrs.get("tunes") == "polish"
    if polish:  # the tuned set is the polish stage's; the optimizer ran with its defaults
        params, polish_settings = {}, params
    data: dict[str, Any] = {
        "optimizer": optimizer,
        "params": dict(params),
        **({"polish": dict(polish_settings)} if polish else {}),
        "study_name": study.study_name,
        "best_value_s": float(best.value),
        "best_trial": best.number,
        "best_success_rate": best.user_attrs.get("success_rate"),
        "n_trials": len(trials),
        "n_complete": counts.get("complete", 0),
        "n_pruned": counts.get("pruned", 0),
        **(provenance or {}),
        **({"config": {**provenance["config"], "params": dict(params),
                       **({"polish": dict(polish_settings)} if polish else {})}}
           if provenance and "config" in provenance else {}),
        "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    what = f"polish settings (drake-bpo solve --polish SHARE --polish-sigma SIGMA) of {optimizer}" if polish \
        else f"{optimizer} hyperparameters"
    header = (f"# drake_bpo tune: best {what} of study {study.study_name!r}\n"
              f"# objective: mean best cost [s] over {len(data.get('tasks', [])) or '?'} tasks "
              f"(cycle time, failure cost on failure); lower is better\n"
              f"# read with drake_bpo.run.config.load_params(path, {optimizer!r}) or drake-bpo solve --params\n")
    return write_atomic(path, header + yaml.safe_dump(data, sort_keys=False, default_flow_style=False))


def _check_config(study, config: dict[str, Any]) -> None:
    """Record the configuration on a new study; refuse to add trials of another configuration."""
    old = study.user_attrs
    if not any(k in old for k in config):
        for k, v in config.items():
            study.set_user_attr(k, v)
        return
    diff = {k: (old.get(k), v) for k, v in config.items() if old.get(k) != v}
    if diff:
        what = "; ".join(f"{k}: study has {a!r}, this run {b!r}" for k, (a, b) in diff.items())
        raise DrakeBpoError(f"study {study.study_name!r} was tuned with another configuration ({what}); "
                            "use another --study-name or --storage")


def tune(optimizer: str, tasks: list[Path], *, trials: int, budget_s: float, space: str = "xyz",
         failure_cost: float = 20.0, storage: str | None = None, study_name: str | None = None, seed: int = 1,
         out_dir: Path = Path("out/tune"), evaluate: Evaluate | None = None,
         pruner_startup_trials: int = 5, pruner_warmup_steps: int = 1, polish: bool = False):
    """Tune ``optimizer``'s hyperparameters on ``tasks`` — or, with ``polish``, the polish stage it ends
    with (``share``, ``sigma``; any optimizer, its hyperparameters at their defaults) —; returns the
    ``optuna.Study``.

    Each trial samples hyperparameters (:func:`search_space`), runs the optimizer once on every task in
    the given order with a CPU budget of ``budget_s`` [s] per task (seed ``seed``), reports the running
    mean cost after each task (``step`` = task index) and is pruned by the median rule; its value is the
    mean best cost [s]. The study is minimized.

    Args:
        trials: trials this call adds (other processes sharing the storage add their own).
        storage: Optuna RDB URL; default ``sqlite:///<out_dir>/optuna.db``.
        study_name: default ``tune_<optimizer>_<space>_<budget>s``.
        seed: the TPE sampler's seed and every run's seed. A worker that joins a study that already has
            trials seeds its sampler from (seed, trial count, pid), so parallel workers do not propose
            the same startup trials; the first worker on a fresh study is reproducible.
        evaluate: (task path, params) -> TaskScore or cost [s]; default :class:`SolveEvaluator` (the
            real solve_task run). A seam for testing the tuning loop.
        pruner_startup_trials, pruner_warmup_steps: the MedianPruner's ``n_startup_trials`` (completed
            trials before any pruning) and ``n_warmup_steps`` (tasks before a trial can be pruned).

    Side effects: ``<out_dir>/best_<optimizer>.yaml`` (``best_polish_<optimizer>.yaml`` with ``polish``,
    its settings under ``polish:``) after every completed trial and at the end.
    """
    import optuna

    if not polish and optimizer not in TUNABLE:
        raise DrakeBpoError(f"cannot tune {optimizer!r}; tunable: {list(TUNABLE)} (any optimizer's polish "
                            "stage: --polish)")
    tasks = [Path(t) for t in tasks]
    if not tasks:
        raise DrakeBpoError("no tuning tasks")
    if not budget_s > 0:
        raise DrakeBpoError(f"the budget must be positive, but got {budget_s}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    url = storage or default_storage(out_dir)
    name = study_name or default_study_name(("polish_" if polish else "") + optimizer, space, budget_s)
    evaluate = evaluate or SolveEvaluator(optimizer, space, budget_s, failure_cost, seed, polish=polish)

    try:
        study = optuna.create_study(storage=_storage(url), study_name=name, direction="minimize",
                                    load_if_exists=True,
                                    pruner=optuna.pruners.MedianPruner(n_startup_trials=pruner_startup_trials,
                                                                       n_warmup_steps=pruner_warmup_steps))
    except Exception as e:  # noqa: BLE001 - SQLAlchemy/Optuna raise many kinds for a bad or unreachable URL
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise DrakeBpoError(f"--storage {url!r}: cannot open the Optuna storage: {first}") from None
    config = {"optimizer": optimizer, "space": space, "budget_s": float(budget_s),
              "failure_cost": float(failure_cost), "tasks_digest": tasks_digest(tasks), "n_tasks": len(tasks),
              **({"tunes": "polish"} if polish else {})}
    _check_config(study, config)
    existing = len(study.get_trials(deepcopy=False))
    sampler_seed = seed
    if existing:  # joining a study with trials: do not replay the first worker's random startup trials
        digest = hashlib.sha256(f"{seed}/{existing}/{os.getpid()}/{time.time_ns()}".encode()).digest()
        sampler_seed = int.from_bytes(digest[:4], "little")
    # constant liar: parallel workers see each other's running trials as bad and spread out
    study.sampler = optuna.samplers.TPESampler(seed=sampler_seed, constant_liar=True)

    from drake_bpo.run.run_config import versions

    provenance = {"tasks": [str(t) for t in tasks], "n_tasks": len(tasks), "tasks_digest": config["tasks_digest"],
                  "budget_s": float(budget_s), "space": space, "failure_cost": float(failure_cost),
                  "seed": int(seed), "storage": _redact(url),
                  # the runs' configuration (its params: the best trial's, set by export_best), what ran them
                  "config": tuning_config(optimizer, space, budget_s, failure_cost, seed).to_json(),
                  "versions": versions()}
    yaml_path = out_dir / f"best_{'polish_' if polish else ''}{optimizer}.yaml"

    def objective(trial) -> float:
        params = polish_space(trial) if polish else search_space(optimizer, trial)
        trial.set_user_attr("params", params)
        costs: list[float] = []
        successes = 0
        run_cpu = 0.0
        evals = 0
        cpu0 = time.process_time()

        def record() -> float:
            mean = sum(costs) / len(costs)
            trial.set_user_attr("mean_cost", mean)
            trial.set_user_attr("success_rate", successes / len(costs))
            trial.set_user_attr("tasks_done", len(costs))
            trial.set_user_attr("costs", costs)
            trial.set_user_attr("evaluations", evals)
            trial.set_user_attr("run_cpu_s", run_cpu)
            trial.set_user_attr("cpu_s", time.process_time() - cpu0)
            return mean

        for i, path in enumerate(tasks):
            score = _as_score(evaluate(path, params))
            if not math.isfinite(score.cost):
                score = TaskScore(float(failure_cost), False, score.cpu_s, score.evaluations)
            costs.append(float(score.cost))
            successes += bool(score.success)
            run_cpu += score.cpu_s
            evals += score.evaluations
            mean = sum(costs) / len(costs)
            trial.report(mean, step=i)
            if trial.should_prune():
                record()
                raise optuna.TrialPruned(f"running mean {mean:.3f} s after {i + 1} tasks is worse than the median")
        return record()

    def export(study_, trial_) -> None:
        if trial_.state == optuna.trial.TrialState.COMPLETE:
            export_best(study_, optimizer, yaml_path, provenance)

    with _quiet_interrupt():
        study.optimize(objective, n_trials=int(trials), callbacks=[export], gc_after_trial=False)
    export_best(study, optimizer, yaml_path, provenance)
    return study
