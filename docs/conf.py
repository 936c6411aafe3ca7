"""Sphinx configuration of drake_bpo's documentation (the guide pages in Markdown, the API from the docstrings).

Build (warnings are errors, as tests/test_docs.py and CI build it)::

    .venv/bin/sphinx-build -W -b html docs build/docs
"""

from __future__ import annotations

import importlib
import re
import pkgutil
import sys
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives
from docutils.statemachine import StringList
from sphinx.util.nodes import nested_parse_with_titles


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import drake_bpo  # noqa: E402  (after the path: the worktree's package, not an installed copy)

project = "drake_bpo"
author = "drake_bpo developers"
release = version = drake_bpo.__version__

extensions = ["myst_parser", "sphinx.ext.autodoc", "sphinx.ext.napoleon"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "data"]
root_doc = "index"

myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]

napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "show-inheritance": True}
# The docstrings of one object re-exported by a package (drake_bpo.optimizers.Optimizer is
# drake_bpo.optimizers.base.Optimizer) make a plain word such as `defaults` match several targets.
suppress_warnings = ["ref.python"]

html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"description": "where to bolt the robot down", "fixed_sidebar": True}


def package_modules(package: str, recursive: bool) -> list[str]:
    """The importable modules of a package, in name order: the package itself, then its modules (and,
    when recursive, those of its subpackages; otherwise its subpackages are left to their own pages)."""
    pkg = importlib.import_module(package)
    names = [package]
    for info in sorted(pkgutil.iter_modules(pkg.__path__, package + "."), key=lambda i: i.name):
        if info.name.rsplit(".", 1)[1].startswith("_"):
            continue
        if info.ispkg:
            if recursive:
                names += package_modules(info.name, recursive)
            continue
        names.append(info.name)
    return names


class PackageApi(Directive):
    """``.. package-api:: drake_bpo.optimizers``: one section with ``automodule`` per module of the package, found
    by walking it, so a module added, moved or removed needs no edit here (``:recursive:`` takes subpackages in)."""

    required_arguments = 1
    option_spec = {"recursive": directives.flag}

    def run(self) -> list[nodes.Node]:
        lines: list[str] = []
        for name in package_modules(self.arguments[0], "recursive" in self.options):
            lines += [name, "-" * len(name), "", f".. automodule:: {name}", ""]
        node = nodes.section()
        nested_parse_with_titles(self.state, StringList(lines, source=f"package-api {self.arguments[0]}"), node)
        return node.children


def _escape_bars(text: str) -> str:
    """``|`` as a character: the docstrings write ``|x|`` for an absolute value, not a reST substitution."""
    return re.sub(r"(?<!\\)\|", r"\\|", text)


def plain_text_math(app, what, name, obj, options, lines: list[str]) -> None:
    """Keep the docstrings' plain-text notation as written: each ``|`` outside an inline literal is escaped, and an
    inline literal with a space before its closing backticks is closed where its text ends."""
    for i, line in enumerate(lines):
        out, at = [], 0
        while (start := line.find("``", at)) >= 0 and (end := line.find("``", start + 2)) >= 0:
            out += [_escape_bars(line[at:start]), "``" + line[start + 2:end].strip() + "``"]
            at = end + 2
        lines[i] = "".join(out) + _escape_bars(line[at:])


def setup(app) -> dict[str, bool]:
    app.add_directive("package-api", PackageApi)
    app.connect("autodoc-process-docstring", plain_text_math, priority=100)  # before napoleon's (500)
    return {"parallel_read_safe": True}
