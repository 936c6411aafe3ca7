"""The optimizer interface: ask/tell over a parameter space, a CPU-time budget, a trace of evaluations.

Contract (documented once here; implementations document only what differs):

- An optimizer is built with a :class:`~drake_bpo.model.space.Space`, a seed and its hyperparameters (checked
  against the optimizer's :attr:`Optimizer.schema`, see ``drake_bpo.optimizers.schema``) and, for an
  optimizer that needs the robot's kinematics (``needs_kinematics``: SGD), a
  :class:`~drake_bpo.pipeline.kinematics.Kinematics`: the TCP pose and its Jacobian at a base pose and arm
  configuration, the collision test and the reach test — never the task solver. All its randomness comes
  from ``numpy.random.default_rng(seed)``: given the seed, a rerun proposes the same candidates.
- ``ask()`` returns the next parameter vector to score (inside the space's bounds).
  ``tell(params, evaluation)`` reports its :class:`Evaluation`: the score to minimize [s] (the cycle
  time, the failure cost on failure, or a robust objective's score), whether it succeeded and the CPU
  seconds the evaluation took. ``done`` becomes True when the optimizer has nothing more to propose (the
  dummy after one candidate); otherwise it proposes forever. ``close()`` releases what the optimizer
  holds (the GA's thread); a no-op for the others, safe to call twice.
- Nothing else passes between an optimizer and the evaluator: the run loop (:func:`run`) asks, has the
  evaluator (anything with ``evaluate(X_WB, deadline=...)``) score the pose, and tells.
- The budget is the process CPU time (``time.process_time``) and covers everything: the optimizer's
  own work, every solver call, path planning and timing. :func:`run` stops when it is spent, or when the
  caller's ``stop`` says so, and returns the best so far (anytime).
- Every evaluation becomes one row of the trace (see :data:`TRACE_COLUMNS`).

Registry: optimizers are found by name (:func:`optimizer_names`, :func:`optimizer_class`,
:func:`make_optimizer`): the bundled ones (:data:`BUNDLED`) and the plugins, the entry points of group
:data:`ENTRY_POINT_GROUP` of the installed distributions (``NAME = "package.module:Class"`` or
``NAME = "package.module"``), loaded at the first lookup of each process, so run processes and Ray
workers find them too (where the plugin is installed).
"""

from __future__ import annotations

import importlib
import inspect
import math
import time
from dataclasses import dataclass, field
from importlib import metadata
from types import ModuleType
from typing import TYPE_CHECKING, Any, Callable, ClassVar

import numpy as np

from drake_bpo.errors import DrakeBpoError
from drake_bpo.optimizers.schema import (Param, check_params, keyword_parameters, keywords_doc,
                                        signature_problem)
from drake_bpo.optimizers.schema import defaults as schema_defaults
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics
    from drake_bpo.optimizers.polish_settings import PolishSettings

# pandas is imported inside RunResult.trace_frame, the one method that needs it

#: ``cost`` is the evaluation's cost (cycle time or failure cost) [s]; ``score`` the objective the optimizer
#: was told (= ``cost`` for the plain objective, see ``Result.objective``); ``best_cost`` the best score so far
#: ``phase`` is ``search`` (the optimizer's candidate) or ``polish`` (the polish stage's, see
#: ``drake_bpo.optimizers.polish``)
TRACE_COLUMNS = ("eval", "cpu_time", "wall_time", "cost", "success", "stage", "reason", "params", "best_cost",
                 "score", "phase")


def better(success: bool, cost: float, best_success: bool | None, best_cost: float) -> bool:
    """The one rule for "best so far", everywhere (run loop, ``solve``, the benchmark runner): any success
    beats every failure, and between two successes (or two failures) the lower cost wins; ties keep the
    earlier one. ``best_success`` None means there is no best yet."""
    if best_success is None:
        return True
    if bool(success) != bool(best_success):
        return bool(success)
    return cost < best_cost


def objective_of(result) -> float:
    """What the optimizer is told for an evaluation's result [s]: ``Result.objective`` (the score of an
    objective such as ``drake_bpo.run.placements.RobustObjective``, else the cost), or ``cost`` for a
    stand-in result that has only ``cost``, ``success``, ``stage`` and ``reason``."""
    objective = getattr(result, "objective", None)
    return float(result.cost if objective is None else objective)


def best_row(rows: list[dict], key: str = "cost") -> dict | None:
    """The best of trace rows (``success`` and ``key``: ``cost``, or ``score`` for the best by the
    optimizer's objective, as the run loop keeps it) by :func:`better`, the earliest among equals."""
    best = None
    for r in rows:
        if best is None or better(r["success"], r[key], best["success"], best[key]):
            best = r
    return best


def check_told(name: str, pending: np.ndarray | None, params: np.ndarray) -> None:
    """For optimizers with one request outstanding at a time: ``tell()`` must report the vector the last
    ``ask()`` returned (ValueError otherwise, or when nothing was asked)."""
    if pending is None:
        raise ValueError(f"{name}: tell() without an outstanding ask()")
    if not np.array_equal(np.asarray(params, float), pending):
        raise ValueError(f"{name}: tell() must report the asked vector {pending.tolist()}, "
                         f"but got {np.asarray(params).tolist()}")


def free_coordinates(space: Space) -> tuple[np.ndarray, np.ndarray]:
    """(free, fixed): the mask of the coordinates whose bounds differ, and a vector holding the value of
    every fixed one (its bound; the free entries are the lower bounds, to be overwritten)."""
    lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
    return upper > lower, lower.copy()


@dataclass(frozen=True)
class Evaluation:
    """What an optimizer is told about one candidate.

    Attributes:
        score: what the optimizer minimizes [s]: the cycle time, the failure cost on failure, or the
            score of an objective such as ``drake_bpo.run.placements.RobustObjective``.
        success: the base pose passed every stage.
        cpu_s: CPU seconds [s] the evaluation took (BO's cost-aware ``EIps``/``PIps`` model it).
    """

    score: float
    success: bool
    cpu_s: float = 0.0


class Optimizer:
    """Base class of the base-pose optimizers (see the module doc for the contract).

    Args:
        space: the parameter space.
        seed: seeds all of the optimizer's randomness.
        kinematics: the robot's kinematics at the task (:class:`~drake_bpo.pipeline.kinematics.Kinematics`),
            for optimizers with ``needs_kinematics``; ignored by the others.
        **params: hyperparameters, checked against :attr:`schema` (ValueError naming the field). A
            subclass's constructor names them, keyword-only, typed and with the schema's defaults
            (``GeneticAlgorithm(space, seed=0, kinematics=None, *, population_size: int = 25, ...)``; its
            docstring lists them from the schema), and hands them on here with any others it was given
            (``**unknown``: refused here, naming them).
    """

    name: ClassVar[str] = "abstract"
    #: the hyperparameters (``drake_bpo.optimizers.schema``): names, types, defaults (the study's tuned
    #: values where it has them), allowed values and how they are tuned
    schema: ClassVar[tuple[Param, ...]] = ()
    #: True when the optimizer needs the robot's kinematics besides ask/tell
    needs_kinematics: ClassVar[bool] = False

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, **params: Any):
        self.params = check_params(self.name, self.schema, params)
        self.space = space
        self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self.kinematics = kinematics
        self.done = False
        self.best_params: np.ndarray | None = None
        self.best_cost = math.inf

    #: the default of every hyperparameter (from :attr:`schema`; set for each subclass)
    defaults: ClassVar[dict[str, Any]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.defaults = schema_defaults(cls.schema)
        init = vars(cls).get("__init__")
        if cls.schema and init is not None and keyword_parameters(init):
            # a constructor naming its hyperparameters: their docs come from the one declaration, the schema
            summary = inspect.cleandoc(init.__doc__ or f"The optimizer {cls.name!r}.")
            init.__doc__ = f"{summary}\n\n{keywords_doc(cls.schema)}"

    def ask(self) -> np.ndarray:
        raise NotImplementedError

    def tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        """Record the evaluation of ``params``; subclasses extend :meth:`_tell` and call this first."""
        params = np.asarray(params, float)
        if not isinstance(evaluation, Evaluation):
            raise TypeError(f"{self.name}: tell() takes an Evaluation, but got {evaluation!r}")
        if not np.isfinite(evaluation.score):
            raise ValueError(f"{self.name}: the score must be finite, but got {evaluation.score=}")
        if evaluation.score < self.best_cost:
            self.best_cost, self.best_params = float(evaluation.score), params.copy()
        self._tell(params, evaluation)

    def _tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        pass

    def close(self) -> None:
        """Release what the optimizer holds (a no-op unless an optimizer holds a thread or a process)."""


class OneAtATime(Optimizer):
    """An optimizer with one request outstanding at a time, over the free coordinates of its space:
    ``ask()`` returns the same vector until it is told, ``tell()`` must report that vector. Coordinates
    whose bounds coincide are kept out: :meth:`_propose` returns, and :meth:`_accept` gets, the free
    ones only; with every coordinate fixed the one point is proposed once, then ``done``."""

    def __init__(self, space: Space, seed: int = 0, kinematics=None, **params: Any):
        super().__init__(space, seed, kinematics, **params)
        self._free, self._fixed = free_coordinates(space)
        self._pending: np.ndarray | None = None

    def _propose(self) -> np.ndarray:
        """The free coordinates of the next candidate."""
        raise NotImplementedError

    def _accept(self, free: np.ndarray, score: float) -> None:
        """The score [s] of the last proposal (its free coordinates)."""
        raise NotImplementedError

    def ask(self) -> np.ndarray:
        if self._pending is None:
            if self.done:
                raise RuntimeError(f"{self.name}: done (the one fixed point was evaluated); nothing more to propose")
            x = self._fixed.copy()
            if self._free.any():
                x[self._free] = self._propose()
            self._pending = x
        return self._pending.copy()

    def tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        check_told(self.name, self._pending, params)
        super().tell(params, evaluation)

    def _tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        self._pending = None
        if self._free.any():
            self._accept(params[self._free], float(evaluation.score))
        else:
            self.done = True


_REGISTRY: dict[str, type[Optimizer]] = {}

#: the entry-point group of optimizer plugins: ``NAME = "package.module"`` or ``"package.module:Class"``
ENTRY_POINT_GROUP = "drake_bpo.optimizers"

#: the modules that hold the bundled optimizers (each registers itself on import)
BUNDLED = ("dummy", "random_search", "ga", "bo", "sgd", "tpe", "cma_es")


class PluginError(DrakeBpoError):
    """An optimizer plugin (an entry point of :data:`ENTRY_POINT_GROUP`) that cannot be loaded: it fails to
    import, names no optimizer class, or takes the name of a bundled or another plugin's optimizer."""


def _is_bundled(cls: type) -> bool:
    return cls.__module__.startswith(f"{__package__}.")


def register(cls: type[Optimizer]) -> type[Optimizer]:
    """Class decorator: make an optimizer available by its ``name``; duplicate names are an error, and so is
    a constructor whose keyword-only parameters are not its schema's (names, order, defaults: see
    :func:`~drake_bpo.optimizers.schema.signature_problem`). A class from outside ``drake_bpo.optimizers``
    (a plugin) is registered after the bundled optimizers, so that it cannot take one of their names."""
    if not _is_bundled(cls):
        _load_bundled()
    if cls.name in _REGISTRY:
        other = _REGISTRY[cls.name]
        owner = "a bundled optimizer" if _is_bundled(other) else f"{other.__module__}.{other.__qualname__}"
        raise ValueError(f"an optimizer named {cls.name!r} is already registered ({owner}: {other.__name__}); "
                         f"{cls.__module__}.{cls.__qualname__} needs another name")
    problem = signature_problem(cls.name, cls.__init__, cls.schema)
    if problem:
        raise ValueError(problem)
    _REGISTRY[cls.name] = cls
    return cls


def optimizer_names() -> list[str]:
    """The registered optimizers' names, sorted: the bundled ones and the plugins'."""
    _load_all()
    return sorted(_REGISTRY)


def optimizer_class(name: str) -> type[Optimizer]:
    _load_all()
    if name not in _REGISTRY:
        raise ValueError(f"unknown optimizer {name!r}; choose one of {sorted(_REGISTRY)}")
    return _REGISTRY[name]


def make_optimizer(name: str, space: Space, seed: int = 0, kinematics=None, **params: Any) -> Optimizer:
    """Build a registered optimizer by name (``kinematics``: see :class:`Optimizer`)."""
    cls = optimizer_class(name)
    if cls.needs_kinematics and kinematics is None:
        raise ValueError(f"optimizer {name!r} needs the robot's kinematics (kinematics=solver.kinematics)")
    return cls(space, seed, kinematics, **params)


def _load_bundled() -> None:
    for module in BUNDLED:
        importlib.import_module(f"{__package__}.{module}")


#: True once every plugin entry point loaded (they are loaded at the first registry lookup of a process)
_plugins_loaded = False


def _load_all() -> None:
    """The bundled optimizers, then (once per process) the plugins: every entry point of
    :data:`ENTRY_POINT_GROUP`. A failing plugin raises :class:`PluginError` at every lookup until it loads."""
    global _plugins_loaded
    _load_bundled()
    if not _plugins_loaded:
        for entry_point in metadata.entry_points(group=ENTRY_POINT_GROUP):
            _load_plugin(entry_point)
        _plugins_loaded = True


def _load_plugin(entry_point: metadata.EntryPoint) -> None:
    """Register the optimizer of one entry point: ``NAME = "module:Class"`` registers the class (its ``name``
    must be NAME), ``NAME = "module"`` imports the module, which registers it (``@register``) or holds an
    :class:`Optimizer` subclass whose ``name`` is NAME. Loading it again changes nothing."""
    name = entry_point.name
    dist = entry_point.dist
    where = (f"optimizer plugin {name!r} (entry point {name} = {entry_point.value} in group "
             f"{ENTRY_POINT_GROUP}" + (f", from {dist.name} {dist.version})" if dist is not None else ")"))
    if name in _REGISTRY and _is_bundled(_REGISTRY[name]):
        raise PluginError(f"{where}: {name!r} is the name of a bundled optimizer; the plugin needs another name")
    try:
        loaded = entry_point.load()
    except Exception as e:  # noqa: BLE001 - any failure of a plugin's import is reported as the plugin's
        raise PluginError(f"{where} failed to load: {type(e).__name__}: {e}") from e
    if isinstance(loaded, ModuleType):
        if name in _REGISTRY:
            return
        found = [c for c in vars(loaded).values()
                 if isinstance(c, type) and issubclass(c, Optimizer) and c.name == name]
        if not found:
            raise PluginError(f"{where}: module {loaded.__name__} registers no optimizer named {name!r} and "
                              f"holds no Optimizer subclass with name = {name!r}")
        loaded = found[0]
    if not (isinstance(loaded, type) and issubclass(loaded, Optimizer)):
        raise PluginError(f"{where}: {entry_point.value} is not a module or an Optimizer subclass: {loaded!r}")
    if loaded.name != name:
        raise PluginError(f"{where}: the class's name is {loaded.name!r}; it must be the entry point's name")
    if _REGISTRY.get(name) is loaded:
        return
    try:
        register(loaded)
    except ValueError as e:
        raise PluginError(f"{where}: {e}") from e


@dataclass
class Budget:
    """A CPU-time budget [s] of this process, started at construction (``time.process_time``)."""

    seconds: float
    start: float = field(default_factory=time.process_time)

    def __post_init__(self) -> None:
        if not self.seconds > 0:
            raise ValueError(f"a budget must be positive, but got {self.seconds=}")

    @property
    def deadline(self) -> float:
        return self.start + self.seconds

    def used(self) -> float:
        return time.process_time() - self.start

    def remaining(self) -> float:
        return self.deadline - time.process_time()

    def exhausted(self) -> bool:
        return self.remaining() <= 0.0


@dataclass
class RunResult:
    """What one optimizer run found: the best evaluation (``best`` is the solver's Result, or None when
    no evaluation happened), and the trace (a list of dict rows, :data:`TRACE_COLUMNS`)."""

    optimizer: str
    space: str
    seed: int
    best: Any
    best_params: np.ndarray | None
    trace: list[dict] = field(default_factory=list)
    cpu_time: float = 0.0
    stopped: str = "budget"

    @property
    def success(self) -> bool:
        return bool(self.best is not None and self.best.success)

    @property
    def best_cost(self) -> float:
        return float(self.best.cost) if self.best is not None else math.inf

    def trace_frame(self):
        import pandas as pd

        rows = [{**r, "params": " ".join(f"{v:.6g}" for v in r["params"])} for r in self.trace]
        return pd.DataFrame(rows, columns=list(TRACE_COLUMNS))


def run(optimizer: Optimizer, evaluator, budget: Budget, *, on_eval: Callable[[dict], None] | None = None,
        stop: Callable[[], bool] | None = None, max_evals: int | None = None,
        polish: "PolishSettings | None" = None) -> RunResult:
    """The loop that joins an optimizer to the evaluator: ask, evaluate, tell, record.

    ``evaluator`` is anything with the task solver's ``evaluate(X_WB, deadline=...)`` returning a
    Result: the TaskSolver, or an objective that wraps it (``drake_bpo.run.placements.RobustObjective``);
    the optimizer is told an :class:`Evaluation` of ``Result.objective``, the success and the CPU
    seconds of the ``evaluate`` call, and the best is the best by the objective.

    ``polish``: a :class:`~drake_bpo.run.run_config.PolishSettings`; when it is due (its share of the
    budget, or of ``max_evals``, left, and a success found) the candidates come from a
    :class:`~drake_bpo.optimizers.polish.Polisher` around the best so far instead of the optimizer.
    None or a share of 0: the optimizer alone.

    Stops when the budget is spent, ``stop()`` returns True, the optimizer is done, or after
    ``max_evals``; a KeyboardInterrupt also stops it and the best so far is returned."""
    space = optimizer.space
    res = RunResult(optimizer.name, space.name, optimizer.seed, None, None)
    wall0 = time.perf_counter()
    asker, phase = optimizer, "search"
    try:
        while not budget.exhausted() and not asker.done and not (stop and stop()):
            if max_evals is not None and len(res.trace) >= max_evals:
                res.stopped = "max_evals"
                break
            if (phase == "search" and polish is not None and res.best is not None and res.best.success
                    and polish.starts(budget.used(), budget.seconds, len(res.trace), max_evals)):
                from drake_bpo.optimizers.polish import Polisher

                asker, phase = Polisher(space, res.best_params, objective_of(res.best), optimizer.seed,
                                        sigma=polish.sigma), "polish"
            params = space.clip(asker.ask())
            if budget.exhausted():  # the optimizer's own work may have spent the rest
                break
            t0 = time.process_time()
            result = evaluator.evaluate(space.to_pose(params), deadline=budget.deadline)
            score = objective_of(result)
            asker.tell(params, Evaluation(score, bool(result.success), time.process_time() - t0))
            if better(result.success, score, None if res.best is None else res.best.success,
                      math.inf if res.best is None else objective_of(res.best)):
                res.best, res.best_params = result, params.copy()
            row = {"eval": len(res.trace), "cpu_time": budget.used(), "wall_time": time.perf_counter() - wall0,
                   "cost": float(result.cost), "success": bool(result.success), "stage": result.stage,
                   "reason": result.reason, "params": params.tolist(), "best_cost": objective_of(res.best),
                   "score": float(score), "phase": phase}
            res.trace.append(row)
            if on_eval:
                on_eval(row)
        else:
            res.stopped = "done" if asker.done else ("stop" if stop and stop() else "budget")
    except KeyboardInterrupt:
        res.stopped = "interrupted"
    res.cpu_time = budget.used()
    return res
