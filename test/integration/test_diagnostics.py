"""/diagnostics from the sim and the controllers through real DDS (SimRig): OK while all is
well, WARN on rejected inputs and commands (for the period they happen in), ERROR while a
protective stop is latched, back to OK once it is cleared; published on the wall clock, so
a paused sim still reports."""

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile
from std_srvs.srv import SetBool, Trigger

from robot_control_py import health, names
from robot_control_py.diagnostics import diagnostic_array
from robot_interfaces_msgs.msg import JointCommand

pytestmark = pytest.mark.ros

CT = names.COMPUTED_TORQUE
#: Fast diagnostics so the test waits little (the default is 1 Hz).
RATE = 10.0
OK, WARN, ERROR = (bytes([level]) for level in (health.OK, health.WARN, health.ERROR))


class Diagnostics:
    """Every /diagnostics status the rig's probe receives, by name, with arrival times."""

    def __init__(self, rig):
        self.rig = rig
        self.received = []                          # (monotonic time, DiagnosticStatus)
        rig.probe.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on, 100)

    def _on(self, msg):
        now = time.monotonic()
        self.received.extend((now, s) for s in msg.status)

    def next(self, name, after=None):
        """The first status ``name`` received after ``after`` (default: now); spins for it."""
        after = time.monotonic() if after is None else after
        found = []

        def arrived():
            found[:] = [s for t, s in self.received if t > after and s.name == name]
            return bool(found)
        self.rig.spin_until(arrived, timeout=15.0, what=f'a {name} diagnostic')
        return found[0]

    def wait_for(self, name, level, after=None, timeout=15.0):
        """Spin until a status ``name`` with ``level`` arrives after ``after`` (default:
        now); return it."""
        start = time.monotonic() if after is None else after
        hit = []

        def arrived():
            hit[:] = [s for t, s in self.received if t > start and s.name == name
                      and s.level == level]
            return bool(hit)
        self.rig.spin_until(arrived, timeout=timeout, what=f'{name} at level {level}')
        return hit[0]


def rates(*nodes):
    return {n: {'diagnostics_rate': RATE} for n in nodes}


def test_status_messages_carry_the_level_as_a_byte_and_the_values_as_text():
    check = health.Check('sim: loop', health.WARN, 'slow', 'panda', (('rate (Hz)', '850'),))
    msg = diagnostic_array([check], stamp=DiagnosticArray().header.stamp)
    [status] = msg.status
    assert status.level == DiagnosticStatus.WARN == b'\x01'
    assert (status.name, status.message, status.hardware_id) == ('sim: loop', 'slow', 'panda')
    assert [(kv.key, kv.value) for kv in status.values] == [('rate (Hz)', '850')]


def test_all_ok_while_running_and_warn_on_rejected_references(sim_rig_factory):
    rig = sim_rig_factory(controllers=[CT, names.JOINT_PID], params=rates(names.SIM_NODE, CT,
                                                                          names.JOINT_PID))
    diag = Diagnostics(rig)
    rig.run_for(0.2)
    after = time.monotonic()
    for name in ('sim: loop', 'sim: commands', 'sim: safety', f'{CT}: control',
                 f'{names.JOINT_PID}: control'):
        status = diag.next(name, after)
        assert status.level == OK, (name, status.message)
        assert status.hardware_id == 'panda'
    assert diag.next(f'{CT}: control').message.startswith('active: computed_torque')
    assert diag.next(f'{names.JOINT_PID}: control').message == 'inactive'
    values = {kv.key: kv.value for kv in diag.next(f'{CT}: control').values}
    assert values['nominal rate (Hz)'] == '1000' and values['active'] == 'True'
    # a reference with 3 positions for 7 joints: the active controller rejects it, for one
    # period (the inactive one takes no references: it subscribes when it activates)
    sent = time.monotonic()
    rig.send_joint_reference([0.0, 0.0, 0.0])
    status = diag.wait_for(f'{CT}: control', WARN, after=sent)
    assert '1 rejected input(s) in the last period: 3 positions, expected 7' in status.message
    assert {kv.key: kv.value for kv in status.values}['rejected inputs'] == '1'
    assert diag.wait_for(f'{CT}: control', OK)          # the next period is clean again
    idle = diag.next(f'{names.JOINT_PID}: control', sent)
    assert idle.level == OK and idle.message == 'inactive'
    assert {kv.key: kv.value for kv in idle.values}['rejected inputs'] == '0'
    assert diag.next('sim: commands').level == OK       # the sim saw nothing wrong


def test_the_sim_warns_on_rejected_commands_and_reports_while_paused(sim_rig_factory):
    rig = sim_rig_factory(params={names.SIM_NODE: {'active_controller': '*',
                                                   'diagnostics_rate': RATE}}, active=False)
    diag = Diagnostics(rig)
    pub = rig.probe.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))
    assert rig.spin_until(lambda: pub.get_subscription_count() > 0)
    assert diag.next('sim: commands').level == OK
    bad = JointCommand(controller='by_hand', mode=names.EFFORT, data=[1e4] * 7)
    bad.header.stamp = rig.states[-1].header.stamp
    pub.publish(bad)                                    # beyond twice the effort limits
    status = diag.wait_for('sim: commands', WARN)
    assert '1 rejected command(s) in the last period' in status.message
    assert 'beyond 2 x its limit' in status.message
    assert diag.wait_for('sim: commands', OK)
    # paused: the wall-clock timer goes on while sim time stands still
    assert rig.call(SetBool, names.SRV_PAUSE, SetBool.Request(data=True)).success
    first, second = diag.next('sim: loop'), diag.next('sim: loop')
    assert first.level == second.level == OK
    assert first.message == second.message == 'paused'
    clock = [{kv.key: kv.value for kv in s.values}['sim time (s)'] for s in (first, second)]
    assert clock[0] == clock[1]


def test_a_protective_stop_is_an_error_for_the_sim_and_the_controller(sim_rig_factory):
    slow = [0.3] * 7                                # narrowed speed limits, rad/s
    params = rates(names.SIM_NODE, CT)
    params[names.SIM_NODE]['joint_velocity_limits'] = slow
    rig = sim_rig_factory(controllers=[CT], params=params)
    diag = Diagnostics(rig)
    rig.run_for(0.05)
    assert diag.next('sim: safety').level == OK
    rig.send_joint_reference(rig.q + 0.2)           # a step the narrowed limits cannot take
    assert rig.run_until(lambda: rig.status[-1].protective_stop, timeout=2.0)
    stopped = time.monotonic()
    safety = diag.wait_for('sim: safety', ERROR, after=stopped)
    assert safety.message.startswith('protective stop:') and 'rad/s' in safety.message
    assert {kv.key: kv.value for kv in safety.values}['protective stops'] == '1'
    control = diag.wait_for(f'{CT}: control', ERROR, after=stopped)
    assert control.message.startswith('protective stop')
    # at rest after the brake: /sim/recover clears it and both are OK again
    rig.run_for(1.0)
    assert rig.call(Trigger, names.SRV_RECOVER, Trigger.Request()).success
    rig.run_for(0.05)
    assert diag.wait_for('sim: safety', OK).message == 'no protective stop'
    assert diag.wait_for(f'{CT}: control', OK)
    assert np.isfinite(rig.q).all()


def test_a_watchdog_hold_in_real_time_warns(sim_rig_factory):
    rig = sim_rig_factory(lockstep=False, active=False, params={
        names.SIM_NODE: {'active_controller': '*', 'diagnostics_rate': RATE}})
    diag = Diagnostics(rig)
    pub = rig.probe.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))
    assert rig.spin_until(lambda: pub.get_subscription_count() > 0)
    before = diag.next('sim: commands')
    assert before.level == OK and {kv.key: kv.value for kv in before.values}[
        'watchdog holds'] == '0'
    gravity = rig.sim.core.dyn.gravity(rig.q)
    pub.publish(JointCommand(controller='by_hand', mode=names.EFFORT,
                             data=[float(v) for v in gravity]))
    # one command, then none: command_timeout (0.02 s) later the watchdog holds the arm,
    # by wall time, or by sim time where the machine stalled the loop and it caught up
    status = diag.wait_for('sim: commands', WARN)
    assert 'watchdog safe hold' in status.message, status.message
    assert ('no valid command' in status.message
            or 's of sim time old' in status.message), status.message
    assert {kv.key: kv.value for kv in status.values}['watchdog holds'] == '1'
