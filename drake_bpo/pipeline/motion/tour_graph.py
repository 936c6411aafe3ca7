"""The tour graph: the postures of every goal as nodes, and the best closed tour over them.

1. **Nodes** (:func:`posture_nodes`). Each posture and its 2π-shifted twins nearest to every posture of
   the other goals (and to 0) are the nodes of its goal; a twin is the same pose, reached by turning
   some joints the other way round. :func:`shifted_twins` gives the 2π-shifted versions in J1–J3 of one
   node (a last resort of the planner, ``ShiftedNodes``).
2. **Best tour by the bound** (:class:`TourGraph`). The cost of an edge is the exact rest-to-rest
   straight-line time (a lower bound for any path between its end configurations, ``drake_bpo.pipeline.timing``)
   until the planner sets it (infinity for a colliding edge, a via path's time for a repaired one).
   For a given goal order the fastest choice of one node per goal is a shortest cycle in the layered
   graph, found by dynamic programming (min-plus products, :func:`best_cycle`). With a free order, every
   cyclic order is a candidate up to ``exact_order_goals`` goals ((n−1)!/2 of them: 1, 3, 12, 60, 360
   for 3–7 goals, :func:`cyclic_orders`), searched lazily: orders are ranked by a goal-level bound (each
   edge at its cheapest node pair) and only the most promising are solved exactly. Beyond that, one
   order is chosen by Held–Karp on the goal-level bound (up to 12 goals, :func:`held_karp_order`; the
   task's order beyond), a heuristic.

What it costs: with N nodes per goal and n goals, the bound of all edges is O(n² N²) straight-line
times (vectorized), and one exact order O(n N³) (about 0.1 ms for N = 40, n = 5); a free order
multiplies that by the orders actually solved (a few, at most (n−1)!/2).

Edges are undirected: :func:`edge_key` names an edge by its lower goal first. Units: rad, s.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from drake_bpo.model.robot import Limits, wrap_angle
from drake_bpo.pipeline.timing import straight_line_times

TWO_PI = 2.0 * math.pi


def cyclic_orders(n: int) -> list[tuple[int, ...]]:
    """Every cyclic order of goals 0..n-1 once: goal 0 first, and of an order and its reverse (the same
    cycle backwards, with the same straight-line times) only the one whose second goal is smaller than
    its last. (n−1)!/2 orders for n ≥ 3."""
    if n <= 2:
        return [tuple(range(n))]
    return [(0, *p) for p in itertools.permutations(range(1, n)) if p[0] < p[-1]]


def held_karp_order(D: np.ndarray) -> tuple[int, ...]:
    """The shortest closed tour through every goal for the symmetric goal-to-goal costs D (n × n),
    exactly, by Held–Karp's dynamic programming over subsets (O(2ⁿ n²), compiled: ~0.1 ms for 10
    goals); starts at goal 0."""
    n = len(D)
    if n <= 3:
        return tuple(range(n))
    from drake_bpo.pipeline.motion._held_karp import held_karp_tables

    full = 1 << (n - 1)
    best, parent = held_karp_tables(np.ascontiguousarray(D, dtype=float))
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


def edge_key(a: int, i: int, b: int, j: int) -> tuple[int, int, int, int]:
    """An undirected edge's key: its lower goal index first."""
    return (a, i, b, j) if a < b or (a == b and i <= j) else (b, j, a, i)


class TourGraph:
    """Nodes per goal, the cost of each edge between nodes of two goals, and the best tour.

    An edge costs its straight-line time [s] until :meth:`set_cost` says otherwise (infinity for a
    colliding edge, a via path's time for a repaired one). :meth:`best_tour` is exact under the current
    costs for the orders it considers (see the module doc); it keeps its ranking of orders between
    calls while costs only rise, and solves an order's programme again only when an edge of that
    order's best tour rose."""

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
        self._raised: list[tuple[int, tuple[int, int, int, int]]] = []  # (version after, edge) of each raise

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
        key = edge_key(a, i, b, j)
        old = self.cost(key[0], key[2])[key[1], key[3]]
        self._override[key] = value
        c = self.cost(key[0], key[2])
        c[key[1], key[3]] = value
        if key[0] == key[2]:
            c[key[3], key[1]] = value
        self._version += 1
        if value < old:
            self._heap = None  # a bound went down: rank the orders again
            self._raised.clear()
        elif value > old:
            self._raised.append((self._version, key))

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
            self._raised.clear()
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
            if version < 0 or not self._still_best(version, orders[k], nodes):
                value, nodes = self._exact(orders[k])
            heapq.heappush(self._heap, (value, self._version, k, nodes))
        return None

    def _still_best(self, version: int, order: tuple[int, ...], nodes: list[int]) -> bool:
        """Whether the best node choice of ``order`` found at ``version`` is still its best: costs have
        only risen since (a fall or new nodes clear the heap), so it is unless one of its own edges rose.
        The dynamic programme would return the same choice again (its ties go to the lower indices, and
        only other choices got dearer)."""
        n = len(order)
        mine = {edge_key(order[k - 1], nodes[k - 1], order[k], nodes[k]) for k in range(n)}
        for v, key in reversed(self._raised):
            if v <= version:
                return True
            if key in mine:
                return False
        return True



def posture_nodes(solutions: list[list[np.ndarray]], limits: Limits) -> list[list[np.ndarray]]:
    """The nodes of every goal (task order): each posture [rad] and its 2π twins (joint by joint,
    within the joint limits) nearest to 0 and to the nearest posture (modulo 2π) of each other goal:
    the straight edge from a twin to the posture it was made for turns no joint by more than π when the
    limits allow it. (Twins toward every posture of every other goal were measured too: ~12 per
    posture instead of ~3, a 30× slower tour search, for tours rarely faster.)"""
    lower, upper = limits.q_lower, limits.q_upper
    out = []
    if not solutions:
        return out
    for i, sols in enumerate(solutions):
        S = np.array(sols)  # (m, n) postures of goal i
        refs = [np.zeros((len(S), S.shape[1]))]
        for j, other in enumerate(solutions):
            if j != i:
                O = np.array(other)
                d = np.abs(wrap_angle(O[None, :, :] - S[:, None, :])).max(axis=2)
                refs.append(O[np.argmin(d, axis=1)])  # per posture of goal i, its nearest of goal j
        R = np.stack(refs, axis=1)  # (m, r, n)
        k = np.round((R - S[:, None, :]) / TWO_PI)  # turns toward each ref
        cand = S[:, None, :] + k * TWO_PI
        inside = (cand >= lower) & (cand <= upper)
        cand = np.where(inside, cand, S[:, None, :])
        flat = np.concatenate([S, cand.reshape(-1, S.shape[1])])  # the postures themselves first
        _, first = np.unique(np.round(flat, 9), axis=0, return_index=True)
        out.append([flat[j].copy() for j in sorted(first)])
    return out


def shifted_twins(q: np.ndarray, limits: Limits, joints: tuple[int, ...] = (0, 1, 2)) -> list[np.ndarray]:
    """The 2π-shifted versions of q [rad] (within the joint limits) in the first three joints: going
    the other way round at the base, shoulder or elbow often clears the robot's own links where the
    short way hits them (measured: 8 of 18 failing tours of crowded tasks had an all-straight free
    tour among these)."""
    lower, upper = limits.q_lower, limits.q_upper
    opts = [[q[j] + m * TWO_PI for m in (-1, 0, 1) if lower[j] <= q[j] + m * TWO_PI <= upper[j]]
            for j in joints]
    out = []
    for values in itertools.product(*opts):
        v = np.array(q, float)
        v[list(joints)] = values
        out.append(v)
    return out
