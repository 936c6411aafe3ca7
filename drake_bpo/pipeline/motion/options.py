"""The motion stage's settings: :class:`MotionOptions` and its two groups, :class:`ViaOptions` (the via
search) and :class:`KtoOptions` (every KTO solve). Units: m, rad, s."""

from __future__ import annotations

from dataclasses import dataclass

from drake_bpo.errors import check_ranges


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
        retract_distances: distances [m] by which the TCP moves away (see
            :func:`drake_bpo.pipeline.motion.repairs.retracts`) to make the retract via configurations of an
            edge's end points.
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
