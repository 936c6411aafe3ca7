"""The on-disk cache shared by the modules that keep derived data (mesh decompositions, robot reach).

Root: ``$DRAKE_BPO_CACHE`` if set, else ``~/.cache/drake_bpo``; each user of the cache has a subfolder.
Entries are keyed by a hash of their inputs' content, so a stale entry is never read.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from drake_bpo.files import write_atomic

ENV = "DRAKE_BPO_CACHE"


def cache_root() -> Path:
    """The cache's root folder (not created)."""
    env = os.environ.get(ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "drake_bpo"


def read_json(sub: str, key: str) -> Any | None:
    """The JSON value cached under ``sub/key.json``, or None when absent or unreadable."""
    path = cache_root() / sub / f"{key}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def write_json(sub: str, key: str, value: Any) -> None:
    """Cache a JSON value atomically; a cache that cannot be written is silently skipped."""
    try:
        write_atomic(cache_root() / sub / f"{key}.json", json.dumps(value))
    except OSError:
        pass
