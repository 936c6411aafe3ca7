"""Goals of a CoBRA task and the registry of goal types: one parser per type, looked up by name.

The task reader (:mod:`drake_bpo.model.task`) reads what every goal has (``ID``, ``type``, ``returnToGoal``,
goal-local ``constraints``), looks the type up here (:func:`read_goal_type`, which refuses a name that is not
registered) and lets the type's parser read the rest: the goal pose ``X_WG`` (TCP frame G in world W, m) with
its tolerance, the stand-still ``duration`` [s] and the type's own fields. Which types the solver can solve is
known here too: :func:`unsupported_reason` is the one place that refuses the others
(:meth:`drake_bpo.model.task.Task.require_supported`, which :class:`drake_bpo.pipeline.solver.TaskSolver` calls, asks it).

How to add a goal type:

1. Write its parser below, a function of the goal's :class:`~drake_bpo.model.jsonio.Fields` that returns
   :class:`GoalFields`: call :meth:`GoalFields.read` (say whether ``goalPose`` and ``duration`` are required;
   when they are not, a given one is still read), then check the type's own fields with the ``Fields``
   readers, which name the file and the field (``goals[3].objectID``) in a :class:`~drake_bpo.errors.TaskError`.
2. Decorate it with ``@register("name")``, in the order the CoBRA format lists the types (the order of
   :func:`goal_type_names` and of the "unknown goal type" message). With ``supported=True`` the solver
   accepts the type; set it only once the solver (and the motion and timing it drives) handles such goals.
3. Add its row to ``GOAL_TYPE_CASES`` in ``tests/test_task.py`` (the first field a bare goal misses, the
   fields that complete it; a test checks that the table covers every registered type). Nothing else needs
   to change: the task reader, :meth:`~drake_bpo.model.task.Task.require_supported` and the solver ask the
   registry, and writing a task back copies the goal's fields as read.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, NamedTuple

from pydrake.math import RigidTransform

from drake_bpo.errors import UnsupportedError
from drake_bpo.model.jsonio import Fields
from drake_bpo.model.tolerance import Tolerance, read_tolerated_pose

__all__ = [
    "GOAL_TYPES", "SUPPORTED_GOAL_TYPES", "Goal", "GoalFields", "GoalType", "register", "goal_type",
    "goal_type_names", "supported_goal_types", "read_goal_type", "unsupported_reason",
]


@dataclass(frozen=True, eq=False)
class Goal:
    """One goal of a task.

    Attributes:
        id: the goal's ``ID`` (unique in the task; the key of a solution's ``goal2time``).
        type: a registered goal type (:func:`goal_type_names`); drake_bpo solves those of
            :func:`supported_goal_types` (``reach``).
        X_WG: nominal end-effector (TCP) pose G in the world frame W; None for goal types without a
            ``goalPose`` (``pause``, ``returnTo``, ``pick``, ...). Always set for ``reach`` and ``at``.
        tolerance: allowed deviation of the TCP from ``X_WG`` (None exactly when ``X_WG`` is None).
        duration: stand-still time [s] (``pause``, ``leave``), else None.
        constraints: goal-local constraints, as raw JSON (drake_bpo does not interpret them).
        raw: the goal's JSON object as read (kept for writing back fields the model does not hold).
    """

    id: str
    type: str
    X_WG: RigidTransform | None
    tolerance: Tolerance | None
    duration: float | None = None
    constraints: tuple[Any, ...] = ()
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    def contains(self, X_WE: RigidTransform, slack: float = 0.0) -> bool:
        """True if the end-effector pose ``X_WE`` fulfils the goal pose within tolerance (+ slack)."""
        if self.X_WG is None or self.tolerance is None:
            raise UnsupportedError(f"goal {self.id!r} of type {self.type!r} has no goal pose")
        return self.tolerance.contains(self.X_WG, X_WE, slack)


class GoalFields(NamedTuple):
    """What a goal type's parser reads into the model: the goal pose ``X_WG`` (G in world W) with its
    tolerance (both None without ``goalPose``) and the ``duration`` [s] (None without)."""

    X_WG: RigidTransform | None
    tolerance: Tolerance | None
    duration: float | None

    @classmethod
    def read(cls, g: Fields, pose: bool = False, duration: bool = False) -> GoalFields:
        """Read ``goalPose`` and ``duration`` (> 0), each required when asked and read when given."""
        X = tol = None
        if pose or g.has("goalPose"):
            X, tol = read_tolerated_pose(g.fields("goalPose"))
        seconds = g.number("duration", positive=True) if duration or g.has("duration") else None
        return cls(X, tol, seconds)


#: A goal type's parser: the goal's fields in, the model's part of them out (raises TaskError).
GoalParser = Callable[[Fields], GoalFields]


@dataclass(frozen=True)
class GoalType:
    """A registered goal type: its CoBRA name, its parser and whether the solver supports it."""

    name: str
    parse: GoalParser
    supported: bool = False


_REGISTRY: dict[str, GoalType] = {}


def register(name: str, supported: bool = False) -> Callable[[GoalParser], GoalParser]:
    """Decorator: register ``parse`` as the parser of goal type ``name`` (see the module doc)."""
    def add(parse: GoalParser) -> GoalParser:
        if name in _REGISTRY:
            raise ValueError(f"goal type {name!r} is registered twice")
        _REGISTRY[name] = GoalType(name, parse, supported)
        return parse
    return add


def goal_type(name: str) -> GoalType:
    """The registered goal type ``name`` (KeyError if there is none)."""
    return _REGISTRY[name]


def goal_type_names() -> tuple[str, ...]:
    """The registered goal types, in the CoBRA format's order."""
    return tuple(_REGISTRY)


def supported_goal_types() -> frozenset[str]:
    """The goal types the solver supports."""
    return frozenset(name for name, t in _REGISTRY.items() if t.supported)


def read_goal_type(g: Fields) -> GoalType:
    """The goal's ``type``, looked up in the registry (TaskError for a name the format does not define)."""
    name = g.string("type")
    if name not in _REGISTRY:
        g.fail("type", f"unknown goal type {name!r} (the format defines {', '.join(_REGISTRY)})")
    return _REGISTRY[name]


def unsupported_reason(name: str) -> str | None:
    """Why the solver refuses goals of type ``name``, or None if it supports them."""
    t = _REGISTRY.get(name)
    if t is not None and t.supported:
        return None
    return f"goal type {name!r} is not supported yet"


# ------------------------------------------------------------------------------------ the goal types


@register("at")
def _at(g: Fields) -> GoalFields:
    """``at``: the ``goalPose`` is required."""
    return GoalFields.read(g, pose=True)


@register("reach", supported=True)
def _reach(g: Fields) -> GoalFields:
    """``reach``: the ``goalPose`` is required; the one type the solver supports."""
    return GoalFields.read(g, pose=True)


@register("returnTo")
def _return_to(g: Fields) -> GoalFields:
    """``returnTo``: nothing of its own is required (``returnToGoal`` is checked for every goal by the task reader)."""
    return GoalFields.read(g)


@register("pause")
def _pause(g: Fields) -> GoalFields:
    """``pause``: the ``duration`` [s] is required."""
    return GoalFields.read(g, duration=True)


@register("pick")
def _pick(g: Fields) -> GoalFields:
    """``pick``: the ``objectID`` is required."""
    fields = GoalFields.read(g)
    g.string("objectID", nonempty=True)
    return fields


@register("place")
def _place(g: Fields) -> GoalFields:
    """``place``: the ``goalPose`` and the ``objectID`` are required."""
    fields = GoalFields.read(g, pose=True)
    g.string("objectID", nonempty=True)
    return fields


@register("follow")
def _follow(g: Fields) -> GoalFields:
    """``follow``: a ``trajectory`` object with a ``pose`` array is required."""
    fields = GoalFields.read(g)
    g.fields("trajectory").array("pose")
    return fields


@register("leave")
def _leave(g: Fields) -> GoalFields:
    """``leave``: the ``duration`` [s] and an ``occupiedSpace`` of at least one item are required."""
    fields = GoalFields.read(g, duration=True)
    g.array("occupiedSpace", min_length=1)
    return fields


@register("cover")
def _cover(g: Fields) -> GoalFields:
    """``cover``: a ``volume`` and a ``tool`` are required (not checked further)."""
    fields = GoalFields.read(g)
    g.value("volume")
    g.value("tool")
    return fields


#: The goal types registered above (the CoBRA format defines these); all of them load.
GOAL_TYPES = goal_type_names()
#: Goal types drake_bpo can solve.
SUPPORTED_GOAL_TYPES = supported_goal_types()
