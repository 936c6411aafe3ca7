"""Settings files: the YAML of ``--params`` (optimizer hyperparameters and solver options).

A params file holds the hyperparameters of one optimizer, or of several, and optionally a ``solver:``
mapping of :class:`~drake_bpo.pipeline.solver.SolverOptions` fields (nested mappings for its ``scene``, ``ik``
and ``motion`` groups)::

    # flat: applies to the optimizer of the command      # keyed by optimizer (bench), or as tune writes it
    lr: 0.1                                              ga: {population_size: 30}
    solver:                                              sgd: {lr: 0.1}
      timeout: 20.0                                      solver: {motion: {max_repairs: 8}}
      motion: {max_repairs: 8}

Hyperparameters are checked against each optimizer's schema (``drake_bpo.optimizers.schema``), solver
options against the dataclasses' own type hints, the way Drake's ``yaml_load_typed`` loads a dataclass
schema (which cannot be used directly here: it reads ``dataclasses.fields()`` types, and this package's
postponed annotations make those strings). Every error is an :class:`~drake_bpo.errors.InputError`
naming the file and the field (``solver.motion.max_repairs``). The fields the commands set from their
own flags (``failure_cost``, ``goal_order``, ``precheck``) are refused in the file.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from pathlib import Path
from typing import Any

import yaml

from drake_bpo.errors import InputError

# the optimizers and the solver (Drake, numpy) are imported inside the functions that check against them:
# importing this module (the CLI does) stays light

#: SolverOptions fields that commands set from their own flags, not from a params file
FLAG_FIELDS = {"failure_cost": "--failure-cost", "goal_order": "--goal-order", "precheck": "--no-precheck"}
SOLVER_KEY = "solver"


def yaml_loader():
    """PyYAML's safe loader with YAML 1.2's floats: ``1e9`` and ``1E-3`` are numbers, not strings (YAML
    1.1, which PyYAML follows, wants a dot: ``1.0e9``)."""
    class Loader(yaml.SafeLoader):
        pass

    Loader.add_implicit_resolver(
        "tag:yaml.org,2002:float",
        re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                    |[-+]?\.(?:inf|Inf|INF)
                    |\.(?:nan|NaN|NAN))$""", re.X),
        list("-+0123456789."))
    return Loader


def read_yaml(path: Path, error: type[InputError] = InputError) -> Any:
    """The YAML file at ``path`` (YAML 1.2 floats, see :func:`yaml_loader`); ``error`` (an InputError)
    naming the file, in one line, when it cannot be read or parsed."""
    try:
        return yaml.load(Path(path).read_text(), Loader=yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except OSError as e:
        raise error(path, "", f"cannot read: {e.strerror or e}") from None
    except UnicodeDecodeError as e:
        raise error(path, "", f"not UTF-8 text ({e.reason} at byte {e.start})") from None
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        what = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise error(path, "", f"malformed YAML{where}: {what}") from None


def _mapping(path: Path | None) -> dict:
    if path is None:
        return {}
    data = read_yaml(path)
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise InputError(path, "", f"expected a mapping of hyperparameters, got {type(data).__name__}")
    return data


# ---- optimizer hyperparameters ----------------------------------------------------------------------------
def load_params(path: Path | None, optimizer: str) -> dict[str, Any]:
    """Hyperparameters of ``optimizer`` from a YAML file: a flat mapping, one keyed by optimizer name, or
    ``{optimizer: X, params: {...}}`` as ``drake-bpo tune`` writes it; checked against the optimizer's
    schema (InputError naming the file and the field). A ``solver:`` key is left to
    :func:`load_solver_settings`."""
    return _params_of(_hyperparameters(path), path, optimizer)


def params_for(path: Path | None, optimizer: str, names: list[str]) -> dict:
    """The hyperparameters of ``optimizer`` from a file that may hold several optimizers' (``bench``): a
    file keyed by optimizer name gives the optimizers it does not name their defaults ({}); a
    ``{optimizer: X, params: {...}}`` file applies to X only; a flat mapping applies to every optimizer."""
    data = _hyperparameters(path)
    if isinstance(data.get("params"), dict) and "optimizer" in data and data["optimizer"] != optimizer:
        return {}
    keyed = any(k in names and isinstance(v, dict) for k, v in data.items())
    if keyed and not isinstance(data.get(optimizer), dict):
        return {}
    return _params_of(data, path, optimizer)


def _hyperparameters(path: Path | None) -> dict:
    """The params file's mapping without its ``solver:`` section."""
    return {k: v for k, v in _mapping(path).items() if k != SOLVER_KEY}


def _params_of(data: dict, path: Path | None, optimizer: str) -> dict[str, Any]:
    """``optimizer``'s hyperparameters in the parsed file ``data`` (see :func:`load_params`), checked."""
    if not data:
        return {}
    if "params" in data and isinstance(data["params"], dict):
        if data.get("optimizer", optimizer) != optimizer:
            raise InputError(path, "optimizer", f"the file holds parameters for {data['optimizer']!r}, not {optimizer!r}")
        params = dict(data["params"])
    elif optimizer in data and isinstance(data[optimizer], dict):
        params = dict(data[optimizer])
    else:
        params = dict(data)
    check_params_file(path, optimizer, params)
    return params


def check_params_file(path: Path | None, optimizer: str, params: dict[str, Any]) -> None:
    """Check hyperparameters against the optimizer's schema, naming the field of the first one refused."""
    from drake_bpo.optimizers.base import optimizer_class
    from drake_bpo.optimizers.schema import ParamError, check_params

    try:
        check_params(optimizer, optimizer_class(optimizer).schema, params)
    except ParamError as e:
        raise InputError(path, e.key, str(e)) from None


# ---- solver options ------------------------------------------------------------------------------------------
def load_solver_settings(path: Path | None) -> dict[str, Any]:
    """The ``solver:`` mapping of a params file, checked against :class:`~drake_bpo.pipeline.solver.SolverOptions`
    (types, nested groups, the dataclasses' own checks); {} without one. Returned as plain data (for run
    ids and run.json); :func:`solver_options` makes the options of it."""
    data = _mapping(path).get(SOLVER_KEY)
    if data is None:
        return {}
    from drake_bpo.pipeline.solver import SolverOptions

    if not isinstance(data, dict):
        raise InputError(path, SOLVER_KEY, f"expected a mapping of solver options, got {type(data).__name__}")
    for key, flag in FLAG_FIELDS.items():
        if key in data:
            raise InputError(path, f"{SOLVER_KEY}.{key}", f"set by the command's {flag}, not in a params file")
    load_dataclass(SolverOptions, data, path, SOLVER_KEY)  # every value checked here, once
    return data


def solver_options(settings: dict[str, Any] | None = None, **flags: Any):
    """:class:`~drake_bpo.pipeline.solver.SolverOptions` from a ``solver:`` mapping (checked by
    :func:`load_solver_settings`) and the command's flags (``failure_cost``, ``goal_order``, ``precheck``)."""
    from drake_bpo.pipeline.solver import SolverOptions

    return load_dataclass(SolverOptions, {**(settings or {}), **flags}, None, SOLVER_KEY)


def load_dataclass(cls: type, data: dict[str, Any], path: Path | None, field: str, default: Any = None,
                   localns: dict[str, Any] | None = None) -> Any:
    """An instance of the (frozen) dataclass ``cls``: ``default`` (or ``cls()``) with the fields ``data``
    names replaced, each checked against the field's type hint (float, int, bool, str, ``T | None``,
    ``tuple[float, ...]``, nested dataclasses from nested mappings). InputError naming ``path`` and
    ``field.key`` for an unknown field or a value of the wrong type, or when the dataclass refuses it.
    ``localns``: names the type hints use that ``cls``'s module imports only when needed."""
    base = default if default is not None else cls()
    if not isinstance(data, dict):
        raise InputError(path, field, f"expected a mapping, got {type(data).__name__}")
    hints = typing.get_type_hints(cls, localns=localns)
    names = [f.name for f in dataclasses.fields(cls)]
    values: dict[str, Any] = {}
    for key, value in data.items():
        where = f"{field}.{key}" if field else str(key)
        if key not in names:
            raise InputError(path, where, f"unknown setting; known: {', '.join(names)}")
        values[key] = _typed(hints[key], value, path, where, getattr(base, key))
    try:
        return dataclasses.replace(base, **values)
    except (ValueError, TypeError) as e:
        raise InputError(path, field, str(e)) from None


def _typed(hint: Any, value: Any, path: Path | None, where: str, current: Any) -> Any:
    if dataclasses.is_dataclass(hint):
        return load_dataclass(hint, value, path, where, current)
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _typed(inner, value, path, where, current)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise InputError(path, where, f"expected a list, got {type(value).__name__}")
        return tuple(_typed(args[0], v, path, f"{where}[{i}]", None) for i, v in enumerate(value))
    if hint is bool:
        if not isinstance(value, bool):
            raise InputError(path, where, f"expected true or false, got {value!r}")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(path, where, f"expected a whole number, got {value!r}")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
            raise InputError(path, where, f"expected a number, got {value!r}")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise InputError(path, where, f"expected a string, got {value!r}")
        return value
    raise InputError(path, where, f"cannot be set from a file (type {hint})")
