"""Placements an integrator can act on: the K best distinct base poses of a run, and how robust each is
to a mounting error.

- **Distinct alternatives** (:func:`distinct_top`): from every evaluation of a run's trace, the K best
  successful bases (by the objective the optimizer saw, ``score``; the cycle time for the plain
  objective) that are pairwise distinct: positions at least ``distance`` [m] apart, or, in space
  ``xyz_rotvec``, rotations at least ``angle_deg`` [deg] apart. Greedy in score order (ties: the
  earlier evaluation first): a base is kept when it is distinct from every base kept before it.
- **Mounting error** (:class:`MountingError`): N seeded perturbations, each a position offset p_err
  with every component uniform in ±``position_m`` [m] (world axes W) and a rotation R_err = exp(r)
  with every component of the rotation vector r uniform in ±``angle_deg`` [deg]. The perturbed base
  is X_WB' = (R_err · R_WB, p_WB + p_err) (:func:`perturb`): its origin moves by p_err, expressed in
  W, and it turns by R_err about its own origin, the axes of R_err being W's. The same seed gives the
  same N offsets for every base (common random numbers), and a zero error gives the nominal base.
- **Robustness** (:func:`robustness`): at each perturbed base, (1) the full solver (a re-planned
  trajectory: does a feasible one still exist, and how long is its cycle), and (2) the nominal
  solution's unchanged joint trajectory (t, q): the validator with the base replaced by the perturbed
  one, every check but the basePlacement box (goals within tolerance and collisions at ``margin``, 0 =
  contact by default, are what a mounting error changes; with a torque constraint, the torque under
  gravity in the tilted base too; the other checks do not depend on the base).
- **Robust objective** (:class:`RobustObjective`): a candidate's score is its cycle time plus
  ``penalty`` [s] times the share of M fixed probe perturbations at which the solver fails.

Units: m, rad (deg where the name says so), s. Poses: X_WB is the base B in the world W.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from drake_bpo.model.solution import write_solution
from drake_bpo.model.space import rotation_to_rotvec, rotvec_to_rotation

#: defaults of ``solve --top``, ``--top-distance`` [m], ``--top-angle`` [deg]
TOP_K, TOP_DISTANCE_M, TOP_ANGLE_DEG = 3, 0.10, 15.0
#: defaults of the mounting error: samples, ±position [m], ±angle [deg], seed
ROBUST_SAMPLES, POSITION_ERROR_M, ANGLE_ERROR_DEG, ROBUST_SEED = 32, 0.01, 1.0, 0
#: defaults of the robust objective: probes per successful candidate, penalty [s] per failed share
ROBUST_PROBES, ROBUST_PENALTY_S = 4, 5.0
#: the most the commands take (bounded work for any input): mounting errors per reported base (each a full
#: solve and a validation, ~0.3 s: 1000 take minutes), probes per candidate of the robust objective, placements
MAX_ROBUST_SAMPLES, MAX_ROBUST_PROBES, MAX_TOP = 1000, 100, 100
#: the largest mounting error the commands take: ±position [m], ±angle [deg] (beyond, it is another base)
MAX_POSITION_ERROR_M, MAX_ANGLE_ERROR_DEG = 1.0, 180.0
#: how far [s] a re-evaluated alternative's cycle time may differ from its trace row
REPRODUCE_TOL_S = 1e-6


# ---- distinct alternatives ------------------------------------------------------------------------------
def row_params(row: dict) -> np.ndarray:
    """A trace row's parameter vector (rows as a run holds them, or as ``task_run.read_trace`` reads
    trace.csv)."""
    return np.asarray(row["params"], float)


def row_score(row: dict) -> float:
    """A trace row's objective value [s]: its ``score``, or its ``cost`` where it has none (older traces)."""
    s = row.get("score")
    if s is None or s == "" or (isinstance(s, float) and math.isnan(s)):
        return float(row["cost"])
    return float(s)


def _relative_rotation(params: np.ndarray, space_name: str) -> RotationMatrix:
    """The base's rotation relative to the nominal one (the nominal cancels between two bases)."""
    return rotvec_to_rotation(params[3:6]) if space_name == "xyz_rotvec" else RotationMatrix()


def distinct(a: np.ndarray, b: np.ndarray, space_name: str, distance: float, angle_deg: float) -> bool:
    """True when bases with parameters ``a`` and ``b`` are distinct placements: positions at least
    ``distance`` [m] apart, or (in ``xyz_rotvec``) rotations at least ``angle_deg`` [deg] apart."""
    if np.linalg.norm(a[:3] - b[:3]) >= distance:
        return True
    if space_name != "xyz_rotvec":
        return False
    R_ab = _relative_rotation(a, space_name).inverse() @ _relative_rotation(b, space_name)
    return math.degrees(R_ab.ToAngleAxis().angle()) >= angle_deg


def distinct_top(trace_rows: list[dict], space_name: str, k: int, distance: float = TOP_DISTANCE_M,
                 angle_deg: float = TOP_ANGLE_DEG) -> list[dict]:
    """The (at most) ``k`` best successful rows of a trace that are pairwise :func:`distinct`, best
    first: greedy in the order of :func:`row_score` (ties: the earlier evaluation first). Rows are
    trace rows as the run loop makes them or as :func:`drake_bpo.run.task_run.read_trace` reads them."""
    if k < 1:
        raise ValueError(f"k must be at least 1, but got {k}")
    successes = sorted((r for r in trace_rows if r["success"]), key=lambda r: (row_score(r), int(r["eval"])))
    kept: list[dict] = []
    for row in successes:
        p = row_params(row)
        if all(distinct(p, row_params(q), space_name, distance, angle_deg) for q in kept):
            kept.append(row)
            if len(kept) == k:
                break
    return kept


# ---- mounting error ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MountingError:
    """A uniform mounting error: every component of the position offset in ±``position_m`` [m] (world
    axes), every component of the rotation vector in ±``angle_deg`` [deg] (see the module doc)."""

    position_m: float = POSITION_ERROR_M
    angle_deg: float = ANGLE_ERROR_DEG

    def __post_init__(self) -> None:
        for name in ("position_m", "angle_deg"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, but got {v!r}")

    def offsets(self, n: int, seed: int) -> list[RigidTransform]:
        """``n`` errors X_err = (R_err, p_err), seeded: the same unit draws for every error size, so a
        seed gives the same pattern at any size (and zero errors at size 0)."""
        rng = np.random.default_rng(seed)
        unit_p = rng.uniform(-1.0, 1.0, (n, 3))
        unit_r = rng.uniform(-1.0, 1.0, (n, 3))
        angle = math.radians(self.angle_deg)
        return [RigidTransform(rotvec_to_rotation(angle * r), self.position_m * p) for p, r in zip(unit_p, unit_r)]


def perturb(X_WB: RigidTransform, X_err: RigidTransform) -> RigidTransform:
    """The base X_WB mounted with error X_err: origin moved by p_err (world axes), rotated by R_err
    (world axes) about its own origin: X_WB' = (R_err · R_WB, p_WB + p_err)."""
    return RigidTransform(X_err.rotation() @ X_WB.rotation(), X_WB.translation() + X_err.translation())


# ---- robustness ------------------------------------------------------------------------------------------
def failure_kind(reason: str) -> str:
    """The kind of a validator reason: its tag before the colon, ``goal`` for every goal's
    (``goal goal-1: not reached`` → ``goal``; ``collision: ...`` → ``collision``)."""
    tag = reason.split(":", 1)[0].strip()
    return "goal" if tag.startswith("goal") else tag


def _quantiles(costs: list[float]) -> tuple[float | None, float | None, float | None]:
    """(median, p90, worst) [s] of the costs, None each when there are none."""
    if not costs:
        return None, None, None
    a = np.asarray(costs, float)
    return float(np.median(a)), float(np.percentile(a, 90)), float(a.max())


def robustness(task, solution, solver=None, *, samples: int = ROBUST_SAMPLES,
               position_error: float = POSITION_ERROR_M, angle_error: float = ANGLE_ERROR_DEG,
               seed: int = ROBUST_SEED, margin: float = 0.0) -> dict[str, Any]:
    """How a solution fares when its base is mounted off by up to ``position_error`` [m] and
    ``angle_error`` [deg] (:class:`MountingError`, ``samples`` seeded perturbations).

    Args:
        solver: a TaskSolver of ``task`` (its options decide the re-planning); default one with the
            robot and options the solution's run had (``drake_bpo.run.run_config.solution_config``).
        margin: the clearance [m] the unchanged trajectory must keep (0: contact only).

    Returns the dict of run.json's ``placements[].robustness``: ``feasible`` of ``samples`` perturbed
    bases have a solution (re-planned by the full solver, the basePlacement box not checked), with
    cycle times ``cost_median_s``, ``cost_p90_s``, ``cost_worst_s`` (None when none is feasible);
    ``unchanged_survived`` of them accept the solution's unchanged trajectory (see the module doc), and
    ``unchanged_failures`` counts the perturbed bases failing per kind (:func:`failure_kind`);
    ``unchanged_goal_miss_median_mm`` and ``..._worst_mm`` [mm]: over the perturbed bases, the median
    and the largest of the unchanged trajectory's worst goal miss (:func:`goal_miss`: how far a robot
    that nobody re-teaches puts its tool from the goals); ``cpu_s`` the CPU time [s] it all took.
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a whole number >= 1, but got {samples!r}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a distance >= 0 [m], but got {margin!r}")
    # imported here, not at the top: the CLI's parser reads this module's defaults
    from drake_bpo.run.run_config import build_solver, solution_config
    from drake_bpo.pipeline.validate import validate

    error = MountingError(position_error, angle_error)
    t0 = time.process_time()
    solver = solver if solver is not None else build_solver(solution_config(solution), task)
    at_goals = tcp_at_goals(task, solution, solver)
    costs: list[float] = []
    misses: list[float] = []
    survived = 0
    failures: dict[str, int] = {}
    for X_err in error.offsets(int(samples), seed):
        X_WB = perturb(solution.X_WB, X_err)
        misses.append(goal_miss(solution.X_WB, X_WB, at_goals))
        result = solver.evaluate(X_WB, check_base_box=False)
        if result.success:
            costs.append(float(result.cost))
        report = validate(task, replace(solution, X_WB=X_WB), margin=margin, check_base_box=False, robot=solver.spec)
        survived += report.valid
        for kind in sorted({failure_kind(r) for r in report.reasons}):
            failures[kind] = failures.get(kind, 0) + 1
    median, p90, worst = _quantiles(costs)
    return {"samples": int(samples), "position_error_m": float(position_error), "angle_error_deg": float(angle_error),
            "seed": int(seed), "feasible": len(costs), "feasible_share": len(costs) / samples,
            "cost_median_s": median, "cost_p90_s": p90, "cost_worst_s": worst,
            "unchanged_margin_m": float(margin), "unchanged_survived": survived,
            "unchanged_share": survived / samples, "unchanged_failures": failures,
            "unchanged_goal_miss_median_mm": 1e3 * float(np.median(misses)) if misses else None,
            "unchanged_goal_miss_worst_mm": 1e3 * float(np.max(misses)) if misses else None,
            "cpu_s": time.process_time() - t0}


def tcp_at_goals(task, solution, solver) -> list[tuple[RigidTransform, RigidTransform]]:
    """(X_WG, X_WT) per goal the solution visits: the goal pose, and the TCP pose at its goal2time sample
    (world frame; the base at the solution's X_WB)."""
    t = np.asarray(solution.t, float)
    placed = solver.scene.at(solution.X_WB)
    out = []
    for g in task.ordered_goals():
        if g.id not in solution.goal2time:
            continue
        k = int(np.argmin(np.abs(t - float(solution.goal2time[g.id]))))
        out.append((g.X_WG, placed.tcp_pose(np.asarray(solution.q[k], float))))
    return out


def goal_miss(X_WB: RigidTransform, X_WB_moved: RigidTransform, at_goals) -> float:
    """The largest distance [m] between a goal's position and the TCP of the unchanged trajectory when
    the base stands at X_WB_moved instead of X_WB: the arm's joint values are the same, so the TCP moves
    with the base, X_WT' = X_WB' · X_WB⁻¹ · X_WT."""
    X_moved = X_WB_moved @ X_WB.inverse()
    return max((float(np.linalg.norm((X_moved @ X_WT).translation() - X_WG.translation()))
                for X_WG, X_WT in at_goals), default=0.0)


def robustness_text(rob: dict[str, Any]) -> str:
    """One line of a robustness dict: feasible share and cycle times, the unchanged trajectory."""
    n = rob["samples"]
    head = f"re-planned feasible {rob['feasible']}/{n} ({100 * rob['feasible_share']:.0f}%)"
    if rob["feasible"]:
        head += (f", cycle median {rob['cost_median_s']:.3f} s, p90 {rob['cost_p90_s']:.3f} s, "
                 f"worst {rob['cost_worst_s']:.3f} s")
    why = ", ".join(f"{k} {v}" for k, v in sorted(rob["unchanged_failures"].items()))
    tail = (f"unchanged trajectory survives {rob['unchanged_survived']}/{n} "
            f"(margin {1e3 * rob['unchanged_margin_m']:.1f} mm)" + (f"; failing: {why}" if why else ""))
    if rob.get("unchanged_goal_miss_median_mm") is not None:
        tail += (f"; its tool misses the goals by {rob['unchanged_goal_miss_median_mm']:.1f} mm (median), "
                 f"{rob['unchanged_goal_miss_worst_mm']:.1f} mm (worst)")
    return f"{head}; {tail}"


# ---- the robust objective --------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobustSettings:
    """The robust objective: score = cycle time + ``penalty_s`` × (failed probes / ``probes``), the
    probes being ``probes`` fixed perturbations (:class:`MountingError` of ``position_error_m``,
    ``angle_error_deg``, drawn once from ``seed``), evaluated only when the nominal base succeeds."""

    probes: int = ROBUST_PROBES
    penalty_s: float = ROBUST_PENALTY_S
    position_error_m: float = POSITION_ERROR_M
    angle_error_deg: float = ANGLE_ERROR_DEG
    seed: int = ROBUST_SEED

    def __post_init__(self) -> None:
        if isinstance(self.probes, bool) or not isinstance(self.probes, int) or self.probes < 1:
            raise ValueError(f"probes must be a whole number >= 1, but got {self.probes!r}")
        if not (math.isfinite(self.penalty_s) and self.penalty_s >= 0):
            raise ValueError(f"penalty_s must be a finite number >= 0 [s], but got {self.penalty_s!r}")
        MountingError(self.position_error_m, self.angle_error_deg)  # checks them

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _delegated(name: str) -> property:
    """A read-only attribute that is the wrapped solver's ``name``."""
    return property(lambda self: getattr(self.solver, name), doc=f"the wrapped solver's ``{name}``")


class RobustObjective:
    """The task solver's ``evaluate`` with the robust score (:class:`RobustSettings`); the run loop and
    the optimizers use it in place of the TaskSolver.

    ``evaluate`` returns the nominal base's Result with ``cost`` the cycle time (a solution file's cost
    is its trajectory's duration) and ``score`` set on success; a failure keeps ``score`` None (its
    objective is the failure cost). The probes run under the same deadline: they count against the
    budget, and a probe cut short by it counts as failed. A probe base is not held to the basePlacement
    box (``check_base_box=False``): the error is the mounting's, not the plan's.

    Delegated to the wrapped solver, and only these (what ``Result.to_solution`` reads): ``task``,
    ``spec`` and ``options``. Optimizers get the solver's ``kinematics``, never the objective.
    """

    def __init__(self, solver, settings: RobustSettings | None = None):
        self.solver = solver
        self.settings = settings or RobustSettings()
        s = self.settings
        self.offsets = MountingError(s.position_error_m, s.angle_error_deg).offsets(s.probes, s.seed)

    task = _delegated("task")
    spec = _delegated("spec")
    options = _delegated("options")

    def failed_probes(self, X_WB: RigidTransform, deadline: float | None = None) -> int:
        """How many of the probe perturbations of X_WB the solver fails at."""
        return sum(not self.solver.evaluate(perturb(X_WB, X_err), deadline, check_base_box=False).success
                   for X_err in self.offsets)

    def evaluate(self, X_WB: RigidTransform, deadline: float | None = None) -> Any:
        """The nominal Result of X_WB with ``score`` = cycle time + penalty × failed share on success."""
        t0 = time.process_time()
        result = self.solver.evaluate(X_WB, deadline)
        if result.success:
            failed = self.failed_probes(X_WB, deadline)
            result.score = result.cost + self.settings.penalty_s * failed / len(self.offsets)
            result.cpu_time = time.process_time() - t0
        return result


# ---- the placements of a run -------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopSettings:
    """``solve --top``: how many placements [1..], and what makes two distinct (m, deg)."""

    k: int = TOP_K
    distance_m: float = TOP_DISTANCE_M
    angle_deg: float = TOP_ANGLE_DEG


@dataclass(frozen=True)
class RobustnessSettings:
    """``solve --robust-samples`` and the mounting error of the robustness check (m, deg)."""

    samples: int = ROBUST_SAMPLES
    position_error_m: float = POSITION_ERROR_M
    angle_error_deg: float = ANGLE_ERROR_DEG
    seed: int = ROBUST_SEED
    margin_m: float = 0.0


@dataclass
class Placement:
    """One reported base of a run: an entry of run.json's ``placements`` (:meth:`to_json`; read back,
    checked, by ``drake_bpo.views.report_page``).

    Attributes:
        rank: 1 the best.
        cost_s: cycle time [s]; score_s: what the placements are ranked by [s] (the cycle time, or the
            robust score; None in a folder that does not state it).
        eval: the trace row that found it (None: not stated).
        base_params: the optimizer's parameters; base_xyz_m: the base position p_WB [m];
            base_rotvec_rad: its rotation R_WB as an axis-angle vector [rad].
        gap_s: cycle time minus the best's [s]; gap_pct: the same in % of the best's.
        solution: its solution file, relative to the run's folder (None: its re-evaluation failed).
        valid: the validator's verdict (None: not stated); invalid_reasons: why not.
        robustness: the :func:`robustness` record, or None when not evaluated.
    """

    rank: int
    cost_s: float
    score_s: float | None
    eval: int | None
    base_params: list[float]
    base_xyz_m: list[float]
    base_rotvec_rad: list[float]
    gap_s: float = 0.0
    gap_pct: float = 0.0
    solution: str | None = None
    valid: bool | None = False
    invalid_reasons: list[str] = field(default_factory=list)
    robustness: dict[str, Any] | None = None

    @property
    def rotated(self) -> bool:
        """True when the base is turned away from the world's orientation."""
        return bool(np.linalg.norm(self.base_rotvec_rad) > 1e-9)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def solution_name(rank: int) -> str:
    """``solution.json`` for the best, ``solution_<rank>.json`` for the alternatives."""
    return "solution.json" if rank == 1 else f"solution_{rank}.json"


def placement_of(rank: int, row: dict, X_WB: RigidTransform, cost: float, best_cost: float) -> Placement:
    """The placement of trace row ``row`` at base X_WB with cycle time ``cost`` [s] (its gap to
    ``best_cost``); solution, validity and robustness are filled in by the caller."""
    gap = cost - best_cost
    return Placement(rank=rank, cost_s=float(cost), score_s=row_score(row), eval=int(row["eval"]),
                     base_params=row_params(row).tolist(), base_xyz_m=X_WB.translation().tolist(),
                     base_rotvec_rad=rotation_to_rotvec(X_WB.rotation()).tolist(), gap_s=float(gap),
                     gap_pct=float(100.0 * gap / best_cost) if best_cost else 0.0)


def alternatives(task, solver, space, rows: list[dict], best_cost: float, out: Path, *, notes: str = "",
                 computation_time: float = -1.0, say=print, config: dict | None = None) -> list[tuple[Placement, Any]]:
    """Placements 2.. of ``rows`` (:func:`distinct_top` after the best): each base re-evaluated once by
    ``solver`` (a plain TaskSolver: the cycle time), its solution written as ``solution_<rank>.json``
    in ``out`` (with the run configuration ``config``, ``RunConfig.to_json``) and validated. Returns
    (placement, solution or None) per row; ``say`` reports a re-evaluation that does not reproduce the
    trace's cost to :data:`REPRODUCE_TOL_S`."""
    from drake_bpo.pipeline.validate import validate

    found = []
    for rank, row in enumerate(rows, start=2):
        X_WB = space.to_pose(row_params(row))
        result = solver.evaluate(X_WB)
        if not result.success:
            say(f"alternative {rank} (evaluation {int(row['eval']) + 1}): its re-evaluation failed at stage "
                f"{result.stage!r} ({result.reason}); no solution written")
            p = placement_of(rank, row, X_WB, float(row["cost"]), best_cost)
            p.invalid_reasons = [f"re-evaluation: failed at stage {result.stage!r}: {result.reason}"]
            found.append((p, None))
            continue
        if abs(result.cost - float(row["cost"])) > REPRODUCE_TOL_S:
            say(f"alternative {rank} (evaluation {int(row['eval']) + 1}): re-evaluated cycle time "
                f"{result.cost:.6f} s differs from the trace's {float(row['cost']):.6f} s; the solution holds the re-evaluated one")
        solution = replace(result.to_solution(solver), computation_time=computation_time, notes=notes, config=config)
        write_solution(solution, out / solution_name(rank))
        report = validate(task, solution, robot=solver.spec)
        p = placement_of(rank, row, X_WB, result.cost, best_cost)
        p.solution, p.valid, p.invalid_reasons = solution_name(rank), report.valid, list(report.reasons)
        found.append((p, solution))
    return found


def placements_table(placements: list[Placement], top: TopSettings, space_name: str) -> str:
    """The table ``solve`` prints: rank, cycle time, gap to the best (s, %), base xyz, validity, and a
    robustness line per placement that has one."""
    rule = f"{top.distance_m:g} m apart" + (f" or {top.angle_deg:g} deg" if space_name == "xyz_rotvec" else "")
    lines = [f"placements: {len(placements)} of {top.k} distinct ({rule}) found"]
    if len(placements) < top.k:
        lines[0] += f"; only {len(placements)} distinct successful base(s) in the trace"
    lines.append(f"{'rank':>4}  {'cycle [s]':>9}  {'gap [s]':>8}  {'gap [%]':>7}  {'base xyz [m]':<28}  valid")
    for p in placements:
        xyz = "(" + ", ".join(f"{v:.4f}" for v in p.base_xyz_m) + ")"
        lines.append(f"{p.rank:>4}  {p.cost_s:>9.3f}  {p.gap_s:>8.3f}  {p.gap_pct:>7.1f}  {xyz:<28}  "
                     f"{'valid' if p.valid else 'INVALID'}")
    robust = [p for p in placements if p.robustness]
    if robust:
        r0 = robust[0].robustness
        lines.append(f"robustness: {r0['samples']} mounting errors within ±{r0['position_error_m']:g} m, "
                     f"±{r0['angle_error_deg']:g} deg (seed {r0['seed']}), the same for every base:")
        lines += [f"{p.rank:>4}  {robustness_text(p.robustness)}" for p in robust]
    return "\n".join(lines)
