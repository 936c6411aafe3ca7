"""An example optimizer plugin: the nominal base first, then Gaussian steps around the best base so far.

Declared in this package's pyproject.toml as an entry point of group ``drake_bpo.optimizers``; drake-bpo's
registry finds it by that name (``local_random``) in every process, with no setting.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drake_bpo.optimizers.base import OneAtATime
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.space import Space


class LocalRandom(OneAtATime):
    """The nominal base pose, then N(best, (step · width)²) per free coordinate, clipped to the bounds
    (m for positions, rad for the rotation vector)."""

    name = "local_random"
    schema = (
        Param("step", "float", 0.1, "the standard deviation, a fraction of each coordinate's width",
              low=0, high=1, low_open=True, tune=Tune(0.01, 0.5, log=True)),
    )

    def __init__(self, space: Space, seed: int = 0, kinematics=None, *, step: float = 0.1, **unknown: Any):
        super().__init__(space, seed, kinematics, step=step, **unknown)
        self._lower = np.asarray(space.lower, float)[self._free]
        self._upper = np.asarray(space.upper, float)[self._free]
        self._best: np.ndarray | None = None
        self._best_score = np.inf

    def _propose(self) -> np.ndarray:
        if self._best is None:
            return np.clip(self.space.nominal()[self._free], self._lower, self._upper)
        sigma = self.params["step"] * (self._upper - self._lower)
        return np.clip(self._best + sigma * self.rng.standard_normal(self._best.shape), self._lower, self._upper)

    def _accept(self, free: np.ndarray, score: float) -> None:
        if score < self._best_score:
            self._best, self._best_score = free.copy(), score
