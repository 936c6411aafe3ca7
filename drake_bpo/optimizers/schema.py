"""One declarative schema per optimizer: its hyperparameters, their types, defaults, allowed values and
how ``drake-bpo tune`` searches them.

Each optimizer class declares ``schema``, a tuple of :class:`Param`. That one declaration drives:

- validation (:func:`check_params`, called by every optimizer's constructor): unknown names, wrong types
  and values out of range are refused with a ``ParamError`` naming the optimizer and the field;
- ``--params FILE.yaml`` loading (``drake_bpo.run.config.load_params``), which checks a file's
  values here without building an optimizer;
- the tuning search space (:func:`suggest`, define-by-run on an Optuna trial), from each parameter's
  :class:`Tune`: the range or choices, log scale, a bound taken from another parameter sampled before
  it, a condition on those (BO's ``kappa`` only for LCB), an Optuna name and its map when the sampled
  quantity is not the parameter itself (Adam's β = 1 − ``one_minus_beta1``);
- the hyperparameter table of docs/how_it_works.md (:func:`markdown_table`; a test keeps the two equal);
- the constructor's documentation (:func:`keywords_doc`): each optimizer's constructor names its
  hyperparameters as keyword-only parameters, typed and with the schema's defaults, which
  :func:`signature_problem` checks when the class is registered (and a test for every bundled one).

Parameters are sampled in schema order, so the order of a schema is part of what a tuning run with a
given seed proposes.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass
from numbers import Real
from typing import Any, Callable, Iterable

import numpy as np

KINDS = ("float", "int", "bool", "choice")


class ParamError(ValueError):
    """A hyperparameter the schema refuses; ``key`` is its name (the field an input error names)."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class Tune:
    """How ``drake-bpo tune`` samples one parameter (see the module doc).

    Attributes:
        low, high: the sampled range (inclusive), for float and int parameters.
        log: sample on a log scale.
        choices: the sampled options of a choice or bool parameter (their order matters to Optuna).
        high_from: take ``high`` from the value already sampled for this parameter.
        when: sample only when this holds for the values sampled so far (else the default applies).
        name: the Optuna parameter name, when it differs from the parameter's.
        to_value: maps the sampled number to the parameter's value (with ``name``).
        note: how the tuned range differs from the study's, for the docs table.
    """

    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple | None = None
    high_from: str | None = None
    when: Callable[[dict], bool] | None = None
    name: str | None = None
    to_value: Callable[[float], float] | None = None
    note: str = ""


@dataclass(frozen=True)
class Param:
    """One hyperparameter.

    Attributes:
        name: its name in ``make_optimizer(**params)`` and in YAML files.
        kind: ``float`` (a finite real number), ``int`` (a whole number: 3 or 3.0, not 2.7, '3' or True),
            ``bool`` or ``choice`` (one of ``choices``).
        default: its value when not given (the study's tuned value where it has one).
        doc: what it means, with its unit.
        low, high: the allowed range (inclusive unless ``low_open`` / ``high_open``); None: unbounded.
        high_from: the value may not exceed the value of this other parameter.
        also: further allowed values outside the range (CMA-ES's ``population_size`` 0: the library's own).
        choices: the options of a ``choice`` parameter.
        tune: how ``drake-bpo tune`` samples it; None: not tuned.
    """

    name: str
    kind: str
    default: Any
    doc: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    high_from: str | None = None
    also: tuple = ()
    choices: tuple = ()
    tune: Tune | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Param {self.name}: kind must be one of {KINDS}, but got {self.kind!r}")

    # ---- validation -----------------------------------------------------------------------------------
    def check(self, owner: str, value: Any, values: dict[str, Any]) -> Any:
        """``value`` in its canonical type (int, float, bool, or the choice), or ParamError naming
        ``owner: name``; ``values`` holds the other parameters' values (for ``high_from``)."""
        label = f"{owner}: {self.name}"
        if self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise ParamError(self.name, f"{label} must be true or false, but got {value!r}")
            return bool(value)
        if self.kind == "choice":
            if value not in self.choices:
                raise ParamError(self.name, f"{label} must be one of {list(self.choices)}, but got {value!r}")
            return value
        if self.kind == "int":
            number = _whole_number(value)
            if number is None:
                raise ParamError(self.name, f"{label} must be a whole number, but got {value!r}")
        else:
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, Real) or not math.isfinite(value):
                raise ParamError(self.name, f"{label} must be a finite number, but got {value!r}")
            number = float(value)
        if number in self.also:
            return number
        high = self.high
        if self.high_from is not None:
            other = values.get(self.high_from)
            high = other if high is None or other is None else min(high, other)
        if not self._within(number, high):
            raise ParamError(self.name, f"{label} must be {self.allowed(high)}, but got {value!r}")
        return number

    def _within(self, x: float, high: float | None) -> bool:
        if self.low is not None and (x <= self.low if self.low_open else x < self.low):
            return False
        return high is None or (x < high if self.high_open else x <= high)

    def allowed(self, high: float | None = None) -> str:
        """The allowed values, in words ("in [1, 25]", "> 0", "0 or at least 4", ...)."""
        if self.kind == "bool":
            return "true or false"
        if self.kind == "choice":
            return "one of " + ", ".join(str(c) for c in self.choices)
        high = self.high if high is None else high
        high_text = self.high_from if high is None and self.high_from else None
        lo, hi = _fmt(self.low), _fmt(high) if high is not None else high_text
        if lo is not None and hi is not None:
            text = f"in {'(' if self.low_open else '['}{lo}, {hi}{')' if self.high_open else ']'}"
        elif lo is not None:
            text = f"{'>' if self.low_open else '≥'} {lo}"
        elif hi is not None:
            text = f"{'<' if self.high_open else '≤'} {hi}"
        else:
            text = "any"
        if self.high_from and high is not None and self.high is not None:
            text += f" and ≤ {self.high_from}"
        elif self.high_from and self.high is None and high is not None:
            text += f" (≤ {self.high_from})"
        if self.also:
            text = " or ".join(_fmt(a) for a in self.also) + " or " + text
        return text

    # ---- tuning ---------------------------------------------------------------------------------------
    def suggest(self, trial, sampled: dict[str, Any]) -> Any:
        """Sample this parameter on an Optuna trial (its :attr:`tune` must be set); ``sampled`` holds the
        values sampled before it."""
        t = self.tune
        name = t.name or self.name
        if self.kind in ("choice", "bool"):
            return trial.suggest_categorical(name, t.choices if t.choices is not None else self.choices)
        high = sampled[t.high_from] if t.high_from is not None else t.high
        if self.kind == "int":
            value = trial.suggest_int(name, int(t.low), int(high), log=t.log)
        else:
            value = trial.suggest_float(name, float(t.low), float(high), log=t.log)
        return t.to_value(value) if t.to_value is not None else value


def _whole_number(value: Any) -> int | None:
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return int(value)
    return None


def _fmt(v: Any) -> str | None:
    if v is None:
        return None
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    return f"{v:g}" if isinstance(v, float) else str(v)


def defaults(schema: Iterable[Param]) -> dict[str, Any]:
    """The default of every parameter, in schema order."""
    return {p.name: p.default for p in schema}


def check_params(owner: str, schema: tuple[Param, ...], given: dict[str, Any]) -> dict[str, Any]:
    """The defaults updated by ``given``, each value checked and in its canonical type (in schema order);
    ParamError for an unknown name or a refused value."""
    names = [p.name for p in schema]
    unknown = sorted(set(given) - set(names))
    if unknown:
        raise ParamError(unknown[0], f"{owner}: unknown hyperparameters {unknown}; known: {sorted(names)}")
    values = {**defaults(schema), **given}
    for p in schema:
        values[p.name] = p.check(owner, values[p.name], values)
    return values


def keyword_parameters(init: Callable) -> list[tuple[str, Any]]:
    """The keyword-only parameters of a constructor and their defaults, in order."""
    return [(n, p.default) for n, p in inspect.signature(init).parameters.items() if p.kind is p.KEYWORD_ONLY]


def signature_problem(owner: str, init: Callable, schema: tuple[Param, ...]) -> str | None:
    """Why the keyword-only parameters of the constructor ``init`` are not the hyperparameters of
    ``schema`` (the same names in schema order, each default equal and of the same type), or None when
    they are, or when it names none (a ``**params`` constructor: the schema alone checks them)."""
    named = keyword_parameters(init)
    if not named:
        return None
    declared = [(p.name, p.default) for p in schema]
    if [(n, type(d), d) for n, d in named] != [(n, type(d), d) for n, d in declared]:
        return (f"{owner}: the constructor's keyword-only parameters {dict(named)} differ from the schema's "
                f"hyperparameters {dict(declared)} (names, order, defaults)")
    return None


def keywords_doc(schema: Iterable[Param]) -> str:
    """The hyperparameters as a docstring section: name, kind, default, meaning and allowed values."""
    lines = ["Keyword Args (the optimizer's ``schema``; others: ParamError naming them):"]
    lines += [f"    {p.name} ({p.kind}, default {_default_text(p)}): {p.doc}; {p.allowed()}." for p in schema]
    return "\n".join(lines)


def tuned(schema: Iterable[Param]) -> list[Param]:
    """The parameters ``drake-bpo tune`` samples, in sampling order."""
    return [p for p in schema if p.tune is not None]


def suggest(owner: str, schema: tuple[Param, ...], trial) -> dict[str, Any]:
    """One hyperparameter set sampled on an Optuna trial: the tuned parameters whose condition holds, in
    schema order (the others keep their defaults when the optimizer is built)."""
    out: dict[str, Any] = {}
    params = tuned(schema)
    if not params:
        raise ValueError(f"optimizer {owner!r} has no tuned hyperparameters")
    for p in params:
        if p.tune.when is not None and not p.tune.when(out):
            continue
        out[p.name] = p.suggest(trial, out)
    return out


def _tune_text(p: Param) -> str:
    t = p.tune
    if t is None:
        return "—"
    if p.kind in ("choice", "bool"):
        text = ", ".join(str(c) for c in (t.choices if t.choices is not None else p.choices))
    else:
        high = t.high_from if t.high_from is not None else _fmt(t.high)
        text = f"[{_fmt(t.low)}, {high}]" + (" log" if t.log else "")
        if t.name:
            text = f"`{t.name}` in {text}"
    return text + (f" ({t.note})" if t.note else "")


def _default_text(p: Param) -> str:
    return f"{p.default:.6g}" if isinstance(p.default, float) else str(p.default)


def markdown_table(classes: Iterable[type]) -> str:
    """The hyperparameter table of the given optimizer classes (their ``name`` and ``schema``), as the
    docs (docs/how_it_works.md) hold it."""
    lines = ["| optimizer | parameter | type | default | allowed | tuned over | meaning |",
             "|---|---|---|---|---|---|---|"]
    for cls in classes:
        for p in cls.schema:
            lines.append(f"| `{cls.name}` | `{p.name}` | {p.kind} | {_default_text(p)} | {p.allowed()} | "
                         f"{_tune_text(p)} | {p.doc} |")
    return "\n".join(lines)
