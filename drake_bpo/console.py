"""What the package tells a person while it works: progress lines on stderr (stdout is for results),
and Drake's own log kept quiet where a failure is reported by the caller."""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterator
from contextlib import contextmanager


def say(line: str) -> None:
    """A progress line on stderr, prefixed ``drake-bpo:`` (stdout is for the commands' results)."""
    print(f"drake-bpo: {line}", file=sys.stderr, flush=True)


@contextmanager
def quiet_drake() -> Iterator[None]:
    """Silence Drake's error log inside the block (Toppra and the URDF parser log failures that the
    caller reports itself)."""
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        logger.setLevel(level)
