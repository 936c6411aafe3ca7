"""The polish stage's settings (``drake_bpo.optimizers.polish``): light to import (the CLI and the run
configuration read them without loading the optimizers)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from drake_bpo.errors import check_ranges

#: the share of the budget ``solve`` polishes with, and the polish's initial step (a fraction of each
#: coordinate's width): tuned with ``drake-bpo tune --polish --optimizer random`` on BPO24 hard 0, 4, 7, 9
#: (60 s CPU, ``xyz_rotvec``, 10 trials; the best, 0.112 and 0.0098, rounded; docs/how_it_works.md, "The
#: polish stage")
SOLVE_SHARE = 0.1
SIGMA = 0.01


@dataclass(frozen=True)
class PolishSettings:
    """The polish stage of a run (``drake_bpo.optimizers.polish``).

    Attributes:
        share: the share of the CPU budget (of ``max_evals`` when the run has one) spent polishing, in
            [0, 1]; 0 (the default of a configuration): no polish, the optimizer as the study ran it.
            ``solve`` polishes with :data:`SOLVE_SHARE` unless ``--polish`` says otherwise.
        sigma: the initial step, a fraction of each coordinate's width, in (0, 1].
    """

    share: float = 0.0
    sigma: float = SIGMA

    def __post_init__(self) -> None:
        check_ranges(self, positive=("sigma",), fractions=("share", "sigma"))

    @property
    def enabled(self) -> bool:
        return self.share > 0

    def starts(self, used_s: float, budget_s: float, evals: int, max_evals: int | None) -> bool:
        """Whether the stage is due after ``evals`` evaluations and ``used_s`` [s] of a ``budget_s`` [s]
        CPU budget (by the evaluations alone when the run has ``max_evals``)."""
        if not self.enabled:
            return False
        if max_evals is not None:
            return evals >= self.search_evals(max_evals)
        return used_s >= (1.0 - self.share) * budget_s

    def search_evals(self, max_evals: int) -> int:
        """The evaluations of a run with ``max_evals`` before its polish: ⌈(1 − share)·max_evals⌉ (the
        product rounded at 1e-9 first, so that 0.9 × 20 is 18, not 19)."""
        return math.ceil(round((1.0 - self.share) * max_evals, 9))
