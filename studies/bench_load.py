"""How long loading a task takes: every BPO24 task file, loaded 5 times each; prints the median over
files of each file's median, the slowest file and the first (cold) load.

    python studies/bench_load.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TASKS = ROOT.parent / "shared" / "bpo24" / "tasks"


def main() -> int:
    t0 = time.perf_counter()
    from drake_bpo.model.task import load_task

    t_import = time.perf_counter() - t0
    files = sorted(TASKS.rglob("*.json"))
    if not files:
        print(f"no task files under {TASKS}", file=sys.stderr)
        return 1
    t0 = time.perf_counter()
    load_task(files[0])
    first = time.perf_counter() - t0
    medians = {}
    for f in files:
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            load_task(f)
            times.append(time.perf_counter() - t0)
        medians[f] = statistics.median(times)
    slow = max(medians, key=medians.get)
    print(f"{len(files)} task files: median load {1000 * statistics.median(medians.values()):.2f} ms; "
          f"slowest {1000 * medians[slow]:.2f} ms ({slow.relative_to(TASKS)}); first load {1000 * first:.2f} ms; "
          f"import of drake_bpo.model.task {1000 * t_import:.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
