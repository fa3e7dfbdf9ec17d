"""Tests of the joint-space torque laws and independent joint control (pure numpy).

The robot is an analytic planar 2R arm in a vertical plane (``Planar2R``, a fake
``DynamicsModel``), integrated with RK4 while the law's torque is held over each control
period ``dt`` (zero-order hold, as a 1 kHz controller does).
"""

from pathlib import Path
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:  # source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'src' / 'robot_control_py'))

from robot_control_py import design  # noqa: E402
from robot_control_py.laws.base import ControlLaw, JointReference, RobotState  # noqa: E402
from robot_control_py.laws.independent_joint import (  # noqa: E402
    computed_disturbance, independent_joint_gains, IndependentJointLaw, link_side_gains,
    MotorModel, steady_state_error)
from robot_control_py.laws.joint_space import (  # noqa: E402
    ComputedTorque, DynamicsModel, Feedforward, JointPID, PDGravity)

DT = 1e-3


class Planar2R:
    """Planar 2R arm, vertical plane; q1 from the horizontal x axis, q2 relative; gravity -y.

    Point links with centres of mass at ``lc`` and inertias ``inertia`` about them; optional
    diagonal ``armature`` (reflected rotor inertia ``r^2 J_m``) and viscous friction ``b``.
    """

    def __init__(self, m=(2.0, 1.5), l1=1.0, lc=(0.5, 0.4), inertia=(0.1, 0.05), g=9.81,
                 b=(0.2, 0.1), armature=(0.0, 0.0), mass_scale=1.0):
        self.m1, self.m2 = (mass_scale * np.asarray(m, dtype=float)).tolist()
        self.I1, self.I2 = (mass_scale * np.asarray(inertia, dtype=float)).tolist()
        self.l1, (self.lc1, self.lc2), self.g = l1, lc, g
        self.b = np.asarray(b, dtype=float)
        self.armature = np.diag(np.asarray(armature, dtype=float))

    def mass(self, q):
        c2 = np.cos(q[1])
        m2, l1, lc1, lc2 = self.m2, self.l1, self.lc1, self.lc2
        m11 = (self.m1 * lc1 ** 2 + self.I1 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2)
               + self.I2)
        m12 = m2 * (lc2 ** 2 + l1 * lc2 * c2) + self.I2
        m22 = m2 * lc2 ** 2 + self.I2
        return np.array([[m11, m12], [m12, m22]]) + self.armature

    def gravity(self, q):
        c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
        return self.g * np.array([(self.m1 * self.lc1 + self.m2 * self.l1) * c1
                                  + self.m2 * self.lc2 * c12, self.m2 * self.lc2 * c12])

    def nle(self, q, dq):
        h = self.m2 * self.l1 * self.lc2 * np.sin(q[1])
        return np.array([-h * (2 * dq[0] * dq[1] + dq[1] ** 2), h * dq[0] ** 2]) \
            + self.gravity(q)

    def friction(self, dq):
        return self.b * dq

    def energy(self, q, dq):
        potential = self.g * ((self.m1 * self.lc1 + self.m2 * self.l1) * np.sin(q[0])
                              + self.m2 * self.lc2 * np.sin(q[0] + q[1]))
        return 0.5 * dq @ self.mass(q) @ dq + potential

    def forward(self, q, dq, tau):
        return np.linalg.solve(self.mass(q), tau - self.nle(q, dq) - self.friction(dq))


class Joint1:
    """One joint ``J qdd + B qd = tau - d`` with a constant load ``d`` (fake DynamicsModel)."""

    def __init__(self, J, B, d=0.0):
        self.J, self.B, self.d = float(J), float(B), float(d)

    def mass(self, q):
        return np.array([[self.J]])

    def nle(self, q, dq):
        return np.array([self.d])

    def gravity(self, q):
        return np.array([self.d])

    def friction(self, dq):
        return self.B * np.asarray(dq)

    def forward(self, q, dq, tau):
        return (tau - self.d - self.B * dq) / self.J


def simulate(law, plant, q0, ref, T, dt=DT, dq0=None, tau_ext=None):
    """Closed loop with zero-order-hold torque and RK4 plant; returns a dict of arrays."""
    q = np.array(q0, dtype=float)
    n = q.size
    dq = np.zeros(n) if dq0 is None else np.array(dq0, dtype=float)
    ext = np.zeros(n) if tau_ext is None else np.asarray(tau_ext, dtype=float)
    law.reset(RobotState(0.0, q.copy(), dq.copy()))
    steps = int(round(T / dt))
    out = {k: np.empty((steps + 1, n)) for k in ('q', 'dq', 'tau', 'qd')}
    for k in range(steps + 1):
        t = k * dt
        r = ref(t)
        tau = law.update(t, RobotState(t, q.copy(), dq.copy()), r)
        out['q'][k], out['dq'][k], out['tau'][k], out['qd'][k] = q, dq, tau, r.q
        u = tau + ext

        def f(x):
            return np.concatenate([x[n:], plant.forward(x[:n], x[n:], u)])
        x = np.concatenate([q, dq])
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        q, dq = x[:n], x[n:]
    out['t'] = np.arange(steps + 1) * dt
    out['e'] = out['qd'] - out['q']
    return out


def hold(q):
    q = np.asarray(q, dtype=float)
    return lambda t: JointReference.hold(q)


def wave(q0, A, W):
    """q_d = q0 + A (1 - cos(W t)): starts at rest at q0."""
    q0, A = np.asarray(q0, dtype=float), np.asarray(A, dtype=float)
    return lambda t: JointReference(q0 + A * (1 - np.cos(W * t)), A * W * np.sin(W * t),
                                    A * W ** 2 * np.cos(W * t))


Q_D = np.array([0.5, 0.4])


# -- the fake model --------------------------------------------------------------------------

def test_fake_model_is_a_consistent_dynamics_model():
    plant = Planar2R(b=(0.0, 0.0))
    assert isinstance(plant, DynamicsModel)
    assert not isinstance(object(), DynamicsModel)
    # free motion (zero torque) conserves energy only if M, C and g are mutually consistent
    zero = ControlLaw()
    zero.update = lambda t, state, reference, wrench=None: np.zeros(2)
    out = simulate(zero, plant, [0.3, 0.5], hold(np.zeros(2)), 1.0, dq0=[1.0, -2.0])
    energy = [plant.energy(q, dq) for q, dq in zip(out['q'], out['dq'])]
    assert np.ptp(energy) < 1e-6 * abs(energy[0])
    assert np.ptp(out['q'][:, 1]) > 0.5                    # and it did move
    with pytest.raises(TypeError, match='lacks'):
        PDGravity(object(), 1.0, 1.0)


# -- computed torque -------------------------------------------------------------------------

@pytest.mark.parametrize('w', [5.0, 20.0])
def test_computed_torque_error_is_critically_damped(w):
    plant = Planar2R()
    e0 = np.array([0.3, -0.2])
    out = simulate(ComputedTorque(plant, w ** 2, 2 * w), plant, Q_D - e0, hold(Q_D), 8.0 / w)
    u = w * out['t']
    expected = np.outer((1 + u) * np.exp(-u), e0)
    # The ZOH holds the servo acceleration a = kp e + kd ed for dt, to first order a delay of
    # dt/2. The perturbation d then solves dd'' + 2w d' + w^2 d = (dt/2)(w^2 e' + 2w e'') on
    # the nominal e = e0 (1 + u) exp(-u), u = w t, whose solution is
    # d = (dt/2) w e0 exp(-u) (u^3/6 - u^2): at most 0.19 w dt |e0|. 25 % more is allowed for
    # the change of M(q) and h(q, dq) within a step (joint coupling).
    bound = 0.5 * DT * w * np.abs(e0) * np.abs(np.exp(-u) * (u ** 3 / 6 - u ** 2)).max()
    deviation = np.abs(out['e'] - expected).max(axis=0)
    assert np.all(deviation <= 1.25 * bound)
    assert np.all(deviation >= 0.75 * bound)             # the error model is the right one
    assert np.all(out['e'] * np.sign(e0) > -1e-3 * np.abs(e0))     # no overshoot


def test_computed_torque_with_a_wrong_model_misses_the_response():
    plant = Planar2R()
    e0 = np.array([0.3, -0.2])
    w = 10.0
    law = ComputedTorque(Planar2R(mass_scale=0.8), w ** 2, 2 * w)
    out = simulate(law, plant, Q_D - e0, hold(Q_D), 1.0)
    u = w * out['t']
    expected = np.outer((1 + u) * np.exp(-u), e0)
    assert np.abs(out['e'] - expected).max() > 10 * 0.19 * w * DT * np.abs(e0).max()


def test_computed_torque_constant_disturbance_and_integral_action():
    # plant: M qdd + h = tau + d_ext; with a = kp e + kd ed the error settles where
    # kp e = -M(q)^-1 d_ext (seed 000: e_ss = a_dist / kp)
    plant = Planar2R()
    d_ext = np.array([2.0, -0.5])
    w = 10.0
    out = simulate(ComputedTorque(plant, w ** 2, 2 * w), plant, Q_D, hold(Q_D), 2.0,
                   tau_ext=d_ext)
    q_ss = out['q'][-1]
    e_ss = -np.linalg.solve(plant.mass(q_ss), d_ext) / w ** 2
    np.testing.assert_allclose(out['e'][-1], e_ss, atol=1e-6)
    assert np.abs(e_ss).min() > 1e-2
    # PID servo, Ki inside the seed-000 matrix condition: the error goes to zero (slowest
    # roots of s^3 + 20 s^2 + 100 s + 600: -1.95 +- 5.8j, so exp(-1.95 * 6) ~ 1e-5 is left)
    ki = 0.3 * design.pid_matrix_bound(np.full(2, w ** 2), np.full(2, 2 * w))
    out = simulate(ComputedTorque(plant, w ** 2, 2 * w, ki=ki), plant, Q_D, hold(Q_D), 6.0,
                   tau_ext=d_ext)
    assert np.abs(out['e'][-1]).max() < 1e-3 * np.abs(e_ss).max()


def test_computed_torque_tracks_a_trajectory_and_clamps_acceleration():
    plant = Planar2R()
    ref = wave([0.2, 0.3], [0.4, -0.5], 3.0)
    w = 20.0
    out = simulate(ComputedTorque(plant, w ** 2, 2 * w), plant, [0.2, 0.3], ref, 2.0)
    # Started on the trajectory, only the ZOH error remains: the held torque lags the needed
    # tau_d(t) = M qdd_d + h by dt/2 on average, an acceleration error (dt/2) M^-1 dtau_d/dt
    # that the critically damped loop (impulse response t exp(-w t), integral 1/w^2) turns
    # into |e| <= (dt/2) max|M^-1 dtau_d/dt| / w^2.
    ff, rest = Feedforward(plant), RobotState(0.0, np.zeros(2), np.zeros(2))
    tau_d = np.array([ff.update(t, rest, ref(t)) for t in out['t']])
    dtau = np.gradient(tau_d, out['t'], axis=0)
    acc = np.array([np.linalg.solve(plant.mass(ref(t).q), g) for t, g in zip(out['t'], dtau)])
    bound = 0.5 * DT * np.abs(acc).max(axis=0) / w ** 2
    assert np.all(np.abs(out['e']).max(axis=0) <= 1.25 * bound)
    assert np.all(np.abs(out['e']).max(axis=0) >= 0.5 * bound)
    law = ComputedTorque(plant, 400.0, 40.0, u_min=-5.0, u_max=5.0)
    q, dq = np.array([0.0, 0.0]), np.array([0.1, 0.0])
    law.reset(RobotState(0.0, q, dq))
    tau = law.update(0.0, RobotState(0.0, q, dq), JointReference(
        np.array([1.0, 0.001]), np.zeros(2), np.array([0.0, 0.1])))
    a = np.array([5.0, 400.0 * 0.001 + 0.1])            # joint 0 clamped at 5 rad/s^2
    np.testing.assert_allclose(tau, plant.mass(q) @ a + plant.nle(q, dq) + plant.friction(dq))
    np.testing.assert_array_equal(law.pid.saturated, [True, False])


# -- PD, PD + gravity, PID -----------------------------------------------------------------

def test_pd_without_gravity_compensation_leaves_kp_inverse_g():
    plant = Planar2R()
    kp, kd = np.array([60.0, 30.0]), np.array([20.0, 6.0])
    out = simulate(PDGravity(plant, kp, kd, gravity_compensation=False), plant, Q_D,
                   hold(Q_D), 5.0)
    e_ss, q_ss = out['e'][-1], out['q'][-1]
    np.testing.assert_allclose(e_ss, design.steady_state_error_joint_pd(kp, plant.gravity(q_ss)),
                               atol=1e-6)
    assert np.abs(e_ss).min() > 0.05                     # a real, large offset
    out = simulate(PDGravity(plant, kp, kd), plant, Q_D - 0.2, hold(Q_D), 5.0)
    assert np.abs(out['e'][-1]).max() < 1e-5             # gravity compensation: e_ss = 0


def test_joint_pid_integral_removes_the_gravity_error():
    plant = Planar2R()
    kp, kd = np.array([60.0, 30.0]), np.array([20.0, 6.0])
    # seed-002 per-joint bound with the largest diagonal inertia (M_11 <= 3.59, M_22 = 0.29);
    # the decoupled bound ignores the coupling and the destabilising gravity gradient above
    # the horizontal, hence the factor 0.1 (0.3 still converges, 0.5 oscillates)
    m_max = np.array([3.59, 0.29])
    assert np.all(np.diag(Planar2R().mass([0.0, 0.0])) == pytest.approx(m_max, abs=5e-3))
    ki = 0.1 * design.pid_ki_upper_bound(kp, kd, m_max)
    out = simulate(JointPID(kp, ki, kd), plant, Q_D, hold(Q_D), 8.0)
    assert np.abs(out['e'][-1]).max() < 1e-4
    pd = simulate(JointPID(kp, 0.0, kd), plant, Q_D, hold(Q_D), 4.0)
    assert np.abs(pd['e'][-1]).min() > 0.05


# -- feed-forward ----------------------------------------------------------------------------

def test_feedforward_is_inverse_dynamics_on_the_reference():
    plant = Planar2R()
    ref = JointReference(np.array([0.3, -0.4]), np.array([0.5, 1.0]), np.array([-2.0, 3.0]))
    state = RobotState(0.0, np.zeros(2), np.zeros(2))
    expected = plant.mass(ref.q) @ ref.ddq + plant.nle(ref.q, ref.dq)
    np.testing.assert_allclose(Feedforward(plant).update(0.0, state, ref),
                               expected + plant.b * ref.dq)
    np.testing.assert_allclose(Feedforward(plant, friction=False).update(0.0, state, ref),
                               expected)


def test_feedforward_tracks_only_with_a_perfect_model():
    plant = Planar2R()
    ref = wave([-1.2, 0.3], [0.3, 0.4], 2.0)
    good = [np.abs(simulate(Feedforward(plant), plant, [-1.2, 0.3], ref, 1.5, dt=dt)['e']).max()
            for dt in (DT, DT / 2)]
    bad = simulate(Feedforward(Planar2R(mass_scale=0.8)), plant, [-1.2, 0.3], ref, 1.5)
    # perfect model: only the ZOH error, first order in dt (halves with dt), ~ 1e-3 rad
    assert good[0] < 5e-3
    assert good[0] / good[1] == pytest.approx(2.0, rel=0.1)
    assert np.abs(bad['e']).max() > 20 * good[0]         # no feedback: model errors stay


# -- reset, velocity estimation ----------------------------------------------------------

def test_reset_is_bumpless_with_differenced_velocity():
    plant = Planar2R()
    kp, kd = np.array([50.0, 20.0]), np.array([5.0, 2.0])
    law = PDGravity(plant, kp, kd, velocity='difference')
    q = np.array([1.0, -0.7])                  # far from 0: an unseeded difference spikes
    law.reset(RobotState(10.0, q, np.zeros(2)))
    # the filter is seeded with state.q: the first difference is already the true velocity
    step = np.array([1e-4, -2e-4])
    for k in (1, 2):
        qk = q + k * step
        tau = law.update(10.0 + k * DT, RobotState(10.0 + k * DT, qk, np.zeros(2)),
                         JointReference.hold(Q_D))
        np.testing.assert_allclose(tau, kp * (Q_D - qk) - kd * step / DT + plant.gravity(qk))
    # a new reset at rest gives a pure P + gravity command, without a derivative kick
    law.reset(RobotState(20.0, q, np.zeros(2)))
    tau = law.update(20.0 + DT, RobotState(20.0 + DT, q, np.zeros(2)), JointReference.hold(Q_D))
    np.testing.assert_allclose(tau, kp * (Q_D - q) + plant.gravity(q))
    with pytest.raises(ValueError, match='time went backwards'):
        law.update(0.0, RobotState(0.0, q, np.zeros(2)), JointReference.hold(Q_D))


def test_differenced_velocity_gives_nearly_the_measured_response():
    plant = Planar2R()
    e0, w = np.array([0.3, -0.2]), 10.0
    fc = 200.0
    runs = [simulate(ComputedTorque(plant, w ** 2, 2 * w, velocity=v, velocity_cutoff_hz=c),
                     plant, Q_D - e0, hold(Q_D), 0.8)
            for v, c in (('measured', None), ('difference', None), ('difference', fc))]
    # A velocity estimate delayed by T_d perturbs the servo by kd T_d e''; on the nominal
    # e0 (1 + u) exp(-u) this gives d = -2 T_d w e0 exp(-u) (u^2/2 - u^3/6), at most
    # 0.1306 * 2 T_d w |e0|. Backward difference: T_d = dt/2; with the exact-discretised
    # low-pass T_d = 1/(2 pi fc) (filter lag tau - dt/2, plus dt/2). Up to 40 % more is
    # allowed for the joint coupling.
    for run, delay in ((runs[1], DT / 2), (runs[2], 1.0 / (2 * np.pi * fc))):
        predicted = 0.1306 * 2 * delay * w * np.abs(e0)
        deviation = np.abs(run['e'] - runs[0]['e']).max(axis=0)
        assert np.all(deviation <= 1.4 * predicted)
        assert np.all(deviation >= 0.8 * predicted)


# -- independent joint control (seed 001) ----------------------------------------------------

MOTOR = dict(r=100.0, J_m=1e-4, B_m=1e-5, K_m=0.05, K_b=0.05, R=2.0)


def test_motor_model_effective_parameters_and_gains():
    motor = MotorModel(**MOTOR)
    d_kk = 2.0
    assert motor.J_eff(d_kk) == pytest.approx(1e-4 + 2.0 / 100.0 ** 2)
    assert motor.B_eff == pytest.approx(1e-5 + 0.05 * 0.05 / 2.0)
    assert motor.K == pytest.approx(0.025)
    kp, kv = independent_joint_gains(motor, d_kk, omega=20.0, zeta=1.0)
    assert kp == pytest.approx(20.0 ** 2 * 3e-4 / 0.025)                 # K Kp = w^2 J_eff
    assert kv == pytest.approx((2 * 20.0 * 3e-4 - motor.B_eff) / 0.025)  # K Kv = 2 z w J - B
    kp_l, kd_l = link_side_gains(motor, d_kk, 20.0)
    assert kp_l == pytest.approx(20.0 ** 2 * motor.link_inertia(d_kk))
    assert motor.link_torque(motor.voltage(3.0)) == pytest.approx(3.0)
    with pytest.raises(ValueError, match='raise omega or zeta'):
        independent_joint_gains(motor, d_kk, omega=0.5)
    with pytest.raises(ValueError, match='MotorModel.r'):
        MotorModel(r=0.0)


def test_independent_joint_pd_error_and_steady_state_offset():
    motor = MotorModel(**MOTOR)
    d_kk, w = 2.0, 20.0
    J_l, B_l = float(motor.link_inertia(d_kk)), float(motor.link_damping)
    # no load: critically damped link error e0 (1 + w t) exp(-w t), ZOH bound as above
    law = IndependentJointLaw(motor, d_kk, w, trajectory_feedforward=False)
    e0 = 0.1
    out = simulate(law, Joint1(J_l, B_l), [0.0], hold([e0]), 0.5)
    u = w * out['t']
    assert np.abs(out['e'][:, 0] - e0 * (1 + u) * np.exp(-u)).max() < 1.25 * 0.19 * w * DT * e0
    # constant link load d: motor-side disturbance d / r, e_ss(motor) = (d/r) / (K Kp)
    d = 5.0
    out = simulate(IndependentJointLaw(motor, d_kk, w), Joint1(J_l, B_l, d), [0.0],
                   hold([0.0]), 1.0)
    e_motor = motor.r * out['e'][-1, 0]
    assert e_motor == pytest.approx(float(steady_state_error(d / motor.r, motor.K,
                                                             law.kp_motor)), rel=1e-6)
    assert e_motor == pytest.approx(float(motor.r) * d / float(law.kp), rel=1e-6)  # r d/kp_l
    # integral action removes it (ki well inside the third-order bound)
    bound = design.pid_ki_upper_bound(float(law.kp), float(law.kd), J_l, B_l)
    out = simulate(IndependentJointLaw(motor, d_kk, w, ki=0.2 * bound), Joint1(J_l, B_l, d),
                   [0.0], hold([0.0]), 3.0)
    assert abs(out['e'][-1, 0]) < 1e-3 * abs(e_motor / float(motor.r))
    with pytest.raises(ValueError, match='stability bound'):
        IndependentJointLaw(motor, d_kk, w, ki=1.1 * bound)


def test_computed_disturbance_formula():
    link = Planar2R()
    q, dq, ddq = np.array([0.3, 0.7]), np.array([0.5, -1.0]), np.array([2.0, -3.0])
    D = link.mass(q)
    expected = np.array([D[0, 1] * ddq[1], D[1, 0] * ddq[0]]) + link.nle(q, dq)
    np.testing.assert_allclose(computed_disturbance(q, dq, ddq, link.mass, link.nle), expected)
    np.testing.assert_allclose(
        computed_disturbance(q, dq, ddq, link.mass, link.nle, r=[100.0, 50.0]),
        expected / [100.0, 50.0])


def test_computed_disturbance_feedforward_improves_tracking():
    motor = MotorModel(r=[100.0, 80.0], J_m=[2e-4, 1.5e-4], B_m=1e-4, K_m=0.1, K_b=0.02,
                       R=1.0)
    link = Planar2R(b=(0.0, 0.0))
    plant = Planar2R(b=motor.link_damping, armature=motor.r ** 2 * motor.J_m)
    q0 = np.array([0.2, 0.3])
    d_kk = np.diag(link.mass(q0 + [0.3, -0.4]))         # the average over the motion
    ref = wave(q0, [0.3, -0.4], 3.0)
    errors = {}
    for ff in (False, True):
        law = IndependentJointLaw(motor, d_kk, 20.0, mass=link.mass, bias=link.nle,
                                  disturbance_feedforward=ff)
        out = simulate(law, plant, q0, ref, 2.0)
        errors[ff] = np.sqrt(np.mean(out['e'] ** 2, axis=0))
    assert np.all(errors[True] < 0.1 * errors[False])
    assert np.all(errors[False] > 1e-3)                 # the coupling matters without d_d
