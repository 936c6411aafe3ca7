"""``drake-bpo view``: a task, a solution or a base in Meshcat or a static HTML page (``drake_bpo.views.viz``), or
the report page of a ``solve`` folder (``drake_bpo.views.report_page``)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from drake_bpo.cli.common import base_problem, robot_of, robot_options, usage_error
from drake_bpo.files import replace_problem

# the viewer and the task and solution modules (Drake, numpy) are imported inside the functions: importing
# the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``view TASK_OR_FOLDER [SOLUTION] [--base V...] [--html FILE [--overwrite]] [--port P] [--no-wait]``."""
    s = subparsers.add_parser("view", help="show a task (and a solution) in Meshcat, or write a static HTML page; "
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
    robot_options(s)
    s.set_defaults(func=run)
    return s


def run(args: Any) -> int:
    """A solve output folder: its report page (:func:`page_cli`); else the task (:func:`view_cli`)."""
    if args.task.is_dir():
        return page_cli(args)
    return view_cli(args)


def view_cli(args: Any) -> int:
    """``drake-bpo view``: see ``drake-bpo view --help``."""
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task
    from drake_bpo.views.viz import Viewer, as_pose, check_solution, new_meshcat, write_html

    problem = (base_problem(args.base) if args.base is not None else "") or \
        (replace_problem(args.html, "--html", args.overwrite) if args.html is not None else "")
    if problem:
        return usage_error("drake-bpo view", problem)
    task = load_task(args.task)
    robot = robot_of(args)
    solution = load_solution(args.solution) if args.solution is not None else None
    if solution is not None:
        check_solution(task, solution, args.solution)
    X_WB = as_pose(args.base) if args.base is not None else None
    if X_WB is not None and not task.base.contains(X_WB):
        print("note: this base pose is outside the task's basePlacement")
    if args.html is not None:
        path = write_html(task, solution, args.html, X_WB, port=args.port if args.port is not None else 0, spec=robot)
        print(f"wrote {path}")
        return 0
    viewer = Viewer(task, meshcat=new_meshcat(args.port), spec=robot)
    print(f"Meshcat: {viewer.url}")
    if X_WB is not None:
        viewer.show_base(X_WB)
    elif solution is not None:
        viewer.show_solution(solution, file=args.solution)
        print(f"playing the solution: cycle time {solution.cost:.2f} s")
    if args.no_wait:
        return 0
    print("serving; press Ctrl-C to stop", flush=True)
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        print()
    return 0


def page_cli(args: Any) -> int:
    """``drake-bpo view FOLDER [--html PATH [--overwrite]]``: write the report page of a solve output folder
    (an existing PATH other than FOLDER/report.html only with --overwrite)."""
    from drake_bpo.views.report_page import REPORT_FILE, write_report

    extra = [name for name, given in (("SOLUTION", args.solution is not None), ("--base", args.base is not None))
             if given]
    if extra:
        return usage_error("drake-bpo view", f"{args.task} is a folder (a solve output): its report page takes no "
                                             f"{' or '.join(extra)}")
    own = Path(args.task) / REPORT_FILE  # the folder's own page (the default) is the folder's: replaced freely
    if args.html is not None and Path(args.html).resolve() != own.resolve():
        problem = replace_problem(args.html, "--html", args.overwrite)
        if problem:
            return usage_error("drake-bpo view", problem)
    path = write_report(args.task, args.html, port=args.port if args.port is not None else 0)
    print(f"wrote {path}")
    return 0
