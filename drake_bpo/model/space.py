"""Base-pose parameter spaces: ``xyz`` (the study's Eq. 4) and ``xyz_rotvec`` (Eq. 5).

- ``xyz``: the base position p_WB [m] inside the task's basePlacement box; rotation nominal.
- ``xyz_rotvec``: position plus an axis-angle vector r [rad] (rotation angle |r| about r/|r|) applied to
  the nominal rotation, R_WB = R_W_nominal · exp(r); each element of r limited to [-π, π].

Parameters are plain numpy vectors; optimizers see only the vector and the bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from drake_bpo.model.task import Task

SPACES = ("xyz", "xyz_rotvec")


def rotvec_to_rotation(r: np.ndarray) -> RotationMatrix:
    """Axis-angle vector [rad] to a rotation matrix."""
    r = np.asarray(r, float)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return RotationMatrix()
    return RotationMatrix(AngleAxis(angle, r / angle))


def rotation_to_rotvec(R: RotationMatrix) -> np.ndarray:
    """Rotation matrix to an axis-angle vector [rad] with angle in [0, π]."""
    aa = R.ToAngleAxis()
    return aa.axis() * aa.angle()


def pose_from_xyz_rotvec(values) -> RigidTransform:
    """A pose from x y z [m] and optionally rx ry rz (axis-angle, rad)."""
    v = np.asarray(values, float)
    R = rotvec_to_rotation(v[3:6]) if v.size >= 6 else RotationMatrix()
    return RigidTransform(R, v[:3])


@dataclass(frozen=True)
class Space:
    """A parameter space over a task's base placement.

    Attributes:
        name: 'xyz' or 'xyz_rotvec'.
        lower, upper: parameter bounds (m for positions, rad for the axis-angle elements).
        X_W_nominal: the nominal base pose of the task (its rotation is kept in 'xyz').
    """

    name: str
    lower: np.ndarray
    upper: np.ndarray
    X_W_nominal: RigidTransform

    @property
    def dim(self) -> int:
        return len(self.lower)

    def clip(self, params: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(params, float), self.lower, self.upper)

    def to_pose(self, params: np.ndarray) -> RigidTransform:
        """X_WB for a parameter vector (clipped into the bounds first)."""
        p = self.clip(params)
        R = self.X_W_nominal.rotation()
        if self.name == "xyz_rotvec":
            R = R @ rotvec_to_rotation(p[3:6])
        return RigidTransform(R, p[:3])

    def from_pose(self, X_WB: RigidTransform) -> np.ndarray:
        """The parameters of a pose (the rotation is dropped in 'xyz')."""
        p = X_WB.translation()
        if self.name == "xyz":
            return self.clip(p)
        r = rotation_to_rotvec(self.X_W_nominal.rotation().inverse() @ X_WB.rotation())
        return self.clip(np.concatenate([p, r]))

    def nominal(self) -> np.ndarray:
        """The task's nominal base pose as parameters (the dummy optimizer's answer)."""
        return self.from_pose(self.X_W_nominal)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform over the parameter box."""
        return rng.uniform(self.lower, self.upper)


def make_space(name: str, task: Task) -> Space:
    """The parameter space ``name`` ('xyz' or 'xyz_rotvec') of a task's basePlacement box."""
    if name not in SPACES:
        raise ValueError(f"unknown space {name!r}; choose one of {SPACES}")
    lo, hi = task.base.position_bounds()
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if name == "xyz_rotvec":
        lo = np.concatenate([lo, np.full(3, -math.pi)])
        hi = np.concatenate([hi, np.full(3, math.pi)])
    return Space(name, lo, hi, task.base.X_W_nominal)
