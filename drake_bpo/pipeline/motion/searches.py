"""The two tour searches the strategies choose from, over a tour graph and its edge book: the best
tour under the current costs, its edges checked lazily, the colliding ones blocked or handed to a
repair (``drake_bpo.pipeline.motion.repairs``).

* :func:`search` re-ranks after every repair attempt: the cheapest tour whose every edge is free or
  repaired. Without a repair every colliding edge of a tour is blocked at once, so the first tour
  whose straight edges are all free is the fastest all-straight tour.
* :func:`complete` finishes the tour it has begun: it repairs the colliding edges of the best tour in
  turn and takes it as soon as all are usable, the next best only after a repair failed. A via path
  costs more than the straight bound, so :func:`search` often moves on to another posture combination
  after each repair (in the 50 motion failures of ``studies/bench_solver.py`` under the 12 mm planning
  margin, 250 of their 600 via searches found a via and yet no tour was completed;
  ``studies/motion_failures.py``): fewer repairs per tour found here, but not the best tour.

A search with a repair first lets the edges that repair is tried on (``repair.tries``) cost their
straight-line time again. Both stop at the CPU time ``stop`` [s] (``time.process_time()``).
"""

from __future__ import annotations

import math
import time
from typing import Iterator

from drake_bpo.pipeline.motion.edge_book import USABLE, Edge, EdgeBook, EdgeIndex, check_tour_edges
from drake_bpo.pipeline.motion.repairs import EdgeRepair
from drake_bpo.pipeline.motion.tour_graph import Tour, TourGraph


def _best_tours(graph: TourGraph, book: EdgeBook, stop: float, *,
                stop_at_collision: bool) -> Iterator[tuple[Tour, list[EdgeIndex]]]:
    """The best tour under the current costs and its edges, checked (:func:`check_tour_edges`), each
    time the caller asks again, until no tour is left or the CPU time ``stop`` [s] has passed."""
    while time.process_time() <= stop:
        tour = graph.best_tour()
        if tour is None:
            return
        edges = tour.edges()
        check_tour_edges(book, edges, stop_at_collision=stop_at_collision)
        yield tour, edges


def search(graph: TourGraph, book: EdgeBook, stop: float, repair: EdgeRepair | None = None) -> Tour | None:
    """The cheapest tour whose every edge is free or repaired: take the best tour under the current
    costs, check its unchecked edges (the full check only for a tour that passes the coarse pass),
    hand each colliding one to ``repair`` (which sets the record and returns the edge's new cost, inf
    when it cannot be used), and repeat until the best tour's edges are all usable. After a repair
    attempt (costly) the search starts again before the next; without a ``repair`` every colliding
    edge of the tour is blocked at once. None at the stop time or when no tour is left."""
    if repair is not None:
        book.reopen(repair.tries)
    skip = (*USABLE, Edge.SCREENED)
    for tour, edges in _best_tours(graph, book, stop, stop_at_collision=True):
        changed = False
        for a, i, b, j in edges:
            if time.process_time() > stop:
                return None
            if book.record(a, i, b, j).state in skip:
                continue
            cost = repair(book, a, i, b, j) if repair is not None else math.inf
            graph.set_cost(a, i, b, j, cost)
            changed = True
            if repair is not None:
                break
        else:
            if not changed:
                return tour
    return None


def complete(graph: TourGraph, book: EdgeBook, stop: float, repair: EdgeRepair) -> Tour | None:
    """A tour whose every edge is free or repaired, one tour at a time: take the best tour under the
    current costs, check every edge of it, repair its colliding edges in turn and return it as soon
    as all are usable (at its new cost); after a failed repair, search again. None at the stop time
    or when no tour is left."""
    book.reopen(repair.tries)
    for tour, edges in _best_tours(graph, book, stop, stop_at_collision=False):
        for a, i, b, j in edges:
            if time.process_time() > stop:
                return None
            if book.record(a, i, b, j).state in USABLE:
                continue
            cost = repair(book, a, i, b, j)
            graph.set_cost(a, i, b, j, cost)
            if not math.isfinite(cost):
                break
        else:
            return Tour(sum(float(graph.cost(a, b)[i, j]) for a, i, b, j in edges), tour.order, tour.nodes)
    return None
