"""The edge book: what is known of each edge of one base pose's tour graph.

An edge between two nodes starts :attr:`Edge.UNKNOWN` (it costs its straight-line time in the
:class:`~drake_bpo.pipeline.motion.tour_graph.TourGraph`); a collision check makes it FREE or COLLIDING (the
coarse pass alone: SCREENED, probably free), and a repair (``drake_bpo.pipeline.motion.repairs``) makes a
colliding edge VIA or KTO, or records that it failed (NO_VIA: the via search failed, KTO not tried yet;
FAILED: no repair found). A tour may use the :data:`USABLE` states only. The book counts the collision
checks made (``MotionResult.edge_checks``).

Checks are lazy: only the edges of a best tour are checked (:func:`check_tour_edges`), each once.
Edges are undirected; a straight edge is always checked from its lower goal. An edge and its 2π twin
(both ends turned by the same multiples of 2π: the nodes hold the twins of each posture) sweep the
same geometry, so one check decides both (:func:`motion_key`; measured on the BPO24 hard tasks, 19% of
the coarse checks and 13% of the full ones were such twins).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from drake_bpo.model.robot import wrap_angle
from drake_bpo.pipeline.motion.segments import Piece
from drake_bpo.pipeline.motion.tour_graph import TourGraph, edge_key
from drake_bpo.geometry.scene import PlacedScene

#: an edge: (goal a, node i of a, goal b, node j of b)
EdgeIndex = tuple[int, int, int, int]


class Edge(enum.Enum):
    """What is known of an edge between two nodes."""
    UNKNOWN = 0     # not checked: costs its straight-line time
    SCREENED = 7    # passed the coarse check only (probably free)
    FREE = 1        # the straight line is collision-free
    COLLIDING = 2   # the straight line collides and no repair was tried
    VIA = 3         # repaired by one or two via configurations
    KTO = 4         # repaired by KTO from the straight line
    NO_VIA = 5      # the via search failed (KTO not tried)
    FAILED = 6      # no repair found


@dataclass
class EdgeRecord:
    """One edge's state and, for a repaired one, its repair: the via waypoints [rad] (from the
    record's lower goal to its upper) or a KTO :class:`Piece`."""
    state: Edge = Edge.UNKNOWN
    repair: "list[np.ndarray] | Piece | None" = None


#: the states of an edge a tour may use
USABLE = (Edge.FREE, Edge.VIA, Edge.KTO)


def motion_key(q_a: np.ndarray, q_b: np.ndarray) -> bytes:
    """What decides the straight line q_a → q_b [rad] of the arm's revolute joints: its start modulo 2π
    (wrapped to [−π, π)) and its displacement, rounded to 1e-9 rad. Two lines with the same key pass
    through the same configurations modulo 2π, so through the same geometry (a key that differs only
    by rounding at the wrap costs a second check, never a wrong verdict)."""
    q_a = np.asarray(q_a, float)
    v = np.concatenate([wrap_angle(q_a), np.asarray(q_b, float) - q_a])
    return (np.round(v, 9) + 0.0).tobytes()  # + 0.0: no −0.0


class EdgeBook:
    """What is known of each edge of one base pose's tour graph: its record (state and repair) and
    the number of collision checks made. Edges are undirected; a straight edge is always checked from
    its lower goal; an edge whose 2π twin was checked takes its verdict (:func:`motion_key`)."""

    def __init__(self, placed: PlacedScene, graph: TourGraph):
        self.placed, self.graph = placed, graph
        self.records: dict[EdgeIndex, EdgeRecord] = {}
        self.checks = 0
        self._verdicts: dict[tuple[bool, bytes], bool] = {}  # (coarse, motion_key) → free

    def record(self, a: int, i: int, b: int, j: int) -> EdgeRecord:
        """The edge's record (a new UNKNOWN one the first time)."""
        return self.records.setdefault(edge_key(a, i, b, j), EdgeRecord())

    def ends(self, a: int, i: int, b: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The edge's end configurations [rad], from its lower goal (the direction of its record)."""
        ka, ki, kb, kj = edge_key(a, i, b, j)
        return self.graph.nodes[ka][ki], self.graph.nodes[kb][kj]

    def check(self, a: int, i: int, b: int, j: int, coarse: bool = False) -> EdgeRecord:
        """The edge's record, its straight line checked first if it was not: with ``coarse`` only the
        scene's coarse pass (a collision found there is certain; a pass leaves it SCREENED)."""
        rec = self.record(a, i, b, j)
        if rec.state in (Edge.UNKNOWN, Edge.SCREENED) and not (coarse and rec.state is Edge.SCREENED):
            qa, qb = self.ends(a, i, b, j)
            key = (coarse, motion_key(qa, qb))
            free = self._verdicts.get(key)
            if free is None:
                self.checks += 1
                free = self._verdicts[key] = self.placed.edge_free(qa, qb, coarse=coarse,
                                                                   screened=rec.state is Edge.SCREENED)
            if coarse:
                rec.state = Edge.SCREENED if free else Edge.COLLIDING
            else:
                rec.state = Edge.FREE if free else Edge.COLLIDING
        return rec

    def reopen(self, states: tuple[Edge, ...]) -> None:
        """Let edges in these states cost their straight-line time again (a repair may use them)."""
        for (a, i, b, j), rec in self.records.items():
            if rec.state in states:
                self.graph.set_cost(a, i, b, j, float(self.graph.straight(a, b)[i, j]))


def check_tour_edges(book: EdgeBook, edges: list[EdgeIndex], *, stop_at_collision: bool) -> None:
    """Check a tour's edges: the coarse pass on every edge first (cheap, and certain when it finds a
    collision), then the full check; ``stop_at_collision`` skips the full check when the coarse pass
    found a colliding edge, and the full check of the edges after the first it finds colliding (they
    stay screened: a tour that uses them again checks them then). The search's answer does not depend
    on it: it repairs the first colliding edge of the tour and searches again, or, without repairs,
    returns the cheapest tour whose every edge was checked free."""
    for fine in (False, True):
        for e in edges:
            rec = book.check(*e, coarse=not fine)
            if fine and stop_at_collision and rec.state is Edge.COLLIDING:
                return
        if stop_at_collision and any(book.record(*e).state is Edge.COLLIDING for e in edges):
            return
