"""``drake-bpo prepare``: the convex decompositions of the tasks' mesh obstacles, into the cache
(``drake_bpo.geometry.meshes``)."""

from __future__ import annotations

import argparse
import sys

from drake_bpo.console import say
from drake_bpo.errors import DrakeBpoError
from drake_bpo.study.runner import expand_tasks

# drake_bpo.geometry.meshes and drake_bpo.model.task (Drake, numpy) are imported inside run: importing the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``prepare TASK...``."""
    s = subparsers.add_parser("prepare", help="decompose the mesh obstacles of tasks into the cache ahead of a study "
                                              "(solve and bench do it too, before their budgets start)")
    s.add_argument("tasks", nargs="+", metavar="TASK", help="task files, folders (every *.json below) or globs")
    s.set_defaults(func=run)
    return s


def run(args: argparse.Namespace) -> int:
    """Decompose each task's mesh obstacles, one line per task; exit status 1 when a task failed."""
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
