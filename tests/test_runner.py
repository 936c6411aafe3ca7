"""The benchmark runner: a real grid of real runs (real Drake scenes, real solver, real files), each in its
own process; resume after a kill; crashed, timed-out and failing runs; the same grid on a local Ray
instance. Budgets are tiny (1 s CPU) and at most 2 processes run at once."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from argparse import Namespace
from pathlib import Path

import pandas as pd
import pytest

from drake_bpo.errors import InputError
from drake_bpo.model.generate import example_task_path
from drake_bpo.study.runner import (PLUGINS_ENV, RunSpec, default_failure_cost, expand_tasks, load_evaluations,
                                    load_runs, parse_seeds, run_grid, task_set)
from tests.conftest import ROOT
from tests.test_plugins import write_plugin_dist

PY = sys.executable
BUDGET = 1.0
TASKS = [example_task_path("simple_0"), example_task_path("simple_1")]

#: optimizers that misbehave on purpose, found in every run's process as entry-point plugins
#: (:data:`PLUGIN_ENTRY_POINTS`), or registering themselves through DRAKE_BPO_PLUGINS (+ :data:`SELF_REGISTER`)
PLUGIN_SOURCE = '''
"""Test-only optimizers for the runner tests."""
import os
import resource
import signal
import time

from drake_bpo.optimizers.base import Optimizer, register


class Segfault(Optimizer):
    """Kills its own process with SIGSEGV on the first ask (no core file)."""

    name = "test_segfault"

    def ask(self):
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        os.kill(os.getpid(), signal.SIGSEGV)


class Sleeper(Optimizer):
    """Sleeps in ask (no CPU time spent, so the CPU budget never runs out)."""

    name = "test_sleep"

    def ask(self):
        time.sleep(600)
        return self.space.nominal()
'''

#: the deprecated way: the module named in DRAKE_BPO_PLUGINS registers its optimizers on import
SELF_REGISTER = '''
for cls in (Segfault, Sleeper):
    register(cls)
'''

#: the test optimizers as an installed plugin package declares them (group drake_bpo.optimizers)
PLUGIN_ENTRY_POINTS = {"test_segfault": "rt_test_plugins:Segfault", "test_sleep": "rt_test_plugins:Sleeper"}


def write_test_plugins(folder: Path) -> Path:
    """The test optimizers in ``folder`` as an installed distribution with :data:`PLUGIN_ENTRY_POINTS`
    (``importlib.metadata`` finds it in every process that has ``folder`` on its path)."""
    return write_plugin_dist(folder, "rt-test-plugins", PLUGIN_ENTRY_POINTS, {"rt_test_plugins": PLUGIN_SOURCE})


@pytest.fixture()
def plugins(tmp_path, monkeypatch):
    """The test optimizers as an entry-point plugin on the path, here and in spawned children (they
    inherit sys.path): the runs' registries find them with no setting."""
    folder = write_test_plugins(tmp_path / "plugins")
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.delenv(PLUGINS_ENV, raising=False)
    return folder


@pytest.fixture()
def env_plugins(tmp_path, monkeypatch):
    """The test optimizers the deprecated way: a module that registers them, importable here and in
    spawned children, named in DRAKE_BPO_PLUGINS (which they inherit)."""
    folder = tmp_path / "env_plugins"
    folder.mkdir()
    (folder / "rt_env_plugins.py").write_text(PLUGIN_SOURCE + SELF_REGISTER)
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv(PLUGINS_ENV, ",".join(filter(None, [os.environ.get(PLUGINS_ENV), "rt_env_plugins"])))
    return folder


def tiny_specs() -> list[RunSpec]:
    return [RunSpec(t, o, "xyz", 1, BUDGET, 20.0) for t in TASKS for o in ("dummy", "random")]


@pytest.fixture(scope="module")
def tiny_grid(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny_grid")
    specs = tiny_specs()
    runs = run_grid(specs, out, workers=2, progress=False)
    return specs, out, runs


# ---- no Drake: names, sets, ids ---------------------------------------------------------------------------
def test_task_sets_and_failure_costs():
    assert task_set("Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/12") == "simple"
    assert task_set("Whitman2020/with_torque/variable_base_xyz_any_rot/5g_5o/3") == "hard"
    assert task_set("Liu2020/Case2b/variable_base_xyz_any_rot/Schunk_DMU_125P_0") == "real"
    assert task_set("base_opt/edge_case/mystic_field_hard_0") == "edge_hard"
    assert task_set("base_opt/edge_case/c_sim_medium_0") == "edge_medium"
    assert task_set("drake_bpo/generated/simple/1") == "generated_simple"
    assert task_set("drake_bpo/generated/hard/0") == "generated_hard"
    assert task_set("Whitman2020/with_torque/3g_3o/2") == "other"  # fixed base
    assert task_set("/x/tasks/Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/0.json") == "simple"
    assert [default_failure_cost(s) for s in ("simple", "generated_simple", "hard", "real", "edge_hard")] == \
        [20.0, 20.0, 50.0, 50.0, 50.0]


def test_seeds_tasks_and_run_ids(tmp_path):
    assert parse_seeds("1-5") == [1, 2, 3, 4, 5]
    assert parse_seeds("1,3,7") == [1, 3, 7]
    assert parse_seeds("1-3,2,9") == [1, 2, 3, 9]
    with pytest.raises(InputError, match="seeds"):
        parse_seeds("one")

    folder = tmp_path / "tasks"
    (folder / "sub").mkdir(parents=True)
    for name in ("10", "2", "sub/1"):
        shutil.copy(TASKS[0], folder / f"{name}.json")
    assert [p.name for p in expand_tasks([folder])] == ["2.json", "10.json", "1.json"]
    assert [p.name for p in expand_tasks([str(folder / "*.json"), folder / "2.json"])] == ["2.json", "10.json"]
    with pytest.raises(InputError, match="nope"):
        expand_tasks([str(folder / "nope*.json")])

    a = RunSpec(TASKS[0], "random", "xyz", 3, 60, 20)
    assert a.run_id == RunSpec(TASKS[0], "random", "xyz", 3, 60.0, 20.0).run_id  # deterministic
    assert a.run_id.startswith("simple-1__random__xyz__s3__")
    bpo = "Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o/7"
    (tmp_path / "t7.json").write_text(json.dumps({"header": {"ID": bpo}}))
    assert RunSpec(tmp_path / "t7.json", "sgd", "xyz_rotvec", 1, 60, 20).run_id.startswith("3g_3o-7__sgd__xyz_rotvec__s1__")
    others = {RunSpec(TASKS[0], "random", "xyz", 3, 30, 20).run_id, RunSpec(TASKS[0], "random", "xyz", 3, 60, 50).run_id,
              RunSpec(TASKS[0], "random", "xyz", 3, 60, 20, {"x": 1}).run_id, RunSpec(TASKS[1], "random", "xyz", 3, 60, 20).run_id}
    assert a.run_id not in others and len(others) == 4


# ---- a real grid ------------------------------------------------------------------------------------------
def test_tiny_grid_end_to_end(tiny_grid):
    from drake_bpo.model.solution import load_solution
    from drake_bpo.model.task import load_task
    from drake_bpo.pipeline.validate import validate

    specs, out, runs = tiny_grid
    assert list(runs["run_id"]) == [s.run_id for s in specs]
    assert (runs["status"] == "ok").all(), runs[["run_id", "status", "error"]].to_string()
    assert set(runs["task_set"]) == {"generated_simple"}
    assert len(load_runs(out)) == len(specs)
    index = pd.read_csv(out / "index.csv")
    assert sorted(index["run_id"]) == sorted(runs["run_id"])

    evals = load_evaluations(out)
    for rec in runs.to_dict("records"):
        run_dir = out / "runs" / rec["run_id"]
        trace = (run_dir / "trace.csv").read_text().splitlines()
        assert len(trace) - 1 == rec["n_evals"] >= 1
        assert (evals["run_id"] == rec["run_id"]).sum() == rec["n_evals"]
        assert rec["cpu_s"] > 0 and rec["wall_s"] > 0 and rec["hostname"]
        if rec["optimizer"] == "dummy":
            assert rec["n_evals"] == 1 and rec["stopped"] == "done"
        if rec["success"]:
            assert rec["valid"] is True, rec["invalid_reasons"]
            assert math.isfinite(rec["first_success_cpu_s"]) and rec["best_cost"] < 20.0
            solution = load_solution(run_dir / "solution.json")
            assert validate(load_task(rec["task_file"]), solution).valid
            assert solution.cost == pytest.approx(rec["best_cost"])
        else:
            assert rec["best_cost"] == 20.0 and math.isnan(rec["first_success_cpu_s"]) and rec["valid"] is None
            assert not (run_dir / "solution.json").exists()
    assert runs["success"].any()
    assert list(evals.columns[:6]) == ["run_id", "task_id", "task_set", "optimizer", "space", "seed"]


def test_kill_midway_and_resume(tmp_path):
    out = tmp_path / "out"
    cmd = [PY, "-m", "drake_bpo.cli", "bench", "--tasks", *map(str, TASKS), "--optimizers", "dummy", "random",
           "--spaces", "xyz", "--seeds", "1", "--budget", str(BUDGET), "--workers", "2", "--out", str(out),
           "--no-progress"]
    n_runs = 4
    log = open(tmp_path / "first.log", "w")
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    index = out / "index.csv"
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 180:
            if index.exists() and len(index.read_text().splitlines()) - 1 >= 1:
                break
            assert proc.poll() is None, (tmp_path / "first.log").read_text()
            time.sleep(0.05)
        else:
            pytest.fail("no run finished within 180 s")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its run processes
        proc.wait()
        log.close()
    finished = {p.parent.name: (p.stat().st_mtime_ns, json.loads(p.read_text())["started"])
                for p in (out / "runs").glob("*/result.json")}
    assert 1 <= len(finished) < n_runs, "the study should have been killed mid-way"

    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    after = {p.parent.name: (p.stat().st_mtime_ns, json.loads(p.read_text())["started"])
             for p in (out / "runs").glob("*/result.json")}
    assert len(after) == n_runs
    for rid, stamp in finished.items():
        assert after[rid] == stamp, f"finished run {rid} was rerun"
    runs = load_runs(out)
    assert len(runs) == n_runs and (runs["status"] == "ok").all()
    assert len(pd.read_csv(index)) == n_runs
    assert "generated_simple" in again.stdout and "status: ok 4" in again.stdout


def test_crashed_error_and_ok_runs(tmp_path, plugins):
    broken = tmp_path / "broken_task.json"
    broken.write_text('{"header": {"ID": "x", ')
    specs = [RunSpec(TASKS[0], "test_segfault", "xyz", 1, BUDGET, 20.0),
             RunSpec(broken, "dummy", "xyz", 1, BUDGET, 20.0),
             RunSpec(TASKS[1], "dummy", "xyz", 1, BUDGET, 20.0)]
    runs = run_grid(specs, tmp_path / "out", workers=2, progress=False).set_index("run_id")
    crashed, error, ok = (runs.loc[s.run_id] for s in specs)
    assert crashed["status"] == "crashed" and crashed["exitcode"] == -signal.SIGSEGV
    assert "SIGSEGV" in crashed["error"] and crashed["n_evals"] == 0 and not crashed["success"]
    assert error["status"] == "error" and "broken_task.json" in error["error"]
    assert pd.isna(error["task_id"]) and error["task_set"] == "other"
    assert ok["status"] == "ok" and ok["success"] and ok["valid"]
    assert len(load_runs(tmp_path / "out")) == 3  # every run, crashed ones too, has its result.json


def test_timeout(tmp_path, env_plugins):
    spec = RunSpec(TASKS[0], "test_sleep", "xyz", 1, BUDGET, 20.0)
    t0 = time.monotonic()
    runs = run_grid([spec], tmp_path / "out", workers=2, wall_limit=3.0, progress=False)
    rec = runs.iloc[0]
    assert rec["status"] == "timeout" and "3 s" in rec["error"]
    assert 3.0 <= rec["wall_s"] < 3.0 + 5.0 + 3.0 and time.monotonic() - t0 < 20


def test_bench_cli_exit_status_on_error(tmp_path, capsys):
    from drake_bpo.cli.bench import bench_cli

    broken = tmp_path / "broken.json"
    broken.write_text("not json")
    args = Namespace(tasks=[str(broken)], optimizers=["dummy"], spaces=["xyz"], seeds="1", budget=BUDGET,
                     failure_cost=None, params=None, workers=1, ray=None, wall_limit=None, html=False,
                     out=tmp_path / "out", no_progress=True)
    assert bench_cli(args) == 1
    text = capsys.readouterr().out
    assert "error 1" in text and "broken.json" in text
    assert load_runs(tmp_path / "out").iloc[0]["failure_cost"] == 50.0  # not a simple task


# ---- Ray --------------------------------------------------------------------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: the Ray settings of the test cluster, its driver (this process) and its workers; Ray turns 127.0.0.1
#: into the machine's network address unless clusters are "disabled", a switch the driver reads when it
#: imports ray
RAY_LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}

#: a head that has not printed this within RAY_START_TIMEOUT seconds did not start
RAY_STARTED = "Ray runtime started"
RAY_START_TIMEOUT = 120.0


def _ray_cli() -> Path:
    """The ``ray`` command of the installed Ray, next to the interpreter. Skips the test when Ray is not
    installed (``pip install -e '.[test]'`` installs it); fails when Ray is installed without its
    command, which a pip install of Ray always has."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        pytest.skip("Ray is not installed (pip install -e '.[ray]'): the Ray tests need it")
    exe = Path(PY).with_name("ray")
    if not exe.exists():
        pytest.fail(f"Ray is installed for {PY} but its command {exe} is missing: reinstall Ray")
    return exe


def _ray_version() -> str:
    from importlib.metadata import version

    return version("ray")


def _generate_ray_token(ray_exe: Path, home: Path) -> Path:
    """A fresh authentication token for the test cluster, made the way Ray documents it
    (``ray get-auth-token --generate``, which writes ``$HOME/.ray/auth_token``) with ``HOME`` set to
    ``home``: the token never touches the user's own ``~/.ray``. ``RAY_AUTH_MODE=token``, without which
    Ray 2.52 refuses to make a token (2.61 makes one anyway). Returns the token file.

    Fails the test (with Ray's output) when Ray cannot make one."""
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH")}
    done = subprocess.run([str(ray_exe), "get-auth-token", "--generate"], capture_output=True, text=True,
                          env={**env, "HOME": str(home), "RAY_AUTH_MODE": "token"}, timeout=120)
    token = home / ".ray" / "auth_token"
    if done.returncode != 0 or not token.is_file() or not token.read_text().strip():
        pytest.fail(f"`ray get-auth-token --generate` (Ray {_ray_version()}) made no token in {token}: "
                    f"exit {done.returncode}\n{done.stderr[-2000:]}")
    return token


def _ray_cluster_env(token: Path) -> dict[str, str | None]:
    """The environment of the test cluster's head, workers and driver [name -> value; None unsets]: the
    loopback switches, token authentication on (``RAY_AUTH_MODE=token``, whatever the user's shell says),
    the token read from the file ``token`` (``RAY_AUTH_TOKEN_PATH``), and no ``RAY_AUTH_TOKEN``, which
    Ray would read first."""
    return {**RAY_LOOPBACK_ENV, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token), "RAY_AUTH_TOKEN": None}


def _apply_env(changes: dict[str, str | None]) -> dict[str, str | None]:
    """Set (or, for None, unset) these variables in os.environ; returns their previous values."""
    saved = {k: os.environ.get(k) for k in changes}
    for k, v in changes.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    return saved


def _reread_ray_settings() -> None:
    """Make an already imported ray (imported by another test) see the environment just set: the
    loopback switch it read at import, and the token it may have cached."""
    if "ray" not in sys.modules:
        return
    from ray._private import ray_constants

    switch = os.environ.get(ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR)  # read as ray_constants does
    ray_constants.ENABLE_RAY_CLUSTER = (switch.lower() in ("true", "1") if switch is not None
                                        else not ray_constants.IS_WINDOWS_OR_OSX)
    try:
        from ray._raylet import AuthenticationTokenLoader
    except ImportError:  # a Ray without token authentication
        return
    AuthenticationTokenLoader.instance().reset_cache()


def _wait_for_head(proc: subprocess.Popen, log: Path) -> None:
    """Wait until the head started by ``proc`` says it runs; fail the test with the head's output when
    it exits first or has not started within RAY_START_TIMEOUT seconds."""
    t0 = time.monotonic()
    while RAY_STARTED not in log.read_text():
        if proc.poll() is not None or time.monotonic() - t0 > RAY_START_TIMEOUT:
            why = (f"exited with status {proc.returncode}" if proc.poll() is not None
                   else f"did not start within {RAY_START_TIMEOUT:g} s")
            pytest.fail(f"the local Ray {_ray_version()} head {why}; its output:\n"
                        + log.read_text()[-3000:], pytrace=False)
        time.sleep(0.2)


def _stop_head(proc: subprocess.Popen) -> None:
    """Stop the head by killing its own process group (``ray stop`` would stop every Ray instance on the
    machine): SIGTERM makes Ray drain for up to 30 s, so give it a moment, then SIGKILL the group."""
    for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 10.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the group's other processes, if the head went first
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def ray_token(tmp_path_factory) -> Path:
    """The test cluster's token file (in a temporary HOME, see :func:`_generate_ray_token`)."""
    return _generate_ray_token(_ray_cli(), tmp_path_factory.mktemp("ray_home"))


@pytest.fixture(scope="module")
def ray_head(ray_token):
    """A local Ray head started for these tests with the installed Ray: on the loopback address and a
    free port, with token authentication and its own token (:func:`ray_token`), the test plugins on its
    workers' path; this process, the driver, gets the same environment while the head runs. Stopped at
    the end of the module. Yields the address ``127.0.0.1:PORT``."""
    ray_exe = _ray_cli()
    port = _free_port()
    temp = Path(tempfile.mkdtemp(prefix="rt_ray_", dir="/tmp"))
    write_test_plugins(temp)
    saved = _apply_env(_ray_cluster_env(ray_token))
    _reread_ray_settings()
    path = os.pathsep.join(filter(None, [str(temp), os.environ.get("PYTHONPATH")]))
    log = open(temp / "start.log", "w")
    proc = subprocess.Popen([str(ray_exe), "start", "--head", "--block", "--num-cpus", "2", "--port", str(port),
                             "--node-ip-address", "127.0.0.1", "--include-dashboard=false", "--disable-usage-stats",
                             f"--temp-dir={temp}"], stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                            env={**os.environ, "PYTHONPATH": path})
    try:
        _wait_for_head(proc, temp / "start.log")
        yield f"127.0.0.1:{port}"
    finally:
        _stop_head(proc)
        log.close()
        shutil.rmtree(temp, ignore_errors=True)
        _apply_env(saved)
        _reread_ray_settings()


def test_ray_grid_gives_the_same_records(tmp_path, tiny_grid, ray_head):
    specs, _, local = tiny_grid
    runs = run_grid(specs, tmp_path / "out", ray_address=ray_head, progress=False)
    assert list(runs["run_id"]) == list(local["run_id"])
    assert (runs["status"] == "ok").all(), runs[["run_id", "status", "error"]].to_string()
    keys = ["run_id", "task_id", "task_set", "optimizer", "space", "seed", "budget_s", "failure_cost", "params"]
    assert runs[keys].equals(local[keys])
    dummy = runs["optimizer"] == "dummy"  # deterministic: the same cost and verdict as the local runs
    assert list(runs.loc[dummy, "best_cost"]) == list(local.loc[dummy, "best_cost"])
    assert list(runs.loc[dummy, "success"]) == list(local.loc[dummy, "success"])
    assert len(load_evaluations(tmp_path / "out")) == runs["n_evals"].sum()
    assert len(load_runs(tmp_path / "out")) == len(specs)
    # resuming on Ray reruns nothing
    again = run_grid(specs, tmp_path / "out", ray_address=ray_head, progress=False)
    assert list(again["started"]) == list(runs["started"])


def test_ray_crashed_timeout_and_error_runs(tmp_path, ray_head, monkeypatch):
    monkeypatch.delenv(PLUGINS_ENV, raising=False)  # the workers find the entry-point plugins themselves
    specs = [RunSpec(TASKS[0], "test_segfault", "xyz", 1, BUDGET, 20.0),
             RunSpec(TASKS[0], "test_sleep", "xyz", 1, BUDGET, 20.0),
             RunSpec(tmp_path / "missing.json", "dummy", "xyz", 1, BUDGET, 20.0)]
    # the wall limit covers a Ray worker's start (Drake's import): 8 s timed all three out when the 2 cores
    # were busy with other jobs; the sleeper sleeps 600 s, so 30 s still tells it apart
    runs = run_grid(specs, tmp_path / "out", ray_address=ray_head, wall_limit=30.0, progress=False)
    assert list(runs["status"]) == ["crashed", "timeout", "error"], runs[["run_id", "status", "error"]].to_string()
    assert "WorkerCrashedError" in runs["error"][0] and "missing.json" in runs["error"][2]
    assert len(load_runs(tmp_path / "out")) == 3


def _bench_on_ray(address: str, out: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``drake-bpo bench`` of one dummy run on the Ray cluster at ``address``, in a fresh process with
    the environment ``env``."""
    return subprocess.run([PY, "-m", "drake_bpo.cli", "bench", "--tasks", str(TASKS[0]), "--optimizers", "dummy",
                           "--spaces", "xyz", "--seeds", "1", "--budget", str(BUDGET), "--out", str(out),
                           "--ray", address, "--no-progress"], env=env, capture_output=True, text=True, timeout=600)


def test_bench_cli_on_a_ray_cluster_with_token_authentication(tmp_path, ray_head, ray_token):
    # a user who has the cluster's token: here in RAY_AUTH_TOKEN, with an empty home (no ~/.ray/auth_token)
    (tmp_path / "home").mkdir()
    bare = {k: v for k, v in os.environ.items() if k not in ("RAY_AUTH_TOKEN", "RAY_AUTH_TOKEN_PATH")}
    bare["HOME"] = str(tmp_path / "home")
    done = _bench_on_ray(ray_head, tmp_path / "out", {**bare, "RAY_AUTH_TOKEN": ray_token.read_text().strip()})
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert "status: ok 1" in done.stdout
    # a user without it: one line that says where the token goes, no traceback, exit status 1
    done = _bench_on_ray(ray_head, tmp_path / "out2", bare)
    assert done.returncode == 1, done.stdout[-2000:] + done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    errors = [line for line in done.stderr.splitlines() if line.startswith("drake-bpo bench: error:")]
    assert len(errors) == 1, done.stderr
    assert f"cannot connect to the Ray cluster at '{ray_head}'" in errors[0]
    for where in ("ray get-auth-token", "~/.ray/auth_token", "RAY_AUTH_TOKEN_PATH", "RAY_AUTH_TOKEN"):
        assert where in errors[0], errors[0]
    # a user with the wrong token: the same advice
    wrong = _bench_on_ray(ray_head, tmp_path / "out3", {**bare, "RAY_AUTH_TOKEN": "0" * 64})
    assert wrong.returncode == 1 and "Traceback" not in wrong.stderr, wrong.stderr[-2000:]
    assert f"drake-bpo bench: error: cannot connect to the Ray cluster at '{ray_head}'" in wrong.stderr
    assert "RAY_AUTH_TOKEN_PATH" in wrong.stderr
    assert not (tmp_path / "home" / ".ray").exists()  # nothing made a token in the user's home
