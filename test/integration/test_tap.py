"""Publisher taps (robot_control_py.tap): a loop node writes what it publishes to a file of
its own, and ``recording.merge_taps`` puts every message into the recording and the run log,
with what may be missing said."""

import os
import warnings

import pytest
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from robot_control_py import names
from robot_control_py import recording as rec
from robot_control_py.base_node import LoopNode
from robot_control_py.tap import PublisherTap, RECORD_FILE, TappedPublisher

pytestmark = pytest.mark.ros


def joint_state(k, period=0.001):
    m = JointState(name=['j1', 'j2'], position=[0.1 * k, -0.1 * k], velocity=[0.0, 1.0],
                   effort=[2.0, 3.0])
    ns = int(round(k * period * 1e9))
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 1_000_000_000)
    return m


class TapNode(LoopNode):
    """A loop node with the record_file parameter, as the sim and the controllers have."""

    def __init__(self, context, path):
        super().__init__('tap_test', context=context,
                         parameter_overrides=[Parameter(RECORD_FILE.name, value=path)])
        self.declare_parameter(RECORD_FILE.name, '')
        self.states = self.create_publisher(JointState, names.JOINT_STATES, 10, tap=True)
        self.plain = self.create_publisher(JointState, '/untapped', 10)


def read(path, topic):
    with warnings.catch_warnings():
        warnings.simplefilter('ignore', DeprecationWarning)
        from mcap_ros2.reader import read_ros2_messages
    return [m.ros_msg for m in read_ros2_messages(path, topics=[topic])]


def test_a_tapped_node_writes_each_publish_and_the_merge_gives_them_all(ros_context, tmp_path):
    tap_path = str(tmp_path / 'node.mcap')
    node = TapNode(ros_context, tap_path)
    try:
        assert isinstance(node.states, TappedPublisher)
        assert not isinstance(node.plain, TappedPublisher)
        assert node.states.topic_name == names.JOINT_STATES     # the publisher's own
        # bytes (the loop nodes' hot path) and message objects, from t = 0 on
        for k in range(0, 500):
            m = joint_state(k)
            node.states.publish(serialize_message(m) if k % 2 else m)
            node.plain.publish(m)
    finally:
        node.destroy_node()                 # closes the tap
    out = str(tmp_path / 'recording.mcap')
    recording, log = rec.McapRecording(out), rec.RunLog()
    log.set_sim_time(9.0)                   # the launcher's log at the end of a run
    sequence, problems = rec.merge_taps([tap_path], recording, log)
    recording.close()
    assert problems == []
    assert list(sequence) == [names.JOINT_STATES]
    s = sequence[names.JOINT_STATES]
    assert (s.first, s.last, s.count, s.backwards) == (1, 500, 500, 0)
    # every message, in order, decodable from the merged file (full definitions written)
    got = read(out, names.JOINT_STATES)
    assert [m.position[0] for m in got] == pytest.approx([0.1 * k for k in range(500)])
    assert rec.read_topics(out) == {names.JOINT_STATES: ('sensor_msgs/msg/JointState', 500)}
    # the log times each state by its stamp, the one at sim time 0 included
    d = log.data()
    assert d.t.tolist() == pytest.approx([0.001 * k for k in range(500)])
    assert d.q[:, 1].tolist() == pytest.approx([-0.1 * k for k in range(500)])


def test_a_tap_that_was_not_closed_gives_what_it_holds_and_says_so(ros_context, tmp_path):
    tap = PublisherTap(str(tmp_path / 'sim.mcap'))
    node = LoopNode('tap_kill', context=ros_context)
    try:
        pub = tap.wrap(node.create_publisher(JointState, names.JOINT_STATES, 10))
        for k in range(20000):
            pub.publish(serialize_message(joint_state(k)))
        tap._file.flush()
        # what a killed node leaves: its buffer not written, a record cut in the middle,
        # no counts, no footer
        with open(tap.path, 'rb') as f:
            data = f.read()
        (tmp_path / 'killed.mcap').write_bytes(data[:len(data) // 2 + 7])
    finally:
        tap.close()
        node.destroy_node()
    log = rec.RunLog()
    sequence, problems = rec.merge_taps([str(tmp_path / 'killed.mcap'),
                                         str(tmp_path / 'never.mcap')], None, log)
    n = sequence[names.JOINT_STATES].count
    assert 0 < n < 20000 and sequence[names.JOINT_STATES].last == n   # a prefix, in order
    assert log.data().t.size == n
    assert any('killed.mcap is cut short' in p for p in problems), problems
    assert any('killed.mcap was not closed' in p for p in problems), problems
    assert any('no tap file never.mcap' in p for p in problems), problems
    # the closed one is whole
    sequence, problems = rec.merge_taps([tap.path])
    assert problems == [] and sequence[names.JOINT_STATES].count == 20000


def test_no_tap_without_a_file_and_a_clear_error_for_a_bad_one(ros_context, tmp_path):
    node = TapNode(ros_context, '')
    try:
        assert not isinstance(node.states, TappedPublisher)
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match=r"record_file '.*/no/such/dir/x.mcap': No such file"):
        TapNode(ros_context, str(tmp_path / 'no' / 'such' / 'dir' / 'x.mcap'))


def test_the_loop_nodes_declare_record_file_read_only():
    from robot_control_py.nodes.generator_specs import SPECS as GENERATOR
    from robot_control_py.nodes.joint_pid_controller import JointPidController
    from robot_sim_py.sim_node import SPECS as SIM
    for specs in (SIM, GENERATOR, JointPidController.parameter_specs()):
        spec = {s.name: s for s in specs}[names.RECORD_FILE_PARAM]
        assert spec.read_only and spec.default == ''
    assert os.path.basename(RECORD_FILE.name) == names.RECORD_FILE_PARAM


def test_a_message_is_wanted_by_a_tap_or_a_matched_subscription(ros_context, tmp_path):
    import time
    from rclpy.executors import SingleThreadedExecutor
    from robot_control_py.tap import wanted
    node = TapNode(ros_context, str(tmp_path / 'w.mcap'))
    try:
        assert wanted(node.states)                   # the tap writes every message
        assert not wanted(node.plain)                # nobody would receive it
        got = []
        node.create_subscription(JointState, '/untapped', got.append, 10)
        ex = SingleThreadedExecutor(context=ros_context)
        ex.add_node(node)
        deadline = time.monotonic() + 10.0
        while not wanted(node.plain) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert wanted(node.plain)
        node.plain.publish(joint_state(1))
        while not got and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert len(got) == 1                         # matched: it is delivered
        ex.remove_node(node)
        ex.shutdown()
    finally:
        node.destroy_node()
