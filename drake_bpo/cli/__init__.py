"""The ``drake-bpo`` command line: parsing and printing only; the work lives in the library modules.

This package holds the parser and the small commands (``inspect``, ``robot``, ``prepare``, ``evaluate``,
``validate``, ``robustness``); ``solve``, ``bench``, ``tune``, ``report`` and ``view`` have a file each
here, ``common.py`` what they share.

Every command turns drake_bpo's own errors into one line on stderr and exit status 1; usage errors exit
with status 2 (argparse). Drake's exceptions never reach the user as a traceback. Machine-readable output
(``--json``) goes to stdout alone; messages go to stderr. SIGTERM (a batch scheduler, ``docker stop``)
is handled like Ctrl-C: ``solve`` keeps its best so far and leaves run.json at any stage, ``bench`` stops
its workers and keeps every finished run. No command replaces a file it did not write without
``--overwrite``; ``solve`` and ``bench`` lock their output folder; every count a command takes is capped.
A closed stdout (``| head``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
from pathlib import Path

from drake_bpo.cli.bench import bench_cli
from drake_bpo.cli.common import base_problem, robot_of, usage_error, usage_problem
from drake_bpo.cli.report import report_cli
from drake_bpo.cli.solve import solve_cli
from drake_bpo.cli.tune import tune_cli
from drake_bpo.cli.view import page_cli, view_cli
from drake_bpo.console import say
from drake_bpo.errors import DrakeBpoError, InputError
from drake_bpo.files import replace_problem
from drake_bpo.study.runner import expand_tasks

# the library modules that load Drake or numpy are imported inside the commands that use them, so that
# importing the CLI (``drake-bpo --help``, a usage error) stays light


def _default_task() -> Path:
    from drake_bpo.model.generate import example_task_path

    return example_task_path()


# ---- inspect ------------------------------------------------------------------------------------------
def cmd_inspect(args: argparse.Namespace) -> int:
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
            print(_reach_report(task, robot, args))
    return 1 if bad else 0


def _reach_report(task, robot, args: argparse.Namespace) -> str:
    """``inspect --reach``: the reachability precheck of the solver's scene, one line per goal."""
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.run_config import build_solver, from_args

    task.require_supported()
    prepare(task, say=say)
    pc = build_solver(from_args(args), task, robot=robot).precheck
    verdict = ("every goal can be reached by the geometry rigid to the TCP" if pc.feasible else
               f"{len(pc.unreachable)} goal(s) cannot be reached from any base")
    return f"reachability ({pc.cpu_time:.2f} s CPU): {verdict}\n{pc.report()}"


# ---- robot --------------------------------------------------------------------------------------------
def cmd_robot(args: argparse.Namespace) -> int:
    from drake_bpo.model.robot import Robot, export_urdf, limits_path, load_module_set, robot_spec

    ms = load_module_set(args.module_set) if args.module_set else None
    spec = robot_spec(args.modules, ms, source="--modules")
    robot = Robot(spec)
    print(robot.summary())
    if args.urdf:
        problem = (replace_problem(args.urdf, "--urdf", args.overwrite)
                   or replace_problem(limits_path(args.urdf), f"--urdf {args.urdf}: its limits file", args.overwrite))
        if problem:
            return usage_error("drake-bpo robot", problem)
        try:
            Path(args.urdf).parent.mkdir(parents=True, exist_ok=True)  # like view --html
            export_urdf(spec, args.urdf, capsules=args.urdf_capsules)
        except OSError as e:
            print(f"drake-bpo robot: error: --urdf {args.urdf}: {e.strerror or e}", file=sys.stderr)
            return 1
        print(f"wrote {args.urdf} and its joint limits {limits_path(args.urdf)}", file=sys.stderr)
    return 0


# ---- prepare ------------------------------------------------------------------------------------------
def cmd_prepare(args: argparse.Namespace) -> int:
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.model.task import load_task

    failed = 0
    for path in expand_tasks(args.tasks):
        try:
            decompositions = prepare(load_task(path), say=say)
        except DrakeBpoError as e:
            print(f"drake-bpo prepare: error: {e}", file=sys.stderr)
            failed += 1
            continue
        made = sum(not d.cached for d in decompositions)
        pieces = sum(len(d.paths) for d in decompositions)
        print(f"{path}: {len(decompositions)} mesh obstacle shape(s), {pieces} convex pieces "
              f"({made} decomposed now, {len(decompositions) - made} already cached)")
    return 1 if failed else 0


# ---- evaluate -----------------------------------------------------------------------------------------
def cmd_evaluate(args: argparse.Namespace) -> int:
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.run_config import SOLUTION_CONFIG_KEY, build_solver, describe_reevaluation, reevaluation_config
    from drake_bpo.model.solution import load_solution, write_solution
    from drake_bpo.model.task import load_task

    problem = (usage_problem(failure_cost=args.failure_cost) or (base_problem(args.base) if args.base else "")
               or (replace_problem(args.out, "--out", args.overwrite) if args.out is not None else ""))
    if problem:
        return usage_error("drake-bpo evaluate", problem)
    solution = load_solution(args.base_of) if args.base_of is not None else None
    config = reevaluation_config(args, solution, args.base_of)
    if isinstance(config, str):
        return usage_error("drake-bpo evaluate", config)
    if solution is not None and solution.config is not None:
        say(describe_reevaluation(config, args.base_of))
    task = load_task(args.task)
    prepare(task, say=say)
    solver = build_solver(config, task, source=args.base_of, key=SOLUTION_CONFIG_KEY)
    if solution is not None:
        X_WB = solution.X_WB
    else:
        from drake_bpo.optimizers.space import pose_from_xyz_rotvec

        X_WB = pose_from_xyz_rotvec(args.base)  # checked by base_problem above
    result = solver.evaluate(X_WB)
    if args.json:
        print(json.dumps(result.summary_dict(), indent=2))
    else:
        print(result.report())
    if args.out and result.success:
        try:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            write_solution(dataclasses.replace(result.to_solution(solver), config=config.to_json()), args.out)
        except OSError as e:
            print(f"drake-bpo evaluate: error: --out {args.out}: {e.strerror or e}", file=sys.stderr)
            return 1
        print(f"wrote {args.out}", file=sys.stderr)
    elif args.out:
        print(f"no solution written: {result.reason}", file=sys.stderr)
    return 0 if result.success else 1


# ---- validate -----------------------------------------------------------------------------------------
def cmd_validate(args: argparse.Namespace) -> int:
    from drake_bpo.geometry.scene import DEFAULT_MARGIN
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    task = load_task(args.task)
    solution = load_solution(args.solution)
    report = validate(task, solution, margin=DEFAULT_MARGIN if args.margin is None else args.margin,
                      robot=robot_of(args))
    print(report.text())
    return 0 if report.valid else 1


# ---- robustness ---------------------------------------------------------------------------------------
def cmd_robustness(args: argparse.Namespace) -> int:
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.placements import robustness, robustness_text
    from drake_bpo.run.run_config import SOLUTION_CONFIG_KEY, build_solver, describe_reevaluation, reevaluation_config
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task

    task = load_task(args.task)
    solution = load_solution(args.solution)
    if solution.task_id != task.id:
        raise InputError(args.solution, "taskID", f"the solution is for task {solution.task_id!r}, but "
                                                  f"{args.task} is task {task.id!r}")
    config = reevaluation_config(args, solution, args.solution)
    if isinstance(config, str):
        return usage_error("drake-bpo robustness", config)
    if solution.config is not None:
        say(describe_reevaluation(config, args.solution))
    task.require_supported()
    robot = config.load_robot(args.solution, SOLUTION_CONFIG_KEY)
    for line in getattr(robot, "assumptions", ()):
        say(line)
    spec = _checked_solution(args.solution, solution, robot)
    prepare(task, say=say)
    solver = build_solver(config, task, robot=spec, source=args.solution, key=SOLUTION_CONFIG_KEY)
    _checked_trajectory(args.solution, solution, solver.scene)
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


def _checked_solution(file: Path, solution, robot):
    """The robot to move ``solution`` with (``robot``, else its module order); InputError naming
    ``file`` when it was made for another robot, as ``validate`` says it."""
    from drake_bpo.pipeline.validate import robot_of_solution

    spec, why = robot_of_solution(solution, robot)
    if why:
        raise InputError(file, "robot", why)
    return spec


def _checked_trajectory(file: Path, solution, scene) -> None:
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


# ---- solve --------------------------------------------------------------------------------------------
def cmd_solve(args: argparse.Namespace) -> int:
    return solve_cli(args)


# ---- studies and views: one file each in drake_bpo/cli/, the work in drake_bpo.study and drake_bpo.views.viz ------
def cmd_bench(args: argparse.Namespace) -> int:
    return bench_cli(args)


def cmd_report(args: argparse.Namespace) -> int:
    return report_cli(args)


def cmd_tune(args: argparse.Namespace) -> int:
    return tune_cli(args)


def cmd_view(args: argparse.Namespace) -> int:
    if args.task.is_dir():  # a solve output folder: its report page
        return page_cli(args)
    return view_cli(args)


def _checked(convert, kind: str, ok, requirement: str):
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
_distance = _checked(float, "a distance in m", _finite_at_least_zero, "a distance >= 0 in m")


def _at_least_zero(unit: str):
    """argparse type: a finite number >= 0 in ``unit``."""
    return _checked(float, f"a number in {unit}", _finite_at_least_zero, f"a finite number >= 0 in {unit}")


def _at_most(maximum: float, unit: str):
    """argparse type: a number from 0 to ``maximum`` in ``unit``."""
    return _checked(float, f"a number in {unit}", lambda v: 0 <= v <= maximum, f"a number from 0 to {maximum:g} {unit}")


def _whole(minimum: int, maximum: int | None = None):
    """argparse type: a whole number >= ``minimum`` (and <= ``maximum``, when given)."""
    if maximum is None:
        return _checked(int, "a whole number", lambda v: v >= minimum, f"a whole number >= {minimum}")
    return _checked(int, "a whole number", lambda v: minimum <= v <= maximum,
                    f"a whole number from {minimum} to {maximum}")


#: the most bootstrap resamples ``report --bootstrap`` takes (bounded work: 100000 take minutes on a large study)
MAX_BOOTSTRAP = 100_000


def _mounting_error_arguments(s: argparse.ArgumentParser) -> None:
    """--position-error and --angle-error: the mounting error of the robustness check and the robust
    objective (drake_bpo.run.placements.MountingError)."""
    from drake_bpo.run.placements import ANGLE_ERROR_DEG, MAX_ANGLE_ERROR_DEG, MAX_POSITION_ERROR_M, POSITION_ERROR_M

    s.add_argument("--position-error", type=_at_most(MAX_POSITION_ERROR_M, "m"), default=POSITION_ERROR_M, metavar="M",
                   help=f"mounting error: each world coordinate of the base origin off by up to ±M m "
                        f"(default {POSITION_ERROR_M:g}, at most {MAX_POSITION_ERROR_M:g})")
    s.add_argument("--angle-error", type=_at_most(MAX_ANGLE_ERROR_DEG, "deg"), default=ANGLE_ERROR_DEG, metavar="DEG",
                   help=f"mounting error: the base turned about its origin by exp(r), each component of r "
                        f"within ±DEG deg (default {ANGLE_ERROR_DEG:g}, at most {MAX_ANGLE_ERROR_DEG:g})")


def _placement_arguments(s: argparse.ArgumentParser) -> None:
    """solve's --top, --robust-*, --objective (drake_bpo.run.placements)."""
    from drake_bpo.run import placements as pl

    s.add_argument("--top", type=_whole(1, pl.MAX_TOP), default=pl.TOP_K, metavar="K",
                   help=f"report the K best pairwise distinct bases of the run, solution_2.json ... for the "
                        f"alternatives (default {pl.TOP_K}; 1: the best only; at most {pl.MAX_TOP})")
    s.add_argument("--top-distance", type=_distance, default=pl.TOP_DISTANCE_M, metavar="M",
                   help=f"distinct: positions at least M m apart (default {pl.TOP_DISTANCE_M:g}) ...")
    s.add_argument("--top-angle", type=_at_least_zero("deg"), default=pl.TOP_ANGLE_DEG, metavar="DEG",
                   help=f"... or, in space xyz_rotvec, rotations at least DEG deg apart (default {pl.TOP_ANGLE_DEG:g})")
    s.add_argument("--robust-samples", type=_whole(0, pl.MAX_ROBUST_SAMPLES), default=pl.ROBUST_SAMPLES, metavar="N",
                   help=f"mounting errors to check each reported base at, after the budget (default "
                        f"{pl.ROBUST_SAMPLES}; 0: no robustness check; at most {pl.MAX_ROBUST_SAMPLES})")
    _mounting_error_arguments(s)
    s.add_argument("--robust-seed", type=_whole(0), default=pl.ROBUST_SEED, metavar="S",
                   help=f"seed of the mounting errors and of the robust objective's probes (default {pl.ROBUST_SEED})")
    s.add_argument("--unchanged-margin", type=_distance, default=0.0, metavar="M",
                   help="clearance [m] the unchanged trajectory must keep at a mounting error (default 0: contact)")
    s.add_argument("--objective", choices=["plain", "robust"], default="plain",
                   help="plain: the cycle time (default); robust: the cycle time plus --robust-penalty times "
                        "the share of --robust-probes mounting errors at which the solver fails")
    s.add_argument("--robust-probes", type=_whole(1, pl.MAX_ROBUST_PROBES), default=pl.ROBUST_PROBES, metavar="M",
                   help=f"robust objective: mounting errors per successful candidate, counted in the budget "
                        f"(default {pl.ROBUST_PROBES}; at most {pl.MAX_ROBUST_PROBES})")
    s.add_argument("--robust-penalty", type=_at_least_zero("s"), default=pl.ROBUST_PENALTY_S, metavar="S",
                   help=f"robust objective: seconds added when every probe fails (default {pl.ROBUST_PENALTY_S:g})")


def _robot_arguments(s: argparse.ArgumentParser) -> None:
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


def _solver_params_argument(s: argparse.ArgumentParser) -> None:
    s.add_argument("--params", type=Path, default=None, metavar="FILE.yaml",
                   help="a YAML file whose solver: section sets the solver's options (any other section is an "
                        "error); not with a solution that records its run's settings")


def _goal_order_argument(s: argparse.ArgumentParser) -> None:
    s.add_argument("--goal-order", choices=["task", "file"], default="task",
                   help="task: choose the order of the goals where the task leaves it free (default); "
                        "file: always the task file's order (the study's protocol)")


#: argparse type: a share in [0, 1]
_share = _checked(float, "a share", lambda v: 0 <= v <= 1, "a share from 0 to 1")
#: argparse type: a fraction in (0, 1]
_step_fraction = _checked(float, "a fraction", lambda v: 0 < v <= 1, "a fraction above 0, at most 1")


def _polish_arguments(s: argparse.ArgumentParser, default: float, default_says: str) -> None:
    from drake_bpo.run.run_config import SIGMA

    s.add_argument("--polish", type=_share, default=default, metavar="SHARE",
                   help=f"spend the last SHARE of the budget descending around the best base so far (CMA-ES "
                        f"from it with a small step), whatever the optimizer; 0: the optimizer alone "
                        f"({default_says})")
    s.add_argument("--polish-sigma", type=_step_fraction, default=SIGMA, metavar="FRACTION",
                   help=f"the polish's initial step, a fraction of each coordinate's width (default {SIGMA:g})")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="drake-bpo", description="Robot base-pose optimization on Drake: "
                                "where to place a robot's base for the shortest collision-free cycle.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("inspect", help="load tasks and print a summary of each (exit 1 if any is invalid)")
    s.add_argument("tasks", nargs="+", type=Path, metavar="TASK", help="CoBRA task JSON files")
    s.add_argument("--reach", action="store_true",
                   help="also the reachability precheck per goal: the clearance of the geometry rigid to the TCP "
                        "at the goal pose and the best within its tolerance (builds the task's scene)")
    _robot_arguments(s)
    s.set_defaults(func=cmd_inspect)

    s = sub.add_parser("prepare", help="decompose the mesh obstacles of tasks into the cache ahead of a study "
                                       "(solve and bench do it too, before their budgets start)")
    s.add_argument("tasks", nargs="+", metavar="TASK", help="task files, folders (every *.json below) or globs")
    s.set_defaults(func=cmd_prepare)

    s = sub.add_parser("robot", help="print the assembled robot (joints, limits, reach); export it as URDF")
    s.add_argument("--modules", nargs="+", default=None, metavar="ID",
                   help="module order (default: the study's 105 2 2 24 2 25 1 1 1 GEP2010IL)")
    s.add_argument("--module-set", type=Path, default=None, help="module-set JSON (default: bundled modrob-gen2)")
    s.add_argument("--urdf", type=Path, default=None,
                   help="write the robot as one self-contained URDF, and its joint limits (velocity, acceleration, "
                        "effort) to FILE's name with .limits.yaml (robot.urdf: robot.limits.yaml)")
    s.add_argument("--overwrite", action="store_true", help="let --urdf replace existing files")
    s.add_argument("--urdf-capsules", choices=("split", "drake"), default="split",
                   help="split (default): each capsule as a cylinder and two spheres (plain URDF); drake: keep "
                        "<drake:capsule>, which only Drake reads")
    s.set_defaults(func=cmd_robot)

    s = sub.add_parser("evaluate", help="the cost of one base pose: stage reached, cycle time, stage timings")
    s.add_argument("task", type=Path, help="CoBRA task JSON")
    where = s.add_mutually_exclusive_group(required=True)
    where.add_argument("--base", nargs="+", type=float, metavar="V",
                       help="x y z [m] and optionally rx ry rz (axis-angle, rad) of the base in world")
    where.add_argument("--base-of", type=Path, metavar="SOLUTION",
                       help="the base pose of a CoBRA solution file (reproduces its cost)")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    s.add_argument("--out", type=Path, default=None, help="write the solution (CoBRA format) on success")
    s.add_argument("--overwrite", action="store_true", help="let --out replace an existing file")
    s.add_argument("--failure-cost", type=float, default=20.0, help="cost of a failed pose [s] (default 20)")
    _solver_params_argument(s)
    _goal_order_argument(s)
    s.set_defaults(func=cmd_evaluate)
    _robot_arguments(s)

    s = sub.add_parser("validate", help="re-check a solution from scratch (exit 0 valid, 1 invalid)")
    s.add_argument("task", type=Path)
    s.add_argument("solution", type=Path)
    s.add_argument("--margin", type=_distance, default=None, metavar="M",
                   help="clearance [m] demanded between the robot and the obstacles and between robot bodies "
                        "that are not neighbouring modules (default: the solver's margin, 0.01; 0 checks "
                        "contact only)")
    s.set_defaults(func=cmd_validate)
    _robot_arguments(s)

    s = sub.add_parser("solve", help="optimize the base pose of a task (default: the bundled example)")
    s.add_argument("task", type=Path, nargs="?", default=None, help="CoBRA task JSON (default: bundled example)")
    s.add_argument("--optimizer", default="random",
                   help="dummy, random, ga, bo, sgd, tpe or cmaes (default random)")
    s.add_argument("--space", default="xyz", choices=["xyz", "xyz_rotvec"], help="parameter space (default xyz)")
    s.add_argument("--budget", type=float, default=30.0, help="CPU-time budget [s] (default 30)")
    s.add_argument("--seed", type=int, default=1, help="seed (default 1)")
    s.add_argument("--failure-cost", type=float, default=20.0, help="cost of a failed pose [s] (default 20)")
    s.add_argument("--params", type=Path, default=None, help="YAML file of optimizer hyperparameters")
    s.add_argument("--config", type=Path, default=None, metavar="RUN.json",
                   help="rerun the run whose configuration this file holds (a run.json, a solution, a benchmark "
                        "record): its task, robot, optimizer, seed, settings; only --max-evals and --budget may "
                        "change beside it")
    s.add_argument("--max-evals", type=_whole(1), default=None, metavar="N",
                   help="stop after N evaluations (with a budget large enough, the same seed gives the same "
                        "trace, row for row)")
    s.add_argument("--out", type=Path, default=None,
                   help="output folder (default out/solve/<task>-<optimizer>-<space>-s<seed>, with a -2, -3, ... "
                        "suffix when that holds an earlier run); a folder with an earlier run's results is refused")
    s.add_argument("--overwrite", action="store_true", help="let --out replace the results of an earlier run (all "
                   "its files are removed first: solution_2.json ..., report.html too)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--no-precheck", action="store_true",
                   help="search even when the reachability precheck finds a goal that no base can reach (see "
                        "drake-bpo inspect --reach)")
    s.add_argument("--report", action="store_true", help="also write the report page DIR/report.html (as drake-bpo "
                   "view DIR does)")
    _goal_order_argument(s)
    from drake_bpo.run.run_config import SOLVE_SHARE

    _polish_arguments(s, SOLVE_SHARE, f"default {SOLVE_SHARE:g}, tuned on the BPO24 tuning tasks")
    s.add_argument("--best-known", type=Path, default=None, metavar="FILE.csv",
                   help="a best-known table (studies/best_known.py): print the best base's gap to the best cycle "
                        "time known for the task in this space")
    _placement_arguments(s)
    _robot_arguments(s)
    s.set_defaults(func=cmd_solve)

    s = sub.add_parser("robustness", help="how a solution fares when its base is mounted off: re-planned "
                                          "feasibility and cycle time, and the unchanged trajectory")
    s.add_argument("task", type=Path)
    s.add_argument("solution", type=Path)
    from drake_bpo.run.placements import MAX_ROBUST_SAMPLES, ROBUST_SAMPLES

    s.add_argument("--samples", type=_whole(1, MAX_ROBUST_SAMPLES), default=ROBUST_SAMPLES, metavar="N",
                   help=f"mounting errors (default {ROBUST_SAMPLES}; at most {MAX_ROBUST_SAMPLES})")
    _mounting_error_arguments(s)
    s.add_argument("--seed", type=_whole(0), default=0, metavar="S", help="seed of the mounting errors (default 0)")
    s.add_argument("--margin", type=_distance, default=0.0, metavar="M",
                   help="clearance [m] the unchanged trajectory must keep (default 0: contact only)")
    s.add_argument("--json", action="store_true", help="print the result as JSON")
    _solver_params_argument(s)
    _goal_order_argument(s)
    s.set_defaults(func=cmd_robustness)
    _robot_arguments(s)

    s = sub.add_parser("bench", help="run a grid task x optimizer x space x seed, resumable, locally or on Ray")
    s.add_argument("--tasks", nargs="+", required=True, metavar="PATH_OR_GLOB", help="task files, folders or globs")
    s.add_argument("--optimizers", nargs="+", default=["dummy", "random", "ga", "bo", "sgd"], metavar="NAME",
                   help="dummy, random, ga, bo, sgd, tpe, cmaes (default: the study's five, dummy to sgd)")
    s.add_argument("--spaces", nargs="+", default=["xyz", "xyz_rotvec"], choices=["xyz", "xyz_rotvec"])
    s.add_argument("--seeds", default="1-5", help="seeds, e.g. 1-5 or 1,3,7 (default 1-5)")
    s.add_argument("--budget", type=float, default=60.0, help="CPU-time budget per run [s] (default 60)")
    s.add_argument("--failure-cost", type=float, default=None,
                   help="cost of a failed pose [s] (default: 20 on simple tasks, 50 elsewhere, as in the study)")
    s.add_argument("--params", type=Path, default=None, help="YAML of hyperparameters (per optimizer name)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    s.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on an existing Ray cluster at ADDRESS (host:port of its head); a cluster with "
                   "token authentication needs its token in RAY_AUTH_TOKEN, in the file RAY_AUTH_TOKEN_PATH "
                   "names, or in ~/.ray/auth_token")
    s.add_argument("--wall-limit", type=float, default=None,
                   help="hard wall-clock limit per run [s] (default 3 x budget + 120)")
    s.add_argument("--redo", nargs="+", default=(), choices=["error", "crashed", "timeout"], metavar="STATUS",
                   help="run again the finished runs with these statuses (error, crashed, timeout)")
    s.add_argument("--html", action="store_true", help="also write a static HTML view of each best solution")
    s.add_argument("--out", type=Path, required=True, help="results folder (re-run the same command to resume)")
    s.add_argument("--no-progress", action="store_true")
    _goal_order_argument(s)
    _polish_arguments(s, 0.0, "default: the optimizers as the study ran them")
    s.set_defaults(func=cmd_bench)
    _robot_arguments(s)

    s = sub.add_parser("report", help="Table 1, Figure 3 and Wilcoxon tests from a results folder")
    s.add_argument("results", type=Path, help="a results folder written by drake-bpo bench")
    s.add_argument("--out", type=Path, required=True, help="report folder (Markdown, CSV, PNG)")
    s.add_argument("--paper", type=Path, default=None, help="the study's paper_results folder to compare with "
                   "(default ../shared/bpo24/paper_results when present)")
    s.add_argument("--bootstrap", type=_whole(1, MAX_BOOTSTRAP), default=2000, metavar="N",
                   help=f"bootstrap resamples (default 2000, at most {MAX_BOOTSTRAP})")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--pair-by", choices=["task", "task-seed"], default="task",
                   help="Wilcoxon pairs: per task, the mean over seeds (default; the study's), or per task and seed")
    s.add_argument("--overwrite", action="store_true",
                   help="let --out replace files of the report's names that an earlier report did not write")
    s.set_defaults(func=cmd_report)

    s = sub.add_parser("tune", help="tune an optimizer's hyperparameters with Optuna (TPE, median pruner)")
    s.add_argument("--optimizer", required=True, metavar="NAME",
                   help="ga, bo, sgd, tpe or cmaes; with --polish any optimizer (random, ...)")
    s.add_argument("--polish", action="store_true",
                   help="tune the polish stage the optimizer ends with (its share of the budget and its step; "
                        "the optimizer's hyperparameters at their defaults) instead of its hyperparameters; "
                        "writes OUT/best_polish_NAME.yaml")
    s.add_argument("--tasks", nargs="+", required=True, metavar="PATH_OR_GLOB")
    s.add_argument("--trials", type=int, default=20)
    s.add_argument("--budget", type=float, default=60.0, help="CPU-time budget per task and trial [s]")
    s.add_argument("--space", default="xyz", choices=["xyz", "xyz_rotvec"])
    s.add_argument("--failure-cost", type=float, default=20.0)
    s.add_argument("--storage", default=None, help="Optuna storage URL (default sqlite:///OUT/optuna.db)")
    s.add_argument("--study-name", default=None)
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--out", type=Path, default=Path("out/tune"), help="folder for the study and the best YAML")
    s.set_defaults(func=cmd_tune)

    s = sub.add_parser("view", help="show a task (and a solution) in Meshcat, or write a static HTML page; "
                                    "given a solve output folder, write its report page")
    s.add_argument("task", type=Path, metavar="TASK_OR_FOLDER",
                   help="a CoBRA task file, or the output folder of drake-bpo solve: then write its report page "
                        "(scene, placements, convergence, robustness) to --html (default FOLDER/report.html)")
    s.add_argument("solution", type=Path, nargs="?", default=None)
    s.add_argument("--base", nargs="+", type=float, default=None, metavar="V",
                   help="show the robot at this base pose (x y z [rx ry rz]) instead of a solution's")
    s.add_argument("--html", type=Path, default=None, help="write one self-contained HTML page and exit (an "
                   "existing file only with --overwrite)")
    s.add_argument("--overwrite", action="store_true", help="let --html replace an existing file")
    s.add_argument("--port", type=int, default=None, help="Meshcat port (default: Drake's choice)")
    s.add_argument("--no-wait", action="store_true", help="do not keep serving after showing")
    _robot_arguments(s)
    s.set_defaults(func=cmd_view)
    return p


def _given(parser: argparse.ArgumentParser, command: str, argv: list[str]) -> set[str]:
    """The destinations of the options given on ``command``'s command line (not left at their defaults):
    the command's arguments parsed again onto a namespace whose every attribute is a sentinel."""
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[command]
    unset = object()
    rest = argv[argv.index(command) + 1:] if command in argv else argv
    dests = {a.dest for a in sub._actions if a.dest != argparse.SUPPRESS}
    ns = argparse.Namespace(**{d: unset for d in dests})
    sub.parse_known_args(rest, ns)
    return {d for d in dests if getattr(ns, d) is not unset}


def _terminate_as_interrupt(signum, frame) -> None:
    """SIGTERM handler: stop the way Ctrl-C does (KeyboardInterrupt), so that finished work is kept."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.given = _given(parser, args.command, sys.argv[1:] if argv is None else list(argv))
    if getattr(args, "robot", None) is None and any(getattr(args, k, None) for k in ("tcp", "limits", "package_path")):
        parser.error("--tcp, --limits and --package-path need --robot")
    previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        return int(args.func(args) or 0)
    except DrakeBpoError as e:
        print(f"drake-bpo {args.command}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        for sig in (signal.SIGINT, signal.SIGTERM):  # a further Ctrl-C cannot cut the exit short
            signal.signal(sig, signal.SIG_IGN)
        print(f"drake-bpo {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): nothing more to say, and say it nowhere
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    finally:
        signal.signal(signal.SIGTERM, previous)
