"""/diagnostics for a node: the checks of ``robot_control_py.health`` as diagnostic_msgs.

``DiagnosticsPublisher`` is the thin rclpy side of diagnostic_updater: every ``1 / rate`` s
of **wall time** (a steady-clock timer, so a monitor hears from a paused sim, or from a
lockstep sim whose clock stands still) it takes the node's snapshot, lets the pure check
function compare it with the previous one, and publishes one diagnostic_msgs/DiagnosticArray
on ``names.DIAGNOSTICS`` (reliable, volatile, depth 10). ``header.stamp`` is the node's time
(``stamp()``: the sim's own sim time; a controller's clock, sim time with use_sim_time).
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile

from robot_control_py import names


def status_msg(check):
    """diagnostic_msgs/DiagnosticStatus of a ``health.Check`` (level as a byte)."""
    return DiagnosticStatus(level=bytes([check.level]), name=check.name,
                            message=check.message, hardware_id=check.hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in check.values])


def diagnostic_array(checks, stamp):
    """diagnostic_msgs/DiagnosticArray of ``checks`` stamped ``stamp`` (builtin Time)."""
    msg = DiagnosticArray(status=[status_msg(c) for c in checks])
    msg.header.stamp = stamp
    return msg


class DiagnosticsPublisher:
    """Publish a node's checks on /diagnostics at ``rate`` Hz of wall time.

    Parameters
    ----------
    node : rclpy.node.Node
    rate : float
        Hz (wall clock); 0 = off.
    snapshot : callable
        ``snapshot() -> health.SimSnapshot`` (or any snapshot ``checks`` takes).
    checks : callable
        ``checks(now, before) -> list of health.Check``.
    stamp : callable, optional
        ``stamp() -> builtin_interfaces/Time``; default the node's clock.

    Attributes
    ----------
    last : list of health.Check
        What was published last.
    """

    def __init__(self, node, rate, snapshot, checks, stamp=None):
        self._node = node
        self._snapshot, self._checks = snapshot, checks
        self._stamp = stamp or (lambda: node.get_clock().now().to_msg())
        self._pub = node.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                          QoSProfile(depth=10))
        self._timer = None
        self._before = None
        self.last = []
        self.set_rate(rate)

    def set_rate(self, rate):
        """Publish every ``1 / rate`` s of wall time from now on (0 = stop)."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
        if rate > 0.0:
            self._timer = self._node.create_timer(
                1.0 / float(rate), self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self):
        """Take a snapshot, decide the levels, publish; returns the checks."""
        now = self._snapshot()
        self.last = self._checks(now, self._before)
        self._before = now
        self._pub.publish(diagnostic_array(self.last, self._stamp()))
        return self.last
