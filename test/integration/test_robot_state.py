"""/robot_description, /tf_static and /tf from the sim node, through real DDS (SimRig).

What robot_state_publisher users rely on: the description is latched (a late subscriber
gets it) and is the URDF file the sim runs; /tf_static holds the fixed joints (and the
locked fingers, world -> base and the sensor frame); /tf composed from the world to the
end effector is Pinocchio's forward kinematics of the /joint_states with the same stamp;
/tf comes at ``tf_rate`` messages per second of sim time.
"""

import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from robot_control_py import names
from robot_control_py.conversions import stamp_nanoseconds
from robot_control_py.model import load_robot, urdf_path
from robot_control_py.spatial import quaternion_matrix
from robot_sim_py.tf_publisher import LATCHED, TF_QOS

pytestmark = pytest.mark.ros

PANDA_STATIC = {('world', 'panda_link0'), ('panda_link7', 'panda_link8'),
                ('panda_link8', 'panda_hand'), ('panda_hand', 'panda_hand_tcp'),
                ('panda_hand', 'panda_leftfinger'), ('panda_hand', 'panda_rightfinger'),
                ('panda_link8', names.FT_FRAME)}


def listen(rig, name='tf_listener'):
    """A node of the rig's subscribing to the three topics, as RViz would."""
    node = rig.create_node(name)
    got = {names.TF: [], names.TF_STATIC: [], names.ROBOT_DESCRIPTION: []}
    node.create_subscription(TFMessage, names.TF, got[names.TF].append, TF_QOS)
    node.create_subscription(TFMessage, names.TF_STATIC, got[names.TF_STATIC].append,
                             LATCHED)
    node.create_subscription(String, names.ROBOT_DESCRIPTION,
                             got[names.ROBOT_DESCRIPTION].append, LATCHED)
    return got


def pose(transform):
    """(p, R) of a geometry_msgs/TransformStamped."""
    t, r = transform.transform.translation, transform.transform.rotation
    return np.array([t.x, t.y, t.z]), quaternion_matrix([r.x, r.y, r.z, r.w])


def compose(edges, frame, root='world'):
    """Pose of ``frame`` in ``root`` from child -> TransformStamped edges."""
    p, R = np.zeros(3), np.eye(3)
    while frame != root:
        t = edges[frame]
        pt, Rt = pose(t)
        p, R = pt + Rt @ p, Rt @ R
        frame = t.header.frame_id
    return p, R


@pytest.mark.sim_rig(controllers=[names.JOINT_PID])
def test_late_joiners_get_the_description_and_the_static_transforms(sim_rig):
    rig = sim_rig
    rig.run_for(0.2)                       # the sim published them 0.2 s of sim time ago
    got = listen(rig)
    assert rig.spin_until(lambda: got[names.ROBOT_DESCRIPTION] and got[names.TF_STATIC],
                          timeout=10.0)
    rig.run_for(0.05)
    # once each, latched
    assert len(got[names.ROBOT_DESCRIPTION]) == 1 and len(got[names.TF_STATIC]) == 1
    text = got[names.ROBOT_DESCRIPTION][0].data
    assert text == open(urdf_path('panda'), encoding='utf-8').read()
    urdf = ET.fromstring(text)
    assert urdf.tag == 'robot' and urdf.get('name') == 'panda'
    links = {link.get('name') for link in urdf.findall('link')}
    assert {'panda_link0', 'panda_link8', 'panda_hand_tcp', 'panda_leftfinger'} <= links
    static = got[names.TF_STATIC][0].transforms
    assert {(t.header.frame_id, t.child_frame_id) for t in static} == PANDA_STATIC
    by_child = {t.child_frame_id: t for t in static}
    # the URDF's numbers: panda_joint8 xyz 0 0 0.107; the fingers locked at 0.02 m along
    # +-y of panda_hand from xyz 0 0 0.0584; world and the sensor frame coincide with theirs
    np.testing.assert_allclose(pose(by_child['panda_link8'])[0], [0.0, 0.0, 0.107])
    np.testing.assert_allclose(pose(by_child['panda_leftfinger'])[0], [0.0, 0.02, 0.0584],
                               atol=1e-12)
    np.testing.assert_allclose(pose(by_child['panda_rightfinger'])[0], [0.0, -0.02, 0.0584],
                               atol=1e-12)
    for child in ('panda_link0', names.FT_FRAME):
        p, R = pose(by_child[child])
        np.testing.assert_array_equal(p, 0.0)
        np.testing.assert_array_equal(R, np.eye(3))
    # every link of the URDF has a transform (static or moving): RViz can draw all of it
    rig.spin_until(lambda: got[names.TF], timeout=5.0)
    moving = {t.child_frame_id for t in got[names.TF][-1].transforms}
    assert links <= moving | set(by_child) | {'panda_link0'}


@pytest.mark.sim_rig(controllers=[names.JOINT_PID])
def test_tf_from_world_to_the_ee_is_pinocchios_fk_of_the_joint_states(sim_rig):
    rig = sim_rig
    got = listen(rig)
    rig.spin_until(lambda: got[names.TF_STATIC], timeout=10.0)
    rig.run_for(0.02)
    # a step of 0.15 rad on every joint (0.3 rad would trip the protective stop: joint 5
    # would reach 2.7 rad/s under the default gains)
    rig.send_joint_reference(rig.q + 0.15 * np.array([1, -1, 1, 1, -1, 1, 1]))
    rig.run_for(0.3)
    assert not rig.status[-1].protective_stop
    robot = load_robot('panda')
    data = robot.model.createData()
    states = {stamp_nanoseconds(s.header.stamp): np.array(s.position) for s in rig.states}
    static = {t.child_frame_id: t for t in got[names.TF_STATIC][0].transforms}
    checked, qs = 0, []
    for msg in got[names.TF]:
        assert [t.child_frame_id for t in msg.transforms] == [
            f'panda_link{i}' for i in range(1, 8)]
        assert [t.header.frame_id for t in msg.transforms] == [
            f'panda_link{i}' for i in range(7)]
        [ns] = {stamp_nanoseconds(t.header.stamp) for t in msg.transforms}
        q = states[ns]                            # a /joint_states with the same stamp
        edges = dict(static)
        edges.update({t.child_frame_id: t for t in msg.transforms})
        pin.framesForwardKinematics(robot.model, data, q)
        for frame in ('panda_hand_tcp', 'panda_link4', names.FT_FRAME):
            fid = robot.model.getFrameId(robot.flange_frame if frame == names.FT_FRAME
                                         else frame)
            p, R = compose(edges, frame)
            np.testing.assert_allclose(p, data.oMf[fid].translation, atol=1e-9, rtol=0)
            np.testing.assert_allclose(R, data.oMf[fid].rotation, atol=1e-9, rtol=0)
        checked += 1
        qs.append(q)
    assert checked >= 25                          # 100 Hz over 0.3 s
    assert np.abs(qs[-1] - qs[0]).min() > 0.01    # and the arm moved meanwhile


@pytest.mark.sim_rig(controllers=[names.JOINT_PID])
def test_tf_comes_at_tf_rate_messages_per_second_of_sim_time(sim_rig):
    rig = sim_rig
    got = listen(rig)
    rig.spin_until(lambda: got[names.TF_STATIC], timeout=10.0)
    for rate in (100.0, 250.0):
        assert rig.set_parameters(names.SIM_NODE, tf_rate=rate)[0].successful
        start = stamp_nanoseconds(rig.states[-1].header.stamp)
        rig.run_for(1.1)
        period = int(round(1e9 / rate))
        t0 = (start // period + 2) * period       # a window of 1 s of sim time after it
        stamps = [stamp_nanoseconds(m.transforms[0].header.stamp) for m in got[names.TF]]
        window = [t for t in stamps if t0 <= t < t0 + 10 ** 9]
        assert len(window) == rate, (rate, len(window))
        assert set(np.diff(window)) == {period}   # on the grid of 1/rate, no gap
        got[names.TF].clear()
    assert rig.set_parameters(names.SIM_NODE, tf_rate=0.0)[0].successful
    rig.run_for(0.01)
    got[names.TF].clear()
    rig.run_for(0.1)
    assert got[names.TF] == []                    # 0 = off


@pytest.mark.parametrize('robot', ['panda', 'ur5', 'double_pendulum'])
def test_the_patched_tf_bytes_are_the_serialized_message(ros_context, robot):
    """The loop writes stamps and numbers into a CDR template; it must decode to the filled
    message of the fallback path, every field equal (the padding bytes may differ)."""
    import rclpy
    from rclpy.serialization import deserialize_message
    from robot_sim_py.tf_publisher import RobotStatePublisher
    node = rclpy.create_node('tf_bytes', context=ros_context)
    try:
        pub = RobotStatePublisher(node, load_robot(robot), 100.0)
        assert pub._layout is not None            # the fast path is the one in use
        rng = np.random.default_rng(7)
        for t_ns in (0, 1_000_000, 123_456_789_012, 2 ** 31 * 10 ** 9 - 1):
            q = rng.uniform(-3.0, 3.0, len(pub.tree.joints))
            fast = pub.tf_message(t_ns, q)
            layout, pub._layout = pub._layout, None
            slow = pub.tf_message(t_ns, q)
            pub._layout = layout
            assert isinstance(fast, bytes) and isinstance(slow, TFMessage)
            assert deserialize_message(fast, TFMessage) == slow
    finally:
        node.destroy_node()
