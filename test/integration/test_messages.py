"""Each robot_interfaces_msgs type travels between two nodes in one executor."""

import pytest
import rclpy
from rclpy.qos import QoSProfile

from robot_interfaces_msgs import msg, srv

from conftest import spin_until


def _filled(cls):
    m = cls()
    if hasattr(m, 'controller'):
        m.controller = 'joint_pid_controller'
    if isinstance(m, msg.TaskReference):
        m.pose.position.x = 0.4
        m.wrench.force.z = -5.0
        m.motion_axes = [True, True, False, True, True, True]
    if isinstance(m, msg.ControllerState):
        m.error = [0.1, -0.2]
        m.cycles = 42
    if isinstance(m, msg.JointCommand):
        m.name, m.data, m.mode = ['a', 'b'], [1.0, 2.0], 'effort'
    if isinstance(m, msg.SimStatus):
        m.achieved_rate = 999.5
    return m


@pytest.mark.ros
@pytest.mark.parametrize('cls', [msg.ControllerState, msg.TaskReference, msg.JointCommand,
                                 msg.SimStatus])
def test_message_round_trip(cls, executor):
    ctx = executor.context
    talker = rclpy.create_node('msg_talker', context=ctx)
    listener = rclpy.create_node('msg_listener', context=ctx)
    executor.add_node(talker)
    executor.add_node(listener)
    got = []
    listener.create_subscription(cls, '/msg_test', got.append, QoSProfile(depth=10))
    pub = talker.create_publisher(cls, '/msg_test', QoSProfile(depth=10))
    sent = _filled(cls)
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    assert spin_until(executor, lambda: (pub.publish(sent), got)[1], timeout=10.0)
    assert got[0] == sent


@pytest.mark.ros
@pytest.mark.parametrize('cls', [srv.SwitchController, srv.ApplyWrench, srv.ResetSim,
                                 srv.PoseGoal, srv.LoadScenario])
def test_service_round_trip(cls, executor):
    ctx = executor.context
    server = rclpy.create_node('srv_server', context=ctx)
    client_node = rclpy.create_node('srv_client', context=ctx)
    executor.add_node(server)
    executor.add_node(client_node)
    seen = []

    def handle(request, response):
        seen.append(request)
        if hasattr(response, 'success'):
            response.success = True
        else:
            response.accepted = True
        response.message = 'ok'
        return response

    server.create_service(cls, '/srv_test', handle)
    client = client_node.create_client(cls, '/srv_test')
    assert spin_until(executor, client.service_is_ready)
    future = client.call_async(cls.Request())
    assert spin_until(executor, future.done)
    assert future.result().message == 'ok' and len(seen) == 1
