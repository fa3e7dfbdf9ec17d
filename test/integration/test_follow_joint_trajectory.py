"""FollowJointTrajectory through the real nodes, driven by an rclpy ActionClient.

One process, one executor (``robot_control_py.testing.SimRig``): the sim in lockstep, the
computed-torque controller in control and the trajectory generator with ``sync_to_states``
hosting the action server at ros2_controllers' name. The client is the rig's probe node,
an ordinary ``rclpy.action.ActionClient``.
"""

import os
import re

import numpy as np
import pytest
import yaml

from control_msgs.action import FollowJointTrajectory

from robot_control_py import names
from robot_control_py.model import load_robot
from robot_control_py.testing import TrajectoryGoal, joint_tolerances
from robot_control_py.trajectory.follow_joint_trajectory import (PREEMPTED_STRING, GoalPoint,
                                                                 plan_goal)
from robot_control_py.trajectory.validation import PANDA_JOINT_LIMITS
from conftest import spin_until

pytestmark = [pytest.mark.ros,
              pytest.mark.sim_rig(controllers=[names.COMPUTED_TORQUE], generator=True)]
DOC = os.path.join(os.path.dirname(__file__), '..', '..', 'docs', 'trajectory.md')

R = FollowJointTrajectory.Result
ROBOT = load_robot('panda')
JOINTS = list(ROBOT.joint_names)
HOME = ROBOT.home.copy()
N = len(JOINTS)
#: Points (rad): from home through A, B and C in 0.9 s peaks at 86 % of panda_joint2's
#: acceleration limit.
Q_A = HOME + np.array([0.1, -0.05, 0.05, 0.075, 0.0, 0.05, 0.1])
Q_B = HOME + np.array([0.05, 0.05, -0.05, 0.025, 0.05, -0.05, 0.0])
Q_C = HOME + np.array([-0.05, 0.025, 0.0, -0.025, -0.05, 0.025, -0.05])
#: Set-point period of the generator (its default rate 500 Hz), s.
SETPOINT = 2e-3
#: The largest velocity change of a set-point stream within the acceleration limits, rad/s.
MAX_DV = PANDA_JOINT_LIMITS.acceleration * SETPOINT * 1.01


def stamp(msg):
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def seconds(duration):
    return duration.sec + 1e-9 * duration.nanosec


def references(rig, t0=-1.0):
    """(t, q, dq) of the /joint_reference stream from ``t0`` on."""
    msgs = [m for m in rig.joint_references if stamp(m) >= t0]
    return (np.array([stamp(m) for m in msgs]), np.array([m.points[0].positions for m in msgs]),
            np.array([m.points[0].velocities for m in msgs]))


def assert_smooth(rig, t0):
    """The set-point stream from ``t0`` on: velocity changes within the acceleration limits."""
    _, _, dq = references(rig, t0)
    jumps = np.abs(np.diff(dq, axis=0)).max(axis=0)
    assert np.all(jumps <= MAX_DV), jumps


def test_three_point_goal_reaches_its_end_within_goal_tolerance(sim_rig):
    """Points in reversed joint order, path tolerance 0.01 rad, goal tolerance 2 mrad: the goal
    SUCCEEDS; the set-points pass through each point at its time; feedback comes every
    1/action_monitor_rate = 0.05 s of sim time, in model joint order, with error = desired -
    actual and the actual acceleration = the backward difference of the measured velocity;
    the last feedback is within the goal tolerance and stopped (0.01 rad/s)."""
    rig = sim_rig
    rig.run_for(0.01)
    pts = [(0.3, Q_A), (0.6, Q_B), (0.9, Q_C)]
    rev = JOINTS[::-1]
    goal = rig.follow_joint_trajectory(
        [(t, q[::-1]) for t, q in pts], joint_names=rev,
        path_tolerance=joint_tolerances(rev, 0.01), goal_tolerance=joint_tolerances(rev, 2e-3),
        goal_time_tolerance=0.5)
    assert goal.status == TrajectoryGoal.SUCCEEDED, goal.error_string
    assert goal.error_code == R.SUCCESSFUL and goal.error_string == 'Goal successfully reached!'
    fb = goal.feedback
    assert len(fb) >= 18                                       # 0.9 s at 20 Hz
    t_fb = np.array([stamp(f) for f in fb])
    gaps = np.diff(t_fb)[:-1]                                  # the last one: the outcome
    assert np.all((gaps >= 0.05 - 1e-9) & (gaps <= 0.05 + SETPOINT + 1e-9)), gaps
    t0 = t_fb[0] - seconds(fb[0].desired.time_from_start)
    for f in fb:
        assert list(f.joint_names) == JOINTS
        d, a, e = f.desired, f.actual, f.error
        np.testing.assert_allclose(e.positions, np.subtract(d.positions, a.positions), atol=1e-12)
        np.testing.assert_allclose(e.velocities, np.subtract(d.velocities, a.velocities),
                                   atol=1e-12)
        assert seconds(d.time_from_start) == pytest.approx(stamp(f) - t0, abs=1e-9)
    last = fb[-1]
    assert np.abs(np.subtract(last.actual.positions, Q_C)).max() <= 2e-3
    assert np.abs(last.actual.velocities).max() <= 0.01
    # the acceleration of one feedback: (dq(t) - dq(t - 1 ms)) / 1 ms from /joint_states
    by_ms = {round(stamp(s) * 1e3): s for s in rig.states}
    f = fb[len(fb) // 2]
    k = round(stamp(f) * 1e3)
    ddq = (np.array(by_ms[k].velocity) - np.array(by_ms[k - 1].velocity)) / 1e-3
    np.testing.assert_allclose(f.actual.accelerations, ddq, rtol=1e-9, atol=1e-9)
    # the set-points pass through every point at its time (to second order in 1 ms)
    t_ref, q_ref, dq_ref = references(rig, t0)
    for t, q in pts:
        j = int(np.argmin(np.abs(t_ref - (t0 + t))))
        assert abs(t_ref[j] - (t0 + t)) <= 0.5 * SETPOINT + 1e-9
        np.testing.assert_allclose(q_ref[j] + dq_ref[j] * (t0 + t - t_ref[j]), q, atol=1e-5)
    assert_smooth(rig, t0 - 0.01)
    assert rig.generator.follow.outcomes == {'SUCCESSFUL': 1}


def test_refused_goals_say_why_and_leave_the_running_goal_alone(sim_rig):
    """While a goal runs: a point out of the joint range and a too fast point (INVALID_GOAL),
    an unknown joint (INVALID_JOINTS) and a stamped goal that already ended
    (OLD_HEADER_TIMESTAMP) end at once, ABORTED, with the reason; the running goal goes on
    and SUCCEEDS."""
    rig = sim_rig
    rig.run_for(0.01)
    running = rig.send_trajectory_goal([(0.6, Q_A)], goal_tolerance=joint_tolerances(JOINTS, 2e-3))
    cases = [
        (dict(points=[(0.5, HOME + [5.0, 0, 0, 0, 0, 0, 0])]), R.INVALID_GOAL,
         'point 1 (at 0.500 s): panda_joint1 reaches 5.0000 rad, above its upper limit 2.8973'),
        (dict(points=[(0.05, HOME + [0.5, 0, 0, 0, 0, 0, 0])]), R.INVALID_GOAL,
         'peak velocity of panda_joint1'),
        (dict(points=[(0.5, HOME)], joint_names=['gripper'] + JOINTS[1:]), R.INVALID_JOINTS,
         'unknown joint(s) gripper'),
        (dict(points=[(0.5, HOME)], goal_tolerance=joint_tolerances(['finger'], 0.1)),
         R.INVALID_JOINTS, "goal_tolerance names joint 'finger'"),
        (dict(points=[(0.01, HOME)], stamp=max(rig.sim_time() - 0.05, 1e-3)),
         R.OLD_HEADER_TIMESTAMP, 'ago'),
    ]
    for kwargs, code, text in cases:
        bad = rig.send_trajectory_goal(**kwargs).wait()
        assert bad.status == TrajectoryGoal.ABORTED, kwargs
        assert bad.error_code == code and text in bad.error_string, bad.error_string
        assert rig.generator.follow.active             # the running goal goes on
    assert rig.generator.refused_goals == len(cases)
    running.wait()
    assert running.succeeded, running.error_string
    assert np.abs(rig.q - Q_A).max() <= 2e-3


def test_a_tight_path_tolerance_aborts_and_the_arm_brakes_to_rest(sim_rig):
    """A 10 um path tolerance on panda_joint1 (the others not checked): the computed-torque
    loop lags by more than that while the arm moves, so the goal is ABORTED with
    PATH_TOLERANCE_VIOLATED naming panda_joint1, before its end; the generator brakes from
    the measured state (set-point velocities within the acceleration limits) and holds,
    short of the target."""
    rig = sim_rig
    rig.run_for(0.01)
    t_goal = rig.sim_time()
    tol = joint_tolerances(JOINTS, [1e-5] + [0.0] * (N - 1))
    goal = rig.follow_joint_trajectory([(0.8, Q_A)], path_tolerance=tol)
    assert goal.status == TrajectoryGoal.ABORTED
    assert goal.error_code == R.PATH_TOLERANCE_VIOLATED
    text = goal.error_string
    assert 'panda_joint1 position error' in text and '(tolerance 1e-05)' in text, text
    assert 'panda_joint2' not in text
    at, of = (float(x) for x in text.split(' at ')[1].split(' s:')[0].split(' s of '))
    assert 0.0 < at < of == pytest.approx(0.8)
    assert abs(goal.feedback[-1].error.positions[0]) > 1e-5
    rig.run_for(0.6)
    assert np.abs(rig.dq).max() < 1e-3
    _, q_ref, dq_ref = references(rig)
    assert np.abs(dq_ref[-1]).max() == 0.0
    assert np.abs(q_ref[-1] - Q_A).max() > 0.03              # it stopped on the way
    assert_smooth(rig, t_goal)


def test_goal_time_tolerance_aborts_a_goal_that_does_not_settle(sim_rig):
    """A goal tolerance of 1e-9 rad cannot be met within goal_time_tolerance 0.05 s (the loop
    settles exponentially): GOAL_TOLERANCE_VIOLATED about 0.05 s after the end."""
    rig = sim_rig
    rig.run_for(0.01)
    goal = rig.follow_joint_trajectory([(0.3, Q_B)], goal_tolerance=joint_tolerances(JOINTS, 1e-9),
                                       goal_time_tolerance=0.05)
    assert goal.status == TrajectoryGoal.ABORTED
    assert goal.error_code == R.GOAL_TOLERANCE_VIOLATED
    late = float(goal.error_string.split('exceeding by ')[1].split(' ')[0])
    assert 0.05 < late <= 0.05 + SETPOINT + 1e-6, goal.error_string


def test_cancel_brakes_smoothly_to_rest_and_holds(sim_rig):
    rig = sim_rig
    rig.run_for(0.01)
    t_goal = rig.sim_time()
    goal = rig.send_trajectory_goal([(1.2, Q_A)])
    rig.run_for(0.4)
    response = goal.cancel()
    assert response.return_code == 0 and len(response.goals_canceling) == 1
    goal.wait()
    assert goal.status == TrajectoryGoal.CANCELED
    rig.run_for(0.5)
    assert np.abs(rig.dq).max() < 1e-3
    _, q_ref, dq_ref = references(rig)
    assert np.abs(dq_ref[-1]).max() == 0.0
    assert np.abs(q_ref[-1] - Q_A).max() > 0.03
    assert_smooth(rig, t_goal)
    # a finished goal cannot be canceled
    assert goal.cancel().return_code != 0
    assert rig.generator.follow.outcomes == {'CANCELED': 1}


def test_new_goals_preempt_the_running_one(sim_rig):
    """A second action goal aborts the first (INVALID_GOAL, ros2_controllers' string) and runs
    from the current set-point to its end; a /trajectory_generator/joint_goal service goal
    preempts an action goal the same way."""
    rig = sim_rig
    rig.run_for(0.01)
    t_goal = rig.sim_time()
    first = rig.send_trajectory_goal([(1.0, Q_A)])
    rig.run_for(0.3)
    second = rig.follow_joint_trajectory([(0.8, Q_B)], goal_tolerance=joint_tolerances(JOINTS,
                                                                                       2e-3))
    assert first.done() and first.status == TrajectoryGoal.ABORTED
    assert first.error_code == R.INVALID_GOAL and first.error_string == PREEMPTED_STRING
    assert second.succeeded, second.error_string
    assert np.abs(rig.q - Q_B).max() <= 2e-3
    assert_smooth(rig, t_goal)
    third = rig.send_trajectory_goal([(1.0, HOME)])
    rig.run_for(0.2)
    response = rig.joint_goal([(0.5, Q_C)])
    assert response.accepted, response.message
    third.wait()
    assert third.status == TrajectoryGoal.ABORTED and third.error_code == R.INVALID_GOAL
    assert 'preempted by another goal of the trajectory generator (joint goal)' in \
        third.error_string


def fill(msg, values):
    """Set the fields of a message from a YAML mapping, as ``ros2 action send_goal`` does."""
    for key, value in values.items():
        assert hasattr(msg, key), f'{type(msg).__name__} has no field {key}'
        current = getattr(msg, key)
        if isinstance(value, dict):
            fill(current, value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            cls = type(msg).SLOT_TYPES[list(type(msg).get_fields_and_field_types()).index(
                key)].value_type
            module = __import__(f'{cls.namespaces[0]}.{cls.namespaces[1]}', fromlist=[cls.name])
            items = []
            for item in value:
                items.append(getattr(module, cls.name)())
                fill(items[-1], item)
            setattr(msg, key, items)
        else:
            setattr(msg, key, value)


def test_the_documented_send_goal_command_is_a_valid_goal():
    """The YAML of docs/trajectory.md's ``ros2 action send_goal`` fills a Goal whose plan from
    home is accepted (names, sizes, times and limits)."""
    text = open(DOC).read()
    command = re.search(r'ros2 action send_goal .*?\n((?:      .*\n)+)', text).group(1)
    body = ' '.join(line.strip() for line in command.splitlines())
    assert body.startswith('control_msgs/action/FollowJointTrajectory \\ "')
    values = yaml.safe_load(body.split('"')[1])
    goal = FollowJointTrajectory.Goal()
    fill(goal, values)
    traj = goal.trajectory
    assert list(traj.joint_names) == JOINTS and len(traj.points) == 2
    assert goal.goal_time_tolerance.sec == 1 and goal.goal_tolerance[0].position == 0.01
    plan = plan_goal(JOINTS, traj.joint_names,
                     [GoalPoint(seconds(p.time_from_start), p.positions) for p in traj.points],
                     PANDA_JOINT_LIMITS, HOME)
    assert plan.duration == 4.0 and plan.count == 2


def test_closing_the_rig_leaves_no_node_behind(sim_rig_factory, executor):
    """The action server and client hold their nodes until they are destroyed: the generator
    destroys its server in destroy_node and the rig its client, so after ``close`` another
    participant sees none of the rig's nodes (with the server left alive, the generator
    stayed in the graph for more than 30 s)."""
    import rclpy
    observer = rclpy.create_node('fjt_observer', context=executor.context)
    executor.add_node(observer)
    rig = sim_rig_factory(controllers=[names.COMPUTED_TORQUE], generator=True)
    goal = rig.follow_joint_trajectory([(0.05, HOME)])
    assert goal.succeeded, goal.error_string
    ours = {names.SIM_NODE, names.COMPUTED_TORQUE, names.TRAJECTORY, 'sim_rig_probe'}

    def visible():
        return ours & set(observer.get_node_names())
    assert spin_until(executor, lambda: visible() == ours, timeout=10.0), visible()
    rig.close()
    assert spin_until(executor, lambda: not visible(), timeout=10.0), visible()
