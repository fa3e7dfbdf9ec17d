"""Issue 13: property-based fuzzing (Hypothesis) of the message converters and of the sim's
command path.

Random sizes, joint names (unknown, repeated, missing, reordered), NaN, Inf and huge
values. The properties:

- every converter either raises ``ValueError`` (the node counts and logs it) or returns
  finite values of the model's size that are within the robot's limits (references: the
  URDF range and speeds, the acceleration bound, the reach and the EE speed limit; a unit
  quaternion gives a rotation matrix);
- a controller node fed such messages never raises, and counts exactly the rejected ones;
- the sim node fed such commands in lockstep (the hand mode '*' takes any sender, the most
  permissive setting) never raises; what reaches the actuators is finite and within the
  effort limits, the joints never leave their range by more than 0.02 rad nor exceed 1.05x
  their speed limit (the protective stop), and every malformed command is counted.

The examples are derandomised (the same in every CI run); ``FUZZ_EXAMPLES`` scales them.
"""

import math
import os

import numpy as np
import pytest
from hypothesis import given, HealthCheck, settings, strategies as st
from rclpy.serialization import serialize_message

from geometry_msgs.msg import WrenchStamped
from robot_control_py import names
from robot_control_py.conversions import (command_data, joint_reference, joint_state,
                                          JointIndex, measured_wrench, POSITION_TOLERANCE,
                                          ReferenceLimits, task_reference)
from robot_control_py.laws.base import SensorWrench
from robot_control_py.model import load_robot
from robot_interfaces_msgs.msg import JointCommand, TaskReference as TaskReferenceMsg
from robot_interfaces_msgs.srv import ResetSim
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

ROBOT = load_robot('panda')
N = len(ROBOT.joint_names)
INDEX = JointIndex(ROBOT.joint_names, 'panda')
LIMITS = ReferenceLimits.from_robot(ROBOT)
SCALE = float(os.environ.get('FUZZ_EXAMPLES', '1'))


def fuzz(examples):
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None,
                    derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow,
                                           HealthCheck.function_scoped_fixture])


# -- strategies ---------------------------------------------------------------------------

#: Anything a float64 field can hold, plus values near the limits.
any_float = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                      st.floats(-5.0, 5.0), st.sampled_from([0.0, 1e12, -1e12, 1e308]))
joint_name = st.one_of(st.sampled_from(ROBOT.joint_names), st.sampled_from(['', 'bogus']),
                       st.text(max_size=8))


@st.composite
def name_lists(draw):
    """Joint name lists: empty, the model's in some order, or anything."""
    kind = draw(st.sampled_from(['empty', 'permuted', 'any']))
    if kind == 'empty':
        return []
    if kind == 'permuted':
        return list(draw(st.permutations(ROBOT.joint_names)))
    return draw(st.lists(joint_name, max_size=N + 2))


def arrays(draw, size_hint):
    size = draw(st.one_of(st.just(size_hint), st.integers(0, N + 2)))
    return draw(st.lists(any_float, min_size=size, max_size=size))


@st.composite
def trajectories(draw):
    msg = JointTrajectory()
    msg.joint_names = draw(name_lists())
    for _ in range(draw(st.sampled_from([1, 1, 1, 0, 2]))):
        msg.points.append(JointTrajectoryPoint(
            positions=arrays(draw, N), velocities=arrays(draw, draw(st.sampled_from([0, N]))),
            accelerations=arrays(draw, draw(st.sampled_from([0, N])))))
    return msg


@st.composite
def task_references(draw):
    msg = TaskReferenceMsg()
    msg.header.frame_id = draw(st.sampled_from(['world', '', 'base', 'panda_link0']))
    p, o = msg.pose.position, msg.pose.orientation
    p.x, p.y, p.z = (draw(st.one_of(any_float, st.floats(-1.0, 1.0))) for _ in range(3))
    if draw(st.booleans()):                     # a unit quaternion, or anything
        q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
        q = q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-3 else np.array([0, 0, 0, 1.0])
        o.x, o.y, o.z, o.w = (float(v) for v in q)
    else:
        o.x, o.y, o.z, o.w = (draw(any_float) for _ in range(4))
    for vec in (msg.twist.linear, msg.twist.angular, msg.accel.linear, msg.accel.angular,
                msg.wrench.force, msg.wrench.torque):
        vec.x, vec.y, vec.z = (draw(st.one_of(any_float, st.floats(-2.0, 2.0)))
                               for _ in range(3))
    msg.motion_axes = draw(st.lists(st.booleans(), min_size=6, max_size=6))
    return msg


@st.composite
def joint_states(draw):
    msg = JointState()
    msg.name = draw(name_lists())
    msg.position = arrays(draw, N)
    msg.velocity = arrays(draw, N)
    msg.effort = arrays(draw, draw(st.sampled_from([0, N])))
    return msg


@st.composite
def wrenches(draw):
    msg = WrenchStamped()
    msg.header.frame_id = draw(st.sampled_from([names.FT_FRAME, names.WORLD_FRAME, '',
                                                'panda_hand']))
    w = msg.wrench
    (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y,
     w.torque.z) = (draw(st.one_of(any_float, st.floats(-50.0, 50.0))) for _ in range(6))
    return msg


def command_values(draw, size, scale):
    """Mostly plausible torques (up to ``scale`` x the effort limit), sometimes anything."""
    plausible = [draw(st.floats(-scale, scale)) * float(ROBOT.effort_limit[j % N])
                 for j in range(size)]
    if draw(st.integers(0, 4)) == 0:
        return [draw(any_float) for _ in range(size)]
    return plausible


@st.composite
def commands(draw, stamp_ns=None):
    msg = JointCommand()
    msg.controller = draw(st.sampled_from(['joint_pid_controller', 'rogue', '', '*']))
    msg.mode = draw(st.sampled_from([names.EFFORT] * 6 + [names.VELOCITY, 'torque', '']))
    msg.name = draw(st.one_of(st.just([]), name_lists()))
    size = len(msg.name) if msg.name and draw(st.booleans()) else draw(
        st.sampled_from([N, N, N, 0, N - 1, N + 1]))
    msg.data = command_values(draw, size, draw(st.sampled_from([0.2, 1.0, 2.5])))
    msg.token = draw(st.integers(0, 2 ** 64 - 1))
    return msg


# -- the converters -----------------------------------------------------------------------

def _finite(*arrays_):
    return all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays_)


@fuzz(400)
@given(trajectories())
def test_joint_references_are_refused_or_within_the_robot(msg):
    try:
        ref = joint_reference(msg, INDEX, LIMITS)
    except ValueError as exc:
        assert str(exc)
        return
    assert ref.q.shape == ref.dq.shape == ref.ddq.shape == (N,)
    assert _finite(ref.q, ref.dq, ref.ddq)
    assert np.all(ref.q >= ROBOT.lower - POSITION_TOLERANCE)
    assert np.all(ref.q <= ROBOT.upper + POSITION_TOLERANCE)
    assert np.all(np.abs(ref.dq) <= ROBOT.velocity_limit)
    assert np.all(np.abs(ref.ddq) <= LIMITS.acceleration)


@fuzz(400)
@given(task_references())
def test_task_references_are_refused_or_within_reach_with_a_rotation(msg):
    try:
        ref = task_reference(msg, LIMITS)
    except ValueError as exc:
        assert str(exc)
        return
    assert _finite(ref.position, ref.rotation, ref.twist, ref.accel, ref.wrench)
    R = np.asarray(ref.rotation)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-6)
    assert np.linalg.norm(ref.position - LIMITS.base) <= LIMITS.reach
    assert np.linalg.norm(ref.twist[:3]) <= LIMITS.max_speed
    assert ref.motion_axes.shape == (6,)


@fuzz(300)
@given(joint_states())
def test_joint_states_are_refused_or_finite_in_model_order(msg):
    try:
        state = joint_state(msg, INDEX)
    except ValueError:
        return
    assert state.q.shape == state.dq.shape == (N,) and _finite(state.q, state.dq)
    assert sorted(msg.name) == sorted(ROBOT.joint_names)    # names are required and complete


@fuzz(300)
@given(wrenches())
def test_wrenches_are_refused_or_finite(msg):
    try:
        w = measured_wrench(msg)
    except ValueError:
        assert msg.header.frame_id not in (names.FT_FRAME, names.WORLD_FRAME, '') or \
            not _finite([msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z,
                         msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z])
        return
    vec = w.wrench if isinstance(w, SensorWrench) else w
    assert np.shape(vec) == (6,) and _finite(vec)


@fuzz(400)
@given(commands())
def test_commands_are_refused_or_finite_in_model_order(msg):
    try:
        data = command_data(msg, INDEX)
    except ValueError:
        return
    assert data.shape == (N,) and _finite(data)


# -- a controller node --------------------------------------------------------------------

@pytest.mark.ros
def test_a_controller_never_raises_and_counts_each_bad_input(executor):
    """A joint controller (inactive: no sim) gets random references (as bytes), states,
    wrenches and random bytes: its callbacks never raise, and ``rejected_inputs`` goes up
    by exactly the messages the converters refuse."""
    from robot_control_py.nodes.joint_pid_controller import JointPidController
    node = JointPidController(context=executor.context)
    executor.add_node(node)

    @fuzz(150)
    @given(st.lists(st.one_of(trajectories(), task_references(), joint_states(), wrenches(),
                              st.binary(max_size=40)), min_size=1, max_size=6))
    def feed(messages):
        for msg in messages:
            before = node.rejected_inputs
            if isinstance(msg, JointTrajectory):
                node._on_joint_reference(serialize_message(msg))     # taken as bytes
                bad = _refused(joint_reference, msg, INDEX, node.limits)
            elif isinstance(msg, TaskReferenceMsg):
                node._on_task_reference(msg)
                bad = _refused(task_reference, msg, node.limits)
            elif isinstance(msg, JointState):
                node.inputs._on_state(serialize_message(msg))     # taken as bytes
                bad = False                     # inactive: states are only observed
            elif isinstance(msg, bytes):        # anything on the wire: too short is refused
                node.inputs._on_state(msg)
                bad = len(msg) < 12
                node._on_joint_reference(msg)   # as a set-point: refused unless it is one
                bad += _refused(_bytes_reference, msg, node.limits)
            else:
                node._on_wrench(msg)
                bad = _refused(measured_wrench, msg)
            assert node.rejected_inputs == before + bad
    feed()


def _bytes_reference(data, limits):
    from rclpy.serialization import deserialize_message
    try:
        msg = deserialize_message(data, JointTrajectory)
    except Exception:                                      # noqa: B902 - rclpy raises several
        raise ValueError('not a JointTrajectory') from None
    return joint_reference(msg, INDEX, limits)


def _refused(convert, *args):
    try:
        convert(*args)
    except ValueError:
        return True
    return False


# -- the sim's command path ---------------------------------------------------------------

@pytest.fixture
def hand_sim(executor):
    from rclpy.parameter import Parameter
    from robot_sim_py.sim_node import SimNode
    sim = SimNode(context=executor.context, parameter_overrides=[
        Parameter('lockstep', value=True), Parameter('active_controller', value='*')])
    executor.add_node(sim)
    return sim


def _check_actuators(sim):
    core = sim.core
    ctrl = np.array(core.data.ctrl)
    state = core.state()
    tau = np.array(state.tau)
    assert _finite(ctrl, tau, state.q, state.dq)
    assert np.all(np.abs(ctrl) <= ROBOT.effort_limit + 1e-9), ctrl
    assert np.all(np.abs(tau) <= ROBOT.effort_limit + 1e-9), tau
    q, dq = state.q, state.dq
    assert np.all(q >= ROBOT.lower - 0.02) and np.all(q <= ROBOT.upper + 0.02), q
    assert np.all(np.abs(dq) <= 1.05 * ROBOT.velocity_limit), dq


def _malformed(msg, sim):
    if msg.mode != names.EFFORT:
        return True
    try:
        data = command_data(msg, INDEX)
    except ValueError:
        return True
    return bool(np.any(np.abs(data) > 2.0 * ROBOT.effort_limit))


@pytest.mark.ros
def test_the_sim_command_path_keeps_every_limit(hand_sim):
    """Random command sequences, then a random torque held for up to 0.6 s (enough to reach
    any joint limit at full torque), each from a fresh /sim/reset."""
    sim = hand_sim
    seen = {'stops': 0, 'periods': 0}

    @fuzz(40)
    @given(st.lists(st.one_of(commands(), st.binary(max_size=200)), max_size=12), st.data())
    def drive(noise, data):
        sim._on_reset(ResetSim.Request(), ResetSim.Response())
        assert sim.core.stop is None
        for msg in noise:
            before = sim.rejected_commands
            if isinstance(msg, bytes):          # not a JointCommand: rejected, counted
                sim._on_command(msg)
                assert sim.rejected_commands == before + 1
                continue
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(sim._stamp_ns, 10 ** 9)
            sim._on_command(serialize_message(msg))     # the sim reads the bytes
            assert sim.rejected_commands == before + _malformed(msg, sim)
            _check_actuators(sim)
        scale = data.draw(st.sampled_from([0.5, 1.0, 1.9]))
        signs = data.draw(st.lists(st.sampled_from([-1.0, 0.0, 1.0]), min_size=N, max_size=N))
        held = JointCommand(controller='held', mode=names.EFFORT,
                            data=[s * scale * float(limit)
                                  for s, limit in zip(signs, ROBOT.effort_limit)])
        for _ in range(data.draw(st.integers(1, 600))):
            held.header.stamp.sec, held.header.stamp.nanosec = divmod(sim._stamp_ns, 10 ** 9)
            sim._on_command(serialize_message(held))
            _check_actuators(sim)
            if sim.core.stop is not None:
                seen['stops'] += 1
                break
        seen['periods'] = sim._periods
    drive()
    # the examples reached the stop and applied commands (the test can fail)
    assert seen['stops'] >= 5 and seen['periods'] >= 50, seen
    assert not math.isnan(sim.core.t)
