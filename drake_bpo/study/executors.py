"""Where runs execute: :func:`run_grid` runs many specs, each in a fresh process, on a local process
pool or on an existing Ray cluster, one owner per results folder (:class:`ResultsLock`), and adds what a
run cannot say about itself: ``status='crashed'`` (the process died without writing its result:
segfault, ``os._exit``, OOM kill) and ``status='timeout'`` (it outlived the hard wall-clock limit and was
killed).

Resume: a spec whose ``result.json`` exists is not run again, so killing a study at any point and running
the same command again neither loses nor reruns finished runs; the half-written folders of unfinished
runs are simply redone.
"""

from __future__ import annotations

import ctypes
import ipaddress
import json
import multiprocessing as mp
import os
import signal
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Iterable

from drake_bpo.errors import DrakeBpoError
from drake_bpo.files import FolderLock
from drake_bpo.study.grid import PLUGINS_ENV, RunSpec
from drake_bpo.study.records import (STATUSES, failed_record, from_json, json_safe, load_records, now_iso,
                                     read_result, run_dir, run_one, runs_frame, write_index, write_record)

# tqdm and Ray (optional) are imported where they are used; nothing here loads numpy, which a run's process
# must load only after THREAD_ENV is set


#: set in every run's process before numpy loads: one BLAS/OpenMP thread per run
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


#: grace period [s] between SIGTERM and SIGKILL for a run past its wall-clock limit
KILL_GRACE_S = 5.0


def _redirect_output(run_dir: Path) -> None:
    """Send this process's stdout and stderr (file descriptors 1 and 2, so Drake's too) to log.txt."""
    run_dir.mkdir(parents=True, exist_ok=True)
    sys.stdout.flush()
    sys.stderr.flush()
    fd = os.open(run_dir / "log.txt", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    os.dup2(fd, 1)
    os.dup2(fd, 2)
    os.close(fd)


def _die_with_parent(parent_pid: int) -> None:
    """Ask Linux to send this process SIGTERM when its parent dies (``prctl(PR_SET_PDEATHSIG)``), so a run
    never outlives a killed driver and keeps writing into its results folder; exit at once if the parent
    is gone already. Elsewhere (no prctl) the driver's own cleanup is all there is."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        PR_SET_PDEATHSIG = 1
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent_pid:
        os._exit(1)


def _child_main(spec: RunSpec, out_dir: str, parent_pid: int | None = None) -> None:
    """Entry point of a local run process (spawned): SIGINT is left to the parent, the process dies with
    its parent, output goes to log.txt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # the driver's terminate() ends a run at once
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    _redirect_output(run_dir(Path(out_dir), spec.run_id))
    run_one(spec, out_dir)


def _ray_main(spec: RunSpec, out_dir: str) -> dict:
    """Entry point of a Ray task: one run in a fresh worker process; returns its record."""
    for k, v in THREAD_ENV.items():
        os.environ.setdefault(k, v)
    _redirect_output(run_dir(Path(out_dir), spec.run_id))
    rec = run_one(spec, out_dir)
    sys.stdout.flush()
    sys.stderr.flush()
    return json_safe(rec)


class _ChildEnv:
    """Sets :data:`THREAD_ENV` in ``os.environ`` while children are spawned (they inherit it before numpy
    loads), then restores the parent's values."""

    def __enter__(self) -> None:
        self._old = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)

    def __exit__(self, *exc) -> None:
        for k, v in self._old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def default_wall_limit(budget_s: float) -> float:
    """The default hard wall-clock limit of a run [s]: 3 × its CPU budget + 120 s."""
    return 3.0 * budget_s + 120.0


class _Progress:
    """A tqdm bar with ETA on stderr when it is a terminal; otherwise one line per finished run."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.enabled = enabled
        self.total, self.done = total, done
        self.counts: dict[str, int] = {}
        self.bar = None
        if enabled and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, unit="run", desc="bench", file=sys.stderr,
                            dynamic_ncols=True, smoothing=0.05)

    def update(self, rec: dict) -> None:
        self.done += 1
        self.counts[rec["status"]] = self.counts.get(rec["status"], 0) + 1
        if self.bar is not None:
            self.bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in sorted(self.counts.items())), refresh=False)
            self.bar.update(1)
        elif self.enabled:
            extra = f"best {rec['best_cost']:.2f} s" if rec.get("success") else "no success"
            if rec["status"] != "ok":
                extra = (rec.get("error") or "").splitlines()[0][:120] if rec.get("error") else ""
            print(f"[{self.done}/{self.total}] {rec['run_id']}: {rec['status']}, {extra}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_grid(specs: Iterable[RunSpec], out_dir: str | Path, *, workers: int | None = None,
             ray_address: str | None = None, wall_limit: float | None = None, progress: bool = True,
             redo: Iterable[str] = ()) -> Any:
    """Run every spec, each in its own process, and return the runs table (a pandas DataFrame, one row
    per spec, in spec order; duplicate specs run once).

    Args:
        specs: the runs.
        out_dir: the results folder (see the module doc); running the same grid again resumes it.
        workers: runs at the same time (default: the CPU count; on Ray, the cluster's CPU count).
        ray_address: run on the existing Ray cluster at this address (``ray.init(address=...)``) instead
            of local processes; one remote task per run, each in a fresh worker process
            (``max_calls=1``, ``max_retries=0``). Workers write their run folders into ``out_dir``
            themselves, so ``out_dir`` must be on a filesystem shared by the driver and every node; the
            driver writes the records it receives (and crashed/timeout records) and the index. A
            cluster with token authentication (Ray >= 2.52) needs its token here, where Ray looks for
            it: ``RAY_AUTH_TOKEN``, else the file ``RAY_AUTH_TOKEN_PATH`` names, else ``~/.ray/auth_token``.
        wall_limit: hard wall-clock limit per run [s] (default :func:`default_wall_limit` of its budget);
            a run past it is killed and recorded as ``timeout``. On Ray it counts from submission; the
            driver keeps at most ``workers`` runs in flight so that a run starts when it is submitted.
        progress: show a progress bar (tqdm, on stderr when it is a terminal; else one line per run).
        redo: statuses of finished runs to run again (e.g. ``("crashed", "timeout")``); default none.
    """
    out_dir = Path(out_dir)
    (out_dir / "runs").mkdir(parents=True, exist_ok=True)
    unique: dict[str, RunSpec] = {}
    for s in specs:
        unique.setdefault(s.run_id, s)
    redo = set(redo)
    bad = redo - set(STATUSES)
    if bad:
        raise ValueError(f"run_grid: redo takes statuses from {STATUSES}, but got {sorted(bad)}")
    if workers is not None and workers < 1:
        raise ValueError(f"run_grid: workers must be at least 1, but got {workers=}")
    if wall_limit is not None and not wall_limit > 0:
        raise ValueError(f"run_grid: wall_limit must be positive, but got {wall_limit=}")

    with ResultsLock(out_dir):
        return _run_grid_locked(unique, out_dir, workers, ray_address, wall_limit, progress, redo)


class ResultsLock(FolderLock):
    """One owner per results folder at a time (:class:`drake_bpo.files.FolderLock`: ``OUT/.lock``, held
    with ``flock`` while a grid runs; released by the kernel when its owner dies however it dies)."""

    def __init__(self, out_dir: Path):
        super().__init__(out_dir, "results folder", "wait for that study to end (or stop it), or choose another --out")


def _run_grid_locked(unique: dict[str, RunSpec], out_dir: Path, workers, ray_address, wall_limit, progress,
                     redo: set) -> Any:
    records: dict[str, dict] = {r["run_id"]: r for r in load_records(out_dir)}
    todo: deque[RunSpec] = deque()
    for rid, s in unique.items():
        rec = records.get(rid)
        if rec is None or rec.get("status") in redo:
            records.pop(rid, None)
            (run_dir(out_dir, rid) / "result.json").unlink(missing_ok=True)
            todo.append(s)
    bar = _Progress(len(unique), len(unique) - len(todo), progress)

    def finish(rec: dict) -> None:
        records[rec["run_id"]] = rec
        write_index(out_dir, records)
        bar.update(rec)

    try:
        if todo:
            limit = (lambda s: wall_limit) if wall_limit is not None else (lambda s: default_wall_limit(s.budget_s))
            if ray_address:
                _run_ray(todo, out_dir, workers, ray_address, limit, finish)
            else:
                _run_local(todo, out_dir, workers or os.cpu_count() or 1, limit, finish)
        write_index(out_dir, records)
    finally:
        bar.close()
    return runs_frame([records[rid] for rid in unique])


@dataclass
class _Running:
    spec: RunSpec
    proc: Any
    started: str
    t0: float
    deadline: float
    killed_at: float | None = None


def _quiet_resource_tracker() -> None:
    """Start multiprocessing's resource tracker, which the spawned runs share, without its "leaked
    semaphore" warning: a run stopped mid-way (SIGTERM or Ctrl-C to the bench) leaves the semaphores its
    libraries made (joblib's) to the tracker, which removes them; that is the cleanup working, not a
    fault to report. (The tracker takes its warning filters from ``sys.warnoptions`` when it starts.)"""
    from multiprocessing import resource_tracker

    quiet = "ignore:resource_tracker:UserWarning"
    sys.warnoptions.append(quiet)
    try:
        resource_tracker.ensure_running()
    finally:
        sys.warnoptions.remove(quiet)


def _run_local(todo: deque, out_dir: Path, workers: int, limit, finish) -> None:
    ctx = mp.get_context("spawn")
    _quiet_resource_tracker()
    running: dict[str, _Running] = {}
    try:
        while todo or running:
            while todo and len(running) < workers:
                spec = todo.popleft()
                proc = ctx.Process(target=_child_main, args=(spec, str(out_dir), os.getpid()),
                                   name=f"drake_bpo run {spec.run_id}")
                with _ChildEnv():
                    proc.start()
                now = time.monotonic()
                running[spec.run_id] = _Running(spec, proc, now_iso(), now, now + limit(spec))
            wait([r.proc.sentinel for r in running.values()], timeout=0.5)
            now = time.monotonic()
            for rid, r in list(running.items()):
                if r.proc.exitcode is not None:
                    r.proc.join()
                    del running[rid]
                    finish(_collect_local(r, out_dir, now))
                elif r.killed_at is None and now > r.deadline:
                    r.proc.terminate()
                    r.killed_at = now
                elif r.killed_at is not None and now - r.killed_at > KILL_GRACE_S:
                    r.proc.kill()
    finally:  # interrupted (Ctrl-C) or failed: leave no run behind; unfinished runs are redone next time
        for r in running.values():
            if r.proc.is_alive():
                r.proc.terminate()
        for r in running.values():
            r.proc.join(KILL_GRACE_S)
            if r.proc.is_alive():
                r.proc.kill()
                r.proc.join()


def _collect_local(r: _Running, out_dir: Path, now: float) -> dict:
    rec = read_result(out_dir, r.spec.run_id)
    if rec is not None:
        return rec
    code = r.proc.exitcode
    if r.killed_at is not None:
        limit = r.deadline - r.t0
        rec = failed_record(r.spec, out_dir, "timeout", f"killed after the wall-clock limit of {limit:g} s",
                             exitcode=code, started=r.started, wall_s=now - r.t0)
    else:
        how = (f"killed by signal {signal.Signals(-code).name}" if code < 0 and -code in signal.valid_signals()
               else f"exit code {code}")
        rec = failed_record(r.spec, out_dir, "crashed", f"the run's process died without a result ({how})",
                             exitcode=code, started=r.started, wall_s=now - r.t0)
    write_record(run_dir(out_dir, r.spec.run_id) / "result.json", rec)
    return rec


def _run_ray(todo: deque, out_dir: Path, workers: int | None, address: str, limit, finish) -> None:
    """:func:`run_grid` on the Ray cluster at ``address``: one remote task per spec of ``todo``, at most
    ``workers`` (default: the cluster's CPUs) in flight, each cancelled ``limit(spec)`` seconds after
    its submission; ``finish`` gets every record."""
    problem = ray_head_problem(address)
    if problem:
        raise DrakeBpoError(problem)
    try:
        import ray
        from ray import exceptions as rex
    except ImportError as e:
        raise RuntimeError("run_grid: ray_address given but Ray is not installed (pip install ray)") from e

    env = dict(THREAD_ENV)
    # entry-point plugins need nothing here: each worker's registry loads those installed on its node
    if os.environ.get(PLUGINS_ENV):  # deprecated
        env[PLUGINS_ENV] = os.environ[PLUGINS_ENV]
    owner = not ray.is_initialized()
    if owner:
        _connect_ray(ray, rex, address)
    try:
        remote = ray.remote(max_retries=0, max_calls=1, num_cpus=1, runtime_env={"env_vars": env})(_ray_main)
        capacity = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        running: dict[Any, _Running] = {}
        try:
            while todo or running:
                while todo and len(running) < capacity:
                    spec = todo.popleft()
                    ref = remote.remote(spec, str(out_dir))
                    now = time.monotonic()
                    running[ref] = _Running(spec, None, now_iso(), now, now + limit(spec))
                ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
                now = time.monotonic()
                for ref in ready:
                    r = running.pop(ref)
                    finish(_collect_ray(ray, rex, ref, r, out_dir, now))
                for ref, r in running.items():
                    if r.killed_at is None and now > r.deadline:
                        ray.cancel(ref, force=True)
                        r.killed_at = now
        finally:
            for ref in running:
                ray.cancel(ref, force=True)
    finally:
        if owner:
            ray.shutdown()


#: what to do when a Ray cluster refuses this driver's authentication token (or the lack of one)
RAY_TOKEN_HELP = ("put the cluster's token (`ray get-auth-token` on its head node) in ~/.ray/auth_token, or in a "
                  "file that RAY_AUTH_TOKEN_PATH names, or in RAY_AUTH_TOKEN itself; for a cluster started with "
                  "RAY_AUTH_MODE=disabled, set RAY_AUTH_MODE=disabled here too")


#: how long [s] :func:`ray_head_problem` waits for a loopback head to accept a connection
RAY_PROBE_S = 1.0


def ray_head_problem(address: str) -> str:
    """'' unless ``address`` (``host:port``, or ``ray://host:port``) is on this machine's loopback
    (``localhost``, ``127.x.x.x``, ``::1``) and nothing listens on that TCP port: then "no Ray head at
    ADDRESS", found at once by a TCP connect to the loopback address (within :data:`RAY_PROBE_S`), rather
    than after Ray's own connection retries. No other network address is ever probed: a remote head is
    left to Ray."""
    host, sep, port_text = address.split("://", 1)[-1].rpartition(":")
    ip = "127.0.0.1" if host.strip("[]").lower() == "localhost" else host.strip("[]")
    try:
        if not sep or not ipaddress.ip_address(ip).is_loopback:
            return ""  # "auto", or another host: left to Ray
    except ValueError:
        return ""  # a host name: not probed
    port = int(port_text) if port_text.isdigit() else -1
    if not 0 < port < 65536:
        return f"no Ray head at {address}: {port_text!r} is not a TCP port (1 to 65535)"
    try:
        with socket.create_connection((ip, port), timeout=RAY_PROBE_S):
            return ""
    except ConnectionRefusedError:
        return f"no Ray head at {address}: nothing listens on port {port} (start one with `ray start --head --port {port}`)"
    except OSError:
        return ""  # a slow or filtered port: Ray says what it finds


def _connect_ray(ray, rex, address: str) -> None:
    """``ray.init`` to the existing cluster at ``address`` (``host:port`` of its head's GCS).

    Raises:
        DrakeBpoError: the connection failed, in one line; when the cluster uses token authentication
            and this driver has no token or the wrong one, the line says where the token goes
            (:data:`RAY_TOKEN_HELP`).
    """
    auth_error = getattr(rex, "AuthenticationError", None)  # Ray >= 2.52: clusters with token authentication
    try:
        ray.init(address=address, log_to_driver=False, configure_logging=False)
    except Exception as e:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, ValueError...
        if auth_error is not None and isinstance(e, auth_error):
            raise DrakeBpoError(f"cannot connect to the Ray cluster at {address!r}: {_ray_auth_reason(e)}; "
                                f"{RAY_TOKEN_HELP}") from None
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise DrakeBpoError(f"cannot connect to the Ray cluster at {address!r}: {first}") from None


def _ray_auth_reason(err: Exception) -> str:
    """Ray's own reason for an ``AuthenticationError``, without the advice Ray appends to it (which names
    only the token file and the documentation) and without a final full stop."""
    text = " ".join(str(getattr(err, "message", None) or err).split())
    return text.split(" To connect to a cluster with token authentication")[0].rstrip(".") or type(err).__name__


def _collect_ray(ray, rex, ref, r: _Running, out_dir: Path, now: float) -> dict:
    path = run_dir(out_dir, r.spec.run_id) / "result.json"
    try:
        rec = from_json(ray.get(ref))
        if not path.exists():  # not a shared filesystem: keep the record at the driver at least
            write_record(path, rec)
        return rec
    except Exception as e:  # noqa: BLE001 - sorted into timeout / crashed / error below
        err = e
    if r.killed_at is not None:
        status = "timeout"
        msg = f"cancelled after the wall-clock limit of {r.deadline - r.t0:g} s"
    elif isinstance(err, rex.RayTaskError) and not isinstance(err, (rex.WorkerCrashedError,)):
        status, msg = "error", f"{type(err).__name__}: {str(err).strip().splitlines()[-1] if str(err).strip() else ''}"
    else:  # WorkerCrashedError, OutOfMemoryError, NodeDiedError, LocalRayletDiedError, ObjectLostError...
        status = "crashed"
        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
        msg = f"the run's Ray worker died without a result ({type(err).__name__}: {first})"
    rec = failed_record(r.spec, out_dir, status, msg, started=r.started, wall_s=now - r.t0, local=False)
    write_record(path, rec)
    return rec
