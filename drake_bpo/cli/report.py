"""``drake-bpo report``: the study's tables and figures from a results folder (``drake_bpo.study.report``)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_bpo.cli.common import usage_error, whole
from drake_bpo.files import folder_problem

# drake_bpo.study.report (numpy, pandas) is imported inside run: importing the CLI stays light

#: the most bootstrap resamples ``report --bootstrap`` takes (bounded work: 100000 take minutes on a large study)
MAX_BOOTSTRAP = 100_000


def add_parser(subparsers) -> argparse.ArgumentParser:
    """``report RESULTS --out DIR [--paper DIR] [--bootstrap N] [--seed N] [--pair-by P] [--overwrite]``."""
    s = subparsers.add_parser("report", help="Table 1, Figure 3 and Wilcoxon tests from a results folder")
    s.add_argument("results", type=Path, help="a results folder written by drake-bpo bench")
    s.add_argument("--out", type=Path, required=True, help="report folder (Markdown, CSV, PNG)")
    s.add_argument("--paper", type=Path, default=None, help="the study's paper_results folder to compare with "
                   "(default ../shared/bpo24/paper_results when present)")
    s.add_argument("--bootstrap", type=whole(1, MAX_BOOTSTRAP), default=2000, metavar="N",
                   help=f"bootstrap resamples (default 2000, at most {MAX_BOOTSTRAP})")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--pair-by", choices=["task", "task-seed"], default="task",
                   help="Wilcoxon pairs: per task, the mean over seeds (default; the study's), or per task and seed")
    s.add_argument("--overwrite", action="store_true",
                   help="let --out replace files of the report's names that an earlier report did not write")
    s.set_defaults(func=run)
    return s


def run(args) -> int:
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


#: the old name of :func:`run`
report_cli = run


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
