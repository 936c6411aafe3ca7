"""``drake-bpo robustness``: how a solution fares when its base is mounted off (``drake_bpo.run.placements.robustness``),
with the settings the solution records or the command's."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from drake_bpo.cli.common import (distance, mounting_error_options, reevaluation_options, say, task_and_solution,
                                  usage_error, whole)
from drake_bpo.errors import InputError

# the solver, placements, task and solution modules (Drake, numpy) are imported inside the functions:
# importing the CLI stays light

PROG = "drake-bpo robustness"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``robustness TASK SOLUTION [--samples N] [--position-error M] [--angle-error DEG] ...``."""
    from drake_bpo.run.placements import MAX_ROBUST_SAMPLES, ROBUST_SAMPLES

    s = subparsers.add_parser("robustness", help="how a solution fares when its base is mounted off: re-planned "
                                                 "feasibility and cycle time, and the unchanged trajectory")
    s.add_argument("task", type=Path)
    s.add_argument("solution", type=Path)
    s.add_argument("--samples", type=whole(1, MAX_ROBUST_SAMPLES), default=ROBUST_SAMPLES, metavar="N",
                   help=f"mounting errors (default {ROBUST_SAMPLES}; at most {MAX_ROBUST_SAMPLES})")
    mounting_error_options(s)
    s.add_argument("--seed", type=whole(0), default=0, metavar="S", help="seed of the mounting errors (default 0)")
    s.add_argument("--margin", type=distance, default=0.0, metavar="M",
                   help="clearance [m] the unchanged trajectory must keep (default 0: contact only)")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    reevaluation_options(s)
    s.set_defaults(func=run)
    return s


def run(args: argparse.Namespace) -> int:
    """Check the solution at ``--samples`` mounting errors; print the result (``--json``: as JSON)."""
    from drake_bpo.run.placements import robustness, robustness_text
    from drake_bpo.run.run_config import describe_reevaluation, reevaluation_config

    task, solution = task_and_solution(args.task, args.solution)
    if solution.task_id != task.id:
        raise InputError(args.solution, "taskID", f"the solution is for task {solution.task_id!r}, but "
                                                  f"{args.task} is task {task.id!r}")
    config = reevaluation_config(args, solution, args.solution)
    if isinstance(config, str):
        return usage_error(PROG, config)
    if solution.config is not None:
        say(describe_reevaluation(config, args.solution))
    solver = solution_solver(config, task, solution, args.solution)
    rob = robustness(task, solution, solver, samples=args.samples, position_error=args.position_error,
                     angle_error=args.angle_error, seed=args.seed, margin=args.margin)
    if args.json:
        print(json.dumps(rob, indent=2))
    else:
        print(f"{rob['samples']} mounting errors within ±{rob['position_error_m']:g} m, ±{rob['angle_error_deg']:g} deg "
              f"(seed {rob['seed']}) of the base of {args.solution} (cycle time {solution.cost:.3f} s):")
        print(robustness_text(rob))
        print(f"({rob['cpu_s']:.1f} s CPU)")
    return 0


def solution_solver(config, task, solution, file: Path):
    """The task solver of ``config`` for ``solution`` (read from ``file``): its robot checked against
    the solution's, the task prepared, the solution's trajectory checked against the scene's robot."""
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.run_config import SOLUTION_CONFIG_KEY, build_solver

    task.require_supported()
    robot = config.load_robot(file, SOLUTION_CONFIG_KEY)
    for line in getattr(robot, "assumptions", ()):
        say(line)
    spec = checked_solution(file, solution, robot)
    prepare(task, say=say)
    solver = build_solver(config, task, robot=spec, source=file, key=SOLUTION_CONFIG_KEY)
    checked_trajectory(file, solution, solver.scene)
    return solver


def checked_solution(file: Path, solution, robot):
    """The robot to move ``solution`` with (``robot``, else its module order); InputError naming
    ``file`` when it was made for another robot, as ``validate`` says it."""
    from drake_bpo.pipeline.validate import robot_of_solution

    spec, why = robot_of_solution(solution, robot)
    if why:
        raise InputError(file, "robot", why)
    return spec


def checked_trajectory(file: Path, solution, scene) -> None:
    """InputError naming ``file`` when the solution's trajectory does not fit ``scene``'s robot (its
    number of joints) or jumps further between samples than the joint limits allow (unbounded work to
    sample)."""
    import numpy as np

    from drake_bpo.pipeline.validate import shape_problem, step_problem

    why = shape_problem(solution, scene.num_joints)
    if why:
        raise InputError(file, "trajectory", why)
    t = np.asarray(solution.t, float)
    if np.all(np.diff(t) > 0):
        why = step_problem(t, np.asarray(solution.q, float), scene.limits)
        if why:
            raise InputError(file, "trajectory.q", why)
