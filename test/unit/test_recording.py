"""Recording without rclpy: message definitions, the MCAP writer and the run log."""

import re
from types import SimpleNamespace as NS
import warnings

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from robot_control_py import names, recording as rec
from robot_control_py.conversions import cdr_stamp

with warnings.catch_warnings():     # mcap-ros2-support 0.6 warns about itself on import
    warnings.simplefilter('ignore', DeprecationWarning)
    from mcap_ros2.reader import read_ros2_messages

TASK_DEPS = {'std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Pose',
             'geometry_msgs/Point', 'geometry_msgs/Quaternion', 'geometry_msgs/Twist',
             'geometry_msgs/Vector3', 'geometry_msgs/Accel', 'geometry_msgs/Wrench'}


def deps(text):
    return re.findall(r'^MSG: (\S+)$', text, flags=re.MULTILINE)


def test_definition_lists_every_dependency_once_after_the_main_type():
    text = rec.message_definition('robot_interfaces_msgs/msg/TaskReference')
    found = deps(text)
    assert sorted(found) == sorted(TASK_DEPS)          # each once, none missing
    main = text.split('=' * 80)[0]
    assert 'bool[6] motion_axes' in main and 'MSG:' not in main
    # relative names inside a package (Pose: "Point position") resolve to that package
    assert 'geometry_msgs/Point' in found


def test_definition_of_nested_arrays_and_constants():
    text = rec.message_definition('trajectory_msgs/msg/JointTrajectory')
    assert set(deps(text)) == {'std_msgs/Header', 'builtin_interfaces/Time',
                               'trajectory_msgs/JointTrajectoryPoint',
                               'builtin_interfaces/Duration'}
    assert rec._field_types('uint8 A=1\nstring<=10 s\nfoo/Bar[<=3] x  # c\nBaz[] y 0\n',
                            'pkg') == ['foo/Bar', 'pkg/Baz']


def test_definition_decodes_what_it_encodes():
    """mcap_ros2's own parser accepts the text and round-trips a ControllerState."""
    name = 'robot_interfaces_msgs/msg/ControllerState'
    text = rec.message_definition(name)
    encode = serialize_dynamic(name, text)[name]
    decode = generate_dynamic(name, text)[name]
    msg = {'header': {'stamp': {'sec': 3, 'nanosec': 5}, 'frame_id': 'w'},
           'controller': 'c', 'error': [0.1, -0.2], 'cycles': 42, 'active': True}
    out = decode(encode(msg))
    assert out.header.stamp.sec == 3 and out.error == [0.1, -0.2] and out.cycles == 42


def test_unknown_types_are_refused_with_the_reason():
    with pytest.raises(FileNotFoundError, match='no_such_pkg/msg/Nothing.msg'):
        rec.message_definition('no_such_pkg/msg/Nothing')
    with pytest.raises(ValueError, match='pkg/msg/Type'):
        rec.split_type('JointState')


def test_mcap_file_reads_back_with_mcap_ros2(tmp_path):
    path = str(tmp_path / 'x.mcap')
    r = rec.McapRecording(path)
    name = 'sensor_msgs/msg/JointState'
    encode = serialize_dynamic(name, rec.message_definition(name))[name]
    r.add_topic('/joint_states', name)
    assert r.add_topic('/joint_states', name) == r.add_topic('/joint_states', name)
    for k in range(5):
        r.write('/joint_states', encode({'header': {'stamp': {'sec': k, 'nanosec': 0}},
                                         'name': ['a'], 'position': [0.1 * k]}),
                log_time_ns=1000 + k)
    r.add_metadata('run', {'scenario': 'joint_step'})
    r.close()
    r.write('/joint_states', b'ignored after close')
    msgs = list(read_ros2_messages(path))
    assert [m.ros_msg.header.stamp.sec for m in msgs] == [0, 1, 2, 3, 4]
    assert msgs[3].ros_msg.position == [pytest.approx(0.3)]
    assert rec.read_topics(path) == {'/joint_states': (name, 5)}


def stamp(t):
    sec = int(t)
    return NS(stamp=NS(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id='world')


def joint_state(t, q):
    return NS(header=stamp(t), name=['j1', 'j2'], position=q, velocity=[0.0, 0.0],
              effort=[1.0, 2.0])


def test_run_log_orders_samples_and_pads_bad_rows():
    log = rec.RunLog()
    log.on_joint_state(joint_state(0.002, [0.2, 0.0]))
    log.on_joint_state(joint_state(0.001, [0.1, 0.0]))     # late arrival
    log.on_joint_state(joint_state(0.003, [0.3]))          # wrong size: kept as NaN
    d = log.data()
    np.testing.assert_allclose(d.t, [0.001, 0.002, 0.003])
    np.testing.assert_allclose(d.q[:2, 0], [0.1, 0.2])
    assert np.isnan(d.q[2]).all()
    assert log.sim_time == pytest.approx(0.003) and log.samples == 3


def test_a_run_without_status_or_references_clips_to_empty_arrays():
    """A recording that holds no /sim/status (the recorder found it late) still clips."""
    log = rec.RunLog()
    for k in range(5):
        log.on_joint_state(joint_state(0.001 * (k + 1), [0.1 * k, 0.0]))
    d = rec.clip(log.data(), 0.002, 0.004)
    np.testing.assert_allclose(d.t, [0.002, 0.003, 0.004])
    assert d.status_t.size == d.status_rtf.size == d.ref_t.size == d.wrench_t.size == 0
    assert all(v.size == 0 for v in d.status.values())


def test_run_log_uses_sim_time_for_wall_clock_stamps():
    log = rec.RunLog()
    log.on_clock(NS(clock=NS(sec=2, nanosec=500_000_000)))
    wrench = NS(header=stamp(1.7e9), wrench=NS(force=NS(x=1.0, y=2.0, z=3.0),
                                               torque=NS(x=0.0, y=0.0, z=0.0)))
    wrench.header.frame_id = names.FT_FRAME
    log.on_wrench(wrench)
    d = log.data()
    assert d.wrench_t.tolist() == [2.5] and d.wrench[0, :3].tolist() == [1.0, 2.0, 3.0]
    assert d.wrench_frame == names.FT_FRAME


def test_run_log_controller_state_and_active_events():
    log = rec.RunLog()
    h = log.handler('/computed_torque_controller/controller_state')
    msg = NS(header=stamp(1.0), controller='computed_torque_controller', law='ct',
             active=True, command_mode='effort', axis_names=['j1'], reference=[1.0],
             feedback=[0.9], error=[0.1], error_rate=[0.0], joint_names=['j1'],
             command=[5.0], error_rms=0.1, error_max=0.2, saturation_fraction=0.0,
             loop_rate=999.0, cycles=7, rejected_inputs=0)
    h(msg)
    status = NS(sim_time=1.5, real_time_factor=0.8, achieved_rate=800.0,
                active_controller='computed_torque_controller')
    log.handler(names.SIM_STATUS)(status)
    log.handler(names.SIM_STATUS)(status)                   # no change: no new event
    log.handler(names.ACTIVE_CONTROLLER)(NS(data='joint_pid_controller'))
    d = log.data()
    c = d.controllers['computed_torque_controller']
    assert c['t'].tolist() == [1.0] and c['loop_rate'].tolist() == [999.0]
    assert c['law'] == 'ct' and c['axis_names'] == ['j1']
    assert d.active_events == [(1.5, 'computed_torque_controller'),
                               (1.5, 'joint_pid_controller')]
    assert log.latest['error']['computed_torque_controller'] == pytest.approx(0.1)
    assert log.latest['rtf'] == 0.8
    assert log.handler('/rosout') is None


def test_joint_reference_uses_the_first_point():
    log = rec.RunLog()
    point = NS(positions=[0.5, 0.6], velocities=[], accelerations=[],
               time_from_start=NS(sec=0, nanosec=0))
    log.on_joint_reference(NS(header=stamp(0.25), points=[point]))
    log.on_joint_reference(NS(header=stamp(0.3), points=[]))      # ignored
    d = log.data()
    assert d.ref_t.tolist() == [0.25] and d.ref_q.tolist() == [[0.5, 0.6]]
    assert d.ref_dq.tolist() == [[0.0, 0.0]]


def test_raw_messages_are_kept_as_bytes_and_decoded_after_the_run():
    """add_raw: the live values at once (sim time from the stamp bytes, the status), the
    rest decoded by data() as the handlers would, with the sim time of their arrival."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.serialization import serialize_message
    from robot_interfaces_msgs.msg import ControllerState, SimStatus
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    def js(k):
        m = JointState(name=['j1', 'j2'], position=[0.1 * k, 0.0], velocity=[0.0, 0.0],
                       effort=[1.0, 2.0])
        m.header.stamp.sec, m.header.stamp.nanosec = 1, 1_000_000 * k
        return m
    log = rec.RunLog()
    for k in range(1, 4):
        data = serialize_message(js(k))
        assert cdr_stamp(data) == pytest.approx(1.0 + 0.001 * k)
        log.add_raw(names.JOINT_STATES, data, JointState)
    assert log.sim_time == pytest.approx(1.003) and log.samples == 3
    w = WrenchStamped()
    w.header.stamp.sec = 1_700_000_000                       # wall clock: not sim time
    w.wrench.force.z = -5.0
    log.add_raw(names.WRENCH, serialize_message(w), WrenchStamped)
    clock = Clock()
    clock.clock.sec = 2
    log.add_raw(names.CLOCK, serialize_message(clock), Clock)
    assert log.sim_time == 2.0                               # the clock, before any decode
    status = SimStatus(sim_time=2.0, real_time_factor=0.5, achieved_rate=500.0,
                       active_controller='joint_pid_controller', commands_in_time=0.25,
                       holding=True, overruns=3, target_rate=1000.0)
    log.add_raw(names.SIM_STATUS, serialize_message(status), SimStatus)
    assert log.latest['active'] == 'joint_pid_controller'    # handled at once
    cs = ControllerState(controller='joint_pid_controller', active=True, error=[0.3, 0.4],
                         cycles=9)
    cs.header.stamp.sec = 2
    log.add_raw('/joint_pid_controller/controller_state', serialize_message(cs),
                ControllerState)
    assert log.latest['error']['joint_pid_controller'] == pytest.approx(0.5)
    log.add_raw('/rosout', b'not kept', object)              # ignored
    d = log.data()
    assert d.t.tolist() == pytest.approx([1.001, 1.002, 1.003])
    assert d.q[:, 0].tolist() == pytest.approx([0.1, 0.2, 0.3]) and log.samples == 3
    # the wall-stamped wrench gets the sim time when it arrived (1.003), not the later 2.0
    assert d.wrench_t.tolist() == pytest.approx([1.003]) and d.wrench[0, 2] == -5.0
    assert d.status['commands_in_time'].tolist() == [0.25]
    assert d.status['holding'].tolist() == [True] and d.status['overruns'].tolist() == [3]
    assert d.status['target_rate'].tolist() == [1000.0]
    assert d.controllers['joint_pid_controller']['cycles'].tolist() == [9]
    assert log.decode_pending() == 0                         # nothing left


def test_starts_with_stamp_and_sequence_track():
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    assert rec.starts_with_stamp(JointState) and rec.starts_with_stamp(Clock)
    assert not rec.starts_with_stamp(String)
    track = rec.SequenceTrack()
    for seq in (3, 4, 6):
        track.add(seq)
    assert (track.sent, track.count, track.exact) == (4, 3, True)
    track.add(2)
    assert not track.exact and track.sent == 5


def test_the_reader_profile_is_written_once_and_a_users_own_wins(tmp_path):
    env = {}
    path = rec.use_reader_profile(str(tmp_path), env)
    assert env[rec.PROFILE_ENV] == path and '<max_samples>1000000' in open(path).read()
    assert rec.use_reader_profile(str(tmp_path / 'b'), {rec.PROFILE_ENV: 'mine.xml'}) is None
