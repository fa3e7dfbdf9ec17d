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

def _stamp(header):
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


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
        return (t,) + columns
    order = np.argsort(t, kind='stable')
    t = t[order]
    keep = np.append(np.diff(t) > 0, True)
    return (t[keep],) + tuple(np.asarray(c)[order][keep] for c in columns)


class RunLog:
    """Signals of a run, appended from message callbacks (cheap), read as :class:`RunData`.

    The ``on_*`` methods take deserialized messages; the ``add_*`` methods take plain
    numbers (used by the ``on_*`` methods, and by tests).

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
        self.events = []
        self.latest = {'error': {}, 'rtf': float('nan'), 'active': '', 'status': None}
        self._wall_stamped = {}

    @property
    def samples(self):
        """Number of /joint_states samples so far."""
        return len(self._js[0])

    # -- time
    def _time(self, topic, header=None):
        """Sim time of a message: its stamp if that is sim time, else the latest sim time."""
        if header is not None:
            t = _stamp(header)
            wall = self._wall_stamped.get(topic)
            if wall is None:
                wall = self._wall_stamped[topic] = t > WALL_STAMP_THRESHOLD
            if not wall and t > 0.0:
                return t
        return self.sim_time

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

    def add_status(self, t, rtf, rate):
        """One /sim/status sample: time s, real-time factor, achieved rate Hz."""
        with self._lock:
            for store, v in zip(self._status, (t, rtf, rate)):
                store.append(float(v))
        self.latest['rtf'] = float(rtf)

    # -- message handlers (deserialized messages)
    def on_clock(self, msg):
        """rosgraph_msgs/Clock."""
        self.set_sim_time(msg.clock.sec + 1e-9 * msg.clock.nanosec)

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
        t += p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
        self.add_joint_reference(t, p.positions, p.velocities if len(p.velocities) else
                                 [0.0] * n, p.accelerations if len(p.accelerations) else
                                 [0.0] * n)

    def on_task_reference(self, msg):
        """robot_interfaces_msgs/TaskReference."""
        p, o = msg.pose.position, msg.pose.orientation
        tw, w = msg.twist, msg.wrench
        self.add_task_reference(
            self._time(names.TASK_REFERENCE, msg.header), (p.x, p.y, p.z),
            (o.x, o.y, o.z, o.w),
            (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z),
            (w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z),
            list(msg.motion_axes))

    def on_wrench(self, msg):
        """geometry_msgs/WrenchStamped."""
        f, m = msg.wrench.force, msg.wrench.torque
        self.wrench_frame = msg.header.frame_id
        self.add_wrench(self._time(names.WRENCH, msg.header), (f.x, f.y, f.z, m.x, m.y, m.z))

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
        self.add_status(msg.sim_time, msg.real_time_factor, msg.achieved_rate)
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

    # -- reading
    def data(self):
        """Copy everything into a :class:`RunData` of numpy arrays, sorted by time."""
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
            d.status_t, d.status_rtf, d.status_rate = _sorted(*self._status)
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

def adapted_qos(publishers, depth=1000):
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
    received (no re-serialization) and deserialized only for the topics the log keeps.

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
    discovery_period : float
        s (wall clock).

    Attributes
    ----------
    topics : dict
        topic -> type name of each subscribed topic.
    received : dict
        topic -> messages received.
    failed : dict
        topic -> reason, for topics that could not be recorded (unknown type...).
    """

    def __init__(self, node, recording=None, log=None, topics=None, exclude=(),
                 discovery_period=0.5, depth=1000):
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
        self._subs = []
        self._group = MutuallyExclusiveCallbackGroup()
        self.paused = False
        self._timer = node.create_timer(discovery_period, self.discover,
                                        callback_group=self._group)

    def discover(self):
        """Subscribe to topics that appeared since the last call; returns the new ones."""
        from rclpy.serialization import deserialize_message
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
                self.node.get_logger().warning(f'not recording {topic}: {err}')
                continue
            handler = self.log.handler(topic) if self.log is not None else None
            self.received[topic] = 0

            def callback(data, info, topic=topic, cls=cls, handler=handler):
                if self.paused:
                    return
                self.received[topic] += 1
                if self.recording is not None:
                    self.recording.write(topic, data, info.get('received_timestamp'),
                                         info.get('source_timestamp'))
                if handler is not None:
                    handler(deserialize_message(data, cls))

            self._subs.append(self.node.create_subscription(
                cls, topic, callback, adapted_qos(pubs, self._depth), raw=True,
                callback_group=self._group))
            self.topics[topic] = type_name
            new.append(topic)
        return new

    def close(self):
        """Stop recording: destroy the subscriptions and the timer (the node stays)."""
        self.paused = True
        self._timer.cancel()
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
        self.node.destroy_timer(self._timer)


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


def first_message(path, topic) -> Optional[object]:
    """Decode the first message of ``topic`` with mcap_ros2 (None if there is none)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
            return msg
    return None
