"""The trajectory generator's goal entry points: the ``~/joint_goal`` topic and the JointGoal,
PoseGoal and LoadScenario services (the FollowJointTrajectory action is
:mod:`.follow_joint_trajectory`). Each converts the request and hands it to the node's
``_start``; a refusal answers why and changes nothing."""

import numpy as np

from robot_control_py import names
from robot_control_py.conversions import quaternion_vector, stamp_seconds, wrench_vector, xyz
from robot_control_py.trajectory.goals import joint_goal_specs, pose_goal_spec
from robot_control_py.trajectory.scenario import TASK_TRAPEZOID_DEFAULTS
from robot_control_py.trajectory.validation import TrajectoryError


class GoalEntryPoints:
    """Mixin of ``TrajectoryGenerator``: its goal callbacks.

    Uses the node's ``_p`` (parameters), ``_start``, ``_describe``, ``_load``,
    ``refused_goals``, ``joint_limits``, ``joint_names`` and ``robot``.
    """

    def _on_goal_topic(self, msg):
        ok, text, _ = self._joint_goal(msg, '')
        if not ok:      # an accepted goal is logged by _commit
            self.get_logger().warn(f'{names.JOINT_GOAL_TOPIC}: {text}')

    def _on_joint_goal(self, request, response):
        response.accepted, response.message, response.duration = self._joint_goal(
            request.trajectory, request.profile)
        return response

    def _on_pose_goal(self, request, response):
        try:
            quat = (None if request.keep_orientation
                    else quaternion_vector(request.pose.orientation))
            spec = pose_goal_spec(
                xyz(request.pose.position), quat,
                request.duration, request.profile or self._p['pose_profile'],
                wrench_vector(request.wrench), list(request.motion_axes),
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
            traj = self._start(scenario.kind, scenario, f'scenario {scenario.name}',
                               source=request.scenario)
            response.accepted, response.duration = True, traj.duration
            response.message = self._describe(f'scenario {scenario.name}', traj)
        except TrajectoryError as err:
            self.refused_goals += 1
            response.accepted, response.message = False, f'refused: {err}'
        return response

    def _joint_goal(self, trajectory, profile):
        """Plan and start a JointTrajectory goal; return (accepted, message, duration)."""
        points = [(stamp_seconds(pt.time_from_start), pt.positions, pt.velocities,
                   pt.accelerations) for pt in trajectory.points]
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
