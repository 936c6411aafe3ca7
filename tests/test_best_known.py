"""The best-known table (drake_bpo.study.best_known, studies/best_known.py) over real bench and solve folders, and
``solve --best-known``'s gap line."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from drake_bpo.study.best_known import KEY, best_known, collect_runs, gaps, read_table
from drake_bpo.model.generate import example_task_path
from tests.conftest import ROOT


def cli(*args, timeout=900):
    return subprocess.run([sys.executable, "-m", "drake_bpo.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def runs_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("best_known")
    tasks = [example_task_path("simple_0"), example_task_path("simple_1")]
    bench = cli("bench", "--tasks", *tasks, "--optimizers", "dummy", "random", "--spaces", "xyz", "--seeds", "1",
                "--budget", "4", "--workers", "2", "--no-progress", "--out", root / "bench")
    assert bench.returncode == 0, bench.stderr
    solve = cli("solve", tasks[1], "--max-evals", "12", "--budget", "300", "--top", "1", "--robust-samples", "0",
                "--no-progress", "--out", root / "solve")
    assert solve.returncode == 0, solve.stderr
    return root


def test_the_table_holds_the_best_valid_run_per_task_and_every_gap_is_measured_from_it(runs_folder):
    runs = collect_runs([runs_folder])
    assert len(runs) == 5 and set(runs["folder"].map(lambda f: f.split("/")[-1])) == {"bench", "solve"}
    table = best_known(runs)
    ok = runs[runs["success"] & runs["valid"]]
    assert len(table) == ok.groupby(list(KEY)).ngroups == 2
    for _, entry in table.iterrows():
        same = ok[(ok["task_id"] == entry["task_id"]) & (ok["space"] == entry["space"])]
        assert entry["best_cost_s"] == same["cost_s"].min() and entry["runs"] == len(same)
        found = same[same["run"] == entry["run"]]
        assert (found["cost_s"] == entry["best_cost_s"]).all() and entry["code"].startswith("drake_bpo ")
    measured = gaps(runs, table)
    good = measured[measured["success"] & measured["valid"]]
    assert (good["gap"] >= 0).all() and (good["gap"] == 0).sum() >= len(table)
    assert ((good["cost_s"] / good["best_known_s"] - 1) == good["gap"]).all()
    assert measured.loc[~(measured["success"] & measured["valid"]), "gap"].isna().all()


def test_the_study_script_writes_the_table_and_solve_prints_the_gap(runs_folder, tmp_path):
    out = tmp_path / "table.csv"
    p = subprocess.run([sys.executable, str(ROOT / "studies" / "best_known.py"), str(runs_folder), "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    table = read_table(out)
    assert len(table) == 2 and (tmp_path / "table_runs.csv").is_file()
    task = example_task_path("simple_1")
    run = cli("solve", task, "--max-evals", "12", "--budget", "300", "--top", "1", "--robust-samples", "0",
              "--no-progress", "--polish", "0", "--out", tmp_path / "again", "--best-known", out)
    assert run.returncode == 0, run.stderr
    line = next(line for line in run.stdout.splitlines() if line.startswith("best known"))
    cost = float(re.search(r"best cycle time ([0-9.]+) s", run.stdout).group(1))
    known = float(re.search(r"best known ([0-9.]+) s", line).group(1))
    from drake_bpo.model.task import load_task

    entry = table[table["task_id"] == load_task(task).id]
    assert len(entry) == 1 and known == pytest.approx(float(entry["best_cost_s"].iloc[0]), abs=5e-4)
    gap = float(re.search(r"is ([0-9.]+)% (above|below)", line).group(1)) / 100
    assert gap == pytest.approx(abs(cost / known - 1), abs=1e-3)


def test_a_bad_table_is_refused_before_the_search(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("task_id,space\nx,xyz\n")
    run = cli("solve", "--budget", "300", "--out", tmp_path / "s", "--best-known", bad, timeout=120)
    assert run.returncode == 1 and str(bad) in run.stderr and "goal_order" in run.stderr
    assert "Traceback" not in run.stderr and not (tmp_path / "s" / "trace.csv").exists()
    bad.write_text("task_id,space,goal_order,robot,best_cost_s\nx,xyz,task,modular,12.5\ny,xyz,task,modular,abc\n")
    run = cli("solve", "--budget", "300", "--out", tmp_path / "s2", "--best-known", bad, timeout=120)
    assert run.returncode == 1 and f"{bad}: line 3: best_cost_s" in run.stderr and "'abc'" in run.stderr
    assert "Traceback" not in run.stderr
