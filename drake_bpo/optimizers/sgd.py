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

The descent's postures, and a few more DLS postures per goal (``extra_postures``), screen the candidate
(``screen_collisions``): a descent with no collision-free posture for some goal is dropped and the next one
started, since the solver's collision-free IK would most likely fail there. The solver scores a candidate
as it scores any base pose: its cost does not depend on who proposed it (``drake_bpo.solver``).
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.math import RigidTransform

from drake_bpo.ik import IKOptions, angular_distance, dls_step
from drake_bpo.robot import one_turn
from drake_bpo.optimizers.base import Optimizer, check_int, register

W_ROT = 0.5 / math.pi  # m per rad in δ
DISTINCT = IKOptions.distinct  # screen postures are distinct as the solver's IK counts them [rad] modulo 2π


def pose_distance(X_WT: RigidTransform, X_WG: RigidTransform) -> float:
    """δ between two poses: (‖Δp‖ + (0.5/π) θ) / (1 + 0.5/π), Δp in m, θ in rad."""
    dp = np.linalg.norm(X_WT.translation() - X_WG.translation())
    theta = (X_WG.rotation().inverse() @ X_WT.rotation()).ToAngleAxis().angle()
    return float((dp + W_ROT * theta) / (1.0 + W_ROT))


def _ad_sqrt(x):
    from pydrake.math import sqrt

    return sqrt(x)


def _skew(v):
    return np.array([[0 * v[0], -v[2], v[1]], [v[2], 0 * v[0], -v[0]], [-v[1], v[0], 0 * v[0]]], dtype=object)


def _rotvec_matrix_ad(r) -> np.ndarray:
    """Rodrigues' formula on AutoDiffXd scalars: exp([r]×)."""
    from pydrake.math import cos, sin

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
    from pydrake.math import atan2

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
    """Adam over IK solutions (see the module doc). Hyperparameters: ``lr`` α, ``beta1`` β1,
    ``beta2`` β2, ``eps``, ``local_ik_iter`` (IK steps per goal per Adam step), ``local_opt_steps``
    (Adam steps per descent), ``damping`` λ of the damped-least-squares IK [m, rad], ``max_ik_step``
    the largest joint move of one IK step [rad], ``start_tries``:
    a descent starts at the first of up to this many uniform samples that passes the solver's cheap
    reach and pedestal tests (~0.03 ms each; 1 gives the study's plain uniform start),
    ``extra_postures`` (further DLS postures per goal for the screen), ``screen_collisions`` (drop
    descents with no collision-free posture for some goal) and ``descents_per_ask``. With
    ``start_tries=1, extra_postures=0, screen_collisions=False, descents_per_ask=1`` it is the study's
    plain variant."""

    name = "sgd"
    needs_solver = True
    defaults = {"lr": 0.392, "beta1": 0.875, "beta2": 0.974, "eps": 1e-8, "local_ik_iter": 33,
                "local_opt_steps": 44, "damping": 0.05, "max_ik_step": 0.6, "start_tries": 200,
                "extra_postures": 4, "screen_collisions": True, "descents_per_ask": 4}
    #: the hyperparameters that make the study's plain variant
    PLAIN = {"start_tries": 1, "extra_postures": 0, "screen_collisions": False, "descents_per_ask": 1}

    def __init__(self, space, seed=0, solver=None, **params):
        super().__init__(space, seed, solver, **params)
        p = self.params
        for key in ("lr", "eps", "damping", "max_ik_step", "beta1", "beta2"):
            v = p[key]
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, Real) or not math.isfinite(v):
                raise ValueError(f"sgd: {key} must be a finite number, but got {v!r}")
        for key in ("lr", "eps", "damping", "max_ik_step"):
            if not p[key] > 0:
                raise ValueError(f"sgd: {key} must be positive, but got {p[key]!r}")
        for key in ("beta1", "beta2"):
            if not 0 <= p[key] < 1:
                raise ValueError(f"sgd: {key} must lie in [0, 1), but got {p[key]!r}")
        for key in ("local_ik_iter", "local_opt_steps", "start_tries", "descents_per_ask"):
            p[key] = check_int(f"sgd: {key}", p[key], 1)
        p["extra_postures"] = check_int("sgd: extra_postures", p["extra_postures"], 0)
        if not isinstance(p["screen_collisions"], (bool, np.bool_)):
            raise ValueError(f"sgd: screen_collisions must be true or false, but got {p['screen_collisions']!r}")
        self.scene = solver.scene if solver is not None else None
        self.goals = list(solver.goals) if solver is not None else []
        self._ctx = self.scene.context if self.scene is not None else None  # shared, see Scene.context
        self.descents = 0
        self.converged = 0

    # ---- IK inner loop -------------------------------------------------------------------------------
    def _tcp(self, X_WB: RigidTransform, q: np.ndarray):
        scene = self.scene
        pc = scene.set_configuration(X_WB, q, self._ctx)
        return pc, scene.robot.tcp_frame.CalcPoseInWorld(pc)

    def ik_steps(self, X_WB: RigidTransform, goal, q: np.ndarray, steps: int) -> tuple[np.ndarray, bool]:
        """Damped-least-squares IK steps toward goal.X_WG; returns (q, within tolerance).

        Each step is scaled down so that no joint moves more than ``max_ik_step`` rad: from a random
        start, full DLS steps overshoot and cycle (measured at reachable bases of the tuning tasks:
        38% of the goals converged within 33 steps with full steps and a stall rule, 96% with steps
        clipped at 0.6 rad, in 11 steps on average)."""
        damping, max_step = self.params["damping"], self.params["max_ik_step"]
        tol = goal.tolerance
        for _ in range(int(steps)):
            q_next, X_WT, _ = dls_step(self.scene, self._ctx, X_WB, q, goal.X_WG, damping, max_step)
            if tol.contains(goal.X_WG, X_WT):
                return q, True
            q = q_next
        _, X_WT = self._tcp(X_WB, q)
        return q, bool(tol.contains(goal.X_WG, X_WT))

    def postures(self, X_WB: RigidTransform, qs: list[np.ndarray]) -> list[list[np.ndarray]] | None:
        """Per goal, the descent's configuration and up to ``extra_postures`` more reached by DLS from
        random starts (distinct as the solver's IK counts it, 0.3 rad by default). With
        ``screen_collisions``, only collision-free ones are kept (checker paddings, ~0.08 ms a check),
        and None says some goal has none: the solver's collision-free IK would most likely fail there
        too, at ~0.3 s."""
        lim = self.scene.limits
        lo, hi = one_turn(lim.q_lower, lim.q_upper)
        screen = bool(self.params["screen_collisions"])
        out = []
        for i, goal in enumerate(self.goals):
            found = [qs[i].copy()]
            for _ in range(int(self.params["extra_postures"])):
                q, ok = self.ik_steps(X_WB, goal, self.rng.uniform(lo, hi), self.params["local_ik_iter"])
                if ok and all(angular_distance(q, s) > DISTINCT for s in found):
                    found.append(q)
            if screen:
                found = [q for q in found if self.scene.collision_free(X_WB, q)]
                if not found:
                    return None
            out.append(found)
        return out

    def descend(self) -> tuple[np.ndarray, list[np.ndarray] | None]:
        """One local descent from a new start: (parameters, per-goal configurations when every goal's
        IK converged, else None)."""
        p = self.params
        space = self.space
        x = self.start()
        lim = self.scene.limits
        lo, hi = one_turn(lim.q_lower, lim.q_upper)
        qs = [self.rng.uniform(lo, hi) for _ in self.goals]
        m = np.zeros(space.dim)
        v = np.zeros(space.dim)
        b1, b2, lr, eps = p["beta1"], p["beta2"], p["lr"], p["eps"]
        self.descents += 1
        for t in range(1, int(p["local_opt_steps"]) + 1):
            X_WB = space.to_pose(x)
            grad = np.zeros(space.dim)
            all_ok = True
            for i, goal in enumerate(self.goals):
                qs[i], ok = self.ik_steps(X_WB, goal, qs[i], p["local_ik_iter"])
                all_ok &= ok
                if not ok:
                    pc = self.scene.set_configuration(X_WB, qs[i], self._ctx)
                    X_BT = self.scene.robot.tcp_frame.CalcPose(pc, self.scene.robot.base_frame)
                    _, g = delta_and_gradient(space, x, X_BT, goal.X_WG)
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
            X_WB = self.space.to_pose(x)
            if not self.solver.cheap_reject(X_WB):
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
            if self.postures(self.space.to_pose(x), qs) is None:
                continue
            return x
        return x
