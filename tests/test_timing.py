"""Tests of drake_bpo.pipeline.timing: closed-form straight-line times, the analytic profile, Drake Toppra on
straight and curved paths (with and without torque limits), and the sampled cycle."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drake_bpo.pipeline import timing as tm
from drake_bpo.model.robot import Limits
from tests.conftest import NO_BPO24, SIMPLE, bpo24_available

TASK = SIMPLE / "0.json"


# ---- fixtures ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def scene():
    """The scene of a real study task (its gravity, time step, robot), without its obstacles: timing
    ignores obstacles, and this keeps these tests independent of the obstacle geometry code."""
    if not bpo24_available():
        pytest.skip(f"{NO_BPO24} (its task 3g_3o/0 gives the scene)")
    from drake_bpo.geometry.scene import Scene
    from drake_bpo.model.task import load_task

    return Scene(replace(load_task(TASK), obstacles=()))


@pytest.fixture(scope="module")
def X_WB():
    from pydrake.math import RigidTransform, RollPitchYaw

    return RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.2, -0.1, 0.05])


def _limits(v, a, tau=None) -> Limits:
    v, a = np.asarray(v, float), np.asarray(a, float)
    n = v.size
    return Limits(np.full(n, -10.0), np.full(n, 10.0), v, a, np.full(n, np.inf) if tau is None else np.asarray(tau, float))


def _pairs(seed: int, m: int, n: int = 6, scale: float = 2.0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-scale, scale, (m, n)), rng.uniform(-scale, scale, (m, n))


# ---- closed-form times ---------------------------------------------------------------------------

def test_triangular_time_matches_hand_computation():
    # d = 1 rad <= v²/a = 4 rad: triangle, T = 2 sqrt(d/a) = 2 s; joint 2 (d = 0.5) is not binding
    assert tm.straight_line_time([0.0, 0.0], [1.0, -0.5], [2.0, 2.0], [1.0, 1.0]) == pytest.approx(2.0, rel=1e-12)
    # a = 0.25 rad/s², d = 1: T = 2 sqrt(4) = 4 s
    assert tm.straight_line_time([0.3], [1.3], [5.0], [0.25]) == pytest.approx(4.0, rel=1e-12)


def test_trapezoidal_time_matches_hand_computation():
    # d = 5 rad > v²/a = 4 rad: trapezoid, T = d/v + v/a = 2.5 + 2 = 4.5 s
    assert tm.straight_line_time([0.0, 0.0], [5.0, 1.0], [2.0, 2.0], [1.0, 1.0]) == pytest.approx(4.5, rel=1e-12)


def test_synchronized_time_when_different_joints_bind():
    # joint 1 is velocity-limited, joint 2 acceleration-limited: V = 1/2, A = 1/2 on the path parameter,
    # 1 > V²/A: T = 1/V + V/A = 3 s, longer than either joint alone (2.1 s and 2·sqrt(2) s)
    qa, qb, v, a = [0.0, 0.0], [2.0, 2.0], [1.0, 10.0], [10.0, 1.0]
    assert tm.straight_line_time(qa, qb, v, a) == pytest.approx(3.0, rel=1e-12)
    assert tm.joint_time_lower_bound(qa, qb, v, a) == pytest.approx(2.0 * math.sqrt(2.0), rel=1e-12)


def test_time_symmetric_zero_and_vectorized():
    Qa, Qb = _pairs(0, 50)
    v, a = np.array([2.0, 2.0, 2.0, 2.5, 2.5, 2.5]), np.array([0.9, 0.9, 0.9, 1.0, 1.0, 1.0])
    T = tm.straight_line_times(Qa, Qb, v, a)
    assert T.shape == (50,)
    assert np.allclose(T, tm.straight_line_times(Qb, Qa, v, a), rtol=0, atol=1e-14)
    assert np.allclose(T, [tm.straight_line_time(x, y, v, a) for x, y in zip(Qa, Qb)], rtol=0, atol=1e-14)
    assert np.all(T >= [tm.joint_time_lower_bound(x, y, v, a) - 1e-12 for x, y in zip(Qa, Qb)])
    assert tm.straight_line_time(Qa[0], Qa[0], v, a) == 0.0
    assert tm.time_straight(Qa[0], Qa[0], _limits(v, a)).duration == 0.0


def test_rejects_nonpositive_limits():
    with pytest.raises(ValueError):
        tm.straight_line_time([0.0], [1.0], [1.0], [0.0])


# ---- the analytic profile ------------------------------------------------------------------------

@pytest.mark.parametrize("v_scale", [1.0, 0.2])  # 0.2: low velocity limits give cruise phases
def test_analytic_profile(v_scale):
    v = v_scale * np.array([2.0, 2.0, 2.0, 2.5, 2.5, 2.5])
    a = np.array([0.9, 0.9, 0.9, 1.0, 1.0, 1.0])
    lim = _limits(v, a)
    Qa, Qb = _pairs(1, 5)
    saw_cruise = False
    for qa, qb in zip(Qa, Qb):
        seg = tm.time_straight(qa, qb, lim)
        T = seg.duration
        assert T == pytest.approx(tm.straight_line_time(qa, qb, v, a), rel=1e-12)
        saw_cruise |= seg.t_cruise > 0
        q, dq, ddq = seg.sample(np.array([0.0, T]))
        assert np.allclose(q[0], qa, atol=1e-14) and np.allclose(q[1], qb, atol=1e-14)
        assert np.all(dq == 0.0)
        t = np.linspace(0.0, T, 2001)
        q, dq, ddq = seg.sample(t)
        assert np.all(np.abs(dq) <= v + 1e-12) and np.all(np.abs(ddq) <= a + 1e-12)
        # time optimal: some joint uses its full acceleration, and its full velocity if there is a cruise
        assert np.max(np.abs(ddq) / a) == pytest.approx(1.0, rel=1e-12)
        if seg.t_cruise > 0:
            assert np.max(np.abs(dq) / v) == pytest.approx(1.0, rel=1e-12)
        # q stays on the straight segment
        u = (q - qa) @ (qb - qa) / np.dot(qb - qa, qb - qa)
        assert np.allclose(q, qa + np.outer(u, qb - qa), atol=1e-12)
        # central differences match the analytic derivatives away from the phase switches
        h = 1e-5
        tt = np.linspace(h, T - h, 400)
        tt = tt[np.min(np.abs(tt[:, None] - seg.switch_times[None, :]), axis=1) > 10 * h]
        qp, dqp, _ = seg.sample(tt + h)
        qm, dqm, _ = seg.sample(tt - h)
        _, dq0, ddq0 = seg.sample(tt)
        assert np.allclose((qp - qm) / (2 * h), dq0, atol=1e-8)
        assert np.allclose((dqp - dqm) / (2 * h), ddq0, atol=1e-8)
    assert saw_cruise == (v_scale < 1.0)


# ---- Toppra --------------------------------------------------------------------------------------

@pytest.mark.parametrize("v_scale", [1.0, 0.3])
def test_toppra_on_straight_path_matches_analytic(scene, X_WB, v_scale):
    lim = replace(scene.limits, v_max=v_scale * scene.limits.v_max)
    Qa, Qb = _pairs(2, 2)
    for qa, qb in zip(Qa, Qb):
        exact = tm.time_straight(qa, qb, lim).duration
        seg = tm.time_path(scene.at(X_WB), np.vstack([qa, qb]), torque=False, limits=lim)
        assert isinstance(seg, tm.ToppraSegment)
        assert seg.duration == pytest.approx(exact, rel=1e-3)
        assert seg.duration >= exact * (1 - 1e-9)  # never faster than the optimum


def test_toppra_accepts_piecewise_polynomial_and_bspline(scene, X_WB):
    from pydrake.math import BsplineBasis, KnotVectorType
    from pydrake.trajectories import BsplineTrajectory, PiecewisePolynomial

    qa, qb = np.zeros(6), np.array([0.8, -0.5, 0.6, 0.3, -0.4, 0.9])
    exact = tm.straight_line_time(qa, qb, scene.limits.v_max, scene.limits.a_max)
    line = PiecewisePolynomial.FirstOrderHold([0.0, 2.0], np.column_stack([qa, qb]))
    ctrl = [(qa + (qb - qa) * k / 3).reshape(-1, 1) for k in range(4)]  # collinear: a straight line
    bspline = BsplineTrajectory(BsplineBasis(4, 4, KnotVectorType.kClampedUniform, 0.0, 1.0), ctrl)
    for path in (line, bspline):
        seg = tm.time_path(scene.at(X_WB), path, torque=False)
        assert seg is not None
        assert seg.duration == pytest.approx(exact, rel=2e-3)
        q, dq, _ = seg.sample(np.array([0.0, seg.duration]))
        assert np.allclose(q, [qa, qb], atol=1e-9) and np.all(dq == 0.0)


def test_toppra_curved_path_respects_limits_and_ends_at_rest(scene, X_WB):
    lim = scene.limits
    W = np.array([[0.0, -0.5, 0.5, 0.0, 0.3, 0.0], [1.2, 0.3, -0.4, 0.8, -0.5, 1.0], [0.4, 0.9, 0.6, -0.6, 0.2, 2.0]])
    seg = tm.time_path(scene.at(X_WB), W, torque=False)
    assert isinstance(seg, tm.ToppraSegment)
    t = np.linspace(0.0, seg.duration, 20001)
    q, dq, ddq = seg.sample(t)
    assert np.allclose(q[0], W[0], atol=1e-12) and np.allclose(q[-1], W[-1], atol=1e-12)
    assert np.all(dq[0] == 0.0) and np.all(dq[-1] == 0.0)
    assert np.all(np.abs(dq) <= lim.v_max * (1 + 1e-3))
    assert np.all(np.abs(ddq) <= lim.a_max * (1 + 1e-3))
    assert np.min(np.linalg.norm(q - W[1], axis=1)) < 1e-3  # passes through the via waypoint
    # slower than the straight line between its ends (it is longer) and than the per-joint bound
    assert seg.duration > tm.straight_line_time(W[0], W[-1], lim.v_max, lim.a_max)
    # sampled dq is the derivative of sampled q (away from the grid's ddq jumps: compare with a coarse step)
    dt = t[1] - t[0]
    fd = np.gradient(q, dt, axis=0)
    assert np.max(np.abs(fd[2:-2] - dq[2:-2])) < 1e-3


def test_toppra_failure_returns_none(scene, X_WB):
    # holding the arm against gravity needs tens of N·m on J2: 1e-3 N·m limits cannot be met
    lim = replace(scene.limits, tau_max=np.full(6, 1e-3))
    q_b = np.array([0.5, 0.8, -0.3, 0.0, 0.4, 0.0])
    assert tm.time_path(scene.at(X_WB), np.vstack([np.zeros(6), q_b]), torque=True, limits=lim) is None
    assert tm.time_segment(scene.at(X_WB), np.zeros(6), q_b, torque=True, limits=lim) is None


def test_time_path_input_errors_raise_and_still_paths_take_no_time(scene, X_WB):
    with pytest.raises(ValueError):
        tm.time_path(scene.at(X_WB), np.zeros((3, 5)), torque=False)  # 5 columns for a 6-joint arm
    assert tm.time_path(scene.at(X_WB), np.zeros((2, 6)), torque=False).duration == 0.0


# ---- torque limits -------------------------------------------------------------------------------

def test_inverse_dynamics_at_rest_is_gravity_torque(scene, X_WB):
    q = np.array([[0.3, 0.7, -0.4, 0.2, 0.9, -0.1], [1.0, -0.2, 0.8, 0.0, -0.5, 0.4]])
    tau = tm.inverse_dynamics(scene.at(X_WB), q, np.zeros_like(q), np.zeros_like(q))
    assert np.allclose(tau, [scene.at(X_WB).gravity_torque(qi) for qi in q], atol=1e-9)
    assert np.max(np.abs(tau)) > 1.0


def test_torque_limits_slow_the_motion_and_hold(scene, X_WB):
    qa = np.array([0.0, -0.3, 0.4, 0.0, 0.5, 0.0])
    qb = np.array([1.5, 0.9, -0.8, 1.0, -0.6, 1.2])
    fast = tm.time_segment(scene.at(X_WB), qa, qb, torque=False)
    assert isinstance(fast, tm.StraightSegment)
    # the study robot's own limits (180 / 40 N·m) do not bind here: the analytic profile is kept
    same = tm.time_segment(scene.at(X_WB), qa, qb, torque=True)
    assert isinstance(same, tm.StraightSegment) and same.duration == fast.duration
    # lower tau_max between the static and the dynamic peak of the fast profile, per joint
    tau_fast = tm.inverse_dynamics(scene.at(X_WB), *fast.sample(np.linspace(0, fast.duration, 400)))
    qs = fast.sample(np.linspace(0, fast.duration, 400))[0]
    tau_static = tm.inverse_dynamics(scene.at(X_WB), qs, 0 * qs, 0 * qs)
    peak_s, peak_d = np.abs(tau_static).max(axis=0), np.abs(tau_fast).max(axis=0)
    tau_max = peak_s + 0.5 * (peak_d - peak_s) + 0.05
    lim = replace(scene.limits, tau_max=tau_max)
    assert not tm.within_torque_limits(scene.at(X_WB), fast, lim)
    slow = tm.time_segment(scene.at(X_WB), qa, qb, torque=True, limits=lim)
    assert isinstance(slow, tm.ToppraSegment) and slow.torque_limited
    assert slow.duration > fast.duration * 1.01
    t = np.linspace(0.0, slow.duration, 1500)
    q, dq, ddq = slow.sample(t)
    assert np.allclose(q[0], qa, atol=1e-12) and np.allclose(q[-1], qb, atol=1e-12)
    tau = tm.inverse_dynamics(scene.at(X_WB), q, dq, ddq)
    assert np.all(np.abs(tau) <= tau_max * (1 + 1e-3))
    assert np.max(np.abs(tau) / tau_max) > 0.99  # the torque limit is what binds
    assert np.all(np.abs(ddq) <= scene.limits.a_max * (1 + 1e-3))


def test_the_torque_screen_decides_as_the_check_of_every_sample(scene, X_WB):
    """within_torque_limits (screen at every 5th sample, then the rest only when needed) against the
    check of every sample, for tau_max from below the static peak to above the dynamic one: the same
    verdict each time, and all three ways through the screen are taken."""
    qa = np.array([0.0, -0.3, 0.4, 0.0, 0.5, 0.0])
    qb = np.array([1.5, 0.9, -0.8, 1.0, -0.6, 1.2])
    placed = scene.at(X_WB)
    seg = tm.time_segment(placed, qa, qb, torque=False)
    tau = np.abs(tm.inverse_dynamics(placed, *seg.sample(tm.torque_check_times(seg))))
    peak = tau.max(axis=0)
    screened = np.abs(tm.inverse_dynamics(placed, *seg.sample(tm.torque_check_times(seg, every=tm.TORQUE_SCREEN_EVERY))))
    ways = set()
    for f in np.linspace(0.9, 1.4, 26):
        lim = replace(scene.limits, tau_max=peak * f)
        usage = np.max(screened / lim.tau_max)
        ways.add("over" if usage > 1 else "clear" if usage <= tm.TORQUE_SCREEN_SHARE else "full")
        assert tm.within_torque_limits(placed, seg, lim) == bool(np.all(tau <= lim.tau_max)), f
    assert ways == {"over", "clear", "full"}


# ---- the cycle -----------------------------------------------------------------------------------

@pytest.mark.parametrize("align", [False, True])
def test_sample_cycle(align):
    lim = _limits([2.0, 2.0, 2.0, 2.5, 2.5, 2.5], [0.9, 0.9, 0.9, 1.0, 1.0, 1.0])
    rng = np.random.default_rng(3)
    goals = rng.uniform(-2, 2, (3, 6))
    ids = ["goal-2", "goal-1", "goal-0"]
    segs = [tm.time_straight(goals[k - 1], goals[k], lim) for k in range(3)]
    dwell, step = 0.1, 0.01
    cyc = tm.sample_cycle(segs, ids, dwell=dwell, time_step=step, align_to_step=align)
    t, q, dq, ddq, goal2time, duration = cyc
    J = sum(s.duration for s in segs) + 3 * dwell
    if align:
        assert J <= duration < J + 3 * step
        assert np.allclose(np.diff(t), step, atol=1e-12)
        assert set(goal2time.values()) <= set(t.tolist())  # every mark is a sample
    else:
        assert duration == pytest.approx(J, abs=1e-12)
        assert np.all(np.diff(t) <= step + 1e-12)
    assert t[0] == 0.0 and t[-1] == duration and np.all(np.diff(t) > 0)
    assert q.shape == dq.shape == ddq.shape == (t.size, 6)
    assert list(goal2time) == ids
    assert goal2time[ids[-1]] == duration
    # starts and ends at rest at the last goal
    assert np.allclose(q[0], goals[-1], atol=1e-12) and np.allclose(q[-1], goals[-1], atol=1e-12)
    assert np.all(dq[0] == 0) and np.all(dq[-1] == 0)
    marks = np.array([goal2time[g] for g in ids])
    qm, dqm, ddqm = cyc.evaluate(marks)
    assert np.allclose(qm, goals, atol=1e-12) and np.all(dqm == 0)
    # during each dwell the arm is at rest at its goal; the samples agree with exact evaluation
    for k, g in enumerate(ids):
        sel = (t >= goal2time[g] - dwell + 1e-9) & (t < goal2time[g])
        assert sel.sum() >= 9
        assert np.allclose(q[sel], goals[k], atol=1e-12) and np.all(dq[sel] == 0) and np.all(ddq[sel] == 0)
    qe, dqe, ddqe = cyc.evaluate(t)
    assert np.array_equal(qe, q) and np.array_equal(dqe, dq)
    # motion samples follow the segments: velocities nonzero inside each segment
    assert np.all(np.abs(dq).max(axis=1)[(t > 0.05) & (t < segs[0].duration - 0.05)] > 0)


def test_sample_cycle_boundary_sample_is_consistent():
    # durations chosen so that every boundary falls exactly on the 0.25 s grid
    lim = _limits([10.0], [1.0])
    goals = np.array([[0.0], [1.0]])  # triangle: T = 2 s
    segs = [tm.time_straight(goals[1], goals[0], lim), tm.time_straight(goals[0], goals[1], lim)]
    cyc = tm.sample_cycle(segs, ["a", "b"], dwell=0.25, time_step=0.25)
    assert cyc.duration == 4.5
    assert np.array_equal(cyc.t, np.arange(19) * 0.25)
    i = {float(x): k for k, x in enumerate(cyc.t)}
    # end of segment 0 (t = 2): at rest at goal a, ddq of the dwell that starts there
    assert cyc.q[i[2.0]][0] == 0.0 and cyc.dq[i[2.0]][0] == 0.0 and cyc.ddq[i[2.0]][0] == 0.0
    # end of the dwell (t = 2.25 = goal2time['a']): segment 1 starts there, accelerating from goal a
    assert cyc.goal2time["a"] == 2.25
    assert cyc.q[i[2.25]][0] == 0.0 and cyc.dq[i[2.25]][0] == 0.0 and cyc.ddq[i[2.25]][0] == 1.0
    # the peak of segment 1 at t = 2.25 + 1
    assert cyc.q[i[3.25]][0] == pytest.approx(0.5) and cyc.dq[i[3.25]][0] == pytest.approx(1.0)


def test_sample_cycle_rejects_broken_tours():
    lim = _limits([2.0], [1.0])
    s1, s2 = tm.time_straight([0.0], [1.0], lim), tm.time_straight([1.0], [0.5], lim)
    with pytest.raises(ValueError, match="segment"):
        tm.sample_cycle([s1, s2], ["a", "b"])  # does not close: 0.5 != 0.0
    with pytest.raises(ValueError):
        tm.sample_cycle([s1], ["a", "b"])
    with pytest.raises(ValueError):
        tm.sample_cycle([s1, tm.time_straight([1.0], [0.0], lim)], ["a", "a"])


def test_cycle_with_toppra_segment(scene, X_WB):
    goals = np.array([[0.0, -0.5, 0.5, 0.0, 0.3, 0.0], [0.9, 0.2, -0.3, 0.5, -0.5, 0.8]])
    via = 0.5 * (goals[0] + goals[1]) + np.array([0.3, 0.0, 0.0, -0.3, 0.0, 0.0])
    curved = tm.time_path(scene.at(X_WB), np.vstack([goals[1], via, goals[0]]), torque=True)
    straight = tm.time_segment(scene.at(X_WB), goals[0], goals[1], torque=True)
    assert curved is not None and straight is not None
    cyc = tm.sample_cycle([curved, straight], ["g0", "g1"], dwell=0.1, time_step=0.01)
    assert cyc.duration == pytest.approx(curved.duration + straight.duration + 0.2, abs=1e-12)
    qm, dqm, _ = cyc.evaluate([cyc.goal2time["g0"], cyc.goal2time["g1"]])
    assert np.allclose(qm, goals, atol=1e-9) and np.allclose(dqm, 0.0, atol=1e-12)
    # continuity across the whole sampled cycle: no jumps in q larger than v_max · step
    assert np.all(np.abs(np.diff(cyc.q, axis=0)) <= scene.limits.v_max * 0.01 * (1 + 1e-3))


def test_inverse_dynamics_matches_mass_matrix_bias_and_gravity(scene, X_WB):
    """τ = M(q) q̈ + C(q, q̇) q̇ − g(q), formed term by term with Drake, at moving samples."""
    rng = np.random.default_rng(11)
    q, dq, ddq = rng.uniform(-2, 2, (4, 6)), rng.uniform(-1.5, 1.5, (4, 6)), rng.uniform(-4, 4, (4, 6))
    tau = tm.inverse_dynamics(scene.at(X_WB), q, dq, ddq)
    plant, ctx = scene.plant, scene.plant.CreateDefaultContext()
    arm = scene.arm_v_index
    for i in range(len(q)):
        plant.SetPositions(ctx, scene.at(X_WB).full_q(q[i]))
        v, vd = np.zeros(plant.num_velocities()), np.zeros(plant.num_velocities())
        v[arm], vd[arm] = dq[i], ddq[i]
        plant.SetVelocities(ctx, v)
        expected = plant.CalcMassMatrix(ctx) @ vd + plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)
        np.testing.assert_allclose(tau[i], expected[arm], atol=1e-9)
    # the velocity terms matter at these speeds: a gravity-only answer would differ
    assert np.max(np.abs(tau - tm.inverse_dynamics(scene.at(X_WB), q, 0 * dq, ddq))) > 1e-2


def test_a_smoothed_via_path_that_cannot_be_timed_falls_back_to_its_vias(X_WB):
    """A KTO-smoothed via path Toppra cannot time (here: it swings J2 out, where gravity needs more
    torque than J2 has) is timed as the straight via path it smooths, resting at the via."""
    from pydrake.trajectories import PiecewisePolynomial

    from drake_bpo.model.generate import example_task_path
    from drake_bpo.pipeline.motion import Method, MotionResult, Piece
    from drake_bpo.geometry.scene import Scene
    from drake_bpo.model.task import load_task

    weak = Scene(replace(load_task(example_task_path("simple_0")), obstacles=()))
    weak.limits = replace(weak.limits, tau_max=np.array([180.0, 60.0, 180.0, 40.0, 40.0, 40.0]))
    placed = weak.at(X_WB)
    q_a, q_b = np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    via = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    swing = PiecewisePolynomial.CubicShapePreserving([0.0, 0.5, 1.0], np.column_stack([q_a, [0.5, 1.6, 0, 0, 0, 0], q_b]))
    assert tm.time_smooth_path(placed, swing, torque=True) is None  # J2 cannot hold the arm out there
    smoothed = Piece(q_a, q_b, swing, Method.VIA_KTO, (Piece(q_a, via, None, Method.VIA), Piece(via, q_b)))
    back = Piece(q_b, q_a)
    plan = MotionResult(success=True, order=[0, 1], configurations=[q_a, q_b], segments=[[back], [smoothed]])
    cycle = tm.time_plan(placed, plan, ["g0", "g1"], torque=True, dwell=0.1, time_step=0.01)
    assert cycle is not None
    legs = [tm.time_segment(placed, *ends, torque=True) for ends in ((q_b, q_a), (q_a, via), (via, q_b))]
    assert cycle.duration == pytest.approx(sum(s.duration for s in legs) + 0.2, abs=0.03)  # + dwells, steps
    assert np.min(np.abs(cycle.q - via).max(axis=1)) < 1e-4  # it passes through the via (sampled every 10 ms)
    # without the fallback the tour cannot be timed
    plain = MotionResult(success=True, order=[0, 1], configurations=[q_a, q_b],
                         segments=[[back], [replace(smoothed, fallback=())]])
    assert tm.time_plan(placed, plain, ["g0", "g1"], torque=True, dwell=0.1, time_step=0.01) is None
