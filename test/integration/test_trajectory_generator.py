"""trajectory_generator node in an in-process executor, fed by a fake /joint_states.

Most tests drive sim time: the test publishes /clock one period at a time, so each
set-point's stamp is known exactly and is compared with the trajectory library
sampled at that stamp (the library is tested against theory in
test/unit/test_trajectory.py; here the checks are that the node streams what the
library plans, from the right start state, and the theory that ties the streams
together: twist = d/dt pose, a straight line, trapezoid times d/v + v/a).
"""

import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_interfaces_msgs.msg import ReferenceStream, TaskReference as TaskReferenceMsg
from robot_interfaces_msgs.srv import JointGoal, LoadScenario, PoseGoal

from robot_control_py import names
from robot_control_py.laws.base import JointReference, RobotState, TaskReference
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.nodes.trajectory_generator import TrajectoryGenerator
from robot_control_py.trajectory.goals import joint_goal_specs, pose_goal_spec
from robot_control_py.ros_env import localhost_only
from robot_control_py.spatial import quaternion_matrix, so3_exp, so3_log
from robot_control_py.trajectory.scenario import Planner, joint_goal, load_scenario
from robot_control_py.trajectory.validation import PANDA_JOINT_LIMITS, TrajectoryError

from conftest import VENV, spin_until

pytestmark = pytest.mark.ros

RATE = 100.0                    # Hz; the clock advances one period per step
PERIOD_NS = 10_000_000
START_NS = 100 * 10 ** 9        # sim time when the tests start, ns
ROBOT = load_robot('panda')
DYN = Dynamics(ROBOT)
HOME = ROBOT.home.copy()
JOINTS = list(ROBOT.joint_names)
LIM = PANDA_JOINT_LIMITS


def _sec(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def _pose(msg):
    p, o = msg.pose.position, msg.pose.orientation
    return np.array([p.x, p.y, p.z]), quaternion_matrix([o.x, o.y, o.z, o.w])


def _vec6(a, b):
    return np.array([a.x, a.y, a.z, b.x, b.y, b.z])


def _point(q, t, dq=()):
    pt = JointTrajectoryPoint(positions=[float(x) for x in q],
                              velocities=[float(x) for x in dq])
    pt.time_from_start.sec = int(t)
    pt.time_from_start.nanosec = int(round((t - int(t)) * 1e9))
    return pt


def _trajectory(points, joints=JOINTS, order=None):
    """JointTrajectory of (time, q[, dq]) in model order, columns permuted by ``order``."""
    order = list(range(len(joints))) if order is None else order
    msg = JointTrajectory(joint_names=[joints[i] for i in order])
    for p in points:
        t, q = p[0], np.asarray(p[1])
        dq = np.asarray(p[2])[order] if len(p) > 2 else ()
        msg.points.append(_point(q[order], t, dq))
    return msg


class Rig:
    """The generator node plus a test node: /clock, /joint_states, goals, recorders."""

    def __init__(self, executor, sim_time=True, state=None, drive_clock=True, **params):
        self.ex = executor
        ctx = executor.context
        overrides = [Parameter('use_sim_time', value=sim_time), Parameter('rate', value=RATE)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        self.gen = TrajectoryGenerator(context=ctx, parameter_overrides=overrides)
        self.node = rclpy.create_node('trajectory_test_rig', context=ctx)
        executor.add_node(self.gen)
        executor.add_node(self.node)
        n = self.node
        self.joint, self.task, self.progress = [], [], []
        n.create_subscription(JointTrajectory, names.JOINT_REFERENCE, self.joint.append, 100)
        n.create_subscription(TaskReferenceMsg, names.TASK_REFERENCE, self.task.append, 100)
        n.create_subscription(Float64, names.TRAJECTORY_PROGRESS,
                              lambda m: self.progress.append(m.data), 100)
        self.clock = n.create_publisher(Clock, names.CLOCK, 10)
        self.states = n.create_publisher(JointState, names.JOINT_STATES, 10)
        self.goals = n.create_publisher(JointTrajectory, names.JOINT_GOAL_TOPIC, 10)
        self.clients = {srv: n.create_client(srv, name) for srv, name in (
            (JointGoal, names.SRV_JOINT_GOAL), (PoseGoal, names.SRV_POSE_GOAL),
            (LoadScenario, names.SRV_LOAD_SCENARIO))}
        assert spin_until(executor, lambda: all(c.service_is_ready()
                                                for c in self.clients.values()))
        assert spin_until(executor, self._matched)
        self.ns = START_NS
        if sim_time and drive_clock:
            self.set_clock(self.ns)
        if state is not None:
            self.send_state(state)

    def _matched(self):
        return (self.states.get_subscription_count() > 0
                and self.goals.get_subscription_count() > 0
                and self.gen.count_subscribers(names.JOINT_REFERENCE) > 0
                and self.gen.count_subscribers(names.TASK_REFERENCE) > 0
                and self.gen.count_subscribers(names.TRAJECTORY_PROGRESS) > 0
                and (not self.gen.get_parameter('use_sim_time').value
                     or self.gen.count_publishers(names.CLOCK) > 0))

    @property
    def t(self):
        """Current sim time, s."""
        return self.ns * 1e-9

    def set_clock(self, ns):
        self.ns = ns
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns // 10 ** 9, ns % 10 ** 9
        self.clock.publish(msg)
        assert spin_until(self.ex, lambda: self.gen.get_clock().now().nanoseconds == ns,
                          timeout=5.0, step=0.001)

    def step(self, count=1, expect=True):
        """Advance the clock ``count`` periods; wait for the set-point of each one."""
        for _ in range(count):
            self.set_clock(self.ns + PERIOD_NS)
            if expect:
                assert spin_until(self.ex, lambda: self._stamped(self.ns), timeout=5.0,
                                  step=0.001), f'no set-point stamped {self.t:.3f} s'
        self.flush()

    def flush(self):
        """Spin until no message has arrived for three short spins."""
        quiet, seen = 0, -1
        for _ in range(200):
            count = len(self.joint) + len(self.task) + len(self.progress)
            quiet = quiet + 1 if count == seen else 0
            if quiet >= 3:
                return
            seen = count
            self.ex.spin_once(timeout_sec=0.002)

    def _stamped(self, ns):
        last = [m.header.stamp for m in self.joint[-1:] + self.task[-1:]]
        return any(s.sec * 10 ** 9 + s.nanosec == ns for s in last)

    def send_state(self, q, dq=None, names_=None, expect=None):
        """Publish a joint state; wait until the node holds ``expect`` (default ``q``)."""
        q = np.asarray(q, dtype=float)
        dq = np.zeros_like(q) if dq is None else np.asarray(dq, dtype=float)
        self.states.publish(JointState(name=JOINTS if names_ is None else names_,
                                       position=q.tolist(), velocity=dq.tolist()))
        expect = q if expect is None else expect
        assert spin_until(self.ex, lambda: self.gen.measured is not None
                          and np.array_equal(self.gen.measured[0], expect))

    def call(self, srv, request):
        future = self.clients[srv].call_async(request)
        assert spin_until(self.ex, future.done)
        return future.result()

    def joint_goal(self, msg, profile=''):
        return self.call(JointGoal, JointGoal.Request(trajectory=msg, profile=profile))

    def pose_goal(self, p, quat, duration, profile='', wrench=None, axes=None):
        req = PoseGoal.Request(duration=float(duration), profile=profile)
        req.pose.position.x, req.pose.position.y, req.pose.position.z = (float(x) for x in p)
        (req.pose.orientation.x, req.pose.orientation.y, req.pose.orientation.z,
         req.pose.orientation.w) = (float(x) for x in quat)
        if wrench is not None:
            f, m = req.wrench.force, req.wrench.torque
            f.x, f.y, f.z, m.x, m.y, m.z = (float(x) for x in wrench)
        if axes is not None:
            req.motion_axes = [bool(a) for a in axes]
        return self.call(PoseGoal, req)

    def joint_since(self, t):
        """Received joint set-points stamped at or after ``t``: list of (t, q, dq, ddq)."""
        out = []
        for m in self.joint:
            ts = _sec(m.header.stamp)
            if ts >= t - 1e-12:
                p = m.points[0]
                out.append((ts, np.array(p.positions), np.array(p.velocities),
                            np.array(p.accelerations)))
        return out

    def task_since(self, t):
        return [m for m in self.task if _sec(m.header.stamp) >= t - 1e-12]


def _assert_follows(samples, traj, atol=1e-9):
    """Each streamed (t, q, dq, ddq) equals the library trajectory ``traj`` sampled at t.

    The acceleration may step at segment boundaries (cubic pieces, the end of a
    trajectory), so it is not compared at a stamp within 1 us of one.
    """
    assert samples
    edges = np.array([seg.t0 for seg in traj.segments] + [traj.t_end])
    for t, q, dq, ddq in samples:
        ref = traj.reference(t)
        np.testing.assert_allclose(q, ref.q, atol=atol, err_msg=f't = {t}')
        np.testing.assert_allclose(dq, ref.dq, atol=atol, err_msg=f't = {t}')
        if np.min(np.abs(edges - t)) > 1e-6:
            np.testing.assert_allclose(ddq, ref.ddq, atol=atol * 100, err_msg=f't = {t}')


# ---------------------------------------------------------------- pure goal conversion

def test_joint_goal_specs_reorder_columns_and_refuse_bad_goals():
    q = np.arange(7.0)
    order = [3, 0, 6, 1, 5, 2, 4]
    spec = joint_goal_specs(JOINTS, [JOINTS[i] for i in order], [(1.0, q[order], [], [])],
                            'spline')
    assert spec == [{'profile': 'via_points', 'method': 'spline',
                     'points': [{'time': 1.0, 'positions': q.tolist()}]}]
    legs = joint_goal_specs(JOINTS, [], [(0.0, q, [], []), (0.0, q + 1, [], [])],
                            'trapezoidal', 0.3, 0.4)
    assert [('duration' in leg, leg['velocity_scale'], leg['acceleration_scale'])
            for leg in legs] == [(False, 0.3, 0.4)] * 2
    legs = joint_goal_specs(JOINTS, [], [(1.0, q, [], []), (2.5, q + 1, [], [])],
                            'trapezoidal')
    assert [leg['duration'] for leg in legs] == [1.0, 1.5]
    bad = [
        (JOINTS[:6], [(1.0, q[:6], [], [])], 'cubic', 'lacks panda_joint7'),
        (JOINTS[:6] + ['elbow'], [(1.0, q, [], [])], 'cubic', 'unknown joint.*elbow'),
        (JOINTS[:6] + [JOINTS[0]], [(1.0, q, [], [])], 'cubic', 'repeats panda_joint1'),
        (JOINTS, [(1.0, q[:5], [], [])], 'cubic', 'has 5 positions, expected 7'),
        (JOINTS, [(1.0, np.where(q == 2, np.nan, q), [], [])], 'cubic',
         'panda_joint3 position is nan'),
        (JOINTS, [(1.0, q, [0.0] * 7, [np.inf] * 7)], 'cubic', 'acceleration is inf'),
        (JOINTS, [(1.0, q, [0.0] * 7, []), (2.0, q, [], [])], 'cubic',
         'velocities for every point'),
        (JOINTS, [], 'cubic', 'at least one point'),
        (JOINTS, [(1.0, q, [], [])], 'linear', 'profile must be one of'),
        (JOINTS, [(1.0, q, [], []), (1.0, q, [], [])], 'trapezoidal', 'increase strictly'),
        (JOINTS, [(1.0, q, [0.1] * 7, [])], 'trapezoidal', 'rest to rest'),
    ]
    for joints, points, profile, match in bad:
        with pytest.raises(TrajectoryError, match=match):
            joint_goal_specs(JOINTS, joints, points, profile)


def test_pose_goal_spec_defaults_and_refusals():
    spec = pose_goal_spec([0.4, 0.0, 0.4], [0.0, 0.0, 0.0, 0.0], 2.0, 'quintic',
                          [0, 0, -5, 0, 0, 0], [False] * 6, wrench_ramp=3.0)
    assert 'quaternion' not in spec and spec['motion_axes'] == [True] * 6
    assert spec['wrench_ramp'] == 2.0 and spec['duration'] == 2.0
    spec = pose_goal_spec([0.4, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0], 0.0, 'trapezoidal',
                          task_limits={'v_max': 0.2, 'a_max': 1.0, 'w_max': 1.0,
                                       'alpha_max': 1.0})
    assert 'duration' not in spec and spec['v_max'] == 0.2
    for args, match in ((([0.4, 0, math.nan], [0, 0, 0, 1], 1.0, 'quintic'), 'finite'),
                        (([0.4, 0, 0.4], [0, 0, 0.5, 0.5], 1.0, 'quintic'), 'unit quaternion'),
                        (([0.4, 0, 0.4], [0, 0, 0, 1], 0.0, 'quintic'), 'positive'),
                        (([0.4, 0, 0.4], [0, 0, 0, 1], -1.0, 'trapezoidal'), '>= 0'),
                        (([0.4, 0, 0.4], [0, 0, 0, 1], 1.0, 'linear'), 'profile')):
        with pytest.raises(TrajectoryError, match=match):
            pose_goal_spec(*args)


# ---------------------------------------------------------------- streaming and time

def test_the_hold_is_streamed_for_yield_after_then_the_generator_yields_until_a_goal(executor):
    """Start-up: the hold of the measured state goes out for yield_after s of node time, then
    nothing (a set-point published by others is not overridden); a goal resumes the stream at
    once and its last set-point is held for yield_after s again. Each start and stop is on
    /trajectory_generator/stream (latched) with the stamps of the first and last set-points."""
    rig = Rig(executor, yield_after=0.045)
    streams = []
    rig.node.create_subscription(
        ReferenceStream, names.TRAJECTORY_STREAM, streams.append,
        QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    rig.send_state(HOME)
    rig.step(1)
    t_hold = rig.t                       # the hold starts at the first tick with a state
    rig.step(4)                          # + 10 ... 40 ms: within 1 ms + 45 ms of the hold
    rig.step(3, expect=False)            # + 50 ... 70 ms: idle
    stamps = [_sec(m.header.stamp) for m in rig.joint]
    np.testing.assert_allclose(stamps, t_hold + 0.01 * np.arange(5), atol=1e-9)
    assert [_sec(m.header.stamp) for m in rig.task] == stamps
    assert spin_until(executor, lambda: len(streams) == 2)
    on, off = streams
    assert on.streaming and on.first == pytest.approx(t_hold, abs=1e-9) and on.last == 0.0
    assert not off.streaming and off.first == on.first
    assert off.last == pytest.approx(t_hold + 0.04, abs=1e-9)
    assert off.period == pytest.approx(1.0 / RATE) and not off.synchronized
    assert rig.gen.progress(rig.t) == 1.0
    # A goal: the next tick streams again, to its end plus yield_after.
    target = HOME + 0.01
    assert rig.joint_goal(_trajectory([(0.1, target)])).accepted
    t_goal = rig.t
    n = len(rig.joint)
    rig.step(14)                         # + 10 ... 140 ms: 100 ms of goal, 45 ms of hold
    rig.step(2, expect=False)
    after = [_sec(m.header.stamp) for m in rig.joint[n:]]
    np.testing.assert_allclose(after, t_goal + 0.01 * np.arange(1, 15), atol=1e-9)
    np.testing.assert_allclose(rig.joint[-1].points[0].positions, target, atol=1e-12)
    assert spin_until(executor, lambda: len(streams) == 4)
    assert streams[2].streaming and streams[2].first == pytest.approx(after[0], abs=1e-9)
    assert not streams[3].streaming and streams[3].last == pytest.approx(after[-1], abs=1e-9)


def test_yield_after_minus_one_streams_the_hold_until_the_next_goal(executor):
    rig = Rig(executor, state=HOME, yield_after=-1.0)
    rig.step(60)                         # 0.6 s: every tick has its set-point
    assert len(rig.joint) >= 60


def test_publishes_nothing_before_the_first_state_then_holds_it(executor):
    rig = Rig(executor)
    rig.step(5, expect=False)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.005)
    assert rig.joint == [] and rig.task == []
    # Bad states are rejected and counted, and still nothing is published.
    rig.states.publish(JointState(name=JOINTS, position=[0.0] * 6))
    rig.states.publish(JointState(name=JOINTS, position=[math.nan] * 7))
    rig.states.publish(JointState(name=JOINTS[:6] + ['x'], position=[0.0] * 7))
    assert spin_until(executor, lambda: rig.gen.rejected_inputs == 3)
    assert rig.gen.measured is None
    q0 = HOME + 0.05
    # Extra names (a gripper) are ignored; the order is by name.
    rig.send_state(np.append(q0[::-1], 0.04), names_=JOINTS[::-1] + ['panda_finger_joint1'],
                   expect=q0)
    rig.step(3)
    for t, q, dq, ddq in rig.joint_since(0.0):
        np.testing.assert_array_equal(q, q0)
        assert not np.any(dq) and not np.any(ddq)
    msg = rig.joint[-1]
    assert list(msg.joint_names) == JOINTS and len(msg.points) == 1
    # use_sim_time: stamps are the clock the test published, one per period.
    stamps = [m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in rig.joint]
    assert stamps[-3:] == [rig.ns - k * PERIOD_NS for k in (2, 1, 0)] and len(stamps) <= 4
    task = rig.task[-1]
    p, R = _pose(task)
    M = DYN.ee_pose(q0)
    np.testing.assert_allclose(p, M.translation, atol=1e-12)
    np.testing.assert_allclose(R, M.rotation, atol=1e-9)
    assert task.header.frame_id == names.WORLD_FRAME and list(task.motion_axes) == [True] * 6
    assert rig.progress and rig.progress[-1] == 1.0
    # A measured state that moves on does not move the hold.
    rig.send_state(HOME)
    rig.step(1)
    np.testing.assert_array_equal(rig.joint_since(rig.t)[0][1], q0)


def test_streams_one_set_point_per_period_of_sim_time(executor):
    rig = Rig(executor, state=HOME)
    t0 = rig.t
    for _ in range(200):                # 1 ms steps for 0.2 s of sim time
        rig.set_clock(rig.ns + PERIOD_NS // 10)
    rig.step(1)
    stamps = [_sec(m.header.stamp) for m in rig.joint if _sec(m.header.stamp) > t0]
    assert len(stamps) in (20, 21)
    np.testing.assert_allclose(np.diff(stamps), 1.0 / RATE, atol=1.1e-3)
    # A paused clock pauses the stream.
    count = len(rig.joint)
    for _ in range(30):
        executor.spin_once(timeout_sec=0.005)
    assert len(rig.joint) == count
    # A new rate takes effect at once.
    assert rig.gen.set_parameters([Parameter('rate', value=25.0)])[0].successful
    t1 = rig.t
    for _ in range(300):
        rig.set_clock(rig.ns + PERIOD_NS // 10)
    stamps = [_sec(m.header.stamp) for m in rig.joint if _sec(m.header.stamp) > t1]
    assert len(stamps) in (7, 8)
    np.testing.assert_allclose(np.diff(stamps), 1.0 / 25.0, atol=1.1e-3)


def test_streams_at_roughly_the_rate_in_wall_time(executor):
    rate = 200.0
    rig = Rig(executor, sim_time=False, rate=rate)
    rig.send_state(HOME)
    start = len(rig.joint)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.0:
        executor.spin_once(timeout_sec=0.002)
    elapsed = time.monotonic() - t0
    count = len(rig.joint) - start
    # Loose on a shared VM; a timer never fires faster than its period.
    assert 0.1 * rate * elapsed < count <= 1.05 * rate * elapsed + 2, count
    assert len(rig.task) > 0


def _ns(stamp):
    return stamp.sec * 10 ** 9 + stamp.nanosec


def _send_stamped(rig, ns, q, expect_setpoint):
    """Publish a state stamped ``ns``; wait for the node to take it (and its set-point)."""
    msg = JointState(name=JOINTS, position=[float(x) for x in q], velocity=[0.0] * len(q))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 10 ** 9, ns % 10 ** 9
    rig.states.publish(msg)
    assert spin_until(rig.ex, lambda: rig.gen.measured is not None
                      and np.array_equal(rig.gen.measured[0], q), timeout=5.0, step=0.001)
    if expect_setpoint:
        assert spin_until(rig.ex, lambda: rig._stamped(ns), timeout=5.0, step=0.001), \
            f'no set-point stamped {ns} ns'
    rig.flush()


def test_sync_to_states_publishes_one_set_point_per_state_at_its_stamp(executor):
    # No /clock at all (the node clock stays at 0): the states' stamps are the time.
    # (yield_after -1: the hold of t = 0 is still streamed at 100 s)
    rig = Rig(executor, drive_clock=False, sync_to_states=True, rate=2000.0, yield_after=-1.0)
    res = rig.joint_goal(_trajectory([(1.0, HOME)]))
    assert not res.accepted and 'no stamped /joint_states' in res.message, res.message
    # Stamped 0: the sim's first state (t = 0), before anything stepped: the hold starts.
    _send_stamped(rig, 0, HOME, True)
    assert [_ns(m.header.stamp) for m in rig.joint] == [0] and len(rig.task) == 1
    np.testing.assert_array_equal(rig.joint[0].points[0].positions, HOME)
    del rig.joint[:], rig.task[:]
    _send_stamped(rig, START_NS, HOME, True)
    t0 = START_NS * 1e-9
    target = HOME + [0.3, -0.2, 0.1, 0.2, 0.0, 0.1, 0.3]
    res = rig.joint_goal(_trajectory([(1.0, target)]))
    assert res.accepted, res.message
    # The goal starts at the latest state's stamp, from the hold of HOME.
    expected = Planner('joint').replace(joint_goal([1.0], [target], method='quintic'), t0,
                                        JointReference.hold(HOME))
    # Irregular sim-time gaps (ms), like a busy lockstep sim; all >= 1 / rate = 0.5 ms.
    gaps = [1.0, 0.5, 3.0, 7.0, 1.0, 116.0, 2.0, 0.7, 20.0, 1.0, 50.0, 13.0, 4.3, 250.0,
            300.0, 1.0, 400.0, 3.0]
    stamps = [START_NS]
    for k, gap in enumerate(gaps):
        stamps.append(stamps[-1] + int(round(gap * 1e6)))
        _send_stamped(rig, stamps[-1], HOME + 1e-4 * (k + 1), True)
    assert rig.gen.get_clock().now().nanoseconds == 0
    # Exactly one set-point per stamped state, stamped with it, on both topics.
    assert [_ns(m.header.stamp) for m in rig.joint] == stamps
    assert [_ns(m.header.stamp) for m in rig.task] == stamps
    samples = rig.joint_since(t0 + 1e-6)
    assert len(samples) == len(gaps)
    _assert_follows(samples, expected)
    np.testing.assert_allclose(samples[-1][1], target, atol=1e-12)     # past the end: holds
    for (t, q, dq, ddq), m in zip(samples, rig.task[1:]):
        np.testing.assert_allclose(_pose(m)[0], DYN.ee_pose(q).translation, atol=1e-12)
    # A duplicate stamp (the sim says its state again) publishes the last two set-points
    # again (a controller that subscribed late may wait for them); a stamp that goes back
    # (sim reset) drops the goal.
    count = len(rig.joint)
    _send_stamped(rig, stamps[-1], HOME - 1e-3, True)
    assert len(rig.joint) == count + 2 and rig.joint[-2:] == rig.joint[-4:-2]
    assert rig.task[-2:] == rig.task[-4:-2]
    _send_stamped(rig, START_NS, HOME - 2e-3, True)
    np.testing.assert_array_equal(rig.joint[-1].points[0].positions, HOME - 2e-3)
    assert rig.gen.progress(t0) == 1.0
    result = rig.gen.set_parameters([Parameter('sync_to_states', value=False)])[0]
    assert not result.successful and 'read-only' in result.reason


def test_sync_to_states_at_half_the_state_rate_publishes_every_other_state(executor):
    # 200 Hz states, rate 100 Hz; /clock runs 30 ms behind the states (and no timer runs).
    rig = Rig(executor, sync_to_states=True)
    period, lag = 5_000_000, 30_000_000
    stamps = [START_NS + lag + k * period for k in range(41)]
    _send_stamped(rig, stamps[0], HOME, True)
    t0 = stamps[0] * 1e-9
    target = HOME + [0.05, 0.03, 0.0, 0.03, 0.0, 0.0, 0.05]
    assert rig.joint_goal(_trajectory([(0.18, target)])).accepted
    expected = Planner('joint').replace(joint_goal([0.18], [target], method='quintic'), t0,
                                        JointReference.hold(HOME))
    newest = []                     # the newest set-point stamp once each state is taken
    for k, ns in enumerate(stamps[1:], start=1):
        rig.set_clock(ns - lag)
        _send_stamped(rig, ns, HOME + 1e-4 * k, k % 2 == 0)
        newest.append(_ns(rig.joint[-1].header.stamp))
    # One set-point per due state, stamped with it; from the second grid gap on, each is
    # published one set-point period ahead, at the due state before its own.
    ahead = stamps[-1] + 2 * period
    assert [_ns(m.header.stamp) for m in rig.joint] == stamps[::2] + [ahead]
    assert [_ns(m.header.stamp) for m in rig.task] == stamps[::2] + [ahead]
    assert newest[1:] == [ns + 2 * period - (k % 2) * period
                          for k, ns in enumerate(stamps[2:], start=2)]
    _assert_follows(rig.joint_since(t0 + 1e-6), expected)
    # A new rate takes effect from the next due state: 50 Hz, every fourth state (the
    # set-point published ahead at 100 Hz stays published).
    assert rig.gen.set_parameters([Parameter('rate', value=50.0)])[0].successful
    more = [stamps[-1] + k * period for k in range(1, 9)]
    for k, ns in enumerate(more, start=1):
        _send_stamped(rig, ns, HOME - 1e-4 * k, k % 4 == 0)
    assert [_ns(m.header.stamp) for m in rig.joint][-3:] == more[3::4] + [more[7] + 4 * period]
    assert len(rig.joint) == len(stamps[::2]) + 1 + 3


# ---------------------------------------------------------------- joint goals

def test_joint_goal_on_the_topic_follows_the_library_and_implies_the_task_reference(executor):
    rig = Rig(executor, state=HOME)
    rig.step(2)
    times = [1.0, 2.0, 3.0]
    Q = [HOME + [0.3, -0.2, 0.1, 0.2, 0.0, 0.1, 0.3],
         HOME + [0.5, 0.0, 0.2, 0.4, 0.1, 0.0, 0.0],
         HOME + [0.2, 0.1, 0.0, 0.1, 0.0, -0.1, -0.2]]
    order = [6, 2, 0, 4, 1, 3, 5]           # the goal names the joints in another order
    t0 = rig.t
    rig.goals.publish(_trajectory(list(zip(times, Q)), order=order))
    assert spin_until(executor, lambda: rig.gen.progress(rig.t) < 1.0)
    expected = Planner('joint').replace(joint_goal(times, Q, method='quintic'), t0,
                                        JointReference.hold(HOME))
    rig.step(int(round(3.2 * RATE)))
    samples = rig.joint_since(t0 + 1e-6)
    _assert_follows(samples, expected)
    assert samples[-1][0] >= t0 + 3.2 - 1e-9
    np.testing.assert_allclose(samples[-1][1], Q[-1], atol=1e-12)        # holds the end
    # Progress rises from 0 to 1.
    prog = rig.progress[rig.progress.index(min(rig.progress)):]
    assert prog[0] < 0.05 and prog[-1] == 1.0 and np.all(np.diff(prog) >= 0.0)
    # The task reference is the forward kinematics of the joint set-point...
    tasks = {round(_sec(m.header.stamp), 6): m for m in rig.task_since(t0)}
    fk = []
    for t, q, dq, ddq in samples[::7]:
        m = tasks[round(t, 6)]
        p, R = _pose(m)
        M = DYN.ee_pose(q)
        J = DYN.jacobian(q)
        np.testing.assert_allclose(p, M.translation, atol=1e-12)
        np.testing.assert_allclose(R, M.rotation, atol=1e-9)
        np.testing.assert_allclose(_vec6(m.twist.linear, m.twist.angular), J @ dq, atol=1e-12)
        np.testing.assert_allclose(_vec6(m.accel.linear, m.accel.angular),
                                   J @ ddq + DYN.jdot_dq(q, dq), atol=1e-10)
        fk.append(m)
    # ... and its twist and acceleration are the time derivatives of its pose and twist.
    seq = [tasks[round(s[0], 6)] for s in samples]
    h = 1.0 / RATE
    for k in range(1, len(seq) - 1, 5):
        (p0, R0), (p2, R2) = _pose(seq[k - 1]), _pose(seq[k + 1])
        v = _vec6(seq[k].twist.linear, seq[k].twist.angular)
        a = _vec6(seq[k].accel.linear, seq[k].accel.angular)
        np.testing.assert_allclose((p2 - p0) / (2 * h), v[:3], atol=2e-3)
        np.testing.assert_allclose(so3_log(R2 @ R0.T) / (2 * h), v[3:], atol=5e-3)
        v0 = _vec6(seq[k - 1].twist.linear, seq[k - 1].twist.angular)
        v2 = _vec6(seq[k + 1].twist.linear, seq[k + 1].twist.angular)
        np.testing.assert_allclose((v2 - v0) / (2 * h), a, atol=5e-2)
    assert max(np.linalg.norm(_vec6(m.twist.linear, m.twist.angular)) for m in fk) > 0.1


def test_joint_goal_service_cubic_and_trapezoidal_timing(executor):
    rig = Rig(executor, state=HOME, publish_task_reference_for_joint_goals=False)
    rig.step(1)
    target = HOME + [0.2, 0.1, 0.0, 0.1, 0.0, 0.0, 0.1]
    t0 = rig.t
    res = rig.joint_goal(_trajectory([(0.5, HOME + 0.05), (1.5, target)]), 'cubic')
    assert res.accepted, res.message
    assert res.duration == pytest.approx(1.5)
    expected = Planner('joint').replace(joint_goal([0.5, 1.5], [HOME + 0.05, target]), t0,
                                        JointReference.hold(HOME))
    rig.step(int(1.6 * RATE))
    _assert_follows(rig.joint_since(t0 + 1e-6), expected)
    assert rig.task_since(t0) == []         # publish_task_reference_for_joint_goals false
    # Trapezoid, one joint moves d = 1 rad: v = 0.5 * 2.175 rad/s, a = 0.5 * 15 rad/s^2,
    # d > v^2 / a so it cruises, and T = d / v + v / a (Modern Robotics 9.2.2.2).
    start = rig.joint_since(rig.t)[-1][1]
    goal = start.copy()
    goal[0] -= 1.0
    v, a = 0.5 * LIM.velocity[0], 0.5 * LIM.acceleration[0]
    t1 = rig.t
    res = rig.joint_goal(_trajectory([(0.0, goal)]), 'trapezoidal')
    assert res.accepted, res.message
    assert res.duration == pytest.approx(1.0 / v + v / a, rel=1e-12)
    rig.step(int(math.ceil(res.duration * RATE)) + 1)
    samples = rig.joint_since(t1)
    peak = max(abs(s[2][0]) for s in samples)
    assert peak == pytest.approx(v, rel=1e-9)
    assert max(abs(s[3][0]) for s in samples) == pytest.approx(a, rel=1e-9)
    assert all(np.all(s[2][1:] == 0.0) for s in samples)
    np.testing.assert_allclose(samples[-1][1], goal, atol=1e-12)
    # Stretched to 2 s: the cruise velocity solves 1/v + v/a = T for s (d = 1).
    t2 = rig.t
    res = rig.joint_goal(_trajectory([(2.0, start)]), 'trapezoidal')
    assert res.accepted and res.duration == pytest.approx(2.0)
    rig.step(int(2.0 * RATE) + 1)
    vs = (a * 2.0 - math.sqrt(a * a * 4.0 - 4.0 * a)) / 2.0
    samples = rig.joint_since(t2)
    assert max(abs(s[2][0]) for s in samples) == pytest.approx(vs, rel=1e-9)
    np.testing.assert_allclose(samples[-1][1], start, atol=1e-12)
    # Too short for the limits: refused with the minimum time.
    res = rig.joint_goal(_trajectory([(0.5, goal)]), 'trapezoidal')
    assert not res.accepted and 'too short' in res.message


def test_refused_goals_answer_why_and_the_old_trajectory_keeps_running(executor):
    rig = Rig(executor, state=HOME)
    rig.step(1)
    t0 = rig.t
    target = HOME + [0.3, 0.2, 0.0, 0.2, 0.0, 0.0, 0.0]
    assert rig.joint_goal(_trajectory([(2.0, target)])).accepted
    expected = Planner('joint').replace(joint_goal([2.0], [target], method='quintic'), t0,
                                        JointReference.hold(HOME))
    rig.step(50)
    above = HOME.copy()
    above[3] = 0.5                          # panda_joint4 upper limit is -0.0698 rad
    nan = HOME.copy()
    nan[2] = math.nan
    fast = HOME.copy()
    fast[0] += 2.0
    bad_joint = [
        (_trajectory([(1.0, target), (1.0, HOME)]), '', 'increase strictly'),
        (_trajectory([(2.0, target), (1.0, HOME)]), '', 'increase strictly'),
        (_trajectory([(0.0, target)]), '', 'must be > 0 s'),
        (_trajectory([(1.0, above)]), '', 'panda_joint4 reaches 0.5000 rad, above its upper'),
        (_trajectory([(1.0, HOME)], joints=JOINTS[:6] + ['elbow']), '', 'unknown joint'),
        (_trajectory([(1.0, nan)]), '', 'panda_joint3 position is nan'),
        (_trajectory([(0.3, fast)]), '', 'peak velocity of panda_joint1'),
        (_trajectory([(1.0, HOME)]), 'linear', 'profile must be one of'),
        (JointTrajectory(joint_names=JOINTS), '', 'at least one point'),
    ]
    for msg, profile, reason in bad_joint:
        res = rig.joint_goal(msg, profile)
        assert not res.accepted and reason in res.message, (reason, res.message)
        assert res.message.startswith('refused')
    bad_pose = [
        (([1.5, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0], 2.0, ''), 'beyond the reach'),
        (([0.4, 0.0, 0.4], [1.0, 1.0, 0.0, 0.0], 2.0, ''), 'unit quaternion'),
        (([0.4, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0], 0.0, ''), 'positive'),
        (([0.4, 0.0, math.inf], [1.0, 0.0, 0.0, 0.0], 2.0, ''), 'finite'),
        # A quintic's acceleration peaks (at 0.21 T) before its velocity (at T / 2).
        (([0.4, 0.3, 0.4], [1.0, 0.0, 0.0, 0.0], 0.1, ''), 'linear acceleration reaches'),
        (([0.4, 0.0, 0.4], [1.0, 0.0, 0.0, 0.0], 2.0, 'sigmoid'), 'profile'),
    ]
    for args, reason in bad_pose:
        res = rig.pose_goal(*args)
        assert not res.accepted and reason in res.message, (reason, res.message)
    for scenario, reason in (('no_such_scenario', 'cannot read'),
                             ('', 'give a scenario')):
        res = rig.call(LoadScenario, LoadScenario.Request(scenario=scenario))
        assert not res.accepted and reason in res.message and res.duration == 0.0
    refused = rig.gen.refused_goals
    assert refused == len(bad_joint) + len(bad_pose) + 2
    # On the topic: refused (and logged), nothing changes.
    rig.goals.publish(_trajectory([(1.0, above)]))
    assert spin_until(executor, lambda: rig.gen.refused_goals == refused + 1)
    assert rig.gen.active_kind == 'joint'
    rig.step(int(1.6 * RATE))
    samples = rig.joint_since(t0 + 1e-6)
    _assert_follows(samples, expected)
    np.testing.assert_allclose(samples[-1][1], target, atol=1e-12)


@pytest.mark.parametrize('profile,second', [
    ('quintic', [(1.0, HOME + [-0.2, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0])]),
    ('spline', [(0.8, HOME + [-0.1, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0]), (1.6, HOME)]),
    ('trapezoidal', [(0.0, HOME + [-0.2, 0.1, 0.0, 0.0, 0.0, 0.1, 0.0])]),
])
def test_a_new_goal_mid_motion_starts_without_a_jump(executor, profile, second):
    rig = Rig(executor, state=HOME)
    rig.step(1)
    t0 = rig.t
    first = [(2.0, HOME + [0.4, -0.3, 0.2, 0.3, 0.0, 0.2, 0.0])]
    assert rig.joint_goal(_trajectory(first), 'quintic').accepted
    rig.step(80)                                # 0.8 s: fast, and accelerating
    t_switch = rig.t
    old = Planner('joint').replace(joint_goal([2.0], [first[0][1]], method='quintic'), t0,
                                   JointReference.hold(HOME))
    current = old.reference(t_switch)
    assert np.max(np.abs(current.dq)) > 0.2
    assert rig.gen.set_parameters([Parameter('joint_profile', value=profile)])[0].successful
    rig.goals.publish(_trajectory(second))         # the topic uses joint_profile
    assert spin_until(executor, lambda: rig.gen.progress(rig.t) < 0.01)
    if profile == 'trapezoidal':
        goal = {'profile': 'trapezoidal', 'target': second[0][1].tolist()}
    else:
        goal = joint_goal([p[0] for p in second], [p[1] for p in second], method=profile)
    expected = Planner('joint').replace(goal, t_switch, current)
    rig.step(int(math.ceil(expected.duration * RATE)) + 2)
    samples = rig.joint_since(t0)
    _assert_follows([s for s in samples if s[0] > t_switch], expected)
    # No jump: position steps by about dq h, velocity by about ddq h, across the switch too.
    h = 1.0 / RATE
    for (ta, qa, dqa, ddqa), (tb, qb, dqb, ddqb) in zip(samples, samples[1:]):
        vmax = np.maximum(np.abs(dqa), np.abs(dqb))
        amax = np.maximum(np.abs(ddqa), np.abs(ddqb))
        assert np.all(np.abs(qb - qa) <= vmax * h + 0.5 * amax * h * h + 1e-5), ta
        assert np.all(np.abs(dqb - dqa) <= amax * h + 1e-2), ta
    np.testing.assert_allclose(samples[-1][1], second[-1][1], atol=1e-12)


def test_start_from_measured_starts_at_the_measured_state(executor):
    rig = Rig(executor, state=HOME, start_from='measured')
    rig.step(2)
    # The robot lags its set-point and moves: the goal starts where it is.
    qm, dqm = HOME + [0.05, -0.03, 0.0, 0.02, 0.0, 0.0, 0.01], np.full(7, 0.1)
    rig.send_state(qm, dqm)
    t0 = rig.t
    target = HOME + [0.2, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0]
    assert rig.joint_goal(_trajectory([(1.5, target)]), 'cubic').accepted
    expected = Planner('joint').replace(joint_goal([1.5], [target]), t0,
                                        RobotState(t0, qm, dqm))
    rig.step(20)
    samples = rig.joint_since(t0 + 1e-6)
    _assert_follows(samples, expected)
    h = 1.0 / RATE
    np.testing.assert_allclose(samples[0][1], qm + dqm * h, atol=2e-4)      # not HOME
    # Back to set-point hand-over: the next goal starts from the set-point.
    assert rig.gen.set_parameters([Parameter('start_from', value='setpoint')])[0].successful
    t1 = rig.t
    current = expected.reference(t1)
    assert rig.joint_goal(_trajectory([(1.0, HOME)]), 'cubic').accepted
    expected = Planner('joint').replace(joint_goal([1.0], [HOME]), t1, current)
    rig.step(10)
    _assert_follows(rig.joint_since(t1 + 1e-6), expected)


# ---------------------------------------------------------------- task goals and scenarios

def _rz(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quat(R):
    import pinocchio as pin
    q = pin.Quaternion(R)
    return [q.x, q.y, q.z, q.w]


def test_pose_goal_is_a_straight_line_with_slerp(executor):
    rig = Rig(executor, state=HOME)
    rig.step(2)
    M0 = DYN.ee_pose(HOME)
    p0, R0 = np.array(M0.translation), np.array(M0.rotation)
    p1, R1 = p0 + [0.08, -0.1, -0.05], _rz(0.3) @ R0
    T = 1.5
    t0 = rig.t
    res = rig.pose_goal(p1, _quat(R1), T)
    assert res.accepted, res.message
    rig.step(int(T * RATE) + 5)
    msgs = rig.task_since(t0 + 1e-6)
    assert len(msgs) == int(T * RATE) + 5
    assert rig.joint_since(t0 + 1e-6) == []        # no IK: no joint reference
    d = p1 - p0
    axis = so3_log(R0.T @ R1)
    assert np.linalg.norm(axis) == pytest.approx(0.3, rel=1e-9)
    for m in msgs:
        x = min(max((_sec(m.header.stamp) - t0) / T, 0.0), 1.0)
        s = x ** 3 * (10 - 15 * x + 6 * x * x)      # minimum jerk (Modern Robotics 9.2.2.1)
        ds = 30 * x * x * (1 - x) ** 2 / T
        p, R = _pose(m)
        off = p - p0
        np.testing.assert_allclose(off - (off @ d) / (d @ d) * d, 0.0, atol=1e-12)  # on line
        np.testing.assert_allclose(off, s * d, atol=1e-12)
        np.testing.assert_allclose(R, R0 @ so3_exp(s * axis), atol=1e-9)        # slerp
        np.testing.assert_allclose(_vec6(m.twist.linear, m.twist.angular),
                                   np.concatenate([ds * d, ds * (R0 @ axis)]), atol=1e-12)
        assert list(m.motion_axes) == [True] * 6
        assert m.wrench.force.z == 0.0
    np.testing.assert_allclose(_pose(msgs[-1])[0], p1, atol=1e-12)
    np.testing.assert_allclose(_pose(msgs[-1])[1], R1, atol=1e-9)
    # Trapezoidal in minimum time: d = 0.1 m, v = 0.1 m/s, a = 0.5 m/s^2, d > v^2 / a,
    # so T = d / v + v / a = 1.2 s; the orientation is kept (quaternion all zeros).
    t1 = rig.t
    p2 = p1 + [0.0, 0.1, 0.0]
    res = rig.pose_goal(p2, [0.0, 0.0, 0.0, 0.0], 0.0, 'trapezoidal',
                        wrench=[0.0, 0.0, -5.0, 0.0, 0.0, 0.0], axes=[1, 1, 0, 1, 1, 1])
    assert res.accepted and '1.200 s' in res.message, res.message
    rig.step(125)
    msgs = rig.task_since(t1 + 1e-6)
    arrived = [_sec(m.header.stamp) - t1 for m in msgs
               if np.linalg.norm(_pose(m)[0] - p2) < 1e-12]
    assert arrived[0] == pytest.approx(1.2, abs=1.01 / RATE)
    speeds = [np.linalg.norm(_vec6(m.twist.linear, m.twist.angular)) for m in msgs]
    assert max(speeds) == pytest.approx(0.1, rel=1e-9)
    for m in msgs:
        np.testing.assert_allclose(_pose(m)[1], R1, atol=1e-9)
        assert list(m.motion_axes) == [True, True, False, True, True, True]
    assert msgs[-1].wrench.force.z == -5.0     # the commanded wrench (no ramp: minimum time)
    # A joint goal after a task goal starts from the measured state (there is no joint
    # set-point to continue), here HOME at rest.
    t2 = rig.t
    target = HOME + [0.1, 0, 0, 0, 0, 0, 0]
    assert rig.joint_goal(_trajectory([(1.0, target)])).accepted
    rig.step(5)
    expected = Planner('joint').replace(joint_goal([1.0], [target], method='quintic'), t2,
                                        JointReference.hold(HOME))
    _assert_follows(rig.joint_since(t2 + 1e-6), expected)


def test_scenarios_load_by_name_from_the_service_and_the_parameter(executor):
    rig = Rig(executor, state=HOME)
    rig.step(1)
    t0 = rig.t
    res = rig.call(LoadScenario, LoadScenario.Request(scenario='joint_via_points'))
    assert res.accepted, res.message
    expected = Planner('joint').replace(load_scenario('joint_via_points'), t0,
                                        JointReference.hold(HOME))
    # 0.5 + 10 + 1 s in the file, plus the library's 0.1 s brake that brings the
    # cubic's end acceleration to zero before the final hold.
    assert res.duration == pytest.approx(expected.duration) and res.duration >= 11.5
    rig.step(150)
    _assert_follows(rig.joint_since(t0 + 1e-6), expected)
    # A task scenario, by the parameter, starts from the task set-point the joint
    # trajectory implies now (pose, twist J dq).
    t1 = rig.t
    joint_ref = expected.reference(t1)
    assert np.max(np.abs(joint_ref.dq)) > 0.05
    result = rig.gen.set_parameters([Parameter('scenario', value='cartesian_line')])[0]
    assert result.successful, result.reason
    assert rig.gen.active_kind == 'task'
    rig.step(3)
    M, J = DYN.ee_pose(joint_ref.q), DYN.jacobian(joint_ref.q)
    start = TaskReference(np.array(M.translation), np.array(M.rotation), J @ joint_ref.dq)
    task = Planner('task').replace(load_scenario('cartesian_line'), t1, start)
    msgs = rig.task_since(t1)
    assert len(msgs) == 4
    for m in msgs:
        ref = task.reference(_sec(m.header.stamp))
        p, R = _pose(m)
        np.testing.assert_allclose(p, ref.position, atol=1e-12)
        np.testing.assert_allclose(R, ref.rotation, atol=1e-9)
        np.testing.assert_allclose(_vec6(m.twist.linear, m.twist.angular), ref.twist,
                                   atol=1e-12)
    # Continuous hand-over: the task reference goes on from where the joint one was.
    p, _ = _pose(msgs[1])
    np.testing.assert_allclose(p, start.position + start.twist[:3] / RATE, atol=1e-6)
    # A bad scenario is refused with the reason; the parameter keeps its value.
    result = rig.gen.set_parameters([Parameter('scenario', value='nope')])[0]
    assert not result.successful and 'cannot read' in result.reason
    assert rig.gen.get_parameter('scenario').value == 'cartesian_line'
    assert rig.gen.active_kind == 'task'


def test_a_scenario_given_at_start_waits_for_the_first_state(executor):
    rig = Rig(executor, scenario='joint_step')
    rig.step(3, expect=False)
    assert rig.joint == []
    q0 = HOME + [0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    t_state = rig.t
    rig.send_state(q0)
    rig.step(160)
    samples = rig.joint_since(0.0)
    t0 = samples[0][0]                      # the first tick with a state starts it
    assert t_state - 1e-9 <= t0 <= t_state + 1.0 / RATE + 1e-9
    step = np.array([0.2, 0.0, 0.0, 0.2, 0.0, 0.0, 0.2])
    for t, q, dq, ddq in samples:           # hold 1 s, then the set-point steps by +0.2
        np.testing.assert_allclose(q, q0 if t < t0 + 1.0 - 1e-9 else q0 + step, atol=1e-12)
        assert not np.any(dq)


def test_invalid_parameters_are_refused_with_the_reason(executor):
    rig = Rig(executor, state=HOME)
    cases = [
        (Parameter('rate', value=0.0), 'rate'),
        (Parameter('rate', value=5000.0), 'rate'),
        (Parameter('rate', value=100), 'type'),
        (Parameter('start_from', value='origin'), 'start_from must be one of setpoint'),
        (Parameter('joint_profile', value='linear'), 'joint_profile must be one of'),
        (Parameter('pose_profile', value='spline'), 'pose_profile must be one of'),
        (Parameter('velocity_scale', value=0.0), 'velocity_scale'),
        (Parameter('task_v_max', value=-1.0), 'task_v_max'),
        (Parameter('robot', value='ur5'), 'read-only'),
    ]
    for param, reason in cases:
        result = rig.gen.set_parameters([param])[0]
        assert not result.successful, param.name
        assert reason.lower() in result.reason.lower(), (param.name, result.reason)
    assert rig.gen.get_parameter('rate').value == RATE
    assert rig.gen.get_parameter('start_from').value == 'setpoint'
    with pytest.raises(ValueError, match='start_from must be one of'):
        TrajectoryGenerator(context=executor.context, parameter_overrides=[
            Parameter('start_from', value='origin')])


def test_a_clock_that_jumps_back_drops_the_goal_and_holds_the_measured_state(executor):
    rig = Rig(executor, state=HOME)
    rig.step(1)
    assert rig.joint_goal(_trajectory([(2.0, HOME + 0.1)])).accepted
    rig.step(50)
    qm = HOME + 0.02
    rig.send_state(qm)
    rig.set_clock(rig.ns - 10 ** 9)         # sim reset
    rig.step(3)
    for m in rig.joint[-3:]:
        np.testing.assert_array_equal(m.points[0].positions, qm)
        assert not np.any(m.points[0].velocities)
    assert rig.gen.progress(rig.t) == 1.0


def test_another_robot_without_acceleration_limits(executor):
    robot = load_robot('double_pendulum')
    names_ = list(robot.joint_names)
    rig = Rig(executor, robot='double_pendulum')
    rig.send_state([0.3, 0.3], names_=names_)
    rig.step(1)
    msg = JointTrajectory(joint_names=names_, points=[_point([0.5, -0.2], 1.0)])
    t0 = rig.t
    assert rig.joint_goal(msg).accepted
    rig.step(110)
    samples = rig.joint_since(t0)
    np.testing.assert_allclose(samples[-1][1], [0.5, -0.2], atol=1e-12)
    # Trapezoids need acceleration limits, which this robot does not have.
    res = rig.joint_goal(msg, 'trapezoidal')
    assert not res.accepted and 'acceleration limits' in res.message


def test_with_the_real_sim_it_streams_in_sim_time_from_the_sim_state(executor):
    sim_node = pytest.importorskip('robot_sim_py.sim_node')
    sim = sim_node.SimNode(context=executor.context, parameter_overrides=[
        Parameter('robot', value='panda'), Parameter('lockstep', value=False)])
    executor.add_node(sim)
    rig = Rig(executor, drive_clock=False)         # the sim publishes /clock
    states, clocks = [], []
    rig.node.create_subscription(JointState, names.JOINT_STATES, states.append, 10)
    rig.node.create_subscription(Clock, names.CLOCK, lambda m: clocks.append(_sec(m.clock)), 10)
    assert spin_until(executor, lambda: len(rig.joint) >= 20, timeout=20.0)
    stamps = [_sec(m.header.stamp) for m in rig.joint]
    assert np.all(np.diff(stamps) > 0.0)
    # Sim time: on the sim's 1 ms step grid, and the seconds the sim has run (not 1.8e9).
    assert 0.0 < stamps[0] and stamps[-1] < 1e3
    np.testing.assert_allclose(np.round(np.array(stamps) * 1e3), np.array(stamps) * 1e3,
                               atol=1e-6)
    assert spin_until(executor, lambda: clocks and max(clocks) >= stamps[-1])
    # It holds the first state the sim published (the sim's own hold keeps it near).
    first = np.array(rig.joint[0].points[0].positions)
    for m in rig.joint:
        np.testing.assert_array_equal(m.points[0].positions, first)
    np.testing.assert_allclose(first, HOME, atol=1e-3)
    np.testing.assert_allclose(states[-1].position, first, atol=1e-3)


# ---------------------------------------------------------------- the executable

def test_the_executable_refuses_a_bad_parameter_at_start():
    path = os.path.join(VENV, 'lib', names.CONTROL_PACKAGE, names.TRAJECTORY)
    assert os.access(path, os.X_OK), f'{path} missing: run scripts/setup.sh'
    for arg, reason in (('start_from:=origin', 'start_from must be one of setpoint, measured'),
                        ('scenario:=no_such_scenario', 'cannot read scenario')):
        res = subprocess.run([path, '--ros-args', '-p', arg], env=localhost_only(),
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 1
        assert reason in res.stderr
        assert 'Traceback' not in res.stderr + res.stdout


def test_the_installed_executable_finds_shipped_scenarios_without_an_ament_index(executor):
    path = os.path.join(VENV, 'lib', names.CONTROL_PACKAGE, names.TRAJECTORY)
    env = localhost_only()
    env.pop('AMENT_PREFIX_PATH', None)
    proc = subprocess.Popen([path, '--ros-args', '-p', 'scenario:=joint_step'], env=env,
                            cwd='/', stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = rclpy.create_node('trajectory_exe_probe', context=executor.context)
    executor.add_node(probe)
    try:
        assert spin_until(executor, lambda: proc.poll() is not None
                          or names.TRAJECTORY in probe.get_node_names(), timeout=30.0)
        assert proc.poll() is None, proc.communicate()[0]
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=20)
        assert proc.returncode == 0 and 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
