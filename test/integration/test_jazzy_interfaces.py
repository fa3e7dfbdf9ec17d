"""tf2_msgs and control_msgs, built in the repo from the Jazzy definitions, match Jazzy.

The expected fields below are read off the Jazzy interface files (ros2/geometry2 0.36.4,
ros-controls/control_msgs 5.8.0), written in rosidl's type names (float64 -> double,
bool -> boolean, T[] -> sequence<T>). The DDS tests prove that the wheels' rclpy carries
these types, the action typesupport included.
"""

import json
import os

import pytest
import rclpy
from rclpy.action import ActionClient, ActionServer
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.task import Future

from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import (JointComponentTolerance, JointTolerance,
                              JointTrajectoryControllerState)
from control_msgs.srv import QueryTrajectoryState
from geometry_msgs.msg import TransformStamped
from tf2_msgs.action import LookupTransform
from tf2_msgs.msg import TF2Error, TFMessage
from tf2_msgs.srv import FrameGraph
from trajectory_msgs.msg import JointTrajectoryPoint

from conftest import VENV, spin_until

TRAJ_POINT = 'trajectory_msgs/JointTrajectoryPoint'
MULTI_POINT = 'trajectory_msgs/MultiDOFJointTrajectoryPoint'

JAZZY_FIELDS = {
    TFMessage: {'transforms': 'sequence<geometry_msgs/TransformStamped>'},
    TF2Error: {'error': 'uint8', 'error_string': 'string'},
    FrameGraph.Request: {},
    FrameGraph.Response: {'frame_yaml': 'string'},
    LookupTransform.Goal: {
        'target_frame': 'string', 'source_frame': 'string',
        'source_time': 'builtin_interfaces/Time', 'timeout': 'builtin_interfaces/Duration',
        'target_time': 'builtin_interfaces/Time', 'fixed_frame': 'string',
        'advanced': 'boolean'},
    LookupTransform.Result: {'transform': 'geometry_msgs/TransformStamped',
                             'error': 'tf2_msgs/TF2Error'},
    LookupTransform.Feedback: {},
    FollowJointTrajectory.Goal: {
        'trajectory': 'trajectory_msgs/JointTrajectory',
        'multi_dof_trajectory': 'trajectory_msgs/MultiDOFJointTrajectory',
        'path_tolerance': 'sequence<control_msgs/JointTolerance>',
        'component_path_tolerance': 'sequence<control_msgs/JointComponentTolerance>',
        'goal_tolerance': 'sequence<control_msgs/JointTolerance>',
        'component_goal_tolerance': 'sequence<control_msgs/JointComponentTolerance>',
        'goal_time_tolerance': 'builtin_interfaces/Duration'},
    FollowJointTrajectory.Result: {'error_code': 'int32', 'error_string': 'string'},
    FollowJointTrajectory.Feedback: {
        'header': 'std_msgs/Header', 'joint_names': 'sequence<string>',
        'desired': TRAJ_POINT, 'actual': TRAJ_POINT, 'error': TRAJ_POINT,
        'multi_dof_joint_names': 'sequence<string>', 'multi_dof_desired': MULTI_POINT,
        'multi_dof_actual': MULTI_POINT, 'multi_dof_error': MULTI_POINT},
    JointTrajectoryControllerState: {
        'header': 'std_msgs/Header', 'joint_names': 'sequence<string>',
        'reference': TRAJ_POINT, 'feedback': TRAJ_POINT, 'error': TRAJ_POINT,
        'output': TRAJ_POINT, 'multi_dof_joint_names': 'sequence<string>',
        'multi_dof_reference': MULTI_POINT, 'multi_dof_feedback': MULTI_POINT,
        'multi_dof_error': MULTI_POINT, 'multi_dof_output': MULTI_POINT,
        'speed_scaling_factor': 'double'},
    QueryTrajectoryState.Request: {'time': 'builtin_interfaces/Time'},
    QueryTrajectoryState.Response: {
        'success': 'boolean', 'message': 'string', 'name': 'sequence<string>',
        'position': 'sequence<double>', 'velocity': 'sequence<double>',
        'acceleration': 'sequence<double>'},
    JointTolerance: {'name': 'string', 'position': 'double', 'velocity': 'double',
                     'acceleration': 'double'},
    JointComponentTolerance: {'joint_name': 'string', 'component': 'uint16',
                              'position': 'double', 'velocity': 'double',
                              'acceleration': 'double'},
}

JAZZY_CONSTANTS = {
    TF2Error: {'NO_ERROR': 0, 'LOOKUP_ERROR': 1, 'CONNECTIVITY_ERROR': 2,
               'EXTRAPOLATION_ERROR': 3, 'INVALID_ARGUMENT_ERROR': 4, 'TIMEOUT_ERROR': 5,
               'TRANSFORM_ERROR': 6},
    FollowJointTrajectory.Result: {'SUCCESSFUL': 0, 'INVALID_GOAL': -1, 'INVALID_JOINTS': -2,
                                   'OLD_HEADER_TIMESTAMP': -3, 'PATH_TOLERANCE_VIOLATED': -4,
                                   'GOAL_TOLERANCE_VIOLATED': -5},
    JointComponentTolerance: {'X_AXIS': 1, 'Y_AXIS': 2, 'Z_AXIS': 3, 'TRANSLATION': 4,
                              'ROTATION': 5},
}

# RIHS01 type hashes. TFMessage's is the one a Jazzy install announces on the wire: it is in
# the rmw_zenoh liveliness tokens that ZettaScaleLabs/zenoh-ros-examples
# (rmw_zenoh/zenoh_sub.cxx) declares to join a Jazzy graph. No published hash of
# control_msgs was found; these are the ones rosidl 4.6.6 (Jazzy) computes from the
# unchanged 5.8.0 files, pinned so that a change of definition or dependency shows.
JAZZY_TF_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'
PINNED_HASHES = {
    'tf2_msgs/msg/TFMessage': JAZZY_TF_HASH,
    'control_msgs/action/FollowJointTrajectory':
        'RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6',
    'control_msgs/action/FollowJointTrajectory_FeedbackMessage':
        'RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71',
    'control_msgs/msg/JointTolerance':
        'RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648',
    'control_msgs/msg/JointComponentTolerance':
        'RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4',
}


def _generated_hash(type_name, owner=None):
    """Hash of ``type_name`` in the type description rosidl installed for ``owner``."""
    pkg, kind, typ = (owner or type_name).split('/')
    path = os.path.join(VENV, 'share', pkg, kind, typ + '.json')
    with open(path) as f:
        hashes = {h['type_name']: h['hash_string'] for h in json.load(f)['type_hashes']}
    return hashes[type_name]


@pytest.mark.parametrize('cls', list(JAZZY_FIELDS), ids=lambda c: c.__name__)
def test_fields_and_types_are_the_jazzy_ones(cls):
    assert cls.get_fields_and_field_types() == JAZZY_FIELDS[cls]


@pytest.mark.parametrize('cls', list(JAZZY_CONSTANTS), ids=lambda c: c.__name__)
def test_constants_are_the_jazzy_ones(cls):
    for name, value in JAZZY_CONSTANTS[cls].items():
        assert getattr(cls, name) == value, name


@pytest.mark.parametrize('type_name', list(PINNED_HASHES))
def test_type_hashes(type_name):
    owner = ('control_msgs/action/FollowJointTrajectory' if 'Trajectory_' in type_name
             else None)
    assert _generated_hash(type_name, owner) == PINNED_HASHES[type_name]


@pytest.mark.parametrize('pkg,count', [('tf2_msgs', 4), ('control_msgs', 5)])
def test_every_interface_is_installed_and_indexed(pkg, count):
    """Each definition of src/<pkg> is in share/<pkg> as it is in the repo, and listed in
    the rosidl_interfaces index that `ros2 interface list/show` read."""
    src = os.path.join(os.path.dirname(__file__), '..', '..', 'src', pkg)
    files = sorted(os.path.join(kind, f) for kind in ('msg', 'srv', 'action')
                   if os.path.isdir(os.path.join(src, kind))
                   for f in os.listdir(os.path.join(src, kind)))
    assert len(files) == count
    index = os.path.join(VENV, 'share', 'ament_index', 'resource_index', 'rosidl_interfaces',
                         pkg)
    with open(index) as f:
        listed = set(f.read().split())
    for rel in files:
        assert rel in listed, rel
        with open(os.path.join(src, rel), 'rb') as a, \
                open(os.path.join(VENV, 'share', pkg, rel), 'rb') as b:
            assert a.read() == b.read(), rel


def test_tf_cdr_bytes_decode_with_the_jazzy_text():
    """The typesupport's CDR bytes decode, field by field, with an independent decoder
    (mcap_ros2, as Foxglove reads recordings) fed the installed Jazzy .msg text."""
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
    from robot_control_py.recording import message_definition
    name = 'tf2_msgs/msg/TFMessage'
    text = message_definition(name)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    t = TransformStamped()
    t.header.stamp.sec, t.header.stamp.nanosec = 175, 250
    t.header.frame_id, t.child_frame_id = 'world', 'panda_link1'
    t.transform.translation.z = 0.333
    t.transform.rotation.z, t.transform.rotation.w = 0.6, 0.8
    out = generate_dynamic(name, text)[name](serialize_message(TFMessage(transforms=[t, t])))
    assert len(out.transforms) == 2
    got = out.transforms[1]
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (175, 250)
    assert (got.header.frame_id, got.child_frame_id) == ('world', 'panda_link1')
    assert got.transform.translation.z == 0.333 and got.transform.rotation.w == 0.8
    # and back: bytes written from the text deserialize into the generated class
    back = deserialize_message(serialize_dynamic(name, text)[name](out), TFMessage)
    assert back == TFMessage(transforms=[t, t])


@pytest.mark.ros
def test_tf_message_round_trip_carries_the_jazzy_hash(executor):
    ctx = executor.context
    talker = rclpy.create_node('tf_talker', context=ctx)
    listener = rclpy.create_node('tf_listener', context=ctx)
    executor.add_node(talker)
    executor.add_node(listener)
    got = []
    listener.create_subscription(TFMessage, '/tf_msg_test', got.append, QoSProfile(depth=10))
    pub = talker.create_publisher(TFMessage, '/tf_msg_test', QoSProfile(depth=10))
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = 'world', 'link1'
    t.transform.translation.x, t.transform.rotation.w = 0.1, 1.0
    sent = TFMessage(transforms=[t])
    assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
    assert spin_until(executor, lambda: (pub.publish(sent), got)[1], timeout=10.0)
    assert got[0] == sent
    # the hash the typesupport announces in discovery, as a Jazzy subscriber sees it
    info = listener.get_publishers_info_by_topic('/tf_msg_test')
    assert [str(i.topic_type_hash) for i in info] == [JAZZY_TF_HASH]
    assert info[0].topic_type == 'tf2_msgs/msg/TFMessage'


@pytest.mark.ros
def test_frame_graph_service_round_trip(executor):
    ctx = executor.context
    server = rclpy.create_node('frame_graph_server', context=ctx)
    client_node = rclpy.create_node('frame_graph_client', context=ctx)
    executor.add_node(server)
    executor.add_node(client_node)

    def handle(request, response):
        response.frame_yaml = 'link1: {parent: world}\n'
        return response

    server.create_service(FrameGraph, '/tf2_frames_test', handle)
    client = client_node.create_client(FrameGraph, '/tf2_frames_test')
    assert spin_until(executor, client.service_is_ready)
    future = client.call_async(FrameGraph.Request())
    assert spin_until(executor, future.done)
    assert future.result().frame_yaml == 'link1: {parent: world}\n'


def _goal():
    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = ['j1', 'j2']
    for t, q in ((1, [0.1, -0.2]), (2, [0.3, -0.4])):
        p = JointTrajectoryPoint(positions=q, velocities=[0.0, 0.0])
        p.time_from_start = Duration(sec=t)
        goal.trajectory.points.append(p)
    goal.path_tolerance = [JointTolerance(name='j1', position=0.05)]
    goal.component_goal_tolerance = [JointComponentTolerance(
        joint_name='j2', component=JointComponentTolerance.ROTATION, position=0.01)]
    goal.goal_time_tolerance = Duration(sec=0, nanosec=500_000_000)
    return goal


@pytest.mark.ros
def test_follow_joint_trajectory_action_exchange(executor):
    """Goal accepted, feedback received, result returned: one in-process executor."""
    ctx = executor.context
    server_node = rclpy.create_node('fjt_server', context=ctx)
    client_node = rclpy.create_node('fjt_client', context=ctx)
    executor.add_node(server_node)
    executor.add_node(client_node)
    received, active = [], []
    finish = Future(executor=executor)

    async def execute(goal_handle):
        received.append(goal_handle.request)
        active.append(goal_handle)
        await finish                     # feedback flows from the timer meanwhile
        goal_handle.succeed()
        return FollowJointTrajectory.Result(
            error_code=FollowJointTrajectory.Result.SUCCESSFUL, error_string='done')

    feedback = FollowJointTrajectory.Feedback(joint_names=['j1', 'j2'])
    feedback.desired.positions = [0.1, -0.2]
    feedback.actual.positions = [0.09, -0.19]
    feedback.error.positions = [0.01, -0.01]

    def publish_feedback():
        for handle in active:
            if handle.is_active:
                handle.publish_feedback(feedback)

    ActionServer(server_node, FollowJointTrajectory, '/fjt_test/follow_joint_trajectory',
                 execute_callback=execute)
    server_node.create_timer(0.02, publish_feedback)
    client = ActionClient(client_node, FollowJointTrajectory,
                          '/fjt_test/follow_joint_trajectory')
    assert spin_until(executor, client.server_is_ready)
    feedbacks = []
    sent = _goal()
    send = client.send_goal_async(sent, feedback_callback=feedbacks.append)
    assert spin_until(executor, send.done)
    handle = send.result()
    assert handle.accepted
    assert spin_until(executor, lambda: feedbacks)
    finish.set_result(True)
    result = handle.get_result_async()
    assert spin_until(executor, result.done)

    assert received == [sent]
    assert feedbacks[0].feedback == feedback
    assert bytes(feedbacks[0].goal_id.uuid) == bytes(handle.goal_id.uuid)
    from action_msgs.msg import GoalStatus
    assert result.result().status == GoalStatus.STATUS_SUCCEEDED
    assert result.result().result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert result.result().result.error_string == 'done'
    info = client_node.get_publishers_info_by_topic(
        '/fjt_test/follow_joint_trajectory/_action/feedback')
    assert [str(i.topic_type_hash) for i in info] == [
        PINNED_HASHES['control_msgs/action/FollowJointTrajectory_FeedbackMessage']]
