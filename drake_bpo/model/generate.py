"""Random base-pose optimization tasks in the CoBRA task format (version "2022"), like the BPO24 sets.

Three kinds, modelled on the BPO24 files (``../shared/bpo24/tasks``):

``simple``
    3 reach goals, 3 cubic obstacles (0.25 m) on the 0.25 m grid {-0.5, ..., 0.5}³ around the world
    origin (never the origin cell), base box ±1 m in x, y, z around the identity, constraints
    ``joint tau``, ``allGoalsFulfilled``, ``joint q``, ``collisionFree``, ``basePlacement``
    (as in ``Whitman2020/with_torque/variable_base_xyz_any_rot/3g_3o``).
``hard``
    the same with 5 goals and 5 obstacles (as in ``.../5g_5o``).
``edge``
    3 goals outside the base box (some coordinate beyond ±1 m), each 0.1–0.2 m from the surface of a
    small structure of 0.25 m cubes on the 0.25 m grid (a wall behind it, a pillar beside it or a
    table under it), 6–12 cubes in all, constraints ``joint q, dq, tau``, ``collisionFree``,
    ``allGoalsFulfilled``, ``basePlacement`` (as in ``base_opt/edge_case``).

Every task is built around a *hidden base*: a base position p_WB (world W, identity rotation) inside the
base box (simple/hard: within :data:`HIDDEN_BASE_HALF`; edge: 0.8–1 m out along one horizontal axis)
from which every goal is within reach by these geometric rules:

- the pedestal (the segment from B up to the reach centre) keeps :data:`BASE_CLEARANCE` from every cube;
- the goal's distance from the reach centre is in :data:`GOAL_SHELL` (edge: :data:`EDGE_SHELL`) × reach;
- the wrist point for the goal's orientation is within :data:`WRIST_MARGIN` of the wrist's reach and
  keeps :data:`ARM_CLEARANCE` from the cubes; the gripper (TCP to wrist point) keeps
  :data:`GRIPPER_CLEARANCE`; the TCP keeps :data:`GOAL_CLEARANCE` from every cube surface;
- edge only: the wrist point is farther from the cubes than the TCP, and the straight line from the
  reach centre to the wrist point keeps :data:`ARM_CLEARANCE`.

This is geometry, not an IK certificate. Measured with ``drake_bpo.pipeline.ik.GoalIK`` on a fixed-base scene at
the hidden base (seeds 0–99, reach of the study robot): pose-only IK solves every goal; collision-free
IK (static torque within limits) solves 98.7 % of simple, 96.8 % of hard and 100 % of edge goals
(the misses are the arm's upper links hitting cubes; the base box offers other bases).

The arm is modelled as a scaled copy of the modrob-gen2 stand-in (``drake_bpo.model.robot``): with ``reach`` R
(the largest TCP distance from the reach centre), the reach centre is ``0.1197 R`` above B on the
vertical J1 axis, and the wrist point (where the axes of J5 and J6 meet, on the tool axis behind the
gripper, fixed in the TCP frame T at ``R · (0, 0, -0.08027)``) reaches at most ``0.9576 R`` from the
reach centre. So a task depends only on ``(kind, seed, reach)``.

The hidden base is written into the header's ``notes`` string (``hiddenBase=[x, y, z]``, with kind,
seed and reach); read it back with :func:`hidden_base` or :func:`generator_info`. As in BPO24, goal
positions of the simple and hard kinds are uniform in the base box (cut to the reach shell of the
hidden base) and goal orientations are uniform rotations; edge goals approach along the line from the
reach centre (tilted up to 25°, any roll).

Everything random comes from ``numpy.random.default_rng(seed)``; the same arguments give the same dict.

Units: m, rad. Frames: W world, B robot base, T TCP, G goal.

Example:
    >>> task = generate_task("simple", 0)
    >>> paths = write_generated("hard", range(3), "out/tasks")
    >>> path = example_task_path("simple_0")   # a bundled example task
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from drake_bpo.model.jsonio import dumps
from drake_bpo.model.robot import Robot

KINDS: tuple[str, ...] = ("simple", "hard", "edge")
#: Side length of every obstacle cube [m] and spacing of the obstacle grid [m] (BPO24).
CUBE = 0.25
GRID = 0.25
#: Half width of the base box around the identity in x, y, z [m] (BPO24).
BASE_HALF = 1.0
#: Simple/hard: the hidden base is uniform in ±this [m] in x, y, z (inside the base box; 0.5 m makes the
#: goal spread, e.g. the median goal-goal distance 1.3 m, close to BPO24's 1.4 m).
HIDDEN_BASE_HALF = 0.5
#: Smallest distance of a goal's TCP position from every cube surface [m].
GOAL_CLEARANCE = 0.1
#: Smallest distance of the gripper segment (TCP to wrist point) from every cube surface [m].
GRIPPER_CLEARANCE = 0.04
#: Smallest distance of the wrist point, and (edge) of the straight line from the reach centre to it,
#: from every cube surface [m] (the arm's links are 0.05–0.065 m thick).
ARM_CLEARANCE = 0.07
#: Smallest distance of the hidden base's pedestal (B to the reach centre) from every cube [m].
BASE_CLEARANCE = 0.15
#: Goal distance from the reach centre, as fractions of the reach (simple, hard).
GOAL_SHELL = (0.4, 0.85)
#: The same for edge goals, which also must lie outside the base box.
EDGE_SHELL = (0.4, 0.8)
#: Distance of an edge goal from its nearest cube surface [m].
EDGE_NEAR = (0.1, 0.2)
#: Smallest distance between two goals [m] (edge: between two goals' structures' anchors).
GOAL_GAP = 0.2
EDGE_GOAL_GAP = 0.6
#: The arm as a scaled modrob-gen2 stand-in: fractions of the reach R (see the module docstring).
CENTER_HEIGHT_FRAC = 0.1197
WRIST_REACH_FRAC = 0.9576
WRIST_IN_TCP_FRAC = (0.0, 0.0, -0.08027)
#: A goal's wrist point stays within this fraction of the wrist reach (pose-only IK found a solution
#: for ~99 % of goals at 0.95; the misses had their wrist point beyond 0.93 of the wrist reach).
WRIST_MARGIN = 0.9
#: Rotation tolerance of a goal [rad] as written in the BPO24 simple tasks (0.5°).
THETA_TOLERANCE = 0.008726646259971549
#: Date written into every generated header (fixed, so that the output is reproducible).
GENERATOR_DATE = "2025-01-01"

_COUNTS = {"simple": (3, 3), "hard": (5, 5), "edge": (3, None)}
_MAX_ATTEMPTS = 200


# ------------------------------------------------------------------------------------ geometry helpers


def box_distance(points: np.ndarray, centers: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """Signed distances [m] from points to axis-aligned boxes (negative inside).

    Args:
        points: (n, 3) or (3,) positions in W [m].
        centers: (m, 3) box centres in W [m].
        halves: (m, 3) half side lengths [m].

    Returns:
        (n, m) distances (or (m,) for a single point).
    """
    p = np.atleast_2d(np.asarray(points, float))[:, None, :]
    d = np.abs(p - np.asarray(centers, float)[None]) - np.asarray(halves, float)[None]
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    inside = np.minimum(d.max(axis=-1), 0.0)
    out = outside + inside
    return out[0] if np.ndim(points) == 1 else out


def segment_points(a: np.ndarray, b: np.ndarray, step: float = 0.01) -> np.ndarray:
    """Points from a to b (both included) at most ``step`` [m] apart, shape (k, 3)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    k = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    return a + np.linspace(0.0, 1.0, k)[:, None] * (b - a)


def clearance(points: np.ndarray, centers: np.ndarray, halves: np.ndarray) -> float:
    """Smallest signed distance [m] of any point to any box; ``inf`` without boxes."""
    if len(centers) == 0:
        return math.inf
    return float(np.min(box_distance(np.atleast_2d(points), centers, halves)))


def uniform_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation matrix drawn uniformly from SO(3) (normalized Gaussian quaternion)."""
    w, x, y, z = _unit(rng.normal(size=4))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    k = _unit(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _unit(v: np.ndarray) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def frame_with_z(z: np.ndarray) -> np.ndarray:
    """Some rotation matrix whose third column is the unit vector ``z``."""
    z = _unit(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = _unit(np.cross(helper, z))
    return np.column_stack([x, np.cross(z, x), z])


# ------------------------------------------------------------------------------------------ the arm


@dataclass(frozen=True)
class ArmModel:
    """What the generator assumes about the arm, all in B at the identity base rotation [m].

    Attributes:
        reach: largest TCP distance from the reach centre.
        center_height: height of the reach centre above B on the vertical J1 axis.
        wrist_reach: largest distance of the wrist point (where the last two axes meet) from the reach
            centre.
        p_TW: the wrist point in the TCP frame T.
    """

    reach: float
    center_height: float
    wrist_reach: float
    p_TW: np.ndarray

    @classmethod
    def scaled(cls, reach: float) -> "ArmModel":
        """The modrob-gen2 stand-in's proportions scaled to ``reach`` [m]."""
        return cls(reach, CENTER_HEIGHT_FRAC * reach, WRIST_REACH_FRAC * reach,
                   reach * np.asarray(WRIST_IN_TCP_FRAC, float))

    def center(self, p_WB: np.ndarray) -> np.ndarray:
        """The reach centre in W for a base at p_WB with identity rotation [m]."""
        return np.asarray(p_WB, float) + np.array([0.0, 0.0, self.center_height])


@cache
def default_reach() -> float:
    """``Robot().reach.tcp_from_center`` of the study's module order [m], computed once."""
    return float(Robot().reach.tcp_from_center)


# ---------------------------------------------------------------------------------------- the scene


@dataclass
class _Scene:
    """Obstacle cubes (centres in W), the hidden base and the goals (4x4 X_WG) under construction."""

    centers: np.ndarray
    base: np.ndarray
    goals: list[np.ndarray]

    @property
    def halves(self) -> np.ndarray:
        return np.full((len(self.centers), 3), CUBE / 2)


def _pedestal_clear(p_WB: np.ndarray, centers: np.ndarray, arm: ArmModel) -> bool:
    pts = segment_points(p_WB, arm.center(p_WB))
    return clearance(pts, centers, np.full((len(centers), 3), CUBE / 2)) >= BASE_CLEARANCE


def _goal_ok(p: np.ndarray, R: np.ndarray, scene: _Scene, arm: ArmModel, shell: tuple[float, float],
             gap: float) -> bool:
    """The geometric reachability and clearance rules for one goal pose (p [m], R) in W."""
    c = arm.center(scene.base)
    dist = np.linalg.norm(p - c)
    if not shell[0] * arm.reach <= dist <= shell[1] * arm.reach:
        return False
    # Not under the robot's own pedestal.
    if p[2] < scene.base[2] + arm.center_height and np.linalg.norm(p[:2] - scene.base[:2]) < 0.3:
        return False
    p_w = p + R @ arm.p_TW
    if np.linalg.norm(p_w - c) > WRIST_MARGIN * arm.wrist_reach:
        return False
    halves = scene.halves
    if clearance(p, scene.centers, halves) < GOAL_CLEARANCE:
        return False
    if clearance(segment_points(p, p_w), scene.centers, halves) < GRIPPER_CLEARANCE:
        return False
    if clearance(p_w, scene.centers, halves) < ARM_CLEARANCE:
        return False
    return all(np.linalg.norm(p - G[:3, 3]) >= gap for G in scene.goals)


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, p
    return X


def _cluttered(rng: np.random.Generator, n_goals: int, n_obstacles: int, arm: ArmModel) -> _Scene | None:
    """Simple/hard: grid cubes around the origin, goals uniform in the base box ∩ the reach shell."""
    ticks = GRID * np.arange(-2, 3)
    cells = np.array([(x, y, z) for x in ticks for y in ticks for z in ticks if (x, y, z) != (0, 0, 0)])
    centers = cells[np.sort(rng.choice(len(cells), n_obstacles, replace=False))]
    for _ in range(100):
        base = rng.uniform(-HIDDEN_BASE_HALF, HIDDEN_BASE_HALF, 3)
        if _pedestal_clear(base, centers, arm):
            break
    else:
        return None
    scene = _Scene(centers, base, [])
    for _ in range(n_goals):
        for _ in range(2000):
            p = rng.uniform(-BASE_HALF, BASE_HALF, 3)
            R = uniform_rotation(rng)
            if _goal_ok(p, R, scene, arm, GOAL_SHELL, GOAL_GAP):
                scene.goals.append(_pose(R, p))
                break
        else:
            return None
    return scene


_HORIZONTAL = [np.array(v, float) for v in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))]
_UP = np.array([0.0, 0.0, 1.0])


def _structure(rng: np.random.Generator, anchor: np.ndarray, out: np.ndarray) -> list[np.ndarray]:
    """2–4 grid cubes next to the grid point ``anchor``: a wall behind it (along ``out``, away from the
    robot), a pillar beside it, or a table under it. The anchor cell itself stays free."""
    side = np.cross(_UP, out) * rng.choice([-1.0, 1.0])
    kind = rng.choice(["wall", "pillar", "table"])
    if kind == "wall":
        first, u, v = anchor + GRID * out, side, _UP
    elif kind == "pillar":
        first, u, v = anchor + GRID * side, _UP, out
    else:
        first, u, v = anchor - GRID * _UP, out, side
    # A table never reaches towards the robot (it would block the forearm under the goal).
    rows = (0, 1) if kind == "table" else (-1, 0, 1)
    offsets = [(i, j) for i in rows for j in (-1, 0, 1) if (i, j) != (0, 0)]
    n_more = int(rng.integers(1, 4))
    picks = rng.choice(len(offsets), n_more, replace=False)
    cells = [first] + [first + GRID * (offsets[k][0] * u + offsets[k][1] * v) for k in sorted(picks)]
    return [np.round(c / GRID) * GRID for c in cells]


def _edge(rng: np.random.Generator, n_goals: int, arm: ArmModel) -> _Scene | None:
    """Edge: a base near one side of the box, goals beyond that side, each at a small cube structure."""
    axis = int(rng.integers(2))
    sign = float(rng.choice([-1.0, 1.0]))
    base = np.empty(3)
    base[axis] = sign * rng.uniform(0.8, BASE_HALF)
    base[1 - axis] = rng.uniform(-0.75, 0.75)
    base[2] = rng.uniform(-0.5, 0.5)
    c = arm.center(base)
    scene = _Scene(np.zeros((0, 3)), base, [])
    anchors: list[np.ndarray] = []
    lo, hi = EDGE_SHELL[0] * arm.reach, EDGE_SHELL[1] * arm.reach
    for _ in range(n_goals):
        for _ in range(2000):
            q = c + rng.uniform(-hi, hi, 3)
            anchor = np.round(q / GRID) * GRID
            if sign * anchor[axis] < BASE_HALF + 0.2 or abs(anchor[2] - c[2]) > 0.6:
                continue
            if not lo + 0.05 <= np.linalg.norm(anchor - c) <= hi - 0.05:
                continue
            if any(np.linalg.norm(anchor - a) < EDGE_GOAL_GAP for a in anchors):
                continue
            radial = anchor - c
            out = max(_HORIZONTAL, key=lambda e: float(e @ radial))
            cubes = _structure(rng, anchor, out)
            centers = np.vstack([scene.centers, cubes])
            centers = np.unique(np.round(centers / GRID).astype(int), axis=0) * GRID
            p = anchor + rng.uniform(-0.02, 0.02, 3)
            approach = axis_angle(rng.normal(size=3), rng.uniform(0.0, math.radians(25.0))) @ _unit(radial)
            R = frame_with_z(approach) @ axis_angle(np.array([0.0, 0.0, 1.0]), rng.uniform(-math.pi, math.pi))
            trial = _Scene(centers, base, scene.goals)
            if not _goal_ok(p, R, trial, arm, EDGE_SHELL, 0.0):
                continue
            near = clearance(p, centers, trial.halves)
            if not EDGE_NEAR[0] <= near <= EDGE_NEAR[1]:
                continue
            # The wrist point lies on the far side of the TCP from the structure, so the arm stays clear.
            if clearance(p + R @ arm.p_TW, centers, trial.halves) < near + 0.05:
                continue
            # Earlier goals must keep their clearance from the new cubes, the pedestal its own, and the
            # straight line from the reach centre to each goal's wrist point must pass the cubes.
            if any(clearance(G[:3, 3], centers, trial.halves) < GOAL_CLEARANCE for G in scene.goals):
                continue
            if not _pedestal_clear(base, centers, arm):
                continue
            goals = scene.goals + [_pose(R, p)]
            wrists = [G[:3, 3] + G[:3, :3] @ arm.p_TW for G in goals]
            if any(clearance(segment_points(c, w), centers, trial.halves) < ARM_CLEARANCE for w in wrists):
                continue
            scene = _Scene(centers, base, goals)
            anchors.append(anchor)
            break
        else:
            return None
    return scene


# ------------------------------------------------------------------------------------------ the task


def _matrix(X: np.ndarray) -> list[list[float]]:
    rows = [[float(v) for v in row] for row in X[:3]]
    return rows + [[0.0, 0.0, 0.0, 1.0]]


def _fmt(v: np.ndarray) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def generate_task(kind: str, seed: int, *, reach: float | None = None, task_id: str | None = None,
                  goals: int | None = None) -> dict:
    """A random task as a CoBRA task dict (version "2022"), ready for ``json.dump``.

    Args:
        kind: 'simple' (3 goals, 3 cubes), 'hard' (5 goals, 5 cubes) or 'edge' (3 goals outside the
            base box near 6–12 cubes); see the module docstring.
        seed: seed of ``numpy.random.default_rng``; the same arguments give an identical dict.
        reach: the arm's largest TCP distance from its reach centre [m]; defaults to
            ``drake_bpo.model.robot.Robot().reach.tcp_from_center`` (computed once per process).
        task_id: ``header.ID``; defaults to ``drake_bpo/generated/<kind>/<seed>``.
        goals: the number of goals instead of the kind's (3 or 5), e.g. to measure how the solver's cost
            grows with it.

    Returns:
        The task dict. ``header.notes`` holds the hidden base position (see :func:`hidden_base`).

    Raises:
        ValueError: for an unknown kind, a negative seed or a non-positive reach.
        RuntimeError: when the rules leave no room (edge tasks with a reach below ~0.7 m).
    """
    if kind not in KINDS:
        raise ValueError(f"unknown task kind {kind!r}; choose one of {list(KINDS)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    reach = default_reach() if reach is None else float(reach)
    if not math.isfinite(reach) or reach <= 0:
        raise ValueError(f"reach must be a positive length in m, got {reach!r}")
    arm = ArmModel.scaled(reach)
    rng = np.random.default_rng(int(seed))
    n_goals, n_obstacles = _COUNTS[kind]
    if goals is not None:
        if isinstance(goals, bool) or not isinstance(goals, (int, np.integer)) or goals < 1:
            raise ValueError(f"goals must be a positive integer, got {goals!r}")
        n_goals = int(goals)
    for _ in range(_MAX_ATTEMPTS):
        scene = _edge(rng, n_goals, arm) if kind == "edge" else _cluttered(rng, n_goals, n_obstacles, arm)
        if scene is not None:
            break
    else:  # pragma: no cover - seen only for edge tasks with a reach below ~0.7 m
        raise RuntimeError(f"no {kind} task found for seed {seed} and reach {reach} m "
                           f"(edge goals lie beyond 1.2 m, so the reach must be ~0.7 m or more)")
    return _task_dict(kind, int(seed), reach, scene, task_id or f"drake_bpo/generated/{kind}/{int(seed)}")


def _task_dict(kind: str, seed: int, reach: float, scene: _Scene, task_id: str) -> dict:
    n_goals, n_obs = len(scene.goals), len(scene.centers)
    if kind == "edge":
        constraints: list[dict[str, Any]] = [
            {"type": "joint", "parts": ["q", "dq", "tau"]},
            {"type": "collisionFree"},
            {"type": "allGoalsFulfilled"},
        ]
    else:
        constraints = [
            {"type": "joint", "parts": ["tau"]},
            {"type": "allGoalsFulfilled"},
            {"type": "joint", "parts": ["q"]},
            {"type": "collisionFree"},
        ]
    constraints.append({
        "type": "basePlacement",
        "pose": {
            "nominal": _matrix(np.eye(4)),
            "toleranceProjection": ["x", "y", "z"],
            "tolerance": [[-BASE_HALF, BASE_HALF]] * 3,
        },
    })
    obstacles = [{
        "ID": f"obstacle-{i}",
        "name": None,
        "collision": [{
            "type": "box",
            "parameters": {"x": CUBE, "y": CUBE, "z": CUBE},
            "pose": _matrix(_pose(np.eye(3), c)),
        }],
    } for i, c in enumerate(scene.centers)]
    goals = [{
        "ID": f"goal-{i}",
        "type": "reach",
        "constraints": [],
        "goalPose": {
            "nominal": _matrix(G),
            "toleranceProjection": ["x", "y", "z", "Theta_R"],
            "tolerance": [[-0.001, 0.001], [-0.001, 0.001], [-0.001, 0.001], [0, THETA_TOLERANCE]],
        },
    } for i, G in enumerate(scene.goals)]
    tags = [f"{n_goals} goals", f"{n_obs} obstacles", "static torque", "Flexible base xyz",
            "Any base rotation", kind, "drake_bpo generated"]
    notes = (f"drake_bpo generator: kind={kind} seed={seed} reach={reach!r} m; "
             f"hiddenBase={_fmt(scene.base)} (base position in world W [m], identity rotation) "
             f"reaches every goal by the generator's geometric rules")
    header = {
        "ID": task_id,
        "version": "2022",
        "taskName": f"drake_bpo generated {kind} task, seed {seed}",
        "tags": tags,
        "date": GENERATOR_DATE,
        "timeStepSize": 0.01,
        "gravity": [0.0, 0.0, -9.81],
        "author": [f"drake_bpo generator seed {seed}"],
        "email": [""],
        "affiliation": [""],
        "notes": notes,
    }
    return {"header": header, "frames": {}, "constraints": constraints, "obstacles": obstacles,
            "goals": goals}


_NOTES = re.compile(r"kind=(?P<kind>\w+) seed=(?P<seed>\d+) reach=(?P<reach>[-+0-9.eE]+) m; "
                    r"hiddenBase=\[(?P<base>[^\]]*)\]")


@dataclass(frozen=True)
class GeneratorInfo:
    """What a generated task's ``header.notes`` records: kind, seed, reach [m] and the hidden base
    position p_WB in world W [m] (identity rotation)."""

    kind: str
    seed: int
    reach: float
    base: np.ndarray


def generator_info(task: dict | str | Path) -> GeneratorInfo:
    """Parse ``header.notes`` of a generated task (a dict or a JSON file path).

    Raises:
        ValueError: when the task has no generator notes.
    """
    if not isinstance(task, dict):
        task = json.loads(Path(task).read_text())
    notes = task.get("header", {}).get("notes", "")
    m = _NOTES.search(notes if isinstance(notes, str) else "")
    if m is None:
        raise ValueError("the task's header.notes has no drake_bpo generator record")
    base = np.array([float(v) for v in m["base"].split(",")])
    return GeneratorInfo(m["kind"], int(m["seed"]), float(m["reach"]), base)


def hidden_base(task: dict | str | Path) -> np.ndarray:
    """The hidden base position p_WB [m] (world W, identity rotation) of a generated task."""
    return generator_info(task).base


def task_json(task: dict) -> str:
    """The JSON text of a task dict: 2-space indent, arrays of numbers on one line (``jsonio.dumps``)."""
    return dumps(task, indent=2)


def write_generated(kind: str, seeds: Iterable[int], out_dir: str | Path, *,
                    reach: float | None = None) -> list[Path]:
    """Generate one task per seed and write it to ``<out_dir>/<kind>_<seed>.json``.

    Returns:
        The written paths, in the order of ``seeds``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for seed in seeds:
        path = out / f"{kind}_{int(seed)}.json"
        path.write_text(task_json(generate_task(kind, int(seed), reach=reach)), encoding="utf-8")
        paths.append(path)
    return paths


# ------------------------------------------------------------------------------------ bundled tasks


def _examples_dir():
    return resources.files("drake_bpo.data") / "tasks"


def list_example_tasks() -> list[str]:
    """Names of the bundled example tasks (``simple_0``, ...), sorted."""
    return sorted(p.name[:-5] for p in _examples_dir().iterdir() if p.name.endswith(".json"))


def example_task_path(name: str = "simple_0") -> Path:
    """Path of a bundled example task, e.g. ``example_task_path("hard_0")``.

    Raises:
        FileNotFoundError: naming the available examples when ``name`` is not one of them.
    """
    path = _examples_dir() / f"{name}.json"
    if not path.is_file():
        raise FileNotFoundError(f"no bundled example task {name!r}; available: {list_example_tasks()}")
    return Path(str(path))
