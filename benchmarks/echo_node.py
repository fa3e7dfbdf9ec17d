"""A bare rclpy echo: answers each JointState on /bench_ping with a JointCommand on /bench_pong.

The floor of the ROS sections: the same message types and QoS as the control loop, and no
work per message beyond taking it and publishing the answer (the stamp is echoed, like a
controller's). Run by ``ros_loops.pingpong_cross`` as a child process; stopped by SIGINT.
"""

import sys

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile

from robot_control_py.ros_env import apply_localhost_only, try_shutdown
from robot_interfaces_msgs.msg import JointCommand
from sensor_msgs.msg import JointState

PING, PONG = '/bench_ping', '/bench_pong'


class Echo:
    """Echo node: one subscription, one publisher (plus rclpy's parameter services)."""

    def __init__(self, context=None):
        self.node = rclpy.create_node('bench_echo', context=context)
        qos = QoSProfile(depth=10)
        self.pub = self.node.create_publisher(JointCommand, PONG, qos)
        self.node.create_subscription(JointState, PING, self._on_ping, qos)
        self.cmd = JointCommand()
        self.cmd.controller = 'bench_echo'
        self.cmd.mode = 'effort'

    def _on_ping(self, msg):
        self.cmd.header.stamp = msg.header.stamp
        self.cmd.data = msg.effort
        self.pub.publish(self.cmd)


def main():
    apply_localhost_only()
    rclpy.init(args=sys.argv)
    echo = Echo()
    ex = SingleThreadedExecutor()
    ex.add_node(echo.node)
    try:
        ex.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        echo.node.destroy_node()
        try_shutdown()


if __name__ == '__main__':
    main()
