"""Issue 13.2-13.4 and 13.7: what the suite accepts, checked against the robot.

References beyond the robot are rejected, counted, with the reason in ControllerState (the
previous reference kept); only the activated controller's commands reach the arm; unstable
gains are refused with the reason; pushes are bounded and a PoseGoal without an orientation
keeps the current one.
"""

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile

from robot_control_py import names
from robot_control_py.spatial import matrix_quaternion, rpy_matrix
from robot_control_py.testing import task_reference_msg
from robot_interfaces_msgs.msg import JointCommand
from robot_interfaces_msgs.srv import PoseGoal

pytestmark = pytest.mark.ros


def _rejected(rig, name, send, reason):
    """Send a bad reference; it is rejected with ``reason`` and the reference stays."""
    node = rig.controllers[name]
    before, ref_before = node.rejected_inputs, node.cycle.reference
    send()
    assert rig.run_until(lambda: node.rejected_inputs == before + 1, timeout=1.0), reason
    rig.run_for(0.01)
    assert reason in node.last_rejection, node.last_rejection
    state = rig.controller_state(name)
    assert reason in state.last_rejection and state.rejected_inputs == before + 1
    assert node.cycle.reference is ref_before


def test_joint_references_beyond_the_robot_are_rejected_with_the_reason(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.COMPUTED_TORQUE])
    home = rig.q
    lim = rig.sim.core.robot
    far = home.copy()
    far[0] = 5.0                                     # panda_joint1's range is +-2.90
    _rejected(rig, names.COMPUTED_TORQUE, lambda: rig.send_joint_reference(far),
              'panda_joint1 = 5.0000 rad is outside its range')
    huge = home.copy()
    huge[2] = 1e12
    _rejected(rig, names.COMPUTED_TORQUE, lambda: rig.send_joint_reference(huge),
              'panda_joint3 = 1000000000000.0000 rad is outside')
    fast = np.zeros(7)
    fast[1] = 1.5 * lim.velocity_limit[1]
    _rejected(rig, names.COMPUTED_TORQUE, lambda: rig.send_joint_reference(home, dq=fast),
              'panda_joint2 velocity')
    sharp = np.zeros(7)
    sharp[6] = 1e3
    _rejected(rig, names.COMPUTED_TORQUE,
              lambda: rig.send_joint_reference(home, ddq=sharp), 'max_reference_acceleration')
    # Each reason was logged as it came (the last one is in the state); the arm held still.
    assert np.abs(rig.q - home).max() < 1e-3


def test_task_references_beyond_the_robot_are_rejected_with_the_reason(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.TASK_SPACE])
    down = (1.0, 0.0, 0.0, 0.0)                      # [x y z w]: the tool pointing down
    _rejected(rig, names.TASK_SPACE, lambda: rig.send_task_reference([5.0, 0.0, 0.5],
                                                                     quaternion=down),
              'beyond the reach')
    fast = task_reference_msg([0.4, 0.0, 0.5], quaternion=down)
    fast.twist.linear.x = 3.0
    _rejected(rig, names.TASK_SPACE, lambda: rig.publish(fast), 'max_reference_speed')
    _rejected(rig, names.TASK_SPACE,
              lambda: rig.send_task_reference([0.4, 0.0, 0.5], quaternion=(0.5, 0, 0, 0)),
              'norm')


def test_the_generator_refuses_goals_the_controllers_would_reject(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.COMPUTED_TORQUE], generator=True)
    rig.run_for(0.05)
    res = rig.pose_goal([5.0, 0.0, 0.5], duration=2.0)
    assert not res.accepted and 'reach' in res.message, res.message
    far = rig.q.copy()
    far[0] = 5.0
    res = rig.joint_goal([(2.0, far)])
    assert not res.accepted and 'panda_joint1' in res.message, res.message


# ---------------------------------------------------------------- commands

def test_only_the_activated_controller_is_obeyed_and_a_flood_goes_nowhere(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])
    sim = rig.sim
    rogue = rig.probe.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))
    rig.run_for(0.05)
    ignored, rejected = sim.ignored_commands, sim.rejected_commands
    # The shared topic: the sim does not even listen while a controller is activated.
    assert rogue.get_subscription_count() == 0
    t0, n0 = time.monotonic(), 0
    push = JointCommand(controller=names.JOINT_PID, mode=names.EFFORT, data=[40.0] * 7)
    while time.monotonic() - t0 < 1.0:              # a flood of about 10 kHz for 1 s
        rogue.publish(push)
        n0 += 1
        if n0 % 20 == 0:
            rig.ex.spin_once(timeout_sec=0.0)
    assert n0 > 1000
    rig.run_for(0.05)                                 # the loop goes on, undisturbed
    assert (sim.ignored_commands, sim.rejected_commands) == (ignored, rejected)
    assert np.abs(rig.effort - 40.0).min() > 1.0      # +40 N m was never applied
    assert rig.controllers[names.JOINT_PID].commanding


def test_a_second_publisher_on_the_command_topic_holds_the_arm(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.JOINT_PID])
    rig.run_for(0.02)
    sniffer = rig.probe.create_publisher(JointCommand, names.command_topic(names.JOINT_PID),
                                         QoSProfile(depth=10))
    assert rig.spin_until(lambda: 'publishers on' in rig.status[-1].message, timeout=5.0)
    steps = rig.sim.core.steps
    rig.spin_until(lambda: False, timeout=0.5)        # lockstep: nothing applied, no step
    assert rig.sim.core.steps == steps
    # Its commands (copying the controller's name and even its token) are held too.
    cmd = JointCommand(controller=names.JOINT_PID, mode=names.EFFORT, data=[40.0] * 7,
                       token=rig.controllers[names.JOINT_PID].switching.token)
    cmd.header.stamp = rig.states[-1].header.stamp
    sniffer.publish(cmd)
    rig.spin_until(lambda: False, timeout=0.2)
    assert rig.sim.core.steps == steps
    rig.probe.destroy_publisher(sniffer)
    assert rig.spin_until(lambda: rig.sim.core.steps > steps + 10, timeout=10.0)


def test_commands_beyond_twice_the_limit_are_rejected_not_clipped(sim_rig_factory):
    rig = sim_rig_factory(params={names.SIM_NODE: {'active_controller': '*'}}, active=False)
    pub = rig.probe.create_publisher(JointCommand, names.JOINT_COMMANDS, QoSProfile(depth=10))
    assert rig.spin_until(lambda: pub.get_subscription_count() > 0)
    limit = rig.sim.core.robot.effort_limit
    for value in (-1e12, 2.01 * limit[0]):
        cmd = JointCommand(controller='x', mode=names.EFFORT, data=[0.0] * 7)
        cmd.data[0] = float(value)
        cmd.header.stamp = rig.states[-1].header.stamp
        before = rig.sim.rejected_commands
        pub.publish(cmd)
        assert rig.spin_until(lambda: rig.sim.rejected_commands == before + 1)
        assert 'malformed' in rig.sim._last_rejection
    assert rig.sim.core.steps == 0                    # nothing was applied


# ---------------------------------------------------------------- gains

EXPLICIT = {'gain_mode': 'explicit'}


@pytest.mark.parametrize('node, setup, value, why', [
    (names.COMPUTED_TORQUE, {}, dict(natural_frequency=1000.0), 'range'),
    (names.COMPUTED_TORQUE, EXPLICIT, dict(kp=[1e7]), 'unstable'),
    (names.JOINT_PID, EXPLICIT, dict(kp=[1e6]), 'unstable'),
    (names.TASK_SPACE, EXPLICIT, dict(kp=[1e6]), 'unstable'),
    (names.IMPEDANCE, {}, dict(stiffness=[800.0, 800.0, 800.0, 4e3, 4e3, 4e3]), 'unstable'),
    (names.IMPEDANCE, {}, dict(joint_stiffness=[1e6]), 'unstable'),
    (names.HYBRID_FORCE, {}, dict(k_fp=[1.2]), 'k_fp < 1'),
    (names.HYBRID_FORCE, {}, dict(k_damp=[1e5]), 'velocity damping'),
    (names.TASK_SPACE, {}, dict(posture_frequency=900.0), 'range'),
])
def test_gains_that_make_the_sampled_loop_unstable_are_refused(sim_rig_factory, node, setup,
                                                               value, why):
    rig = sim_rig_factory(controllers=[node], active=False)
    if setup:
        assert all(r.successful for r in rig.set_parameters(node, **setup))
    before = {k: rig.controllers[node].get_parameter(k).value for k in value}
    results = rig.set_parameters(node, **value)
    assert not all(r.successful for r in results)
    reason = ' '.join(r.reason for r in results)
    assert why in reason, reason
    for k in value:                                   # nothing changed
        assert rig.controllers[node].get_parameter(k).value == before[k]


# ---------------------------------------------------------------- services

def test_pushes_beyond_the_bounds_are_refused(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.IMPEDANCE])
    for wrench, duration, why in (([500.0, 0, 0, 0, 0, 0], 0.1, 'max_push_force'),
                                  ([0, 0, 0, 50.0, 0, 0], 0.1, 'max_push_torque'),
                                  ([10.0, 0, 0, 0, 0, 0], 100.0, 'max_push_duration')):
        res = rig.push(wrench, duration)
        assert not res.success and why in res.message, res.message
    assert rig.push([10.0, 0, 0, 0, 0, 0], 0.1).success


def test_a_pose_goal_without_an_orientation_keeps_the_current_one(sim_rig_factory):
    rig = sim_rig_factory(controllers=[names.TASK_SPACE], generator=True)
    rig.run_for(0.05)
    dyn = rig.sim.core.dyn
    R0 = dyn.ee_pose(rig.q).rotation
    p0 = dyn.ee_pose(rig.q).translation
    # geometry_msgs/Pose's default orientation (0, 0, 0, 1): kept, not the identity
    req = PoseGoal.Request(duration=0.5)
    req.pose.position.x, req.pose.position.y, req.pose.position.z = p0 + [0.0, 0.03, 0.0]
    res = rig.call(PoseGoal, names.SRV_POSE_GOAL, req)
    assert res.accepted, res.message
    rig.run_for(1.0)
    R = dyn.ee_pose(rig.q).rotation
    assert np.abs(R - R0).max() < 2e-3
    # keep_orientation true ignores the orientation given
    req.keep_orientation = True
    req.pose.orientation.x, req.pose.orientation.w = 1.0, 0.0
    req.pose.position.y -= 0.03
    assert rig.call(PoseGoal, names.SRV_POSE_GOAL, req).accepted
    rig.run_for(1.0)
    assert np.abs(dyn.ee_pose(rig.q).rotation - R0).max() < 2e-3
    # a real orientation is taken: rotate the tool 0.2 rad about z
    target = rpy_matrix([0.0, 0.0, 0.2]) @ R0
    x, y, z, w = matrix_quaternion(target)
    req = PoseGoal.Request(duration=0.5)
    req.pose.position.x, req.pose.position.y, req.pose.position.z = p0
    req.pose.orientation.x, req.pose.orientation.y = x, y
    req.pose.orientation.z, req.pose.orientation.w = z, w
    assert rig.call(PoseGoal, names.SRV_POSE_GOAL, req).accepted
    rig.run_for(1.5)
    assert np.abs(dyn.ee_pose(rig.q).rotation - target).max() < 2e-3
