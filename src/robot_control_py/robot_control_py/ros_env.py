"""Process environment for anything that touches ROS: localhost-only DDS by default."""

import os

from robot_control_py import names


def localhost_only(env=None):
    """Return ``env`` (default: a copy of os.environ) with localhost-only discovery.

    A value the user set for ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is kept.

    Parameters
    ----------
    env : dict, optional
        Environment to complete; modified in place when given.

    Returns
    -------
    dict
    """
    env = dict(os.environ) if env is None else env
    env.setdefault(names.DISCOVERY_ENV, names.DISCOVERY_DEFAULT)
    return env


def apply_localhost_only():
    """Set localhost-only discovery in this process (before rclpy.init)."""
    localhost_only(os.environ)


def try_shutdown(context=None):
    """``rclpy.try_shutdown``, quiet when SIGINT shut the context down at the same moment.

    rclpy's signal handler shuts the default context down from its own thread; when that
    lands between ``try_shutdown``'s check and its call, rclpy raises RCLError
    ('rcl_shutdown already called'; ros2/rclpy#1352, fixed upstream by #1353 but still seen
    in the Jazzy wheels' rclpy 7.1). That is a normal exit, not an error.
    """
    import rclpy
    try:
        rclpy.try_shutdown(context=context)
    except Exception:                               # noqa: B902 - RCLError is private
        if rclpy.ok(context=context):
            raise
