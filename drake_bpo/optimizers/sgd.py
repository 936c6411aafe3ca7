"""SGD: Adam (Kingma & Ba 2015, Alg. 1) on the base parameters over IK solutions.

Each candidate comes from one local descent, started at a uniformly random base:

1. inner loop: for each goal, at most ``local_ik_iter`` damped-least-squares IK steps from the goal's
   current configuration toward the goal pose, with the base at the current parameters;
2. the pose distance δ = (‖Δp‖ + (0.5/π)·θ) / (1 + 0.5/π) between each reached TCP pose and its goal
   (Δp in m, θ the rotation angle in rad: 5 mm weigh as much as 1.8°), summed over goals, and its
   gradient with respect to the base parameters through Drake's AutoDiffXd;
3. one Adam step on the parameters (clipped into the space after every step).

The descent stops when every goal's IK is within its tolerance, or after ``local_opt_steps`` Adam steps;
its parameters are the candidate that ``ask`` returns and the task solver scores. The next ``ask``
restarts from a new random base: by default the first uniform sample that passes the solver's cheap
reach test (``start_tries``), so that descents start where the goals can be reached.

Everything SGD knows of the robot and the task comes through :class:`drake_bpo.pipeline.kinematics.Kinematics`
(TCP pose and DLS step with its Jacobian, the collision test, the reach test): it never sees the
task solver.

The descent's postures, and a few more DLS postures per goal (``extra_postures``), screen the candidate
(``screen_collisions``): a descent with no collision-free posture for some goal is dropped and the next one
started, since the solver's collision-free IK would most likely fail there. The solver scores a candidate
as it scores any base pose: its cost does not depend on who proposed it (``drake_bpo.pipeline.solver``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.math import RigidTransform, atan2, cos, sin, sqrt

from drake_bpo.pipeline.ik import IKOptions, angular_distance
from drake_bpo.optimizers.base import Optimizer, register
from drake_bpo.optimizers.schema import Param, Tune
from drake_bpo.model.robot import sample_configuration
from drake_bpo.model.space import Space

if TYPE_CHECKING:
    from drake_bpo.pipeline.kinematics import Kinematics
    from drake_bpo.geometry.scene import PlacedScene

W_ROT = 0.5 / math.pi  # m per rad in δ
DISTINCT = IKOptions.distinct  # screen postures are distinct as the solver's IK counts them [rad] modulo 2π


def pose_distance(X_WT: RigidTransform, X_WG: RigidTransform) -> float:
    """δ between two poses: (‖Δp‖ + (0.5/π) θ) / (1 + 0.5/π), Δp in m, θ in rad."""
    dp = np.linalg.norm(X_WT.translation() - X_WG.translation())
    theta = (X_WG.rotation().inverse() @ X_WT.rotation()).ToAngleAxis().angle()
    return float((dp + W_ROT * theta) / (1.0 + W_ROT))


def _ad_sqrt(x):
    return sqrt(x)


def _skew(v):
    return np.array([[0 * v[0], -v[2], v[1]], [v[2], 0 * v[0], -v[0]], [-v[1], v[0], 0 * v[0]]], dtype=object)


def _rotvec_matrix_ad(r) -> np.ndarray:
    """Rodrigues' formula on AutoDiffXd scalars: exp([r]×)."""
    theta2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    K = _skew(r)
    eye = np.eye(3).astype(object) + 0 * r[0]
    if ExtractValue(np.array([theta2]))[0, 0] < 1e-12:
        return eye + K + 0.5 * (K @ K)
    theta = _ad_sqrt(theta2)
    return eye + (sin(theta) / theta) * K + ((1 - cos(theta)) / theta2) * (K @ K)


def delta_and_gradient(space, params: np.ndarray, X_BT: RigidTransform, X_WG: RigidTransform) -> tuple[float, np.ndarray]:
    """δ(X_WB(params) · X_BT, X_WG) and its gradient with respect to the base parameters (AutoDiffXd).

    X_BT is the TCP pose in the base frame at the current joint configuration (held fixed)."""
    p = InitializeAutoDiff(np.asarray(params, float)).ravel()
    R_nom = space.X_W_nominal.rotation().matrix()
    R_WB = R_nom.astype(object) + 0 * p[0]
    if space.name == "xyz_rotvec":
        R_WB = R_nom @ _rotvec_matrix_ad(p[3:6])
    p_WB = p[:3]
    R_BT, p_BT = X_BT.rotation().matrix(), X_BT.translation()
    p_WT = p_WB + R_WB @ p_BT
    R_WT = R_WB @ R_BT
    dp = p_WT - X_WG.translation()
    dist = _ad_sqrt(dp[0] * dp[0] + dp[1] * dp[1] + dp[2] * dp[2] + 1e-16)
    R_err = X_WG.rotation().matrix().T @ R_WT
    cos_t = (R_err[0, 0] + R_err[1, 1] + R_err[2, 2] - 1) * 0.5
    ax = np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0], R_err[1, 0] - R_err[0, 1]], dtype=object) * 0.5
    sin_t = _ad_sqrt(ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2] + 1e-16)
    theta = atan2(sin_t, cos_t)
    delta = (dist + W_ROT * theta) / (1.0 + W_ROT)
    d = np.array([delta], dtype=object)
    return float(ExtractValue(d)[0, 0]), ExtractGradient(d)[0]


@register
class AdamSGD(Optimizer):
    """Adam over IK solutions (see the module doc; the hyperparameters: :attr:`schema`). A descent
    starts at the first of up to ``start_tries`` uniform samples that passes the reach test (~0.03 ms
    each; 1 gives the study's plain uniform start). :attr:`PLAIN` gives the study's plain variant."""

    name = "sgd"
    needs_kinematics = True
    schema = (
        Param("lr", "float", 0.392, "Adam's step size α", low=0, low_open=True,
              tune=Tune(1e-5, 1.0, log=True)),
        Param("beta1", "float", 0.875, "Adam's β1", low=0, high=1, high_open=True,
              tune=Tune(1e-5, 1.0, log=True, name="one_minus_beta1", to_value=lambda u: 1.0 - u)),
        Param("beta2", "float", 0.974, "Adam's β2", low=0, high=1, high_open=True,
              tune=Tune(1e-5, 1.0, log=True, name="one_minus_beta2", to_value=lambda u: 1.0 - u)),
        Param("local_ik_iter", "int", 33, "DLS IK steps per goal per Adam step", low=1,
              tune=Tune(1, 1000, log=True)),
        Param("local_opt_steps", "int", 44, "Adam steps per descent", low=1, tune=Tune(1, 1000, log=True)),
        Param("eps", "float", 1e-8, "Adam's ε", low=0, low_open=True),
        Param("damping", "float", 0.05, "λ of the damped-least-squares IK [m, rad]", low=0, low_open=True),
        Param("max_ik_step", "float", 0.6, "the largest joint move of one IK step [rad]", low=0, low_open=True),
        Param("start_tries", "int", 200, "uniform samples tried for a start that passes the reach test", low=1),
        Param("extra_postures", "int", 4, "further DLS postures per goal for the collision screen", low=0),
        Param("screen_collisions", "bool", True, "drop descents with no collision-free posture for some goal"),
        Param("descents_per_ask", "int", 4, "descents tried per ask", low=1),
    )
    #: the hyperparameters that make the study's plain variant
    PLAIN = {"start_tries": 1, "extra_postures": 0, "screen_collisions": False, "descents_per_ask": 1}

    def __init__(self, space: Space, seed: int = 0, kinematics: Kinematics | None = None, *, lr: float = 0.392,
                 beta1: float = 0.875, beta2: float = 0.974, local_ik_iter: int = 33, local_opt_steps: int = 44,
                 eps: float = 1e-8, damping: float = 0.05, max_ik_step: float = 0.6, start_tries: int = 200,
                 extra_postures: int = 4, screen_collisions: bool = True, descents_per_ask: int = 4, **unknown: Any):
        """Adam over IK solutions; ``kinematics`` is required (:class:`~drake_bpo.pipeline.kinematics.Kinematics`)."""
        super().__init__(space, seed, kinematics, lr=lr, beta1=beta1, beta2=beta2, local_ik_iter=local_ik_iter,
                         local_opt_steps=local_opt_steps, eps=eps, damping=damping, max_ik_step=max_ik_step,
                         start_tries=start_tries, extra_postures=extra_postures,
                         screen_collisions=screen_collisions, descents_per_ask=descents_per_ask, **unknown)
        self.descents = 0
        self.converged = 0

    # ---- IK inner loop -------------------------------------------------------------------------------
    def ik_steps(self, placed: PlacedScene, goal, q: np.ndarray, steps: int) -> tuple[np.ndarray, bool]:
        """Damped-least-squares IK steps toward goal.X_WG at the placed base (``kinematics.at(X_WB)``);
        returns (q, within tolerance).

        Each step is scaled down so that no joint moves more than ``max_ik_step`` rad: from a random
        start, full DLS steps overshoot and cycle (measured at reachable bases of the tuning tasks:
        38% of the goals converged within 33 steps with full steps and a stall rule, 96% with steps
        clipped at 0.6 rad, in 11 steps on average)."""
        damping, max_step = self.params["damping"], self.params["max_ik_step"]
        tol = goal.tolerance
        for _ in range(int(steps)):
            q_next, X_WT, _ = self.kinematics.dls_step(placed, q, goal.X_WG, damping, max_step)
            if tol.contains(goal.X_WG, X_WT):
                return q, True
            q = q_next
        return q, bool(tol.contains(goal.X_WG, self.kinematics.tcp_pose(placed, q)))

    def postures(self, placed: PlacedScene, qs: list[np.ndarray]) -> list[list[np.ndarray]] | None:
        """Per goal at the placed base (``kinematics.at(X_WB)``), the descent's configuration and up to
        ``extra_postures`` more reached by DLS from random starts (distinct as the solver's IK counts
        it, 0.3 rad by default). With
        ``screen_collisions``, only collision-free ones are kept (checker paddings, ~0.08 ms a check),
        and None says some goal has none: the solver's collision-free IK would most likely fail there
        too, at ~0.3 s."""
        kin = self.kinematics
        screen = bool(self.params["screen_collisions"])
        out = []
        for i, goal in enumerate(kin.goals):
            found = [qs[i].copy()]
            for _ in range(int(self.params["extra_postures"])):
                q, ok = self.ik_steps(placed, goal, sample_configuration(self.rng, kin.q_lower, kin.q_upper),
                                          self.params["local_ik_iter"])
                if ok and all(angular_distance(q, s) > DISTINCT for s in found):
                    found.append(q)
            if screen:
                found = [q for q in found if kin.collision_free(placed, q)]
                if not found:
                    return None
            out.append(found)
        return out

    def descend(self) -> tuple[np.ndarray, list[np.ndarray] | None]:
        """One local descent from a new start: (parameters, per-goal configurations when every goal's
        IK converged, else None)."""
        p = self.params
        space = self.space
        kin = self.kinematics
        x = self.start()
        qs = [sample_configuration(self.rng, kin.q_lower, kin.q_upper) for _ in kin.goals]
        m = np.zeros(space.dim)
        v = np.zeros(space.dim)
        b1, b2, lr, eps = p["beta1"], p["beta2"], p["lr"], p["eps"]
        self.descents += 1
        for t in range(1, int(p["local_opt_steps"]) + 1):
            placed = kin.at(space.to_pose(x))
            grad = np.zeros(space.dim)
            all_ok = True
            for i, goal in enumerate(kin.goals):
                qs[i], ok = self.ik_steps(placed, goal, qs[i], p["local_ik_iter"])
                all_ok &= ok
                if not ok:
                    _, g = delta_and_gradient(space, x, kin.tcp_in_base(placed, qs[i]), goal.X_WG)
                    grad += g
            if all_ok:
                self.converged += 1
                return x, qs
            m = b1 * m + (1 - b1) * grad
            v = b2 * v + (1 - b2) * grad * grad
            m_hat = m / (1 - b1 ** t)
            v_hat = v / (1 - b2 ** t)
            x = space.clip(x - lr * m_hat / (np.sqrt(v_hat) + eps))
        return x, None

    # ---- ask/tell ------------------------------------------------------------------------------------
    def start(self) -> np.ndarray:
        """A uniform sample of the space, preferring one from which every goal is within reach."""
        x = self.space.sample(self.rng)
        for _ in range(int(self.params["start_tries"]) - 1):
            kin = self.kinematics
            if not kin.reach_test(kin.at(self.space.to_pose(x))):
                break
            x = self.space.sample(self.rng)
        return x

    def ask(self) -> np.ndarray:
        """The next candidate: the end of a descent whose IK converged for every goal (and, with
        ``screen_collisions``, has a collision-free posture per goal), after at most
        ``descents_per_ask`` descents; the last descent's end otherwise."""
        x = None
        for _ in range(int(self.params["descents_per_ask"])):
            x, qs = self.descend()
            if qs is None:
                continue
            if self.postures(self.kinematics.at(self.space.to_pose(x)), qs) is None:
                continue
            return x
        return x
