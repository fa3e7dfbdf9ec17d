"""joint_pid_controller and computed_torque_controller with the real sim node, in one process.

The sim runs in lockstep (it steps only when the active controller answers the current
/joint_states stamp), so every run is deterministic and the closed loop is exactly the
sampled loop of test/sim/test_joint_closed_loop.py: the torque computed from state k acts
over one 1 ms period (one executor holds everything: ``robot_control_py.testing.SimRig``).
A probe node publishes references and records /joint_states,
/joint_commands and ~/controller_state. EventsExecutor keeps one lockstep period well under
a millisecond of executor overhead.
"""

import math
import time

import numpy as np
import pytest
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_control_py import design, names
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.nodes.joint_pid_controller import JointPidController
from robot_control_py.testing import SimRig
from conftest import stamp

pytestmark = pytest.mark.ros

DT = 1e-3
HOME = np.array(load_robot('panda').spec.home)
DYN = Dynamics(load_robot('panda'))


class System(SimRig):
    """Sim (lockstep) + both joint controllers + a probe, on one EventsExecutor (the harness,
    robot_control_py.testing)."""

    def __init__(self, pid_params=(), ct_params=()):
        super().__init__(controllers=[names.JOINT_PID, names.COMPUTED_TORQUE], active=False,
                         params={names.JOINT_PID: list(pid_params),
                                 names.COMPUTED_TORQUE: list(ct_params)})
        self.pid = self.controllers[names.JOINT_PID]
        self.ct = self.controllers[names.COMPUTED_TORQUE]
        self.ref_pub = self.probe.create_publisher(JointTrajectory, names.JOINT_REFERENCE, 10)

    def activate(self, node, others=()):
        """``ros2 param set /<node> active true`` and wait for the hand-over."""
        res = node.set_parameters([Parameter('active', value=True)])[0]
        assert res.successful, res.reason
        assert self.spin_until(lambda: node.commanding and not any(
            o.commanding or o.get_parameter('active').value for o in others)), \
            'activation did not complete'

    def send_reference(self, q, dq=None, ddq=None, joint_names=()):
        self.send_joint_reference(q, dq, ddq, joint_names)


@pytest.fixture
def system():
    s = System()
    try:
        yield s
    finally:
        s.close()


def states_after(system, name, t0):
    """ControllerState messages of ``name`` with stamp >= t0: (t, error (N, n), messages)."""
    msgs = [m for m in system.controller_states[name] if m.active and stamp(m) >= t0 - 1e-9]
    return (np.array([stamp(m) for m in msgs]), np.array([list(m.error) for m in msgs]),
            msgs)


# -- computed torque: a held set-point step follows the analytic error curve -----------------

def test_computed_torque_step_follows_critically_damped_curve(system):
    ct = system.ct
    w = ct.get_parameter('natural_frequency').value
    assert ct.get_parameter('damping_ratio').value == 1.0
    system.activate(ct)
    system.run_for(0.02)
    # holding the measured position: zero error, the command is the gravity torque
    _, e_hold, msgs = states_after(system, names.COMPUTED_TORQUE, 0.0)
    assert np.abs(e_hold).max() < 1e-9
    np.testing.assert_allclose(msgs[0].command, DYN.gravity(HOME), atol=1e-9)

    # small enough that no torque reaches its limit (M(q) kp e0 + g < 87 N m)
    step = 0.05 * np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0, 1.0])
    system.send_reference(HOME + step)
    assert system.spin_until(lambda: np.allclose(
        system.controller_states[names.COMPUTED_TORQUE][-1].reference, HOME + step))
    system.run_for(0.6)
    first = next(m for m in system.controller_states[names.COMPUTED_TORQUE]
                 if m.active and np.allclose(m.reference, HOME + step))
    t, e, msgs = states_after(system, names.COMPUTED_TORQUE, stamp(first))
    np.testing.assert_allclose(e[0], step, atol=1e-9)      # the arm was at rest at home
    np.testing.assert_allclose(np.diff(t), DT, atol=1e-9)   # one update per state, none lost
    analytic = np.outer((1 + w * (t - t[0])) * np.exp(-w * (t - t[0])), step)
    # the first-order sampling tolerance w dt |e0| (test_joint_closed_loop derives it)
    assert np.all(np.abs(e - analytic).max(axis=0) <= w * DT * np.abs(step))
    assert np.abs(e[-1]).max() < 1e-3 * np.abs(step).max()
    # the running metrics since activation, recomputed from the published errors
    _, e_all, all_msgs = states_after(system, names.COMPUTED_TORQUE, 0.0)
    last = all_msgs[-1]
    assert last.cycles == len(all_msgs)                      # none published was lost
    assert last.error_max == pytest.approx(np.abs(e_all).max(), rel=1e-12)
    assert last.error_rms == pytest.approx(np.sqrt((e_all ** 2).sum(axis=1).mean()), rel=1e-9)
    assert last.loop_rate == pytest.approx(1.0 / DT, rel=1e-6)   # in sim time: every state
    assert last.rejected_inputs == 0 and last.saturation_fraction == 0.0
    assert last.law == 'computed_torque' and last.command_mode == names.EFFORT
    assert list(last.axis_names) == list(DYN.robot.joint_names)


# -- joint PID node: PD leaves Kp^-1 g(q); PD + gravity tracks to zero ------------------------

def test_pd_without_gravity_compensation_leaves_kp_inverse_g(system):
    pid = system.pid
    assert pid.set_parameters([Parameter('law', value='pd'),
                               Parameter('natural_frequency', value=30.0)])[0].successful
    system.activate(pid)
    system.run_for(1.2)
    last = system.controller_states[names.JOINT_PID][-1]
    q = np.array(last.feedback)
    kp = pid.law.pid.kp
    np.testing.assert_allclose(kp, 900.0 * np.diag(DYN.mass(HOME)), rtol=1e-12)
    expected = design.steady_state_error_joint_pd(kp, DYN.gravity(q))
    # at rest kp e = g(q) (seed 003); after 1.2 s (36 / w) the transient is below 1e-6 rad
    np.testing.assert_allclose(last.error, expected, rtol=0, atol=1e-6)
    assert np.abs(expected).max() > 0.04
    assert np.abs(system.states[-1].velocity).max() < 1e-4


def test_pd_gravity_tracks_a_step_and_reports_the_error_going_to_zero(system):
    pid = system.pid
    system.activate(pid)
    system.run_for(0.01)
    # (0.15 rad: a larger step drives joint 6 past its URDF speed limit through the
    # coupling, and the sim's protective stop brakes it)
    step = np.array([0.0, 0.15, 0.0, -0.15, 0.0, 0.15, 0.0])
    # joint names in another order are mapped by name
    order = list(reversed(DYN.robot.joint_names))
    system.send_reference((HOME + step)[::-1], joint_names=order)
    system.run_for(1.0)
    t, e, msgs = states_after(system, names.JOINT_PID, 0.0)
    moved = np.flatnonzero(np.abs(e).max(axis=1) > 0.1)
    assert moved.size and np.abs(e[moved[0]]).max() == pytest.approx(0.15, abs=1e-9)
    assert np.abs(e[-1]).max() < 1e-4
    np.testing.assert_allclose(msgs[-1].reference, HOME + step, atol=1e-12)
    js = system.states[-1]
    np.testing.assert_allclose(np.array(msgs[-1].feedback), np.array(js.position), atol=1e-3)


# -- bad input: rejected, counted, nothing else changes ---------------------------------------

def test_bad_references_and_states_are_rejected_and_counted(system):
    pid = system.pid
    system.activate(pid)
    system.run_for(0.01)
    n = len(HOME)
    bad = [
        dict(q=HOME[:3]),                                     # wrong size
        dict(q=np.r_[HOME[:-1], math.nan]),                   # non-finite
        dict(q=HOME + 0.1, dq=np.zeros(3)),                   # velocities of the wrong size
        dict(q=HOME + 0.1, joint_names=['a'] * n),            # unknown joint names
    ]
    for kw in bad:
        system.send_reference(**kw)
    two_points = JointTrajectory()
    two_points.points = [JointTrajectoryPoint(positions=list(HOME)),
                         JointTrajectoryPoint(positions=list(HOME))]
    system.ref_pub.publish(two_points)
    assert system.spin_until(lambda: pid.rejected['reference'] == 5)
    bad_state = JointState(name=['x'] * n, position=[0.0] * n, velocity=[0.0] * n)
    # (a second /joint_states publisher, made only for this: a controller refuses to
    # activate while there is one)
    bad_state_pub = system.probe.create_publisher(JointState, names.JOINT_STATES, 10)
    assert system.spin_until(lambda: bad_state_pub.get_subscription_count() >= 2)
    # The controller keeps the newest state only (depth 1): the sim's next state may replace
    # the bad one before it is taken. Send it until one is taken.
    for _ in range(100):
        bad_state_pub.publish(bad_state)
        if system.spin_until(lambda: pid.rejected['joint_states'] > 0, timeout=0.1):
            break
    bad = pid.rejected['joint_states']
    assert bad >= 1
    system.probe.destroy_publisher(bad_state_pub)
    system.run_for(0.05)
    last = system.controller_states[names.JOINT_PID][-1]
    assert last.rejected_inputs == 5 + bad
    # still holding the measured position: no bad reference got through
    assert np.abs(np.array(last.error)).max() < 1e-9
    np.testing.assert_allclose(last.reference, HOME, atol=1e-9)


def test_invalid_parameters_are_refused_with_a_reason(system):
    client = AsyncParameterClient(system.probe, names.JOINT_PID)
    assert system.spin_until(lambda: client.services_are_ready(), timeout=10.0)
    cases = [
        (Parameter('kp', value=[-1.0]), 'below its range'),
        (Parameter('kp', value=[1.0, 2.0, 3.0]), 'needs 1 or 7 entries'),
        (Parameter('natural_frequency', value=0.0), 'out of range'),
        (Parameter('law', value='lqr'), 'must be one of'),
        (Parameter('model_mass_scale', value=-1.0), 'out of range'),
        (Parameter('robot', value='ur5'), 'read-only'),
        (Parameter('command_mode', value=names.VELOCITY), 'command_mode follows'),
    ]
    before = {p.name: system.pid.get_parameter(p.name).value for p, _ in cases}
    law_before = system.pid.law
    for param, why in cases:
        future = client.set_parameters([param])
        assert system.spin_until(future.done)
        result = future.result().results[0]
        assert not result.successful, param.name
        assert why in result.reason, (param.name, result.reason)
    for name, value in before.items():
        assert system.pid.get_parameter(name).value == value
    assert system.pid.law is law_before
    # the Routh-Hurwitz bound of the PID law (seed 002): refused with the bound in the reason
    pid = system.pid
    assert pid.set_parameters([Parameter('law', value='pid')])[0].successful
    j = pid.model.j_eff
    kp, kd = 400.0 * j, 40.0 * j - pid.model.b_eff
    bound = design.pid_ki_upper_bound(kp, kd, j, pid.model.b_eff)
    res = pid.set_parameters([Parameter('ki', value=[float(1.01 * bound.max())])])[0]
    assert not res.successful and 'stability bound' in res.reason
    ok = pid.set_parameters([Parameter('ki', value=[float(0.5 * bound.min())])])[0]
    assert ok.successful
    # the computed-torque bound ki < kd kp = 2 w^3 (unit-mass error dynamics)
    ct = system.ct
    assert not ct.set_parameters([Parameter('ki', value=[16000.0])])[0].successful
    assert ct.set_parameters([Parameter('ki', value=[15000.0])])[0].successful


# -- switching: atomic at the sim, bumpless -----------------------------------------------------

def hold_demand_computed_torque(q, dq, w):
    """Computed torque at zero position error (hold q): M(q) (-2 w dq) + h(q, dq) + b dq."""
    return DYN.mass(q) @ (-2.0 * w * dq) + DYN.nle(q, dq) + DYN.friction(dq)


def test_switching_between_the_two_controllers_is_bumpless(system):
    pid, ct = system.pid, system.ct
    system.activate(pid, others=[ct])
    system.run_for(0.01)
    # (0.15 rad: 0.3 drives joint 6 past its URDF speed limit through the coupling)
    system.send_reference(HOME + np.array([0.15, 0.15, 0.0, 0.15, 0.0, 0.0, 0.0]))
    system.run_for(0.1)                 # switch in the middle of the transient
    assert np.abs(np.array(system.states[-1].velocity)).max() > 0.1
    n_cmd = len(system.commands)
    system.activate(ct, others=[pid])
    assert pid.get_parameter('active').value is False
    system.run_for(0.02)
    new = [c for c in system.commands[n_cmd:] if c.controller == names.COMPUTED_TORQUE]
    old = [c for c in system.commands[:n_cmd] if c.controller == names.JOINT_PID]
    first = new[0]
    t_switch = stamp(first)
    js = next(s for s in system.states if abs(stamp(s) - t_switch) < 1e-9)
    q, dq = np.array(js.position), np.array(js.velocity)
    w = ct.get_parameter('natural_frequency').value
    # the first command is exactly what computed torque demands at zero position error
    demand = hold_demand_computed_torque(q, dq, w)
    np.testing.assert_allclose(first.data, demand, atol=1e-8)
    # the effort jump at the switch is the difference of the two laws' demands, nothing more
    last_old = next(c for c in reversed(old) if stamp(c) < t_switch - 1e-9)
    jump = np.abs(np.array(first.data) - np.array(last_old.data))
    assert np.all(jump <= np.abs(demand - np.array(last_old.data)) + 1e-8)
    # the sim applied it (effort = applied torque, published with the next state)
    after = next(s for s in system.states if stamp(s) > t_switch + 0.5 * DT)
    np.testing.assert_allclose(after.effort, np.clip(demand, -DYN.robot.effort_limit,
                                                     DYN.robot.effort_limit), atol=1e-8)
    # the integrators and metrics restarted at the switch
    ct_states = [m for m in system.controller_states[names.COMPUTED_TORQUE] if m.active]
    assert ct_states[0].cycles == 1 and abs(stamp(ct_states[0]) - t_switch) < 1e-9
    # the old controller stopped and says so; the sim names the new one
    assert not pid.commanding
    assert system.sim._active == names.COMPUTED_TORQUE
    # and back: PD + gravity starts from hold, g(q) - kd dq
    system.activate(pid, others=[ct])
    system.run_for(0.01)
    back = next(c for c in system.commands if c.controller == names.JOINT_PID
                and stamp(c) > t_switch + 0.5 * DT)
    js = next(s for s in system.states if abs(stamp(s) - stamp(back)) < 1e-9)
    q, dq = np.array(js.position), np.array(js.velocity)
    np.testing.assert_allclose(back.data, DYN.gravity(q) - pid.law.pid.kd * dq, atol=1e-8)
    assert ct.get_parameter('active').value is False


def test_velocity_law_switches_the_sim_to_velocity_commands(system):
    pid = system.pid
    assert pid.set_parameters([Parameter('law', value='velocity_pi')])[0].successful
    assert pid.get_parameter('command_mode').value == names.VELOCITY   # it follows the law
    system.activate(pid)
    system.run_for(0.01)
    assert system.sim.core.command_mode == names.VELOCITY
    assert system.commands[-1].mode == names.VELOCITY
    # (0.05 rad: with 0.1 the PI asks for more than the speed limits and the drive, at its
    # limit, lets joint 7 overshoot it by 6 %: the protective stop brakes)
    step = np.array([0.05, 0.0, 0.0, 0.05, 0.0, 0.0, 0.05])
    system.send_reference(HOME + step)
    system.run_for(1.5)
    last = system.controller_states[names.JOINT_PID][-1]
    assert np.abs(np.array(last.error)).max() < 1e-3 * 0.1
    # back to an effort law: the sim follows on the next activation
    system.activate(system.ct, others=[pid])
    assert system.sim.core.command_mode == names.EFFORT


def test_activation_without_a_sim_is_undone_with_the_reason(ros_context):
    ex = EventsExecutor(context=ros_context)
    node = JointPidController(
        context=ros_context, cli_args=['--ros-args', '-r',
                                       f'{names.SRV_ACTIVATE}:=/no_sim_here/activate'],
        parameter_overrides=[Parameter('activation_timeout', value=0.3)])
    ex.add_node(node)
    try:
        assert node.set_parameters([Parameter('active', value=True)])[0].successful
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and node.get_parameter('active').value:
            ex.spin_once(timeout_sec=0.05)
        assert node.get_parameter('active').value is False
        assert not node.commanding
    finally:
        ex.remove_node(node)
        node.destroy_node()
        ex.shutdown()


def test_control_rate_hold_stale_reference_and_saturation_metric():
    system = System(ct_params=[Parameter('control_rate', value=250.0),
                               Parameter('reference_timeout', value=0.05)])
    try:
        ct = system.ct
        system.activate(ct)
        system.run_for(0.005)
        n0 = len(system.commands)
        # a step big enough to saturate joints 2 and 4 at first (M kp e0 > 87 N m)
        step = np.array([0.0, -0.3, 0.0, 0.3, 0.0, 0.0, 0.0])
        system.send_reference(HOME + step)
        system.run_for(0.2)
        cmds = [c for c in system.commands[n0:] if c.controller == names.COMPUTED_TORQUE]
        data = np.array([list(c.data) for c in cmds])
        # every state is answered, but the law runs at 250 Hz: the command changes only
        # every 4th period (zero-order hold in between)
        np.testing.assert_allclose(np.diff([stamp(c) for c in cmds]), DT, atol=1e-9)
        changes = np.flatnonzero(np.abs(np.diff(data, axis=0)).max(axis=1) > 0) + 1
        assert changes.size > 10 and np.all(np.diff(changes) == 4)
        # the reference went stale 0.05 s after it arrived: the node then holds the measured
        # position of that moment (so the error it reports is zero again there)
        msgs = [m for m in system.controller_states[names.COMPUTED_TORQUE] if m.active]
        got = [m for m in msgs if np.allclose(m.reference, HOME + step)]
        assert got, 'the step never arrived'
        t_ref = stamp(got[0])
        held = [m for m in msgs if stamp(m) > t_ref and not np.allclose(m.reference,
                                                                        HOME + step)]
        assert held and stamp(held[0]) == pytest.approx(t_ref + 0.05, abs=1.5 * DT)
        np.testing.assert_allclose(held[0].error, 0.0, atol=1e-12)
        np.testing.assert_allclose(held[-1].reference, held[0].reference, atol=1e-12)
        # saturation_fraction: the fraction of cycles with a command at an effort limit
        limit = DYN.robot.effort_limit
        all_cmds = np.array([list(c.data) for c in system.commands
                             if c.controller == names.COMPUTED_TORQUE])
        last = msgs[-1]
        at_limit = np.count_nonzero((np.abs(all_cmds[:last.cycles]) >= limit).any(axis=1))
        assert at_limit > 0
        assert last.saturation_fraction == pytest.approx(at_limit / last.cycles, rel=1e-12)
    finally:
        system.close()


def test_a_takeover_that_crosses_the_activation_leaves_the_node_inactive(ros_context):
    """The sim switches to us, then at once to another controller, then answers us.

    Whichever arrives first at the node, the answer or the announcements, it must end up
    not commanding, with ``active`` false (a stand-in sim provides the service).
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from robot_interfaces_msgs.msg import SimStatus
    from robot_interfaces_msgs.srv import SwitchController
    from std_msgs.msg import String

    ex = EventsExecutor(context=ros_context)
    fake = rclpy.create_node('fake_sim', context=ros_context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    announce = fake.create_publisher(String, names.ACTIVE_CONTROLLER, latched)

    status = fake.create_publisher(SimStatus, names.SIM_STATUS, 10)

    def on_activate(request, response):
        # what the sim does on a switch (announce, forced status), done twice in a row;
        # the latched topic may deliver only the newest sample, /sim/status keeps both
        for k, name in enumerate((request.controller, 'someone_else'), start=1):
            announce.publish(String(data=name))
            status.publish(SimStatus(active_controller=name, activation=k, sim_id='fake'))
        response.success = True
        response.previous_controller = ''
        response.activation, response.token = 1, 7
        return response

    fake.create_service(SwitchController, names.SRV_ACTIVATE, on_activate)
    node = JointPidController(context=ros_context)
    for n in (fake, node):
        ex.add_node(n)
    try:
        assert node.set_parameters([Parameter('active', value=True)])[0].successful
        deadline = time.monotonic() + 10.0
        answered = False
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
            answered = answered or not node.switching.pending
            if answered and not node.get_parameter('active').value:
                break
        assert answered
        assert node.get_parameter('active').value is False
        assert not node.commanding
    finally:
        for n in (fake, node):
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()


def test_active_true_at_start_up_takes_control_once_the_sim_is_there():
    system = System(pid_params=[Parameter('active', value=True)])
    try:
        assert system.spin_until(lambda: system.pid.commanding, timeout=10.0)
        system.run_for(0.01)
        assert system.sim._active == names.JOINT_PID
        assert system.commands and system.commands[-1].controller == names.JOINT_PID
    finally:
        system.close()
