"""``drake-bpo solve``'s output folder: the default folder of a run, claimed and locked
(:func:`output_folder`), an earlier run's files found and cleared (``--overwrite``), and ``run.json``
written atomically, also when a signal cuts the solve short (:func:`record_interrupted`)."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

from drake_bpo.errors import DrakeBpoError
from drake_bpo.files import FolderLock, folder_problem, signals_deferred
from drake_bpo.run.task_run import TRACE_FILE

#: the files ``solve`` writes into its output folder (and solution_2.json … for the alternatives)
SOLVE_FILES = ("solution.json", "trace.csv", "run.json")


def default_solve_folder(task: Path, optimizer: str, space: str, seed: int) -> Path:
    """``out/solve/<task file stem>-<optimizer>-<space>-s<seed>``: one folder per task and run setting."""
    return Path("out") / "solve" / f"{Path(task).stem}-{optimizer}-{space}-s{seed}"


def output_folder(given: Path | None, default: Path, *, overwrite: bool = False) -> tuple[Path, FolderLock] | str:
    """The folder ``solve`` writes into, created and locked (:class:`~drake_bpo.files.FolderLock`: one
    solve at a time); or the reason it cannot be used (a str).

    An explicit folder (``given``) that holds the results of an earlier run is refused unless
    ``overwrite``, and one that another solve holds raises DrakeBpoError naming its pid; the default
    folder gets a free ``-2``, ``-3``, … suffix instead, so no run destroys the results of another. The
    earlier run is looked for once the lock is held (a folder in use is refused as such; an earlier run
    may have finished meanwhile)."""
    def taken(p: Path) -> bool:
        return bool(earlier_files(p))

    def refusal(p: Path) -> str:
        return (f"--out {p}: holds the results of an earlier run ({', '.join(earlier_files(p))}); choose another "
                f"folder or add --overwrite")

    candidates = [Path(given)] if given is not None else \
        (default.with_name(f"{default.name}-{k}") if k > 1 else default for k in itertools.count(1))
    for out in candidates:
        problem = folder_problem(out)
        if problem and given is not None:
            return problem
        if problem or (given is None and taken(out) and not overwrite):  # the default moves on untouched
            continue
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            return f"--out {out}: cannot create the folder: {e.strerror or e}"
        lock = FolderLock(out, "output folder", "wait for that solve to end (or stop it), or choose another --out")
        try:
            lock.__enter__()
        except DrakeBpoError:
            if given is not None:
                raise
            continue
        if taken(out) and not overwrite:  # an earlier run finished between the look and the lock
            lock.__exit__()
            if given is not None:
                return refusal(out)
            continue
        return out, lock
    raise AssertionError("unreachable: the default candidates never end")


def earlier_files(out: Path) -> list[str]:
    """The names of the files in ``out`` that a ``solve`` writes (and so would replace): run.json,
    trace.csv, solution.json, the alternatives solution_2.json …, report.html."""
    from drake_bpo.views.report_page import REPORT_FILE

    if not out.is_dir():
        return []
    alternatives = sorted((p.name for p in out.glob("solution_*.json") if p.stem.removeprefix("solution_").isdigit()),
                          key=lambda n: int(Path(n).stem.removeprefix("solution_")))
    return [n for n in (*SOLVE_FILES, REPORT_FILE) if (out / n).is_file()] + alternatives


def clear_earlier_run(out: Path) -> list[str]:
    """Remove what an earlier ``solve`` wrote into ``out`` (:func:`earlier_files`; ``--overwrite``), so
    that the folder never mixes two runs. Returns the names removed."""
    removed = earlier_files(out)
    for name in removed:
        (out / name).unlink()
    return removed


def record_interrupted(out: Path, summary: dict[str, Any], stage: str) -> None:
    """run.json of a solve that a signal cut short in ``stage`` ("search": before the search returned, its
    setup or the validation of its best; "placements": the alternatives, their robustness or the report
    page): ``summary`` with ``interrupted`` the stage; where the search had not returned, ``stopped``
    "interrupted" and the evaluations and success that trace.csv holds."""
    from drake_bpo.run.task_run import read_trace

    summary = {**summary, "interrupted": stage}
    if "evaluations" not in summary:
        rows = read_trace(out / TRACE_FILE, strict=False)
        summary.update({"evaluations": len(rows), "stopped": "interrupted", "success": False,
                        "successes_in_trace": sum(r["success"] for r in rows)})
    write_run_json(out, summary)


def write_run_json(out: Path, summary: dict[str, Any]) -> None:
    """``run.json``: the run's settings and figures (atomically: a killed solve never leaves half a file;
    with SIGINT and SIGTERM held back meanwhile: a second Ctrl-C cannot cut the record short)."""
    from drake_bpo.model.jsonio import write_json_atomic

    with signals_deferred():
        write_json_atomic(out / "run.json", summary)
