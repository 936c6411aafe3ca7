"""What a benchmark runs: one :class:`RunSpec` per run (task file × optimizer × space × seed, with the
budget, failure cost, hyperparameters, goal order, robot and solver settings), its deterministic run id,
the study's task sets and failure costs, task globs and seed ranges, and the optimizer plugins.

The run id contains a hash of the task file's content, the budget, the failure cost and the
hyperparameters (and whatever else changes a run's result), so changing any of these makes new runs
beside the old ones.

Plugins: a third-party optimizer is an installed package that declares an entry point in group
``drake_bpo.optimizers`` (``drake_bpo.optimizers.base.ENTRY_POINT_GROUP``); the registry loads them at its
first lookup in every process (the driver's, each run's, each Ray worker's), so no setting is needed.
Deprecated, for one release: the environment variable ``DRAKE_BPO_PLUGINS`` (a comma-separated list of
importable modules) names modules that every run imports before building its optimizer, so that they can
register themselves (``@drake_bpo.optimizers.base.register``); child processes and Ray workers inherit it.
"""

from __future__ import annotations

import glob as _glob
import hashlib
import importlib
import json
import os
import re
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable

from drake_bpo.errors import InputError

# drake_bpo.pipeline.solver and drake_bpo.model.urdf_robot (Drake) are imported where used: importing this module stays light


#: environment variable: comma-separated modules every run imports first (optimizer plugins; deprecated:
#: declare an entry point in group ``drake_bpo.optimizers`` instead)
PLUGINS_ENV = "DRAKE_BPO_PLUGINS"


#: the failure cost [s] of the study on simple tasks, and everywhere else
FAILURE_COST_SIMPLE = 20.0


FAILURE_COST_OTHER = 50.0


@lru_cache(maxsize=4096)
def _fingerprint_cached(path: str, mtime_ns: int, size: int) -> tuple[str, str | None]:
    data = Path(path).read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    try:
        task_id = json.loads(data)["header"]["ID"]
        task_id = task_id if isinstance(task_id, str) and task_id else None
    except Exception:  # noqa: BLE001 - an unreadable task still gets an id; its run reports the error
        task_id = None
    return digest, task_id


def task_fingerprint(path: str | Path) -> tuple[str, str | None]:
    """(sha256 of the file's bytes, ``header.ID`` or None when the file cannot be read as a task);
    a missing file gives ``("missing", None)``. Cached per (path, mtime, size)."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError:
        return "missing", None
    try:
        return _fingerprint_cached(str(p.resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        return "unreadable", None


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", text).strip("-") or "task"


@dataclass(frozen=True)
class RunSpec:
    """One benchmark run: one optimizer on one task file in one space with one seed.

    Attributes:
        task_file: the CoBRA task JSON.
        optimizer: a registered optimizer name (``dummy``, ``random``, ``ga``, ``bo``, ``sgd``, plugins).
        space: ``xyz`` or ``xyz_rotvec``.
        seed: the run's seed (optimizer and solver).
        budget_s: CPU-time budget of the run [s] (``time.process_time``).
        failure_cost: cost of a failed base pose [s].
        params: the optimizer's hyperparameters (default: its own defaults).
        goal_order: ``task`` (the solver chooses the order where the task leaves it free) or ``file``
            (always the task file's order, the study's protocol); see ``SolverOptions.goal_order``.
        robot: a URDF robot, as the arguments of :func:`drake_bpo.model.urdf_robot.load_robot`
            (``{"path": FILE, "tcp": ..., "limits": ..., "package_paths": [...]}``); empty: the
            study's modular robot.
        solver: further ``SolverOptions`` (a params file's ``solver:`` mapping, checked by
            ``drake_bpo.run.config.load_solver_settings``); empty: the defaults.
    """

    task_file: Path
    optimizer: str
    space: str
    seed: int
    budget_s: float
    failure_cost: float
    params: dict = field(default_factory=dict)
    goal_order: str = "task"
    robot: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)
    #: the polish stage's settings (``PolishSettings`` fields: share, sigma); {}: no polish
    polish: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "task_file", Path(self.task_file))
        object.__setattr__(self, "robot", dict(self.robot or {}))
        object.__setattr__(self, "solver", dict(self.solver or {}))
        object.__setattr__(self, "polish", dict(self.polish or {}))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "budget_s", float(self.budget_s))
        object.__setattr__(self, "failure_cost", float(self.failure_cost))
        object.__setattr__(self, "params", dict(self.params or {}))
        if not self.budget_s > 0:
            raise ValueError(f"RunSpec: budget_s must be positive, but got {self.budget_s=}")
        if not self.failure_cost > 0:
            raise ValueError(f"RunSpec: failure_cost must be positive, but got {self.failure_cost=}")
        from drake_bpo.pipeline.solver import GOAL_ORDERS

        if self.goal_order not in GOAL_ORDERS:
            raise ValueError(f"RunSpec: goal_order must be one of {GOAL_ORDERS}, but got {self.goal_order!r}")

    __hash__ = None  # params is a dict

    @property
    def params_json(self) -> str:
        """The hyperparameters as canonical JSON (sorted keys)."""
        return json.dumps(self.params, sort_keys=True, default=str)

    @property
    def robot_json(self) -> str:
        """The robot's arguments as canonical JSON (sorted keys)."""
        return json.dumps(self.robot, sort_keys=True, default=str)

    def load_robot(self):
        """The run's robot: a :class:`drake_bpo.model.urdf_robot.UrdfRobot`, or None for the modular robot."""
        return self.config().load_robot()

    def config(self):
        """The run's :class:`~drake_bpo.run.run_config.RunConfig`, what the run is made of and its record
        carries (this spec is the grid's key of it: its id, its place in the results folder)."""
        from drake_bpo.run.config import solver_options
        from drake_bpo.run.run_config import PolishSettings, RobotConfig, RunConfig, file_sha256

        robot = RobotConfig.of_urdf(self.robot.get("path"), self.robot.get("tcp"), self.robot.get("limits"),
                                    self.robot.get("package_paths") or ()) if self.robot else RobotConfig()
        return RunConfig(task=str(self.task_file.resolve()), task_sha256=file_sha256(self.task_file),
                         optimizer=self.optimizer, params=dict(self.params), space=self.space,
                         budget_s=self.budget_s, seed=self.seed, robot=robot,
                         solver=solver_options(self.solver, failure_cost=self.failure_cost,
                                               goal_order=self.goal_order),
                         polish=PolishSettings(**self.polish))

    @property
    def task_id(self) -> str | None:
        """``header.ID`` of the task file, or None when the file cannot be read."""
        return task_fingerprint(self.task_file)[1]

    @property
    def run_id(self) -> str:
        """``<task>__<optimizer>__<space>__s<seed>__<hash>``: readable and deterministic. ``<task>`` is the
        last two parts of the task ID (without ``variable_base*`` and ``with_torque``; the file stem when
        the file cannot be read); the 8-hex ``<hash>``
        covers the task file's content, the budget, the failure cost, the hyperparameters, the goal
        order and, only where they are given (so that the ids of the other runs stay as they were), a URDF
        robot's arguments and file content, the solver settings and the polish stage."""
        digest, task_id = task_fingerprint(self.task_file)
        if task_id:  # the last two telling parts: 3g_3o-0, Case2b-Schunk_DMU_125P_0, edge_case-oven_hard_0
            parts = [p for p in task_id.split("/") if p and not p.startswith("variable_base") and p != "with_torque"]
            name = "-".join(parts[-2:]) or task_id
        else:
            name = self.task_file.stem
        fields = [digest, repr(self.budget_s), repr(self.failure_cost), self.params_json, self.goal_order]
        if self.robot:
            fields.append(self.robot_json)
            fields.append(_file_digest(self.robot.get("path")))
        if self.solver:
            fields.append(json.dumps(self.solver, sort_keys=True, default=str))
        if self.polish.get("share"):
            fields.append(json.dumps({"polish": self.polish}, sort_keys=True))
        key = json.dumps(fields)
        h = hashlib.sha1(key.encode()).hexdigest()[:8]
        return f"{_slug(name)}__{_slug(self.optimizer)}__{_slug(self.space)}__s{self.seed}__{h}"


def _file_digest(path) -> str:
    """sha256 of a file's content ('' when it cannot be read)."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except (OSError, TypeError):
        return ""


def task_set(task: Any) -> str:
    """The benchmark set of a task (a :class:`~drake_bpo.model.task.Task`, a task ID or a task file path):
    ``simple`` (``.../variable_base.../3g_3o/...``), ``hard`` (``5g_5o``), ``real`` (``Liu2020``),
    ``edge_medium`` / ``edge_hard`` (``base_opt/edge_case/*_medium_*`` / ``*_hard_*``),
    ``generated_<kind>`` (``drake_bpo/generated/<kind>/...``), else ``other``."""
    tid = str(getattr(task, "id", task)).replace("\\", "/")
    if tid.endswith(".json"):
        tid = tid[:-5]
    parts = tid.split("/")
    m = re.search(r"(?:^|/)drake_bpo/generated/([^/]+)/", tid)
    if m:
        return f"generated_{m.group(1)}"
    if "Liu2020" in parts:
        return "real"
    if "base_opt/edge_case/" in tid:
        name = parts[-1]
        if "_medium_" in f"{name}_":
            return "edge_medium"
        if "_hard_" in f"{name}_":
            return "edge_hard"
        return "other"
    if any(p.startswith("variable_base") for p in parts):
        if "3g_3o" in parts:
            return "simple"
        if "5g_5o" in parts:
            return "hard"
    return "other"


def default_failure_cost(set_name: str) -> float:
    """The study's failure cost [s] for a task set: 20 on simple (and generated_simple), 50 elsewhere."""
    return FAILURE_COST_SIMPLE if set_name in ("simple", "generated_simple") else FAILURE_COST_OTHER


def task_set_of_file(path: str | Path) -> str:
    """:func:`task_set` of a task file, from its ``header.ID`` (its path when it cannot be read)."""
    task_id = task_fingerprint(path)[1]
    return task_set(task_id if task_id else Path(path).as_posix())


def _natural_key(p: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(p))]


def expand_tasks(paths_or_globs: Iterable[str | Path]) -> list[Path]:
    """Task files from files, folders (every ``*.json`` below) and globs (``**`` allowed); unique and
    sorted (numbers in natural order: ``2.json`` before ``10.json``).

    Raises:
        InputError: an item that matches no file (naming it), or no item at all.
    """
    out: dict[str, Path] = {}
    items = list(paths_or_globs)
    if not items:
        raise InputError("--tasks", "", "no task files given")
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = [q for q in p.rglob("*.json") if q.is_file()]
        elif p.is_file():
            found = [p]
        elif _glob.has_magic(str(item)):
            found = []
            for g in _glob.glob(str(item), recursive=True):
                q = Path(g)
                found += [r for r in q.rglob("*.json") if r.is_file()] if q.is_dir() else [q] if q.is_file() else []
        else:
            found = []
        if not found:
            raise InputError(item, "", "no task file matches (expected a file, a folder with *.json files, or a glob)")
        for q in found:
            out.setdefault(str(q.resolve()), q)
    return sorted(out.values(), key=_natural_key)


#: at most this many seeds in one ``--seeds`` (the grid runs each on every task, optimizer and space)
MAX_SEEDS = 1000


def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"1-5"``, ``"1,3,7"`` or a mix (``"1-3,7"``); unique, in the given order; at most
    :data:`MAX_SEEDS` of them (checked before any list is built, so a huge range is refused at once).

    Raises:
        InputError: anything else.
    """
    seeds: dict[int, None] = {}
    for part in str(text).split(","):
        part = part.strip()
        if part.startswith("-") and re.fullmatch(r"-\d+", part):
            raise InputError("--seeds", "", f"seeds are non-negative integers, but got {part!r} in {text!r}")
        m = re.fullmatch(r"(\d+)(?:\s*-\s*(\d+))?", part)
        if not m:
            raise InputError("--seeds", "", f"expected non-negative seeds such as 1-5 or 1,3,7, but got {text!r}")
        a, b = int(m.group(1)), int(m.group(2)) if m.group(2) is not None else int(m.group(1))
        if b < a:
            raise InputError("--seeds", "", f"empty seed range {part!r} in {text!r}")
        if b - a >= MAX_SEEDS:
            raise InputError("--seeds", "", f"at most {MAX_SEEDS} seeds, but {part!r} gives {b - a + 1}")
        seeds.update(dict.fromkeys(range(a, b + 1)))
        if len(seeds) > MAX_SEEDS:
            raise InputError("--seeds", "", f"at most {MAX_SEEDS} seeds, but {text!r} gives more")
    return list(seeds)


def load_plugins(modules: str | None = None) -> list[str]:
    """Import the plugin modules named in ``modules`` (default: ``$DRAKE_BPO_PLUGINS``), a comma-separated
    list, so that their optimizers register themselves. Returns the module names imported.

    Deprecated (a FutureWarning, which a command-line user sees, when it imports any): entry-point plugins (group
    ``drake_bpo.optimizers``) are found by the registry itself; this remains for one release."""
    text = os.environ.get(PLUGINS_ENV, "") if modules is None else modules
    names = [m.strip() for m in text.split(",") if m.strip()]
    if names:
        warnings.warn(f"{PLUGINS_ENV} (and load_plugins) is deprecated and goes in the next release: declare each "
                      f"optimizer plugin as an entry point in group 'drake_bpo.optimizers' of its package "
                      f"(modules named: {', '.join(names)})", FutureWarning, stacklevel=2)
    for name in names:
        importlib.import_module(name)
    return names
