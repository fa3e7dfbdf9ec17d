"""ROS messages to numpy and back: the one boundary between the ROS graph and the pure code.

Every node, the recorder and the launcher convert messages here and nowhere else:

* ``ReferenceLimits``: the checks of every reference against the robot (the controllers run
  them on what they receive, the trajectory generator on what it plans to stream);
* stamps and durations (``stamp_seconds``, ``stamp_nanoseconds``, ``set_stamp``);
* ``JointIndex``: joint names of a message to the model's joint order, worked out once per
  name list and cached;
* sensor_msgs/JointState <-> ``RobotState``; trajectory_msgs/JointTrajectory (one point)
  <-> ``JointReference``; robot_interfaces_msgs/TaskReference <-> ``TaskReference``;
  geometry_msgs/WrenchStamped <-> wrench vectors; robot_interfaces_msgs/JointCommand <->
  command vectors; robot_interfaces_msgs/ControllerState from a cycle's numbers.

Readers check what they read (sizes, names, finiteness, unit quaternions, frames) and raise
``ValueError`` with the reason, so that a node can reject and count the message and change
nothing. Message classes are only needed to build messages; readers take any object with the
message's fields.

Conventions: joint vectors in the model order, SI units; spatial vectors ``[linear; angular]``
in the world frame at the EE point; wrenches are the wrench the end effector applies to the
environment (``laws.base``).
"""

from array import array
from dataclasses import dataclass
import struct

import numpy as np
import pinocchio as pin

from robot_control_py import names
from robot_control_py.laws.base import JointReference, RobotState, SensorWrench, TaskReference
from robot_control_py.numeric import all_finite
from robot_control_py.spatial import matrix_quaternion, quaternion_matrix, unit_quaternion_problem

NS_PER_S = 1_000_000_000


# ---------------------------------------------------------------- time

def stamp_seconds(stamp):
    """builtin_interfaces/Time or Duration -> float seconds."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_nanoseconds(stamp):
    """builtin_interfaces/Time -> int nanoseconds."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def _cdr_time(data):
    if len(data) < 12:
        raise ValueError(f'{len(data)} bytes hold no header stamp')
    return struct.unpack_from('<iI' if data[1] & 1 else '>iI', data, 4)


def cdr_stamp(data):
    """float seconds of the builtin_interfaces/Time that starts a CDR message (the first
    field of std_msgs/Header and of rosgraph_msgs/Clock): after the 4-byte encapsulation
    header, int32 ``sec`` and uint32 ``nanosec`` in the byte order the header names. No
    deserialisation; ValueError for fewer than 12 bytes."""
    sec, nsec = _cdr_time(data)
    return sec + 1e-9 * nsec


def cdr_stamp_ns(data):
    """int nanoseconds of the stamp ``cdr_stamp`` reads."""
    sec, nsec = _cdr_time(data)
    return sec * NS_PER_S + nsec


def set_stamp(stamp, ns):
    """Write ``ns`` (int nanoseconds) into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def seconds_to_nanoseconds(t):
    """float seconds -> int nanoseconds (rounded)."""
    return int(round(t * 1e9))


# ---------------------------------------------------------------- vectors

def float_array(x):
    """ndarray -> array.array('d'), the fast path of rosidl float64[] fields."""
    return array('d', np.ascontiguousarray(x, dtype=float).tobytes())


def xyz(v):
    """geometry_msgs Vector3 / Point -> [x, y, z]."""
    return [v.x, v.y, v.z]


def set_xyz(v, values):
    """Write 3 numbers into a geometry_msgs Vector3 / Point."""
    v.x, v.y, v.z = (float(a) for a in values)


def spatial_vector(linear, angular):
    """Two Vector3 (twist, accel or wrench halves) -> ndarray [linear; angular], shape (6,)."""
    return np.array([linear.x, linear.y, linear.z, angular.x, angular.y, angular.z])


def set_spatial(linear, angular, values):
    """Write ``[linear; angular]`` (6 numbers) into two Vector3."""
    set_xyz(linear, values[:3])
    set_xyz(angular, values[3:6])


def wrench_vector(wrench):
    """geometry_msgs/Wrench -> ndarray [f; m], shape (6,), N and N m."""
    return spatial_vector(wrench.force, wrench.torque)


def quaternion_vector(o):
    """geometry_msgs/Quaternion -> ndarray [x, y, z, w]."""
    return np.array([o.x, o.y, o.z, o.w])


# ---------------------------------------------------------------- joint names

class JointIndex:
    """Joint names of messages mapped to the model's joint order, once per name list.

    Parameters
    ----------
    joint_names : sequence of str
        The model's joints, in model order (``Robot.joint_names``).
    robot : str, optional
        Robot name, for the error messages.
    """

    _CACHE = 64

    def __init__(self, joint_names, robot=''):
        self.names = tuple(joint_names)
        self.n = len(self.names)
        self.robot = robot
        self._pos = {name: i for i, name in enumerate(self.names)}
        self._gather = {}
        self._scatter = {}

    def gather(self, msg_names):
        """Indices that take a message's arrays to model order (extra joints allowed).

        Parameters
        ----------
        msg_names : sequence of str
            The message's joint names (a JointState may carry more joints than the model).

        Returns
        -------
        ndarray of int, shape (n,), or None
            ``values[idx]`` is in model order; None when the message is in model order.

        Raises
        ------
        ValueError
            Duplicate names, or a model joint missing.
        """
        key = tuple(msg_names)
        hit = self._gather.get(key)
        if hit is not None:
            return hit[0]
        pos = {name: i for i, name in enumerate(key)}
        if len(pos) != len(key):
            raise ValueError('duplicate joint names')
        missing = [j for j in self.names if j not in pos]
        if missing:
            hint = f" (is the sim running robot '{self.robot}'?)" if self.robot else ''
            raise ValueError(f'missing joints {missing}{hint}')
        idx = np.array([pos[j] for j in self.names], dtype=np.intp)
        if len(key) == self.n and np.array_equal(idx, np.arange(self.n)):
            idx = None
        if len(self._gather) < self._CACHE:
            self._gather[key] = (idx,)
        return idx

    def scatter(self, msg_names):
        """Model index of each name of a message that names every joint exactly once.

        Returns
        -------
        ndarray of int, shape (n,)
            ``out[idx] = values`` puts the message's values in model order.

        Raises
        ------
        ValueError
            Unknown, duplicate or missing joint names.
        """
        key = tuple(msg_names)
        hit = self._scatter.get(key)
        if hit is None:
            hit = self._scatter_order(key)
            if len(self._scatter) < self._CACHE:
                self._scatter[key] = hit
        if isinstance(hit, str):
            raise ValueError(hit)
        return hit

    def _scatter_order(self, key):
        unknown = [j for j in key if j not in self._pos]
        if unknown:
            return f"unknown joint(s) {', '.join(unknown)}"
        if len(set(key)) != len(key):
            return 'duplicate joint names'
        if len(key) != self.n:
            missing = [j for j in self.names if j not in key]
            return f"missing joint(s) {', '.join(missing)}"
        return np.array([self._pos[j] for j in key], dtype=np.intp)

    def in_model_order(self, values, msg_names):
        """``values`` (ordered as ``msg_names``; empty names = model order) in model order.

        Raises
        ------
        ValueError
            Wrong size or names (see ``scatter``).
        """
        v = np.asarray(values, dtype=float)
        if not len(msg_names):
            if v.shape != (self.n,):
                raise ValueError(f'{v.size} values for {self.n} joints')
            return v
        idx = self.scatter(msg_names)
        if v.shape != (self.n,):
            raise ValueError(f'{len(msg_names)} names but {v.size} values')
        out = np.empty(self.n)
        out[idx] = v
        return out


# ---------------------------------------------------------------- joint states

def joint_state(msg, index, *, strict=True):
    """sensor_msgs/JointState -> ``RobotState`` in model order.

    Parameters
    ----------
    msg : sensor_msgs/JointState
    index : JointIndex
    strict : bool
        True (controllers): names and velocities are required. False (the trajectory
        generator): empty names mean model order and missing velocities are zero.

    Returns
    -------
    RobotState
        ``t`` = header stamp (s), ``q`` (rad), ``dq`` (rad/s), ``tau`` (N m, None when the
        message has no efforts).

    Raises
    ------
    ValueError
        Missing or repeated names, inconsistent sizes, non-finite positions or velocities.
    """
    k = len(msg.name)
    if k == 0 and strict:
        raise ValueError('joint names are empty')
    size = k or index.n
    q = np.array(msg.position, dtype=float)
    dq = np.array(msg.velocity, dtype=float)
    if len(q) != size or (len(dq) != size and (strict or len(dq))):
        raise ValueError(f'{size} names but {len(q)} positions and {len(dq)} velocities')
    tau = np.array(msg.effort, dtype=float) if len(msg.effort) == size else None
    if not len(dq):
        dq = np.zeros(size)
    idx = index.gather(msg.name) if k else None
    if idx is not None:
        q, dq = q[idx], dq[idx]
        tau = None if tau is None else tau[idx]
    if not (np.isfinite(q).all() and np.isfinite(dq).all()):
        raise ValueError('non-finite position or velocity')
    return RobotState(stamp_seconds(msg.header.stamp), q, dq, tau)


def fill_joint_state(msg, state):
    """Write a ``RobotState`` (model order) into a preallocated JointState in place.

    ``msg.name`` must already hold the model's joint names; the stamp is ``state.t``.
    """
    set_stamp(msg.header.stamp, seconds_to_nanoseconds(state.t))
    msg.position = float_array(state.q)
    msg.velocity = float_array(state.dq)
    msg.effort = float_array(state.tau)
    return msg


# ---------------------------------------------------------------- reference limits

#: Defaults of the reference checks (the controllers' max_reference_acceleration, rad/s^2,
#: and max_reference_speed, m/s; the trajectory generator plans within them).
MAX_REFERENCE_ACCELERATION = 100.0
MAX_REFERENCE_SPEED = 1.7
#: A joint reference may lie this far outside the URDF range (a hold of a measured position
#: resting on the soft limit), rad.
POSITION_TOLERANCE = 1e-3


@dataclass
class ReferenceLimits:
    """What a reference may ask of the robot (the safety checks of every set-point).

    Attributes
    ----------
    names : tuple of str
        Joint names, model order.
    lower, upper, velocity : ndarray, shape (n,)
        URDF joint range (rad) and velocity limits (rad/s).
    acceleration : float
        Largest joint reference acceleration, rad/s^2.
    base : ndarray, shape (3,)
        The arm's first joint, world frame, m.
    reach : float
        An upper bound of the distance from ``base`` to the EE point, m: the sum of the
        link offsets from the first joint to the EE.
    max_speed : float
        Largest linear speed of a task reference, m/s.
    """

    names: tuple
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: float
    base: np.ndarray
    reach: float
    max_speed: float

    @classmethod
    def from_robot(cls, robot, acceleration=MAX_REFERENCE_ACCELERATION,
                   max_speed=MAX_REFERENCE_SPEED):
        """The limits of ``robot`` (``robot_control_py.model.Robot``)."""
        model, data = robot.model, robot.model.createData()
        pin.framesForwardKinematics(model, data, robot.home)
        base = np.array(data.oMi[1].translation)
        offsets = sum(float(np.linalg.norm(model.jointPlacements[j].translation))
                      for j in range(2, model.njoints))
        ee = model.frames[robot.ee_frame_id]
        offsets += float(np.linalg.norm(ee.placement.translation))
        return cls(tuple(robot.joint_names), robot.lower.copy(), robot.upper.copy(),
                   robot.velocity_limit.copy(), float(acceleration), base, offsets,
                   float(max_speed))

    def joint_problem(self, ref):
        """Why a ``JointReference`` is beyond the robot ('' if it is not)."""
        tol = POSITION_TOLERANCE
        out = np.flatnonzero((ref.q < self.lower - tol) | (ref.q > self.upper + tol))
        if out.size:
            j = int(out[0])
            return (f'{self.names[j]} = {ref.q[j]:.4f} rad is outside its range '
                    f'[{self.lower[j]:.4f}, {self.upper[j]:.4f}]')
        fast = np.flatnonzero(np.abs(ref.dq) > self.velocity)
        if fast.size:
            j = int(fast[0])
            return (f'{self.names[j]} velocity {ref.dq[j]:.4g} rad/s is above its limit '
                    f'{self.velocity[j]:.4g}')
        sharp = np.flatnonzero(np.abs(ref.ddq) > self.acceleration)
        if sharp.size:
            j = int(sharp[0])
            return (f'{self.names[j]} acceleration {ref.ddq[j]:.4g} rad/s^2 is above '
                    f'max_reference_acceleration {self.acceleration:g}')
        return ''

    def task_problem(self, ref):
        """Why a ``TaskReference`` is beyond the robot ('' if it is not)."""
        with np.errstate(over='ignore', invalid='ignore'):    # huge targets: inf, refused
            d = float(np.linalg.norm(ref.position - self.base))
            v = float(np.linalg.norm(ref.twist[:3]))
        if d > self.reach:
            return (f'the target {np.round(ref.position, 3).tolist()} m is {d:.3f} m from the '
                    f'base, beyond the reach of {self.reach:.3f} m')
        if v > self.max_speed:
            return f'its speed {v:.3g} m/s is above max_reference_speed {self.max_speed:g}'
        return ''

    def check(self, ref):
        """Raise ValueError with the reason if ``ref`` (joint or task) is beyond the robot."""
        problem = (self.joint_problem(ref) if isinstance(ref, JointReference)
                   else self.task_problem(ref))
        if problem:
            raise ValueError(problem)
        return ref


# ---------------------------------------------------------------- references

def joint_reference(msg, index, limits=None):
    """trajectory_msgs/JointTrajectory with one point -> ``JointReference`` in model order.

    Empty ``joint_names`` mean model order; empty velocities and accelerations are zero.
    With ``limits`` (``ReferenceLimits``) the set-point is also checked against the robot.

    Raises
    ------
    ValueError
        Not exactly one point, names that are not the model's joints, wrong sizes,
        non-finite values, beyond the limits.
    """
    n = index.n
    if len(msg.points) != 1:
        raise ValueError(f'{len(msg.points)} points; send exactly one set-point per '
                         f'message (the trajectory_generator streams trajectories)')
    pt = msg.points[0]
    if len(msg.joint_names) == 0:
        idx = None
    else:
        if sorted(msg.joint_names) != sorted(index.names):
            raise ValueError(f'joint_names {list(msg.joint_names)} are not the joints '
                             f'{list(index.names)} (or leave them empty for this order)')
        idx = index.gather(msg.joint_names)
    out = []
    for label, values, required in (('positions', pt.positions, True),
                                    ('velocities', pt.velocities, False),
                                    ('accelerations', pt.accelerations, False)):
        if len(values) == 0 and not required:
            out.append(np.zeros(n))
            continue
        if len(values) != n:
            raise ValueError(f'{len(values)} {label}, expected {n}'
                             + ('' if required else ' (or none)'))
        v = np.array(values, dtype=float)
        if not np.isfinite(v).all():
            raise ValueError(f'non-finite {label}')
        out.append(v if idx is None else v[idx])
    ref = JointReference(*out)
    return ref if limits is None else limits.check(ref)


def joint_trajectory(ref, joint_names, stamp):
    """``JointReference`` -> trajectory_msgs/JointTrajectory with one point at ``stamp``."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    msg = JointTrajectory(joint_names=list(joint_names))
    msg.header.stamp = stamp
    msg.points = [JointTrajectoryPoint(positions=ref.q.tolist(), velocities=ref.dq.tolist(),
                                       accelerations=ref.ddq.tolist())]
    return msg


def task_reference(msg, limits=None):
    """robot_interfaces_msgs/TaskReference -> ``TaskReference`` (world frame).

    With ``limits`` (``ReferenceLimits``) the target is also checked against the robot.

    Raises
    ------
    ValueError
        A frame other than world (or empty), non-finite values, a quaternion that is not of
        unit norm, beyond the limits.
    """
    frame = msg.header.frame_id
    if frame not in ('', names.WORLD_FRAME):
        raise ValueError(f"frame_id '{frame}' is not supported; use "
                         f"'{names.WORLD_FRAME}' (or empty)")
    p, o = msg.pose.position, msg.pose.orientation
    quat = quaternion_vector(o)
    tw, ac, wr = msg.twist, msg.accel, msg.wrench
    vec = np.array([p.x, p.y, p.z, *quat,
                    tw.linear.x, tw.linear.y, tw.linear.z,
                    tw.angular.x, tw.angular.y, tw.angular.z,
                    ac.linear.x, ac.linear.y, ac.linear.z,
                    ac.angular.x, ac.angular.y, ac.angular.z,
                    wr.force.x, wr.force.y, wr.force.z,
                    wr.torque.x, wr.torque.y, wr.torque.z])
    if not np.isfinite(vec).all():
        raise ValueError('non-finite pose, twist, accel or wrench')
    problem = unit_quaternion_problem(quat)
    if problem:
        raise ValueError(problem)
    ref = TaskReference(position=vec[0:3], rotation=quaternion_matrix(quat), twist=vec[7:13],
                        accel=vec[13:19], wrench=vec[19:25],
                        motion_axes=np.array(msg.motion_axes, dtype=bool))
    return ref if limits is None else limits.check(ref)


def task_reference_msg(ref, stamp, previous_quaternion=None):
    """``TaskReference`` -> robot_interfaces_msgs/TaskReference in the world frame.

    Parameters
    ----------
    ref : TaskReference
    stamp : builtin_interfaces/Time
    previous_quaternion : ndarray, shape (4,), optional
        The quaternion of the previous message: the sign is kept continuous along a stream.

    Returns
    -------
    msg : robot_interfaces_msgs/TaskReference
    quaternion : ndarray, shape (4,)
        ``[x, y, z, w]`` written into the message (pass it back as ``previous_quaternion``).
    """
    from robot_interfaces_msgs.msg import TaskReference as TaskReferenceMsg
    msg = TaskReferenceMsg()
    msg.header.stamp = stamp
    msg.header.frame_id = names.WORLD_FRAME
    quat = matrix_quaternion(ref.rotation, previous_quaternion)
    pose = msg.pose
    set_xyz(pose.position, ref.position)
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = (float(x) for x in quat)
    set_spatial(msg.twist.linear, msg.twist.angular, ref.twist)
    set_spatial(msg.accel.linear, msg.accel.angular, ref.accel)
    set_spatial(msg.wrench.force, msg.wrench.torque, ref.wrench)
    msg.motion_axes = [bool(b) for b in ref.motion_axes]
    return msg, quat


# ---------------------------------------------------------------- wrenches

def measured_wrench(msg):
    """geometry_msgs/WrenchStamped from the F/T sensor -> what the laws take.

    Returns
    -------
    SensorWrench or ndarray, shape (6,)
        A ``SensorWrench`` for frame ``names.FT_FRAME`` (the laws move it to the EE point in
        world axes with their own kinematics); the vector itself for ``names.WORLD_FRAME`` or
        an empty frame (taken as world-aligned about the EE point).

    Raises
    ------
    ValueError
        Non-finite values or an unknown frame.
    """
    w = wrench_vector(msg.wrench)
    frame = msg.header.frame_id
    if not np.isfinite(w).all():
        raise ValueError('non-finite wrench')
    if frame == names.FT_FRAME:
        return SensorWrench(w)
    if frame in (names.WORLD_FRAME, ''):
        return w
    raise ValueError(f"frame_id '{frame}': expected '{names.FT_FRAME}' or "
                     f"'{names.WORLD_FRAME}'")


def fill_wrench_stamped(msg, wrench, t):
    """Write ``[f; m]`` and the stamp ``t`` (s) into a preallocated WrenchStamped."""
    set_stamp(msg.header.stamp, seconds_to_nanoseconds(t))
    set_spatial(msg.wrench.force, msg.wrench.torque, wrench)
    return msg


# ---------------------------------------------------------------- commands

def command_data(msg, index):
    """robot_interfaces_msgs/JointCommand -> command vector in model order, shape (n,).

    Joints by name (any order) or, with empty names, in the model order.

    Raises
    ------
    ValueError
        Unknown, duplicate or missing names, wrong size, non-finite values.
    """
    data = index.in_model_order(msg.data, msg.name)
    if not all_finite(data):
        raise ValueError('non-finite values')
    return data


# ---------------------------------------------------------------- controller state

def fill_controller_state(msg, stamp, out, stats):
    """Write one cycle into a preallocated ControllerState (controller and names set).

    Parameters
    ----------
    msg : robot_interfaces_msgs/ControllerState
    stamp : builtin_interfaces/Time
        Stamp of the joint state the cycle answered.
    out : robot_control_py.cycle.CycleOutput
        Reference, feedback, error, error rate and command of the cycle.
    stats : robot_control_py.cycle.CycleStats
        Running metrics, rate and counters.
    """
    msg.header.stamp = stamp
    msg.reference = float_array(out.reference)
    msg.feedback = float_array(out.feedback)
    msg.error = float_array(out.error)
    msg.error_rate = float_array(out.error_rate)
    msg.command = float_array(out.command)
    fill_controller_stats(msg, stats)
    return msg


def fill_controller_stats(msg, stats):
    """Write the running numbers of a cycle into a ControllerState."""
    msg.error_rms = stats.error_rms
    msg.error_max = stats.error_max
    msg.saturation_fraction = stats.saturation_fraction
    msg.loop_rate = stats.loop_rate
    msg.cycles = stats.cycles
    return msg


class SimResets:
    """Tells a new ``/sim/reset`` in a stream of robot_interfaces_msgs/SimStatus.

    A reset is a grown ``resets`` count of the same sim (``sim_id``); the first status of a
    sim is none.
    """

    def __init__(self):
        self._seen = (None, None)

    def update(self, msg):
        """The reset's time (``last_reset_time``, s of sim time) if ``msg`` reports a new
        reset, else None."""
        sim_id, resets = self._seen
        self._seen = (msg.sim_id, msg.resets)
        if sim_id != msg.sim_id or msg.resets == resets:
            return None
        return float(msg.last_reset_time)
