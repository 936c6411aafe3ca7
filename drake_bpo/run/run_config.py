"""One run, one configuration: :class:`RunConfig`, what a run of drake_bpo did, and the one thing that
builds its solver (:func:`build_solver`).

A run configuration names the task (file and content hash), the robot (the study's modular robot, or a
URDF file with its TCP, limits, package paths and content hashes), the optimizer and its
hyperparameters, the space, the budget (CPU seconds, and optionally a number of evaluations), the seed,
the objective (plain or robust, with its settings), the top-k and robustness settings of ``solve``, and
the whole :class:`~drake_bpo.pipeline.solver.SolverOptions` (failure cost and goal order included). It is built
once per command from the flags and ``--params`` (:func:`from_args`), or read from a file
(:func:`load_run_config`: a ``run.json``, a solution file, a benchmark record or the configuration
itself), checked once, in the style of Drake's ``yaml_load_typed`` (every field against its type hint,
unknown fields refused; the error names the file and the field, ``FILE: config.solver.timeout: ...``).
It is written whole into ``run.json``, into every solution file (``drakeBpoConfig``) and into each
benchmark record, with the versions of what ran it (:func:`versions`), so any result can be
re-evaluated or rerun from its own files: ``drake-bpo solve --config DIR/run.json``, ``drake-bpo
evaluate TASK --base-of SOLUTION``.

Importing this module stays light (no Drake, no numpy): the solver, the optimizers and the robot
loaders are imported where used.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import subprocess
import typing
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from drake_bpo.run.config import FLAG_FIELDS, SOLVER_KEY, _mapping, load_dataclass, load_params, load_solver_settings
from drake_bpo.errors import InputError
from drake_bpo.optimizers.polish_settings import SIGMA, SOLVE_SHARE, PolishSettings  # noqa: F401  (re-exported)

if typing.TYPE_CHECKING:  # imported where used (numpy, Drake): importing this module stays light
    from drake_bpo.run.placements import RobustnessSettings, RobustSettings, TopSettings
    from drake_bpo.pipeline.solver import SolverOptions, TaskSolver

#: the key under which run.json, solution files and benchmark records hold the configuration
CONFIG_KEY = "config"
#: the key of a solution file's configuration (CoBRA's keys are camelCase)
SOLUTION_CONFIG_KEY = "drakeBpoConfig"
#: the packages whose versions a run records (distribution names), besides drake_bpo
VERSIONED = ("drake", "numpy", "scipy", "eaik", "optuna", "scikit-optimize", "pygad")
SPACES = ("xyz", "xyz_rotvec")
OBJECTIVES = ("plain", "robust")


# ---- versions -------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def versions() -> dict[str, str | None]:
    """The versions of what runs drake_bpo: drake, numpy, scipy, eaik, optuna, scikit-optimize and pygad
    (None when not installed), drake_bpo, and ``drake_bpo_commit``: the git commit of the working tree
    drake_bpo is imported from (``+dirty`` when tracked files differ from it), None outside a git
    checkout (an installed wheel)."""
    out: dict[str, str | None] = {}
    for name in (*VERSIONED, "drake_bpo"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["drake_bpo_commit"] = _git_commit(Path(__file__).resolve().parents[2])
    return out


def _git_commit(root: Path) -> str | None:
    if not (root / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "") if head else None


def file_sha256(path: str | Path | None) -> str | None:
    """sha256 of a file's bytes; None for no path or a file that cannot be read."""
    if path is None:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


# ---- the schema ----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RobotConfig:
    """The robot of a run.

    Attributes:
        urdf: absolute path of a 6-axis arm's URDF file; None: the study's modular robot.
        tcp: the URDF's TCP frame (None: ``drake_bpo.model.urdf_robot``'s default choice).
        limits: absolute path of a joint-limits YAML for the URDF, or None.
        package_paths: ``[NAME=]FOLDER`` entries where ``package://`` meshes are.
        modules: the modular robot's module order (None: the study's); only without ``urdf``.
        urdf_sha256, limits_sha256: the files' content hashes when the run was made; a file that has
            changed since is refused when the robot is loaded again.
    """

    urdf: str | None = None
    tcp: str | None = None
    limits: str | None = None
    package_paths: tuple[str, ...] = ()
    modules: tuple[str, ...] | None = None
    urdf_sha256: str | None = None
    limits_sha256: str | None = None

    @classmethod
    def of_urdf(cls, urdf: str | Path | None, tcp: str | None = None, limits: str | Path | None = None,
                package_paths: tuple[str, ...] | list[str] = ()) -> "RobotConfig":
        """The configuration of a URDF arm (paths made absolute, hashes taken now); the modular robot
        for ``urdf`` None."""
        if urdf is None:
            return cls()
        urdf, limits = str(Path(urdf).resolve()), None if limits is None else str(Path(limits).resolve())
        return cls(urdf, tcp, limits, tuple(str(p) for p in package_paths or ()), None, file_sha256(urdf),
                   file_sha256(limits))

    def load(self, source: str | Path | None = None, key: str = CONFIG_KEY):
        """The robot description: a :class:`~drake_bpo.model.urdf_robot.UrdfRobot`, the modular robot's spec
        for ``modules``, or None for the study's modular robot. ``source`` (the configuration's file)
        and ``key`` (where in it the configuration is) are named when a recorded file has changed since
        (``config.robot.urdf_sha256``)."""
        if self.urdf is None:
            if self.modules is None:
                return None
            from drake_bpo.model.robot import robot_spec

            return robot_spec(self.modules, source="robot.modules")
        for name, path, recorded in (("urdf", self.urdf, self.urdf_sha256), ("limits", self.limits, self.limits_sha256)):
            now = file_sha256(path)
            if recorded is not None and path is not None and now is not None and now != recorded:
                raise InputError(source, f"{key}.robot.{name}_sha256",
                                 f"{path} has changed since the run (sha256 {now[:12]}..., the run's {recorded[:12]}...)")
        from drake_bpo.model.urdf_robot import load_robot

        return load_robot(self.urdf, tcp=self.tcp, limits=self.limits, package_paths=self.package_paths)

    def load_arguments(self) -> dict:
        """:func:`drake_bpo.model.urdf_robot.load_robot`'s arguments ({} for the modular robot)."""
        if self.urdf is None:
            return {}
        return {"path": self.urdf, "tcp": self.tcp, "limits": self.limits, "package_paths": list(self.package_paths)}

    def describe(self) -> str:
        return "the study's modular robot" if self.urdf is None else f"{Path(self.urdf).name} (TCP {self.tcp or 'default'})"


def _type_names() -> dict[str, Any]:
    """The classes :class:`RunConfig`'s type hints name that this module imports only when needed."""
    from drake_bpo.run.placements import RobustnessSettings, RobustSettings, TopSettings
    from drake_bpo.pipeline.solver import SolverOptions

    return {"SolverOptions": SolverOptions, "RobustSettings": RobustSettings, "TopSettings": TopSettings,
            "RobustnessSettings": RobustnessSettings}


def _default(name: str):
    """A default factory: ``name()`` of :func:`_type_names`."""
    return lambda: _type_names()[name]()


@dataclass(frozen=True)
class RunConfig:
    """Everything a run's result depends on, but the machine (see :func:`versions`).

    Attributes:
        task: the CoBRA task file (absolute path); None: the bundled example task.
        task_sha256: the task file's content hash when the run was made.
        optimizer: a registered optimizer's name (``random``, ``ga``, ``bo``, ...).
        params: the optimizer's hyperparameters (checked against its schema); {}: its defaults.
        space: ``xyz`` or ``xyz_rotvec`` (``drake_bpo.model.space``).
        budget_s: the CPU-time budget [s] of the search (``time.process_time``).
        max_evals: stop after this many evaluations (None: the budget alone); with a budget large
            enough, the same seed gives the same trace, row for row, on any machine as fast.
        seed: the optimizer's seed (the solver has no randomness of its own).
        objective: ``plain`` (the cycle time) or ``robust`` (``robust``'s settings).
        robust: the robust objective's settings (``drake_bpo.run.placements.RobustSettings``).
        top: ``solve``'s alternatives (``drake_bpo.run.placements.TopSettings``).
        robustness: ``solve``'s robustness check of each placement (``RobustnessSettings``).
        solver: the solver's options, whole (failure cost [s], goal order, timeout [s], margins [m],
            scene, IK and motion groups).
        robot: :class:`RobotConfig`.
        polish: the polish stage at the end of the run (:class:`PolishSettings`, see ``drake_bpo.optimizers.polish``);
            its default share 0 runs the optimizer alone, as the study did and as every configuration
            recorded before the stage existed reads back; ``solve`` polishes by default.
    """

    task: str | None = None
    task_sha256: str | None = None
    optimizer: str = "random"
    params: dict = field(default_factory=dict)
    space: str = "xyz"
    budget_s: float = 30.0
    max_evals: int | None = None
    seed: int = 1
    objective: str = "plain"
    robust: RobustSettings = field(default_factory=_default("RobustSettings"))
    top: TopSettings = field(default_factory=_default("TopSettings"))
    robustness: RobustnessSettings = field(default_factory=_default("RobustnessSettings"))
    solver: SolverOptions = field(default_factory=_default("SolverOptions"))
    robot: RobotConfig = field(default_factory=RobotConfig)
    polish: PolishSettings = field(default_factory=PolishSettings)

    __hash__ = None  # params is a dict

    @property
    def failure_cost(self) -> float:
        """The solver's failure cost [s]."""
        return self.solver.failure_cost

    @property
    def robust_objective(self) -> RobustSettings | None:
        """The robust objective's settings, None for the plain objective."""
        return self.robust if self.objective == "robust" else None

    def check(self, source: str | Path | None = None) -> "RunConfig":
        """This configuration, after checking what its field types cannot say: known optimizer, space
        and objective, a positive finite budget and failure cost, a seed >= 0, ``max_evals`` >= 1, the
        hyperparameters against the optimizer's schema. InputError naming ``source`` and the field."""
        from drake_bpo.optimizers.base import optimizer_names

        def bad(name: str, message: str):
            raise InputError(source, f"{CONFIG_KEY}.{name}", message)

        names = optimizer_names()
        if self.optimizer not in names:
            bad("optimizer", f"unknown optimizer {self.optimizer!r}; choose one of {names}")
        if self.space not in SPACES:
            bad("space", f"expected one of {', '.join(SPACES)}, got {self.space!r}")
        if self.objective not in OBJECTIVES:
            bad("objective", f"expected one of {', '.join(OBJECTIVES)}, got {self.objective!r}")
        if not (math.isfinite(self.budget_s) and self.budget_s > 0):
            bad("budget_s", f"must be a positive, finite number of CPU seconds, but got {self.budget_s:g}")
        if not (math.isfinite(self.solver.failure_cost) and self.solver.failure_cost > 0):
            bad("solver.failure_cost", f"must be a positive, finite number of seconds, but got {self.solver.failure_cost:g}")
        if self.seed < 0:
            bad("seed", f"must be a non-negative integer, but got {self.seed}")
        if self.max_evals is not None and self.max_evals < 1:
            bad("max_evals", f"must be a whole number >= 1, but got {self.max_evals}")
        if self.robot.urdf is not None and self.robot.modules is not None:
            bad("robot.modules", "a URDF robot has no modules")
        from drake_bpo.run.config import check_params_file

        try:
            check_params_file(source, self.optimizer, dict(self.params))
        except InputError as e:
            raise InputError(source, f"{CONFIG_KEY}.params.{e.field}".rstrip("."), e.reason) from None
        return self

    def to_json(self) -> dict[str, Any]:
        """The configuration as JSON data, every field (tuples as lists); :func:`run_config_from_json`
        reads it back to an equal configuration."""
        return _plain(dataclasses.asdict(self))

    def load_robot(self, source: str | Path | None = None, key: str = CONFIG_KEY):
        """The robot description of :attr:`robot` (see :meth:`RobotConfig.load`)."""
        return self.robot.load(source, key)

    def load_task(self, path: str | Path | None = None, source: str | Path | None = None):
        """The task: ``path`` when given, else :attr:`task` (None: the bundled example). The task file's
        content is compared with :attr:`task_sha256`; a different file is said on stderr, not refused
        (a task may be re-evaluated from a copy that was edited on purpose)."""
        from drake_bpo.console import say
        from drake_bpo.model.generate import example_task_path
        from drake_bpo.model.task import load_task

        file = Path(path) if path is not None else (Path(self.task) if self.task else example_task_path())
        now = file_sha256(file)
        if self.task_sha256 and now and now != self.task_sha256:
            say(f"note: {file} differs from the task file of {source or 'the run'} (sha256 {now[:12]}..., the "
                f"run's {self.task_sha256[:12]}...)")
        return load_task(file)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def run_config_from_json(data: Any, source: str | Path | None = None, field_name: str = CONFIG_KEY) -> RunConfig:
    """A :class:`RunConfig` from JSON data (``to_json``'s), every field checked against its type hint
    (unknown fields refused) and then by :meth:`RunConfig.check`. InputError naming ``source`` and the
    field (``config.solver.motion.max_repairs``)."""
    if not isinstance(data, dict):
        raise InputError(source, field_name, f"expected a mapping, got {type(data).__name__}")
    data = dict(data)
    params = data.pop("params", {})
    if not isinstance(params, dict):
        raise InputError(source, f"{field_name}.params", f"expected a mapping, got {type(params).__name__}")
    base = RunConfig(params=dict(params))
    config = load_dataclass(RunConfig, data, Path(source) if source else None, field_name, base,
                            localns=_type_names())
    return config.check(source)


def load_run_config(path: str | Path) -> RunConfig:
    """The run configuration in a file: a ``run.json`` or a benchmark record (its ``config``), a solution
    file (its ``drakeBpoConfig``), or a configuration alone (JSON or YAML). InputError naming the file
    and the field when there is none or it is not valid."""
    data = _mapping(Path(path))
    for key in (CONFIG_KEY, SOLUTION_CONFIG_KEY):
        if key in data:
            raw = data[key]
            if isinstance(raw, str):  # a benchmark record's flat config column
                try:
                    raw = json.loads(raw)
                except ValueError as e:
                    raise InputError(path, key, f"not JSON: {e}") from None
            return run_config_from_json(raw, path, key)
    if "optimizer" in data and "solver" in data:
        return run_config_from_json(data, path, "")
    raise InputError(path, CONFIG_KEY, "holds no run configuration (a run.json, a solution or a benchmark record "
                                       "written by this version of drake_bpo)")


# ---- from the command line -----------------------------------------------------------------------------
def params_sections(path: Path | None, *, hyperparameters: bool) -> None:
    """Refuse a ``--params`` file a command cannot use whole: without ``hyperparameters`` (evaluate,
    robustness, tune) only a ``solver:`` section is allowed. InputError naming the file and the key."""
    if path is None or hyperparameters:
        return
    for key in _mapping(path):
        if key != SOLVER_KEY:
            raise InputError(path, str(key), "this command runs no optimizer: only a solver: section applies here")


def from_args(args: Any, *, optimizer: str | None = None, params: dict | None = None) -> RunConfig:
    """The run configuration of a command's arguments and its ``--params`` file, the one place where
    flags become settings; what the command does not have keeps its default. ``optimizer`` and
    ``params`` override the command's (``bench`` builds one configuration per optimizer of its grid)."""
    get = lambda name, default=None: getattr(args, name, default)  # noqa: E731
    optimizer = optimizer or get("optimizer") or RunConfig.optimizer
    params_file = get("params")
    if params is None:
        params = load_params(params_file, optimizer) if get("optimizer") is not None and params_file else {}
    flags = {"failure_cost": get("failure_cost"), "goal_order": get("goal_order")}
    flags = {k: v for k, v in flags.items() if v is not None}
    if get("no_precheck"):
        flags["precheck"] = False
    from drake_bpo.run.config import solver_options
    from drake_bpo.run.placements import RobustnessSettings, RobustSettings, TopSettings

    solver = solver_options(load_solver_settings(params_file), **flags)
    defaults = RunConfig.__dataclass_fields__
    pick = lambda name, attr: get(name) if get(name) is not None else defaults[attr].default  # noqa: E731
    task = get("task")
    robust = RobustSettings(probes=get("robust_probes", RobustSettings.probes),
                            penalty_s=get("robust_penalty", RobustSettings.penalty_s),
                            position_error_m=get("position_error", RobustSettings.position_error_m),
                            angle_error_deg=get("angle_error", RobustSettings.angle_error_deg),
                            seed=get("robust_seed", RobustSettings.seed))
    config = RunConfig(
        task=None if task is None else str(Path(task).resolve()), task_sha256=file_sha256(task),
        optimizer=optimizer, params=dict(params), space=pick("space", "space"),
        budget_s=float(pick("budget", "budget_s")), max_evals=get("max_evals"), seed=int(pick("seed", "seed")),
        objective=pick("objective", "objective"), robust=robust,
        top=TopSettings(get("top", TopSettings.k), get("top_distance", TopSettings.distance_m),
                        get("top_angle", TopSettings.angle_deg)),
        robustness=RobustnessSettings(get("robust_samples", RobustnessSettings.samples), robust.position_error_m,
                                      robust.angle_error_deg, robust.seed,
                                      get("unchanged_margin", RobustnessSettings.margin_m)),
        solver=solver,
        robot=RobotConfig.of_urdf(get("robot"), get("tcp"), get("limits"), get("package_path") or ()),
        polish=polish_settings(get("polish"), get("polish_sigma")))
    return config


def polish_settings(share: float | None, sigma: float | None = None) -> PolishSettings:
    """The polish stage of ``--polish SHARE`` and ``--polish-sigma FRACTION`` (None: the stage's
    defaults, share 0: no polish); ValueError for a value out of range."""
    return PolishSettings(share=0.0 if share is None else float(share), sigma=SIGMA if sigma is None else float(sigma))


# ---- the one builder -----------------------------------------------------------------------------------
def build_solver(config: RunConfig, task, *, robot: Any = None, progress: bool | None = None,
                 source: str | Path | None = None, key: str = CONFIG_KEY) -> "TaskSolver":
    """The task solver of a run: ``task`` with the configuration's robot (``robot``: one already loaded
    from it) and its whole ``SolverOptions``. Every command builds its solver here. ``source`` and
    ``key``: the file and key the configuration was read from, for the errors."""
    from drake_bpo.console import say
    from drake_bpo.pipeline.solver import TaskSolver

    if robot is None:
        robot = config.load_robot(source, key)
        for line in getattr(robot, "assumptions", ()):  # limits the URDF lacks, as assumed
            say(line)
    return TaskSolver(task, robot, options=config.solver, progress=progress)


__all__ = ["RunConfig", "RobotConfig", "build_solver", "from_args", "load_run_config", "run_config_from_json",
           "versions", "file_sha256", "params_sections", "FLAG_FIELDS", "SOLUTION_CONFIG_KEY"]


#: the flags of ``evaluate`` and ``robustness`` that a solution's own configuration sets
SOLUTION_SET_FLAGS = ("failure_cost", "goal_order", "params", "robot", "tcp", "limits", "package_path")


def reevaluation_config(args: Any, solution=None, solution_path: str | Path | None = None) -> RunConfig | str:
    """The configuration ``evaluate`` and ``robustness`` evaluate with: a solution's own (its
    ``drakeBpoConfig``: robot and solver options as the run had them) when it records one, else the
    command's flags and ``--params`` (whose only section may be ``solver:``). A str (a usage problem)
    when flags that the solution's configuration sets are given beside it."""
    recorded = getattr(solution, "config", None)
    if recorded is None:
        params_sections(getattr(args, "params", None), hyperparameters=False)
        return from_args(args, optimizer=RunConfig.optimizer, params={})
    given = sorted(set(getattr(args, "given", ())) & set(SOLUTION_SET_FLAGS))
    if given:
        flags = ", ".join("--" + g.replace("_", "-") for g in given)
        return (f"{flags}: {solution_path} records the settings and robot of its run, which are used; "
                f"leave out {flags}")
    return solution_config(solution, solution_path)


def solution_config(solution, path: str | Path | None = None) -> RunConfig:
    """The run configuration a solution records (its ``drakeBpoConfig``), checked (InputError naming
    ``path`` and the field); the defaults (the modular robot, default options) when it records none."""
    if getattr(solution, "config", None) is None:
        return RunConfig()
    return run_config_from_json(solution.config, path, SOLUTION_CONFIG_KEY)


def describe_reevaluation(config: RunConfig, solution_path: str | Path) -> str:
    """The line ``evaluate --base-of`` and ``robustness`` say when they use a solution's settings."""
    s = config.solver
    return (f"with the settings and robot of {solution_path}'s run: {config.robot.describe()}, failure cost "
            f"{s.failure_cost:g} s, goal order {s.goal_order}, timeout {s.timeout:g} s, margin {s.margin:g} m "
            f"(the solver's options whole in its {SOLUTION_CONFIG_KEY})")
