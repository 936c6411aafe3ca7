"""Tree-structured Parzen Estimator: Optuna's ``TPESampler`` driven through ``study.ask()`` / ``study.tell()``.

The study lives in memory (no storage), one trial per candidate: ``ask()`` asks the study for a trial
over the space's bounds as float distributions (one per coordinate, named x y z rx ry rz) and returns
its values; ``tell()`` completes that trial with the cost J [s] (the failure cost on failure), so a
failed base is a bad trial like any other. The sampler is seeded from the optimizer's rng: the same
seed proposes the same candidates.

Quiet, and only while it runs: Optuna logs at INFO when a study is created (and, in some versions,
when a trial is told), and Optuna 4.x warns that ``multivariate`` is experimental. Each call into
Optuna here raises Optuna's logger to WARNING (never lowers it) and ignores ``ExperimentalWarning``,
and restores both afterwards; the user's own Optuna logging outside those calls is untouched (a message
another thread logs through Optuna during one of them would be dropped too).
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import numpy as np
import optuna
from optuna.distributions import FloatDistribution

from drake_bpo.optimizers.base import OneAtATime, register
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics

COORDINATES = ("x", "y", "z", "rx", "ry", "rz")


@contextmanager
def quiet_optuna():
    """Optuna's INFO messages and its ExperimentalWarning off for the duration (restored after)."""
    previous = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(max(previous, optuna.logging.WARNING))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            yield
    finally:
        optuna.logging.set_verbosity(previous)


@register
class TPE(OneAtATime):
    """Optuna's TPE sampler, minimizing J.

    Hyperparameters (defaults: Optuna's):

    - ``n_startup_trials`` (≥ 0): candidates drawn by Optuna's random sampler (uniform in the bounds)
      before the Parzen estimators are used.
    - ``multivariate`` (true | false): one joint Parzen estimator over all coordinates (Optuna 5's
      default for a single objective) or one per coordinate.

    Parameters whose bounds coincide (a fixed coordinate) are kept out of the study and returned as is;
    with every coordinate fixed the one point is proposed once, then ``done``. ``ask()`` returns the
    same vector until it is told; ``tell()`` must report that vector.
    """

    name = "tpe"
    schema = (
        Param("n_startup_trials", "int", 10, "random candidates before the Parzen estimators", low=0,
              tune=Tune(1, 100, log=True)),
        Param("multivariate", "bool", True, "one joint Parzen estimator over all coordinates",
              tune=Tune(choices=(False, True))),
    )

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, *,
                 n_startup_trials: int = 10, multivariate: bool = True, **unknown: Any):
        """An in-memory Optuna study with a TPE sampler seeded from ``seed``'s stream (``kinematics``: unused)."""
        super().__init__(space, seed, kinematics, n_startup_trials=n_startup_trials, multivariate=multivariate,
                         **unknown)
        p = self.params
        n_startup = p["n_startup_trials"]
        lower, upper = np.asarray(space.lower, float), np.asarray(space.upper, float)
        self._distributions = {COORDINATES[i]: FloatDistribution(float(lower[i]), float(upper[i]))
                               for i in np.flatnonzero(self._free)}
        #: the TPE sampler's seed (its random startup sampler has the same one)
        self.sampler_seed = int(self.rng.integers(0, 2**31 - 1))
        with quiet_optuna():
            sampler = optuna.samplers.TPESampler(n_startup_trials=n_startup, multivariate=bool(p["multivariate"]),
                                                 seed=self.sampler_seed)
            self.study = optuna.create_study(sampler=sampler, direction="minimize")
        self._trial: optuna.Trial | None = None

    def _propose(self) -> np.ndarray:
        with quiet_optuna():
            self._trial = self.study.ask(self._distributions)
        return np.array([self._trial.params[k] for k in self._distributions])

    def _accept(self, free: np.ndarray, cost: float) -> None:
        with quiet_optuna():
            self.study.tell(self._trial, cost)
        self._trial = None
