"""Dummy: the task's nominal base pose, scored once."""

from __future__ import annotations

import numpy as np

from drake_bpo.optimizers.base import Evaluation, Optimizer, register


@register
class Dummy(Optimizer):
    """Proposes the nominal base pose of the task once, then is done."""

    name = "dummy"

    def ask(self) -> np.ndarray:
        return self.space.nominal()

    def _tell(self, params: np.ndarray, evaluation: Evaluation) -> None:
        self.done = True
