"""Random search: uniform samples over the whole parameter box."""

from __future__ import annotations

import numpy as np

from drake_bpo.optimizers.base import Optimizer, register


@register
class RandomSearch(Optimizer):
    """Proposes independent uniform samples over the space's bounds."""

    name = "random"

    def ask(self) -> np.ndarray:
        return self.space.sample(self.rng)
