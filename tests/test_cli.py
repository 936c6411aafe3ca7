"""The drake-bpo commands as a user runs them: exit codes, what they print, what they write."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from drake_bpo.model.generate import example_task_path
from tests.conftest import BPO24, needs_bpo24


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_help_lists_the_commands():
    out = cli("--help")
    assert out.returncode == 0
    for command in ("inspect", "prepare", "robot", "evaluate", "validate", "solve", "bench", "report", "tune", "view"):
        assert command in out.stdout


def test_help_imports_no_solver_stack():
    # drake-bpo --help builds every command's subparser: none of them may load the solver, the scene or
    # the optimizers (Drake's multibody, Optuna, pandas), which take seconds to import
    code = ("import sys\nfrom drake_bpo.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = ('drake_bpo.pipeline.solver', 'drake_bpo.geometry.scene', 'drake_bpo.optimizers.base', 'pydrake.multibody', "
            "'pydrake.geometry', 'pydrake.planning', 'optuna', 'pandas')\n"
            "print(sorted(m for m in sys.modules if m.startswith(heavy)), file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and "usage: drake-bpo" in out.stdout, out.stderr
    assert out.stderr.strip() == "[]"


def test_each_command_is_one_module_that_owns_its_subparser():
    import argparse

    from drake_bpo.cli import COMMANDS, build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == ["inspect", "prepare", "robot", "evaluate", "validate", "solve", "robustness",
                                 "bench", "report", "tune", "view"]
    for module, (name, parser) in zip(COMMANDS, sub.choices.items(), strict=True):
        assert module.__name__.removeprefix("drake_bpo.cli.").rstrip("_") == name
        assert parser.get_default("func") is module.run


def test_solve_runs_a_run_config_without_a_command_line(tmp_path):
    # the library call under `drake-bpo solve`: a RunConfig and where to write it, no argparse Namespace
    from drake_bpo.cli.solve import SolveOutput, solve
    from drake_bpo.run.placements import RobustnessSettings, TopSettings
    from drake_bpo.run.run_config import RunConfig

    config = RunConfig(optimizer="random", budget_s=600.0, max_evals=12, seed=2, top=TopSettings(k=2),
                       robustness=RobustnessSettings(samples=2)).check()
    status = solve(config, SolveOutput(folder=tmp_path / "run", progress=False))
    record = json.loads((tmp_path / "run" / "run.json").read_text())
    assert status == (0 if record["valid"] else 1) and record["evaluations"] == 12
    assert record["config"] == config.to_json()
    assert record["top"]["k"] == 2 and 1 <= record["top"]["found"] <= 2
    first = record["placements"][0]
    assert first["solution"] == "solution.json" and first["robustness"]["samples"] == 2


def test_inspect_prints_a_summary_and_fails_on_a_bad_file(tmp_path):
    good = cli("inspect", str(example_task_path()))
    assert good.returncode == 0 and "goals: 3" in good.stdout
    bad = tmp_path / "bad.json"
    bad.write_text('{"header": {')
    out = cli("inspect", str(example_task_path()), str(bad))
    assert out.returncode == 1
    assert "bad.json" in out.stderr and "malformed JSON" in out.stderr
    assert "Traceback" not in out.stderr


@needs_bpo24
def test_every_bpo24_task_inspects():
    files = sorted(str(p) for p in (BPO24 / "tasks").rglob("*.json"))
    out = cli("inspect", *files)
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("\ntask ") + out.stdout.startswith("task ") == len(files)


def test_robot_prints_and_exports(tmp_path):
    urdf = tmp_path / "robot.urdf"
    out = cli("robot", "--urdf", str(urdf))
    assert out.returncode == 0 and "reach" in out.stdout and urdf.is_file()
    kinds = {child.tag for g in ET.parse(urdf).iter("geometry") for child in g}  # well-formed XML
    assert kinds == {"box", "cylinder", "sphere"}
    limits = yaml.safe_load((tmp_path / "robot.limits.yaml").read_text())
    assert [j["acceleration"] for j in limits["joints"]] == [0.9, 0.9, 0.9, 1.0, 1.0, 1.0]
    assert "robot.limits.yaml" in out.stderr
    drake = cli("robot", "--urdf", str(tmp_path / "drake.urdf"), "--urdf-capsules", "drake")
    assert drake.returncode == 0 and "<drake:capsule" in (tmp_path / "drake.urdf").read_text()
    bad = cli("robot", "--modules", "105", "1", "GEP2010IL")
    assert bad.returncode == 1 and "--modules[1]" in bad.stderr and "Traceback" not in bad.stderr


def test_evaluate_json_and_bad_base():
    out = cli("evaluate", str(example_task_path()), "--base", "3", "0", "0", "--json")
    assert out.returncode == 1  # outside the base box: a failed pose
    assert json.loads(out.stdout)["stage"] == "base"
    bad = cli("evaluate", str(example_task_path()), "--base", "0", "0")
    assert bad.returncode != 0 and "--base takes 3 numbers" in bad.stderr


def test_solve_writes_a_valid_solution_and_a_trace(tmp_path):
    out = cli("solve", "--optimizer", "random", "--budget", "6", "--seed", "2", "--out", str(tmp_path / "run"))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "best cycle time" in out.stdout and "validator: valid" in out.stdout
    assert (tmp_path / "run" / "solution.json").is_file()
    trace = (tmp_path / "run" / "trace.csv").read_text().splitlines()
    assert trace[0].startswith("eval,cpu_time") and len(trace) > 2
    check = cli("validate", str(example_task_path()), str(tmp_path / "run" / "solution.json"))
    assert check.returncode == 0


def test_solve_rejects_unknown_optimizer(tmp_path):
    out = cli("solve", "--optimizer", "nope", "--budget", "1", "--out", str(tmp_path))
    assert out.returncode == 2 and "unknown optimizer 'nope'" in out.stderr


def _example_with_a_mesh(tmp_path: Path, subdivisions: int = 0) -> Path:
    """The bundled example task plus a non-convex mesh obstacle out of the robot's reach: a square ring
    of 32 triangles, each split in 4 ``subdivisions`` times (5: 32768 triangles, which CoACD takes
    about 4 s of CPU to decompose; 0: about 0.4 s). The file lies at ``<tmp_path>/<ID>.json``, so the
    mesh path is relative to tmp_path."""
    import trimesh

    from tests.test_meshes import _ring

    d = json.loads(example_task_path().read_text())
    tmp_path.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.load(_ring(tmp_path / "ring.stl"))
    for _ in range(subdivisions):
        mesh = trimesh.Trimesh(*trimesh.remesh.subdivide(mesh.vertices, mesh.faces))
    mesh.export(tmp_path / "ring.stl")
    d["obstacles"].append({"ID": "ring", "name": None, "collision": [{
        "type": "mesh", "parameters": {"file": "ring.stl", "scale": [0.5, 0.5, 0.5]},
        "pose": [[1.0, 0.0, 0.0, 6.0], [0.0, 1.0, 0.0, 6.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]}]})
    path = tmp_path / f"{d['header']['ID']}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(d))
    return path


def test_mesh_decomposition_is_not_charged_to_the_budget(tmp_path):
    # A budget shorter than the decomposition: charged to it, the run would end with no evaluation.
    # (The budget still covers building the scene and the robot's reach, uncached here: ~0.5 s.)
    task = _example_with_a_mesh(tmp_path / "task", subdivisions=5)
    env = {**os.environ, "DRAKE_BPO_CACHE": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "solve", str(task), "--optimizer", "random",
                          "--budget", "3", "--seed", "1", "--out", str(tmp_path / "run")],
                         capture_output=True, text=True, env=env)
    assert "decomposing mesh ring.stl" in out.stderr, out.stderr
    assert out.returncode == 0, out.stdout + out.stderr
    assert "validator: valid" in out.stdout
    # prepare fills the cache ahead of a run: a second cache is filled once, then found.
    task = _example_with_a_mesh(tmp_path / "small")
    env2 = {**env, "DRAKE_BPO_CACHE": str(tmp_path / "cache2")}
    first = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "prepare", str(task)],
                           capture_output=True, text=True, env=env2)
    again = subprocess.run([sys.executable, "-m", "drake_bpo.cli", "prepare", str(task)],
                           capture_output=True, text=True, env=env2)
    assert first.returncode == 0 and "1 decomposed now" in first.stdout, first.stdout + first.stderr
    assert again.returncode == 0 and "1 already cached" in again.stdout and "decomposing" not in again.stderr
