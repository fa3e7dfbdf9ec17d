"""Closed-loop tests of the joint laws in MuJoCo, no ROS: the closed loops against theory.

Plants:

* the Franka Panda in ``robot_sim_py.sim_core.SimCore`` (MuJoCo, 1 ms step, effort drives),
  controlled by laws built on the Pinocchio model of the same URDF (M and h agree to 1e-15);
* a single pendulum: the double pendulum with joint2 locked at 0 (a reduced Pinocchio model,
  compiled to MuJoCo by ``robot_control_py.model.build_mujoco``), i.e. the one-joint plant
  ``m qdd + b qd + g(q) = tau`` with constant ``m`` (kg m^2), the URDF damping ``b`` and
  ``g(q) = -A sin q``. Around the set-point ``q* = pi/2`` the gravity load is largest and
  its slope ``dg/dq`` is zero, so the linearised PID error dynamics are exactly seed 002's
  ``m e''' + (b + kd) e'' + kp e' + ki e = 0`` (Modern Robotics 11.4.1).

The torque computed from the state at step k acts over [t_k, t_k+1] (zero-order hold), and
MuJoCo integrates semi-implicitly (``v+ = v + dt a``, ``q+ = q + dt v+``). For the computed
torque error dynamics ``edd + kd ed + kp e = 0`` that sampled loop is exactly the recursion
``v+ = v - dt (kp e + kd v)``, ``e+ = e + dt v+`` (``discrete_error``), a first-order method:
its error against the continuous solution is at most ``w dt |e0|`` (checked below, it is
0.2-0.4 ``w dt |e0|`` for these damping ratios), which is the tolerance of the analytic curves.
"""

import dataclasses

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robot_control_py import design, metrics
from robot_control_py.laws.base import JointReference, RobotState
from robot_control_py.laws.joint_space import ComputedTorque, JointPID, PDGravity
from robot_control_py.model import build_mujoco, Dynamics, load_robot
from robot_sim_py.sim_core import SimCore

pytestmark = pytest.mark.sim

DT = 1e-3
#: Initial error of the panda tests, rad (signs mixed so that the joints interact).
E0 = np.array([0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.1])


@pytest.fixture(scope='module')
def panda():
    """SimCore panda and the controller's exact Pinocchio dynamics."""
    sim = SimCore('panda', timestep=DT)
    return sim, Dynamics(load_robot('panda'))


def run_sim(sim, law, q0, reference, duration):
    """Run ``law`` on ``sim`` from rest at ``q0``; return times, errors (N+1, n), last state."""
    sim.reset(q0)
    state = sim.state()
    law.reset(state)
    steps = int(round(duration / DT))
    t = np.empty(steps + 1)
    e = np.empty((steps + 1, sim.n))
    for k in range(steps + 1):
        state = sim.state()
        t[k], e[k] = state.t, reference.q - state.q
        if k < steps:
            sim.step(law.update(state.t, state, reference))
    return t - t[0], e, state


def discrete_error(kp, kd, steps, e0=1.0):
    """Error of the sampled loop: ZOH acceleration -kp e - kd v, semi-implicit Euler."""
    out = np.empty(steps + 1)
    e, v = e0, 0.0
    for k in range(steps + 1):
        out[k] = e
        v = v - DT * (kp * e + kd * v)
        e = e + DT * v
    return out


# -- computed torque: the error follows the second-order closed forms -------------------------

@pytest.mark.parametrize('zeta', [1.0, 0.5, 2.0])
def test_computed_torque_follows_analytic_error(panda, zeta):
    sim, dyn = panda
    w = 20.0
    home = sim.robot.home
    t, e, _ = run_sim(sim, ComputedTorque(dyn, w * w, 2 * zeta * w), home - E0,
                      JointReference.hold(home), 1.0)
    analytic = np.stack([design.second_order_error_response(t, w, zeta, e0) for e0 in E0],
                        axis=1)
    if zeta == 1.0:  # the seed's critically damped curve, written out
        np.testing.assert_allclose(analytic, E0 * ((1 + w * t) * np.exp(-w * t))[:, None],
                                   atol=1e-15)
    # 1) every joint follows the analytic curve within the first-order sampling error w dt
    tol = w * DT * np.abs(E0)
    dev = np.abs(e - analytic).max(axis=0)
    assert np.all(dev <= tol), (dev, tol)
    # ... and that bound is not vacuous: the sampled recursion itself deviates by > w dt / 10
    disc = discrete_error(w * w, 2 * zeta * w, len(t) - 1)
    gap = np.abs(disc - analytic[:, 0] / E0[0]).max()
    assert 0.1 * w * DT < gap <= w * DT
    # 2) the nonlinear, coupled arm is the decoupled linear recursion: the only mismatch is
    #    MuJoCo's implicit joint damping (the law cancels b dq_k, MuJoCo applies b dq_k+1):
    #    it solves (M + dt b) a = M a_des, a relative acceleration error of at most
    #    dt b ||M^-1||_2 (x2 for M varying along the 0.1 rad path)
    M = dyn.mass(home)
    rel = 2 * DT * sim.robot.damping.max() * np.linalg.norm(np.linalg.inv(M), 2)
    dev_disc = np.abs(e - np.outer(disc, E0)).max() / np.abs(E0).max()
    assert dev_disc <= rel, (dev_disc, rel)
    assert rel < 0.1 * w * DT                     # ... far inside the sampling tolerance


@pytest.mark.parametrize('zeta', [1.0, 0.7, 2.0])
def test_computed_torque_settling_time_matches_analytic(panda, zeta):
    sim, dyn = panda
    w = 20.0
    home = sim.robot.home
    t, e, _ = run_sim(sim, ComputedTorque(dyn, w * w, 2 * zeta * w), home - E0,
                      JointReference.hold(home), 1.5)
    measured = metrics.settling_time(t, e, e_ss=0.0)
    exact = design.settling_time_second_order_exact(w, zeta)
    assert np.all(np.abs(measured / exact - 1.0) < 0.10), (measured, exact)


def test_computed_torque_with_model_error_leaves_predicted_offset(panda):
    """A controller model with 20 % more mass over-compensates gravity.

    At rest ``tau = M^(q) kp e + g^(q) = g(q)``, so ``e_ss = kp^-1 M^(q)^-1 (g(q) - g^(q))``
    (hats: the controller's model, built with ``mass_scale`` 1.2; q where the arm rests).
    """
    sim, dyn = panda
    w, home = 20.0, sim.robot.home
    wrong = Dynamics(load_robot('panda', mass_scale=1.2))
    t, e, state = run_sim(sim, ComputedTorque(wrong, w * w, 2 * w), home - E0,
                          JointReference.hold(home), 3.0)
    q = state.q
    expected = np.linalg.solve(wrong.mass(q), dyn.gravity(q) - wrong.gravity(q)) / (w * w)
    assert np.abs(state.dq).max() < 1e-9
    np.testing.assert_allclose(e[-1], expected, rtol=0, atol=1e-9)
    assert np.abs(expected).max() > 1e-2          # 0.016 rad on joint 4: not negligible
    # and the transient is visibly off the exact-model curve
    analytic = np.outer((1 + w * t) * np.exp(-w * t), E0)
    assert np.abs(e - analytic).max() > w * DT * np.abs(E0).max()


# -- PD with and without gravity compensation ------------------------------------------------

def physical_pd_gains(dyn, robot, w, zeta=1.0):
    """Independent joint PD on the panda (seed 001): kp = w^2 J_eff, kd = 2 zeta w J_eff - B."""
    j_eff = np.diag(dyn.mass(robot.home))
    return w * w * j_eff, 2 * zeta * w * j_eff - robot.damping


def test_pd_without_gravity_compensation_leaves_kp_inverse_g(panda):
    sim, dyn = panda
    home = sim.robot.home
    kp, kd = physical_pd_gains(dyn, sim.robot, 20.0)
    _, e, state = run_sim(sim, PDGravity(dyn, kp, kd, gravity_compensation=False), home,
                          JointReference.hold(home), 3.0)
    # At rest kp e = g(q) exactly (seed 003); g is evaluated where the arm came to rest.
    expected = design.steady_state_error_joint_pd(kp, dyn.gravity(state.q))
    assert np.abs(state.dq).max() < 1e-9          # it has come to rest
    np.testing.assert_allclose(e[-1], expected, rtol=0, atol=1e-9)
    assert np.abs(expected).max() > 0.05          # the error is real: 0.09 rad on joint 6


def test_pd_with_gravity_compensation_has_no_steady_state_error(panda):
    sim, dyn = panda
    home = sim.robot.home
    kp, kd = physical_pd_gains(dyn, sim.robot, 20.0)
    _, e, state = run_sim(sim, PDGravity(dyn, kp, kd, gravity_compensation=True), home - E0,
                          JointReference.hold(home), 3.0)
    assert np.abs(e[-1]).max() < 1e-9
    assert np.abs(state.dq).max() < 1e-9


# -- PID on one joint: integral action, the Routh-Hurwitz bound, anti-windup ------------------

class Pendulum:
    """The one-joint plant (see the module docstring), stepped with MuJoCo."""

    def __init__(self):
        full = load_robot('double_pendulum')
        model = pin.buildReducedModel(full.model, [full.model.getJointId('joint2')],
                                      np.zeros(2))
        self.robot = dataclasses.replace(
            full, model=model, joint_names=tuple(model.names[1:]), lower=full.lower[:1],
            upper=full.upper[:1], velocity_limit=full.velocity_limit[:1],
            effort_limit=full.effort_limit[:1], damping=np.array(model.damping),
            home=full.home[:1], ee_frame_id=model.getFrameId(full.ee_frame),
            flange_frame_id=model.getFrameId(full.flange_frame))
        self.mj = build_mujoco(self.robot, timestep=DT)
        self.data = mujoco.MjData(self.mj)
        self.dyn = Dynamics(self.robot)
        self.m = float(self.dyn.mass(np.zeros(1))[0, 0])
        self.b = float(self.robot.damping[0])
        self.limit = self.robot.effort_limit
        self.q_star = np.pi / 2
        self.g_star = float(self.dyn.gravity(np.array([self.q_star]))[0])

    def run(self, law, q0, duration, i_term=None):
        """Hold ``q_star`` from rest at ``q0``; return times, errors and torques."""
        mj, d = self.mj, self.data
        mujoco.mj_resetData(mj, d)
        d.qpos[:] = q0
        mujoco.mj_forward(mj, d)
        law.reset(RobotState(d.time, d.qpos.copy(), d.qvel.copy()))
        if i_term is not None:
            law.pid.i_term[:] = i_term
        ref = JointReference.hold(np.array([self.q_star]))
        steps = int(round(duration / DT))
        t, e, u = np.empty(steps + 1), np.empty(steps + 1), np.empty(steps)
        for k in range(steps + 1):
            state = RobotState(d.time, d.qpos.copy(), d.qvel.copy())
            t[k], e[k] = state.t, self.q_star - state.q[0]
            if k < steps:
                u[k] = law.update(state.t, state, ref)[0]
                d.ctrl[:] = u[k]
                mujoco.mj_step(mj, d)
        return t, e, u

    def gains(self, w, zeta=1.0):
        """kp = w^2 m, kd = 2 zeta w m - b and the bound (b + kd) kp / m = 2 zeta w^3 m."""
        kp, kd = w * w * self.m, 2 * zeta * w * self.m - self.b
        return kp, kd, design.pid_ki_upper_bound(kp, kd, self.m, self.b)


@pytest.fixture(scope='module')
def pendulum():
    p = Pendulum()
    # the plant is what the docstring says: constant m, g = -A sin q with dg/dq(q*) = 0
    for q in (0.3, 1.2, 2.5):
        assert p.dyn.mass(np.array([q]))[0, 0] == pytest.approx(p.m, rel=1e-12)
    dg = (p.dyn.gravity(np.array([p.q_star + 1e-6])) - p.dyn.gravity(
        np.array([p.q_star - 1e-6])))[0] / 2e-6
    assert abs(dg) < 1e-4 * abs(p.g_star)         # 6e-6 N m/rad, vs kp = 14 N m/rad
    return p


def test_pid_removes_the_steady_state_error(pendulum):
    p = pendulum
    w = 30.0
    kp, kd, bound = p.gains(w)
    ki = 0.3 * bound
    # PD leaves the gravity error g*/kp (0.054 rad); PID starts there with an empty integrator
    # (g evaluated where it rests: the fixed point e = g(q* - e) / kp, seed 003)
    _, e_pd, _ = p.run(PDGravity(p.dyn, kp, kd, gravity_compensation=False), p.q_star, 3.0)
    g_rest = p.dyn.gravity(np.array([p.q_star - e_pd[-1]]))[0]
    e_ss_pd = design.steady_state_error_joint_pd(kp, g_rest)
    assert e_pd[-1] == pytest.approx(e_ss_pd, rel=1e-6)
    assert abs(e_ss_pd) > 0.05
    t, e, _ = p.run(JointPID(kp, ki, kd, u_min=-p.limit, u_max=p.limit), p.q_star, 3.0)
    # the slowest root of m s^3 + (b + kd) s^2 + kp s + ki bounds the decay of what is left
    sigma = np.roots([p.m, p.b + kd, kp, ki]).real.max()
    assert sigma < 0
    assert abs(e[-1]) <= 10 * np.abs(e).max() * np.exp(sigma * t[-1])
    assert abs(e[-1]) < 1e-6 * abs(e_ss_pd)


@pytest.mark.parametrize('fraction', [0.8, 1.25])
def test_pid_ki_bound_separates_convergence_and_divergence(pendulum, fraction):
    p = pendulum
    kp, kd, bound = p.gains(30.0)
    ki = fraction * bound
    assert design.is_pid_stable(kp, ki, kd, p.m, p.b) == (fraction < 1)
    # start at the equilibrium torque (integrator = g*), 1 mrad off: the linear regime
    t, e, _ = p.run(JointPID(kp, ki, kd, u_min=-p.limit, u_max=p.limit), p.q_star - 1e-3,
                    2.0, i_term=p.g_star)
    early = np.abs(e[(t > 0.5) & (t <= 1.0)]).max()
    late = np.abs(e[(t > 1.5) & (t <= 2.0)]).max()
    growth = np.log(late / early) / 1.0          # envelope rate, 1/s
    sigma = np.roots([p.m, p.b + kd, kp, ki]).real.max()
    assert (growth > 0) == (fraction > 1), (growth, sigma)
    # the envelope grows or decays at the predicted rate (sampling shifts it by O(w dt))
    assert growth == pytest.approx(sigma, rel=0.10)
    assert np.abs(e).max() < 0.05                 # stayed where the linearisation holds


def test_antiwindup_overshoots_less_than_plain_pid_under_saturation(pendulum):
    p = pendulum
    kp, kd, bound = p.gains(30.0)
    ki = 0.3 * bound
    q0 = p.q_star - 1.0                           # kp e0 = 13.8 N m > the 5 N m limit
    results = {}
    for aw in ('none', 'conditional_integration', 'back_calculation'):
        t, e, u = p.run(JointPID(kp, ki, kd, u_min=-p.limit, u_max=p.limit, antiwindup=aw),
                        q0, 3.0)
        saturated = np.count_nonzero(np.abs(u) >= p.limit[0])
        assert saturated >= 20, aw                # saturated for a while: windup happens
        assert abs(e[-1]) < 1e-5, aw              # every variant still settles
        results[aw] = metrics.overshoot(e, e_ss=0.0)
    assert results['conditional_integration'] < results['none'] - 10.0, results
    assert results['back_calculation'] < results['none'] - 5.0, results


@pytest.mark.parametrize('zeta', [1.0, 0.7])
def test_pd_gravity_settling_time_on_one_joint(pendulum, zeta):
    """Gravity compensated PD with kp = w^2 m, kd = 2 zeta w m - b is exactly second order."""
    p = pendulum
    w = 30.0
    kp, kd, _ = p.gains(w, zeta)
    t, e, _ = p.run(PDGravity(p.dyn, kp, kd), p.q_star - 0.2, 1.0)
    measured = metrics.settling_time(t, e, e_ss=0.0)
    exact = design.settling_time_second_order_exact(w, zeta)
    assert abs(measured / exact - 1.0) < 0.10, (measured, exact)
