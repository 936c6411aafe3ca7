"""Collision-free motion through the goals, without RRT: the best tour over every goal's postures.

Given the collision-free postures of each goal (``drake_bpo.ik``), choose one configuration per goal —
and, where the task leaves it free, the order of the goals — so that the closed tour (the last goal →
the first → … → the last) is collision-free and as fast as possible. Step 1 builds the tour graph and
its :class:`EdgeBook` (one base pose's :class:`PlanState`); steps 3–6 are the :class:`Strategy` s of
:attr:`MotionPlanner.strategies` (:func:`default_strategies`: :class:`StraightSearch`,
:class:`ViaSearch`, :class:`ShiftedNodes`, :class:`KtoSearch`, :class:`Rescue`), tried in that order
until one returns a tour; the name of the one that did is ``MotionResult.strategy``:

1. **Nodes.** Each posture and its 2π-shifted twins nearest to every posture of the other goals (and to
   0) are the nodes of its goal (:meth:`MotionPlanner.nodes`); a twin is the same pose, reached by
   turning some joints the other way round.
2. **Best tour by the bound.** The cost of an edge is the exact rest-to-rest straight-line time (a lower
   bound for any path between its end configurations, ``drake_bpo.timing``). For a given goal order
   the fastest choice of one node per goal is a shortest cycle in the layered graph, found by dynamic
   programming (min-plus products, :func:`best_cycle`). With a free order, every cyclic order is a
   candidate up to ``exact_order_goals`` goals ((n−1)!/2 of them: 1, 3, 12, 60, 360 for 3–7 goals),
   searched lazily: orders are ranked by a goal-level bound (each edge at its cheapest node pair) and
   only the most promising are solved exactly (:class:`TourGraph`). Beyond that, one order is chosen by
   Held–Karp on the goal-level bound (up to 12 goals; the task's order beyond), a heuristic.
3. **Lazy collision checks** (:class:`StraightSearch`). The best tour's edges are checked (each edge
   once, cached in the :class:`EdgeBook`); a colliding edge's cost becomes infinite and the search runs
   again, so the first tour whose straight edges are all free is the fastest all-straight tour.
4. **Via repairs** (:class:`ViaSearch`). Otherwise colliding edges are repaired as the search meets them,
   cheapest first: one via (the tool's retract poses — the TCP moved back along its tool axis, up, or
   sideways — then samples around the segment), then two vias; a repaired edge costs its via path's time,
   a failed one infinity, at most ``max_repairs`` repairs per base pose. The via paths of the chosen tour
   are smoothed by Drake's KinematicTrajectoryOptimization (KTO) when KTO finds a faster path that passes
   a dense re-check (MEASURED.md: KTO from a via comes within ~1% of the straight-line bound).
5. **Last resorts.** The 2π-shifted versions in J1–J3 of the nodes of the best tour by the bound (the
   other way round at the base, shoulder or elbow often clears the robot's own links), straight only
   (:class:`ShiftedNodes`); then KTO from the straight line for up to ``max_kto`` edges
   (:class:`KtoSearch`).
6. **Rescue** (:class:`Rescue`). When all of that failed: up to ``rescue_repairs`` more via searches, on
   colliding edges none was tried on, one tour at a time (:meth:`PlanState.complete`): the best tour
   under the current costs has each of its colliding edges repaired in turn and is taken as soon as all
   are usable, the next best only after a repair failed. Step 4 instead searches again after every
   repair, and since a via path costs more than the straight bound, the next best tour is often another
   posture combination: in the 50 motion failures of ``studies/bench_solver.py`` under the 12 mm planning
   margin, 250 of their 600 via searches found a via and yet no tour was completed (95% of the straight
   edges checked collide; ``studies/motion_failures.py``). The rescue runs only after every step above
   has failed, so a base pose they solve keeps its tour exactly.

Every choice is deterministic (ties go to the lower index; via samples come from a generator seeded by
the caller, see ``drake_bpo.solver``), so a base pose always gets the same tour.

What the search costs: with N nodes per goal and n goals, the bound of all edges is O(n² N²) straight-line
times (vectorized), and one exact order O(n N³) (about 0.1 ms for N = 40, n = 5); a free order multiplies
that by the orders actually solved (a few, at most (n−1)!/2) and each colliding edge found reruns the
search. ``studies/bench_cost.py`` prints the stage's time for 3, 5 and 10 goals. The repairs dominate a
failing search: ~0.1 s per via search that finds nothing (200 samples and the two-via search), so the
counts (``max_repairs`` + ``rescue_repairs`` via searches, ``max_kto`` KTO solves) bound it.

The edge book holds every edge's :class:`Edge` state and repair, the collision checks made and the
repairs of each kind (:class:`Repair`) left; a repairing strategy sets its budget from its own option
(``ViaSearch.repairs`` = ``max_repairs``, ``KtoSearch.repairs`` = ``max_kto``, ``Rescue.repairs`` =
``rescue_repairs``). Adding or reordering a step is a change to :func:`default_strategies` (or a
planner built with its own ``strategies``).

A segment is a list of :class:`Piece` s: straight joint lines or smooth paths (KTO's B-splines), each
timed rest-to-rest by ``drake_bpo.timing`` (:func:`drake_bpo.timing.time_plan`); its method is a
:class:`Method`.

Units: rad, s, m. Configurations are arm joint vectors q (J1..Jn): the planner works on the scene
placed at the base pose (``drake_bpo.scene.PlacedScene``, ``scene.at(X_WB)``), which the caller binds
once per evaluation; its edge book, repairs and KTO all query that.
"""

from __future__ import annotations

import enum
import heapq
import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform
from pydrake.planning import KinematicTrajectoryOptimization
from pydrake.solvers import SnoptSolver
from pydrake.trajectories import BsplineTrajectory, PiecewisePolynomial

from drake_bpo.errors import check_ranges
from drake_bpo.ik import dls_step_at
from drake_bpo.robot import sample_configuration
from drake_bpo.scene import PlacedScene, Scene
from drake_bpo.timing import straight_line_time, straight_line_times

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class MotionOptions:
    """Settings of the motion stage. Each strategy takes its own from here (:func:`default_strategies`):
    ``max_repairs`` → :class:`ViaSearch`, ``shifted`` → :class:`ShiftedNodes`, ``max_kto`` →
    :class:`KtoSearch`, ``rescue_repairs`` → :class:`Rescue`; the via search's settings are grouped
    as :attr:`vias`, KTO's as :attr:`kto`.

    Attributes:
        max_repairs: colliding edges that get a via search, per base pose.
        max_kto: colliding edges that get KTO from the straight line, per base pose.
        rescue_repairs: colliding edges that get a via search after every step above has failed (the
            rescue, the last resort), per base pose; edges whose via search or KTO failed before are
            not tried again. 0 turns it off. Measured on the 50 motion failures of bench_solver under
            the 12 mm planning margin: 41 rescued (median 3.8 s CPU per evaluation, from 2.8 s).
        exact_order_goals: with a free goal order, every cyclic order is searched up to this many goals.
        kto_control_points: control points of a KTO segment.
        kto_clearance_samples: normalized times at which KTO constrains the clearance.
        kto_margin_share: KTO's clearance constraint demands the scene's margin plus this [m], so that
            its path passes the dense re-check at the margin between its constrained samples.
        dense_samples: samples along an optimized path for the dense re-check (plus edge checks
            between consecutive samples at the checker's step).
        retract_distances: distances [m] by which the TCP moves away (see :meth:`MotionPlanner.retracts`)
            to make the retract via configurations of an edge's end points.
        via_samples: random via configurations tried per colliding edge (one-via and two-via search each).
        via_spread: standard deviation [rad] of via samples around the segment's midpoint.
        via_uniform_share: the share of via samples drawn uniformly from the joint box instead.
        two_via_keep: how many one-sided via candidates the two-via search keeps from each end.
        shifted: when via repairs fail, try the 2π-shifted versions in J1–J3 of the best tour's nodes.
        smooth: optimize the via paths of the chosen tour with KTO.
        time_limit: CPU seconds for the whole motion stage of one base pose, or None (the default):
            no limit of its own, only the evaluation's ``timeout`` and an optimizer's deadline. The
            counts above bound the work; a limit that binds makes the result depend on the machine's
            speed (at 2 s, the default until 2026-12-16, the same base of hard 7 cost 20.14 s, 18.73 s
            or failed, as the limit cut through its via repairs; measured: motion searches that fail
            end by the counts after 2.3-4.7 s of CPU, with the rescue: evaluations of the 9 bench
            failures it does not save take 4.5-6.1 s of CPU, median 5.5 s, and one heavy scene hits
            the 10 s ``timeout``; ``studies/motion_failures.py``).
    """

    max_repairs: int = 12
    max_kto: int = 3
    rescue_repairs: int = 24
    exact_order_goals: int = 7
    kto_control_points: int = 10
    kto_clearance_samples: int = 24
    kto_margin_share: float = 0.001
    dense_samples: int = 200
    retract_distances: tuple[float, ...] = (0.1, 0.2, 0.35)
    via_samples: int = 200
    via_spread: float = 0.8
    via_uniform_share: float = 0.25
    two_via_keep: int = 12
    shifted: bool = True
    smooth: bool = True
    time_limit: float | None = None

    def __post_init__(self) -> None:
        check_ranges(self, positive=("kto_control_points", "dense_samples", "time_limit"),
                     fractions=("via_uniform_share",))

    @property
    def vias(self) -> "ViaOptions":
        """The settings of the via search (one group of the fields above)."""
        return ViaOptions(self.retract_distances, self.via_samples, self.via_spread, self.via_uniform_share,
                          self.two_via_keep)

    @property
    def kto(self) -> "KtoOptions":
        """The settings of every KTO solve: repairs and smoothing (one group of the fields above)."""
        return KtoOptions(self.kto_control_points, self.kto_clearance_samples, self.kto_margin_share,
                          self.dense_samples)


@dataclass(frozen=True)
class ViaOptions:
    """The via search's settings (:attr:`MotionOptions.vias`; see :class:`MotionOptions` for each):
    ``retract_distances`` [m], ``samples`` (``via_samples``), ``spread`` [rad] (``via_spread``),
    ``uniform_share`` (``via_uniform_share``), ``two_via_keep``."""

    retract_distances: tuple[float, ...]
    samples: int
    spread: float
    uniform_share: float
    two_via_keep: int


@dataclass(frozen=True)
class KtoOptions:
    """KTO's settings (:attr:`MotionOptions.kto`; see :class:`MotionOptions` for each):
    ``control_points``, ``clearance_samples``, ``margin_share`` [m] (the ``kto_`` fields) and
    ``dense_samples``."""

    control_points: int
    clearance_samples: int
    margin_share: float
    dense_samples: int


class Method(enum.StrEnum):
    """How a segment moves (:attr:`Piece.method`, the keys of :attr:`MotionResult.repairs`)."""
    STRAIGHT = "straight"          # a straight joint line
    VIA = "via"                    # stopping at one via configuration
    TWO_VIAS = "two vias"          # stopping at two via configurations
    VIA_KTO = "via+kto"            # a one-via path smoothed by KTO
    TWO_VIAS_KTO = "two vias+kto"  # a two-via path smoothed by KTO
    KTO = "kto"                    # KTO from the straight line

    @staticmethod
    def of_vias(count: int, smoothed: bool = False) -> "Method":
        """The method of a path through ``count`` (1 or 2) vias, smoothed by KTO or not."""
        if count == 1:
            return Method.VIA_KTO if smoothed else Method.VIA
        return Method.TWO_VIAS_KTO if smoothed else Method.TWO_VIAS


@dataclass
class Piece:
    """One rest-to-rest piece of motion: a straight line (``path`` None) or a smooth path q(s),
    s ∈ [0, 1], as a pydrake trajectory (a B-spline) in arm joint space [rad]. A via path smoothed by
    KTO keeps the via path it smooths as ``fallback`` (its straight pieces, each checked free): the
    timing takes those when the smooth path cannot be timed."""

    q_start: np.ndarray
    q_end: np.ndarray
    path: object | None = None
    method: Method = Method.STRAIGHT
    fallback: "tuple[Piece, ...]" = ()


@dataclass(kw_only=True)
class MotionResult:
    """The tour: ``order`` lists the goal indices (task order) in the order visited; ``configurations[k]``
    is the configuration at goal ``order[k]`` and ``segments[k]`` the pieces that move from the goal
    visited before it (the last one for k = 0) to it.

    ``repairs`` counts segments per method (the values of :class:`Method`: 'straight', 'via', 'two
    vias', 'via+kto', 'two vias+kto', 'kto'); ``nodes`` is the number of tour nodes per goal (task
    order); ``strategy`` names the strategy that found the tour ('' when none did)."""

    success: bool
    order: list[int] = field(default_factory=list)
    configurations: list[np.ndarray] = field(default_factory=list)
    segments: list[list[Piece]] = field(default_factory=list)
    lower_bound: float = math.inf  # sum of the chosen edges' costs [s] (straight-line or via times)
    reason: str = ""
    repairs: dict[str, int] = field(default_factory=dict)
    edge_checks: int = 0
    nodes: list[int] = field(default_factory=list)
    strategy: str = ""


def cyclic_orders(n: int) -> list[tuple[int, ...]]:
    """Every cyclic order of goals 0..n-1 once: goal 0 first, and of an order and its reverse (the same
    cycle backwards, with the same straight-line times) only the one whose second goal is smaller than
    its last. (n−1)!/2 orders for n ≥ 3."""
    if n <= 2:
        return [tuple(range(n))]
    return [(0, *p) for p in itertools.permutations(range(1, n)) if p[0] < p[-1]]


def held_karp_order(D: np.ndarray) -> tuple[int, ...]:
    """The shortest closed tour through every goal for the symmetric goal-to-goal costs D (n × n),
    exactly, by Held–Karp's dynamic programming over subsets (O(2ⁿ n²)); starts at goal 0."""
    n = len(D)
    if n <= 3:
        return tuple(range(n))
    full = 1 << (n - 1)
    best = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=int)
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
                    best[S | kb, k], parent[S | kb, k] = v, j
    S = full - 1
    j = int(np.argmin(best[S, 1:] + D[1:, 0])) + 1
    tour = []
    while j > 0:
        tour.append(j)
        S, j = S & ~(1 << (j - 1)), parent[S, j]
    return (0, *reversed(tour))


def best_cycle(mats: list[np.ndarray]) -> tuple[float, list[int]]:
    """The cheapest closed walk through layers 0 → 1 → … → n−1 → 0 choosing one node per layer, for
    edge-cost matrices ``mats[k]`` (layer k → layer k+1 mod n; ``mats[k].shape == (N_k, N_k+1)``).
    Returns (cost, node index per layer); ties go to the lower indices. Dynamic programming over
    min-plus products: O(n N³)."""
    n = len(mats)
    if n == 1:
        d = np.diagonal(mats[0])
        s = int(np.argmin(d))
        return float(d[s]), [s]
    accs = [mats[0]]  # accs[k][s, j]: cheapest walk from node s of layer 0 to node j of layer k + 1
    for k in range(1, n):
        accs.append((accs[-1][:, :, None] + mats[k][None, :, :]).min(axis=1))
    diag = np.diagonal(accs[-1])
    s = int(np.argmin(diag))
    value = float(diag[s])
    nodes = [s]  # backwards from layer n (= layer 0): node of layer k from the walk's cost to it
    cur = s
    for k in range(n - 1, 0, -1):
        cur = int(np.argmin(accs[k - 1][s, :] + mats[k][:, cur]))
        nodes.append(cur)
    return value, [nodes[0]] + nodes[:0:-1]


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
    state: Edge = Edge.UNKNOWN
    repair: "list[np.ndarray] | Piece | None" = None  # via waypoints (start→end) or a KTO Piece


@dataclass
class Tour:
    """A closed tour: goals in visiting order and the node index of each (positionally)."""
    cost: float
    order: tuple[int, ...]
    nodes: list[int]

    def edges(self) -> list[tuple[int, int, int, int]]:
        """(goal a, node a, goal b, node b) of each edge, in visiting order (edge k ends at position k)."""
        n = len(self.order)
        return [(self.order[k - 1], self.nodes[k - 1], self.order[k], self.nodes[k]) for k in range(n)]


def _key(a: int, i: int, b: int, j: int) -> tuple[int, int, int, int]:
    """An undirected edge's key: its lower goal index first."""
    return (a, i, b, j) if a < b or (a == b and i <= j) else (b, j, a, i)


class TourGraph:
    """Nodes per goal, the cost of each edge between nodes of two goals, and the best tour.

    An edge costs its straight-line time [s] until :meth:`set_cost` says otherwise (infinity for a
    colliding edge, a via path's time for a repaired one). :meth:`best_tour` is exact under the current
    costs for the orders it considers (see the module doc); it keeps its ranking of orders between
    calls while costs only rise."""

    def __init__(self, nodes: list[list[np.ndarray]], v_max: np.ndarray, a_max: np.ndarray,
                 orders: list[tuple[int, ...]] | None):
        self.nodes = nodes
        self.v_max, self.a_max = v_max, a_max
        self._orders = orders
        self._base: dict[tuple[int, int], np.ndarray] = {}
        self._cost: dict[tuple[int, int], np.ndarray] = {}
        self._override: dict[tuple[int, int, int, int], float] = {}
        self._heap: list | None = None
        self._version = 0

    @property
    def num_goals(self) -> int:
        return len(self.nodes)

    def straight(self, a: int, b: int) -> np.ndarray:
        """Straight-line times [s] between every node of goal a (rows) and of goal b (columns)."""
        if a > b:
            return self.straight(b, a).T
        if (a, b) not in self._base:
            A, B = np.array(self.nodes[a]), np.array(self.nodes[b])
            t = straight_line_times(np.repeat(A, len(B), axis=0), np.tile(B, (len(A), 1)), self.v_max, self.a_max)
            self._base[(a, b)] = np.asarray(t, float).reshape(len(A), len(B))
        return self._base[(a, b)]

    def cost(self, a: int, b: int) -> np.ndarray:
        """Current edge costs [s] between the nodes of goals a and b (rows a, columns b)."""
        if a > b:
            return self.cost(b, a).T
        if (a, b) not in self._cost:
            c = self.straight(a, b).copy()
            for (ga, i, gb, j), v in self._override.items():
                if (ga, gb) == (a, b):
                    c[i, j] = v
                    if a == b:
                        c[j, i] = v
            self._cost[(a, b)] = c
        return self._cost[(a, b)]

    def set_cost(self, a: int, i: int, b: int, j: int, value: float) -> None:
        """Set the cost [s] of the edge between node i of goal a and node j of goal b (both ways)."""
        key = _key(a, i, b, j)
        old = self.cost(key[0], key[2])[key[1], key[3]]
        self._override[key] = value
        c = self.cost(key[0], key[2])
        c[key[1], key[3]] = value
        if key[0] == key[2]:
            c[key[3], key[1]] = value
        self._version += 1
        if value < old:
            self._heap = None  # a bound went down: rank the orders again

    def add_nodes(self, k: int, qs: list[np.ndarray]) -> int:
        """Append configurations to goal k's nodes (skipping ones it has); returns how many were added.
        Existing node indices, and so edge records, stay valid."""
        added = 0
        have = {tuple(np.round(c, 9)) for c in self.nodes[k]}
        for q in qs:
            key = tuple(np.round(q, 9))
            if key not in have:
                have.add(key)
                self.nodes[k].append(q)
                added += 1
        if added:
            for key in [key for key in self._base if k in key]:
                del self._base[key]
                self._cost.pop(key, None)
            self._heap = None
            self._version += 1
        return added

    def orders(self) -> list[tuple[int, ...]]:
        """The goal orders the search considers (fixed at the first call)."""
        if self._orders is None:
            n = self.num_goals
            if n <= 7:
                self._orders = cyclic_orders(n)
            elif n <= 12:
                D = np.array([[self.cost(a, b).min() if a != b else 0.0 for b in range(n)] for a in range(n)])
                self._orders = [held_karp_order(D)]
            else:
                self._orders = [tuple(range(n))]
        return self._orders

    def _exact(self, order: tuple[int, ...]) -> tuple[float, list[int]]:
        """The best node choice for one order; the cycle is rotated to start at its smallest goal
        (the DP's cost is linear in the first layer's size)."""
        n = len(order)
        r = min(range(n), key=lambda k: (len(self.nodes[order[k]]), k))
        rot = order[r:] + order[:r]
        value, nodes = best_cycle([self.cost(rot[k], rot[(k + 1) % n]) for k in range(n)])
        nodes = nodes[n - r:] + nodes[:n - r]
        return value, nodes

    def _bound(self, order: tuple[int, ...]) -> float:
        n = len(order)
        if n == 1:
            return 0.0
        return float(sum(self.cost(order[k], order[(k + 1) % n]).min() for k in range(n)))

    def best_tour(self) -> Tour | None:
        """The cheapest tour under the current costs (None when every tour has an infinite cost)."""
        orders = self.orders()
        if len(orders) == 1:
            value, nodes = self._exact(orders[0])
            return Tour(value, orders[0], nodes) if math.isfinite(value) else None
        if self._heap is None:
            self._heap = [(self._bound(o), -1, k, None) for k, o in enumerate(orders)]
            heapq.heapify(self._heap)
        while self._heap:
            value, version, k, nodes = self._heap[0]
            if not math.isfinite(value):
                return None
            if version == self._version:
                return Tour(value, orders[k], nodes)
            heapq.heappop(self._heap)
            exact, nodes = self._exact(orders[k])
            heapq.heappush(self._heap, (exact, self._version, k, nodes))
        return None


class Repair(enum.Enum):
    """What a search does with a colliding edge it meets."""
    NONE = 0  # nothing: the edge cannot be used (the straight-only searches)
    VIA = 1   # a via search (:meth:`MotionPlanner.via_path`)
    KTO = 2   # KTO from the straight line (:meth:`MotionPlanner.optimize`)


class EdgeBook:
    """What is known of each edge of one base pose's tour graph: its state, its repair, the number of
    collision checks made, and how many repairs of each kind are left (``budget``, set by the
    strategy that repairs). Edges are undirected; a straight edge is always checked from its lower
    goal."""

    def __init__(self, placed: PlacedScene, graph: TourGraph):
        self.placed, self.graph = placed, graph
        self.records: dict[tuple[int, int, int, int], EdgeRecord] = {}
        self.checks = 0
        self.budget: dict[Repair, int] = {Repair.VIA: 0, Repair.KTO: 0}

    def record(self, a: int, i: int, b: int, j: int) -> EdgeRecord:
        return self.records.setdefault(_key(a, i, b, j), EdgeRecord())

    def ends(self, a: int, i: int, b: int, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The edge's end configurations [rad], from its lower goal (the direction of its record)."""
        ka, ki, kb, kj = _key(a, i, b, j)
        return self.graph.nodes[ka][ki], self.graph.nodes[kb][kj]

    def check(self, a: int, i: int, b: int, j: int, coarse: bool = False) -> EdgeRecord:
        """The edge's record, its straight line checked first if it was not: with ``coarse`` only the
        scene's coarse pass (a collision found there is certain; a pass leaves it SCREENED)."""
        rec = self.record(a, i, b, j)
        if rec.state in (Edge.UNKNOWN, Edge.SCREENED) and not (coarse and rec.state is Edge.SCREENED):
            self.checks += 1
            qa, qb = self.ends(a, i, b, j)
            if coarse:
                free = self.placed.edge_free(qa, qb, coarse=True)
                rec.state = Edge.SCREENED if free else Edge.COLLIDING
            else:
                free = self.placed.edge_free(qa, qb)
                rec.state = Edge.FREE if free else Edge.COLLIDING
        return rec

    def take(self, repair: Repair) -> bool:
        """Use one repair of this kind: False when none is left."""
        if self.budget[repair] <= 0:
            return False
        self.budget[repair] -= 1
        return True

    def reopen(self, states: tuple[Edge, ...]) -> None:
        """Let edges in these states cost their straight-line time again (a repair may use them)."""
        for (a, i, b, j), rec in self.records.items():
            if rec.state in states:
                self.graph.set_cost(a, i, b, j, float(self.graph.straight(a, b)[i, j]))


#: the states of an edge a tour may use
USABLE = (Edge.FREE, Edge.VIA, Edge.KTO)
#: the states of an edge each kind of repair is tried on
REPAIRABLE = {Repair.NONE: (), Repair.VIA: (Edge.COLLIDING,), Repair.KTO: (Edge.COLLIDING, Edge.NO_VIA)}


def _check_edges(book: EdgeBook, edges: list[tuple[int, int, int, int]], *, stop_at_collision: bool) -> None:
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


def _reverse_piece(p: Piece) -> Piece:
    """The same piece travelled backwards (a clamped uniform B-spline reversed exactly)."""
    if p.path is None:
        return Piece(p.q_end, p.q_start, None, p.method)
    ctrl = [np.asarray(c) for c in p.path.control_points()][::-1]
    return Piece(p.q_end, p.q_start, BsplineTrajectory(p.path.basis(), ctrl), p.method)


@dataclass
class PlanState:
    """The planning of one base pose, which the strategies share: the tour graph, its edge book, the
    via samples' random numbers, the CPU stop time [s] (``time.process_time()``) and the first tour
    by the straight-line bound."""

    planner: "MotionPlanner"
    graph: TourGraph
    book: EdgeBook
    rng: np.random.Generator
    stop: float
    first: Tour | None

    def in_time(self) -> bool:
        """True while the stop time has not come."""
        return time.process_time() < self.stop

    def repair(self, repair: Repair, a: int, i: int, b: int, j: int, rec: EdgeRecord) -> float:
        """Try to repair a colliding edge: sets its record and returns its new cost [s] (inf when it
        cannot be used: not repairable this way, no repair of the kind left, or the repair failed)."""
        if rec.state not in REPAIRABLE[repair] or not self.book.take(repair):
            return math.inf
        planner = self.planner
        qa, qb = self.book.ends(a, i, b, j)
        if repair is Repair.VIA:
            way = planner.via_path(self.book.placed, qa, qb, self.rng, self.stop)
            if way is None:
                rec.state = Edge.NO_VIA
                return math.inf
            rec.state, rec.repair = Edge.VIA, way
            return planner._path_time(way)
        path = planner.optimize(self.book.placed, [qa, qb])
        if path is None:
            rec.state = Edge.FAILED
            return math.inf
        rec.state, rec.repair = Edge.KTO, Piece(qa, qb, path, Method.KTO)
        return planner._time(qa, qb)

    def search(self, repair: Repair) -> Tour | None:
        """The cheapest tour whose every edge is free or repaired: take the best tour under the current
        costs, check its unchecked edges (the full check only for a tour that passes the coarse pass),
        hand each colliding one to :meth:`repair` (which sets the record and the edge's new cost, inf
        when it cannot be used), and repeat until the best tour's edges are all usable. After a repair
        attempt (costly) the search starts again before the next; with ``Repair.NONE`` every colliding
        edge of the tour is blocked at once. None at the stop time or when no tour is left."""
        return self._tour(repair, finish=False)

    def complete(self, repair: Repair) -> Tour | None:
        """A tour whose every edge is free or repaired, one tour at a time: take the best tour under the
        current costs, check every edge of it, repair its colliding edges in turn and return it as soon
        as all are usable (at its new cost); after a failed repair, search again. Unlike
        :meth:`search`, which re-ranks after each repair (a repaired edge costs more, so the next best
        tour is often another one), this finishes the tour it has begun: fewer repairs per tour found,
        but not the best tour. None at the stop time or when no tour is left."""
        return self._tour(repair, finish=True)

    def _tour(self, repair: Repair, *, finish: bool) -> Tour | None:
        """:meth:`complete` when ``finish``, else :meth:`search`."""
        graph, book = self.graph, self.book
        skip = USABLE if finish else (*USABLE, Edge.SCREENED)
        while time.process_time() <= self.stop:
            tour = graph.best_tour()
            if tour is None:
                return None
            edges = tour.edges()
            _check_edges(book, edges, stop_at_collision=not finish)
            changed = False
            for a, i, b, j in edges:
                if time.process_time() > self.stop:
                    return None
                rec = book.record(a, i, b, j)
                if rec.state in skip:
                    continue
                cost = self.repair(repair, a, i, b, j, rec)
                graph.set_cost(a, i, b, j, cost)
                changed = True
                if (not math.isfinite(cost)) if finish else (repair is not Repair.NONE):
                    break
            else:
                if finish:
                    cost = sum(float(graph.cost(a, b)[i, j]) for a, i, b, j in edges)
                    return Tour(cost, tour.order, tour.nodes)
                if not changed:
                    return tour
        return None


# ---- the strategies ---------------------------------------------------------------------------------
class Strategy:
    """One step of the motion stage: :meth:`run` takes the planning state (and may change it: edge
    costs, nodes, repair budgets) and returns a tour whose every edge is usable, or None."""

    name = "strategy"

    def run(self, state: PlanState) -> Tour | None:
        raise NotImplementedError


@dataclass(frozen=True)
class StraightSearch(Strategy):
    """The fastest all-straight tour (colliding edges blocked)."""

    name = "straight"

    def run(self, state: PlanState) -> Tour | None:
        return state.search(Repair.NONE)


@dataclass(frozen=True)
class ViaSearch(Strategy):
    """The search with via repairs of colliding edges, cheapest first, searching again after each.

    Attributes:
        repairs: colliding edges that get a via search (``MotionOptions.max_repairs``).
    """

    repairs: int = 12
    name = "vias"

    def run(self, state: PlanState) -> Tour | None:
        state.book.budget[Repair.VIA] = self.repairs
        state.book.reopen((Edge.COLLIDING,))
        return state.search(Repair.VIA)


@dataclass(frozen=True)
class ShiftedNodes(Strategy):
    """The 2π-shifted versions in J1–J3 of the first tour's nodes (:meth:`MotionPlanner.shifted`) as
    more nodes, straight only.

    Attributes:
        enabled: ``MotionOptions.shifted``.
    """

    enabled: bool = True
    name = "shifted"

    def run(self, state: PlanState) -> Tour | None:
        if not (self.enabled and state.in_time()):
            return None
        graph, first = state.graph, state.first
        for g, k in zip(first.order, first.nodes):
            graph.add_nodes(g, state.planner.shifted(graph.nodes[g][k]))
        return state.search(Repair.NONE)


@dataclass(frozen=True)
class KtoSearch(Strategy):
    """The search with KTO from the straight line on colliding edges (those whose via search failed
    too).

    Attributes:
        repairs: colliding edges that get KTO (``MotionOptions.max_kto``).
    """

    repairs: int = 3
    name = "kto"

    def run(self, state: PlanState) -> Tour | None:
        state.book.budget[Repair.KTO] = self.repairs
        state.book.reopen((Edge.COLLIDING, Edge.NO_VIA))
        return state.search(Repair.KTO)


@dataclass(frozen=True)
class Rescue(Strategy):
    """More via searches, on colliding edges none was tried on, one tour at a time
    (:meth:`PlanState.complete`; the steps before it run exactly as without it, so every tour they
    find is unchanged).

    Attributes:
        repairs: via searches (``MotionOptions.rescue_repairs``); 0 turns it off.
    """

    repairs: int = 24
    name = "rescue"

    def run(self, state: PlanState) -> Tour | None:
        if not (self.repairs > 0 and state.in_time()):
            return None
        state.book.budget[Repair.VIA] = self.repairs
        state.book.reopen((Edge.COLLIDING,))
        return state.complete(Repair.VIA)


def default_strategies(options: MotionOptions) -> tuple[Strategy, ...]:
    """The motion stage's strategies, in the order they are tried (see the module doc), each with its
    settings from ``options``."""
    return (StraightSearch(),
            ViaSearch(options.max_repairs),
            ShiftedNodes(options.shifted),
            KtoSearch(options.max_kto),
            Rescue(options.rescue_repairs))


class MotionPlanner:
    """Plans the collision-free tour for one base pose (see the module doc)."""

    def __init__(self, scene: Scene, options: MotionOptions | None = None,
                 strategies: tuple[Strategy, ...] | None = None):
        self.scene = scene
        self.options = options or MotionOptions()
        self.vias, self.kto = self.options.vias, self.options.kto
        #: the strategies :meth:`plan` tries in turn (default: :func:`default_strategies`)
        self.strategies: tuple[Strategy, ...] = (default_strategies(self.options) if strategies is None
                                                 else tuple(strategies))
        lim = scene.limits
        self.v_max, self.a_max = lim.v_max, lim.a_max
        self.lower, self.upper = lim.q_lower, lim.q_upper
        self._context = scene.context  # shared, see Scene.context

    def _time(self, qa: np.ndarray, qb: np.ndarray) -> float:
        return straight_line_time(qa, qb, self.v_max, self.a_max)

    def _path_time(self, qs: list[np.ndarray]) -> float:
        return sum(self._time(qs[i], qs[i + 1]) for i in range(len(qs) - 1))

    # ---- nodes -------------------------------------------------------------------------------------
    def nodes(self, solutions: list[list[np.ndarray]]) -> list[list[np.ndarray]]:
        """Per goal, each posture and its 2π twins (joint by joint, within the limits) nearest to 0 and to
        the nearest posture (modulo 2π) of each other goal: the straight edge from a twin to the posture it
        was made for turns no joint by more than π when the limits allow it. (Twins toward every posture
        of every other goal were measured too: ~12 per posture instead of ~3, a 30× slower tour search,
        for tours rarely faster.)"""
        out = []
        if not solutions:
            return out
        for i, sols in enumerate(solutions):
            S = np.array(sols)  # (m, n) postures of goal i
            refs = [np.zeros((len(S), S.shape[1]))]
            for j, other in enumerate(solutions):
                if j != i:
                    O = np.array(other)
                    d = np.abs((O[None, :, :] - S[:, None, :] + math.pi) % TWO_PI - math.pi).max(axis=2)
                    refs.append(O[np.argmin(d, axis=1)])  # per posture of goal i, its nearest of goal j
            R = np.stack(refs, axis=1)  # (m, r, n)
            k = np.round((R - S[:, None, :]) / TWO_PI)  # turns toward each ref
            cand = S[:, None, :] + k * TWO_PI
            inside = (cand >= self.lower) & (cand <= self.upper)
            cand = np.where(inside, cand, S[:, None, :])
            flat = np.concatenate([S, cand.reshape(-1, S.shape[1])])  # the postures themselves first
            _, first = np.unique(np.round(flat, 9), axis=0, return_index=True)
            out.append([flat[j].copy() for j in sorted(first)])
        return out

    def shifted(self, q: np.ndarray, joints: tuple[int, ...] = (0, 1, 2)) -> list[np.ndarray]:
        """The 2π-shifted versions of q (within the limits) in the first three joints: going the other way
        round at the base, shoulder or elbow often clears the robot's own links where the short way
        hits them (measured: 8 of 18 failing tours of crowded tasks had an all-straight free tour among
        these)."""
        opts = [[q[j] + m * TWO_PI for m in (-1, 0, 1) if self.lower[j] <= q[j] + m * TWO_PI <= self.upper[j]]
                for j in joints]
        out = []
        for values in itertools.product(*opts):
            v = np.array(q, float)
            v[list(joints)] = values
            out.append(v)
        return out

    # ---- the search ---------------------------------------------------------------------------------
    def plan(self, placed: PlacedScene, solutions: list[list[np.ndarray]], rng: np.random.Generator,
             deadline: float | None = None, free_order: bool = False) -> MotionResult:
        """Choose the goal order (when ``free_order``), one configuration per goal and collision-free
        segments for the closed tour: the first of :attr:`strategies` that finds a tour gives it.

        Args:
            placed: the scene at the base pose (:meth:`Scene.at`).
            solutions: per goal (task order), collision-free IK postures [rad].
            rng: random numbers for via samples (the caller seeds it; see the module doc).
            deadline: absolute ``time.process_time()`` [s] after which planning gives up.
            free_order: choose the order of the goals too; otherwise they are visited in task order.
        """
        state = self.start(placed, solutions, rng, deadline, free_order)
        if state.first is None:
            return self.result(state, None, reason="no tour")
        for strategy in self.strategies:
            if (found := strategy.run(state)) is not None:
                return self.result(state, found, strategy=strategy.name)
        if time.process_time() > state.stop:
            return self.result(state, None, reason="motion time limit")
        return self.result(state, None, reason="no collision-free motion found")

    def start(self, placed: PlacedScene, solutions: list[list[np.ndarray]], rng: np.random.Generator,
              deadline: float | None = None, free_order: bool = False) -> PlanState:
        """The planning state of one base pose before any strategy ran (arguments as :meth:`plan`)."""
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
        return PlanState(self, graph, book, rng, stop, graph.best_tour())

    def result(self, state: PlanState, tour: Tour | None, *, reason: str = "", strategy: str = "") -> MotionResult:
        """The motion result of a found tour (its segments made, via paths smoothed) or of none."""
        graph, book = state.graph, state.book
        nodes = [len(c) for c in graph.nodes]
        if tour is None:
            return MotionResult(success=False, reason=reason, edge_checks=book.checks, nodes=nodes)
        segments, repairs = [], {}
        for a, i, b, j in tour.edges():
            pieces = self.segment(book, a, i, b, j, state.stop)
            segments.append(pieces)
            method = str(pieces[0].method)
            repairs[method] = repairs.get(method, 0) + 1
        return MotionResult(success=True, order=list(tour.order),
                            configurations=[graph.nodes[g][k] for g, k in zip(tour.order, tour.nodes)],
                            segments=segments, lower_bound=tour.cost, repairs=repairs,
                            edge_checks=book.checks, nodes=nodes, strategy=strategy)

    def segment(self, book: EdgeBook, a: int, i: int, b: int, j: int, stop: float) -> list[Piece]:
        """The pieces that move from node i of goal a to node j of goal b: a straight line, a via path
        (smoothed by KTO when that succeeds and is faster) or a KTO path."""
        graph = book.graph
        qa, qb = graph.nodes[a][i], graph.nodes[b][j]
        rec = book.record(a, i, b, j)
        forward = _key(a, i, b, j) == (a, i, b, j)
        if rec.state is Edge.FREE:
            return [Piece(qa, qb)]
        if rec.state is Edge.KTO:
            return [rec.repair if forward else _reverse_piece(rec.repair)]
        way = list(rec.repair) if forward else list(rec.repair)[::-1]
        return self.finish(book.placed, way, stop)

    def finish(self, placed: PlacedScene, way: "list[np.ndarray] | Piece", stop: float) -> list[Piece]:
        """The pieces of one segment: a straight line, a via path smoothed by KTO when that succeeds
        and is faster, or the via path itself (stopping at each via)."""
        if isinstance(way, Piece):
            return [way]
        if len(way) == 2:
            return [Piece(way[0], way[1])]
        vias = len(way) - 2
        straight = [Piece(way[i], way[i + 1], None, Method.of_vias(vias) if i == 0 else Method.STRAIGHT)
                    for i in range(len(way) - 1)]
        if self.options.smooth and time.process_time() < stop:
            path = self.optimize(placed, way, max_duration=self._path_time(way))
            if path is not None:
                return [Piece(way[0], way[-1], path, Method.of_vias(vias, smoothed=True), tuple(straight))]
        return straight

    # ---- via repairs -------------------------------------------------------------------------------
    def via_path(self, placed: PlacedScene, qa: np.ndarray, qb: np.ndarray, rng: np.random.Generator,
                 stop: float) -> list[np.ndarray] | None:
        """[qa, via…, qb] with every straight edge collision-free (one via, else two), or None."""
        ra, rb = self.retracts(placed, qa), self.retracts(placed, qb)
        via = self.find_via(placed, qa, qb, rng, stop, ra + rb)
        if via is not None:
            return [qa, via, qb]
        vias = self.find_two_vias(placed, qa, qb, rng, stop, ra, rb)
        if vias is not None:
            return [qa, *vias, qb]
        return None

    #: retract directions: (frame, unit vector) — back along the tool axis first, then up, then sideways
    RETRACT_DIRECTIONS = (("T", (0.0, 0.0, -1.0)), ("W", (0.0, 0.0, 1.0)), ("T", (1.0, 0.0, 0.0)),
                          ("T", (-1.0, 0.0, 0.0)), ("T", (0.0, 1.0, 0.0)), ("T", (0.0, -1.0, 0.0)))

    def retract(self, placed: PlacedScene, q: np.ndarray, offset_W: np.ndarray, steps: int = 8) -> np.ndarray:
        """A configuration that moves the TCP from its pose at q by ``offset_W`` [m, world frame] with
        its orientation kept: damped-least-squares steps from q (approximate after ``steps``; a via
        needs no precision)."""
        X_WT0 = placed.tcp_pose(q, self._context)
        target = RigidTransform(X_WT0.rotation(), X_WT0.translation() + np.asarray(offset_W, float))
        qk = np.array(q, float)
        for _ in range(steps):
            q_next, _, e = dls_step_at(placed, self._context, qk, target, damping=0.01)
            if np.linalg.norm(e) < 1e-4:
                break
            qk = q_next
        return qk

    def retracts(self, placed: PlacedScene, q: np.ndarray) -> list[np.ndarray]:
        """Retract configurations of q: the TCP moved back along its tool axis (−z of T), up (+z of
        W), then along ±x and ±y of T, by each of ``retract_distances`` [m], orientation kept. Only
        those that are collision-free and reachable from q by a free straight edge (coarse screen),
        in that order; along one direction, farther ones only after nearer ones passed."""
        R_WT = placed.tcp_pose(q, self._context).rotation().matrix()
        out = []
        for frame, u in self.RETRACT_DIRECTIONS:
            direction = R_WT @ np.asarray(u) if frame == "T" else np.asarray(u)
            for d in self.vias.retract_distances:
                r = self.retract(placed, q, d * direction)
                if not (placed.collision_free(r) and placed.edge_free(q, r, coarse=True)):
                    break
                out.append(r)
        return out

    def _free_vias(self, placed: PlacedScene, qa, qb, rng):
        """``via_samples`` via samples for the edge qa → qb (see ``via_spread``), the collision-free ones."""
        for v in self._sample_vias(qa, qb, rng, self.vias.samples):
            if placed.collision_free(v):
                yield v

    def _sample_vias(self, qa, qb, rng, count):
        mid = 0.5 * (qa + qb)
        n_near = int(round(count * (1.0 - self.vias.uniform_share)))
        for i in range(count):
            if i < n_near:
                v = mid + rng.normal(0.0, self.vias.spread, size=mid.shape)
            else:
                v = sample_configuration(rng, self.lower, self.upper)
            yield np.clip(v, self.lower, self.upper)

    def find_via(self, placed: PlacedScene, qa, qb, rng, stop, first: list[np.ndarray] = ()) -> np.ndarray | None:
        """A configuration v with qa → v and v → qb both straight and free: the fastest of the first
        three found (the ``first`` candidates, then samples), screened with the coarse edge check and
        confirmed at full resolution."""
        found: list[tuple[float, np.ndarray]] = []

        for v in itertools.chain(first, self._free_vias(placed, qa, qb, rng)):
            if time.process_time() > stop or len(found) >= 3:
                break
            if placed.edge_free(qa, v, coarse=True) and placed.edge_free(v, qb, coarse=True):
                found.append((self._path_time([qa, v, qb]), v))
        for _, v in sorted(found, key=lambda f: f[0]):
            if placed.edge_free(qa, v) and placed.edge_free(v, qb):
                return v
        return None

    def find_two_vias(self, placed: PlacedScene, qa, qb, rng, stop, retracts_a: list[np.ndarray] = (),
                      retracts_b: list[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray] | None:
        """Two via configurations v1, v2: qa → v1 → v2 → qb all straight and free. Candidates are the
        retract configurations of qa (for v1) and qb (for v2) and samples; each new candidate is tested
        only against those kept so far (every pair once), with the coarse screen, and the first pair
        found is confirmed at full resolution."""
        from_a: list[np.ndarray] = []
        to_b: list[np.ndarray] = []
        keep = self.vias.two_via_keep

        def confirmed(v1, v2) -> bool:
            return placed.edge_free(qa, v1) and placed.edge_free(v1, v2) and placed.edge_free(v2, qb)

        def stream():
            yield from ((v, "a") for v in retracts_a)
            yield from ((v, "b") for v in retracts_b)
            yield from ((v, "ab") for v in self._free_vias(placed, qa, qb, rng))

        for v, side in stream():
            if time.process_time() > stop:
                return None
            if "a" in side and len(from_a) < keep and placed.edge_free(qa, v, coarse=True):
                for v2 in to_b:
                    if placed.edge_free(v, v2, coarse=True) and confirmed(v, v2):
                        return v, v2
                from_a.append(v)
            if "b" in side and len(to_b) < keep and placed.edge_free(v, qb, coarse=True):
                for v1 in from_a:
                    if v1 is not v and placed.edge_free(v1, v, coarse=True) and confirmed(v1, v):
                        return v1, v
                to_b.append(v)
        return None

    def optimize(self, placed: PlacedScene, waypoints: list[np.ndarray], max_duration: float | None = None):
        """KTO from qa to qb (first and last waypoint), warm-started from the waypoint polyline, with
        velocity/acceleration bounds, a duration cost and clearance constraints; re-checked densely.
        ``max_duration`` [s] bounds the duration (a smoothed via path must beat the via path).
        Returns the path q(s), s ∈ [0, 1], as a BsplineTrajectory over the arm joints, or None."""
        scene, opt = self.scene, self.kto
        plant = scene.plant
        nq = plant.num_positions()
        qa, qb = waypoints[0], waypoints[-1]
        full = [placed.full_q(w) for w in waypoints]
        lb_time = self._path_time(waypoints)  # the polyline's time, stopping at every waypoint
        n_ctrl = max(opt.control_points, 2 * len(waypoints) + 2)  # room to bend at every via
        kto = KinematicTrajectoryOptimization(nq, n_ctrl, spline_order=4)
        prog = kto.get_mutable_prog()
        kto.AddDurationCost(1.0)
        lo = plant.GetPositionLowerLimits().copy()
        hi = plant.GetPositionUpperLimits().copy()
        lo[scene.base_q_index] = full[0][scene.base_q_index]
        hi[scene.base_q_index] = full[0][scene.base_q_index]
        kto.AddPositionBounds(lo, hi)
        vmax = np.full(nq, 1e-6)
        amax = np.full(nq, 1e-6)
        vmax[scene.arm_v_index] = self.v_max
        amax[scene.arm_v_index] = self.a_max
        kto.AddVelocityBounds(-vmax, vmax)
        kto.AddAccelerationBounds(-amax, amax)
        kto.AddDurationConstraint(0.5 * self._time(qa, qb),
                                  max_duration if max_duration is not None else max(4.0 * lb_time, 1.0))
        kto.AddPathPositionConstraint(full[0], full[0], 0.0)
        kto.AddPathPositionConstraint(full[-1], full[-1], 1.0)
        # No zero path-velocity at the ends: Toppra makes the motion rest-to-rest through ṡ, and a path
        # whose dq/ds vanishes at an end point is degenerate for it.
        # One constraint per scene, in its context: building one (or a context) visits every pair of
        # obstacles, per call.
        collision = scene.minimum_distance_constraint(scene.options.margin + opt.margin_share, 0.05)
        for s in np.linspace(0.0, 1.0, opt.clearance_samples)[1:-1]:
            kto.AddPathPositionConstraint(collision, float(s))
        # Warm start: the polyline through the waypoints, as control points.
        s_way = np.linspace(0.0, 1.0, len(full))
        guess_pp = PiecewisePolynomial.FirstOrderHold(s_way, np.array(full).T)
        ctrl0 = [guess_pp.value(s).reshape(nq, 1) for s in np.linspace(0.0, 1.0, n_ctrl)]
        kto.SetInitialGuess(BsplineTrajectory(kto.basis(), ctrl0))
        prog.SetInitialGuess(kto.duration(), max(min(lb_time, max_duration or lb_time), 0.1))
        solver = SnoptSolver()
        prog.SetSolverOption(solver.solver_id(), "Major iterations limit", 60)
        try:
            result = solver.Solve(prog)
        except RuntimeError:
            return None
        if not result.is_success():
            return None
        # The path q(s), s in [0, 1]: KTO's own B-spline (C2, so Toppra sees its true curvature),
        # restricted to the arm's joints.
        ctrl = np.asarray(result.GetSolution(kto.control_points()))
        path = BsplineTrajectory(kto.basis(), [ctrl[scene.arm_q_index, k].reshape(-1, 1)
                                               for k in range(ctrl.shape[1])])
        ss = np.linspace(0.0, 1.0, opt.dense_samples)
        arm = np.array([path.value(s).ravel() for s in ss])
        if np.abs(arm[0] - qa).max() > 1e-6 or np.abs(arm[-1] - qb).max() > 1e-6:
            return None
        for k in range(len(arm) - 1):
            if not placed.edge_free(arm[k], arm[k + 1]):
                return None
        return path
