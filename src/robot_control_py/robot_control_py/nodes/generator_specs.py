"""Parameters of the trajectory generator (docs/trajectory.md)."""

from robot_control_py.model import robot_names
from robot_control_py.nodes.follow_joint_trajectory import SPECS as FOLLOW_SPECS
from robot_control_py.params import Bool, Float, String
from robot_control_py.tap import RECORD_FILE
from robot_control_py.trajectory.goals import JOINT_PROFILES, POSE_PROFILES
from robot_control_py.trajectory.scenario import JOINT_TRAPEZOID_SCALE, TASK_TRAPEZOID_DEFAULTS

#: Where a new goal starts: the current set-point or the measured state.
START_FROM = ('setpoint', 'measured')

#: The generator's parameters (docs/trajectory.md).
SPECS = (
    String('robot', 'panda', 'robot model', choices=robot_names(), read_only=True),
    Float('rate', 500.0, 1.0, 2000.0,
          'set-point stream rate, Hz of node time (sim time with use_sim_time)'),
    String('scenario', '',
           'scenario YAML to run: a path or the name of a shipped scenario; setting a new '
           'value loads and starts it (the load_scenario service sets it too; another goal '
           "sets it back to ''; setting '' or the current value starts nothing)",
           command=True),
    String('start_from', 'setpoint',
           'where a new goal starts: setpoint (the current set-point, continuous reference) | '
           'measured (the measured joint state)', choices=START_FROM),
    String('joint_profile', 'quintic', 'profile of JointTrajectory goals',
           choices=JOINT_PROFILES),
    String('pose_profile', 'quintic', 'time scaling of pose goals with an empty profile',
           choices=POSE_PROFILES),
    Float('velocity_scale', JOINT_TRAPEZOID_SCALE, 0.01, 1.0,
          'fraction of the joint velocity limits used by trapezoidal joint goals'),
    Float('acceleration_scale', JOINT_TRAPEZOID_SCALE, 0.01, 1.0,
          'fraction of the joint acceleration limits used by trapezoidal joint goals'),
    Float('task_v_max', TASK_TRAPEZOID_DEFAULTS['v_max'], 1e-3, 10.0,
          'linear velocity of trapezoidal pose goals, m/s'),
    Float('task_a_max', TASK_TRAPEZOID_DEFAULTS['a_max'], 1e-3, 100.0,
          'linear acceleration of trapezoidal pose goals, m/s^2'),
    Float('task_w_max', TASK_TRAPEZOID_DEFAULTS['w_max'], 1e-3, 10.0,
          'angular velocity of trapezoidal pose goals, rad/s'),
    Float('task_alpha_max', TASK_TRAPEZOID_DEFAULTS['alpha_max'], 1e-3, 100.0,
          'angular acceleration of trapezoidal pose goals, rad/s^2'),
    Float('wrench_ramp', 0.5, 0.0, 10.0,
          'time over which a pose goal ramps the desired wrench to its new value, s'),
    Bool('publish_task_reference_for_joint_goals', True,
         'during joint trajectories also publish /task_reference = forward kinematics of the '
         'joint set-point (pose, J dq, J ddq + Jdot dq)'),
    Float('yield_after', 0.5, -1.0, 3600.0,
          'after a goal ends (and after start-up) the hold set-point is streamed this long, '
          's of node time; then the generator yields: it publishes no set-point until the '
          'next goal, so set-points published by others are not overridden (-1: never yield, '
          'stream the hold until the next goal; a change applies from the next goal on)'),
    Bool('sync_to_states', False,
         'publish the set-points from the /joint_states callback instead of a timer: sampled '
         'at and stamped with the state stamp, for each state at least 1/rate after the last '
         'published one (for a lockstep sim)', read_only=True),
    RECORD_FILE,
) + FOLLOW_SPECS
