"""The CoBRA solution file (version ``"2022"``): which robot, where its base is, how it moves.

Units: time in s, joint positions in rad, velocities in rad/s, accelerations in rad/s². The base pose
``X_WB`` is the pose of the robot base frame B in the world frame W (a RigidTransform; written as a
list holding one 4x4 matrix, ``basePose``). ``goal2time`` maps a task goal ``ID`` to the time [s]
within the trajectory at which that goal is fulfilled.

:func:`load_solution` raises :class:`~drake_bpo.errors.SolutionError` naming the file and the field
(e.g. ``trajectory.q[5]``) for bad input; :func:`write_solution` checks the solution the same way before
writing, so a file it writes always loads.
"""

from __future__ import annotations

import datetime
import math
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.math import RigidTransform

from drake_bpo.errors import SolutionError, UnsupportedError
from drake_bpo.model.jsonio import (
    Source,
    expect_dict,
    expect_list,
    expect_matrix,
    expect_number,
    expect_str,
    expect_str_list,
    expect_vector,
    get,
    is_number,
    join,
    pose_from_json,
    pose_to_json,
    read_json_file,
    type_name,
    write_json_atomic,
)

__all__ = ["Solution", "load_solution", "write_solution", "solution_to_dict", "solution_from_dict",
           "SOLUTION_VERSION"]

#: the key of the run configuration that made the solution (``drake_bpo.run.run_config.RunConfig.to_json``):
#: what is needed to re-evaluate it (``drake-bpo evaluate TASK --base-of SOLUTION``)
CONFIG_KEY = "drakeBpoConfig"

#: The solution format version drake_bpo reads and writes (the same as the task format's).
SOLUTION_VERSION = "2022"
#: Slack [s] allowed between a goal2time entry and the trajectory's time span.
_TIME_SLACK = 1e-6


def processor_name() -> str:
    """The CPU model (``model name`` of /proc/cpuinfo), else ``platform.processor()``/machine."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _today() -> str:
    return datetime.date.today().isoformat()


@dataclass(eq=False)
class Solution:
    """A CoBRA solution.

    Attributes:
        task_id: ``header.ID`` of the solved task.
        X_WB: robot base pose in the world frame.
        module_set: module set name, e.g. ``'modrob-gen2'``.
        module_order: module IDs from base to end-effector, e.g. ``('105', '2', ..., 'GEP2010IL')``.
        module_connection: ``[i, connector_i, j, connector_j]`` entries (indices into module_order).
        base_connection: ``[i, connector_i, base_pose_index]`` entries.
        t: sample times [s], shape (N,), strictly increasing.
        q, dq, ddq: joint positions [rad], velocities [rad/s], accelerations [rad/s²], shape (N, n_dof).
        goal2time: goal ID -> time [s] at which the goal is fulfilled (within ``t``'s span).
        cost: the cost by ``cost_function`` (``'cyc'``: cycle time [s]).
        computation_time: time to find the solution [s]; -1 if unknown.
        robot: for a robot read from a URDF file (``drake-bpo ... --robot``), which one:
            ``{"urdf": file name, "sha256": its content's hash, "tcp": the TCP frame, "limits": the
            limits file's name or None, "limitsSha256": its hash or None}`` (JSON key ``robot``; absent
            for a modular robot). The validator refuses a solution for another robot.
        config: the run configuration that made it (``drake_bpo.run.run_config.RunConfig.to_json``; JSON key
            ``drakeBpoConfig``, absent when unknown): the robot, solver options and objective that
            ``drake-bpo evaluate --base-of`` and ``robustness`` re-evaluate it with.
    """

    task_id: str
    X_WB: RigidTransform
    module_set: str
    module_order: tuple[str, ...]
    module_connection: list
    base_connection: list
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    goal2time: dict[str, float]
    cost: float
    cost_function: str = "cyc"
    version: str = SOLUTION_VERSION
    author: list[str] = field(default_factory=lambda: ["drake_bpo"])
    email: list[str] = field(default_factory=list)
    affiliation: list[str] = field(default_factory=list)
    publication: str = ""
    date: str = field(default_factory=_today)
    computation_time: float = -1.0
    processor_name: str = field(default_factory=processor_name)
    notes: str = ""
    tags: list[str] = field(default_factory=list)
    robot: dict | None = None
    config: dict | None = None

    def __post_init__(self) -> None:
        self.module_order = tuple(str(m) for m in self.module_order)
        self.t = np.asarray(self.t, dtype=float)
        for name in ("q", "dq", "ddq"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim == 1 and self.t.ndim == 1 and a.size == self.t.size == 0:
                a = a.reshape(0, 0)
            setattr(self, name, a)
        self.goal2time = {str(k): float(v) for k, v in dict(self.goal2time).items()}
        self.cost = float(self.cost)

    @property
    def n_dof(self) -> int:
        """Number of joints (columns of q)."""
        return int(self.q.shape[1]) if self.q.ndim == 2 else 0

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0


# ------------------------------------------------------------------------------------------- checks


def _check_trajectory(t: np.ndarray, arrays: dict[str, np.ndarray], goal2time: dict[str, float],
                      src: Source) -> None:
    """Shapes, finiteness, increasing time, goal times in range (field names as in the file)."""
    if t.ndim != 1 or t.size == 0:
        src.fail("trajectory.t", f"expected a non-empty list of times, got shape {t.shape}")
    if not np.isfinite(t).all():
        src.fail(join("trajectory.t", int(np.flatnonzero(~np.isfinite(t))[0])), "number is not finite")
    steps = np.diff(t)
    if (steps <= 0).any():
        k = int(np.flatnonzero(steps <= 0)[0]) + 1
        src.fail(join("trajectory.t", k), f"times must be strictly increasing: t[{k - 1}] = {float(t[k - 1])!r}, "
                                          f"t[{k}] = {float(t[k])!r}")
    n_dof = None
    for name, a in arrays.items():
        path = f"trajectory.{name}"
        if a.ndim != 2:
            src.fail(path, f"expected a list of {t.size} rows of joint values, got shape {a.shape}")
        if a.shape[0] != t.size:
            src.fail(path, f"has {a.shape[0]} rows but trajectory.t has {t.size} times")
        if n_dof is None:
            n_dof = a.shape[1]
            if n_dof == 0:
                src.fail(path, "rows are empty (no joints)")
        elif a.shape[1] != n_dof:
            src.fail(path, f"rows have {a.shape[1]} values but trajectory.q rows have {n_dof}")
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            i, j = map(int, bad[0])
            src.fail(f"{path}[{i}][{j}]", "number is not finite (NaN or Infinity are not allowed)")
    for goal_id, time in goal2time.items():
        path = join("trajectory.goal2time", goal_id)
        if not math.isfinite(time):
            src.fail(path, "number is not finite")
        if not (t[0] - _TIME_SLACK <= time <= t[-1] + _TIME_SLACK):
            src.fail(path, f"time {float(time)!r} s lies outside the trajectory [{float(t[0])!r}, {float(t[-1])!r}] s")


def _check_connections(value: Any, path: str, width: int, src: Source) -> list:
    items = expect_list(value, path, src)
    for i, entry in enumerate(items):
        ep = join(path, i)
        expect_list(entry, ep, src, length=width)
        for j, v in enumerate(entry):
            if not (isinstance(v, str) or (isinstance(v, int) and not isinstance(v, bool))):
                src.fail(join(ep, j), f"expected a string or an integer, got {type_name(v)}")
    return [list(e) for e in items]


# ------------------------------------------------------------------------------------------- reading


def load_solution(path: str | Path) -> Solution:
    """Read a CoBRA solution file.

    Raises:
        SolutionError: missing file, malformed JSON, missing/mistyped fields, non-finite numbers,
            ragged or mis-sized trajectory arrays, times not strictly increasing, a base pose that is
            not a rigid transform; the message names the file and the field.
        UnsupportedError: more than one base pose.
    """
    return solution_from_dict(read_json_file(path, SolutionError), path)


def solution_from_dict(data: Any, path: str | Path = "<dict>") -> Solution:
    """Build a :class:`Solution` from parsed JSON (as :func:`load_solution` does after reading)."""
    src = Source(str(path), SolutionError)
    root = expect_dict(data, "", src)

    def string(key: str, default: Any = None) -> str:
        value = get(root, key, "", src) if default is None else get(root, key, "", src, default=default)
        return expect_str(value, key, src)

    def strings(key: str) -> list[str]:
        return expect_str_list(get(root, key, "", src), key, src)

    version = string("version")
    if version != SOLUTION_VERSION:
        src.fail("version", f"unsupported solution version {version!r} "
                            f"(drake_bpo reads version {SOLUTION_VERSION!r} only)")
    task_id = expect_str(get(root, "taskID", "", src), "taskID", src, nonempty=True)

    order = expect_list(get(root, "moduleOrder", "", src), "moduleOrder", src, min_length=1)
    for i, m in enumerate(order):
        if not (isinstance(m, str) or (isinstance(m, int) and not isinstance(m, bool))):
            src.fail(join("moduleOrder", i), f"expected a string or an integer, got {type_name(m)}")

    poses = expect_list(get(root, "basePose", "", src), "basePose", src, min_length=1)
    if all(isinstance(row, list) and row and all(is_number(v) for v in row) for row in poses):
        src.fail("basePose", "expected a list of poses (4x4 matrices), got a single matrix; wrap it in a list")
    if len(poses) > 1:
        raise UnsupportedError(f"{path}: basePose: {len(poses)} base poses; only one is supported")
    X_WB = pose_from_json(poses[0], src.file, "basePose[0]", SolutionError)

    traj = expect_dict(get(root, "trajectory", "", src), "trajectory", src)
    t = expect_vector(get(traj, "t", "trajectory", src), "trajectory.t", src)
    arrays = {name: expect_matrix(get(traj, name, "trajectory", src), f"trajectory.{name}", src)
              for name in ("q", "dq", "ddq")}
    g2t_raw = expect_dict(get(traj, "goal2time", "trajectory", src, default={}), "trajectory.goal2time", src)
    goal2time = {k: expect_number(v, join("trajectory.goal2time", k), src) for k, v in g2t_raw.items()}
    _check_trajectory(t, arrays, goal2time, src)

    publication = root.get("publication")
    notes = root.get("notes")
    tags = root.get("tags")
    return Solution(
        task_id=task_id,
        X_WB=X_WB,
        module_set=string("moduleSet"),
        module_order=tuple(str(m) for m in order),
        module_connection=_check_connections(get(root, "moduleConnection", "", src, default=[]),
                                             "moduleConnection", 4, src),
        base_connection=_check_connections(get(root, "baseConnection", "", src, default=[]),
                                           "baseConnection", 3, src),
        t=t, q=arrays["q"], dq=arrays["dq"], ddq=arrays["ddq"], goal2time=goal2time,
        cost=expect_number(get(root, "cost", "", src), "cost", src),
        cost_function=string("costFunction"),
        version=version,
        author=strings("author"),
        email=strings("email"),
        affiliation=strings("affiliation"),
        publication="" if publication is None else expect_str(publication, "publication", src),
        date=string("date"),
        computation_time=expect_number(get(root, "computationTime", "", src), "computationTime", src),
        processor_name=string("processorName"),
        notes="" if notes is None else expect_str(notes, "notes", src),
        tags=[] if tags is None else expect_str_list(tags, "tags", src),
        robot=_robot_field(root.get("robot"), src),
        config=None if root.get(CONFIG_KEY) is None else expect_dict(root[CONFIG_KEY], CONFIG_KEY, src),
    )


#: the fields of a solution's ``robot`` object and whether each must be a string (else: a string or null)
ROBOT_FIELDS = {"urdf": True, "sha256": True, "tcp": True, "limits": False, "limitsSha256": False}


def _robot_field(raw: Any, src: Source) -> dict | None:
    """The optional ``robot`` object of a solution (see :class:`Solution`)."""
    if raw is None:
        return None
    raw = expect_dict(raw, "robot", src)
    out = {}
    for key, required in ROBOT_FIELDS.items():
        v = raw.get(key)
        if v is None and not required:
            out[key] = None
            continue
        out[key] = expect_str(get(raw, key, "robot", src), f"robot.{key}", src)
    return out


# ------------------------------------------------------------------------------------------- writing


def _check_solution(sol: Solution, src: Source) -> None:
    """Check a Solution object before writing it (messages name the JSON field it would go to)."""
    for key, value in (("taskID", sol.task_id), ("moduleSet", sol.module_set),
                       ("costFunction", sol.cost_function), ("date", sol.date),
                       ("processorName", sol.processor_name), ("publication", sol.publication),
                       ("notes", sol.notes)):
        expect_str(value, key, src)
    if not sol.task_id:
        src.fail("taskID", "must not be empty")
    if sol.version != SOLUTION_VERSION:
        src.fail("version", f"unsupported solution version {sol.version!r} (only {SOLUTION_VERSION!r})")
    if not sol.module_order:
        src.fail("moduleOrder", "expected at least 1 module")
    for key, value in (("author", sol.author), ("email", sol.email), ("affiliation", sol.affiliation),
                       ("tags", sol.tags)):
        expect_str_list(list(value) if isinstance(value, tuple) else value, key, src)
    if not isinstance(sol.X_WB, RigidTransform):
        src.fail("basePose[0]", f"expected a RigidTransform, got {type(sol.X_WB).__name__}")
    pose_from_json(pose_to_json(sol.X_WB), src.file, "basePose[0]", SolutionError)
    for key, value in (("cost", sol.cost), ("computationTime", sol.computation_time)):
        if not is_number(value) or not math.isfinite(value):
            src.fail(key, f"expected a finite number, got {value!r}")
    _check_connections(sol.module_connection, "moduleConnection", 4, src)
    _check_connections(sol.base_connection, "baseConnection", 3, src)
    _check_trajectory(sol.t, {"q": sol.q, "dq": sol.dq, "ddq": sol.ddq}, sol.goal2time, src)


def solution_to_dict(sol: Solution) -> dict[str, Any]:
    """The solution as CoBRA JSON data, keys in the order of the published example."""
    return {
        "cost": float(sol.cost),
        "costFunction": sol.cost_function,
        "taskID": sol.task_id,
        "version": sol.version,
        "author": list(sol.author),
        "email": list(sol.email),
        "affiliation": list(sol.affiliation),
        "publication": sol.publication,
        "date": sol.date,
        "computationTime": float(sol.computation_time),
        "processorName": sol.processor_name,
        "notes": sol.notes,
        "tags": list(sol.tags),
        **({"robot": dict(sol.robot)} if sol.robot is not None else {}),
        **({CONFIG_KEY: sol.config} if sol.config is not None else {}),
        "moduleSet": sol.module_set,
        "moduleOrder": list(sol.module_order),
        "moduleConnection": [list(e) for e in sol.module_connection],
        "baseConnection": [list(e) for e in sol.base_connection],
        "basePose": [pose_to_json(sol.X_WB)],
        "trajectory": {
            "t": sol.t.tolist(),
            "q": sol.q.tolist(),
            "dq": sol.dq.tolist(),
            "ddq": sol.ddq.tolist(),
            "goal2time": {k: float(v) for k, v in sol.goal2time.items()},
        },
    }


def write_solution(solution: Solution, path: str | Path) -> None:
    """Check the solution and write it to ``path`` as CoBRA solution JSON (atomically).

    Raises:
        SolutionError: the solution is invalid (same checks as :func:`load_solution`); nothing is written.
    """
    src = Source(str(path), SolutionError)
    _check_solution(solution, src)
    write_json_atomic(path, solution_to_dict(solution))
