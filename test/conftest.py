"""Test-session set-up: localhost-only DDS, a fresh ROS_DOMAIN_ID, pure tests first."""

import os
import random
import sys

import pytest

from robot_control_py.ros_env import apply_localhost_only

#: The harness users get (docs/testing.md): the sim_rig and sim_rig_factory fixtures.
pytest_plugins = ['robot_control_py.testing']

# Never let DDS discovery leave the machine (a value the user set is kept).
apply_localhost_only()
# A domain of our own so parallel runs don't see each other (the user's is kept).
if 'ROS_DOMAIN_ID' not in os.environ:
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))

VENV = os.path.dirname(os.path.dirname(os.path.abspath(sys.executable)))
ORDER = {'unit': 0, 'model': 1, 'sim': 2, 'integration': 3, 'safety': 3, 'lint': 4}


def pytest_collection_modifyitems(config, items):
    """Run the pure numpy tests first, then MuJoCo, then ROS integration tests."""
    def rank(item):
        parts = item.nodeid.split('/')
        return ORDER.get(parts[1] if len(parts) > 2 else '', 1)
    items.sort(key=rank)


@pytest.fixture
def ros_context():
    """An initialised rclpy context of this test's own, shut down afterwards."""
    import rclpy
    from rclpy.context import Context
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture
def executor(ros_context):
    """A SingleThreadedExecutor on the test's context; its nodes are destroyed after."""
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ros_context)
    try:
        yield ex
    finally:
        for node in list(ex.get_nodes()):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()


def spin_until(executor, predicate, timeout=10.0, step=0.01):
    """Spin ``executor`` until ``predicate()`` is true; return whether it became true."""
    import time
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=step)
    return bool(predicate())


def stamp(msg):
    """Header stamp of ``msg`` in seconds."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
