"""``drake-bpo evaluate``: the cost of one base pose (``drake_bpo.pipeline.solver.TaskSolver.evaluate``), with the
command's settings or the ones a solution records (``drake_bpo.run.run_config.reevaluation_config``)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from drake_bpo.cli.common import base_problem, reevaluation_options, say, usage_error, usage_problem
from drake_bpo.files import replace_problem

# the solver, task and solution modules (Drake, numpy) are imported inside the functions: importing the
# CLI stays light

PROG = "drake-bpo evaluate"


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``evaluate TASK (--base V... | --base-of SOLUTION) [--json] [--out FILE] ...``."""
    s = subparsers.add_parser("evaluate", help="the cost of one base pose: stage reached, cycle time, stage timings")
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
    reevaluation_options(s)
    s.set_defaults(func=run)
    return s


def run(args: argparse.Namespace) -> int:
    """Evaluate the base pose of ``--base`` or ``--base-of``; print the result; write ``--out`` on success.
    Exit status 0 when the pose succeeds, 1 when it fails, 2 for a bad argument."""
    from drake_bpo.run.run_config import describe_reevaluation, reevaluation_config
    from drake_bpo.model.solution import load_solution

    problem = (usage_problem(failure_cost=args.failure_cost) or (base_problem(args.base) if args.base else "")
               or (replace_problem(args.out, "--out", args.overwrite) if args.out is not None else ""))
    if problem:
        return usage_error(PROG, problem)
    solution = load_solution(args.base_of) if args.base_of is not None else None
    config = reevaluation_config(args, solution, args.base_of)
    if isinstance(config, str):
        return usage_error(PROG, config)
    if solution is not None and solution.config is not None:
        say(describe_reevaluation(config, args.base_of))
    result, solver = evaluate(config, args.task, solution, args.base, source=args.base_of)
    print(json.dumps(result.summary_dict(), indent=2) if args.json else result.report())
    if args.out and result.success:
        return write(result, solver, config, args.out)
    if args.out:
        print(f"no solution written: {result.reason}", file=sys.stderr)
    return 0 if result.success else 1


def evaluate(config, task_file: Path, solution, base: list[float] | None, *, source: Path | None = None):
    """The solver's result at the base pose X_WB of ``solution`` (else of ``base``: x y z [m] and
    optionally rx ry rz [rad], checked), on the task file with the solver of ``config`` (read from
    ``source``, for the errors); (result, solver)."""
    from drake_bpo.geometry.meshes import prepare
    from drake_bpo.run.run_config import SOLUTION_CONFIG_KEY, build_solver
    from drake_bpo.model.task import load_task

    task = load_task(task_file)
    prepare(task, say=say)
    solver = build_solver(config, task, source=source, key=SOLUTION_CONFIG_KEY)
    if solution is not None:
        X_WB = solution.X_WB
    else:
        from drake_bpo.model.space import pose_from_xyz_rotvec

        X_WB = pose_from_xyz_rotvec(base)  # checked by base_problem
    return solver.evaluate(X_WB), solver


def write(result, solver, config, out: Path) -> int:
    """``--out``: the successful ``result`` as a CoBRA solution recording ``config``; the exit status."""
    from drake_bpo.model.solution import write_solution

    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        write_solution(dataclasses.replace(result.to_solution(solver), config=config.to_json()), out)
    except OSError as e:
        print(f"{PROG}: error: --out {out}: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"wrote {out}", file=sys.stderr)
    return 0
