"""Goal and trajectory validation (pure numpy, no rclpy).

Every check raises :class:`TrajectoryError` (a ``ValueError``) whose message
says what is wrong and, where possible, what to change: which waypoint or
segment, which joint, the offending value and the limit.

Two layers:

* ``check_*`` functions look at the raw goal (times, waypoint arrays,
  durations) before anything is planned.
* ``validate_*`` functions look at a planned segment or trajectory (see
  :mod:`.profiles`): positions along the whole path (splines can overshoot
  their waypoints) and the peak velocity and acceleration of the profile,
  analytic for the joint segments and by dense sampling for task segments.

This module does not import :mod:`.profiles`; it reads segments through their
documented attributes (``kind``, ``t0``, ``duration``, ``position_range()``,
``peak_velocity()``, ``peak_acceleration()``, ``sample(t)``), so that
:mod:`.profiles` can use the ``check_*`` functions.
"""

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np


class TrajectoryError(ValueError):
    """A goal or trajectory that cannot be executed; the message says why."""


# Relative slack on limit checks: a profile planned exactly at a limit passes.
_REL_TOL = 1e-9


@dataclass
class JointLimits:
    """Joint limits of one robot.

    Attributes
    ----------
    lower, upper : ndarray, shape (n,)
        Position limits, rad.
    velocity : ndarray, shape (n,)
        Velocity limits (magnitude), rad/s.
    acceleration : ndarray, shape (n,) or None
        Acceleration limits (magnitude), rad/s^2; None skips the check.
    names : list of str or None
        Joint names used in messages; default ``joint 1`` ... ``joint n``.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: Optional[np.ndarray] = None
    names: Optional[Sequence[str]] = None

    def __post_init__(self):
        self.lower = np.asarray(self.lower, dtype=float).reshape(-1)
        n = self.lower.size
        self.upper = np.asarray(self.upper, dtype=float).reshape(-1)
        self.velocity = np.broadcast_to(
            np.asarray(self.velocity, dtype=float), (n,)).copy()
        if self.acceleration is not None:
            self.acceleration = np.broadcast_to(
                np.asarray(self.acceleration, dtype=float), (n,)).copy()
        if self.upper.size != n:
            raise ValueError(f'JointLimits: lower has {n} entries, upper {self.upper.size}')
        if np.any(self.lower > self.upper):
            raise ValueError('JointLimits: a lower limit is above its upper limit')
        if self.names is not None:
            self.names = list(self.names)
            if len(self.names) != n:
                raise ValueError(f'JointLimits: {len(self.names)} names for {n} joints')

    @property
    def n(self):
        """Number of joints."""
        return self.lower.size

    def name(self, i):
        """Return the name of joint ``i`` (0-based) for messages."""
        return self.names[i] if self.names else f'joint {i + 1}'

    def scaled(self, velocity_scale=1.0, acceleration_scale=1.0):
        """Return a copy with velocity and acceleration limits scaled.

        Parameters
        ----------
        velocity_scale, acceleration_scale : float
            Factors in (0, 1] applied to the velocity and acceleration limits.

        Returns
        -------
        JointLimits
        """
        for what, value in (('velocity_scale', velocity_scale),
                            ('acceleration_scale', acceleration_scale)):
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise TrajectoryError(f'{what} must be in (0, 1], got {value}')
        acc = None if self.acceleration is None else self.acceleration * acceleration_scale
        return JointLimits(self.lower, self.upper, self.velocity * velocity_scale, acc,
                           self.names)


@dataclass
class TaskLimits:
    """Task-space limits of the end effector (world frame).

    Attributes
    ----------
    linear_velocity, angular_velocity : float
        Limits on the norms of the linear (m/s) and angular (rad/s) velocity.
    linear_acceleration, angular_acceleration : float
        Limits on the norms of the linear (m/s^2) and angular (rad/s^2)
        acceleration.
    reach_center : ndarray, shape (3,)
        Centre of the reachable sphere (the shoulder), m, world frame.
    reach : float
        Largest allowed distance of the end effector from ``reach_center``, m.
    min_reach : float
        Smallest allowed distance from ``reach_center``, m (keeps clear of the base).
    z_min : float
        Lowest allowed end-effector height, m.
    """

    linear_velocity: float = math.inf
    angular_velocity: float = math.inf
    linear_acceleration: float = math.inf
    angular_acceleration: float = math.inf
    reach_center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    reach: float = math.inf
    min_reach: float = 0.0
    z_min: float = -math.inf

    def __post_init__(self):
        self.reach_center = np.asarray(self.reach_center, dtype=float).reshape(3)


_PANDA_JOINTS = [f'panda_joint{i}' for i in range(1, 8)]

#: Franka Panda joint limits (URDF of example-robot-data; accelerations from
#: Franka's "Robot and interface specifications").
PANDA_JOINT_LIMITS = JointLimits(
    lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
    upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
    velocity=[2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61],
    acceleration=[15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0],
    names=_PANDA_JOINTS)

#: Franka Panda Cartesian limits (Franka's specifications) and its workspace:
#: shoulder at z = 0.333 m, maximum reach 0.855 m.
PANDA_TASK_LIMITS = TaskLimits(
    linear_velocity=1.7, angular_velocity=2.5,
    linear_acceleration=13.0, angular_acceleration=25.0,
    reach_center=[0.0, 0.0, 0.333], reach=0.855, min_reach=0.2, z_min=0.0)

#: robot name -> (JointLimits, TaskLimits)
ROBOT_LIMITS = {'panda': (PANDA_JOINT_LIMITS, PANDA_TASK_LIMITS)}


def robot_limits(robot):
    """Return the ``(JointLimits, TaskLimits)`` of a known robot.

    Parameters
    ----------
    robot : str
        Robot name, a key of ``ROBOT_LIMITS``.

    Returns
    -------
    tuple of (JointLimits, TaskLimits)
    """
    try:
        return ROBOT_LIMITS[robot]
    except KeyError:
        raise TrajectoryError(
            f"unknown robot '{robot}'; known robots: {', '.join(sorted(ROBOT_LIMITS))}"
        ) from None


# ---------------------------------------------------------------- raw goals

def check_duration(duration, what='segment'):
    """Check that a duration is a finite positive number of seconds.

    Parameters
    ----------
    duration : float
        Duration, s.
    what : str
        What the duration belongs to, for the message.

    Returns
    -------
    float
        The duration.
    """
    try:
        value = float(duration)
    except (TypeError, ValueError):
        raise TrajectoryError(
            f'{what}: duration must be a number of seconds, got {duration!r}') from None
    if not math.isfinite(value):
        raise TrajectoryError(f'{what}: duration must be finite, got {value}')
    if value <= 0.0:
        raise TrajectoryError(
            f'{what}: duration must be positive, got {value:g} s; '
            'give it a duration > 0 or remove it')
    return value


def check_times(times, what='waypoint', first_positive=True):
    """Check waypoint times (time from start).

    Parameters
    ----------
    times : array_like, shape (m,)
        Times from the start of the goal, s.
    what : str
        Name of one item, for messages.
    first_positive : bool
        Require ``times[0] > 0``: the start state sits at time 0, so a first
        waypoint at 0 would be a jump.

    Returns
    -------
    ndarray, shape (m,)
    """
    try:
        t = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f'{what} times must be numbers (s), got {times!r}') from None
    if t.ndim != 1 or t.size == 0:
        raise TrajectoryError(f'need a 1-D list of at least one {what} time, got shape {t.shape}')
    for k, tk in enumerate(t):
        if not math.isfinite(tk):
            raise TrajectoryError(f'{what} {k + 1}: time is {tk}, it must be finite')
        if tk < 0.0:
            raise TrajectoryError(
                f'{what} {k + 1}: time {tk:g} s is negative; times are measured from the start')
    if first_positive and t[0] <= 0.0:
        raise TrajectoryError(
            f'{what} 1: time must be > 0 s (got {t[0]:g} s): the motion starts from the '
            'current state at 0 s, so a first waypoint at 0 s would be a jump')
    for k in range(1, t.size):
        if t[k] <= t[k - 1]:
            raise TrajectoryError(
                f'{what} times must increase strictly: {what} {k + 1} at {t[k]:g} s '
                f'is not after {what} {k} at {t[k - 1]:g} s')
    return t


def check_waypoints(positions, n, what='waypoint', names=None, unit='rad'):
    """Check that waypoints are rows of ``n`` finite numbers.

    Parameters
    ----------
    positions : array_like, shape (m, n)
        One row per waypoint.
    n : int
        Expected length of each row (number of joints).
    what : str
        Name of one row, for messages.
    names : list of str, optional
        Names of the columns (joint names), for messages.
    unit : str
        Unit for messages.

    Returns
    -------
    ndarray, shape (m, n)
    """
    try:
        rows = list(positions)
    except TypeError:
        raise TrajectoryError(f'{what}s must be a list of rows, got {positions!r}') from None
    if len(rows) == 0:
        raise TrajectoryError(f'need at least one {what}, got none')
    out = np.empty((len(rows), n))
    for k, row in enumerate(rows):
        try:
            r = np.asarray(row, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TrajectoryError(f'{what} {k + 1}: values must be numbers, got {row!r}') from None
        if r.size != n:
            raise TrajectoryError(
                f'{what} {k + 1} has {r.size} values, expected {n} (one per joint)')
        bad = np.flatnonzero(~np.isfinite(r))
        if bad.size:
            j = int(bad[0])
            name = names[j] if names else f'joint {j + 1}'
            raise TrajectoryError(f'{what} {k + 1}: {name} is {r[j]} {unit}, it must be finite')
        out[k] = r
    return out


def check_joint_positions(positions, limits, what='waypoint'):
    """Check that joint positions lie within the position limits.

    Parameters
    ----------
    positions : array_like, shape (m, n) or (n,)
        Joint positions, rad.
    limits : JointLimits
    what : str
        Name of one row, for messages.
    """
    q = np.atleast_2d(np.asarray(positions, dtype=float))
    q = check_waypoints(q, limits.n, what, limits.names)
    for k, row in enumerate(q):
        label = f'{what} {k + 1}' if q.shape[0] > 1 else what
        _check_range(row, row, limits, label)


def _check_range(qmin, qmax, limits, label):
    for j in range(limits.n):
        lo, hi = limits.lower[j], limits.upper[j]
        slack = _REL_TOL * max(1.0, abs(lo), abs(hi))
        if qmax[j] > hi + slack:
            raise TrajectoryError(
                f'{label}: {limits.name(j)} reaches {qmax[j]:.4f} rad, above its upper '
                f'limit {hi:.4f} rad')
        if qmin[j] < lo - slack:
            raise TrajectoryError(
                f'{label}: {limits.name(j)} reaches {qmin[j]:.4f} rad, below its lower '
                f'limit {lo:.4f} rad')


def validate_joint_goal(times, positions, limits, velocities=None):
    """Check a JointTrajectory-like goal before planning it.

    Parameters
    ----------
    times : array_like, shape (m,)
        Time from start of each waypoint, s (strictly increasing, > 0).
    positions : array_like, shape (m, n)
        Waypoint joint positions, rad.
    limits : JointLimits
    velocities : array_like, shape (m, n), optional
        Waypoint joint velocities, rad/s.

    Returns
    -------
    times : ndarray, shape (m,)
    positions : ndarray, shape (m, n)
    """
    t = check_times(times)
    q = check_waypoints(positions, limits.n, names=limits.names)
    if q.shape[0] != t.size:
        raise TrajectoryError(f'{t.size} waypoint times for {q.shape[0]} waypoints')
    check_joint_positions(q, limits)
    if velocities is not None:
        v = check_waypoints(velocities, limits.n, 'waypoint velocity', limits.names, 'rad/s')
        if v.shape[0] != t.size:
            raise TrajectoryError(f'{v.shape[0]} waypoint velocities for {t.size} waypoints')
        _check_peak(np.max(np.abs(v), axis=0), limits.velocity, limits, 'waypoint velocities',
                    'velocity', 'rad/s', None)
    return t, q


# ---------------------------------------------------------------- planned segments

def _label(segment, index=None):
    name = type(segment).__name__
    t0, t1 = segment.t0, segment.t0 + segment.duration
    head = f'segment {index + 1} ' if index is not None else ''
    return f'{head}({name}, {t0:g} s to {t1:g} s)'


def _check_peak(peak, limit, limits, label, quantity, unit, stretch):
    for j in range(peak.size):
        if not math.isfinite(limit[j]):
            continue
        if peak[j] > limit[j] * (1.0 + _REL_TOL) + 1e-12:
            hint = ''
            if stretch is not None:
                hint = f'; make it last about {stretch(peak[j] / limit[j]):.3g} s or more'
            raise TrajectoryError(
                f'{label}: peak {quantity} of {limits.name(j)} is {peak[j]:.4g} {unit}, '
                f'over its limit {limit[j]:.4g} {unit}{hint}')


def validate_joint_segment(segment, limits, index=None):
    """Check one planned joint segment against the joint limits.

    Checks the duration, the number of joints, the positions along the whole
    path (not only at waypoints), and the peak velocity and acceleration.

    Parameters
    ----------
    segment : joint segment of :mod:`.profiles`
    limits : JointLimits
    index : int, optional
        Position of the segment in its trajectory, for messages.
    """
    label = _label(segment, index)
    if not (math.isfinite(segment.duration) and segment.duration > 0.0):
        raise TrajectoryError(
            f'{label}: duration is {segment.duration:g} s, it must be positive (a target '
            'equal to the start plans a zero-length motion: remove it or use a hold)')
    if segment.n != limits.n:
        raise TrajectoryError(f'{label} has {segment.n} joints, the robot has {limits.n}')
    qmin, qmax = segment.position_range()
    _check_range(qmin, qmax, limits, label)
    T = segment.duration
    # Polynomial profiles scale as 1/T (velocity) and 1/T^2 (acceleration).
    _check_peak(segment.peak_velocity(), limits.velocity, limits, label, 'velocity', 'rad/s',
                lambda r: T * r)
    if limits.acceleration is not None:
        _check_peak(segment.peak_acceleration(), limits.acceleration, limits, label,
                    'acceleration', 'rad/s^2', lambda r: T * math.sqrt(r))


def validate_task_segment(segment, limits, index=None, dt=0.005):
    """Check one planned task segment by dense sampling.

    Parameters
    ----------
    segment : task segment of :mod:`.profiles`
    limits : TaskLimits
    index : int, optional
        Position of the segment in its trajectory, for messages.
    dt : float
        Sampling period, s (at least 200 samples per segment).
    """
    label = _label(segment, index)
    T = segment.duration
    if not (math.isfinite(T) and T > 0.0):
        raise TrajectoryError(f'{label}: duration is {T:g} s, it must be positive')
    count = int(min(20000, max(200, math.ceil(T / dt)))) + 1
    checks = ((0, slice(0, 3), limits.linear_velocity, 'linear velocity', 'm/s'),
              (0, slice(3, 6), limits.angular_velocity, 'angular velocity', 'rad/s'),
              (1, slice(0, 3), limits.linear_acceleration, 'linear acceleration', 'm/s^2'),
              (1, slice(3, 6), limits.angular_acceleration, 'angular acceleration',
               'rad/s^2'))
    for t in np.linspace(segment.t0, segment.t0 + T, count):
        ref = segment.sample(t)
        p = ref.position
        values = (ref.twist, ref.accel)
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(ref.rotation))
                and np.all(np.isfinite(ref.twist)) and np.all(np.isfinite(ref.accel))):
            raise TrajectoryError(f'{label}: non-finite set-point at t = {t:g} s')
        r = float(np.linalg.norm(p - limits.reach_center))
        where = f'{label}: at t = {t:.3f} s the position ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m'
        if r > limits.reach:
            raise TrajectoryError(
                f'{where} is {r:.3f} m from the shoulder, beyond the reach {limits.reach:g} m; '
                'move the target closer')
        if r < limits.min_reach:
            raise TrajectoryError(
                f'{where} is {r:.3f} m from the shoulder, closer than {limits.min_reach:g} m; '
                'move the target away from the base')
        if p[2] < limits.z_min:
            raise TrajectoryError(f'{where} is below the lowest height {limits.z_min:g} m')
        for which, axes, limit, quantity, unit in checks:
            value = float(np.linalg.norm(values[which][axes]))
            if value > limit * (1.0 + _REL_TOL) + 1e-12:
                raise TrajectoryError(
                    f'{label}: {quantity} reaches {value:.4g} {unit} at t = {t:.3f} s, over '
                    f'the limit {limit:g} {unit}; make the segment slower or longer')


def validate_trajectory(trajectory, joint_limits=None, task_limits=None):
    """Check every segment of a trajectory.

    Parameters
    ----------
    trajectory : MultiSegment or a single segment of :mod:`.profiles`
    joint_limits : JointLimits, optional
        Needed for joint trajectories.
    task_limits : TaskLimits, optional
        Limits for task trajectories; default: no limits beyond finiteness and
        positive durations.

    Returns
    -------
    The trajectory, unchanged.
    """
    segments = getattr(trajectory, 'segments', None)
    items = list(enumerate(segments)) if segments is not None else [(None, trajectory)]
    for index, segment in items:
        if segment.kind == 'joint':
            if joint_limits is None:
                raise TrajectoryError('joint limits are needed to validate a joint trajectory')
            validate_joint_segment(segment, joint_limits, index)
        else:
            validate_task_segment(segment, task_limits or TaskLimits(), index)
    return trajectory
