"""Tests of velocity-input joint control (Modern Robotics 11.3, seed 002), pure numpy.

The plant is an ideal joint velocity loop sampled at ``dt``: ``q_{k+1} = q_k + dt * v_k``
(zero-order hold of the commanded velocity). With it the P law is exactly forward Euler of
``ed = -Kp e``, and the PI law a first-order discretisation of ``ed = -(Kp e + I)``,
``Id = Ki e``, which gives the tolerances used below.
"""

import math
from pathlib import Path
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:  # source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src' / 'robot_control_py'))

from robot_control_py import design, metrics  # noqa: E402
from robot_control_py.laws.base import JointReference, RobotState  # noqa: E402
from robot_control_py.laws.velocity import (  # noqa: E402
    VelocityFeedforward, VelocityLaw, VelocityP, VelocityPI, VelocityPIFeedforward)

DT = 1e-3


def run(law, q0, ref, T, dt=DT, preset=None):
    """Close the loop; returns t (N,), error (N, n) at the samples and commands (N, n)."""
    q = np.array(q0, dtype=float)
    law.reset(RobotState(0.0, q.copy(), np.zeros_like(q)))
    if preset is not None:
        law.pid.i_term = np.array(preset, dtype=float)
    steps = int(round(T / dt))
    ts, es, vs = np.arange(steps + 1) * dt, [], []
    for t in ts:
        r = ref(t)
        v = law.update(t, RobotState(t, q.copy(), np.zeros_like(q)), r)
        es.append(r.q - q)
        vs.append(v)
        q = q + dt * v
    return ts, np.array(es), np.array(vs)


def hold(q):
    return lambda t: JointReference.hold(q)


def ramp(c):
    c = np.asarray(c, dtype=float)
    return lambda t: JointReference(c * t, c.copy(), np.zeros_like(c))


def test_all_laws_command_velocity():
    for law in (VelocityFeedforward(), VelocityP(1.0), VelocityPI(1.0, 1.0),
                VelocityPIFeedforward(1.0, 1.0)):
        assert law.output == 'velocity'
        assert isinstance(law, VelocityLaw)


def test_feedforward_follows_but_never_corrects_an_offset():
    A, W, T = 0.3, 2.0, 3.0

    def ref(t):
        s = np.full(2, A * np.sin(W * t))
        return JointReference(s, np.full(2, A * W * np.cos(W * t)), np.zeros(2))
    _, e, _ = run(VelocityFeedforward(), [0.0, -0.1], ref, T)
    # ZOH per-step error <= dt^2/2 max|qdd_d|, summed over T/dt steps: T dt A W^2 / 2
    bound = T * DT * A * W ** 2 / 2
    assert np.abs(e[:, 0]).max() <= bound
    assert np.abs(e[:, 1] - 0.1).max() <= bound          # the 0.1 rad offset stays
    assert bound < 0.01


def test_p_control_set_point_is_first_order():
    kp, e0 = np.array([5.0, 10.0]), np.array([0.5, -0.2])
    t, e, _ = run(VelocityP(kp), [0.0, 0.0], hold(e0), 2.0)
    expected = e0 * np.exp(-np.outer(t, kp))
    # (1 - kp dt)^k vs exp(-kp t): |difference| <= |e0| (kp dt / 2) max(u e^-u) = |e0| kp dt/(2e)
    tol = 1.05 * np.abs(e0) * kp * DT / (2 * math.e)
    assert np.all(np.abs(e - expected).max(axis=0) <= tol)
    assert np.all(np.abs(e - expected).max(axis=0) > 0.5 * tol)      # and it is that size
    ts = metrics.settling_time(t, e, 0.0)
    np.testing.assert_allclose(ts, design.settling_time_first_order(1.0 / kp), rtol=0.01)
    assert np.all(np.abs(ts - 4.0 / kp) < 0.1 * ts)                   # seed: ~ 4 / kp


def test_p_control_on_a_ramp_lags_by_c_over_kp():
    kp, c = 4.0, np.array([0.5, -0.2])
    t, e, _ = run(VelocityP(kp), [0.0, 0.0], ramp(c), 5.0)
    e_ss = design.steady_state_error_p_velocity_ramp(c, kp)
    np.testing.assert_allclose(e[-1], e_ss, rtol=1e-6)
    expected = np.column_stack([design.first_order_error_response(t, 1 / kp, 0.0, ci / kp)
                                for ci in c])
    assert np.all(np.abs(e - expected).max(axis=0) <= 1.05 * np.abs(e_ss) * kp * DT / (2 * math.e))
    # with the feed-forward the ramp is followed exactly
    _, e_ff, _ = run(VelocityP(kp, feedforward=True), [0.0, 0.0], ramp(c), 1.0)
    assert np.abs(e_ff).max() < 1e-12


def test_pi_removes_the_ramp_lag():
    kp, ki, c = 4.0, 4.0, np.array([0.5])
    _, e, _ = run(VelocityPI(kp, ki), [0.0], ramp(c), 12.0)
    assert abs(e[-1, 0]) < 1e-4
    assert abs(e[-1, 0]) < 1e-3 * design.steady_state_error_p_velocity_ramp(c[0], kp)


def test_pi_damping_ratio_predicts_the_overshoot():
    kp, ki, e0 = 4.0, 16.0, 0.5
    zeta, w = design.pi_damping_ratio(kp, ki), design.pi_natural_frequency(ki)
    assert zeta == pytest.approx(0.5)
    # preset the integrator so that qd(0) = kp e0 + I0 = 0, i.e. ed(0) = 0 (unit response)
    t, e, _ = run(VelocityPI(kp, ki), [0.0], hold([e0]), 6.0, preset=[-kp * e0])
    predicted = design.overshoot_second_order(zeta)
    # forward Euler moves the decay rate by w^2 dt / 2, the overshoot by pi w^2 dt/(2 w_d)
    w_d = w * math.sqrt(1 - zeta ** 2)
    tol = 2 * predicted * math.pi * w ** 2 * DT / (2 * w_d)
    assert metrics.overshoot(e[:, 0], 0.0) == pytest.approx(predicted, abs=tol)
    # natural start: ed(0) = -kp e0, compare with the closed form. The sampled loop is a
    # first-order method (Euler, plus the one-sample integrator lag of the control_toolbox
    # order), so its error is O(dt): below kp^2 dt |e0| and halving when dt halves.
    errors = []
    for dt in (2 * DT, DT):
        t, e, _ = run(VelocityPI(kp, ki), [0.0], hold([e0]), 6.0, dt=dt)
        closed = design.second_order_error_response(t, w, zeta, e0, -kp * e0)
        errors.append(np.abs(e[:, 0] - closed).max())
    assert errors[1] < kp ** 2 * DT * e0
    assert errors[0] / errors[1] == pytest.approx(2.0, rel=0.05)


def test_velocity_limit_and_conditional_integration():
    kp, ki, v_max = 10.0, 25.0, 0.2
    law = VelocityPI(kp, ki, v_max=v_max)
    t, e, v = run(law, [0.0], hold([1.0]), 10.0)
    assert np.abs(v).max() <= v_max + 1e-15
    saturated_and_pushing = (np.abs(v[:, 0]) >= v_max) & (e[:, 0] > 0)
    assert saturated_and_pushing[:4000].all()            # 1 rad at 0.2 rad/s: ~ 5 s clamped
    _, e_none, v_none = run(VelocityPI(kp, ki, v_max=v_max, antiwindup='none'), [0.0],
                            hold([1.0]), 10.0)
    assert np.abs(v_none).max() <= v_max + 1e-15
    over = metrics.overshoot(e[:, 0], 0.0)
    over_none = metrics.overshoot(e_none[:, 0], 0.0)
    assert over_none > 20.0                              # wound-up integrator
    assert over < 0.2 * over_none
    assert abs(e[-1, 0]) < 1e-3


def test_conditional_integration_freezes_the_integrator_while_clamped():
    law = VelocityPI(10.0, 25.0, v_max=0.2)
    q = np.zeros(1)
    law.reset(RobotState(0.0, q, q))
    for k in range(1, 100):
        law.update(k * DT, RobotState(k * DT, q, q), JointReference.hold([1.0]))
    np.testing.assert_array_equal(law.pid.i_term, [0.0])


def test_per_joint_limits_and_validation():
    law = VelocityPIFeedforward([1.0, 2.0], [0.5, 0.5], v_max=[0.1, 3.0])
    q = np.zeros(2)
    law.reset(RobotState(0.0, q, q))
    ref = JointReference(np.ones(2), np.full(2, 0.05), np.zeros(2))
    v = law.update(0.0, RobotState(0.0, q, q), ref)
    # qd_d + kp e (integral still 0): 1.05 clamped to 0.1 on joint 0, 2.05 free on joint 1
    np.testing.assert_allclose(v, [0.1, 2.05])
    np.testing.assert_array_equal(law.pid.saturated, [True, False])
    with pytest.raises(ValueError, match='v_max'):
        VelocityP(1.0, v_max=0.0)
    with pytest.raises(ValueError, match='>= 0'):
        VelocityP(-1.0)
    with pytest.raises(ValueError, match='time went backwards'):
        law.update(-1.0, RobotState(0.0, q, q), JointReference.hold(q))
