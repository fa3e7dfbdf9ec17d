"""description.KinematicTree: the transforms robot_state_publisher would publish, from the
URDF, against Pinocchio's forward kinematics of the same file and against hand-made trees."""

import math

import numpy as np
import pinocchio as pin
import pytest

from robot_control_py import names
from robot_control_py.description import KinematicTree, parse_urdf, robot_tree
from robot_control_py.model import load_robot, robot_names, urdf_path, urdf_text
from robot_control_py.spatial import quaternion_matrix


@pytest.mark.parametrize('name', robot_names())
def test_every_link_pose_matches_pinocchio(name):
    robot = load_robot(name)
    tree = robot_tree(robot)
    data = robot.model.createData()
    rng = np.random.default_rng(3)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    for q in [robot.home] + list(rng.uniform(lo, hi, size=(10, robot.n))):
        pin.framesForwardKinematics(robot.model, data, q)
        poses = tree.poses(q.tolist())
        for link in tree.links:
            M = data.oMf[robot.model.getFrameId(link)]
            p, R = poses[link]
            np.testing.assert_allclose(p, M.translation, atol=1e-12, err_msg=link)
            np.testing.assert_allclose(R, M.rotation, atol=1e-12, err_msg=link)
        # the EE and the flange (an added frame on the double pendulum) too
        for fid in (robot.ee_frame_id, robot.flange_frame_id):
            p, R = poses[robot.model.frames[fid].name]
            np.testing.assert_allclose(p, data.oMf[fid].translation, atol=1e-12)
            np.testing.assert_allclose(R, data.oMf[fid].rotation, atol=1e-12)


@pytest.mark.parametrize('name', robot_names())
def test_the_tree_covers_every_link_once_and_the_suite_frames(name):
    robot = load_robot(name)
    tree = robot_tree(robot)
    transforms = tree.transforms(robot.home)
    children = [t.child for t in transforms]
    assert len(children) == len(set(children))
    assert tree.root == names.WORLD_FRAME
    assert set(tree.links) <= set(children) | {names.WORLD_FRAME}
    assert tree.joints == robot.joint_names           # every actuated joint moves, in order
    ft = next(t for t in tree.static if t.child == names.FT_FRAME)
    assert ft.parent == robot.flange_frame
    np.testing.assert_array_equal(ft.translation, 0.0)
    np.testing.assert_array_equal(ft.rotation, [0.0, 0.0, 0.0, 1.0])
    for t in transforms:
        assert np.linalg.norm(t.rotation) == pytest.approx(1.0, abs=1e-12)


def test_panda_static_transforms_are_the_fixed_and_locked_joints():
    robot = load_robot('panda')
    tree = robot_tree(robot)
    by_joint = {t.joint: t for t in tree.static if t.joint}
    assert set(by_joint) == {'panda_joint8', 'panda_hand_joint', 'panda_hand_tcp_joint',
                             'panda_finger_joint1', 'panda_finger_joint2'}
    # URDF: panda_joint8 xyz 0 0 0.107, rpy 0; the fingers slide 0.02 m (locked) along +y
    # and -y of panda_hand, from xyz 0 0 0.0584.
    np.testing.assert_allclose(by_joint['panda_joint8'].translation, [0.0, 0.0, 0.107])
    np.testing.assert_allclose(by_joint['panda_finger_joint1'].translation,
                               [0.0, 0.02, 0.0584], atol=1e-12)
    np.testing.assert_allclose(by_joint['panda_finger_joint2'].translation,
                               [0.0, -0.02, 0.0584], atol=1e-12)
    world = next(t for t in tree.static if t.parent == names.WORLD_FRAME)
    assert world.child == 'panda_link0'
    np.testing.assert_array_equal(world.translation, 0.0)


def test_ur5_has_its_own_world_link_and_the_pendulum_its_tip():
    ur5 = robot_tree(load_robot('ur5'))
    assert ur5.root == 'world' and [t for t in ur5.static if t.joint == 'world_joint']
    assert not [t for t in ur5.static if t.parent == 'world' and not t.joint]
    pendulum = robot_tree(load_robot('double_pendulum'))
    tip = next(t for t in pendulum.static if t.child == 'tip')
    assert tip.parent == 'link2'
    np.testing.assert_array_equal(tip.translation, [0.0, 0.0, 0.2])


def test_the_description_is_the_file_the_models_are_built_from():
    for name in robot_names():
        text = urdf_text(name)
        assert text == open(urdf_path(name), encoding='utf-8').read()
        robot_name, links, joints = parse_urdf(text)
        assert set(load_robot(name).joint_names) <= {j.name for j in joints}
        assert links


TWO_JOINTS = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/><link name="a"/><link name="b"/>
  <joint name="turn" type="revolute">
    <parent link="base"/><child link="a"/>
    <origin xyz="1 0 0" rpy="0 0 1.5707963267948966"/>
    <axis xyz="0 0 2"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5"/>
    <axis xyz="1 0 0"/>
  </joint>
</robot>"""


def test_a_revolute_and_a_prismatic_joint_by_hand():
    theta, d = 0.3, 0.25
    # q in the order given, which is not the file's
    tree = KinematicTree(TWO_JOINTS, ['slide', 'turn'])
    assert tree.joints == ('slide', 'turn') and tree.root == 'base'
    (slide, turn) = tree.moving([d, theta])
    # turn: origin (1, 0, 0), rotation Rz(pi/2 + theta) about its (normalised) z axis
    yaw = math.pi / 2 + theta
    np.testing.assert_allclose(turn, [1.0, 0.0, 0.0, 0.0, 0.0, math.sin(yaw / 2),
                                      math.cos(yaw / 2)], atol=1e-15)
    # slide: (0, 0, 0.5) + d x in a's frame, no rotation
    np.testing.assert_allclose(slide, [d, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0], atol=1e-15)
    p, R = tree.poses([d, theta])['b']
    np.testing.assert_allclose(p, [1.0 + d * math.cos(yaw), d * math.sin(yaw), 0.5],
                               atol=1e-15)
    np.testing.assert_allclose(R, quaternion_matrix(turn[3:]), atol=1e-15)
    # locked: the slide becomes static at its locked position
    locked = KinematicTree(TWO_JOINTS, ['turn'], locked={'slide': 0.1}, world_frame='world')
    assert locked.joints == ('turn',) and locked.root == 'world'
    [slide_t] = [t for t in locked.static if t.joint == 'slide']
    np.testing.assert_allclose(slide_t.translation, [0.1, 0.0, 0.5])


@pytest.mark.parametrize('text, joints, why', [
    ('<robt name="x"/>', [], 'not a URDF'),
    ('<robot', [], 'not valid XML'),
    (TWO_JOINTS, ['turn'], "moving joints without a position: ['slide']"),
    (TWO_JOINTS.replace('prismatic', 'floating'), ['turn'], "type 'floating'"),
    (TWO_JOINTS.replace('<link name="b"/>', '<link name="b"/><link name="c"/>'),
     ['turn', 'slide'], 'one root'),
    (TWO_JOINTS.replace('xyz="0 0 2"', 'xyz="0 0 0"'), ['turn', 'slide'], 'zero axis'),
])
def test_bad_descriptions_are_refused_with_the_reason(text, joints, why):
    with pytest.raises(ValueError, match=why.replace('[', r'\[').replace(']', r'\]')):
        KinematicTree(text, joints)
