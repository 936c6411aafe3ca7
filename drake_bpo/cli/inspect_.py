"""``drake-bpo inspect``: a summary of each task file (``drake_bpo.model.task``), and with ``--reach`` the
reachability precheck of its scene (``drake_bpo.pipeline.solver``). The module's name has a trailing underscore:
``inspect`` is a standard-library module."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_bpo.cli.common import robot_of, robot_options
from drake_bpo.console import say
from drake_bpo.errors import DrakeBpoError

# the task, robot and solver modules (Drake, numpy) are imported inside run: importing the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``inspect TASK... [--reach] [--robot ...]``."""
    s = subparsers.add_parser("inspect", help="load tasks and print a summary of each (exit 1 if any is invalid)")
    s.add_argument("tasks", nargs="+", type=Path, metavar="TASK", help="CoBRA task JSON files")
    s.add_argument("--reach", action="store_true",
                   help="also the reachability precheck per goal: the clearance of the geometry rigid to the TCP "
                        "at the goal pose and the best within its tolerance (builds the task's scene)")
    robot_options(s)
    s.set_defaults(func=run)
    return s


def run(args: argparse.Namespace) -> int:
    """Print the robot (with ``--robot``) and each task's summary; exit status 1 when a task is invalid."""
    from drake_bpo.model.robot import Robot
    from drake_bpo.model.task import load_task

    robot = robot_of(args)
    if robot is not None:
        print(Robot(robot).summary() + "\n")
    bad = 0
    for i, path in enumerate(args.tasks):
        if i:
            print()
        try:
            task = load_task(path)
        except DrakeBpoError as e:
            print(f"invalid: {e}", file=sys.stderr)
            bad += 1
            continue
        print(task.summary())
        if args.reach:
            print(reach_report(task, robot, args))
    return 1 if bad else 0


def reach_report(task, robot, args: argparse.Namespace) -> str:
    """``inspect --reach``: the reachability precheck of the solver's scene (the run configuration of
    ``args``), one line per goal."""
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.run_config import build_solver, from_args

    task.require_supported()
    prepare(task, say=say)
    pc = build_solver(from_args(args), task, robot=robot).precheck
    verdict = ("every goal can be reached by the geometry rigid to the TCP" if pc.feasible else
               f"{len(pc.unreachable)} goal(s) cannot be reached from any base")
    return f"reachability ({pc.cpu_time:.2f} s CPU): {verdict}\n{pc.report()}"
