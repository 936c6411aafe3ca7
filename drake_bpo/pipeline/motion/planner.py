"""The motion planner: one base pose's tour graph, edge book and repair kit (:meth:`MotionPlanner.start`),
the strategies tried in turn on them (:meth:`MotionPlanner.plan`), and the segments of the tour found
(:meth:`MotionPlanner.result`). See the package doc (``drake_bpo.pipeline.motion``)."""

from __future__ import annotations

import math
import time

import numpy as np

from drake_bpo.pipeline.motion.edge_book import Edge, EdgeBook
from drake_bpo.pipeline.motion.options import MotionOptions
from drake_bpo.pipeline.motion.repairs import RepairKit, via_pieces
from drake_bpo.pipeline.motion.segments import MotionResult, Piece, reverse_piece
from drake_bpo.pipeline.motion.strategies import Strategy, StrategyInput, default_strategies
from drake_bpo.pipeline.motion.tour_graph import Tour, TourGraph, edge_key, posture_nodes
from drake_bpo.geometry.scene import PlacedScene, Scene


class MotionPlanner:
    """Plans the collision-free tour for one base pose (see the package doc).

    Attributes:
        scene: the scene the planner plans in (placed at each base pose by the caller).
        options: the motion stage's settings.
        strategies: the strategies :meth:`plan` tries in turn (default: :func:`default_strategies`).
        v_max, a_max: the arm's joint velocity [rad/s] and acceleration [rad/s²] limits.
    """

    def __init__(self, scene: Scene, options: MotionOptions | None = None,
                 strategies: tuple[Strategy, ...] | None = None):
        self.scene = scene
        self.options = options or MotionOptions()
        self.strategies: tuple[Strategy, ...] = (default_strategies(self.options) if strategies is None
                                                 else tuple(strategies))
        lim = scene.limits
        self.v_max, self.a_max = lim.v_max, lim.a_max

    def nodes(self, solutions: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """The tour nodes [rad] of every goal for its postures ``solutions`` (:func:`posture_nodes`)."""
        return posture_nodes(solutions, self.scene.limits)

    def plan(self, placed: PlacedScene, solutions: list[list[np.ndarray]], rng: np.random.Generator,
             deadline: float | None = None, free_order: bool = False) -> MotionResult:
        """Choose the goal order (when ``free_order``), one configuration per goal and collision-free
        segments for the closed tour: the first of :attr:`strategies` that finds a tour gives it.

        Args:
            placed: the scene at the base pose (:meth:`Scene.at`).
            solutions: per goal (task order), collision-free IK postures [rad].
            rng: random numbers for via samples (the caller seeds it; see the package doc).
            deadline: absolute ``time.process_time()`` [s] after which planning gives up.
            free_order: choose the order of the goals too; otherwise they are visited in task order.
        """
        given = self.start(placed, solutions, rng, deadline, free_order)
        if given.first is None:
            return self.result(given, None, reason="no tour")
        for strategy in self.strategies:
            if (found := strategy.run(given)) is not None:
                return self.result(given, found, strategy=strategy.name)
        if time.process_time() > given.kit.stop:
            return self.result(given, None, reason="motion time limit")
        return self.result(given, None, reason="no collision-free motion found")

    def start(self, placed: PlacedScene, solutions: list[list[np.ndarray]], rng: np.random.Generator,
              deadline: float | None = None, free_order: bool = False) -> StrategyInput:
        """The strategies' input at one base pose before any strategy ran (arguments as :meth:`plan`):
        the tour graph, its edge book, the first tour by the bound and the repair kit."""
        opt = self.options
        stop = time.process_time() + opt.time_limit if opt.time_limit is not None else math.inf
        if deadline is not None:
            stop = min(stop, deadline)
        n = len(solutions)
        graph = TourGraph(self.nodes(solutions), self.v_max, self.a_max,
                          None if free_order else [tuple(range(n))])
        if free_order and n > opt.exact_order_goals:
            graph.orders()  # fixed now, on the straight-line bound
        book = EdgeBook(placed, graph)
        kit = RepairKit(placed, opt.vias, opt.kto, rng, stop)
        return StrategyInput(graph, book, graph.best_tour(), kit)

    def result(self, given: StrategyInput, tour: Tour | None, *, reason: str = "",
               strategy: str = "") -> MotionResult:
        """The motion result of a found tour (its segments made, via paths smoothed) or of none."""
        graph, book = given.graph, given.book
        nodes = [len(c) for c in graph.nodes]
        if tour is None:
            return MotionResult(success=False, reason=reason, edge_checks=book.checks, nodes=nodes)
        segments, repairs = [], {}
        for a, i, b, j in tour.edges():
            pieces = self.segment(book, a, i, b, j, given.kit.stop)
            segments.append(pieces)
            method = str(pieces[0].method)
            repairs[method] = repairs.get(method, 0) + 1
        return MotionResult(success=True, order=list(tour.order),
                            configurations=[graph.nodes[g][k] for g, k in zip(tour.order, tour.nodes)],
                            segments=segments, lower_bound=tour.cost, repairs=repairs,
                            edge_checks=book.checks, nodes=nodes, strategy=strategy)

    def segment(self, book: EdgeBook, a: int, i: int, b: int, j: int, stop: float) -> list[Piece]:
        """The pieces that move from node i of goal a to node j of goal b: a straight line, a via path
        (smoothed by KTO when :attr:`MotionOptions.smooth`, KTO succeeds and is faster) or a KTO path."""
        graph = book.graph
        qa, qb = graph.nodes[a][i], graph.nodes[b][j]
        rec = book.record(a, i, b, j)
        forward = edge_key(a, i, b, j) == (a, i, b, j)
        if rec.state is Edge.FREE:
            return [Piece(qa, qb)]
        if rec.state is Edge.KTO:
            return [rec.repair if forward else reverse_piece(rec.repair)]
        way = list(rec.repair) if forward else list(rec.repair)[::-1]
        return via_pieces(book.placed, way, stop, self.options.kto if self.options.smooth else None)
