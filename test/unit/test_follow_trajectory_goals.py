"""The FollowJointTrajectory server's decisions, without ROS (trajectory/follow_joint_trajectory).

Goal -> segment specs (joint order, times from now, the start point, stamps), the error
codes of refused goals, the tolerance rules of control_msgs/JointTolerance as
ros2_controllers applies them, and the outcome of a running goal.
"""

import math

import numpy as np
import pytest

from robot_control_py.trajectory import follow_joint_trajectory as fjt
from robot_control_py.trajectory.follow_joint_trajectory import (
    GOAL_TOLERANCE_VIOLATED, INVALID_GOAL, INVALID_JOINTS, OLD_HEADER_TIMESTAMP,
    PATH_TOLERANCE_VIOLATED, SUCCESSFUL, GoalMonitor, GoalPoint, GoalRefused,
    check_goal_limits, default_tolerances, plan_goal, resolve_tolerance, resolve_tolerances,
    violations)
from robot_control_py.trajectory.profiles import ViaPoints
from robot_control_py.trajectory.scenario import Planner
from robot_control_py.trajectory.validation import (PANDA_JOINT_LIMITS, JointLimits,
                                                    TrajectoryError)

LIM = PANDA_JOINT_LIMITS
JOINTS = list(LIM.names)
N = len(JOINTS)
HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
REVERSED = JOINTS[::-1]


def points(rows, order=None):
    """GoalPoints of (t, q[, dq[, ddq]]) in model order, columns permuted by ``order``."""
    out = []
    for t, *cols in rows:
        if order is not None:
            cols = [np.asarray(c)[order] for c in cols]
        out.append(GoalPoint(t, *[np.asarray(c, dtype=float).tolist() for c in cols]))
    return out


def plan(rows, goal_joints=JOINTS, order=None, **kwargs):
    kwargs.setdefault('measured_q', HOME)
    return plan_goal(JOINTS, goal_joints, points(rows, order), LIM, **kwargs)


def refused(code, rows, text, goal_joints=JOINTS, **kwargs):
    with pytest.raises(GoalRefused) as info:
        plan(rows, goal_joints, **kwargs)
    assert info.value.code == code, str(info.value)
    assert text in str(info.value)
    return str(info.value)


def build(p, t0=10.0, start=None):
    """The planned trajectory of a GoalPlan from HOME at rest at ``t0``."""
    planner = Planner('joint', robot=None, joint_limits=LIM)
    return planner.replace(p.specs, t0, (HOME if start is None else start, np.zeros(N),
                                         np.zeros(N)))


Q1 = HOME + [0.2, -0.1, 0.1, 0.15, 0.0, 0.1, 0.2]
Q2 = HOME + [0.1, 0.1, -0.1, 0.05, 0.1, -0.1, 0.0]


# -- goal -> specs -------------------------------------------------------------------------

def test_points_in_any_joint_order_become_a_via_point_segment_in_model_order():
    order = list(range(N))[::-1]
    p = plan([(0.5, Q1), (1.0, Q2), (1.5, HOME)], REVERSED, order)
    assert p.duration == 1.5 and p.count == 3 and p.dropped == 0
    (spec,) = p.specs
    assert spec['profile'] == 'via_points' and spec['method'] == 'quintic'
    assert [pt['time'] for pt in spec['points']] == [0.5, 1.0, 1.5]
    np.testing.assert_array_equal(spec['points'][0]['positions'], Q1)
    np.testing.assert_array_equal(p.target, HOME)
    # the planner passes through every point at its time from now
    traj = build(p)
    for t, q in ((0.5, Q1), (1.0, Q2), (1.5, HOME)):
        np.testing.assert_allclose(traj.sample(10.0 + t)[0], q, atol=1e-12)
    assert traj.t_end == pytest.approx(11.5)


def test_given_velocities_and_accelerations_are_the_knot_values():
    v1, a1 = 0.1 * np.ones(N), -0.2 * np.ones(N)
    zero = np.zeros(N)
    p = plan([(0.5, Q1, v1, a1), (1.0, Q2, zero, zero)], profile='cubic')
    (spec,) = p.specs
    assert spec['method'] == 'quintic'          # accelerations given: quintic pieces
    traj = build(p)
    q, dq, ddq = traj.sample(10.5)
    np.testing.assert_allclose(q, Q1, atol=1e-12)
    np.testing.assert_allclose(dq, v1, atol=1e-12)
    np.testing.assert_allclose(ddq, a1, atol=1e-9)
    # velocities alone keep the profile's method and are the knot velocities
    p = plan([(0.5, Q1, v1), (1.0, Q2, zero)], profile='cubic')
    assert p.specs[0]['method'] == 'cubic'
    np.testing.assert_allclose(build(p).sample(10.5)[1], v1, atol=1e-12)
    # accelerations without velocities are ignored
    p = plan([(0.5, Q1, [], a1), (1.0, Q2, [], zero)])
    assert 'accelerations' not in p.specs[0]['points'][0]


def test_the_start_point_at_time_zero_is_left_out_when_it_is_where_the_arm_is():
    p = plan([(0.0, HOME + 0.005), (1.0, Q1)], start_tolerance=0.01)
    assert p.dropped == 1 and p.count == 1
    assert [pt['time'] for pt in p.specs[0]['points']] == [1.0]
    text = refused(INVALID_GOAL, [(0.0, HOME + [0, 0.02, 0, 0, 0, 0, 0]), (1.0, Q1)],
                   'panda_joint2 is 0.0200 rad from its measured position',
                   start_tolerance=0.01)
    assert 'time > 0' in text


def test_a_goal_already_there_holds_briefly_then_checks_the_goal():
    p = plan([(0.0, HOME)])
    assert p.specs == [{'profile': 'hold', 'duration': fjt.HOLD_DURATION}]
    assert p.count == 0 and p.dropped == 1 and p.duration == fjt.HOLD_DURATION


def test_header_stamp_shifts_the_points_and_past_points_are_left_out():
    # stamp 0.5 s in the future: every point 0.5 s later
    p = plan([(0.3, Q1), (1.0, Q2)], start_offset=0.5, stamped=True)
    assert [pt['time'] for pt in p.specs[0]['points']] == pytest.approx([0.8, 1.5])
    # stamp 0.5 s ago: the first point is already due and left out
    p = plan([(0.3, Q1), (1.0, Q2)], start_offset=-0.5, stamped=True)
    assert p.dropped == 1 and [pt['time'] for pt in p.specs[0]['points']] == pytest.approx([0.5])
    # a trajectory that ended before now
    refused(OLD_HEADER_TIMESTAMP, [(0.3, Q1), (1.0, Q2)], 'ended 1.000 s ago',
            start_offset=-2.0, stamped=True)


@pytest.mark.parametrize('goal_joints, text', [
    ([], 'joint_names is empty'),
    (JOINTS[:-1] + ['panda_joint1'], 'repeats panda_joint1'),
    (['gripper'] + JOINTS[1:], 'unknown joint(s) gripper'),
    (JOINTS[:-1], 'lacks panda_joint7')])
def test_joint_names_that_are_not_the_robots_are_invalid_joints(goal_joints, text):
    rows = [(1.0, HOME[:len(goal_joints)] if goal_joints else HOME)]
    with pytest.raises(GoalRefused) as info:
        plan_goal(JOINTS, goal_joints, [GoalPoint(t, q) for t, q in rows], LIM, HOME)
    assert info.value.code == INVALID_JOINTS and text in str(info.value)


@pytest.mark.parametrize('rows, text', [
    ([], 'no points'),
    ([(1.0, HOME[:6])], 'point 1 has 6 positions, expected 7'),
    ([(1.0, np.r_[HOME[:6], math.nan])], 'must be finite'),
    ([(1.0, Q1), (1.0, Q2)], 'must increase strictly'),
    ([(1.0, Q1), (2.0, Q2, np.full(N, 0.1))], 'the last point has velocity 0.1'),
    ([(1.0, Q1, np.zeros(N)), (2.0, Q2)], 'velocities for every point or for none'),
    ([(1.0, HOME + [3.0, 0, 0, 0, 0, 0, 0])],
     'point 1 (at 1.000 s): panda_joint1 reaches 3.0000 rad, above its upper limit 2.8973'),
    ([(1.0, Q1, [3.0] + [0.0] * 6), (2.0, Q2, np.zeros(N))],
     'panda_joint1 velocity 3 rad/s is over its limit 2.175'),
    ([(0.05, Q1)], 'peak velocity of panda_joint1'),        # the planner's path check
])
def test_invalid_goals_are_refused_with_the_reason(rows, text):
    if 'peak velocity' in text:         # planned, then refused by the planner
        p = plan(rows)
        with pytest.raises(TrajectoryError, match='peak velocity of panda_joint1'):
            build(p)
        return
    refused(INVALID_GOAL, rows, text)


def test_effort_is_refused():
    with pytest.raises(GoalRefused) as info:
        plan_goal(JOINTS, JOINTS, [GoalPoint(1.0, Q1, effort=np.zeros(N))], LIM, HOME)
    assert info.value.code == INVALID_GOAL and 'effort' in str(info.value)


def test_trapezoidal_legs_are_stretched_to_the_point_times():
    p = plan([(2.0, Q1), (4.0, HOME)], profile='trapezoidal')
    assert [s['profile'] for s in p.specs] == ['trapezoidal', 'trapezoidal']
    assert [s['duration'] for s in p.specs] == [2.0, 2.0]
    traj = build(p)
    np.testing.assert_allclose(traj.sample(12.0)[0], Q1, atol=1e-12)
    refused(INVALID_GOAL, [(2.0, Q1, np.full(N, 0.1)), (4.0, HOME, np.zeros(N))],
            'rest to rest', profile='trapezoidal')


def test_check_goal_limits_checks_accelerations_only_when_the_robot_has_limits():
    acc = np.zeros((1, N))
    acc[0, 1] = 8.0                     # panda_joint2's limit is 7.5 rad/s^2
    with pytest.raises(TrajectoryError, match='panda_joint2 acceleration 8 rad/s'):
        check_goal_limits([1.0], [Q1], None, acc, LIM)
    no_acc = JointLimits(LIM.lower, LIM.upper, LIM.velocity, None, LIM.names)
    check_goal_limits([1.0], [Q1], None, acc, no_acc)


# -- tolerances ------------------------------------------------------------------------------

def test_resolve_tolerance_follows_joint_tolerance_msg():
    assert resolve_tolerance(0.3, 0.1, 'x') == 0.1          # given
    assert resolve_tolerance(0.3, 0.0, 'x') == 0.3          # 0: the default
    assert resolve_tolerance(0.3, -1.0, 'x') == 0.0         # -1: erased
    for bad in (-0.5, -2.0, math.nan, math.inf):
        with pytest.raises(GoalRefused) as info:
            resolve_tolerance(0.3, bad, 'x')
        assert info.value.code == INVALID_GOAL


def test_default_tolerances_are_the_constraints_parameters():
    tol = default_tolerances(N, [0.1] * N, 0.02, 0.01, 0.5)
    np.testing.assert_array_equal(tol.path[0], 0.1)
    np.testing.assert_array_equal(tol.path[1:], 0.0)
    np.testing.assert_array_equal(tol.goal[0], 0.02)
    np.testing.assert_array_equal(tol.goal[1], 0.01)     # stopped_velocity_tolerance
    np.testing.assert_array_equal(tol.goal[2], 0.0)
    assert tol.goal_time == 0.5
    with pytest.raises(ValueError, match='needs 1 or 7'):
        default_tolerances(N, [0.1, 0.2])


def test_goal_entries_override_the_defaults_per_joint():
    defaults = default_tolerances(N, 0.1, 0.02, 0.01, 0.5)
    tol = resolve_tolerances(defaults, JOINTS,
                             [('panda_joint3', 0.05, 0.2, 0.0)],
                             [('panda_joint7', -1.0, 0.0, 3.0)], 0.0)
    assert tol.path[:, 2].tolist() == [0.05, 0.2, 0.0]
    assert tol.path[0, 0] == 0.1                           # the others keep the default
    assert tol.goal[:, 6].tolist() == [0.0, 0.01, 3.0]     # -1 erased, 0 default
    assert tol.goal_time == 0.5                             # 0: the default
    assert resolve_tolerances(defaults, JOINTS, goal_time_tolerance=-1.0).goal_time == 0.0
    assert resolve_tolerances(defaults, JOINTS, goal_time_tolerance=2.0).goal_time == 2.0
    with pytest.raises(GoalRefused) as info:
        resolve_tolerances(defaults, JOINTS, goal_tolerance=[('finger', 0.1, 0, 0)])
    assert info.value.code == INVALID_JOINTS and "'finger'" in str(info.value)
    with pytest.raises(GoalRefused) as info:
        resolve_tolerances(defaults, JOINTS, path_tolerance=[('panda_joint1', -3.0, 0, 0)])
    assert info.value.code == INVALID_GOAL and 'path_tolerance position of panda_joint1' in str(
        info.value)


def test_violations_name_the_joint_the_quantity_and_the_numbers():
    tol = np.zeros((3, N))
    tol[0, 1], tol[1, 2], tol[2, 3] = 0.01, 0.1, 1.0
    err = np.zeros((3, N))
    err[0, 1], err[1, 2], err[0, 0] = -0.02, 0.05, 5.0      # joint 1 is not checked
    err[2, 3] = math.nan                                   # not measured: not checked
    assert violations(err, tol, JOINTS) == [
        'panda_joint2 position error -0.02 rad (tolerance 0.01)']
    err[2, 3] = 1.5
    assert violations(err, tol, JOINTS)[-1] == (
        'panda_joint4 acceleration error +1.5 rad/s^2 (tolerance 1)')


# -- outcomes --------------------------------------------------------------------------------

def state(q, dq=None, ddq=None):
    return np.vstack([q, np.zeros(N) if dq is None else dq,
                      np.full(N, math.nan) if ddq is None else ddq])


def test_monitor_path_tolerance_before_the_end_goal_tolerance_after():
    tol = default_tolerances(N, 0.05, 0.01, 0.01, 0.0)
    m = GoalMonitor(10.0, 12.0, tol, JOINTS)
    assert m.update(11.0, state(HOME), state(HOME + 0.04)) is None      # within the path
    out = m.update(11.5, state(HOME), state(HOME + [0, 0, 0.06, 0, 0, 0, 0]))
    assert out.code == PATH_TOLERANCE_VIOLATED
    assert 'at 1.500 s of 2.000 s: panda_joint3 position error -0.06 rad' in out.text
    np.testing.assert_allclose(m.error[0, 2], -0.06)
    # from the end: success once within the goal tolerance (and stopped)
    assert m.update(12.0, state(HOME), state(HOME + 0.02)) is None       # goal_time 0: wait
    assert m.update(112.0, state(HOME), state(HOME + 0.02)) is None
    assert m.update(112.0, state(HOME), state(HOME, dq=np.full(N, 0.02))) is None
    out = m.update(112.001, state(HOME), state(HOME + 0.005, dq=np.full(N, 0.005)))
    assert out.code == SUCCESSFUL and out.succeeded and out.text == fjt.SUCCESS_STRING


def test_monitor_goal_time_tolerance():
    tol = default_tolerances(N, 0.0, 0.01, 0.0, 0.1)
    m = GoalMonitor(0.0, 1.0, tol, JOINTS)
    far = state(HOME + 0.02)
    assert m.update(0.5, state(HOME), far) is None          # no path tolerance
    assert m.update(1.05, state(HOME), far) is None
    out = m.update(1.11, state(HOME), far)
    assert out.code == GOAL_TOLERANCE_VIOLATED
    assert 'exceeding by 0.110 seconds (goal_time_tolerance 0.1 s)' in out.text
    assert 'panda_joint1 position error -0.02 rad (tolerance 0.01)' in out.text


# -- the interpolation the goals use ----------------------------------------------------------

def test_via_points_take_knot_accelerations_only_with_the_quintic_method():
    t = [0.0, 1.0, 2.0]
    Q = np.array([[0.0], [1.0], [0.0]])
    V = np.array([[0.0], [0.5], [0.0]])
    A = np.array([[0.0], [-2.0], [0.0]])
    seg = ViaPoints(t, Q, 'quintic', velocities=V, accelerations=A)
    q, dq, ddq = seg.sample(1.0)
    assert (q[0], dq[0]) == pytest.approx((1.0, 0.5)) and ddq[0] == pytest.approx(-2.0)
    # both pieces meet there with the same acceleration (C2 through the given value)
    assert seg.pieces[0].sample(1.0)[2][0] == pytest.approx(seg.pieces[1].sample(1.0)[2][0])
    with pytest.raises(TrajectoryError, match='need the quintic method'):
        ViaPoints(t, Q, 'cubic', velocities=V, accelerations=A)
