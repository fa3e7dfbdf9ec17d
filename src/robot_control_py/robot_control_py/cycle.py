"""The control cycle of one controller, without ROS: what happens to each measured state.

The controller nodes (``nodes.controller_base``) and the no-ROS direct loop
(``robot_sim_py.direct_loop``) both run their law through a ``ControlCycle``, so they follow
the same rules, and the rules are unit-tested without DDS. Inputs are stored as they come
(``offer`` a reference, ``set_wrench``, ``observe`` the time of a state); ``step(state)``
runs one cycle and returns the command:

* Hand-over (``activate``): the next step resets the law from the measured state
  (integrators zeroed) and holds it there (joint laws: ``q`` at rest; task laws: the EE
  pose), unless a reference offered at most ``handover_age`` (or ``reference_timeout``)
  before is waiting: then that one is answered, so a switch during a motion continues it.
  ``handover_reference`` is what the first command answered. A clock that goes back (a sim
  reset) restarts the law the same way.
* References: ``offer`` routes a reference by the law's kind (``law.reference_kind``): of the
  law's kind it becomes the next set-point; a ``JointReference`` offered to a task law is the
  null-space posture; anything else is ignored. A law that changes kind holds until a
  reference of its kind comes. A reference older than ``reference_timeout`` (s of state
  time, 0 = never) is stale: the cycle holds the measured position instead. With ``ahead``
  > 0 (lockstep, where the generator publishes each set-point one period ahead) a reference
  stamped after the latest state, by at most ``ahead``, waits for the first state of its
  stamp (``AHEAD_TOLERANCE``); one stamped further ahead is taken at once, as without it.
  There a reference stamped before the last one offered to the same use (a set-point
  published again for a controller that subscribed late) changes nothing.
* Zero-order hold: with ``control_rate`` > 0 the law runs at that rate in state time and
  the last command is repeated for the states in between.
* Wrench fallback: a law that needs the measured wrench (``law.uses_wrench``) is not run
  while the wrench is missing or older than ``wrench_timeout``: a motion-only ``fallback``
  law holds the EE pose measured at that moment, and the law restarts from the measured
  state when a fresh wrench arrives (``wrench_holds`` counts the holds). Just after an
  activation a missing wrench is waited for quietly for ``wrench_timeout``. Every restart
  keeps the null-space posture of the hand-over (the configuration at the activation).
* Output: the law's output must be ``n`` finite numbers (else ``ValueError``); it is clipped
  at the limits of its kind (effort or velocity) and the clipped joints are flagged.
* Measurement: reference, feedback, error and error rate of each cycle (joint: ``q``;
  task: ``[p; log R]`` from the law's own kinematics of this cycle, one forward-kinematics
  pass), running metrics since the hand-over and the achieved rate in state time.
"""

import bisect
from dataclasses import dataclass
import math

import numpy as np

from robot_control_py.laws.base import JointReference, TaskReference
from robot_control_py.metrics import RunningMetrics
from robot_control_py.model import Dynamics
from robot_control_py.numeric import all_finite, clip
from robot_control_py.spatial import pose_vector, so3_error

#: A reference at most this old (s of state time) at activation is handed over to the law.
HANDOVER_AGE = 0.05
#: Cycles in the window of the achieved loop rate.
RATE_WINDOW = 200
#: Zero wrench given to the fallback law (all its axes are motion axes).
_NO_WRENCH = np.zeros(6)
#: A reference stamped at most this much after a state (s) is that state's.
AHEAD_TOLERANCE = 1e-6
#: References waiting for their state, at most (the earliest go first).
AHEAD_MAX = 512
#: Lockstep (``reference_sync_period``): a reference stamped at most this long after the
#: latest state waits for its state, s (the generator publishes up to 0.2 s ahead).
AHEAD_SPAN = 0.25


@dataclass
class CycleOutput:
    """What one ``ControlCycle.step`` produced.

    Attributes
    ----------
    command : ndarray, shape (n,)
        Command to send, clipped at the limits (N m or rad/s).
    law_output : ndarray, shape (n,)
        The law's output before clipping.
    saturated : ndarray of bool, shape (n,)
        Joints whose command is at its limit.
    reference, feedback, error, error_rate : ndarray, shape (m,)
        Joint references: ``q_d, q, q_d - q, dq_d - dq`` (rad, rad/s). Task references:
        ``[p_d; log R_d]``, ``[p; log R]``, ``[p_d - p; log(R_d R^T)]``, ``V_d - V``
        (world frame, m, rad, m/s, rad/s). Empty when the cycle does not measure.
    held : bool
        The command is the previous one (zero-order hold between law updates).
    """

    command: np.ndarray
    law_output: np.ndarray
    saturated: np.ndarray
    reference: np.ndarray
    feedback: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    held: bool = False


@dataclass
class CycleStats:
    """Running numbers since the last hand-over (see ``ControlCycle.stats``)."""

    error_rms: float
    error_max: float
    saturation_fraction: float
    loop_rate: float
    cycles: int


_EMPTY = np.zeros(0)


class ControlCycle:
    """The rules between a controller's inputs and its law (see the module docstring).

    Parameters
    ----------
    law : robot_control_py.laws.base.ControlLaw
    robot : robot_control_py.model.Robot
        The controller's model (hold poses, limits, measurement between law updates).
    control_rate : float
        Law updates per second of state time; 0 = every state.
    reference_timeout : float
        Age (s of state time) at which a reference is stale; 0 = never.
    wrench_timeout : float
        Age (s of state time) at which the measured wrench is stale.
    handover_age : float
        Freshness of a reference handed over at activation, s (``reference_timeout`` when
        that is set).
    fallback : callable, optional
        ``fallback() -> ControlLaw``: the motion-only task law that holds a pose while the
        wrench is missing (built on first use, again after ``set_law``).
    log : callable, optional
        ``log(level, text)`` with level 'info' or 'warning', for the events worth a line.
    measure : bool
        Compute the measurement and metrics (the direct loop records its own and skips it).

    Attributes
    ----------
    ahead : float
        s: a reference offered with a stamp this much after the latest state, at most,
        waits for its state (0: none waits).
    state : RobotState or None
        The last state stepped.
    t_state : float or None
        Time of the latest state seen (stepped or observed), s.
    reference : JointReference or TaskReference or None
        The set-point in use.
    handover_reference : JointReference or TaskReference or None
        What the first command after the last hand-over answered.
    posture : JointReference or None
        Null-space posture in use (task laws); None: the configuration at the hand-over.
    holding_without_wrench : bool
        Holding the pose because the wrench is missing or stale.
    wrench_holds : int
        Times it went into that hold.
    stale_holds : int
        Times a reference went stale (older than ``reference_timeout``) and the cycle held
        the measured position instead.
    last_command : ndarray, shape (n,)
    metrics : robot_control_py.metrics.RunningMetrics
    cycles : int
        Cycles since the last hand-over.
    loop_rate : float
        Achieved cycles per second of state time over the last ``RATE_WINDOW`` cycles.
    """

    def __init__(self, law, robot, *, control_rate=0.0, reference_timeout=0.0,
                 wrench_timeout=0.05, handover_age=HANDOVER_AGE, fallback=None, log=None,
                 measure=True):
        self.robot = robot
        self.n = robot.n
        self._dyn = None
        self.control_rate = float(control_rate)
        self.reference_timeout = float(reference_timeout)
        self.wrench_timeout = float(wrench_timeout)
        self.handover_age = float(handover_age)
        self._fallback_factory = fallback
        self._log = log or (lambda level, text: None)
        self._measure = bool(measure)
        self.law = law
        self._fallback = None
        self.state = None
        self.t_state = None
        self._t_prev = None
        self._need_reset = False
        self.reference = None
        self._from_topic = False
        self._reference_t = None
        self._pending = None
        self._pending_t = None
        self._stale_warned = False
        self.handover_reference = None
        self.posture = None
        self._handover_q = None          # configuration at the hand-over (null-space hold)
        self._posture_pending = None
        self.ahead = 0.0
        self._ahead = []                # (stamp, reference) waiting for their state, in order
        self._offered = {}              # use -> stamp of the latest reference offered (ahead)
        self._unmeasured = None         # (state, law, output) of a step(defer=True)
        self._wrench = None
        self._wrench_t = None
        self._t_start = None
        self._quiet = False
        self.holding_without_wrench = False
        self.wrench_holds = 0
        self.stale_holds = 0
        self._ztime = None
        self.last_command = np.zeros(self.n)
        self.metrics = RunningMetrics()
        self.cycles = 0
        self._saturated_cycles = 0
        self._ring = np.zeros(RATE_WINDOW + 1)
        self.loop_rate = 0.0

    # -- inputs -----------------------------------------------------------------------------

    @property
    def dynamics(self):
        """The controller-model ``Dynamics`` for hold poses and FK between law updates."""
        if self._dyn is None:
            self._dyn = Dynamics(self.robot)
        return self._dyn

    @property
    def pending_reference(self):
        """The reference offered and not yet used by a cycle (None when there is none)."""
        return self._pending

    @property
    def pending_posture(self):
        """The posture offered and not yet used by a cycle (None when there is none)."""
        return self._posture_pending

    def observe(self, t):
        """Note the time of a state that is not stepped (an inactive controller), s."""
        self.t_state = t
        self._arrive(t)

    def offer(self, reference, stamp=None):
        """Store a valid reference for the next cycle, or for the state of its ``stamp`` (s;
        see ``ahead``); return what it became.

        Returns
        -------
        {'reference', 'posture', 'ignored', 'old'}
            'reference' if it is of the law's kind, 'posture' for a ``JointReference`` to a
            task law, 'ignored' otherwise (a ``TaskReference`` to a joint law); 'old' (with
            ``ahead``): stamped before the last one offered to that use, dropped.
        """
        what = self._route(reference)
        if what == 'ignored':
            return what
        t = self.t_state
        if self.ahead > 0.0 and stamp is not None:
            last = self._offered.get(what)
            if stamp > 0.0 and last is not None and stamp < last - AHEAD_TOLERANCE:
                return 'old'
            if stamp > 0.0 and t is not None and stamp <= t + self.ahead:
                self._offered[what] = stamp     # (a stamp far ahead blocks none)
            # (before any state the first state decides which holds)
            if t is None or t + AHEAD_TOLERANCE < stamp <= t + self.ahead:
                if len(self._ahead) >= AHEAD_MAX:
                    self._ahead.pop(0)
                bisect.insort(self._ahead, (stamp, reference), key=lambda item: item[0])
                return what
        self._store(what, reference, t)
        return what

    def _route(self, reference):
        """'reference', 'posture' or 'ignored': what ``reference`` is to the current law."""
        kind = 'joint' if isinstance(reference, JointReference) else 'task'
        if kind == self.law.reference_kind:
            return 'reference'
        return 'posture' if kind == 'joint' else 'ignored'

    def _store(self, what, reference, t):
        if what == 'posture':
            self._posture_pending = reference
        else:
            self._pending, self._pending_t = reference, t

    def _arrive(self, t):
        """The references waiting for a state at ``t`` (s) become the next ones; those
        from more than ``ahead`` before it (before a deactivation) are dropped, and so are
        those the law, changed meanwhile, would ignore."""
        while self._ahead and self._ahead[0][0] <= t + AHEAD_TOLERANCE:
            stamp, reference = self._ahead.pop(0)
            what = self._route(reference)
            if what != 'ignored' and stamp >= t - self.ahead:
                self._store(what, reference, stamp)
        while self._ahead and self._ahead[-1][0] > t + self.ahead:
            self._ahead.pop()           # stamped further ahead than any set-point waits

    def forget_references(self):
        """Drop the offered references and posture not used yet (a sim reset made them old):
        the next hand-over holds the measured state."""
        self._pending = self._pending_t = None
        self._posture_pending = None
        self._ahead = []
        self._offered = {}

    def set_wrench(self, wrench, t):
        """Store the latest measured wrench (ndarray world-aligned, or SensorWrench) of ``t``."""
        self._wrench, self._wrench_t = wrench, t

    def set_law(self, law, robot=None, restart=False):
        """Use ``law`` from the next cycle (a parameter change); it keeps the posture in use.

        Parameters
        ----------
        law : ControlLaw
        robot : Robot, optional
            A new controller model (``model_mass_scale``).
        restart : bool
            Reset the new law from the last state at once (while commanding).
        """
        if robot is not None and robot is not self.robot:
            self.robot, self._dyn = robot, None
        self.law = law
        self._fallback = None
        self.holding_without_wrench = False
        if self.posture is not None and law.reference_kind == 'task':
            law.posture = self.posture
        if restart and self.state is not None:
            self._restart(law, self.state)
            self._ztime = None

    def activate(self):
        """Hand over at the next step: reset the law there, take a fresh reference if any."""
        self._need_reset = True
        ref, t_ref, t_now = self._pending, self._pending_t, self.t_state
        limit = self.reference_timeout if self.reference_timeout > 0.0 else self.handover_age
        fresh = (ref is not None and t_ref is not None and t_now is not None
                 and 0.0 <= t_now - t_ref <= limit)
        self._pending = ref if fresh else None

    # -- the cycle --------------------------------------------------------------------------

    def step(self, state, defer=False):
        """Run one cycle on ``state``; return the ``CycleOutput``.

        ``defer``: leave the measurement (reference, feedback, error, metrics) to
        ``finish``, so that a node can send the command first (lockstep: the sim steps
        meanwhile).

        Raises
        ------
        ValueError
            The law refused the state or the reference, or gave something other than ``n``
            finite numbers; no command is produced (the caller counts it).
        """
        self.finish()
        t = state.t
        self.t_state = t
        self.state = state
        starting = self._need_reset or (self._t_prev is not None and t < self._t_prev)
        if starting:
            if not self._need_reset:
                self._log('info', 'sim time went back (reset?): restarting the law from the '
                                  'measured state')
                self._pending = None
                self._ahead = []
            self._start(state)
        self._arrive(t)
        self._take_pending(t)
        if starting:
            self.handover_reference = self.reference
        self._check_stale(state)
        rate = self.control_rate
        if rate > 0.0 and self._ztime is not None and t < self._ztime - 1e-9:
            u, ran, held = self.last_command, None, True
        else:
            u, ran = self._update_law(state)
            held = False
            if rate > 0.0:
                period = 1.0 / rate
                self._ztime = t + period if self._ztime is None else max(
                    self._ztime + period, t + 0.5 * period)
        self._t_prev = t
        return self._output(state, u, ran, held, defer)

    def _start(self, state):
        """Bumpless start: reset the law, hold the measured state, restart the metrics."""
        law = self.law
        law.reset(state)
        self.reference = self.hold_reference(state)
        self._from_topic = False
        self._reference_t = state.t
        self._need_reset = False
        self._ztime = None
        self.metrics.reset()
        self._saturated_cycles = 0
        self.cycles = 0
        self._ring[:] = state.t
        self.loop_rate = 0.0
        # The posture is the configuration at the hand-over until a joint reference comes.
        self._t_start = state.t
        self._quiet = False
        self.posture = self._posture_pending = None
        self._handover_q = np.array(state.q, dtype=float)
        if law.reference_kind == 'task':
            law.posture = None

    def _restart(self, law, state):
        """Reset ``law`` from ``state`` but keep the null-space posture of the hand-over.

        Without this every restart (after a wrench hold, a gain change) would hold the
        configuration of that moment, and the posture would ratchet along with whatever moved
        the arm in between.
        """
        law.reset(state)
        if self._handover_q is not None and hasattr(law, 'hold_configuration'):
            law.hold_configuration(self._handover_q)

    def _take_pending(self, t):
        new = self._pending
        if new is not None:
            self._pending = None
            self.reference = new
            self._from_topic = True
            self._reference_t = t if self._pending_t is None else self._pending_t
            self._stale_warned = False

    def _check_stale(self, state):
        timeout = self.reference_timeout
        if (timeout > 0.0 and self._from_topic
                and state.t - self._reference_t > timeout):
            self.reference = self.hold_reference(state)
            self._from_topic = False
            self.stale_holds += 1
            if not self._stale_warned:
                self._stale_warned = True
                self._log('warning', f'reference older than reference_timeout = '
                                     f'{timeout:g} s: holding the measured position')

    def hold_reference(self, state, law=None):
        """Reference that holds ``state``: ``q`` at rest (joint laws) or the EE pose (task)."""
        if (law or self.law).reference_kind == 'task':
            pose = self.dynamics.ee_pose(state.q)
            return TaskReference(position=pose.translation.copy(),
                                 rotation=pose.rotation.copy())
        return JointReference.hold(state.q)

    def _update_law(self, state):
        """The law's output and the law that ran (the law or the fallback)."""
        law = self.law
        task = law.reference_kind == 'task'
        if task == isinstance(self.reference, JointReference):
            # The law changed kind (task <-> joint): hold until a reference of its kind.
            self.reference = self.hold_reference(state)
            self._from_topic = False
        if task and self._posture_pending is not None:
            law.posture = self._posture_pending
            self.posture, self._posture_pending = self._posture_pending, None
        wrench = None
        if law.uses_wrench:
            why = self._wrench_problem(state.t)
            if why is not None:
                return self._hold_without_wrench(state, why)
            if self.holding_without_wrench or self._quiet:
                self._quiet = False
                self._restart(law, state)
            if self.holding_without_wrench:
                self.holding_without_wrench = False
                self._log('info', 'a fresh measured wrench arrived: the law restarts from the '
                                  'measured state')
            wrench = self._wrench
        return self._checked(law.update(state.t, state, self.reference, wrench)), law

    def _wrench_problem(self, t):
        """Why the measured wrench cannot be used at ``t`` (None if it can; '': wait quietly)."""
        timeout = self.wrench_timeout
        if self._wrench is None:
            if self._t_start is not None and t - self._t_start <= timeout:
                return ''
            return 'no measured wrench'
        age = t - self._wrench_t
        if age > timeout:
            return f'the measured wrench is {age:.3f} s old (wrench_timeout = {timeout:g} s)'
        return None

    def _hold_without_wrench(self, state, why):
        fallback = self._fallback_law()
        if not why:
            # Waiting for the first wrench just after the activation: hold, quietly.
            if not self._quiet:
                self._quiet = True
                self._restart(fallback, state)
            ref = self.hold_reference(state, fallback)
        else:
            if not self.holding_without_wrench:
                self.holding_without_wrench = True
                self.wrench_holds += 1
                self._log('warning', f'{why}: the law needs it; holding the measured EE pose '
                                     'with motion control only until a fresh wrench arrives')
                self._restart(fallback, state)
                self._fallback_ref = self.hold_reference(state, fallback)
            ref = self._fallback_ref
        return self._checked(fallback.update(state.t, state, ref, _NO_WRENCH)), fallback

    def _fallback_law(self):
        if self._fallback is None:
            if self._fallback_factory is None:
                raise ValueError('the law needs the measured wrench and there is none')
            self._fallback = self._fallback_factory()
        return self._fallback

    def _checked(self, u):
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n,) or not all_finite(u):
            raise ValueError(f'law output {u} is not {self.n} finite numbers')
        return u

    # -- output and measurement -------------------------------------------------------------

    def limit(self):
        """Limits of the law's output, shape (n,): effort (N m) or velocity (rad/s)."""
        robot = self.robot
        return robot.velocity_limit if self.law.output == 'velocity' else robot.effort_limit

    def _output(self, state, u, ran, held, defer=False):
        limit = self.limit()
        saturated = np.abs(u) >= limit * (1.0 - 1e-12)
        command = clip(u, -limit, limit)
        self.last_command = command
        out = CycleOutput(command, u, saturated, _EMPTY, _EMPTY, _EMPTY, _EMPTY, held)
        if self._measure:
            self._unmeasured = (state, ran, out)
            if not defer:
                self.finish()
        return out

    def finish(self):
        """Measure the cycle that ``step(..., defer=True)`` left, filling in its output (and
        the metrics); nothing if there is none."""
        if self._unmeasured is None:
            return
        state, ran, out = self._unmeasured
        self._unmeasured = None
        out.reference, out.feedback, out.error, out.error_rate = self.measure(state, ran)
        saturated = bool(out.saturated.any())
        self.metrics.update(out.error, saturated)
        if saturated:
            self._saturated_cycles += 1
        self.cycles += 1
        ring = self._ring
        k = self.cycles % (RATE_WINDOW + 1)
        span = state.t - ring[k]
        ring[k] = state.t
        if span > 0.0:
            # ring[k] held the time RATE_WINDOW + 1 cycles ago (or of the first cycle)
            self.loop_rate = min(self.cycles - 1, RATE_WINDOW + 1) / span

    def measure(self, state, law=None):
        """Reference, feedback, error and error rate of this cycle, each shape (m,).

        Task references read the EE pose and twist from ``law``'s kinematics when it ran on
        ``state`` (no second forward kinematics), else compute them.
        """
        reference = self.reference
        if isinstance(reference, JointReference):
            return reference.q, state.q, reference.q - state.q, reference.dq - state.dq
        kin = getattr(law, 'dyn', None)
        if kin is not None and kin.q is state.q:
            p, R, twist = kin.p, kin.R, kin.twist
        else:
            pose = self.dynamics.ee_pose(state.q)
            p, R = pose.translation, pose.rotation
            twist = self.dynamics.jacobian(state.q) @ state.dq
        err = np.empty(6)
        err[:3] = reference.position - p
        err[3:] = so3_error(reference.rotation, R)
        return (pose_vector(reference.position, reference.rotation), pose_vector(p, R), err,
                reference.twist - twist)

    def stats(self):
        """``CycleStats`` of the cycles since the hand-over."""
        m = self.metrics
        has = m.count > 0
        return CycleStats(error_rms=m.rms_norm if has else 0.0,
                          error_max=float(m.max_abs.max()) if has else 0.0,
                          saturation_fraction=self._saturated_cycles / max(self.cycles, 1),
                          loop_rate=float(self.loop_rate), cycles=self.cycles)


__all__ = ['CycleOutput', 'CycleStats', 'ControlCycle', 'HANDOVER_AGE', 'RATE_WINDOW']


class ReferenceSync:
    """Lockstep: a state is answered only once the inputs meant for it have arrived.

    * Reference (``period`` > 0, ``reference_sync_period``): a reference stamped later than
      ``state stamp - period``, so a set-point is never late by a wall-clock accident. Once
      the generator has said which states its stream covers (``stream``: from the stamp of
      its first set-point to that of its last, open while it streams), only those states
      wait, also for the stream's first set-point; a state after the stream's end (the
      generator yielded) waits for nothing. Before the generator said anything, a state
      waits only once a reference has come.
    * Wrench (``wrench`` True: a law that needs the measured wrench, on a lockstep sim): the
      wrench stamped with the state's stamp or later (the sim publishes one with each state),
      so the law never uses the previous period's by accident.

    Until then the state waits (the newest one only).

    After a sim reset (``forget(reset)``, with ``period`` > 0) the references stamped in the
    ``AHEAD_SPAN`` after the reset are ignored (``ignores``) and not waited for: the
    generator may have published them ahead for the old state, and starts anything new
    after them (the controller holds the reset state meanwhile).

    Attributes
    ----------
    period : float
        The generator's period, s of sim time; 0 = no reference sync.
    wrench : bool
        Wait for the wrench of each state.
    latest : float or None
        Stamp of the latest valid reference, s.
    latest_wrench : float or None
        Stamp of the latest wrench message, s.
    window : tuple of float or None
        ``(first, last)`` stamps (s) of the generator's stream (``last`` = inf while it
        streams); None until it says.
    waiting : object or None
        The state held back, as given to ``hold_back``.
    blackout : tuple of float or None
        ``(reset, reset + AHEAD_SPAN)``: references stamped in it are ignored, s.
    """

    def __init__(self, period=0.0):
        self.period = float(period)
        self.wrench = False
        self.latest = self.latest_wrench = None
        self.window = None
        self.waiting = None
        self.blackout = None

    def ignores(self, t):
        """Is a reference stamped ``t`` (s) one to ignore after a sim reset?"""
        return self.blackout is not None and self.blackout[0] - 1e-9 <= t < self.blackout[1]

    def due(self, t):
        """Is an input for a state stamped ``t`` (s) still to come?"""
        return self._reference_due(t) or (self.wrench and (
            self.latest_wrench is None or self.latest_wrench < t - 1e-9))

    def _reference_due(self, t):
        if self.period <= 0.0 or self.ignores(t):
            return False
        if self.window is None:
            return self.latest is not None and self.latest <= t - self.period + 1e-6
        first, last = self.window
        if not first - 1e-6 <= t <= last + 1e-6:
            return False
        return self.latest is None or self.latest <= t - self.period + 1e-6

    def hold_back(self, state, t):
        """Keep ``state`` (stamped ``t``) waiting if an input is due; True if kept."""
        if self.due(t):
            self.waiting = (state, t)
            return True
        return False

    def _release(self):
        if self.waiting is not None and not self.due(self.waiting[1]):
            state, self.waiting = self.waiting[0], None
            return state
        return None

    def arrived(self, t):
        """A reference stamped ``t`` arrived: return the waiting state it releases, or None."""
        self.latest = t
        return self._release()

    def wrench_arrived(self, t):
        """A wrench stamped ``t`` arrived: return the waiting state it releases, or None."""
        self.latest_wrench = t
        return self._release()

    def stream(self, first, last=math.inf):
        """The generator streams set-points stamped ``first`` .. ``last`` (s); return the
        waiting state this releases, or None."""
        self.window = (float(first), float(last))
        return self._release()

    def forget(self, reset=None):
        """Drop the stamps and the waiting state (the inputs closed, or a sim reset at
        ``reset``, s: see ``blackout``)."""
        self.latest = self.latest_wrench = self.waiting = None
        if reset is not None and self.period > 0.0:
            self.blackout = (float(reset), float(reset) + AHEAD_SPAN)
