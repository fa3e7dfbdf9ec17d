"""Impedance control in closed loop with MuJoCo (SimCore, exact model, 1 kHz).

A constant push ``F_ext`` at the EE point (``SimCore.apply_wrench`` on the tool) must deflect
an impedance-controlled end effector by ``K^-1 F_ext`` in steady state (gravity is
compensated exactly, so nothing else loads the spring). The measured wrench given to the
laws is the sim's F/T reading in world axes (``wrench_world``: the wrench the EE applies to
the environment, ``-F_ext`` here).
"""

import numpy as np
import pinocchio as pin
import pytest

from robot_control_py import design
from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.laws.impedance import (CartesianImpedance, CartesianSpringDamper,
                                             JointImpedance)
from robot_sim_py.sim_core import SimCore

pytestmark = pytest.mark.sim

DT = 1e-3
K = np.array([400.0, 600.0, 800.0, 30.0, 40.0, 50.0])
PUSH = np.array([6.0, -4.0, 8.0, 0.3, -0.2, 0.25])     # [f; m] on the robot, N and N m

LAWS = {
    'inertia-shaping-default-inertia': lambda r: CartesianImpedance(r, K),
    'inertia-shaping': lambda r: CartesianImpedance(r, K, inertia=[2, 2, 2, 0.05, 0.05, 0.05]),
    'spring-damper': lambda r: CartesianSpringDamper(r, K),
}


def _run(sim, law, reference, steps, push=None, push_time=10.0):
    state = sim.state()
    law.reset(state)
    if push is not None:
        sim.apply_wrench(push, push_time)
    poses = []
    for _ in range(steps):
        tau = law.update(state.t, state, reference, sim.wrench_world())
        sim.step(tau)
        state = sim.state()
        poses.append(sim.dyn.ee_pose(state.q))
    return poses


@pytest.mark.parametrize('name', sorted(LAWS))
def test_a_push_deflects_the_end_effector_by_the_compliance(name):
    """Steady state K e = F_tip: translation K^-1 f and rotation (log map) K^-1 m, within 5 %
    of each axis; when the push stops the end effector springs back."""
    sim = SimCore('panda', timestep=DT)
    home = sim.dyn.ee_pose(sim.state().q)
    ref = TaskReference(position=home.translation, rotation=home.rotation)
    law = LAWS[name](sim.robot)
    poses = _run(sim, law, ref, 3000, push=PUSH, push_time=2.0)
    pushed = poses[1999]                                   # just before the push ends
    deflection = np.concatenate([pushed.translation - home.translation,
                                 pin.log3(pushed.rotation @ home.rotation.T)])
    expected = PUSH / K
    np.testing.assert_allclose(deflection, expected, rtol=0.05, atol=0.0)
    back = poses[-1]
    assert np.linalg.norm(back.translation - home.translation) < 0.05 * np.linalg.norm(
        expected[:3])


def test_inertia_shaping_gives_the_target_mass_spring_damper_response():
    """Seed 003: with the measured wrench the EE answers a step push like
    M_d e'' + D e' + K e = F_tip, i.e. it moves as the designed mass-spring-damper
    (w = sqrt(K / M_d), zeta as set), not as the arm's own inertia would."""
    sim = SimCore('panda', timestep=DT)
    home = sim.dyn.ee_pose(sim.state().q)
    ref = TaskReference(position=home.translation, rotation=home.rotation)
    Md = np.array([2.0, 2.0, 2.0, 0.05, 0.05, 0.05])
    zeta = 0.6
    law = CartesianImpedance(sim.robot, K, inertia=Md, damping_ratio=zeta)
    push = np.concatenate([PUSH[:3], np.zeros(3)])
    poses = _run(sim, law, ref, 1000, push=push)
    t = DT * np.arange(1, 1001)
    dx = np.array([p.translation for p in poses]) - home.translation
    w = np.sqrt(K / Md)
    for i in range(3):
        dss = push[i] / K[i]
        expected = dss - design.second_order_error_response(t, w[i], zeta, dss, 0.0)
        # ZOH + Euler and the sensor's one-step lag: ~ w dt of the step (w = 14 rad/s).
        np.testing.assert_allclose(dx[:, i], expected, atol=2.0 * w[i] * DT * abs(dss))
    # The arm's own inertia along x differs from M_d: without shaping it would not match.
    assert abs(law.dyn.Lambda[0, 0] - Md[0]) > 0.5


def test_joint_impedance_deflects_by_the_joint_compliance():
    """K_q (q - q_d) = J(q)^T F_ext in steady state, within 5 % of the largest component."""
    sim = SimCore('panda', timestep=DT)
    q_d = sim.state().q.copy()
    Kq = np.array([300.0, 300.0, 300.0, 300.0, 50.0, 50.0, 50.0])
    law = JointImpedance(sim.robot, Kq)
    _run(sim, law, JointReference.hold(q_d), 2000, push=PUSH)
    q = sim.state().q
    expected = sim.dyn.jacobian(q).T @ PUSH / Kq
    np.testing.assert_allclose(q - q_d, expected, atol=0.05 * np.abs(expected).max())
    assert np.abs(expected).max() > 0.01                     # a real deflection
