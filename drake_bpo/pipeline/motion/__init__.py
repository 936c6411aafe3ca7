"""Collision-free motion through the goals, without RRT: the best tour over every goal's postures.

Given the collision-free postures of each goal (``drake_bpo.pipeline.ik``), choose one configuration per goal —
and, where the task leaves it free, the order of the goals — so that the closed tour (the last goal →
the first → … → the last) is collision-free and as fast as possible.

The rooms of the package, each a module:

* ``tour_graph`` — the postures as nodes (each posture and its 2π twins), the edge costs (the exact
  rest-to-rest straight-line time, a lower bound for any path) and the best tour under them: dynamic
  programming over the layered graph per goal order (:func:`best_cycle`), every cyclic order up to
  ``exact_order_goals`` goals ranked lazily, Held–Karp beyond (:class:`TourGraph`).
* ``edge_book`` — what is known of each edge (:class:`Edge` states, repairs) and the lazy collision
  checks of a tour's edges (:class:`EdgeBook`): the coarse screen first, each edge once.
* ``repairs`` — the repairs of a colliding edge as functions: via paths (retract poses of the tool,
  then samples; one via, else two), KTO from the straight line, KTO smoothing of a via path; and the
  edge repairs a search hands its colliding edges to (``ViaRepair``, ``KtoRepair``, with budgets).
* ``searches`` — the two searches: ``search`` (re-rank after every repair: the best tour of usable
  edges) and ``complete`` (finish the tour begun: fewer repairs per tour, not the best tour).
* ``strategies`` — the steps of the stage, each a small object that takes a ``StrategyInput`` (graph,
  edge book, first tour by the bound, repair kit) and returns a tour or None, tried in the order of
  ``STRATEGIES`` until one returns a tour (its name is ``MotionResult.strategy``):

  1. :class:`StraightSearch` — the fastest all-straight tour: a colliding edge's cost becomes infinite
     and the search runs again, so the first tour whose straight edges are all free wins.
  2. :class:`ViaSearch` — colliding edges repaired by vias as the search meets them, cheapest first,
     at most ``max_repairs``; the via paths of the chosen tour are smoothed by Drake's
     KinematicTrajectoryOptimization (KTO) when KTO finds a faster path that passes a dense re-check.
  3. :class:`ShiftedNodes` — the 2π-shifted versions in J1–J3 of the first tour's nodes (the other way
     round at the base, shoulder or elbow often clears the robot's own links), straight only.
  4. :class:`KtoSearch` — KTO from the straight line for up to ``max_kto`` edges.
  5. :class:`Rescue` — up to ``rescue_repairs`` more via searches, on colliding edges none was tried
     on, one tour at a time (``complete``). It runs only after every step above has failed, so a base
     pose they solve keeps its tour exactly.
* ``planner`` — :class:`MotionPlanner`: builds a base pose's graph, book and kit, tries the strategies
  and makes the segments of the tour found (:class:`MotionResult`).
* ``options``, ``segments`` — the settings (:class:`MotionOptions`) and what a tour is made of
  (:class:`Piece`, :class:`Method`, :class:`MotionResult`).

**Adding a strategy.** Write one class in ``strategies``: a frozen dataclass whose fields are its
settings, a ``name``, ``settings`` (the :class:`MotionOptions` fields its own fields come from) and
``run(given)``, which calls a search with a repair (or none) and returns its tour (a search with one
repair is a ``RepairingSearch`` that names its ``repair``); then put it in ``STRATEGIES`` where it
should be tried. A strategy does not touch edge states, budgets or reopening: a repair carries its
budget and the edge states it is tried on, and a search with a repair reopens those. What a strategy
checked, repaired or added stays in the graph and the book for the next, so no edge is checked or
repaired twice. A planner can also be built with its own ``strategies``.

Every choice is deterministic (ties go to the lower index; via samples come from a generator seeded by
the caller, see ``drake_bpo.pipeline.solver``), so a base pose always gets the same tour.

What the search costs: see ``tour_graph`` for the tour search (about 0.1 ms per exact order for 40
nodes per goal and 5 goals; ``studies/bench_cost.py`` prints the stage's time for 3, 5 and 10 goals);
each colliding edge found reruns it. The repairs dominate a failing search: ~0.1 s per via search that
finds nothing, so the counts (``max_repairs`` + ``rescue_repairs`` via searches, ``max_kto`` KTO
solves) bound it.

Units: rad, s, m. Configurations are arm joint vectors q (J1..Jn): the planner works on the scene
placed at the base pose (``drake_bpo.geometry.scene.PlacedScene``, ``scene.at(X_WB)``), which the caller binds
once per evaluation; its edge book, repairs and KTO all query that.
"""

from drake_bpo.pipeline.motion.edge_book import USABLE, Edge, EdgeBook, EdgeRecord, check_tour_edges, motion_key
from drake_bpo.pipeline.motion.options import KtoOptions, MotionOptions, ViaOptions
from drake_bpo.pipeline.motion.planner import MotionPlanner
from drake_bpo.pipeline.motion.repairs import (EdgeRepair, KtoRepair, RepairKit, ViaRepair, find_two_vias, find_via,
                                      kto_path, path_time, retract, retracts, via_path, via_pieces)
from drake_bpo.pipeline.motion.searches import complete, search
from drake_bpo.pipeline.motion.segments import Method, MotionResult, Piece, reverse_piece
from drake_bpo.pipeline.motion.strategies import (STRATEGIES, KtoSearch, RepairingSearch, Rescue, ShiftedNodes,
                                         StraightSearch, Strategy, StrategyInput, ViaSearch, default_strategies)
from drake_bpo.pipeline.motion.tour_graph import (TWO_PI, Tour, TourGraph, best_cycle, cyclic_orders, edge_key,
                                         held_karp_order, posture_nodes, shifted_twins)

__all__ = ["USABLE", "Edge", "EdgeBook", "EdgeRecord", "check_tour_edges", "motion_key", "KtoOptions", "MotionOptions",
           "ViaOptions", "MotionPlanner", "EdgeRepair", "KtoRepair", "RepairKit", "ViaRepair", "find_two_vias",
           "find_via", "kto_path", "path_time", "retract", "retracts", "via_path", "via_pieces", "complete",
           "search", "Method", "MotionResult", "Piece", "reverse_piece", "STRATEGIES", "KtoSearch",
           "RepairingSearch", "Rescue", "ShiftedNodes", "StraightSearch", "Strategy", "StrategyInput", "ViaSearch",
           "default_strategies", "TWO_PI", "Tour", "TourGraph", "best_cycle", "cyclic_orders", "edge_key",
           "held_karp_order", "posture_nodes", "shifted_twins"]
