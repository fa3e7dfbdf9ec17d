"""task_space, hybrid_force and impedance controllers with the real sim node, in one process.

One executor holds everything (``robot_control_py.testing.SimRig``). The sim runs in
lockstep (it steps only when the active controller has answered the current
/joint_states stamp), so each run is deterministic and the loop is the sampled loop of the
law tests in test/sim/: the torque computed from state k acts over one 1 ms period. A probe
node publishes references and records /joint_states, /ft_sensor/wrench, /joint_commands and
~/controller_state. Control is handed over with the ``active`` parameter, as
``ros2 param set /<controller> active true`` does.
"""

import math

import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_control_py import names
from robot_control_py.controller_model import ControllerModel
from robot_control_py.design import (DELAY_MARGIN_SHARE, pd_delay_margin,
                                     sampled_second_order_error_response)
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.testing import SimRig
from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg
from robot_control_py.spatial import transform_wrench
from conftest import stamp

pytestmark = pytest.mark.ros

DT = 1e-3
ROBOT = load_robot('panda')
DYN = Dynamics(ROBOT)
HOME = ROBOT.home.copy()
HOME_POSE = DYN.ee_pose(HOME)
#: Chalkboard selection: z is force controlled, everything else motion controlled.
PRESS_AXES = [True, True, False, True, True, True]


def task_reference(position, rotation=None, wrench=(0.0,) * 6, motion_axes=(True,) * 6,
                   frame_id='world'):
    """robot_interfaces_msgs/TaskReference at rest (zero twist and acceleration)."""
    msg = TaskReferenceMsg()
    msg.header.frame_id = frame_id
    p = msg.pose.position
    p.x, p.y, p.z = (float(v) for v in position)
    R = HOME_POSE.rotation if rotation is None else rotation
    quat = pin.Quaternion(np.asarray(R))
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quat.x, quat.y, quat.z, quat.w
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(v) for v in wrench)
    msg.motion_axes = [bool(a) for a in motion_axes]
    return msg


def joint_reference(q, joint_names=()):
    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    msg.points = [JointTrajectoryPoint(positions=[float(v) for v in q])]
    return msg


class System(SimRig):
    """Sim (lockstep) + one task controller + a probe, on one EventsExecutor (the harness,
    robot_control_py.testing); ``controller_states`` holds that controller's messages."""

    def __init__(self, controller, params=(), sim_params=(), cli_args=None):
        super().__init__(controllers=[controller], active=False,
                         params={names.SIM_NODE: list(sim_params), controller: list(params)},
                         cli_args=None if cli_args is None else {controller: cli_args})
        self.node = self.controllers[controller]
        self.name = controller
        self.controller_states = self.controller_states[controller]

    def activate(self):
        """``ros2 param set /<controller> active true`` and wait for the hand-over."""
        res = self.node.set_parameters([Parameter('active', value=True)])[0]
        assert res.successful, res.reason
        assert self.spin_until(lambda: self.node.commanding and self.announced
                               and self.announced[-1] == self.name), 'activation failed'
        assert self.sim._active == self.name

    def publish(self, msg, outcome='use'):
        """Publish a reference and spin until the controller has taken it.

        ``outcome``: 'use' (it becomes the next reference or posture), 'reject' (counted in
        ``rejected_inputs``) or 'ignore' (neither: spin 10 ms of sim time).
        """
        node, before = self.node, self.node.rejected_inputs
        super().publish(msg)        # /task_reference or /joint_reference by its type
        if outcome == 'ignore':
            self.run_for(0.01)
            return
        done = {'use': lambda: (node.cycle.pending_reference is not None
                                or node.cycle.pending_posture is not None),
                'reject': lambda: node.rejected_inputs > before}[outcome]
        assert self.spin_until(done, timeout=10.0), f'reference not {outcome}d'
        assert node.rejected_inputs == before + (outcome == 'reject')

    def active_states(self, t0=0.0):
        return [m for m in self.controller_states if m.active and stamp(m) >= t0 - 1e-9]

    def state_at(self, t):
        return next(s for s in self.states if abs(stamp(s) - t) < 0.5 * DT)

    def push(self, wrench, duration):
        """``ros2 service call /sim/apply_wrench`` with ``wrench`` [f; m] (world, EE point)."""
        res = super().push(wrench, duration)
        assert res.success, res.message


def wrench_world(ws_msg, q):
    """/ft_sensor/wrench (flange frame, about the sensor origin) -> world axes at the EE."""
    w = ws_msg.wrench
    pin.framesForwardKinematics(ROBOT.model, DYN.data, q)
    flange, ee = DYN.data.oMf[ROBOT.flange_frame_id], DYN.data.oMf[ROBOT.ee_frame_id]
    return transform_wrench([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y,
                             w.torque.z], flange.rotation, flange.translation, ee.translation)


@pytest.fixture
def make_system():
    made = []

    def make(*args, **kwargs):
        s = System(*args, **kwargs)
        made.append(s)
        return s
    try:
        yield make
    finally:
        for s in made:
            s.close()


# -- task_space_controller ------------------------------------------------------------------

@pytest.mark.parametrize('law, task, zeta', [('operational_space', 'pose', 1.0),
                                             ('inverse_dynamics', 'position', 0.7)])
def test_task_space_tracks_a_held_pose_after_a_small_offset(make_system, law, task, zeta):
    """After the activation the node holds the measured pose (zero error); a TaskReference 2-4
    cm and 0.1 rad away is then reached along the designed error dynamics
    ``e'' + 2 zeta w e' + w^2 e = 0`` (exact model: the sampled recursion to 0.2 % of e0, as
    in test/sim) and the ~/controller_state error goes to zero."""
    w = 20.0
    s = make_system(names.TASK_SPACE, params=[
        Parameter('law', value=law), Parameter('task', value=task),
        Parameter('natural_frequency', value=w), Parameter('damping_ratio', value=zeta)])
    s.activate()
    s.run_for(0.02)
    held = s.active_states()
    assert held and np.abs(np.array([m.error for m in held])).max() < 1e-9
    assert list(held[-1].axis_names) == ['x', 'y', 'z', 'rx', 'ry', 'rz']
    e0 = np.array([0.03, -0.02, 0.04])
    rot0 = np.array([0.0, 0.1, 0.05])
    s.publish(task_reference(HOME_POSE.translation + e0,
                             pin.exp3(rot0) @ HOME_POSE.rotation))
    s.run_for(0.6)
    msgs = s.active_states()
    first = next(i for i, m in enumerate(msgs) if np.abs(m.error[:3]).max() > 0.01)
    msgs = msgs[first:]
    err = np.array([m.error for m in msgs])
    m = 6 if task == 'pose' else 3
    initial = np.concatenate([e0, rot0])[:m]
    # the arm was holding still: the first error is the offset (the hold drifted < 1 um)
    np.testing.assert_allclose(err[0, :m], initial, atol=1e-6)
    unit = sampled_second_order_error_response(w, zeta, len(msgs), DT)
    for i in range(m):
        scale = np.linalg.norm(e0 if i < 3 else rot0)
        np.testing.assert_allclose(err[:, i], initial[i] * unit, atol=2e-3 * scale,
                                   err_msg=f'axis {i}')
    assert np.abs(err[-1, :m]).max() < 1e-3 * np.abs(initial).max()
    last = msgs[-1]
    assert last.law == law and last.rejected_inputs == 0 and last.saturation_fraction == 0.0
    assert last.cycles == len(s.active_states())          # one state per cycle, none lost
    assert last.error_max == pytest.approx(np.abs(np.array(
        [x.error for x in s.active_states()])).max(), rel=1e-12)


def test_task_space_posture_follows_the_joint_reference_in_the_null_space(make_system):
    """A /joint_reference along the panda's self-motion moves the elbow (null-space posture,
    seed 003) while the end effector stays within 20 um and 0.2 mrad of the held pose."""
    s = make_system(names.TASK_SPACE, params=[Parameter('posture_frequency', value=10.0)])
    s.activate()
    s.run_for(0.01)
    u = np.linalg.svd(DYN.jacobian(HOME))[2][-1]           # null(J) at home, unit
    s.publish(joint_reference(HOME + 0.3 * u))
    assert s.node.rejected_inputs == 0
    s.run_for(1.0)
    q = np.array(s.states[-1].position)
    assert (q - HOME) @ u > 0.25                             # of the 0.3 rad
    poses = [DYN.ee_pose(np.array(x.position)) for x in s.states]
    dp = max(np.linalg.norm(p.translation - HOME_POSE.translation) for p in poses)
    dr = max(np.linalg.norm(pin.log3(p.rotation @ HOME_POSE.rotation.T)) for p in poses)
    assert dp < 2e-5 and dr < 2e-4, (dp, dr)
    np.testing.assert_allclose(s.node.posture.q, HOME + 0.3 * u, atol=1e-12)


# -- hybrid_force_controller ------------------------------------------------------------------

TABLE_GAP = 0.002       # m between the contact sphere and the table at home
#: The EE point when the contact sphere rests on the table.
ON_TABLE = HOME_POSE.translation - [0.0, 0.0, TABLE_GAP]


def table_params():
    z = ON_TABLE[2] - ROBOT.spec.contact_radius
    return [Parameter('surface', value='table'), Parameter('surface_offset', value=float(z))]


@pytest.mark.parametrize('law, axes, normal', [
    ('hybrid', PRESS_AXES, None),                      # artificial constraints: motion_axes
    ('hybrid', [True] * 6, [0.0, 0.0, 1.0]),           # natural constraint: the table normal
    ('force', [True] * 6, None)],                      # MR 11.5, pure force control
    ids=['hybrid-motion-axes', 'hybrid-surface-normal', 'force'])
def test_hybrid_force_presses_on_the_table_with_the_set_force(make_system, law, axes, normal):
    """The table is 2 mm below the EE; the reference pose is on the table (as the chalkboard
    scenario keeps it), pressing with F_d = -10 N along z. The force servo brings the EE down
    onto the table and the normal force measured by /ft_sensor/wrench (rotated to world axes
    at the EE point) settles at the set 10 N within 2 % (the last 0.2 s of 1.6 s); the
    frictionless table sees no tangential force and the EE stays on its spot (x, y within
    0.5 mm)."""
    params = [Parameter('law', value=law)]
    if normal is not None:
        params.append(Parameter('surface_normal', value=normal))
    s = make_system(names.HYBRID_FORCE, params=params, sim_params=table_params())
    s.activate()
    s.run_for(0.01)
    assert s.node.wrench_holds == 0
    s.publish(task_reference(ON_TABLE, wrench=[0, 0, -10.0, 0, 0, 0], motion_axes=axes))
    # the guarded approach (2 mm at approach_speed 5 mm/s) and the 0.5 s force ramp first
    s.run_for(1.6)
    t_end = s.sim_time()
    tail = [w for w in s.wrenches if stamp(w) > t_end - 0.2]
    F = np.array([wrench_world(w, np.array(s.state_at(stamp(w)).position)) for w in tail])
    assert np.abs(F[:, 2] + 10.0).max() <= 0.2, F[:, 2]
    assert np.abs(F[:, :2]).max() < 1e-3
    p = DYN.ee_pose(np.array(s.states[-1].position)).translation
    assert np.linalg.norm(p[:2] - ON_TABLE[:2]) < 5e-4
    assert abs(p[2] - ON_TABLE[2]) < 1e-4                  # on the table (rigid contact)
    assert s.node.wrench_holds == 0 and s.node.rejected_inputs == 0


@pytest.mark.parametrize('controller, law', [(names.HYBRID_FORCE, 'hybrid'),
                                             (names.IMPEDANCE, 'cartesian')])
def test_touchdown_and_lift_off_through_the_nodes_stay_within_1_5x_the_set_force(
        make_system, controller, law):
    """Issue 14 through the real nodes: a table 2 mm below the EE with Coulomb friction
    mu = 0.3; the reference asks for 10 N down (z force controlled, ContactTransitions on by
    default), then for motion only with the pose back at home. The sim's exact contact force
    (SimCore.contact, the peak over each step's MuJoCo steps) never exceeds 1.5 x 10 N, the
    contact once made is never lost until the release, and after the hand-back the EE
    leaves the table (no push at hand-back); nothing trips the protective stop."""
    sim_params = table_params() + [Parameter('surface_friction', value=0.3)]
    s = make_system(controller, params=[Parameter('law', value=law)], sim_params=sim_params)
    core = s.sim.core
    peaks, step = [], core.step

    def step_and_record(*args, **kwargs):
        out = step(*args, **kwargs)
        peaks.append((core.t, core.contact().peak_normal))
        return out
    core.step = step_and_record
    s.activate()
    s.publish(task_reference(ON_TABLE, wrench=[0, 0, -10.0, 0, 0, 0], motion_axes=PRESS_AXES))
    s.run_for(1.6)
    pressed = np.array(peaks)
    assert pressed[-1, 1] == pytest.approx(10.0, abs=0.5)
    touched = np.flatnonzero(pressed[:, 1] > 0.0)[0]
    assert pressed[:, 1].max() <= 15.0, pressed[:, 1].max()
    assert pressed[touched:, 1].min() > 0.0                     # never lost once made
    n_pressed = len(peaks)
    s.publish(task_reference(HOME_POSE.translation))
    s.run_for(1.0)
    released = np.array(peaks[n_pressed:])
    assert released[:, 1].max() <= 15.0, released[:, 1].max()
    assert released[-200:, 1].max() == 0.0                      # off the table at the end
    p = DYN.ee_pose(np.array(s.states[-1].position)).translation
    assert p[2] > ON_TABLE[2] + 1e-3
    assert not core.stopped and s.node.rejected_inputs == 0


def test_hybrid_without_the_wrench_holds_the_pose_and_resumes_when_it_comes(make_system):
    """/ft_sensor/wrench remapped away: the node warns and holds the measured pose with
    motion control (it keeps answering, so the lockstep sim runs). A wrench with an old
    stamp does not count; a fresh one restarts the hybrid law, and when the wrench goes
    stale again (wrench_timeout 0.02 s) the node holds again."""
    s = make_system(names.HYBRID_FORCE, params=[Parameter('wrench_timeout', value=0.02)],
                    cli_args=['--ros-args', '-r', f'{names.WRENCH}:=/test_wrench'])
    fake = s.probe.create_publisher(WrenchStamped, '/test_wrench', 10)
    s.activate()
    s.run_for(0.2)
    node = s.node
    assert node.holding_without_wrench and node.wrench_holds == 1
    p = DYN.ee_pose(np.array(s.states[-1].position)).translation
    assert np.linalg.norm(p - HOME_POSE.translation) < 1e-4
    # an old reading (stamp 0) is stale at once
    msg = WrenchStamped()
    msg.header.frame_id = names.FT_FRAME
    fake.publish(msg)
    s.run_for(0.01)
    assert node.holding_without_wrench and node.wrench_holds == 1
    # a fresh one: the law runs again, then it goes stale after 0.02 s
    t = s.states[-1].header.stamp
    msg.header.stamp = t
    fake.publish(msg)
    assert s.spin_until(lambda: not node.holding_without_wrench, timeout=5.0)
    s.run_for(0.05)
    assert node.holding_without_wrench and node.wrench_holds == 2
    assert node.rejected['joint_states'] == 0            # every state was answered
    p = DYN.ee_pose(np.array(s.states[-1].position)).translation
    assert np.linalg.norm(p - HOME_POSE.translation) < 1e-4


# -- impedance_controller ---------------------------------------------------------------------

K = np.array([800.0, 800.0, 800.0, 40.0, 40.0, 40.0])    # the default stiffness
PUSH = np.array([6.0, -4.0, 8.0, 0.3, -0.2, 0.25])       # [f; m] on the robot, N and N m
KQ = np.array([300.0, 300.0, 300.0, 300.0, 50.0, 50.0, 50.0])


@pytest.mark.parametrize('law', ['cartesian', 'cartesian_inertia', 'joint'])
def test_impedance_push_deflects_the_end_effector_by_the_compliance(make_system, law):
    """A /sim/apply_wrench push F_ext deflects the EE, 1.4 s after it started, by
    K^-1 F_ext (translation and rotation vector, within 5 % per axis) for the Cartesian laws,
    and the joints by K_q (q - q_d) = J^T F_ext (within 5 % of the largest) for the joint
    law; when the push is cleared (duration 0) the EE springs back."""
    s = make_system(names.IMPEDANCE, params=[Parameter('law', value=law),
                                             Parameter('joint_stiffness', value=KQ.tolist())])
    s.activate()
    s.run_for(0.01)
    q_d = np.array(s.states[-1].position)
    pose_d = DYN.ee_pose(q_d)
    s.push(PUSH, 2.0)
    s.run_for(1.4)          # the spring-damper's slowest mode (ry) is within 2 % by 1.3 s
    q = np.array(s.states[-1].position)
    pose = DYN.ee_pose(q)
    if law == 'joint':
        assert list(s.controller_states[-1].axis_names) == list(ROBOT.joint_names)
        expected = DYN.jacobian(q).T @ PUSH / KQ
        np.testing.assert_allclose(q - q_d, expected, atol=0.05 * np.abs(expected).max())
        assert np.abs(expected).max() > 0.005
    else:
        deflection = np.concatenate([pose.translation - pose_d.translation,
                                     pin.log3(pose.rotation @ pose_d.rotation.T)])
        np.testing.assert_allclose(deflection, PUSH / K, rtol=0.05, atol=0.0)
    s.push(np.zeros(6), 0.0)
    s.run_for(0.6)
    back = DYN.ee_pose(np.array(s.states[-1].position))
    assert np.linalg.norm(back.translation - pose_d.translation) < 0.05 * np.linalg.norm(
        PUSH[:3] / K[:3])
    assert s.node.wrench_holds == 0 and s.node.rejected_inputs == 0


# -- bad input and invalid parameters ---------------------------------------------------------

INVALID = {
    names.TASK_SPACE: [
        (Parameter('natural_frequency', value=0.0), 'out of range'),
        (Parameter('kp', value=[-1.0]), 'below its range'),
        (Parameter('kp', value=[1.0, 2.0]), 'needs 1 or 3 or 6 entries'),
        (Parameter('kp', value=[1.0, 2.0, 3.0]), "task 'pose' needs 1 or 6"),
        (Parameter('law', value='lqr'), 'must be one of'),
        (Parameter('task', value='joint'), 'must be one of'),
        (Parameter('lambda_eps', value=0.0), 'out of range'),
        (Parameter('pinv_eps', value=2.0), 'out of range'),
        (Parameter('ki', value=[20000.0]), 'Routh-Hurwitz'),    # kd kp = 40 * 400 = 16000
        (Parameter('ki', value=[math.nan]), 'must be finite'),
        (Parameter('robot', value='ur5'), 'read-only'),
    ],
    names.HYBRID_FORCE: [
        (Parameter('k_fp', value=[-0.1]), 'below its range'),
        (Parameter('k_damp', value=[1.0, 1.0, 1.0]), "task 'pose' needs 1 or 6"),
        (Parameter('surface_normal', value=[0.0, 1.0]), 'needs 3 entries'),
        (Parameter('wrench_timeout', value=0.0), 'out of range'),
        (Parameter('law', value='impedance'), 'must be one of'),
        (Parameter('posture_frequency', value=-1.0), 'out of range'),
    ],
    names.IMPEDANCE: [
        (Parameter('stiffness', value=[-5.0]), 'below its range'),
        (Parameter('stiffness', value=[1.0, 2.0]), 'needs 1 or 3 or 6 entries'),
        (Parameter('inertia', value=[1.0, 0.0, 1.0, 1.0, 1.0, 1.0]), 'positive on every axis'),
        (Parameter('joint_stiffness', value=[1.0, 2.0, 3.0]), 'needs 1 or 7'),
        (Parameter('damping_ratio', value=-1.0), 'out of range'),
        (Parameter('command_mode', value=names.VELOCITY), 'must be one of effort'),
    ],
}


def test_impedance_commands_carry_the_delay_its_stiffness_tolerates(make_system):
    """Issue 15's drift at rest under load: the sim applied the commands of a stiff impedance
    late, its 78 rad/s wrist axes lost their phase margin and it oscillated up to the
    protective stop. Its commands now carry max_age = DELAY_MARGIN_SHARE x the delay margin
    of its fastest axis (each a mass-spring-damper on its smallest apparent mass); the sim
    holds the arm beyond it (test_sim_node)."""
    s = make_system(names.IMPEDANCE)
    s.activate()
    s.run_for(0.01)
    mass = ControllerModel('panda').task_mass_min

    def tolerance(K):
        K = np.asarray(K, dtype=float)
        return DELAY_MARGIN_SHARE * pd_delay_margin(K / mass, 2.0 * np.sqrt(K * mass) / mass)

    expected = float(np.min(tolerance([800.0] * 3 + [40.0] * 3)))
    assert 0.003 < expected < 0.005
    assert s.commands and all(c.max_age == pytest.approx(expected, rel=1e-9)
                              for c in s.commands[-5:])
    softer = [200.0] * 3 + [5.0] * 3
    res = s.node.set_parameters([Parameter('stiffness', value=softer)])[0]
    assert res.successful, res.reason
    n = len(s.commands)
    s.run_for(0.01)
    assert s.commands[-1].max_age == pytest.approx(float(np.min(tolerance(softer))), rel=1e-9)
    assert s.commands[-1].max_age > 2.5 * expected and len(s.commands) > n


@pytest.mark.parametrize('controller', sorted(INVALID))
def test_invalid_parameters_are_refused_with_a_reason(make_system, controller):
    """Through the parameter service (as ros2 param set does): every invalid value is refused
    with its reason, and neither the parameters nor the law change."""
    s = make_system(controller)
    client = AsyncParameterClient(s.probe, controller)
    assert s.spin_until(client.services_are_ready, timeout=10.0)
    cases = INVALID[controller]
    before = {p.name: s.node.get_parameter(p.name).value for p, _ in cases}
    law_before = s.node.law
    for param, why in cases:
        future = client.set_parameters([param])
        assert s.spin_until(future.done)
        result = future.result().results[0]
        assert not result.successful, param.name
        assert why in result.reason, (param.name, result.reason)
    for name, value in before.items():
        now = s.node.get_parameter(name).value
        assert list(now) == list(value) if isinstance(value, (list, tuple)) or hasattr(
            value, 'tolist') else now == value
    assert s.node.law is law_before


def test_position_task_accepts_six_values_and_uses_the_first_three(make_system):
    s = make_system(names.IMPEDANCE)
    assert s.node.set_parameters([Parameter('task', value='position')])[0].successful
    np.testing.assert_array_equal(s.node.law.stiffness, K[:3])
    assert s.node.set_parameters([Parameter('stiffness', value=[100.0, 200.0, 300.0])])[
        0].successful
    np.testing.assert_array_equal(s.node.law.stiffness, [100.0, 200.0, 300.0])
    res = s.node.set_parameters([Parameter('task', value='pose')])[0]
    assert not res.successful and "task 'pose' needs 1 or 6" in res.reason


def test_bad_references_are_rejected_and_counted(make_system):
    """NaN poses, non-unit quaternions, unknown frames, wrong joint names and sizes are
    rejected and counted; the controller keeps holding the measured pose (error 0). With the
    joint law the task reference is only checked, and /joint_reference is the reference."""
    s = make_system(names.IMPEDANCE)
    s.activate()
    s.run_for(0.01)
    node = s.node
    nan_pose = task_reference([math.nan, 0.0, 0.5])
    bad_quat = task_reference(HOME_POSE.translation)
    bad_quat.pose.orientation.w += 0.1
    bad_frame = task_reference(HOME_POSE.translation + 0.05, frame_id='panda_link0')
    nan_wrench = task_reference(HOME_POSE.translation + 0.05, wrench=[0, 0, math.inf, 0, 0, 0])
    for msg in (nan_pose, bad_quat, bad_frame, nan_wrench):
        s.publish(msg, 'reject')
    # posture references (a task law): wrong names, wrong size, NaN
    s.publish(joint_reference(HOME, joint_names=['a'] * 7), 'reject')
    s.publish(joint_reference(HOME[:3]), 'reject')
    s.publish(joint_reference(np.r_[HOME[:-1], math.nan]), 'reject')
    assert node.rejected['reference'] == 7
    s.run_for(0.02)
    last = s.controller_states[-1]
    assert last.rejected_inputs == 7
    assert np.abs(np.array(last.error)).max() < 1e-9
    np.testing.assert_allclose(last.reference[:3], HOME_POSE.translation, atol=1e-6)
    assert node.posture is None                  # still the configuration at the activation
    # the joint law: the task reference is checked but not used, joint references are
    assert node.set_parameters([Parameter('law', value='joint')])[0].successful
    s.run_for(0.01)
    s.publish(task_reference(HOME_POSE.translation + 0.05), 'ignore')
    s.publish(nan_pose, 'reject')
    s.publish(joint_reference(HOME, joint_names=['a'] * 7), 'reject')
    assert node.rejected['reference'] == 9
    target = HOME + np.array([0.0, 0.05, 0.0, -0.05, 0.0, 0.05, 0.0])
    s.publish(joint_reference(target[::-1], joint_names=list(reversed(ROBOT.joint_names))))
    s.run_for(0.02)
    last = s.controller_states[-1]
    assert list(last.axis_names) == list(ROBOT.joint_names)
    np.testing.assert_allclose(last.reference, target, atol=1e-12)
    assert last.rejected_inputs == 9
