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

import math
import time
from collections import deque
from contextlib import contextmanager
from numbers import Integral, Real
from typing import Any

import numpy as np
import skopt
from skopt.utils import cook_estimator
from threadpoolctl import ThreadpoolController

from drake_bpo.optimizers.base import Optimizer, free_coordinates, register

ACQ_FUNCS = ("EI", "LCB", "PI", "gp_hedge", "EIps", "PIps")
INITIAL_POINT_GENERATORS = ("random", "sobol", "halton", "hammersly", "lhs")
ACQ_OPTIMIZERS = ("sampling", "lbfgs", "auto")
ASK_STRATEGIES = ("default", "cl_min", "cl_mean", "cl_max")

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

    - ``acq_func``: EI | LCB | PI | gp_hedge | EIps | PIps. The "ps" variants model the evaluation
      time too: it is the process CPU time [s] from ``ask()`` returning to ``tell()`` (what
      :func:`~drake_bpo.optimizers.base.run` spends on the evaluation), so with them a rerun with the
      same seed proposes the same candidates only as long as the measured times agree.
    - ``xi`` (> 0): exploration margin of EI/PI [s of cost]; ``kappa`` (> 0): of LCB.
    - ``n_initial_points`` (≥ 1): points from ``initial_point_generator`` before the GP is used.
    - ``initial_point_generator``: random | sobol | halton | hammersly | lhs.
    - ``acq_optimizer``: sampling (best of 10 000 random points) | lbfgs | auto.
    - ``ask_strategy``: default (one point per model fit) | cl_min | cl_mean | cl_max (constant liar:
      ``batch_size`` points per fit, proposed one by one). ``batch_size`` (≥ 1) is ignored by default.

    Parameters whose bounds coincide (a fixed coordinate) are kept out of the GP and returned as is;
    with every coordinate fixed the one point is proposed once, then ``done``.
    """

    name = "bo"
    defaults = {"acq_func": "EI", "xi": 0.0973, "kappa": 1.96, "n_initial_points": 31,
                "initial_point_generator": "hammersly", "acq_optimizer": "sampling",
                "ask_strategy": "default", "batch_size": 1}

    def __init__(self, space, seed: int = 0, solver=None, **params: Any):
        super().__init__(space, seed, solver=solver, **params)
        p = self.params
        for key, options in (("acq_func", ACQ_FUNCS), ("initial_point_generator", INITIAL_POINT_GENERATORS),
                             ("acq_optimizer", ACQ_OPTIMIZERS), ("ask_strategy", ASK_STRATEGIES)):
            if p[key] not in options:
                raise ValueError(f"bo: {key} must be one of {list(options)}, but got {p[key]!r}")
        for key in ("xi", "kappa"):
            v = p[key]
            if isinstance(v, bool) or not isinstance(v, Real) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"bo: {key} must be a positive number, but got {v!r}")
        for key in ("n_initial_points", "batch_size"):
            v = p[key]
            if isinstance(v, bool) or not isinstance(v, Integral) or v < 1:
                raise ValueError(f"bo: {key} must be an integer >= 1, but got {v!r}")

        lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
        self._free, self._fixed_values = free_coordinates(space)
        self._per_second = p["acq_func"].endswith("ps")
        self._batch = int(p["batch_size"]) if p["ask_strategy"] != "default" else None
        self._queue: deque[list[float]] = deque()
        self._asked_at: float | None = None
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
        self._asked_at = time.process_time()
        return x

    def _ask_model(self) -> None:
        if self._batch is None:
            self._queue.append(self.opt.ask())
        else:
            self._queue.extend(self.opt.ask(n_points=self._batch, strategy=self.params["ask_strategy"]))

    def _tell(self, params: np.ndarray, cost: float) -> None:
        if self.opt is None:
            self.done = True
            return
        if self._batch is None:
            self._queue.clear()  # the next ask() takes the point of the model fitted now
        elif self._queue and np.array_equal(self._full(self._queue[0]), params):
            self._queue.popleft()
        y: Any = cost
        if self._per_second:
            seconds = time.process_time() - self._asked_at if self._asked_at is not None else 0.0
            y = [cost, max(seconds, 1e-6)]
        self._asked_at = None
        x = [float(v) for v in self.space.clip(params)[self._free]]
        # a batch gets one model fit, after its last point (as if told all at once)
        with _one_blas_thread():
            self.opt.tell(x, y, fit=not self._queue)
