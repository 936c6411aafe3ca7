"""The compiled kernel of :func:`drake_bpo.pipeline.motion.tour_graph.held_karp_order` (numba): the
dynamic programme over subsets, in the same loop order and with the same strict comparisons as the
plain-Python version it replaced, so ties fall the same way."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def held_karp_tables(D):
    """best[S, j]: the shortest path from goal 0 through the goals of subset S (bit j−1 for goal j)
    ending at j, for the n × n costs D; parent[S, j] the goal before j on it (−1: none)."""
    n = D.shape[0]
    full = 1 << (n - 1)
    best = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int64)
    for j in range(1, n):
        best[1 << (j - 1), j] = D[0, j]
    for S in range(1, full):
        for j in range(1, n):
            bit = 1 << (j - 1)
            if not S & bit or not np.isfinite(best[S, j]):
                continue
            for k in range(1, n):
                kb = 1 << (k - 1)
                if S & kb:
                    continue
                v = best[S, j] + D[j, k]
                if v < best[S | kb, k]:
                    best[S | kb, k] = v
                    parent[S | kb, k] = j
    return best, parent
