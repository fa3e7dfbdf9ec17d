"""Messages published as bytes: the CDR laid out once, the numbers written each period.

rclpy's ``Publisher.publish(msg)`` converts a Python message field by field (joint names
and strings every time, about 13-23 us a message here, more with cold caches);
``Publisher.publish(bytes)`` hands the serialised form to rmw as it is. The loop nodes
publish their per-period messages this way: the sim its JointState and WrenchStamped, the
controllers their JointCommand and ControllerState, the generator its set-points. The
controllers and the generator take ``/joint_states`` as bytes too (``JointStateReader``),
the controllers ``/joint_reference`` (``JointTrajectoryReader``) and the sim its commands
(``JointCommandReader``): a message with the layout of the last one is read without
building the message.
"""

import re
import struct

import numpy as np

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from robot_control_py.conversions import (cdr_stamp, cdr_stamp_ns, fill_controller_state,
                                          float_array, joint_reference, joint_state,
                                          joint_trajectory, NS_PER_S, stamp_nanoseconds,
                                          task_reference_msg)
from robot_control_py.laws.base import JointReference, RobotState
from robot_control_py.numeric import all_finite
from robot_control_py.spatial import matrix_quaternion
from robot_interfaces_msgs.msg import JointCommand

_SCALARS = {'boolean': ('<?', 1), 'octet': ('<B', 1), 'uint8': ('<B', 1), 'int8': ('<b', 1),
            'int32': ('<i', 4), 'uint32': ('<I', 4), 'int64': ('<q', 8), 'uint64': ('<Q', 8),
            'float': ('<f', 4), 'double': ('<d', 8)}


_ARRAY = re.compile(r'^(\w+)\[(\d+)\]$')


class MessageWriter:
    """Publish a message as bytes, its layout fixed: only chosen numbers change per period.

    rclpy's ``Publisher.publish(msg)`` converts the Python message field by field (names
    and strings every time); ``Publisher.publish(bytes)`` hands over the serialised form.
    ``MessageWriter`` lays out the little-endian CDR (XCDR1, what rmw_fastrtps sends) of a
    message once, from an instance whose other fields hold their values, and leaves room
    for the ``variable`` ones: ``header.stamp`` and float64 sequences or numeric fields,
    by dotted path. The bytes deserialise to the message with those values
    (test_serialized); make a new writer when another field changes.

    Parameters
    ----------
    msg : rosidl message
        Strings, numbers, nested messages, sequences of strings, numbers and messages, fixed
        arrays of numbers; a sequence in ``variable`` keeps its length (an element of a
        sequence of messages is ``path.i.field``).
    variable : sequence of str
        Paths of the fields given to ``bytes`` (``'header.stamp'`` is always one).

    Attributes
    ----------
    views : dict
        Path -> ndarray view into the buffer (float64 fields, shape (n,) or (1,)), or the
        (offset, struct format) of another number.
    slots : dict
        Path -> ``(offset, struct format, count)`` of each variable field in the buffer.
    """

    def __init__(self, msg, variable=()):
        self.variable = set(variable) | {'header.stamp'}
        self._buf = bytearray(b'\x00\x01\x00\x00')      # encapsulation: CDR_LE
        self.slots = {}
        self._walk(msg, '')
        self.views = {}
        for path, (offset, fmt, n) in self.slots.items():
            self.views[path] = (np.frombuffer(self._buf, '<f8', n, offset) if fmt == '<d'
                                else (offset, fmt))
        self._by_keyword = {path.replace('.', '__'): v for path, v in self.views.items()}

    def _align(self, n):
        self._buf += bytes(-(len(self._buf) - 4) % n)

    def _put(self, fmt, size, value):
        self._align(size)
        self._buf += struct.pack(fmt, value)

    def _string(self, text):
        data = text.encode() + b'\x00'
        self._put('<I', 4, len(data))
        self._buf += data

    def _walk(self, msg, prefix):
        for name, kind in msg.get_fields_and_field_types().items():
            path, value = prefix + name, getattr(msg, name)
            if path == 'header.stamp':
                self._align(4)
                self.slots[path] = (len(self._buf), '<iI', 1)
                self._buf += bytes(8)
            elif '/' in kind and not kind.startswith('sequence'):
                self._walk(value, path + '.')
            elif kind == 'string':
                self._string(value)
            elif kind == 'sequence<string>':
                self._put('<I', 4, len(value))
                for text in value:
                    self._string(text)
            elif kind.startswith('sequence<') and '/' in kind:
                self._put('<I', 4, len(value))
                for i, item in enumerate(value):
                    self._walk(item, f'{path}.{i}.')
            elif (array := _ARRAY.match(kind)) and array[1] in _SCALARS:
                fmt, size = _SCALARS[array[1]]
                self._align(size)
                self._buf += b''.join(struct.pack(fmt, v) for v in value)
            elif kind.startswith('sequence<') and kind[9:-1] in _SCALARS:
                fmt, size = _SCALARS[kind[9:-1]]
                self._put('<I', 4, len(value))
                if len(value):
                    self._align(size)
                if path in self.variable:
                    if fmt != '<d':
                        raise ValueError(f'{path}: only float64 sequences may vary')
                    self.slots[path] = (len(self._buf), fmt, len(value))
                self._buf += b''.join(struct.pack(fmt, v) for v in value)
            elif kind in _SCALARS:
                fmt, size = _SCALARS[kind]
                self._align(size)
                if path in self.variable:
                    self.slots[path] = (len(self._buf), fmt, 1)
                self._buf += struct.pack(fmt, value)
            else:
                raise ValueError(f'{path}: {kind} is not supported')

    @property
    def template(self):
        """The bytes as laid out, with the values last written (the given ones at first)."""
        return bytes(self._buf)

    def bytes(self, stamp_ns, **values):
        """The message stamped ``stamp_ns`` (int ns) with ``values`` (path -> number or
        array; a path with ``__`` for ``.``); fields not given keep their last value."""
        buf = self._buf
        struct.pack_into('<iI', buf, self.views['header.stamp'][0],
                         *divmod(int(stamp_ns), NS_PER_S))
        for key, value in values.items():
            view = self._by_keyword[key]
            if isinstance(view, tuple):
                struct.pack_into(view[1], buf, view[0], value)
            else:
                view[:] = value
        return bytes(buf)


class _LayoutReader:
    """Bytes of one message type (``MSG``), read from the buffer while they have the layout
    learnt from the last message read through the message: the same length and the same
    bytes outside the stamp and the ``FIELDS`` (learnt only when those bytes are exactly
    what ``MessageWriter`` would write)."""

    MSG = None
    FIELDS = ()
    stamp = staticmethod(cdr_stamp)         # header stamp of the bytes, s
    stamp_ns = staticmethod(cdr_stamp_ns)   # the same, int ns

    def __init__(self):
        self._size = -1
        self._fixed = ()                # (offset, bytes) that must match

    def _known_layout(self, data):
        if len(data) != self._size:
            return False
        for i, b in self._fixed:        # a loop: all() over a generator costs 1 us more
            if not data.startswith(b, i):
                return False
        return True

    def _message(self, data):
        try:
            return deserialize_message(bytes(data), self.MSG)
        except Exception:                           # noqa: B902 - rclpy raises several
            raise ValueError(f'{len(data)} bytes that are not a {self.MSG.__name__}') from None

    def _learn_layout(self, data, msg):
        """Learn the layout of ``data`` (the bytes of ``msg``); return the
        ``(offset, struct format, count)`` of each of ``FIELDS``, or None (other padding
        or encoding: the next ones are read through the message too)."""
        writer = MessageWriter(msg, self.FIELDS)
        template = writer.template
        if template[12:] != bytes(data[12:]):
            return None
        slots = tuple(writer.slots[f] for f in self.FIELDS)
        cuts = [12]
        for off, fmt, k in slots:
            cuts += [off, off + struct.calcsize(fmt) * k]
        cuts.append(len(template))
        self._fixed = tuple((a, template[a:b]) for a, b in zip(cuts[::2], cuts[1::2])
                            if b > a)
        self._size = len(template)
        return slots


class JointStateReader(_LayoutReader):
    """``/joint_states`` as CDR bytes -> ``RobotState``, as ``conversions.joint_state`` reads it.

    A state whose bytes have the layout of the last one read through the message (the same
    length, frame, names and sizes: what one sim publishes) is read from the buffer: its
    positions, velocities and efforts in place, the same checks (finite). Anything else is
    deserialised and goes through ``conversions.joint_state``.

    Parameters
    ----------
    index : JointIndex
    strict : bool
        As ``conversions.joint_state``.
    """

    MSG = JointState
    FIELDS = ('position', 'velocity', 'effort')

    def __init__(self, index, strict=True):
        super().__init__()
        self.index, self.strict = index, strict
        self._arrays = ()               # (offset, count) of position, velocity, effort
        self._idx = None
        self._tau = False

    def __call__(self, data):
        """Bytes -> ``RobotState`` in model order; ValueError as ``joint_state`` (or for
        bytes that are not a JointState)."""
        if self._known_layout(data):
            (p, n), (v, _), (e, _) = self._arrays
            q = np.frombuffer(data, '<f8', n, p)
            dq = np.frombuffer(data, '<f8', n, v)
            idx = self._idx
            q, dq = (q.copy(), dq.copy()) if idx is None else (q[idx], dq[idx])
            tau = None
            if self._tau:
                tau = np.frombuffer(data, '<f8', n, e)
                tau = tau.copy() if idx is None else tau[idx]
            if not (all_finite(q) and all_finite(dq)):
                raise ValueError('non-finite position or velocity')
            return RobotState(self.stamp(data), q, dq, tau)
        msg = self._message(data)
        state = joint_state(msg, self.index, strict=self.strict)
        n = len(msg.name)
        if n and len(msg.position) == n and len(msg.velocity) == n:
            slots = self._learn_layout(data, msg)
            if slots is not None:
                self._arrays = tuple((off, k) for off, _, k in slots)
                self._idx = self.index.gather(msg.name)
                self._tau = len(msg.effort) == n
        return state


class JointTrajectoryReader(_LayoutReader):
    """``/joint_reference`` (JointTrajectory, one point) as CDR bytes -> ``JointReference``,
    as ``conversions.joint_reference`` reads it.

    A set-point whose bytes have the layout of the last one read through the message (the
    same length, names, sizes and other fields: what one generator publishes) is read from
    the buffer: its positions, velocities and accelerations, with the same checks (finite,
    then ``limits``) and errors. Anything else is deserialised and goes through
    ``conversions.joint_reference``.

    Parameters
    ----------
    index : JointIndex
    """

    MSG = JointTrajectory
    FIELDS = ('points.0.positions', 'points.0.velocities', 'points.0.accelerations')
    LABELS = ('positions', 'velocities', 'accelerations')

    def __init__(self, index):
        super().__init__()
        self.index = index
        self._arrays = ()               # (offset, count) of each of FIELDS
        self._idx = None

    def __call__(self, data, limits=None):
        """Bytes -> ``JointReference`` in model order, checked against ``limits``
        (``ReferenceLimits``) if given; ValueError as ``joint_reference`` (or for bytes
        that are not a JointTrajectory)."""
        if self._known_layout(data):
            idx, out = self._idx, []
            for label, (off, n) in zip(self.LABELS, self._arrays):
                v = np.frombuffer(data, '<f8', n, off)
                if not all_finite(v):
                    raise ValueError(f'non-finite {label}')
                out.append(v.copy() if idx is None else v[idx])
            ref = JointReference(*out)
            return ref if limits is None else limits.check(ref)
        msg = self._message(data)
        ref = joint_reference(msg, self.index, limits)
        pt, n = msg.points[0], self.index.n
        if len(pt.velocities) == n and len(pt.accelerations) == n:
            slots = self._learn_layout(data, msg)
            if slots is not None:
                self._arrays = tuple((off, k) for off, _, k in slots)
                self._idx = (self.index.gather(msg.joint_names) if len(msg.joint_names)
                             else None)
        return ref


class CommandFields:
    """What the sim checks of one JointCommand (``JointCommandReader``).

    Attributes
    ----------
    controller, mode : str
    name : sequence of str
        Joint names (empty: the model order).
    data : ndarray, shape (len(data),)
        Command values in the message's order (N m or rad/s).
    token : int
    max_age : float
        s of sim time.
    stamp_ns : int
        ``header.stamp``, ns.
    """

    __slots__ = ('controller', 'mode', 'name', 'data', 'token', 'max_age', 'stamp_ns')

    def __init__(self, controller, mode, name, data, token, max_age, stamp_ns):
        self.controller, self.mode, self.name, self.data = controller, mode, name, data
        self.token, self.max_age, self.stamp_ns = token, max_age, stamp_ns


class JointCommandReader(_LayoutReader):
    """robot_interfaces_msgs/JointCommand as CDR bytes -> :class:`CommandFields`.

    Bytes with the layout of the last command read through the message (the same length,
    controller, mode and names; what one controller publishes) are read from the buffer:
    stamp, data, token and max_age. Anything else is deserialised. The values are not
    checked here (the sim checks them, whichever path they came by).
    """

    MSG = JointCommand
    FIELDS = ('data', 'token', 'max_age')

    def __init__(self):
        super().__init__()
        self._known = None              # (controller, mode, name) of the layout
        self._slots = ()

    def __call__(self, data):
        """Bytes -> :class:`CommandFields`; ValueError for bytes that are not a
        JointCommand."""
        if self._known_layout(data):
            (d, _, n), (t, tf, _), (a, af, _) = self._slots
            return CommandFields(*self._known, np.frombuffer(data, '<f8', n, d).copy(),
                                 struct.unpack_from(tf, data, t)[0],
                                 struct.unpack_from(af, data, a)[0], self.stamp_ns(data))
        msg = self._message(data)
        slots = self._learn_layout(data, msg)
        if slots is not None:
            self._slots, self._known = slots, (msg.controller, msg.mode, tuple(msg.name))
        return CommandFields(msg.controller, msg.mode, list(msg.name),
                             np.asarray(msg.data, dtype=float), msg.token, msg.max_age,
                             stamp_nanoseconds(msg.header.stamp))


class JointStateBytes:
    """The sim's sensor_msgs/JointState as bytes, ``joint_names`` (at least one) fixed."""

    def __init__(self, joint_names, frame_id=''):
        from sensor_msgs.msg import JointState
        msg = JointState()
        msg.header.frame_id = frame_id
        msg.name = list(joint_names)
        msg.position = msg.velocity = msg.effort = [0.0] * len(msg.name)
        self._writer = MessageWriter(msg, ('position', 'velocity', 'effort'))

    def __call__(self, stamp_ns, state):
        """A ``RobotState`` (model order, the names given) stamped ``stamp_ns`` -> bytes."""
        return self._writer.bytes(stamp_ns, position=state.q, velocity=state.dq,
                                  effort=state.tau)


class WrenchBytes:
    """The sim's geometry_msgs/WrenchStamped as bytes."""

    AXES = [f'wrench.{v}.{a}' for v in ('force', 'torque') for a in 'xyz']

    def __init__(self, frame_id):
        from geometry_msgs.msg import WrenchStamped
        msg = WrenchStamped()
        msg.header.frame_id = frame_id
        self._writer = MessageWriter(msg, self.AXES)

    def __call__(self, stamp_ns, wrench):
        """``[f; m]`` (6,) stamped ``stamp_ns`` -> bytes."""
        views = self._writer.views
        for path, value in zip(self.AXES, wrench):
            views[path][0] = value
        return self._writer.bytes(stamp_ns)


class CommandBytes:
    """One controller's JointCommand as bytes (``MessageWriter``), laid out anew when the
    mode, the token, max_age or the size change. ``msg`` holds controller and names."""

    def __init__(self, msg):
        self.msg, self._key, self._writer = msg, None, None

    def __call__(self, stamp_ns, mode, u):
        msg = self.msg
        key = (mode, msg.token, msg.max_age, len(u))
        if key != self._key:
            msg.mode, msg.data = mode, float_array(u)
            self._writer, self._key = MessageWriter(msg, ['data']), key
        return self._writer.bytes(stamp_ns, data=u)


class ControllerStateBytes:
    """One controller's ControllerState as bytes (``MessageWriter``): the cycle's numbers
    written per call, the rest laid out anew when ``status`` (a tuple of the other
    fields' values) or the sizes change; ``fill_status(msg)`` then writes those fields."""

    VARIABLE = ('reference', 'feedback', 'error', 'error_rate', 'command', 'error_rms',
                'error_max', 'saturation_fraction', 'loop_rate', 'cycles')

    def __init__(self, msg, fill_status):
        self.msg, self._fill_status = msg, fill_status
        self._key = self._writer = None

    def __call__(self, stamp_ns, out, stats, status):
        key = (status, len(out.reference), len(out.command))
        if key != self._key:
            msg = self._fill_status(self.msg)
            fill_controller_state(msg, msg.header.stamp, out, stats)    # (stamped by bytes)
            self._writer, self._key = MessageWriter(msg, self.VARIABLE), key
        return self._writer.bytes(
            stamp_ns, reference=out.reference, feedback=out.feedback,
            error=out.error, error_rate=out.error_rate, command=out.command,
            error_rms=stats.error_rms, error_max=stats.error_max,
            saturation_fraction=stats.saturation_fraction, loop_rate=stats.loop_rate,
            cycles=stats.cycles)


class JointTrajectoryBytes:
    """The generator's JointTrajectory set-point (one point: positions, velocities,
    accelerations) as bytes, laid out anew when the size changes."""

    VARIABLE = JointTrajectoryReader.FIELDS

    def __init__(self, joint_names):
        self.joint_names, self._n, self._writer = list(joint_names), None, None

    def __call__(self, ref, stamp):
        """``JointReference`` stamped ``stamp`` (builtin_interfaces/Time) -> bytes."""
        if len(ref.q) != self._n:
            self._writer = MessageWriter(joint_trajectory(ref, self.joint_names, stamp),
                                         self.VARIABLE)
            self._n = len(ref.q)
        return self._writer.bytes(stamp_nanoseconds(stamp), points__0__positions=ref.q,
                                  points__0__velocities=ref.dq,
                                  points__0__accelerations=ref.ddq)


class TaskReferenceBytes:
    """The generator's TaskReference set-point as bytes (``conversions.task_reference_msg``:
    world frame, the quaternion's sign continuous along the stream), laid out anew when the
    motion axes change."""

    _VECTORS = ('twist.linear', 'twist.angular', 'accel.linear', 'accel.angular',
                'wrench.force', 'wrench.torque')
    VARIABLE = (['pose.position.' + a for a in 'xyz']
                + ['pose.orientation.' + a for a in 'xyzw']
                + [f'{v}.{a}' for v in _VECTORS for a in 'xyz'])

    def __init__(self):
        self._axes = self._writer = None
        self.quaternion = None

    def __call__(self, ref, stamp):
        """``TaskReference`` stamped ``stamp`` -> bytes; keeps ``quaternion`` for the next."""
        axes = tuple(bool(b) for b in ref.motion_axes)
        if axes != self._axes:
            msg, _ = task_reference_msg(ref, stamp, self.quaternion)
            self._writer, self._axes = MessageWriter(msg, self.VARIABLE), axes
        self.quaternion = quat = matrix_quaternion(ref.rotation, self.quaternion)
        values = np.concatenate([ref.position, quat, ref.twist, ref.accel, ref.wrench])
        views = self._writer.views
        for path, value in zip(self.VARIABLE, values.tolist()):
            views[path][0] = value
        return self._writer.bytes(stamp_nanoseconds(stamp))
