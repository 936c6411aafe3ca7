"""The README's two commands are what CI and a new user run: keep .ci/run and the README in step."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _readme_commands() -> list[str]:
    lines = (ROOT / "README.md").read_text().splitlines()
    return [l for l in lines if l.startswith("PYENV_VERSION=3.12 python3.12 -m venv .venv")]


def test_readme_has_the_setup_and_the_test_command():
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert cmds[0].endswith("drake-bpo solve")
    assert "pytest" in cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert _readme_commands()[1] in ci
