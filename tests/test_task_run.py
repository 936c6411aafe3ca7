"""One run path: ``solve`` and ``bench`` perform a run the same way (drake_bpo.run.task_run) and report the same
figures for it."""

from __future__ import annotations

import math

from drake_bpo.model.generate import example_task_path
from drake_bpo.model.task import load_task
from drake_bpo.run.run_config import RunConfig
from drake_bpo.run.task_run import SOLUTION_FILE, TRACE_FILE, run_task


def test_run_task_writes_trace_and_a_validated_solution(tmp_path):
    task = load_task(example_task_path("simple_1"))
    run = run_task(task, tmp_path, RunConfig(optimizer="random", budget_s=6.0, seed=2))
    figures = run.summary(20.0)
    assert (tmp_path / TRACE_FILE).is_file() and figures["n_evals"] == len(run.result.trace) > 0
    assert figures["success"] == run.result.success
    if run.success:
        assert (tmp_path / SOLUTION_FILE).is_file() and figures["valid"] is True
        best = run.result.trace[figures["best_eval"]]
        assert best["success"] and best["cost"] == figures["best_cost"] == min(
            r["cost"] for r in run.result.trace if r["success"])
        first = next(r for r in run.result.trace if r["success"])
        assert figures["first_success_cpu_s"] == first["cpu_time"] <= figures["best_cpu_s"]
    else:
        assert figures["best_cost"] == 20.0 and math.isnan(figures["first_success_cpu_s"])


def test_bench_and_solve_report_the_same_run_alike(tmp_path):
    """The dummy's one evaluation (no budget race) through ``bench``'s record and through ``run_task``."""
    from drake_bpo.study.grid import RunSpec
    from drake_bpo.study.records import run_one

    path = example_task_path("simple_1")
    rec = run_one(RunSpec(path, "dummy", "xyz", 1, 20.0, 20.0), tmp_path / "bench")
    run = run_task(load_task(path), tmp_path / "solve", RunConfig(optimizer="dummy", budget_s=20.0, seed=1))
    figures = run.summary(20.0)
    assert rec["status"] == "ok" and rec["success"] and figures["success"]
    assert rec["best_cost"] == figures["best_cost"] and rec["best_eval"] == figures["best_eval"] == 0
    assert rec["valid"] is figures["valid"] is True
    assert rec["best_params"] == " ".join(f"{v:.9g}" for v in figures["best_params"])


def test_read_trace_types_the_rows_and_keeps_what_a_killed_run_wrote(tmp_path):
    import pytest

    from drake_bpo.errors import InputError
    from drake_bpo.run.task_run import read_trace

    task = load_task(example_task_path("simple_1"))
    # counted in evaluations, not cut by a budget a loaded machine spends on building the scene
    run = run_task(task, tmp_path, RunConfig(optimizer="random", budget_s=120.0, seed=3, max_evals=4))
    rows = read_trace(tmp_path / TRACE_FILE)
    assert len(rows) == len(run.result.trace) == 4 and run.result.stopped == "max_evals"
    for a, b in zip(rows, run.result.trace):
        assert (a["eval"], a["success"], a["stage"], a["reason"]) == (b["eval"], b["success"], b["stage"], b["reason"])
        assert a["cost"] == b["cost"] and a["score"] == b["score"]
        assert a["params"] == [float(f"{v:.9g}") for v in b["params"]]  # written with 9 significant digits
    torn = tmp_path / "torn.csv"
    text = (tmp_path / TRACE_FILE).read_text()
    torn.write_text(text[: text.rindex("\n", 0, len(text) - 1) + 5])  # the last line cut after 4 characters
    assert len(read_trace(torn, strict=False)) == len(rows) - 1
    with pytest.raises(InputError) as err:
        read_trace(torn)
    assert str(torn) in str(err.value) and f"line {len(rows) + 1}" in str(err.value)
    assert read_trace(tmp_path / "missing.csv", strict=False) == []


def test_read_trace_names_the_column_it_cannot_read_and_takes_an_older_trace_without_scores(tmp_path):
    import pytest

    from drake_bpo.errors import InputError
    from drake_bpo.run.task_run import read_trace

    header = "eval,cpu_time,cost,success,stage,reason,params"
    good = "0,0.5,9.25,True,done,,0.1 0.2 0.3"
    old = tmp_path / "old.csv"
    old.write_text(f"{header}\n{good}\n")
    (row,) = read_trace(old)
    assert row["score"] == row["cost"] == 9.25 and row["params"] == [0.1, 0.2, 0.3] and row["success"] is True
    for column, bad_row in (("eval", "1.5,0.5,9.25,True,done,,0 0 0"), ("cpu_time", "1,x,9.25,True,done,,0 0 0"),
                            ("cost", "1,0.5,,True,done,,0 0 0"), ("params", "1,0.5,9.25,True,done,,0 a 0")):
        bad = tmp_path / f"bad_{column}.csv"
        bad.write_text(f"{header}\n{good}\n{bad_row}\n")
        with pytest.raises(InputError) as err:
            read_trace(bad)
        assert str(bad) in str(err.value) and f"line 3: {column}" in str(err.value), (column, str(err.value))
        assert len(read_trace(bad, strict=False)) == 1
