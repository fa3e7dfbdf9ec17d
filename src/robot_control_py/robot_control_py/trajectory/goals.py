"""Goals from the outside world as segment specs of :mod:`.scenario` (pure, no ROS).

The trajectory generator's topic and services hand their requests here, already read out of
their messages: a JointTrajectory goal's points (``joint_goal_specs``) and a PoseGoal
(``pose_goal_spec``). Every goal is checked (names, sizes, finiteness, times, unit
quaternions) and refused with a ``TrajectoryError`` that says why.
"""

import math

import numpy as np

from ..laws.base import TaskReference
from ..spatial import unit_quaternion_problem
from .scenario import JOINT_TRAPEZOID_SCALE, TASK_TRAPEZOID_DEFAULTS
from .validation import (ROBOT_LIMITS, JointLimits, TaskLimits, TrajectoryError,
                         check_duration, check_times, robot_limits)

#: Joint goal profiles: via-point methods of ``ViaPoints`` and the trapezoid.
JOINT_PROFILES = ('cubic', 'quintic', 'spline', 'trapezoidal')
#: The geometry_msgs/Quaternion default: a PoseGoal that leaves the orientation out.
KEEP_ORIENTATION = np.array([0.0, 0.0, 0.0, 1.0])
#: Time scalings of a pose goal's line.
POSE_PROFILES = ('quintic', 'cubic', 'trapezoidal')


def robot_joint_limits(robot):
    """Joint and task limits of ``robot`` for planning and validation.

    Robots in ``validation.ROBOT_LIMITS`` (the panda) use those; others use the
    URDF's position and velocity limits, no acceleration limit and no task limits.

    Parameters
    ----------
    robot : Robot
        From :func:`robot_control_py.model.load_robot`.

    Returns
    -------
    tuple of (JointLimits, TaskLimits)
    """
    if robot.name in ROBOT_LIMITS:
        return robot_limits(robot.name)
    return (JointLimits(robot.lower, robot.upper, robot.velocity_limit, None,
                        robot.joint_names), TaskLimits())


def joint_goal_specs(model_joints, goal_joints, points, profile,
                     velocity_scale=JOINT_TRAPEZOID_SCALE,
                     acceleration_scale=JOINT_TRAPEZOID_SCALE):
    """Segment entries (see :mod:`.trajectory.scenario`) for a JointTrajectory goal.

    Parameters
    ----------
    model_joints : sequence of str, length n
        Joint names of the robot, in model order.
    goal_joints : sequence of str
        The goal's ``joint_names``: a permutation of ``model_joints`` (empty:
        model order).
    points : list of (float, sequence, sequence, sequence)
        ``(time_from_start, positions, velocities, accelerations)`` per point,
        s, rad, rad/s, rad/s^2, columns in ``goal_joints`` order; velocities
        and accelerations may be empty. Accelerations are checked, then
        ignored: the profile sets them.
    profile : {'cubic', 'quintic', 'spline', 'trapezoidal'}
        ``cubic``, ``quintic`` and ``spline`` run one via-point spline through
        the points (Modern Robotics 9.3; a single point gives the cubic or the
        quintic, minimum-jerk, point-to-point motion of 9.2.2.1).
        ``trapezoidal`` moves rest to rest to each point in turn with a
        synchronised trapezoidal velocity (9.2.2.2) within ``velocity_scale``
        and ``acceleration_scale`` of the robot's limits, stretched to the
        point's time; when every time is 0, each leg takes its minimum time.
    velocity_scale, acceleration_scale : float
        Fractions in (0, 1] of the joint limits used by ``trapezoidal``.

    Returns
    -------
    list of dict

    Raises
    ------
    TrajectoryError
        Unknown profile, joint names that are not the robot's, wrong sizes,
        non-finite values, non-increasing times.
    """
    if profile not in JOINT_PROFILES:
        raise TrajectoryError(
            f"profile must be one of {', '.join(JOINT_PROFILES)}, got '{profile}'")
    model_joints = list(model_joints)
    n = len(model_joints)
    goal_joints = list(goal_joints) or model_joints
    dup = sorted({j for j in goal_joints if goal_joints.count(j) > 1})
    if dup:
        raise TrajectoryError(f"joint_names repeats {', '.join(dup)}")
    unknown = [j for j in goal_joints if j not in model_joints]
    if unknown:
        raise TrajectoryError(f"unknown joint(s) {', '.join(unknown)}; this robot's joints "
                              f"are {', '.join(model_joints)}")
    missing = [j for j in model_joints if j not in goal_joints]
    if missing:
        raise TrajectoryError(f"joint_names lacks {', '.join(missing)}: a goal names every "
                              'joint of the robot')
    order = [goal_joints.index(j) for j in model_joints]
    if not points:
        raise TrajectoryError('a joint goal needs at least one point')
    times, rows, vels = [], [], []
    for k, (t, pos, vel, acc) in enumerate(points):
        label = f'point {k + 1}'
        for what, values, unit, required in (('positions', pos, 'rad', True),
                                             ('velocities', vel, 'rad/s', False),
                                             ('accelerations', acc, 'rad/s^2', False)):
            values = np.asarray(values, dtype=float).reshape(-1)
            if values.size == 0 and not required:
                continue
            if values.size != n:
                raise TrajectoryError(f'{label} has {values.size} {what}, expected {n} '
                                      '(one per joint name)')
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                j = int(bad[0])
                raise TrajectoryError(f'{label}: {goal_joints[j]} {what[:-1]} is '
                                      f'{values[j]} {unit}, it must be finite')
            if what == 'positions':
                rows.append(values[order])
            elif what == 'velocities':
                vels.append(values[order])
        times.append(float(t))
    if vels and len(vels) != len(rows):
        raise TrajectoryError('give velocities for every point or for none')
    if profile != 'trapezoidal':
        spec_points = []
        for k, t in enumerate(times):
            point = {'time': t, 'positions': rows[k].tolist()}
            if vels:
                point['velocities'] = vels[k].tolist()
            spec_points.append(point)
        return [{'profile': 'via_points', 'method': profile, 'points': spec_points}]
    if vels and any(np.any(v != 0.0) for v in vels):
        raise TrajectoryError('trapezoidal legs go rest to rest: drop the point velocities or '
                              'use the cubic, quintic or spline profile')
    minimum_time = all(t == 0.0 for t in times)
    if not minimum_time:
        times = check_times(times, 'point').tolist()
    specs, previous = [], 0.0
    for k, row in enumerate(rows):
        spec = {'profile': 'trapezoidal', 'target': row.tolist(),
                'velocity_scale': velocity_scale, 'acceleration_scale': acceleration_scale}
        if not minimum_time:
            spec['duration'] = times[k] - previous
            previous = times[k]
        specs.append(spec)
    return specs


def pose_goal_spec(position, quaternion, duration, profile, wrench=None, motion_axes=None,
                   task_limits=None, wrench_ramp=0.0):
    """Segment entry (a ``line``) for a PoseGoal request.

    Parameters
    ----------
    position : array_like, shape (3,)
        Target end-effector position, m, world frame.
    quaternion : array_like, shape (4,), or None
        Target orientation ``[x, y, z, w]`` (world from end effector), unit
        norm within 1e-3; None, all zeros or the message default ``[0, 0, 0, 1]`` keep the
        current orientation (a PoseGoal that leaves the orientation out keeps it); the
        identity orientation itself is ``[0, 0, 0, -1]``.
    duration : float
        s; > 0 for quintic and cubic; for trapezoidal 0 means the minimum time
        within ``task_limits``, > 0 stretches the profile to it.
    profile : {'quintic', 'cubic', 'trapezoidal'}
        Time scaling of the line (Modern Robotics 9.2.2).
    wrench : array_like, shape (6,), optional
        Desired wrench the end effector applies to the environment during the
        motion, ``[f; m]``, N and N m, world frame.
    motion_axes : array_like of bool, shape (6,), optional
        ``[x y z rx ry rz]``, True = motion controlled; all False (the message
        default) means all motion.
    task_limits : dict, optional
        ``v_max`` (m/s), ``a_max`` (m/s^2), ``w_max`` (rad/s), ``alpha_max``
        (rad/s^2) of the trapezoidal scaling.
    wrench_ramp : float
        The wrench goes from the current one to ``wrench`` in
        ``min(wrench_ramp, duration)`` s (a step for a minimum-time trapezoid).

    Returns
    -------
    dict
    """
    if profile not in POSE_PROFILES:
        raise TrajectoryError(
            f"profile must be one of {', '.join(POSE_PROFILES)}, got '{profile}'")
    p = np.asarray(position, dtype=float).reshape(-1)
    if p.size != 3 or not np.all(np.isfinite(p)):
        raise TrajectoryError(f'position must be 3 finite numbers (m), got {p.tolist()}')
    spec = {'profile': 'line', 'position': p.tolist(), 'scaling': profile}
    quat = np.zeros(4) if quaternion is None else np.asarray(quaternion, dtype=float).reshape(-1)
    if quat.size != 4 or not np.all(np.isfinite(quat)):
        raise TrajectoryError(f'orientation must be 4 finite numbers, got {quat.tolist()}')
    if np.any(quat != 0.0) and not np.array_equal(quat, KEEP_ORIENTATION):
        if unit_quaternion_problem(quat):
            raise TrajectoryError(
                f'orientation quaternion has norm {np.linalg.norm(quat):.4g}; it must be a unit '
                'quaternion [x, y, z, w] (or all zeros to keep the current orientation)')
        spec['quaternion'] = quat.tolist()
    try:
        T = float(duration)
    except (TypeError, ValueError):
        raise TrajectoryError(f'duration must be a number of seconds, got {duration!r}') from None
    if profile == 'trapezoidal':
        if not (math.isfinite(T) and T >= 0.0):
            raise TrajectoryError(f'duration must be >= 0 s (0: minimum time), got {T}')
        spec.update(TASK_TRAPEZOID_DEFAULTS if task_limits is None else task_limits)
    else:
        T = check_duration(T, f'{profile} line')
    if T > 0.0:
        spec['duration'] = T
    if wrench is not None:
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.size != 6 or not np.all(np.isfinite(w)):
            raise TrajectoryError(f'wrench must be 6 finite numbers (N, N m), got {w.tolist()}')
        spec['wrench'] = w.tolist()
        spec['wrench_ramp'] = min(float(wrench_ramp), T)
    if motion_axes is not None:
        axes = [bool(a) for a in motion_axes]
        if len(axes) != 6:
            raise TrajectoryError(f'motion_axes must be 6 booleans, got {len(axes)}')
        spec['motion_axes'] = axes if any(axes) else [True] * 6
    return spec


def implied_task_reference(dynamics, ref):
    """Task-space set-point implied by a joint set-point (world frame, EE point).

    Parameters
    ----------
    dynamics : robot_control_py.model.Dynamics
    ref : robot_control_py.laws.base.JointReference
        ``q`` (rad), ``dq`` (rad/s), ``ddq`` (rad/s^2), shape (n,).

    Returns
    -------
    robot_control_py.laws.base.TaskReference
        Pose ``fk(q)``, twist ``J(q) dq`` and acceleration ``J(q) ddq + Jdot(q, dq) dq``
        (``[linear; angular]``, LOCAL_WORLD_ALIGNED; seed 002, Modern Robotics 11.1.1 /
        11.3), zero wrench, all axes motion controlled.
    """
    M = dynamics.ee_pose(ref.q)
    J = dynamics.jacobian(ref.q)
    return TaskReference(np.array(M.translation), np.array(M.rotation), J @ ref.dq,
                         J @ ref.ddq + dynamics.jdot_dq(ref.q, ref.dq))
