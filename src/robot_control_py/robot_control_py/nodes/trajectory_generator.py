"""trajectory_generator node: joint and task set-points streamed in node (sim) time.

The node plans with the pure library :mod:`robot_control_py.trajectory` and
streams one set-point per period of its ``rate`` timer:

* ``names.JOINT_REFERENCE`` (trajectory_msgs/JointTrajectory, one point with
  positions, velocities and accelerations, joints in model order) while a
  joint trajectory runs;
* ``names.TASK_REFERENCE`` (robot_interfaces_msgs/TaskReference, world frame)
  while a task trajectory runs, and during joint trajectories too (when
  ``publish_task_reference_for_joint_goals``) as the forward kinematics of
  the joint set-point: ``x = fk(q_d)``, ``V = J(q_d) dq_d``,
  ``dV = J(q_d) ddq_d + Jdot(q_d, dq_d) dq_d`` (seed 002, Modern Robotics
  11.1.1 / 11.3: the task-space reference that a joint motion implies);
* ``names.TRAJECTORY_PROGRESS`` (std_msgs/Float64, fraction of the current
  goal done, 1 when idle) about 10 times per second of node time.

There is no inverse kinematics: during a task goal /joint_reference is not
published (joint-space controllers keep their last reference and do their own
hand-over from the measured state when they are activated).

The default ``rate`` is 500 Hz: the controllers run on /joint_states at 1 kHz and
use the latest reference, so a set-point is at most 2 ms old, for half the CPU of
a 1 kHz stream on a shared 2-core machine (a tick takes about 20 us, 100 us with
the forward-kinematics task reference).

Time is the node clock (``use_sim_time`` makes it follow /clock): set-points are
sampled at the stamp they carry, the timer runs in that time (a paused sim
pauses the stream), and a clock that jumps back (sim reset) drops the goal and
holds the measured state.

With ``sync_to_states`` (for a lockstep sim, whose time runs at whatever speed
the machine allows, so a timer on /clock skips periods when the machine is
busy) there is no timer: the /joint_states callback publishes the set-point,
sampled at the state's ``header.stamp`` and stamped with it, for each state
whose stamp is at least ``1 / rate`` after the last published set-point
(every state when ``rate`` >= the state rate). Time is then the state stamps:
goals start at the latest state's stamp, and a stamp that goes back (sim
reset) drops the goal. Unstamped states (stamp 0) update the measured state
but publish nothing.

Goals (each starts now, from the current set-point or the measured state, see
``start_from``; a refused goal changes nothing and says why):

* topic ``names.JOINT_GOAL_TOPIC`` (trajectory_msgs/JointTrajectory): via points,
  profile = the ``joint_profile`` parameter; refusals are logged as warnings;
* service ``names.SRV_JOINT_GOAL`` (robot_interfaces_msgs/srv/JointGoal);
* service ``names.SRV_POSE_GOAL`` (robot_interfaces_msgs/srv/PoseGoal): straight
  line with orientation slerp (Modern Robotics 9.2.1);
* service ``names.SRV_LOAD_SCENARIO`` and the ``scenario`` parameter: a scenario
  YAML file (path, or the name of a shipped one).

Before the first valid /joint_states message the node publishes nothing; then
it holds the measured position until a goal arrives, and after a goal ends it
holds the goal's last set-point.
"""

import math
import sys

import numpy as np
import pinocchio as pin
import rclpy
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg
from robot_interfaces_msgs.srv import JointGoal, LoadScenario, PoseGoal

from robot_control_py import names
from robot_control_py.laws.base import JointReference, RobotState, TaskReference
from robot_control_py.model import Dynamics, load_robot, robot_names
from robot_control_py.ros_env import apply_localhost_only, try_shutdown
from robot_control_py.trajectory.profiles import Hold, MultiSegment
from robot_control_py.trajectory.scenario import (JOINT_TRAPEZOID_SCALE,
                                                  TASK_TRAPEZOID_DEFAULTS, Planner,
                                                  load_scenario)
from robot_control_py.trajectory.validation import (ROBOT_LIMITS, JointLimits, TaskLimits,
                                                    TrajectoryError, check_duration,
                                                    check_times, robot_limits)

#: Joint goal profiles: via-point methods of ``ViaPoints`` and the trapezoid.
JOINT_PROFILES = ('cubic', 'quintic', 'spline', 'trapezoidal')
#: Time scalings of a pose goal's line.
POSE_PROFILES = ('quintic', 'cubic', 'trapezoidal')
START_FROM = ('setpoint', 'measured')
#: Progress is published about this often, s of node time.
PROGRESS_PERIOD = 0.1
#: sync_to_states: a state this much short of ``1 / rate`` after the last published
#: set-point still counts as a full period (rounding of ``1e9 / rate``), ns.
SYNC_TOLERANCE_NS = 1000
_QUAT_TOL = 1e-3


# ---------------------------------------------------------------- goal conversion (pure)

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
    quaternion : array_like, shape (4,)
        Target orientation ``[x, y, z, w]`` (world from end effector), unit
        norm within 1e-3; all zeros keeps the current orientation.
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
    quat = np.asarray(quaternion, dtype=float).reshape(-1)
    if quat.size != 4 or not np.all(np.isfinite(quat)):
        raise TrajectoryError(f'orientation must be 4 finite numbers, got {quat.tolist()}')
    if np.any(quat != 0.0):
        norm = float(np.linalg.norm(quat))
        if abs(norm - 1.0) > _QUAT_TOL:
            raise TrajectoryError(
                f'orientation quaternion has norm {norm:.4g}; it must be a unit quaternion '
                '[x, y, z, w] (or all zeros to keep the current orientation)')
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


def _quaternion_xyzw(R, previous=None):
    """Unit quaternion ``[x, y, z, w]`` of rotation ``R``, same hemisphere as ``previous``."""
    q = pin.Quaternion(np.asarray(R))
    q.normalize()
    out = np.array([q.x, q.y, q.z, q.w])
    if previous is not None and float(out @ previous) < 0.0:
        out = -out
    return out


def _seconds(duration_msg):
    return duration_msg.sec + duration_msg.nanosec * 1e-9


# ---------------------------------------------------------------- node

def _descriptor(description, low=None, high=None, read_only=False):
    d = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None:
        d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return d


class TrajectoryGenerator(Node):
    """Streams joint and task set-points; see the module docstring.

    Parameters
    ----------
    node_name : str
        Default ``names.TRAJECTORY``.
    **kwargs
        Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``...).

    Attributes
    ----------
    rejected_inputs : int
        /joint_states messages rejected (wrong size, unknown names, non-finite).
    refused_goals : int
        Goals refused (topic, services, ``scenario`` parameter).
    """

    def __init__(self, node_name=names.TRAJECTORY, **kwargs):
        super().__init__(node_name, **kwargs)
        self.rejected_inputs = 0
        self.refused_goals = 0
        d = _descriptor
        self.declare_parameter('robot', 'panda', d(
            f"robot model: {' | '.join(robot_names())}", read_only=True))
        self.declare_parameter('rate', 500.0, d(
            'set-point stream rate, Hz of node time (sim time with use_sim_time)', 1.0, 2000.0))
        self.declare_parameter('scenario', '', d(
            'scenario YAML to run: a path or the name of a shipped scenario; setting it '
            'loads and starts it (empty: none)'))
        self.declare_parameter('start_from', 'setpoint', d(
            'where a new goal starts: setpoint (the current set-point, continuous reference) '
            '| measured (the measured joint state)'))
        self.declare_parameter('joint_profile', 'quintic', d(
            f"profile of JointTrajectory goals: {' | '.join(JOINT_PROFILES)}"))
        self.declare_parameter('pose_profile', 'quintic', d(
            f"time scaling of pose goals with an empty profile: {' | '.join(POSE_PROFILES)}"))
        self.declare_parameter('velocity_scale', JOINT_TRAPEZOID_SCALE, d(
            'fraction of the joint velocity limits used by trapezoidal joint goals', 0.01, 1.0))
        self.declare_parameter('acceleration_scale', JOINT_TRAPEZOID_SCALE, d(
            'fraction of the joint acceleration limits used by trapezoidal joint goals',
            0.01, 1.0))
        self.declare_parameter('task_v_max', TASK_TRAPEZOID_DEFAULTS['v_max'], d(
            'linear velocity of trapezoidal pose goals, m/s', 1e-3, 10.0))
        self.declare_parameter('task_a_max', TASK_TRAPEZOID_DEFAULTS['a_max'], d(
            'linear acceleration of trapezoidal pose goals, m/s^2', 1e-3, 100.0))
        self.declare_parameter('task_w_max', TASK_TRAPEZOID_DEFAULTS['w_max'], d(
            'angular velocity of trapezoidal pose goals, rad/s', 1e-3, 10.0))
        self.declare_parameter('task_alpha_max', TASK_TRAPEZOID_DEFAULTS['alpha_max'], d(
            'angular acceleration of trapezoidal pose goals, rad/s^2', 1e-3, 100.0))
        self.declare_parameter('wrench_ramp', 0.5, d(
            'time over which a pose goal ramps the desired wrench to its new value, s',
            0.0, 10.0))
        self.declare_parameter('publish_task_reference_for_joint_goals', True, d(
            'during joint trajectories also publish /task_reference = forward kinematics '
            'of the joint set-point (pose, J dq, J ddq + Jdot dq)'))
        self.declare_parameter('sync_to_states', False, d(
            'publish the set-points from the /joint_states callback instead of a timer: '
            'sampled at and stamped with the state stamp, for each state at least 1/rate '
            'after the last published one (for a lockstep sim); read-only', read_only=True))
        values = {p: self.get_parameter(p).value for p in (
            'robot', 'start_from', 'joint_profile', 'pose_profile')}
        reason = self._check_choices(values)
        if reason:
            raise ValueError(reason)

        self.robot = load_robot(self.get_parameter('robot').value)
        self.dynamics = Dynamics(self.robot)
        self.joint_names = tuple(self.robot.joint_names)
        self.n = self.robot.n
        self.joint_limits, self.task_limits = robot_joint_limits(self.robot)
        self._planners = {kind: Planner(kind, robot=None, joint_limits=self.joint_limits,
                                        task_limits=self.task_limits)
                          for kind in ('joint', 'task')}
        self._active = None             # 'joint' | 'task' once the first state is known
        self._goal = None               # description of the current goal; None: idle hold
        self._measured = None           # (q, dq), model order
        self._state_index = None        # (names tuple, index array) cache
        self._last_t = None
        self._next_progress = -math.inf
        self._quat = None
        self._sync = bool(self.get_parameter('sync_to_states').value)
        self._state_time = None         # sync_to_states: (t, stamp) of the latest state
        self._published_ns = None       # sync_to_states: stamp of the last set-point, ns
        self._staged = None             # scenario prepared by the parameter callback
        self._pending = None            # scenario waiting for the first state
        self._origin_ns = self.get_clock().now().nanoseconds

        startup = self.get_parameter('scenario').value
        if startup:
            self._pending = self._load(startup)     # raises: a bad file refuses to start

        # Parameter values, kept current by the post-set callback.
        self._p = {name: p.value for name, p in self.get_parameters_by_prefix('').items()}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._on_parameters_set)

        self._pub_joint = self.create_publisher(JointTrajectory, names.JOINT_REFERENCE,
                                                QoSProfile(depth=10))
        self._pub_task = self.create_publisher(TaskReferenceMsg, names.TASK_REFERENCE,
                                               QoSProfile(depth=10))
        self._pub_progress = self.create_publisher(Float64, names.TRAJECTORY_PROGRESS,
                                                   QoSProfile(depth=10))
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_states,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_subscription(JointTrajectory, names.JOINT_GOAL_TOPIC, self._on_goal_topic,
                                 QoSProfile(depth=10))
        self.create_service(JointGoal, names.SRV_JOINT_GOAL, self._on_joint_goal)
        self.create_service(PoseGoal, names.SRV_POSE_GOAL, self._on_pose_goal)
        self.create_service(LoadScenario, names.SRV_LOAD_SCENARIO, self._on_load_scenario)
        # sync_to_states: no timer, the /joint_states callback publishes.
        self._timer = None
        if not self._sync:
            self._timer = self.create_timer(1.0 / self._p['rate'], self._tick)
        rate = self._p['rate']
        pace = (f'on {names.JOINT_STATES} stamps (at most {rate:g} Hz)' if self._sync
                else f'at {rate:g} Hz once {names.JOINT_STATES} arrives')
        self.get_logger().info(
            f'{self.robot.name}: streaming {pace}; goals on {names.JOINT_GOAL_TOPIC}, '
            f'{names.SRV_JOINT_GOAL}, {names.SRV_POSE_GOAL}, {names.SRV_LOAD_SCENARIO}')

    @property
    def measured(self):
        """Latest valid measured state ``(q, dq)`` (rad, rad/s, model order), or None."""
        return self._measured

    @property
    def active_kind(self):
        """'joint' or 'task': the kind of trajectory being streamed (None before a state)."""
        return self._active

    # ------------------------------------------------------------ parameters

    @staticmethod
    def _check_choices(values):
        """Reason why a set of string parameters is invalid, or ''."""
        choices = {'robot': robot_names(), 'start_from': START_FROM,
                   'joint_profile': JOINT_PROFILES, 'pose_profile': POSE_PROFILES}
        for name, value in values.items():
            if name in choices and value not in choices[name]:
                return (f"{name} must be one of {', '.join(choices[name])}, got '{value}'")
        return ''

    def _on_set_parameters(self, params):
        self._staged = None
        strings = {}
        for p in params:
            if p.name in ('robot', 'sync_to_states'):
                return SetParametersResult(successful=False,
                                           reason=f'{p.name} is read-only: restart the node')
            if p.name == 'rate' and not math.isfinite(p.value):      # the type is checked
                return SetParametersResult(successful=False,
                                           reason='rate must be a finite number of Hz')
            if p.name in ('start_from', 'joint_profile', 'pose_profile'):
                strings[p.name] = p.value
        reason = self._check_choices(strings)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
        for p in params:
            if p.name == 'scenario' and p.value:
                try:
                    scenario = self._load(p.value)
                    self._staged = (scenario, self._prepare_scenario(scenario))
                except TrajectoryError as err:
                    self.refused_goals += 1
                    return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _on_parameters_set(self, params):
        for p in params:
            self._p[p.name] = p.value
            if p.name == 'rate' and self._timer is not None:
                self.destroy_timer(self._timer)
                self._timer = self.create_timer(1.0 / p.value, self._tick)
            elif p.name == 'scenario' and self._staged is not None:
                scenario, prepared = self._staged
                self._staged = None
                if prepared is None:        # no state yet: start when it arrives
                    self._pending = scenario
                else:
                    self._commit(*prepared)

    # ------------------------------------------------------------ inputs

    def _on_joint_states(self, msg):
        n = self.n
        try:
            if msg.name:
                key = tuple(msg.name)
                if self._state_index is None or self._state_index[0] != key:
                    missing = [j for j in self.joint_names if j not in key]
                    if missing or len(set(key)) != len(key):
                        raise ValueError(f"joint names lack {', '.join(missing)} or repeat")
                    self._state_index = (key, np.array([key.index(j)
                                                        for j in self.joint_names]))
                idx = self._state_index[1]
                size = len(key)
            else:
                idx, size = np.arange(n), n
            q = np.asarray(msg.position, dtype=float)
            dq = np.asarray(msg.velocity, dtype=float)
            if q.size != size or dq.size not in (0, size):
                raise ValueError(f'{q.size} positions and {dq.size} velocities for '
                                 f'{size} joints')
            q = q[idx]
            dq = dq[idx] if dq.size else np.zeros(n)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
                raise ValueError('non-finite position or velocity')
        except ValueError as err:
            self.rejected_inputs += 1
            self.get_logger().warn(f'rejected {names.JOINT_STATES} message: {err}',
                                   throttle_duration_sec=5.0)
            return
        self._measured = (q, dq)
        if self._sync:
            self._on_state_stamp(msg.header.stamp)

    def _on_state_stamp(self, stamp):
        """sync_to_states: publish the set-point at ``stamp`` when a period has passed."""
        ns = stamp.sec * 1_000_000_000 + stamp.nanosec
        if ns == 0:
            self.get_logger().warn(f'{names.JOINT_STATES} without a stamp: sync_to_states '
                                   'publishes no set-point for it', throttle_duration_sec=5.0)
            return
        self._state_time = ((ns - self._origin_ns) * 1e-9, stamp)
        last = self._published_ns
        # A stamp that goes back (sim reset) publishes at once: _publish drops the goal.
        if last is not None and last <= ns < last + 1e9 / self._p['rate'] - SYNC_TOLERANCE_NS:
            return
        self._published_ns = ns
        self._publish(*self._state_time)

    def _on_goal_topic(self, msg):
        ok, text, _ = self._joint_goal(msg, '')
        if not ok:      # an accepted goal is logged by _commit
            self.get_logger().warn(f'{names.JOINT_GOAL_TOPIC}: {text}')

    def _on_joint_goal(self, request, response):
        response.accepted, response.message, response.duration = self._joint_goal(
            request.trajectory, request.profile)
        return response

    def _on_pose_goal(self, request, response):
        p, o, w = request.pose.position, request.pose.orientation, request.wrench
        try:
            spec = pose_goal_spec(
                [p.x, p.y, p.z], [o.x, o.y, o.z, o.w], request.duration,
                request.profile or self._p['pose_profile'],
                [w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z],
                list(request.motion_axes),
                {k: self._p['task_' + k] for k in TASK_TRAPEZOID_DEFAULTS},
                self._p['wrench_ramp'])
            traj = self._start('task', spec, 'pose goal')
            response.accepted, response.message = True, self._describe('pose goal', traj)
        except TrajectoryError as err:
            self.refused_goals += 1
            response.accepted, response.message = False, f'refused: {err}'
        return response

    def _on_load_scenario(self, request, response):
        try:
            scenario = self._load(request.scenario)
            traj = self._start(scenario.kind, scenario, f'scenario {scenario.name}')
            response.accepted, response.duration = True, traj.duration
            response.message = self._describe(f'scenario {scenario.name}', traj)
        except TrajectoryError as err:
            self.refused_goals += 1
            response.accepted, response.message = False, f'refused: {err}'
        return response

    def _joint_goal(self, trajectory, profile):
        """Plan and start a JointTrajectory goal; return (accepted, message, duration)."""
        points = [(_seconds(pt.time_from_start), pt.positions, pt.velocities, pt.accelerations)
                  for pt in trajectory.points]
        profile = profile or self._p['joint_profile']
        try:
            if profile == 'trapezoidal' and (self.joint_limits.acceleration is None or not
                                             np.all(np.isfinite(self.joint_limits.velocity))):
                raise TrajectoryError(
                    f'the trapezoidal profile needs velocity and acceleration limits, which '
                    f'{self.robot.name} does not have; use cubic, quintic or spline')
            specs = joint_goal_specs(self.joint_names, trajectory.joint_names, points, profile,
                                     self._p['velocity_scale'], self._p['acceleration_scale'])
            traj = self._start('joint', specs, 'joint goal')
        except TrajectoryError as err:
            self.refused_goals += 1
            return False, f'refused: {err}', 0.0
        return True, self._describe('joint goal', traj), traj.duration

    # ------------------------------------------------------------ planning

    def _load(self, scenario):
        if not scenario:
            raise TrajectoryError('give a scenario name or path')
        sc = load_scenario(scenario)
        if sc.robot != self.robot.name:
            raise TrajectoryError(f'scenario {sc.name} is for robot {sc.robot}, this '
                                  f'generator runs {self.robot.name}')
        return sc

    def _now(self):
        """``(t, stamp)``: node time in s since the node started, and the message stamp.

        With sync_to_states: the latest stamped state's time and stamp (None, None
        before one).
        """
        if self._sync:
            return self._state_time or (None, None)
        now = self.get_clock().now()
        if now.nanoseconds == 0:        # use_sim_time and no /clock yet
            return None, None
        return (now.nanoseconds - self._origin_ns) * 1e-9, now.to_msg()

    def _ready(self, t):
        """Start holding the measured state (and a pending scenario) once it is known."""
        if self._measured is None:
            return False
        if self._last_t is not None and t < self._last_t - 1e-9:
            self.get_logger().warn(
                f'the clock jumped back by {self._last_t - t:.3f} s (sim reset?): the goal is '
                'dropped, holding the measured state')
            self._active = None
        self._last_t = t
        if self._active is None:
            q = self._measured[0]
            hold = MultiSegment([Hold(q, 1e-3, t)])     # not validated: hold wherever it is
            self._commit('joint', hold, None)
            if self._pending is not None:
                scenario, self._pending = self._pending, None
                try:
                    self._commit(*self._prepare_scenario(scenario))
                except TrajectoryError as err:
                    self.refused_goals += 1
                    self.get_logger().error(f'scenario {scenario.name} refused: {err}')
        return True

    def _start_state(self, kind, t):
        """Start of a new ``kind`` goal at ``t``: set-point or measured state (start_from)."""
        setpoint = self._p['start_from'] == 'setpoint'
        current = self._planners[self._active].reference(t)
        if kind == 'joint':
            if setpoint and self._active == 'joint':
                return current
            return RobotState(t, *self._measured)
        if setpoint:
            return current if self._active == 'task' else self.forward_kinematics(current)
        q, dq = self._measured
        ref = self.forward_kinematics(JointReference(q, dq, np.zeros(self.n)))
        if self._active == 'task':      # keep the desired wrench and the axis selection
            ref.wrench, ref.motion_axes = current.wrench, current.motion_axes
        return ref

    def _plan(self, kind, goal, what):
        """Build and validate ``goal`` from the start state now; change nothing."""
        t, _ = self._now()
        if t is None and self._sync:
            raise TrajectoryError(f'no stamped {names.JOINT_STATES} message yet '
                                  '(sync_to_states): the start time is unknown')
        if t is None:
            raise TrajectoryError('the node clock is not running yet (use_sim_time is true and '
                                  f'no {names.CLOCK} message has arrived)')
        if not self._ready(t):
            raise TrajectoryError(f'no valid {names.JOINT_STATES} message yet: the start state '
                                  'is unknown')
        planner = self._planners[kind]
        scratch = Planner(kind, robot=None, joint_limits=planner.joint_limits,
                          task_limits=planner.task_limits)
        return kind, scratch.replace(goal, t, self._start_state(kind, t)), what

    def _prepare_scenario(self, scenario):
        """Planned scenario, or None while the start state is unknown."""
        t, _ = self._now()
        if t is None or self._measured is None:
            return None
        return self._plan(scenario.kind, scenario, f'scenario {scenario.name}')

    def _commit(self, kind, traj, what):
        self._planners[kind].trajectory = traj
        self._active = kind
        self._goal = what
        self._next_progress = -math.inf
        if what is not None:
            self.get_logger().info(self._describe(what, traj))

    def _start(self, kind, goal, what):
        prepared = self._plan(kind, goal, what)
        self._commit(*prepared)
        return prepared[1]

    @staticmethod
    def _describe(what, traj):
        kinds = ', '.join(type(s).__name__ for s in traj.segments)
        return f'{what}: {len(traj.segments)} segment(s) ({kinds}), {traj.duration:.3f} s'

    # ------------------------------------------------------------ output

    def forward_kinematics(self, ref):
        """Task-space set-point implied by a joint set-point (world frame, EE point).

        Parameters
        ----------
        ref : JointReference
            ``q`` (rad), ``dq`` (rad/s), ``ddq`` (rad/s^2), shape (n,).

        Returns
        -------
        TaskReference
            Pose ``fk(q)``, twist ``J(q) dq`` and acceleration
            ``J(q) ddq + Jdot(q, dq) dq`` (``[linear; angular]``,
            LOCAL_WORLD_ALIGNED), zero wrench, all axes motion controlled.
        """
        M = self.dynamics.ee_pose(ref.q)
        J = self.dynamics.jacobian(ref.q)
        return TaskReference(np.array(M.translation), np.array(M.rotation), J @ ref.dq,
                             J @ ref.ddq + self.dynamics.jdot_dq(ref.q, ref.dq))

    def _tick(self):
        self._publish(*self._now())

    def _publish(self, t, stamp):
        """Publish the set-point(s) at node time ``t`` (s) with ``stamp``, and progress."""
        if t is None or not self._ready(t):
            return
        ref = self._planners[self._active].reference(t)
        if self._active == 'joint':
            msg = JointTrajectory(joint_names=list(self.joint_names))
            msg.header.stamp = stamp
            msg.points = [JointTrajectoryPoint(positions=ref.q.tolist(),
                                               velocities=ref.dq.tolist(),
                                               accelerations=ref.ddq.tolist())]
            self._pub_joint.publish(msg)
            if self._p['publish_task_reference_for_joint_goals']:
                self._pub_task.publish(self._task_msg(self.forward_kinematics(ref), stamp))
        else:
            self._pub_task.publish(self._task_msg(ref, stamp))
        if t >= self._next_progress:
            self._next_progress = t + PROGRESS_PERIOD
            self._pub_progress.publish(Float64(data=self.progress(t)))

    def progress(self, t):
        """Fraction of the current goal done at ``t``, in [0, 1]; 1 when idle."""
        traj = self._planners[self._active].trajectory if self._active else None
        if self._goal is None or traj is None or traj.duration <= 0.0:
            return 1.0
        return float(min(max((t - traj.t0) / traj.duration, 0.0), 1.0))

    def _task_msg(self, ref, stamp):
        msg = TaskReferenceMsg()
        msg.header.stamp = stamp
        msg.header.frame_id = names.WORLD_FRAME
        p, v, a, w = ref.position, ref.twist, ref.accel, ref.wrench
        self._quat = _quaternion_xyzw(ref.rotation, self._quat)
        pose = msg.pose
        pose.position.x, pose.position.y, pose.position.z = (float(x) for x in p)
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = (float(x) for x in self._quat)
        for vec, pair in ((v, (msg.twist.linear, msg.twist.angular)),
                          (a, (msg.accel.linear, msg.accel.angular)),
                          (w, (msg.wrench.force, msg.wrench.torque))):
            for k, part in enumerate(pair):
                part.x, part.y, part.z = (float(x) for x in vec[3 * k:3 * k + 3])
        msg.motion_axes = [bool(b) for b in ref.motion_axes]
        return msg


def main(args=None):
    """Run the node until SIGINT (exit code 0) or a refused start-up parameter (1)."""
    apply_localhost_only()
    rclpy.init(args=args)
    code = 0
    try:
        node = TrajectoryGenerator()
        try:
            rclpy.spin(node)
        finally:
            node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as err:
        print(f'[{names.TRAJECTORY}] cannot start: {err}', file=sys.stderr)
        code = 1
    finally:
        try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
