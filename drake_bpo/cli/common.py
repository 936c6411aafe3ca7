"""What the commands share: the robot of ``--robot``, the checks of the numbers they take (argparse types
and the checks of the commands), the options several commands take, progress lines."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from drake_bpo.console import say

# drake_bpo.model.urdf_robot (Drake) is imported inside robot_of: importing the CLI stays light


def robot_arguments(args) -> dict:
    """The :func:`drake_bpo.model.urdf_robot.load_robot` arguments of a command's ``--robot``, ``--tcp``,
    ``--limits`` and ``--package-path`` ({} without ``--robot``: the study's modular robot)."""
    path = getattr(args, "robot", None)
    if path is None:
        return {}
    # absolute paths: run.json and the bench's runs load the robot again from elsewhere
    return {"path": str(Path(path).resolve()), "tcp": args.tcp,
            "limits": None if args.limits is None else str(Path(args.limits).resolve()),
            "package_paths": [str(p) for p in args.package_path or []]}


def robot_of(args):
    """The robot of a command's arguments (:func:`robot_arguments`): a URDF robot, whose assumed limits
    are said on stderr, or None for the study's modular robot."""
    kw = robot_arguments(args)
    if not kw:
        return None
    from drake_bpo.model.urdf_robot import load_robot

    robot = load_robot(**kw)
    for line in robot.assumptions:
        say(line)
    return robot


def base_problem(values: list[float]) -> str:
    """'' when ``--base`` holds 3 finite numbers (x y z [m]) or 6 (and rx ry rz, axis-angle [rad]), else
    what is wrong with it."""
    if len(values) not in (3, 6):
        return (f"--base takes 3 numbers (x y z in m) or 6 (x y z rx ry rz, axis-angle in rad), but got "
                f"{len(values)}")
    if not all(math.isfinite(v) for v in values):
        return f"--base values must be finite numbers, but got {' '.join(f'{v:g}' for v in values)}"
    return ""


def usage_problem(*, budget: float | None = None, failure_cost: float | None = None, seed: int | None = None,
                  wall_limit: float | None = None) -> str:
    """'' when the command-line numbers are usable, else what is wrong with the first bad one: a budget
    [s] positive and finite, a failure cost [s] positive and finite, a seed a non-negative integer, a
    wall-clock limit [s] finite and longer than the budget."""
    if budget is not None and not (math.isfinite(budget) and budget > 0):
        return f"--budget must be a positive, finite number of CPU seconds, but got {budget:g}"
    if failure_cost is not None and not (math.isfinite(failure_cost) and failure_cost > 0):
        return f"--failure-cost must be a positive, finite number of seconds, but got {failure_cost:g}"
    if seed is not None and seed < 0:
        return f"--seed must be a non-negative integer, but got {seed}"
    if wall_limit is not None:
        if not (math.isfinite(wall_limit) and wall_limit > 0):
            return f"--wall-limit must be a positive, finite number of seconds, but got {wall_limit:g}"
        if budget is not None and wall_limit <= budget:
            return (f"--wall-limit {wall_limit:g} s is not longer than the CPU budget {budget:g} s: every run "
                    f"would be killed before its budget is spent")
    return ""


def usage_error(prog: str, problem: str) -> int:
    """Say a command-line problem as ``PROG: error: PROBLEM`` on stderr; the exit status 2 of a usage error."""
    print(f"{prog}: error: {problem}", file=sys.stderr)
    return 2


# ---- argparse types: a number checked where it is parsed (a usage error, exit status 2) ----------------
def checked(convert, kind: str, ok, requirement: str):
    """An argparse type: ``convert(text)`` (ValueError: "expected ``kind``"), then ``ok(value)``
    (False: "expected ``requirement``")."""
    def parse(text: str):
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"expected {requirement}, got {text!r}")
        return v

    return parse


def _finite_at_least_zero(v: float) -> bool:
    return math.isfinite(v) and v >= 0


#: argparse type: a finite distance >= 0 [m]
distance = checked(float, "a distance in m", _finite_at_least_zero, "a distance >= 0 in m")
#: argparse type: a share in [0, 1]
share = checked(float, "a share", lambda v: 0 <= v <= 1, "a share from 0 to 1")
#: argparse type: a fraction in (0, 1]
step_fraction = checked(float, "a fraction", lambda v: 0 < v <= 1, "a fraction above 0, at most 1")


def at_least_zero(unit: str):
    """argparse type: a finite number >= 0 in ``unit``."""
    return checked(float, f"a number in {unit}", _finite_at_least_zero, f"a finite number >= 0 in {unit}")


def at_most(maximum: float, unit: str):
    """argparse type: a number from 0 to ``maximum`` in ``unit``."""
    return checked(float, f"a number in {unit}", lambda v: 0 <= v <= maximum, f"a number from 0 to {maximum:g} {unit}")


def whole(minimum: int, maximum: int | None = None):
    """argparse type: a whole number >= ``minimum`` (and <= ``maximum``, when given)."""
    if maximum is None:
        return checked(int, "a whole number", lambda v: v >= minimum, f"a whole number >= {minimum}")
    return checked(int, "a whole number", lambda v: minimum <= v <= maximum,
                   f"a whole number from {minimum} to {maximum}")


# ---- the options several commands take -----------------------------------------------------------------
def robot_options(s: argparse.ArgumentParser) -> None:
    """--robot, --tcp, --limits, --package-path: your own arm from a URDF file (drake_bpo.model.urdf_robot)."""
    g = s.add_argument_group("your own arm (default: the study's modular robot)")
    g.add_argument("--robot", type=Path, default=None, metavar="FILE.urdf",
                   help="a 6-axis arm's URDF file instead of the modular robot")
    g.add_argument("--tcp", default=None, metavar="FRAME",
                   help="the TCP frame (a link or frame of the file; default: the last link the last joint moves "
                        "that has no geometry, else the last link it moves)")
    g.add_argument("--limits", type=Path, default=None, metavar="FILE.yaml",
                   help="joint limits the URDF lacks: joints: [{name, velocity [rad/s], acceleration [rad/s^2], "
                        "effort [N*m]}] (any of the three); a missing acceleration is assumed reached in 1 s from "
                        "the velocity limit, a missing effort unlimited, and both are said")
    g.add_argument("--package-path", action="append", default=None, metavar="[NAME=]FOLDER",
                   help="where package://NAME/... meshes are: a folder searched for package.xml, or NAME=FOLDER "
                        "(repeatable)")


def solver_params_option(s: argparse.ArgumentParser) -> None:
    """--params of the commands that run no optimizer: a YAML file with a ``solver:`` section alone."""
    s.add_argument("--params", type=Path, default=None, metavar="FILE.yaml",
                   help="a YAML file whose solver: section sets the solver's options (any other section is an "
                        "error); not with a solution that records its run's settings")


def goal_order_option(s: argparse.ArgumentParser) -> None:
    """--goal-order: the solver's ``SolverOptions.goal_order``."""
    s.add_argument("--goal-order", choices=["task", "file"], default="task",
                   help="task: choose the order of the goals where the task leaves it free (default); "
                        "file: always the task file's order (the study's protocol)")


def reevaluation_options(s: argparse.ArgumentParser) -> None:
    """--params (a solver: section), --goal-order and the robot's options: the settings that ``evaluate``
    and ``robustness`` take when the solution records none (``run_config.SOLUTION_SET_FLAGS``)."""
    solver_params_option(s)
    goal_order_option(s)
    robot_options(s)


def task_and_solution(task_file: Path, solution_file: Path):
    """The task and the CoBRA solution of a command's ``TASK SOLUTION`` arguments (InputError naming the
    file that cannot be read)."""
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task

    return load_task(task_file), load_solution(solution_file)


def polish_options(s: argparse.ArgumentParser, default: float, default_says: str) -> None:
    """--polish SHARE (default ``default``, explained by ``default_says``) and --polish-sigma FRACTION:
    the run's ``PolishSettings``."""
    from drake_bpo.run.run_config import SIGMA

    s.add_argument("--polish", type=share, default=default, metavar="SHARE",
                   help=f"spend the last SHARE of the budget descending around the best base so far (CMA-ES "
                        f"from it with a small step), whatever the optimizer; 0: the optimizer alone "
                        f"({default_says})")
    s.add_argument("--polish-sigma", type=step_fraction, default=SIGMA, metavar="FRACTION",
                   help=f"the polish's initial step, a fraction of each coordinate's width (default {SIGMA:g})")


def mounting_error_options(s: argparse.ArgumentParser) -> None:
    """--position-error and --angle-error: the mounting error of the robustness check and the robust
    objective (drake_bpo.run.placements.MountingError)."""
    from drake_bpo.run.placements import ANGLE_ERROR_DEG, MAX_ANGLE_ERROR_DEG, MAX_POSITION_ERROR_M, POSITION_ERROR_M

    s.add_argument("--position-error", type=at_most(MAX_POSITION_ERROR_M, "m"), default=POSITION_ERROR_M, metavar="M",
                   help=f"mounting error: each world coordinate of the base origin off by up to ±M m "
                        f"(default {POSITION_ERROR_M:g}, at most {MAX_POSITION_ERROR_M:g})")
    s.add_argument("--angle-error", type=at_most(MAX_ANGLE_ERROR_DEG, "deg"), default=ANGLE_ERROR_DEG, metavar="DEG",
                   help=f"mounting error: the base turned about its origin by exp(r), each component of r "
                        f"within ±DEG deg (default {ANGLE_ERROR_DEG:g}, at most {MAX_ANGLE_ERROR_DEG:g})")
