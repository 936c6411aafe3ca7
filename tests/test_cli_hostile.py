"""The second hostile pass over the CLI (issue 28): nothing lost, nothing hangs. Files the command did not
write are never replaced without --overwrite, one solve at a time owns its folder, a signal at any stage
leaves run.json, every input gives bounded work, and bad input is one line (exit 2 for a bad argument).
Real CLI in subprocesses, real files, real Drake; each test is one case of the issue (its number in the
name's comment)."""

from __future__ import annotations

import json
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from drake_bpo.run.run_config import SOLUTION_CONFIG_KEY
from tests.test_cli_robustness import CLI, TASK, _wait_for, assert_clean_error, cli
from tests.test_urdf_robot import chain_urdf


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """A solve folder of the example task with an alternative (solution_2.json) and its report page."""
    out = tmp_path_factory.mktemp("solved") / "s"
    run = cli("solve", TASK, "--budget", "3", "--top", "2", "--robust-samples", "2", "--report", "--no-progress",
              "--out", out)
    assert run.returncode == 0, run.stdout + run.stderr
    assert (out / "solution_2.json").is_file() and (out / "report.html").is_file()
    return out


@pytest.fixture(scope="module")
def bench1(tmp_path_factory) -> Path:
    """A small bench folder: three runs of the dummy optimizer on the example task."""
    out = tmp_path_factory.mktemp("bench") / "b"
    run = cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--spaces", "xyz", "--seeds", "1-3", "--budget", "1",
              "--workers", "1", "--no-progress", "--out", out)
    assert run.returncode == 0, run.stdout + run.stderr
    return out


def _copy(folder: Path, tmp_path: Path, name: str = "copy") -> Path:
    target = tmp_path / name
    shutil.copytree(folder, target)
    return target


def _solution_with(tmp_path: Path, solved: Path, name: str, edit) -> Path:
    data = json.loads((solved / "solution.json").read_text())
    edit(data)
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _arm6(tmp_path: Path, joint3: str = "revolute") -> Path:
    path = tmp_path / f"arm6_{joint3}.urdf"
    path.write_text(chain_urdf(6).replace('name="j3" type="revolute"', f'name="j3" type="{joint3}"'))
    return path


# ---- data loss --------------------------------------------------------------------------------------------
def test_1_no_command_overwrites_a_file_it_did_not_write(tmp_path, solved, bench1):
    mine = {name: tmp_path / name for name in ("precious.txt", "precious2.html", "precious3.urdf",
                                               "precious4.limits.yaml")}
    for p in mine.values():
        p.write_text("mine")
    assert_clean_error(cli("view", solved, "--html", mine["precious.txt"]), 2, "precious.txt", "--overwrite")
    assert_clean_error(cli("view", TASK, solved / "solution.json", "--html", mine["precious2.html"]), 2,
                       "precious2.html", "--overwrite")
    assert_clean_error(cli("robot", "--urdf", mine["precious3.urdf"]), 2, "precious3.urdf", "--overwrite")
    # the URDF is new, but its limits file beside it is the user's
    assert_clean_error(cli("robot", "--urdf", tmp_path / "precious4.urdf"), 2, "precious4.limits.yaml")
    assert not (tmp_path / "precious4.urdf").exists()
    rep = tmp_path / "rep_user"
    rep.mkdir()
    (rep / "report.md").write_text("mine")
    (rep / "runs.csv").write_text("mine")
    assert_clean_error(cli("report", bench1, "--out", rep), 2, "report.md", "runs.csv", "--overwrite")
    for p in [*mine.values(), rep / "report.md", rep / "runs.csv"]:
        assert p.read_text() == "mine", p
    # what the command wrote itself it may write again; --overwrite lets it replace the user's file
    assert cli("report", bench1, "--out", tmp_path / "rep_mine").returncode == 0
    again = cli("report", bench1, "--out", tmp_path / "rep_mine")
    assert again.returncode == 0, again.stderr
    forced = cli("robot", "--urdf", mine["precious3.urdf"], "--overwrite")
    assert forced.returncode == 0 and "<robot" in mine["precious3.urdf"].read_text(), forced.stderr


def test_2_two_solves_on_one_folder_the_second_is_refused_and_the_first_keeps_its_record(tmp_path):
    out = tmp_path / "x"
    first = subprocess.Popen([*CLI, "solve", str(TASK), "--seed", "1", "--budget", "60", "--no-progress",
                              "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: (out / "trace.csv").is_file() and (out / ".lock").is_file()
                  and (out / ".lock").read_text().strip(), 120, "the first solve's lock and trace")
        second = cli("solve", TASK, "--seed", "2", "--budget", "2", "--no-progress", "--out", out)
        assert_clean_error(second, 1, "in use by pid", str(first.pid))
        forced = cli("solve", TASK, "--seed", "2", "--budget", "2", "--no-progress", "--overwrite", "--out", out)
        assert_clean_error(forced, 1, "in use by pid", str(first.pid))  # --overwrite does not break a lock
    finally:
        first.send_signal(signal.SIGTERM)
        first.communicate(timeout=120)
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == 1
    rows = (out / "trace.csv").read_text().splitlines()[1:]
    assert len(rows) == run["evaluations"]  # no spliced line


@pytest.mark.parametrize("signals", [("SIGINT",), ("SIGTERM",), ("SIGINT", "SIGINT")])
def test_3_a_signal_after_the_budget_leaves_a_complete_record(tmp_path, signals):
    out = tmp_path / "x"
    proc = subprocess.Popen([*CLI, "solve", str(TASK), "--budget", "1", "--robust-samples", "1000", "--top", "2",
                             "--no-progress", "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    _wait_for(lambda: (out / "solution.json").is_file(), 120, "the best solution")
    time.sleep(2.0)  # in the alternatives or their robustness now
    for name in signals:
        proc.send_signal(getattr(signal, name))
        time.sleep(0.05)
    _, stderr = proc.communicate(timeout=60)
    assert "Traceback" not in stderr, stderr
    assert proc.returncode == 130, stderr
    run = json.loads((out / "run.json").read_text())
    assert run["interrupted"] == "placements" and run["success"] and run["valid"]
    page = cli("view", out)  # the folder is a solve folder still
    assert page.returncode == 0, page.stderr


def test_4_overwrite_with_a_smaller_top_leaves_nothing_of_the_earlier_run(tmp_path, solved):
    out = _copy(solved, tmp_path)
    again = cli("solve", TASK, "--budget", "1", "--top", "1", "--robust-samples", "0", "--no-progress",
                "--overwrite", "--out", out)
    assert again.returncode == 0, again.stderr
    assert not (out / "solution_2.json").exists() and not (out / "report.html").exists()
    assert [p["solution"] for p in json.loads((out / "run.json").read_text())["placements"]] == ["solution.json"]


def test_5_report_says_which_runs_it_left_out(tmp_path, bench1):
    results = _copy(bench1, tmp_path)
    victim = sorted(results.glob("runs/*/result.json"))[0]
    victim.write_text(victim.read_text()[:100])
    out = cli("report", results, "--out", tmp_path / "rep")
    assert out.returncode == 0, out.stderr
    assert "left out 1 of 3 runs" in out.stderr and victim.parent.name in out.stderr, out.stderr


# ---- hangs and runaway work -------------------------------------------------------------------------------
def test_6_a_trajectory_that_jumps_is_refused_before_it_is_sampled(tmp_path, solved):
    def jump(d):
        d["trajectory"]["q"][10][2] = 1e6

    sol = _solution_with(tmp_path, solved, "sol_hugeq.json", jump)
    t0 = time.monotonic()
    out = cli("validate", TASK, sol, timeout=60)
    assert out.returncode == 1 and "jumps by 1e+06 rad" in out.stdout, out.stdout + out.stderr
    assert_clean_error(cli("robustness", TASK, sol, "--samples", "2", timeout=60), 1, "sol_hugeq.json",
                       "trajectory.q", "J3")
    assert time.monotonic() - t0 < 60


def test_7_robust_samples_are_capped(tmp_path, solved):
    assert_clean_error(cli("solve", TASK, "--budget", "1", "--robust-samples", "1000000000", "--out", tmp_path / "x",
                           timeout=30), 2, "--robust-samples", "1000")
    assert_clean_error(cli("robustness", TASK, solved / "solution.json", "--samples", "1000000000", timeout=30), 2,
                       "--samples", "1000")
    assert not (tmp_path / "x").exists()


def test_8_a_huge_seed_range_is_refused_at_once(tmp_path):
    out = cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1-1000000000", "--budget", "1",
              "--out", tmp_path / "b", timeout=30)
    assert_clean_error(out, 2, "--seeds", "at most 1000")


def test_9_bench_on_ray_with_nothing_listening_says_so_at_once(tmp_path):
    with socket.socket() as s:  # a loopback port that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    out = cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1", "--budget", "1", "--no-progress",
              "--ray", f"127.0.0.1:{port}", "--out", tmp_path / "b", timeout=60)
    assert_clean_error(out, 1, f"no Ray head at 127.0.0.1:{port}")
    assert time.monotonic() - t0 < 30


# ---- tracebacks and wrong answers -------------------------------------------------------------------------
def test_10_robustness_refuses_a_trajectory_of_another_width_like_validate(tmp_path, solved):
    def five(d):
        for k in ("q", "dq", "ddq"):
            d["trajectory"][k] = [row[:5] for row in d["trajectory"][k]]

    sol = _solution_with(tmp_path, solved, "sol_5jall.json", five)
    assert_clean_error(cli("robustness", TASK, sol, "--samples", "2"), 1, "sol_5jall.json", "trajectory", "6 joints")
    assert cli("validate", TASK, sol).returncode == 1


def test_11_robustness_refuses_a_solution_for_another_robot_like_validate(tmp_path, solved):
    arm = _arm6(tmp_path)
    # a solution without its run's configuration (an older file, or one written by hand)
    bare = _solution_with(tmp_path, solved, "sol_bare.json", lambda d: d.pop(SOLUTION_CONFIG_KEY, None))
    for args in (("--robot", arm), ()):
        sol = bare
        if not args:  # a solution made for a URDF robot, checked without --robot
            sol = _solution_with(tmp_path, solved, "sol_urdf.json", lambda d: d.update(
                robot={"urdf": "arm6.urdf", "sha256": "0" * 64, "tcp": "l6", "limits": None, "limitsSha256": None}))
        assert cli("validate", TASK, sol, *args).returncode == 1
        assert_clean_error(cli("robustness", TASK, sol, "--samples", "2", *args), 1, sol.name, "robot")
    # a solution that records its robot: --robot beside it is a usage error (its own robot is used)
    assert_clean_error(cli("robustness", TASK, solved / "solution.json", "--samples", "2", "--robot", arm), 2,
                       "solution.json", "--robot")


def test_12_an_out_that_is_a_file_is_one_line_for_bench_report_and_tune(tmp_path, bench1):
    f = tmp_path / "precious.txt"
    f.write_text("mine")
    assert_clean_error(cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1", "--budget", "1",
                           "--out", f), 2, "precious.txt", "is a file")
    assert_clean_error(cli("report", bench1, "--out", f), 2, "precious.txt", "is a file")
    assert_clean_error(cli("tune", "--optimizer", "ga", "--tasks", TASK, "--trials", "1", "--budget", "1",
                           "--out", f), 2, "precious.txt", "is a file")
    assert f.read_text() == "mine"


def test_13_view_finds_the_task_of_a_run_from_another_working_folder(tmp_path):
    shutil.copy(TASK, tmp_path / "ex.json")
    run = cli("solve", "ex.json", "--budget", "1", "--top", "1", "--robust-samples", "0", "--no-progress",
              "--out", "b05", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    (tmp_path / "sub").mkdir()
    page = cli("view", "../b05", cwd=tmp_path / "sub")
    assert page.returncode == 0, page.stderr
    assert (tmp_path / "b05" / "report.html").is_file()


def test_14_view_of_a_folder_with_a_cut_trace_is_an_error_naming_it(tmp_path, solved):
    folder = _copy(solved, tmp_path)
    lines = (folder / "trace.csv").read_text().splitlines(keepends=True)
    for kept in (1, 6):  # the header only; the header and five rows
        (folder / "trace.csv").write_text("".join(lines[:kept]))
        out = cli("view", folder, "--html", tmp_path / f"page{kept}.html")
        assert_clean_error(out, 1, "trace.csv", "cut short")
        assert "UserWarning" not in out.stderr


# ---- unclear messages and exit codes ----------------------------------------------------------------------
def test_15_bad_seeds_and_bases_are_usage_errors_of_the_subcommand(tmp_path):
    for seeds in ("--seeds=-1", "--seeds=5-1", "--seeds=1,x"):
        assert_clean_error(cli("bench", "--tasks", TASK, "--optimizers", "dummy", seeds, "--budget", "1",
                               "--out", tmp_path / "b"), 2, "drake-bpo bench: error:", "--seeds")
    for base in (["nan", "0", "0"], ["inf", "0", "0"], ["0", "0", "0", "nan", "0", "0"], ["0", "0"], ["0"] * 7):
        assert_clean_error(cli("evaluate", TASK, "--base", *base), 2, "drake-bpo evaluate: error:", "--base")


def test_16_a_limits_file_is_read_like_params_and_checked_key_by_key(tmp_path):
    arm = _arm6(tmp_path)
    limits = tmp_path / "arm.limits.yaml"

    def inspect_with(text: str) -> subprocess.CompletedProcess:
        limits.write_text(text)
        return cli("inspect", TASK, "--robot", arm, "--limits", limits)

    out = inspect_with("joints:\n  - {name: j1, velocity: [1\n")
    assert_clean_error(out, 1, "arm.limits.yaml", "malformed YAML", "line")
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    out = inspect_with("joints:\n  - {name: j1, velocity: 1e9, acceleration: 2e1}\n")  # numbers, as in --params
    assert out.returncode == 0 and "no acceleration limit for 5 joint(s)" in out.stderr, out.stderr
    assert_clean_error(inspect_with("joints:\n  - {name: j1, velocty: 2}\n"), 1, "arm.limits.yaml",
                       "joints[0].velocty", "unknown")
    assert_clean_error(inspect_with("joints:\n  - {name: j1, acceleration: 0}\n"), 1, "arm.limits.yaml",
                       "joints[0].acceleration", "positive")
    assert_clean_error(inspect_with("joints:\n  - {name: j1, velocity: 0}\n"), 1, "arm.limits.yaml",
                       "joints[0].velocity")


def test_17_a_floating_joint_is_named_with_its_type(tmp_path):
    assert_clean_error(cli("inspect", TASK, "--robot", _arm6(tmp_path, "floating")), 1, "j3", "floating")


def test_18_a_solve_report_without_success_says_so(tmp_path):
    out = cli("solve", TASK, "--budget", "0.01", "--report", "--no-progress", "--out", tmp_path / "x")
    run = json.loads((tmp_path / "x" / "run.json").read_text())
    assert out.returncode == 1 and not run["success"], out.stdout + out.stderr
    assert "no report page" in out.stderr and not (tmp_path / "x" / "report.html").exists()


def test_18_sigterm_to_a_bench_prints_no_leaked_semaphore_warning(tmp_path):
    if not Path("/proc").is_dir():
        pytest.skip("needs Linux /proc to see the worker processes")
    out = tmp_path / "b"
    proc = subprocess.Popen([*CLI, "bench", "--tasks", str(TASK), "--optimizers", "bo", "ga", "--spaces", "xyz",
                             "--seeds", "1", "--budget", "60", "--workers", "2", "--no-progress", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: len(list(out.glob("runs/*/trace.csv"))) >= 2, 120, "both runs evaluating")
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=60)  # the resource tracker writes to this stderr too
    assert proc.returncode == 130, stderr
    assert "leaked" not in stderr and "Traceback" not in stderr, stderr


# ---- more hostile cases of the same pass (the report of issue 28 lists them) ------------------------------
@pytest.mark.parametrize("args, flag", [
    (("solve", TASK, "--budget", "1", "--top", "1000000000"), "--top"),
    (("solve", TASK, "--budget", "1", "--objective", "robust", "--robust-probes", "1000000000"), "--robust-probes"),
    (("solve", TASK, "--budget", "1", "--position-error", "1e300"), "--position-error"),
    (("report", "nowhere", "--out", "rep", "--bootstrap", "1000000000"), "--bootstrap"),
])
def test_every_count_and_size_is_capped(tmp_path, args, flag):
    assert_clean_error(cli(*args, cwd=tmp_path, timeout=30), 2, flag)


def test_robustness_refuses_a_mounting_error_that_is_another_base(solved):
    for flag in ("--position-error", "--angle-error"):  # 1e300: a hang, or Drake's "Axis is not normalized"
        assert_clean_error(cli("robustness", TASK, solved / "solution.json", "--samples", "2", flag, "1e300",
                               timeout=30), 2, flag)


def test_a_folder_where_a_file_goes_is_a_usage_error(tmp_path, solved):
    folder = tmp_path / "adir"
    folder.mkdir()
    assert_clean_error(cli("evaluate", TASK, "--base", "0", "0", "0", "--out", folder), 2, "is a folder")
    assert_clean_error(cli("robot", "--urdf", folder), 2, "is a folder")
    assert_clean_error(cli("view", solved, "--html", folder), 2, "is a folder")


@pytest.mark.parametrize("port", ["99999", "notaport"])
def test_a_loopback_ray_address_without_a_port_is_refused_at_once(tmp_path, port):
    out = cli("bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1", "--budget", "1", "--no-progress",
              "--ray", f"127.0.0.1:{port}", "--out", tmp_path / "b", timeout=60)
    assert_clean_error(out, 1, f"no Ray head at 127.0.0.1:{port}", "not a TCP port")


def test_a_lock_that_cannot_be_taken_is_one_line(tmp_path):
    for command in (["solve", TASK, "--budget", "1", "--top", "1", "--robust-samples", "0", "--no-progress"],
                    ["bench", "--tasks", TASK, "--optimizers", "dummy", "--seeds", "1", "--budget", "1",
                     "--no-progress"]):
        out = tmp_path / command[0]
        (out / ".lock").mkdir(parents=True)
        assert_clean_error(cli(*command, "--out", out), 1, ".lock", "lock")


def test_solve_report_never_replaces_a_report_page_it_did_not_write(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "report.html").write_text("mine")
    refused = cli("solve", TASK, "--budget", "1", "--top", "1", "--robust-samples", "0", "--report", "--no-progress",
                  "--out", out)
    assert_clean_error(refused, 2, "report.html", "--overwrite")
    assert (out / "report.html").read_text() == "mine"


def test_a_misspelt_key_at_the_top_of_a_limits_file_is_named(tmp_path):
    limits = tmp_path / "arm.limits.yaml"
    limits.write_text("joint:\n  - {name: j1, velocity: 2}\n")
    assert_clean_error(cli("inspect", TASK, "--robot", _arm6(tmp_path), "--limits", limits), 1, "arm.limits.yaml",
                       "joint: unknown key")


# ---- a third look (session 12): files that are not text, options out of range, a stopped tuning -----------
@pytest.mark.parametrize("flag", ["--config", "--params"])
def test_a_settings_file_that_is_not_text_is_one_line_naming_it(tmp_path, flag):
    binary = tmp_path / "garbage.json"
    binary.write_bytes(bytes(range(128, 256)) * 3)
    args = ["solve", "--config", binary] if flag == "--config" else ["solve", TASK, "--params", binary, "--budget", "1"]
    assert_clean_error(cli(*args, "--no-progress", "--out", tmp_path / "o"), 1, "garbage.json", "not UTF-8 text")


@pytest.mark.parametrize("solver, field", [
    ({"ik": {"starts": -1}}, "starts must be a finite number >= 0"),
    ({"scene": {"edge_step_size": 0}}, "edge_step_size must be a finite number > 0"),  # a zero step never ends
    ({"motion": {"retract_distances": [0.1, -0.2]}}, "retract_distances must be a finite number >= 0"),
    ({"ik": {"pose_tolerance": 2.0}}, "pose_tolerance must be a finite number in [0, 1]"),
    ({"timeout": 0}, "timeout must be a finite number > 0"),
])
def test_a_solver_option_out_of_its_range_is_refused_naming_the_file_and_group(tmp_path, solver, field):
    params = tmp_path / "p.yaml"
    params.write_text(json.dumps({"solver": solver}))
    assert_clean_error(cli("solve", TASK, "--params", params, "--budget", "1", "--no-progress", "--out", tmp_path / "o"),
                       1, "p.yaml: solver", field)


def test_sigterm_to_a_tuning_is_one_line_without_optunas_traceback(tmp_path):
    out = tmp_path / "t"
    proc = subprocess.Popen([*CLI, "tune", "--optimizer", "ga", "--tasks", str(TASK), "--trials", "1000",
                             "--budget", "60", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: (out / "optuna.db").is_file(), 120, "the study created")
    time.sleep(3)  # inside a trial's run
    proc.send_signal(signal.SIGTERM)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert "drake-bpo tune: interrupted" in stderr
