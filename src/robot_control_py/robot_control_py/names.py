"""Names shared by every node, script and test: defined here once.

Topics are absolute defaults (remappable with ``--ros-args -r``); see
``../shared/notes/design.md`` for the user-facing contract.
"""

# Packages and executables (ros2 run PKG EXE) -> default node name.
SIM_PACKAGE = 'robot_sim_py'
CONTROL_PACKAGE = 'robot_control_py'
INTERFACES_PACKAGE = 'robot_interfaces_msgs'

SIM_NODE = 'sim'
JOINT_PID = 'joint_pid_controller'
COMPUTED_TORQUE = 'computed_torque_controller'
TASK_SPACE = 'task_space_controller'
HYBRID_FORCE = 'hybrid_force_controller'
IMPEDANCE = 'impedance_controller'
TRAJECTORY = 'trajectory_generator'

#: The five controllers, in the order the tour visits them.
CONTROLLERS = (JOINT_PID, COMPUTED_TORQUE, TASK_SPACE, HYBRID_FORCE, IMPEDANCE)

#: package -> {executable: default node name}
EXECUTABLES = {
    SIM_PACKAGE: {'sim_node': SIM_NODE},
    CONTROL_PACKAGE: {name: name for name in CONTROLLERS + (TRAJECTORY,)},
}

# Topics.
JOINT_STATES = '/joint_states'
WRENCH = '/ft_sensor/wrench'
CLOCK = '/clock'
JOINT_REFERENCE = '/joint_reference'
TASK_REFERENCE = '/task_reference'
JOINT_COMMANDS = '/joint_commands'
ACTIVE_CONTROLLER = '/active_controller'
CONTROLLER_STATE = '~/controller_state'
SIM_STATUS = '/sim/status'

# Sim services.
SRV_ACTIVATE = '/sim/activate_controller'
SRV_PAUSE = '/sim/pause'
SRV_STEP = '/sim/step'
SRV_RESET = '/sim/reset'
SRV_APPLY_WRENCH = '/sim/apply_wrench'

# Trajectory-generator services and topics.
SRV_JOINT_GOAL = '/trajectory_generator/joint_goal'
SRV_POSE_GOAL = '/trajectory_generator/pose_goal'
SRV_LOAD_SCENARIO = '/trajectory_generator/load_scenario'
JOINT_GOAL_TOPIC = '/trajectory_generator/joint_goal_topic'
#: std_msgs/Float64, fraction of the current goal done (1 when idle), about 10 Hz.
TRAJECTORY_PROGRESS = '/trajectory_generator/progress'

# Command modes.
EFFORT = 'effort'
VELOCITY = 'velocity'
COMMAND_MODES = (EFFORT, VELOCITY)

# MuJoCo model element names (see robot_control_py.model).
TOOL_BODY = 'tool'
FT_SITE = 'ft_sensor'
EE_SITE = 'ee'
EE_GEOM = 'ee_contact'
FT_FORCE = 'ft_force'
FT_TORQUE = 'ft_torque'
SURFACE_GEOM = 'surface'
SURFACES = ('none', 'table', 'wall')

# Frames.
WORLD_FRAME = 'world'
FT_FRAME = 'ft_sensor'

# Environment.
DISCOVERY_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DISCOVERY_DEFAULT = 'LOCALHOST'
