"""Recorder on real DDS: discovery, adapted QoS, MCAP decoded by mcap_ros2, run log."""

import warnings

import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from robot_control_py import names
from robot_control_py.recording import McapRecording, Recorder, RunLog, read_topics
from robot_interfaces_msgs.msg import ControllerState

from conftest import spin_until

with warnings.catch_warnings():     # mcap-ros2-support 0.6 warns about itself on import
    warnings.simplefilter('ignore', DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages


@pytest.mark.ros
def test_recorder_writes_what_was_published(executor, tmp_path):
    ctx = executor.context
    talker = rclpy.create_node('rec_talker', context=ctx)
    node = rclpy.create_node('rec_recorder', context=ctx)
    executor.add_node(talker)
    executor.add_node(node)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
    active = talker.create_publisher(String, names.ACTIVE_CONTROLLER, latched)
    # published before the recorder exists: only transient-local QoS can deliver it
    active.publish(String(data='computed_torque_controller'))
    js_pub = talker.create_publisher(JointState, names.JOINT_STATES, 10)
    cs_pub = talker.create_publisher(ControllerState, '/joint_pid_controller/controller_state',
                                     QoSProfile(depth=10,
                                                reliability=ReliabilityPolicy.BEST_EFFORT))
    path = str(tmp_path / 'rec.mcap')
    recording, log = McapRecording(path), RunLog()
    rec = Recorder(node, recording, log, exclude={'/rosout', '/parameter_events'},
                   discovery_period=0.05)
    wanted = {names.ACTIVE_CONTROLLER, names.JOINT_STATES,
              '/joint_pid_controller/controller_state'}
    assert spin_until(executor, lambda: wanted <= set(rec.topics), timeout=10.0)
    assert spin_until(executor, lambda: js_pub.get_subscription_count() > 0
                      and cs_pub.get_subscription_count() > 0)
    sent = []
    for k in range(20):
        msg = JointState(name=['a', 'b'], position=[0.1 * k, -0.1 * k], velocity=[0.0, 0.0],
                         effort=[1.0, 2.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, 1_000_000 * k
        sent.append(msg)
        js_pub.publish(msg)
        cs = ControllerState(controller='joint_pid_controller', active=True,
                             error=[0.01 * k], loop_rate=1000.0)
        cs.header.stamp = msg.header.stamp
        cs_pub.publish(cs)
        executor.spin_once(timeout_sec=0.005)
    assert spin_until(executor, lambda: rec.received.get(names.JOINT_STATES, 0) == 20,
                      timeout=10.0)
    assert spin_until(executor, lambda: rec.received.get(names.ACTIVE_CONTROLLER, 0) == 1)
    spin_until(executor, lambda: rec.received.get(
        '/joint_pid_controller/controller_state', 0) >= 15, timeout=5.0)
    rec.close()
    recording.close()

    summary = read_topics(path)
    assert summary[names.JOINT_STATES] == ('sensor_msgs/msg/JointState', 20)
    assert summary[names.ACTIVE_CONTROLLER] == ('std_msgs/msg/String', 1)
    decoded = [m.ros_msg for m in read_ros2_messages(path, topics=[names.JOINT_STATES])]
    assert [list(m.position) for m in decoded] == [list(m.position) for m in sent]
    assert decoded[5].header.stamp.nanosec == 5_000_000 and decoded[5].name == ['a', 'b']
    cs = [m.ros_msg for m in read_ros2_messages(
        path, topics=['/joint_pid_controller/controller_state'])]
    assert cs and cs[0].controller == 'joint_pid_controller' and cs[0].loop_rate == 1000.0

    data = log.data()
    assert data.t.size == 20 and data.t[5] == pytest.approx(1.005)
    assert data.q[19].tolist() == pytest.approx([1.9, -1.9])
    assert data.active_events[0][1] == 'computed_torque_controller'
    c = data.controllers['joint_pid_controller']
    assert c['active'].all() and c['loop_rate'][0] == 1000.0
