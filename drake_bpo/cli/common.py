"""What the commands share: the robot of ``--robot``, the checks of the numbers they take, progress lines."""

from __future__ import annotations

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
