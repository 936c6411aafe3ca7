"""CMA-ES: the ``cmaes`` package's ``CMA`` (the implementation Optuna's ``CmaEsSampler`` uses), with
IPOP restarts. The module is ``cma_es.py`` so that it can never shadow the ``cmaes`` package; its
registered name is ``cmaes``.

Why the package and not Optuna's ``CmaEsSampler``: since Optuna 4.4 the sampler ignores its
``restart_strategy`` (deprecated, to move to OptunaHub), so it cannot restart a converged run, and it
keeps each generation as trials in a study. ``cmaes.CMA`` is a plain ask/tell with the bounds, a
seed, the population size and ``should_stop()``; IPOP on top of it is a few lines here.

- **Generations.** ``ask()`` hands out one member of the current generation at a time (the same one
  until it is told); when all ``population_size`` members are told, the generation goes to
  ``CMA.tell`` at once.
- **Bounds.** ``CMA(bounds=...)`` gets the space's bounds and handles them as the library does: it
  resamples a candidate outside them (up to 100 times) and clips only the last one. Our code never
  clips. The initial covariance is diag(width²), so ``sigma0`` is a fraction of every coordinate's
  width (m for positions, rad for the rotation elements).
- **Restarts (IPOP).** After a generation whose ``should_stop()`` is true (stalled cost — all
  failures for long enough count —, a collapsed or diverging step size, a degenerate covariance) a
  new CMA starts at a uniform random mean in the bounds, with ``sigma0`` again and the population
  multiplied by ``inc_popsize``. The first run starts at the centre of the bounds.
- Coordinates whose bounds coincide are kept out; with every coordinate fixed the one point is
  proposed once, then ``done``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from cmaes import CMA

from drake_bpo.optimizers.base import OneAtATime, register
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics


@register
class CMAES(OneAtATime):
    """CMA-ES (``cmaes.CMA``) with IPOP restarts, minimizing J.

    Hyperparameters:

    - ``sigma0`` (0 < sigma0 ≤ 1): the initial step size as a fraction of the space's width per
      coordinate (default 1/6: the box's half-width is 3 σ from its centre; Optuna's choice).
    - ``population_size`` (0 = the library's default 4 + ⌊3 ln n⌋: 7 in ``xyz``, 9 in
      ``xyz_rotvec``; else ≥ 4): candidates per generation of the first run.
    - ``inc_popsize`` (≥ 1): the population's factor at each restart (2: IPOP; 1: restarts alike).

    ``ask()`` returns the same vector until it is told; ``tell()`` must report that vector.
    """

    name = "cmaes"
    schema = (
        Param("sigma0", "float", 1 / 6, "the initial step size, a fraction of the width per coordinate",
              low=0, high=1, low_open=True, tune=Tune(0.02, 0.5, log=True)),
        Param("population_size", "int", 0, "candidates per generation of the first run (0: the library's; below 4 its rank-mu "
              "learning rate is 0)",
              low=4, also=(0,), tune=Tune(4, 64, log=True)),
        Param("inc_popsize", "int", 2, "the population's factor at each restart (2: IPOP)", low=1),
    )

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, *,
                 sigma0: float = 1 / 6, population_size: int | None = 0, inc_popsize: int = 2, **unknown: Any):
        """The first CMA run at the centre of the free coordinates' bounds (``kinematics``: unused);
        ``population_size`` None (YAML's null) is 0, the library's default."""
        if population_size is None:
            population_size = 0
        super().__init__(space, seed, kinematics, sigma0=sigma0, population_size=population_size,
                         inc_popsize=inc_popsize, **unknown)
        p = self.params
        pop = p["population_size"]
        self._inc = p["inc_popsize"]
        self._bounds = np.column_stack([space.lower, space.upper]).astype(float)[self._free]
        #: restarts so far; ``cma`` is the current run (read it, don't drive it)
        self.restarts = 0
        self._sigma = float(p["sigma0"])
        self.cma: CMA | None = self._new_run(self._first_mean(), pop or None) if self._free.any() else None
        self._generation: list[tuple[np.ndarray, float]] = []

    def _first_mean(self) -> np.ndarray:
        """Where the first run starts (free coordinates): the centre of the bounds."""
        return self._bounds.mean(axis=1)

    def _restart(self) -> CMA:
        """The run after one that stopped (IPOP): a uniform random mean, the population times ``inc_popsize``."""
        mean = self.rng.uniform(self._bounds[:, 0], self._bounds[:, 1])
        return self._new_run(mean, self.cma.population_size * self._inc)

    def _new_run(self, mean: np.ndarray, population_size: int | None) -> CMA:
        width = self._bounds[:, 1] - self._bounds[:, 0]
        return CMA(mean=mean, sigma=self._sigma, bounds=self._bounds, cov=np.diag(width**2),
                   population_size=population_size, seed=int(self.rng.integers(0, 2**31 - 1)))

    def _propose(self) -> np.ndarray:
        return self.cma.ask()

    def _accept(self, free: np.ndarray, cost: float) -> None:
        self._generation.append((free, cost))
        if len(self._generation) < self.cma.population_size:
            return
        self.cma.tell(self._generation)
        self._generation = []
        if self.cma.should_stop():
            self.restarts += 1
            self.cma = self._restart()
