"""ROS messages to numpy and back (robot_control_py.conversions), without DDS."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_control_py import conversions as cv
from robot_control_py import names
from robot_control_py.laws.base import RobotState, SensorWrench, TaskReference
from robot_control_py.spatial import rpy_matrix
from robot_interfaces_msgs.msg import JointCommand
from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg

JOINTS = ('a', 'b', 'c')


@pytest.fixture
def index():
    return cv.JointIndex(JOINTS, 'toy')


def joint_state(names_, q, dq, effort=(), t_ns=1_500_000_000):
    msg = JointState(name=list(names_), position=list(q), velocity=list(dq), effort=list(effort))
    cv.set_stamp(msg.header.stamp, t_ns)
    return msg


def test_stamps_round_trip_in_nanoseconds():
    msg = JointState()
    cv.set_stamp(msg.header.stamp, 12_345_678_901)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_678_901)
    assert cv.stamp_nanoseconds(msg.header.stamp) == 12_345_678_901
    assert cv.stamp_seconds(msg.header.stamp) == pytest.approx(12.345678901, abs=1e-12)
    assert cv.seconds_to_nanoseconds(0.001) == 1_000_000


def test_joint_state_goes_to_model_order_with_extra_joints(index):
    msg = joint_state(['c', 'finger', 'a', 'b'], [3, 9, 1, 2], [30, 90, 10, 20], [-3, 0, -1, -2])
    s = cv.joint_state(msg, index)
    np.testing.assert_array_equal(s.q, [1, 2, 3])
    np.testing.assert_array_equal(s.dq, [10, 20, 30])
    np.testing.assert_array_equal(s.tau, [-1, -2, -3])
    assert s.t == 1.5


@pytest.mark.parametrize('msg, why', [
    (joint_state([], [1, 2, 3], [0, 0, 0]), 'empty'),
    (joint_state(['a', 'b'], [1, 2], [0, 0]), 'missing'),
    (joint_state(['a', 'a', 'b', 'c'], [1, 1, 2, 3], [0] * 4), 'duplicate'),
    (joint_state(JOINTS, [1, 2, 3], [0, 0]), 'velocities'),
    (joint_state(JOINTS, [1, math.nan, 3], [0, 0, 0]), 'non-finite'),
])
def test_bad_joint_states_are_refused_with_the_reason(index, msg, why):
    with pytest.raises(ValueError, match=why):
        cv.joint_state(msg, index)


def test_the_lenient_reader_takes_unnamed_states_without_velocities(index):
    s = cv.joint_state(joint_state([], [1, 2, 3], []), index, strict=False)
    np.testing.assert_array_equal(s.q, [1, 2, 3])
    np.testing.assert_array_equal(s.dq, [0, 0, 0])


def test_joint_reference_reorders_and_fills_missing_rates(index):
    msg = JointTrajectory(joint_names=['b', 'c', 'a'],
                          points=[JointTrajectoryPoint(positions=[2.0, 3.0, 1.0])])
    ref = cv.joint_reference(msg, index)
    np.testing.assert_array_equal(ref.q, [1, 2, 3])
    np.testing.assert_array_equal(ref.dq, [0, 0, 0])
    back = cv.joint_trajectory(ref, JOINTS, msg.header.stamp)
    assert list(back.joint_names) == list(JOINTS)
    np.testing.assert_array_equal(back.points[0].positions, [1, 2, 3])
    for bad, why in ((JointTrajectory(points=[]), '0 points'),
                     (JointTrajectory(joint_names=['a', 'b', 'x'], points=msg.points),
                      'are not the joints'),
                     (JointTrajectory(points=[JointTrajectoryPoint(positions=[1.0, 2.0])]),
                      '2 positions')):
        with pytest.raises(ValueError, match=why):
            cv.joint_reference(bad, index)


def test_task_reference_round_trips_through_its_message():
    ref = TaskReference(np.array([0.4, -0.1, 0.3]), rpy_matrix([3.1, 0.2, -0.5]),
                        twist=np.arange(6.0), accel=-np.arange(6.0),
                        wrench=np.array([0, 0, -10.0, 0, 0, 0]),
                        motion_axes=np.array([1, 1, 0, 1, 1, 1], bool))
    msg, quat = cv.task_reference_msg(ref, JointState().header.stamp)
    assert msg.header.frame_id == names.WORLD_FRAME
    back = cv.task_reference(msg)
    np.testing.assert_allclose(back.position, ref.position)
    np.testing.assert_allclose(back.rotation, ref.rotation, atol=1e-12)
    for f in ('twist', 'accel', 'wrench', 'motion_axes'):
        np.testing.assert_array_equal(getattr(back, f), getattr(ref, f))
    # The quaternion sign follows the previous one (no flips along a stream).
    _, again = cv.task_reference_msg(ref, msg.header.stamp, -quat)
    np.testing.assert_allclose(again, -quat)


def test_task_references_that_are_not_unit_quaternions_or_world_are_refused():
    msg = TaskReferenceMsg()
    msg.pose.orientation.w = 0.5
    with pytest.raises(ValueError, match='norm'):
        cv.task_reference(msg)
    msg.pose.orientation.w = 1.0
    msg.header.frame_id = 'base'
    with pytest.raises(ValueError, match="frame_id 'base'"):
        cv.task_reference(msg)
    msg.header.frame_id = ''
    msg.twist.linear.x = math.inf
    with pytest.raises(ValueError, match='non-finite'):
        cv.task_reference(msg)


def test_measured_wrench_by_frame():
    msg = WrenchStamped()
    cv.fill_wrench_stamped(msg, [1, 2, 3, 4, 5, 6], 0.25)
    assert cv.stamp_seconds(msg.header.stamp) == 0.25
    msg.header.frame_id = names.FT_FRAME
    w = cv.measured_wrench(msg)
    assert isinstance(w, SensorWrench)
    np.testing.assert_array_equal(w.wrench, [1, 2, 3, 4, 5, 6])
    msg.header.frame_id = names.WORLD_FRAME
    np.testing.assert_array_equal(cv.measured_wrench(msg), [1, 2, 3, 4, 5, 6])
    msg.header.frame_id = 'tool0'
    with pytest.raises(ValueError, match='tool0'):
        cv.measured_wrench(msg)


def test_commands_by_name_or_in_model_order(index):
    np.testing.assert_array_equal(
        cv.command_data(JointCommand(name=['c', 'a', 'b'], data=[3.0, 1.0, 2.0]), index),
        [1, 2, 3])
    np.testing.assert_array_equal(cv.command_data(JointCommand(data=[1.0, 2.0, 3.0]), index),
                                  [1, 2, 3])
    for msg, why in ((JointCommand(name=['a', 'b', 'x'], data=[1.0, 2, 3]), 'unknown'),
                     (JointCommand(name=['a', 'b'], data=[1.0, 2]), 'missing'),
                     (JointCommand(name=['a', 'a', 'b'], data=[1.0, 2, 3]), 'unknown|dupl'),
                     (JointCommand(data=[1.0, 2.0]), '2 values for 3'),
                     (JointCommand(data=[1.0, math.nan, 2.0]), 'non-finite')):
        with pytest.raises(ValueError, match=why):
            cv.command_data(msg, index)


def test_fill_joint_state_writes_the_stamp_and_arrays():
    msg = JointState(name=list(JOINTS))
    s = RobotState(2.5, np.array([1.0, 2, 3]), np.array([4.0, 5, 6]), np.array([7.0, 8, 9]))
    cv.fill_joint_state(msg, s)
    assert cv.stamp_nanoseconds(msg.header.stamp) == 2_500_000_000
    np.testing.assert_array_equal(msg.effort, [7, 8, 9])
    back = cv.joint_state(msg, cv.JointIndex(JOINTS))
    np.testing.assert_array_equal(back.q, s.q)
