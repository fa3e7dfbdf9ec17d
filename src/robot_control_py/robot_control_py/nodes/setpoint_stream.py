"""When the trajectory generator streams set-points, and what it says about it.

The generator streams during a goal and for ``yield_after`` s of node time after it ends (also
after start-up, once it holds the measured state, and after a sim reset's hold); then it
yields: it publishes no set-point until the next goal, so a set-point published by anyone
else on ``/joint_reference`` or ``/task_reference`` is not overridden (the controllers keep
the last reference they took). A running FollowJointTrajectory goal keeps the stream on
(its tolerances are checked at each set-point). Each start and stop of the stream is
published, latched, on ``names.TRAJECTORY_STREAM`` (robot_interfaces_msgs/ReferenceStream):
the stamps of the stream's first and last set-points, so that a controller that waits for the
set-point of each state in lockstep (``reference_sync_period``) waits only while one comes.

In ``sync_to_states`` mode (``SyncSchedule``) each set-point goes out one set-point period
ahead of its state (paced by /clock: up to 0.1 s ahead, ``sync_pacing``), so that no state
waits for the generator's answer; the controllers apply a set-point stamped ahead at the
state of its stamp. The sim may publish the same state again
(lockstep: nobody answered it, or a controller was just activated and subscribes only then);
the generator then publishes its last two set-points again (``repeat``), since a controller
that subscribed late may be waiting for them.
"""

import collections
import math

import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile

from robot_control_py import names
from robot_control_py.conversions import set_stamp
from robot_interfaces_msgs.msg import ReferenceStream

#: Set-points kept for ``again`` (0.5 s at 500 Hz; more than the clock pacing's lead).
SENT_KEPT = 256


class SetPointStream:
    """The generator's stream state and its ``ReferenceStream`` messages.

    Parameters
    ----------
    node : rclpy.node.Node
        The generator (creates the latched publisher).
    period : float
        s between set-points (1 / rate).
    synchronized : bool
        ``sync_to_states``.
    yield_after : float
        s of node time the hold is streamed after a goal ends; < 0: never yield.

    Attributes
    ----------
    streaming : bool
        Set-points are being published.
    """

    def __init__(self, node, period, synchronized, yield_after):
        self.node = node
        self.period = float(period)
        self.synchronized = bool(synchronized)
        self.yield_after = float(yield_after)
        self.streaming = False
        self._until = math.inf          # node time after which it yields
        self._first = self._last = 0.0  # stamps of the stream's first and last set-points, s
        # (stamp ns, (publisher, message) pairs) of the latest set-points (clock pacing: the
        # lead window)
        self._sent = collections.deque(maxlen=SENT_KEPT)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._pub = node.create_publisher(ReferenceStream, names.TRAJECTORY_STREAM, latched)

    def goal(self, t_end):
        """A goal (or a hold) was committed that ends at node time ``t_end`` (s)."""
        self._until = t_end + self.yield_after if self.yield_after >= 0.0 else math.inf

    def wants(self, t, stamp_s, keep=False):
        """Publish the set-point of node time ``t`` stamped ``stamp_s`` (s)? ``keep``: stream
        whatever the time (an action goal runs). Says when the stream starts or stops."""
        if t > self._until + 1e-9 and not keep:
            if self.streaming:
                self.streaming = False
                self._say()
            return False
        if not self.streaming:
            self.streaming, self._first = True, stamp_s
            self._say()
        self._last = stamp_s
        return True

    def sent(self, stamp_ns, *pairs):
        """The set-point messages of stamp ``stamp_ns`` (int) just published, as
        ``(publisher, message)`` pairs."""
        self._sent.append((stamp_ns, pairs))

    def repeat(self):
        """Publish the last two set-points' messages again (a repeated state, sync_to_states:
        the state's own set-point and the one ahead)."""
        if self.streaming:
            self._publish_again(list(self._sent)[-2:])

    def again(self, since_ns):
        """Publish the set-points stamped ``since_ns`` or later again, oldest first (clock
        pacing: a controller that subscribed late needs the window ahead); return how many."""
        if not self.streaming:
            return 0
        window = [item for item in self._sent if item[0] >= since_ns]
        self._publish_again(window)
        return len(window)

    @staticmethod
    def _publish_again(items):
        for _, pairs in items:
            for pub, msg in pairs:
                pub.publish(msg)

    def _say(self):
        msg = ReferenceStream(streaming=self.streaming, first=self._first,
                              last=0.0 if self.streaming else self._last,
                              period=self.period, synchronized=self.synchronized)
        set_stamp(msg.header.stamp, max(self.node.get_clock().now().nanoseconds, 0))
        self._pub.publish(msg)
        what = (f'streaming set-points from t = {self._first:.3f} s' if self.streaming else
                f'idle after the set-point of t = {self._last:.3f} s (yield_after '
                f'{self.yield_after:g} s): set-points published by others are not '
                'overridden')
        self.node.get_logger().info(what)


class SyncSchedule:
    """sync_to_states: which set-points a state calls for, and one period ahead.

    A state is *due* when its stamp is at least one set-point period (``1 / rate``, less
    ``tolerance``) after the stamp of the last due state, or went back (a sim reset), or is
    the first. Each due state must have a set-point of its own stamp; while the states come
    on a regular grid (the same gap twice: a lockstep sim's period), the set-point of the
    next due state is published at the due state before it, stamped with that state's
    stamp, so the state does not wait for the generator. The leads keep to one grid,
    ``base_ns + k step_ns`` from the first regular due state (``grid``), whatever the
    rounding of the later stamps, so that clock pacing (``sync_pacing``) can continue it; a
    state off the grid gets its own set-point at once, as without the lead.

    Parameters
    ----------
    tolerance : int
        ns: a state this much short of a period still counts as due (rounding of
        ``1e9 / rate``); stamps this close are the same.

    Attributes
    ----------
    due_ns : int or None
        Stamp of the last due state, ns.
    lead_ns : int or None
        Stamp of the set-point published ahead (not yet due), ns.
    base_ns, step_ns : int or None
        The grid of the leads, ns.
    """

    def __init__(self, tolerance):
        self.tolerance = int(tolerance)
        self.forget()

    def forget(self):
        """Start afresh: the next state is due (nothing was published for it)."""
        self.due_ns = self.lead_ns = None
        self.base_ns = self.step_ns = self._multiple = None
        self._prev_ns = self._gap = None
        self._regular = False
        self._resume_ns = None

    @property
    def grid(self):
        """``(base_ns, step_ns)`` of the set-point grid while the states are regular, or
        None: the leads are stamped ``base_ns + k step_ns``."""
        if self.base_ns is None or not self._regular:
            return None
        return self.base_ns, self.step_ns

    def grid_for(self, period_ns):
        """``grid`` if its step is the one of ``period_ns`` (1e9 / rate), else None."""
        grid = self.grid
        return grid if grid is not None and self._multiple_for(period_ns) == self._multiple \
            else None

    def _multiple_for(self, period_ns):
        """State gaps per set-point period ``period_ns`` (the first state at least one
        period, less ``tolerance``, after the last)."""
        return math.ceil((period_ns - self.tolerance) / self._gap)

    def resume(self, lead_ns):
        """The set-points up to ``lead_ns`` (on the grid) went out without the states (clock
        pacing): the states before it call for nothing, and the state of ``lead_ns`` is due
        with its set-point published."""
        self._resume_ns = int(lead_ns)
        self._prev_ns = None            # the gap to the next state is not one

    def at_state(self, ns, period_ns, restart=False):
        """A new state stamped ``ns``; ``period_ns`` = 1e9 / rate.

        Parameters
        ----------
        restart : bool
            The goal changed at this state (a sim reset; ``ns`` may be the latest state
            again): it is due, and a set-point already published ahead of it goes out again.

        Returns
        -------
        due : bool
            The state is due: its set-point holds from it on.
        own : bool
            Publish the set-point of the state's own stamp now (it was not published ahead).
        lead : int or None
            Stamp (ns) of the set-point to publish ahead now, or None.
        """
        tol = self.tolerance
        if ns != self._prev_ns:         # a new state, not the latest one again (restart)
            self._track(ns)
        if self._resume_ns is not None:
            if ns < self._resume_ns - tol and not restart:
                return False, False, None   # its set-point went out with the clock
            self.due_ns = self._resume_ns - self.step_ns
            self.lead_ns, self._resume_ns = self._resume_ns, None
        lead = self.lead_ns
        if restart and lead is not None and lead > ns + tol:
            return True, True, lead     # between due states: this one and the lead again
        due = (restart or self.due_ns is None or ns < self.due_ns - tol
               or ns >= self.due_ns + period_ns - tol)
        if not due:
            return False, False, None
        own = restart or lead is None or abs(ns - lead) > tol
        self.due_ns, self.lead_ns = ns, None
        if self._regular:
            self.lead_ns = self._next_lead(ns, period_ns, restart)
        return True, own, self.lead_ns

    def _track(self, ns):
        """The gap to the new state ``ns``: are the states regular?"""
        gap = None if self._prev_ns is None else ns - self._prev_ns
        regular = (gap is not None and gap > self.tolerance and self._gap is not None
                   and abs(gap - self._gap) <= self.tolerance)
        if self._resume_ns is not None and self._prev_ns is None:
            regular, gap = True, self._gap      # the grid of before the clock pacing
        self._regular = regular
        self._prev_ns, self._gap = ns, gap
        if not regular:
            self.base_ns = None

    def _next_lead(self, ns, period_ns, restart):
        """The grid stamp after the due state ``ns``; a new grid from ``ns`` if needed."""
        multiple = self._multiple_for(period_ns)
        if self.base_ns is None or multiple != self._multiple or restart:
            # A gap of whole microseconds but for the stamps' rounding is one exactly.
            gap = round(self._gap, -3)
            gap = gap if abs(gap - self._gap) <= 10 else self._gap
            self.base_ns, self.step_ns, self._multiple = ns, gap * multiple, multiple
        step = self.step_ns
        # On the grid (not ns + step): the stamps do not drift with the states' rounding, so
        # the clock pacing continues them exactly.
        return self.base_ns + (round((ns - self.base_ns) / step) + 1) * step


def stream_problem(kind, traj, limits, fk, with_task, dt=0.005):
    """Why the controllers would refuse a set-point of ``traj`` ('' if they would not).

    Samples the whole trajectory every ``dt`` s against ``limits`` (``ReferenceLimits``),
    and for joint goals with ``with_task`` the task reference ``fk(ref)`` streamed with it.
    """
    task = kind == 'task' or with_task
    times = np.append(np.arange(traj.t0, traj.t0 + traj.duration, dt), traj.t0 + traj.duration)
    for t in times:
        ref = traj.reference(t)
        problem = limits.joint_problem(ref) if kind == 'joint' else ''
        if not problem and task:
            problem = limits.task_problem(ref if kind == 'task' else fk(ref))
        if problem:
            return (f'{t - traj.t0:.3f} s into the goal the set-point would be refused by '
                    f'the controllers: {problem}')
    return ''
