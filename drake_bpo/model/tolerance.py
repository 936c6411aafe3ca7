"""Poses with tolerance: :class:`Tolerance` (intervals on projections of a frame's deviation from a nominal
frame) and the reader of a CoBRA tolerated pose (``{"nominal": ..., "toleranceProjection": ..., "tolerance": ...}``).

Units: lengths in m, angles in rad. ``N`` is the nominal frame, ``A`` the actual frame; ``p_NA`` is A's position
in N, ``R_NA`` its rotation (Drake's monogram notation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.math import RigidTransform

from drake_bpo.model.jsonio import Fields, expect_vector, join

__all__ = ["PROJECTIONS", "Tolerance", "rotation_angle", "read_tolerated_pose"]

#: Tolerance projections drake_bpo evaluates (see :class:`Tolerance`).
PROJECTIONS = ("x", "y", "z", "r_cyl", "r_sph", "Theta_R")
#: Projections the format defines beyond :data:`PROJECTIONS` (rejected with a "not supported" message).
_FORMAT_ONLY_PROJECTIONS = ("theta", "phi", "phi_cyl", "phi_sph", "R", "P", "Y", "Alpha", "Beta",
                            "Gamma", "N_x", "N_y", "N_z", "A", "B", "C", "D")
_POSITION_AXES = ("x", "y", "z")


def rotation_angle(R: np.ndarray) -> float:
    """Rotation angle [rad, in [0, pi]] of a 3x3 rotation matrix, accurate near 0 and near pi."""
    s = 0.5 * math.sqrt((R[2, 1] - R[1, 2]) ** 2 + (R[0, 2] - R[2, 0]) ** 2 + (R[1, 0] - R[0, 1]) ** 2)
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    return math.atan2(s, c)


def _projection_problem(name: Any) -> str | None:
    """Why a projection name cannot be used, or None."""
    if not isinstance(name, str):
        return f"expected a string, got {type(name).__name__}"
    if name in PROJECTIONS:
        return None
    if name in _FORMAT_ONLY_PROJECTIONS:
        return (f"tolerance projection {name!r} is not supported yet "
                f"(supported: {', '.join(PROJECTIONS)})")
    return f"unknown tolerance projection {name!r} (supported: {', '.join(PROJECTIONS)})"


@dataclass(frozen=True, eq=False)
class Tolerance:
    """Allowed deviation of an actual frame A from a nominal frame N, as intervals on projections.

    ``intervals[i] = (lower, upper)`` bounds the value of ``projection[i]``:

    - ``'x'``, ``'y'``, ``'z'``: position of A relative to N, expressed in N's axes, ``p_NA`` [m];
    - ``'r_cyl'``: ``hypot(p_NA.x, p_NA.y)`` [m]; ``'r_sph'``: ``|p_NA|`` [m];
    - ``'Theta_R'``: rotation angle of ``R_NA = R_WNᵀ R_WA`` [rad, in [0, pi]].

    Projections that are not listed are unconstrained (e.g. only ``x, y, z`` leaves the rotation free).
    An empty projection (a CoBRA pose given without tolerance) means the nominal pose exactly.
    """

    projection: tuple[str, ...]
    intervals: np.ndarray

    def __post_init__(self) -> None:
        proj = tuple(self.projection)
        iv = np.array(self.intervals, dtype=float)
        if iv.size == 0:
            iv = iv.reshape(0, 2)
        if iv.ndim != 2 or iv.shape[1] != 2 or iv.shape[0] != len(proj):
            raise ValueError(f"Tolerance: intervals must have shape ({len(proj)}, 2), got {iv.shape}")
        for name in proj:
            problem = _projection_problem(name)
            if problem:
                raise ValueError(f"Tolerance: {problem}")
        if len(set(proj)) != len(proj):
            raise ValueError(f"Tolerance: repeated projection in {proj}")
        if np.isnan(iv).any() or (iv[:, 0] > iv[:, 1]).any():
            raise ValueError(f"Tolerance: intervals must be lower <= upper, got {iv.tolist()}")
        iv.setflags(write=False)
        object.__setattr__(self, "projection", proj)
        object.__setattr__(self, "intervals", iv)

    @classmethod
    def exact(cls) -> Tolerance:
        """The tolerance of a pose given without tolerance: the nominal pose exactly."""
        return cls((), np.zeros((0, 2)))

    @property
    def is_exact(self) -> bool:
        """True when no projection is listed (the nominal pose exactly)."""
        return not self.projection

    def interval(self, name: str) -> tuple[float, float] | None:
        """``(lower, upper)`` of a projection, or None if it is not listed."""
        if name not in self.projection:
            return None
        lo, hi = self.intervals[self.projection.index(name)]
        return float(lo), float(hi)

    def errors(self, X_nominal: RigidTransform, X_actual: RigidTransform) -> dict[str, float]:
        """The value of every listed projection for the actual pose (m or rad; see the class doc)."""
        X_NA = X_nominal.InvertAndCompose(X_actual)
        p = X_NA.translation()
        out: dict[str, float] = {}
        for name in self.projection:
            if name in _POSITION_AXES:
                out[name] = float(p[_POSITION_AXES.index(name)])
            elif name == "r_cyl":
                out[name] = float(math.hypot(p[0], p[1]))
            elif name == "r_sph":
                out[name] = float(np.linalg.norm(p))
            elif name == "Theta_R":
                out[name] = rotation_angle(X_NA.rotation().matrix())
        return out

    def contains(self, X_nominal: RigidTransform, X_actual: RigidTransform, slack: float = 0.0) -> bool:
        """True if every listed projection lies in its interval widened by ``slack`` (in its own unit).

        For an exact tolerance: position distance <= slack [m] and rotation angle <= slack [rad].
        """
        if self.is_exact:
            X_NA = X_nominal.InvertAndCompose(X_actual)
            return bool(np.linalg.norm(X_NA.translation()) <= slack
                        and rotation_angle(X_NA.rotation().matrix()) <= slack)
        errs = self.errors(X_nominal, X_actual)
        for (lo, hi), name in zip(self.intervals, self.projection):
            if not (lo - slack <= errs[name] <= hi + slack):
                return False
        return True

    def position_box(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(lower, upper)`` [m] of the ``x, y, z`` projections in the nominal frame, or None if none
        is listed. Unlisted axes are ``-inf, inf``. Exact: zeros."""
        if self.is_exact:
            return np.zeros(3), np.zeros(3)
        if not any(a in self.projection for a in _POSITION_AXES):
            return None
        lower = np.full(3, -np.inf)
        upper = np.full(3, np.inf)
        for k, axis in enumerate(_POSITION_AXES):
            iv = self.interval(axis)
            if iv is not None:
                lower[k], upper[k] = iv
        return lower, upper

    def nominal_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box ``(lower, upper)`` [m] of all allowed positions ``p_NA`` in the nominal frame,
        from ``x, y, z``, ``r_cyl`` and ``r_sph`` together (``±inf`` where unconstrained)."""
        box = self.position_box()
        lower, upper = (np.full(3, -np.inf), np.full(3, np.inf)) if box is None else box
        lower, upper = lower.copy(), upper.copy()
        radial = self.interval("r_sph")
        if radial is not None:
            lower, upper = np.maximum(lower, -radial[1]), np.minimum(upper, radial[1])
        cyl = self.interval("r_cyl")
        if cyl is not None:
            lower[:2], upper[:2] = np.maximum(lower[:2], -cyl[1]), np.minimum(upper[:2], cyl[1])
        return lower, upper

    def max_angle(self) -> float | None:
        """Upper bound of ``Theta_R`` [rad]; 0 for an exact tolerance; None if rotation is free."""
        if self.is_exact:
            return 0.0
        iv = self.interval("Theta_R")
        return None if iv is None else iv[1]

    def max_distance(self) -> float:
        """An upper bound on ``|p_NA|`` [m] (inf if the position is unbounded); 0 for exact.

        The smallest of: the farthest corner of the ``x, y, z`` box, the ``r_sph`` upper bound, and
        ``hypot(r_cyl upper, farthest z)``.
        """
        if self.is_exact:
            return 0.0
        bounds = [math.inf]
        box = self.position_box()
        far = None
        if box is not None:
            far = np.maximum(np.abs(box[0]), np.abs(box[1]))
            bounds.append(float(np.linalg.norm(far)))
        radial = self.interval("r_sph")
        if radial is not None:
            bounds.append(radial[1])
        cyl = self.interval("r_cyl")
        if cyl is not None and far is not None:
            bounds.append(float(math.hypot(cyl[1], far[2])))
        return min(bounds)

    def to_json(self) -> dict[str, list]:
        """``{"toleranceProjection": [...], "tolerance": [[lower, upper], ...]}``; ``{}`` if exact."""
        if self.is_exact:
            return {}
        return {"toleranceProjection": list(self.projection), "tolerance": self.intervals.tolist()}



def read_tolerated_pose(d: Fields) -> tuple[RigidTransform, Tolerance]:
    """Read a CoBRA tolerated pose: ``nominal`` (a pose, parent frame ``world`` only) and optionally
    ``toleranceProjection`` with ``tolerance`` (one ``[lower, upper]`` interval per projection; tolerance
    frames ``nominal`` only). Without tolerance the pose is exact (:meth:`Tolerance.exact`)."""
    src, path = d.src, d.path
    X = d.pose("nominal")
    parent = d.obj.get("nominalParent")
    if parent is not None and parent != "world":
        d.fail("nominalParent", f"nominal parent frame {parent!r} is not supported (only 'world')")
    has_proj, has_tol = d.has("toleranceProjection"), d.has("tolerance")
    if not has_proj and not has_tol:
        return X, Tolerance.exact()
    if not has_tol:
        d.fail("tolerance", "required field is missing (toleranceProjection is given)")
    if not has_proj:
        d.fail("toleranceProjection", "required field is missing (tolerance is given)")
    proj_path, tol_path = d.at("toleranceProjection"), d.at("tolerance")
    proj = d.array("toleranceProjection")
    tol = d.array("tolerance")
    for i, name in enumerate(proj):
        problem = _projection_problem(name)
        if problem:
            src.fail(join(proj_path, i), problem)
        if name in proj[:i]:
            src.fail(join(proj_path, i), f"projection {name!r} is listed twice")
    if len(tol) != len(proj):
        src.fail(tol_path, f"has {len(tol)} interval(s) but toleranceProjection has {len(proj)} name(s); "
                           "the lengths must match")
    intervals = np.zeros((len(tol), 2))
    for i, item in enumerate(tol):
        lo, hi = expect_vector(item, join(tol_path, i), src, length=2)
        if lo > hi:
            src.fail(join(tol_path, i), f"inverted interval: lower bound {lo:g} > upper bound {hi:g}")
        intervals[i] = lo, hi
    for key in ("toleranceFrame", "frame"):
        frames = d.strings(key, optional=True)
        if frames is None:
            continue
        if len(frames) != len(proj):
            d.fail(key, f"has {len(frames)} item(s) but toleranceProjection has {len(proj)}")
        for i, f in enumerate(frames):
            if f != "nominal":
                src.fail(join(d.at(key), i), f"tolerance frame {f!r} is not supported (only 'nominal')")
    return X, Tolerance(tuple(proj), intervals)
