"""What the package tells a person while it works: progress lines on stderr (stdout is for results)."""

from __future__ import annotations

import sys


def say(line: str) -> None:
    """A progress line on stderr, prefixed ``drake-bpo:`` (stdout is for the commands' results)."""
    print(f"drake-bpo: {line}", file=sys.stderr, flush=True)
