"""Task-space motion control in closed loop with MuJoCo (SimCore, exact model, 1 kHz).

The loop reads the state at step k, computes the torque and applies it over step k -> k+1
(zero-order hold); MuJoCo integrates with semi-implicit Euler (velocity first, then position
with the new velocity). With an exact model the task error therefore follows the discrete
recursion ``v[k+1] = v[k] + dt (-kp e[k] - kd v[k])``, ``e[k+1] = e[k] + dt v[k+1]`` of the
designed error dynamics ``e'' + kd e' + kp e = 0``, and differs from the continuous response
(``design.second_order_error_response``) by what that recursion itself differs by.
"""

import numpy as np
import pinocchio as pin
import pytest

from robot_control_py import design
from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.laws.force import ForceControl, HybridMotionForce
from robot_control_py.laws.impedance import (CartesianImpedance, CartesianSpringDamper,
                                             JointImpedance)
from robot_control_py.laws.task_space import OperationalSpace, TaskSpaceInverseDynamics
from robot_control_py.model import Dynamics
from robot_sim_py.sim_core import SimCore

pytestmark = pytest.mark.sim

DT = 1e-3


def run(sim, law, reference, steps, posture=None):
    """Run ``steps`` control periods; return times, task errors, torques and EE poses.

    The joint positions of every step are left in ``run.q`` (shape (steps, n)).
    """
    state = sim.state()
    law.reset(state)
    if posture is not None:
        law.posture = posture
    ts, errors, taus, poses, qs = [], [], [], [], []
    for _ in range(steps):
        tau = law.update(state.t, state, reference, sim.wrench_world())
        ts.append(state.t)
        errors.append(law.error.copy())
        taus.append(tau)
        sim.step(tau)
        state = sim.state()
        poses.append(sim.dyn.ee_pose(state.q))
        qs.append(state.q)
    run.q = np.array(qs)
    return np.array(ts), np.array(errors), np.array(taus), poses


@pytest.mark.parametrize('cls, task, zeta', [
    (OperationalSpace, 'pose', 0.7), (OperationalSpace, 'position', 1.0),
    (TaskSpaceInverseDynamics, 'pose', 1.0), (TaskSpaceInverseDynamics, 'position', 0.7)])
def test_tracking_error_follows_the_designed_second_order_dynamics(cls, task, zeta):
    w = 10.0
    sim = SimCore('panda', timestep=DT)
    home = sim.dyn.ee_pose(sim.state().q)
    e0 = np.array([0.03, -0.02, 0.04])
    # Rotation error about a fixed axis: its rotation vector obeys the same scalar dynamics.
    rot0 = np.array([0.0, 0.1, 0.05])
    ref = TaskReference(position=home.translation + e0, rotation=pin.exp3(rot0) @ home.rotation)
    law = cls(sim.robot, natural_frequency=w, damping_ratio=zeta, task=task)
    steps = 1000
    ts, errors, _, _ = run(sim, law, ref, steps)
    m = law.m
    initial = np.concatenate([e0, rot0])[:m]
    np.testing.assert_allclose(errors[0], initial, atol=1e-12)
    unit_disc = design.sampled_second_order_error_response(w, zeta, steps, DT)
    unit_cont = design.second_order_error_response(ts - ts[0], w, zeta, 1.0, 0.0)
    # What one-step ZOH + Euler alone changes (~w dt / 3 of e0 here; derived, not tuned).
    gap = np.abs(unit_disc - unit_cont).max()
    assert 0.0 < gap < w * DT
    for i in range(m):
        scale = np.linalg.norm(e0 if i < 3 else rot0)
        # The sim follows the discrete recursion to 0.1 % of e0: the remainder is the
        # curvature of x(q) within one step and MuJoCo's implicit joint damping.
        np.testing.assert_allclose(errors[:, i], initial[i] * unit_disc,
                                   atol=1e-3 * scale, err_msg=f'axis {i}')
        np.testing.assert_allclose(errors[:, i], initial[i] * unit_cont,
                                   atol=(gap + 1e-3) * scale, err_msg=f'axis {i}')
    if m == 6:
        assert np.abs(errors[:, 3]).max() < 1e-4 * np.linalg.norm(rot0)   # no cross-talk


@pytest.mark.parametrize('cls', [OperationalSpace, TaskSpaceInverseDynamics])
def test_moving_the_null_space_posture_leaves_the_end_effector_still(cls):
    """A posture set-point along the self-motion of the panda moves the elbow by tenths of a
    radian while the end effector stays within 10 um and 0.1 mrad: the posture acts through
    the (dynamically consistent) null-space projection only; what is left is the change of J
    within one 1 ms step."""
    sim = SimCore('panda', timestep=DT)
    q0 = sim.state().q.copy()
    pose0 = sim.dyn.ee_pose(q0)
    ref = TaskReference(position=pose0.translation, rotation=pose0.rotation)
    u = np.linalg.svd(Dynamics(sim.robot).jacobian(q0))[2][-1]       # null(J), unit
    posture = JointReference.hold(q0 + 0.4 * u)
    law = cls(sim.robot, natural_frequency=10.0, posture_frequency=5.0)
    _, _, _, poses = run(sim, law, ref, 1500, posture=posture)
    moved = (sim.state().q - q0) @ u
    assert moved > 0.3                                                  # of the 0.4 rad
    dp = max(np.linalg.norm(p.translation - pose0.translation) for p in poses)
    dr = max(np.linalg.norm(pin.log3(p.rotation @ pose0.rotation.T)) for p in poses)
    assert dp < 1e-5 and dr < 1e-4, (dp, dr)


def test_a_kinematic_null_space_projection_would_disturb_the_end_effector():
    """The same posture move through I - J^T (J^+)^T (not dynamically consistent) leaks into
    the task: the end effector is pushed well past the tolerance above."""
    sim = SimCore('panda', timestep=DT)
    q0 = sim.state().q.copy()
    pose0 = sim.dyn.ee_pose(q0)
    ref = TaskReference(position=pose0.translation, rotation=pose0.rotation)
    u = np.linalg.svd(Dynamics(sim.robot).jacobian(q0))[2][-1]
    law = OperationalSpace(sim.robot, natural_frequency=10.0, projection='kinematic')
    _, _, _, poses = run(sim, law, ref, 1500, posture=JointReference.hold(q0 + 0.4 * u))
    dp = max(np.linalg.norm(p.translation - pose0.translation) for p in poses)
    dr = max(np.linalg.norm(pin.log3(p.rotation @ pose0.rotation.T)) for p in poses)
    assert dp > 1e-4 or dr > 1e-3, (dp, dr)


# ---------------------------------------------------------------- singularities

#: (robot, singular configuration, start configuration, joint of the shoulder) -- the arm is
#: sent 5 cm beyond its stretched reach, so it runs into the singularity and stays there.
REACH = {
    # Panda: elbow at its upper limit (nearly straight), arm pointing up.
    'panda': ([0.0, 0.0, 0.0, -0.0698, 0.0, 1.0, 0.785], [0.0, 0.0, 0.0, -0.6, 0.0, 1.0, 0.785],
              2),
    # UR5: elbow straight (q3 = 0); exactly singular there.
    'ur5': ([0.0, -1.571, 0.0, -1.571, -1.571, 0.0], [0.0, -1.571, 0.5, -1.571, -1.571, 0.0],
            2),
}

LAWS = {
    'tsid-pose': lambda r: TaskSpaceInverseDynamics(r, natural_frequency=10.0),
    'tsid-position': lambda r: TaskSpaceInverseDynamics(r, natural_frequency=10.0,
                                                        task='position'),
    'osc-pose': lambda r: OperationalSpace(r, natural_frequency=10.0),
    'osc-position': lambda r: OperationalSpace(r, natural_frequency=10.0, task='position'),
    'force': lambda r: ForceControl(r, k_fp=0.3, k_fi=10.0),
    'hybrid': lambda r: HybridMotionForce(r, natural_frequency=10.0, k_fp=0.3, k_fi=10.0),
    'impedance': lambda r: CartesianImpedance(r, [300.0] * 3 + [20.0] * 3),
    'impedance-position': lambda r: CartesianImpedance(r, 300.0, task='position'),
    'spring-damper': lambda r: CartesianSpringDamper(r, [300.0] * 3 + [20.0] * 3),
    'joint-impedance': lambda r: JointImpedance(r, 50.0),
}


def _reach_case(name):
    q_sing, q_start, shoulder = (np.array(v, dtype=float) if i < 2 else v
                                 for i, v in enumerate(REACH[name]))
    # The plant alone: the protective stop would brake the arm before the singularity.
    sim = SimCore(name, timestep=DT, initial_positions=q_start, safety=False)
    dyn = sim.dyn
    pose = dyn.ee_pose(q_sing)
    data = sim.robot.model.createData()
    pin.forwardKinematics(sim.robot.model, data, q_sing)
    out = pose.translation - data.oMi[shoulder].translation
    target = pose.translation + 0.05 * out / np.linalg.norm(out)
    return sim, q_sing, target, pose.rotation


@pytest.mark.parametrize('name', sorted(REACH))
@pytest.mark.parametrize('law_name', sorted(LAWS))
def test_every_law_stays_finite_and_bounded_at_the_singularity(name, law_name):
    """Reaching past the workspace drives the arm into a singular configuration; the damped
    inverses keep every law's torque finite and within 5x the effort limits (before the
    sim's saturation), and the sim does not diverge (SimCore raises if it does)."""
    sim, q_sing, target, R = _reach_case(name)
    robot = sim.robot
    law = LAWS[law_name](robot)
    if law_name == 'joint-impedance':
        ref = JointReference.hold(q_sing)
    else:
        ref = TaskReference(position=target, rotation=R,
                            wrench=np.array([0.0, 0.0, -5.0, 0.0, 0.0, 0.0]),
                            motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
    _, _, taus, _ = run(sim, law, ref, 1000)
    assert np.all(np.isfinite(taus))
    assert np.all(np.abs(taus) <= 5.0 * robot.effort_limit), np.abs(taus).max(axis=0)
    state = sim.state()
    assert not sim.diverged and np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.dq))


def test_the_reach_case_is_singular_and_needs_the_damping():
    """The UR5 case does end at the singularity, where the undamped operational-space law
    (lambda_eps -> 0) would ask for far more than the bound above."""
    sim, _, target, R = _reach_case('ur5')
    law = OperationalSpace(sim.robot, natural_frequency=10.0)
    run(sim, law, TaskReference(position=target, rotation=R), 1000)
    dyn = Dynamics(sim.robot)
    sigma = min(np.linalg.svd(dyn.jacobian(q), compute_uv=False)[-1] for q in run.q)
    assert sigma < 1e-4
    sim, _, target, R = _reach_case('ur5')
    undamped = OperationalSpace(sim.robot, natural_frequency=10.0, lambda_eps=1e-12)
    _, _, taus, _ = run(sim, undamped, TaskReference(position=target, rotation=R), 1000)
    assert np.abs(taus).max() > 5.0 * sim.robot.effort_limit.max()
