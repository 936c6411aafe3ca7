"""The project's compiled kernels (numba, ``cache=True``: compiled once per machine, then loaded from
numba's on-disk cache next to their sources, or its user-wide cache where that is read-only):

* :mod:`drake_bpo.geometry._distance_kernel` — the distance bounds in front of the collision screen;
* :mod:`drake_bpo.pipeline.motion._held_karp` — Held–Karp's goal order for 8–12 goals.

:func:`warm_up` compiles or loads them all, so that a CPU budget started afterwards does not pay for it.
"""

from __future__ import annotations

import numpy as np


def warm_up() -> None:
    """Compile (~8 s CPU the first time on a machine) or load (~1 s) every kernel."""
    from drake_bpo.geometry.distance_bounds import warm_up as distance_bounds
    from drake_bpo.pipeline.motion._held_karp import held_karp_tables

    distance_bounds()
    held_karp_tables(np.zeros((4, 4)))
