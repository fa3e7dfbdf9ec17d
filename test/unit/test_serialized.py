"""robot_control_py.serialized: the bytes the loop nodes publish are the messages."""

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from sensor_msgs.msg import JointState

from robot_control_py import conversions as cv
from robot_control_py import serialized as sz
from robot_control_py.laws.base import JointReference, RobotState, TaskReference
from robot_interfaces_msgs.msg import JointCommand


@pytest.mark.parametrize('joints', [[f'panda_joint{i}' for i in range(1, 8)], ['a'],
                                    ['shoulder_pan_joint', 'x' * 13, 'elbow']])
def test_serialized_joint_state_is_the_message_rclpy_would_send(joints):
    """JointStateBytes: the bytes deserialise to the JointState that
    fill_joint_state makes, stamp included, and have the length rclpy's serialisation has
    (the two differ only in CDR padding, which rclpy leaves uninitialised)."""
    from rclpy.serialization import deserialize_message, serialize_message
    rng = np.random.default_rng(len(joints))
    writer = sz.JointStateBytes(joints, 'base')
    for t in (0.0, 1.234567891, 4321.000000001):
        n = len(joints)
        state = RobotState(t=t, q=rng.normal(size=n), dq=rng.normal(size=n),
                           tau=rng.normal(size=n))
        msg = JointState()
        msg.name, msg.header.frame_id = list(joints), 'base'
        expected = cv.fill_joint_state(msg, state)
        data = writer(cv.seconds_to_nanoseconds(t), state)
        assert isinstance(data, bytes)
        assert deserialize_message(data, JointState) == expected
        assert len(data) == len(serialize_message(expected))


def _same_state(a, b):
    assert a.t == b.t
    for x, y in ((a.q, b.q), (a.dq, b.dq), (a.tau, b.tau)):
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)


def test_joint_state_reader_reads_what_joint_state_reads_and_refuses_the_same():
    """JointStateReader: the sim's bytes (after the first, read from the buffer) give the
    RobotState ``conversions.joint_state`` gives for the message, names in another order
    included; a non-finite value is refused on the fast path too; another layout, rclpy's
    own bytes and garbage go through the message."""
    from rclpy.serialization import deserialize_message, serialize_message
    model = [f'panda_joint{i}' for i in range(1, 8)]
    index = cv.JointIndex(model, 'panda')
    rng = np.random.default_rng(5)
    for names in (model, model[::-1], model + ['finger']):
        reader = sz.JointStateReader(index)
        writer = sz.JointStateBytes(names, '')
        for k, t in enumerate((0.0, 0.001, 12.345678901, 4321.000000001)):
            n = len(names)
            state = RobotState(t=t, q=rng.normal(size=n), dq=rng.normal(size=n),
                               tau=rng.normal(size=n) if k != 2 else None)
            data = writer(cv.seconds_to_nanoseconds(t), state)
            expected = cv.joint_state(deserialize_message(data, JointState), index)
            _same_state(reader(data), expected)
            assert reader.stamp(data) == expected.t
            assert reader._size == (len(data) if k != 2 else reader._size)
        bad = state.q.copy()
        bad[3] = np.nan
        data = writer(5, RobotState(t=0.0, q=bad, dq=state.dq, tau=state.tau))
        assert reader._size == len(data)            # the fast path refuses it
        with pytest.raises(ValueError, match='non-finite'):
            reader(data)
    msg = JointState(name=model[:6], position=[0.0] * 6, velocity=[0.0] * 6)
    with pytest.raises(ValueError, match='missing|names'):
        reader(serialize_message(msg))
    msg = JointState(name=model, position=[0.5] * 7, velocity=[0.25] * 7)
    msg.header.stamp.sec = 7
    _same_state(reader(serialize_message(msg)), cv.joint_state(msg, index))
    for garbage in (b'', b'\x00\x01\x00\x00' + bytes(7), bytes(range(200))):
        with pytest.raises(ValueError):
            reader(garbage)


def test_cdr_stamp_reads_the_stamp_in_the_byte_order_the_header_names():
    """conversions.cdr_stamp(_ns): the stamp after the encapsulation header, little or big
    endian; fewer than 12 bytes are refused."""
    import struct
    little = b'\x00\x01\x00\x00' + struct.pack('<iI', 3, 5) + b'rest'
    big = b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 5)
    for data in (little, big):
        assert cv.cdr_stamp_ns(data) == 3_000_000_005
        assert cv.cdr_stamp(data) == 3 + 1e-9 * 5
    assert sz.JointStateReader.stamp_ns(little) == 3_000_000_005
    for short in (b'', big[:11]):
        with pytest.raises(ValueError, match='no header stamp'):
            cv.cdr_stamp(short)


def _fields(msg):
    return (msg.controller, msg.mode, tuple(msg.name), list(msg.data), msg.token,
            msg.max_age, cv.stamp_nanoseconds(msg.header.stamp))


def _read_fields(f):
    return (f.controller, f.mode, tuple(f.name), list(f.data), f.token, f.max_age,
            f.stamp_ns)


def test_joint_command_reader_reads_every_field_the_message_has():
    """JointCommandReader: a controller's bytes (CommandBytes; after the first, read from
    the buffer) give the fields of the message they deserialise to, with the token,
    max_age, stamp and values changing between commands; another controller's, mode's or
    name list's bytes, rclpy's own bytes and garbage go through the message (or are
    refused: ValueError)."""
    from rclpy.serialization import deserialize_message, serialize_message
    model = [f'panda_joint{i}' for i in range(1, 8)]
    rng = np.random.default_rng(3)
    reader = sz.JointCommandReader()
    for controller, names in (('joint_pid_controller', model), ('impedance', model[::-1]),
                              ('x', [])):
        msg = JointCommand(controller=controller, name=names, max_age=0.004)
        writer = sz.CommandBytes(msg)
        for k in range(4):
            msg.token, msg.max_age = 2 ** 64 - 1 - k, 0.001 * k
            data = writer(12_345_678_901 + k, 'effort', rng.normal(size=7))
            expected = deserialize_message(data, JointCommand)
            fields = reader(data)
            assert _read_fields(fields) == _fields(expected)
            assert reader._size == len(data)        # learnt at the first, fast after it
            assert isinstance(fields.data, np.ndarray) and fields.data.flags.writeable
    msg = JointCommand(controller='x', mode='velocity', data=[0.5] * 7, token=9)
    msg.header.stamp.sec = 3
    assert _read_fields(reader(serialize_message(msg))) == _fields(msg)    # the same size
    msg.mode = 'effort'
    assert _read_fields(reader(serialize_message(msg))) == _fields(msg)
    for garbage in (b'', b'\x00\x01\x00\x00' + bytes(7), bytes(range(200))):
        with pytest.raises(ValueError, match='not a JointCommand'):
            reader(garbage)


def test_serialized_wrench_is_the_message_rclpy_would_send():
    from rclpy.serialization import deserialize_message
    writer = sz.WrenchBytes('ft_sensor')
    msg = WrenchStamped()
    msg.header.frame_id = 'ft_sensor'
    for t, w in ((0.5, np.arange(6.0)), (7.001, -np.arange(6.0) * 1e3)):
        assert deserialize_message(writer(cv.seconds_to_nanoseconds(t), w), WrenchStamped) == \
            cv.fill_wrench_stamped(msg, w, t)


def test_message_writer_controller_state_and_command():
    """MessageWriter on the controllers' two per-cycle messages: strings, string and
    float64 sequences, numbers, booleans; the variable fields written per call and the
    others as laid out; the bytes deserialise to the message with those values."""
    from rclpy.serialization import deserialize_message
    from robot_interfaces_msgs.msg import ControllerState
    rng = np.random.default_rng(3)
    msg = ControllerState(controller='ctl', law='pd_gravity', active=True,
                          command_mode='effort', axis_names=['x', 'y', 'z', 'rx', 'ry', 'rz'],
                          joint_names=[f'j{i}' for i in range(7)], rejected_inputs=3,
                          last_rejection='too fast', protective_stop=False)
    for field, n in (('reference', 6), ('feedback', 6), ('error', 6), ('error_rate', 6),
                     ('command', 7)):
        setattr(msg, field, [0.0] * n)
    variable = ('reference', 'feedback', 'error', 'error_rate', 'command', 'error_rms',
                'error_max', 'saturation_fraction', 'loop_rate', 'cycles')
    writer = sz.MessageWriter(msg, variable)
    for k in range(3):
        values = {f: rng.normal(size=len(getattr(msg, f))) for f in variable[:5]}
        values.update(error_rms=rng.random(), error_max=rng.random(),
                      saturation_fraction=0.25, loop_rate=999.5, cycles=10 ** 12 + k)
        data = writer.bytes(5 * 10 ** 9 + k, **values)
        for f, v in values.items():
            setattr(msg, f, v.tolist() if isinstance(v, np.ndarray) else v)
        msg.header.stamp.sec, msg.header.stamp.nanosec = 5, k
        assert deserialize_message(data, ControllerState) == msg
    cmd = JointCommand(controller='ctl', mode='velocity', name=['a', 'b'], data=[0.0, 0.0],
                       token=2 ** 63 + 5, max_age=0.004)
    writer = sz.MessageWriter(cmd, ['data'])
    data = writer.bytes(7, data=[1.5, -2.5])
    cmd.data, cmd.header.stamp.nanosec = [1.5, -2.5], 7
    assert deserialize_message(data, JointCommand) == cmd
    from std_msgs.msg import Int32MultiArray
    with pytest.raises(ValueError, match='only float64 sequences may vary'):
        sz.MessageWriter(Int32MultiArray(data=[1, 2]), ['data'])


def test_joint_trajectory_reader_reads_what_joint_reference_reads_and_refuses_the_same():
    """JointTrajectoryReader: the generator's bytes (after the first, read from the buffer)
    give the JointReference ``conversions.joint_reference`` gives for the message, names in
    another order included; a non-finite value or one beyond the limits is refused on the
    fast path with the same error; another layout, rclpy's own bytes and garbage go
    through the message."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from robot_control_py.model import load_robot
    robot = load_robot('panda')
    model = list(robot.joint_names)
    index = cv.JointIndex(model, 'panda')
    limits = cv.ReferenceLimits.from_robot(robot)
    rng = np.random.default_rng(11)
    home = np.asarray(robot.home)

    def expected(data, lim=limits):
        return cv.joint_reference(deserialize_message(data, JointTrajectory), index, lim)

    def same(a, b):
        for x, y in ((a.q, b.q), (a.dq, b.dq), (a.ddq, b.ddq)):
            np.testing.assert_array_equal(x, y)
    for order in (model, model[::-1]):
        reader = sz.JointTrajectoryReader(index)
        writer = sz.JointTrajectoryBytes(order)
        perm = [model.index(n) for n in order]
        for k in range(5):
            ref = JointReference(q=(home + 0.05 * rng.normal(size=7))[perm],
                                 dq=0.1 * rng.normal(size=7), ddq=0.1 * rng.normal(size=7))
            data = writer(ref, Time(sec=k, nanosec=7))
            same(reader(data, limits), expected(data))
            same(reader(data), expected(data, None))
            assert reader.stamp(data) == cv.stamp_seconds(Time(sec=k, nanosec=7))
            assert reader._size == len(data)
        for field, value, match in (('q', np.nan, 'non-finite positions'),
                                    ('ddq', np.inf, 'non-finite accelerations'),
                                    ('q', 10.0, None)):
            bad = JointReference(q=ref.q.copy(), dq=ref.dq, ddq=ref.ddq.copy())
            getattr(bad, field)[2] = value
            data = writer(bad, Time(sec=9))
            assert reader._known_layout(data)            # the fast path refuses it
            with pytest.raises(ValueError) as fast:
                reader(data, limits)
            with pytest.raises(ValueError) as slow:
                expected(data)
            assert str(fast.value) == str(slow.value)
            if match:
                assert match in str(fast.value)
    msg = JointTrajectory(joint_names=model, points=[JointTrajectoryPoint(
        positions=list(home))])                          # no velocities: another layout
    same(reader(serialize_message(msg), limits), cv.joint_reference(msg, index, limits))
    two = JointTrajectory(points=[JointTrajectoryPoint(positions=list(home))] * 2)
    with pytest.raises(ValueError, match='2 points'):
        reader(serialize_message(two))
    for garbage in (b'', b'\x00\x01\x00\x00' + bytes(7), bytes(range(200))):
        with pytest.raises(ValueError):
            reader(garbage)


def test_generator_set_points_as_bytes():
    """JointTrajectoryBytes and TaskReferenceBytes: the bytes deserialise to what
    conversions.joint_trajectory and conversions.task_reference_msg make, over a stream
    whose quaternion would flip sign without the previous one, and with new motion axes."""
    from builtin_interfaces.msg import Time
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory
    from robot_control_py.spatial import rpy_matrix
    from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg
    rng = np.random.default_rng(5)
    names_ = [f'j{i}' for i in range(7)]
    joint = sz.JointTrajectoryBytes(names_)
    task = sz.TaskReferenceBytes()
    previous = None
    for k in range(6):
        stamp = Time(sec=k, nanosec=1000 * k)
        ref = JointReference(q=rng.normal(size=7), dq=rng.normal(size=7),
                             ddq=rng.normal(size=7))
        assert deserialize_message(joint(ref, stamp), JointTrajectory) == \
            cv.joint_trajectory(ref, names_, stamp)
        axes = [True] * 6 if k < 3 else [True, True, False, True, True, True]
        tref = TaskReference(position=rng.normal(size=3),
                             rotation=rpy_matrix(np.array([0.0, 0.0, np.pi * (k - 2.5) / 3])),
                             twist=rng.normal(size=6), accel=rng.normal(size=6),
                             wrench=rng.normal(size=6), motion_axes=np.array(axes))
        expected, previous = cv.task_reference_msg(tref, stamp, previous)
        assert deserialize_message(task(tref, stamp), TaskReferenceMsg) == expected
        np.testing.assert_array_equal(task.quaternion, previous)
