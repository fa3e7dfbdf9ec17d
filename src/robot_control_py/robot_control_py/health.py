"""Health of the sim and the controllers as diagnostics levels, without ROS.

What goes on ``/diagnostics`` (``robot_control_py.diagnostics`` turns it into
diagnostic_msgs): each node takes a *snapshot* of its counters once per diagnostics period
(``SimSnapshot``, ``ControllerSnapshot``) and the pure functions ``sim_checks`` and
``controller_checks`` compare it with the previous one and decide the level of each
``Check``, so that a monitor can alarm on it (docs/sim.md, diagnostics):

* ERROR: a protective stop is latched (the sim applies no command), the sim diverged,
  another sim runs on the domain;
* WARN: in the last period a command or an input was rejected, a watchdog safe hold
  tripped, a controller held (stale reference, missing wrench), a stop was cleared, the sim
  ran periods late (overruns) or below ``RATE_FRACTION`` of its nominal rate, a controller
  answered fewer states than the sim published or took longer than a period;
* OK otherwise (idle, inactive, paused and lockstep included).

Names follow diagnostic_updater (``'<node>: <what>'``); the hardware id is the robot's name.
"""

from dataclasses import dataclass
import math

import numpy as np

#: diagnostic_msgs/DiagnosticStatus levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}
#: A loop below this fraction of its nominal rate is a WARN.
RATE_FRACTION = 0.9
#: Compute times kept per period (the rest are counted, not kept).
MAX_SAMPLES = 20000


@dataclass(frozen=True)
class Check:
    """One diagnostics entry (a diagnostic_msgs/DiagnosticStatus without ROS).

    Attributes
    ----------
    name : str
        ``'<node>: <what>'``.
    level : int
        ``OK``, ``WARN``, ``ERROR`` or ``STALE``.
    message : str
        Why this level, one line.
    hardware_id : str
        The robot's name.
    values : tuple of (str, str)
        Key-value pairs (numbers as text, with their unit in the key).
    """

    name: str
    level: int
    message: str
    hardware_id: str = ''
    values: tuple = ()


def _ms(seconds):
    return 'nan' if not math.isfinite(seconds) else f'{1e3 * seconds:.3f}'


def _num(x, digits=4):
    return f'{x:.{digits}g}' if isinstance(x, float) else str(x)


def _decide(problems, ok_message):
    """(level, message) of the worst problem, the others appended; ``ok_message`` if none."""
    if not problems:
        return OK, ok_message
    problems = sorted(problems, key=lambda p: -p[0])
    return problems[0][0], '; '.join(text for _, text in problems)


class CycleTimes:
    """Compute time of a loop's cycles over one diagnostics period (wall clock, s).

    ``add(seconds)`` once per cycle (a list append); ``take()`` returns the period's count,
    median and maximum and starts a new period.
    """

    def __init__(self):
        self.total = 0
        self._samples = []
        self._max = 0.0
        self._count = 0

    def add(self, seconds):
        self.total += 1
        self._count += 1
        if seconds > self._max:
            self._max = seconds
        if len(self._samples) < MAX_SAMPLES:
            self._samples.append(seconds)

    def take(self):
        """``(count, median, max)`` of this period (NaN without cycles); then reset."""
        samples, count, worst = self._samples, self._count, self._max
        self._samples, self._count, self._max = [], 0, 0.0
        if not count:
            return 0, math.nan, math.nan
        return count, float(np.median(samples)), worst


# ---------------------------------------------------------------- the sim

@dataclass(frozen=True)
class SimSnapshot:
    """The sim's counters at one moment (``SimNode.health``).

    Attributes
    ----------
    wall : float
        Monotonic clock, s.
    sim_time : float
        s.
    periods : int
        Control periods run since start-up.
    target_rate : float
        ``state_rate``, Hz.
    lockstep, paused, diverged, stopped, holding : bool
        Lockstep mode; paused; diverged; a protective stop is latched; in the safe hold.
    active : str
        The active controller ('' none, '*' any sender).
    stops, overruns, watchdog_holds, rejected, ignored, stale : int
        Totals since start-up: protective stops, real-time overruns, watchdog safe holds,
        rejected (malformed) commands, ignored commands (not from the active controller),
        stale lockstep commands.
    latency : tuple of float
        ``(p50, p99, max, in_time)`` of the state -> command latency over the sim's last
        status window: s, s, s, fraction of states answered before the next one.
    stop_text, hold_reason, last_rejection, problem : str
        The stop's reason; why it holds; the last rejected command; a divergence or a second
        sim on the domain ('' none).
    foreign : tuple of str
        The writers when more than one publishes on the command topic (commands held).
    """

    wall: float
    sim_time: float
    periods: int
    target_rate: float
    lockstep: bool = False
    paused: bool = False
    diverged: bool = False
    stopped: bool = False
    holding: bool = False
    active: str = ''
    stops: int = 0
    overruns: int = 0
    watchdog_holds: int = 0
    rejected: int = 0
    ignored: int = 0
    stale: int = 0
    latency: tuple = (math.nan, math.nan, math.nan, 0.0)
    stop_text: str = ''
    hold_reason: str = ''
    last_rejection: str = ''
    problem: str = ''
    foreign: tuple = ()


def _delta(now, before, attr):
    return 0 if before is None else max(0, getattr(now, attr) - getattr(before, attr))


def sim_checks(now, before=None, node='sim', hardware_id=''):
    """The sim's three checks: ``'<node>: loop'``, ``'<node>: commands'``, ``'<node>: safety'``.

    Parameters
    ----------
    now : SimSnapshot
    before : SimSnapshot, optional
        The previous period's snapshot (None at the first: no rates, no deltas).
    node : str
        The node's name.
    hardware_id : str
        The robot's name.

    Returns
    -------
    list of Check
    """
    dt = math.nan if before is None else now.wall - before.wall
    periods = _delta(now, before, 'periods')
    rate = periods / dt if dt > 0.0 else math.nan
    rtf = (now.sim_time - before.sim_time) / dt if dt > 0.0 else math.nan

    # loop
    problems = []
    if now.diverged or now.problem:
        problems.append((ERROR, now.problem or 'diverged'))
    overruns = _delta(now, before, 'overruns')
    if overruns:
        problems.append((WARN, f'{overruns} overrun(s) in the last {dt:.2g} s: the loop fell '
                               f'more than max_catch_up behind wall time'))
    judged = not (now.lockstep or now.paused or before is None or before.paused)
    if judged and rate < RATE_FRACTION * now.target_rate:
        problems.append((WARN, f'loop rate {rate:.1f} Hz is below {100 * RATE_FRACTION:.0f} % '
                               f'of state_rate {now.target_rate:g} Hz'))
    mode = 'lockstep' if now.lockstep else 'real time'
    ok = ('paused' if now.paused else
          f'{mode}: {rate:.1f} Hz (real-time factor {rtf:.2f})' if math.isfinite(rate) else
          f'{mode}: starting')
    level, message = _decide(problems, ok)
    loop = Check(f'{node}: loop', level, message, hardware_id, (
        ('mode', mode), ('paused', str(now.paused)), ('target rate (Hz)', _num(now.target_rate)),
        ('achieved rate (Hz)', _num(rate)), ('real-time factor', _num(rtf)),
        ('sim time (s)', f'{now.sim_time:.6f}'), ('periods', str(now.periods)),
        ('overruns', str(now.overruns))))

    # commands
    problems = []
    rejected = _delta(now, before, 'rejected')
    if rejected:
        problems.append((WARN, f'{rejected} rejected command(s) in the last period: '
                               f'{now.last_rejection}'))
    holds = _delta(now, before, 'watchdog_holds')
    watchdog = now.holding and now.hold_reason.startswith('watchdog')
    if holds or (watchdog and not (now.paused or now.stopped)):
        problems.append((WARN, f'{holds} watchdog safe hold(s) in the last period'
                               + (f'; {now.hold_reason}' if watchdog else '')))
    if now.foreign:
        problems.append((WARN, f'commands held: {len(now.foreign)} publishers on the command '
                               f'topic ({", ".join(now.foreign)})'))
    if now.stopped:
        ok = 'protective stop: no command is applied'
    elif not now.active:
        ok = 'no active controller: the sim holds the arm'
    elif now.holding:
        ok = f'safe hold: {now.hold_reason}'
    else:
        ok = f"commands from '{now.active}'"
    level, message = _decide(problems, ok)
    p50, p99, worst, in_time = now.latency
    commands = Check(f'{node}: commands', level, message, hardware_id, (
        ('active controller', now.active), ('holding', str(now.holding)),
        ('hold reason', now.hold_reason if now.holding else ''),
        ('latency p50 (ms)', _ms(p50)), ('latency p99 (ms)', _ms(p99)),
        ('latency max (ms)', _ms(worst)), ('commands in time', f'{in_time:.3f}'),
        ('rejected commands', str(now.rejected)), ('ignored commands', str(now.ignored)),
        ('stale commands', str(now.stale)), ('watchdog holds', str(now.watchdog_holds)),
        ('last rejection', now.last_rejection)))

    # safety
    problems = []
    if now.stopped:
        problems.append((ERROR, f'protective stop: {now.stop_text}' if now.stop_text
                         else 'protective stop'))
    elif now.diverged:
        problems.append((ERROR, 'diverged: /sim/reset clears it'))
    stops = _delta(now, before, 'stops')
    if stops and not now.stopped:
        problems.append((WARN, f'{stops} protective stop(s) in the last period (cleared)'))
    level, message = _decide(problems, 'no protective stop')
    safety = Check(f'{node}: safety', level, message, hardware_id, (
        ('protective stop', str(now.stopped)), ('protective stops', str(now.stops)),
        ('stop reason', now.stop_text if now.stopped else '')))
    return [loop, commands, safety]


# ---------------------------------------------------------------- controllers

@dataclass(frozen=True)
class ControllerSnapshot:
    """A controller's counters at one moment (``ControllerNode.health``).

    Attributes
    ----------
    wall : float
        Monotonic clock, s.
    active, commanding : bool
        Its ``active`` parameter; the sim applies its commands.
    law, command_mode : str
    answered : int
        States answered (commands sent) since start-up.
    loop_rate : float
        Cycles per second of state time over the cycle's last window, Hz.
    nominal_rate : float
        The sim's state rate, Hz.
    sim_paused, sim_stopped, sim_lockstep : bool
        From the sim's status: paused; a protective stop is latched; lockstep (the sim
        waits for each answer, so a slow cycle slows the sim down and loses no state: the
        cycle time is not judged).
    compute : tuple of float
        ``(count, median, max)`` of this period's cycle compute times (s, wall clock).
    rejected : int
        Inputs rejected since start-up (joint states, references, wrenches).
    holds : int
        Holds since start-up: stale references and missing wrenches.
    holding : str
        Why the controller holds now ('' it does not).
    last_rejection, last_refusal : str
        The last rejected input; why the last activation was refused.
    """

    wall: float
    active: bool
    commanding: bool
    law: str = ''
    command_mode: str = ''
    answered: int = 0
    loop_rate: float = 0.0
    nominal_rate: float = 1000.0
    sim_paused: bool = False
    sim_stopped: bool = False
    sim_lockstep: bool = False
    compute: tuple = (0, math.nan, math.nan)
    rejected: int = 0
    holds: int = 0
    holding: str = ''
    last_rejection: str = ''
    last_refusal: str = ''


def controller_checks(now, before=None, node='controller', hardware_id=''):
    """A controller's check ``'<node>: control'``.

    Parameters
    ----------
    now : ControllerSnapshot
    before : ControllerSnapshot, optional
        The previous period's (None at the first: no deltas).
    node, hardware_id : str
        The node's name; the robot's name.

    Returns
    -------
    list of Check
    """
    problems = []
    running = now.active or now.commanding
    if now.sim_stopped and running:
        problems.append((ERROR, 'protective stop: the sim applies no command (/sim/recover '
                                'at rest, or /sim/reset)'))
    rejected = _delta(now, before, 'rejected')
    if rejected:
        problems.append((WARN, f'{rejected} rejected input(s) in the last period: '
                               f'{now.last_rejection}'))
    holds = _delta(now, before, 'holds')
    if holds or now.holding:
        problems.append((WARN, f'{holds} hold(s) in the last period'
                               + (f'; holding: {now.holding}' if now.holding else '')))
    answered = _delta(now, before, 'answered')
    count, median, worst = now.compute
    period = 1.0 / now.nominal_rate if now.nominal_rate > 0.0 else math.nan
    live = now.commanding and before is not None and before.commanding
    if live and not (now.sim_paused or now.sim_stopped):
        if answered == 0:
            problems.append((WARN, 'no state answered in the last period (is the sim '
                                   'publishing /joint_states?)'))
        elif answered >= 2 and now.loop_rate < RATE_FRACTION * now.nominal_rate:
            problems.append((WARN, f'answers {now.loop_rate:.1f} states per s of sim time, '
                                   f'below {100 * RATE_FRACTION:.0f} % of the sim\'s '
                                   f'{now.nominal_rate:g} Hz (states dropped)'))
        if count and median > period and not now.sim_lockstep:
            problems.append((WARN, f'a cycle takes {1e3 * median:.3f} ms (median), longer '
                                   f'than a state period ({1e3 * period:.3f} ms)'))
    if now.commanding:
        ok = f'active: {now.law} ({now.command_mode}) at {now.loop_rate:.1f} Hz'
    elif now.active:
        ok = 'activating'
    else:
        ok = 'inactive' + (f' (last activation refused: {now.last_refusal})'
                           if now.last_refusal else '')
    level, message = _decide(problems, ok)
    return [Check(f'{node}: control', level, message, hardware_id, (
        ('active', str(now.commanding)), ('law', now.law), ('command mode', now.command_mode),
        ('loop rate (Hz)', _num(now.loop_rate)), ('nominal rate (Hz)', _num(now.nominal_rate)),
        ('states answered', str(now.answered)),
        ('cycle time median (ms)', _ms(median)), ('cycle time max (ms)', _ms(worst)),
        ('rejected inputs', str(now.rejected)), ('holds', str(now.holds)),
        ('protective stop', str(now.sim_stopped)), ('last rejection', now.last_rejection)))]
