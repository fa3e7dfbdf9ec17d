"""Tests of the trajectory library: profiles, validation, scenarios and the Planner."""

import math
import os
import sys

import numpy as np
import pytest

try:
    import robot_control_py  # noqa: F401
except ImportError:     # run from the repository root without an install
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', '..', 'src',
                                    'robot_control_py'))

from robot_control_py.laws.base import JointReference, TaskReference  # noqa: E402
from robot_control_py.trajectory.profiles import (  # noqa: E402
    CartesianLine, Cubic, CubicScaling, FigureEight, Hold, JointBrake, MultiSegment, Quintic,
    QuinticScaling, TaskBrake, TaskHold, Trapezoidal, TrapezoidalScaling, ViaPoints,
    spline_velocities, via_point_velocities)
from robot_control_py.spatial import quaternion_matrix, rpy_matrix, so3_exp, so3_log  # noqa: E402
from robot_control_py.trajectory.scenario import (  # noqa: E402
    SCENARIO_DIR, Planner, build_segments, joint_goal, list_scenarios, load_scenario,
    parse_scenario)
from robot_control_py.trajectory.validation import (  # noqa: E402
    PANDA_JOINT_LIMITS, PANDA_TASK_LIMITS, JointLimits, TrajectoryError, check_duration,
    check_joint_positions, check_times, check_waypoints, validate_joint_goal,
    validate_joint_segment, validate_task_segment, validate_trajectory)

HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
DOWN = np.diag([1.0, -1.0, -1.0])
RNG = np.random.default_rng(0)


def fd(f, t, h=1e-6):
    """Central difference of an array-valued function of time."""
    return (np.asarray(f(t + h)) - np.asarray(f(t - h))) / (2.0 * h)


def check_joint_derivatives(seg, times, h=1e-6, tol=1e-5):
    for t in times:
        q, dq, ddq = seg.sample(t)
        np.testing.assert_allclose(fd(lambda s: seg.sample(s)[0], t, h), dq, atol=tol)
        np.testing.assert_allclose(fd(lambda s: seg.sample(s)[1], t, h), ddq, atol=tol * 10)


# ---------------------------------------------------------------- time scalings

@pytest.mark.parametrize('scaling', [CubicScaling(2.0), QuinticScaling(2.0),
                                     TrapezoidalScaling(0.8, 2.0), TrapezoidalScaling(3.0, 2.0)])
def test_scalings_go_from_0_to_1_and_derivatives_match(scaling):
    T = scaling.duration
    assert scaling(0.0)[:2] == (0.0, 0.0)
    assert scaling(T)[0] == pytest.approx(1.0, abs=1e-12)
    assert scaling(T)[1] == pytest.approx(0.0, abs=1e-12)
    taus = np.linspace(0.0, T, 2001)
    vals = np.array([scaling(t) for t in taus])
    assert np.max(np.abs(vals[:, 1])) == pytest.approx(scaling.peak_velocity(), rel=1e-5)
    assert np.max(np.abs(vals[:, 2])) <= scaling.peak_acceleration() * (1 + 1e-12)
    for t in (0.37 * T, 0.61 * T):
        s = lambda x: scaling(x)[0]  # noqa: E731
        assert fd(s, t) == pytest.approx(scaling(t)[1], abs=1e-6)


# ---------------------------------------------------------------- cubic and quintic

def test_cubic_boundary_conditions_rest_to_rest_and_with_velocities():
    q0, q1 = np.array([0.1, -0.3, 1.0]), np.array([0.6, 0.2, -0.5])
    seg = Cubic(q0, q1, 2.0, t0=1.0)
    q, dq, _ = seg.sample(1.0)
    np.testing.assert_allclose(q, q0, atol=1e-14)
    np.testing.assert_allclose(dq, 0.0, atol=1e-14)
    q, dq, _ = seg.sample(3.0)
    np.testing.assert_allclose(q, q1, atol=1e-12)
    np.testing.assert_allclose(dq, 0.0, atol=1e-12)
    # The cubic time scaling of MR 9.2.2.1: acceleration 6 d / T^2 at the start.
    np.testing.assert_allclose(seg.sample(1.0)[2], 6.0 * (q1 - q0) / 4.0, atol=1e-12)
    v0, v1 = np.array([0.5, -1.0, 0.0]), np.array([-0.2, 0.3, 1.0])
    seg = Cubic(q0, q1, 1.5, dq0=v0, dq1=v1)
    np.testing.assert_allclose(seg.sample(0.0)[:2], [q0, v0], atol=1e-12)
    end = seg.end_reference()
    np.testing.assert_allclose([end.q, end.dq], [q1, v1], atol=1e-12)
    check_joint_derivatives(seg, [0.2, 0.7, 1.3])


def test_quintic_boundary_conditions_positions_velocities_accelerations():
    q0, q1 = np.array([0.0, 1.0]), np.array([1.0, -1.0])
    v0, v1 = np.array([0.3, -0.2]), np.array([-0.4, 0.1])
    a0, a1 = np.array([1.0, 0.5]), np.array([-2.0, 0.7])
    seg = Quintic(q0, q1, 2.5, v0, v1, a0, a1, t0=-1.0)
    q, dq, ddq = seg.sample(-1.0)
    np.testing.assert_allclose(q, q0, atol=1e-12)
    np.testing.assert_allclose(dq, v0, atol=1e-12)
    np.testing.assert_allclose(ddq, a0, atol=1e-12)
    end = seg.end_reference()
    np.testing.assert_allclose(end.q, q1, atol=1e-12)
    np.testing.assert_allclose(end.dq, v1, atol=1e-12)
    np.testing.assert_allclose(end.ddq, a1, atol=1e-11)
    check_joint_derivatives(seg, [-0.8, 0.1, 1.2])


def test_quintic_minimum_jerk_peak_velocity():
    d, T = np.array([0.8, -1.2, 0.0]), 2.0
    seg = Quintic(np.zeros(3), d, T)
    q, dq, ddq = seg.sample(T / 2)
    np.testing.assert_allclose(dq, 1.875 * d / T, atol=1e-12)
    np.testing.assert_allclose(ddq, 0.0, atol=1e-12)
    np.testing.assert_allclose(q, d / 2, atol=1e-12)
    np.testing.assert_allclose(seg.peak_velocity(), 1.875 * np.abs(d) / T, rtol=1e-9)
    np.testing.assert_allclose(seg.peak_acceleration(), 10 / math.sqrt(3) * np.abs(d) / T ** 2,
                               rtol=1e-9)
    # Rest at both ends: velocity and acceleration zero.
    for t in (0.0, T):
        np.testing.assert_allclose(seg.sample(t)[1:], 0.0, atol=1e-12)


def test_segments_are_clamped_outside_their_interval():
    seg = Cubic([0.0, 1.0], [1.0, 2.0], 1.0, dq0=[0.5, 0.5], t0=2.0)
    q, dq, ddq = seg.sample(1.0)
    np.testing.assert_allclose(q, [0.0, 1.0])
    np.testing.assert_allclose(dq, 0.0)
    np.testing.assert_allclose(ddq, 0.0)
    q, dq, ddq = seg.sample(10.0)
    np.testing.assert_allclose(q, [1.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(dq, 0.0)
    np.testing.assert_allclose(ddq, 0.0)
    assert isinstance(seg.reference(2.5), JointReference)


# ---------------------------------------------------------------- trapezoid

def test_trapezoid_reaches_goal_at_d_over_v_plus_v_over_a_within_limits():
    d, v, a = 1.0, 1.0, 2.0
    seg = Trapezoidal([0.0], [d], v, a)
    assert not seg.triangular
    assert seg.duration == pytest.approx(d / v + v / a)
    np.testing.assert_allclose(seg.sample(seg.duration)[0], [d], atol=1e-12)
    assert seg.sample(seg.duration - 0.01)[0][0] < d
    ts = np.linspace(0.0, seg.duration, 3001)
    vals = np.array([np.concatenate(seg.sample(t)) for t in ts])
    assert np.max(np.abs(vals[:, 1])) == pytest.approx(v)
    assert np.max(np.abs(vals[:, 2])) <= a + 1e-12
    check_joint_derivatives(seg, [0.2, 0.8, 1.3])


def test_trapezoid_is_synchronised_and_respects_per_joint_limits():
    q0 = np.array([0.0, 0.5, -0.2])
    q1 = np.array([2.0, 0.0, 0.3])
    v_max = np.array([1.0, 2.0, 0.5])
    a_max = np.array([2.0, 4.0, 3.0])
    seg = Trapezoidal(q0, q1, v_max, a_max)
    # Joint 1 limits both velocity and acceleration: T = d/v + v/a.
    assert seg.duration == pytest.approx(2.0 / 1.0 + 1.0 / 2.0)
    ts = np.linspace(0.0, seg.duration, 2001)
    dq = np.array([seg.sample(t)[1] for t in ts])
    ddq = np.array([seg.sample(t)[2] for t in ts])
    assert np.all(np.max(np.abs(dq), axis=0) <= v_max + 1e-12)
    assert np.all(np.max(np.abs(ddq), axis=0) <= a_max + 1e-12)
    np.testing.assert_allclose(seg.peak_velocity(), np.max(np.abs(dq), axis=0), rtol=1e-9)
    # All joints finish together, and not before.
    np.testing.assert_allclose(seg.sample(seg.duration)[0], q1, atol=1e-12)
    assert np.all(np.abs(seg.sample(seg.duration - 0.05)[0] - q1) > 1e-4)


def test_trapezoid_triangular_when_distance_is_short():
    d, v, a = 0.2, 1.0, 2.0           # d < v^2 / a: the cruise velocity is never reached
    seg = Trapezoidal([0.0], [d], v, a)
    assert seg.triangular
    assert seg.duration == pytest.approx(2.0 * math.sqrt(d / a))
    peak = max(abs(seg.sample(t)[1][0]) for t in np.linspace(0, seg.duration, 2001))
    assert peak == pytest.approx(math.sqrt(a * d), rel=1e-6)
    assert peak < v
    np.testing.assert_allclose(seg.sample(seg.duration)[0], [d], atol=1e-12)


def test_trapezoid_stretches_to_a_longer_duration_and_refuses_a_shorter_one():
    seg = Trapezoidal([0.0, 0.0], [1.0, -0.5], 1.0, 2.0, duration=4.0)
    assert seg.duration == pytest.approx(4.0)
    np.testing.assert_allclose(seg.sample(4.0)[0], [1.0, -0.5], atol=1e-12)
    assert np.all(seg.peak_velocity() <= 1.0)
    with pytest.raises(TrajectoryError, match='too short'):
        Trapezoidal([0.0], [1.0], 1.0, 2.0, duration=1.0)
    with pytest.raises(TrajectoryError, match='target equals the start'):
        Trapezoidal([0.3], [0.3], 1.0, 2.0)


# ---------------------------------------------------------------- via points

KNOT_T = np.array([0.0, 1.0, 2.5, 3.5, 5.0])
KNOT_Q = np.array([[0.0, 0.0], [0.5, 0.2], [1.0, -0.3], [0.4, -0.1], [0.2, 0.4]])


@pytest.mark.parametrize('method', ['cubic', 'quintic', 'spline'])
def test_via_points_pass_through_knots_with_continuous_velocity(method):
    seg = ViaPoints(KNOT_T + 1.0, KNOT_Q, method)
    eps = 1e-7
    for k, t in enumerate(KNOT_T + 1.0):
        np.testing.assert_allclose(seg.sample(t)[0], KNOT_Q[k], atol=1e-12)
        if 0 < k < len(KNOT_T) - 1:
            before, after = seg.sample(t - eps), seg.sample(t + eps)
            np.testing.assert_allclose(before[0], after[0], atol=1e-6)
            np.testing.assert_allclose(before[1], after[1], atol=1e-5)
            if method != 'cubic':      # C2
                np.testing.assert_allclose(before[2], after[2], atol=1e-4)
    np.testing.assert_allclose(seg.sample(1.0)[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(seg.sample(6.0)[1], 0.0, atol=1e-12)
    check_joint_derivatives(seg, [1.4, 2.9, 4.1, 5.3])


def test_via_point_heuristic_velocity_is_zero_where_a_joint_reverses():
    V = via_point_velocities(KNOT_T, KNOT_Q)
    # Joint 1 rises then falls at knot 2 (index 2): zero velocity there.
    assert V[2, 0] == 0.0
    # Joint 1 rises on both sides of knot 1: mean of the slopes.
    assert V[1, 0] == pytest.approx(0.5 * (0.5 / 1.0 + 0.5 / 1.5))
    V = spline_velocities(KNOT_T, KNOT_Q)
    np.testing.assert_allclose(V[[0, -1]], 0.0)


def test_via_points_analytic_peaks_match_dense_sampling():
    seg = ViaPoints(KNOT_T, KNOT_Q, 'cubic')
    ts = np.linspace(0.0, KNOT_T[-1], 20001)
    vals = np.array([np.stack(seg.sample(t)) for t in ts])       # (m, 3, n)
    np.testing.assert_allclose(seg.peak_velocity(), np.max(np.abs(vals[:, 1]), axis=0),
                               rtol=1e-5)
    np.testing.assert_allclose(seg.peak_acceleration(), np.max(np.abs(vals[:, 2]), axis=0),
                               rtol=1e-3)
    lo, hi = seg.position_range()
    np.testing.assert_allclose(lo, vals[:, 0].min(axis=0), atol=1e-7)
    np.testing.assert_allclose(hi, vals[:, 0].max(axis=0), atol=1e-7)


def test_multisegment_dispatches_and_holds_its_ends():
    a = Quintic([0.0], [1.0], 1.0)
    b = Hold([1.0], 0.5, t0=1.0)
    c = Trapezoidal([1.0], [0.0], 1.0, 2.0, t0=1.5)
    traj = MultiSegment([a, b, c])
    assert traj.duration == pytest.approx(1.5 + c.duration)
    assert traj.active(1.2) == 1
    np.testing.assert_allclose(traj.sample(-1.0)[0], [0.0])
    np.testing.assert_allclose(traj.sample(10.0)[0], [0.0], atol=1e-12)
    with pytest.raises(TrajectoryError, match='without gaps'):
        MultiSegment([a, Hold([1.0], 1.0, t0=2.0)])
    with pytest.raises(TrajectoryError, match='mix'):
        MultiSegment([a, TaskHold([0.3, 0, 0.5], DOWN, 1.0, t0=1.0)])


# ---------------------------------------------------------------- SO(3) and lines

def test_so3_exp_log_round_trip_and_agree_with_pinocchio():
    pin = pytest.importorskip('pinocchio')
    vectors = [np.zeros(3), np.array([1e-9, 0, 0]), np.array([0.3, -0.2, 0.1]),
               np.array([0.0, 0.0, math.pi - 1e-7]), np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
               * (math.pi - 1e-5)] + [RNG.normal(size=3) for _ in range(20)]
    for w in vectors:
        R = so3_exp(w)
        np.testing.assert_allclose(R, pin.exp3(w), atol=1e-12)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(so3_exp(so3_log(R)), R, atol=1e-9)
        np.testing.assert_allclose(so3_log(R), pin.log3(R), atol=1e-6)


def test_rpy_and_quaternion_conversions():
    np.testing.assert_allclose(rpy_matrix([math.pi, 0, 0]), DOWN, atol=1e-12)
    R = rpy_matrix([0.1, -0.4, 0.7])
    np.testing.assert_allclose(
        R, so3_exp([0, 0, 0.7]) @ so3_exp([0, -0.4, 0]) @ so3_exp([0.1, 0, 0]), atol=1e-12)
    np.testing.assert_allclose(quaternion_matrix([0, 0, math.sin(0.35), math.cos(0.35)]),
                               so3_exp([0, 0, 0.7]), atol=1e-12)


def make_line(**kw):
    p0, p1 = np.array([0.35, -0.1, 0.45]), np.array([0.5, 0.15, 0.35])
    R0 = DOWN
    R1 = so3_exp([0.2, -0.3, 0.6]) @ DOWN
    return CartesianLine(p0, R0, p1, R1, **kw), p0, p1, R0, R1


@pytest.mark.parametrize('kind', ['quintic', 'trapezoidal'])
def test_line_is_straight_and_slerp_stays_on_so3_with_consistent_twist(kind):
    if kind == 'quintic':
        line, p0, p1, R0, R1 = make_line(duration=2.0, t0=0.5)
    else:
        _, p0, p1, R0, R1 = make_line(duration=1.0)
        line = CartesianLine.with_limits(p0, R0, p1, R1, 0.2, 0.5, 0.5, 2.0, t0=0.5)
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    dt = 1e-6
    for t in np.linspace(0.5, line.t_end, 37):
        ref = line.sample(t)
        R = ref.rotation
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)
        off = ref.position - p0
        assert np.linalg.norm(off - (off @ u) * u) < 1e-12
        if line.t0 + 1e-3 < t < line.t_end - 1e-3:
            nxt = line.sample(t + dt)
            w_fd = R @ so3_log(R.T @ nxt.rotation) / dt       # world-frame angular velocity
            np.testing.assert_allclose(w_fd, ref.twist[3:], atol=1e-5)
            np.testing.assert_allclose(fd(lambda s: line.sample(s).position, t), ref.twist[:3],
                                       atol=1e-7)
            if kind == 'quintic':
                np.testing.assert_allclose(fd(lambda s: line.sample(s).twist, t), ref.accel,
                                           atol=1e-6)
    np.testing.assert_allclose(line.sample(line.t0).twist, 0.0, atol=1e-12)
    end = line.sample(line.t_end + 1.0)
    np.testing.assert_allclose(end.position, p1, atol=1e-12)
    np.testing.assert_allclose(end.rotation, R1, atol=1e-12)
    np.testing.assert_allclose(end.twist, 0.0)
    assert isinstance(end, TaskReference)


def test_trapezoidal_line_respects_cartesian_limits():
    _, p0, p1, R0, R1 = make_line(duration=1.0)
    line = CartesianLine.with_limits(p0, R0, p1, R1, 0.1, 0.2, 0.4, 1.0)
    validate_task_segment(line, PANDA_TASK_LIMITS)
    twists = np.array([line.sample(t).twist for t in np.linspace(0, line.duration, 2001)])
    assert np.max(np.linalg.norm(twists[:, :3], axis=1)) <= 0.1 + 1e-12
    assert np.max(np.linalg.norm(twists[:, 3:], axis=1)) <= 0.2 + 1e-12


def test_figure_eight_starts_at_rest_and_has_analytic_derivatives():
    c = np.array([0.45, 0.0, 0.45])
    fig = FigureEight(c, DOWN, 0.12, 0.06, period=4.0, cycles=2, ramp=2.0, t0=1.0)
    assert fig.duration == pytest.approx(2 * 4.0 + 2.0)
    start = fig.sample(1.0)
    np.testing.assert_allclose(start.position, c, atol=1e-15)
    np.testing.assert_allclose(start.twist, 0.0, atol=1e-15)
    np.testing.assert_allclose(start.accel, 0.0, atol=1e-15)
    end = fig.sample(fig.t_end)
    np.testing.assert_allclose(end.position, c, atol=1e-12)
    np.testing.assert_allclose(end.twist, 0.0, atol=1e-12)
    for t in np.linspace(1.01, fig.t_end - 0.01, 23):
        ref = fig.sample(t)
        assert ref.position[0] == pytest.approx(c[0])           # in the y-z plane
        np.testing.assert_allclose(fd(lambda s: fig.sample(s).position, t), ref.twist[:3],
                                   atol=1e-7)
        np.testing.assert_allclose(fd(lambda s: fig.sample(s).twist, t), ref.accel, atol=1e-6)
    # Continuous across the ramp ends, and the total phase is 2 pi cycles.
    for tau in (2.0, fig.duration - 2.0):
        np.testing.assert_allclose(fig.phase(tau - 1e-9), fig.phase(tau + 1e-9), atol=1e-6)
    assert fig.phase(fig.duration)[0] == pytest.approx(4 * math.pi)
    ts = np.linspace(1.0, fig.t_end, 4001)
    steps = np.linalg.norm(np.diff([fig.sample(t).position for t in ts], axis=0), axis=1)
    speed = max(np.linalg.norm(fig.sample(t).twist[:3]) for t in ts)
    assert np.max(steps) <= speed * (ts[1] - ts[0]) * 1.001
    # Full speed: phase rate 2 pi / period.
    assert fig.phase(5.0)[1] == pytest.approx(2 * math.pi / 4.0)
    with pytest.raises(TrajectoryError, match='ramp'):
        FigureEight(c, DOWN, 0.1, 0.05, period=2.0, cycles=1, ramp=3.0)


def test_brakes_come_to_rest_smoothly():
    v = np.array([0.4, -0.2, 0.1])
    jb = JointBrake([0.1, 0.2, 0.3], v, 0.5)
    np.testing.assert_allclose(jb.sample(0.0)[1], v)
    np.testing.assert_allclose(jb.end_reference().dq, 0.0, atol=1e-12)
    np.testing.assert_allclose(jb.end_reference().q, np.array([0.1, 0.2, 0.3]) + 0.25 * v)
    twist = np.array([0.1, 0.0, -0.05, 0.0, 0.3, 0.2])
    tb = TaskBrake([0.4, 0.0, 0.4], DOWN, twist, 0.6)
    np.testing.assert_allclose(tb.sample(0.0).twist, twist)
    np.testing.assert_allclose(tb.end_reference().twist, 0.0, atol=1e-12)
    for t in (0.1, 0.3, 0.5):
        ref = tb.sample(t)
        np.testing.assert_allclose(fd(lambda s: tb.sample(s).position, t), ref.twist[:3],
                                   atol=1e-7)
        w_fd = so3_log(tb.sample(t + 1e-6).rotation @ ref.rotation.T) / 1e-6
        np.testing.assert_allclose(w_fd, ref.twist[3:], atol=1e-5)
        np.testing.assert_allclose(fd(lambda s: tb.sample(s).twist, t), ref.accel, atol=1e-6)


def test_task_wrench_ramps_from_the_previous_wrench():
    seg = TaskHold([0.4, 0, 0.3], DOWN, 2.0, wrench=[0, 0, -10, 0, 0, 0],
                   motion_axes=[True, True, False, True, True, True],
                   wrench_start=np.zeros(6), wrench_ramp=1.0)
    assert seg.sample(0.0).wrench[2] == pytest.approx(0.0)
    assert seg.sample(0.5).wrench[2] == pytest.approx(-5.0)
    assert seg.sample(1.5).wrench[2] == pytest.approx(-10.0)
    assert not seg.sample(0.5).motion_axes[2]


# ---------------------------------------------------------------- validation

LIM = PANDA_JOINT_LIMITS


def test_trajectory_error_is_a_value_error():
    assert issubclass(TrajectoryError, ValueError)


@pytest.mark.parametrize('times, match', [
    ([1.0, 2.0, 2.0], 'increase strictly'),
    ([1.0, 3.0, 2.0], 'point 3 at 2 s is not after'),
    ([-1.0, 2.0], 'negative'),
    ([0.0, 2.0], 'must be > 0'),
    ([1.0, float('nan')], 'finite'),
    ([], 'at least one'),
])
def test_check_times_refuses_bad_times(times, match):
    with pytest.raises(TrajectoryError, match=match):
        check_times(times)


def test_check_waypoints_refuses_wrong_length_and_non_finite():
    with pytest.raises(TrajectoryError, match='waypoint 2 has 6 values, expected 7'):
        check_waypoints([HOME, HOME[:6]], 7)
    bad = HOME.copy()
    bad[2] = np.inf
    with pytest.raises(TrajectoryError, match='waypoint 1: panda_joint3 is inf'):
        check_waypoints([bad], 7, names=LIM.names)


def test_validation_refuses_positions_outside_joint_limits():
    q = HOME.copy()
    q[3] = 0.1
    with pytest.raises(TrajectoryError, match='panda_joint4 reaches 0.1000 rad, above its upper'):
        check_joint_positions([HOME, q], LIM)
    with pytest.raises(TrajectoryError, match='waypoint 2'):
        validate_joint_goal([1.0, 2.0], [HOME, q], LIM)
    q = HOME.copy()
    q[5] = -0.5
    with pytest.raises(TrajectoryError, match='panda_joint6 .* below its lower limit'):
        validate_joint_goal([1.0], [q], LIM)


def test_validation_refuses_a_path_that_overshoots_the_limits_between_waypoints():
    # Joint 4 approaches its upper limit -0.0698 fast and then creeps on: the
    # spline overshoots although every waypoint is inside.
    a, b, c = HOME.copy(), HOME.copy(), HOME.copy()
    b[3], c[3] = -0.08, -0.075
    seg = ViaPoints([0.0, 1.0, 2.0], [a, b, c], 'cubic')
    assert max(b[3], c[3]) < LIM.upper[3]
    fast_ok = JointLimits(LIM.lower, LIM.upper, 100.0, None, LIM.names)
    with pytest.raises(TrajectoryError, match='panda_joint4 reaches .* above its upper'):
        validate_joint_segment(seg, fast_ok)


def test_validation_refuses_peak_velocity_and_acceleration_over_limits():
    q1 = HOME.copy()
    q1[0] += 2.0
    fast = Quintic(HOME, q1, 1.0)        # peak 1.875 * 2 / 1 = 3.75 rad/s > 2.175
    with pytest.raises(TrajectoryError,
                       match='peak velocity of panda_joint1 is 3.75 rad/s, over its limit '
                             '2.175 rad/s; make it last about 1.72 s'):
        validate_joint_segment(fast, LIM)
    q1 = HOME.copy()
    q1[1] += 0.1
    jerky = Quintic(HOME, q1, 0.25)      # peak acc 10/sqrt(3) * 0.1 / 0.0625 = 9.2 > 7.5
    with pytest.raises(TrajectoryError, match='peak acceleration of panda_joint2'):
        validate_joint_segment(jerky, LIM)
    validate_joint_segment(Quintic(HOME, q1, 2.0), LIM)      # slow enough: passes
    with pytest.raises(TrajectoryError, match='waypoint velocities: peak velocity'):
        validate_joint_goal([1.0], [HOME], LIM, velocities=[np.full(7, 3.0)])


def test_validation_refuses_zero_and_negative_durations():
    for bad in (0.0, -1.0, float('inf'), 'soon'):
        with pytest.raises(TrajectoryError, match='duration'):
            check_duration(bad)
    with pytest.raises(TrajectoryError, match='duration must be positive, got 0 s'):
        Quintic(HOME, HOME, 0.0)
    with pytest.raises(TrajectoryError, match='duration must be positive'):
        Hold(HOME, -1.0)


def test_validation_refuses_task_targets_out_of_reach_and_too_fast():
    far = CartesianLine([0.4, 0, 0.4], DOWN, [1.2, 0, 0.4], DOWN, 5.0)
    with pytest.raises(TrajectoryError, match='beyond the reach'):
        validate_task_segment(far, PANDA_TASK_LIMITS)
    low = CartesianLine([0.4, 0, 0.4], DOWN, [0.5, 0, -0.1], DOWN, 5.0)
    with pytest.raises(TrajectoryError, match='below the lowest height'):
        validate_task_segment(low, PANDA_TASK_LIMITS)
    fast = CartesianLine([0.3, -0.3, 0.4], DOWN, [0.3, 0.3, 0.4], DOWN, 0.6)   # 1.875 m/s
    with pytest.raises(TrajectoryError, match='linear velocity reaches'):
        validate_task_segment(fast, PANDA_TASK_LIMITS)
    with pytest.raises(TrajectoryError, match='not a rotation matrix'):
        TaskHold([0.4, 0, 0.4], 2.0 * np.eye(3), 1.0)


def test_validate_trajectory_names_the_failing_segment():
    q1 = HOME.copy()
    q1[0] += 2.0
    traj = MultiSegment([Hold(HOME, 1.0), Quintic(HOME, q1, 1.0, t0=1.0)])
    with pytest.raises(TrajectoryError, match=r'segment 2 \(Quintic, 1 s to 2 s\)'):
        validate_trajectory(traj, LIM)


# ---------------------------------------------------------------- scenarios

EXPECTED_SCENARIOS = {'joint_step', 'joint_via_points', 'cartesian_line', 'figure_eight',
                      'chalkboard', 'impedance_push', 'tour'}


def test_all_expected_scenarios_are_shipped():
    found = {os.path.splitext(os.path.basename(p))[0] for p in list_scenarios()}
    assert EXPECTED_SCENARIOS <= found


@pytest.mark.parametrize('path', list_scenarios(SCENARIO_DIR),
                         ids=lambda p: os.path.basename(p))
def test_every_shipped_scenario_loads_and_validates(path):
    scenario = load_scenario(path)
    traj = scenario.validate()
    assert traj.duration > 0.0
    assert scenario.robot == 'panda'
    # Consecutive segments join without jumps, except where a step is asked for.
    for k, seg in enumerate(traj.segments[1:], start=1):
        if scenario.segments[min(k, len(scenario.segments) - 1)].get('profile') == 'step':
            continue
        a, b = traj.segments[k - 1].end_reference(), seg.reference(seg.t0)
        if scenario.kind == 'joint':
            np.testing.assert_allclose(a.q, b.q, atol=1e-9)
            np.testing.assert_allclose(a.dq, b.dq, atol=1e-9)
        else:
            np.testing.assert_allclose(a.position, b.position, atol=1e-9)
            np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-9)
            np.testing.assert_allclose(a.twist, b.twist, atol=1e-9)
            np.testing.assert_allclose(a.wrench, b.wrench, atol=1e-9)


def test_tour_is_long_enough_for_five_controllers():
    scenario = load_scenario('tour')
    assert len(scenario.controller) == 5
    assert scenario.trajectory().duration >= 5 * 8.0


def test_chalkboard_presses_down_with_z_force_controlled():
    traj = load_scenario('chalkboard').trajectory()
    draw = traj.segments[2].sample(traj.segments[2].t0 + 1.0)
    assert draw.wrench[2] == pytest.approx(-10.0)
    assert list(draw.motion_axes) == [True, True, False, True, True, True]
    assert draw.position[2] == pytest.approx(0.30)


def test_joint_step_steps_the_set_point():
    traj = load_scenario('joint_step').trajectory()
    before, after = traj.sample(0.999)[0], traj.sample(1.0)[0]
    np.testing.assert_allclose(after - before, [0.2, 0, 0, 0.2, 0, 0, 0.2], atol=1e-12)


@pytest.mark.parametrize('data, match', [
    ({'name': 'x', 'robot': 'panda', 'kind': 'joint', 'segments': [
        {'profile': 'hold', 'durtion': 1.0}]}, "unknown key.*durtion"),
    ({'name': 'x', 'robot': 'panda', 'kind': 'joint', 'segments': [
        {'profile': 'line', 'duration': 1.0}]}, 'profile must be one of'),
    ({'name': 'x', 'robot': 'kuka', 'kind': 'joint', 'segments': [
        {'profile': 'hold', 'duration': 1.0}]}, "unknown robot 'kuka'"),
    ({'name': 'x', 'robot': 'panda', 'kind': 'space', 'segments': []}, 'kind must be'),
    ({'name': 'x', 'robot': 'panda', 'kind': 'joint'}, "missing 'segments'"),
    ({'name': 'x', 'robot': 'panda', 'kind': 'joint', 'controller': 'magic', 'segments': [
        {'profile': 'hold', 'duration': 1.0}]}, "unknown controller 'magic'"),
])
def test_parse_scenario_refuses_bad_files(data, match):
    with pytest.raises(TrajectoryError, match=match):
        parse_scenario(data, 'bad.yaml')


def test_scenario_build_refuses_bad_segments_with_their_index():
    scenario = parse_scenario({'name': 'x', 'robot': 'panda', 'kind': 'joint', 'segments': [
        {'profile': 'hold', 'duration': 1.0},
        {'profile': 'quintic', 'target': [0.0] * 6, 'duration': 2.0}]})
    with pytest.raises(TrajectoryError, match=r'segment 2 \(quintic\): target .* 6 values'):
        scenario.build()
    scenario = parse_scenario({'name': 'x', 'robot': 'panda', 'kind': 'joint', 'segments': [
        {'profile': 'via_points', 'points': [{'time': 2.0, 'positions': list(HOME)},
                                             {'time': 1.0, 'positions': list(HOME)}]}]})
    with pytest.raises(TrajectoryError, match='segment 1 .*increase strictly'):
        scenario.build()


# ---------------------------------------------------------------- planner

def assert_joint_continuous(traj, t, ref):
    got = traj.reference(t)
    np.testing.assert_allclose(got.q, ref.q, atol=1e-12)
    np.testing.assert_allclose(got.dq, ref.dq, atol=1e-12)
    for k in range(1, len(traj.segments)):
        tb = traj.segments[k].t0
        a, b = traj.reference(tb - 1e-8), traj.reference(tb + 1e-8)
        np.testing.assert_allclose(a.q, b.q, atol=1e-6)
        np.testing.assert_allclose(a.dq, b.dq, atol=1e-5)


@pytest.mark.parametrize('goal', [
    {'profile': 'quintic', 'offset': [-0.3, 0.2, 0, 0.1, 0, 0, 0], 'duration': 2.0},
    {'profile': 'cubic', 'offset': [-0.3, 0.2, 0, 0.1, 0, 0, 0], 'duration': 2.0},
    {'profile': 'trapezoidal', 'offset': [-0.3, 0.2, 0, 0.1, 0, 0, 0]},
    {'profile': 'hold', 'duration': 1.0},
    joint_goal([1.0, 2.5], [HOME + 0.1, HOME - 0.05], method='spline'),
    joint_goal([1.0, 2.5], [HOME + 0.1, HOME - 0.05], method='quintic'),
])
def test_planner_replace_is_continuous_in_position_and_velocity(goal):
    planner = Planner('joint')
    assert planner.reference(0.0) is None and planner.done(0.0)
    planner.replace({'profile': 'quintic', 'offset': [0.4, -0.2, 0.3, 0.2, 0, 0.2, 0],
                     'duration': 2.0}, 0.0, JointReference.hold(HOME))
    t_now = 0.8
    current = planner.reference(t_now)
    assert np.max(np.abs(current.dq)) > 0.1                 # moving when replaced
    traj = planner.replace(goal, t_now, current)
    assert traj.t0 == t_now
    assert_joint_continuous(traj, t_now, current)
    np.testing.assert_allclose(traj.reference(traj.t_end + 1).dq, 0.0, atol=1e-12)
    assert planner.done(traj.t_end + 1.0) and not planner.done(t_now + 0.1)


def test_planner_keeps_the_old_trajectory_when_the_new_goal_is_invalid():
    planner = Planner('joint')
    old = planner.replace({'profile': 'hold', 'duration': 1.0}, 0.0, HOME)
    bad = HOME.copy()
    bad[3] = 0.5
    with pytest.raises(TrajectoryError, match='panda_joint4'):
        planner.replace(joint_goal([1.0], [bad]), 0.5, planner.reference(0.5))
    with pytest.raises(TrajectoryError, match='velocity'):
        planner.replace({'profile': 'quintic', 'offset': [2.0, 0, 0, 0, 0, 0, 0],
                         'duration': 0.5}, 0.5, planner.reference(0.5))
    assert planner.trajectory is old


def test_planner_replace_in_task_space_is_continuous():
    planner = Planner('task')
    start = TaskReference(np.array([0.307, 0.0, 0.487]), DOWN)
    planner.replace({'profile': 'line', 'position': [0.45, 0.15, 0.40],
                     'rpy': [math.pi, 0.0, 0.4], 'duration': 3.0}, 0.0, start)
    for goal in ({'profile': 'line', 'position': [0.40, -0.1, 0.45], 'duration': 2.0},
                 {'profile': 'figure_eight', 'a': 0.05, 'b': 0.03, 'period': 3.0}):
        t_now = 1.2
        current = planner.reference(t_now)
        traj = planner.replace(goal, t_now, current)
        got = traj.reference(t_now)
        np.testing.assert_allclose(got.position, current.position, atol=1e-12)
        np.testing.assert_allclose(got.rotation, current.rotation, atol=1e-12)
        np.testing.assert_allclose(got.twist, current.twist, atol=1e-12)
        assert isinstance(traj.segments[0], TaskBrake)
        for k in range(1, len(traj.segments)):
            tb = traj.segments[k].t0
            a, b = traj.reference(tb - 1e-8), traj.reference(tb + 1e-8)
            np.testing.assert_allclose(a.position, b.position, atol=1e-7)
            np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-7)
            np.testing.assert_allclose(a.twist, b.twist, atol=1e-5)
        planner.replace({'profile': 'line', 'position': [0.45, 0.15, 0.40],
                         'rpy': [math.pi, 0.0, 0.4], 'duration': 3.0}, 0.0, start)


def test_planner_stop_brakes_and_holds():
    planner = Planner('joint')
    planner.replace({'profile': 'quintic', 'offset': [0.4, 0, 0, 0, 0, 0, 0], 'duration': 2.0},
                    0.0, HOME)
    current = planner.reference(1.0)
    traj = planner.stop(1.0, current)
    assert_joint_continuous(traj, 1.0, current)
    assert isinstance(traj.segments[0], JointBrake)
    np.testing.assert_allclose(traj.reference(traj.t_end).dq, 0.0, atol=1e-12)


def test_build_segments_from_a_moving_measured_state():
    q, dq = HOME.copy(), np.full(7, 0.3)
    segs = build_segments([{'profile': 'trapezoidal', 'offset': [0.2] * 7}], 'joint',
                          (q, dq), 5.0, LIM)
    assert isinstance(segs[0], JointBrake) and isinstance(segs[1], Trapezoidal)
    np.testing.assert_allclose(segs[0].sample(5.0)[1], dq)
    validate_trajectory(MultiSegment(segs), LIM)
