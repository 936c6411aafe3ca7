"""``drake-bpo report``: the study's tables and figures from a results folder (``drake_bpo.study.report``)."""

from __future__ import annotations

from pathlib import Path

# drake_bpo.study.report (numpy, pandas) is imported inside report_cli: importing the CLI stays light


def report_cli(args) -> int:
    """``drake-bpo report RESULTS --out DIR [--paper DIR] [--bootstrap N] [--seed N] [--pair-by P]``: write the report,
    print the paths written and Table 1. Errors (missing folder, no runs) raise InputError."""
    from drake_bpo.study.report import default_paper_dir, write_report

    results = Path(args.results)
    paper = getattr(args, "paper", None)
    paper = Path(paper) if paper is not None else default_paper_dir()
    written = write_report(results, Path(args.out), paper_dir=paper, n_boot=int(getattr(args, "bootstrap", 2000)),
                           seed=int(getattr(args, "seed", 0)), pair_by=getattr(args, "pair_by", "task"))
    for name, p in written.items():
        print(f"wrote {p}")
    print()
    print(written["table1.md"].read_text())
    return 0
