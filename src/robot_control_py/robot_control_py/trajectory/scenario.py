"""Scenario files and the on-line :class:`Planner` (pure numpy, no rclpy).

A scenario is a YAML file that lists trajectory segments. Each segment starts
where the previous one ended (position, velocity, wrench), so only the first
one depends on the state the robot is in when the scenario starts.

Schema
------
Top level::

    name: joint_via_points          # str, required
    description: ...                # str, optional
    robot: panda                    # str, required (a key of validation.ROBOT_LIMITS)
    controller: computed_torque_controller   # str or list of str, optional: the
                                    # controller(s) meant to run it (names.CONTROLLERS)
    kind: joint                     # joint | task, required
    start: home                     # optional nominal start, used when no measured
                                    # state is given (offline validation):
                                    #   joint: home | [q1 ... qn] (rad)
                                    #   task:  home | {position: [x y z], rpy: [r p y]}
    environment:                    # optional, for the launcher and the sim
      surface: table                # none | table | wall | plane (names.SURFACES)
      surface_offset: 0.30          # table height z, wall position x, or n . x of the
                                    # plane's points, m
      surface_normal: [0, 0, 1]     # plane only: its normal (world, towards the robot)
      surface_friction: 0.3         # Coulomb friction coefficient (>= 0; default 0)
      push: {time: 3.0, duration: 0.2, wrench: [0, 20, 0, 0, 0, 0]}
                                    # external wrench the sim applies (N, N m, world)
    segments: [...]                 # list, required, at least one

Joint segments (rad, rad/s, s)::

    - profile: hold                 # hold the current position
      duration: 1.0
    - profile: step                 # set-point jumps to the target, then holds
      offset: [0, 0.1, 0, 0, 0, 0, 0]      # or target: [q1 ... qn] (absolute)
      duration: 3.0
    - profile: quintic              # or cubic: rest-to-rest polynomial
      target: [...]                 # or offset: [...]
      duration: 2.0
    - profile: trapezoidal          # synchronised trapezoidal velocity
      target: [...]                 # or offset: [...]
      velocity_scale: 0.5           # fraction of the robot's limits (default 0.5)
      acceleration_scale: 0.5       # (default 0.5)
      v_max: 1.0                    # or explicit limits, scalar or per joint
      a_max: 2.0
      duration: 4.0                 # optional: stretch to this duration
    - profile: via_points           # spline through waypoints (JointTrajectory-like)
      method: cubic                 # cubic (heuristic velocities) | quintic | spline (C2)
      points:
        - {time: 2.0, positions: [...]}     # time from the segment start, > 0,
        - {time: 4.0, offsets: [...]}       # increasing; offsets are relative to the
                                            # segment's start position
                                            # optional velocities: [...] (all or none)
                                            # optional accelerations: [...] (all or
                                            # none, with velocities; method quintic)

Task segments (world frame, m, rad, s; wrench = what the end effector applies
to the environment, ``[fx fy fz mx my mz]`` in N and N m)::

    - profile: hold
      duration: 2.0
    - profile: line                 # straight line + slerp, one time scaling
      position: [0.45, 0.1, 0.4]    # or offset: [dx, dy, dz]; neither keeps position
      rpy: [3.14159, 0, 0]          # or quaternion: [x, y, z, w]; neither keeps rotation
      duration: 3.0
      scaling: quintic              # quintic (default) | cubic | trapezoidal
      v_max: 0.1                    # trapezoidal only (defaults 0.1 m/s, 0.5 m/s^2,
      a_max: 0.5                    #   0.5 rad/s, 2 rad/s^2); duration then optional
      w_max: 0.5
      alpha_max: 2.0
    - profile: figure_eight         # centred on the current position
      a: 0.1                        # half-width along the first plane axis, m
      b: 0.05                       # half-height along the second axis, m
      period: 6.0                   # s per loop
      cycles: 2                     # loops (default 1)
      ramp: 2.0                     # phase ramp time, s (default period / 2)
      plane: yz                     # xy | yz | xz (default yz)

Every task segment also takes ``wrench`` (6 numbers, default zero),
``motion_axes`` (6 booleans ``[x y z rx ry rz]``, True = motion controlled,
False = force controlled, default all True) and ``wrench_ramp`` (s, default 0):
the wrench goes from the previous segment's wrench to this one's with a
quintic over ``wrench_ramp`` seconds (0 = a step).

The :class:`Planner` plays one trajectory at a time and replaces it on
request without a jump: a new goal starts at the given state with its
velocity. Polynomial and via-point profiles take the start velocity as a
boundary condition; before a profile that cannot (hold, step, trapezoidal,
line, figure eight) a short quintic brake brings the motion to rest first.
"""

from dataclasses import dataclass, field
import os
import sys
from typing import Any, List, Optional

import numpy as np
import yaml

from .. import names
from ..laws.base import JointReference, RobotState, TaskReference
from ..spatial import quaternion_matrix, rpy_matrix, so3_log
from .profiles import (CartesianLine, Cubic, CubicScaling, FigureEight, Hold, JointBrake,
                       MultiSegment, Quintic, QuinticScaling, TaskBrake, TaskHold,
                       Trapezoidal, TrapezoidalScaling, ViaPoints)
from .validation import (TrajectoryError, check_duration, check_joint_positions, check_times,
                         check_waypoints, robot_limits, validate_trajectory)


def _scenario_dir():
    here = os.path.normpath(os.path.join(os.path.dirname(__file__), '..', '..', 'scenarios'))
    if os.path.isdir(here):
        return here
    try:        # installed: share/robot_control_py/scenarios
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory(names.CONTROL_PACKAGE), 'scenarios')
    except Exception:       # no ament index (AMENT_PREFIX_PATH unset): the install prefix
        prefix = os.path.join(sys.prefix, 'share', names.CONTROL_PACKAGE, 'scenarios')
        return prefix if os.path.isdir(prefix) else here


#: Folder of the shipped scenario files (source tree, else the installed share folder).
SCENARIO_DIR = _scenario_dir()

KINDS = ('joint', 'task')

#: Nominal start of each robot: joint home (rad) and its end-effector pose
#: (panda_hand_tcp in the example-robot-data URDF, world = base frame).
ROBOT_HOME = {
    'panda': {
        'q': (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
        'position': (0.307, 0.0, 0.487),
        'rotation': ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
    },
}

_TOP_KEYS = {'name', 'description', 'robot', 'controller', 'kind', 'start', 'environment',
             'segments'}
_WRENCH_KEYS = {'wrench', 'motion_axes', 'wrench_ramp'}
_SEGMENT_KEYS = {
    'joint': {
        'hold': {'duration'},
        'step': {'duration', 'target', 'offset'},
        'cubic': {'duration', 'target', 'offset'},
        'quintic': {'duration', 'target', 'offset'},
        'trapezoidal': {'duration', 'target', 'offset', 'velocity_scale',
                        'acceleration_scale', 'v_max', 'a_max'},
        'via_points': {'points', 'method'},
    },
    'task': {
        'hold': {'duration'} | _WRENCH_KEYS,
        'line': {'position', 'offset', 'rpy', 'quaternion', 'rotation', 'duration', 'scaling',
                 'v_max', 'a_max', 'w_max', 'alpha_max'} | _WRENCH_KEYS,
        'figure_eight': {'a', 'b', 'period', 'cycles', 'ramp', 'plane'} | _WRENCH_KEYS,
    },
}
_REQUIRED = {
    'hold': ('duration',), 'step': ('duration',), 'cubic': ('duration',),
    'quintic': ('duration',), 'via_points': ('points',), 'figure_eight': ('a', 'b', 'period'),
}
_POINT_KEYS = {'time', 'positions', 'offsets', 'velocities', 'accelerations'}

#: Defaults of the task trapezoidal profile: m/s, m/s^2, rad/s, rad/s^2.
TASK_TRAPEZOID_DEFAULTS = {'v_max': 0.1, 'a_max': 0.5, 'w_max': 0.5, 'alpha_max': 2.0}
#: Default fraction of the joint limits used by the joint trapezoidal profile.
JOINT_TRAPEZOID_SCALE = 0.5
#: Default braking accelerations: joint (rad/s^2) and task (m/s^2, rad/s^2).
JOINT_BRAKE_ACCELERATION = 2.0
TASK_BRAKE_ACCELERATION = (1.0, 2.0)
_MIN_BRAKE = 0.1        # s
_AT_REST = 1e-9


# ---------------------------------------------------------------- small parsers

def _numbers(value, size, what):
    """Finite float array of ``value``; flattened to ``size`` values when given."""
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TrajectoryError(f'{what} must be numbers, got {value!r}') from None
    if size is not None:
        if v.size != size:
            raise TrajectoryError(f'{what} must have {size} values, got {v.size}')
        v = v.reshape(-1)
    if not np.all(np.isfinite(v)):
        raise TrajectoryError(f'{what} must be finite, got {v.tolist()}')
    return v


def _seg_error(i, spec, err):
    profile = spec.get('profile', '?') if isinstance(spec, dict) else '?'
    return TrajectoryError(f'segment {i + 1} ({profile}): {err}')


def _float(spec, key, default=None, positive=True):
    if key not in spec:
        if default is None:
            raise TrajectoryError(f"'{key}' is required")
        return default
    value = _numbers(spec[key], None, f"'{key}'")
    if value.ndim != 0:
        raise TrajectoryError(f"'{key}' must be one number, got {spec[key]!r}")
    value = float(value)
    if positive and not value > 0.0:
        raise TrajectoryError(f"'{key}' must be positive, got {value:g}")
    return value


def _limit(spec, key, n, default):
    """Scalar or per-joint positive limit."""
    if key not in spec:
        return default
    v = _numbers(spec[key], None, f"'{key}'")
    v = np.full(n, float(v)) if v.ndim == 0 else v.reshape(-1)
    if v.size != n or not np.all(v > 0.0):
        raise TrajectoryError(f"'{key}' must be one positive number or {n} positive numbers")
    return v


def _motion_axes(value):
    if not (isinstance(value, (list, tuple)) and len(value) == 6
            and all(isinstance(b, (bool, np.bool_)) for b in value)):
        raise TrajectoryError(
            f'motion_axes must be 6 booleans [x y z rx ry rz] (true = motion, false = force), '
            f'got {value!r}')
    return np.array(value, dtype=bool)


def _target(spec, q, limits):
    has_t, has_o = 'target' in spec, 'offset' in spec
    if has_t == has_o:
        raise TrajectoryError("give exactly one of 'target' (absolute, rad) or 'offset' "
                              "(relative to the segment start, rad)")
    key = 'target' if has_t else 'offset'
    row = check_waypoints([spec[key]], q.size, key, limits.names if limits else None)[0]
    target = row if has_t else q + row
    if limits is not None:
        check_joint_positions(target, limits, 'target')
    return target


# ---------------------------------------------------------------- start states

def joint_start(state, n=None):
    """Normalise a joint start state.

    Parameters
    ----------
    state : JointReference, RobotState, tuple ``(q, dq[, ddq])`` or array_like q
        Start set-point or measured state (rad, rad/s, rad/s^2); a bare
        position means at rest.
    n : int, optional
        Expected number of joints.

    Returns
    -------
    q, dq, ddq : ndarray, shape (n,)
    """
    if isinstance(state, (JointReference, RobotState)):
        q, dq = state.q, state.dq
        ddq = getattr(state, 'ddq', None)
    elif isinstance(state, tuple):
        q, dq, ddq = (tuple(state) + (None, None))[:3]
    else:
        q, dq, ddq = state, None, None
    q = _numbers(q, None, 'start position').reshape(-1)
    if n is not None and q.size != n:
        raise TrajectoryError(f'start position has {q.size} joints, expected {n}')
    dq = np.zeros(q.size) if dq is None else _numbers(dq, q.size, 'start velocity')
    ddq = np.zeros(q.size) if ddq is None else _numbers(ddq, q.size, 'start acceleration')
    return q.copy(), dq.copy(), ddq.copy()


def task_start(state):
    """Normalise a task start state.

    Parameters
    ----------
    state : TaskReference or tuple ``(position, rotation)``
        Start set-point (world frame); a tuple means at rest with zero wrench.

    Returns
    -------
    TaskReference
    """
    if isinstance(state, TaskReference):
        ref = state
    else:
        try:
            p, R = state
        except (TypeError, ValueError):
            raise TrajectoryError('a task start must be a TaskReference or (position, '
                                  'rotation)') from None
        ref = TaskReference(np.asarray(p, dtype=float), np.asarray(R, dtype=float))
    return TaskReference(_numbers(ref.position, 3, 'start position'),
                         _numbers(ref.rotation, 9, 'start rotation').reshape(3, 3),
                         _numbers(ref.twist, 6, 'start twist'),
                         _numbers(ref.accel, 6, 'start acceleration'),
                         _numbers(ref.wrench, 6, 'start wrench'),
                         np.asarray(ref.motion_axes, dtype=bool).reshape(6))


def _nominal_start(robot, kind, value):
    """Start from a scenario's ``start`` entry (or the robot's home)."""
    home = ROBOT_HOME.get(robot)
    if value is None or value == 'home':
        if home is None:
            raise TrajectoryError(f"robot '{robot}' has no home; give 'start' explicitly")
        if kind == 'joint':
            return JointReference.hold(home['q'])
        return TaskReference(np.array(home['position']), np.array(home['rotation']))
    if kind == 'joint':
        return JointReference.hold(_numbers(value, None, 'start').reshape(-1))
    if not isinstance(value, dict) or 'position' not in value:
        raise TrajectoryError("task 'start' must be 'home' or {position: [x y z], rpy: [r p y]}")
    R = _rotation(value, np.eye(3))
    return TaskReference(_numbers(value['position'], 3, 'start position'), R)


def _rotation(spec, default):
    given = [k for k in ('rpy', 'quaternion', 'rotation') if k in spec]
    if len(given) > 1:
        raise TrajectoryError(f"give one of rpy, quaternion or rotation, not {given}")
    if not given:
        return default
    if given[0] == 'rpy':
        return rpy_matrix(_numbers(spec['rpy'], 3, 'rpy'))
    if given[0] == 'quaternion':
        try:
            return quaternion_matrix(_numbers(spec['quaternion'], 4, 'quaternion'))
        except ValueError as err:
            raise TrajectoryError(str(err)) from None
    R = _numbers(spec['rotation'], None, 'rotation')
    if R.shape != (3, 3):
        raise TrajectoryError(f'rotation must be a 3x3 matrix, got shape {R.shape}')
    return R


# ---------------------------------------------------------------- building

def check_segment_spec(spec, kind):
    """Check one segment entry: known profile, known keys, required keys.

    Parameters
    ----------
    spec : dict
        One entry of ``segments``.
    kind : {'joint', 'task'}
    """
    if not isinstance(spec, dict):
        raise TrajectoryError(f'a segment must be a mapping with a profile, got {spec!r}')
    profile = spec.get('profile')
    known = _SEGMENT_KEYS[kind]
    if profile not in known:
        raise TrajectoryError(
            f"profile must be one of {', '.join(known)} for a {kind} scenario, got {profile!r}")
    unknown = set(spec) - known[profile] - {'profile'}
    if unknown:
        raise TrajectoryError(
            f"unknown key(s) {', '.join(sorted(unknown))} for profile '{profile}'; "
            f"known keys: {', '.join(sorted(known[profile]))}")
    for key in _REQUIRED.get(profile, ()):
        if key not in spec:
            raise TrajectoryError(f"profile '{profile}' needs '{key}'")


def _joint_segments(specs, start, t0, limits, brake_acc):
    q, dq, ddq = start
    if limits is not None and q.size != limits.n:
        raise TrajectoryError(f'start has {q.size} joints, the robot has {limits.n}')
    t, out = float(t0), []
    for i, spec in enumerate(specs):
        try:
            check_segment_spec(spec, 'joint')
            prof = spec['profile']
            moving = np.max(np.abs(dq)) > _AT_REST or np.max(np.abs(ddq)) > _AT_REST
            if moving and prof in ('hold', 'step', 'trapezoidal'):
                Tb = max(_MIN_BRAKE, 1.875 * float(np.max(np.abs(dq) / brake_acc)))
                out.append(JointBrake(q, dq, Tb, ddq0=ddq, t0=t))
                end = out[-1].end_reference()
                t, q, dq, ddq = out[-1].t_end, end.q, end.dq, end.ddq
            if prof == 'hold':
                seg = Hold(q, spec['duration'], t)
            elif prof == 'step':
                seg = Hold(_target(spec, q, limits), spec['duration'], t)
            elif prof == 'cubic':
                seg = Cubic(q, _target(spec, q, limits), spec['duration'], dq0=dq, t0=t)
            elif prof == 'quintic':
                seg = Quintic(q, _target(spec, q, limits), spec['duration'], dq0=dq, ddq0=ddq,
                              t0=t)
            elif prof == 'trapezoidal':
                seg = _joint_trapezoid(spec, q, t, limits)
            else:
                seg = _via_points(spec, q, dq, ddq, t, limits)
        except TrajectoryError as err:
            raise _seg_error(i, spec, err) from None
        out.append(seg)
        t = seg.t_end
        end = seg.end_reference()
        q, dq, ddq = end.q, end.dq, end.ddq
    return out


def _joint_trapezoid(spec, q, t, limits):
    n = q.size
    target = _target(spec, q, limits)
    v_scale = _float(spec, 'velocity_scale', JOINT_TRAPEZOID_SCALE)
    a_scale = _float(spec, 'acceleration_scale', JOINT_TRAPEZOID_SCALE)
    v_lim = a_lim = None
    if limits is not None:
        scaled = limits.scaled(v_scale, a_scale)
        v_lim, a_lim = scaled.velocity, scaled.acceleration
    v_max = _limit(spec, 'v_max', n, v_lim)
    a_max = _limit(spec, 'a_max', n, a_lim)
    if v_max is None or a_max is None:
        raise TrajectoryError("give 'v_max' and 'a_max' (the robot's limits are not known)")
    duration = spec.get('duration')
    return Trapezoidal(q, target, v_max, a_max, t0=t,
                       duration=None if duration is None else check_duration(duration))


def _via_points(spec, q, dq, ddq, t, limits):
    points = spec['points']
    if not isinstance(points, list) or not points:
        raise TrajectoryError("'points' must be a non-empty list of {time, positions}")
    names_ = limits.names if limits else None
    rows, vels, accs, times = [], [], [], []
    for k, point in enumerate(points):
        if not isinstance(point, dict):
            raise TrajectoryError(f'point {k + 1} must be a mapping {{time, positions}}')
        unknown = set(point) - _POINT_KEYS
        if unknown:
            raise TrajectoryError(f"point {k + 1}: unknown key(s) {', '.join(sorted(unknown))}; "
                                  f"known keys: {', '.join(sorted(_POINT_KEYS))}")
        if 'time' not in point:
            raise TrajectoryError(f"point {k + 1} needs 'time' (s from the segment start)")
        if ('positions' in point) == ('offsets' in point):
            raise TrajectoryError(f"point {k + 1}: give exactly one of 'positions' or 'offsets'")
        times.append(point['time'])
        key = 'positions' if 'positions' in point else 'offsets'
        row = check_waypoints([point[key]], q.size, f'point {k + 1} {key}', names_)[0]
        rows.append(row if key == 'positions' else q + row)
        if 'velocities' in point:
            vels.append(check_waypoints([point['velocities']], q.size,
                                        f'point {k + 1} velocities', names_, 'rad/s')[0])
        if 'accelerations' in point:
            accs.append(check_waypoints([point['accelerations']], q.size,
                                        f'point {k + 1} accelerations', names_, 'rad/s^2')[0])
    if vels and len(vels) != len(points):
        raise TrajectoryError('give velocities for every point or for none')
    if accs and (len(accs) != len(points) or not vels):
        raise TrajectoryError('give accelerations for every point or for none, and with '
                              'velocities')
    times = check_times(times, 'point')
    Q = np.array(rows)
    if limits is not None:
        check_joint_positions(Q, limits, 'point')
    V = np.vstack([dq, vels]) if vels else None
    A = np.vstack([ddq, accs]) if accs else None
    return ViaPoints(np.concatenate([[t], t + times]), np.vstack([q, Q]),
                     spec.get('method', 'cubic'), velocities=V, dq0=dq, ddq0=ddq,
                     accelerations=A)


def _task_segments(specs, start, t0, brake_acc):
    ref = task_start(start)
    p, R, twist = ref.position, ref.rotation, ref.twist
    wrench, axes = ref.wrench, ref.motion_axes
    t, out = float(t0), []
    for i, spec in enumerate(specs):
        try:
            check_segment_spec(spec, 'task')
            prof = spec['profile']
            if np.max(np.abs(twist)) > _AT_REST:
                Tb = max(_MIN_BRAKE, 1.875 * np.linalg.norm(twist[:3]) / brake_acc[0],
                         1.875 * np.linalg.norm(twist[3:]) / brake_acc[1])
                out.append(TaskBrake(p, R, twist, Tb, t0=t, wrench=wrench, motion_axes=axes))
                end = out[-1].end_reference()
                t, p, R, twist = out[-1].t_end, end.position, end.rotation, np.zeros(6)
            kw = {'wrench': _numbers(spec.get('wrench', np.zeros(6)), 6, 'wrench'),
                  'motion_axes': (_motion_axes(spec['motion_axes']) if 'motion_axes' in spec
                                  else np.ones(6, dtype=bool)),
                  'wrench_start': wrench,
                  'wrench_ramp': _float(spec, 'wrench_ramp', 0.0, positive=False)}
            if prof == 'hold':
                seg = TaskHold(p, R, spec['duration'], t, **kw)
            elif prof == 'line':
                seg = _line(spec, p, R, t, kw)
            else:
                seg = FigureEight(p, R, _float(spec, 'a'), _float(spec, 'b'),
                                  _float(spec, 'period'), spec.get('cycles', 1),
                                  spec.get('ramp'), spec.get('plane', 'yz'), t, **kw)
        except TrajectoryError as err:
            raise _seg_error(i, spec, err) from None
        out.append(seg)
        end = seg.end_reference()
        t, p, R, twist = seg.t_end, end.position, end.rotation, end.twist
        wrench, axes = end.wrench, end.motion_axes
    return out


def _line(spec, p, R, t, kw):
    if 'position' in spec and 'offset' in spec:
        raise TrajectoryError("give 'position' (absolute) or 'offset' (relative), not both")
    if 'position' in spec:
        p1 = _numbers(spec['position'], 3, 'position')
    elif 'offset' in spec:
        p1 = p + _numbers(spec['offset'], 3, 'offset')
    else:
        p1 = p.copy()
    R1 = _rotation(spec, R)
    scaling = spec.get('scaling', 'quintic')
    if scaling in ('quintic', 'cubic'):
        if 'duration' not in spec:
            raise TrajectoryError(f"a {scaling} line needs 'duration'")
        cls = QuinticScaling if scaling == 'quintic' else CubicScaling
        return CartesianLine(p, R, p1, R1, scaling=cls(check_duration(spec['duration'])),
                             t0=t, **kw)
    if scaling != 'trapezoidal':
        raise TrajectoryError(f"scaling must be quintic, cubic or trapezoidal, got {scaling!r}")
    lim = {k: _float(spec, k, d) for k, d in TASK_TRAPEZOID_DEFAULTS.items()}
    dist = [np.linalg.norm(p1 - p), np.linalg.norm(so3_log(R.T @ R1))]
    duration = spec.get('duration')
    ts = TrapezoidalScaling.for_limits(dist, [lim['v_max'], lim['w_max']],
                                       [lim['a_max'], lim['alpha_max']],
                                       None if duration is None else check_duration(duration))
    return CartesianLine(p, R, p1, R1, scaling=ts, t0=t, **kw)


def build_segments(specs, kind, start, t0=0.0, joint_limits=None, brake_acceleration=None):
    """Build segment objects from segment entries, chained from ``start``.

    Parameters
    ----------
    specs : list of dict
        Segment entries (see the module docstring).
    kind : {'joint', 'task'}
    start : joint or task start state
        See :func:`joint_start` and :func:`task_start`. The first segment starts
        here with this velocity.
    t0 : float
        Start time, s.
    joint_limits : JointLimits, optional
        Used for position checks of targets and the trapezoid's default limits.
    brake_acceleration : float, array_like or (float, float), optional
        Deceleration used to brake a moving start: rad/s^2 (joint, scalar or
        (n,)) or (m/s^2, rad/s^2) (task). Default half the joint acceleration
        limits, or ``JOINT_BRAKE_ACCELERATION`` / ``TASK_BRAKE_ACCELERATION``.

    Returns
    -------
    list of segments
    """
    if kind not in KINDS:
        raise TrajectoryError(f"kind must be 'joint' or 'task', got {kind!r}")
    if not isinstance(specs, (list, tuple)) or not specs:
        raise TrajectoryError('segments must be a non-empty list')
    if kind == 'joint':
        n = joint_limits.n if joint_limits is not None else None
        start = joint_start(start, n)
        acc = brake_acceleration
        if acc is None:
            acc = (0.5 * joint_limits.acceleration
                   if joint_limits is not None and joint_limits.acceleration is not None
                   else JOINT_BRAKE_ACCELERATION)
        acc = np.broadcast_to(np.asarray(acc, dtype=float), start[0].shape)
        return _joint_segments(list(specs), start, t0, joint_limits, acc)
    acc = TASK_BRAKE_ACCELERATION if brake_acceleration is None else brake_acceleration
    return _task_segments(list(specs), start, t0, tuple(float(a) for a in acc))


# ---------------------------------------------------------------- scenarios

@dataclass
class Scenario:
    """A parsed scenario file.

    Attributes
    ----------
    name, description, robot : str
    kind : {'joint', 'task'}
    controller : list of str
        Controller node names meant to run it (may be empty).
    segments : list of dict
        Segment entries, checked for known profiles and keys.
    start : JointReference or TaskReference
        Nominal start (the file's ``start`` or the robot's home).
    environment : dict
        The file's ``environment`` entry (surface, push), for the launcher.
    path : str
        File the scenario came from.
    """

    name: str
    robot: str
    kind: str
    segments: List[dict]
    controller: List[str] = field(default_factory=list)
    description: str = ''
    start: Any = None
    environment: dict = field(default_factory=dict)
    path: str = ''

    def build(self, start=None, t0=0.0, joint_limits=None, brake_acceleration=None):
        """Build the segments from ``start`` (default: the nominal start).

        Parameters
        ----------
        start : joint or task start state, optional
        t0 : float
            Start time, s.
        joint_limits : JointLimits, optional
            Default: the robot's.
        brake_acceleration : optional
            See :func:`build_segments`.

        Returns
        -------
        list of segments
        """
        if joint_limits is None:
            joint_limits = robot_limits(self.robot)[0]
        try:
            return build_segments(self.segments, self.kind,
                                  self.start if start is None else start, t0, joint_limits,
                                  brake_acceleration)
        except TrajectoryError as err:
            raise TrajectoryError(f'scenario {self.name}: {err}') from None

    def trajectory(self, start=None, t0=0.0, joint_limits=None):
        """Build the segments and return them as a :class:`MultiSegment`."""
        return MultiSegment(self.build(start, t0, joint_limits))

    def validate(self, start=None, joint_limits=None, task_limits=None):
        """Build from ``start`` and check it against the robot's limits.

        Returns
        -------
        MultiSegment
        """
        jl, tl = robot_limits(self.robot)
        jl = jl if joint_limits is None else joint_limits
        tl = tl if task_limits is None else task_limits
        traj = self.trajectory(start, 0.0, jl)
        try:
            return validate_trajectory(traj, jl, tl)
        except TrajectoryError as err:
            raise TrajectoryError(f'scenario {self.name}: {err}') from None


def check_environment(env):
    """Check the contact entries of a scenario's ``environment`` mapping.

    Parameters
    ----------
    env : dict
        ``surface_offset`` (m), ``surface_normal`` (3 numbers, not all zero; a 'plane' needs
        it) and ``surface_friction`` (>= 0) are checked when present.

    Returns
    -------
    dict
        ``surface``, ``surface_offset``, ``surface_normal`` (unit ndarray (3,) or None) and
        ``surface_friction`` with their defaults filled in.
    """
    surface = env.get('surface', 'none')
    out = {'surface': surface, 'surface_normal': None,
           'surface_offset': _float(env, 'surface_offset', 0.0, positive=False),
           'surface_friction': _float(env, 'surface_friction', 0.0, positive=False)}
    if out['surface_friction'] < 0.0:
        raise TrajectoryError(f"surface_friction must be >= 0, got {out['surface_friction']:g}")
    if 'surface_normal' in env:
        n = _numbers(env['surface_normal'], 3, 'surface_normal')
        if not np.linalg.norm(n) > 1e-9:
            raise TrajectoryError('surface_normal must not be zero')
        out['surface_normal'] = n / np.linalg.norm(n)
    elif surface == 'plane':
        raise TrajectoryError("a 'plane' surface needs surface_normal: [nx, ny, nz]")
    return out


def parse_scenario(data, source='<scenario>'):
    """Check a scenario mapping (the loaded YAML) and return a :class:`Scenario`.

    Parameters
    ----------
    data : dict
        Loaded YAML.
    source : str
        Where it came from, for messages.

    Returns
    -------
    Scenario
    """
    def fail(msg):
        raise TrajectoryError(f'{source}: {msg}')

    if not isinstance(data, dict):
        fail('a scenario must be a mapping with name, robot, kind and segments')
    unknown = set(data) - _TOP_KEYS
    if unknown:
        fail(f"unknown key(s) {', '.join(sorted(unknown))}; known keys: "
             f"{', '.join(sorted(_TOP_KEYS))}")
    for key in ('name', 'robot', 'kind', 'segments'):
        if key not in data:
            fail(f"missing '{key}'")
    kind = data['kind']
    if kind not in KINDS:
        fail(f"kind must be 'joint' or 'task', got {kind!r}")
    robot = str(data['robot'])
    try:
        robot_limits(robot)
    except TrajectoryError as err:
        fail(str(err))
    controller = data.get('controller', [])
    controller = [controller] if isinstance(controller, str) else list(controller)
    for c in controller:
        if c not in names.CONTROLLERS:
            fail(f"unknown controller '{c}'; known: {', '.join(names.CONTROLLERS)}")
    env = data.get('environment') or {}
    if not isinstance(env, dict):
        fail('environment must be a mapping')
    if env.get('surface', 'none') not in names.SURFACES:
        fail(f"environment surface must be one of {', '.join(names.SURFACES)}")
    try:
        check_environment(env)
    except TrajectoryError as err:
        fail(str(err))
    segments = data['segments']
    if not isinstance(segments, list) or not segments:
        fail('segments must be a non-empty list')
    for i, spec in enumerate(segments):
        try:
            check_segment_spec(spec, kind)
        except TrajectoryError as err:
            fail(f'segment {i + 1}: {err}')
    try:
        start = _nominal_start(robot, kind, data.get('start'))
    except TrajectoryError as err:
        fail(str(err))
    return Scenario(name=str(data['name']), robot=robot, kind=kind, segments=segments,
                    controller=controller, description=str(data.get('description', '')),
                    start=start, environment=env, path=source)


def load_scenario(path):
    """Load and check a scenario YAML file.

    Parameters
    ----------
    path : str
        File path, or a bare name (``'figure_eight'``) looked up in ``SCENARIO_DIR``.

    Returns
    -------
    Scenario
    """
    if not os.path.exists(path) and os.sep not in path and not path.endswith('.yaml'):
        path = os.path.join(SCENARIO_DIR, path + '.yaml')
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except OSError as err:
        raise TrajectoryError(f'cannot read scenario {path}: {err.strerror}') from None
    except yaml.YAMLError as err:
        raise TrajectoryError(f'{path} is not valid YAML: {err}') from None
    return parse_scenario(data, path)


def load_segments(path, start=None, t0=0.0):
    """Load a scenario file and build its segments.

    Parameters
    ----------
    path : str
        See :func:`load_scenario`.
    start : joint or task start state, optional
        Default: the scenario's nominal start.
    t0 : float
        Start time, s.

    Returns
    -------
    list of segments
    """
    return load_scenario(path).build(start, t0)


def list_scenarios(directory=SCENARIO_DIR):
    """Paths of the ``*.yaml`` files in ``directory``, sorted."""
    return sorted(os.path.join(directory, f) for f in os.listdir(directory)
                  if f.endswith('.yaml'))


def joint_goal(times, positions, velocities=None, method='cubic'):
    """Segment entry for a JointTrajectory-like goal (for :meth:`Planner.replace`).

    Parameters
    ----------
    times : array_like, shape (m,)
        Time from start of each point, s.
    positions : array_like, shape (m, n)
        Joint positions, rad.
    velocities : array_like, shape (m, n), optional
        Joint velocities, rad/s.
    method : {'cubic', 'quintic', 'spline'}

    Returns
    -------
    dict
    """
    points = []
    for k, t in enumerate(times):
        point = {'time': float(t), 'positions': np.asarray(positions[k], dtype=float).tolist()}
        if velocities is not None:
            point['velocities'] = np.asarray(velocities[k], dtype=float).tolist()
        points.append(point)
    return {'profile': 'via_points', 'method': method, 'points': points}


# ---------------------------------------------------------------- planner

class Planner:
    """Holds the active trajectory; replaces it without jumps.

    Parameters
    ----------
    kind : {'joint', 'task'}
    robot : str, optional
        Robot whose limits to use when ``joint_limits`` / ``task_limits`` are not given.
    joint_limits : JointLimits, optional
    task_limits : TaskLimits, optional
    validate : bool
        Check every new trajectory against the limits before activating it.
    brake_acceleration : optional
        See :func:`build_segments`.

    Examples
    --------
    Every control cycle::

        ref = planner.reference(t)          # None until a goal is given

    On a new goal, continue from the current set-point (or the measured state)::

        planner.replace(goal, t, planner.reference(t) or measured)
    """

    def __init__(self, kind='joint', robot='panda', joint_limits=None, task_limits=None,
                 validate=True, brake_acceleration=None):
        if kind not in KINDS:
            raise TrajectoryError(f"kind must be 'joint' or 'task', got {kind!r}")
        jl, tl = robot_limits(robot) if robot is not None else (None, None)
        self.kind = kind
        self.joint_limits = jl if joint_limits is None else joint_limits
        self.task_limits = tl if task_limits is None else task_limits
        self.validate = validate
        self.brake_acceleration = brake_acceleration
        self.trajectory: Optional[MultiSegment] = None

    def replace(self, goal, t_now, start_state):
        """Replace the active trajectory by ``goal``, starting at ``t_now``.

        The first segment starts at ``start_state`` with its velocity, so
        position and velocity are continuous at ``t_now``. If the goal is
        invalid the active trajectory is kept and ``TrajectoryError`` is raised.

        Parameters
        ----------
        goal : Scenario, dict or list of dict
            Segment entries (see the module docstring), e.g. from
            :func:`joint_goal`, or a scenario of this planner's kind.
        t_now : float
            Time the new trajectory starts, s.
        start_state : joint or task start state
            Current set-point (``self.reference(t_now)``) or measured state.

        Returns
        -------
        MultiSegment
            The new active trajectory.
        """
        if isinstance(goal, Scenario):
            if goal.kind != self.kind:
                raise TrajectoryError(
                    f"scenario {goal.name} is a {goal.kind} scenario, this planner plans "
                    f"{self.kind} trajectories")
            specs = goal.segments
        elif isinstance(goal, dict):
            specs = [goal]
        else:
            specs = list(goal)
        traj = MultiSegment(build_segments(specs, self.kind, start_state, t_now,
                                           self.joint_limits, self.brake_acceleration))
        if self.validate:
            validate_trajectory(traj, self.joint_limits, self.task_limits)
        self.trajectory = traj
        return traj

    def stop(self, t_now, start_state, duration=0.5):
        """Brake to rest (if moving) and hold, replacing the active trajectory.

        Parameters
        ----------
        t_now : float
            s.
        start_state : joint or task start state
        duration : float
            Hold time after braking, s.

        Returns
        -------
        MultiSegment
        """
        return self.replace({'profile': 'hold', 'duration': duration}, t_now, start_state)

    def reference(self, t):
        """Set-point at ``t`` (``JointReference`` / ``TaskReference``), or None if idle."""
        return None if self.trajectory is None else self.trajectory.reference(t)

    def done(self, t):
        """True when there is no trajectory or ``t`` is past its end."""
        return self.trajectory is None or self.trajectory.done(t)
