"""trajectory_generator node: joint and task set-points streamed in node (sim) time.

Plans with the pure library :mod:`robot_control_py.trajectory` and streams one set-point
per period of its ``rate`` timer: ``/joint_reference`` while a joint trajectory runs,
``/task_reference`` while a task trajectory runs (and during joint trajectories as the forward
kinematics of the joint set-point, seed 002 / Modern Robotics 11.3), and
``~/progress``. With ``sync_to_states`` (a lockstep sim) the set-points are sampled at and
stamped with the state stamps, each one period ahead of its state while the states come on a
regular grid, and paced by the states or, while nothing needs the measured state, by /clock
up to 0.1 s ahead (:mod:`.sync_pacing`). A clock that
jumps back or a sim reset drops the goal and holds the measured (reset) state. Goals
(:mod:`.generator_goals`): the ``~/joint_goal`` topic, the JointGoal, PoseGoal and
LoadScenario services, the ``scenario`` parameter and the FollowJointTrajectory action
(:mod:`.follow_joint_trajectory`). Before the first valid
/joint_states message nothing is published; then the node holds the measured position, and
after a goal ends the goal's last set-point, for ``yield_after`` s, and then yields until the
next goal (:mod:`.setpoint_stream`). docs/trajectory.md has the whole story.
"""

import functools
import math

import numpy as np
from rclpy.parameter import Parameter
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from robot_interfaces_msgs.msg import SimStatus, TaskReference as TaskReferenceMsg
from robot_interfaces_msgs.srv import JointGoal, LoadScenario, PoseGoal

from robot_control_py import names
from robot_control_py.base_node import LoopNode
from robot_control_py.conversions import (JointIndex, ReferenceLimits,
                                          SimResets, seconds_to_nanoseconds,
                                          stamp_nanoseconds, stamp_seconds)
from robot_control_py.cycle import AHEAD_SPAN
from robot_control_py.laws.base import JointReference, RobotState
from robot_control_py.model import Dynamics, load_robot
from robot_control_py.nodes.follow_joint_trajectory import FollowJointTrajectoryServer
from robot_control_py.nodes.generator_goals import GoalEntryPoints
from robot_control_py.nodes.generator_specs import SPECS
from robot_control_py.nodes.setpoint_stream import (SetPointStream, stream_problem,
                                                    SyncSchedule)
from robot_control_py.nodes.sync_pacing import SYNC_TOLERANCE_NS, SyncPacing
from robot_control_py.params import ParameterTable
from robot_control_py.ros_env import run
from robot_control_py.serialized import (JointStateReader, JointTrajectoryBytes,
                                         TaskReferenceBytes)
from robot_control_py.trajectory.goals import implied_task_reference, robot_joint_limits
from robot_control_py.trajectory.profiles import Hold, MultiSegment
from robot_control_py.trajectory.scenario import load_scenario, Planner
from robot_control_py.trajectory.validation import TrajectoryError

#: Progress is published about this often, s of node time.
PROGRESS_PERIOD = 0.1
#: /joint_states stamps this far from the node clock (without use_sim_time) get a warning, s.
CLOCK_MISMATCH = 10.0


class TrajectoryGenerator(GoalEntryPoints, SyncPacing, LoopNode):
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

    @classmethod
    def parameter_specs(cls):
        """Every parameter of the node, as declared (the parameter reference)."""
        return SPECS

    def __init__(self, node_name=names.TRAJECTORY, **kwargs):
        super().__init__(node_name, **kwargs)
        self.rejected_inputs = 0
        self.refused_goals = 0
        self.params = ParameterTable(self)
        self._p = self.params.declare(SPECS)      # kept current by the commit callback
        self.robot = load_robot(self._p['robot'])
        self.dynamics = Dynamics(self.robot)
        self._fk = functools.partial(implied_task_reference, self.dynamics)
        self.joint_names = tuple(self.robot.joint_names)
        self.n = self.robot.n
        self.index = JointIndex(self.joint_names, self.robot.name)
        self.limits = ReferenceLimits.from_robot(self.robot)
        self.joint_limits, self.task_limits = robot_joint_limits(self.robot)
        self._planners = {kind: Planner(kind, robot=None, joint_limits=self.joint_limits,
                                        task_limits=self.task_limits)
                          for kind in ('joint', 'task')}
        self._active = None             # 'joint' | 'task' once the first state is known
        self._goal = None               # description of the current goal; None: idle hold
        self._measured = None           # (q, dq), model order
        self._last_t = None
        self._next_progress = -math.inf
        self._joint_bytes = JointTrajectoryBytes(self.joint_names)
        self._task_bytes = TaskReferenceBytes()
        self._sync = bool(self._p['sync_to_states'])
        self._state_time = None         # sync_to_states: (t, stamp) of the latest state
        self._schedule = SyncSchedule(SYNC_TOLERANCE_NS)   # sync_to_states
        self._lead = None               # sync_to_states: (published, joint ref) of the lead
        self._staged = None             # scenario prepared by the parameter callback
        self._pending = None            # scenario waiting for the first state
        self._origin_ns = self.get_clock().now().nanoseconds
        self._state_ns = 0              # stamp of the latest valid /joint_states, ns
        self._resets = SimResets()
        self._reset_ns = None           # a sim reset whose state has not arrived yet: its stamp
        self.drop_reason = ''           # why the goal was last dropped for a hold
        self._syncing = False           # the node itself sets the scenario parameter
        self._clock_checked = False
        if self._p['scenario']:
            self._pending = self._load(self._p['scenario'])   # raises: a bad file refuses
        self.params.install(validate=self._validate_parameters,
                            commit=self._commit_parameters)
        self._create_interfaces()
        self.follow = FollowJointTrajectoryServer(self)
        rate = self._p['rate']
        pace = (f'on {names.JOINT_STATES} stamps (at most {rate:g} Hz)' if self._sync
                else f'at {rate:g} Hz once {names.JOINT_STATES} arrives')
        self.get_logger().info(
            f'{self.robot.name}: streaming {pace}; goals on {names.JOINT_GOAL_TOPIC}, '
            f'{names.SRV_JOINT_GOAL}, {names.SRV_POSE_GOAL}, {names.SRV_LOAD_SCENARIO}')

    def _create_interfaces(self):
        depth = names.LOOP_HISTORY      # a recorder may read them seconds late
        self._pub_joint = self.create_publisher(JointTrajectory, names.JOINT_REFERENCE, depth,
                                                tap=True)
        self._pub_task = self.create_publisher(TaskReferenceMsg, names.TASK_REFERENCE, depth,
                                               tap=True)
        self._pub_progress = self.create_publisher(Float64, names.TRAJECTORY_PROGRESS, 10)
        self.stream = SetPointStream(self, 1.0 / self._p['rate'], self._sync,
                                     self._p['yield_after'])
        # Bytes (serialized.JointStateReader): a state is read without building the message.
        self._states = JointStateReader(self.index, strict=False)
        self._init_pacing()             # /joint_states, and /clock with sync_to_states
        self.create_subscription(JointTrajectory, names.JOINT_GOAL_TOPIC, self._on_goal_topic, 10)
        self.create_service(JointGoal, names.SRV_JOINT_GOAL, self._on_joint_goal)
        self.create_service(PoseGoal, names.SRV_POSE_GOAL, self._on_pose_goal)
        self.create_service(LoadScenario, names.SRV_LOAD_SCENARIO, self._on_load_scenario)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_sim_status, 10)
        # sync_to_states: no timer, the /joint_states callback publishes.
        self._timer = None
        if not self._sync:
            self._timer = self.create_timer(1.0 / self._p['rate'], self._tick)

    def destroy_node(self):
        """Destroy the action server first: its handle keeps the node alive until then."""
        self.follow.destroy()
        return super().destroy_node()

    @property
    def measured(self):
        """Latest valid measured state ``(q, dq)`` (rad, rad/s, model order), or None."""
        return self._measured

    @property
    def active_kind(self):
        """'joint' or 'task': the kind of trajectory being streamed (None before a state)."""
        return self._active

    # ------------------------------------------------------------ parameters

    def _validate_parameters(self, changes, proposed):
        """Stage a scenario given by the ``scenario`` parameter (the specs checked the rest)."""
        self._staged = None
        if self._syncing:
            return None
        if changes.get('scenario') and changes['scenario'] != self._p['scenario']:
            try:
                scenario = self._load(changes['scenario'])
                self._staged = (scenario, self._prepare_scenario(scenario))
            except TrajectoryError as err:
                self.refused_goals += 1
                return str(err)
        return None

    def _commit_parameters(self, changes):
        self._p.update(changes)
        self.stream.yield_after = float(self._p['yield_after'])     # from the next goal on
        self.stream.period = 1.0 / self._p['rate']
        if 'rate' in changes and self._timer is not None:
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / changes['rate'], self._tick)
        if changes.get('scenario') and self._staged is not None:
            scenario, prepared = self._staged
            self._staged = None
            if prepared is None:        # no state yet: start when it arrives
                self._pending = scenario
            else:
                self._commit(*prepared, source=changes['scenario'])

    def _sync_scenario(self, value):
        """Let the ``scenario`` parameter say what runs (no restart: the node sets it)."""
        if self._p['scenario'] == value:
            return
        self._syncing = True
        try:
            self.set_parameters([Parameter('scenario', value=value)])
        finally:
            self._syncing = False

    # ------------------------------------------------------------ inputs

    def _on_joint_states(self, data):
        """/joint_states bytes: the measured state, and in sync_to_states its set-points."""
        try:
            state = self._states(data)
            ns = JointStateReader.stamp_ns(data)
        except ValueError as err:
            self.rejected_inputs += 1
            self.get_logger().warn(f'rejected {names.JOINT_STATES} message: {err}',
                                   throttle_duration_sec=5.0)
            return
        self._measured = (state.q, state.dq)
        self._state_ns = ns
        if not self._clock_checked:
            self._check_clock(ns)
        self.follow.on_state(state)
        if self._sync:
            self._on_state_stamp(ns)

    def _check_clock(self, state_ns):
        """Warn once when the sim's stamps are not this node's time (use_sim_time false)."""
        self._clock_checked = True
        if self._sync or self.get_parameter('use_sim_time').value or state_ns == 0:
            return
        now = self.get_clock().now().nanoseconds
        if abs(now - state_ns) > CLOCK_MISMATCH * 1e9:
            self.get_logger().warn(
                f'the {names.JOINT_STATES} stamps ({state_ns * 1e-9:.3f} s) are not on this '
                f'node\'s clock ({now * 1e-9:.3f} s): the set-points are timed and stamped in '
                'another time than the sim\'s. Next to the sim start the generator with '
                '--ros-args -p use_sim_time:=true')

    def _on_sim_status(self, msg):
        """A new ``resets`` count of the sim: drop the goal, hold the reset state."""
        self._on_activation(msg.activation)
        reset = self._resets.update(msg)
        if reset is None:
            return
        self._reset_ns = seconds_to_nanoseconds(reset)
        self._reset_blackout_ns = self._reset_ns + seconds_to_nanoseconds(AHEAD_SPAN)
        if self.clock_paced:
            self._clock_back()          # the reset state is still to come
        elif self._sync and self._state_time is not None and \
                self._state_ns >= self._reset_ns:
            # The reset state came first (and got the old goal's set-point): correct it now.
            self._on_state_stamp(self._state_ns, restart=True)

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

        With sync_to_states: the time and stamp of the latest state or /clock (None, None
        before a state).
        """
        if self._sync:
            return self._latest_time()
        now = self.get_clock().now()
        if now.nanoseconds == 0:        # use_sim_time and no /clock yet
            return None, None
        return (now.nanoseconds - self._origin_ns) * 1e-9, now.to_msg()

    def _ready(self, t):
        """Start holding the measured state (and a pending scenario) once it is known."""
        if self._measured is None:
            return False
        if self._reset_ns is not None:
            if self._state_ns < self._reset_ns:
                return False            # the reset state has not arrived yet
            self._reset_ns = None
            if self._active is not None:
                self.drop_reason = ('the sim was reset (/sim/reset): the trajectory generator '
                                    'holds the reset state')
                self.get_logger().warn(f'{self.drop_reason}; the goal is dropped')
                self._active = None
        if self._last_t is not None and t < self._last_t - 1e-9:
            self.drop_reason = ('the clock jumped back: the trajectory generator holds the '
                                'measured state')
            self.get_logger().warn(
                f'the clock jumped back by {self._last_t - t:.3f} s: the goal is '
                'dropped, holding the measured state')
            self._active = None
        self._last_t = t
        if self._active is None:
            q = self._measured[0]
            hold = MultiSegment([Hold(q, 1e-3, t)])     # not validated: hold wherever it is
            self._commit('joint', hold, None, source=None if self._pending else '')
            if self._pending is not None:
                scenario, self._pending = self._pending, None
                try:
                    self._commit(*self._prepare_scenario(scenario), source=None)
                except TrajectoryError as err:
                    self.refused_goals += 1
                    self.get_logger().error(f'scenario {scenario.name} refused: {err}')
                    self._sync_scenario('')
        return True

    def _start_state(self, kind, t):
        """Start of a new ``kind`` goal at ``t``: set-point or measured state (start_from)."""
        setpoint = self._p['start_from'] == 'setpoint'
        current = self._planners[self._active].reference(t)
        if kind == 'joint':
            if setpoint and self._active == 'joint':
                return current
            return RobotState(t, *self._measured_start())
        if setpoint:
            return current if self._active == 'task' else self._fk(current)
        q, dq = self._measured_start()
        ref = self._fk(JointReference(q, dq, np.zeros(self.n)))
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
        if self._sync:
            t = self._pacing_time()[0]  # after the set-points published ahead
        planner = self._planners[kind]
        scratch = Planner(kind, robot=None, joint_limits=planner.joint_limits,
                          task_limits=planner.task_limits)
        traj = scratch.replace(goal, t, self._start_state(kind, t))
        problem = stream_problem(kind, traj, self.limits, self._fk,
                                 self._p['publish_task_reference_for_joint_goals'])
        if problem:
            raise TrajectoryError(problem)
        return kind, traj, what

    def _prepare_scenario(self, scenario):
        """Planned scenario, or None while the start state is unknown."""
        t, _ = self._now()
        if t is None or self._measured is None:
            return None
        return self._plan(scenario.kind, scenario, f'scenario {scenario.name}')

    def _commit(self, kind, traj, what, source=''):
        """Stream ``traj`` from now on.

        ``source``: the scenario it is, as given (path or name), for the ``scenario``
        parameter; '' for any other goal; None leaves the parameter as it is.
        """
        self.follow.on_commit(what)
        self.stream.goal(traj.t0 + traj.duration)
        self._planners[kind].trajectory = traj
        self._active, self._want_state = kind, False
        if self.clock_paced and not self._clock_allowed():
            self._subscribe_states()    # its first state takes the pacing over
        self._goal = what
        self._next_progress = -math.inf
        if what is not None:
            self.get_logger().info(self._describe(what, traj))
        if source is not None:
            self._sync_scenario(source)

    def _start(self, kind, goal, what, source=''):
        prepared = self._plan(kind, goal, what)
        self._commit(*prepared, source=source)
        return prepared[1]

    @staticmethod
    def _describe(what, traj):
        kinds = ', '.join(type(s).__name__ for s in traj.segments)
        return f'{what}: {len(traj.segments)} segment(s) ({kinds}), {traj.duration:.3f} s'

    # ------------------------------------------------------------ output

    def _tick(self):
        self._publish(*self._now())

    def _publish(self, t, stamp):
        """Publish the set-point(s) at node time ``t`` (s) with ``stamp``, and progress."""
        if t is None or not self._ready(t):
            return
        published, ref = self._offer(t, stamp)
        if published and ref is not None:
            self.follow.on_setpoint(t, stamp, ref)
        self._progress(t)

    def _progress(self, t):
        if t >= self._next_progress:
            self._next_progress = t + PROGRESS_PERIOD
            self._pub_progress.publish(Float64(data=self.progress(t)))

    def _offer(self, t, stamp):
        """Publish the set-point of node time ``t`` if the stream wants it: return
        ``(published, joint reference or None)``."""
        if not self.stream.wants(t, stamp_seconds(stamp), self.follow.active):
            return False, None
        return True, self._publish_setpoint(t, stamp)

    def _publish_setpoint(self, t, stamp):
        """Publish the set-point at ``t`` with ``stamp``; return it if it is a joint one."""
        ref = self._planners[self._active].reference(t)
        sent = []
        if self._active == 'joint':
            sent.append((self._pub_joint, self._joint_bytes(ref, stamp)))
            if self._p['publish_task_reference_for_joint_goals']:
                sent.append((self._pub_task, self._task_bytes(self._fk(ref), stamp)))
        else:
            sent.append((self._pub_task, self._task_bytes(ref, stamp)))
        for pub, msg in sent:
            pub.publish(msg)
        self.stream.sent(stamp_nanoseconds(stamp), *sent)
        return ref if self._active == 'joint' else None

    def progress(self, t):
        """Fraction of the current goal done at ``t``, in [0, 1]; 1 when idle."""
        traj = self._planners[self._active].trajectory if self._active else None
        if self._goal is None or traj is None or traj.duration <= 0.0:
            return 1.0
        return float(min(max((t - traj.t0) / traj.duration, 0.0), 1.0))


def main(args=None):
    """Run the node until SIGINT (exit code 0) or a refused start-up parameter (1)."""
    return run(TrajectoryGenerator, args, name=names.TRAJECTORY)


if __name__ == '__main__':
    raise SystemExit(main())
