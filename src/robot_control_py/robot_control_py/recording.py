"""Recording of a run: every topic into an MCAP file, plus in-memory arrays for the results.

Three layers, usable separately:

* :func:`message_definition` builds the ROS 2 concatenated message definition of a type
  (``ros2msg`` schema encoding, the format rosbag2 writes) from the installed
  ``share/<pkg>/msg/*.msg`` files, dependencies included, so that
  ``mcap_ros2.reader.read_ros2_messages`` (and Foxglove) can decode the file.
* :class:`McapRecording` writes already serialized CDR messages (``raw=True`` subscriptions
  or ``rclpy.serialization.serialize_message``) into an MCAP file with the ``ros2`` profile.
* :class:`RunLog` keeps the signals the results table and the plots need (joint states,
  references, wrench, controller states, active controller) as plain lists, and
  :meth:`RunLog.data` turns them into a :class:`RunData` of numpy arrays.

:class:`Recorder` is the rclpy glue: attached to any node it discovers the topics in the graph
(like ``ros2 bag record -a``), subscribes to each with a QoS adapted to its publishers, writes
every message to the MCAP file and feeds the :class:`RunLog`. rclpy is imported only by
:class:`Recorder`, so the rest of this module is pure Python + numpy.

Time base: every sample gets the sim time (s) from its ``header.stamp`` when the stamp is
sim time, else the latest sim time seen on /clock or /joint_states when it was received.
"""

from dataclasses import dataclass, field
import importlib
import os
import re
import sys
import threading
import time
from typing import Dict, List, Optional

import numpy as np

from . import names
from .conversions import (cdr_stamp, quaternion_vector, spatial_vector, stamp_seconds,
                          wrench_vector, xyz)

_PRIMITIVES = {'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
               'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'}
_SEPARATOR = '=' * 80
#: Header stamps above this many seconds are wall-clock (epoch) stamps, not sim time.
WALL_STAMP_THRESHOLD = 1.0e8


# ---------------------------------------------------------------- message definitions

def split_type(type_name):
    """Split ``pkg/msg/Type`` (or ``pkg/Type``) into ``(pkg, 'msg', Type)``.

    Raises
    ------
    ValueError
        If the name is not of that form.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"message type must look like 'pkg/msg/Type', got {type_name!r}")
    return tuple(parts)


def interface_prefixes():
    """Install prefixes searched for ``share/<pkg>/msg/*.msg``: AMENT_PREFIX_PATH, then sys.prefix.

    Returns
    -------
    list of str
    """
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for p in (sys.prefix, os.path.dirname(os.path.dirname(os.path.abspath(sys.executable)))):
        if p not in prefixes:
            prefixes.append(p)
    return prefixes


def find_interface_file(type_name, prefixes=None):
    """Path of the ``.msg`` file of ``type_name`` in the first prefix that has it.

    Raises
    ------
    FileNotFoundError
        Naming the prefixes searched.
    """
    pkg, kind, typ = split_type(type_name)
    prefixes = interface_prefixes() if prefixes is None else prefixes
    for prefix in prefixes:
        path = os.path.join(prefix, 'share', pkg, kind, typ + '.msg')
        if os.path.isfile(path):
            return path
    raise FileNotFoundError(
        f'no {pkg}/{kind}/{typ}.msg under share/ of {prefixes}; is {pkg} installed '
        f'(scripts/setup.sh)?')


def _field_types(text, pkg):
    """Non-primitive field types of a .msg text, as ``pkg/Type``, in order of appearance."""
    found = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in parts[1]:
            continue            # constants are primitive
        base = re.sub(r'\[.*\]$', '', parts[0])
        base = re.sub(r'<=\d+$', '', base)
        if base in _PRIMITIVES:
            continue
        if base == 'Header':    # ROS 1 shorthand, still understood by the parsers
            base = 'std_msgs/Header'
        if '/' not in base:
            base = f'{pkg}/{base}'
        bpkg, _, btyp = split_type(base)
        found.append(f'{bpkg}/{btyp}')
    return found


def message_definition(type_name, prefixes=None):
    """ROS 2 concatenated message definition of ``type_name`` (schema encoding ``ros2msg``).

    The main definition comes first, then every dependency once, each after a line of 80
    ``=`` and a line ``MSG: pkg/Type``, as rosbag2 writes it.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type``, e.g. ``sensor_msgs/msg/JointState``.
    prefixes : list of str, optional
        Install prefixes to search (default :func:`interface_prefixes`).

    Returns
    -------
    str
    """
    pkg, _, typ = split_type(type_name)
    main = open(find_interface_file(type_name, prefixes)).read()
    parts, seen = [main.strip()], {f'{pkg}/{typ}'}
    todo = _field_types(main, pkg)
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = open(find_interface_file(dep, prefixes)).read()
        parts.append(f'{_SEPARATOR}\nMSG: {dep}\n{text.strip()}')
        todo.extend(_field_types(text, dep.split('/')[0]))
    return '\n'.join(parts) + '\n'


def message_class(type_name):
    """Import and return the Python class of ``pkg/msg/Type``."""
    pkg, kind, typ = split_type(type_name)
    return getattr(importlib.import_module(f'{pkg}.{kind}'), typ)


# ---------------------------------------------------------------- MCAP writer

class McapRecording:
    """MCAP file of serialized ROS 2 messages (profile ``ros2``, encoding ``cdr``).

    Thread-safe: :meth:`write` may be called from executor threads.

    Parameters
    ----------
    path : str
        File to create.
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    prefixes : list of str, optional
        Where to look for the .msg files (see :func:`message_definition`).
    """

    def __init__(self, path, compression='zstd', prefixes=None):
        from mcap.writer import CompressionType, Writer
        self.path = path
        self._prefixes = prefixes
        self._file = open(path, 'wb')
        self._writer = Writer(self._file, compression=getattr(CompressionType,
                                                              compression.upper()))
        self._writer.start(profile='ros2', library='robot_control_py.recording')
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._lock = threading.Lock()
        self.counts: Dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic, type_name):
        """Register a channel for ``topic`` (once); returns its channel id."""
        with self._lock:
            if topic in self._channels:
                return self._channels[topic]
            schema = self._schemas.get(type_name)
            if schema is None:
                text = message_definition(type_name, self._prefixes)
                schema = self._writer.register_schema(type_name, 'ros2msg', text.encode())
                self._schemas[type_name] = schema
            cid = self._writer.register_channel(topic, 'cdr', schema)
            self._channels[topic] = cid
            self.counts[topic] = 0
            return cid

    def write(self, topic, data, log_time_ns=None, publish_time_ns=None):
        """Write one serialized message on a registered topic.

        Parameters
        ----------
        topic : str
        data : bytes
            CDR-serialized message.
        log_time_ns, publish_time_ns : int, optional
            Receive and publish times, ns since the epoch (default: now).
        """
        log_time_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        publish_time_ns = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            if self.closed:
                return
            seq = self.counts[topic]
            self._writer.add_message(self._channels[topic], log_time=log_time_ns, data=data,
                                     publish_time=publish_time_ns, sequence=seq)
            self.counts[topic] = seq + 1

    def add_metadata(self, name, data):
        """Add a metadata record (``dict`` of str to str), e.g. the run's settings."""
        with self._lock:
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def close(self):
        """Finish the file (summary and index); later writes are ignored."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._writer.finish()
            self._file.close()


# ---------------------------------------------------------------- in-memory run log

@dataclass
class RunData:
    """Arrays of one run, sim time in s (see :meth:`RunLog.data`).

    Every ``*_t`` array has shape ``(N,)``; the matching signals have ``N`` rows. Empty
    signals have ``N = 0``.

    Attributes
    ----------
    joint_names : list of str, length n
    t, q, dq, tau : ndarray, shapes (N,), (N, n), (N, n), (N, n)
        /joint_states: rad, rad/s, N m (torque actually applied).
    ref_t, ref_q, ref_dq, ref_ddq : ndarray, shapes (M,), (M, n)...
        /joint_reference (first point of each JointTrajectory).
    task_t : ndarray, shape (K,)
    task_position : ndarray, shape (K, 3)
        /task_reference pose position, m, world frame.
    task_quaternion : ndarray, shape (K, 4)
        [x, y, z, w].
    task_twist, task_wrench : ndarray, shape (K, 6)
        [linear; angular]; the wrench is the one the EE should apply to the environment.
    task_motion_axes : ndarray of bool, shape (K, 6)
    wrench_t : ndarray, shape (W,)
    wrench : ndarray, shape (W, 6)
        /ft_sensor/wrench [force; torque], N and N m, in ``wrench_frame``.
    controllers : dict
        controller name -> dict of arrays from its ControllerState: ``t``, ``active``
        (bool), ``error``, ``reference``, ``feedback``, ``command`` (rows padded with NaN
        to the widest), ``error_rms``, ``error_max``, ``saturation_fraction``,
        ``loop_rate``, ``cycles``; plus ``axis_names``, ``joint_names``, ``law``.
    active_events : list of (float, str)
        (sim time, controller name) each time the active controller changed ('' = none).
    status_t, status_rtf, status_rate : ndarray, shape (S,)
        /sim/status: sim time, real-time factor, achieved step rate (Hz).
    status : dict
        More /sim/status fields, each an ndarray of shape (S,) matching ``status_t``:
        ``commands_in_time`` (fraction), ``holding`` (bool), ``overruns``, ``steps``,
        ``rejected_commands``, ``stale_commands``, ``protective_stops`` (counts),
        ``latency_p99`` (s), ``lockstep`` (bool), ``target_rate`` (Hz).
    events : list of (float, str)
        Launcher events (sim time, text), e.g. switches and pushes it requested.
    """

    joint_names: List[str] = field(default_factory=list)
    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    dq: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    ref_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ref_q: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    ref_dq: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    ref_ddq: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    task_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    task_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    task_quaternion: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    task_twist: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    task_wrench: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    task_motion_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 6), bool))
    wrench_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    wrench_frame: str = ''
    controllers: Dict[str, dict] = field(default_factory=dict)
    active_events: list = field(default_factory=list)
    status_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status_rtf: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status_rate: np.ndarray = field(default_factory=lambda: np.zeros(0))
    status: Dict[str, np.ndarray] = field(default_factory=dict)
    events: list = field(default_factory=list)


def clip(data, t0=-np.inf, t1=np.inf):
    """A copy of ``data`` with every signal restricted to sim times in ``[t0, t1]``."""
    import copy
    d = copy.copy(data)

    def keep(t):
        return (t >= t0) & (t <= t1)

    k = keep(data.t)
    d.t, d.q, d.dq, d.tau = data.t[k], data.q[k], data.dq[k], data.tau[k]
    k = keep(data.ref_t)
    d.ref_t, d.ref_q, d.ref_dq, d.ref_ddq = (data.ref_t[k], data.ref_q[k], data.ref_dq[k],
                                             data.ref_ddq[k])
    k = keep(data.task_t)
    for name in ('task_t', 'task_position', 'task_quaternion', 'task_twist', 'task_wrench',
                 'task_motion_axes'):
        setattr(d, name, getattr(data, name)[k])
    k = keep(data.wrench_t)
    d.wrench_t, d.wrench = data.wrench_t[k], data.wrench[k]
    k = keep(data.status_t)
    d.status_t, d.status_rtf, d.status_rate = (data.status_t[k], data.status_rtf[k],
                                               data.status_rate[k])
    d.status = {key: v[k] for key, v in data.status.items()}
    d.controllers = {}
    for name, c in data.controllers.items():
        k = keep(c['t'])
        d.controllers[name] = {key: (v[k] if isinstance(v, np.ndarray) else v)
                               for key, v in c.items()}
    return d


def _matrix(rows, width=None):
    """Stack lists of floats into (N, width), padding short rows with NaN."""
    if width is None:
        width = max((len(r) for r in rows), default=0)
    out = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        k = min(len(r), width)
        out[i, :k] = r[:k]
    return out


def _sorted(t, *columns):
    """Sort samples by time and drop repeated stamps (keep the last)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return (t,) + tuple(np.asarray(c) for c in columns)
    order = np.argsort(t, kind='stable')
    t = t[order]
    keep = np.append(np.diff(t) > 0, True)
    return (t[keep],) + tuple(np.asarray(c)[order][keep] for c in columns)


#: /sim/status fields kept in :attr:`RunData.status` (name -> numpy dtype).
STATUS_FIELDS = {'commands_in_time': float, 'holding': bool, 'overruns': np.int64,
                 'steps': np.int64, 'rejected_commands': np.int64,
                 'stale_commands': np.int64, 'protective_stops': np.int64,
                 'latency_p99': float, 'lockstep': bool, 'target_rate': float}
#: s (wall clock) between two decodes of one controller's state for the live display.
LIVE_DECODE_PERIOD = 0.2


def starts_with_stamp(cls):
    """Whether messages of ``cls`` start with a stamp (a Header or a Time field), which
    :func:`conversions.cdr_stamp` reads."""
    try:
        first = next(iter(cls.get_fields_and_field_types().values()), '')
    except AttributeError:
        return False
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


class RunLog:
    """Signals of a run, appended from message callbacks (cheap), read as :class:`RunData`.

    The ``on_*`` methods take deserialized messages; the ``add_*`` methods take plain
    numbers (used by the ``on_*`` methods, and by tests). :meth:`add_raw` takes a
    serialized message and keeps the bytes: the sim time it advances, the sim status and
    the active controller are read at once (the live values of the launcher), the rest is
    deserialised by :meth:`data`, after the run, so that a callback costs microseconds.

    Attributes
    ----------
    sim_time : float
        Latest sim time seen (s), from /clock, /joint_states or /sim/status.
    latest : dict
        Latest value per signal for a live display: ``'error'`` (controller -> error norm),
        ``'rtf'``, ``'active'``, ``'status'`` (the last SimStatus).
    """

    def __init__(self):
        self._lock = threading.Lock()
        self.sim_time = 0.0
        self.joint_names = []
        self._js = ([], [], [], [])
        self._ref = ([], [], [], [])
        self._task = ([], [], [], [], [], [])
        self._wrench = ([], [])
        self.wrench_frame = ''
        self._ctrl: Dict[str, dict] = {}
        self.active_events = []
        self._status = ([], [], [])
        self._status_more = {}
        self.events = []
        self.latest = {'error': {}, 'rtf': float('nan'), 'active': '', 'status': None}
        self._wall_stamped = {}
        self._pending = []          # (topic, class, bytes, sim time on arrival)
        self._raw_states = 0
        self._fallback = None
        self._live_next = {}
        self._keeps = {}            # topic -> whether the log keeps it (keeps())

    @property
    def samples(self):
        """Number of /joint_states samples so far (decoded or not)."""
        return len(self._js[0]) + self._raw_states

    @property
    def state_time(self):
        """Stamp of the latest /joint_states sample, s (-inf before the first)."""
        return max(self._js[0][-1:], default=float('-inf'))

    # -- time
    def _time(self, topic, header=None):
        """Sim time of a message: its stamp if that is sim time, else the latest sim time."""
        if header is not None:
            t = stamp_seconds(header.stamp)
            wall = self._wall_stamped.get(topic)
            if wall is None:
                wall = self._wall_stamped[topic] = t > WALL_STAMP_THRESHOLD
            if not wall and t > 0.0:
                return t
        return self.sim_time if self._fallback is None else self._fallback

    def set_sim_time(self, t):
        """Advance the latest sim time (never backwards)."""
        if t > self.sim_time:
            self.sim_time = float(t)

    def add_event(self, text, t=None):
        """Log a launcher event at sim time ``t`` (default: now)."""
        self.events.append((self.sim_time if t is None else float(t), str(text)))

    # -- plain-number adders
    def add_joint_state(self, t, names_, q, dq, tau):
        """One /joint_states sample: time s, joint names, rad, rad/s, N m."""
        with self._lock:
            if not self.joint_names:
                self.joint_names = list(names_)
            n = len(self.joint_names)
            self._js[0].append(float(t))
            for store, v in zip(self._js[1:], (q, dq, tau)):
                v = list(v)
                store.append(v if len(v) == n else [float('nan')] * n)
        self.set_sim_time(t)

    def add_joint_reference(self, t, q, dq, ddq):
        """One joint set-point: time s, rad, rad/s, rad/s^2."""
        with self._lock:
            for store, v in zip(self._ref, (float(t), list(q), list(dq), list(ddq))):
                store.append(v)

    def add_task_reference(self, t, position, quaternion, twist, wrench, motion_axes):
        """One task set-point: time s, m, [x y z w], [v; w], [f; m], 6 bools."""
        with self._lock:
            for store, v in zip(self._task, (float(t), list(position), list(quaternion),
                                             list(twist), list(wrench), list(motion_axes))):
                store.append(v)

    def add_wrench(self, t, wrench):
        """One F/T sample: time s, [fx fy fz mx my mz] in N and N m."""
        with self._lock:
            self._wrench[0].append(float(t))
            self._wrench[1].append(list(wrench))

    def add_controller_state(self, name, t, active, error, reference=(), feedback=(),
                             command=(), error_rms=np.nan, error_max=np.nan,
                             saturation_fraction=np.nan, loop_rate=np.nan, cycles=0,
                             axis_names=(), joint_names=(), law=''):
        """One ControllerState sample of controller ``name`` (see the message for units)."""
        with self._lock:
            c = self._ctrl.get(name)
            if c is None:
                c = self._ctrl[name] = {k: [] for k in (
                    't', 'active', 'error', 'reference', 'feedback', 'command', 'error_rms',
                    'error_max', 'saturation_fraction', 'loop_rate', 'cycles')}
                c['axis_names'], c['joint_names'], c['law'] = [], [], ''
            for k, v in (('t', float(t)), ('active', bool(active)), ('error', list(error)),
                         ('reference', list(reference)), ('feedback', list(feedback)),
                         ('command', list(command)), ('error_rms', float(error_rms)),
                         ('error_max', float(error_max)),
                         ('saturation_fraction', float(saturation_fraction)),
                         ('loop_rate', float(loop_rate)), ('cycles', int(cycles))):
                c[k].append(v)
            if axis_names:
                c['axis_names'] = list(axis_names)
            if joint_names:
                c['joint_names'] = list(joint_names)
            if law:
                c['law'] = str(law)
        if active:
            e = np.asarray(error, dtype=float)
            self.latest['error'][name] = float(np.linalg.norm(e)) if e.size else float('nan')

    def set_active(self, t, name):
        """Record that ``name`` ('' = none) is the active controller from sim time ``t``."""
        name = str(name)
        with self._lock:
            if not self.active_events or self.active_events[-1][1] != name:
                self.active_events.append((float(t), name))
        self.latest['active'] = name

    def add_status(self, t, rtf, rate, **fields):
        """One /sim/status sample: time s, real-time factor, achieved rate Hz, and any of
        :data:`STATUS_FIELDS` (missing ones are NaN, False or 0)."""
        with self._lock:
            for store, v in zip(self._status, (t, rtf, rate)):
                store.append(float(v))
            for key in STATUS_FIELDS:
                self._status_more.setdefault(key, []).append(fields.get(key))
        self.latest['rtf'] = float(rtf)

    # -- message handlers (deserialized messages)
    def on_clock(self, msg):
        """rosgraph_msgs/Clock."""
        self.set_sim_time(stamp_seconds(msg.clock))

    def on_joint_state(self, msg):
        """sensor_msgs/JointState."""
        self.add_joint_state(self._time(names.JOINT_STATES, msg.header), msg.name,
                             msg.position, msg.velocity, msg.effort)

    def on_joint_reference(self, msg):
        """trajectory_msgs/JointTrajectory with one point."""
        if not msg.points:
            return
        p = msg.points[0]
        n = len(p.positions)
        t = self._time(names.JOINT_REFERENCE, msg.header)
        t += stamp_seconds(p.time_from_start)
        self.add_joint_reference(t, p.positions, p.velocities if len(p.velocities) else
                                 [0.0] * n, p.accelerations if len(p.accelerations) else
                                 [0.0] * n)

    def on_task_reference(self, msg):
        """robot_interfaces_msgs/TaskReference."""
        self.add_task_reference(
            self._time(names.TASK_REFERENCE, msg.header), xyz(msg.pose.position),
            quaternion_vector(msg.pose.orientation),
            spatial_vector(msg.twist.linear, msg.twist.angular), wrench_vector(msg.wrench),
            list(msg.motion_axes))

    def on_wrench(self, msg):
        """geometry_msgs/WrenchStamped."""
        self.wrench_frame = msg.header.frame_id
        self.add_wrench(self._time(names.WRENCH, msg.header), wrench_vector(msg.wrench))

    def on_controller_state(self, msg, topic=''):
        """robot_interfaces_msgs/ControllerState."""
        name = msg.controller or topic.strip('/').split('/')[0]
        t = self._time(topic or name, msg.header)
        self.add_controller_state(
            name, t, msg.active, msg.error, msg.reference, msg.feedback, msg.command,
            msg.error_rms, msg.error_max, msg.saturation_fraction, msg.loop_rate, msg.cycles,
            msg.axis_names, msg.joint_names, msg.law)

    def on_sim_status(self, msg):
        """robot_interfaces_msgs/SimStatus."""
        self.latest['status'] = msg
        self.set_sim_time(msg.sim_time)
        self.add_status(msg.sim_time, msg.real_time_factor, msg.achieved_rate,
                        **{k: getattr(msg, k) for k in STATUS_FIELDS if hasattr(msg, k)})
        self.set_active(msg.sim_time, msg.active_controller)

    def on_active_controller(self, msg):
        """/active_controller: std_msgs/String (``data``) or any message with ``controller``."""
        name = getattr(msg, 'data', None)
        if name is None:
            name = getattr(msg, 'controller', '')
        self.set_active(self._time(names.ACTIVE_CONTROLLER, getattr(msg, 'header', None)),
                        name)

    def handler(self, topic):
        """The ``on_*`` method for a topic, or None if the log does not keep it."""
        fixed = {names.CLOCK: self.on_clock, names.JOINT_STATES: self.on_joint_state,
                 names.JOINT_REFERENCE: self.on_joint_reference,
                 names.TASK_REFERENCE: self.on_task_reference, names.WRENCH: self.on_wrench,
                 names.SIM_STATUS: self.on_sim_status,
                 names.ACTIVE_CONTROLLER: self.on_active_controller}
        if topic in fixed:
            return fixed[topic]
        if topic.endswith('/' + names.CONTROLLER_STATE.lstrip('~/')):
            return lambda msg: self.on_controller_state(msg, topic)
        return None

    # -- serialized messages
    def keeps(self, topic):
        """Whether the log keeps ``topic`` (it has a handler for it)."""
        kept = self._keeps.get(topic)
        if kept is None:
            kept = self._keeps[topic] = self.handler(topic) is not None
        return kept

    def add_raw(self, topic, data, cls, stamp=None, when=None):
        """One serialized message of ``topic`` (of class ``cls``), from a raw subscription.

        Cheap: /clock and /joint_states advance :attr:`sim_time` from their stamp bytes
        (``stamp``, s, if the caller read it already), /sim/status and /active_controller
        (rare) are handled at once, a controller's state is decoded for :attr:`latest` at
        most every ``LIVE_DECODE_PERIOD`` s; the bytes wait for :meth:`data` otherwise.
        Topics the log does not keep are ignored. ``when``: the message's sim time (s)
        should its stamp not be sim time (default: the latest sim time).
        """
        from rclpy.serialization import deserialize_message
        if topic in (names.SIM_STATUS, names.ACTIVE_CONTROLLER):
            self.handler(topic)(deserialize_message(data, cls))
            return
        if topic == names.CLOCK:
            self.set_sim_time(cdr_stamp(data) if stamp is None else stamp)
            return
        if not self.keeps(topic):
            return
        if topic == names.JOINT_STATES:
            self._raw_states += 1
            self.set_sim_time(cdr_stamp(data) if stamp is None else stamp)
        elif topic.endswith('/controller_state'):
            now = time.monotonic()
            if now >= self._live_next.get(topic, 0.0):
                self._live_next[topic] = now + LIVE_DECODE_PERIOD
                msg = deserialize_message(data, cls)
                if msg.active and len(msg.error):
                    name = msg.controller or topic.strip('/').split('/')[0]
                    self.latest['error'][name] = float(np.linalg.norm(msg.error))
        self._pending.append((topic, cls, data, self.sim_time if when is None else when))

    def decode_pending(self):
        """Deserialise the messages :meth:`add_raw` kept, in arrival order; returns how many."""
        from rclpy.serialization import deserialize_message
        with self._lock:
            pending, self._pending = self._pending, []
            self._raw_states -= sum(1 for p in pending if p[0] == names.JOINT_STATES)
        handlers = {}
        try:
            for topic, cls, data, t in pending:
                handler = handlers.get(topic)
                if handler is None:
                    handler = handlers[topic] = self.handler(topic)
                self._fallback = t
                handler(deserialize_message(data, cls))
        finally:
            self._fallback = None
        return len(pending)

    # -- reading
    def data(self):
        """Copy everything into a :class:`RunData` of numpy arrays, sorted by time
        (serialized messages are deserialised first)."""
        self.decode_pending()
        with self._lock:
            n = len(self.joint_names)
            d = RunData(joint_names=list(self.joint_names), wrench_frame=self.wrench_frame,
                        active_events=list(self.active_events), events=list(self.events))
            d.t, d.q, d.dq, d.tau = _sorted(self._js[0],
                                            *(_matrix(v, n) for v in self._js[1:]))
            m = max((len(r) for r in self._ref[1]), default=n)
            d.ref_t, d.ref_q, d.ref_dq, d.ref_ddq = _sorted(
                self._ref[0], *(_matrix(v, m) for v in self._ref[1:]))
            d.task_t, d.task_position, d.task_quaternion, d.task_twist, d.task_wrench, axes = \
                _sorted(self._task[0], _matrix(self._task[1], 3), _matrix(self._task[2], 4),
                        _matrix(self._task[3], 6), _matrix(self._task[4], 6),
                        _matrix(self._task[5], 6))
            d.task_motion_axes = np.nan_to_num(axes, nan=1.0).astype(bool)
            d.wrench_t, d.wrench = _sorted(self._wrench[0], _matrix(self._wrench[1], 6))
            more = [np.array([np.nan if v is None else v for v in self._status_more.get(
                k, [None] * len(self._status[0]))], dtype=float) for k in STATUS_FIELDS]
            d.status_t, d.status_rtf, d.status_rate, *more = _sorted(*self._status, *more)
            d.status = {k: (np.nan_to_num(v, nan=0.0).astype(dtype) if dtype is not float
                            else v) for (k, dtype), v in zip(STATUS_FIELDS.items(), more)}
            for name, c in self._ctrl.items():
                cols = _sorted(c['t'], np.array(c['active'], dtype=bool),
                               _matrix(c['error']), _matrix(c['reference']),
                               _matrix(c['feedback']), _matrix(c['command']),
                               np.array(c['error_rms']), np.array(c['error_max']),
                               np.array(c['saturation_fraction']), np.array(c['loop_rate']),
                               np.array(c['cycles'], dtype=np.int64))
                keys = ('t', 'active', 'error', 'reference', 'feedback', 'command',
                        'error_rms', 'error_max', 'saturation_fraction', 'loop_rate',
                        'cycles')
                d.controllers[name] = dict(zip(keys, cols))
                d.controllers[name].update(axis_names=list(c['axis_names']),
                                           joint_names=list(c['joint_names']),
                                           law=c['law'])
        return d


# ---------------------------------------------------------------- rclpy glue

#: Subscription history depth of the recorder: a backlog of this many messages per topic
#: waits in the DDS reader (native threads, no GIL) until the recorder's thread takes it,
#: so a recorder that falls behind under load loses nothing (100 s of a 1 kHz topic).
RECORDER_DEPTH = 100000


#: Fast DDS XML profile for a recording process: a reader may hold up to a million samples
#: (Fast DDS's default limit is 5000 per reader, whatever the history depth: a recorder
#: more than 5 s of a 1 kHz topic behind lost the rest). Only the resource limits are set;
#: the QoS (depth, reliability, durability) stays what rclpy asks for.
READER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_reader profile_name="robot_control_py_recorder" is_default_profile="true">
    <topic>
      <resourceLimitsQos>
        <max_samples>1000000</max_samples>
        <max_instances>1</max_instances>
        <max_samples_per_instance>1000000</max_samples_per_instance>
        <allocated_samples>100</allocated_samples>
      </resourceLimitsQos>
    </topic>
  </data_reader>
</profiles>
"""
PROFILE_ENV = 'FASTRTPS_DEFAULT_PROFILES_FILE'


def use_reader_profile(folder, environ=None):
    """Make this process's Fast DDS readers deep (:data:`READER_PROFILE`), before rclpy starts.

    Writes the profile into ``folder`` and points ``FASTRTPS_DEFAULT_PROFILES_FILE`` at it,
    unless that variable is set already (a user's own profile wins). Call it before the
    first node of the process is created and after the children were started (they must
    not inherit it).

    Returns
    -------
    str or None
        The profile's path, or None when a profile was already set.
    """
    environ = os.environ if environ is None else environ
    if environ.get(PROFILE_ENV):
        return None
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, 'recorder_fastdds.xml')
    with open(path, 'w') as f:
        f.write(READER_PROFILE)
    environ[PROFILE_ENV] = path
    return path


def adapted_qos(publishers, depth=RECORDER_DEPTH):
    """Subscription QoS that matches every publisher (as rosbag2 does).

    Reliable only if every publisher is reliable, transient-local only if every publisher
    is (so late-joining recorders get latched messages), else best effort / volatile.

    Parameters
    ----------
    publishers : list of rclpy.topic_endpoint_info.TopicEndpointInfo
    depth : int
        History depth (KEEP_LAST).
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    reliable = bool(publishers) and all(
        p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in publishers)
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers)
    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


class Recorder:
    """Record topics of the ROS graph through ``node``: MCAP file and/or :class:`RunLog`.

    A timer on ``node`` looks for new topics every ``discovery_period`` seconds and
    subscribes (``raw=True``) to each one that has a publisher; each message is written as
    received (no re-serialization) and handed to the log as bytes (:meth:`RunLog.add_raw`).
    The publisher's sequence number of each message is tracked per topic (:attr:`sequence`),
    so that what the recording lacks can be counted (:func:`sequence_report`).

    Parameters
    ----------
    node : rclpy.node.Node
        Node that owns the subscriptions (spin it in an executor).
    recording : McapRecording, optional
    log : RunLog, optional
    topics : collection of str, optional
        Topics to record; default: every topic (``ros2 bag record -a``).
    exclude : collection of str
        Topics never recorded.
    discovery_period : float or None
        s (wall clock); None: no timer, the owner calls :meth:`discover` (and
        :meth:`take_all` instead of an executor, as :class:`RecorderThread` does).

    Attributes
    ----------
    topics : dict
        topic -> type name of each subscribed topic.
    received : dict
        topic -> messages received.
    failed : dict
        topic -> reason, for topics that could not be recorded (unknown type...).
    sequence : dict
        topic -> :class:`SequenceTrack` of the publishers' sequence numbers.
    last_message : float
        ``time.monotonic()`` of the latest message (see :meth:`RecorderThread.drain`).
    stamps : dict
        topic -> latest stamp received (s), for topics whose messages start with a
        ``std_msgs/Header`` or a ``builtin_interfaces/Time`` (read from the bytes).
    """

    def __init__(self, node, recording=None, log=None, topics=None, exclude=(),
                 discovery_period=0.5, depth=RECORDER_DEPTH):
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
        self.node = node
        self.recording = recording
        self.log = log
        self._wanted = None if topics is None else set(topics)
        self._exclude = set(exclude)
        self._depth = depth
        self.topics: Dict[str, str] = {}
        self.received: Dict[str, int] = {}
        self.failed: Dict[str, str] = {}
        self.sequence: Dict[str, SequenceTrack] = {}
        self.stamps: Dict[str, float] = {}
        self.last_message = time.monotonic()
        self._subs = []
        self._group = MutuallyExclusiveCallbackGroup()
        self.paused = False
        self._callbacks = []
        self._timer = None if discovery_period is None else node.create_timer(
            discovery_period, self.discover, callback_group=self._group)

    def discover(self):
        """Subscribe to topics that appeared since the last call; returns the new ones."""
        new = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.topics or topic in self.failed or topic in self._exclude:
                continue
            if self._wanted is not None and topic not in self._wanted:
                continue
            pubs = self.node.get_publishers_info_by_topic(topic)
            if not pubs:
                continue
            type_name = types[0]
            try:
                cls = message_class(type_name)
                if self.recording is not None:
                    self.recording.add_topic(topic, type_name)
            except (ImportError, AttributeError, ValueError, FileNotFoundError) as err:
                self.failed[topic] = f'{type_name}: {err}'
                # An action's feedback type (pkg/action/X_FeedbackMessage) has no module
                # attribute nor .msg file: known, said once at debug level.
                log = (self.node.get_logger().debug if '/action/' in type_name
                       else self.node.get_logger().warning)
                log(f'not recording {topic}: {err}')
                continue
            log = self.log if self.log is not None and self.log.keeps(topic) else None
            self.received[topic] = 0
            track = self.sequence[topic] = SequenceTrack()
            stamped = starts_with_stamp(cls)
            stamps = self.stamps

            def callback(data, info, topic=topic, cls=cls, log=log, track=track,
                         stamped=stamped):
                if self.paused:
                    return
                self.received[topic] += 1
                self.last_message = time.monotonic()
                track.add(info.get('publication_sequence_number'))
                t = None
                if stamped:
                    t = cdr_stamp(data)
                    if t > stamps.get(topic, -1.0):
                        stamps[topic] = t
                if self.recording is not None:
                    self.recording.write(topic, data, info.get('received_timestamp'),
                                         info.get('source_timestamp'))
                if log is not None:
                    log.add_raw(topic, data, cls, t)

            self._subs.append(self.node.create_subscription(
                cls, topic, callback, adapted_qos(pubs, self._depth), raw=True,
                callback_group=self._group))
            self._callbacks.append((self._subs[-1], callback))
            self.topics[topic] = type_name
            new.append(topic)
        return new

    def take_all(self, limit=1000):
        """Take and handle what the subscriptions hold, at most ``limit`` messages per topic;
        returns how many. Polling like this (no executor, no wait set) costs a few
        microseconds per message; the DDS readers queue what comes meanwhile."""
        n = 0
        for sub, callback in self._callbacks:
            with sub.handle:
                for _ in range(limit):
                    got = sub.handle.take_message(sub.msg_type, True)
                    if got is None:
                        break
                    callback(got[0], got[1])
                    n += 1
        return n

    def close(self):
        """Stop recording: destroy the subscriptions and the timer (the node stays)."""
        self.paused = True
        self._callbacks = []
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
        if self._timer is not None:
            self._timer.cancel()
            self.node.destroy_timer(self._timer)


class SequenceTrack:
    """The publishers' sequence numbers of one topic's received messages (DDS numbers every
    message a writer sends, 1, 2, 3, ...): how many were sent between the first and the
    last received, hence how many the subscription lost.

    Exact for a topic with one publisher; with several (or a restarted one) the numbers
    interleave, which :attr:`exact` tells.

    Attributes
    ----------
    first, last : int or None
        Lowest and highest sequence number received.
    count : int
        Messages received with a sequence number.
    backwards : int
        Times a number was not above the previous one (several publishers, or a restart).
    """

    __slots__ = ('first', 'last', 'count', 'backwards', '_prev')

    def __init__(self):
        self.first = self.last = self._prev = None
        self.count = self.backwards = 0

    def add(self, seq):
        """One received message with publisher sequence number ``seq`` (None: unknown)."""
        if seq is None:
            return
        if self._prev is not None and seq <= self._prev:
            self.backwards += 1
        if self.first is None or seq < self.first:
            self.first = seq
        if self.last is None or seq > self.last:
            self.last = seq
        self._prev = seq
        self.count += 1

    @property
    def exact(self):
        """Whether :attr:`sent` is exact (one publisher, numbers only rising)."""
        return self.count > 0 and self.backwards == 0

    @property
    def sent(self):
        """Messages sent from the first to the last received one (0 when none)."""
        return 0 if self.first is None else self.last - self.first + 1


class RecorderThread:
    """A :class:`Recorder` on a node of its own, spun by an executor of its own in a thread.

    The recorder then shares neither an executor nor a callback queue with anything else
    in the process (the launcher's service calls, nodes of ``--one-process``).

    Parameters
    ----------
    context : rclpy.context.Context
    recording : McapRecording, optional
    log : RunLog, optional
    node_name : str
    errors : list, optional
        Where an exception raised in the spin thread goes, as text (default
        :attr:`errors`).
    **kwargs
        Passed to :class:`Recorder` (``topics``, ``exclude``, ``discovery_period``...).

    Attributes
    ----------
    recorder : Recorder
    errors : list of str
        An exception raised in the spin thread (the recording stopped there).
    """

    def __init__(self, context, recording=None, log=None, node_name='run_recorder',
                 errors=None, discovery_period=0.25, idle=0.005, **kwargs):
        from rclpy.node import Node
        self.node = Node(node_name, context=context, start_parameter_services=False)
        self.recorder = Recorder(self.node, recording, log, discovery_period=None, **kwargs)
        self.errors = [] if errors is None else errors
        self._period, self._idle = discovery_period, idle
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._poll, name='recorder', daemon=True)
        self._thread.start()

    def _poll(self):
        """Discover and take in turn (no executor: it costs ten times more per message, and
        rclpy 7.1's EventsExecutor fails on raw subscriptions that take the message info,
        which carries the sequence numbers)."""
        import traceback
        next_discovery = 0.0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_discovery:
                    self.recorder.discover()
                    next_discovery = now + self._period
                if self.recorder.take_all() == 0:
                    self._stop.wait(self._idle)
        except Exception as err:    # noqa: B902 - kept for the caller, the thread ends
            if self.node.context.ok():
                self.errors.append(f'recorder: {type(err).__name__}: {err}\n'
                                   f'{traceback.format_exc(limit=-4)}')

    def drain(self, quiet=0.3, timeout=10.0):
        """Wait until no message arrived for ``quiet`` s (wall clock), at most ``timeout`` s:
        the backlog the DDS readers hold is then written. Returns whether it went quiet."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if time.monotonic() - self.recorder.last_message >= quiet:
                return True
            time.sleep(0.02)
        return False

    def wait_for_stamps(self, t, topics, timeout=10.0, stuck=3.5):
        """Wait until every topic of ``topics`` was recorded up to stamp ``t`` (s, within a
        millisecond): on a busy machine the DDS readers get part of a stream late, repaired
        from the publisher's history, and what is not repaired when the publisher exits is
        lost. Gives up after ``timeout`` s, and on a topic whose stamp did not advance for
        ``stuck`` s (more than a Fast DDS heartbeat period: nothing more is coming).
        Returns the topics short of ``t`` (empty: all there)."""
        start = time.monotonic()
        seen = {}
        while True:
            now = time.monotonic()
            short = []
            for k in topics:
                stamp = self.recorder.stamps.get(k, -1.0)
                if stamp >= t - 1e-3:
                    continue
                if seen.get(k, (None,))[0] != stamp:
                    seen[k] = (stamp, now)
                if now - seen[k][1] < stuck:
                    short.append(k)
            if not short or now - start > timeout:
                return [k for k in topics if self.recorder.stamps.get(k, -1.0) < t - 1e-3]
            time.sleep(0.02)

    def close(self):
        """Stop the thread, the subscriptions and the node (the recording stays open)."""
        self.recorder.paused = True
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.recorder.close()
        self.node.destroy_node()


def merge_taps(paths, recording=None, log=None):
    """Write the messages of the nodes' tap files (:mod:`robot_control_py.tap`) into
    ``recording`` and ``log``, in each file's order, once the nodes have closed them.

    Parameters
    ----------
    paths : list of str
        Tap files (one per node).
    recording : McapRecording, optional
    log : RunLog, optional
        Fed the topics it keeps (:meth:`RunLog.keeps`).

    Returns
    -------
    sequence : dict
        topic -> :class:`SequenceTrack` of the messages read, numbered 1, 2, ... in the
        order they were published (as DDS numbers a writer's messages).
    problems : list of str
        What may be missing: a file that is absent, unreadable or was not closed (its node
        was killed: its last messages may be lost), or whose counts differ from its
        messages.
    """
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from robot_control_py.tap import TAP_METADATA
    sequence, problems, classes = {}, [], {}
    for path in paths:
        name = os.path.basename(path)
        if not os.path.exists(path):
            problems.append(f'no tap file {name} (its node did not start recording)')
            continue
        schemas, channels, closed = {}, {}, None
        try:
            with open(path, 'rb') as f:
                for rec in StreamReader(f).records:
                    if isinstance(rec, Message):
                        topic, cls, keep, stamped = channels[rec.channel_id]
                        sequence[topic].add(rec.sequence + 1)
                        if recording is not None:
                            recording.write(topic, rec.data, rec.log_time, rec.publish_time)
                        if keep:     # the stamp is sim time, 0 included
                            t = cdr_stamp(rec.data) if stamped else None
                            log.add_raw(topic, rec.data, cls, stamp=t, when=t)
                    elif isinstance(rec, Schema):
                        schemas[rec.id] = rec.name
                    elif isinstance(rec, Channel):
                        type_name = schemas[rec.schema_id]
                        if type_name not in classes:
                            classes[type_name] = message_class(type_name)
                        if recording is not None:
                            recording.add_topic(rec.topic, type_name)
                        cls = classes[type_name]
                        channels[rec.id] = (rec.topic, cls,
                                            log is not None and log.keeps(rec.topic),
                                            starts_with_stamp(cls))
                        sequence.setdefault(rec.topic, SequenceTrack())
                    elif isinstance(rec, Metadata) and rec.name == TAP_METADATA:
                        closed = {k: int(v) for k, v in rec.metadata.items()}
        except (McapError, EOFError, KeyError, ValueError) as err:
            problems.append(f'tap file {name} is cut short ({type(err).__name__}: {err})')
        if closed is None:
            problems.append(f'tap file {name} was not closed (its node did not exit '
                            'cleanly): its last messages may be missing')
        else:
            read = {t: sequence[t].count if t in sequence else 0 for t in closed}
            problems += [f'tap file {name}: {read[t]} of {n} {t} read'
                         for t, n in closed.items() if read[t] != n]
    return sequence, problems


def read_topics(path):
    """Summary of an MCAP file: topic -> (schema name, message count). For checks and tests."""
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    out = {}
    for cid, ch in summary.channels.items():
        out[ch.topic] = (summary.schemas[ch.schema_id].name,
                         summary.statistics.channel_message_counts.get(cid, 0))
    return out


def load_run(path, log=None):
    """A :class:`RunLog` of a recording.mcap, as the launcher's was fed during the run (every
    message in the order it was written); e.g. to redraw a run's plots.

    Parameters
    ----------
    path : str
    log : RunLog, optional
        Log to feed (default a new one).

    Returns
    -------
    RunLog
    """
    from mcap.reader import make_reader
    log = RunLog() if log is None else log
    classes = {}
    with open(path, 'rb') as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if not log.keeps(channel.topic) and channel.topic != names.CLOCK:
                continue
            cls = classes.get(schema.name)
            if cls is None:
                cls = classes[schema.name] = message_class(schema.name)
            log.add_raw(channel.topic, message.data, cls)
    return log


def first_message(path, topic) -> Optional[object]:
    """Decode the first message of ``topic`` with mcap_ros2 (None if there is none)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
            return msg
    return None
