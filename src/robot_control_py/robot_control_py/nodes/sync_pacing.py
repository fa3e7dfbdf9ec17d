"""How the trajectory generator paces its set-points in lockstep (``sync_to_states``).

On the states: each due state (``setpoint_stream.SyncSchedule``) has a set-point of its
stamp, published one set-point period ahead, at the due state before it, while the states
come on a regular grid.

On the clock: a lockstep sim publishes /clock every ``clock_divider`` periods, stamped with
the stamp of a state. Once the set-point grid and the /clock period are known and nothing
needs the measured state (``_clock_allowed``: a joint or task trajectory started from the
set-point, no FollowJointTrajectory client, no sim reset under way), the generator drops its
/joint_states subscription. At each /clock it then publishes the set-points of the same grid
up to two /clock periods and one set-point period ahead (at most ``LEAD_MAX``); the
controllers keep them until the state of their stamp (``cycle.AHEAD_SPAN``). The sim's states
have one reader less, and the generator wakes at the /clock rate instead of the state rate.
Both ways publish the same stamps from the same trajectory, so the stream is the same; a goal
committed meanwhile starts after the set-points already published.

When the measured state is needed again (a goal with ``start_from`` measured, a joint goal
after a task trajectory, a FollowJointTrajectory client: each is refused with "send the goal
again", and the clock paces no more until a goal is committed) the generator subscribes, and
the first state hands the pacing back to the states. A switch of the active controller (the
``activation`` count of /sim/status) publishes the window ahead again for the new
controller, which subscribes only then. With no /clock for ``CLOCK_WATCH`` s of wall time
(a lost message), or a clock that goes back (a sim reset), the states take over.
"""

import time

from builtin_interfaces.msg import Time
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from robot_control_py import names
from robot_control_py.conversions import set_stamp, stamp_nanoseconds
from robot_control_py.cycle import AHEAD_SPAN
from robot_control_py.trajectory.validation import TrajectoryError

#: sync_to_states: a state this much short of ``1 / rate`` after the last published
#: set-point still counts as a full period (rounding of ``1e9 / rate``), ns.
SYNC_TOLERANCE_NS = 1000
#: Clock pacing publishes at most this far ahead of the latest /clock, s.
LEAD_MAX = 0.8 * AHEAD_SPAN
#: Clock pacing needs /clock at most every this many set-point periods.
CLOCK_MIN_STEPS = 4
#: Clock pacing: wall time without /clock after which the states take over, s.
CLOCK_WATCH = 0.5
#: The FollowJointTrajectory action's feedback topic: each client subscribes to it (the
#: launcher's recorder takes the status topic, not this one).
_ACTION_FEEDBACK = names.FOLLOW_JOINT_TRAJECTORY + '/_action/feedback'


class SyncPacing:
    """Mixin of ``TrajectoryGenerator``: the /joint_states subscription and the lockstep
    pacing (see the module docstring).

    Attributes
    ----------
    clock_paced : bool
        The set-points are paced by /clock (no /joint_states subscription, or one whose first
        state has not come).
    """

    def _init_pacing(self):
        self.clock_paced = False
        self._states_sub = None
        self._states_generation = 0
        self._clock_ns = None           # latest /clock stamp, ns
        self._clock_gap = None          # ns between the last two
        self._clock_wall = 0.0          # time.monotonic() of the latest
        self._lead_end = None           # clock pacing: the last grid stamp offered, ns
        self._activation = None         # /sim/status activation count
        self._again_at = None           # /clock stamp of the last window published again
        self._pace_gap = None           # clock pacing: the /clock period, ns
        self._reset_blackout_ns = 0     # no goal starts before: a sim reset + AHEAD_SPAN
        self._want_state = False        # a goal was refused for the state: until a commit
        self._subscribe_states()
        if self._sync:
            self.create_subscription(Clock, names.CLOCK, self._on_clock, 10)
            self.create_timer(CLOCK_WATCH / 2, self._watch_clock,
                              clock=RosClock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------ the states

    def _subscribe_states(self):
        if self._states_sub is not None:
            return
        generation = self._states_generation

        def take(data):                 # (a callback queued before the destroy is ignored)
            if generation == self._states_generation:
                self._on_joint_states(data)
        self._states_sub = self.create_subscription(
            JointState, names.JOINT_STATES, take,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT), raw=True)

    def _drop_states(self):
        if self._states_sub is not None:
            self.destroy_subscription(self._states_sub)
            self._states_sub = None
            self._states_generation += 1

    def _on_state_stamp(self, ns, restart=False):
        """sync_to_states: publish the set-points the state stamped ``ns`` (int) calls for
        (``SyncSchedule``); ``restart``: again for the latest state (its goal changed)."""
        if self.clock_paced and not restart:
            # The first state of a new subscription: the states pace from the clock's lead on.
            self.clock_paced = False
            self._schedule.resume(self._lead_end)
            self._lead = (True, None)
            self.get_logger().info(f'pacing the set-points on {names.JOINT_STATES} again')
        if (not restart and self._state_time is not None
                and ns == stamp_nanoseconds(self._state_time[1])):
            self.stream.repeat()        # the sim said the state again: a late subscriber
            return
        t, stamp = self._state_time = self._at(ns)
        # A sim reset's state (or a stamp that goes back) is due with its own set-point:
        # _ready drops the goal.
        restart = restart or (self._reset_ns is not None and ns >= self._reset_ns)
        due, own, lead = self._schedule.at_state(ns, 1e9 / self._p['rate'], restart)
        if not due:
            return
        if not self._ready(t):
            self._schedule.forget()     # the next state is due
            return
        published, ref = self._lead or (False, None)
        if own or not published:        # (a lead the stream did not want: the state's own)
            published, ref = self._offer(t, stamp)
        self._lead = None
        if lead is not None:
            self._lead = self._offer(*self._at(lead))
        if published and ref is not None:   # the set-point that holds at this state
            self.follow.on_setpoint(t, stamp, ref)
        self._progress(t)

    # ------------------------------------------------------------ the clock

    def _clock_allowed(self):
        """Can the set-points go without the measured state (and on the states' grid)?"""
        return (self._active is not None and self._p['start_from'] == 'setpoint'
                and self._reset_ns is None and self._pending is None and not self._want_state
                and self._measured is not None and not self.follow.active
                and self._schedule.grid_for(1e9 / self._p['rate']) is not None
                and self.count_subscribers(_ACTION_FEEDBACK) == 0)

    def _measured_start(self):
        """The measured ``(q, dq)`` a goal starts from. Under clock pacing the latest is
        old: subscribe, and raise TrajectoryError (the goal is to be sent again)."""
        if not self.clock_paced:
            return self._measured
        self._want_state = True
        self._subscribe_states()
        raise TrajectoryError(f'the goal starts from the measured state (start_from measured, '
                              f'or a joint goal after a task trajectory) and the set-points are '
                              f'paced by {names.CLOCK}: {names.JOINT_STATES} is being '
                              'subscribed again; send the goal again')

    def _clock_fits(self, ns):
        """Does /clock stamped ``ns`` pace: on the latest state, often enough?"""
        gap, step = self._clock_gap, self._schedule.step_ns
        return (gap is not None and step is not None and self._schedule.lead_ns is not None
                and gap >= CLOCK_MIN_STEPS * step and 2 * gap + step <= LEAD_MAX * 1e9
                and abs(ns - self._state_ns) <= gap // 2)

    def _on_clock(self, msg):
        ns = stamp_nanoseconds(msg.clock)
        prev, self._clock_ns = self._clock_ns, ns
        self._clock_wall = time.monotonic()
        if prev is not None and ns < prev:
            self._clock_gap = None
            if self.clock_paced:
                self._clock_back()
            return
        if prev is None or ns == prev:
            return                      # (the same /clock again: a state said again)
        self._clock_gap = ns - prev
        if self.clock_paced and abs(self._clock_gap - self._pace_gap) > SYNC_TOLERANCE_NS:
            self._leave_clock(f'{names.CLOCK} jumped by {self._clock_gap * 1e-6:g} ms, not '
                              f'the {self._pace_gap * 1e-6:g} ms of the lockstep sim')
            return
        if not self.clock_paced:
            if not (self._clock_fits(ns) and self._clock_allowed()):     # (cheap test first)
                return
            self.clock_paced, self._lead_end = True, self._schedule.lead_ns
            self._pace_gap = self._clock_gap
            self._drop_states()
            self.get_logger().info(
                f'pacing the set-points on {names.CLOCK} (every {self._clock_gap * 1e-6:g} '
                f'ms of sim time); {names.JOINT_STATES} is taken only when needed')
        elif not self._clock_allowed():
            self._subscribe_states()    # its first state takes over
        self._publish_ahead(ns + 2 * self._clock_gap + self._schedule.step_ns)

    def _publish_ahead(self, until_ns):
        """Clock pacing: offer the grid's set-points after the last one up to ``until_ns``
        (at most ``LEAD_MAX`` after the latest /clock)."""
        step, origin = self._schedule.step_ns, self._origin_ns
        until_ns = min(until_ns, self._clock_ns + round(LEAD_MAX * 1e9))
        ns = self._lead_end + step
        while ns <= until_ns:
            self._offer(*self._at(ns))
            self._lead_end = ns
            ns += step
        self._progress((self._clock_ns - origin) * 1e-9)

    def _clock_back(self):
        """A sim reset or a clock that went back under clock pacing: wait for a state."""
        self.clock_paced, self._lead_end = False, None
        self._schedule.forget()
        self._measured, self._state_time, self._state_ns = None, None, -1
        self._subscribe_states()

    def _leave_clock(self, why):
        """Stop the clock pacing now: the states pace from the last stamp published."""
        self.get_logger().warning(f'{why}: pacing the set-points on {names.JOINT_STATES}')
        self.clock_paced = False
        self._schedule.resume(self._lead_end)
        self._lead = (True, None)
        self._subscribe_states()

    def _watch_clock(self):
        if self.clock_paced and time.monotonic() - self._clock_wall > CLOCK_WATCH:
            self._subscribe_states()

    def _pacing_time(self):
        """``(t, stamp)``: when a goal committed now starts (None, None before a state).

        On the states the latest state; on the clock the grid stamp after the last one
        published; not before ``AHEAD_SPAN`` after a sim reset (the controllers ignore the
        set-points stamped in it, ``cycle.ReferenceSync``)."""
        if self.clock_paced:
            return self._at(max(self._lead_end + self._schedule.step_ns,
                                self._reset_blackout_ns))
        if self._state_time is None:
            return None, None
        if stamp_nanoseconds(self._state_time[1]) < self._reset_blackout_ns:
            return self._at(self._reset_blackout_ns)
        return self._state_time

    def _latest_time(self):
        """``(t, stamp)`` of the latest state or /clock, whichever is later."""
        state = self._state_time
        if self._clock_ns is None or (state is not None and
                                      stamp_nanoseconds(state[1]) >= self._clock_ns):
            return state or (None, None)
        return self._at(self._clock_ns)

    def _at(self, ns):
        """``(t, stamp)`` of stamp ``ns`` (int): node time, s, and the message stamp."""
        stamp = Time()
        set_stamp(stamp, ns)
        return (ns - self._origin_ns) * 1e-9, stamp

    def _on_activation(self, activation):
        """/sim/status ``activation``: a new active controller needs the window ahead."""
        changed = self._activation is not None and activation != self._activation
        self._activation = activation
        if (changed and self.clock_paced and self._clock_ns is not None
                and self._clock_ns != self._again_at):     # (once per /clock at most)
            self._again_at = self._clock_ns
            self.stream.again(self._clock_ns - self._schedule.step_ns)
