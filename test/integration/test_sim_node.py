"""The `sim` node in an in-process executor over real DDS, against SimCore and theory.

Most tests run the node in lockstep mode: a test controller answers each /joint_states
message with a JointCommand stamped like it, so the runs are deterministic and fast.
"""

import math
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile

from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from robot_control_py import names
from robot_interfaces_msgs.msg import JointCommand, SimStatus
from robot_interfaces_msgs.srv import ApplyWrench, ResetSim, SwitchController
from robot_sim_py.sim_core import SimCore
from robot_sim_py.sim_node import SimNode

from conftest import spin_until

pytestmark = pytest.mark.ros

ME = 'tester'


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _t(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


class Driver:
    """Test controller and observer: records what the sim publishes, sends commands.

    ``policy(state_msg) -> data or None`` answers each state (echoing its stamp).
    """

    def __init__(self, executor, name=ME):
        self.ex = executor
        self.node = rclpy.create_node(name, context=executor.context)
        executor.add_node(self.node)
        self.states, self.status, self.active, self.wrenches, self.clock = [], [], [], [], []
        self.stamps = set()
        self.policy = None
        self.mode = names.EFFORT
        self.controller = name
        self.token = 0
        n = self.node
        qos = QoSProfile(depth=1000)
        n.create_subscription(JointState, names.JOINT_STATES, self._on_state, qos)
        n.create_subscription(SimStatus, names.SIM_STATUS, self.status.append, qos)
        n.create_subscription(WrenchStamped, names.WRENCH, self.wrenches.append, qos)
        n.create_subscription(Clock, names.CLOCK, self.clock.append, qos)
        n.create_subscription(String, names.ACTIVE_CONTROLLER, self.active.append,
                              QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.pub = n.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))

    def _on_state(self, msg):
        self.states.append(msg)
        self.stamps.add(_stamp_ns(msg))
        if self.policy is not None:
            data = self.policy(msg)
            if data is not None:
                self.send(data, stamp=msg.header.stamp)

    def bind(self, response, topic):
        """Command like an activated controller: on ``topic``, with the response's token."""
        self.pub = self.node.create_publisher(JointCommand, topic, QoSProfile(depth=10))
        self.token = response.token
        assert self.spin_until(lambda: self.pub.get_subscription_count() > 0)

    def send(self, data, stamp=None, joint_names=(), mode=None, controller=None, token=None,
             max_age=0.0):
        cmd = JointCommand()
        cmd.max_age = float(max_age)
        cmd.token = self.token if token is None else token
        if stamp is not None:
            cmd.header.stamp = stamp
        cmd.controller = self.controller if controller is None else controller
        cmd.mode = self.mode if mode is None else mode
        cmd.name = list(joint_names)
        cmd.data = [float(v) for v in data]
        self.pub.publish(cmd)

    def spin_until(self, predicate, timeout=10.0):
        return spin_until(self.ex, predicate, timeout=timeout, step=0.002)

    def wait_connected(self, sim):
        assert self.spin_until(lambda: self.pub.get_subscription_count() > 0 and self.states)

    def call(self, srv_type, name, **fields):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=10.0), name
        request = srv_type.Request()
        for k, v in fields.items():
            setattr(request, k, v)
        future = client.call_async(request)
        assert self.spin_until(future.done), f'{name} did not answer'
        self.node.destroy_client(client)
        return future.result()

    def last_status(self, predicate=lambda s: True, timeout=5.0):
        assert self.spin_until(lambda: any(predicate(s) for s in self.status), timeout), \
            [s.message for s in self.status[-3:]]
        return [s for s in self.status if predicate(s)][-1]


def _start(executor, **params):
    params.setdefault('lockstep', True)
    params.setdefault('active_controller', ME)
    sim = SimNode(context=executor.context,
                  parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    executor.add_node(sim)
    return sim


def _q(msg):
    return np.array(msg.position)


def _ee(sim, q):
    return sim.core.dyn.ee_pose(q).translation


def _run_steps(driver, count, timeout=30.0):
    target = len(driver.stamps) + count
    assert driver.spin_until(lambda: len(driver.stamps) >= target, timeout), \
        f'only {len(driver.stamps)} states'


# --------------------------------------------------------------------------- real time
# The real-time tests judge the loop's rules (pacing, catch-up, watchdog clocks, pause), not
# its speed: rates are benchmarks. Those that stall the loop run it at 250 Hz x 4 MuJoCo steps,
# which a loaded 2-core VM keeps pace with; the rules are the same at any rate.
SLOW = dict(state_rate=250.0)
SLOW_PERIOD = 0.004


def _sim_and_wall(sim):
    with sim.lock:
        return sim.core.t, time.monotonic()


def test_real_time_states_names_order_pacing_and_topics(executor):
    wall0 = time.monotonic()
    sim = _start(executor, lockstep=False)
    d = Driver(executor)
    d.wait_connected(sim)
    ahead = []
    # Paced by wall time: sim time (from 0 at the start) never runs ahead of it, beyond the
    # period in progress; a catch-up after a stall may only close the gap.
    d.spin_until(lambda: ahead.append(_sim_and_wall(sim)) or len(d.states) > 50 and
                 time.monotonic() - wall0 > 1.0, timeout=10.0)
    assert len(d.states) > 50 and ahead[-1][0] > ahead[0][0]
    assert max(t - (w - wall0) for t, w in ahead) <= 0.001 + 1e-9
    msg = d.states[-1]
    assert list(msg.name) == list(sim.core.robot.joint_names)   # the URDF order
    assert list(msg.name) == [f'panda_joint{i}' for i in range(1, 8)]
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 7
    # No command: the safe hold keeps the arm at home, the effort is gravity compensation.
    np.testing.assert_allclose(_q(msg), sim.core.robot.home, atol=1e-9)
    np.testing.assert_allclose(np.array(msg.effort), sim.core.dyn.gravity(_q(msg)), atol=1e-6)
    stamps = [_stamp_ns(s) for s in d.states]
    steps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert all(s > 0 and s % 1_000_000 == 0 for s in steps)   # whole 1 ms sim periods
    assert d.clock and d.wrenches and d.wrenches[-1].header.frame_id == names.FT_FRAME
    st = d.last_status(lambda s: s.achieved_rate > 0.0 and s.steps > 100, timeout=5.0)
    assert st.holding and not st.lockstep and st.target_rate == 1000.0
    # One window: the real-time factor is the achieved rate over the target rate.
    assert st.real_time_factor == pytest.approx(st.achieved_rate / st.target_rate, rel=1e-9)
    assert d.active and d.active[-1].data == ME


def _lag(sim, t0, wall0):
    """Wall time minus sim time since (t0, wall0), s."""
    t, wall = _sim_and_wall(sim)
    return (wall - wall0) - (t - t0)


@pytest.mark.parametrize('max_catch_up', [1.0, 0.01])
def test_real_time_catches_up_after_a_stall_within_max_catch_up(executor, max_catch_up):
    sim = _start(executor, lockstep=False, max_catch_up=max_catch_up, **SLOW)
    stall = 0.3
    assert spin_until(executor, lambda: sim.core.t > 0.05)
    with sim.lock:                          # the loop cannot step: a stalled machine
        t0, wall0, overruns0 = sim.core.t, time.monotonic(), sim.overruns
        time.sleep(stall)
    if max_catch_up > stall:
        # The missed periods run back to back until sim time is with wall time again.
        caught_up = spin_until(executor, lambda: _lag(sim, t0, wall0) < 2 * SLOW_PERIOD,
                               timeout=5.0)
        lag, overruns = _lag(sim, t0, wall0), sim.overruns - overruns0
        assert caught_up and overruns == 0, (overruns, lag)
    else:
        # Too far behind: the missed periods were skipped and counted, never made up.
        assert spin_until(executor, lambda: sim.overruns > overruns0, timeout=5.0)
        spin_until(executor, lambda: time.monotonic() - wall0 > stall + 0.3)
        lag = _lag(sim, t0, wall0)
        assert lag > stall - max_catch_up - SLOW_PERIOD, lag


def _zero_torque_through_a_catch_up(executor, max_age=0.0, **params):
    """Stall the real-time loop 0.3 s, send a zero torque for the sim's last state, let it
    catch up; return (sim time since that state, zero torque applied?) of each later state,
    and the statuses."""
    sim = _start(executor, lockstep=False, max_catch_up=1.0, **SLOW, **params)
    d = Driver(executor)
    d.wait_connected(sim)
    with sim.lock:                          # a stall: the loop cannot step
        t_stall = time.monotonic()
        d.spin_until(lambda: time.monotonic() - t_stall > 0.3)
        # The state the sim last published (a loaded machine may not have delivered it yet).
        last_ns = int(round(sim.core.t * 1e9))
        last = Time(sec=last_ns // 1_000_000_000, nanosec=last_ns % 1_000_000_000)
        d.send(np.zeros(7), stamp=last, max_age=max_age)    # just in time for that state
        assert d.spin_until(lambda: sim._pending is not None)
    # The sim runs the 75 missed periods back to back; the command arrived a few ms of wall
    # time ago, but it answers a state that falls further back in sim time every period.
    # Not spinning meanwhile leaves the loop thread the interpreter, so the catch-up runs
    # well ahead of the wall-clock watchdog (the states wait in the reader's queue).
    time.sleep(0.3)
    d.spin_until(lambda: time.monotonic() - t_stall > 0.9)
    after = [((_stamp_ns(s) - last_ns) * 1e-9, np.abs(np.array(s.effort)).max() < 1e-12)
             for s in d.states if _stamp_ns(s) > last_ns]
    return after, d.status


def _applied_for(after, limit):
    """Assert the zero torque acted for ``limit`` of sim time past its state, then the hold.

    The age is checked before each period, so the last state with the command applied is
    at most one period past ``limit``, and the hold starts no earlier than ``limit``.
    """
    zero = [t for t, z in after if z]
    held = [t for t, z in after if not z and t < 0.3]
    assert zero and held, after[:5]
    assert max(zero) <= limit + SLOW_PERIOD + 1e-6, (zero, held[:3])
    assert min(held) >= limit - 1e-6, (zero, held[:3])


def test_catching_up_holds_a_command_no_longer_than_command_timeout_of_sim_time(executor):
    timeout = 0.05
    after, status = _zero_torque_through_a_catch_up(executor, command_timeout=timeout)
    # Applied for command_timeout of sim time, then the safe hold, while the sim was still
    # catching up (without the sim-time check: for all 0.3 s).
    _applied_for(after, timeout)
    assert any('catching up' in s.message for s in status), [s.message for s in status]


def test_a_command_is_not_applied_beyond_its_max_age_of_sim_time(executor):
    """JointCommand.max_age (the delay the sender's gains tolerate) tightens command_timeout:
    the held command acts for max_age of sim time past its state, then the safe hold."""
    max_age = 0.012
    # command_timeout (also the wall-clock limit) far above max_age: only max_age can act.
    after, status = _zero_torque_through_a_catch_up(executor, max_age=max_age,
                                                    command_timeout=1.0)
    _applied_for(after, max_age)
    assert any('JointCommand.max_age' in s.message for s in status), \
        [s.message for s in status]


def test_a_max_age_that_is_not_a_finite_number_at_least_0_is_rejected(executor):
    sim = _start(executor)
    d = Driver(executor)
    d.wait_connected(sim)
    stamp = d.states[-1].header.stamp
    for bad in (math.nan, -0.01, math.inf):
        d.send(np.zeros(7), stamp=stamp, max_age=bad)
    st = d.last_status(lambda s: s.rejected_commands == 3)
    assert 'max_age' in st.message, st.message
    assert len({_stamp_ns(s) for s in d.states}) == 1          # nothing was applied


def test_watchdog_holds_the_arm_and_the_next_command_releases_it(executor):
    sim = _start(executor, lockstep=False, command_timeout=0.05, **SLOW)
    d = Driver(executor)
    dyn = sim.core.dyn
    # A gravity-compensating controller with a little damping.
    d.policy = lambda s: dyn.gravity(_q(s)) - 0.5 * np.array(s.velocity)
    d.wait_connected(sim)
    assert d.spin_until(lambda: not sim._holding)
    d.last_status(lambda s: not s.holding)
    d.policy = None                                  # the controller stops
    st = d.last_status(lambda s: s.holding and 'watchdog' in s.message)
    assert "'tester'" in st.message
    assert d.spin_until(lambda: sim._holding)
    with sim.lock:
        t_trip, q_trip = sim.core.t, sim.core.state().q.copy()
    start = _ee(sim, q_trip)
    assert d.spin_until(lambda: _t(d.states[-1]) > t_trip + 2.0, timeout=30.0)
    drift = max(np.linalg.norm(_ee(sim, _q(s)) - start) for s in d.states
                if _t(s) > t_trip)
    assert drift < 1e-3, f'EE drifted {drift * 1e3:.3f} mm in the hold'
    # A zero torque for 2 s would drop the EE by metres; the hold's effort is g(q) - kd dq.
    last = d.states[-1]
    np.testing.assert_allclose(np.array(last.effort), dyn.gravity(_q(last)), atol=1e-3)
    # The next valid command leaves the hold.
    d.policy = lambda s: dyn.gravity(_q(s))
    d.last_status(lambda s: not s.holding and s.sim_time > t_trip + 2.0)


def test_pause_single_step_and_resume(executor):
    sim = _start(executor, lockstep=False, **SLOW)
    d = Driver(executor)
    d.wait_connected(sim)
    assert not d.call(Trigger, names.SRV_STEP).success     # only while paused
    assert d.call(SetBool, names.SRV_PAUSE, data=True).success
    d.last_status(lambda s: s.paused)
    t = sim.core.t
    t_ns = int(round(t * 1e9))
    # The state of the paused time arrives (on a loaded machine after a while), none later.
    assert d.spin_until(lambda: t_ns in d.stamps, timeout=10.0)
    d.spin_until(lambda: False, timeout=0.3)
    assert sim.core.t == t and max(d.stamps) == t_ns       # nothing moves while paused
    r = d.call(Trigger, names.SRV_STEP)
    assert r.success, r.message
    stepped = t_ns + int(round(SLOW_PERIOD * 1e9))         # exactly one period
    assert d.spin_until(lambda: stepped in d.stamps)
    assert sim.core.t == pytest.approx(t + SLOW_PERIOD, abs=1e-9)
    d.spin_until(lambda: False, timeout=0.2)
    assert max(d.stamps) == stepped and sim.core.t == pytest.approx(t + SLOW_PERIOD, abs=1e-9)
    assert d.call(SetBool, names.SRV_PAUSE, data=False).success
    assert d.spin_until(lambda: len([s for s in d.stamps if s > stepped]) > 20)


# ---------------------------------------------------------------------------- lockstep
def test_effort_commands_by_order_and_by_name_with_saturation(executor):
    sim = _start(executor)
    d = Driver(executor)
    d.wait_connected(sim)
    ref = SimCore('panda')
    limit = ref.robot.effort_limit
    s0 = d.states[-1]
    assert _stamp_ns(s0) == 0 and np.array_equal(_q(s0), ref.robot.home)
    # By the documented order (empty names = /joint_states order).
    tau1 = ref.dyn.gravity(ref.robot.home) + np.linspace(-1.0, 1.0, 7)
    d.send(tau1, stamp=s0.header.stamp)
    assert d.spin_until(lambda: len(d.states) >= 2 and _stamp_ns(d.states[-1]) > 0)
    s1 = d.states[-1]
    ref.step(tau1)
    assert _stamp_ns(s1) == 1_000_000
    np.testing.assert_array_equal(np.array(s1.effort), tau1)
    np.testing.assert_array_equal(_q(s1), ref.state().q)      # the same physics, to the bit
    # By name, in reverse order, with joint 2 at 1.5 times its limit (beyond
    # max_command_ratio = 2 times a command is malformed: test_safety_commands).
    tau2 = tau1.copy()
    tau2[1] = 1.5 * limit[1]
    rev = list(reversed(ref.joint_names))
    d.send(tau2[::-1], stamp=s1.header.stamp, joint_names=rev)
    assert d.spin_until(lambda: _stamp_ns(d.states[-1]) == 2_000_000)
    s2 = d.states[-1]
    ref.step(tau2)
    applied = np.clip(tau2, -limit, limit)
    np.testing.assert_array_equal(np.array(s2.effort), applied)   # saturation is visible
    assert s2.effort[1] == limit[1] == 87.0
    np.testing.assert_array_equal(_q(s2), ref.state().q)
    np.testing.assert_array_equal(np.array(s2.velocity), ref.state().dq)
    assert sim.rejected_commands == 0 and sim.ignored_commands == 0


def _bad_commands(joint_names):
    ok = [0.0] * 7
    unknown = list(joint_names[:6]) + ['elbow_of_doom']
    return [
        ('wrong size', dict(data=[0.0] * 6)),
        ('wrong size by name', dict(data=[0.0] * 6, joint_names=joint_names[:6])),
        ('NaN', dict(data=[0.0, math.nan] + [0.0] * 5)),
        ('inf', dict(data=[math.inf] + [0.0] * 6)),
        ('unknown joint', dict(data=ok, joint_names=unknown)),
        ('duplicate joint', dict(data=ok, joint_names=list(joint_names[:6]) +
                                 [joint_names[0]])),
        ('names/data mismatch', dict(data=[0.0] * 8, joint_names=joint_names)),
        ('wrong mode', dict(data=ok, mode=names.VELOCITY)),
        ('empty mode', dict(data=ok, mode='')),
    ]


def test_every_bad_command_is_rejected_counted_and_changes_nothing(executor):
    sim = _start(executor)
    d = Driver(executor)
    d.wait_connected(sim)
    s0 = d.states[-1]
    huge = [1e6] * 7                       # would saturate every joint if applied
    for k, (what, kw) in enumerate(_bad_commands(list(sim.core.joint_names)), start=1):
        if kw['data'] == [0.0] * 7:
            kw = dict(kw, data=huge)
        d.send(stamp=s0.header.stamp, **kw)
        assert d.spin_until(lambda: sim.rejected_commands == k), what
        assert sim.core.steps == 0, what                  # nothing was applied
    st = d.last_status(lambda s: s.rejected_commands == k)
    assert 'rejected command' in st.message
    # Well-formed commands from a controller that is not active: ignored, not rejected.
    d.send(1.5 * sim.core.robot.effort_limit, stamp=s0.header.stamp, controller='intruder')
    assert d.spin_until(lambda: sim.ignored_commands == 1)
    assert sim.rejected_commands == k and sim.core.steps == 0
    d.last_status(lambda s: s.ignored_commands == 1)
    # The next valid command gives exactly the no-bad-input baseline.
    ref = SimCore('panda')
    d.send(np.zeros(7), stamp=s0.header.stamp)
    assert d.spin_until(lambda: _stamp_ns(d.states[-1]) == 1_000_000)
    ref.step(np.zeros(7))
    s1 = d.states[-1]
    np.testing.assert_array_equal(_q(s1), ref.state().q)
    np.testing.assert_array_equal(np.array(s1.velocity), ref.state().dq)
    np.testing.assert_array_equal(np.array(s1.effort), 0.0)


def _lockstep_run(executor, steps=300):
    sim = _start(executor)
    d = Driver(executor)
    dyn = sim.core.dyn

    def policy(s):
        k = _stamp_ns(s) // 1_000_000
        return (dyn.gravity(_q(s)) + 3.0 * np.sin(0.05 * k + np.arange(7))
                - 1.0 * np.array(s.velocity))

    d.policy = policy
    d.wait_connected(sim)
    _run_steps(d, steps)
    d.policy = None
    unique = {}
    for s in d.states:
        blob = (np.array(s.position).tobytes() + np.array(s.velocity).tobytes()
                + np.array(s.effort).tobytes())
        # A republished state (nobody answered for 0.5 s) is the same message again.
        assert unique.setdefault(_stamp_ns(s), blob) == blob
    wrench = {_stamp_ns(w): (w.wrench.force.x, w.wrench.torque.z) for w in d.wrenches}
    executor.remove_node(sim)
    sim.destroy_node()
    executor.remove_node(d.node)
    d.node.destroy_node()
    return unique, wrench


def test_two_lockstep_runs_are_bit_identical(executor):
    a, wa = _lockstep_run(executor)
    b, wb = _lockstep_run(executor)
    n = min(len(a), len(b))
    assert n >= 300
    keys = sorted(a)[:n]
    assert keys == sorted(b)[:n]
    assert keys == [k * 1_000_000 for k in range(n)]       # every period, no gap
    assert all(a[k] == b[k] for k in keys)
    moved = np.frombuffer(a[keys[-1]][:56]) - np.frombuffer(a[keys[0]][:56])
    assert np.abs(moved).max() > 1e-3                       # the runs did something


def test_status_reports_the_state_to_command_latency_and_stale_commands(executor):
    sim = _start(executor)
    d = Driver(executor)
    delay = 0.003
    d.wait_connected(sim)

    def answer(msg):
        time.sleep(delay)                   # a controller that takes 3 ms to answer
        return sim.core.dyn.gravity(_q(msg))
    d.policy = answer
    first = d.last_status(lambda s: s.commands_in_time > 0.0, timeout=10.0)
    # The latency figures change once per window: the window after the next one holds only
    # answered states (first's may hold the unanswered start, and so may statuses sent
    # between windows).
    w1 = d.last_status(lambda s: s.steps > first.steps and s.commands_in_time > 0.0
                       and s.latency_max != first.latency_max, timeout=10.0)
    st = d.last_status(lambda s: s.steps > w1.steps + 100 and s.commands_in_time > 0.0
                       and s.latency_max != w1.latency_max, timeout=10.0)
    # The sim times its state's publication to the command echoing that stamp.
    assert delay <= st.latency_p50 <= st.latency_p99 <= st.latency_max < 1.0
    assert st.commands_in_time > 0.95            # lockstep: every answer is to the newest state
    assert st.overruns == 0 and st.stale_commands == 0
    d.policy = None
    d.send(np.zeros(7), stamp=d.states[0].header.stamp)     # answers an old state
    st = d.last_status(lambda s: s.stale_commands == 1)
    # Without answers in a window the latency is NaN and nothing was in time.
    st = d.last_status(lambda s: math.isnan(s.latency_p50), timeout=5.0)
    assert math.isnan(st.latency_max) and st.commands_in_time == 0.0


def test_reset_recovers_from_a_forced_divergence(executor):
    sim = _start(executor)
    d = Driver(executor)
    dyn = sim.core.dyn
    d.policy = lambda s: dyn.gravity(_q(s))
    d.wait_connected(sim)
    _run_steps(d, 10)
    with sim.lock:                                     # the test hook: corrupt the state
        sim.core.data.qvel[2] = math.nan
    st = d.last_status(lambda s: s.diverged)
    assert 'diverged' in st.message and 'reset' in st.message
    n = len(d.states)
    assert all(np.isfinite(_q(s)).all() for s in d.states)   # nothing bad was published
    d.send(np.zeros(7), stamp=d.states[-1].header.stamp)
    d.spin_until(lambda: False, timeout=0.3)
    assert len(d.states) == n                                 # stopped
    bad = d.call(ResetSim, names.SRV_RESET, positions=[0.0] * 3)
    assert not bad.success and '7 entries' in bad.message and sim.core.diverged
    t_before = _t(d.states[-1])
    r = d.call(ResetSim, names.SRV_RESET, configuration='home')
    assert r.success, r.message
    d.last_status(lambda s: not s.diverged)
    assert d.spin_until(lambda: len(d.states) > n + 20)      # running again
    after = [s for s in d.states[n:]]
    assert _t(after[0]) > t_before                            # the clock never goes back
    np.testing.assert_array_equal(_q(after[0]), sim.core.robot.home)
    assert all(np.isfinite(_q(s)).all() for s in after)
    # Reset to explicit positions and to 'zero'.
    q = sim.core.robot.home + 0.1
    assert d.call(ResetSim, names.SRV_RESET, positions=list(q)).success
    assert d.spin_until(lambda: any(np.array_equal(_q(s), q) for s in d.states[n:]))
    assert not d.call(ResetSim, names.SRV_RESET, configuration='upside_down').success


def test_apply_wrench_pushes_the_arm_and_the_sensor_reads_it(executor):
    sim = _start(executor)
    d = Driver(executor)
    dyn = sim.core.dyn
    d.policy = lambda s: dyn.gravity(_q(s)) - 2.0 * np.array(s.velocity)
    d.wait_connected(sim)
    _run_steps(d, 5)
    start = _ee(sim, _q(d.states[-1]))
    assert not d.call(ApplyWrench, names.SRV_APPLY_WRENCH, body='nose').success
    req = ApplyWrench.Request()
    req.wrench.force.y = 10.0
    r = d.call(ApplyWrench, names.SRV_APPLY_WRENCH, wrench=req.wrench, duration=0.1)
    assert r.success, r.message
    n_w = len(d.wrenches)
    _run_steps(d, 200)
    moved = _ee(sim, _q(d.states[-1])) - start
    assert moved[1] > 2e-3, moved                      # pushed along +y
    # While pushed, the sensor reads the wrench the EE applies to the pusher: -10 N y.
    forces = [np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z])
              for w in d.wrenches[n_w:]]
    pushed = [f for f in forces if np.linalg.norm(f) > 1e-6]
    assert 50 <= len(pushed) <= 110                    # about 0.1 s of 1 ms periods
    assert all(abs(np.linalg.norm(f) - 10.0) < 1e-6 for f in pushed)
    assert np.linalg.norm(forces[-1]) == 0.0           # the push is over


def test_static_press_wrench_message_balances_joint_torques(executor):
    probe = SimCore('panda')
    z_ee = probe.dyn.ee_pose(probe.robot.home).translation[2]
    # 1 mm below the tool: from 1 cm the fall would hit the table with over 150 N (the
    # protective stop's max_contact_force)
    offset = z_ee - probe.robot.spec.contact_radius - 0.001
    sim = _start(executor, surface='table', surface_offset=offset)
    d = Driver(executor)
    dyn = sim.core.dyn
    push = np.array([0.0, 0.0, -15.0, 0.0, 0.0, 0.0])
    d.policy = lambda s: (dyn.gravity(_q(s)) + dyn.jacobian(_q(s)).T @ push
                          - 6.0 * np.array(s.velocity))
    d.wait_connected(sim)
    _run_steps(d, 1500)
    d.policy = None
    s = d.states[-1]
    assert d.spin_until(lambda: any(_stamp_ns(w) == _stamp_ns(s) for w in d.wrenches))
    w = next(w for w in reversed(d.wrenches) if _stamp_ns(w) == _stamp_ns(s))
    assert w.header.frame_id == names.FT_FRAME
    q = _q(s)
    assert np.abs(np.array(s.velocity)).max() < 1e-4
    # Sensor frame -> world axes about the EE point, with the flange pose from Pinocchio.
    robot = sim.core.robot
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    flange = data.oMf[robot.flange_frame_id]
    ee = data.oMf[robot.ee_frame_id].translation
    f_s = np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z])
    m_s = np.array([w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z])
    f = flange.rotation @ f_s
    m = flange.rotation @ m_s + np.cross(flange.translation - ee, f)
    F = np.concatenate([f, m])
    # tau - g(q) = J^T F (seed 002, 11.5) to 1e-3 N m (residual: damping at |dq| < 1e-4).
    np.testing.assert_allclose(np.array(s.effort) - dyn.gravity(q), dyn.jacobian(q).T @ F,
                               atol=1e-3)
    np.testing.assert_allclose(F, push, atol=0.02)


def test_switching_the_active_controller_and_the_command_mode(executor):
    sim = _start(executor, active_controller='a')
    d = Driver(executor, name='switch_tester')
    d.wait_connected(sim)
    assert d.spin_until(lambda: d.active and d.active[-1].data == 'a')
    s0 = d.states[-1]
    d.send(np.zeros(7), stamp=s0.header.stamp, controller='b')
    assert d.spin_until(lambda: sim.ignored_commands == 1)
    r = d.call(SwitchController, names.SRV_ACTIVATE, controller='b')
    assert r.success and r.previous_controller == 'a' and r.token != 0
    assert d.spin_until(lambda: d.active[-1].data == 'b')
    assert sim.get_parameter('active_controller').value == 'b'
    # An activated controller commands on its own topic, with the token of its activation.
    hand = d.pub
    d.bind(r, names.command_topic('b'))
    assert d.spin_until(lambda: hand.get_subscription_count() == 0)   # not heard any more
    d.send(np.zeros(7), stamp=s0.header.stamp, controller='a')      # superseded
    assert d.spin_until(lambda: sim.ignored_commands == 2)
    d.send(np.zeros(7), stamp=s0.header.stamp, controller='b', token=r.token + 1)
    assert d.spin_until(lambda: sim.ignored_commands == 3)          # not this activation's
    assert sim.core.steps == 0
    d.send(np.zeros(7), stamp=s0.header.stamp, controller='b')
    assert d.spin_until(lambda: sim.core.steps == 1)
    # A bad mode in the request changes nothing.
    r = d.call(SwitchController, names.SRV_ACTIVATE, controller='c', mode='torque')
    assert not r.success and sim._active == 'b'
    # Switching to velocity mode: effort commands are now rejected, velocity applied.
    r = d.call(SwitchController, names.SRV_ACTIVATE, controller='b', mode=names.VELOCITY)
    assert r.success and sim.get_parameter('command_mode').value == names.VELOCITY
    d.controller, d.mode, d.token = 'b', names.VELOCITY, r.token
    s1 = d.states[-1]
    d.send(np.zeros(7), stamp=s1.header.stamp, mode=names.EFFORT)
    assert d.spin_until(lambda: sim.rejected_commands == 1)
    target = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -0.2])
    d.policy = lambda s: target
    d.send(target, stamp=s1.header.stamp)
    _run_steps(d, 200)
    np.testing.assert_allclose(np.array(d.states[-1].velocity), target, atol=0.01)
    # Deactivating ('' = nobody): everything is ignored.
    d.policy = None
    assert d.call(SwitchController, names.SRV_ACTIVATE, controller='').success
    assert d.spin_until(lambda: d.active[-1].data == '')


def test_invalid_parameters_are_refused_with_the_reason(executor):
    sim = _start(executor)

    def refused(name, value):
        (r,) = sim.set_parameters([Parameter(name, value=value)])
        assert not r.successful, (name, value)
        return r.reason

    assert 'whole multiple of timestep' in refused('state_rate', 300.0)
    assert 'read-only' in refused('robot', 'ur5').lower()
    # Fixed parameters are read-only in their descriptors, which say how to set them.
    for name, value in (('timestep', 0.002), ('lockstep', False), ('surface', 'table')):
        assert 'read-only' in refused(name, value).lower()
        assert f'--ros-args -p {name}' in sim.describe_parameter(name).additional_constraints
    refused('command_timeout', -1.0)                       # outside its range
    refused('state_rate', 0.0)
    assert 'wrench_bias' in refused('wrench_bias', [1.0, 2.0])
    assert 'wrench_noise_std' in refused('wrench_noise_std', [-1.0])
    assert 'command_mode' in refused('command_mode', 'position')
    assert sim.get_parameter('state_rate').value == 1000.0 and sim._substeps == 1
    # Valid run-time changes take effect.
    assert sim.set_parameters([Parameter('state_rate', value=500.0)])[0].successful
    assert sim._substeps == 2
    bias = [1.0, 0.0, 0.0, 0.0, 0.0, 0.5]
    assert sim.set_parameters([Parameter('wrench_bias', value=bias)])[0].successful
    with sim.lock:
        sim.core.step(None, force=True)
        np.testing.assert_allclose(sim.core.wrench(), bias)
    # Invalid start-up parameters: the node refuses to start, with the reason.
    for bad, match in ((dict(state_rate=300.0), 'whole multiple'),
                       (dict(surface='floor'), 'surface'),
                       (dict(command_mode='torque'), 'command_mode'),
                       (dict(initial_positions=[0.0]), 'entries')):
        with pytest.raises(ValueError, match=match):
            SimNode(node_name='sim_bad', context=executor.context,
                    parameter_overrides=[Parameter(k, value=v) for k, v in bad.items()])
