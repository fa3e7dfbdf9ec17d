"""The trajectory generator's ``control_msgs/action/FollowJointTrajectory`` server.

Served under ros2_controllers' name, ``names.FOLLOW_JOINT_TRAJECTORY``
(``/joint_trajectory_controller/follow_joint_trajectory``), so MoveIt, rqt and scripts
written for a joint_trajectory_controller drive this suite unchanged. The server is a
collaborator of :class:`~robot_control_py.nodes.trajectory_generator.TrajectoryGenerator`:
a goal is planned by the generator's joint planner and streamed as its set-points, and the
server watches the stream. Its decisions are pure and live in
:mod:`robot_control_py.trajectory.follow_joint_trajectory`; docs/trajectory.md describes the
behaviour for users:

* every goal is accepted at the action level; one that cannot run ends at once, ABORTED,
  with its error code and error_string (INVALID_GOAL, INVALID_JOINTS, OLD_HEADER_TIMESTAMP),
  and changes nothing: a running goal goes on;
* a valid goal preempts the running one (ABORTED, INVALID_GOAL, ros2_controllers'
  "Current goal preempted by new incoming action.") and starts from the current set-point;
* any other goal of the generator (topic, services, scenario) preempts it the same way, and
  so does a clock that jumps back (a sim reset);
* feedback (desired, actual, error, joint names in model order) at ``action_monitor_rate``
  Hz of node time; the actual acceleration is the backward difference of the measured
  velocities of consecutive /joint_states;
* path tolerances while the trajectory runs, goal tolerances and goal_time_tolerance from
  its end (SUCCEEDED, or ABORTED with PATH_TOLERANCE_VIOLATED / GOAL_TOLERANCE_VIOLATED and
  a brake to rest from the measured state);
* cancel: CANCELED, brake to rest from the generator's start state (``start_from``: the
  current set-point by default) and hold.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectoryPoint

from control_msgs.action import FollowJointTrajectory

from robot_control_py import names
from robot_control_py.conversions import float_array, stamp_nanoseconds, stamp_seconds
from robot_control_py.laws.base import RobotState
from robot_control_py.params import Float, FloatArray
from robot_control_py.trajectory.follow_joint_trajectory import (
    ERROR_NAMES, GoalMonitor, GoalPoint, GoalRefused, INVALID_GOAL, Outcome, PREEMPTED_STRING,
    SUCCESSFUL, default_tolerances, describe, plan_goal, resolve_tolerances)
from robot_control_py.trajectory.profiles import Hold, MultiSegment
from robot_control_py.trajectory.scenario import Planner
from robot_control_py.trajectory.validation import TrajectoryError

#: What the generator's log calls these goals.
WHAT = 'FollowJointTrajectory goal'
#: How long the stop after a cancel or an abort holds before the generator's end hold, s.
STOP_HOLD = 0.1
#: The tolerance arrays (1 value or one per joint).
_PER_JOINT = ('constraints.trajectory', 'constraints.goal')

#: The server's parameters (declared by the trajectory generator; docs/trajectory.md).
SPECS = (
    Float('action_monitor_rate', 20.0, 0.1, 1000.0,
          'FollowJointTrajectory feedback rate, Hz of node time'),
    FloatArray('constraints.trajectory', [0.0], 0.0, 1e3,
               'FollowJointTrajectory default path position tolerance, rad (1 value for every '
               'joint or one per joint; 0 = not checked)'),
    FloatArray('constraints.goal', [0.0], 0.0, 1e3,
               'FollowJointTrajectory default goal position tolerance, rad (1 value for every '
               'joint or one per joint; 0 = not checked)'),
    Float('constraints.stopped_velocity_tolerance', 0.01, 0.0, 1e3,
          'FollowJointTrajectory default goal velocity tolerance of every joint, rad/s '
          '(0 = not checked)'),
    Float('constraints.goal_time', 0.0, 0.0, 1e6,
          'FollowJointTrajectory default goal_time_tolerance: how long after the end the goal '
          'tolerance may take to hold, s (0 = no limit: wait)'),
    Float('start_tolerance', 0.01, 0.0, 10.0,
          'FollowJointTrajectory: a point at time_from_start 0 is the start and may be this '
          'far from the measured position, rad (further: the goal is refused)'),
)


@dataclass
class _Goal:
    """One accepted goal: its handle, how it is watched and how it ended."""

    handle: object
    future: Future
    monitor: Optional[GoalMonitor] = None
    outcome: Optional[Outcome] = None
    status: str = ''            # 'succeed' | 'abort' | 'cancel' once it ended
    next_feedback: float = -np.inf


def _point(rows, t_from_start):
    """JointTrajectoryPoint of position, velocity (and acceleration unless NaN) rows."""
    pt = JointTrajectoryPoint(positions=float_array(rows[0]), velocities=float_array(rows[1]))
    if np.all(np.isfinite(rows[2])):
        pt.accelerations = float_array(rows[2])
    sec, ns = divmod(int(round(max(t_from_start, 0.0) * 1e9)), 10 ** 9)
    pt.time_from_start.sec, pt.time_from_start.nanosec = sec, ns
    return pt


class FollowJointTrajectoryServer:
    """FollowJointTrajectory on a trajectory generator; see the module docstring.

    The generator calls its hooks: ``on_state`` for each valid /joint_states message,
    ``on_commit`` whenever it starts a trajectory, ``on_setpoint`` after each joint
    set-point it publishes, and ``destroy`` from its ``destroy_node``.

    Parameters
    ----------
    node : TrajectoryGenerator
        The host; its ``SPECS`` include this module's ``SPECS``.

    Attributes
    ----------
    outcomes : dict
        Error code name -> number of goals that ended so (``'CANCELED'`` for cancels).
    """

    def __init__(self, node):
        self.node = node
        self.joint_names = list(node.joint_names)
        self.n = len(self.joint_names)
        values = node.params.values()
        for name in _PER_JOINT:
            reason = self._length_problem(name, values[name])
            if reason:
                raise ValueError(f'invalid start-up value for parameter {name}: {reason}')
        node.add_on_set_parameters_callback(self._on_set_parameters)
        self._goal = None           # the running goal
        self._accepted = {}         # goal id -> _Goal, until its execute callback takes it
        self._own_commit = False
        self._last_state = None     # (t, dq) of the previous stamped state
        self._ddq = np.full(self.n, np.nan)
        self.outcomes = {}
        self._server = ActionServer(
            node, FollowJointTrajectory, names.FOLLOW_JOINT_TRAJECTORY,
            execute_callback=self._execute, goal_callback=lambda request: GoalResponse.ACCEPT,
            handle_accepted_callback=self._on_accepted, cancel_callback=self._on_cancel)
        node.get_logger().info(f'FollowJointTrajectory action on '
                               f'{names.FOLLOW_JOINT_TRAJECTORY}')

    def destroy(self):
        """Destroy the action server (before the node: its handle holds the node)."""
        if self._server is not None:
            self._server.destroy()
            self._server = None

    @property
    def active(self):
        """True while a goal runs (until it ends or is preempted)."""
        return self._goal is not None

    # ------------------------------------------------------------ parameters

    def _length_problem(self, name, value):
        if len(value) not in (1, self.n):
            return f'{name} needs 1 or {self.n} values, got {len(value)}'
        return None

    def _on_set_parameters(self, params):
        for p in params:
            if p.name in _PER_JOINT:
                reason = self._length_problem(p.name, list(p.value))
                if reason:
                    return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------ hooks of the generator

    def on_state(self, state):
        """A valid /joint_states message (``RobotState``): estimate the acceleration."""
        t, dq = float(state.t), state.dq
        last, self._last_state = self._last_state, (t, dq)
        if t <= 0.0 or last is None or t < last[0]:
            self._ddq = np.full(self.n, np.nan)
        elif t > last[0]:
            self._ddq = (dq - last[1]) / (t - last[0])

    def on_commit(self, what):
        """The generator starts a trajectory: any but this server's preempts the goal."""
        if self._own_commit or self._goal is None:
            return
        text = (f'Current goal preempted by another goal of the trajectory generator ({what})'
                if what else 'Goal dropped: ' + (getattr(self.node, 'drop_reason', '') or
                                                 'the trajectory generator holds the measured '
                                                 'state'))
        self._finish(self._goal, 'abort', Outcome(INVALID_GOAL, text))

    def on_setpoint(self, t, stamp, ref):
        """A joint set-point ``ref`` went out at node time ``t``: feedback and tolerances."""
        goal = self._goal
        if goal is None or self.node.measured is None:
            return
        q, dq = self.node.measured
        desired = np.vstack([ref.q, ref.dq, ref.ddq])
        actual = np.vstack([q, dq, self._ddq])
        outcome = goal.monitor.update(t, desired, actual)
        if t >= goal.next_feedback or outcome is not None:
            goal.next_feedback = t + 1.0 / self.node.params.value('action_monitor_rate')
            self._feedback(goal, t, stamp, desired, actual)
        if outcome is None:
            return
        if not outcome.succeeded:
            self._stop(measured=True, why='tolerance violated')
        self._finish(goal, 'succeed' if outcome.succeeded else 'abort', outcome)

    # ------------------------------------------------------------ action callbacks

    def _on_accepted(self, handle):
        """Plan the goal now; a refusal ends it at once and leaves the running goal alone."""
        goal = _Goal(handle, Future(executor=self.node.executor))
        self._accepted[bytes(handle.goal_id.uuid)] = goal
        try:
            traj, tolerances, plan = self._plan(handle.request)
        except GoalRefused as err:
            self.node.refused_goals += 1
            self._finish(goal, 'abort', Outcome(err.code, str(err)))
        except Exception as err:        # noqa: B902 - a bug must not leave the client waiting
            self.node.refused_goals += 1
            self.node.get_logger().error(f'{WHAT}: {type(err).__name__}: {err}')
            self._finish(goal, 'abort', Outcome(INVALID_GOAL, f'internal error: {err}'))
        else:
            if self._goal is not None:
                self._finish(self._goal, 'abort', Outcome(INVALID_GOAL, PREEMPTED_STRING))
            self._commit(traj, f'{WHAT} ({describe(plan, tolerances)})')
            goal.monitor = GoalMonitor(traj.t0, traj.t_end, tolerances, self.joint_names)
            self._goal = goal
        handle.execute()

    async def _execute(self, handle):
        """Wait until the goal ends, set its final state and return its result."""
        goal = self._accepted.pop(bytes(handle.goal_id.uuid))
        await goal.future
        result = FollowJointTrajectory.Result(error_code=goal.outcome.code,
                                              error_string=goal.outcome.text)
        if goal.status == 'succeed':
            handle.succeed()
        elif goal.status == 'cancel' and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        return result

    def _on_cancel(self, handle):
        """Cancel the running goal: brake to rest (from the start state) and hold."""
        goal = self._goal
        if goal is None or bytes(goal.handle.goal_id.uuid) != bytes(handle.goal_id.uuid):
            return CancelResponse.REJECT
        self._stop(measured=False, why='canceled')
        self._finish(goal, 'cancel', Outcome(
            SUCCESSFUL, 'Goal canceled: braking to rest, then holding'))
        return CancelResponse.ACCEPT

    # ------------------------------------------------------------ planning

    def _plan(self, request):
        """The goal's planned trajectory, tolerances and plan; GoalRefused if it cannot run."""
        node = self.node
        traj_msg = request.trajectory
        multi = request.multi_dof_trajectory
        if len(multi.joint_names) or len(multi.points):
            raise GoalRefused(INVALID_GOAL, 'multi_dof_trajectory is not supported: this robot '
                              'has single-DOF joints only; leave it empty')
        t_now, now = node._now()
        if t_now is None or node.measured is None:
            raise GoalRefused(INVALID_GOAL, f'no valid {names.JOINT_STATES} message yet (or no '
                              'clock): the start state is unknown')
        if getattr(node, 'clock_paced', False):     # (lockstep, no client seen before)
            node._subscribe_states()
            raise GoalRefused(INVALID_GOAL, f'the generator paces its set-points by '
                              f'{names.CLOCK} and is subscribing to {names.JOINT_STATES} '
                              'again for the measured state: send the goal again')
        p = node.params.values()
        defaults = default_tolerances(self.n, p['constraints.trajectory'], p['constraints.goal'],
                                      p['constraints.stopped_velocity_tolerance'],
                                      p['constraints.goal_time'])
        tolerances = resolve_tolerances(
            defaults, self.joint_names,
            [(m.name, m.position, m.velocity, m.acceleration) for m in request.path_tolerance],
            [(m.name, m.position, m.velocity, m.acceleration) for m in request.goal_tolerance],
            stamp_seconds(request.goal_time_tolerance))
        stamped = stamp_nanoseconds(traj_msg.header.stamp) != 0
        offset = stamp_seconds(traj_msg.header.stamp) - stamp_seconds(now) if stamped else 0.0
        profile = p['joint_profile']
        limits = node.joint_limits
        if profile == 'trapezoidal' and (limits.acceleration is None
                                         or not np.all(np.isfinite(limits.velocity))):
            profile = 'quintic'        # as the generator's own goals cannot use it either
        points = [GoalPoint(stamp_seconds(pt.time_from_start), pt.positions, pt.velocities,
                            pt.accelerations, pt.effort) for pt in traj_msg.points]
        plan = plan_goal(self.joint_names, traj_msg.joint_names, points, limits,
                         node.measured[0], offset, stamped, profile, p['start_tolerance'],
                         p['velocity_scale'], p['acceleration_scale'])
        try:
            _, traj, _ = node._plan('joint', plan.specs, WHAT)
        except TrajectoryError as err:
            raise GoalRefused(INVALID_GOAL, str(err)) from None
        return traj, tolerances, plan

    def _commit(self, traj, what):
        self._own_commit = True
        try:
            self.node._commit('joint', traj, what)
        finally:
            self._own_commit = False

    def _stop(self, measured, why):
        """Brake to rest and hold: from the measured state, or from the generator's start
        state (``start_from``)."""
        node = self.node
        t, _ = node._now()
        spec = {'profile': 'hold', 'duration': STOP_HOLD}
        what = f'stop after a {WHAT} ({why})'
        q, dq = node.measured
        try:
            if measured:
                planner = Planner('joint', robot=None, joint_limits=node.joint_limits,
                                  task_limits=node.task_limits)
                traj = planner.replace(spec, t, RobotState(t, q, dq))
            else:
                _, traj, _ = node._plan('joint', spec, what)
        except TrajectoryError:
            traj = MultiSegment([Hold(q, STOP_HOLD, t)])    # at a limit: hold where it is
        self._commit(traj, what)

    # ------------------------------------------------------------ results and feedback

    def _finish(self, goal, status, outcome):
        """End ``goal`` once: its execute callback then sets the state and the result."""
        if goal.outcome is not None:
            return
        goal.outcome, goal.status = outcome, status
        if self._goal is goal:
            self._goal = None
        key = 'CANCELED' if status == 'cancel' else ERROR_NAMES[outcome.code]
        self.outcomes[key] = self.outcomes.get(key, 0) + 1
        text = f'{WHAT} {key}: {outcome.text}'
        if status == 'abort':
            self.node.get_logger().warning(text)
        else:
            self.node.get_logger().info(text)
        goal.future.set_result(status)

    def _feedback(self, goal, t, stamp, desired, actual):
        fb = FollowJointTrajectory.Feedback()
        fb.header.stamp = stamp
        fb.joint_names = self.joint_names
        since = t - goal.monitor.t_start
        fb.desired = _point(desired, since)
        fb.actual = _point(actual, since)
        fb.error = _point(desired - actual, since)
        goal.handle.publish_feedback(fb)
