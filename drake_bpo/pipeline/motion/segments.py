"""What a planned tour is made of: a segment is a list of :class:`Piece` s, straight joint lines or
smooth paths (KTO's B-splines), each timed rest-to-rest by ``drake_bpo.pipeline.timing``
(:func:`drake_bpo.pipeline.timing.time_plan`); its method is a :class:`Method`. The tour itself is a
:class:`MotionResult`. Units: rad, s."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.trajectories import BsplineTrajectory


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


def reverse_piece(p: Piece) -> Piece:
    """The same piece travelled backwards (a clamped uniform B-spline reversed exactly)."""
    if p.path is None:
        return Piece(p.q_end, p.q_start, None, p.method)
    ctrl = [np.asarray(c) for c in p.path.control_points()][::-1]
    return Piece(p.q_end, p.q_start, BsplineTrajectory(p.path.basis(), ctrl), p.method)
