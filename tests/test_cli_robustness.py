"""The CLI under bad input, signals and two users: one line naming what is wrong (exit 1, or 2 for a
usage error), never a traceback; no result destroyed that the command did not write; a signal ends a
command cleanly with its finished work kept and no process left behind. Real CLI in subprocesses,
real files."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_bpo.model.generate import example_task_path

TASK = example_task_path()
CLI = [sys.executable, "-m", "drake_bpo.cli"]


def cli(*args: str, cwd: Path | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def assert_clean_error(out: subprocess.CompletedProcess, code: int, *words: str) -> None:
    """Exit status ``code``, no traceback, and the error line names every word."""
    text = out.stdout + out.stderr
    assert out.returncode == code, text
    assert "Traceback" not in text, text
    for w in words:
        assert w in out.stderr, out.stderr


def task_with(tmp_path: Path, edit) -> Path:
    data = json.loads(TASK.read_text())
    edit(data)
    path = tmp_path / "task.json"
    path.write_text(json.dumps(data))
    return path


# ---- tracebacks -----------------------------------------------------------------------------------------
def test_a_negative_seed_is_a_usage_error(tmp_path):
    assert_clean_error(cli("solve", TASK, "--seed", "-5", "--budget", "1", "--out", tmp_path / "x"), 2, "--seed")
    assert_clean_error(cli("bench", "--tasks", TASK, "--seeds=-3", "--optimizers", "dummy", "--out", tmp_path / "b"),
                       2, "--seeds")


def test_robot_urdf_into_a_missing_folder_creates_it_like_view_html(tmp_path):
    target = tmp_path / "missing" / "dir" / "x.urdf"
    out = cli("robot", "--urdf", target)
    assert out.returncode == 0 and target.is_file(), out.stderr


def test_solve_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "afile"
    f.write_text("mine")
    assert_clean_error(cli("solve", TASK, "--budget", "1", "--out", f), 2, "is a file")
    assert f.read_text() == "mine"


def test_a_bad_optuna_storage_is_one_line(tmp_path):
    out = cli("tune", "--optimizer", "ga", "--tasks", TASK, "--trials", "1", "--budget", "1",
              "--storage", "bogus://x", "--out", tmp_path)
    assert_clean_error(out, 1, "--storage", "bogus://x")


def test_a_closed_stdout_ends_evaluate_quietly():
    proc = subprocess.Popen([*CLI, "evaluate", str(TASK), "--base", "0", "0", "0", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.read(10)
    proc.stdout.close()  # what `| head -c 10` does
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err, err


# ---- wrong answers --------------------------------------------------------------------------------------
def test_a_failure_cost_that_is_not_positive_and_finite_is_refused(tmp_path):
    for bad in ("-3", "0", "nan", "inf"):
        assert_clean_error(cli("solve", TASK, "--failure-cost", bad, "--budget", "1", "--out", tmp_path / bad), 2,
                           "--failure-cost")
        assert_clean_error(cli("evaluate", TASK, "--base", "0", "0", "0", "--failure-cost", bad), 2, "--failure-cost")


def test_any_success_beats_every_failure_even_with_a_failure_cost_below_the_cycle_time(tmp_path):
    """A failure cost of 1 s lies below every cycle time of the example task: the best is still a success."""
    out = cli("solve", TASK, "--failure-cost", "1", "--budget", "4", "--no-progress", "--out", tmp_path / "s")
    assert out.returncode == 0, out.stdout + out.stderr
    run = json.loads((tmp_path / "s" / "run.json").read_text())
    assert run["success"] and run["best_cost_s"] > 1.0 and run["valid"]
    rows = (tmp_path / "s" / "trace.csv").read_text().splitlines()[1:]
    best_success = min(float(r.split(",")[3]) for r in rows if r.split(",")[4] == "True")
    assert run["best_cost_s"] == pytest.approx(best_success)


def test_an_infinite_budget_and_a_wall_limit_below_the_budget_are_refused(tmp_path):
    assert_clean_error(cli("solve", TASK, "--budget", "inf", "--out", tmp_path / "a"), 2, "--budget")
    assert_clean_error(cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1", "--budget", "4",
                           "--wall-limit", "2", "--out", tmp_path / "b"), 2, "--wall-limit")


def test_evaluate_json_with_out_prints_only_json_on_stdout(tmp_path):
    sol = tmp_path / "f.json"
    for seed in range(40):  # a base that succeeds, so that --out writes
        import numpy as np

        lo, hi = np.array([-0.6, -0.6, -0.3]), np.array([0.6, 0.6, 0.3])
        x = np.random.default_rng(seed).uniform(lo, hi)
        out = cli("evaluate", TASK, "--base", *[f"{v:.4f}" for v in x], "--json", "--out", sol)
        data = json.loads(out.stdout)  # stdout is JSON alone
        if data["success"]:
            assert sol.is_file() and "wrote" in out.stderr
            return
    pytest.fail("no successful base among 40 samples of the example task")


def test_a_task_without_goals_is_invalid_for_inspect_and_solve(tmp_path):
    path = task_with(tmp_path, lambda d: d.update(goals=[]))
    assert_clean_error(cli("inspect", path), 1, "goals")
    assert_clean_error(cli("solve", path, "--budget", "1", "--out", tmp_path / "o"), 1, "goals")


def test_a_duplicate_json_key_is_an_error_naming_it(tmp_path):
    text = TASK.read_text().replace('"goals":', '"obstacles": [], "goals":', 1)
    path = tmp_path / "dup.json"
    path.write_text(text)
    assert_clean_error(cli("inspect", path), 1, "obstacles", "twice")


def test_a_goal_coordinate_beyond_a_work_cell_is_refused(tmp_path):
    path = task_with(tmp_path, lambda d: d["goals"][0]["goalPose"]["nominal"][0].__setitem__(3, 1e300))
    assert_clean_error(cli("inspect", path), 1, "goals[0].goalPose.nominal", "1e+300")


def test_params_yaml_reads_1e9_as_a_number_and_refuses_fractional_counts(tmp_path):
    from drake_bpo.errors import InputError
    from drake_bpo.run.config import load_params

    f = tmp_path / "p.yaml"
    f.write_text("lr: 1e9\n")
    assert load_params(f, "sgd") == {"lr": 1e9}
    f.write_text("start_tries: 2.7\n")
    with pytest.raises(InputError, match="start_tries.*whole number"):
        load_params(f, "sgd")
    assert_clean_error(cli("solve", TASK, "--optimizer", "sgd", "--params", f, "--budget", "1",
                           "--out", tmp_path / "o"), 1, "start_tries")


@pytest.fixture(scope="module")
def solution_file(tmp_path_factory) -> Path:
    """A real solution of the example task, written by ``drake-bpo solve``."""
    out = tmp_path_factory.mktemp("solved")
    run = cli("solve", TASK, "--budget", "3", "--no-progress", "--out", out / "s")
    assert run.returncode == 0, run.stderr
    return out / "s" / "solution.json"


def test_error_texts_show_plain_numbers(tmp_path, solution_file):
    data = json.loads(solution_file.read_text())
    t = data["trajectory"]["t"] if "trajectory" in data else data["t"]
    t[5] = t[4]  # times not strictly increasing
    path = tmp_path / "sol.json"
    path.write_text(json.dumps(data))
    out = cli("validate", TASK, path)
    assert_clean_error(out, 1, "strictly increasing")
    assert "np.float64" not in out.stderr and f"= {float(t[4])!r}" in out.stderr, out.stderr


# ---- results lost or overwritten ------------------------------------------------------------------------
def test_solve_never_destroys_an_earlier_run(tmp_path):
    first = cli("solve", TASK, "--budget", "2", "--no-progress", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    default = tmp_path / "out" / "solve" / f"{TASK.stem}-random-xyz-s1"
    kept = (default / "solution.json").read_text()
    second = cli("solve", TASK, "--budget", "2", "--no-progress", cwd=tmp_path)
    assert second.returncode == 0, second.stderr
    assert (default / "solution.json").read_text() == kept
    assert (default.with_name(default.name + "-2") / "solution.json").is_file()  # the default moves on
    refused = cli("solve", TASK, "--budget", "1", "--failure-cost", "20", "--out", default, cwd=tmp_path)
    assert_clean_error(refused, 2, "earlier run", "--overwrite")
    assert (default / "solution.json").read_text() == kept


def _wait_for(predicate, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not predicate():
        if time.monotonic() - t0 > timeout:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.2)


def test_sigterm_during_solve_keeps_the_best_like_ctrl_c(tmp_path):
    out_dir = tmp_path / "s"
    proc = subprocess.Popen([*CLI, "solve", str(TASK), "--budget", "120", "--no-progress", "--out", str(out_dir)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    trace = out_dir / "trace.csv"
    _wait_for(lambda: trace.is_file() and ",True," in trace.read_text(), 120, "a first success in the trace")
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=120)
    assert "Traceback" not in stderr, stderr
    run = json.loads((out_dir / "run.json").read_text())
    assert run["stopped"] == "interrupted" and run["success"] and run["valid"]
    assert (out_dir / "solution.json").is_file()


def _children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return [int(p) for p in out.stdout.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    return not (stat.is_file() and stat.read_text().split(")")[-1].split()[0] == "Z")


def _bench(out: Path, budget: str = "60") -> subprocess.Popen:
    return subprocess.Popen([*CLI, "bench", "--tasks", str(TASK), str(example_task_path("simple_1")),
                             "--optimizers", "random", "--spaces", "xyz", "--seeds", "1", "--budget", budget,
                             "--workers", "2", "--no-progress", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_a_signal_to_the_bench_driver_alone_leaves_no_worker_behind(tmp_path, sig):
    if not Path("/proc").is_dir():
        pytest.skip("needs Linux /proc to see the worker processes")
    proc = _bench(tmp_path / "b")
    _wait_for(lambda: len(_children(proc.pid)) >= 2, 120, "two bench workers")
    workers = [p for p in _children(proc.pid) if "resource_tracker" not in Path(f"/proc/{p}/cmdline").read_text()]
    proc.send_signal(sig)  # to the driver only, not its process group
    proc.communicate(timeout=60)
    _wait_for(lambda: not any(_alive(p) for p in workers), 30, "the workers to end")


def test_two_benches_on_one_results_folder_the_second_is_refused(tmp_path):
    out = tmp_path / "b"
    first = _bench(out)
    try:
        _wait_for(lambda: (out / ".lock").is_file() and (out / ".lock").read_text().strip(), 120, "the first lock")
        second = cli("bench", "--tasks", TASK, "--optimizers", "random", "--spaces", "xyz", "--seeds", "1",
                     "--budget", "60", "--workers", "1", "--no-progress", "--out", out)
        assert_clean_error(second, 1, "in use by pid", str(first.pid))
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=60)
    # the lock goes with its owner: the next bench may take the folder over (here: dummy, quick)
    again = cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--spaces", "xyz", "--seeds", "1",
                "--budget", "2", "--workers", "1", "--no-progress", "--out", out)
    assert again.returncode == 0, again.stdout + again.stderr
