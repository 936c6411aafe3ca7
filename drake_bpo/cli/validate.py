"""``drake-bpo validate``: a solution re-checked from scratch (``drake_bpo.pipeline.validate``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from drake_bpo.cli.common import distance, robot_of, robot_options, task_and_solution

# the validator, task and solution modules (Drake, numpy) are imported inside run: importing the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``validate TASK SOLUTION [--margin M] [--robot ...]``."""
    s = subparsers.add_parser("validate", help="re-check a solution from scratch (exit 0 valid, 1 invalid)")
    s.add_argument("task", type=Path)
    s.add_argument("solution", type=Path)
    s.add_argument("--margin", type=distance, default=None, metavar="M",
                   help="clearance [m] demanded between the robot and the obstacles and between robot bodies "
                        "that are not neighbouring modules (default: the solver's margin, 0.01; 0 checks "
                        "contact only)")
    s.set_defaults(func=run)
    robot_options(s)
    return s


def run(args: argparse.Namespace) -> int:
    """Print the validator's report; exit status 0 when the solution is valid, 1 when not."""
    from drake_bpo.geometry.scene import DEFAULT_MARGIN
    from drake_bpo.pipeline.validate import validate

    task, solution = task_and_solution(args.task, args.solution)
    report = validate(task, solution, margin=DEFAULT_MARGIN if args.margin is None else args.margin,
                      robot=robot_of(args))
    print(report.text())
    return 0 if report.valid else 1
