"""Closed-form inverse kinematics of a 6R arm: every posture of a TCP pose in microseconds.

`eaik <https://github.com/OstermeierTUM/EAIK>`_ ("EAIK: A Toolbox for Efficient Analytical Inverse
Kinematics by Subproblem Decomposition", Ostermeier, Külz, Althoff) decomposes the IK of an arm given by
its joint axes ``H`` and the offsets ``P`` between them at q = 0 (the product-of-exponentials
convention) into geometric subproblems, when the arm's axes allow one: three parallel inner axes (the
bundled modular robot, UR arms), a spherical wrist (Kinova's Jaco 2), and others. :func:`closed_form`
reads ``H`` and ``P`` off the robot in a Drake plant and says which family eaik found, or that it found
none; the solver then keeps Drake's InverseKinematics (``drake_bpo.pipeline.ik``).

Traps, each handled here (measured on the bundled robot):

- **Anti-parallel axes.** With an axis anti-parallel to an earlier one (the bundled robot's J3, J4 and
  J6 against J2), every returned solution was wrong. Such an axis is turned to the earlier one's sense
  and its joint value negated back (:attr:`ClosedFormArm.signs`).
- **Noise in the axes.** Axes read from a URDF carry ~1e-12 of noise from its ``rpy`` angles, and eaik
  then finds no family; ``H`` and ``P`` are rounded to 1e-9 first.
- **Least-squares answers.** Near singularities some returned solutions only approximate the pose; no
  posture is used before forward kinematics confirms it (``drake_bpo.pipeline.ik.GoalIK.postures``).

Frames: B the robot's base frame, T its TCP. Units: m, rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant

from drake_bpo.model.robot import RobotInPlant

#: Axes and offsets are rounded to this [unit vector components, m] before eaik sees them.
ROUNDING = 1e-9

#: What :func:`ik_kind` says of an arm without a closed form.
NUMERICAL = "numerical (Drake InverseKinematics with SNOPT from fixed starts and posture flips)"


@dataclass(frozen=True)
class ClosedFormArm:
    """The closed-form IK of one arm (see the module doc).

    Attributes:
        family: eaik's name of the arm's kinematic family, e.g. ``"6R-THREE_INNER_PARALLEL"``.
        signs: per joint, +1, or -1 where the joint's axis was turned to an earlier axis's sense: the
            arm's joint value is ``signs * `` eaik's.
        R_T0: the TCP's orientation in B at q = 0 (eaik's TCP frame is parallel to B there).
    """

    family: str
    signs: np.ndarray
    R_T0: np.ndarray
    _robot: Any

    def candidates(self, X_BT: RigidTransform) -> np.ndarray:
        """Every joint vector [rad] eaik returns for the TCP pose X_BT (in B), shape (k, 6), each joint in
        (-π, π]. Not yet checked: near a singularity some only approximate the pose."""
        M = X_BT.GetAsMatrix4()
        M[:3, :3] = M[:3, :3] @ self.R_T0.T
        Q = np.asarray(self._robot.calculate_IK(M).Q, float).reshape(-1, len(self.signs))
        return Q * self.signs


def _axes_and_offsets(plant: MultibodyPlant, parts: RobotInPlant, context) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H (n, 3), P (n + 1, 3), R_BT at q = 0): the joint axes and the offsets from B's origin to J1,
    between consecutive joints and from Jn to T, in B, at q = 0 (``context``: the plant's, whose arm
    positions this sets to 0)."""
    q = plant.GetPositions(context)
    q[parts.position_indices()] = 0.0
    plant.SetPositions(context, q)
    X_WB = parts.base_frame.CalcPoseInWorld(context)
    X_BW = X_WB.inverse()
    axes, origins = [], []
    for j in parts.joints:
        X_BJ = X_BW @ j.frame_on_child().CalcPoseInWorld(context)
        u = X_BJ.rotation() @ np.asarray(j.revolute_axis(), float)
        axes.append(u / np.linalg.norm(u))
        origins.append(X_BJ.translation())
    X_BT = X_BW @ parts.tcp_frame.CalcPoseInWorld(context)
    points = np.vstack([np.zeros(3), *origins, X_BT.translation()])
    return np.array(axes), np.diff(points, axis=0), X_BT.rotation().matrix()


def _round(x: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(x, float) / ROUNDING) * ROUNDING + 0.0


def closed_form(plant: MultibodyPlant, parts: RobotInPlant, context) -> ClosedFormArm | None:
    """The closed-form IK of the arm in ``plant`` (finalized; ``context`` its context, whose arm
    positions are set to 0), or None when the arm has no closed form: not 6 revolute joints, eaik not
    installed, or no decomposition eaik knows."""
    if len(parts.joints) != 6:
        return None
    try:
        from eaik.pybindings import EAIK
    except ImportError:  # eaik is a dependency; without it the numerical IK still works
        return None
    H, P, R_T0 = _axes_and_offsets(plant, parts, context)
    H = _round(H)
    H /= np.linalg.norm(H, axis=1, keepdims=True)
    H = _round(H)
    signs = np.ones(len(H))
    for k in range(1, len(H)):
        if any(abs(H[k] @ H[j] + 1.0) < ROUNDING for j in range(k)):
            signs[k] = -1.0
    H = H * signs[:, None] + 0.0
    robot = EAIK.Robot(H.T, _round(P).T, np.eye(3), [], True)
    if not robot.has_known_decomposition():
        return None
    return ClosedFormArm(str(robot.get_kinematic_family()), signs, R_T0, robot)


def ik_kind(arm: ClosedFormArm | None) -> str:
    """One line on the IK an arm gets: closed form (with eaik's family) or numerical."""
    if arm is None:
        return NUMERICAL
    return f"closed form (eaik, family {arm.family}), every posture of a goal exact and checked by forward kinematics"
