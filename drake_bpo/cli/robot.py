"""``drake-bpo robot``: the assembled modular robot (``drake_bpo.model.robot``), printed and exported as URDF."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_bpo.cli.common import usage_error
from drake_bpo.files import replace_problem

# drake_bpo.model.robot (Drake, numpy) is imported inside run: importing the CLI stays light


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``robot [--modules ID...] [--module-set FILE] [--urdf FILE [--overwrite] [--urdf-capsules K]]``."""
    s = subparsers.add_parser("robot", help="print the assembled robot (joints, limits, reach); export it as URDF")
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
    s.set_defaults(func=run)
    return s


def run(args: argparse.Namespace) -> int:
    """Print the robot's summary; with ``--urdf``, write it and its joint limits."""
    from drake_bpo.model.robot import Robot, load_module_set, robot_spec

    ms = load_module_set(args.module_set) if args.module_set else None
    spec = robot_spec(args.modules, ms, source="--modules")
    print(Robot(spec).summary())
    return export(spec, args.urdf, args.overwrite, args.urdf_capsules) if args.urdf else 0


def export(spec, urdf: Path, overwrite: bool, capsules: str) -> int:
    """Write ``spec`` as the URDF ``urdf`` and its limits file (existing files only with ``overwrite``);
    the command's exit status."""
    from drake_bpo.model.robot import export_urdf, limits_path

    problem = (replace_problem(urdf, "--urdf", overwrite)
               or replace_problem(limits_path(urdf), f"--urdf {urdf}: its limits file", overwrite))
    if problem:
        return usage_error("drake-bpo robot", problem)
    try:
        Path(urdf).parent.mkdir(parents=True, exist_ok=True)  # like view --html
        export_urdf(spec, urdf, capsules=capsules)
    except OSError as e:
        print(f"drake-bpo robot: error: --urdf {urdf}: {e.strerror or e}", file=sys.stderr)
        return 1
    print(f"wrote {urdf} and its joint limits {limits_path(urdf)}", file=sys.stderr)
    return 0
