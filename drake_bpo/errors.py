"""The project's own exception types.

Everything that reaches a user from an input file or a command-line argument is one of these, with the
file and the field it concerns. Drake's own exceptions are caught at the boundary and re-raised as one
of these; they never reach the user as a traceback.
"""

from __future__ import annotations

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
