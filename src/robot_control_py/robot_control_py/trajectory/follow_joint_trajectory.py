"""FollowJointTrajectory goals without ROS: goal -> segment specs, tolerances, outcomes.

The trajectory generator's ``control_msgs/action/FollowJointTrajectory`` server
(:mod:`robot_control_py.nodes.follow_joint_trajectory`) reads a goal out of its message and
hands it here. Everything that decides something is here, testable without ROS:

* :func:`plan_goal`: the goal's points -> segment specs of :mod:`.scenario` (a
  ``via_points`` segment, relative to now), or a :class:`GoalRefused` with the action's error
  code and a sentence (``INVALID_JOINTS``, ``INVALID_GOAL``, ``OLD_HEADER_TIMESTAMP``);
* :func:`check_goal_limits`: the points against the robot's limits (the one function that a
  common reference check can replace);
* :func:`default_tolerances` and :func:`resolve_tolerances`: the server's defaults (its
  parameters) overridden by the goal's ``path_tolerance``, ``goal_tolerance`` and
  ``goal_time_tolerance``, with the rules of control_msgs/JointTolerance as
  ros2_controllers' joint_trajectory_controller applies them;
* :class:`GoalMonitor`: at each set-point, desired and measured state -> running, or the
  outcome (``SUCCESSFUL``, ``PATH_TOLERANCE_VIOLATED``, ``GOAL_TOLERANCE_VIOLATED``) with its
  ``error_string``.

Errors are ``desired - actual`` as in ros2_controllers. Units: rad, rad/s, rad/s^2, s.
"""

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from .goals import joint_goal_specs
from .validation import TrajectoryError, check_joint_positions

# The result codes of control_msgs/action/FollowJointTrajectory (the same numbers).
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
#: code -> the constant's name, for logs and docs.
ERROR_NAMES = {SUCCESSFUL: 'SUCCESSFUL', INVALID_GOAL: 'INVALID_GOAL',
               INVALID_JOINTS: 'INVALID_JOINTS', OLD_HEADER_TIMESTAMP: 'OLD_HEADER_TIMESTAMP',
               PATH_TOLERANCE_VIOLATED: 'PATH_TOLERANCE_VIOLATED',
               GOAL_TOLERANCE_VIOLATED: 'GOAL_TOLERANCE_VIOLATED'}

#: ros2_controllers' error_string of a success and of a preempted goal.
SUCCESS_STRING = 'Goal successfully reached!'
PREEMPTED_STRING = 'Current goal preempted by new incoming action.'
#: control_msgs/JointTolerance: -1 erases a tolerance (no check).
ERASE = -1.0
#: Rows of the error and tolerance arrays.
QUANTITIES = ('position', 'velocity', 'acceleration')
UNITS = ('rad', 'rad/s', 'rad/s^2')
#: A point this close to the start time (s) is the start point (time_from_start 0).
_AT_START = 1e-9
#: How long a goal whose every point is due holds before its goal check, s.
HOLD_DURATION = 0.01


class GoalRefused(TrajectoryError):
    """A goal that cannot run: ``code`` is the action's error code, the message says why."""

    def __init__(self, code, message):
        super().__init__(message)
        self.code = code


@dataclass
class GoalPoint:
    """One point of a goal, read out of its trajectory_msgs/JointTrajectoryPoint.

    Attributes
    ----------
    time : float
        ``time_from_start``, s.
    positions, velocities, accelerations, effort : sequence of float
        In the goal's ``joint_names`` order; all but the positions may be empty.
    """

    time: float
    positions: Sequence[float]
    velocities: Sequence[float] = ()
    accelerations: Sequence[float] = ()
    effort: Sequence[float] = ()


@dataclass
class GoalPlan:
    """What :func:`plan_goal` makes of a goal.

    Attributes
    ----------
    specs : list of dict
        Segment entries of :mod:`.scenario` for the joint planner, times from now.
    duration : float
        Time from now to the goal's last point, s (``HOLD_DURATION`` when every point was
        already due).
    target : ndarray, shape (n,)
        The last point's positions, model order, rad.
    dropped : int
        Points left out: the start point at time 0 and points already in the past.
    count : int
        Points ahead (planned).
    """

    specs: list
    duration: float
    target: np.ndarray
    dropped: int
    count: int


@dataclass
class Tolerances:
    """Tolerances of one goal, model order; 0 = not checked.

    Attributes
    ----------
    path : ndarray, shape (3, n)
        Rows position (rad), velocity (rad/s), acceleration (rad/s^2): bounds on
        ``|desired - actual|`` while the trajectory runs.
    goal : ndarray, shape (3, n)
        The same at the end: the goal succeeds once every checked entry is within.
    goal_time : float
        s after the end by which the goal tolerance must hold; 0 = no limit (wait).
    """

    path: np.ndarray
    goal: np.ndarray
    goal_time: float = 0.0


def _per_joint(values, n, what):
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 1:
        return np.full(n, float(v[0]))
    if v.size != n:
        raise ValueError(f'{what} needs 1 or {n} values, got {v.size}')
    return v.copy()


def default_tolerances(n, path_position=0.0, goal_position=0.0,
                       stopped_velocity=0.01, goal_time=0.0):
    """The server's tolerances, from its ``constraints.*`` parameters.

    As ros2_controllers' ``constraints``: a path (``trajectory``) and a goal position
    tolerance per joint, the ``stopped_velocity_tolerance`` as the goal velocity tolerance of
    every joint, ``goal_time``; velocity and acceleration path tolerances and acceleration
    goal tolerances come only from goals.

    Parameters
    ----------
    n : int
        Number of joints.
    path_position, goal_position : float or array_like, shape (n,)
        rad; 0 = not checked.
    stopped_velocity : float
        rad/s; 0 = not checked.
    goal_time : float
        s; 0 = wait without limit.

    Returns
    -------
    Tolerances
    """
    path, goal = np.zeros((3, n)), np.zeros((3, n))
    path[0] = _per_joint(path_position, n, 'constraints.trajectory')
    goal[0] = _per_joint(goal_position, n, 'constraints.goal')
    goal[1] = float(stopped_velocity)
    return Tolerances(path, goal, float(goal_time))


def resolve_tolerance(default, value, what):
    """One tolerance of a goal over the server's default (control_msgs/JointTolerance).

    ``value > 0``: used; ``0``: the default; ``-1``: erased, not checked (0). Any other
    negative value is refused (ros2_controllers logs it and falls back to every default;
    here the client learns why).

    Returns
    -------
    float
        The tolerance, 0 = not checked.
    """
    value = float(value)
    if not math.isfinite(value):
        raise GoalRefused(INVALID_GOAL, f'{what} is {value}; give a tolerance > 0, 0 (the '
                                        'default) or -1 (no check)')
    if value > 0.0:
        return value
    if abs(value - ERASE) < np.finfo(np.float32).eps:
        return 0.0
    if value < 0.0:
        raise GoalRefused(INVALID_GOAL, f'{what} is {value:g}; a tolerance is > 0, 0 (the '
                                        'default) or -1 (no check)')
    return float(default)


def resolve_tolerances(defaults, model_joints, path_tolerance=(), goal_tolerance=(),
                       goal_time_tolerance=0.0):
    """A goal's tolerances: its entries over the server's defaults.

    Parameters
    ----------
    defaults : Tolerances
    model_joints : sequence of str
        The robot's joints, model order.
    path_tolerance, goal_tolerance : sequence of (str, float, float, float)
        ``(name, position, velocity, acceleration)`` per control_msgs/JointTolerance entry.
    goal_time_tolerance : float
        s; 0 = the default, -1 = no limit.

    Returns
    -------
    Tolerances

    Raises
    ------
    GoalRefused
        INVALID_JOINTS for an entry that names a joint the robot does not have,
        INVALID_GOAL for an illegal value.
    """
    model_joints = list(model_joints)
    out = Tolerances(defaults.path.copy(), defaults.goal.copy(),
                     resolve_tolerance(defaults.goal_time, goal_time_tolerance,
                                       'goal_time_tolerance'))
    for label, entries, table in (('path_tolerance', path_tolerance, out.path),
                                  ('goal_tolerance', goal_tolerance, out.goal)):
        for name, *values in entries:
            if name not in model_joints:
                raise GoalRefused(INVALID_JOINTS, f"{label} names joint '{name}', which this "
                                  f"robot does not have ({', '.join(model_joints)})")
            j = model_joints.index(name)
            for row, value in enumerate(values):
                table[row, j] = resolve_tolerance(table[row, j], value,
                                                  f'{label} {QUANTITIES[row]} of {name}')
    return out


def violations(error, tolerance, joint_names):
    """Entries of ``error`` beyond their tolerance, as phrases for an error_string.

    Parameters
    ----------
    error : array_like, shape (3, n)
        ``desired - actual`` (position, velocity, acceleration rows); a NaN entry (not
        measured) is not checked.
    tolerance : array_like, shape (3, n)
        0 = not checked.
    joint_names : sequence of str

    Returns
    -------
    list of str
        ``'<joint> <quantity> error <e> <unit> (tolerance <tol>)'``, empty when within.
    """
    error, tolerance = np.asarray(error, dtype=float), np.asarray(tolerance, dtype=float)
    out = []
    for row, j in zip(*np.nonzero(tolerance > 0.0)):
        e = error[row, j]
        if math.isfinite(e) and abs(e) > tolerance[row, j]:
            out.append(f'{joint_names[j]} {QUANTITIES[row]} error {e:+.4g} {UNITS[row]} '
                       f'(tolerance {tolerance[row, j]:g})')
    return out


def check_goal_limits(times, positions, velocities, accelerations, limits):
    """Check a goal's points against the robot's limits; raise ``TrajectoryError`` if not.

    Positions within the joint range, ``|velocity|`` and ``|acceleration|`` at every point
    within the joint's limits (no acceleration check when the robot has no acceleration
    limits). The planned trajectory is then checked in full by the planner (the path between
    the points, the profile's peak velocity and acceleration), as every other goal is.

    Parameters
    ----------
    times : array_like, shape (m,)
        Point times from now, s (for messages).
    positions : array_like, shape (m, n)
        rad, model order.
    velocities, accelerations : array_like, shape (m, n), or None
        rad/s, rad/s^2.
    limits : JointLimits
    """
    for k, row in enumerate(np.atleast_2d(positions)):
        check_joint_positions(row, limits, f'point {k + 1} (at {times[k]:.3f} s)')
    for values, bound, quantity, unit in ((velocities, limits.velocity, 'velocity', 'rad/s'),
                                          (accelerations, limits.acceleration, 'acceleration',
                                           'rad/s^2')):
        if values is None or bound is None:
            continue
        over = np.abs(np.asarray(values, dtype=float)) > np.asarray(bound) * (1.0 + 1e-9)
        if np.any(over):
            k, j = (int(i) for i in np.argwhere(over)[0])
            raise TrajectoryError(
                f'point {k + 1} (at {times[k]:.3f} s): {limits.name(j)} {quantity} '
                f'{values[k][j]:.4g} {unit} is over its limit {bound[j]:.4g} {unit}')


def _joint_order(model_joints, goal_joints):
    """Column of each model joint in the goal; GoalRefused(INVALID_JOINTS) if not a match."""
    goal_joints = list(goal_joints)
    if not goal_joints:
        raise GoalRefused(INVALID_JOINTS, 'trajectory.joint_names is empty: name every joint '
                          f"({', '.join(model_joints)})")
    dup = sorted({j for j in goal_joints if goal_joints.count(j) > 1})
    if dup:
        raise GoalRefused(INVALID_JOINTS, f"trajectory.joint_names repeats {', '.join(dup)}")
    unknown = [j for j in goal_joints if j not in model_joints]
    if unknown:
        raise GoalRefused(INVALID_JOINTS, f"unknown joint(s) {', '.join(unknown)}; this "
                          f"robot's joints are {', '.join(model_joints)}")
    missing = [j for j in model_joints if j not in goal_joints]
    if missing:
        raise GoalRefused(INVALID_JOINTS, f"trajectory.joint_names lacks {', '.join(missing)}: "
                          'a goal names every joint of the robot (no partial goals)')
    return [goal_joints.index(j) for j in model_joints]


def _column(point, k, what, n, order, required):
    """One field of a point in model order, or None when empty and optional."""
    values = np.asarray(getattr(point, what), dtype=float).reshape(-1)
    if values.size == 0 and not required:
        return None
    if values.size != n:
        raise GoalRefused(INVALID_GOAL, f'point {k + 1} has {values.size} {what}, expected {n} '
                          '(one per joint name)')
    if not np.all(np.isfinite(values)):
        raise GoalRefused(INVALID_GOAL, f'point {k + 1}: its {what} must be finite, got '
                          f'{values.tolist()}')
    return values[order]


def plan_goal(model_joints, goal_joints, points, limits, measured_q, start_offset=0.0,
              stamped=False, profile='quintic', start_tolerance=0.01,
              velocity_scale=0.5, acceleration_scale=0.5):
    """Segment specs for a FollowJointTrajectory goal, or ``GoalRefused`` saying why.

    The goal runs from now (the current set-point, with its velocity) through its points,
    reaching point ``k`` at ``start_offset + time_from_start[k]`` from now:

    * ``joint_names`` in any order, every joint of the robot once (INVALID_JOINTS);
    * at least one point; positions for every joint at every point; velocities and
      accelerations empty or one per joint, for every point or for none (accelerations
      only with velocities; without velocities they are ignored); no effort; strictly
      increasing ``time_from_start``; zero velocity at the last point (INVALID_GOAL);
    * a stamped goal (``header.stamp`` not zero) whose last point is already due:
      OLD_HEADER_TIMESTAMP. Points already due are left out: the motion goes from the
      current set-point to the next point ahead;
    * a point at time 0 of an unstamped goal is the start point (MoveIt sends the start
      state there): it is left out when its positions are within ``start_tolerance`` of the
      measured ones, and refused otherwise (the set-point would jump);
    * the profile: ``cubic``, ``quintic`` or ``spline`` via points (Modern Robotics 9.3)
      through the positions, with the goal's velocities at the points when it gives them,
      and with its accelerations too (quintic pieces, C2 through the given values); or
      ``trapezoidal`` legs (rest to rest, stretched to the point times);
    * every point within the robot's limits (:func:`check_goal_limits`, INVALID_GOAL).

    Parameters
    ----------
    model_joints : sequence of str, length n
    goal_joints : sequence of str
        ``trajectory.joint_names``.
    points : sequence of GoalPoint
    limits : JointLimits
    measured_q : array_like, shape (n,)
        Measured joint positions now, rad, model order.
    start_offset : float
        ``header.stamp`` minus now, s (0 for an unstamped goal).
    stamped : bool
        True when ``header.stamp`` is not zero.
    profile : {'cubic', 'quintic', 'spline', 'trapezoidal'}
    start_tolerance : float
        rad; see above.
    velocity_scale, acceleration_scale : float
        The trapezoid's fractions of the limits.

    Returns
    -------
    GoalPlan
    """
    model_joints = list(model_joints)
    n = len(model_joints)
    order = _joint_order(model_joints, goal_joints)
    if not points:
        raise GoalRefused(INVALID_GOAL, 'the trajectory has no points')
    rows, times = [], []
    for k, point in enumerate(points):
        t = float(point.time)
        if not math.isfinite(t) or t < 0.0:
            raise GoalRefused(INVALID_GOAL, f'point {k + 1}: time_from_start {t:g} s must be '
                              '>= 0')
        if k and t <= times[-1]:
            raise GoalRefused(INVALID_GOAL, f'time_from_start must increase strictly: point '
                              f'{k + 1} at {t:g} s is not after point {k} at {times[-1]:g} s')
        if len(point.effort):
            raise GoalRefused(INVALID_GOAL, f'point {k + 1} has effort values: effort '
                              'feed-forward is not taken (the controllers compute the torque)')
        rows.append(tuple(_column(point, k, what, n, order, what == 'positions')
                          for what in ('positions', 'velocities', 'accelerations')))
        times.append(t)
    last_v = rows[-1][1]
    if last_v is not None and np.any(np.abs(last_v) > np.finfo(np.float32).eps):
        j = int(np.argmax(np.abs(last_v)))
        raise GoalRefused(INVALID_GOAL, f'the last point has velocity {last_v[j]:g} rad/s on '
                          f'{model_joints[j]}: a trajectory ends at rest')
    due = np.array(times) + float(start_offset)
    if stamped and due[-1] < 0.0:
        raise GoalRefused(OLD_HEADER_TIMESTAMP, f'the trajectory ended {-due[-1]:.3f} s ago '
                          '(header.stamp + the last time_from_start is in the past)')
    keep = [k for k in range(len(rows)) if due[k] > _AT_START]
    first = 0 if not keep else keep[0]
    if first > 0 and abs(due[first - 1]) <= _AT_START:
        start = rows[first - 1][0]
        gap = np.abs(start - np.asarray(measured_q, dtype=float))
        if np.any(gap > start_tolerance):
            j = int(np.argmax(gap))
            raise GoalRefused(INVALID_GOAL, f'the point at time 0 is the start, but '
                              f'{model_joints[j]} is {gap[j]:.4f} rad from its measured '
                              f'position (start tolerance {start_tolerance:g} rad): the '
                              'set-point would jump; give that point a time > 0')
    target = rows[-1][0].copy()
    if not keep:
        return GoalPlan([{'profile': 'hold', 'duration': HOLD_DURATION}], HOLD_DURATION,
                        target, len(rows), 0)
    kept = [rows[k] for k in keep]
    t_kept = due[keep]
    vels = [r[1] for r in kept]
    accs = [r[2] for r in kept]
    if any(v is None for v in vels) and any(v is not None for v in vels):
        raise GoalRefused(INVALID_GOAL, 'give velocities for every point or for none')
    if any(a is None for a in accs) and any(a is not None for a in accs):
        raise GoalRefused(INVALID_GOAL, 'give accelerations for every point or for none')
    V = None if vels[0] is None else np.array(vels)
    A = None if accs[0] is None or V is None else np.array(accs)
    Q = np.array([r[0] for r in kept])
    try:
        check_goal_limits(t_kept, Q, V, A, limits)
    except TrajectoryError as err:
        raise GoalRefused(INVALID_GOAL, str(err)) from None
    if profile == 'trapezoidal':
        if V is not None and np.any(V != 0.0):
            raise GoalRefused(INVALID_GOAL, 'the trapezoidal profile goes rest to rest: drop '
                              'the point velocities or set joint_profile to cubic, quintic or '
                              'spline')
        try:
            specs = joint_goal_specs(model_joints, model_joints,
                                     [(t, q, (), ()) for t, q in zip(t_kept, Q)], profile,
                                     velocity_scale, acceleration_scale)
        except TrajectoryError as err:
            raise GoalRefused(INVALID_GOAL, str(err)) from None
    else:
        spec_points = []
        for k in range(len(kept)):
            point = {'time': float(t_kept[k]), 'positions': Q[k].tolist()}
            if V is not None:
                point['velocities'] = V[k].tolist()
            if A is not None:
                point['accelerations'] = A[k].tolist()
            spec_points.append(point)
        method = 'quintic' if A is not None else profile
        specs = [{'profile': 'via_points', 'method': method, 'points': spec_points}]
    return GoalPlan(specs, float(t_kept[-1]), target, len(rows) - len(keep), len(keep))


@dataclass
class Outcome:
    """How a goal ended: the action's error code and error_string."""

    code: int
    text: str

    @property
    def succeeded(self):
        return self.code == SUCCESSFUL


class GoalMonitor:
    """Checks a running goal at each set-point: path tolerance, then goal tolerance.

    As ros2_controllers' joint_trajectory_controller: before the end the path tolerance
    applies (a violation aborts with PATH_TOLERANCE_VIOLATED); from the end on, the goal
    succeeds at the first set-point where the goal tolerance holds, and aborts with
    GOAL_TOLERANCE_VIOLATED when it still does not hold ``goal_time`` s after the end
    (``goal_time`` 0: it waits without limit).

    Parameters
    ----------
    t_start, t_end : float
        Node time of the goal's start and of its last point, s.
    tolerances : Tolerances
    joint_names : sequence of str
        Model order.

    Attributes
    ----------
    error : ndarray, shape (3, n), or None
        ``desired - actual`` at the last update.
    """

    def __init__(self, t_start, t_end, tolerances, joint_names):
        self.t_start = float(t_start)
        self.t_end = float(t_end)
        self.tolerances = tolerances
        self.joint_names = list(joint_names)
        self.error = None

    def update(self, t, desired, actual):
        """The outcome at node time ``t``, or None while the goal runs.

        Parameters
        ----------
        t : float
            s.
        desired, actual : array_like, shape (3, n)
            Position, velocity, acceleration rows (rad, rad/s, rad/s^2); a NaN entry of
            ``actual`` is not measured and not checked.

        Returns
        -------
        Outcome or None
        """
        self.error = np.asarray(desired, dtype=float) - np.asarray(actual, dtype=float)
        tol = self.tolerances
        if t < self.t_end:
            bad = violations(self.error, tol.path, self.joint_names)
            if bad:
                return Outcome(PATH_TOLERANCE_VIOLATED,
                               f'Aborted due to path tolerance violation at '
                               f'{t - self.t_start:.3f} s of {self.t_end - self.t_start:.3f} s: '
                               + '; '.join(bad))
            return None
        bad = violations(self.error, tol.goal, self.joint_names)
        if not bad:
            return Outcome(SUCCESSFUL, SUCCESS_STRING)
        late = t - self.t_end
        if tol.goal_time > 0.0 and late > tol.goal_time:
            return Outcome(GOAL_TOLERANCE_VIOLATED,
                           f'Aborted due to goal_time_tolerance exceeding by {late:.3f} seconds '
                           f'(goal_time_tolerance {tol.goal_time:g} s): {"; ".join(bad)}')
        return None


def describe(plan, tolerances=None):
    """One line for the log: points ahead, duration, goal time tolerance."""
    text = f'{plan.count} point(s) ahead, {plan.duration:.3f} s'
    if plan.dropped:
        text += f' ({plan.dropped} due point(s) left out)'
    if tolerances is not None and tolerances.goal_time > 0.0:
        text += f', goal_time_tolerance {tolerances.goal_time:g} s'
    return text
