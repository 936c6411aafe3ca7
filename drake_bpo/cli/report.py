"""``drake-bpo report``: the study's tables and figures from a results folder (``drake_bpo.study.report``)."""

from __future__ import annotations

import sys
from pathlib import Path

from drake_bpo.cli.common import usage_error
from drake_bpo.files import folder_problem

# drake_bpo.study.report (numpy, pandas) is imported inside report_cli: importing the CLI stays light


def report_cli(args) -> int:
    """``drake-bpo report RESULTS --out DIR [--paper DIR] [--bootstrap N] [--seed N] [--pair-by P] [--overwrite]``:
    write the report, print the paths written and Table 1, and on stderr the runs left out of the statistics.
    Errors (missing folder, no runs) raise InputError; an --out that is a file, or holds files of the report's
    names that an earlier report did not write (without --overwrite), is a usage error (2)."""
    from drake_bpo.study.report import default_paper_dir, foreign_report_files, write_report

    prog = "drake-bpo report"
    problem = folder_problem(args.out)
    foreign = [] if problem or getattr(args, "overwrite", False) else foreign_report_files(args.out)
    if foreign:
        problem = (f"--out {args.out}: holds {', '.join(foreign)}, not written by drake-bpo report; choose another "
                   f"folder or add --overwrite")
    if problem:
        return usage_error(prog, problem)
    results = Path(args.results)
    paper = getattr(args, "paper", None)
    paper = Path(paper) if paper is not None else default_paper_dir()
    written = write_report(results, Path(args.out), paper_dir=paper, n_boot=int(getattr(args, "bootstrap", 2000)),
                           seed=int(getattr(args, "seed", 0)), pair_by=getattr(args, "pair_by", "task"))
    for name, p in written.items():
        print(f"wrote {p}")
    print()
    print(written["table1.md"].read_text())
    _say_left_out(prog, written["runs.csv"])
    return 0


def _say_left_out(prog: str, runs_csv: Path, shown: int = 10) -> None:
    """On stderr: how many runs of the report's runs.csv were left out of the statistics (status not ok:
    unreadable, crashed, timeout, error) and why, the first ``shown`` by name."""
    import pandas as pd

    runs = pd.read_csv(runs_csv)
    out = runs[~runs["included"].astype(bool)]
    if out.empty:
        return
    print(f"{prog}: left out {len(out)} of {len(runs)} runs (status not ok; listed in report.md):", file=sys.stderr)
    for r in out.head(shown).itertuples():
        err = str(r.error) if isinstance(r.error, str) else ""
        print(f"  {r.run_id if isinstance(r.run_id, str) else '?'}: {r.status}: {err}", file=sys.stderr)
    if len(out) > shown:
        print(f"  ... and {len(out) - shown} more", file=sys.stderr)
