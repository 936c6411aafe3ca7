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


def test_readme_commands_install_the_tested_versions():
    assert all("-c constraints.txt" in c for c in _readme_commands())


def _pins() -> dict[str, str]:
    from packaging.utils import canonicalize_name

    out = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, sep, version = line.partition("==")
            assert sep, f"constraints.txt: {line!r} is not name==version"
            out[canonicalize_name(name)] = version
    return out


def test_constraints_pin_every_requirement_within_its_range():
    """constraints.txt pins each dependency of the project and of its test and robots extras, at a
    version pyproject.toml allows; drake_bpo itself is not pinned."""
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = _pins()
    assert "drake-bpo" not in pins
    extras = project["optional-dependencies"]
    for text in project["dependencies"] + extras["test"] + extras["robots"]:
        req = Requirement(text)
        name = canonicalize_name(req.name)
        assert name in pins, f"constraints.txt does not pin {req.name}"
        assert req.specifier.contains(pins[name], prereleases=True), f"{req.name}=={pins[name]} not in {req}"
