"""LoopNode: the loop nodes' publishers and subscriptions carry no default event handlers."""

import pytest
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from std_msgs.msg import String

from robot_control_py.base_node import LoopNode
from robot_control_py.nodes.controller_base import ControllerNode
from robot_control_py.nodes.trajectory_generator import TrajectoryGenerator
from robot_sim_py.sim_node import SimNode

pytestmark = pytest.mark.ros


def _waitables(node):
    return len(list(node.waitables))


def test_no_default_qos_event_handlers_unless_asked(ros_context):
    plain = Node('plain', context=ros_context)
    loop = LoopNode('loop', context=ros_context)
    try:
        before = _waitables(plain)                 # /parameter_events' publisher has them
        for node in (plain, loop):
            node.create_publisher(String, 'chatter', 10)
            node.create_subscription(String, 'chatter', lambda m: None, 10)
        # rclpy's defaults: incompatible QoS and incompatible type, for each entity
        assert _waitables(plain) - before == 4 and _waitables(loop) == 0
        got = []
        events = SubscriptionEventCallbacks(incompatible_qos=got.append)
        loop.create_subscription(String, 'other', lambda m: None, 10, event_callbacks=events)
        assert _waitables(loop) == 2           # the one asked for, and the default one
    finally:
        plain.destroy_node()
        loop.destroy_node()


def test_the_loop_nodes_are_loop_nodes(executor):
    assert issubclass(ControllerNode, LoopNode) and issubclass(TrajectoryGenerator, LoopNode)
    sim = SimNode(context=executor.context)
    try:
        assert isinstance(sim, LoopNode)
        assert sum(1 for _ in sim.publishers) > 3 and _waitables(sim) == 0
    finally:
        sim.destroy_node()
