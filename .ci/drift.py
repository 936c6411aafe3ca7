"""Print how a ``pip freeze`` (stdin, or a file) differs from constraints.txt: one line per package whose
version differs, is new, or is gone. Always exits 0: drift is reported, not fatal.

Usage: ``pip freeze --exclude-editable | python .ci/drift.py constraints.txt -``"""

from __future__ import annotations

import re
import sys
from pathlib import Path


def pins(text: str) -> dict[str, str]:
    """``name==version`` lines of a requirements text, by normalized name (PEP 503)."""
    out = {}
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if "==" in line:
            name, version = line.split("==", 1)
            out[re.sub(r"[-_.]+", "-", name).lower()] = version.strip()
    return out


def main(argv: list[str]) -> int:
    tested = pins(Path(argv[1]).read_text())
    newest = pins(sys.stdin.read() if argv[2] == "-" else Path(argv[2]).read_text())
    changed = [(n, tested.get(n), newest.get(n)) for n in sorted(set(tested) | set(newest))
               if tested.get(n) != newest.get(n)]
    for name, old, new in changed:
        print(f"drift: {name}: tested {old or '-'}, newest {new or '-'}")
    print(f"drift: {len(changed)} package(s) differ from {argv[1]}" if changed else
          f"drift: none, the newest versions are those of {argv[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
