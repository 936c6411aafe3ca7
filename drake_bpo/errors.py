"""The project's own exception types.

Everything that reaches a user from an input file or a command-line argument is one of these, with the
file and the field it concerns. Drake's own exceptions are caught at the boundary and re-raised as one
of these; they never reach the user as a traceback.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path


class DrakeBpoError(Exception):
    """Base class of every error drake_bpo raises on purpose."""


class InputError(DrakeBpoError, ValueError):
    """Bad input in a file: names the file and the field (a JSON path such as ``goals[2].goalPose``).

    Attributes:
        file: the file that holds the bad input (or a description such as ``"<string>"``).
        field: where in the file, as a dotted/indexed path; empty when the whole file is concerned.
        reason: what is wrong, in words.
    """

    def __init__(self, file: str | Path, field: str, reason: str):
        self.file = str(file)
        self.field = field
        self.reason = reason
        where = f"{self.file}: {field}" if field else self.file
        super().__init__(f"{where}: {reason}")


class TaskError(InputError):
    """A CoBRA task file that cannot be loaded."""


class SolutionError(InputError):
    """A CoBRA solution file that cannot be loaded or written."""


class RobotError(InputError):
    """A module set or module order that cannot be assembled into a robot."""


class UnsupportedError(DrakeBpoError):
    """Valid input that drake_bpo does not handle yet (for example a goal of type ``at``)."""


def check_ranges(options: object, positive: tuple[str, ...] = (), fractions: tuple[str, ...] = ()) -> None:
    """Raise ValueError unless every number field of the dataclass ``options`` is finite and >= 0
    (``None`` stands for "unset" and passes), the fields ``positive`` name are > 0 and those ``fractions``
    name lie in [0, 1]: the check the solver's option groups run in ``__post_init__``, so that a settings
    file's negative count or zero step size is refused before it can hang or mislead a run. Nested
    dataclasses check themselves."""
    for f in dataclasses.fields(options):  # type: ignore[arg-type]
        values = getattr(options, f.name)
        for v in values if isinstance(values, tuple) else (values,):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            if not math.isfinite(v) or v < 0 or (f.name in positive and v == 0) or (f.name in fractions and v > 1):
                need = "in [0, 1]" if f.name in fractions else "> 0" if f.name in positive else ">= 0"
                raise ValueError(f"{f.name} must be a finite number {need}, but got {v!r}")
