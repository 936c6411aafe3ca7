"""The strategies of the motion stage: each is one small object, tried in the order of
:data:`STRATEGIES` until one returns a tour (``MotionResult.strategy`` names it).

A strategy's input is a :class:`StrategyInput`; its output, a tour whose every edge is usable (or
None). It chooses a search (:func:`~drake_bpo.pipeline.motion.searches.search` or
:func:`~drake_bpo.pipeline.motion.searches.complete`) and a repair (none, :class:`ViaRepair` or
:class:`KtoRepair`, with the budget from its own setting) and may add nodes to the graph. The graph
and the edge book are the base pose's memory, on purpose: what a strategy checked, repaired or added
stays for the next (no edge is checked twice, an edge whose via search failed is tried with KTO, not
with another via search).

To add a strategy: write a class with a ``name`` and :meth:`Strategy.run` (a frozen dataclass whose
fields are its settings, and ``settings`` naming the ``drake_bpo.pipeline.motion.MotionOptions`` fields they
come from), and put it in :data:`STRATEGIES` where it should be tried.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from drake_bpo.pipeline.motion.edge_book import EdgeBook
from drake_bpo.pipeline.motion.options import MotionOptions
from drake_bpo.pipeline.motion.repairs import EdgeRepair, KtoRepair, RepairKit, ViaRepair
from drake_bpo.pipeline.motion.searches import complete, search
from drake_bpo.pipeline.motion.tour_graph import Tour, TourGraph, shifted_twins


@dataclass(frozen=True)
class StrategyInput:
    """What every strategy gets, for one base pose.

    Attributes:
        graph: the tour graph (nodes and edge costs [s], as the strategies before left them).
        book: the edge book (edge states and repairs so far, collision checks counted).
        first: the best tour by the straight-line bound, before any edge was checked.
        kit: what the repairs use (placed scene, settings, random numbers, CPU stop time [s]).
    """

    graph: TourGraph
    book: EdgeBook
    first: Tour | None
    kit: RepairKit


class Strategy:
    """One step of the motion stage: :meth:`run` returns a tour whose every edge is usable, or None."""

    name = "strategy"
    #: the fields of :class:`MotionOptions` that :meth:`from_options` passes, in the order of the
    #: strategy's own fields (its settings)
    settings: tuple[str, ...] = ()

    @classmethod
    def from_options(cls, options: MotionOptions) -> "Strategy":
        """The strategy with its settings from the motion options (:attr:`settings`)."""
        return cls(*(getattr(options, f) for f in cls.settings))

    def run(self, given: StrategyInput) -> Tour | None:
        raise NotImplementedError


@dataclass(frozen=True)
class StraightSearch(Strategy):
    """The fastest all-straight tour (colliding edges blocked)."""

    name = "straight"

    def run(self, given: StrategyInput) -> Tour | None:
        return search(given.graph, given.book, given.kit.stop)


@dataclass(frozen=True)
class RepairingSearch(Strategy):
    """The search (:func:`~drake_bpo.pipeline.motion.searches.search`) with :attr:`repair` on the colliding edges
    it meets, cheapest first, searching again after each.

    Attributes:
        repairs: colliding edges that get the repair.
    """

    repairs: int = 0
    #: the repair of a colliding edge
    repair: ClassVar[type[EdgeRepair]] = EdgeRepair

    def run(self, given: StrategyInput) -> Tour | None:
        return search(given.graph, given.book, given.kit.stop, self.repair(given.kit, self.repairs))


@dataclass(frozen=True)
class ViaSearch(RepairingSearch):
    """The search with via repairs of colliding edges, cheapest first, searching again after each.

    Attributes:
        repairs: colliding edges that get a via search (``MotionOptions.max_repairs``).
    """

    repairs: int = 12
    name = "vias"
    settings = ("max_repairs",)
    repair = ViaRepair


@dataclass(frozen=True)
class ShiftedNodes(Strategy):
    """The 2π-shifted versions in J1–J3 of the first tour's nodes (:func:`shifted_twins`) as more
    nodes, straight only.

    Attributes:
        enabled: ``MotionOptions.shifted``.
    """

    enabled: bool = True
    name = "shifted"
    settings = ("shifted",)

    def run(self, given: StrategyInput) -> Tour | None:
        if not (self.enabled and given.kit.in_time()):
            return None
        graph, first = given.graph, given.first
        for g, k in zip(first.order, first.nodes):
            graph.add_nodes(g, shifted_twins(graph.nodes[g][k], given.kit.limits))
        return search(graph, given.book, given.kit.stop)


@dataclass(frozen=True)
class KtoSearch(RepairingSearch):
    """The search with KTO from the straight line on colliding edges (those whose via search failed
    too).

    Attributes:
        repairs: colliding edges that get KTO (``MotionOptions.max_kto``).
    """

    repairs: int = 3
    name = "kto"
    settings = ("max_kto",)
    repair = KtoRepair


@dataclass(frozen=True)
class Rescue(Strategy):
    """More via searches, on colliding edges none was tried on, one tour at a time
    (:func:`~drake_bpo.pipeline.motion.searches.complete`; the strategies before it run exactly as without it,
    so every tour they find is unchanged).

    Attributes:
        repairs: via searches (``MotionOptions.rescue_repairs``); 0 turns it off.
    """

    repairs: int = 24
    name = "rescue"
    settings = ("rescue_repairs",)

    def run(self, given: StrategyInput) -> Tour | None:
        if not (self.repairs > 0 and given.kit.in_time()):
            return None
        return complete(given.graph, given.book, given.kit.stop, ViaRepair(given.kit, self.repairs))


#: the strategies in the order the planner tries them: the one place that order is stated
STRATEGIES: tuple[type[Strategy], ...] = (StraightSearch, ViaSearch, ShiftedNodes, KtoSearch, Rescue)


def default_strategies(options: MotionOptions) -> tuple[Strategy, ...]:
    """The motion stage's strategies (:data:`STRATEGIES`, in their order), each with its settings from
    ``options``."""
    return tuple(cls.from_options(options) for cls in STRATEGIES)
