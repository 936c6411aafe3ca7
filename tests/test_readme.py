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


# ---- the front door: short, one screen wide, every link into docs/ resolves ----------------------------------
def _slug(heading: str) -> str:
    """The anchor of a Markdown heading as GitHub and MyST (myst_heading_anchors) make it."""
    import re

    text = re.sub(r"[^\w\- ]", "", heading.strip().lower())
    return text.replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    fence, out = False, set()
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            fence = not fence
        elif not fence and line.startswith("#"):
            out.add(_slug(line.lstrip("#")))
    return out


def test_readme_is_short_and_no_line_is_wider_than_200_characters():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 300, f"README.md has {len(lines)} lines; details go to docs/"
    wide = [(i + 1, len(l)) for i, l in enumerate(lines) if len(l) > 200]
    assert not wide, f"README.md lines wider than 200 characters (line, width): {wide}"


def test_readme_links_resolve_to_docs_pages_and_their_headings():
    import re

    readme = ROOT / "README.md"
    links = re.findall(r"\]\(([^)\s]+)\)", readme.read_text())
    local = [l for l in links if not l.startswith(("http://", "https://"))]
    assert any(l.startswith("docs/") for l in local)
    for link in local:
        path, _, anchor = link.partition("#")
        page = ROOT / path if path else readme
        assert page.is_file(), f"README links to {link}: no such file"
        if anchor:
            assert anchor in _anchors(page), f"README links to {link}: no such heading in {path or 'README.md'}"


def test_readme_command_table_has_every_command_and_the_docs_each_its_section():
    """One row per `drake-bpo` command, in the README and as a section of docs/commands.md."""
    import re

    from drake_bpo.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction"]
    commands = set(sub.choices)
    rows = [l for l in (ROOT / "README.md").read_text().splitlines() if l.startswith("| [`drake-bpo ")]
    assert {re.match(r"\| \[`drake-bpo (\w+)", r).group(1) for r in rows} == commands
    assert commands <= _anchors(ROOT / "docs" / "commands.md")
