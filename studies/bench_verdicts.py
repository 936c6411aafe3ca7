"""The validator's verdicts on a set of solution files, with this checkout's code and another's, side by side.

Each solution is validated against its task (found by the solution's task ID: a BPO24 task under
``../shared/bpo24/tasks/<ID>.json`` or a bundled example task) at the validator's default margin and at
margin 0 (contact only), then the same with ``--python``'s interpreter (another checkout's code, whose
validator may not know margins: it runs with its own default). It prints the verdicts per group of
solutions, each change of verdict between the two codes with both sets of reasons, and exits 1 when a
solution that the other code found invalid is valid here (which needs a reason in the notes).

    python studies/bench_verdicts.py "out/**/solution*.json" --python ../old/.venv/bin/python
    python studies/bench_verdicts.py out/solve --csv out/bench_verdicts.csv

Rows (one per solution and code) go to ``--csv`` (default ``out/bench_verdicts.csv``).
"""

from __future__ import annotations

import argparse
import glob
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BPO24_TASKS = ROOT.parent / "shared" / "bpo24" / "tasks"


def solution_files(items: list[str]) -> list[Path]:
    """Solution files from files, folders (every ``solution*.json`` below) and globs."""
    out: dict[str, Path] = {}
    for item in items:
        p = Path(item)
        found = sorted(p.rglob("solution*.json")) if p.is_dir() else [p] if p.is_file() else \
            [Path(g) for g in sorted(glob.glob(item, recursive=True)) if Path(g).is_file()]
        for q in found:
            out.setdefault(str(q.resolve()), q)
    return list(out.values())


def task_file_for(task_id: str) -> Path | None:
    """The task file of a task ID: BPO24's, else a bundled example's (None when neither has it)."""
    from drake_bpo.model.generate import example_task_path, list_example_tasks

    p = BPO24_TASKS / f"{task_id}.json"
    if p.is_file():
        return p
    for name in list_example_tasks():
        path = example_task_path(name)
        if json.loads(path.read_text())["header"]["ID"] == task_id:
            return path
    return None


def verdicts(paths: list[Path]) -> list[dict]:
    """One row per solution: the verdict and reasons at the default margin and at margin 0."""
    import inspect

    from drake_bpo.errors import DrakeBpoError
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    has_margin = "margin" in inspect.signature(validate).parameters
    tasks: dict[str, object] = {}
    rows = []
    for path in paths:
        row = {"solution": str(path)}
        try:
            sol = load_solution(path)
            task_path = task_file_for(sol.task_id)
            if task_path is None:
                raise FileNotFoundError(f"no task file for {sol.task_id!r}")
            task = tasks.setdefault(str(task_path), load_task(task_path))
            rep = validate(task, sol)
            row.update(task=sol.task_id, valid=rep.valid, reasons="; ".join(rep.reasons))
            if has_margin:
                rep0 = validate(task, sol, margin=0.0)
                row.update(valid_contact=rep0.valid, reasons_contact="; ".join(rep0.reasons))
        except (DrakeBpoError, OSError, ValueError) as e:
            row.update(task="", valid=None, reasons=f"error: {e}")
        rows.append(row)
    return rows


def group_of(path: str) -> str:
    parts = Path(path).parts
    return "/".join(parts[parts.index("out") + 1:][:1]) if "out" in parts else str(Path(path).parent)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("solutions", nargs="+", help="solution files, folders or globs")
    ap.add_argument("--python", default=None, help="another checkout's interpreter (the code before)")
    ap.add_argument("--csv", type=Path, default=Path("out/bench_verdicts.csv"))
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # rows as JSON on stdout
    args = ap.parse_args(argv)
    paths = solution_files(args.solutions)
    if args.json:
        print(json.dumps(verdicts(paths)))
        return 0

    import pandas as pd

    print(f"{len(paths)} solutions", flush=True)
    frames = [pd.DataFrame(verdicts(paths)).assign(code="this")]
    if args.python:
        out = subprocess.run([args.python, __file__, "--json", *map(str, paths)], capture_output=True, text=True)
        if out.returncode:
            print(out.stderr, file=sys.stderr)
            return 2
        frames.append(pd.DataFrame(json.loads(out.stdout)).assign(code="other"))
    table = pd.concat(frames, ignore_index=True)
    table["group"] = table["solution"].map(group_of)
    args.csv.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.csv, index=False)

    summary = table.groupby(["group", "code"]).agg(solutions=("valid", "size"),
                                                   valid=("valid", lambda v: int((v == True).sum())))  # noqa: E712
    if "valid_contact" in table:
        summary["valid_contact"] = table.groupby(["group", "code"])["valid_contact"].agg(
            lambda v: int((v == True).sum()) if v.notna().any() else None)  # noqa: E712
    print(summary.to_string())
    status = 0
    if args.python:
        this = table[table.code == "this"].set_index("solution")
        other = table[table.code == "other"].set_index("solution")
        changed = [s for s in this.index if this.at[s, "valid"] != other.at[s, "valid"]]
        print(f"\n{len(changed)} verdicts changed (other code -> this code):")
        for s in changed:
            a, b = other.loc[s], this.loc[s]
            print(f"- {s}: {'valid' if a.valid else 'invalid'} -> {'valid' if b.valid else 'invalid'}")
            print(f"    before: {a.reasons or '-'}\n    now:    {b.reasons or '-'}")
            if "valid_contact" in this:
                print(f"    now at margin 0: {'valid' if b.valid_contact else 'invalid'} {b.reasons_contact or ''}")
            if b.valid and not a.valid:
                status = 1
    print(f"\nrows in {args.csv}")
    return status


if __name__ == "__main__":
    sys.exit(main())
