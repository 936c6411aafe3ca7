"""The ``drake-bpo`` command line: parsing and printing only; the work lives in the library modules.

One module per command, each owning its subparser (``add_parser(subparsers)``) and its ``run(args)``,
which builds the run configuration (``drake_bpo.run.run_config``) or the library objects and calls the
library: ``inspect_`` (``inspect``), ``prepare``, ``robot``, ``evaluate``, ``validate``, ``solve``
(its output folder in ``solve_folder``), ``robustness``, ``bench``, ``report``, ``tune``, ``view``;
``common`` holds the options and checks they share. :func:`build_parser` assembles them in
:data:`COMMANDS`' order.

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
import os
import signal
import sys

from drake_bpo.cli import (bench, evaluate, inspect_, prepare, report, robot, robustness, solve, tune, validate,
                           view)
from drake_bpo.errors import DrakeBpoError

# the library modules that load Drake or numpy are imported inside the commands that use them, so that
# importing the CLI (``drake-bpo --help``, a usage error) stays light

#: the commands, in the order ``drake-bpo --help`` lists them: each module's ``add_parser(subparsers)``
#: adds its subparser, whose ``func`` default is the module's ``run(args)``
COMMANDS = (inspect_, prepare, robot, evaluate, validate, solve, robustness, bench, report, tune, view)


def build_parser() -> argparse.ArgumentParser:
    """The ``drake-bpo`` parser: one subparser per module of :data:`COMMANDS`."""
    p = argparse.ArgumentParser(prog="drake-bpo", description="Robot base-pose optimization on Drake: "
                                "where to place a robot's base for the shortest collision-free cycle.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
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
    """``drake-bpo``: parse ``argv`` (default: the process's), run the command; its exit status."""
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
