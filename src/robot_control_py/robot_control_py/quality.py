"""How far a run's numbers can be trusted: recording completeness, real time, warnings.

Pure Python + numpy (works on :class:`~robot_control_py.recording.RunData` arrays and plain
numbers), used by the launcher's report, the plots and the benchmarks:

* :func:`state_count`: the /joint_states recorded in a sim-time window against the states
  the sim published there. The sim publishes exactly one state per control period and its
  clock advances only with a published state (a reset advances it by one period too), so
  the stamps lie on a grid of the period and the number of grid points in the window is
  what was published: exact, whatever the recorder saw;
* :func:`sequence_count`: any topic, from the publisher's sequence numbers (DDS numbers
  each message a writer sends), between the first and the last message received;
* :func:`largest_gap`, :func:`break_gaps`: gaps in a time series, and the NaN rows that
  make a plotted line break at them instead of bridging them;
* :func:`realtime_verdict`: whether a real-time run kept real time (the sim's
  ``commands_in_time``, safe holds, overruns), with the likely cause and what to do;
* :func:`warning_summary`: the WARN and ERROR lines of the nodes' logs, counted per message.
"""

from dataclasses import asdict, dataclass
import math
import os
import re

import numpy as np

#: Fraction of commands in time below which a real-time run is reported as not real time.
IN_TIME_MIN = 0.9
#: A gap is a spacing above this many nominal periods.
GAP_FACTOR = 1.5


@dataclass
class StreamCount:
    """Messages of one topic recorded against those published.

    Attributes
    ----------
    topic : str
    recorded : int
    expected : int
        Published in the window (``recorded`` when unknown, see ``exact``).
    largest_gap : float
        Longest time between two consecutive recorded messages (or a window edge), s;
        NaN when not known.
    exact : bool
        Whether ``expected`` is a count of what was published (False: one of several
        publishers, or no sequence numbers).
    how : str
        'stamps' (the period grid), 'sequence' (publisher sequence numbers) or ''.
    """

    topic: str
    recorded: int
    expected: int
    largest_gap: float = math.nan
    exact: bool = True
    how: str = ''

    @property
    def missing(self):
        """Messages published and not recorded (0 when not known)."""
        return max(self.expected - self.recorded, 0) if self.exact else 0

    @property
    def fraction(self):
        """recorded / expected (1.0 for an empty or inexact count)."""
        return self.recorded / self.expected if self.exact and self.expected else 1.0

    @property
    def complete(self):
        return self.missing == 0

    def line(self):
        """``recording: 9,431 of 9,500 /joint_states (99.3 %), largest gap 12 ms``."""
        gap = ('' if not math.isfinite(self.largest_gap)
               else f', largest gap {1e3 * self.largest_gap:.0f} ms')
        if not self.exact:
            return f'recording: {self.recorded:,} {self.topic} (not countable){gap}'
        return (f'recording: {self.recorded:,} of {self.expected:,} {self.topic} '
                f'({100.0 * self.fraction:.1f} %){gap}')

    def to_dict(self):
        d = asdict(self)
        d.update(missing=self.missing, fraction=self.fraction)
        return d


def _unique_in(t, t0, t1):
    t = np.unique(np.asarray(t, dtype=float))
    return t[(t >= t0) & (t <= t1)]


def largest_gap(t, t0=None, t1=None):
    """Longest spacing of the sorted times ``t`` (s), the window edges ``t0`` / ``t1``
    included when given; NaN with fewer than two points to compare."""
    t = np.unique(np.asarray(t, dtype=float))
    edges = [x for x in (t0,) if x is not None] + list(t) + [x for x in (t1,) if x is not None]
    if len(edges) < 2:
        return math.nan
    return float(np.max(np.diff(np.asarray(edges, dtype=float))))


def state_count(t, period, t0=-math.inf, t1=math.inf, topic='/joint_states'):
    """/joint_states recorded in the sim-time window ``[t0, t1]`` against those published.

    Parameters
    ----------
    t : array_like, shape (N,)
        Recorded state stamps, s (duplicates, e.g. a lockstep state said again, count once).
    period : float
        The sim's control period, s (``1 / target_rate``).
    t0, t1 : float
        Window, s of sim time; infinite edges: from the first to the last recorded state.

    Returns
    -------
    StreamCount
        ``expected`` = grid points ``t_first + k period`` in the window; ``largest_gap``
        includes the window edges (a tail that was never recorded is a gap).
    """
    if not period > 0.0:
        raise ValueError(f'the period must be positive, got {period}')
    tol = 1e-6 * period             # window edges on a state's stamp count it in
    u = _unique_in(t, t0 - tol, t1 + tol)
    if u.size == 0:
        expected = (int(math.floor((t1 - t0) / period + 1e-6)) + 1
                    if math.isfinite(t0) and math.isfinite(t1) and t1 >= t0 else 0)
        return StreamCount(topic, 0, expected, math.nan, True, 'stamps')
    origin = u[0]
    a = origin if not math.isfinite(t0) else t0
    b = u[-1] if not math.isfinite(t1) else t1
    k0 = math.ceil((a - origin) / period - 1e-6)
    k1 = math.floor((b - origin) / period + 1e-6)
    gap = largest_gap(u, a, b)
    return StreamCount(topic, int(u.size), max(k1 - k0 + 1, int(u.size)), gap, True, 'stamps')


def sequence_count(topic, track, t=None):
    """Messages of ``topic`` recorded against those its publisher sent, from a
    :class:`~robot_control_py.recording.SequenceTrack` (or a dict with ``first``,
    ``last``, ``count``, ``backwards``); ``t``: their stamps for the largest gap."""
    get = (track.get if isinstance(track, dict) else lambda k: getattr(track, k))
    first, last, count, backwards = (get('first'), get('last'), get('count'),
                                     get('backwards'))
    gap = largest_gap(t) if t is not None else math.nan
    if not count or first is None:
        return StreamCount(topic, 0, 0, gap, True, 'sequence')
    exact = backwards == 0
    return StreamCount(topic, int(count), int(last - first + 1) if exact else int(count), gap,
                       exact, 'sequence')


def break_gaps(t, *columns, max_gap):
    """Insert a NaN row in every gap longer than ``max_gap`` so that a plotted line breaks.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sorted times, s.
    *columns : ndarray, shape (N,) or (N, m)
        Signals sampled at ``t``.
    max_gap : float
        s.

    Returns
    -------
    tuple of ndarray
        ``(t', columns'...)``: each gap gets one row at its midpoint, NaN in every column.
    """
    t = np.asarray(t, dtype=float)
    at = np.where(np.diff(t) > max_gap)[0] + 1 if t.size > 1 else np.zeros(0, int)
    if at.size == 0:
        return (t,) + tuple(np.asarray(c) for c in columns)
    mid = 0.5 * (t[at - 1] + t[at])
    out = [np.insert(t, at, mid)]
    for c in columns:
        c = np.asarray(c, dtype=float)
        out.append(np.insert(c, at, np.nan, axis=0))
    return tuple(out)


def zoh_steps(t, y, t_end=None):
    """Staircase of a zero-order hold: each value held until the next sample (or ``t_end``).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sorted sample times, s.
    y : ndarray, shape (N,) or (N, m)
    t_end : float, optional
        Where the last value ends (default: at its own sample time).

    Returns
    -------
    (ndarray, ndarray)
        ``x`` of shape (2N,) and ``y`` of shape (2N,) or (2N, m): the points
        ``(t_k, y_k), (t_{k+1}, y_k)``, a line through which is the held signal.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.size == 0:
        return t, y
    ends = np.append(t[1:], t[-1] if t_end is None else max(float(t_end), t[-1]))
    x = np.empty(2 * t.size)
    x[0::2], x[1::2] = t, ends
    return x, np.repeat(y, 2, axis=0)


def nominal_period(data):
    """The sim's control period (s): from /sim/status ``target_rate``, else the median state
    spacing; NaN without either."""
    rate = np.asarray(data.status.get('target_rate', []), dtype=float)
    rate = rate[np.isfinite(rate) & (rate > 0)]
    if rate.size:
        return 1.0 / float(np.median(rate))
    u = np.unique(data.t)
    return float(np.median(np.diff(u))) if u.size > 1 else math.nan


def recording_counts(data, sequence=None, t0=-math.inf, t1=math.inf):
    """Completeness of a run's recording: /joint_states in ``[t0, t1]`` by stamps, every
    other topic with sequence numbers by them (whole recording).

    Parameters
    ----------
    data : RunData
    sequence : dict, optional
        topic -> SequenceTrack (or its dict), see :attr:`Recorder.sequence`.
    t0, t1 : float
        Window of the states count, s of sim time.

    Returns
    -------
    list of StreamCount
        /joint_states first, then the topics in name order.
    """
    out = []
    period = nominal_period(data)
    if data.t.size and math.isfinite(period):
        out.append(state_count(data.t, period, t0, t1))
    stamps = {'/ft_sensor/wrench': data.wrench_t, '/joint_reference': data.ref_t,
              '/task_reference': data.task_t}
    for name, c in data.controllers.items():
        stamps[f'/{name}/controller_state'] = c['t']
    for topic, track in sorted((sequence or {}).items()):
        if topic == '/joint_states':
            continue
        count = sequence_count(topic, track, stamps.get(topic))
        if count.recorded:
            out.append(count)
    return out


# ---------------------------------------------------------------- real time

@dataclass
class RealTime:
    """How a run kept real time (see :func:`realtime_verdict`).

    Attributes
    ----------
    in_time : float
        Mean of the sim's ``commands_in_time`` over the window (NaN: not reported).
    holds : int
        Safe holds entered in the window.
    hold_time : float
        s of sim time spent in safe holds in the window.
    overruns : int
        Times the sim fell too far behind to catch up, in the window.
    latency_p99 : float
        Largest of the windows' 99th percentile state-to-command latency, s.
    protective_stops : int
        Protective stops latched in the window.
    ok : bool
        Whether the run kept real time (in time >= ``IN_TIME_MIN``, no hold, no stop).
    lines : list of str
        What to tell the user (empty when ok).
    """

    in_time: float = math.nan
    holds: int = 0
    hold_time: float = 0.0
    overruns: int = 0
    latency_p99: float = math.nan
    protective_stops: int = 0
    ok: bool = True
    lines: tuple = ()


def _counter_delta(v):
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return int(v[-1] - v[0]) if v.size > 1 else 0


def realtime_verdict(status_t, status, t0=-math.inf, t1=math.inf, lockstep=False,
                     load=None):
    """Did a run keep real time? From the /sim/status samples of the window ``[t0, t1]``.

    Parameters
    ----------
    status_t : ndarray, shape (S,)
        Sim time of each status, s.
    status : dict
        Field -> ndarray (S,) (:attr:`RunData.status`): ``commands_in_time``, ``holding``,
        ``overruns``, ``latency_p99``, ``protective_stops`` are used.
    t0, t1 : float
        Window, s of sim time.
    lockstep : bool
        A lockstep run has no real time to keep: only holds and stops are reported.
    load : (float, int), optional
        (load average, CPU count) of the machine, quoted in the likely cause.

    Returns
    -------
    RealTime
    """
    t = np.asarray(status_t, dtype=float)
    k = (t >= t0) & (t <= t1)
    get = (lambda name, fill: np.asarray(status.get(name, np.full(t.size, fill)))[k])
    in_time = get('commands_in_time', np.nan).astype(float)
    in_time = in_time[np.isfinite(in_time)]
    holding = get('holding', False).astype(bool)
    ts = t[k]
    # a hold counts from the status that says it (the sim publishes on every change); one
    # the window starts in and leaves is the wait for the first command, not a stale stream
    if not holding.all():
        holding[:int(np.argmin(holding))] = False
    starts = int(np.sum(holding[1:] & ~holding[:-1])) + int(holding[:1].sum())
    last = t1 if math.isfinite(t1) else (ts[-1] if ts.size else 0.0)
    ends = np.append(ts[1:], last) if ts.size else ts
    hold_time = float(np.sum((ends - ts)[holding])) if ts.size else 0.0
    p99 = get('latency_p99', np.nan).astype(float)
    p99 = p99[np.isfinite(p99)]
    rt = RealTime(in_time=float(np.mean(in_time)) if in_time.size else math.nan,
                  holds=starts, hold_time=hold_time,
                  overruns=_counter_delta(get('overruns', np.nan)),
                  latency_p99=float(np.max(p99)) if p99.size else math.nan,
                  protective_stops=_counter_delta(get('protective_stops', np.nan)))
    problems = []
    if not lockstep and math.isfinite(rt.in_time) and rt.in_time < IN_TIME_MIN:
        problems.append(f'{100 * rt.in_time:.0f} % of the commands in time (below '
                        f'{100 * IN_TIME_MIN:.0f} %)')
    if rt.holds:
        problems.append(f'{rt.holds} safe hold(s), {rt.hold_time:.2f} s of sim time holding')
    if rt.protective_stops:
        problems.append(f'{rt.protective_stops} protective stop(s)')
    if not problems:
        return rt
    rt.ok = False
    facts = []
    if math.isfinite(rt.latency_p99):
        facts.append(f'state-to-command latency p99 up to {1e3 * rt.latency_p99:.0f} ms')
    if rt.overruns:
        facts.append(f'{rt.overruns} overrun(s) of the sim itself')
    head = ('lockstep: ' if lockstep else 'real time NOT kept: ') + ', '.join(problems)
    lines = [head + (f' ({", ".join(facts)})' if facts else '') + '.']
    if not lockstep:
        busy = (f' (load average {load[0]:.1f} on {load[1]} cores)' if load else '')
        lines.append('likely cause: the controllers answered late because the machine is '
                     f'busy{busy}; the sim then held the arm (watchdog) and the results '
                     'describe the machine more than the controller.')
        lines.append('for results that do not depend on the load, run with --lockstep.')
    else:
        lines.append('likely cause: the controller stopped answering or its commands were '
                     'refused; see logs/.')
    rt.lines = tuple(lines)
    return rt


def machine_load():
    """(1-minute load average, CPU count), or None where the OS does not say."""
    try:
        return os.getloadavg()[0], os.cpu_count() or 1
    except (AttributeError, OSError):
        return None


# ---------------------------------------------------------------- warnings

_LOG_LINE = re.compile(r'^\[(WARN|ERROR|FATAL)\]\s+\[[0-9.]+\]\s+\[([^\]]+)\]:\s*(.*)$')
_NUMBER = re.compile(r'(?<![A-Za-z_])[-+]?\d+(\.\d+)?(e[-+]?\d+)?')


def warning_summary(lines, limit=8):
    """Count the WARN / ERROR lines of ROS log output per node and message.

    Numbers in a message are replaced by ``#`` (a timestamp or a value does not make a
    message new); the first text seen of each is kept as the example.

    Parameters
    ----------
    lines : iterable of str
        Log lines (``[WARN] [stamp] [node]: message``; others are ignored).
    limit : int
        Entries returned, most frequent first.

    Returns
    -------
    list of (int, str, str, str)
        ``(count, level, node, example message)``.
    """
    counts = {}
    for line in lines:
        m = _LOG_LINE.match(line.strip())
        if not m:
            continue
        level, node, text = m.groups()
        key = (level, node, _NUMBER.sub('#', text))
        if key in counts:
            counts[key][0] += 1
        else:
            counts[key] = [1, text]
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1][0], kv[0]))
    return [(n, level, node, text) for (level, node, _), (n, text) in ranked[:limit]]


def summary_lines(entries, width=160):
    """``3 x WARN sim: safe hold: ...`` per entry of :func:`warning_summary`."""
    out = []
    for n, level, node, text in entries:
        line = f'{n} x {level} {node}: {text}'
        out.append(line if len(line) <= width else line[:width - 3] + '...')
    return out
