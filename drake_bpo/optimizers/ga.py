"""Genetic algorithm: PyGAD's GA, driven through ask/tell.

PyGAD calls its fitness function itself, from inside ``pygad.GA.run()``. Here ``run()`` runs in a
daemon thread whose fitness function blocks until the caller has scored the solution: ``ask()`` returns
the solution PyGAD wants scored, ``tell()`` hands its cost back and waits until PyGAD wants the next
one (or has finished all generations: then ``done`` is True). Exactly one request is outstanding at a
time, so the thread changes nothing about the order of PyGAD's work, and the same seed proposes the
same candidates.

Every solution scored once is kept (its cost by the exact parameter tuple): when PyGAD asks again for
one it has already seen (an unmutated copy of a parent or an elite, a duplicate in the population),
the cached cost answers it without a new evaluation, so ``ask()`` only returns vectors not scored yet.
"""

from __future__ import annotations

import logging
import queue
import threading
import warnings
from typing import TYPE_CHECKING, Any, Callable

import numpy as np
import pygad

from drake_bpo.optimizers.base import Evaluation, Optimizer, check_told, register
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics

#: standard deviation of the Gaussian mutation noise (m for positions, rad for rotation elements)
MUTATION_STD = 1.0

CROSSOVER_TYPES = {"single_point": "single_point_crossover", "two_points": "two_points_crossover",
                   "uniform": "uniform_crossover", "scattered": "scattered_crossover"}
PARENT_SELECTION_TYPES = ("sss", "rws", "sus", "random", "tournament", "rank")

_log = logging.getLogger(__name__)


class _Shutdown(BaseException):
    """Raised inside PyGAD's fitness call to end ``run()`` early (a BaseException: PyGAD catches
    and logs ``Exception`` only)."""


_STOP = object()


class _Bridge:
    """``pygad.GA.run()`` in a daemon thread, one fitness request at a time.

    Holds no reference to the optimizer, so the optimizer can be garbage-collected (and close the
    bridge) while the thread waits."""

    def __init__(self, ga_kwargs: dict[str, Any]):
        self._requests: queue.SimpleQueue = queue.SimpleQueue()  # thread -> caller: (kind, payload)
        self._replies: queue.SimpleQueue = queue.SimpleQueue()   # caller -> thread: cost or _STOP
        self.cache: dict[tuple[float, ...], float] = {}
        self.cache_hits = 0
        self._thread: threading.Thread | None = None
        self._waiting = False  # the thread waits in the fitness function for a reply
        self.finished = False
        with warnings.catch_warnings():
            # with keep_elitism > 0 PyGAD ignores keep_parents (and warns); the study set both
            warnings.filterwarnings("ignore", message=r"keep_elitism \(=.*\) takes precedence over keep_parents")
            self.ga = pygad.GA(fitness_func=self._fitness, logger=_log, **ga_kwargs)
        if not hasattr(self.ga, "numpy_random_generator"):
            raise RuntimeError("the GA needs PyGAD >= 3.9 (per-instance random generators); older versions "
                               f"draw from the global numpy/random state; installed: {pygad.__version__}")

    # --- the GA thread
    def _fitness(self, ga, solution, solution_idx) -> float:
        key = tuple(float(v) for v in solution)
        cost = self.cache.get(key)
        if cost is not None:
            self.cache_hits += 1
            return -cost
        self._requests.put(("ask", np.array(key)))
        reply = self._replies.get()
        if reply is _STOP:
            raise _Shutdown
        self.cache[key] = reply
        return -reply

    def _main(self) -> None:
        try:
            self.ga.run()
        except _Shutdown:
            return
        except BaseException as exc:  # handed to the caller, re-raised there
            self._requests.put(("error", exc))
            return
        self._requests.put(("done", None))

    # --- the caller's side
    def _wait(self) -> np.ndarray | None:
        kind, payload = self._requests.get()
        if kind == "ask":
            self._waiting = True
            return payload
        self.finished = True
        if kind == "error":
            raise RuntimeError(f"PyGAD failed: {payload!r}") from payload
        return None

    def start(self) -> np.ndarray | None:
        """Start the GA; the first solution to score (None when it finished without one)."""
        self._thread = threading.Thread(target=self._main, name="pygad-ga", daemon=True)
        self._thread.start()
        return self._wait()

    def reply(self, cost: float) -> np.ndarray | None:
        """The cost of the outstanding request; the next solution to score, or None when finished."""
        self._waiting = False
        self._replies.put(float(cost))
        return self._wait()

    def close(self, timeout: float = 10.0) -> None:
        thread = self._thread
        if thread is None or not thread.is_alive():
            return
        if self._waiting:
            self._waiting = False
            self._replies.put(_STOP)
        thread.join(timeout)


def _gaussian_mutation(rng: np.random.Generator, probability: float, lower: np.ndarray,
                       upper: np.ndarray) -> Callable:
    """PyGAD mutation callable: each gene gets N(0, MUTATION_STD²) noise with ``probability``."""

    def mutation(offspring, ga_instance) -> np.ndarray:
        x = np.asarray(offspring, float)
        mask = rng.random(x.shape) < probability
        noise = rng.standard_normal(x.shape) * MUTATION_STD
        return np.clip(np.where(mask, x + noise, x), lower, upper)

    return mutation


def _clipped_crossover(method: str, lower: np.ndarray, upper: np.ndarray) -> Callable:
    """PyGAD crossover callable: PyGAD's own operator ``method``, then clipped to the bounds."""

    def crossover(parents, offspring_size, ga_instance) -> np.ndarray:
        offspring = getattr(ga_instance, method)(parents, offspring_size)
        return np.clip(np.asarray(offspring, float), lower, upper)

    return crossover


@register
class GeneticAlgorithm(Optimizer):
    """PyGAD's genetic algorithm; fitness = −J.

    Hyperparameters: :attr:`schema` (defaults: the study's tuned values; PyGAD uses ``keep_parents``
    only when ``keep_elitism`` is 0; ``parent_selection_type`` was not tuned by the study, which kept
    PyGAD's default ``sss``).

    Crossover and mutation results are clipped to the space's bounds. ``ask()`` returns the same
    vector until it is told; ``tell()`` must report that vector. ``close()`` ends the GA thread
    (also done when the optimizer is garbage-collected).
    """

    name = "ga"
    schema = (
        Param("population_size", "int", 25, "solutions per generation (the first uniform in the bounds)", low=2,
              tune=Tune(5, 50)),
        Param("num_parents_mating", "int", 14, "parents selected for crossover each generation", low=1,
              high_from="population_size", tune=Tune(1, high_from="population_size")),
        Param("num_generations", "int", 264, "generations after the initial population; then done", low=1,
              tune=Tune(10, 400)),
        Param("mutation_probability", "float", 0.269, "per gene, the chance of N(0, 1) noise (m, rad)",
              low=0, high=1, tune=Tune(0.005, 0.3)),
        Param("crossover_type", "choice", "single_point", "PyGAD's crossover operator",
              choices=tuple(CROSSOVER_TYPES), tune=Tune(choices=("single_point", "two_points"))),
        Param("keep_elitism", "int", 3, "best solutions carried over unchanged", low=0,
              high_from="population_size", tune=Tune(1, 5)),
        Param("keep_parents", "int", 12, "parents carried over (−1: all)", low=-1, high_from="num_parents_mating",
              tune=Tune(-1, high_from="num_parents_mating")),
        Param("parent_selection_type", "choice", "sss", "PyGAD's parent selection", choices=PARENT_SELECTION_TYPES),
    )

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, *,
                 population_size: int = 25, num_parents_mating: int = 14, num_generations: int = 264,
                 mutation_probability: float = 0.269, crossover_type: str = "single_point", keep_elitism: int = 3,
                 keep_parents: int = 12, parent_selection_type: str = "sss", **unknown: Any):
        """The GA, its initial population drawn from ``seed``'s stream (``kinematics``: unused)."""
        super().__init__(space, seed, kinematics, population_size=population_size,
                         num_parents_mating=num_parents_mating, num_generations=num_generations,
                         mutation_probability=mutation_probability, crossover_type=crossover_type,
                         keep_elitism=keep_elitism, keep_parents=keep_parents,
                         parent_selection_type=parent_selection_type, **unknown)
        p = self.params
        pop, gens, mating = p["population_size"], p["num_generations"], p["num_parents_mating"]
        keep_parents, elitism, prob = p["keep_parents"], p["keep_elitism"], p["mutation_probability"]

        lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
        initial = np.array([space.sample(self.rng) for _ in range(pop)], float)
        ga_seed = int(self.rng.integers(0, 2**32))
        mutation_rng = np.random.default_rng(int(self.rng.integers(0, 2**63)))
        self._bridge = _Bridge(dict(
            num_generations=gens, num_parents_mating=mating, initial_population=initial, gene_type=float,
            parent_selection_type=p["parent_selection_type"], keep_parents=keep_parents, keep_elitism=elitism,
            crossover_type=_clipped_crossover(CROSSOVER_TYPES[p["crossover_type"]], lower, upper),
            mutation_type=_gaussian_mutation(mutation_rng, float(prob), lower, upper),
            mutation_probability=float(prob), random_seed=ga_seed))
        self._pending: np.ndarray | None = None
        self._started = False

    @property
    def ga(self) -> pygad.GA:
        """The PyGAD instance (read it, don't drive it)."""
        return self._bridge.ga

    @property
    def cache_hits(self) -> int:
        """How often PyGAD asked again for an already scored solution (answered from the cache)."""
        return self._bridge.cache_hits

    def ask(self) -> np.ndarray:
        if self._pending is None:
            if self.done:
                raise RuntimeError("ga: done (all generations evaluated, or closed); nothing more to propose")
            if self._started:
                raise RuntimeError("ga: internal error: no outstanding request")
            self._started = True
            self._pending = self._bridge.start()
            if self._pending is None:
                self.done = True
                raise RuntimeError("ga: PyGAD finished without requesting an evaluation")
        return self._pending.copy()

    def tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        check_told(self.name, self._pending, params)
        super().tell(params, evaluation)

    def _tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        self._pending = self._bridge.reply(evaluation.score)
        if self._pending is None:
            self.done = True

    def close(self) -> None:
        """End the GA thread; the optimizer is done afterwards."""
        bridge = getattr(self, "_bridge", None)
        if bridge is not None:
            bridge.close()
        self._pending = None
        self.done = True

    def __del__(self) -> None:
        bridge = getattr(self, "_bridge", None)
        if bridge is not None:
            bridge.close(timeout=1.0)
