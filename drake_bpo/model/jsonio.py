"""The JSON boundary shared by the task reader (:mod:`drake_bpo.model.task`) and the solution reader
(:mod:`drake_bpo.model.solution`).

Everything here either returns a checked Python/NumPy/Drake value or raises the caller's
:class:`~drake_bpo.errors.InputError` subclass naming the file and the field, as a JSON path such as
``goals[1].goalPose.nominal`` (dots for object keys, ``[i]`` for list items). Raw ``KeyError``,
``TypeError`` or Drake exceptions never leave this module.

Poses: a CoBRA pose is a 4x4 homogeneous transform as a list of 4 rows of 4 numbers (translation in m).
Inside the code a pose is a :class:`pydrake.math.RigidTransform`; :func:`pose_from_json` and
:func:`pose_to_json` are the only conversions between the two.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from drake_bpo.errors import InputError
from drake_bpo.files import write_atomic

#: Largest accepted max |RᵀR − I| of a pose's rotation part. Real task files are orthonormal to ~1e-8.
ORTHONORMAL_TOL = 1e-5
#: Below this max |RᵀR − I| a rotation is used as is (an SVD projection lands well below it).
_EXACT_TOL = 1e-14
#: Largest accepted deviation of a pose's last row from ``[0, 0, 0, 1]``.
LAST_ROW_TOL = 1e-9


def join(path: str, key: str | int) -> str:
    """Extend a JSON path: ``join("goals", 1) == "goals[1]"``, ``join("goals[1]", "ID") == "goals[1].ID"``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


@dataclass(frozen=True)
class Source:
    """Where values come from: the file name used in messages and the error class to raise."""

    file: str
    error: type[InputError] = InputError

    def fail(self, field: str, reason: str) -> NoReturn:
        """Raise ``error(file, field, reason)``."""
        raise self.error(self.file, field, reason)


# --------------------------------------------------------------------------------------------- reading


#: the largest position coordinate [m] a pose may have (a work cell, not a planet; keeps overflow out)
MAX_COORDINATE = 1.0e4


def _reject_constant(name: str) -> float:
    # Placeholder value; find_nonfinite reports the path afterwards. Python's json accepts NaN/Infinity.
    return float(name.replace("Infinity", "inf"))


class _DuplicateKey(ValueError):
    def __init__(self, key: str):
        super().__init__(key)
        self.key = key


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for k, v in pairs:
        if k in out:
            raise _DuplicateKey(k)
        out[k] = v
    return out


def parse_json_text(text: str, src: Source) -> Any:
    """Parse JSON text; malformed JSON, an object that lists a key twice (Python's json would keep the
    last silently) and non-finite numbers (NaN, Infinity, 1e999) are errors."""
    try:
        data = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except _DuplicateKey as exc:
        src.fail(exc.key, "the key appears twice in one JSON object (which one is meant is ambiguous)")
    except json.JSONDecodeError as exc:
        src.fail("", f"malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}")
    except RecursionError:
        src.fail("", "malformed JSON: nested too deeply")
    bad = find_nonfinite(data)
    if bad is not None:
        src.fail(bad, "number is not finite (NaN or Infinity are not allowed)")
    return data


def read_json_file(path: str | Path, error: type[InputError]) -> Any:
    """Read and parse a JSON file, raising ``error`` for a missing/unreadable file or bad JSON."""
    src = Source(str(path), error)
    p = Path(path)
    if not p.exists():
        src.fail("", "file does not exist")
    if not p.is_file():
        src.fail("", "not a regular file")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        src.fail("", f"not UTF-8 text ({exc.reason} at byte {exc.start})")
    except OSError as exc:
        src.fail("", f"cannot read the file: {exc.strerror or exc}")
    return parse_json_text(text, src)


def find_nonfinite(value: Any, path: str = "") -> str | None:
    """JSON path of the first non-finite float in ``value`` (nested dicts/lists), or None."""
    if isinstance(value, float):
        return None if math.isfinite(value) else (path or "<value>")
    if isinstance(value, dict):
        for k, v in value.items():
            found = find_nonfinite(v, join(path, str(k)))
            if found is not None:
                return found
    elif isinstance(value, list):
        # Fast path for the long numeric rows of trajectories.
        if value and all(type(v) is float or type(v) is int for v in value):
            if all(math.isfinite(v) for v in value):
                return None
        for i, v in enumerate(value):
            found = find_nonfinite(v, join(path, i))
            if found is not None:
                return found
    return None


def type_name(value: Any) -> str:
    """The JSON name of a value's type, for messages."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    if isinstance(value, dict):
        return "object"
    return type(value).__name__


def is_number(value: Any) -> bool:
    """True for JSON numbers (int or float, not bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


_MISSING = object()


def get(obj: dict, key: str, path: str, src: Source, default: Any = _MISSING) -> Any:
    """``obj[key]``; a missing key is an error unless a default is given (then null also gives it)."""
    if key in obj:
        value = obj[key]
        if value is None and default is not _MISSING:
            return default
        return value
    if default is _MISSING:
        src.fail(join(path, key), "required field is missing")
    return default


def expect_dict(value: Any, path: str, src: Source) -> dict:
    """Check that ``value`` is a JSON object."""
    if not isinstance(value, dict):
        src.fail(path, f"expected an object, got {type_name(value)}")
    return value


def expect_list(value: Any, path: str, src: Source, length: int | None = None,
                min_length: int = 0) -> list:
    """Check that ``value`` is a JSON array (of exactly ``length`` / at least ``min_length`` items)."""
    if not isinstance(value, list):
        src.fail(path, f"expected an array, got {type_name(value)}")
    if length is not None and len(value) != length:
        src.fail(path, f"expected an array of {length} items, got {len(value)}")
    if len(value) < min_length:
        src.fail(path, f"expected at least {min_length} item(s), got {len(value)}")
    return value


def expect_str(value: Any, path: str, src: Source, nonempty: bool = False) -> str:
    """Check that ``value`` is a string (non-empty if asked)."""
    if not isinstance(value, str):
        src.fail(path, f"expected a string, got {type_name(value)}")
    if nonempty and not value:
        src.fail(path, "must not be empty")
    return value


def expect_str_list(value: Any, path: str, src: Source) -> list[str]:
    """Check that ``value`` is an array of strings."""
    items = expect_list(value, path, src)
    for i, item in enumerate(items):
        expect_str(item, join(path, i), src)
    return list(items)


def expect_number(value: Any, path: str, src: Source, positive: bool = False,
                  nonnegative: bool = False) -> float:
    """Check that ``value`` is a finite number (and > 0 or >= 0 if asked); returns it as float."""
    if not is_number(value):
        src.fail(path, f"expected a number, got {type_name(value)}")
    x = float(value)
    if not math.isfinite(x):
        src.fail(path, "number is not finite (NaN or Infinity are not allowed)")
    if positive and not x > 0.0:
        src.fail(path, f"must be positive, got {value}")
    if nonnegative and not x >= 0.0:
        src.fail(path, f"must not be negative, got {value}")
    return x


def expect_vector(value: Any, path: str, src: Source, length: int | None = None) -> np.ndarray:
    """Check that ``value`` is an array of finite numbers; returns a float array of shape (n,)."""
    items = expect_list(value, path, src, length=length)
    return np.array([expect_number(v, join(path, i), src) for i, v in enumerate(items)], dtype=float)


def expect_matrix(value: Any, path: str, src: Source, rows: int | None = None,
                  cols: int | None = None, min_rows: int = 0) -> np.ndarray:
    """Check that ``value`` is a rectangular array of arrays of finite numbers; returns (rows, cols).

    A ragged array (rows of different lengths) is an error naming the first row that differs.
    """
    items = expect_list(value, path, src, length=rows, min_length=min_rows)
    if not items:
        return np.zeros((0, cols or 0))
    width = cols
    out = []
    for i, row in enumerate(items):
        row_path = join(path, i)
        if not isinstance(row, list):
            src.fail(row_path, f"expected an array, got {type_name(row)}")
        if width is None:
            width = len(row)
        elif len(row) != width:
            src.fail(row_path, f"expected {width} numbers (as in the first row), got {len(row)}"
                     if cols is None else f"expected an array of {width} items, got {len(row)}")
        # Fast path: plain finite numbers.
        if all((type(v) is float or type(v) is int) and math.isfinite(v) for v in row):
            out.append(row)
        else:
            out.append([expect_number(v, join(row_path, j), src) for j, v in enumerate(row)])
    return np.array(out, dtype=float).reshape(len(items), width)


# ---------------------------------------------------------------------------------------------- poses


def pose_from_json(value: Any, file: str | Path, field: str,
                   error: type[InputError] = InputError) -> RigidTransform:
    """Parse a CoBRA pose (4x4 homogeneous transform as nested lists, translation in m).

    Checks: 4 rows of 4 finite numbers, last row ``[0, 0, 0, 1]`` (within 1e-9), rotation part
    orthonormal within :data:`ORTHONORMAL_TOL` (max |RᵀR − I|) with determinant +1. Unless it is orthonormal
    to rounding error already, the rotation is then re-orthonormalized (nearest rotation matrix, via SVD) so
    Drake gets an exact rotation; a pose written by :func:`pose_to_json` reads back bit for bit.

    Raises:
        error: ``error(file, field, reason)`` for anything that is not a rigid transform.
    """
    src = Source(str(file), error)
    m = expect_matrix(value, field, src, rows=4, cols=4)
    far = float(np.max(np.abs(m[:3, 3])))
    if far > MAX_COORDINATE:
        src.fail(field, f"a position coordinate of {far:g} m is beyond {MAX_COORDINATE:g} m: not a work cell "
                        f"(units are m)")
    if np.max(np.abs(m[3] - np.array([0.0, 0.0, 0.0, 1.0]))) > LAST_ROW_TOL:
        src.fail(field, f"not a rigid transform: last row must be [0, 0, 0, 1], got {m[3].tolist()}")
    R = m[:3, :3]
    with np.errstate(over="ignore", invalid="ignore"):
        dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if not dev <= ORTHONORMAL_TOL:  # also catches NaN from overflow
        src.fail(field, f"not a rigid transform: rotation part is not orthonormal "
                        f"(max |R^T R - I| = {dev:.3g} > {ORTHONORMAL_TOL:g})")
    if np.linalg.det(R) < 0.0:
        src.fail(field, "not a rigid transform: rotation part has determinant -1 (a reflection)")
    if dev <= _EXACT_TOL:
        R_exact = R  # already a rotation to rounding error: keep it (writing and reading is lossless)
    else:
        u, _, vt = np.linalg.svd(R)
        R_exact = u @ vt
    try:
        return RigidTransform(RotationMatrix(R_exact), m[:3, 3].copy())
    except (RuntimeError, ValueError) as exc:  # pragma: no cover - checked above
        src.fail(field, f"not a rigid transform: {exc}")


def pose_to_json(X: RigidTransform) -> list[list[float]]:
    """A RigidTransform as a CoBRA pose: 4 rows of 4 floats, last row exactly ``[0, 0, 0, 1]``."""
    m = X.GetAsMatrix4().tolist()
    m[3] = [0.0, 0.0, 0.0, 1.0]
    return m


# ---------------------------------------------------------------------------------------- object fields


@dataclass(frozen=True)
class Fields:
    """The fields of one JSON object ``obj`` at JSON path ``path`` of ``src``, each read and checked in one
    call: ``Fields(obj, path, src).string("ID")`` is ``expect_str(get(obj, "ID", path, src),
    join(path, "ID"), src)``.

    A missing field is an error naming ``path.key`` unless a ``default`` is given (a missing or null field
    then reads as the default, checked like a given value); with ``optional=True`` a missing or null field
    reads as None. The readers here know JSON types only; what a field means is the caller's business.
    """

    obj: dict
    path: str
    src: Source

    @classmethod
    def of(cls, value: Any, path: str, src: Source) -> Fields:
        """The fields of ``value``, which must be a JSON object."""
        return cls(expect_dict(value, path, src), path, src)

    def at(self, key: str | int) -> str:
        """The JSON path of a field (or of an item, for an int)."""
        return join(self.path, key)

    def fail(self, key: str, reason: str) -> NoReturn:
        """Raise the source's error for the field ``key``."""
        self.src.fail(self.at(key), reason)

    def has(self, key: str) -> bool:
        """True if the field is given and not null."""
        return self.obj.get(key) is not None

    def value(self, key: str, default: Any = _MISSING) -> Any:
        """The field's raw value (see :func:`get`)."""
        return get(self.obj, key, self.path, self.src, default)

    def fields(self, key: str) -> Fields:
        """The fields of a required object field."""
        return Fields.of(self.value(key), self.at(key), self.src)

    def array(self, key: str, default: Any = _MISSING, min_length: int = 0, optional: bool = False) -> list | None:
        """An array field (see :func:`expect_list`)."""
        if optional and not self.has(key):
            return None
        return expect_list(self.value(key, default), self.at(key), self.src, min_length=min_length)

    def string(self, key: str, nonempty: bool = False, optional: bool = False) -> str | None:
        """A string field (see :func:`expect_str`)."""
        if optional and not self.has(key):
            return None
        return expect_str(self.value(key), self.at(key), self.src, nonempty=nonempty)

    def strings(self, key: str, optional: bool = False) -> list[str] | None:
        """An array-of-strings field (see :func:`expect_str_list`)."""
        if optional and not self.has(key):
            return None
        return expect_str_list(self.value(key), self.at(key), self.src)

    def number(self, key: str, default: Any = _MISSING, positive: bool = False) -> float:
        """A finite number field as float (see :func:`expect_number`)."""
        return expect_number(self.value(key, default), self.at(key), self.src, positive=positive)

    def vector(self, key: str, default: Any = _MISSING, length: int | None = None) -> np.ndarray:
        """An array-of-numbers field as a float array (see :func:`expect_vector`)."""
        return expect_vector(self.value(key, default), self.at(key), self.src, length=length)

    def pose(self, key: str) -> RigidTransform:
        """A CoBRA pose field as a RigidTransform (see :func:`pose_from_json`)."""
        return pose_from_json(self.value(key), self.src.file, self.at(key), self.src.error)


# ---------------------------------------------------------------------------------------------- writing


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, (bool, int, float, str))


def dumps(value: Any, indent: int = 2) -> str:
    """JSON text with nested objects indented and arrays of scalars kept on one line.

    Numbers are written with ``repr`` (they read back bit for bit). NaN/Infinity raise ValueError.
    """
    def enc(v: Any, level: int) -> str:
        pad = " " * (indent * (level + 1))
        end = " " * (indent * level)
        if isinstance(v, dict):
            if not v:
                return "{}"
            body = ",\n".join(f"{pad}{json.dumps(str(k))}: {enc(x, level + 1)}" for k, x in v.items())
            return "{\n" + body + "\n" + end + "}"
        if isinstance(v, (list, tuple)):
            if all(_is_scalar(x) for x in v):
                return "[" + ", ".join(json.dumps(x, allow_nan=False) for x in v) + "]"
            body = ",\n".join(pad + enc(x, level + 1) for x in v)
            return "[\n" + body + "\n" + end + "]"
        if isinstance(v, np.ndarray):
            return enc(v.tolist(), level)
        if isinstance(v, np.generic):
            return enc(v.item(), level)
        return json.dumps(v, allow_nan=False)

    return enc(value, 0) + "\n"


def write_json_atomic(path: str | Path, value: Any) -> None:
    """Write JSON text (see :func:`dumps`) to ``path`` atomically (``drake_bpo.files.write_atomic``).

    The text is produced before the file is touched, so a value that cannot be encoded leaves no file.
    """
    write_atomic(path, dumps(value))
