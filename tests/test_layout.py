"""The package layout by layer (drake_bpo's docstring), and the old flat module paths kept for one release."""

from __future__ import annotations

import importlib
import re
import subprocess
import sys
from pathlib import Path

import pytest

import drake_bpo

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"model", "geometry", "pipeline", "optimizers", "run", "study", "views", "cli", "data"}
#: the small shared helpers that every layer may use
SHARED = {"__init__.py", "cache.py", "console.py", "errors.py", "files.py"}


def test_the_folder_list_shows_the_layers():
    pkg = ROOT / "drake_bpo"
    assert {p.name for p in pkg.iterdir() if p.is_dir() and p.name != "__pycache__"} == LAYERS
    assert {p.name for p in pkg.glob("*.py")} == SHARED


@pytest.mark.parametrize("old", sorted(drake_bpo.MOVED))
def test_an_old_path_is_the_moved_module_and_warns(old):
    new = importlib.import_module(f"drake_bpo.{drake_bpo.MOVED[old]}")
    sys.modules.pop(f"drake_bpo.{old}", None)
    with pytest.warns(DeprecationWarning, match=rf"drake_bpo\.{old} moved to drake_bpo\.{drake_bpo.MOVED[old]}"):
        module = importlib.import_module(f"drake_bpo.{old}")
    assert module is new and module.__spec__.name == new.__name__


def test_a_submodule_of_a_moved_package_resolves_too():
    from drake_bpo.pipeline.motion import strategies

    sys.modules.pop("drake_bpo.motion.strategies", None)
    with pytest.warns(DeprecationWarning, match=r"drake_bpo\.motion\.strategies moved"):
        old = importlib.import_module("drake_bpo.motion.strategies")
    assert old is strategies and old.__spec__.name == "drake_bpo.pipeline.motion.strategies"


def test_no_code_of_the_project_uses_an_old_path():
    files = subprocess.run(["git", "ls-files", "*.py", "*.md", "*.ipynb", "*.rst"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    old = re.compile(rf"(?<![\w/])drake_bpo[./]({'|'.join(drake_bpo.MOVED)})\b(?!\.md|/\d)")  # not a format name (drake_bpo.meshes/1)
    here = {"drake_bpo/__init__.py", "tests/test_layout.py"}
    hits = [f"{f}:{n}" for f in files if f not in here and (ROOT / f).exists()
            for n, line in enumerate((ROOT / f).read_text().splitlines(), 1)
            if old.search(line) and "old flat paths" not in line]  # the docs name one, on purpose
    assert not hits, f"old module paths in use: {hits[:10]}"


#: the layers, lowest first: a module imports (at module level) only from its own layer or lower ones
ORDER = ["model", "geometry", "pipeline", "optimizers", "run", "study", "views", "cli"]


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "drake_bpo" and parts[1] in ORDER else None


def test_data_flows_one_way_between_the_layers():
    import ast

    upward = []
    for f in sorted((ROOT / "drake_bpo").rglob("*.py")):
        me = _layer(".".join(f.relative_to(ROOT).with_suffix("").parts))
        for node in ast.parse(f.read_text()).body if me else ():
            names = ([node.module] if isinstance(node, ast.ImportFrom) and node.module else
                     [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            upward += [f"{f.relative_to(ROOT)} imports {m}" for m in names
                       if _layer(m) and ORDER.index(_layer(m)) > ORDER.index(me)]
    assert not upward, upward
