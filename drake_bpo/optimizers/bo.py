"""Bayesian optimization: scikit-optimize's ``Optimizer`` with a Gaussian-process surrogate.

Compatibility: scikit-optimize 0.10.2 cannot build its own "GP" estimator with scikit-learn versions
whose ``GaussianProcessRegressor`` has an ``n_jobs`` parameter (skopt passes ``n_jobs`` to its
subclass, which does not accept it: "Invalid parameter 'n_jobs'"). :func:`make_skopt_optimizer`
builds the same estimator itself (``cook_estimator("GP")`` without ``n_jobs``, seeded by the
same first draw of the same random state) and passes it in; the proposals are those skopt would make.

The GP work runs with one BLAS thread: with OpenBLAS's threads on a busy machine the small matrix
operations of the GP fit cost several times more process CPU time (spinning threads count too).
"""

from __future__ import annotations

from collections import deque
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
import skopt
from skopt.utils import cook_estimator
from threadpoolctl import ThreadpoolController

from drake_bpo.optimizers.base import Evaluation, Optimizer, free_coordinates, register
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics

ACQ_FUNCS = ("EI", "LCB", "PI", "gp_hedge", "EIps", "PIps")
INITIAL_POINT_GENERATORS = ("random", "sobol", "halton", "hammersly", "lhs")
ACQ_OPTIMIZERS = ("sampling", "lbfgs", "auto")
ASK_STRATEGIES = ("default", "cl_min", "cl_mean", "cl_max")
#: the study's tuning choices (its order); EIps/PIps are ours (cost-aware, they model the evaluation time)
_TUNED_ACQ_FUNCS = ("EI", "LCB", "PI", "gp_hedge", "EIps", "PIps")
_TUNED_ASK_STRATEGIES = ("cl_min", "cl_mean", "cl_max", "default")

_threadpools: ThreadpoolController | None = None


@contextmanager
def _one_blas_thread():
    global _threadpools
    if _threadpools is None:
        _threadpools = ThreadpoolController()
    with _threadpools.limit(limits=1, user_api="blas"):
        yield


def make_skopt_optimizer(dimensions: list[tuple[float, float]], random_state: int,
                         **kwargs: Any) -> skopt.Optimizer:
    """``skopt.Optimizer(dimensions, base_estimator="GP", random_state=random_state, **kwargs)``,
    working around skopt 0.10.2's ``n_jobs`` clash with newer scikit-learn (see the module doc)."""
    rng = np.random.RandomState(random_state)
    # skopt draws the estimator's seed first from its random state; do the same with the same state
    gp = cook_estimator("GP", space=dimensions, random_state=rng.randint(0, np.iinfo(np.int32).max))
    return skopt.Optimizer(dimensions, base_estimator=gp, random_state=rng, **kwargs)


@register
class BayesianOptimization(Optimizer):
    """GP-based Bayesian optimization (skopt), minimizing J.

    Hyperparameters (defaults: the study's tuned values; the options: the study's search space):

    - ``acq_func``: the "ps" variants (EIps, PIps) model the evaluation time too: the
      :class:`~drake_bpo.optimizers.base.Evaluation`'s ``cpu_s``, so with them a rerun with the same
      seed proposes the same candidates only as long as the measured times agree.
    - ``acq_optimizer`` sampling: the best of 10 000 random points.
    - ``ask_strategy`` default: one point per model fit; cl_*: constant liar, ``batch_size`` points per
      fit, proposed one by one (``batch_size`` is ignored by default).

    Parameters whose bounds coincide (a fixed coordinate) are kept out of the GP and returned as is;
    with every coordinate fixed the one point is proposed once, then ``done``.
    """

    name = "bo"
    schema = (
        Param("acq_func", "choice", "EI", "the acquisition function", choices=ACQ_FUNCS,
              tune=Tune(choices=_TUNED_ACQ_FUNCS, note="EIps, PIps ours")),
        Param("kappa", "float", 1.96, "exploration margin of LCB", low=0, low_open=True,
              tune=Tune(1.5, 2.5, when=lambda v: v["acq_func"] == "LCB")),
        Param("xi", "float", 0.0973, "exploration margin of EI/PI [s of cost]", low=0, low_open=True,
              tune=Tune(1e-4, 1e-1, when=lambda v: v["acq_func"] in ("EI", "PI", "EIps", "PIps"))),
        Param("n_initial_points", "int", 31, "points from the initial point generator before the GP is used",
              low=1, tune=Tune(5, 100)),
        Param("initial_point_generator", "choice", "hammersly", "the initial points",
              choices=INITIAL_POINT_GENERATORS, tune=Tune()),
        Param("ask_strategy", "choice", "default", "points per model fit (cl_*: constant liar)",
              choices=ASK_STRATEGIES, tune=Tune(choices=_TUNED_ASK_STRATEGIES)),
        Param("batch_size", "int", 1, "points per model fit with a constant liar", low=1,
              tune=Tune(2, 50, when=lambda v: v["ask_strategy"] != "default")),
        Param("acq_optimizer", "choice", "sampling", "how the acquisition is maximized",
              choices=ACQ_OPTIMIZERS, tune=Tune()),
    )

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, *,
                 acq_func: str = "EI", kappa: float = 1.96, xi: float = 0.0973, n_initial_points: int = 31,
                 initial_point_generator: str = "hammersly", ask_strategy: str = "default", batch_size: int = 1,
                 acq_optimizer: str = "sampling", **unknown: Any):
        """skopt's optimizer over the free coordinates, seeded from ``seed``'s stream (``kinematics``: unused)."""
        super().__init__(space, seed, kinematics, acq_func=acq_func, kappa=kappa, xi=xi,
                         n_initial_points=n_initial_points, initial_point_generator=initial_point_generator,
                         ask_strategy=ask_strategy, batch_size=batch_size, acq_optimizer=acq_optimizer, **unknown)
        p = self.params

        lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
        self._free, self._fixed_values = free_coordinates(space)
        self._per_second = p["acq_func"].endswith("ps")
        self._batch = int(p["batch_size"]) if p["ask_strategy"] != "default" else None
        self._queue: deque[list[float]] = deque()
        random_state = int(self.rng.integers(0, 2**31 - 1))
        self.opt: skopt.Optimizer | None = None
        if self._free.any():
            dims = [(float(lo), float(hi)) for lo, hi in zip(lower[self._free], upper[self._free])]
            self.opt = make_skopt_optimizer(
                dims, random_state, acq_func=p["acq_func"],
                acq_func_kwargs={"xi": float(p["xi"]), "kappa": float(p["kappa"])},
                n_initial_points=int(p["n_initial_points"]), initial_point_generator=p["initial_point_generator"],
                acq_optimizer=p["acq_optimizer"], model_queue_size=1)

    def _full(self, free_values) -> np.ndarray:
        x = self._fixed_values.copy()
        x[self._free] = np.asarray(free_values, float)
        return self.space.clip(x)

    def ask(self) -> np.ndarray:
        if self.opt is None:
            x = self._fixed_values.copy()
        else:
            if not self._queue:
                with _one_blas_thread():
                    self._ask_model()
            x = self._full(self._queue[0])
        return x

    def _ask_model(self) -> None:
        if self._batch is None:
            self._queue.append(self.opt.ask())
        else:
            self._queue.extend(self.opt.ask(n_points=self._batch, strategy=self.params["ask_strategy"]))

    def _tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        if self.opt is None:
            self.done = True
            return
        if self._batch is None:
            self._queue.clear()  # the next ask() takes the point of the model fitted now
        elif self._queue and np.array_equal(self._full(self._queue[0]), params):
            self._queue.popleft()
        y: Any = float(evaluation.score)
        if self._per_second:
            y = [y, max(evaluation.cpu_s, 1e-6)]
        x = [float(v) for v in self.space.clip(params)[self._free]]
        # a batch gets one model fit, after its last point (as if told all at once)
        with _one_blas_thread():
            self.opt.tell(x, y, fit=not self._queue)
