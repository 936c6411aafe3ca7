"""The polish stage: the last share of a run's budget spent descending around the incumbent.

An anytime search that samples the whole box until its budget ends finds the right basin and does not
descend in it (random search's best at 60 s and at 300 s can be the same). Any optimizer can end with this
stage (:func:`drake_bpo.optimizers.base.run`, ``polish=``):

- **When.** Once the run has used ``1 − share`` of its CPU budget — or, with ``max_evals``, made
  ``⌈(1 − share)·max_evals⌉`` evaluations, so that a run bounded by counts stays a function of its seed —
  and has a successful evaluation. A run with no success by then keeps searching and starts the polish at
  its first success. An optimizer that is ``done`` (the dummy) ends the run as before, unpolished.
  ``share`` 0 switches the stage off: the run is the plain optimizer's, row for row.
- **What.** CMA-ES (:class:`~drake_bpo.optimizers.cma_es.CMAES`, the ``cmaes`` package's ``CMA``) started
  at the incumbent's free coordinates with the step ``sigma`` times each coordinate's width (m for positions,
  rad for the rotation vector) inside the space's bounds. When a CMA run stops (``should_stop``: stalled,
  collapsed) the next starts again at the run's incumbent with half the step.
- **Never worse.** The stage only chooses what is asked; the run loop keeps its best by the one rule
  (:func:`~drake_bpo.optimizers.base.better`), so the incumbent is replaced only by a better base, and
  the optimizer's own best cannot be lost.

Every trace row says its ``phase``: ``search`` (the optimizer) or ``polish``.
"""

from __future__ import annotations

import numpy as np

from drake_bpo.optimizers.cma_es import CMAES
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.optimizers.polish_settings import SIGMA, SOLVE_SHARE, PolishSettings

__all__ = ["Polisher", "PolishSettings", "SCHEMA", "SIGMA", "SOLVE_SHARE"]

#: the polish stage's settings as tunable parameters (``drake-bpo tune --polish`` samples them)
SCHEMA = (
    Param("share", "float", SOLVE_SHARE, "the share of the CPU budget (or of max_evals) spent polishing",
          low=0, high=1, tune=Tune(0.0, 0.6)),
    Param("sigma", "float", SIGMA, "the polish's initial step, a fraction of each coordinate's width",
          low=0, high=1, low_open=True, tune=Tune(0.002, 0.2, log=True)),
)


class Polisher(CMAES):
    """CMA-ES (:class:`~drake_bpo.optimizers.cma_es.CMAES`) around a base, restarted at the incumbent
    with half the step whenever it stops.

    Args:
        space: the run's parameter space.
        center: the incumbent's parameter vector (where the first CMA run starts).
        center_score: the incumbent's score [s]: a restart starts at the best of the incumbent and what
            the polish found.
        seed: the run's optimizer seed (the polish draws from a stream of its own, derived from it).
        sigma: the initial step, a fraction of each free coordinate's width, in (0, 1].
    """

    name = "polish"

    def __init__(self, space, center: np.ndarray, center_score: float, seed: int = 0, sigma: float = SIGMA):
        self._center = np.asarray(center, float)
        own_seed = int(np.random.SeedSequence([int(seed), 27]).generate_state(1)[0])  # not the optimizer's stream
        super().__init__(space, own_seed, None, sigma0=sigma, population_size=0, inc_popsize=1)
        self.best_params, self.best_cost = self._center.copy(), float(center_score)

    def _first_mean(self) -> np.ndarray:
        return np.clip(self._center[self._free], self._bounds[:, 0], self._bounds[:, 1])

    def _restart(self):
        self._sigma *= 0.5
        mean = np.clip(self.best_params[self._free], self._bounds[:, 0], self._bounds[:, 1])
        return self._new_run(mean, self.cma.population_size)
