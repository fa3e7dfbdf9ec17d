"""Names shared by every node, script and test: defined here once.

Topics are absolute defaults (remappable with ``--ros-args -r``); see
``../shared/notes/design.md`` for the user-facing contract.
"""

# Packages and node names (which node runs from which executable: registry.py).
SIM_PACKAGE = 'robot_sim_py'
CONTROL_PACKAGE = 'robot_control_py'
INTERFACES_PACKAGE = 'robot_interfaces_msgs'

SIM_NODE = 'sim'
SIM_EXECUTABLE = 'sim_node'
JOINT_PID = 'joint_pid_controller'
COMPUTED_TORQUE = 'computed_torque_controller'
TASK_SPACE = 'task_space_controller'
HYBRID_FORCE = 'hybrid_force_controller'
IMPEDANCE = 'impedance_controller'
TRAJECTORY = 'trajectory_generator'

#: The five controllers, in the order the tour visits them.
CONTROLLERS = (JOINT_PID, COMPUTED_TORQUE, TASK_SPACE, HYBRID_FORCE, IMPEDANCE)

# Topics.
#: History depth of the loop's publishers (states, wrench, clock, status, commands,
#: controller states, references): 5 s of a 1 kHz topic. A reliable subscriber whose
#: process stalled on a busy machine gets what it missed repaired from this history, which
#: takes up to a heartbeat period (Fast DDS: 3 s); with 10 the launcher's recorder lost a
#: sixth of /joint_states in real time, with 1000 still some wrenches (issue 15).
#: Controllers still read only the latest state (their own subscription depth).
LOOP_HISTORY = 5000
JOINT_STATES = '/joint_states'
WRENCH = '/ft_sensor/wrench'
CLOCK = '/clock'
JOINT_REFERENCE = '/joint_reference'
TASK_REFERENCE = '/task_reference'
#: Commands by hand (the sim's active_controller parameter, '*' = any sender).
JOINT_COMMANDS = '/joint_commands'
#: A controller's own command topic (private: /<controller>/commands); the sim listens to
#: the activated controller's only.
CONTROLLER_COMMANDS = '~/commands'


def command_topic(controller):
    """The command topic of the controller node ``controller`` (``/<controller>/commands``)."""
    return f'/{controller}/commands'


#: The loop nodes' parameter that names their tap file (robot_control_py.tap).
RECORD_FILE_PARAM = 'record_file'


def tapped_topics(nodes):
    """The loop topics that the nodes ``nodes`` (sim, generator, controllers) write to their
    tap files when their ``record_file`` is set (robot_control_py.tap)."""
    out = []
    if SIM_NODE in nodes:
        out += [JOINT_STATES, WRENCH]
    if TRAJECTORY in nodes:
        out += [JOINT_REFERENCE, TASK_REFERENCE]
    return tuple(out) + tuple(f'/{c}/{t[2:]}' for c in CONTROLLERS if c in nodes
                              for t in (CONTROLLER_COMMANDS, CONTROLLER_STATE))


ACTIVE_CONTROLLER = '/active_controller'
#: std_msgs/String, transient local: the URDF the sim runs (robot_state_publisher's topic).
ROBOT_DESCRIPTION = '/robot_description'
#: tf2_msgs/TFMessage: the moving joints' transforms (from the sim's measured state) ...
TF = '/tf'
#: ... and the constant ones (transient local), as robot_state_publisher publishes them.
TF_STATIC = '/tf_static'
#: diagnostic_msgs/DiagnosticArray from the sim and every controller (diagnostic_updater's).
DIAGNOSTICS = '/diagnostics'
CONTROLLER_STATE = '~/controller_state'
SIM_STATUS = '/sim/status'

# Sim services.
SRV_ACTIVATE = '/sim/activate_controller'
SRV_PAUSE = '/sim/pause'
SRV_STEP = '/sim/step'
SRV_RESET = '/sim/reset'
SRV_APPLY_WRENCH = '/sim/apply_wrench'
SRV_RECOVER = '/sim/recover'

# Trajectory-generator services and topics.
SRV_JOINT_GOAL = '/trajectory_generator/joint_goal'
SRV_POSE_GOAL = '/trajectory_generator/pose_goal'
SRV_LOAD_SCENARIO = '/trajectory_generator/load_scenario'
JOINT_GOAL_TOPIC = '/trajectory_generator/joint_goal_topic'
#: std_msgs/Float64, fraction of the current goal done (1 when idle), about 10 Hz.
TRAJECTORY_PROGRESS = '/trajectory_generator/progress'
#: robot_interfaces_msgs/ReferenceStream, latched: the generator starts or stops streaming.
TRAJECTORY_STREAM = '/trajectory_generator/stream'
#: control_msgs/action/FollowJointTrajectory, served by the trajectory generator under the
#: name of ros2_controllers' joint_trajectory_controller (what MoveIt and rqt expect).
FOLLOW_JOINT_TRAJECTORY = '/joint_trajectory_controller/follow_joint_trajectory'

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
SURFACES = ('none', 'table', 'wall', 'plane')

# Frames.
WORLD_FRAME = 'world'
FT_FRAME = 'ft_sensor'

#: Task-space axes ``[x y z rx ry rz]`` of task references, errors and per-axis parameters.
TASK_AXES = ('x', 'y', 'z', 'rx', 'ry', 'rz')

# Environment.
DISCOVERY_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
DISCOVERY_DEFAULT = 'LOCALHOST'
